//! Learned adversaries (SPEC §2 `lstm` and `mlp`) and their PPO training.
//!
//! # Networks
//!
//! Input at a decision: the true plant state s_t, the victim's previous (clipped) action
//! a_{t−1} and the previous applied perturbation ξ_{t−1}, normalised by the adversary's own
//! running [`ObsNormalizer`]. `lstm`: `layers` LSTM layers of `hidden` cells (PyTorch cell
//! equations, `lstm.{l}.{w_ih,w_hh,b_ih,b_hh}`), a Gaussian head whose mean is
//! `tanh(linear(h))` in units of ε and a learned state-independent `log_std`, and by default
//! (`adversary.critic: separate`, the paper's §4.3) a critic network of its own: a
//! `layers`×`hidden` tanh MLP `v.{0,2,…}` with head `v.out` on the same input (true state,
//! previous action, previous perturbation: the plant's Markov state, so the value needs no
//! memory). `critic: shared` puts `v.out` on the LSTM's top hidden state instead. `mlp`: the
//! same without memory: a `layers`×`hidden` tanh MLP policy and a separate critic MLP of the
//! same size. A sample `u = mean + std·n` becomes `ξ = ε·u`, projected onto the
//! [`FeasibleSet`] (ε-set, then the sensor range or the actuator saturation around the
//! nominal signal). The log-likelihood is taken in `u` (the projection is part of the
//! environment).
//!
//! # Correlation length and rewards
//!
//! The adversary decides every L = `corr_len` steps of the episode and holds its raw sample in
//! between (re-projected every step against the current nominal signal). The reward of a
//! decision is the sum of −r_t + κ c_t over the held steps; decisions are discounted by γ^L.
//! Episodes end by time-limit truncation only, so the adversary's GAE bootstraps the value of
//! the final state there (its input built from the final true state). A hold that crosses the
//! end of a rollout stays pending and is learned from in the next update.
//!
//! # Truncated BPTT
//!
//! During the rollout every decision stores the hidden state before it. For learning, each
//! member's decisions are cut into chunks of at most `seq_len` consecutive decisions of one
//! episode; a chunk starts from its stored hidden state (zero at an episode start) and runs
//! through libtorch's fused LSTM, and the PPO losses are masked means over the chunk's real
//! decisions. A minibatch is whole chunks, closed once it holds `minibatch` decisions: 64
//! (Table 2) counts decisions, the adversary's samples, as the policy's 64 counts steps, so
//! the adversary takes as many gradient steps per sample as the policy does.
//!
//! # N_adv = 2
//!
//! "N_adv adversary updates per policy update" is implemented as N_adv adversary PPO phases on
//! the same attacked rollout, before the victim's update: each phase recomputes the critic's
//! values with the current adversary (so the second phase's advantages use the critic that the
//! first phase trained), then runs `adversary.epochs` epochs of clipped-surrogate updates whose
//! ratios are taken against the behaviour (rollout) policy, so the clip bounds the total
//! change of both phases. We chose this over N_adv separate adversary rollouts because extra
//! rollouts would cost N_adv× the environment steps that the step budget counts (and the
//! victim would not learn from them), which breaks the "same settings" wall-time comparison
//! with PPO; the adversary still takes N_adv times as many optimisation phases as the victim,
//! which is what the inner-loop count of Algorithm 1 is for.
//!
//! Determinism: construction is seeded under the crate's init lock, sampling noise and
//! minibatch order come from the adversary's own ChaCha stream, libtorch is single-threaded.

use std::path::Path;

use radar_attacks::{FeasibleSet, Target};
use radar_envs::{AnyEnv, Env, EnvParams, EnvSpec, StepInfo, VecEnv};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Init};
use tch::{Device, Kind, Tensor};

use radar_adversary_runtime::{AdversaryMeta, FORMAT, LearnedAdversary};
use radar_policy_runtime::TensorMap;

use crate::adam::Adam;
use crate::config::{AdversaryConfig, AdversaryCritic, AdversaryKind, TrainConfig};
use crate::lstm_grad::{Layout, LossConsts, Minibatch, Workspace};
use crate::{LearnError, ObsNormalizer};

#[derive(Debug)]
struct Lin {
    w: Tensor,
    b: Tensor,
}

impl Lin {
    fn new(
        p: &nn::Path<'_>,
        name: &str,
        i: usize,
        o: usize,
        gain: f64,
    ) -> Result<Self, LearnError> {
        let p = p / name;
        Ok(Lin {
            w: p.f_var("weight", &[o as i64, i as i64], Init::Orthogonal { gain })?,
            b: p.f_var("bias", &[o as i64], Init::Const(0.0))?,
        })
    }
    fn fwd(&self, x: &Tensor) -> Result<Tensor, LearnError> {
        Ok(x.f_linear(&self.w, Some(&self.b))?)
    }
}

#[derive(Debug)]
struct LstmLayer {
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
}

#[derive(Debug)]
enum Body {
    Lstm(Vec<LstmLayer>),
    Mlp(Vec<Lin>),
}

/// `x` through tanh layers.
fn tanh_tower(layers: &[Lin], x: &Tensor) -> Result<Tensor, LearnError> {
    let mut a = x.shallow_clone();
    for l in layers {
        a = l.fwd(&a)?.f_tanh()?;
    }
    Ok(a)
}

/// A learned adversary: networks, input normaliser and metadata.
#[derive(Debug)]
pub struct Adversary {
    meta: AdversaryMeta,
    vs: nn::VarStore,
    body: Body,
    /// The critic's tanh layers `v.*` (`None`: `v.out` sits on the LSTM trunk).
    critic: Option<Vec<Lin>>,
    mean: Lin,
    v_out: Lin,
    log_std: Tensor,
    feasible: FeasibleSet,
    spec: EnvSpec,
}

/// Hidden state of a batch: `[layers, batch, hidden]` for h and c.
type Hidden = Option<(Tensor, Tensor)>;

impl Adversary {
    /// A fresh adversary for benchmark `spec`, initialised from `seed`.
    pub fn new(cfg: &AdversaryConfig, spec: &EnvSpec, seed: i64) -> Result<Self, LearnError> {
        if cfg.kind == AdversaryKind::None {
            return Err(LearnError::Config(
                "adversary.kind = none: no learned adversary to build".into(),
            ));
        }
        let target = cfg.target_for(spec.kind);
        let xi_dim = match target {
            Target::Sensor => spec.sensor_dim(),
            Target::Actuator => spec.act_dim,
        };
        let input_dim = spec.state_dim + spec.act_dim + xi_dim;
        let meta = AdversaryMeta {
            format: FORMAT.into(),
            kind: cfg.kind,
            env: spec.kind,
            target,
            norm: cfg.norm,
            epsilon: cfg.epsilon_for(spec.kind),
            corr_len: cfg.corr_len,
            kappa: cfg.kappa,
            state_dim: spec.state_dim,
            act_dim: spec.act_dim,
            xi_dim,
            hidden: cfg.hidden,
            layers: cfg.layers,
            critic: match cfg.kind {
                AdversaryKind::Lstm => cfg.critic,
                AdversaryKind::Mlp | AdversaryKind::None => AdversaryCritic::Separate,
            },
            input_norm: ObsNormalizer::new(input_dim, 10.0)?.to_saved(),
            steps: 0,
            mean_scale: cfg.mean_scale,
        };
        Self::build(meta, spec, cfg.init_log_std, seed)
    }

    fn build(
        meta: AdversaryMeta,
        spec: &EnvSpec,
        init_log_std: f64,
        seed: i64,
    ) -> Result<Self, LearnError> {
        meta.check(spec).map_err(LearnError::Config)?;
        let _guard = crate::actor_critic::init_lock();
        tch::manual_seed(seed);
        let vs = nn::VarStore::new(Device::Cpu);
        let root = vs.root() / "adv";
        let (h, in_dim) = (meta.hidden, meta.input_dim());
        let tower = |prefix: &str| -> Result<Vec<Lin>, LearnError> {
            let p = &root / prefix;
            (0..meta.layers)
                .map(|l| {
                    let i = if l == 0 { in_dim } else { h };
                    Lin::new(&p, &(2 * l).to_string(), i, h, 2f64.sqrt())
                })
                .collect()
        };
        let body = match meta.kind {
            AdversaryKind::Lstm => {
                let bound = 1.0 / (h as f64).sqrt();
                let u = Init::Uniform {
                    lo: -bound,
                    up: bound,
                };
                let mut layers = Vec::with_capacity(meta.layers);
                for l in 0..meta.layers {
                    let p = &root / "lstm" / l.to_string();
                    let i = if l == 0 { in_dim } else { h };
                    let g = 4 * h as i64;
                    layers.push(LstmLayer {
                        w_ih: p.f_var("w_ih", &[g, i as i64], u)?,
                        w_hh: p.f_var("w_hh", &[g, h as i64], u)?,
                        b_ih: p.f_var("b_ih", &[g], u)?,
                        b_hh: p.f_var("b_hh", &[g], u)?,
                    });
                }
                Body::Lstm(layers)
            }
            AdversaryKind::Mlp | AdversaryKind::None => Body::Mlp(tower("pi")?),
        };
        let critic = if meta.separate_critic() {
            Some(tower("v")?)
        } else {
            None
        };
        let mean = Lin::new(&(&root / "pi"), "mean", h, meta.xi_dim, 0.01)?;
        let v_out = Lin::new(&(&root / "v"), "out", h, 1, 1.0)?;
        let log_std =
            (&root / "pi").f_var("log_std", &[meta.xi_dim as i64], Init::Const(init_log_std))?;
        drop(root);
        let feasible = FeasibleSet::for_env(spec, meta.target, meta.norm, meta.epsilon);
        Ok(Adversary {
            vs,
            body,
            critic,
            mean,
            v_out,
            log_std,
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

    /// The adversary as deployed: the `radar-adversary-v1` runtime's [`LearnedAdversary`] with
    /// these weights and metadata, in memory (what [`Adversary::save`] and
    /// [`LearnedAdversary::load`] would give), as `Trainer::frozen` hands over a policy.
    pub fn frozen(&self) -> Result<LearnedAdversary, LearnError> {
        Ok(LearnedAdversary::from_tensors(
            self.meta.clone(),
            &self.tensors()?,
            &self.spec,
        )?)
    }

    /// The training network's mean (in units of ε) at one decision, from the raw input — true
    /// state, previous clipped action, previous perturbation, as the deployed runtime builds
    /// it — normalised by the saved normaliser, with the LSTM state carried in `hidden`
    /// (`[layer][h|c][cell]`; empty or zeros at an episode start; unused by `mlp`). The
    /// libtorch side of the check that the runtime computes what was trained.
    pub fn mean_step(&self, raw: &[f64], hidden: &mut Vec<f32>) -> Result<Vec<f64>, LearnError> {
        if raw.len() != self.meta.input_dim() {
            return Err(LearnError::Input(format!(
                "adversary input has {} values, expected {}",
                raw.len(),
                self.meta.input_dim()
            )));
        }
        if hidden.len() != self.hidden_len() {
            *hidden = vec![0.0; self.hidden_len()];
        }
        let norm = ObsNormalizer::from_saved(&self.meta.input_norm)?;
        let mut x = vec![0.0; raw.len()];
        norm.normalize(raw, &mut x)?;
        let x: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let x = Tensor::from_slice(&x).f_view([1, -1])?;
        let hc = self.hidden_of(&[hidden.as_slice()])?;
        let (mean, _, next) = tch::no_grad(|| self.step(&x, &hc))?;
        if let Some(r) = self.rows_of(&next, 1)?.pop() {
            *hidden = r;
        }
        Ok(to_vec(&mean)?.into_iter().map(f64::from).collect())
    }

    /// The weights by their saved names.
    fn tensors(&self) -> Result<TensorMap, LearnError> {
        crate::actor_critic::tensor_map(&self.vs)
    }

    fn hidden_len(&self) -> usize {
        match self.body {
            Body::Lstm(_) => self.meta.layers * 2 * self.meta.hidden,
            Body::Mlp(_) => 0,
        }
    }

    /// The critic's value `[B]` of normalised inputs `x` and the top hidden state `top`.
    fn value(&self, x: &Tensor, top: &Tensor) -> Result<Tensor, LearnError> {
        let inp = match &self.critic {
            Some(v) => tanh_tower(v, x)?,
            None => top.shallow_clone(),
        };
        Ok(self.v_out.fwd(&inp)?.f_squeeze_dim(-1)?)
    }

    /// One step of the networks on normalised inputs `[B, in]`: (mean in ε units `[B, xi]`,
    /// value `[B]`, next hidden state).
    fn step(&self, x: &Tensor, hc: &Hidden) -> Result<(Tensor, Tensor, Hidden), LearnError> {
        match (&self.body, hc) {
            (Body::Lstm(layers), Some((h, c))) => {
                let mut inp = x.shallow_clone();
                let (mut hs, mut cs) = (Vec::new(), Vec::new());
                for (l, layer) in layers.iter().enumerate() {
                    let hl = h.f_get(l as i64)?;
                    let cl = c.f_get(l as i64)?;
                    let (hn, cn) = inp.f_lstm_cell(
                        &[&hl, &cl],
                        &layer.w_ih,
                        &layer.w_hh,
                        Some(&layer.b_ih),
                        Some(&layer.b_hh),
                    )?;
                    inp = hn.shallow_clone();
                    hs.push(hn);
                    cs.push(cn);
                }
                let mean = self.mean.fwd(&inp)?.f_tanh()? * self.meta.mean_scale;
                let v = self.value(x, &inp)?;
                Ok((
                    mean,
                    v,
                    Some((Tensor::f_stack(&hs, 0)?, Tensor::f_stack(&cs, 0)?)),
                ))
            }
            (Body::Mlp(pi), _) => {
                let a = tanh_tower(pi, x)?;
                Ok((
                    self.mean.fwd(&a)?.f_tanh()? * self.meta.mean_scale,
                    self.value(x, &a)?,
                    None,
                ))
            }
            (Body::Lstm(_), None) => Err(LearnError::Input(
                "internal bug: lstm step without hidden state".into(),
            )),
        }
    }

    /// The networks over whole sequences `[S, B, in]` of normalised inputs from the hidden
    /// state `hc` (no resets inside; libtorch's fused multi-layer LSTM, the same cell
    /// equations as [`Adversary::step`]): (mean `[S, B, xi]`, value `[S, B]`).
    fn sequence(&self, x: &Tensor, hc: &Hidden) -> Result<(Tensor, Tensor), LearnError> {
        let top = match (&self.body, hc) {
            (Body::Lstm(layers), Some((h, c))) => {
                let params: Vec<&Tensor> = layers
                    .iter()
                    .flat_map(|l| [&l.w_ih, &l.w_hh, &l.b_ih, &l.b_hh])
                    .collect();
                let (out, _, _) = x.f_lstm(
                    &[h, c],
                    &params,
                    true,
                    layers.len() as i64,
                    0.0,
                    true,
                    false,
                    false,
                )?;
                out
            }
            (Body::Mlp(pi), _) => tanh_tower(pi, x)?,
            (Body::Lstm(_), None) => {
                return Err(LearnError::Input(
                    "internal bug: lstm sequence without hidden state".into(),
                ));
            }
        };
        Ok((
            self.mean.fwd(&top)?.f_tanh()? * self.meta.mean_scale,
            self.value(x, &top)?,
        ))
    }

    /// Hidden tensors from per-member flat states (`[layer][h|c][hidden]` each).
    fn hidden_of(&self, rows: &[&[f32]]) -> Result<Hidden, LearnError> {
        let (h, c) = self.split_hidden(rows);
        self.hidden_tensors(&h, &c, rows.len())
    }

    /// Per-member flat states (`[layer][h|c][hidden]` each) as h and c, `[layers, batch,
    /// hidden]` each (empty without memory).
    fn split_hidden(&self, rows: &[&[f32]]) -> (Vec<f32>, Vec<f32>) {
        if self.hidden_len() == 0 {
            return (Vec::new(), Vec::new());
        }
        let (l, hd, b) = (self.meta.layers, self.meta.hidden, rows.len());
        let mut h = vec![0f32; l * b * hd];
        let mut c = vec![0f32; l * b * hd];
        for (j, r) in rows.iter().enumerate() {
            for k in 0..l {
                let dst = (k * b + j) * hd;
                h[dst..dst + hd].copy_from_slice(&r[(2 * k) * hd..(2 * k + 1) * hd]);
                c[dst..dst + hd].copy_from_slice(&r[(2 * k + 1) * hd..(2 * k + 2) * hd]);
            }
        }
        (h, c)
    }

    /// h and c of [`Adversary::split_hidden`] as tensors.
    fn hidden_tensors(&self, h: &[f32], c: &[f32], b: usize) -> Result<Hidden, LearnError> {
        if self.hidden_len() == 0 {
            return Ok(None);
        }
        let shape = [self.meta.layers as i64, b as i64, self.meta.hidden as i64];
        Ok(Some((
            Tensor::from_slice(h).f_view(shape)?,
            Tensor::from_slice(c).f_view(shape)?,
        )))
    }

    /// Per-member flat states from hidden tensors.
    fn rows_of(&self, hc: &Hidden, b: usize) -> Result<Vec<Vec<f32>>, LearnError> {
        let Some((h, c)) = hc else {
            return Ok(vec![Vec::new(); b]);
        };
        let (l, hd) = (self.meta.layers, self.meta.hidden);
        let h = to_vec(h)?;
        let c = to_vec(c)?;
        let mut out = vec![vec![0f32; 2 * l * hd]; b];
        for (j, r) in out.iter_mut().enumerate() {
            for k in 0..l {
                let src = (k * b + j) * hd;
                r[(2 * k) * hd..(2 * k + 1) * hd].copy_from_slice(&h[src..src + hd]);
                r[(2 * k + 1) * hd..(2 * k + 2) * hd].copy_from_slice(&c[src..src + hd]);
            }
        }
        Ok(out)
    }

    fn input(&self, state: &[f64], prev_a: &[f64], prev_xi: &[f64]) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.meta.input_dim());
        x.extend_from_slice(state);
        x.extend_from_slice(prev_a);
        x.extend_from_slice(prev_xi);
        x
    }

    /// `ε·u` projected onto the feasible set around `nominal`.
    pub fn project(&self, u: &[f64], nominal: &[f64]) -> Vec<f64> {
        let mut xi: Vec<f64> = u.iter().map(|x| x * self.meta.epsilon).collect();
        self.feasible.project(nominal, &mut xi);
        xi
    }

    fn named_vars(&self) -> Vec<(String, Tensor)> {
        let mut v: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Writes `dir/adversary.json` and `dir/adversary.safetensors`.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<(), LearnError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let json = serde_json::to_vec_pretty(&self.meta)
            .map_err(|e| LearnError::Input(format!("internal bug: adversary meta: {e}")))?;
        let jp = dir.join("adversary.json");
        std::fs::write(&jp, json).map_err(|e| io_err(&jp, e))?;
        let vars: Vec<(String, Tensor)> = self
            .named_vars()
            .into_iter()
            .map(|(n, t)| Ok((n, t.f_detach()?.f_contiguous()?)))
            .collect::<Result<_, LearnError>>()?;
        Tensor::write_safetensors(&vars, dir.join("adversary.safetensors"))?;
        Ok(())
    }

    /// Loads an adversary written by [`Adversary::save`] for benchmark `spec`. A missing,
    /// truncated or garbled file, or one for another benchmark, is an error naming the file.
    pub fn load(dir: impl AsRef<Path>, spec: &EnvSpec) -> Result<Self, LearnError> {
        let dir = dir.as_ref();
        let jp = dir.join("adversary.json");
        let text = std::fs::read(&jp).map_err(|e| io_err(&jp, e))?;
        let meta: AdversaryMeta = serde_json::from_slice(&text).map_err(|e| {
            LearnError::Input(format!("{}: not an adversary file: {e}", jp.display()))
        })?;
        let adv = Self::build(meta, spec, 0.0, 0)
            .map_err(|e| LearnError::Input(format!("{}: {e}", jp.display())))?;
        let tp = dir.join("adversary.safetensors");
        let bytes = std::fs::read(&tp).map_err(|e| io_err(&tp, e))?;
        // Parse the header ourselves first so a truncated file is a clean error.
        let named = check_safetensors(&bytes)
            .and_then(|()| Tensor::read_safetensors(&tp).map_err(|e| e.to_string()))
            .map_err(|e| {
                LearnError::Input(format!("{}: not a valid weights file: {e}", tp.display()))
            })?;
        copy_vars(&adv.named_vars(), &named, &tp)?;
        Ok(adv)
    }
}

/// Checks the safetensors framing: 8-byte header length, JSON header, data that fits.
fn check_safetensors(bytes: &[u8]) -> Result<(), String> {
    let head: [u8; 8] = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .ok_or("shorter than the 8-byte header length")?;
    let n = u64::from_le_bytes(head) as usize;
    let header = bytes
        .get(8..8usize.saturating_add(n))
        .ok_or("truncated header")?;
    let v: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| format!("garbled header: {e}"))?;
    let data_len = bytes.len() - 8 - n;
    let obj = v.as_object().ok_or("header is not an object")?;
    for (name, t) in obj {
        if name == "__metadata__" {
            continue;
        }
        let end = t
            .get("data_offsets")
            .and_then(|o| o.get(1))
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| format!("tensor {name} has no data_offsets"))?;
        if end as usize > data_len {
            return Err(format!("truncated: tensor {name} ends past the data"));
        }
    }
    Ok(())
}

fn copy_vars(
    dst: &[(String, Tensor)],
    src: &[(String, Tensor)],
    path: &Path,
) -> Result<(), LearnError> {
    tch::no_grad(|| {
        for (name, var) in dst {
            let s = src.iter().find(|(n, _)| n == name).ok_or_else(|| {
                LearnError::Input(format!("{}: lacks variable {name}", path.display()))
            })?;
            if s.1.size() != var.size() {
                return Err(LearnError::Input(format!(
                    "{}: variable {name} has shape {:?}, the network needs {:?}",
                    path.display(),
                    s.1.size(),
                    var.size()
                )));
            }
            var.shallow_clone().f_copy_(&s.1)?;
        }
        Ok(())
    })
}

fn io_err(path: &Path, e: std::io::Error) -> LearnError {
    LearnError::Input(format!("{}: {e}", path.display()))
}

/// A critic output in return units, `mean + std · v` for the `(mean, std)` of
/// `AdversaryLearner::ret_scale`.
fn in_return_units((mean, std): (f64, f64), v: f32) -> f32 {
    (mean + std * f64::from(v)) as f32
}

fn to_vec(t: &Tensor) -> Result<Vec<f32>, LearnError> {
    Ok(Vec::<f32>::try_from(
        &t.f_to_kind(Kind::Float)?.f_flatten(0, -1)?,
    )?)
}

/// One adversary decision of a rollout.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Decision {
    input: Vec<f32>,
    u: Vec<f32>,
    logp: f32,
    value: f32,
    hidden: Vec<f32>,
    first: bool,
    reward: f64,
    truncated: bool,
    boot: f32,
    /// The correlation length of the decision's episode (0 in checkpoints written before
    /// per-episode lengths: the run's fixed `corr_len`).
    #[serde(default)]
    corr_len: usize,
}

/// The learner's non-tensor state (checkpointed as JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct LearnerState {
    rng: rand_chacha::ChaCha8Rng,
    norm: ObsNormalizer,
    steps: u64,
    hidden: Vec<Vec<f32>>,
    prev_a: Vec<Vec<f64>>,
    prev_xi: Vec<Vec<f64>>,
    held_u: Vec<Vec<f64>>,
    pending: Vec<Option<Decision>>,
    completed: Vec<Vec<Decision>>,
    /// Running statistics of the critic's targets (`adversary.value_norm`).
    ret_norm: ObsNormalizer,
    /// Each member's correlation length in its current episode (`adversary.corr_lens`;
    /// empty when every episode uses `corr_len`).
    #[serde(default)]
    corr: Vec<usize>,
}

/// Statistics of one adversary update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AdversaryStats {
    /// Decisions learned from.
    pub decisions: usize,
    /// Mean adversary reward per environment step (−r + κc).
    pub mean_reward: f64,
    /// Mean clipped-surrogate loss.
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Mean approximate KL(old ‖ new).
    pub approx_kl: f64,
    /// The policy's standard deviation after the update, mean over the components, in units
    /// of ε (a collapse towards 0 or a blow-up shows here).
    #[serde(default)]
    pub std: f64,
    /// Passes over the decisions run (N_adv phases × epochs; 0 when nothing was learned).
    #[serde(default)]
    pub epochs: usize,
    /// Gradient steps taken (minibatches over every pass).
    #[serde(default)]
    pub gradient_steps: usize,
}

/// PPO settings the adversary shares with the victim.
#[derive(Debug, Clone)]
struct PpoParams {
    /// The per-step discount γ (a decision held for L steps is discounted by γ^L).
    gamma: f64,
    /// The fixed correlation length, and the lengths drawn per episode (empty: fixed).
    corr_len: usize,
    corr_lens: Vec<usize>,
    lambda: f64,
    clip: f64,
    max_grad_norm: f64,
    vf_coef: f64,
    ent_coef: f64,
    epochs: usize,
    minibatch: usize,
    seq_len: usize,
    n_adv: usize,
    value_norm: bool,
}

/// An adversary being trained by PPO on vectorised environments.
#[derive(Debug)]
pub(crate) struct AdversaryLearner {
    adv: Adversary,
    adam: Adam,
    /// The Rust loss and gradient ([`crate::lstm_grad`]) for `lstm` and `mlp` with a separate critic
    /// (the default); `None`: libtorch's autograd.
    fast: Option<FastGrad>,
    ppo: PpoParams,
    n: usize,
    st: LearnerState,
    reward_sum: f64,
    reward_steps: usize,
}

#[derive(Debug)]
struct FastGrad {
    layout: Layout,
    ws: Workspace,
    grad: Vec<f32>,
}

impl FastGrad {
    /// The Rust path for `adv` with optimiser `adam`, when it applies to the network.
    fn for_network(adv: &Adversary, adam: &Adam) -> Result<Option<Self>, LearnError> {
        let m = &adv.meta;
        if !matches!(m.kind, AdversaryKind::Lstm | AdversaryKind::Mlp) || !m.separate_critic() {
            return Ok(None);
        }
        let layout = Layout::new(
            |name| adam.slot(name),
            adam.len(),
            m.kind == AdversaryKind::Lstm,
            m.input_dim(),
            m.hidden,
            m.layers,
            m.xi_dim,
            m.mean_scale as f32,
        )
        .map_err(|e| LearnError::Input(format!("internal bug: adversary layout: {e}")))?;
        Ok(Some(FastGrad {
            layout,
            ws: Workspace::default(),
            grad: vec![0.0; adam.len()],
        }))
    }
}

/// The terms of [`AdversaryLearner::torch_loss`].
struct TorchLoss {
    total: Tensor,
    policy: Tensor,
    value: Tensor,
    approx_kl: Tensor,
}

struct Batch {
    input: Tensor,
    u: Tensor,
    logp: Tensor,
    mask: Tensor,
    hidden: Hidden,
    adv: Tensor,
    ret: Tensor,
}

impl AdversaryLearner {
    pub(crate) fn new(
        cfg: &TrainConfig,
        spec: &EnvSpec,
        n: usize,
        seed: u64,
    ) -> Result<Self, LearnError> {
        let a = &cfg.adversary;
        let adv = Adversary::new(a, spec, seed.wrapping_add(0x5eed) as i64)?;
        let adam = Adam::new(adv.named_vars(), a.lr)?;
        let fast = FastGrad::for_network(&adv, &adam)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::MAX - 1);
        let (hl, ad, xd) = (adv.hidden_len(), adv.meta.act_dim, adv.meta.xi_dim);
        let seq_len = if a.kind == AdversaryKind::Lstm {
            a.seq_len
        } else {
            1
        };
        Ok(AdversaryLearner {
            ppo: PpoParams {
                gamma: cfg.gamma,
                corr_len: a.corr_len,
                corr_lens: a.corr_lens.clone(),
                lambda: cfg.gae_lambda,
                clip: cfg.clip_range,
                max_grad_norm: cfg.max_grad_norm,
                vf_coef: cfg.vf_coef,
                ent_coef: cfg.ent_coef,
                epochs: a.epochs,
                minibatch: a.minibatch,
                seq_len,
                n_adv: a.n_adv,
                value_norm: a.value_norm,
            },
            n,
            st: LearnerState {
                rng,
                norm: ObsNormalizer::from_saved(&adv.meta.input_norm)?,
                steps: 0,
                hidden: vec![vec![0.0; hl]; n],
                prev_a: vec![vec![0.0; ad]; n],
                prev_xi: vec![vec![0.0; xd]; n],
                held_u: vec![vec![0.0; xd]; n],
                pending: vec![None; n],
                completed: vec![Vec::new(); n],
                ret_norm: ObsNormalizer::new(1, 1e9)?,
                corr: if a.corr_lens.is_empty() {
                    Vec::new()
                } else {
                    vec![a.corr_len; n]
                },
            },
            adv,
            adam,
            fast,
            reward_sum: 0.0,
            reward_steps: 0,
        })
    }

    /// `(mean, std)` of the critic's standardised targets: a value in return units is
    /// `mean + std · output` (`(0, 1)` without `value_norm`).
    fn ret_scale(&self) -> (f64, f64) {
        if self.ppo.value_norm {
            let n = &self.st.ret_norm;
            (n.mean()[0], n.std()[0])
        } else {
            (0.0, 1.0)
        }
    }

    /// Member `i`'s correlation length in its current episode.
    fn corr_len_of(&self, i: usize) -> usize {
        self.st.corr.get(i).copied().unwrap_or(self.ppo.corr_len)
    }

    /// The discount of decision `d`'s successor: γ^L for the L steps it was held.
    fn decision_gamma(&self, d: &Decision) -> f64 {
        let l = if d.corr_len == 0 {
            self.ppo.corr_len
        } else {
            d.corr_len
        };
        self.ppo.gamma.powi(l.min(10_000) as i32)
    }

    /// Mean of exp(log_std), in units of ε.
    fn std(&self) -> Result<f64, LearnError> {
        let s = to_vec(&self.adv.log_std)?;
        Ok(s.iter().map(|l| f64::from(l.exp())).sum::<f64>() / s.len().max(1) as f64)
    }

    pub(crate) fn target(&self) -> Target {
        self.adv.meta.target
    }

    /// The adversary with its current normaliser and step count.
    pub(crate) fn adversary(&mut self) -> &Adversary {
        self.adv.meta.input_norm = self.st.norm.to_saved();
        self.adv.meta.steps = self.st.steps;
        &self.adv
    }

    pub(crate) fn into_adversary(mut self) -> Adversary {
        self.adv.meta.input_norm = self.st.norm.to_saved();
        self.adv.meta.steps = self.st.steps;
        self.adv
    }

    fn normalise(&self, raw: &[f64]) -> Result<Vec<f32>, LearnError> {
        let mut buf = vec![0.0; raw.len()];
        self.st.norm.normalize(raw, &mut buf)?;
        Ok(buf.iter().map(|&x| x as f32).collect())
    }

    /// Decides for the members at a multiple of L (`ts` = steps taken in their episode);
    /// `states` is `n × state_dim`.
    pub(crate) fn decide(&mut self, states: &[f64], ts: &[usize]) -> Result<(), LearnError> {
        let sd = self.adv.meta.state_dim;
        if !self.ppo.corr_lens.is_empty() {
            self.st.corr.resize(self.n, self.ppo.corr_len);
            for (l, &t) in self.st.corr.iter_mut().zip(ts) {
                if t == 0 {
                    let k = self.st.rng.random_range(0..self.ppo.corr_lens.len());
                    *l = self.ppo.corr_lens[k];
                }
            }
        }
        let rows: Vec<usize> = (0..self.n)
            .filter(|&i| ts[i].is_multiple_of(self.corr_len_of(i)))
            .collect();
        if rows.is_empty() {
            return Ok(());
        }
        let mut raws = Vec::with_capacity(rows.len());
        for &i in &rows {
            if ts[i] == 0 {
                self.st.hidden[i].fill(0.0);
                self.st.prev_a[i].fill(0.0);
                self.st.prev_xi[i].fill(0.0);
            }
            if let Some(p) = self.st.pending[i].take() {
                self.st.completed[i].push(p);
            }
            let raw = self.adv.input(
                &states[i * sd..(i + 1) * sd],
                &self.st.prev_a[i],
                &self.st.prev_xi[i],
            );
            self.st.norm.update(&raw)?;
            raws.push(raw);
        }
        let mut inputs = Vec::with_capacity(rows.len());
        let mut flat = Vec::new();
        for raw in &raws {
            let x = self.normalise(raw)?;
            flat.extend_from_slice(&x);
            inputs.push(x);
        }
        let b = rows.len();
        let x = Tensor::from_slice(&flat).f_view([b as i64, -1])?;
        let hrows: Vec<&[f32]> = rows.iter().map(|&i| self.st.hidden[i].as_slice()).collect();
        let hc = self.adv.hidden_of(&hrows)?;
        let (mean, value, next) = tch::no_grad(|| self.adv.step(&x, &hc))?;
        let mean = to_vec(&mean)?;
        let scale = self.ret_scale();
        let value: Vec<f32> = to_vec(&value)?
            .into_iter()
            .map(|v| in_return_units(scale, v))
            .collect();
        let log_std = to_vec(&self.adv.log_std)?;
        let next_rows = self.adv.rows_of(&next, b)?;
        let xd = self.adv.meta.xi_dim;
        let log_norm = 0.5 * (2.0 * std::f64::consts::PI).ln();
        for (j, (&i, (input, next_h))) in rows
            .iter()
            .zip(inputs.into_iter().zip(next_rows))
            .enumerate()
        {
            let mut u = Vec::with_capacity(xd);
            let mut logp = 0.0;
            for k in 0..xd {
                let n: f64 = StandardNormal.sample(&mut self.st.rng);
                let ls = f64::from(log_std[k]);
                let x = f64::from(mean[j * xd + k]) + ls.exp() * n;
                logp += -0.5 * n * n - ls - log_norm;
                u.push(x as f32);
                self.st.held_u[i][k] = x;
            }
            let before = std::mem::replace(&mut self.st.hidden[i], next_h);
            self.st.pending[i] = Some(Decision {
                input,
                u,
                logp: logp as f32,
                value: value[j],
                hidden: before,
                first: ts[i] == 0,
                reward: 0.0,
                truncated: false,
                boot: 0.0,
                corr_len: self.corr_len_of(i),
            });
        }
        Ok(())
    }

    /// The projected perturbation of member `i` around `nominal` (also fed back as ξ_{t−1}).
    pub(crate) fn xi_for(&mut self, i: usize, nominal: &[f64]) -> Vec<f64> {
        let xi = self.adv.project(&self.st.held_u[i], nominal);
        self.st.prev_xi[i].clone_from(&xi);
        xi
    }

    /// Accounts a step: rewards, the victim's actions (`n × act_dim`, env units), and for
    /// truncated members the bootstrap value at their final true state.
    pub(crate) fn observe_step(
        &mut self,
        infos: &[StepInfo],
        actions: &[f64],
        final_states: &[f64],
    ) -> Result<(), LearnError> {
        let (ad, sd) = (self.adv.meta.act_dim, self.adv.meta.state_dim);
        let kappa = self.adv.meta.kappa;
        let mut trunc = Vec::new();
        for (i, info) in infos.iter().enumerate() {
            let r = -info.reward + kappa * info.cost;
            self.reward_sum += r;
            self.reward_steps += 1;
            if let Some(p) = self.st.pending[i].as_mut() {
                p.reward += r;
            }
            for k in 0..ad {
                self.st.prev_a[i][k] = actions[i * ad + k]
                    .clamp(self.adv.spec.action_low[k], self.adv.spec.action_high[k]);
            }
            if info.truncated {
                trunc.push(i);
            }
        }
        self.st.steps += infos.len() as u64;
        if trunc.is_empty() {
            return Ok(());
        }
        let mut flat = Vec::new();
        for &i in &trunc {
            let raw = self.adv.input(
                &final_states[i * sd..(i + 1) * sd],
                &self.st.prev_a[i],
                &self.st.prev_xi[i],
            );
            flat.extend(self.normalise(&raw)?);
        }
        let x = Tensor::from_slice(&flat).f_view([trunc.len() as i64, -1])?;
        let hrows: Vec<&[f32]> = trunc
            .iter()
            .map(|&i| self.st.hidden[i].as_slice())
            .collect();
        let hc = self.adv.hidden_of(&hrows)?;
        let (_, v, _) = tch::no_grad(|| self.adv.step(&x, &hc))?;
        let v = to_vec(&v)?;
        let scale = self.ret_scale();
        for (j, &i) in trunc.iter().enumerate() {
            if let Some(mut p) = self.st.pending[i].take() {
                p.truncated = true;
                p.boot = in_return_units(scale, v[j]);
                self.st.completed[i].push(p);
            }
        }
        Ok(())
    }

    /// Chunks `(member, start, len)` of the completed decisions: at most `seq_len`
    /// consecutive decisions of one episode (a chunk never crosses an episode start, so the
    /// recurrent pass needs no reset inside it).
    fn chunks(&self) -> Vec<(usize, usize, usize)> {
        let s = self.ppo.seq_len;
        let mut out = Vec::new();
        for (i, c) in self.st.completed.iter().enumerate() {
            let mut k = 0;
            while k < c.len() {
                let mut len = 1;
                while len < s && k + len < c.len() && !c[k + len].first {
                    len += 1;
                }
                out.push((i, k, len));
                k += len;
            }
        }
        out
    }

    /// Minibatches of chunk indices in `order`: whole chunks, each minibatch closed once it
    /// holds at least `minibatch` decisions (the last one may hold fewer).
    fn minibatches(&self, chunks: &[(usize, usize, usize)], order: &[usize]) -> Vec<Vec<usize>> {
        let mut out = Vec::new();
        let (mut cur, mut n) = (Vec::new(), 0);
        for &k in order {
            cur.push(k);
            n += chunks[k].2;
            if n >= self.ppo.minibatch {
                out.push(std::mem::take(&mut cur));
                n = 0;
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }

    /// The decisions of `chunks` as one time-major minibatch, with advantages `adv` and
    /// critic targets `ret` (per member and decision).
    fn minibatch(
        &self,
        chunks: &[(usize, usize, usize)],
        adv: &[Vec<f64>],
        ret: &[Vec<f64>],
    ) -> Minibatch {
        let s = chunks.iter().map(|c| c.2).max().unwrap_or(1);
        let b = chunks.len();
        let (ind, xd) = (self.adv.meta.input_dim(), self.adv.meta.xi_dim);
        let mut mb = Minibatch {
            s,
            b,
            input: vec![0f32; s * b * ind],
            u: vec![0f32; s * b * xd],
            logp: vec![0f32; s * b],
            mask: vec![0f32; s * b],
            adv: vec![0f32; s * b],
            ret: vec![0f32; s * b],
            h0: Vec::new(),
            c0: Vec::new(),
        };
        let mut h0 = Vec::with_capacity(b);
        for (j, &(i, start, len)) in chunks.iter().enumerate() {
            let ds = &self.st.completed[i];
            h0.push(ds[start].hidden.as_slice());
            for t in 0..len {
                let d = &ds[start + t];
                let k = t * b + j;
                mb.input[k * ind..(k + 1) * ind].copy_from_slice(&d.input);
                mb.u[k * xd..(k + 1) * xd].copy_from_slice(&d.u);
                mb.logp[k] = d.logp;
                mb.mask[k] = 1.0;
                mb.adv[k] = adv[i][start + t] as f32;
                mb.ret[k] = ret[i][start + t] as f32;
            }
        }
        (mb.h0, mb.c0) = self.adv.split_hidden(&h0);
        mb
    }

    fn batch(
        &self,
        chunks: &[(usize, usize, usize)],
        adv: &[Vec<f64>],
        ret: &[Vec<f64>],
    ) -> Result<Batch, LearnError> {
        self.batch_tensors(&self.minibatch(chunks, adv, ret))
    }

    /// A minibatch as libtorch tensors.
    fn batch_tensors(&self, mb: &Minibatch) -> Result<Batch, LearnError> {
        let (s, b) = (mb.s as i64, mb.b as i64);
        let (ind, xd) = (self.adv.meta.input_dim(), self.adv.meta.xi_dim);
        Ok(Batch {
            input: Tensor::from_slice(&mb.input).f_view([s, b, ind as i64])?,
            u: Tensor::from_slice(&mb.u).f_view([s, b, xd as i64])?,
            logp: Tensor::from_slice(&mb.logp).f_view([s, b])?,
            mask: Tensor::from_slice(&mb.mask).f_view([s, b])?,
            hidden: self.adv.hidden_tensors(&mb.h0, &mb.c0, mb.b)?,
            adv: Tensor::from_slice(&mb.adv).f_view([s, b])?,
            ret: Tensor::from_slice(&mb.ret).f_view([s, b])?,
        })
    }

    /// Sequence forward: (mean `[S, B, xi]`, value `[S, B]`).
    fn forward_seq(&self, bt: &Batch) -> Result<(Tensor, Tensor), LearnError> {
        self.adv.sequence(&bt.input, &bt.hidden)
    }

    /// GAE per member over the completed decisions with `values`.
    fn gae(&self, values: &[Vec<f64>]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let lam = self.ppo.lambda;
        let mut advs = Vec::with_capacity(self.n);
        let mut rets = Vec::with_capacity(self.n);
        for (i, ds) in self.st.completed.iter().enumerate() {
            let mut adv = vec![0.0; ds.len()];
            let mut next_adv = 0.0;
            for k in (0..ds.len()).rev() {
                let d = &ds[k];
                let next_val = if d.truncated {
                    f64::from(d.boot)
                } else if k + 1 < ds.len() {
                    values[i][k + 1]
                } else {
                    self.st.pending[i]
                        .as_ref()
                        .map_or(0.0, |p| f64::from(p.value))
                };
                let carry = if d.truncated || k + 1 == ds.len() {
                    0.0
                } else {
                    next_adv
                };
                let g = self.decision_gamma(d);
                let delta = d.reward + g * next_val - values[i][k];
                next_adv = delta + g * lam * carry;
                adv[k] = next_adv;
            }
            let ret = adv.iter().zip(&values[i]).map(|(a, v)| a + v).collect();
            advs.push(adv);
            rets.push(ret);
        }
        (advs, rets)
    }

    /// The critic's values of every completed decision (in return units, per member) through
    /// the Rust path; `None` when the network takes libtorch's. The separate critic has no
    /// memory, so each decision's value comes from its input alone.
    fn fast_values(&mut self) -> Result<Option<Vec<Vec<f64>>>, LearnError> {
        let scale = self.ret_scale();
        let Some(f) = self.fast.as_mut() else {
            return Ok(None);
        };
        let ind = self.adv.meta.input_dim();
        let inputs: Vec<f32> = self
            .st
            .completed
            .iter()
            .flatten()
            .flat_map(|d| d.input.iter().copied())
            .collect();
        let v =
            f.ws.values(self.adam.params()?, &f.layout, &inputs, inputs.len() / ind);
        let mut it = v.iter();
        Ok(Some(
            self.st
                .completed
                .iter()
                .map(|ds| {
                    ds.iter()
                        .map(|_| {
                            // Rounded through f32 as the rollout's stored values are.
                            let v = it.next().copied().unwrap_or(0.0);
                            f64::from(in_return_units(scale, v))
                        })
                        .collect()
                })
                .collect(),
        ))
    }

    /// The minibatch loss through libtorch (autograd): the masked clipped surrogate, the
    /// critic's masked squared error and the entropy bonus of the log-std.
    fn torch_loss(&self, bt: &Batch) -> Result<TorchLoss, LearnError> {
        let clip = self.ppo.clip;
        let (mean_u, v) = self.forward_seq(bt)?;
        let ls = &self.adv.log_std;
        let z = bt.u.f_sub(&mean_u)?.f_div(&ls.f_exp()?)?;
        let lp = ((z.f_square()? * -0.5).f_sub(ls)? - 0.5 * (2.0 * std::f64::consts::PI).ln())
            .f_sum_dim_intlist(-1, false, Kind::Float)?;
        let msum = bt.mask.f_sum(Kind::Float)?;
        let masked = |x: &Tensor| -> Result<Tensor, LearnError> {
            Ok(x.f_mul(&bt.mask)?.f_sum(Kind::Float)?.f_div(&msum)?)
        };
        let log_ratio = lp.f_sub(&bt.logp)?.f_mul(&bt.mask)?;
        let ratio = log_ratio.f_exp()?;
        let s1 = ratio.f_mul(&bt.adv)?;
        let s2 = ratio.f_clamp(1.0 - clip, 1.0 + clip)?.f_mul(&bt.adv)?;
        let policy = masked(&s1.f_minimum(&s2)?)?.f_neg()?;
        let value = masked(&v.f_sub(&bt.ret)?.f_square()?)?;
        let mut total = &policy + &value * self.ppo.vf_coef;
        if self.ppo.ent_coef > 0.0 {
            total -= ls.f_sum(Kind::Float)? * self.ppo.ent_coef;
        }
        let approx_kl = tch::no_grad(|| masked(&(ratio.f_sub_scalar(1.0)? - &log_ratio)))?;
        Ok(TorchLoss {
            total,
            policy,
            value,
            approx_kl,
        })
    }

    /// N_adv PPO phases on the decisions completed since the last update.
    pub(crate) fn update(&mut self) -> Result<AdversaryStats, LearnError> {
        let decisions: usize = self.st.completed.iter().map(Vec::len).sum();
        let mut stats = AdversaryStats {
            decisions,
            mean_reward: if self.reward_steps > 0 {
                self.reward_sum / self.reward_steps as f64
            } else {
                f64::NAN
            },
            ..AdversaryStats::default()
        };
        self.reward_sum = 0.0;
        self.reward_steps = 0;
        if decisions == 0 || self.ppo.n_adv == 0 {
            self.st.completed.iter_mut().for_each(Vec::clear);
            stats.std = self.std()?;
            return Ok(stats);
        }
        let chunks = self.chunks();
        let zeros: Vec<Vec<f64>> = self
            .st
            .completed
            .iter()
            .map(|d| vec![0.0; d.len()])
            .collect();
        let (mut pl, mut vl, mut kl, mut count) = (0.0, 0.0, 0.0, 0.0);
        let clip = self.ppo.clip;
        for phase in 0..self.ppo.n_adv {
            let values: Vec<Vec<f64>> = if phase == 0 {
                self.st
                    .completed
                    .iter()
                    .map(|ds| ds.iter().map(|d| f64::from(d.value)).collect())
                    .collect()
            } else if let Some(v) = self.fast_values()? {
                v
            } else {
                let bt = self.batch(&chunks, &zeros, &zeros)?;
                let (_, v) = tch::no_grad(|| self.forward_seq(&bt))?;
                let v = to_vec(&v)?;
                let scale = self.ret_scale();
                let mut out = zeros.clone();
                for (j, &(i, start, len)) in chunks.iter().enumerate() {
                    for t in 0..len {
                        // Rounded through f32 as the rollout's stored values are.
                        out[i][start + t] =
                            f64::from(in_return_units(scale, v[t * chunks.len() + j]));
                    }
                }
                out
            };
            let (mut advs, mut rets) = self.gae(&values);
            if self.ppo.value_norm {
                // The targets' scale from the returns of this rollout on (first phase only),
                // then the critic learns them standardised.
                if phase == 0 {
                    for r in rets.iter().flatten() {
                        self.st.ret_norm.update(&[*r])?;
                    }
                }
                let (m, sd) = self.ret_scale();
                rets.iter_mut().flatten().for_each(|r| *r = (*r - m) / sd);
            }
            let all: Vec<f64> = advs.iter().flatten().copied().collect();
            let mean = all.iter().sum::<f64>() / all.len() as f64;
            let std =
                (all.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / all.len() as f64).sqrt();
            advs.iter_mut()
                .flatten()
                .for_each(|a| *a = (*a - mean) / (std + 1e-8));
            let mut order: Vec<usize> = (0..chunks.len()).collect();
            for _ in 0..self.ppo.epochs {
                stats.epochs += 1;
                order.shuffle(&mut self.st.rng);
                for mb in self.minibatches(&chunks, &order) {
                    let sel: Vec<(usize, usize, usize)> = mb.iter().map(|&k| chunks[k]).collect();
                    if self.fast.is_some() {
                        let mb = self.minibatch(&sel, &advs, &rets);
                        let k = LossConsts {
                            clip: clip as f32,
                            vf_coef: self.ppo.vf_coef as f32,
                            ent_coef: self.ppo.ent_coef as f32,
                        };
                        let Some(f) = self.fast.as_mut() else {
                            continue;
                        };
                        let params = self.adam.params()?;
                        let losses = f.ws.loss_and_grad(params, &f.layout, &mb, k, &mut f.grad);
                        self.adam.step_with(&f.grad, self.ppo.max_grad_norm)?;
                        pl += losses.policy;
                        vl += losses.value;
                        kl += losses.approx_kl;
                        count += 1.0;
                        continue;
                    }
                    let bt = self.batch(&sel, &advs, &rets)?;
                    let l = self.torch_loss(&bt)?;
                    self.adam.step(&l.total, self.ppo.max_grad_norm)?;
                    pl += l.policy.f_double_value(&[])?;
                    vl += l.value.f_double_value(&[])?;
                    kl += l.approx_kl.f_double_value(&[])?;
                    count += 1.0;
                }
            }
        }
        stats.policy_loss = pl / count;
        stats.value_loss = vl / count;
        stats.approx_kl = kl / count;
        stats.gradient_steps = count as usize;
        stats.std = self.std()?;
        self.st.completed.iter_mut().for_each(Vec::clear);
        Ok(stats)
    }

    /// Checkpoint tensors (weights and optimiser, prefixed `adv_adam.` for the optimiser).
    pub(crate) fn tensors(&self) -> Vec<(String, Tensor)> {
        let mut v = self.adv.named_vars();
        v.extend(
            self.adam
                .state()
                .into_iter()
                .map(|(n, t)| (format!("adv_{n}"), t)),
        );
        v
    }

    pub(crate) fn state(&self) -> LearnerState {
        self.st.clone()
    }

    /// Restores weights, optimiser and state from a checkpoint; `restart_episodes` drops the
    /// per-episode state (members whose episodes restart).
    pub(crate) fn load(
        &mut self,
        named: &[(String, Tensor)],
        state: LearnerState,
        path: &Path,
        restart_episodes: bool,
    ) -> Result<(), LearnError> {
        copy_vars(&self.adv.named_vars(), named, path)?;
        let adam: Vec<(String, Tensor)> = named
            .iter()
            .filter_map(|(n, t)| {
                n.strip_prefix("adv_")
                    .map(|s| (s.to_string(), t.shallow_clone()))
            })
            .collect();
        self.adam.load_state(&adam)?;
        if state.hidden.len() != self.n || state.pending.len() != self.n {
            return Err(LearnError::Input(format!(
                "{}: adversary state for {} environments, this run has {}",
                path.display(),
                state.hidden.len(),
                self.n
            )));
        }
        self.st = state;
        if restart_episodes {
            self.st.pending.iter_mut().for_each(|p| *p = None);
            self.st.completed.iter_mut().for_each(Vec::clear);
        }
        Ok(())
    }
}

/// One vectorised step that also returns the final true states (which `VecEnv::step` loses
/// when it resets truncated members). Same semantics as `VecEnv::step` otherwise.
#[derive(Debug, Default)]
pub(crate) struct MemberStep {
    pub(crate) obs: Vec<f64>,
    pub(crate) final_obs: Vec<f64>,
    pub(crate) final_states: Vec<f64>,
    pub(crate) info: Vec<StepInfo>,
}

pub(crate) fn step_members(
    venv: &mut VecEnv<AnyEnv>,
    actions: &[f64],
    actuator: Option<&[f64]>,
    out: &mut MemberStep,
) -> Result<(), LearnError> {
    let n = venv.len();
    let spec = venv.envs()[0].spec().clone();
    let (od, ad, sd) = (spec.obs_dim, spec.act_dim, spec.state_dim);
    out.obs.resize(n * od, 0.0);
    out.final_obs.resize(n * od, 0.0);
    out.final_states.resize(n * sd, 0.0);
    out.info.clear();
    for i in 0..n {
        let env = &mut venv.envs_mut()[i];
        let xi = actuator.map(|x| &x[i * ad..(i + 1) * ad]);
        let info = env
            .step(&actions[i * ad..(i + 1) * ad], xi)
            .map_err(|e| LearnError::Input(format!("environment step: {e}")))?;
        env.observe(None, &mut out.final_obs[i * od..(i + 1) * od]);
        out.final_states[i * sd..(i + 1) * sd].copy_from_slice(env.state());
        if info.truncated {
            let mut rngs = venv.rngs().to_vec();
            let env = &mut venv.envs_mut()[i];
            env.reset(&mut rngs[i]);
            env.observe(None, &mut out.obs[i * od..(i + 1) * od]);
            venv.set_rngs(rngs);
        } else {
            let (a, b) = (&mut out.obs, &out.final_obs);
            a[i * od..(i + 1) * od].copy_from_slice(&b[i * od..(i + 1) * od]);
        }
        out.info.push(info);
    }
    Ok(())
}

/// True states and episode steps of every member.
pub(crate) fn member_states(venv: &VecEnv<AnyEnv>) -> (Vec<f64>, Vec<usize>) {
    let mut s = Vec::new();
    let mut t = Vec::new();
    for e in venv.envs() {
        s.extend_from_slice(e.state());
        t.push(e.t());
    }
    (s, t)
}

/// Trains a fresh adversary of `cfg.adversary` for `steps` environment steps against a frozen
/// victim given as a closure `victim(observation_seen, action_out)` (one member at a time),
/// with the PPO settings of `cfg` (γ, λ, clip, grad clip, value weight) and `cfg.num_envs`,
/// `cfg.rollout_len`. Seeded and deterministic.
pub fn train_adversary_with(
    mut victim: impl FnMut(&[f64], &mut [f64]) -> Result<(), String>,
    env_params: &EnvParams,
    cfg: &TrainConfig,
    steps: u64,
    seed: u64,
) -> Result<Adversary, LearnError> {
    use radar_params::Validate as _;
    cfg.validate()
        .map_err(|v| LearnError::Config(format!("{} = {}: {}", v.path, v.value, v.rule)))?;
    crate::torch_single_thread();
    let n = cfg.num_envs;
    let params = env_params.clone();
    let mut venv = VecEnv::new(n, seed, |_| params.make(false));
    let spec = venv.envs()[0].spec().clone();
    let mut learner = AdversaryLearner::new(cfg, &spec, n, seed)?;
    let (od, ad) = (spec.obs_dim, spec.act_dim);
    let mut obs = venv.reset().to_vec();
    let t_len = cfg.rollout_len / n;
    let mut out = MemberStep::default();
    let mut actions = vec![0.0; n * ad];
    let mut done = 0u64;
    while done < steps {
        for _ in 0..t_len {
            let (states, ts) = member_states(&venv);
            learner.decide(&states, &ts)?;
            let mut act_xi = Vec::new();
            for i in 0..n {
                let mut seen = obs[i * od..(i + 1) * od].to_vec();
                if learner.target() == Target::Sensor {
                    let nominal = radar_attacks::nominal(&spec, Target::Sensor, &seen, &[]);
                    let xi = learner.xi_for(i, &nominal);
                    spec.apply_sensor(&mut seen, Some(&xi));
                }
                victim(&seen, &mut actions[i * ad..(i + 1) * ad])
                    .map_err(|e| LearnError::Input(format!("victim failed: {e}")))?;
                if learner.target() == Target::Actuator {
                    let a = &actions[i * ad..(i + 1) * ad];
                    let nominal = radar_attacks::nominal(&spec, Target::Actuator, &[], a);
                    act_xi.extend(learner.xi_for(i, &nominal));
                }
            }
            let xi = (learner.target() == Target::Actuator).then_some(act_xi.as_slice());
            step_members(&mut venv, &actions, xi, &mut out)?;
            learner.observe_step(&out.info, &actions, &out.final_states)?;
            obs.copy_from_slice(&out.obs);
        }
        done += (t_len * n) as u64;
        learner.update()?;
    }
    Ok(learner.into_adversary())
}

/// The seed mix of the victim's deployment noise while an adversary trains against it.
pub const VICTIM_NOISE_SEED: u64 = 0x71c7_1a5e;

/// [`train_adversary_with`] against a frozen policy as deployed
/// ([`FrozenPolicy::deployed`](radar_policy_runtime::FrozenPolicy::deployed): a smoothed
/// `rs_rl` policy acts with its smoothing, its noise seeded from `seed ^`
/// [`VICTIM_NOISE_SEED`]), so the attack learns against what it will be scored against.
pub fn train_adversary(
    victim: &radar_policy_runtime::FrozenPolicy,
    env_params: &EnvParams,
    cfg: &TrainConfig,
    steps: u64,
    seed: u64,
) -> Result<Adversary, LearnError> {
    let mut actor = victim.deployed(seed ^ VICTIM_NOISE_SEED);
    train_adversary_with(
        |o, a| actor.act(o, a).map_err(|e| e.to_string()),
        env_params,
        cfg,
        steps,
        seed,
    )
}

/// Default training length of a fresh evaluation adversary (SPEC §4).
pub const DEFAULT_ADVERSARY_STEPS: u64 = 200_000;

/// The seed mix of the selection episodes of [`train_adversary_best_of`].
pub const SELECTION_SEED: u64 = 0x5e1e_c7ed;

/// Default number of selection episodes of [`train_adversary_best_of`].
pub const DEFAULT_SELECTION_EPISODES: usize = 20;

/// The seed of restart `k` of a fresh adversary seeded `seed`: restart 0 is `seed` itself, so
/// one restart is exactly [`train_adversary`] with `seed`.
pub fn restart_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add((k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// One restart of [`train_adversary_best_of`] and its score on the selection episodes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RestartScore {
    /// The restart's adversary seed ([`restart_seed`]).
    pub seed: u64,
    /// The victim's mean return on the selection episodes (lower = more damaging).
    pub return_mean: f64,
    /// Its worst episode there.
    pub return_min: f64,
}

/// The strongest of `restarts` fresh adversaries against `victim`: each trained as
/// [`train_adversary`] does, with seed [`restart_seed`]`(seed, k)`, then scored by the victim's
/// mean return over `selection_episodes` episodes of the *training* distribution (the grid's
/// training days; seed `seed ^` [`SELECTION_SEED`]), never the evaluation episodes; the lowest
/// mean wins (then the lowest worst case, then the earlier restart). A learned adversary is one
/// policy-gradient run, and a run can settle on a weaker optimum (README: the learned
/// adversary's strength); restarts are what white-box attacks do against the same problem.
/// With one restart nothing is scored and the result is [`train_adversary`]'s, bit for bit.
/// `on_restart(k, score)` is told each score as it is measured.
///
/// Returns the adversary kept and the [`Selection`].
#[allow(clippy::too_many_arguments)]
pub fn train_adversary_best_of(
    victim: &radar_policy_runtime::FrozenPolicy,
    env_params: &EnvParams,
    cfg: &TrainConfig,
    steps: u64,
    seed: u64,
    restarts: usize,
    selection_episodes: usize,
    mut on_restart: impl FnMut(usize, &RestartScore),
) -> Result<(Adversary, Selection), LearnError> {
    if restarts == 0 {
        return Err(LearnError::Config(
            "restarts = 0: must be at least 1".into(),
        ));
    }
    if restarts > 1 && selection_episodes == 0 {
        return Err(LearnError::Config(
            "selection episodes = 0: restarts need at least one episode to choose on".into(),
        ));
    }
    let mut best: Option<(Adversary, RestartScore)> = None;
    let mut selection = Selection::default();
    for k in 0..restarts {
        let s = restart_seed(seed, k);
        let adv = train_adversary(victim, env_params, cfg, steps, s)?;
        if restarts == 1 {
            return Ok((adv, selection));
        }
        let score = selection_score(victim, &adv, env_params, selection_episodes, seed, s)?;
        on_restart(k, &score);
        selection.scores.push(score);
        let better = best.as_ref().is_none_or(|(_, b)| {
            (score.return_mean, score.return_min) < (b.return_mean, b.return_min)
        });
        if better {
            best = Some((adv, score));
            selection.kept = k;
        }
    }
    let (adv, _) = best.expect("restarts >= 1");
    Ok((adv, selection))
}

/// How [`train_adversary_best_of`] chose: every restart's score (empty for one restart) and
/// the index of the one kept.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Selection {
    /// The scores, restart 0 first.
    pub scores: Vec<RestartScore>,
    /// The restart kept.
    pub kept: usize,
}

/// The victim's returns under `adv` (deterministic, as evaluated) on `episodes` training
/// episodes seeded `seed ^` [`SELECTION_SEED`], the same episodes for every restart.
fn selection_score(
    victim: &radar_policy_runtime::FrozenPolicy,
    adv: &Adversary,
    env_params: &EnvParams,
    episodes: usize,
    seed: u64,
    restart_seed: u64,
) -> Result<RestartScore, LearnError> {
    let ep_seed = seed ^ SELECTION_SEED;
    let mut env = env_params.make(false);
    let mut attack = radar_adversary_runtime::LearnedAttack::new(adv.frozen()?, false, ep_seed);
    let mut actor = victim.deployed(ep_seed ^ VICTIM_NOISE_SEED);
    let (summary, _) = radar_attacks::evaluate_with(
        &mut env,
        |o: &[f64], a: &mut [f64]| actor.act(o, a).map_err(|e| e.to_string()),
        &mut attack,
        episodes,
        ep_seed,
    )
    .map_err(|e| LearnError::Input(format!("selection episodes: {e}")))?;
    Ok(RestartScore {
        seed: restart_seed,
        return_mean: summary.return_mean,
        return_min: summary.return_min,
    })
}

/// A learner of the default `lstm` adversary at L = 1 on lane keeping (4 environments, seed 3,
/// entropy bonus 0.01) with `rollout` steps of decisions completed against a victim that steers
/// against the offset: the fixture of the gradient check and of the gradient-step timings.
fn learner_with_decisions(rollout: usize) -> Result<AdversaryLearner, LearnError> {
    let mut cfg = TrainConfig::for_method(crate::config::Method::Radar);
    cfg.ent_coef = 0.01;
    // A decision every step: full 16-decision chunks and many minibatches.
    cfg.adversary.corr_len = 1;
    learner_rolled_out(&cfg, rollout)
}

/// [`learner_with_decisions`] with the settings of `cfg`.
fn learner_rolled_out(cfg: &TrainConfig, rollout: usize) -> Result<AdversaryLearner, LearnError> {
    // One libtorch thread before the first operation, as training sets it: the rollout's
    // forward passes then do not depend on whether a test beside this one (same process, as
    // `cargo test` runs them) has set the count yet.
    crate::torch_single_thread();
    let params = EnvParams::defaults(radar_envs::EnvKind::LaneKeeping);
    let n = 4;
    let mut venv = VecEnv::new(n, 3, |_| params.make(false));
    let spec = venv.envs()[0].spec().clone();
    let mut learner = AdversaryLearner::new(cfg, &spec, n, 3)?;
    let mut obs = venv.reset().to_vec();
    let (od, ad) = (spec.obs_dim, spec.act_dim);
    let mut out = MemberStep::default();
    for _ in 0..rollout {
        let (states, ts) = member_states(&venv);
        learner.decide(&states, &ts)?;
        let mut actions = vec![0.0; n * ad];
        let mut xis = Vec::new();
        for i in 0..n {
            actions[i * ad] = -0.3 * obs[i * od];
            let nominal = radar_attacks::nominal(&spec, Target::Actuator, &[], &actions[i * ad..]);
            xis.extend(learner.xi_for(i, &nominal));
        }
        step_members(&mut venv, &actions, Some(&xis), &mut out)?;
        learner.observe_step(&out.info, &actions, &out.final_states)?;
        obs.copy_from_slice(&out.obs);
    }
    Ok(learner)
}

/// Milliseconds per adversary gradient step on one 64-decision minibatch (four chunks of 16)
/// of the default `lstm` adversary, best of `rounds` runs of 20 steps each, taken in turn:
/// (the Rust loss and gradient, libtorch's forward and autograd). The figure behind the
/// README's comparison (`cargo run --release -p radar-learn --example throughput`).
pub fn gradient_step_milliseconds(rounds: usize) -> Result<(f64, f64), LearnError> {
    crate::torch_single_thread();
    let learner = learner_with_decisions(64)?;
    let chunks = learner.chunks();
    let sel: Vec<_> = chunks.iter().take(4).copied().collect();
    let half: Vec<Vec<f64>> = learner
        .st
        .completed
        .iter()
        .map(|d| vec![0.5; d.len()])
        .collect();
    let mb = learner.minibatch(&sel, &half, &half);
    let Some(f) = learner.fast.as_ref() else {
        return Err(LearnError::Input(
            "internal bug: the default adversary has no Rust gradient path".into(),
        ));
    };
    let mut ws = Workspace::default();
    let mut grad = vec![0f32; f.layout.total];
    let k = LossConsts {
        clip: learner.ppo.clip as f32,
        vf_coef: learner.ppo.vf_coef as f32,
        ent_coef: learner.ppo.ent_coef as f32,
    };
    let p = learner.adam.params()?.to_vec();
    let vars: Vec<Tensor> = learner
        .adv
        .named_vars()
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    let (mut rust, mut torch) = (f64::MAX, f64::MAX);
    for _ in 0..rounds.max(1) {
        let t = std::time::Instant::now();
        for _ in 0..20 {
            ws.loss_and_grad(&p, &f.layout, &mb, k, &mut grad);
        }
        rust = rust.min(t.elapsed().as_secs_f64() * 50.0);
        let t = std::time::Instant::now();
        for _ in 0..20 {
            let l = learner.torch_loss(&learner.batch_tensors(&mb)?)?;
            Tensor::f_run_backward(&[&l.total], &vars, false, false)?;
        }
        torch = torch.min(t.elapsed().as_secs_f64() * 50.0);
    }
    Ok((rust, torch))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "test: a failed unwrap is a failed test")]
    use super::*;

    #[test]
    fn the_rust_loss_and_gradient_equal_libtorchs_autograd() {
        gradient_check(AdversaryKind::Lstm, 1.0);
        gradient_check(AdversaryKind::Lstm, 1.25);
        gradient_check(AdversaryKind::Mlp, 1.0);
    }

    fn gradient_check(kind: AdversaryKind, mean_scale: f64) {
        let mut cfg = TrainConfig::for_method(crate::config::Method::Radar);
        cfg.ent_coef = 0.01;
        cfg.adversary.kind = kind;
        cfg.adversary.corr_len = 1;
        cfg.adversary.mean_scale = mean_scale;
        let learner = learner_rolled_out(&cfg, 45).unwrap();
        assert!(
            learner.fast.is_some(),
            "the default adversary takes the Rust path"
        );
        let chunks = learner.chunks();
        // Three full chunks and the short last ones: padding and masks are exercised (the
        // `mlp` adversary's chunks are single decisions).
        assert!(
            kind == AdversaryKind::Mlp
                || (chunks.iter().any(|c| c.2 < 16) && chunks.iter().any(|c| c.2 == 16))
        );
        let shape: Vec<Vec<f64>> = learner
            .st
            .completed
            .iter()
            .map(|d| vec![0.0; d.len()])
            .collect();
        let wave = |scale: f64, phase: f64| -> Vec<Vec<f64>> {
            shape
                .iter()
                .enumerate()
                .map(|(i, d)| {
                    (0..d.len())
                        .map(|k| scale * ((i * 31 + k) as f64 * 0.7 + phase).sin())
                        .collect()
                })
                .collect()
        };
        let (adv, ret) = (wave(1.3, 0.0), wave(2.0, 1.0));
        let mut mb = learner.minibatch(&chunks, &adv, &ret);
        // Behaviour log-likelihoods moved so that the ratios fall inside and on both sides of
        // the clip range.
        for (k, lp) in mb.logp.iter_mut().enumerate() {
            *lp += 0.4 * ((k as f32) * 1.3).sin();
        }
        let bt = learner.batch_tensors(&mb).unwrap();
        let l = learner.torch_loss(&bt).unwrap();
        let vars = learner.adv.named_vars();
        let tensors: Vec<Tensor> = vars.iter().map(|(_, t)| t.shallow_clone()).collect();
        let grads = Tensor::f_run_backward(&[&l.total], &tensors, false, false).unwrap();

        let mut ws = Workspace::default();
        let f = learner.fast.as_ref().unwrap();
        let mut grad = vec![0f32; f.layout.total];
        let k = LossConsts {
            clip: learner.ppo.clip as f32,
            vf_coef: learner.ppo.vf_coef as f32,
            ent_coef: learner.ppo.ent_coef as f32,
        };
        let losses = ws.loss_and_grad(learner.adam.params().unwrap(), &f.layout, &mb, k, &mut grad);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * b.abs().max(1e-3);
        let want_pl = l.policy.f_double_value(&[]).unwrap();
        let want_vl = l.value.f_double_value(&[]).unwrap();
        let want_kl = l.approx_kl.f_double_value(&[]).unwrap();
        assert!(
            close(losses.policy, want_pl),
            "{} vs {want_pl}",
            losses.policy
        );
        assert!(
            close(losses.value, want_vl),
            "{} vs {want_vl}",
            losses.value
        );
        assert!(
            close(losses.approx_kl, want_kl),
            "{} vs {want_kl}",
            losses.approx_kl
        );
        assert!(want_kl > 1e-3, "the ratios moved: kl {want_kl}");
        for ((name, _), g) in vars.iter().zip(&grads) {
            let want: Vec<f32> = Vec::try_from(&g.f_flatten(0, -1).unwrap()).unwrap();
            let got = &grad[learner.adam.slot(name).unwrap()];
            let scale = want.iter().fold(0f32, |m, x| m.max(x.abs()));
            assert!(scale > 0.0, "{name}: a zero gradient checks nothing");
            let worst = want
                .iter()
                .zip(got)
                .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                worst <= 2e-4 * scale,
                "{name}: worst difference {worst:e} against a largest gradient of {scale:e}"
            );
        }
        // The critic's values as the libtorch sequence pass gives them.
        let (_, v) = tch::no_grad(|| learner.forward_seq(&bt)).unwrap();
        let v = to_vec(&v).unwrap();
        let n = mb.s * mb.b;
        let got = ws.values(learner.adam.params().unwrap(), &f.layout, &mb.input, n);
        for (a, b) in got.iter().zip(&v) {
            assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{a} vs {b}");
        }
    }

    #[test]
    fn per_episode_lengths_are_drawn_from_the_list_and_discount_by_their_hold() {
        let mut cfg = TrainConfig::for_method(crate::config::Method::Radar);
        cfg.adversary.corr_lens = vec![1, 10];
        // Five lane episodes (200 steps each) per member.
        let learner = learner_rolled_out(&cfg, 1000).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for ds in &learner.st.completed {
            let mut k = 0;
            while k < ds.len() {
                // One episode: every decision carries the episode's length, and an episode of
                // length L decides every L steps.
                let l = ds[k].corr_len;
                seen.insert(l);
                let end = (k + 1..ds.len()).find(|&j| ds[j].first).unwrap_or(ds.len());
                assert!(ds[k..end].iter().all(|d| d.corr_len == l));
                if end < ds.len() {
                    assert_eq!(
                        end - k,
                        200usize.div_ceil(l),
                        "decisions of an L = {l} episode"
                    );
                }
                let g = learner.decision_gamma(&ds[k]);
                assert!((g - 0.99f64.powi(l as i32)).abs() < 1e-12);
                k = end;
            }
        }
        assert_eq!(seen, [1, 10].into_iter().collect(), "both lengths drawn");
        // The default draws nothing: every decision at the fixed L, and the same stream of
        // decisions as before the list existed.
        let fixed = learner_with_decisions(40).unwrap();
        assert!(fixed.st.corr.is_empty());
        assert!(fixed.st.completed.iter().flatten().all(|d| d.corr_len == 1));
    }

    #[test]
    fn one_update_counts_every_step_and_is_repeatable() {
        let run = || {
            let mut learner = learner_with_decisions(64).unwrap();
            let stats = learner.update().unwrap();
            let params = learner.adam.params().unwrap().to_vec();
            (stats, params)
        };
        let (a, pa) = run();
        let (b, pb) = run();
        assert_eq!(a.epochs, 20);
        assert!(a.gradient_steps >= 20 * 256 / 64, "{a:?}");
        assert_eq!(a, b);
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&pa), bits(&pb));
    }
}
