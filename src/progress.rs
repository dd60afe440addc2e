//! Progress reporting through a small trait: silent in the library, a
//! terminal bar in the binary. A reporter can also ask the run to stop.
//!
//! ```
//! use modecap::progress::{Progress, Silent};
//! let p = Silent;
//! p.start(Some(10));
//! p.advance(1);
//! assert!(!p.cancelled());
//! ```

/// Receives progress events from long runs (called from the run's thread).
pub trait Progress: Sync {
    /// The run starts; `total` frames if known.
    fn start(&self, _total: Option<u64>) {}
    /// `n` more frames are done.
    fn advance(&self, _n: u64) {}
    /// A message worth showing (e.g. a skipped frame).
    fn note(&self, _message: &str) {}
    /// The run ended.
    fn finish(&self) {}
    /// Should the run stop early?
    fn cancelled(&self) -> bool {
        false
    }
}

/// A reporter that reports nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Progress for Silent {}
