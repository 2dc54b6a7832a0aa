//! What a person sees while a multi-process run goes: on a terminal, a progress bar
//! that fits the terminal's width; piped, a plain line every few seconds; and a line
//! for every agent lost.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};
use swarmrt_protocol::supervise::Child;
use swarmrt_protocol::Progress;
use swarmrt_runtime::supervisor::{Observer, Pids};

use crate::output::pid_range;
use swarmrt_runtime::Error;

/// How often a run without a terminal prints its progress line.
pub const PLAIN_EVERY: Duration = Duration::from_secs(5);

/// Where the progress goes.
enum Display {
    /// An indicatif bar on a terminal, and the width its bar is drawn at.
    Bar(ProgressBar, usize),
    /// A plain line every [`PLAIN_EVERY`] (stdout is a pipe or a file).
    Lines { last: Instant },
    /// `--quiet`.
    Nothing,
}

/// The supervisor's observer for `swarmrt run`.
pub struct Bar {
    display: Display,
    steps: u64,
    dt: f64,
    last: Instant,
    /// The run directory (where pids.json is).
    dir: std::path::PathBuf,
}

/// The terminal, three columns narrower than it is. indicatif pads a bar's line to the
/// width it is told; at the full width, the `^C` the terminal echoes after it wraps the
/// line, and the bar can then clear only the second half of it.
#[derive(Debug)]
struct Narrowed(console::Term);

impl TermLike for Narrowed {
    fn width(&self) -> u16 {
        self.0.size().1.saturating_sub(3).max(10)
    }
    fn height(&self) -> u16 {
        self.0.size().0
    }
    fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
        self.0.move_cursor_up(n)
    }
    fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
        self.0.move_cursor_down(n)
    }
    fn move_cursor_right(&self, n: usize) -> std::io::Result<()> {
        self.0.move_cursor_right(n)
    }
    fn move_cursor_left(&self, n: usize) -> std::io::Result<()> {
        self.0.move_cursor_left(n)
    }
    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.0.write_line(s)
    }
    fn write_str(&self, s: &str) -> std::io::Result<()> {
        self.0.write_str(s)
    }
    fn clear_line(&self) -> std::io::Result<()> {
        self.0.clear_line()
    }
    fn flush(&self) -> std::io::Result<()> {
        self.0.flush()
    }
}

/// The width of the terminal on stdout, if it is one.
fn terminal_width() -> Option<usize> {
    let mut ws = libc::winsize {
        ws_row: 0,
        ws_col: 0,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: TIOCGWINSZ fills the struct we pass; nothing else is touched.
    let ok = unsafe { libc::ioctl(libc::STDOUT_FILENO, libc::TIOCGWINSZ, &mut ws) } == 0;
    (ok && ws.ws_col > 0).then_some(ws.ws_col as usize)
}

/// The progress message, as long as `room` characters allow: every figure on a wide
/// terminal, the essentials on a narrow one.
pub fn message(p: &Progress, dt: f64, room: usize) -> String {
    let t = p.step as f64 * dt;
    let worst = p.worst_step_ns as f64 / 1e6;
    let forms = [
        format!(
            "t = {t:.2} s  gamma {:.3}  live {}  misses {}  worst step {worst:.2} ms",
            p.gamma, p.live, p.misses
        ),
        format!(
            "t {t:.1} s  γ {:.2}  live {}  miss {}  worst {worst:.1} ms",
            p.gamma, p.live, p.misses
        ),
        format!("t {t:.1} s  miss {}", p.misses),
        format!("{t:.0} s"),
    ];
    forms
        .into_iter()
        .find(|f| f.chars().count() <= room)
        .unwrap_or_default()
}

impl Bar {
    /// The display for `steps` steps of `dt`: a bar on a terminal, lines when piped,
    /// nothing when `!show`.
    pub fn new(steps: u64, dt: f64, show: bool, dir: &std::path::Path) -> Self {
        let display = if !show {
            Display::Nothing
        } else if std::io::stdout().is_terminal() {
            let target = ProgressDrawTarget::term_like(Box::new(Narrowed(console::Term::stderr())));
            Display::Bar(ProgressBar::with_draw_target(Some(steps), target), 0)
        } else {
            Display::Lines {
                last: Instant::now(),
            }
        };
        Bar {
            display,
            steps,
            dt,
            last: Instant::now(),
            dir: dir.to_path_buf(),
        }
    }

    /// Prints `f` above the bar (or plainly).
    fn say(&self, f: impl FnOnce()) {
        match &self.display {
            Display::Bar(bar, _) => bar.suspend(f),
            _ => f(),
        }
    }
}

impl Observer for Bar {
    fn started(&mut self, pids: &Pids) {
        // Before the first tick, for whoever injects faults by hand (`kill -9 PID`).
        let agents: Vec<u32> = pids.agents.values().copied().collect();
        let ids = match (pids.agents.keys().next(), pids.agents.keys().last()) {
            (Some(a), Some(b)) => format!("{a}..{b}"),
            _ => "none".into(),
        };
        let bridges: Vec<String> = pids
            .bridges
            .iter()
            .map(|(h, p)| format!("{h}:{p}"))
            .collect();
        let bridges = if bridges.is_empty() {
            String::new()
        } else {
            format!(", bridges (host:pid) {}", bridges.join(","))
        };
        self.say(|| {
            println!(
                "  run `{}`: supervisor pid {}, clock pid {}, agents {ids} pids {}{bridges} (id -> pid in {}/pids.json)",
                pids.run,
                pids.supervisor,
                pids.clock,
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
        let (steps, dt) = (self.steps, self.dt);
        match &mut self.display {
            Display::Bar(bar, drawn) => {
                // Never the full width: a line that fills it wraps when the terminal
                // echoes ^C after it, and the bar could not clear its first half.
                let width = terminal_width().unwrap_or(80).saturating_sub(3);
                let bar_width = match width {
                    100.. => 30,
                    70..100 => 20,
                    _ => 10,
                };
                if *drawn != bar_width {
                    *drawn = bar_width;
                    bar.set_style(style(bar_width, "{pos}/{len} {msg}"));
                }
                // The spinner, the brackets and the bar, "pos/len ".
                let fixed = 2 + bar_width + 3 + 2 * steps.to_string().len() + 2;
                bar.set_position(p.step);
                bar.set_message(message(p, dt, width.saturating_sub(fixed)));
            }
            Display::Lines { last } => {
                if last.elapsed() >= PLAIN_EVERY {
                    *last = Instant::now();
                    println!("  step {}/{steps}  {}", p.step, message(p, dt, usize::MAX));
                }
            }
            Display::Nothing => {}
        }
    }

    fn agent_died(&mut self, id: usize, pid: u32, code: i32, respawn: Option<Duration>) {
        let next = match respawn {
            Some(d) => format!("a new process starts in {:.2} s", d.as_secs_f64()),
            None => "the run goes on without it".into(),
        };
        // Printed even without a bar: a lost agent is news.
        let why = swarmrt_runtime::process::sigbus_note(code);
        self.say(|| eprintln!("swarmrt: agent {id} (pid {pid}) exited with {code}{why}; {next}"));
    }

    fn restarted(&mut self, child: Child, pid: u32) {
        let who = match child {
            Child::Agent(id) => format!("agent {id}"),
            Child::Bridge(host) => format!("the bridge of host {host}"),
            Child::Clock => "the clock".into(),
        };
        self.say(|| eprintln!("swarmrt: {who} runs again as pid {pid}"));
    }

    fn bridge_died(&mut self, host: u32, pid: u32, code: i32) {
        let cut = if host == 0 {
            "every other host is cut off from the clock".to_string()
        } else {
            format!("host {host} is cut off")
        };
        self.say(|| {
            eprintln!(
                "swarmrt: the bridge of host {host} (pid {pid}) exited with {code}: {cut} and its agents leave the roster until a new bridge lets them rejoin"
            )
        });
    }

    fn failed(&mut self, failure: &swarmrt_protocol::supervise::Failure) {
        self.say(|| eprintln!("swarmrt: {failure}"));
    }

    fn respawn_failed(&mut self, id: usize, error: &Error) {
        self.say(|| eprintln!("swarmrt: cannot respawn agent {id}: {error}"));
    }

    fn interrupted(&mut self) {
        // Clear the bar at once: the stop takes a moment, and the terminal already
        // echoed ^C onto the bar's line.
        if let Display::Bar(bar, _) = &self.display {
            bar.finish_and_clear();
        }
    }

    fn finished(&mut self) {
        if let Display::Bar(bar, _) = &self.display {
            bar.finish_and_clear();
        }
    }
}

/// A bar counting finished jobs, on a terminal only.
pub fn counter() -> ProgressBar {
    if !std::io::stdout().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    let width = terminal_width().unwrap_or(80);
    bar.set_style(style(
        if width >= 70 { 30 } else { 10 },
        "{pos}/{len} runs, {eta} left",
    ));
    bar
}

/// A bar `width` wide, then `rest`.
fn style(width: usize, rest: &str) -> ProgressStyle {
    ProgressStyle::with_template(&format!("{{spinner}} [{{bar:{width}}}] {rest}"))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_fits_the_room_it_has() {
        let p = Progress {
            step: 612,
            gamma: 0.29451,
            misses: 3,
            worst_step_ns: 2_388_000,
            first_tick_ns: 0,
            live: 10,
            _pad: 0,
        };
        let full = message(&p, 0.02, 200);
        assert_eq!(
            full,
            "t = 12.24 s  gamma 0.295  live 10  misses 3  worst step 2.39 ms"
        );
        for room in [10, 20, 30, 45, 60, 80] {
            let m = message(&p, 0.02, room);
            assert!(m.chars().count() <= room, "{room}: {m}");
            assert!(!m.is_empty(), "{room}");
        }
        assert_eq!(message(&p, 0.02, 2), "");
    }
}
