//! The `swarmrt` command line: the edge where errors become messages and exit codes.
//!
//! Exit codes: 0 success, 1 a run failed, 2 bad input (scenario, flag, file).

mod cli;

use std::process::ExitCode;

use swarmrt_runtime::{Error, InputError};

fn main() -> ExitCode {
    // Piped into `head`: end quietly, as Unix tools do, instead of panicking on EPIPE.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    match cli::main() {
        Ok(code) => code,
        Err(e) if matches!(e.downcast_ref::<Error>(), Some(Error::Reported)) => ExitCode::from(1),
        Err(e) => {
            eprintln!("swarmrt: error: {}", message(&e));
            if is_input_error(&e) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn is_input_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<InputError>().is_some()
            || matches!(c.downcast_ref::<Error>(), Some(Error::Input(_)))
            || matches!(
                c.downcast_ref::<swarmrt_figures::Error>(),
                Some(swarmrt_figures::Error::Input(_))
            )
    })
}

/// The error and its causes on one line, each cause once: an error that already shows
/// its source in its own text is not followed by that source again.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
    }
    out
}
