//! A user's own controller, plugged in through the library, runs the same in one
//! process and as one process per agent (examples/custom_controller.rs).

mod common;
use common::*;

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

#[test]
fn custom_controller_runs_in_one_process_and_in_many_alike() {
    let exe = example();
    assert!(exe.is_file(), "example not built at {}", exe.display());
    let tmp = tempdir();
    let one = out(&tmp, "one");
    let many = out(&tmp, "many");
    let run = |args: &[&str]| {
        let o = Command::new(&exe).args(args).output().unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    run(&[
        "simulate",
        "perturbed-fda",
        "--duration",
        "2",
        "--out",
        one.to_str().unwrap(),
    ]);
    run(&[
        "run",
        "perturbed-fda",
        "--duration",
        "2",
        "--out",
        many.to_str().unwrap(),
    ]);
    let a = summary(&one);
    let b = summary(&many);
    assert_eq!(a["trajectory_sha256"], b["trajectory_sha256"]);
    // And it is not the built-in law.
    let builtin = out(&tmp, "builtin");
    assert!(swarmrt()
        .args([
            "simulate",
            "perturbed-fda",
            "--duration",
            "2",
            "--no-plots",
            "--out",
            builtin.to_str().unwrap()
        ])
        .status()
        .unwrap()
        .success());
    assert_ne!(
        a["trajectory_sha256"],
        summary(&builtin)["trajectory_sha256"]
    );
}
