//! A scenario as its file says it, declared once, and its resolution into the simulator's
//! [`Scenario`].
//!
//! [`ScenarioSpec`] is the scenario file in the core's units (radians where the file has
//! degrees: the one rule of [`crate::schema`]): its own numbers, the weather and its change,
//! the controller with the in-loop estimator's and the weather-optimal heading's settings,
//! the setpoints (an omitted value keeps the one before), the open-loop segments (commands
//! keyed by thruster id), the sensors (each channel in its own units), and the boat as the
//! in-loop estimator knows it (`estimator_vessel`). The Python layer's
//! file models are generated from its schema, so a new field of any of these is written
//! here alone. [`ScenarioSpec::resolve`] makes the simulator's form: the controller's
//! bandwidths from the vessel's length where the file leaves them out, the weather-optimal
//! heading's rate from the vessel's yaw authority, every command in the vessel's thruster
//! order; and it refuses what does not fit together, in one line naming the field.
use crate::allocation::Allocator;
use crate::controller::ControllerConfig;
use crate::error::CoreError;
use crate::estimators::{MethodConfig, METHOD_NAMES};
use crate::model::{Model, Vessel};
use crate::sensors::SensorsSpec;
use crate::sim::{
    CommandSpec, Control, InLoop, Initial, Scenario, Segment, Setpoint, WeatherHeading,
};
use crate::thruster::Mount;
use crate::weather::{Current, Waves, Weather, Wind};
use crate::MAX_THRUSTERS;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// From `time_s` on, every weather source's direction turns by `turn_rad` (clockwise): a
/// sudden change of the weather's direction.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WeatherChange {
    /// the time of the change, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub time_s: f64,
    /// the turn of every source's direction, clockwise
    pub turn_rad: f64,
}

/// How the heading setpoint is chosen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum HeadingMode {
    /// the setpoints' heading
    #[default]
    Fixed,
    /// the heading setpoint follows the in-loop estimate, bow (or stern) into the weather
    WeatherOptimal,
}

/// Share of a vessel's yaw authority its yaw damping may take while the weather-optimal
/// heading turns it ([`weather_heading_rate_radps`]).
pub const HEADING_YAW_SHARE: f64 = 0.1;
/// Bounds of the weather-optimal heading's default rate, deg/s.
pub const HEADING_RATE_BOUNDS_DPS: (f64, f64) = (0.1, 2.0);

/// The station keeper of a scenario's `[controller]`: a nonlinear PID
/// ([`crate::controller`]) whose bandwidths default from the vessel's length, and the
/// estimator in its loop (issue 12): the force fed forward, the heading turned into the
/// weather.
///
/// The scenario file's `[controller]` table is generated from this struct ([`crate::schema`]);
/// [`ScenarioSpec::resolve`] makes the simulator's [`ControllerConfig`] and [`InLoop`].
#[derive(Debug, Clone, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    /// closed-loop natural frequencies [surge, sway, yaw], rad/s; none = w = 0.3 sqrt(g / L)
    /// in surge and sway, 1.5 w in yaw (0.31 rad/s at 9 m, 0.11 rad/s at 76 m)
    #[schemars(extend("x-file-unit" = "rad/s",
        "items" = {"type": "number", "exclusiveMinimum": 0.0}))]
    pub bandwidth_radps: Option<[f64; 3]>,
    /// relative damping of the closed loop
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub damping_ratio: f64,
    /// the reference filter's natural frequencies [north, east, heading], rad/s; none = half
    /// the bandwidths
    #[schemars(extend("x-file-unit" = "rad/s",
        "items" = {"type": "number", "exclusiveMinimum": 0.0}))]
    pub reference_bandwidth_radps: Option<[f64; 3]>,
    /// the reference's speed limit north and east, m/s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub reference_speed_mps: f64,
    /// the reference's yaw-rate limit
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub reference_yaw_rate_radps: f64,
    /// bound of the integral force per axis as a share of the axis' capacity
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub integral_limit_fraction: f64,
    /// control steps per second
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub rate_hz: f64,
    /// the helm's gear logic (throttle-and-gear drives): after a shift a drive keeps its
    /// gear at least this long, s, and goes between ahead and astern through neutral, as a
    /// gearbox and a joystick system's shift logic require; 0 = shift at any control step
    #[schemars(range(min = 0.0))]
    pub gear_dwell_s: f64,
    /// the mean the helm takes of the wanted thrust before its gear logic, s; none = one
    /// dwell (`HELM_MEAN_DWELLS`)
    #[schemars(range(min = 0.0))]
    pub gear_mean_s: Option<f64>,
    /// an estimator in the loop (a method that estimates a force) whose force is fed
    /// forward; none = off
    pub feed_forward: Option<String>,
    /// the feed-forward's sigma ramp: the whole of the sigma's shrinkage exp(-sigma^2/2) at
    /// or below this ...
    #[schemars(range(min = 0.0))]
    pub feed_forward_full_below_rad: f64,
    /// ... none from this sigma on
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub feed_forward_none_above_rad: f64,
    /// the largest change of the feed-forward gain per second
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub feed_forward_gain_rate_per_s: f64,
    /// fault injection (tests, demonstrations): the fed-forward force turned by this
    pub feed_forward_error_rad: f64,
    /// a reference for the simulator only: feed forward the simulator's own environmental
    /// force (the truth on the hull at rest, X, Y and N) instead of the estimate, at full
    /// gain
    pub feed_forward_exact: bool,
    /// with `feed_forward_exact`: that force through an exponential mean in NED over this
    /// time, s (0 = at each step): what an estimate as good as the truth's own mean, lagging
    /// by that much, would give
    #[schemars(range(min = 0.0))]
    pub feed_forward_exact_smoothing_s: f64,
    /// `fixed` (the setpoints' heading) or `weather-optimal`: the heading setpoint follows
    /// the in-loop estimate (the feed_forward method, or kalman) bow into the weather
    pub heading_mode: HeadingMode,
    /// 0 = bow into the weather, 180 deg = stern to it (boats that hold better that way)
    pub heading_offset_rad: f64,
    /// start turning when the weather is more than this off the target
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub heading_dead_band_rad: f64,
    /// the heading setpoint's largest rate; none = the vessel's own
    /// ([`weather_heading_rate_radps`]: yaw damping taking a tenth of its yaw authority)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub heading_rate_radps: Option<f64>,
    /// follow an estimate with sigma at or below this: one that is ok, or wide only by its
    /// sigma (drives pushing against each other beam-on give a wide one, and it narrows as
    /// the bow comes round, so a first turn on a rough estimate is what sharpens it), or in
    /// model-doubt at half the rate; never one too small to mean anything or converging
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub heading_max_sigma_rad: f64,
    /// the estimated direction followed through an exponential mean over this time, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub heading_smoothing_s: f64,
    /// within this of bow-into-the-weather, take the heading at which the environment model
    /// (current, wind and residual, turned with the hull) predicts the least summed thrust,
    /// when it saves more than 5 %; 0 = bow into the weather alone
    #[schemars(range(min = 0.0, max = core::f64::consts::PI))]
    pub heading_least_thrust_span_rad: f64,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec {
            bandwidth_radps: None,
            damping_ratio: 1.0,
            reference_bandwidth_radps: None,
            reference_speed_mps: 0.5,
            reference_yaw_rate_radps: 5f64.to_radians(),
            integral_limit_fraction: 0.7,
            rate_hz: 10.0,
            gear_dwell_s: 0.5,
            gear_mean_s: None,
            feed_forward: None,
            feed_forward_full_below_rad: 60f64.to_radians(),
            feed_forward_none_above_rad: 90f64.to_radians(),
            feed_forward_gain_rate_per_s: 0.1,
            feed_forward_error_rad: 0.0,
            feed_forward_exact: false,
            feed_forward_exact_smoothing_s: 0.0,
            heading_mode: HeadingMode::Fixed,
            heading_offset_rad: 0.0,
            heading_dead_band_rad: 10f64.to_radians(),
            heading_rate_radps: None,
            heading_max_sigma_rad: 60f64.to_radians(),
            heading_smoothing_s: 30.0,
            heading_least_thrust_span_rad: 60f64.to_radians(),
        }
    }
}

/// The weather-optimal heading's default rate for a vessel: the yaw rate r at which the
/// hull's yaw damping, `N_r r + N_rr |r| r`, takes [`HEADING_YAW_SHARE`] of the largest yaw
/// moment its thrusters give (a pure yaw demand through the allocation), within
/// [`HEADING_RATE_BOUNDS_DPS`]. Turning a supply vessel at a small boat's 2 deg/s takes most
/// of its thrust (about 900 kN of summed thrust against 300 kN holding beam-on); a tenth of
/// the authority leaves the rest for holding position.
pub fn weather_heading_rate_radps(model: &Model) -> f64 {
    let alloc = Allocator::new(model);
    let moment = alloc
        .allocate(model, &[0.0, 0.0, 1e12], &[0.0; MAX_THRUSTERS])
        .achieved[2]
        .abs();
    let m = HEADING_YAW_SHARE * moment;
    let d = &model.vessel.damping;
    let (lin, quad) = (d.linear[2][2], d.yaw_quadratic);
    let (lo, hi) = HEADING_RATE_BOUNDS_DPS;
    let r = if quad > 0.0 {
        (-lin + (lin * lin + 4.0 * quad * m).sqrt()) / (2.0 * quad)
    } else if lin > 0.0 {
        m / lin
    } else {
        // no yaw damping: nothing to spend the authority on
        return hi.to_radians();
    };
    r.to_degrees().clamp(lo, hi).to_radians()
}

impl ControllerSpec {
    /// The controller's settings for a vessel of `length_m`: the bandwidths given, or
    /// `w = 0.3 sqrt(g / L)` (surge, sway) and `1.5 w` (yaw) (docs/conventions.md); the
    /// reference's half of them.
    pub fn controller(&self, length_m: f64) -> ControllerConfig {
        let w = 0.3 * (9.81 / length_m).sqrt();
        let bw = self.bandwidth_radps.unwrap_or([w, w, 1.5 * w]);
        let rbw = self
            .reference_bandwidth_radps
            .unwrap_or(bw.map(|b| 0.5 * b));
        ControllerConfig {
            bandwidth_radps: bw,
            damping_ratio: self.damping_ratio,
            reference_bandwidth_radps: rbw,
            reference_speed_limit: [
                self.reference_speed_mps,
                self.reference_speed_mps,
                self.reference_yaw_rate_radps,
            ],
            integral_limit_fraction: self.integral_limit_fraction,
            rate_hz: self.rate_hz,
            gear_dwell_s: self.gear_dwell_s,
            gear_mean_s: self
                .gear_mean_s
                .unwrap_or(crate::thruster::HELM_MEAN_DWELLS * self.gear_dwell_s),
        }
    }

    /// The estimator in the loop, its feed-forward and the weather-optimal heading, on
    /// `estimator` (the boat as it knows it) or else the simulated `vessel`; none when
    /// neither is on.
    pub fn in_loop(
        &self,
        vessel: &Vessel,
        estimator: Option<&Vessel>,
    ) -> Result<Option<InLoop>, CoreError> {
        let optimal = self.heading_mode == HeadingMode::WeatherOptimal;
        if let Some(name) = &self.feed_forward {
            let usable: Vec<&str> = METHOD_NAMES
                .into_iter()
                .filter(|m| !matches!(*m, "arx" | "baseline-gain-free"))
                .collect();
            if !usable.contains(&name.as_str()) {
                return Err(CoreError::invalid(
                    "controller.feed_forward",
                    name.as_str(),
                    format!(
                        "one of {} (a method that estimates a force)",
                        usable.join(", ")
                    ),
                ));
            }
        } else if self.feed_forward_exact {
            return Err(CoreError::invalid(
                "controller.feed_forward_exact",
                "true",
                "feed_forward = <method> as well (its estimate is still run and logged \
                 beside the truth)",
            ));
        }
        let smoothing = self.feed_forward_exact_smoothing_s;
        if !(smoothing.is_finite() && smoothing >= 0.0) {
            return Err(CoreError::invalid(
                "controller.feed_forward_exact_smoothing_s",
                smoothing,
                "a time >= 0 s",
            ));
        }
        if smoothing > 0.0 && !self.feed_forward_exact {
            return Err(CoreError::invalid(
                "controller.feed_forward_exact_smoothing_s",
                smoothing,
                "0, or feed_forward_exact = true (it smooths that reference)",
            ));
        }
        if self.feed_forward_none_above_rad <= self.feed_forward_full_below_rad {
            return Err(CoreError::invalid(
                "controller.feed_forward_none_above_deg",
                self.feed_forward_none_above_rad.to_degrees(),
                format!(
                    "a sigma above feed_forward_full_below_deg's {}",
                    self.feed_forward_full_below_rad.to_degrees()
                ),
            ));
        }
        if self.feed_forward.is_none() && !optimal {
            if estimator.is_some() {
                return Err(CoreError::invalid(
                    "estimator_vessel",
                    "a vessel",
                    "an estimator in the loop for it (controller.feed_forward = <method> or \
                     controller.heading_mode = \"weather-optimal\")",
                ));
            }
            return Ok(None);
        }
        let heading = if optimal {
            let rate_radps = match self.heading_rate_radps {
                Some(r) => r,
                None => weather_heading_rate_radps(&Model::new(vessel.clone())?),
            };
            Some(WeatherHeading {
                offset_rad: self.heading_offset_rad,
                dead_band_rad: self.heading_dead_band_rad,
                rate_radps,
                max_sigma_rad: self.heading_max_sigma_rad,
                smoothing_s: self.heading_smoothing_s,
                least_thrust_span_rad: self.heading_least_thrust_span_rad,
            })
        } else {
            None
        };
        Ok(Some(InLoop {
            method: MethodConfig {
                name: self.feed_forward.clone().unwrap_or_else(|| "kalman".into()),
                rls_lambda_per_s: None,
                arx: None,
                kalman: None,
                model_check: true,
            },
            feed_forward: self.feed_forward.is_some(),
            full_below_rad: self.feed_forward_full_below_rad,
            none_above_rad: self.feed_forward_none_above_rad,
            gain_rate_per_s: self.feed_forward_gain_rate_per_s,
            error_rad: self.feed_forward_error_rad,
            heading,
            exact_disturbance: self.feed_forward_exact,
            exact_smoothing_s: smoothing,
            vessel: estimator.cloned(),
        }))
    }
}

/// From `time_s` on, hold this position and heading; an omitted value keeps the one before
/// (the initial pose's for the first).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SetpointSpec {
    /// from this time on, s
    #[schemars(range(min = 0.0))]
    pub time_s: f64,
    /// north of the origin, m
    pub north_m: Option<f64>,
    /// east of the origin, m
    pub east_m: Option<f64>,
    /// heading, clockwise from true north
    pub heading_rad: Option<f64>,
}

/// One thruster's helm command in an open-loop segment; what its mount does not have is
/// not read (the steering angle of an azimuth thruster, the throttle of an rpm map).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HelmCommand {
    /// throttle lever, per cent of its travel
    #[schemars(range(min = 0.0, max = 100.0))]
    pub throttle_pct: f64,
    /// -1 astern, 0 neutral, 1 ahead
    #[schemars(range(min = -1, max = 1))]
    pub gear: i8,
    /// commanded shaft speed, rpm (signed: negative astern)
    pub shaft_rpm: f64,
    /// steering angle of a steerable drive (positive turns the thrust to port, the bow to
    /// starboard: docs/conventions.md)
    pub steering_rad: f64,
    /// azimuth angle of an azimuth thruster
    pub azimuth_rad: f64,
}

/// Open-loop helm commands from `time_s` on, by thruster id; a thruster left out is idle
/// (neutral).
#[derive(Debug, Clone, Default, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentSpec {
    /// from this time on, s
    #[schemars(range(min = 0.0))]
    pub time_s: f64,
    /// each thruster's command, by its id
    pub commands: BTreeMap<String, HelmCommand>,
}

/// The estimator's vessel reads the simulated one's helm signals: the same thruster ids,
/// mounts and map kinds, in the same order.
fn same_thrusters(simulated: &Vessel, estimator: &Vessel) -> Result<(), CoreError> {
    use std::mem::discriminant;
    let ids = |v: &Vessel| v.thrusters.iter().map(|t| t.id.clone()).collect::<Vec<_>>();
    let same = simulated.thrusters.len() == estimator.thrusters.len()
        && simulated
            .thrusters
            .iter()
            .zip(&estimator.thrusters)
            .all(|(a, b)| {
                a.id == b.id
                    && discriminant(&a.mount) == discriminant(&b.mount)
                    && discriminant(&a.map) == discriminant(&b.map)
            });
    if !same {
        return Err(CoreError::invalid(
            "estimator_vessel.thrusters",
            format!("{:?}", ids(estimator)),
            format!(
                "the simulated vessel's thrusters {:?}, in that order, each with the same \
                 kind of mount and of thrust map",
                ids(simulated)
            ),
        ));
    }
    Ok(())
}

/// A scenario file in the core's units: the vessel assembled (the file names it, gives its
/// path, or has it inline), everything else as the file says it.
///
/// The scenario file is generated from this struct ([`crate::schema`]), but for its
/// `description` and its vessel by name or path; [`ScenarioSpec::resolve`] makes the
/// simulator's [`Scenario`].
#[derive(Debug, Clone, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// the run's name
    pub name: String,
    /// the boat, in the core's form
    pub vessel: Vessel,
    /// simulated time, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub duration_s: f64,
    /// integration step, s (at most 0.5)
    #[serde(default = "ScenarioSpec::default_dt_s")]
    #[schemars(extend("exclusiveMinimum" = 0.0, "maximum" = 0.5))]
    pub dt_s: f64,
    /// seed of the weather's and the sensors' random generators
    #[serde(default)]
    #[schemars(range(max = 9_223_372_036_854_775_807u64))]
    pub seed: u64,
    /// window of the centred moving average that makes `true_weather_from_deg`, s
    #[serde(default = "ScenarioSpec::default_truth_window_s")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub truth_window_s: f64,
    /// initial pose and velocity
    #[serde(default)]
    pub initial: Initial,
    /// the wind
    #[serde(default)]
    pub wind: Wind,
    /// the waves' drift
    #[serde(default)]
    pub waves: Waves,
    /// the current
    #[serde(default)]
    pub current: Current,
    /// a sudden change of the weather's direction; none = never
    #[serde(default)]
    pub weather_change: Option<WeatherChange>,
    /// station keeping (with `setpoints`, by default holding the initial pose); the default
    /// controller when neither it nor `open_loop` is given
    #[serde(default)]
    pub controller: Option<ControllerSpec>,
    /// the station keeper's setpoints, in increasing time
    #[serde(default)]
    pub setpoints: Vec<SetpointSpec>,
    /// open-loop helm commands instead of station keeping, in increasing time
    #[serde(default)]
    pub open_loop: Option<Vec<SegmentSpec>>,
    /// the sensors
    #[serde(default)]
    pub sensors: SensorsSpec,
    /// the boat as the in-loop estimator knows it (a calibrated or identified description,
    /// its uncertainty with it), in the core's form; none = the simulated vessel itself.
    /// Same thruster ids, mounts and map kinds, in the same order
    #[serde(default)]
    pub estimator_vessel: Option<Vessel>,
}

impl ScenarioSpec {
    fn default_dt_s() -> f64 {
        0.02
    }
    fn default_truth_window_s() -> f64 {
        60.0
    }

    /// The simulator's scenario: the controller's and the in-loop estimator's settings
    /// resolved for the vessel, the setpoints with every value carried, the open-loop
    /// commands in the vessel's thruster order, the sensors' generic channels, the
    /// estimator's own vessel. Refuses a controller beside open-loop commands, setpoints
    /// without a controller, an unknown thruster id, times out of order, and an
    /// `estimator_vessel` with other thrusters or nothing in the loop to use it, in one line
    /// naming the field.
    pub fn resolve(self) -> Result<Scenario, CoreError> {
        if self.open_loop.is_some() && self.controller.is_some() {
            return Err(CoreError::invalid(
                "controller",
                "a table beside open_loop",
                "controller (station keeping) or open_loop, not both",
            ));
        }
        if self.open_loop.is_some() && !self.setpoints.is_empty() {
            return Err(CoreError::invalid(
                "setpoints",
                self.setpoints.len(),
                "none: setpoints need a controller, but the scenario is open_loop",
            ));
        }
        let times = |name: &str, t: Vec<f64>| {
            if t.windows(2).any(|w| w[1] < w[0]) {
                Err(CoreError::invalid(
                    name,
                    format!("times {t:?}"),
                    "times in increasing order",
                ))
            } else {
                Ok(())
            }
        };
        times(
            "setpoints",
            self.setpoints.iter().map(|s| s.time_s).collect(),
        )?;
        let (control, in_loop) = match &self.open_loop {
            Some(_) if self.estimator_vessel.is_some() => {
                return Err(CoreError::invalid(
                    "estimator_vessel",
                    "a vessel",
                    "none in an open_loop scenario (no estimator runs in its loop)",
                ));
            }
            Some(segments) => {
                times("open_loop", segments.iter().map(|s| s.time_s).collect())?;
                let ids: Vec<&str> = self
                    .vessel
                    .thrusters
                    .iter()
                    .map(|t| t.id.as_str())
                    .collect();
                let mut resolved = Vec::with_capacity(segments.len());
                for (i, seg) in segments.iter().enumerate() {
                    let unknown: Vec<&str> = seg
                        .commands
                        .keys()
                        .map(String::as_str)
                        .filter(|k| !ids.contains(k))
                        .collect();
                    if !unknown.is_empty() {
                        return Err(CoreError::invalid(
                            format!("open_loop[{i}].commands"),
                            format!("thrusters {unknown:?}"),
                            format!("ids of vessel {:?}: {ids:?}", self.vessel.name),
                        ));
                    }
                    let commands = self
                        .vessel
                        .thrusters
                        .iter()
                        .map(|t| {
                            let c = seg.commands.get(&t.id).copied().unwrap_or_default();
                            CommandSpec {
                                throttle: c.throttle_pct / 100.0,
                                gear: c.gear,
                                shaft_rpm: c.shaft_rpm,
                                angle_rad: match t.mount {
                                    Mount::Steerable { .. } => c.steering_rad,
                                    _ => c.azimuth_rad,
                                },
                            }
                        })
                        .collect();
                    resolved.push(Segment {
                        time_s: seg.time_s,
                        commands,
                    });
                }
                (Control::OpenLoop { segments: resolved }, None)
            }
            None => {
                let default = ControllerSpec::default();
                let spec = self.controller.as_ref().unwrap_or(&default);
                let init = &self.initial;
                let mut cur = [init.north_m, init.east_m, init.heading_rad];
                let held = [SetpointSpec::default()];
                let given = if self.setpoints.is_empty() {
                    &held[..]
                } else {
                    &self.setpoints[..]
                };
                let setpoints = given
                    .iter()
                    .map(|sp| {
                        cur = [
                            sp.north_m.unwrap_or(cur[0]),
                            sp.east_m.unwrap_or(cur[1]),
                            sp.heading_rad.unwrap_or(cur[2]),
                        ];
                        Setpoint {
                            time_s: sp.time_s,
                            north_m: cur[0],
                            east_m: cur[1],
                            heading_rad: cur[2],
                        }
                    })
                    .collect();
                if let Some(e) = &self.estimator_vessel {
                    same_thrusters(&self.vessel, e)?;
                }
                (
                    Control::StationKeeping {
                        controller: spec.controller(self.vessel.length_m),
                        setpoints,
                    },
                    spec.in_loop(&self.vessel, self.estimator_vessel.as_ref())?,
                )
            }
        };
        let change = self.weather_change;
        Ok(Scenario {
            name: self.name,
            weather: Weather {
                wind: self.wind,
                waves: self.waves,
                current: self.current,
                change_time_s: change.map_or(0.0, |c| c.time_s),
                change_rad: change.map_or(0.0, |c| c.turn_rad),
            },
            vessel: self.vessel,
            control,
            sensors: self.sensors.sensors(),
            initial: self.initial,
            duration_s: self.duration_s,
            dt_s: self.dt_s,
            seed: self.seed,
            truth_window_s: self.truth_window_s,
            in_loop,
        })
    }
}
