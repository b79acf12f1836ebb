//! Station keeping: a nonlinear PID on position and heading with a reference filter.
//!
//! Fossen 2021 §15.3 (DP with nonlinear PID) in the form production "virtual anchor"
//! systems use:
//! ```text
//! e   = eta - eta_r                         (heading error by ssa)
//! tau = -Kp R(psi)^T e - Kd (nu - R(psi)^T eta_r_dot) - Ki R(psi)^T z,    z_dot = e
//! ```
//! Errors act in the body frame through R(psi)^T. Anti-windup: z is frozen while the
//! previous allocation saturated, and the integral force is bounded per body axis (the
//! integral is kept in NED and turned to the body frame for the bound, so the bound does not
//! depend on the heading).
//! Reference filter: a critically damped second-order filter per degree of freedom,
//! `x_r'' = w_r^2 (x_sp - x_r) - 2 w_r x_r'`, with a speed limit, so that a setpoint change
//! (a quarter turn, a move to another point) is followed smoothly.
//! Gains by pole placement on the diagonal of the model (Fossen 2021 §15.3.2):
//! `Kp = M_ii w_n^2`, `Kd = 2 zeta w_n M_ii - D_ii` (not below 0), `Ki = Kp w_n / 10`.
use crate::angle::ssa;
use crate::model::Model;

/// Controller settings of a scenario, before the gains are placed.
#[derive(Debug, Clone, Copy)]
pub struct ControllerConfig {
    /// Closed-loop natural frequencies [surge, sway, yaw], rad/s.
    pub bandwidth_radps: [f64; 3],
    pub damping_ratio: f64,
    /// Reference filter natural frequencies [north, east, heading], rad/s.
    pub reference_bandwidth_radps: [f64; 3],
    /// Reference speed limits [m/s, m/s, rad/s].
    pub reference_speed_limit: [f64; 3],
    /// Bound of the integral force per axis as a share of the axis' capacity.
    pub integral_limit_fraction: f64,
    pub rate_hz: f64,
    /// The helm's gear logic: after a shift a drive keeps its gear at least this long, s,
    /// and goes between ahead and astern through neutral
    /// ([`crate::thruster::Thruster::helm_command`]); 0 = shift at any step.
    pub gear_dwell_s: f64,
    /// The helm's mean of the wanted thrust before its gear logic, s.
    pub gear_mean_s: f64,
}

/// Placed gains and limits (immutable parameters).
#[derive(Debug, Clone, Copy)]
pub struct ControllerParams {
    pub kp: [f64; 3],
    pub kd: [f64; 3],
    pub ki: [f64; 3],
    pub ref_omega: [f64; 3],
    pub ref_speed_limit: [f64; 3],
    /// bound of |Ki z| per axis, N, N, N m
    pub integral_limit: [f64; 3],
}

/// The controller's state: the reference and the integral.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControllerState {
    pub eta_r: [f64; 3],
    pub eta_r_dot: [f64; 3],
    pub z: [f64; 3],
}

impl ControllerParams {
    /// Places the gains from the model; `capacity` is the largest [X, Y, N] per axis.
    pub fn from_model(model: &Model, cfg: &ControllerConfig, capacity: [f64; 3]) -> Self {
        let m = &model.vessel.mass_matrix;
        let d = &model.vessel.damping.linear;
        let mut p = ControllerParams {
            kp: [0.0; 3],
            kd: [0.0; 3],
            ki: [0.0; 3],
            ref_omega: cfg.reference_bandwidth_radps,
            ref_speed_limit: cfg.reference_speed_limit,
            integral_limit: [0.0; 3],
        };
        for i in 0..3 {
            let w = cfg.bandwidth_radps[i];
            p.kp[i] = m[i][i] * w * w;
            p.kd[i] = (2.0 * cfg.damping_ratio * w * m[i][i] - d[i][i]).max(0.0);
            p.ki[i] = p.kp[i] * w / 10.0;
            p.integral_limit[i] = cfg.integral_limit_fraction * capacity[i];
        }
        p
    }
}

/// Measured pose and velocity the controller acts on.
#[derive(Debug, Clone, Copy, Default)]
pub struct Measured {
    pub eta: [f64; 3],
    pub nu: [f64; 3],
}

/// One controller step of length `dt_s`: pure; returns the new state and tau demand.
pub fn step(
    p: &ControllerParams,
    s: &ControllerState,
    meas: &Measured,
    setpoint: &[f64; 3],
    saturated: bool,
    dt_s: f64,
) -> (ControllerState, [f64; 3]) {
    let mut next = *s;
    // reference filter (critically damped), heading through ssa
    for i in 0..3 {
        let err = if i == 2 {
            ssa(setpoint[2] - s.eta_r[2])
        } else {
            setpoint[i] - s.eta_r[i]
        };
        let w = p.ref_omega[i];
        let acc = w * w * err - 2.0 * w * s.eta_r_dot[i];
        let lim = p.ref_speed_limit[i];
        next.eta_r_dot[i] = (s.eta_r_dot[i] + dt_s * acc).clamp(-lim, lim);
        next.eta_r[i] = s.eta_r[i] + dt_s * next.eta_r_dot[i];
    }
    let e_n = meas.eta[0] - next.eta_r[0];
    let e_e = meas.eta[1] - next.eta_r[1];
    let e_psi = ssa(meas.eta[2] - next.eta_r[2]);
    let (sp, cp) = meas.eta[2].sin_cos();
    // R(psi)^T of the NED error and of the reference velocity
    let e_b = [cp * e_n + sp * e_e, -sp * e_n + cp * e_e, e_psi];
    let v_r = [
        cp * next.eta_r_dot[0] + sp * next.eta_r_dot[1],
        -sp * next.eta_r_dot[0] + cp * next.eta_r_dot[1],
        next.eta_r_dot[2],
    ];
    if !saturated {
        next.z[0] += dt_s * e_n;
        next.z[1] += dt_s * e_e;
        next.z[2] += dt_s * e_psi;
    }
    // bound the integral force per body axis (anti-windup), the integral kept in NED
    let mut z_b = [
        cp * next.z[0] + sp * next.z[1],
        -sp * next.z[0] + cp * next.z[1],
        next.z[2],
    ];
    let mut bound = false;
    for ((z, ki), limit) in z_b.iter_mut().zip(p.ki).zip(p.integral_limit) {
        if ki > 0.0 {
            let zmax = limit / ki;
            if z.abs() > zmax {
                *z = z.clamp(-zmax, zmax);
                bound = true;
            }
        }
    }
    if bound {
        next.z = [cp * z_b[0] - sp * z_b[1], sp * z_b[0] + cp * z_b[1], z_b[2]];
    }
    let mut tau = [0.0; 3];
    for i in 0..3 {
        tau[i] = -p.kp[i] * e_b[i] - p.kd[i] * (meas.nu[i] - v_r[i]) - p.ki[i] * z_b[i];
    }
    (next, tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A controller whose integral bound binds: unequal surge and sway gains and limits.
    fn params() -> ControllerParams {
        ControllerParams {
            kp: [400.0, 900.0, 2000.0],
            kd: [800.0, 1500.0, 3000.0],
            ki: [40.0, 90.0, 200.0],
            ref_omega: [0.1; 3],
            ref_speed_limit: [0.5, 0.5, 0.1],
            integral_limit: [150.0, 60.0, 500.0],
        }
    }

    /// Runs 600 steps holding a pose `offset_ne` off a setpoint at the origin, the boat at
    /// `heading`; returns the last body-frame demand.
    fn hold(heading: f64, offset_ne: [f64; 2]) -> [f64; 3] {
        let p = params();
        let mut s = ControllerState {
            eta_r: [0.0, 0.0, heading],
            ..ControllerState::default()
        };
        let meas = Measured {
            eta: [offset_ne[0], offset_ne[1], heading],
            nu: [0.0; 3],
        };
        let mut tau = [0.0; 3];
        for _ in 0..600 {
            let (next, t) = step(&p, &s, &meas, &[0.0, 0.0, heading], false, 0.1);
            s = next;
            tau = t;
        }
        tau
    }

    #[test]
    fn the_integral_bound_is_the_same_whatever_the_heading() {
        // the same error in the body frame (2 m ahead, 1 m to starboard) at two headings:
        // the demand, bound integral included, must be the same in the body frame
        let body = [2.0, 1.0];
        let at = |psi: f64| {
            let (s, c) = psi.sin_cos();
            hold(psi, [c * body[0] - s * body[1], s * body[0] + c * body[1]])
        };
        let (a, b) = (at(0.0), at(1.1));
        // the integral has reached its bound on both body axes
        assert!(a[0].abs() > 150.0 && a[1].abs() > 60.0, "{a:?}");
        for i in 0..3 {
            assert!(
                (a[i] - b[i]).abs() < 1e-6 * (1.0 + a[i].abs()),
                "{a:?} vs {b:?}"
            );
        }
    }
}
