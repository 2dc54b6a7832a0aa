//! The clock's side of `swarmrt run --live`: serves the run's page on the listening
//! socket the supervisor bound and handed down ([`ClockOptions::live_fd`]), fed by the
//! recorder thread ([`swarmrt_view::live`]).

use std::net::TcpListener;
use std::os::fd::FromRawFd;
use std::time::Duration;

use swarmrt_scenario::Scenario;
pub use swarmrt_view::live::Live;
use swarmrt_view::live::LiveTap;
use swarmrt_view::run::{LiveRun, Meta};

use crate::error::{Error, Result};
use crate::options::ClockOptions;

/// How long the clock waits, after the run's end, for the browsers to receive the
/// rest of the run: the end of a run is never held up longer than this by a browser.
pub const END_PATIENCE: Duration = Duration::from_secs(2);

/// The live server of this clock, if it is to have one, and its tap for the recorder.
pub fn start(scenario: &Scenario, opts: &ClockOptions) -> Result<Option<(Live, LiveTap)>> {
    let Some(fd) = opts.live_fd else {
        return Ok(None);
    };
    // SAFETY: the supervisor bound this socket and kept it open across the exec for
    // this process; nothing else here owns fd `fd`.
    let listener = unsafe { TcpListener::from_raw_fd(fd) };
    let name = opts
        .out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let engine = format!("run {}", opts.mode.name());
    let meta = Meta::live(LiveRun {
        name: &name,
        engine: &engine,
        controller: &opts.controller,
        agents: scenario.agents,
        steps: scenario.steps() as usize + 1,
        dt: scenario.dt,
        r: scenario.params.r,
        budget_ms: opts
            .settings
            .budget
            .map_or(scenario.dt * 1e3, |b| b.as_secs_f64() * 1e3),
        scenario: std::fs::read_to_string(opts.out.join("scenario.toml")).unwrap_or_default(),
    });
    Live::start(listener, &meta)
        .map(Some)
        .map_err(|e| Error::Fault(e.to_string()))
}
