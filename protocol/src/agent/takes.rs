//! The ticks an agent process has taken, which its answers tell the clock, so that a
//! take whose every answer was dropped on the way is still known
//! ([`crate::message::StateSample::prev_tick`]).

/// The ticks a process has taken, as its answers tell them.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Takes {
    /// Ticks taken.
    pub(super) count: u64,
    last: Option<u64>,
    /// The take before the newest (the newest itself before a second one).
    pub(super) prev: u64,
}

impl Takes {
    /// Tick `k` is taken.
    pub(super) fn take(&mut self, k: u64) {
        self.prev = self.last.unwrap_or(k);
        self.last = Some(k);
        self.count += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_take_names_the_one_before_it() {
        let mut t = Takes::default();
        t.take(4);
        assert_eq!(
            (t.count, t.prev),
            (1, 4),
            "the first take is its own previous"
        );
        t.take(9);
        assert_eq!((t.count, t.prev), (2, 4));
        t.take(10);
        assert_eq!((t.count, t.prev), (3, 9));
    }
}
