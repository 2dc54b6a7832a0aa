//! Scenarios: what a run is, as an editable TOML file, and the paper's built-ins.
//!
//! A scenario is parsed strictly (unknown keys are errors), validated field by field
//! with the accepted range in every message, and written back fully resolved into the
//! run directory so that `swarmrt simulate RUN/scenario.toml` reruns the same run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use swarmrt_agents::{AgentParams, NoiseSchedule, Reading};

use crate::error::InputError;
use crate::fault::{freeze_schedule, slow_schedule, Fault, FreezeAt, SlowWindow};
use crate::steps::kill_step;

/// A whole run description.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Names the run directory and the run's iceoryx2 services: [A-Za-z0-9._-].
    pub name: String,
    /// Number of agents n (ids 0..n-1).
    pub agents: usize,
    /// Simulated time T (s); the run has K = round(T / dt) steps after step 0.
    pub duration: f64,
    /// Step dt (s).
    pub dt: f64,
    /// Seeds the initial state and every agent's noise generator.
    #[serde(default)]
    pub seed: u64,
    /// The reading of docs/model.md this run uses.
    #[serde(default)]
    pub reading: Reading,
    /// Parameters of every agent unless an `[[agent]]` entry overrides them.
    pub params: AgentParams,
    /// The controller's own parameters (what it declares; see
    /// `swarmrt_agents::ParamSpec`), for every agent unless an `[[agent]]` entry
    /// overrides them. Checked against the controller by the command line.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub controller: BTreeMap<String, f64>,
    /// Perception noise; absent means none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSchedule>,
    /// Where the initial state comes from.
    #[serde(default)]
    pub init: Init,
    /// Per-agent parameter overrides.
    #[serde(default, rename = "agent", skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<AgentOverride>,
    /// Agents killed during the run (fault injection).
    #[serde(default, rename = "kill", skip_serializing_if = "Vec::is_empty")]
    pub kills: Vec<Kill>,
    /// Timing faults: frozen and slow agents.
    #[serde(default, rename = "fault", skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<Fault>,
}

/// The initial state: a CSV file, or random from the run seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Init {
    /// `id,px,py,pz,vx,vy,vz` CSV; relative paths are relative to the scenario file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Positions are uniform in [0, side)^3 (m).
    #[serde(default = "default_side")]
    pub side: f64,
    /// Velocity components are N(0, speed_sigma²) (m/s).
    #[serde(default = "default_speed_sigma")]
    pub speed_sigma: f64,
}

fn default_side() -> f64 {
    10.0
}
fn default_speed_sigma() -> f64 {
    1.0
}

impl Default for Init {
    fn default() -> Self {
        Init {
            file: None,
            side: default_side(),
            speed_sigma: default_speed_sigma(),
        }
    }
}

/// Any subset of the parameters, for one agent.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentOverride {
    pub id: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_ph: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_max: Option<f64>,
    /// Controller parameters of this agent, over the scenario's `[controller]`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub controller: BTreeMap<String, f64>,
}

/// SIGKILL agent `agent` at sim time `at` (s): it leaves the roster from the step
/// nearest to `at`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kill {
    pub agent: usize,
    pub at: f64,
}

/// A reproducible random kill schedule: a Poisson process of `rate` kills per second
/// of sim time, each taking a random agent not killed yet, from the fault stream of
/// `seed`, never killing the last agent. Times fall on step boundaries.
pub fn random_kills(agents: usize, duration: f64, dt: f64, rate: f64, seed: u64) -> Vec<Kill> {
    use rand::Rng;
    let mut g = swarmrt_agents::SeedStream::for_faults(seed);
    let rng = g.rng();
    let mut left: Vec<usize> = (0..agents).collect();
    let mut kills = Vec::new();
    let mut t = 0.0;
    while rate > 0.0 && left.len() > 1 {
        // Exponential inter-arrival time, by inversion.
        let u: f64 = rng.random::<f64>();
        t += -(1.0 - u).ln() / rate;
        let at = (t / dt).round() * dt;
        if at > duration {
            break;
        }
        let agent = left.swap_remove(rng.random_range(0..left.len()));
        kills.push(Kill { agent, at });
    }
    kills
}

/// The built-in scenarios: name and one-line description.
pub const BUILTINS: &[(&str, &str)] = &[
    (
        "nominal-reactive",
        "paper, reactive flocking (theta = 0), no delay, no noise",
    ),
    (
        "nominal-fda",
        "paper, FDA flocking (theta = 0.8, t_ph = 1 s), no delay, no noise",
    ),
    (
        "perturbed-reactive",
        "paper, reactive flocking with tau = 0.4 s delay and the noise schedule",
    ),
    (
        "perturbed-fda",
        "paper, FDA flocking with tau = 0.4 s delay and the noise schedule",
    ),
];

/// The largest swarm a scenario may ask for.
pub const MAX_AGENTS: usize = 100_000;

/// The largest number of steps a run may have.
pub const MAX_STEPS: u64 = 100_000_000;

impl Scenario {
    /// One of the paper's four configurations (see [`BUILTINS`]).
    pub fn builtin(name: &str) -> Option<Scenario> {
        let (theta, perturbed) = match name {
            "nominal-reactive" => (0.0, false),
            "nominal-fda" => (0.8, false),
            "perturbed-reactive" => (0.0, true),
            "perturbed-fda" => (0.8, true),
            _ => return None,
        };
        Some(Scenario {
            name: name.to_string(),
            agents: 10,
            duration: 25.0,
            dt: 0.02,
            seed: 0,
            reading: Reading::default(),
            params: AgentParams {
                theta,
                tau: if perturbed { 0.4 } else { 0.0 },
                ..AgentParams::PAPER_FDA
            },
            controller: BTreeMap::new(),
            noise: perturbed.then_some(NoiseSchedule::PAPER),
            init: Init::default(),
            overrides: Vec::new(),
            kills: Vec::new(),
            faults: Vec::new(),
        })
    }

    /// A TOML file, or the name of a built-in.
    pub fn load(spec: &str) -> Result<Scenario, InputError> {
        let path = Path::new(spec);
        if path.is_file() {
            return Self::from_file(path);
        }
        if let Some(s) = Self::builtin(spec) {
            return Ok(s);
        }
        if spec.ends_with(".toml") || spec.contains('/') {
            return Err(InputError::Read {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            });
        }
        Err(InputError::UnknownScenario(spec.to_string()))
    }

    /// Parses and validates a scenario file; a relative init file is made relative to it.
    pub fn from_file(path: &Path) -> Result<Scenario, InputError> {
        let read = |source| InputError::Read {
            path: path.to_path_buf(),
            source,
        };
        // Not a FIFO or a device, which would block or never end.
        let meta = std::fs::metadata(path).map_err(read)?;
        if !meta.is_file() || meta.len() > Self::MAX_FILE {
            return Err(read(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("not a regular file of at most {} bytes", Self::MAX_FILE),
            )));
        }
        let text = std::fs::read_to_string(path).map_err(read)?;
        Self::from_file_text(&text, path)
    }

    /// The most a scenario file may hold.
    pub const MAX_FILE: u64 = 64 << 20;

    /// [`Scenario::from_file`] of text already read from `path`.
    pub fn from_file_text(text: &str, path: &Path) -> Result<Scenario, InputError> {
        let mut s = Self::from_toml(text, &path.display().to_string())?;
        if let Some(file) = &s.init.file {
            if file.is_relative() {
                let base = path.parent().unwrap_or(Path::new("."));
                s.init.file = Some(base.join(file));
            }
        }
        s.validate()?;
        Ok(s)
    }

    /// Parses TOML strictly. `label` names the source in errors. Does not validate ranges.
    pub fn from_toml(text: &str, label: &str) -> Result<Scenario, InputError> {
        toml::from_str(text).map_err(|e| {
            let message = e.message().replace('\n', " ").trim().to_string();
            match e.span() {
                Some(span) => InputError::Line {
                    file: label.to_string(),
                    line: text[..span.start.min(text.len())].lines().count().max(1)
                        + usize::from(text[..span.start.min(text.len())].ends_with('\n')),
                    message,
                },
                None => InputError::Parse {
                    file: label.to_string(),
                    message,
                },
            }
        })
    }

    /// The scenario as TOML, as `scenario show` prints it and the run directory keeps it.
    pub fn to_toml(&self) -> String {
        // Serialising plain data into a string cannot fail.
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
    }

    /// The scheduled freezes, in the order they happen.
    pub fn freeze_schedule(&self) -> Vec<FreezeAt> {
        freeze_schedule(&self.faults, self.dt)
    }

    /// The slow windows, by first step.
    pub fn slow_schedule(&self) -> Vec<SlowWindow> {
        slow_schedule(&self.faults, self.dt)
    }

    /// K = round(T / dt).
    pub fn steps(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// Agent `id`'s controller parameters as the scenario sets them: `[controller]`,
    /// then its `[[agent]]` entry's `controller` over it (the controller fills in the
    /// defaults of the rest).
    pub fn controller_values(&self, id: usize) -> BTreeMap<String, f64> {
        let mut values = self.controller.clone();
        for o in self.overrides.iter().filter(|o| o.id == id) {
            values.extend(o.controller.iter().map(|(k, v)| (k.clone(), *v)));
        }
        values
    }

    /// The parameters of every agent, overrides applied.
    pub fn agent_params(&self) -> Vec<AgentParams> {
        let mut all = vec![self.params; self.agents];
        for o in &self.overrides {
            if let Some(p) = all.get_mut(o.id) {
                let set = |field: &mut f64, v: Option<f64>| {
                    if let Some(v) = v {
                        *field = v;
                    }
                };
                set(&mut p.r, o.r);
                set(&mut p.delta, o.delta);
                set(&mut p.theta, o.theta);
                set(&mut p.t_ph, o.t_ph);
                set(&mut p.tau, o.tau);
                set(&mut p.v_max, o.v_max);
                set(&mut p.u_max, o.u_max);
            }
        }
        all
    }

    /// The scheduled kills as (step, agent), in the order they happen. A kill at sim time
    /// `at` takes effect at the step boundary nearest to it, before that step's tick.
    pub fn kill_schedule(&self) -> Vec<(u64, usize)> {
        let mut kills: Vec<(u64, usize)> = self
            .kills
            .iter()
            .map(|k| (kill_step(k.at, self.dt), k.agent))
            .collect();
        kills.sort_unstable();
        kills
    }

    /// A stable hash of the resolved scenario (a SHA-256 digest: the `io` feature). Every
    /// process of a run must agree on it, so an agent started with another scenario is
    /// refused.
    ///
    /// Faults are left out: they are the clock's to carry out, so an agent started by
    /// hand needs only the model.
    #[cfg(feature = "io")]
    pub fn hash(&self) -> u64 {
        use sha2::{Digest, Sha256};
        let model = Scenario {
            kills: Vec::new(),
            faults: Vec::new(),
            ..self.clone()
        };
        let digest = Sha256::digest(model.to_toml().as_bytes());
        let mut first = [0u8; 8];
        first.copy_from_slice(&digest[..8]);
        u64::from_le_bytes(first)
    }

    /// The largest delay of any agent, in steps: how far back histories must reach.
    pub fn max_delay_steps(&self) -> u64 {
        self.agent_params()
            .iter()
            .map(|p| p.delay_steps(self.dt))
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ScenarioFlags;
    use swarmrt_agents::Sine;

    #[test]
    fn faults_round_trip_and_stay_out_of_the_hash() {
        let mut s = Scenario::builtin("nominal-fda").unwrap();
        let hash = s.hash();
        let text = format!(
            "{}\n[[fault]]\nkind = \"freeze\"\nagent = 3\nat = 1.0\nduration = 0.5\n\n\
             [[fault]]\nkind = \"slow\"\nagent = 2\nat = 2.0\nduration = 1.0\nextra_ms = 30.0\n",
            s.to_toml()
        );
        let back = Scenario::from_toml(&text, "x").unwrap();
        back.validate().unwrap();
        assert_eq!(back.faults.len(), 2);
        assert_eq!(Scenario::from_toml(&back.to_toml(), "x").unwrap(), back);
        assert_eq!(back.hash(), hash, "faults are the clock's, not the model's");
        s.apply(&ScenarioFlags {
            freeze_random: Some((0.5, 0.2)),
            slow_random: Some((0.5, 1.0, 5.0)),
            ..Default::default()
        })
        .unwrap();
        let kinds: Vec<&str> = s.faults.iter().map(|f| f.kind()).collect();
        assert!(
            kinds.contains(&"freeze") && kinds.contains(&"slow"),
            "{kinds:?}"
        );
        let bad = text.replace("extra_ms = 30.0", "extra_ms = 30.0\nextra = 1");
        let e = Scenario::from_toml(&bad, "x").unwrap_err().to_string();
        assert!(e.contains("extra"), "{e}");
    }

    #[test]
    fn builtins_validate_and_round_trip_through_toml() {
        for (name, _) in BUILTINS {
            let s = Scenario::builtin(name).unwrap();
            s.validate().unwrap();
            let text = s.to_toml();
            let back = Scenario::from_toml(&text, "x").unwrap();
            assert_eq!(back, s, "{text}");
            assert_eq!(s.steps(), 1250);
        }
        let p = Scenario::builtin("perturbed-fda").unwrap();
        assert_eq!(p.max_delay_steps(), 20);
        assert!(p.noise.is_some());
    }

    #[test]
    fn unknown_keys_name_the_line() {
        let mut text = Scenario::builtin("nominal-fda").unwrap().to_toml();
        text.push_str("\n[params2]\nx = 1\n");
        let e = Scenario::from_toml(&text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("s.toml line "), "{e}");
        assert!(e.contains("params2"), "{e}");
        assert!(!e.contains('\n'));
    }

    #[test]
    fn out_of_range_fields_are_named_with_their_range() {
        let base = Scenario::builtin("nominal-fda").unwrap();
        type Edit = Box<dyn Fn(&mut Scenario)>;
        let cases: Vec<(Edit, &str)> = vec![
            (Box::new(|s| s.agents = 1), "agents = 1"),
            (Box::new(|s| s.dt = 0.0), "dt = 0"),
            (Box::new(|s| s.dt = f64::NAN), "dt = NaN"),
            (Box::new(|s| s.params.theta = 1.5), "params.theta = 1.5"),
            (Box::new(|s| s.params.tau = -0.1), "params.tau = -0.1"),
            (Box::new(|s| s.params.r = 0.0), "params.r = 0"),
            (
                Box::new(|s| s.params.v_max = f64::INFINITY),
                "params.v_max = inf",
            ),
            // Finite but not physical: products of it would overflow.
            (
                Box::new(|s| s.params.v_max = 1e308),
                "params.v_max = 1e308: must be in (0, 1000] m/s",
            ),
            (
                Box::new(|s| s.params.tau = 30.0),
                "params.tau = 30: must be at most 1000 steps of dt = 0.02 s, that is <= 20 s",
            ),
            (Box::new(|s| s.dt = 1e6), "dt = 1e6: must be in (0, 10] s"),
            (
                Box::new(|s| {
                    let mut n = NoiseSchedule::PAPER;
                    n.sigma_v.freq = 1e300;
                    s.noise = Some(n);
                }),
                "noise.sigma_v.freq",
            ),
            (Box::new(|s| s.name = "a b".into()), "name"),
            (
                Box::new(|s| {
                    s.overrides.push(AgentOverride {
                        id: 3,
                        theta: Some(-1.0),
                        ..Default::default()
                    })
                }),
                "agent[id = 3].theta = -1",
            ),
            (
                Box::new(|s| {
                    s.overrides.push(AgentOverride {
                        id: 10,
                        ..Default::default()
                    })
                }),
                "agent[0].id = 10",
            ),
            (
                Box::new(|s| {
                    s.noise = Some(NoiseSchedule {
                        sigma_p: Sine {
                            mean: 0.1,
                            amp: 0.2,
                            freq: 1.0,
                            phase: 0.0,
                        },
                        ..NoiseSchedule::PAPER
                    })
                }),
                "noise.sigma_p.amp = 0.2",
            ),
            (
                Box::new(|s| s.kills.push(Kill { agent: 20, at: 1.0 })),
                "kill[0].agent = 20",
            ),
            (
                Box::new(|s| s.kills.push(Kill { agent: 2, at: 99.0 })),
                "kill[0].at = 99",
            ),
        ];
        for (mutate, expected) in cases {
            let mut s = base.clone();
            mutate(&mut s);
            let e = s.validate().unwrap_err().to_string();
            assert!(
                e.starts_with(expected),
                "{e:?} should start with {expected:?}"
            );
            assert!(e.contains("must"), "{e}");
        }
    }

    #[test]
    fn overrides_apply_per_agent() {
        let mut s = Scenario::builtin("nominal-fda").unwrap();
        s.overrides.push(AgentOverride {
            id: 2,
            theta: Some(0.0),
            tau: Some(0.1),
            ..Default::default()
        });
        let p = s.agent_params();
        assert_eq!(p[2].theta, 0.0);
        assert_eq!(p[2].tau, 0.1);
        assert_eq!(p[1], s.params);
        assert_eq!(s.max_delay_steps(), 5);
    }

    #[test]
    fn random_kills_are_reproducible_distinct_and_in_range() {
        let a = random_kills(10, 25.0, 0.02, 0.3, 7);
        assert_eq!(a, random_kills(10, 25.0, 0.02, 0.3, 7));
        assert_ne!(a, random_kills(10, 25.0, 0.02, 0.3, 8));
        assert!(!a.is_empty());
        let mut ids: Vec<usize> = a.iter().map(|k| k.agent).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), a.len(), "an agent is killed twice");
        assert!(a
            .iter()
            .all(|k| k.at >= 0.0 && k.at <= 25.0 && k.agent < 10));
        assert!(a.windows(2).all(|w| w[0].at <= w[1].at));
        // Never the last agent.
        assert!(random_kills(3, 1000.0, 0.02, 10.0, 1).len() == 2);
    }

    #[test]
    fn load_tells_files_builtins_and_unknowns_apart() {
        assert!(Scenario::load("nominal-fda").is_ok());
        let e = Scenario::load("nominal-fdx").unwrap_err().to_string();
        assert!(e.contains("unknown scenario"), "{e}");
        let e = Scenario::load("missing/file.toml").unwrap_err().to_string();
        assert!(e.contains("cannot read"), "{e}");
    }
}
