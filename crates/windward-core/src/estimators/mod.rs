//! Weather-heading estimators: one module per method, one streaming interface.
//!
//! Every method is an immutable parameter struct implementing [`Method`]: a pure
//! `step(&params, &state, &sample) -> (state, estimate)` that allocates nothing, with
//! [`Streaming`] (a stateful `update`) and [`run`] (a batch over a whole log) on top, so
//! that batch equals streaming by construction (and by test).
//!
//! The thesis' angles (atan2 of a bias, a force or a velocity difference) point where the
//! weather *pushes*; each method reports that force vector (NED) and its covariance to
//! [`finish`], the one place that turns it into `weather_from` (where it comes from), its
//! bearing relative to the bow, a 1-sigma direction uncertainty and a status.
//!
//! Inputs are only what a boat has ([`Sample`]): helm signals per thruster, heading, GNSS
//! position and velocity over ground, yaw rate if present. A NaN means missing: a sample
//! that lacks what a method needs is skipped (its state is held) and marked.
use crate::angle::{from_direction_rad, ssa};
use crate::error::CoreError;
use crate::model::Vessel;
use crate::thruster::{Mount, Thruster, ThrusterCommand, UNCERTAIN_PARAMETERS};
use crate::MAX_THRUSTERS;
use serde::Deserialize;

pub mod arx;
pub mod baseline;
pub mod disturbance_velocity;
pub mod ekf;
pub mod kalman;
pub mod kalman_environment;
pub mod passive_observer;
pub mod rls;

/// One sample of what a boat logs (SI units, radians; NaN = missing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub time_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub heading_rad: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub r_radps: f64,
    /// per thruster: throttle 0..1 and gear -1/0/1 (linear map), shaft rpm (quadratic map),
    /// steering or azimuth angle (movable mounts)
    pub throttle: [f64; MAX_THRUSTERS],
    pub gear: [f64; MAX_THRUSTERS],
    pub shaft_rpm: [f64; MAX_THRUSTERS],
    pub angle_rad: [f64; MAX_THRUSTERS],
    /// an anemometer's true wind as the velocity of the air (where it blows to), NED, m/s;
    /// read only by `kalman` with its wind sensor switched on (NaN = not measured)
    pub wind_north_mps: f64,
    pub wind_east_mps: f64,
}

impl Sample {
    /// The sample with its GNSS fix and velocity over ground referred from the antenna at
    /// `antenna_m` ([x, y], body frame, m: the vessel's `gnss_antenna_m`) to the body
    /// origin, where the estimators' model has them: the fix less the lever arm turned by
    /// the heading, `[N, E] - R(psi) p`, and the velocity less the arm's own motion,
    /// `[u, v] - r [-p_y, p_x]` (a body point's velocity is `nu + r z x p`). The heading comes
    /// from the sample; without it the fix cannot be referred and is left out (NaN). The
    /// velocity's part needs the yaw rate: without it the velocity is left as measured (its
    /// error `r |p|` is small while the boat holds its heading). The identity at `[0, 0]`.
    #[inline]
    pub fn at_origin(&self, antenna_m: [f64; 2]) -> Sample {
        let [x, y] = antenna_m;
        if x == 0.0 && y == 0.0 {
            return *self;
        }
        let mut s = *self;
        let (sn, cs) = self.heading_rad.sin_cos(); // NaN without a heading
        s.north_m -= cs * x - sn * y;
        s.east_m -= sn * x + cs * y;
        if self.r_radps.is_finite() {
            s.u_mps += self.r_radps * y;
            s.v_mps -= self.r_radps * x;
        }
        s
    }
}

impl Default for Sample {
    fn default() -> Self {
        Sample {
            time_s: 0.0,
            north_m: f64::NAN,
            east_m: f64::NAN,
            heading_rad: f64::NAN,
            u_mps: f64::NAN,
            v_mps: f64::NAN,
            r_radps: f64::NAN,
            throttle: [0.0; MAX_THRUSTERS],
            gear: [0.0; MAX_THRUSTERS],
            shaft_rpm: [0.0; MAX_THRUSTERS],
            angle_rad: [0.0; MAX_THRUSTERS],
            wind_north_mps: f64::NAN,
            wind_east_mps: f64::NAN,
        }
    }
}

/// Is the estimate to be trusted yet?
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Status {
    /// Not enough data yet (the window or the filter has not settled).
    #[default]
    Converging,
    Ok,
    /// The force is too small for its direction to mean anything (1-sigma wider than ~30 deg).
    Unobservable,
    /// The data contradict the boat's model: the Kalman filter's velocity innovations keep a
    /// mean that white noise would not give ([`Estimate::misfit`] beyond
    /// [`MODEL_DOUBT_Z`]). The direction stands on the model, so it is in doubt whatever
    /// its sigma says (a wrong thrust map, a wrong hull, or weather the filter has not yet
    /// followed).
    ModelDoubt,
}

impl Status {
    /// Every status, in the order of its code (`status as u8`).
    pub const ALL: [Status; 4] = [
        Status::Converging,
        Status::Ok,
        Status::Unobservable,
        Status::ModelDoubt,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Converging => "converging",
            Status::Ok => "ok",
            Status::Unobservable => "unobservable",
            Status::ModelDoubt => "model-doubt",
        }
    }
}

/// What every method says at every sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Compass direction the lumped force comes from, [0, 2 pi); NaN before the first estimate.
    pub weather_from_rad: f64,
    /// The same relative to the bow, [-pi, pi): 0 = from dead ahead, +pi/2 = from starboard.
    pub relative_rad: f64,
    /// Size of the lumped force, N (NaN where the method gives no force).
    pub force_n: f64,
    /// 1-sigma uncertainty of the direction.
    pub sigma_rad: f64,
    pub status: Status,
    /// The sample lacked something the method needs; the state was held.
    pub skipped: bool,
    /// How well the data fit the method's model: the Kalman filters' mean normalised
    /// innovation squared over [`MISFIT_TIME_S`] (about 1 when they fit); NaN for methods
    /// without innovations.
    pub misfit: f64,
}

impl Default for Estimate {
    fn default() -> Self {
        Estimate {
            weather_from_rad: f64::NAN,
            relative_rad: f64::NAN,
            force_n: f64::NAN,
            sigma_rad: f64::NAN,
            status: Status::Converging,
            skipped: false,
            misfit: f64::NAN,
        }
    }
}

/// A streaming estimator: immutable parameters, a pure step.
pub trait Method {
    type State: Clone;
    fn init(&self) -> Self::State;
    /// One sample in, one estimate out. Pure and allocation-free.
    fn step(&self, state: &Self::State, sample: &Sample) -> (Self::State, Estimate);

    /// The same step with the state replaced in place (what `run` and `Streaming` call):
    /// exactly `step`, but wrappers override it to avoid copying their states around.
    #[inline]
    fn update(&self, state: &mut Self::State, sample: &Sample) -> Estimate {
        let (next, est) = self.step(state, sample);
        *state = next;
        est
    }
}

/// A thin stateful wrapper: `update(sample)` keeps the state for the caller.
#[derive(Debug, Clone)]
pub struct Streaming<M: Method> {
    pub method: M,
    pub state: M::State,
}

impl<M: Method> Streaming<M> {
    pub fn new(method: M) -> Self {
        let state = method.init();
        Streaming { method, state }
    }

    pub fn update(&mut self, sample: &Sample) -> Estimate {
        self.method.update(&mut self.state, sample)
    }
}

/// Batch run over a whole log: exactly the streaming steps in order.
pub fn run<M: Method>(method: &M, samples: &[Sample]) -> Vec<Estimate> {
    let mut state = method.init();
    let mut out = Vec::with_capacity(samples.len());
    for s in samples {
        out.push(method.update(&mut state, s));
    }
    out
}

/// What a method knows at a sample, for [`finish`]: its force estimate and the context
/// that decides the status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceEstimate {
    /// where the weather pushes, NED, N
    pub force_ne_n: [f64; 2],
    /// the force's covariance, N^2 (the boat model's uncertainty included)
    pub cov: [[f64; 2]; 2],
    /// the boat's heading, for the relative bearing (NaN: none)
    pub heading_rad: f64,
    /// the method has not settled yet: the status is `Converging`
    pub converging: bool,
    /// below this |F| the direction means nothing: `Unobservable`
    pub min_force_n: f64,
    /// the method knows the force's size (the gain-free baseline knows only its direction)
    pub force_known: bool,
}

/// Turns a force estimate (NED, where it pushes) and its 2x2 covariance into an [`Estimate`].
///
/// The direction's sigma is [`direction_sigma_rad`] (first order `sqrt(t^T P t) / |F|`
/// with t across F while the ellipse is small beside F); the status is `Unobservable` when
/// that exceeds [`UNOBSERVABLE_SIGMA_RAD`] or |F| is below `min_force_n`.
pub fn finish(f: &ForceEstimate) -> Estimate {
    let ForceEstimate {
        force_ne_n: [force_north_n, force_east_n],
        cov,
        heading_rad,
        converging,
        min_force_n,
        force_known,
    } = *f;
    let mag = (force_north_n * force_north_n + force_east_n * force_east_n).sqrt();
    if !mag.is_finite() || mag == 0.0 {
        return Estimate {
            status: if converging {
                Status::Converging
            } else {
                Status::Unobservable
            },
            force_n: if force_known { mag } else { f64::NAN },
            ..Estimate::default()
        };
    }
    let (sigma, widest) = direction_spread_rad(force_north_n, force_east_n, cov);
    let from = from_direction_rad(force_north_n, force_east_n);
    let status = if converging {
        Status::Converging
    } else if widest > UNOBSERVABLE_SIGMA_RAD || mag < min_force_n {
        Status::Unobservable
    } else {
        Status::Ok
    };
    Estimate {
        weather_from_rad: from,
        relative_rad: if heading_rad.is_finite() {
            ssa(from - heading_rad)
        } else {
            f64::NAN
        },
        force_n: if force_known { mag } else { f64::NAN },
        sigma_rad: sigma,
        status,
        skipped: false,
        misfit: f64::NAN,
    }
}

/// 1-sigma uncertainty of the direction of a force F (NED) with covariance P.
///
/// Sigma points along P's principal axes: for each axis i with standard deviation s_i, the
/// directions of F + s_i e_i and F - s_i e_i deviate from F's by d_i+ and d_i-; the sigma is
/// `sqrt(sum_i (d_i+^2 + d_i-^2) / 2)` (the spread is skewed when the ellipse is not small,
/// and the wider side counts for more than in a mean of the two). Where the ellipse is small beside |F| this is the
/// first-order `sqrt(t^T P t) / |F|` (t across F); where it is not, it grows as the direction
/// really spreads, up to pi when the 1-sigma ellipse reaches the origin. So an estimate whose
/// force is a small difference of uncertain large ones is not given a sigma measured at the
/// tip of a force that may be mostly error.
pub fn direction_sigma_rad(f_north_n: f64, f_east_n: f64, cov: [[f64; 2]; 2]) -> f64 {
    direction_spread_rad(f_north_n, f_east_n, cov).0
}

/// Below this ratio of the ellipse's largest standard deviation to |F| the direction's
/// spread is taken to first order (the sigma points' third-order difference is < 0.01 %).
pub const SMALL_ELLIPSE: f64 = 0.05;

/// [`direction_sigma_rad`] and the widest side of the spread, `sqrt(sum_i max(d_i+,
/// d_i-)^2)`: equal while the ellipse is small beside |F|, the second larger where one side
/// of the direction's distribution has a long tail. The status uses the widest side (a
/// direction whose wide side passes 30 deg is `Unobservable`), the reported sigma the first.
pub fn direction_spread_rad(f_north_n: f64, f_east_n: f64, cov: [[f64; 2]; 2]) -> (f64, f64) {
    use core::f64::consts::PI;
    let (a, b, c) = (cov[0][0], 0.5 * (cov[0][1] + cov[1][0]), cov[1][1]);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) || a.max(c) > 1e300 {
        return (PI, PI);
    }
    let mean = 0.5 * (a + c);
    let half = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let eig = [mean + half, (mean - half).max(0.0)];
    let mag = (f_north_n * f_north_n + f_east_n * f_east_n).sqrt();
    if eig[0].sqrt() < SMALL_ELLIPSE * mag {
        // first order, exact under rotation: sqrt(t^T P t) / |F| with t across F
        let (tn, te) = (-f_east_n / mag, f_north_n / mag);
        let lin = (tn * tn * a + 2.0 * tn * te * b + te * te * c)
            .max(0.0)
            .sqrt()
            / mag;
        return (lin, lin);
    }
    // unit eigenvectors: for the larger eigenvalue along (b, l - a) or (l - c, b)
    let (v1n, v1e) = if b.abs() > 1e-300 * (a.abs() + c.abs()).max(1e-300) {
        let (x, y) = (b, eig[0] - a);
        let n = (x * x + y * y).sqrt();
        (x / n, y / n)
    } else if a >= c {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let axes = [(v1n, v1e), (-v1e, v1n)];
    let dir = f_east_n.atan2(f_north_n);
    let (mut var, mut wide) = (0.0, 0.0);
    for (k, (en, ee)) in axes.iter().enumerate() {
        let s = eig[k].sqrt();
        let plus = ssa((f_east_n + s * ee).atan2(f_north_n + s * en) - dir).abs();
        let minus = ssa((f_east_n - s * ee).atan2(f_north_n - s * en) - dir).abs();
        var += 0.5 * (plus * plus + minus * minus);
        wide += plus.max(minus).powi(2);
    }
    (var.sqrt().min(PI), wide.sqrt().min(PI))
}

/// Scales a 2x2 covariance by `k^2` (a method's calibrated sigma factor).
#[inline]
pub fn scaled(cov: [[f64; 2]; 2], k: f64) -> [[f64; 2]; 2] {
    let k2 = k * k;
    [
        [cov[0][0] * k2, cov[0][1] * k2],
        [cov[1][0] * k2, cov[1][1] * k2],
    ]
}

/// Window of the Kalman filters' misfit statistic ([`Estimate::misfit`]), s.
pub const MISFIT_TIME_S: f64 = 60.0;

/// Misfit z-score beyond which the estimate is in [`Status::ModelDoubt`]: the smallest of a
/// grid whose false alarms with the exact model stay under 1 % of the cells, chosen by
/// `scripts/tune_model_doubt.py` on its own seeds (docs/tune_model_doubt.txt).
pub const MODEL_DOUBT_Z: f64 = 4.5;
/// The doubt ends when the misfit falls below this share of its threshold (hysteresis).
pub const MODEL_DOUBT_RELEASE: f64 = 0.75;

/// Whether the model is in doubt after this sample: raised when the misfit z-score passes
/// `threshold` (0 or non-finite = never), kept until it falls below
/// [`MODEL_DOUBT_RELEASE`] of it.
#[inline]
pub fn doubt_latch(doubt: bool, misfit_z: f64, threshold: f64) -> bool {
    if !(threshold > 0.0 && threshold.is_finite()) {
        false
    } else if misfit_z > threshold {
        true
    } else if misfit_z < MODEL_DOUBT_RELEASE * threshold {
        false
    } else {
        doubt
    }
}

/// The estimate with the status [`Status::ModelDoubt`] when the model is in doubt and the
/// method has settled (a converging estimate stays converging).
#[inline]
pub fn with_doubt(mut est: Estimate, doubt: bool) -> Estimate {
    if doubt && est.status != Status::Converging {
        est.status = Status::ModelDoubt;
    }
    est
}

/// 1-sigma direction uncertainty beyond which a direction means nothing (30 deg).
pub const UNOBSERVABLE_SIGMA_RAD: f64 = 0.5235987755982988;

/// The estimator's model of the thrusters: the helm's signals through the thrust map
/// (thesis eq. 3.15), the first-order lag, and the geometry (eq. 3.16 generalised).
#[derive(Debug, Clone)]
pub struct ActuatorModel {
    thrusters: [Option<ThrusterSpec>; MAX_THRUSTERS],
    pub n: usize,
    /// the thesis' gain-free variant: throttle (signed by gear) times geometry, no offsets
    pub gain_free: bool,
    /// the parameters' correlation in the estimators' order (none: independent)
    correlation: Option<Box<Correlation>>,
}

/// The correlated parameters (the rest are independent): `n` of them, the estimators' index
/// of each (thruster i's parameter k at `i * PARAMS_PER_THRUSTER + k`) and their correlation
/// in that order (only its first `n` rows and columns are used).
#[derive(Debug, Clone, PartialEq)]
pub struct Correlation {
    pub n: usize,
    pub index: [usize; MAX_PARAMS],
    pub matrix: [[f64; MAX_PARAMS]; MAX_PARAMS],
}

/// The vessel's `uncertainty_correlation` in the estimators' order, or None without one;
/// an error naming the field when a name is unknown or the matrix is not a correlation
/// (square, symmetric, ones on the diagonal, entries within [-1, 1], positive
/// semi-definite). Built once, when a model is made.
pub fn correlation_matrix(vessel: &Vessel) -> Result<Option<Box<Correlation>>, CoreError> {
    let Some(spec) = &vessel.uncertainty_correlation else {
        return Ok(None);
    };
    let field = "vessel.uncertainty_correlation";
    let mut index = Vec::with_capacity(spec.parameters.len());
    for (k, name) in spec.parameters.iter().enumerate() {
        let found = name.split_once('.').and_then(|(id, p)| {
            let i = vessel.thrusters.iter().position(|t| t.id == id)?;
            let j = UNCERTAIN_PARAMETERS.iter().position(|q| *q == p)?;
            Some(i * PARAMS_PER_THRUSTER + j)
        });
        match found {
            Some(ix) if !index.contains(&ix) => index.push(ix),
            _ => {
                return Err(CoreError::invalid(
                    format!("{field}.parameters[{k}]"),
                    name.as_str(),
                    format!(
                        "a thruster's id and one of {} (each named once), as `port.gain`",
                        UNCERTAIN_PARAMETERS.join(", ")
                    ),
                ))
            }
        }
    }
    let n = index.len();
    let m = &spec.matrix;
    if m.len() != n || m.iter().any(|row| row.len() != n) {
        return Err(CoreError::invalid(
            format!("{field}.matrix"),
            format!("{} rows", m.len()),
            format!("a {n} x {n} matrix, one row and column per parameter"),
        ));
    }
    for (a, row) in m.iter().enumerate() {
        for (b, &x) in row.iter().enumerate() {
            let ok = x.is_finite()
                && x.abs() <= 1.0 + 1e-9
                && (a != b || (x - 1.0).abs() <= 1e-9)
                && (x - m[b][a]).abs() <= 1e-9;
            if !ok {
                return Err(CoreError::invalid(
                    format!("{field}.matrix[{a}][{b}]"),
                    x,
                    "a correlation: within [-1, 1], symmetric, 1 on the diagonal",
                ));
            }
        }
    }
    let dm =
        nalgebra::DMatrix::from_fn(n, n, |a, b| m[a][b]) + nalgebra::DMatrix::identity(n, n) * 1e-9;
    if n > 0 && dm.cholesky().is_none() {
        return Err(CoreError::invalid(
            format!("{field}.matrix"),
            "a matrix that is not positive semi-definite",
            "a correlation matrix (the correlations of a fit's covariance)",
        ));
    }
    let mut out = Box::new(Correlation {
        n,
        index: [0; MAX_PARAMS],
        matrix: [[0.0; MAX_PARAMS]; MAX_PARAMS],
    });
    out.index[..n].copy_from_slice(&index);
    for (a, row) in m.iter().enumerate() {
        out.matrix[a][..n].copy_from_slice(row);
    }
    Ok(Some(out))
}

#[derive(Debug, Clone)]
struct ThrusterSpec {
    thruster: Thruster,
}

/// Uncertain parameters per thruster: gain, reverse factor, idle ahead, idle astern, angle.
pub const PARAMS_PER_THRUSTER: usize = 5;
/// Most uncertain parameters a vessel has.
pub const MAX_PARAMS: usize = PARAMS_PER_THRUSTER * MAX_THRUSTERS;
/// Time over which the model's sensitivities are averaged, s: the methods' windows.
pub const MODEL_WINDOW_S: f64 = 60.0;

/// Lagged thrust of each thruster and the previous command (held over the interval), and the
/// running mean of the actuator force's sensitivities to the thrust map's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorState {
    pub thrust_n: [f64; MAX_THRUSTERS],
    pub commanded_n: [f64; MAX_THRUSTERS],
    pub started: bool,
    /// per parameter, the mean over [`MODEL_WINDOW_S`] of d(tau_NE)/dp times sigma_p, N
    pub model_sensitivity_ne: [[f64; 2]; MAX_PARAMS],
    pub model_elapsed_s: f64,
    /// per thruster, how its logged command changes ([`HeldCommand`])
    pub held: [HeldCommand; MAX_THRUSTERS],
}

/// How a thruster's logged command changes: the time since it last changed, over the last
/// [`HELD_CHANGE_TIME_S`] the mean square of its changes (N^2), and the shortest time it was
/// held between two changes lately (s; a minimum that relaxes by a factor e in
/// [`HOLD_MEMORY_S`]). A
/// filter holds each sample's command over the interval to the next
/// ([`ActuatorModel::drive_in_place`]). Where the log holds the helm longer than the helm
/// holds itself (a logger writing it once a second, or a reader's grid holding a 1 Hz
/// signal at 10 Hz) the thrust in between is not the one held, and [`Drive::held_force_var`]
/// says by how much. What tells the log's hold from the helm's: a logger holds every
/// drive's command alike, so even the shortest hold of all of them lasts some samples. A
/// helm that changes from one sample to the next at times (a DP's pulses, a lever moved),
/// on any drive, is logged as often as it changes (a drive pulsing in and out of neutral
/// holds itself for a while, its neighbour's command does not), unless the rows come more
/// slowly than the drive answers; one whose shortest hold is longer than [`HELD_MAX_S`] (a
/// throttle set and left) holds itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldCommand {
    pub since_change_s: f64,
    pub change_sq_n2: f64,
    /// infinite until a hold between two changes has been seen (the time before the first
    /// change is the log's start, not a hold)
    pub shortest_hold_s: f64,
    /// how many changes there have been (at most [`HOLDS_TO_TRUST`])
    pub changes: u32,
}

impl Default for HeldCommand {
    fn default() -> Self {
        HeldCommand {
            since_change_s: 0.0,
            change_sq_n2: 0.0,
            shortest_hold_s: f64::INFINITY,
            changes: 0,
        }
    }
}

/// The time over which [`HeldCommand`] averages a command's changes, s.
pub const HELD_CHANGE_TIME_S: f64 = 60.0;
/// The time over which the shortest hold of a command is remembered, s (it relaxes by a
/// factor e in this time): a logger's hold is the same all day, while a helm that holds
/// itself (drives pulsing in and out of neutral together) does so for a while.
pub const HOLD_MEMORY_S: f64 = 300.0;
/// How many changes of the helm's commands, all drives together, before the shortest hold
/// is taken as the log's: at the start of a hold a DP may pulse every drive's gear for a
/// second before its throttles move from one sample to the next.
pub const HOLDS_TO_TRUST: u32 = 10;
/// The longest hold taken as the log's, s: loggers write a helm once a second or faster,
/// and the readers hold a signal for up to 2 s (docs/readers.md); a helm held longer than
/// that at every change was held by its helmsman.
pub const HELD_MAX_S: f64 = 2.0;

impl HeldCommand {
    /// One sample's command `cmd_n`, `prev_n` the one held before it, `dt_s` after it.
    #[inline]
    fn record(&mut self, cmd_n: f64, prev_n: f64, dt_s: f64) {
        self.since_change_s += dt_s.max(0.0);
        if cmd_n == prev_n {
            return;
        }
        let (change, hold) = (cmd_n - prev_n, self.since_change_s);
        self.since_change_s = 0.0;
        self.changes = (self.changes + 1).min(HOLDS_TO_TRUST);
        if self.changes == 1 {
            return;
        }
        if self.shortest_hold_s.is_infinite() {
            (self.change_sq_n2, self.shortest_hold_s) = (change * change, hold);
        } else {
            let a = (hold / HELD_CHANGE_TIME_S).min(1.0);
            self.change_sq_n2 += a * (change * change - self.change_sq_n2);
            let relaxed = self.shortest_hold_s * (hold / HOLD_MEMORY_S).exp();
            self.shortest_hold_s = relaxed.min(hold);
        }
    }

    /// The variance of the integral over one hold of the thrust's departure from the held
    /// command, N^2 s^2 (see [`Drive::held_force_var`]); `lag_s` the drive's time constant (0: none), `dt_s`
    /// the log's interval at this sample, `hold` the shortest hold of all the drives'
    /// commands ([`ActuatorModel::drive_in_place`]). The hold counts when it spans three
    /// samples or more (2.5 of this interval, for a jittery clock: the log held the helm), or
    /// when it is as long as the drive's lag or longer (rows that come more slowly than the
    /// drive answers: what the helm did between them shows in the thrust). A helm that
    /// changes from one sample to the next, on rows faster than the drive's lag (the
    /// simulator's 10 Hz, a lag of 0.5-1 s), is logged as the drive can follow it: none.
    #[inline]
    fn hold_var_n2s2(&self, lag_s: f64, dt_s: f64, hold: f64) -> f64 {
        if hold > HELD_MAX_S || (hold <= 2.5 * dt_s && hold < lag_s) {
            return 0.0;
        }
        // the share of a hold's variation the drive's lag lets through
        let through = hold / (hold + lag_s.max(0.0));
        through * self.change_sq_n2 * hold * hold / 3.0
    }
}

impl ActuatorState {
    /// Restarts the mean of the model's sensitivities: the next sample's alone, then the
    /// mean from there. A Kalman filter calls it while its weather is let walk its prior's
    /// width (the adaptation): its estimate then rests on the thrust since, not on the
    /// thrust of the minute before, and so does the thrust map's share of its sigma.
    pub fn restart_model_mean(&mut self) {
        self.model_elapsed_s = 0.0;
    }
}

impl Default for ActuatorState {
    fn default() -> Self {
        ActuatorState {
            thrust_n: [0.0; MAX_THRUSTERS],
            commanded_n: [0.0; MAX_THRUSTERS],
            started: false,
            model_sensitivity_ne: [[0.0; 2]; MAX_PARAMS],
            model_elapsed_s: 0.0,
            held: [HeldCommand::default(); MAX_THRUSTERS],
        }
    }
}

impl ActuatorModel {
    pub fn new(vessel: &Vessel, gain_free: bool) -> Self {
        let mut thrusters: [Option<ThrusterSpec>; MAX_THRUSTERS] = Default::default();
        for (slot, t) in thrusters.iter_mut().zip(&vessel.thrusters) {
            // the uncertainty resolved once here, not on every sample
            let mut thruster = t.clone();
            thruster.uncertainty = Some(t.uncertainty().into());
            *slot = Some(ThrusterSpec { thruster });
        }
        ActuatorModel {
            thrusters,
            n: vessel.thrusters.len().min(MAX_THRUSTERS),
            gain_free,
            // a vessel is checked when its model is made (`Model::new`); one that never was
            // (a bare actuator model) falls back to independent parameters
            correlation: correlation_matrix(vessel).ok().flatten(),
        }
    }

    fn spec(&self, i: usize) -> &Thruster {
        &self.thrusters[i]
            .as_ref()
            .expect("thruster within n")
            .thruster
    }

    /// Thrust the sample's command asks for, or None when a needed signal is missing.
    fn commanded(&self, i: usize, s: &Sample) -> Option<f64> {
        let t = self.spec(i);
        if t.map.uses_throttle() {
            let (kappa, gear) = (s.throttle[i], s.gear[i]);
            if !(kappa.is_finite() && gear.is_finite()) {
                return None;
            }
            if self.gain_free {
                return Some(gear.signum() * kappa * (gear != 0.0) as i32 as f64);
            }
            let cmd = ThrusterCommand {
                throttle: kappa,
                gear: gear.round().clamp(-1.0, 1.0) as i8,
                ..ThrusterCommand::default()
            };
            Some(t.thrust_from_command(&cmd))
        } else {
            let n = s.shaft_rpm[i];
            if !n.is_finite() {
                return None;
            }
            if self.gain_free {
                return Some(n.signum() * n * n);
            }
            let cmd = ThrusterCommand {
                shaft_rpm: n,
                ..ThrusterCommand::default()
            };
            Some(t.thrust_from_command(&cmd))
        }
    }

    /// Advances the thrust lag over `dt_s` and returns tau = [X, Y, N] in the body frame at the
    /// sample, or None (state unchanged) when a helm signal is missing.
    ///
    /// The lag is stepped exactly with the previous command held over the interval:
    /// `T_k = T_cmd,k-1 + (T_k-1 - T_cmd,k-1) exp(-dt / T_lag)`.
    pub fn tau(
        &self,
        state: &ActuatorState,
        s: &Sample,
        dt_s: f64,
    ) -> Option<(ActuatorState, [f64; 3])> {
        self.drive(state, s, dt_s).map(|(st, d)| (st, d.tau))
    }

    /// [`Self::tau`] with each thruster's part of it ([`Drive`]).
    pub fn drive(
        &self,
        state: &ActuatorState,
        s: &Sample,
        dt_s: f64,
    ) -> Option<(ActuatorState, Drive)> {
        let mut next = *state;
        self.drive_in_place(&mut next, s, dt_s)
            .map(|drive| (next, drive))
    }

    /// [`Self::drive`] on the state in place (the state is most of a kilobyte, and the
    /// filters step once per sample): None, the state untouched, when a helm signal is
    /// missing.
    #[inline]
    pub fn drive_in_place(
        &self,
        state: &mut ActuatorState,
        s: &Sample,
        dt_s: f64,
    ) -> Option<Drive> {
        let mut drive = Drive::default();
        let mut cmd = [0.0; MAX_THRUSTERS];
        for (i, c) in cmd.iter_mut().enumerate().take(self.n) {
            *c = self.commanded(i, s)?;
            if !matches!(self.spec(i).mount, Mount::Fixed { .. }) && !s.angle_rad[i].is_finite() {
                return None;
            }
        }
        let mut tau = [0.0; 3];
        let started = state.started;
        self.average_sensitivities(state, s, dt_s);
        // the log's hold of the helm: the shortest of the drives' shortest holds (one logger
        // holds them all; a drive whose command changes from one sample to the next says the
        // helm is logged as often as it changes)
        let mut log_hold_s = f64::INFINITY;
        if started && !self.gain_free {
            let mut changes = 0;
            for (i, c) in cmd.iter().enumerate().take(self.n) {
                let held = &mut state.held[i];
                held.record(*c, state.commanded_n[i], dt_s);
                log_hold_s = log_hold_s.min(held.shortest_hold_s);
                changes += held.changes;
            }
            if changes < HOLDS_TO_TRUST {
                log_hold_s = f64::INFINITY;
            }
        }
        for (i, c) in cmd.iter().enumerate().take(self.n) {
            let t = self.spec(i);
            let dir = t.thrust_direction_rad(s.angle_rad[i]);
            if log_hold_s.is_finite() {
                let lag_s = if t.rpm_source == crate::thruster::RpmSource::Measured {
                    0.0
                } else {
                    t.time_constant_s
                };
                // the same error on every sample of the hold: times the samples it spans, so
                // that the filter does not average it down as if each sample's were its own
                let q = state.held[i].hold_var_n2s2(lag_s, dt_s, log_hold_s)
                    * (log_hold_s / dt_s.max(1e-3));
                if q > 0.0 {
                    let d = t.tau(1.0, dir);
                    for (r, row) in drive.held_force_var.iter_mut().enumerate() {
                        for (k, v) in row.iter_mut().enumerate() {
                            *v += q * d[r] * d[k];
                        }
                    }
                }
            }
            let thrust = if !started {
                *c
            } else if self.gain_free {
                // the gain-free variant has no thrust dynamics: the throttle as logged
                *c
            } else if t.rpm_source == crate::thruster::RpmSource::Measured {
                // a measured shaft speed carries the shaft's lag already
                *c
            } else {
                let a = (-dt_s.max(0.0) / t.time_constant_s).exp();
                state.commanded_n[i] + (state.thrust_n[i] - state.commanded_n[i]) * a
            };
            state.thrust_n[i] = thrust;
            state.commanded_n[i] = *c;
            let ti = t.tau(thrust, dir);
            tau[0] += ti[0];
            tau[1] += ti[1];
            tau[2] += ti[2];
            drive.each[i] = ti;
        }
        state.started = true;
        drive.tau = tau;
        Some(drive)
    }
}

/// The variance a held helm adds to a velocity measurement's innovation, [u, v, r]: the
/// diagonal of `M⁻¹ V M⁻ᵀ`, `V` the thrust's unmodelled integral over a hold
/// ([`Drive::held_force_var`]). Zeros when `V` is.
#[inline]
pub fn held_velocity_var(m_inv: &nalgebra::Matrix3<f64>, v: &[[f64; 3]; 3]) -> [f64; 3] {
    if v.iter().flatten().all(|x| *x == 0.0) {
        return [0.0; 3];
    }
    let vm = nalgebra::Matrix3::from_fn(|r, c| v[r][c]);
    let w = m_inv * vm * m_inv.transpose();
    [w[(0, 0)], w[(1, 1)], w[(2, 2)]]
}

/// The actuator force in the body frame, [X, Y, N]: in all, and each thruster's part.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Drive {
    pub tau: [f64; 3],
    pub each: [[f64; 3]; MAX_THRUSTERS],
    /// The variance of the actuator force's unmodelled integral over a hold of the helm, body
    /// frame [X, Y, N], N^2 s^2 (N^2 m^2 s^2 for the moment). Per thruster, from how its
    /// command changes ([`HeldCommand`]): a command that changes by `Δ` after being held `T`
    /// may have moved anywhere between, and the integral over the hold of the thrust it
    /// leaves unmodelled has a variance of about `E[Δ²] T² / 3` (a straight ramp from one
    /// value to the next gives `/ 4`, a DP's pulses, a new value every 0.1 s, about
    /// `/ 2.2`: a unit test measures it within a factor 2 for both kinds), times
    /// `T / (T + τ_d)` for the drive's own lag (τ_d its time constant), and times the
    /// samples a hold spans (`T / dt`: the error is the same on each of them). The filters
    /// take it as noise of their velocity measurements ([`held_velocity_var`]): a velocity
    /// predicted over a held helm is off by `M⁻¹` times that integral, and for a helm that
    /// does not wander off for good the error does not build up from hold to hold (taken as
    /// process noise, a density `E[Δ²] T / 3`, it grew without bound and left a thesis-boat
    /// hold `unobservable` for its whole five minutes, 19° off). Zero where the log holds the
    /// helm no longer than the helm holds itself, on rows faster than the drive answers (the
    /// simulator's 10 Hz); rows once a second get it. The drives' departures are taken as
    /// independent.
    pub held_force_var: [[f64; 3]; 3],
}

impl ActuatorModel {
    /// Adds this sample's sensitivities of the actuator force (NED, per parameter, scaled by
    /// the parameter's 1-sigma) to their running mean over [`MODEL_WINDOW_S`]: a plain mean
    /// until that much time has passed, an exponential one after. A sample without heading
    /// leaves the mean as it is.
    ///
    /// A thrust map's error is systematic: it does not average out over a window, and an
    /// estimate of the weather force made from the mean actuator force is off by the mean
    /// sensitivity times the parameter's error (thesis eq. 4.1 averaged). Linearised:
    /// `delta tau_NE = R(psi) sum_i d_i dT_i + T_i d_i' d_alpha_i` with d_i the thrust
    /// direction in the body and d_i' its derivative by the angle.
    fn average_sensitivities(&self, next: &mut ActuatorState, s: &Sample, dt_s: f64) {
        if self.gain_free || !s.heading_rad.is_finite() {
            return;
        }
        let w = if !next.started {
            1.0
        } else {
            next.model_elapsed_s += dt_s.max(0.0);
            if next.model_elapsed_s <= 0.0 {
                return;
            } else if next.model_elapsed_s < MODEL_WINDOW_S {
                dt_s.max(0.0) / next.model_elapsed_s
            } else {
                1.0 - (-dt_s.max(0.0) / MODEL_WINDOW_S).exp()
            }
        };
        let (sp, cp) = s.heading_rad.sin_cos();
        for i in 0..self.n {
            let t = self.spec(i);
            let cmd = ThrusterCommand {
                throttle: s.throttle[i],
                gear: s.gear[i].round().clamp(-1.0, 1.0) as i8,
                shaft_rpm: s.shaft_rpm[i],
                angle_rad: s.angle_rad[i],
            };
            let d_t = t.thrust_sensitivities_n(&cmd);
            let beta = t.thrust_direction_rad(s.angle_rad[i]);
            let (sb, cb) = beta.sin_cos();
            let angle_n = t.thrust_from_command(&cmd) * t.uncertainty().angle_rad;
            let mut body = [[0.0; 2]; PARAMS_PER_THRUSTER];
            for (k, dk) in d_t.iter().enumerate() {
                body[k] = [cb * dk, sb * dk];
            }
            body[4] = [-sb * angle_n, cb * angle_n];
            for (k, b) in body.iter().enumerate() {
                let ne = [cp * b[0] - sp * b[1], sp * b[0] + cp * b[1]];
                let m = &mut next.model_sensitivity_ne[i * PARAMS_PER_THRUSTER + k];
                m[0] += w * (ne[0] - m[0]);
                m[1] += w * (ne[1] - m[1]);
            }
        }
    }

    /// Covariance (NED, N^2) of the mean actuator force that the thrust map's uncertainty
    /// gives: `sum_pq R_pq g_p g_q^T` over the parameters' mean sensitivities g_p and their
    /// correlation R (the vessel's `uncertainty_correlation`; without one the parameters are
    /// independent, `sum_p g_p g_p^T`). Every method adds it to the covariance of its own
    /// force estimate, so near-cancelling drives (a small net force from large opposed
    /// thrusts) show a wide sigma rather than a confident wrong direction, unless the vessel
    /// knows how their errors go together.
    pub fn model_cov(&self, state: &ActuatorState) -> [[f64; 2]; 2] {
        self.model_cov_without_gains(state, 0)
    }

    /// [`Self::model_cov`] without the gains of the first `n_learnt` thrusters: those a
    /// filter estimates as thrust scales, whose uncertainty is then in its own covariance.
    pub fn model_cov_without_gains(&self, state: &ActuatorState, n_learnt: usize) -> [[f64; 2]; 2] {
        let np = self.n * PARAMS_PER_THRUSTER;
        let kept = |p: usize| {
            !(p.is_multiple_of(PARAMS_PER_THRUSTER) && p / PARAMS_PER_THRUSTER < n_learnt)
        };
        let g = &state.model_sensitivity_ne;
        let mut c = [[0.0; 2]; 2];
        let mut add = |r: f64, a: &[f64; 2], b: &[f64; 2]| {
            c[0][0] += r * a[0] * b[0];
            c[0][1] += r * a[0] * b[1];
            c[1][1] += r * a[1] * b[1];
        };
        // each parameter with itself, then the correlated pairs (both orders: R symmetric)
        for p in (0..np).filter(|&p| kept(p)) {
            add(1.0, &g[p], &g[p]);
        }
        if let Some(r) = &self.correlation {
            for a in 0..r.n {
                for b in (0..r.n).filter(|&b| b != a) {
                    let (p, q) = (r.index[a], r.index[b]);
                    if p < np && q < np && kept(p) && kept(q) {
                        add(r.matrix[a][b], &g[p], &g[q]);
                    }
                }
            }
        }
        c[1][0] = c[0][1];
        c
    }
}

/// The sum of two 2x2 covariances.
#[inline]
pub fn plus(a: [[f64; 2]; 2], b: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    [
        [a[0][0] + b[0][0], a[0][1] + b[0][1]],
        [a[1][0] + b[1][0], a[1][1] + b[1][1]],
    ]
}

/// Sliding-window means of a 2-D signal by blocks, with the batch-means uncertainty.
///
/// Samples are weighted by their time step, so irregular sampling uses the timestamps. The
/// window holds the last `blocks` complete blocks of `block_s` seconds plus the current one;
/// the variance of the mean is estimated from the scatter of the complete blocks' means
/// (batch means: blocks longer than the signal's correlation time are nearly independent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockMeans {
    sums: [[f64; 2]; MAX_BLOCKS],
    weights: [f64; MAX_BLOCKS],
    count: usize,
    head: usize,
    cur: [f64; 2],
    cur_w: f64,
}

/// Most blocks a window can hold.
pub const MAX_BLOCKS: usize = 16;

impl Default for BlockMeans {
    fn default() -> Self {
        BlockMeans {
            sums: [[0.0; 2]; MAX_BLOCKS],
            weights: [0.0; MAX_BLOCKS],
            count: 0,
            head: 0,
            cur: [0.0; 2],
            cur_w: 0.0,
        }
    }
}

impl BlockMeans {
    /// Adds `value` held for `dt_s`; closes the current block when it reaches `block_s`.
    #[inline]
    pub fn push(&mut self, value: [f64; 2], dt_s: f64, block_s: f64, blocks: usize) {
        self.cur[0] += value[0] * dt_s;
        self.cur[1] += value[1] * dt_s;
        self.cur_w += dt_s;
        if self.cur_w >= block_s * (1.0 - 1e-9) {
            self.sums[self.head] = self.cur;
            self.weights[self.head] = self.cur_w;
            self.head = (self.head + 1) % blocks;
            self.count = (self.count + 1).min(blocks);
            self.cur = [0.0; 2];
            self.cur_w = 0.0;
        }
    }

    /// Number of complete blocks in the window.
    pub fn complete(&self) -> usize {
        self.count
    }

    /// The window's mean and the covariance of that mean, or None before any data.
    pub fn mean_cov(&self, blocks: usize) -> Option<([f64; 2], [[f64; 2]; 2])> {
        let mut s = self.cur;
        let mut w = self.cur_w;
        for b in 0..self.count.min(blocks) {
            s[0] += self.sums[b][0];
            s[1] += self.sums[b][1];
            w += self.weights[b];
        }
        if w <= 0.0 {
            return None;
        }
        let mean = [s[0] / w, s[1] / w];
        let k = self.count.min(blocks);
        let mut cov = [[f64::MAX, 0.0], [0.0, f64::MAX]];
        if k >= 2 {
            let mut c = [[0.0; 2]; 2];
            for b in 0..k {
                let m = [
                    self.sums[b][0] / self.weights[b],
                    self.sums[b][1] / self.weights[b],
                ];
                let d = [m[0] - mean[0], m[1] - mean[1]];
                c[0][0] += d[0] * d[0];
                c[0][1] += d[0] * d[1];
                c[1][1] += d[1] * d[1];
            }
            let scale = 1.0 / ((k - 1) as f64 * k as f64);
            cov = [
                [c[0][0] * scale, c[0][1] * scale],
                [c[0][1] * scale, c[1][1] * scale],
            ];
        }
        Some((mean, cov))
    }
}

/// An interval without any sample longer than this, s, is a gap (a logger stopped, a
/// connection lost): the methods restart their motion states from the next sample and keep
/// what they know of the weather, rather than predicting the motion open loop across it.
pub const GAP_S: f64 = 5.0;

/// Longest interval a method integrates over, s. A longer gap (a logger restarted, a clock
/// set while live) is predicted over as this long: by then the state is as uncertain as a
/// step's prediction can make it, and the work per sample stays bounded.
pub const MAX_GAP_S: f64 = 60.0;

/// Time step since the previous sample; the first sample and a step backwards give 0, a gap
/// longer than [`MAX_GAP_S`] gives [`MAX_GAP_S`].
#[inline]
pub fn time_step(prev_time_s: f64, time_s: f64) -> f64 {
    if prev_time_s.is_finite() && time_s > prev_time_s {
        (time_s - prev_time_s).min(MAX_GAP_S)
    } else {
        0.0
    }
}

/// The common start of a step: the time since the previous sample and the actuator force
/// with its new lag state; None when the sample lacks what the method needs (`measured` is
/// false, or a helm signal is NaN), in which case the method returns [`held`].
#[inline]
pub fn prepare(
    actuators: &ActuatorModel,
    state: &ActuatorState,
    prev_time_s: f64,
    s: &Sample,
    measured: bool,
) -> Option<(f64, ActuatorState, [f64; 3])> {
    if !measured {
        return None;
    }
    let dt = time_step(prev_time_s, s.time_s);
    let (act, tau) = actuators.tau(state, s, dt)?;
    Some((dt, act, tau))
}

/// The previous estimate, marked as skipped: what a method says for a sample it cannot use.
#[inline]
pub fn held(last: &Estimate) -> Estimate {
    Estimate {
        skipped: true,
        ..*last
    }
}

/// Number of equal sub-steps of at most `max_step_s` (with a little slack, so that a 10 Hz
/// log whose time steps come out as 0.1000000001 s is not stepped twice).
#[inline]
pub fn substeps(dt_s: f64, max_step_s: f64) -> usize {
    ((dt_s / max_step_s) - 1e-6).ceil().max(1.0) as usize
}

/// Vessel-scaled settings shared by the methods' default rules.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Scale {
    /// Smallest force whose direction is reported as meaningful, N.
    pub min_force_n: f64,
}

impl Scale {
    /// 0.5 % of the vessel's summed largest thrust ahead.
    pub fn of(vessel: &Vessel) -> Self {
        let total: f64 = vessel
            .thrusters
            .iter()
            .map(|t| t.max_thrust_ahead_n())
            .sum();
        Scale {
            min_force_n: 0.005 * total,
        }
    }
}

/// Any of the methods, for callers that choose one by name (the bindings, the CLI).
#[derive(Debug, Clone)]
pub enum AnyMethod {
    Baseline(baseline::Baseline),
    PassiveObserver(passive_observer::PassiveObserver),
    DisturbanceVelocity(disturbance_velocity::DisturbanceVelocity),
    Arx(arx::Arx),
    Kalman(kalman::Kalman),
    EnvironmentKalman(kalman_environment::EnvironmentKalman),
    ThrustScaleKalman(kalman_environment::ThrustScaleKalman),
}

/// The state of [`AnyMethod`].
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // one state per estimator, made once: no box, no heap
pub enum AnyState {
    Baseline(baseline::BaselineState),
    PassiveObserver(passive_observer::PassiveObserverState),
    DisturbanceVelocity(disturbance_velocity::DisturbanceVelocityState),
    Arx(arx::ArxState),
    Kalman(kalman::KalmanState),
    EnvironmentKalman(kalman_environment::EnvironmentKalmanState),
    ThrustScaleKalman(kalman_environment::ThrustScaleKalmanState),
}

impl Method for AnyMethod {
    type State = AnyState;

    fn init(&self) -> AnyState {
        match self {
            AnyMethod::Baseline(m) => AnyState::Baseline(m.init()),
            AnyMethod::PassiveObserver(m) => AnyState::PassiveObserver(m.init()),
            AnyMethod::DisturbanceVelocity(m) => AnyState::DisturbanceVelocity(m.init()),
            AnyMethod::Arx(m) => AnyState::Arx(m.init()),
            AnyMethod::Kalman(m) => AnyState::Kalman(m.init()),
            AnyMethod::EnvironmentKalman(m) => AnyState::EnvironmentKalman(m.init()),
            AnyMethod::ThrustScaleKalman(m) => AnyState::ThrustScaleKalman(m.init()),
        }
    }

    fn step(&self, state: &AnyState, s: &Sample) -> (AnyState, Estimate) {
        match (self, state) {
            (AnyMethod::Baseline(m), AnyState::Baseline(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::Baseline(n), e)
            }
            (AnyMethod::PassiveObserver(m), AnyState::PassiveObserver(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::PassiveObserver(n), e)
            }
            (AnyMethod::DisturbanceVelocity(m), AnyState::DisturbanceVelocity(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::DisturbanceVelocity(n), e)
            }
            (AnyMethod::Arx(m), AnyState::Arx(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::Arx(n), e)
            }
            (AnyMethod::Kalman(m), AnyState::Kalman(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::Kalman(n), e)
            }
            (AnyMethod::EnvironmentKalman(m), AnyState::EnvironmentKalman(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::EnvironmentKalman(n), e)
            }
            (AnyMethod::ThrustScaleKalman(m), AnyState::ThrustScaleKalman(st)) => {
                let (n, e) = m.step(st, s);
                (AnyState::ThrustScaleKalman(n), e)
            }
            _ => unreachable!("a state always belongs to its own method"),
        }
    }

    #[inline]
    fn update(&self, state: &mut AnyState, s: &Sample) -> Estimate {
        match (self, state) {
            (AnyMethod::Baseline(m), AnyState::Baseline(st)) => m.update(st, s),
            (AnyMethod::PassiveObserver(m), AnyState::PassiveObserver(st)) => m.update(st, s),
            (AnyMethod::DisturbanceVelocity(m), AnyState::DisturbanceVelocity(st)) => {
                m.update(st, s)
            }
            (AnyMethod::Arx(m), AnyState::Arx(st)) => m.update(st, s),
            (AnyMethod::Kalman(m), AnyState::Kalman(st)) => m.update(st, s),
            (AnyMethod::EnvironmentKalman(m), AnyState::EnvironmentKalman(st)) => m.update(st, s),
            (AnyMethod::ThrustScaleKalman(m), AnyState::ThrustScaleKalman(st)) => m.update(st, s),
            _ => unreachable!("a state always belongs to its own method"),
        }
    }
}

/// A method chosen by name, with optional RLS smoothing: the form the bindings build.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodConfig {
    /// `baseline`, `baseline-gain-free`, `passive-observer`, `disturbance-velocity`, `arx`,
    /// `kalman` (its weather model from `kalman.weather_model`, default the environment
    /// model), `kalman-ned` (the NED-bias filter, whatever the settings say)
    pub name: String,
    /// RLS forgetting factor per second (thesis §4.5); none = no smoothing
    #[serde(default)]
    pub rls_lambda_per_s: Option<f64>,
    /// the ARX model, for `arx`
    #[serde(default)]
    pub arx: Option<arx::ArxModel>,
    /// noise settings of `kalman` (defaults: [`kalman::KalmanSettings::default`])
    #[serde(default)]
    pub kalman: Option<kalman::KalmanSettings>,
    /// run the model check beside a method without innovations ([`Pipeline::check`]); a
    /// caller that runs `kalman` with the same settings on the same samples may turn it off
    /// and take that filter's doubt instead (the same filter: the same result)
    #[serde(default = "yes")]
    pub model_check: bool,
}

fn yes() -> bool {
    true
}

/// The method names [`Pipeline::new`] knows.
pub const METHOD_NAMES: [&str; 7] = [
    "baseline",
    "baseline-gain-free",
    "passive-observer",
    "disturbance-velocity",
    "arx",
    "kalman",
    "kalman-ned",
];

/// A method, its optional smoother, and for the methods without innovations of their own
/// the model check: the environment Kalman filter run beside them on the same samples,
/// whose misfit ([`Status::ModelDoubt`]) says when the data contradict the shared model.
#[derive(Debug, Clone)]
pub struct Pipeline {
    pub method: AnyMethod,
    pub smoother: Option<rls::RlsSmoother>,
    pub check: Option<kalman_environment::EnvironmentKalman>,
    /// the vessel's GNSS antenna, body frame, m: each sample is referred to the origin
    /// ([`Sample::at_origin`]) before any method sees it
    pub antenna_m: [f64; 2],
}

impl Pipeline {
    pub fn new(cfg: &MethodConfig, vessel: &Vessel) -> Result<Self, crate::CoreError> {
        crate::model::Model::new(vessel.clone())?; // the vessel's physics, thruster count
        let st = cfg.kalman.unwrap_or_default();
        let method = match cfg.name.as_str() {
            "baseline" => AnyMethod::Baseline(baseline::Baseline::new(vessel, false)),
            "baseline-gain-free" => AnyMethod::Baseline(baseline::Baseline::new(vessel, true)),
            "passive-observer" => {
                AnyMethod::PassiveObserver(passive_observer::PassiveObserver::new(vessel)?)
            }
            "disturbance-velocity" => AnyMethod::DisturbanceVelocity(
                disturbance_velocity::DisturbanceVelocity::new(vessel)?,
            ),
            "arx" => {
                let model = cfg.arx.clone().ok_or_else(|| {
                    crate::CoreError::invalid(
                        "method arx",
                        "no ARX model",
                        "an ARX model file for the vessel",
                    )
                })?;
                AnyMethod::Arx(arx::Arx::new(vessel, model)?)
            }
            "kalman" | "kalman-ned" => {
                let mut st = st;
                if cfg.name == "kalman-ned" {
                    st.weather_model = kalman::WeatherModel::NedBias;
                }
                match st.weather_model {
                    kalman::WeatherModel::Environment if st.environment.thrust_scales => {
                        AnyMethod::ThrustScaleKalman(
                            kalman_environment::ThrustScaleKalman::with_settings(vessel, &st)?,
                        )
                    }
                    kalman::WeatherModel::Environment => AnyMethod::EnvironmentKalman(
                        kalman_environment::EnvironmentKalman::with_settings(vessel, &st)?,
                    ),
                    kalman::WeatherModel::NedBias => {
                        AnyMethod::Kalman(kalman::Kalman::with_settings(vessel, &st)?)
                    }
                }
            }
            other => {
                return Err(crate::CoreError::invalid(
                    "method",
                    other,
                    format!("one of {}", METHOD_NAMES.join(", ")),
                ));
            }
        };
        let smoother = match cfg.rls_lambda_per_s {
            None => None,
            Some(l) if l > 0.0 && l < 1.0 => Some(rls::RlsSmoother { lambda_per_s: l }),
            Some(l) => {
                return Err(crate::CoreError::invalid(
                    "rls_lambda_per_s",
                    l,
                    "a forgetting factor in (0, 1)",
                ))
            }
        };
        let has_innovations = matches!(
            method,
            AnyMethod::Kalman(_)
                | AnyMethod::EnvironmentKalman(_)
                | AnyMethod::ThrustScaleKalman(_)
        );
        let check = if has_innovations
            || !cfg.model_check
            || st.model_doubt_z.is_nan()
            || st.model_doubt_z <= 0.0
        {
            None
        } else {
            let mut check_st = st;
            check_st.weather_model = kalman::WeatherModel::Environment;
            check_st.environment.wind_sensor = false;
            check_st.environment.thrust_scales = false;
            Some(kalman_environment::EnvironmentKalman::with_settings(
                vessel, &check_st,
            )?)
        };
        Ok(Pipeline {
            method,
            smoother,
            check,
            antenna_m: vessel.gnss_antenna_m,
        })
    }
}

impl Pipeline {
    /// The thrust scales the method has learnt, per thruster `[s_i, sigma_i]`, from its
    /// state; None for a method without them (`kalman.environment.thrust_scales`).
    pub fn thrust_scales(
        &self,
        state: &<Self as Method>::State,
    ) -> Option<[[f64; 2]; crate::MAX_THRUSTERS]> {
        match (&self.method, &state.0) {
            (AnyMethod::ThrustScaleKalman(m), AnyState::ThrustScaleKalman(st)) => {
                Some(m.thrust_scales(st))
            }
            _ => None,
        }
    }

    /// The lumped force (NED, where it pushes, N) the environment model predicts on the boat
    /// at rest at `heading_rad`, from the method's own weather states, or from the model
    /// check's (the environment filter run beside a method without them); None before either
    /// has started, or with neither.
    pub fn lumped_ne_at(
        &self,
        state: &<Self as Method>::State,
        heading_rad: f64,
    ) -> Option<[f64; 2]> {
        match (&self.method, &state.0) {
            (AnyMethod::EnvironmentKalman(m), AnyState::EnvironmentKalman(st))
                if st.clock.started =>
            {
                return Some(m.lumped_ne_at(&st.x, heading_rad));
            }
            (AnyMethod::ThrustScaleKalman(m), AnyState::ThrustScaleKalman(st))
                if st.clock.started =>
            {
                return Some(m.lumped_ne_at(&st.x, heading_rad));
            }
            _ => {}
        }
        match (&self.check, &state.2) {
            (Some(m), Some(st)) if st.clock.started => Some(m.lumped_ne_at(&st.x, heading_rad)),
            _ => None,
        }
    }
}

impl Method for Pipeline {
    type State = (
        AnyState,
        rls::RlsSmootherState,
        Option<kalman_environment::EnvironmentKalmanState>,
    );

    fn init(&self) -> Self::State {
        (
            self.method.init(),
            rls::RlsSmootherState::default(),
            self.check.as_ref().map(|c| c.init()),
        )
    }

    fn step(&self, state: &Self::State, s: &Sample) -> (Self::State, Estimate) {
        let mut next = state.clone();
        let est = self.update(&mut next, s);
        (next, est)
    }

    #[inline]
    fn update(&self, state: &mut Self::State, s: &Sample) -> Estimate {
        let s = &s.at_origin(self.antenna_m);
        let mut est = self.method.update(&mut state.0, s);
        if let (Some(check), Some(cs)) = (&self.check, state.2.as_mut()) {
            let c = check.update(cs, s);
            est.misfit = c.misfit;
            est = with_doubt(est, c.status == Status::ModelDoubt);
        }
        match &self.smoother {
            Some(sm) => {
                let (st, out) = sm.smooth(&state.1, &est, s);
                state.1 = st;
                out
            }
            None => est,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The variance of the thrust a held log leaves unmodelled, integrated over a hold,
    /// measured: a drive (lag `lag_s`) follows a helm that takes a new value every `helm_s`
    /// (`walk`: a small step, else a DP's random pulse); the log's rows come every 0.1 s and
    /// hold the helm as it was every `log_s` (a reader's grid). Returns (measured,
    /// [`HeldCommand`]'s), N^2 s^2: the measured one is the variance of the integral, over
    /// each hold, of the difference between the drive's thrust and the one a filter models
    /// from the log.
    fn densities(helm_s: f64, log_s: f64, lag_s: f64, seed: u64, walk: bool) -> (f64, f64) {
        densities_on_rows(helm_s, log_s, lag_s, seed, walk, 0.1)
    }

    /// [`densities`] with the log's rows every `row_s`.
    fn densities_on_rows(
        helm_s: f64,
        log_s: f64,
        lag_s: f64,
        seed: u64,
        walk: bool,
        row_s: f64,
    ) -> (f64, f64) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let dt = 0.01;
        let every = |t: f64| (t / dt).round() as usize;
        let (helm_every, log_every, row_every) = (every(helm_s), every(log_s), every(row_s));
        let a = (-dt / lag_s).exp();
        let (mut helm, mut logged, mut row, mut thrust, mut model) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut held = HeldCommand::default();
        let (mut integral, mut sums) = (0.0, Vec::new());
        for k in 0..(4000.0 / dt) as usize {
            if k % helm_every == 0 {
                helm = if walk {
                    // a helm that wanders: small steps, pulled weakly back to zero
                    0.99 * helm + 100.0 * rng.random_range(-1.0..1.0)
                } else {
                    1000.0 * rng.random_range(-1.0..1.0)
                };
            }
            if k % log_every == 0 {
                if k > 0 {
                    sums.push(integral);
                }
                integral = 0.0;
                logged = helm;
            }
            if k % row_every == 0 {
                // a row of the log: the filter holds its command until the next
                if k > 0 {
                    held.record(logged, row, row_s);
                }
                row = logged;
            }
            thrust = helm + (thrust - helm) * a;
            model = row + (model - row) * a;
            integral += (thrust - model) * dt;
        }
        let n = sums.len() as f64;
        let mean = sums.iter().sum::<f64>() / n;
        let var = sums.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        (var, held.hold_var_n2s2(lag_s, row_s, held.shortest_hold_s))
    }

    #[test]
    fn a_held_helms_variance_is_the_thrust_it_leaves_unmodelled() {
        // rows every 0.1 s; a helm of new values every 0.1 s through a 0.5 s lag, held by the
        // log for 1 s or 0.5 s, and one that wanders in small steps, held for 1 s or 1.9 s:
        // the variance from the command's changes is within a factor 2 of the measured one
        // (0.87-1.38 of it for the pulses, 0.94-1.88 for the wandering helm, 3 seeds);
        // logged as often as it changes there is none, and none is modelled
        for seed in 0..3 {
            for (log_s, walk) in [(1.0, false), (0.5, false), (1.0, true), (1.9, true)] {
                let (measured, modelled) = densities(0.1, log_s, 0.5, seed, walk);
                let ratio = modelled / measured;
                assert!(
                    (0.5..2.0).contains(&ratio),
                    "log every {log_s} s (walk {walk}): modelled {modelled:.0}, measured {measured:.0}"
                );
            }
            let (exact, none) = densities(0.1, 0.1, 0.5, seed, false);
            assert!(exact < 1e-9, "logged at the helm's rate: {exact}");
            assert_eq!(none, 0.0);
            // rows themselves once a second, slower than the drive's 0.5 s lag: within a
            // factor 2 as well (0.87-1.38)
            let (measured, modelled) = densities_on_rows(0.1, 1.0, 0.5, seed, false, 1.0);
            let ratio = modelled / measured;
            assert!(
                (0.5..2.0).contains(&ratio),
                "rows at 1 s: {modelled:.0}, {measured:.0}"
            );
        }
    }

    #[test]
    fn a_helm_that_holds_itself_is_not_taken_for_a_logs_hold() {
        // a DP's pulses with a neutral spell of 0.6 s now and then, and a throttle set and
        // left for 30 s at a time: each changes from one row to the next at times, or holds
        // longer than a logger would, so the log is taken to hold none of it
        let (mut pulses, mut set) = (HeldCommand::default(), HeldCommand::default());
        let (mut prev_p, mut prev_s) = (0.0, 0.0);
        for k in 1..6000usize {
            let p = if k % 50 < 6 {
                0.0
            } else {
                200.0 + (k % 7) as f64 * 50.0
            };
            pulses.record(p, prev_p, 0.1);
            prev_p = p;
            let c = 1000.0 * ((k / 300) % 3) as f64;
            set.record(c, prev_s, 0.1);
            prev_s = c;
        }
        assert_eq!(pulses.hold_var_n2s2(0.5, 0.1, pulses.shortest_hold_s), 0.0);
        assert_eq!(set.hold_var_n2s2(0.5, 0.1, set.shortest_hold_s), 0.0);
        assert!(set.shortest_hold_s > HELD_MAX_S);
    }

    /// The held helm's variance of the thesis boat's drives after `n` samples at 0.1 s, the helm's
    /// throttles from `port(k)` and `stbd(k)` (both ahead, wheel amidships).
    fn thesis_held_var(n: usize, port: impl Fn(usize) -> f64, stbd: impl Fn(usize) -> f64) -> f64 {
        let vessel: Vessel =
            serde_json::from_str(include_str!("../../tests/data/vessel-thesis-30ft.json")).unwrap();
        let model = ActuatorModel::new(&vessel, false);
        let mut state = ActuatorState::default();
        let mut last = 0.0;
        for k in 0..n {
            let mut s = Sample {
                time_s: k as f64 * 0.1,
                ..Sample::default()
            };
            (s.throttle[0], s.throttle[1]) = (port(k), stbd(k));
            (s.gear[0], s.gear[1]) = (1.0, 1.0);
            (s.angle_rad[0], s.angle_rad[1]) = (0.0, 0.0);
            let drive = model
                .drive_in_place(&mut state, &s, if k == 0 { 0.0 } else { 0.1 })
                .unwrap();
            last = drive.held_force_var[1][1] + drive.held_force_var[0][0];
        }
        last
    }

    #[test]
    fn one_drive_logged_at_the_helms_rate_says_the_log_holds_no_helm() {
        // both throttles held for 1 s by the log: a variance; the same port throttle with the
        // starboard one changing at every sample (a drive that holds itself between pulses
        // beside one that does not): none
        let pulse = |k: usize| 0.2 + 0.1 * ((k / 10 * 7) % 5) as f64;
        let busy = |k: usize| 0.2 + 0.05 * ((k * 3) % 4) as f64;
        assert!(thesis_held_var(600, pulse, pulse) > 0.0);
        assert_eq!(thesis_held_var(600, pulse, busy), 0.0);
    }
}
