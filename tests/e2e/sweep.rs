//! `swarmrt sweep` end to end: a small sweep, rerun, against `simulate`.

use crate::common::*;

const SPEC: &str = r#"name = "small"
base = "perturbed-fda"
label = "fda"
seeds = 3
metrics = ["path_length", "gamma_last5s_mean_diff"]
set = { agents = 5, duration = 2.0 }

[[axis]]
param = "params.tau"
values = [0.0, 0.4]

[[axis]]
param = "noise.scale"
values = [0, 1]

[reference]
label = "reactive"
set = { "params.theta" = 0.0 }
"#;

/// path_length of `simulate SCENARIO --agents 5 --duration 2 --seed SEED`.
fn simulated_s(tmp: &tempfile::TempDir, scenario: &str, seed: u64) -> f64 {
    let dir = out(tmp, &format!("{scenario}-{seed}"));
    let o = run(&[
        "simulate",
        scenario,
        "--agents",
        "5",
        "--duration",
        "2",
        "--seed",
        &seed.to_string(),
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    summary(&dir)["path_length"].as_f64().unwrap()
}

#[test]
fn a_small_sweep_is_reproducible_and_runs_the_scenarios_its_axes_say() {
    let tmp = tempdir();
    let spec = tmp.path().join("small.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let (a, b) = (out(&tmp, "a"), out(&tmp, "b"));
    for dir in [&a, &b] {
        let o = run(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for f in ["sweep.csv", "cells.csv", "sweep.md"] {
        assert_eq!(
            sha256(&a.join(f)),
            sha256(&b.join(f)),
            "{f} differs between reruns"
        );
    }
    for f in ["path_length.svg", "gamma_last5s_mean_diff.svg"] {
        assert!(std::fs::metadata(a.join(f)).unwrap().len() > 5_000, "{f}");
    }
    let sweep = std::fs::read_to_string(a.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = sweep
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // 2 × 2 cells, 3 seeds, the cell's run and the reference's.
    assert_eq!(rows.len(), 2 * 2 * 3 * 2);
    let cells = std::fs::read_to_string(a.join("cells.csv")).unwrap();
    assert_eq!(cells.lines().count(), 1 + 4);
    assert!(cells.starts_with("params.tau,noise.scale,seeds,"));
    // Columns: tau, scale, seed, run, final_gamma, gamma_last5s_mean, gamma_mean,
    // t_gamma95, path_length, dmin_run.
    let s_of = |tau: &str, scale: &str, seed: &str, run: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r[0] == tau && r[1] == scale && r[2] == seed && r[3] == run)
            .unwrap();
        r[8].parse().unwrap()
    };
    // tau 0.4 with the paper's noise is perturbed-fda; tau 0 without noise is
    // nominal-fda, and its reference (theta 0) nominal-reactive.
    assert_eq!(
        s_of("0.4", "1", "1", "fda"),
        simulated_s(&tmp, "perturbed-fda", 1)
    );
    assert_eq!(
        s_of("0", "0", "2", "fda"),
        simulated_s(&tmp, "nominal-fda", 2)
    );
    assert_eq!(
        s_of("0", "0", "2", "reactive"),
        simulated_s(&tmp, "nominal-reactive", 2)
    );
    assert_eq!(
        s_of("0.4", "1", "0", "reactive"),
        simulated_s(&tmp, "perturbed-reactive", 0)
    );
}

#[test]
fn a_bad_axis_is_one_line_exit_2_and_runs_nothing() {
    let tmp = tempdir();
    for (from, to, needle) in [
        (
            "params.tau\"\nvalues = [0.0, 0.4]",
            "params.tau\"\nvalues = [0.0, -3]",
            "axis 1 (params.tau)",
        ),
        (
            "params.tau\"\nvalues = [0.0, 0.4]",
            "params.tua\"\nvalues = [0.0]",
            "axis 1 (params.tua)",
        ),
        (
            "noise.scale\"\nvalues = [0, 1]",
            "noise.scale\"\nvalues = []",
            "axis 2 (noise.scale)",
        ),
        (
            "noise.scale\"\nvalues = [0, 1]",
            "noise.scale\"\nvalues = [\"lots\"]",
            "axis 2 (noise.scale)",
        ),
    ] {
        let spec = tmp.path().join("bad.toml");
        std::fs::write(&spec, SPEC.replace(from, to)).unwrap();
        let dir = out(&tmp, "bad");
        let o = run(&[
            "sweep",
            spec.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
        assert!(!dir.exists(), "a bad sweep created its output directory");
    }
}

#[test]
fn a_built_in_spec_prints_as_editable_toml() {
    let o = run(&["sweep", "delay-noise", "--show"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("param = \"noise.scale\""));
}

#[test]
fn a_what_if_sweep_replays_one_recorded_timing_per_cell() {
    let tmp = tempdir();
    // A realtime run in which agent 4 overruns: its misses are the timing every cell keeps.
    let (o, dir, name) = run_to_end(
        &tmp,
        "wis",
        &[
            "perturbed-fda",
            "--duration",
            "2",
            "--slow",
            "4@0.5s:0.5s:30",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let spec = tmp.path().join("whatif.toml");
    let text = "name = \"wi\"\nbase = \"nominal-fda\"\nseeds = 1\nmetrics = [\"path_length\", \"gamma_last5s_mean\"]\n\n[[axis]]\nparam = \"params.theta\"\nvalues = [0.0, 0.8]\n";
    std::fs::write(&spec, text).unwrap();
    let sweep = out(&tmp, "wi-out");
    let o = run(&[
        "sweep",
        spec.to_str().unwrap(),
        "--replay",
        dir.to_str().unwrap(),
        "--out",
        sweep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("as what-ifs of"), "{}", stdout(&o));
    // theta = 0.8 is the run's own law: the run's figures, to the bit; theta = 0 is
    // `replay --set params.theta=0`'s.
    let what_if = out(&tmp, "wi-replay");
    let o = run(&[
        "replay",
        dir.to_str().unwrap(),
        "--set",
        "params.theta=0",
        "--no-plots",
        "--out",
        what_if.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(sweep.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 2, "{csv}");
    for (row, against) in [(&rows[1], summary(&dir)), (&rows[0], summary(&what_if))] {
        for metric in ["path_length", "gamma_last5s_mean"] {
            let v: f64 = row[col(metric)].parse().unwrap();
            assert_eq!(v, against[metric].as_f64().unwrap(), "{metric}: {row:?}");
        }
    }
    // What the journal's timing is of stays the run's: refused in one line.
    for (bad, says) in [
        (
            text.replace("seeds = 1", "seeds = 1\nset = { agents = 5 }"),
            "set agents: a what-if sweep keeps the run's timing",
        ),
        (
            text.replace("params.theta", "duration"),
            "axis 1 (duration): a what-if sweep keeps the run's timing",
        ),
    ] {
        let text = bad;
        std::fs::write(&spec, &text).unwrap();
        let o = run(&[
            "sweep",
            spec.to_str().unwrap(),
            "--replay",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{text}");
        assert!(stderr(&o).contains(says), "{}", stderr(&o));
    }
}

#[test]
fn a_delay_sweep_predicts_tau_c_beside_its_measurements() {
    let tmp = tempdir();
    let spec = tmp.path().join("delay.toml");
    std::fs::write(
        &spec,
        r#"name = "delay"
base = "nominal-reactive"
seeds = 2
metrics = ["gamma_last5s_mean"]
set = { reading = "both" }

[[axis]]
param = "params.tau"
values = [0.0, 0.3, 0.6]
"#,
    )
    .unwrap();
    let dir = out(&tmp, "sweep");
    let o = run(&[
        "sweep",
        spec.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "tau_c")
        .expect("a tau_c column");
    for seed in ["0", "1"] {
        let o = run(&[
            "margin",
            "nominal-reactive",
            "--set",
            "reading=both",
            "--seed",
            seed,
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let want = m["tau_c"].as_f64().unwrap();
        // Every delay of the seed shares one prediction: the margin of its scenario.
        for line in csv
            .lines()
            .skip(1)
            .filter(|l| l.split(',').nth(1) == Some(seed))
        {
            let got: f64 = line.split(',').nth(col).unwrap().parse().unwrap();
            assert_eq!(got, want, "{line}");
        }
    }
    let cells = std::fs::read_to_string(dir.join("cells.csv")).unwrap();
    assert!(cells
        .lines()
        .next()
        .unwrap()
        .ends_with("tau_c_median,tau_c_q1,tau_c_q3"));
    let md = std::fs::read_to_string(dir.join("sweep.md")).unwrap();
    assert!(md.contains("## Predicted critical delay"), "{md}");
    let svg = std::fs::read_to_string(dir.join("gamma_last5s_mean.svg")).unwrap();
    assert!(
        svg.contains("predicted τ_c 0.4"),
        "the predicted line's legend"
    );
}
