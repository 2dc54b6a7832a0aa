//! Replay with real processes: a realtime run with misses and faults replays to its own
//! trajectory from its journal, a what-if under its timing is deterministic, one step
//! opens up with --until, and a damaged journal is refused in one line.

use crate::common::*;

/// `swarmrt replay ARGS`; the output.
fn replay(args: &[&str]) -> std::process::Output {
    let mut all = vec!["replay"];
    all.extend_from_slice(args);
    all.push("--no-plots");
    run(&all)
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

fn sha(dir: &std::path::Path) -> String {
    summary(dir)["trajectory_sha256"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Records of the journal of `dir` (its header and end aside).
fn records(dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("journal.txt")).expect("journal.txt");
    let lines: Vec<String> = text.lines().map(String::from).collect();
    assert!(
        lines[0].starts_with("swarmrt-journal 1 scenario="),
        "{}",
        lines[0]
    );
    assert!(lines.last().unwrap().starts_with("end "), "{lines:?}");
    lines[1..lines.len() - 1].to_vec()
}

#[test]
fn a_realtime_run_with_misses_kills_and_freezes_replays_to_its_own_trajectory() {
    let tmp = tempdir();
    // Agent 4 overruns its budget for 1 s, agent 2 is frozen 0.5 s, agent 6 is killed
    // at 1.5 s and respawned.
    let (o, dir, name) = run_to_end(
        &tmp,
        "replay",
        &[
            "perturbed-fda",
            "--duration",
            "4",
            "--slow",
            "4@0.5s:1s:30",
            "--freeze",
            "2@2.5s:0.5s",
            "--kill",
            "6@1.5s",
            "--respawn",
            "0.2s",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean(&dir, &name);
    let sum = summary(&dir);
    assert!(
        sum["latency"]["deadline_misses"].as_u64().unwrap() > 40,
        "{sum}"
    );
    assert_eq!(sum["faults"]["rejoins"], 1, "{sum}");
    // The run checked itself.
    assert_eq!(sum["journal"]["replays"], true, "{sum}");
    assert!(stdout(&o).contains("it replays to this trajectory, bit for bit"));
    let recs = records(&dir);
    for kind in ["entry", "skip", "flags", "spawn", "row"] {
        assert!(
            recs.iter().any(|r| r.starts_with(kind)),
            "a {kind} record: {recs:?}"
        );
    }
    // And `replay` writes a run directory of its own with the same trajectory.
    let again = out(&tmp, "again");
    let o = replay(&[s(&dir), "--out", s(&again)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(sha(&again), sha(&dir));
    assert_eq!(
        std::fs::read(again.join("trajectories.csv")).unwrap(),
        std::fs::read(dir.join("trajectories.csv")).unwrap()
    );
    let r = &summary(&again)["replay"];
    assert_eq!(
        (r["matches"].clone(), r["what_if"].clone()),
        (true.into(), serde_json::json!([]))
    );
    assert!(stdout(&o).contains("the run's trajectory, bit for bit"));

    // What-if: the reactive law under the same timing: another trajectory, the same
    // one each time, and compare takes it beside the run.
    let (w1, w2) = (out(&tmp, "w1"), out(&tmp, "w2"));
    for w in [&w1, &w2] {
        let o = replay(&[s(&dir), "--set", "params.theta=0", "--out", s(w)]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stdout(&o).contains("swarmrt compare"), "{}", stdout(&o));
    }
    assert_ne!(sha(&w1), sha(&dir));
    assert_eq!(sha(&w1), sha(&w2));
    let r = &summary(&w1)["replay"];
    assert_eq!(r["what_if"], serde_json::json!(["params.theta=0"]));
    assert_eq!(r["matches"], false);
    assert_eq!(summary(&w1)["engine"], "replay");
    // The same rows as the run: the timing (who has a row when) is held fixed.
    let steps_of = |d: &std::path::Path| -> Vec<String> {
        std::fs::read_to_string(d.join("trajectories.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(3).collect::<Vec<_>>().join(","))
            .collect()
    };
    assert_eq!(steps_of(&w1), steps_of(&dir));
    let cmp = out(&tmp, "cmp");
    let o = run(&["compare", s(&dir), s(&w1), "--out", s(&cmp)]);
    assert!(o.status.success(), "{}", stderr(&o));

    // One step laid open: every roster agent and the samples it perceives the others by.
    let o = replay(&[s(&dir), "--until", "40"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.starts_with("step 40: 10 agents in the roster"),
        "{text}"
    );
    // The sample its delay queue holds, and what the law was handed: noise added.
    assert!(
        text.contains("perceives the others at step 20: `sample` is what its delay queue holds, `received` what its law was handed (noise added)"),
        "{text}"
    );
    // Each agent that took tick 40 shows what its law received of itself and of the 9
    // others. Agent 4, slowed past its budget then, may not have taken it yet: the
    // timing of a real-time run decides, so it is the one allowed to be behind.
    let took = text.matches("control applied to step 41").count();
    let behind = text.matches("took no tick of step 40 yet").count();
    assert_eq!(took + behind, 10, "{text}");
    let block_of_4 = text
        .split("\nagent ")
        .find(|b| b.starts_with("4 "))
        .unwrap();
    assert_eq!(
        behind,
        usize::from(block_of_4.contains("took no tick of step 40 yet")),
        "{text}"
    );
    assert_eq!(text.matches("received p (").count(), 10 * took, "{text}");
    // Where a miss of this step shows: τ = 20 steps later.
    assert!(
        text.contains("a sample stale at step 40 shows as stale only from --until 60"),
        "{text}"
    );
    let csv = out(&tmp, "step40.csv");
    let o = replay(&[s(&dir), "--until", "40", "--csv", s(&csv)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = std::fs::read_to_string(&csv).unwrap();
    let mut lines = rows.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("step,agent,state_step,px"), "{header}");
    assert!(
        header.ends_with(",distance,rpx,rpy,rpz,rvx,rvy,rvz"),
        "{header}"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|f| f.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 10 * 9);
    // Received = sample + noise: near the sample, never it.
    for r in &rows {
        let (sample, got) = (&r[13..16], &r[20..23]);
        let off = (0..3)
            .map(|i| (got[i] - sample[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(off > 0.0 && off < 5.0, "{r:?}");
    }
    // Agent 4 overran its budget in steps 25..75: the steps it caught up in one batch
    // were never in a tick, so at some step its neighbours perceive an older sample.
    let stale_of_4 = (45..=95).step_by(5).any(|step| {
        let o = replay(&[s(&dir), "--until", &step.to_string(), "--csv", s(&csv)]);
        assert!(o.status.success(), "{}", stderr(&o));
        let rows = std::fs::read_to_string(&csv).unwrap();
        rows.lines().skip(1).any(|l| {
            let f: Vec<&str> = l.split(',').collect();
            f[9] == "4" && f[12].parse::<u64>().unwrap() > 0
        })
    });
    assert!(stale_of_4, "a stale sample of agent 4 perceived");
    let o = replay(&[s(&dir), "--until", "100000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--until"), "{}", stderr(&o));
}

#[test]
fn a_realtime_run_without_stale_samples_journals_only_its_header_and_end() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(&tmp, "clean", &["nominal-fda", "--duration", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sum = summary(&dir);
    let stale = sum["latency"]["stale_samples"].as_u64().unwrap();
    // On a loaded machine a state may miss a whole tick even so; then the journal
    // holds it, and the run is not simulate's.
    assert_eq!(records(&dir).is_empty(), stale == 0, "{stale} stale");
    if stale == 0 {
        assert_eq!(
            sha(&dir),
            simulate_hash(&tmp, &["nominal-fda", "--duration", "2"])
        );
        assert_eq!(sum["journal"]["records"], 0);
    }
    assert_eq!(sum["journal"]["replays"], true, "{sum}");
}

#[test]
fn a_damaged_or_foreign_journal_is_refused_in_one_line() {
    let tmp = tempdir();
    let (o, dir, _) = run_to_end(
        &tmp,
        "damaged",
        &["nominal-fda", "--duration", "1", "--slow", "3@0.2s:0.2s:25"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let journal = std::fs::read_to_string(dir.join("journal.txt")).unwrap();
    let refused = |text: &str, says: &str| {
        std::fs::write(dir.join("journal.txt"), text).unwrap();
        let o = replay(&[s(&dir), "--out", s(&out(&tmp, &unique("r")))]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("journal.txt") && err.contains(says), "{err}");
    };
    // Cut off before its end.
    let cut = &journal[..journal.rfind("end ").unwrap()];
    refused(cut, "truncated");
    // Another scenario's.
    let first = journal.lines().next().unwrap();
    let hash = first.split_whitespace().nth(2).unwrap();
    refused(
        &journal.replacen(hash, "scenario=0123456789abcdef", 1),
        "the journal is of scenario 0123456789abcdef",
    );
    // Another format.
    refused(
        &journal.replacen("journal 1", "journal 7", 1),
        "journal format 7",
    );
    // A record naming an agent the run does not have.
    refused(
        &journal.replacen("\nend ", "\nskip 3 99 1\nend ", 1),
        "agent 99 is not one of the run's 10 agents",
    );
    // Nothing was left behind by the refusals.
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('r'))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // A run directory without a journal.
    std::fs::remove_file(dir.join("journal.txt")).unwrap();
    let o = replay(&[s(&dir)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("journal.txt: No such file"),
        "{}",
        stderr(&o)
    );
    // What-ifs that would change the timing, and controllers the binary lacks.
    std::fs::write(dir.join("journal.txt"), &journal).unwrap();
    let o = replay(&[s(&dir), "--set", "agents=20"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--set agents: a what-if keeps the run's timing"),
        "{}",
        stderr(&o)
    );
    let o = replay(&[s(&dir), "--controller", "nope"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("`nope` is not a controller of this binary (it has: flocking"),
        "{}",
        stderr(&o)
    );
}
