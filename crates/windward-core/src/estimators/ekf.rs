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
/// normalised ones over `adapt_time_s` (the walk's adaptation) and over `misfit_time_s`, and
/// the larger second mean's z-score ([`super::Estimate::misfit`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Innovations {
    pub mean: [f64; 2],
    pub misfit_mean: [f64; 2],
    pub misfit_z: f64,
}

/// The filters' last act on a step's estimate: it says whether the sample was skipped and
/// carries the misfit, and the doubt latch ([`super::doubt_latch`]) moves on the misfit and
/// makes the estimate [`super::Status::ModelDoubt`] while it holds.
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
    *doubt = super::doubt_latch(*doubt, innovations.misfit_z, model_doubt_z);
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
