//! One agent's whole step: perceive → control → integrate, as a pure function of its
//! inputs (the agent's generator state included).

use glam::DVec3;

use crate::context::StepContext;
use crate::controller::{Controller, Perception};
use crate::delay::{DelayQueues, StepView};
use crate::noise::NoiseStream;
use crate::observations::{age, Observed, Others, SharedPerception};
use crate::params::{AgentParams, Neighbors, OwnState};
use crate::sat::sat;

/// Position and velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    pub p: DVec3,
    pub v: DVec3,
}

/// An agent: its id, parameters, noise generator and scratch space.
#[derive(Clone, Debug)]
pub struct Agent {
    pub id: u32,
    pub params: AgentParams,
    rng: NoiseStream,
}

thread_local! {
    /// The perception of the agent being stepped on this thread. One buffer per thread,
    /// not per agent: a buffer per agent is N² records written per step, which no cache
    /// holds at large N; one per thread stays in L2.
    static OTHERS: std::cell::RefCell<Vec<Observed>> = const { std::cell::RefCell::new(Vec::new()) };
    /// The step's block of standard normals, 9 per other roster agent, for the same reason.
    static NORMALS: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Agent {
    pub fn new(id: u32, params: AgentParams, seed: u64) -> Self {
        Self::with_rng(id, params, NoiseStream::for_agent(seed, id))
    }

    /// An agent with its noise generator given (see [`NoiseStream::for_agents`]).
    pub fn with_rng(id: u32, params: AgentParams, rng: NoiseStream) -> Self {
        Agent { id, params, rng }
    }

    /// Runs step k: returns the control u_i[k] and the next state (p_i[k+1], v_i[k+1]).
    ///
    /// `own` is the agent's true current state; `queues` holds every sample it has
    /// received (its own included), keyed by the step they were taken at.
    pub fn step(
        &mut self,
        controller: &mut dyn Controller,
        ctx: &StepContext<'_>,
        own: Kinematics,
        queues: &impl DelayQueues,
    ) -> (DVec3, Kinematics) {
        let u = self.control(controller, ctx, own, queues);
        (u, integrate(own, u, ctx.dt, self.params.v_max))
    }

    /// Perceive and control, without integrating.
    pub fn control(
        &mut self,
        controller: &mut dyn Controller,
        ctx: &StepContext<'_>,
        own: Kinematics,
        queues: &impl DelayQueues,
    ) -> DVec3 {
        self.control_sharing(controller, ctx, own, queues, None)
    }

    /// The step `ctx.step` this agent's delay makes it perceive: k − d, or 0 early on.
    pub fn seen_step(&self, ctx: &StepContext<'_>) -> u64 {
        ctx.step.saturating_sub(self.params.delay_steps(ctx.dt))
    }

    /// [`Agent::control`], taking the others from `shared` when it answers for this
    /// agent (no noise, the same step seen, built from these `queues`), else perceiving
    /// them itself. The result is the same either way, to the bit.
    pub fn control_sharing(
        &mut self,
        controller: &mut dyn Controller,
        ctx: &StepContext<'_>,
        own: Kinematics,
        queues: &impl DelayQueues,
        shared: Option<&SharedPerception>,
    ) -> DVec3 {
        let seen = self.seen_step(ctx);
        let (id, params) = (self.id, self.params);
        let mut decide = |others: Others<'_>| {
            let (p, v) = match ctx.reading.own_state {
                OwnState::Current => (own.p, own.v),
                OwnState::Delayed => queues.at(id, seen).map_or((own.p, own.v), |s| (s.p, s.v)),
            };
            let perception = Perception {
                step: ctx.step,
                t: ctx.time(),
                dt: ctx.dt,
                p,
                v,
                p_true: own.p,
                neighbors: ctx.reading.neighbors,
                others,
            };
            controller.control(&params, &perception)
        };
        if let Some(shared) = shared.filter(|s| s.answers(ctx, seen)) {
            return decide(shared.others_of(id));
        }
        let sigmas = ctx.noise.map(|n| n.sigmas(ctx.time()));
        OTHERS.with_borrow_mut(|others| {
            self.perceive(ctx, seen, sigmas, queues, others);
            decide(Others::from(&others[..]))
        })
    }

    /// Runs perceive → control of step `ctx.step` from `queues` and throws the result
    /// away: the generator is a copy, and the controller is `stand_in`, one made for the
    /// rehearsal (the agent's own may keep state). What it leaves behind is a warm
    /// process: the perception buffers grown to the roster, and the code of this very
    /// `queues` type and of the law paged in. An agent process rehearses once before the
    /// run, so its first real step costs what any other step costs.
    pub fn rehearse(
        &self,
        stand_in: &mut dyn Controller,
        ctx: &StepContext<'_>,
        own: Kinematics,
        queues: &impl DelayQueues,
    ) {
        self.clone().control(stand_in, ctx, own, queues);
    }

    /// Fills `others` with what this agent perceives of every other roster agent at
    /// step `ctx.step`, from the samples of step `seen`, noise drawn in roster order.
    fn perceive(
        &mut self,
        ctx: &StepContext<'_>,
        seen: u64,
        sigmas: Option<(f64, f64, f64)>,
        queues: &impl DelayQueues,
        others: &mut Vec<Observed>,
    ) {
        debug_assert!(
            ctx.roster.windows(2).all(|w| w[0] < w[1]),
            "roster must be ascending"
        );
        let m = ctx.roster.len() - usize::from(ctx.roster.binary_search(&self.id).is_ok());
        let Some((sp, sv, su)) = sigmas else {
            write_records(ctx, self.id, seen, queues, m, others, |_, o| o);
            return;
        };
        // One block for every other roster agent, whatever its sample: the generator
        // stays in step with every other engine even when a sample is missing.
        NORMALS.with_borrow_mut(|block| {
            block.resize(9 * m, 0.0);
            self.rng.fill(block);
            write_records(ctx, self.id, seen, queues, m, others, |k, o| {
                let z = &block[9 * k..9 * k + 9];
                Observed {
                    p: o.p + sp * DVec3::new(z[0], z[1], z[2]),
                    v: o.v + sv * DVec3::new(z[3], z[4], z[5]),
                    u: o.u + su * DVec3::new(z[6], z[7], z[8]),
                    ..o
                }
            });
        });
    }
}

/// What a perception buffer is grown with before it is written.
const BLANK: Observed = Observed {
    id: 0,
    p: DVec3::ZERO,
    v: DVec3::ZERO,
    u: DVec3::ZERO,
    p_true: DVec3::ZERO,
    age: 0,
};

/// Sets `others` to the records of the other roster agents (there are `m`) that have a
/// sample of step `seen`, each passed through `finish(k, record)` with k its place
/// among those `m`.
///
/// The records are written by index into a buffer already as long as the roster, not
/// pushed: a push may grow the buffer, so each record went through the stack first.
#[inline(always)]
fn write_records(
    ctx: &StepContext<'_>,
    own_id: u32,
    seen: u64,
    queues: &impl DelayQueues,
    m: usize,
    others: &mut Vec<Observed>,
    mut finish: impl FnMut(usize, Observed) -> Observed,
) {
    let with_true = ctx.reading.neighbors == Neighbors::True;
    let at_seen = queues.at_step(seen);
    let at_now = queues.at_step(ctx.step);
    if others.len() < m {
        others.resize(m, BLANK);
    }
    let out = &mut others[..m];
    let mut n = 0;
    let others_of_roster = ctx.roster.iter().filter(|&&j| j != own_id);
    for (k, &j) in others_of_roster.enumerate() {
        // The true position first: a lookup may call out of line, and no sample field
        // should be live across a call (every vector register would go to the stack).
        let now_p = if with_true {
            at_now.get(j).map(|now| now.p)
        } else {
            None
        };
        if let Some(s) = at_seen.get(j) {
            let record = Observed {
                id: j,
                p: s.p,
                v: s.v,
                u: s.u,
                p_true: now_p.unwrap_or(s.p),
                age: age(ctx.step, s.step),
            };
            out[n] = finish(k, record);
            n += 1;
        }
    }
    others.truncate(n);
}

/// Semi-implicit Euler: v[k+1] = sat(v[k] + dt·u[k], v_max), p[k+1] = p[k] + dt·v[k+1].
pub fn integrate(own: Kinematics, u: DVec3, dt: f64, v_max: f64) -> Kinematics {
    let v = sat(own.v + dt * u, v_max);
    Kinematics {
        p: own.p + dt * v,
        v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::Flocking;
    use crate::delay::SwarmQueues;
    use crate::noise::NoiseSchedule;
    use crate::params::Reading;
    use crate::sample::Sample;

    fn sample(step: u64, p: DVec3) -> Sample {
        Sample {
            step,
            p,
            v: DVec3::ZERO,
            u: DVec3::ZERO,
        }
    }

    /// A control call at the origin, standing still.
    const AT_REST: Kinematics = Kinematics {
        p: DVec3::ZERO,
        v: DVec3::ZERO,
    };

    /// Step 0 with the noise on, so a test can predict the draws from the block.
    fn noisy_step_zero<'a>(noise: &'a NoiseSchedule, roster: &'a [u32]) -> StepContext<'a> {
        StepContext {
            step: 0,
            dt: 0.02,
            reading: Reading::default(),
            noise: Some(noise),
            roster,
        }
    }

    /// A controller that reports what it perceived, to test perception alone.
    struct Spy;
    impl Controller for Spy {
        fn name(&self) -> &str {
            "spy"
        }
        fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
            view.others
                .iter()
                .next()
                .map_or(DVec3::splat(-1.0), |o| o.p)
        }
    }

    #[test]
    fn integration_is_semi_implicit() {
        let own = Kinematics {
            p: DVec3::ZERO,
            v: DVec3::new(1.0, 0.0, 0.0),
        };
        let next = integrate(own, DVec3::new(0.0, 1.0, 0.0), 0.1, 100.0);
        let v = sat(DVec3::new(1.0, 0.1, 0.0), 100.0);
        assert_eq!(next.v, v);
        assert_eq!(next.p, 0.1 * v);
    }

    #[test]
    fn delayed_perception_reads_step_k_minus_d() {
        let params = AgentParams {
            tau: 0.1,
            ..AgentParams::PAPER_FDA
        }; // d = 5 at dt = 0.02
        let mut queues = SwarmQueues::new(2, 5);
        for s in 0..=12 {
            queues.push(1, sample(s, DVec3::splat(s as f64)));
            queues.push(0, sample(s, DVec3::ZERO));
        }
        let mut agent = Agent::new(0, params, 1);
        let roster = [0, 1];
        let ctx = |step| StepContext {
            step,
            dt: 0.02,
            reading: Reading::default(),
            noise: None,
            roster: &roster,
        };
        let own = Kinematics {
            p: DVec3::ZERO,
            v: DVec3::ZERO,
        };
        assert_eq!(
            agent.control(&mut Spy, &ctx(12), own, &queues),
            DVec3::splat(7.0)
        );
        // Before d steps exist it sees step 0... of what is still kept: a fresh queues.
        let mut fresh = SwarmQueues::new(2, 5);
        fresh.push(1, sample(0, DVec3::splat(0.5)));
        fresh.push(1, sample(1, DVec3::splat(1.5)));
        assert_eq!(
            agent.control(&mut Spy, &ctx(3), own, &fresh),
            DVec3::splat(0.5)
        );
    }

    #[test]
    fn noise_is_drawn_for_every_roster_agent_in_id_order() {
        let params = AgentParams::PAPER_FDA;
        let noise = NoiseSchedule::PAPER;
        let mut queues = SwarmQueues::new(3, 0);
        for j in 0..3 {
            queues.push(j, sample(0, DVec3::splat(j as f64)));
        }
        let roster = [0, 1, 2];
        let ctx = noisy_step_zero(&noise, &roster);
        let own = AT_REST;
        // Agent 0 perceives 1 then 2; agent 0's generator: p, v, u of 1, then of 2.
        struct All;
        impl Controller for All {
            fn name(&self) -> &str {
                "all"
            }
            fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
                assert_eq!(view.others.len(), 2);
                let others: Vec<_> = view.others.iter().collect();
                assert_eq!(others[0].id, 1);
                others[1].u
            }
        }
        let mut agent = Agent::new(0, params, 42);
        let got = agent.control(&mut All, &ctx, own, &queues);
        let (_, _, su) = noise.sigmas(0.0);
        // The second other's u-noise is the 6th triple of the block: p1 v1 u1 p2 v2 u2.
        let mut block = [0.0; 18];
        NoiseStream::for_agent(42, 0).fill(&mut block);
        assert_eq!(got, su * DVec3::new(block[15], block[16], block[17]));
    }

    #[test]
    fn a_missing_sample_keeps_its_place_in_the_block() {
        // Agent 1 has no sample: agent 0 perceives only 2, with the block's second
        // 9 normals, as if 1 had been perceived too.
        let noise = NoiseSchedule::PAPER;
        let mut queues = SwarmQueues::new(3, 0);
        for j in [0, 2] {
            queues.push(j, sample(0, DVec3::splat(j as f64)));
        }
        let roster = [0, 1, 2];
        let ctx = noisy_step_zero(&noise, &roster);
        let own = AT_REST;
        let mut seen = Seen(Vec::new());
        Agent::new(0, AgentParams::PAPER_FDA, 42).control(&mut seen, &ctx, own, &queues);
        let mut block = [0.0; 18];
        NoiseStream::for_agent(42, 0).fill(&mut block);
        let (sp, sv, su) = noise.sigmas(0.0);
        let z = |i: usize| DVec3::new(block[i], block[i + 1], block[i + 2]);
        assert_eq!(
            seen.0,
            [Observed {
                id: 2,
                p: DVec3::splat(2.0) + sp * z(9),
                v: sv * z(12),
                u: su * z(15),
                p_true: DVec3::splat(2.0),
                age: 0,
            }]
        );
    }

    /// Keeps what it perceived.
    struct Seen(Vec<crate::observations::Observed>);
    impl Controller for Seen {
        fn name(&self) -> &str {
            "seen"
        }
        fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
            self.0 = view.others.iter().collect();
            DVec3::ZERO
        }
    }

    #[test]
    fn a_shared_perception_equals_each_agents_own() {
        use crate::delay::SnapshotQueue;
        use crate::params::Neighbors;
        let n = 40;
        // One queue for every perceiver, as the in-process engine keeps it; agent 5 has
        // no sample at step 3 and agent 9 is not in the roster.
        let mut queues = SnapshotQueue::new(n, 10, u32::MAX);
        for step in 0..=12u64 {
            let row = (0..n)
                .map(|j| {
                    let f = (j as f64 * 0.37 + step as f64 * 0.11).sin();
                    (!(j == 5 && step == 3)).then(|| Sample {
                        step,
                        p: DVec3::new(f * 6.0, j as f64 * 0.3, -f),
                        v: DVec3::new(f, 0.2, 0.1 * j as f64),
                        u: DVec3::splat(f * 0.5),
                    })
                })
                .collect::<Vec<_>>();
            queues.push_snapshot(step, row);
        }
        let roster: Vec<u32> = (0..n as u32).filter(|&j| j != 9).collect();
        for neighbors in [Neighbors::Perceived, Neighbors::True] {
            for own_state in [OwnState::Current, OwnState::Delayed] {
                let ctx = StepContext {
                    step: 12,
                    dt: 0.02,
                    reading: Reading {
                        neighbors,
                        own_state,
                    },
                    noise: None,
                    roster: &roster,
                };
                for tau in [0.0, 0.18] {
                    let params = AgentParams {
                        tau,
                        ..AgentParams::PAPER_FDA
                    };
                    let probe = Agent::new(0, params, 1);
                    let mut shared = SharedPerception::default();
                    shared.build(&ctx, probe.seen_step(&ctx), &queues);
                    for &i in &roster {
                        let own = Kinematics {
                            p: DVec3::new(i as f64 * 0.2, 1.0, 0.0),
                            v: DVec3::X,
                        };
                        let mut a = Agent::new(i, params, 1);
                        let (mut alone, mut sharing) = (Seen(Vec::new()), Seen(Vec::new()));
                        a.control(&mut alone, &ctx, own, &queues);
                        a.control_sharing(&mut sharing, &ctx, own, &queues, Some(&shared));
                        assert_eq!(alone.0, sharing.0, "agent {i}, {neighbors:?}, tau {tau}");
                        assert!(alone.0.iter().all(|o| o.id != i && o.id != 9));
                        let u = a.control(&mut Flocking, &ctx, own, &queues);
                        let v = a.control_sharing(&mut Flocking, &ctx, own, &queues, Some(&shared));
                        assert_eq!(
                            u.to_array().map(f64::to_bits),
                            v.to_array().map(f64::to_bits)
                        );
                    }
                }
            }
        }
        // Not for a noisy step, nor for another step seen: the agent perceives itself.
        let noise = NoiseSchedule::PAPER;
        let mut shared = SharedPerception::default();
        let quiet = StepContext {
            step: 12,
            dt: 0.02,
            reading: Reading::default(),
            noise: None,
            roster: &roster,
        };
        shared.build(&quiet, 12, &queues);
        assert!(shared.answers(&quiet, 12));
        assert!(!shared.answers(&quiet, 11));
        assert!(!shared.answers(
            &StepContext {
                noise: Some(&noise),
                ..quiet
            },
            12
        ));
    }

    #[test]
    fn step_is_deterministic() {
        let mut queues = SwarmQueues::new(3, 20);
        let pos = [
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 3.0, 1.0),
        ];
        for (j, p) in pos.iter().enumerate() {
            queues.push(j as u32, sample(0, *p));
        }
        let roster = [0, 1, 2];
        let noise = NoiseSchedule::PAPER;
        let ctx = StepContext {
            step: 0,
            dt: 0.02,
            reading: Reading::default(),
            noise: Some(&noise),
            roster: &roster,
        };
        let own = Kinematics {
            p: DVec3::ZERO,
            v: DVec3::new(0.3, 0.0, 0.0),
        };
        let params = AgentParams {
            tau: 0.4,
            ..AgentParams::PAPER_FDA
        };
        let a = Agent::new(0, params, 9).step(&mut Flocking, &ctx, own, &queues);
        let b = Agent::new(0, params, 9).step(&mut Flocking, &ctx, own, &queues);
        assert_eq!(a, b);
        let c = Agent::new(0, params, 10).step(&mut Flocking, &ctx, own, &queues);
        assert_ne!(a, c);
    }
}
