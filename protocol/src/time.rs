//! The cores' time.
//!
//! A moment is a [`Nanos`]: nanoseconds of CLOCK_MONOTONIC, which every process of a
//! machine shares (a shell reads it with `swarmrt_runtime::wire::now`; a fake-clock test
//! counts its own). A span between two moments is a `u64` of nanoseconds named `…_ns`,
//! or a `Duration` where it is a setting ([`crate::Timeouts`]). The wire records and
//! the files keep their stamps as `u64` nanoseconds (`t_sent_ns`, `wall_ns`): they are
//! plain data shared with other processes; a core turns a stamp into a moment where it
//! reads one.

use std::ops::{Add, AddAssign, Sub};
use std::time::Duration;

/// A moment on the cores' clock (see the module's comment).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Nanos(u64);

impl Nanos {
    pub const ZERO: Nanos = Nanos(0);
    /// Later than any moment of a run: never.
    pub const NEVER: Nanos = Nanos(u64::MAX);

    pub const fn from_ns(ns: u64) -> Nanos {
        Nanos(ns)
    }

    /// The moment as nanoseconds, for a wire record or a file.
    pub const fn as_ns(self) -> u64 {
        self.0
    }

    /// The nanoseconds from `earlier` to this moment (0 if `earlier` is later).
    pub const fn since(self, earlier: Nanos) -> u64 {
        self.0.saturating_sub(earlier.0)
    }
}

/// `span_ns` nanoseconds later (never past [`Nanos::NEVER`]).
impl Add<u64> for Nanos {
    type Output = Nanos;
    fn add(self, span_ns: u64) -> Nanos {
        Nanos(self.0.saturating_add(span_ns))
    }
}

impl AddAssign<u64> for Nanos {
    fn add_assign(&mut self, span_ns: u64) {
        *self = *self + span_ns;
    }
}

/// `d` later (never past [`Nanos::NEVER`]).
impl Add<Duration> for Nanos {
    type Output = Nanos;
    fn add(self, d: Duration) -> Nanos {
        self + crate::timeouts::ns(d)
    }
}

/// `span_ns` nanoseconds earlier (never before [`Nanos::ZERO`]).
impl Sub<u64> for Nanos {
    type Output = Nanos;
    fn sub(self, span_ns: u64) -> Nanos {
        Nanos(self.0.saturating_sub(span_ns))
    }
}

/// The fake clock's moments, for the cores' unit tests.
#[cfg(test)]
pub(crate) mod fake {
    use super::Nanos;

    /// The moment `ns` nanoseconds after the fake clock's zero.
    pub fn at(ns: u64) -> Nanos {
        Nanos::from_ns(ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_saturate_at_both_ends() {
        let t = Nanos::from_ns(5);
        assert_eq!(t + 3, Nanos::from_ns(8));
        assert_eq!(t - 9, Nanos::ZERO);
        assert_eq!(Nanos::NEVER + 1, Nanos::NEVER);
        assert_eq!(t + Duration::from_nanos(2), Nanos::from_ns(7));
        assert_eq!(t.since(Nanos::from_ns(2)), 3);
        assert_eq!(Nanos::from_ns(2).since(t), 0);
    }
}
