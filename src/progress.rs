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

/// A request to stop a long computation, shared between threads.
///
/// The computations that have no [`Progress`] to ask (modal
/// identification, the simulator, the twin's renderer) read the token that
/// is *current on their thread*: [`Cancel::scope`] makes a token current
/// for one call, and [`cancel_requested`] reads it. Inner loops (a fit's
/// iterations, a stabilization diagram's model orders, the integrator's
/// steps, the frames to render) stop early once it is set, and the call's
/// entry point then returns its stage's `Cancelled` error: a cancelled call
/// never returns a number. Without a current token nothing is ever
/// cancelled.
///
/// ```
/// use modecap::progress::{cancel_requested, Cancel};
/// let token = Cancel::new();
/// assert!(!token.scope(cancel_requested));
/// token.cancel();
/// assert!(token.scope(cancel_requested));
/// assert!(!cancel_requested()); // outside the scope: no token
/// ```
#[derive(Debug, Clone, Default)]
pub struct Cancel(std::sync::Arc<std::sync::atomic::AtomicBool>);

thread_local! {
    static CURRENT: std::cell::RefCell<Option<Cancel>> = const { std::cell::RefCell::new(None) };
}

impl Cancel {
    /// A token not (yet) cancelled.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask every computation that reads this token to stop.
    pub fn cancel(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }

    /// Has [`Cancel::cancel`] been called?
    pub(crate) fn is_cancelled(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Run `f` on this thread with this token current (the previous one is
    /// restored afterwards, also when `f` panics).
    pub fn scope<T>(&self, f: impl FnOnce() -> T) -> T {
        struct Restore(Option<Cancel>);
        impl Drop for Restore {
            fn drop(&mut self) {
                let previous = self.0.take();
                CURRENT.with(|c| *c.borrow_mut() = previous);
            }
        }
        let previous = CURRENT.with(|c| c.borrow_mut().replace(self.clone()));
        let _restore = Restore(previous);
        f()
    }

    /// The token current on this thread, to hand to worker threads.
    pub(crate) fn current() -> Option<Cancel> {
        CURRENT.with(|c| c.borrow().clone())
    }
}

/// Has the token current on this thread (see [`Cancel::scope`]) been
/// cancelled? False where there is none.
pub fn cancel_requested() -> bool {
    CURRENT.with(|c| c.borrow().as_ref().is_some_and(Cancel::is_cancelled))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scope_makes_its_token_current_and_restores_the_previous_one() {
        let outer = Cancel::new();
        let inner = Cancel::new();
        inner.cancel();
        outer.scope(|| {
            assert!(!cancel_requested());
            assert!(inner.scope(cancel_requested));
            assert!(!cancel_requested(), "the outer token is current again");
            let r = std::panic::catch_unwind(|| inner.scope(|| panic!("inside")));
            assert!(r.is_err());
            assert!(!cancel_requested(), "restored after a panic too");
        });
        assert!(Cancel::current().is_none());
    }

    #[test]
    fn a_token_is_cancelled_from_another_thread() {
        let token = Cancel::new();
        let remote = token.clone();
        std::thread::spawn(move || remote.cancel()).join().unwrap();
        assert!(token.scope(cancel_requested));
        // the token is per thread: a thread without a scope sees none
        let seen = token.scope(|| std::thread::spawn(cancel_requested).join().unwrap());
        assert!(!seen);
    }
}
