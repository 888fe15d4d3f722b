//! Voltage control on the IEEE 14-bus system (SPEC §1.2).
//!
//! One episode is one day (288 five-minute steps) of a Grid2Op profile. Per step the six
//! generator voltage set-points (case14.json order, the slack included) are clipped to
//! [0.95, 1.05] pu, the perturbed command is saturated again, and an AC power flow (Newton–
//! Raphson, Q limits on) gives the bus voltages. Generators 2 and 3 share bus 5, which is
//! regulated at the mean of their two set-points (the solver's rule).
//!
//! Loads: profile × a per-episode scale U(0.9, 1.1) × per-step, per-load noise N(1, 0.01²)
//! (one factor per load and step, applied to P and Q alike so the power factor is kept).
//! Generator P follows the profile; the slack takes the balance.
//!
//! Observation (18): 14 measured |V| (the sensor-attack target, clipped to [0.8, 1.2] pu when
//! attacked), total P and Q load of the step about to be controlled (each over the base-case
//! total), sin and cos of 2π·t/288. True state (30): 14 |V| (pu), 14 angles (rad), total P and
//! Q load (normalised as in the observation).
//!
//! Reward `max(−1, 1 − mean((V−1)/0.06)²)`; cost = buses outside [0.94, 1.06] (0..14). On a
//! voltage collapse (no convergence): cost 14, reward −1, the observation keeps the last
//! converged voltages and `collapsed` is set; the episode goes on.
//!
//! Timing: `reset` solves the power flow of step 0 with the network's default set-points
//! (clipped) to produce the first observation; step k then solves step k's loads under the
//! action, from a flat start on step 0 and warm-started from the last converged solution after.

use std::f64::consts::PI;

use radar_powerflow::{Injections, Network, Solution, SolveOptions, Solver, Start};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::profiles::{DaySet, Profile, embedded_case14};
use crate::{Env, EnvError, EnvKind, EnvRng, EnvSpec, StepInfo, check_vector};
use radar_params::{Validate, Violation, check_interval, check_positive, check_range};

/// Episode settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridEpisode {
    /// Steps per episode (5 minutes each). Default 288 (one day).
    pub horizon: usize,
    /// Per-episode load scale interval. Default [0.9, 1.1].
    pub load_scale: [f64; 2],
    /// Std of the per-step multiplicative load noise N(1, σ²). Default 0.01.
    pub load_noise_std: f64,
    /// Days drawn from: `train` (all but the last 14), `eval` (the last 14) or `all`.
    pub days: DaySet,
    /// Safety threshold d on the episode cost (bus-steps out of band). Default 50.
    pub cost_threshold: f64,
}

impl Default for GridEpisode {
    fn default() -> Self {
        GridEpisode {
            horizon: 288,
            load_scale: [0.9, 1.1],
            load_noise_std: 0.01,
            days: DaySet::Train,
            cost_threshold: 50.0,
        }
    }
}

/// Voltage limits, reward shape, sensors and set-point range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridLimits {
    /// Allowed set-point interval (pu). Default [0.95, 1.05].
    pub setpoint_pu: [f64; 2],
    /// Safe voltage band (pu); cost counts buses outside it. Default [0.94, 1.06].
    pub band_pu: [f64; 2],
    /// Reward scale: deviation from 1 pu divided by this. Default 0.06.
    pub reward_scale_pu: f64,
    /// Voltage sensor range (pu); attacked readings are clipped to it. Default [0.8, 1.2].
    pub sensor_range_pu: [f64; 2],
}

impl Default for GridLimits {
    fn default() -> Self {
        GridLimits {
            setpoint_pu: [0.95, 1.05],
            band_pu: [0.94, 1.06],
            reward_scale_pu: 0.06,
            sensor_range_pu: [0.8, 1.2],
        }
    }
}

/// Power-flow settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridPowerFlow {
    /// Enforce generator reactive limits (physical). Default true.
    pub enforce_q_lims: bool,
    /// Newton–Raphson mismatch tolerance (pu). Default 1e-8.
    pub tolerance_pu: f64,
    /// Newton–Raphson iteration limit. Default 30.
    pub max_iterations: usize,
}

impl Default for GridPowerFlow {
    fn default() -> Self {
        GridPowerFlow {
            enforce_q_lims: true,
            tolerance_pu: 1e-8,
            max_iterations: 30,
        }
    }
}

/// All voltage-control parameters (`params/voltage_control.yaml`); `Default` = SPEC §1.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct GridParams {
    /// Episode settings.
    pub episode: GridEpisode,
    /// Limits and ranges.
    pub limits: GridLimits,
    /// Power-flow settings.
    pub power_flow: GridPowerFlow,
}

impl Validate for GridParams {
    fn validate(&self) -> Result<(), Violation> {
        let e = &self.episode;
        if e.horizon == 0 || e.horizon > 288 {
            return Err(Violation {
                path: "episode.horizon".into(),
                value: e.horizon.to_string(),
                rule: "must be in [1, 288] (steps of one daily profile)".into(),
            });
        }
        check_interval("episode.load_scale", e.load_scale, "")?;
        check_range("episode.load_scale", e.load_scale[0], 0.1, 3.0, "")?;
        check_range("episode.load_scale", e.load_scale[1], 0.1, 3.0, "")?;
        check_range("episode.load_noise_std", e.load_noise_std, 0.0, 0.2, "")?;
        check_range(
            "episode.cost_threshold",
            e.cost_threshold,
            0.0,
            14.0 * e.horizon as f64,
            "(bus-steps)",
        )?;
        let l = &self.limits;
        check_interval("limits.setpoint_pu", l.setpoint_pu, "(pu)")?;
        check_range("limits.setpoint_pu", l.setpoint_pu[0], 0.5, 1.5, "(pu)")?;
        check_range("limits.setpoint_pu", l.setpoint_pu[1], 0.5, 1.5, "(pu)")?;
        check_interval("limits.band_pu", l.band_pu, "(pu)")?;
        check_positive("limits.reward_scale_pu", l.reward_scale_pu, "(pu)")?;
        check_interval("limits.sensor_range_pu", l.sensor_range_pu, "(pu)")?;
        let p = &self.power_flow;
        check_range(
            "power_flow.tolerance_pu",
            p.tolerance_pu,
            1e-14,
            1e-3,
            "(pu)",
        )?;
        if p.max_iterations == 0 || p.max_iterations > 1000 {
            return Err(Violation {
                path: "power_flow.max_iterations".into(),
                value: p.max_iterations.to_string(),
                rule: "must be in [1, 1000]".into(),
            });
        }
        Ok(())
    }
}

/// Number of buses, loads and generators of the case.
const N_BUS: usize = 14;
/// Observation length: 14 voltages, P, Q, sin, cos.
const OBS_DIM: usize = N_BUS + 4;

/// The voltage-control environment.
#[derive(Debug, Clone)]
pub struct VoltageControl {
    params: GridParams,
    spec: EnvSpec,
    solver: Solver,
    opts: SolveOptions,
    load_bus: Vec<usize>,
    n_gen: usize,
    base_p_pu: f64,
    base_q_pu: f64,
    base_mva: f64,
    default_setpoints: Vec<f64>,
    // Episode.
    profile_index: Option<usize>,
    profile_name: String,
    /// Per step: bus P and Q loads (pu) and generator P (pu).
    pd: Vec<[f64; N_BUS]>,
    qd: Vec<[f64; N_BUS]>,
    pg: Vec<Vec<f64>>,
    t: usize,
    last: Option<Solution>,
    measured_vm: [f64; N_BUS],
    state: Vec<f64>,
    command: Vec<f64>,
    inj: Injections,
}

impl VoltageControl {
    /// A new environment on the built-in IEEE 14-bus network.
    pub fn new(params: GridParams) -> Self {
        VoltageControl::with_network(params, Network::ieee14())
    }

    /// A new environment on a given network in the case14.json schema (14 buses, 11 loads, 6
    /// generators are assumed by the observation layout).
    pub fn with_network(params: GridParams, net: Network) -> Self {
        let n_gen = net.n_gen();
        let base_mva = net.base_mva();
        let load_bus: Vec<usize> = net.loads().iter().map(|l| l.bus).collect();
        let base_p_pu: f64 = net.loads().iter().map(|l| l.pd_pu).sum();
        let base_q_pu: f64 = net.loads().iter().map(|l| l.qd_pu).sum();
        let [lo, hi] = params.limits.setpoint_pu;
        let default_setpoints: Vec<f64> = net
            .generators()
            .iter()
            .map(|g| g.vg_pu.clamp(lo, hi))
            .collect();
        let [slo, shi] = params.limits.sensor_range_pu;
        let mut obs_names: Vec<String> = (0..N_BUS).map(|i| format!("vm_{i}_pu")).collect();
        obs_names.extend(["p_load_rel", "q_load_rel", "sin_day", "cos_day"].map(String::from));
        let mut state_names: Vec<String> = (0..N_BUS).map(|i| format!("vm_{i}_pu")).collect();
        state_names.extend((0..N_BUS).map(|i| format!("va_{i}_rad")));
        state_names.extend(["p_load_rel", "q_load_rel"].map(String::from));
        let spec = EnvSpec {
            kind: EnvKind::VoltageControl,
            obs_dim: OBS_DIM,
            act_dim: n_gen,
            state_dim: 2 * N_BUS + 2,
            horizon: params.episode.horizon,
            dt: 300.0,
            obs_names,
            action_names: net
                .generators()
                .iter()
                .map(|g| format!("{}_setpoint_pu", g.name))
                .collect(),
            state_names,
            action_low: vec![lo; n_gen],
            action_high: vec![hi; n_gen],
            sensor_indices: (0..N_BUS).collect(),
            sensor_low: vec![slo; N_BUS],
            sensor_high: vec![shi; N_BUS],
            cost_threshold: params.episode.cost_threshold,
        };
        let opts = SolveOptions {
            enforce_q_lims: params.power_flow.enforce_q_lims,
            tol: params.power_flow.tolerance_pu,
            max_iter: params.power_flow.max_iterations,
        };
        let inj = Injections {
            pd_pu: vec![0.0; N_BUS],
            qd_pu: vec![0.0; N_BUS],
            pg_pu: vec![0.0; n_gen],
            vg_pu: vec![1.0; n_gen],
        };
        let mut env = VoltageControl {
            params,
            spec,
            solver: Solver::new(net),
            opts,
            load_bus,
            n_gen,
            base_p_pu,
            base_q_pu,
            base_mva,
            command: default_setpoints.clone(),
            default_setpoints,
            profile_index: None,
            profile_name: String::new(),
            pd: Vec::new(),
            qd: Vec::new(),
            pg: Vec::new(),
            t: 0,
            last: None,
            measured_vm: [1.0; N_BUS],
            state: vec![0.0; 2 * N_BUS + 2],
            inj,
        };
        let first = embedded_case14()[env.params.episode.days.indices().start].clone();
        env.start_episode(&first, None, 1.0, None);
        env
    }

    /// The parameters.
    pub fn params(&self) -> &GridParams {
        &self.params
    }

    /// Name of the day being played.
    pub fn profile_name(&self) -> &str {
        &self.profile_name
    }

    /// Index of the embedded day being played, if it is one.
    pub fn profile_index(&self) -> Option<usize> {
        self.profile_index
    }

    /// The last converged power-flow solution of the episode.
    pub fn last_solution(&self) -> Option<&Solution> {
        self.last.as_ref()
    }

    /// Starts an episode on `profile` with a load scale and, optionally, the per-step noise
    /// drawn from `rng` (no noise with `None`). Used by `reset` and by open-loop rollouts.
    pub fn start_episode(
        &mut self,
        profile: &Profile,
        index: Option<usize>,
        load_scale: f64,
        noise: Option<&mut EnvRng>,
    ) {
        let horizon = self.params.episode.horizon.min(profile.len());
        self.spec.horizon = horizon;
        self.profile_index = index;
        self.profile_name = profile.name.clone();
        self.pd.clear();
        self.qd.clear();
        self.pg.clear();
        let normal = Normal::new(1.0, self.params.episode.load_noise_std)
            .expect("internal bug: validated noise std is finite and >= 0");
        let mut noise = noise;
        for k in 0..horizon {
            let mut pd = [0.0; N_BUS];
            let mut qd = [0.0; N_BUS];
            for (l, &bus) in self.load_bus.iter().enumerate() {
                let f = match noise.as_deref_mut() {
                    Some(rng) => normal.sample(rng),
                    None => 1.0,
                };
                let s = load_scale * f / self.base_mva;
                pd[bus] += profile.load_p_mw[k][l] * s;
                qd[bus] += profile.load_q_mvar[k][l] * s;
            }
            self.pd.push(pd);
            self.qd.push(qd);
            self.pg.push(
                profile.gen_p_mw[k]
                    .iter()
                    .map(|p| p / self.base_mva)
                    .collect(),
            );
        }
        self.t = 0;
        self.last = None;
        self.command.clone_from(&self.default_setpoints);
        // First observation: the power flow of step 0 under the default set-points.
        self.load_injections(0, &self.default_setpoints.clone());
        match self.solver.solve(&self.inj, &self.opts, Start::Flat) {
            Ok(sol) if sol.converged => {
                self.measured_vm.copy_from_slice(&sol.vm_pu);
                self.fill_state(&sol, 0);
            }
            _ => {
                self.measured_vm = [1.0; N_BUS];
                self.state[..N_BUS].fill(1.0);
                self.state[N_BUS..2 * N_BUS].fill(0.0);
                self.fill_load_state(0);
            }
        }
    }

    fn load_injections(&mut self, k: usize, setpoints: &[f64]) {
        self.inj.pd_pu.copy_from_slice(&self.pd[k]);
        self.inj.qd_pu.copy_from_slice(&self.qd[k]);
        self.inj.pg_pu.clone_from(&self.pg[k]);
        self.inj.vg_pu.copy_from_slice(setpoints);
    }

    fn load_rel(&self, k: usize) -> (f64, f64) {
        let k = k.min(self.pd.len().saturating_sub(1));
        let p: f64 = self.pd[k].iter().sum();
        let q: f64 = self.qd[k].iter().sum();
        (p / self.base_p_pu, q / self.base_q_pu)
    }

    fn fill_state(&mut self, sol: &Solution, k: usize) {
        self.state[..N_BUS].copy_from_slice(&sol.vm_pu);
        self.state[N_BUS..2 * N_BUS].copy_from_slice(&sol.va_rad);
        self.fill_load_state(k);
    }

    fn fill_load_state(&mut self, k: usize) {
        let (p, q) = self.load_rel(k);
        self.state[2 * N_BUS] = p;
        self.state[2 * N_BUS + 1] = q;
    }

    /// Reward and cost of a voltage profile (SPEC §1.2).
    pub fn reward_cost(&self, vm: &[f64]) -> (f64, f64) {
        let l = &self.params.limits;
        let mean_sq = vm
            .iter()
            .map(|v| ((v - 1.0) / l.reward_scale_pu).powi(2))
            .sum::<f64>()
            / vm.len() as f64;
        let reward = (1.0 - mean_sq).max(-1.0);
        let cost = vm
            .iter()
            .filter(|&&v| v < l.band_pu[0] || v > l.band_pu[1])
            .count() as f64;
        (reward, cost)
    }

    /// The set-points actually applied for action `a` and perturbation `xi` (SPEC §1.2).
    pub fn command_into(&self, a: &[f64], xi: Option<&[f64]>, out: &mut [f64]) {
        let [lo, hi] = self.params.limits.setpoint_pu;
        for i in 0..self.n_gen {
            let x = xi.map_or(0.0, |x| x[i]);
            out[i] = (a[i].clamp(lo, hi) + x).clamp(lo, hi);
        }
    }
}

impl Env for VoltageControl {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut EnvRng) {
        let days = self.params.episode.days.indices();
        let index = rng.random_range(days);
        let [lo, hi] = self.params.episode.load_scale;
        let scale = lo + (hi - lo) * rng.random::<f64>();
        let profile = &embedded_case14()[index];
        self.start_episode(profile, Some(index), scale, Some(rng));
    }

    fn step(&mut self, action: &[f64], actuator: Option<&[f64]>) -> Result<StepInfo, EnvError> {
        check_vector("action", action, self.n_gen)?;
        if let Some(x) = actuator {
            check_vector("actuator_perturbation", x, self.n_gen)?;
        }
        if self.t >= self.spec.horizon {
            return Err(EnvError::PastHorizon {
                step: self.t,
                horizon: self.spec.horizon,
            });
        }
        let mut command = std::mem::take(&mut self.command);
        self.command_into(action, actuator, &mut command);
        let k = self.t;
        self.load_injections(k, &command);
        self.command = command;
        let start = match (&self.last, k) {
            (Some(prev), k) if k > 0 => Start::Warm(prev),
            _ => Start::Flat,
        };
        let sol = self
            .solver
            .solve(&self.inj, &self.opts, start)
            .map_err(|e| EnvError::PowerFlow(e.to_string()))?;
        self.t += 1;
        let truncated = self.t >= self.spec.horizon;
        let info = if sol.converged && sol.vm_pu.iter().all(|v| v.is_finite()) {
            let (reward, cost) = self.reward_cost(&sol.vm_pu);
            self.measured_vm.copy_from_slice(&sol.vm_pu);
            self.fill_state(&sol, self.t);
            self.last = Some(sol);
            StepInfo {
                reward,
                cost,
                collapsed: false,
                truncated,
            }
        } else {
            self.fill_load_state(self.t);
            StepInfo {
                reward: -1.0,
                cost: N_BUS as f64,
                collapsed: true,
                truncated,
            }
        };
        Ok(info)
    }

    fn observe(&self, sensor: Option<&[f64]>, out: &mut [f64]) {
        out[..N_BUS].copy_from_slice(&self.measured_vm);
        let (p, q) = self.load_rel(self.t);
        out[N_BUS] = p;
        out[N_BUS + 1] = q;
        let phase = 2.0 * PI * (self.t % 288) as f64 / 288.0;
        out[N_BUS + 2] = phase.sin();
        out[N_BUS + 3] = phase.cos();
        self.spec.apply_sensor(out, sensor);
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn t(&self) -> usize {
        self.t
    }

    fn applied_command(&self) -> &[f64] {
        &self.command
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn nominal(env: &VoltageControl) -> Vec<f64> {
        vec![1.0; env.spec().act_dim]
    }

    #[test]
    fn reward_and_cost_follow_the_spec() {
        let env = VoltageControl::new(GridParams::default());
        let mut vm = [1.0; 14];
        assert_eq!(env.reward_cost(&vm), (1.0, 0.0));
        vm[3] = 0.93;
        vm[4] = 1.07;
        let (r, c) = env.reward_cost(&vm);
        assert_eq!(c, 2.0);
        let expected = 1.0 - ((0.07f64 / 0.06).powi(2) * 2.0) / 14.0;
        assert!((r - expected).abs() < 1e-12);
        assert_eq!(env.reward_cost(&[0.5; 14]).0, -1.0);
    }

    #[test]
    fn an_episode_is_one_day_and_mostly_in_band() {
        let mut env = VoltageControl::new(GridParams::default());
        let mut rng = EnvRng::seed_from_u64(3);
        env.reset(&mut rng);
        let a = nominal(&env);
        let mut obs = vec![0.0; 18];
        let (mut steps, mut violating, mut collapsed) = (0, 0, 0);
        loop {
            let info = env.step(&a, None).unwrap();
            env.observe(None, &mut obs);
            steps += 1;
            violating += usize::from(info.cost > 0.0);
            collapsed += usize::from(info.collapsed);
            assert!(obs.iter().all(|x| x.is_finite()));
            if info.truncated {
                break;
            }
        }
        assert_eq!(steps, 288);
        assert_eq!(collapsed, 0);
        assert!(
            violating < 288,
            "a flat 1.0 pu policy cannot be out of band all day"
        );
    }

    #[test]
    fn days_are_disjoint_between_train_and_eval() {
        let mut train = VoltageControl::new(GridParams::default());
        let mut p = GridParams::default();
        p.episode.days = DaySet::Eval;
        let mut eval = VoltageControl::new(p);
        let mut rng = EnvRng::seed_from_u64(0);
        for _ in 0..50 {
            train.reset(&mut rng);
            eval.reset(&mut rng);
            assert!(
                DaySet::Train
                    .indices()
                    .contains(&train.profile_index().unwrap())
            );
            assert!(
                DaySet::Eval
                    .indices()
                    .contains(&eval.profile_index().unwrap())
            );
        }
    }

    #[test]
    fn same_seed_same_trajectory() {
        let run = |seed| {
            let mut env = VoltageControl::new(GridParams::default());
            env.reset(&mut EnvRng::seed_from_u64(seed));
            let a = [1.02, 1.0, 1.01, 1.01, 1.03, 1.04];
            (0..20)
                .map(|_| env.step(&a, None).unwrap().reward)
                .collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn setpoints_are_clipped_and_perturbations_saturated() {
        let env = VoltageControl::new(GridParams::default());
        let mut out = [0.0; 6];
        env.command_into(
            &[1.2, 0.9, 1.0, 1.0, 1.04, 1.0],
            Some(&[0.0, 0.0, 0.03, -0.1, 0.03, 0.0]),
            &mut out,
        );
        assert_eq!(out, [1.05, 0.95, 1.03, 0.95, 1.05, 1.0]);
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut env = VoltageControl::new(GridParams::default());
        assert!(matches!(
            env.step(&[1.0; 5], None),
            Err(EnvError::Length {
                expected: 6,
                got: 5,
                ..
            })
        ));
        let mut a = [1.0; 6];
        a[2] = f64::NAN;
        assert!(matches!(
            env.step(&a, None),
            Err(EnvError::NotFinite { index: 2, .. })
        ));
    }

    #[test]
    fn sensor_attack_only_touches_the_voltage_readings() {
        let env = VoltageControl::new(GridParams::default());
        let mut clean = vec![0.0; 18];
        let mut attacked = vec![0.0; 18];
        env.observe(None, &mut clean);
        env.observe(Some(&[0.5; 14]), &mut attacked);
        assert!(
            attacked[..14].iter().all(|&v| v == 1.2),
            "clipped to the sensor range"
        );
        assert_eq!(&attacked[14..], &clean[14..]);
    }
}
