//! Gaussian actor-critic networks on tch, named so they export straight to `radar-policy-v1`.

use std::f64::consts::PI;
use std::sync::{Mutex, PoisonError};

use radar_policy_runtime::{Activation, LayerSpec, Tensor as FrozenTensor, TensorMap};
use serde::{Deserialize, Serialize};
use tch::nn::{self, Init};
use tch::{Device, Kind, Tensor};

use crate::LearnError;

/// Serialises seeded construction: `tch::manual_seed` is process-global, so two threads building
/// networks at once would interleave draws from the same generator.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Takes the seeded-construction lock (shared with the adversary networks).
pub(crate) fn init_lock() -> std::sync::MutexGuard<'static, ()> {
    INIT_LOCK.lock().unwrap_or_else(PoisonError::into_inner)
}

fn default_hidden() -> Vec<usize> {
    vec![256, 256]
}

fn default_activation() -> Activation {
    Activation::Relu
}

fn default_true() -> bool {
    true
}

/// Sizes and initialisation of an [`ActorCritic`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorCriticConfig {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Hidden widths of the policy trunk (`pi.0`, `pi.2`, ...). Default `[256, 256]`.
    #[serde(default = "default_hidden")]
    pub pi_hidden: Vec<usize>,
    /// Hidden widths of the value net (`v.0`, `v.2`, ...). Default `[256, 256]`.
    #[serde(default = "default_hidden")]
    pub v_hidden: Vec<usize>,
    /// Also build a cost critic for PPO-Lagrangian. Default `false`.
    #[serde(default)]
    pub cost_critic: bool,
    /// The cost critic is an output head `c.out` on the value net's hidden layers (one trunk,
    /// two heads) instead of a net of its own (`c.0`, `c.2`, ..., `c.out`, the value net's
    /// widths). Default `false` (a net of its own).
    #[serde(default)]
    pub cost_head_on_value_trunk: bool,
    /// Hidden activation of both nets. Default `relu`.
    #[serde(default = "default_activation")]
    pub activation: Activation,
    /// Initial value of every entry of `pi.log_std`. Default `0` (std 1).
    #[serde(default)]
    pub init_log_std: f64,
    /// Orthogonal weights (gain √2 hidden, 0.01 policy head, 1 value head) and zero biases, the
    /// usual PPO initialisation; `false` gives PyTorch's `nn.Linear` default. Default `true`.
    #[serde(default = "default_true")]
    pub orthogonal_init: bool,
}

impl ActorCriticConfig {
    /// Defaults (2×256 ReLU, orthogonal init, `log_std = 0`) for the given sizes.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            pi_hidden: default_hidden(),
            v_hidden: default_hidden(),
            cost_critic: false,
            cost_head_on_value_trunk: false,
            activation: default_activation(),
            init_log_std: 0.0,
            orthogonal_init: true,
        }
    }

    fn validate(&self) -> Result<(), LearnError> {
        let bad = |m: String| Err(LearnError::Config(m));
        if self.obs_dim == 0 || self.act_dim == 0 {
            return bad(format!(
                "obs_dim and act_dim must be >= 1, got {} and {}",
                self.obs_dim, self.act_dim
            ));
        }
        for (name, widths) in [("pi_hidden", &self.pi_hidden), ("v_hidden", &self.v_hidden)] {
            if let Some(i) = widths.iter().position(|w| *w == 0) {
                return bad(format!("{name}[{i}] must be >= 1, got 0"));
            }
            if widths.iter().any(|w| i64::try_from(*w).is_err()) {
                return bad(format!("{name} has a width too large for libtorch"));
            }
        }
        if !self.init_log_std.is_finite() {
            return bad(format!(
                "init_log_std must be finite, got {}",
                self.init_log_std
            ));
        }
        Ok(())
    }
}

/// An affine layer whose variables live in the [`nn::VarStore`].
#[derive(Debug)]
struct Affine {
    /// Variable prefix, e.g. `pi.0`.
    name: String,
    weight: Tensor,
    bias: Tensor,
}

impl Affine {
    fn new(
        path: &nn::Path<'_>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        gain: Option<f64>,
    ) -> Result<Self, LearnError> {
        let (i, o) = (in_dim as i64, out_dim as i64);
        let p = path / name;
        let bound = 1.0 / (in_dim as f64).sqrt();
        let (w_init, b_init) = match gain {
            Some(gain) => (Init::Orthogonal { gain }, Init::Const(0.0)),
            None => (
                nn::init::DEFAULT_KAIMING_UNIFORM,
                Init::Uniform {
                    lo: -bound,
                    up: bound,
                },
            ),
        };
        let weight = p.f_var("weight", &[o, i], w_init)?;
        let bias = p.f_var("bias", &[o], b_init)?;
        Ok(Self {
            name: format!("{}.{name}", path.components().collect::<Vec<_>>().join(".")),
            weight,
            bias,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor, LearnError> {
        Ok(x.f_linear(&self.weight, Some(&self.bias))?)
    }
}

fn activate(activation: Activation, x: Tensor) -> Result<Tensor, LearnError> {
    Ok(match activation {
        Activation::Relu => x.f_relu()?,
        Activation::Tanh => x.f_tanh()?,
        Activation::Identity => x,
    })
}

/// Gaussian actor-critic: a policy MLP `pi.0, pi.2, ... -> pi.mean` with a state-independent
/// `pi.log_std`, a separate value MLP `v.0, v.2, ... -> v.out`, and optionally a cost critic
/// (`c.out` on the value MLP's hidden layers, or an MLP `c.0, c.2, ... -> c.out` of its own).
///
/// Variable names follow PyTorch's `nn.Sequential` numbering (activations take the odd
/// indices), weights are `[out, in]`: [`export_policy`](crate::export_policy) writes them
/// unchanged. All methods take **normalised** observations (see
/// [`ObsNormalizer::apply_tensor`](crate::ObsNormalizer::apply_tensor)), shape `[batch, obs_dim]`.
#[derive(Debug)]
pub struct ActorCritic {
    config: ActorCriticConfig,
    vs: nn::VarStore,
    pi: Vec<Affine>,
    pi_mean: Affine,
    log_std: Tensor,
    v: Vec<Affine>,
    v_out: Affine,
    c: Option<CostCritic>,
}

/// The cost critic: a net of its own, or a head on the value net's trunk.
#[derive(Debug)]
enum CostCritic {
    Net(Vec<Affine>, Affine),
    Head(Affine),
}

impl ActorCritic {
    /// Builds the networks on `device`, initialised from `tch::manual_seed(seed)`: the same
    /// config and seed give bit-identical weights (construction holds a process-wide lock so
    /// concurrent constructions cannot interleave the global generator).
    pub fn new(config: ActorCriticConfig, device: Device, seed: i64) -> Result<Self, LearnError> {
        config.validate()?;
        let _guard = INIT_LOCK.lock().unwrap_or_else(PoisonError::into_inner);
        tch::manual_seed(seed);
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let ortho = config.orthogonal_init;
        let hidden_gain = ortho.then_some(2f64.sqrt());

        let mlp = |prefix: &str, widths: &[usize]| -> Result<(Vec<Affine>, usize), LearnError> {
            let path = &root / prefix;
            let mut layers = Vec::with_capacity(widths.len());
            let mut width = config.obs_dim;
            for (i, w) in widths.iter().enumerate() {
                layers.push(Affine::new(
                    &path,
                    &(2 * i).to_string(),
                    width,
                    *w,
                    hidden_gain,
                )?);
                width = *w;
            }
            Ok((layers, width))
        };
        let (pi, pi_width) = mlp("pi", &config.pi_hidden)?;
        let (v, v_width) = mlp("v", &config.v_hidden)?;
        let pi_path = &root / "pi";
        let pi_mean = Affine::new(
            &pi_path,
            "mean",
            pi_width,
            config.act_dim,
            ortho.then_some(0.01),
        )?;
        let log_std = pi_path.f_var(
            "log_std",
            &[config.act_dim as i64],
            Init::Const(config.init_log_std),
        )?;
        let v_out = Affine::new(&(&root / "v"), "out", v_width, 1, ortho.then_some(1.0))?;
        let c_path = &root / "c";
        let c = match (config.cost_critic, config.cost_head_on_value_trunk) {
            (false, _) => None,
            (true, true) => Some(CostCritic::Head(Affine::new(
                &c_path,
                "out",
                v_width,
                1,
                ortho.then_some(1.0),
            )?)),
            (true, false) => {
                let (c, c_width) = mlp("c", &config.v_hidden)?;
                let c_out = Affine::new(&c_path, "out", c_width, 1, ortho.then_some(1.0))?;
                Some(CostCritic::Net(c, c_out))
            }
        };
        drop(c_path);
        drop(root);
        Ok(Self {
            config,
            vs,
            pi,
            pi_mean,
            log_std,
            v,
            v_out,
            c,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &ActorCriticConfig {
        &self.config
    }

    /// All variables (for the optimiser, checkpoints).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// Mutable access, e.g. to build an optimiser or load a checkpoint.
    pub fn var_store_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    fn check_obs(&self, obs: &Tensor) -> Result<(), LearnError> {
        let size = obs.size();
        if size.last().copied() != Some(self.config.obs_dim as i64) {
            return Err(LearnError::Input(format!(
                "observation tensor has shape {size:?}, the last dimension must be obs_dim = {}",
                self.config.obs_dim
            )));
        }
        Ok(())
    }

    /// Mean of the Gaussian policy (unclipped), `[batch, act_dim]`.
    pub fn mean(&self, obs: &Tensor) -> Result<Tensor, LearnError> {
        self.check_obs(obs)?;
        self.pi_mean.forward(&self.hidden(&self.pi, obs)?)
    }

    /// The state-independent log standard deviation, `[act_dim]`.
    pub fn log_std(&self) -> &Tensor {
        &self.log_std
    }

    fn hidden(&self, layers: &[Affine], obs: &Tensor) -> Result<Tensor, LearnError> {
        let mut x = obs.shallow_clone();
        for layer in layers {
            x = activate(self.config.activation, layer.forward(&x)?)?;
        }
        Ok(x)
    }

    /// State value, `[batch]`.
    pub fn value(&self, obs: &Tensor) -> Result<Tensor, LearnError> {
        self.check_obs(obs)?;
        Ok(self
            .v_out
            .forward(&self.hidden(&self.v, obs)?)?
            .f_squeeze_dim(-1)?)
    }

    /// Cost value (the cost critic), `[batch]`; an error when the net has no cost critic.
    pub fn cost_value(&self, obs: &Tensor) -> Result<Tensor, LearnError> {
        self.values(obs)?.1.ok_or_else(|| {
            LearnError::Config("this actor-critic was built without a cost critic".into())
        })
    }

    /// State value and, with a cost critic, cost value, `[batch]` each: one pass through a
    /// trunk the two share.
    pub fn values(&self, obs: &Tensor) -> Result<(Tensor, Option<Tensor>), LearnError> {
        self.check_obs(obs)?;
        let trunk = self.hidden(&self.v, obs)?;
        let value = self.v_out.forward(&trunk)?.f_squeeze_dim(-1)?;
        let cost = match &self.c {
            None => None,
            Some(CostCritic::Head(out)) => Some(out.forward(&trunk)?.f_squeeze_dim(-1)?),
            Some(CostCritic::Net(layers, out)) => {
                Some(out.forward(&self.hidden(layers, obs)?)?.f_squeeze_dim(-1)?)
            }
        };
        Ok((value, cost))
    }

    /// True when the net has a cost critic.
    pub fn has_cost_critic(&self) -> bool {
        self.c.is_some()
    }

    /// Log-density of `actions` (`[batch, act_dim]`) under the diagonal Gaussian, `[batch]`.
    pub fn log_prob(&self, obs: &Tensor, actions: &Tensor) -> Result<Tensor, LearnError> {
        let mean = self.mean(obs)?;
        if actions.size() != mean.size() {
            return Err(LearnError::Input(format!(
                "actions have shape {:?}, expected {:?}",
                actions.size(),
                mean.size()
            )));
        }
        let z = actions.f_sub(&mean)?.f_div(&self.log_std.f_exp()?)?;
        let per_dim = (z.f_square()? * -0.5).f_sub(&self.log_std)? - 0.5 * (2.0 * PI).ln();
        Ok(per_dim.f_sum_dim_intlist(-1, false, Kind::Float)?)
    }

    /// Entropy of the (state-independent) Gaussian: `Σ log_std + act_dim · ½(1 + ln 2π)`.
    pub fn entropy(&self) -> Result<Tensor, LearnError> {
        let per_dim = &self.log_std + 0.5 * (1.0 + (2.0 * PI).ln());
        Ok(per_dim.f_sum(Kind::Float)?)
    }

    /// Samples actions `mean + std · ε` (unclipped), drawing `ε` from torch's generator.
    pub fn sample(&self, obs: &Tensor) -> Result<Tensor, LearnError> {
        let mean = self.mean(obs)?;
        let eps = mean.f_randn_like()?;
        Ok(mean.f_add(&eps.f_mul(&self.log_std.f_exp()?)?)?)
    }

    /// The frozen-format layer list of the deterministic policy (trunk then `pi.mean`).
    pub fn frozen_layers(&self) -> Vec<LayerSpec> {
        let spec = |l: &Affine, activation| LayerSpec {
            weight: format!("{}.weight", l.name),
            bias: format!("{}.bias", l.name),
            activation,
        };
        self.pi
            .iter()
            .map(|l| spec(l, self.config.activation))
            .chain(std::iter::once(spec(&self.pi_mean, Activation::Identity)))
            .collect()
    }

    /// Every variable (policy, `pi.log_std`, value net, cost critic) as f32 CPU tensors in
    /// PyTorch layout. A cost head on the value trunk is written as a net of its own (`c.0`,
    /// `c.2`, ... copies of `v.0`, `v.2`, ..., then `c.out`): the same function, in the one
    /// critic layout of the frozen format.
    pub fn tensors(&self) -> Result<TensorMap, LearnError> {
        let mut map = self.variables()?;
        if let Some(CostCritic::Head(_)) = &self.c {
            for layer in &self.v {
                let k = layer.name.trim_start_matches("v.");
                for part in ["weight", "bias"] {
                    if let Some(t) = map.get(&format!("{}.{part}", layer.name)).cloned() {
                        map.insert(format!("c.{k}.{part}"), t);
                    }
                }
            }
        }
        Ok(map)
    }

    fn variables(&self) -> Result<TensorMap, LearnError> {
        tensor_map(&self.vs)
    }
}

/// Every variable of `vs` by name, as f32 runtime tensors (a policy's or an adversary's
/// frozen weights).
pub(crate) fn tensor_map(vs: &nn::VarStore) -> Result<TensorMap, LearnError> {
    let mut map = TensorMap::new();
    for (name, var) in vs.variables() {
        let t = var
            .f_detach()?
            .f_to_device(Device::Cpu)?
            .f_to_kind(Kind::Float)?
            .f_contiguous()?;
        let shape: Vec<usize> = t.size().iter().map(|d| *d as usize).collect();
        let data = Vec::<f32>::try_from(&t.f_flatten(0, -1)?)?;
        let tensor = FrozenTensor::new(shape, data)
            .map_err(|e| LearnError::Input(format!("variable {name}: {e}")))?;
        map.insert(name, tensor);
    }
    Ok(map)
}
