//! The dense kernels of the Rust gradient paths ([`crate::lstm_grad`], [`crate::mlp_grad`]), in
//! f32.
//!
//! Arithmetic: every product-sum is a chain of fused multiply-adds (one rounding per step, exact
//! on every machine) in a fixed order, so the vectorised path (AVX2 + FMA, detected at run
//! time) and the portable one give the same bits, and a run repeats to the bit.
//!
//! Matrix products are all one kernel, [`axpy_rows`] (`out[i] += Σ_j g[i][j] · w[j]`): each
//! output element is one chain over `j` in order, however the work is tiled. Products whose
//! natural form is a dot (`x · Wᵀ`) run on a transposed copy of the weights.

use std::ops::Range;

use radar_policy_runtime::Activation;

/// A linear layer `y = W x + b`, `W` of `out × inp` (row-major, as libtorch stores it).
#[derive(Debug, Clone)]
pub(crate) struct Dense {
    pub(crate) inp: usize,
    pub(crate) out: usize,
    pub(crate) w: Range<usize>,
    pub(crate) b: Range<usize>,
}

/// The optimiser's slots (`slot(name)`: where a variable lies in the flat buffer), read with
/// the sizes the gradient code expects: every variable must exist with its size.
pub(crate) struct Slots<F: Fn(&str) -> Option<Range<usize>>>(pub(crate) F);

impl<F: Fn(&str) -> Option<Range<usize>>> Slots<F> {
    /// The range of variable `name`, which must hold `len` values.
    pub(crate) fn get(&self, name: &str, len: usize) -> Result<Range<usize>, String> {
        let r = (self.0)(name).ok_or_else(|| format!("no variable {name}"))?;
        if r.len() != len {
            return Err(format!("{name} has {} values, expected {len}", r.len()));
        }
        Ok(r)
    }

    /// The linear layer `prefix.weight` (`out × inp`) and `prefix.bias`.
    pub(crate) fn dense(&self, prefix: &str, inp: usize, out: usize) -> Result<Dense, String> {
        Ok(Dense {
            inp,
            out,
            w: self.get(&format!("{prefix}.weight"), inp * out)?,
            b: self.get(&format!("{prefix}.bias"), out)?,
        })
    }
}

pub(crate) fn sized(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.clear();
    v.resize(n, 0.0);
    v
}

/// `dst[c][r] = src[r][c]` for `src` of `rows × cols`, in 16 × 16 tiles (a row-by-row
/// transpose writes with a stride of `rows` and misses the cache on nearly every store).
#[inline(always)]
pub(crate) fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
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
/// Rows and columns of the register tile of the portable [`axpy_rows`].
const TILE_ROWS: usize = 4;
const TILE_COLS: usize = 16;
/// Rows of the AVX2 path's register tile (six rows × sixteen columns: twelve accumulators).
#[cfg(target_arch = "x86_64")]
const FMA_ROWS: usize = 6;

/// `out[i][:] = (accumulate ? out[i][:] : 0) + Σ_j g[i][j] · w[j][:]` for `g` of `r × m`, `w`
/// of `m × k`, `out` of `r × k`: per element a chain of fused multiply-adds over `j` in
/// order. The portable path accumulates four rows × sixteen columns of `out` in registers at
/// a time (each `w[j]` load serves four rows); the AVX2 path six rows × sixteen columns from
/// a contiguous copy of `w`'s sixteen columns (the strided column panel of a wide `w` maps
/// onto a few cache sets and is evicted before the next rows reuse it). Remaining rows and
/// columns take the same chains, so the tiling does not change a bit.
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
thread_local! {
    /// The AVX2 kernel's packed column panel (`m × 16`), reused from call to call.
    static PANEL: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn axpy_rows_fma(
    g: &[f32],
    w: &[f32],
    out: &mut [f32],
    (r, m, k): (usize, usize, usize),
    accumulate: bool,
) {
    let (g, w, out) = (&g[..r * m], &w[..m * k], &mut out[..r * k]);
    let full_cols = k - k % TILE_COLS;
    // Packing a panel costs about what one row tile's products do: below a full tile the
    // portable chains (four rows at a time, unpacked) are as fast.
    if r < FMA_ROWS || full_cols == 0 || m == 0 {
        axpy_rows_portable(g, w, out, (r, m, k), accumulate);
        return;
    }
    PANEL.with_borrow_mut(|panel| {
        panel.resize(m * TILE_COLS, 0.0);
        for c0 in (0..full_cols).step_by(TILE_COLS) {
            for (dst, wj) in panel.chunks_exact_mut(TILE_COLS).zip(w.chunks_exact(k)) {
                dst.copy_from_slice(&wj[c0..c0 + TILE_COLS]);
            }
            panel_rows(g, panel, out, (r, c0, m, k), accumulate);
        }
    });
    rest_columns(g, w, out, (r, m, k), full_cols, accumulate);
}

/// Columns `from..k` of every row of `out`, one row at a time (the columns past the last full
/// sixteen-column panel).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn rest_columns(
    g: &[f32],
    w: &[f32],
    out: &mut [f32],
    (r, m, k): (usize, usize, usize),
    from: usize,
    accumulate: bool,
) {
    if from < k {
        for i in 0..r {
            axpy_row(
                &g[i * m..(i + 1) * m],
                w,
                &mut out[i * k..(i + 1) * k],
                k,
                from,
                accumulate,
            );
        }
    }
}

/// `R` rows (`gr`, `R × m`) × sixteen columns from `c0` of `out`, from a packed panel
/// (`m × 16`): `2R` 8-lane accumulators, each lane one chain over `j` in order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn tile<const R: usize>(
    gr: &[f32],
    panel: &[f32],
    out: &mut [f32],
    (i0, c0, m, k): (usize, usize, usize, usize),
    accumulate: bool,
) {
    use std::arch::x86_64::{
        __m256, _mm256_broadcast_ss, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_setzero_ps,
        _mm256_storeu_ps,
    };
    assert!(R >= 1 && gr.len() >= R * m && panel.len() >= m * TILE_COLS);
    assert!((i0 + R - 1) * k + c0 + TILE_COLS <= out.len());
    #[allow(unsafe_code)]
    // SAFETY: every pointer below stays inside the slices, by the asserts above: the panel
    // rows `j < m` (16 values each), the `R` rows of `gr` (`m` values each), and the `R`
    // 16-value runs of `out` from row `i0`, column `c0`. Unaligned loads and stores are used.
    unsafe {
        let mut acc: [[__m256; 2]; R] = [[_mm256_setzero_ps(); 2]; R];
        if accumulate {
            for (ii, pair) in acc.iter_mut().enumerate() {
                let o = out.as_ptr().add((i0 + ii) * k + c0);
                pair[0] = _mm256_loadu_ps(o);
                pair[1] = _mm256_loadu_ps(o.add(8));
            }
        }
        let gp = gr.as_ptr();
        let mut wp = panel.as_ptr();
        for j in 0..m {
            let w0 = _mm256_loadu_ps(wp);
            let w1 = _mm256_loadu_ps(wp.add(8));
            for (ii, pair) in acc.iter_mut().enumerate() {
                let b = _mm256_broadcast_ss(&*gp.add(ii * m + j));
                pair[0] = _mm256_fmadd_ps(b, w0, pair[0]);
                pair[1] = _mm256_fmadd_ps(b, w1, pair[1]);
            }
            wp = wp.add(TILE_COLS);
        }
        for (ii, pair) in acc.iter().enumerate() {
            let o = out.as_mut_ptr().add((i0 + ii) * k + c0);
            _mm256_storeu_ps(o, pair[0]);
            _mm256_storeu_ps(o.add(8), pair[1]);
        }
    }
}

/// Rows `from..r` of `out` at the sixteen columns of one packed panel, in tiles of six rows
/// and then one tile of the rest.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn panel_rows(
    g: &[f32],
    panel: &[f32],
    out: &mut [f32],
    (r, c0, m, k): (usize, usize, usize, usize),
    accumulate: bool,
) {
    let mut i0 = 0;
    while i0 + FMA_ROWS <= r {
        tile::<FMA_ROWS>(&g[i0 * m..], panel, out, (i0, c0, m, k), accumulate);
        i0 += FMA_ROWS;
    }
    let gr = &g[i0 * m..];
    let at = (i0, c0, m, k);
    match r - i0 {
        0 => {}
        1 => tile::<1>(gr, panel, out, at, accumulate),
        2 => tile::<2>(gr, panel, out, at, accumulate),
        3 => tile::<3>(gr, panel, out, at, accumulate),
        4 => tile::<4>(gr, panel, out, at, accumulate),
        _ => tile::<5>(gr, panel, out, at, accumulate),
    }
}

/// A matrix `w` (`m × k`) with its full sixteen-column panels copied out contiguous (panel
/// `p` is `m × 16` values at `p · 16m`), for [`axpy_rows_packed`]: weights reused by many
/// products (an LSTM's recurrent weights, once per time step) are packed once.
#[derive(Debug, Default)]
pub(crate) struct Packed {
    data: Vec<f32>,
    m: usize,
    k: usize,
}

impl Packed {
    /// Packs `w` (`m × k`) into `self`, reusing its buffer.
    pub(crate) fn pack(&mut self, w: &[f32], m: usize, k: usize) {
        let panels = k / TILE_COLS;
        self.data.clear();
        self.data.reserve(panels * m * TILE_COLS);
        for p in 0..panels {
            let c0 = p * TILE_COLS;
            for wj in w[..m * k].chunks_exact(k) {
                self.data.extend_from_slice(&wj[c0..c0 + TILE_COLS]);
            }
        }
        self.m = m;
        self.k = k;
    }
}

/// [`axpy_rows`] with `w`'s panels packed beforehand (`packed` holds `w`, `m × k`): the same
/// chains, so the same bits as `axpy_rows(g, w, ...)`.
pub(crate) fn axpy_rows_packed(
    g: &[f32],
    w: &[f32],
    packed: &Packed,
    out: &mut [f32],
    dims: (usize, usize, usize),
    accumulate: bool,
) {
    assert!(
        packed.m == dims.1 && packed.k == dims.2,
        "packed weights of another shape"
    );
    #[cfg(target_arch = "x86_64")]
    if fma_available() {
        #[allow(unsafe_code)]
        // SAFETY: AVX2 and FMA were detected just above (the target-feature precondition).
        unsafe {
            axpy_rows_packed_fma(g, w, packed, out, dims, accumulate);
        }
        return;
    }
    axpy_rows_portable(g, w, out, dims, accumulate);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn axpy_rows_packed_fma(
    g: &[f32],
    w: &[f32],
    packed: &Packed,
    out: &mut [f32],
    (r, m, k): (usize, usize, usize),
    accumulate: bool,
) {
    let (g, w, out) = (&g[..r * m], &w[..m * k], &mut out[..r * k]);
    let full_cols = k - k % TILE_COLS;
    if m > 0 {
        for (p, panel) in packed.data.chunks_exact(m * TILE_COLS).enumerate() {
            panel_rows(g, panel, out, (r, p * TILE_COLS, m, k), accumulate);
        }
    }
    rest_columns(g, w, out, (r, m, k), full_cols, accumulate);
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
pub(crate) fn outer_acc(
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
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

#[inline(always)]
pub(crate) fn tanh_f32(x: f32) -> f32 {
    1.0 - 2.0 / (exp_f32(2.0 * x) + 1.0)
}

/// `out[i][:] = x[i] · Wᵀ + b` for `n` rows of a dense layer (`wt` is `Wᵀ`, `inp × out`).
#[inline(always)]
pub(crate) fn dense_forward(
    x: &[f32],
    wt: &[f32],
    b: &[f32],
    n: usize,
    d: &Dense,
    out: &mut [f32],
) {
    for o in out[..n * d.out].chunks_exact_mut(d.out) {
        o.copy_from_slice(b);
    }
    axpy_rows(x, wt, out, (n, d.inp, d.out), true);
}

/// `out[c] += Σ_r x[r][c]` (rows in order).
#[inline(always)]
pub(crate) fn column_sums(x: &[f32], rows: usize, cols: usize, out: &mut [f32]) {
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
pub(crate) fn linear_backward(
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
pub(crate) fn fma_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The loss constants of both gradient paths.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LossConsts {
    pub(crate) clip: f32,
    pub(crate) vf_coef: f32,
    pub(crate) ent_coef: f32,
}

/// The kernels' transposition buffers.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    pub(crate) t1: Vec<f32>,
    pub(crate) t2: Vec<f32>,
}

#[inline(always)]
pub(crate) fn activate(activation: Activation, y: &mut [f32]) {
    match activation {
        Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::Tanh => y.iter_mut().for_each(|v| *v = tanh_f32(*v)),
        Activation::Identity => {}
    }
}

/// The hidden layers of one tower (an MLP trunk) over `n` inputs, each layer's activations kept
/// in `acts`; returns the last layer's (the input itself for a tower without hidden layers).
#[inline(always)]
pub(crate) fn tower_forward<'a>(
    acts: &'a mut Vec<Vec<f32>>,
    layers: &[Dense],
    activation: Activation,
    p: &[f32],
    input: &'a [f32],
    n: usize,
    wt: &mut Vec<f32>,
) -> &'a [f32] {
    acts.resize_with(layers.len(), Vec::new);
    for (l, d) in layers.iter().enumerate() {
        transpose(&p[d.w.clone()], d.out, d.inp, wt);
        let (done, rest) = acts.split_at_mut(l);
        let x: &[f32] = if l == 0 { input } else { &done[l - 1] };
        let y = sized(&mut rest[0], n * d.out);
        dense_forward(x, wt, &p[d.b.clone()], n, d, y);
        activate(activation, y);
    }
    acts.last().map_or(input, Vec::as_slice)
}

/// Backward through a tower's hidden layers from `d_h` (the gradient of its last layer's
/// activations; consumed), with the activations `acts` of [`tower_forward`].
#[allow(
    clippy::too_many_arguments,
    reason = "the kernel's operands, each a distinct buffer"
)]
#[inline(always)]
pub(crate) fn tower_backward(
    acts: &[Vec<f32>],
    layers: &[Dense],
    activation: Activation,
    p: &[f32],
    input: &[f32],
    n: usize,
    grad: &mut [f32],
    d_h: &mut Vec<f32>,
    d_z: &mut Vec<f32>,
    s: &mut Scratch,
) {
    for (l, d) in layers.iter().enumerate().rev() {
        let y = &acts[l];
        let dz = sized(d_z, n * d.out);
        match activation {
            // libtorch's ReLU passes the gradient where the output is positive.
            Activation::Relu => {
                for ((z, dh), y) in dz.iter_mut().zip(d_h.iter()).zip(y) {
                    *z = if *y > 0.0 { *dh } else { 0.0 };
                }
            }
            Activation::Tanh => {
                for ((z, dh), y) in dz.iter_mut().zip(d_h.iter()).zip(y) {
                    *z = dh * (1.0 - y * y);
                }
            }
            Activation::Identity => dz.copy_from_slice(&d_h[..n * d.out]),
        }
        let x: &[f32] = if l == 0 { input } else { &acts[l - 1] };
        linear_backward(
            d_z,
            x,
            p,
            (&d.w, &[&d.b]),
            (n, d.out, d.inp),
            grad,
            (l > 0).then_some(&mut *d_h),
            (&mut s.t1, &mut s.t2),
        );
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
        // Shapes below, at and above the AVX2 tile (6 × 16), with remainders on both sides.
        for (r, m, k, accumulate) in [
            (5, 37, 131, true),
            (13, 37, 131, true),
            (64, 256, 256, false),
            (6, 3, 16, false),
            (20, 64, 33, true),
            (4, 128, 512, true),
            (3, 512, 128, false),
        ] {
            same_bits_and_right(r, m, k, accumulate);
        }
    }

    fn same_bits_and_right(r: usize, m: usize, k: usize, accumulate: bool) {
        let g: Vec<f32> = (0..r * m)
            .map(|i| ((i * 17 % 29) as f32 - 14.0) * 0.013)
            .collect();
        let w: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 31) as f32 - 15.0) * 0.021)
            .collect();
        let mut a = vec![0.25f32; r * k];
        let mut b = a.clone();
        axpy_rows_portable(&g, &w, &mut a, (r, m, k), accumulate);
        axpy_rows(&g, &w, &mut b, (r, m, k), accumulate);
        let mut c = vec![0.25f32; r * k];
        let mut packed = Packed::default();
        packed.pack(&w, m, k);
        axpy_rows_packed(&g, &w, &packed, &mut c, (r, m, k), accumulate);
        #[cfg(target_arch = "x86_64")]
        if fma_available() {
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{r}x{m}x{k}");
            assert_eq!(bits(&a), bits(&c), "{r}x{m}x{k} packed");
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
                let want: f64 = if accumulate { 0.25 } else { 0.0 }
                    + (0..m)
                        .map(|j| f64::from(g[i * m + j]) * f64::from(w[j * k + c]))
                        .sum::<f64>();
                assert!((f64::from(a[i * k + c]) - want).abs() < 1e-4, "{i} {c}");
            }
        }
    }
}
