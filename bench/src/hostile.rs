//! The hostile soak: `swarmrt run`s against what another user or a network peer would
//! try, one per trial in turn: an --out that others may write to, where symlinks to a
//! victim's files are planted while the run goes, where it writes late; a run directory removed or
//! renamed at a random time; a host that joins with the wrong host key. It counts
//! files written outside the run directory, foreign hosts accepted, hangs, wrong exit
//! codes and stale iceoryx2 files.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Result;
use rand::Rng;
use swarmrt_agents::SeedStream;
use swarmrt_runtime::transport;

#[derive(Default)]
struct Tally {
    trials: usize,
    written_outside: usize,
    foreign_accepted: usize,
    hangs: usize,
    wrong_exit: usize,
    stale: usize,
    by_case: std::collections::BTreeMap<&'static str, usize>,
}

/// Waits for `child`, at most `limit`: its exit code (128 + signal), or `None` after
/// killing it.
fn exit_within(child: &mut Child, limit: Duration) -> Result<Option<i32>> {
    let code = crate::chaos::exit_within(child, limit)?;
    if code.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    Ok(code)
}

fn run_cmd(exe: &Path, run: &str, dir: &Path, flags: &[&str]) -> Command {
    let mut cmd = Command::new(exe);
    cmd.args(["run", "nominal-fda", "--quiet", "--no-plots"])
        .args(flags)
        .args(["--run", run, "--out"])
        .arg(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    cmd
}

/// A victim's file and directory that nothing of the run may touch; their state now.
struct Victim {
    file: PathBuf,
    dir: PathBuf,
}

impl Victim {
    fn new(work: &Path, trial: usize) -> Result<Self> {
        let file = work.join(format!("victim-{trial}.rc"));
        let dir = work.join(format!("victim-{trial}.ssh"));
        std::fs::write(&file, "keep me\n")?;
        std::fs::create_dir_all(&dir)?;
        Ok(Victim { file, dir })
    }

    fn touched(&self) -> bool {
        std::fs::read_to_string(&self.file).ok().as_deref() != Some("keep me\n")
            || std::fs::read_dir(&self.dir).map_or(true, |d| d.count() > 0)
    }
}

/// One trial; counts in `t` what went wrong.
fn trial(exe: &Path, work: &Path, trial: usize, t: &mut Tally) -> Result<()> {
    let mut g = SeedStream::for_agent(trial as u64, 4343);
    let rng = g.rng();
    let run = format!("hostile-{trial}-{}", std::process::id());
    let victim = Victim::new(work, trial)?;
    let case = ["symlinked out", "vanishing out", "unauthenticated host"][trial % 3];
    *t.by_case.entry(case).or_default() += 1;
    t.trials += 1;
    let what = format!("trial {trial} ({case})");
    let dir = work.join(&run);
    let expected;
    let code = match case {
        "symlinked out" => {
            // The attacker's shared --out (`mkdir -m 777`), empty at the start; the
            // attacker plants symlinks to the victim's files where the run writes late,
            // over and over while the run goes.
            std::fs::create_dir_all(&dir)?;
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777))?;
            expected = 2;
            let mut child = run_cmd(exe, &run, &dir, &["--duration", "1", "--trace"]).spawn()?;
            let until = Instant::now() + Duration::from_secs(3);
            while Instant::now() < until && child.try_wait()?.is_none() {
                for (name, to) in [
                    (".summary.json.tmp", &victim.file),
                    ("summary.json", &victim.file),
                    (".pids.json.new", &victim.file),
                    ("trace.json", &victim.file),
                    ("latency", &victim.dir),
                ] {
                    let _ = std::os::unix::fs::symlink(to, dir.join(name));
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            exit_within(&mut child, Duration::from_secs(20))?
        }
        "vanishing out" => {
            expected = 1;
            let mut child = run_cmd(exe, &run, &dir, &["--duration", "3"]).spawn()?;
            let wait = Duration::from_secs_f64(rng.random_range(0.5..2.5));
            let until = Instant::now() + Duration::from_secs(20);
            while !dir.join("pids.json").exists() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(wait);
            if rng.random_bool(0.5) {
                let _ = std::fs::remove_dir_all(&dir);
            } else {
                let _ = std::fs::rename(&dir, work.join(format!("{run}.moved")));
                let _ = std::fs::remove_dir_all(work.join(format!("{run}.moved")));
            }
            exit_within(&mut child, Duration::from_secs(30))?
        }
        _ => {
            expected = 1;
            let port = std::net::TcpListener::bind("127.0.0.1:0")?
                .local_addr()?
                .port();
            let listen = format!("tcp/127.0.0.1:{port}");
            let mut child = run_cmd(
                exe,
                &run,
                &dir,
                &[
                    "--duration",
                    "1",
                    "--remote",
                    "8..10",
                    "--listen",
                    &listen,
                    "--startup-timeout",
                    "3",
                ],
            )
            .spawn()?;
            // The intruder: the run's name, another key.
            let key = work.join(format!("wrong-key-{trial}"));
            let bytes: Vec<u8> = (0..32).map(|_| rng.random()).collect();
            let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
            std::fs::write(&key, hex)?;
            std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600))?;
            std::thread::sleep(Duration::from_millis(300));
            let host = [
                "nominal-fda",
                "--duration",
                "1",
                "--run",
                &run,
                "--host",
                "1",
            ];
            let spawn = |what: &str, extra: &[&str]| {
                Command::new(exe)
                    .arg(what)
                    .args(host)
                    .args(extra)
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
            };
            let key = key.to_str().unwrap_or_default().to_string();
            let mut bridge = spawn(
                "bridge",
                &["--ids", "8..10", "--connect", &listen, "--key-file", &key],
            )?;
            let mut agents = spawn("agent", &["--ids", "8..10"])?;
            let code = exit_within(&mut child, Duration::from_secs(30))?;
            // The start-up barrier waits for agents 8 and 9: a run that stepped at all
            // took the intruder's.
            let summary = swarmrt_record::read_summary(&dir).ok();
            let stepped = summary
                .as_ref()
                .is_some_and(|s| s.completed || s.last_step.is_some());
            if stepped {
                eprintln!(
                    "{what}: a foreign host was accepted (the run stepped; fault {:?})",
                    summary.and_then(|s| s.fault)
                );
                t.foreign_accepted += 1;
            }
            for p in [&bridge, &agents] {
                // SAFETY: SIGTERM to a process this trial started.
                unsafe { libc::kill(p.id() as i32, libc::SIGTERM) };
            }
            for p in [&mut bridge, &mut agents] {
                if exit_within(p, Duration::from_secs(15))?.is_none() {
                    eprintln!("{what}: the intruder's own process hung");
                    t.hangs += 1;
                }
            }
            code
        }
    };
    match code {
        None => {
            eprintln!("{what}: HANG");
            t.hangs += 1;
        }
        Some(c) if c != expected => {
            eprintln!("{what}: exit {c}, expected {expected}");
            t.wrong_exit += 1;
        }
        Some(_) => {}
    }
    if victim.touched() {
        eprintln!("{what}: a file outside the run directory was written");
        t.written_outside += 1;
    }
    let settle = Instant::now() + Duration::from_secs(2);
    while Instant::now() < settle && !transport::leftover_files(&run).is_empty() {
        std::thread::sleep(Duration::from_millis(20));
    }
    if !transport::leftover_files(&run).is_empty() {
        eprintln!("{what}: stale iceoryx2 files");
        t.stale += 1;
        let _ = transport::finish_run(&run, Duration::ZERO);
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Runs the hostile soak with the `swarmrt` binary beside this one; writes the report.
pub fn hostile(trials: usize, out: &Path) -> Result<String> {
    let exe = crate::swarmrt_beside()?;
    // Its own directory, only this user's: the trials make theirs 0777 inside it.
    let work = std::env::temp_dir().join(format!("swarmrt-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    std::fs::set_permissions(&work, std::fs::Permissions::from_mode(0o700))?;
    let mut t = Tally::default();
    for i in 0..trials {
        trial(&exe, &work, i, &mut t)?;
        if i % 10 == 9 {
            eprintln!(
                "{} trials: {} written outside, {} foreign accepted, {} hangs",
                t.trials, t.written_outside, t.foreign_accepted, t.hangs
            );
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    let cases: Vec<String> = t.by_case.iter().map(|(c, n)| format!("{n} {c}")).collect();
    let report = format!(
        "Measured {}: {} runs (nominal-fda, 10 agents), one hostile case each in turn ({}): an empty --out of mode 0777 where symlinks to a victim's file and directory are planted every 2 ms while the run goes, at summary.json and its temporary, pids.json's temporary, trace.json and latency/ (expected: refused, exit 2); the run directory removed or renamed 0.5–2.5 s into a 3 s run (expected: exit 1); a host that joins `--remote 8..10` with the run's name and a wrong host key (expected: refused, the run fails at its 3 s start-up timeout, exit 1).\n\n\
         | trials | files written outside the run directory | foreign hosts accepted | hangs | wrong exit codes | stale iceoryx2 files |\n\
         | --- | --- | --- | --- | --- | --- |\n\
         | {} | {} | {} | {} | {} | {} |\n",
        crate::today(),
        t.trials,
        cases.join(", "),
        t.trials,
        t.written_outside,
        t.foreign_accepted,
        t.hangs,
        t.wrong_exit,
        t.stale
    );
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(out, &report)?;
    Ok(report)
}
