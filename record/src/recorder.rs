//! The recorder thread: metrics and file I/O off the stepping thread.
//!
//! Whoever steps (the engine, or the clock process) hands each step's frames to a
//! crossbeam channel and goes on; a writer thread computes the metrics and writes the
//! run files. The step loop never touches the disk.

use std::thread::JoinHandle;

use crossbeam::channel::{bounded, Receiver, Sender};

use crate::event::EventRecord;
use crate::files::{RunEnd, RunWriter};
use crate::metrics::{AgentFrame, StepMetrics};
use crate::summary::Summary;

/// What the writer thread reports back for each recorded step (for progress displays).
#[derive(Clone, Copy, Debug)]
pub struct Recorded {
    pub step: u64,
    pub metrics: StepMetrics,
}

enum Msg {
    Step(u64, Vec<AgentFrame>),
    Event(EventRecord),
}

/// A [`RunWriter`] running on its own thread.
pub struct Recorder {
    tx: Option<Sender<Msg>>,
    handle: Option<JoinHandle<std::io::Result<RunWriter>>>,
    recorded: Receiver<Recorded>,
}

impl Recorder {
    /// Starts the writer thread. Up to `depth` steps may be queued before `step` blocks
    /// (back-pressure rather than unbounded memory).
    pub fn spawn(mut writer: RunWriter, depth: usize) -> Self {
        let (tx, rx) = bounded::<Msg>(depth);
        let (rec_tx, recorded) = bounded::<Recorded>(1024);
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut events: Option<std::io::BufWriter<std::fs::File>> = None;
                for msg in rx {
                    match msg {
                        Msg::Step(step, frames) => {
                            let metrics = writer.step(step, &frames)?;
                            // A full progress queue only means nobody is looking.
                            let _ = rec_tx.try_send(Recorded { step, metrics });
                        }
                        Msg::Event(event) => {
                            if events.is_none() {
                                let f = std::fs::File::create(writer.dir().join("events.jsonl"))?;
                                events = Some(std::io::BufWriter::new(f));
                            }
                            if let Some(w) = events.as_mut() {
                                use std::io::Write;
                                writeln!(w, "{}", event.to_line())?;
                                w.flush()?;
                            }
                        }
                    }
                }
                Ok(writer)
            })
            .ok();
        Recorder {
            tx: Some(tx),
            handle,
            recorded,
        }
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

    /// Steps recorded since the last call (newest last).
    pub fn recorded(&self) -> impl Iterator<Item = Recorded> + '_ {
        self.recorded.try_iter()
    }

    /// Drains the queue, then writes summary.json.
    pub fn finish(mut self, end: RunEnd) -> std::io::Result<Summary> {
        let writer = self.join()?;
        writer.finish(end)
    }

    /// Drains the queue and returns the writer with the outcome so far.
    fn join(&mut self) -> std::io::Result<RunWriter> {
        drop(self.tx.take());
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| std::io::Error::other("recorder thread panicked"))?,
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
