//! The Zenoh side of a bridge: its session, its keys and its QoS.
//!
//! Keys (every one under the run's name, so runs never hear each other):
//! - `swarmrt/<run>/down`: clock host → every agent host ([`crate::frame::Down`]);
//! - `swarmrt/<run>/up/<host>`: agent host `host` → clock host ([`crate::frame::Up`]);
//! - `swarmrt/<run>/bridge/<host>/<first>/<end>`: liveliness tokens ([`crate::claims`]).
//!
//! QoS, for both ways: `CongestionControl::Block`, because a dropped tick or state
//! would stall a lockstep run and silently change a realtime one, and both ways carry
//! only one step's worth at a time; `Priority::RealTime`; `express(true)`, so a sample
//! goes out at once instead of waiting up to 1 ms for a batch to fill. Reliability is
//! Zenoh's default (reliable). The payload is the protocol's own bytes, encoding
//! `application/octet-stream`.

use std::time::Duration;

use swarmrt_runtime::{Error, InputError, Result};
use zenoh::bytes::Encoding;
use zenoh::config::EndPoint;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Config, Session, Wait};

pub use swarmrt_runtime::launch::Endpoint;

/// All of Zenoh's runtimes on one thread handed over to the caller: in loopback
/// measurements made before this bridge was written, it lowered the round-trip latency
/// more than any QoS flag did.
const RUNTIME: &str =
    "(rx: (handover: app), acc: (handover: app), net: (handover: app), tx: (handover: app))";

/// Checks an endpoint flag: Zenoh's own parser, so any transport Zenoh has is accepted.
pub fn check_zenoh_endpoint(flag: &str, e: &str) -> Result<(), InputError> {
    e.parse::<EndPoint>().map(|_| ()).map_err(|_| {
        InputError::range(
            flag,
            e,
            "must be a Zenoh endpoint such as tcp/192.168.1.2:7447 or tcp/[::]:7447",
        )
    })
}

/// Opens this bridge's session. A `Connect` that reaches nobody within `timeout` is an
/// error, not a session that retries forever.
pub fn session(
    endpoint: &Endpoint,
    config_file: Option<&std::path::Path>,
    timeout: Duration,
) -> Result<Session> {
    // Read once, when Zenoh first starts its runtimes: before the session opens.
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", RUNTIME);
    }
    let mut c = match config_file {
        Some(path) => Config::from_file(path).map_err(|e| InputError::Parse {
            file: path.display().to_string(),
            message: format!("not a Zenoh config: {}", one_line(&e)),
        })?,
        None => Config::default(),
    };
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| Error::Fault(format!("zenoh config {key}: {e}")))
    };
    // Peers meet at the endpoints given, nowhere else: no multicast scouting.
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    // The clock host's bridge is the router that every other host's bridge is a
    // client of: the hosts form a star like the run's own services, and a query from
    // one host (who claims which agents?) reaches every other through it.
    match endpoint {
        Endpoint::Listen(e) => {
            check_zenoh_endpoint("--listen", e)?;
            set(&mut c, "mode", "\"router\"".into())?;
            set(&mut c, "listen/endpoints", format!("[\"{e}\"]"))?;
        }
        Endpoint::Connect(e) => {
            check_zenoh_endpoint("--connect", e)?;
            set(&mut c, "mode", "\"client\"".into())?;
            set(&mut c, "connect/endpoints", format!("[\"{e}\"]"))?;
            set(
                &mut c,
                "connect/timeout_ms",
                timeout.as_millis().to_string(),
            )?;
            set(&mut c, "connect/exit_on_failure", "true".into())?;
        }
    }
    zenoh::open(c).wait().map_err(|e| match endpoint {
        Endpoint::Listen(a) => Error::Fault(format!("cannot listen on {a}: {}", one_line(&e))),
        Endpoint::Connect(a) => Error::Fault(format!(
            "cannot reach a bridge at {a} within {timeout:?} (is the clock host's bridge listening there?): {}",
            one_line(&e)
        )),
    })
}

pub fn down_key(run: &str) -> String {
    format!("swarmrt/{run}/down")
}

pub fn up_key(run: &str, host: u32) -> String {
    format!("swarmrt/{run}/up/{host}")
}

pub fn up_all(run: &str) -> String {
    format!("swarmrt/{run}/up/*")
}

/// The host number at the end of an up key.
pub fn host_of_up_key(key: &str) -> Option<u32> {
    key.rsplit('/').next()?.parse().ok()
}

/// A publisher with the QoS of the module docs.
pub fn publisher(session: &Session, key: String) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .encoding(Encoding::APPLICATION_OCTET_STREAM)
        .wait()
        .map_err(zerr("declare publisher"))
}

pub fn zerr<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> Error + '_ {
    move |e| Error::Fault(format!("zenoh: {what}: {}", one_line(&e)))
}

/// A Zenoh error as one line: its text without the source location Zenoh appends
/// (` at /path/to/zenoh/src/…:LINE.`) and with its line breaks folded.
fn one_line(e: &impl std::fmt::Display) -> String {
    let text = e.to_string();
    let text = text.split(" at /").next().unwrap_or_default();
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// This machine's boot id folded to 64 bits (FNV-1a): equal on two bridges exactly
/// when they share a CLOCK_MONOTONIC.
pub fn boot_id() -> u64 {
    let id = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap_or_default();
    id.trim().bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The endpoint this process listens on: `Listen`'s own, with the port the kernel chose
/// when it asked for port 0, found in /proc as the one TCP socket of this process in
/// LISTEN state on that address.
pub fn listening_endpoint(endpoint: &Endpoint) -> Result<String> {
    let Endpoint::Listen(e) = endpoint else {
        return Err(Error::Fault("only a listening bridge has a port".into()));
    };
    let Some(base) = e.strip_suffix(":0") else {
        return Ok(e.clone());
    };
    let ours: std::collections::HashSet<String> = std::fs::read_dir("/proc/self/fd")?
        .flatten()
        .filter_map(|f| std::fs::read_link(f.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")?
                .strip_suffix(']')
                .map(str::to_string)
        })
        .collect();
    for table in ["/proc/self/net/tcp", "/proc/self/net/tcp6"] {
        let text = std::fs::read_to_string(table).unwrap_or_default();
        for line in text.lines().skip(1) {
            // sl local_address rem_address st tx:rx tr:tm retrnsmt uid timeout inode
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() < 10 || f[3] != "0A" || !ours.contains(f[9]) {
                continue;
            }
            if let Some(port) = f[1]
                .rsplit(':')
                .next()
                .and_then(|p| u16::from_str_radix(p, 16).ok())
            {
                return Ok(format!("{base}:{port}"));
            }
        }
    }
    Err(Error::Fault(format!(
        "listening on {e}, but no listening socket found"
    )))
}
