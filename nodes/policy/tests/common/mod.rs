//! Set-up shared by the policy node's loopback tests.

#![allow(dead_code, reason = "each test binary uses a different subset")]

use std::path::PathBuf;

use radar_envs::Env;
use radar_node_runtime::{Node, NodeOptions};

/// A node in `/radar` on loopback domain `domain`, with `args` after the program name.
pub fn node(name: &str, args: &[String], domain: &str) -> Node {
    let mut argv = vec!["test".to_owned()];
    argv.extend_from_slice(args);
    NodeOptions::loopback(name, domain)
        .namespace("/radar")
        .args(argv)
        .build()
        .expect("node")
}

/// A small linear lane-keeping policy in a temporary directory named by `tag`: (the
/// directory, its `policy.json`).
pub fn lane_policy(tag: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("radar-policy-{tag}-{}", std::process::id()));
    let env = radar_envs::build_env("lane_keeping", "").expect("env");
    let policy = radar_policy_runtime::save_linear_test_policy(
        &dir,
        env.spec().kind.as_str(),
        env.spec().obs_dim,
        (&env.spec().action_low, &env.spec().action_high),
        3,
    )
    .expect("policy");
    (dir, policy)
}

/// `-p key:=value`.
pub fn param(key: &str, value: &str) -> [String; 2] {
    ["-p".to_owned(), format!("{key}:={value}")]
}
