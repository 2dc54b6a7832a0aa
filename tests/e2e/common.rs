//! Helpers shared by the end-to-end tests: the binary, unique names, temp dirs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The `swarmrt` binary cargo built for these tests.
pub fn swarmrt() -> Command {
    Command::new(swarmrt_exe())
}

/// Where the `swarmrt` binary is: cargo names it for the tests of its own package; the
/// bridge's tests (bridge/tests, which share this file) find it beside `swarmrt-bridge`,
/// where `cargo test --workspace` builds it.
pub fn swarmrt_exe() -> PathBuf {
    if let Some(exe) = option_env!("CARGO_BIN_EXE_swarmrt") {
        return PathBuf::from(exe);
    }
    let bridge = PathBuf::from(option_env!("CARGO_BIN_EXE_swarmrt-bridge").unwrap_or_default());
    let exe = bridge.with_file_name("swarmrt");
    assert!(
        exe.is_file(),
        "no swarmrt binary beside {}: run these tests with `cargo test --release --workspace`",
        bridge.display()
    );
    exe
}

/// A name no other test (in this or a parallel test process) uses.
/// An example binary (examples/NAME.rs): cargo builds them next to the binaries for
/// `cargo test`.
pub fn example(name: &str) -> PathBuf {
    swarmrt_exe().parent().unwrap().join("examples").join(name)
}

pub fn unique(prefix: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Runs swarmrt with `args`, returning its output.
pub fn run(args: &[&str]) -> Output {
    swarmrt().args(args).output().expect("cannot start swarmrt")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json parses")
}

pub fn sha256(path: &Path) -> String {
    use sha2::Digest;
    let bytes = std::fs::read(path).expect("readable");
    sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A fresh temporary directory, removed when dropped.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

pub fn out(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

// Processes and the files a run leaves.

pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

pub fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// What to print when a run's trajectory is not the one expected: its faults, who was
/// live at the end, and every event but the deadline misses (a rare divergence under
/// load must say what happened, since the run directory goes with the test).
pub fn divergence(dir: &Path) -> String {
    let s = json(&dir.join("summary.json"));
    let events: Vec<String> = events(dir)
        .into_iter()
        .filter(|e| e["event"] != "deadline_miss")
        .map(|e| e.to_string())
        .collect();
    format!(
        "live_at_end {}, faults {}, events:\n{}",
        s["live_at_end"],
        s["faults"],
        events.join("\n")
    )
}

/// CLOCK_MONOTONIC ns, the clock every swarmrt process stamps with.
pub fn monotonic_ns() -> u64 {
    swarmrt_runtime::wire::monotonic_ns()
}

pub fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only probes.
    unsafe { libc::kill(pid, 0) == 0 }
}

pub fn all_pids(dir: &Path) -> Vec<i32> {
    let v = json(&dir.join("pids.json"));
    let mut p = vec![v["clock"].as_i64().unwrap() as i32];
    // Agent id → pid, in id order.
    let agents = v["agents"].as_object().unwrap();
    let mut ids: Vec<(usize, i32)> = agents
        .iter()
        .map(|(k, x)| (k.parse().unwrap(), x.as_i64().unwrap() as i32))
        .collect();
    ids.sort();
    p.extend(ids.into_iter().map(|(_, pid)| pid));
    if let Some(bridges) = v.get("bridges").and_then(|b| b.as_object()) {
        p.extend(bridges.values().map(|x| x.as_i64().unwrap() as i32));
    }
    p.extend(v["zygote"].as_i64().map(|z| z as i32));
    p
}

/// A TCP port on loopback that nobody listens on now.
pub fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

pub fn leftovers(run: &str) -> Vec<String> {
    swarmrt_runtime::transport::leftover_files(run)
        .iter()
        .map(|p| p.display().to_string())
        .collect()
}

/// Waits until the run directory lists its pids (the processes are up).
pub fn wait_for_pids(dir: &Path) -> Vec<i32> {
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        if let Ok(text) = std::fs::read_to_string(dir.join("pids.json")) {
            if serde_json::from_str::<serde_json::Value>(&text).is_ok() {
                return all_pids(dir);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no pids.json in {}", dir.display());
}

pub fn wait_timeout(child: &mut std::process::Child, limit: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > until {
            let _ = child.kill();
            panic!("run hung for more than {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// No process of the run outlived it, no iceoryx2 file of it remains, and its record
/// explains every row it lacks.
pub fn assert_clean(dir: &Path, run: &str) {
    for pid in all_pids(dir) {
        assert!(!alive(pid), "process {pid} outlived the run");
    }
    let left = leftovers(run);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    assert_rows_explained(dir);
}

/// Every row an agent of the roster lacks has its `rows_lost` event, and no agent out
/// of the roster has a row (when the run wrote a summary).
pub fn assert_rows_explained(dir: &Path) {
    if !dir.join("summary.json").exists() {
        return;
    }
    let gaps = swarmrt_record::audit::unexplained_rows(dir, 10).unwrap();
    assert!(gaps.is_empty(), "rows nothing explains: {gaps:?}");
}

/// Starts `swarmrt run ARGS --quiet --no-plots` in the background under a unique run
/// name and run directory; returns the child, the directory and the run name.
pub fn start_run(
    tmp: &tempfile::TempDir,
    prefix: &str,
    args: &[&str],
) -> (std::process::Child, PathBuf, String) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let child = swarmrt()
        .arg("run")
        .args(args)
        .args(run_tail(&name, &dir))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("cannot start swarmrt run");
    (child, dir, name)
}

/// `swarmrt run ARGS --quiet --no-plots` to the end under a unique run name into a
/// fresh directory; returns the output, the directory and the run name.
pub fn run_to_end(
    tmp: &tempfile::TempDir,
    prefix: &str,
    args: &[&str],
) -> (std::process::Output, PathBuf, String) {
    let name = unique(prefix);
    let dir = out(tmp, &name);
    let mut all = vec!["run"];
    all.extend_from_slice(args);
    all.extend(run_tail(&name, &dir));
    (run(&all), dir, name)
}

/// The flags every test run ends with: quiet, no figures, its own run name and directory.
fn run_tail<'a>(name: &'a str, dir: &'a Path) -> [&'a str; 6] {
    let dir = dir.to_str().expect("a UTF-8 run directory");
    ["--quiet", "--no-plots", "--run", name, "--out", dir]
}

/// The `trajectory_sha256` of `swarmrt simulate ARGS` into a fresh directory.
pub fn simulate_hash(tmp: &tempfile::TempDir, args: &[&str]) -> String {
    let dir = out(tmp, &unique("sim"));
    let mut a = vec!["simulate"];
    a.extend_from_slice(args);
    a.extend(["--no-plots", "--out", dir.to_str().unwrap()]);
    let o = run(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    summary(&dir)["trajectory_sha256"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Polls `f` every 20 ms for up to 10 s until it gives a value.
pub fn wait_for<T>(mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let until = Instant::now() + Duration::from_secs(10);
    while Instant::now() < until {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Processes whose command line names run `run`: `… --run RUN …` by hand, `… launched
/// LABEL RUN` as `swarmrt run` starts them.
pub fn processes_of(run: &str) -> Vec<i32> {
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
        if args
            .windows(2)
            .any(|w| w[0] == b"--run" && w[1] == run.as_bytes())
            || (args.contains(&&b"launched"[..]) && args.contains(&run.as_bytes()))
        {
            found.push(pid);
        }
    }
    found
}

/// The latency stages every run on one host records (the network stages need two).
pub const LOCAL_STAGES: [&str; 7] = [
    "wake",
    "compute",
    "send",
    "collect",
    "response",
    "step",
    "tick_jitter",
];

/// The pid of the trace.json track whose name starts with `prefix` (`agent 4 `,
/// `bridges`), among `events`.
pub fn trace_track(events: &[serde_json::Value], prefix: &str) -> serde_json::Value {
    events
        .iter()
        .find(|e| {
            e["name"] == "process_name"
                && e["args"]["name"]
                    .as_str()
                    .is_some_and(|n| n.starts_with(prefix))
        })
        .unwrap_or_else(|| panic!("no track named `{prefix}…`"))["pid"]
        .clone()
}

/// Another local user, as CI can make one: its name, uid and gid.
pub fn other_user() -> Option<(String, String, String)> {
    let user = "swarmrt-other";
    let (uid, gid) = make_user(user)?;
    Some((user.to_string(), uid, gid))
}

/// Makes the system user `user` if it is missing (as root): its uid and gid.
pub fn make_user(user: &str) -> Option<(String, String)> {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        return None;
    }
    let _ = Command::new("useradd")
        .args([
            "--system",
            "--no-create-home",
            "--shell",
            "/usr/sbin/nologin",
            user,
        ])
        .stderr(std::process::Stdio::null())
        .status();
    let id = |flag: &str| {
        let o = Command::new("id").args([flag, user]).output().ok()?;
        o.status
            .success()
            .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    Some((id("-u")?, id("-g")?))
}

/// `program args…` as the user `uid`/`gid` (from [`other_user`]), its output.
pub fn as_user(uid: &str, gid: &str, program: &Path, args: &[&str]) -> Output {
    Command::new("setpriv")
        .args(["--reuid", uid, "--regid", gid, "--clear-groups", "--"])
        .arg(program)
        .args(args)
        .env("HOME", "/tmp")
        .env_remove(swarmrt_runtime::transport::IPC_DIR_VAR)
        .output()
        .unwrap()
}

/// `sh -c script` as the user `uid`/`gid`, with umask 0: it must succeed.
pub fn sh_as_user(uid: &str, gid: &str, script: &str) {
    let o = as_user(
        uid,
        gid,
        Path::new("sh"),
        &["-c", &format!("umask 0; {script}")],
    );
    assert!(o.status.success(), "{script}: {}", stderr(&o));
}

/// `swarmrt run ARGS --quiet --no-plots` under a unique name, stderr piped: for a test
/// that reads what the run says ([`finish`]).
pub fn spawn_run(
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
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    (child, dir, name)
}

/// Waits for a run of [`spawn_run`] (at most `limit`): its exit code and stderr.
pub fn finish(mut child: std::process::Child, limit: Duration) -> (Option<i32>, String) {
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

/// Copies the binary at `from` to `to`, by a `cp` of its own: the copy's write
/// descriptor then lives only in that process, never in this one, where a test running
/// in parallel could fork while it is open and make the copy's exec fail with ETXTBSY.
pub fn copy_exe(from: &std::path::Path, to: &std::path::Path) {
    let ok = std::process::Command::new("cp")
        .arg(from)
        .arg(to)
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "cannot copy {} to {}", from.display(), to.display());
}
