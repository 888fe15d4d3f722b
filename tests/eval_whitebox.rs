//! `radar eval --attack pgd|pgd_critic|pgd_cost|es[:FILE]` end to end: the attacks hurt a
//! fixed victim more than their baselines, and bad inputs are clean errors.

#![allow(
    clippy::unwrap_used,
    reason = "tests: a failed unwrap is a failed test"
)]

mod common;

use std::path::{Path, PathBuf};

use common::{assert_clean_failure, fresh, radar, stderr, train_tiny_policy};
use radar_policy_runtime::{Activation, Tensor, TensorMap, linear_policy, save};

fn put(t: &mut TensorMap, name: &str, rows: usize, cols: usize, w: Vec<f32>, b: Vec<f32>) {
    t.insert(
        format!("{name}.weight"),
        Tensor::new(vec![rows, cols], w).unwrap(),
    );
    t.insert(format!("{name}.bias"), Tensor::vector(b));
}

/// A fixed lane-keeping victim: the linear controller a = −(0.08 e_y + e_ψ) (mean return ≈ 199.6
/// nominally) with a value network V = 150 − 20|e_y| − 100|e_ψ|, written as a frozen policy.
fn fixed_victim(name: &str) -> PathBuf {
    let dir = fresh(name);
    let (mut meta, mut t) = linear_policy(
        "lane_keeping",
        "linear",
        Tensor::new(vec![1, 3], vec![-0.08, -1.0, 0.0]).unwrap(),
        vec![0.0],
        Activation::Identity,
        100.0,
        (&[-0.5], &[0.5]),
    );
    meta.commit = "0".into();
    t.insert("pi.log_std".into(), Tensor::vector(vec![0.1f32.ln()]));
    let abs = vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0];
    put(&mut t, "v.0", 4, 3, abs, vec![0.0; 4]);
    put(
        &mut t,
        "v.out",
        1,
        4,
        vec![-20.0, -20.0, -100.0, -100.0],
        vec![150.0],
    );
    save(&dir, &meta, &t).unwrap();
    dir
}

fn eval_json(policy: &Path, args: &[&str], name: &str) -> serde_json::Value {
    let out = fresh(name);
    let mut all = vec![
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--episodes",
        "10",
        "--seed",
        "5",
        "--json",
        out.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let o = radar(&all);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

fn ret(v: &serde_json::Value) -> f64 {
    v["return_mean"].as_f64().unwrap()
}

#[test]
fn pgd_hurts_more_than_random_and_es_more_than_nothing() {
    let victim = fixed_victim("wb-fixed-victim");
    let none = eval_json(&victim, &["--attack", "none"], "wb-none.json");
    let random = eval_json(&victim, &["--attack", "random"], "wb-random.json");
    let pgd = eval_json(&victim, &["--attack", "pgd"], "wb-pgd.json");
    assert_eq!(pgd["attack"], "pgd");
    assert_eq!(pgd["target"], "actuator");
    assert_eq!(pgd["episodes"], 10);
    assert_eq!(pgd["episode_returns"].as_array().unwrap().len(), 10);
    assert!(
        ret(&pgd) < ret(&random) - 1.0 && ret(&random) <= ret(&none),
        "pgd {} random {} none {}",
        ret(&pgd),
        ret(&random),
        ret(&none)
    );
    // The sensor target, MAD at a larger bound.
    let args = ["--target", "sensor", "--epsilon", "0.5"];
    let random_s = eval_json(
        &victim,
        &[&args[..], &["--attack", "random"]].concat(),
        "wb-random-s.json",
    );
    let pgd_s = eval_json(
        &victim,
        &[&args[..], &["--attack", "pgd"]].concat(),
        "wb-pgd-s.json",
    );
    assert!(
        ret(&pgd_s) < ret(&random_s),
        "sensor pgd {} random {}",
        ret(&pgd_s),
        ret(&random_s)
    );
    // ES, saved and reloaded: the same adversary gives the same evaluation.
    let saved = fresh("wb-es.json");
    let es = eval_json(
        &victim,
        &[
            "--attack",
            "es",
            "--corr-len",
            "10",
            "--adversary-steps",
            "30000",
            "--es-save",
            saved.to_str().unwrap(),
        ],
        "wb-es-eval.json",
    );
    assert!(
        ret(&es) < ret(&none) - 1.0,
        "es {} none {}",
        ret(&es),
        ret(&none)
    );
    let spec = format!("es:{}", saved.display());
    let again = eval_json(&victim, &["--attack", &spec], "wb-es-again.json");
    assert_eq!(again["episode_returns"], es["episode_returns"]);
    assert_eq!(again["corr_len"], 10);
}

#[test]
fn trained_policies_have_a_critic_and_bad_inputs_are_clean_errors() {
    let run = train_tiny_policy("wb-tiny", "3");
    let p = run.to_str().unwrap();
    // The trainer exports the value network: pgd_critic runs on both targets.
    for target in ["sensor", "actuator"] {
        let o = radar(&[
            "eval",
            "--policy",
            p,
            "--attack",
            "pgd_critic",
            "--target",
            target,
            "--episodes",
            "2",
        ]);
        assert!(o.status.success(), "{target}: {}", stderr(&o));
    }
    // PPO has no cost critic.
    let o = radar(&[
        "eval",
        "--policy",
        p,
        "--attack",
        "pgd_cost",
        "--episodes",
        "1",
    ]);
    assert_clean_failure(&o, 1, "no usable cost critic");
    let o = radar(&["eval", "--policy", p, "--attack", "pgdx"]);
    assert_clean_failure(&o, 2, "unknown attack `pgdx`");
    let o = radar(&["eval", "--policy", p, "--attack", "pgd", "--epsilon=-0.1"]);
    assert_clean_failure(&o, 1, "epsilon = -0.1");
    let o = radar(&["eval", "--policy", p, "--attack", "es:/nonexistent/es.json"]);
    assert_clean_failure(&o, 1, "/nonexistent/es.json");
    // A truncated ES adversary.
    let bad = fresh("wb-truncated-es.json");
    std::fs::write(&bad, "{\"format\": \"radar-es-adversary-v1\", \"env\": ").unwrap();
    let spec = format!("es:{}", bad.display());
    let o = radar(&["eval", "--policy", p, "--attack", &spec]);
    assert_clean_failure(&o, 1, "not an ES adversary");
    // A lane-keeping policy that claims to be a voltage-control one.
    let foreign = fresh("wb-foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("policy.json")).unwrap()).unwrap();
    meta["env"] = "voltage_control".into();
    std::fs::write(foreign.join("policy.json"), meta.to_string()).unwrap();
    std::fs::copy(
        run.join("policy.safetensors"),
        foreign.join("policy.safetensors"),
    )
    .unwrap();
    let o = radar(&[
        "eval",
        "--policy",
        foreign.to_str().unwrap(),
        "--attack",
        "pgd",
        "--episodes",
        "1",
    ]);
    assert_clean_failure(&o, 1, "field `obs_dim` = 3, but voltage_control has 18");
}
