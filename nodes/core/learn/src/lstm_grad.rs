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
//! through time, on flat buffers laid out as the optimiser's.
//!
//! Arithmetic: every product-sum is a chain of fused multiply-adds (`f32::mul_add`, exact on
//! every machine: one rounding per step) in a fixed order, so the vectorised path (AVX2 + FMA,
//! detected at run time) and the portable one give the same bits, and a run is repeatable to
//! the bit. The order differs from libtorch's, so the two paths agree to rounding (the unit
//! test checks every gradient against libtorch's autograd), not bit for bit.
//!
//! Matrix products are all one kernel, [`axpy_rows`] (`out[i] += Σ_j g[i][j] · w[j]`): each
//! output row is accumulated over `j` in registers, 64 columns at a time. Products whose
//! natural form is a dot (`x · Wᵀ`) run on a transposed copy of the weights, made once per
//! step.

use std::ops::Range;

/// Where each variable of the `lstm` adversary (separate critic) lies in the flat buffer.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub(crate) hidden: usize,
    pub(crate) xi: usize,
    /// The mean head's range in units of ε (mean = scale · tanh).
    pub(crate) mean_scale: f32,
    pub(crate) lstm: Vec<LstmSlots>,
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

/// A linear layer `y = W x + b`, `W` of `out × inp` (row-major, as libtorch stores it).
#[derive(Debug, Clone)]
pub(crate) struct Dense {
    pub(crate) inp: usize,
    pub(crate) out: usize,
    pub(crate) w: Range<usize>,
    pub(crate) b: Range<usize>,
}

impl Layout {
    /// The layout from the optimiser's slots (`slot(name)` gives a variable's range), for an
    /// adversary of `layers` × `hidden` LSTM cells on `input` values with a `xi`-dimensional
    /// output. Every variable must exist with its size.
    pub(crate) fn new(
        slot: impl Fn(&str) -> Option<Range<usize>>,
        total: usize,
        input: usize,
        hidden: usize,
        layers: usize,
        xi: usize,
        mean_scale: f32,
    ) -> Result<Self, String> {
        let get = |name: &str, len: usize| -> Result<Range<usize>, String> {
            let r = slot(name).ok_or_else(|| format!("no variable {name}"))?;
            if r.len() != len {
                return Err(format!("{name} has {} values, expected {len}", r.len()));
            }
            Ok(r)
        };
        let dense = |prefix: &str, inp: usize, out: usize| -> Result<Dense, String> {
            Ok(Dense {
                inp,
                out,
                w: get(&format!("{prefix}.weight"), inp * out)?,
                b: get(&format!("{prefix}.bias"), out)?,
            })
        };
        let g = 4 * hidden;
        let mut lstm = Vec::with_capacity(layers);
        let mut critic = Vec::with_capacity(layers);
        for l in 0..layers {
            let inp = if l == 0 { input } else { hidden };
            let p = format!("adv.lstm.{l}");
            lstm.push(LstmSlots {
                inp,
                w_ih: get(&format!("{p}.w_ih"), g * inp)?,
                w_hh: get(&format!("{p}.w_hh"), g * hidden)?,
                b_ih: get(&format!("{p}.b_ih"), g)?,
                b_hh: get(&format!("{p}.b_hh"), g)?,
            });
            critic.push(dense(&format!("adv.v.{}", 2 * l), inp, hidden)?);
        }
        Ok(Layout {
            hidden,
            xi,
            mean_scale,
            lstm,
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

/// The loss's constants.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LossConsts {
    pub(crate) clip: f32,
    pub(crate) vf_coef: f32,
    pub(crate) ent_coef: f32,
}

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

fn sized(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.clear();
    v.resize(n, 0.0);
    v
}

/// `dst[c][r] = src[r][c]` for `src` of `rows × cols`, in 16 × 16 tiles (a row-by-row
/// transpose writes with a stride of `rows` and misses the cache on nearly every store).
#[inline(always)]
fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
    const T: usize = 16;
    dst.resize(rows * cols, 0.0);
    let d = &mut dst[..rows * cols];
    let src = &src[..rows * cols];
    for r0 in (0..rows).step_by(T) {
        let r1 = (r0 + T).min(rows);
        for c0 in (0..cols).step_by(T) {
            let c1 = (c0 + T).min(cols);
            for r in r0..r1 {
                let row = &src[r * cols + c0..r * cols + c1];
                for (c, v) in (c0..c1).zip(row) {
                    d[c * rows + r] = *v;
                }
            }
        }
    }
}

const BLOCK: usize = 64;
/// Rows and columns of the register tile of [`axpy_rows`].
const TILE_ROWS: usize = 4;
const TILE_COLS: usize = 16;

/// `out[i][:] = (accumulate ? out[i][:] : 0) + Σ_j g[i][j] · w[j][:]` for `g` of `r × m`, `w`
/// of `m × k`, `out` of `r × k`: per element a chain of fused multiply-adds over `j` in
/// order. Four rows × sixteen columns of `out` are accumulated in registers at a time (each
/// `w[j]` load serves four rows), so the multiply-adds, not the loads, set the pace; the
/// remaining rows and columns take the same chains one row at a time, so the tiling does not
/// change a bit.
pub(crate) fn axpy_rows(
    g: &[f32],
    w: &[f32],
    out: &mut [f32],
    dims: (usize, usize, usize),
    accumulate: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if fma_available() {
        #[allow(unsafe_code)]
        // SAFETY: the only precondition of a `#[target_feature(enable = "avx2,fma")]` function
        // is that the CPU supports both, which was detected just above.
        unsafe {
            axpy_rows_fma(g, w, out, dims, accumulate);
        }
        return;
    }
    axpy_rows_portable(g, w, out, dims, accumulate);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn axpy_rows_fma(
    g: &[f32],
    w: &[f32],
    out: &mut [f32],
    dims: (usize, usize, usize),
    accumulate: bool,
) {
    axpy_rows_portable(g, w, out, dims, accumulate);
}

#[inline(always)]
fn axpy_rows_portable(
    g: &[f32],
    w: &[f32],
    out: &mut [f32],
    (r, m, k): (usize, usize, usize),
    accumulate: bool,
) {
    let (g, w, out) = (&g[..r * m], &w[..m * k], &mut out[..r * k]);
    let full_rows = r - r % TILE_ROWS;
    let full_cols = k - k % TILE_COLS;
    for i0 in (0..full_rows).step_by(TILE_ROWS) {
        for c0 in (0..full_cols).step_by(TILE_COLS) {
            let mut acc = [[0f32; TILE_COLS]; TILE_ROWS];
            if accumulate {
                for (ii, a) in acc.iter_mut().enumerate() {
                    let o = (i0 + ii) * k + c0;
                    a.copy_from_slice(&out[o..o + TILE_COLS]);
                }
            }
            let rows: [&[f32]; TILE_ROWS] =
                std::array::from_fn(|ii| &g[(i0 + ii) * m..(i0 + ii + 1) * m]);
            let it = w
                .chunks_exact(k)
                .zip(rows[0])
                .zip(rows[1])
                .zip(rows[2])
                .zip(rows[3]);
            for ((((wj, &g0), &g1), &g2), &g3) in it {
                let Ok(wj) = <&[f32; TILE_COLS]>::try_from(&wj[c0..c0 + TILE_COLS]) else {
                    continue;
                };
                for (ii, gv) in [g0, g1, g2, g3].into_iter().enumerate() {
                    for (x, &y) in acc[ii].iter_mut().zip(wj) {
                        *x = gv.mul_add(y, *x);
                    }
                }
            }
            for (ii, a) in acc.iter().enumerate() {
                let o = (i0 + ii) * k + c0;
                out[o..o + TILE_COLS].copy_from_slice(a);
            }
        }
        if full_cols < k {
            for i in i0..i0 + TILE_ROWS {
                axpy_row(
                    &g[i * m..(i + 1) * m],
                    w,
                    &mut out[i * k..(i + 1) * k],
                    k,
                    full_cols,
                    accumulate,
                );
            }
        }
    }
    for i in full_rows..r {
        axpy_row(
            &g[i * m..(i + 1) * m],
            w,
            &mut out[i * k..(i + 1) * k],
            k,
            0,
            accumulate,
        );
    }
}

/// One row of [`axpy_rows`] from column `from` on: `oi[c] (+)= Σ_j gi[j] · w[j][c]`.
#[inline(always)]
fn axpy_row(gi: &[f32], w: &[f32], oi: &mut [f32], k: usize, from: usize, accumulate: bool) {
    let mut c0 = from;
    while c0 < k {
        let width = (k - c0).min(BLOCK);
        let mut acc = [0f32; BLOCK];
        if accumulate {
            acc[..width].copy_from_slice(&oi[c0..c0 + width]);
        }
        if width == BLOCK {
            for (&gij, wj) in gi.iter().zip(w.chunks_exact(k)) {
                for (a, &x) in acc.iter_mut().zip(&wj[c0..c0 + BLOCK]) {
                    *a = gij.mul_add(x, *a);
                }
            }
        } else {
            for (&gij, wj) in gi.iter().zip(w.chunks_exact(k)) {
                for (a, &x) in acc[..width].iter_mut().zip(&wj[c0..c0 + width]) {
                    *a = gij.mul_add(x, *a);
                }
            }
        }
        oi[c0..c0 + width].copy_from_slice(&acc[..width]);
        c0 += width;
    }
}

/// `out += gᵀ · x` for `g` of `n × r` and `x` of `n × k` (a weight gradient over `n`
/// samples): through the transpose of whichever side keeps the kernel's rows long.
#[inline(always)]
fn outer_acc(
    g: &[f32],
    x: &[f32],
    out: &mut [f32],
    (n, r, k): (usize, usize, usize),
    t1: &mut Vec<f32>,
    t2: &mut Vec<f32>,
) {
    if k >= BLOCK || k >= r {
        transpose(g, n, r, t1);
        axpy_rows(t1, x, out, (r, n, k), true);
    } else {
        // (xᵀ · g) is k × r with long rows; its transpose adds into `out`.
        transpose(x, n, k, t1);
        let tmp = sized(t2, k * r);
        axpy_rows(t1, g, tmp, (k, n, r), false);
        for (c, row) in tmp.chunks_exact(r).enumerate() {
            for (j, v) in row.iter().enumerate() {
                out[j * k + c] += v;
            }
        }
    }
}

/// e^x in f32 without a library call, so the activation loops vectorise: Cody–Waite range
/// reduction by ln 2, a degree-6 polynomial (Cephes' `expf` coefficients) and the exponent put
/// in by its bits. Relative error ≤ 2 ulp on [−87, 88]; inputs are clamped to that range (so
/// e^x saturates at ≈ 1.6e38 and ≈ 1.6e-38 instead of overflowing); NaN stays NaN.
#[inline(always)]
pub(crate) fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 · 2²³: adding and subtracting it rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = (p * (r * r) + r) + 1.0;
    // n is an integer in [−126, 127] here (NaN gives 0: its bits are kept by the product).
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    y * scale
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

#[inline(always)]
fn tanh_f32(x: f32) -> f32 {
    1.0 - 2.0 / (exp_f32(2.0 * x) + 1.0)
}

/// `out[i][:] = x[i] · Wᵀ + b` for `n` rows of a dense layer (`wt` is `Wᵀ`, `inp × out`).
#[inline(always)]
fn dense_forward(x: &[f32], wt: &[f32], b: &[f32], n: usize, d: &Dense, out: &mut [f32]) {
    for o in out[..n * d.out].chunks_exact_mut(d.out) {
        o.copy_from_slice(b);
    }
    axpy_rows(x, wt, out, (n, d.inp, d.out), true);
}

/// `out[c] += Σ_r x[r][c]` (rows in order).
#[inline(always)]
fn column_sums(x: &[f32], rows: usize, cols: usize, out: &mut [f32]) {
    for row in x[..rows * cols].chunks_exact(cols) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// A linear layer's backward pass over `n` samples, from `dy` (`n × out`) and the layer's
/// inputs `x` (`n × inp`): `grad[w] += dyᵀ · x`, `grad[b] += Σ dy` for each bias in `biases`,
/// and, when `dx` is given, `dx = dy · W` (`W` read from `p[w]`).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands, each a distinct buffer"
)]
fn linear_backward(
    dy: &[f32],
    x: &[f32],
    p: &[f32],
    (w, biases): (&Range<usize>, &[&Range<usize>]),
    (n, out, inp): (usize, usize, usize),
    grad: &mut [f32],
    dx: Option<&mut Vec<f32>>,
    (t1, t2): (&mut Vec<f32>, &mut Vec<f32>),
) {
    outer_acc(dy, x, &mut grad[w.clone()], (n, out, inp), t1, t2);
    for b in biases {
        column_sums(dy, n, out, &mut grad[(*b).clone()]);
    }
    if let Some(dx) = dx {
        let dx = sized(dx, n * inp);
        axpy_rows(dy, &p[w.clone()], dx, (n, out, inp), false);
    }
}

/// True when the AVX2 + FMA build of the kernels can run here.
#[inline]
fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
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
        self.crit.resize_with(lay.critic.len(), Vec::new);
        for (l, d) in lay.critic.iter().enumerate() {
            transpose(&p[d.w.clone()], d.out, d.inp, &mut self.wt);
            let (done, rest) = self.crit.split_at_mut(l);
            let x: &[f32] = if l == 0 { input } else { &done[l - 1] };
            let y = sized(&mut rest[0], n * d.out);
            dense_forward(x, &self.wt, &p[d.b.clone()], n, d, y);
            y.iter_mut().for_each(|v| *v = tanh_f32(*v));
        }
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
                    axpy_rows(
                        prev_h,
                        &self.wt2,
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
        let d = &lay.mean;
        transpose(&p[d.w.clone()], d.out, d.inp, &mut self.wt);
        let top: &[f32] = self.outs.last().map_or(&mb.input, Vec::as_slice);
        let mean = sized(&mut self.mean, n * d.out);
        dense_forward(top, &self.wt, &p[d.b.clone()], n, d, mean);
        // `self.mean` keeps tanh (the backward pass needs it); the scale is applied where the
        // mean is used.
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
        for (l, d) in lay.critic.iter().enumerate().rev() {
            // Through tanh: dz = da · (1 − a²).
            let a = &self.crit[l];
            let d_z = sized(&mut self.d_z, n * d.out);
            for ((z, da), y) in d_z.iter_mut().zip(&self.d_a).zip(a) {
                *z = da * (1.0 - y * y);
            }
            let x: &[f32] = if l == 0 { input } else { &self.crit[l - 1] };
            linear_backward(
                &self.d_z,
                x,
                p,
                (&d.w, &[&d.b]),
                (n, d.out, d.inp),
                grad,
                (l > 0).then_some(&mut self.d_a),
                (&mut self.d_z_t, &mut self.wt),
            );
        }
    }

    /// Backpropagation through time, top layer first, from `self.d_top`.
    #[inline(always)]
    fn lstm_backward(&mut self, p: &[f32], lay: &Layout, mb: &Minibatch, grad: &mut [f32]) {
        let (s, b, h) = (mb.s, mb.b, lay.hidden);
        let (n, g4) = (s * b, 4 * h);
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
                axpy_rows(&d_gates[rows], w_hh, d_rec_h, (b, g4, h), false);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_two_ulp_of_the_exact_value() {
        let mut worst = 0f64;
        let mut x = -87.0f32;
        while x <= 88.0 {
            let got = f64::from(exp_f32(x));
            let want = f64::from(x).exp();
            worst = worst.max((got - want).abs() / want);
            x += 0.001_37;
        }
        assert!(worst <= 2.5e-7, "worst relative error {worst:e}");
        assert!(exp_f32(f32::NAN).is_nan());
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(1e4).is_finite() && exp_f32(-1e4) > 0.0);
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-7 && (tanh_f32(0.5) - 0.5f32.tanh()).abs() < 1e-7);
    }

    #[test]
    fn the_vector_and_portable_paths_give_the_same_bits() {
        let (r, m, k) = (5, 37, 131);
        let g: Vec<f32> = (0..r * m)
            .map(|i| ((i * 17 % 29) as f32 - 14.0) * 0.013)
            .collect();
        let w: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 31) as f32 - 15.0) * 0.021)
            .collect();
        let mut a = vec![0.25f32; r * k];
        let mut b = a.clone();
        axpy_rows_portable(&g, &w, &mut a, (r, m, k), true);
        axpy_rows(&g, &w, &mut b, (r, m, k), true);
        #[cfg(target_arch = "x86_64")]
        if fma_available() {
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b));
            let e: Vec<f32> = (0..1000).map(|i| (i as f32 - 500.0) * 0.17).collect();
            #[target_feature(enable = "avx2,fma")]
            fn vexp(x: &[f32]) -> Vec<f32> {
                x.iter().map(|v| exp_f32(*v)).collect()
            }
            #[allow(unsafe_code)]
            // SAFETY: as above.
            let ve = unsafe { vexp(&e) };
            let pe: Vec<f32> = e.iter().map(|v| exp_f32(*v)).collect();
            assert_eq!(bits(&ve), bits(&pe));
        }
        // Against a plain f64 evaluation.
        for i in 0..r {
            for c in 0..k {
                let want: f64 = 0.25
                    + (0..m)
                        .map(|j| f64::from(g[i * m + j]) * f64::from(w[j * k + c]))
                        .sum::<f64>();
                assert!((f64::from(a[i * k + c]) - want).abs() < 1e-4, "{i} {c}");
            }
        }
    }
}
