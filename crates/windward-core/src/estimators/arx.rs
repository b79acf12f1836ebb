//! `arx`: the velocity-difference idea with a 2x2 MIMO ARX model (thesis §4.4, eq. 4.14).
//!
//! `A(q) y(t) = B(q) u(t) + e(t)` with inputs u = [tau_x, tau_y] from the vessel's thruster
//! model and outputs y = [u, v]:
//! `y_k = -sum_i A_i y_{k-i} + sum_j B_j u_{k-nk-j}`. The model is read from a file (fitted from
//! step trials; `windward/presets/arx/`). It runs open loop from the measured outputs and is
//! restarted every `window_s`, like `disturbance-velocity`; a constant input-equivalent
//! disturbance F makes the mean difference over a window `e_bar = G F`, where G is the mean of
//! the model's step responses over the window's samples, computed once from A and B. So
//! `F = G^-1 e_bar`, turned to NED with the window's mean heading and averaged over the last
//! `windows` windows with the batch-means uncertainty.
//!
//! The ARX model is discrete at its own `dt_s`; a sample whose time step differs from it by
//! more than half restarts the window (a gap).
//!
//! The identified dynamics are a model of their own that the thrust map's uncertainty does
//! not cover: on the bench's perturbed supply vessel in light weather the method was 61° off
//! with a sigma of 16° and `ok` (the ARX model identified on another description of the
//! boat). So the model-based baseline runs beside it on the same samples, as it does beside
//! the gain-free variant: what the two disagree by beyond the baseline's own sigma is the
//! method's bias, and its sigma is no smaller
//! ([`super::baseline::no_surer_than_its_disagreement`]).
use super::{
    finish, ActuatorModel, ActuatorState, BlockMeans, Estimate, ForceEstimate, Method, Sample,
    Scale,
};
use crate::error::CoreError;
use crate::model::Vessel;
use serde::Deserialize;

/// Highest ARX order (na, nb + nk) the streaming state holds.
pub const MAX_ORDER: usize = 8;

/// A 2x2 MIMO ARX model in the core's form.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArxModel {
    pub dt_s: f64,
    /// A_1 .. A_na
    pub a: Vec<[[f64; 2]; 2]>,
    /// B_0 .. B_{nb-1}, applied to u_{k-nk-j}
    pub b: Vec<[[f64; 2]; 2]>,
    pub nk: usize,
}

#[derive(Debug, Clone)]
pub struct Arx {
    pub arx: ArxModel,
    pub actuators: ActuatorModel,
    pub window_s: f64,
    pub windows: usize,
    pub min_force_n: f64,
    /// inverse of the mean step response over a window
    g_inv: [[f64; 2]; 2],
    window_samples: usize,
    /// the model-based baseline on the same samples, which bounds its sigma
    pub check: Box<super::baseline::Baseline>,
}

/// Fixed-size history, newest first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct History {
    pub v: [[f64; 2]; MAX_ORDER],
}

impl History {
    fn push(&mut self, x: [f64; 2]) {
        for i in (1..MAX_ORDER).rev() {
            self.v[i] = self.v[i - 1];
        }
        self.v[0] = x;
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArxState {
    pub actuators: ActuatorState,
    pub y_meas: History,
    pub y_sim: History,
    pub u: History,
    pub filled: usize,
    pub prev_time_s: f64,
    pub e_sum: [f64; 2],
    pub n_in_window: usize,
    pub heading_sc: [f64; 2],
    pub windows: BlockMeans,
    pub last: Estimate,
    /// the model-based baseline beside it
    pub check: super::baseline::BaselineState,
}

fn mat_vec(m: &[[f64; 2]; 2], x: &[f64; 2]) -> [f64; 2] {
    [
        m[0][0] * x[0] + m[0][1] * x[1],
        m[1][0] * x[0] + m[1][1] * x[1],
    ]
}

impl ArxModel {
    /// One step of the model: the output after `y` (newest first) and `u` (newest first).
    fn predict(&self, y: &History, u: &History) -> [f64; 2] {
        let mut out = [0.0; 2];
        for (i, a) in self.a.iter().enumerate() {
            let t = mat_vec(a, &y.v[i]);
            out[0] -= t[0];
            out[1] -= t[1];
        }
        for (j, b) in self.b.iter().enumerate() {
            // u.v[0] is u_k (the newest input), so u_{k-nk-j} sits at nk + j
            let t = mat_vec(b, &u.v[self.nk + j]);
            out[0] += t[0];
            out[1] += t[1];
        }
        out
    }

    /// Mean over samples 1..=n of the step response to a unit step in each input (columns).
    pub fn mean_step_response(&self, n: usize) -> [[f64; 2]; 2] {
        let mut g = [[0.0; 2]; 2];
        for input in 0..2 {
            let mut y = History {
                v: [[0.0; 2]; MAX_ORDER],
            };
            let mut u = History {
                v: [[0.0; 2]; MAX_ORDER],
            };
            let mut step = [0.0; 2];
            step[input] = 1.0;
            let mut acc = [0.0; 2];
            for _ in 0..n {
                u.push(step);
                let out = self.predict(&y, &u);
                y.push(out);
                acc[0] += out[0];
                acc[1] += out[1];
            }
            g[0][input] = acc[0] / n as f64;
            g[1][input] = acc[1] / n as f64;
        }
        g
    }

    pub fn check(&self) -> Result<(), CoreError> {
        if !(self.dt_s.is_finite() && (MIN_DT_S..=MAX_DT_S).contains(&self.dt_s)) {
            return Err(CoreError::invalid(
                "arx.dt_s",
                self.dt_s,
                format!("a sample time from {MIN_DT_S} to {MAX_DT_S} s"),
            ));
        }
        let finite = |m: &[[[f64; 2]; 2]]| m.iter().flatten().flatten().all(|x| x.is_finite());
        if !finite(&self.a) || !finite(&self.b) {
            return Err(CoreError::invalid(
                "arx.a / arx.b",
                "NaN or infinity",
                "finite coefficients",
            ));
        }
        if self.a.is_empty() || self.a.len() > MAX_ORDER {
            return Err(CoreError::invalid(
                "arx.a",
                self.a.len(),
                format!("1 to {MAX_ORDER} matrices"),
            ));
        }
        if self.b.is_empty() || self.nk + self.b.len() > MAX_ORDER {
            return Err(CoreError::invalid(
                "arx.b",
                self.b.len(),
                format!("1 or more matrices with nk + nb <= {MAX_ORDER}"),
            ));
        }
        Ok(())
    }
}

/// Sample times an ARX model may have, s: a model's window is `10 s / dt_s` samples.
pub const MIN_DT_S: f64 = 1e-3;
pub const MAX_DT_S: f64 = 10.0;

impl Arx {
    /// Default rule: windows of 10 s, the mean of the last 6.
    pub fn new(vessel: &Vessel, arx: ArxModel) -> Result<Self, CoreError> {
        arx.check()?;
        let window_s = 10.0;
        let window_samples = (window_s / arx.dt_s).round().max(1.0) as usize;
        let g = arx.mean_step_response(window_samples);
        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        if !det.is_finite() || det.abs() < 1e-300 {
            return Err(CoreError::invalid(
                "arx",
                det,
                "a model whose step responses are invertible",
            ));
        }
        let g_inv = [
            [g[1][1] / det, -g[0][1] / det],
            [-g[1][0] / det, g[0][0] / det],
        ];
        Ok(Arx {
            actuators: ActuatorModel::new(vessel, false),
            window_s,
            windows: 6,
            min_force_n: Scale::of(vessel).min_force_n,
            g_inv,
            window_samples,
            arx,
            check: Box::new(super::baseline::Baseline::new(vessel, false)),
        })
    }

    fn restart(&self, st: &mut ArxState) {
        st.y_sim = st.y_meas;
        st.e_sum = [0.0; 2];
        st.n_in_window = 0;
        st.heading_sc = [0.0; 2];
    }
}

impl Method for Arx {
    type State = ArxState;

    fn init(&self) -> Self::State {
        let h = History {
            v: [[0.0; 2]; MAX_ORDER],
        };
        ArxState {
            actuators: ActuatorState::default(),
            y_meas: h,
            y_sim: h,
            u: h,
            filled: 0,
            prev_time_s: f64::NAN,
            e_sum: [0.0; 2],
            n_in_window: 0,
            heading_sc: [0.0; 2],
            windows: BlockMeans::default(),
            last: Estimate::default(),
            check: self.check.init(),
        }
    }

    fn step(&self, state: &Self::State, s: &Sample) -> (Self::State, Estimate) {
        let measured = s.u_mps.is_finite() && s.v_mps.is_finite() && s.heading_rad.is_finite();
        let (check, checked) = self.check.step(&state.check, s);
        let prepared = super::prepare(
            &self.actuators,
            &state.actuators,
            state.prev_time_s,
            s,
            measured,
        );
        let Some((dt, act, tau)) = prepared else {
            let mut held = *state;
            held.check = check;
            return (held, super::held(&state.last));
        };
        let mut next = *state;
        next.check = check;
        next.actuators = act;
        let gap = state.filled > 0 && (dt - self.arx.dt_s).abs() > 0.5 * self.arx.dt_s;
        next.prev_time_s = s.time_s;
        next.u.push([tau[0], tau[1]]);
        let y = [s.u_mps, s.v_mps];
        if gap {
            next.filled = 0;
        }
        let need = self.arx.a.len().max(self.arx.nk + self.arx.b.len());
        if next.filled < need {
            // (re)fill the history before simulating
            next.y_meas.push(y);
            next.filled += 1;
            if next.filled == need {
                self.restart(&mut next);
            }
            let mut est = state.last;
            est.skipped = gap;
            next.last = est;
            return (next, est);
        }
        let y_hat = self.arx.predict(&next.y_sim, &next.u);
        next.y_sim.push(y_hat);
        next.y_meas.push(y);
        next.e_sum[0] += y[0] - y_hat[0];
        next.e_sum[1] += y[1] - y_hat[1];
        next.n_in_window += 1;
        let (sp, cp) = s.heading_rad.sin_cos();
        next.heading_sc[0] += sp;
        next.heading_sc[1] += cp;
        if next.n_in_window >= self.window_samples {
            let n = next.n_in_window as f64;
            let f = mat_vec(&self.g_inv, &[next.e_sum[0] / n, next.e_sum[1] / n]);
            let psi = next.heading_sc[0].atan2(next.heading_sc[1]);
            let (s_, c_) = psi.sin_cos();
            next.windows.push(
                [c_ * f[0] - s_ * f[1], s_ * f[0] + c_ * f[1]],
                1.0,
                1.0,
                self.windows,
            );
            self.restart(&mut next);
        }
        let mut est = match next.windows.mean_cov(self.windows) {
            Some((m, cov)) => finish(&ForceEstimate {
                force_ne_n: m,
                cov: super::plus(cov, self.actuators.model_cov(&next.actuators)),
                heading_rad: s.heading_rad,
                converging: next.windows.complete() < 2,
                min_force_n: self.min_force_n,
                force_known: true,
            }),
            None => Estimate::default(),
        };
        super::baseline::no_surer_than_its_disagreement(&mut est, &checked);
        next.last = est;
        (next, est)
    }
}
