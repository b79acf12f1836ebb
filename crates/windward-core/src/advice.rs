//! Advice for a boat where windward only watches (issue 12): the heading that puts the bow
//! into the estimated weather, and the thrust the model predicts it saves.
//!
//! The thrust needed to hold a force F (NED) at heading psi is the summed |thrust| of the
//! allocation of `-R(psi)^T F` (surge and sway; no yaw moment, which the lumped force does
//! not carry). Where the drives cannot make that force without a yaw moment (a single
//! outboard with a bow thruster, held obliquely to the weather: its steering limit ties the
//! sideways force to the lengthwise one), the weather's own moment is what lets the boat hold,
//! and the thrust now is taken with the yaw moment that needs the least thrust
//! ([`Advisor::thrust_to_hold_free_moment_n`]): a lower bound, so the saving errs low.
//! The prediction keeps F as estimated: it does not turn the force with the hull
//! (the environment model's split would, but a split the data leave open would only add
//! noise to a number meant for a skipper). windward never commands actuators or an
//! autopilot: this is a suggestion.
use crate::allocation::Allocator;
use crate::estimators::{Estimate, Status};
use crate::model::{Model, Vessel};
use crate::MAX_THRUSTERS;

/// The spacing of [`Advisor::least_thrust`]'s candidate headings.
pub const LEAST_THRUST_STEP_RAD: f64 = 5.0 * core::f64::consts::PI / 180.0;

/// What the advice says at one sample (NaN when the estimate is not `ok`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Advice {
    /// bow into the weather (plus the advisor's offset), [0, 2 pi)
    pub suggested_heading_rad: f64,
    /// summed |thrust| the model predicts at the current heading and at the suggested one, N
    pub thrust_now_n: f64,
    pub thrust_suggested_n: f64,
    /// 100 (1 - suggested / now), %
    pub thrust_saving_pct: f64,
}

impl Default for Advice {
    fn default() -> Self {
        Advice {
            suggested_heading_rad: f64::NAN,
            thrust_now_n: f64::NAN,
            thrust_suggested_n: f64::NAN,
            thrust_saving_pct: f64::NAN,
        }
    }
}

/// The vessel's allocation and the heading offset (0 = bow into the weather, pi = stern).
#[derive(Debug, Clone)]
pub struct Advisor {
    model: Model,
    alloc: Allocator,
    pub offset_rad: f64,
    /// the largest yaw moment the thrusters could make together, N m (the free moment's range)
    moment_span_nm: f64,
}

/// Steps of [`Advisor::thrust_to_hold_free_moment_n`]'s golden-section search (the moment
/// to 0.618^30, about 5e-7, of the thrusters' largest).
const MOMENT_SEARCH_STEPS: usize = 30;
/// The price of a newton of the force left unheld, in newtons of summed thrust, in that
/// search: steep, so that holding the force comes first.
const SHORTFALL_PRICE: f64 = 100.0;

impl Advisor {
    pub fn new(vessel: &Vessel, offset_rad: f64) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let alloc = Allocator::new(&model);
        let moment_span_nm = vessel
            .thrusters
            .iter()
            .map(|t| t.max_thrust_ahead_n() * t.x_m.hypot(t.y_m))
            .sum();
        Ok(Advisor {
            model,
            alloc,
            offset_rad,
            moment_span_nm,
        })
    }

    /// The allocation of the force (NED, where it pushes) at psi with the yaw moment
    /// `moment_nm` (body z) beside it: (summed |thrust|, how far it falls short of the force,
    /// N).
    fn hold_with_moment(&self, force_ne: [f64; 2], heading_rad: f64, moment_nm: f64) -> (f64, f64) {
        let (s, c) = heading_rad.sin_cos();
        let fx = c * force_ne[0] + s * force_ne[1];
        let fy = -s * force_ne[0] + c * force_ne[1];
        let a = self
            .alloc
            .allocate(&self.model, &[-fx, -fy, moment_nm], &[0.0; MAX_THRUSTERS]);
        let short = ((a.achieved[0] + fx).powi(2) + (a.achieved[1] + fy).powi(2)).sqrt();
        let thrust = a.thrust_n[..self.model.n_thrusters]
            .iter()
            .map(|t| t.abs())
            .sum();
        (thrust, short)
    }

    /// The thrust of [`Self::hold_with_moment`], NaN where it falls short of the force by
    /// more than 1 %.
    pub fn thrust_to_hold_with_moment_n(
        &self,
        force_ne: [f64; 2],
        heading_rad: f64,
        moment_nm: f64,
    ) -> f64 {
        let (thrust, short) = self.hold_with_moment(force_ne, heading_rad, moment_nm);
        if short > 0.01 * force_ne[0].hypot(force_ne[1]) + 1e-9 {
            f64::NAN
        } else {
            thrust
        }
    }

    /// As [`Self::thrust_to_hold_n`], but where the force cannot be held without a yaw
    /// moment, with the moment (within ± the largest the thrusters can make together) that
    /// holds it with the least summed |thrust|: a golden-section search on the thrust plus
    /// a steep price on any shortfall of the force. The thrust a boat needs when the
    /// weather's own yaw moment is the one that suits its drives best, a lower bound on what
    /// it needs. NaN where no moment lets it hold the force. Allocation-free.
    pub fn thrust_to_hold_free_moment_n(&self, force_ne: [f64; 2], heading_rad: f64) -> f64 {
        let at_zero = self.thrust_to_hold_n(force_ne, heading_rad);
        if at_zero.is_finite() {
            return at_zero;
        }
        let cost = |m: f64| {
            let (thrust, short) = self.hold_with_moment(force_ne, heading_rad, m);
            thrust + SHORTFALL_PRICE * short
        };
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut lo, mut hi) = (-self.moment_span_nm, self.moment_span_nm);
        let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (mut ca, mut cb) = (cost(a), cost(b));
        for _ in 0..MOMENT_SEARCH_STEPS {
            if ca <= cb {
                (hi, b, cb) = (b, a, ca);
                a = hi - g * (hi - lo);
                ca = cost(a);
            } else {
                (lo, a, ca) = (a, b, cb);
                b = lo + g * (hi - lo);
                cb = cost(b);
            }
        }
        self.thrust_to_hold_with_moment_n(force_ne, heading_rad, 0.5 * (lo + hi))
    }

    /// Summed |thrust| the allocation needs to hold the force (NED, where it pushes) at psi
    /// with no yaw moment; NaN where the thrusters cannot give it (the allocation falls
    /// short by more than 1 %: a boat without a sway force held beam-on), since a thrust
    /// that does not hold the boat is no figure to compare with.
    pub fn thrust_to_hold_n(&self, force_ne: [f64; 2], heading_rad: f64) -> f64 {
        self.thrust_to_hold_with_moment_n(force_ne, heading_rad, 0.0)
    }

    /// The heading within `half_span_rad` of `center_rad` (every [`LEAST_THRUST_STEP_RAD`])
    /// at which holding the force `force_at(heading)` (NED, where it pushes) takes the least
    /// summed |thrust| ([`Self::thrust_to_hold_n`]): `(heading, its thrust, the thrust at
    /// the centre)`, or None where no candidate can be held or the centre cannot. The
    /// weather-optimal heading's search (docs/simulator.md): the environment model predicts
    /// how the lumped force turns with the hull, so the force is asked for at each heading.
    /// Allocation-free.
    pub fn least_thrust(
        &self,
        force_at: impl Fn(f64) -> [f64; 2],
        center_rad: f64,
        half_span_rad: f64,
    ) -> Option<(f64, f64, f64)> {
        let at_center = self.thrust_to_hold_n(force_at(center_rad), center_rad);
        if !at_center.is_finite() {
            return None;
        }
        let n = (half_span_rad / LEAST_THRUST_STEP_RAD).floor() as i32;
        let mut best = (center_rad, at_center);
        for k in -n..=n {
            let h = center_rad + k as f64 * LEAST_THRUST_STEP_RAD;
            let t = self.thrust_to_hold_n(force_at(h), h);
            if t < best.1 {
                best = (h, t);
            }
        }
        Some((best.0, best.1, at_center))
    }

    /// The suggested heading alone (the cheap part of [`Self::advise`]): bow into the
    /// weather plus the offset, or NaN when the estimate is not `ok` with a direction, a
    /// force and a heading.
    pub fn suggest(&self, est: &Estimate, heading_rad: f64) -> f64 {
        if est.status != Status::Ok
            || !(est.weather_from_rad.is_finite()
                && est.force_n.is_finite()
                && heading_rad.is_finite())
        {
            return f64::NAN;
        }
        (est.weather_from_rad + self.offset_rad).rem_euclid(core::f64::consts::TAU)
    }

    /// The advice for an estimate at the boat's heading; allocation-free.
    pub fn advise(&self, est: &Estimate, heading_rad: f64) -> Advice {
        let suggested = self.suggest(est, heading_rad);
        if suggested.is_nan() {
            return Advice::default();
        }
        let to = est.weather_from_rad + core::f64::consts::PI;
        let f = [est.force_n * to.cos(), est.force_n * to.sin()];
        let now = self.thrust_to_hold_free_moment_n(f, heading_rad);
        let there = self.thrust_to_hold_free_moment_n(f, suggested);
        Advice {
            suggested_heading_rad: suggested,
            thrust_now_n: now,
            thrust_suggested_n: there,
            thrust_saving_pct: if now > 0.0 {
                100.0 * (1.0 - there / now)
            } else if now == 0.0 {
                0.0
            } else {
                f64::NAN // the boat cannot hold the force at its heading: no saving to say
            },
        }
    }
}
