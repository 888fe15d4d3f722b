//! Executing the plan: `run-one` runs one entry into the shared results directory (a lock per
//! run, atomic status files, resume from the trainer's checkpoint), and the local scheduler
//! runs every entry in dependency order with N parallel jobs, progress and ETA.
//!
//! A run's directory `runs/<id>/` ends with exactly one of `done.json` (every command exited 0)
//! or `failed.json` (a command failed, or a dependency did); an interrupted run (Ctrl-C,
//! SIGTERM, a killed job) leaves neither and is resumed by the next invocation. Nothing
//! finished is ever redone unless its record is stale: made by other command lines than the
//! plan's, or older than a dependency that was redone since.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, bail};
use serde::{Deserialize, Serialize};

use super::eta::Eta;
use super::plan::{Plan, Run, Stage};
use crate::commands::train::COMMIT;
use crate::output::{write_atomic, write_json};

/// Exit code of `run-one` when another process holds the run.
pub const EXIT_BUSY: u8 = 3;
/// Exit code of `run-one` when it was interrupted (the run resumes next time).
pub const EXIT_INTERRUPTED: u8 = 130;

/// The record a finished or failed run leaves (`done.json` / `failed.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunRecord {
    /// The run's id.
    pub id: String,
    /// `done` or `failed`.
    pub status: String,
    /// Why it failed (empty when done).
    pub reason: String,
    /// The command lines run (arguments of `radar`).
    pub commands: Vec<Vec<String>>,
    /// Commit of the `radar` binary that ran it.
    pub commit: String,
    /// Wall-clock seconds of this attempt.
    pub wall_s: f64,
    /// Unix time it finished.
    pub finished_unix: u64,
    /// Whether this attempt resumed a checkpoint.
    pub resumed: bool,
}

/// Where a run stands, from its status files.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// Not finished (never started, running, or interrupted).
    Pending,
    /// `done.json`.
    Done(RunRecord),
    /// `failed.json`.
    Failed(RunRecord),
}

/// The status of `run` in results directory `dir`, as recorded in its status file.
fn recorded(dir: &Path, run: &Run) -> anyhow::Result<Status> {
    let rd = dir.join(run.dir());
    for (file, done) in [("done.json", true), ("failed.json", false)] {
        let p = rd.join(file);
        if p.exists() {
            let text = crate::output::read_text(&p)?;
            let rec: RunRecord = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a run record", p.display()))?;
            return Ok(if done {
                Status::Done(rec)
            } else {
                Status::Failed(rec)
            });
        }
    }
    Ok(Status::Pending)
}

/// The status of `run` of `plan` in results directory `dir`. A record is stale, and the run
/// `Pending` again, when it was made by other command lines than the plan's (the plan changed:
/// other budgets, another profile version) or when a dependency is pending or finished after
/// it (the dependency was redone, so this run measured something that is gone).
pub fn status(dir: &Path, plan: &Plan, run: &Run) -> anyhow::Result<Status> {
    let st = recorded(dir, run)?;
    let rec = match &st {
        Status::Pending => return Ok(st),
        Status::Done(r) | Status::Failed(r) => r,
    };
    if rec.commands != run.commands {
        return Ok(Status::Pending);
    }
    for dep in &run.deps {
        match status(dir, plan, plan.get(dep)?)? {
            Status::Pending => return Ok(Status::Pending),
            Status::Done(d) | Status::Failed(d) if d.finished_unix > rec.finished_unix => {
                return Ok(Status::Pending);
            }
            _ => {}
        }
    }
    Ok(st)
}

/// What `run_one` did.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Ran and finished now.
    Done,
    /// Was already done (resume): nothing run.
    AlreadyDone,
    /// Failed (now, or before): recorded in `failed.json`.
    Failed(String),
    /// Another process is running it.
    Busy,
    /// Interrupted: nothing recorded, resumes next time.
    Interrupted,
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Loads `DIR/plan.json`.
pub fn load_plan(dir: &Path) -> anyhow::Result<Plan> {
    let p = dir.join("plan.json");
    let text = crate::output::read_text(&p)
        .with_context(|| format!("{} has no plan; write one with --plan", dir.display()))?;
    let plan: Plan =
        serde_json::from_str(&text).with_context(|| format!("{}: not a plan", p.display()))?;
    plan.validate()
        .with_context(|| format!("{}", p.display()))?;
    Ok(plan)
}

/// Writes `DIR/plan.json` and `DIR/ids-train.txt` / `DIR/ids-eval.txt` (one id per line, for
/// job arrays). A results directory holds one profile: an existing plan of another profile is
/// refused. A changed plan of the same profile (a newer version of its budgets) replaces the
/// old one; its runs whose command lines changed are then stale and redone (see [`status`]).
pub fn write_plan(dir: &Path, plan: &Plan) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let p = dir.join("plan.json");
    if p.exists() {
        let old = load_plan(dir)?;
        if old.profile.name != plan.profile.name {
            bail!(
                "{}: holds the plan of another profile (profile {}, not {}); use a new --out \
                 directory or delete it",
                p.display(),
                old.profile.name,
                plan.profile.name
            );
        }
        if old != *plan {
            let changed = plan
                .runs
                .iter()
                .filter(|r| old.get(&r.id).map_or(true, |o| o.commands != r.commands))
                .count();
            eprintln!(
                "[reproduce] the {} profile changed since {} was written: {changed} of {} runs \
                 have new command lines and will be redone",
                plan.profile.name,
                p.display(),
                plan.runs.len()
            );
        }
    }
    write_json(&p, plan)?;
    for stage in [Stage::Train, Stage::Eval] {
        let ids: Vec<&str> = plan
            .runs
            .iter()
            .filter(|r| r.stage == stage)
            .map(|r| r.id.as_str())
            .collect();
        let name = match stage {
            Stage::Train => "ids-train.txt",
            Stage::Eval => "ids-eval.txt",
        };
        write_atomic(&dir.join(name), format!("{}\n", ids.join("\n")).as_bytes())?;
    }
    Ok(())
}

fn record(
    dir: &Path,
    run: &Run,
    ok: bool,
    reason: &str,
    wall_s: f64,
    resumed: bool,
) -> anyhow::Result<()> {
    let rec = RunRecord {
        id: run.id.clone(),
        status: if ok { "done" } else { "failed" }.into(),
        reason: reason.into(),
        commands: run.commands.clone(),
        commit: COMMIT.into(),
        wall_s,
        finished_unix: now_unix(),
        resumed,
    };
    let file = if ok { "done.json" } else { "failed.json" };
    write_json(&dir.join(run.dir()).join(file), &rec)
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Removes everything in a run directory but its lock and log (a fresh attempt).
fn clear(rd: &Path) -> anyhow::Result<()> {
    for e in std::fs::read_dir(rd).with_context(|| format!("{}: cannot list", rd.display()))? {
        let e = e.with_context(|| format!("{}: cannot list", rd.display()))?;
        let name = e.file_name();
        if name == ".lock" || name == "log.txt" {
            continue;
        }
        let p = e.path();
        let r = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        r.with_context(|| format!("{}: cannot remove", p.display()))?;
    }
    Ok(())
}

/// Runs entry `id` of the plan in `dir` (safe to run concurrently with others on the same
/// directory: a lock per run). `radar` is the binary that runs the commands.
pub fn run_one(
    dir: &Path,
    plan: &Plan,
    id: &str,
    radar: &Path,
    interrupted: &AtomicBool,
) -> anyhow::Result<Outcome> {
    let run = plan.get(id)?;
    let rd = dir.join(run.dir());
    std::fs::create_dir_all(&rd).with_context(|| format!("{}: cannot create", rd.display()))?;
    let lock_path = rd.join(".lock");
    let lock = File::create(&lock_path)
        .with_context(|| format!("{}: cannot create", lock_path.display()))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => return Ok(Outcome::Busy),
        Err(TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("{}: cannot lock", lock_path.display()));
        }
    }
    match status(dir, plan, run)? {
        Status::Done(_) => return Ok(Outcome::AlreadyDone),
        Status::Failed(r) => return Ok(Outcome::Failed(r.reason)),
        Status::Pending => {}
    }
    for dep in &run.deps {
        let d = plan.get(dep)?;
        match status(dir, plan, d)? {
            Status::Done(_) => {}
            Status::Failed(_) => {
                let reason = format!("dependency {dep} failed");
                record(dir, run, false, &reason, 0.0, false)?;
                return Ok(Outcome::Failed(reason));
            }
            Status::Pending => bail!("{id}: dependency {dep} has not finished; run it first"),
        }
    }
    // Resume: a training run with a checkpoint continues from it; anything else restarts.
    // A status file here is stale (status() said pending): start over, never resume it.
    let stale = rd.join("done.json").exists() || rd.join("failed.json").exists();
    let resumed = !stale && run.stage == Stage::Train && rd.join("checkpoint").exists();
    if !resumed {
        clear(&rd)?;
    }
    let log_path = rd.join("log.txt");
    let mut log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("{}: cannot open", log_path.display()))?;
    let t = Instant::now();
    for (k, cmd) in run.commands.iter().enumerate() {
        let mut args = cmd.clone();
        if resumed && k == 0 {
            args.push("--resume".into());
        }
        writeln!(log, "$ radar {}", args.join(" "))
            .with_context(|| format!("{}: cannot write", log_path.display()))?;
        let out = log
            .try_clone()
            .with_context(|| format!("{}: cannot write", log_path.display()))?;
        let err = log
            .try_clone()
            .with_context(|| format!("{}: cannot write", log_path.display()))?;
        let st = Command::new(radar)
            .args(&args)
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .status()
            .with_context(|| format!("starting {}", radar.display()))?;
        if interrupted.load(Ordering::SeqCst) {
            return Ok(Outcome::Interrupted);
        }
        if !st.success() {
            #[cfg(unix)]
            {
                use std::os::unix::process::ExitStatusExt as _;
                if st.signal().is_some() {
                    // Killed from outside (a job's time limit, OOM): not a result.
                    return Ok(Outcome::Interrupted);
                }
            }
            let last = tail(&log_path, 12);
            let error = last
                .lines()
                .rev()
                .find(|l| l.starts_with("error"))
                .unwrap_or("(no error line in the log)");
            let reason = format!(
                "`radar {}` exited with {st}: {error}\nlast lines of {}:\n{last}",
                args.join(" "),
                log_path.display()
            );
            record(dir, run, false, &reason, t.elapsed().as_secs_f64(), resumed)?;
            return Ok(Outcome::Failed(reason));
        }
    }
    record(dir, run, true, "", t.elapsed().as_secs_f64(), resumed)?;
    Ok(Outcome::Done)
}

/// A Ctrl-C / SIGTERM flag (set once per process).
pub fn interrupt_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || f.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    Ok(flag)
}

fn fmt_duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else {
        format!("{}m{:02}s", s / 60, s % 60)
    }
}

/// Counts of a plan's runs by status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Finished.
    pub done: usize,
    /// Failed.
    pub failed: usize,
    /// Neither.
    pub pending: usize,
}

/// The environment variable of the trainer's thread count ([`radar_learn::learner_threads`]).
const LEARNER_THREADS: &str = "RADAR_LEARNER_THREADS";

/// Runs every pending entry of the plan in `dir` with `jobs` parallel `run-one` processes, in
/// dependency order, printing progress and ETA to stderr (unless `quiet`); the ETA learns from
/// the finished runs of `whole` (the profile's plan, of which `plan` may be one part). Returns
/// the final counts; stops early (without recording anything for the runs in flight) on Ctrl-C.
pub fn run_plan(
    dir: &Path,
    plan: &Plan,
    whole: &Plan,
    jobs: usize,
    quiet: bool,
    interrupted: &AtomicBool,
) -> anyhow::Result<Counts> {
    let radar: PathBuf = std::env::current_exe().context("locating the radar binary")?;
    // Parallel runs already fill the cores: each run's trainer keeps to one thread (its
    // results do not depend on the count) unless the caller chose one.
    let one_learner_thread = jobs > 1 && std::env::var_os(LEARNER_THREADS).is_none();
    // Every run's status is read once: the ETA learns from every finished run's wall time in
    // the directory (other parts' and restored ones included), and `plan`'s runs (a part is
    // self-contained, so their statuses are the same in either plan) start from the same read.
    let mut all: BTreeMap<&str, Status> = BTreeMap::new();
    for r in &whole.runs {
        all.insert(r.id.as_str(), status(dir, whole, r)?);
    }
    let mut eta = Eta::default();
    for r in &whole.runs {
        if let Some(Status::Done(rec)) = all.get(r.id.as_str()) {
            eta.learn(r, rec);
        }
    }
    let mut state: BTreeMap<&str, Status> = BTreeMap::new();
    for r in &plan.runs {
        let s = match all.remove(r.id.as_str()) {
            Some(s) => s,
            None => status(dir, plan, r)?,
        };
        state.insert(r.id.as_str(), s);
    }
    let mut running: Vec<(&Run, Child, Instant)> = Vec::new();
    let mut busy_until: BTreeMap<&str, Instant> = BTreeMap::new();
    let started = Instant::now();
    let mut last_print = Instant::now() - Duration::from_secs(60);
    loop {
        // Reap.
        let mut k = 0;
        while k < running.len() {
            let (run, child, t0) = &mut running[k];
            if let Some(st) = child.try_wait().context("waiting for a run")? {
                let s = status(dir, plan, run)?;
                if matches!(s, Status::Pending) {
                    if st.code() == Some(i32::from(EXIT_BUSY)) {
                        busy_until
                            .insert(run.id.as_str(), Instant::now() + Duration::from_secs(30));
                    } else if !interrupted.load(Ordering::SeqCst) && st.code().is_some() {
                        // run-one itself failed before recording (bad plan, disk): record it.
                        record(
                            dir,
                            run,
                            false,
                            &format!("run-one exited with {st} without a record"),
                            t0.elapsed().as_secs_f64(),
                            false,
                        )?;
                    }
                }
                let s = status(dir, plan, run)?;
                if let Status::Done(rec) = &s {
                    eta.learn(run, rec);
                }
                state.insert(run.id.as_str(), s);
                running.swap_remove(k);
                // Report completions soon, but at most every 2 s.
                last_print = last_print.min(Instant::now() - Duration::from_secs(8));
            } else {
                k += 1;
            }
        }
        let stop = interrupted.load(Ordering::SeqCst);
        // Start.
        if !stop {
            for r in &plan.runs {
                if running.len() >= jobs {
                    break;
                }
                if !matches!(state.get(r.id.as_str()), Some(Status::Pending))
                    || running.iter().any(|(x, _, _)| x.id == r.id)
                    || busy_until
                        .get(r.id.as_str())
                        .is_some_and(|t| Instant::now() < *t)
                {
                    continue;
                }
                let ready = r.deps.iter().all(|d| {
                    matches!(
                        state.get(d.as_str()),
                        Some(Status::Done(_)) | Some(Status::Failed(_))
                    )
                });
                if !ready {
                    continue;
                }
                let mut cmd = Command::new(&radar);
                cmd.args(["reproduce", "run-one"])
                    .arg(dir)
                    .arg(&r.id)
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::inherit());
                if one_learner_thread {
                    cmd.env(LEARNER_THREADS, "1");
                }
                let child = cmd
                    .spawn()
                    .with_context(|| format!("starting {}", radar.display()))?;
                running.push((r, child, Instant::now()));
            }
        }
        let counts = count(&state);
        if running.is_empty() && (stop || counts.pending == 0) {
            if !quiet {
                eprintln!(
                    "[reproduce] {} of {} runs done, {} failed, {} pending ({})",
                    counts.done,
                    plan.runs.len(),
                    counts.failed,
                    counts.pending,
                    fmt_duration(started.elapsed().as_secs_f64())
                );
            }
            return Ok(counts);
        }
        if !quiet && last_print.elapsed() >= Duration::from_secs(10) {
            let elapsed = started.elapsed().as_secs_f64();
            let ran: Vec<(&Run, f64)> = running
                .iter()
                .map(|(r, _, t0)| (*r, t0.elapsed().as_secs_f64()))
                .collect();
            let (pct, left) = progress(plan, &state, &ran, &eta, jobs);
            let eta_text = left.map_or_else(|| "?".into(), fmt_duration);
            let names: Vec<&str> = running.iter().map(|(r, _, _)| r.id.as_str()).collect();
            eprintln!(
                "[reproduce] {}/{} runs ({} failed), {pct:.0}% of the work, {} elapsed, ETA {eta_text}; running: {}",
                counts.done + counts.failed,
                plan.runs.len(),
                counts.failed,
                fmt_duration(elapsed),
                names.join(", ")
            );
            last_print = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The share of the work finished (percent) and the ETA, from the wall times of the runs
/// finished so far ([`Eta`]), with `ran` the runs in flight and the seconds each has run, as
/// (percent, seconds left); before any has finished, the plan's cost estimate and no ETA.
fn progress(
    plan: &Plan,
    state: &BTreeMap<&str, Status>,
    ran: &[(&Run, f64)],
    eta: &Eta,
    jobs: usize,
) -> (f64, Option<f64>) {
    let pending: Vec<&Run> = plan
        .runs
        .iter()
        .filter(|r| matches!(state.get(r.id.as_str()), Some(Status::Pending)))
        .filter(|r| !ran.iter().any(|(x, _)| x.id == r.id))
        .collect();
    let finished = || {
        plan.runs
            .iter()
            .filter(|r| !matches!(state.get(r.id.as_str()), Some(Status::Pending)))
    };
    // `+ 0.0`: an empty sum is −0.0, which would print as "-0%".
    let done_s: Option<f64> = finished()
        .map(|r| eta.expect(r))
        .sum::<Option<f64>>()
        .map(|s| s + 0.0);
    let left = eta.remaining(&pending, ran, jobs);
    match (done_s, left) {
        (Some(done), Some(left)) => {
            // The work left in run-seconds, not divided among the jobs.
            let left_work = left * jobs.max(1) as f64;
            let pct = if done + left_work > 0.0 {
                100.0 * done / (done + left_work)
            } else {
                100.0
            };
            (pct, Some(left))
        }
        _ => {
            let total_cost: u64 = plan.runs.iter().map(|r| r.cost).sum::<u64>().max(1);
            let cost_finished: u64 = finished().map(|r| r.cost).sum();
            (100.0 * cost_finished as f64 / total_cost as f64, None)
        }
    }
}

fn count(state: &BTreeMap<&str, Status>) -> Counts {
    let mut c = Counts::default();
    for s in state.values() {
        match s {
            Status::Done(_) => c.done += 1,
            Status::Failed(_) => c.failed += 1,
            Status::Pending => c.pending += 1,
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::super::plan::{ProfileName, build};
    use super::*;

    fn setup(name: &str, script: &str) -> (PathBuf, Plan, PathBuf) {
        let dir = std::env::temp_dir().join(format!("radar-exec-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let plan = build(&super::super::plan::Profile::builtin(ProfileName::Smoke));
        write_plan(&dir, &plan).expect("plan");
        let exe = dir.join("fake-radar");
        std::fs::write(&exe, format!("#!/bin/sh\n{script}\n")).expect("script");
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        (dir, plan, exe)
    }

    #[test]
    fn progress_comes_from_measured_wall_times_once_a_run_has_finished() {
        let plan = build(&super::super::plan::Profile::builtin(ProfileName::Smoke));
        let mut state: BTreeMap<&str, Status> = plan
            .runs
            .iter()
            .map(|r| (r.id.as_str(), Status::Pending))
            .collect();
        let mut eta = Eta::default();
        let (pct, left) = progress(&plan, &state, &[], &eta, 2);
        assert_eq!((pct, left), (0.0, None), "nothing measured yet");
        // One training run measured: every run gets an expectation (the others by cost).
        let train = plan.get(TRAIN).expect("planned");
        let rec = RunRecord {
            id: TRAIN.into(),
            status: "done".into(),
            reason: String::new(),
            commands: train.commands.clone(),
            commit: String::new(),
            wall_s: 60.0,
            finished_unix: 0,
            resumed: false,
        };
        eta.learn(train, &rec);
        let (pct0, before) = progress(&plan, &state, &[], &eta, 2);
        // An empty sum is −0.0; the share must print as "0", not "-0".
        assert_eq!(
            format!("{pct0:.0}"),
            "0",
            "learned, none of this plan finished"
        );
        state.insert(TRAIN, Status::Done(rec));
        let (pct, after) = progress(&plan, &state, &[], &eta, 2);
        assert!(pct > 0.0 && pct < 100.0, "{pct}");
        let (before, after) = (before.expect("eta"), after.expect("eta"));
        assert!(
            (before - after - 30.0).abs() < 1e-6,
            "{before} - {after}: 60 s over 2 jobs"
        );
        // A run in flight counts only what it has left.
        let other = plan.get("train/lane_keeping/radar/s1").expect("planned");
        let (_, flying) = progress(&plan, &state, &[(other, 59.0)], &eta, 2);
        assert!((after - flying.expect("eta") - 29.5).abs() < 1e-6);
    }

    const TRAIN: &str = "train/lane_keeping/ppo/s1";
    const EVAL: &str = "eval/lane_keeping/ppo/s1/none";

    #[test]
    fn done_once_then_skipped_and_dependants_wait() {
        let (dir, plan, exe) = setup("done", "echo \"$@\" >> \"$(dirname \"$0\")/calls\"");
        let no = AtomicBool::new(false);
        let e = run_one(&dir, &plan, EVAL, &exe, &no).expect_err("dependency not run");
        assert!(e.to_string().contains("has not finished"), "{e}");
        assert_eq!(
            run_one(&dir, &plan, TRAIN, &exe, &no).expect("ran"),
            Outcome::Done
        );
        assert_eq!(
            run_one(&dir, &plan, TRAIN, &exe, &no).expect("skip"),
            Outcome::AlreadyDone
        );
        let calls = std::fs::read_to_string(dir.join("calls")).expect("calls");
        assert_eq!(
            calls.lines().count(),
            1,
            "finished runs are never redone: {calls}"
        );
        assert!(
            calls.starts_with("train --env lane_keeping --method ppo"),
            "{calls}"
        );
        assert!(matches!(
            status(&dir, &plan, plan.get(TRAIN).expect("run")).expect("status"),
            Status::Done(_)
        ));
        assert_eq!(
            run_one(&dir, &plan, EVAL, &exe, &no).expect("ran"),
            Outcome::Done
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_stale_record_is_redone_from_scratch_and_so_are_its_dependants() {
        let (dir, plan, exe) = setup("stale", "echo \"$@\" >> \"$(dirname \"$0\")/calls\"");
        let no = AtomicBool::new(false);
        for id in [TRAIN, EVAL] {
            assert_eq!(
                run_one(&dir, &plan, id, &exe, &no).expect("ran"),
                Outcome::Done
            );
        }
        // The same plan: both stay done.
        for id in [TRAIN, EVAL] {
            let st = status(&dir, &plan, plan.get(id).expect("run")).expect("st");
            assert!(matches!(st, Status::Done(_)), "{id}: {st:?}");
        }
        // The plan changed the training command (another budget): the training run is stale,
        // restarts without resuming its checkpoint, and the evaluation of the old policy is
        // stale until it has run again after it.
        let mut changed = plan.clone();
        let train = changed
            .runs
            .iter_mut()
            .find(|r| r.id == TRAIN)
            .expect("run");
        train.commands[0].extend(["-p".to_owned(), "epochs=3".to_owned()]);
        let rd = dir.join(train.dir());
        std::fs::create_dir_all(rd.join("checkpoint")).expect("ckpt");
        for id in [TRAIN, EVAL] {
            let st = status(&dir, &changed, changed.get(id).expect("run")).expect("st");
            assert_eq!(st, Status::Pending, "{id}");
        }
        // Records are whole seconds: make the redone training visibly newer.
        std::thread::sleep(Duration::from_millis(1100));
        assert_eq!(
            run_one(&dir, &changed, TRAIN, &exe, &no).expect("ran"),
            Outcome::Done
        );
        let calls = std::fs::read_to_string(dir.join("calls")).expect("calls");
        let last = calls.lines().last().expect("a call");
        assert!(last.ends_with("-p epochs=3"), "not resumed: {last}");
        assert!(
            !rd.join("checkpoint").exists(),
            "the stale run's files are cleared"
        );
        let st = status(&dir, &changed, changed.get(EVAL).expect("run")).expect("st");
        assert_eq!(st, Status::Pending, "older than its redone dependency");
        assert_eq!(
            run_one(&dir, &changed, EVAL, &exe, &no).expect("ran"),
            Outcome::Done
        );
        let st = status(&dir, &changed, changed.get(EVAL).expect("run")).expect("st");
        assert!(matches!(st, Status::Done(_)), "{st:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_failure_is_recorded_with_its_error_and_fails_dependants() {
        let (dir, plan, exe) = setup("fail", "echo 'error: no such method' >&2; exit 2");
        let no = AtomicBool::new(false);
        let Outcome::Failed(reason) = run_one(&dir, &plan, TRAIN, &exe, &no).expect("ran") else {
            panic!("expected a failure");
        };
        assert!(reason.contains("error: no such method"), "{reason}");
        let Status::Failed(rec) = status(&dir, &plan, plan.get(TRAIN).expect("run")).expect("st")
        else {
            panic!("recorded");
        };
        assert_eq!(rec.reason, reason);
        let Outcome::Failed(dep) = run_one(&dir, &plan, EVAL, &exe, &no).expect("ran") else {
            panic!("expected a dependency failure");
        };
        assert!(
            dep.contains("dependency train/lane_keeping/ppo/s1 failed"),
            "{dep}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn interrupted_or_killed_runs_leave_no_record_and_training_resumes() {
        let (dir, plan, exe) = setup("kill", "kill -9 $$");
        let no = AtomicBool::new(false);
        assert_eq!(
            run_one(&dir, &plan, TRAIN, &exe, &no).expect("ran"),
            Outcome::Interrupted
        );
        assert_eq!(
            status(&dir, &plan, plan.get(TRAIN).expect("run")).expect("st"),
            Status::Pending
        );
        let yes = AtomicBool::new(true);
        let (dir2, plan2, exe2) = setup("int", "exit 0");
        assert_eq!(
            run_one(&dir2, &plan2, TRAIN, &exe2, &yes).expect("ran"),
            Outcome::Interrupted
        );
        assert_eq!(
            status(&dir2, &plan2, plan2.get(TRAIN).expect("run")).expect("st"),
            Status::Pending
        );
        // A checkpoint left by the interrupted attempt: the next one resumes from it.
        let (dir3, plan3, exe3) = setup("resume", "echo \"$@\" >> \"$(dirname \"$0\")/calls\"");
        let run = plan3.get(TRAIN).expect("run");
        std::fs::create_dir_all(dir3.join(run.dir()).join("checkpoint")).expect("ckpt");
        assert_eq!(
            run_one(&dir3, &plan3, TRAIN, &exe3, &no).expect("ran"),
            Outcome::Done
        );
        let calls = std::fs::read_to_string(dir3.join("calls")).expect("calls");
        assert!(calls.trim_end().ends_with("--resume"), "{calls}");
        for d in [dir, dir2, dir3] {
            let _ = std::fs::remove_dir_all(&d);
        }
    }

    #[test]
    fn a_run_held_by_another_process_is_busy() {
        let (dir, plan, exe) = setup("busy", "exit 0");
        let run = plan.get(TRAIN).expect("run");
        let rd = dir.join(run.dir());
        std::fs::create_dir_all(&rd).expect("dir");
        let held = File::create(rd.join(".lock")).expect("lock file");
        held.lock().expect("lock");
        let no = AtomicBool::new(false);
        assert_eq!(
            run_one(&dir, &plan, TRAIN, &exe, &no).expect("ran"),
            Outcome::Busy
        );
        drop(held);
        assert_eq!(
            run_one(&dir, &plan, TRAIN, &exe, &no).expect("ran"),
            Outcome::Done
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn another_profile_in_the_same_directory_is_refused_a_newer_version_replaces_it() {
        let (dir, plan, _) = setup("other", "exit 0");
        let quick = build(&super::super::plan::Profile::builtin(ProfileName::Quick));
        let e = write_plan(&dir, &quick).expect_err("refused").to_string();
        assert!(e.contains("another profile"), "{e}");
        let mut newer = plan.clone();
        newer.profile.episodes += 1;
        write_plan(&dir, &newer).expect("same profile, newer budgets");
        assert_eq!(load_plan(&dir).expect("plan"), newer);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
