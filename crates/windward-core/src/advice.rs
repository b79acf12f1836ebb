//! Advice for a boat where windward only watches (issue 12): the heading that puts the bow
//! into the estimated weather, and the thrust the model predicts it saves.
//!
//! The thrust needed to hold a force F (NED) at heading psi is the summed |thrust| of the
//! allocation of `-R(psi)^T F` (surge and sway; no yaw moment, which the lumped force does
//! not carry). The prediction keeps F as estimated: it does not turn the force with the hull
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
}

impl Advisor {
    pub fn new(vessel: &Vessel, offset_rad: f64) -> Result<Self, crate::CoreError> {
        let model = Model::new(vessel.clone())?;
        let alloc = Allocator::new(&model);
        Ok(Advisor {
            model,
            alloc,
            offset_rad,
        })
    }

    /// Summed |thrust| the allocation needs to hold the force (NED, where it pushes) at psi;
    /// NaN where the thrusters cannot give it (the allocation falls short by more than 1 %:
    /// a boat without a sway force held beam-on), since a thrust that does not hold the
    /// boat is no figure to compare with.
    pub fn thrust_to_hold_n(&self, force_ne: [f64; 2], heading_rad: f64) -> f64 {
        let (s, c) = heading_rad.sin_cos();
        let fx = c * force_ne[0] + s * force_ne[1];
        let fy = -s * force_ne[0] + c * force_ne[1];
        let a = self
            .alloc
            .allocate(&self.model, &[-fx, -fy, 0.0], &[0.0; MAX_THRUSTERS]);
        let short = ((a.achieved[0] + fx).powi(2) + (a.achieved[1] + fy).powi(2)).sqrt();
        if short > 0.01 * (fx * fx + fy * fy).sqrt() + 1e-9 {
            return f64::NAN;
        }
        a.thrust_n[..self.model.n_thrusters]
            .iter()
            .map(|t| t.abs())
            .sum()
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
        let now = self.thrust_to_hold_n(f, heading_rad);
        let there = self.thrust_to_hold_n(f, suggested);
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
