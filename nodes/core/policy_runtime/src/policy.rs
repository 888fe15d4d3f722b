//! [`FrozenPolicy`]: loading, validation and inference.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

use nalgebra::{DMatrix, DVector};
use safetensors::{Dtype, SafeTensors};

use crate::grad::{Dense64, HeadState, Net64, action_std, build_critic};
use crate::noise::NoiseSource;
use crate::spec::{Activation, JSON_FILE, PolicyMeta, Smoothing, WEIGHTS_FILE};
use crate::tensor::{Tensor, TensorMap};
use crate::{ActError, PolicyError};

/// One validated dense layer.
#[derive(Debug, Clone)]
struct Dense {
    /// `[out, in]`, stored column-major by nalgebra: contiguous columns for [`affine`].
    weight: DMatrix<f32>,
    bias: DVector<f32>,
    activation: Activation,
}

/// Smoothing evaluates noisy copies in batches of this many columns (one matrix product each).
const SMOOTHING_BATCH: usize = 64;

/// Preallocated buffers for one evaluation at a time.
///
/// [`FrozenPolicy::act`] uses one kept inside the policy (behind an uncontended mutex); threads
/// that share a policy can each own one and call [`FrozenPolicy::act_with`] instead.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// `acts[0]` is the normalised input, `acts[k + 1]` the output of layer `k`.
    acts: Vec<DVector<f32>>,
    /// Non-zero inputs of the current layer, `(column, value)`.
    nonzero: Vec<(usize, f32)>,
    /// Smoothing: like `acts`, one column per noisy copy (allocated on first use).
    batch: Vec<DMatrix<f32>>,
    /// Smoothing: one draw of standard normals.
    noise: Vec<f64>,
}

impl Scratch {
    /// Resizes the buffers for `policy` (no-op when they already fit).
    fn fit(&mut self, policy: &FrozenPolicy) {
        let fits = self.acts.len() == policy.widths.len()
            && self
                .acts
                .iter()
                .zip(&policy.widths)
                .all(|(a, w)| a.len() == *w);
        if !fits {
            self.acts = policy.widths.iter().map(|w| DVector::zeros(*w)).collect();
            self.batch.clear();
        }
        self.nonzero
            .reserve(policy.widths.iter().copied().max().unwrap_or(0));
    }

    fn fit_batch(&mut self, policy: &FrozenPolicy) {
        self.fit(policy);
        if self.batch.len() != policy.widths.len() {
            self.batch = policy
                .widths
                .iter()
                .map(|w| DMatrix::zeros(*w, SMOOTHING_BATCH))
                .collect();
        }
        self.noise.resize(policy.meta.obs_dim, 0.0);
    }
}

/// A validated `radar-policy-v1` policy, evaluated in pure Rust.
///
/// The deterministic action is
/// `clip(f(clip((o - mean) / std, -clip, clip)), action_low, action_high)` where `f` applies
/// the layers in order, computed in f32 like the trainer (inputs and outputs are f64).
/// `FrozenPolicy` is `Send + Sync`.
#[derive(Debug)]
pub struct FrozenPolicy {
    pub(crate) meta: PolicyMeta,
    layers: Vec<Dense>,
    /// `[obs_dim, out of layer 0, ..., act_dim]`.
    widths: Vec<usize>,
    scratch: Mutex<Scratch>,
    /// The policy layers in f64 (differentiable action mean).
    pub(crate) pi64: Net64,
    /// The value network (`v.*`), when exported.
    pub(crate) value: HeadState,
    /// The cost critic (`c.*`), when exported.
    pub(crate) cost: HeadState,
    /// `exp(pi.log_std)`, when exported.
    pub(crate) action_std: Option<Vec<f64>>,
}

impl Clone for FrozenPolicy {
    fn clone(&self) -> Self {
        Self {
            meta: self.meta.clone(),
            layers: self.layers.clone(),
            widths: self.widths.clone(),
            scratch: Mutex::new(Scratch::default()),
            pi64: self.pi64.clone(),
            value: self.value.clone(),
            cost: self.cost.clone(),
            action_std: self.action_std.clone(),
        }
    }
}

fn read(path: &Path) -> Result<Vec<u8>, PolicyError> {
    std::fs::read(path).map_err(|source| PolicyError::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn tensor_error(path: &Path, tensor: &str, field: &str, message: String) -> PolicyError {
    PolicyError::Tensor {
        path: path.to_path_buf(),
        tensor: tensor.to_owned(),
        field: field.to_owned(),
        message,
    }
}

/// Parses `policy.json` bytes; `path` names the file in errors.
pub fn parse_meta(json: &[u8], path: &Path) -> Result<PolicyMeta, PolicyError> {
    let de = &mut serde_json::Deserializer::from_slice(json);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        PolicyError::Json {
            path: path.to_path_buf(),
            field,
            source: e.into_inner(),
        }
    })
}

/// Where a tensor comes from: a safetensors file (dtype still unchecked) or memory.
trait TensorSource {
    fn path(&self) -> &Path;
    fn names(&self) -> Vec<String>;
    /// `Ok(None)` when absent; `Err(message)` when present but not f32.
    fn get(&self, name: &str) -> Result<Option<Tensor>, String>;
}

struct FileTensors<'a> {
    path: &'a Path,
    st: SafeTensors<'a>,
}

impl TensorSource for FileTensors<'_> {
    fn path(&self) -> &Path {
        self.path
    }

    fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.st.names().into_iter().map(str::to_owned).collect();
        names.sort();
        names
    }

    fn get(&self, name: &str) -> Result<Option<Tensor>, String> {
        let Ok(view) = self.st.tensor(name) else {
            return Ok(None);
        };
        if view.dtype() != Dtype::F32 {
            return Err(format!("dtype is {}, expected F32", view.dtype()));
        }
        Tensor::from_le_bytes(view.shape().to_vec(), view.data())
            .map(Some)
            .map_err(|e| e.to_string())
    }
}

struct MemTensors<'a> {
    path: PathBuf,
    map: &'a TensorMap,
}

impl TensorSource for MemTensors<'_> {
    fn path(&self) -> &Path {
        &self.path
    }

    fn names(&self) -> Vec<String> {
        self.map.keys().cloned().collect()
    }

    fn get(&self, name: &str) -> Result<Option<Tensor>, String> {
        Ok(self.map.get(name).cloned())
    }
}

fn fetch(src: &dyn TensorSource, name: &str, field: &str) -> Result<Tensor, PolicyError> {
    let tensor = src
        .get(name)
        .map_err(|m| tensor_error(src.path(), name, field, m))?
        .ok_or_else(|| {
            let names = src.names();
            let listed = if names.is_empty() {
                "the file holds no tensors".to_owned()
            } else {
                format!("tensors present: {}", names.join(", "))
            };
            tensor_error(src.path(), name, field, format!("not found ({listed})"))
        })?;
    if let Some((i, v)) = tensor
        .data()
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite())
    {
        return Err(tensor_error(
            src.path(),
            name,
            field,
            format!("element {i} (row-major) is {v}, weights must be finite"),
        ));
    }
    Ok(tensor)
}

fn build_layers(meta: &PolicyMeta, src: &dyn TensorSource) -> Result<Vec<Dense>, PolicyError> {
    let mut layers = Vec::with_capacity(meta.layers.len());
    let mut width = meta.obs_dim;
    let mut width_origin = "obs_dim".to_owned();
    let last = meta.layers.len() - 1;
    for (k, spec) in meta.layers.iter().enumerate() {
        let wfield = format!("layers[{k}].weight");
        let bfield = format!("layers[{k}].bias");
        let w = fetch(src, &spec.weight, &wfield)?;
        let b = fetch(src, &spec.bias, &bfield)?;
        let [rows, cols] = *w.shape() else {
            return Err(tensor_error(
                src.path(),
                &spec.weight,
                &wfield,
                format!("shape {:?} is not 2-D [out, in]", w.shape()),
            ));
        };
        if cols != width {
            return Err(tensor_error(
                src.path(),
                &spec.weight,
                &wfield,
                format!(
                    "shape [{rows}, {cols}] has in = {cols}, but its input is {width_origin} = {width}"
                ),
            ));
        }
        if rows == 0 {
            return Err(tensor_error(
                src.path(),
                &spec.weight,
                &wfield,
                "has out = 0".to_owned(),
            ));
        }
        if k == last && rows != meta.act_dim {
            return Err(tensor_error(
                src.path(),
                &spec.weight,
                &wfield,
                format!(
                    "shape [{rows}, {cols}]: the last layer must output act_dim = {}, got out = {rows}",
                    meta.act_dim
                ),
            ));
        }
        if b.shape() != [rows] {
            return Err(tensor_error(
                src.path(),
                &spec.bias,
                &bfield,
                format!(
                    "shape {:?}, expected [{rows}] to match {}",
                    b.shape(),
                    spec.weight
                ),
            ));
        }
        layers.push(Dense {
            weight: DMatrix::from_row_slice(rows, cols, w.data()),
            bias: DVector::from_column_slice(b.data()),
            activation: spec.activation,
        });
        width = rows;
        width_origin = format!("the output of layers[{k}]");
    }
    Ok(layers)
}

impl FrozenPolicy {
    /// Loads `policy.json` at `json_path` and `policy.safetensors` from the same directory,
    /// validating everything; errors name the file, the field and the value.
    pub fn load(json_path: impl AsRef<Path>) -> Result<Self, PolicyError> {
        let json_path = json_path.as_ref();
        let weights_path = json_path
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(WEIGHTS_FILE);
        let json = read(json_path)?;
        // Validate the description before touching the weights, so a broken policy.json is
        // reported as such even when the weights are missing too.
        parse_meta(&json, json_path)?.validate(json_path)?;
        let weights = read(&weights_path)?;
        Self::from_bytes(&json, json_path, &weights, &weights_path)
    }

    /// Loads `dir/policy.json` and `dir/policy.safetensors`.
    pub fn load_dir(dir: impl AsRef<Path>) -> Result<Self, PolicyError> {
        Self::load(dir.as_ref().join(JSON_FILE))
    }

    /// Builds a policy from the two files' contents; the paths only label errors.
    pub fn from_bytes(
        json: &[u8],
        json_path: &Path,
        weights: &[u8],
        weights_path: &Path,
    ) -> Result<Self, PolicyError> {
        let meta = parse_meta(json, json_path)?;
        meta.validate(json_path)?;
        let st = SafeTensors::deserialize(weights).map_err(|source| PolicyError::Safetensors {
            path: weights_path.to_path_buf(),
            source,
        })?;
        let src = FileTensors {
            path: weights_path,
            st,
        };
        let layers = build_layers(&meta, &src)?;
        Ok(Self::assemble(meta, layers, &src))
    }

    /// Builds a policy from in-memory metadata and tensors (what [`save`](crate::save) writes),
    /// with the same validation as [`load`](Self::load). Tensors not named by `layers` are
    /// ignored.
    pub fn from_parts(meta: PolicyMeta, tensors: &TensorMap) -> Result<Self, PolicyError> {
        meta.validate(Path::new(JSON_FILE))?;
        let src = MemTensors {
            path: PathBuf::from(WEIGHTS_FILE),
            map: tensors,
        };
        let layers = build_layers(&meta, &src)?;
        Ok(Self::assemble(meta, layers, &src))
    }

    /// Assembles the validated layers with the optional heads (value network, cost critic,
    /// log-std). Those never fail the load: a missing or malformed one is recorded and reported
    /// when an attack asks for it.
    fn assemble(meta: PolicyMeta, layers: Vec<Dense>, src: &dyn TensorSource) -> Self {
        let widths = std::iter::once(meta.obs_dim)
            .chain(layers.iter().map(|l| l.weight.nrows()))
            .collect();
        let pi64 = Net64::new(
            layers
                .iter()
                .map(|l| {
                    let (rows, cols) = l.weight.shape();
                    let row_major: Vec<f32> = (0..rows)
                        .flat_map(|i| (0..cols).map(move |j| (i, j)))
                        .map(|(i, j)| l.weight[(i, j)])
                        .collect();
                    Dense64::new(rows, cols, &row_major, l.bias.as_slice(), l.activation)
                })
                .collect(),
        );
        let get = |name: &str| src.get(name);
        let value = build_critic("v", &meta, &get);
        let cost = build_critic("c", &meta, &get);
        let action_std = action_std(&meta, &get);
        let mut policy = Self {
            meta,
            layers,
            widths,
            scratch: Mutex::new(Scratch::default()),
            pi64,
            value,
            cost,
            action_std,
        };
        let mut scratch = Scratch::default();
        scratch.fit(&policy);
        policy.scratch = Mutex::new(scratch);
        policy
    }

    /// The parsed `policy.json`.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.meta.obs_dim
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.meta.act_dim
    }

    /// Whether the deployed policy is the smoothed one (`smoothing` is set).
    pub fn is_smoothed(&self) -> bool {
        self.meta.smoothing.is_some()
    }

    /// Fresh buffers sized for this policy, for [`act_with`](Self::act_with).
    pub fn scratch(&self) -> Scratch {
        let mut s = Scratch::default();
        s.fit(self);
        s
    }

    fn check_io(&self, obs: &[f64], out: &[f64]) -> Result<(), ActError> {
        if obs.len() != self.meta.obs_dim {
            return Err(ActError::ObsDim {
                expected: self.meta.obs_dim,
                found: obs.len(),
            });
        }
        if out.len() != self.meta.act_dim {
            return Err(ActError::ActDim {
                expected: self.meta.act_dim,
                found: out.len(),
            });
        }
        if let Some(index) = obs.iter().position(|v| v.is_nan()) {
            return Err(ActError::NanObservation { index });
        }
        Ok(())
    }

    /// The deterministic action (mean of the Gaussian policy, clipped to the action bounds),
    /// written into `out`. Ignores `smoothing`; see [`act_deployed`](Self::act_deployed).
    ///
    /// Allocation-free: uses buffers kept in the policy.
    pub fn act(&self, obs: &[f64], out: &mut [f64]) -> Result<(), ActError> {
        let mut scratch = self.scratch.lock().unwrap_or_else(PoisonError::into_inner);
        self.act_with(&mut scratch, obs, out)
    }

    /// [`act`](Self::act) with caller-owned buffers (no lock; resized if they were made for a
    /// different policy).
    pub fn act_with(
        &self,
        scratch: &mut Scratch,
        obs: &[f64],
        out: &mut [f64],
    ) -> Result<(), ActError> {
        self.check_io(obs, out)?;
        scratch.fit(self);
        self.forward(scratch, obs, out)
    }

    /// [`act`](Self::act) returning a new vector.
    pub fn act_vec(&self, obs: &[f64]) -> Result<Vec<f64>, ActError> {
        let mut out = vec![0.0; self.meta.act_dim];
        self.act(obs, &mut out)?;
        Ok(out)
    }

    /// The policy as deployed on one stream of steps seeded with `seed`: its
    /// [`act_deployed`](Self::act_deployed) with the [`deployment_noise`](crate::deployment_noise)
    /// of `seed` (drawn only by a smoothed policy). What an attack that learns is trained
    /// against, and what evaluations act with.
    pub fn deployed(&self, seed: u64) -> DeployedActor<'_> {
        DeployedActor {
            policy: self,
            noise: crate::deployment_noise(seed),
        }
    }

    /// The deployed action: [`act_smoothed`](Self::act_smoothed) with the policy's own
    /// `smoothing` when set, else [`act`](Self::act) (and `noise` is not used).
    pub fn act_deployed<N: NoiseSource + ?Sized>(
        &self,
        obs: &[f64],
        noise: &mut N,
        out: &mut [f64],
    ) -> Result<(), ActError> {
        match self.meta.smoothing {
            Some(smoothing) => self.act_smoothed(obs, smoothing, noise, out),
            None => self.act(obs, out),
        }
    }

    /// Whether this policy fits benchmark `env` with `obs_dim` observations and `act_dim`
    /// actions; the error names the first field that does not (`env`, `obs_dim`, `act_dim`),
    /// its value and the benchmark's. The one fit check of every tool that takes a policy for
    /// a benchmark (the action bounds' lengths are checked at load: they are `act_dim`).
    pub fn check_fits(&self, env: &str, obs_dim: usize, act_dim: usize) -> Result<(), String> {
        let m = self.meta();
        if m.env != env {
            return Err(format!(
                "field `env` = {}, but the benchmark is {env}: this policy is for another benchmark",
                m.env
            ));
        }
        for (field, have, want) in [
            ("obs_dim", m.obs_dim, obs_dim),
            ("act_dim", m.act_dim, act_dim),
        ] {
            if have != want {
                return Err(format!(
                    "field `{field}` = {have}, but {env} has {want}: this policy does not fit the benchmark it names"
                ));
            }
        }
        Ok(())
    }

    /// The centre of the action range: the deployed controller's default fallback.
    pub fn action_centre(&self) -> Vec<f64> {
        self.meta
            .action_low
            .iter()
            .zip(&self.meta.action_high)
            .map(|(l, h)| 0.5 * (l + h))
            .collect()
    }

    /// The deployed controller's failure rule, the one the policy node and every in-process
    /// loop acting as it share: [`act_deployed`](Self::act_deployed), and when the policy
    /// cannot act (a non-finite or wrong-length observation) `out` holds `fallback` — the
    /// centre of the action range unless configured otherwise, never zeros unless zeros are
    /// the fallback (0 pu set-points would be a blackout) — and the error is returned for the
    /// caller to count and log.
    pub fn act_fail_safe<N: NoiseSource + ?Sized>(
        &self,
        obs: &[f64],
        noise: &mut N,
        fallback: &[f64],
        out: &mut [f64],
    ) -> Result<(), ActError> {
        let result = self.act_deployed(obs, noise, out);
        if result.is_err() {
            for (o, f) in out.iter_mut().zip(fallback) {
                *o = *f;
            }
        }
        result
    }

    /// Randomised-smoothing action: the mean over `smoothing.samples` draws `eps ~ N(0, I)` of
    /// the deterministic (clipped) action at the raw observation `obs + sigma * eps`.
    /// Draws `samples * obs_dim` normals from `noise`, one observation's worth at a time; the
    /// copies are evaluated in batches of 64 with one matrix product per layer.
    pub fn act_smoothed<N: NoiseSource + ?Sized>(
        &self,
        obs: &[f64],
        smoothing: Smoothing,
        noise: &mut N,
        out: &mut [f64],
    ) -> Result<(), ActError> {
        smoothing.check().map_err(ActError::Smoothing)?;
        self.check_io(obs, out)?;
        let mut guard = self.scratch.lock().unwrap_or_else(PoisonError::into_inner);
        let s = &mut *guard;
        s.fit_batch(self);
        let norm = &self.meta.obs_norm;
        out.fill(0.0);
        let mut remaining = smoothing.samples;
        while remaining > 0 {
            let cols = remaining.min(SMOOTHING_BATCH);
            remaining -= cols;
            for c in 0..cols {
                noise.fill_standard_normal(&mut s.noise);
                let mut x = s.batch[0].column_mut(c);
                for ((((x, o), e), m), sd) in x
                    .iter_mut()
                    .zip(obs)
                    .zip(&s.noise)
                    .zip(&norm.mean)
                    .zip(&norm.std)
                {
                    // A NaN draw from a custom noise source clamps to NaN and is reported below.
                    *x = ((o + smoothing.sigma * e - m) / sd).clamp(-norm.clip, norm.clip) as f32;
                }
            }
            for (k, layer) in self.layers.iter().enumerate() {
                let (done, rest) = s.batch.split_at_mut(k + 1);
                let input = done[k].columns(0, cols);
                let mut output = rest[0].columns_mut(0, cols);
                output.gemm(1.0, &layer.weight, &input, 0.0);
                for mut col in output.column_iter_mut() {
                    col += &layer.bias;
                    activate(layer.activation, col.as_mut_slice());
                }
            }
            let last = &s.batch[self.layers.len()];
            for col in last.columns(0, cols).column_iter() {
                for (((acc, y), lo), hi) in out
                    .iter_mut()
                    .zip(col.iter())
                    .zip(&self.meta.action_low)
                    .zip(&self.meta.action_high)
                {
                    *acc += f64::from(*y).clamp(*lo, *hi);
                }
            }
        }
        let n = smoothing.samples as f64;
        for v in out.iter_mut() {
            *v /= n;
        }
        nan_check(out)
    }

    /// The forward pass; sizes were checked by the caller.
    fn forward(&self, s: &mut Scratch, obs: &[f64], out: &mut [f64]) -> Result<(), ActError> {
        let norm = &self.meta.obs_norm;
        for (((x, o), m), sd) in s.acts[0].iter_mut().zip(obs).zip(&norm.mean).zip(&norm.std) {
            *x = ((o - m) / sd).clamp(-norm.clip, norm.clip) as f32;
        }
        for (k, layer) in self.layers.iter().enumerate() {
            let (done, rest) = s.acts.split_at_mut(k + 1);
            affine(
                layer,
                done[k].as_slice(),
                rest[0].as_mut_slice(),
                &mut s.nonzero,
            );
            activate(layer.activation, rest[0].as_mut_slice());
        }
        let last = &s.acts[self.layers.len()];
        for (((o, y), lo), hi) in out
            .iter_mut()
            .zip(last.iter())
            .zip(&self.meta.action_low)
            .zip(&self.meta.action_high)
        {
            *o = f64::from(*y).clamp(*lo, *hi);
        }
        nan_check(out)
    }
}

/// Finite weights can still overflow f32 (inf - inf); never hand out a NaN action.
fn nan_check(out: &[f64]) -> Result<(), ActError> {
    match out.iter().position(|v| v.is_nan()) {
        Some(index) => Err(ActError::NanAction { index }),
        None => Ok(()),
    }
}

fn activate(activation: Activation, y: &mut [f32]) {
    match activation {
        Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::Tanh => y.iter_mut().for_each(|v| *v = v.tanh()),
        Activation::Identity => {}
    }
}

/// `y = W x + b` as a sum of weight columns (column-major storage, contiguous columns),
/// four columns per pass over `y`, skipping zero inputs (half of them after a ReLU). Skipping
/// is exact because weights are finite. This is several times faster than nalgebra's generic
/// strided `gemv` and auto-vectorises on baseline x86-64.
fn affine(layer: &Dense, x: &[f32], y: &mut [f32], nonzero: &mut Vec<(usize, f32)>) {
    let rows = layer.weight.nrows();
    let w = layer.weight.as_slice();
    let col = |j: usize| &w[j * rows..(j + 1) * rows];
    y.copy_from_slice(layer.bias.as_slice());
    nonzero.clear();
    nonzero.extend(x.iter().copied().enumerate().filter(|(_, v)| *v != 0.0));
    let mut quads = nonzero.chunks_exact(4);
    for q in &mut quads {
        let [(j0, x0), (j1, x1), (j2, x2), (j3, x3)] = [q[0], q[1], q[2], q[3]];
        for ((((yi, a), b), c), d) in y
            .iter_mut()
            .zip(col(j0))
            .zip(col(j1))
            .zip(col(j2))
            .zip(col(j3))
        {
            *yi += a * x0 + b * x1 + c * x2 + d * x3;
        }
    }
    for &(j, xj) in quads.remainder() {
        for (yi, a) in y.iter_mut().zip(col(j)) {
            *yi += a * xj;
        }
    }
}

/// A frozen policy acting as deployed, with its own noise stream ([`FrozenPolicy::deployed`]).
#[derive(Debug)]
pub struct DeployedActor<'a> {
    policy: &'a FrozenPolicy,
    noise: rand_chacha::ChaCha8Rng,
}

impl DeployedActor<'_> {
    /// The deployed action at `obs` into `out` (a smoothed policy draws its noise).
    pub fn act(&mut self, obs: &[f64], out: &mut [f64]) -> Result<(), ActError> {
        self.policy.act_deployed(obs, &mut self.noise, out)
    }

    /// [`FrozenPolicy::act_fail_safe`] with this actor's noise stream.
    pub fn act_fail_safe(
        &mut self,
        obs: &[f64],
        fallback: &[f64],
        out: &mut [f64],
    ) -> Result<(), ActError> {
        self.policy
            .act_fail_safe(obs, &mut self.noise, fallback, out)
    }
}
