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
//!
//! Bow into the weather means the heading at which the lumped force comes from dead ahead,
//! and the force there is smaller than abeam on most hulls (windage and sway damping are
//! larger abeam). Neither follows from the lumped force alone: a hull whose sway damping is
//! far larger than its surge damping feels a current from 30 deg off the bow as a force
//! from 70 deg. So the prediction ([`Advisor::flow`]) takes the weather as one flow: a
//! current, a wind and a wave drift all from one direction, sharing the force now by a
//! prior ([`WAVE_SHARE`] to the waves, the rest to the current and the wind equally: at one
//! heading the data cannot split it). The direction is the one whose force through the
//! vessel's own damping, windage and wave drift ratio comes from where the estimate says;
//! the suggested heading puts the bow into it, and the force there follows from the same
//! model. On three boats unlike the presets, held 60 deg off the weather, it predicted 52,
//! 76 and 60 % where the turn saved 53, 66 and 68 % (docs/live.md); the force kept as
//! estimated had said 11, 41 and 0 %. Weather whose current and wind cross is one flow only
//! roughly. windward never commands actuators or an autopilot: this is a suggestion.
use crate::allocation::Allocator;
use crate::angle::ssa;
use crate::estimators::{Estimate, Status};
use crate::identification::AIR_DENSITY_KGPM3;
use crate::model::{Model, Vessel};
use crate::MAX_THRUSTERS;

/// The share of the lumped force the prediction gives the wave drift (the current and the
/// wind share the rest equally): a prior, since the data at one heading cannot split it.
/// Chosen by `scripts/tune_advice_shares.py` over the bench's kinds of weather on the
/// presets (docs/tune_advice_shares.txt): the waves, whose drift the model does not shrink
/// end-on unless the hull's ratio says so, pull the flow towards the force's own direction.
pub const WAVE_SHARE: f64 = 0.2;
/// Bisection steps of [`Advisor::flow`]'s direction (pi / 2^10, about 0.2 deg).
const FLOW_SEARCH_STEPS: usize = 10;

/// The weather taken as one flow ([`Advisor::flow`]): where it comes from, and the force it
/// makes on the boat at rest at another heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flow {
    /// compass direction the flow comes from, rad (its force then comes from dead ahead)
    pub from_rad: f64,
    /// the parts' speeds: current and wind, m/s
    speeds: [f64; 2],
    /// per part, the factor from its model force to its share of the force
    scale: [f64; 3],
}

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
    /// the prediction's share of the force for the waves ([`WAVE_SHARE`]; a tuning script
    /// sets others)
    pub wave_share: f64,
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
            wave_share: WAVE_SHARE,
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

    /// The suggested heading alone ([`Self::advise`] without its two allocations): bow into
    /// the flow plus the offset, or NaN when the estimate is not `ok` with a direction, a
    /// force and a heading.
    pub fn suggest(&self, est: &Estimate, heading_rad: f64) -> f64 {
        self.suggest_with_flow(est, heading_rad)
            .map_or(f64::NAN, |(h, _)| h)
    }

    fn suggest_with_flow(&self, est: &Estimate, heading_rad: f64) -> Option<(f64, Flow)> {
        if est.status != Status::Ok {
            return None;
        }
        let flow = self.flow(est.weather_from_rad, est.force_n, heading_rad)?;
        Some((
            (flow.from_rad + self.offset_rad).rem_euclid(core::f64::consts::TAU),
            flow,
        ))
    }

    /// The parts' forces (body frame, where they push) on the boat at rest with the flow
    /// from `relative_rad` off the bow: a current of `speeds[0]` m/s through the damping of
    /// the hull's velocity relative to the water, a wind of `speeds[1]` m/s through the
    /// windage, and a unit wave drift along them through the hull's abeam ratio.
    fn part_forces(&self, relative_rad: f64, speeds: [f64; 2]) -> [[f64; 2]; 3] {
        let (s, c) = relative_rad.sin_cos();
        let d = self.model.damping(speeds[0] * c, speeds[0] * s, 0.0);
        let w = self
            .model
            .wind_force(speeds[1] * c, speeds[1] * s, AIR_DENSITY_KGPM3);
        let k = self.model.vessel.wave_drift_abeam_ratio;
        [[-d[0], -d[1]], [w[0], w[1]], [-c, -k * s]]
    }

    /// The lumped force's model as one flow from `relative_rad`: each part at its share
    /// (`scale`), body frame, where it pushes.
    fn flow_force(&self, relative_rad: f64, speeds: [f64; 2], scale: [f64; 3]) -> [f64; 2] {
        sum_parts(&self.part_forces(relative_rad, speeds), scale)
    }

    /// The weather of the lumped force `force_n` from `weather_from_rad` on the boat at
    /// `heading_rad`, taken as one flow (module docs): the current's and the wind's speeds
    /// that would each make their share of it abeam, and the direction whose force, each
    /// part at its share, comes from where the estimate says, found by bisection (a
    /// dissipative hull's force comes from within 90 deg of the flow). None without a finite
    /// force or where no part makes a force. Allocation-free.
    pub fn flow(&self, weather_from_rad: f64, force_n: f64, heading_rad: f64) -> Option<Flow> {
        let usable = force_n.is_finite()
            && force_n > 0.0
            && weather_from_rad.is_finite()
            && heading_rad.is_finite();
        if !usable {
            return None;
        }
        let ws = self.wave_share.clamp(0.0, 1.0);
        let shares = [
            0.5 * (1.0 - ws) * force_n,
            0.5 * (1.0 - ws) * force_n,
            ws * force_n,
        ];
        let d = &self.model.vessel.damping;
        let (dv, dvv) = (d.linear[1][1], d.sway_quadratic);
        let current = if dvv > 0.0 {
            (-dv + (dv * dv + 4.0 * dvv * shares[0]).sqrt()) / (2.0 * dvv)
        } else if dv > 0.0 {
            shares[0] / dv
        } else {
            0.0
        };
        let w = &self.model.vessel.windage;
        let q = 0.5 * AIR_DENSITY_KGPM3 * w.c_y * w.lateral_area_m2;
        let wind = if q > 0.0 { (shares[1] / q).sqrt() } else { 0.0 };
        let speeds = [current, wind];
        // each part scaled to its share at the relative direction tried
        let at = |rel: f64| -> ([f64; 2], [f64; 3]) {
            let p = self.part_forces(rel, speeds);
            let mut scale = [0.0; 3];
            for ((k, part), share) in scale.iter_mut().zip(&p).zip(shares) {
                let m = part[0].hypot(part[1]);
                *k = if m > 0.0 { share / m } else { 0.0 };
            }
            (sum_parts(&p, scale), scale)
        };
        // the relative direction a force comes from, unwrapped about the flow's
        let from_of = |rel: f64, f: [f64; 2]| rel + ssa((-f[1]).atan2(-f[0]) - rel);
        let target = ssa(weather_from_rad - heading_rad);
        let (mut lo, mut hi) = (
            target - 0.5 * core::f64::consts::PI,
            target + 0.5 * core::f64::consts::PI,
        );
        for _ in 0..FLOW_SEARCH_STEPS {
            let mid = 0.5 * (lo + hi);
            let (f, _) = at(mid);
            if f[0] == 0.0 && f[1] == 0.0 {
                return None;
            }
            if from_of(mid, f) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let rel = 0.5 * (lo + hi);
        let (f, mut scale) = at(rel);
        let m = f[0].hypot(f[1]);
        if m.is_nan() || m <= 0.0 {
            return None;
        }
        for k in &mut scale {
            *k *= force_n / m; // the flow's force is the lumped force at this heading
        }
        Some(Flow {
            from_rad: (heading_rad + rel).rem_euclid(core::f64::consts::TAU),
            speeds,
            scale,
        })
    }

    /// The force (NED, where it pushes, N) the flow makes on the boat at rest at
    /// `heading_rad`. Allocation-free.
    pub fn flow_force_ne(&self, flow: &Flow, heading_rad: f64) -> [f64; 2] {
        let rel = flow.from_rad - heading_rad;
        let [x, y] = self.flow_force(rel, flow.speeds, flow.scale);
        let (s, c) = heading_rad.sin_cos();
        [c * x - s * y, s * x + c * y]
    }

    /// The advice for an estimate at the boat's heading: the bow into the flow (module docs,
    /// plus the offset), and the thrust now (the force as estimated) and there (the flow's
    /// force at that heading); allocation-free.
    pub fn advise(&self, est: &Estimate, heading_rad: f64) -> Advice {
        let Some((suggested, flow)) = self.suggest_with_flow(est, heading_rad) else {
            return Advice::default();
        };
        let to = est.weather_from_rad + core::f64::consts::PI;
        let f = [est.force_n * to.cos(), est.force_n * to.sin()];
        let now = self.thrust_to_hold_free_moment_n(f, heading_rad);
        let there =
            self.thrust_to_hold_free_moment_n(self.flow_force_ne(&flow, suggested), suggested);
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

/// The parts' forces, each times its factor, summed (body frame).
#[inline]
fn sum_parts(parts: &[[f64; 2]; 3], scale: [f64; 3]) -> [f64; 2] {
    let mut f = [0.0; 2];
    for (part, k) in parts.iter().zip(scale) {
        f[0] += k * part[0];
        f[1] += k * part[1];
    }
    f
}
