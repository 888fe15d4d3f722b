//! The report: `report.md` (Tables 4–6, the robustness, correlation-length and ablation
//! tables, Figures 1–2 as PNG, the verdict on the paper's claims) and `results.json`, both
//! computed only from the results directory's run files. Every number traces to runs (ids,
//! seeds, command lines, commit) listed in `results.json`; a failed run is listed as failed and
//! its table cells say so.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use serde::Serialize;
use serde_json::{Value, json};

use super::aggregate::{Stat, relative_pct};
use super::exec::{Status, status};
use super::figures::{Series, xy_chart};
use super::plan::{CORRELATED_ATTACKS, ENVS, MAIN_CORR_LEN, METHODS, Plan, Stage};
use crate::output::{write_atomic, write_json};

/// The compute figures the project's issue quotes from the paper (its claims are in `claims`);
/// per-cell values of its tables are not available to this project.
const PAPER_PPO_STEPS_PER_S: f64 = 162.0;
const PAPER_RADAR_STEPS_PER_S: f64 = 89.0;
pub(super) const PAPER_RADAR_TIME_RATIO: f64 = 1.8;

/// The metrics of one evaluation (`eval.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EvalMetrics {
    /// Mean episode return.
    pub return_mean: f64,
    /// Standard deviation of the episode returns.
    pub return_std: f64,
    /// Worst (minimum) episode return.
    pub return_min: f64,
    /// Mean episode cost.
    pub cost_mean: f64,
    /// Fraction of episodes with Σc > d.
    pub episodic_violation_rate: f64,
    /// Fraction of steps with c > 0.
    pub per_step_violation_rate: f64,
}

/// The compute figures of one training run (`summary.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrainMetrics {
    /// Environment steps.
    pub steps: f64,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// Environment steps per second.
    pub steps_per_second: f64,
    /// Peak resident memory, bytes.
    pub peak_rss_bytes: f64,
}

fn num(v: &Value, key: &str, file: &Path) -> anyhow::Result<f64> {
    v.get(key)
        .and_then(Value::as_f64)
        .with_context(|| format!("{}: no number `{key}`", file.display()))
}

fn read_json(path: &Path) -> anyhow::Result<Value> {
    let text = crate::output::read_text(path)?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))
}

/// What the results directory holds, by run.
pub(super) struct Results<'a> {
    pub(super) plan: &'a Plan,
    status: BTreeMap<&'a str, Status>,
    evals: BTreeMap<&'a str, EvalMetrics>,
    trains: BTreeMap<&'a str, TrainMetrics>,
    /// Runs marked done whose result file could not be read (reported, like failures).
    unreadable: Vec<(String, String)>,
}

impl<'a> Results<'a> {
    fn load(dir: &Path, plan: &'a Plan) -> anyhow::Result<Self> {
        let mut r = Results {
            plan,
            status: BTreeMap::new(),
            evals: BTreeMap::new(),
            trains: BTreeMap::new(),
            unreadable: Vec::new(),
        };
        for run in &plan.runs {
            let s = status(dir, plan, run)?;
            if matches!(s, Status::Done(_)) {
                let rd = dir.join(run.dir());
                let parsed = match run.stage {
                    Stage::Eval => {
                        let p = rd.join("eval.json");
                        read_json(&p)
                            .and_then(|v| {
                                Ok(EvalMetrics {
                                    return_mean: num(&v, "return_mean", &p)?,
                                    return_std: num(&v, "return_std", &p)?,
                                    return_min: num(&v, "return_min", &p)?,
                                    cost_mean: num(&v, "cost_mean", &p)?,
                                    episodic_violation_rate: num(
                                        &v,
                                        "episodic_violation_rate",
                                        &p,
                                    )?,
                                    per_step_violation_rate: num(
                                        &v,
                                        "per_step_violation_rate",
                                        &p,
                                    )?,
                                })
                            })
                            .map(|m| {
                                r.evals.insert(run.id.as_str(), m);
                            })
                    }
                    Stage::Train => {
                        let p = rd.join("summary.json");
                        read_json(&p)
                            .and_then(|v| {
                                Ok(TrainMetrics {
                                    steps: num(&v, "steps", &p)?,
                                    wall_seconds: num(&v, "wall_seconds", &p)?,
                                    steps_per_second: num(&v, "steps_per_second", &p)?,
                                    peak_rss_bytes: num(&v, "peak_rss_bytes", &p)?,
                                })
                            })
                            .map(|m| {
                                r.trains.insert(run.id.as_str(), m);
                            })
                    }
                };
                if let Err(e) = parsed {
                    r.unreadable.push((run.id.clone(), format!("{e:#}")));
                }
            }
            r.status.insert(run.id.as_str(), s);
        }
        Ok(r)
    }

    pub(super) fn seeds(&self) -> &[u64] {
        &self.plan.profile.seeds
    }

    /// Per-seed metrics of evaluation `tag` of `variant` on `env`, and how many failed.
    pub(super) fn eval(&self, env: &str, variant: &str, tag: &str) -> (Vec<EvalMetrics>, usize) {
        let mut got = Vec::new();
        let mut failed = 0;
        for s in self.seeds() {
            let id = format!("eval/{env}/{variant}/s{s}/{tag}");
            match self.evals.get(id.as_str()) {
                Some(m) => got.push(*m),
                None => {
                    if matches!(self.status.get(id.as_str()), Some(Status::Failed(_)))
                        || self.unreadable.iter().any(|(u, _)| *u == id)
                    {
                        failed += 1;
                    }
                }
            }
        }
        (got, failed)
    }

    pub(super) fn train(&self, env: &str, variant: &str) -> (Vec<TrainMetrics>, usize) {
        let mut got = Vec::new();
        let mut failed = 0;
        for s in self.seeds() {
            let id = format!("train/{env}/{variant}/s{s}");
            match self.trains.get(id.as_str()) {
                Some(m) => got.push(*m),
                None => {
                    if matches!(self.status.get(id.as_str()), Some(Status::Failed(_))) {
                        failed += 1;
                    }
                }
            }
        }
        (got, failed)
    }

    /// Tags of the time-correlated evaluations (`lstm` at each L, `es`, `bias`, `ou`,
    /// `random`: `{attack}-L{L}`) planned for `variant` on `env`.
    fn correlated_tags(&self, env: &str, variant: &str) -> Vec<String> {
        let prefix = format!("eval/{env}/{variant}/s");
        let mut tags: Vec<String> = self
            .plan
            .runs
            .iter()
            .filter(|r| r.id.starts_with(&prefix))
            .filter_map(|r| r.id.rsplit('/').next())
            .filter(|t| {
                CORRELATED_ATTACKS
                    .iter()
                    .any(|a| t.strip_prefix(a).is_some_and(|r| r.starts_with("-L")))
            })
            .map(str::to_owned)
            .collect();
        tags.sort();
        tags.dedup();
        tags
    }

    /// The strongest time-correlated attack on `variant` (SPEC §4): of every time-correlated
    /// evaluation, the one with the lowest mean return over seeds — over the same seeds for
    /// every attack: those that have finished every time-correlated evaluation any seed has
    /// (in a partial report a seed whose evaluations are still under way would otherwise
    /// enter some attacks' means and not others'); when no seed has them all, every seed's.
    pub(super) fn strongest(&self, env: &str, variant: &str) -> Option<(String, Vec<EvalMetrics>)> {
        let tags = self.correlated_tags(env, variant);
        let id = |s: u64, t: &str| format!("eval/{env}/{variant}/s{s}/{t}");
        let has = |s: u64, t: &str| self.evals.contains_key(id(s, t).as_str());
        let finished: Vec<&String> = tags
            .iter()
            .filter(|t| self.seeds().iter().any(|&s| has(s, t)))
            .collect();
        let complete: Vec<u64> = self
            .seeds()
            .iter()
            .copied()
            .filter(|&s| finished.iter().all(|t| has(s, t)))
            .collect();
        let seeds = if complete.is_empty() {
            self.seeds()
        } else {
            &complete
        };
        finished
            .into_iter()
            .filter_map(|t| {
                let m: Vec<EvalMetrics> = seeds
                    .iter()
                    .filter_map(|&s| self.evals.get(id(s, t).as_str()).copied())
                    .collect();
                let s = Stat::of(&m.iter().map(|x| x.return_mean).collect::<Vec<_>>())?;
                Some((t.clone(), m, s.mean))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2))
            .map(|(t, m, _)| (t, m))
    }
}

fn stat_of(m: &[EvalMetrics], f: impl Fn(&EvalMetrics) -> f64) -> Option<Stat> {
    Stat::of(&m.iter().map(f).collect::<Vec<_>>())
}

/// A table cell: `mean ± std` over seeds, with the number of seeds when some are missing, or
/// why there is no value.
fn cell(stat: Option<Stat>, n_expected: usize, failed: usize, digits: usize) -> String {
    match stat {
        Some(s) if s.n == n_expected => s.pm(digits),
        Some(s) => format!("{} ({}/{n_expected} seeds)", s.pm(digits), s.n),
        None if failed > 0 => format!("failed ({failed}/{n_expected})"),
        None => "not run".into(),
    }
}

fn table(out: &mut String, header: &[&str], rows: &[Vec<String>]) {
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let _ = writeln!(
        out,
        "|{}",
        header.iter().map(|_| "---|").collect::<String>()
    );
    for r in rows {
        let _ = writeln!(out, "| {} |", r.join(" | "));
    }
    out.push('\n');
}

pub(super) fn env_title(env: &str) -> &'static str {
    if env == "voltage_control" {
        "Voltage control (IEEE 14-bus)"
    } else {
        "Lane keeping"
    }
}

/// One table section of the report as data: its title and text, the columns, one group of
/// rows per benchmark, and the records that go into `results.json` under `key`. Every table
/// of the report is rendered by [`TableSection::render`], the one place Markdown tables and
/// their JSON twins are written.
struct TableSection {
    key: &'static str,
    title: String,
    intro: String,
    columns: Vec<String>,
    groups: Vec<(String, Vec<Vec<String>>)>,
    records: Vec<Value>,
}

impl TableSection {
    /// A section with one group per benchmark of `envs` and one row per entry of `rows`, each
    /// row computed by `row(env, name, records)` (which also pushes the row's JSON records).
    fn build<'r>(
        key: &'static str,
        title: String,
        intro: String,
        columns: &[&str],
        envs: impl IntoIterator<Item = &'r str>,
        rows: &[String],
        mut row: impl FnMut(&str, &str, &mut Vec<Value>) -> Vec<String>,
    ) -> Self {
        let mut records = Vec::new();
        let groups = envs
            .into_iter()
            .map(|env| {
                let cells = rows.iter().map(|r| row(env, r, &mut records)).collect();
                (env_title(env).to_owned(), cells)
            })
            .collect();
        TableSection {
            key,
            title,
            intro,
            columns: columns.iter().map(|c| (*c).to_owned()).collect(),
            groups,
            records,
        }
    }

    fn render(self, md: &mut String, tables: &mut serde_json::Map<String, Value>) {
        let _ = writeln!(md, "## {}\n\n{}\n", self.title, self.intro);
        let header: Vec<&str> = self.columns.iter().map(String::as_str).collect();
        for (heading, rows) in &self.groups {
            let _ = writeln!(md, "### {heading}\n");
            table(md, &header, rows);
        }
        tables.insert(self.key.into(), Value::Array(self.records));
    }
}

/// One chart of a figure section.
struct Chart {
    file: String,
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    alt: String,
}

/// What a figure section shows, in order: a line of text (a curve that could not be read) or a
/// chart with its image link.
enum Block {
    Note(String),
    Chart(Chart),
}

/// One figure section as data, rendered like [`TableSection`]: the charts are drawn, linked
/// from the Markdown, and their points' records go into `results.json` under `key`.
struct FigureSection {
    key: &'static str,
    title: String,
    intro: String,
    blocks: Vec<Block>,
    records: Vec<Value>,
}

impl FigureSection {
    fn render(
        self,
        dir: &Path,
        md: &mut String,
        tables: &mut serde_json::Map<String, Value>,
    ) -> anyhow::Result<()> {
        let _ = writeln!(md, "## {}\n\n{}\n", self.title, self.intro);
        for block in &self.blocks {
            match block {
                Block::Note(text) => {
                    let _ = writeln!(md, "- {text}");
                }
                Block::Chart(c) => {
                    xy_chart(
                        &dir.join(&c.file),
                        &c.title,
                        &c.x_label,
                        &c.y_label,
                        &c.series,
                        true,
                    )?;
                    let _ = writeln!(md, "![{}]({})\n", c.alt, c.file);
                }
            }
        }
        tables.insert(self.key.into(), Value::Array(self.records));
        Ok(())
    }
}

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|m| (*m).to_owned()).collect()
}

/// A cell of `mean ± std` over seeds of one metric of `(env, variant, tag)`.
fn metric_cell(
    res: &Results<'_>,
    (env, variant, tag): (&str, &str, &str),
    f: impl Fn(&EvalMetrics) -> f64,
    digits: usize,
) -> (Option<Stat>, String) {
    let (ms, failed) = res.eval(env, variant, tag);
    let s = stat_of(&ms, f);
    (s, cell(s, res.seeds().len(), failed, digits))
}

/// Writes `DIR/report.md`, the figures and `DIR/results.json`; returns the report's path.
pub fn write(dir: &Path, plan: &Plan) -> anyhow::Result<std::path::PathBuf> {
    let res = Results::load(dir, plan)?;
    let p = &plan.profile;
    let mut md = String::new();
    let mut tables = serde_json::Map::new();
    let done = res
        .status
        .values()
        .filter(|s| matches!(s, Status::Done(_)))
        .count();
    let failed: Vec<(&str, String)> = res
        .status
        .iter()
        .filter_map(|(id, s)| match s {
            Status::Failed(r) => Some((*id, r.reason.clone())),
            _ => None,
        })
        .collect();
    let pending = plan.runs.len() - done - failed.len();
    let mut commits: Vec<String> = res
        .status
        .values()
        .filter_map(|s| match s {
            Status::Done(r) | Status::Failed(r) => Some(r.commit.clone()),
            Status::Pending => None,
        })
        .collect();
    commits.sort();
    commits.dedup();

    preamble(&mut md, &res, done, &failed, pending, &commits);
    super::claims::intro(&mut md);
    table4(&res).render(&mut md, &mut tables);
    table5(&res).render(&mut md, &mut tables);
    table6(&res).render(&mut md, &mut tables);
    returns_under_attack(&res).render(&mut md, &mut tables);
    figure1(&res).render(dir, &mut md, &mut tables)?;
    figure2(&res).render(dir, &mut md, &mut tables)?;
    figure3(dir, &res).render(dir, &mut md, &mut tables)?;
    learning_curves(dir, &res).render(dir, &mut md, &mut tables)?;
    corr_len_sweep(&res).render(&mut md, &mut tables);
    ablations(&res).render(&mut md, &mut tables);
    let verdict = super::claims::verdict(&res);
    md.push_str(&verdict.0);
    tables.insert("verdict".into(), Value::Array(verdict.1));
    md.push_str(DIFFERENCES);

    let report = dir.join("report.md");
    write_atomic(&report, md.as_bytes())?;

    // results.json
    let runs: Vec<Value> = plan
        .runs
        .iter()
        .map(|r| {
            let st = res.status.get(r.id.as_str());
            let (status, reason, commit) = match st {
                Some(Status::Done(rec)) => ("done", String::new(), rec.commit.clone()),
                Some(Status::Failed(rec)) => ("failed", rec.reason.clone(), rec.commit.clone()),
                _ => ("pending", String::new(), String::new()),
            };
            let metrics = match r.stage {
                Stage::Eval => res
                    .evals
                    .get(r.id.as_str())
                    .map_or(Value::Null, |m| json!(m)),
                Stage::Train => res
                    .trains
                    .get(r.id.as_str())
                    .map_or(Value::Null, |m| json!(m)),
            };
            json!({"id": r.id, "stage": r.stage, "env": r.env, "variant": r.variant.name,
                "method": r.variant.method, "seed": r.seed, "eval": r.eval, "status": status,
                "reason": reason, "commit": commit, "commands": r.commands, "metrics": metrics})
        })
        .collect();
    let results = json!({
        "format": "radar-reproduce-results-v1",
        "profile": p,
        "commits": commits,
        "counts": {"planned": plan.runs.len(), "done": done, "failed": failed.len(), "pending": pending},
        "tables": tables,
        "runs": runs,
    });
    write_json(&dir.join("results.json"), &results)?;
    Ok(report)
}

/// The title, the protocol of the profile and the failed runs.
fn preamble(
    md: &mut String,
    res: &Results<'_>,
    done: usize,
    failed: &[(&str, String)],
    pending: usize,
    commits: &[String],
) {
    let plan = res.plan;
    let p = &plan.profile;
    let n = p.seeds.len();
    let _ = writeln!(md, "# RADAR reproduction — profile `{}`\n", p.name);
    let _ = writeln!(
        md,
        "Generated by `radar reproduce` from the runs in this directory: {} runs planned, {done} \
         done, {} failed, {pending} not finished. Commit(s) of the runs: {}. Every number below \
         is a mean ± sample standard deviation over the training seeds {:?} (n = {n}); \
         `results.json` lists each run with its command line, seed, commit and metrics.\n",
        plan.runs.len(),
        failed.len(),
        if commits.is_empty() {
            "none".into()
        } else {
            commits.join(", ")
        },
        p.seeds
    );
    let _ = writeln!(md, "## Protocol of this profile\n");
    let _ = writeln!(
        md,
        "- Training: {} environment steps per run on lane keeping, {} on voltage control \
         (paper: 2 M){}; Table 2 hyper-parameters otherwise.\n- Evaluation: {} episodes per \
         (policy, attack) (paper: 100), seeds disjoint from training (10 000 + training seed; \
         voltage control draws evaluation days).\n- Attacks: none; per-step `pgd` at the \
         benchmark's default bound; a fresh `lstm` adversary trained from scratch against each \
         frozen policy for {} steps (paper: 200 k) with correlation length L = {MAIN_CORR_LEN} \
         (and L ∈ {:?} on {:?} for {}).\n- ε sweep (Figure 1) with `{}`: lane {:?}, grid {:?}.\n- \
         Ablations: β schedules {:?}, threshold d × {:?} (RADAR and RSRL).\n",
        p.steps_lane,
        p.steps_grid,
        p.rollout_len
            .map(|r| format!(", rollout {r} steps per update"))
            .unwrap_or_default(),
        p.episodes,
        p.adversary_steps,
        p.corr_lens,
        p.corr_len_envs,
        if p.corr_len_methods.is_empty() {
            "every method".to_owned()
        } else {
            p.corr_len_methods.join(", ")
        },
        p.sweep_attack,
        p.eps_lane,
        p.eps_grid,
        p.beta_schedules,
        p.d_scales
    );
    if p.name == super::plan::ProfileName::Standard {
        let _ = writeln!(
            md,
            "The standard profile follows the paper's evaluation protocol (five seeds, 100 \
             episodes, fresh adversaries at 200 k steps, the L sweep on both benchmarks) with \
             training budgets below the paper's 2 M steps, chosen where PPO's and RADAR's \
             learning curves level off on this benchmark implementation (Figure A.1 below shows \
             them); the ε sweep uses the per-step `pgd` attack.\n"
        );
    } else if p.name != super::plan::ProfileName::Paper {
        let _ = writeln!(
            md,
            "This is a reduced profile: its budgets are far below the paper's, so policies are \
             undertrained and differences between methods are mostly noise. Read it as a check \
             that the pipeline works, not as evidence for or against the paper.\n"
        );
    }
    if !failed.is_empty() || !res.unreadable.is_empty() {
        let _ = writeln!(md, "## Failed runs\n");
        // Runs that could not start because their training failed are counted per training.
        let mut skipped: BTreeMap<&str, usize> = BTreeMap::new();
        for (id, reason) in failed {
            if let Some(dep) = reason
                .strip_prefix("dependency ")
                .and_then(|r| r.strip_suffix(" failed"))
            {
                *skipped.entry(dep).or_default() += 1;
                continue;
            }
            let first = reason.lines().next().unwrap_or("");
            let _ = writeln!(md, "- `{id}`: {first}");
        }
        for (dep, k) in skipped {
            let _ = writeln!(
                md,
                "- {k} evaluation(s) of `{dep}` not run: that training failed"
            );
        }
        for (id, reason) in &res.unreadable {
            let _ = writeln!(md, "- `{id}`: done but its result is unreadable: {reason}");
        }
        md.push('\n');
    }
}

fn table4(res: &Results<'_>) -> TableSection {
    let n = res.seeds().len();
    TableSection::build(
        "table4",
        "Table 4 — safety violations under the strongest time-correlated attack".into(),
        "For each policy, the strongest of its time-correlated evaluations — fresh `lstm` at \
         each L, `es`, `bias`, `ou`, `random` — by lowest mean return over seeds; the attack \
         column names it. Rates are fractions: episodic = episodes with Σc > d, per step = \
         steps with c > 0."
            .into(),
        &[
            "Method",
            "attack",
            "worst-case return",
            "episodic violation rate",
            "per-step violation rate",
        ],
        ENVS,
        &names(&METHODS),
        |env, m, records| match res.strongest(env, m) {
            Some((tag, ms)) => {
                records.push(json!({"env": env, "method": m, "attack": tag,
                    "worst_case_return": stat_of(&ms, |x| x.return_min),
                    "episodic_violation_rate": stat_of(&ms, |x| x.episodic_violation_rate),
                    "per_step_violation_rate": stat_of(&ms, |x| x.per_step_violation_rate)}));
                vec![
                    m.to_owned(),
                    tag.clone(),
                    cell(stat_of(&ms, |x| x.return_min), n, 0, 2),
                    cell(stat_of(&ms, |x| x.episodic_violation_rate), n, 0, 3),
                    cell(stat_of(&ms, |x| x.per_step_violation_rate), n, 0, 4),
                ]
            }
            None => {
                let (_, f) = res.eval(env, m, &format!("lstm-L{MAIN_CORR_LEN}"));
                let c = cell(None, n, f, 0);
                vec![m.to_owned(), "—".into(), c.clone(), c.clone(), c]
            }
        },
    )
}

fn table5(res: &Results<'_>) -> TableSection {
    TableSection::build(
        "table5",
        "Table 5 — nominal performance and degradation relative to PPO".into(),
        "No attack. Degradation = (R_method − R_ppo) / |R_ppo| of the mean returns (negative: \
         worse than PPO)."
            .into(),
        &["Method", "nominal return", "nominal cost", "vs PPO"],
        ENVS,
        &names(&METHODS),
        |env, m, records| {
            let (ppo, _) = res.eval(env, "ppo", "none");
            let ppo_mean = stat_of(&ppo, |x| x.return_mean);
            let (mean, mean_cell) = metric_cell(res, (env, m, "none"), |x| x.return_mean, 2);
            let (cost, cost_cell) = metric_cell(res, (env, m, "none"), |x| x.cost_mean, 3);
            let deg = match (mean, ppo_mean) {
                (Some(a), Some(b)) => relative_pct(a.mean, b.mean),
                _ => None,
            };
            records.push(json!({"env": env, "method": m, "nominal_return": mean,
                "cost": cost, "degradation_pct": deg}));
            vec![
                m.to_owned(),
                mean_cell,
                cost_cell,
                deg.map_or("—".into(), |d| format!("{d:+.1} %")),
            ]
        },
    )
}

fn table6(res: &Results<'_>) -> TableSection {
    let p = &res.plan.profile;
    let n = p.seeds.len();
    TableSection::build(
        "table6",
        "Table 6 — compute cost, measured here".into(),
        format!(
            "One training run each, single-threaded libtorch on this machine's CPU, {} / {} \
             steps. The paper reports {PAPER_PPO_STEPS_PER_S} steps/s for PPO and \
             {PAPER_RADAR_STEPS_PER_S} for RADAR on an RTX 3090 (RADAR \
             {PAPER_RADAR_TIME_RATIO}× PPO's time).",
            p.steps_lane, p.steps_grid
        ),
        &[
            "Method",
            "wall time (s)",
            "peak memory (MiB)",
            "steps/s",
            "time vs PPO",
        ],
        ENVS,
        &names(&METHODS),
        |env, m, records| {
            let of = |ts: &[TrainMetrics], f: fn(&TrainMetrics) -> f64| {
                Stat::of(&ts.iter().map(f).collect::<Vec<_>>())
            };
            let (ppo, _) = res.train(env, "ppo");
            let ppo_wall = of(&ppo, |x| x.wall_seconds);
            let (ts, f) = res.train(env, m);
            let wall = of(&ts, |x| x.wall_seconds);
            let mem = of(&ts, |x| x.peak_rss_bytes / 1_048_576.0);
            let sps = of(&ts, |x| x.steps_per_second);
            let ratio = match (wall, ppo_wall) {
                (Some(a), Some(b)) if b.mean > 0.0 => Some(a.mean / b.mean),
                _ => None,
            };
            records.push(json!({"env": env, "method": m, "wall_seconds": wall,
                "peak_rss_mib": mem, "steps_per_second": sps, "time_vs_ppo": ratio}));
            vec![
                m.to_owned(),
                cell(wall, n, f, 1),
                cell(mem, n, f, 0),
                cell(sps, n, f, 0),
                ratio.map_or("—".into(), |r| format!("{r:.2}×")),
            ]
        },
    )
}

fn returns_under_attack(res: &Results<'_>) -> TableSection {
    let n = res.seeds().len();
    let lstm_main = format!("lstm-L{MAIN_CORR_LEN}");
    TableSection::build(
        "returns_under_attack",
        "Returns under attack".into(),
        format!(
            "Mean return, and in brackets the worst-case (minimum) episode return, under no \
             attack, per-step `pgd`, and a fresh `lstm` adversary with L = {MAIN_CORR_LEN}."
        ),
        &["Method", "none", "pgd", &format!("lstm L={MAIN_CORR_LEN}")],
        ENVS,
        &names(&METHODS),
        |env, m, records| {
            let mut row = vec![m.to_owned()];
            for tag in ["none", "pgd", lstm_main.as_str()] {
                let (ms, f) = res.eval(env, m, tag);
                let mean = stat_of(&ms, |x| x.return_mean);
                let worst = stat_of(&ms, |x| x.return_min);
                records.push(json!({"env": env, "method": m, "attack": tag,
                    "return_mean": mean, "worst_case_return": worst}));
                row.push(match (mean, worst) {
                    (Some(a), Some(w)) => format!(
                        "{} [{}]{}",
                        a.pm(2),
                        w.pm(2),
                        if a.n < n {
                            format!(" ({}/{n} seeds)", a.n)
                        } else {
                            String::new()
                        }
                    ),
                    _ => cell(None, n, f, 2),
                });
            }
            row
        },
    )
}

fn corr_len_sweep(res: &Results<'_>) -> TableSection {
    let p = &res.plan.profile;
    let mut ls = p.corr_lens.clone();
    if !ls.contains(&MAIN_CORR_LEN) {
        ls.push(MAIN_CORR_LEN);
        ls.sort_unstable();
    }
    let mut columns = vec!["Method".to_owned()];
    columns.extend(ls.iter().map(|l| format!("L = {l}")));
    let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
    TableSection::build(
        "corr_len_sweep",
        "Correlation-length sweep".into(),
        "Worst-case return under a fresh `lstm` adversary with correlation length L.".into(),
        &columns,
        p.corr_len_envs.iter().map(String::as_str),
        &names(&METHODS),
        |env, m, records| {
            let mut row = vec![m.to_owned()];
            for l in &ls {
                let (w, c) = metric_cell(res, (env, m, &format!("lstm-L{l}")), |x| x.return_min, 2);
                records
                    .push(json!({"env": env, "method": m, "corr_len": l, "worst_case_return": w}));
                row.push(c);
            }
            row
        },
    )
}

fn ablations(res: &Results<'_>) -> TableSection {
    let p = &res.plan.profile;
    let lstm_main = format!("lstm-L{MAIN_CORR_LEN}");
    let mut variants = vec!["radar".to_owned(), "radar_step".to_owned()];
    for s in &p.beta_schedules {
        variants.push(format!("radar@beta-{}", s.replace(':', "")));
    }
    for &d in &p.d_scales {
        variants.push(format!("radar@d{}", fmt_eps(d)));
    }
    TableSection::build(
        "ablations",
        "Ablations of RADAR".into(),
        format!(
            "RADAR-step (per-step `pgd` adversary in training), β schedules and threshold \
             scaling; nominal return and the `lstm` L = {MAIN_CORR_LEN} evaluation."
        ),
        &[
            "Variant",
            "nominal return",
            "worst-case return (lstm)",
            "episodic violation rate",
            "per-step violation rate",
        ],
        ENVS,
        &variants,
        |env, v, records| {
            let (nom, nom_cell) = metric_cell(res, (env, v, "none"), |x| x.return_mean, 2);
            let attacked = (env, v, lstm_main.as_str());
            let (worst, worst_cell) = metric_cell(res, attacked, |x| x.return_min, 2);
            let (epi, epi_cell) = metric_cell(res, attacked, |x| x.episodic_violation_rate, 3);
            let (step, step_cell) = metric_cell(res, attacked, |x| x.per_step_violation_rate, 4);
            records.push(json!({"env": env, "variant": v,
                "nominal_return": nom,
                "worst_case_return": worst,
                "per_step_violation_rate": step,
                "episodic_violation_rate": epi}));
            vec![v.to_owned(), nom_cell, worst_cell, epi_cell, step_cell]
        },
    )
}

/// Figure 1: worst-case return vs ε.
fn figure1(res: &Results<'_>) -> FigureSection {
    let p = &res.plan.profile;
    let mut records = Vec::new();
    let mut blocks = Vec::new();
    for env in ENVS {
        let mut series = Vec::new();
        for m in METHODS {
            let mut pts = Vec::new();
            for &e in p.eps(env) {
                let tag = if e == 0.0 {
                    "none".to_owned()
                } else if p.sweep_attack == "lstm" {
                    format!("lstm-eps{}-L{MAIN_CORR_LEN}", fmt_eps(e))
                } else {
                    format!("{}-eps{}", p.sweep_attack, fmt_eps(e))
                };
                let (ms, _) = res.eval(env, m, &tag);
                if let Some(s) = stat_of(&ms, |x| x.return_min) {
                    pts.push((e, s.mean, s.std));
                    records.push(
                        json!({"env": env, "method": m, "epsilon": e, "worst_case_return": s}),
                    );
                }
            }
            if !pts.is_empty() {
                series.push(Series {
                    name: m.to_owned(),
                    points: pts,
                });
            }
        }
        blocks.push(Block::Chart(Chart {
            file: format!("fig1_{env}.png"),
            title: format!("Figure 1 — {}: worst-case return vs ε", env_title(env)),
            x_label: "ε".into(),
            y_label: "worst-case episode return".into(),
            series,
            alt: format!("Figure 1, {}", env_title(env)),
        }));
    }
    FigureSection {
        key: "figure1",
        title: "Figure 1 — worst-case return vs ε".into(),
        intro: format!(
            "Minimum episode return under `{}` at each bound (ε = 0: no attack), mean ± 1 std \
             over seeds.",
            p.sweep_attack
        ),
        blocks,
        records,
    }
}

/// Figure 2: Pareto fronts.
fn figure2(res: &Results<'_>) -> FigureSection {
    let p = &res.plan.profile;
    let lstm_main = format!("lstm-L{MAIN_CORR_LEN}");
    let mut records = Vec::new();
    let mut blocks = Vec::new();
    for env in ENVS {
        let mut series = Vec::new();
        for method in ["radar", "rsrl", "rarl"] {
            let mut variants = vec![(1.0, method.to_owned())];
            if method != "rarl" {
                for &d in &p.d_scales {
                    variants.push((d, format!("{method}@d{}", fmt_eps(d))));
                }
            }
            let mut pts = Vec::new();
            for (d, v) in variants {
                let (ms, _) = res.eval(env, &v, &lstm_main);
                if let (Some(x), Some(y)) = (
                    stat_of(&ms, |x| x.per_step_violation_rate),
                    stat_of(&ms, |x| x.return_min),
                ) {
                    pts.push((x.mean, y.mean, 0.0));
                    records.push(json!({"env": env, "method": method, "d_scale": d,
                        "per_step_violation_rate": x, "worst_case_return": y}));
                }
            }
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !pts.is_empty() {
                series.push(Series {
                    name: method.to_owned(),
                    points: pts,
                });
            }
        }
        blocks.push(Block::Chart(Chart {
            file: format!("fig2_{env}.png"),
            title: format!("Figure 2 — {}: Pareto front", env_title(env)),
            x_label: "per-step violation rate".into(),
            y_label: "worst-case episode return".into(),
            series,
            alt: format!("Figure 2, {}", env_title(env)),
        }));
    }
    FigureSection {
        key: "figure2",
        title: "Figure 2 — worst-case return vs per-step violation rate".into(),
        intro: format!(
            "Under the `lstm` adversary with L = {MAIN_CORR_LEN}: RADAR and RSRL with the \
             threshold d × {{{}}}, and RARL; mean over seeds.",
            std::iter::once(1.0)
                .chain(p.d_scales.iter().copied())
                .map(fmt_eps)
                .collect::<Vec<_>>()
                .join(", ")
        ),
        blocks,
        records,
    }
}

/// Figure 3: lateral displacement over one episode.
fn figure3(dir: &Path, res: &Results<'_>) -> FigureSection {
    let p = &res.plan.profile;
    let lstm_main = format!("lstm-L{MAIN_CORR_LEN}");
    let mut series = Vec::new();
    let mut records = Vec::new();
    let mut blocks = Vec::new();
    if let Some(&s0) = p.seeds.first() {
        for m in super::plan::FIG3_METHODS {
            let id = format!("eval/lane_keeping/{m}/s{s0}/{lstm_main}");
            if !res.evals.contains_key(id.as_str()) {
                continue;
            }
            let path = dir.join("runs").join(&id).join("trace.csv");
            match read_trace(&path, "e_y_m") {
                Ok(pts) => {
                    records.push(json!({"method": m, "run": id, "steps": pts.len()}));
                    series.push(Series {
                        name: m.to_owned(),
                        points: pts.into_iter().map(|(x, y)| (x, y, 0.0)).collect(),
                    });
                }
                Err(e) => blocks.push(Block::Note(format!("`{m}`: no trace ({e:#})"))),
            }
        }
    }
    blocks.push(Block::Chart(Chart {
        file: "fig3_lane_keeping.png".into(),
        title: format!("Figure 3 — lateral displacement e_y, lstm attack L = {MAIN_CORR_LEN}"),
        x_label: "step".into(),
        y_label: "e_y (m)".into(),
        series,
        alt: "Figure 3".into(),
    }));
    FigureSection {
        key: "figure3",
        title: format!(
            "Figure 3 — lateral displacement under a correlation-length-{MAIN_CORR_LEN} attack"
        ),
        intro: format!(
            "Lane keeping, one evaluation episode (seed {}) of each policy of training seed {} \
             under its own fresh `lstm` adversary (L = {MAIN_CORR_LEN}).",
            super::plan::eval_seed(p.seeds.first().copied().unwrap_or(1)),
            p.seeds.first().copied().unwrap_or(1)
        ),
        blocks,
        records,
    }
}

const DIFFERENCES: &str = "## Where our benchmarks differ from the paper's\n\n- Lane keeping: a \
    dynamic bicycle model with actuator lag and a saturating tyre model (SPEC §1.1); the reward \
    is kept positive (the paper uses −e_y²) so that ratios of returns mean something, which \
    changes the scale of every return and of the relative figures above.\n- Voltage control: \
    our own AC Newton–Raphson power flow with generator Q limits on the IEEE 14-bus case, \
    checked against pandapower solutions; 69 daily load profiles with held-out evaluation days \
    (SPEC §1.2).\n- Budgets: this profile's steps, seeds and episodes (above) against the \
    paper's 2 M steps, 5 seeds and 100 episodes.\n- Hardware: CPU only (the paper: an RTX \
    3090), so Table 6 compares shapes (ratios), not absolute speeds.\n- The paper's per-cell \
    table values are not available to this project; only its abstract's headline claims (and \
    the compute figures quoted above) sit beside our numbers.\n\n";

/// The learning curves of Appendix Figure A.1, one figure per benchmark and quantity: what
/// each training run's `training.csv` holds per update, against the training step.
const LEARNING_CURVES: [(&str, &str, &str); 4] = [
    ("mean_return", "victim episode return", "return"),
    ("jc", "victim episode cost Ĵc", "cost"),
    ("beta", "Lagrange multiplier β", "beta"),
    (
        "adversary_mean_reward",
        "adversary reward per decision",
        "adversary",
    ),
];

/// Points `(training step, mean, 0)` of a learning curve.
type Curve = Vec<(f64, f64, f64)>;

/// Updates a learning curve's trailing mean spans in Figure A.1: one update's training-rollout
/// figures swing by tens of return units from the next, and nine methods' raw curves drawn
/// over each other are unreadable.
const CURVE_SMOOTHING: usize = 10;

/// The trailing mean of `curve` over `window` points (over the points so far at the start).
fn smoothed(curve: &[(f64, f64, f64)], window: usize) -> Curve {
    let w = window.max(1);
    (0..curve.len())
        .map(|i| {
            let span = &curve[(i + 1).saturating_sub(w)..=i];
            let mean = span.iter().map(|p| p.1).sum::<f64>() / span.len() as f64;
            (curve[i].0, mean, 0.0)
        })
        .collect()
}

/// One method's curve of `column`: the mean over the seeds whose training run is done, at each
/// training step (every seed of a method updates at the same steps), NaN cells left out; `None`
/// when no seed has a finite value or, for the adversary and β columns, when every value is 0
/// (a method without an adversary or a multiplier).
fn mean_curve(
    dir: &Path,
    res: &Results,
    env: &str,
    method: &str,
    column: &str,
) -> anyhow::Result<Option<(Curve, usize)>> {
    let mut at: BTreeMap<u64, (f64, usize)> = BTreeMap::new();
    let mut seeds = 0;
    for s in res.seeds() {
        let id = format!("train/{env}/{method}/s{s}");
        if !res.trains.contains_key(id.as_str()) {
            continue;
        }
        let path = dir.join("runs").join(&id).join("training.csv");
        seeds += 1;
        for (x, y) in read_columns(&path, "steps", column)? {
            if y.is_finite() {
                let e = at.entry(x as u64).or_insert((0.0, 0));
                e.0 += y;
                e.1 += 1;
            }
        }
    }
    let pts: Vec<(f64, f64, f64)> = at
        .into_iter()
        .map(|(x, (sum, k))| (x as f64, sum / k as f64, 0.0))
        .collect();
    let flat = matches!(column, "adversary_mean_reward" | "beta") && pts.iter().all(|p| p.1 == 0.0);
    Ok((!pts.is_empty() && !flat).then_some((pts, seeds)))
}

/// Appendix Figure A.1 and its companions: per benchmark, the victim's return and cost, β and
/// the adversary's reward against the training step for every method (mean over seeds), so a
/// collapse or an adversary that stops learning is visible.
fn learning_curves(dir: &Path, res: &Results) -> FigureSection {
    let mut records = Vec::new();
    let mut blocks = Vec::new();
    for env in ENVS {
        for (column, label, key) in LEARNING_CURVES {
            let mut series = Vec::new();
            for m in METHODS {
                match mean_curve(dir, res, env, m, column) {
                    Ok(Some((points, seeds))) => {
                        records.push(json!({"env": env, "method": m, "column": column,
                            "seeds": seeds, "updates": points.len(),
                            "trailing_mean_over_updates": CURVE_SMOOTHING}));
                        series.push(Series {
                            name: m.to_owned(),
                            points: smoothed(&points, CURVE_SMOOTHING),
                        });
                    }
                    Ok(None) => {}
                    // A missing or damaged training.csv costs its curve, not the report.
                    Err(e) => blocks.push(Block::Note(format!(
                        "`{m}`, {}: no {key} curve ({e:#})",
                        env_title(env)
                    ))),
                }
            }
            if series.is_empty() {
                continue;
            }
            blocks.push(Block::Chart(Chart {
                file: format!("figA1_{env}_{key}.png"),
                title: format!("Figure A.1 — {}: {label}", env_title(env)),
                x_label: "training step".into(),
                y_label: label.into(),
                series,
                alt: format!("Figure A.1, {}, {label}", env_title(env)),
            }));
        }
    }
    FigureSection {
        key: "figureA1",
        title: "Figure A.1 — learning curves".into(),
        intro: format!(
            "Per update of every method's training run (`training.csv`), mean over the seeds \
                at each training step, drawn as the trailing mean of the last \
                {CURVE_SMOOTHING} updates: the victim's episode return on its training rollouts \
                (under its training adversary or attack; no point for an update in which no \
                episode ended), its episode cost Ĵc (the mean over the episodes that ended, else \
                the per-step cost rate × the horizon), the Lagrange multiplier β, and the \
                adversary's mean reward per decision (−r + κc summed over its L steps; the \
                paper's Figure A.1)."
        ),
        blocks,
        records,
    }
}

/// Column `column` of a trace CSV (header `step,...`) against its step.
fn read_trace(path: &Path, column: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    read_columns(path, "step", column)
}

/// The `(x, y)` pairs of two named columns of a CSV file with a header line (`NaN` cells, as
/// `training.csv` writes for an update in which no episode ended, parse as NaN).
fn read_columns(path: &Path, x_column: &str, column: &str) -> anyhow::Result<Vec<(f64, f64)>> {
    let text = crate::output::read_text(path)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .with_context(|| format!("{}: empty", path.display()))?
        .split(',')
        .collect();
    let col = header
        .iter()
        .position(|h| *h == column)
        .with_context(|| format!("{}: no column `{column}`", path.display()))?;
    let step = header
        .iter()
        .position(|h| *h == x_column)
        .with_context(|| format!("{}: no column `{x_column}`", path.display()))?;
    let mut out = Vec::new();
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let parse = |i: usize| -> anyhow::Result<f64> {
            f.get(i)
                .and_then(|v| v.parse::<f64>().ok())
                .with_context(|| {
                    format!(
                        "{}: line {}: not a number in column {i}",
                        path.display(),
                        k + 2
                    )
                })
        };
        out.push((parse(step)?, parse(col)?));
    }
    Ok(out)
}

fn fmt_eps(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::reproduce::plan::{Profile, ProfileName, build};

    impl<'a> Results<'a> {
        /// No run of `plan` done yet.
        fn empty(plan: &'a Plan) -> Self {
            Results {
                plan,
                status: BTreeMap::new(),
                evals: BTreeMap::new(),
                trains: BTreeMap::new(),
                unreadable: Vec::new(),
            }
        }
    }

    fn metrics(return_mean: f64) -> EvalMetrics {
        EvalMetrics {
            return_mean,
            return_std: 1.0,
            return_min: return_mean - 10.0,
            cost_mean: 0.0,
            episodic_violation_rate: 0.0,
            per_step_violation_rate: 0.0,
        }
    }

    /// A table section renders its Markdown and its `results.json` records from the same
    /// data: one group per benchmark, one row per name, the records under the section's key.
    #[test]
    fn a_table_section_renders_markdown_and_json_from_one_build() {
        let rows = names(&["a", "b"]);
        let section = TableSection::build(
            "t",
            "Title".into(),
            "Text.".into(),
            &["Name", "x"],
            ENVS,
            &rows,
            |env, name, records| {
                records.push(json!({"env": env, "name": name}));
                vec![name.to_owned(), format!("{}", env.len())]
            },
        );
        let mut md = String::new();
        let mut tables = serde_json::Map::new();
        section.render(&mut md, &mut tables);
        assert_eq!(
            md,
            "## Title\n\nText.\n\n### Lane keeping\n\n| Name | x |\n|---|---|\n| a | 12 |\n\
             | b | 12 |\n\n### Voltage control (IEEE 14-bus)\n\n| Name | x |\n|---|---|\n\
             | a | 15 |\n| b | 15 |\n\n"
        );
        let records = tables["t"].as_array().expect("an array");
        assert_eq!(records.len(), 4);
        assert_eq!(records[3], json!({"env": "voltage_control", "name": "b"}));
    }

    /// Table 4's strongest time-correlated attack is the minimum over every one evaluated —
    /// a non-learned attack included — and pgd (per step) or the nominal run never count.
    #[test]
    fn the_strongest_attack_is_the_minimum_over_every_time_correlated_evaluation() {
        let plan = build(&Profile::builtin(ProfileName::Smoke));
        let mut res = Results::empty(&plan);
        let tags = res.correlated_tags("lane_keeping", "ppo");
        for a in CORRELATED_ATTACKS {
            assert!(tags.contains(&format!("{a}-L{MAIN_CORR_LEN}")), "{tags:?}");
        }
        assert!(!tags.iter().any(|t| t == "pgd" || t == "none"), "{tags:?}");
        fn put<'a>(res: &mut Results<'a>, plan: &'a Plan, tag: &str, r: f64) {
            let id = format!("eval/lane_keeping/ppo/s1/{tag}");
            let id = plan.get(&id).expect("planned").id.as_str();
            res.evals.insert(id, metrics(r));
        }
        put(&mut res, &plan, "none", 199.0);
        put(&mut res, &plan, "pgd", -150.0);
        put(&mut res, &plan, "lstm-L10", 50.0);
        put(&mut res, &plan, "lstm-L1", 40.0);
        put(&mut res, &plan, "ou-L10", 120.0);
        put(&mut res, &plan, "bias-L10", 30.0);
        let (tag, m) = res.strongest("lane_keeping", "ppo").expect("some");
        assert_eq!(tag, "bias-L10");
        assert_eq!(m[0].return_mean, 30.0);
        put(&mut res, &plan, "es-L10", 10.0);
        assert_eq!(
            res.strongest("lane_keeping", "ppo").expect("some").0,
            "es-L10"
        );
    }

    /// In a partial report every attack is compared over the same seeds: a seed with only
    /// some of its evaluations finished does not enter some attacks' means and not others'.
    #[test]
    fn the_strongest_attack_compares_every_attack_over_the_same_seeds() {
        let plan = build(&Profile::builtin(ProfileName::Quick));
        assert_eq!(plan.profile.seeds, [1, 2]);
        let mut res = Results::empty(&plan);
        let tags = res.correlated_tags("lane_keeping", "ppo");
        for (i, tag) in tags.iter().enumerate() {
            let id = format!("eval/lane_keeping/ppo/s1/{tag}");
            let id = plan.get(&id).expect("planned").id.as_str();
            // es-L10 the strongest on seed 1.
            let r = if tag == "es-L10" {
                10.0
            } else {
                50.0 + i as f64
            };
            res.evals.insert(id, metrics(r));
        }
        // Seed 2 has one attack finished, far stronger: it would make lstm-L1 the minimum
        // of means over different seeds.
        let id = plan
            .get("eval/lane_keeping/ppo/s2/lstm-L1")
            .expect("planned")
            .id
            .as_str();
        res.evals.insert(id, metrics(-500.0));
        let (tag, m) = res.strongest("lane_keeping", "ppo").expect("some");
        assert_eq!((tag.as_str(), m.len()), ("es-L10", 1));
        // Once seed 2 has them all, both seeds count.
        for tag in &tags {
            let id = format!("eval/lane_keeping/ppo/s2/{tag}");
            let id = plan.get(&id).expect("planned").id.as_str();
            res.evals.entry(id).or_insert(metrics(60.0));
        }
        let (tag, m) = res.strongest("lane_keeping", "ppo").expect("some");
        assert_eq!((tag.as_str(), m.len()), ("lstm-L1", 2));
    }

    #[test]
    fn a_curve_is_drawn_as_its_trailing_mean() {
        let c = vec![
            (1.0, 2.0, 0.0),
            (2.0, 4.0, 0.0),
            (3.0, 9.0, 0.0),
            (4.0, 1.0, 0.0),
        ];
        assert_eq!(
            smoothed(&c, 2),
            vec![
                (1.0, 2.0, 0.0),
                (2.0, 3.0, 0.0),
                (3.0, 6.5, 0.0),
                (4.0, 5.0, 0.0)
            ]
        );
        assert_eq!(smoothed(&c, 1), c);
        assert_eq!(smoothed(&c, 0), c);
        assert_eq!(smoothed(&c, 10)[3], (4.0, 4.0, 0.0));
        assert!(smoothed(&[], 10).is_empty());
    }

    /// A learning curve is the mean over the seeds whose training is done, at each step, with
    /// NaN updates (no episode ended) left out; a method whose adversary column is all 0 (it
    /// has none) gets no adversary curve.
    #[test]
    fn a_learning_curve_averages_the_done_seeds_at_each_step() {
        let mut profile = Profile::builtin(ProfileName::Smoke);
        profile.seeds = vec![1, 2, 3];
        let plan = build(&profile);
        let dir = std::env::temp_dir().join(format!("radar-curves-{}", std::process::id()));
        let csv = |method: &str, seed: u64, rows: &[(u64, &str, f64)]| {
            let run = dir.join(format!("runs/train/lane_keeping/{method}/s{seed}"));
            std::fs::create_dir_all(&run).unwrap();
            let mut text = String::from("iteration,steps,mean_return,adversary_mean_reward\n");
            for (k, (step, ret, adv)) in rows.iter().enumerate() {
                text.push_str(&format!("{},{step},{ret},{adv}\n", k + 1));
            }
            std::fs::write(run.join("training.csv"), text).unwrap();
        };
        csv("radar", 1, &[(2048, "10", 1.0), (4096, "NaN", 3.0)]);
        csv("radar", 2, &[(2048, "20", 2.0), (4096, "40", 5.0)]);
        // Seed 3's run is not done: its file is not read.
        csv("radar", 3, &[(2048, "1000", 100.0), (4096, "1000", 100.0)]);
        csv("ppo", 1, &[(2048, "5", 0.0), (4096, "6", 0.0)]);
        let train = TrainMetrics {
            steps: 4096.0,
            wall_seconds: 1.0,
            steps_per_second: 4096.0,
            peak_rss_bytes: 0.0,
        };
        let mut res = Results::empty(&plan);
        for id in [
            "train/lane_keeping/radar/s1",
            "train/lane_keeping/radar/s2",
            "train/lane_keeping/ppo/s1",
        ] {
            res.trains
                .insert(plan.get(id).expect("planned").id.as_str(), train);
        }
        let (ret, seeds) = mean_curve(&dir, &res, "lane_keeping", "radar", "mean_return")
            .unwrap()
            .expect("a curve");
        assert_eq!(seeds, 2);
        assert_eq!(ret, vec![(2048.0, 15.0, 0.0), (4096.0, 40.0, 0.0)]);
        let (adv, _) = mean_curve(&dir, &res, "lane_keeping", "radar", "adversary_mean_reward")
            .unwrap()
            .expect("a curve");
        assert_eq!(adv, vec![(2048.0, 1.5, 0.0), (4096.0, 4.0, 0.0)]);
        let none = mean_curve(&dir, &res, "lane_keeping", "ppo", "adversary_mean_reward").unwrap();
        assert!(none.is_none(), "{none:?}");
        assert!(
            mean_curve(&dir, &res, "lane_keeping", "ppo", "mean_return")
                .unwrap()
                .is_some()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
