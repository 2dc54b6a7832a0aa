//! A misbehaving controller, for fault tests in the manner of dora's misbehaving nodes:
//! the whole `swarmrt` command line with the paper's law, except that one agent's law
//! misbehaves as `SWARMRT_MISBEHAVE=ID:FORM` says. The faults are a user's law going
//! wrong, so the runtime meets them as it would in a real run; the `swarmrt` binary
//! itself has no test hook.
//!
//! FORM is one of
//! - `late:EVERY:MS`: every EVERY-th step (steps EVERY − 1, 2·EVERY − 1, …) the law
//!   takes MS ms longer (a compute overrun);
//! - `hang:STEP:MS`: at step STEP the law takes MS ms (a hung agent);
//! - `nan:STEP`: from step STEP the law returns NaN (a non-finite state follows);
//! - `exit:STEP`: at step STEP the law ends its process with exit code 3 (a crash);
//! - `nostart`: the law cannot be built for that agent (its constructor panics, as a
//!   law given a bad parameter might), so the agent's process fails at its start.
//!   Every process builds agent 0's law to learn its name, so ID must be 1 or more.
//!
//! ```sh
//! SWARMRT_MISBEHAVE=4:late:10:40 cargo run --release --example misbehaving -- run nominal-fda --duration 2
//! ```

use std::process::ExitCode;
use std::time::Duration;

use swarmrt_agents::{AgentParams, Controller, ControllerFactory, DVec3, Flocking, Perception};

/// The variable that picks the agent and how its law misbehaves.
const VAR: &str = "SWARMRT_MISBEHAVE";

/// How the chosen agent's law misbehaves.
#[derive(Clone, Copy, Debug)]
enum Form {
    Late { every: u64, ms: u64 },
    Hang { at: u64, ms: u64 },
    Nan { at: u64 },
    Exit { at: u64 },
    NoStart,
}

/// `ID:FORM`, as the module documentation lists.
fn parse(s: &str) -> Result<(u32, Form), String> {
    let parts: Vec<&str> = s.split(':').collect();
    let num = |i: usize| parts.get(i).and_then(|p| p.parse::<u64>().ok());
    let id = parts.first().and_then(|p| p.parse::<u32>().ok());
    let form = match (parts.get(1).copied(), parts.len()) {
        (Some("late"), 4) => num(2)
            .zip(num(3))
            .filter(|&(every, _)| every > 0)
            .map(|(every, ms)| Form::Late { every, ms }),
        (Some("hang"), 4) => num(2).zip(num(3)).map(|(at, ms)| Form::Hang { at, ms }),
        (Some("nan"), 3) => num(2).map(|at| Form::Nan { at }),
        (Some("exit"), 3) => num(2).map(|at| Form::Exit { at }),
        (Some("nostart"), 2) if id.is_some_and(|i| i > 0) => Some(Form::NoStart),
        _ => None,
    };
    id.zip(form).ok_or_else(|| {
        format!(
            "{VAR}={s}: expected ID:late:EVERY:MS (EVERY ≥ 1), ID:hang:STEP:MS, ID:nan:STEP, ID:exit:STEP or ID:nostart (ID ≥ 1)"
        )
    })
}

/// The paper's law, wrapped: it misbehaves at the steps `form` names.
struct Misbehaving {
    law: Flocking,
    form: Option<Form>,
}

impl Controller for Misbehaving {
    fn name(&self) -> &str {
        "misbehaving-fda"
    }

    fn control(&mut self, params: &AgentParams, view: &Perception<'_>) -> DVec3 {
        let k = view.step;
        match self.form {
            Some(Form::Late { every, ms }) if k % every == every - 1 => {
                std::thread::sleep(Duration::from_millis(ms))
            }
            Some(Form::Hang { at, ms }) if k == at => std::thread::sleep(Duration::from_millis(ms)),
            Some(Form::Nan { at }) if k >= at => return DVec3::splat(f64::NAN),
            Some(Form::Exit { at }) if k >= at => std::process::exit(3),
            _ => {}
        }
        self.law.control(params, view)
    }
}

fn main() -> ExitCode {
    let chosen = match std::env::var(VAR) {
        Ok(v) => match parse(&v) {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("misbehaving: error: {e}");
                return ExitCode::from(2);
            }
        },
        Err(_) => None,
    };
    swarmrt::cli::main(ControllerFactory::new(move |agent| {
        let form = chosen.filter(|&(id, _)| id == agent).map(|(_, f)| f);
        if let Some(Form::NoStart) = form {
            panic!("the law of agent {agent} cannot be built");
        }
        Box::new(Misbehaving {
            law: Flocking,
            form,
        })
    }))
}
