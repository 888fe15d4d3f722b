//! `radar demo` end to end on tiny budgets: both policies trained, attacked through the live
//! graph with bags recorded, and a report whose figure is read back from the bags.

#![allow(
    clippy::unwrap_used,
    reason = "tests: a failed unwrap is a failed test"
)]

mod common;

use common::{build_node_binaries, fresh, radar, stderr};

#[test]
fn the_demo_trains_attacks_records_and_reports() {
    build_node_binaries();
    let out = fresh("demo-full");
    let o = radar(&[
        "demo",
        "--steps",
        "2048",
        "--adversary-steps",
        "512",
        "--episodes",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}\n{text}", stderr(&o));
    for m in ["ppo", "radar"] {
        assert!(out.join(m).join("policy.json").exists(), "{m} trained");
        assert!(out.join(m).join("adversary/adversary.json").exists());
        assert!(out.join("bags").join(m).join("metadata.yaml").exists());
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| ppo |") && report.contains("| radar |"),
        "{report}"
    );
    assert!(
        report.contains("radar launch --env lane_keeping"),
        "{report}"
    );
    // What each policy lost, and to which attack (the learned one or `bias`).
    assert!(report.contains("under `bias`"), "{report}");
    for m in ["ppo", "radar"] {
        assert!(report.contains(&format!("- **{m}** lost ")), "{report}");
    }
    assert!(report.contains("radar eval --policy"), "{report}");
    let png = std::fs::read(out.join("lateral.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(text.contains("radar bag info"), "{text}");
    // The recorded bag opens in our own tools.
    let bag = out.join("bags/radar");
    let o = radar(&["bag", "verify", bag.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Bad input: a clear error before anything runs.
    let o = radar(&["demo", "--steps", "0", "--out", out.to_str().unwrap()]);
    common::assert_clean_failure(&o, 1, "--steps must be at least 1");
    let _ = std::fs::remove_dir_all(&out);
}
