//! What a hostile user or a hostile value cannot do to a run: write through the run's
//! directory, hang it, or make it report success when it failed. (The hosts' key is
//! tested with the bridges, bridge/tests/hosts.rs.)

use std::process::Stdio;
use std::time::{Duration, Instant};

use crate::common::*;

/// `swarmrt run ARGS` under a unique name with stderr piped.
fn spawn_run(
    tmp: &tempfile::TempDir,
    prefix: &str,
    args: &[&str],
) -> (std::process::Child, std::path::PathBuf, String) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let child = swarmrt()
        .arg("run")
        .args(args)
        .args(["--quiet", "--no-plots", "--run", &name, "--out"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    (child, dir, name)
}

fn finish(mut child: std::process::Child, limit: Duration) -> (Option<i32>, String) {
    let status = wait_timeout(&mut child, limit);
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status.code(), err)
}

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

/// Another user cannot write the run's node counter (iceoryx2 makes it 0666; the run
/// makes it 0600), and a file of theirs named like the run that appears after the
/// start does not stop a bridge's successor.
#[test]
fn the_node_counter_is_private_and_a_stray_file_does_not_stop_a_successor() {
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
