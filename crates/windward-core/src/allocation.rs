//! Thrust allocation: from a demanded [X, Y, N] to each thruster's thrust and direction.
//!
//! Extended thrust formulation with a weighted pseudo-inverse (Fossen 2021 §11.2.2):
//! a movable thruster (steerable drive, azimuth) becomes two virtual thrusters, its force
//! components (F_x, F_y), with columns `[1, 0, -y_i]` and `[0, 1, x_i]`; a fixed thruster at
//! alpha_i one column `[cos a, sin a, x_i sin a - y_i cos a]`. The virtual forces
//! `f = W^-1 B^T (B W^-1 B^T)^+ tau` minimise `sum (f_j / T_max,j)^2`, the squared
//! utilisation; the pseudo-inverse `^+` (SVD) gives the least-squares answer for a vessel
//! that cannot make every direction (the Otter has no sway force). B is constant, so the
//! whole map is one 3-column matrix computed once.
//!
//! A steerable drive can only push within its steering limit. Where the first answer asks a
//! drive for more sideways force than its limit allows, the allocation is solved once more
//! with that drive's F_y weighted by `1 / (T_max |F_x| tan(delta_max))`: sideways force then
//! goes to the drives in proportion to the lengthwise force they make, which gives twin
//! stern drives the "toed" angles of a joystick system (equal steering angles, thrust lines
//! through the pivot) whenever the demand is feasible at all.
//!
//! Then per thruster: `T = |f|`, `alpha = atan2(f_y, f_x)`; a steerable drive beyond its
//! steering limit runs astern (alpha + pi, T < 0) when that is within the limit, otherwise
//! its angle is clamped and f projected on it. When any thruster would exceed its largest
//! thrust, all virtual forces are scaled down together, which keeps the direction of the
//! demanded force. Either event marks the allocation as saturated.
use crate::angle::ssa;
use crate::model::{directions, Model};
use crate::thruster::Mount;
use crate::MAX_THRUSTERS;
use nalgebra::{DMatrix, Matrix3, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    /// virtual forces at columns c (F_x) and c + 1 (F_y)
    Movable(usize),
    /// one column c along the fixed direction
    Fixed(usize),
}

/// The allocation's constant part, computed once per vessel.
#[derive(Debug, Clone)]
pub struct Allocator {
    n: usize,
    column: [Column; MAX_THRUSTERS],
    /// f = pinv tau, one row per virtual thruster
    pinv: [[f64; 3]; 2 * MAX_THRUSTERS],
    max_ahead_n: [f64; MAX_THRUSTERS],
    max_astern_n: [f64; MAX_THRUSTERS],
    /// columns of B and the constant W^-1 of each virtual thruster
    b_cols: [[f64; 3]; 2 * MAX_THRUSTERS],
    w_inv: [f64; 2 * MAX_THRUSTERS],
    n_cols: usize,
}

/// The result of one allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Allocation {
    pub thrust_n: [f64; MAX_THRUSTERS],
    pub alpha_rad: [f64; MAX_THRUSTERS],
    /// [X, Y, N] that these thrusts produce.
    pub achieved: [f64; 3],
    pub saturated: bool,
}

impl Allocator {
    pub fn new(model: &Model) -> Self {
        let thrusters = &model.vessel.thrusters;
        let n = thrusters.len();
        let mut column = [Column::Fixed(0); MAX_THRUSTERS];
        let mut cols: Vec<[f64; 3]> = Vec::new();
        let mut weight_inv: Vec<f64> = Vec::new();
        let mut max_ahead_n = [0.0; MAX_THRUSTERS];
        let mut max_astern_n = [0.0; MAX_THRUSTERS];
        for (i, t) in thrusters.iter().enumerate() {
            let t_max = t.max_thrust_ahead_n().max(t.max_thrust_astern_n());
            max_ahead_n[i] = t.max_thrust_ahead_n();
            max_astern_n[i] = t.max_thrust_astern_n();
            match t.mount {
                Mount::Fixed { angle_rad } => {
                    column[i] = Column::Fixed(cols.len());
                    let (s, c) = angle_rad.sin_cos();
                    cols.push([c, s, t.x_m * s - t.y_m * c]);
                    weight_inv.push(t_max * t_max);
                }
                _ => {
                    column[i] = Column::Movable(cols.len());
                    cols.push([1.0, 0.0, -t.y_m]);
                    cols.push([0.0, 1.0, t.x_m]);
                    weight_inv.push(t_max * t_max);
                    weight_inv.push(t_max * t_max);
                }
            }
        }
        let m = cols.len();
        let b = DMatrix::from_fn(3, m, |r, c| cols[c][r]);
        let w_inv = DMatrix::from_fn(m, m, |r, c| if r == c { weight_inv[r] } else { 0.0 });
        let bwb = &b * &w_inv * b.transpose();
        // scale-aware tolerance for the SVD pseudo-inverse
        let tol = 1e-10 * bwb.abs().max();
        let bwb_pinv = bwb.pseudo_inverse(tol).expect("SVD of a 3x3 matrix");
        let p = w_inv * b.transpose() * bwb_pinv;
        let mut b_cols = [[0.0; 3]; 2 * MAX_THRUSTERS];
        let mut w_arr = [0.0; 2 * MAX_THRUSTERS];
        b_cols[..m].copy_from_slice(&cols);
        w_arr[..m].copy_from_slice(&weight_inv);
        let mut pinv = [[0.0; 3]; 2 * MAX_THRUSTERS];
        for (r, row) in pinv.iter_mut().enumerate().take(m) {
            for (c, v) in row.iter_mut().enumerate() {
                *v = p[(r, c)];
            }
        }
        Allocator {
            n,
            column,
            pinv,
            max_ahead_n,
            max_astern_n,
            b_cols,
            w_inv: w_arr,
            n_cols: m,
        }
    }

    /// True when some steerable drive is asked for a direction beyond its limit, ahead and astern.
    fn beyond_steering_limit(
        &self,
        model: &Model,
        fx: &[f64; MAX_THRUSTERS],
        fy: &[f64; MAX_THRUSTERS],
    ) -> bool {
        (0..self.n).any(|i| match model.vessel.thrusters[i].mount {
            Mount::Steerable {
                max_steering_rad, ..
            } => {
                fy[i].abs() > 1e-9 * self.max_ahead_n[i]
                    && fy[i].abs() > max_steering_rad.tan() * fx[i].abs() * (1.0 + 1e-9)
            }
            _ => false,
        })
    }

    /// Second solve with each steerable drive's F_y weighted by its lengthwise force.
    /// Returns false (and leaves f alone) when the reweighted problem is singular.
    fn reweighted(
        &self,
        model: &Model,
        tau: &[f64; 3],
        fx: &mut [f64; MAX_THRUSTERS],
        fy: &mut [f64; MAX_THRUSTERS],
    ) -> bool {
        let mut w_inv = self.w_inv;
        for (i, fx_i) in fx.iter().enumerate().take(self.n) {
            if let (
                Column::Movable(c),
                Mount::Steerable {
                    max_steering_rad, ..
                },
            ) = (self.column[i], model.vessel.thrusters[i].mount)
            {
                let t_max = self.max_ahead_n[i].max(self.max_astern_n[i]);
                w_inv[c + 1] = t_max * (fx_i.abs() * max_steering_rad.tan()).max(1e-9 * t_max);
            }
        }
        let mut bwb = Matrix3::<f64>::zeros();
        for (w, col) in w_inv.iter().zip(&self.b_cols).take(self.n_cols) {
            let b = Vector3::from(*col);
            bwb += *w * b * b.transpose();
        }
        let Some(inv) = bwb.try_inverse() else {
            return false;
        };
        let lambda = inv * Vector3::from(*tau);
        let f = |j: usize| w_inv[j] * Vector3::from(self.b_cols[j]).dot(&lambda);
        for i in 0..self.n {
            match self.column[i] {
                Column::Fixed(c) => fx[i] = f(c),
                Column::Movable(c) => {
                    fx[i] = f(c);
                    fy[i] = f(c + 1);
                }
            }
        }
        true
    }

    /// Allocates `tau_demand` = [X, Y, N]; `previous_alpha_rad` keeps a direction when a
    /// movable thruster is asked for no force. Pure and allocation-free.
    pub fn allocate(
        &self,
        model: &Model,
        tau_demand: &[f64; 3],
        previous_alpha_rad: &[f64; MAX_THRUSTERS],
    ) -> Allocation {
        let thrusters = &model.vessel.thrusters;
        let mut out = Allocation::default();
        let f = |row: usize| -> f64 {
            let p = &self.pinv[row];
            p[0] * tau_demand[0] + p[1] * tau_demand[1] + p[2] * tau_demand[2]
        };
        let mut fx = [0.0; MAX_THRUSTERS];
        let mut fy = [0.0; MAX_THRUSTERS];
        for i in 0..self.n {
            match self.column[i] {
                Column::Fixed(c) => {
                    fx[i] = f(c);
                }
                Column::Movable(c) => {
                    fx[i] = f(c);
                    fy[i] = f(c + 1);
                }
            }
        }
        if self.beyond_steering_limit(model, &fx, &fy) {
            self.reweighted(model, tau_demand, &mut fx, &mut fy);
        }
        // thrust and direction per thruster from the virtual forces
        let mut utilisation: f64 = 0.0;
        for i in 0..self.n {
            let (t, _) = self.thrust_direction(i, fx[i], fy[i], previous_alpha_rad[i], model);
            let limit = if t >= 0.0 {
                self.max_ahead_n[i]
            } else {
                self.max_astern_n[i]
            };
            utilisation = utilisation.max(t.abs() / limit);
        }
        let scale = if utilisation > 1.0 {
            1.0 / utilisation
        } else {
            1.0
        };
        out.saturated = utilisation > 1.0 + 1e-9;
        for i in 0..self.n {
            let (mut t, alpha) = self.thrust_direction(
                i,
                fx[i] * scale,
                fy[i] * scale,
                previous_alpha_rad[i],
                model,
            );
            // angle clamping can only shrink T, but keep the bounds exact
            t = t.clamp(-self.max_astern_n[i], self.max_ahead_n[i]);
            if let Mount::Steerable {
                max_steering_rad, ..
            } = thrusters[i].mount
            {
                let (s, c) = alpha.sin_cos();
                let ideal = (fx[i] * scale - t * c).abs() + (fy[i] * scale - t * s).abs();
                // force lost to the steering limit, beyond a millionth of the drive's capacity
                if ssa(alpha).abs() >= max_steering_rad - 1e-12
                    && ideal > 1e-6 * self.max_ahead_n[i]
                {
                    out.saturated = true;
                }
            }
            out.thrust_n[i] = t;
            out.alpha_rad[i] = alpha;
        }
        out.achieved = model.tau_thrusters(&out.thrust_n, &directions(&out.alpha_rad));
        out
    }

    /// Thrust and body direction of thruster i giving the virtual force (f_x, f_y).
    #[inline]
    fn thrust_direction(
        &self,
        i: usize,
        fx: f64,
        fy: f64,
        previous_alpha: f64,
        model: &Model,
    ) -> (f64, f64) {
        let t = &model.vessel.thrusters[i];
        match t.mount {
            Mount::Fixed { angle_rad } => (fx, angle_rad),
            Mount::Azimuth { .. } => {
                let mag = (fx * fx + fy * fy).sqrt();
                if mag < 1e-9 * self.max_ahead_n[i] {
                    (0.0, previous_alpha)
                } else {
                    (mag, fy.atan2(fx))
                }
            }
            Mount::Steerable {
                max_steering_rad, ..
            } => {
                let mag = (fx * fx + fy * fy).sqrt();
                if mag < 1e-9 * self.max_ahead_n[i] {
                    return (0.0, previous_alpha);
                }
                let alpha = fy.atan2(fx);
                if alpha.abs() <= max_steering_rad {
                    return (mag, alpha);
                }
                let astern = ssa(alpha + core::f64::consts::PI);
                if astern.abs() <= max_steering_rad {
                    return (-mag, astern);
                }
                // neither fits: clamp the nearer one and project f on it
                let (a, sign) = if ssa(alpha).abs() < astern.abs() {
                    (alpha.clamp(-max_steering_rad, max_steering_rad), 1.0)
                } else {
                    (astern.clamp(-max_steering_rad, max_steering_rad), -1.0)
                };
                let (s, c) = a.sin_cos();
                let proj = fx * c + fy * s;
                // keep the chosen sense (ahead or astern); a wrong-sign projection means no thrust
                if proj * sign < 0.0 {
                    (0.0, a)
                } else {
                    (proj, a)
                }
            }
        }
    }
}
