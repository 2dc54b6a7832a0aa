//! What a person sees while a multi-process run goes: a progress bar on a terminal,
//! nothing otherwise, and a line for every agent lost.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use swarmrt_protocol::Progress;
use swarmrt_runtime::supervisor::{Observer, Pids};

use crate::output::pid_range;
use swarmrt_runtime::Error;

/// A [`ProgressBar`] fed by the supervisor.
pub struct Bar {
    bar: ProgressBar,
    dt: f64,
    last: Instant,
    /// The run directory (where pids.json is).
    dir: std::path::PathBuf,
}

impl Bar {
    /// A bar for `steps` steps of `dt`; hidden unless `show` and stdout is a terminal.
    pub fn new(steps: u64, dt: f64, show: bool, dir: &std::path::Path) -> Self {
        let bar = if show && std::io::stdout().is_terminal() {
            let bar = ProgressBar::new(steps);
            bar.set_style(
                ProgressStyle::with_template("{spinner} [{bar:30}] step {pos}/{len} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar
        } else {
            ProgressBar::hidden()
        };
        Bar {
            bar,
            dt,
            last: Instant::now(),
            dir: dir.to_path_buf(),
        }
    }
}

impl Observer for Bar {
    fn started(&mut self, pids: &Pids) {
        // Before the first tick, for whoever injects faults by hand (`kill -9 PID`).
        let agents: Vec<u32> = pids.agents.values().copied().collect();
        self.bar.suspend(|| {
            println!(
                "  run `{}`: supervisor pid {}, clock pid {}, agents 0..{} pids {} (id -> pid in {}/pids.json)",
                pids.run,
                pids.supervisor,
                pids.clock,
                agents.len().saturating_sub(1),
                pid_range(&agents),
                self.dir.display()
            )
        });
    }

    fn progress(&mut self, p: &Progress) {
        if self.last.elapsed() < Duration::from_millis(50) {
            return;
        }
        self.last = Instant::now();
        self.bar.set_position(p.step);
        self.bar.set_message(format!(
            "t = {:.2} s  gamma {:.3}  live {}  misses {}  worst step {:.2} ms",
            p.step as f64 * self.dt,
            p.gamma,
            p.live,
            p.misses,
            p.worst_step_ns as f64 / 1e6
        ));
    }

    fn agent_lost(&mut self, id: usize, pid: u32, code: i32) {
        // Printed even without a bar: a lost agent is news.
        self.bar.suspend(|| {
            eprintln!(
                "swarmrt: agent {id} (pid {pid}) exited with {code}; the run goes on without it"
            )
        });
    }

    fn respawn_failed(&mut self, id: usize, error: &Error) {
        self.bar
            .suspend(|| eprintln!("swarmrt: cannot respawn agent {id}: {error}"));
    }

    fn finished(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// A bar counting finished jobs, on a terminal only.
pub fn counter() -> ProgressBar {
    if !std::io::stdout().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{bar:30}] {pos}/{len} runs, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}
