//! `kalman`: an extended Kalman filter on the 3-DOF model with a slowly varying bias force
//! in NED, the industrial DP observer (Sørensen 2011; Fossen 2021 §13.3).
//!
//! State `x = [N, E, psi, u, v, r, b_N, b_E, b_psi]`:
//! ```text
//! eta_dot = R(psi) nu
//! M nu_dot = tau + [R(psi)^T b_NE ; b_psi] - C_RB(nu) nu - d(nu)     (thesis eq. 4.1)
//! b_dot   = w_b                                                        (random walk)
//! ```
//! tau comes from the helm signals through the vessel's thruster model. The mean is
//! propagated with the midpoint rule in sub-steps of at most `max_step_s`, the covariance
//! with `F = I + dt df/dx` (the Jacobian analytic, checked against central differences in
//! the tests) and `Q dt`. Measurements (position,
//! heading, surge and sway velocity, yaw rate when logged) are applied one by one as scalar
//! updates; a NaN measurement is simply not applied. The bias b_NE is the lumped
//! environmental force: it points where the weather pushes, and its covariance gives the
//! direction's uncertainty.
//!
//! Default rules from the vessel (no tuning per log, [`KalmanSettings`]): acceleration noise
//! 0.003 m/s^2 over 10 s correlation in surge and sway (and the same over L/4 in yaw); bias
//! random walk 0.0005 m/s^2 x M_ii per sqrt(60 s); measurement noise 0.5 m, 0.5 deg,
//! 0.05 m/s, 0.3 deg/s; initial bias sigma 10 % of the summed thrust. The noise levels were
//! chosen on calibration runs (seeds 101-103 of the thesis scenarios, not the tests' seeds) so
//! that the truth falls inside +-1 sigma about 68 % of the time: a larger bias walk tracks
//! weather changes faster but claims a wider sigma than the errors it makes. So the walk is
//! small, and made 30 times larger only while the 10 s exponential mean of the normalised
//! velocity innovations lies beyond 5 of its standard deviations: a persistent misfit, which
//! is what a change of the weather gives (innovation-based adaptation).
use super::Scale;
use super::{ekf, held_velocity_var, ActuatorModel, ActuatorState, Estimate, Method, Sample};
use crate::model::{Model, Vessel};
use nalgebra::{SMatrix, SVector};

type V9 = SVector<f64, 9>;
type M9 = SMatrix<f64, 9, 9>;

/// Parameters of the filter.
#[derive(Debug, Clone)]
pub struct Kalman {
    pub model: Model,
    pub actuators: ActuatorModel,
    /// continuous process noise densities on [u, v, r, b_N, b_E, b_psi]
    pub q: [f64; 6],
    pub p0_std: [f64; 9],
    /// the sensors' noise, the steps, the adaptation and the doubt, as the other filter's
    pub common: ekf::Common,
}

/// Filter state: mean, covariance, thruster lag, last actuator force, clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanState {
    pub x: V9,
    pub p: M9,
    pub actuators: ActuatorState,
    pub tau: [f64; 3],
    /// the actuator force's unmodelled integral over a hold ([`super::Drive::held_force_var`])
    pub held_force_var: [[f64; 3]; 3],
    pub clock: ekf::Clock,
}

/// The filter's noise settings (the documented default rule in [`KalmanSettings::default`]).
#[derive(Debug, Clone, Copy, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanSettings {
    /// std of the unmodelled acceleration (waves, gusts, model error), m/s^2
    pub accel_noise_mps2: f64,
    /// its correlation time, s (white-noise density = std^2 x this)
    pub accel_correlation_s: f64,
    /// how far the bias force may wander, as an acceleration M_ii x this, m/s^2 ...
    pub bias_walk_mps2: f64,
    /// ... per this time, s
    pub bias_walk_time_s: f64,
    /// measurement std of [north m, east m, heading rad, u m/s, v m/s, r rad/s]
    pub sensor_std: [f64; 6],
    /// bias-walk factor while the velocity innovations show a persistent mean (a change of
    /// the weather); 1 = no adaptation
    pub adapt_factor: f64,
    /// while that mean lasts, let each weather state wander at least its prior's width within
    /// the adaptation's time (10 s) rather than `adapt_factor` times its walk alone
    /// ([`super::ekf::walk_density`]): the filter follows a change of the weather in seconds,
    /// and a misfit that outlasts it says the model, not the weather, is wrong
    pub adapt_to_prior: bool,
    /// the fast change detector ([`super::ekf::Detector`]): the velocity innovations' mean
    /// over this time, s, ...
    pub change_detect_time_s: f64,
    /// ... beyond this many of the spread it has had (0 = only the 10 s mean's bound)
    pub change_detect_z: f64,
    /// the filter's weather states: `environment` (current, wind and a residual, whose force
    /// turns with the hull: [`super::kalman_environment`]) or `ned-bias` (one NED force)
    pub weather_model: WeatherModel,
    /// priors and walks of the environment model
    pub environment: super::kalman_environment::EnvironmentSettings,
    /// misfit z-score beyond which the status is `model-doubt` (0 = never; default
    /// [`super::MODEL_DOUBT_Z`])
    pub model_doubt_z: f64,
    /// how many times what a position fix's innovations show beyond the sensor's variance is
    /// added to its weight (0 = the sensor's own always; default
    /// [`super::ekf::FIX_WANDER_FACTOR`], chosen by `scripts/tune_fix_wander.py`)
    pub fix_wander_factor: f64,
    /// the force's 1σ that a wandering fix adds to the published covariance, per metre of
    /// the wander its innovations show beyond the sensor's noise and per N/(m/s) of the
    /// hull's linear damping in surge and sway, 1/s (0 = none; default
    /// [`super::ekf::FIX_WANDER_SIGMA_PER_S`], chosen by `scripts/tune_fix_wander_sigma.py`)
    pub fix_wander_sigma_per_s: f64,
}

/// What the Kalman filter's weather states are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeatherModel {
    /// current, wind and a residual force (default)
    #[default]
    Environment,
    /// one slowly varying force in NED (the industrial DP observer's bias)
    NedBias,
}

impl Default for KalmanSettings {
    fn default() -> Self {
        KalmanSettings {
            accel_noise_mps2: 0.003,
            accel_correlation_s: 10.0,
            bias_walk_mps2: 0.0005,
            bias_walk_time_s: 60.0,
            sensor_std: [
                0.5,
                0.5,
                0.5f64.to_radians(),
                0.05,
                0.05,
                0.3f64.to_radians(),
            ],
            adapt_factor: 30.0,
            adapt_to_prior: true,
            change_detect_time_s: CHANGE_DETECT_TIME_S,
            change_detect_z: CHANGE_DETECT_Z,
            weather_model: WeatherModel::default(),
            environment: Default::default(),
            model_doubt_z: super::MODEL_DOUBT_Z,
            fix_wander_factor: super::ekf::FIX_WANDER_FACTOR,
            fix_wander_sigma_per_s: super::ekf::FIX_WANDER_SIGMA_PER_S,
        }
    }
}

/// The fast change detector's time, s: a few seconds of velocity innovations show a step
/// of the weather (`scripts/tune_change_detector.py`).
pub const CHANGE_DETECT_TIME_S: f64 = 4.0;
/// ... and its bound, in the spreads its mean has had (`scripts/tune_change_detector.py`).
pub const CHANGE_DETECT_Z: f64 = 4.0;

impl KalmanSettings {
    /// The fast change detector these settings give; an impossible setting is refused naming
    /// its field.
    pub fn detector(&self) -> Result<ekf::Detector, crate::CoreError> {
        let (t, z) = (self.change_detect_time_s, self.change_detect_z);
        if !(t.is_finite() && t > 0.0) {
            return Err(crate::CoreError::invalid(
                "kalman.change_detect_time_s",
                t,
                "a finite time > 0 s",
            ));
        }
        if !(z.is_finite() && z >= 0.0) {
            return Err(crate::CoreError::invalid(
                "kalman.change_detect_z",
                z,
                "a finite bound >= 0 (0 = off)",
            ));
        }
        Ok(ekf::Detector { time_s: t, z })
    }

    /// What both filters take from these settings for the vessel: the sensors' noise, a
    /// prediction step of at most 0.1 s, 5 s of `converging`, the vessel's smallest force,
    /// the adaptation over 10 s, the detector and the doubt.
    pub fn common(&self, vessel: &Vessel) -> Result<ekf::Common, crate::CoreError> {
        Ok(ekf::Common {
            r_std: self.sensor_std,
            max_step_s: 0.1,
            settle_s: 5.0,
            min_force_n: Scale::of(vessel).min_force_n,
            adapt_time_s: 10.0,
            adapt_factor: self.adapt_factor.max(1.0),
            adapt_to_prior: self.adapt_to_prior,
            detector: self.detector()?,
            model_doubt_z: self.model_doubt_z,
            fix_wander_factor: self.fix_wander_factor.max(0.0),
            fix_wander_force_n_per_m: self.fix_wander_sigma_per_s.max(0.0)
                * 0.5
                * (vessel.damping.linear[0][0].abs() + vessel.damping.linear[1][1].abs()),
        })
    }
}

impl Kalman {
    pub fn new(vessel: &Vessel) -> Result<Self, crate::CoreError> {
        Self::with_settings(vessel, &KalmanSettings::default())
    }

    pub fn with_settings(vessel: &Vessel, st: &KalmanSettings) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let m = &vessel.mass_matrix;
        let l = vessel.length_m;
        let (a, tc) = (st.accel_noise_mps2, st.accel_correlation_s);
        let arm = 0.25 * l;
        let ab = st.bias_walk_mps2;
        let tb = st.bias_walk_time_s;
        let total: f64 = vessel
            .thrusters
            .iter()
            .map(|t| t.max_thrust_ahead_n())
            .sum();
        let f0 = 0.1 * total;
        Ok(Kalman {
            actuators: ActuatorModel::new(vessel, false),
            q: [
                a * a * tc,
                a * a * tc,
                (a / arm) * (a / arm) * tc,
                // one walk for both NED components (mean of surge and sway mass), so the
                // filter does not depend on how the scene is rotated
                (ab * 0.5 * (m[0][0] + m[1][1])).powi(2) / tb,
                (ab * 0.5 * (m[0][0] + m[1][1])).powi(2) / tb,
                (ab * m[2][2] / arm).powi(2) / tb,
            ],
            p0_std: [
                1.0,
                1.0,
                2f64.to_radians(),
                0.2,
                0.2,
                1f64.to_radians(),
                f0,
                f0,
                f0 * arm,
            ],
            common: st.common(vessel)?,
            model,
        })
    }

    /// f(x, tau): the time derivative of the state.
    #[inline]
    fn f(&self, x: &V9, tau: &[f64; 3]) -> V9 {
        let (s, c) = x[2].sin_cos();
        let nu = [x[3], x[4], x[5]];
        // bias force from NED into the body frame
        let bx = c * x[6] + s * x[7];
        let by = -s * x[6] + c * x[7];
        let total = [tau[0] + bx, tau[1] + by, tau[2] + x[8]];
        let nu_dot = self.model.nu_dot(&nu, &total, 0.0, 0.0);
        let mut d = V9::zeros();
        d[0] = c * nu[0] - s * nu[1];
        d[1] = s * nu[0] + c * nu[1];
        d[2] = nu[2];
        d[3] = nu_dot[0];
        d[4] = nu_dot[1];
        d[5] = nu_dot[2];
        d
    }

    /// df/dx, analytic (checked against central differences in the tests).
    pub fn jacobian(&self, x: &V9) -> M9 {
        let (s, c) = x[2].sin_cos();
        let (u, v, r) = (x[3], x[4], x[5]);
        let mut jac = M9::zeros();
        // eta_dot = R(psi) nu
        jac[(0, 2)] = -s * u - c * v;
        jac[(1, 2)] = c * u - s * v;
        jac[(0, 3)] = c;
        jac[(0, 4)] = -s;
        jac[(1, 3)] = s;
        jac[(1, 4)] = c;
        jac[(2, 5)] = 1.0;
        // g = tau + [R^T b_NE; b_psi] - C_RB(nu) nu - d(nu);  nu_dot = M^-1 g
        let vsl = &self.model.vessel;
        let (m, xg) = (vsl.mass_kg, vsl.x_g_m);
        let d = &vsl.damping;
        let dl = &d.linear;
        let (x_u, x_uu) = if u >= 0.0 {
            (dl[0][0], d.surge_quadratic_ahead)
        } else {
            (d.surge_linear_astern, d.surge_quadratic_astern)
        };
        let mut g = SMatrix::<f64, 3, 9>::zeros();
        g[(0, 2)] = -s * x[6] + c * x[7];
        g[(1, 2)] = -c * x[6] - s * x[7];
        // minus d(C_RB nu)/dnu
        g[(0, 4)] += m * r;
        g[(0, 5)] += m * (2.0 * xg * r + v);
        g[(1, 3)] -= m * r;
        g[(1, 5)] -= m * u;
        g[(2, 3)] -= m * xg * r;
        g[(2, 5)] -= m * xg * u;
        // minus d(d(nu))/dnu
        g[(0, 3)] -= x_u + 2.0 * x_uu * u.abs();
        g[(0, 4)] -= dl[0][1];
        g[(0, 5)] -= dl[0][2];
        g[(1, 3)] -= dl[1][0];
        g[(1, 4)] -= dl[1][1] + 2.0 * d.sway_quadratic * v.abs();
        g[(1, 5)] -= dl[1][2];
        g[(2, 3)] -= dl[2][0];
        g[(2, 4)] -= dl[2][1];
        g[(2, 5)] -= dl[2][2] + 2.0 * d.yaw_quadratic * r.abs();
        // d/db
        g[(0, 6)] = c;
        g[(0, 7)] = s;
        g[(1, 6)] = -s;
        g[(1, 7)] = c;
        g[(2, 8)] = 1.0;
        let rows = self.model.m_inv * g;
        jac.fixed_view_mut::<3, 9>(3, 0).copy_from(&rows);
        jac
    }

    /// The EKF's time update over `dt` (the prediction step of Fossen 2021 §13.3, in discrete
    /// form): mean `x+ = x + dt f(x + dt/2 f(x, tau), tau)` (midpoint rule on thesis eq. 4.1),
    /// covariance `P+ = F P F^T + Q dt` with `F = I + dt J`, `J = df/dx`; the bias's walk
    /// density is `bias_gain` times its own while the innovations say the weather changed, and
    /// with `adapt_to_prior` at least its prior's width per adaptation time
    /// ([`ekf::walk_density`]).
    /// One prediction step of the mean and the covariance, in place.
    fn predict(&self, x: &mut V9, p: &mut M9, tau: &[f64; 3], dt: f64, bias_gain: f64) {
        // x+ = x + dt f(x_mid): the midpoint rule for the mean
        let k1 = self.f(x, tau);
        let xm = *x + k1 * (0.5 * dt);
        let k2 = self.f(&xm, tau);
        // F P F^T with F = I + dt J, J zero in its last three rows (the bias is a walk):
        // P + dt (J P + (J P)^T) + dt^2 J P J^T, using only J's first six rows (J and its
        // products taken at the step's start, before x and P are overwritten)
        let j6 = self.jacobian(x).fixed_rows::<6>(0).into_owned();
        let jp: SMatrix<f64, 6, 9> = j6 * *p;
        let jpj: SMatrix<f64, 6, 6> = jp * j6.transpose();
        *x += k2 * dt;
        for r in 0..6 {
            for c in 0..9 {
                let v = dt * jp[(r, c)];
                p[(r, c)] += v;
                p[(c, r)] += v;
            }
            for c in 0..6 {
                p[(r, c)] += dt * dt * jpj[(r, c)];
            }
        }
        // + Q dt: the unmodelled acceleration on u, v, r; the bias's walk on b_N, b_E, b_psi
        for i in 0..6 {
            let q = if i >= 3 {
                self.common
                    .walk_density(self.q[i], self.p0_std[3 + i], bias_gain)
            } else {
                self.q[i]
            };
            p[(3 + i, 3 + i)] += q * dt;
        }
    }
}

impl Method for Kalman {
    type State = KalmanState;

    fn init(&self) -> KalmanState {
        KalmanState {
            x: V9::zeros(),
            p: M9::zeros(),
            actuators: ActuatorState::default(),
            tau: [0.0; 3],
            held_force_var: [[0.0; 3]; 3],
            clock: ekf::Clock::default(),
        }
    }

    fn step(&self, state: &KalmanState, s: &Sample) -> (KalmanState, Estimate) {
        let mut next = *state;
        let est = self.update(&mut next, s);
        (next, est)
    }

    /// The step in place (as the environment filter's: no copies of the state in and out).
    #[inline]
    fn update(&self, next: &mut KalmanState, s: &Sample) -> Estimate {
        let mut skipped = false;
        if !next.clock.started {
            let Some(motion) = ekf::first_motion(s) else {
                return Estimate {
                    skipped: true,
                    ..Estimate::default()
                };
            };
            next.x = V9::zeros();
            next.x.fixed_rows_mut::<6>(0).copy_from_slice(&motion);
            next.p = M9::from_diagonal(&V9::from_iterator(self.p0_std.iter().map(|v| v * v)));
            next.clock.start(s.time_s);
            if let Some(drive) = self.actuators.drive_in_place(&mut next.actuators, s, 0.0) {
                (next.tau, next.held_force_var) = (drive.tau, drive.held_force_var);
            }
        } else {
            // predict with the actuator force held over the interval; the bias walks faster
            // while the innovations say the weather has changed
            let tau = next.tau;
            let (dt, bias_gain, z) = self.common.time_update(
                &mut next.x,
                &mut next.p,
                &mut next.clock,
                s,
                &self.p0_std,
                |p, dt| {
                    for b in 6..9 {
                        p[(b, b)] += self.q[b - 3] * dt;
                    }
                },
                |x, p, h, gain| self.predict(x, p, &tau, h, gain),
            );
            if self.common.restarts_model_mean(bias_gain) {
                next.actuators.restart_model_mean();
            }
            match self.actuators.drive_in_place(&mut next.actuators, s, dt) {
                Some(drive) => (next.tau, next.held_force_var) = (drive.tau, drive.held_force_var),
                None => skipped = true,
            }
            // what a helm held by the log hides ([`super::Drive::held_force_var`])
            let held = held_velocity_var(&self.model.m_inv, &next.held_force_var);
            skipped |= self.common.measurement_update(
                &mut next.x,
                &mut next.p,
                &mut next.clock,
                &z,
                dt,
                &held,
            );
            ekf::symmetrize(&mut next.p);
        }
        // the filter's own covariance of the bias, plus the thrust map's uncertainty
        let cov = super::plus(
            [
                [next.p[(6, 6)], next.p[(6, 7)]],
                [next.p[(7, 6)], next.p[(7, 7)]],
            ],
            self.actuators.model_cov(&next.actuators),
        );
        self.common.publish(
            [next.x[6], next.x[7]],
            cov,
            s,
            next.x[2],
            skipped,
            &mut next.clock,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let vessel: Vessel =
            serde_json::from_str(include_str!("../../tests/data/vessel-thesis-30ft.json")).unwrap();
        let mut vessel = vessel;
        vessel.x_g_m = 0.4;
        vessel.damping.linear[1][2] = 300.0;
        let k = Kalman::new(&vessel).unwrap();
        let x = V9::from_column_slice(&[3.0, -2.0, 0.7, 0.4, -0.3, 0.05, 120.0, -80.0, 400.0]);
        let tau = [300.0, -150.0, 900.0];
        let jac = k.jacobian(&x);
        for j in 0..9 {
            let h = 1e-6 * (1.0 + x[j].abs());
            let (mut xp, mut xn) = (x, x);
            xp[j] += h;
            xn[j] -= h;
            let col = (k.f(&xp, &tau) - k.f(&xn, &tau)) / (2.0 * h);
            for i in 0..9 {
                assert!(
                    (jac[(i, j)] - col[i]).abs() < 1e-6 * (1.0 + col[i].abs()),
                    "J[{i},{j}] {} vs {}",
                    jac[(i, j)],
                    col[i]
                );
            }
        }
    }
}
