//! `swarmrt simulate` end to end: run files, reproducibility, and bad input.

use crate::common::*;

const RUN_FILES: &[&str] = &[
    "scenario.toml",
    "trajectories.csv",
    "metrics.csv",
    "summary.json",
];

#[test]
fn builtins_write_every_run_file() {
    let tmp = tempdir();
    for name in [
        "nominal-reactive",
        "nominal-fda",
        "perturbed-reactive",
        "perturbed-fda",
    ] {
        let dir = out(&tmp, name);
        let o = run(&["simulate", name, "--out", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        for f in RUN_FILES {
            assert!(dir.join(f).is_file(), "{name}: missing {f}");
        }
        let s = summary(&dir);
        assert_eq!(s["agents"], 10);
        assert_eq!(s["steps"], 1250);
        assert_eq!(s["completed"], true);
        assert_eq!(
            s["trajectory_sha256"],
            sha256(&dir.join("trajectories.csv"))
        );
        for key in [
            "final_gamma",
            "gamma_last5s_mean",
            "t_gamma95",
            "path_length",
            "dmin_run",
            "dt",
            "seed",
        ] {
            assert!(s.get(key).is_some(), "{name}: summary lacks {key}");
        }
        let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
        assert_eq!(
            traj.lines().next(),
            Some("step,t,id,px,py,pz,vx,vy,vz,ux,uy,uz")
        );
        assert_eq!(traj.lines().count(), 1 + 1251 * 10);
        let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        assert_eq!(
            metrics.lines().next(),
            Some("step,t,gamma,dmin,dmean,dmax,cx,cy,cz,agents")
        );
        assert_eq!(metrics.lines().count(), 1 + 1251);
        assert!(stdout(&o).contains("path length"), "{}", stdout(&o));
    }
}

#[test]
fn same_scenario_and_seed_give_identical_files_and_resolved_scenario_reruns() {
    let tmp = tempdir();
    let a = out(&tmp, "a");
    let b = out(&tmp, "b");
    let c = out(&tmp, "c");
    for d in [&a, &b] {
        let o = run(&[
            "simulate",
            "perturbed-fda",
            "--seed",
            "7",
            "--duration",
            "5",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for f in RUN_FILES {
        assert_eq!(sha256(&a.join(f)), sha256(&b.join(f)), "{f} differs");
    }
    // The resolved scenario in the run directory reruns the same run.
    let o = run(&[
        "simulate",
        a.join("scenario.toml").to_str().unwrap(),
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        sha256(&a.join("trajectories.csv")),
        sha256(&c.join("trajectories.csv"))
    );
    // Thread count does not change a bit.
    let d = out(&tmp, "d");
    let o = run(&[
        "simulate",
        "perturbed-fda",
        "--seed",
        "7",
        "--duration",
        "5",
        "--agents",
        "10",
        "--threads",
        "1",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert_eq!(
        sha256(&a.join("trajectories.csv")),
        sha256(&d.join("trajectories.csv"))
    );
}

#[test]
fn parallel_steps_equal_sequential_ones_at_large_n() {
    let tmp = tempdir();
    let one = out(&tmp, "one");
    let two = out(&tmp, "two");
    for (d, t) in [(&one, "1"), (&two, "2")] {
        let o = run(&[
            "simulate",
            "perturbed-fda",
            "--agents",
            "200",
            "--duration",
            "0.4",
            "--threads",
            t,
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_eq!(
        sha256(&one.join("trajectories.csv")),
        sha256(&two.join("trajectories.csv"))
    );
}

#[test]
fn init_file_is_used_and_copied_into_the_run() {
    let tmp = tempdir();
    let init = tmp.path().join("init.csv");
    let mut text = String::from("id,px,py,pz,vx,vy,vz\n");
    for i in 0..3 {
        text.push_str(&format!("{i},{},0,0,1,0,0\n", 2 * i));
    }
    std::fs::write(&init, text).unwrap();
    let dir = out(&tmp, "run");
    let o = run(&[
        "simulate",
        "nominal-fda",
        "--agents",
        "3",
        "--duration",
        "1",
        "--init",
        init.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let traj = std::fs::read_to_string(dir.join("trajectories.csv")).unwrap();
    assert!(
        traj.lines()
            .nth(2)
            .unwrap()
            .starts_with("0,0,1,2,0,0,1,0,0,"),
        "{traj:.200}"
    );
    assert!(dir.join("init.csv").is_file());
    let again = out(&tmp, "again");
    let o = run(&[
        "simulate",
        dir.join("scenario.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        sha256(&dir.join("trajectories.csv")),
        sha256(&again.join("trajectories.csv"))
    );
}

#[test]
fn scenario_show_prints_an_editable_scenario() {
    let o = run(&["scenario", "list"]);
    assert!(o.status.success());
    for name in [
        "nominal-reactive",
        "nominal-fda",
        "perturbed-reactive",
        "perturbed-fda",
    ] {
        assert!(stdout(&o).contains(name));
    }
    let o = run(&["scenario", "show", "perturbed-fda"]);
    assert!(o.status.success());
    let text = stdout(&o);
    assert!(
        text.contains("tau = 0.4") && text.contains("[noise.sigma_p]"),
        "{text}"
    );
    let tmp = tempdir();
    let file = tmp.path().join("edited.toml");
    std::fs::write(&file, text.replace("theta = 0.8", "theta = 0.5")).unwrap();
    let dir = out(&tmp, "run");
    let o = run(&[
        "simulate",
        file.to_str().unwrap(),
        "--duration",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read_to_string(dir.join("scenario.toml"))
        .unwrap()
        .contains("theta = 0.5"));
}

/// Asserts exit code 2 and a single-line error that contains `needle`.
fn assert_bad_input(args: &[&str], needle: &str) {
    let o = run(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err:?}"
    );
}

#[test]
fn bad_input_gets_one_line_and_exit_code_2() {
    let tmp = tempdir();
    let o = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    let scenario = |edit: &dyn Fn(String) -> String| {
        let text = stdout(&run(&["scenario", "show", "nominal-fda"]));
        let path = tmp.path().join(unique("s") + ".toml");
        std::fs::write(&path, edit(text)).unwrap();
        path.to_str().unwrap().to_string()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--agents".into(), "1".into()],
            "agents = 1: must be an integer in 2..=",
        ),
        (
            vec!["--duration".into(), "-1".into()],
            "duration = -1: must be finite and > 0",
        ),
        (vec!["--duration".into(), "NaN".into()], "duration = NaN"),
        (vec!["--kill".into(), "40@1s".into()], "kill[0].agent = 40"),
    ];
    for (flags, needle) in cases {
        let mut args = vec!["simulate".to_string(), "nominal-fda".into()];
        args.extend(flags);
        args.push("--out".into());
        args.push(o(&unique("x")));
        assert_bad_input(&args.iter().map(String::as_str).collect::<Vec<_>>(), needle);
    }
    let files: Vec<(String, &str)> = vec![
        (scenario(&|t| t + "\nbogus = 1\n"), "unknown field `bogus`"),
        (
            scenario(&|t| t.replace("theta = 0.8", "theta = 1.2")),
            "params.theta = 1.2: must be in [0, 1]",
        ),
        (
            scenario(&|t| t.replace("dt = 0.02", "dt = 0.0")),
            "dt = 0: must be in (0, 10] s",
        ),
        (
            scenario(&|t| t.replace("tau = 0.0", "tau = -0.4")),
            "params.tau = -0.4",
        ),
        (
            scenario(&|t| t.replace("r = 7.5", "r = 0.0")),
            "params.r = 0",
        ),
        // Finite, but no physical speed: its products would overflow.
        (
            scenario(&|t| t.replace("v_max = 4.0", "v_max = 1e308")),
            "params.v_max = 1e308: must be in (0, 1000] m/s",
        ),
        (
            scenario(&|t| t.replace("tau = 0.0", "tau = 50.0")),
            "params.tau = 50: must be at most 1000 steps of dt = 0.02 s",
        ),
        (
            scenario(&|t| t.replace("dt = 0.02", "dt = nan")),
            "dt = NaN",
        ),
        (
            scenario(&|t| t.replace("agents = 10", "agents = \"ten\"")),
            "line 2",
        ),
        (
            scenario(&|t| t + "\n[[agent]]\nid = 99\n"),
            "agent[0].id = 99",
        ),
    ];
    for (file, needle) in files {
        assert_bad_input(&["simulate", &file, "--out", &o(&unique("x"))], needle);
    }
    assert_bad_input(
        &["simulate", "no-such-scenario"],
        "unknown scenario `no-such-scenario`",
    );
    assert_bad_input(&["simulate", "missing.toml"], "cannot read missing.toml");
}

#[test]
fn bad_initial_state_csv_names_the_line_and_field() {
    let tmp = tempdir();
    let cases = [
        (
            "id,px,py,pz\n0,1,2,3\n",
            "line 1: header must be `id,px,py,pz,vx,vy,vz`",
        ),
        ("id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n", "missing ids 1"),
        (
            "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n1,1,NaN,3,0,0,0\n",
            "line 3: py = `NaN`: must be a number in [-10000, 10000] m",
        ),
        (
            "id,px,py,pz,vx,vy,vz\n0,1,2,3,0,0,0\n1,1,2,3,0,0\n",
            "line 3: expected 7 fields",
        ),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let init = tmp.path().join(format!("init{i}.csv"));
        std::fs::write(&init, text).unwrap();
        let dir = out(&tmp, &format!("run{i}"));
        assert_bad_input(
            &[
                "simulate",
                "nominal-fda",
                "--agents",
                "2",
                "--init",
                init.to_str().unwrap(),
                "--out",
                dir.to_str().unwrap(),
            ],
            needle,
        );
    }
}

#[test]
fn unwritable_output_directory_is_an_input_error() {
    let tmp = tempdir();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let under_file = file.join("run");
    assert_bad_input(
        &[
            "simulate",
            "nominal-fda",
            "--out",
            under_file.to_str().unwrap(),
        ],
        "cannot write the output directory",
    );
    // A non-empty directory is refused rather than mixed with another run's files.
    assert_bad_input(
        &[
            "simulate",
            "nominal-fda",
            "--out",
            tmp.path().to_str().unwrap(),
        ],
        "not empty",
    );
}

/// The trajectory of every built-in scenario at seed 0, pinned: a change to the model's
/// numbers (or to the noise streams) is a decision made here, visibly.
#[test]
fn builtin_trajectories_are_pinned() {
    let tmp = tempdir();
    for (name, sha) in [
        (
            "nominal-reactive",
            "63e261d988ad1420adfde2a3b5d00810b2455e6e108f169a41a82b7adea7b474",
        ),
        (
            "nominal-fda",
            "fadb583457db2f24a0324b46009287ab54b41d4f86d3b52848919129c0d0f658",
        ),
        (
            "perturbed-reactive",
            "180a58806a67a9a24e83847680e779d7357951a9d606b34803d96b1241d22001",
        ),
        (
            "perturbed-fda",
            "c017d3d4a3908d653fd3e1ae0510c8243498fce209b266c55e74b3e1a156af38",
        ),
    ] {
        let dir = out(&tmp, name);
        let o = run(&[
            "simulate",
            name,
            "--no-plots",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(summary(&dir)["trajectory_sha256"], sha, "{name}");
        assert_eq!(sha256(&dir.join("trajectories.csv")), sha, "{name}");
    }
}

/// Flag errors are clap's whole message: the error, then possible values, a suggestion
/// or the missing argument, and the usage; exit 2.
#[test]
fn flag_errors_speak_clap_fully_and_a_bare_command_prints_help() {
    for (args, needles) in [
        (
            vec!["run", "--mode", "bogus"],
            vec![
                "invalid value 'bogus'",
                "possible values: lockstep, realtime, fast",
            ],
        ),
        (
            vec!["simulate", "--agnets", "3"],
            vec![
                "unexpected argument '--agnets'",
                "a similar argument exists: '--agents'",
                "Usage:",
            ],
        ),
        (
            vec!["scenario", "show"],
            vec![
                "required arguments were not provided",
                "<NAME>",
                "Usage: swarmrt scenario show <NAME>",
            ],
        ),
        (
            vec!["simulate", "--kill", "x@1s"],
            vec!["expected ID@T, e.g. 3@10s", "--help"],
        ),
        (
            vec![],
            vec!["Usage: swarmrt <COMMAND>", "simulate", "sweep"],
        ),
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let text = stderr(&o) + &stdout(&o);
        for n in needles {
            assert!(text.contains(n), "{args:?}: {text} lacks {n:?}");
        }
    }
    // A cause is printed once.
    let o = run(&["simulate", "missing.toml"]);
    let err = stderr(&o);
    assert_eq!(
        err.matches("no such file").count() + err.matches("No such file").count(),
        1,
        "{err}"
    );
}

#[test]
fn an_existing_output_directory_is_refused_unless_forced() {
    let tmp = tempdir();
    let dir = out(&tmp, "paper");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    for cmd in [
        vec!["paper", "--seeds", "1"],
        vec!["simulate", "nominal-fda", "--duration", "1"],
        vec!["sweep", "prediction"],
    ] {
        let mut args = cmd.clone();
        args.extend(["--out", dir.to_str().unwrap()]);
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("exists and is not empty"),
            "{cmd:?}: {}",
            stderr(&o)
        );
    }
    let o = run(&[
        "paper",
        "--seeds",
        "1",
        "--force",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("paper.md").is_file() && dir.join("notes.txt").is_file());
}

/// `simulate` draws its figures from what it kept in memory while writing the CSVs;
/// `report` draws them from the CSVs. Both must give the same files, to the byte: a
/// death marked, a roster that shrinks, per-agent radii.
#[test]
fn a_runs_own_figures_equal_those_report_draws_from_its_files() {
    let tmp = tempdir();
    let scenario = tmp.path().join("dying.toml");
    let shown = run(&["scenario", "show", "perturbed-fda"]);
    assert!(shown.status.success(), "{}", stderr(&shown));
    let text = stdout(&shown)
        .replace("agents = 10", "agents = 30")
        .replace("duration = 25.0", "duration = 4.0");
    std::fs::write(
        &scenario,
        format!("{text}\n[[agent]]\nid = 4\nr = 3.0\n\n[[kill]]\nagent = 7\nat = 1.5\n"),
    )
    .unwrap();
    let dir = out(&tmp, "dying");
    let o = run(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let own: Vec<Vec<u8>> = ["trajectories.svg", "metrics.svg"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    assert!(String::from_utf8_lossy(&own[0]).contains("died"));
    for f in ["trajectories.svg", "metrics.svg"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    let o = run(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (f, own) in ["trajectories.svg", "metrics.svg"].iter().zip(&own) {
        let drawn = std::fs::read(dir.join(f)).unwrap();
        assert!(drawn == *own, "{f} differs from the one simulate drew");
    }
}

#[test]
fn set_changes_a_field_in_simulate_and_run_alike_and_a_bad_one_is_refused() {
    let tmp = tempdir();
    let base = ["perturbed-fda", "--duration", "1"];
    let plain = simulate_hash(&tmp, &base);
    let set = [&base[..], &["--set", "params.theta=0"]].concat();
    let reactive = simulate_hash(&tmp, &set);
    assert_ne!(plain, reactive, "params.theta=0 is another law");
    // The agent processes take the resolved scenario: lockstep gives simulate's hash.
    let (o, dir, name) = run_to_end(&tmp, "set", &[&set[..], &["--mode", "lockstep"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    assert_eq!(summary(&dir)["trajectory_sha256"], reactive.as_str());
    let toml = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    assert!(toml.contains("theta = 0.0"), "{toml}");
    // A bad one: one line naming it, exit 2, no run directory.
    for (bad, says) in [
        ("params.theta=x", "--set params.theta"),
        ("theta", "must be PATH=VALUE"),
        ("base=nominal-fda", "--set base"),
    ] {
        let dir = out(&tmp, &unique("bad"));
        let o = run(&[
            "simulate",
            "perturbed-fda",
            "--set",
            bad,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let e = stderr(&o);
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.contains(says), "{bad}: {e}");
        assert!(!dir.exists(), "{bad}");
    }
}
