//! A realtime run with every kind of timing fault, on the fake clock of `common`, and
//! its journal replayed: the rows must be the run's, bit for bit.

use crate::common::*;
use swarmrt_protocol::journal::Record;
use swarmrt_protocol::*;
use swarmrt_scenario::{init, Mode, Scenario};

/// A small deterministic generator (the test needs no statistics, only variety).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % n
    }
}

/// What happens to the agents, by tick.
#[derive(Clone, Copy, Default)]
struct Faults {
    /// Per cent of answers that miss the next tick.
    late: u64,
    /// Per cent of ticks an agent sleeps through.
    oversleep: u64,
    /// Per cent of takes whose every answer a full queue drops (never two in a row of
    /// one agent: the next answer tells of one such take, not of two).
    lost: u64,
    /// (agent, tick): that agent's answers to this tick and to its next take are all
    /// dropped, two takes in a row the clock cannot know of.
    lost_twice: Option<(usize, u64)>,
    /// (agent, tick killed by the scenario, tick its new process takes).
    respawn: Option<(usize, u64)>,
    /// (agent, from tick, ticks cut off).
    partition: Option<(usize, u64, u64)>,
}

/// 100 steps of `agents` agents, with these kills (agent, time).
fn long_scenario(agents: usize, kills: &[(usize, f64)]) -> Scenario {
    let mut s = scenario(agents, &[]);
    s.duration = 2.0;
    s.kills = kills
        .iter()
        .map(|&(agent, at)| swarmrt_scenario::Kill { agent, at })
        .collect();
    s.validate().unwrap();
    s
}

/// Runs `s` in realtime with `faults`, seeded by `seed`, to its end.
fn run(s: Scenario, faults: Faults, seed: u64) -> Swarm {
    let mut rng = Lcg(seed);
    let mut swarm = Swarm::new(s.clone(), Mode::Realtime);
    let initial = init::initial_state(&s).unwrap();
    swarm.announce(0..s.agents);
    // Answers on their way: (arrival, sample). One agent's arrive in the order it sent
    // them, as over iceoryx2 and a bridge.
    let mut late: Vec<(Nanos, StateSample)> = Vec::new();
    let mut last_arrival = vec![Nanos::ZERO; s.agents];
    // Whether the agent's last take lost its answers, and how many more to lose.
    let mut lost_last = vec![false; s.agents];
    let mut lose_next = vec![0u32; s.agents];
    loop {
        // Stable: one agent's samples keep their order.
        late.sort_by_key(|(t, _)| *t);
        while late.first().is_some_and(|(t, _)| *t <= swarm.now) {
            let (t, w) = late.remove(0);
            swarm.clock.on_state(w, t);
        }
        match swarm.poll() {
            Poll::Done => break,
            Poll::Wait { until } => {
                let next = late.first().map_or(until, |(t, _)| until.min(*t));
                swarm.now = swarm.now.max(next);
            }
            Poll::FindDead { .. } => swarm.now += MS,
            Poll::Publish { at } => {
                swarm.now = swarm.now.max(at.unwrap_or(Nanos::ZERO));
                let header = swarm.publish();
                if header.flags & TICK_STOP != 0 {
                    continue;
                }
                let k = header.step;
                if let Some((j, at)) = faults.respawn {
                    if k == at && swarm.agents[j].is_none() {
                        swarm.agents[j] = Some(Swarm::agent(&s, initial[j], j, true));
                    }
                }
                if let Some((j, from, _)) = faults.partition {
                    if k == from {
                        let cut = Control::Partitioned { agent: j as u32 };
                        swarm.clock.on_control(cut, swarm.now);
                    }
                }
                let (header, entries) = swarm.tick.clone().unwrap();
                for (j, last) in last_arrival.iter_mut().enumerate() {
                    let cut = faults
                        .partition
                        .is_some_and(|(a, from, n)| a == j && (from..from + n).contains(&k));
                    if cut || rng.below(100) < faults.oversleep {
                        continue;
                    }
                    let Some(agent) = swarm.agents[j].as_mut() else {
                        continue;
                    };
                    restart_if_cut_off(agent, &entries);
                    let woke = swarm.now + 100_000;
                    agent.on_tick(&header, entries.clone(), woke, &mut || woke + 50_000);
                    if faults.lost_twice == Some((j, k)) {
                        lose_next[j] = 2;
                    }
                    let lose = if lose_next[j] > 0 {
                        lose_next[j] -= 1;
                        true
                    } else {
                        !lost_last[j] && rng.below(100) < faults.lost
                    };
                    lost_last[j] = lose;
                    if lose {
                        agent.outbox().clear();
                        continue;
                    }
                    let arrive = if rng.below(100) < faults.late {
                        // Past the next tick, sometimes past two.
                        swarm.now + DT + DT / 2 + rng.below(2) * DT
                    } else {
                        woke + 60_000
                    }
                    .max(*last);
                    *last = arrive;
                    for mut w in agent.outbox().drain(..) {
                        w.t_sent_ns = (arrive - 1_000).as_ns();
                        late.push((arrive, w));
                    }
                }
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    // Answers still on their way after the stop tick: no input of the run.
    for (t, w) in late {
        swarm.clock.on_state(w, t);
    }
    swarm.collect();
    swarm
}

fn count(swarm: &Swarm, what: fn(&Record) -> bool) -> usize {
    swarm.journal.iter().filter(|r| what(r)).count()
}

#[test]
fn a_clean_realtime_run_journals_nothing_and_replays_to_the_model() {
    let s = long_scenario(5, &[]);
    let swarm = run(s.clone(), Faults::default(), 1);
    assert!(swarm.clock.completed());
    assert!(
        matches!(
            swarm.journal[..],
            [Record::End {
                ticks: 101,
                rows: 101
            }]
        ),
        "{:?}",
        swarm.journal
    );
    assert_eq!(swarm.replayed(), reference(&s));
    assert_eq!(swarm.rows, reference(&s));
}

#[test]
fn late_and_overslept_answers_replay_bit_for_bit() {
    for seed in 1..=4 {
        let s = long_scenario(6, &[]);
        let faults = Faults {
            late: 15,
            oversleep: 10,
            ..Faults::default()
        };
        let swarm = run(s.clone(), faults, seed);
        assert!(swarm.clock.completed());
        let stale = count(&swarm, |r| matches!(r, Record::Entry { .. }));
        let skips = count(&swarm, |r| matches!(r, Record::Skip { .. }));
        assert!(stale > 10 && skips > 10, "{stale} stale, {skips} skips");
        assert_ne!(swarm.rows, reference(&s), "the misses changed the run");
        swarm.assert_replays();
    }
}

#[test]
fn a_take_whose_every_answer_was_dropped_replays_bit_for_bit() {
    for seed in 1..=4 {
        let s = long_scenario(6, &[]);
        let faults = Faults {
            late: 10,
            oversleep: 20,
            lost: 15,
            ..Faults::default()
        };
        let swarm = run(s.clone(), faults, seed);
        assert!(swarm.clock.completed());
        // The clock heard of each such take from the answer after it.
        assert_eq!(count(&swarm, |r| matches!(r, Record::Lost { .. })), 0);
        assert_ne!(swarm.rows, reference(&s), "the losses changed the run");
        swarm.assert_replays();
    }
}

#[test]
fn two_takes_in_a_row_without_an_answer_are_journalled_and_refused() {
    let s = long_scenario(6, &[]);
    let faults = Faults {
        lost_twice: Some((3, 20)),
        ..Faults::default()
    };
    let swarm = run(s, faults, 5);
    assert!(swarm.clock.completed());
    let lost: Vec<&Record> = swarm
        .journal
        .iter()
        .filter(|r| matches!(r, Record::Lost { .. }))
        .collect();
    // Ticks 20 and 21 lost every answer: the answer to 22 names 21, and counts 20.
    assert_eq!(
        lost,
        [&Record::Lost {
            tick: 21,
            agent: 3,
            count: 1
        }]
    );
    let e = swarm.try_replay().unwrap_err();
    assert!(
        matches!(
            e,
            replay::ReplayError::Lost {
                agent: 3,
                tick: 21,
                count: 1
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("never heard of"), "{e}");
}

#[test]
fn kills_respawns_and_a_host_cut_off_replay_bit_for_bit() {
    let s = long_scenario(6, &[(2, 0.3)]);
    let faults = Faults {
        late: 10,
        oversleep: 5,
        respawn: Some((2, 40)),
        partition: Some((4, 60, 8)),
        ..Faults::default()
    };
    let swarm = run(s, faults, 7);
    assert!(swarm.clock.completed());
    let has = |what: fn(&Record) -> bool| count(&swarm, what) > 0;
    assert!(has(|r| matches!(r, Record::Spawn { agent: 2, .. })));
    assert!(has(|r| matches!(r, Record::Take { agent: 4, .. })));
    assert!(has(|r| matches!(
        r,
        Record::Flags {
            agent: 4,
            partitioned: true,
            ..
        }
    )));
    assert!(has(|r| matches!(
        r,
        Record::Row {
            agent: 2,
            written: false,
            ..
        }
    )));
    let report = swarm.clock.report("r");
    assert_eq!(report.faults.rejoins, 2, "{:?}", report.faults);
    swarm.assert_replays();
}
