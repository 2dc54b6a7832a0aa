//! The processes of a run: `clock`, `agent` and `bridge` by hand (their flags parse into
//! the same [`Launch`] values that `swarmrt run` hands its processes), and the
//! `launched` entry point for those.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use swarmrt_agents::ControllerFactory;
use swarmrt_protocol::cleanup::{cleanup, Leaving};
use swarmrt_record::{create_run_dir, Summary};
use swarmrt_runtime::agent::{run_agent, AgentEnd, AgentOptions};
use swarmrt_runtime::clock::{run_clock, ClockOptions};
use swarmrt_runtime::launch::{
    AgentLaunch, BridgeLaunch, BridgeOptions, ClockLaunch, Endpoint, Launch,
};
use swarmrt_runtime::{transport, zygote, Result};
use swarmrt_scenario::InputError;

use super::{ModeArg, ModelArgs, RtArgs, ScenarioArgs};

/// The clock process of a run.
#[derive(Args, Clone, Debug)]
pub struct ClockArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: ModeArg,
    /// The run name shared by the clock and its agents.
    #[arg(long)]
    pub run: String,
    #[command(flatten)]
    pub clock: super::ClockFlags,
}

impl ClockArgs {
    /// The clock these flags describe; `controller` names the agents' controller in the
    /// summary.
    pub fn launch(&self, controller: &str) -> Result<ClockLaunch> {
        let (scenario, dir) = self.scenario.resolve()?;
        let mode = self.mode.into();
        let options = ClockOptions {
            controller: controller.to_string(),
            // For the summary, as `run` reports it: --mlockall is every process's.
            agent_rt: swarmrt_runtime::rt::RtSettings {
                mlockall: self.clock.rt.mlockall,
                ..Default::default()
            },
            settings: self.clock.settings(mode, &scenario)?,
            timeouts: self.clock.timeouts(),
            ..ClockOptions::new(&self.run, mode, &dir)
        };
        Ok(ClockLaunch {
            scenario: self.scenario.source(),
            options,
            supervised: false,
        })
    }
}

/// Runs a clock process. By hand (not supervised) it creates the run directory and,
/// being normally the last to leave, removes the run's iceoryx2 files at the end.
pub fn execute_clock(launch: &ClockLaunch) -> Result<Summary> {
    let scenario = launch.scenario.resolve()?;
    let opts = &launch.options;
    if !launch.supervised {
        transport::check_no_foreign_files(&opts.run)?;
        create_run_dir(&opts.out)?;
        if transport::node_alive(&transport::config(&opts.run)?, "clock") {
            return Err(InputError::Other(format!(
                "run `{}` already has a clock running (choose another --run)",
                opts.run
            ))
            .into());
        }
    }
    // SAFETY: getppid cannot fail.
    let parent = unsafe { libc::getppid() };
    let summary = run_clock(&scenario, opts);
    // Our supervisor died if we were reparented (we got SIGTERM from PR_SET_PDEATHSIG).
    // SAFETY: as above.
    let supervisor_alive = unsafe { libc::getppid() } == parent;
    let rule = cleanup(Leaving::Clock {
        supervised: launch.supervised,
        supervisor_alive,
    });
    transport::leave(rule, &opts.run, opts.timeouts.cleanup)?;
    summary
}

/// Runs an agent process with its controller from `controller` until the clock stops it.
pub fn execute_agent(
    launch: &AgentLaunch,
    controller: &ControllerFactory,
    supervised: bool,
) -> Result<AgentEnd> {
    let scenario = super::with_controller(launch.scenario.resolve()?, controller)?;
    let opts = &launch.options;
    if !supervised {
        // Its supervisor checked already (once for the run, not once per agent).
        transport::check_no_foreign_files(&opts.run)?;
    }
    // SAFETY: getppid cannot fail.
    let parent = unsafe { libc::getppid() };
    let result = run_agent(&scenario, opts, controller);
    // SAFETY: as above. Reparented: the process that started it is gone.
    let parent_alive = unsafe { libc::getppid() } == parent;
    let rule = cleanup(Leaving::Agent {
        host: opts.host,
        stopped: matches!(result, Ok(AgentEnd::Stopped)),
        supervised: supervised && parent_alive,
    });
    let _ = transport::leave(rule, &opts.run, Duration::ZERO);
    result
}

/// Runs a bridge process: hands over to the bridge's own binary (the only one that
/// links Zenoh), found beside this one.
pub fn execute_bridge(launch: &BridgeLaunch) -> Result<()> {
    let exe = swarmrt_runtime::launch::bridge_exe(&std::env::current_exe()?)?;
    Err(swarmrt_runtime::process::exec(
        &exe,
        &Launch::Bridge(launch.clone()),
    ))
}

/// The process this one was started as by `swarmrt run` (`<exe> launched`): its
/// [`Launch`] is in the environment. Returns whether it ran to its end.
pub fn execute_launched(controller: &ControllerFactory) -> Result<bool> {
    execute_launched_with(controller, zygote::plain_fork)
}

/// [`execute_launched`], forking agents with `fork` if this process is a zygote
/// ([`swarmrt_runtime::zygote`]).
pub fn execute_launched_with(controller: &ControllerFactory, fork: zygote::Fork) -> Result<bool> {
    match Launch::from_env()? {
        Launch::Clock(l) => Ok(execute_clock(&l)?.completed),
        Launch::Agent(l) => execute_agent(&l, controller, true).map(|_| true),
        Launch::Bridge(l) => execute_bridge(&l).map(|()| true),
        Launch::Zygote(_) => {
            // Each forked process is a spawned one from here on: its launch is in its
            // environment.
            let mut become_child = || match execute_launched_with(controller, fork) {
                Ok(_) => 0,
                Err(e) => {
                    eprintln!("swarmrt: error: {e:#}");
                    1
                }
            };
            zygote::serve(fork, &mut become_child)?;
            Ok(true)
        }
    }
}

/// `A..B`: agent ids A to B - 1.
pub fn parse_ids(s: &str) -> std::result::Result<std::ops::Range<usize>, String> {
    let bad = || format!("`{s}`: expected A..B, agent ids A to B-1 (e.g. 5..10)");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b) = (
        a.trim().parse::<usize>().map_err(|_| bad())?,
        b.trim().parse::<usize>().map_err(|_| bad())?,
    );
    if a >= b {
        return Err(format!("`{s}`: A..B needs A < B"));
    }
    Ok(a..b)
}

/// One agent process of a run, or with `--ids` one per agent of a host.
#[derive(Args, Clone, Debug)]
pub struct AgentArgs {
    #[command(flatten)]
    pub scenario: ModelArgs,
    /// The run name shared by the clock and its agents.
    #[arg(long)]
    pub run: String,
    /// This agent's id, 0..n-1.
    #[arg(long, required_unless_present = "ids", conflicts_with = "ids")]
    pub id: Option<u32>,
    /// Start one agent process per id A..B-1 here (on a host of a run over several
    /// machines), and wait for them all.
    #[arg(long, value_name = "A..B", value_parser = parse_ids)]
    pub ids: Option<std::ops::Range<usize>>,
    /// The host these agents run on (0: the clock's); the same as their bridge's.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub host: u32,
    /// Restart a dead agent: resume from its last published sample and rejoin the roster.
    #[arg(long)]
    pub rejoin: bool,
    #[command(flatten)]
    pub rt: RtArgs,
}

impl AgentArgs {
    /// The agent process these flags describe; with `--ids`, the one each process of
    /// the host gets, with its own id.
    pub fn launch(&self) -> AgentLaunch {
        let mut options = AgentOptions::new(&self.run, self.id.unwrap_or(0));
        options.rejoin = self.rejoin;
        options.rt = self.rt.settings();
        options.host = self.host;
        AgentLaunch {
            scenario: self.scenario.source(),
            options,
        }
    }

    /// Runs the agent with its controller from `controller` until the clock stops it;
    /// with `--ids`, starts one process per agent (forked from a zygote, with `zygote`:
    /// see [`swarmrt_runtime::zygote`]) and waits for them all.
    pub fn execute(&self, controller: &ControllerFactory, zygote: bool) -> Result<AgentEnd> {
        match &self.ids {
            None => execute_agent(&self.launch(), controller, false),
            Some(ids) => {
                let scenario = self.scenario.resolve()?;
                let host = swarmrt_runtime::host::HostAgents {
                    ids: ids.clone(),
                    agent: self.launch(),
                    zygote,
                };
                swarmrt_runtime::host::run_agents(&scenario, &host)
            }
        }
    }
}

/// The bridge process of one host of a run over several hosts (what `run --hosts`
/// spawns; by hand on each other machine).
#[derive(Args, Clone, Debug)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub scenario: ModelArgs,
    /// The run name shared by every process of the run, on every host.
    #[arg(long)]
    pub run: String,
    /// This host's number: 0 is the clock's host; every other host its own 1, 2, ...
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=4096))]
    pub host: u32,
    /// The agents on this host.
    #[arg(long, value_name = "A..B", value_parser = parse_ids)]
    pub ids: std::ops::Range<usize>,
    /// Wait here for the other hosts' bridges (the clock's host), e.g. tcp/0.0.0.0:7447.
    #[arg(
        long,
        value_name = "ENDPOINT",
        required_unless_present = "connect",
        conflicts_with = "connect"
    )]
    pub listen: Option<String>,
    /// Connect to the clock host's bridge, e.g. tcp/192.168.1.2:7447.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Give up if --connect reaches nobody within this (s).
    #[arg(long, value_parser = crate::args::timeout_arg,
          default_value_t = swarmrt_protocol::Timeouts::default().bridge_connect.as_secs_f64())]
    pub connect_timeout: f64,
    /// A Zenoh config file (JSON5) to start from, e.g. for TLS; --listen/--connect are
    /// applied on top.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// The run's host key: a copy of `<run dir>/host-key`, which `swarmrt run` writes
    /// (mode 0600). Without it, the SWARMRT_HOST_KEY environment variable (hex).
    #[arg(long, value_name = "FILE")]
    pub key_file: Option<PathBuf>,
}

impl BridgeArgs {
    /// The bridge these flags describe.
    pub fn launch(&self) -> Result<BridgeLaunch> {
        let endpoint = match (&self.listen, &self.connect) {
            (Some(l), _) => Endpoint::Listen(l.clone()),
            (None, Some(c)) => Endpoint::Connect(c.clone()),
            (None, None) => unreachable!("clap requires one"),
        };
        if self.host == 0 && self.connect.is_some() {
            return Err(InputError::Other(
                "--host 0 is the clock's host: its bridge listens (--listen)".into(),
            )
            .into());
        }
        let mut options = BridgeOptions::new(&self.run, self.host, self.ids.clone(), endpoint);
        options.zenoh_config = self.zenoh_config.clone();
        options.key_file = self.key_file.clone();
        options.timeouts.bridge_connect = Duration::from_secs_f64(self.connect_timeout);
        Ok(BridgeLaunch {
            scenario: self.scenario.source(),
            options,
        })
    }

    /// Runs the bridge (its own binary, which runs no law): the scenario it is told
    /// carries `controller`'s resolved parameters, so that it hashes the scenario as
    /// the clock and the agents, which run the law, do.
    pub fn execute(&self, controller: &ControllerFactory) -> Result<()> {
        let mut launch = self.launch()?;
        let resolved = super::with_controller(launch.scenario.resolve()?, controller)?;
        launch.scenario.flags.controller = resolved.controller;
        execute_bridge(&launch)
    }
}
