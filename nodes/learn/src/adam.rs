//! Adam with global gradient-norm clipping, written out on tensors so its state (moments, step
//! count) can be checkpointed and restored exactly: tch's built-in optimiser does not expose
//! its state, and an exact `--resume` needs it.
//!
//! Kingma & Ba 2015, Algorithm 1, with the bias corrections; the norm clip is PyTorch's
//! `clip_grad_norm_` (coefficient max_norm / (‖g‖ + 1e-6), applied when below 1).

use tch::{Kind, Tensor};

use crate::LearnError;

/// The optimiser over a fixed, ordered list of named variables. The variables are re-seated as
/// views into one flat buffer, so a step is a dozen tensor operations however many layers the
/// networks have (libtorch's per-operation overhead dominates at these sizes).
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Tensor>,
    flat: Tensor,
    m: Tensor,
    v: Tensor,
    /// Scratch: the flat gradient, then the update.
    grad: Tensor,
    /// Scratch: g², then the denominator.
    tmp: Tensor,
    t: i64,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl Adam {
    /// Adam(lr, β1 = 0.9, β2 = 0.999, ε = 1e-8) over `vars` (sorted by name for a fixed order).
    /// The variables keep their values; their storage moves into the optimiser's flat buffer.
    pub fn new(mut vars: Vec<(String, Tensor)>, lr: f64) -> Result<Self, LearnError> {
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let mut vars: Vec<Tensor> = vars.into_iter().map(|(_, t)| t).collect();
        let total: i64 = vars.iter().map(|v| v.numel() as i64).sum();
        let opts = (Kind::Float, tch::Device::Cpu);
        let flat = Tensor::f_zeros([total], opts)?;
        tch::no_grad(|| -> Result<(), LearnError> {
            let mut off = 0;
            for v in vars.iter_mut() {
                let n = v.numel() as i64;
                let mut slot = flat.f_narrow(0, off, n)?;
                slot.f_copy_(&v.f_reshape([n])?)?;
                v.f_set_data(&slot.f_view(v.size().as_slice())?)?;
                off += n;
            }
            Ok(())
        })?;
        Ok(Adam {
            m: Tensor::f_zeros([total], opts)?,
            v: Tensor::f_zeros([total], opts)?,
            grad: Tensor::f_zeros([total], opts)?,
            tmp: Tensor::f_zeros([total], opts)?,
            vars,
            flat,
            t: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        })
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for v in &mut self.vars {
            v.zero_grad();
        }
    }

    /// One step after `backward()`: clips the global gradient norm to `max_norm` and updates the
    /// variables. Returns the norm before clipping.
    ///
    /// Every intermediate lives in two preallocated buffers of the flat size (`grad`, `tmp`):
    /// the same kernels in the same order as the out-of-place formulas (so the same bits), but
    /// no fresh half-megabyte tensors per step, whose page faults and unmaps were ~15 % of a PPO
    /// update.
    pub fn step(&mut self, max_norm: f64) -> Result<f64, LearnError> {
        tch::no_grad(|| {
            let mut parts = Vec::with_capacity(self.vars.len());
            for v in &self.vars {
                let g = v.grad();
                parts.push(if g.defined() {
                    g.f_reshape([-1])?
                } else {
                    Tensor::f_zeros([v.numel() as i64], (Kind::Float, tch::Device::Cpu))?
                });
            }
            let g = &mut self.grad;
            let _ = Tensor::f_cat_out(g, &parts, 0)?;
            let norm = g.f_norm()?.f_double_value(&[])?;
            if norm > max_norm {
                let _ = g.f_mul_scalar_(max_norm / (norm + 1e-6))?;
            }
            self.t += 1;
            let bc1 = 1.0 - self.beta1.powi(self.t as i32);
            let bc2 = 1.0 - self.beta2.powi(self.t as i32);
            let _ = self.m.f_lerp_(g, 1.0 - self.beta1)?;
            // v ← lerp(v, g², 1 − β2)
            let tmp = &mut self.tmp;
            let _ = g.f_square_out(tmp)?;
            let _ = self.v.f_lerp_(tmp, 1.0 - self.beta2)?;
            // denom = √v / √bc2 + ε (in tmp)
            let _ = self.v.f_sqrt_out(tmp)?;
            let _ = tmp.f_div_scalar_(bc2.sqrt())?;
            let _ = tmp.f_add_scalar_(self.eps)?;
            // update = m / denom · lr / bc1 (in grad, no longer needed)
            let _ = self.m.f_div_out(g, tmp)?;
            let _ = g.f_mul_scalar_(self.lr / bc1)?;
            let _ = self.flat.f_sub_(g)?;
            Ok(norm)
        })
    }

    /// The optimiser state as named tensors (for checkpoints).
    pub fn state(&self) -> Vec<(String, Tensor)> {
        vec![
            ("adam.m".into(), self.m.shallow_clone()),
            ("adam.v".into(), self.v.shallow_clone()),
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
        if m.size() != self.m.size() || v.size() != self.v.size() {
            return Err(LearnError::Input(format!(
                "checkpoint optimiser state has {:?} entries, the networks need {:?}",
                m.size(),
                self.m.size()
            )));
        }
        tch::no_grad(|| -> Result<(), LearnError> {
            self.m.f_copy_(m)?;
            self.v.f_copy_(v)?;
            Ok(())
        })?;
        self.t = find("adam.t")?.f_int64_value(&[])?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "test: a failed unwrap is a failed test")]
    use super::*;

    /// The out-of-place formulas of Kingma & Ba with PyTorch's norm clip, step by step.
    fn reference_step(
        w: &Tensor,
        g: &Tensor,
        m: &mut Tensor,
        v: &mut Tensor,
        t: i32,
        lr: f64,
        max_norm: f64,
    ) -> Tensor {
        let mut g = g.copy();
        let norm = g.norm().double_value(&[]);
        if norm > max_norm {
            let _ = g.f_mul_scalar_(max_norm / (norm + 1e-6)).unwrap();
        }
        let (bc1, bc2) = (1.0 - 0.9f64.powi(t), 1.0 - 0.999f64.powi(t));
        let _ = m.lerp_(&g, 0.1);
        let _ = v.lerp_(&g.square(), 1.0 - 0.999);
        let denom = v
            .sqrt()
            .f_div_scalar(bc2.sqrt())
            .unwrap()
            .f_add_scalar(1e-8)
            .unwrap();
        w - m.f_div(&denom).unwrap().f_mul_scalar(lr / bc1).unwrap()
    }

    #[test]
    fn the_in_place_step_gives_the_bits_of_the_out_of_place_formulas() {
        tch::manual_seed(5);
        let w0 = Tensor::randn([3000], (Kind::Float, tch::Device::Cpu));
        let var = w0.copy().set_requires_grad(true);
        let mut adam = Adam::new(vec![("w".into(), var.shallow_clone())], 3e-4).unwrap();
        let (mut w, mut m, mut v) = (w0.copy(), w0.zeros_like(), w0.zeros_like());
        for t in 1..=5 {
            let g = Tensor::randn([3000], (Kind::Float, tch::Device::Cpu)) * (t as f64);
            adam.zero_grad();
            let loss = (&var * &g).sum(Kind::Float);
            loss.backward();
            adam.step(0.5).unwrap();
            w = tch::no_grad(|| reference_step(&w, &g, &mut m, &mut v, t, 3e-4, 0.5));
            let got: Vec<f32> = Vec::try_from(&var.detach()).unwrap();
            let want: Vec<f32> = Vec::try_from(&w).unwrap();
            let diff = got
                .iter()
                .zip(&want)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(
                diff,
                0,
                "step {t}: {diff} of 3000 entries differ: {:?} vs {:?}",
                &got[..3],
                &want[..3]
            );
        }
    }
}
