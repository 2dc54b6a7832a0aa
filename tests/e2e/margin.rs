//! `swarmrt margin`: the predicted critical delay, against closed forms and against the
//! simulation, for built-in laws, an example law and a custom one; and its bad input.

use crate::common::*;

use std::process::Command;

/// examples/consensus.rs, all to all (r = 100 m), without a velocity or control bound
/// in reach, in the delayed reading: the first-order consensus of the closed form.
const LINEAR: [&str; 12] = [
    "--set",
    "reading.own_state=delayed",
    "--set",
    "params.r=100",
    "--set",
    "params.v_max=100",
    "--set",
    "params.u_max=100",
    "--set",
    "init.side=1",
    "--set",
    "init.speed_sigma=0.2",
];

fn consensus(args: &[&str]) -> std::process::Output {
    let exe = example("consensus");
    assert!(exe.is_file(), "example not built at {}", exe.display());
    Command::new(&exe).args(args).output().unwrap()
}

fn margin_json(o: &std::process::Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("margin --json")
}

/// The RMS spread of the agents' velocities about their mean, at every step.
fn disagreement(dir: &std::path::Path) -> Vec<f64> {
    let mut rdr = csv::Reader::from_path(dir.join("trajectories.csv")).unwrap();
    let mut steps: Vec<Vec<[f64; 3]>> = Vec::new();
    for r in rdr.records() {
        let r = r.unwrap();
        let k: usize = r[0].parse().unwrap();
        let v = [6, 7, 8].map(|c| r[c].parse::<f64>().unwrap());
        if steps.len() <= k {
            steps.push(Vec::new());
        }
        steps[k].push(v);
    }
    steps
        .iter()
        .map(|vs| {
            let n = vs.len() as f64;
            let m = [0, 1, 2].map(|c| vs.iter().map(|v| v[c]).sum::<f64>() / n);
            let sq: f64 = vs
                .iter()
                .map(|v| (0..3).map(|c| (v[c] - m[c]).powi(2)).sum::<f64>())
                .sum();
            (sq / n).sqrt()
        })
        .collect()
}

#[test]
fn the_linear_law_converges_at_0_9_tau_c_and_diverges_at_1_1_tau_c() {
    let mut args = vec!["margin", "nominal-fda", "--json"];
    args.extend(LINEAR);
    let m = margin_json(&consensus(&args));
    let tau_c = m["tau_c"].as_f64().expect("a critical delay");
    // π(N − 1)/(2gN) = 1.4137 s continuous; the step puts it dt/2 lower.
    assert!((tau_c - 1.4037).abs() < 2e-3, "tau_c {tau_c}");
    let tmp = tempdir();
    for (factor, converges) in [(0.9, true), (1.1, false)] {
        let tau = format!("params.tau={:.2}", factor * tau_c);
        let dir = out(&tmp, &format!("c{factor}"));
        let mut args = vec!["simulate", "nominal-fda", "--duration", "60", "--no-plots"];
        args.extend(LINEAR);
        args.extend(["--set", &tau, "--out", dir.to_str().unwrap()]);
        let o = consensus(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            stdout(&o).contains(&format!("is {factor:.2} of the predicted critical delay")),
            "{}",
            stdout(&o)
        );
        let d = disagreement(&dir);
        let peak = |w: &[f64]| w.iter().copied().fold(0.0, f64::max);
        let (first, last) = (peak(&d[..500]), peak(&d[d.len() - 500..]));
        if converges {
            assert!(last < first / 4.0, "at {factor} tau_c: {first} then {last}");
        } else {
            assert!(last > first * 4.0, "at {factor} tau_c: {first} then {last}");
        }
    }
}

#[test]
fn a_given_equilibrium_at_rest_gives_the_discrete_closed_form() {
    // Ten agents at rest on a 1 m circle, every one within r of every other.
    let tmp = tempdir();
    let file = tmp.path().join("ring.csv");
    let mut csv = String::from("id,px,py,pz,vx,vy,vz\n");
    for i in 0..10 {
        let a = std::f64::consts::TAU * i as f64 / 10.0;
        csv.push_str(&format!("{i},{},{},0,0,0,0\n", a.cos(), a.sin()));
    }
    std::fs::write(&file, csv).unwrap();
    let o = consensus(&[
        "margin",
        "nominal-fda",
        "--set",
        "reading.own_state=delayed",
        "--set",
        "params.r=100",
        "--equilibrium",
        file.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    // d = π/(2ω) − 1/2 at ω = 2 asin(dt·λ/2), λ = gN/(N − 1): 70.19 steps.
    assert!(text.contains("tau_c         1.4037 s (70.1"), "{text}");
    assert!(text.contains(file.to_str().unwrap()), "{text}");
}

#[test]
fn the_paper_laws_have_a_margin_in_each_reading() {
    for (scenario, reading, lo, hi) in [
        ("nominal-reactive", "both", 0.4, 0.6),
        ("nominal-fda", "both", 0.7, 1.0),
        ("nominal-fda", "default", 1.0, 10.0),
    ] {
        let o = run(&[
            "margin",
            scenario,
            "--set",
            &format!("reading={reading}"),
            "--json",
        ]);
        let m = margin_json(&o);
        let tau_c = m["tau_c"].as_f64().expect("a critical delay");
        assert!((lo..hi).contains(&tau_c), "{scenario} {reading}: {tau_c}");
        let c = &m["margin"]["critical"];
        assert!(c["omega"].as_f64().unwrap() > 0.0);
        assert_eq!(c["amplitude"].as_array().unwrap().len(), 10);
        assert!(m["margin"]["radius_without_delay"].as_f64().unwrap() < 1.0);
    }
    // The printed form names the equilibrium, the method and the mode.
    let text = stdout(&run(&[
        "margin",
        "nominal-reactive",
        "--set",
        "reading=both",
    ]));
    for want in [
        "equilibrium   the nominal run's end",
        "linearised",
        "tau_c ",
        "mode at tau_c",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
}

#[test]
fn a_run_with_delay_reports_its_ratio_to_tau_c() {
    let tmp = tempdir();
    let dir = out(&tmp, "delayed");
    let o = run(&[
        "simulate",
        "nominal-reactive",
        "--set",
        "reading=both",
        "--set",
        "params.tau=0.3",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    let (tau, tau_c, ratio) = (
        s["margin"]["tau"].as_f64().unwrap(),
        s["margin"]["tau_c"].as_f64().unwrap(),
        s["margin"]["ratio"].as_f64().unwrap(),
    );
    assert_eq!(tau, 0.3);
    assert!((ratio - tau / tau_c).abs() < 1e-12);
    assert!(stdout(&o).contains(&format!(
        "delay margin  tau = 0.3 s is {ratio:.2} of the predicted"
    )));
    // Without delay there is no margin to report.
    let dir = out(&tmp, "plain");
    let o = run(&[
        "simulate",
        "nominal-reactive",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(summary(&dir).get("margin").is_none());
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let tmp = tempdir();
    // Two FDA agents at rest at their spacing (ψ = 0 at δ·|N| = 1 m), with r = 1 m:
    // the neighbour leaves under any outward nudge, and the slope drops from 1 to 0.
    let edge = tmp.path().join("edge.csv");
    std::fs::write(
        &edge,
        "id,px,py,pz,vx,vy,vz\n0,0,0,0,0,0,0\n1,1,0,0,0,0,0\n",
    )
    .unwrap();
    let o = run(&[
        "margin",
        "nominal-fda",
        "--agents",
        "2",
        "--set",
        "params.r=1",
        "--equilibrium",
        edge.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "not differentiable at the equilibrium: agent 0's control jumps in its own position x"
        ),
        "{}",
        stderr(&o)
    );
    assert_eq!(stderr(&o).trim().lines().count(), 1);
    // examples/custom_controller.rs filters its command: a law with memory has no
    // linearisation of its inputs alone.
    let o = Command::new(example("custom_controller"))
        .args(["margin", "nominal-fda"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the law keeps state"), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim().lines().count(), 1);
    let cases: [(Vec<&str>, &str); 3] = [
        (
            vec!["margin", "nominal-fda", "--max-delay", "1e9"],
            "--max-delay = 1000000000 s",
        ),
        (
            // A hundred agents in the 10 m cube never settle into one steady flock.
            vec![
                "margin",
                "nominal-fda",
                "--agents",
                "100",
                "--duration",
                "5",
            ],
            "no equilibrium",
        ),
        (
            vec!["margin", "nominal-fda", "--max-delay", "0"],
            "expected a time > 0",
        ),
    ];
    for (args, want) in cases {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(want), "{args:?}: {err}");
        if !want.starts_with("expected") {
            assert_eq!(err.trim().lines().count(), 1, "{err}");
        }
    }
}
