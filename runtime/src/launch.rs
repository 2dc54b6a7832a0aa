//! What a spawned process is to do, as one typed value.
//!
//! `swarmrt run` starts each clock, agent and bridge process as
//! `<exe> launched <label> <run>` with a [`Launch`] serialised in its environment
//! ([`LAUNCH_VAR`]); the label and the run's name are only for `ps`. A process started by hand parses its flags into the same value. One definition
//! serves both ways in, with one unit per quantity (durations are `Duration`s), so a
//! renamed or retyped option breaks the build, not a run.

use std::ops::Range;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use swarmrt_scenario::ScenarioSource;

use crate::error::{Error, Result};
use crate::options::{AgentOptions, ClockOptions};
use crate::InputError;

/// The environment variable that carries a spawned process's [`Launch`], as JSON.
pub const LAUNCH_VAR: &str = "SWARMRT_LAUNCH";

/// One process of a run: which one, its scenario, and its options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "process", rename_all = "snake_case")]
pub enum Launch {
    Clock(ClockLaunch),
    Agent(AgentLaunch),
    Bridge(BridgeLaunch),
    /// The process that forks the agents, when the binary starts them that way
    /// ([`crate::zygote`]).
    Zygote(ZygoteLaunch),
}

/// The clock process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClockLaunch {
    pub scenario: ScenarioSource,
    pub options: ClockOptions,
    /// Started by `run`: the run directory exists already, and `run` cleans up.
    pub supervised: bool,
}

/// One agent process.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentLaunch {
    pub scenario: ScenarioSource,
    pub options: AgentOptions,
}

/// The bridge process of one host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BridgeLaunch {
    pub scenario: ScenarioSource,
    pub options: BridgeOptions,
}

/// The process that forks a run's agents: its run, for `ps` (the agents' launches come
/// on its pipe, one per agent).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ZygoteLaunch {
    pub run: String,
}

/// Where a bridge meets the others over Zenoh.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Endpoint {
    /// The clock's host: wait here for the other hosts (a Zenoh router).
    Listen(String),
    /// Every other host: connect to the clock host's bridge (a Zenoh client).
    Connect(String),
}

/// How a bridge runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BridgeOptions {
    pub run: String,
    /// This host's number: 0 is the clock's; it picks the iceoryx2 file prefix.
    pub host: u32,
    /// The agents of this host.
    pub ids: Range<usize>,
    pub endpoint: Endpoint,
    /// A Zenoh config file to start from (TLS, other transports); the endpoint and
    /// scouting settings are applied on top.
    pub zenoh_config: Option<PathBuf>,
    /// The clock host's bridge restarted after a crash: the other hosts' states of the
    /// ticks it missed are lost, so their agents leave the roster and rejoin.
    pub rejoin: bool,
    /// A listening bridge writes the endpoint it listens on here (with the port the
    /// kernel picked for port 0), then a newline.
    pub endpoint_file: Option<PathBuf>,
    /// The run's host key (64 hex digits, mode 0600), which every bridge of the run
    /// must hold; without it, `SWARMRT_HOST_KEY`.
    pub key_file: Option<PathBuf>,
    /// How long it waits for the clock, the other hosts (a `Connect` that reaches nobody
    /// within `bridge_connect` is an error) and its agents.
    #[serde(default)]
    pub timeouts: swarmrt_protocol::Timeouts,
}

impl BridgeOptions {
    pub fn new(run: &str, host: u32, ids: Range<usize>, endpoint: Endpoint) -> Self {
        BridgeOptions {
            run: run.to_string(),
            host,
            ids,
            endpoint,
            zenoh_config: None,
            rejoin: false,
            endpoint_file: None,
            key_file: None,
            timeouts: swarmrt_protocol::Timeouts::default(),
        }
    }
}

/// The name of the bridge's own binary, built beside `swarmrt` (`cargo build --release
/// --workspace`; `-p swarmrt-bridge` resolves other features than the workspace build
/// and rebuilds Zenoh and the runtime): only runs over several hosts need it, so only it
/// links Zenoh.
pub const BRIDGE_BIN: &str = "swarmrt-bridge";

/// The bridge binary for a run started by `exe`: beside it, or one directory up (an
/// example's binary is in `target/release/examples`).
pub fn bridge_exe(exe: &std::path::Path) -> std::result::Result<PathBuf, InputError> {
    let dir = exe.parent().unwrap_or(std::path::Path::new("."));
    [Some(dir), dir.parent()]
        .into_iter()
        .flatten()
        .map(|d| d.join(BRIDGE_BIN))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            InputError::Other(format!(
                "a run over several hosts needs the {BRIDGE_BIN} binary beside {} (build it with `cargo build --release --workspace`)",
                exe.display()
            ))
        })
}

/// Checks a bridge endpoint flag before any process starts: `tcp/HOST:PORT`, the one
/// transport the bridge is built with.
pub fn check_tcp_endpoint(flag: &str, e: &str) -> std::result::Result<(), InputError> {
    let ok = e.strip_prefix("tcp/").is_some_and(|addr| {
        addr.rsplit_once(':').is_some_and(|(host, port)| {
            !host.is_empty() && !host.contains('/') && port.parse::<u16>().is_ok()
        })
    });
    if ok {
        Ok(())
    } else {
        Err(InputError::range(
            flag,
            e,
            "must be a TCP endpoint tcp/HOST:PORT such as tcp/192.168.1.2:7447 or tcp/[::]:7447",
        ))
    }
}

impl Launch {
    /// The run this process belongs to.
    pub fn run(&self) -> &str {
        match self {
            Launch::Clock(c) => &c.options.run,
            Launch::Agent(a) => &a.options.run,
            Launch::Bridge(b) => &b.options.run,
            Launch::Zygote(z) => &z.run,
        }
    }

    /// A descriptor this process is to inherit: the live page's socket, for a clock
    /// that serves it.
    pub fn inherited_fd(&self) -> Option<i32> {
        match self {
            Launch::Clock(c) => c.options.live_fd,
            _ => None,
        }
    }

    /// What `ps` shows after `launched`, before the run's name: `clock`, `agent-3`,
    /// `bridge-1`.
    pub fn label(&self) -> String {
        match self {
            Launch::Clock(_) => "clock".into(),
            Launch::Agent(a) => format!("agent-{}", a.options.id),
            Launch::Bridge(b) => format!("bridge-{}", b.options.host),
            Launch::Zygote(_) => "zygote".into(),
        }
    }

    /// The value as it travels in [`LAUNCH_VAR`].
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialising cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn from_json(text: &str) -> Result<Launch> {
        serde_json::from_str(text).map_err(|e| {
            Error::Fault(format!(
                "{LAUNCH_VAR} does not hold a launch of this build: {e}"
            ))
        })
    }

    /// The launch this process was started with, from [`LAUNCH_VAR`].
    pub fn from_env() -> Result<Launch> {
        match std::env::var(LAUNCH_VAR) {
            Ok(text) => Launch::from_json(&text),
            Err(_) => Err(Error::Fault(format!(
                "{LAUNCH_VAR} is not set: `launched` is how `swarmrt run` starts its processes; start one by hand with `clock`, `agent` or `bridge`"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn endpoints_are_tcp_host_and_port() {
        for good in ["tcp/127.0.0.1:7447", "tcp/[::]:7447", "tcp/host.example:1"] {
            assert!(check_tcp_endpoint("--listen", good).is_ok(), "{good}");
        }
        for bad in [
            "127.0.0.1:7447",
            "udp/1.2.3.4:5",
            "tcp/:7447",
            "tcp/x:99999",
            "tcp/x",
        ] {
            let e = check_tcp_endpoint("--listen", bad).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--listen = {bad}")), "{e}");
        }
    }
    use crate::options::ClockSettings;
    use crate::rt::{CpuList, RtSettings};
    use swarmrt_protocol::StallPolicy;
    use swarmrt_record::timeline::TraceWindow;
    use swarmrt_scenario::{Fault, Kill, Mode, ScenarioFlags};

    fn every_kind() -> Vec<Launch> {
        let scenario = ScenarioSource {
            spec: "runs/x/scenario.toml".into(),
            flags: ScenarioFlags {
                agents: Some(12),
                seed: Some(7),
                duration: Some(2.5),
                init: Some("init.csv".into()),
                kills: vec![Kill { agent: 3, at: 1.5 }],
                kill_random: Some(0.5),
                faults: vec![Fault::Slow {
                    agent: 2,
                    at: 1.0,
                    duration: 0.5,
                    extra_ms: 30.0,
                }],
                freeze_random: Some((0.2, 1.0)),
                slow_random: None,
                controller: [("gain".to_string(), 2.5)].into(),
            },
        };
        let rt = RtSettings {
            priority: Some(80),
            affinity: Some("0-1".parse::<CpuList>().unwrap()),
            mlockall: true,
        };
        let mut clock = ClockOptions::new("r-1", Mode::Fast, &PathBuf::from("runs/x"));
        clock.settings = ClockSettings {
            stall_timeout: Some(Duration::from_millis(250)),
            stall_policy: StallPolicy::Drop,
            budget: Some(Duration::from_micros(5_500)),
            probe: true,
            trace: Some(TraceWindow::Worst { k: 3, around: 1 }),
            break_on: Some("step > 25ms".parse().unwrap()),
            rt: rt.clone(),
        };
        clock.respawn = true;
        // Waits other than the defaults, as a test of a run's timing might give them.
        let timeouts = swarmrt_protocol::Timeouts {
            startup: Duration::from_secs(90),
            bridge_connect: Duration::from_millis(2_500),
            run_absent: Duration::from_millis(1_500),
            bridge_linger: Duration::from_millis(300),
            cleanup: Duration::from_millis(700),
            ..Default::default()
        };
        clock.timeouts = timeouts;
        let mut agent = AgentOptions::new("r-1", 4);
        agent.rejoin = true;
        agent.rt = rt;
        agent.host = 2;
        agent.timeouts = timeouts;
        let mut bridge = BridgeOptions::new(
            "r-1",
            1,
            5..10,
            Endpoint::Connect("tcp/127.0.0.1:7447".into()),
        );
        bridge.endpoint_file = Some("runs/x/.bridge-endpoint".into());
        bridge.timeouts = timeouts;
        vec![
            Launch::Clock(ClockLaunch {
                scenario: scenario.clone(),
                options: clock,
                supervised: true,
            }),
            Launch::Agent(AgentLaunch {
                scenario: scenario.clone(),
                options: agent,
            }),
            Launch::Bridge(BridgeLaunch {
                scenario,
                options: bridge,
            }),
            Launch::Zygote(ZygoteLaunch { run: "r-1".into() }),
        ]
    }

    #[test]
    fn every_launch_round_trips_through_its_text() {
        for launch in every_kind() {
            let back = Launch::from_json(&launch.to_json()).unwrap();
            assert_eq!(back, launch, "{}", launch.to_json());
        }
    }

    #[test]
    fn a_launch_of_another_shape_is_refused_in_one_line() {
        let e = Launch::from_json(r#"{"process":"clock","scenario":{}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains(LAUNCH_VAR) && !e.contains('\n'), "{e}");
    }

    #[test]
    fn labels_name_the_process() {
        let labels: Vec<String> = every_kind().iter().map(Launch::label).collect();
        assert_eq!(labels, ["clock", "agent-4", "bridge-1", "zygote"]);
    }
}
