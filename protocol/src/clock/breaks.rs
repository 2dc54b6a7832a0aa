//! `--break-on`: stop the run at the first step that breaks a rule, as cyclictest's `-b`
//! and rtla's `-T` do, so that the files end at the bad moment and its trace window is
//! there.
//!
//! A rule is `step > DURATION` (a step's latency, tick out → the last live agent's
//! state in, over DURATION) or `misses > N` (more than N late states in all). The core
//! checks a step's latency when the clock measures it, the oldest step still owed an
//! answer at each look at a gather (so a frozen agent's step breaks the rule within a
//! tick of DURATION, not when the agent answers again), and the misses when it counts
//! one; the first break asks the loop to stop, as a stop message would.

use serde::{Deserialize, Serialize};

use super::{ClockCore, Measure};
use crate::event::Event;
use crate::report::Broke;
use crate::time::Nanos;

/// A rule whose first break stops the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BreakOn {
    /// A step whose latency is over `over_ns`.
    Step { over_ns: u64 },
    /// More than `over` late states in all.
    Misses { over: u64 },
}

const FORM: &str =
    "expected 'step > DURATION' (DURATION like 25ms, 500us, 1s) or 'misses > N', with spaces";

impl std::str::FromStr for BreakOn {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split_whitespace().collect();
        let bad = || format!("`{s}`: {FORM}");
        match parts[..] {
            ["step", ">", d] => {
                let (number, scale) = [("ms", 1e6), ("us", 1e3), ("µs", 1e3), ("ns", 1.0)]
                    .iter()
                    .find_map(|(unit, scale)| d.strip_suffix(unit).map(|n| (n, *scale)))
                    .or_else(|| d.strip_suffix('s').map(|n| (n, 1e9)))
                    .ok_or_else(bad)?;
                let ns = number
                    .parse::<f64>()
                    .ok()
                    .map(|v| v * scale)
                    .filter(|ns| ns.is_finite() && *ns >= 1.0 && *ns <= 3600e9)
                    .ok_or_else(|| format!("`{s}`: DURATION must be in [1 ns, 3600 s]"))?;
                Ok(BreakOn::Step {
                    over_ns: ns.round() as u64,
                })
            }
            ["misses", ">", n] => n
                .parse::<u64>()
                .map(|over| BreakOn::Misses { over })
                .map_err(|_| format!("`{s}`: N must be a whole number >= 0")),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for BreakOn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            BreakOn::Step { over_ns } if over_ns % 1_000_000 == 0 => {
                write!(f, "step > {}ms", over_ns / 1_000_000)
            }
            BreakOn::Step { over_ns } => write!(f, "step > {}us", over_ns as f64 / 1e3),
            BreakOn::Misses { over } => write!(f, "misses > {over}"),
        }
    }
}

impl<M: Measure> ClockCore<M> {
    /// Step `step` took `ns`: a break if a step rule says so.
    pub(super) fn check_step_break(&mut self, step: u64, ns: u64, now: Nanos) {
        if let Some(rule @ BreakOn::Step { over_ns }) = self.cfg.break_on {
            if ns > over_ns {
                let why = format!("step {step} took {:.2} ms", ns as f64 / 1e6);
                self.broke(rule, step, why, now);
            }
        }
    }

    /// A step still owed answers `over_ns` after its tick breaks a step rule now: a
    /// frozen agent's step need not end for the run to stop.
    pub(super) fn check_waiting_break(&mut self, now: Nanos) {
        if let Some(rule @ BreakOn::Step { over_ns }) = self.cfg.break_on {
            if let Some((step, published)) = self.ledger.oldest_owed() {
                let waited = now.since(published);
                if waited > over_ns {
                    let why = format!(
                        "step {step} still waited for a state {:.2} ms after its tick",
                        waited as f64 / 1e6
                    );
                    self.broke(rule, step, why, now);
                }
            }
        }
    }

    /// A late state of step `step` was counted: a break if a misses rule says so.
    pub(super) fn check_miss_break(&mut self, step: u64, now: Nanos) {
        if let Some(rule @ BreakOn::Misses { over }) = self.cfg.break_on {
            let misses = self.misses.late_total();
            if misses > over {
                let why = format!("{misses} late states by step {step}");
                self.broke(rule, step, why, now);
            }
        }
    }

    fn broke(&mut self, rule: BreakOn, step: u64, why: String, now: Nanos) {
        if self.broke.is_some() {
            return;
        }
        let b = Broke {
            rule: rule.to_string(),
            step,
            why,
        };
        self.event(
            Event::Break {
                rule: b.rule.clone(),
                step,
                why: b.why.clone(),
            },
            now,
        );
        self.broke = Some(b);
        self.stop_requested = true;
    }

    /// The break that stopped the run, if one did.
    pub fn break_report(&self) -> Option<&Broke> {
        self.broke.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_parse_print_back_and_bad_ones_say_the_form() {
        for (text, rule, shown) in [
            (
                "step > 25ms",
                BreakOn::Step {
                    over_ns: 25_000_000,
                },
                "step > 25ms",
            ),
            (
                "step > 500us",
                BreakOn::Step { over_ns: 500_000 },
                "step > 500us",
            ),
            (
                "step > 1s",
                BreakOn::Step {
                    over_ns: 1_000_000_000,
                },
                "step > 1000ms",
            ),
            ("  misses  >  0 ", BreakOn::Misses { over: 0 }, "misses > 0"),
        ] {
            let parsed: BreakOn = text.parse().unwrap();
            assert_eq!(parsed, rule, "{text}");
            assert_eq!(parsed.to_string(), shown);
            assert_eq!(shown.parse::<BreakOn>().unwrap(), rule);
        }
        for bad in [
            "step>25ms",
            "step > 25",
            "step < 1ms",
            "misses > -1",
            "x > 1",
        ] {
            let e = bad.parse::<BreakOn>().unwrap_err();
            assert!(e.starts_with(&format!("`{bad}`")), "{e}");
            assert!(
                e.contains("expected 'step > DURATION'") || e.contains("must be"),
                "{e}"
            );
        }
        assert!("step > 0ms"
            .parse::<BreakOn>()
            .unwrap_err()
            .contains("[1 ns, 3600 s]"));
    }
}
