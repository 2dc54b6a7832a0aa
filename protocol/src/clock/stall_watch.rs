//! The stalls the clock detected, as one owned part: since when each stalled agent has
//! been silent, and the wall time lost to stalls that ended. Whether an agent is
//! stalled is the clock core's rule (`find_stalls`, by mode); this part keeps the
//! account.

use crate::time::Nanos;

/// See the module's comment.
#[derive(Clone, Debug)]
pub(super) struct StallWatch {
    /// When each stalled agent's silence began.
    began: Vec<Option<Nanos>>,
    /// Wall time of the stalls that ended (ns).
    ended_ns: u64,
}

impl StallWatch {
    pub fn new(agents: usize) -> Self {
        StallWatch {
            began: vec![None; agents],
            ended_ns: 0,
        }
    }

    pub fn is_stalled(&self, j: usize) -> bool {
        self.began[j].is_some()
    }

    /// Agent j has been silent since `since`: a stall.
    pub fn begin(&mut self, j: usize, since: Nanos) {
        self.began[j] = Some(since);
    }

    /// Agent j's stall, if it had one, ends at `now` (it spoke, or it left the
    /// roster): how long it lasted (ns).
    pub fn end(&mut self, j: usize, now: Nanos) -> Option<u64> {
        let since = self.began[j].take()?;
        let lasted = now.since(since);
        self.ended_ns += lasted;
        Some(lasted)
    }

    /// The wall time lost to stalls up to `at`, those still going then included (ns).
    pub fn lost_ns(&self, at: Nanos) -> u64 {
        let ongoing: u64 = (self.began.iter().flatten())
            .map(|since| at.since(*since))
            .sum();
        self.ended_ns + ongoing
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_stall_lasts_from_the_silence_to_its_end_and_ongoing_ones_count_at_the_end() {
        let mut s = StallWatch::new(3);
        assert_eq!(s.end(0, at(5 * MS)), None, "no stall, nothing ends");
        s.begin(0, at(100 * MS));
        s.begin(2, at(300 * MS));
        assert!(s.is_stalled(0) && !s.is_stalled(1));
        assert_eq!(s.end(0, at(250 * MS)), Some(150 * MS));
        assert!(!s.is_stalled(0));
        assert_eq!(
            s.lost_ns(at(400 * MS)),
            150 * MS + 100 * MS,
            "agent 2's still going"
        );
    }
}
