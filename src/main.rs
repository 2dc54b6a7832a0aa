//! The `swarmrt` command line, with the paper's controller.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (scenario, flag, file), 130 a
//! run interrupted.

use std::process::ExitCode;

fn main() -> ExitCode {
    swarmrt::cli::main(swarmrt_runtime::engine::default_controller())
}
