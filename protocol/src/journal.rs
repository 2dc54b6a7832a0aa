//! The journal of a run: every input its trajectory depends on that a lockstep run
//! would not have had, so that [`crate::replay`] recomputes the run bit for bit.
//!
//! What an agent computes depends only on the ticks it took and on what they carried.
//! A lockstep run is fully predicted: every agent in the roster takes every tick, and
//! tick k carries every such agent's sample of step k. The journal holds the
//! exceptions, one [`Record`] each, so a clean run's journal is its header and its end:
//!
//! - a tick entry that carried another sample (a stale one, after a deadline miss);
//! - an agent whose flags in the ticks changed (it left or rejoined the roster, its
//!   host was cut off);
//! - ticks an agent in the roster did not take (it overslept them), ticks an agent out
//!   of it took (a respawned process, or a host coming back), and the first tick of
//!   each new process of an agent;
//! - rows whose agents differ from the row before (a kill, a row lost).
//!
//! The format is text, one record per line (docs/model.md, "The journal").

use std::fmt;

/// The journal format this code writes and reads.
pub const FORMAT: u32 = 1;

/// The first word of a journal file.
const MAGIC: &str = "swarmrt-journal";

/// What a journal belongs to: checked before anything is replayed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    pub format: u32,
    /// The digest of the run's scenario (see the clock shell: the run directory's
    /// scenario.toml).
    pub scenario_hash: u64,
    pub seed: u64,
    pub agents: u32,
    /// K, the run's last step.
    pub steps: u64,
}

impl Header {
    pub fn line(&self) -> String {
        format!(
            "{MAGIC} {} scenario={:016x} seed={} agents={} steps={}",
            self.format, self.scenario_hash, self.seed, self.agents, self.steps
        )
    }
}

/// One input of a run that lockstep would not have had.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Record {
    /// Tick `tick`'s entry of `agent` carried its sample of `step` (`None`: no sample),
    /// where lockstep would have carried its sample of `tick` (the agent is in the
    /// roster) or the previous tick's entry (it is not).
    Entry {
        tick: u64,
        agent: u32,
        step: Option<u64>,
    },
    /// From tick `tick` on, `agent`'s entry says it is in the roster (`alive`) and that
    /// its host was cut off (`partitioned`). Before the first such record: alive, not
    /// partitioned.
    Flags {
        tick: u64,
        agent: u32,
        alive: bool,
        partitioned: bool,
    },
    /// `agent`'s process did not take the `count` ticks from `tick`, though it was in
    /// their roster.
    Skip { tick: u64, agent: u32, count: u64 },
    /// `agent`'s process took tick `tick`, though it was not in its roster.
    Take { tick: u64, agent: u32 },
    /// A new process of `agent` (a respawn) took tick `tick` as its first.
    Spawn { tick: u64, agent: u32 },
    /// `agent`'s process took `count` ticks before tick `tick`, after the last take
    /// the clock knew of, and no answer of any reached the clock (a full queue dropped
    /// them): what they carried is not known, so the run cannot be replayed.
    Lost { tick: u64, agent: u32, count: u64 },
    /// From row `step` on, `agent` has a row (`written`) or not. Before the first such
    /// record every agent has one.
    Row {
        step: u64,
        agent: u32,
        written: bool,
    },
    /// The run ended after `ticks` ticks (the stop tick aside) and `rows` rows.
    End { ticks: u64, rows: u64 },
}

impl fmt::Display for Record {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = |x: bool| u8::from(x);
        match *self {
            Record::Entry { tick, agent, step } => match step {
                Some(s) => write!(f, "entry {tick} {agent} {s}"),
                None => write!(f, "entry {tick} {agent} -"),
            },
            Record::Flags {
                tick,
                agent,
                alive,
                partitioned,
            } => write!(f, "flags {tick} {agent} {} {}", b(alive), b(partitioned)),
            Record::Skip { tick, agent, count } => write!(f, "skip {tick} {agent} {count}"),
            Record::Take { tick, agent } => write!(f, "take {tick} {agent}"),
            Record::Spawn { tick, agent } => write!(f, "spawn {tick} {agent}"),
            Record::Lost { tick, agent, count } => write!(f, "lost {tick} {agent} {count}"),
            Record::Row {
                step,
                agent,
                written,
            } => write!(f, "row {step} {agent} {}", b(written)),
            Record::End { ticks, rows } => write!(f, "end {ticks} {rows}"),
        }
    }
}

/// Why a journal cannot be replayed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum JournalError {
    #[error("not a swarmrt journal (its first line must start with `{MAGIC}`)")]
    NotAJournal,
    #[error("journal format {found}; this swarmrt reads format {FORMAT}")]
    Format { found: u32 },
    #[error("line {line}: {what}")]
    Line { line: usize, what: String },
    #[error("truncated: no `end` line (the run's clock did not finish writing it)")]
    Truncated,
    #[error("line {line}: agent {agent} is not one of the run's {agents} agents")]
    Agent {
        line: usize,
        agent: u32,
        agents: u32,
    },
    #[error("line {line}: step {step} is past the run's last step {steps}")]
    Step { line: usize, step: u64, steps: u64 },
}

/// A whole journal, read back.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Journal {
    pub header: Header,
    /// Every record but the end, in file order.
    pub records: Vec<Record>,
    /// Ticks run (the stop tick aside) and rows written.
    pub ticks: u64,
    pub rows: u64,
}

impl Journal {
    /// Parses a journal file's text.
    pub fn parse(text: &str) -> Result<Journal, JournalError> {
        let mut lines = text.lines().enumerate();
        let header = match lines.next() {
            Some((_, first)) => parse_header(first)?,
            None => return Err(JournalError::NotAJournal),
        };
        let mut records = Vec::new();
        let mut end = None;
        for (i, line) in lines {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            if end.is_some() {
                return Err(JournalError::Line {
                    line: line_no,
                    what: "a record after the `end` line".into(),
                });
            }
            let r = parse_record(line).map_err(|what| JournalError::Line {
                line: line_no,
                what,
            })?;
            check(&header, &r, line_no)?;
            match r {
                Record::End { ticks, rows } => end = Some((ticks, rows)),
                r => records.push(r),
            }
        }
        let (ticks, rows) = end.ok_or(JournalError::Truncated)?;
        Ok(Journal {
            header,
            records,
            ticks,
            rows,
        })
    }

    /// The whole file's text.
    pub fn to_text(&self) -> String {
        let mut out = self.header.line();
        out.push('\n');
        for r in &self.records {
            out.push_str(&r.to_string());
            out.push('\n');
        }
        let end = Record::End {
            ticks: self.ticks,
            rows: self.rows,
        };
        out.push_str(&end.to_string());
        out.push('\n');
        out
    }
}

fn parse_header(line: &str) -> Result<Header, JournalError> {
    let mut words = line.split_whitespace();
    if words.next() != Some(MAGIC) {
        return Err(JournalError::NotAJournal);
    }
    let bad = |what: &str| JournalError::Line {
        line: 1,
        what: what.to_string(),
    };
    let format: u32 = words
        .next()
        .and_then(|w| w.parse().ok())
        .ok_or_else(|| bad("the format version must follow `swarmrt-journal`"))?;
    if format != FORMAT {
        return Err(JournalError::Format { found: format });
    }
    let mut field = |name: &str| -> Result<&str, JournalError> {
        let w = words
            .next()
            .ok_or_else(|| bad(&format!("`{name}=` is missing")))?;
        w.strip_prefix(name)
            .and_then(|w| w.strip_prefix('='))
            .ok_or_else(|| bad(&format!("expected `{name}=`, found `{w}`")))
    };
    let hash = field("scenario")?;
    let scenario_hash = u64::from_str_radix(hash, 16)
        .map_err(|_| bad("`scenario=` must be 16 hexadecimal digits"))?;
    let number = |w: &str, name: &str| {
        w.parse::<u64>()
            .map_err(|_| bad(&format!("`{name}=` must be a whole number")))
    };
    let seed = number(field("seed")?, "seed")?;
    let agents = number(field("agents")?, "agents")?;
    let steps = number(field("steps")?, "steps")?;
    Ok(Header {
        format,
        scenario_hash,
        seed,
        agents: u32::try_from(agents).map_err(|_| bad("`agents=` is too large"))?,
        steps,
    })
}

/// The record kinds, as an error names them.
const KINDS: &str = "expected entry, flags, skip, take, spawn, lost, row or end";

fn parse_record(line: &str) -> Result<Record, String> {
    let mut words = line.split_whitespace();
    let kind = words.next().ok_or("an empty record")?;
    let w = Words {
        line,
        kind,
        args: words.collect(),
    };
    let arity = match kind {
        "take" | "spawn" | "end" => 2,
        "entry" | "skip" | "lost" | "row" => 3,
        "flags" => 4,
        other => return Err(format!("unknown record `{other}` ({KINDS})")),
    };
    w.want(arity)?;
    let (tick, agent) = (|| w.num(0), || w.agent(1));
    Ok(match kind {
        "entry" => Record::Entry {
            tick: tick()?,
            agent: agent()?,
            step: match w.args[2] {
                "-" => None,
                _ => Some(w.num(2)?),
            },
        },
        "flags" => Record::Flags {
            tick: tick()?,
            agent: agent()?,
            alive: w.flag(2)?,
            partitioned: w.flag(3)?,
        },
        "skip" => Record::Skip {
            tick: tick()?,
            agent: agent()?,
            count: w.num(2)?,
        },
        "take" => Record::Take {
            tick: tick()?,
            agent: agent()?,
        },
        "spawn" => Record::Spawn {
            tick: tick()?,
            agent: agent()?,
        },
        "lost" => Record::Lost {
            tick: tick()?,
            agent: agent()?,
            count: w.num(2)?,
        },
        "row" => Record::Row {
            step: w.num(0)?,
            agent: agent()?,
            written: w.flag(2)?,
        },
        _ => Record::End {
            ticks: w.num(0)?,
            rows: w.num(1)?,
        },
    })
}

/// A record's words after its kind, read with the line at hand for the errors.
struct Words<'a> {
    line: &'a str,
    kind: &'a str,
    args: Vec<&'a str>,
}

impl Words<'_> {
    fn want(&self, n: usize) -> Result<(), String> {
        if self.args.len() == n {
            return Ok(());
        }
        Err(format!(
            "`{}` takes {n} numbers, found {}: `{}`",
            self.kind,
            self.args.len(),
            self.line
        ))
    }

    fn num(&self, i: usize) -> Result<u64, String> {
        self.args[i].parse().map_err(|_| {
            format!(
                "`{}` is not a whole number in `{}`",
                self.args[i], self.line
            )
        })
    }

    fn agent(&self, i: usize) -> Result<u32, String> {
        u32::try_from(self.num(i)?).map_err(|_| format!("agent `{}` is too large", self.args[i]))
    }

    fn flag(&self, i: usize) -> Result<bool, String> {
        match self.args[i] {
            "0" => Ok(false),
            "1" => Ok(true),
            w => Err(format!("`{w}` must be 0 or 1 in `{}`", self.line)),
        }
    }
}

/// A record must name one of the run's agents and a step of the run.
fn check(h: &Header, r: &Record, line: usize) -> Result<(), JournalError> {
    let (step, agent) = match *r {
        Record::Entry { tick, agent, .. }
        | Record::Flags { tick, agent, .. }
        | Record::Take { tick, agent }
        | Record::Spawn { tick, agent }
        | Record::Lost { tick, agent, .. } => (tick, Some(agent)),
        Record::Skip { tick, agent, count } => (tick.saturating_add(count.max(1) - 1), Some(agent)),
        Record::Row { step, agent, .. } => (step, Some(agent)),
        Record::End { ticks, rows } => (ticks.max(rows).saturating_sub(1), None),
    };
    if let Some(agent) = agent.filter(|&a| a >= h.agents) {
        return Err(JournalError::Agent {
            line,
            agent,
            agents: h.agents,
        });
    }
    if step > h.steps {
        return Err(JournalError::Step {
            line,
            step,
            steps: h.steps,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn journal() -> Journal {
        Journal {
            header: Header {
                format: FORMAT,
                scenario_hash: 0xfeed_0000_beef_0001,
                seed: 7,
                agents: 4,
                steps: 100,
            },
            records: vec![
                Record::Entry {
                    tick: 12,
                    agent: 3,
                    step: Some(11),
                },
                Record::Entry {
                    tick: 13,
                    agent: 0,
                    step: None,
                },
                Record::Flags {
                    tick: 20,
                    agent: 1,
                    alive: false,
                    partitioned: true,
                },
                Record::Skip {
                    tick: 12,
                    agent: 3,
                    count: 2,
                },
                Record::Take { tick: 30, agent: 1 },
                Record::Spawn { tick: 31, agent: 2 },
                Record::Lost {
                    tick: 40,
                    agent: 3,
                    count: 2,
                },
                Record::Row {
                    step: 20,
                    agent: 1,
                    written: false,
                },
            ],
            ticks: 101,
            rows: 101,
        }
    }

    #[test]
    fn a_journal_reads_back_what_was_written() {
        let j = journal();
        let text = j.to_text();
        assert!(text.starts_with("swarmrt-journal 1 scenario=feed0000beef0001 seed=7"));
        assert_eq!(Journal::parse(&text).unwrap(), j);
    }

    #[test]
    fn a_damaged_journal_is_refused_with_its_line() {
        let text = journal().to_text();
        let cut = &text[..text.rfind("end").unwrap()];
        assert_eq!(Journal::parse(cut), Err(JournalError::Truncated));
        let other = text.replacen("journal 1", "journal 9", 1);
        assert_eq!(
            Journal::parse(&other),
            Err(JournalError::Format { found: 9 })
        );
        assert_eq!(
            Journal::parse("step,t,id\n"),
            Err(JournalError::NotAJournal)
        );
        let e = Journal::parse(&text.replace("take 30 1", "take 30 9")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 6: agent 9 is not one of the run's 4 agents"
        );
        let e = Journal::parse(&text.replace("skip 12 3 2", "skip 12 3 x")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("line 5: `x` is not a whole number"),
            "{e}"
        );
        let e = Journal::parse(&text.replace("row 20 1 0", "row 200 1 0")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 9: step 200 is past the run's last step 100"
        );
        let e = Journal::parse(&format!("{text}entry 1 1 1\n")).unwrap_err();
        assert!(e.to_string().contains("after the `end` line"), "{e}");
    }
}
