//! A control law written in Python (`swarmrt-py --law FILE.py`) runs every mode and
//! tool as a Rust law does: one trajectory in one process and in many, on replay, in a
//! sweep; the paper's law ported to plain Python gives the Rust law's trajectory bit
//! for bit; a law that fails leaves the run with cause `law_error`; a bad law file is
//! refused in one line before any process starts.

use crate::common::*;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Whether the Python tests are to be skipped: on a machine without Python's shared
/// library, `SWARMRT_NO_PYTHON=1 cargo test --release --workspace --exclude swarmrt-py`
/// runs every other test (docs/python.md). CI sets nothing, so there they run.
fn without_python() -> bool {
    let skip = std::env::var_os("SWARMRT_NO_PYTHON").is_some();
    if skip {
        eprintln!("skipped: SWARMRT_NO_PYTHON is set");
    }
    skip
}

/// The `swarmrt-py` binary, which `cargo test --workspace` builds beside `swarmrt`.
fn swarmrt_py() -> PathBuf {
    let exe = swarmrt_exe().with_file_name("swarmrt-py");
    assert!(
        exe.is_file(),
        "no swarmrt-py beside swarmrt at {}: run these tests with `cargo test --release --workspace`",
        exe.display()
    );
    exe
}

fn example(name: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    root.join("examples/python")
        .join(name)
        .display()
        .to_string()
}

fn py(law: &str, args: &[&str]) -> Output {
    Command::new(swarmrt_py())
        .args(["--law", law])
        .args(args)
        .output()
        .expect("cannot start swarmrt-py")
}

fn hash(dir: &Path) -> String {
    summary(dir)["trajectory_sha256"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Runs `swarmrt-py --law LAW run ARGS` under a unique run name into `dir`.
fn run_py(law: &str, args: &[&str], dir: &Path) -> (Output, String) {
    let name = unique("py");
    let dir = dir.to_str().unwrap();
    let o = py(
        law,
        &[
            &["run"][..],
            args,
            &["--run", &name, "--out", dir, "--no-plots"],
        ]
        .concat(),
    );
    (o, name)
}

#[test]
fn a_python_law_gives_one_trajectory_in_simulate_lockstep_fast_and_replay() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = example("consensus.py");
    let base = ["nominal-fda", "--duration", "2"];
    let one = out(&tmp, "simulate");
    let o = py(
        &law,
        &[
            &["simulate"][..],
            &base,
            &["--out", one.to_str().unwrap(), "--no-plots"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let want = hash(&one);
    assert_eq!(summary(&one)["controller"], "consensus-py");
    for mode in ["lockstep", "fast"] {
        let dir = out(&tmp, mode);
        let (o, name) = run_py(&law, &[&base[..], &["--mode", mode]].concat(), &dir);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        assert_eq!(hash(&dir), want, "{mode}: {}", divergence(&dir));
        // Forked from one zygote, adopted by the supervisor, and all gone after.
        let pids = json(&dir.join("pids.json"));
        assert!(pids["zygote"].as_i64().is_some(), "{pids}");
        assert_clean(&dir, &name);
    }
    let o = py(&law, &["replay", out(&tmp, "fast").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("the run's trajectory, bit for bit"),
        "{}",
        stdout(&o)
    );
    assert_eq!(hash(&out(&tmp, "fast-replay")), want);
}

#[test]
fn the_paper_law_in_plain_python_gives_the_rust_laws_trajectory_bit_for_bit() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = example("flocking.py");
    for scenario in ["nominal-fda", "perturbed-fda"] {
        let rust = out(&tmp, &format!("rust-{scenario}"));
        let o = run(&[
            "simulate",
            scenario,
            "--out",
            rust.to_str().unwrap(),
            "--no-plots",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let python = out(&tmp, &format!("py-{scenario}"));
        let o = py(
            &law,
            &[
                "simulate",
                scenario,
                "--out",
                python.to_str().unwrap(),
                "--no-plots",
            ],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(summary(&python)["controller"], "flocking-py");
        assert_eq!(hash(&python), hash(&rust), "{scenario}");
        assert_eq!(
            sha256(&python.join("trajectories.csv")),
            sha256(&rust.join("trajectories.csv")),
            "{scenario}"
        );
    }
}

#[test]
fn a_python_laws_parameter_is_shown_checked_recorded_and_swept() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = example("consensus.py");
    let o = py(&law, &["scenario", "show", "nominal-fda"]);
    assert!(
        stdout(&o).contains("[controller]\ngain = 1.0"),
        "{}",
        stdout(&o)
    );
    let o = py(
        &law,
        &["simulate", "nominal-fda", "--set", "controller.gain=25"],
    );
    assert_eq!(o.status.code(), Some(2));
    let first = stderr(&o).lines().next().unwrap_or_default().to_string();
    assert!(
        first.contains("controller.gain = 25: must be in [0, 20]"),
        "{first}"
    );
    let two = out(&tmp, "two");
    let o = py(
        &law,
        &[
            "simulate",
            "nominal-fda",
            "--duration",
            "1",
            "--set",
            "controller.gain=2",
            "--out",
            two.to_str().unwrap(),
            "--no-plots",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&two)["controller_params"]["gain"], 2.0);
    let spec = tmp.path().join("gain.toml");
    std::fs::write(
        &spec,
        "name = \"gain\"\nbase = \"nominal-fda\"\nseeds = 1\nmetrics = [\"path_length\"]\n\n[set]\nduration = 2.0\n\n[[axis]]\nparam = \"controller.gain\"\nvalues = [0.0, 4.0]\n",
    )
    .unwrap();
    let sweep = out(&tmp, "sweep");
    let o = py(
        &law,
        &[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            sweep.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // One interpreter, one lock: the cells run on one thread unless told.
    assert!(stdout(&o).contains(" on 1 thread\n"), "{}", stdout(&o));
    let cells = std::fs::read_to_string(sweep.join("cells.csv")).unwrap();
    let lengths: Vec<&str> = cells.lines().skip(1).collect();
    assert_eq!(lengths.len(), 2, "{cells}");
    assert_ne!(lengths[0], lengths[1], "the gain reached the law: {cells}");
}

/// A law that raises for agent 3 once t reaches 0.5 s.
const RAISES_LATER: &str = "\
class Later:
    def __init__(self, agent, params):
        self.agent = agent

    def control(self, me, others):
        if self.agent == 3 and me.t >= 0.5:
            raise RuntimeError(f\"agent {me.id} gave up at t = {me.t:.2f}\")
        return (0.0, 0.0, 0.1 * len(others))
";

#[test]
fn a_law_that_raises_leaves_with_law_error_and_its_traceback_and_the_run_goes_on() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = tmp.path().join("later.py");
    std::fs::write(&law, RAISES_LATER).unwrap();
    let law = law.to_str().unwrap();
    let base = ["nominal-fda", "--duration", "1.5"];
    let dir = out(&tmp, "run");
    let (o, name) = run_py(law, &[&base[..], &["--mode", "lockstep"]].concat(), &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    // Once on stderr, with the file and the line.
    let err = stderr(&o);
    assert_eq!(err.matches("Traceback").count(), 1, "{err}");
    assert!(err.contains("later.py\", line 7"), "{err}");
    let events = events(&dir);
    let raised: Vec<_> = events
        .iter()
        .filter(|e| e["event"] == "law_error")
        .collect();
    assert_eq!(raised.len(), 1, "{events:?}");
    assert_eq!(raised[0]["agent"], 3);
    assert_eq!(raised[0]["step"], 25);
    let text = raised[0]["error"].as_str().unwrap();
    assert!(
        text.contains("line 7") && text.ends_with("RuntimeError: agent 3 gave up at t = 0.50"),
        "{text}"
    );
    assert!(
        events
            .iter()
            .any(|e| e["event"] == "death_detected" && e["detected_by"] == "law_error"),
        "{events:?}"
    );
    let s = summary(&dir);
    assert_eq!(s["completed"], true);
    assert_eq!(s["faults"]["law_errors"], 1, "{}", s["faults"]);
    let first = s["faults"]["law_error"].as_str().unwrap_or_default();
    assert!(
        first.starts_with("agent 3 at step 25: RuntimeError: agent 3 gave up at t = 0.50 (")
            && first.ends_with("later.py:7)"),
        "{first}"
    );
    assert!(
        stdout(&o).contains(&format!("  law error     {first}")),
        "{}",
        stdout(&o)
    );
    assert_eq!(s["live_at_end"], 9);
    // The traceback moved into events.jsonl: no file of it is left.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("law-error"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    assert_clean(&dir, &name);
    // The same steps in one process, and on replay.
    let one = out(&tmp, "simulate");
    let o = py(
        law,
        &[
            &["simulate"][..],
            &base,
            &["--out", one.to_str().unwrap(), "--no-plots"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(hash(&one), hash(&dir), "{}", divergence(&dir));
    assert!(events_of(&one).contains("law_error"));
    let o = py(law, &["replay", dir.to_str().unwrap()]);
    assert!(
        stdout(&o).contains("bit for bit"),
        "{}{}",
        stdout(&o),
        stderr(&o)
    );
}

fn events_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("events.jsonl")).unwrap_or_default()
}

#[test]
fn each_bad_law_file_is_refused_in_one_line_with_exit_2_and_nothing_made() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let cases: [(&str, &str, &str); 8] = [
        ("missing", "", "no such file"),
        ("syntax", "class L:\n    def control(self, me, others)\n        return (0, 0, 0)\n", "syntax.py:2: SyntaxError"),
        ("nocontrol", "class L:\n    def step(self, me, others):\n        return (0, 0, 0)\n", "no class with a control(self, me, others) method"),
        ("norange", "class L:\n    params = {\"gain\": {\"default\": 1.0, \"about\": \"a gain\"}}\n    def control(self, me, others):\n        return (0, 0, 0)\n", "norange.py:1: L.params['gain'] has no `min`"),
        ("two", "class A:\n    def control(self, me, others):\n        return (0, 0, 0)\nclass B(A):\n    pass\n", "2 classes have a control method (A, B)"),
        ("raises", "class L:\n    def control(self, me, others):\n        return 1 / 0\n", "raises.py:3: the law's first call (agent 0, at rest beside two others) failed: ZeroDivisionError: division by zero"),
        ("pair", "class L:\n    def control(self, me, others):\n        return (1.0, 2.0)\n", "control returned (1.0, 2.0): expected three floats"),
        ("nan", "class L:\n    def control(self, me, others):\n        return [float('nan'), 0.0, 0.0]\n", "control returned [nan, 0.0, 0.0]: expected three finite floats"),
    ];
    for (name, text, says) in cases {
        let file = tmp.path().join(format!("{name}.py"));
        if !text.is_empty() {
            std::fs::write(&file, text).unwrap();
        }
        let dir = out(&tmp, &format!("out-{name}"));
        let run = unique("badlaw");
        let o = py(
            file.to_str().unwrap(),
            &[
                "run",
                "nominal-fda",
                "--run",
                &run,
                "--out",
                dir.to_str().unwrap(),
            ],
        );
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
        assert!(
            err.starts_with("swarmrt-py: error: ") && err.contains(says),
            "{name}: {err}"
        );
        assert!(!dir.exists(), "{name}: {} was made", dir.display());
        assert!(leftovers(&run).is_empty(), "{name}");
    }
    let o = Command::new(swarmrt_py())
        .args(["run", "nominal-fda"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--law FILE.py is required"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn without_numpy_a_law_is_refused_in_one_line_that_says_how_to_install_it() {
    if without_python() {
        return;
    }
    // A numpy that cannot be imported, ahead of any installed one on the path.
    let tmp = tempdir();
    let shadow = tmp.path().join("shadow/numpy");
    std::fs::create_dir_all(&shadow).unwrap();
    std::fs::write(
        shadow.join("__init__.py"),
        "raise ModuleNotFoundError(\"No module named 'numpy'\")\n",
    )
    .unwrap();
    // A law that does not import numpy itself: swarmrt-py's own arrays need it.
    let law = tmp.path().join("plain.py");
    std::fs::write(
        &law,
        "class L:\n    def control(self, me, others):\n        return (0.0, 0.0, 0.0)\n",
    )
    .unwrap();
    let dir = out(&tmp, "out");
    let o = Command::new(swarmrt_py())
        .args(["--law", law.to_str().unwrap(), "simulate", "nominal-fda"])
        .args(["--out", dir.to_str().unwrap()])
        .env("PYTHONPATH", tmp.path().join("shadow"))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.starts_with("swarmrt-py: error: swarmrt-py needs numpy")
            && err.contains("No module named 'numpy'")
            && err.contains("-m pip install"),
        "{err}"
    );
    assert!(!dir.exists(), "{} was made", dir.display());
}

#[test]
fn a_respawned_python_agent_replays_bit_for_bit() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = example("consensus.py");
    let dir = out(&tmp, "respawn");
    let args = [
        "nominal-fda",
        "--duration",
        "3",
        "--kill",
        "3@1s",
        "--respawn",
        "300ms",
    ];
    let (o, name) = run_py(&law, &args, &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let faults = &summary(&dir)["faults"];
    assert_eq!(faults["respawns"], 1, "{faults}");
    assert_eq!(faults["rejoins"], 1, "{faults}");
    assert_clean(&dir, &name);
    let o = py(&law, &["replay", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("the run's trajectory, bit for bit"),
        "{}",
        stdout(&o)
    );
}

/// A law that checks what it is handed, and raises if anything is off.
const CHECKS_ITS_INPUTS: &str = "\
import numpy as np

class Checks:
    def control(self, me, others):
        ids = others.id.tolist()
        assert ids == sorted(ids) and me.id not in ids, ids
        assert others.p.shape == others.v.shape == others.u.shape == (len(others), 3)
        assert me.p.shape == (3,) and me.dt == 0.02
        assert abs(me.t - me.step * me.dt) < 1e-12, (me.t, me.step)
        if me.step >= 5:
            # Every sample is the one of 5 steps ago (tau = 0.1 s), none missing.
            assert len(others) == 9 and np.allclose(others.age, 0.1), others.age
        return (0.0, 0.0, 0.0)
";

#[test]
fn a_python_law_is_handed_its_state_and_its_neighbours_ages_in_id_order() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = tmp.path().join("checks.py");
    std::fs::write(&law, CHECKS_ITS_INPUTS).unwrap();
    let dir = out(&tmp, "checks");
    let o = py(
        law.to_str().unwrap(),
        &[
            "simulate",
            "nominal-fda",
            "--duration",
            "1",
            "--set",
            "params.tau=0.1",
            "--out",
            dir.to_str().unwrap(),
            "--no-plots",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("law error"), "{}", stderr(&o));
    assert!(
        !events_of(&dir).contains("law_error"),
        "{}",
        events_of(&dir)
    );
}

/// A law that spins 45 ms in the steps 30..33 of agent 2: more than the budget.
const SLOW_AT_TIMES: &str = "\
import time

class Slow:
    def __init__(self, agent, params):
        self.agent = agent

    def control(self, me, others):
        if self.agent == 2 and 30 <= me.step < 33:
            until = time.perf_counter() + 0.045
            while time.perf_counter() < until:
                pass
        return (0.0, 0.0, 0.0)
";

#[test]
fn a_slow_python_law_shows_as_compute_overrun_and_a_python_law_is_a_what_if() {
    if without_python() {
        return;
    }
    let tmp = tempdir();
    let law = tmp.path().join("slow.py");
    std::fs::write(&law, SLOW_AT_TIMES).unwrap();
    let dir = out(&tmp, "slow");
    let (o, name) = run_py(
        law.to_str().unwrap(),
        &["nominal-fda", "--duration", "1.5"],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let misses = std::fs::read_to_string(dir.join("misses.csv")).unwrap();
    let overruns: Vec<&str> = misses
        .lines()
        .filter(|l| l.contains(",compute_overrun,"))
        .collect();
    assert!(
        overruns.iter().any(|l| l.split(',').nth(3) == Some("2")),
        "agent 2's slow steps are compute overruns: {misses}"
    );
    assert_clean(&dir, &name);
    // A run of the paper's law, replayed with the Python law under its timing.
    let flocking = out(&tmp, "flocking");
    let o = run(&[
        "run",
        "nominal-fda",
        "--duration",
        "1",
        "--mode",
        "fast",
        "--run",
        &unique("pyw"),
        "--out",
        flocking.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = py(
        &example("consensus.py"),
        &[
            "replay",
            flocking.to_str().unwrap(),
            "--controller",
            "consensus-py",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let whatif = out(&tmp, "flocking-whatif");
    let s = summary(&whatif);
    assert_eq!(s["controller"], "consensus-py");
    assert_ne!(hash(&whatif), hash(&flocking));
}

#[test]
fn a_python_law_has_the_margin_of_its_rust_twin() {
    if without_python() {
        return;
    }
    let flags = [
        "--set",
        "reading.own_state=delayed",
        "--set",
        "params.r=100",
        "--json",
    ];
    let mut args = vec!["margin", "nominal-fda"];
    args.extend(flags);
    let o = py(&example("consensus.py"), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let python: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let o = Command::new(crate::common::example("consensus"))
        .args(&args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let rust: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(python["controller"], "consensus-py");
    let (a, b) = (
        python["tau_c"].as_f64().unwrap(),
        rust["tau_c"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-6 * b, "python {a}, rust {b}");
}
