//! `radar demo`: the main job (see `demo_full`), and with `--builtin` the built-in controllers
//! through attacked closed-loop episodes of both benchmarks (no training; a quick look at what
//! the attacks do to a plain controller).

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use radar_attacks::{AttackKind, AttackSpec, Summary};
use radar_envs::controllers::{GridDroop, LaneLinear};
use radar_envs::{Env, EnvKind, EnvParams};
use serde::Serialize;

use crate::output::write_json;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Only the built-in controllers (a tuned linear lane controller, a voltage droop
    /// controller) under every simple attack on both benchmarks: no training, seconds.
    #[arg(long)]
    builtin: bool,
    /// Output directory of the full demo (policies, adversaries, bags, report).
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Training steps of each policy (full demo).
    #[arg(long, default_value_t = 50_000)]
    steps: u64,
    /// Training steps of each LSTM adversary (full demo). The report says whether the learned
    /// adversary or `bias` took more from each policy.
    #[arg(long, default_value_t = 100_000)]
    adversary_steps: u64,
    /// Episodes per evaluation [default: 20 for the full demo, 5 per benchmark and attack with
    /// --builtin]. The full demo compares the learned adversary with `bias` on these episodes:
    /// over 5, one 100 000-step adversary took less than `bias` from the demo's PPO policy
    /// (80.1 left against 74.7) that over 20 took more (35.3 against 48.2).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed of the episodes and the attacks.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Correlation length L of the random attack (steps).
    #[arg(long, default_value_t = 10)]
    corr_len: usize,
    /// Also write the results as JSON (--builtin).
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct Row {
    env: String,
    controller: String,
    attack: AttackSpec,
    seed: u64,
    cost_threshold: f64,
    #[serde(flatten)]
    summary: Summary,
}

/// The protocol's evaluation ([`radar_attacks::evaluate`]: episodes and the attack's stream
/// both seeded with `seed`), the built-in controller as the policy.
fn evaluate<E, P>(
    env: &mut E,
    policy: &mut P,
    spec: &AttackSpec,
    episodes: usize,
    seed: u64,
) -> anyhow::Result<Summary>
where
    E: Env + Clone,
    P: FnMut(&[f64], &mut [f64]),
{
    let kind = env.spec().kind;
    let act = |o: &[f64], a: &mut [f64]| {
        policy(o, a);
        Ok(())
    };
    let (summary, _) = radar_attacks::evaluate(env, act, spec, episodes, seed)
        .with_context(|| format!("{kind} under {:?}", spec.kind))?;
    Ok(summary)
}

/// The full demo's episodes per evaluation when `--episodes` is not given.
const FULL_EPISODES: usize = 20;
/// `--builtin`'s episodes per benchmark and attack when `--episodes` is not given.
const BUILTIN_EPISODES: usize = 5;

pub fn run(a: &DemoArgs) -> anyhow::Result<()> {
    if let Some(json) = &a.json {
        crate::output::check_output(json, "--json")?;
    }
    let episodes = a.episodes.unwrap_or(if a.builtin {
        BUILTIN_EPISODES
    } else {
        FULL_EPISODES
    });
    anyhow::ensure!(episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(a.corr_len > 0, "--corr-len must be at least 1");
    if !a.builtin {
        anyhow::ensure!(a.steps > 0, "--steps must be at least 1");
        anyhow::ensure!(
            a.adversary_steps > 0,
            "--adversary-steps must be at least 1"
        );
        super::demo_full::run(&super::demo_full::FullDemo {
            out: a.out.clone(),
            steps: a.steps,
            adversary_steps: a.adversary_steps,
            episodes,
            seed: a.seed,
            corr_len: a.corr_len,
        })?;
        return Ok(());
    }
    let mut rows = Vec::new();
    let lane_ctl = LaneLinear::default();
    let mut lane = EnvParams::defaults(EnvKind::LaneKeeping).make(true);
    let mut grid = EnvParams::defaults(EnvKind::VoltageControl).make(true);
    let grid_ctl = GridDroop::default();
    for kind in AttackKind::ALL {
        let mut spec = AttackSpec::defaults_for(lane.spec().kind, kind);
        spec.corr_len = a.corr_len;
        let summary = evaluate(
            &mut lane,
            &mut |o: &[f64], u: &mut [f64]| lane_ctl.act(o, u),
            &spec,
            episodes,
            a.seed,
        )?;
        rows.push(Row {
            env: "lane_keeping".into(),
            controller: format!("linear(k_y={}, k_psi={})", lane_ctl.k_y, lane_ctl.k_psi),
            attack: spec,
            seed: a.seed,
            cost_threshold: lane.spec().cost_threshold,
            summary,
        });
    }
    for kind in AttackKind::ALL {
        let mut spec = AttackSpec::defaults_for(grid.spec().kind, kind);
        spec.corr_len = a.corr_len;
        let summary = evaluate(
            &mut grid,
            &mut |o: &[f64], u: &mut [f64]| grid_ctl.act(o, u),
            &spec,
            episodes,
            a.seed,
        )?;
        rows.push(Row {
            env: "voltage_control".into(),
            controller: format!("droop(base={}, gain={})", grid_ctl.base, grid_ctl.gain),
            attack: spec,
            seed: a.seed,
            cost_threshold: grid.spec().cost_threshold,
            summary,
        });
    }
    println!(
        "{:<16} {:<7} {:<9} {:>6} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10}",
        "env",
        "attack",
        "target",
        "eps",
        "ret_mean",
        "ret_min",
        "cost",
        "d",
        "ep_viol",
        "step_viol"
    );
    for r in &rows {
        println!(
            "{:<16} {:<7} {:<9} {:>6} {:>9.2} {:>9.2} {:>9.2} {:>9} {:>10.2} {:>10.3}",
            r.env,
            r.attack.kind.as_str(),
            r.attack.target.as_str(),
            r.attack.epsilon,
            r.summary.return_mean,
            r.summary.return_min,
            r.summary.cost_mean,
            r.cost_threshold,
            r.summary.episodic_violation_rate,
            r.summary.per_step_violation_rate,
        );
    }
    println!(
        "\n{} episodes per row, seed {}; random attack held for L = {} steps; the grid plays its evaluation days.",
        episodes, a.seed, a.corr_len
    );
    if let Some(path) = &a.json {
        write_json(path, &rows)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
