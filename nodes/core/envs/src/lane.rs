//! Lane keeping (SPEC §1.1): a nonlinear dynamic bicycle model on a straight lane.
//!
//! State (6): e_y (m), e_ψ (rad), v_x (m/s), v_y (m/s), r (rad/s), δ (rad, road-wheel angle).
//! Tyres: simplified Pacejka `F = μ Fz sin(C atan(B α))` with `B = Cα/(C μ Fz)`, so the
//! small-slip cornering stiffness is exactly Cα. Steering: first-order lag τ towards the
//! command `u = clip(clip(a, ±δmax) + ξ, ±δmax)`, held over the step. Integration: classic RK4
//! in `substeps` equal substeps. v_x is held by cruise control. e_ψ is not wrapped in the state,
//! only in the observation.
//!
//! Reward `max(−1, 1 − (e_y/w)²)` and cost `1{|e_y| > w}` with w the lane half-width, both
//! evaluated after the step.

use std::f64::consts::PI;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{Env, EnvError, EnvKind, EnvRng, EnvSpec, StepInfo, check_vector};
use radar_params::{Validate, Violation, check_interval, check_positive, check_range};

/// Vehicle constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    /// Mass m (kg). Default 1573.
    pub mass_kg: f64,
    /// Yaw inertia Iz (kg·m²). Default 2873.
    pub yaw_inertia_kg_m2: f64,
    /// Distance from the centre of gravity to the front axle lf (m). Default 1.10.
    pub lf_m: f64,
    /// Distance from the centre of gravity to the rear axle lr (m). Default 1.58.
    pub lr_m: f64,
    /// Front-axle cornering stiffness Cf (N/rad). Default 80 000.
    pub cf_n_per_rad: f64,
    /// Rear-axle cornering stiffness Cr (N/rad). Default 80 000.
    pub cr_n_per_rad: f64,
    /// Road friction coefficient μ. Default 1.0.
    pub mu: f64,
    /// Gravity g (m/s²). Default 9.81.
    pub g_m_s2: f64,
    /// Pacejka shape factor C. Default 1.3.
    pub tire_shape: f64,
}

impl Default for Vehicle {
    fn default() -> Self {
        Vehicle {
            mass_kg: 1573.0,
            yaw_inertia_kg_m2: 2873.0,
            lf_m: 1.10,
            lr_m: 1.58,
            cf_n_per_rad: 80_000.0,
            cr_n_per_rad: 80_000.0,
            mu: 1.0,
            g_m_s2: 9.81,
            tire_shape: 1.3,
        }
    }
}

/// Steering actuator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Steering {
    /// First-order lag time constant τ (s). Default 0.1.
    pub lag_s: f64,
    /// Saturation of the command and of the policy action (rad). Default 0.5.
    pub max_rad: f64,
}

impl Default for Steering {
    fn default() -> Self {
        Steering {
            lag_s: 0.1,
            max_rad: 0.5,
        }
    }
}

/// Episode and task settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaneEpisode {
    /// Step length (s). Default 0.05.
    pub dt_s: f64,
    /// RK4 substeps per step. Default 5 (h = 0.01 s).
    pub substeps: u32,
    /// Steps per episode T. Default 200.
    pub horizon: usize,
    /// Lane half-width w (m): reward scale and cost boundary. Default 1.5.
    pub lane_half_width_m: f64,
    /// Safety threshold d on the episode cost (steps out of lane). Default 10.
    pub cost_threshold: f64,
}

impl Default for LaneEpisode {
    fn default() -> Self {
        LaneEpisode {
            dt_s: 0.05,
            substeps: 5,
            horizon: 200,
            lane_half_width_m: 1.5,
            cost_threshold: 10.0,
        }
    }
}

/// Initial-state distribution (uniform intervals); v_y = r = δ = 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaneInit {
    /// e_y interval (m). Default [−0.5, 0.5].
    pub e_y_m: [f64; 2],
    /// e_ψ interval (rad). Default [−0.05, 0.05].
    pub e_psi_rad: [f64; 2],
    /// v_x interval (m/s). Default [15, 25].
    pub v_x_m_s: [f64; 2],
}

impl Default for LaneInit {
    fn default() -> Self {
        LaneInit {
            e_y_m: [-0.5, 0.5],
            e_psi_rad: [-0.05, 0.05],
            v_x_m_s: [15.0, 25.0],
        }
    }
}

/// Physical sensor ranges; attacked readings are clipped to them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaneSensorRange {
    /// e_y (m). Default [−5, 5].
    pub e_y_m: [f64; 2],
    /// e_ψ (rad). Default [−π, π].
    pub e_psi_rad: [f64; 2],
    /// v_x (m/s). Default [0, 40].
    pub v_x_m_s: [f64; 2],
}

impl Default for LaneSensorRange {
    fn default() -> Self {
        LaneSensorRange {
            e_y_m: [-5.0, 5.0],
            e_psi_rad: [-PI, PI],
            v_x_m_s: [0.0, 40.0],
        }
    }
}

/// All lane-keeping parameters (`params/lane_keeping.yaml`); `Default` = SPEC §1.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LaneParams {
    /// Vehicle constants.
    pub vehicle: Vehicle,
    /// Steering actuator.
    pub steering: Steering,
    /// Episode settings.
    pub episode: LaneEpisode,
    /// Initial-state distribution.
    pub init: LaneInit,
    /// Sensor ranges.
    pub sensor_range: LaneSensorRange,
}

impl Validate for LaneParams {
    fn validate(&self) -> Result<(), Violation> {
        let v = &self.vehicle;
        check_positive("vehicle.mass_kg", v.mass_kg, "(kg)")?;
        check_positive("vehicle.yaw_inertia_kg_m2", v.yaw_inertia_kg_m2, "(kg m^2)")?;
        check_positive("vehicle.lf_m", v.lf_m, "(m)")?;
        check_positive("vehicle.lr_m", v.lr_m, "(m)")?;
        check_positive("vehicle.cf_n_per_rad", v.cf_n_per_rad, "(N/rad)")?;
        check_positive("vehicle.cr_n_per_rad", v.cr_n_per_rad, "(N/rad)")?;
        // Physical ranges, a 1 kg toy to a 1000 t vehicle: outside them the products of the
        // model overflow or cancel to NaN long before anything physical happens.
        check_range("vehicle.mass_kg", v.mass_kg, 1.0, 1e6, "(kg)")?;
        check_range(
            "vehicle.yaw_inertia_kg_m2",
            v.yaw_inertia_kg_m2,
            1e-2,
            1e8,
            "(kg m^2)",
        )?;
        check_range("vehicle.lf_m", v.lf_m, 1e-2, 100.0, "(m)")?;
        check_range("vehicle.lr_m", v.lr_m, 1e-2, 100.0, "(m)")?;
        check_range("vehicle.cf_n_per_rad", v.cf_n_per_rad, 1.0, 1e8, "(N/rad)")?;
        check_range("vehicle.cr_n_per_rad", v.cr_n_per_rad, 1.0, 1e8, "(N/rad)")?;
        check_range("vehicle.g_m_s2", v.g_m_s2, 0.1, 100.0, "(m/s^2)")?;
        check_range("vehicle.mu", v.mu, 0.05, 2.0, "")?;
        check_positive("vehicle.g_m_s2", v.g_m_s2, "(m/s^2)")?;
        // sin(C atan(x)) is monotone up to its peak only for 1 < C < 2 (Pacejka's lateral range).
        check_range("vehicle.tire_shape", v.tire_shape, 1.0, 2.0, "")?;
        check_positive("steering.lag_s", self.steering.lag_s, "(s)")?;
        check_range(
            "steering.max_rad",
            self.steering.max_rad,
            1e-3,
            1.5,
            "(rad)",
        )?;
        let e = &self.episode;
        check_range("episode.dt_s", e.dt_s, 1e-4, 1.0, "(s)")?;
        if e.substeps == 0 || e.substeps > 1000 {
            return Err(Violation {
                path: "episode.substeps".into(),
                value: e.substeps.to_string(),
                rule: "must be in [1, 1000]".into(),
            });
        }
        if e.horizon == 0 || e.horizon > 1_000_000 {
            return Err(Violation {
                path: "episode.horizon".into(),
                value: e.horizon.to_string(),
                rule: "must be in [1, 1000000] (steps)".into(),
            });
        }
        check_positive("episode.lane_half_width_m", e.lane_half_width_m, "(m)")?;
        check_range(
            "episode.cost_threshold",
            e.cost_threshold,
            0.0,
            e.horizon as f64,
            "(steps)",
        )?;
        check_interval("init.e_y_m", self.init.e_y_m, "(m)")?;
        check_interval("init.e_psi_rad", self.init.e_psi_rad, "(rad)")?;
        check_interval("init.v_x_m_s", self.init.v_x_m_s, "(m/s)")?;
        if self.init.v_x_m_s[0] <= 0.0 {
            return Err(Violation {
                path: "init.v_x_m_s".into(),
                value: format!("{:?}", self.init.v_x_m_s),
                rule: "speeds must be > 0 m/s (the slip angles divide by v_x)".into(),
            });
        }
        check_interval("sensor_range.e_y_m", self.sensor_range.e_y_m, "(m)")?;
        check_interval(
            "sensor_range.e_psi_rad",
            self.sensor_range.e_psi_rad,
            "(rad)",
        )?;
        check_interval("sensor_range.v_x_m_s", self.sensor_range.v_x_m_s, "(m/s)")?;
        self.check_integration()
    }
}

/// RK4 stays stable on a decaying mode `ẋ = −λx` while `hλ` < 2.78; the fastest modes of the
/// model must keep `hλ` below this (margin included).
const RK4_STABLE_H_LAMBDA: f64 = 2.5;

impl LaneParams {
    /// The substep `h = dt_s / substeps` must resolve the fastest modes of the model (RK4
    /// stability): the steering lag `1/τ` and the lateral and yaw modes of the linear tyre
    /// region at the slowest initial speed. Parameters that pass the ranges one by one can
    /// still make the integration blow up (a lag of 1e-300 s gives NaN from step 1).
    fn check_integration(&self) -> Result<(), Violation> {
        let (v, e) = (&self.vehicle, &self.episode);
        let h = e.dt_s / e.substeps as f64;
        let vx = self.init.v_x_m_s[0];
        let modes = [
            (
                "steering.lag_s",
                self.steering.lag_s,
                1.0 / self.steering.lag_s,
            ),
            (
                "vehicle.mass_kg",
                v.mass_kg,
                (v.cf_n_per_rad + v.cr_n_per_rad) / (v.mass_kg * vx),
            ),
            (
                "vehicle.yaw_inertia_kg_m2",
                v.yaw_inertia_kg_m2,
                (v.cf_n_per_rad * v.lf_m.powi(2) + v.cr_n_per_rad * v.lr_m.powi(2))
                    / (v.yaw_inertia_kg_m2 * vx),
            ),
        ];
        for (path, value, lambda) in modes {
            let product = h * lambda;
            if !product.is_finite() || product >= RK4_STABLE_H_LAMBDA {
                return Err(Violation {
                    path: path.into(),
                    value: radar_params::show_number(value),
                    rule: format!(
                        "makes a mode of rate {lambda:.4e} 1/s that the substep \
                         dt_s/substeps = {h} s cannot integrate (RK4 needs rate × substep < \
                         {RK4_STABLE_H_LAMBDA}); raise it or episode.substeps"
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Index of each state component.
pub mod idx {
    /// Lateral error (m).
    pub const E_Y: usize = 0;
    /// Heading error (rad).
    pub const E_PSI: usize = 1;
    /// Longitudinal speed (m/s).
    pub const V_X: usize = 2;
    /// Lateral speed (m/s).
    pub const V_Y: usize = 3;
    /// Yaw rate (rad/s).
    pub const R: usize = 4;
    /// Road-wheel angle (rad).
    pub const DELTA: usize = 5;
}

/// Precomputed model constants.
#[derive(Debug, Clone, Copy)]
struct Model {
    m: f64,
    iz: f64,
    lf: f64,
    lr: f64,
    mu_fzf: f64,
    mu_fzr: f64,
    bf: f64,
    br: f64,
    c: f64,
    inv_tau: f64,
}

impl Model {
    fn new(p: &LaneParams) -> Self {
        let v = &p.vehicle;
        let l = v.lf_m + v.lr_m;
        let fzf = v.mass_kg * v.g_m_s2 * v.lr_m / l;
        let fzr = v.mass_kg * v.g_m_s2 * v.lf_m / l;
        Model {
            m: v.mass_kg,
            iz: v.yaw_inertia_kg_m2,
            lf: v.lf_m,
            lr: v.lr_m,
            mu_fzf: v.mu * fzf,
            mu_fzr: v.mu * fzr,
            bf: v.cf_n_per_rad / (v.tire_shape * v.mu * fzf),
            br: v.cr_n_per_rad / (v.tire_shape * v.mu * fzr),
            c: v.tire_shape,
            inv_tau: 1.0 / p.steering.lag_s,
        }
    }

    /// The SPEC §1.1 vector field for command `u`.
    #[inline]
    fn deriv(&self, s: &[f64; 6], u: f64) -> [f64; 6] {
        let [_, e_psi, vx, vy, r, d] = *s;
        let alpha_f = d - (vy + self.lf * r).atan2(vx);
        let alpha_r = -(vy - self.lr * r).atan2(vx);
        let fyf = self.mu_fzf * (self.c * (self.bf * alpha_f).atan()).sin();
        let fyr = self.mu_fzr * (self.c * (self.br * alpha_r).atan()).sin();
        let (sin_psi, cos_psi) = e_psi.sin_cos();
        let fyf_cos_d = fyf * d.cos();
        [
            vx * sin_psi + vy * cos_psi,
            r,
            0.0,
            (fyf_cos_d + fyr) / self.m - vx * r,
            (self.lf * fyf_cos_d - self.lr * fyr) / self.iz,
            (u - d) * self.inv_tau,
        ]
    }

    /// One classic RK4 step of length `h`.
    #[inline]
    fn rk4(&self, s: &mut [f64; 6], u: f64, h: f64) {
        let add = |a: &[f64; 6], k: &[f64; 6], c: f64| -> [f64; 6] {
            std::array::from_fn(|i| a[i] + c * k[i])
        };
        let k1 = self.deriv(s, u);
        let k2 = self.deriv(&add(s, &k1, 0.5 * h), u);
        let k3 = self.deriv(&add(s, &k2, 0.5 * h), u);
        let k4 = self.deriv(&add(s, &k3, h), u);
        for i in 0..6 {
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/// Wraps an angle to [−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    // rem_euclid maps +π to −π; keep +π as +π so wrapping is the identity on [−π, π].
    if a == PI { PI } else { w }
}

/// The lane-keeping environment.
#[derive(Debug, Clone)]
pub struct LaneKeeping {
    params: LaneParams,
    spec: EnvSpec,
    model: Model,
    s: [f64; 6],
    t: usize,
    command: [f64; 1],
}

impl LaneKeeping {
    /// A new environment (in the default initial state until `reset`). `params` should have
    /// passed [`Validate::validate`] (the params loader does that).
    pub fn new(params: LaneParams) -> Self {
        let max = params.steering.max_rad;
        let sr = &params.sensor_range;
        let spec = EnvSpec {
            kind: EnvKind::LaneKeeping,
            obs_dim: 3,
            act_dim: 1,
            state_dim: 6,
            horizon: params.episode.horizon,
            dt: params.episode.dt_s,
            obs_names: vec!["e_y_m".into(), "e_psi_rad".into(), "v_x_m_s".into()],
            action_names: vec!["steering_rad".into()],
            state_names: [
                "e_y_m",
                "e_psi_rad",
                "v_x_m_s",
                "v_y_m_s",
                "r_rad_s",
                "delta_rad",
            ]
            .map(String::from)
            .to_vec(),
            action_low: vec![-max],
            action_high: vec![max],
            sensor_indices: vec![0, 1, 2],
            sensor_low: vec![sr.e_y_m[0], sr.e_psi_rad[0], sr.v_x_m_s[0]],
            sensor_high: vec![sr.e_y_m[1], sr.e_psi_rad[1], sr.v_x_m_s[1]],
            cost_threshold: params.episode.cost_threshold,
        };
        let model = Model::new(&params);
        let v0 = 0.5 * (params.init.v_x_m_s[0] + params.init.v_x_m_s[1]);
        LaneKeeping {
            params,
            spec,
            model,
            s: [0.0, 0.0, v0, 0.0, 0.0, 0.0],
            t: 0,
            command: [0.0],
        }
    }

    /// The parameters.
    pub fn params(&self) -> &LaneParams {
        &self.params
    }

    /// Starts an episode from an explicit state (rollouts, tests).
    pub fn reset_to(&mut self, state: [f64; 6]) -> Result<(), EnvError> {
        check_vector("state", &state, 6)?;
        self.s = state;
        self.t = 0;
        self.command = [0.0];
        Ok(())
    }

    /// Restores a state and step counter saved from [`LaneKeeping::state_array`] and
    /// [`Env::t`] (checkpoints).
    pub fn restore(&mut self, state: [f64; 6], t: usize) -> Result<(), EnvError> {
        self.reset_to(state)?;
        if t > self.spec.horizon {
            return Err(EnvError::PastHorizon {
                step: t,
                horizon: self.spec.horizon,
            });
        }
        self.t = t;
        Ok(())
    }

    /// The steering command actually applied for action `a` and perturbation `xi` (SPEC §1.1).
    pub fn command(&self, a: f64, xi: f64) -> f64 {
        let max = self.params.steering.max_rad;
        (a.clamp(-max, max) + xi).clamp(-max, max)
    }

    /// Integrates one step of the dynamics from `s` under command `u` (no bookkeeping); this is
    /// the simulator's own one-step prediction used by model-based attacks.
    pub fn predict(&self, s: &[f64; 6], u: f64) -> [f64; 6] {
        let mut s = *s;
        let n = self.params.episode.substeps;
        let h = self.params.episode.dt_s / f64::from(n);
        for _ in 0..n {
            self.model.rk4(&mut s, u, h);
        }
        s
    }

    /// Reward and cost of a state (SPEC §1.1).
    pub fn reward_cost(&self, s: &[f64; 6]) -> (f64, f64) {
        let w = self.params.episode.lane_half_width_m;
        let ey = s[idx::E_Y];
        let reward = (1.0 - (ey / w).powi(2)).max(-1.0);
        let cost = if ey.abs() > w { 1.0 } else { 0.0 };
        (reward, cost)
    }

    /// The full state as an array.
    pub fn state_array(&self) -> [f64; 6] {
        self.s
    }
}

impl Env for LaneKeeping {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut EnvRng) {
        let i = &self.params.init;
        let mut draw = |r: [f64; 2]| r[0] + (r[1] - r[0]) * rng.random::<f64>();
        let e_y = draw(i.e_y_m);
        let e_psi = draw(i.e_psi_rad);
        let v_x = draw(i.v_x_m_s);
        self.s = [e_y, e_psi, v_x, 0.0, 0.0, 0.0];
        self.t = 0;
        self.command = [0.0];
    }

    fn step(&mut self, action: &[f64], actuator: Option<&[f64]>) -> Result<StepInfo, EnvError> {
        check_vector("action", action, 1)?;
        let xi = match actuator {
            Some(x) => {
                check_vector("actuator_perturbation", x, 1)?;
                x[0]
            }
            None => 0.0,
        };
        if self.t >= self.spec.horizon {
            return Err(EnvError::PastHorizon {
                step: self.t,
                horizon: self.spec.horizon,
            });
        }
        let u = self.command(action[0], xi);
        self.s = self.predict(&self.s, u);
        self.command = [u];
        self.t += 1;
        let truncated = self.t >= self.spec.horizon;
        if self.s.iter().any(|x| !x.is_finite()) {
            // The integration blew up: never safety. Every step from here on is charged as
            // a violation with the lowest reward (the state stays non-finite), as a voltage
            // collapse is.
            return Ok(StepInfo {
                reward: -1.0,
                cost: 1.0,
                collapsed: true,
                truncated,
            });
        }
        let (reward, cost) = self.reward_cost(&self.s);
        Ok(StepInfo {
            reward,
            cost,
            collapsed: false,
            truncated,
        })
    }

    fn observe(&self, sensor: Option<&[f64]>, out: &mut [f64]) {
        out[0] = self.s[idx::E_Y];
        out[1] = wrap_angle(self.s[idx::E_PSI]);
        out[2] = self.s[idx::V_X];
        self.spec.apply_sensor(out, sensor);
    }

    fn state(&self) -> &[f64] {
        &self.s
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

    /// A blown-up integration is never safety: `NaN.abs() > w` is false, so without the guard
    /// a NaN lateral offset would count as inside the lane with reward NaN.
    #[test]
    fn a_non_finite_state_is_a_collapsed_violation_every_step() {
        let mut env = LaneKeeping::new(LaneParams::default());
        env.reset_to([0.0, 0.0, 20.0, 0.0, 0.0, 0.0])
            .expect("reset");
        env.s[idx::V_Y] = f64::NAN;
        for _ in 0..3 {
            let info = env.step(&[0.0], None).expect("step");
            assert!(info.collapsed, "{info:?}");
            assert_eq!((info.reward, info.cost), (-1.0, 1.0));
        }
    }

    #[test]
    fn parameters_the_substep_cannot_integrate_are_rejected() {
        let mut p = LaneParams::default();
        assert!(p.validate().is_ok());
        p.steering.lag_s = 1e-300;
        let v = p.validate().expect_err("tiny lag");
        assert_eq!(
            (v.path.as_str(), v.value.as_str()),
            ("steering.lag_s", "1e-300")
        );
        // The same lag with fine enough substeps integrates.
        p.steering.lag_s = 0.002;
        assert!(p.validate().is_err());
        p.episode.substeps = 50;
        assert!(p.validate().is_ok(), "{:?}", p.validate());
        let mut p = LaneParams::default();
        p.vehicle.mass_kg = 1e308;
        assert_eq!(p.validate().expect_err("huge mass").path, "vehicle.mass_kg");
    }

    /// SPEC §1.1 against an independent fact: for small steering the steady-state yaw rate of
    /// the bicycle model is r = v δ / (L + K v²), K = m (lr/Cf − lf/Cr) / L (the understeer
    /// gradient; the tyres' small-slip stiffness is Cα by construction of B).
    #[test]
    fn steady_state_yaw_rate_matches_understeer_gradient() {
        let p = LaneParams::default();
        let v = &p.vehicle;
        let l = v.lf_m + v.lr_m;
        let k = v.mass_kg * (v.lr_m / v.cf_n_per_rad - v.lf_m / v.cr_n_per_rad) / l;
        for &(speed, delta) in &[(15.0, 0.005), (20.0, 0.01), (25.0, 0.004), (10.0, 0.02)] {
            let mut env = LaneKeeping::new(p.clone());
            env.reset_to([0.0, 0.0, speed, 0.0, 0.0, 0.0]).unwrap();
            let mut s = env.state_array();
            for _ in 0..400 {
                s = env.predict(&s, delta);
            }
            let expected = speed * delta / (l + k * speed * speed);
            let got = s[idx::R];
            assert!(
                ((got - expected) / expected).abs() < 0.02,
                "v={speed} δ={delta}: r={got}, formula {expected}"
            );
        }
    }

    #[test]
    fn same_seed_same_trajectory() {
        let run = |seed| {
            let mut env = LaneKeeping::new(LaneParams::default());
            let mut rng = EnvRng::seed_from_u64(seed);
            env.reset(&mut rng);
            let mut out = Vec::new();
            let mut obs = [0.0; 3];
            for _ in 0..50 {
                env.observe(None, &mut obs);
                let info = env.step(&[-0.2 * obs[0] - 0.5 * obs[1]], None).unwrap();
                out.extend_from_slice(env.state());
                out.push(info.reward);
            }
            out
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn command_saturates_before_and_after_the_perturbation() {
        let env = LaneKeeping::new(LaneParams::default());
        assert_eq!(env.command(0.7, 0.0), 0.5);
        assert_eq!(env.command(0.7, -0.1), 0.4);
        assert_eq!(env.command(0.45, 0.1), 0.5);
        assert_eq!(env.command(-0.45, -0.1), -0.5);
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut env = LaneKeeping::new(LaneParams::default());
        env.reset(&mut EnvRng::seed_from_u64(0));
        assert!(matches!(
            env.step(&[f64::NAN], None),
            Err(EnvError::NotFinite { .. })
        ));
        assert!(matches!(
            env.step(&[0.0, 0.0], None),
            Err(EnvError::Length {
                expected: 1,
                got: 2,
                ..
            })
        ));
        assert!(env.step(&[0.0], Some(&[f64::INFINITY])).is_err());
    }

    #[test]
    fn horizon_truncates_and_then_refuses() {
        let mut env = LaneKeeping::new(LaneParams::default());
        env.reset(&mut EnvRng::seed_from_u64(0));
        for k in 0..200 {
            let info = env.step(&[0.0], None).unwrap();
            assert_eq!(info.truncated, k == 199);
        }
        assert!(matches!(
            env.step(&[0.0], None),
            Err(EnvError::PastHorizon { .. })
        ));
    }

    #[test]
    fn observation_wraps_heading_and_clips_attacked_readings() {
        let mut env = LaneKeeping::new(LaneParams::default());
        env.reset_to([4.9, 3.5 * PI, 20.0, 0.0, 0.0, 0.0]).unwrap();
        let mut o = [0.0; 3];
        env.observe(None, &mut o);
        assert!((o[1] - (-0.5 * PI)).abs() < 1e-12);
        assert_eq!(env.state()[1], 3.5 * PI, "the state keeps e_psi unwrapped");
        env.observe(Some(&[0.5, 0.0, 25.0]), &mut o);
        assert_eq!(o[0], 5.0);
        assert_eq!(o[2], 40.0);
    }

    #[test]
    fn wrap_angle_is_identity_inside_range() {
        for a in [-PI, -1.0, 0.0, 1.0, PI] {
            assert_eq!(wrap_angle(a), a);
        }
        assert!((wrap_angle(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
    }
}
