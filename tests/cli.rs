//! The command-line interfaces of SPEC §5 that outside tools call, run as a user would: the
//! built binary, files in and out, exit codes and messages.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use common::*;

fn csv_rows(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

#[test]
fn sim_rollout_writes_the_reference_trajectory() {
    for (env, dir, stem) in [
        ("lane_keeping", "nodes/core/envs/data/lane", "public01"),
        (
            "voltage_control",
            "nodes/core/envs/data/grid/rollouts",
            "public02",
        ),
    ] {
        let out = tmp(&format!("{stem}-{env}.csv"));
        let o = radar(&[
            "sim",
            "rollout",
            "--env",
            env,
            "--scenario",
            &repo(&format!("{dir}/{stem}.json")),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let got = std::fs::read_to_string(&out).unwrap();
        let expected =
            std::fs::read_to_string(repo(&format!("{dir}/{stem}.expected.csv"))).unwrap();
        assert_eq!(got.lines().next(), expected.lines().next(), "header");
        for (a, b) in csv_rows(&got).iter().zip(csv_rows(&expected)) {
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() / y.abs().max(1.0) <= 1e-6,
                    "{env}: {x} vs {y}"
                );
            }
        }
    }
}

#[test]
fn sim_rollout_takes_a_params_file() {
    let out = tmp("params.csv");
    let o = radar(&[
        "sim",
        "rollout",
        "--env",
        "lane_keeping",
        "--scenario",
        &repo("nodes/core/envs/data/lane/public00.json"),
        "--params",
        &repo("params/lane_keeping.yaml"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bad = radar(&[
        "sim",
        "rollout",
        "--env",
        "lane_keeping",
        "--scenario",
        &repo("nodes/core/envs/data/lane/public00.json"),
        "--params",
        &repo("params/tests/invalid-lane-negative-mass.yaml"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_clean_failure(&bad, 1, "vehicle.mass_kg = -1573");
}

#[test]
fn grid_solve_matches_the_pandapower_reference() {
    let input = repo("nodes/core/powerflow/data/reference_public.json");
    let out = tmp("solutions.json");
    let o = radar(&[
        "grid",
        "solve",
        "--input",
        &input,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got: serde_json::Value = read_json(&out);
    let reference: serde_json::Value = read_json(&input);
    let got = got["cases"].as_array().unwrap();
    let reference = reference["cases"].as_array().unwrap();
    assert_eq!(got.len(), reference.len());
    for (g, r) in got.iter().zip(reference) {
        assert_eq!(g["id"], r["id"]);
        assert_eq!(g["converged"], true);
        for (key, tol) in [("vm_pu", 1e-6), ("va_deg", 1e-4)] {
            let a = g[key].as_array().unwrap();
            let b = r["outputs"][key].as_array().unwrap();
            assert_eq!(a.len(), 14);
            for (x, y) in a.iter().zip(b) {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!((x - y).abs() <= tol, "{} {key}: {x} vs {y}", g["id"]);
            }
        }
        assert_eq!(g["qg_mvar"].as_array().unwrap().len(), 6);
    }
}

#[test]
fn bad_input_is_a_clear_error_and_never_a_panic() {
    let out = tmp("never-written.csv");
    let outs = out.to_str().unwrap();
    let write = |name: &str, text: &str| {
        let p = tmp(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let malformed = write("malformed.json", "{\"init\": ");
    let short_action = write(
        "nan.json",
        r#"{"init": {"e_y":0,"e_psi":0,"v_x":20,"v_y":0,"r":0,"delta":0}, "actions": [0.1, "NaN"]}"#,
    );
    let short_case = write(
        "short-case.json",
        r#"{"cases": [{"id": "c0", "enforce_q_lims": true, "inputs": {"pd_mw": [1,2,3], "qd_mvar": [0,0,0,0,0,0,0,0,0,0,0,0,0,0], "pg_mw": [0,0,0,0,0,0], "vg_pu": [1,1,1,1,1,1]}}]}"#,
    );
    let wrong_len = write(
        "wrong-len.json",
        r#"{"profile": "realistic_000_d01.csv", "setpoints": [[1.0, 1.0]]}"#,
    );
    assert_clean_failure(
        &radar(&[
            "sim",
            "rollout",
            "--env",
            "lane_keeping",
            "--scenario",
            &malformed,
            "--out",
            outs,
        ]),
        1,
        "malformed.json",
    );
    assert_clean_failure(
        &radar(&[
            "sim",
            "rollout",
            "--env",
            "lane_keeping",
            "--scenario",
            &short_action,
            "--out",
            outs,
        ]),
        1,
        "actions",
    );
    assert_clean_failure(
        &radar(&[
            "sim",
            "rollout",
            "--env",
            "voltage_control",
            "--scenario",
            &wrong_len,
            "--out",
            outs,
        ]),
        1,
        "expected 6 values, got 2",
    );
    assert_clean_failure(
        &radar(&[
            "sim",
            "rollout",
            "--env",
            "bicycle",
            "--scenario",
            &malformed,
            "--out",
            outs,
        ]),
        2,
        "unknown environment `bicycle`",
    );
    assert_clean_failure(
        &radar(&[
            "sim",
            "rollout",
            "--env",
            "lane_keeping",
            "--scenario",
            "/no/such/file.json",
            "--out",
            outs,
        ]),
        1,
        "/no/such/file.json",
    );
    assert_clean_failure(
        &radar(&["grid", "solve", "--input", &short_case, "--out", outs]),
        1,
        "pd_mw",
    );
    assert!(
        !out.exists(),
        "a failed command must not leave an output file"
    );
}

#[test]
fn a_failed_run_keeps_the_previous_output() {
    let out = tmp("kept.csv");
    std::fs::write(&out, "previous result\n").unwrap();
    let bad = tmp("bad-scenario.json");
    std::fs::write(&bad, "[1, 2").unwrap();
    let o = radar(&[
        "sim",
        "rollout",
        "--env",
        "lane_keeping",
        "--scenario",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "previous result\n");
}

#[test]
fn demo_runs_both_benchmarks_under_every_attack() {
    let json = tmp("demo.json");
    let o = radar(&[
        "demo",
        "--builtin",
        "--episodes",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = read_json(&json);
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 8);
    for r in rows {
        assert!(r["return_mean"].as_f64().unwrap().is_finite());
        assert_eq!(r["episodes"], 1);
    }
}

#[test]
fn train_writes_policy_summary_and_checkpoint_and_refuses_to_overwrite() {
    let out = tmp("train-run");
    let bag = tmp("train-bag");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&bag);
    let outs = out.to_str().unwrap();
    let bag_s = bag.to_str().unwrap();
    let args = [
        "train",
        "--env",
        "lane_keeping",
        "--method",
        "ppo_lag",
        "--steps",
        "2048",
        "--seed",
        "7",
        "-p",
        "hidden=[32, 32]",
        "-p",
        "epochs=2",
        "-p",
        "eval_episodes=2",
        "--quiet",
        "--out",
        outs,
        "--record",
        bag_s,
    ];
    let o = radar(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "policy.json",
        "policy.safetensors",
        "summary.json",
        "training.csv",
        "checkpoint/checkpoint.json",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let csv = std::fs::read_to_string(out.join("training.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for col in [
        "mean_return",
        "mean_cost",
        "beta",
        "jc",
        "adversary_mean_reward",
        "adversary_std",
    ] {
        assert!(
            header.contains(&col),
            "training.csv lacks {col}: {header:?}"
        );
    }
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.split(',').count() == header.len())
    );
    let summary: serde_json::Value = read_json(out.join("summary.json"));
    for key in [
        "steps",
        "wall_seconds",
        "steps_per_second",
        "peak_rss_bytes",
        "nominal_return_mean",
        "nominal_cost_mean",
    ] {
        assert!(
            summary[key].is_number(),
            "summary.json lacks {key}: {summary}"
        );
    }
    assert_eq!(summary["steps"], 2048);
    assert!(summary["peak_rss_bytes"].as_u64().unwrap() > 0);
    let info = radar(&["policy", "info", outs]);
    assert!(info.status.success(), "{}", stderr(&info));
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("radar-policy-v1")
            && text.contains("ppo_lag")
            && text.contains("pi.mean.weight"),
        "{text}"
    );
    let info = radar(&["bag", "info", bag_s, "--json"]);
    assert!(info.status.success(), "{}", stderr(&info));
    let echo = radar(&["bag", "echo", bag_s, "/radar/training/stats"]);
    assert!(echo.status.success(), "{}", stderr(&echo));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&echo.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1, "one update, one TrainingStats message");
    assert_eq!(lines[0]["message"]["method"], "ppo_lag");
    assert_eq!(lines[0]["message"]["steps"], 2048);
    let before = std::fs::read(out.join("policy.safetensors")).unwrap();
    assert_clean_failure(&radar(&args), 1, "already holds a trained policy");
    assert_eq!(
        std::fs::read(out.join("policy.safetensors")).unwrap(),
        before
    );
}

#[test]
fn train_rejects_bad_arguments_clearly() {
    let out = tmp("train-bad");
    let outs = out.to_str().unwrap();
    assert_clean_failure(
        &radar(&[
            "train",
            "--env",
            "lane_keeping",
            "--method",
            "sac",
            "--out",
            outs,
        ]),
        2,
        "unknown method `sac`",
    );
    assert_clean_failure(
        &radar(&[
            "train",
            "--env",
            "lane_keeping",
            "--method",
            "ppo",
            "-p",
            "learning_rate=1",
            "--out",
            outs,
        ]),
        1,
        "unknown key `learning_rate`",
    );
    assert_clean_failure(
        &radar(&[
            "train",
            "--env",
            "lane_keeping",
            "--method",
            "ppo",
            "-p",
            "gamma=1.5",
            "--out",
            outs,
        ]),
        1,
        "gamma = 1.5",
    );
    let bad_policy = tmp("bad-policy.json");
    std::fs::write(&bad_policy, "{\"format\": \"radar-policy-v1\"").unwrap();
    assert_clean_failure(
        &radar(&["policy", "info", bad_policy.to_str().unwrap()]),
        1,
        "bad-policy.json",
    );
}

#[test]
fn bag_tools_read_the_sample_and_refuse_foreign_files() {
    let sample = repo("bags/sample");
    let o = radar(&["bag", "info", &sample]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("/radar/attack/actuator"));
    let o = radar(&["bag", "echo", &sample, "/radar/attack/actuator", "-n", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 3);
    let o = radar(&["bag", "verify", &sample]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_clean_failure(
        &radar(&["bag", "echo", &sample, "/no/such/topic"]),
        1,
        "/no/such/topic",
    );
    let foreign = tmp("foreign.mcap");
    std::fs::write(&foreign, b"not a bag at all").unwrap();
    assert_clean_failure(
        &radar(&["bag", "info", foreign.to_str().unwrap()]),
        1,
        "not an MCAP file",
    );
}

/// SPEC §5.1: with the same seed, `radar launch` (five processes over DDS, lockstep) gives
/// exactly the in-process `radar eval` result.
#[test]
fn launch_through_the_graph_equals_eval_in_process() {
    let bin_dir = build_node_binaries();
    let run = train_tiny_policy("launch-policy", "1");
    let policy = run.join("policy.json");
    let (eval_json, launch_json) = (tmp("eval.json"), tmp("launch.json"));
    let common = [
        "--attack",
        "random",
        "--corr-len",
        "5",
        "--episodes",
        "2",
        "--seed",
        "9",
    ];
    let mut eval_args = vec![
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--json",
        eval_json.to_str().unwrap(),
    ];
    eval_args.extend(common);
    let o = radar(&eval_args);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut launch_args = vec![
        "launch",
        "--env",
        "lane_keeping",
        "--policy",
        policy.to_str().unwrap(),
        "--json",
        launch_json.to_str().unwrap(),
        "--bin-dir",
        &bin_dir,
        "--timeout",
        "120",
    ];
    launch_args.extend(common);
    let o = radar_on(radar_test_support::domains::CLI_LAUNCH, &launch_args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = read_json(&eval_json);
    let l: serde_json::Value = read_json(&launch_json);
    let graph: Vec<f64> = l["episode_returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let local: Vec<f64> = e["episode_returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(graph.len(), 2);
    assert_eq!(
        graph, local,
        "graph and in-process returns must be bit-identical"
    );
    // The same keys in the same places: every metric and per-episode list of eval's report
    // is in launch's, with the same value.
    for key in e.as_object().unwrap().keys() {
        if ["policy", "attack"].contains(&key.as_str()) {
            continue;
        }
        assert_eq!(
            l[key], e[key],
            "`{key}` differs between eval --json and launch --json"
        );
    }
}

#[test]
fn attack_train_then_eval_with_the_learned_adversary() {
    let run = train_tiny_policy("victim", "1");
    let adv = tmp("adversary");
    let _ = std::fs::remove_dir_all(&adv);
    let o = radar(&[
        "attack",
        "train",
        "--victim",
        run.to_str().unwrap(),
        "--steps",
        "2048",
        "--corr-len",
        "10",
        "-p",
        "adversary.hidden=16",
        "--out",
        adv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(adv.join("adversary.json").exists() && adv.join("adversary.safetensors").exists());
    let out = tmp("eval-lstm.json");
    let spec = format!("lstm:{}", adv.display());
    let o = radar(&[
        "eval",
        "--policy",
        run.to_str().unwrap(),
        "--attack",
        &spec,
        "--episodes",
        "2",
        "--json",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = read_json(&out);
    assert_eq!(report["episodes"], 2);
    assert_eq!(report["corr_len"], 10);
    assert_eq!(report["target"], "actuator");
    // Per-episode returns and costs, as every other evaluation reports them.
    let returns: Vec<f64> = report["episode_returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(returns.len(), 2);
    let mean = returns.iter().sum::<f64>() / 2.0;
    assert!((mean - report["return_mean"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(report["episode_costs"].as_array().unwrap().len(), 2);
    for key in [
        "return_mean",
        "return_std",
        "return_min",
        "cost_mean",
        "episodic_violation_rate",
        "per_step_violation_rate",
    ] {
        assert!(report[key].is_number(), "{key} missing: {report}");
    }
    std::fs::write(adv.join("adversary.safetensors"), b"truncated").unwrap();
    assert_clean_failure(
        &radar(&[
            "eval",
            "--policy",
            run.to_str().unwrap(),
            "--attack",
            &spec,
            "--episodes",
            "1",
        ]),
        1,
        "adversary",
    );
    assert_clean_failure(
        &radar(&["eval", "--policy", run.to_str().unwrap(), "--attack", "gru"]),
        2,
        "gru",
    );
    assert_clean_failure(
        &radar(&[
            "eval",
            "--policy",
            run.to_str().unwrap(),
            "--attack",
            "ou",
            "--epsilon=-1",
        ]),
        1,
        "epsilon = -1",
    );
}

/// `--adversary-restarts K`: `radar attack train` keeps the strongest of K fresh adversaries and
/// writes every restart's score to DIR/selection.json; `radar eval` records the same in its
/// JSON; restarts of anything but a fresh learned adversary, or fewer than one, are errors.
#[test]
fn adversary_restarts_keep_the_strongest_and_say_which() {
    let run = train_tiny_policy("victim-restarts", "1");
    let r = run.to_str().unwrap();
    let adv = tmp("adversary-restarts");
    let _ = std::fs::remove_dir_all(&adv);
    let tiny = ["--steps", "1024", "-p", "adversary.hidden=16"];
    let mut args = vec![
        "attack",
        "train",
        "--victim",
        r,
        "--adversary-restarts",
        "2",
    ];
    args.extend(tiny);
    args.extend(["--selection-episodes", "2", "--out", adv.to_str().unwrap()]);
    let o = radar(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let sel: serde_json::Value = read_json(adv.join("selection.json"));
    let scores = sel["scores"].as_array().unwrap();
    assert_eq!(scores.len(), 2, "{sel}");
    assert_eq!(scores[0]["seed"], 1, "restart 0 is the seed itself: {sel}");
    let kept = sel["kept"].as_u64().unwrap() as usize;
    let mean = |i: usize| scores[i]["return_mean"].as_f64().unwrap();
    assert!(mean(kept) <= mean(1 - kept), "kept the lower mean: {sel}");
    assert!(stderr(&o).contains(&format!("kept restart {}/2", kept + 1)));

    let json = tmp("eval-restarts.json");
    let o = radar(&[
        "eval",
        "--policy",
        r,
        "--attack",
        "mlp",
        "--adversary-steps",
        "1024",
        "--adversary-restarts",
        "2",
        "--selection-episodes",
        "1",
        "--episodes",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = read_json(&json);
    assert_eq!(
        report["adversary_selection"]["scores"]
            .as_array()
            .unwrap()
            .len(),
        2
    );

    let eval = |attack: &str, k: &str| {
        radar(&[
            "eval",
            "--policy",
            r,
            "--attack",
            attack,
            "--adversary-restarts",
            k,
        ])
    };
    assert_clean_failure(&eval("bias", "2"), 1, "--adversary-restarts 2");
    let spec = format!("lstm:{}", adv.display());
    assert_clean_failure(&eval(&spec, "3"), 1, "only a fresh learned adversary");
    assert_clean_failure(&eval("lstm", "0"), 2, "--adversary-restarts");
}

/// `radar policy builtin` writes the built-in controllers as frozen policies that any tool
/// takes: evaluated nominally they score what the controllers score (lane ≈ 199.5 of 200,
/// grid ≈ 232 at zero cost), and an existing policy is never overwritten.
#[test]
fn policy_builtin_writes_the_controllers_as_frozen_policies() {
    for (env, floor) in [("lane_keeping", 199.0), ("voltage_control", 225.0)] {
        let dir = tmp(&format!("builtin-{env}"));
        let _ = std::fs::remove_dir_all(&dir);
        let d = dir.to_str().unwrap();
        builtin_policy(env, &dir);
        let json = dir.join("eval.json");
        let o = radar(&[
            "eval",
            "--policy",
            d,
            "--attack",
            "none",
            "--episodes",
            "3",
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let r: serde_json::Value = read_json(&json);
        let s = r.get("summary").unwrap_or(&r);
        let ret = s["return_mean"].as_f64().unwrap();
        assert!(ret > floor, "{env}: built-in policy returns {ret}");
        assert_eq!(s["cost_mean"].as_f64().unwrap(), 0.0, "{env}");
        let o = radar(&["policy", "builtin", "--env", env, "--out", d]);
        assert!(!o.status.success());
        assert!(
            stderr(&o).contains("already holds a policy"),
            "{}",
            stderr(&o)
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn eval_refuses_a_policy_that_does_not_fit_its_benchmark_before_any_work() {
    // A "lane_keeping" policy that reads five observations: lane keeping has three.
    let dir = fresh("misfit");
    let policy = radar_policy_runtime::save_linear_test_policy(
        &dir,
        "lane_keeping",
        5,
        (&[-0.5], &[0.5]),
        1,
    )
    .unwrap();
    let json = dir.join("eval.json");
    let o = radar(&[
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--attack",
        "none",
        "--episodes",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_clean_failure(&o, 1, "field `obs_dim` = 5, but lane_keeping has 3");
    assert!(!json.exists());
}

#[test]
fn resume_refuses_another_run_and_a_finished_one() {
    let run = train_tiny_policy("resume-guard", "1");
    assert!(run.join("checkpoint/checkpoint.json").exists());
    let train = |extra: &[&str]| {
        let mut args = vec![
            "train",
            "--env",
            "lane_keeping",
            "--method",
            "ppo",
            "-p",
            "hidden=[16]",
            "-p",
            "eval_episodes=1",
            "--quiet",
            "--resume",
            "--out",
            run.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        radar(&args)
    };
    let before = std::fs::read(run.join("policy.json")).unwrap();
    assert_clean_failure(
        &train(&["--seed", "2", "--steps", "4096", "-p", "epochs=1"]),
        1,
        "written with seed 1, this run has seed 2",
    );
    assert_clean_failure(
        &train(&["--seed", "1", "--steps", "4096", "-p", "epochs=2"]),
        1,
        "differ at `epochs`: 1 in the checkpoint, 2 in this run",
    );
    assert_clean_failure(
        &train(&["--seed", "1", "--steps", "2048", "-p", "epochs=1"]),
        1,
        "the run is finished (2048 of 2048 steps)",
    );
    assert_eq!(
        std::fs::read(run.join("policy.json")).unwrap(),
        before,
        "a refused resume must not touch the run"
    );
}

#[test]
fn output_paths_are_checked_before_the_work() {
    // The messages are the up-front check's: after the work, the write itself would fail
    // with "cannot write".
    let run = train_tiny_policy("outputs-first", "1");
    let o = radar(&[
        "eval",
        "--policy",
        run.to_str().unwrap(),
        "--attack",
        "none",
        "--episodes",
        "50",
        "--json",
        "/nonexistent-radar-dir/eval.json",
    ]);
    assert_clean_failure(&o, 1, "--json /nonexistent-radar-dir/eval.json");
    assert!(stderr(&o).contains("does not exist"), "{}", stderr(&o));
    let file = tmp("outputs-first-file");
    std::fs::write(&file, b"x").unwrap();
    let o = radar(&[
        "attack",
        "train",
        "--victim",
        run.to_str().unwrap(),
        "--steps",
        "1000000",
        "--out",
        file.to_str().unwrap(),
    ]);
    assert_clean_failure(&o, 1, "exists and is not a directory");
}
