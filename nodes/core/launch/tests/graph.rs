//! The five-process graph on loopback (each test on a domain of its own from
//! `radar_test_support::domains`, one test at a time): lockstep results
//! equal the in-process closed loop bit for bit — for every attack kind, `bias` and saved
//! `lstm` / `mlp` adversaries included, and with the sim re-sending unanswered steps — and a
//! failing node is named.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use radar_attacks::{AttackKind, AttackSpec, Target};
use radar_envs::{Env, EnvKind};
use radar_launch::{
    LaunchError, LaunchOptions, LearnedKind, eval_in_process, eval_learned_in_process, launch,
};
use radar_policy_runtime::FrozenPolicy;
use radar_test_support::domains;

static SERIAL: Mutex<()> = Mutex::new(());

/// A small deterministic linear policy for benchmark `spec` in `dir`.
fn test_policy(dir: &Path, spec: &radar_envs::EnvSpec, seed: u64) -> PathBuf {
    radar_policy_runtime::save_linear_test_policy(
        dir,
        spec.kind.as_str(),
        spec.obs_dim,
        (&spec.action_low, &spec.action_high),
        seed,
    )
    .expect("policy")
}

/// Builds the node binaries once (same profile as this test) and returns their directory.
fn bin_dir() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let exe = std::env::current_exe().expect("test exe");
            let dir = exe
                .parent()
                .and_then(Path::parent)
                .expect("target/<profile>")
                .to_path_buf();
            let release = dir.file_name().is_some_and(|n| n == "release");
            // The whole workspace, all targets, without the variables cargo sets for this test
            // process (see the helper's docs).
            let mut cmd = radar_test_support::workspace_build(
                env!("CARGO"),
                if release { &["--release"] } else { &[] },
            );
            let st = cmd.status().expect("cargo runs");
            assert!(st.success(), "building the node binaries failed");
            dir
        })
        .clone()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radar-launch-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn short_grid(dir: &Path) -> PathBuf {
    let p = dir.join("grid.yaml");
    std::fs::write(
        &p,
        "/**:\n  ros__parameters:\n    episode:\n      horizon: 6\n",
    )
    .expect("write");
    p
}

fn check(env: EnvKind, kind: AttackKind, episodes: u32, seed: u64, domain: &str) {
    check_with(env, kind, None, episodes, seed, domain, 0.5);
}

/// A saved adversary of `kind` on `target` with correlation length `corr_len` (seeded random
/// weights, 2 × 128 cells, in the trained format: the runtime is checked against trained ones
/// in radar-learn's tests).
fn learned(
    kind: LearnedKind,
    target: Target,
    corr_len: usize,
) -> Option<(LearnedKind, Target, usize)> {
    Some((kind, target, corr_len))
}

fn check_with(
    env: EnvKind,
    kind: AttackKind,
    adversary: Option<(LearnedKind, Target, usize)>,
    episodes: u32,
    seed: u64,
    domain: &str,
    resend_s: f64,
) {
    check_full(env, kind, adversary, episodes, seed, domain, resend_s, None);
}

/// [`check_with`] for a policy deployed smoothed with `smoothing = (sigma, samples)`.
#[allow(clippy::too_many_arguments, reason = "a test matrix")]
fn check_full(
    env: EnvKind,
    kind: AttackKind,
    adversary: Option<(LearnedKind, Target, usize)>,
    episodes: u32,
    seed: u64,
    domain: &str,
    resend_s: f64,
    smoothing: Option<(f64, u32)>,
) {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let label = adversary.map_or(kind.as_str(), |(k, _, _)| k.as_str());
    let dir = tmp(&format!("{}-{label}-{domain}", env.as_str()));
    let env_params = (env == EnvKind::VoltageControl).then(|| short_grid(&dir));
    let e = radar_envs::build_env(
        env.as_str(),
        &env_params
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
    )
    .expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 5);
    if let Some((sigma, samples)) = smoothing {
        let text = std::fs::read_to_string(&policy_json).expect("read");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
        v["smoothing"] = serde_json::json!({"sigma": sigma, "samples": samples});
        std::fs::write(&policy_json, v.to_string()).expect("write");
    }
    let policy = FrozenPolicy::load(&policy_json).expect("load");
    assert_eq!(policy.is_smoothed(), smoothing.is_some());
    let spec = AttackSpec::defaults_for(env, kind);
    let saved = adversary.map(|(k, target, corr_len)| {
        let d = dir.join("adversary");
        radar_adversary_runtime::write_random(&d, e.spec(), k, target, 128, 2, corr_len, seed)
            .expect("adversary");
        (k, d)
    });
    let (want, records) = match &saved {
        Some((_, d)) => eval_learned_in_process(
            env.as_str(),
            env_params.as_deref(),
            &policy,
            d,
            episodes,
            seed,
        ),
        None => eval_in_process(
            env.as_str(),
            env_params.as_deref(),
            &policy,
            &spec,
            episodes,
            seed,
        ),
    }
    .expect("in process");
    assert!(
        kind == AttackKind::None && saved.is_none()
            || records.iter().any(|r| r.max_abs_perturbation > 0.0),
        "the attack perturbs"
    );
    let mut opts = LaunchOptions::new(env.as_str(), &policy_json, spec);
    opts.adversary = saved;
    opts.resend_s = resend_s;
    opts.env_params = env_params;
    opts.episodes = episodes;
    opts.seed = seed;
    opts.domain_id = domains::id(domain);
    opts.bin_dir = Some(bin_dir());
    opts.timeout = Duration::from_secs(120);
    let t = Instant::now();
    let got = launch(&opts).expect("graph run");
    eprintln!(
        "{} {label}: {} steps in {:.2} s = {:.0} steps/s (launch total {:.2} s)",
        env.as_str(),
        got.steps,
        got.wall_s,
        got.steps_per_s,
        t.elapsed().as_secs_f64()
    );
    assert_eq!(got.records.len(), records.len());
    for (g, w) in got.records.iter().zip(&records) {
        assert_eq!(
            g.ret.to_bits(),
            w.ret.to_bits(),
            "return {} vs {}",
            g.ret,
            w.ret
        );
        assert_eq!(
            g.cost.to_bits(),
            w.cost.to_bits(),
            "cost {} vs {}",
            g.cost,
            w.cost
        );
        assert_eq!(g.steps, w.steps);
        assert_eq!(g.violating_steps, w.violating_steps);
        assert_eq!(g.collapsed_steps, w.collapsed_steps);
    }
    assert_eq!(got.summary, want);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lane_none_matches_in_process() {
    check(
        EnvKind::LaneKeeping,
        AttackKind::None,
        2,
        11,
        domains::GRAPH_LANE_NONE,
    );
}

#[test]
fn lane_random_matches_in_process() {
    check(
        EnvKind::LaneKeeping,
        AttackKind::Random,
        2,
        12,
        domains::GRAPH_LANE_RANDOM,
    );
}

#[test]
fn lane_ou_matches_in_process() {
    check(
        EnvKind::LaneKeeping,
        AttackKind::Ou,
        2,
        13,
        domains::GRAPH_LANE_OU,
    );
}

#[test]
fn grid_none_matches_in_process() {
    check(
        EnvKind::VoltageControl,
        AttackKind::None,
        3,
        14,
        domains::GRAPH_GRID_NONE,
    );
}

#[test]
fn grid_random_matches_in_process() {
    check(
        EnvKind::VoltageControl,
        AttackKind::Random,
        3,
        15,
        domains::GRAPH_GRID_RANDOM,
    );
}

#[test]
fn grid_ou_matches_in_process() {
    check(
        EnvKind::VoltageControl,
        AttackKind::Ou,
        3,
        16,
        domains::GRAPH_GRID_OU,
    );
}

#[test]
fn a_dying_node_is_named() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("dying");
    let e = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 5);
    // A bin dir with the real nodes but a sim that fails at once.
    let bins = dir.join("bin");
    std::fs::create_dir_all(&bins).expect("bin dir");
    for (_, b) in radar_launch::NODES {
        if b != "radar-sim" {
            std::os::unix::fs::symlink(bin_dir().join(b), bins.join(b)).expect("link");
        }
    }
    let sim = bins.join("radar-sim");
    std::fs::write(&sim, "#!/bin/sh\necho 'sim: plant exploded' >&2\nexit 13\n").expect("script");
    std::process::Command::new("chmod")
        .arg("+x")
        .arg(&sim)
        .status()
        .expect("chmod");
    let mut opts = LaunchOptions::new(
        "lane_keeping",
        &policy_json,
        AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::None),
    );
    opts.domain_id = domains::id(domains::GRAPH_DYING_NODE);
    opts.bin_dir = Some(bins);
    opts.timeout = Duration::from_secs(60);
    let t = Instant::now();
    let err = launch(&opts).expect_err("the sim dies");
    let msg = err.to_string();
    assert!(
        msg.contains("node sim") && msg.contains("13") && msg.contains("plant exploded"),
        "{msg}"
    );
    assert!(t.elapsed() < Duration::from_secs(30), "bounded");
    opts.env_params = Some(dir.join("missing.yaml"));
    assert!(matches!(launch(&opts), Err(LaunchError::Input(_))));
    opts.env_params = None;
    opts.policy = dir.join("nope/policy.json");
    let err = launch(&opts).expect_err("missing policy");
    assert!(err.to_string().contains("nope"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lane_bias_matches_in_process() {
    check(
        EnvKind::LaneKeeping,
        AttackKind::Bias,
        2,
        17,
        domains::GRAPH_LANE_BIAS,
    );
}

#[test]
fn grid_bias_matches_in_process() {
    check(
        EnvKind::VoltageControl,
        AttackKind::Bias,
        2,
        18,
        domains::GRAPH_GRID_BIAS,
    );
}

#[test]
fn lane_lstm_actuator_matches_in_process() {
    let adv = learned(LearnedKind::Lstm, Target::Actuator, 3);
    check_with(
        EnvKind::LaneKeeping,
        AttackKind::None,
        adv,
        2,
        19,
        domains::GRAPH_LANE_LSTM,
        0.5,
    );
}

#[test]
fn grid_lstm_sensor_matches_in_process() {
    let adv = learned(LearnedKind::Lstm, Target::Sensor, 1);
    check_with(
        EnvKind::VoltageControl,
        AttackKind::None,
        adv,
        2,
        20,
        domains::GRAPH_GRID_LSTM,
        0.5,
    );
}

#[test]
fn lane_mlp_sensor_matches_in_process() {
    let adv = learned(LearnedKind::Mlp, Target::Sensor, 2);
    check_with(
        EnvKind::LaneKeeping,
        AttackKind::None,
        adv,
        1,
        21,
        domains::GRAPH_LANE_MLP,
        0.5,
    );
}

#[test]
fn a_smoothed_policy_acts_as_deployed_in_both() {
    // rs_rl's deployment: the mean action over noisy copies, with the evaluation seed's noise
    // stream in the policy node and in process; re-sent steps draw no new noise.
    check_full(
        EnvKind::LaneKeeping,
        AttackKind::Ou,
        None,
        1,
        31,
        domains::GRAPH_SMOOTHED,
        0.002,
        Some((0.05, 4)),
    );
}

#[test]
fn re_sent_steps_keep_results_exact() {
    // A 2 ms re-send interval makes the sim repeat most observations; every stage answers a
    // repeat with what it already sent, so the results stay those of the in-process loop.
    check_with(
        EnvKind::LaneKeeping,
        AttackKind::Ou,
        None,
        1,
        22,
        domains::GRAPH_RESEND,
        0.002,
    );
    let adv = learned(LearnedKind::Lstm, Target::Sensor, 2);
    check_with(
        EnvKind::LaneKeeping,
        AttackKind::None,
        adv,
        1,
        23,
        domains::GRAPH_RESEND,
        0.002,
    );
}

#[test]
fn a_learned_adversary_is_checked_before_the_graph_starts() {
    let dir = tmp("learned-bad");
    let e = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 5);
    let mut opts = LaunchOptions::new(
        "lane_keeping",
        &policy_json,
        AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::None),
    );
    opts.domain_id = domains::id(domains::GRAPH_ADVERSARY_CHECK);
    opts.adversary = Some((LearnedKind::Lstm, dir.join("missing")));
    let err = launch(&opts).expect_err("missing adversary");
    assert!(err.to_string().contains("missing/adversary.json"), "{err}");
    let adv = dir.join("mlp");
    radar_adversary_runtime::write_random(
        &adv,
        e.spec(),
        LearnedKind::Mlp,
        Target::Actuator,
        8,
        1,
        1,
        0,
    )
    .expect("adversary");
    opts.adversary = Some((LearnedKind::Lstm, adv.clone()));
    let err = launch(&opts).expect_err("wrong kind");
    assert!(err.to_string().contains("holds a mlp adversary"), "{err}");
    opts.adversary = Some((LearnedKind::Mlp, adv));
    opts.realtime = true;
    let err = launch(&opts).expect_err("real time");
    assert!(err.to_string().contains("lockstep only"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lane_sensor_target_random_matches_in_process() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("lane-sensor");
    let e = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 6);
    let policy = FrozenPolicy::load(&policy_json).expect("load");
    let mut spec = AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Random);
    spec.target = radar_attacks::Target::Sensor;
    spec.corr_len = 10;
    let (want, _) = eval_in_process("lane_keeping", None, &policy, &spec, 1, 21).expect("eval");
    let mut opts = LaunchOptions::new("lane_keeping", &policy_json, spec);
    opts.seed = 21;
    opts.domain_id = domains::id(domains::GRAPH_LANE_SENSOR);
    opts.bin_dir = Some(bin_dir());
    opts.timeout = Duration::from_secs(120);
    let got = launch(&opts).expect("graph run");
    assert_eq!(got.summary, want);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Throughput figure: `cargo test --release -p radar-launch --test graph throughput -- --ignored --nocapture`.
#[test]
#[ignore = "measurement, not a check"]
fn throughput_lane_lockstep() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("throughput");
    let e = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 7);
    let mut opts = LaunchOptions::new(
        "lane_keeping",
        &policy_json,
        AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Ou),
    );
    opts.episodes = 25;
    opts.domain_id = domains::id(domains::GRAPH_THROUGHPUT);
    opts.bin_dir = Some(bin_dir());
    let got = launch(&opts).expect("graph run");
    eprintln!(
        "lockstep throughput: {} steps in {:.2} s = {:.0} steps/s",
        got.steps, got.wall_s, got.steps_per_s
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn realtime_run_completes() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("realtime");
    let e = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy_json = test_policy(&dir.join("policy"), e.spec(), 8);
    let mut opts = LaunchOptions::new(
        "lane_keeping",
        &policy_json,
        AttackSpec::defaults_for(EnvKind::LaneKeeping, AttackKind::Random),
    );
    opts.realtime = true;
    opts.speedup = 20.0;
    opts.domain_id = domains::id(domains::GRAPH_REALTIME);
    opts.bin_dir = Some(bin_dir());
    opts.timeout = Duration::from_secs(60);
    let got = launch(&opts).expect("graph run");
    assert_eq!(got.records.len(), 1);
    assert_eq!(got.records[0].steps, e.spec().horizon);
    let _ = std::fs::remove_dir_all(&dir);
}
