//! The station-keeping simulator: fixed-step RK4 of the model with thruster dynamics,
//! weather, sensors, the controller and the allocation, writing a log with its truth.
//!
//! Order within step k (time t_k = k dt):
//! 1. every 0.1 s (`WEATHER_PERIOD_S`) the weather processes advance; they are held in
//!    between (their time constants are seconds to minutes);
//! 2. sensors due at t_k measure the true state;
//! 3. when the controller is due, it acts on the latest measurements, the allocation turns
//!    its demand into thrust and direction, and the command map into helm commands
//!    (throttle and gear, or shaft speed; steering or azimuth angle);
//! 4. drive angles slew towards their commands within rate and steering limits;
//! 5. a log row is written when due (measurements, helm signals, truth at t_k);
//! 6. one RK4 step advances eta, nu and every thruster's thrust lag.
//!
//! The step is [`Simulator::step`] (pure: a state in, the next state and the row out; its
//! in-place form [`Simulator::update`] is what [`run`] loops over), its parameters in
//! [`Simulator`] and everything a run changes in [`SimState`], as the estimators keep theirs.
//! A logged step gives a [`Row`]; the log's columns are one table ([`COLUMN_GROUPS`]:
//! name, unit, meaning and how the row gives it), which writes the log and which
//! docs/log-format.md lists (a test keeps the two equal).
//!
//! After the run, `true_weather_from_deg` is the direction the lumped horizontal
//! environmental force (NED) comes from after a centred moving average over
//! `truth_window_s` (60 s by default), shrinking at the ends of the log.
use crate::allocation::Allocator;
use crate::angle::{compass_deg, from_direction_rad};
use crate::controller::{self, ControllerConfig, ControllerParams, ControllerState, Measured};
use crate::error::CoreError;
use crate::model::{rk4_step, to_earth, Model, State, StepInput, Vessel, WeatherInput};
use crate::sensors::{Channel, Noise, Sensors};
use crate::thruster::{Mount, Thruster, ThrusterCommand};
use crate::weather::{Weather, WeatherState};
use crate::MAX_THRUSTERS;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Deserialize;

/// A setpoint that takes effect at `time_s` (position NED, heading).
#[derive(Debug, Clone, Copy)]
pub struct Setpoint {
    pub time_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub heading_rad: f64,
}

/// Helm commands from `time_s` on, one per thruster, in the vessel's order.
#[derive(Debug, Clone)]
pub struct Segment {
    pub time_s: f64,
    pub commands: Vec<CommandSpec>,
}

/// One thruster's command in an open-loop segment; unused fields are zero.
#[derive(Debug, Clone, Copy, Default)]
pub struct CommandSpec {
    pub throttle: f64,
    pub gear: i8,
    pub shaft_rpm: f64,
    pub angle_rad: f64,
}

/// What drives the thrusters.
#[derive(Debug, Clone)]
pub enum Control {
    StationKeeping {
        controller: ControllerConfig,
        setpoints: Vec<Setpoint>,
    },
    OpenLoop {
        segments: Vec<Segment>,
    },
}

/// Initial pose and velocity (NED position, heading, body velocities).
///
/// The scenario file's `[initial]` table is generated from this struct ([`crate::schema`]).
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, schemars::JsonSchema, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// north of the origin, m
    pub north_m: f64,
    /// east of the origin, m
    pub east_m: f64,
    /// heading, clockwise from true north
    pub heading_rad: f64,
    /// surge velocity, m/s
    pub u_mps: f64,
    /// sway velocity, m/s
    pub v_mps: f64,
    /// yaw rate
    pub r_radps: f64,
}

/// A scenario in the simulator's form (SI, radians): what [`crate::scenario::ScenarioSpec`],
/// the scenario file's form, resolves into (the controller's settings for the vessel, the
/// setpoints with every value carried, the helm commands in thruster order, the generic
/// sensor channels).
#[derive(Debug, Clone)]
pub struct Scenario {
    /// the run's name
    pub name: String,
    pub vessel: Vessel,
    pub weather: Weather,
    pub control: Control,
    pub sensors: Sensors,
    /// initial pose and velocity
    pub initial: Initial,
    /// simulated time, s
    pub duration_s: f64,
    /// integration step, s (at most 0.5)
    pub dt_s: f64,
    /// seed of the weather's and the sensors' random generators
    pub seed: u64,
    /// window of the centred moving average that makes `true_weather_from_deg`, s
    pub truth_window_s: f64,
    /// an estimator in the loop, whose force the station keeper may feed forward and whose
    /// direction it may turn the bow into; none = off
    pub in_loop: Option<InLoop>,
}

/// The feed-forward gain that leaves the least expected residual force for an estimate whose
/// direction error is Gaussian with standard deviation `sigma_rad` (and whose size is right):
/// `E|F - g F^|^2 = F^2 (1 - 2 g E[cos e] + g^2)` is least at `g = E[cos e] = exp(-sigma^2/2)`.
/// A wide sigma feeds forward less of a force, not none of it: 0.87 at 30 deg, 0.70 at
/// 48 deg, 0.29 at 90 deg (where a full gain would leave more than no feed-forward at all).
pub fn feed_forward_shrinkage(sigma_rad: f64) -> f64 {
    (-0.5 * sigma_rad * sigma_rad).exp()
}

/// Share of the feed-forward gain given to an estimate in `model-doubt` ([`InLoop`]).
pub const MODEL_DOUBT_WEIGHT: f64 = 0.5;

/// Feed-forward of the estimated weather force (issue 12). The estimator runs on every log
/// row, on exactly what the row holds (the measurements and helm signals a boat logs, never
/// the truth), so its `est_*` columns equal an offline run over the log; the station keeper
/// subtracts `gain x` its force (in the body frame) from its demand at each control step,
/// the integral keeping what remains. The gain follows the estimate's status and sigma: the
/// sigma's [`feed_forward_shrinkage`] while it is `ok`, or `unobservable` by its sigma alone
/// (its force at least the vessel's smallest meaningful one), ramped from 1 at
/// `full_below_rad` to 0 at `none_above_rad`, and 0 otherwise (converging, or a force too
/// small to have a direction); it moves by at most `gain_rate_per_s` per second, so a
/// flickering status does not jerk the demand. An estimate in `model-doubt` is fed forward at
/// [`MODEL_DOUBT_WEIGHT`] of that gain: the data contradict the model, yet most doubt comes
/// while the filter follows a change of the weather, when feeding it forward helps most;
/// half of it keeps most of that help and halves what a wrong one costs (the integral takes
/// the rest). The weather-optimal heading ([`WeatherHeading`]) has its own gate.
#[derive(Debug, Clone)]
pub struct InLoop {
    pub method: crate::estimators::MethodConfig,
    /// feed the estimated force forward (false: the estimate only logged, or steering)
    pub feed_forward: bool,
    pub full_below_rad: f64,
    pub none_above_rad: f64,
    pub gain_rate_per_s: f64,
    /// fault injection for tests and demonstrations: the estimated force is turned by this
    /// (clockwise) before it is fed forward; 0 in use
    pub error_rad: f64,
    /// weather-optimal heading: the heading setpoint follows the estimate; none = fixed
    pub heading: Option<WeatherHeading>,
    /// a reference, not an estimator: feed forward the simulator's own environmental force
    /// on the hull at rest ([`exact_reference_force`]: X, Y and N, at each control step,
    /// gusts and wave oscillation included) in place of
    /// the estimate, at full gain; what perfect knowledge of the weather would give. The
    /// estimate is still run and logged. Never available on a boat.
    pub exact_disturbance: bool,
    /// that force through an exponential mean in NED over this time, s (0 = none)
    pub exact_smoothing_s: f64,
    /// the boat as the estimator knows it (a calibrated or identified description, with its
    /// uncertainty): its model of the thrust map, the hull and the windage; none = the
    /// simulated vessel itself. Same thrusters, mounts and map kinds, in the same order.
    pub vessel: Option<Vessel>,
}

impl InLoop {
    /// The vessel the in-loop estimator is built on: its own, or the simulated one.
    pub fn estimator_vessel<'a>(&'a self, simulated: &'a Vessel) -> &'a Vessel {
        self.vessel.as_ref().unwrap_or(simulated)
    }
}

/// Weather-optimal heading (issue 12, after Fossen & Strand 2001): the heading setpoint turns
/// the bow (`offset_rad` 0) or the stern (pi) into where the estimated weather comes from. It
/// follows an estimate with sigma at or below `max_sigma_rad` that is `ok`, or `unobservable`
/// by its sigma alone (its force above the vessel's smallest meaningful one: drives that push
/// against each other beam-on give a wide sigma, which narrows once the bow comes round), or
/// in `model-doubt` at [`MODEL_DOUBT_WEIGHT`] of the rate; it starts turning when
/// the target is off by more than `dead_band_rad` and keeps turning until within a quarter of
/// it (hysteresis), at no more than `rate_radps`, and it follows the estimate's direction
/// smoothed over `smoothing_s`, so it does not chase gusts nor its own turns. Within
/// `least_thrust_span_rad` of that direction it takes the heading at which the environment
/// model predicts the least summed thrust, when that saves more than [`LEAST_THRUST_MARGIN`]
/// (a hull that lies bow-on to the current with the wind abeam may hold with less than
/// one bow into their resultant). The position setpoint is still held.
#[derive(Debug, Clone, Copy)]
pub struct WeatherHeading {
    pub offset_rad: f64,
    pub dead_band_rad: f64,
    pub rate_radps: f64,
    pub max_sigma_rad: f64,
    /// the estimated direction is followed through an exponential mean of its unit vector
    /// over this time, s: the estimate moves a few degrees while the boat itself turns, and
    /// following it at once closes a loop (heading, estimate, heading) that cycles
    pub smoothing_s: f64,
    /// half the span around bow-into-the-weather searched for the heading the model says
    /// needs the least thrust ([`crate::advice::Advisor::least_thrust`] on the environment
    /// model's force at each heading); 0 = bow into the weather alone (Fossen & Strand's
    /// equilibrium)
    pub least_thrust_span_rad: f64,
}

/// The exact feed-forward reference's force (body X, Y, N): the simulator's own weather on
/// the hull *at rest* at its heading, gusts and wave oscillation included. The force of the
/// current on a moving hull, `d(nu) - d(nu - nu_c)`, also holds the damping of the boat's
/// own motion through the water (for quadratic damping nearly all of it near rest): fed
/// forward at the true velocity it cancelled that damping as well and loosened the hold. At
/// rest it is the weather's force alone, what the estimators estimate.
pub fn exact_reference_force(
    model: &Model,
    cos_psi: f64,
    sin_psi: f64,
    w: &WeatherInput,
) -> [f64; 3] {
    let env = model.env_forces(cos_psi, sin_psi, &[0.0; 3], w);
    core::array::from_fn(|j| env.wind[j] + env.wave[j] + env.current[j])
}

/// How often the weather-optimal heading's least-thrust search runs, s.
pub const LEAST_THRUST_EVERY_S: f64 = 5.0;
/// The predicted saving a least-thrust heading must offer over bow-into-the-weather before
/// the setpoint leaves it (a share of the thrust there): the prediction rests on the split
/// between current and wind, which the data leave open until the boat has turned.
pub const LEAST_THRUST_MARGIN: f64 = 0.05;

/// A simulated log: named columns of equal length.
#[derive(Debug, Clone, PartialEq)]
pub struct SimLog {
    pub names: Vec<String>,
    pub columns: Vec<Vec<f64>>,
}

impl SimLog {
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, |c| c.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The log as the estimators take it, sample by sample: what a boat has (measured
    /// position, heading, velocity, yaw rate and each thruster's helm signals, in the
    /// vessel's order), never the truth. None when a column the vessel needs is missing.
    pub fn samples(&self, vessel: &Vessel) -> Option<Vec<crate::estimators::Sample>> {
        let col = |n: &str| self.column(n);
        let (t, n, e, h) = (
            col("time_s")?,
            col("north_m")?,
            col("east_m")?,
            col("heading_deg")?,
        );
        let (u, v, r) = (col("u_mps")?, col("v_mps")?, col("r_dps")?);
        let mut helm = Vec::with_capacity(vessel.thrusters.len());
        for th in &vessel.thrusters {
            let signal = |name: &str| col(&format!("{}_{name}", th.id));
            let (throttle, gear, rpm) = if th.map.uses_throttle() {
                (Some(signal("throttle_pct")?), Some(signal("gear")?), None)
            } else {
                (None, None, Some(signal("shaft_rpm")?))
            };
            let angle = match th.mount {
                Mount::Steerable { .. } => Some(signal("steering_deg")?),
                Mount::Azimuth { .. } => Some(signal("azimuth_deg")?),
                Mount::Fixed { .. } => None,
            };
            helm.push((throttle, gear, rpm, angle));
        }
        let out = (0..self.len())
            .map(|k| {
                let mut s = crate::estimators::Sample {
                    time_s: t[k],
                    north_m: n[k],
                    east_m: e[k],
                    heading_rad: h[k].to_radians(),
                    u_mps: u[k],
                    v_mps: v[k],
                    r_radps: r[k].to_radians(),
                    ..Default::default()
                };
                for (i, (thr, gear, rpm, angle)) in helm.iter().enumerate() {
                    s.throttle[i] = thr.map_or(0.0, |c| c[k] / 100.0);
                    s.gear[i] = gear.map_or(0.0, |c| c[k]);
                    s.shaft_rpm[i] = rpm.map_or(0.0, |c| c[k]);
                    s.angle_rad[i] = angle.map_or(0.0, |c| c[k].to_radians());
                }
                s
            })
            .collect();
        Some(out)
    }
}

/// Update interval of the weather processes, seconds.
pub const WEATHER_PERIOD_S: f64 = 0.1;

/// A clock that is due every `period` steps, starting with step 0 (no division per step).
#[derive(Debug, Clone, Copy)]
struct Every {
    period: usize,
    left: usize,
}

impl Every {
    fn new(period: usize) -> Self {
        Every { period, left: 0 }
    }

    /// Called once per step: true on steps 0, period, 2 period, ...
    #[inline]
    fn due(&mut self) -> bool {
        if self.left == 0 {
            self.left = self.period - 1;
            true
        } else {
            self.left -= 1;
            false
        }
    }
}

/// Every step count that rates imply, checked to divide the integration step.
fn steps_per(field: &str, rate_hz: f64, dt_s: f64) -> Result<usize, CoreError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(CoreError::invalid(field, rate_hz, "a positive rate in Hz"));
    }
    let k = 1.0 / (rate_hz * dt_s);
    let kr = k.round();
    if kr < 1.0 || (k - kr).abs() > 1e-6 * kr {
        return Err(CoreError::invalid(
            field,
            rate_hz,
            format!("a rate whose period is a whole number of integration steps of {dt_s} s"),
        ));
    }
    Ok(kr as usize)
}

/// What the simulator knows at a logged step, by name: the log's columns read it through
/// [`COLUMNS`]. Angles in radians, as inside the core; the table converts to the log's units.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub time_s: f64,
    /// the measurements taken at this step (NaN where the sensor was not due): north m,
    /// east m, u m/s, v m/s, heading rad, yaw rate rad/s
    pub measured: [f64; 6],
    /// each thruster's helm command and its drive's angle (after the slew limit)
    pub cmd: [ThrusterCommand; MAX_THRUSTERS],
    pub angle_rad: [f64; MAX_THRUSTERS],
    pub setpoint: [f64; 3],
    pub demand: [f64; 3],
    pub saturated: bool,
    /// the in-loop estimate's columns ([`FEED_FORWARD_GROUP`]), NaN without one
    pub est: [f64; 7],
    /// the true state, the actuator force and the weather's forces (body: wind, wave,
    /// current, their sum) and the weather's own numbers
    pub truth: State,
    pub tau: [f64; 3],
    pub env: [[f64; 3]; 4],
    pub heading_cs: (f64, f64),
    pub weather: [f64; 6],
}

/// Which thrusters a per-thruster column belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Has {
    /// every thruster
    All,
    /// a throttle map (with its gear)
    Throttle,
    /// a shaft-speed map
    Rpm,
    Steering,
    Azimuth,
}

/// One of the log's columns (docs/log-format.md): its name (per thruster: after `<id>_`, or
/// with `true_<id>_` before `suffix`), unit, meaning, and how a [`Row`] gives it.
pub struct Column {
    pub name: &'static str,
    pub unit: &'static str,
    pub doc: &'static str,
    /// None: the boat's or the run's; Some: one per thruster that has it
    pub per_thruster: Option<Has>,
    pub get: fn(&Row, &Thruster, usize) -> f64,
}

/// The columns of a group, in order; a simulated log is the groups in the order of
/// [`COLUMN_GROUPS`] (the feed-forward group only with an estimator in the loop).
pub type Group = &'static [Column];

fn deg_or_nan(rad: f64) -> f64 {
    if rad.is_finite() {
        compass_deg(rad)
    } else {
        f64::NAN
    }
}
// The boat's columns that the in-loop estimator reads back ([`boat_sample`]), by name.
fn heading_deg(r: &Row, _: &Thruster, _: usize) -> f64 {
    deg_or_nan(r.measured[4])
}
fn r_dps(r: &Row, _: &Thruster, _: usize) -> f64 {
    r.measured[5].to_degrees()
}
fn throttle_pct(r: &Row, _: &Thruster, i: usize) -> f64 {
    100.0 * r.cmd[i].throttle
}
fn gear(r: &Row, _: &Thruster, i: usize) -> f64 {
    r.cmd[i].gear as f64
}
fn angle_deg(r: &Row, _: &Thruster, i: usize) -> f64 {
    r.angle_rad[i].to_degrees()
}
fn helm_rpm(r: &Row, th: &Thruster, i: usize) -> f64 {
    if th.rpm_source == crate::thruster::RpmSource::Measured {
        // the shaft speed the produced thrust needs: what a tachometer reads
        th.command_from_thrust(r.truth.thrust_n[i], 0.0).shaft_rpm
    } else {
        r.cmd[i].shaft_rpm
    }
}
fn env_ne(r: &Row, k: usize) -> (f64, f64) {
    let (co, s) = r.heading_cs;
    to_earth(co, s, r.env[k][0], r.env[k][1])
}

macro_rules! col {
    ($name:expr, $unit:expr, $doc:expr, $get:expr) => {
        Column {
            name: $name,
            unit: $unit,
            doc: $doc,
            per_thruster: None,
            get: $get,
        }
    };
    ($name:expr, $unit:expr, $doc:expr, $has:expr, $get:expr) => {
        Column {
            name: $name,
            unit: $unit,
            doc: $doc,
            per_thruster: Some($has),
            get: $get,
        }
    };
}

macro_rules! source_cols {
    ($src:literal, $k:expr) => {
        [
            col!(
                concat!("true_", $src, "_x_n"),
                "N",
                concat!("force of ", $src, ", body x"),
                |r, _, _| r.env[$k][0]
            ),
            col!(
                concat!("true_", $src, "_y_n"),
                "N",
                concat!("force of ", $src, ", body y"),
                |r, _, _| r.env[$k][1]
            ),
            col!(
                concat!("true_", $src, "_n_nm"),
                "N m",
                concat!("yaw moment of ", $src),
                |r, _, _| r.env[$k][2]
            ),
            col!(
                concat!("true_", $src, "_north_n"),
                "N",
                concat!("force of ", $src, ", north"),
                |r, _, _| env_ne(r, $k).0
            ),
            col!(
                concat!("true_", $src, "_east_n"),
                "N",
                concat!("force of ", $src, ", east"),
                |r, _, _| env_ne(r, $k).1
            ),
        ]
    };
}

/// What a boat has: the measurements and the helm signals.
pub const BOAT_COLUMNS: Group = &[
    col!("time_s", "s", "sample time; need not be evenly spaced in real logs", |r, _, _| r.time_s),
    col!("north_m", "m", "GNSS position north, in the local NED frame (of the antenna: the vessel's `gnss_antenna_m`)", |r, _, _| r.measured[0]),
    col!("east_m", "m", "GNSS position east, in the local NED frame", |r, _, _| r.measured[1]),
    col!("heading_deg", "deg", "compass heading, true, [0, 360)", heading_deg),
    col!("u_mps", "m/s", "surge velocity over ground (GNSS velocity and heading; the antenna's)", |r, _, _| r.measured[2]),
    col!("v_mps", "m/s", "sway velocity over ground", |r, _, _| r.measured[3]),
    col!("r_dps", "deg/s", "yaw rate, if the boat has a rate sensor", r_dps),
    col!("throttle_pct", "%", "throttle of drive `<id>` (linear thrust map, or a throttle table), 0-100", Has::Throttle, throttle_pct),
    col!("gear", "-", "−1 astern, 0 neutral, +1 ahead (int8)", Has::Throttle, gear),
    col!("shaft_rpm", "rpm", "signed shaft speed (quadratic thrust map, or a shaft-speed table): the command, or with `rpm_source = \"measured\"` what a tachometer reads", Has::Rpm, helm_rpm),
    col!("steering_deg", "deg", "measured steering angle of a steerable drive (rudder convention; after its rate limit)", Has::Steering, angle_deg),
    col!("azimuth_deg", "deg", "azimuth angle (= thrust direction)", Has::Azimuth, angle_deg),
];

/// The station keeper's setpoint and demand.
pub const CONTROL_COLUMNS: Group = &[
    col!("setpoint_north_m", "m", "the station keeper's setpoint, north (NaN when it is off)", |r, _, _| r.setpoint[0]),
    col!("setpoint_east_m", "m", "the setpoint, east", |r, _, _| r.setpoint[1]),
    col!("setpoint_heading_deg", "deg", "the setpoint's heading", |r, _, _| deg_or_nan(r.setpoint[2])),
    col!("demand_x_n", "N", "the station keeper's force demand to the allocation, body x (a real log may carry its DP controller's: map them in a CSV mapping; estimates then report `demand_from_deg` beside theirs)", |r, _, _| r.demand[0]),
    col!("demand_y_n", "N", "its force demand, body y", |r, _, _| r.demand[1]),
    col!("demand_n_nm", "N m", "its yaw moment demand", |r, _, _| r.demand[2]),
    col!("alloc_saturated", "0/1", "the allocation could not give the demand (int8)", |r, _, _| if r.saturated { 1.0 } else { 0.0 }),
];

/// The in-loop estimator and the feed-forward ([`InLoop`]).
pub const FEED_FORWARD_GROUP: Group = &[
    col!("est_weather_from_deg", "deg", "with `[controller] feed_forward`: the in-loop estimator's weather direction, from this row's measurements and helm signals (equal to an offline run over the log)", |r, _, _| r.est[0]),
    col!("est_force_n", "N", "its force", |r, _, _| r.est[1]),
    col!("est_sigma_deg", "deg", "its 1-sigma direction uncertainty", |r, _, _| r.est[2]),
    col!("est_status", "0/1/2/3", "its status: converging, ok, unobservable, model-doubt (int8)", |r, _, _| r.est[3]),
    col!("ff_gain", "0..1", "the share of that force fed forward (status and σ gated, rate limited)", |r, _, _| r.est[4]),
    col!("ff_north_n", "N", "the force fed forward (gain times the estimate), north; the demand counteracts it", |r, _, _| r.est[5]),
    col!("ff_east_n", "N", "the force fed forward, east", |r, _, _| r.est[6]),
];

/// The truth of the motion and the actuators.
pub const TRUTH_COLUMNS: Group = &[
    col!("true_north_m", "m", "true position north", |r, _, _| r
        .truth
        .eta[0]),
    col!("true_east_m", "m", "true position east", |r, _, _| r
        .truth
        .eta[1]),
    col!("true_heading_deg", "deg", "true heading", |r, _, _| {
        compass_deg(r.truth.eta[2])
    }),
    col!(
        "true_u_mps",
        "m/s",
        "true surge velocity over ground",
        |r, _, _| r.truth.nu[0]
    ),
    col!(
        "true_v_mps",
        "m/s",
        "true sway velocity over ground",
        |r, _, _| r.truth.nu[1]
    ),
    col!("true_r_dps", "deg/s", "true yaw rate", |r, _, _| r.truth.nu
        [2]
    .to_degrees()),
    col!(
        "thrust_n",
        "N",
        "thrust each thruster produces (after its lag)",
        Has::All,
        |r, _, i| r.truth.thrust_n[i]
    ),
    col!(
        "true_tau_x_n",
        "N",
        "actuator force τ, body x",
        |r, _, _| r.tau[0]
    ),
    col!("true_tau_y_n", "N", "actuator force, body y", |r, _, _| r
        .tau[1]),
    col!("true_tau_n_nm", "N m", "actuator yaw moment", |r, _, _| r
        .tau[2]),
];

/// The weather's forces, by source (wind, wave, current, and `env` their sum).
pub const SOURCE_COLUMNS: [Column; 20] = {
    let [a, b, c, d, e] = source_cols!("wind", 0);
    let [f, g, h, i, j] = source_cols!("wave", 1);
    let [k, l, m, n, o] = source_cols!("current", 2);
    let [p, q, r, s, t] = source_cols!("env", 3);
    [a, b, c, d, e, f, g, h, i, j, k, l, m, n, o, p, q, r, s, t]
};

/// The weather's own numbers, and the truth filled after the run.
pub const WEATHER_COLUMNS: Group = &[
    col!("true_wind_speed_mps", "m/s", "wind at the instant (with gusts)", |r, _, _| r.weather[0]),
    col!("true_wind_from_deg", "deg", "where the wind comes from", |r, _, _| compass_deg(r.weather[1])),
    col!("true_current_speed_mps", "m/s", "current at the instant", |r, _, _| r.weather[2]),
    col!("true_current_to_deg", "deg", "where the current sets to (its set)", |r, _, _| compass_deg(r.weather[3])),
    col!("true_wave_force_n", "N", "second-order wave drift force, head-sea size (the hull feels its sway part `wave_drift_abeam_ratio` times: `true_wave_*` above)", |r, _, _| r.weather[4]),
    col!("true_wave_from_deg", "deg", "where the waves come from", |r, _, _| compass_deg(r.weather[5])),
    col!("true_weather_from_deg", "deg", "where the lumped horizontal force comes from, after a centred 60 s moving average in NED", |_, _, _| f64::NAN),
    col!("true_weather_force_n", "N", "size of that averaged force", |_, _, _| f64::NAN),
    col!("true_weather_from_10s_deg", "deg", "the same after a centred 10 s average: the sharp truth for transients (a turn of the boat turns the force within seconds); the benchmark scores turns against it", |_, _, _| f64::NAN),
];

/// The groups of a simulated log, in order.
pub const COLUMN_GROUPS: [Group; 6] = [
    BOAT_COLUMNS,
    CONTROL_COLUMNS,
    FEED_FORWARD_GROUP,
    TRUTH_COLUMNS,
    &SOURCE_COLUMNS,
    WEATHER_COLUMNS,
];

/// The groups' columns as markdown table rows, `| name | unit | meaning |`, per-thruster
/// names with `<id>` and the sources' with their own names: what docs/log-format.md lists
/// (the test `log_columns_doc` keeps the two equal).
pub fn columns_markdown(groups: &[Group]) -> String {
    let mut out = String::from("| column | unit | meaning |\n|---|---|---|\n");
    for g in groups {
        for c in g.iter() {
            let name = match c.per_thruster {
                None => c.name.to_string(),
                Some(Has::All) => format!("true_<id>_{}", c.name),
                Some(_) => format!("<id>_{}", c.name),
            };
            out.push_str(&format!("| `{name}` | {} | {} |\n", c.unit, c.doc));
        }
    }
    out
}

fn has(th: &Thruster, h: Has) -> bool {
    match h {
        Has::All => true,
        Has::Throttle => th.map.uses_throttle(),
        Has::Rpm => !th.map.uses_throttle(),
        Has::Steering => matches!(th.mount, Mount::Steerable { .. }),
        Has::Azimuth => matches!(th.mount, Mount::Azimuth { .. }),
    }
}

/// A column's name in a log of this vessel (per thruster `<id>_name`, or `true_<id>_name`
/// for the truth's per-thruster columns).
fn column_name(c: &Column, th: Option<&Thruster>) -> String {
    match th {
        None => c.name.to_string(),
        Some(t) if c.per_thruster == Some(Has::All) => format!("true_{}_{}", t.id, c.name),
        Some(t) => format!("{}_{}", t.id, c.name),
    }
}

/// Every column of a simulated log of this vessel, in order: (name, column, thruster index).
/// A group's per-thruster columns go thruster by thruster (each thruster's in the group's
/// order), where they stand in the group.
pub fn log_columns(vessel: &Vessel, in_loop: bool) -> Vec<(String, &'static Column, usize)> {
    let mut out = Vec::new();
    for group in COLUMN_GROUPS {
        if !in_loop && std::ptr::eq(group, FEED_FORWARD_GROUP) {
            continue;
        }
        let mut k = 0;
        while k < group.len() {
            if group[k].per_thruster.is_none() {
                out.push((column_name(&group[k], None), &group[k], 0));
                k += 1;
                continue;
            }
            // a run of per-thruster columns: thruster by thruster
            let end = (k..group.len())
                .find(|&j| group[j].per_thruster.is_none())
                .unwrap_or(group.len());
            for (i, th) in vessel.thrusters.iter().enumerate() {
                for c in &group[k..end] {
                    if has(th, c.per_thruster.expect("per thruster")) {
                        out.push((column_name(c, Some(th)), c, i));
                    }
                }
            }
            k = end;
        }
    }
    out
}

/// Largest [X, Y, N] the allocation can produce along each axis alone.
fn axis_capacity(model: &Model, alloc: &Allocator) -> [f64; 3] {
    let mut cap = [0.0; 3];
    let big = 1e12;
    for (i, c) in cap.iter_mut().enumerate() {
        let mut demand = [0.0; 3];
        demand[i] = big;
        let a = alloc.allocate(model, &demand, &[0.0; MAX_THRUSTERS]);
        *c = a.achieved[i].abs();
    }
    cap
}

/// Longest run, in integration steps (about 12 days at 20 ms).
pub const MAX_STEPS: usize = 50_000_000;
/// Longest log, in rows (about 55 h at 10 Hz; some 800 MB of columns).
pub const MAX_ROWS: usize = 2_000_000;
/// RK4's real-axis stability limit is 2.78; `dt_s` times the stiffest rate stays below this.
pub const MAX_STIFFNESS: f64 = 2.5;

fn check_scenario(s: &Scenario) -> Result<(), CoreError> {
    let pos = |field: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(CoreError::invalid(field, v, "a positive finite number"))
        }
    };
    pos("duration_s", s.duration_s)?;
    pos("dt_s", s.dt_s)?;
    pos("truth_window_s", s.truth_window_s)?;
    let steps = s.duration_s / s.dt_s;
    if steps > MAX_STEPS as f64 {
        return Err(CoreError::invalid(
            "duration_s",
            s.duration_s,
            format!("at most {MAX_STEPS} steps of dt_s = {} s", s.dt_s),
        ));
    }
    let rows = s.duration_s * s.sensors.log_rate_hz;
    if rows.is_nan() || rows > MAX_ROWS as f64 {
        return Err(CoreError::invalid(
            "duration_s",
            s.duration_s,
            format!(
                "at most {MAX_ROWS} log rows ({:.0} h at sensors.log_rate_hz = {} Hz)",
                MAX_ROWS as f64 / s.sensors.log_rate_hz / 3600.0,
                s.sensors.log_rate_hz
            ),
        ));
    }
    for (i, t) in s.vessel.thrusters.iter().enumerate() {
        if t.time_constant_s < s.dt_s {
            return Err(CoreError::invalid(
                format!("vessel.thrusters[{i}].time_constant_s"),
                t.time_constant_s,
                format!("a thrust lag no shorter than the step dt_s = {} s", s.dt_s),
            ));
        }
    }
    if let Control::OpenLoop { segments } = &s.control {
        for (i, seg) in segments.iter().enumerate() {
            if seg.commands.len() != s.vessel.thrusters.len() {
                return Err(CoreError::invalid(
                    format!("control.segments[{i}].commands"),
                    seg.commands.len(),
                    format!("one command per thruster ({})", s.vessel.thrusters.len()),
                ));
            }
        }
    }
    Ok(())
}

/// Steps of `dt` between log rows and between each channel's samples (gnss, velocity,
/// heading, yaw rate); each channel's rate must divide the log's, so that a sample falls on
/// a row.
fn sensor_steps(sens: &Sensors, dt: f64) -> Result<(usize, [usize; 4]), CoreError> {
    let log_every = steps_per("sensors.log_rate_hz", sens.log_rate_hz, dt)?;
    let named: [(&str, &Channel); 4] = [
        ("sensors.gnss_position.rate_hz", &sens.gnss_position),
        ("sensors.velocity.rate_hz", &sens.velocity),
        ("sensors.heading.rate_hz", &sens.heading),
        ("sensors.yaw_rate.rate_hz", &sens.yaw_rate),
    ];
    let mut every = [0usize; 4];
    for (k, (field, ch)) in named.iter().enumerate() {
        every[k] = steps_per(field, ch.rate_hz, dt)?;
        if every[k] % log_every != 0 {
            return Err(CoreError::invalid(
                *field,
                ch.rate_hz,
                format!(
                    "a rate that divides sensors.log_rate_hz = {} (a whole number of log rows \
                     per sample)",
                    sens.log_rate_hz
                ),
            ));
        }
    }
    Ok((log_every, every))
}

/// Checks a scenario the way [`run`] does, before any work: every parameter, the run's
/// length, and that RK4 at `dt_s` is stable for the vessel (its stiffest rate and its
/// thrust lags). Returns the model ready to step.
pub fn check(scn: &Scenario) -> Result<Model, CoreError> {
    check_scenario(scn)?;
    sensor_steps(&scn.sensors, scn.dt_s)?;
    let model = Model::new(scn.vessel.clone())?;
    let stiff = model.stiffness_per_s() * scn.dt_s;
    if stiff > MAX_STIFFNESS {
        return Err(CoreError::invalid(
            "dt_s",
            scn.dt_s,
            format!(
                "a step below {:.3e} s: the vessel's damping over its mass reaches {:.3e} 1/s, \
                 and RK4 needs dt_s times that below {MAX_STIFFNESS}",
                MAX_STIFFNESS / model.stiffness_per_s(),
                model.stiffness_per_s()
            ),
        ));
    }
    if let Some(f) = &scn.in_loop {
        crate::estimators::Pipeline::new(&f.method, f.estimator_vessel(&scn.vessel))?;
        if let Some(h) = &f.heading {
            for (field, v) in [
                ("heading_dead_band", h.dead_band_rad),
                ("heading_rate", h.rate_radps),
                ("heading_max_sigma", h.max_sigma_rad),
            ] {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(CoreError::invalid(
                        field,
                        v.to_degrees(),
                        "an angle > 0, deg",
                    ));
                }
            }
            if !(h.smoothing_s > 0.0 && h.smoothing_s.is_finite()) {
                return Err(CoreError::invalid(
                    "heading_smoothing_s",
                    h.smoothing_s,
                    "a time > 0, s",
                ));
            }
            if !(h.least_thrust_span_rad >= 0.0 && h.least_thrust_span_rad <= core::f64::consts::PI)
            {
                return Err(CoreError::invalid(
                    "heading_least_thrust_span",
                    h.least_thrust_span_rad.to_degrees(),
                    "an angle from 0 to 180, deg",
                ));
            }
            if !h.offset_rad.is_finite() {
                return Err(CoreError::invalid(
                    "heading_offset",
                    h.offset_rad,
                    "a finite angle, deg",
                ));
            }
        }
        if !(f.full_below_rad >= 0.0 && f.none_above_rad > f.full_below_rad) {
            return Err(CoreError::invalid(
                "feed_forward.none_above",
                f.none_above_rad.to_degrees(),
                "a sigma above full_below's, deg",
            ));
        }
        if !(f.gain_rate_per_s > 0.0 && f.gain_rate_per_s.is_finite()) {
            return Err(CoreError::invalid(
                "feed_forward.gain_rate_per_s",
                f.gain_rate_per_s,
                "a rate > 0 per second",
            ));
        }
        if !f.error_rad.is_finite() {
            return Err(CoreError::invalid(
                "feed_forward.error",
                f.error_rad,
                "a finite angle, deg",
            ));
        }
    }
    Ok(model)
}

/// The simulator's parameters: everything a step reads and none changes (the scenario, the
/// model and its allocation, the clocks' periods, the controller's gains, the in-loop
/// estimator). [`Simulator::update`] is the pure step's in-place form, as the estimators'.
pub struct Simulator<'a> {
    model: Model,
    alloc: Allocator,
    dt: f64,
    n_steps: usize,
    log_every: usize,
    channels: [&'a Channel; 4],
    ctrl: Option<(ControllerParams, usize)>,
    /// the helm's gear logic ([`crate::controller::ControllerConfig::gear_dwell_s`]) and its
    /// mean of the wanted thrust
    gear_dwell_s: f64,
    gear_mean_s: f64,
    setpoints: &'a [Setpoint],
    segments: &'a [Segment],
    in_loop: Option<(&'a InLoop, crate::estimators::Pipeline)>,
    /// the weather-optimal heading's least-thrust search, on the estimator's vessel
    advisor: Option<crate::advice::Advisor>,
    /// the smallest force whose direction means anything ([`crate::estimators::Scale`])
    min_force_n: f64,
}

/// Everything a run changes: the clocks, the random generators, the weather processes, the
/// sensors' noise, the boat's state, the controller's and the in-loop estimator's states.
/// Fixed-size: stepping allocates nothing.
#[derive(Clone)]
pub struct SimState {
    /// the step the next update computes (its time k dt)
    pub k: usize,
    rng_weather: ChaCha8Rng,
    rng_sensors: ChaCha8Rng,
    weather: WeatherState,
    w: crate::weather::WeatherSample,
    weather_clock: Every,
    log_clock: Every,
    sensor_clock: [Every; 4],
    control_clock: Every,
    noise: [Noise; 7],
    /// the true state the integrator advances
    pub x: State,
    cstate: ControllerState,
    meas: Measured,
    sample: [f64; 6],
    cmd: [ThrusterCommand; MAX_THRUSTERS],
    angle: [f64; MAX_THRUSTERS],
    input: StepInput,
    demand: [f64; 3],
    saturated: bool,
    sp_idx: usize,
    seg_idx: usize,
    seg_active: bool,
    setpoint: [f64; 3],
    est_state: Option<<crate::estimators::Pipeline as crate::estimators::Method>::State>,
    ff_gain: f64,
    ff_force_ne: [f64; 2],
    /// the exact reference's mean force (N, E, N m), when it is smoothed
    exact_mean: Option<[f64; 3]>,
    /// the weather-optimal heading setpoint and whether it is turning (hysteresis)
    heading_target: f64,
    heading_turning: bool,
    /// smoothed unit vector of the estimated direction
    heading_mean: [f64; 2],
    /// the least-thrust heading's offset from bow-into-the-weather, and the time of the
    /// next search
    least_offset_rad: f64,
    least_due_s: f64,
    /// per drive the helm's state (its gear logic: [`crate::thruster::Thruster::helm_command`])
    helm: [crate::thruster::HelmState; MAX_THRUSTERS],
}

/// Noise index (north, east, u, v, psi, r) to its sensor channel.
const CHANNEL_OF: [usize; 6] = [0, 0, 1, 1, 2, 3];

impl<'a> Simulator<'a> {
    /// The simulator of a scenario (checked: [`check`]) and its state at t = 0.
    pub fn new(scn: &'a Scenario) -> Result<(Self, SimState), CoreError> {
        let model = check(scn)?;
        let alloc = Allocator::new(&model);
        let dt = scn.dt_s;
        let n_steps = (scn.duration_s / dt).round() as usize;
        let (log_every, every) = sensor_steps(&scn.sensors, dt)?;
        let sens = &scn.sensors;
        let channels = [
            &sens.gnss_position,
            &sens.velocity,
            &sens.heading,
            &sens.yaw_rate,
        ];
        let mut rng_weather = ChaCha8Rng::seed_from_u64(scn.seed);
        rng_weather.set_stream(1);
        let mut rng_sensors = ChaCha8Rng::seed_from_u64(scn.seed);
        rng_sensors.set_stream(2);
        // weather processes (time constants of seconds and more) advance at 10 Hz and are
        // held in between, or every step when the step is longer
        let weather_every = ((WEATHER_PERIOD_S / dt).round() as usize).max(1);
        let mut weather =
            WeatherState::new(scn.weather, weather_every as f64 * dt, &mut rng_weather);
        let w = weather.step(&mut rng_weather);
        let mut noise = [Noise::default(); 7]; // north, east, u, v, psi, r (6 used)
        for (j, nz) in noise.iter_mut().enumerate().take(6) {
            let ch = channels[CHANNEL_OF[j]];
            *nz = Noise::new(ch, every[CHANNEL_OF[j]] as f64 * dt, &mut rng_sensors);
        }
        let (ctrl, setpoints): (Option<(ControllerParams, usize)>, &[Setpoint]) = match &scn.control
        {
            Control::StationKeeping {
                controller,
                setpoints,
            } => {
                let every_c = steps_per("controller.rate_hz", controller.rate_hz, dt)?;
                let cap = axis_capacity(&model, &alloc);
                (
                    Some((
                        ControllerParams::from_model(&model, controller, cap),
                        every_c,
                    )),
                    setpoints.as_slice(),
                )
            }
            Control::OpenLoop { .. } => (None, &[]),
        };
        let segments: &[Segment] = match &scn.control {
            Control::OpenLoop { segments } => segments.as_slice(),
            _ => &[],
        };
        let (gear_dwell_s, gear_mean_s) = match &scn.control {
            Control::StationKeeping { controller, .. } => {
                (controller.gear_dwell_s, controller.gear_mean_s)
            }
            Control::OpenLoop { .. } => (0.0, 0.0),
        };
        // the in-loop estimator: made here, stepped without allocation on every log row
        let in_loop = match &scn.in_loop {
            Some(f) => Some((
                f,
                crate::estimators::Pipeline::new(&f.method, f.estimator_vessel(&model.vessel))?,
            )),
            None => None,
        };
        let est_state = in_loop
            .as_ref()
            .map(|(_, p)| crate::estimators::Method::init(p));
        let advisor = match &scn.in_loop {
            Some(f) if f.heading.is_some_and(|h| h.least_thrust_span_rad > 0.0) => Some(
                crate::advice::Advisor::new(f.estimator_vessel(&model.vessel), 0.0)?,
            ),
            _ => None,
        };
        let init = &scn.initial;
        let x = State {
            eta: [init.north_m, init.east_m, init.heading_rad],
            nu: [init.u_mps, init.v_mps, init.r_radps],
            thrust_n: [0.0; MAX_THRUSTERS],
        };
        let state = SimState {
            k: 0,
            rng_weather,
            rng_sensors,
            weather,
            w,
            weather_clock: Every::new(weather_every),
            log_clock: Every::new(log_every),
            sensor_clock: every.map(Every::new),
            control_clock: Every::new(ctrl.as_ref().map_or(1, |c| c.1)),
            noise,
            x,
            cstate: ControllerState {
                eta_r: x.eta,
                ..ControllerState::default()
            },
            meas: Measured {
                eta: x.eta,
                nu: x.nu,
            },
            sample: [f64::NAN; 6],
            cmd: [ThrusterCommand::default(); MAX_THRUSTERS],
            angle: [0.0; MAX_THRUSTERS], // actual helm angles
            input: StepInput::default(),
            demand: [f64::NAN; 3],
            saturated: false,
            sp_idx: 0,
            seg_idx: 0,
            seg_active: false,
            setpoint: [f64::NAN; 3],
            est_state,
            ff_gain: 0.0,
            ff_force_ne: [0.0; 2],
            exact_mean: None,
            heading_target: scn.initial.heading_rad,
            heading_turning: false,
            heading_mean: [0.0; 2],
            least_offset_rad: 0.0,
            least_due_s: 0.0,
            helm: [crate::thruster::HelmState::default(); MAX_THRUSTERS],
        };
        Ok((
            Simulator {
                model,
                alloc,
                dt,
                n_steps,
                log_every,
                channels,
                ctrl,
                gear_dwell_s,
                gear_mean_s,
                setpoints,
                segments,
                in_loop,
                advisor,
                min_force_n: crate::estimators::Scale::of(
                    scn.in_loop
                        .as_ref()
                        .map_or(&scn.vessel, |f| f.estimator_vessel(&scn.vessel)),
                )
                .min_force_n,
            },
            state,
        ))
    }

    /// How many updates a whole run takes (its steps, the last one logged and not
    /// integrated past the end).
    pub fn updates(&self) -> usize {
        self.n_steps + 1
    }

    /// How many log rows a whole run writes.
    pub fn rows(&self) -> usize {
        self.n_steps / self.log_every + 1
    }

    /// The pure step: the state after step k and the log row of t_k when one is due.
    pub fn step(&self, state: &SimState) -> Result<(SimState, Option<Row>), CoreError> {
        let mut next = state.clone();
        let row = self.update(&mut next)?;
        Ok((next, row))
    }

    /// [`Self::step`] in place (allocation-free): weather, sensors, control, drive angles,
    /// the log row (with the in-loop estimator), then one RK4 step (module docs).
    #[allow(clippy::needless_range_loop)] // i indexes the thrusters and the state's arrays
    pub fn update(&self, st: &mut SimState) -> Result<Option<Row>, CoreError> {
        let (model, alloc, dt) = (&self.model, &self.alloc, self.dt);
        let nt = model.n_thrusters;
        let thrusters = &model.vessel.thrusters;
        let k = st.k;
        let t = k as f64 * dt;
        if st.weather_clock.due() && k > 0 {
            st.w = st.weather.step(&mut st.rng_weather);
        }
        st.input.weather = st.w.input;
        // 2. sensors: the GNSS fix and velocity are the antenna's (`gnss_antenna_m`), a
        // body point at p: [N, E] + R(psi) p and nu + r z x p
        let [ax, ay] = model.vessel.gnss_antenna_m;
        let (sp, cp) = st.x.eta[2].sin_cos();
        let truth = [
            st.x.eta[0] + cp * ax - sp * ay,
            st.x.eta[1] + sp * ax + cp * ay,
            st.x.eta[2],
            st.x.nu[0] - st.x.nu[2] * ay,
            st.x.nu[1] + st.x.nu[2] * ax,
            st.x.nu[2],
        ];
        let truth_order = [0usize, 1, 3, 4, 2, 5]; // noise index -> truth index
        let mut due = [false; 4];
        for (d, clock) in due.iter_mut().zip(st.sensor_clock.iter_mut()) {
            *d = clock.due();
        }
        for j in 0..6 {
            let ch_idx = CHANNEL_OF[j];
            if due[ch_idx] {
                let ch = self.channels[ch_idx];
                let v = st.noise[j].measure(ch, truth[truth_order[j]], &mut st.rng_sensors);
                st.sample[j] = v;
                if v.is_finite() {
                    match j {
                        0 => st.meas.eta[0] = v,
                        1 => st.meas.eta[1] = v,
                        2 => st.meas.nu[0] = v,
                        3 => st.meas.nu[1] = v,
                        4 => st.meas.eta[2] = v,
                        _ => st.meas.nu[2] = v,
                    }
                }
            } else {
                st.sample[j] = f64::NAN;
            }
        }
        if ax != 0.0 || ay != 0.0 {
            // the station keeper refers the antenna's fix and velocity to the origin with its
            // own heading and yaw rate, as a DP system with its lever arm does (the
            // estimators do the same: `Sample::at_origin`)
            let at = crate::estimators::Sample {
                north_m: st.sample[0],
                east_m: st.sample[1],
                heading_rad: st.meas.eta[2],
                u_mps: st.sample[2],
                v_mps: st.sample[3],
                r_radps: st.meas.nu[2],
                ..Default::default()
            }
            .at_origin([ax, ay]);
            if due[CHANNEL_OF[0]] && st.sample[0].is_finite() && st.sample[1].is_finite() {
                st.meas.eta[0] = at.north_m;
                st.meas.eta[1] = at.east_m;
            }
            if due[CHANNEL_OF[2]] && st.sample[2].is_finite() && st.sample[3].is_finite() {
                st.meas.nu[0] = at.u_mps;
                st.meas.nu[1] = at.v_mps;
            }
        }
        // 3. control
        let heading_mode = matches!(&self.in_loop, Some((cfg, _)) if cfg.heading.is_some());
        if let Some((params, every_c)) = &self.ctrl {
            while st.sp_idx < self.setpoints.len() && self.setpoints[st.sp_idx].time_s <= t + 1e-9 {
                let s = &self.setpoints[st.sp_idx];
                st.setpoint = [s.north_m, s.east_m, s.heading_rad];
                st.sp_idx += 1;
                if k == 0 {
                    st.heading_target = s.heading_rad;
                }
            }
            if heading_mode {
                st.setpoint[2] = st.heading_target;
            }
            if st.control_clock.due() && st.setpoint[0].is_finite() {
                let dt_c = *every_c as f64 * dt;
                let (next, mut tau) = controller::step(
                    params,
                    &st.cstate,
                    &st.meas,
                    &st.setpoint,
                    st.saturated,
                    dt_c,
                );
                st.cstate = next;
                if let Some((cfg, _)) = self.in_loop.as_ref().filter(|(c, _)| c.exact_disturbance) {
                    // the reference: the true environmental force on the hull at rest,
                    // cancelled in full (its mean in NED over the smoothing time, when one is
                    // given)
                    let (s, co) = st.x.eta[2].sin_cos();
                    let mut f = exact_reference_force(model, co, s, &st.w.input);
                    if cfg.exact_smoothing_s > 0.0 {
                        let (n, e) = to_earth(co, s, f[0], f[1]);
                        let now = [n, e, f[2]];
                        let a = (dt_c / cfg.exact_smoothing_s).min(1.0);
                        let m = st.exact_mean.get_or_insert(now);
                        for (mj, nj) in m.iter_mut().zip(now) {
                            *mj += a * (nj - *mj);
                        }
                        let (x, y) = crate::model::to_body(co, s, m[0], m[1]);
                        f = [x, y, m[2]];
                    }
                    for (t, fj) in tau.iter_mut().zip(f) {
                        *t -= fj;
                    }
                } else if self.in_loop.is_some() {
                    // the weather's force counteracted: minus its body-frame components
                    let (sp, cp) = st.meas.eta[2].sin_cos();
                    let (fx, fy) = (
                        cp * st.ff_force_ne[0] + sp * st.ff_force_ne[1],
                        -sp * st.ff_force_ne[0] + cp * st.ff_force_ne[1],
                    );
                    tau[0] -= st.ff_gain * fx;
                    tau[1] -= st.ff_gain * fy;
                }
                let mut prev_alpha = [0.0; MAX_THRUSTERS];
                for i in 0..nt {
                    prev_alpha[i] = thrusters[i].thrust_direction_rad(st.cmd[i].angle_rad);
                }
                let a = alloc.allocate(model, &tau, &prev_alpha);
                st.saturated = a.saturated;
                st.demand = tau;
                for i in 0..nt {
                    let th = &thrusters[i];
                    st.cmd[i] = th.helm_command(
                        a.thrust_n[i],
                        th.angle_for_direction(a.alpha_rad[i]),
                        st.cmd[i].gear,
                        &mut st.helm[i],
                        dt_c,
                        self.gear_dwell_s,
                        self.gear_mean_s,
                    );
                    st.input.thrust_cmd_n[i] = th.thrust_from_command(&st.cmd[i]);
                }
            }
        } else {
            while st.seg_idx < self.segments.len() && self.segments[st.seg_idx].time_s <= t + 1e-9 {
                st.seg_idx += 1;
                st.seg_active = true;
            }
            if st.seg_active {
                let seg = &self.segments[st.seg_idx - 1];
                for i in 0..nt {
                    let c = &seg.commands[i];
                    st.cmd[i] = ThrusterCommand {
                        throttle: c.throttle,
                        gear: c.gear,
                        shaft_rpm: c.shaft_rpm,
                        angle_rad: c.angle_rad,
                    };
                    st.input.thrust_cmd_n[i] = thrusters[i].thrust_from_command(&st.cmd[i]);
                }
            }
        }
        // 4. drive angles
        for i in 0..nt {
            let a = thrusters[i].slew_angle(st.angle[i], st.cmd[i].angle_rad, dt);
            if a != st.angle[i] || k == 0 {
                st.input.set_alpha(i, thrusters[i].thrust_direction_rad(a));
            }
            st.angle[i] = a;
        }
        // 5. log row
        let row = if st.log_clock.due() {
            Some(self.log_row(st, t))
        } else {
            None
        };
        st.k += 1;
        if k == self.n_steps {
            return Ok(row);
        }
        // 6. integrate
        st.x = rk4_step(model, &st.x, &st.input, dt);
        let finite = st.x.eta.iter().chain(&st.x.nu).all(|v| v.is_finite())
            && st.x.thrust_n[..nt].iter().all(|v| v.is_finite());
        if !finite {
            return Err(CoreError::Diverged {
                time_s: (k + 1) as f64 * dt,
            });
        }
        Ok(row)
    }

    /// The log row of t: what the step knows, and the in-loop estimator's step on the
    /// row's own measurements and helm signals (so an offline run over the log equals it).
    fn log_row(&self, st: &mut SimState, t: f64) -> Row {
        let model = &self.model;
        let (s, co) = st.x.eta[2].sin_cos();
        let env = model.env_forces(co, s, &st.x.nu, &st.w.input);
        let total = [
            env.wind[0] + env.wave[0] + env.current[0],
            env.wind[1] + env.wave[1] + env.current[1],
            env.wind[2] + env.wave[2] + env.current[2],
        ];
        let w = &st.w;
        let mut row = Row {
            time_s: t,
            measured: st.sample,
            cmd: st.cmd,
            angle_rad: st.angle,
            setpoint: st.setpoint,
            demand: st.demand,
            saturated: st.saturated,
            est: [f64::NAN; 7],
            truth: st.x,
            tau: model.tau_thrusters(&st.x.thrust_n, &st.input.alpha_dir),
            env: [env.wind, env.wave, env.current, total],
            heading_cs: (co, s),
            weather: [
                w.wind_speed_mps,
                w.wind_from_rad,
                w.current_speed_mps,
                w.current_to_rad,
                w.wave_force_n,
                w.wave_from_rad,
            ],
        };
        if let (Some((cfg, pipe)), Some(state)) = (&self.in_loop, st.est_state.as_mut()) {
            let sample = boat_sample(&row, &model.vessel.thrusters);
            let est = crate::estimators::Method::update(pipe, state, &sample);
            let log_dt = self.log_every as f64 * self.dt;
            // the gain from the estimate's status and sigma, rate limited
            use crate::estimators::Status;
            let weight = match est.status {
                Status::Ok => 1.0,
                Status::ModelDoubt => MODEL_DOUBT_WEIGHT,
                // wide by its sigma alone, the force itself well above the smallest
                // meaningful one: the sigma's shrinkage decides
                Status::Unobservable if est.force_n >= self.min_force_n => 1.0,
                _ => 0.0,
            };
            let target = if weight > 0.0 && est.sigma_rad.is_finite() && est.force_n.is_finite() {
                weight
                    * feed_forward_shrinkage(est.sigma_rad)
                    * ((cfg.none_above_rad - est.sigma_rad)
                        / (cfg.none_above_rad - cfg.full_below_rad))
                        .clamp(0.0, 1.0)
            } else {
                0.0
            };
            let step = cfg.gain_rate_per_s * self.log_every as f64 * self.dt;
            st.ff_gain += (target - st.ff_gain).clamp(-step, step);
            if !cfg.feed_forward {
                st.ff_gain = 0.0;
            }
            if let Some(h) = &cfg.heading {
                // the feed-forward's status weight: ok, or wide only by its sigma (not a
                // force too small to mean anything), or in doubt at the doubt's weight: the
                // sigma of drives that push against each other beam-on is wide, and it
                // narrows as the bow comes round
                let share = weight;
                if share > 0.0
                    && est.sigma_rad <= h.max_sigma_rad
                    && est.weather_from_rad.is_finite()
                {
                    let a = (log_dt / h.smoothing_s).min(1.0);
                    let (sn, cs) = est.weather_from_rad.sin_cos();
                    if st.heading_mean == [0.0, 0.0] {
                        st.heading_mean = [cs, sn];
                    } else {
                        st.heading_mean[0] += a * (cs - st.heading_mean[0]);
                        st.heading_mean[1] += a * (sn - st.heading_mean[1]);
                    }
                    let from = st.heading_mean[1].atan2(st.heading_mean[0]);
                    let mut goal = from + h.offset_rad;
                    // the search found the goal cheaper than the present target by the margin
                    let mut wants_turn = false;
                    if let Some(adv) = &self.advisor {
                        if t >= st.least_due_s {
                            st.least_due_s = t + LEAST_THRUST_EVERY_S;
                            let at =
                                |psi: f64| pipe.lumped_ne_at(&*state, psi).unwrap_or([f64::NAN; 2]);
                            let found = adv.least_thrust(at, goal, h.least_thrust_span_rad);
                            let (offset, there) = match found {
                                Some((best, there, center))
                                    if there < (1.0 - LEAST_THRUST_MARGIN) * center =>
                                {
                                    (crate::angle::ssa(best - goal), there)
                                }
                                Some((_, _, center)) => (0.0, center),
                                None => (0.0, f64::NAN),
                            };
                            st.least_offset_rad = offset;
                            // a turn the model says saves more than the margin is worth
                            // making even within the dead band (a bow 10 deg off a
                            // current costs a supply vessel a fifth of its thrust)
                            let now =
                                adv.thrust_to_hold_n(at(st.heading_target), st.heading_target);
                            wants_turn = there < (1.0 - LEAST_THRUST_MARGIN) * now;
                        }
                        goal += st.least_offset_rad;
                    }
                    let off = crate::angle::ssa(goal - st.heading_target);
                    st.heading_turning |= off.abs() > h.dead_band_rad
                        || (wants_turn && off.abs() > 0.25 * h.dead_band_rad);
                    if st.heading_turning {
                        let most = share * h.rate_radps * self.log_every as f64 * self.dt;
                        st.heading_target += off.clamp(-most, most);
                        st.heading_turning = off.abs() > 0.25 * h.dead_band_rad;
                    }
                }
            }
            if est.weather_from_rad.is_finite() && est.force_n.is_finite() {
                // where the weather pushes: away from where it comes from
                let to = est.weather_from_rad + core::f64::consts::PI + cfg.error_rad;
                st.ff_force_ne = [est.force_n * to.cos(), est.force_n * to.sin()];
            }
            row.est = [
                deg_or_nan(est.weather_from_rad),
                est.force_n,
                est.sigma_rad.to_degrees(),
                est.status as u8 as f64,
                st.ff_gain,
                st.ff_gain * st.ff_force_ne[0],
                st.ff_gain * st.ff_force_ne[1],
            ];
        }
        row
    }
}

/// Runs one scenario to its end: [`Simulator::update`] over every step, each due row written
/// through the column table ([`log_columns`]). Allocation happens only here, before the
/// loop: every column is reserved for the whole run.
pub fn run(scn: &Scenario) -> Result<SimLog, CoreError> {
    let (sim, mut state) = Simulator::new(scn)?;
    let cols = log_columns(&sim.model.vessel, scn.in_loop.is_some());
    let n_rows = sim.rows();
    let mut columns: Vec<Vec<f64>> = (0..cols.len())
        .map(|_| Vec::with_capacity(n_rows))
        .collect();
    let thrusters = &sim.model.vessel.thrusters;
    for _ in 0..sim.updates() {
        if let Some(row) = sim.update(&mut state)? {
            for (out, (_, c, i)) in columns.iter_mut().zip(&cols) {
                let th = &thrusters[(*i).min(thrusters.len().saturating_sub(1))];
                out.push((c.get)(&row, th, *i));
            }
        }
    }
    let names = cols.into_iter().map(|(n, _, _)| n).collect();
    let mut log = SimLog { names, columns };
    fill_weather_truth(
        &mut log,
        scn.truth_window_s * scn.sensors.log_rate_hz,
        SHARP_TRUTH_WINDOW_S * scn.sensors.log_rate_hz,
    );
    Ok(log)
}

/// Window of the sharp truth `true_weather_from_10s_deg`, s: short enough to keep a turn of
/// the boat (the lumped force turns with the hull within seconds), long enough to average
/// the waves' oscillation and the controller's own motion.
pub const SHARP_TRUTH_WINDOW_S: f64 = 10.0;

/// The estimators' sample from a log row, converted exactly as an offline run converts the
/// log's columns (degrees to radians, throttle per cent to 0..1): the in-loop estimate
/// equals the offline one.
/// What a boat has at a row, in the estimators' form: the row's measurements and helm signals
/// through the log's own columns and back (degrees to radians, percent to a share), so the
/// in-loop estimate equals an offline run over the log to the last bit.
fn boat_sample(row: &Row, thrusters: &[Thruster]) -> crate::estimators::Sample {
    let th0 = &thrusters[0];
    let mut s = crate::estimators::Sample {
        time_s: row.time_s,
        north_m: row.measured[0],
        east_m: row.measured[1],
        heading_rad: heading_deg(row, th0, 0).to_radians(),
        u_mps: row.measured[2],
        v_mps: row.measured[3],
        r_radps: r_dps(row, th0, 0).to_radians(),
        ..Default::default()
    };
    for (i, th) in thrusters.iter().enumerate() {
        if th.map.uses_throttle() {
            s.throttle[i] = throttle_pct(row, th, i) / 100.0;
            s.gear[i] = gear(row, th, i);
        } else {
            s.shaft_rpm[i] = helm_rpm(row, th, i);
        }
        if !matches!(th.mount, Mount::Fixed { .. }) {
            s.angle_rad[i] = angle_deg(row, th, i).to_radians();
        }
    }
    s
}

/// Centred moving averages of the NED environmental force over `window_rows` (the truth)
/// and `sharp_rows` (the sharp truth), then their "from" directions.
fn fill_weather_truth(log: &mut SimLog, window_rows: f64, sharp_rows: f64) {
    let idx = |name: &str| log.names.iter().position(|n| n == name).expect("column");
    let (i_n, i_e) = (idx("true_env_north_n"), idx("true_env_east_n"));
    let (i_dir, i_mag) = (idx("true_weather_from_deg"), idx("true_weather_force_n"));
    let i_sharp = idx("true_weather_from_10s_deg");
    let n = log.len();
    let prefix = |col: &[f64]| {
        let mut p = Vec::with_capacity(n + 1);
        p.push(0.0);
        let mut acc = 0.0;
        for v in col {
            acc += v;
            p.push(acc);
        }
        p
    };
    let pn = prefix(&log.columns[i_n]);
    let pe = prefix(&log.columns[i_e]);
    let mean = |k: usize, rows: f64| {
        let half = (rows / 2.0).round() as usize;
        let lo = k.saturating_sub(half);
        let hi = (k + half + 1).min(n);
        let m = (hi - lo) as f64;
        ((pn[hi] - pn[lo]) / m, (pe[hi] - pe[lo]) / m)
    };
    for k in 0..n {
        let (fn_, fe) = mean(k, window_rows);
        log.columns[i_dir][k] = compass_deg(from_direction_rad(fn_, fe));
        log.columns[i_mag][k] = (fn_ * fn_ + fe * fe).sqrt();
        let (sn, se) = mean(k, sharp_rows);
        log.columns[i_sharp][k] = compass_deg(from_direction_rad(sn, se));
    }
}

/// Runs many scenarios in parallel on `workers` threads (all cores when `None`); each run
/// is single-threaded and deterministic for its seed.
pub fn run_many(scenarios: &[Scenario], workers: Option<usize>) -> Vec<Result<SimLog, CoreError>> {
    let go = || scenarios.par_iter().map(run).collect();
    match workers {
        Some(n) if n > 0 => match rayon::ThreadPoolBuilder::new().num_threads(n).build() {
            Ok(pool) => pool.install(go),
            Err(_) => go(),
        },
        _ => go(),
    }
}
