//! The recorder thread: metrics and file I/O off the stepping thread.
//!
//! Whoever steps (the engine, or the clock process) hands each step's frames to a
//! crossbeam channel and goes on; a writer thread computes the metrics and writes the
//! run files. The step loop never touches the disk.

use std::thread::JoinHandle;

use std::sync::{Arc, OnceLock};

use crossbeam::channel::{bounded, Receiver, Sender};

use crate::event::EventRecord;
use crate::files::{RunEnd, RunWriter};
use crate::journal::JournalWriter;
use crate::metrics::{AgentFrame, StepMetrics};
use crate::misses::{Miss, MissWriter};
use crate::plotted::Plotted;
use crate::summary::Summary;
use crate::timeline::{Timeline, TraceWindow};
use swarmrt_protocol::journal::{Header, Record};
use swarmrt_protocol::Answer;

/// What the writer thread reports back for each recorded step (for progress displays).
#[derive(Clone, Copy, Debug)]
pub struct Recorded {
    pub step: u64,
    pub metrics: StepMetrics,
}

enum Msg {
    Step(u64, Vec<AgentFrame>),
    Event(EventRecord),
    /// Open misses.csv (a realtime run has one, even with no row).
    MissesFile,
    Miss(Miss),
    /// Keep a trace of this window of the run (trace.json).
    Timeline(TraceWindow),
    TimelineStep(u64, u64, u32, Vec<Answer>),
    /// The machine stood still (the probe): (start, end) ns.
    Stall(u64, u64),
    /// Open journal.txt with this header.
    JournalFile(Header),
    Journal(Record),
}

/// A [`RunWriter`] running on its own thread.
pub struct Recorder {
    tx: Option<Sender<Msg>>,
    handle: Option<JoinHandle<(RunWriter, std::io::Result<()>)>>,
    recorded: Receiver<Recorded>,
    /// The first write error, naming its file, as soon as it happens.
    failed: Arc<OnceLock<String>>,
}

impl Recorder {
    /// Starts the writer thread. Up to `depth` steps may be queued before `step` blocks
    /// (back-pressure rather than unbounded memory).
    pub fn spawn(mut writer: RunWriter, depth: usize) -> Self {
        let (tx, rx) = bounded::<Msg>(depth);
        let (rec_tx, recorded) = bounded::<Recorded>(1024);
        let failed = Arc::new(OnceLock::new());
        let fail = failed.clone();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let result = Self::work(&mut writer, rx, rec_tx);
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
        }
    }

    /// The writer thread's loop.
    fn work(
        writer: &mut RunWriter,
        rx: Receiver<Msg>,
        rec_tx: Sender<Recorded>,
    ) -> std::io::Result<()> {
        // events.jsonl is always there, empty when nothing happened.
        let mut events = Some(Self::events_file(writer.dir())?);
        let mut misses: Option<MissWriter> = None;
        let mut timeline: Option<Timeline> = None;
        let mut journal: Option<JournalWriter> = None;
        let dt = writer.dt();
        for msg in rx {
            match msg {
                Msg::JournalFile(header) => {
                    journal = Some(JournalWriter::create(writer.dir(), &header)?)
                }
                Msg::Journal(r) => {
                    if let Some(j) = journal.as_mut() {
                        j.write(&r)?;
                    }
                }
                Msg::Timeline(window) => timeline = Some(Timeline::new(window, dt)),
                Msg::TimelineStep(step, published, expected, answers) => {
                    if let Some(t) = timeline.as_mut() {
                        t.step(step, published, expected, answers);
                    }
                }
                Msg::Stall(start, end) => {
                    if let Some(t) = timeline.as_mut() {
                        t.stall(start, end);
                    }
                }
                Msg::Step(step, frames) => {
                    let metrics = writer.step(step, &frames)?;
                    // A full progress queue only means nobody is looking.
                    let _ = rec_tx.try_send(Recorded { step, metrics });
                }
                Msg::Event(event) => {
                    if let Some(t) = timeline.as_mut() {
                        t.event(&event);
                    }
                    if events.is_none() {
                        events = Some(Self::events_file(writer.dir())?);
                    }
                    if let Some(w) = events.as_mut() {
                        use std::io::Write;
                        let path = writer.dir().join("events.jsonl");
                        let named = |e: std::io::Error| {
                            std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
                        };
                        writeln!(w, "{}", crate::event::to_line(&event)).map_err(named)?;
                        w.flush().map_err(named)?;
                    }
                }
                Msg::MissesFile => {
                    if misses.is_none() {
                        misses = Some(MissWriter::create(writer.dir(), dt)?);
                    }
                }
                Msg::Miss(m) => {
                    if misses.is_none() {
                        misses = Some(MissWriter::create(writer.dir(), dt)?);
                    }
                    if let Some(w) = misses.as_mut() {
                        w.write(&m)?;
                    }
                    if let Some(t) = timeline.as_mut() {
                        t.miss(&m);
                    }
                }
            }
        }
        if let Some(w) = misses.as_mut() {
            w.flush()?;
        }
        if let Some(j) = journal.as_mut() {
            j.flush()?;
        }
        if let Some(t) = timeline {
            t.write(writer.dir(), std::process::id())?;
        }
        Ok(())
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
    pub fn step(&self, step: u64, frames: Vec<AgentFrame>) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Msg::Step(step, frames)).is_ok())
    }

    /// Queues one line of events.jsonl.
    pub fn event(&self, event: EventRecord) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Msg::Event(event)).is_ok())
    }

    /// Opens misses.csv, so that a realtime run has one even when nothing was late.
    pub fn misses_file(&self) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Msg::MissesFile).is_ok())
    }

    /// Queues one row of misses.csv.
    pub fn miss(&self, miss: Miss) -> bool {
        self.tx
            .as_ref()
            .is_some_and(|tx| tx.send(Msg::Miss(miss)).is_ok())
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

    /// Tick `step` went out at `published_ns` to `expected` agents; `answers` came in
    /// its gather.
    pub fn timeline_step(
        &self,
        step: u64,
        published_ns: u64,
        expected: u32,
        answers: Vec<Answer>,
    ) -> bool {
        self.send(Msg::TimelineStep(step, published_ns, expected, answers))
    }

    /// The machine stood still from `start` to `end` (ns), for the trace.
    pub fn stall(&self, start: u64, end: u64) -> bool {
        self.send(Msg::Stall(start, end))
    }

    fn send(&self, msg: Msg) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.send(msg).is_ok())
    }

    /// Steps recorded since the last call (newest last).
    pub fn recorded(&self) -> impl Iterator<Item = Recorded> + '_ {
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

    /// Drains the queue and returns the writer with how its writing went.
    fn join(&mut self) -> std::io::Result<(RunWriter, std::io::Result<()>)> {
        drop(self.tx.take());
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| std::io::Error::other("recorder thread panicked")),
            None => Err(std::io::Error::other("cannot start the recorder thread")),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.join();
        }
    }
}
