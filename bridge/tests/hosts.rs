//! One swarm over several hosts: hosts on this machine, each with its own iceoryx2
//! files, joined only by their bridges over Zenoh (loopback TCP), as `run --hosts K`
//! and as started by hand.

use std::process::Stdio;
use std::time::{Duration, Instant};

#[path = "../../tests/e2e/common.rs"]
mod common;
use common::*;

/// `run perturbed-fda --mode lockstep --remote REMOTE` under a unique name, its bridge
/// listening on a free loopback port, with `flags`; stderr piped. Returns the child,
/// the directory, the run name and the endpoint.
fn start_clock_host(
    tmp: &tempfile::TempDir,
    prefix: &str,
    remote: &str,
    flags: &[&str],
) -> (std::process::Child, std::path::PathBuf, String, String) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let child = swarmrt()
        .args(["run", "perturbed-fda", "--mode", "lockstep"])
        .args(flags)
        .args(["--remote", remote, "--listen", &listen, "--run", &name])
        .args(["--quiet", "--no-plots", "--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    (child, dir, name, listen)
}

/// `swarmrt WHAT HOST_ARGS EXTRA` (a hand-started bridge or agents), stderr piped.
fn start_host(what: &str, host_args: &[&str], extra: &[&str]) -> std::process::Child {
    swarmrt()
        .arg(what)
        .args(host_args)
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The host key of the run writing into `dir`, once it is there (`swarmrt run` writes
/// it before it starts the bridges): what a user copies to the run's other hosts.
fn run_key(dir: &std::path::Path) -> String {
    let key = dir.join("host-key");
    wait_for(|| key.exists().then_some(())).expect("the run's host key");
    key.to_str().unwrap().to_string()
}

/// A host key of no run (0600), for bridges whose key is not what is tested.
fn any_key(tmp: &tempfile::TempDir, byte: u8) -> String {
    use std::os::unix::fs::PermissionsExt;
    let path = tmp.path().join(format!("key-{byte}"));
    std::fs::write(&path, format!("{byte:02x}").repeat(32)).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path.to_str().unwrap().to_string()
}

fn hash(dir: &std::path::Path) -> String {
    summary(dir)["trajectory_sha256"]
        .as_str()
        .unwrap()
        .to_string()
}

#[test]
fn a_swarm_over_two_hosts_steps_exactly_like_simulate() {
    let tmp = tempdir();
    for scenario in ["nominal-fda", "perturbed-fda"] {
        // Lockstep, paced at dt: the first 2 s.
        let (o, dir, name) = run_to_end(
            &tmp,
            "hosts",
            &[
                scenario,
                "--hosts",
                "2",
                "--mode",
                "lockstep",
                "--duration",
                "2",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            hash(&dir),
            simulate_hash(&tmp, &[scenario, "--duration", "2"])
        );
        let s = summary(&dir);
        let stages = &s["latency"]["stages"];
        assert!(
            stages["network_tick"]["count"].as_u64().unwrap() > 0,
            "{stages}"
        );
        assert!(stages["network_state"]["count"].as_u64().unwrap() > 0);
        assert_clean(&dir, &name);
        // Fast: the whole scenario.
        let (o, dir, name) =
            run_to_end(&tmp, "hosts", &[scenario, "--hosts", "2", "--mode", "fast"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let ev = std::fs::read_to_string(dir.join("events.jsonl")).unwrap_or_default();
        let says = format!("{scenario}: {}\nevents: {ev}", stderr(&o));
        assert_eq!(hash(&dir), simulate_hash(&tmp, &[scenario]), "{says}");
        assert_clean(&dir, &name);
    }
}

#[test]
fn a_host_of_many_agents_loses_no_state_in_the_bridges_burst() {
    // Each step the clock host's bridge republishes 30 states at once: more than a
    // single agent's queue at the clock holds.
    let tmp = tempdir();
    let args = ["nominal-fda", "--agents", "60", "--duration", "2"];
    let mut run_args = args.to_vec();
    run_args.extend(["--hosts", "2", "--mode", "fast"]);
    let (o, dir, name) = run_to_end(&tmp, "hosts", &run_args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(hash(&dir), simulate_hash(&tmp, &args));
    assert_clean(&dir, &name);
}

#[test]
fn kills_on_other_hosts_go_through_their_bridges_and_stay_bit_identical() {
    let tmp = tempdir();
    // 10 agents over 3 hosts: 0..3 with the clock, 3..6, 6..10. Agent 7 and agent 4 are
    // on other hosts, agent 1 on the clock's.
    let kills = ["--kill", "7@0.5", "--kill", "4@1", "--kill", "1@1.5"];
    let mut args = vec![
        "perturbed-fda",
        "--hosts",
        "3",
        "--mode",
        "fast",
        "--duration",
        "3",
    ];
    args.extend(kills);
    let (o, dir, name) = run_to_end(&tmp, "hosts", &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut sim = vec!["perturbed-fda", "--duration", "3"];
    sim.extend(kills);
    assert_eq!(hash(&dir), simulate_hash(&tmp, &sim));
    let ev = events(&dir);
    for agent in [7, 4, 1] {
        assert!(
            ev.iter()
                .any(|e| e["event"] == "exit_confirmed" && e["agent"] == agent),
            "agent {agent}'s process was killed: {ev:?}"
        );
    }
    assert_clean(&dir, &name);
}

#[test]
fn a_killed_bridge_is_a_partition_and_its_agents_rejoin_through_the_next() {
    kill_the_bridge_of(1);
}

/// The clock host's bridge is the only way of every other host to the clock: the
/// supervisor says they are cut off, and its successor takes over the dead one's ports.
#[test]
fn a_killed_clock_host_bridge_is_replaced_and_every_other_host_rejoins() {
    kill_the_bridge_of(0);
}

/// Kills the bridge of `host` in a 2-host run of 10 agents: agents 5..9 leave the
/// roster in one step, all rejoin, the run ends with all 10, and says so.
fn kill_the_bridge_of(host: u32) {
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(
        &tmp,
        "partition",
        &[
            "perturbed-fda",
            "--hosts",
            "2",
            "--mode",
            "realtime",
            "--duration",
            "5",
            "--trace",
            "all",
        ],
    );
    wait_for_pids(&dir);
    let bridge = wait_for(|| {
        let v = json(&dir.join("pids.json"));
        v["bridges"][host.to_string()].as_i64()
    })
    .expect("the bridge");
    // Well into the run: every agent has been stepping for a while.
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: SIGKILL to the bridge this test's run started.
    unsafe { libc::kill(bridge as i32, libc::SIGKILL) };
    let status = wait_timeout(&mut child, Duration::from_secs(30));
    assert!(status.success(), "the run goes on through a partition");
    let ev = events(&dir);
    let left: Vec<u64> = ev
        .iter()
        .filter(|e| e["event"] == "death_detected" && e["detected_by"] == "partition")
        .map(|e| e["agent"].as_u64().unwrap())
        .collect();
    assert_eq!(left, vec![5, 6, 7, 8, 9], "host 1's agents left: {ev:?}");
    // All in one step: the loss is known at once (the bridge's TCP link closes, or the
    // supervisor reaps the clock host's bridge).
    let steps: Vec<u64> = ev
        .iter()
        .filter(|e| e["detected_by"] == "partition")
        .map(|e| e["step"].as_u64().unwrap())
        .collect();
    assert!(steps.windows(2).all(|w| w[0] == w[1]), "{steps:?}");
    let rejoined: Vec<u64> = ev
        .iter()
        .filter(|e| e["event"] == "rejoin")
        .map(|e| e["agent"].as_u64().unwrap())
        .collect();
    assert_eq!(rejoined.len(), 5, "every agent of host 1 rejoined: {ev:?}");
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    assert_eq!(s["faults"]["partitioned"], 5);
    assert_eq!(s["faults"]["rejoins"], 5);
    // The same agent processes went on: none was restarted.
    assert_eq!(s["faults"]["respawns"], 0);
    // The run's journal replays to its own trajectory, the partition included.
    assert_eq!(s["journal"]["replays"], true, "{s}");
    let csv = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    let last = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    let at_end = csv
        .lines()
        .filter(|l| l.starts_with(&format!("{last},")))
        .count();
    assert_eq!(at_end, 10, "all 10 agents are in the last step");
    // The trace has the network legs of the other host's agents, on the bridges' track,
    // and the partition on each cut-off agent's track.
    let trace = json(&dir.join("trace.json"));
    let events = trace["traceEvents"].as_array().unwrap();
    let bridges = trace_track(events, "bridges");
    let legs = |name: &str| {
        events
            .iter()
            .filter(|e| e["name"] == name && e["pid"] == bridges)
            .count()
    };
    assert!(legs("tick out") > 100 && legs("state back") > 100);
    let partitions = events
        .iter()
        .filter(|e| e["name"] == "death_detected" && e["args"]["detected_by"] == "partition")
        .count();
    assert_eq!(partitions, 5);
    assert_clean(&dir, &name);
}

/// A clock-host bridge that dies at each start would be restarted for ever while the
/// other hosts stayed cut off: after three quick deaths in a row the run stops, keeps
/// its files, and fails with one line.
#[test]
fn a_bridge_that_keeps_dying_at_its_start_fails_the_run_loudly() {
    let tmp = tempdir();
    let name = unique("giveup");
    let dir = out(&tmp, &name);
    let mut child = swarmrt()
        .args(["run", "perturbed-fda", "--hosts", "2", "--duration", "20"])
        .args(["--quiet", "--no-plots", "--run", &name, "--out"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(1000));
    // Kill the bridge of host 0, then each successor as soon as it is listed.
    let mut killed = Vec::new();
    let until = Instant::now() + Duration::from_secs(15);
    while killed.len() < 3 && Instant::now() < until {
        let pid = json(&dir.join("pids.json"))["bridges"]["0"].as_i64();
        if let Some(pid) = pid.filter(|p| !killed.contains(p)) {
            // SAFETY: SIGKILL to a bridge this test's run started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            killed.push(pid);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(killed.len(), 3, "three bridges of host 0 were started");
    let status = wait_timeout(&mut child, Duration::from_secs(30));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains("the bridge of host 0 died 3 times in a row")
            && last.contains("keep every complete step"),
        "{err}"
    );
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    assert!(s["fault"].as_str().unwrap().contains("cut off for good"));
    assert!(dir.join("trajectories.csv").exists());
    assert_clean(&dir, &name);
}

/// A clock stopped for a second in a realtime run over two hosts: the agents of both
/// hosts overrun the rows' grace, and every row they lack is in the record.
#[test]
fn a_stopped_clock_over_hosts_leaves_every_missing_row_in_the_record() {
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(
        &tmp,
        "clockstop",
        &["nominal-fda", "--hosts", "2", "--duration", "5"],
    );
    wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(1500));
    let clock = json(&dir.join("pids.json"))["clock"].as_i64().unwrap() as i32;
    // SAFETY: SIGSTOP and SIGCONT to the clock this test's run started.
    unsafe { libc::kill(clock, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(1200));
    unsafe { libc::kill(clock, libc::SIGCONT) };
    let status = wait_timeout(&mut child, Duration::from_secs(30));
    assert!(status.success());
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    let reported: u64 = events(&dir)
        .iter()
        .filter(|e| e["event"] == "rows_lost")
        .map(|e| e["rows"].as_u64().unwrap())
        .sum();
    assert_eq!(reported, s["faults"]["rows_lost"].as_u64().unwrap());
    // And every row an agent lacks is one of those, or a step it was out of the roster.
    assert_clean(&dir, &name);
}

#[test]
fn a_killed_clock_stops_the_agents_of_every_host_within_a_second() {
    let tmp = tempdir();
    let (o, dir, name) = run_to_end(
        &tmp,
        "hosts",
        &[
            "perturbed-fda",
            "--hosts",
            "2",
            "--duration",
            "5",
            "--kill-clock-at",
            "1",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    let after_ms: f64 = err
        .split("every agent had exited ")
        .nth(1)
        .and_then(|r| r.split(" ms").next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    assert!(after_ms < 1000.0, "{err}");
    assert_clean(&dir, &name);
}

/// The multi-machine form on one machine: `run --remote` on the clock's host; a bridge
/// and `agent --ids` started by hand as host 1.
#[test]
fn hand_started_hosts_join_a_run_over_a_listening_bridge() {
    let tmp = tempdir();
    let (run_child, dir, name, listen) =
        start_clock_host(&tmp, "remote", "6..10", &["--duration", "1"]);
    // The same scenario and flags as the clock's host.
    let host1 = [
        "perturbed-fda",
        "--duration",
        "1",
        "--run",
        &name,
        "--host",
        "1",
    ];
    let key = run_key(&dir);
    let mut bridge = start_host(
        "bridge",
        &host1,
        &["--ids", "6..10", "--connect", &listen, "--key-file", &key],
    );
    let mut agents = start_host("agent", &host1, &["--ids", "6..10"]);
    let o = run_child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(wait_timeout(&mut bridge, Duration::from_secs(10)).success());
    assert!(wait_timeout(&mut agents, Duration::from_secs(10)).success());
    assert_eq!(
        hash(&dir),
        simulate_hash(&tmp, &["perturbed-fda", "--duration", "1"])
    );
    assert_clean(&dir, &name);
}

#[test]
fn bad_hosts_each_get_one_clear_line() {
    let tmp = tempdir();
    let name = unique("bad");
    let key = any_key(&tmp, 1);
    // Nobody listens there: the bridge gives up after --connect-timeout.
    let unreachable = format!("tcp/127.0.0.1:{}", free_port());
    let t0 = Instant::now();
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--key-file",
        &key,
        "--run",
        &name,
        "--host",
        "1",
        "--ids",
        "5..10",
        "--connect",
        &unreachable,
        "--connect-timeout",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("cannot reach a bridge at tcp/127.0.0.1:"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(t0.elapsed() < Duration::from_secs(10));
    // Not an endpoint.
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--key-file",
        &key,
        "--run",
        &name,
        "--ids",
        "5..10",
        "--connect",
        "nowhere",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--connect = nowhere: must be a Zenoh endpoint"),
        "{}",
        stderr(&o)
    );
    // A Zenoh config file that is not one.
    let bad = out(&tmp, "bad.json5");
    std::fs::write(&bad, "not json {").unwrap();
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--key-file",
        &key,
        "--run",
        &name,
        "--ids",
        "5..10",
        "--connect",
        &unreachable,
        "--zenoh-config",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("bad.json5: not a Zenoh config"),
        "{}",
        stderr(&o)
    );
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    // Ids out of the run.
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--key-file",
        &key,
        "--run",
        &name,
        "--ids",
        "5..11",
        "--connect",
        &unreachable,
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--ids = 5..11: must be a non-empty range A..B within 0..10"));
    // A split the run cannot have, or a --listen port another process holds.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = format!("tcp/{}", busy.local_addr().unwrap());
    let busy_says = format!("--listen {busy}: cannot listen there");
    for (flags, says) in [
        (
            vec!["--remote", "5..10", "--listen", busy.as_str()],
            busy_says.as_str(),
        ),
        (vec!["--hosts", "11"], "--hosts = 11: must be in 1..=10"),
        (
            vec!["--remote", "3..7", "--listen", "tcp/127.0.0.1:1"],
            "--remote = 3..7: must be A..10",
        ),
        (
            vec!["--remote", "3..10", "--listen", "nowhere"],
            "--listen = nowhere",
        ),
    ] {
        let mut args = vec!["run", "perturbed-fda", "--out"];
        let d = out(&tmp, &unique("bad"));
        args.push(d.to_str().unwrap());
        args.extend(flags);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
        assert!(!d.exists(), "nothing is created for a bad split");
    }
}

#[test]
fn a_second_bridge_for_the_same_agents_and_a_host_of_another_scenario_are_refused() {
    let tmp = tempdir();
    let (mut run_child, dir, name, listen) =
        start_clock_host(&tmp, "claims", "6..10", &["--startup-timeout", "4"]);
    let key = run_key(&dir);
    let bridge = |host: &str, ids: &str, seed: &str| {
        let host_args = [
            "perturbed-fda",
            "--run",
            &name,
            "--host",
            host,
            "--seed",
            seed,
        ];
        start_host(
            "bridge",
            &host_args,
            &["--ids", ids, "--connect", &listen, "--key-file", &key],
        )
    };
    let mut first = bridge("1", "6..10", "0");
    std::thread::sleep(Duration::from_millis(1500));
    let second = bridge("2", "8..10", "0").wait_with_output().unwrap();
    assert_eq!(second.status.code(), Some(2));
    let err = stderr(&second);
    assert!(err.contains("host 1 of run"), "{err}");
    assert!(err.contains("already bridges agents 6..10"), "{err}");
    // The host's agents never appear: the clock names them at its start-up timeout.
    let o = wait_timeout(&mut run_child, Duration::from_secs(30));
    assert_eq!(o.code(), Some(1));
    let _ = wait_timeout(&mut first, Duration::from_secs(10));
    let ev = events(&dir);
    assert!(
        ev.iter()
            .any(|e| e["event"] == "startup_timeout"
                && e["missing"] == serde_json::json!([6, 7, 8, 9])),
        "{ev:?}"
    );
    assert_clean(&dir, &name);

    // A bridge whose scenario differs from the clock's stops at the first tick.
    let (mut run_child, dir, name, listen) = start_clock_host(
        &tmp,
        "mismatch",
        "9..10",
        &["--startup-timeout", "4", "--duration", "1"],
    );
    let host1 = [
        "perturbed-fda",
        "--run",
        &name,
        "--host",
        "1",
        "--seed",
        "7",
    ];
    let key = run_key(&dir);
    let mismatched = start_host(
        "bridge",
        &host1,
        &["--ids", "9..10", "--connect", &listen, "--key-file", &key],
    );
    let agents = start_host("agent", &host1, &["--ids", "9..10"]);
    let b = mismatched.wait_with_output().unwrap();
    assert_eq!(b.status.code(), Some(1));
    assert!(
        stderr(&b).contains("this host's scenario differs from the clock's"),
        "{}",
        stderr(&b)
    );
    let a = agents.wait_with_output().unwrap();
    assert!(!a.status.success());
    assert!(
        stderr(&a).contains("scenario differs from the clock's"),
        "{}",
        stderr(&a)
    );
    // The clock's host goes on without that host.
    wait_timeout(&mut run_child, Duration::from_secs(30));
    assert_clean(&dir, &name);
}

#[test]
fn without_the_bridge_binary_a_run_over_hosts_is_refused_before_it_starts() {
    // `swarmrt` alone (as `cargo run` builds it): no swarmrt-bridge beside it.
    let tmp = tempdir();
    let lone = tmp.path().join("bin").join("swarmrt");
    std::fs::create_dir_all(lone.parent().unwrap()).unwrap();
    copy_exe(&swarmrt_exe(), &lone);
    let dir = out(&tmp, "hosts");
    let o = std::process::Command::new(&lone)
        .args(["run", "nominal-fda", "--hosts", "2", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("needs the swarmrt-bridge binary")
            && err.contains("cargo build --release --workspace"),
        "{err}"
    );
    assert!(!dir.exists(), "nothing is created");
    // By hand too.
    let o = std::process::Command::new(&lone)
        .args([
            "bridge",
            "nominal-fda",
            "--run",
            "nobody",
            "--ids",
            "5..10",
            "--connect",
            "tcp/127.0.0.1:9",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("needs the swarmrt-bridge binary"),
        "{}",
        stderr(&o)
    );
}

/// Bridges for a run that does not exist: the clock host's finds no clock, another
/// host's finds no bridge of the clock's host (only one of another run); each says so
/// in one line after 10 s and leaves nothing.
#[test]
fn bridges_of_a_run_that_does_not_exist_say_so_and_leave_nothing() {
    let tmp = tempdir();
    let key = any_key(&tmp, 2);
    let (run0, run1) = (unique("nobody"), unique("nobody"));
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let started = Instant::now();
    let host0 = start_host(
        "bridge",
        &[
            "nominal-fda",
            "--run",
            &run0,
            "--host",
            "0",
            "--ids",
            "0..5",
        ],
        &["--listen", &listen, "--key-file", &key],
    );
    std::thread::sleep(Duration::from_millis(500));
    let host1 = start_host(
        "bridge",
        &[
            "nominal-fda",
            "--run",
            &run1,
            "--host",
            "1",
            "--ids",
            "5..10",
        ],
        &["--connect", &listen, "--key-file", &key],
    );
    for (child, says) in [
        (host0, format!("no clock for run `{run0}` after 10 s")),
        (
            host1,
            "host 1: no bridge of the clock's host for this run after 10 s".to_string(),
        ),
    ] {
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(&says), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    assert!(started.elapsed() < Duration::from_secs(25));
    for run in [&run0, &run1] {
        assert!(leftovers(run).is_empty(), "{:?}", leftovers(run));
    }
    // Stopped by a signal while it waits, the clock host's bridge leaves nothing either.
    let run2 = unique("nobody");
    let mut host0 = start_host(
        "bridge",
        &[
            "nominal-fda",
            "--run",
            &run2,
            "--host",
            "0",
            "--ids",
            "0..5",
        ],
        &[
            "--listen",
            &format!("tcp/127.0.0.1:{}", free_port()),
            "--key-file",
            &key,
        ],
    );
    wait_for(|| (!leftovers(&run2).is_empty()).then_some(())).expect("its files");
    // SAFETY: SIGTERM to the bridge this test started.
    unsafe { libc::kill(host0.id() as i32, libc::SIGTERM) };
    wait_timeout(&mut host0, Duration::from_secs(10));
    assert!(leftovers(&run2).is_empty(), "{:?}", leftovers(&run2));
}

/// A host that reaches the run's port but does not hold its host key (another user who
/// read the run name from /dev/shm, or any peer on the network) is refused: its claim
/// and its states change nothing, the run says so, and its agents never join. Without
/// any key a bridge does not start at all.
#[test]
fn a_host_without_the_runs_key_is_refused_and_joins_nothing() {
    let tmp = tempdir();
    let (mut run_child, dir, name, listen) = start_clock_host(
        &tmp,
        "intruder",
        "6..10",
        &["--startup-timeout", "4", "--duration", "1"],
    );
    let host1 = [
        "perturbed-fda",
        "--duration",
        "1",
        "--run",
        &name,
        "--host",
        "1",
    ];
    // The run's key file is its user's alone.
    let real = run_key(&dir);
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&real).unwrap().permissions().mode();
    assert_eq!(mode & 0o077, 0, "host-key mode {mode:o}");
    let wrong = any_key(&tmp, 9);
    let mut bridge = start_host(
        "bridge",
        &host1,
        &["--ids", "6..10", "--connect", &listen, "--key-file", &wrong],
    );
    let mut agents = start_host("agent", &host1, &["--ids", "6..10"]);
    let status = wait_timeout(&mut run_child, Duration::from_secs(40));
    let mut err = String::new();
    use std::io::Read;
    run_child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "refused a bridge that claims host 1, agents 6..10, without the run's host key"
        ),
        "{err}"
    );
    let ev = events(&dir);
    assert!(
        ev.iter()
            .any(|e| e["event"] == "startup_timeout"
                && e["missing"] == serde_json::json!([6, 7, 8, 9])),
        "{ev:?}"
    );
    // The intruder's own host stops cleanly when told, and leaves nothing either.
    for p in [&bridge, &agents] {
        // SAFETY: SIGTERM to a process this test started.
        unsafe { libc::kill(p.id() as i32, libc::SIGTERM) };
    }
    wait_timeout(&mut bridge, Duration::from_secs(15));
    wait_timeout(&mut agents, Duration::from_secs(15));
    assert_clean(&dir, &name);
    // A second bridge of the clock's host, with the right key: refused in the run's
    // terms (iceoryx2's `ExceedsMaxSupportedPublishers` before).
    let (mut second_run, dir2, name2, listen2) = start_clock_host(
        &tmp,
        "second",
        "6..10",
        &["--startup-timeout", "3", "--duration", "1"],
    );
    let key2 = run_key(&dir2);
    wait_for(|| dir2.join("pids.json").exists().then_some(())).expect("the run's pids");
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--duration",
        "1",
        "--run",
        &name2,
        "--host",
        "0",
        "--ids",
        "0..6",
        "--listen",
        &format!("tcp/127.0.0.1:{}", free_port()),
        "--key-file",
        &key2,
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is already running for it"), "{err}");
    assert!(!err.contains("iceoryx2:"), "{err}");
    let _ = listen2;
    wait_timeout(&mut second_run, Duration::from_secs(30));
    assert_clean(&dir2, &name2);
    // No key at all: one line, exit 2, before it connects anywhere.
    let o = run(&[
        "bridge",
        "perturbed-fda",
        "--run",
        &name,
        "--host",
        "1",
        "--ids",
        "6..10",
        "--connect",
        &listen,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no host key: give the bridge the run's host key with --key-file"),
        "{}",
        stderr(&o)
    );
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
}

/// Another user cannot write the run's node counter (iceoryx2 makes it 0666; the run
/// makes it 0600), and a file of theirs named like the run that appears after the
/// start does not stop a bridge's successor.
#[test]
fn the_node_counter_is_private_and_a_stray_file_does_not_stop_a_successor() {
    // Here, not among tests/e2e: a killed bridge's half-made files must not meet the
    // `swarmrt clean` of a test running beside it.
    let Some((_user, uid, gid)) = other_user() else {
        eprintln!("skipped: making another user needs root");
        return;
    };
    let tmp = tempdir();
    let (child, dir, name) = spawn_run(
        &tmp,
        "counter",
        &[
            "nominal-fda",
            "--duration",
            "5",
            "--hosts",
            "2",
            "--mode",
            "lockstep",
        ],
    );
    let pids = wait_for(|| {
        let text = std::fs::read_to_string(dir.join("pids.json")).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v["bridges"]["1"].as_u64()
    })
    .expect("bridge 1's pid");
    let counters: Vec<String> = leftovers(&name)
        .into_iter()
        .filter(|f| f.ends_with("global_mgmt"))
        .collect();
    assert!(!counters.is_empty(), "{:?}", leftovers(&name));
    use std::os::unix::fs::PermissionsExt;
    for c in &counters {
        let mode = std::fs::metadata(c).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "{c}: {mode:o}");
        let o = as_user(
            &uid,
            &gid,
            std::path::Path::new("sh"),
            &["-c", &format!("printf xxxxxxxxxxxxxxxx > {c}")],
        );
        assert!(!o.status.success(), "another user wrote {c}");
    }
    // A junk file of the other user's with host 1's prefix, then host 1's bridge dies.
    let junk = format!("/dev/shm/iox2_swarmrt1_{name}.zz");
    sh_as_user(&uid, &gid, &format!(": > {junk}"));
    // SAFETY: SIGKILL to a bridge of the run this test started.
    unsafe { libc::kill(pids as i32, libc::SIGKILL) };
    let (code, err) = finish(child, Duration::from_secs(40));
    let _ = std::fs::remove_file(&junk);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("runs again as pid"), "{err}");
    assert!(!err.contains("belongs to"), "{err}");
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}

/// swarmrt-py, beside swarmrt (`cargo test --workspace` builds it), with `--law LAW`.
fn swarmrt_py(law: &str) -> std::process::Command {
    let exe = swarmrt_exe().with_file_name("swarmrt-py");
    assert!(exe.is_file(), "no swarmrt-py at {}", exe.display());
    let mut c = std::process::Command::new(exe);
    c.args(["--law", law]);
    c
}

/// A Python law over two hosts started by hand, as on two machines: the agents of the
/// other host are forked from that host's own zygote, and the run steps as `simulate`.
#[test]
fn a_python_law_runs_over_hand_started_hosts_with_each_hosts_agents_forked() {
    if std::env::var_os("SWARMRT_NO_PYTHON").is_some() {
        eprintln!("skipped: SWARMRT_NO_PYTHON is set");
        return;
    }
    let law = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/python/consensus.py")
        .display()
        .to_string();
    let tmp = tempdir();
    let name = unique("pyremote");
    let dir = out(&tmp, &name);
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let model = ["nominal-fda", "--duration", "1"];
    let run_child = swarmrt_py(&law)
        .arg("run")
        .args(model)
        .args([
            "--mode", "lockstep", "--remote", "6..10", "--listen", &listen,
        ])
        .args([
            "--run",
            &name,
            "--quiet",
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let host1 = [&model[..], &["--run", &name, "--host", "1"]].concat();
    let key = run_key(&dir);
    let mut bridge = swarmrt_py(&law)
        .arg("bridge")
        .args(&host1)
        .args(["--ids", "6..10", "--connect", &listen, "--key-file", &key])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut agents = swarmrt_py(&law)
        .arg("agent")
        .args(&host1)
        .args(["--ids", "6..10"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Host 1's agents are the `agent --ids` process's children, forked from a zygote:
    // their command line is the zygote's.
    let host_pid = agents.id();
    let forked = wait_for(|| {
        let kids: Vec<String> = std::fs::read_dir("/proc")
            .ok()?
            .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
            .filter(|pid| {
                std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
                    s.rsplit_once(')')
                        .and_then(|(_, r)| r.split_whitespace().nth(1)?.parse::<u32>().ok())
                        == Some(host_pid)
                })
            })
            .filter_map(|pid| std::fs::read_to_string(format!("/proc/{pid}/cmdline")).ok())
            .filter(|c| c.contains("launched\0agent"))
            .collect();
        let zygoted = std::fs::read_dir("/proc")
            .ok()?
            .filter_map(|e| e.ok())
            .any(|e| {
                std::fs::read_to_string(e.path().join("cmdline"))
                    .is_ok_and(|c| c.contains("launched\0zygote\0") && c.contains(&name))
            });
        (kids.is_empty() && zygoted).then_some(())
    });
    assert!(
        forked.is_some(),
        "host 1's agents were not forked from a zygote"
    );
    let o = run_child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let bridged = wait_timeout(&mut bridge, Duration::from_secs(10));
    let mut said = String::new();
    if let Some(mut e) = bridge.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut said);
    }
    assert!(bridged.success(), "{said}");
    assert!(wait_timeout(&mut agents, Duration::from_secs(10)).success());
    let sim = out(&tmp, "simulate");
    let o = swarmrt_py(&law)
        .arg("simulate")
        .args(model)
        .args(["--no-plots", "--out", sim.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(hash(&dir), hash(&sim));
    assert_clean(&dir, &name);
}

/// Copies the binary at `from` to `to`, by a `cp` of its own: the copy's write
/// descriptor then lives only in that process, never in this one, where a test running
/// in parallel could fork while it is open and make the copy's exec fail with ETXTBSY.
fn copy_exe(from: &std::path::Path, to: &std::path::Path) {
    let ok = std::process::Command::new("cp")
        .arg(from)
        .arg(to)
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "cannot copy {} to {}", from.display(), to.display());
}
