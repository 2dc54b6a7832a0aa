//! The docs' quoted output, rerun: every ```text block after a `<!-- doc-check` comment
//! in README.md and docs/*.md is a session of `$ COMMAND` lines, each followed by lines
//! its output must contain, exactly (a line with `…` is left out). The commands run in a
//! fresh directory with the built `swarmrt` first on PATH, so a figure the code no
//! longer gives fails here instead of going stale on the page.

use crate::common::*;

use std::path::{Path, PathBuf};
use std::process::Command;

/// One `$ COMMAND` of a checked block and the lines its output must hold.
struct Check {
    at: String,
    command: String,
    expected: Vec<String>,
}

fn checks_of(path: &Path) -> Vec<Check> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut checks = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if !lines[i].trim_start().starts_with("<!-- doc-check") {
            i += 1;
            continue;
        }
        assert_eq!(
            lines.get(i + 1).map(|l| l.trim()),
            Some("```text"),
            "{}:{}: a doc-check comment must stand right above a ```text block",
            path.display(),
            i + 1
        );
        i += 2;
        while i < lines.len() && lines[i].trim() != "```" {
            let line = lines[i].trim_end();
            if let Some(command) = line.strip_prefix("$ ") {
                checks.push(Check {
                    at: format!("{}:{}", path.display(), i + 1),
                    command: command.to_string(),
                    expected: Vec::new(),
                });
            } else if !line.contains('…') && !line.trim().is_empty() {
                let last = checks.last_mut().unwrap_or_else(|| {
                    panic!("{}:{}: output before any `$ `", path.display(), i + 1)
                });
                last.expected.push(line.to_string());
            }
            i += 1;
        }
        i += 1;
    }
    checks
}

fn docs() -> Vec<PathBuf> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![repo.join("README.md")];
    let mut pages: Vec<PathBuf> = std::fs::read_dir(repo.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    pages.sort();
    files.extend(pages);
    files
}

#[test]
fn the_output_the_docs_quote_is_what_the_commands_print() {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_swarmrt"));
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let checks: Vec<Check> = docs().iter().flat_map(|d| checks_of(d)).collect();
    assert!(checks.len() >= 3, "the doc-check blocks were not found");
    let tmp = tempdir();
    // The commands run as from a clone's root: `examples/…` names its files.
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    std::os::unix::fs::symlink(examples, tmp.path().join("examples")).unwrap();
    let mut wrong = Vec::new();
    for c in &checks {
        // As tests/e2e/python.rs: a machine without Python's shared library skips them.
        if c.command.starts_with("swarmrt-py ") && std::env::var_os("SWARMRT_NO_PYTHON").is_some() {
            continue;
        }
        let o = Command::new("sh")
            .args(["-c", &c.command])
            .current_dir(tmp.path())
            .env("PATH", &path)
            .output()
            .unwrap();
        let printed = format!("{}{}", stdout(&o), stderr(&o));
        let lines: Vec<&str> = printed.lines().map(str::trim_end).collect();
        for e in &c.expected {
            if !lines.contains(&e.as_str()) {
                wrong.push(format!(
                    "{}: `{}` no longer prints\n    {e}\n  it printed:\n{printed}",
                    c.at, c.command
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
