//! The page while a run runs (`swarmrt run --live`): a small HTTP server in the clock
//! process that serves the page at `/` and the run as server-sent events at `/feed`.
//!
//! The recorder thread hands each written step, event, late state and journal record to
//! a [`LiveTap`], which turns it into one message and appends it to a list; each browser
//! has its own thread that sends the list from where it is. So the step loop never sees
//! a browser, and a slow or vanished browser stalls only its own thread. A browser that
//! connects late gets the run from its start.

use std::fmt::Write as _;
use std::io::Write as _;
use std::net::{SocketAddr, TcpListener};
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use swarmrt_protocol::journal::Record;
use swarmrt_record::metrics::{AgentRow, StepMetrics};
use swarmrt_record::misses::{Miss, MissKind};
use swarmrt_record::tap::Tap;
use swarmrt_record::EventRecord;

use crate::run::{marker, Meta, MissMark};
use crate::status::Tracker;
use crate::ViewError;

/// Binds `addr` (`HOST:PORT`, or `HOST` for a free port) for the live page: done by
/// `swarmrt run` before anything starts, so a busy port is one clear line.
pub fn listen(addr: &str) -> Result<TcpListener, ViewError> {
    let target: Vec<SocketAddr> = if let Ok(a) = addr.parse::<SocketAddr>() {
        vec![a]
    } else if let Ok(ip) = addr.parse::<std::net::IpAddr>() {
        vec![SocketAddr::new(ip, 0)]
    } else {
        use std::net::ToSocketAddrs;
        let spec = if addr
            .rsplit_once(':')
            .is_some_and(|(_, p)| p.parse::<u16>().is_ok())
        {
            addr.to_string()
        } else {
            format!("{addr}:0")
        };
        spec.to_socket_addrs()
            .map_err(|e| ViewError::Listen {
                addr: addr.to_string(),
                reason: format!("not an address (HOST or HOST:PORT): {e}"),
            })?
            .collect()
    };
    TcpListener::bind(&target[..]).map_err(|e| ViewError::Listen {
        addr: addr.to_string(),
        reason: match e.kind() {
            std::io::ErrorKind::AddrInUse => {
                "the port is in use (choose another, or give only the host for a free one)"
                    .to_string()
            }
            std::io::ErrorKind::AddrNotAvailable => "no such address on this machine".to_string(),
            _ => e.to_string(),
        },
    })
}

/// The messages so far, and whether the run has ended.
#[derive(Default)]
struct Log {
    messages: Vec<Arc<str>>,
    ended: bool,
    /// Browsers still being sent the log.
    clients: usize,
}

#[derive(Default)]
struct Shared {
    log: Mutex<Log>,
    more: Condvar,
}

impl Shared {
    fn push(&self, kind: &str, data: &str) {
        let message: Arc<str> = format!("event: {kind}\ndata: {data}\n\n").into();
        if let Ok(mut log) = self.log.lock() {
            log.messages.push(message);
        }
        self.more.notify_all();
    }
}

/// The live server of one run.
pub struct Live {
    shared: Arc<Shared>,
    server: Arc<tiny_http::Server>,
    accept: Option<JoinHandle<()>>,
    pub addr: SocketAddr,
}

impl Live {
    /// Serves `meta`'s live page on `listener`, and returns the tap to give the
    /// recorder.
    pub fn start(listener: TcpListener, meta: &Meta) -> Result<(Live, LiveTap), ViewError> {
        let addr = listener.local_addr().map_err(|e| ViewError::Listen {
            addr: "?".into(),
            reason: e.to_string(),
        })?;
        let server =
            tiny_http::Server::from_listener(listener, None).map_err(|e| ViewError::Listen {
                addr: addr.to_string(),
                reason: e.to_string(),
            })?;
        let server = Arc::new(server);
        let shared = Arc::new(Shared::default());
        let page: Arc<str> = crate::page_html(meta, None).into();
        let accept = {
            let (server, shared) = (server.clone(), shared.clone());
            std::thread::Builder::new()
                .name("live".into())
                .spawn(move || accept(&server, &shared, &page))
                .ok()
        };
        let tap = LiveTap::new(shared.clone(), meta.agents, meta.dt);
        Ok((
            Live {
                shared,
                server,
                accept,
                addr,
            },
            tap,
        ))
    }

    /// The run has ended and its files are written (`dir`): sends the end, with the
    /// step latency per interval, and gives the browsers up to `patience` to receive
    /// the rest before the server stops.
    pub fn finish(mut self, dir: &Path, patience: Duration) {
        let latency: Vec<crate::run::Interval> =
            swarmrt_record::hlog::read_intervals(&dir.join("latency/step.hlog"))
                .map(|iv| iv.iter().map(crate::run::Interval::from).collect())
                .unwrap_or_default();
        let end = serde_json::json!({ "latency": latency });
        self.shared.push("end", &end.to_string());
        if let Ok(mut log) = self.shared.log.lock() {
            log.ended = true;
            let until = Instant::now() + patience;
            while log.clients > 0 {
                let left = until.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                match self.shared.more.wait_timeout(log, left) {
                    Ok((l, _)) => log = l,
                    Err(_) => return,
                }
            }
        }
        self.shared.more.notify_all();
        self.server.unblock();
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

fn accept(server: &tiny_http::Server, shared: &Arc<Shared>, page: &Arc<str>) {
    for request in server.incoming_requests() {
        let path = request.url().split('?').next().unwrap_or("").to_string();
        match (request.method(), path.as_str()) {
            (tiny_http::Method::Get, "/" | "/index.html") => {
                let header = tiny_http::Header::from_bytes(
                    &b"Content-Type"[..],
                    &b"text/html; charset=utf-8"[..],
                );
                let mut response = tiny_http::Response::from_string(page.to_string());
                if let Ok(h) = header {
                    response.add_header(h);
                }
                let _ = request.respond(response);
            }
            (tiny_http::Method::Get, "/feed") => {
                let shared = shared.clone();
                if let Ok(mut log) = shared.log.lock() {
                    log.clients += 1;
                }
                let spawned =
                    std::thread::Builder::new()
                        .name("live-feed".into())
                        .spawn(move || {
                            feed(request.into_writer(), &shared);
                            if let Ok(mut log) = shared.log.lock() {
                                log.clients -= 1;
                            }
                            shared.more.notify_all();
                        });
                if spawned.is_err() {
                    // No thread for it: that browser goes without.
                }
            }
            (_, "/favicon.ico") => {
                let _ = request.respond(tiny_http::Response::empty(204));
            }
            _ => {
                let _ = request
                    .respond(tiny_http::Response::from_string("not found").with_status_code(404));
            }
        }
    }
}

/// Sends one browser the log from its start, then each message as it comes, until the
/// end was sent or the browser went away.
fn feed(mut w: Box<dyn std::io::Write + Send>, shared: &Shared) {
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: close\r\n\r\nretry: 1000\n\n";
    if w.write_all(head.as_bytes())
        .and_then(|_| w.flush())
        .is_err()
    {
        return;
    }
    let mut next = 0;
    loop {
        let (batch, ended) = {
            let Ok(mut log) = shared.log.lock() else {
                return;
            };
            while next == log.messages.len() && !log.ended {
                match shared.more.wait_timeout(log, Duration::from_secs(1)) {
                    Ok((l, t)) => {
                        log = l;
                        if t.timed_out() {
                            break;
                        }
                    }
                    Err(_) => return,
                }
            }
            (log.messages[next..].to_vec(), log.ended)
        };
        next += batch.len();
        let sent = if batch.is_empty() {
            // A comment: finds a browser that went away.
            w.write_all(b": alive\n\n").and_then(|_| w.flush())
        } else {
            batch
                .iter()
                .try_for_each(|m| w.write_all(m.as_bytes()))
                .and_then(|_| w.flush())
        };
        if sent.is_err() || (ended && batch.is_empty()) {
            return;
        }
    }
}

/// The recorder's side: turns what it wrote into messages, colouring each agent as
/// [`Tracker`] says with what is known so far, and correcting a step already sent when
/// news of it comes later (a `patch`).
pub struct LiveTap {
    shared: Arc<Shared>,
    tracker: Tracker,
    agents: usize,
    /// Per step sent: which agents had a row, and the colour each was sent with.
    rows: Vec<Vec<bool>>,
    sent: Vec<Vec<u8>>,
    last: Vec<[f64; 3]>,
    path: f64,
}

impl LiveTap {
    fn new(shared: Arc<Shared>, agents: usize, dt: f64) -> Self {
        LiveTap {
            shared,
            tracker: Tracker::new(agents, dt),
            agents,
            rows: Vec::new(),
            sent: Vec::new(),
            last: vec![[0.0; 3]; agents],
            path: 0.0,
        }
    }

    /// Sends the steps of `agent` from `from` on whose colour has changed.
    fn repatch(&mut self, agent: usize, from: u64) {
        for k in from as usize..self.sent.len() {
            let has = self.rows[k].get(agent).copied().unwrap_or(false);
            let now = self.tracker.status(k as u64, agent, has) as u8;
            if let Some(was) = self.sent[k].get_mut(agent) {
                if *was != now {
                    *was = now;
                    self.shared
                        .push("patch", &format!("{{\"k\":{k},\"a\":{agent},\"s\":{now}}}"));
                }
            }
        }
    }
}

fn num(out: &mut String, x: f64) {
    if x.is_finite() {
        let _ = write!(out, "{}", (x * 1e4).round() / 1e4);
    } else {
        out.push_str("null");
    }
}

impl Tap for LiveTap {
    fn step(&mut self, step: u64, frames: &[AgentRow], metrics: &StepMetrics) {
        let k = step as usize;
        let n = self.agents;
        let mut rows = vec![false; n];
        let mut speed = vec![0.0; n];
        let prev: Vec<bool> = self.rows.last().cloned().unwrap_or_default();
        let (mut a, mut b, mut both) = ([0.0; 3], [0.0; 3], 0.0);
        for f in frames.iter().filter(|f| (f.id as usize) < n) {
            let i = f.id as usize;
            let p = [f.p.x, f.p.y, f.p.z];
            if prev.get(i).copied().unwrap_or(false) {
                for x in 0..3 {
                    a[x] += self.last[i][x];
                    b[x] += p[x];
                }
                both += 1.0;
            }
            rows[i] = true;
            self.last[i] = p;
            speed[i] = f.v.length();
        }
        if both > 0.0 {
            let d = (0..3)
                .map(|x| ((b[x] - a[x]) / both).powi(2))
                .sum::<f64>()
                .sqrt();
            if d.is_finite() {
                self.path += d;
            }
        }
        let status = self.tracker.row(step, &rows);
        let mut msg = format!("{{\"k\":{k},\"p\":[");
        for (i, p) in self.last.iter().enumerate() {
            for (x, v) in p.iter().enumerate() {
                if i + x > 0 {
                    msg.push(',');
                }
                num(&mut msg, *v);
            }
        }
        msg.push_str("],\"v\":[");
        for (i, v) in speed.iter().enumerate() {
            if i > 0 {
                msg.push(',');
            }
            num(&mut msg, *v);
        }
        let codes: Vec<String> = status.iter().map(u8::to_string).collect();
        let _ = write!(msg, "],\"s\":[{}],\"g\":", codes.join(","));
        num(&mut msg, metrics.gamma);
        msg.push_str(",\"path\":");
        num(&mut msg, self.path);
        msg.push('}');
        while self.sent.len() < k {
            // A step without rows (it cannot happen in order; kept whole regardless).
            self.sent.push(vec![0; n]);
            self.rows.push(vec![false; n]);
        }
        if self.sent.len() == k {
            self.sent.push(status);
            self.rows.push(rows);
        }
        self.shared.push("step", &msg);
    }

    fn event(&mut self, event: &EventRecord) {
        self.tracker.event(&event.event);
        if let Some(m) = marker(&event.event) {
            if let Some(agent) = m.agent {
                self.repatch(agent, m.step);
            }
            self.shared
                .push("marker", &serde_json::to_string(&m).unwrap_or_default());
        } else if let swarmrt_record::Event::RosterChange { agent, step, .. } = event.event {
            self.repatch(agent, step);
        }
    }

    fn miss(&mut self, miss: &Miss) {
        if miss.kind != MissKind::State {
            return;
        }
        self.tracker.late(miss.step, miss.agent);
        self.repatch(miss.agent, miss.step);
        let mark = MissMark {
            step: miss.step,
            agent: miss.agent,
            cause: miss.cause.name(),
            late_ms: miss.late_ns as f64 / 1e6,
        };
        self.shared
            .push("miss", &serde_json::to_string(&mark).unwrap_or_default());
    }

    fn journal(&mut self, record: &Record) {
        if let Record::Entry { tick, agent, step } = *record {
            if step.is_none_or(|s| s < tick) {
                self.tracker.stale(tick, agent as usize);
                self.repatch(agent as usize, tick);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrt_agents::DVec3;

    fn frames(n: u32, x: f64) -> Vec<AgentRow> {
        (0..n)
            .map(|id| AgentRow {
                id,
                p: DVec3::new(x + id as f64, 0.0, 0.0),
                v: DVec3::new(1.0, 0.0, 0.0),
                u: DVec3::ZERO,
            })
            .collect()
    }

    fn metrics(agents: usize) -> StepMetrics {
        StepMetrics {
            gamma: 1.0,
            dmin: 1.0,
            dmean: 1.0,
            dmax: 1.0,
            centroid: DVec3::ZERO,
            agents,
        }
    }

    fn messages(shared: &Shared) -> Vec<String> {
        shared
            .log
            .lock()
            .unwrap()
            .messages
            .iter()
            .map(|m| m.to_string())
            .collect()
    }

    #[test]
    fn a_late_state_learnt_after_its_step_was_sent_comes_as_a_patch() {
        let shared = Arc::new(Shared::default());
        let mut tap = LiveTap::new(shared.clone(), 2, 0.02);
        let m = metrics(2);
        tap.step(0, &frames(2, 0.0), &m);
        tap.step(1, &frames(2, 0.5), &m);
        let sent = messages(&shared);
        assert!(
            sent[1].contains("\"k\":1") && sent[1].contains("\"s\":[0,0]"),
            "{}",
            sent[1]
        );
        assert!(
            sent[1].contains("\"path\":0.5"),
            "S moved with the centroid: {}",
            sent[1]
        );
        tap.miss(&Miss {
            kind: MissKind::State,
            step: 1,
            agent: 1,
            late_ns: 3_000_000,
            parts: None,
            cpu: None,
            stall_ns: 0,
            cause: swarmrt_protocol::miss::Cause::Frozen,
        });
        let sent = messages(&shared);
        assert_eq!(sent[2], "event: patch\ndata: {\"k\":1,\"a\":1,\"s\":1}\n\n");
        assert!(sent[3].starts_with("event: miss\n"));
    }

    #[test]
    fn a_browser_that_stops_reading_holds_up_neither_the_recorder_nor_the_end() {
        use std::io::{Read, Write};
        let listener = listen("127.0.0.1").unwrap();
        let addr = listener.local_addr().unwrap();
        let meta = Meta::live(crate::run::LiveRun {
            name: "t",
            engine: "run realtime",
            controller: "flocking",
            agents: 1000,
            steps: 100_000,
            dt: 0.02,
            r: 8.0,
            budget_ms: 20.0,
            scenario: String::new(),
        });
        let (live, mut tap) = Live::start(listener, &meta).unwrap();
        let mut stuck = std::net::TcpStream::connect(addr).unwrap();
        stuck
            .write_all(b"GET /feed HTTP/1.1\r\nHost: x\r\n\r\n")
            .unwrap();
        let mut head = [0u8; 15];
        stuck.read_exact(&mut head).unwrap();
        assert_eq!(&head, b"HTTP/1.1 200 OK");
        // Then it reads no more, while the run sends far more than the socket buffers.
        let m = metrics(1000);
        let frames = frames(1000, 0.0);
        let started = Instant::now();
        for k in 0..2_000 {
            tap.step(k, &frames, &m);
        }
        let sending = started.elapsed();
        let ending = Instant::now();
        live.finish(Path::new("/nonexistent"), Duration::from_millis(300));
        let ended = ending.elapsed();
        // Bounds that only a wait on the browser could break (they are no speed target).
        assert!(sending < Duration::from_secs(60), "{sending:?}");
        assert!(
            ended < Duration::from_secs(30),
            "the end waited {ended:?} for a stuck browser"
        );
        drop(stuck);
    }

    #[test]
    fn a_busy_port_is_one_line_that_says_so() {
        let first = listen("127.0.0.1").unwrap();
        let port = first.local_addr().unwrap().port();
        let err = listen(&format!("127.0.0.1:{port}"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("the port is in use"), "{err}");
    }
}
