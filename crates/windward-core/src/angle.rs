//! The one set of angle helpers for the whole project.
use core::f64::consts::{PI, TAU};

/// Smallest signed angle (Fossen's `ssa`): maps any angle to [-pi, pi).
#[inline]
pub fn ssa(angle_rad: f64) -> f64 {
    (angle_rad + PI).rem_euclid(TAU) - PI
}

/// Wraps an angle to [0, 2 pi), the range of a compass direction.
#[inline]
pub fn wrap_2pi(angle_rad: f64) -> f64 {
    let a = angle_rad.rem_euclid(TAU);
    if a >= TAU {
        0.0
    } else {
        a
    }
}

/// Compass direction the force comes *from*, given the force vector in NED.
///
/// The force points towards `atan2(f_east, f_north)`; it comes from that plus pi.
#[inline]
pub fn from_direction_rad(f_north_n: f64, f_east_n: f64) -> f64 {
    wrap_2pi(f_east_n.atan2(f_north_n) + PI)
}

/// Compass degrees in [0, 360) from radians.
#[inline]
pub fn compass_deg(angle_rad: f64) -> f64 {
    let d = wrap_2pi(angle_rad).to_degrees();
    if d >= 360.0 {
        0.0
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ssa_wraps_into_half_open_interval() {
        assert!((ssa(3.0 * PI) + PI).abs() < 1e-12);
        assert!((ssa(-0.1) + 0.1).abs() < 1e-15);
        assert!((ssa(TAU + 0.2) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn force_towards_south_comes_from_north() {
        assert!(from_direction_rad(-1.0, 0.0).abs() < 1e-12);
        assert!((from_direction_rad(0.0, -1.0) - PI / 2.0).abs() < 1e-12);
    }
}
