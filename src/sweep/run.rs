//! Every run of a sweep, in parallel over the cores. Distinct scenarios run once: a
//! reference that does not depend on an axis (reactive ignores t_ph) is shared.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use swarmrt_record::Outcome;
use swarmrt_runtime::{Error, Result};
use swarmrt_scenario::Scenario;

use super::Sweep;
use swarmrt_agents::ControllerFactory;

use crate::paper::outcome_threads;

/// The outcomes of a sweep: per cell, per seed, the cell's run and its reference's.
#[derive(Clone, Debug)]
pub struct Results {
    /// `[cell][seed]`: (cell outcome, reference outcome).
    pub runs: Vec<Vec<(Outcome, Option<Outcome>)>>,
    /// Distinct scenarios actually run.
    pub distinct: usize,
    /// The seed of each place of `runs[cell]`.
    pub seeds: Vec<u64>,
    /// A delay sweep's predicted critical delays ([`super::predict`]).
    pub predicted: Option<super::predict::Predicted>,
}

/// How one scenario of a sweep is run: by the in-process engine, or as a what-if
/// replay of one recorded run's timing.
pub type Job<'a> = dyn Fn(&Scenario) -> Result<Outcome> + Sync + 'a;

/// Each scenario on the in-process engine with `controller`.
pub fn engine(controller: &ControllerFactory) -> impl Fn(&Scenario) -> Result<Outcome> + Sync + '_ {
    move |s| outcome_threads(s, 1, controller)
}

/// Runs every cell of `sweep` for each of `seeds` with `job` on `threads` threads.
/// `total` hears how many distinct runs there are before they start, `tick` each one
/// that finishes (for a progress bar).
pub fn run(
    sweep: &Sweep,
    seeds: &[u64],
    job: &Job<'_>,
    threads: usize,
    total: &mut dyn FnMut(usize),
    tick: &(dyn Fn() + Sync),
) -> Result<Results> {
    // Each distinct (scenario, seed) once, in a fixed order.
    let mut jobs: Vec<Scenario> = Vec::new();
    let mut index: HashMap<u64, usize> = HashMap::new();
    let mut slot = |s: &Scenario, seed: u64| {
        let mut s = s.clone();
        s.seed = seed;
        *index.entry(s.hash()).or_insert_with(|| {
            jobs.push(s);
            jobs.len() - 1
        })
    };
    let mut map = Vec::with_capacity(sweep.cells.len());
    for cell in &sweep.cells {
        let per_seed: Vec<(usize, Option<usize>)> = seeds
            .iter()
            .map(|&seed| {
                let a = slot(&cell.scenario, seed);
                (a, cell.reference.as_ref().map(|r| slot(r, seed)))
            })
            .collect();
        map.push(per_seed);
    }
    total(jobs.len());
    let outcomes = run_jobs(&jobs, job, threads, tick)?;
    let runs = map
        .into_iter()
        .map(|per_seed| {
            per_seed
                .into_iter()
                .map(|(a, r)| (outcomes[a].clone(), r.map(|r| outcomes[r].clone())))
                .collect()
        })
        .collect();
    Ok(Results {
        runs,
        distinct: jobs.len(),
        seeds: seeds.to_vec(),
        predicted: None,
    })
}

/// The outcome of every job, in job order; threads take the next job as they finish.
fn run_jobs(
    jobs: &[Scenario],
    job: &Job<'_>,
    threads: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<Outcome>> {
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<Option<Outcome>>> = Mutex::new(vec![None; jobs.len()]);
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, jobs.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(s) = jobs.get(i) else { break };
                match job(s) {
                    Ok(o) => {
                        if let Ok(mut d) = done.lock() {
                            d[i] = Some(o);
                        }
                        tick();
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            f.get_or_insert(e);
                        }
                        next.store(jobs.len(), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let done = done
        .into_inner()
        .map_err(|_| Error::Fault("a sweep worker panicked".into()))?;
    done.into_iter()
        .map(|o| o.ok_or_else(|| Error::Fault("a sweep run did not finish".into())))
        .collect()
}
