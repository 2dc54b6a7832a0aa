//! `swarmrt-bridge`: the bridge process of one host of a run over several hosts, the
//! only binary that links Zenoh. `swarmrt run --hosts` starts it as
//! `swarmrt-bridge launched <label> <run>` with its launch in the environment, and
//! `swarmrt bridge FLAGS` (by hand, on each other machine) hands over to it the same way.
//!
//! Exit codes: 0 the run ended, 1 the other side was lost or a fault, 2 bad input.

use std::process::ExitCode;

use swarmrt_runtime::launch::{Launch, LAUNCH_VAR};
use swarmrt_runtime::{Error, Result};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        // The run has said why already.
        Err(Error::Reported) => ExitCode::from(1),
        Err(e) => {
            eprintln!("swarmrt: error: {e}");
            ExitCode::from(if matches!(e, Error::Input(_)) { 2 } else { 1 })
        }
    }
}

fn run() -> Result<()> {
    if std::env::args().nth(1).as_deref() != Some("launched") {
        return Err(swarmrt_runtime::InputError::Other(format!(
            "swarmrt-bridge is started by `swarmrt run --hosts K` or `--remote`, or by hand with `swarmrt bridge FLAGS` (see `swarmrt bridge --help`); {LAUNCH_VAR} says what it is to do"
        ))
        .into());
    }
    match Launch::from_env()? {
        Launch::Bridge(b) => swarmrt_bridge::run_bridge(&b.scenario.resolve()?, &b.options),
        other => Err(Error::Fault(format!(
            "swarmrt-bridge runs bridges only, not a {} (start it with `swarmrt`)",
            other.label()
        ))),
    }
}
