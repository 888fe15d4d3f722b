//! `radar reproduce`: the plan / run-one / report path, the Slurm script, resume from a
//! pre-seeded results directory, failures reported, and the smoke profile end to end.

#![allow(
    clippy::unwrap_used,
    reason = "tests: a failed unwrap is a failed test"
)]

mod common;

use std::process::Command;

use common::{assert_clean_failure, fresh, radar, stderr};

const TRAIN: &str = "train/lane_keeping/ppo/s1";
const EVAL: &str = "eval/lane_keeping/ppo/s1/none";

fn read(p: &std::path::Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn plan_run_one_resume_and_report() {
    let dir = fresh("repro-plan");
    let d = dir.to_str().unwrap();
    let o = radar(&["reproduce", "--profile", "smoke", "--plan", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ids = read(&dir.join("ids-train.txt"));
    assert!(ids.lines().any(|l| l == TRAIN), "{ids}");
    assert!(read(&dir.join("ids-eval.txt")).lines().any(|l| l == EVAL));

    // An evaluation before its training: a clear error, nothing recorded.
    let o = radar(&["reproduce", "run-one", d, EVAL]);
    assert_clean_failure(&o, 1, "has not finished");
    let o = radar(&["reproduce", "run-one", d, "train/nope"]);
    assert_clean_failure(&o, 1, "no run `train/nope` in the plan");

    let o = radar(&["reproduce", "run-one", d, TRAIN]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = dir.join("runs").join(TRAIN);
    assert!(run.join("policy.json").exists());
    let done = read(&run.join("done.json"));
    assert!(done.contains("\"status\": \"done\""), "{done}");
    let before = std::fs::metadata(run.join("policy.json"))
        .unwrap()
        .modified()
        .unwrap();
    // Resume: a finished run is skipped.
    let o = radar(&["reproduce", "run-one", d, TRAIN]);
    assert!(o.status.success(), "{}", stderr(&o));
    let after = std::fs::metadata(run.join("policy.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after, "a finished run is never redone");
    assert_eq!(
        read(&run.join("log.txt")).matches("$ radar train").count(),
        1
    );

    let o = radar(&["reproduce", "run-one", d, EVAL]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("runs").join(EVAL).join("eval.json").exists());

    // A pre-seeded failure (another machine's run-one of the same plan) is reported, not
    // dropped.
    let failed_id = "train/voltage_control/ppo/s1";
    let plan: serde_json::Value = serde_json::from_str(&read(&dir.join("plan.json"))).unwrap();
    let commands = plan["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == failed_id)
        .unwrap()["commands"]
        .to_string();
    let frun = dir.join("runs").join(failed_id);
    std::fs::create_dir_all(&frun).unwrap();
    std::fs::write(
        frun.join("failed.json"),
        format!(
            r#"{{"id": "{failed_id}", "status": "failed", "reason": "`radar train` exited with exit status: 1: error: seeded failure", "commands": {commands}, "commit": "abc", "wall_s": 1.0, "finished_unix": 0, "resumed": false}}"#
        ),
    )
    .unwrap();
    let o = radar(&["reproduce", "report", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = read(&dir.join("report.md"));
    for needle in [
        "## Table 4",
        "## Table 5",
        "## Table 6",
        "## Figure 1",
        "## Figure 2",
        "## Verdict",
        "seeded failure",
    ] {
        assert!(report.contains(needle), "report lacks {needle}:\n{report}");
    }
    for f in ["fig1_lane_keeping.png", "fig2_voltage_control.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
    let results: serde_json::Value =
        serde_json::from_str(&read(&dir.join("results.json"))).unwrap();
    let runs = results["runs"].as_array().unwrap();
    let by_id = |id: &str| runs.iter().find(|r| r["id"] == id).unwrap().clone();
    assert_eq!(by_id(TRAIN)["status"], "done");
    assert!(
        by_id(TRAIN)["metrics"]["steps_per_second"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert_eq!(by_id(EVAL)["status"], "done");
    assert!(by_id(EVAL)["metrics"]["return_mean"].is_f64());
    assert!(!by_id(EVAL)["commit"].as_str().unwrap().is_empty());
    assert_eq!(by_id(failed_id)["status"], "failed");
    assert_eq!(results["counts"]["failed"], 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_slurm_script_runs_an_array_task() {
    let dir = fresh("repro-slurm");
    let script = dir.with_extension("sbatch");
    let o = radar(&[
        "reproduce",
        "--profile",
        "smoke",
        "--out",
        dir.to_str().unwrap(),
        "--slurm",
        script.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = read(&script);
    assert!(text.contains("#SBATCH --job-name=radar-smoke"), "{text}");
    assert!(
        text.contains("sbatch --dependency=afterany:$train"),
        "{text}"
    );
    assert!(!dir.join("runs").exists(), "--slurm runs nothing");
    // Array task 0 of the training stage, as Slurm would start it.
    let o = Command::new("bash")
        .arg(&script)
        .arg("train")
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("RADAR", env!("CARGO_BIN_EXE_radar"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let first = read(&dir.join("ids-train.txt"))
        .lines()
        .next()
        .unwrap()
        .to_owned();
    assert!(dir.join("runs").join(&first).join("done.json").exists());
    let o = Command::new("bash")
        .arg(&script)
        .arg("bogus")
        .env("SLURM_ARRAY_TASK_ID", "0")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&script);
}

#[test]
fn bad_arguments_are_clear_errors() {
    let o = radar(&["reproduce", "--profile", "full", "--out", "/tmp/x"]);
    assert_clean_failure(&o, 2, "unknown profile `full`");
    let dir = fresh("repro-jobs");
    let o = radar(&["reproduce", "--out", dir.to_str().unwrap(), "--jobs", "0"]);
    assert_clean_failure(&o, 1, "--jobs must be at least 1");
    let o = radar(&["reproduce", "run-one", dir.to_str().unwrap(), TRAIN]);
    assert_clean_failure(&o, 1, "has no plan");
}

fn archive_runs(args: &[&str]) -> std::process::Output {
    Command::new("python3")
        .arg(common::repo("scripts/lib/archive_runs.py"))
        .args(args)
        .output()
        .unwrap()
}

/// The smoke profile end to end, run as two parts on two "machines" that share no disk
/// (`--part 1/2` into one directory, its finished runs carried over in an archive by
/// scripts/lib/archive_runs.py, as `scripts/reproduce --archive` does, then `2/2` into
/// another): every method on both benchmarks, every attack, the sweeps and ablations, and a
/// report with every table and figure over both parts — and no failed run.
#[test]
fn smoke_profile_runs_end_to_end() {
    let first_dir = fresh("repro-smoke-1");
    let dir = fresh("repro-smoke");
    let archives = fresh("repro-smoke-archives");
    let part = |d: &std::path::Path, k: &str| {
        radar(&[
            "reproduce",
            "--profile",
            "smoke",
            "--out",
            d.to_str().unwrap(),
            "--jobs",
            "2",
            "--quiet",
            "--part",
            k,
        ])
    };
    let o = part(&first_dir, "1/2");
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(said.contains("in part 1/2"), "{said}");
    let train_ids = read(&first_dir.join("ids-train.txt"));
    let ran_in = |d: &std::path::Path, id: &str| d.join("runs").join(id).join("log.txt").exists();
    let first: Vec<&str> = train_ids
        .lines()
        .filter(|id| ran_in(&first_dir, id))
        .collect();
    assert!(
        !first.is_empty() && first.len() < train_ids.lines().count(),
        "part 1 trained {first:?}"
    );
    let pack = |name: &str| {
        archive_runs(&[
            "pack",
            first_dir.to_str().unwrap(),
            archives.to_str().unwrap(),
            name,
        ])
    };
    let o = pack("part-1-of-2");
    assert!(o.status.success(), "{}", stderr(&o));
    let archive = archives.join("part-1-of-2.tar.gz");
    let bytes = std::fs::read(&archive).unwrap();
    // Nothing new: no second archive; the same runs give the same bytes.
    let o = pack("again");
    assert!(o.status.success() && !archives.join("again.tar.gz").exists());
    std::fs::remove_dir_all(&archives).unwrap();
    let o = pack("part-1-of-2");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&archive).unwrap(),
        bytes,
        "deterministic archive"
    );
    let o = archive_runs(&["unpack", archives.to_str().unwrap(), dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for id in &first {
        let rd = dir.join("runs").join(id);
        assert!(
            rd.join("done.json").exists() && rd.join("training.csv").exists(),
            "{id}"
        );
        assert!(
            !rd.join("checkpoint").exists() && !rd.join("log.txt").exists(),
            "{id}"
        );
        let plain = matches!(id.split('/').nth(2), Some("ppo" | "radar"));
        assert_eq!(
            rd.join("policy.json").exists(),
            plain,
            "{id}: policy carried"
        );
    }
    let o = part(&dir, "2/2");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap_or_default();
    assert!(
        o.status.success(),
        "stderr: {}\nreport:\n{report}",
        stderr(&o)
    );
    assert!(!report.contains("## Failed runs"), "{report}");
    for needle in [
        "## Table 4",
        "## Table 5",
        "## Table 6",
        "## Figure 1",
        "## Figure 2",
        "## Figure 3",
        "## Correlation-length sweep",
        "## Ablations of RADAR",
        "## Figure A.1",
        "## Verdict",
    ] {
        assert!(report.contains(needle), "report lacks {needle}");
    }
    for f in [
        "fig1_lane_keeping.png",
        "fig1_voltage_control.png",
        "fig2_lane_keeping.png",
        "fig2_voltage_control.png",
        "fig3_lane_keeping.png",
        "figA1_lane_keeping_cost.png",
        "figA1_lane_keeping_adversary.png",
        "figA1_voltage_control_cost.png",
        "figA1_voltage_control_beta.png",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // Every method has a cost curve (no episode ends in the smoke profile's two updates, so
    // there are no return points); the adversary curves are those of the methods with a
    // learned adversary.
    let results: serde_json::Value =
        serde_json::from_str(&read(&dir.join("results.json"))).unwrap();
    let curves = results["tables"]["figureA1"].as_array().unwrap();
    let has = |env: &str, m: &str, col: &str| {
        curves.iter().any(|c| {
            c["env"] == env
                && c["method"] == m
                && c["column"] == col
                && c["updates"].as_u64() > Some(0)
        })
    };
    for m in ["ppo", "pgd_at", "radar", "radar_step", "cpo"] {
        assert!(has("lane_keeping", m, "jc"), "{m}: {curves:?}");
    }
    for m in ["rarl", "rsrl", "radar"] {
        assert!(has("voltage_control", m, "adversary_mean_reward"), "{m}");
    }
    assert!(!has("lane_keeping", "ppo", "adversary_mean_reward"));
    // Resume: a second invocation finds everything done and runs nothing.
    let o = radar(&[
        "reproduce",
        "--profile",
        "smoke",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for id in train_ids.lines() {
        let carried = first.contains(&id);
        assert!(
            dir.join("runs").join(id).join("done.json").exists(),
            "{id}: the two parts trained every policy"
        );
        assert_eq!(
            ran_in(&dir, id),
            !carried,
            "{id}: run here only if not carried"
        );
    }
    let second = train_ids.lines().find(|id| !first.contains(id)).unwrap();
    let log = read(&dir.join("runs").join(second).join("log.txt"));
    assert_eq!(
        log.matches("$ radar").count(),
        1,
        "nothing was redone: {log}"
    );
    // A member outside runs/ is refused, and nothing is unpacked from it.
    let evil = fresh("repro-smoke-evil");
    std::fs::create_dir_all(&evil).unwrap();
    let status = Command::new("tar")
        .args(["-czf", evil.join("x.tar.gz").to_str().unwrap(), "-C"])
        .arg(&dir)
        .arg("plan.json")
        .status()
        .unwrap();
    assert!(status.success());
    let target = fresh("repro-smoke-evil-out");
    let o = archive_runs(&["unpack", evil.to_str().unwrap(), target.to_str().unwrap()]);
    assert_clean_failure(&o, 1, "is not a run file; refused");
    assert!(!target.exists());
    for d in [&first_dir, &dir, &archives, &evil] {
        let _ = std::fs::remove_dir_all(d);
    }
}
