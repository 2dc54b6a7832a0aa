//! Whether a run directory explains every row it lacks: an agent of the roster has a
//! row at every step, or events.jsonl says why not (a `rows_lost` event), and an agent
//! out of the roster has none. Tests and the chaos soak hold every run to it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use swarmrt_scenario::InputError;

use crate::event::{read_events, Change, Event, EventRecord};
use crate::schema::read_trajectories;

/// A row the record does not account for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unexplained {
    /// Agent `agent` was in the roster at `step` but has no row, and no event says so.
    Missing { agent: usize, step: u64 },
    /// Agent `agent` has a row at `step`, though it was out of the roster.
    Extra { agent: usize, step: u64 },
}

/// The rows of the run in `dir` that nothing explains, in step order (at most `limit`).
pub fn unexplained_rows(dir: &Path, limit: usize) -> Result<Vec<Unexplained>, InputError> {
    let rows = read_trajectories(&dir.join("trajectories.csv"))?;
    let events = read_events(&dir.join("events.jsonl"))?;
    let agents = crate::read_summary(dir)?.agents;
    let mut have: BTreeSet<(u64, u32)> = BTreeSet::new();
    let mut last = None;
    for r in &rows {
        have.insert((r.step, r.id));
        last = last.max(Some(r.step));
    }
    Ok(audit(agents, last, &have, &events, limit))
}

/// [`unexplained_rows`] on what was read: `have` holds (step, agent) of every row.
fn audit(
    agents: usize,
    last: Option<u64>,
    have: &BTreeSet<(u64, u32)>,
    events: &[EventRecord],
    limit: usize,
) -> Vec<Unexplained> {
    // Per agent, the steps at which it left and joined the roster, and its lost rows.
    let mut changes: BTreeMap<usize, Vec<(u64, bool)>> = BTreeMap::new();
    let mut lost: BTreeSet<(u64, usize)> = BTreeSet::new();
    for e in events {
        match &e.event {
            Event::RosterChange {
                agent,
                change,
                step,
                ..
            } => changes
                .entry(*agent)
                .or_default()
                .push((*step, *change == Change::Joined)),
            Event::StartupTimeout { missing } => {
                for a in missing {
                    changes.entry(*a).or_default().push((0, false));
                }
            }
            Event::RowsLost { agent, step, rows } => {
                lost.extend((*step..step + rows).map(|s| (s, *agent)));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    let Some(last) = last else {
        return out;
    };
    for agent in 0..agents {
        let mut marks = changes.remove(&agent).unwrap_or_default();
        marks.sort();
        let mut marks = marks.into_iter().peekable();
        let mut in_roster = true;
        for step in 0..=last {
            while let Some((_, joined)) = marks.next_if(|(s, _)| *s <= step) {
                in_roster = joined;
            }
            let row = have.contains(&(step, agent as u32));
            let found = match (in_roster, row) {
                (true, false) if !lost.contains(&(step, agent)) => {
                    Some(Unexplained::Missing { agent, step })
                }
                (false, true) => Some(Unexplained::Extra { agent, step }),
                _ => None,
            };
            out.extend(found);
            if out.len() >= limit {
                return out;
            }
        }
    }
    out.sort_by_key(|u| match u {
        Unexplained::Missing { agent, step } | Unexplained::Extra { agent, step } => {
            (*step, *agent)
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(event: Event) -> EventRecord {
        EventRecord::new(event, 0.02, 0)
    }

    fn rows(n: u32, steps: std::ops::RangeInclusive<u64>) -> BTreeSet<(u64, u32)> {
        steps.flat_map(|s| (0..n).map(move |a| (s, a))).collect()
    }

    #[test]
    fn a_full_record_explains_itself() {
        assert!(audit(3, Some(10), &rows(3, 0..=10), &[], 99).is_empty());
    }

    #[test]
    fn a_missing_row_is_explained_by_an_event_or_a_roster_change() {
        let mut have = rows(3, 0..=10);
        // Agent 1 lost rows 4 and 5; agent 2 left at 7 and joined again at 9.
        have.remove(&(4, 1));
        have.remove(&(5, 1));
        have.remove(&(7, 2));
        have.remove(&(8, 2));
        let left = |step, change| {
            rec(Event::RosterChange {
                agent: 2,
                change,
                step,
                epoch: 0,
                live: 0,
            })
        };
        let events = [
            rec(Event::RowsLost {
                agent: 1,
                step: 4,
                rows: 2,
            }),
            left(7, Change::Left),
            left(9, Change::Joined),
        ];
        assert!(audit(3, Some(10), &have, &events, 99).is_empty());
        // Without the event, agent 1's rows are missing; without the rejoin, agent 2's
        // rows from 9 on are extra.
        assert_eq!(
            audit(3, Some(10), &have, &events[1..2], 99),
            [
                Unexplained::Missing { agent: 1, step: 4 },
                Unexplained::Missing { agent: 1, step: 5 },
                Unexplained::Extra { agent: 2, step: 9 },
                Unexplained::Extra { agent: 2, step: 10 },
            ]
        );
    }
}
