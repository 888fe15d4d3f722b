//! The `lstm` adversary's PPO minibatch loss and its gradient, written out in Rust (f32).
//!
//! Table 2's adversary takes N_adv × epochs × decisions / 64 truncated-BPTT gradient steps per
//! update (640 at L = 1 on a 2 048-step rollout), each over a minibatch of about four chunks of
//! 16 decisions. At that size libtorch's fused LSTM and its autograd spend most of their time
//! in per-operation overhead (≈ 6 ms a step, ≈ 10 GFLOP/s of a core that does several times
//! that), and the adversary's update was RADAR's critical path. This module computes the same
//! loss as the libtorch path of `AdversaryLearner::update` — the masked clipped surrogate of
//! the Gaussian head on the LSTM's top hidden state, the separate critic's masked squared
//! error, the entropy bonus of the state-independent log-std — and its gradient with respect
//! to every variable, in one forward pass that keeps the activations and one backward pass
//! through time, on flat buffers laid out as the optimiser's. The per-step `mlp` adversary
//! (RSRL's: 640 gradient steps per update, one decision per step) takes the same loss with its
//! tanh layers in place of the LSTM.
//!
//! Arithmetic: the products are [`crate::kernels`]' fused multiply-add chains in a fixed order,
//! so the vectorised and portable paths give the same bits and a run is repeatable to the bit.
//! The order differs from libtorch's, so the two paths agree to rounding (the unit test checks
//! every gradient against libtorch's autograd), not bit for bit.

use std::ops::Range;

use radar_policy_runtime::Activation;

use crate::kernels::{
    Dense, Packed, Scratch, Slots, axpy_rows, axpy_rows_packed, dense_forward, exp_f32,
    fma_available, linear_backward, sigmoid, sized, tanh_f32, tower_backward, tower_forward,
    transpose,
};

/// Where each variable of the learned adversary (separate critic) lies in the flat buffer.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub(crate) hidden: usize,
    pub(crate) xi: usize,
    /// The mean head's range in units of ε (mean = scale · tanh).
    pub(crate) mean_scale: f32,
    /// The `lstm` adversary's layers (empty for the `mlp` one).
    pub(crate) lstm: Vec<LstmSlots>,
    /// The `mlp` adversary's tanh layers (empty for the `lstm` one).
    pub(crate) tower: Vec<Dense>,
    pub(crate) mean: Dense,
    pub(crate) log_std: Range<usize>,
    /// The critic's tanh layers, then its linear output.
    pub(crate) critic: Vec<Dense>,
    pub(crate) v_out: Dense,
    pub(crate) total: usize,
}

#[derive(Debug, Clone)]
pub(crate) struct LstmSlots {
    pub(crate) inp: usize,
    pub(crate) w_ih: Range<usize>,
    pub(crate) w_hh: Range<usize>,
    pub(crate) b_ih: Range<usize>,
    pub(crate) b_hh: Range<usize>,
}

impl Layout {
    /// The layout from the optimiser's slots (`slot(name)` gives a variable's range), for an
    /// adversary of `layers` × `hidden` LSTM cells (`recurrent`) or tanh units on `input`
    /// values with a `xi`-dimensional output. Every variable must exist with its size.
    #[allow(
        clippy::too_many_arguments,
        reason = "the network's sizes, each a distinct number"
    )]
    pub(crate) fn new(
        slot: impl Fn(&str) -> Option<Range<usize>>,
        total: usize,
        recurrent: bool,
        input: usize,
        hidden: usize,
        layers: usize,
        xi: usize,
        mean_scale: f32,
    ) -> Result<Self, String> {
        let slots = Slots(slot);
        let get = |name: &str, len: usize| slots.get(name, len);
        let dense = |prefix: &str, inp: usize, out: usize| slots.dense(prefix, inp, out);
        let g = 4 * hidden;
        let mut lstm = Vec::with_capacity(layers);
        let mut tower = Vec::with_capacity(layers);
        let mut critic = Vec::with_capacity(layers);
        for l in 0..layers {
            let inp = if l == 0 { input } else { hidden };
            if recurrent {
                let p = format!("adv.lstm.{l}");
                lstm.push(LstmSlots {
                    inp,
                    w_ih: get(&format!("{p}.w_ih"), g * inp)?,
                    w_hh: get(&format!("{p}.w_hh"), g * hidden)?,
                    b_ih: get(&format!("{p}.b_ih"), g)?,
                    b_hh: get(&format!("{p}.b_hh"), g)?,
                });
            } else {
                tower.push(dense(&format!("adv.pi.{}", 2 * l), inp, hidden)?);
            }
            critic.push(dense(&format!("adv.v.{}", 2 * l), inp, hidden)?);
        }
        Ok(Layout {
            hidden,
            xi,
            mean_scale,
            lstm,
            tower,
            mean: dense("adv.pi.mean", hidden, xi)?,
            log_std: get("adv.pi.log_std", xi)?,
            critic,
            v_out: dense("adv.v.out", hidden, 1)?,
            total,
        })
    }
}

/// One minibatch of whole chunks, time-major: sample `n = t · b + j` is step `t` of chunk `j`.
#[derive(Debug, Clone, Default)]
pub(crate) struct Minibatch {
    /// Steps (the longest chunk) and chunks.
    pub(crate) s: usize,
    pub(crate) b: usize,
    /// Normalised inputs `[s, b, input]`.
    pub(crate) input: Vec<f32>,
    /// Samples in units of ε `[s, b, xi]`.
    pub(crate) u: Vec<f32>,
    /// Behaviour log-likelihoods, mask (1 on real decisions), advantages and critic targets,
    /// `[s, b]` each.
    pub(crate) logp: Vec<f32>,
    pub(crate) mask: Vec<f32>,
    pub(crate) adv: Vec<f32>,
    pub(crate) ret: Vec<f32>,
    /// Initial hidden and cell states `[layers, b, hidden]`.
    pub(crate) h0: Vec<f32>,
    pub(crate) c0: Vec<f32>,
}

pub(crate) use crate::kernels::LossConsts;

/// The loss terms of one minibatch (what the libtorch path reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Losses {
    pub(crate) policy: f64,
    pub(crate) value: f64,
    /// Masked mean of (ratio − 1) − log ratio.
    pub(crate) approx_kl: f64,
}

/// Buffers reused from step to step (sized on first use).
#[derive(Debug, Default)]
pub(crate) struct Workspace {
    /// Per LSTM layer: gate activations `[n, 4h]` (i, f, g, o after their non-linearities),
    /// cell states and their tanh `[n, h]`, hidden outputs `[n, h]`.
    acts: Vec<Vec<f32>>,
    cells: Vec<Vec<f32>>,
    tanh_c: Vec<Vec<f32>>,
    outs: Vec<Vec<f32>>,
    /// Critic activations per tanh layer `[n, h]`.
    crit: Vec<Vec<f32>>,
    value: Vec<f32>,
    mean: Vec<f32>,
    /// Transposed weights.
    wt: Vec<f32>,
    wt2: Vec<f32>,
    /// Transposition buffers of the towers' backward passes.
    scratch: Scratch,
    /// The recurrent weights packed for the per-step products (forward: `W_hhᵀ`, backward:
    /// `W_hh`).
    rec: Packed,
    /// Backward scratch.
    d_top: Vec<f32>,
    d_gates: Vec<f32>,
    d_gates_t: Vec<f32>,
    d_below: Vec<f32>,
    d_rec_h: Vec<f32>,
    d_rec_c: Vec<f32>,
    prev_h: Vec<f32>,
    d_a: Vec<f32>,
    d_z: Vec<f32>,
    d_z_t: Vec<f32>,
    d_pre: Vec<f32>,
}

impl Workspace {
    /// The critic's values `[n]` of `n` normalised inputs.
    pub(crate) fn values(&mut self, p: &[f32], lay: &Layout, input: &[f32], n: usize) -> &[f32] {
        #[cfg(target_arch = "x86_64")]
        if fma_available() {
            #[allow(unsafe_code)]
            // SAFETY: the only precondition of a `#[target_feature(enable = "avx2,fma")]`
            // function is that the CPU supports both, which was detected just above.
            unsafe {
                self.critic_forward_fma(p, lay, input, n);
            }
            return &self.value;
        }
        self.critic_forward(p, lay, input, n);
        &self.value
    }

    /// The loss of minibatch `mb` and its gradient, written to `grad` (the optimiser's layout,
    /// `lay.total` values; overwritten).
    pub(crate) fn loss_and_grad(
        &mut self,
        p: &[f32],
        lay: &Layout,
        mb: &Minibatch,
        k: LossConsts,
        grad: &mut [f32],
    ) -> Losses {
        #[cfg(target_arch = "x86_64")]
        if fma_available() {
            #[allow(unsafe_code)]
            // SAFETY: as in `values`: AVX2 and FMA were detected just above.
            return unsafe { self.loss_and_grad_fma(p, lay, mb, k, grad) };
        }
        self.loss_and_grad_portable(p, lay, mb, k, grad)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn critic_forward_fma(&mut self, p: &[f32], lay: &Layout, input: &[f32], n: usize) {
        self.critic_forward(p, lay, input, n);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn loss_and_grad_fma(
        &mut self,
        p: &[f32],
        lay: &Layout,
        mb: &Minibatch,
        k: LossConsts,
        grad: &mut [f32],
    ) -> Losses {
        self.loss_and_grad_portable(p, lay, mb, k, grad)
    }

    #[inline(always)]
    fn critic_forward(&mut self, p: &[f32], lay: &Layout, input: &[f32], n: usize) {
        tower_forward(
            &mut self.crit,
            &lay.critic,
            Activation::Tanh,
            p,
            input,
            n,
            &mut self.wt,
        );
        let d = &lay.v_out;
        let top: &[f32] = self.crit.last().map_or(input, Vec::as_slice);
        let v = sized(&mut self.value, n);
        dense_forward(top, &p[d.w.clone()], &p[d.b.clone()], n, d, v);
    }

    /// The LSTM over the minibatch's sequences (activations kept for the backward pass), then
    /// the mean head: `self.mean` is `[n, xi]` in units of ε.
    #[inline(always)]
    fn policy_forward(&mut self, p: &[f32], lay: &Layout, mb: &Minibatch) {
        let (s, b, h) = (mb.s, mb.b, lay.hidden);
        let n = s * b;
        if !lay.tower.is_empty() {
            // The `mlp` adversary: a tanh layer per sample, no memory.
            tower_forward(
                &mut self.outs,
                &lay.tower,
                Activation::Tanh,
                p,
                &mb.input,
                n,
                &mut self.wt,
            );
            self.mean_head(p, lay, mb, n);
            return;
        }
        let nl = lay.lstm.len();
        self.acts.resize_with(nl, Vec::new);
        self.cells.resize_with(nl, Vec::new);
        self.tanh_c.resize_with(nl, Vec::new);
        self.outs.resize_with(nl, Vec::new);
        for (l, sl) in lay.lstm.iter().enumerate() {
            let g4 = 4 * h;
            // Input projection of every step at once, both biases in.
            let bias: Vec<f32> = p[sl.b_ih.clone()]
                .iter()
                .zip(&p[sl.b_hh.clone()])
                .map(|(a, b)| a + b)
                .collect();
            transpose(&p[sl.w_ih.clone()], g4, sl.inp, &mut self.wt);
            transpose(&p[sl.w_hh.clone()], g4, h, &mut self.wt2);
            self.rec.pack(&self.wt2, h, g4);
            let (below, here) = self.outs.split_at_mut(l);
            let x: &[f32] = if l == 0 { &mb.input } else { &below[l - 1] };
            let acts = sized(&mut self.acts[l], n * g4);
            for a in acts.chunks_exact_mut(g4) {
                a.copy_from_slice(&bias);
            }
            axpy_rows(x, &self.wt, acts, (n, sl.inp, g4), true);
            let cells = sized(&mut self.cells[l], n * h);
            let tanh_c = sized(&mut self.tanh_c[l], n * h);
            let out = sized(&mut here[0], n * h);
            let h0 = &mb.h0[l * b * h..(l + 1) * b * h];
            let c0 = &mb.c0[l * b * h..(l + 1) * b * h];
            for t in 0..s {
                let rows = t * b * h..(t + 1) * b * h;
                // Recurrent term, from the previous step's outputs.
                {
                    let (done, _) = out.split_at(rows.start);
                    let prev_h: &[f32] = if t == 0 {
                        h0
                    } else {
                        &done[rows.start - b * h..]
                    };
                    axpy_rows_packed(
                        prev_h,
                        &self.wt2,
                        &self.rec,
                        &mut acts[t * b * g4..(t + 1) * b * g4],
                        (b, h, g4),
                        true,
                    );
                }
                let (cells_done, cells_now) = cells.split_at_mut(rows.start);
                let c_prev: &[f32] = if t == 0 {
                    c0
                } else {
                    &cells_done[rows.start - b * h..]
                };
                for j in 0..b {
                    let a = &mut acts[(t * b + j) * g4..(t * b + j + 1) * g4];
                    let (ifg, o) = a.split_at_mut(3 * h);
                    let (i_f, g) = ifg.split_at_mut(2 * h);
                    let (i, f) = i_f.split_at_mut(h);
                    i.iter_mut().for_each(|v| *v = sigmoid(*v));
                    f.iter_mut().for_each(|v| *v = sigmoid(*v));
                    g.iter_mut().for_each(|v| *v = tanh_f32(*v));
                    o.iter_mut().for_each(|v| *v = sigmoid(*v));
                    let q = j * h..(j + 1) * h;
                    let it = cells_now[q.clone()]
                        .iter_mut()
                        .zip(&mut tanh_c[rows.start + q.start..rows.start + q.end])
                        .zip(&mut out[rows.start + q.start..rows.start + q.end])
                        .zip(&c_prev[q])
                        .zip(i.iter().zip(f.iter()).zip(g.iter().zip(o.iter())));
                    for ((((c, tc), hv), cp), ((iv, fv), (gv, ov))) in it {
                        *c = fv * cp + iv * gv;
                        *tc = tanh_f32(*c);
                        *hv = ov * *tc;
                    }
                }
            }
        }
        self.mean_head(p, lay, mb, n);
    }

    /// The mean head on the top layer's outputs: `self.mean` is `[n, xi]`, tanh in units of
    /// ε (the backward pass needs the tanh; the scale is applied where the mean is used).
    #[inline(always)]
    fn mean_head(&mut self, p: &[f32], lay: &Layout, mb: &Minibatch, n: usize) {
        let d = &lay.mean;
        transpose(&p[d.w.clone()], d.out, d.inp, &mut self.wt);
        let top: &[f32] = self.outs.last().map_or(&mb.input, Vec::as_slice);
        let mean = sized(&mut self.mean, n * d.out);
        dense_forward(top, &self.wt, &p[d.b.clone()], n, d, mean);
        mean.iter_mut().for_each(|v| *v = tanh_f32(*v));
    }

    #[inline(always)]
    fn loss_and_grad_portable(
        &mut self,
        p: &[f32],
        lay: &Layout,
        mb: &Minibatch,
        k: LossConsts,
        grad: &mut [f32],
    ) -> Losses {
        let (s, b, h, xd) = (mb.s, mb.b, lay.hidden, lay.xi);
        let n = s * b;
        grad[..lay.total].fill(0.0);
        self.policy_forward(p, lay, mb);
        self.critic_forward(p, lay, &mb.input, n);

        // Loss terms and their gradients with respect to the mean, the log-std and the value.
        let msum: f32 = mb.mask.iter().sum();
        let log_std = &p[lay.log_std.clone()];
        let sd: Vec<f32> = log_std.iter().map(|l| exp_f32(*l)).collect();
        let log_norm = (0.5 * (2.0 * std::f64::consts::PI).ln()) as f32;
        let (mut pl, mut vl, mut kl) = (0f32, 0f32, 0f32);
        let d_pre = sized(&mut self.d_pre, n * xd);
        let mut d_log_std = vec![0f32; xd];
        let mut d_value = vec![0f32; n];
        for i in 0..n {
            let mask = mb.mask[i];
            let mut lp = 0f32;
            for x in 0..xd {
                let z = (mb.u[i * xd + x] - lay.mean_scale * self.mean[i * xd + x]) / sd[x];
                lp += z * z * -0.5 - log_std[x] - log_norm;
            }
            let log_ratio = (lp - mb.logp[i]) * mask;
            let ratio = exp_f32(log_ratio);
            let a = mb.adv[i];
            let s1 = ratio * a;
            let s2 = ratio.clamp(1.0 - k.clip, 1.0 + k.clip) * a;
            pl += s1.min(s2) * mask;
            kl += ((ratio - 1.0) - log_ratio) * mask;
            let dv = self.value[i] - mb.ret[i];
            vl += dv * dv * mask;
            d_value[i] = k.vf_coef * 2.0 * dv * mask / msum;
            // d(−mean of min)/d ratio: the unclipped branch when it is the smaller (ties
            // included: there the clipped branch equals it and passes the gradient too).
            let d_ratio = if s1 <= s2 { -a * mask / msum } else { 0.0 };
            let d_lp = d_ratio * ratio * mask;
            for x in 0..xd {
                let th = self.mean[i * xd + x];
                let z = (mb.u[i * xd + x] - lay.mean_scale * th) / sd[x];
                d_pre[i * xd + x] = d_lp * (z / sd[x]) * lay.mean_scale * (1.0 - th * th);
                d_log_std[x] += d_lp * (z * z - 1.0);
            }
        }
        for (g, d) in grad[lay.log_std.clone()].iter_mut().zip(&d_log_std) {
            *g = *d - k.ent_coef;
        }

        // Mean head: dW = d_preᵀ · top, db = Σ d_pre, d_top = d_pre · W.
        let d = &lay.mean;
        let top: &[f32] = self.outs.last().map_or(&mb.input, Vec::as_slice);
        linear_backward(
            d_pre,
            top,
            p,
            (&d.w, &[&d.b]),
            (n, xd, h),
            grad,
            Some(&mut self.d_top),
            (&mut self.d_z_t, &mut self.wt),
        );

        self.critic_backward(p, lay, &mb.input, n, &d_value, grad);
        self.lstm_backward(p, lay, mb, grad);

        Losses {
            policy: f64::from(-pl / msum),
            value: f64::from(vl / msum),
            approx_kl: f64::from(kl / msum),
        }
    }

    #[inline(always)]
    fn critic_backward(
        &mut self,
        p: &[f32],
        lay: &Layout,
        input: &[f32],
        n: usize,
        d_value: &[f32],
        grad: &mut [f32],
    ) {
        let d = &lay.v_out;
        let top: &[f32] = self.crit.last().map_or(input, Vec::as_slice);
        linear_backward(
            d_value,
            top,
            p,
            (&d.w, &[&d.b]),
            (n, 1, d.inp),
            grad,
            Some(&mut self.d_a),
            (&mut self.d_z_t, &mut self.wt),
        );
        tower_backward(
            &self.crit,
            &lay.critic,
            Activation::Tanh,
            p,
            input,
            n,
            grad,
            &mut self.d_a,
            &mut self.d_z,
            &mut self.scratch,
        );
    }

    /// Backpropagation through time, top layer first, from `self.d_top`.
    #[inline(always)]
    fn lstm_backward(&mut self, p: &[f32], lay: &Layout, mb: &Minibatch, grad: &mut [f32]) {
        let (s, b, h) = (mb.s, mb.b, lay.hidden);
        let (n, g4) = (s * b, 4 * h);
        if !lay.tower.is_empty() {
            // The `mlp` adversary's tanh layers, top first, from `self.d_top`.
            tower_backward(
                &self.outs,
                &lay.tower,
                Activation::Tanh,
                p,
                &mb.input,
                n,
                grad,
                &mut self.d_top,
                &mut self.d_z,
                &mut self.scratch,
            );
            return;
        }
        // `d_below` carries d(output of layer l) into layer l's pass.
        std::mem::swap(&mut self.d_below, &mut self.d_top);
        for (l, sl) in lay.lstm.iter().enumerate().rev() {
            let acts = &self.acts[l];
            let cells = &self.cells[l];
            let tanh_c = &self.tanh_c[l];
            let c0 = &mb.c0[l * b * h..(l + 1) * b * h];
            let h0 = &mb.h0[l * b * h..(l + 1) * b * h];
            let d_gates = sized(&mut self.d_gates, n * g4);
            let d_rec_h = sized(&mut self.d_rec_h, b * h);
            let d_rec_c = sized(&mut self.d_rec_c, b * h);
            let w_hh = &p[sl.w_hh.clone()];
            self.rec.pack(w_hh, g4, h);
            for t in (0..s).rev() {
                for j in 0..b {
                    let i = t * b + j;
                    let a = &acts[i * g4..(i + 1) * g4];
                    let (ig, fg, gg, og) = (&a[..h], &a[h..2 * h], &a[2 * h..3 * h], &a[3 * h..]);
                    let dg = &mut d_gates[i * g4..(i + 1) * g4];
                    let (d_ifg, d_o) = dg.split_at_mut(3 * h);
                    let (d_if, d_g) = d_ifg.split_at_mut(2 * h);
                    let (d_i, d_f) = d_if.split_at_mut(h);
                    let c_prev: &[f32] = if t == 0 {
                        &c0[j * h..(j + 1) * h]
                    } else {
                        &cells[(i - b) * h..(i - b + 1) * h]
                    };
                    let q = j * h..(j + 1) * h;
                    let it = self.d_below[i * h..(i + 1) * h]
                        .iter()
                        .zip(&d_rec_h[q.clone()])
                        .zip(d_rec_c[q].iter_mut())
                        .zip(&tanh_c[i * h..(i + 1) * h])
                        .zip(c_prev)
                        .zip(ig.iter().zip(fg).zip(gg.iter().zip(og)))
                        .zip(
                            d_i.iter_mut()
                                .zip(d_f.iter_mut())
                                .zip(d_g.iter_mut().zip(d_o.iter_mut())),
                        );
                    for ((((((dh_out, dh_rec), dc_rec), tc), cp), ((iv, fv), (gv, ov))), dst) in it
                    {
                        let ((di, df), (dgg, dof)) = dst;
                        let dh = dh_out + dh_rec;
                        let dc = *dc_rec + dh * ov * (1.0 - tc * tc);
                        *di = dc * gv * iv * (1.0 - iv);
                        *df = dc * cp * fv * (1.0 - fv);
                        *dgg = dc * iv * (1.0 - gv * gv);
                        *dof = dh * tc * ov * (1.0 - ov);
                        *dc_rec = dc * fv;
                    }
                }
                // d h_{t−1} = d gates_t · W_hh.
                let rows = t * b * g4..(t + 1) * b * g4;
                axpy_rows_packed(&d_gates[rows], w_hh, &self.rec, d_rec_h, (b, g4, h), false);
            }
            // Weight gradients over every step at once: the input weights with both biases
            // (and d(layer below's output)), the recurrent weights from the previous outputs.
            let x: &[f32] = if l == 0 { &mb.input } else { &self.outs[l - 1] };
            linear_backward(
                d_gates,
                x,
                p,
                (&sl.w_ih, &[&sl.b_ih, &sl.b_hh]),
                (n, g4, sl.inp),
                grad,
                (l > 0).then_some(&mut self.d_below),
                (&mut self.d_gates_t, &mut self.wt),
            );
            let prev_h = sized(&mut self.prev_h, n * h);
            prev_h[..b * h].copy_from_slice(h0);
            prev_h[b * h..].copy_from_slice(&self.outs[l][..(n - b) * h]);
            linear_backward(
                d_gates,
                prev_h,
                p,
                (&sl.w_hh, &[]),
                (n, g4, h),
                grad,
                None,
                (&mut self.d_gates_t, &mut self.wt),
            );
        }
    }
}
