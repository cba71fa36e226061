//! Cooperative cancellation of CPU work: a cheap, clonable token that long
//! loops check once per block of work.
//!
//! A [`Cancel`] is cancelled explicitly ([`Cancel::cancel`]), by a
//! [`CancelOnDrop`] guard going out of scope (the server holds one in the
//! future that awaits the work, so a client that goes away stops it), or by
//! its deadline passing. Work calls [`Cancel::check`] between blocks (a few
//! million DP cells, one hit, one motion) and returns [`Cancelled`] when it
//! fails: the check is one relaxed atomic load, plus one read of the
//! monotonic clock when the token has a deadline, so it costs nothing next to
//! a block. [`Every`] counts small units of work (cells) and checks once per
//! budget, for loops whose steps are tiny.
//!
//! [`Cancel::never`] is the token of work nobody cancels (the CLI, tests):
//! it holds no allocation and its checks always pass.
//!
//! **Architecture invariant**: this module knows nothing of the engine or
//! HTTP; core code (`templates`, `index`) takes a `&Cancel` and returns
//! [`Cancelled`], which the engine maps to its own error.

use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Why work was stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    /// [`Cancel::cancel`] was called.
    Requested,
    /// The [`CancelOnDrop`] guard was dropped: nobody waits for the result
    /// any more (the client went away or the request timed out).
    Abandoned,
    /// The token's deadline passed.
    Deadline,
}

impl Reason {
    fn code(self) -> u8 {
        match self {
            Reason::Requested => 1,
            Reason::Abandoned => 2,
            Reason::Deadline => 3,
        }
    }

    fn from_code(c: u8) -> Option<Reason> {
        match c {
            1 => Some(Reason::Requested),
            2 => Some(Reason::Abandoned),
            3 => Some(Reason::Deadline),
            _ => None,
        }
    }
}

/// The error of a failed [`Cancel::check`]: the work was stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
#[error("{}", match .reason {
    Reason::Requested => "the work was cancelled",
    Reason::Abandoned => "nobody waits for the result any more (the client went away or timed out)",
    Reason::Deadline => "the deadline passed",
})]
pub struct Cancelled {
    /// Why.
    pub reason: Reason,
}

#[derive(Debug)]
struct Inner {
    /// 0 while running, else the [`Reason`] code of the first cancellation.
    state: AtomicU8,
    deadline: Option<Instant>,
}

/// A cancellation token (module docs). Clones share the same state.
#[derive(Debug, Clone, Default)]
pub struct Cancel {
    inner: Option<Arc<Inner>>,
}

impl Cancel {
    /// A token that is never cancelled (no allocation; checks always pass).
    pub const fn never() -> Cancel {
        Cancel { inner: None }
    }

    /// A token without a deadline, cancelled only explicitly or by a guard.
    pub fn new() -> Cancel {
        Cancel::make(None)
    }

    /// A token that also cancels itself at `deadline`.
    pub fn with_deadline(deadline: Instant) -> Cancel {
        Cancel::make(Some(deadline))
    }

    /// A token that cancels itself `timeout` from now (`None`: no deadline).
    pub fn with_timeout(timeout: Option<Duration>) -> Cancel {
        // A timeout too long for an Instant is no deadline at all.
        Cancel::make(timeout.and_then(|t| Instant::now().checked_add(t)))
    }

    fn make(deadline: Option<Instant>) -> Cancel {
        Cancel {
            inner: Some(Arc::new(Inner {
                state: AtomicU8::new(0),
                deadline,
            })),
        }
    }

    /// The deadline, if any.
    pub fn deadline(&self) -> Option<Instant> {
        self.inner.as_ref().and_then(|i| i.deadline)
    }

    /// Cancels the token (and every clone). Idempotent: the first reason
    /// sticks.
    pub fn cancel(&self) {
        self.cancel_for(Reason::Requested);
    }

    fn cancel_for(&self, reason: Reason) {
        if let Some(i) = &self.inner {
            let _ =
                i.state
                    .compare_exchange(0, reason.code(), Ordering::Relaxed, Ordering::Relaxed);
        }
    }

    /// Why the token was cancelled, or `None` while it runs (the deadline
    /// is checked too).
    pub fn reason(&self) -> Option<Reason> {
        self.check().err().map(|c| c.reason)
    }

    /// `true` once the token is cancelled (or its deadline has passed).
    pub fn is_cancelled(&self) -> bool {
        self.check().is_err()
    }

    /// `Err` once the token is cancelled or past its deadline: one relaxed
    /// atomic load, plus a clock read when there is a deadline. Call it once
    /// per block of work, not per cell.
    #[inline]
    pub fn check(&self) -> Result<(), Cancelled> {
        let Some(i) = &self.inner else {
            return Ok(());
        };
        if let Some(reason) = Reason::from_code(i.state.load(Ordering::Relaxed)) {
            return Err(Cancelled { reason });
        }
        if let Some(d) = i.deadline {
            if Instant::now() >= d {
                self.cancel_for(Reason::Deadline);
                // a concurrent cancellation may have won: report the first
                let reason =
                    Reason::from_code(i.state.load(Ordering::Relaxed)).unwrap_or(Reason::Deadline);
                return Err(Cancelled { reason });
            }
        }
        Ok(())
    }

    /// A guard that cancels this token (reason [`Reason::Abandoned`]) when
    /// dropped, unless [`CancelOnDrop::disarm`]ed first.
    pub fn on_drop(&self) -> CancelOnDrop {
        CancelOnDrop {
            cancel: Some(self.clone()),
        }
    }

    /// A counter that checks this token once per `budget` units of work
    /// ([`Every::tick`]).
    pub fn every(&self, budget: u64) -> Every<'_> {
        Every {
            cancel: self,
            budget: budget.max(1),
            left: budget.max(1),
        }
    }

    /// `true` for [`Cancel::never`] (callers may then skip the blocking
    /// that checks need).
    pub fn is_never(&self) -> bool {
        self.inner.is_none()
    }
}

/// Cancels its token when dropped ([`Cancel::on_drop`]).
#[derive(Debug)]
#[must_use = "the token is cancelled as soon as the guard is dropped"]
pub struct CancelOnDrop {
    cancel: Option<Cancel>,
}

impl CancelOnDrop {
    /// Lets the token live on: dropping the guard no longer cancels it.
    pub fn disarm(mut self) {
        self.cancel = None;
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(c) = self.cancel.take() {
            c.cancel_for(Reason::Abandoned);
        }
    }
}

/// Checks a token once per budget of small work units ([`Cancel::every`]).
#[derive(Debug)]
pub struct Every<'a> {
    cancel: &'a Cancel,
    budget: u64,
    left: u64,
}

impl Every<'_> {
    /// Counts `work` units; checks the token when the budget is used up.
    #[inline]
    pub fn tick(&mut self, work: u64) -> Result<(), Cancelled> {
        if work < self.left {
            self.left -= work;
            return Ok(());
        }
        self.left = self.budget;
        self.cancel.check()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_is_never_cancelled() {
        let c = Cancel::never();
        c.cancel();
        assert!(c.check().is_ok());
        assert!(c.is_never());
        drop(c.on_drop());
        assert!(!c.is_cancelled());
    }

    #[test]
    fn clones_share_the_state_and_the_first_reason_sticks() {
        let c = Cancel::new();
        let d = c.clone();
        assert!(d.check().is_ok());
        drop(c.on_drop());
        assert_eq!(d.reason(), Some(Reason::Abandoned));
        c.cancel();
        assert_eq!(
            d.check(),
            Err(Cancelled {
                reason: Reason::Abandoned
            })
        );
    }

    #[test]
    fn a_disarmed_guard_does_not_cancel() {
        let c = Cancel::new();
        c.on_drop().disarm();
        assert!(c.check().is_ok());
    }

    #[test]
    fn the_deadline_cancels() {
        let c = Cancel::with_timeout(Some(Duration::from_millis(20)));
        assert!(c.check().is_ok());
        std::thread::sleep(Duration::from_millis(30));
        assert_eq!(c.reason(), Some(Reason::Deadline));
        assert!(Cancel::with_timeout(Some(Duration::MAX)).check().is_ok());
        assert!(Cancel::with_timeout(None).deadline().is_none());
    }

    #[test]
    fn every_checks_once_per_budget() {
        let c = Cancel::new();
        let mut e = c.every(10);
        assert!(e.tick(9).is_ok());
        c.cancel();
        // still within the budget: not checked yet
        assert!(e.tick(0).is_ok());
        assert!(e.tick(1).is_err());
        assert!(e.tick(100).is_err());
    }
}
