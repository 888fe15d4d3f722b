//! Differentiable heads of a frozen policy, in f64: the action mean, the value network and the
//! cost critic, with vector-Jacobian products with respect to the **raw** observation.
//!
//! The deployed action ([`FrozenPolicy::act`]) is computed in f32 like the trainer; the heads
//! here run forward and backward passes in f64 on the stored f32 weights (widened exactly), so that
//! gradients agree with central finite differences of the same f64 function to ~1e-8 and the
//! white-box attacks (`radar-whitebox`) optimise a smooth objective. The f64 mean and the f32
//! action differ by f32 rounding (~1e-6 relative).
//!
//! Tensor names (what `radar-learn` exports): the value network is `v.0, v.2, ..., v.out`, the
//! cost critic `c.0, c.2, ..., c.out` (weights `.weight` `[out, in]`, biases `.bias`), hidden
//! layers with the policy trunk's activation (ReLU when the policy has no hidden layer), a
//! scalar output; `pi.log_std` `[act_dim]` is the Gaussian's log standard deviation. All are
//! optional: a policy without them loads and acts as before, and asking for a missing head is
//! an [`ActError::MissingHead`] naming the tensors that were looked for.

use crate::spec::{Activation, ObsNorm, PolicyMeta};
use crate::tensor::Tensor;
use crate::{ActError, FrozenPolicy};

/// Which differentiable output of a policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Head {
    /// The action mean (the last of `layers`, before the action bounds), `act_dim` outputs.
    Mean,
    /// The state value V(o) (`v.*` tensors), one output.
    Value,
    /// The cost value V_c(o) (`c.*` tensors), one output.
    CostValue,
}

impl Head {
    /// A short name for messages.
    pub fn as_str(self) -> &'static str {
        match self {
            Head::Mean => "action mean",
            Head::Value => "value network",
            Head::CostValue => "cost critic",
        }
    }

    fn index(self) -> usize {
        match self {
            Head::Mean => 0,
            Head::Value => 1,
            Head::CostValue => 2,
        }
    }
}

/// One dense layer in f64, stored both column-major (forward: sums of columns over the
/// non-zero inputs) and row-major (backward: sums of rows over the non-zero cotangents).
#[derive(Debug, Clone)]
pub(crate) struct Dense64 {
    rows: usize,
    cols: usize,
    /// The weights as stored (f32) in column-major order for the forward pass; every product
    /// widens them to f64 exactly, so the passes are the f64 function of the stored weights at
    /// half the memory traffic of f64 copies.
    w_col: Vec<f32>,
    /// Row-major copy for the backward pass.
    w_row: Vec<f32>,
    bias: Vec<f64>,
    activation: Activation,
}

impl Dense64 {
    /// From a row-major `[rows, cols]` weight and a `[rows]` bias.
    pub(crate) fn new(
        rows: usize,
        cols: usize,
        w_row_major: &[f32],
        bias: &[f32],
        activation: Activation,
    ) -> Self {
        let w_row: Vec<f32> = w_row_major.to_vec();
        let mut w_col = vec![0.0f32; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                w_col[j * rows + i] = w_row[i * cols + j];
            }
        }
        Self {
            rows,
            cols,
            w_col,
            w_row,
            bias: bias.iter().map(|v| f64::from(*v)).collect(),
            activation,
        }
    }

    fn forward(&self, x: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&self.bias);
        axpy_columns(y, &self.w_col, self.rows, x);
        match self.activation {
            Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
            Activation::Tanh => y.iter_mut().for_each(|v| *v = v.tanh()),
            Activation::Identity => {}
        }
    }

    /// `gx = Wᵀ (act'(y) ⊙ gy)`; `gy` is overwritten with `act'(y) ⊙ gy`.
    fn backward(&self, y: &[f64], gy: &mut [f64], gx: &mut [f64]) {
        match self.activation {
            Activation::Relu => gy.iter_mut().zip(y).for_each(|(g, y)| {
                if *y <= 0.0 {
                    *g = 0.0;
                }
            }),
            Activation::Tanh => gy.iter_mut().zip(y).for_each(|(g, y)| *g *= 1.0 - y * y),
            Activation::Identity => {}
        }
        gx.fill(0.0);
        axpy_columns(gx, &self.w_row, self.cols, gy);
    }
}

/// `y += Σ_j x_j · W[:, j]` for the column-major `w` (`len` = `y.len()` per column), skipping
/// zero `x_j` (ReLU outputs and masked cotangents are often zero). Each `y_i` accumulates in
/// the order of `j` whatever the vector width, so the AVX path is bit-identical to the
/// portable one (no fused multiply-add); it only does four lanes at a time instead of two.
fn axpy_columns(y: &mut [f64], w: &[f32], len: usize, x: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        #[allow(unsafe_code)]
        // SAFETY: the only precondition of a `#[target_feature(enable = "avx")]` function is
        // that the CPU supports AVX, which was detected just above.
        unsafe {
            axpy_columns_avx(y, w, len, x);
        }
        return;
    }
    axpy_columns_portable(y, w, len, x);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn axpy_columns_avx(y: &mut [f64], w: &[f32], len: usize, x: &[f64]) {
    axpy_columns_portable(y, w, len, x);
}

/// Four non-zero columns per pass over `y`, so `y` is loaded and stored once per four columns;
/// `y_i + a + b + c + d` evaluates left to right, the same sums in the same order as one
/// column at a time.
#[inline(always)]
fn axpy_columns_portable(y: &mut [f64], w: &[f32], len: usize, x: &[f64]) {
    let mut cols = w
        .chunks_exact(len)
        .zip(x)
        .filter(|(_, xj)| **xj != 0.0)
        .map(|(col, xj)| (col, *xj));
    loop {
        match (cols.next(), cols.next(), cols.next(), cols.next()) {
            (Some((ca, xa)), Some((cb, xb)), Some((cc, xc)), Some((cd, xd))) => {
                for ((((yi, a), b), c), d) in y.iter_mut().zip(ca).zip(cb).zip(cc).zip(cd) {
                    *yi = *yi
                        + f64::from(*a) * xa
                        + f64::from(*b) * xb
                        + f64::from(*c) * xc
                        + f64::from(*d) * xd;
                }
            }
            rest => {
                for (col, xj) in [rest.0, rest.1, rest.2].into_iter().flatten() {
                    for (yi, wi) in y.iter_mut().zip(col) {
                        *yi += f64::from(*wi) * xj;
                    }
                }
                return;
            }
        }
    }
}

/// A feed-forward network in f64.
#[derive(Debug, Clone)]
pub(crate) struct Net64 {
    layers: Vec<Dense64>,
    /// `[in, out of layer 0, ...]`.
    widths: Vec<usize>,
}

impl Net64 {
    pub(crate) fn new(layers: Vec<Dense64>) -> Self {
        let widths = layers
            .first()
            .map(|l| l.cols)
            .into_iter()
            .chain(layers.iter().map(|l| l.rows))
            .collect();
        Self { layers, widths }
    }

    fn out_dim(&self) -> usize {
        self.widths.last().copied().unwrap_or(0)
    }
}

/// A head as loaded: absent, usable, or present but malformed (kept as a message so that a
/// broken critic never stops a policy from acting).
#[derive(Debug, Clone)]
pub(crate) enum HeadState {
    Absent(String),
    Ready(Net64),
    Invalid(String),
}

/// Buffers of one head's passes.
#[derive(Debug, Clone, Default)]
struct HeadScratch {
    /// `acts[0]` normalised input, `acts[k + 1]` output of layer `k`.
    acts: Vec<Vec<f64>>,
    /// Cotangents, widest layer.
    g: Vec<f64>,
    g2: Vec<f64>,
}

impl HeadScratch {
    fn fit(&mut self, net: &Net64) {
        let fits = self.acts.len() == net.widths.len()
            && self
                .acts
                .iter()
                .zip(&net.widths)
                .all(|(a, w)| a.len() == *w);
        if !fits {
            self.acts = net.widths.iter().map(|w| vec![0.0; *w]).collect();
            let widest = net.widths.iter().copied().max().unwrap_or(0);
            self.g = vec![0.0; widest];
            self.g2 = vec![0.0; widest];
        }
    }
}

/// Preallocated buffers for [`FrozenPolicy::head_forward`], [`FrozenPolicy::head_vjp`] and
/// friends: after the first call for a head, passes allocate nothing.
#[derive(Debug, Clone, Default)]
pub struct GradScratch {
    heads: [HeadScratch; 3],
    mean: Vec<f64>,
    cot: Vec<f64>,
}

impl FrozenPolicy {
    fn head_net(&self, head: Head) -> Result<&Net64, ActError> {
        let state = match head {
            Head::Mean => return Ok(&self.pi64),
            Head::Value => &self.value,
            Head::CostValue => &self.cost,
        };
        match state {
            HeadState::Ready(net) => Ok(net),
            HeadState::Absent(detail) | HeadState::Invalid(detail) => Err(ActError::MissingHead {
                head: head.as_str(),
                detail: detail.clone(),
            }),
        }
    }

    /// True when `head` can be evaluated (the mean always can).
    pub fn has_head(&self, head: Head) -> bool {
        self.head_net(head).is_ok()
    }

    /// `Ok` when `head` can be evaluated, else the error saying why not (missing or malformed
    /// tensors, by name).
    pub fn require_head(&self, head: Head) -> Result<(), ActError> {
        self.head_net(head).map(|_| ())
    }

    /// Standard deviation of the Gaussian policy, `exp(pi.log_std)`, when exported.
    pub fn action_std(&self) -> Option<&[f64]> {
        self.action_std.as_deref()
    }

    /// Fresh buffers for the differentiable heads.
    pub fn grad_scratch(&self) -> GradScratch {
        GradScratch::default()
    }

    fn check_grad_obs(&self, obs: &[f64]) -> Result<(), ActError> {
        if obs.len() != self.meta.obs_dim {
            return Err(ActError::ObsDim {
                expected: self.meta.obs_dim,
                found: obs.len(),
            });
        }
        if let Some(index) = obs.iter().position(|v| v.is_nan()) {
            return Err(ActError::NanObservation { index });
        }
        Ok(())
    }

    /// f64 forward pass of `head` at the raw observation `obs`, written into `out`
    /// (`act_dim` entries for [`Head::Mean`], unclipped; one for the critics).
    pub fn head_forward(
        &self,
        s: &mut GradScratch,
        head: Head,
        obs: &[f64],
        out: &mut [f64],
    ) -> Result<(), ActError> {
        let net = self.head_net(head)?;
        self.check_grad_obs(obs)?;
        if out.len() != net.out_dim() {
            return Err(ActError::ActDim {
                expected: net.out_dim(),
                found: out.len(),
            });
        }
        let hs = &mut s.heads[head.index()];
        hs.fit(net);
        forward(net, &self.meta.obs_norm, hs, obs);
        out.copy_from_slice(&hs.acts[net.layers.len()]);
        finite_check(out)
    }

    /// Vector-Jacobian product of `head` at the raw observation `obs`:
    /// `grad = J(obs)ᵀ cotangent`, where `J` is the Jacobian of the head's output with respect to
    /// the raw observation (through the normalisation and its clip, whose gradient is zero where
    /// it clips). The head's output is written into `out` as by [`head_forward`](Self::head_forward).
    pub fn head_vjp(
        &self,
        s: &mut GradScratch,
        head: Head,
        obs: &[f64],
        cotangent: &[f64],
        out: &mut [f64],
        grad: &mut [f64],
    ) -> Result<(), ActError> {
        self.head_forward(s, head, obs, out)?;
        self.vjp_after_forward(s, head, obs, cotangent, grad)
    }

    /// The backward pass of `head` after [`head_forward`](Self::head_forward) at `obs` left
    /// its activations in `s`.
    fn vjp_after_forward(
        &self,
        s: &mut GradScratch,
        head: Head,
        obs: &[f64],
        cotangent: &[f64],
        grad: &mut [f64],
    ) -> Result<(), ActError> {
        let net = self.head_net(head)?;
        if cotangent.len() != net.out_dim() {
            return Err(ActError::ActDim {
                expected: net.out_dim(),
                found: cotangent.len(),
            });
        }
        if grad.len() != self.meta.obs_dim {
            return Err(ActError::ObsDim {
                expected: self.meta.obs_dim,
                found: grad.len(),
            });
        }
        let hs = &mut s.heads[head.index()];
        backward(net, &self.meta.obs_norm, hs, obs, cotangent, grad);
        finite_check(grad)
    }

    /// The MAD objective `Σ_j ((μ_j(obs) − reference_j) / σ_j)²` (σ = [`action_std`](Self::action_std),
    /// 1 when not exported) and, with `grad`, its gradient with respect to the raw observation.
    pub fn mad(
        &self,
        s: &mut GradScratch,
        obs: &[f64],
        reference: &[f64],
        grad: Option<&mut [f64]>,
    ) -> Result<f64, ActError> {
        let act_dim = self.meta.act_dim;
        if reference.len() != act_dim {
            return Err(ActError::ActDim {
                expected: act_dim,
                found: reference.len(),
            });
        }
        let mut mean = std::mem::take(&mut s.mean);
        let mut cot = std::mem::take(&mut s.cot);
        mean.resize(act_dim, 0.0);
        cot.resize(act_dim, 0.0);
        let result = (|| {
            self.head_forward(s, Head::Mean, obs, &mut mean)?;
            let mut f = 0.0;
            for j in 0..act_dim {
                let sd = self.action_std.as_ref().map_or(1.0, |v| v[j]);
                let d = (mean[j] - reference[j]) / sd;
                f += d * d;
                cot[j] = 2.0 * d / sd;
            }
            if let Some(grad) = grad {
                self.vjp_after_forward(s, Head::Mean, obs, &cot, grad)?;
            }
            Ok(f)
        })();
        s.mean = mean;
        s.cot = cot;
        result
    }

    /// A critic's value at the raw observation ([`Head::Value`] or [`Head::CostValue`]) and,
    /// with `grad`, its gradient with respect to the raw observation.
    pub fn critic(
        &self,
        s: &mut GradScratch,
        head: Head,
        obs: &[f64],
        grad: Option<&mut [f64]>,
    ) -> Result<f64, ActError> {
        if head == Head::Mean {
            return Err(ActError::MissingHead {
                head: head.as_str(),
                detail: "the action mean is not a critic; use mad or head_vjp".into(),
            });
        }
        let mut out = [0.0];
        self.head_forward(s, head, obs, &mut out)?;
        if let Some(g) = grad {
            self.vjp_after_forward(s, head, obs, &[1.0], g)?;
        }
        Ok(out[0])
    }
}

fn finite_check(v: &[f64]) -> Result<(), ActError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(ActError::NanAction { index }),
        None => Ok(()),
    }
}

fn forward(net: &Net64, norm: &ObsNorm, hs: &mut HeadScratch, obs: &[f64]) {
    for (((x, o), m), sd) in hs.acts[0]
        .iter_mut()
        .zip(obs)
        .zip(&norm.mean)
        .zip(&norm.std)
    {
        *x = ((o - m) / sd).clamp(-norm.clip, norm.clip);
    }
    for (k, layer) in net.layers.iter().enumerate() {
        let (done, rest) = hs.acts.split_at_mut(k + 1);
        layer.forward(&done[k], &mut rest[0]);
    }
}

/// Backward pass after [`forward`] left its activations in `hs`.
fn backward(
    net: &Net64,
    norm: &ObsNorm,
    hs: &mut HeadScratch,
    obs: &[f64],
    cotangent: &[f64],
    grad: &mut [f64],
) {
    let n = net.layers.len();
    let HeadScratch { acts, g, g2 } = hs;
    g[..cotangent.len()].copy_from_slice(cotangent);
    for k in (0..n).rev() {
        let layer = &net.layers[k];
        let (gy, gx) = (&mut g[..layer.rows], &mut g2[..layer.cols]);
        layer.backward(&acts[k + 1], gy, gx);
        std::mem::swap(g, g2);
    }
    for (j, gr) in grad.iter_mut().enumerate() {
        let z = (obs[j] - norm.mean[j]) / norm.std[j];
        *gr = if z > -norm.clip && z < norm.clip {
            g[j] / norm.std[j]
        } else {
            0.0
        };
    }
}

/// Tensors looked up for a critic: `{prefix}.0`, `{prefix}.2`, ... then `{prefix}.out`.
pub(crate) fn build_critic(
    prefix: &str,
    meta: &PolicyMeta,
    get: &dyn Fn(&str) -> Result<Option<Tensor>, String>,
) -> HeadState {
    let out_w = format!("{prefix}.out.weight");
    match get(&out_w) {
        Ok(None) => {
            return HeadState::Absent(format!(
                "the weights hold no `{out_w}` (expected {prefix}.0, {prefix}.2, ..., {prefix}.out)"
            ));
        }
        Err(m) => return HeadState::Invalid(format!("tensor `{out_w}`: {m}")),
        Ok(Some(_)) => {}
    }
    let hidden_act = if meta.layers.len() > 1 {
        meta.layers[0].activation
    } else {
        Activation::Relu
    };
    let mut layers = Vec::new();
    let mut width = meta.obs_dim;
    let mut k = 0usize;
    loop {
        let name = format!("{prefix}.{k}");
        let w = match get(&format!("{name}.weight")) {
            Ok(Some(w)) => w,
            Ok(None) => break,
            Err(m) => return HeadState::Invalid(format!("tensor `{name}.weight`: {m}")),
        };
        match dense(&name, &w, get, width, None, hidden_act) {
            Ok(d) => {
                width = d.rows;
                layers.push(d);
            }
            Err(m) => return HeadState::Invalid(m),
        }
        k += 2;
    }
    let name = format!("{prefix}.out");
    let w = match get(&out_w) {
        Ok(Some(w)) => w,
        Ok(None) => return HeadState::Invalid(format!("tensor `{out_w}` vanished")),
        Err(m) => return HeadState::Invalid(format!("tensor `{out_w}`: {m}")),
    };
    match dense(&name, &w, get, width, Some(1), Activation::Identity) {
        Ok(d) => layers.push(d),
        Err(m) => return HeadState::Invalid(m),
    }
    HeadState::Ready(Net64::new(layers))
}

fn dense(
    name: &str,
    w: &Tensor,
    get: &dyn Fn(&str) -> Result<Option<Tensor>, String>,
    in_dim: usize,
    out_dim: Option<usize>,
    activation: Activation,
) -> Result<Dense64, String> {
    let [rows, cols] = *w.shape() else {
        return Err(format!(
            "tensor `{name}.weight`: shape {:?} is not 2-D [out, in]",
            w.shape()
        ));
    };
    if cols != in_dim || rows == 0 || out_dim.is_some_and(|o| o != rows) {
        return Err(format!(
            "tensor `{name}.weight`: shape [{rows}, {cols}], expected [{}, {in_dim}]",
            out_dim.map_or_else(|| ">= 1".to_owned(), |o| o.to_string())
        ));
    }
    let b = match get(&format!("{name}.bias")) {
        Ok(Some(b)) => b,
        Ok(None) => return Err(format!("tensor `{name}.bias`: not found")),
        Err(m) => return Err(format!("tensor `{name}.bias`: {m}")),
    };
    if b.shape() != [rows] {
        return Err(format!(
            "tensor `{name}.bias`: shape {:?}, expected [{rows}]",
            b.shape()
        ));
    }
    if let Some(v) = w.data().iter().chain(b.data()).find(|v| !v.is_finite()) {
        return Err(format!(
            "tensor `{name}`: holds {v}, weights must be finite"
        ));
    }
    Ok(Dense64::new(rows, cols, w.data(), b.data(), activation))
}

/// `exp(pi.log_std)` when present with shape `[act_dim]` and finite; `None` otherwise.
pub(crate) fn action_std(
    meta: &PolicyMeta,
    get: &dyn Fn(&str) -> Result<Option<Tensor>, String>,
) -> Option<Vec<f64>> {
    let t = get("pi.log_std").ok()??;
    if t.shape() != [meta.act_dim] {
        return None;
    }
    let v: Vec<f64> = t.data().iter().map(|x| f64::from(*x).exp()).collect();
    v.iter().all(|x| x.is_finite() && *x > 0.0).then_some(v)
}

#[cfg(test)]
#[path = "grad_tests.rs"]
mod tests;
