//! `swarmrt replay --until STEP`: one step of a run laid open, each agent with what it
//! perceived of its neighbours, printed or written as a CSV.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Result;
use swarmrt_protocol::replay::AgentView;
use swarmrt_runtime::replay::{self, Recorded, ReplayOptions};
use swarmrt_runtime::InputError;

/// `--until STEP`: the step laid open, printed or (`csv`) written.
pub(super) fn until(
    run: &Recorded,
    step: u64,
    opts: &ReplayOptions,
    csv: Option<&std::path::Path>,
) -> Result<ExitCode> {
    let agents = replay::inspect(run, step, opts)?;
    match csv {
        Some(path) => {
            write_views(path, step, &agents)?;
            println!(
                "step {step}: {} agents written to {}",
                agents.len(),
                path.display()
            );
        }
        None => print_views(step, &agents),
    }
    Ok(ExitCode::SUCCESS)
}

fn print_views(step: u64, agents: &[AgentView]) {
    println!("step {step}: {} agents in the roster", agents.len());
    for a in agents {
        let o = a.state.unwrap_or(a.own);
        println!(
            "agent {}  state of step {}: p ({:.4}, {:.4}, {:.4}) v ({:.4}, {:.4}, {:.4})",
            a.id, o.step, o.p.x, o.p.y, o.p.z, o.v.x, o.v.y, o.v.z
        );
        let u = a.own.u;
        if a.own.step == step + 1 {
            println!(
                "  control applied to step {}: u ({:.4}, {:.4}, {:.4})",
                step + 1,
                u.x,
                u.y,
                u.z
            );
        } else {
            println!(
                "  took no tick of step {step} yet: its newest sample is of step {}",
                a.own.step
            );
        }
        print_perceived(a, &o);
    }
    // With a delay, what was late at this step is perceived only later.
    if let Some(d) = agents
        .iter()
        .map(|a| step.saturating_sub(a.looks_at))
        .max()
        .filter(|d| *d > 0)
    {
        println!(
            "(the agents perceive the others {d} steps late: a sample stale at step {step} shows as stale only from --until {})",
            step + d
        );
    }
}

/// What agent `a` (its state `o`) perceives of each other agent: the sample its delay
/// queue holds and, under noise, what its law received.
fn print_perceived(a: &AgentView, o: &swarmrt_agents::Sample) {
    let received = a.received.as_ref();
    // Without noise the law gets the samples as they are: one line each says it all.
    let noisy = received.is_some_and(|r| {
        r.others.iter().any(|g| {
            a.perceived
                .iter()
                .any(|(j, s)| *j == g.id && s.is_some_and(|s| s.p != g.p || s.v != g.v))
        })
    });
    println!(
        "  perceives the others at step {}: `sample` is what its delay queue holds{}",
        a.looks_at,
        if noisy {
            ", `received` what its law was handed (noise added)"
        } else if received.is_some() {
            "; no noise: its law was handed these samples as they are"
        } else {
            ""
        }
    );
    if let Some(r) = received.filter(|_| noisy) {
        println!(
            "    own        received p ({:.4}, {:.4}, {:.4}) v ({:.4}, {:.4}, {:.4})",
            r.p.x, r.p.y, r.p.z, r.v.x, r.v.y, r.v.z
        );
    }
    for (j, s) in &a.perceived {
        match s {
            Some(s) => println!(
                "    agent {j:>4}: sample of step {:>5} (stale by {} steps) p ({:.4}, {:.4}, {:.4}) distance {:.3} m",
                s.step,
                a.looks_at.saturating_sub(s.step),
                s.p.x,
                s.p.y,
                s.p.z,
                (s.p - o.p).length()
            ),
            None => println!("    agent {j:>4}: no sample yet"),
        }
        if let Some(g) = received
            .filter(|_| noisy)
            .and_then(|r| r.others.iter().find(|g| g.id == *j))
        {
            println!(
                "                received p ({:.4}, {:.4}, {:.4}) v ({:.4}, {:.4}, {:.4})",
                g.p.x, g.p.y, g.p.z, g.v.x, g.v.y, g.v.z
            );
        }
    }
}

/// The header of `--until --csv`.
pub const VIEWS_HEADER: &str = "step,agent,state_step,px,py,pz,vx,vy,vz,neighbour,looks_at,sample_step,stale_steps,npx,npy,npz,nvx,nvy,nvz,distance,rpx,rpy,rpz,rvx,rvy,rvz";

fn write_views(path: &std::path::Path, step: u64, agents: &[AgentView]) -> Result<()> {
    let named = |e: std::io::Error| InputError::Other(format!("{}: {e}", path.display()));
    let mut out = std::io::BufWriter::new(swarmrt_record::safe::create(path).map_err(named)?);
    writeln!(out, "{VIEWS_HEADER}").map_err(named)?;
    for a in agents {
        let o = a.state.unwrap_or(a.own);
        for (j, s) in &a.perceived {
            let own = format!(
                "{step},{},{},{},{},{},{},{},{}",
                a.id, o.step, o.p.x, o.p.y, o.p.z, o.v.x, o.v.y, o.v.z
            );
            // What the law was handed of j (noise added), empty when it had no sample.
            let got = a
                .received
                .as_ref()
                .and_then(|r| r.others.iter().find(|g| g.id == *j))
                .map_or(",,,,,".to_string(), |g| {
                    format!(
                        "{},{},{},{},{},{}",
                        g.p.x, g.p.y, g.p.z, g.v.x, g.v.y, g.v.z
                    )
                });
            match s {
                Some(s) => writeln!(
                    out,
                    "{own},{j},{},{},{},{},{},{},{},{},{},{},{got}",
                    a.looks_at,
                    s.step,
                    a.looks_at.saturating_sub(s.step),
                    s.p.x,
                    s.p.y,
                    s.p.z,
                    s.v.x,
                    s.v.y,
                    s.v.z,
                    (s.p - o.p).length()
                ),
                None => writeln!(out, "{own},{j},{},,,,,,,,,,{got}", a.looks_at),
            }
            .map_err(named)?;
        }
    }
    out.flush().map_err(named)?;
    Ok(())
}
