//! Thrusters: where they sit, how they turn, and how a helm command becomes thrust.
//!
//! Theory: thesis eq. 3.15-3.16 (linear throttle map with reverse-gear factor and idle
//! thrust in gear), Fossen 2021 §11.2 (T = K n|n| for a propeller at low speed).
//! eq. 3.16 is generalised to any number of thrusters: thruster i at (x_i, y_i) with thrust
//! T_i along the body-frame direction alpha_i contributes
//! `tau_i = T_i [cos alpha_i, sin alpha_i, x_i sin alpha_i - y_i cos alpha_i]`.
//!
//! Steering-angle sign: the helm's steering angle `delta` of a steerable drive follows the
//! rudder convention (positive = drive's trailing end to starboard = the boat turns to
//! starboard when the drive sits aft), so the thrust of positive T points along
//! `alpha = -delta` (thesis eq. 3.16: tau_y = -sin(alpha) K kappa). An azimuth's angle *is*
//! the thrust direction alpha; a fixed thruster has a constant alpha (tunnel: +90 deg
//! pushes to starboard).
use serde::Deserialize;

/// How the thruster's thrust direction can move.
///
/// The vessel file's `mount` tables are generated from this enum ([`crate::schema`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Mount {
    /// Outboard or sterndrive: steering angle within +-max, rate-limited.
    Steerable {
        /// the largest steering angle either way (at most 90 deg)
        #[schemars(extend("exclusiveMinimum" = 0.0, "maximum" = core::f64::consts::FRAC_PI_2))]
        max_steering_rad: f64,
        /// the steering's largest rate
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        steering_rate_radps: f64,
    },
    /// Full-circle azimuth thruster, rate-limited.
    Azimuth {
        /// the azimuth's largest rate
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        azimuth_rate_radps: f64,
    },
    /// Fixed thrust direction in the body frame: 0 for a main propeller, 90 deg for a tunnel
    /// thruster.
    Fixed {
        /// the thrust direction alpha, clockwise from the bow
        #[serde(default)]
        angle_rad: f64,
    },
}

/// Map from the helm's command to thrust.
///
/// The vessel file's linear and quadratic `map` tables are generated from this enum
/// ([`crate::schema`]); a table map's file form differs (throttle in per cent) and is the
/// Python layer's.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
#[allow(
    clippy::large_enum_variant,
    reason = "fixed-size knots keep a map Copy and the per-sample code free of allocation"
)]
pub enum ThrustMap {
    /// Thesis eq. 3.15: ahead `T = idle_ahead + gain kappa`, astern
    /// `T = -(idle_astern + reverse_factor gain kappa)`, neutral 0; throttle kappa in [0, 1].
    Linear {
        /// thrust per unit throttle ahead, N (the gain of eq. 3.15)
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        gain_n: f64,
        /// astern gain as a share of the gain ahead (at most 1.5)
        #[schemars(extend("exclusiveMinimum" = 0.0, "maximum" = 1.5))]
        reverse_factor: f64,
        /// thrust in gear ahead at zero throttle, N
        #[schemars(range(min = 0.0))]
        idle_ahead_n: f64,
        /// thrust in gear astern at zero throttle (its magnitude), N
        #[schemars(range(min = 0.0))]
        idle_astern_n: f64,
    },
    /// `T = k n|n|` with separate k ahead and astern, n the shaft speed in rpm.
    Quadratic {
        /// k ahead, N/rpm^2
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        k_ahead_n_per_rpm2: f64,
        /// k astern, N/rpm^2
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        k_astern_n_per_rpm2: f64,
        /// the largest shaft speed either way, rpm
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        max_rpm: f64,
    },
    /// Thrust tabulated against throttle (with the gear) or shaft speed, ahead and astern
    /// apart (thesis App. A suggests a table for the reverse factor), interpolated linearly
    /// between the knots and held beyond the last.
    Table(#[schemars(with = "TableSpec")] ThrustTable),
}

/// What a table's first column is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TableInput {
    /// Throttle 0..1, the gear giving the sign (ahead, neutral, astern).
    Throttle,
    /// Shaft speed in rpm, its sign giving ahead or astern; the astern table is by |rpm|.
    ShaftRpm,
}

/// Most knots a thrust table holds per direction.
pub const MAX_KNOTS: usize = 16;

/// Knots of one direction: x (throttle 0..1 or |rpm|) increasing, thrust magnitude in N not
/// decreasing (so the allocation can invert it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knots {
    pub x: [f64; MAX_KNOTS],
    pub thrust_n: [f64; MAX_KNOTS],
    pub len: usize,
}

impl Knots {
    fn from_pairs(name: &str, pairs: &[[f64; 2]]) -> Result<Self, String> {
        if pairs.len() < 2 || pairs.len() > MAX_KNOTS {
            return Err(format!(
                "{name}: {} knots; expected 2 to {MAX_KNOTS}",
                pairs.len()
            ));
        }
        let mut k = Knots {
            x: [0.0; MAX_KNOTS],
            thrust_n: [0.0; MAX_KNOTS],
            len: pairs.len(),
        };
        for (i, p) in pairs.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && p[1] >= 0.0) {
                return Err(format!(
                    "{name}[{i}]: {p:?}; expected finite x and thrust >= 0"
                ));
            }
            if i > 0 && !(p[0] > pairs[i - 1][0] && p[1] >= pairs[i - 1][1]) {
                return Err(format!(
                    "{name}[{i}]: {p:?} after {:?}; expected x increasing and thrust not \
                     decreasing",
                    pairs[i - 1]
                ));
            }
            k.x[i] = p[0];
            k.thrust_n[i] = p[1];
        }
        Ok(k)
    }

    /// Thrust at x, linear between knots, held outside them.
    #[inline]
    pub fn thrust_at(&self, x: f64) -> f64 {
        let n = self.len;
        if x <= self.x[0] {
            return self.thrust_n[0];
        }
        for i in 1..n {
            if x <= self.x[i] {
                let w = (x - self.x[i - 1]) / (self.x[i] - self.x[i - 1]);
                return self.thrust_n[i - 1] + w * (self.thrust_n[i] - self.thrust_n[i - 1]);
            }
        }
        self.thrust_n[n - 1]
    }

    /// The smallest x giving `thrust_n` (the inverse, clamped to the table).
    #[inline]
    pub fn x_for(&self, thrust_n: f64) -> f64 {
        let n = self.len;
        if thrust_n <= self.thrust_n[0] {
            return self.x[0];
        }
        for i in 1..n {
            if thrust_n <= self.thrust_n[i] {
                let span = self.thrust_n[i] - self.thrust_n[i - 1];
                let w = if span > 0.0 {
                    (thrust_n - self.thrust_n[i - 1]) / span
                } else {
                    0.0
                };
                return self.x[i - 1] + w * (self.x[i] - self.x[i - 1]);
            }
        }
        self.x[n - 1]
    }

    pub fn last_thrust_n(&self) -> f64 {
        self.thrust_n[self.len - 1]
    }
}

/// A thrust table: its input and its knots ahead and astern.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "TableSpec")]
pub struct ThrustTable {
    pub input: TableInput,
    pub ahead: Knots,
    pub astern: Knots,
}

/// A thrust table in the core's form: `[[x, thrust_n], ...]` per direction, x a throttle
/// 0..1 or |rpm|.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    pub input: TableInput,
    pub ahead: Vec<[f64; 2]>,
    pub astern: Vec<[f64; 2]>,
}

impl TryFrom<TableSpec> for ThrustTable {
    type Error = String;
    fn try_from(t: TableSpec) -> Result<Self, String> {
        let table = ThrustTable {
            input: t.input,
            ahead: Knots::from_pairs("map.ahead", &t.ahead)?,
            astern: Knots::from_pairs("map.astern", &t.astern)?,
        };
        if table.input == TableInput::Throttle
            && (table.ahead.x[0] < 0.0 || table.ahead.x[table.ahead.len - 1] > 1.0)
        {
            return Err("map.ahead: throttle outside 0..1".into());
        }
        Ok(table)
    }
}

impl ThrustMap {
    /// Whether the map is driven by throttle and gear (else by shaft speed).
    pub fn uses_throttle(&self) -> bool {
        match self {
            ThrustMap::Linear { .. } => true,
            ThrustMap::Quadratic { .. } => false,
            ThrustMap::Table(t) => t.input == TableInput::Throttle,
        }
    }
}

/// What a drive's logged shaft speed is (rpm maps only; issue 10 part 4).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum RpmSource {
    /// the helm's or the DP's rpm command: the thrust follows it through the drive's lag
    /// (`time_constant_s`), as the simulator's drives do
    #[default]
    Commanded,
    /// the shaft speed as measured (a tachometer, an engine's reported rpm): the shaft's lag
    /// is already in it, and the thrust follows it at once (the propeller's own response is
    /// a fraction of a second)
    Measured,
}

/// One thruster: where it sits (body frame), how it turns, how its command maps to thrust.
///
/// The vessel file's `[[thrusters]]` tables are generated from this struct
/// ([`crate::schema`]); the Python layer adds the id's rule (a column-safe name) and the
/// table map's file form.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Thruster {
    /// the thruster's name, the prefix of its log columns
    pub id: String,
    /// position ahead of the body origin, m
    pub x_m: f64,
    /// position to starboard of the body origin, m
    pub y_m: f64,
    /// how its thrust direction can move
    pub mount: Mount,
    /// how its command maps to thrust
    pub map: ThrustMap,
    /// first-order lag from commanded to produced thrust, s
    #[serde(default = "Thruster::default_time_constant_s")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub time_constant_s: f64,
    /// 1-sigma uncertainty of the thrust map and the angle, as the vessel gives it: a field
    /// left out (or no table at all) takes the default rule of
    /// [`ThrusterUncertainty::default_for`], here and only here ([`Thruster::uncertainty`]).
    #[serde(default)]
    pub uncertainty: Option<UncertaintySpec>,
    /// what the logged shaft speed is (rpm maps): the helm's command, which the thrust
    /// follows through `time_constant_s`, or the measured shaft speed, which it follows at once
    #[serde(default)]
    pub rpm_source: RpmSource,
    /// how far the logged steering or azimuth angle falls short of the actual one (the zero
    /// of its sensor): the thrust points along the logged angle plus this offset (movable
    /// mounts; a fixed mount's direction is its `angle_rad`). What `windward calibrate` fits
    /// beside the map; 0 by default
    #[serde(default)]
    pub angle_offset_rad: f64,
}

impl Thruster {
    fn default_time_constant_s() -> f64 {
        0.5
    }
}

/// The names of a thruster's uncertain parameters, in the estimators' order
/// ([`crate::estimators::PARAMS_PER_THRUSTER`]): a linear map's gain (a quadratic map's k
/// ahead, a table's level ahead), its reverse factor (k astern, the level astern), the idle
/// thrusts ahead and astern, and the angle offset.
pub const UNCERTAIN_PARAMETERS: [&str; 5] = [
    "gain",
    "reverse_factor",
    "idle_ahead",
    "idle_astern",
    "angle",
];

/// How the thrusters' errors go together: the correlation of some of their uncertain
/// parameters (a calibrated or identified vessel's fit knows, say, the ratio of two drives'
/// gains far better than either); every pair it does not name is independent.
///
/// The vessel file's `[uncertainty_correlation]` table is generated from this struct
/// ([`crate::schema`]).
#[derive(Debug, Clone, PartialEq, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyCorrelation {
    /// the parameters, each `<thruster id>.<gain | reverse_factor | idle_ahead | idle_astern
    /// | angle>`
    pub parameters: Vec<String>,
    /// their correlation matrix, row by row in the order of `parameters`: symmetric, ones on
    /// the diagonal, positive semi-definite
    pub matrix: Vec<Vec<f64>>,
}

/// How well a thruster's map is known: the 1-sigma of each parameter that shapes its force.
///
/// For a linear map (eq. 3.15) the gain and the reverse factor as shares of their values and
/// the idle thrusts in newtons; for a quadratic map `gain_rel` is the share of `k_ahead` and
/// `reverse_factor_rel` that of `k_astern`; `angle_rad` is an offset of the steering or azimuth
/// angle (or of a fixed mount's direction).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrusterUncertainty {
    pub gain_rel: f64,
    pub reverse_factor_rel: f64,
    pub idle_ahead_n: f64,
    pub idle_astern_n: f64,
    pub angle_rad: f64,
}

/// 1-sigma uncertainty of a thruster's map and angle (docs/vessels.md, "Uncertainty").
///
/// `gain_rel` and `reverse_factor_rel` are shares of the gain and the reverse factor (of
/// `k_ahead` and `k_astern` for a quadratic map), the idle thrusts in newtons, the angle an
/// offset. A field left out, or a thruster without this table, takes the default rule
/// (15 %, 20 %, 30 % of each idle thrust, 2 deg), which lives in the core alone
/// ([`ThrusterUncertainty::default_for`]).
///
/// The vessel file's `uncertainty` table is generated from this struct ([`crate::schema`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySpec {
    /// share of the gain (of k ahead)
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub gain_rel: Option<f64>,
    /// share of the reverse factor (of k astern)
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub reverse_factor_rel: Option<f64>,
    /// idle thrust ahead, N
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub idle_ahead_n: Option<f64>,
    /// idle thrust astern, N
    #[serde(default)]
    #[schemars(range(min = 0.0))]
    pub idle_astern_n: Option<f64>,
    /// offset of the steering or azimuth angle (or a fixed mount's direction), at most 90 deg
    #[serde(default)]
    #[schemars(range(min = 0.0, max = core::f64::consts::FRAC_PI_2))]
    pub angle_rad: Option<f64>,
}

impl UncertaintySpec {
    /// Every field given, default-filled where it is not.
    #[inline]
    pub fn resolve(&self, map: &ThrustMap) -> ThrusterUncertainty {
        if let (Some(g), Some(r), Some(ia), Some(is), Some(a)) = (
            self.gain_rel,
            self.reverse_factor_rel,
            self.idle_ahead_n,
            self.idle_astern_n,
            self.angle_rad,
        ) {
            // every field given (as the estimators' copies are): no rule to evaluate
            return ThrusterUncertainty {
                gain_rel: g,
                reverse_factor_rel: r,
                idle_ahead_n: ia,
                idle_astern_n: is,
                angle_rad: a,
            };
        }
        let d = ThrusterUncertainty::default_for(map);
        ThrusterUncertainty {
            gain_rel: self.gain_rel.unwrap_or(d.gain_rel),
            reverse_factor_rel: self.reverse_factor_rel.unwrap_or(d.reverse_factor_rel),
            idle_ahead_n: self.idle_ahead_n.unwrap_or(d.idle_ahead_n),
            idle_astern_n: self.idle_astern_n.unwrap_or(d.idle_astern_n),
            angle_rad: self.angle_rad.unwrap_or(d.angle_rad),
        }
    }
}

impl From<ThrusterUncertainty> for UncertaintySpec {
    fn from(u: ThrusterUncertainty) -> Self {
        UncertaintySpec {
            gain_rel: Some(u.gain_rel),
            reverse_factor_rel: Some(u.reverse_factor_rel),
            idle_ahead_n: Some(u.idle_ahead_n),
            idle_astern_n: Some(u.idle_astern_n),
            angle_rad: Some(u.angle_rad),
        }
    }
}

impl ThrusterUncertainty {
    /// The default rule (docs/vessels.md), written once, here: a drive's thrust at a given
    /// throttle is known to 15 % (propeller, trim, load and fouling move it by that much between boats of one
    /// type), its reverse thrust to 20 % (thesis App. A: astern thrust is the least known
    /// part of the map), its idle thrusts to 30 % of their values, and its angle to 2 deg
    /// (the zero of a steering sensor).
    pub fn default_for(map: &ThrustMap) -> Self {
        let (idle_a, idle_s) = match *map {
            ThrustMap::Linear {
                idle_ahead_n,
                idle_astern_n,
                ..
            } => (idle_ahead_n, idle_astern_n),
            ThrustMap::Quadratic { .. } | ThrustMap::Table(_) => (0.0, 0.0),
        };
        ThrusterUncertainty {
            gain_rel: 0.15,
            reverse_factor_rel: 0.20,
            idle_ahead_n: 0.3 * idle_a,
            idle_astern_n: 0.3 * idle_s,
            angle_rad: 2f64.to_radians(),
        }
    }

    /// Every field finite and not negative.
    pub fn is_valid(&self) -> bool {
        [
            self.gain_rel,
            self.reverse_factor_rel,
            self.idle_ahead_n,
            self.idle_astern_n,
            self.angle_rad,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// The helm's mean of the wanted thrust, in dwells ([`Thruster::helm_command`]): one, set a
/// priori (the gearbox's own time). `benchmarks/helm_mean.py` prints the trade: two dwells
/// hold the twin-outboard presets 5 % tighter bow-on (worst hold p95 0.74 m against 0.78 m),
/// but slow the Kalman filter's recovery after a 30 s gap of data across a quarter turn
/// (its worst error in the 30 s after, median over ten seeds, 8.6 deg against 11.4 deg).
pub const HELM_MEAN_DWELLS: f64 = 1.0;

/// A drive's helm state for [`Thruster::helm_command`]: the wanted thrust's mean, N, the
/// impulse the drive owes, N s, and how long it has been in its gear, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelmState {
    pub mean_n: f64,
    pub debt_ns: f64,
    pub held_s: f64,
}

impl Default for HelmState {
    fn default() -> Self {
        HelmState {
            mean_n: f64::NAN,
            debt_ns: 0.0,
            held_s: f64::INFINITY,
        }
    }
}

/// One helm command to one thruster, as a boat's control system logs it.
///
/// Fields a thruster does not use stay zero: `throttle` and `gear` for a linear map,
/// `shaft_rpm` for a quadratic map, `angle_rad` (steering angle delta, or azimuth alpha)
/// for a movable mount.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ThrusterCommand {
    pub throttle: f64,
    pub gear: i8,
    pub shaft_rpm: f64,
    pub angle_rad: f64,
}

impl Thruster {
    /// The thruster's 1-sigma uncertainty: each field as given, or by the default rule.
    #[inline]
    pub fn uncertainty(&self) -> ThrusterUncertainty {
        self.uncertainty.unwrap_or_default().resolve(&self.map)
    }

    /// Sensitivities of the thrust (N) to each uncertain parameter at one command, each
    /// scaled by that parameter's 1-sigma: [gain, reverse factor, idle ahead, idle astern].
    /// The fifth parameter, the angle, acts on the direction (see the estimators).
    #[inline]
    pub fn thrust_sensitivities_n(&self, cmd: &ThrusterCommand) -> [f64; 4] {
        let u = self.uncertainty();
        match self.map {
            ThrustMap::Linear {
                gain_n,
                reverse_factor,
                ..
            } => {
                let kappa = cmd.throttle.clamp(0.0, 1.0);
                match cmd.gear {
                    g if g > 0 => [gain_n * kappa * u.gain_rel, 0.0, u.idle_ahead_n, 0.0],
                    g if g < 0 => {
                        let astern = reverse_factor * gain_n * kappa;
                        // T = -(idle + rf g kappa): a larger gain or reverse factor pushes
                        // harder astern
                        [
                            -astern * u.gain_rel,
                            -astern * u.reverse_factor_rel,
                            0.0,
                            -u.idle_astern_n,
                        ]
                    }
                    _ => [0.0; 4],
                }
            }
            ThrustMap::Quadratic { .. } | ThrustMap::Table(_) => {
                let t = self.thrust_from_command(cmd);
                if t >= 0.0 {
                    [t * u.gain_rel, 0.0, 0.0, 0.0]
                } else {
                    [0.0, t * u.reverse_factor_rel, 0.0, 0.0]
                }
            }
        }
    }

    /// Largest thrust ahead, newtons (positive).
    pub fn max_thrust_ahead_n(&self) -> f64 {
        match self.map {
            ThrustMap::Linear {
                gain_n,
                idle_ahead_n,
                ..
            } => idle_ahead_n + gain_n,
            ThrustMap::Quadratic {
                k_ahead_n_per_rpm2,
                max_rpm,
                ..
            } => k_ahead_n_per_rpm2 * max_rpm * max_rpm,
            ThrustMap::Table(t) => t.ahead.last_thrust_n(),
        }
    }

    /// Largest thrust astern, newtons (positive magnitude).
    pub fn max_thrust_astern_n(&self) -> f64 {
        match self.map {
            ThrustMap::Linear {
                gain_n,
                reverse_factor,
                idle_astern_n,
                ..
            } => idle_astern_n + reverse_factor * gain_n,
            ThrustMap::Quadratic {
                k_astern_n_per_rpm2,
                max_rpm,
                ..
            } => k_astern_n_per_rpm2 * max_rpm * max_rpm,
            ThrustMap::Table(t) => t.astern.last_thrust_n(),
        }
    }

    /// Thrust the command asks for (before the lag), newtons; eq. 3.15.
    #[inline]
    pub fn thrust_from_command(&self, cmd: &ThrusterCommand) -> f64 {
        match self.map {
            ThrustMap::Linear {
                gain_n,
                reverse_factor,
                idle_ahead_n,
                idle_astern_n,
            } => {
                let kappa = cmd.throttle.clamp(0.0, 1.0);
                match cmd.gear {
                    g if g > 0 => idle_ahead_n + gain_n * kappa,
                    g if g < 0 => -(idle_astern_n + reverse_factor * gain_n * kappa),
                    _ => 0.0,
                }
            }
            ThrustMap::Quadratic {
                k_ahead_n_per_rpm2,
                k_astern_n_per_rpm2,
                max_rpm,
            } => {
                let n = cmd.shaft_rpm.clamp(-max_rpm, max_rpm);
                if n >= 0.0 {
                    k_ahead_n_per_rpm2 * n * n
                } else {
                    -k_astern_n_per_rpm2 * n * n
                }
            }
            ThrustMap::Table(t) => match t.input {
                TableInput::Throttle => {
                    let kappa = cmd.throttle.clamp(0.0, 1.0);
                    match cmd.gear {
                        g if g > 0 => t.ahead.thrust_at(kappa),
                        g if g < 0 => -t.astern.thrust_at(kappa),
                        _ => 0.0,
                    }
                }
                TableInput::ShaftRpm => {
                    let n = cmd.shaft_rpm;
                    if n >= 0.0 {
                        t.ahead.thrust_at(n)
                    } else {
                        -t.astern.thrust_at(-n)
                    }
                }
            },
        }
    }

    /// The command a helm gives for a desired thrust (the inverse of eq. 3.15).
    ///
    /// With a linear map, a thrust below half the idle thrust in gear is given in neutral;
    /// between that and idle, the drive is put in gear at zero throttle, as a joystick
    /// system's gear logic does. The angle is passed through unchanged.
    #[inline]
    pub fn command_from_thrust(&self, thrust_n: f64, angle_rad: f64) -> ThrusterCommand {
        let mut cmd = ThrusterCommand {
            angle_rad,
            ..ThrusterCommand::default()
        };
        match self.map {
            ThrustMap::Linear {
                gain_n,
                reverse_factor,
                idle_ahead_n,
                idle_astern_n,
            } => {
                if thrust_n >= 0.5 * idle_ahead_n && thrust_n > 0.0 {
                    cmd.gear = 1;
                    cmd.throttle = ((thrust_n - idle_ahead_n) / gain_n).clamp(0.0, 1.0);
                } else if -thrust_n >= 0.5 * idle_astern_n && thrust_n < 0.0 {
                    cmd.gear = -1;
                    cmd.throttle =
                        ((-thrust_n - idle_astern_n) / (reverse_factor * gain_n)).clamp(0.0, 1.0);
                }
            }
            ThrustMap::Quadratic {
                k_ahead_n_per_rpm2,
                k_astern_n_per_rpm2,
                max_rpm,
            } => {
                let n = if thrust_n >= 0.0 {
                    (thrust_n / k_ahead_n_per_rpm2).sqrt()
                } else {
                    -(-thrust_n / k_astern_n_per_rpm2).sqrt()
                };
                cmd.shaft_rpm = n.clamp(-max_rpm, max_rpm);
            }
            ThrustMap::Table(t) => match t.input {
                TableInput::Throttle => {
                    // as the linear map: below half the idle thrust in gear, neutral
                    let (idle_a, idle_s) = self.idle_thrusts_n();
                    if thrust_n >= 0.5 * idle_a && thrust_n > 0.0 {
                        cmd.gear = 1;
                        cmd.throttle = t.ahead.x_for(thrust_n).clamp(0.0, 1.0);
                    } else if -thrust_n >= 0.5 * idle_s && thrust_n < 0.0 {
                        cmd.gear = -1;
                        cmd.throttle = t.astern.x_for(-thrust_n).clamp(0.0, 1.0);
                    }
                }
                TableInput::ShaftRpm => {
                    cmd.shaft_rpm = if thrust_n >= 0.0 {
                        t.ahead.x_for(thrust_n)
                    } else {
                        -t.astern.x_for(-thrust_n)
                    };
                }
            },
        }
        cmd
    }

    /// The idle thrusts in gear at zero throttle, ahead and astern (magnitudes), N, of a
    /// throttle-and-gear map; zero for an rpm map.
    #[inline]
    pub fn idle_thrusts_n(&self) -> (f64, f64) {
        match self.map {
            ThrustMap::Linear {
                idle_ahead_n,
                idle_astern_n,
                ..
            } => (idle_ahead_n, idle_astern_n),
            ThrustMap::Table(t) if t.input == TableInput::Throttle => {
                (t.ahead.thrust_at(0.0), t.astern.thrust_at(0.0))
            }
            _ => (0.0, 0.0),
        }
    }

    /// The helm's command for a wanted thrust through its gear logic: a gearbox cannot shift
    /// at every control step (a shift takes its time, and ahead to astern wants a pause in
    /// neutral), and a joystick system's shift logic does not.
    ///
    /// `gear` is the gear engaged, `helm` the drive's state (how long it has been in that
    /// gear, and the impulse it owes, N s: the wanted minus the given thrust, integrated),
    /// `dt_s` the control step. The wanted thrust is first taken through an exponential mean over
    /// `mean_s` (`helm.mean_n`; [`HELM_MEAN_DWELLS`] dwells by default: a gearbox cannot
    /// follow what the station keeper's derivative makes of the sensors' noise, and without
    /// it the loop and the dwell fall into a limit cycle). The rules, after
    /// [`Self::command_from_thrust`] of that mean:
    /// * within `dwell_s` of the last shift the drive keeps its gear; where another gear is
    ///   wanted it gives that gear's least thrust (idle in gear, or none in neutral);
    /// * between ahead and astern it goes through neutral, which then holds `dwell_s` too;
    /// * a thrust below idle in gear (zero throttle gives idle thrust, the boat's smallest
    ///   push) is given by pulses, as joystick systems pulse their gears: once the dwell has
    ///   passed, the drive takes whichever of staying, neutral or (from neutral) the gear on
    ///   the wanted side leaves the smallest debt after one more dwell, so the mean thrust is
    ///   the wanted one and each pulse lasts at least `dwell_s` (sigma-delta modulation, its
    ///   debt bounded by one dwell's idle impulse).
    ///
    /// A drive without a gear (an rpm map) or a zero `dwell_s` take the command as it is.
    #[allow(clippy::too_many_arguments)]
    pub fn helm_command(
        &self,
        thrust_n: f64,
        angle_rad: f64,
        gear: i8,
        helm: &mut HelmState,
        dt_s: f64,
        dwell_s: f64,
        mean_s: f64,
    ) -> ThrusterCommand {
        if !self.map.uses_throttle() || dwell_s <= 0.0 {
            *helm = HelmState::default();
            return self.command_from_thrust(thrust_n, angle_rad);
        }
        // the wanted thrust through its mean: a gearbox cannot follow what the station
        // keeper's derivative makes of the sensors' noise
        let a = (dt_s / mean_s.max(dt_s)).min(1.0);
        helm.mean_n = if helm.mean_n.is_finite() {
            helm.mean_n + a * (thrust_n - helm.mean_n)
        } else {
            thrust_n
        };
        let thrust_n = helm.mean_n;
        let may_shift = helm.held_s >= dwell_s;
        let debt_ns = &mut helm.debt_ns;
        let want = self.command_from_thrust(thrust_n, angle_rad);
        let (idle_a, idle_s) = self.idle_thrusts_n();
        let in_gear = |g: i8| ThrusterCommand {
            gear: g,
            throttle: 0.0,
            ..want
        };
        let cmd = if thrust_n >= idle_a || -thrust_n >= idle_s {
            // above idle: the wanted gear with its throttle, once the gearbox may shift
            *debt_ns = 0.0;
            if want.gear == gear {
                want
            } else if !may_shift {
                in_gear(gear)
            } else if gear != 0 && want.gear == -gear {
                in_gear(0)
            } else {
                want
            }
        } else {
            // below idle: pulses of idle thrust whose mean is the wanted thrust
            let given = |g: i8| match g {
                1 => idle_a,
                -1 => -idle_s,
                _ => 0.0,
            };
            let mut pick = gear;
            if may_shift {
                let owed = |g: i8| (*debt_ns + (thrust_n - given(g)) * dwell_s).abs();
                // a pulse on the wanted side only (the other would pay back one pulse's
                // overshoot with another's)
                let side = if thrust_n > 0.0 { 1 } else { -1 };
                let options = if gear == 0 { [0, side] } else { [gear, 0] };
                for g in options {
                    if owed(g) < owed(pick) - 1e-9 {
                        pick = g;
                    }
                }
            }
            let bound = dwell_s * idle_a.max(idle_s);
            *debt_ns = (*debt_ns + (thrust_n - given(pick)) * dt_s).clamp(-bound, bound);
            in_gear(pick)
        };
        helm.held_s = if cmd.gear == gear {
            helm.held_s + dt_s
        } else {
            0.0
        };
        cmd
    }

    /// Body-frame thrust direction alpha for the thruster's (steering or azimuth) angle.
    #[inline]
    pub fn thrust_direction_rad(&self, angle_rad: f64) -> f64 {
        match self.mount {
            Mount::Steerable { .. } => -(angle_rad + self.angle_offset_rad),
            Mount::Azimuth { .. } => angle_rad + self.angle_offset_rad,
            Mount::Fixed { angle_rad: a } => a,
        }
    }

    /// Helm angle (steering delta or azimuth) that gives the thrust direction alpha.
    #[inline]
    pub fn angle_for_direction(&self, alpha_rad: f64) -> f64 {
        match self.mount {
            Mount::Steerable { .. } => -alpha_rad - self.angle_offset_rad,
            Mount::Azimuth { .. } => alpha_rad - self.angle_offset_rad,
            Mount::Fixed { .. } => 0.0,
        }
    }

    /// Moves the actual angle towards the commanded one within the rate (and steering) limits.
    #[inline]
    pub fn slew_angle(&self, actual_rad: f64, commanded_rad: f64, dt_s: f64) -> f64 {
        match self.mount {
            Mount::Steerable {
                max_steering_rad,
                steering_rate_radps,
            } => {
                let target = commanded_rad.clamp(-max_steering_rad, max_steering_rad);
                let step = steering_rate_radps * dt_s;
                actual_rad + (target - actual_rad).clamp(-step, step)
            }
            Mount::Azimuth { azimuth_rate_radps } => {
                let step = azimuth_rate_radps * dt_s;
                crate::angle::ssa(
                    actual_rad + crate::angle::ssa(commanded_rad - actual_rad).clamp(-step, step),
                )
            }
            Mount::Fixed { .. } => 0.0,
        }
    }

    /// Generalised eq. 3.16: the force and moment [X, Y, N] of thrust T along alpha.
    #[inline]
    pub fn tau(&self, thrust_n: f64, alpha_rad: f64) -> [f64; 3] {
        let (s, c) = alpha_rad.sin_cos();
        self.tau_cs(thrust_n, [c, s])
    }

    /// As [`Thruster::tau`], with the direction given as [cos alpha, sin alpha].
    #[inline]
    pub fn tau_cs(&self, thrust_n: f64, dir: [f64; 2]) -> [f64; 3] {
        let fx = thrust_n * dir[0];
        let fy = thrust_n * dir[1];
        [fx, fy, self.x_m * fy - self.y_m * fx]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outboard() -> Thruster {
        Thruster {
            id: "port".into(),
            x_m: -4.0,
            y_m: -0.4,
            mount: Mount::Steerable {
                max_steering_rad: 0.5,
                steering_rate_radps: 0.6,
            },
            map: ThrustMap::Linear {
                gain_n: 4000.0,
                reverse_factor: 0.6,
                idle_ahead_n: 300.0,
                idle_astern_n: 250.0,
            },
            time_constant_s: 0.5,
            uncertainty: None,
            rpm_source: RpmSource::Commanded,
            angle_offset_rad: 0.0,
        }
    }

    #[test]
    fn linear_map_round_trips_above_idle() {
        let t = outboard();
        for thrust in [-2000.0, -300.0, 350.0, 1500.0, 4300.0] {
            let cmd = t.command_from_thrust(thrust, 0.0);
            assert!(
                (t.thrust_from_command(&cmd) - thrust).abs() < 1e-9,
                "{thrust}"
            );
        }
        assert_eq!(t.command_from_thrust(100.0, 0.0).gear, 0);
        assert!((t.max_thrust_astern_n() - (250.0 + 0.6 * 4000.0)).abs() < 1e-12);
    }

    /// Runs the helm logic for a wanted thrust over `secs` at 10 Hz from `gear`: the gears
    /// given and the mean thrust.
    fn helm_run(
        t: &Thruster,
        wants: impl Fn(usize) -> f64,
        secs: f64,
        dwell: f64,
    ) -> (Vec<i8>, f64) {
        let dt = 0.1;
        let (mut gear, mut helm) = (0i8, HelmState::default());
        let (mut gears, mut sum) = (vec![], 0.0);
        let n = (secs / dt) as usize;
        for k in 0..n {
            let c = t.helm_command(wants(k), 0.0, gear, &mut helm, dt, dwell, dwell);
            gear = c.gear;
            gears.push(gear);
            sum += t.thrust_from_command(&c);
        }
        (gears, sum / n as f64)
    }

    /// The lengths of the runs of one gear, s, but the first (begun before the run) and the
    /// last (still running).
    fn dwells(gears: &[i8]) -> Vec<f64> {
        let mut out = vec![];
        let mut len = 1;
        for w in gears.windows(2) {
            if w[1] == w[0] {
                len += 1;
            } else {
                out.push(len as f64 * 0.1);
                len = 1;
            }
        }
        out.into_iter().skip(1).collect()
    }

    #[test]
    fn a_thrust_below_idle_is_given_by_pulses_of_idle_whose_mean_it_is() {
        let t = outboard(); // idle 300 N ahead, 250 N astern
        for (want, dwell) in [(60.0, 0.5), (150.0, 0.5), (-100.0, 1.0), (20.0, 1.0)] {
            let (gears, mean) = helm_run(&t, |_| want, 600.0, dwell);
            assert!((mean - want).abs() < 0.02 * 300.0, "{want}: mean {mean}");
            let d = dwells(&gears);
            assert!(d.len() > 10, "{want}: it pulses");
            assert!(d.iter().all(|&s| s >= dwell - 1e-9), "{want}: {d:?}");
            // the pulses are of the wanted side only
            assert!(gears.iter().all(|&g| g == 0 || g as f64 == want.signum()));
        }
        // at zero demand it stays in neutral
        let (gears, mean) = helm_run(&t, |_| 0.0, 60.0, 0.5);
        assert!(gears.iter().all(|&g| g == 0) && mean == 0.0);
    }

    #[test]
    fn the_gear_holds_its_dwell_and_reverses_through_neutral() {
        let t = outboard();
        // ahead and astern beyond idle, alternating every 0.3 s: no gear is held less than
        // the dwell, and every reversal passes through neutral
        let (gears, _) = helm_run(
            &t,
            |k| if (k / 3) % 2 == 0 { 1500.0 } else { -1500.0 },
            60.0,
            0.5,
        );
        assert!(dwells(&gears).iter().all(|&s| s >= 0.5 - 1e-9));
        assert!(
            gears.windows(2).all(|w| (w[1] - w[0]).abs() <= 1),
            "never ahead to astern at once"
        );
        assert!(gears.contains(&1) && gears.contains(&-1));
        // a steady demand above idle is given exactly once the gear is in
        let (gears, mean) = helm_run(&t, |_| 1500.0, 30.0, 0.5);
        assert!(gears.iter().all(|&g| g == 1));
        assert!((mean - 1500.0).abs() < 0.05 * 1500.0, "{mean}");
        // no dwell, or an rpm drive: the command as it is
        let mut h = HelmState::default();
        let c = t.helm_command(1500.0, 0.1, -1, &mut h, 0.1, 0.0, 0.0);
        assert_eq!(c, t.command_from_thrust(1500.0, 0.1));
    }

    #[test]
    fn positive_steering_at_stern_turns_to_starboard() {
        let t = outboard();
        let alpha = t.thrust_direction_rad(0.3);
        let tau = t.tau(1000.0, alpha);
        assert!(tau[1] < 0.0, "thrust points to port");
        // drive at port side: ahead thrust alone also turns to starboard; subtract it
        let straight = t.tau(1000.0, 0.0);
        assert!(tau[2] - straight[2] * alpha.cos() > 0.0);
    }

    #[test]
    fn a_table_interpolates_holds_beyond_its_knots_and_inverts() {
        let json = r#"{"kind": "table", "input": "throttle",
            "ahead": [[0.0, 500.0], [0.2, 1000.0], [0.6, 5000.0], [1.0, 9000.0]],
            "astern": [[0.0, 400.0], [1.0, 3000.0]]}"#;
        let map: ThrustMap = serde_json::from_str(json).unwrap();
        let ThrustMap::Table(t) = map else {
            panic!("not a table")
        };
        assert!((t.ahead.thrust_at(0.4) - 3000.0).abs() < 1e-9);
        assert_eq!(t.ahead.thrust_at(-1.0), 500.0);
        assert_eq!(t.ahead.thrust_at(2.0), 9000.0);
        for f in [500.0, 750.0, 3000.0, 8999.0] {
            assert!((t.ahead.thrust_at(t.ahead.x_for(f)) - f).abs() < 1e-9);
        }
        assert!(map.uses_throttle());
        let bad = r#"{"kind": "table", "input": "throttle",
            "ahead": [[0.0, 500.0], [0.5, 400.0]], "astern": [[0.0, 1.0], [1.0, 2.0]]}"#;
        let e = serde_json::from_str::<ThrustMap>(bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not decreasing"), "{e}");
    }

    #[test]
    fn an_angle_offset_turns_the_thrust_and_the_helm_angle_for_a_direction_undoes_it() {
        let mut t = outboard();
        let plain = t.thrust_direction_rad(0.2);
        t.angle_offset_rad = 0.05;
        // the thrust points along the logged angle plus the offset (rudder convention:
        // the body direction of a steerable drive is minus its angle)
        assert!((t.thrust_direction_rad(0.2) - (plain - 0.05)).abs() < 1e-12);
        for alpha in [-0.4, 0.0, 0.3] {
            let angle = t.angle_for_direction(alpha);
            assert!((t.thrust_direction_rad(angle) - alpha).abs() < 1e-12);
        }
        t.mount = Mount::Azimuth {
            azimuth_rate_radps: 0.2,
        };
        assert!((t.thrust_direction_rad(1.0) - 1.05).abs() < 1e-12);
        assert!((t.thrust_direction_rad(t.angle_for_direction(-2.0)) + 2.0).abs() < 1e-12);
    }
}
