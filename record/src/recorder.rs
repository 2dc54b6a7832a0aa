//! The recorder thread: metrics and file I/O off the stepping thread.
//!
//! Whoever steps (the engine, or the clock process) hands each step's frames to a
//! crossbeam channel and goes on; a writer thread computes the metrics and writes the
//! run files. The step loop never touches the disk.

use std::thread::JoinHandle;

use std::cell::RefCell;
use std::sync::{Arc, OnceLock};

use crossbeam::channel::{bounded, Receiver, Sender};

use crate::event::EventRecord;
use crate::files::{RunEnd, RunWriter};
use crate::journal::JournalWriter;
use crate::metrics::{AgentRow, StepMetrics};
use crate::misses::{Miss, MissWriter};
use crate::plotted::Plotted;
use crate::summary::Summary;
use crate::tap::Tap;
use crate::timeline::{Timeline, TimelineStep, TraceWindow};
use swarmrt_protocol::journal::{Header, Record};

/// What the writer thread reports back for each recorded step (for progress displays).
#[derive(Clone, Copy, Debug)]
pub struct StepRecorded {
    pub step: u64,
    pub metrics: StepMetrics,
}

enum Msg {
    Step(u64, Vec<AgentRow>),
    Event(EventRecord),
    /// Open misses.csv (a realtime run has one, even with no row).
    MissesFile,
    Miss(Miss),
    /// Keep a trace of this window of the run (trace.json).
    Timeline(TraceWindow),
    TimelineStep(TimelineStep),
    TimelineEnd(u64),
    /// The machine stood still (the probe): (start, end) ns.
    Stall(u64, u64),
    /// Open journal.txt with this header.
    JournalFile(Header),
    Journal(Record),
    /// Messages held by [`Recorder::holding`], in their order.
    Batch(Vec<Msg>),
}

/// The most messages a holding recorder keeps before it sends them anyway.
const HOLD_MAX: usize = 4096;

/// A [`RunWriter`] running on its own thread.
pub struct Recorder {
    tx: Option<Sender<Msg>>,
    handle: Option<JoinHandle<(RunWriter, std::io::Result<()>)>>,
    recorded: Receiver<StepRecorded>,
    /// The first write error, naming its file, as soon as it happens.
    failed: Arc<OnceLock<String>>,
    /// Messages not yet sent, when holding ([`Recorder::holding`]).
    held: Option<RefCell<Vec<Msg>>>,
}

impl Recorder {
    /// Starts the writer thread. Up to `depth` steps may be queued before `step` blocks
    /// (back-pressure rather than unbounded memory).
    pub fn spawn(writer: RunWriter, depth: usize) -> Self {
        Self::spawn_tapped(writer, depth, None)
    }

    /// [`spawn`](Self::spawn), with `tap` told of everything written.
    pub fn spawn_tapped(mut writer: RunWriter, depth: usize, tap: Option<Box<dyn Tap>>) -> Self {
        let (tx, rx) = bounded::<Msg>(depth);
        let (rec_tx, recorded) = bounded::<StepRecorded>(1024);
        let failed = Arc::new(OnceLock::new());
        let fail = failed.clone();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let result = Self::work(&mut writer, rx, rec_tx, tap);
                if let Err(e) = &result {
                    let _ = fail.set(e.to_string());
                }
                (writer, result)
            })
            .ok();
        Recorder {
            tx: Some(tx),
            handle,
            recorded,
            failed,
            held: None,
        }
    }

    /// Holds the messages until [`flush`](Self::flush), and sends them as one. A clock
    /// that sends a miss record as each late state comes hands the channel hundreds of
    /// messages a step when a step is late for every agent; one at a time, a full
    /// channel woke the writer thread for each, and the clock spun in the send, on a
    /// CPU the agents needed to catch up.
    pub fn holding(mut self) -> Self {
        self.held = Some(RefCell::new(Vec::new()));
        self
    }

    /// Sends what is held, if anything (a recorder that does not hold has nothing).
    pub fn flush(&self) -> bool {
        let Some(held) = &self.held else {
            return true;
        };
        let batch = std::mem::take(&mut *held.borrow_mut());
        batch.is_empty() || self.send_now(Msg::Batch(batch))
    }

    /// The writer thread's loop.
    fn work(
        writer: &mut RunWriter,
        rx: Receiver<Msg>,
        rec_tx: Sender<StepRecorded>,
        tap: Option<Box<dyn Tap>>,
    ) -> std::io::Result<()> {
        let mut files = Files {
            // events.jsonl is always there, empty when nothing happened.
            events: Some(Self::events_file(writer.dir())?),
            misses: None,
            timeline: None,
            journal: None,
            dt: writer.dt(),
            writer,
            rec_tx,
            tap,
        };
        for msg in rx {
            files.handle(msg)?;
        }
        files.close()
    }

    /// The first write error (it names the file), once the writer has failed.
    pub fn error(&self) -> Option<String> {
        self.failed.get().cloned()
    }

    fn events_file(dir: &std::path::Path) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
        let path = dir.join("events.jsonl");
        std::fs::File::create(&path)
            .map(std::io::BufWriter::new)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
    }

    /// Queues step `step`. Fails only if the writer thread has stopped (an I/O error,
    /// reported by [`finish`](Self::finish)).
    pub fn step(&self, step: u64, frames: Vec<AgentRow>) -> bool {
        self.send(Msg::Step(step, frames))
    }

    /// Queues one line of events.jsonl.
    pub fn event(&self, event: EventRecord) -> bool {
        self.send(Msg::Event(event))
    }

    /// Opens misses.csv, so that a realtime run has one even when nothing was late.
    pub fn misses_file(&self) -> bool {
        self.send(Msg::MissesFile)
    }

    /// Queues one row of misses.csv.
    pub fn miss(&self, miss: Miss) -> bool {
        self.send(Msg::Miss(miss))
    }

    /// Opens journal.txt with `header`: the records sent after go to it.
    pub fn journal_file(&self, header: Header) -> bool {
        self.send(Msg::JournalFile(header))
    }

    /// Queues one line of journal.txt.
    pub fn journal(&self, r: Record) -> bool {
        self.send(Msg::Journal(r))
    }

    /// Keeps a trace of `window` of the run, written as trace.json at the end.
    pub fn timeline(&self, window: TraceWindow) -> bool {
        self.send(Msg::Timeline(window))
    }

    /// One step's gather, for the trace.
    pub fn timeline_step(&self, step: TimelineStep) -> bool {
        self.send(Msg::TimelineStep(step))
    }

    /// The run stopped at `ended_ns`, for the trace.
    pub fn timeline_end(&self, ended_ns: u64) -> bool {
        self.send(Msg::TimelineEnd(ended_ns))
    }

    /// The machine stood still from `start` to `end` (ns), for the trace.
    pub fn stall(&self, start: u64, end: u64) -> bool {
        self.send(Msg::Stall(start, end))
    }

    fn send(&self, msg: Msg) -> bool {
        match &self.held {
            Some(held) => {
                let full = {
                    let mut held = held.borrow_mut();
                    held.push(msg);
                    held.len() >= HOLD_MAX
                };
                // Held, and sent once there are many: memory stays bounded.
                !full || self.flush()
            }
            None => self.send_now(msg),
        }
    }

    fn send_now(&self, msg: Msg) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(msg).is_ok())
    }

    /// Steps recorded since the last call (newest last).
    pub fn recorded(&self) -> impl Iterator<Item = StepRecorded> + '_ {
        self.recorded.try_iter()
    }

    /// Drains the queue, then writes summary.json. After a write error the summary is
    /// still written, with the error as its `fault`, and the error is returned.
    pub fn finish(self, end: RunEnd) -> std::io::Result<Summary> {
        self.finish_plotted(end).map(|(summary, _)| summary)
    }

    /// [`Recorder::finish`], also handing back the writer's [`Plotted`] if it kept one.
    pub fn finish_plotted(
        mut self,
        mut end: RunEnd,
    ) -> std::io::Result<(Summary, Option<Plotted>)> {
        let (mut writer, result) = self.join()?;
        if let Err(e) = &result {
            end.completed = false;
            end.fault = Some(format!("cannot write the run files: {e}"));
        }
        let plotted = writer.take_plotted();
        let summary = writer.finish(end)?;
        result.map(|_| (summary, plotted))
    }

    /// Sends what is held, drains the queue and returns the writer with how its
    /// writing went.
    fn join(&mut self) -> std::io::Result<(RunWriter, std::io::Result<()>)> {
        self.flush();
        drop(self.tx.take());
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| std::io::Error::other("recorder thread panicked")),
            None => Err(std::io::Error::other("cannot start the recorder thread")),
        }
    }
}

/// The writer thread's files, open or not yet.
struct Files<'a> {
    writer: &'a mut RunWriter,
    rec_tx: Sender<StepRecorded>,
    events: Option<std::io::BufWriter<std::fs::File>>,
    misses: Option<MissWriter>,
    timeline: Option<Timeline>,
    journal: Option<JournalWriter>,
    dt: f64,
    tap: Option<Box<dyn Tap>>,
}

impl Files<'_> {
    fn handle(&mut self, msg: Msg) -> std::io::Result<()> {
        match msg {
            Msg::JournalFile(header) => {
                self.journal = Some(JournalWriter::create(self.writer.dir(), &header)?)
            }
            Msg::Journal(r) => {
                if let Some(j) = self.journal.as_mut() {
                    j.write(&r)?;
                }
                if let Some(tap) = self.tap.as_mut() {
                    tap.journal(&r);
                }
            }
            Msg::Timeline(window) => self.timeline = Some(Timeline::new(window, self.dt)),
            Msg::TimelineStep(s) => {
                if let Some(t) = self.timeline.as_mut() {
                    t.step(s);
                }
            }
            Msg::TimelineEnd(ns) => {
                if let Some(t) = self.timeline.as_mut() {
                    t.end(ns);
                }
            }
            Msg::Stall(start, end) => {
                if let Some(t) = self.timeline.as_mut() {
                    t.stall(start, end);
                }
            }
            Msg::Step(step, frames) => {
                let metrics = self.writer.step(step, &frames)?;
                if let Some(tap) = self.tap.as_mut() {
                    tap.step(step, &frames, &metrics);
                }
                // A full progress queue only means nobody is looking.
                let _ = self.rec_tx.try_send(StepRecorded { step, metrics });
            }
            Msg::Event(event) => self.event(&event)?,
            Msg::Batch(msgs) => {
                for m in msgs {
                    self.handle(m)?;
                }
            }
            Msg::MissesFile => {
                if self.misses.is_none() {
                    self.misses = Some(MissWriter::create(self.writer.dir(), self.dt)?);
                }
            }
            Msg::Miss(m) => self.miss(&m)?,
        }
        Ok(())
    }

    /// An event: on the timeline, a line of events.jsonl (opened at the first), the tap.
    fn event(&mut self, event: &EventRecord) -> std::io::Result<()> {
        if let Some(t) = self.timeline.as_mut() {
            t.event(event);
        }
        if self.events.is_none() {
            self.events = Some(Recorder::events_file(self.writer.dir())?);
        }
        if let Some(w) = self.events.as_mut() {
            use std::io::Write;
            let path = self.writer.dir().join("events.jsonl");
            let named = |e: std::io::Error| {
                std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
            };
            writeln!(w, "{}", crate::event::to_line(event)).map_err(named)?;
            w.flush().map_err(named)?;
        }
        if let Some(tap) = self.tap.as_mut() {
            tap.event(event);
        }
        Ok(())
    }

    /// A late state: a row of misses.csv (opened at the first), on the timeline, the tap.
    fn miss(&mut self, m: &Miss) -> std::io::Result<()> {
        if self.misses.is_none() {
            self.misses = Some(MissWriter::create(self.writer.dir(), self.dt)?);
        }
        if let Some(w) = self.misses.as_mut() {
            w.write(m)?;
        }
        if let Some(t) = self.timeline.as_mut() {
            t.miss(m);
        }
        if let Some(tap) = self.tap.as_mut() {
            tap.miss(m);
        }
        Ok(())
    }

    fn close(self) -> std::io::Result<()> {
        if let Some(mut w) = self.misses {
            w.flush()?;
        }
        if let Some(mut j) = self.journal {
            j.flush()?;
        }
        if let Some(t) = self.timeline {
            t.write(self.writer.dir(), std::process::id())?;
        }
        Ok(())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Event;
    use crate::misses::{Cause, MissKind};
    use swarmrt_scenario::Scenario;

    fn miss(step: u64, agent: usize) -> Miss {
        Miss {
            kind: MissKind::State,
            step,
            agent,
            late_ns: 1_000_000 + agent as u64,
            parts: None,
            cpu: Some(1),
            stall_ns: 0,
            cause: Cause::LateWake,
        }
    }

    /// The run files of one recorder fed the same messages, with `flush` between steps.
    fn record(holding: bool, dir: &std::path::Path) -> (String, String) {
        let s = Scenario::builtin("nominal-fda").unwrap();
        let initial = swarmrt_scenario::init::initial_state(&s).unwrap();
        let mut r = Recorder::spawn(RunWriter::create(dir, &s, &initial).unwrap(), 4);
        if holding {
            r = r.holding();
        }
        assert!(r.misses_file());
        for step in 0..20 {
            for agent in 0..s.agents {
                assert!(r.miss(miss(step, agent)));
            }
            let kill = Event::Kill {
                agent: 3,
                pid: 9,
                step,
            };
            assert!(r.event(EventRecord::new(kill, s.dt, step)));
            assert!(r.flush());
        }
        // Held and never flushed: finish sends it.
        assert!(r.miss(miss(20, 0)));
        r.finish(RunEnd {
            engine: "test".into(),
            controller: "fda".into(),
            completed: true,
            process: None,
            fault: None,
        })
        .unwrap();
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
        (read("misses.csv"), read("events.jsonl"))
    }

    #[test]
    fn a_holding_recorder_writes_what_one_that_sends_at_once_writes() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let (held, sent) = (record(true, a.path()), record(false, b.path()));
        assert_eq!(held, sent);
        assert_eq!(held.0.lines().count(), 1 + 20 * 10 + 1, "{}", held.0);
        assert_eq!(held.1.lines().count(), 20);
    }

    #[test]
    fn a_holding_recorder_sends_once_it_holds_many() {
        let s = Scenario::builtin("nominal-fda").unwrap();
        let initial = swarmrt_scenario::init::initial_state(&s).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let r = Recorder::spawn(RunWriter::create(dir.path(), &s, &initial).unwrap(), 4).holding();
        for k in 0..(HOLD_MAX as u64 * 3 + 7) {
            assert!(r.miss(miss(k, 0)));
        }
        let held = r.held.as_ref().map_or(0, |h| h.borrow().len());
        assert_eq!(held, 7, "held messages are bounded");
    }
}
