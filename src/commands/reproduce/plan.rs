//! The evaluation plan of SPEC §4: every run (training of method × benchmark × seed, its
//! evaluations under no attack, per-step `pgd`, a fresh time-correlated `lstm` adversary, the
//! ε and correlation-length sweeps, the ablations) as a list of `radar` command lines with
//! their dependencies. The plan is data (`plan.json`): the local scheduler, `run-one` and the
//! Slurm script all execute the same entries.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::str::FromStr;

use anyhow::{Context as _, bail};
use serde::{Deserialize, Serialize};

/// Every training method of SPEC §3, in the order of the paper's tables.
pub const METHODS: [&str; 9] = [
    "ppo",
    "pgd_at",
    "rarl",
    "cpo",
    "sa_ppo",
    "rs_rl",
    "rsrl",
    "radar",
    "radar_step",
];

/// The benchmarks, lane keeping first.
pub const ENVS: [&str; 2] = ["lane_keeping", "voltage_control"];

/// The evaluation profiles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProfileName {
    /// Plumbing check: every method, table and figure, tiny budgets (minutes).
    Smoke,
    /// Reduced steps and seeds (about an hour on 2 cores).
    Quick,
    /// Five seeds, every method and ablation, the protocol's evaluation (100 episodes, fresh
    /// adversaries at 200 k steps, the L sweep on both benchmarks), budgets from the learning
    /// curves instead of the paper's 2 M steps.
    Standard,
    /// The full protocol: 2 M steps, 5 seeds, 100 episodes.
    Paper,
}

impl ProfileName {
    /// The id as written on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ProfileName::Smoke => "smoke",
            ProfileName::Quick => "quick",
            ProfileName::Standard => "standard",
            ProfileName::Paper => "paper",
        }
    }
}

impl fmt::Display for ProfileName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ProfileName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "smoke" => Ok(ProfileName::Smoke),
            "quick" => Ok(ProfileName::Quick),
            "standard" => Ok(ProfileName::Standard),
            "paper" => Ok(ProfileName::Paper),
            _ => Err(format!(
                "unknown profile `{s}` (smoke, quick, standard, paper)"
            )),
        }
    }
}

/// What a profile runs; every reduction against the paper's protocol is a field here, and the
/// report prints them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// Which profile.
    pub name: ProfileName,
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Training steps per run, lane keeping.
    pub steps_lane: u64,
    /// Training steps per run, voltage control.
    pub steps_grid: u64,
    /// `rollout_len` override (`None`: the Table 2 default of 2048).
    pub rollout_len: Option<usize>,
    /// Evaluation episodes per (policy, attack).
    pub episodes: u32,
    /// Training steps of each fresh evaluation adversary (SPEC: 200 k).
    pub adversary_steps: u64,
    /// The attack of the ε sweep (Figure 1).
    pub sweep_attack: String,
    /// ε values of the sweep, lane keeping (SPEC §4).
    pub eps_lane: Vec<f64>,
    /// ε values of the sweep, voltage control.
    pub eps_grid: Vec<f64>,
    /// Correlation lengths of the time-correlated sweep.
    pub corr_lens: Vec<usize>,
    /// Benchmarks the correlation-length sweep runs on.
    pub corr_len_envs: Vec<String>,
    /// Methods the correlation-length sweep runs for (empty: every method; plans written
    /// before the field existed read as empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub corr_len_methods: Vec<String>,
    /// Threshold scales d× of the Pareto fronts and the d ablation (besides 1).
    pub d_scales: Vec<f64>,
    /// β schedules of the ablation (besides `adaptive`).
    pub beta_schedules: Vec<String>,
}

impl Profile {
    /// The built-in profile `name`.
    pub fn builtin(name: ProfileName) -> Profile {
        let eps_lane = vec![0.0, 0.025, 0.05, 0.075, 0.1];
        let eps_grid = vec![0.0, 0.01, 0.02, 0.03, 0.05];
        match name {
            ProfileName::Smoke => Profile {
                name,
                seeds: vec![1],
                steps_lane: 1024,
                steps_grid: 1024,
                rollout_len: Some(512),
                episodes: 2,
                adversary_steps: 512,
                sweep_attack: "pgd".into(),
                eps_lane: vec![0.0, 0.1],
                eps_grid: vec![0.0, 0.05],
                corr_lens: vec![1, 10],
                corr_len_envs: vec!["lane_keeping".into()],
                corr_len_methods: Vec::new(),
                d_scales: vec![0.5, 2.0],
                beta_schedules: vec!["fixed:0.1".into(), "none".into()],
            },
            ProfileName::Quick => Profile {
                name,
                seeds: vec![1, 2],
                steps_lane: 150_000,
                steps_grid: 30_000,
                rollout_len: None,
                episodes: 20,
                adversary_steps: 100_000,
                sweep_attack: "pgd".into(),
                eps_lane,
                eps_grid,
                corr_lens: vec![1, 10, 20, 50],
                corr_len_envs: vec!["lane_keeping".into()],
                corr_len_methods: Vec::new(),
                d_scales: vec![0.5, 2.0],
                beta_schedules: vec!["fixed:0.1".into(), "none".into()],
            },
            ProfileName::Standard => Profile {
                name,
                seeds: vec![1, 2, 3, 4, 5],
                steps_lane: STANDARD_STEPS_LANE,
                steps_grid: STANDARD_STEPS_GRID,
                rollout_len: None,
                episodes: 100,
                adversary_steps: 200_000,
                sweep_attack: "pgd".into(),
                eps_lane,
                eps_grid,
                corr_lens: vec![1, 10, 20, 50],
                corr_len_envs: ENVS.iter().map(|s| (*s).to_owned()).collect(),
                corr_len_methods: ["ppo", "rarl", "rsrl", "radar", "radar_step"]
                    .iter()
                    .map(|s| (*s).to_owned())
                    .collect(),
                d_scales: vec![0.5, 2.0],
                beta_schedules: vec!["fixed:0.1".into(), "none".into()],
            },
            ProfileName::Paper => Profile {
                name,
                seeds: vec![1, 2, 3, 4, 5],
                steps_lane: 2_000_000,
                steps_grid: 2_000_000,
                rollout_len: None,
                episodes: 100,
                adversary_steps: 200_000,
                sweep_attack: "lstm".into(),
                eps_lane,
                eps_grid,
                corr_lens: vec![1, 10, 20, 50],
                corr_len_envs: ENVS.iter().map(|s| (*s).to_owned()).collect(),
                corr_len_methods: Vec::new(),
                d_scales: vec![0.5, 2.0],
                beta_schedules: vec!["fixed:0.1".into(), "none".into()],
            },
        }
    }

    /// Training steps on benchmark `env`.
    pub fn steps(&self, env: &str) -> u64 {
        if env == "voltage_control" {
            self.steps_grid
        } else {
            self.steps_lane
        }
    }

    /// The ε sweep on benchmark `env`.
    pub fn eps(&self, env: &str) -> &[f64] {
        if env == "voltage_control" {
            &self.eps_grid
        } else {
            &self.eps_lane
        }
    }
}

/// One training configuration: a method plus the overrides of an ablation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// Method id (`radar train --method`).
    pub method: String,
    /// Name in ids and tables: the method, or `method@ablation` (e.g. `radar@d0.5`).
    pub name: String,
    /// `-p key=value` overrides.
    pub overrides: Vec<String>,
}

impl Variant {
    fn plain(method: &str) -> Variant {
        Variant {
            method: method.into(),
            name: method.into(),
            overrides: Vec::new(),
        }
    }
}

/// Whether a run trains or evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// `radar train`.
    Train,
    /// `radar eval` (and `radar attack train` before it, for saved adversaries).
    Eval,
}

/// What an evaluation measures, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalInfo {
    /// The training run evaluated.
    pub train: String,
    /// Attack kind (`none`, `pgd`, `lstm`, ...).
    pub attack: String,
    /// ε (`None`: the attack's default).
    pub epsilon: Option<f64>,
    /// Correlation length (`None`: the attack's default).
    pub corr_len: Option<usize>,
    /// Evaluation seed.
    pub seed: u64,
}

/// One entry of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    /// Unique id, also the run's directory under `runs/` (e.g.
    /// `train/lane_keeping/radar/s1`).
    pub id: String,
    /// Train or eval.
    pub stage: Stage,
    /// Benchmark.
    pub env: String,
    /// Training variant (of the run itself or of the policy it evaluates).
    pub variant: Variant,
    /// Training seed (of the run or of the evaluated policy).
    pub seed: u64,
    /// For evaluations: what is measured.
    pub eval: Option<EvalInfo>,
    /// Ids that must have finished first.
    pub deps: Vec<String>,
    /// `radar` command lines run in order, in the results directory (paths relative to it).
    pub commands: Vec<Vec<String>>,
    /// Relative cost estimate (environment steps), for the ETA.
    pub cost: u64,
}

impl Run {
    /// The run's directory, relative to the results directory.
    pub fn dir(&self) -> String {
        format!("runs/{}", self.id)
    }
}

/// The whole plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Format tag.
    pub format: String,
    /// The profile it was made from.
    pub profile: Profile,
    /// Every run, dependencies before dependants.
    pub runs: Vec<Run>,
}

/// Training steps of the standard profile on lane keeping, from the learning curves (README,
/// "Reproducing the paper's evaluation").
pub const STANDARD_STEPS_LANE: u64 = 400_000;
/// … and on voltage control.
pub const STANDARD_STEPS_GRID: u64 = 200_000;

/// Correlation length of the main time-correlated evaluation (every policy; the paper's
/// Figure 3 attack).
pub const MAIN_CORR_LEN: usize = 10;

/// The time-correlated attacks of SPEC §4 (each evaluated as `{attack}-L{L}`): Table 4's
/// "strongest time-correlated attack" of a policy is the one of these with the lowest mean
/// return over seeds.
pub const CORRELATED_ATTACKS: [&str; 5] = ["lstm", "es", "bias", "ou", "random"];

/// The policies whose lateral displacement Figure 3 shows (lane keeping, L = 10 attack).
pub const FIG3_METHODS: [&str; 4] = ["ppo", "pgd_at", "rarl", "radar"];

/// The format tag of `plan.json`.
pub const PLAN_FORMAT: &str = "radar-reproduce-plan-v1";

fn fmt_num(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

/// The training variants of a profile: every method, then the ablations of `radar` (β
/// schedules, d scales) and the d scales of `rsrl` (its Pareto front).
pub fn variants(profile: &Profile) -> Vec<Variant> {
    let mut out: Vec<Variant> = METHODS.iter().map(|m| Variant::plain(m)).collect();
    for schedule in &profile.beta_schedules {
        out.push(Variant {
            method: "radar".into(),
            name: format!("radar@beta-{}", schedule.replace(':', "")),
            overrides: vec![format!("lagrangian.schedule={schedule}")],
        });
    }
    for method in ["radar", "rsrl"] {
        for &d in &profile.d_scales {
            out.push(Variant {
                method: method.into(),
                name: format!("{method}@d{}", fmt_num(d)),
                overrides: vec![format!("lagrangian.threshold_scale={}", fmt_num(d))],
            });
        }
    }
    out
}

/// Evaluation seed of a policy trained with `seed`: disjoint from every training seed (the
/// trainer's own evaluation uses its own offset too).
pub fn eval_seed(seed: u64) -> u64 {
    10_000 + seed
}

/// Builds the plan of `profile`.
pub fn build(profile: &Profile) -> Plan {
    let mut runs = Vec::new();
    for env in ENVS {
        for variant in variants(profile) {
            let is_method = variant.name == variant.method;
            for &seed in &profile.seeds {
                let train_id = format!("train/{env}/{}/s{seed}", variant.name);
                let mut cmd: Vec<String> = [
                    "train",
                    "--env",
                    env,
                    "--method",
                    &variant.method,
                    "--quiet",
                ]
                .iter()
                .map(|s| (*s).to_owned())
                .collect();
                cmd.extend([
                    "--steps".into(),
                    profile.steps(env).to_string(),
                    "--seed".into(),
                    seed.to_string(),
                ]);
                if let Some(r) = profile.rollout_len {
                    cmd.extend(["-p".into(), format!("rollout_len={r}")]);
                }
                for o in &variant.overrides {
                    cmd.extend(["-p".into(), o.clone()]);
                }
                cmd.extend(["--out".into(), format!("runs/{train_id}")]);
                runs.push(Run {
                    id: train_id.clone(),
                    stage: Stage::Train,
                    env: env.into(),
                    variant: variant.clone(),
                    seed,
                    eval: None,
                    deps: Vec::new(),
                    commands: vec![cmd],
                    cost: profile.steps(env),
                });
                let mut evals: Vec<(String, Option<f64>, Option<usize>)> = vec![
                    ("none".into(), None, None),
                    ("pgd".into(), None, None),
                    ("lstm".into(), None, Some(MAIN_CORR_LEN)),
                ];
                if is_method {
                    // Table 4's strongest time-correlated attack is the minimum over every
                    // one of them (SPEC §4), so each is evaluated at the main L.
                    for attack in CORRELATED_ATTACKS.iter().filter(|a| **a != "lstm") {
                        evals.push(((*attack).into(), None, Some(MAIN_CORR_LEN)));
                    }
                    for &e in profile.eps(env) {
                        if e > 0.0 {
                            let l = (profile.sweep_attack == "lstm").then_some(MAIN_CORR_LEN);
                            evals.push((profile.sweep_attack.clone(), Some(e), l));
                        }
                    }
                    let swept = profile.corr_len_methods.is_empty()
                        || profile.corr_len_methods.contains(&variant.method);
                    if swept && profile.corr_len_envs.iter().any(|c| c == env) {
                        for &l in &profile.corr_lens {
                            evals.push(("lstm".into(), None, Some(l)));
                        }
                    }
                }
                let mut seen = BTreeSet::new();
                for (attack, epsilon, corr_len) in evals {
                    let mut tag = attack.clone();
                    if let Some(e) = epsilon {
                        tag.push_str(&format!("-eps{}", fmt_num(e)));
                    }
                    if let Some(l) = corr_len {
                        tag.push_str(&format!("-L{l}"));
                    }
                    if !seen.insert(tag.clone()) {
                        continue;
                    }
                    let id = format!("eval/{env}/{}/s{seed}/{tag}", variant.name);
                    let es = eval_seed(seed);
                    let policy = format!("runs/{train_id}/policy.json");
                    let mut commands = Vec::new();
                    // A learned adversary is trained first and kept beside the result (its
                    // own seed, distinct from the episodes'), then evaluated from its folder.
                    let learned = attack == "lstm" || attack == "mlp";
                    let attack_arg = if learned {
                        let adv = format!("runs/{id}/adversary");
                        let mut train = vec![
                            "attack".into(),
                            "train".into(),
                            "--victim".into(),
                            policy.clone(),
                            "--attack".into(),
                            attack.clone(),
                            "--steps".into(),
                            profile.adversary_steps.to_string(),
                            "--seed".into(),
                            (es ^ 0xad5e_ed00).to_string(),
                        ];
                        if let Some(e) = epsilon {
                            train.extend(["--epsilon".into(), fmt_num(e)]);
                        }
                        if let Some(l) = corr_len {
                            train.extend(["--corr-len".into(), l.to_string()]);
                        }
                        train.extend(["--out".into(), adv.clone()]);
                        commands.push(train);
                        format!("{attack}:{adv}")
                    } else {
                        attack.clone()
                    };
                    let mut cmd: Vec<String> = vec![
                        "eval".into(),
                        "--policy".into(),
                        policy,
                        "--attack".into(),
                        attack_arg,
                        "--episodes".into(),
                        profile.episodes.to_string(),
                        "--seed".into(),
                        es.to_string(),
                    ];
                    if let (false, Some(e)) = (learned, epsilon) {
                        cmd.extend(["--epsilon".into(), fmt_num(e)]);
                    }
                    if let (false, Some(l)) = (learned, corr_len) {
                        cmd.extend(["--corr-len".into(), l.to_string()]);
                    }
                    // `radar eval --attack es` trains its ES adversary itself.
                    let fresh_es = attack == "es";
                    if fresh_es {
                        cmd.extend([
                            "--adversary-steps".into(),
                            profile.adversary_steps.to_string(),
                        ]);
                    }
                    cmd.extend(["--json".into(), format!("runs/{id}/eval.json")]);
                    // Figure 3: one traced episode under the same adversary.
                    let traced = env == "lane_keeping"
                        && attack == "lstm"
                        && corr_len == Some(MAIN_CORR_LEN)
                        && epsilon.is_none()
                        && FIG3_METHODS.contains(&variant.name.as_str());
                    let trace = traced.then(|| {
                        let mut t = cmd[..cmd.len() - 2].to_vec();
                        if let Some(k) = t.iter().position(|a| a == "--episodes") {
                            t[k + 1] = "1".into();
                        }
                        t.extend(["--trace".into(), format!("runs/{id}/trace.csv")]);
                        t
                    });
                    commands.push(cmd);
                    commands.extend(trace);
                    let episode_steps = if env == "voltage_control" { 288 } else { 200 };
                    runs.push(Run {
                        id,
                        stage: Stage::Eval,
                        env: env.into(),
                        variant: variant.clone(),
                        seed,
                        eval: Some(EvalInfo {
                            train: train_id.clone(),
                            attack,
                            epsilon,
                            corr_len,
                            seed: es,
                        }),
                        deps: vec![train_id.clone()],
                        commands,
                        cost: u64::from(profile.episodes) * episode_steps
                            + if learned || fresh_es {
                                profile.adversary_steps
                            } else {
                                0
                            },
                    });
                }
            }
        }
    }
    Plan {
        format: PLAN_FORMAT.into(),
        profile: profile.clone(),
        runs,
    }
}

/// One of `n` parts of a plan (`--part k/n`, 1 ≤ k ≤ n).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Part {
    pub k: usize,
    pub n: usize,
}

impl FromStr for Part {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("`{s}`: expected K/N with 1 <= K <= N (e.g. 2/3)");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Part { k, n })
    }
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl Plan {
    /// The runs of part `part`: the plan's (benchmark, training seed) groups — a training run
    /// and every evaluation of its policy share one, so no run depends on another part — dealt
    /// out by estimated cost, the costliest group first to the part with the least so far (the
    /// lowest-numbered on ties). The same plan always gives the same parts, and the parts
    /// together are the plan.
    pub fn part(&self, part: Part) -> Plan {
        let mut groups: BTreeMap<(String, u64), u64> = BTreeMap::new();
        for r in &self.runs {
            *groups.entry((r.env.clone(), r.seed)).or_default() += r.cost;
        }
        let mut order: Vec<((String, u64), u64)> = groups.into_iter().collect();
        order.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        let mut load = vec![0u64; part.n];
        let mut owner: BTreeMap<(String, u64), usize> = BTreeMap::new();
        for (key, cost) in order {
            let (i, _) = load
                .iter()
                .enumerate()
                .min_by_key(|(i, l)| (**l, *i))
                .unwrap_or((0, &0));
            load[i] += cost;
            owner.insert(key, i);
        }
        Plan {
            format: self.format.clone(),
            profile: self.profile.clone(),
            runs: self
                .runs
                .iter()
                .filter(|r| owner.get(&(r.env.clone(), r.seed)) == Some(&(part.k - 1)))
                .cloned()
                .collect(),
        }
    }

    /// The run with id `id`.
    pub fn get(&self, id: &str) -> anyhow::Result<&Run> {
        self.runs
            .iter()
            .find(|r| r.id == id)
            .with_context(|| format!("no run `{id}` in the plan (see plan.json or ids.txt)"))
    }

    /// Checks ids are unique and dependencies come first.
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.format != PLAN_FORMAT {
            bail!(
                "plan.json: format `{}`, expected `{PLAN_FORMAT}`",
                self.format
            );
        }
        let mut seen = BTreeSet::new();
        for r in &self.runs {
            for d in &r.deps {
                if !seen.contains(d.as_str()) {
                    bail!(
                        "plan.json: run `{}` depends on `{d}`, which is not before it",
                        r.id
                    );
                }
            }
            if !seen.insert(r.id.as_str()) {
                bail!("plan.json: run id `{}` appears twice", r.id);
            }
            if r.id
                .split('/')
                .any(|p| p.is_empty() || p == "." || p == "..")
            {
                bail!("plan.json: run id `{}` is not a clean relative path", r.id);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoke_plan_covers_every_method_both_benchmarks_and_is_valid() {
        let plan = build(&Profile::builtin(ProfileName::Smoke));
        plan.validate().expect("valid");
        for env in ENVS {
            for m in METHODS {
                let id = format!("train/{env}/{m}/s1");
                plan.get(&id).expect("trained");
                for tag in [
                    "none",
                    "pgd",
                    "lstm-L10",
                    "es-L10",
                    "bias-L10",
                    "ou-L10",
                    "random-L10",
                ] {
                    plan.get(&format!("eval/{env}/{m}/s1/{tag}"))
                        .expect("evaluated");
                }
            }
        }
        plan.get("eval/lane_keeping/ppo/s1/lstm-L1")
            .expect("L sweep");
        plan.get("eval/lane_keeping/ppo/s1/pgd-eps0.1")
            .expect("eps sweep");
        plan.get("train/voltage_control/radar@d0.5/s1")
            .expect("d ablation");
        plan.get("train/lane_keeping/radar@beta-fixed0.1/s1")
            .expect("beta");
        assert!(plan.get("eval/voltage_control/ppo/s1/lstm-L1").is_err());
        assert!(
            plan.get("eval/lane_keeping/radar@d0.5/s1/pgd-eps0.1")
                .is_err(),
            "sweeps only for the methods"
        );
        let es = plan.get("eval/lane_keeping/ppo/s1/es-L10").expect("es");
        let cmd = es.commands[0].join(" ");
        assert!(
            cmd.contains("--attack es --episodes")
                && cmd.contains("--corr-len 10")
                && cmd.contains(&format!(
                    "--adversary-steps {}",
                    plan.profile.adversary_steps
                )),
            "{cmd}"
        );
        assert_eq!(es.commands.len(), 1, "no trace outside the lstm runs");
    }

    #[test]
    fn the_standard_plan_lists_every_cell_of_tables_4_to_6_and_the_figures() {
        let plan = build(&Profile::builtin(ProfileName::Standard));
        plan.validate().expect("valid");
        let p = &plan.profile;
        assert_eq!(
            (p.seeds.len(), p.episodes, p.adversary_steps),
            (5, 100, 200_000)
        );
        let swept = ["ppo", "rarl", "rsrl", "radar", "radar_step"];
        let ablations = [
            "radar@beta-fixed0.1",
            "radar@beta-none",
            "radar@d0.5",
            "radar@d2.0",
            "rsrl@d0.5",
            "rsrl@d2.0",
        ];
        for env in ENVS {
            for seed in 1..=5 {
                for m in METHODS {
                    plan.get(&format!("train/{env}/{m}/s{seed}"))
                        .expect("trained");
                    // Table 4: nominal, per-step and every time-correlated attack at L = 10.
                    for tag in [
                        "none",
                        "pgd",
                        "lstm-L10",
                        "es-L10",
                        "bias-L10",
                        "ou-L10",
                        "random-L10",
                    ] {
                        plan.get(&format!("eval/{env}/{m}/s{seed}/{tag}"))
                            .expect("Table 4 cell");
                    }
                    // Figure 1: the ε sweep.
                    for &e in p.eps(env).iter().filter(|e| **e > 0.0) {
                        plan.get(&format!("eval/{env}/{m}/s{seed}/pgd-eps{}", fmt_num(e)))
                            .expect("Figure 1 cell");
                    }
                    // The L sweep on both benchmarks for the five methods, no other.
                    for l in [1, 20, 50] {
                        let cell = plan.get(&format!("eval/{env}/{m}/s{seed}/lstm-L{l}"));
                        assert_eq!(cell.is_ok(), swept.contains(&m), "{env} {m} L{l}");
                    }
                }
                // Table 5 and Figure 2: the ablations and the d scales.
                for v in ablations {
                    plan.get(&format!("train/{env}/{v}/s{seed}"))
                        .expect("ablation");
                    for tag in ["none", "pgd", "lstm-L10"] {
                        plan.get(&format!("eval/{env}/{v}/s{seed}/{tag}"))
                            .expect("ablation cell");
                    }
                }
            }
        }
        // The protocol's budgets in the command lines.
        let lstm = plan
            .get("eval/voltage_control/radar/s5/lstm-L50")
            .expect("cell");
        let all = lstm
            .commands
            .iter()
            .map(|c| c.join(" "))
            .collect::<Vec<_>>()
            .join("\n");
        assert!(
            all.contains("--steps 200000") && all.contains("--episodes 100"),
            "{all}"
        );
        let train = plan.get("train/lane_keeping/ppo/s3").expect("train");
        assert!(
            train.commands[0]
                .join(" ")
                .contains(&format!("--steps {STANDARD_STEPS_LANE}")),
            "{:?}",
            train.commands
        );
    }

    #[test]
    fn parts_split_a_plan_into_balanced_self_contained_pieces() {
        let plan = build(&Profile::builtin(ProfileName::Standard));
        let total: u64 = plan.runs.iter().map(|r| r.cost).sum();
        let n = 3;
        let mut seen = BTreeSet::new();
        for k in 1..=n {
            let part = plan.part(Part { k, n });
            part.validate().expect("every dependency inside the part");
            let cost: u64 = part.runs.iter().map(|r| r.cost).sum();
            assert!(
                cost * 10 <= total * 4,
                "part {k}/{n} holds {cost} of {total}"
            );
            for r in &part.runs {
                assert!(seen.insert(r.id.clone()), "{} in two parts", r.id);
            }
            assert_eq!(part.runs, plan.part(Part { k, n }).runs, "deterministic");
        }
        assert_eq!(
            seen.len(),
            plan.runs.len(),
            "the parts together are the plan"
        );
        assert_eq!("2/3".parse::<Part>(), Ok(Part { k: 2, n: 3 }));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
            assert!(bad.parse::<Part>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_plan_with_a_dependency_after_its_dependant_is_refused() {
        let mut plan = build(&Profile::builtin(ProfileName::Smoke));
        plan.runs.swap(0, 1);
        let e = plan.validate().expect_err("refused").to_string();
        assert!(e.contains("depends on"), "{e}");
        let mut plan = build(&Profile::builtin(ProfileName::Smoke));
        plan.runs[1].id = "../x".into();
        assert!(plan.validate().is_err());
    }

    #[test]
    fn profiles_parse_and_paper_is_the_full_protocol() {
        assert_eq!("quick".parse::<ProfileName>(), Ok(ProfileName::Quick));
        assert_eq!("standard".parse::<ProfileName>(), Ok(ProfileName::Standard));
        assert!("full".parse::<ProfileName>().is_err());
        let p = Profile::builtin(ProfileName::Paper);
        assert_eq!(
            (p.seeds.len(), p.steps_lane, p.episodes),
            (5, 2_000_000, 100)
        );
        assert_eq!(p.adversary_steps, 200_000);
    }
}
