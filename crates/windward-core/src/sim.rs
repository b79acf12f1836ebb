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
//! After the run, `true_weather_from_deg` is the direction the lumped horizontal
//! environmental force (NED) comes from after a centred moving average over
//! `truth_window_s` (60 s by default), shrinking at the ends of the log.
use crate::allocation::Allocator;
use crate::angle::{compass_deg, from_direction_rad};
use crate::controller::{self, ControllerConfig, ControllerParams, ControllerState, Measured};
use crate::error::CoreError;
use crate::model::{rk4_step, to_earth, Model, State, StepInput, Vessel};
use crate::sensors::{Channel, Noise, Sensors};
use crate::thruster::{Mount, ThrusterCommand};
use crate::weather::{Weather, WeatherState};
use crate::MAX_THRUSTERS;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Deserialize;

/// A setpoint that takes effect at `time_s` (position NED, heading).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setpoint {
    pub time_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub heading_rad: f64,
}

/// Helm commands from `time_s` on, one per thruster, in the vessel's order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    pub time_s: f64,
    pub commands: Vec<CommandSpec>,
}

/// One thruster's command in an open-loop segment; unused fields are zero.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CommandSpec {
    pub throttle: f64,
    pub gear: i8,
    pub shaft_rpm: f64,
    pub angle_rad: f64,
}

/// What drives the thrusters.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Control {
    StationKeeping {
        controller: ControllerConfig,
        setpoints: Vec<Setpoint>,
    },
    OpenLoop {
        segments: Vec<Segment>,
    },
}

/// Initial pose and velocity.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    pub north_m: f64,
    pub east_m: f64,
    pub heading_rad: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub r_radps: f64,
}

/// A scenario in the core's form (SI, radians), as the Python configuration compiles it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub vessel: Vessel,
    pub weather: Weather,
    pub control: Control,
    pub sensors: Sensors,
    pub initial: Initial,
    pub duration_s: f64,
    pub dt_s: f64,
    pub seed: u64,
    pub truth_window_s: f64,
    /// an estimator in the loop, whose force the station keeper may feed forward and whose
    /// direction it may turn the bow into; none = off
    #[serde(default)]
    pub in_loop: Option<InLoop>,
}

/// Share of the feed-forward gain given to an estimate in `model-doubt` ([`InLoop`]).
pub const MODEL_DOUBT_WEIGHT: f64 = 0.5;

/// Feed-forward of the estimated weather force (issue 12). The estimator runs on every log
/// row, on exactly what the row holds (the measurements and helm signals a boat logs, never
/// the truth), so its `est_*` columns equal an offline run over the log; the station keeper
/// subtracts `gain x` its force (in the body frame) from its demand at each control step,
/// the integral keeping what remains. The gain follows the estimate's status and sigma: 1
/// while it is `ok` with sigma at or below `full_below_rad`, falling linearly to 0 at
/// `none_above_rad`, and 0 otherwise; it moves by at most `gain_rate_per_s` per second, so a
/// flickering status does not jerk the demand. An estimate in `model-doubt` is fed forward at
/// [`MODEL_DOUBT_WEIGHT`] of that gain: the data contradict the model, yet most doubt comes
/// while the filter follows a change of the weather, when feeding it forward helps most;
/// half of it keeps most of that help and halves what a wrong one costs (the integral takes
/// the rest). The weather-optimal heading follows `ok` estimates only.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InLoop {
    pub method: crate::estimators::MethodConfig,
    /// feed the estimated force forward (false: the estimate only logged, or steering)
    pub feed_forward: bool,
    pub full_below_rad: f64,
    pub none_above_rad: f64,
    pub gain_rate_per_s: f64,
    /// fault injection for tests and demonstrations: the estimated force is turned by this
    /// (clockwise) before it is fed forward; 0 in use
    #[serde(default)]
    pub error_rad: f64,
    /// weather-optimal heading: the heading setpoint follows the estimate; none = fixed
    #[serde(default)]
    pub heading: Option<WeatherHeading>,
    /// a reference, not an estimator: feed forward the simulator's own environmental force
    /// (X, Y and N, at each control step, gusts and wave oscillation included) in place of
    /// the estimate, at full gain; what perfect knowledge of the weather would give. The
    /// estimate is still run and logged. Never available on a boat.
    #[serde(default)]
    pub exact_disturbance: bool,
}

/// Weather-optimal heading (issue 12, after Fossen & Strand 2001): the heading setpoint turns
/// the bow (`offset_rad` 0) or the stern (pi) into where the estimated weather comes from. It
/// follows only an `ok` estimate with sigma at or below `max_sigma_rad`; it starts turning when
/// the target is off by more than `dead_band_rad` and keeps turning until within a quarter of
/// it (hysteresis), at no more than `rate_radps`, and it follows the estimate's direction
/// smoothed over `smoothing_s`, so it does not chase gusts nor its own turns. The position
/// setpoint is still held.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeatherHeading {
    pub offset_rad: f64,
    pub dead_band_rad: f64,
    pub rate_radps: f64,
    pub max_sigma_rad: f64,
    /// the estimated direction is followed through an exponential mean of its unit vector
    /// over this time, s: the estimate moves a few degrees while the boat itself turns, and
    /// following it at once closes a loop (heading, estimate, heading) that cycles
    pub smoothing_s: f64,
}

/// Columns the in-loop estimator and the feed-forward add to the log.
pub const FEED_FORWARD_COLUMNS: [&str; 7] = [
    "est_weather_from_deg",
    "est_force_n",
    "est_sigma_deg",
    "est_status",
    "ff_gain",
    "ff_north_n",
    "ff_east_n",
];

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

const SOURCES: [&str; 4] = ["wind", "wave", "current", "env"];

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

fn column_names(vessel: &Vessel, feed_forward: bool) -> Vec<String> {
    let mut n: Vec<String> = [
        "time_s",
        "north_m",
        "east_m",
        "heading_deg",
        "u_mps",
        "v_mps",
        "r_dps",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for t in &vessel.thrusters {
        if t.map.uses_throttle() {
            n.push(format!("{}_throttle_pct", t.id));
            n.push(format!("{}_gear", t.id));
        } else {
            n.push(format!("{}_shaft_rpm", t.id));
        }
        match t.mount {
            Mount::Steerable { .. } => n.push(format!("{}_steering_deg", t.id)),
            Mount::Azimuth { .. } => n.push(format!("{}_azimuth_deg", t.id)),
            Mount::Fixed { .. } => {}
        }
    }
    for s in [
        "setpoint_north_m",
        "setpoint_east_m",
        "setpoint_heading_deg",
        "demand_x_n",
        "demand_y_n",
        "demand_n_nm",
        "alloc_saturated",
    ] {
        n.push(s.to_string());
    }
    if feed_forward {
        n.extend(FEED_FORWARD_COLUMNS.iter().map(|s| s.to_string()));
    }
    for s in [
        "true_north_m",
        "true_east_m",
        "true_heading_deg",
        "true_u_mps",
        "true_v_mps",
        "true_r_dps",
    ] {
        n.push(s.to_string());
    }
    for t in &vessel.thrusters {
        n.push(format!("true_{}_thrust_n", t.id));
    }
    for s in ["true_tau_x_n", "true_tau_y_n", "true_tau_n_nm"] {
        n.push(s.to_string());
    }
    for src in SOURCES {
        for q in ["x_n", "y_n", "n_nm", "north_n", "east_n"] {
            n.push(format!("true_{src}_{q}"));
        }
    }
    for s in [
        "true_wind_speed_mps",
        "true_wind_from_deg",
        "true_current_speed_mps",
        "true_current_to_deg",
        "true_wave_force_n",
        "true_wave_from_deg",
        "true_weather_from_deg",
        "true_weather_force_n",
        "true_weather_from_10s_deg",
    ] {
        n.push(s.to_string());
    }
    n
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

/// Checks a scenario the way [`run`] does, before any work: every parameter, the run's
/// length, and that RK4 at `dt_s` is stable for the vessel (its stiffest rate and its
/// thrust lags). Returns the model ready to step.
pub fn check(scn: &Scenario) -> Result<Model, CoreError> {
    check_scenario(scn)?;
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
        crate::estimators::Pipeline::new(&f.method, &scn.vessel)?;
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

/// Runs one scenario to its end. Allocation happens only here, before the loop: every
/// column is reserved for the whole run.
pub fn run(scn: &Scenario) -> Result<SimLog, CoreError> {
    let model = check(scn)?;
    let alloc = Allocator::new(&model);
    let dt = scn.dt_s;
    let n_steps = (scn.duration_s / dt).round() as usize;
    let log_every = steps_per("sensors.log_rate_hz", scn.sensors.log_rate_hz, dt)?;
    let sens = &scn.sensors;
    let channels: [(&str, &Channel); 4] = [
        ("sensors.gnss_position.rate_hz", &sens.gnss_position),
        ("sensors.velocity.rate_hz", &sens.velocity),
        ("sensors.heading.rate_hz", &sens.heading),
        ("sensors.yaw_rate.rate_hz", &sens.yaw_rate),
    ];
    let mut every = [0usize; 4];
    for (k, (field, ch)) in channels.iter().enumerate() {
        every[k] = steps_per(field, ch.rate_hz, dt)?;
        if every[k] % log_every != 0 {
            return Err(CoreError::invalid(
                *field,
                ch.rate_hz,
                "a rate that divides sensors.log_rate_hz",
            ));
        }
    }
    let nt = model.n_thrusters;
    let thrusters = &model.vessel.thrusters;

    let mut rng_weather = ChaCha8Rng::seed_from_u64(scn.seed);
    rng_weather.set_stream(1);
    let mut rng_sensors = ChaCha8Rng::seed_from_u64(scn.seed);
    rng_sensors.set_stream(2);
    // weather processes (time constants of seconds and more) advance at 10 Hz and are
    // held in between, or every step when the step is longer
    let weather_every = ((WEATHER_PERIOD_S / dt).round() as usize).max(1);
    let mut weather = WeatherState::new(scn.weather, weather_every as f64 * dt, &mut rng_weather);
    let mut w = weather.step(&mut rng_weather);
    let mut weather_clock = Every::new(weather_every);
    let mut log_clock = Every::new(log_every);
    let mut sensor_clock = every.map(Every::new);
    let mut noise = [Noise::default(); 7]; // north, east, u, v, psi, r (6 used)
    let chan_of = [0usize, 0, 1, 1, 2, 3];
    for (j, nz) in noise.iter_mut().enumerate().take(6) {
        let ch = channels[chan_of[j]].1;
        *nz = Noise::new(ch, every[chan_of[j]] as f64 * dt, &mut rng_sensors);
    }

    // controller
    let (ctrl, setpoints): (Option<(ControllerParams, usize)>, &[Setpoint]) = match &scn.control {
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

    let mut control_clock = Every::new(ctrl.as_ref().map_or(1, |c| c.1));
    let names = column_names(&model.vessel, scn.in_loop.is_some());
    // the in-loop estimator: made here, stepped without allocation on every log row
    let mut ff = match &scn.in_loop {
        Some(f) => {
            let pipe = crate::estimators::Pipeline::new(&f.method, &model.vessel)?;
            let state = crate::estimators::Method::init(&pipe);
            Some((f, pipe, state))
        }
        None => None,
    };
    let mut ff_gain = 0.0;
    let mut ff_force_ne = [0.0; 2];
    // the weather-optimal heading setpoint and whether it is turning (hysteresis)
    let mut heading_target = scn.initial.heading_rad;
    let mut heading_turning = false;
    let mut heading_mean = [0.0f64; 2]; // smoothed unit vector of the estimated direction
    let est_at = names
        .iter()
        .position(|n| n == FEED_FORWARD_COLUMNS[0])
        .unwrap_or(0);
    let n_rows = n_steps / log_every + 1;
    let mut columns: Vec<Vec<f64>> = (0..names.len())
        .map(|_| Vec::with_capacity(n_rows))
        .collect();
    let mut row = vec![0.0; names.len()];

    let init = &scn.initial;
    let mut x = State {
        eta: [init.north_m, init.east_m, init.heading_rad],
        nu: [init.u_mps, init.v_mps, init.r_radps],
        thrust_n: [0.0; MAX_THRUSTERS],
    };
    let mut cstate = ControllerState {
        eta_r: x.eta,
        ..ControllerState::default()
    };
    let mut meas = Measured {
        eta: x.eta,
        nu: x.nu,
    };
    let mut sample = [f64::NAN; 6];
    let mut cmd = [ThrusterCommand::default(); MAX_THRUSTERS];
    let mut angle = [0.0; MAX_THRUSTERS]; // actual helm angles
    let mut input = StepInput::default();
    let mut demand = [f64::NAN; 3];
    let mut saturated = false;
    let mut sp_idx = 0usize;
    let mut seg_idx = 0usize;
    let mut seg_active = false;
    let mut setpoint = [f64::NAN; 3];

    for k in 0..=n_steps {
        let t = k as f64 * dt;
        if weather_clock.due() && k > 0 {
            w = weather.step(&mut rng_weather);
        }
        input.weather = w.input;
        // 2. sensors
        let truth = [x.eta[0], x.eta[1], x.eta[2], x.nu[0], x.nu[1], x.nu[2]];
        let truth_order = [0usize, 1, 3, 4, 2, 5]; // noise index -> truth index
        let mut due = [false; 4];
        for (d, clock) in due.iter_mut().zip(sensor_clock.iter_mut()) {
            *d = clock.due();
        }
        for j in 0..6 {
            let ch_idx = chan_of[j];
            if due[ch_idx] {
                let ch = channels[ch_idx].1;
                let v = noise[j].measure(ch, truth[truth_order[j]], &mut rng_sensors);
                sample[j] = v;
                if v.is_finite() {
                    match j {
                        0 => meas.eta[0] = v,
                        1 => meas.eta[1] = v,
                        2 => meas.nu[0] = v,
                        3 => meas.nu[1] = v,
                        4 => meas.eta[2] = v,
                        _ => meas.nu[2] = v,
                    }
                }
            } else {
                sample[j] = f64::NAN;
            }
        }
        // 3. control
        if let Some((params, every_c)) = &ctrl {
            while sp_idx < setpoints.len() && setpoints[sp_idx].time_s <= t + 1e-9 {
                let s = &setpoints[sp_idx];
                setpoint = [s.north_m, s.east_m, s.heading_rad];
                sp_idx += 1;
                if k == 0 {
                    heading_target = s.heading_rad;
                }
            }
            if matches!(&ff, Some((cfg, _, _)) if cfg.heading.is_some()) {
                setpoint[2] = heading_target;
            }
            if control_clock.due() && setpoint[0].is_finite() {
                let dt_c = *every_c as f64 * dt;
                let (next, mut tau) =
                    controller::step(params, &cstate, &meas, &setpoint, saturated, dt_c);
                cstate = next;
                if matches!(&ff, Some((cfg, _, _)) if cfg.exact_disturbance) {
                    // the reference: the true environmental force, cancelled in full
                    let (s, co) = x.eta[2].sin_cos();
                    let env = model.env_forces(co, s, &x.nu, &w.input);
                    for (j, t) in tau.iter_mut().enumerate() {
                        *t -= env.wind[j] + env.wave[j] + env.current[j];
                    }
                } else if ff.is_some() {
                    // the weather's force counteracted: minus its body-frame components
                    let (sp, cp) = meas.eta[2].sin_cos();
                    let (fx, fy) = (
                        cp * ff_force_ne[0] + sp * ff_force_ne[1],
                        -sp * ff_force_ne[0] + cp * ff_force_ne[1],
                    );
                    tau[0] -= ff_gain * fx;
                    tau[1] -= ff_gain * fy;
                }
                let mut prev_alpha = [0.0; MAX_THRUSTERS];
                for i in 0..nt {
                    prev_alpha[i] = thrusters[i].thrust_direction_rad(cmd[i].angle_rad);
                }
                let a = alloc.allocate(&model, &tau, &prev_alpha);
                saturated = a.saturated;
                demand = tau;
                for i in 0..nt {
                    let th = &thrusters[i];
                    cmd[i] = th
                        .command_from_thrust(a.thrust_n[i], th.angle_for_direction(a.alpha_rad[i]));
                    input.thrust_cmd_n[i] = th.thrust_from_command(&cmd[i]);
                }
            }
        } else {
            while seg_idx < segments.len() && segments[seg_idx].time_s <= t + 1e-9 {
                seg_idx += 1;
                seg_active = true;
            }
            if seg_active {
                let seg = &segments[seg_idx - 1];
                for i in 0..nt {
                    let c = &seg.commands[i];
                    cmd[i] = ThrusterCommand {
                        throttle: c.throttle,
                        gear: c.gear,
                        shaft_rpm: c.shaft_rpm,
                        angle_rad: c.angle_rad,
                    };
                    input.thrust_cmd_n[i] = thrusters[i].thrust_from_command(&cmd[i]);
                }
            }
        }
        // 4. drive angles
        for i in 0..nt {
            let a = thrusters[i].slew_angle(angle[i], cmd[i].angle_rad, dt);
            if a != angle[i] || k == 0 {
                input.set_alpha(i, thrusters[i].thrust_direction_rad(a));
            }
            angle[i] = a;
        }
        // 5. log row
        if log_clock.due() {
            let mut c = 0usize;
            let mut put = |v: f64| {
                row[c] = v;
                c += 1;
            };
            put(t);
            put(sample[0]);
            put(sample[1]);
            put(if sample[4].is_finite() {
                compass_deg(sample[4])
            } else {
                f64::NAN
            });
            put(sample[2]);
            put(sample[3]);
            put(sample[5].to_degrees());
            for (i, th) in thrusters.iter().enumerate() {
                if th.map.uses_throttle() {
                    put(100.0 * cmd[i].throttle);
                    put(cmd[i].gear as f64);
                } else if th.rpm_source == crate::thruster::RpmSource::Measured {
                    // the shaft speed the produced thrust needs: what a tachometer reads
                    put(th.command_from_thrust(x.thrust_n[i], 0.0).shaft_rpm);
                } else {
                    put(cmd[i].shaft_rpm);
                }
                match th.mount {
                    Mount::Fixed { .. } => {}
                    _ => put(angle[i].to_degrees()),
                }
            }
            put(setpoint[0]);
            put(setpoint[1]);
            put(if setpoint[2].is_finite() {
                compass_deg(setpoint[2])
            } else {
                f64::NAN
            });
            put(demand[0]);
            put(demand[1]);
            put(demand[2]);
            put(if saturated { 1.0 } else { 0.0 });
            if ff.is_some() {
                for _ in FEED_FORWARD_COLUMNS {
                    put(f64::NAN); // filled below, from this row
                }
            }
            put(x.eta[0]);
            put(x.eta[1]);
            put(compass_deg(x.eta[2]));
            put(x.nu[0]);
            put(x.nu[1]);
            put(x.nu[2].to_degrees());
            for i in 0..nt {
                put(x.thrust_n[i]);
            }
            let tau = model.tau_thrusters(&x.thrust_n, &input.alpha_dir);
            put(tau[0]);
            put(tau[1]);
            put(tau[2]);
            let (s, co) = x.eta[2].sin_cos();
            let env = model.env_forces(co, s, &x.nu, &w.input);
            let total = [
                env.wind[0] + env.wave[0] + env.current[0],
                env.wind[1] + env.wave[1] + env.current[1],
                env.wind[2] + env.wave[2] + env.current[2],
            ];
            for f in [env.wind, env.wave, env.current, total] {
                let (fn_, fe) = to_earth(co, s, f[0], f[1]);
                put(f[0]);
                put(f[1]);
                put(f[2]);
                put(fn_);
                put(fe);
            }
            put(w.wind_speed_mps);
            put(compass_deg(w.wind_from_rad));
            put(w.current_speed_mps);
            put(compass_deg(w.current_to_rad));
            put(w.wave_force_n);
            put(compass_deg(w.wave_from_rad));
            put(f64::NAN); // true_weather_from_deg, after the run
            put(f64::NAN); // true_weather_force_n, after the run
            put(f64::NAN); // true_weather_from_10s_deg, after the run
            if let Some((cfg, pipe, state)) = ff.as_mut() {
                let sample = boat_sample(&row, thrusters);
                let est = crate::estimators::Method::update(pipe, state, &sample);
                // the gain from the estimate's status and sigma, rate limited
                use crate::estimators::Status;
                let weight = match est.status {
                    Status::Ok => 1.0,
                    Status::ModelDoubt => MODEL_DOUBT_WEIGHT,
                    _ => 0.0,
                };
                let target = if weight > 0.0 && est.sigma_rad.is_finite() && est.force_n.is_finite()
                {
                    weight
                        * ((cfg.none_above_rad - est.sigma_rad)
                            / (cfg.none_above_rad - cfg.full_below_rad))
                            .clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let step = cfg.gain_rate_per_s * log_every as f64 * dt;
                ff_gain += (target - ff_gain).clamp(-step, step);
                if !cfg.feed_forward {
                    ff_gain = 0.0;
                }
                if let Some(h) = &cfg.heading {
                    if est.status == crate::estimators::Status::Ok
                        && est.sigma_rad <= h.max_sigma_rad
                        && est.weather_from_rad.is_finite()
                    {
                        let a = (log_every as f64 * dt / h.smoothing_s).min(1.0);
                        let (sn, cs) = est.weather_from_rad.sin_cos();
                        if heading_mean == [0.0, 0.0] {
                            heading_mean = [cs, sn];
                        } else {
                            heading_mean[0] += a * (cs - heading_mean[0]);
                            heading_mean[1] += a * (sn - heading_mean[1]);
                        }
                        let from = heading_mean[1].atan2(heading_mean[0]);
                        let off = crate::angle::ssa(from + h.offset_rad - heading_target);
                        heading_turning |= off.abs() > h.dead_band_rad;
                        if heading_turning {
                            let most = h.rate_radps * log_every as f64 * dt;
                            heading_target += off.clamp(-most, most);
                            heading_turning = off.abs() > 0.25 * h.dead_band_rad;
                        }
                    }
                }
                if est.weather_from_rad.is_finite() && est.force_n.is_finite() {
                    // where the weather pushes: away from where it comes from
                    let to = est.weather_from_rad + core::f64::consts::PI + cfg.error_rad;
                    ff_force_ne = [est.force_n * to.cos(), est.force_n * to.sin()];
                }
                let vals = [
                    if est.weather_from_rad.is_finite() {
                        compass_deg(est.weather_from_rad)
                    } else {
                        f64::NAN
                    },
                    est.force_n,
                    est.sigma_rad.to_degrees(),
                    est.status as u8 as f64,
                    ff_gain,
                    ff_gain * ff_force_ne[0],
                    ff_gain * ff_force_ne[1],
                ];
                row[est_at..est_at + vals.len()].copy_from_slice(&vals);
            }
            for (col, v) in columns.iter_mut().zip(row.iter()) {
                col.push(*v);
            }
        }
        if k == n_steps {
            break;
        }
        // 6. integrate
        x = rk4_step(&model, &x, &input, dt);
        let finite = x.eta.iter().chain(&x.nu).all(|v| v.is_finite())
            && x.thrust_n[..nt].iter().all(|v| v.is_finite());
        if !finite {
            return Err(CoreError::Diverged {
                time_s: (k + 1) as f64 * dt,
            });
        }
    }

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
fn boat_sample(row: &[f64], thrusters: &[crate::thruster::Thruster]) -> crate::estimators::Sample {
    let mut s = crate::estimators::Sample {
        time_s: row[0],
        north_m: row[1],
        east_m: row[2],
        heading_rad: row[3].to_radians(),
        u_mps: row[4],
        v_mps: row[5],
        r_radps: row[6].to_radians(),
        ..Default::default()
    };
    let mut c = 7;
    for (i, th) in thrusters.iter().enumerate() {
        if th.map.uses_throttle() {
            s.throttle[i] = row[c] / 100.0;
            s.gear[i] = row[c + 1];
            c += 2;
        } else {
            s.shaft_rpm[i] = row[c];
            c += 1;
        }
        if !matches!(th.mount, Mount::Fixed { .. }) {
            s.angle_rad[i] = row[c].to_radians();
            c += 1;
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
