//! The heads' gradients against central finite differences of the same f64 functions, and
//! the optional-tensor handling.

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::{FORMAT, LayerSpec, TensorMap};

/// A random policy with value net, cost critic and log-std.
fn random_policy(
    seed: u64,
    obs_dim: usize,
    act_dim: usize,
    hidden: &[usize],
    activation: Activation,
    clip: f64,
) -> FrozenPolicy {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = TensorMap::new();
    let add = |t: &mut TensorMap, name: &str, rows: usize, cols: usize, rng: &mut ChaCha8Rng| {
        let scale = 1.5 / (cols as f32).sqrt();
        let w = (0..rows * cols)
            .map(|_| rng.random_range(-scale..scale))
            .collect();
        t.insert(
            format!("{name}.weight"),
            crate::Tensor::new(vec![rows, cols], w).unwrap(),
        );
        let b = (0..rows).map(|_| rng.random_range(-0.5f32..0.5)).collect();
        t.insert(format!("{name}.bias"), crate::Tensor::vector(b));
    };
    let mut layers = Vec::new();
    for prefix in ["pi", "v", "c"] {
        let mut width = obs_dim;
        for (i, h) in hidden.iter().enumerate() {
            let name = format!("{prefix}.{}", 2 * i);
            add(&mut t, &name, *h, width, &mut rng);
            if prefix == "pi" {
                layers.push(LayerSpec {
                    weight: format!("{name}.weight"),
                    bias: format!("{name}.bias"),
                    activation,
                });
            }
            width = *h;
        }
        if prefix == "pi" {
            add(&mut t, "pi.mean", act_dim, width, &mut rng);
            layers.push(LayerSpec {
                weight: "pi.mean.weight".into(),
                bias: "pi.mean.bias".into(),
                activation: Activation::Identity,
            });
        } else {
            add(&mut t, &format!("{prefix}.out"), 1, width, &mut rng);
        }
    }
    let log_std = (0..act_dim)
        .map(|_| rng.random_range(-1.0f32..0.5))
        .collect();
    t.insert("pi.log_std".into(), crate::Tensor::vector(log_std));
    let meta = PolicyMeta {
        format: FORMAT.into(),
        env: "lane_keeping".into(),
        method: "ppo".into(),
        obs_dim,
        act_dim,
        obs_norm: ObsNorm {
            mean: (0..obs_dim).map(|i| 0.3 * i as f64 - 0.2).collect(),
            std: (0..obs_dim).map(|i| 0.5 + 0.7 * i as f64).collect(),
            clip,
        },
        action_low: vec![-1.0; act_dim],
        action_high: vec![1.0; act_dim],
        layers,
        smoothing: None,
        seed: 1,
        steps: 1,
        config: serde_json::json!({}),
        commit: "0".into(),
        metrics: serde_json::json!({}),
    };
    FrozenPolicy::from_parts(meta, &t).unwrap()
}

/// Central differences of `f` at `x`, step `h` per coordinate.
fn central(x: &[f64], h: f64, mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let mut y = x.to_vec();
    (0..x.len())
        .map(|j| {
            y[j] = x[j] + h;
            let up = f(&y);
            y[j] = x[j] - h;
            let down = f(&y);
            y[j] = x[j];
            (up - down) / (2.0 * h)
        })
        .collect()
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let diff = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    diff / (norm + 1e-9)
}

/// True when a ReLU pre-activation of any head, or a normalised input, lies within `margin`
/// of its kink at `obs` (finite differences straddling a kink are not derivatives).
fn near_kink(p: &FrozenPolicy, obs: &[f64], margin: f64) -> bool {
    let norm = &p.meta.obs_norm;
    let x0: Vec<f64> = obs
        .iter()
        .zip(&norm.mean)
        .zip(&norm.std)
        .map(|((o, m), s)| (o - m) / s)
        .collect();
    if x0.iter().any(|z| (z.abs() - norm.clip).abs() < margin) {
        return true;
    }
    let x0: Vec<f64> = x0.iter().map(|z| z.clamp(-norm.clip, norm.clip)).collect();
    let nets = [
        &p.pi64,
        p.head_net(Head::Value).unwrap(),
        p.head_net(Head::CostValue).unwrap(),
    ];
    nets.iter().any(|net| {
        let mut x = x0.clone();
        for layer in &net.layers {
            let z: Vec<f64> = (0..layer.rows)
                .map(|i| {
                    layer.bias[i]
                        + (0..layer.cols)
                            .map(|j| f64::from(layer.w_row[i * layer.cols + j]) * x[j])
                            .sum::<f64>()
                })
                .collect();
            if layer.activation == Activation::Relu && z.iter().any(|v| v.abs() < margin) {
                return true;
            }
            x = z;
            match layer.activation {
                Activation::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
                Activation::Tanh => x.iter_mut().for_each(|v| *v = v.tanh()),
                Activation::Identity => {}
            }
        }
        false
    })
}

fn check_all_heads(p: &FrozenPolicy, obs: &[f64], tol: f64) -> Result<(), TestCaseError> {
    let h = 1e-5;
    let mut s = p.grad_scratch();
    let mut grad = vec![0.0; obs.len()];
    // MAD relative to a reference away from the mean, so its gradient is not zero.
    let reference: Vec<f64> = (0..p.act_dim()).map(|j| 0.3 - 0.2 * j as f64).collect();
    p.mad(&mut s, obs, &reference, Some(&mut grad)).unwrap();
    let mut s2 = p.grad_scratch();
    let fd = central(obs, h, |o| p.mad(&mut s2, o, &reference, None).unwrap());
    prop_assert!(rel_err(&grad, &fd) < tol, "mad {:?} vs fd {:?}", grad, fd);
    for head in [Head::Value, Head::CostValue] {
        let v = p.critic(&mut s, head, obs, Some(&mut grad)).unwrap();
        prop_assert_eq!(v, p.critic(&mut s2, head, obs, None).unwrap());
        let fd = central(obs, h, |o| p.critic(&mut s2, head, o, None).unwrap());
        prop_assert!(
            rel_err(&grad, &fd) < tol,
            "{:?} {:?} vs fd {:?}",
            head,
            grad,
            fd
        );
    }
    // A general vector-Jacobian product of the mean: cotangent · J.
    let cot: Vec<f64> = (0..p.act_dim()).map(|j| 1.0 - 0.7 * j as f64).collect();
    let mut out = vec![0.0; p.act_dim()];
    p.head_vjp(&mut s, Head::Mean, obs, &cot, &mut out, &mut grad)
        .unwrap();
    let fd = central(obs, h, |o| {
        let mut m = vec![0.0; p.act_dim()];
        p.head_forward(&mut s2, Head::Mean, o, &mut m).unwrap();
        m.iter().zip(&cot).map(|(a, b)| a * b).sum()
    });
    prop_assert!(rel_err(&grad, &fd) < tol, "vjp {:?} vs fd {:?}", grad, fd);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Gradients of every head agree with central finite differences to 1e-6 relative, on
    /// random policies (tanh, relu, identity trunks; 0 to 2 hidden layers) and random
    /// observations, including ones the normalisation clips (zero gradient there).
    #[test]
    fn gradients_match_central_differences(
        seed in any::<u64>(),
        obs_dim in 1usize..6,
        act_dim in 1usize..4,
        hidden in prop::collection::vec(1usize..24, 0..3),
        act in 0usize..3,
        obs in prop::collection::vec(-6.0f64..6.0, 6),
    ) {
        let activation = [Activation::Tanh, Activation::Relu, Activation::Identity][act];
        let p = random_policy(seed, obs_dim, act_dim, &hidden, activation, 3.0);
        let obs = &obs[..obs_dim];
        prop_assume!(!near_kink(&p, obs, 1e-3));
        check_all_heads(&p, obs, 1e-6)?;
    }
}

#[test]
fn clipped_inputs_have_zero_gradient_and_mean_matches_the_action() {
    let p = random_policy(3, 2, 1, &[8], Activation::Tanh, 1.0);
    let mut s = p.grad_scratch();
    let mut g = [0.0; 2];
    // obs[0] normalises to (50 + 0.2) / 0.5, far beyond the clip 1.
    p.critic(&mut s, Head::Value, &[50.0, 0.1], Some(&mut g))
        .unwrap();
    assert_eq!(g[0], 0.0);
    assert_ne!(g[1], 0.0);
    // The f64 mean is the f32 action up to f32 rounding (inside the bounds).
    let mut m = [0.0];
    for o in [[0.1, 0.2], [-0.3, 0.9], [0.0, 0.0]] {
        p.head_forward(&mut s, Head::Mean, &o, &mut m).unwrap();
        let a = p.act_vec(&o).unwrap()[0];
        assert!((m[0].clamp(-1.0, 1.0) - a).abs() < 1e-5, "{m:?} vs {a}");
    }
    assert_eq!(p.action_std().map(<[f64]>::len), Some(1));
}

#[test]
fn missing_and_malformed_heads_are_errors_not_load_failures() {
    let p = random_policy(1, 2, 1, &[4], Activation::Relu, 5.0);
    let (meta, mut t) = (p.meta().clone(), TensorMap::new());
    for layer in &meta.layers {
        for name in [&layer.weight, &layer.bias] {
            let v = match name.as_str() {
                n if n.ends_with("weight") => {
                    let rows = if n.starts_with("pi.0") { 4 } else { 1 };
                    let cols = if n.starts_with("pi.0") { 2 } else { 4 };
                    crate::Tensor::new(vec![rows, cols], vec![0.5; rows * cols]).unwrap()
                }
                n => crate::Tensor::vector(vec![0.1; if n.starts_with("pi.0") { 4 } else { 1 }]),
            };
            t.insert(name.clone(), v);
        }
    }
    let bare = FrozenPolicy::from_parts(meta.clone(), &t).unwrap();
    assert!(bare.has_head(Head::Mean));
    assert!(!bare.has_head(Head::Value));
    assert!(bare.action_std().is_none());
    let e = bare.require_head(Head::CostValue).unwrap_err().to_string();
    assert!(
        e.contains("cost critic") && e.contains("c.out.weight"),
        "{e}"
    );
    let mut s = bare.grad_scratch();
    let e = bare
        .critic(&mut s, Head::Value, &[0.0, 0.0], None)
        .unwrap_err();
    assert!(e.to_string().contains("v.out.weight"), "{e}");
    // A value head with the wrong input width: the policy still acts, the head is reported.
    t.insert(
        "v.out.weight".into(),
        crate::Tensor::new(vec![1, 3], vec![1.0; 3]).unwrap(),
    );
    t.insert("v.out.bias".into(), crate::Tensor::vector(vec![0.0]));
    let broken = FrozenPolicy::from_parts(meta, &t).unwrap();
    assert!(broken.act_vec(&[0.1, 0.2]).is_ok());
    let e = broken.require_head(Head::Value).unwrap_err().to_string();
    assert!(e.contains("v.out.weight") && e.contains("[1, 3]"), "{e}");
}

#[test]
fn passes_allocate_nothing_after_the_first() {
    // The scratch's buffers keep their addresses across passes.
    let p = random_policy(9, 3, 2, &[16, 16], Activation::Relu, 5.0);
    let mut s = p.grad_scratch();
    let mut g = [0.0; 3];
    p.mad(&mut s, &[0.1, 0.2, 0.3], &[0.0, 0.0], Some(&mut g))
        .unwrap();
    p.critic(&mut s, Head::Value, &[0.1, 0.2, 0.3], Some(&mut g))
        .unwrap();
    let ptrs: Vec<*const f64> = s
        .heads
        .iter()
        .flat_map(|h| h.acts.iter().map(|a| a.as_ptr()))
        .collect();
    for k in 0..10 {
        let o = [0.1 * k as f64, -0.2, 0.3];
        p.mad(&mut s, &o, &[0.0, 0.0], Some(&mut g)).unwrap();
        p.critic(&mut s, Head::Value, &o, Some(&mut g)).unwrap();
    }
    let after: Vec<*const f64> = s
        .heads
        .iter()
        .flat_map(|h| h.acts.iter().map(|a| a.as_ptr()))
        .collect();
    assert_eq!(ptrs, after);
}

/// The blocked, vectorised column kernel gives the bits of the one-column-at-a-time loop
/// (same sums in the same order), on widths that exercise every remainder and with zero inputs
/// skipped as before.
#[test]
fn column_kernel_is_bit_identical_to_the_sequential_loop() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (len, cols) in [(1, 1), (3, 2), (7, 5), (256, 256), (256, 3), (13, 259)] {
        let w: Vec<f32> = (0..len * cols)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let x: Vec<f64> = (0..cols)
            .map(|_| {
                if rng.random_bool(0.4) {
                    0.0
                } else {
                    rng.random_range(-2.0..2.0)
                }
            })
            .collect();
        let y0: Vec<f64> = (0..len).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut expected = y0.clone();
        for (j, &xj) in x.iter().enumerate() {
            if xj != 0.0 {
                for (i, yi) in expected.iter_mut().enumerate() {
                    *yi += f64::from(w[j * len + i]) * xj;
                }
            }
        }
        let mut fast = y0.clone();
        axpy_columns(&mut fast, &w, len, &x);
        let mut portable = y0;
        axpy_columns_portable(&mut portable, &w, len, &x);
        let bits = |v: &[f64]| v.iter().map(|z| z.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast), bits(&expected), "len {len} cols {cols}");
        assert_eq!(bits(&portable), bits(&expected), "len {len} cols {cols}");
    }
}
