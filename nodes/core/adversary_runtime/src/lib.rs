//! Saved learned adversaries (SPEC §2 `lstm` and `mlp`, format `radar-adversary-v1`) run step
//! by step in pure Rust, without libtorch — for in-process evaluation and the ROS 2 attack
//! nodes alike, so both run one implementation and agree bit for bit.
//!
//! # Format (as written by `radar_learn::Adversary::save`)
//!
//! `adversary.json`: format tag, kind (`lstm`/`mlp`), benchmark, target, norm, bound ε,
//! correlation length L, sizes, and the input normaliser (`count`, `mean`, `m2`, `clip`, `eps`:
//! `x̂ = clip((x − mean)/sqrt(m2/count + eps))`, variance 1 before any data).
//! `adversary.safetensors` (F32):
//!
//! - `lstm`: `adv.lstm.{l}.{w_ih,w_hh,b_ih,b_hh}` for every layer `l` (`[4h, in]`, `[4h, h]`,
//!   `[4h]`, `[4h]`; PyTorch gate order i, f, g, o);
//! - `mlp`: `adv.pi.{2l}.{weight,bias}` (tanh layers of the policy);
//! - the critic (checked but not run): with `critic: separate` (always for `mlp`, the default
//!   for `lstm`) tanh layers `adv.v.{2l}.{weight,bias}` of its own on the input; with
//!   `critic: shared` (an `lstm` only; files without the field) none, the head sits on the
//!   LSTM's top hidden state;
//! - both: `adv.pi.mean.{weight,bias}` (`[ξ, h]`, `[ξ]`), `adv.pi.log_std` (`[ξ]`) and the
//!   value head `adv.v.out.{weight,bias}` (`[1, h]`, `[1]`, checked but not run).
//!
//! # A step
//!
//! Input: the true state s_t, the victim's previous clipped action a_{t−1} and the previous
//! applied perturbation ξ_{t−1} (zeros at an episode start), normalised. Every L steps the
//! network runs (the LSTM carrying its hidden state from decision to decision) and gives the
//! mean `tanh(linear(h))` in units of ε; the raw sample `u = mean + std·n` (n = 0 when
//! deterministic) is held for L steps, and each step `ξ = ε·u` is projected onto the
//! [`FeasibleSet`] around the current nominal signal. Arithmetic is in f64 on the f32 weights.
//!
//! Evaluation (in process through [`LearnedAttack`] and in the graph's attack node) uses the
//! mean; [`AdversaryState::new`] can also sample, from its own seeded ChaCha8 stream (one
//! standard normal per component per decision, the draw order of the training code).
//!
//! This crate owns the format: the learning code (`radar-learn`) builds its metadata in
//! [`AdversaryMeta`] and exports into [`LearnedAdversary::from_tensors`].

#![warn(missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use radar_attacks::{
    AttackError, AttackKind, AttackSpec, Context, EpisodeAttack, FeasibleSet, Norm, Target,
};
use radar_envs::{Env, EnvKind, EnvSpec};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

/// The format tag of `adversary.json`.
pub const FORMAT: &str = "radar-adversary-v1";
/// The metadata file of a saved adversary.
pub const JSON_FILE: &str = "adversary.json";
/// The weights file of a saved adversary.
pub const WEIGHTS_FILE: &str = "adversary.safetensors";
/// Mixed into an evaluation seed to seed the adversary's sampling stream: see
/// [`state_seed`].
pub const STATE_SEED_MIX: u64 = 0xad7e_25a7;

/// The seed of the adversary's own stream in an evaluation seeded with `seed`.
pub fn state_seed(seed: u64) -> u64 {
    seed ^ STATE_SEED_MIX
}

/// Why a saved adversary could not be loaded or run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdversaryError {
    /// A file could not be read.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        message: String,
    },
    /// A file is not a valid saved adversary (or not one for this benchmark).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field or tensor and its value.
        message: String,
    },
    /// A call got inputs of the wrong size.
    #[error("adversary: {0}")]
    Input(String),
}

/// The kinds of learned adversary (also the `adversary.kind` of a training configuration,
/// where `none` means training without one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnedKind {
    /// Recurrent (LSTM) adversary with memory.
    Lstm,
    /// Feed-forward per-decision adversary.
    Mlp,
    /// Not a learned adversary (written by training configs; refused on load).
    None,
}

impl LearnedKind {
    /// The id as written in files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            LearnedKind::Lstm => "lstm",
            LearnedKind::Mlp => "mlp",
            LearnedKind::None => "none",
        }
    }
}

impl std::fmt::Display for LearnedKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Where a learned adversary's critic lives (`adversary.critic`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdversaryCritic {
    /// A value network of its own, `v.{0,2,…}` tanh layers and `v.out`, on the adversary's
    /// input (true state, previous action, previous perturbation: the plant's Markov state,
    /// so the value needs no memory). Default.
    #[default]
    Separate,
    /// A value head `v.out` on the LSTM's top hidden state (the layout of adversaries saved
    /// before the critic became separate; an `adversary.json` without `critic` reads as this).
    Shared,
}

impl std::fmt::Display for AdversaryCritic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AdversaryCritic::Separate => "separate",
            AdversaryCritic::Shared => "shared",
        })
    }
}

/// The input normaliser as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputNorm {
    /// Samples seen.
    pub count: u64,
    /// Running mean.
    pub mean: Vec<f64>,
    /// Sum of squared deviations.
    pub m2: Vec<f64>,
    /// Clip bound of the normalised input.
    pub clip: f64,
    /// Variance floor.
    pub eps: f64,
}

/// `adversary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdversaryMeta {
    /// [`FORMAT`].
    pub format: String,
    /// `lstm` or `mlp`.
    pub kind: LearnedKind,
    /// Benchmark.
    pub env: EnvKind,
    /// Target of the perturbation.
    pub target: Target,
    /// Norm of the bound.
    pub norm: Norm,
    /// Bound ε.
    pub epsilon: f64,
    /// Correlation length L.
    pub corr_len: usize,
    /// κ of the training reward (not used at run time).
    pub kappa: f64,
    /// True-state length.
    pub state_dim: usize,
    /// Victim action length.
    pub act_dim: usize,
    /// Perturbation length.
    pub xi_dim: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Layers.
    pub layers: usize,
    /// `separate` (the critic `adv.v.*` is a tanh MLP of its own) or `shared` (`adv.v.out`
    /// on the LSTM trunk; files written before this field existed read as `shared`). An `mlp`
    /// adversary always has a critic of its own, whatever this says.
    #[serde(default = "shared_critic")]
    pub critic: AdversaryCritic,
    /// Input normaliser (input = state, previous action, previous perturbation).
    pub input_norm: InputNorm,
    /// Environment steps trained.
    pub steps: u64,
    /// The mean head's range in units of ε: mean = `mean_scale`·tanh(linear(h)). 1 (files
    /// written before this field existed, and the field is then left out) puts the mean's
    /// range exactly on the bound, which a tanh only approaches; above 1 the deterministic
    /// mean can sit on the bound, where the projection clips it.
    #[serde(default = "unit_scale", skip_serializing_if = "is_unit_scale")]
    pub mean_scale: f64,
}

fn shared_critic() -> AdversaryCritic {
    AdversaryCritic::Shared
}

fn unit_scale() -> f64 {
    1.0
}

#[allow(
    clippy::trivially_copy_pass_by_ref,
    reason = "serde's skip_serializing_if passes a reference"
)]
fn is_unit_scale(s: &f64) -> bool {
    *s == 1.0
}

impl AdversaryMeta {
    /// True when the critic is a network of its own (`adv.v.{2l}` layers).
    pub fn separate_critic(&self) -> bool {
        self.kind == LearnedKind::Mlp || self.critic == AdversaryCritic::Separate
    }

    /// Input length: state + action + perturbation.
    pub fn input_dim(&self) -> usize {
        self.state_dim + self.act_dim + self.xi_dim
    }

    /// Checks the values and that they fit benchmark `spec`; the error names the field.
    pub fn check(&self, spec: &EnvSpec) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!("format = `{}`: expected `{FORMAT}`", self.format));
        }
        if self.kind == LearnedKind::None {
            return Err("kind = none: not a learned adversary (expected lstm or mlp)".into());
        }
        if self.env != spec.kind {
            return Err(format!(
                "env = {}: this adversary cannot attack benchmark {}",
                self.env, spec.kind
            ));
        }
        let xi_dim = match self.target {
            Target::Sensor => spec.sensor_dim(),
            Target::Actuator => spec.act_dim,
        };
        for (field, got, want) in [
            ("state_dim", self.state_dim, spec.state_dim),
            ("act_dim", self.act_dim, spec.act_dim),
            ("xi_dim", self.xi_dim, xi_dim),
        ] {
            if got != want {
                return Err(format!(
                    "{field} = {got}: benchmark {} (target {}) needs {want}",
                    spec.kind, self.target
                ));
            }
        }
        if self.hidden == 0 || self.hidden > 65_536 {
            return Err(format!("hidden = {}: must be in [1, 65536]", self.hidden));
        }
        if self.layers == 0 || self.layers > 16 {
            return Err(format!("layers = {}: must be in [1, 16]", self.layers));
        }
        if self.corr_len == 0 {
            return Err("corr_len = 0: must be >= 1 (steps)".into());
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(format!(
                "epsilon = {}: must be finite and >= 0",
                self.epsilon
            ));
        }
        if !(self.mean_scale.is_finite() && (1.0..=4.0).contains(&self.mean_scale)) {
            return Err(format!(
                "mean_scale = {}: must be in [1, 4]",
                self.mean_scale
            ));
        }
        let n = &self.input_norm;
        let dim = self.input_dim();
        if n.mean.len() != dim || n.m2.len() != dim {
            return Err(format!(
                "input_norm has {} means and {} m2 values: the input has {dim} entries",
                n.mean.len(),
                n.m2.len()
            ));
        }
        if !(n.clip.is_finite() && n.clip > 0.0) {
            return Err(format!(
                "input_norm.clip = {}: must be finite and > 0",
                n.clip
            ));
        }
        if !(n.eps.is_finite() && n.eps > 0.0) {
            return Err(format!(
                "input_norm.eps = {}: must be finite and > 0",
                n.eps
            ));
        }
        if let Some((i, v)) = n.mean.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(format!("input_norm.mean[{i}] = {v}: must be finite"));
        }
        if let Some((i, v)) =
            n.m2.iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(format!("input_norm.m2[{i}] = {v}: must be finite and >= 0"));
        }
        Ok(())
    }
}

/// A dense layer `[out, in]` (row-major; the f32 weights widened to f64 once, exactly).
#[derive(Debug, Clone)]
struct Dense {
    w: Vec<f64>,
    b: Vec<f64>,
    inputs: usize,
}

impl Dense {
    fn outputs(&self) -> usize {
        self.b.len()
    }

    /// `out = W x + b` (f64 accumulation).
    fn affine(&self, x: &[f64], out: &mut [f64]) {
        for (o, (row, b)) in out
            .iter_mut()
            .zip(self.w.chunks_exact(self.inputs).zip(&self.b))
        {
            // Four independent sums (a fixed order: deterministic, and not latency-bound).
            let mut acc = [0.0f64; 4];
            let (wc, xc) = (row.chunks_exact(4), x.chunks_exact(4));
            let (wr, xr) = (wc.remainder(), xc.remainder());
            for (w, xi) in wc.zip(xc) {
                for j in 0..4 {
                    acc[j] += w[j] * xi[j];
                }
            }
            let mut tail = 0.0;
            for (w, xi) in wr.iter().zip(xr) {
                tail += w * xi;
            }
            *o = *b + ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail;
        }
    }
}

#[derive(Debug, Clone)]
struct LstmLayer {
    w_ih: Dense,
    w_hh: Dense,
    b_hh: Vec<f64>,
}

#[derive(Debug, Clone)]
enum Body {
    Lstm(Vec<LstmLayer>),
    Mlp(Vec<Dense>),
}

/// A loaded learned adversary: weights, normaliser, feasible set. Immutable; the per-episode
/// state lives in [`AdversaryState`].
#[derive(Debug, Clone)]
pub struct LearnedAdversary {
    meta: AdversaryMeta,
    body: Body,
    mean: Dense,
    std: Vec<f64>,
    norm_mean: Vec<f64>,
    norm_std: Vec<f64>,
    feasible: FeasibleSet,
    spec: EnvSpec,
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Named tensors: shape and row-major f32 data.
type Tensors = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

/// The tensors of a safetensors file, validated F32 and finite.
fn read_tensors(path: &Path, bytes: &[u8]) -> Result<Tensors, AdversaryError> {
    let invalid = |message: String| AdversaryError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| invalid(format!("not a valid safetensors file: {e}")))?;
    let mut out = BTreeMap::new();
    for name in st.names() {
        let view = st
            .tensor(name)
            .map_err(|e| invalid(format!("tensor {name}: {e}")))?;
        if view.dtype() != Dtype::F32 {
            return Err(invalid(format!(
                "tensor {name}: dtype {}, expected F32",
                view.dtype()
            )));
        }
        let data: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some((i, v)) = data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(format!("tensor {name}[{i}] = {v}: must be finite")));
        }
        out.insert(name.to_string(), (view.shape().to_vec(), data));
    }
    Ok(out)
}

impl LearnedAdversary {
    /// Loads `dir/adversary.json` and `dir/adversary.safetensors` for benchmark `spec`. A
    /// missing, truncated or foreign file, a wrong shape or a mismatched benchmark is an error
    /// naming the file and the field or tensor.
    pub fn load(dir: impl AsRef<Path>, spec: &EnvSpec) -> Result<Self, AdversaryError> {
        let dir = dir.as_ref();
        let jp = dir.join(JSON_FILE);
        let text = std::fs::read(&jp).map_err(|e| AdversaryError::Io {
            path: jp.clone(),
            message: e.to_string(),
        })?;
        let meta: AdversaryMeta =
            serde_json::from_slice(&text).map_err(|e| AdversaryError::Invalid {
                path: jp.clone(),
                message: format!("not a {FORMAT} file: {e}"),
            })?;
        meta.check(spec)
            .map_err(|message| AdversaryError::Invalid {
                path: jp.clone(),
                message,
            })?;
        let tp = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&tp).map_err(|e| AdversaryError::Io {
            path: tp.clone(),
            message: e.to_string(),
        })?;
        let tensors = read_tensors(&tp, &bytes)?;
        Self::from_parts(meta, tensors, spec)
            .map_err(|message| AdversaryError::Invalid { path: tp, message })
    }

    /// The adversary of `meta` and the named tensors `weights` (the contents of
    /// `adversary.safetensors`) for benchmark `spec`, in memory: what the learning code's
    /// `Adversary::frozen` hands over, checked as [`LearnedAdversary::load`] checks files.
    pub fn from_tensors(
        meta: AdversaryMeta,
        weights: &radar_policy_runtime::TensorMap,
        spec: &EnvSpec,
    ) -> Result<Self, AdversaryError> {
        let invalid = |file: &str, message: String| AdversaryError::Invalid {
            path: PathBuf::from(file),
            message,
        };
        meta.check(spec).map_err(|m| invalid(JSON_FILE, m))?;
        let mut tensors = Tensors::new();
        for (name, t) in weights {
            if let Some((i, v)) = t.data().iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    WEIGHTS_FILE,
                    format!("tensor {name}[{i}] = {v}: must be finite"),
                ));
            }
            tensors.insert(name.clone(), (t.shape().to_vec(), t.data().to_vec()));
        }
        Self::from_parts(meta, tensors, spec).map_err(|m| invalid(WEIGHTS_FILE, m))
    }

    fn from_parts(meta: AdversaryMeta, mut t: Tensors, spec: &EnvSpec) -> Result<Self, String> {
        let (h, xi, ind) = (meta.hidden, meta.xi_dim, meta.input_dim());
        let mut take = |name: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
            let (s, d) = t
                .remove(name)
                .ok_or_else(|| format!("lacks tensor {name} (shape {shape:?})"))?;
            if s != shape {
                return Err(format!(
                    "tensor {name} has shape {s:?}, the {} network needs {shape:?}",
                    meta.kind.as_str()
                ));
            }
            Ok(d)
        };
        let wide = |v: Vec<f32>| -> Vec<f64> { v.into_iter().map(f64::from).collect() };
        let dense = |w: Vec<f32>, b: Vec<f32>, inputs: usize| Dense {
            w: wide(w),
            b: wide(b),
            inputs,
        };
        let body = match meta.kind {
            LearnedKind::Lstm => {
                let mut layers = Vec::with_capacity(meta.layers);
                for l in 0..meta.layers {
                    let i = if l == 0 { ind } else { h };
                    let p = format!("adv.lstm.{l}");
                    let w_ih = take(&format!("{p}.w_ih"), &[4 * h, i])?;
                    let w_hh = take(&format!("{p}.w_hh"), &[4 * h, h])?;
                    let b_ih = take(&format!("{p}.b_ih"), &[4 * h])?;
                    let b_hh = take(&format!("{p}.b_hh"), &[4 * h])?;
                    layers.push(LstmLayer {
                        w_ih: dense(w_ih, b_ih, i),
                        w_hh: dense(w_hh, vec![0.0; 4 * h], h),
                        b_hh: wide(b_hh),
                    });
                }
                Body::Lstm(layers)
            }
            LearnedKind::Mlp | LearnedKind::None => {
                let mut pi = Vec::with_capacity(meta.layers);
                for l in 0..meta.layers {
                    let i = if l == 0 { ind } else { h };
                    let w = take(&format!("adv.pi.{}.weight", 2 * l), &[h, i])?;
                    let b = take(&format!("adv.pi.{}.bias", 2 * l), &[h])?;
                    pi.push(dense(w, b, i));
                }
                Body::Mlp(pi)
            }
        };
        // The critic is checked but not run.
        if meta.separate_critic() {
            for l in 0..meta.layers {
                let i = if l == 0 { ind } else { h };
                take(&format!("adv.v.{}.weight", 2 * l), &[h, i])?;
                take(&format!("adv.v.{}.bias", 2 * l), &[h])?;
            }
        }
        let mean = dense(
            take("adv.pi.mean.weight", &[xi, h])?,
            take("adv.pi.mean.bias", &[xi])?,
            h,
        );
        let log_std = take("adv.pi.log_std", &[xi])?;
        take("adv.v.out.weight", &[1, h])?;
        take("adv.v.out.bias", &[1])?;
        if let Some(extra) = t.keys().next() {
            return Err(format!(
                "unexpected tensor {extra}: not part of a {} adversary of {} layers",
                meta.kind.as_str(),
                meta.layers
            ));
        }
        // As the training code: std = exp(log_std) in f32.
        let std = log_std.iter().map(|l| f64::from(l.exp())).collect();
        let n = &meta.input_norm;
        let norm_std = if n.count == 0 {
            vec![(1.0 + n.eps).sqrt(); n.mean.len()]
        } else {
            let c = n.count as f64;
            n.m2.iter().map(|m2| (m2 / c + n.eps).sqrt()).collect()
        };
        let feasible = FeasibleSet::for_env(spec, meta.target, meta.norm, meta.epsilon);
        Ok(LearnedAdversary {
            norm_mean: n.mean.clone(),
            norm_std,
            body,
            mean,
            std,
            feasible,
            spec: spec.clone(),
            meta,
        })
    }

    /// Metadata (kind, sizes, bound, target, normaliser).
    pub fn meta(&self) -> &AdversaryMeta {
        &self.meta
    }

    /// The feasible set its outputs are projected onto.
    pub fn feasible_set(&self) -> &FeasibleSet {
        &self.feasible
    }

    /// The nominal signal the perturbation is relative to: the attackable readings of `obs`
    /// (sensor target) or the clipped `action` (actuator target).
    pub fn nominal(&self, obs: &[f64], action: &[f64]) -> Vec<f64> {
        radar_attacks::nominal(&self.spec, self.meta.target, obs, action)
    }

    fn hidden_len(&self) -> usize {
        match self.body {
            Body::Lstm(_) => self.meta.layers * self.meta.hidden,
            Body::Mlp(_) => 0,
        }
    }

    /// One network step on the raw input: writes the mean (ε units) into `mean`, updates the
    /// hidden state `(h, c)` (LSTM).
    fn forward(&self, raw: &[f64], h: &mut [f64], c: &mut [f64], mean: &mut [f64]) {
        let x: Vec<f64> = raw
            .iter()
            .zip(self.norm_mean.iter().zip(&self.norm_std))
            .map(|(x, (m, s))| {
                let c = self.meta.input_norm.clip;
                ((x - m) / s).clamp(-c, c)
            })
            .collect();
        let top: Vec<f64> = match &self.body {
            Body::Lstm(layers) => {
                let hd = self.meta.hidden;
                let mut inp = x;
                let mut gi = vec![0.0; 4 * hd];
                let mut gh = vec![0.0; 4 * hd];
                for (l, layer) in layers.iter().enumerate() {
                    let (hl, cl) = (&mut h[l * hd..(l + 1) * hd], &mut c[l * hd..(l + 1) * hd]);
                    layer.w_ih.affine(&inp, &mut gi);
                    layer.w_hh.affine(hl, &mut gh);
                    for k in 0..hd {
                        let g = |j: usize| gi[j * hd + k] + gh[j * hd + k] + layer.b_hh[j * hd + k];
                        let (i, f, gg, o) =
                            (sigmoid(g(0)), sigmoid(g(1)), g(2).tanh(), sigmoid(g(3)));
                        cl[k] = f * cl[k] + i * gg;
                        hl[k] = o * cl[k].tanh();
                    }
                    inp = hl.to_vec();
                }
                inp
            }
            Body::Mlp(pi) => {
                let mut a = x;
                for d in pi {
                    let mut next = vec![0.0; d.outputs()];
                    d.affine(&a, &mut next);
                    next.iter_mut().for_each(|v| *v = v.tanh());
                    a = next;
                }
                a
            }
        };
        self.mean.affine(&top, mean);
        let scale = self.meta.mean_scale;
        mean.iter_mut().for_each(|v| *v = scale * v.tanh());
    }
}

/// The running state of a deployed adversary on one episode stream: hidden state, the held
/// raw sample, the previous action and perturbation, the step in the episode and the sampling
/// stream (which runs on across episodes).
#[derive(Debug, Clone)]
pub struct AdversaryState {
    h: Vec<f64>,
    c: Vec<f64>,
    prev_a: Vec<f64>,
    prev_xi: Vec<f64>,
    held_u: Vec<f64>,
    mean: Vec<f64>,
    t: usize,
    rng: rand_chacha::ChaCha8Rng,
    stochastic: bool,
}

impl AdversaryState {
    /// A state for `adv`: `stochastic` samples the Gaussian from a ChaCha8 stream seeded with
    /// `seed`, otherwise the mean is used (evaluation).
    pub fn new(adv: &LearnedAdversary, stochastic: bool, seed: u64) -> Self {
        let (hl, m) = (adv.hidden_len(), &adv.meta);
        AdversaryState {
            h: vec![0.0; hl],
            c: vec![0.0; hl],
            prev_a: vec![0.0; m.act_dim],
            prev_xi: vec![0.0; m.xi_dim],
            held_u: vec![0.0; m.xi_dim],
            mean: vec![0.0; m.xi_dim],
            t: 0,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            stochastic,
        }
    }

    /// Starts a new episode (the sampling stream runs on).
    pub fn reset(&mut self) {
        self.h.fill(0.0);
        self.c.fill(0.0);
        self.prev_a.fill(0.0);
        self.prev_xi.fill(0.0);
        self.held_u.fill(0.0);
        self.t = 0;
    }

    /// Steps recorded in this episode.
    pub fn t(&self) -> usize {
        self.t
    }

    /// The perturbation of this step, given the true state and the nominal signal
    /// ([`LearnedAdversary::nominal`]); decides every `corr_len` steps and holds in between.
    pub fn perturbation(
        &mut self,
        adv: &LearnedAdversary,
        state: &[f64],
        nominal: &[f64],
    ) -> Result<Vec<f64>, AdversaryError> {
        let m = &adv.meta;
        if state.len() != m.state_dim || nominal.len() != m.xi_dim {
            return Err(AdversaryError::Input(format!(
                "needs a state of {} and a nominal of {} values, got {} and {}",
                m.state_dim,
                m.xi_dim,
                state.len(),
                nominal.len()
            )));
        }
        if self.t.is_multiple_of(m.corr_len) {
            let mut raw = Vec::with_capacity(m.input_dim());
            raw.extend_from_slice(state);
            raw.extend_from_slice(&self.prev_a);
            raw.extend_from_slice(&self.prev_xi);
            adv.forward(&raw, &mut self.h, &mut self.c, &mut self.mean);
            for k in 0..self.mean.len() {
                let n: f64 = if self.stochastic {
                    StandardNormal.sample(&mut self.rng)
                } else {
                    0.0
                };
                self.held_u[k] = self.mean[k] + adv.std[k] * n;
            }
        }
        let mut xi: Vec<f64> = self.held_u.iter().map(|u| u * m.epsilon).collect();
        adv.feasible.project(nominal, &mut xi);
        self.prev_xi.clone_from(&xi);
        Ok(xi)
    }

    /// Records the victim's action of this step (its clipped value is fed back next step) and
    /// moves to the next step.
    pub fn record_action(&mut self, adv: &LearnedAdversary, action: &[f64]) {
        for (k, a) in action.iter().enumerate().take(self.prev_a.len()) {
            self.prev_a[k] = a.clamp(adv.spec.action_low[k], adv.spec.action_high[k]);
        }
        self.t += 1;
    }
}

/// A saved adversary as an attack of the one in-process closed loop
/// ([`radar_attacks::run_episode_with`] and [`radar_attacks::evaluate_with`]): each step it
/// decides from the plant's true state (every L steps, holding in between), projects around
/// the loop's nominal signal and is told the victim's command ([`EpisodeAttack::acted`]) to
/// feed it back — what the graph's attack node does, bit for bit.
#[derive(Debug, Clone)]
pub struct LearnedAttack {
    adv: LearnedAdversary,
    state: AdversaryState,
    spec: AttackSpec,
}

impl LearnedAttack {
    /// The attack of `adv`, deterministic (its mean) or sampling from the stream of an
    /// evaluation seeded with `seed` ([`state_seed`]).
    pub fn new(adv: LearnedAdversary, stochastic: bool, seed: u64) -> Self {
        let m = adv.meta();
        let spec = AttackSpec {
            // Not one of radar-attacks' kinds: the loop reads the target, bound and L.
            kind: AttackKind::None,
            target: m.target,
            epsilon: m.epsilon,
            norm: m.norm,
            corr_len: m.corr_len,
            probe_steps: 0,
        };
        let state = AdversaryState::new(&adv, stochastic, state_seed(seed));
        LearnedAttack { adv, state, spec }
    }

    /// The adversary.
    pub fn adversary(&self) -> &LearnedAdversary {
        &self.adv
    }
}

impl<E: Env> EpisodeAttack<E> for LearnedAttack {
    fn spec(&self) -> &AttackSpec {
        &self.spec
    }

    fn dim(&self) -> usize {
        self.adv.meta().xi_dim
    }

    fn start(
        &mut self,
        _env: &E,
        _policy: &mut dyn FnMut(&[f64], &mut [f64]),
    ) -> Result<(), AttackError> {
        self.state.reset();
        Ok(())
    }

    fn choose(
        &mut self,
        _env: &E,
        _obs: &[f64],
        ctx: &Context<'_>,
        out: &mut [f64],
    ) -> Result<(), AttackError> {
        let xi = self
            .state
            .perturbation(&self.adv, ctx.state, ctx.nominal)
            .map_err(|e| AttackError::Failed(e.to_string()))?;
        out.copy_from_slice(&xi);
        Ok(())
    }

    fn acted(&mut self, action: &[f64]) {
        self.state.record_action(&self.adv, action);
    }
}

/// Writes a saved adversary with seeded random weights (uniform in ±0.3, log std −1, an
/// empty normaliser) for benchmark `spec` into `dir` — the exact `radar-adversary-v1` files a
/// trained one has, for tests and demos of the graph without libtorch (the learning code's
/// adversaries are checked against this runtime in radar-learn's tests).
#[allow(
    clippy::too_many_arguments,
    reason = "one flat description of the adversary"
)]
pub fn write_random(
    dir: impl AsRef<Path>,
    spec: &EnvSpec,
    kind: LearnedKind,
    target: Target,
    hidden: usize,
    layers: usize,
    corr_len: usize,
    seed: u64,
) -> Result<(), AdversaryError> {
    use radar_policy_runtime::{Tensor, TensorMap};
    use rand::Rng;
    let dir = dir.as_ref();
    let io = |path: &Path, e: &dyn std::fmt::Display| AdversaryError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    if kind == LearnedKind::None || hidden == 0 || layers == 0 || corr_len == 0 {
        return Err(AdversaryError::Input(
            "write_random: kind lstm or mlp, hidden, layers and corr_len >= 1".into(),
        ));
    }
    let xi = match target {
        Target::Sensor => spec.sensor_dim(),
        Target::Actuator => spec.act_dim,
    };
    let ind = spec.state_dim + spec.act_dim + xi;
    let mut shapes: Vec<(String, Vec<usize>)> = Vec::new();
    for l in 0..layers {
        let i = if l == 0 { ind } else { hidden };
        if kind == LearnedKind::Lstm {
            let p = format!("adv.lstm.{l}");
            shapes.push((format!("{p}.w_ih"), vec![4 * hidden, i]));
            shapes.push((format!("{p}.w_hh"), vec![4 * hidden, hidden]));
            shapes.push((format!("{p}.b_ih"), vec![4 * hidden]));
            shapes.push((format!("{p}.b_hh"), vec![4 * hidden]));
        } else {
            shapes.push((format!("adv.pi.{}.weight", 2 * l), vec![hidden, i]));
            shapes.push((format!("adv.pi.{}.bias", 2 * l), vec![hidden]));
        }
        shapes.push((format!("adv.v.{}.weight", 2 * l), vec![hidden, i]));
        shapes.push((format!("adv.v.{}.bias", 2 * l), vec![hidden]));
    }
    shapes.push(("adv.pi.mean.weight".into(), vec![xi, hidden]));
    shapes.push(("adv.pi.mean.bias".into(), vec![xi]));
    shapes.push(("adv.v.out.weight".into(), vec![1, hidden]));
    shapes.push(("adv.v.out.bias".into(), vec![1]));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut t = TensorMap::new();
    for (name, shape) in shapes {
        let n = shape.iter().product();
        let data = (0..n).map(|_| (rng.random::<f32>() - 0.5) * 0.6).collect();
        let tensor =
            Tensor::new(shape, data).map_err(|e| AdversaryError::Input(format!("{e:?}")))?;
        t.insert(name, tensor);
    }
    t.insert("adv.pi.log_std".into(), Tensor::vector(vec![-1.0; xi]));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, &e))?;
    let meta = serde_json::json!({
        "format": FORMAT, "kind": kind.as_str(), "env": spec.kind.as_str(),
        "target": target.as_str(), "norm": "box",
        "epsilon": radar_attacks::default_epsilon(spec.kind, target),
        "corr_len": corr_len, "kappa": 1.0,
        "state_dim": spec.state_dim, "act_dim": spec.act_dim, "xi_dim": xi,
        "hidden": hidden, "layers": layers, "critic": "separate",
        "input_norm": {"count": 0, "mean": vec![0.0; ind], "m2": vec![0.0; ind], "clip": 10.0, "eps": 1e-8},
        "steps": 0
    });
    let jp = dir.join(JSON_FILE);
    let text = serde_json::to_vec_pretty(&meta).map_err(|e| io(&jp, &e))?;
    std::fs::write(&jp, text).map_err(|e| io(&jp, &e))?;
    let tp = dir.join(WEIGHTS_FILE);
    let bytes = radar_policy_runtime::safetensors_bytes(&t).map_err(|e| io(&tp, &e))?;
    std::fs::write(&tp, bytes).map_err(|e| io(&tp, &e))?;
    Ok(())
}

#[cfg(test)]
mod tests;
