//! The 3-DOF low-speed vessel model (thesis ch. 3; Fossen 2021 ch. 6-10).
//!
//! ```text
//! M nu_dot + C_RB(nu) nu + d(nu_r) = tau + tau_wind + tau_wave      (thesis eq. 3.4)
//! eta_dot = R(psi) nu                                               (eq. 3.3)
//! nu_r = nu - nu_c,  nu_c = R(psi)^T [V_c,N, V_c,E, 0]              (Fossen 2021 §10.3)
//! ```
//! * `M` (eq. 3.5): rigid-body plus added mass, with the sway-yaw coupling m x_g - Y_rdot.
//! * `C_RB` (eq. 3.6): `[[0,0,-m(x_g r+v)],[0,0,m u],[m(x_g r+v),-m u,0]]`.
//! * `d(nu_r)` (eq. 3.8 in Fossen's linear-plus-quadratic form): `D_L nu_r` with the surge
//!   element ahead or astern by the sign of u_r, plus `X_|u|u |u_r| u_r` (ahead/astern),
//!   `Y_|v|v |v_r| v_r`, `N_|r|r |r| r`.
//! * Wind (eq. 3.11-3.14, Fossen 2021 eq. 10.34 for the signs): with the relative wind
//!   (u_rw, v_rw) = nu - wind velocity in body, V_rw its speed and gamma_rw = -atan2(v_rw, u_rw),
//!   `X = -q c_x cos(gamma) A_F`, `Y = q c_y sin(gamma) A_L`, `N = q c_n sin(2 gamma) A_L L_oa`,
//!   q = rho_a V_rw^2 / 2, computed without trigonometry from u_rw, v_rw.
//!
//! The environmental force lumped by the thesis (eq. 4.1) is
//! `tau_env = tau_wind + tau_wave + (d(nu) - d(nu_r))`: the last term is the current's force.
use crate::error::CoreError;
use crate::error::Shown;
use crate::thruster::Thruster;
use crate::MAX_THRUSTERS;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

/// Linear-plus-quadratic damping, all coefficients positive (force opposes motion).
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Damping {
    /// Linear damping D_L (row-major); element [0][0] is the surge coefficient ahead.
    pub linear: [[f64; 3]; 3],
    /// Linear surge damping astern, replacing D_L[0][0] when u_r < 0.
    pub surge_linear_astern: f64,
    pub surge_quadratic_ahead: f64,
    pub surge_quadratic_astern: f64,
    pub sway_quadratic: f64,
    pub yaw_quadratic: f64,
}

/// Linear plus quadratic damping (eq. 3.8 in Fossen's form) by its named terms, positive
/// magnitudes: linear surge and sway N/(m/s), linear yaw N m/(rad/s), the cross terms
/// accordingly; quadratic surge and sway N/(m/s)^2, yaw N m/(rad/s)^2.
///
/// The vessel file's `[damping]` table is generated from this struct ([`crate::schema`]);
/// [`DampingTerms::damping`] assembles the core's [`Damping`] from it.
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DampingTerms {
    /// -X_u, surge ahead
    #[schemars(range(min = 0.0))]
    pub surge_linear_ahead: f64,
    /// -X_u, surge astern
    #[schemars(range(min = 0.0))]
    pub surge_linear_astern: f64,
    /// -Y_v
    #[schemars(range(min = 0.0))]
    pub sway_linear: f64,
    /// -N_r
    #[schemars(range(min = 0.0))]
    pub yaw_linear: f64,
    /// -Y_r, sway from the yaw rate
    #[serde(default)]
    pub sway_yaw_linear: f64,
    /// -N_v, yaw from the sway velocity
    #[serde(default)]
    pub yaw_sway_linear: f64,
    /// -X_|u|u ahead
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub surge_quadratic_ahead: f64,
    /// -X_|u|u astern
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub surge_quadratic_astern: f64,
    /// -Y_|v|v
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub sway_quadratic: f64,
    /// -N_|r|r
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub yaw_quadratic: f64,
}

impl DampingTerms {
    /// The core's damping: D_L from the linear terms, the rest as they are.
    pub fn damping(&self) -> Damping {
        Damping {
            linear: [
                [self.surge_linear_ahead, 0.0, 0.0],
                [0.0, self.sway_linear, self.sway_yaw_linear],
                [0.0, self.yaw_sway_linear, self.yaw_linear],
            ],
            surge_linear_astern: self.surge_linear_astern,
            surge_quadratic_ahead: self.surge_quadratic_ahead,
            surge_quadratic_astern: self.surge_quadratic_astern,
            sway_quadratic: self.sway_quadratic,
            yaw_quadratic: self.yaw_quadratic,
        }
    }
}

/// Rigid-body and added mass (thesis eq. 3.5) as a vessel file gives it: either the physical
/// parameters (`inertia_z_kgm2` and the added-mass terms, positive magnitudes of -X_udot,
/// -Y_vdot, -Y_rdot, -N_rdot) or a full `matrix`. `mass_kg` and `x_g_m` are needed in both
/// cases: they set C_RB (eq. 3.6).
///
/// The vessel file's `[mass]` table is generated from this struct ([`crate::schema`]);
/// [`MassTerms::mass_matrix`] assembles M from it.
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MassTerms {
    /// mass, kg
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub mass_kg: f64,
    /// centre of gravity ahead of the body origin, m
    #[serde(default)]
    pub x_g_m: f64,
    /// yaw inertia about the body origin, kg m^2
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub inertia_z_kgm2: Option<f64>,
    /// -X_udot, kg
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub added_mass_surge_kg: f64,
    /// -Y_vdot, kg
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub added_mass_sway_kg: f64,
    /// -Y_rdot, kg m
    #[serde(default)]
    pub added_mass_sway_yaw_kgm: f64,
    /// -N_rdot, kg m^2
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub added_mass_yaw_kgm2: f64,
    /// full M, rigid body plus added mass (row-major)
    #[serde(default)]
    pub matrix: Option<[[f64; 3]; 3]>,
}

impl MassTerms {
    /// M of eq. 3.5; the one form given, or the one-line reason.
    pub fn mass_matrix(&self) -> Result<[[f64; 3]; 3], String> {
        match (self.matrix, self.inertia_z_kgm2) {
            (Some(m), None) => Ok(m),
            (None, Some(iz)) => {
                let (m, xg) = (self.mass_kg, self.x_g_m);
                let c = m * xg + self.added_mass_sway_yaw_kgm;
                Ok([
                    [m + self.added_mass_surge_kg, 0.0, 0.0],
                    [0.0, m + self.added_mass_sway_kg, c],
                    [0.0, c, iz + self.added_mass_yaw_kgm2],
                ])
            }
            (None, None) => {
                Err("give either inertia_z_kgm2 (with the added-mass terms) or matrix".into())
            }
            (Some(_), Some(_)) => Err("give inertia_z_kgm2 or matrix, not both".into()),
        }
    }
}

/// Wind areas and coefficients (eq. 3.11-3.14; Blendermann 1994).
///
/// The vessel file's `[windage]` table is generated from this struct ([`crate::schema`]).
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Windage {
    /// projected area seen from ahead, m^2 (A_F)
    #[schemars(range(min = 0.0))]
    pub frontal_area_m2: f64,
    /// projected area seen from abeam, m^2 (A_L)
    #[schemars(range(min = 0.0))]
    pub lateral_area_m2: f64,
    /// surge coefficient
    #[serde(default = "Windage::default_c_x")]
    #[schemars(range(min = 0.0))]
    pub c_x: f64,
    /// sway coefficient
    #[serde(default = "Windage::default_c_y")]
    #[schemars(range(min = 0.0))]
    pub c_y: f64,
    /// yaw coefficient
    #[serde(default = "Windage::default_c_n")]
    pub c_n: f64,
}

impl Windage {
    fn default_c_x() -> f64 {
        0.55
    }
    fn default_c_y() -> f64 {
        0.90
    }
    fn default_c_n() -> f64 {
        0.10
    }
}

/// A vessel in the core's form: every number SI, the mass matrix assembled.
///
/// The vessel file's `name`, `length_m`, `[windage]` and `[[thrusters]]` are generated from
/// this struct ([`crate::schema`]); the mass and the damping come by their named terms
/// ([`MassTerms`], [`DampingTerms`], assembled here), and the file's notes are its own.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Vessel {
    /// the vessel's name
    pub name: String,
    /// length overall, L_oa, m
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub length_m: f64,
    #[schemars(skip)]
    pub mass_kg: f64,
    #[schemars(skip)]
    pub x_g_m: f64,
    /// Rigid-body plus added mass, eq. 3.5 (row-major).
    #[schemars(skip)]
    pub mass_matrix: [[f64; 3]; 3],
    #[schemars(skip)]
    pub damping: Damping,
    /// wind areas and coefficients
    pub windage: Windage,
    /// the hull's mean wave drift force in beam seas over that in head or following seas of
    /// the same waves (1: the drift does not depend on how the hull lies; a long, slender
    /// hull several times more abeam)
    #[serde(default = "Vessel::default_wave_drift_abeam_ratio")]
    #[schemars(extend("exclusiveMinimum" = 0.0), range(max = 20.0))]
    pub wave_drift_abeam_ratio: f64,
    /// the thrusters, 1 to [`crate::MAX_THRUSTERS`]
    #[schemars(length(min = 1, max = 8))]
    pub thrusters: Vec<Thruster>,
    /// where the GNSS antenna is, [x forward, y starboard] from the body origin, m: the
    /// receiver's fixes and velocity over ground are the antenna's, and the estimators
    /// refer them to the origin (a turn moves an antenna off the origin by its lever arm;
    /// [0, 0]: at the origin)
    #[serde(default)]
    pub gnss_antenna_m: [f64; 2],
    /// how the thrusters' errors go together (none: independent)
    #[serde(default)]
    pub uncertainty_correlation: Option<crate::thruster::UncertaintyCorrelation>,
}

impl Vessel {
    fn default_wave_drift_abeam_ratio() -> f64 {
        1.0
    }
}

/// Weather held constant over one integration step, in the earth frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct WeatherInput {
    /// Velocity of the air (where it blows to), NED, m/s.
    pub wind_north_mps: f64,
    pub wind_east_mps: f64,
    pub air_density_kgpm3: f64,
    /// Current velocity (where it flows to), NED, m/s.
    pub current_north_mps: f64,
    pub current_east_mps: f64,
    /// Second-order wave drift force in NED and its yaw moment about the body origin.
    pub wave_north_n: f64,
    pub wave_east_n: f64,
    /// `-2 c_wave / |F_wave|` (0 without waves): the yaw moment is this times L X Y.
    pub wave_yaw_factor_per_n: f64,
}

impl WeatherInput {
    /// Sets the wave drift force (NED) and the yaw coefficient of its moment.
    pub fn set_wave(&mut self, north_n: f64, east_n: f64, yaw_coefficient: f64) {
        self.wave_north_n = north_n;
        self.wave_east_n = east_n;
        let f = (north_n * north_n + east_n * east_n).sqrt();
        self.wave_yaw_factor_per_n = if f > 0.0 {
            -2.0 * yaw_coefficient / f
        } else {
            0.0
        };
    }
}

/// Model data ready for stepping: the vessel plus what is computed from it once.
#[derive(Debug, Clone)]
pub struct Model {
    pub vessel: Vessel,
    pub m_inv: Matrix3<f64>,
    pub n_thrusters: usize,
    /// 1 / time constant of each thruster's lag
    lag_inv_per_s: [f64; MAX_THRUSTERS],
}

/// Forces of each environmental source in the body frame, [X, Y, N].
#[derive(Debug, Clone, Copy, Default)]
pub struct EnvForces {
    pub wind: [f64; 3],
    pub wave: [f64; 3],
    pub current: [f64; 3],
}

/// Largest thrust one thruster may give, N: ten times the biggest azimuth thrusters built;
/// beyond it a description is a typo, and its squares overflow the allocation's weights.
pub const MAX_THRUST_N: f64 = 1e8;

impl Model {
    /// Largest rate of the linearised free motion, 1/s: a bound on the spectral radius of
    /// M^-1 D_L (the row-sum norm) and of each thruster's lag 1/T. An explicit integrator
    /// needs `dt_s` times this to stay below its stability limit.
    pub fn stiffness_per_s(&self) -> f64 {
        let dl = Matrix3::from_fn(|i, j| self.vessel.damping.linear[i][j]);
        let a = self.m_inv * dl;
        let rows = (0..3).map(|i| a.row(i).iter().map(|x| x.abs()).sum::<f64>());
        let lag = self.lag_inv_per_s[..self.n_thrusters].iter().copied();
        rows.chain(lag).fold(0.0, f64::max)
    }

    /// Checks the vessel's physics and precomputes M^-1.
    pub fn new(vessel: Vessel) -> Result<Self, CoreError> {
        let pos = |field: &str, v: f64| -> Result<(), CoreError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CoreError::invalid(field, v, "a positive finite number"))
            }
        };
        pos("vessel.length_m", vessel.length_m)?;
        pos("vessel.mass_kg", vessel.mass_kg)?;
        pos(
            "vessel.wave_drift_abeam_ratio",
            vessel.wave_drift_abeam_ratio,
        )?;
        let m = Matrix3::from_fn(|i, j| vessel.mass_matrix[i][j]);
        if m.iter().any(|x| !x.is_finite()) {
            return Err(CoreError::invalid(
                "vessel.mass_matrix",
                "NaN",
                "finite numbers",
            ));
        }
        if (m - m.transpose()).abs().max() > 1e-9 * m.abs().max() {
            return Err(CoreError::invalid(
                "vessel.mass_matrix",
                format!("{:?}", vessel.mass_matrix),
                "a symmetric matrix",
            ));
        }
        if m.cholesky().is_none() {
            return Err(CoreError::invalid(
                "vessel.mass_matrix",
                format!("{:?}", vessel.mass_matrix),
                "a positive definite matrix",
            ));
        }
        let n = vessel.thrusters.len();
        if n == 0 || n > MAX_THRUSTERS {
            return Err(CoreError::invalid(
                "vessel.thrusters",
                n,
                format!("1 to {MAX_THRUSTERS} thrusters"),
            ));
        }
        let d = &vessel.damping;
        let w = &vessel.windage;
        let scalars = [
            d.surge_linear_astern,
            d.surge_quadratic_ahead,
            d.surge_quadratic_astern,
            d.sway_quadratic,
            d.yaw_quadratic,
            w.frontal_area_m2,
            w.lateral_area_m2,
            w.c_x,
            w.c_y,
            w.c_n,
            vessel.x_g_m,
        ];
        if d.linear
            .iter()
            .flatten()
            .chain(&scalars)
            .any(|x| !x.is_finite())
        {
            return Err(CoreError::invalid(
                "vessel.damping / vessel.windage",
                "NaN or infinity",
                "finite numbers",
            ));
        }
        let reach = vessel.length_m;
        if vessel
            .gnss_antenna_m
            .iter()
            .any(|x| !x.is_finite() || x.abs() > reach)
        {
            return Err(CoreError::invalid(
                "vessel.gnss_antenna_m",
                format!("{:?}", vessel.gnss_antenna_m),
                format!("a place on the hull, within length_m ({reach} m) of the origin"),
            ));
        }
        for (i, t) in vessel.thrusters.iter().enumerate() {
            pos(
                &format!("vessel.thrusters[{i}].time_constant_s"),
                t.time_constant_s,
            )?;
            if t.rpm_source == crate::thruster::RpmSource::Measured && t.map.uses_throttle() {
                return Err(CoreError::invalid(
                    format!("vessel.thrusters[{i}].rpm_source"),
                    "measured",
                    "commanded (the default) for a throttle map: a measured rpm needs an rpm \
                     map (quadratic, or a table on shaft_rpm)",
                ));
            }
            if !t.uncertainty().is_valid() {
                return Err(CoreError::invalid(
                    format!("vessel.thrusters[{i}].uncertainty"),
                    format!("{:?}", t.uncertainty()),
                    "finite, non-negative 1-sigma values",
                ));
            }
            for (name, v) in [("x_m", t.x_m), ("y_m", t.y_m)] {
                if !(v.is_finite() && v.abs() <= reach) {
                    return Err(CoreError::invalid(
                        format!("vessel.thrusters[{i}].{name}"),
                        v,
                        format!(
                            "a position on the hull, within length_m = {reach} m of the origin"
                        ),
                    ));
                }
            }
            for (what, f) in [
                ("ahead", t.max_thrust_ahead_n()),
                ("astern", t.max_thrust_astern_n()),
            ] {
                if !(f.is_finite() && (0.0..=MAX_THRUST_N).contains(&f))
                    || (what == "ahead" && f <= 0.0)
                {
                    return Err(CoreError::invalid(
                        format!("vessel.thrusters[{i}].map"),
                        format!("{} N largest thrust {what}", f.shown()),
                        format!("a largest thrust {what} above 0 and at most {MAX_THRUST_N:e} N"),
                    ));
                }
            }
        }
        crate::estimators::correlation_matrix(&vessel)?;
        let m_inv = m.try_inverse().ok_or(CoreError::SingularMass)?;
        let mut lag_inv_per_s = [0.0; MAX_THRUSTERS];
        for (l, t) in lag_inv_per_s.iter_mut().zip(&vessel.thrusters) {
            *l = 1.0 / t.time_constant_s;
        }
        Ok(Model {
            vessel,
            m_inv,
            n_thrusters: n,
            lag_inv_per_s,
        })
    }

    /// Damping force d(nu_r) (eq. 3.8), body frame, positive opposing motion.
    #[inline]
    pub fn damping(&self, u_r: f64, v_r: f64, r: f64) -> [f64; 3] {
        let d = &self.vessel.damping;
        let dl = &d.linear;
        let (x_u, x_uu) = if u_r >= 0.0 {
            (dl[0][0], d.surge_quadratic_ahead)
        } else {
            (d.surge_linear_astern, d.surge_quadratic_astern)
        };
        [
            x_u * u_r + dl[0][1] * v_r + dl[0][2] * r + x_uu * u_r.abs() * u_r,
            dl[1][0] * u_r + dl[1][1] * v_r + dl[1][2] * r + d.sway_quadratic * v_r.abs() * v_r,
            dl[2][0] * u_r + dl[2][1] * v_r + dl[2][2] * r + d.yaw_quadratic * r.abs() * r,
        ]
    }

    /// Wind force (eq. 3.11-3.14) from the relative wind in the body frame.
    #[inline]
    pub fn wind_force(&self, u_rw: f64, v_rw: f64, air_density_kgpm3: f64) -> [f64; 3] {
        let w = &self.vessel.windage;
        let speed = (u_rw * u_rw + v_rw * v_rw).sqrt();
        let half_rho = 0.5 * air_density_kgpm3;
        // V^2 cos(gamma) = V u_rw, V^2 sin(gamma) = -V v_rw, V^2 sin(2 gamma) = -2 u_rw v_rw
        [
            -half_rho * w.c_x * w.frontal_area_m2 * speed * u_rw,
            -half_rho * w.c_y * w.lateral_area_m2 * speed * v_rw,
            -half_rho * w.c_n * w.lateral_area_m2 * self.vessel.length_m * 2.0 * u_rw * v_rw,
        ]
    }

    /// Second-order wave drift force in the body frame with its yaw moment: the drift `F`
    /// (NED, along the waves, its size that of head or following seas) with its body sway
    /// component scaled by the hull's `wave_drift_abeam_ratio` k, `X = F_x`, `Y = k F_y`, so
    /// that the force turns and grows towards the beam as the hull lies across the waves
    /// (the relative-angle coefficient `(cos g, k sin g)` of a drift coefficient's simplest
    /// form; Fossen 2021 sec. 10.2.3 tabulates it per hull).
    #[inline]
    pub fn wave_force(&self, cos_psi: f64, sin_psi: f64, w: &WeatherInput) -> [f64; 3] {
        let (x, y) = self.wave_drift_body(cos_psi, sin_psi, w.wave_north_n, w.wave_east_n);
        // the same sin(2 gamma) shape as the wind moment: -2 c L X Y / |F|
        [x, y, w.wave_yaw_factor_per_n * self.vessel.length_m * x * y]
    }

    /// The body-frame force `(F_x, k F_y)` of a drift `F` given in NED (its head-sea size),
    /// k the hull's `wave_drift_abeam_ratio`: how the hull feels the waves' drift (and what
    /// the estimators and identification treat as waves, a force that is not the damping's
    /// or the windage's).
    #[inline]
    pub fn wave_drift_body(&self, cos_psi: f64, sin_psi: f64, north: f64, east: f64) -> (f64, f64) {
        let (x, y) = to_body(cos_psi, sin_psi, north, east);
        (x, self.vessel.wave_drift_abeam_ratio * y)
    }

    /// Every environmental force on the vessel in the body frame, given psi and nu.
    pub fn env_forces(
        &self,
        cos_psi: f64,
        sin_psi: f64,
        nu: &[f64; 3],
        w: &WeatherInput,
    ) -> EnvForces {
        let (c, s) = (cos_psi, sin_psi);
        let (u_c, v_c) = to_body(c, s, w.current_north_mps, w.current_east_mps);
        let (u_w, v_w) = to_body(c, s, w.wind_north_mps, w.wind_east_mps);
        let d_nu = self.damping(nu[0], nu[1], nu[2]);
        let d_nur = self.damping(nu[0] - u_c, nu[1] - v_c, nu[2]);
        EnvForces {
            wind: self.wind_force(nu[0] - u_w, nu[1] - v_w, w.air_density_kgpm3),
            wave: self.wave_force(c, s, w),
            current: [d_nu[0] - d_nur[0], d_nu[1] - d_nur[1], d_nu[2] - d_nur[2]],
        }
    }

    /// C_RB(nu) nu (eq. 3.6).
    #[inline]
    pub fn coriolis(&self, nu: &[f64; 3]) -> [f64; 3] {
        let m = self.vessel.mass_kg;
        let xg = self.vessel.x_g_m;
        let (u, v, r) = (nu[0], nu[1], nu[2]);
        [
            -m * (xg * r + v) * r,
            m * u * r,
            m * (xg * r + v) * u - m * u * v,
        ]
    }

    /// Actuator force tau = sum over thrusters (generalised eq. 3.16); `dir[i]` is
    /// [cos alpha_i, sin alpha_i] (see [`directions`]), so the step pays no trigonometry.
    #[inline]
    pub fn tau_thrusters(
        &self,
        thrust_n: &[f64; MAX_THRUSTERS],
        dir: &[[f64; 2]; MAX_THRUSTERS],
    ) -> [f64; 3] {
        let mut tau = [0.0; 3];
        for (i, t) in self.vessel.thrusters.iter().enumerate() {
            let ti = t.tau_cs(thrust_n[i], dir[i]);
            tau[0] += ti[0];
            tau[1] += ti[1];
            tau[2] += ti[2];
        }
        tau
    }

    /// The hull's own force in still water, `C_RB(nu) nu + d(nu)` (eq. 3.6, 3.8), body frame:
    /// what the boat's motion itself costs, beside the actuators and the weather.
    #[inline]
    pub fn own_force(&self, nu: &[f64; 3]) -> [f64; 3] {
        let (c, d) = (self.coriolis(nu), self.damping(nu[0], nu[1], nu[2]));
        [c[0] + d[0], c[1] + d[1], c[2] + d[2]]
    }

    /// nu_dot from eq. 3.4 given the total external force (actuators plus weather) in body.
    #[inline]
    pub fn nu_dot(&self, nu: &[f64; 3], tau_total: &[f64; 3], u_c: f64, v_c: f64) -> [f64; 3] {
        let c = self.coriolis(nu);
        let d = self.damping(nu[0] - u_c, nu[1] - v_c, nu[2]);
        let rhs = Vector3::new(
            tau_total[0] - c[0] - d[0],
            tau_total[1] - c[1] - d[1],
            tau_total[2] - c[2] - d[2],
        );
        let a = self.m_inv * rhs;
        [a[0], a[1], a[2]]
    }

    /// Kinetic energy 1/2 nu^T M nu, joules.
    pub fn kinetic_energy_j(&self, nu: &[f64; 3]) -> f64 {
        let m = &self.vessel.mass_matrix;
        let mut e = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                e += nu[i] * m[i][j] * nu[j];
            }
        }
        0.5 * e
    }
}

/// An earth-frame vector in the body frame: R(psi)^T [north, east].
#[inline]
pub fn to_body(cos_psi: f64, sin_psi: f64, north: f64, east: f64) -> (f64, f64) {
    (
        cos_psi * north + sin_psi * east,
        -sin_psi * north + cos_psi * east,
    )
}

/// A body-frame vector in the earth frame: R(psi) [x, y].
#[inline]
pub fn to_earth(cos_psi: f64, sin_psi: f64, x: f64, y: f64) -> (f64, f64) {
    (cos_psi * x - sin_psi * y, sin_psi * x + cos_psi * y)
}

/// The continuous state the integrator advances: eta, nu and each thruster's thrust.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct State {
    /// [north_m, east_m, psi_rad]; psi runs on without wrapping.
    pub eta: [f64; 3],
    /// [u_mps, v_mps, r_radps]
    pub nu: [f64; 3],
    pub thrust_n: [f64; MAX_THRUSTERS],
}

/// [cos alpha, sin alpha] of each thruster direction.
#[inline]
pub fn directions(alpha_rad: &[f64; MAX_THRUSTERS]) -> [[f64; 2]; MAX_THRUSTERS] {
    let mut dir = [[1.0, 0.0]; MAX_THRUSTERS];
    for (d, a) in dir.iter_mut().zip(alpha_rad) {
        let (s, c) = a.sin_cos();
        *d = [c, s];
    }
    dir
}

/// What is held constant over one RK4 step.
#[derive(Debug, Clone, Copy)]
pub struct StepInput {
    pub thrust_cmd_n: [f64; MAX_THRUSTERS],
    /// [cos alpha, sin alpha] of each thruster's direction; set with [`StepInput::set_alpha`].
    pub alpha_dir: [[f64; 2]; MAX_THRUSTERS],
    pub weather: WeatherInput,
}

impl Default for StepInput {
    fn default() -> Self {
        StepInput {
            thrust_cmd_n: [0.0; MAX_THRUSTERS],
            alpha_dir: [[1.0, 0.0]; MAX_THRUSTERS],
            weather: WeatherInput::default(),
        }
    }
}

impl StepInput {
    /// Sets thruster i's body-frame direction alpha.
    #[inline]
    pub fn set_alpha(&mut self, i: usize, alpha_rad: f64) {
        let (s, c) = alpha_rad.sin_cos();
        self.alpha_dir[i] = [c, s];
    }
}

/// Time derivative of the state (eq. 3.3, 3.4 and the first-order thrust lag).
#[inline]
pub fn derivative(model: &Model, x: &State, input: &StepInput) -> State {
    let (s, c) = x.eta[2].sin_cos();
    derivative_sc(model, x, input, s, c)
}

/// [`derivative`] with sin and cos of the state's heading already known.
#[inline]
fn derivative_sc(model: &Model, x: &State, input: &StepInput, s: f64, c: f64) -> State {
    let w = &input.weather;
    let (u_c, v_c) = to_body(c, s, w.current_north_mps, w.current_east_mps);
    let (u_w, v_w) = to_body(c, s, w.wind_north_mps, w.wind_east_mps);
    let wind = model.wind_force(x.nu[0] - u_w, x.nu[1] - v_w, w.air_density_kgpm3);
    let wave = model.wave_force(c, s, w);
    let tau = model.tau_thrusters(&x.thrust_n, &input.alpha_dir);
    // the current enters through d(nu_r); wind and waves as external forces
    let total = [
        tau[0] + wind[0] + wave[0],
        tau[1] + wind[1] + wave[1],
        tau[2] + wind[2] + wave[2],
    ];
    let nu_dot = model.nu_dot(&x.nu, &total, u_c, v_c);
    let (u, v, r) = (x.nu[0], x.nu[1], x.nu[2]);
    let mut thrust_dot = [0.0; MAX_THRUSTERS];
    let n = model.n_thrusters;
    for (((d, cmd), t), inv) in thrust_dot[..n]
        .iter_mut()
        .zip(&input.thrust_cmd_n[..n])
        .zip(&x.thrust_n[..n])
        .zip(&model.lag_inv_per_s[..n])
    {
        *d = (cmd - t) * inv;
    }
    State {
        eta: [c * u - s * v, s * u + c * v, r],
        nu: nu_dot,
        thrust_n: thrust_dot,
    }
}

#[inline]
fn axpy(x: &State, h: f64, k: &State, n: usize) -> State {
    let mut out = *x;
    for i in 0..3 {
        out.eta[i] += h * k.eta[i];
        out.nu[i] += h * k.nu[i];
    }
    for i in 0..n {
        out.thrust_n[i] += h * k.thrust_n[i];
    }
    out
}

/// sin and cos of psi + delta from those of psi; a Taylor series for a small delta
/// (truncation below 1e-20 for |delta| < 0.02 rad), libm otherwise.
#[inline]
fn sin_cos_near(s0: f64, c0: f64, delta: f64) -> (f64, f64) {
    if delta.abs() >= 0.02 {
        let (sd, cd) = delta.sin_cos();
        return (s0 * cd + c0 * sd, c0 * cd - s0 * sd);
    }
    let d2 = delta * delta;
    let sd = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))));
    let cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)));
    (s0 * cd + c0 * sd, c0 * cd - s0 * sd)
}

/// One classical fourth-order Runge-Kutta step of length `dt_s`: pure, allocation-free.
#[inline]
pub fn rk4_step(model: &Model, x: &State, input: &StepInput, dt_s: f64) -> State {
    let n = model.n_thrusters;
    // one sin_cos per step: the stages' headings differ from psi by a small angle
    let (s0, c0) = x.eta[2].sin_cos();
    let stage = |h: f64, k: &State| {
        let xs = axpy(x, h, k, n);
        let (s, c) = sin_cos_near(s0, c0, h * k.eta[2]);
        derivative_sc(model, &xs, input, s, c)
    };
    let k1 = derivative_sc(model, x, input, s0, c0);
    let k2 = stage(0.5 * dt_s, &k1);
    let k3 = stage(0.5 * dt_s, &k2);
    let k4 = stage(dt_s, &k3);
    let mut out = *x;
    let h6 = dt_s / 6.0;
    for i in 0..3 {
        out.eta[i] += h6 * (k1.eta[i] + 2.0 * k2.eta[i] + 2.0 * k3.eta[i] + k4.eta[i]);
        out.nu[i] += h6 * (k1.nu[i] + 2.0 * k2.nu[i] + 2.0 * k3.nu[i] + k4.nu[i]);
    }
    for i in 0..n {
        out.thrust_n[i] +=
            h6 * (k1.thrust_n[i] + 2.0 * k2.thrust_n[i] + 2.0 * k3.thrust_n[i] + k4.thrust_n[i]);
    }
    out
}
