//! In-process engine timings: the paper study (100 seeds × 4 configurations, n = 10)
//! and single runs at n = 1000, as `swarmrt simulate` makes them: run files and figures.

use std::time::Instant;

use anyhow::Result;
use swarmrt::paper::{self, CONFIGS};
use swarmrt_agents::Reading;
use swarmrt_figures::RunData;
use swarmrt_runtime::engine::{default_controller, simulate_plotted};

/// Prints the timings as a markdown table.
pub fn engine(seeds: u64, large: usize) -> Result<String> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rows = Vec::new();
    // The study: every configuration for every seed, spread over the cores by seed.
    let t = Instant::now();
    let chunks: Vec<Vec<u64>> = (0..threads)
        .map(|i| (0..seeds).filter(|s| *s as usize % threads == i).collect())
        .collect();
    std::thread::scope(|scope| -> Result<()> {
        let handles: Vec<_> = chunks
            .iter()
            .map(|seeds| {
                scope.spawn(move || -> Result<()> {
                    for &seed in seeds {
                        for c in CONFIGS {
                            paper::outcome(&paper::scenario(c, seed, Reading::default())?)?;
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        for h in handles {
            h.join().map_err(|_| anyhow::anyhow!("worker panicked"))??;
        }
        Ok(())
    })?;
    rows.push(format!(
        "| paper study: {seeds} seeds × 4 configurations, n = 10, T = 25 s | {} runs | {:.2} s |",
        seeds * 4,
        t.elapsed().as_secs_f64()
    ));
    for c in ["nominal-fda", "perturbed-fda"] {
        let mut s = paper::scenario(c, 0, Reading::default())?;
        s.agents = large;
        let dir = std::env::temp_dir().join(format!("swarmrt-engine-{c}-{}", std::process::id()));
        // What `swarmrt simulate` does: the run, then its figures from the run's trace.
        let t = Instant::now();
        let (summary, trace) = simulate_plotted(&s, &dir, &default_controller(), None)?;
        let run = t.elapsed().as_secs_f64();
        swarmrt_figures::report_of(&dir, &RunData::new(&summary, trace))?;
        let wall = t.elapsed().as_secs_f64();
        let _ = std::fs::remove_dir_all(&dir);
        rows.push(format!(
            "| `swarmrt simulate {c} --agents {large}` (1251 steps, all run files and figures) | 1 run | {wall:.2} s (figures {:.2} s) |",
            wall - run
        ));
    }
    Ok(format!(
        "| job | size | wall time ({threads} threads) |\n| --- | --- | --- |\n{}\n",
        rows.join("\n")
    ))
}
