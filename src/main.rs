//! The `modecap` binary: parse the command line, run, choose the exit code.
//! The only place that prints, exits or uses `anyhow`.

#![deny(clippy::unwrap_used, clippy::expect_used)]

mod cli;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            // one line: the error and its causes
            let mut msg = format!("error: {e}");
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg.push_str(&format!(": {c}"));
                }
            }
            eprintln!("{msg}");
            std::process::exit(2);
        }
    }
}
