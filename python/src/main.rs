//! `swarmrt-py --law FILE.py COMMAND …`: every swarmrt command, mode and tool with a
//! control law written in Python (docs/python.md).
//!
//! Each agent process runs the law in its own embedded CPython, called once per step
//! with whole numpy arrays; every rule of the step (delay queues, noise, rehearsal,
//! catch-up, rejoin, the journal) stays in Rust, so a Python law's runs are as
//! reproducible as a Rust law's. `run` forks the agents from one zygote that has
//! imported the law and numpy already ([`swarmrt_runtime::zygote`]).
//!
//! Its own binary, as `swarmrt-bridge` is: only it links libpython.

use std::ffi::OsString;
use std::process::ExitCode;

use swarmrt_runtime::launch::Launch;

mod fork;
mod law;
mod probe;
mod pylaw;

use law::{Law, LAW_VAR};

const USAGE: &str = "\
swarmrt-py: every swarmrt command with a control law written in Python

Usage: swarmrt-py --law FILE.py[:CLASS] COMMAND [ARGS]...

FILE.py holds a class with a control(self, me, others) method (CLASS names it when
the file has more than one). COMMAND is any of swarmrt's: simulate, run, replay,
sweep, compare, scenario show, ... (see `swarmrt-py --law FILE.py --help` and
docs/python.md).";

fn main() -> ExitCode {
    let mut args: Vec<OsString> = std::env::args_os().collect();
    let spec = match take_law(&mut args) {
        Ok(Some(spec)) => spec,
        Ok(None) => match std::env::var(LAW_VAR) {
            Ok(spec) => spec,
            Err(_) => return usage(&args),
        },
        Err(e) => return refuse(&e),
    };
    let launched = args.get(1).is_some_and(|a| a == "launched");
    let launch = launched.then(Launch::from_env).and_then(Result::ok);
    if matches!(launch, Some(Launch::Clock(_) | Launch::Bridge(_))) {
        // Neither runs the law: no interpreter to start.
        let paper = swarmrt_runtime::engine::default_controller();
        return swarmrt::cli::main_with(paper, args, None);
    }
    let law = match Law::load(&spec) {
        Ok(law) => law,
        Err(e) => return refuse(&e.to_string()),
    };
    let factory = law.factory();
    if launched {
        fork::freeze();
    } else {
        if let Err(e) = probe::probe(&factory, &law.spec) {
            return refuse(&e.to_string());
        }
        // SAFETY: one thread still; every process of a run inherits it.
        unsafe { std::env::set_var(LAW_VAR, &law.spec) };
    }
    swarmrt::cli::main_with(factory, args, Some(fork::fork))
}

/// Takes `--law FILE` (or `--law=FILE`) from the front of the command line.
fn take_law(args: &mut Vec<OsString>) -> Result<Option<String>, String> {
    let Some(first) = args.get(1).and_then(|a| a.to_str()) else {
        return Ok(None);
    };
    let (spec, taken) =
        if let Some(spec) = first.strip_prefix("--law=") {
            (spec.to_string(), 1)
        } else if first == "--law" {
            match args.get(2).and_then(|a| a.to_str()) {
                Some(spec) if !spec.starts_with('-') => (spec.to_string(), 2),
                _ => return Err(
                    "--law needs a value: the Python file of your law (FILE.py or FILE.py:CLASS)"
                        .into(),
                ),
            }
        } else {
            return Ok(None);
        };
    if spec.is_empty() {
        return Err(
            "--law needs a value: the Python file of your law (FILE.py or FILE.py:CLASS)".into(),
        );
    }
    args.drain(1..1 + taken);
    Ok(Some(spec))
}

/// Without `--law`: the usage for `--help` (exit 0), or an error (exit 2).
fn usage(args: &[OsString]) -> ExitCode {
    let asked = args.len() < 2 || args.iter().skip(1).any(|a| a == "--help" || a == "-h");
    if asked {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    refuse("--law FILE.py is required first: the Python file of your law (see `swarmrt-py --help`)")
}

fn refuse(message: &str) -> ExitCode {
    eprintln!("swarmrt-py: error: {message}");
    ExitCode::from(2)
}
