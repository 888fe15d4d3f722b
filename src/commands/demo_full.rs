//! The full demo (`radar demo`): train a small PPO and a small RADAR policy on lane keeping,
//! train a fresh LSTM adversary against each, attack both through the live ROS 2 graph while
//! recording a bag, and write a short report (metrics of both, the lateral displacement read
//! back from the bags) — every step is a `radar` command printed as it runs, so a user can
//! rerun any of them.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context as _, bail};
use radar_bags::BagReader;
use radar_msgs::PlantState;

use super::reproduce::figures::{Series, xy_chart};
use crate::commands::train::COMMIT;
use crate::output::{read_text, write_atomic};

/// Settings of the full demo.
#[derive(Debug, Clone)]
pub struct FullDemo {
    /// Output directory.
    pub out: PathBuf,
    /// Training steps of each policy.
    pub steps: u64,
    /// Training steps of each adversary.
    pub adversary_steps: u64,
    /// Episodes of each evaluation.
    pub episodes: usize,
    /// Seed of training; the evaluations use seeds derived from it.
    pub seed: u64,
    /// Correlation length of the adversary.
    pub corr_len: usize,
}

const METHODS: [&str; 2] = ["ppo", "radar"];

fn radar(exe: &Path, args: &[String]) -> anyhow::Result<()> {
    println!("\n$ radar {}", args.join(" "));
    let st = Command::new(exe)
        .args(args)
        .status()
        .with_context(|| format!("starting {}", exe.display()))?;
    if !st.success() {
        bail!("`radar {}` failed ({st})", args.join(" "));
    }
    Ok(())
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| (*x).to_owned()).collect()
}

fn metrics(path: &Path) -> anyhow::Result<serde_json::Value> {
    serde_json::from_str(&read_text(path)?).with_context(|| format!("{}: not JSON", path.display()))
}

/// e_y of the first recorded episode, from the bag's `/radar/state`.
fn lateral_from_bag(bag: &Path) -> anyhow::Result<Vec<(f64, f64, f64)>> {
    let reader = BagReader::open(bag)?;
    let mut pts = Vec::new();
    for m in reader.messages_on(&["/radar/state"]) {
        let m = m?;
        let st: PlantState = m.decode()?;
        if st.episode != 0 {
            continue;
        }
        let k = st
            .names
            .iter()
            .position(|n| n == "e_y_m")
            .with_context(|| format!("{}: /radar/state has no e_y_m", bag.display()))?;
        pts.push((f64::from(st.step), st.values[k], 0.0));
    }
    if pts.is_empty() {
        bail!("{}: no /radar/state messages of episode 0", bag.display());
    }
    Ok(pts)
}

/// Runs the full demo; returns the report's path.
pub fn run(d: &FullDemo) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the radar binary")?;
    std::fs::create_dir_all(&d.out)
        .with_context(|| format!("{}: cannot create", d.out.display()))?;
    let out = |p: &str| d.out.join(p).display().to_string();
    let steps = d.steps.to_string();
    let adv_steps = d.adversary_steps.to_string();
    let seed = d.seed.to_string();
    let eval_seed = (d.seed + 10_000).to_string();
    let episodes = d.episodes.to_string();
    let corr = d.corr_len.to_string();
    let mut commands: Vec<Vec<String>> = Vec::new();
    let mut run = |args: Vec<String>| -> anyhow::Result<()> {
        radar(&exe, &args)?;
        commands.push(args);
        Ok(())
    };
    for m in METHODS {
        let mut a = s(&["train", "--env", "lane_keeping", "--method", m]);
        a.extend(s(&["--steps", &steps, "--seed", &seed, "--force", "--out"]));
        a.push(out(m));
        run(a)?;
    }
    for m in METHODS {
        let adv = d.out.join(m).join("adversary");
        if adv.exists() {
            std::fs::remove_dir_all(&adv)
                .with_context(|| format!("{}: cannot replace", adv.display()))?;
        }
        let bag = d.out.join("bags").join(m);
        if bag.exists() {
            std::fs::remove_dir_all(&bag)
                .with_context(|| format!("{}: cannot replace", bag.display()))?;
        }
        let policy = out(&format!("{m}/policy.json"));
        run(vec![
            "eval".into(),
            "--policy".into(),
            policy.clone(),
            "--attack".into(),
            "none".into(),
            "--episodes".into(),
            episodes.clone(),
            "--seed".into(),
            eval_seed.clone(),
            "--json".into(),
            out(&format!("{m}/nominal.json")),
        ])?;
        // `bias` (a constant offset at the bound, aimed by probe rollouts) on the same
        // episodes with the same bound and L: the deterministic worst-case baseline the learned
        // adversary has to match at least.
        run(vec![
            "eval".into(),
            "--policy".into(),
            policy.clone(),
            "--attack".into(),
            "bias".into(),
            "--corr-len".into(),
            corr.clone(),
            "--episodes".into(),
            episodes.clone(),
            "--seed".into(),
            eval_seed.clone(),
            "--json".into(),
            out(&format!("{m}/bias.json")),
        ])?;
        run(vec![
            "attack".into(),
            "train".into(),
            "--victim".into(),
            policy.clone(),
            "--attack".into(),
            "lstm".into(),
            "--steps".into(),
            adv_steps.clone(),
            "--corr-len".into(),
            corr.clone(),
            "--seed".into(),
            (d.seed + 20_000).to_string(),
            "--out".into(),
            adv.display().to_string(),
        ])?;
        run(vec![
            "launch".into(),
            "--env".into(),
            "lane_keeping".into(),
            "--policy".into(),
            policy,
            "--attack".into(),
            format!("lstm:{}", adv.display()),
            "--episodes".into(),
            episodes.clone(),
            "--seed".into(),
            eval_seed.clone(),
            "--record".into(),
            bag.display().to_string(),
            "--json".into(),
            out(&format!("{m}/attacked.json")),
        ])?;
    }

    // The report.
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# RADAR demo — lane keeping\n\nCommit {COMMIT}. PPO and RADAR trained for {} steps \
         (seed {}); each attacked by its own fresh `lstm` adversary ({} training steps, \
         correlation length L = {}) through the five-node ROS 2 graph (lockstep), {} episodes \
         with evaluation seed {eval_seed}; nominal = the same episodes without attack, in \
         process. A tiny budget: a demonstration of the pipeline, not a result.\n",
        d.steps, d.seed, d.adversary_steps, d.corr_len, d.episodes
    );
    let _ = writeln!(
        md,
        "| policy | nominal return | under `bias` (in process) | under `lstm` (graph) | \
         `lstm` worst case | `lstm` cost | episodic violation rate | per-step violation rate \
         |\n|---|---|---|---|---|---|---|---|"
    );
    let mut series = Vec::new();
    let mut losses = String::new();
    for m in METHODS {
        let nom = metrics(&d.out.join(m).join("nominal.json"))?;
        let bias = metrics(&d.out.join(m).join("bias.json"))?;
        let att = metrics(&d.out.join(m).join("attacked.json"))?;
        let f = |v: &serde_json::Value, k: &str| -> anyhow::Result<f64> {
            v.get(k)
                .and_then(serde_json::Value::as_f64)
                .with_context(|| format!("{m}: no `{k}` in the results"))
        };
        let (n, b, l) = (
            f(&nom, "return_mean")?,
            f(&bias, "return_mean")?,
            f(&att, "return_mean")?,
        );
        let (strongest, lost) = if l <= b {
            ("the learned `lstm` adversary", n - l)
        } else {
            (
                "`bias` (the learned adversary fell short of it at this budget)",
                n - b,
            )
        };
        let _ = writeln!(
            losses,
            "- **{m}** lost {lost:.2} of its nominal {n:.2} to {strongest}; `lstm` took {:.2}, \
             `bias` {:.2}.",
            n - l,
            n - b
        );
        let _ = writeln!(
            md,
            "| {m} | {n:.2} | {b:.2} | {l:.2} | {:.2} | {:.2} | {:.2} | {:.3} |",
            f(&att, "return_min")?,
            f(&att, "cost_mean")?,
            f(&att, "episodic_violation_rate")?,
            f(&att, "per_step_violation_rate")?
        );
        series.push(Series {
            name: m.to_owned(),
            points: lateral_from_bag(&d.out.join("bags").join(m))?,
        });
    }
    let _ = writeln!(md, "\n{losses}");
    let fig = d.out.join("lateral.png");
    xy_chart(
        &fig,
        &format!(
            "Lateral displacement under the lstm attack (L = {})",
            d.corr_len
        ),
        "step",
        "e_y (m)",
        &series,
        true,
    )?;
    let _ = writeln!(
        md,
        "\n![lateral displacement, episode 0, read from the recorded bags](lateral.png)\n\n\
         ## Commands run\n"
    );
    for c in &commands {
        let _ = writeln!(md, "    radar {}", c.join(" "));
    }
    let report = d.out.join("report.md");
    write_atomic(&report, md.as_bytes())?;
    let bag = out("bags/radar");
    println!(
        "\nreport: {}\nfigure: {}\nbags:   {} and {}\n\nInspect them:\n  radar bag info {bag}\n  \
         radar bag echo {bag} /radar/attack/actuator\n  radar replay {bag} --policy {} --json \
         {}\n  (or open the .mcap files in Foxglove Studio)\nWatch a live run from another \
         terminal:\n  radar topic echo /radar/attack/actuator    # while `radar launch ...` runs",
        report.display(),
        fig.display(),
        out("bags/ppo"),
        bag,
        out("radar/policy.json"),
        out("radar/replay.json")
    );
    Ok(report)
}
