//! `modecap batch MANIFEST.csv --out DIR [--jobs N] [--force] [--shard K/N]`
//! and `modecap batch --merge DIR... --out DIR`.

use super::progress::TermProgress;
use clap::Args;
use modecap::analyze::{analyze, AnalyzeOptions};
use modecap::batch::{is_complete, parse_shard, read_manifest, rows_for, shard, ManifestEntry};
use modecap::files::names::{SUMMARY_CSV, SUMMARY_HTML};
use modecap::output::report::{clear_completion, read_report};
use modecap::output::summary::{
    batch_text, failed_rows, failed_text, merged_text, read_summary, recordings_with,
    write_summary, Status, SummaryRow,
};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct BatchArgs {
    /// CSV manifest: input,rig[,label,posture_deg,from_s,to_s].
    #[arg(required_unless_present = "merge")]
    pub manifest: Option<PathBuf>,
    /// Output directory: one sub-directory per recording, plus summary.csv/html.
    #[arg(long)]
    pub out: PathBuf,
    /// Recordings analysed at once (default 1; frames are parallel within one).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Redo recordings whose outputs are complete and up to date.
    #[arg(long)]
    pub force: bool,
    /// Only every N-th recording, starting at the K-th: K/N (for array jobs).
    #[arg(long)]
    pub shard: Option<String>,
    /// Merge the summaries of these batch output directories into --out.
    #[arg(long, num_args = 1.., conflicts_with_all = ["manifest", "shard", "force"])]
    pub merge: Option<Vec<PathBuf>>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: BatchArgs) -> anyhow::Result<i32> {
    if let Some(dirs) = &a.merge {
        return merge(dirs, &a.out);
    }
    let manifest = a
        .manifest
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("give a manifest, or --merge DIR..."))?;
    let mut entries = read_manifest(manifest)?;
    if let Some(s) = &a.shard {
        let (k, n) = parse_shard(s)?;
        entries = shard(&entries, k, n);
    }
    if a.jobs == 0 {
        anyhow::bail!("--jobs must be at least 1");
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = a.jobs.min(entries.len().max(1));
    // never more worker threads than cores: frames share what recordings leave
    let frame_threads = (cores / jobs).max(1);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    std::fs::create_dir_all(&a.out)?;
    let results: Vec<Vec<SummaryRow>> = pool.install(|| {
        entries
            .par_iter()
            .map(|e| run_one(&a, e, frame_threads, jobs))
            .collect()
    });
    let rows: Vec<SummaryRow> = results.into_iter().flatten().collect();
    write_summary(&a.out, &rows)?;
    print!(
        "{}",
        batch_text(entries.len(), &rows, &a.out.join(SUMMARY_HTML))
    );
    Ok(if recordings_with(&rows, Status::Failed) > 0 {
        1
    } else {
        0
    })
}

/// `--merge`: the summaries of `dirs` as one in `out`; 1 when a row failed.
fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<i32> {
    let mut rows: Vec<SummaryRow> = Vec::new();
    for d in dirs {
        rows.extend(read_summary(&d.join(SUMMARY_CSV))?);
    }
    write_summary(out, &rows)?;
    print!("{}", merged_text(dirs.len(), &rows, &out.join(SUMMARY_CSV)));
    Ok(if failed_rows(&rows) > 0 { 1 } else { 0 })
}

/// One recording of the manifest: skipped when complete and up to date
/// (unless `--force`), else analysed with `frame_threads`; its summary rows.
fn run_one(a: &BatchArgs, e: &ManifestEntry, frame_threads: usize, jobs: usize) -> Vec<SummaryRow> {
    let dir = a.out.join(&e.label);
    if !a.force && is_complete(&dir, e) {
        return match read_report(&dir) {
            Ok(r) => rows_for(e, Status::Skipped, "up to date", Some(&r)),
            Err(err) => rows_for(e, Status::Failed, &err.to_string(), None),
        };
    }
    // a stale marker must not survive a failed re-run
    clear_completion(&dir);
    let opts = AnalyzeOptions {
        input: e.input.clone(),
        rig: e.rig.clone(),
        out_dir: dir.clone(),
        threads: frame_threads,
        from_s: e.from_s,
        to_s: e.to_s,
        posture_deg: e.posture_deg.clone(),
        ..AnalyzeOptions::default()
    };
    let progress = TermProgress::new(&e.label, a.quiet || jobs > 1);
    match analyze(&opts, &progress) {
        Ok(out) => rows_for(e, Status::Ok, "", Some(&out.report)),
        Err(err) => {
            let reason = err.to_string();
            eprint!("{}", failed_text(&e.label, &reason));
            rows_for(e, Status::Failed, &reason, None)
        }
    }
}
