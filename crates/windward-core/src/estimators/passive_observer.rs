//! `passive-observer`: the nonlinear passive observer of Fossen & Strand (1999), thesis §4.2.
//!
//! Without the first-order wave part (the thesis leaves it out too):
//! ```text
//! eta_hat_dot = R(psi) nu_hat + K2 y~                    y~ = y - eta_hat (heading by ssa)
//! b_hat_dot   = -T_b^-1 b_hat + K3 y~
//! M nu_hat_dot = -C_RB(nu_hat) nu_hat - d(nu_hat) + R(psi)^T b_hat + tau + R(psi)^T K4 y~
//! ```
//! with y = [N, E, psi] measured and b_hat in NED. theta = atan2(b_E, b_N) is where the
//! weather pushes (thesis eq. 4.10), so `weather_from = theta + pi`; [`super::finish`] does it.
//!
//! Gains by a documented rule, not tuned per log: per axis the linearised error dynamics
//! `(s + 1/T_b)[(m s + d)(s + k2) + k4] + k3 = 0` are given a triple
//! pole at -omega_o, `omega_o = 0.15 sqrt(g / L)` (0.16 rad/s at 9 m, 0.05 rad/s at 76 m):
//! `k2 = 3 omega - d/m`, `k4 = m (3 omega^2 - (d/m) k2)`, `k3 = m omega^3`; T_b = 1000 s
//! (MSS `exPassiveObs.m`). North and east share m, d = the mean of surge and sway (gains in
//! NED must be the same in both, or the estimate would depend on the scene's rotation); yaw
//! uses M_33, D_33. Integrated with the midpoint rule in sub-steps of <= 0.1 s.
//!
//! Uncertainty: the observer gives no covariance, so sigma is measured: the spread of b_hat
//! about its own 60 s exponential mean (the fluctuation that the estimate carries).
use super::{
    finish, scaled, ActuatorModel, ActuatorState, Estimate, ForceEstimate, Method, Sample, Scale,
};
use crate::angle::ssa;
use crate::model::{Model, Vessel};

/// The spread of b_hat misses its slow errors; this factor makes sigma match them on the
/// calibration runs (seeds 101-103 of the thesis scenarios).
pub const SIGMA_SCALE: f64 = 1.3;

#[derive(Debug, Clone)]
pub struct PassiveObserver {
    pub model: Model,
    pub actuators: ActuatorModel,
    pub k2: [f64; 3],
    pub k3: [f64; 3],
    pub k4: [f64; 3],
    pub bias_time_constant_s: f64,
    pub spread_time_constant_s: f64,
    pub settle_s: f64,
    pub min_force_n: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassiveObserverState {
    pub eta_hat: [f64; 3],
    pub nu_hat: [f64; 3],
    pub b_hat: [f64; 3],
    pub actuators: ActuatorState,
    pub tau: [f64; 3],
    pub started: bool,
    pub start_time_s: f64,
    pub prev_time_s: f64,
    /// exponential mean and second moments of b_hat's N, E components
    pub b_mean: [f64; 2],
    pub b_cov: [[f64; 2]; 2],
    pub last: Estimate,
}

impl PassiveObserver {
    pub fn new(vessel: &Vessel) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let omega = 0.15 * (9.81 / vessel.length_m).sqrt();
        let m = &vessel.mass_matrix;
        let d = &vessel.damping.linear;
        let (mut k2, mut k3, mut k4) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        // N and E share one set of gains (from the mean of surge and sway), so that the
        // observer does not depend on how the scene is rotated; yaw has its own.
        let axes = [
            (0.5 * (m[0][0] + m[1][1]), 0.5 * (d[0][0] + d[1][1])),
            (0.5 * (m[0][0] + m[1][1]), 0.5 * (d[0][0] + d[1][1])),
            (m[2][2], d[2][2]),
        ];
        for (i, (mi, di)) in axes.iter().enumerate() {
            let delta = di / mi;
            k2[i] = (3.0 * omega - delta).max(0.1 * omega);
            k4[i] = mi * (3.0 * omega * omega - delta * k2[i]).max(0.0);
            k3[i] = mi * omega * omega * omega;
        }
        Ok(PassiveObserver {
            actuators: ActuatorModel::new(vessel, false),
            k2,
            k3,
            k4,
            bias_time_constant_s: 1000.0,
            spread_time_constant_s: 60.0,
            settle_s: 3.0 / omega,
            min_force_n: Scale::of(vessel).min_force_n,
            model,
        })
    }

    /// Time derivative of (eta_hat, nu_hat, b_hat) for the measurement y.
    fn f(&self, x: &[f64; 9], y: &[f64; 3], tau: &[f64; 3]) -> [f64; 9] {
        let (s, c) = x[2].sin_cos();
        let e = [y[0] - x[0], y[1] - x[1], ssa(y[2] - x[2])];
        let nu = [x[3], x[4], x[5]];
        // R^T (b + K4 y~) for the surge-sway part, yaw directly
        let gn = x[6] + self.k4[0] * e[0];
        let ge = x[7] + self.k4[1] * e[1];
        let total = [
            tau[0] + c * gn + s * ge,
            tau[1] - s * gn + c * ge,
            tau[2] + x[8] + self.k4[2] * e[2],
        ];
        let nu_dot = self.model.nu_dot(&nu, &total, 0.0, 0.0);
        let tb = self.bias_time_constant_s;
        [
            c * nu[0] - s * nu[1] + self.k2[0] * e[0],
            s * nu[0] + c * nu[1] + self.k2[1] * e[1],
            nu[2] + self.k2[2] * e[2],
            nu_dot[0],
            nu_dot[1],
            nu_dot[2],
            -x[6] / tb + self.k3[0] * e[0],
            -x[7] / tb + self.k3[1] * e[1],
            -x[8] / tb + self.k3[2] * e[2],
        ]
    }
}

impl Method for PassiveObserver {
    type State = PassiveObserverState;

    fn init(&self) -> Self::State {
        PassiveObserverState {
            eta_hat: [0.0; 3],
            nu_hat: [0.0; 3],
            b_hat: [0.0; 3],
            actuators: ActuatorState::default(),
            tau: [0.0; 3],
            started: false,
            start_time_s: f64::NAN,
            prev_time_s: f64::NAN,
            b_mean: [0.0; 2],
            b_cov: [[0.0; 2]; 2],
            last: Estimate::default(),
        }
    }

    fn step(&self, state: &Self::State, s: &Sample) -> (Self::State, Estimate) {
        let y = [s.north_m, s.east_m, s.heading_rad];
        let measured = y.iter().all(|v| v.is_finite());
        let prepared = super::prepare(
            &self.actuators,
            &state.actuators,
            state.prev_time_s,
            s,
            measured,
        );
        let Some((dt, act, tau)) = prepared else {
            return (*state, super::held(&state.last));
        };
        let mut next = *state;
        next.actuators = act;
        next.prev_time_s = s.time_s;
        if !state.started || dt > super::GAP_S {
            // start, or after a gap restart the motion from the measurement; the bias (the
            // weather) carries over a gap
            if !state.started {
                next.started = true;
                next.start_time_s = s.time_s;
            }
            next.eta_hat = y;
            next.nu_hat = [
                if s.u_mps.is_finite() { s.u_mps } else { 0.0 },
                if s.v_mps.is_finite() { s.v_mps } else { 0.0 },
                if s.r_radps.is_finite() {
                    s.r_radps
                } else {
                    0.0
                },
            ];
            next.tau = tau;
            let est = if state.started {
                super::held(&state.last)
            } else {
                Estimate::default()
            };
            next.last = est;
            return (next, est);
        }
        // integrate over the interval with tau and y held (midpoint rule, sub-steps)
        let mut x = [
            state.eta_hat[0],
            state.eta_hat[1],
            state.eta_hat[2],
            state.nu_hat[0],
            state.nu_hat[1],
            state.nu_hat[2],
            state.b_hat[0],
            state.b_hat[1],
            state.b_hat[2],
        ];
        let n = super::substeps(dt, 0.1);
        let h = dt / n as f64;
        for _ in 0..n {
            let k1 = self.f(&x, &y, &state.tau);
            let mut xm = x;
            for i in 0..9 {
                xm[i] += 0.5 * h * k1[i];
            }
            let k2 = self.f(&xm, &y, &state.tau);
            for i in 0..9 {
                x[i] += h * k2[i];
            }
        }
        next.eta_hat = [x[0], x[1], x[2]];
        next.nu_hat = [x[3], x[4], x[5]];
        next.b_hat = [x[6], x[7], x[8]];
        next.tau = tau;
        // exponential mean and covariance of b_hat (its own fluctuation)
        let a = 1.0 - (-dt / self.spread_time_constant_s).exp();
        let d = [
            next.b_hat[0] - state.b_mean[0],
            next.b_hat[1] - state.b_mean[1],
        ];
        next.b_mean = [state.b_mean[0] + a * d[0], state.b_mean[1] + a * d[1]];
        for i in 0..2 {
            for j in 0..2 {
                next.b_cov[i][j] = (1.0 - a) * (state.b_cov[i][j] + a * d[i] * d[j]);
            }
        }
        let converging = s.time_s - next.start_time_s < self.settle_s;
        let est = finish(&ForceEstimate {
            force_ne_n: [next.b_hat[0], next.b_hat[1]],
            cov: super::plus(
                scaled(next.b_cov, SIGMA_SCALE),
                self.actuators.model_cov(&next.actuators),
            ),
            heading_rad: s.heading_rad,
            converging,
            min_force_n: self.min_force_n,
            force_known: true,
        });
        next.last = est;
        (next, est)
    }
}
