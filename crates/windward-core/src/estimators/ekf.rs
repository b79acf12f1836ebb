//! What the two Kalman filters ([`super::kalman`], [`super::kalman_environment`]) share:
//! the measurements of a sample, the start from the first one, the time update with the
//! restart of the motion after a gap, the sequential scalar updates, the innovation-based
//! adaptation and the publishing of the estimate ([`Common`], [`Clock`]). Generic over the
//! state's size; the motion states are the first six, [N, E, psi, u, v, r]. Each filter
//! keeps its own model: its prediction, its prior, which states walk over a gap, and its
//! lumped force and covariance.
use super::{finish, time_step, Estimate, ForceEstimate, Sample, Status};
use crate::angle::ssa;
use nalgebra::{SMatrix, SVector};

/// Index of the heading among the motion states.
const PSI: usize = 2;

/// The measurements [N, E, psi, u, v, r] of a sample (NaN = not measured).
#[inline]
pub fn measurements(s: &Sample) -> [f64; 6] {
    [
        s.north_m,
        s.east_m,
        s.heading_rad,
        s.u_mps,
        s.v_mps,
        s.r_radps,
    ]
}

/// The motion states from the first sample (a missing yaw rate as 0, a missing velocity as
/// at rest: the filters hold station, and the fixes that follow tell the velocity within
/// seconds), or None when it lacks the position or the heading.
#[inline]
pub fn first_motion(s: &Sample) -> Option<[f64; 6]> {
    let z = measurements(s);
    if z[..3].iter().any(|v| !v.is_finite()) {
        return None;
    }
    let or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    Some([
        z[0],
        z[1],
        z[2],
        or_zero(z[3]),
        or_zero(z[4]),
        or_zero(z[5]),
    ])
}

/// Whether a sample's measurements let it count (else it is `skipped`): the heading, and
/// the position fix or the velocity over ground (a log of fixes alone, with no SOG and COG
/// or speed log, tells the velocity through them).
#[inline]
pub fn counts(z: &[f64; 6]) -> bool {
    let both = |a: f64, b: f64| a.is_finite() && b.is_finite();
    z[PSI].is_finite() && (both(z[0], z[1]) || both(z[3], z[4]))
}

/// The fast change detector of [`walk_gain`]: the normalised u and v innovations' mean over
/// `time_s`, against their minute's mean ([`Innovations::misfit_mean`]), beyond `z` of the
/// spread that departure has had in these innovations ([`Innovations::fast_var`], learnt
/// over [`DETECT_SPREAD_TIME_S`] while the adaptation is off). `z` 0 = off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detector {
    pub time_s: f64,
    pub z: f64,
}

/// The time over which the fast detector learns how far its mean strays in these
/// innovations, s: long beside the detector's own time and a gust's, short beside a watch.
pub const DETECT_SPREAD_TIME_S: f64 = 120.0;
/// The fast detector's spread is not taken below this share of the one white innovations of
/// unit variance would give (the filters' innovations are some 0.4 of it): a log whose
/// velocity hardly varies (quantised, or a noiseless simulator) would otherwise fire the
/// detector at every rounding.
pub const DETECT_SPREAD_FLOOR: f64 = 0.1;

/// The factor on the weather states' walk: `adapt_factor` while the exponential means of the
/// normalised u and v innovations over `adapt_time_s` lie beyond 5 of the standard
/// deviations white innovations would give them (a persistent misfit that white noise would
/// not give: the weather has changed), or while the fast [`Detector`] fires, else 1.
///
/// The fast detector sees a sudden change of the weather in 1-3 s where the slow mean takes
/// 5-10 s: the velocity innovations jump within a second of the step, but their 10 s mean
/// must pass a bound set for white innovations of unit variance, and a filter whose sensor
/// noise is smaller than it assumes (or larger) has innovations that are not. The detector
/// measures its own mean's spread in the data instead, and its departure from the minute's
/// mean, so a steady misfit of the model (which the minute's mean holds) does not fire it.
#[inline]
pub fn walk_gain(innovations: &Innovations, adapt_factor: f64, detector: Detector) -> f64 {
    let fast = detector.z > 0.0
        && (0..2).any(|j| {
            let d = innovations.fast_mean[j] - innovations.misfit_mean[j];
            d * d > detector.z * detector.z * innovations.fast_var[j]
        });
    // 5 of the means' own standard deviations at the rate their innovations come
    let slow = (0..2).any(|j| {
        let m = innovations.mean[j];
        m * m > 25.0 * innovations.mean_white_var[j]
    });
    if fast || slow {
        adapt_factor
    } else {
        1.0
    }
}

/// The walk density of one weather state in a step: its own `q`, and while the misfit lasts
/// (`gain` > 1, [`walk_gain`]) `gain` times it, or with `to_prior` at least the density that
/// lets the state wander its prior's width (`prior_std`) within `adapt_time_s`: a change of
/// the weather is then followed in seconds, as if the filter restarted on that state alone.
/// A misfit the weather states can absorb then no longer lasts the minute that
/// [`Innovations::misfit_z`] needs; [`adaptation_episodes`] keeps the evidence instead.
#[inline]
pub fn walk_density(q: f64, prior_std: f64, gain: f64, adapt_time_s: f64, to_prior: bool) -> f64 {
    if gain > 1.0 && to_prior {
        (gain * q).max(prior_std * prior_std / adapt_time_s)
    } else {
        gain * q
    }
}

/// The settings both filters' sample step has beside their models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Common {
    /// measurement noise std of [N, E, psi, u, v, r]
    pub r_std: [f64; 6],
    /// the longest step of the prediction, s (longer intervals are cut into sub-steps)
    pub max_step_s: f64,
    /// the time after the start during which the estimate is `converging`, s
    pub settle_s: f64,
    /// the smallest force whose direction the filter reports, N
    pub min_force_n: f64,
    /// time constant of the innovation mean that detects a change of the weather, s
    pub adapt_time_s: f64,
    /// the weather's walk is this many times larger while that mean is beyond 5 of its
    /// sigmas ([`walk_gain`])
    pub adapt_factor: f64,
    /// [`super::kalman::KalmanSettings::adapt_to_prior`]
    pub adapt_to_prior: bool,
    /// the fast change detector ([`walk_gain`])
    pub detector: Detector,
    /// misfit z-score beyond which the status is `model-doubt` (0 = never)
    pub model_doubt_z: f64,
    /// [`super::kalman::KalmanSettings::fix_wander_factor`]
    pub fix_wander_factor: f64,
    /// the force's 1σ a wandering fix adds per metre of its excess wander, N/m
    /// ([`super::kalman::KalmanSettings::fix_wander_sigma_per_s`] times the hull's mean
    /// linear damping in surge and sway; [`Common::wander_force_var`])
    pub fix_wander_force_n_per_m: f64,
}

/// A filter state's clock, its innovations' means and its doubt latch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    pub prev_time_s: f64,
    pub start_time_s: f64,
    pub started: bool,
    pub innovations: Innovations,
    /// the model is in doubt ([`super::doubt_latch`])
    pub doubt: bool,
}

impl Default for Clock {
    fn default() -> Self {
        Clock {
            prev_time_s: f64::NAN,
            start_time_s: f64::NAN,
            started: false,
            innovations: Innovations::default(),
            doubt: false,
        }
    }
}

impl Clock {
    /// The filter starts at this sample.
    #[inline]
    pub fn start(&mut self, time_s: f64) {
        self.started = true;
        self.start_time_s = time_s;
        self.prev_time_s = time_s;
    }
}

impl Common {
    /// The time update from the last sample to this one (after the first): the walk's gain
    /// from the innovations ([`walk_gain`], counted into [`adaptation_episodes`]), then
    /// either, after a gap ([`super::GAP_S`]), the motion restarted from the measurements
    /// ([`restart_motion`], `p0_std` the motion's prior) while `gap_walk(p, dt)` lets the
    /// weather walk over it, or `predict(x, p, h, gain)` (in place) over sub-steps h of at
    /// most `max_step_s`. Returns the step, the walk's gain and the sample's measurements.
    #[inline]
    #[allow(clippy::too_many_arguments)] // the filter's parts, borrowed apart
    pub fn time_update<const N: usize>(
        &self,
        x: &mut SVector<f64, N>,
        p: &mut SMatrix<f64, N, N>,
        clock: &mut Clock,
        s: &Sample,
        p0_std: &[f64],
        gap_walk: impl Fn(&mut SMatrix<f64, N, N>, f64),
        mut predict: impl FnMut(&mut SVector<f64, N>, &mut SMatrix<f64, N, N>, f64, f64),
    ) -> (f64, f64, [f64; 6]) {
        let dt = time_step(clock.prev_time_s, s.time_s);
        // a persistent mean in the velocity innovations says the weather has changed: let
        // its states move faster
        let gain = walk_gain(&clock.innovations, self.adapt_factor, self.detector);
        adaptation_episodes(&mut clock.innovations, gain, dt);
        let z = measurements(s);
        if dt > super::GAP_S {
            // a gap: the motion is unknown, the weather persists and walks over the gap
            restart_motion(x, p, &z, p0_std);
            gap_walk(p, dt);
            clock.innovations.restart_after_gap();
        } else if dt > 0.0 {
            let n = super::substeps(dt, self.max_step_s);
            let h = dt / n as f64;
            for _ in 0..n {
                predict(x, p, h, gain);
            }
        }
        if dt > 0.0 {
            clock.prev_time_s = s.time_s;
        }
        (dt, gain, z)
    }

    /// A weather state's walk density in a step whose walk gain is `gain`
    /// ([`walk_density`] with this filter's adaptation time and rule).
    #[inline]
    pub fn walk_density(&self, q: f64, prior_std: f64, gain: f64) -> f64 {
        walk_density(q, prior_std, gain, self.adapt_time_s, self.adapt_to_prior)
    }

    /// Whether a step with this walk gain restarts the thrust map's mean of sensitivities
    /// ([`super::ActuatorState::restart_model_mean`]): while the weather is let walk its
    /// prior's width, the estimate rests on the thrust since, and so does the map's share of
    /// sigma.
    #[inline]
    pub fn restarts_model_mean(&self, gain: f64) -> bool {
        gain > 1.0 && self.adapt_to_prior
    }

    /// The measurement update: the measurements one by one ([`measure`]), the velocities'
    /// variance widened by `held_velocity_var` (u, v, r: [`super::held_velocity_var`]);
    /// returns whether the sample is `skipped`: nothing applied, or not the heading with a
    /// fix or a velocity ([`counts`]).
    #[inline]
    pub fn measurement_update<const N: usize>(
        &self,
        x: &mut SVector<f64, N>,
        p: &mut SMatrix<f64, N, N>,
        clock: &mut Clock,
        z: &[f64; 6],
        dt: f64,
        held_velocity_var: &[f64; 3],
    ) -> bool {
        let measured = measure(
            x,
            p,
            z,
            &self.r_std,
            (held_velocity_var, self.fix_wander_factor),
            &mut clock.innovations,
            dt,
            self.adapt_time_s,
            super::MISFIT_TIME_S,
            self.detector.time_s,
        );
        measured == 0 || !counts(z)
    }

    /// With no velocity measured for [`VELOCITY_MEMORY_S`] (a log of fixes alone), the motion
    /// rests on the fixes; when they wander beyond the sensor's own noise
    /// ([`Innovations::fix_var_m2`], an ordinary receiver's metres over minutes) the filter
    /// cannot tell the wander from motion, nor so the force from the boat's own acceleration
    /// and damping, and its covariance does not know it (the wander is not white): the
    /// estimate is then `unobservable`, not `ok`.
    #[inline]
    pub fn motion_unknown(&self, innovations: &Innovations) -> bool {
        let unmeasured = innovations
            .since_record_s
            .iter()
            .all(|&t| t > VELOCITY_MEMORY_S);
        unmeasured && (0..2).any(|j| innovations.fix_var_m2[j] > self.r_std[j] * self.r_std[j])
    }

    /// The force variance, N^2 per NED axis, that a wandering fix adds to the published
    /// covariance. A fix's wander is correlated over minutes; the filter takes the part it
    /// does not widen away ([`FIX_WANDER_FACTOR`]) as white, and its covariance then claims
    /// the force better known than it is: with a receiver wandering 2 m over 60 s the
    /// truth lay within ±1σ about half the time. The term grows with the wander its
    /// innovations show beyond the sensor's variance, `e = max_j(fix_var_j - r_j^2)`, as
    /// `(k D sqrt(e))^2`: a position error `d` drifting over the wander's minutes reads as
    /// a velocity `k d` the hull's linear damping `D` (surge and sway, mean) turns into
    /// force (`k`, 1/s, [`FIX_WANDER_SIGMA_PER_S`]; scaled by the mass instead, the light
    /// and the heavy boats' coverage lay 0.25-0.91 apart, by the damping 0.40-0.80:
    /// docs/estimators.md). Zero while the fixes show no more than the sensor's noise.
    #[inline]
    pub fn wander_force_var(&self, innovations: &Innovations) -> f64 {
        let excess = (0..2)
            .map(|j| (innovations.fix_var_m2[j] - self.r_std[j] * self.r_std[j]).max(0.0))
            .fold(0.0, f64::max);
        self.fix_wander_force_n_per_m * self.fix_wander_force_n_per_m * excess
    }

    /// The sample's estimate from the filter's lumped force (NED, N) and its covariance: the
    /// direction and status ([`finish`], at the measured heading or `psi_state` where there
    /// is none), then the skip, the misfit and the doubt ([`conclude`]).
    #[inline]
    pub fn publish(
        &self,
        force_ne_n: [f64; 2],
        cov: [[f64; 2]; 2],
        s: &Sample,
        psi_state: f64,
        skipped: bool,
        clock: &mut Clock,
    ) -> Estimate {
        let heading_rad = if s.heading_rad.is_finite() {
            s.heading_rad
        } else {
            psi_state
        };
        let wander = self.wander_force_var(&clock.innovations);
        let cov = [
            [cov[0][0] + wander, cov[0][1]],
            [cov[1][0], cov[1][1] + wander],
        ];
        let mut est = finish(&ForceEstimate {
            force_ne_n,
            cov,
            heading_rad,
            converging: s.time_s - clock.start_time_s < self.settle_s,
            min_force_n: self.min_force_n,
            force_known: true,
        });
        if est.status == Status::Ok && self.motion_unknown(&clock.innovations) {
            est.status = Status::Unobservable;
        }
        conclude(
            est,
            skipped,
            &clock.innovations,
            &mut clock.doubt,
            self.model_doubt_z,
        )
    }
}

/// P symmetric against round-off (once per sample).
#[inline]
pub fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    // in place, pair by pair: (p_ij + p_ji) * 0.5, as `(P + P^T) * 0.5` computes it
    for j in 0..N {
        for i in (j + 1)..N {
            let m = (p[(i, j)] + p[(j, i)]) * 0.5;
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// One scalar measurement update of state j; returns the innovation variance S.
#[inline]
pub fn update_scalar<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    j: usize,
    innovation: f64,
    r_var: f64,
) -> f64 {
    let s = p[(j, j)] + r_var;
    let k: SVector<f64, N> = p.column(j) / s;
    *x += k * innovation;
    let pj = p.row(j).into_owned();
    // P -= k pj in place, column by column (the same products as `*p -= k * pj`, without
    // the N x N temporary)
    for (b, &pjb) in pj.iter().enumerate() {
        for (a, &ka) in k.iter().enumerate() {
            p[(a, b)] -= ka * pjb;
        }
    }
    s
}

/// After a gap the motion is unknown: the motion states restart from the sample's
/// measurements (the predicted ones where it has none), their covariance from the initial
/// one, uncorrelated with the weather states.
#[inline]
pub fn restart_motion<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    z: &[f64; 6],
    p0_std: &[f64],
) {
    for (i, zi) in z.iter().enumerate() {
        if zi.is_finite() {
            x[i] = *zi;
        }
        for j in 0..N {
            p[(i, j)] = 0.0;
            p[(j, i)] = 0.0;
        }
        p[(i, i)] = p0_std[i] * p0_std[i];
    }
}

/// What the filters keep of their u and v innovations: the exponential means of the
/// normalised ones over `adapt_time_s` (the walk's adaptation) and over `misfit_time_s`, the
/// larger second mean's z-score ([`super::Estimate::misfit`]), and the adaptation's
/// episodes ([`adaptation_episodes`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovations {
    pub mean: [f64; 2],
    /// the variance white innovations of unit variance would give `mean` at the interval of
    /// its last update, `a / (2 - a)` with `a = dt / adapt_time_s` (the bound of
    /// [`walk_gain`] follows the rate the innovations come at: a log at 1 Hz moves the mean
    /// ten times as far per innovation as one at 10 Hz)
    pub mean_white_var: [f64; 2],
    /// time since each innovation was last recorded, s ([`measure`]): a velocity measured
    /// on every tenth sample moves its means by ten samples' share, not one
    pub since_record_s: [f64; 2],
    /// the position fixes' error variance as their innovations show it, N and E, m^2
    /// (covariance matching: the mean over [`FIX_NOISE_TIME_S`] of `nu^2 - P_jj`); the fixes
    /// are weighted by it where it is larger than the sensor's own ([`measure`])
    pub fix_var_m2: [f64; 2],
    pub since_fix_s: [f64; 2],
    /// the same over the fast [`Detector`]'s time
    pub fast_mean: [f64; 2],
    /// the variance of `fast_mean`'s departure from `misfit_mean` in these innovations: an
    /// exponential mean over [`DETECT_SPREAD_TIME_S`] of its square, taken while the
    /// adaptation is off, and starting from what white innovations would give
    pub fast_var: [f64; 2],
    pub misfit_mean: [f64; 2],
    pub misfit_z: f64,
    /// time since the adaptation was last on, s (infinite before it ever was)
    pub quiet_s: f64,
    /// time since the last episode of the adaptation began, s
    pub since_episode_s: f64,
    /// the last episode began within [`RECUR_S`] of the one before, and that is less than
    /// [`RECUR_S`] ago ([`adaptation_episodes`])
    pub recurring: bool,
}

impl Innovations {
    /// The adaptation was on in the last step ([`adaptation_episodes`] keeps its quiet time
    /// at zero while it is).
    #[inline]
    pub fn adapting(&self) -> bool {
        self.quiet_s == 0.0
    }

    /// After a gap in the log: the means that see a change of the weather start again (the
    /// minute's mean and the fast detector's spread keep what they knew).
    #[inline]
    pub fn restart_after_gap(&mut self) {
        self.mean = [0.0; 2];
        self.fast_mean = [0.0; 2];
    }
}

impl Default for Innovations {
    fn default() -> Self {
        Innovations {
            mean: [0.0; 2],
            mean_white_var: [f64::INFINITY; 2],
            since_record_s: [0.0; 2],
            fix_var_m2: [0.0; 2],
            since_fix_s: [0.0; 2],
            fast_mean: [0.0; 2],
            fast_var: [f64::INFINITY; 2],
            misfit_mean: [0.0; 2],
            misfit_z: 0.0,
            quiet_s: f64::INFINITY,
            since_episode_s: f64::INFINITY,
            recurring: false,
        }
    }
}

/// Adaptation off for longer than this ends an episode of it, s: a change of the weather
/// may take the innovations' mean across its bound more than once while the filter follows.
pub const EPISODE_GAP_S: f64 = 10.0;
/// Two episodes of the adaptation begun within this time of each other are evidence against
/// the model, s (twice [`super::MISFIT_TIME_S`]).
pub const RECUR_S: f64 = 2.0 * super::MISFIT_TIME_S;

/// Keeps count of the adaptation's episodes (`gain` > 1 from [`walk_gain`]). With the walk
/// widened to the prior ([`walk_density`]) the filter follows a change of the weather
/// within an episode, so the minute's mean of the innovations ([`Innovations::misfit_z`])
/// no longer sees a wrong model whose misfit the weather states can absorb. But the weather
/// does not change again and again, and a wrong model misfits at every change of the
/// thrust: episodes that recur within [`RECUR_S`] are that evidence. In the bench (seed 0)
/// no cell with the exact model has two (a change of the weather has one); with a perturbed
/// model 67 % of the cells more than 30° off do, and 1 % of those within 10°.
#[inline]
pub fn adaptation_episodes(innovations: &mut Innovations, gain: f64, dt_s: f64) {
    let dt = dt_s.max(0.0);
    innovations.since_episode_s += dt;
    if gain > 1.0 {
        if innovations.quiet_s > EPISODE_GAP_S {
            innovations.recurring = innovations.since_episode_s < RECUR_S;
            innovations.since_episode_s = 0.0;
        }
        innovations.quiet_s = 0.0;
    } else {
        innovations.quiet_s += dt;
    }
    if innovations.since_episode_s >= RECUR_S {
        innovations.recurring = false;
    }
}

/// The filters' last act on a step's estimate: it says whether the sample was skipped and
/// carries the misfit, and the doubt latch ([`super::doubt_latch`]) moves on the misfit, or
/// on recurring episodes of the adaptation, and makes the estimate
/// [`super::Status::ModelDoubt`] while it holds.
#[inline]
pub fn conclude(
    mut est: Estimate,
    skipped: bool,
    innovations: &Innovations,
    doubt: &mut bool,
    model_doubt_z: f64,
) -> Estimate {
    est.skipped = skipped;
    est.misfit = innovations.misfit_z;
    // recurring adaptation sets and holds the latch as a misfit beyond the threshold would
    let z = if innovations.recurring {
        innovations.misfit_z.max(model_doubt_z + 1.0)
    } else {
        innovations.misfit_z
    };
    *doubt = super::doubt_latch(*doubt, z, model_doubt_z);
    super::with_doubt(est, *doubt)
}

/// One normalised u or v innovation `nu` (`k` 0 or 1) into the [`Innovations`]: its means
/// over `times_s` = [adaptation, misfit, fast detector], the misfit's z-score, and, while the
/// adaptation is off, the spread of the fast mean's departure from the minute's mean (not
/// below [`DETECT_SPREAD_FLOOR`] of what white innovations would give it).
#[inline]
pub fn record(innovations: &mut Innovations, k: usize, nu: f64, dt_s: f64, times_s: [f64; 3]) {
    let [adapt_time_s, misfit_time_s, detect_time_s] = times_s;
    let a = (dt_s / adapt_time_s).min(1.0);
    innovations.mean[k] += a * (nu - innovations.mean[k]);
    innovations.mean_white_var[k] = a / (2.0 - a);
    let b = (dt_s / misfit_time_s).min(1.0);
    innovations.misfit_mean[k] += b * (nu - innovations.misfit_mean[k]);
    let [mu, mv] = innovations.misfit_mean;
    innovations.misfit_z = mu.abs().max(mv.abs()) / (b / (2.0 - b)).sqrt();
    let c = (dt_s / detect_time_s).min(1.0);
    innovations.fast_mean[k] += c * (nu - innovations.fast_mean[k]);
    if innovations.adapting() {
        return;
    }
    // white innovations of unit variance: the exponential mean's variance
    let white = c / (2.0 - c);
    let d = innovations.fast_mean[k] - innovations.misfit_mean[k];
    let v = &mut innovations.fast_var[k];
    if v.is_finite() {
        *v += (dt_s / DETECT_SPREAD_TIME_S).min(1.0) * (d * d - *v);
        *v = v.max(DETECT_SPREAD_FLOOR * DETECT_SPREAD_FLOOR * white);
    } else {
        *v = white;
    }
}

/// A velocity last measured longer ago than this, s, is not being measured
/// ([`Common::motion_unknown`]).
pub const VELOCITY_MEMORY_S: f64 = 10.0;

/// The time over which the position fixes' error variance is matched to their innovations,
/// s ([`Innovations::fix_var_m2`]).
pub const FIX_NOISE_TIME_S: f64 = 60.0;
/// How many times what a wandering fix's innovations show beyond the sensor's own variance
/// is added to it: the filter's position follows part of a slow wander, so its innovations
/// show less than the wander. A fix whose innovations show no more than the sensor's own
/// noise keeps its weight. Chosen by `scripts/tune_fix_wander.py` (docs/tune_fix_wander.txt):
/// the error keeps falling, ever more slowly, as a wandering fix is widened towards not
/// counting at all (the velocity then carries the motion), and 30 is the smallest factor
/// within 0.1° of the grid's best.
pub const FIX_WANDER_FACTOR: f64 = 30.0;
/// The force's 1σ a wandering fix adds, per metre of its excess wander and per N/(m/s) of
/// the hull's linear damping, 1/s ([`Common::wander_force_var`]). Chosen by
/// `scripts/tune_fix_wander_sigma.py` (docs/tune_fix_wander_sigma.txt).
pub const FIX_WANDER_SIGMA_PER_S: f64 = 0.005;

/// The measurements one by one (NaN = not applied), updating the [`Innovations`]; returns
/// how many were applied.
#[inline]
#[allow(clippy::too_many_arguments)] // the filter's parts, borrowed apart
pub fn measure<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    z: &[f64; 6],
    r_std: &[f64; 6],
    (held_velocity_var, fix_wander_factor): (&[f64; 3], f64),
    innovations: &mut Innovations,
    dt_s: f64,
    adapt_time_s: f64,
    misfit_time_s: f64,
    detect_time_s: f64,
) -> usize {
    let mut measured = 0;
    for t in innovations
        .since_record_s
        .iter_mut()
        .chain(innovations.since_fix_s.iter_mut())
    {
        *t += dt_s;
    }
    for (j, zj) in z.iter().enumerate() {
        if zj.is_finite() {
            let innov = if j == PSI {
                ssa(zj - x[PSI])
            } else {
                zj - x[j]
            };
            // a velocity predicted over a helm the log held is off by what the hold hid
            let held = if (3..6).contains(&j) {
                held_velocity_var[j - 3]
            } else {
                0.0
            };
            let mut r_var = r_std[j] * r_std[j] + held;
            if j < 2 {
                // a fix that wanders more than the sensor says (an ordinary GNSS: metres over
                // minutes) is weighted by what its innovations show
                let seen = innov * innov - p[(j, j)];
                let since_s = core::mem::take(&mut innovations.since_fix_s[j]);
                let a = (since_s / FIX_NOISE_TIME_S).min(1.0);
                innovations.fix_var_m2[j] += a * (seen - innovations.fix_var_m2[j]);
                let excess = (innovations.fix_var_m2[j] - r_var).max(0.0);
                r_var += fix_wander_factor * excess;
            }
            let s_var = update_scalar(x, p, j, innov, r_var);
            // the velocity's innovations alone feed the adaptation and the doubt: in a log of
            // fixes alone a fix's innovations would, but an ordinary receiver's wander makes
            // them far from white, and the adaptation then followed the wander (2 m over 60 s:
            // 3.9 -> 11 deg; an 8 m jump's p95 5 -> 92 deg: docs/estimators.md)
            if j == 3 || j == 4 {
                let times = [adapt_time_s, misfit_time_s, detect_time_s];
                let k = j - 3;
                let since_s = core::mem::take(&mut innovations.since_record_s[k]);
                record(innovations, k, innov / s_var.sqrt(), since_s, times);
            }
            measured += 1;
        }
    }
    measured
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the episode count over `on` (one flag per `dt` step); returns `recurring` after
    /// every step.
    fn run(on: &[bool], dt: f64) -> Vec<bool> {
        let mut inn = Innovations::default();
        on.iter()
            .map(|&a| {
                adaptation_episodes(&mut inn, if a { 30.0 } else { 1.0 }, dt);
                inn.recurring
            })
            .collect()
    }

    fn flags(spans_s: &[(f64, f64)], until_s: f64, dt: f64) -> Vec<bool> {
        (0..(until_s / dt) as usize)
            .map(|k| {
                let t = k as f64 * dt;
                spans_s.iter().any(|&(a, b)| t >= a && t < b)
            })
            .collect()
    }

    #[test]
    fn one_change_of_the_weather_is_one_episode_and_does_not_recur() {
        // on for 8 s, off 5 s, on again 4 s (one episode: the gap is under EPISODE_GAP_S)
        let r = run(&flags(&[(30.0, 38.0), (43.0, 47.0)], 400.0, 0.1), 0.1);
        assert!(r.iter().all(|&x| !x));
    }

    #[test]
    fn episodes_within_two_minutes_recur_and_the_evidence_lapses_after_two_more() {
        let dt = 0.1;
        let r = run(&flags(&[(30.0, 35.0), (100.0, 104.0)], 400.0, dt), dt);
        let at = |t: f64| r[(t / dt) as usize];
        assert!(!at(99.0));
        assert!(at(100.5) && at(210.0));
        // 120 s after the second episode began the evidence lapses
        assert!(!at(221.0));
        // two episodes further apart than RECUR_S are not evidence
        let r = run(&flags(&[(30.0, 35.0), (160.0, 164.0)], 400.0, dt), dt);
        assert!(r.iter().all(|&x| !x));
    }

    #[test]
    fn the_walk_widens_to_the_prior_only_while_adapting() {
        let (q, prior, t) = (1e-6, 0.5, 10.0);
        assert_eq!(walk_density(q, prior, 1.0, t, true), q);
        assert_eq!(walk_density(q, prior, 30.0, t, false), 30.0 * q);
        // the prior's variance within adapt_time_s
        assert!((walk_density(q, prior, 30.0, t, true) * t - prior * prior).abs() < 1e-15);
    }

    #[test]
    fn recurring_adaptation_sets_the_doubt_latch() {
        let inn = Innovations {
            recurring: true,
            ..Innovations::default()
        };
        let mut doubt = false;
        let est = conclude(Estimate::default(), false, &inn, &mut doubt, 4.5);
        assert!(doubt);
        assert_eq!(est.misfit, 0.0); // the misfit reported is still the statistic's own
    }

    /// Feeds `nu(t)` (normalised u innovations; v white) at 10 Hz for `until_s` through the
    /// innovations' bookkeeping and the walk's gain as the filters do; returns the times at
    /// which the adaptation was on, and the times the fast detector alone had it on.
    fn adaptation_times(
        seed: u64,
        until_s: f64,
        detector: Detector,
        nu: impl Fn(f64, f64) -> f64,
    ) -> (Vec<f64>, Vec<f64>) {
        adaptation_times_at(0.1, seed, until_s, detector, nu)
    }

    /// [`adaptation_times`] with the innovations coming every `dt` s.
    fn adaptation_times_at(
        dt: f64,
        seed: u64,
        until_s: f64,
        detector: Detector,
        nu: impl Fn(f64, f64) -> f64,
    ) -> (Vec<f64>, Vec<f64>) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut inn = Innovations::default();
        let (mut on, mut fast_only) = (Vec::new(), Vec::new());
        let slow = Detector { z: 0.0, ..detector };
        for k in 0..(until_s / dt) as usize {
            let t = k as f64 * dt;
            let gain = walk_gain(&inn, 30.0, detector);
            if gain > 1.0 {
                on.push(t);
                if walk_gain(&inn, 30.0, slow) == 1.0 {
                    fast_only.push(t);
                }
            }
            adaptation_episodes(&mut inn, gain, dt);
            for j in 0..2 {
                let n: f64 = rng.sample(rand_distr::StandardNormal);
                let x = if j == 0 { nu(t, n) } else { 0.3 * n };
                record(&mut inn, j, x, dt, [10.0, 60.0, detector.time_s]);
            }
        }
        (on, fast_only)
    }

    const FAST: Detector = Detector {
        time_s: super::super::kalman::CHANGE_DETECT_TIME_S,
        z: super::super::kalman::CHANGE_DETECT_Z,
    };

    #[test]
    fn the_fast_detector_sees_a_step_in_seconds_where_the_slow_mean_takes_ten() {
        // innovations at 0.3 of the unit variance the filter assumes (as the filters' are in
        // the simulator), and a step of the misfit at 600 s to 0.6 of a unit
        let nu = |t: f64, n: f64| 0.3 * n + if t >= 600.0 { 0.6 } else { 0.0 };
        let mut fast_at = Vec::new();
        let mut slow_at = Vec::new();
        for seed in 0..20 {
            let (on, _) = adaptation_times(seed, 700.0, FAST, nu);
            let (slow, _) = adaptation_times(seed, 700.0, Detector { z: 0.0, ..FAST }, nu);
            assert!(
                on.iter().all(|&t| t >= 600.0),
                "seed {seed}: fired before the step"
            );
            fast_at.push(on[0] - 600.0);
            slow_at.push(slow[0] - 600.0);
        }
        let worst_fast = fast_at.iter().cloned().fold(0.0, f64::max);
        let best_slow = slow_at.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(worst_fast < 2.0, "fast detector took {worst_fast} s");
        assert!(best_slow > 6.0, "the 10 s mean alone took {best_slow} s");
    }

    /// Episodes among firing times: firings more than 10 s apart.
    fn episodes(times: &[f64]) -> usize {
        let mut last = f64::NEG_INFINITY;
        let mut n = 0;
        for &t in times {
            if t - last > 10.0 {
                n += 1;
            }
            last = t;
        }
        n
    }

    #[test]
    fn the_fast_detector_seldom_fires_on_noise_and_not_on_a_steady_misfit() {
        // 20 hours each of white innovations at their assumed variance, at 0.3 of it, and at
        // 0.3 of it round a steady misfit of 0.2 (a wrong model, which the minute's mean
        // holds): a bound of 4 spreads on a 4 s mean, the spread itself learnt over 120 s,
        // fires 13-15 times in 20 hours (each an episode of the adaptation of a second or
        // so); at most one an hour. A detector that measured its mean from zero, not from
        // the minute's mean, would fire all the time round the misfit
        for (scale, offset) in [(1.0, 0.0), (0.3, 0.0), (0.3, 0.2)] {
            let n: usize = (0..20)
                .map(|seed| {
                    episodes(&adaptation_times(seed, 3600.0, FAST, |_, n| scale * n + offset).1)
                })
                .sum();
            assert!(
                n <= 20,
                "scale {scale}, offset {offset}: {n} episodes in 20 h"
            );
        }
    }

    const SLOW: Detector = Detector { z: 0.0, ..FAST };

    #[test]
    fn white_innovations_seldom_pass_the_slow_bound_at_any_rate() {
        // 20 hours of white innovations of unit variance at 10 Hz, 2 Hz and 1 Hz: the 10 s
        // mean's bound is 5 of its own spread at the rate the innovations come, so it is
        // passed about as seldom at each. A bound set for 10 Hz alone (5 sqrt(a / (2 - a))
        // with a = 0.1 s / 10 s) is 1.5 of the spread at 1 Hz, and white innovations passed it
        // (u or v) 23 % of the time there: the weather walked its prior's width all the while
        for dt in [0.1, 0.5, 1.0] {
            let on: usize = (0..20)
                .map(|seed| {
                    adaptation_times_at(dt, seed, 3600.0, SLOW, |_, n| n)
                        .0
                        .len()
                })
                .sum();
            let share = on as f64 * dt / (20.0 * 3600.0);
            assert!(share < 1e-4, "dt {dt} s: on {share:.5} of the time");
        }
    }

    #[test]
    fn a_velocity_measured_on_every_tenth_sample_moves_the_means_at_their_own_time() {
        // u and v measured once a second in a 10 Hz log (the other samples without them): a
        // misfit of two units from 600 s passes the 10 s mean's bound (1.15 units at one
        // innovation a second) within the 9 s of a mean moved by a 1 s share per measurement,
        // not the 20 s of one moved by a 0.1 s share (its time 100 s); worst of 10 seeds 9 s
        // (18 s with the 0.1 s share)
        use rand::{RngExt, SeedableRng};
        let mut worst: f64 = 0.0;
        for seed in 0..10 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let r_std = [1.0; 6];
            let mut inn = Innovations::default();
            let mut first_on = None;
            for k in 0..7000usize {
                let t = k as f64 * 0.1;
                if first_on.is_none() && t >= 600.0 && walk_gain(&inn, 30.0, SLOW) > 1.0 {
                    first_on = Some(t - 600.0);
                }
                let mut z = [f64::NAN; 6];
                if k % 10 == 0 {
                    for j in [3, 4] {
                        let n: f64 = rng.sample(rand_distr::StandardNormal);
                        z[j] = n + if t >= 600.0 { 2.0 } else { 0.0 };
                    }
                }
                // a state known exactly: the innovation is the measurement, of unit variance
                measure_known_state(&z, &r_std, 0.0, &mut inn);
            }
            worst = worst.max(first_on.expect("the misfit never passed the bound"));
        }
        assert!(worst < 12.0, "took up to {worst} s");
    }

    #[test]
    fn the_fast_detectors_spread_has_a_floor() {
        // innovations that hardly vary (a quantised log): the spread stops at its floor, so
        // a rounding step of 0.01 does not fire the detector
        let (_, fast) = adaptation_times(0, 900.0, FAST, |t, _| {
            if (t / 7.0).floor() as i64 % 2 == 0 {
                0.0
            } else {
                0.01
            }
        });
        assert!(fast.is_empty(), "fired at {:?}", &fast[..fast.len().min(3)]);
    }

    /// One sample's measurements `z` at 10 Hz into [`measure`] with the state known exactly
    /// (zero, with no covariance): each innovation is its measurement.
    fn measure_known_state(z: &[f64; 6], r_std: &[f64; 6], wander: f64, inn: &mut Innovations) {
        let (mut x, mut p) = (SVector::<f64, 6>::zeros(), SMatrix::<f64, 6, 6>::zeros());
        measure(
            &mut x,
            &mut p,
            z,
            r_std,
            (&[0.0; 3], wander),
            inn,
            0.1,
            10.0,
            60.0,
            4.0,
        );
    }

    /// Position fixes with an error `err(k)` at 10 Hz into [`measure`], the state known
    /// exactly (its innovation is the fix's error); returns the fixes' weight, as variance,
    /// after each sample (the sensor's own 0.5 m, widened by what the innovations show).
    fn fix_weights(err: impl Fn(usize) -> f64, n: usize) -> Vec<f64> {
        let (r_std, mut inn) = ([0.5, 0.5, 0.01, 0.05, 0.05, 0.01], Innovations::default());
        (0..n)
            .map(|k| {
                let mut z = [f64::NAN; 6];
                z[0] = err(k);
                measure_known_state(&z, &r_std, FIX_WANDER_FACTOR, &mut inn);
                0.25 + FIX_WANDER_FACTOR * (inn.fix_var_m2[0] - 0.25).max(0.0)
            })
            .collect()
    }

    #[test]
    fn a_fix_that_wanders_loses_its_weight_and_one_within_its_noise_keeps_it() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // a receiver wandering 2 m over 60 s (first order), and one with 0.25 m of white
        // error (within the sensor's 0.5 m, as the simulator's default receiver)
        let a = (-0.1f64 / 60.0).exp();
        let mut wander = vec![0.0f64; 6000];
        for k in 1..wander.len() {
            let n: f64 = rng.sample(rand_distr::StandardNormal);
            wander[k] = a * wander[k - 1] + 2.0 * (1.0 - a * a).sqrt() * n;
        }
        let white: Vec<f64> = (0..6000)
            .map(|_| 0.25 * rng.sample::<f64, _>(rand_distr::StandardNormal))
            .collect();
        let wandering = fix_weights(|k| wander[k], wander.len());
        let quiet = fix_weights(|k| white[k], white.len());
        // after two minutes the wandering fix counts as if its error were metres
        let late = wandering[1200..]
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        assert!(late > 4.0, "weight {late} m^2");
        assert!(
            quiet.iter().all(|w| *w == 0.25),
            "the quiet fix lost its weight"
        );
    }

    fn common() -> Common {
        Common {
            r_std: [0.5, 0.5, 0.01, 0.03, 0.03, 0.01],
            max_step_s: 0.1,
            settle_s: 5.0,
            min_force_n: 1.0,
            adapt_time_s: 10.0,
            adapt_factor: 30.0,
            adapt_to_prior: true,
            detector: Detector {
                time_s: 2.0,
                z: 0.0,
            },
            model_doubt_z: 5.0,
            fix_wander_factor: FIX_WANDER_FACTOR,
            fix_wander_force_n_per_m: 0.0,
        }
    }

    #[test]
    fn a_log_of_fixes_alone_starts_at_rest_and_its_samples_count() {
        let fix = Sample {
            north_m: 3.0,
            east_m: -2.0,
            heading_rad: 1.0,
            ..Sample::default()
        };
        assert_eq!(first_motion(&fix), Some([3.0, -2.0, 1.0, 0.0, 0.0, 0.0]));
        assert!(counts(&measurements(&fix)));
        // the velocity alone counts as well; the heading is needed, and so is a fix or a
        // velocity, each with both of its axes
        let speed_log = Sample {
            heading_rad: 1.0,
            u_mps: 0.2,
            v_mps: 0.0,
            ..Sample::default()
        };
        assert!(counts(&measurements(&speed_log)));
        assert_eq!(first_motion(&speed_log), None);
        let no_heading = Sample {
            heading_rad: f64::NAN,
            ..fix
        };
        assert!(!counts(&measurements(&no_heading)) && first_motion(&no_heading).is_none());
        let half_fix = Sample {
            east_m: f64::NAN,
            ..fix
        };
        assert!(!counts(&measurements(&half_fix)));
    }

    #[test]
    fn fixes_that_wander_with_no_velocity_leave_the_motion_unknown() {
        let c = common();
        let mut inn = Innovations {
            since_record_s: [VELOCITY_MEMORY_S + 1.0; 2],
            ..Innovations::default()
        };
        // fixes within the sensor's noise: the motion rests on them
        inn.fix_var_m2 = [0.2, 0.1];
        assert!(!c.motion_unknown(&inn));
        // a wander beyond it, and no velocity for longer than the memory
        inn.fix_var_m2 = [0.2, 2.0];
        assert!(c.motion_unknown(&inn));
        // with a velocity measured within the memory the wander is weighed, not fatal
        inn.since_record_s = [1.0, 1.0];
        assert!(!c.motion_unknown(&inn));
    }

    #[test]
    fn a_wandering_fix_widens_the_published_force_by_its_excess_alone() {
        let c = Common {
            fix_wander_force_n_per_m: 3.0,
            ..common()
        };
        // within the sensor's variance (0.5 m: 0.25 m^2) on both axes: nothing added
        let mut inn = Innovations {
            fix_var_m2: [0.25, 0.1],
            ..Innovations::default()
        };
        assert_eq!(c.wander_force_var(&inn), 0.0);
        // the larger axis' excess, 4 m^2: (3 N/m x 2 m)^2
        inn.fix_var_m2 = [4.25, 1.0];
        assert!((c.wander_force_var(&inn) - 36.0).abs() < 1e-12);
        // switched off
        let off = Common {
            fix_wander_force_n_per_m: 0.0,
            ..c
        };
        assert_eq!(off.wander_force_var(&inn), 0.0);
    }
}
