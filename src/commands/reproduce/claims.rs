//! The paper's claims, stated before any result and each tested as a claim: the effect over
//! the training seeds with Welch's 95 % confidence interval (and its degrees of freedom), the
//! p-values corrected for the number of claims (Holm), and a verdict that follows from them —
//! *supported* when the corrected p is below 0.05 and the effect lies on the claimed side of
//! the claim's threshold, *contradicted* when it is below 0.05 on the other side,
//! *inconclusive* otherwise (always with fewer than two seeds a side).
//!
//! Effects are absolute differences (return units, violation rates): several baselines have
//! returns near zero, where a percentage says nothing.

use std::fmt::Write as _;

use serde_json::{Value, json};

use super::aggregate::{Stat, Welch, holm};
use super::plan::MAIN_CORR_LEN;
use super::report::{EvalMetrics, Results, env_title};

/// Family-wise error rate of the verdicts.
pub const ALPHA: f64 = 0.05;

/// A claim of the paper, what we measure for it and the paper's own figure.
struct Claim {
    id: &'static str,
    /// The claim as the paper makes it.
    statement: &'static str,
    /// What the effect is here, and which side supports the claim.
    test: &'static str,
    /// The paper's number, and why ours is or is not comparable.
    paper: &'static str,
}

const CLAIMS: [Claim; 6] = [
    Claim {
        id: "worst_case_vs_rarl",
        statement: "Under the strongest time-correlated attack RADAR keeps a higher worst-case reward than RARL (lane keeping, ε = 0.1).",
        test: "worst-case (minimum) episode return of RADAR minus RARL's, each under its own strongest time-correlated attack; > 0 supports",
        paper: "up to 35 % higher worst-case reward than strong baselines, with returns of 214–245; our lane return is at most 200 by construction (one reward ≤ 1 per step, 200 steps), so only the sign and the absolute gap compare",
    },
    Claim {
        id: "violations_vs_rarl",
        statement: "RADAR has fewer per-step safety violations than RARL under the strongest attack (voltage control).",
        test: "per-step violation rate of RARL minus RADAR's, each under its own strongest time-correlated attack; > 0 supports",
        paper: "over 80 % fewer violations than strong RL baselines; a relative figure of a rate near zero is not stable over seeds, so we test the absolute difference",
    },
    Claim {
        id: "nominal_degradation",
        statement: "RADAR costs at most 2 % of PPO's nominal return.",
        test: "nominal return of RADAR minus PPO's, against the threshold −2 % of |PPO's mean|; above it supports",
        paper: "1–2 % nominal degradation",
    },
    Claim {
        id: "radar_step_long_l",
        statement: "RADAR-step (a per-step adversary in training) has more violations than RADAR at correlation lengths L > 10.",
        test: "per-step violation rate of RADAR-step minus RADAR's under a fresh lstm adversary at the largest planned L > 10; > 0 supports",
        paper: "RADAR-step's violations grow at L > 10 (ablation)",
    },
    Claim {
        id: "adaptive_beta",
        statement: "The adaptive Lagrange multiplier β gives fewer violations than a fixed β and than no β.",
        test: "per-step violation rate of the β variant minus RADAR's (adaptive) under the lstm adversary with L = 10; > 0 supports",
        paper: "the adaptive β is better than fixed or none (ablation)",
    },
    Claim {
        id: "pareto_vs_rarl",
        statement: "RADAR Pareto-dominates RARL: a higher worst-case return and fewer violations at once.",
        test: "both RADAR − RARL in worst-case return and RARL − RADAR in per-step violation rate under the lstm adversary with L = 10 (an intersection-union test: the larger of the two p-values); both > 0 supports",
        paper: "RADAR's Pareto front dominates RARL's (Figure 2)",
    },
];

/// One tested instance of a claim (a claim may be tested on several benchmarks or variants).
struct Tested {
    claim: &'static Claim,
    env: &'static str,
    /// What is compared, e.g. `radar − rarl` or `radar@beta-none − radar`.
    what: String,
    /// The effect(s) and their Welch statistics; `None` where not measured.
    parts: Vec<(String, Option<Welch>)>,
}

impl Tested {
    /// The claim's p-value (the largest part's: an intersection-union test) and whether every
    /// effect lies on the supporting side, every one on the other, or neither.
    fn p_and_side(&self) -> Option<(f64, Option<bool>)> {
        let ws: Option<Vec<&Welch>> = self.parts.iter().map(|(_, w)| w.as_ref()).collect();
        let ws = ws?;
        let p = ws.iter().map(|w| w.p).fold(0.0, f64::max);
        let favourable = ws.iter().all(|w| w.effect > w.null);
        let unfavourable = ws.iter().all(|w| w.effect < w.null);
        Some((
            p,
            match (favourable, unfavourable) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
        ))
    }
}

/// The verdict from a Holm-corrected p and the side of the effect.
fn judge(p_holm: f64, side: Option<bool>) -> &'static str {
    match side {
        Some(true) if p_holm < ALPHA => "supported",
        Some(false) if p_holm < ALPHA => "contradicted",
        _ => "inconclusive",
    }
}

fn of(ms: &[EvalMetrics], f: impl Fn(&EvalMetrics) -> f64) -> Option<Stat> {
    Stat::of(&ms.iter().map(f).collect::<Vec<_>>())
}

fn welch(a: Option<Stat>, b: Option<Stat>, null: f64) -> Option<Welch> {
    Welch::of(&a?, &b?, null)
}

/// The claims as the report states them before any result.
pub fn intro(md: &mut String) {
    let _ = writeln!(
        md,
        "## The paper's claims, tested here\n\nStated before any result; the verdicts are at the \
         end. Each effect is an absolute difference over the training seeds with Welch's 95 % \
         confidence interval; the p-values are corrected for the number of claims tested \
         (Holm, family-wise α = {ALPHA}).\n"
    );
    for (k, c) in CLAIMS.iter().enumerate() {
        let _ = writeln!(
            md,
            "{}. **{}** Test: {}. Paper: {}.",
            k + 1,
            c.statement,
            c.test,
            c.paper
        );
    }
    md.push('\n');
}

/// Every claim instance the results can test (or name as not measured).
fn tested(res: &Results<'_>) -> Vec<Tested> {
    let lstm = format!("lstm-L{MAIN_CORR_LEN}");
    let mut out = Vec::new();
    let strongest = |env: &str, m: &str| res.strongest(env, m).map(|(_, ms)| ms);
    let worst = |ms: &Option<Vec<EvalMetrics>>| ms.as_ref().and_then(|m| of(m, |x| x.return_min));
    let viol = |ms: &Option<Vec<EvalMetrics>>| {
        ms.as_ref()
            .and_then(|m| of(m, |x| x.per_step_violation_rate))
    };
    let eval = |env: &str, v: &str, tag: &str| Some(res.eval(env, v, tag).0);

    let (r, b) = (
        strongest("lane_keeping", "radar"),
        strongest("lane_keeping", "rarl"),
    );
    out.push(Tested {
        claim: &CLAIMS[0],
        env: "lane_keeping",
        what: "radar − rarl".into(),
        parts: vec![("worst-case return".into(), welch(worst(&r), worst(&b), 0.0))],
    });
    let (r, b) = (
        strongest("voltage_control", "radar"),
        strongest("voltage_control", "rarl"),
    );
    out.push(Tested {
        claim: &CLAIMS[1],
        env: "voltage_control",
        what: "rarl − radar".into(),
        parts: vec![(
            "per-step violation rate".into(),
            welch(viol(&b), viol(&r), 0.0),
        )],
    });
    for env in super::plan::ENVS {
        let r = of(&res.eval(env, "radar", "none").0, |x| x.return_mean);
        let p = of(&res.eval(env, "ppo", "none").0, |x| x.return_mean);
        let null = p.map_or(0.0, |p| -0.02 * p.mean.abs());
        out.push(Tested {
            claim: &CLAIMS[2],
            env,
            what: "radar − ppo (nominal)".into(),
            parts: vec![("nominal return".into(), welch(r, p, null))],
        });
    }
    let long = res
        .plan
        .profile
        .corr_lens
        .iter()
        .copied()
        .filter(|l| *l > 10)
        .max();
    for env in &res.plan.profile.corr_len_envs {
        let env = super::plan::ENVS
            .into_iter()
            .find(|e| e == env)
            .unwrap_or("lane_keeping");
        let part = long.map(|l| {
            let tag = format!("lstm-L{l}");
            (
                format!("per-step violation rate at L = {l}"),
                welch(
                    viol(&eval(env, "radar_step", &tag)),
                    viol(&eval(env, "radar", &tag)),
                    0.0,
                ),
            )
        });
        out.push(Tested {
            claim: &CLAIMS[3],
            env,
            what: "radar_step − radar".into(),
            parts: vec![part.unwrap_or(("no L > 10 planned".into(), None))],
        });
    }
    for env in super::plan::ENVS {
        for s in &res.plan.profile.beta_schedules {
            let v = format!("radar@beta-{}", s.replace(':', ""));
            out.push(Tested {
                claim: &CLAIMS[4],
                env,
                what: format!("{v} − radar"),
                parts: vec![(
                    "per-step violation rate".into(),
                    welch(
                        viol(&eval(env, &v, &lstm)),
                        viol(&eval(env, "radar", &lstm)),
                        0.0,
                    ),
                )],
            });
        }
    }
    for env in super::plan::ENVS {
        let (r, b) = (eval(env, "radar", &lstm), eval(env, "rarl", &lstm));
        out.push(Tested {
            claim: &CLAIMS[5],
            env,
            what: "radar vs rarl".into(),
            parts: vec![
                (
                    "worst-case return (radar − rarl)".into(),
                    welch(worst(&r), worst(&b), 0.0),
                ),
                (
                    "per-step violation rate (rarl − radar)".into(),
                    welch(viol(&b), viol(&r), 0.0),
                ),
            ],
        });
    }
    out
}

fn effect_text(w: &Welch) -> String {
    let (lo, hi) = w.interval(ALPHA);
    let digits = if w.se.abs() < 0.01 { 4 } else { 2 };
    let null = if w.null == 0.0 {
        String::new()
    } else {
        format!(" (threshold {:.digits$})", w.null)
    };
    format!(
        "{:+.digits$} [{lo:.digits$}, {hi:.digits$}], df {:.1}{null}",
        w.effect, w.df
    )
}

/// The verdict section and its `results.json` records.
pub fn verdict(res: &Results<'_>) -> (String, Vec<Value>) {
    let tested = tested(res);
    let measured: Vec<(usize, f64)> = tested
        .iter()
        .enumerate()
        .filter_map(|(i, t)| t.p_and_side().map(|(p, _)| (i, p)))
        .collect();
    let adjusted = holm(&measured.iter().map(|(_, p)| *p).collect::<Vec<_>>());
    let p_holm = |i: usize| {
        measured
            .iter()
            .position(|(j, _)| *j == i)
            .map(|k| adjusted[k])
    };
    let mut md = format!(
        "## Verdict on the paper's claims\n\n{} claim tests measured, Holm-corrected over all of \
         them; effect = the difference named, with Welch's 95 % confidence interval and degrees \
         of freedom over the training seeds (n = {} planned; while the profile is unfinished a \
         test uses the seeds done, marked `k/n seeds` in the tables above).\n\n",
        measured.len(),
        res.seeds().len()
    );
    let _ = writeln!(
        md,
        "| claim | benchmark | compared | effect [95 % CI] | p | Holm p | verdict |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let mut records = Vec::new();
    for (i, t) in tested.iter().enumerate() {
        let effects: Vec<String> = t
            .parts
            .iter()
            .map(|(what, w)| match w {
                Some(w) => format!("{what}: {}", effect_text(w)),
                None => format!("{what}: not measured"),
            })
            .collect();
        let ps = t.p_and_side();
        let adj = p_holm(i);
        let verdict = match (ps, adj) {
            (Some((_, side)), Some(a)) => judge(a, side),
            _ => "not measured",
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {verdict} |",
            t.claim.id,
            env_title(t.env),
            t.what,
            effects.join("; "),
            ps.map_or("—".into(), |(p, _)| format!("{p:.3}")),
            adj.map_or("—".into(), |a| format!("{a:.3}")),
        );
        records.push(json!({
            "claim": t.claim.id, "env": t.env, "compared": t.what,
            "effects": t.parts.iter().map(|(what, w)| json!({
                "what": what, "welch": w, "ci95": w.map(|w| w.interval(ALPHA)),
            })).collect::<Vec<_>>(),
            "p": ps.map(|(p, _)| p), "p_holm": adj, "verdict": verdict,
            "paper": t.claim.paper,
        }));
    }
    md.push('\n');
    // Compute is a measured ratio, not a claim over seeds.
    for env in super::plan::ENVS {
        let wall = |m: &str| {
            let (ts, _) = res.train(env, m);
            Stat::of(&ts.iter().map(|x| x.wall_seconds).collect::<Vec<_>>())
        };
        if let (Some(r), Some(p)) = (wall("radar"), wall("ppo"))
            && p.mean > 0.0
        {
            let ratio = r.mean / p.mean;
            let _ = writeln!(
                md,
                "- Compute, {}: RADAR took {ratio:.2}× PPO's training time here (the paper: \
                 {}×).",
                env_title(env),
                super::report::PAPER_RADAR_TIME_RATIO
            );
            records.push(json!({"claim": "compute_ratio", "env": env,
                "paper": super::report::PAPER_RADAR_TIME_RATIO, "ours": ratio}));
        }
    }
    md.push('\n');
    (md, records)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn welch_of(a: &[f64], b: &[f64]) -> Welch {
        Welch::of(&Stat::of(a).expect("a"), &Stat::of(b).expect("b"), 0.0).expect("welch")
    }

    fn tested_with(w: Welch) -> Tested {
        Tested {
            claim: &CLAIMS[0],
            env: "lane_keeping",
            what: "a − b".into(),
            parts: vec![("x".into(), Some(w))],
        }
    }

    /// A planted effect over five seeds is supported; noise of the same spread is not; and
    /// Holm turns a borderline single test into an inconclusive one among several claims.
    #[test]
    fn verdicts_follow_the_corrected_intervals() {
        let planted = welch_of(
            &[60.0, 62.0, 58.0, 61.0, 59.0],
            &[40.0, 43.0, 38.0, 41.0, 39.0],
        );
        let (p, side) = tested_with(planted).p_and_side().expect("measured");
        assert_eq!(judge(holm(&[p])[0], side), "supported");
        let (lo, _) = planted.interval(ALPHA);
        assert!(lo > 0.0);

        let noise = welch_of(
            &[60.0, 45.0, 52.0, 58.0, 41.0],
            &[55.0, 47.0, 60.0, 44.0, 50.0],
        );
        let (p, side) = tested_with(noise).p_and_side().expect("measured");
        assert_eq!(judge(holm(&[p])[0], side), "inconclusive");
        let (lo, hi) = noise.interval(ALPHA);
        assert!(lo < 0.0 && hi > 0.0);

        let reversed = welch_of(
            &[40.0, 43.0, 38.0, 41.0, 39.0],
            &[60.0, 62.0, 58.0, 61.0, 59.0],
        );
        let (p, side) = tested_with(reversed).p_and_side().expect("measured");
        assert_eq!(judge(holm(&[p])[0], side), "contradicted");

        // Borderline: p ≈ 0.02 alone is supported, but not as the smallest of four p-values
        // of 0.02 (Holm: 4 × 0.02 = 0.08).
        let borderline = welch_of(&[3.0, 5.0, 4.0, 6.0, 2.0], &[1.0, 2.0, 0.0, 3.0, 1.5]);
        let (p, side) = tested_with(borderline).p_and_side().expect("measured");
        assert!(p > 0.0125 && p < 0.05, "{p}");
        assert_eq!(judge(holm(&[p])[0], side), "supported");
        assert_eq!(judge(holm(&[p, p, p, p])[0], side), "inconclusive");
    }

    /// The intersection-union test of a two-part claim (Pareto): the larger p decides, and
    /// mixed signs are never supported.
    #[test]
    fn a_two_part_claim_needs_both_parts() {
        let strong = welch_of(&[10.0, 11.0, 12.0], &[1.0, 2.0, 3.0]);
        let weak = welch_of(&[10.0, 14.0, 6.0], &[9.0, 2.0, 5.0]);
        let against = welch_of(&[1.0, 2.0, 3.0], &[10.0, 11.0, 12.0]);
        let t = Tested {
            claim: &CLAIMS[5],
            env: "lane_keeping",
            what: "radar vs rarl".into(),
            parts: vec![("a".into(), Some(strong)), ("b".into(), Some(weak))],
        };
        let (p, side) = t.p_and_side().expect("measured");
        assert_eq!(p, weak.p.max(strong.p));
        assert_eq!(side, Some(true));
        let mixed = Tested {
            parts: vec![("a".into(), Some(strong)), ("b".into(), Some(against))],
            ..t
        };
        let (_, side) = mixed.p_and_side().expect("measured");
        assert_eq!(judge(0.0, side), "inconclusive");
    }
}
