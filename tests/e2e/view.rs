//! The run page in a real browser (headless Chromium, driven by tests/browser/drive.mjs):
//! a run's page draws its N agents where trajectories.csv has them, a click on a miss
//! jumps to its step, a frozen agent is drawn frozen; the live page follows a run to its
//! end; `export --mcap` reads back with the `mcap` Python package; bad input is one line.

use crate::common::*;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The browser driver, or `None` (the test is skipped, and says so) on a machine
/// without Chromium or playwright-core; under CI (`CI` set) a missing browser fails.
fn driver() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser");
    let chromium =
        std::env::var_os("CHROMIUM").map_or(PathBuf::from("/usr/bin/chromium"), PathBuf::from);
    let ready = chromium.is_file() && root.join("node_modules/playwright-core").is_dir();
    if !ready {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI without Chromium or tests/browser/node_modules: .ci/run installs them"
        );
        eprintln!(
            "skipped: no {} or no tests/browser/node_modules (npm ci --prefix tests/browser)",
            chromium.display()
        );
        return None;
    }
    Some(root.join("drive.mjs"))
}

/// Drives the page at `url` through `plan` (drive.mjs's keys); what it saw.
fn drive(script: &Path, plan: serde_json::Value) -> serde_json::Value {
    let o = Command::new("node")
        .arg(script)
        .arg(plan.to_string())
        .output()
        .expect("cannot start node");
    let text = String::from_utf8_lossy(&o.stdout);
    let seen: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "driver said {text:?} ({e}); stderr {}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    assert_eq!(
        seen["errors"],
        serde_json::json!([]),
        "the page logged errors: {seen}"
    );
    assert_eq!(
        seen["outside_requests"], 0,
        "the page asked the network for something"
    );
    seen
}

/// trajectories.csv's positions of step `k`, by agent.
fn positions(dir: &Path, k: u64) -> Vec<(usize, [f64; 3])> {
    let text = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0].parse::<u64>().unwrap() == k)
        .map(|f| {
            let p = |i: usize| f[i].parse::<f64>().unwrap();
            (f[2].parse().unwrap(), [p(3), p(4), p(5)])
        })
        .collect()
}

fn close(a: &serde_json::Value, b: [u8; 3]) -> bool {
    (0..3).all(|i| (a[i].as_i64().unwrap() - b[i] as i64).abs() <= 3)
}

fn colour(v: &serde_json::Value) -> [u8; 3] {
    [0, 1, 2].map(|i| v[i].as_u64().unwrap() as u8)
}

#[test]
fn a_runs_page_draws_its_agents_where_the_run_had_them_and_shows_a_freeze() {
    let tmp = tempdir();
    // Agent 3 frozen from 1 s for 0.6 s; agent 5 killed at 2 s and respawned.
    let (o, dir, name) = run_to_end(
        &tmp,
        "view",
        &[
            "--agents",
            "10",
            "--duration",
            "3",
            "--freeze",
            "3@1s:0.6s",
            "--kill",
            "5@2s",
            "--respawn",
            "0.3s",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let v = run(&["view", dir.to_str().unwrap()]);
    assert!(v.status.success(), "{}", stderr(&v));
    let page = dir.join("view.html");
    assert!(
        stdout(&v).contains(page.to_str().unwrap()),
        "{}",
        stdout(&v)
    );
    let Some(script) = driver() else { return };
    let shot = tmp.path().join("view.png");
    let seen = drive(
        &script,
        serde_json::json!({
            "url": format!("file://{}", page.display()),
            "steps": [30, 140],
            "click_miss": true,
            "watch": { "agent": 3, "step": 60 },
            "screenshot": shot,
        }),
    );
    assert_eq!(seen["agents"], 10);
    assert_eq!(seen["drawn"], 10, "every agent is drawn");
    assert_eq!(seen["steps"], 151);
    assert!(
        seen["lit_pixels"].as_u64().unwrap() > 500,
        "the canvas is blank: {seen}"
    );
    // The slider's positions are trajectories.csv's, to the page's 16-bit quantisation
    // (well under a millimetre here).
    for at in seen["at_steps"].as_array().unwrap() {
        let k = at["step"].as_u64().unwrap();
        for (id, p) in positions(&dir, k) {
            let got = &at["positions"][id];
            for x in 0..3 {
                let d = (got[x].as_f64().unwrap() - p[x]).abs();
                assert!(
                    d < 1e-3,
                    "step {k} agent {id} axis {x}: page {got} csv {p:?}"
                );
            }
        }
    }
    assert_ne!(
        seen["at_steps"][0]["screen0"], seen["at_steps"][1]["screen0"],
        "agent 0 moved on screen"
    );
    let clicked = &seen["clicked_miss"];
    assert_eq!(
        clicked["step_after"], clicked["miss_step"],
        "a click on a miss jumps to it: {clicked}"
    );
    let watched = &seen["watched"];
    assert_eq!(watched["status"], "frozen");
    assert!(
        close(&watched["pixel"], colour(&watched["frozen_colour"])),
        "agent 3 is drawn in the frozen colour during its freeze: {watched}"
    );
    assert!(std::fs::metadata(&shot).unwrap().len() > 10_000);
}

#[test]
fn the_live_page_receives_steps_while_the_run_runs_and_shows_its_last() {
    let tmp = tempdir();
    let name = unique("live");
    let dir = out(&tmp, &name);
    // The browser starts first and waits for the run's server, as a user's browser is
    // open already: a loaded machine's slow browser start cannot miss the run.
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}/");
    let browser = driver().map(|script| {
        let url = url.clone();
        std::thread::spawn(move || {
            drive(&script, serde_json::json!({ "url": url, "live": true, "live_timeout_s": 90, "wait_for_server": true }))
        })
    });
    let mut child = swarmrt()
        .args([
            "run",
            "--agents",
            "8",
            "--duration",
            "12",
            &format!("--live=127.0.0.1:{port}"),
        ])
        .args(["--quiet", "--no-plots", "--run", &name, "--out"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let line = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains("live view"))
        .expect("run --live prints its address");
    assert!(
        line.contains(&url) && line.contains("(this machine only)"),
        "{line}"
    );
    // The rest of its output, so the pipe never fills.
    let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    let status = wait_timeout(&mut child, Duration::from_secs(90));
    assert!(status.success());
    let _ = rest.join();
    assert_clean(&dir, &name);
    assert!(
        dir.join("view.html").is_file(),
        "--live writes the page at the end too"
    );
    let Some(browser) = browser else { return };
    let seen = browser.join().expect("the driver");
    assert_eq!(
        seen["live_ended_then"], false,
        "steps came while the run ran: {seen}"
    );
    assert!(seen["live_steps_seen"].as_u64().unwrap() < 601, "{seen}");
    assert_eq!(
        seen["live_final"]["steps"], 601,
        "every step arrived: {seen}"
    );
    assert_eq!(
        seen["live_final"]["step"], 600,
        "the page shows the last step at the end: {seen}"
    );
    assert_eq!(seen["drawn"], 8);
}

#[test]
fn simulate_and_replay_write_the_page_on_request_and_it_loads() {
    let tmp = tempdir();
    let sim = out(&tmp, "sim");
    let o = run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "2",
        "--no-plots",
        "--view",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(sim.join("view.html").is_file());
    // Lockstep over two hosts, then its what-if replay.
    let (o, dir, name) = run_to_end(
        &tmp,
        "view2",
        &[
            "nominal-fda",
            "--duration",
            "2",
            "--mode",
            "lockstep",
            "--hosts",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let what_if = out(&tmp, "what-if");
    let o = run(&[
        "replay",
        dir.to_str().unwrap(),
        "--set",
        "params.theta=0",
        "--no-plots",
        "--view",
        "--out",
        what_if.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Over two hosts the run's MCAP has every step too.
    let x = run(&["export", dir.to_str().unwrap(), "--mcap"]);
    assert!(x.status.success(), "{}", stderr(&x));
    assert!(stdout(&x).contains("messages"), "{}", stdout(&x));
    // Fast mode with --live: the run is over before a browser could look, and still
    // serves, ends and leaves its page.
    let (o, fast, name) = run_to_end(
        &tmp,
        "fast",
        &["nominal-fda", "--duration", "2", "--mode", "fast", "--live"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&fast, &name);
    assert!(fast.join("view.html").is_file());
    let said = stdout(&o);
    assert!(
        said.contains("live view     http://127.0.0.1:") && said.contains("(this machine only)"),
        "--live alone is loopback and a free port, and says so: {said}"
    );
    let Some(script) = driver() else { return };
    for d in [&sim, &dir, &what_if, &fast] {
        if d == &dir {
            assert!(run(&["view", d.to_str().unwrap()]).status.success());
        }
        let seen = drive(
            &script,
            serde_json::json!({ "url": format!("file://{}/view.html", d.display()), "steps": [50] }),
        );
        assert_eq!(seen["drawn"], 10, "{}: {seen}", d.display());
        assert_eq!(seen["steps"], 101);
    }
}

#[test]
fn export_mcap_writes_every_step_metric_and_event_as_channels() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(
        &tmp,
        "mcap",
        &[
            "--agents",
            "6",
            "--duration",
            "2",
            "--freeze",
            "2@0.5s:0.3s",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let x = run(&["export", dir.to_str().unwrap(), "--mcap"]);
    assert!(x.status.success(), "{}", stderr(&x));
    let file = dir.join("run.mcap");
    assert!(stdout(&x).contains("run.mcap"));
    // A second export is refused, and leaves the first alone.
    let before = sha256(&file);
    let again = run(&["export", dir.to_str().unwrap(), "--mcap"]);
    assert_eq!(again.status.code(), Some(2));
    assert!(
        stderr(&again).contains("exists (use --force"),
        "{}",
        stderr(&again)
    );
    assert_eq!(sha256(&file), before);
    let read = Command::new("python3")
        .args(["-c", READ_BACK])
        .arg(&file)
        .output()
        .expect("python3");
    if !read.status.success() && stderr(&read).contains("No module named 'mcap'") {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI without the mcap package: .ci/run installs it"
        );
        eprintln!("skipped the read-back: no mcap Python package (pip install mcap)");
        return;
    }
    assert!(read.status.success(), "{}", stderr(&read));
    let got: serde_json::Value = serde_json::from_str(stdout(&read).trim()).unwrap();
    let events = events(&dir).len() as u64;
    let misses = std::fs::read_to_string(dir.join("misses.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert_eq!(got["schemas"]["/swarm/agents"], "foxglove.PointCloud");
    assert_eq!(got["schemas"]["/events"], "foxglove.Log");
    assert_eq!(got["counts"]["/swarm/agents"], 101, "{got}");
    assert_eq!(got["counts"]["/swarm/metrics"], 101);
    assert_eq!(got["counts"]["/events"], events);
    assert_eq!(got["counts"]["/misses"], misses);
    assert!(got["counts"]["/latency/step"].as_u64().unwrap() >= 2);
    assert_eq!(got["points"], 6, "one point per agent at step 0");
    assert!(
        (got["x0"].as_f64().unwrap() - positions(&dir, 0)[0].1[0]).abs() < 1e-12,
        "exact f64: {got}"
    );
    assert_eq!(got["metadata"]["agents"], "6");
}

/// Reads an MCAP file back with the `mcap` package: schemas, message counts per topic,
/// the first point cloud's size and first x, the run's metadata.
const READ_BACK: &str = r#"
import json, sys, struct, base64, collections
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    schemas = {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}
    counts = collections.Counter()
    first = None
    for schema, channel, message in r.iter_messages():
        counts[channel.topic] += 1
        if channel.topic == "/swarm/agents" and first is None:
            first = json.loads(message.data)
    f.seek(0)
    meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
data = base64.b64decode(first["data"])
print(json.dumps({"schemas": schemas, "counts": counts,
    "points": len(data) // first["point_stride"], "x0": struct.unpack_from("<d", data, 0)[0],
    "metadata": meta["swarmrt.run"]}))
"#;

#[test]
fn what_is_not_a_run_is_refused_in_one_line_and_nothing_is_half_written() {
    let tmp = tempdir();
    let one_line = |o: &std::process::Output, want: &str| {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
        let e = stderr(o);
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.contains(want), "{e}");
    };
    let empty = out(&tmp, "empty");
    std::fs::create_dir(&empty).unwrap();
    one_line(
        &run(&["view", empty.to_str().unwrap()]),
        "not a run directory",
    );
    one_line(
        &run(&["export", empty.to_str().unwrap(), "--mcap"]),
        "not a run directory",
    );
    let sim = out(&tmp, "sim");
    assert!(run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "1",
        "--no-plots",
        "--out",
        sim.to_str().unwrap()
    ])
    .status
    .success());
    // A truncated trajectories.csv: cut inside its last row.
    let csv = sim.join("trajectories.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, &text[..text.len() - 30]).unwrap();
    one_line(&run(&["view", sim.to_str().unwrap()]), "trajectories.csv");
    assert!(!sim.join("view.html").exists(), "nothing half-written");
    std::fs::remove_file(&csv).unwrap();
    one_line(
        &run(&["view", sim.to_str().unwrap()]),
        "has no trajectories",
    );
    one_line(
        &run(&["export", sim.to_str().unwrap(), "--mcap"]),
        "has no trajectories",
    );
    assert!(!sim.join("run.mcap").exists());
    let leftovers: Vec<_> = std::fs::read_dir(&sim)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // A busy --live port: refused before any process or file of the run exists.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = busy.local_addr().unwrap().port();
    let dir = out(&tmp, "busy");
    let o = run(&[
        "run",
        "--agents",
        "4",
        "--duration",
        "1",
        &format!("--live=127.0.0.1:{port}"),
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    one_line(&o, "the port is in use");
    assert!(
        !dir.exists(),
        "no run directory for a run that never started"
    );
}
