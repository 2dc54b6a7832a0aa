//! `swarmrt compare`: the table of differences and the overlaid figures.

use crate::common::*;

#[test]
fn compare_tables_the_differences_and_draws_the_overlays() {
    let tmp = tempdir();
    let dir = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    for (name, seed) in [("a", "0"), ("b", "0"), ("c", "1")] {
        let o = run(&[
            "simulate",
            "nominal-fda",
            "--duration",
            "2",
            "--seed",
            seed,
            "--no-plots",
            "--out",
            &dir(name),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = run(&[
        "compare",
        &dir("a"),
        &dir("b"),
        &dir("c"),
        "--out",
        &dir("cmp"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let rows: Vec<&str> = text.lines().collect();
    assert!(
        rows[0].starts_with("run ") && rows[0].contains("ΔS"),
        "{text}"
    );
    assert!(
        rows[1].starts_with("a ") && rows[1].ends_with("reference"),
        "{text}"
    );
    assert!(
        rows[2].starts_with("b ") && rows[2].contains("+0.000") && rows[2].ends_with("identical"),
        "{text}"
    );
    assert!(
        rows[3].starts_with("c ") && rows[3].ends_with("differs"),
        "{text}"
    );
    // The S difference printed is the summaries' difference.
    let s = |n: &str| summary(&out(&tmp, n))["path_length"].as_f64().unwrap();
    let ds = format!("{:+.3}", s("c") - s("a"));
    assert!(rows[3].contains(&ds), "{ds} in {}", rows[3]);
    for f in ["compare-metrics.svg", "compare.csv"] {
        assert!(out(&tmp, "cmp").join(f).is_file(), "{f}");
    }
    // simulate runs have no latency: no latency figure.
    assert!(!out(&tmp, "cmp").join("compare-latency.svg").exists());
    let csv = std::fs::read_to_string(out(&tmp, "cmp").join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
}

#[test]
fn compare_refuses_one_run_and_a_missing_one_in_one_line() {
    let tmp = tempdir();
    let a = out(&tmp, "a");
    let o = run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "0.5",
        "--no-plots",
        "--out",
        a.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let o = run(&["compare", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("2 values required"), "{}", stderr(&o));
    let missing = out(&tmp, "nope");
    let cmp = out(&tmp, "cmp");
    let o = run(&[
        "compare",
        a.to_str().unwrap(),
        missing.to_str().unwrap(),
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("nope/summary.json"), "{}", stderr(&o));
    assert!(!cmp.exists(), "nothing written for a bad input");
}

/// `compare` as a gate: two clean realtime runs pass, a run with a slow agent fails
/// `misses > 20` (exit 1, one line per broken threshold), `--json` has the rows and
/// what broke, and runs of another length are refused unless `--force`.
#[test]
fn compare_gates_a_slow_run_and_refuses_unlike_runs() {
    let tmp = tempdir();
    let dir = |n: &str| out(&tmp, n).to_str().unwrap().to_string();
    for (name, extra) in [
        ("clean1", vec!["--duration", "2"]),
        ("clean2", vec!["--duration", "2"]),
        ("slow", vec!["--duration", "2", "--slow", "4@0.5s:1s:30"]),
        ("short", vec!["--duration", "1"]),
    ] {
        let mut a = vec!["nominal-fda"];
        a.extend(extra);
        let (o, _, name) = run_to_end(&tmp, name, &a);
        assert!(o.status.success(), "{}", stderr(&o));
        // run_to_end names the directory after the run: give it the short name.
        std::fs::rename(out(&tmp, &name), out(&tmp, name.split('-').next().unwrap())).unwrap();
    }
    let gate = ["--fail-if", "misses > 20"];
    let cmp = |runs: &[&str], extra: &[&str]| {
        let mut a = vec!["compare".to_string()];
        a.extend(runs.iter().map(|r| dir(r)));
        a.extend(["--out".to_string(), dir(&unique("cmp"))]);
        a.extend(extra.iter().map(|s| s.to_string()));
        run(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = cmp(&["clean1", "clean2"], &gate);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let o = cmp(&["clean1", "slow"], &gate);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let err = stderr(&o);
    assert!(
        err.contains("slow: fails `misses > 20`: misses = "),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(stdout(&o).contains("p99 ×"), "{}", stdout(&o));
    let o = cmp(&["clean1", "slow"], &[&gate[..], &["--json"]].concat());
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["rows"].as_array().unwrap().len(), 2);
    assert_eq!(v["broken"][0]["run"], "slow");
    assert!(v["rows"][1]["misses"].as_u64().unwrap() > 20);
    // Another length: refused, or compared with a warning under --force.
    let o = cmp(&["clean1", "short"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("short differs in duration (s) from clean1: 1 against 2"),
        "{}",
        stderr(&o)
    );
    let o = cmp(&["clean1", "short"], &["--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning: short differs in duration"));
    // A threshold that is not one.
    let o = cmp(&["clean1", "clean2"], &["--fail-if", "p99 > 2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("expected METRIC OP VALUE"),
        "{}",
        stderr(&o)
    );
}

/// The CI recipe of docs/latency.md as written: a baseline kept as its summary.json
/// alone gates a candidate run (it failed on the missing trajectories.csv, exit 2), and
/// a baseline from another machine is compared with a warning that says so.
#[test]
fn a_baseline_of_its_summary_alone_gates_and_another_machine_is_named() {
    let tmp = tempdir();
    let (o, full, _) = run_to_end(&tmp, "base", &["nominal-fda", "--duration", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let base = out(&tmp, "baseline");
    std::fs::create_dir(&base).unwrap();
    std::fs::copy(full.join("summary.json"), base.join("summary.json")).unwrap();
    let (o, cand, _) = run_to_end(&tmp, "cand", &["nominal-fda", "--duration", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let gate = |base: &std::path::Path, fail_if: &str| {
        run(&[
            "compare",
            base.to_str().unwrap(),
            cand.to_str().unwrap(),
            "--out",
            out(&tmp, &unique("gate")).to_str().unwrap(),
            "--fail-if",
            fail_if,
        ])
    };
    let o = gate(&base, "misses > 1000");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("reference"), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("gate passed: no run fails `misses > 1000`"),
        "{}",
        stdout(&o)
    );
    let o = gate(&base, "misses >= 0");
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("fails `misses >= 0`"), "{}", stderr(&o));
    // The baseline's machine edited to a 64-core one, under the key that summaries
    // written before `machine` have (`host`): compare still reads it.
    let mut s = summary(&base);
    let mut machine = s.as_object_mut().unwrap().remove("machine").unwrap();
    machine["cores"] = serde_json::json!(64);
    machine["cpu"] = serde_json::json!("Some Other CPU");
    s["host"] = machine;
    std::fs::write(
        base.join("summary.json"),
        serde_json::to_string(&s).unwrap(),
    )
    .unwrap();
    let o = gate(&base, "misses > 1000");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("ran on another machine than")
            && stderr(&o).contains("Some Other CPU with 64 CPUs"),
        "{}",
        stderr(&o)
    );
}

/// A what-if replay beside its run: compare names what it changed, in the table and
/// in compare.csv (the row said only `differs`).
#[test]
fn compare_names_what_a_what_if_changed() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(
        &tmp,
        "wi",
        &["nominal-fda", "--duration", "1", "--mode", "fast"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let what_if = out(&tmp, "theta0");
    let o = run(&[
        "replay",
        dir.to_str().unwrap(),
        "--set",
        "params.theta=0",
        "--out",
        what_if.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cmp = out(&tmp, "cmp");
    let o = run(&[
        "compare",
        dir.to_str().unwrap(),
        what_if.to_str().unwrap(),
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("what-if params.theta=0"),
        "{}",
        stdout(&o)
    );
    let csv = std::fs::read_to_string(cmp.join("compare.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "what_if")
        .expect("a what_if column");
    let row: Vec<&str> = csv.lines().nth(2).unwrap().split(',').collect();
    assert_eq!(row[col], "params.theta=0", "{csv}");
}
