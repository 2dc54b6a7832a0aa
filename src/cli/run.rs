//! `swarmrt run`: its flags, and the run as separate processes under the supervisor.

use super::*;

#[derive(Args)]
pub(super) struct RunArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    sets: crate::args::sets::SetArgs,
    /// lockstep: wait for every agent (equals `simulate`); realtime: paced at dt,
    /// late states are deadline misses; fast: lockstep, unpaced.
    #[arg(long, value_enum, default_value = "realtime")]
    mode: ModeArg,
    /// Run name: names the iceoryx2 services and files (default: <scenario>-<pid>-<random>).
    #[arg(long)]
    run: Option<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Do not draw the figures at the end.
    #[arg(long)]
    no_plots: bool,
    /// Restart a dead agent after this delay (`0.5s`, `500ms`); it resumes from its
    /// last published sample and rejoins the roster.
    #[arg(long, value_name = "AFTER", value_parser = seconds_arg)]
    respawn: Option<f64>,
    /// SIGKILL the clock at this sim time (fault injection): every agent exits, and
    /// `run` reports the fault and exits with 1.
    #[arg(long, value_name = "T", value_parser = seconds_arg)]
    kill_clock_at: Option<f64>,
    #[command(flatten)]
    clock: crate::args::ClockFlags,
    /// SCHED_FIFO priority P (1..=99) for every agent process.
    #[arg(long, value_name = "P", value_parser = parse_priority)]
    agent_priority: Option<u8>,
    /// Run the agent processes only on these CPUs: `0`, `0,2`, `1-3`.
    #[arg(long, value_name = "CPUS")]
    agent_affinity: Option<CpuList>,
    /// Split the swarm over K hosts on this machine: K sets of iceoryx2 files, each joined
    /// to the others only by its bridge over Zenoh (loopback TCP).
    #[arg(long, value_name = "K", default_value_t = 1, conflicts_with = "remote",
          value_parser = clap::value_parser!(u16).range(1..=16))]
    hosts: u16,
    /// Agents A..N run on other machines (start them there with `swarmrt bridge` and
    /// `swarmrt agent --ids`); needs --listen.
    #[arg(long, value_name = "A..N", value_parser = parse_ids, requires = "listen")]
    remote: Option<std::ops::Range<usize>>,
    /// With --remote: where this host's bridge waits for the others, e.g.
    /// tcp/0.0.0.0:7447.
    #[arg(long, value_name = "ENDPOINT", requires = "remote")]
    listen: Option<String>,
    /// After the run, replay its journal in this process and say (summary.json
    /// `journal.replays`) whether it gives the run's own trajectory. auto: when
    /// agents² × steps is at most 2·10⁷ (a few seconds of compute).
    #[arg(long, value_enum, default_value = "auto")]
    check_replay: crate::args::CheckArg,
    /// Exit 1 when the run's own figures break THRESHOLD, as `compare --fail-if` but
    /// with bounds only: `misses > 0`, `step.p99 > 5000` (µs),
    /// `misses.not_machine > 0`. Repeatable.
    #[arg(long = "fail-if", value_name = "THRESHOLD", value_parser = crate::compare::gate::parse_absolute)]
    fail_if: Vec<crate::compare::gate::Threshold>,
    /// Serve the run's page while it runs (docs/view.md): `--live` on 127.0.0.1 and a
    /// free port, `--live=HOST` or `--live=HOST:PORT` elsewhere. The address is printed
    /// at the start; anyone who can reach it sees the run.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, require_equals = true,
          default_missing_value = "127.0.0.1")]
    live: Option<String>,
    /// Write the run's page (view.html) at the end, as `swarmrt view` does.
    #[arg(long)]
    view: bool,
}

pub(super) fn run_cmd(
    args: RunArgs,
    controller: &ControllerFactory,
    zygote: bool,
) -> Result<ExitCode> {
    let (scenario, dir) = args.scenario.resolve()?;
    let scenario = args.sets.apply(scenario, controller)?;
    let mode = Mode::from(args.mode);
    let started = Instant::now();
    let mut opts = run_options(&args, &scenario, controller, &dir)?;
    opts.zygote = zygote;
    // Before the banner: a setting this machine refuses is the only line printed.
    swarmrt_record::check_out_dir(&dir)?;
    opts.clock.rt.check("--priority", "--affinity")?;
    opts.agent_rt
        .check("--agent-priority", "--agent-affinity")?;
    let hosts = match &opts.hosts {
        Hosts::One => String::new(),
        Hosts::Local { k } => format!(" over {k} hosts (joined by Zenoh)"),
        Hosts::Remote { listen, remote } => format!(
            ", agents {}..{} on other hosts (bridge at {listen})",
            remote.start, remote.end
        ),
    };
    // Bound here, before any process starts: a busy port is the only line printed.
    let live = args
        .live
        .as_deref()
        .map(swarmrt_view::live::listen)
        .transpose()?;
    opts.live_fd = live.as_ref().map(std::os::fd::AsRawFd::as_raw_fd);
    swarmrt_runtime::transport::ipc_root()?;
    if let Some(note) = swarmrt_runtime::transport::ipc_root_note() {
        eprintln!("swarmrt: warning: {note}");
    }
    println!(
        "swarmrt run {}: {} agent processes + clock{hosts}, {} mode, T = {} s",
        scenario.name, scenario.agents, mode, scenario.duration
    );
    if let Hosts::Remote { .. } = &opts.hosts {
        println!(
            "  host key: {} (copy it to each other host and start its bridge with --key-file FILE)",
            swarmrt_runtime::supervisor::key_file(&dir).display()
        );
    }
    if let Some(l) = &live {
        println!("{}", live_line(l)?);
    }
    let mut bar = Bar::new(scenario.steps(), scenario.dt, !args.quiet, &dir);
    let mut report = supervisor::run(&scenario, &opts, &mut bar)?;
    let wall = started.elapsed().as_secs_f64();
    super::replay::check_run(&dir, &mut report.summary, controller, args.check_replay)?;
    crate::margin::annotate(&mut report.summary, &dir, &scenario, controller)?;
    print_summary(&report.summary, &dir, wall);
    if let Some(p) = &report.summary.process {
        print_latency(p);
        print_faults(p);
    }
    drop(live);
    if !args.no_plots {
        draw(&dir)?;
    }
    if args.view || args.live.is_some() {
        super::view::write_view(&dir)?;
    }
    if !report.leftovers.is_empty() {
        eprintln!(
            "swarmrt: warning: {} iceoryx2 files of the run were left behind",
            report.leftovers.len()
        );
    }
    Ok(verdict(&report, &dir, &args.fail_if))
}

/// How the run ended, said on stderr, and the exit code it gives: 1 for a break or a
/// failed gate, else whether the run completed.
fn verdict(
    report: &swarmrt_runtime::supervisor::RunReport,
    dir: &std::path::Path,
    fail_if: &[crate::compare::gate::Threshold],
) -> ExitCode {
    let broke = report
        .summary
        .process
        .as_ref()
        .and_then(|p| p.broke.as_ref());
    if let Some(b) = broke {
        eprintln!(
            "swarmrt: break on `{}`: {}; the run stopped there, its files in {} (trace.json holds its worst steps)",
            b.rule,
            b.why,
            dir.display()
        );
    } else if report.interrupted || !report.summary.completed {
        eprintln!("swarmrt: run interrupted; the run files hold every completed step");
    }
    let gate_held = gate(&report.summary, fail_if);
    if broke.is_some() || !gate_held {
        return ExitCode::from(1);
    }
    exit(!report.interrupted && report.summary.completed)
}

/// The line that says where the live page is, and who can reach it.
fn live_line(listener: &std::net::TcpListener) -> Result<String> {
    let addr = listener.local_addr()?;
    let reach = if addr.ip().is_loopback() {
        "this machine only"
    } else {
        "NOT loopback: anyone who reaches this address sees the run"
    };
    Ok(format!("  live view     http://{addr}/  ({reach})"))
}

/// The supervisor's options from `run`'s flags, each checked against `scenario`.
fn run_options(
    args: &RunArgs,
    scenario: &Scenario,
    controller: &ControllerFactory,
    dir: &std::path::Path,
) -> Result<RunOptions> {
    let mode = Mode::from(args.mode);
    let mut opts = RunOptions::new(mode, dir, &std::env::current_exe()?);
    opts.run = args.run.clone();
    let within = |name, t: Option<f64>, upto| {
        t.map(|t| crate::args::within_run(name, t, scenario, upto))
            .transpose()
    };
    opts.respawn = within("--respawn", args.respawn, true)?.map(Duration::from_secs_f64);
    opts.kill_clock_at = within("--kill-clock-at", args.kill_clock_at, false)?;
    opts.controller = controller.name().to_string();
    opts.clock = args.clock.settings(mode, scenario)?;
    opts.timeouts = args.clock.timeouts();
    opts.agent_rt = RtSettings {
        priority: args.agent_priority,
        affinity: args.agent_affinity.clone(),
        mlockall: args.clock.rt.mlockall,
    };
    opts.hosts = match (args.hosts, args.remote.clone(), args.listen.clone()) {
        (_, Some(remote), Some(listen)) => {
            swarmrt_runtime::launch::check_tcp_endpoint("--listen", &listen)?;
            Hosts::Remote { listen, remote }
        }
        (1, _, _) => Hosts::One,
        (k, _, _) => Hosts::Local { k: k.into() },
    };
    opts.hosts.check(scenario.agents)?;
    Ok(opts)
}

/// `--fail-if` on the run's own summary: says what held or what broke; whether it held.
fn gate(summary: &swarmrt_record::Summary, thresholds: &[crate::compare::gate::Threshold]) -> bool {
    if thresholds.is_empty() {
        return true;
    }
    let row = crate::compare::Row::of("run".into(), summary);
    let broken = crate::compare::gate::check_alone(&row, thresholds);
    for b in &broken {
        eprintln!("swarmrt: the run fails `{}`: {}", b.threshold, b.why);
    }
    if broken.is_empty() {
        let held: Vec<String> = thresholds.iter().map(|t| format!("`{t}`")).collect();
        println!("gate passed: the run fails none of {}", held.join(", "));
    }
    broken.is_empty()
}
