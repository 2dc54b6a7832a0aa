//! What an agent host's bridge tells its user as it ends: the words for the rules'
//! [`End`], which say nothing of how they are shown.

use swarmrt_protocol::bridge::downstream::End;

/// The line the bridge ends with, or `None` for a quiet end: the user's words for the
/// core's [`End`].
pub fn message(end: &End, host: u32) -> Option<String> {
    match end {
        End::Finished => None,
        End::ClockGone => Some(format!(
            "host {host}: the clock is gone; this host's agents were stopped"
        )),
        End::ClockHostGone { patience_ns } => Some(format!(
            "host {host}: the clock host's bridge has been gone for {:?}; its agents were stopped",
            std::time::Duration::from_nanos(*patience_ns)
        )),
        End::ScenarioDiffers => Some(format!(
            "host {host}: this host's scenario differs from the clock's (give every host the same scenario and flags)"
        )),
        End::NoClockHost { waited_ns } => Some(format!(
            "host {host}: no bridge of the clock's host for this run after {:.0} s (is `swarmrt run --remote` running with this --run, at the --connect endpoint?)",
            *waited_ns as f64 / 1e9
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quiet_end_says_nothing_and_the_others_name_their_host() {
        assert_eq!(message(&End::Finished, 1), None);
        let m = message(&End::ScenarioDiffers, 2).unwrap();
        assert!(
            m.starts_with("host 2: ") && m.contains("scenario differs"),
            "{m}"
        );
    }
}
