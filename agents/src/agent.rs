//! One agent's whole step: perceive → control → integrate, as a pure function of its
//! inputs (the agent's generator state included).

use glam::DVec3;

use crate::controller::{Controller, Observed, Perception};
use crate::delay::{DelayQueues, StepView};
use crate::noise::{NoiseSchedule, SeedStream};
use crate::params::{AgentParams, Neighbors, OwnState, Reading};
use crate::sat::sat;

/// Position and velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    pub p: DVec3,
    pub v: DVec3,
}

/// What is the same for every agent at one step.
#[derive(Clone, Copy, Debug)]
pub struct StepContext<'a> {
    pub step: u64,
    pub dt: f64,
    pub reading: Reading,
    pub noise: Option<&'a NoiseSchedule>,
    /// The live agents, in ascending id order.
    pub roster: &'a [u32],
}

impl StepContext<'_> {
    /// t = step · dt.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }
}

/// An agent: its id, parameters, noise generator and scratch space.
#[derive(Clone, Debug)]
pub struct Agent {
    pub id: u32,
    pub params: AgentParams,
    rng: SeedStream,
}

thread_local! {
    /// The perception of the agent being stepped on this thread. One buffer per thread,
    /// not per agent: at n = 1000 a buffer per agent was 100 MB written per step, which
    /// no cache holds; one per thread stays in L2.
    static OTHERS: std::cell::RefCell<Vec<Observed>> = const { std::cell::RefCell::new(Vec::new()) };
}

impl Agent {
    pub fn new(id: u32, params: AgentParams, seed: u64) -> Self {
        Self::with_rng(id, params, SeedStream::for_agent(seed, id))
    }

    /// An agent with its noise generator given (see [`SeedStream::for_agents`]).
    pub fn with_rng(id: u32, params: AgentParams, rng: SeedStream) -> Self {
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
        let k = ctx.step;
        let t = ctx.time();
        let seen = k.saturating_sub(self.params.delay_steps(ctx.dt));
        let sigmas = ctx.noise.map(|n| n.sigmas(t));
        OTHERS.with_borrow_mut(|others| {
            self.perceive(ctx, seen, sigmas, queues, others);
            let (p, v) = match ctx.reading.own_state {
                OwnState::Current => (own.p, own.v),
                OwnState::Delayed => queues
                    .at(self.id, seen)
                    .map_or((own.p, own.v), |s| (s.p, s.v)),
            };
            let perception = Perception {
                step: k,
                t,
                p,
                v,
                p_true: own.p,
                neighbors: ctx.reading.neighbors,
                others,
            };
            controller.control(&self.params, &perception)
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
        let k = ctx.step;
        others.clear();
        let at_seen = queues.at_step(seen);
        let at_now = queues.at_step(k);
        debug_assert!(
            ctx.roster.windows(2).all(|w| w[0] < w[1]),
            "roster must be ascending"
        );
        for &j in ctx.roster {
            if j == self.id {
                continue;
            }
            // Draw first, whatever the sample: the generator stays in step with every
            // other engine even when a sample is missing.
            let noise = sigmas.map(|(sp, sv, su)| {
                (
                    self.rng.gaussian3(sp),
                    self.rng.gaussian3(sv),
                    self.rng.gaussian3(su),
                )
            });
            let Some(sample) = at_seen.get(j) else {
                continue;
            };
            let p_true = match ctx.reading.neighbors {
                Neighbors::True => at_now.get(j).map_or(sample.p, |s| s.p),
                // Not read by the law: skip the lookup.
                Neighbors::Perceived => sample.p,
            };
            let (np, nv, nu) = noise.unwrap_or((DVec3::ZERO, DVec3::ZERO, DVec3::ZERO));
            let (p, v, u) = if sigmas.is_some() {
                (sample.p + np, sample.v + nv, sample.u + nu)
            } else {
                (sample.p, sample.v, sample.u)
            };
            others.push(Observed {
                id: j,
                p,
                v,
                u,
                p_true,
            });
        }
    }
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
    use crate::sample::Sample;

    fn sample(step: u64, p: DVec3) -> Sample {
        Sample {
            step,
            p,
            v: DVec3::ZERO,
            u: DVec3::ZERO,
        }
    }

    /// A controller that reports what it perceived, to test perception alone.
    struct Spy;
    impl Controller for Spy {
        fn name(&self) -> &str {
            "spy"
        }
        fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
            view.others.first().map_or(DVec3::splat(-1.0), |o| o.p)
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
        let ctx = StepContext {
            step: 0,
            dt: 0.02,
            reading: Reading::default(),
            noise: Some(&noise),
            roster: &roster,
        };
        let own = Kinematics {
            p: DVec3::ZERO,
            v: DVec3::ZERO,
        };
        // Agent 0 perceives 1 then 2; agent 0's generator: p, v, u of 1, then of 2.
        struct All;
        impl Controller for All {
            fn name(&self) -> &str {
                "all"
            }
            fn control(&mut self, _: &AgentParams, view: &Perception<'_>) -> DVec3 {
                assert_eq!(view.others.len(), 2);
                assert_eq!(view.others[0].id, 1);
                view.others[1].u
            }
        }
        let mut agent = Agent::new(0, params, 42);
        let got = agent.control(&mut All, &ctx, own, &queues);
        let (sp, sv, su) = noise.sigmas(0.0);
        // The second other's u-noise is the 6th triple: p1 v1 u1 p2 v2 u2.
        let mut rng = SeedStream::for_agent(42, 0);
        let triples: Vec<DVec3> = [sp, sv, su, sp, sv, su]
            .iter()
            .map(|&s| rng.gaussian3(s))
            .collect();
        assert_eq!(got, triples[5]);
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
