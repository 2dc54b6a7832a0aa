//! A user's own controller with per-agent state, plugged in through the library
//! (examples/custom_controller.rs), runs every command the way `swarmrt` does: the
//! same trajectory in one process and in many, the same files and figures.

use crate::common::*;

use std::path::PathBuf;
use std::process::Command;

fn example() -> PathBuf {
    // cargo builds examples next to the binaries for `cargo test`.
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_swarmrt"));
    bin.parent()
        .unwrap()
        .join("examples")
        .join("custom_controller")
}

fn run_example(args: &[&str]) -> std::process::Output {
    let exe = example();
    assert!(exe.is_file(), "example not built at {}", exe.display());
    Command::new(&exe).args(args).output().unwrap()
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
