//! The network stages of another host's state, from the four stamps of one exchange.
//!
//! a: the clock host's bridge takes tick k in; b: the agent host's bridge hands it on;
//! c: that bridge takes the agent's answer in; d: the clock host's bridge hands it on.
//! a and d are read on the clock host's CLOCK_MONOTONIC, b and c on the agent host's.
//!
//! On one machine (the same boot id) the two clocks are one, and b - a and d - c are
//! the two ways exactly. Across machines the clocks differ by an unknown offset θ, and
//! only the round trip (b - a) + (d - c) is free of it. As NTP does, the estimator
//! takes θ from the exchange with the smallest round trip seen so far, assuming that
//! one was symmetric; each way is then good to within half that round trip.

/// One agent host's offset estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Offset {
    best_rtt_ns: Option<i64>,
    /// Agent host's clock minus the clock host's.
    theta_ns: i64,
}

/// The two ways of one exchange, and the offset to add to the agent host's stamps to
/// put them on the clock host's clock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ways {
    pub tick_ns: u64,
    pub state_ns: u64,
    /// To add to an agent-host stamp: minus the offset.
    pub shift_ns: i64,
}

impl Offset {
    /// One exchange: `tick_raw` = b - a, `state_raw` = d - c. `same_clock`: both hosts
    /// read one clock.
    pub fn exchange(&mut self, tick_raw: i64, state_raw: i64, same_clock: bool) -> Ways {
        let theta = if same_clock {
            0
        } else {
            let rtt = tick_raw + state_raw;
            if self.best_rtt_ns.is_none_or(|best| rtt < best) {
                self.best_rtt_ns = Some(rtt);
                self.theta_ns = (tick_raw - state_raw) / 2;
            }
            self.theta_ns
        };
        Ways {
            tick_ns: (tick_raw - theta).max(0) as u64,
            state_ns: (state_raw + theta).max(0) as u64,
            shift_ns: -theta,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_clock_gives_each_way_exactly() {
        let mut o = Offset::default();
        let w = o.exchange(300, 120, true);
        assert_eq!((w.tick_ns, w.state_ns, w.shift_ns), (300, 120, 0));
    }

    #[test]
    fn two_clocks_take_the_offset_from_the_fastest_round_trip() {
        let theta = 5_000_000_000i64; // the agent host's clock is 5 s ahead
        let mut o = Offset::default();
        // A slow, lopsided exchange first: 900 µs out, 100 µs back.
        let w = o.exchange(900_000 + theta, 100_000 - theta, false);
        assert_eq!(w.tick_ns + w.state_ns, 1_000_000, "the round trip is exact");
        // Then a fast symmetric one: 100 µs each way. It sets the offset.
        let w = o.exchange(100_000 + theta, 100_000 - theta, false);
        assert_eq!(
            (w.tick_ns, w.state_ns, w.shift_ns),
            (100_000, 100_000, -theta)
        );
        // Later exchanges are split with that offset, slower ones included.
        let w = o.exchange(400_000 + theta, 200_000 - theta, false);
        assert_eq!((w.tick_ns, w.state_ns), (400_000, 200_000));
    }
}
