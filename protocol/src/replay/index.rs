//! The journal indexed for a replay: its records by tick and by row, and each agent's
//! skipped ranges.

use std::collections::BTreeMap;

use crate::journal::{Journal, Record};

/// The journal, by tick and by row.
#[derive(Default)]
pub(super) struct Index {
    /// Entries, flags, takes and spawns, by tick.
    pub(super) ticks: BTreeMap<u64, Vec<Record>>,
    /// Per agent, the ranges of ticks [from, to) it skipped, in order.
    pub(super) skips: Vec<Vec<(u64, u64)>>,
    pub(super) rows: BTreeMap<u64, Vec<(u32, bool)>>,
}

impl Index {
    pub(super) fn new(journal: &Journal, agents: usize) -> Self {
        let mut ix = Index {
            skips: vec![Vec::new(); agents],
            ..Default::default()
        };
        for r in &journal.records {
            match *r {
                Record::Skip { tick, agent, count } => {
                    ix.skips[agent as usize].push((tick, tick + count))
                }
                Record::Row {
                    step,
                    agent,
                    written,
                } => ix.rows.entry(step).or_default().push((agent, written)),
                Record::Entry { tick, .. }
                | Record::Flags { tick, .. }
                | Record::Take { tick, .. }
                | Record::Spawn { tick, .. } => ix.ticks.entry(tick).or_default().push(*r),
                // Refused before an index is made (ReplayError::Lost).
                Record::Lost { .. } | Record::End { .. } => {}
            }
        }
        for s in &mut ix.skips {
            s.sort_unstable();
        }
        ix
    }

    pub(super) fn skipped(&self, agent: usize, tick: u64) -> bool {
        let s = &self.skips[agent];
        let i = s.partition_point(|&(from, _)| from <= tick);
        i > 0 && tick < s[i - 1].1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::journal::{Header, FORMAT};

    #[test]
    fn a_tick_is_skipped_inside_a_range_only() {
        let journal = Journal {
            header: Header {
                format: FORMAT,
                scenario_hash: 1,
                seed: 0,
                agents: 2,
                steps: 20,
            },
            records: vec![
                Record::Skip {
                    tick: 9,
                    agent: 1,
                    count: 2,
                },
                Record::Skip {
                    tick: 3,
                    agent: 1,
                    count: 1,
                },
            ],
            ticks: 21,
            rows: 21,
        };
        let ix = Index::new(&journal, 2);
        let skipped: Vec<u64> = (0..21).filter(|&t| ix.skipped(1, t)).collect();
        assert_eq!(skipped, [3, 9, 10]);
        assert!((0..21).all(|t| !ix.skipped(0, t)));
    }
}
