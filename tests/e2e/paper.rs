//! `swarmrt paper` and `swarmrt report`: the table agrees with per-run summaries, the
//! figures are produced and carry real content.

use crate::common::*;

use std::path::Path;

/// An SVG that plotters filled with data: big enough, with many drawn elements.
fn assert_real_svg(path: &Path, min_bytes: u64) {
    let meta = std::fs::metadata(path).unwrap_or_else(|_| panic!("missing {}", path.display()));
    assert!(
        meta.len() >= min_bytes,
        "{} is only {} bytes",
        path.display(),
        meta.len()
    );
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.starts_with("<svg"), "{} is not an SVG", path.display());
    let drawn = text.matches("<polyline").count()
        + text.matches("<path").count()
        + text.matches("<circle").count();
    assert!(
        drawn >= 10,
        "{} has only {drawn} drawn elements",
        path.display()
    );
    assert!(text.contains("<text"), "{} has no labels", path.display());
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * 0.5;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

#[test]
fn paper_table_agrees_with_per_run_summaries() {
    let tmp = tempdir();
    let dir = out(&tmp, "paper");
    let o = run(&["paper", "--seeds", "3", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("Verdicts"), "{}", stdout(&o));
    for f in ["paper.md", "paper.json", "paper-runs.csv"] {
        assert!(dir.join(f).is_file(), "missing {f}");
    }
    assert_real_svg(&dir.join("fig2-trajectories.svg"), 20_000);
    assert_real_svg(&dir.join("fig3-metrics.svg"), 20_000);

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("paper.json")).unwrap()).unwrap();
    let csv = std::fs::read_to_string(dir.join("paper-runs.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    // 4 configs + 3 other readings × 2 perturbed configs, × 3 seeds.
    assert_eq!(rows.len(), (4 + 6) * 3);

    for config in [
        "nominal-reactive",
        "nominal-fda",
        "perturbed-reactive",
        "perturbed-fda",
    ] {
        let mut s_values = Vec::new();
        for seed in 0..3u64 {
            // The study's run equals `simulate` of the same scenario and seed.
            let sim = out(&tmp, &format!("{config}-{seed}"));
            let o = run(&[
                "simulate",
                config,
                "--seed",
                &seed.to_string(),
                "--no-plots",
                "--out",
                sim.to_str().unwrap(),
            ]);
            assert!(o.status.success());
            let s = summary(&sim);
            let row = rows
                .iter()
                .find(|r| r[0] == config && r[1] == "default" && r[2] == seed.to_string())
                .unwrap();
            let num = |i: usize| row[i].parse::<f64>().unwrap();
            assert_eq!(
                num(3),
                s["path_length"].as_f64().unwrap(),
                "{config} seed {seed} S"
            );
            assert_eq!(
                num(4),
                s["final_gamma"].as_f64().unwrap(),
                "{config} seed {seed} final gamma"
            );
            assert_eq!(num(5), s["gamma_last5s_mean"].as_f64().unwrap());
            assert_eq!(num(8), s["dmin_run"].as_f64().unwrap());
            s_values.push(num(3));
        }
        let stats = report["stats"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["config"] == config && s["reading"] == "default")
            .unwrap();
        assert_eq!(stats["runs"], 3);
        assert_eq!(
            stats["path_length"]["median"].as_f64().unwrap(),
            median(s_values)
        );
    }
    // Verdicts are generated from the numbers, one per claim (the third per reading).
    // Seeds 0..3 are fixed, so the words are too: a change to them is a visible decision.
    let verdicts = report["verdicts"].as_array().unwrap();
    let got: Vec<(&str, &str)> = verdicts
        .iter()
        .map(|v| {
            (
                v["reading"].as_str().unwrap(),
                v["verdict"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            ("default", "reproduced"),
            ("default", "reproduced"),
            // Over 3 seeds the noisy claims read "partly" under the default and the
            // `both` reading (over 100, docs/results/paper.md: not reproduced and
            // reproduced).
            ("default", "partly"),
            ("neighbors=true", "partly"),
            ("own_state=delayed", "not reproduced"),
            ("both", "partly"),
        ]
    );
    // The S-ratio verdict follows its rule (a median in 1.3..=1.5 reproduces the paper's
    // "about 40 %"), with the median recomputed here from the per-run path lengths.
    let s_of = |config: &str, seed: u64| {
        rows.iter()
            .find(|r| r[0] == config && r[1] == "default" && r[2] == seed.to_string())
            .map(|r| r[3].parse::<f64>().unwrap())
            .unwrap()
    };
    let ratio = median(
        (0..3)
            .map(|seed| s_of("nominal-fda", seed) / s_of("nominal-reactive", seed))
            .collect(),
    );
    let expected = if (1.3..=1.5).contains(&ratio) {
        "reproduced"
    } else if ratio > 1.0 {
        "partly"
    } else {
        "not reproduced"
    };
    assert_eq!(verdicts[1]["verdict"], expected, "median S ratio {ratio}");
}

#[test]
fn report_draws_every_figure_of_a_run() {
    let tmp = tempdir();
    let dir = out(&tmp, "run");
    let o = run(&[
        "simulate",
        "perturbed-fda",
        "--kill",
        "2@10s",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(!dir.join("trajectories.svg").exists());
    let o = run(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_real_svg(&dir.join("trajectories.svg"), 10_000);
    assert_real_svg(&dir.join("metrics.svg"), 10_000);
    // The dead agent is marked where it died.
    assert!(std::fs::read_to_string(dir.join("trajectories.svg"))
        .unwrap()
        .contains("died"));
    // `simulate` draws them itself unless --no-plots.
    let again = out(&tmp, "again");
    assert!(run(&[
        "simulate",
        "nominal-fda",
        "--duration",
        "2",
        "--out",
        again.to_str().unwrap()
    ])
    .status
    .success());
    assert!(again.join("metrics.svg").is_file());
    // A missing run directory is an input error.
    let o = run(&["report", tmp.path().join("nope").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}
