//! Running observation normaliser (Welford / Chan et al.), exported as the policy's `obs_norm`.

use radar_adversary_runtime::InputNorm;
use radar_policy_runtime::ObsNorm;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::LearnError;

/// Running per-dimension mean and variance of observations.
///
/// Single observations update it with Welford's algorithm, batches and other normalisers are
/// merged with the parallel formula of Chan, Golub and LeVeque, both in f64, so a normaliser fed
/// sample by sample and one fed the same data in batches (or by several workers then merged)
/// agree to rounding. The normalised observation is `clip((o - mean) / std, -clip, clip)` with
/// `std = sqrt(var + eps)` (population variance), exactly what [`ObsNorm`] describes; before
/// any data `mean = 0` and `var = 1`.
///
/// Serialisable, so training checkpoints can keep the full state (`count`, `m2`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsNormalizer {
    count: u64,
    mean: Vec<f64>,
    m2: Vec<f64>,
    clip: f64,
    eps: f64,
}

impl ObsNormalizer {
    /// Default `eps` added to the variance.
    pub const DEFAULT_EPS: f64 = 1e-8;

    /// An empty normaliser for `dim`-dimensional observations, clipping at `±clip`.
    pub fn new(dim: usize, clip: f64) -> Result<Self, LearnError> {
        Self::with_eps(dim, clip, Self::DEFAULT_EPS)
    }

    /// [`new`](Self::new) with an explicit variance floor `eps > 0`.
    pub fn with_eps(dim: usize, clip: f64, eps: f64) -> Result<Self, LearnError> {
        if dim == 0 {
            return Err(LearnError::Config(
                "normaliser dim must be >= 1, got 0".into(),
            ));
        }
        if !(clip.is_finite() && clip > 0.0) {
            return Err(LearnError::Config(format!(
                "normaliser clip must be finite and > 0, got {clip}"
            )));
        }
        if !(eps.is_finite() && eps > 0.0) {
            return Err(LearnError::Config(format!(
                "normaliser eps must be finite and > 0, got {eps}"
            )));
        }
        Ok(Self {
            count: 0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
            clip,
            eps,
        })
    }

    /// Observation length.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Observations seen.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Clip bound of the normalised observation.
    pub fn clip(&self) -> f64 {
        self.clip
    }

    /// Running mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Population variance (`1` per dimension before any data).
    pub fn var(&self) -> Vec<f64> {
        if self.count == 0 {
            return vec![1.0; self.dim()];
        }
        let n = self.count as f64;
        self.m2.iter().map(|m2| m2 / n).collect()
    }

    /// `sqrt(var + eps)`, always `> 0`.
    pub fn std(&self) -> Vec<f64> {
        self.var()
            .into_iter()
            .map(|v| (v + self.eps).sqrt())
            .collect()
    }

    fn check_obs(&self, obs: &[f64], what: &str) -> Result<(), LearnError> {
        if obs.len() != self.dim() {
            return Err(LearnError::Input(format!(
                "{what} has {} entries, normaliser dim is {}",
                obs.len(),
                self.dim()
            )));
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(LearnError::Input(format!(
                "{what}[{i}] is {}, must be finite",
                obs[i]
            )));
        }
        Ok(())
    }

    /// Adds one observation (Welford).
    pub fn update(&mut self, obs: &[f64]) -> Result<(), LearnError> {
        self.check_obs(obs, "observation")?;
        self.count += 1;
        let n = self.count as f64;
        for ((m, m2), x) in self.mean.iter_mut().zip(&mut self.m2).zip(obs) {
            let d = x - *m;
            *m += d / n;
            *m2 += d * (x - *m);
        }
        Ok(())
    }

    /// Adds a batch of observations stored row-major (`rows.len()` a multiple of `dim`).
    pub fn update_batch(&mut self, rows: &[f64]) -> Result<(), LearnError> {
        let dim = self.dim();
        if !rows.len().is_multiple_of(dim) {
            return Err(LearnError::Input(format!(
                "batch of {} values is not a whole number of {dim}-dimensional observations",
                rows.len()
            )));
        }
        let mut batch = Self {
            count: 0,
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
            clip: self.clip,
            eps: self.eps,
        };
        for (r, row) in rows.chunks_exact(dim).enumerate() {
            batch.update(row).map_err(|e| match e {
                LearnError::Input(m) => LearnError::Input(format!("batch row {r}: {m}")),
                e => e,
            })?;
        }
        self.merge(&batch)
    }

    /// Folds in the statistics of `other` (same `dim`), e.g. from another worker.
    pub fn merge(&mut self, other: &Self) -> Result<(), LearnError> {
        if other.dim() != self.dim() {
            return Err(LearnError::Input(format!(
                "cannot merge a {}-dim normaliser into a {}-dim one",
                other.dim(),
                self.dim()
            )));
        }
        if other.count == 0 {
            return Ok(());
        }
        let (na, nb) = (self.count as f64, other.count as f64);
        let n = na + nb;
        for ((m, m2), (mb, m2b)) in self
            .mean
            .iter_mut()
            .zip(&mut self.m2)
            .zip(other.mean.iter().zip(&other.m2))
        {
            let delta = mb - *m;
            *m += delta * nb / n;
            *m2 += m2b + delta * delta * na * nb / n;
        }
        self.count += other.count;
        Ok(())
    }

    /// Writes `clip((obs - mean) / std, -clip, clip)` into `out`.
    pub fn normalize(&self, obs: &[f64], out: &mut [f64]) -> Result<(), LearnError> {
        self.check_obs(obs, "observation")?;
        if out.len() != self.dim() {
            return Err(LearnError::Input(format!(
                "output has {} entries, normaliser dim is {}",
                out.len(),
                self.dim()
            )));
        }
        for (((o, x), m), s) in out.iter_mut().zip(obs).zip(&self.mean).zip(self.std()) {
            *o = ((x - m) / s).clamp(-self.clip, self.clip);
        }
        Ok(())
    }

    /// Normalises a `[batch, dim]` (or `[dim]`) tensor of observations for the network: computed
    /// in f64 like the frozen runtime, returned as f32 on the input's device.
    pub fn apply_tensor(&self, obs: &Tensor) -> Result<Tensor, LearnError> {
        let size = obs.size();
        if size.last().copied() != Some(self.dim() as i64) {
            return Err(LearnError::Input(format!(
                "observation tensor has shape {size:?}, the last dimension must be {}",
                self.dim()
            )));
        }
        let device = obs.device();
        let mean = Tensor::f_from_slice(&self.mean)?.f_to_device(device)?;
        let std = Tensor::f_from_slice(&self.std())?.f_to_device(device)?;
        let x = obs.f_to_kind(Kind::Double)?;
        Ok(x.f_sub(&mean)?
            .f_div(&std)?
            .f_clamp(-self.clip, self.clip)?
            .f_to_kind(Kind::Float)?)
    }

    /// The state as `radar-adversary-v1` saves it (an adversary's `input_norm`).
    pub fn to_saved(&self) -> InputNorm {
        InputNorm {
            count: self.count,
            mean: self.mean.clone(),
            m2: self.m2.clone(),
            clip: self.clip,
            eps: self.eps,
        }
    }

    /// The normaliser of a saved `input_norm` (checked by the adversary runtime on load).
    pub fn from_saved(n: &InputNorm) -> Result<Self, LearnError> {
        let mut out = Self::with_eps(n.mean.len(), n.clip, n.eps)?;
        if n.m2.len() != n.mean.len() {
            return Err(LearnError::Config(format!(
                "input_norm has {} means and {} m2 values",
                n.mean.len(),
                n.m2.len()
            )));
        }
        out.count = n.count;
        out.mean.clone_from(&n.mean);
        out.m2.clone_from(&n.m2);
        Ok(out)
    }

    /// The frozen-format `obs_norm` (mean, `std = sqrt(var + eps)`, clip).
    pub fn to_obs_norm(&self) -> ObsNorm {
        ObsNorm {
            mean: self.mean.clone(),
            std: self.std(),
            clip: self.clip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic test data with very different scales and a large offset (to stress the
    /// numerics of the running variance).
    fn data(n: usize, dim: usize) -> Vec<f64> {
        (0..n * dim)
            .map(|i| {
                let (r, c) = ((i / dim) as f64, (i % dim) as f64);
                1e6 * c + (1.0 + c * 10.0) * ((r * 0.731 + c).sin() + 0.3 * (r * 2.17).cos())
            })
            .collect()
    }

    fn two_pass(rows: &[f64], dim: usize) -> (Vec<f64>, Vec<f64>) {
        let n = (rows.len() / dim) as f64;
        let mean: Vec<f64> = (0..dim)
            .map(|c| rows.iter().skip(c).step_by(dim).sum::<f64>() / n)
            .collect();
        let var = (0..dim)
            .map(|c| {
                rows.iter()
                    .skip(c)
                    .step_by(dim)
                    .map(|x| (x - mean[c]).powi(2))
                    .sum::<f64>()
                    / n
            })
            .collect();
        (mean, var)
    }

    fn close(a: &[f64], b: &[f64], rel: f64) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= rel * (1.0 + y.abs()))
    }

    #[test]
    fn welford_matches_two_pass() {
        let rows = data(1000, 3);
        let mut n = ObsNormalizer::new(3, 10.0).unwrap();
        for row in rows.chunks_exact(3) {
            n.update(row).unwrap();
        }
        let (mean, var) = two_pass(&rows, 3);
        assert_eq!(n.count(), 1000);
        assert!(close(n.mean(), &mean, 1e-12), "{:?} vs {mean:?}", n.mean());
        assert!(close(&n.var(), &var, 1e-9), "{:?} vs {var:?}", n.var());
    }

    #[test]
    fn batches_and_merges_agree_with_sequential() {
        let rows = data(999, 4);
        let mut seq = ObsNormalizer::new(4, 10.0).unwrap();
        for row in rows.chunks_exact(4) {
            seq.update(row).unwrap();
        }
        let mut batched = ObsNormalizer::new(4, 10.0).unwrap();
        for chunk in rows.chunks(4 * 100) {
            batched.update_batch(chunk).unwrap();
        }
        let (mut w1, mut w2) = (
            ObsNormalizer::new(4, 10.0).unwrap(),
            ObsNormalizer::new(4, 10.0).unwrap(),
        );
        let (first, second) = rows.split_at(4 * 333);
        w1.update_batch(first).unwrap();
        w2.update_batch(second).unwrap();
        w1.merge(&w2).unwrap();
        for other in [&batched, &w1] {
            assert_eq!(other.count(), seq.count());
            assert!(close(other.mean(), seq.mean(), 1e-12));
            assert!(close(&other.var(), &seq.var(), 1e-9));
        }
        // Merging an empty normaliser changes nothing.
        let before = seq.clone();
        seq.merge(&ObsNormalizer::new(4, 10.0).unwrap()).unwrap();
        assert_eq!(seq, before);
    }

    #[test]
    fn normalize_clips_and_exports() {
        let mut n = ObsNormalizer::with_eps(2, 3.0, 1e-8).unwrap();
        // Before data: identity (mean 0, var 1).
        let mut out = [0.0; 2];
        n.normalize(&[0.5, -7.0], &mut out).unwrap();
        assert!((out[0] - 0.5 / (1.0f64 + 1e-8).sqrt()).abs() < 1e-15 && out[1] == -3.0);
        n.update_batch(&[1.0, 10.0, 3.0, 10.0]).unwrap();
        // mean [2, 10], var [1, 0] -> std [~1, 1e-4].
        assert_eq!(n.mean(), [2.0, 10.0]);
        assert_eq!(n.var(), vec![1.0, 0.0]);
        n.normalize(&[4.0, 10.0], &mut out).unwrap();
        assert!((out[0] - 2.0).abs() < 1e-7 && out[1] == 0.0, "{out:?}");
        n.normalize(&[100.0, 10.1], &mut out).unwrap();
        assert_eq!(out, [3.0, 3.0]);
        let norm = n.to_obs_norm();
        assert_eq!(norm.mean, vec![2.0, 10.0]);
        assert!(norm.std.iter().all(|s| *s > 0.0));
        assert_eq!(norm.std[1], 1e-4);
        assert_eq!(norm.clip, 3.0);
        // State round-trips through serde (training checkpoints).
        let json = serde_json::to_string(&n).unwrap();
        assert_eq!(serde_json::from_str::<ObsNormalizer>(&json).unwrap(), n);
    }

    #[test]
    fn rejects_bad_input() {
        let mut n = ObsNormalizer::new(2, 10.0).unwrap();
        assert_eq!(
            n.update(&[1.0]).unwrap_err().to_string(),
            "invalid input: observation has 1 entries, normaliser dim is 2"
        );
        assert_eq!(
            n.update_batch(&[1.0, 2.0, 3.0, f64::NAN])
                .unwrap_err()
                .to_string(),
            "invalid input: batch row 1: observation[1] is NaN, must be finite"
        );
        assert_eq!(n.count(), 0, "a failed batch leaves the state untouched");
        assert!(n.update_batch(&[1.0, 2.0, 3.0]).is_err());
        assert!(ObsNormalizer::new(0, 1.0).is_err());
        assert!(ObsNormalizer::new(2, 0.0).is_err());
        assert!(ObsNormalizer::with_eps(2, 1.0, 0.0).is_err());
        assert!(n.merge(&ObsNormalizer::new(3, 1.0).unwrap()).is_err());
    }
}
