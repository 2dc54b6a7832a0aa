//! A user's own controller with per-agent state, plugged in through the library
//! (examples/custom_controller.rs), runs every command the way `swarmrt` does: the
//! same trajectory in one process and in many, the same files and figures.

use crate::common::*;

use std::path::PathBuf;
use std::process::Command;

fn run_named(name: &str, args: &[&str]) -> std::process::Output {
    let exe = example(name);
    assert!(exe.is_file(), "example not built at {}", exe.display());
    Command::new(&exe).args(args).output().unwrap()
}

fn run_example(args: &[&str]) -> std::process::Output {
    run_named("custom_controller", args)
}

#[test]
fn a_stateful_custom_controller_runs_alike_in_every_mode() {
    let tmp = tempdir();
    let dir = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    let base = ["perturbed-fda", "--duration", "2"];
    let o = run_example(&[&["simulate"][..], &base, &["--out", &dir("one")]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let one = summary(&out(&tmp, "one"));
    assert_eq!(one["controller"], "smooth-cohesion");
    for mode in ["lockstep", "fast", "realtime"] {
        let name = unique("custom");
        let out_dir = dir(mode);
        let args = [
            &["run"][..],
            &base,
            &["--mode", mode, "--run", &name, "--out", &out_dir],
        ]
        .concat();
        let o = run_example(&args);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        let text = stdout(&o);
        // The same summary, latency table and figures as `swarmrt run`.
        assert!(text.contains("controller smooth-cohesion"), "{text}");
        assert!(
            text.contains("latency (µs)") && text.contains("figures"),
            "{text}"
        );
        let d = out(&tmp, mode);
        for f in [
            "trajectories.svg",
            "metrics.svg",
            "latency.svg",
            "latency/step.hgrm",
            "events.jsonl",
        ] {
            assert!(d.join(f).is_file(), "{mode}: no {f}");
        }
        let s = summary(&d);
        assert_eq!(s["controller"], "smooth-cohesion");
        if s["latency"]["deadline_misses"] == 0 {
            // Lockstep and fast always; realtime when no state was late.
            assert_eq!(s["trajectory_sha256"], one["trajectory_sha256"], "{mode}");
        }
        assert!(leftovers(&name).is_empty());
    }
    // The filter's state is per agent and matters: not the built-in law, and not what
    // one shared filter would give (tested in swarmrt-runtime's engine tests).
    let builtin = simulate_hash(&tmp, &base);
    assert_ne!(one["trajectory_sha256"], builtin.as_str());
    // `paper` is the paper's law only: a clear refusal.
    let o = run_example(&["paper", "--seeds", "1", "--out", &dir("paper")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("this binary's controller is `smooth-cohesion`"),
        "{}",
        stderr(&o)
    );
}

/// `consensus ARGS`: the example law with a parameter of its own (examples/consensus.rs).
fn consensus(args: &[&str]) -> std::process::Output {
    run_named("consensus", args)
}

/// nominal-fda for 2 s as the consensus law sees it, with `[controller]` gain = `gain`
/// and agent 3's own gain 0, written to `dir/NAME.toml`.
fn consensus_scenario(tmp: &tempfile::TempDir, name: &str, gain: f64) -> String {
    let o = consensus(&["scenario", "show", "nominal-fda"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o)
        .replace("duration = 25.0", "duration = 2.0")
        .replace("gain = 1.0", &format!("gain = {gain:?}"))
        + "\n[[agent]]\nid = 3\ncontroller = { gain = 0.0 }\n";
    let path = out(tmp, &format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn a_law_with_its_own_parameter_gets_it_in_every_mode_and_records_it() {
    let tmp = tempdir();
    let file = consensus_scenario(&tmp, "gain2", 2.0);
    let dir = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    let o = consensus(&["simulate", &file, "--no-plots", "--out", &dir("sim")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sim = summary(&out(&tmp, "sim"));
    assert_eq!(sim["controller"], "consensus");
    assert_eq!(sim["controller_params"]["gain"], 2.0);
    for mode in ["lockstep", "fast"] {
        let name = unique("gain");
        let o = consensus(&[
            "run",
            &file,
            "--mode",
            mode,
            "--quiet",
            "--no-plots",
            "--run",
            &name,
            "--out",
            &dir(mode),
        ]);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        let s = summary(&out(&tmp, mode));
        assert_eq!(
            s["trajectory_sha256"], sim["trajectory_sha256"],
            "{mode}: every agent process got its gain (agent 3 its own)"
        );
        assert_clean(&out(&tmp, mode), &name);
    }
    // The gain matters, and compare says which runs differ in it.
    let other = consensus_scenario(&tmp, "gain1", 1.0);
    let o = consensus(&["simulate", &other, "--no-plots", "--out", &dir("sim1")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(
        summary(&out(&tmp, "sim1"))["trajectory_sha256"],
        sim["trajectory_sha256"]
    );
    let o = consensus(&["compare", &dir("sim"), &dir("sim1"), "--out", &dir("cmp")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("controller.gain = 1 (reference 2)"),
        "{}",
        stdout(&o)
    );
}

#[test]
fn a_sweep_varies_the_laws_parameter_and_refuses_one_it_ignores() {
    let tmp = tempdir();
    let spec = |axis: &str| {
        let path = out(&tmp, &format!("{}.toml", unique("sweep")));
        std::fs::write(
            &path,
            format!(
                "name = \"g\"\nbase = \"nominal-fda\"\nseeds = 1\nmetrics = [\"path_length\"]\n\n[[axis]]\n{axis}\n"
            ),
        )
        .unwrap();
        path.to_str().unwrap().to_string()
    };
    let d = out(&tmp, "gains");
    let o = consensus(&[
        "sweep",
        &spec("param = \"controller.gain\"\nvalues = [0.5, 4.0]"),
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(d.join("sweep.csv")).unwrap();
    let lengths: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(lengths.len(), 2, "{csv}");
    assert_ne!(
        lengths[0].split(',').next_back(),
        lengths[1].split(',').next_back(),
        "{csv}"
    );
    for (axis, says) in [
        (
            "param = \"params.theta\"\nvalues = [0.0, 0.8]",
            "axis 1 (params.theta): controller `consensus` does not read params.theta",
        ),
        (
            "param = \"controller.gian\"\nvalues = [1.0]",
            "axis 1 (controller.gian): controller `consensus` has no parameter `gian` (it declares gain)",
        ),
        (
            "param = \"controller.gain\"\nvalues = [50.0]",
            "controller.gain = 50: must be in [0, 20]",
        ),
    ] {
        let o = consensus(&["sweep", &spec(axis), "--out", out(&tmp, &unique("x")).to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    }
}

#[test]
fn a_bad_controller_parameter_gets_one_line_naming_it_and_its_range() {
    let tmp = tempdir();
    for (edit, says) in [
        (
            ("gain = 1.0", "gain = 25.0"),
            "controller.gain = 25: must be in [0, 20]",
        ),
        (
            ("gain = 1.0", "gian = 1.0"),
            "controller `consensus` has no parameter `controller.gian` (it declares gain)",
        ),
        (
            ("gain = 0.0 }", "gain = -1.0 }"),
            "agent[id = 3].controller.gain = -1: must be in [0, 20]",
        ),
    ] {
        let path = consensus_scenario(&tmp, &unique("bad"), 1.0);
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace(edit.0, edit.1);
        std::fs::write(&path, text).unwrap();
        let d = out(&tmp, &unique("x"));
        let o = consensus(&["simulate", &path, "--out", d.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
        assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
        assert!(!d.exists(), "nothing is created");
    }
    // The paper's law declares no parameter of its own.
    let path = consensus_scenario(&tmp, "for-flocking", 1.0);
    let o = run(&["simulate", &path, "--out", out(&tmp, "f").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o)
        .contains("controller `flocking` has no parameter `controller.gain` (it declares none)"));
}

/// A run of the stock flocking law, replayed by a binary with its own controller: as
/// itself (every binary has flocking), and as a what-if with the binary's own law under
/// the run's timing. The custom law's own realtime run checks itself too.
#[test]
fn a_custom_controller_replays_a_flocking_run_as_a_what_if() {
    let tmp = tempdir();
    let (o, run_dir, _) = run_to_end(
        &tmp,
        "whatif",
        &[
            "perturbed-fda",
            "--duration",
            "2",
            "--slow",
            "3@0.5s:0.5s:30",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    let run_s = run_dir.to_str().unwrap();
    let sha = |n: &str| summary(&out(&tmp, n))["trajectory_sha256"].clone();
    let o = run_example(&["replay", run_s, "--no-plots", "--out", &dir("same")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(sha("same"), summary(&run_dir)["trajectory_sha256"]);
    for n in ["mine", "mine-again"] {
        let o = run_example(&[
            "replay",
            run_s,
            "--controller",
            "smooth-cohesion",
            "--no-plots",
            "--out",
            &dir(n),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let mine = summary(&out(&tmp, "mine"));
    assert_eq!(mine["controller"], "smooth-cohesion");
    assert_eq!(
        mine["replay"]["what_if"],
        serde_json::json!(["controller=smooth-cohesion"])
    );
    assert_ne!(sha("mine"), summary(&run_dir)["trajectory_sha256"]);
    assert_eq!(sha("mine"), sha("mine-again"));
    // The stock binary has no smooth-cohesion: it says which it has.
    let o = run(&["replay", dir("mine").as_str(), "--no-plots"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("the run's controller `smooth-cohesion`: `smooth-cohesion` is not a controller of this binary (it has: flocking)"),
        "{}",
        stderr(&o)
    );
    let name = unique("custom-rt");
    let o = run_example(&[
        "run",
        "perturbed-fda",
        "--duration",
        "2",
        "--quiet",
        "--no-plots",
        "--run",
        &name,
        "--out",
        &dir("own"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&out(&tmp, "own"))["journal"]["replays"], true);
}

/// examples/own-crate, a law in a crate outside swarmrt's workspace that depends on it
/// by path, built from its own manifest into a target directory of its own (`.ci/run`
/// builds it before the tests; here it is then up to date).
fn own_crate() -> PathBuf {
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let target = repo.join("target").join("own-crate");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // At the lowest priority: when it is not built yet, this build shares the machine
    // with the timing-sensitive tests.
    let o = Command::new("nice")
        .args(["-n", "19"])
        .arg(cargo)
        .args(["build", "--locked", "--manifest-path"])
        .arg(repo.join("examples/own-crate/Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        // As a user would build it: none of this build's wrappers and flags.
        .env_remove("RUSTFLAGS")
        .env_remove("RUSTC_WORKSPACE_WRAPPER")
        .env_remove("RUSTC_WRAPPER")
        .env_remove("CARGO_TARGET_DIR")
        .output()
        .expect("cannot start cargo");
    // Its Cargo.lock is the workspace's plus its own entry: after a dependency change,
    // copy it again and let cargo add that entry, every version kept.
    assert!(
        o.status.success(),
        "{}\n(if the lock is stale: cp Cargo.lock examples/own-crate/ && cargo tree --offline --manifest-path examples/own-crate/Cargo.toml >/dev/null)",
        stderr(&o)
    );
    target.join("debug").join("my-law")
}

#[test]
fn a_law_in_a_crate_of_its_own_builds_by_path_and_runs_alike_in_one_process_and_many() {
    let exe = own_crate();
    let my_law = |args: &[&str]| Command::new(&exe).args(args).output().unwrap();
    let o = my_law(&["scenario", "show", "nominal-fda"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("[controller]\ngain = 1.0"),
        "{}",
        stdout(&o)
    );
    let tmp = tempdir();
    let hash = |dir: &std::path::Path| {
        let s = summary(dir);
        assert_eq!(s["controller"], "cohesion");
        s["trajectory_sha256"].as_str().unwrap().to_string()
    };
    let base = ["nominal-fda", "--duration", "1", "--no-plots"];
    let (plain, gain2) = (out(&tmp, "plain"), out(&tmp, "gain2"));
    for (dir, set) in [(&plain, "controller.gain=1"), (&gain2, "controller.gain=2")] {
        let o = my_law(
            &[
                &["simulate"],
                &base[..],
                &["--set", set, "--out", dir.to_str().unwrap()],
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_ne!(
        hash(&plain),
        hash(&gain2),
        "controller.gain reaches the law"
    );
    // Its own processes: the clock and every agent are `my-law`.
    let name = unique("own");
    let dir = out(&tmp, &name);
    let o = my_law(
        &[
            &["run"],
            &base[..],
            &[
                "--mode",
                "lockstep",
                "--quiet",
                "--set",
                "controller.gain=2",
            ],
            &["--run", &name, "--out", dir.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    assert_eq!(hash(&dir), hash(&gain2));
}
