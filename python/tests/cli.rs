//! swarmrt-py's own command line, before any law is loaded: the usage, and the one-line
//! refusals. (Its runs are tested end to end in tests/e2e/python.rs, which finds this
//! binary beside `swarmrt`: an integration test here is also what makes `cargo test
//! --workspace` build it.)

use std::process::Command;

fn swarmrt_py(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_swarmrt-py"))
        .args(args)
        .env_remove("SWARMRT_PY_LAW")
        .output()
        .expect("cannot start swarmrt-py")
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_says_how_to_name_the_law() {
    for args in [&[][..], &["--help"]] {
        let o = swarmrt_py(args);
        assert!(o.status.success());
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            text.contains("Usage: swarmrt-py --law FILE.py[:CLASS] COMMAND"),
            "{text}"
        );
    }
}

#[test]
fn a_command_without_a_law_or_a_law_without_a_file_is_refused_in_one_line() {
    let cases: [(&[&str], &str); 3] = [
        (
            &["simulate", "nominal-fda"],
            "--law FILE.py is required first",
        ),
        (&["--law"], "--law needs a value"),
        (
            &["--law", "/nonexistent/law.py", "simulate"],
            "--law /nonexistent/law.py: no such file",
        ),
    ];
    for (args, says) in cases {
        let o = swarmrt_py(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = stderr(&o);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("swarmrt-py: error: ") && err.contains(says),
            "{args:?}: {err}"
        );
    }
}
