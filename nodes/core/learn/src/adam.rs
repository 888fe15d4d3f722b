//! Adam with global gradient-norm clipping, written out so its state (moments, step count) can
//! be checkpointed and restored exactly: tch's built-in optimiser does not expose its state, and
//! an exact `--resume` needs it.
//!
//! Kingma & Ba 2015, Algorithm 1, with the bias corrections; the norm clip is PyTorch's
//! `clip_grad_norm_` (coefficient max_norm / (‖g‖ + 1e-6), applied when below 1).
//!
//! The step is one fused pass in Rust over the flat parameter buffer: at these network sizes
//! (≈ 140 000 parameters) the dozen libtorch element-wise kernels of the textbook formulas each
//! stream half a megabyte through the cache; with the zeroing and accumulation of `.grad` they
//! were ≈ 30 % of PPO's training time. The gradients come from `run_backward` and are read where
//! libtorch wrote them. The norm is summed in f64 over eight fixed lanes per variable and the
//! update uses plain IEEE operations (no fused multiply-add), so the AVX2 and portable paths
//! give the same bits on every x86-64 machine.

use tch::{Kind, Tensor};

use crate::LearnError;

/// The optimiser over a fixed, ordered list of named variables. The variables are re-seated as
/// views into one flat buffer that the fused step updates in place.
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Tensor>,
    /// The variables' names, in order.
    names: Vec<String>,
    /// Element count of each variable, in order.
    sizes: Vec<usize>,
    flat: Tensor,
    m: Vec<f32>,
    v: Vec<f32>,
    /// Zeros, the gradient of a variable the loss does not reach (length of the largest).
    zeros: Vec<f32>,
    t: i64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

/// The scalars of one step, as the kernel uses them.
#[derive(Debug, Clone, Copy)]
struct StepConsts {
    /// Gradient scale (the norm clip; 1 when the norm is below the limit).
    coef: f32,
    /// 1 − β1 and 1 − β2.
    one_m_b1: f32,
    one_m_b2: f32,
    /// 1 / √(1 − β2ᵗ).
    inv_sqrt_bc2: f32,
    eps: f32,
    /// lr / (1 − β1ᵗ).
    step: f32,
}

impl Adam {
    /// Adam(lr, β1 = 0.9, β2 = 0.999, ε = 1e-8) over `vars` (sorted by name for a fixed order).
    /// The variables keep their values; their storage moves into the optimiser's flat buffer.
    pub fn new(mut vars: Vec<(String, Tensor)>, lr: f64) -> Result<Self, LearnError> {
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let names: Vec<String> = vars.iter().map(|(n, _)| n.clone()).collect();
        let mut vars: Vec<Tensor> = vars.into_iter().map(|(_, t)| t).collect();
        let sizes: Vec<usize> = vars.iter().map(Tensor::numel).collect();
        let total: usize = sizes.iter().sum();
        let flat = Tensor::f_zeros([total as i64], (Kind::Float, tch::Device::Cpu))?;
        tch::no_grad(|| -> Result<(), LearnError> {
            let mut off = 0;
            for (v, n) in vars.iter_mut().zip(&sizes) {
                let n = *n as i64;
                let mut slot = flat.f_narrow(0, off, n)?;
                slot.f_copy_(&v.f_reshape([n])?)?;
                v.f_set_data(&slot.f_view(v.size().as_slice())?)?;
                off += n;
            }
            Ok(())
        })?;
        Ok(Adam {
            m: vec![0.0; total],
            v: vec![0.0; total],
            zeros: vec![0.0; sizes.iter().copied().max().unwrap_or(0)],
            vars,
            names,
            sizes,
            flat,
            t: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        })
    }

    /// One step on `loss`: its gradient with respect to the variables (a variable the loss does
    /// not reach gets 0), clipped to global norm `max_norm`, then the Adam update of the
    /// variables. Returns the norm before clipping.
    pub fn step(&mut self, loss: &Tensor, max_norm: f64) -> Result<f64, LearnError> {
        let grads = Tensor::f_run_backward(&[loss], &self.vars, false, false)?
            .into_iter()
            .map(|g| {
                if g.defined() {
                    g.f_contiguous().map(Some)
                } else {
                    Ok(None)
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        // The zeros leave `self` for the step (so `apply` can borrow it mutably) and always
        // come back.
        let zeros = std::mem::take(&mut self.zeros);
        let sizes = self.sizes.clone();
        let mut step = || -> Result<f64, LearnError> {
            let mut parts: Vec<&[f32]> = Vec::with_capacity(grads.len());
            for (grad, n) in grads.iter().zip(&sizes) {
                parts.push(match grad {
                    Some(g) => f32_slice(g, *n)?,
                    None => &zeros[..*n],
                });
            }
            self.apply(&parts, max_norm)
        };
        let norm = step();
        self.zeros = zeros;
        norm
    }

    /// One step from gradients already computed, in the flat buffer's layout (see
    /// [`Adam::slot`]; `grad` has [`Adam::len`] values): clipped to global norm `max_norm`,
    /// then the Adam update, exactly as [`Adam::step`] applies a loss's gradient. Returns the
    /// norm before clipping.
    pub fn step_with(&mut self, grad: &[f32], max_norm: f64) -> Result<f64, LearnError> {
        if grad.len() != self.m.len() {
            return Err(LearnError::Input(format!(
                "internal bug: a gradient of {} values for {} parameters",
                grad.len(),
                self.m.len()
            )));
        }
        let mut parts: Vec<&[f32]> = Vec::with_capacity(self.sizes.len());
        let mut off = 0;
        for n in &self.sizes {
            parts.push(&grad[off..off + n]);
            off += n;
        }
        self.apply(&parts, max_norm)
    }

    /// The number of parameters.
    pub(crate) fn len(&self) -> usize {
        self.m.len()
    }

    /// Where variable `name` lies in the flat buffer.
    pub fn slot(&self, name: &str) -> Option<std::ops::Range<usize>> {
        let k = self.names.iter().position(|n| n == name)?;
        let off: usize = self.sizes[..k].iter().sum();
        Some(off..off + self.sizes[k])
    }

    /// The parameters' current values (the flat buffer the variables are views into).
    pub fn params(&self) -> Result<&[f32], LearnError> {
        let n = self.m.len();
        if !is_flat_f32(&self.flat, n) {
            return Err(LearnError::Input(
                "Adam's parameter buffer is no longer a contiguous f32 CPU tensor of its size"
                    .into(),
            ));
        }
        f32_slice(&self.flat, n)
    }

    /// The clip and the update from per-variable gradients.
    fn apply(&mut self, parts: &[&[f32]], max_norm: f64) -> Result<f64, LearnError> {
        let norm = parts.iter().map(|p| sum_of_squares(p)).sum::<f64>().sqrt();
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let (bc1, bc2) = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        let k = StepConsts {
            coef: if norm > max_norm {
                (max_norm / (norm + 1e-6)) as f32
            } else {
                1.0
            },
            one_m_b1: (1.0 - self.beta1) as f32,
            one_m_b2: (1.0 - self.beta2) as f32,
            inv_sqrt_bc2: (1.0 / bc2.sqrt()) as f32,
            eps: self.eps as f32,
            step: (self.lr / bc1) as f32,
        };
        let params = flat_f32_mut(&mut self.flat, self.m.len())?;
        let mut off = 0;
        for (g, n) in parts.iter().zip(&self.sizes) {
            let r = off..off + n;
            update(
                &mut params[r.clone()],
                g,
                &mut self.m[r.clone()],
                &mut self.v[r],
                k,
            );
            off += n;
        }
        Ok(norm)
    }

    /// The optimiser state as named tensors (for checkpoints).
    pub fn state(&self) -> Vec<(String, Tensor)> {
        vec![
            ("adam.m".into(), Tensor::from_slice(&self.m)),
            ("adam.v".into(), Tensor::from_slice(&self.v)),
            ("adam.t".into(), Tensor::from(self.t)),
        ]
    }

    /// Restores a state written by [`Adam::state`]; every tensor must be present.
    pub fn load_state(&mut self, state: &[(String, Tensor)]) -> Result<(), LearnError> {
        let find = |key: &str| {
            state
                .iter()
                .find(|(n, _)| n == key)
                .map(|(_, t)| t)
                .ok_or_else(|| {
                    LearnError::Input(format!("checkpoint lacks optimiser tensor {key}"))
                })
        };
        let (m, v) = (find("adam.m")?, find("adam.v")?);
        let want = [self.m.len() as i64];
        if m.size() != want || v.size() != want {
            return Err(LearnError::Input(format!(
                "checkpoint optimiser state has {:?} entries, the networks need {want:?}",
                m.size(),
            )));
        }
        let n = self.m.len();
        m.f_to_kind(Kind::Float)?
            .f_contiguous()?
            .f_copy_data(&mut self.m, n)?;
        v.f_to_kind(Kind::Float)?
            .f_contiguous()?
            .f_copy_data(&mut self.v, n)?;
        self.t = find("adam.t")?.f_int64_value(&[])?;
        Ok(())
    }
}

/// True when `t` is a contiguous f32 CPU tensor of `len` elements: what the raw slices below
/// need.
fn is_flat_f32(t: &Tensor, len: usize) -> bool {
    t.kind() == Kind::Float
        && t.device() == tch::Device::Cpu
        && t.is_contiguous()
        && t.numel() == len
}

/// A gradient as a slice (it must be a contiguous f32 CPU tensor of `len` elements).
fn f32_slice(t: &Tensor, len: usize) -> Result<&[f32], LearnError> {
    if !is_flat_f32(t, len) {
        return Err(LearnError::Input(format!(
            "a gradient is not a contiguous f32 CPU tensor of {len} elements: {:?} {:?}",
            t.kind(),
            t.size()
        )));
    }
    if len == 0 {
        return Ok(&[]);
    }
    let ptr = t.data_ptr().cast::<f32>().cast_const();
    #[allow(unsafe_code)]
    // SAFETY: `t` is a contiguous CPU f32 tensor of `len` elements (checked above); the slice
    // borrows `t`, so the storage outlives it, and nothing writes to a gradient returned by
    // `run_backward` while the step reads it.
    unsafe {
        Ok(std::slice::from_raw_parts(ptr, len))
    }
}

/// The flat parameter buffer as a mutable slice.
fn flat_f32_mut(flat: &mut Tensor, len: usize) -> Result<&mut [f32], LearnError> {
    if !is_flat_f32(flat, len) {
        return Err(LearnError::Input(
            "Adam's parameter buffer is no longer a contiguous f32 CPU tensor of its size".into(),
        ));
    }
    let ptr = flat.data_ptr().cast::<f32>();
    if len == 0 {
        return Ok(&mut []);
    }
    #[allow(unsafe_code)]
    // SAFETY: `flat` is a contiguous CPU f32 tensor of `len` elements (checked above), created
    // by `Adam::new` and never resized; its storage lives as long as the tensor, which the
    // returned slice borrows mutably. The variables are views into it, read by libtorch only
    // inside forward and backward passes, which cannot run during the step (`&mut self`).
    unsafe {
        Ok(std::slice::from_raw_parts_mut(ptr, len))
    }
}

/// Σ g² in f64, eight fixed lanes then a fixed pairwise sum: the same bits whatever the
/// vector width.
fn sum_of_squares(g: &[f32]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the only precondition of a `#[target_feature(enable = "avx2")]` function is
        // that the CPU supports AVX2, which was detected just above.
        return unsafe { sum_of_squares_avx2(g) };
    }
    sum_of_squares_portable(g)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum_of_squares_avx2(g: &[f32]) -> f64 {
    sum_of_squares_portable(g)
}

#[inline(always)]
fn sum_of_squares_portable(g: &[f32]) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = g.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            let x = f64::from(*x);
            *a += x * x;
        }
    }
    for (a, x) in acc.iter_mut().zip(rest) {
        let x = f64::from(*x);
        *a += x * x;
    }
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
}

/// The fused update of every parameter.
fn update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: StepConsts) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the only precondition of a `#[target_feature(enable = "avx2")]` function is
        // that the CPU supports AVX2, which was detected just above.
        unsafe {
            update_avx2(p, g, m, v, k);
        }
        return;
    }
    update_portable(p, g, m, v, k);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn update_avx2(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: StepConsts) {
    update_portable(p, g, m, v, k);
}

/// Per element: ĝ = coef·g, m ← m + (1−β1)(ĝ − m), v ← v + (1−β2)(ĝ² − v),
/// p ← p − step · m / (√v / √(1−β2ᵗ) + ε). Each operation is one IEEE-rounded f32 operation
/// (square root and division included), evaluated left to right.
#[inline(always)]
fn update_portable(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: StepConsts) {
    for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        let g = *g * k.coef;
        *m += k.one_m_b1 * (g - *m);
        *v += k.one_m_b2 * (g * g - *v);
        *p -= k.step * *m / (v.sqrt() * k.inv_sqrt_bc2 + k.eps);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "test: a failed unwrap is a failed test")]
    use super::*;

    /// The out-of-place formulas of Kingma & Ba with PyTorch's norm clip, in f64.
    fn reference_step(
        w: &mut [f64],
        g: &[f64],
        m: &mut [f64],
        v: &mut [f64],
        t: i32,
        lr: f64,
        max_norm: f64,
    ) {
        let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        let coef = if norm > max_norm {
            max_norm / (norm + 1e-6)
        } else {
            1.0
        };
        let (bc1, bc2) = (1.0 - 0.9f64.powi(t), 1.0 - 0.999f64.powi(t));
        for i in 0..w.len() {
            let g = g[i] * coef;
            m[i] = 0.9 * m[i] + 0.1 * g;
            v[i] = 0.999 * v[i] + 0.001 * g * g;
            w[i] -= lr * (m[i] / bc1) / ((v[i] / bc2).sqrt() + 1e-8);
        }
    }

    #[test]
    fn the_fused_step_follows_the_textbook_formulas() {
        // libtorch's generator is process-wide: hold the lock seeded constructions take, so a
        // network built by a test beside this one does not get draws of this one's stream.
        let _guard = crate::actor_critic::init_lock();
        tch::manual_seed(5);
        let w0 = Tensor::randn([3001], (Kind::Float, tch::Device::Cpu));
        let var = w0.copy().set_requires_grad(true);
        // A second variable the loss never reaches: its gradient is 0 and it must not move.
        let idle = Tensor::ones([7], (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
        let mut adam = Adam::new(
            vec![
                ("w".into(), var.shallow_clone()),
                ("idle".into(), idle.shallow_clone()),
            ],
            3e-4,
        )
        .unwrap();
        let mut w: Vec<f64> = Vec::<f32>::try_from(&w0)
            .unwrap()
            .iter()
            .map(|x| f64::from(*x))
            .collect();
        let (mut m, mut v) = (vec![0.0; w.len()], vec![0.0; w.len()]);
        for t in 1..=5 {
            // Small gradients at t = 1 (no clipping), large ones afterwards (clipped).
            let scale = if t == 1 { 1e-3 } else { t as f64 };
            let g = Tensor::randn([3001], (Kind::Float, tch::Device::Cpu)) * scale;
            let loss = (&var * &g).sum(Kind::Float);
            let norm = adam.step(&loss, 0.5).unwrap();
            let g64: Vec<f64> = Vec::<f32>::try_from(&g)
                .unwrap()
                .iter()
                .map(|x| f64::from(*x))
                .collect();
            let want_norm = g64.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(
                (norm - want_norm).abs() <= 1e-9 * want_norm,
                "step {t}: norm {norm} vs {want_norm}"
            );
            reference_step(&mut w, &g64, &mut m, &mut v, t, 3e-4, 0.5);
            let got: Vec<f32> = Vec::try_from(&var.detach()).unwrap();
            let worst = got
                .iter()
                .zip(&w)
                .map(|(a, b)| (f64::from(*a) - b).abs() / b.abs().max(1e-3))
                .fold(0.0, f64::max);
            assert!(
                worst < 1e-6,
                "step {t}: worst relative difference {worst:e}"
            );
        }
        let idle_now: Vec<f32> = Vec::try_from(&idle.detach()).unwrap();
        assert!(idle_now.iter().all(|x| *x == 1.0), "{idle_now:?}");
    }

    #[test]
    fn vector_and_portable_paths_give_the_same_bits() {
        let n = 1003;
        let g: Vec<f32> = (0..n)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-3)
            .collect();
        let k = StepConsts {
            coef: 0.7,
            one_m_b1: 0.1,
            one_m_b2: 0.001,
            inv_sqrt_bc2: 1.3,
            eps: 1e-8,
            step: 3e-4,
        };
        let start: Vec<f32> = (0..n).map(|i| (i as f32).sin()).collect();
        let (mut p1, mut m1, mut v1) = (start.clone(), vec![0.01f32; n], vec![0.02f32; n]);
        let (mut p2, mut m2, mut v2) = (p1.clone(), m1.clone(), v1.clone());
        update(&mut p1, &g, &mut m1, &mut v1, k);
        update_portable(&mut p2, &g, &mut m2, &mut v2, k);
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&p1), bits(&p2));
        assert_eq!(bits(&m1), bits(&m2));
        assert_eq!(bits(&v1), bits(&v2));
        assert_eq!(
            sum_of_squares(&g).to_bits(),
            sum_of_squares_portable(&g).to_bits()
        );
        assert!(p1 != start, "the update moved nothing");
    }

    #[test]
    fn state_round_trips_and_bad_state_is_refused() {
        let var = Tensor::zeros([4], (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
        let mut a = Adam::new(vec![("w".into(), var.shallow_clone())], 1e-2).unwrap();
        let loss = (&var * Tensor::from_slice(&[1.0f32, -2.0, 3.0, 0.5])).sum(Kind::Float);
        a.step(&loss, 10.0).unwrap();
        let state = a.state();
        let var2 = Tensor::zeros([4], (Kind::Float, tch::Device::Cpu)).set_requires_grad(true);
        let mut b = Adam::new(vec![("w".into(), var2)], 1e-2).unwrap();
        b.load_state(&state).unwrap();
        assert_eq!(
            (a.m.clone(), a.v.clone(), a.t),
            (b.m.clone(), b.v.clone(), b.t)
        );
        let short = vec![
            (
                "adam.m".into(),
                Tensor::zeros([3], (Kind::Float, tch::Device::Cpu)),
            ),
            (
                "adam.v".into(),
                Tensor::zeros([3], (Kind::Float, tch::Device::Cpu)),
            ),
            ("adam.t".into(), Tensor::from(1i64)),
        ];
        let err = b.load_state(&short).unwrap_err().to_string();
        assert!(err.contains("entries"), "{err}");
        let err = b.load_state(&state[..2]).unwrap_err().to_string();
        assert!(err.contains("adam.t"), "{err}");
    }
}
