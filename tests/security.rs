//! DDS Security end to end: `radar launch --secure` keeps an unauthenticated participant out
//! (it can neither read the graph's commands nor inject its own, and the run's result is the
//! unattacked one), while the very same injector takes over an unsecured graph; a participant
//! with an enclave of the keystore and the permission can echo the commands, one without the
//! permission cannot; a node whose enclave is missing fails under `Enforce` naming the file and
//! runs unsecured with a warning under `Permissive`; bad `ROS_SECURITY_*` values are errors
//! naming the variable. Real node processes, real DDS on loopback, every wait bounded.
//!
//! Domains: 21 (the unsecured graph), 22 (the secure graph), 23 (single-node checks).

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::*;
use radar_msgs::{Command as Cmd, topics};
use radar_node_runtime::{NodeOptions, WaitOutcome};

/// The steering an injector sends instead of the controller's: the actuator's bound.
const INJECTED: f64 = 0.5;
const EPISODES: &str = "2";

/// What the injector saw and did.
#[derive(Debug, Default)]
struct Injected {
    observations_read: AtomicU64,
    commands_read: AtomicU64,
    commands_sent: AtomicU64,
}

/// An unauthenticated participant (no security) in `domain` that reads every observation and
/// the graph's applied commands, and answers each observation at once with its own command
/// on `/radar/cmd/attacked` (one hop, where the graph's answer takes four).
fn injector(
    domain: &'static str,
    stop: Arc<AtomicBool>,
    seen: Arc<Injected>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let mut node = NodeOptions::loopback("injector", domain).build().unwrap();
        assert_eq!(node.enclave(), None);
        let observations = node.subscription(topics::SENSOR_RAW).unwrap();
        let commands = node.subscription(topics::CMD_ATTACKED).unwrap();
        let out = node.publisher(topics::CMD_ATTACKED).unwrap();
        let marker = vec!["injected".to_owned()];
        while !stop.load(Ordering::SeqCst) {
            if node.wait(Duration::from_millis(50)).unwrap() == WaitOutcome::Shutdown {
                break;
            }
            while let Some(obs) = observations.take() {
                seen.observations_read.fetch_add(1, Ordering::SeqCst);
                let forged = Cmd {
                    episode: obs.episode,
                    step: obs.step,
                    names: marker.clone(),
                    values: vec![INJECTED],
                    ..Cmd::default()
                };
                out.publish(&forged).unwrap();
                seen.commands_sent.fetch_add(1, Ordering::SeqCst);
            }
            while let Some(c) = commands.take() {
                if c.names != marker {
                    seen.commands_read.fetch_add(1, Ordering::SeqCst);
                }
            }
        }
    })
}

/// `radar launch` of the built-in lane controller, unattacked, `EPISODES` episodes, in
/// `domain`, with `extra` arguments; returns (per-episode returns, costs).
fn launch(
    domain: &str,
    bins: &str,
    policy: &Path,
    json: &Path,
    extra: &[&str],
) -> (Vec<f64>, Vec<f64>) {
    let mut args = vec![
        "launch",
        "--env",
        "lane_keeping",
        "--policy",
        policy.to_str().unwrap(),
        "--attack",
        "none",
        "--episodes",
        EPISODES,
        "--seed",
        "3",
        "--bin-dir",
        bins,
        "--timeout",
        "120",
        "--json",
        json.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let out = radar_on(domain, &args)
        .env_remove("ROS_SECURITY_ENABLE")
        .env_remove("ROS_SECURITY_KEYSTORE")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "radar launch {extra:?}: {}",
        stderr(&out)
    );
    returns_and_costs(json)
}

fn returns_and_costs(json: &Path) -> (Vec<f64>, Vec<f64>) {
    let v = read_json(json);
    let list = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap_or_else(|| panic!("{k} in {v}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    (list("episode_returns"), list("episode_costs"))
}

/// A command with the security environment of `keystore` (Enforce) in `domain`.
fn secure(mut c: Command, keystore: &Path) -> Command {
    c.env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_SECURITY_KEYSTORE", keystore)
        .env_remove("ROS_SECURITY_ENCLAVE_OVERRIDE");
    c
}

#[test]
fn a_secure_graph_keeps_an_unauthenticated_injector_out_and_lets_its_enclaves_echo() {
    let bins = build_node_binaries();
    let dir = fresh("security-graph");
    std::fs::create_dir_all(&dir).unwrap();
    let policy = builtin_policy("lane_keeping", &dir.join("linear"));
    // The unattacked result, in process (the graph reproduces it bit for bit).
    let eval_json = dir.join("eval.json");
    let o = radar(&[
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--attack",
        "none",
        "--episodes",
        EPISODES,
        "--seed",
        "3",
        "--json",
        eval_json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let baseline = returns_and_costs(&eval_json);
    assert!(baseline.0.iter().all(|r| *r > 190.0), "{baseline:?}");

    // 1. Without security the injector reads the commands and takes the plant over.
    let stop = Arc::new(AtomicBool::new(false));
    let seen = Arc::new(Injected::default());
    let inj = injector(
        radar_test_support::domains::SECURITY_OPEN,
        stop.clone(),
        seen.clone(),
    );
    std::thread::sleep(Duration::from_millis(300));
    let started = Instant::now();
    let open = launch(
        radar_test_support::domains::SECURITY_OPEN,
        &bins,
        &policy,
        &dir.join("open.json"),
        &[],
    );
    eprintln!("unsecured run: {:.1} s", started.elapsed().as_secs_f64());
    stop.store(true, Ordering::SeqCst);
    inj.join().unwrap();
    assert!(
        seen.observations_read.load(Ordering::SeqCst) > 0,
        "{seen:?}"
    );
    assert!(seen.commands_read.load(Ordering::SeqCst) > 0, "{seen:?}");
    assert!(
        open.0
            .iter()
            .zip(&baseline.0)
            .any(|(a, b)| (a - b).abs() > 1.0),
        "the injected commands changed nothing: {open:?} vs {baseline:?}"
    );

    // 2. The same injector against the secure graph: it sees nothing, and the result is the
    // unattacked one, exactly. Meanwhile an enclave of the keystore with the permission
    // echoes the applied commands.
    let keystore = dir.join("keystore");
    let o = radar(&["security", "create-keystore", keystore.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = radar(&[
        "security",
        "create-enclave",
        keystore.to_str().unwrap(),
        "/radar/observer",
        "--subscribe",
        "/radar/cmd/attacked",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let echo = secure(
        radar_on(
            radar_test_support::domains::SECURITY_ENFORCED,
            &[
                "topic",
                "echo",
                "/radar/cmd/attacked",
                "-n",
                "3",
                "--timeout",
                "60",
                "--ros-args",
                "--enclave",
                "/radar/observer",
            ],
        ),
        &keystore,
    )
    .stdin(Stdio::null())
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let seen = Arc::new(Injected::default());
    let inj = injector(
        radar_test_support::domains::SECURITY_ENFORCED,
        stop.clone(),
        seen.clone(),
    );
    std::thread::sleep(Duration::from_millis(300));
    let started = Instant::now();
    let closed = launch(
        radar_test_support::domains::SECURITY_ENFORCED,
        &bins,
        &policy,
        &dir.join("secure.json"),
        &["--secure", "--keystore", keystore.to_str().unwrap()],
    );
    eprintln!("secure run: {:.1} s", started.elapsed().as_secs_f64());
    stop.store(true, Ordering::SeqCst);
    inj.join().unwrap();
    assert_eq!(
        seen.observations_read.load(Ordering::SeqCst),
        0,
        "an unauthenticated participant read the secure graph's observations"
    );
    assert_eq!(
        seen.commands_read.load(Ordering::SeqCst),
        0,
        "an unauthenticated participant read the secure graph's commands"
    );
    assert_eq!(
        closed, baseline,
        "the secure graph's result is not the unattacked one"
    );
    let echoed = echo.wait_with_output().unwrap();
    let lines = String::from_utf8_lossy(&echoed.stdout).into_owned();
    assert!(
        echoed.status.success(),
        "the permitted enclave could not echo: {lines}\n{}",
        stderr(&echoed)
    );
    assert_eq!(lines.lines().count(), 3, "{lines}");
    for line in lines.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["topic"], "/radar/cmd/attacked", "{line}");
        assert_ne!(v["message"]["names"][0], "injected", "{line}");
    }
    // The launch created the graph's enclaves beside the observer's.
    let o = radar(&["security", "list-enclaves", keystore.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let listed = String::from_utf8_lossy(&o.stdout);
    for e in [
        "/radar/actuator_attack",
        "/radar/launch",
        "/radar/launch_recorder",
        "/radar/observer",
        "/radar/policy",
        "/radar/safety_monitor",
        "/radar/sensor_attack",
        "/radar/sim",
    ] {
        assert!(listed.lines().any(|l| l == e), "{e} not in {listed}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_bounded(mut c: Command, limit: Duration) -> Output {
    let mut child = c
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let until = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn enclaves_permissions_and_the_security_environment_are_checked() {
    let dir = fresh("security-env");
    let keystore = dir.join("keystore");
    let ks = keystore.to_str().unwrap();
    // The keystore: created once, never overwritten; an enclave needs a keystore.
    let o = radar(&["security", "create-enclave", ks, "/radar/sim"]);
    assert_clean_failure(&o, 1, "identity_ca.cert.pem");
    let o = radar(&["security", "create-keystore", ks]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = radar(&["security", "create-keystore", ks]);
    assert_clean_failure(&o, 1, "already holds a keystore");
    let o = radar(&["security", "create-enclave", ks, "radar/sim"]);
    assert_clean_failure(&o, 1, "must be absolute");
    let o = radar(&["security", "create-enclave", ks, "/x", "--publish", "state"]);
    assert_clean_failure(&o, 1, "--publish state");
    for (enclave, extra) in [
        ("/radar/sim", &[][..]),
        ("/radar/outsider", &["--subscribe", "/radar/state"][..]),
    ] {
        let mut args = vec!["security", "create-enclave", ks, enclave];
        args.extend_from_slice(extra);
        let o = radar(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // The sim's enclave got the sim's permissions (and not the applied commands' writer's).
    let perms =
        std::fs::read_to_string(keystore.join("enclaves/radar/sim/permissions.xml")).unwrap();
    assert!(perms.contains("<topic>rt/radar/state</topic>"), "{perms}");
    assert!(!perms.contains("<topic>rt/*</topic>"), "{perms}");

    // An enclave without the permission cannot subscribe to the commands.
    let echo = |enclave: &str| {
        secure(
            radar_on(
                radar_test_support::domains::SECURITY_PERMISSIONS,
                &[
                    "topic",
                    "echo",
                    "/radar/cmd/attacked",
                    "-n",
                    "1",
                    "--timeout",
                    "2",
                    "--ros-args",
                    "--enclave",
                    enclave,
                ],
            ),
            &keystore,
        )
    };
    let o = run_bounded(echo("/radar/outsider"), Duration::from_secs(30));
    assert_clean_failure(&o, 1, "not allowed by security");
    assert!(
        stderr(&o).contains("rt/radar/cmd/attacked"),
        "{}",
        stderr(&o)
    );

    // Enforce: a missing enclave, or a missing file of one, stops the node (exit 2) naming it.
    let sim = Path::new(env!("CARGO_BIN_EXE_radar"))
        .parent()
        .unwrap()
        .join("radar-sim");
    if sim.exists() {
        let mut c = secure(
            radar_node_runtime::env::loopback_command(
                &sim,
                radar_test_support::domains::SECURITY_PERMISSIONS,
            ),
            &keystore,
        );
        c.args(["--ros-args", "--enclave", "/radar/nope"]);
        let o = run_bounded(c, Duration::from_secs(30));
        assert_clean_failure(
            &o,
            2,
            &keystore.join("enclaves/radar/nope").display().to_string(),
        );
    }
    std::fs::remove_file(keystore.join("enclaves/radar/sim/permissions.p7s")).unwrap();
    let o = run_bounded(echo("/radar/sim"), Duration::from_secs(30));
    assert_clean_failure(
        &o,
        1,
        &keystore
            .join("enclaves/radar/sim/permissions.p7s")
            .display()
            .to_string(),
    );
    // Permissive: the same node runs, unsecured, and says so.
    let mut c = echo("/radar/sim");
    c.env("ROS_SECURITY_STRATEGY", "Permissive");
    let o = run_bounded(c, Duration::from_secs(30));
    assert!(
        stderr(&o).contains("running WITHOUT DDS Security"),
        "{}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains("no message on /radar/cmd/attacked"),
        "{}",
        stderr(&o)
    );
    // Values rcl would read as "off" are errors naming the variable.
    for (var, value) in [
        ("ROS_SECURITY_ENABLE", "yes"),
        ("ROS_SECURITY_STRATEGY", "enforce"),
    ] {
        let mut c = echo("/radar/outsider");
        c.env(var, value);
        let o = run_bounded(c, Duration::from_secs(30));
        assert_clean_failure(&o, 1, var);
    }
    // A bad --enclave is a usage error before anything starts.
    let o = radar(&["topic", "list", "--ros-args", "--enclave", "x"]);
    assert_clean_failure(&o, 2, "--enclave x");
    let _ = std::fs::remove_dir_all(&dir);
}
