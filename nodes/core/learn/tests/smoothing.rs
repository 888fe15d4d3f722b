//! rs_rl: trained with observation noise, exported as the smoothed policy, and its certified
//! radius holds: inside it no smoothed action component moves by more than the tolerance
//! (checked on samples, with common random numbers), and on a step-like policy the bound is
//! nearly tight, so a radius that overstated the certificate would fail here.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

use radar_envs::EnvKind;
use radar_learn::config::{Method, TrainConfig};
use radar_learn::smoothing::certificate;
use radar_learn::{EnvParams, Trainer};
use radar_policy_runtime::{Activation, FrozenPolicy, Tensor, linear_policy};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Paired Monte-Carlo estimate of ā(o + δ) − ā(o) per component with `n` shared noise draws:
/// (mean, standard error).
fn paired_difference(
    p: &FrozenPolicy,
    o: &[f64],
    delta: &[f64],
    sigma: f64,
    n: usize,
    seed: u64,
) -> Vec<(f64, f64)> {
    let ad = p.act_dim();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut sum, mut sq) = (vec![0.0; ad], vec![0.0; ad]);
    for _ in 0..n {
        let e: Vec<f64> = (0..o.len())
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        let x: Vec<f64> = o.iter().zip(&e).map(|(o, e)| o + sigma * e).collect();
        let y: Vec<f64> = x.iter().zip(delta).map(|(x, d)| x + d).collect();
        let (a, b) = (p.act_vec(&x).unwrap(), p.act_vec(&y).unwrap());
        for k in 0..ad {
            let d = b[k] - a[k];
            sum[k] += d;
            sq[k] += d * d;
        }
    }
    (0..ad)
        .map(|k| {
            let m = sum[k] / n as f64;
            let var = (sq[k] / n as f64 - m * m).max(0.0);
            (m, (var / n as f64).sqrt())
        })
        .collect()
}

fn unit(v: Vec<f64>) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.into_iter().map(|x| x / n).collect()
}

#[test]
fn rs_rl_exports_the_smoothed_policy_and_its_radius_holds() {
    let cfg = TrainConfig {
        total_steps: 4 * 2048,
        hidden: vec![64, 64],
        epochs: 4,
        ..TrainConfig::for_method(Method::RsRl)
    };
    let mut t = Trainer::new(cfg, EnvParams::defaults(EnvKind::LaneKeeping), 3).unwrap();
    while !t.done() {
        t.update().unwrap();
    }
    // The nominal evaluation runs the deployed (smoothed) policy, reproducibly.
    let (e1, e2) = (t.evaluate(2).unwrap(), t.evaluate(2).unwrap());
    assert_eq!(e1.episodes, 2);
    assert_eq!(e1.return_mean, e2.return_mean);
    let cert = t.smoothing_certificate().unwrap();
    let (meta, tensors) = t.frozen("test", serde_json::Value::Null).unwrap();
    let s = meta.smoothing.unwrap();
    assert_eq!((s.sigma, s.samples), (0.1, 100));
    assert_eq!(cert.sigma, s.sigma);
    let p = FrozenPolicy::from_parts(meta.clone(), &tensors).unwrap();
    let range = meta.action_high[0] - meta.action_low[0];
    let bound = cert.tolerance * range;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut worst = 0.0f64;
    for i in 0..12 {
        let o = [
            -1.0 + 2.0 * f64::from(i) / 11.0,
            0.05 * ((i % 3) as f64 - 1.0),
            15.0 + f64::from(i % 5) * 2.5,
        ];
        // A random direction and the lateral-error axis (the policy's most sensitive input).
        for dir in [
            unit((0..3).map(|_| StandardNormal.sample(&mut rng)).collect()),
            vec![1.0, 0.0, 0.0],
        ] {
            let delta: Vec<f64> = dir.iter().map(|d| d * cert.radius).collect();
            for (m, se) in paired_difference(&p, &o, &delta, s.sigma, 4000, i as u64) {
                assert!(
                    m.abs() <= bound + 4.0 * se + 1e-9,
                    "o {o:?}: smoothed action moved {m} (± {se}) > bound {bound}"
                );
                worst = worst.max(m.abs());
            }
        }
    }
    eprintln!("largest move inside the radius: {worst:.4} (bound {bound:.4})");
}

/// A 1-D step-like policy (slope 1000, clipped to [−1, 1]): its smoothed action is ≈ 2Φ(o/σ) − 1,
/// whose slope at 0 equals the Lipschitz constant 2/(σ√(2π)) of the certificate. Moving across
/// the step by the certified radius therefore changes the action by almost exactly τ·(u − l).
#[test]
fn the_bound_is_nearly_tight_on_a_step_policy() {
    let (mut meta, t) = linear_policy(
        "lane_keeping",
        "rs_rl",
        Tensor::new(vec![1, 1], vec![1000.0]).unwrap(),
        vec![0.0],
        Activation::Identity,
        10.0,
        (&[-1.0], &[1.0]),
    );
    meta.seed = 1;
    let p = FrozenPolicy::from_parts(meta, &t).unwrap();
    let sigma = 0.1;
    let cert = certificate(sigma, 100, &[-1.0], &[1.0], 0.1);
    let bound = cert.tolerance * 2.0;
    let o = [-cert.radius / 2.0];
    let (m, se) = paired_difference(&p, &o, &[cert.radius], sigma, 20_000, 1)[0];
    assert!(m <= bound + 4.0 * se, "moved {m} ± {se} > bound {bound}");
    assert!(
        m >= 0.95 * bound,
        "the bound should be nearly tight: {m} vs {bound}"
    );
    // Twice the radius moves the action by more than the tolerance: the radius is not loose
    // by a factor 2.
    let o2 = [-cert.radius];
    let (m2, se2) = paired_difference(&p, &o2, &[2.0 * cert.radius], sigma, 20_000, 2)[0];
    assert!(m2 - 4.0 * se2 > bound, "{m2} ± {se2}");
}
