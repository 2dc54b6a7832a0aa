//! The rules of a step, driven without processes: a [`ClockCore`] and one [`AgentCore`]
//! per agent wired together in memory, on a fake clock that a test moves by hand
//! (`common`); `replay`: runs with timing faults replayed from their journals. One test
//! binary: one link.

mod common;
mod replay;

use common::*;
use swarmrt_agents::Flocking;
use swarmrt_protocol::event::{Change, Detection, Event, Refusal};
use swarmrt_record::Latency;
use swarmrt_scenario::{init, Mode};

use swarmrt_protocol::*;

#[test]
fn the_cores_in_lockstep_step_exactly_like_the_model_loop() {
    for kills in [vec![], vec![(1, 0.04)]] {
        let s = scenario(4, &kills);
        let mut swarm = Swarm::new(s.clone(), Mode::Lockstep);
        swarm.announce(0..4);
        swarm.run_to_end();
        swarm.assert_replays();
        assert!(swarm.clock.completed());
        assert_eq!(swarm.rows, reference(&s), "kills {kills:?}");
    }
}

#[test]
fn start_up_waits_for_every_agent_and_times_out_naming_the_missing() {
    let mut swarm = Swarm::new(scenario(3, &[]), Mode::Lockstep);
    swarm.announce([0, 2].into_iter());
    assert!(matches!(swarm.poll(), Poll::Wait { .. }));
    swarm.now += 61_000 * MS;
    assert_eq!(swarm.poll(), Poll::StartupTimeout { missing: vec![1] });
    assert_eq!(
        swarm.events,
        vec![Event::StartupTimeout { missing: vec![1] }]
    );
    // The agents that did start are told to stop.
    let header = swarm.publish();
    assert_eq!(header.flags, TICK_STOP);
    assert_eq!(swarm.deliver(0, 0), Some(TickReply::Stop));
    assert_eq!(swarm.poll(), Poll::Done);
    assert!(!swarm.clock.completed());
}

#[test]
fn a_stop_during_start_up_ends_the_run_with_a_stop_tick_and_no_rows() {
    let mut swarm = Swarm::new(scenario(3, &[]), Mode::Realtime);
    swarm.announce(0..1);
    assert!(matches!(swarm.poll(), Poll::Wait { .. }));
    swarm.clock.on_control(Control::Stop, swarm.now);
    let header = swarm.publish();
    assert_eq!((header.step, header.flags), (0, TICK_STOP));
    assert_eq!(swarm.deliver(0, 0), Some(TickReply::Stop));
    assert_eq!(swarm.poll(), Poll::Done);
    assert!(swarm.rows.is_empty());
    assert!(!swarm.clock.completed());
    assert_eq!(swarm.clock.report("r").steps_per_s, 0.0);
}

#[test]
fn ticks_are_paced_at_dt_from_the_first() {
    let mut swarm = Swarm::new(scenario(2, &[]), Mode::Realtime);
    swarm.announce(0..2);
    let t0 = swarm.now;
    swarm.publish();
    swarm.deliver_all();
    // Tick 1 is due at t0 + dt: the clock listens until just before, then asks for a
    // precise sleep.
    assert_eq!(
        swarm.poll(),
        Poll::Wait {
            until: t0 + DT - clock::LISTEN_MARGIN_NS
        }
    );
    swarm.now = t0 + DT - clock::LISTEN_MARGIN_NS;
    assert_eq!(swarm.poll(), Poll::Publish { at: Some(t0 + DT) });
}

#[test]
fn a_late_agent_misses_its_deadline_and_its_neighbours_perceive_the_stale_sample() {
    let mut swarm = Swarm::new(scenario(3, &[]), Mode::Realtime);
    swarm.announce(0..3);
    swarm.publish(); // tick 0
    swarm.deliver(0, 10_000);
    swarm.deliver(1, 10_000);
    // Agent 2 is late: nothing from it by the deadline of step 1.
    let deadline = swarm.now + DT;
    assert!(matches!(swarm.poll(), Poll::Wait { until } if until <= deadline));
    swarm.now = deadline;
    let tick1 = swarm.publish();
    assert_eq!(tick1.step, 1);
    assert_eq!(swarm.clock.deadline_misses(), 1);
    assert_eq!(
        swarm.clock.latency().report(&[]).stale_samples,
        1,
        "missed the next tick, not only the budget"
    );
    assert_eq!(
        swarm.events,
        vec![Event::DeadlineMiss { agent: 2, step: 0 }]
    );
    // Tick 1 carries agent 2's step-0 sample: stale, still in the roster.
    let (_, entries) = swarm.tick.clone().unwrap();
    assert_eq!(entries[2].state.step, 0);
    assert!(entries[2].is(flags::ALIVE));
    swarm.deliver(0, 10_000);
    let perceived = swarm.agents[0].as_ref().unwrap().perceived(2, 1).unwrap();
    assert_eq!(
        perceived.step, 0,
        "agent 0 sees the stale sample of step 0 at step 1"
    );
    // Agent 2 overslept tick 0 and answers tick 1 with two steps at once.
    swarm.deliver(2, 10_000);
    assert_eq!(swarm.agents[2].as_ref().unwrap().own().step, 2);
    swarm.deliver(1, 10_000);
    // Its answer settles both ticks: every tick has its step latency.
    assert!(swarm.clock.gathered(2));
    assert_eq!(swarm.clock.latency().stage(Stage::Step).len(), 2);
}

#[test]
fn an_overslept_tick_is_caught_up_on_the_true_path() {
    // Agent 1 never sees tick 1: it answers tick 2 with steps 2 and 3, and ends where
    // an agent that saw every tick ends.
    let s = scenario(2, &[]);
    let mut late = Swarm::new(s.clone(), Mode::Lockstep);
    let mut ontime = Swarm::new(s, Mode::Lockstep);
    for swarm in [&mut late, &mut ontime] {
        swarm.announce(0..2);
        swarm.publish();
        swarm.deliver_all();
    }
    late.publish(); // tick 1
    late.deliver(0, 0);
    // Agent 1 is asleep; in lockstep the clock waits, so give the core agent 1's
    // answer to tick 1 only through the catch-up below.
    let (h1, e1) = late.tick.clone().unwrap();
    let mut h2 = h1;
    h2.step = 2;
    let mut e2 = e1.clone();
    e2[0] = late.clock.tick_entry(0);
    let a1 = late.agents[1].as_mut().unwrap();
    assert_eq!(
        a1.on_tick(&h2, e2.clone(), Nanos::from_ns(5), &mut || Nanos::from_ns(
            6
        )),
        TickReply::Answered
    );
    let steps: Vec<u64> = a1.outbox().drain(..).map(|w| w.state.step).collect();
    assert_eq!(steps, vec![2, 3]);
    // An older tick after that is ignored.
    assert_eq!(
        a1.on_tick(&h1, e1.clone(), Nanos::from_ns(7), &mut || Nanos::from_ns(
            8
        )),
        TickReply::Ignored
    );
    assert_eq!(a1.outbox().drain(..).count(), 0);
}

#[test]
fn a_scheduled_kill_happens_at_the_step_boundary_before_the_tick() {
    // Kill agent 1 at t = 0.04 s: step 2.
    let mut swarm = Swarm::new(scenario(3, &[(1, 0.04)]), Mode::Lockstep);
    swarm.announce(0..3);
    for _ in 0..2 {
        swarm.publish();
        swarm.deliver_all();
    }
    assert!(swarm.kills.is_empty());
    let tick2 = swarm.publish();
    assert_eq!(tick2.step, 2);
    assert_eq!(swarm.kills, vec![(1, 101)]);
    let (_, entries) = swarm.tick.clone().unwrap();
    assert!(!entries[1].is(flags::ALIVE));
    assert_eq!(tick2.epoch, 1);
    assert!(swarm.events.contains(&Event::Kill {
        agent: 1,
        pid: 101,
        step: 2
    }));
    assert!(swarm.events.iter().any(|e| matches!(
        e,
        Event::DeathDetected {
            agent: 1,
            detected_by: Detection::Scheduled,
            step: 2,
            ..
        }
    )));
    // The gather of step 3 does not wait for it.
    swarm.deliver_all();
    assert!(swarm.clock.gathered(3));
    swarm.run_to_end();
    swarm.assert_replays();
    assert!(swarm.rows[&1].iter().any(|f| f.id == 1));
    assert!(swarm.rows[&2].iter().all(|f| f.id != 1));
    assert_eq!(swarm.clock.report("r").faults.kills, 1);
}

#[test]
fn a_death_reported_mid_gather_completes_the_step_without_that_agent() {
    let mut swarm = Swarm::new(scenario(3, &[]), Mode::Lockstep);
    swarm.announce(0..3);
    swarm.publish();
    swarm.deliver(0, 0);
    swarm.deliver(1, 0);
    assert!(!swarm.clock.gathered(1));
    let exited = swarm.now;
    swarm.now += 2 * MS;
    swarm.clock.on_control(
        Control::Dead {
            agent: 2,
            pid: 102,
            exited_ns: exited.as_ns(),
        },
        swarm.now,
    );
    swarm.collect();
    swarm.agents[2] = None;
    assert!(swarm.clock.gathered(1));
    assert_eq!(
        swarm.events,
        vec![
            Event::DeathDetected {
                agent: 2,
                pid: 102,
                detected_by: Detection::Supervisor,
                step: 1,
                detection_ms: Some(2.0),
            },
            Event::RosterChange {
                agent: 2,
                change: Change::Left,
                step: 1,
                epoch: 1,
                live: 2,
            },
        ]
    );
    swarm.run_to_end();
    swarm.assert_replays();
    // Agent 2 died before its control of step 0 reached the clock: that row is lost.
    assert_eq!(swarm.rows[&0].len(), 2);
    assert!(swarm.rows[&1].iter().all(|f| f.id != 2));
    let report = swarm.clock.report("r");
    assert_eq!(report.faults.rows_lost, 1);
    assert_eq!((report.faults.deaths, report.live_at_end), (1, 2));
    assert_eq!(report.faults.detection_ms_max, Some(2.0));
}

#[test]
fn a_stalled_lockstep_gather_looks_for_dead_agents() {
    let mut swarm = Swarm::new(scenario(2, &[]), Mode::Lockstep);
    swarm.announce(0..2);
    swarm.publish();
    swarm.deliver(0, 0);
    assert!(matches!(swarm.poll(), Poll::Wait { .. }));
    swarm.now += 150 * MS;
    assert_eq!(swarm.poll(), Poll::FindDead { step: 1 });
    assert_eq!(swarm.clock.suspects(1), vec![(1, 101)]);
    swarm.clock.on_death(1, 1, Detection::PidGone, swarm.now);
    swarm.collect();
    assert!(swarm.clock.gathered(1));
}

#[test]
fn a_respawned_agent_resumes_from_its_last_sample_and_rejoins() {
    let s = scenario(3, &[]);
    let mut swarm = Swarm::new(s.clone(), Mode::Lockstep);
    swarm.announce(0..3);
    swarm.publish();
    swarm.deliver_all();
    let last = swarm.clock.tick_entry(2);
    assert_eq!(last.state.step, 1);
    // Agent 2 dies in the gather of step 2.
    swarm.publish();
    swarm.deliver(0, 0);
    swarm.deliver(1, 0);
    swarm.agents[2] = None;
    let dead = Control::Dead {
        agent: 2,
        pid: 102,
        exited_ns: swarm.now.as_ns(),
    };
    swarm.clock.on_control(dead, swarm.now);
    swarm
        .clock
        .on_control(Control::Respawned { agent: 2, pid: 202 }, swarm.now);
    swarm.collect();
    assert!(swarm.events.contains(&Event::Respawn {
        agent: 2,
        pid: 202,
        step: 2
    }));
    // The new process knows nothing yet; the next tick has its last sample.
    let dummy = init::initial_state(&s).unwrap()[2];
    let mut again = Swarm::agent(&s, dummy, 2, true);
    assert_eq!(
        again.announce(swarm.now),
        None,
        "a rejoining agent does not announce"
    );
    swarm.agents[2] = Some(again);
    let tick = swarm.publish();
    assert_eq!(tick.step, 2);
    swarm.deliver_all();
    swarm.collect();
    let own = swarm.agents[2].as_ref().unwrap().own();
    assert_eq!(own.step, 3);
    assert!(swarm.clock.roster().is_alive(2));
    assert!(
        swarm.events.contains(&Event::Rejoin {
            agent: 2,
            pid: 202,
            step: 3
        }),
        "{:?}",
        swarm.events
    );
    assert!(swarm.events.iter().any(|e| matches!(
        e,
        Event::RosterChange {
            agent: 2,
            change: Change::Joined,
            step: 3,
            epoch: 2,
            live: 3
        }
    )));
    swarm.run_to_end();
    swarm.assert_replays();
    let has = |r: u64| swarm.rows[&r].iter().any(|f| f.id == 2);
    assert!(has(0) && !has(1) && !has(2) && has(3) && has(5));
    let report = swarm.clock.report("r");
    assert_eq!((report.faults.respawns, report.faults.rejoins), (1, 1));
}

#[test]
fn an_agent_refuses_a_clock_of_another_scenario() {
    let s = scenario(2, &[]);
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..2);
    let mut header = swarm.publish();
    header.scenario_hash ^= 1;
    let (_, entries) = swarm.tick.clone().unwrap();
    let a = swarm.agents[0].as_mut().unwrap();
    assert_eq!(
        a.on_tick(&header, entries.clone(), Nanos::ZERO, &mut || Nanos::ZERO),
        TickReply::WrongScenario
    );
}

#[test]
fn an_idle_agent_announces_until_the_first_tick_then_watches_the_clock() {
    let s = scenario(2, &[]);
    let initial = init::initial_state(&s).unwrap()[0];
    let mut a = Swarm::agent(&s, initial, 0, false);
    let t = Nanos::from_ns(1_000 * MS);
    assert!(a.announce(t).is_some());
    assert_eq!(a.on_idle(t + 50 * MS), Idle::Wait);
    assert!(matches!(a.on_idle(t + 150 * MS), Idle::Announce(w) if w.state.step == 0));
    // After 10 s without a tick, once: is there a clock of this run at all?
    assert!(matches!(a.on_idle(t + 9_950 * MS), Idle::Announce(_)));
    assert_eq!(
        a.on_idle(t + 10_001 * MS),
        Idle::CheckRun {
            waited_ns: 10_001 * MS
        }
    );
    assert!(matches!(a.on_idle(t + 10_200 * MS), Idle::Announce(_)));
    assert_eq!(a.on_idle(t + 61_000 * MS), Idle::StartupTimeout);
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..2);
    swarm.publish();
    swarm.deliver(0, 0);
    let woke = swarm.now;
    let a = swarm.agents[0].as_mut().unwrap();
    assert_eq!(a.on_idle(woke + 100 * MS), Idle::Wait);
    assert_eq!(
        a.on_idle(woke + 600 * MS),
        Idle::CheckClock {
            silent_ns: 600 * MS,
            clock_pid: 0,
            bridged: false,
        }
    );
}

#[test]
fn an_idle_agent_says_when_it_next_has_something_to_do() {
    let s = scenario(2, &[]);
    let initial = init::initial_state(&s).unwrap()[0];
    let mut a = Swarm::agent(&s, initial, 0, false);
    assert_eq!(a.poll_timeout(), None, "nothing to do before its start");
    let t = Nanos::from_ns(1_000 * MS);
    assert!(a.announce(t).is_some());
    // The next announcement, then (once it has been sent) the one after it.
    assert_eq!(a.poll_timeout(), Some(t + 100 * MS + 1));
    assert!(matches!(a.on_idle(t + 100 * MS + 1), Idle::Announce(_)));
    assert_eq!(a.poll_timeout(), Some(t + 200 * MS + 2));
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..2);
    swarm.publish();
    swarm.deliver(0, 0);
    let woke = swarm.now;
    let a = swarm.agents[0].as_mut().unwrap();
    // A silent clock: checked once its 500 ms are up, then every 100 ms, never sooner.
    let first = woke + 500 * MS + 1;
    assert_eq!(a.poll_timeout(), Some(first));
    assert_eq!(a.on_idle(first - 1), Idle::Wait);
    assert!(matches!(a.on_idle(first), Idle::CheckClock { .. }));
    assert_eq!(a.poll_timeout(), Some(first + RECHECK_CLOCK_NS));
    assert_eq!(a.on_idle(first + RECHECK_CLOCK_NS - 1), Idle::Wait);
    assert!(matches!(
        a.on_idle(first + RECHECK_CLOCK_NS),
        Idle::CheckClock { .. }
    ));
}

#[test]
fn an_agent_waits_as_the_timeouts_it_was_given_say() {
    let s = scenario(2, &[]);
    let initial = init::initial_state(&s).unwrap()[0];
    let t = Timeouts {
        run_absent: std::time::Duration::from_millis(1_500),
        agent_announce_every: std::time::Duration::from_millis(400),
        startup: std::time::Duration::from_secs(3),
        ..Timeouts::DEFAULT
    };
    let mut a: AgentCore = AgentCore::new(
        &s,
        s.hash(),
        initial,
        Box::new(Flocking),
        AgentConfig::new(0, 7, &t),
    );
    let at = Nanos::from_ns(1_000 * MS);
    assert!(a.announce(at).is_some());
    assert_eq!(a.on_idle(at + 150 * MS), Idle::Wait, "not every 100 ms now");
    assert!(matches!(a.on_idle(at + 450 * MS), Idle::Announce(_)));
    assert_eq!(
        a.on_idle(at + 1_501 * MS),
        Idle::CheckRun {
            waited_ns: 1_501 * MS
        },
        "the run is checked after 1.5 s, not the default 10 s"
    );
    assert_eq!(
        a.on_idle(at + 3_001 * MS),
        Idle::StartupTimeout,
        "the start-up given (`run --startup-timeout`), not the default 60 s"
    );
}

#[test]
fn a_clock_waits_for_its_agents_as_long_as_it_was_given() {
    let s = scenario(2, &[]);
    let t = Timeouts {
        startup: std::time::Duration::from_secs(3),
        ..Timeouts::DEFAULT
    };
    let cfg = ClockConfig::new(&s, s.hash(), Mode::Lockstep, &t);
    assert_eq!(cfg.startup_timeout_ns, 3_000 * MS);
    let mut clock: ClockCore<Latency> = ClockCore::new(cfg);
    assert!(matches!(
        clock.poll(Nanos::from_ns(1_000 * MS)),
        Poll::Wait { .. }
    ));
    assert!(matches!(
        clock.poll(Nanos::from_ns(4_001 * MS)),
        Poll::StartupTimeout { .. }
    ));
}

#[test]
fn an_impostor_with_a_taken_id_is_refused_and_told_so() {
    let s = scenario(3, &[]);
    let mut swarm = Swarm::new(s.clone(), Mode::Lockstep);
    let initial = init::initial_state(&s).unwrap()[1];
    let mut cfg = AgentConfig::new(1, 999, &swarmrt_protocol::Timeouts::DEFAULT);
    cfg.token = 0;
    let mut impostor = AgentCore::new(&s, s.hash(), initial, Box::new(Flocking), cfg);
    swarm.announce(0..3);
    let w = impostor.announce(swarm.now).unwrap();
    swarm.clock.on_state(w, swarm.now);
    swarm.clock.on_state(w, swarm.now); // logged once
    swarm.collect();
    assert_eq!(
        swarm.events,
        vec![Event::Refused {
            agent: 1,
            pid: 999,
            reason: Refusal::DuplicateAgent
        }]
    );
    swarm.publish();
    let (header, entries) = swarm.tick.clone().unwrap();
    assert_eq!(entries[1].pid, 101, "the tick names the accepted process");
    assert_eq!(
        impostor.on_tick(&header, entries.clone(), Nanos::ZERO, &mut || Nanos::ZERO),
        TickReply::Duplicate { owner: 101 }
    );
    // The impostor changed nothing: the run equals a run without it.
    swarm.deliver_all();
    swarm.run_to_end();
    swarm.assert_replays();
    assert_eq!(swarm.rows, reference(&s));
    assert_eq!(swarm.clock.report("r").faults.refused, 1);
}

#[test]
fn with_a_secret_samples_and_control_without_it_are_refused() {
    let s = scenario(2, &[]);
    let mut cfg = ClockConfig::new(&s, s.hash(), Mode::Lockstep, &Timeouts::DEFAULT);
    cfg.token = Some(42);
    let mut clock = ClockCore::<Latency>::new(cfg);
    let initial = init::initial_state(&s).unwrap();
    let mut agents: Vec<AgentCore> = (0..2)
        .map(|j| {
            let mut c = AgentConfig::new(j, 100 + j, &swarmrt_protocol::Timeouts::DEFAULT);
            c.token = 42;
            AgentCore::new(&s, s.hash(), initial[j as usize], Box::new(Flocking), c)
        })
        .collect();
    for a in &mut agents {
        clock.on_state(a.announce(Nanos::ZERO).unwrap(), Nanos::ZERO);
    }
    let mut stranger = agents[0].announce(Nanos::ZERO).unwrap();
    stranger.token = 7;
    stranger.pid = 555;
    clock.on_state(stranger, Nanos::ZERO);
    let stop = ControlMessage::from(Control::Stop);
    clock.on_control_message(&stop, Nanos::ZERO);
    let events: Vec<Event> = clock
        .take_actions()
        .into_iter()
        .filter_map(|a| match a {
            Action::Event(e) => Some(e.event),
            _ => None,
        })
        .collect();
    assert_eq!(
        events,
        vec![
            Event::Refused {
                agent: 0,
                pid: 555,
                reason: Refusal::WrongToken
            },
            Event::ControlRefused { pid: 0 },
        ]
    );
    // The forged stop was not obeyed: the run starts.
    assert!(matches!(clock.poll(Nanos::ZERO), Poll::Publish { .. }));
    let signed = ControlMessage {
        token: 42,
        ..ControlMessage::from(Control::Stop)
    };
    clock.on_control_message(&signed, Nanos::ZERO);
    assert_eq!(clock.tick_header(Nanos::ZERO).flags, 0);
    clock.published(Nanos::ZERO);
    assert!(matches!(
        clock.poll(Nanos::ZERO),
        Poll::Publish { at: None }
    ));
    assert_eq!(clock.tick_header(Nanos::ZERO).flags, TICK_STOP);
}

#[test]
fn a_non_finite_state_is_never_perceived_and_its_agent_leaves() {
    let mut swarm = Swarm::new(scenario(3, &[]), Mode::Lockstep);
    swarm.announce(0..3);
    swarm.publish();
    swarm.deliver(0, 0);
    swarm.deliver(1, 0);
    let last = swarm.clock.tick_entry(2);
    let mut bad = StateSample {
        state: AgentState {
            id: 2,
            flags: flags::VALID,
            step: 1,
            ..last.state
        },
        tick: 0,
        pid: 102,
        ..Default::default()
    };
    bad.state.p[0] = f64::NAN;
    swarm.clock.on_state(bad, swarm.now);
    swarm.collect();
    assert!(swarm.kills.contains(&(2, 102)));
    assert!(swarm.events.contains(&Event::Faulty {
        agent: 2,
        pid: 102,
        step: 1
    }));
    assert!(swarm.clock.gathered(1));
    swarm.publish();
    let (_, entries) = swarm.tick.clone().unwrap();
    assert!(entries.iter().all(|e| e
        .state
        .p
        .iter()
        .chain(&e.state.v)
        .chain(&e.state.u)
        .all(|x| x.is_finite())));
    assert!(!entries[2].is(flags::ALIVE));
    assert_eq!(swarm.clock.report("r").faults.faulty, 1);
}

#[test]
fn a_stalled_agent_is_reported_then_waited_for_or_dropped() {
    for policy in [StallPolicy::Wait, StallPolicy::Drop] {
        let s = scenario(2, &[]);
        let mut swarm = Swarm::new(s.clone(), Mode::Lockstep);
        let mut cfg = ClockConfig::new(&s, s.hash(), Mode::Lockstep, &Timeouts::DEFAULT);
        cfg.stall_policy = policy;
        swarm.clock = ClockCore::new(cfg);
        swarm.announce(0..2);
        swarm.publish();
        swarm.deliver(0, 0);
        swarm.now += 1_200 * MS;
        let _ = swarm.poll();
        let stall = swarm
            .events
            .iter()
            .find_map(|e| match e {
                Event::Stall {
                    agent: 1,
                    step: 0,
                    waited_ms,
                } => Some(*waited_ms),
                _ => None,
            })
            .expect("a stall event");
        assert!(stall >= 1000.0, "{stall}");
        match policy {
            StallPolicy::Wait => {
                assert!(!swarm.clock.gathered(1));
                swarm.deliver(1, 0);
                swarm.collect();
                assert!(swarm
                    .events
                    .iter()
                    .any(|e| matches!(e, Event::StallEnd { agent: 1, .. })));
            }
            StallPolicy::Drop => {
                assert!(swarm.clock.gathered(1), "a dropped agent is not waited for");
                assert!(!swarm.clock.roster().is_alive(1));
            }
        }
        let report = swarm.clock.report("r");
        assert_eq!(report.faults.stalls, 1);
    }
}

#[test]
fn a_run_whose_agents_are_all_dead_ends_at_once_unless_a_respawn_comes() {
    for respawn in [false, true] {
        let s = scenario(2, &[]);
        let mut cfg = ClockConfig::new(&s, s.hash(), Mode::Lockstep, &Timeouts::DEFAULT);
        cfg.respawn = respawn;
        let mut swarm = Swarm::new(s, Mode::Lockstep);
        swarm.clock = ClockCore::new(cfg);
        swarm.announce(0..2);
        swarm.publish();
        for j in 0..2u32 {
            let dead = Control::Dead {
                agent: j,
                pid: 100 + j,
                exited_ns: swarm.now.as_ns(),
            };
            swarm.clock.on_control(dead, swarm.now);
        }
        let p = swarm.poll();
        if respawn {
            // The run goes on (paced: it waits for the next tick) until the respawn.
            assert!(
                matches!(p, Poll::Wait { .. } | Poll::Publish { at: Some(_) }),
                "{p:?}"
            );
            assert_eq!(swarm.clock.failure(), None);
        } else {
            assert_eq!(p, Poll::Publish { at: None });
            assert_eq!(swarm.clock.tick_header(Nanos::ZERO).flags, TICK_STOP);
            assert!(swarm
                .clock
                .failure()
                .unwrap()
                .contains("every agent is dead"));
        }
    }
}

#[test]
fn exits_after_the_stop_tick_are_not_deaths() {
    let mut swarm = Swarm::new(scenario(2, &[]), Mode::Fast);
    swarm.announce(0..2);
    swarm.run_to_end();
    swarm.assert_replays();
    let dead = Control::Dead {
        agent: 0,
        pid: 100,
        exited_ns: swarm.now.as_ns(),
    };
    swarm.clock.on_control(dead, swarm.now);
    swarm.collect();
    assert!(swarm
        .events
        .iter()
        .all(|e| !matches!(e, Event::DeathDetected { .. })));
    let report = swarm.clock.report("r");
    assert_eq!((report.faults.deaths, report.live_at_end), (0, 2));
}

#[test]
fn a_budget_shorter_than_dt_counts_a_state_sent_after_it_as_a_miss() {
    let mut s = scenario(2, &[]);
    s.duration = 0.06;
    let mut cfg = ClockConfig::new(&s, s.hash(), Mode::Realtime, &Timeouts::DEFAULT);
    cfg.budget_ns = 5 * MS;
    let mut swarm = Swarm::new(s, Mode::Realtime);
    swarm.clock = ClockCore::new(cfg);
    swarm.announce(0..2);
    let due = swarm.now;
    swarm.publish(); // tick 0
    swarm.deliver(0, MS); // in at 1 ms
                          // The clock waits for the budget first, not for the next tick.
    assert_eq!(
        swarm.poll(),
        Poll::Wait {
            until: due + 5 * MS
        }
    );
    swarm.now = due + 5 * MS;
    assert!(matches!(swarm.poll(), Poll::Wait { until } if until > due + 5 * MS));
    assert_eq!(
        swarm.events,
        vec![Event::DeadlineMiss { agent: 1, step: 0 }]
    );
    // Agent 1's state comes at 8 ms: counted once, and still in tick 1.
    swarm.deliver(1, 8 * MS);
    assert_eq!(swarm.clock.deadline_misses(), 1);
    swarm.publish();
    assert_eq!(swarm.tick.as_ref().unwrap().1[1].state.step, 1, "not stale");
    // A starved clock that takes in a late state before it looks still counts it, by
    // the state's send stamp.
    swarm.deliver(0, MS);
    swarm.deliver(1, 6 * MS);
    assert_eq!(swarm.clock.deadline_misses(), 2);
    let report = swarm.clock.report("r");
    assert_eq!(report.latency.budget_us, 5000.0);
    assert_eq!(
        report.latency.stale_samples, 0,
        "every state made its next tick"
    );
    // Each count is the one miss record's: the run's, agent 1's, and the causes'.
    assert_eq!(report.latency.deadline_misses, 2);
    assert_eq!(swarm.clock.late_states(), [0, 2]);
    assert_eq!(report.latency.worst_agents.by_misses[0].misses, 2);
    assert_eq!(report.misses.states(), 2);
    assert_eq!(report.misses.most_late, [(1, 2)]);
}

#[test]
fn an_injected_stall_freezes_at_its_step_and_thaws_after_its_wall_time() {
    let mut s = scenario(3, &[]);
    s.faults = vec![swarmrt_scenario::Fault::Freeze {
        agent: 1,
        at: 0.04,
        duration: 0.05,
    }];
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..3);
    swarm.publish(); // tick 0
    swarm.deliver_all();
    swarm.publish(); // tick 1
    swarm.deliver_all();
    assert!(swarm.signals.is_empty());
    // The freeze comes at the boundary of step 2, before its tick is published.
    let frozen_at = loop {
        let t = swarm.now;
        match swarm.poll() {
            Poll::Wait { until } => swarm.now = swarm.now.max(until),
            other => panic!("the freeze comes before the tick: {other:?}"),
        }
        if !swarm.signals.is_empty() {
            break t;
        }
    };
    assert_eq!(swarm.signals, vec![("stop", 1, 101)]);
    assert!(swarm.events.contains(&Event::Freeze {
        agent: 1,
        step: 2,
        duration_ms: 50.0
    }));
    let header = swarm.publish();
    assert_eq!(header.step, 2);
    swarm.deliver(0, 10_000);
    swarm.deliver(2, 10_000);
    // Frozen agent 1 does not answer; the clock wakes in time to thaw it.
    while swarm.signals.len() < 2 {
        match swarm.poll() {
            Poll::Wait { until } if swarm.signals.len() < 2 => {
                assert!(until <= frozen_at + 50 * MS, "it would oversleep the thaw");
                swarm.now = swarm.now.max(until);
            }
            Poll::Wait { .. } | Poll::FindDead { .. } => {}
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(swarm.signals[1], ("cont", 1, 101));
    assert_eq!(swarm.now, frozen_at + 50 * MS);
    swarm.deliver(1, 10_000);
    swarm.run_to_end();
    swarm.assert_replays();
    assert_eq!(swarm.clock.report("r").faults.frozen, 1);
}

#[test]
fn a_slow_window_rides_in_the_tick_entries_of_its_steps() {
    let mut s = scenario(2, &[]);
    s.faults = vec![swarmrt_scenario::Fault::Slow {
        agent: 0,
        at: 0.02,
        duration: 0.04,
        extra_ms: 1.5,
    }];
    let mut swarm = Swarm::new(s, Mode::Fast);
    swarm.announce(0..2);
    let mut extra = Vec::new();
    for _ in 0..5 {
        swarm.publish();
        let (_, entries) = swarm.tick.clone().unwrap();
        extra.push((entries[0].extra_us, entries[1].extra_us));
        swarm.deliver_all();
        let asked = swarm.agents[0].as_ref().unwrap().extra_compute_us();
        assert_eq!(asked, entries[0].extra_us);
    }
    assert_eq!(extra, vec![(0, 0), (1500, 0), (1500, 0), (0, 0), (0, 0)]);
    swarm.run_to_end();
    swarm.assert_replays();
    assert_eq!(swarm.clock.report("r").faults.slow_steps, 2);
}

#[test]
fn a_host_cut_off_leaves_the_roster_and_rejoins_by_itself_when_ticks_return() {
    let s = scenario(4, &[]);
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..4);
    swarm.publish();
    swarm.deliver_all();
    // The bridge of agents 2 and 3's host is lost in the gather of step 2.
    swarm.publish();
    swarm.deliver(0, 0);
    swarm.deliver(1, 0);
    for agent in [2, 3] {
        swarm
            .clock
            .on_control(Control::Partitioned { agent }, swarm.now);
    }
    swarm.collect();
    assert!(swarm.events.iter().any(|e| matches!(
        e,
        Event::DeathDetected {
            agent: 2,
            detected_by: Detection::Partition,
            step: 2,
            ..
        }
    )));
    // Cut off for one tick: it goes out with them lost.
    swarm.publish();
    let (_, entries) = swarm.tick.clone().unwrap();
    assert!(entries[2].is(flags::PARTITIONED) && !entries[2].is(flags::ALIVE));
    assert!(!entries[0].is(flags::PARTITIONED));
    swarm.deliver(0, 0);
    swarm.deliver(1, 0);
    // A new bridge: ticks reach them again, and they rejoin on their own.
    let tick = swarm.publish();
    assert_eq!(tick.step, 3);
    swarm.deliver_all();
    swarm.collect();
    for j in [2, 3] {
        assert!(swarm.clock.roster().is_alive(j), "agent {j} rejoined");
        assert!(!swarm.clock.tick_entry(j).is(flags::PARTITIONED));
    }
    assert!(swarm.events.contains(&Event::Rejoin {
        agent: 2,
        pid: 102,
        step: 4
    }));
    swarm.run_to_end();
    swarm.assert_replays();
    assert!(swarm.clock.completed());
    let report = swarm.clock.report("r");
    assert_eq!((report.faults.deaths, report.faults.rejoins), (2, 2));
    let has = |r: u64, j: u32| swarm.rows[&r].iter().any(|f| f.id == j);
    assert!(has(0, 2) && !has(1, 2) && !has(3, 2) && has(4, 2) && has(5, 3));
}

#[test]
fn another_hosts_state_records_the_network_apart_and_is_never_a_local_suspect() {
    let s = scenario(2, &[]);
    let mut swarm = Swarm::new(s, Mode::Realtime);
    swarm.announce(0..2);
    swarm.publish();
    let (header, entries) = swarm.tick.clone().unwrap();
    let woke = swarm.now + 400_000;
    for j in 0..2 {
        let agent = swarm.agents[j].as_mut().unwrap();
        agent.on_tick(&header, entries.clone(), woke, &mut || woke + 1000);
        for mut w in agent.outbox().drain(..) {
            w.t_sent_ns = (woke + 2000).as_ns();
            if j == 1 {
                w.state.flags |= flags::REMOTE;
                w.net_tick_ns = 300_000;
                w.net_state_ns = 250_000;
            }
            swarm.clock.on_state(w, woke + 2000 + 260_000);
        }
    }
    let l = swarm.clock.latency();
    let net_tick = l.stage(Stage::NetworkTick);
    assert_eq!(net_tick.len(), 1);
    assert!(net_tick.equivalent(net_tick.max(), 300_000));
    let net_state = l.stage(Stage::NetworkState);
    assert!(net_state.equivalent(net_state.max(), 250_000));
    // Wake and collect keep what is left: 400 - 300 µs and 260 - 250 µs.
    let wake = l.stage(Stage::Wake);
    assert!(wake.equivalent(wake.max(), 400_000) && wake.equivalent(wake.min(), 100_000));
    let collect = l.stage(Stage::Collect);
    assert!(collect.equivalent(collect.min(), 10_000));
    assert!(swarm.clock.is_remote(1) && !swarm.clock.is_remote(0));
    // Nobody answers step 2: only the local agent is a pid to check here.
    swarm.poll();
    swarm.now += DT;
    swarm.publish();
    assert_eq!(swarm.clock.suspects(2), vec![(0, 100)]);
    // The tick carries no remote flag (and a tick entry has no network stamps).
    let (_, entries) = swarm.tick.clone().unwrap();
    assert_eq!(entries[1].state.flags & flags::REMOTE, 0);
}

#[test]
fn a_rehearsal_before_the_run_changes_nothing_of_it() {
    // perturbed-fda: a rehearsal that drew from the agent's generator, or left a sample
    // in its delay queue, would move every later step.
    let s = scenario(4, &[]);
    let mut plain = Swarm::new(s.clone(), Mode::Lockstep);
    let mut rehearsed = Swarm::new(s, Mode::Lockstep);
    for a in rehearsed.agents.iter_mut().flatten() {
        let entries = a.rehearsal_entries();
        assert_eq!(entries.len(), 4);
        assert!(entries
            .iter()
            .all(|e| e.is(flags::VALID) && e.is(flags::ALIVE)));
        a.rehearse(entries, &mut Flocking);
    }
    for swarm in [&mut plain, &mut rehearsed] {
        swarm.announce(0..4);
        swarm.run_to_end();
        swarm.assert_replays();
    }
    assert_eq!(plain.rows.len(), 6);
    assert_eq!(plain.rows, rehearsed.rows);
}

#[test]
fn each_miss_is_explained_by_its_parts_a_death_a_freeze_or_the_machine() {
    use swarmrt_protocol::miss::{Cause, MissKind};
    let mut s = scenario(3, &[]);
    s.faults = vec![swarmrt_scenario::Fault::Freeze {
        agent: 0,
        at: 0.04,
        duration: 0.03,
    }];
    let mut swarm = Swarm::new(s, Mode::Realtime);
    swarm.announce(0..3);
    let published = swarm.now;
    swarm.publish(); // tick 0
    swarm.deliver_timed(0, 100_000, MS);
    // Agent 1 computes for 30 ms: its state leaves after the deadline.
    swarm.deliver_timed(1, 100_000, 30 * MS);
    assert_eq!(swarm.misses.len(), 1);
    let m = swarm.misses[0];
    assert_eq!(
        (m.kind, m.step, m.agent, m.cause),
        (MissKind::State, 0, 1, Cause::ComputeOverrun)
    );
    let parts = m.parts.unwrap();
    assert_eq!(
        (parts.wake_ns, parts.compute_ns, parts.send_ns),
        (100_000, 30 * MS, 1_000)
    );
    assert_eq!(
        m.late_ns,
        (published + 100_000 + 30 * MS + 3_000).since(published + DT)
    );
    assert_eq!(m.cpu, Some(1));
    // Agent 2 says nothing by the deadline, then dies.
    swarm.now = published + DT;
    swarm.poll();
    assert_eq!(swarm.misses.len(), 1, "pending until its wait ends");
    swarm.now += MS;
    swarm.clock.on_control(
        Control::Dead {
            agent: 2,
            pid: 102,
            exited_ns: swarm.now.as_ns(),
        },
        swarm.now,
    );
    swarm.collect();
    let causes: Vec<_> = swarm
        .misses
        .iter()
        .map(|m| (m.kind, m.agent, m.cause))
        .collect();
    assert_eq!(
        causes[1..],
        [
            (MissKind::State, 2, Cause::Dead),
            (MissKind::Step, 2, Cause::Dead)
        ],
        "its state, and the step it held up"
    );
    // Tick 1: agent 1 wakes 25 ms late, inside a 24 ms stall of the machine.
    swarm.publish();
    let t1 = swarm.now;
    swarm.clock.on_machine_stall(t1 + MS, t1 + 25 * MS);
    swarm.deliver_timed(0, 100_000, MS);
    swarm.deliver_timed(1, 25 * MS, MS);
    let last = *swarm.misses.last().unwrap();
    assert_eq!(
        (last.step, last.agent, last.cause),
        (1, 1, Cause::MachineStall)
    );
    assert_eq!(last.stall_ns, 24 * MS);
    // Tick 2: agent 0 is frozen, and answers after its thaw.
    let before = swarm.misses.len();
    loop {
        match swarm.poll() {
            Poll::Publish { .. } => break,
            Poll::Wait { until } => swarm.now = swarm.now.max(until),
            other => panic!("{other:?}"),
        }
    }
    swarm.publish();
    swarm.deliver_timed(1, 100_000, MS);
    let t2 = swarm.now;
    swarm.now = t2 + DT;
    swarm.poll();
    swarm.now = t2 + 35 * MS;
    swarm.deliver_timed(0, 0, MS);
    let frozen: Vec<_> = swarm.misses[before..]
        .iter()
        .map(|m| (m.kind, m.agent, m.cause))
        .collect();
    assert_eq!(
        frozen,
        [
            (MissKind::State, 0, Cause::Frozen),
            (MissKind::Step, 0, Cause::Frozen)
        ]
    );
    // The analysis counts them by cause.
    let a = swarm.clock.report("r").misses;
    assert_eq!(a.states(), 4);
    assert_eq!(a.states_by_cause[&Cause::ComputeOverrun], 1);
    assert_eq!(a.states_by_cause[&Cause::Frozen], 1);
    assert_eq!(a.most_late.len(), 3);
    assert_eq!(a.worst.unwrap().kind, MissKind::Step);
}

#[test]
fn a_late_wake_behind_the_agents_own_overrun_is_that_overrun() {
    use swarmrt_protocol::miss::Cause;
    let mut swarm = Swarm::new(scenario(2, &[]), Mode::Realtime);
    swarm.announce(0..2);
    swarm.publish(); // tick 0
    swarm.deliver_timed(0, 100_000, MS);
    // 30 ms of compute: sent 10 ms into the next step.
    swarm.deliver_timed(1, 100_000, 30 * MS);
    let t0 = swarm.now;
    swarm.now = t0 + DT;
    swarm.publish(); // tick 1
    swarm.deliver_timed(0, 100_000, MS);
    // It reads tick 1 only 12 ms late, after its own late send, and is late again: the
    // wake is the largest part, but the agent was busy with its own overrun.
    swarm.deliver_timed(1, 12 * MS, 10 * MS);
    let causes: Vec<(u64, Cause)> = swarm
        .misses
        .iter()
        .filter(|m| m.agent == 1 && m.kind == swarmrt_protocol::miss::MissKind::State)
        .map(|m| (m.step, m.cause))
        .collect();
    assert_eq!(
        causes,
        [(0, Cause::ComputeOverrun), (1, Cause::ComputeOverrun)]
    );
    let wake = swarm.misses.last().unwrap().parts.unwrap().wake_ns;
    assert_eq!(wake, 12 * MS, "its parts stay what they were");
}

/// A law that fails at step `at` (as a Python law that raises).
struct FailsAt {
    at: u64,
    failed: Option<String>,
}

impl swarmrt_agents::Controller for FailsAt {
    fn name(&self) -> &str {
        "fails-at"
    }
    fn control(
        &mut self,
        params: &swarmrt_agents::AgentParams,
        view: &swarmrt_agents::Perception<'_>,
    ) -> swarmrt_agents::DVec3 {
        if view.step == self.at {
            self.failed = Some("Traceback\nRuntimeError: no".into());
        }
        Flocking.control(params, view)
    }
    fn law_error(&mut self) -> Option<String> {
        self.failed.take()
    }
}

#[test]
fn a_failed_law_leaves_the_roster_with_cause_law_error_and_answers_no_more() {
    let s = scenario(3, &[]);
    let mut swarm = Swarm::new(s.clone(), Mode::Lockstep);
    let initial = init::initial_state(&s).unwrap();
    let law = Box::new(FailsAt {
        at: 1,
        failed: None,
    });
    swarm.agents[2] = Some(AgentCore::new(
        &s,
        s.hash(),
        initial[2],
        law,
        AgentConfig::new(2, 102, &swarmrt_protocol::Timeouts::DEFAULT),
    ));
    swarm.announce(0..3);
    swarm.publish();
    swarm.deliver_all();
    swarm.collect();
    swarm.publish();
    assert_eq!(swarm.deliver(0, 0), Some(TickReply::Answered));
    assert_eq!(swarm.deliver(1, 0), Some(TickReply::Answered));
    let (header, entries) = swarm.tick.clone().unwrap();
    let failing = swarm.agents[2].as_mut().unwrap();
    let reply = failing.on_tick(&header, entries.clone(), swarm.now, &mut || swarm.now);
    assert_eq!(reply, TickReply::LawError);
    assert_eq!(failing.law_error(), Some("Traceback\nRuntimeError: no"));
    let out: Vec<StateSample> = failing.outbox().drain(..).collect();
    assert_eq!(out.len(), 1);
    let w = out[0];
    assert!(w.is(flags::LAW_ERROR));
    // The state before the failed step, which the clock has already.
    assert_eq!(w.state.step, 1);
    assert_eq!(w.state.p, entries[2].state.p);
    // Asked again, it answers nothing.
    assert_eq!(
        failing.on_tick(&header, entries.clone(), swarm.now, &mut || swarm.now),
        TickReply::Ignored
    );
    assert!(failing.outbox().is_empty());
    swarm.clock.on_state(w, swarm.now);
    swarm.collect();
    assert!(swarm.kills.contains(&(2, 102)));
    assert!(swarm.events.contains(&Event::LawError {
        agent: 2,
        pid: 102,
        step: 1,
        error: None,
    }));
    assert!(swarm.events.iter().any(|e| matches!(
        e,
        Event::DeathDetected {
            agent: 2,
            detected_by: Detection::LawError,
            ..
        }
    )));
    assert!(swarm.clock.gathered(1));
    swarm.publish();
    let (_, entries) = swarm.tick.clone().unwrap();
    assert!(!entries[2].is(flags::ALIVE));
    let faults = swarm.clock.report("r").faults;
    assert_eq!((faults.law_errors, faults.faulty), (1, 0));
}

#[test]
fn an_agent_behind_a_bridge_waits_out_the_bridge_patience_before_it_looks_for_the_clock() {
    let s = scenario(2, &[]);
    let mut swarm = Swarm::new(s, Mode::Lockstep);
    swarm.announce(0..2);
    swarm.publish();
    // The tick came through this host's bridge, as on another host than the clock's.
    if let Some((header, _)) = swarm.tick.as_mut() {
        header.flags |= TICK_BRIDGED;
    }
    swarm.deliver(0, 0);
    let woke = swarm.now;
    let patience = timeouts::ns(Timeouts::DEFAULT.agent_bridge_patience);
    let a = swarm.agents[0].as_mut().unwrap();
    // Past the clock's silence but within the patience: a new bridge may come.
    assert_eq!(a.on_idle(woke + 600 * MS), Idle::Wait);
    assert_eq!(a.on_idle(woke + patience - 1), Idle::Wait);
    assert_eq!(
        a.on_idle(woke + patience),
        Idle::CheckClock {
            silent_ns: patience,
            clock_pid: 0,
            bridged: true,
        }
    );
}
