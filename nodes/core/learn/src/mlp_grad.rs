//! PPO's minibatch loss and its gradient for the Gaussian actor-critic, written out in Rust
//! (f32).
//!
//! Every method but `cpo` and `sa_ppo` takes `epochs × rollout / minibatch` gradient steps per
//! update (320 at Table 2's settings), each over 64 samples of a 2×256 policy and a 2×256 value
//! net. At that size libtorch spends about as long in per-operation overhead and autograd
//! bookkeeping as in the products themselves. This module computes the loss of
//! `Trainer::learn`'s libtorch path — the clipped surrogate of the diagonal Gaussian on the
//! policy MLP's mean with its state-independent log-std, the value net's squared error, the
//! cost critic's (a head on the value trunk or a net of its own), the entropy bonus — and its
//! gradient with respect to every variable, in one forward pass that keeps the activations and
//! one backward pass, on the optimiser's flat buffers.
//!
//! Arithmetic: the products are [`crate::kernels`]' fused multiply-add chains in a fixed order,
//! so the AVX2 and portable paths give the same bits and a run repeats to the bit. The order
//! differs from libtorch's, so the two paths agree to rounding (the unit tests check every
//! gradient against libtorch's autograd), not bit for bit.

use std::ops::Range;

use radar_policy_runtime::Activation;

use crate::kernels::{
    Dense, Scratch, Slots, dense_forward, exp_f32, fma_available, linear_backward, sized,
    tower_backward, tower_forward, transpose,
};

/// The cost critic's variables.
#[derive(Debug, Clone)]
pub(crate) enum CostLayout {
    None,
    /// `c.out` on the value net's last hidden layer.
    Head(Dense),
    /// A trunk of its own, then `c.out`.
    Net(Vec<Dense>, Dense),
}

/// Where each variable of the actor-critic lies in the flat buffer.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub(crate) activation: Activation,
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    pub(crate) pi: Vec<Dense>,
    pub(crate) mean: Dense,
    pub(crate) log_std: Range<usize>,
    pub(crate) v: Vec<Dense>,
    pub(crate) v_out: Dense,
    pub(crate) cost: CostLayout,
    pub(crate) total: usize,
}

/// What [`Layout::new`] needs to know of the networks.
#[derive(Debug, Clone)]
pub(crate) struct Shape<'a> {
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    pub(crate) pi_hidden: &'a [usize],
    pub(crate) v_hidden: &'a [usize],
    pub(crate) activation: Activation,
    /// `None`: no cost critic; `Some(true)`: a head on the value trunk; `Some(false)`: a net.
    pub(crate) cost_head: Option<bool>,
}

impl Layout {
    /// The layout from the optimiser's slots (`slot(name)` gives a variable's range, `total`
    /// the buffer's length), with [`crate::ActorCritic`]'s variable names. Every variable
    /// must exist with its size.
    pub(crate) fn new(
        slot: impl Fn(&str) -> Option<Range<usize>>,
        total: usize,
        shape: &Shape<'_>,
    ) -> Result<Self, String> {
        let slots = Slots(slot);
        let get = |name: &str, len: usize| slots.get(name, len);
        let dense = |prefix: &str, inp: usize, out: usize| slots.dense(prefix, inp, out);
        let trunk = |prefix: &str, widths: &[usize]| -> Result<(Vec<Dense>, usize), String> {
            let mut layers = Vec::with_capacity(widths.len());
            let mut inp = shape.obs_dim;
            for (i, &w) in widths.iter().enumerate() {
                layers.push(dense(&format!("{prefix}.{}", 2 * i), inp, w)?);
                inp = w;
            }
            Ok((layers, inp))
        };
        let (pi, pi_top) = trunk("pi", shape.pi_hidden)?;
        let (v, v_top) = trunk("v", shape.v_hidden)?;
        let cost = match shape.cost_head {
            None => CostLayout::None,
            Some(true) => CostLayout::Head(dense("c.out", v_top, 1)?),
            Some(false) => {
                let (c, c_top) = trunk("c", shape.v_hidden)?;
                CostLayout::Net(c, dense("c.out", c_top, 1)?)
            }
        };
        Ok(Layout {
            activation: shape.activation,
            obs_dim: shape.obs_dim,
            act_dim: shape.act_dim,
            mean: dense("pi.mean", pi_top, shape.act_dim)?,
            log_std: get("pi.log_std", shape.act_dim)?,
            pi,
            v_out: dense("v.out", v_top, 1)?,
            v,
            cost,
            total,
        })
    }
}

/// One minibatch: rows of a packed sample table, each `obs_dim + act_dim + 4` values — the
/// normalised observation, the action, the behaviour log-likelihood, the advantage, the return
/// and the cost return (`Trainer::learn`'s table).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Minibatch<'a> {
    pub(crate) rows: &'a [f32],
    pub(crate) index: &'a [i64],
}

impl Minibatch<'_> {
    /// The `i`-th sample's row of the table.
    #[inline(always)]
    fn row(&self, i: usize, lay: &Layout) -> &[f32] {
        let width = lay.obs_dim + lay.act_dim + 4;
        &self.rows[self.index[i] as usize * width..][..width]
    }
}

pub(crate) use crate::kernels::LossConsts;

/// The loss terms of one minibatch (what the libtorch path reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Losses {
    pub(crate) policy: f64,
    pub(crate) value: f64,
    /// The cost critic's squared error (0 without one).
    pub(crate) cost: f64,
}

/// One side's buffers, reused from step to step (sized on first use): the policy's (its trunk,
/// the mean, the log-ratios) or the value net's (its trunk, a cost net's trunk, the value and
/// the cost value).
#[derive(Debug, Default)]
struct Side {
    /// The trunk's kept activations (after the non-linearity), per layer `[n, width]`.
    acts: Vec<Vec<f32>>,
    /// A cost net's trunk (value side only).
    c: Vec<Vec<f32>>,
    /// The mean (policy) or the value.
    out: Vec<f32>,
    cost: Vec<f32>,
    log_ratio: Vec<f32>,
    /// Transposed weights.
    wt: Vec<f32>,
    /// Backward scratch.
    d_out: Vec<f32>,
    d_cost: Vec<f32>,
    d_h: Vec<f32>,
    d_h2: Vec<f32>,
    d_z: Vec<f32>,
    scratch: Scratch,
}

/// Which half of the loss a [`Side`] computes.
#[derive(Debug, Clone, Copy)]
enum Half {
    /// The clipped surrogate (and entropy bonus) through the policy MLP and its log-std.
    Policy,
    /// The value net's and the cost critic's squared errors.
    Value,
}

/// The value half's thread needs little stack (its buffers are on the heap); a small one is
/// cheaper to map at every step.
const VALUE_THREAD_STACK: usize = 128 * 1024;

/// Buffers reused from step to step (sized on first use).
///
/// The policy and the value net share no variable, so their halves of the loss and gradient
/// are independent computations: with [`Workspace::split`] the value half runs on a second
/// thread into a buffer of its own while the policy half runs on the caller's, then its ranges
/// are copied over. Each half does the same operations in the same order either way, so the
/// gradient is the same bits with and without the split (tested).
#[derive(Debug, Default)]
pub(crate) struct Workspace {
    obs: Vec<f32>,
    pi: Side,
    v: Side,
    /// The value half's gradient when it runs on its own thread.
    v_grad: Vec<f32>,
    /// Run the value half on a second thread.
    pub(crate) split: bool,
}

impl Workspace {
    /// The loss of minibatch `mb` and its gradient, written to `grad` (the optimiser's layout,
    /// `lay.total` values; overwritten). The minibatch's log-ratios are then in
    /// [`Workspace::log_ratios`].
    pub(crate) fn loss_and_grad(
        &mut self,
        p: &[f32],
        lay: &Layout,
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> Losses {
        let od = lay.obs_dim;
        let width = od + lay.act_dim + 4;
        let n = mb.index.len();
        let obs = sized(&mut self.obs, n * od);
        for (dst, &i) in obs.chunks_exact_mut(od.max(1)).zip(mb.index) {
            let i = i as usize;
            dst.copy_from_slice(&mb.rows[i * width..i * width + od]);
        }
        let obs = &self.obs[..];
        let grad = &mut grad[..lay.total];
        grad.fill(0.0);
        let (pl, (vl, cl)) = if self.split {
            let v_grad = sized(&mut self.v_grad, lay.total);
            v_grad.fill(0.0);
            let (pi, v) = (&mut self.pi, &mut self.v);
            let (pl, value) = std::thread::scope(|s| {
                let value = std::thread::Builder::new()
                    .stack_size(VALUE_THREAD_STACK)
                    .spawn_scoped(s, || v.half(Half::Value, p, lay, obs, mb, k, v_grad));
                let (pl, _) = pi.half(Half::Policy, p, lay, obs, mb, k, grad);
                let value = value.ok().map(|h| {
                    h.join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                });
                (pl, value)
            });
            // A thread that could not start leaves the value half to this one.
            let value = value.unwrap_or_else(|| {
                self.v
                    .half(Half::Value, p, lay, obs, mb, k, &mut self.v_grad)
            });
            for r in lay.value_ranges() {
                grad[r.clone()].copy_from_slice(&self.v_grad[r]);
            }
            (pl, value)
        } else {
            let (pl, _) = self.pi.half(Half::Policy, p, lay, obs, mb, k, grad);
            (pl, self.v.half(Half::Value, p, lay, obs, mb, k, grad))
        };
        let nf = n as f32;
        Losses {
            policy: f64::from(-pl / nf),
            value: f64::from(vl / nf),
            cost: f64::from(cl / nf),
        }
    }

    /// The log-ratios (new − behaviour log-likelihood) of the last minibatch.
    pub(crate) fn log_ratios(&self) -> &[f32] {
        &self.pi.log_ratio
    }
}

impl Layout {
    /// The ranges of the value half's variables (the value net and the cost critic).
    fn value_ranges(&self) -> impl Iterator<Item = Range<usize>> + '_ {
        let cost: Vec<&Dense> = match &self.cost {
            CostLayout::None => Vec::new(),
            CostLayout::Head(out) => vec![out],
            CostLayout::Net(layers, out) => layers.iter().chain([out]).collect(),
        };
        self.v
            .iter()
            .chain([&self.v_out])
            .chain(cost)
            .flat_map(|d| [d.w.clone(), d.b.clone()])
    }
}

impl Side {
    /// One half of the loss and its gradient (into this half's ranges of `grad`, which must be
    /// zero there): the policy's surrogate sum (and 0), or the value's and the cost's sums of
    /// squared errors.
    #[allow(
        clippy::too_many_arguments,
        reason = "the kernel's operands, each a distinct buffer"
    )]
    fn half(
        &mut self,
        half: Half,
        p: &[f32],
        lay: &Layout,
        obs: &[f32],
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> (f32, f32) {
        #[cfg(target_arch = "x86_64")]
        if fma_available() {
            #[allow(unsafe_code)]
            // SAFETY: the only precondition of a `#[target_feature(enable = "avx2,fma")]`
            // function is that the CPU supports both, which was detected just above.
            return unsafe { self.half_fma(half, p, lay, obs, mb, k, grad) };
        }
        self.half_portable(half, p, lay, obs, mb, k, grad)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[allow(
        clippy::too_many_arguments,
        reason = "the kernel's operands, each a distinct buffer"
    )]
    fn half_fma(
        &mut self,
        half: Half,
        p: &[f32],
        lay: &Layout,
        obs: &[f32],
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> (f32, f32) {
        self.half_portable(half, p, lay, obs, mb, k, grad)
    }

    #[inline(always)]
    #[allow(
        clippy::too_many_arguments,
        reason = "the kernel's operands, each a distinct buffer"
    )]
    fn half_portable(
        &mut self,
        half: Half,
        p: &[f32],
        lay: &Layout,
        obs: &[f32],
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> (f32, f32) {
        match half {
            Half::Policy => (self.policy(p, lay, obs, mb, k, grad), 0.0),
            Half::Value => self.value(p, lay, obs, mb, k, grad),
        }
    }

    /// The trunk `layers` and the output layer `head` over the minibatch's observations: the
    /// trunk's activations kept in `acts`, the output in `out`.
    #[inline(always)]
    fn forward(
        &mut self,
        layers: &[Dense],
        head: &Dense,
        activation: Activation,
        p: &[f32],
        obs: &[f32],
        n: usize,
    ) {
        let top = tower_forward(&mut self.acts, layers, activation, p, obs, n, &mut self.wt);
        head_forward(top, head, p, n, &mut self.wt, &mut self.out);
    }

    /// The policy half: the mean, the clipped surrogate's sum over the minibatch, and its
    /// gradient (with the entropy bonus's) with respect to the policy MLP and the log-std.
    #[inline(always)]
    fn policy(
        &mut self,
        p: &[f32],
        lay: &Layout,
        obs: &[f32],
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> f32 {
        let (od, ad) = (lay.obs_dim, lay.act_dim);
        let n = mb.index.len();
        let row = |i: usize| mb.row(i, lay);
        self.forward(&lay.pi, &lay.mean, lay.activation, p, obs, n);

        let nf = n as f32;
        let log_std = &p[lay.log_std.clone()];
        let sd: Vec<f32> = log_std.iter().map(|l| exp_f32(*l)).collect();
        let log_norm = (0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
        let mut pl = 0f32;
        let d_mean = sized(&mut self.d_out, n * ad);
        let mut d_log_std = vec![0f32; ad];
        let log_ratios = sized(&mut self.log_ratio, n);
        for i in 0..n {
            let r = row(i);
            let (a, tail) = (&r[od..od + ad], &r[od + ad..]);
            let (logp, adv) = (tail[0], tail[1]);
            let mut lp = 0f32;
            for x in 0..ad {
                let z = (a[x] - self.out[i * ad + x]) / sd[x];
                lp += z * z * -0.5 - log_std[x] - log_norm;
            }
            let log_ratio = lp - logp;
            log_ratios[i] = log_ratio;
            let ratio = exp_f32(log_ratio);
            let s1 = ratio * adv;
            let s2 = ratio.clamp(1.0 - k.clip, 1.0 + k.clip) * adv;
            pl += s1.min(s2);
            // d(−mean of min)/d ratio: the unclipped branch when it is the smaller (ties
            // included: there the clipped branch equals it and passes the gradient too).
            let d_ratio = if s1 <= s2 { -adv / nf } else { 0.0 };
            let d_lp = d_ratio * ratio;
            for x in 0..ad {
                let z = (a[x] - self.out[i * ad + x]) / sd[x];
                d_mean[i * ad + x] = d_lp * (z / sd[x]);
                d_log_std[x] += d_lp * (z * z - 1.0);
            }
        }
        for (g, d) in grad[lay.log_std.clone()].iter_mut().zip(&d_log_std) {
            *g = *d - k.ent_coef;
        }

        let s = &mut self.scratch;
        let top = self.acts.last().map_or(obs, Vec::as_slice);
        head_backward(&self.d_out, top, &lay.mean, p, n, grad, &mut self.d_h, s);
        tower_backward(
            &self.acts,
            &lay.pi,
            lay.activation,
            p,
            obs,
            n,
            grad,
            &mut self.d_h,
            &mut self.d_z,
            s,
        );
        pl
    }

    /// The value half: the value (and cost value), the sums of their squared errors, and their
    /// gradient with respect to the value net (with the cost head's share of its trunk) and a
    /// cost net of its own.
    #[inline(always)]
    fn value(
        &mut self,
        p: &[f32],
        lay: &Layout,
        obs: &[f32],
        mb: Minibatch<'_>,
        k: LossConsts,
        grad: &mut [f32],
    ) -> (f32, f32) {
        let (od, ad) = (lay.obs_dim, lay.act_dim);
        let n = mb.index.len();
        let row = |i: usize| mb.row(i, lay);
        self.forward(&lay.v, &lay.v_out, lay.activation, p, obs, n);
        let v_top = self.acts.last().map_or(obs, Vec::as_slice);
        match &lay.cost {
            CostLayout::None => {}
            CostLayout::Head(out) => head_forward(v_top, out, p, n, &mut self.wt, &mut self.cost),
            CostLayout::Net(layers, out) => {
                let c_top =
                    tower_forward(&mut self.c, layers, lay.activation, p, obs, n, &mut self.wt);
                head_forward(c_top, out, p, n, &mut self.wt, &mut self.cost);
            }
        }

        let nf = n as f32;
        let (mut vl, mut cl) = (0f32, 0f32);
        let d_value = sized(&mut self.d_out, n);
        let d_cost = sized(&mut self.d_cost, n);
        let has_cost = !matches!(lay.cost, CostLayout::None);
        for i in 0..n {
            let tail = &row(i)[od + ad..];
            let (ret, cret) = (tail[2], tail[3]);
            let dv = self.out[i] - ret;
            vl += dv * dv;
            d_value[i] = k.vf_coef * 2.0 * dv / nf;
            if has_cost {
                let dc = self.cost[i] - cret;
                cl += dc * dc;
                d_cost[i] = k.vf_coef * 2.0 * dc / nf;
            } else {
                d_cost[i] = 0.0;
            }
        }

        let (d_h, d_h2, d_z) = (&mut self.d_h, &mut self.d_h2, &mut self.d_z);
        let s = &mut self.scratch;
        let top = self.acts.last().map_or(obs, Vec::as_slice);
        head_backward(&self.d_out, top, &lay.v_out, p, n, grad, d_h, s);
        if let CostLayout::Head(out) = &lay.cost {
            head_backward(&self.d_cost, top, out, p, n, grad, d_h2, s);
            for (a, b) in d_h.iter_mut().zip(d_h2.iter()) {
                *a += b;
            }
        }
        tower_backward(
            &self.acts,
            &lay.v,
            lay.activation,
            p,
            obs,
            n,
            grad,
            d_h,
            d_z,
            s,
        );
        if let CostLayout::Net(layers, out) = &lay.cost {
            let top = self.c.last().map_or(obs, Vec::as_slice);
            head_backward(&self.d_cost, top, out, p, n, grad, d_h, s);
            tower_backward(
                &self.c,
                layers,
                lay.activation,
                p,
                obs,
                n,
                grad,
                d_h,
                d_z,
                s,
            );
        }
        (vl, cl)
    }
}

/// An output layer (identity) over `n` rows of `x`.
#[inline(always)]
fn head_forward(x: &[f32], d: &Dense, p: &[f32], n: usize, wt: &mut Vec<f32>, out: &mut Vec<f32>) {
    transpose(&p[d.w.clone()], d.out, d.inp, wt);
    let y = sized(out, n * d.out);
    dense_forward(x, wt, &p[d.b.clone()], n, d, y);
}

/// An output layer's backward pass: its weight and bias gradients from `dy` (`n × out`) and
/// `d_x = dy · W` (`n × inp`, overwritten).
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands, each a distinct buffer"
)]
#[inline(always)]
fn head_backward(
    dy: &[f32],
    x: &[f32],
    d: &Dense,
    p: &[f32],
    n: usize,
    grad: &mut [f32],
    d_x: &mut Vec<f32>,
    s: &mut Scratch,
) {
    linear_backward(
        dy,
        x,
        p,
        (&d.w, &[&d.b]),
        (n, d.out, d.inp),
        grad,
        Some(d_x),
        (&mut s.t1, &mut s.t2),
    );
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "test: a failed unwrap is a failed test")]
    use super::*;
    use crate::adam::Adam;
    use crate::train::torch_loss;
    use crate::{ActorCritic, ActorCriticConfig};
    use rand::{Rng, SeedableRng};
    use tch::{Device, Tensor};

    /// A net of `cfg`'s shape, a table of `rows` samples whose log-likelihoods sit on both
    /// sides of the clip, and the Rust path's and libtorch's loss terms and gradients.
    fn check(activation: Activation, cost: Option<bool>, ent_coef: f32) {
        let (od, ad) = (5usize, 2usize);
        let cfg = ActorCriticConfig {
            pi_hidden: vec![24, 20],
            v_hidden: vec![24, 20],
            activation,
            cost_critic: cost.is_some(),
            cost_head_on_value_trunk: cost.unwrap_or(true),
            init_log_std: -0.3,
            ..ActorCriticConfig::new(od, ad)
        };
        let ac = ActorCritic::new(cfg.clone(), Device::Cpu, 7).unwrap();
        let vars: Vec<(String, Tensor)> = ac.var_store().variables().into_iter().collect();
        let adam = Adam::new(vars, 3e-4).unwrap();
        let shape = Shape {
            obs_dim: od,
            act_dim: ad,
            pi_hidden: &cfg.pi_hidden,
            v_hidden: &cfg.v_hidden,
            activation,
            cost_head: cost,
        };
        let lay = Layout::new(|n| adam.slot(n), adam.len(), &shape).unwrap();

        // The samples: actions near the mean, behaviour log-likelihoods off by up to ±0.5 (so
        // ratios fall inside and outside [0.8, 1.2]), advantages of both signs.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let b = 40usize;
        let obs: Vec<f32> = (0..b * od).map(|_| rng.random_range(-2.0..2.0)).collect();
        let obs_t = Tensor::from_slice(&obs).view([b as i64, od as i64]);
        let mean: Vec<f32> = Vec::try_from(ac.mean(&obs_t).unwrap().flatten(0, -1)).unwrap();
        let mut rows = Vec::new();
        let act: Vec<f32> = mean
            .iter()
            .map(|m| m + rng.random_range(-0.8..0.8))
            .collect();
        let act_t = Tensor::from_slice(&act).view([b as i64, ad as i64]);
        let lp: Vec<f32> = Vec::try_from(ac.log_prob(&obs_t, &act_t).unwrap()).unwrap();
        for i in 0..b {
            rows.extend_from_slice(&obs[i * od..(i + 1) * od]);
            rows.extend_from_slice(&act[i * ad..(i + 1) * ad]);
            rows.extend([
                lp[i] + rng.random_range(-0.5..0.5),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
                rng.random_range(0.0..2.0),
            ]);
        }
        let index: Vec<i64> = vec![3, 17, 0, 39, 8, 8, 21, 30, 12, 5, 33, 26, 1, 14, 36, 19];
        let k = LossConsts {
            clip: 0.2,
            vf_coef: 0.5,
            ent_coef,
        };

        let mut ws = Workspace::default();
        let mut grad = vec![0f32; lay.total];
        let p = adam.params().unwrap().to_vec();
        let mb = Minibatch {
            rows: &rows,
            index: &index,
        };
        let got = ws.loss_and_grad(&p, &lay, mb, k, &mut grad);
        // The value half on a thread of its own: the same bits.
        let mut split = Workspace {
            split: true,
            ..Workspace::default()
        };
        let mut grad2 = vec![f32::NAN; lay.total];
        for _ in 0..2 {
            assert_eq!(split.loss_and_grad(&p, &lay, mb, k, &mut grad2), got);
        }
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&grad), bits(&grad2), "{activation:?}, cost {cost:?}");
        assert_eq!(bits(ws.log_ratios()), bits(split.log_ratios()));

        let width = (od + ad + 4) as i64;
        let table = Tensor::from_slice(&rows).view([b as i64, width]);
        let batch = table.index_select(0, &Tensor::from_slice(&index));
        let want = torch_loss(&ac, &batch, (od as i64, ad as i64), k).unwrap();
        let close = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                "{what}: rust {a}, libtorch {b}"
            );
        };
        close(got.policy, want.policy.double_value(&[]), "policy loss");
        close(got.value, want.value.double_value(&[]), "value loss");
        close(
            got.cost,
            want.cost.as_ref().map_or(0.0, |c| c.double_value(&[])),
            "cost loss",
        );
        let lr: Vec<f32> = Vec::try_from(&want.log_ratio).unwrap();
        for (a, b) in ws.log_ratios().iter().zip(&lr) {
            assert!((a - b).abs() < 1e-5, "log ratio {a} vs {b}");
        }
        let clipped = lr.iter().filter(|l| l.exp() > 1.2 || l.exp() < 0.8).count();
        assert!(
            clipped > 2 && clipped < index.len() - 2,
            "{clipped} ratios outside the clip"
        );

        let names: Vec<(String, Tensor)> = {
            let mut v: Vec<_> = ac.var_store().variables().into_iter().collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v
        };
        let tensors: Vec<Tensor> = names.iter().map(|(_, t)| t.shallow_clone()).collect();
        let grads = Tensor::run_backward(&[&want.total], &tensors, false, false);
        for ((name, _), g) in names.iter().zip(grads) {
            let r = adam.slot(name).unwrap();
            let ours = &grad[r.clone()];
            let theirs: Vec<f32> = if g.defined() {
                Vec::try_from(g.flatten(0, -1)).unwrap()
            } else {
                vec![0.0; r.len()]
            };
            let scale = theirs.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
            for (j, (a, b)) in ours.iter().zip(&theirs).enumerate() {
                assert!(
                    (a - b).abs() <= 2e-4 * scale,
                    "{name}[{j}]: rust {a}, libtorch {b} (largest {scale}; {activation:?}, cost {cost:?})"
                );
            }
        }
    }

    #[test]
    fn the_rust_loss_and_gradient_equal_libtorchs_autograd() {
        crate::torch_single_thread();
        check(Activation::Relu, None, 0.0);
        check(Activation::Relu, Some(true), 0.0);
        check(Activation::Tanh, Some(false), 0.01);
    }
}
