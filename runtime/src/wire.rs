//! What crosses process boundaries: fixed-size `#[repr(C)]` zero-copy payloads.
//!
//! Timestamps are CLOCK_MONOTONIC nanoseconds, which every process on the machine shares,
//! so one process can subtract another's stamp.

use iceoryx2::prelude::ZeroCopySend;
use swarmrt_agents::{DVec3, Sample};

/// Flags of a [`WireSample`].
pub mod flags {
    /// The entry holds a sample (in a tick: the agent has published at least once).
    pub const VALID: u32 = 1;
    /// In a tick: the agent is in the roster.
    pub const ALIVE: u32 = 1 << 1;
    /// From the supervisor: agent `id` is dead (its process exited).
    pub const DEAD: u32 = 1 << 2;
    /// From the supervisor: stop the run now (Ctrl-C).
    pub const STOP: u32 = 1 << 3;
    /// From a respawned agent: its first sample, asking to rejoin the roster.
    pub const REJOIN: u32 = 1 << 4;
    /// From the supervisor: agent `id` was restarted as process `pid`.
    pub const RESPAWNED: u32 = 1 << 5;
}

/// One agent's state sample, as published on the state service and carried in ticks.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("swarmrt::WireSample")]
#[repr(C)]
pub struct WireSample {
    pub id: u32,
    pub flags: u32,
    /// The step the state was taken at: p[step], v[step], u[step - 1].
    pub step: u64,
    pub p: [f64; 3],
    pub v: [f64; 3],
    pub u: [f64; 3],
    /// The agent's process id (lets the clock inject kills and map deaths).
    pub pid: u32,
    pub _pad: u32,
    /// The tick this sample answers.
    pub tick: u64,
    /// The agent woke and read the tick.
    pub t_woke_ns: u64,
    /// The agent finished perceive → control → integrate.
    pub t_computed_ns: u64,
    /// The agent handed the sample to iceoryx2.
    pub t_sent_ns: u64,
}

/// The header of a tick: which step, which roster, when.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("swarmrt::TickHeader")]
#[repr(C)]
pub struct TickHeader {
    pub step: u64,
    /// Goes up at every roster change.
    pub epoch: u64,
    /// When the clock published the tick.
    pub t_published_ns: u64,
    /// A hash of the resolved scenario: an agent started with another refuses to run.
    pub scenario_hash: u64,
    /// `TICK_*` flags.
    pub flags: u32,
    pub agents: u32,
}

/// Tick flags.
pub const TICK_STOP: u32 = 1;

/// What the clock reports to the supervisor for the progress display.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("swarmrt::Progress")]
#[repr(C)]
pub struct Progress {
    pub step: u64,
    pub steps: u64,
    pub gamma: f64,
    pub misses: u64,
    pub worst_step_ns: u64,
    pub live: u32,
}

impl WireSample {
    pub fn is(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    pub fn sample(&self) -> Sample {
        Sample {
            step: self.step,
            p: DVec3::from_array(self.p),
            v: DVec3::from_array(self.v),
            u: DVec3::from_array(self.u),
        }
    }

    pub fn from_sample(id: u32, s: &Sample) -> Self {
        WireSample {
            id,
            flags: flags::VALID,
            step: s.step,
            p: s.p.to_array(),
            v: s.v.to_array(),
            u: s.u.to_array(),
            pid: std::process::id(),
            ..Default::default()
        }
    }
}

/// CLOCK_MONOTONIC in nanoseconds.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns` (no drift accumulates).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: plain syscall on a timespec we own.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            break;
        }
    }
}
