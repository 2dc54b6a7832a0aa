//! No run can harm another, an intruder changes nothing, and a run fails early and
//! cleanly when the machine cannot hold it.

use std::os::unix::process::CommandExt;
use std::time::{Duration, Instant};

use crate::common::*;

#[test]
fn a_run_whose_name_extends_another_and_clean_leave_it_alone() {
    let tmp = tempdir();
    let (mut a, dir_a, name_a) = start_run(
        &tmp,
        "ext",
        &["nominal-fda", "--duration", "4", "--respawn", "200ms"],
    );
    let pids = wait_for_pids(&dir_a);
    // A run named `<a>_x`, start to end, then `swarmrt clean`, while `a` runs.
    let name_b = format!("{name_a}_x");
    let dir_b = out(&tmp, &name_b);
    let o = run(&[
        "run",
        "nominal-fda",
        "--duration",
        "0.5",
        "--quiet",
        "--no-plots",
        "--run",
        &name_b,
        "--out",
        dir_b.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["clean"]);
    assert!(o.status.success());
    let removed = stdout(&o)
        .lines()
        .filter(|l| l.starts_with("removed"))
        .collect::<String>();
    assert!(
        !removed.contains(&name_a),
        "clean touched the live run: {}",
        stdout(&o)
    );
    assert!(
        !leftovers(&name_a).is_empty(),
        "the live run lost its iceoryx2 files"
    );
    // `a` still works: a killed agent is respawned and rejoins through its services.
    // SAFETY: SIGKILL to an agent of our own run.
    unsafe { libc::kill(pids[3], libc::SIGKILL) };
    let status = wait_timeout(&mut a, Duration::from_secs(20));
    assert!(status.success());
    let s = summary(&dir_a);
    assert_eq!(
        (
            s["faults"]["respawns"].as_u64(),
            s["faults"]["rejoins"].as_u64()
        ),
        (Some(1), Some(1))
    );
    assert_eq!(s["live_at_end"], 10);
    assert_clean(&dir_a, &name_a);
    assert_clean(&dir_b, &name_b);
}

#[test]
fn the_same_run_name_twice_is_refused_at_once_and_the_first_is_untouched() {
    let tmp = tempdir();
    let args = ["nominal-fda", "--mode", "lockstep", "--duration", "3"];
    let (mut a, dir_a, name) = start_run(&tmp, "twice", &args);
    wait_for_pids(&dir_a);
    let started = Instant::now();
    let dir_b = out(&tmp, "second");
    let o = run(&[
        "run",
        "nominal-fda",
        "--quiet",
        "--run",
        &name,
        "--out",
        dir_b.to_str().unwrap(),
    ]);
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("run `{name}` is already running")),
        "{}",
        stderr(&o)
    );
    assert!(!dir_b.exists());
    assert!(wait_timeout(&mut a, Duration::from_secs(20)).success());
    let s = summary(&dir_a);
    assert_eq!(s["completed"], true);
    assert_eq!(
        s["trajectory_sha256"],
        simulate_hash(&tmp, &["nominal-fda", "--duration", "3"])
    );
    assert_clean(&dir_a, &name);
}

#[test]
fn an_impostor_or_a_stranger_is_refused_and_changes_nothing() {
    let tmp = tempdir();
    let args = [
        "nominal-fda",
        "--mode",
        "lockstep",
        "--duration",
        "3",
        "--kill",
        "3@2s",
    ];
    let (mut a, dir, name) = start_run(&tmp, "impostor", &args);
    let pids = wait_for_pids(&dir);
    // A second agent 3, and an agent 5 of another scenario, started by hand.
    let impostor = run(&[
        "agent",
        "nominal-fda",
        "--run",
        &name,
        "--id",
        "3",
        "--duration",
        "3",
    ]);
    let stranger = run(&[
        "agent",
        "nominal-fda",
        "--run",
        &name,
        "--id",
        "5",
        "--seed",
        "9",
    ]);
    assert!(!impostor.status.success());
    assert!(
        stderr(&impostor).contains("is already running as pid"),
        "{}",
        stderr(&impostor)
    );
    assert!(!stranger.status.success());
    assert!(
        stderr(&stranger).contains("scenario differs"),
        "{}",
        stderr(&stranger)
    );
    // Nobody but the supervisor can tell the clock anything: its control service takes
    // one publisher, and the supervisor holds it.
    let config = swarmrt_runtime::transport::config(&name).unwrap();
    let node = swarmrt_runtime::transport::node(&config, "intruder").unwrap();
    let services = swarmrt_runtime::transport::Services::open(
        &node,
        &name,
        swarmrt_runtime::transport::Sizes::agents(10),
    )
    .unwrap();
    assert!(services.control_publisher().is_err());
    drop((services, node));
    assert!(wait_timeout(&mut a, Duration::from_secs(20)).success());
    let s = summary(&dir);
    let sim = ["nominal-fda", "--duration", "3", "--kill", "3@2s"];
    assert_eq!(
        s["trajectory_sha256"],
        simulate_hash(&tmp, &sim),
        "{}",
        divergence(&dir)
    );
    assert_eq!(s["live_at_end"], 9);
    // The scheduled kill went to the real agent 3, not to the impostor.
    let kill = events(&dir)
        .into_iter()
        .find(|e| e["event"] == "kill")
        .unwrap();
    assert_eq!(kill["pid"].as_i64(), Some(pids[4] as i64), "pids: {pids:?}");
    let refused: Vec<serde_json::Value> = events(&dir)
        .into_iter()
        .filter(|e| e["event"] == "refused")
        .collect();
    // Each hand-started process announces itself until its first tick, then exits:
    // one that exits before the clock has read its announcement is never heard
    // (seen in 1 of 10 runs under load), so only what was heard is checked.
    assert!(
        refused
            .iter()
            .all(|e| e["reason"] == "wrong_token" && (e["agent"] == 3 || e["agent"] == 5)),
        "{refused:?}"
    );
    assert_eq!(s["faults"]["refused"].as_u64(), Some(refused.len() as u64));
    assert_clean(&dir, &name);
}

#[test]
fn a_signal_during_start_up_ends_the_run_within_a_second() {
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(
        &tmp,
        "early",
        &["nominal-fda", "--agents", "40", "--duration", "20"],
    );
    std::thread::sleep(Duration::from_millis(100));
    let signalled = Instant::now();
    // SAFETY: SIGINT to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = wait_timeout(&mut child, Duration::from_secs(10));
    let took = signalled.elapsed();
    assert!(took < Duration::from_secs(1), "{took:?}");
    assert!(!status.success());
    if dir.join("pids.json").exists() {
        assert_clean(&dir, &name);
    }
    assert!(leftovers(&name).is_empty());
}

/// `swarmrt ARGS` with one resource limit lowered (soft and hard) in the child.
fn limited(resource: libc::__rlimit_resource_t, limit: u64, args: &[&str]) -> std::process::Output {
    let mut cmd = swarmrt();
    cmd.args(args);
    // SAFETY: setrlimit between fork and exec, on the child only.
    unsafe {
        cmd.pre_exec(move || {
            let l = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            libc::setrlimit(resource, &l);
            Ok(())
        });
    }
    cmd.output().unwrap()
}

#[test]
fn limits_the_machine_cannot_meet_are_refused_before_anything_starts() {
    let tmp = tempdir();
    let dir = out(&tmp, "limits");
    let o = limited(
        libc::RLIMIT_NOFILE,
        1024,
        &[
            "run",
            "--agents",
            "300",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("agents = 300") && stderr(&o).contains("open files"),
        "{}",
        stderr(&o)
    );
    let o = limited(
        libc::RLIMIT_NPROC,
        20,
        &[
            "run",
            "--agents",
            "30",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("processes"), "{}", stderr(&o));
    assert!(!dir.exists(), "a refused run created its directory");
}

#[test]
fn run_files_are_readable_only_by_their_user() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempdir();
    let (mut child, dir, name) = start_run(
        &tmp,
        "private",
        &["nominal-fda", "--mode", "fast", "--duration", "1"],
    );
    assert!(wait_timeout(&mut child, Duration::from_secs(20)).success());
    let mut seen = 0;
    for e in walk(&dir) {
        let mode = std::fs::metadata(&e).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{} is {:o}", e.display(), mode);
        seen += 1;
    }
    assert!(seen >= 8, "{seen} files");
    assert_clean(&dir, &name);
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = vec![dir.to_path_buf()];
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        if e.path().is_dir() {
            out.extend(walk(&e.path()));
        } else {
            out.push(e.path());
        }
    }
    out
}

#[test]
fn a_full_disk_stops_the_run_at_once_naming_the_file_and_keeps_whole_steps() {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: mounting a small tmpfs needs root");
        return;
    }
    let tmp = tempdir();
    let mnt = tmp.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let ok = std::process::Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=200k",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "cannot mount a tmpfs as root");
    let dir = mnt.join("run");
    let name = unique("full");
    let started = Instant::now();
    let o = run(&[
        "run",
        "nominal-fda",
        "--mode",
        "fast",
        "--quiet",
        "--no-plots",
        "--run",
        &name,
        "--out",
        dir.to_str().unwrap(),
    ]);
    let took = started.elapsed();
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap_or_default();
    let has_summary = dir.join("summary.json").exists();
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains(".csv") || stderr(&o).contains(".json"),
        "the error names no file: {}",
        stderr(&o)
    );
    // A summary that could not be written is said to be missing.
    assert_eq!(
        has_summary,
        !stderr(&o).contains("no summary.json was written"),
        "{}",
        stderr(&o)
    );
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    assert!(
        took < Duration::from_secs(10),
        "{took:?}: the run went on after the disk was full"
    );
    // Whole steps only: every step present has all 10 agents.
    assert!(traj.ends_with('\n'));
    let mut per_step = std::collections::BTreeMap::new();
    for line in traj.lines().skip(1) {
        *per_step
            .entry(line.split(',').next().unwrap().to_string())
            .or_insert(0) += 1;
    }
    assert!(!per_step.is_empty());
    assert!(
        per_step.values().all(|&n| n == 10),
        "a torn step: {per_step:?}"
    );
    assert!(leftovers(&name).is_empty());
}

/// An agent for a run that does not exist says so after 10 s, and one stopped by a
/// signal before any clock came leaves nothing behind either.
#[test]
fn an_agent_of_a_run_that_does_not_exist_says_so_and_leaves_nothing() {
    let name = unique("nobody");
    let started = Instant::now();
    let o = run(&["agent", "nominal-fda", "--run", &name, "--id", "1"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains(&format!("agent 1: no clock for run `{name}` after 10 s")),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(started.elapsed() < Duration::from_secs(20));
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));

    let name = unique("nobody");
    let mut agent = swarmrt()
        .args(["agent", "nominal-fda", "--run", &name, "--id", "1"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    assert!(!leftovers(&name).is_empty(), "the agent made its files");
    // SAFETY: SIGTERM to the agent this test started.
    unsafe { libc::kill(agent.id() as i32, libc::SIGTERM) };
    wait_timeout(&mut agent, Duration::from_secs(10));
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
}

/// Another user's files and runs: that user runs swarmrt beside root, its `clean`
/// leaves root's live run alone, and a run name it squats in /dev/shm is refused with
/// one line naming the file and its owner.
#[test]
fn another_user_runs_beside_and_can_neither_squat_nor_clean_a_run() {
    let Some((user, uid, gid)) = other_user() else {
        eprintln!("skipped: making another user needs root");
        return;
    };
    // The binary where the other user may run it.
    let bin = std::path::PathBuf::from(format!("/tmp/swarmrt-bin-{}", std::process::id()));
    std::fs::create_dir_all(&bin).unwrap();
    let exe = bin.join("swarmrt");
    copy_exe(&swarmrt_exe(), &exe);
    let as_other = |args: &[&str]| {
        std::process::Command::new("setpriv")
            .args(["--reuid", &uid, "--regid", &gid, "--clear-groups", "--"])
            .arg(&exe)
            .args(args)
            .env("HOME", "/tmp")
            .env_remove(swarmrt_runtime::transport::IPC_DIR_VAR)
            .output()
            .unwrap()
    };
    let tmp = tempdir();
    let (mut live, dir, name) = start_run(&tmp, "owned", &["nominal-fda", "--duration", "4"]);
    wait_for_pids(&dir);
    let ours = leftovers(&name);
    assert!(!ours.is_empty());

    // The other user runs a swarm of its own at the same time.
    let other_out = format!("/tmp/swarmrt-other-run-{}", std::process::id());
    let o = as_other(&[
        "run",
        "nominal-fda",
        "--duration",
        "1",
        "--quiet",
        "--no-plots",
        "--out",
        &other_out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Its clean finds nothing of its own, and touches nothing of root's live run.
    let o = as_other(&["clean"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("nothing to remove"), "{}", stdout(&o));
    let gone: Vec<&String> = ours
        .iter()
        .filter(|p| !std::path::Path::new(p).exists())
        .collect();
    assert!(gone.is_empty(), "root's live run lost {gone:?}");
    assert!(wait_timeout(&mut live, Duration::from_secs(30)).success());
    assert_clean(&dir, &name);

    // It squats a run name in /dev/shm before root uses it.
    let squatted = unique("squat");
    let page = format!("/dev/shm/iox2_swarmrt_{squatted}.wake");
    let o = std::process::Command::new("setpriv")
        .args(["--reuid", &uid, "--regid", &gid, "--clear-groups", "--"])
        .args(["sh", "-c", &format!("umask 0; : > {page}")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let d = out(&tmp, &squatted);
    let o = run(&[
        "run",
        "nominal-fda",
        "--run",
        &squatted,
        "--quiet",
        "--out",
        d.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&page) && err.contains(&user), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!d.exists(), "nothing is created for a squatted name");

    let _ = std::fs::remove_file(&page);
    let _ = std::fs::remove_dir_all(&other_out);
    let _ = std::fs::remove_dir_all(format!("/dev/shm/swarmrt-{uid}"));
    let _ = std::fs::remove_dir_all(&bin);
}
