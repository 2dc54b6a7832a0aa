//! The paper's claims, each with a verdict generated from the study's table.

use super::{PaperReport, Spread, Verdict, READINGS};

pub(super) fn med(s: &Option<Spread>) -> f64 {
    s.map_or(f64::NAN, |s| s.median)
}

fn verdict(score: usize, of: usize) -> String {
    match score {
        s if s == of => "reproduced".into(),
        0 => "not reproduced".into(),
        _ => "partly".into(),
    }
}

/// The verdicts, generated from the table.
pub(super) fn verdicts(report: &PaperReport) -> Vec<Verdict> {
    let get = |config: &str, reading: &str| {
        report
            .stats
            .iter()
            .find(|s| s.config == config && s.reading == reading)
    };
    let mut out = Vec::new();
    if let (Some(r), Some(f)) = (
        get("nominal-reactive", "default"),
        get("nominal-fda", "default"),
    ) {
        let faster =
            med(&f.t_gamma95) < med(&r.t_gamma95) && f.reached_gamma95 >= r.reached_gamma95;
        let higher = med(&f.gamma_mean) > med(&r.gamma_mean);
        out.push(Verdict {
            claim: "FDA aligns faster and higher than reactive (nominal)".into(),
            reading: "default".into(),
            verdict: verdict(usize::from(faster) + usize::from(higher), 2),
            evidence: format!(
                "median time to gamma >= 0.95: FDA {:.2} s vs reactive {:.2} s (reached {}/{} vs {}/{}); median mean gamma over the run: FDA {:.3} vs reactive {:.3}; over the last 5 s: FDA {:.4} vs reactive {:.4}",
                med(&f.t_gamma95), med(&r.t_gamma95), f.reached_gamma95, f.runs, r.reached_gamma95, r.runs,
                med(&f.gamma_mean), med(&r.gamma_mean),
                med(&f.gamma_last5s_mean), med(&r.gamma_last5s_mean)
            ),
        });
    }
    if let Some((_, _, sr)) = report
        .s_ratio
        .iter()
        .find(|(v, reg, _)| v == "default" && reg == "nominal")
    {
        let score = if (1.3..=1.5).contains(&sr.median) {
            2
        } else if sr.median > 1.0 {
            1
        } else {
            0
        };
        out.push(Verdict {
            claim: "FDA's centroid path length S is about 40% larger than reactive's (nominal)"
                .into(),
            reading: "default".into(),
            verdict: verdict(score, 2),
            evidence: format!(
                "per-seed S_FDA / S_reactive: median {:.3} (IQR {:.3} to {:.3}, {} seeds)",
                sr.median, sr.q1, sr.q3, sr.n
            ),
        });
    }
    for (reading, _) in READINGS {
        let (Some(fn_), Some(fp), Some(rp)) = (
            get("nominal-fda", "default"),
            get("perturbed-fda", reading),
            get("perturbed-reactive", reading),
        ) else {
            continue;
        };
        let nominal = med(&fn_.gamma_last5s_mean);
        let fda = med(&fp.gamma_last5s_mean);
        let reactive = med(&rp.gamma_last5s_mean);
        let fda_holds = fda >= 0.9 * nominal;
        let reactive_fails = reactive < 0.95;
        let fda_better = fda > reactive;
        out.push(Verdict {
            claim: "Under delay and noise FDA degrades little while reactive fails to align fully".into(),
            reading: reading.into(),
            verdict: verdict(usize::from(fda_holds) + usize::from(reactive_fails && fda_better), 2),
            evidence: format!(
                "median mean gamma over the last 5 s: FDA {fda:.3} (nominal {nominal:.3}, {}), reactive {reactive:.3} ({}); gamma >= 0.95 reached by FDA {}/{}, reactive {}/{}",
                if fda_holds { "within 10 %" } else { "degraded by more than 10 %" },
                if reactive_fails { "below 0.95" } else { "aligns" },
                fp.reached_gamma95, fp.runs, rp.reached_gamma95, rp.runs
            ),
        });
    }
    out
}
