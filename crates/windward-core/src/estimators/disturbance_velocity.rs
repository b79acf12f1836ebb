//! `disturbance-velocity`: the open-loop model against the real boat (thesis §4.3).
//!
//! The model `M nu_hat_dot + C_RB(nu_hat) nu_hat + d(nu_hat) = tau` (eq. 4.11, with the C_RB
//! of eq. 3.4) is driven by the same actuator force as the boat; the velocity difference
//! `nu - nu_hat` averaged over N samples (eq. 4.12) points where the weather pushes
//! (eq. 4.13, atan2).
//!
//! Made sound over long logs (documented choice, docs/estimators.md):
//! * An open-loop simulation drifts without bound, so it restarts from the measured velocity
//!   every `window_s` seconds; each window gives one estimate.
//! * Within a window the difference grows as `M e_dot = F - D e`, so its mean over the window
//!   is `e_bar = G F` with `G_i = (1 - (1 - exp(-a T)) / (a T)) / D_ii`, `a = D_ii / M_ii`
//!   (a plain `T / (2 M_ii)` where D_ii = 0). Dividing by G turns the velocity difference into
//!   a force, so a boat that is heavier or better damped sideways than lengthwise does not
//!   tilt the direction (the thesis' raw atan2 of velocities does).
//! * The window's force is turned to NED with the window's mean heading, and the estimate is
//!   the mean of the last `windows` windows, with the batch-means uncertainty.
use super::{
    finish, scaled, ActuatorModel, ActuatorState, BlockMeans, Estimate, ForceEstimate, Method,
    Sample, Scale,
};
use crate::model::{Model, Vessel};

/// Batch means over 6 windows miss the slow model-mismatch errors; this factor makes sigma
/// match them on the calibration runs (seeds 101-103 of the thesis scenarios).
pub const SIGMA_SCALE: f64 = 1.4;

#[derive(Debug, Clone)]
pub struct DisturbanceVelocity {
    pub model: Model,
    pub actuators: ActuatorModel,
    pub window_s: f64,
    pub windows: usize,
    pub min_force_n: f64,
    /// linear surge and sway damping and mass, for G
    d_lin: [f64; 2],
    m_diag: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceVelocityState {
    pub actuators: ActuatorState,
    pub tau: [f64; 3],
    pub nu_hat: [f64; 3],
    pub started: bool,
    pub prev_time_s: f64,
    /// integral of (nu - nu_hat) over the current window, body frame
    pub e_int: [f64; 2],
    pub elapsed_s: f64,
    /// sums of sin and cos of the heading over the window (its circular mean)
    pub heading_sc: [f64; 2],
    pub windows: BlockMeans,
    pub last: Estimate,
}

impl DisturbanceVelocityState {
    /// A new window: the open-loop model starts again from the measured velocity.
    fn restart_window(&mut self, nu_measured: [f64; 3]) {
        self.nu_hat = nu_measured;
        self.e_int = [0.0; 2];
        self.elapsed_s = 0.0;
        self.heading_sc = [0.0; 2];
    }
}

impl DisturbanceVelocity {
    /// Default rule: windows of 10 s, the mean of the last 6 (60 s).
    pub fn new(vessel: &Vessel) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let d = &vessel.damping.linear;
        let m = &vessel.mass_matrix;
        Ok(DisturbanceVelocity {
            actuators: ActuatorModel::new(vessel, false),
            window_s: 10.0,
            windows: 6,
            min_force_n: Scale::of(vessel).min_force_n,
            d_lin: [d[0][0], d[1][1]],
            m_diag: [m[0][0], m[1][1]],
            model,
        })
    }

    /// G_i for a window of length t: mean velocity difference per newton of force.
    fn gain(&self, i: usize, t: f64) -> f64 {
        let (d, m) = (self.d_lin[i], self.m_diag[i]);
        let a = d / m;
        if a * t < 1e-6 {
            t / (2.0 * m)
        } else {
            (1.0 - (1.0 - (-a * t).exp()) / (a * t)) / d
        }
    }

    /// The force of the current (possibly partial) window, body frame.
    fn window_force(&self, st: &DisturbanceVelocityState) -> [f64; 2] {
        let t = st.elapsed_s;
        [
            st.e_int[0] / t / self.gain(0, t),
            st.e_int[1] / t / self.gain(1, t),
        ]
    }

    fn propagate(&self, nu: &[f64; 3], tau: &[f64; 3], dt: f64) -> [f64; 3] {
        // RK4 of the open-loop model in sub-steps of at most 0.1 s
        let mut x = *nu;
        let n = super::substeps(dt, 0.1);
        let h = dt / n as f64;
        for _ in 0..n {
            let f = |v: &[f64; 3]| self.model.nu_dot(v, tau, 0.0, 0.0);
            let k1 = f(&x);
            let x2 = [
                x[0] + 0.5 * h * k1[0],
                x[1] + 0.5 * h * k1[1],
                x[2] + 0.5 * h * k1[2],
            ];
            let k2 = f(&x2);
            let x3 = [
                x[0] + 0.5 * h * k2[0],
                x[1] + 0.5 * h * k2[1],
                x[2] + 0.5 * h * k2[2],
            ];
            let k3 = f(&x3);
            let x4 = [x[0] + h * k3[0], x[1] + h * k3[1], x[2] + h * k3[2]];
            let k4 = f(&x4);
            for i in 0..3 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        x
    }
}

impl Method for DisturbanceVelocity {
    type State = DisturbanceVelocityState;

    fn init(&self) -> Self::State {
        DisturbanceVelocityState {
            actuators: ActuatorState::default(),
            tau: [0.0; 3],
            nu_hat: [0.0; 3],
            started: false,
            prev_time_s: f64::NAN,
            e_int: [0.0; 2],
            elapsed_s: 0.0,
            heading_sc: [0.0; 2],
            windows: BlockMeans::default(),
            last: Estimate::default(),
        }
    }

    fn step(&self, state: &Self::State, s: &Sample) -> (Self::State, Estimate) {
        let measured = s.u_mps.is_finite() && s.v_mps.is_finite() && s.heading_rad.is_finite();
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
        let r_meas = if s.r_radps.is_finite() {
            s.r_radps
        } else {
            state.nu_hat[2]
        };
        if !state.started {
            next.started = true;
            next.nu_hat = [s.u_mps, s.v_mps, r_meas];
            next.tau = tau;
            return (next, Estimate::default());
        }
        if dt > super::GAP_S {
            // a gap: the window in progress is lost; a new one starts from the measurement
            next.restart_window([s.u_mps, s.v_mps, r_meas]);
            next.tau = tau;
            let est = super::held(&state.last);
            next.last = est;
            return (next, est);
        }
        // open-loop model over the interval with the force held from the previous sample
        next.nu_hat = self.propagate(&state.nu_hat, &state.tau, dt);
        next.tau = tau;
        next.e_int[0] += (s.u_mps - next.nu_hat[0]) * dt;
        next.e_int[1] += (s.v_mps - next.nu_hat[1]) * dt;
        next.elapsed_s += dt;
        let (sp, cp) = s.heading_rad.sin_cos();
        next.heading_sc[0] += sp * dt;
        next.heading_sc[1] += cp * dt;
        if next.elapsed_s >= self.window_s * (1.0 - 1e-9) {
            let f = self.window_force(&next);
            let psi = next.heading_sc[0].atan2(next.heading_sc[1]);
            let (s_, c_) = psi.sin_cos();
            let f_ned = [c_ * f[0] - s_ * f[1], s_ * f[0] + c_ * f[1]];
            next.windows.push(f_ned, 1.0, 1.0, self.windows);
            next.restart_window([s.u_mps, s.v_mps, r_meas]);
        }
        let est = if next.windows.complete() == 0 {
            if next.elapsed_s > 0.0 {
                let f = self.window_force(&next);
                let f_ned = [cp * f[0] - sp * f[1], sp * f[0] + cp * f[1]];
                let inf = [[f64::MAX, 0.0], [0.0, f64::MAX]];
                finish(&ForceEstimate {
                    force_ne_n: f_ned,
                    cov: inf,
                    heading_rad: s.heading_rad,
                    converging: true,
                    min_force_n: self.min_force_n,
                    force_known: true,
                })
            } else {
                Estimate::default()
            }
        } else {
            let (m, cov) = next
                .windows
                .mean_cov(self.windows)
                .expect("a window is complete");
            let converging = next.windows.complete() < 2;
            finish(&ForceEstimate {
                force_ne_n: m,
                cov: super::plus(
                    scaled(cov, SIGMA_SCALE),
                    self.actuators.model_cov(&next.actuators),
                ),
                heading_rad: s.heading_rad,
                converging,
                min_force_n: self.min_force_n,
                force_known: true,
            })
        };
        next.last = est;
        (next, est)
    }
}
