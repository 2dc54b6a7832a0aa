//! What goes over Zenoh: the protocol's fixed-size `#[repr(C)]` messages, byte for byte,
//! behind a 4-byte frame head (format version, kind). No serialisation format: a tick on
//! the wire is the same bytes as in shared memory, and a state sample too.
//!
//! Two ways, one key each, so each way is in order:
//! - down (clock host → every agent host): [`Down`], ticks, signals and stop;
//! - up (one agent host → clock host): [`Up`], states and deaths.

use crate::{SignalMessage, StateSample, TickEntry, TickHeader};

/// Bumped at any change of a frame's layout: a bridge of another build refuses it.
pub const VERSION: u8 = 2;

/// Plain data that is sent as its bytes.
///
/// # Safety
/// The type is `#[repr(C)]`, has no padding and no pointers, and every bit pattern is a
/// valid value (integers and floats only).
unsafe trait Plain: Copy + Default {}
// SAFETY: `#[repr(C)]` of u32/u64/f64 fields laid out without padding (checked by the
// size tests below).
unsafe impl Plain for StateSample {}
unsafe impl Plain for TickEntry {}
unsafe impl Plain for TickHeader {}
unsafe impl Plain for SignalMessage {}
unsafe impl Plain for TickStamps {}
unsafe impl Plain for StateStamps {}

fn put<T: Plain>(out: &mut Vec<u8>, v: &T) {
    // SAFETY: Plain: every byte of T is initialised (no padding).
    let bytes = unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) };
    out.extend_from_slice(bytes);
}

fn take<T: Plain>(bytes: &mut &[u8]) -> Result<T, FrameError> {
    if bytes.len() < size_of::<T>() {
        return Err(FrameError::Short);
    }
    let (head, rest) = bytes.split_at(size_of::<T>());
    *bytes = rest;
    // SAFETY: Plain: any bytes are a valid T; read_unaligned copes with the buffer's
    // alignment.
    Ok(unsafe { std::ptr::read_unaligned(head.as_ptr().cast::<T>()) })
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("a frame of format {0}, this bridge speaks {VERSION} (run the same swarmrt build on every host)")]
    Version(u8),
    #[error("a frame of unknown kind {0}")]
    Kind(u8),
    #[error("a frame shorter than its kind")]
    Short,
}

/// What the clock host's bridge adds to a tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct TickStamps {
    /// When the clock host's bridge took the tick in (its CLOCK_MONOTONIC).
    pub bridge_in_ns: u64,
    /// The clock host's boot id, folded to 64 bits: a host with the same one shares
    /// its CLOCK_MONOTONIC, and the network stages need no offset estimate.
    pub boot: u64,
}

/// What an agent host's bridge adds to a state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct StateStamps {
    /// The tick's way out as the two hosts' clocks read it: agent host's bridge out
    /// minus clock host's bridge in, so it includes the clocks' offset (0: unknown).
    pub tick_raw_ns: i64,
    /// When the agent host's bridge took the state in (its CLOCK_MONOTONIC).
    pub bridge_in_ns: u64,
    /// 1: this host's boot id is the clock host's (one machine, one clock).
    pub same_clock: u32,
    pub _pad: u32,
}

/// Clock host → agent hosts.
#[derive(Clone, Debug, PartialEq)]
pub enum Down {
    Tick {
        header: TickHeader,
        stamps: TickStamps,
        entries: Vec<TickEntry>,
    },
    /// Kill, freeze or thaw an agent of the host that has it.
    Signal(SignalMessage),
    /// The clock is gone: stop every agent.
    Stop,
}

/// One agent host → clock host.
#[derive(Clone, Debug, PartialEq)]
pub enum Up {
    State {
        sample: StateSample,
        stamps: StateStamps,
    },
    /// Agent `agent`'s process `pid` is gone (nobody on its host reaps it otherwise).
    Gone { agent: u32, pid: u32 },
}

fn head(kind: u8) -> Vec<u8> {
    vec![VERSION, kind, 0, 0]
}

fn open(bytes: &[u8]) -> Result<(u8, &[u8]), FrameError> {
    if bytes.len() < 4 {
        return Err(FrameError::Short);
    }
    if bytes[0] != VERSION {
        return Err(FrameError::Version(bytes[0]));
    }
    Ok((bytes[1], &bytes[4..]))
}

impl Down {
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Down::Tick {
                header,
                stamps,
                entries,
            } => {
                let mut out = head(1);
                out.reserve(
                    size_of::<TickHeader>()
                        + size_of::<TickStamps>()
                        + entries.len() * size_of::<TickEntry>(),
                );
                put(&mut out, header);
                put(&mut out, stamps);
                entries.iter().for_each(|e| put(&mut out, e));
                out
            }
            Down::Signal(s) => {
                let mut out = head(2);
                put(&mut out, s);
                out
            }
            Down::Stop => head(3),
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, FrameError> {
        let (kind, mut rest) = open(bytes)?;
        match kind {
            1 => {
                let header: TickHeader = take(&mut rest)?;
                let stamps = take(&mut rest)?;
                let n = header.agents as usize;
                if rest.len() != n * size_of::<TickEntry>() {
                    return Err(FrameError::Short);
                }
                let entries = (0..n).map(|_| take(&mut rest)).collect::<Result<_, _>>()?;
                Ok(Down::Tick {
                    header,
                    stamps,
                    entries,
                })
            }
            2 => Ok(Down::Signal(take(&mut rest)?)),
            3 => Ok(Down::Stop),
            k => Err(FrameError::Kind(k)),
        }
    }
}

impl Up {
    pub fn encode(&self) -> Vec<u8> {
        match self {
            Up::State { sample, stamps } => {
                let mut out = head(1);
                put(&mut out, sample);
                put(&mut out, stamps);
                out
            }
            Up::Gone { agent, pid } => {
                let mut out = head(2);
                out.extend_from_slice(&agent.to_le_bytes());
                out.extend_from_slice(&pid.to_le_bytes());
                out
            }
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, FrameError> {
        let (kind, mut rest) = open(bytes)?;
        match kind {
            1 => Ok(Up::State {
                sample: take(&mut rest)?,
                stamps: take(&mut rest)?,
            }),
            2 if rest.len() >= 8 => Ok(Up::Gone {
                agent: u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]),
                pid: u32::from_le_bytes([rest[4], rest[5], rest[6], rest[7]]),
            }),
            2 => Err(FrameError::Short),
            k => Err(FrameError::Kind(k)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::AgentState;
    use crate::Signal;

    #[test]
    fn the_plain_types_have_no_padding() {
        // Field sums: a size above them would mean padding bytes on the wire.
        assert_eq!(
            size_of::<StateSample>(),
            4 + 4 + 8 + 72 + 4 + 4 + 8 + 8 * 6 + 4 + 4
        );
        assert_eq!(size_of::<TickEntry>(), 4 + 4 + 8 + 72 + 4 + 4);
        assert_eq!(size_of::<TickHeader>(), 4 * 8 + 4 * 4);
        assert_eq!(size_of::<SignalMessage>(), 8);
        assert_eq!(size_of::<TickStamps>(), 16);
        assert_eq!(size_of::<StateStamps>(), 24);
    }

    #[test]
    fn every_frame_round_trips_and_a_torn_one_is_refused() {
        let state = AgentState {
            id: 3,
            step: 7,
            p: [1.5, -2.0, f64::MIN_POSITIVE],
            ..Default::default()
        };
        let mut e = StateSample {
            state,
            t_sent_ns: 99,
            ..Default::default()
        };
        e.net_state_ns = 5;
        let tick = Down::Tick {
            header: TickHeader {
                step: 7,
                agents: 2,
                scenario_hash: 0xfeed,
                ..Default::default()
            },
            stamps: TickStamps {
                bridge_in_ns: 11,
                boot: 12,
            },
            entries: vec![
                TickEntry {
                    state,
                    extra_us: 9,
                    ..Default::default()
                },
                TickEntry::default(),
            ],
        };
        let bytes = tick.encode();
        assert_eq!(Down::decode(&bytes), Ok(tick));
        assert_eq!(
            Down::decode(&bytes[..bytes.len() - 1]),
            Err(FrameError::Short)
        );
        let signal = Down::Signal(SignalMessage::new(4, Signal::Freeze));
        assert_eq!(Down::decode(&signal.encode()), Ok(signal));
        assert_eq!(Down::decode(&Down::Stop.encode()), Ok(Down::Stop));
        let state = Up::State {
            sample: e,
            stamps: StateStamps {
                tick_raw_ns: -40,
                bridge_in_ns: 8,
                same_clock: 1,
                _pad: 0,
            },
        };
        assert_eq!(Up::decode(&state.encode()), Ok(state));
        let gone = Up::Gone {
            agent: 9,
            pid: 4242,
        };
        assert_eq!(Up::decode(&gone.encode()), Ok(gone));
        let mut other = Down::Stop.encode();
        other[0] = VERSION + 1;
        assert_eq!(Down::decode(&other), Err(FrameError::Version(VERSION + 1)));
        assert_eq!(Up::decode(&[VERSION, 9, 0, 0]), Err(FrameError::Kind(9)));
    }
}
