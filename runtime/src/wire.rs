//! The protocol's messages as iceoryx2 payloads, and the machine's monotonic clock.
//!
//! Each wire type is the protocol's `#[repr(C)]` message itself behind
//! `#[repr(transparent)]`, so what iceoryx2 maps into shared memory is byte for byte what
//! the cores read: a tick's payload is borrowed as `&[TickEntry]` without a copy.

use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;
use swarmrt_protocol::{
    ControlMessage, Nanos, Progress, SignalMessage, StateSample, TickEntry, TickHeader,
};

macro_rules! wire_type {
    ($(#[$doc:meta])* $wire:ident($inner:ty), $name:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #[repr(transparent)]
        pub struct $wire(pub $inner);

        // SAFETY: the inner type is #[repr(C)] plain data (integers and floats, no
        // pointers into the sender's memory), the same layout in every process.
        unsafe impl ZeroCopySend for $wire {
            unsafe fn type_name() -> &'static str {
                $name
            }
        }
    };
}

wire_type!(
    /// A state sample on the state service.
    WireSample(StateSample),
    "swarmrt::StateSample"
);
wire_type!(
    /// One agent's entry in a tick's payload.
    WireEntry(TickEntry),
    "swarmrt::TickEntry"
);
wire_type!(
    /// A tick's user header.
    WireTick(TickHeader),
    "swarmrt::TickHeader"
);
wire_type!(
    /// A control message, supervisor → clock.
    WireControl(ControlMessage),
    "swarmrt::ControlMessage"
);
wire_type!(
    /// A progress report, clock → supervisor.
    WireProgress(Progress),
    "swarmrt::Progress"
);

wire_type!(
    /// A kill, freeze or thaw of an agent on another host, clock → bridge.
    WireSignal(SignalMessage),
    "swarmrt::SignalMessage"
);

/// A tick's payload as the protocol's entries.
pub fn entries(wire: &[WireEntry]) -> &[TickEntry] {
    // SAFETY: WireEntry is #[repr(transparent)] over TickEntry: same size, alignment
    // and layout, so the slice reinterprets element for element.
    unsafe { std::slice::from_raw_parts(wire.as_ptr().cast::<TickEntry>(), wire.len()) }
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

/// Now, as the cores' moment ([`Nanos`]: CLOCK_MONOTONIC).
pub fn now() -> Nanos {
    Nanos::from_ns(monotonic_ns())
}

/// How long a shell waits to wake at its core's next deadline `at` (`None`: the core
/// has none), and no later than `at_most` from now.
pub fn wait_for(at: Option<Nanos>, at_most: Duration) -> Duration {
    at.map_or(at_most, |at| {
        Duration::from_nanos(at.since(now())).min(at_most)
    })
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
