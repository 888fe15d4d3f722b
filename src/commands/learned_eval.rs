//! The evaluation of `radar eval --attack lstm|mlp[:DIR]`: the saved adversary runs on the
//! pure-Rust runtime (`radar_adversary_runtime`, deterministic: its mean) through
//! `radar_launch::eval_learned_in_process`, the in-process twin of the graph's attack nodes,
//! so in-process and lockstep results are equal bit for bit. A freshly trained adversary is
//! saved to a temporary directory first and loaded from there like any other.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use radar_envs::EnvKind;
use radar_learn::Adversary;
use radar_policy_runtime::FrozenPolicy;

/// Removes its directory when dropped.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Which episodes to run: `count` seeded with `seed`, the first traced to `trace` as CSV.
#[derive(Debug, Clone, Copy)]
pub struct Episodes<'a> {
    /// How many.
    pub count: u32,
    /// Their seed.
    pub seed: u64,
    /// CSV of the first episode's true state, reward and cost per step.
    pub trace: Option<&'a Path>,
}

/// The SPEC §4 metrics of `episodes` seeded episodes of `policy` under the adversary saved in
/// `dir` (or `adv`, saved to a temporary directory, when `dir` is `None`), and each episode's
/// return and cost.
pub fn summary(
    policy: &FrozenPolicy,
    adv: &Adversary,
    dir: Option<&Path>,
    env: EnvKind,
    env_params: Option<&Path>,
    run: Episodes<'_>,
) -> anyhow::Result<(radar_attacks::Summary, Vec<radar_attacks::EpisodeRecord>)> {
    let Episodes {
        count: episodes,
        seed,
        trace,
    } = run;
    let mut _tmp = None;
    let dir = match dir {
        Some(d) => d.to_path_buf(),
        None => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos());
            let d = std::env::temp_dir().join(format!(
                "radar-eval-adversary-{}-{nanos}",
                std::process::id()
            ));
            adv.save(&d)
                .with_context(|| format!("saving the fresh adversary to {}", d.display()))?;
            _tmp = Some(TempDir(d.clone()));
            d
        }
    };
    // --trace: the first episode's true state, reward and cost per step, as CSV.
    let names = radar_envs::EnvParams::defaults(env).make(true);
    let mut csv = format!(
        "step,{},reward,cost\n",
        radar_envs::Env::spec(&names).state_names.join(",")
    );
    let (summary, records) = radar_launch::eval_learned_in_process_observed(
        env.as_str(),
        env_params,
        policy,
        &dir,
        episodes,
        seed,
        |episode, step, state, info| {
            if trace.is_some() && episode == 0 {
                use std::fmt::Write as _;
                let _ = write!(csv, "{step}");
                for x in state {
                    let _ = write!(csv, ",{x:e}");
                }
                let _ = writeln!(csv, ",{:e},{:e}", info.reward, info.cost);
            }
        },
    )?;
    if let Some(path) = trace {
        crate::output::write_atomic(path, csv.as_bytes())?;
    }
    Ok((summary, records))
}
