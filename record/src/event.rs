//! events.jsonl: one JSON object per line, one [`Event`] per thing that happened to the
//! roster or the deadline. The events themselves are the protocol's
//! ([`swarmrt_protocol::event`]); this module writes them.

use std::path::Path;

use swarmrt_scenario::InputError;

pub use swarmrt_protocol::event::{Change, Detection, Event, EventRecord, Refusal};

/// Reads events.jsonl (an absent file has no events).
pub fn read_events(path: &Path) -> Result<Vec<EventRecord>, InputError> {
    if std::fs::symlink_metadata(path).is_err() {
        return Ok(Vec::new());
    }
    let text = crate::safe::read_to_string(path, crate::safe::LARGE_FILE).map_err(|source| {
        InputError::Read {
            path: path.to_path_buf(),
            source,
        }
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| InputError::Line {
                file: path.display().to_string(),
                line: i + 1,
                message: e.to_string(),
            })
        })
        .collect()
}

/// The JSON line of `record` (without the newline).
pub fn to_line(record: &EventRecord) -> String {
    // Plain data with string keys: serialising cannot fail.
    serde_json::to_string(record).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_has_the_kind_the_step_its_time_and_one_key_per_meaning() {
        let e = EventRecord::new(
            Event::DeathDetected {
                agent: 3,
                pid: 77,
                detected_by: Detection::PidGone,
                step: 50,
                detection_ms: Some(1.5),
            },
            0.02,
            9,
        );
        let v: serde_json::Value = serde_json::from_str(&to_line(&e)).unwrap();
        assert_eq!(v["event"], "death_detected");
        assert_eq!(v["detected_by"], "pid_gone");
        assert_eq!(v["t"], 1.0);
        assert_eq!(v["wall_ns"], 9);
        let back: EventRecord = serde_json::from_str(&to_line(&e)).unwrap();
        assert_eq!(back, e);
    }
}
