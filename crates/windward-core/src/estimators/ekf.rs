//! What the two Kalman filters ([`super::kalman`], [`super::kalman_environment`]) share:
//! the measurements of a sample, the start from the first one, the restart of the motion
//! after a gap, the sequential scalar updates and the innovation-based adaptation. Generic
//! over the state's size; the motion states are the first six, [N, E, psi, u, v, r].
use super::{Estimate, Sample};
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

/// The motion states from the first sample (a missing yaw rate as 0), or None when it lacks
/// the position, the heading or the velocity.
#[inline]
pub fn first_motion(s: &Sample) -> Option<[f64; 6]> {
    let z = measurements(s);
    if z[..5].iter().any(|v| !v.is_finite()) {
        return None;
    }
    let r = if z[5].is_finite() { z[5] } else { 0.0 };
    Some([z[0], z[1], z[2], z[3], z[4], r])
}

/// The factor on the weather states' walk: `adapt_factor` while the exponential means of the
/// normalised u and v innovations lie beyond 5 of their standard deviations (a persistent
/// misfit that white noise would not give: the weather has changed), else 1.
#[inline]
pub fn walk_gain(
    innovation_mean: &[f64; 2],
    max_step_s: f64,
    adapt_time_s: f64,
    adapt_factor: f64,
) -> f64 {
    let a = (max_step_s / adapt_time_s).min(1.0);
    let threshold = 5.0 * (a / (2.0 - a)).sqrt();
    if innovation_mean.iter().any(|m| m.abs() > threshold) {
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
    *p -= k * pj;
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

impl Default for Innovations {
    fn default() -> Self {
        Innovations {
            mean: [0.0; 2],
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

/// The measurements one by one (NaN = not applied), updating the [`Innovations`]; returns
/// how many were applied.
#[inline]
#[allow(clippy::too_many_arguments)] // the filter's parts, borrowed apart
pub fn measure<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    z: &[f64; 6],
    r_std: &[f64; 6],
    innovations: &mut Innovations,
    dt_s: f64,
    adapt_time_s: f64,
    misfit_time_s: f64,
) -> usize {
    let mut measured = 0;
    for (j, zj) in z.iter().enumerate() {
        if zj.is_finite() {
            let innov = if j == PSI {
                ssa(zj - x[PSI])
            } else {
                zj - x[j]
            };
            let s_var = update_scalar(x, p, j, innov, r_std[j] * r_std[j]);
            if j == 3 || j == 4 {
                let a = (dt_s / adapt_time_s).min(1.0);
                let m = &mut innovations.mean[j - 3];
                *m += a * (innov / s_var.sqrt() - *m);
                let b = (dt_s / misfit_time_s).min(1.0);
                let m = &mut innovations.misfit_mean[j - 3];
                *m += b * (innov / s_var.sqrt() - *m);
                let [mu, mv] = innovations.misfit_mean;
                innovations.misfit_z = mu.abs().max(mv.abs()) / (b / (2.0 - b)).sqrt();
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
}
