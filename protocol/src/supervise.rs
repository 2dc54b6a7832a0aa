//! The supervisor's rules (`swarmrt run` itself), as a pure state machine.
//!
//! The shell spawns processes, reaps them with `waitpid`, sends signals and control
//! messages and shows progress. It tells the core what happened, stamped with the time
//! ([`SupervisorCore::started`], [`SupervisorCore::on_exit`], [`SupervisorCore::on_tick`],
//! [`SupervisorCore::on_stop_signal`], ...), and carries out the [`Order`]s it queues.
//! The rules live here (every wait is a field of [`crate::timeouts::Timeouts`]):
//! - a dead agent is told to the clock at once, and restarted after the respawn delay;
//! - an agent's exit is a scheduled kill (the clock's), a stop, or a loss to show;
//! - a dead bridge is a partition: the clock host's cuts off every other host, so
//!   their agents leave the roster at once; a new bridge starts `bridge_respawn` later;
//! - an agent or a bridge that keeps dying at its start is given up
//!   ([`crate::respawn`]): the run stops and fails;
//! - a clock that shows no sign of life (its loop's beat) for
//!   [`SupervisorConfig::clock_stuck_ns`] is killed, and the run fails;
//! - Ctrl-C: the stop is repeated every `stop_resend`, the clock killed after `stop_kill`;
//! - once the clock is gone the others get `wind_down` to exit, then are SIGKILLed and
//!   reaped for `wind_down_forced` more.

use std::collections::BTreeMap;

mod ending;
mod orders;

use crate::message::Control;
pub use crate::respawn::Failure;
use crate::respawn::{Respawn, Respawns};
use crate::time::Nanos;
use crate::timeouts::ns;
use crate::watchdog::Watchdog;
pub use crate::watchdog::BEAT_FINISHING;
pub use orders::{classify, AgentExit, Child, Order, Sig, SupervisorConfig, WindDown, KILLED};

/// The supervisor of one run, without I/O.
#[derive(Clone, Debug)]
pub struct SupervisorCore {
    cfg: SupervisorConfig,
    /// The live processes.
    who: BTreeMap<u32, Child>,
    agents: BTreeMap<usize, u32>,
    bridges: BTreeMap<u32, u32>,
    alive: usize,
    bridges_alive: usize,
    clock: Option<u32>,
    clock_exit: Option<(i32, Nanos)>,
    /// (when, child) of restarts to come.
    restarts: Vec<(Nanos, Child)>,
    interrupted: bool,
    stop_first: Option<Nanos>,
    stop_last: Option<Nanos>,
    /// The stop was not obeyed in time: the clock was sent SIGKILL (once).
    stop_killed: bool,
    clock_killed: bool,
    last_step: u64,
    /// The clock has reported a step: the run got past its start-up.
    running: bool,
    /// An agent that died before the run got past its start-up: (id, pid, exit code).
    start_failure: Option<(usize, u32, i32)>,
    /// Agents that died before the clock's first report: (id, pid, exit code, when).
    /// The report's first-tick time tells whether they died before the first tick.
    early_deaths: Vec<(usize, u32, i32, Nanos)>,
    respawns: Respawns<Child>,
    /// Whether the clock still beats ([`crate::watchdog`]).
    watchdog: Watchdog,
    /// Bridges that exited with 0 while the run went on: (host, pid, when).
    quiet_bridges: Vec<(u32, u32, Nanos)>,
    /// Why the run failed while it went on: a process given up, a stuck clock.
    failure: Option<Failure>,
    /// The wind-down's deadline and whether it forced the stragglers already.
    winding: Option<(Nanos, bool)>,
    /// When the last agent exited.
    agents_gone: Nanos,
    orders: Vec<Order>,
}

impl SupervisorCore {
    pub fn new(cfg: SupervisorConfig) -> Self {
        SupervisorCore {
            respawns: Respawns::new(cfg.timeouts),
            watchdog: Watchdog::new(cfg.clock_stuck_ns),
            quiet_bridges: Vec::new(),
            failure: None,
            cfg,
            who: BTreeMap::new(),
            agents: BTreeMap::new(),
            bridges: BTreeMap::new(),
            alive: 0,
            bridges_alive: 0,
            clock: None,
            clock_exit: None,
            restarts: Vec::new(),
            interrupted: false,
            stop_first: None,
            stop_last: None,
            stop_killed: false,
            clock_killed: false,
            last_step: 0,
            running: false,
            start_failure: None,
            early_deaths: Vec::new(),
            winding: None,
            agents_gone: Nanos::ZERO,
            orders: Vec::new(),
        }
    }

    /// `child` runs as process `pid` since `now` (a first start or a restart). A
    /// restarted agent is announced to the clock, so that it accepts the new process.
    pub fn started(&mut self, child: Child, pid: u32, now: Nanos) {
        self.who.insert(pid, child);
        self.respawns.started(child, now);
        match child {
            Child::Clock => self.clock = Some(pid),
            Child::Agent(id) => {
                if self.agents.insert(id, pid).is_some() {
                    self.orders.push(Order::Tell(Control::Respawned {
                        agent: id as u32,
                        pid,
                    }));
                }
                self.alive += 1;
            }
            Child::Bridge(host) => {
                self.bridges.insert(host, pid);
                self.bridges_alive += 1;
            }
        }
    }

    /// A process of the run could not be started: every one already started is
    /// SIGKILLed, so that a run that cannot start leaves no process behind.
    pub fn start_failed(&mut self) {
        let pids: Vec<u32> = self.who.keys().copied().collect();
        for pid in pids {
            self.orders.push(Order::Signal {
                pid,
                sig: Sig::Kill,
            });
        }
    }

    /// Process `pid` exited with `code` at `at`; `now` is the supervisor's time.
    pub fn on_exit(&mut self, pid: u32, code: i32, at: Nanos, now: Nanos) {
        let Some(child) = self.who.remove(&pid) else {
            return;
        };
        match child {
            Child::Clock => self.clock_exit = Some((code, at)),
            Child::Bridge(host) => {
                self.bridges_alive -= 1;
                if self.interrupted || self.winding.is_some() || self.failure.is_some() {
                    return;
                }
                if code == 0 {
                    // Most likely a bridge that saw the stop tick and ended just before
                    // the clock's own exit: news only if the clock is still there a
                    // moment later (a bridge stopped by hand also exits 0).
                    self.quiet_bridges.push((host, pid, now));
                } else {
                    self.bridge_died(host, pid, code, now);
                }
            }
            Child::Agent(id) => {
                self.alive -= 1;
                self.agents_gone = at;
                if self.winding.is_some() || self.start_failure.is_some() {
                    // Winding down, or killed with the rest of a run that failed to start.
                    return;
                }
                let scheduled = self.cfg.scheduled_kills.contains(&id);
                let exit = classify(code, scheduled, self.interrupted);
                let died = exit == AgentExit::Died;
                if died && !self.running {
                    // Before the first tick, the run fails as a failed spawn does; the
                    // clock's first report says (fast runs end steps before it comes).
                    self.early_deaths.push((id, pid, code, at));
                }
                // The clock drops it from the roster from the next step.
                self.orders.push(Order::Tell(Control::Dead {
                    agent: id as u32,
                    pid,
                    exited_ns: at.as_ns(),
                }));
                // An agent that ended quietly (exit 0: the run's end) is not restarted.
                let after = self.cfg.respawn_ns.filter(|_| {
                    !self.interrupted && exit != AgentExit::Quiet && self.failure.is_none()
                });
                let mut gave_up = None;
                let next = match after {
                    None => None,
                    Some(after) if !died => {
                        // A scheduled kill: the agent ran as it should.
                        self.respawns.ended(child);
                        Some(now + after)
                    }
                    Some(after) => match self.respawns.died(child, now, after) {
                        Respawn::At(when) => Some(when),
                        Respawn::GiveUp { tries } => {
                            gave_up = Some(tries);
                            None
                        }
                    },
                };
                if let Some(when) = next {
                    self.restarts.push((when, child));
                }
                if died {
                    self.orders.push(Order::AgentDied {
                        id,
                        pid,
                        code,
                        respawn_ns: after.filter(|_| next.is_some()),
                    });
                }
                if let Some(tries) = gave_up {
                    self.fail(Failure::agent_gave_up(id, tries, code, &self.cfg.timeouts));
                }
            }
        }
    }

    /// The bridge of `host` (process `pid`) exited with `code` while the run went on.
    fn bridge_died(&mut self, host: u32, pid: u32, code: i32, now: Nanos) {
        self.orders.push(Order::BridgeDied { host, pid, code });
        if host == 0 {
            // Nobody else can tell the clock: the other hosts' agents are cut off now,
            // not when their silence is noticed, and rejoin through the new bridge.
            for agent in self.cfg.remote_agents.clone() {
                let agent = agent as u32;
                self.orders
                    .push(Order::Tell(Control::Partitioned { agent }));
            }
        }
        let (child, t) = (Child::Bridge(host), self.cfg.timeouts);
        match self.respawns.died(child, now, ns(t.bridge_respawn)) {
            Respawn::At(when) => self.restarts.push((when, child)),
            Respawn::GiveUp { tries } => self.fail(Failure::bridge_gave_up(host, tries, code, &t)),
        }
    }

    /// The run fails as it goes on: no restart comes, and the clock is told to stop.
    fn fail(&mut self, failure: Failure) {
        if self.failure.is_some() {
            return;
        }
        self.failure = Some(failure);
        self.restarts.clear();
        self.orders.push(Order::Failed(failure));
        self.orders.push(Order::Tell(Control::Stop));
    }

    /// The clock's beat (a counter its loop bumps, [`BEAT_FINISHING`] once it writes its
    /// files) read at `now`. A beat that has not moved for
    /// [`SupervisorConfig::clock_stuck_ns`] asks the shell to look at the clock.
    pub fn on_clock_beat(&mut self, beat: u64, now: Nanos) {
        let running = self.clock_exit.is_none() && self.failure.is_none();
        if let (Some(silent_ns), Some(pid), true) =
            (self.watchdog.on_beat(beat, now), self.clock, running)
        {
            self.orders.push(Order::InspectClock { pid, silent_ns });
        }
    }

    /// The answer to [`Order::InspectClock`]: whether the clock is stopped (SIGSTOP)
    /// rather than running. It is killed either way, and the run fails.
    pub fn clock_stuck(&mut self, stopped: bool, now: Nanos) {
        let (Some(pid), Some(since)) = (self.clock, self.watchdog.since()) else {
            return;
        };
        let silent_ms = now.since(since) / 1_000_000;
        self.fail(Failure::ClockStuck {
            pid,
            stopped,
            silent_ms,
        });
        self.orders.push(Order::Signal {
            pid,
            sig: Sig::Kill,
        });
    }

    /// Time passes: restarts that are due. A new bridge of the clock's host rejoins (the
    /// other hosts' states of the ticks it missed are lost).
    pub fn on_tick(&mut self, now: Nanos) {
        let wait = ns(self.cfg.timeouts.bridge_respawn);
        let (due, later): (Vec<_>, Vec<_>) = std::mem::take(&mut self.quiet_bridges)
            .into_iter()
            .partition(|(.., at)| now.since(*at) >= wait);
        self.quiet_bridges = later;
        for (host, pid, at) in due {
            if self.clock_exit.is_none() && self.winding.is_none() && self.failure.is_none() {
                self.bridge_died(host, pid, 0, at.max(now - wait));
            }
        }
        let (due, later): (Vec<_>, Vec<_>) =
            self.restarts.drain(..).partition(|(when, _)| *when <= now);
        self.restarts = later;
        for (_, child) in due {
            let rejoin = match child {
                Child::Agent(_) => true,
                Child::Bridge(host) => host == 0,
                Child::Clock => continue,
            };
            self.orders.push(Order::Restart { child, rejoin });
        }
    }

    /// When the core next has something to do if nothing happens first (no exit, no
    /// report, no signal): a restart that falls due, a quiet bridge's successor, after
    /// Ctrl-C the stop to repeat and the clock to kill, and the moment at which a clock
    /// beat that has not moved is news. The shell calls [`SupervisorCore::on_tick`] (and
    /// reads the beat) then at the latest; `None`: nothing is due.
    pub fn poll_timeout(&self) -> Option<Nanos> {
        let t = self.cfg.timeouts;
        let restarts = self.restarts.iter().map(|(when, _)| *when);
        let bridges = (self.quiet_bridges.iter()).map(|(.., at)| *at + t.bridge_respawn);
        let stopping = self.clock_exit.is_none() && self.interrupted;
        let resend = (self.stop_last.filter(|_| stopping)).map(|l| l + ns(t.stop_resend) + 1);
        let kill = (self
            .stop_first
            .filter(|_| stopping && !self.stop_killed && self.clock.is_some()))
        .map(|f| f + ns(t.stop_kill) + 1);
        let running = self.clock_exit.is_none() && self.failure.is_none();
        let watch = self.watchdog.deadline().filter(|_| running);
        restarts
            .chain(bridges)
            .chain(resend)
            .chain(kill)
            .chain(watch)
            .min()
    }

    /// The clock reported step `step`; its first tick went out at `first_tick`.
    pub fn on_progress(&mut self, step: u64, first_tick: Nanos) {
        self.last_step = step;
        self.running = true;
        let early = std::mem::take(&mut self.early_deaths);
        let first = early.into_iter().find(|(.., at)| *at < first_tick);
        if let Some((id, pid, code, _)) = first.filter(|_| self.start_failure.is_none()) {
            // The swarm never ran as asked.
            self.start_failure = Some((id, pid, code));
            self.restarts.clear();
            self.start_failed();
        }
        if let (Some(at), Some(pid)) = (self.cfg.kill_clock_at_step, self.clock) {
            if !self.clock_killed && step >= at {
                self.orders.push(Order::Signal {
                    pid,
                    sig: Sig::Kill,
                });
                self.clock_killed = true;
            }
        }
    }

    /// The agent (id, pid, exit code) whose death before the run's first step failed
    /// the run, if one did.
    pub fn start_failure(&self) -> Option<(usize, u32, i32)> {
        self.start_failure
    }

    /// Why the run failed while it went on, if it did: it was stopped, and must not
    /// report success.
    pub fn failure(&self) -> Option<Failure> {
        self.failure
    }

    /// The orders queued since the last call, in order.
    pub fn take_orders(&mut self) -> Vec<Order> {
        std::mem::take(&mut self.orders)
    }

    /// Every live process, with its child.
    pub fn processes(&self) -> impl Iterator<Item = (u32, Child)> + '_ {
        self.who.iter().map(|(pid, child)| (*pid, *child))
    }

    /// Agent id → its current process.
    pub fn agent_pids(&self) -> &BTreeMap<usize, u32> {
        &self.agents
    }

    /// Host → its bridge's current process.
    pub fn bridge_pids(&self) -> &BTreeMap<u32, u32> {
        &self.bridges
    }

    /// The clock's process, once started.
    pub fn clock_pid(&self) -> Option<u32> {
        self.clock
    }

    /// The clock's exit code and time, once it exited.
    pub fn clock_exit(&self) -> Option<(i32, Nanos)> {
        self.clock_exit
    }

    pub fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// The last step the clock reported.
    pub fn last_step(&self) -> u64 {
        self.last_step
    }

    /// When the last agent exited (ns).
    pub fn agents_gone(&self) -> Nanos {
        self.agents_gone
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::fake::at;

    const MS: u64 = 1_000_000;

    /// A clock (pid 10), agents 0..3 (pids 100..103) and, with `bridges`, bridges of
    /// hosts 0 and 1 (pids 200, 201).
    fn core(cfg: SupervisorConfig, bridges: bool) -> SupervisorCore {
        let mut c = SupervisorCore::new(cfg);
        c.started(Child::Clock, 10, at(0));
        for id in 0..3 {
            c.started(Child::Agent(id), 100 + id as u32, at(0));
        }
        if bridges {
            c.started(Child::Bridge(0), 200, at(0));
            c.started(Child::Bridge(1), 201, at(0));
        }
        assert!(c.take_orders().is_empty(), "a first start is no news");
        c.on_progress(0, at(0));
        c
    }

    /// [`core`] before the clock's first step.
    fn starting(cfg: SupervisorConfig) -> SupervisorCore {
        let mut c = SupervisorCore::new(cfg);
        c.started(Child::Clock, 10, at(0));
        for id in 0..3 {
            c.started(Child::Agent(id), 100 + id as u32, at(0));
        }
        c
    }

    fn respawning(after_ms: u64) -> SupervisorConfig {
        SupervisorConfig {
            respawn_ns: Some(after_ms * MS),
            ..SupervisorConfig::default()
        }
    }

    #[test]
    fn a_dead_agent_is_told_at_once_and_restarted_after_the_delay() {
        let mut c = core(respawning(500), false);
        c.on_exit(101, KILLED, at(7 * MS), at(8 * MS));
        assert_eq!(
            c.take_orders(),
            vec![
                Order::Tell(Control::Dead {
                    agent: 1,
                    pid: 101,
                    exited_ns: 7 * MS
                }),
                Order::AgentDied {
                    id: 1,
                    pid: 101,
                    code: KILLED,
                    respawn_ns: Some(500 * MS),
                },
            ]
        );
        c.on_tick(at(507 * MS));
        assert!(c.take_orders().is_empty(), "not before the delay");
        c.on_tick(at(508 * MS));
        assert_eq!(
            c.take_orders(),
            vec![Order::Restart {
                child: Child::Agent(1),
                rejoin: true
            }]
        );
        c.started(Child::Agent(1), 111, at(0));
        assert_eq!(
            c.take_orders(),
            vec![Order::Tell(Control::Respawned { agent: 1, pid: 111 })]
        );
        assert_eq!(c.agent_pids()[&1], 111);
    }

    /// The pids the queued orders SIGKILL, sorted; any other order fails the test.
    fn only_kills(c: &mut SupervisorCore) -> Vec<u32> {
        let mut killed: Vec<u32> = c
            .take_orders()
            .into_iter()
            .map(|o| match o {
                Order::Signal {
                    pid,
                    sig: Sig::Kill,
                } => pid,
                other => panic!("not a SIGKILL: {other:?}"),
            })
            .collect();
        killed.sort();
        killed
    }

    #[test]
    fn a_start_that_fails_midway_kills_every_process_already_started() {
        let mut c = SupervisorCore::new(SupervisorConfig::default());
        c.started(Child::Clock, 10, at(0));
        c.started(Child::Bridge(0), 11, at(0));
        c.started(Child::Agent(0), 20, at(0));
        c.started(Child::Agent(1), 21, at(0));
        assert!(c.take_orders().is_empty());
        // The spawn of agent 2 failed.
        c.start_failed();
        assert_eq!(only_kills(&mut c), [10, 11, 20, 21]);
    }

    #[test]
    fn an_agent_dead_before_the_first_step_fails_the_run() {
        let mut c = starting(SupervisorConfig::default());
        c.on_exit(101, 101, at(5), at(5));
        // The clock is told at once (its start-up barrier stops waiting for it) ...
        assert!(matches!(
            c.take_orders()[..],
            [
                Order::Tell(Control::Dead { agent: 1, .. }),
                Order::AgentDied { id: 1, .. }
            ]
        ));
        assert_eq!(c.start_failure(), None, "not yet known");
        // ... and its first report says the agent died before tick 0.
        c.on_progress(0, at(6));
        assert_eq!(c.start_failure(), Some((1, 101, 101)));
        assert_eq!(only_kills(&mut c), [10, 100, 102]);
        // A death after tick 0 that the first report finds is one the run survives (a
        // fast run may be far along by then).
        let mut c = starting(SupervisorConfig::default());
        c.on_exit(101, KILLED, at(50), at(50));
        c.take_orders();
        c.on_progress(40, at(6));
        assert_eq!(c.start_failure(), None);
        assert!(c.take_orders().is_empty());
        // A scheduled kill at step 0 is no start failure, and once the run has a step a
        // death is one the run survives.
        let mut c = starting(SupervisorConfig {
            scheduled_kills: vec![1],
            ..SupervisorConfig::default()
        });
        c.on_exit(101, KILLED, at(5), at(5));
        assert_eq!(c.start_failure(), None);
        let mut c = core(SupervisorConfig::default(), false);
        c.on_exit(101, 101, at(5), at(5));
        assert_eq!(c.start_failure(), None);
    }

    #[test]
    fn without_respawn_a_dead_agent_stays_dead() {
        let mut c = core(SupervisorConfig::default(), false);
        c.on_exit(100, 1, at(MS), at(MS));
        c.on_tick(at(3_600_000 * MS));
        assert!(!c
            .take_orders()
            .iter()
            .any(|o| matches!(o, Order::Restart { .. })));
    }

    #[test]
    fn exits_are_classified_by_code_schedule_and_stop() {
        assert_eq!(classify(KILLED, true, false), AgentExit::Scheduled);
        assert_eq!(classify(KILLED, false, false), AgentExit::Died);
        assert_eq!(classify(1, true, false), AgentExit::Died);
        assert_eq!(classify(0, false, false), AgentExit::Quiet);
        assert_eq!(classify(143, false, true), AgentExit::Quiet);
    }

    #[test]
    fn a_scheduled_kill_is_not_shown_as_a_loss() {
        let cfg = SupervisorConfig {
            scheduled_kills: vec![2],
            ..SupervisorConfig::default()
        };
        let mut c = core(cfg, false);
        c.on_exit(102, KILLED, at(MS), at(MS));
        let orders = c.take_orders();
        assert!(matches!(
            orders[..],
            [Order::Tell(Control::Dead { agent: 2, .. })]
        ));
    }

    #[test]
    fn a_dead_bridge_is_a_partition_healed_after_the_bridge_respawn() {
        let mut c = core(on_two_hosts(), true);
        c.on_exit(200, KILLED, at(5 * MS), at(5 * MS));
        c.on_exit(201, KILLED, at(5 * MS), at(5 * MS));
        assert_eq!(
            c.take_orders(),
            vec![
                Order::BridgeDied {
                    host: 0,
                    pid: 200,
                    code: KILLED
                },
                // Only the supervisor can say the clock host's bridge is gone.
                Order::Tell(Control::Partitioned { agent: 2 }),
                Order::BridgeDied {
                    host: 1,
                    pid: 201,
                    code: KILLED
                },
            ]
        );
        c.on_tick(at(204 * MS));
        assert!(c.take_orders().is_empty());
        c.on_tick(at(205 * MS));
        assert_eq!(
            c.take_orders(),
            vec![
                Order::Restart {
                    child: Child::Bridge(0),
                    rejoin: true
                },
                Order::Restart {
                    child: Child::Bridge(1),
                    rejoin: false
                },
            ],
            "only the clock host's successor rejoins"
        );
        assert_eq!(c.failure(), None);
    }

    /// Agents 0 and 1 on the clock's host, agent 2 on host 1.
    fn on_two_hosts() -> SupervisorConfig {
        SupervisorConfig {
            remote_agents: 2..3,
            ..SupervisorConfig::default()
        }
    }

    #[test]
    fn a_bridge_that_keeps_dying_at_its_start_fails_the_run_loudly() {
        let mut c = core(on_two_hosts(), true);
        let mut pid = 200;
        let mut now = at(5_000 * MS);
        for _ in 0..2 {
            c.on_exit(pid, 1, now, now);
            c.on_tick(now + 200 * MS);
            let restarted = c.take_orders().contains(&Order::Restart {
                child: Child::Bridge(0),
                rejoin: true,
            });
            assert!(restarted);
            pid += 10;
            now += 200 * MS;
            c.started(Child::Bridge(0), pid, now);
            now += 50 * MS;
        }
        c.on_exit(pid, 1, now, now);
        assert_eq!(
            c.take_orders(),
            vec![
                Order::BridgeDied {
                    host: 0,
                    pid,
                    code: 1
                },
                Order::Tell(Control::Partitioned { agent: 2 }),
                Order::Failed(Failure::BridgeGaveUp {
                    host: 0,
                    tries: 3,
                    code: 1,
                    settle_ms: 2000,
                }),
                Order::Tell(Control::Stop),
            ]
        );
        c.on_tick(now + 10_000 * MS);
        assert!(c.take_orders().is_empty(), "no new bridge");
        assert_eq!(
            c.failure(),
            Some(Failure::BridgeGaveUp {
                host: 0,
                tries: 3,
                code: 1,
                settle_ms: 2000,
            })
        );
        // The other host's bridge dying now is no news: the run is stopping.
        c.on_exit(201, KILLED, now, now);
        assert!(c.take_orders().is_empty());
    }

    #[test]
    fn a_stop_is_resent_every_100_ms_and_the_clock_killed_after_800_ms() {
        let mut c = core(respawning(100), false);
        let mut stops = 0;
        let mut kills = 0;
        for t in (0..=900).step_by(10) {
            c.on_stop_signal(at(1_000 * MS + t * MS));
            for o in c.take_orders() {
                match o {
                    Order::Tell(Control::Stop) => stops += 1,
                    Order::Signal {
                        pid: 10,
                        sig: Sig::Kill,
                    } => kills += 1,
                    other => panic!("{other:?}"),
                }
            }
        }
        assert_eq!(stops, 9, "at 0, 110, 220, ... 880 ms");
        assert!(kills >= 1 && c.interrupted());
        // During a stop a dead agent is not restarted, and its exit is no news.
        c.on_exit(100, 143, at(2_000 * MS), at(2_000 * MS));
        c.on_tick(at(9_000 * MS));
        assert_eq!(
            c.take_orders(),
            vec![Order::Tell(Control::Dead {
                agent: 0,
                pid: 100,
                exited_ns: 2_000 * MS
            })]
        );
    }

    #[test]
    fn the_clock_is_killed_once_at_its_step() {
        let cfg = SupervisorConfig {
            kill_clock_at_step: Some(50),
            ..SupervisorConfig::default()
        };
        let mut c = core(cfg, false);
        c.on_progress(49, at(0));
        assert!(c.take_orders().is_empty());
        c.on_progress(50, at(0));
        c.on_progress(51, at(0));
        assert_eq!(
            c.take_orders(),
            vec![Order::Signal {
                pid: 10,
                sig: Sig::Kill
            }]
        );
        assert_eq!(c.last_step(), 51);
    }

    #[test]
    fn wind_down_waits_two_seconds_then_forces_and_gives_up_a_second_later() {
        let mut c = core(respawning(100), true);
        c.on_exit(10, 0, at(MS), at(MS));
        assert_eq!(c.clock_exit(), Some((0, at(MS))));
        let t0 = at(10 * MS);
        assert_eq!(
            c.wind_down(t0),
            WindDown::Wait {
                until: t0 + 2_000 * MS
            }
        );
        assert!(
            c.take_orders().is_empty(),
            "no stop: they were told by the clock"
        );
        c.on_exit(100, 0, t0 + 5 * MS, t0 + 5 * MS);
        assert!(
            c.take_orders().is_empty(),
            "an exit in the wind-down is no news"
        );
        assert_eq!(
            c.wind_down(t0 + 5 * MS),
            WindDown::Wait {
                until: t0 + 2_000 * MS
            }
        );
        let forced = t0 + 2_000 * MS;
        assert_eq!(
            c.wind_down(forced),
            WindDown::Wait {
                until: forced + 1_000 * MS
            }
        );
        let kills = c.take_orders();
        assert_eq!(kills.len(), 4, "the live agents and bridges: {kills:?}");
        assert!(kills
            .iter()
            .all(|o| matches!(o, Order::Signal { sig: Sig::Kill, .. })));
        assert_eq!(c.wind_down(forced + 1_000 * MS), WindDown::Done);
        assert_eq!(c.agents_gone(), t0 + 5 * MS);
    }

    #[test]
    fn an_interrupted_wind_down_terms_everyone_and_ends_when_all_are_gone() {
        let mut c = core(SupervisorConfig::default(), false);
        c.on_stop_signal(at(0));
        c.on_exit(10, 130, at(MS), at(MS));
        c.take_orders();
        assert!(matches!(c.wind_down(at(2 * MS)), WindDown::Wait { .. }));
        let terms = c.take_orders();
        assert_eq!(terms.len(), 3);
        assert!(terms
            .iter()
            .all(|o| matches!(o, Order::Signal { sig: Sig::Term, .. })));
        for pid in 100..103 {
            c.on_exit(pid, 143, at(3 * MS), at(3 * MS));
        }
        assert_eq!(c.wind_down(at(3 * MS)), WindDown::Done);
        assert!(c.take_orders().is_empty());
    }
    #[test]
    fn an_agent_that_keeps_dying_at_its_start_fails_the_run_loudly() {
        let mut c = core(respawning(200), false);
        let mut pid = 101;
        let mut now = at(5_000 * MS);
        for i in 0..3 {
            c.on_exit(pid, 2, now, now);
            let orders = c.take_orders();
            if i < 2 {
                c.on_tick(now + 200 * MS);
                assert!(c.take_orders().contains(&Order::Restart {
                    child: Child::Agent(1),
                    rejoin: true,
                }));
                pid = 300 + i;
                now += 200 * MS;
                c.started(Child::Agent(1), pid, now);
                assert_eq!(
                    c.take_orders(),
                    vec![Order::Tell(Control::Respawned { agent: 1, pid })]
                );
                now += 50 * MS;
            } else {
                let failure = Failure::AgentGaveUp {
                    id: 1,
                    tries: 3,
                    code: 2,
                    settle_ms: 2000,
                };
                assert!(orders.contains(&Order::Failed(failure)), "{orders:?}");
                assert!(orders.contains(&Order::Tell(Control::Stop)));
                assert_eq!(c.failure(), Some(failure));
            }
        }
        c.on_tick(now + 10_000 * MS);
        assert!(c.take_orders().is_empty(), "no new agent");
    }

    #[test]
    fn a_quiet_exit_is_never_respawned() {
        let mut c = core(respawning(0), false);
        c.on_exit(101, 0, at(10 * MS), at(10 * MS));
        c.on_tick(at(20 * MS));
        assert!(!c
            .take_orders()
            .iter()
            .any(|o| matches!(o, Order::Restart { .. })));
    }

    #[test]
    fn a_clock_whose_beat_stops_is_inspected_once_then_killed() {
        let mut c = core(
            SupervisorConfig {
                clock_stuck_ns: 3_000 * MS,
                ..SupervisorConfig::default()
            },
            false,
        );
        // Not yet beating: never inspected.
        c.on_clock_beat(0, at(100_000 * MS));
        assert!(c.take_orders().is_empty());
        c.on_clock_beat(1, at(0));
        c.on_clock_beat(7, at(1_000 * MS));
        c.on_clock_beat(7, at(3_900 * MS));
        assert!(
            c.take_orders().is_empty(),
            "2.9 s silent is within the limit"
        );
        c.on_clock_beat(7, at(4_100 * MS));
        assert_eq!(
            c.take_orders(),
            vec![Order::InspectClock {
                pid: 10,
                silent_ns: 3_100 * MS
            }]
        );
        c.on_clock_beat(7, at(4_200 * MS));
        assert!(c.take_orders().is_empty(), "asked once");
        c.clock_stuck(true, at(4_300 * MS));
        let failure = Failure::ClockStuck {
            pid: 10,
            stopped: true,
            silent_ms: 3_300,
        };
        assert_eq!(
            c.take_orders(),
            vec![
                Order::Failed(failure),
                Order::Tell(Control::Stop),
                Order::Signal {
                    pid: 10,
                    sig: Sig::Kill
                }
            ]
        );
        assert!(failure.to_string().contains("stopped (SIGSTOP)"));
    }

    #[test]
    fn a_clock_writing_its_files_is_not_stuck() {
        let mut c = core(
            SupervisorConfig {
                clock_stuck_ns: 3_000 * MS,
                ..SupervisorConfig::default()
            },
            false,
        );
        c.on_clock_beat(5, at(0));
        c.on_clock_beat(BEAT_FINISHING, at(1_000 * MS));
        c.on_clock_beat(BEAT_FINISHING, at(60_000 * MS));
        assert!(c.take_orders().is_empty());
    }

    #[test]
    fn a_bridge_that_ends_cleanly_with_the_run_is_no_partition() {
        let mut c = core(on_two_hosts(), true);
        c.on_exit(201, 0, at(5_000 * MS), at(5_000 * MS));
        c.on_tick(at(5_100 * MS));
        assert!(c.take_orders().is_empty(), "not news yet");
        // The clock ends the run within the moment: nothing to report.
        c.on_exit(10, 0, at(5_150 * MS), at(5_150 * MS));
        c.on_tick(at(6_000 * MS));
        assert!(c.take_orders().is_empty(), "no partition, no new bridge");
        // Exit 0 while the clock goes on (stopped by hand) is a partition after all.
        let mut c = core(on_two_hosts(), true);
        c.on_exit(201, 0, at(5_000 * MS), at(5_000 * MS));
        c.on_tick(at(5_300 * MS));
        let orders = c.take_orders();
        assert!(
            orders.contains(&Order::BridgeDied {
                host: 1,
                pid: 201,
                code: 0
            }),
            "{orders:?}"
        );
    }

    #[test]
    fn the_supervisor_says_when_it_next_has_something_to_do() {
        let mut c = core(
            SupervisorConfig {
                clock_stuck_ns: 3_000 * MS,
                ..respawning(500)
            },
            false,
        );
        assert_eq!(c.poll_timeout(), None, "nothing is due, nothing is watched");
        c.on_exit(101, 1, at(10 * MS), at(10 * MS));
        c.take_orders();
        assert_eq!(c.poll_timeout(), Some(at(510 * MS)), "agent 1's restart");
        c.on_tick(at(509 * MS));
        assert!(c.take_orders().is_empty(), "not before");
        c.on_tick(at(510 * MS));
        assert!(matches!(c.take_orders()[..], [Order::Restart { .. }]));
        assert_eq!(c.poll_timeout(), None);
        c.on_clock_beat(4, at(1_000 * MS));
        assert_eq!(
            c.poll_timeout(),
            Some(at(4_000 * MS + 1)),
            "the beat, unmoved, is news just past the limit"
        );
        c.on_clock_beat(4, at(4_000 * MS + 1));
        assert!(matches!(c.take_orders()[..], [Order::InspectClock { .. }]));
        assert_eq!(c.poll_timeout(), None, "asked once");
        let t = crate::Timeouts::default();
        let mut c = core(SupervisorConfig::default(), false);
        c.on_stop_signal(at(2_000 * MS));
        c.take_orders();
        assert_eq!(
            c.poll_timeout(),
            Some(at(2_000 * MS + ns(t.stop_resend) + 1)),
            "the stop, repeated"
        );
        c.on_stop_signal(at(2_000 * MS + ns(t.stop_kill) + 1));
        assert!(c.take_orders().contains(&Order::Signal {
            pid: 10,
            sig: Sig::Kill
        }));
        assert_eq!(
            c.poll_timeout(),
            Some(at(2_000 * MS + ns(t.stop_kill) + 1 + ns(t.stop_resend) + 1)),
            "the kill is sent once: only the stop's repeat is due"
        );
        c.on_exit(10, KILLED, at(2_900 * MS), at(2_900 * MS));
        assert_eq!(
            c.poll_timeout(),
            None,
            "the clock is gone: the wind-down's turn"
        );
    }
}
