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
//! with `F = I + dt df/dx` (central-difference Jacobian) and `Q dt`. Measurements (position,
//! heading, surge and sway velocity, yaw rate when logged) are applied one by one as scalar
//! updates; a NaN measurement is simply not applied. The bias b_NE is the lumped
//! environmental force: it points where the weather pushes, and its covariance gives the
//! direction's uncertainty.
//!
//! Default rules from the vessel (no tuning per log): acceleration noise 0.01 m/s^2 over
//! 10 s correlation in surge and sway (and the same over L/4 in yaw); bias random walk
//! 0.003 m/s^2 x M_ii per sqrt(60 s); measurement noise 0.5 m, 0.5 deg, 0.05 m/s, 0.3 deg/s;
//! initial bias sigma 10 % of the summed thrust.
use super::{finish, time_step, ActuatorModel, ActuatorState, Estimate, Method, Sample, Scale};
use crate::angle::ssa;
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
    /// measurement noise std of [N, E, psi, u, v, r]
    pub r_std: [f64; 6],
    pub p0_std: [f64; 9],
    pub max_step_s: f64,
    pub settle_s: f64,
    pub min_force_n: f64,
}

/// Filter state: mean, covariance, thruster lag, last actuator force, clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanState {
    pub x: V9,
    pub p: M9,
    pub actuators: ActuatorState,
    pub tau: [f64; 3],
    pub prev_time_s: f64,
    pub start_time_s: f64,
    pub started: bool,
}

impl Kalman {
    pub fn new(vessel: &Vessel) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let m = &vessel.mass_matrix;
        let l = vessel.length_m;
        let (a, tc) = (0.01, 10.0);
        let arm = 0.25 * l;
        let ab = 0.003;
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
                (ab * m[0][0]).powi(2) / 60.0,
                (ab * m[1][1]).powi(2) / 60.0,
                (ab * m[2][2] / arm).powi(2) / 60.0,
            ],
            r_std: [
                0.5,
                0.5,
                0.5f64.to_radians(),
                0.05,
                0.05,
                0.3f64.to_radians(),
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
            max_step_s: 0.1,
            settle_s: 5.0,
            min_force_n: Scale::of(vessel).min_force_n,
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

    fn predict(&self, x: &V9, p: &M9, tau: &[f64; 3], dt: f64) -> (V9, M9) {
        // midpoint rule for the mean
        let k1 = self.f(x, tau);
        let xm = x + k1 * (0.5 * dt);
        let x_next = x + self.f(&xm, tau) * dt;
        // F = I + dt J, J by central differences
        let mut jac = M9::zeros();
        for j in 0..6 {
            let h = 1e-6 * (1.0 + x[j].abs());
            let mut xp = *x;
            let mut xn = *x;
            xp[j] += h;
            xn[j] -= h;
            let col = (self.f(&xp, tau) - self.f(&xn, tau)) / (2.0 * h);
            jac.set_column(j, &col);
        }
        // the bias enters linearly: df/db through R^T and M^-1
        let (s, c) = x[2].sin_cos();
        let mi = &self.model.m_inv;
        for i in 0..3 {
            jac[(3 + i, 6)] = mi[(i, 0)] * c - mi[(i, 1)] * s;
            jac[(3 + i, 7)] = mi[(i, 0)] * s + mi[(i, 1)] * c;
            jac[(3 + i, 8)] = mi[(i, 2)];
        }
        let f = M9::identity() + jac * dt;
        let mut p_next = f * p * f.transpose();
        for i in 0..6 {
            p_next[(3 + i, 3 + i)] += self.q[i] * dt;
        }
        (x_next, p_next)
    }

    fn update_scalar(x: &mut V9, p: &mut M9, j: usize, innovation: f64, r_var: f64) {
        let s = p[(j, j)] + r_var;
        let k: V9 = p.column(j) / s;
        *x += k * innovation;
        let pj = p.row(j).into_owned();
        *p -= k * pj;
        // keep P symmetric against round-off
        *p = (*p + p.transpose()) * 0.5;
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
            prev_time_s: f64::NAN,
            start_time_s: f64::NAN,
            started: false,
        }
    }

    fn step(&self, state: &KalmanState, s: &Sample) -> (KalmanState, Estimate) {
        let mut next = *state;
        let mut skipped = false;
        if !next.started {
            let needed = [s.north_m, s.east_m, s.heading_rad, s.u_mps, s.v_mps];
            if needed.iter().any(|v| !v.is_finite()) {
                let est = Estimate {
                    skipped: true,
                    ..Estimate::default()
                };
                return (*state, est);
            }
            let r = if s.r_radps.is_finite() {
                s.r_radps
            } else {
                0.0
            };
            next.x = V9::from_column_slice(&[
                s.north_m,
                s.east_m,
                s.heading_rad,
                s.u_mps,
                s.v_mps,
                r,
                0.0,
                0.0,
                0.0,
            ]);
            next.p = M9::from_diagonal(&V9::from_iterator(self.p0_std.iter().map(|v| v * v)));
            next.started = true;
            next.start_time_s = s.time_s;
            next.prev_time_s = s.time_s;
            if let Some((act, tau)) = self.actuators.tau(&next.actuators, s, 0.0) {
                next.actuators = act;
                next.tau = tau;
            }
        } else {
            let dt = time_step(state.prev_time_s, s.time_s);
            // predict with the actuator force held over the interval
            let mut remaining = dt;
            while remaining > 0.0 {
                let h = remaining.min(self.max_step_s);
                let (x, p) = self.predict(&next.x, &next.p, &next.tau, h);
                next.x = x;
                next.p = p;
                remaining -= h;
            }
            if dt > 0.0 {
                next.prev_time_s = s.time_s;
            }
            match self.actuators.tau(&next.actuators, s, dt) {
                Some((act, tau)) => {
                    next.actuators = act;
                    next.tau = tau;
                }
                None => skipped = true,
            }
            // measurements, one by one; NaN = not measured
            let z = [
                s.north_m,
                s.east_m,
                s.heading_rad,
                s.u_mps,
                s.v_mps,
                s.r_radps,
            ];
            let mut measured = 0;
            for (j, zj) in z.iter().enumerate() {
                if zj.is_finite() {
                    let innov = if j == 2 {
                        ssa(zj - next.x[2])
                    } else {
                        zj - next.x[j]
                    };
                    Self::update_scalar(
                        &mut next.x,
                        &mut next.p,
                        j,
                        innov,
                        self.r_std[j] * self.r_std[j],
                    );
                    measured += 1;
                }
            }
            skipped |= measured < 5;
        }
        let cov = [
            [next.p[(6, 6)], next.p[(6, 7)]],
            [next.p[(7, 6)], next.p[(7, 7)]],
        ];
        let heading = if s.heading_rad.is_finite() {
            s.heading_rad
        } else {
            next.x[2]
        };
        let converging = s.time_s - next.start_time_s < self.settle_s;
        let mut est = finish(
            next.x[6],
            next.x[7],
            cov,
            heading,
            converging,
            self.min_force_n,
            true,
        );
        est.skipped = skipped;
        (next, est)
    }
}
