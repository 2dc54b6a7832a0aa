//! What a hostile user or a hostile value cannot do to a run: write through the run's
//! directory, hang it, or make it report success when it failed. (The hosts' key is
//! tested with the bridges, bridge/tests/hosts.rs.)

use std::time::{Duration, Instant};

use crate::common::*;

/// An --out that another user made (`mkdir -m 777`), or that anyone may write to, or a
/// symlink of theirs on the way, or a directory below one of theirs: refused in one
/// line before anything starts, and nothing is written there.
#[test]
fn an_out_directory_another_user_could_change_is_refused() {
    let Some((user, uid, gid)) = other_user() else {
        eprintln!("skipped: making another user needs root");
        return;
    };
    let tag = unique("shared-out");
    let theirs = format!("/tmp/{tag}-theirs");
    let link = format!("/tmp/{tag}-link");
    sh_as_user(
        &uid,
        &gid,
        &format!("mkdir -m 777 {theirs} && ln -s {theirs} {link}"),
    );
    let tmp = tempdir();
    let mine = tmp.path().join("open");
    std::fs::create_dir(&mine).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&mine, std::fs::Permissions::from_mode(0o777)).unwrap();
    let below = format!("{theirs}/run");
    for (out, says) in [
        (theirs.as_str(), format!("belongs to {user}")),
        (link.as_str(), format!("a symlink of {user}")),
        (
            mine.to_str().unwrap(),
            "other users may write to it (mode 777)".to_string(),
        ),
        (below.as_str(), format!("belongs to {user}")),
    ] {
        for cmd in [
            vec![
                "run",
                "nominal-fda",
                "--duration",
                "1",
                "--quiet",
                "--out",
                out,
            ],
            vec!["simulate", "nominal-fda", "--duration", "1", "--out", out],
        ] {
            let o = run(&cmd);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
            assert!(err.contains(&says), "{cmd:?}: {err}");
            assert_eq!(err.lines().count(), 1, "{cmd:?}: {err}");
            assert!(stdout(&o).is_empty(), "{cmd:?}: nothing before the line");
        }
    }
    assert_eq!(
        std::fs::read_dir(&theirs).unwrap().count(),
        0,
        "nothing written there"
    );
    assert_eq!(std::fs::read_dir(&mine).unwrap().count(), 0);
    // replay, compare and sweep --out refuse the same directory.
    let (o, dir, _) = run_to_end(
        &tmp,
        "source",
        &["nominal-fda", "--duration", "1", "--mode", "fast"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let spec = tmp.path().join("spec.toml");
    std::fs::write(
        &spec,
        "name = \"t\"\nbase = \"nominal-fda\"\nseeds = 1\nmetrics = [\"path_length\"]\nset = { duration = 1.0 }\n\n[[axis]]\nparam = \"params.theta\"\nvalues = [0.0, 0.6]\n",
    )
    .unwrap();
    let d = dir.to_str().unwrap();
    for cmd in [
        vec!["replay", d, "--out", theirs.as_str()],
        vec!["compare", d, d, "--out", theirs.as_str()],
        vec!["sweep", spec.to_str().unwrap(), "--out", theirs.as_str()],
        vec!["replay", d, "--out", theirs.as_str(), "--force"],
    ] {
        let o = run(&cmd);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(
            err.contains(&format!("belongs to {user}")),
            "{cmd:?}: {err}"
        );
    }
    assert_eq!(std::fs::read_dir(&theirs).unwrap().count(), 0);
    let _ = std::fs::remove_file(&link);
    let _ = std::fs::remove_dir_all(&theirs);
}

/// A time no run reaches, or a timeout that would overflow: one line, exit 2, at once,
/// and nothing is left (the run once spun for ever at 100 % CPU on `1e18`).
#[test]
fn times_out_of_range_are_refused_in_one_line() {
    let tmp = tempdir();
    for (flags, says) in [
        (
            vec!["--kill-clock-at", "1e18"],
            "--kill-clock-at = 1000000000000000000: must be in [0, 2) s",
        ),
        (
            vec!["--kill-clock-at", "100"],
            "--kill-clock-at = 100: must be in [0, 2) s",
        ),
        (
            vec!["--respawn", "1e20s"],
            "--respawn = 100000000000000000000: must be in [0, 2] s",
        ),
        (
            vec!["--startup-timeout", "1e20"],
            "expected a time in (0, 3600] s",
        ),
        (
            vec!["--stall-timeout", "1e20"],
            "expected a time in (0, 3600] s",
        ),
        (
            vec!["--stall-timeout", "0"],
            "expected a time in (0, 3600] s",
        ),
    ] {
        let d = out(&tmp, &unique("range"));
        let mut args = vec![
            "run",
            "nominal-fda",
            "--duration",
            "2",
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ];
        args.extend(&flags);
        let started = Instant::now();
        let o = run(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {err}");
        assert!(err.contains(says), "{flags:?}: {err}");
        assert!(started.elapsed() < Duration::from_secs(5), "{flags:?}");
        assert!(!d.exists(), "{flags:?}: nothing made");
    }
}

/// A clock stopped for good (SIGSTOP) used to hang its run: the supervisor's watchdog
/// names it and fails the run, and nothing of it is left.
#[test]
fn a_clock_stopped_for_good_fails_the_run_by_name() {
    let tmp = tempdir();
    let (child, dir, name) = spawn_run(&tmp, "stopped", &["nominal-fda", "--duration", "4"]);
    let pids = wait_for(|| {
        let text = std::fs::read_to_string(dir.join("pids.json")).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v["clock"].as_i64().filter(|p| *p > 0)
    })
    .expect("the clock's pid");
    std::thread::sleep(Duration::from_millis(500));
    let stopped_at = Instant::now();
    // SAFETY: SIGSTOP to the clock of the run this test started.
    unsafe { libc::kill(pids as i32, libc::SIGSTOP) };
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "the clock (pid {pids}) was stopped (SIGSTOP) and made no progress"
        )),
        "{err}"
    );
    assert!(
        stopped_at.elapsed() < Duration::from_secs(10),
        "{:?}",
        stopped_at.elapsed()
    );
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    assert!(
        s["fault"].as_str().unwrap().contains("stopped (SIGSTOP)"),
        "{s}"
    );
    assert_clean(&dir, &name);
}

/// A run directory removed during the run: the run says so and fails; the agent that is
/// respawned into it dies at every start (its scenario file is gone), and after three
/// quick deaths the run stops instead of respawning it for ever.
#[test]
fn a_vanished_run_directory_and_a_respawn_that_cannot_succeed_fail_the_run() {
    let tmp = tempdir();
    let (child, dir, name) = spawn_run(
        &tmp,
        "vanish",
        &[
            "nominal-fda",
            "--duration",
            "8",
            "--respawn",
            "0.2s",
            "--kill",
            "1@3s",
        ],
    );
    wait_for_pids(&dir);
    std::thread::sleep(Duration::from_millis(500));
    std::fs::remove_dir_all(&dir).unwrap();
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("agent 1 died 3 times in a row within 2s of its start"),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "the run directory {} was removed during the run",
            dir.display()
        )),
        "{err}"
    );
    assert_eq!(err.matches("runs again as pid").count(), 3, "{err}");
    assert!(leftovers(&name).is_empty(), "{:?}", leftovers(&name));
    assert!(processes_of(&name).is_empty());
}

/// `--respawn 0s`: agents that end with the run are not started again (each used to "run
/// again" at the end, adding 2 s).
#[test]
fn agents_that_end_with_the_run_are_not_respawned() {
    let tmp = tempdir();
    let started = Instant::now();
    let (child, dir, name) = spawn_run(
        &tmp,
        "respawn0",
        &[
            "nominal-fda",
            "--duration",
            "1",
            "--mode",
            "fast",
            "--respawn",
            "0s",
        ],
    );
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains("runs again"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(6),
        "{:?}",
        started.elapsed()
    );
    assert_clean(&dir, &name);
}

/// A journal.txt (or summary.json) that is a symlink to /dev/zero, or a FIFO, in a run
/// directory someone else made: refused at once in one line, not read for ever.
#[test]
fn run_files_that_are_not_regular_files_are_refused_at_once() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(
        &tmp,
        "files",
        &["nominal-fda", "--duration", "1", "--mode", "fast"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let copy = |name: &str| {
        let d = out(&tmp, name);
        std::fs::create_dir(&d).unwrap();
        for f in [
            "scenario.toml",
            "journal.txt",
            "summary.json",
            "trajectories.csv",
            "metrics.csv",
        ] {
            std::fs::copy(dir.join(f), d.join(f)).unwrap();
        }
        d
    };
    let zero = copy("zero");
    std::fs::remove_file(zero.join("journal.txt")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", zero.join("journal.txt")).unwrap();
    let fifo = copy("fifo");
    std::fs::remove_file(fifo.join("journal.txt")).unwrap();
    let c = std::ffi::CString::new(fifo.join("journal.txt").to_str().unwrap()).unwrap();
    // SAFETY: a valid C string.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let summary_zero = copy("summary-zero");
    std::fs::remove_file(summary_zero.join("summary.json")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", summary_zero.join("summary.json")).unwrap();
    for (cmd, says) in [
        (
            vec!["replay", zero.to_str().unwrap()],
            "journal.txt: a symlink",
        ),
        (
            vec!["replay", fifo.to_str().unwrap()],
            "journal.txt: not a regular file",
        ),
        (
            vec![
                "compare",
                dir.to_str().unwrap(),
                summary_zero.to_str().unwrap(),
            ],
            "summary.json: a symlink",
        ),
    ] {
        let started = Instant::now();
        let mut c = swarmrt();
        c.args(&cmd).args(["--out"]).arg(out(&tmp, &unique("o")));
        let o = c.output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(err.contains(says), "{cmd:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{cmd:?}: {err}");
        assert!(started.elapsed() < Duration::from_secs(5), "{cmd:?}");
    }
}

/// The smaller ones: `replay --force` into its own earlier output, a what-if with the
/// paper's law of a run of another law, an --out in /dev/shm named like a run's file
/// (the run's own clean-up and `clean` once removed it), and `clean`'s report.
#[test]
fn force_other_laws_and_an_out_in_dev_shm_work_as_documented() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(
        &tmp,
        "small",
        &["nominal-fda", "--duration", "1", "--mode", "fast"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let d = dir.to_str().unwrap();
    let again = out(&tmp, "again");
    let a = again.to_str().unwrap();
    assert!(run(&["replay", d, "--out", a]).status.success());
    let o = run(&["replay", d, "--out", a, "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&again)["replay"]["matches"], true);
    // A consensus run replayed with the paper's law (each law's parameters are its own).
    let consensus = swarmrt_exe().with_file_name("examples").join("consensus");
    if consensus.is_file() {
        let c = out(&tmp, "consensus");
        let o = std::process::Command::new(&consensus)
            .args([
                "run",
                "nominal-fda",
                "--duration",
                "1",
                "--mode",
                "fast",
                "--quiet",
                "--no-plots",
                "--out",
            ])
            .arg(&c)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let w = out(&tmp, "what-if");
        let o = std::process::Command::new(&consensus)
            .args([
                "replay",
                c.to_str().unwrap(),
                "--controller",
                "flocking",
                "--out",
            ])
            .arg(&w)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(summary(&w)["controller"], "flocking");
    }
    // --out /dev/shm/iox2_swarmrt_<run>.x: kept by the run's clean-up and by `clean`.
    let name = unique("shmout");
    let shm_out = format!("/dev/shm/iox2_swarmrt_{name}.x");
    let o = run(&[
        "run",
        "nominal-fda",
        "--duration",
        "1",
        "--mode",
        "fast",
        "--quiet",
        "--no-plots",
        "--run",
        &name,
        "--out",
        &shm_out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::path::Path::new(&shm_out)
        .join("summary.json")
        .is_file());
    let o = run(&["clean"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::path::Path::new(&shm_out)
            .join("summary.json")
            .is_file(),
        "clean removed a run directory"
    );
    let _ = std::fs::remove_dir_all(&shm_out);
}

/// Another user made `/dev/shm/swarmrt-<uid>` before its user did (anyone can, for
/// every uid): that user's runs still run, in a private root of their own, say so, and
/// leave nothing. A root path iceoryx2 could not hold is refused in one line.
#[test]
fn a_squatted_ipc_root_is_side_stepped_and_a_long_one_refused() {
    let Some((_attacker, ..)) = other_user() else {
        eprintln!("skipped: making another user needs root");
        return;
    };
    // A victim of its own, so that no other test's user is disturbed.
    let Some((uid, gid)) = make_user("swarmrt-victim") else {
        return;
    };
    let squat = format!("/dev/shm/swarmrt-{uid}");
    let _ = std::fs::remove_dir_all(&squat);
    // Root squats it here (another user would do the same with `mkdir`).
    std::fs::create_dir(&squat).unwrap();
    let bin = std::path::PathBuf::from(format!("/tmp/swarmrt-victim-bin-{}", std::process::id()));
    std::fs::create_dir_all(&bin).unwrap();
    let exe = bin.join("swarmrt");
    copy_exe(&swarmrt_exe(), &exe);
    let victim_out = format!("/tmp/swarmrt-victim-run-{}", std::process::id());
    let o = as_user(
        &uid,
        &gid,
        &exe,
        &[
            "run",
            "nominal-fda",
            "--duration",
            "1",
            "--quiet",
            "--no-plots",
            "--out",
            &victim_out,
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("{squat} belongs to root")), "{err}");
    assert!(err.contains("this run uses /dev/shm/swarmrt-"), "{err}");
    let fallbacks: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("swarmrt-{uid}-"))
        })
        .collect();
    assert!(
        fallbacks.is_empty(),
        "the private root was left: {:?}",
        fallbacks.len()
    );
    let _ = std::fs::remove_dir_all(&squat);
    let _ = std::fs::remove_dir_all(&victim_out);
    let _ = std::fs::remove_dir_all(&bin);
    // A root longer than iceoryx2's paths allow.
    let long = format!("/tmp/{}", "r".repeat(80));
    let o = swarmrt()
        .args(["run", "nominal-fda", "--duration", "1", "--quiet"])
        .env(swarmrt_runtime::transport::IPC_DIR_VAR, &long)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("must be at most 64"), "{}", stderr(&o));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
}

/// A /dev/shm too small for the run (another user filled it): the agents that die of
/// SIGBUS say why. In a private mount namespace with a 300 KiB /dev/shm.
#[test]
fn a_full_dev_shm_is_named_as_the_cause() {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: a private /dev/shm needs root");
        return;
    }
    let tmp = tempdir();
    let dir = out(&tmp, "full");
    let script = format!(
        "mount -t tmpfs -o size=300k tmpfs /dev/shm && exec {} run nominal-fda --duration 1 --quiet --no-plots --out {}",
        swarmrt_exe().display(),
        dir.display()
    );
    let o = std::process::Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .output()
        .unwrap();
    let err = stderr(&o);
    // An agent, or the clock, whichever touched a page first, says why.
    assert!(
        err.contains("exited with 135 (SIGBUS: a page of the run's shared memory")
            || err.contains("the clock died (exit 135)"),
        "{err}"
    );
    assert!(err.contains("as when /dev/shm is full"), "{err}");
}

/// A hand-started agent of another swarm size than its run's: one line in the run's
/// terms, exit 2 (iceoryx2's own `DoesNotSupportRequestedAmountOfNodes` before).
#[test]
fn an_agent_of_another_swarm_size_says_so_in_one_line() {
    let tmp = tempdir();
    let (child, dir, name) = spawn_run(&tmp, "size", &["nominal-fda", "--duration", "3"]);
    wait_for_pids(&dir);
    let o = run(&[
        "agent",
        "nominal-fda",
        "--agents",
        "12",
        "--run",
        &name,
        "--id",
        "3",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("made for another swarm"), "{err}");
    assert!(!err.contains("iceoryx2:"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let (code, err) = finish(child, Duration::from_secs(30));
    assert_eq!(code, Some(0), "{err}");
    assert_clean(&dir, &name);
}
