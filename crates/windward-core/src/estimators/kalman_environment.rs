//! `kalman` with an environment model whose states hold still when the boat turns.
//!
//! The NED bias of [`super::kalman`] assumes the lumped weather force is constant in NED. It
//! is not: hull damping and windage are stronger abeam than end-on, so the same current and
//! wind push in another direction once the hull lies differently (thesis eq. 3.4, 3.11-3.14).
//! Here the filter's weather states are what does hold still, and the force follows from them
//! through the vessel's own model, as in the simulator:
//!
//! State `x = [N, E, psi, u, v, r, V_c,N, V_c,E, a_N, a_E, b_N, b_E, b_psi]` (13):
//! ```text
//! eta_dot = R(psi) nu
//! M nu_dot = tau + tau_wind(a, psi, nu) + [K R(psi)^T b_NE ; b_psi] - C_RB(nu) nu - d(nu - nu_c)
//! nu_c = R(psi)^T V_c                                    (the current through the damping)
//! (V_c, a, b)_dot = w                                    (random walks)
//! ```
//! * `V_c` is the current's velocity over ground (where it flows to), m/s, NED.
//! * `a` is the wind's dynamic pressure as a vector along the direction the air moves,
//!   `a = 1/2 rho |V_w| V_w`, Pa, NED. Through eq. 3.11-3.14 the wind force of a boat at rest
//!   is then linear in it, `X = c_x A_F a_x`, `Y = c_y A_L a_y` (body components), where a
//!   wind velocity state gives a force quadratic in the state with no gradient at zero. The
//!   filter computes the relative wind with the boat's own velocity, exactly as the model.
//! * `b_NE` is the wave drift and what the model lacks, a force in NED along the waves (its
//!   size that of head or following seas) that acts on the hull as the simulator's drift
//!   does, through the hull's relative-angle coefficient `K = diag(1, k)`, k the vessel's
//!   `wave_drift_abeam_ratio` ([`Model::wave_force`]; k = 1, the default, a plain NED
//!   force); `b_psi` a yaw moment. Its direction is the waves' once they dominate it.
//!
//! The lumped force reported is the one on the boat at rest at its heading,
//! `R(psi) [tau_wind(nu = 0) - d(-nu_c) + K R(psi)^T b_NE]` (station keeping's mean velocity
//! is zero; the simulator's truth is the same force at the true velocity, averaged), with its
//! covariance `G P G^T`, G its gradient in (V_c, a, b_NE).
//!
//! **Observability.** At one heading the filter sees only the lumped force: any split of it
//! between current, wind and residual that sums to the same force fits the data equally well.
//! The split is then the priors' (in force terms the wider prior takes the larger share),
//! the lumped force is observable with an honest sigma, and the split's sigma stays wide.
//! When the heading changes the three turn differently (the residual not at all, or by k, the
//! current's force by the damping's ratio abeam to ahead, the wind's by the windage's), so
//! the split sharpens with every turn (docs/estimators.md).
//!
//! **Linearisation.** The forces are nonlinear in the weather states (the current's
//! quadratic damping has no slope at zero current). The covariance is propagated with a
//! Jacobian whose current and wind columns are central differences over plus and minus one
//! standard deviation of the state along each body axis (statistical linearisation, as a
//! sigma-point filter would see the force; in the body frame, so that it turns with the
//! scene), the motion columns by small central differences.
//!
//! The noise rule, measurement updates, innovation-based adaptation and gap handling are
//! those of [`super::kalman`]; the default priors and walks ([`EnvironmentSettings`]) were
//! chosen by `scripts/tune_kalman_environment.py` on its own seeds.
use super::kalman::KalmanSettings;
use super::scaled;
use super::{ekf, held_velocity_var, plus, ActuatorModel, ActuatorState, Drive, Estimate};
use super::{Method, Sample};
use crate::model::{to_body, to_earth, Model, Vessel};
use crate::MAX_THRUSTERS;
use nalgebra::{SMatrix, SVector};

/// Number of states of the filter without thrust scales.
pub const NX: usize = 13;
/// Number of states with a thrust scale per thruster ([`EnvironmentSettings::thrust_scales`]).
pub const NX_SCALED: usize = NX + MAX_THRUSTERS;
type Vx<const N: usize> = SVector<f64, N>;
type Mx<const N: usize> = SMatrix<f64, N, N>;

const PSI: usize = 2;
const U: usize = 3;
const CN: usize = 6;
const AN: usize = 8;
const BN: usize = 10;
const BPSI: usize = 12;
/// The first thrust-scale state.
const SCALE: usize = 13;

/// Air density the filter assumes, kg/m^3 (ISA sea level).
pub const AIR_DENSITY_KGPM3: f64 = 1.225;

/// Priors and walks of the weather states (the rest of the noise rule: [`KalmanSettings`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSettings {
    /// 1-sigma prior of each current component, m/s
    pub current_prior_mps: f64,
    /// 1-sigma prior of the wind, as a wind speed whose dynamic pressure is the sigma, m/s
    pub wind_prior_mps: f64,
    /// 1-sigma prior of each residual force component, share of the summed largest thrust
    pub residual_prior_share: f64,
    /// how far each current component may wander, m/s per sqrt(walk time)
    pub current_walk_mps: f64,
    /// how far each wind-pressure component may wander, Pa per sqrt(walk time)
    pub wind_walk_pa: f64,
    /// the residual force's walk, share of [`KalmanSettings`]' bias walk
    pub residual_walk_share: f64,
    /// the time the walks are given over, s
    pub walk_time_s: f64,
    /// prior of the current and the wind equal in force in every direction at the first
    /// heading (per source, sigma along each body axis inversely as the axis' force per unit
    /// of the state, their geometric mean the prior above) rather than equal in velocity
    pub force_isotropic_prior: bool,
    /// use the sample's measured wind (an anemometer's true wind): the wind-pressure states
    /// are then measured through it, and only the current and the residual are estimated
    pub wind_sensor: bool,
    /// the anemometer's 1-sigma error, m/s, and its share of the speed (mast height, the
    /// hull's own flow, gusts the windage does not see at once)
    pub wind_sensor_std_mps: f64,
    pub wind_sensor_std_share: f64,
    /// add a thrust scale per thruster to the states (`kalman` with thrust scales): the
    /// thrust each drive gives is (1 + s_i) times the model's, s_i a slow random walk from
    /// the thruster's gain uncertainty, learnt where the heading changes ([`ThrustScales`])
    pub thrust_scales: bool,
    /// how far each thrust scale may wander, share per sqrt(`walk_time_s`)
    pub thrust_scale_walk: f64,
    /// factor on the filter's own sigma of the lumped force (the statistical linearisation
    /// over +-1 sigma of an unobserved split overstates it), calibrated to 68 % coverage
    pub sigma_scale: f64,
}

impl Default for EnvironmentSettings {
    fn default() -> Self {
        EnvironmentSettings {
            current_prior_mps: 0.5,
            wind_prior_mps: 10.0,
            residual_prior_share: 0.02,
            current_walk_mps: 0.01,
            wind_walk_pa: 1.0,
            residual_walk_share: 1.0,
            walk_time_s: 60.0,
            sigma_scale: 0.52,
            force_isotropic_prior: false,
            thrust_scales: false,
            thrust_scale_walk: 0.005,
            wind_sensor: false,
            wind_sensor_std_mps: 0.5,
            wind_sensor_std_share: 0.15,
        }
    }
}

/// Parameters of the filter, with N states: [`NX`] (`EnvironmentKalman`) or [`NX_SCALED`]
/// (`ThrustScaleKalman`, a thrust scale per thruster after the weather states).
#[derive(Debug, Clone)]
pub struct EnvironmentFilter<const N: usize> {
    pub model: Model,
    pub actuators: ActuatorModel,
    /// continuous process noise densities per state (the first three unused): u, v, r, V_cN,
    /// V_cE, a_N, a_E, b_N, b_E, b_psi, then the thrust scales
    pub q: [f64; NX_SCALED],
    pub p0_std: [f64; NX_SCALED],
    /// number of thrust-scale states in use (0, or the thruster count)
    pub n_scales: usize,
    /// smallest step of the weather columns' central differences [current m/s, wind Pa]
    pub min_spread: [f64; 2],
    /// the sensors' noise, the steps, the adaptation and the doubt, as the other filter's
    pub common: ekf::Common,
    /// [`EnvironmentSettings::sigma_scale`]
    pub sigma_scale: f64,
    /// per source (current, wind) the prior's factor along body x and y
    pub prior_axes: [[f64; 2]; 2],
    /// [`EnvironmentSettings::wind_sensor`] and its error
    pub wind_sensor: Option<(f64, f64)>,
}

/// The filter without thrust scales (`kalman`'s default).
pub type EnvironmentKalman = EnvironmentFilter<NX>;
/// The filter with a thrust scale per thruster.
pub type ThrustScaleKalman = EnvironmentFilter<NX_SCALED>;
/// The state of [`EnvironmentKalman`].
pub type EnvironmentKalmanState = EnvironmentFilterState<NX>;
/// The state of [`ThrustScaleKalman`].
pub type ThrustScaleKalmanState = EnvironmentFilterState<NX_SCALED>;

/// Filter state: mean, covariance, thruster lag, last actuator force (in all and per
/// thruster, body frame), clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvironmentFilterState<const N: usize> {
    pub x: Vx<N>,
    pub p: Mx<N>,
    pub actuators: ActuatorState,
    pub drive: Drive,
    pub clock: ekf::Clock,
}

impl<const N: usize> EnvironmentFilter<N> {
    pub fn new(vessel: &Vessel) -> Result<Self, crate::CoreError> {
        Self::with_settings(vessel, &KalmanSettings::default())
    }

    pub fn with_settings(vessel: &Vessel, st: &KalmanSettings) -> Result<Self, crate::CoreError> {
        let env = st.environment;
        let model = Model::new(vessel.clone())?;
        let m = &vessel.mass_matrix;
        let arm = 0.25 * vessel.length_m;
        let (a, tc) = (st.accel_noise_mps2, st.accel_correlation_s);
        let (ab, tb) = (st.bias_walk_mps2, st.bias_walk_time_s);
        let total: f64 = vessel
            .thrusters
            .iter()
            .map(|t| t.max_thrust_ahead_n())
            .sum();
        let f0 = 0.1 * total;
        let walk_n = ab * 0.5 * (m[0][0] + m[1][1]);
        let tw = env.walk_time_s;
        let residual_walk = (env.residual_walk_share * walk_n).powi(2) / tb;
        let wind_prior_pa = 0.5 * AIR_DENSITY_KGPM3 * env.wind_prior_mps.powi(2);
        let b0 = env.residual_prior_share * total;
        let n_scales = if N > NX { vessel.thrusters.len() } else { 0 };
        if N > NX && !env.thrust_scales {
            return Err(crate::CoreError::invalid(
                "kalman.environment.thrust_scales",
                "false",
                "true for the filter with thrust-scale states",
            ));
        }
        if N < NX + n_scales || (N == NX && env.thrust_scales) {
            return Err(crate::CoreError::invalid(
                "kalman.environment.thrust_scales",
                if env.thrust_scales { "true" } else { "false" },
                "false for the filter without thrust-scale states",
            ));
        }
        if !(env.thrust_scale_walk.is_finite() && env.thrust_scale_walk >= 0.0) {
            return Err(crate::CoreError::invalid(
                "kalman.environment.thrust_scale_walk",
                env.thrust_scale_walk,
                "a finite share >= 0",
            ));
        }
        let mut q = [0.0; NX_SCALED];
        q[3..NX].copy_from_slice(&[
            a * a * tc,
            a * a * tc,
            (a / arm) * (a / arm) * tc,
            env.current_walk_mps.powi(2) / tw,
            env.current_walk_mps.powi(2) / tw,
            env.wind_walk_pa.powi(2) / tw,
            env.wind_walk_pa.powi(2) / tw,
            residual_walk,
            residual_walk,
            (ab * m[2][2] / arm).powi(2) / tb,
        ]);
        let mut p0_std = [0.0; NX_SCALED];
        p0_std[..NX].copy_from_slice(&[
            1.0,
            1.0,
            2f64.to_radians(),
            0.2,
            0.2,
            1f64.to_radians(),
            env.current_prior_mps,
            env.current_prior_mps,
            wind_prior_pa,
            wind_prior_pa,
            b0,
            b0,
            f0 * arm,
        ]);
        for (k, t) in vessel.thrusters.iter().enumerate().take(n_scales) {
            q[SCALE + k] = env.thrust_scale_walk.powi(2) / tw;
            p0_std[SCALE + k] = t.uncertainty().gain_rel;
        }
        Ok(EnvironmentFilter {
            actuators: ActuatorModel::new(vessel, false),
            q,
            p0_std,
            n_scales,
            min_spread: [0.01, 0.05],
            common: st.common(vessel)?,
            sigma_scale: env.sigma_scale,
            wind_sensor: env
                .wind_sensor
                .then_some((env.wind_sensor_std_mps, env.wind_sensor_std_share)),
            prior_axes: if env.force_isotropic_prior {
                // force per unit of state along each body axis: the damping's secant over the
                // prior, the windage's coefficient times area
                let c0 = env.current_prior_mps;
                let gx =
                    (model.damping(c0, 0.0, 0.0)[0] - model.damping(-c0, 0.0, 0.0)[0]) / (2.0 * c0);
                let gy =
                    (model.damping(0.0, c0, 0.0)[1] - model.damping(0.0, -c0, 0.0)[1]) / (2.0 * c0);
                let w = &vessel.windage;
                let (wx, wy) = (w.c_x * w.frontal_area_m2, w.c_y * w.lateral_area_m2);
                let axes = |x: f64, y: f64| {
                    if x > 0.0 && y > 0.0 {
                        [(y / x).sqrt(), (x / y).sqrt()]
                    } else {
                        [1.0, 1.0]
                    }
                };
                [axes(gx, gy), axes(wx, wy)]
            } else {
                [[1.0, 1.0], [1.0, 1.0]]
            },
            model,
        })
    }

    /// Wind force in the body frame from the wind-pressure state (NED, Pa), the relative wind
    /// taken with the boat's own velocity (eq. 3.11-3.14).
    #[inline]
    fn wind_body(&self, c: f64, s: f64, nu: &[f64; 3], a_n: f64, a_e: f64) -> [f64; 3] {
        let q = (a_n * a_n + a_e * a_e).sqrt();
        if q == 0.0 {
            return self.model.wind_force(nu[0], nu[1], AIR_DENSITY_KGPM3);
        }
        // |V_w| = sqrt(2 q / rho) along a / |a|
        let k = (2.0 / (AIR_DENSITY_KGPM3 * q)).sqrt();
        let (u_w, v_w) = to_body(c, s, k * a_n, k * a_e);
        self.model
            .wind_force(nu[0] - u_w, nu[1] - v_w, AIR_DENSITY_KGPM3)
    }

    /// The first six rows of f(x, tau): eta_dot and nu_dot (the weather states and the thrust
    /// scales walk). `act` is the actuator force in all and per thruster (body frame); the
    /// thrust scales add `sum_i s_i tau_i` to it.
    #[inline]
    fn f(&self, x: &Vx<N>, act: &Drive) -> [f64; 6] {
        let tau = &act.tau;
        let (s, c) = x[PSI].sin_cos();
        let nu = [x[U], x[U + 1], x[U + 2]];
        let (u_c, v_c) = to_body(c, s, x[CN], x[CN + 1]);
        let wind = self.wind_body(c, s, &nu, x[AN], x[AN + 1]);
        let (bx, by) = self.model.wave_drift_body(c, s, x[BN], x[BN + 1]);
        let mut total = [
            tau[0] + wind[0] + bx,
            tau[1] + wind[1] + by,
            tau[2] + wind[2] + x[BPSI],
        ];
        for k in 0..self.n_scales {
            for (t, e) in total.iter_mut().zip(act.each[k]) {
                *t += x[SCALE + k] * e;
            }
        }
        let nu_dot = self.model.nu_dot(&nu, &total, u_c, v_c);
        [
            c * nu[0] - s * nu[1],
            s * nu[0] + c * nu[1],
            nu[2],
            nu_dot[0],
            nu_dot[1],
            nu_dot[2],
        ]
    }

    /// The lumped weather force in NED on the boat at rest at its heading: wind and current
    /// through the model, plus b_NE's (through k). At rest, because what station keeping
    /// resists is the weather's force about the hold, and the filter's velocity is noisy
    /// where the hold's mean velocity is zero (the boat's own small motion changes the
    /// quadratic damping's share by a few per cent, and it is in the dynamics, not in the
    /// reported force).
    #[inline]
    pub fn lumped_ne(&self, x: &Vx<N>) -> [f64; 2] {
        self.lumped_ne_at(x, x[PSI])
    }

    /// The same force were the boat at rest at another heading, with the same current, wind
    /// and residual: what the environment model predicts the weather would push with there
    /// (the weather-optimal heading's search, [`crate::advice::Advisor::least_thrust`]).
    #[inline]
    pub fn lumped_ne_at(&self, x: &Vx<N>, heading_rad: f64) -> [f64; 2] {
        let (s, c) = heading_rad.sin_cos();
        let (u_c, v_c) = to_body(c, s, x[CN], x[CN + 1]);
        let wind = self.wind_body(c, s, &[0.0; 3], x[AN], x[AN + 1]);
        let d_nur = self.model.damping(-u_c, -v_c, 0.0);
        let (fx, fy) = (wind[0] - d_nur[0], wind[1] - d_nur[1]);
        let (n, e) = to_earth(c, s, fx, fy);
        // b_NE's force on the hull, R diag(1, k) R^T b_NE: b_NE plus (k - 1) times its
        // sway component along the body's y axis
        let (_, by) = to_body(c, s, x[BN], x[BN + 1]);
        let extra = (self.model.vessel.wave_drift_abeam_ratio - 1.0) * by;
        [n + x[BN] - s * extra, e + x[BN + 1] + c * extra]
    }

    /// Steps of the central differences in the current's or the wind's pair of states
    /// (`j0` = [`CN`] or [`AN`]) along the body axes: one standard deviation of the state
    /// along each axis (not below `min_spread`). Taken in the body frame, where the damping
    /// and the windage are separable, so that the linearisation turns with the scene.
    #[inline]
    fn body_steps(&self, p: &Mx<N>, j0: usize, c: f64, s: f64) -> [f64; 2] {
        let floor = if j0 == CN {
            self.min_spread[0]
        } else {
            self.min_spread[1]
        };
        let (a, b, d) = (p[(j0, j0)], p[(j0, j0 + 1)], p[(j0 + 1, j0 + 1)]);
        // e_x = (c, s), e_y = (-s, c) in NED: e^T P e
        let xx = c * c * a + 2.0 * c * s * b + s * s * d;
        let yy = s * s * a - 2.0 * c * s * b + c * c * d;
        [xx.max(0.0).sqrt().max(floor), yy.max(0.0).sqrt().max(floor)]
    }

    /// Central differences of `g` in the pair of states starting at `j0`, along the body
    /// axes with [`Self::body_steps`], returned as the derivatives in the pair's N and E
    /// components: `d/dN = c D_x - s D_y`, `d/dE = s D_x + c D_y`. `g` gets the pair's
    /// perturbed body-frame components.
    #[inline]
    fn pair_derivative<const R: usize>(
        &self,
        x: &Vx<N>,
        p: &Mx<N>,
        j0: usize,
        (c, s): (f64, f64),
        g: impl Fn(f64, f64) -> [f64; R],
    ) -> [[f64; R]; 2] {
        let h = self.body_steps(p, j0, c, s);
        let (bx, by) = to_body(c, s, x[j0], x[j0 + 1]);
        let mut d = [[0.0; R]; 2];
        for k in 0..2 {
            let (dx, dy) = if k == 0 { (h[0], 0.0) } else { (0.0, h[1]) };
            let (gp, gn) = (g(bx + dx, by + dy), g(bx - dx, by - dy));
            for i in 0..R {
                d[k][i] = (gp[i] - gn[i]) / (2.0 * h[k]);
            }
        }
        let mut out = [[0.0; R]; 2];
        for i in 0..R {
            out[0][i] = c * d[0][i] - s * d[1][i];
            out[1][i] = s * d[0][i] + c * d[1][i];
        }
        out
    }

    /// Wind force in the body frame from the wind pressure's body components.
    #[inline]
    fn wind_from_body_pressure(&self, nu: &[f64; 3], a_x: f64, a_y: f64) -> [f64; 3] {
        let q = (a_x * a_x + a_y * a_y).sqrt();
        let k = if q > 0.0 {
            (2.0 / (AIR_DENSITY_KGPM3 * q)).sqrt()
        } else {
            0.0
        };
        self.model
            .wind_force(nu[0] - k * a_x, nu[1] - k * a_y, AIR_DENSITY_KGPM3)
    }

    /// Rows 0-5 of df/dx. Each column evaluates only the part of the model its state enters:
    /// psi by small central differences of f; u, v, r by small central differences of the
    /// body forces (Coriolis, damping of the relative velocity, wind) and the kinematics
    /// exactly; the current's and the wind's columns over +-1 sigma along the body axes
    /// ([`Self::pair_derivative`]) of the damping and the windage alone; the residual's
    /// columns exact (M^-1 [K R^T ; 0] and M^-1 e_3), and so are the thrust scales' (M^-1 tau_i).
    pub fn jacobian(&self, x: &Vx<N>, p: &Mx<N>, act: &Drive) -> SMatrix<f64, 6, N> {
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        // psi
        let h = 1e-6 * (1.0 + x[PSI].abs());
        let (mut xp, mut xn) = (*x, *x);
        xp[PSI] += h;
        xn[PSI] -= h;
        let (fp, fn_) = (self.f(&xp, act), self.f(&xn, act));
        for i in 0..6 {
            jac[(i, PSI)] = (fp[i] - fn_[i]) / (2.0 * h);
        }
        let (s, c) = x[PSI].sin_cos();
        let nu = [x[U], x[U + 1], x[U + 2]];
        let (u_c, v_c) = to_body(c, s, x[CN], x[CN + 1]);
        let (a_x, a_y) = to_body(c, s, x[AN], x[AN + 1]);
        // kinematics: eta_dot = R(psi) nu
        jac[(0, U)] = c;
        jac[(0, U + 1)] = -s;
        jac[(1, U)] = s;
        jac[(1, U + 1)] = c;
        jac[(2, U + 2)] = 1.0;
        // body forces' derivatives, then M^-1
        let mut g = SMatrix::<f64, 3, 7>::zeros();
        let body = |nu: &[f64; 3]| {
            let cor = self.model.coriolis(nu);
            let d = self.model.damping(nu[0] - u_c, nu[1] - v_c, nu[2]);
            let w = self.wind_from_body_pressure(nu, a_x, a_y);
            [
                w[0] - cor[0] - d[0],
                w[1] - cor[1] - d[1],
                w[2] - cor[2] - d[2],
            ]
        };
        for j in 0..3 {
            let h = 1e-6 * (1.0 + nu[j].abs());
            let (mut np, mut nn) = (nu, nu);
            np[j] += h;
            nn[j] -= h;
            let (bp, bn) = (body(&np), body(&nn));
            for i in 0..3 {
                g[(i, j)] = (bp[i] - bn[i]) / (2.0 * h);
            }
        }
        let cur = self.pair_derivative(x, p, CN, (c, s), |ucx, ucy| {
            let d = self.model.damping(nu[0] - ucx, nu[1] - ucy, nu[2]);
            [-d[0], -d[1], -d[2]]
        });
        let wind = self.pair_derivative(x, p, AN, (c, s), |ax, ay| {
            self.wind_from_body_pressure(&nu, ax, ay)
        });
        for i in 0..3 {
            g[(i, 3)] = cur[0][i];
            g[(i, 4)] = cur[1][i];
            g[(i, 5)] = wind[0][i];
            g[(i, 6)] = wind[1][i];
        }
        let rows = self.model.m_inv * g;
        for i in 0..3 {
            for j in 0..3 {
                jac[(3 + i, U + j)] = rows[(i, j)];
            }
            for j in 0..4 {
                jac[(3 + i, CN + j)] = rows[(i, 3 + j)];
            }
        }
        let mi = &self.model.m_inv;
        let k = self.model.vessel.wave_drift_abeam_ratio;
        for i in 0..3 {
            jac[(3 + i, BN)] = mi[(i, 0)] * c - mi[(i, 1)] * (k * s);
            jac[(3 + i, BN + 1)] = mi[(i, 0)] * s + mi[(i, 1)] * (k * c);
            jac[(3 + i, BPSI)] = mi[(i, 2)];
            for k in 0..self.n_scales {
                let e = &act.each[k];
                jac[(3 + i, SCALE + k)] = mi[(i, 0)] * e[0] + mi[(i, 1)] * e[1] + mi[(i, 2)] * e[2];
            }
        }
        jac
    }

    /// Gradient of [`Self::lumped_ne`] in the weather states, by the same differences.
    fn lumped_gradient(&self, x: &Vx<N>, p: &Mx<N>) -> SMatrix<f64, 2, 6> {
        let (s, c) = x[PSI].sin_cos();
        let mut g = SMatrix::<f64, 2, 6>::zeros();
        // body force at rest of each source, turned to NED
        let to_ne = |f: [f64; 3]| {
            let (n, e) = to_earth(c, s, f[0], f[1]);
            [n, e]
        };
        let cur = self.pair_derivative(x, p, CN, (c, s), |ucx, ucy| {
            let d = self.model.damping(-ucx, -ucy, 0.0);
            to_ne([-d[0], -d[1], 0.0])
        });
        let wind = self.pair_derivative(x, p, AN, (c, s), |ax, ay| {
            to_ne(self.wind_from_body_pressure(&[0.0; 3], ax, ay))
        });
        for i in 0..2 {
            g[(i, 0)] = cur[0][i];
            g[(i, 1)] = cur[1][i];
            g[(i, 2)] = wind[0][i];
            g[(i, 3)] = wind[1][i];
        }
        // b_NE's: R diag(1, k) R^T = I + (k - 1) e_y e_y^T, e_y = (-s, c) the body's y axis
        let k1 = self.model.vessel.wave_drift_abeam_ratio - 1.0;
        g[(0, 4)] = 1.0;
        g[(1, 5)] = 1.0;
        if k1 != 0.0 {
            g[(0, 4)] += k1 * s * s;
            g[(0, 5)] = -k1 * s * c;
            g[(1, 4)] = -k1 * s * c;
            g[(1, 5)] += k1 * c * c;
        }
        g
    }

    /// One prediction step of the mean and the covariance, in place.
    fn predict(&self, x: &mut Vx<N>, p: &mut Mx<N>, act: &Drive, dt: f64, walk_gain: f64) {
        // midpoint rule for the mean (the weather states are constant over the step)
        let k1 = self.f(x, act);
        let mut xm = *x;
        for i in 0..6 {
            xm[i] += 0.5 * dt * k1[i];
        }
        let k2 = self.f(&xm, act);
        // F P F^T with F = I + dt J, J zero below its sixth row (J and its products taken at
        // the step's start, before x and P are overwritten)
        let j6 = self.jacobian(x, p, act);
        let (jp, jpj) = sparse_products(&j6, p);
        for i in 0..6 {
            x[i] += dt * k2[i];
        }
        for r in 0..6 {
            for c in 0..N {
                let v = dt * jp[(r, c)];
                p[(r, c)] += v;
                p[(c, r)] += v;
            }
            for c in 0..6 {
                p[(r, c)] += dt * dt * jpj[(r, c)];
            }
        }
        // the adaptation widens the weather's walk only ([`ekf::walk_density`]), not the
        // thrust scales'
        for i in 3..N {
            let q = if (CN..SCALE).contains(&i) {
                self.common
                    .walk_density(self.q[i], self.p0_std[i], walk_gain)
            } else {
                self.q[i]
            };
            p[(i, i)] += q * dt;
        }
    }

    /// The anemometer's wind as a measurement of the wind-pressure states:
    /// `a = 1/2 rho |V| V`, with the error `rho |V| sigma_V` (sigma_V = std + share |V|).
    fn measure_wind(
        &self,
        st: &mut EnvironmentFilterState<N>,
        s: &Sample,
        std_mps: f64,
        share: f64,
    ) {
        let (wn, we) = (s.wind_north_mps, s.wind_east_mps);
        if !(wn.is_finite() && we.is_finite()) {
            return;
        }
        let speed = (wn * wn + we * we).sqrt();
        let half_rho = 0.5 * AIR_DENSITY_KGPM3;
        let sigma_v = std_mps + share * speed;
        // the pressure's error from the speed's, and not below that of a calm read as sigma_v
        let sigma_a = (2.0 * half_rho * speed * sigma_v).max(half_rho * sigma_v * sigma_v);
        for (j, z) in [(AN, half_rho * speed * wn), (AN + 1, half_rho * speed * we)] {
            let innov = z - st.x[j];
            ekf::update_scalar(&mut st.x, &mut st.p, j, innov, sigma_a * sigma_a);
        }
    }

    /// The weather states of a filter state: current (NED, m/s), wind velocity (NED, where
    /// the air moves, m/s), residual force (NED, N).
    pub fn weather_of(x: &Vx<N>) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let q = (x[AN] * x[AN] + x[AN + 1] * x[AN + 1]).sqrt();
        let k = if q > 0.0 {
            (2.0 / (AIR_DENSITY_KGPM3 * q)).sqrt()
        } else {
            0.0
        };
        (
            [x[CN], x[CN + 1]],
            [k * x[AN], k * x[AN + 1]],
            [x[BN], x[BN + 1]],
        )
    }

    /// The thrust scales learnt so far, per thruster `[s_i, sigma_i]` (the thrust is
    /// (1 + s_i) times the model's); NaN for a filter without them and beyond the thrusters.
    pub fn thrust_scales(&self, st: &EnvironmentFilterState<N>) -> [[f64; 2]; MAX_THRUSTERS] {
        let mut out = [[f64::NAN; 2]; MAX_THRUSTERS];
        if st.clock.started {
            for (k, o) in out.iter_mut().enumerate().take(self.n_scales) {
                *o = [
                    st.x[SCALE + k],
                    st.p[(SCALE + k, SCALE + k)].max(0.0).sqrt(),
                ];
            }
        }
        out
    }
}

/// The columns of each of the Jacobian's first six rows that can be nonzero
/// ([`EnvironmentFilter::jacobian`]): the kinematics `eta_dot = R(psi) nu` reach psi, u and v
/// (north and east rows) or r alone (psi row); `nu_dot` reaches everything but the position.
#[inline]
fn jacobian_columns<const N: usize>(row: usize) -> core::ops::Range<usize> {
    match row {
        0 | 1 => PSI..U + 2,
        2 => U + 2..U + 3,
        _ => PSI..N,
    }
}

/// `J P` and `J P J^T` for the Jacobian's first six rows, over its nonzero columns only
/// ([`jacobian_columns`]; the position columns are zero in every row, the kinematic rows
/// have one to three entries): the same sums, term by term in the same order, as the dense
/// products, without the products of zeros (some 40 % of them).
#[inline]
fn sparse_products<const N: usize>(
    j6: &SMatrix<f64, 6, N>,
    p: &SMatrix<f64, N, N>,
) -> (SMatrix<f64, 6, N>, SMatrix<f64, 6, 6>) {
    debug_assert!((0..6).all(|r| (0..N)
        .filter(|k| !jacobian_columns::<N>(r).contains(k))
        .all(|k| j6[(r, k)] == 0.0)));
    let mut jp = SMatrix::<f64, 6, N>::zeros();
    for c in 0..N {
        for r in 0..6 {
            let mut acc = 0.0;
            for k in jacobian_columns::<N>(r) {
                acc += j6[(r, k)] * p[(k, c)];
            }
            jp[(r, c)] = acc;
        }
    }
    let mut jpj = SMatrix::<f64, 6, 6>::zeros();
    for c in 0..6 {
        for r in 0..6 {
            let mut acc = 0.0;
            for k in jacobian_columns::<N>(c) {
                acc += jp[(r, k)] * j6[(c, k)];
            }
            jpj[(r, c)] = acc;
        }
    }
    (jp, jpj)
}

impl<const N: usize> Method for EnvironmentFilter<N> {
    type State = EnvironmentFilterState<N>;

    fn init(&self) -> EnvironmentFilterState<N> {
        EnvironmentFilterState {
            x: Vx::<N>::zeros(),
            p: Mx::<N>::zeros(),
            actuators: ActuatorState::default(),
            drive: Drive::default(),
            clock: ekf::Clock::default(),
        }
    }

    fn step(
        &self,
        state: &EnvironmentFilterState<N>,
        s: &Sample,
    ) -> (EnvironmentFilterState<N>, Estimate) {
        let mut next = *state;
        let est = self.update(&mut next, s);
        (next, est)
    }

    /// The step in place (the state is some kilobytes: copying it in and out of a pure step
    /// twice a sample cost more than a tenth of the filter's time).
    #[inline]
    fn update(&self, next: &mut EnvironmentFilterState<N>, s: &Sample) -> Estimate {
        let mut skipped = false;
        if !next.clock.started {
            let Some(motion) = ekf::first_motion(s) else {
                return Estimate {
                    skipped: true,
                    ..Estimate::default()
                };
            };
            next.x = Vx::<N>::zeros();
            next.x.fixed_rows_mut::<6>(0).copy_from_slice(&motion);
            next.p = Mx::<N>::from_diagonal(&Vx::<N>::from_iterator(
                self.p0_std.iter().take(N).map(|v| v * v),
            ));
            // the current's and the wind's priors along the body axes at this heading
            let (sn, cs) = s.heading_rad.sin_cos();
            for (k, j0) in [CN, AN].into_iter().enumerate() {
                let [fx, fy] = self.prior_axes[k];
                let (vx, vy) = (
                    (self.p0_std[j0] * fx).powi(2),
                    (self.p0_std[j0 + 1] * fy).powi(2),
                );
                // R diag(vx, vy) R^T
                next.p[(j0, j0)] = cs * cs * vx + sn * sn * vy;
                next.p[(j0 + 1, j0 + 1)] = sn * sn * vx + cs * cs * vy;
                next.p[(j0, j0 + 1)] = cs * sn * (vx - vy);
                next.p[(j0 + 1, j0)] = cs * sn * (vx - vy);
            }
            next.clock.start(s.time_s);
            if let Some(drive) = self.actuators.drive_in_place(&mut next.actuators, s, 0.0) {
                next.drive = drive;
            }
        } else {
            // predict with the thrusters' force held over the interval; the weather walks
            // faster while the innovations say it has changed
            let drive = &next.drive;
            let (dt, walk_gain, z) = self.common.time_update(
                &mut next.x,
                &mut next.p,
                &mut next.clock,
                s,
                &self.p0_std,
                |p, dt| {
                    for w in CN..N {
                        p[(w, w)] += self.q[w] * dt;
                    }
                },
                |x, p, h, gain| self.predict(x, p, drive, h, gain),
            );
            if self.common.restarts_model_mean(walk_gain) {
                next.actuators.restart_model_mean();
            }
            match self.actuators.drive_in_place(&mut next.actuators, s, dt) {
                Some(drive) => next.drive = drive,
                None => skipped = true,
            }
            // what a helm held by the log hides ([`super::Drive::held_force_var`])
            let held = held_velocity_var(&self.model.m_inv, &next.drive.held_force_var);
            skipped |= self.common.measurement_update(
                &mut next.x,
                &mut next.p,
                &mut next.clock,
                &z,
                dt,
                &held,
            );
            if let Some((std_mps, share)) = self.wind_sensor {
                self.measure_wind(next, s, std_mps, share);
            }
            ekf::symmetrize(&mut next.p);
        }
        let force = self.lumped_ne(&next.x);
        let g = self.lumped_gradient(&next.x, &next.p);
        let pw = next.p.fixed_view::<6, 6>(CN, CN).into_owned();
        let cf = g * pw * g.transpose();
        let cov = plus(
            scaled(
                [[cf[(0, 0)], cf[(0, 1)]], [cf[(1, 0)], cf[(1, 1)]]],
                self.sigma_scale,
            ),
            self.actuators
                .model_cov_without_gains(&next.actuators, self.n_scales),
        );
        self.common
            .publish(force, cov, s, next.x[PSI], skipped, &mut next.clock)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_jacobian<const N: usize>(k: &EnvironmentFilter<N>, x: &Vx<N>, act: &Drive) {
        let p = Mx::<N>::zeros(); // spreads at their (tiny) floor: the local derivative
        let jac = k.jacobian(x, &p, act);
        for j in 0..N {
            let h = 1e-6 * (1.0 + x[j].abs());
            let (mut xp, mut xn) = (*x, *x);
            xp[j] += h;
            xn[j] -= h;
            let (fp, fn_) = (k.f(&xp, act), k.f(&xn, act));
            for i in 0..6 {
                let col = (fp[i] - fn_[i]) / (2.0 * h);
                assert!(
                    (jac[(i, j)] - col).abs() < 1e-5 * (1.0 + col.abs()),
                    "J[{i},{j}] {} vs {}",
                    jac[(i, j)],
                    col
                );
            }
        }
    }

    fn thesis_boat() -> Vessel {
        let mut vessel: Vessel =
            serde_json::from_str(include_str!("../../tests/data/vessel-thesis-30ft.json")).unwrap();
        vessel.x_g_m = 0.4;
        vessel
    }

    const X13: [f64; NX] = [
        3.0, -2.0, 0.7, 0.2, -0.1, 0.02, 0.3, -0.2, 8.0, -5.0, 120.0, -80.0, 400.0,
    ];

    #[test]
    fn jacobian_matches_central_differences_of_f_when_the_spread_is_small() {
        let mut k = EnvironmentKalman::new(&thesis_boat()).unwrap();
        k.min_spread = [1e-6, 1e-6];
        let act = Drive {
            tau: [300.0, -150.0, 900.0],
            ..Drive::default()
        };
        check_jacobian(&k, &Vx::<NX>::from_column_slice(&X13), &act);
    }

    #[test]
    fn the_wave_drift_acts_through_the_hulls_relative_angle_coefficient() {
        // a hull with 2.5 times the drift abeam: the Jacobian still matches f, and b_NE alone
        // pushes the boat at rest as the simulator's wave drift of the same NED force does
        let mut vessel = thesis_boat();
        vessel.wave_drift_abeam_ratio = 2.5;
        let mut k = EnvironmentKalman::new(&vessel).unwrap();
        k.min_spread = [1e-6, 1e-6];
        let act = Drive {
            tau: [300.0, -150.0, 900.0],
            ..Drive::default()
        };
        check_jacobian(&k, &Vx::<NX>::from_column_slice(&X13), &act);
        let model = Model::new(vessel).unwrap();
        let mut x = Vx::<NX>::zeros();
        x[BN] = 120.0;
        x[BN + 1] = -80.0;
        let mut w = crate::model::WeatherInput::default();
        w.set_wave(120.0, -80.0, 0.0);
        for psi in [0.0_f64, 0.4, 1.3, 2.9, -2.0] {
            let (s, c) = psi.sin_cos();
            let f = model.wave_force(c, s, &w);
            let (n, e) = to_earth(c, s, f[0], f[1]);
            let got = k.lumped_ne_at(&x, psi);
            assert!(
                (got[0] - n).abs() < 1e-9 && (got[1] - e).abs() < 1e-9,
                "{psi}"
            );
        }
        // head seas: the drift as given; beam seas: k times it
        let along = k.lumped_ne_at(&x, (-80.0_f64).atan2(120.0));
        let across = k.lumped_ne_at(&x, (-80.0_f64).atan2(120.0) + 0.5 * std::f64::consts::PI);
        let size = 120.0_f64.hypot(80.0);
        assert!((along[0].hypot(along[1]) - size).abs() < 1e-9);
        assert!((across[0].hypot(across[1]) - 2.5 * size).abs() < 1e-9);
        // and the lumped force's gradient in b_NE is that linear map
        let mut p = Mx::<NX>::zeros();
        p[(CN, CN)] = 0.01;
        p[(CN + 1, CN + 1)] = 0.01;
        let g = k.lumped_gradient(&x, &p);
        for j in 0..2 {
            let mut xp = x;
            xp[BN + j] += 1.0;
            let (a, b) = (k.lumped_ne(&xp), k.lumped_ne(&x));
            for i in 0..2 {
                assert!(
                    (g[(i, 4 + j)] - (a[i] - b[i])).abs() < 1e-9,
                    "G[{i},{}]",
                    4 + j
                );
            }
        }
    }

    #[test]
    fn the_sparse_covariance_products_are_the_dense_ones() {
        // a Jacobian of the scaled filter at a turning state, and a full covariance
        let mut st = KalmanSettings::default();
        st.environment.thrust_scales = true;
        let k = ThrustScaleKalman::with_settings(&thesis_boat(), &st).unwrap();
        let mut x = Vx::<NX_SCALED>::zeros();
        x.fixed_rows_mut::<NX>(0).copy_from_slice(&X13);
        x[SCALE] = 0.05;
        let mut act = Drive {
            tau: [300.0, -150.0, 900.0],
            ..Drive::default()
        };
        act.each[0] = [2100.0, 150.0, -1900.0];
        act.each[1] = [-1800.0, -300.0, 2800.0];
        let a = Mx::<NX_SCALED>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
        let p = a * a.transpose() + Mx::<NX_SCALED>::identity();
        let j6 = k.jacobian(&x, &p, &act);
        // every column the sparse product skips is zero, and the rest are reached
        for r in 0..6 {
            for c in 0..NX_SCALED {
                if !jacobian_columns::<NX_SCALED>(r).contains(&c) {
                    assert_eq!(j6[(r, c)], 0.0, "J[{r},{c}]");
                }
            }
        }
        assert!(j6[(0, PSI)] != 0.0 && j6[(3, SCALE + 1)] != 0.0);
        let (jp, jpj) = sparse_products(&j6, &p);
        let dense_jp: SMatrix<f64, 6, NX_SCALED> = j6 * p;
        let dense_jpj: SMatrix<f64, 6, 6> = dense_jp * j6.transpose();
        assert!((jp - dense_jp).abs().max() <= 1e-12 * dense_jp.abs().max());
        assert!((jpj - dense_jpj).abs().max() <= 1e-12 * dense_jpj.abs().max());
    }

    #[test]
    fn the_thrust_scales_columns_are_the_drives_forces_through_the_mass() {
        let mut st = KalmanSettings::default();
        st.environment.thrust_scales = true;
        let mut k = ThrustScaleKalman::with_settings(&thesis_boat(), &st).unwrap();
        k.min_spread = [1e-6, 1e-6];
        assert_eq!(k.n_scales, 2);
        let mut x = Vx::<NX_SCALED>::zeros();
        x.fixed_rows_mut::<NX>(0).copy_from_slice(&X13);
        x[SCALE] = 0.12;
        x[SCALE + 1] = -0.07;
        let mut act = Drive {
            tau: [300.0, -150.0, 900.0],
            ..Drive::default()
        };
        act.each[0] = [2100.0, 150.0, -1900.0];
        act.each[1] = [-1800.0, -300.0, 2800.0];
        check_jacobian(&k, &x, &act);
        // and they are what the scales add: (1 + s) times each drive's force
        let f = k.f(&x, &act);
        x[SCALE] = 0.0;
        x[SCALE + 1] = 0.0;
        let f0 = k.f(&x, &act);
        let extra: Vec<f64> = (0..3)
            .map(|i| 0.12 * act.each[0][i] - 0.07 * act.each[1][i])
            .collect();
        let mi = k.model.m_inv;
        for r in 0..3 {
            let want: f64 = (0..3).map(|c| mi[(r, c)] * extra[c]).sum();
            assert!((f[3 + r] - f0[3 + r] - want).abs() < 1e-12 * (1.0 + want.abs()));
        }
    }

    #[test]
    fn the_scales_flag_must_match_the_filter() {
        let mut st = KalmanSettings::default();
        assert!(ThrustScaleKalman::with_settings(&thesis_boat(), &st).is_err());
        st.environment.thrust_scales = true;
        assert!(EnvironmentKalman::with_settings(&thesis_boat(), &st).is_err());
    }
}
