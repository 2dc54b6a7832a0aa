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
