//! Streaming detection: frames flow from a [`FrameSource`] through a
//! [`Detector`] on a rayon pool, and come out in frame order.
//!
//! At most `2 x threads` frames are in flight (read but not yet delivered),
//! so memory is flat in the length of the recording. Image sequences are
//! decoded on the workers; videos are decoded in order by the calling
//! thread while the workers detect. Each frame's result depends on that
//! frame only, and results are delivered in reading order, so the output
//! is the same (byte for byte) with any number of threads.
//!
//! ```
//! use modecap::detect::Detector;
//! use modecap::pipeline::{run_detection, FrameOutcome, PipelineOptions};
//! use modecap::progress::Silent;
//! use modecap::rig::Rig;
//! let dir = tempfile::tempdir().unwrap();
//! for i in 0..3u32 {
//!     let img = image::GrayImage::from_fn(48, 48, |x, y| {
//!         let d = (x as f64 - 20.0 - i as f64).hypot(y as f64 - 24.0);
//!         image::Luma([if d < 8.0 { 20 } else { 200 }])
//!     });
//!     img.save(dir.path().join(format!("f{i}.png"))).unwrap();
//! }
//! let rig = Rig::from_toml_str("[targets]\ndiameter_px = 16.0\n", "r.toml").unwrap();
//! let det = Detector::from_rig(&rig).unwrap();
//! let opts = modecap::source::SourceOptions { fps_default: Some(10.0), ..Default::default() };
//! let mut src = modecap::source::open(dir.path(), &opts).unwrap();
//! let mut xs = Vec::new();
//! let stats = run_detection(src.as_mut(), &det, &PipelineOptions::default(), &Silent, &mut |o| {
//!     if let FrameOutcome::Detected(d) = o { xs.push(d.targets[0].x_px); }
//!     Ok(())
//! }).unwrap();
//! assert_eq!(stats.frames_detected, 3);
//! assert!(xs.windows(2).all(|w| w[1] > w[0]));
//! ```

use crate::detect::label::Rect;
use crate::detect::{debug_frame, Detector, FrameDetections};
use crate::error::{Error, Result};
use crate::files::names::detect_debug_frame;
use crate::progress::Progress;
use crate::source::timing::TimingReport;
use crate::source::{FrameProblem, FrameSource, Pending, SourceInfo};
use crate::warning::Warning;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The pipeline's own error: what stops a detection run besides its
/// frames' and its sink's errors. It converts into the crate's
/// [`crate::Error`] as [`crate::Error::Stage`] (no file), and
/// [`crate::Error::stage_error`] gives it back typed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    /// The detection workers' thread pool could not be started.
    #[error("cannot start {threads} threads: {message}")]
    Threads {
        /// The threads asked for.
        threads: usize,
        /// What the thread pool's builder said.
        message: String,
    },
    /// A detection worker ended without sending its frame's result (it
    /// panicked).
    #[error("a detection worker stopped unexpectedly")]
    WorkerStopped,
}

impl From<PipelineError> for Error {
    fn from(e: PipelineError) -> Self {
        Error::stage(None, e)
    }
}

/// Where and how often to write debug frames.
#[derive(Debug, Clone)]
pub struct DebugFrames {
    /// The directory the PNG frames are written into (created if needed).
    pub dir: PathBuf,
    /// Every N-th frame read (1 = all).
    pub every: u64,
}

/// Pipeline settings.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    /// Worker threads (1 = everything on the calling thread).
    pub threads: usize,
    /// Write debug frames (the detections drawn on the frame); `None`: none.
    pub debug: Option<DebugFrames>,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        PipelineOptions {
            threads: 1,
            debug: None,
        }
    }
}

/// A frame that was not used, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedFrame {
    /// The frame's number, when known.
    pub frame: Option<u64>,
    /// The file it came from (the image, or the video), when known.
    pub file: Option<PathBuf>,
    /// Why it was not used.
    pub reason: FrameProblem,
}

/// What happened to one frame, delivered in reading order.
#[derive(Debug, Clone)]
pub enum FrameOutcome {
    /// The frame was decoded and searched: its detections.
    Detected(FrameDetections),
    /// The frame could not be used.
    Skipped(SkippedFrame),
}

/// Totals of a run.
#[derive(Debug, Clone, Serialize)]
pub struct RunStats {
    /// The source's facts, as it announced them when opened.
    pub source: SourceInfo,
    /// Frames handed out by the source (decoded or not).
    pub frames_read: u64,
    /// Frames decoded and searched.
    pub frames_detected: u64,
    /// Frames not used (`skipped.len()`).
    pub frames_skipped: u64,
    /// Each frame not used, in reading order.
    pub skipped: Vec<SkippedFrame>,
    /// The timing of the frames detected.
    pub timing: TimingReport,
    /// Debug frames written into [`DebugFrames::dir`].
    pub debug_frames_written: u64,
    /// The source's notes (e.g. timestamps repaired, duplicate frame
    /// numbers).
    pub notes: Vec<Warning>,
    /// The run was stopped on request ([`Progress::cancelled`]) before the
    /// source's end: the totals cover the frames read until then.
    pub cancelled: bool,
}

type WorkResult = Result<(FrameDetections, bool)>;

fn work(p: Pending, detector: &Detector, debug: Option<&DebugFrames>, seq: u64) -> WorkResult {
    let frame = p.resolve()?;
    let write_debug = debug.is_some_and(|d| seq % d.every.max(1) == 0);
    if let (true, Some(d)) = (write_debug, debug) {
        let a = detector.analyse_frame(&frame);
        let img = debug_frame::render(&frame.image, &a);
        crate::files::png::write_png(&detect_debug_frame(&d.dir, frame.frame), &img)?;
        Ok((FrameDetections::from_analysis(&frame, a), true))
    } else {
        Ok((detector.detect_frame(&frame), false))
    }
}

struct Collector<'a> {
    stats: RunStats,
    times: Vec<(u64, f64)>,
    progress: &'a dyn Progress,
}

impl<'a> Collector<'a> {
    fn new(info: &SourceInfo, progress: &'a dyn Progress) -> Self {
        progress.start(info.frames_hint);
        // the frame count, when the source knows it: no doubling (a hint,
        // bounded like the tracker's)
        let expected = info.frames_hint.map_or(0, |n| n.min(1 << 22) as usize);
        Collector {
            stats: RunStats {
                source: info.clone(),
                frames_read: 0,
                frames_detected: 0,
                frames_skipped: 0,
                skipped: Vec::new(),
                timing: TimingReport::default(),
                debug_frames_written: 0,
                notes: Vec::new(),
                cancelled: false,
            },
            times: Vec::with_capacity(expected),
            progress,
        }
    }

    /// The run's totals, with the timing of the frames delivered and the
    /// source's notes.
    fn finish(self, source: &dyn FrameSource) -> RunStats {
        self.progress.finish();
        let mut stats = self.stats;
        stats.timing = TimingReport::from_times(self.times, source.info().nominal_fps);
        stats.notes = source.notes();
        stats
    }

    fn emit(
        &mut self,
        r: WorkResult,
        sink: &mut dyn FnMut(FrameOutcome) -> Result<()>,
    ) -> Result<()> {
        self.progress.advance(1);
        match r {
            Ok((d, dbg)) => {
                self.stats.frames_detected += 1;
                self.stats.debug_frames_written += dbg as u64;
                self.times.push((d.frame, d.time_s));
                sink(FrameOutcome::Detected(d))
            }
            Err(Error::Frame {
                path,
                frame,
                problem,
            }) => {
                let s = SkippedFrame {
                    frame: Some(frame),
                    file: Some(path),
                    reason: problem,
                };
                self.progress
                    .note(&format!("skipped frame {frame}: {}", s.reason));
                self.stats.frames_skipped += 1;
                self.stats.skipped.push(s.clone());
                sink(FrameOutcome::Skipped(s))
            }
            Err(e) => Err(e),
        }
    }
}

/// The detection workers for `threads` threads: built once per process and
/// reused by every run (a batch analyses recording after recording). A new
/// pool per recording would start new threads each time, and glibc gives
/// new threads new malloc arenas: measured, a batch of 16 1080p recordings
/// grew from 102 to 160 MB peak that way, and stays at 102 MB with the pool
/// reused.
fn worker_pool(threads: usize) -> Result<std::sync::Arc<rayon::ThreadPool>> {
    use std::sync::{Arc, Mutex, OnceLock};
    type Pools = Vec<(usize, Arc<rayon::ThreadPool>)>;
    static POOLS: OnceLock<Mutex<Pools>> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(n, _)| *n == threads) {
        return Ok(Arc::clone(p));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("modecap-detect-{i}"))
        .build()
        .map_err(|e| PipelineError::Threads {
            threads,
            message: e.to_string(),
        })?;
    let pool = Arc::new(pool);
    pools.push((threads, Arc::clone(&pool)));
    Ok(pool)
}

/// Run detection over a whole source, delivering each frame's outcome to
/// `sink` in reading order.
pub fn run_detection(
    source: &mut dyn FrameSource,
    detector: &Detector,
    opts: &PipelineOptions,
    progress: &dyn Progress,
    sink: &mut dyn FnMut(FrameOutcome) -> Result<()>,
) -> Result<RunStats> {
    let mut c = Collector::new(source.info(), progress);
    let debug = opts.debug.as_ref();
    if opts.threads <= 1 {
        let mut seq = 0u64;
        while let Some(p) = source.next_pending() {
            if progress.cancelled() {
                c.stats.cancelled = true;
                break;
            }
            c.stats.frames_read += 1;
            let r = work(p, detector, debug, seq);
            seq += 1;
            c.emit(r, sink)?;
        }
    } else {
        let pool = worker_pool(opts.threads)?;
        let max_in_flight = 2 * opts.threads;
        let (tx, rx) = std::sync::mpsc::channel::<(u64, WorkResult)>();
        let mut result: Result<()> = Ok(());
        pool.in_place_scope(|s| {
            let mut seq = 0u64;
            let mut next_emit = 0u64;
            let mut buffer: BTreeMap<u64, WorkResult> = BTreeMap::new();
            let mut exhausted = false;
            loop {
                while !exhausted && seq - next_emit < max_in_flight as u64 {
                    if progress.cancelled() {
                        c.stats.cancelled = true;
                        exhausted = true;
                        break;
                    }
                    match source.next_pending() {
                        Some(p) => {
                            c.stats.frames_read += 1;
                            let tx = tx.clone();
                            let k = seq;
                            s.spawn(move |_| {
                                let r = work(p, detector, debug, k);
                                let _ = tx.send((k, r));
                            });
                            seq += 1;
                        }
                        None => exhausted = true,
                    }
                }
                if next_emit == seq {
                    break;
                }
                let Ok((k, r)) = rx.recv() else {
                    result = Err(PipelineError::WorkerStopped.into());
                    break;
                };
                buffer.insert(k, r);
                while let Some(r) = buffer.remove(&next_emit) {
                    next_emit += 1;
                    if result.is_ok() {
                        result = c.emit(r, sink);
                    }
                }
                if result.is_err() {
                    // stop reading; let the frames in flight finish
                    exhausted = true;
                }
            }
        });
        result?;
    }
    Ok(c.finish(source))
}

/// A consumer of [`run_windowed`]: says where to look in each frame (from
/// what it has seen so far) and takes each frame's outcome.
pub trait WindowedConsumer {
    /// Where to look in frame `frame`; None: the whole frame.
    fn windows(&self, frame: u64) -> Option<Vec<Rect>>;
    /// The outcome of the frame just detected (or skipped).
    fn consume(&mut self, outcome: FrameOutcome) -> Result<()>;
}

/// Sequential detection that looks only where `consumer` says, frame by
/// frame (a tracker's search windows around its predictions): each frame
/// depends on the outcome of the one before, so nothing runs in parallel.
pub fn run_windowed(
    source: &mut dyn FrameSource,
    detector: &Detector,
    progress: &dyn Progress,
    consumer: &mut dyn WindowedConsumer,
) -> Result<RunStats> {
    let mut c = Collector::new(source.info(), progress);
    while let Some(p) = source.next_pending() {
        if progress.cancelled() {
            c.stats.cancelled = true;
            break;
        }
        c.stats.frames_read += 1;
        let r = p.resolve().map(|frame| {
            let d = match consumer.windows(frame.frame) {
                Some(rects) => detector.detect_in_windows(&frame, &rects),
                None => detector.detect_frame(&frame),
            };
            (d, false)
        });
        c.emit(r, &mut |o| consumer.consume(o))?;
    }
    Ok(c.finish(source))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pipeline_error_keeps_its_text_and_comes_back_typed() {
        let e: Error = PipelineError::Threads {
            threads: 4,
            message: "no memory".into(),
        }
        .into();
        assert_eq!(e.to_string(), "cannot start 4 threads: no memory");
        assert_eq!(
            e.stage_error::<PipelineError>(),
            Some(&PipelineError::Threads {
                threads: 4,
                message: "no memory".into()
            })
        );
        let e: Error = PipelineError::WorkerStopped.into();
        assert_eq!(e.to_string(), "a detection worker stopped unexpectedly");
        assert!(e.path().is_none());
    }

    /// Runs share their workers: the same pool (the same threads, so no
    /// new malloc arenas) for the same thread count, another for another.
    #[test]
    fn worker_pools_are_reused() {
        let (Ok(a), Ok(b), Ok(c)) = (worker_pool(3), worker_pool(3), worker_pool(2)) else {
            panic!("cannot start threads");
        };
        assert!(std::sync::Arc::ptr_eq(&a, &b));
        assert!(!std::sync::Arc::ptr_eq(&a, &c));
        assert_eq!(a.current_num_threads(), 3);
    }
}
