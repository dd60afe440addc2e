//! The terminal side of [`modecap::progress::Progress`]: a bar with
//! frames/s and an ETA on a terminal, nothing when stderr is not one.

use modecap::progress::Progress;
use std::io::IsTerminal;

/// A progress bar on stderr (hidden when not a terminal or when quiet).
pub struct TermProgress {
    bar: Option<indicatif::ProgressBar>,
}

impl TermProgress {
    pub fn new(label: &str, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(0);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:40}] {pos}/{len} frames {per_sec} ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(label.to_string());
            b
        });
        TermProgress { bar }
    }
}

impl Progress for TermProgress {
    fn start(&self, total: Option<u64>) {
        if let (Some(b), Some(t)) = (&self.bar, total) {
            b.set_length(t);
        }
    }
    fn advance(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }
    fn note(&self, message: &str) {
        if let Some(b) = &self.bar {
            b.println(message);
        }
    }
    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
