//! `radar reproduce` (SPEC §4): plans every run of the evaluation protocol, runs them with
//! resume (locally with N jobs, or one entry at a time with `run-one`, e.g. from a Slurm job
//! array), and writes `report.md` (Tables 4–6, Figures 1–2, sweeps, ablations, verdict) and
//! `results.json`.

mod aggregate;
mod claims;
mod eta;
mod exec;
pub(crate) mod figures;
mod plan;
mod report;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use clap::{Args, Subcommand};

use crate::output::write_atomic;
use plan::{Part, Profile, ProfileName, Stage};

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ReproduceArgs {
    #[command(subcommand)]
    command: Option<ReproduceCommand>,
    /// Profile: smoke (plumbing, minutes), quick (2 seeds, reduced budgets, about an hour on
    /// 2 cores), standard (the protocol's 5 seeds, 100 episodes and 200 k-step adversaries,
    /// training budgets from the learning curves: 400 k lane / 200 k grid steps), paper (the
    /// full protocol: 2 M steps, 5 seeds, 100 episodes).
    #[arg(long, default_value = "smoke")]
    profile: ProfileName,
    /// Results directory: plan.json, runs/, report.md, figures, results.json. Rerunning the
    /// same command resumes: finished runs are never redone.
    #[arg(long, required_unless_present = "plan")]
    out: Option<PathBuf>,
    /// Only write the plan into DIR (plan.json, ids-train.txt, ids-eval.txt) and exit; run its
    /// entries with `radar reproduce run-one DIR ID`.
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    plan: Option<PathBuf>,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Run only part K of N (e.g. `--part 2/3`): the plan's (benchmark, seed) groups dealt
    /// out by estimated cost, each part self-contained. Every part writes into the same
    /// --out, the report covers whatever has finished, and once every part has run it is the
    /// whole profile's (parts may run one after another or on different machines sharing the
    /// directory).
    #[arg(long, value_name = "K/N", conflicts_with_all = ["plan", "slurm"])]
    part: Option<Part>,
    /// Also write a Slurm job-array script for the plan to FILE (and do not run anything).
    #[arg(long, value_name = "FILE")]
    slurm: Option<PathBuf>,
    /// No progress lines.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Debug, Subcommand)]
enum ReproduceCommand {
    /// Run one entry of a plan into its results directory (atomic, locked; safe to run
    /// concurrently). Exit 0: done (or already done); 1: failed (recorded in failed.json);
    /// 3: held by another process; 130: interrupted (resumes next time).
    RunOne {
        /// Results directory holding plan.json.
        dir: PathBuf,
        /// Run id (a line of ids-train.txt or ids-eval.txt).
        id: String,
    },
    /// (Re)write report.md, the figures and results.json from the runs finished so far.
    Report {
        /// Results directory holding plan.json.
        dir: PathBuf,
    },
}

/// Runs `radar reproduce`; the exit code of `run-one` tells the scheduler what happened.
pub fn run(a: &ReproduceArgs) -> anyhow::Result<ExitCode> {
    match &a.command {
        Some(ReproduceCommand::RunOne { dir, id }) => {
            let plan = exec::load_plan(dir)?;
            let radar = std::env::current_exe().context("locating the radar binary")?;
            let flag = exec::interrupt_flag()?;
            let outcome = exec::run_one(dir, &plan, id, &radar, &flag)?;
            Ok(match outcome {
                exec::Outcome::Done | exec::Outcome::AlreadyDone => ExitCode::SUCCESS,
                exec::Outcome::Failed(reason) => {
                    eprintln!("{id}: failed: {}", reason.lines().next().unwrap_or(""));
                    ExitCode::from(1)
                }
                exec::Outcome::Busy => {
                    eprintln!("{id}: another process is running it");
                    ExitCode::from(exec::EXIT_BUSY)
                }
                exec::Outcome::Interrupted => ExitCode::from(exec::EXIT_INTERRUPTED),
            })
        }
        Some(ReproduceCommand::Report { dir }) => {
            let plan = exec::load_plan(dir)?;
            let path = report::write(dir, &plan)?;
            println!("wrote {}", path.display());
            Ok(ExitCode::SUCCESS)
        }
        None => {
            if a.jobs == 0 {
                bail!("--jobs must be at least 1");
            }
            let profile = Profile::builtin(a.profile);
            let p = plan::build(&profile);
            let dir = a
                .out
                .as_deref()
                .or(a.plan.as_deref())
                .context("--out DIR or --plan DIR is required")?;
            exec::write_plan(dir, &p)?;
            let trains = p.runs.iter().filter(|r| r.stage == Stage::Train).count();
            if let Some(file) = &a.slurm {
                write_slurm(file, dir, &p)?;
                println!(
                    "wrote {} ({} runs: {trains} training, {} evaluation) and the Slurm script {}",
                    dir.join("plan.json").display(),
                    p.runs.len(),
                    p.runs.len() - trains,
                    file.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            if a.plan.is_some() {
                println!(
                    "wrote {} ({} runs: {trains} training, {} evaluation); run them with `radar \
                     reproduce run-one {} ID` (ids in ids-train.txt, then ids-eval.txt)",
                    dir.join("plan.json").display(),
                    p.runs.len(),
                    p.runs.len() - trains,
                    dir.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            let flag = exec::interrupt_flag()?;
            let todo = match a.part {
                Some(part) => p.part(part),
                None => p.clone(),
            };
            if !a.quiet {
                let share = todo.runs.iter().map(|r| r.cost).sum::<u64>() as f64 * 100.0
                    / p.runs.iter().map(|r| r.cost).sum::<u64>().max(1) as f64;
                let of_part = a
                    .part
                    .map(|k| {
                        format!(
                            ", part {k}: {} runs, {share:.0} % of the work",
                            todo.runs.len()
                        )
                    })
                    .unwrap_or_default();
                eprintln!(
                    "[reproduce] profile {}: {} runs ({trains} training){of_part} into {}, {} \
                     job(s)",
                    a.profile,
                    p.runs.len(),
                    dir.display(),
                    a.jobs
                );
            }
            let counts = exec::run_plan(dir, &todo, &p, a.jobs, a.quiet, &flag)?;
            if flag.load(std::sync::atomic::Ordering::SeqCst) {
                eprintln!(
                    "[reproduce] interrupted: rerun the same command to resume ({} of {} runs{} \
                     done)",
                    counts.done,
                    todo.runs.len(),
                    a.part.map(|k| format!(" of part {k}")).unwrap_or_default()
                );
                return Ok(ExitCode::from(exec::EXIT_INTERRUPTED));
            }
            let path = report::write(dir, &p)?;
            println!(
                "wrote {} ({} runs done, {} failed{})",
                path.display(),
                counts.done,
                counts.failed,
                a.part
                    .map(|k| format!(" in part {k}; the report covers every part finished so far"))
                    .unwrap_or_default()
            );
            Ok(if counts.failed > 0 {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
    }
}

/// A Slurm job-array script for the plan in `dir`: submit it twice (training, then evaluation
/// after it), as its header says.
fn write_slurm(file: &Path, dir: &Path, p: &plan::Plan) -> anyhow::Result<()> {
    let trains = p.runs.iter().filter(|r| r.stage == Stage::Train).count();
    let evals = p.runs.len() - trains;
    let abs = std::path::absolute(dir).with_context(|| format!("{}", dir.display()))?;
    let d = abs.display().to_string();
    if d.contains('\'') {
        bail!("{d}: a results directory with a quote in its path cannot go into a script");
    }
    let script = format!(
        r#"#!/bin/bash
# RADAR reproduction, profile {profile}: {total} runs in {d}
# ({trains} training runs, then {evals} evaluation runs that need them).
#
# Submit both stages; the evaluations start when the training array has ended:
#   train=$(sbatch --parsable --array=0-{tlast} {file} train)
#   sbatch --dependency=afterany:$train --array=0-{elast} {file} eval
# (append %N to an --array range to cap concurrent tasks, e.g. --array=0-{tlast}%50).
# Each task runs one entry with `radar reproduce run-one`: finished runs are skipped, a
# preempted or timed-out training run resumes from its checkpoint when resubmitted, a
# failed one is recorded in its failed.json. When all have ended:
#   radar reproduce report '{d}'
#SBATCH --job-name=radar-{profile}
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=24:00:00
#SBATCH --output={d}/slurm/%A_%a.out
set -euo pipefail
stage="${{1:?usage: {file} train|eval}}"
case "$stage" in train|eval) ;; *) echo "stage must be train or eval" >&2; exit 2 ;; esac
dir='{d}'
# One CPU per task: the trainer keeps to one thread (its results do not depend on the count).
export RADAR_LEARNER_THREADS="${{RADAR_LEARNER_THREADS:-1}}"
id=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$dir/ids-$stage.txt")
[ -n "$id" ] || {{ echo "no run $SLURM_ARRAY_TASK_ID in $dir/ids-$stage.txt" >&2; exit 2; }}
exec "${{RADAR:-radar}}" reproduce run-one "$dir" "$id"
"#,
        profile = p.profile.name,
        total = p.runs.len(),
        tlast = trains.saturating_sub(1),
        elast = evals.saturating_sub(1),
        file = file.display(),
    );
    std::fs::create_dir_all(abs.join("slurm"))
        .with_context(|| format!("{}: cannot create", abs.join("slurm").display()))?;
    write_atomic(file, script.as_bytes())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(file, std::fs::Permissions::from_mode(0o755))
            .with_context(|| format!("{}: cannot make executable", file.display()))?;
    }
    Ok(())
}
