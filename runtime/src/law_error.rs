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

/// A traceback in one line: its last line (what was raised), and where, from its last
/// `File "…", line N` frame: `RuntimeError: no (law.py:7)`.
pub fn headline(traceback: &str) -> String {
    let (at, what) = origin(traceback);
    match at {
        Some(at) => format!("{what} ({at})"),
        None => what,
    }
}

/// Where a traceback says it went wrong (`FILE:LINE` of its last frame, if it has one)
/// and its last line, which says what.
pub fn origin(traceback: &str) -> (Option<String>, String) {
    let lines: Vec<&str> = traceback.lines().collect();
    let what = lines.last().map_or("", |l| l.trim()).to_string();
    let at = lines.iter().rev().find_map(|l| {
        let l = l.trim_start().strip_prefix("File \"")?;
        let (file, rest) = l.split_once("\", line ")?;
        let line = rest.split(',').next()?;
        Some(format!("{file}:{line}"))
    });
    (at, what)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_traceback_in_one_line_says_what_and_where() {
        let tb = "Traceback (most recent call last):\n  File \"/x/loader.py\", line 3, in call\n  File \"/tmp/law.py\", line 7, in control\n    raise RuntimeError(\"no\")\nRuntimeError: no";
        assert_eq!(headline(tb), "RuntimeError: no (/tmp/law.py:7)");
        assert_eq!(
            headline("control returned (1, 2): expected three floats"),
            "control returned (1, 2): expected three floats"
        );
    }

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
