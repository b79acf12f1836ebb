//! `baseline`: the mean actuator force over a sliding window (thesis §5.1, §4.6).
//!
//! Holding station, mean acceleration and velocity are near zero, so the mean lumped weather
//! force is minus the mean actuator force (thesis eq. 4.1 averaged). The actuator force
//! tau = [X, Y, N] comes from the vessel's thruster model (eq. 3.15-3.16) and is turned to
//! NED with the measured heading before averaging, so heading changes inside the window are
//! handled. The thesis adds 180 deg to the actuator force's heading to get where the weather
//! force points; the weather therefore comes *from* the actuator force's own direction:
//! `weather_from = atan2(mean tau_E, mean tau_N)`.
//!
//! Uncertainty: batch means over the window's blocks (see [`super::BlockMeans`]), the boat
//! model's uncertainty, and what the method leaves out: the hull's own force
//! `C(nu) nu + D(nu) nu` (eq. 3.6, 3.8) from the measured velocities, averaged over the
//! window in NED, taken as a bias of its own size (`b b^T`). Holding station it is near
//! zero; a boat that cannot push sideways (the otter: two fixed drives) drifts until its
//! hull's sway damping takes the weather's side force, and the mean actuator force is then
//! off by that force (5 deg on 24 N in the bench), which the scatter alone does not show.
//! The gain-free variant (`gain_free = true`, thesis Fig. 5.2) uses throttle times geometry
//! with unit gain and no idle thrust: a direction only, no force. Having no force, no force
//! test could flag it, and its own scatter made it say `ok` 70 deg off; so the model-based
//! baseline runs beside it on the same samples, and the variant's sigma is at least that
//! one's and at least the angle between the two (with that one's sigma: the variant's bias
//! as the model sees it), `unobservable` beyond [`super::UNOBSERVABLE_SIGMA_RAD`], and its
//! status that one's whenever that one is not `ok`.
//!
//! The thesis' sanity check (§4.6) is reported beside it: the window's mean yaw moment of the
//! actuators, near zero when the bow or the stern is into the weather.
use super::{
    finish, scaled, ActuatorModel, ActuatorState, BlockMeans, Estimate, ForceEstimate, Method,
    Sample,
};
use crate::angle::ssa;
use crate::model::{Model, Vessel};

/// Batch-means sigma times this matches the errors on the calibration runs (seeds 101-103
/// of the thesis scenarios, `scripts/calibrate_sigma.py`): block means of 5 s are
/// anti-correlated here, the more since the helm pulses its gears below idle thrust (a pulse
/// short in one block is made up in the next; 0.85 before 2026-12-15).
pub const SIGMA_SCALE: f64 = 0.56;

/// An estimate made on the same thrust model as the model-based baseline `c` beside it, with
/// something of its own the model does not check (the gain-free variant's unit gains, the
/// ARX method's identified dynamics), is no surer than `c`, nor than the two agree: its
/// sigma is at least c's and at least the angle between them combined with c's sigma (its
/// own bias as c sees it); it takes c's status when c is not `ok`, and is `unobservable`
/// beyond [`super::UNOBSERVABLE_SIGMA_RAD`]. An estimate without a direction is left alone.
pub fn no_surer_than(est: &mut Estimate, c: &Estimate) {
    if !est.weather_from_rad.is_finite() {
        return;
    }
    let gap = ssa(est.weather_from_rad - c.weather_from_rad).abs();
    let apart = if c.weather_from_rad.is_finite() {
        gap.hypot(c.sigma_rad)
    } else {
        0.0
    };
    est.sigma_rad = est.sigma_rad.max(c.sigma_rad).max(apart);
    if c.status != super::Status::Ok {
        est.status = c.status;
    } else if est.status == super::Status::Ok && est.sigma_rad > super::UNOBSERVABLE_SIGMA_RAD {
        est.status = super::Status::Unobservable;
    }
}

/// A milder bound for an estimate whose sigma already carries the thrust map's uncertainty
/// (the ARX method): only a disagreement with the model-based baseline `c` beyond what c's
/// own sigma explains counts as its bias, `sigma >= sqrt(gap^2 - sigma_c^2)` (the gap's
/// variance is the two errors' sum: what exceeds c's share is the estimate's), `unobservable`
/// beyond [`super::UNOBSERVABLE_SIGMA_RAD`]. Where the two agree within c's sigma the
/// estimate keeps its own.
pub fn no_surer_than_its_disagreement(est: &mut Estimate, c: &Estimate) {
    if !(est.weather_from_rad.is_finite() && c.weather_from_rad.is_finite()) {
        return;
    }
    let gap = ssa(est.weather_from_rad - c.weather_from_rad).abs();
    let excess = (gap * gap - c.sigma_rad * c.sigma_rad).max(0.0).sqrt();
    est.sigma_rad = est.sigma_rad.max(excess);
    if est.status == super::Status::Ok && est.sigma_rad > super::UNOBSERVABLE_SIGMA_RAD {
        est.status = super::Status::Unobservable;
    }
}

/// Parameters of the baseline.
#[derive(Debug, Clone)]
pub struct Baseline {
    pub actuators: ActuatorModel,
    /// window length = blocks x block_s
    pub block_s: f64,
    pub blocks: usize,
    pub min_force_n: f64,
    /// for the gain-free variant: the model-based baseline whose sigma and status it takes
    pub checked_by: Option<Box<Baseline>>,
    /// the hull's model, for the own force the method leaves out (none for the gain-free
    /// variant, whose check has it)
    pub hull: Option<Model>,
}

/// State: the lag of the thrust model, the window, the time of the previous sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineState {
    pub actuators: ActuatorState,
    pub window: BlockMeans,
    pub yaw: BlockMeans,
    pub prev_time_s: f64,
    pub last: Estimate,
    /// the model-based baseline's window and lag, for the gain-free variant
    pub check: Option<CheckState>,
    /// the window of the hull's own force in NED (the part the method leaves out)
    pub own: BlockMeans,
}

/// The model-based baseline's part of the gain-free variant's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckState {
    pub actuators: ActuatorState,
    pub window: BlockMeans,
}

impl Baseline {
    /// Default rule: a 60 s window of 12 blocks of 5 s.
    pub fn new(vessel: &Vessel, gain_free: bool) -> Self {
        Baseline {
            actuators: ActuatorModel::new(vessel, gain_free),
            block_s: 5.0,
            blocks: 12,
            min_force_n: if gain_free {
                0.0
            } else {
                super::Scale::of(vessel).min_force_n
            },
            checked_by: gain_free.then(|| Box::new(Baseline::new(vessel, false))),
            hull: if gain_free {
                None
            } else {
                Model::new(vessel.clone()).ok()
            },
        }
    }

    /// The estimate from a window of NED actuator forces (the weather force is minus their
    /// mean), or None before the window holds anything.
    fn estimate_of(
        &self,
        window: &BlockMeans,
        actuators: &ActuatorState,
        own: &BlockMeans,
        heading_rad: f64,
    ) -> Option<Estimate> {
        let (m, cov) = window.mean_cov(self.blocks)?;
        // the own force left out, as a bias of its own size
        let b = match (&self.hull, own.mean_cov(self.blocks)) {
            (Some(_), Some((b, _))) => b,
            _ => [0.0; 2],
        };
        let left_out = [[b[0] * b[0], b[0] * b[1]], [b[0] * b[1], b[1] * b[1]]];
        Some(finish(&ForceEstimate {
            force_ne_n: [-m[0], -m[1]],
            cov: super::plus(
                super::plus(scaled(cov, SIGMA_SCALE), left_out),
                self.actuators.model_cov(actuators),
            ),
            heading_rad,
            converging: window.complete() < 2,
            min_force_n: self.min_force_n,
            force_known: !self.actuators.gain_free,
        }))
    }

    /// The sanity check of thesis §4.6: mean actuator yaw moment over the window, N m.
    pub fn mean_yaw_moment_nm(&self, state: &BaselineState) -> f64 {
        state
            .yaw
            .mean_cov(self.blocks)
            .map_or(f64::NAN, |(m, _)| m[0])
    }
}

impl Method for Baseline {
    type State = BaselineState;

    fn init(&self) -> BaselineState {
        BaselineState {
            actuators: ActuatorState::default(),
            window: BlockMeans::default(),
            yaw: BlockMeans::default(),
            prev_time_s: f64::NAN,
            last: Estimate::default(),
            check: self.checked_by.as_ref().map(|_| CheckState {
                actuators: ActuatorState::default(),
                window: BlockMeans::default(),
            }),
            own: BlockMeans::default(),
        }
    }

    fn step(&self, state: &BaselineState, s: &Sample) -> (BaselineState, Estimate) {
        let measured = s.heading_rad.is_finite();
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
        let (sp, cp) = s.heading_rad.sin_cos();
        // tau in NED: R(psi) [X, Y]
        let tau_ned = [cp * tau[0] - sp * tau[1], sp * tau[0] + cp * tau[1]];
        // the first sample only starts the clock (dt = 0 carries no weight), and so does the
        // first after a gap: one sample's force must not stand for the whole gap
        let w = if dt > super::GAP_S { 0.0 } else { dt };
        next.window.push(tau_ned, w, self.block_s, self.blocks);
        next.yaw.push([tau[2], 0.0], w, self.block_s, self.blocks);
        // the hull's own force C(nu) nu + D(nu) nu, in NED (the gain-free variant's check
        // reads the same window: it does not depend on the thrust map)
        let hull = self
            .hull
            .as_ref()
            .or(self.checked_by.as_ref().and_then(|m| m.hull.as_ref()));
        if let Some(model) = hull {
            let r = if s.r_radps.is_finite() {
                s.r_radps
            } else {
                0.0
            };
            let nu = [s.u_mps, s.v_mps, r];
            if nu[0].is_finite() && nu[1].is_finite() {
                let own = model.own_force(&nu);
                let own_ned = [cp * own[0] - sp * own[1], sp * own[0] + cp * own[1]];
                next.own.push(own_ned, w, self.block_s, self.blocks);
            }
        }
        let mut est = self
            .estimate_of(&next.window, &next.actuators, &next.own, s.heading_rad)
            .unwrap_or_default();
        if let (Some(model), Some(check)) = (&self.checked_by, next.check.as_mut()) {
            // the model-based baseline on the same sample: the variant is no surer than it
            if let Some((_, act_m, tau_m)) = super::prepare(
                &model.actuators,
                &check.actuators,
                state.prev_time_s,
                s,
                measured,
            ) {
                check.actuators = act_m;
                let tau_m_ned = [cp * tau_m[0] - sp * tau_m[1], sp * tau_m[0] + cp * tau_m[1]];
                check.window.push(tau_m_ned, w, model.block_s, model.blocks);
            }
            if let Some(c) =
                model.estimate_of(&check.window, &check.actuators, &next.own, s.heading_rad)
            {
                no_surer_than(&mut est, &c);
            }
        }
        next.last = est;
        (next, est)
    }
}
