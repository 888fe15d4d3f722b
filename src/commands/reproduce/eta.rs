//! How long the rest of a plan will take, learned from the runs already finished.
//!
//! The plan's `cost` counts environment steps, which is a poor clock: a fresh `lstm` adversary
//! at L = 1 costs about ten times one at L = 10 for the same steps, and SA-PPO trains at a
//! quarter of PPO's speed. So a run's expected wall time is the mean `wall_s` of the finished
//! runs most like it — the same stage, benchmark and variant, and for an evaluation the same
//! attack, ε and L — else of the same kind for any variant, else its cost at the seconds per
//! cost unit of everything finished. Runs restored from other machines count like local ones
//! (their records carry their wall time); an attempt that resumed a checkpoint measured only
//! part of its run and is left out.

use std::collections::BTreeMap;

use super::exec::RunRecord;
use super::plan::{Run, Stage};

/// Running means of finished runs' wall times, by how alike runs are.
#[derive(Debug, Default)]
pub struct Eta {
    /// (variant-specific kind) → (Σ seconds, count).
    exact: BTreeMap<String, (f64, usize)>,
    /// (kind for any variant) → (Σ seconds, count).
    broad: BTreeMap<String, (f64, usize)>,
    /// Σ seconds and Σ cost of every finished run.
    seconds: f64,
    cost: u64,
}

/// The kind of `run` for any variant (`train/lane_keeping`, `eval/lane_keeping/lstm/-/1`).
fn broad_kind(run: &Run) -> String {
    match (&run.stage, &run.eval) {
        (Stage::Eval, Some(e)) => format!(
            "eval/{}/{}/{}/{}",
            run.env,
            e.attack,
            e.epsilon.map_or("-".into(), |v| v.to_string()),
            e.corr_len.map_or("-".into(), |v| v.to_string())
        ),
        _ => format!("train/{}", run.env),
    }
}

/// The kind of `run` for its own variant.
fn exact_kind(run: &Run) -> String {
    format!("{}/{}", broad_kind(run), run.variant.name)
}

impl Eta {
    /// Learns from a finished run's record (failed runs and resumed attempts teach nothing).
    pub fn learn(&mut self, run: &Run, rec: &RunRecord) {
        if rec.status != "done" || rec.resumed || !rec.wall_s.is_finite() || rec.wall_s < 0.0 {
            return;
        }
        for (map, key) in [
            (&mut self.exact, exact_kind(run)),
            (&mut self.broad, broad_kind(run)),
        ] {
            let e = map.entry(key).or_insert((0.0, 0));
            e.0 += rec.wall_s;
            e.1 += 1;
        }
        self.seconds += rec.wall_s;
        self.cost += run.cost;
    }

    /// Expected wall seconds of `run`; `None` before anything has finished.
    pub fn expect(&self, run: &Run) -> Option<f64> {
        let mean =
            |m: &BTreeMap<String, (f64, usize)>, k: String| m.get(&k).map(|(s, n)| s / *n as f64);
        mean(&self.exact, exact_kind(run))
            .or_else(|| mean(&self.broad, broad_kind(run)))
            .or_else(|| (self.cost > 0).then(|| self.seconds * run.cost as f64 / self.cost as f64))
    }

    /// Expected seconds until `pending` (runs not started) and `running` (with the seconds each
    /// has run) are done with `jobs` parallel runs; `None` before anything has finished.
    pub fn remaining(&self, pending: &[&Run], running: &[(&Run, f64)], jobs: usize) -> Option<f64> {
        let mut total = 0.0;
        for r in pending {
            total += self.expect(r)?;
        }
        for (r, ran) in running {
            total += (self.expect(r)? - ran).max(0.0);
        }
        Some(total / jobs.max(1) as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::super::plan::{Profile, ProfileName, build};
    use super::*;

    fn rec(wall_s: f64, resumed: bool) -> RunRecord {
        RunRecord {
            id: String::new(),
            status: "done".into(),
            reason: String::new(),
            commands: Vec::new(),
            commit: String::new(),
            wall_s,
            finished_unix: 0,
            resumed,
        }
    }

    #[test]
    fn a_run_is_expected_to_take_what_runs_like_it_took() {
        let plan = build(&Profile::builtin(ProfileName::Smoke));
        let get = |id: &str| plan.get(id).expect("planned");
        let ppo = get("train/lane_keeping/ppo/s1");
        let radar = get("train/lane_keeping/radar/s1");
        let lstm1 = get("eval/lane_keeping/ppo/s1/lstm-L1");
        let lstm10 = get("eval/lane_keeping/ppo/s1/lstm-L10");
        let mut eta = Eta::default();
        assert_eq!(eta.expect(ppo), None, "nothing finished yet");
        assert_eq!(eta.remaining(&[ppo], &[], 2), None);

        eta.learn(ppo, &rec(100.0, false));
        // Not a measurement of the whole run: left out.
        eta.learn(ppo, &rec(1.0, true));
        assert_eq!(eta.expect(ppo), Some(100.0));
        // Another variant of the same stage and benchmark: the broad kind's mean.
        assert_eq!(eta.expect(radar), Some(100.0));
        eta.learn(radar, &rec(300.0, false));
        assert_eq!(eta.expect(radar), Some(300.0));
        assert_eq!(eta.expect(ppo), Some(100.0));

        // An evaluation kind never seen: cost at the seconds per cost unit so far.
        let per_cost = 400.0 / (ppo.cost + radar.cost) as f64;
        let want = per_cost * lstm1.cost as f64;
        assert!((eta.expect(lstm1).expect("fallback") - want).abs() < 1e-9);
        // L = 1 and L = 10 are different kinds.
        eta.learn(lstm1, &rec(50.0, false));
        assert_eq!(eta.expect(lstm1), Some(50.0));
        assert_ne!(eta.expect(lstm10), Some(50.0));

        // Two jobs share the remaining seconds; a running run counts what it has left.
        let left = eta
            .remaining(&[ppo, radar], &[(lstm1, 20.0)], 2)
            .expect("known");
        assert!((left - (100.0 + 300.0 + 30.0) / 2.0).abs() < 1e-9, "{left}");
        let overdue = eta.remaining(&[], &[(lstm1, 80.0)], 1).expect("known");
        assert_eq!(overdue, 0.0);
    }
}
