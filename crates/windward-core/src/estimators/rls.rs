//! Recursive least-squares smoothing of any method's output (thesis §4.5).
//!
//! The estimate is modelled as a constant observed with noise and a forgetting factor:
//! with regressor 1, RLS reduces to `P_k = P_{k-1} / (lambda_k + P_{k-1})`,
//! `x_k = x_{k-1} + P_k (y_k - x_{k-1})`, a running mean at first and an exponential mean with
//! gain `1 - lambda` once settled. The smoothed quantity is the force vector (NED) when the
//! method gives a force, its unit vector otherwise, so the 0/360 wrap never makes it jump.
//! `lambda_k = lambda^(dt)` with lambda per second, so irregular time steps are handled.
//! Smoothing correlated errors does not make them smaller in proportion, so sigma is the
//! same exponential mean of the inner sigma, not shrunk.
use super::{time_step, Estimate, Method, Sample, Status};
use crate::angle::{from_direction_rad, ssa};

/// The smoother's parameters.
#[derive(Debug, Clone, Copy)]
pub struct RlsSmoother {
    /// forgetting factor per second (0.95: a memory of about 20 s)
    pub lambda_per_s: f64,
}

/// The smoother's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RlsSmootherState {
    /// smoothed vector pointing where the weather pushes
    pub x: [f64; 2],
    pub p: f64,
    pub sigma: f64,
    pub prev_time_s: f64,
    pub started: bool,
}

impl Default for RlsSmootherState {
    fn default() -> Self {
        RlsSmootherState {
            x: [0.0; 2],
            p: 1e12,
            sigma: f64::NAN,
            prev_time_s: f64::NAN,
            started: false,
        }
    }
}

impl RlsSmoother {
    /// Smooths one estimate: pure and allocation-free.
    pub fn smooth(
        &self,
        state: &RlsSmootherState,
        est: &Estimate,
        s: &Sample,
    ) -> (RlsSmootherState, Estimate) {
        let mut next = *state;
        let mut out = *est;
        if est.skipped || !est.weather_from_rad.is_finite() {
            if state.started {
                out.weather_from_rad = from_direction_rad(state.x[0], state.x[1]);
                out.sigma_rad = state.sigma;
            }
            return (next, out);
        }
        let mag = if est.force_n.is_finite() {
            est.force_n
        } else {
            1.0
        };
        let (sf, cf) = est.weather_from_rad.sin_cos();
        let y = [-mag * cf, -mag * sf]; // where it pushes
        let dt = time_step(state.prev_time_s, s.time_s);
        let lambda = self.lambda_per_s.powf(dt);
        next.p = if state.started {
            state.p / (lambda + state.p)
        } else {
            1.0
        };
        next.x = [
            state.x[0] + next.p * (y[0] - state.x[0]),
            state.x[1] + next.p * (y[1] - state.x[1]),
        ];
        next.sigma = if state.started && state.sigma.is_finite() && est.sigma_rad.is_finite() {
            state.sigma + next.p * (est.sigma_rad - state.sigma)
        } else {
            est.sigma_rad
        };
        next.prev_time_s = s.time_s;
        next.started = true;
        let from = from_direction_rad(next.x[0], next.x[1]);
        out.weather_from_rad = from;
        out.relative_rad = if s.heading_rad.is_finite() {
            ssa(from - s.heading_rad)
        } else {
            f64::NAN
        };
        out.force_n = if est.force_n.is_finite() {
            (next.x[0].powi(2) + next.x[1].powi(2)).sqrt()
        } else {
            f64::NAN
        };
        out.sigma_rad = next.sigma;
        if out.status == Status::Ok && next.sigma > super::UNOBSERVABLE_SIGMA_RAD {
            out.status = Status::Unobservable;
        }
        (next, out)
    }
}

/// Any method followed by the smoother.
#[derive(Debug, Clone)]
pub struct Rls<M: Method> {
    pub inner: M,
    pub smoother: RlsSmoother,
}

impl<M: Method> Method for Rls<M> {
    type State = (M::State, RlsSmootherState);

    fn init(&self) -> Self::State {
        (self.inner.init(), RlsSmootherState::default())
    }

    fn step(&self, state: &Self::State, s: &Sample) -> (Self::State, Estimate) {
        let (inner, est) = self.inner.step(&state.0, s);
        let (sm, out) = self.smoother.smooth(&state.1, &est, s);
        ((inner, sm), out)
    }
}
