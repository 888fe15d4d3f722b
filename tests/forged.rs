//! Results cannot be forged from inside the domain, even without DDS security: `radar launch`
//! computes its metrics from the plant states it observes, and a foreign `EpisodeSummary`
//! (return 200, cost 0) on `/radar/episode` that disagrees with them is an error naming its
//! writer — never the printed result, never `--json`, never exit 0. Real processes, real DDS
//! on loopback; own domain; every wait bounded.

#![allow(
    clippy::unwrap_used,
    reason = "test helpers: a failed unwrap is a failed test"
)]

mod common;

use std::process::Stdio;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use common::*;
use radar_envs::Env as _;
use radar_msgs::{EpisodeSummary, topics};

const DOMAIN: &str = radar_test_support::domains::FORGED;

#[test]
fn a_foreign_episode_summary_is_rejected_not_reported() {
    let bins = build_node_binaries();
    let dir = fresh("forged");
    let env = radar_envs::build_env("lane_keeping", "").unwrap();
    let spec = env.spec();
    let policy = radar_policy_runtime::save_linear_test_policy(
        dir.join("policy"),
        spec.kind.as_str(),
        spec.obs_dim,
        (&spec.action_low, &spec.action_high),
        3,
    )
    .unwrap();
    // The forger: publishes a perfect summary for episodes 0 and 1 over and over.
    let stop = Arc::new(AtomicBool::new(false));
    let forger = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut node = radar_node_runtime::NodeOptions::loopback("forger", DOMAIN)
                .build()
                .unwrap();
            let publisher = node.publisher(topics::EPISODE).unwrap();
            while !stop.load(Ordering::SeqCst) {
                for episode in 0..2 {
                    let forged = EpisodeSummary {
                        episode,
                        steps: 200,
                        return_value: 200.0,
                        cost: 0.0,
                        ..EpisodeSummary::default()
                    };
                    publisher.publish(&forged).unwrap();
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        })
    };
    let json = dir.join("launch.json");
    let out = radar_on(
        DOMAIN,
        &[
            "launch",
            "--env",
            "lane_keeping",
            "--policy",
            policy.to_str().unwrap(),
            "--attack",
            "none",
            "--episodes",
            "2",
            "--bin-dir",
            &bins,
            "--timeout",
            "120",
            "--json",
            json.to_str().unwrap(),
        ],
    )
    .stdin(Stdio::null())
    .output()
    .unwrap();
    stop.store(true, Ordering::SeqCst);
    forger.join().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success(), "a forged run exited 0: {stdout}");
    assert!(
        err.contains("disagrees with the plant states observed"),
        "{err}"
    );
    assert!(
        !stdout.contains("200"),
        "the forged return was printed: {stdout}"
    );
    assert!(!json.exists(), "--json was written for a forged run");
}
