//! `swarmrt sweep`: parameter sweeps on the in-process engine, as tables and maps.
//!
//! A spec names a base scenario, one to three axes (any scenario parameter, with listed
//! values or a range), seeds per cell, the metrics, and optionally a reference run per
//! cell and seed (for example the reactive controller against FDA, on the same initial
//! state). Every run goes to the in-process engine, spread over the cores.
//!
//! - [`spec`]: the TOML spec, expanded into validated cells;
//! - [`run`]: every run of every cell, in parallel, each distinct scenario once;
//! - [`predict`]: a delay sweep's predicted critical delay (`swarmrt margin` per cell);
//! - [`output`]: sweep.csv, cells.csv, sweep.md and the figures.

mod load;
pub mod output;
pub(crate) mod params;
pub mod predict;
pub mod run;
pub mod spec;

pub use run::{run, Results};
pub use spec::Sweep;

/// The built-in sweeps: name, what it asks, the spec.
pub const BUILTINS: &[(&str, &str, &str)] = &[
    (
        "delay-noise",
        "tau 0..0.8 s × noise scale 0..1.5, FDA against reactive, default reading and `both`",
        r#"name = "delay-noise"
base = "perturbed-fda"
label = "fda"
seeds = 20
metrics = ["gamma_last5s_mean", "gamma_last5s_mean_ref", "gamma_last5s_mean_diff", "path_length", "path_length_ref"]

[[axis]]
param = "params.tau"
range = { from = 0.0, to = 0.8, count = 9 }

[[axis]]
param = "noise.scale"
range = { from = 0.0, to = 1.5, count = 7 }

[[axis]]
param = "reading"
values = ["default", "both"]

[reference]
label = "reactive"
set = { "params.theta" = 0.0 }
"#,
    ),
    (
        "prediction",
        "theta 0..1 × t_ph 0.25..3 s, nominal: S ratio to reactive and time to gamma >= 0.95",
        r#"name = "prediction"
base = "nominal-fda"
label = "fda"
seeds = 20
metrics = ["path_length_ratio", "t_gamma95"]

[[axis]]
param = "params.theta"
range = { from = 0.0, to = 1.0, count = 11 }

[[axis]]
param = "params.t_ph"
range = { from = 0.25, to = 3.0, count = 12 }

[reference]
label = "reactive"
set = { "params.theta" = 0.0 }
"#,
    ),
    (
        "scale",
        "agents 10..200, nominal and perturbed: gamma and dmin, FDA against reactive",
        r#"name = "scale"
base = "nominal-fda"
label = "fda"
seeds = 10
metrics = ["gamma_last5s_mean", "gamma_last5s_mean_ref", "gamma_last5s_mean_diff", "dmin_run"]

[[axis]]
param = "agents"
values = [10, 20, 50, 100, 200]

[[axis]]
param = "base"
values = ["nominal-fda", "perturbed-fda"]

[reference]
label = "reactive"
set = { "params.theta" = 0.0 }
"#,
    ),
];

/// The spec text of a built-in sweep.
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTINS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, _, t)| *t)
}
