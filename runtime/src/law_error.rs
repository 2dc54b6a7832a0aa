//! A failed law's traceback, on its way from the agent to the clock's events.jsonl.
//!
//! The samples are fixed-size, so the text goes beside them: the agent leaves it in
//! the run directory before it sends the sample flagged `LAW_ERROR`, and the clock,
//! on that sample's event, takes it into the event. An agent on another host than
//! the clock's writes into its own host's directory, and its event has no text.

use std::io::Write;
use std::path::{Path, PathBuf};

fn file(out: &Path, agent: u32, pid: u32) -> PathBuf {
    out.join(format!("law-error-{agent}-{pid}.txt"))
}

/// The agent side: leaves `text` for the clock, whole (written aside, then renamed).
pub fn leave(out: &Path, agent: u32, pid: u32, text: &str) -> std::io::Result<()> {
    let to = file(out, agent, pid);
    let aside = to.with_extension("part");
    let mut f = std::fs::File::create(&aside)?;
    f.write_all(text.as_bytes())?;
    f.sync_data()?;
    std::fs::rename(aside, to)
}

/// The clock side: the text agent `agent`'s process `pid` left, if any, removed from
/// the directory (it lives on in events.jsonl).
pub fn take(out: &Path, agent: usize, pid: u32) -> Option<String> {
    let at = file(out, agent as u32, pid);
    let text = std::fs::read_to_string(&at).ok()?;
    let _ = std::fs::remove_file(at);
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_goes_from_agent_to_clock_once() {
        let dir = tempfile::tempdir().unwrap();
        leave(
            dir.path(),
            3,
            77,
            "Traceback\n  File \"law.py\", line 4\nZeroDivisionError",
        )
        .unwrap();
        assert_eq!(take(dir.path(), 2, 77), None, "another agent's");
        let text = take(dir.path(), 3, 77).unwrap();
        assert!(text.ends_with("ZeroDivisionError"), "{text}");
        assert_eq!(take(dir.path(), 3, 77), None, "taken once");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "nothing left"
        );
    }
}
