//! Sensor models: each channel samples at its own rate with noise, bias and dropouts.
//!
//! A channel's noise is white, or first-order Gauss-Markov when `time_constant_s > 0`
//! (GNSS position errors are correlated over tens of seconds). A dropped sample is NaN:
//! "missing", as a real log has it.
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One sensor channel (applied to each of its components), in the simulator's generic form;
/// a scenario's file gives each channel in its own units ([`SensorsSpec`]).
#[derive(Debug, Clone, Copy)]
pub struct Channel {
    pub rate_hz: f64,
    pub noise_std: f64,
    pub bias: f64,
    pub time_constant_s: f64,
    pub dropout_probability: f64,
}

/// The sensors of a scenario in the simulator's form. Units SI: m, m/s, rad, rad/s.
#[derive(Debug, Clone, Copy)]
pub struct Sensors {
    pub log_rate_hz: f64,
    pub gnss_position: Channel,
    pub velocity: Channel,
    pub heading: Channel,
    pub yaw_rate: Channel,
}

/// GNSS position: a Gauss-Markov error per axis (white when `time_constant_s` is 0).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSpec {
    /// samples per second (a divisor of the log's rate)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub rate_hz: f64,
    /// standard deviation of the error per axis, m
    #[schemars(range(min = 0.0))]
    pub noise_std_m: f64,
    /// correlation time of the error, s (0: white)
    #[schemars(range(min = 0.0))]
    pub time_constant_s: f64,
    /// probability that a sample is lost (logged as missing)
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1.0))]
    pub dropout_probability: f64,
}

impl Default for GnssSpec {
    fn default() -> Self {
        GnssSpec {
            rate_hz: 10.0,
            noise_std_m: 0.3,
            time_constant_s: 30.0,
            dropout_probability: 0.0,
        }
    }
}

/// Surge and sway velocity over ground (from GNSS and heading): white noise and a bias.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VelocitySpec {
    /// samples per second (a divisor of the log's rate)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub rate_hz: f64,
    /// standard deviation of the noise, m/s
    #[schemars(range(min = 0.0))]
    pub noise_std_mps: f64,
    /// constant offset, m/s
    pub bias_mps: f64,
    /// probability that a sample is lost (logged as missing)
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1.0))]
    pub dropout_probability: f64,
}

impl Default for VelocitySpec {
    fn default() -> Self {
        VelocitySpec {
            rate_hz: 10.0,
            noise_std_mps: 0.03,
            bias_mps: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// The compass heading: white noise and a bias.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingSpec {
    /// samples per second (a divisor of the log's rate)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub rate_hz: f64,
    /// standard deviation of the noise
    #[schemars(range(min = 0.0))]
    pub noise_std_rad: f64,
    /// constant offset (a compass deviation)
    pub bias_rad: f64,
    /// probability that a sample is lost (logged as missing)
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1.0))]
    pub dropout_probability: f64,
}

impl Default for HeadingSpec {
    fn default() -> Self {
        HeadingSpec {
            rate_hz: 10.0,
            noise_std_rad: 0.3f64.to_radians(),
            bias_rad: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// The yaw rate (a rate gyro): white noise and a bias.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct YawRateSpec {
    /// samples per second (a divisor of the log's rate)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub rate_hz: f64,
    /// standard deviation of the noise
    #[schemars(range(min = 0.0))]
    pub noise_std_radps: f64,
    /// constant offset
    pub bias_radps: f64,
    /// probability that a sample is lost (logged as missing)
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1.0))]
    pub dropout_probability: f64,
}

impl Default for YawRateSpec {
    fn default() -> Self {
        YawRateSpec {
            rate_hz: 10.0,
            noise_std_radps: 0.2f64.to_radians(),
            bias_radps: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// A scenario's `[sensors]`: each sensor samples at its own rate, and the log has a row at
/// `log_rate_hz`; every channel in its own units.
///
/// The scenario file's `[sensors]` table is generated from this struct ([`crate::schema`]);
/// [`SensorsSpec::sensors`] gives the simulator's generic [`Sensors`].
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSpec {
    /// rows of the log per second
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub log_rate_hz: f64,
    /// GNSS position
    pub gnss_position: GnssSpec,
    /// velocity over ground in the body frame
    pub velocity: VelocitySpec,
    /// compass heading
    pub heading: HeadingSpec,
    /// yaw rate
    pub yaw_rate: YawRateSpec,
}

impl Default for SensorsSpec {
    fn default() -> Self {
        SensorsSpec {
            log_rate_hz: 10.0,
            gnss_position: GnssSpec::default(),
            velocity: VelocitySpec::default(),
            heading: HeadingSpec::default(),
            yaw_rate: YawRateSpec::default(),
        }
    }
}

impl SensorsSpec {
    /// The simulator's channels: each in SI, with the noise, bias, correlation time and
    /// dropouts of its kind (a channel without a bias or a correlation time has 0).
    pub fn sensors(&self) -> Sensors {
        let (g, v, h, y) = (
            self.gnss_position,
            self.velocity,
            self.heading,
            self.yaw_rate,
        );
        let channel = |rate_hz, noise_std, bias, time_constant_s, dropout_probability| Channel {
            rate_hz,
            noise_std,
            bias,
            time_constant_s,
            dropout_probability,
        };
        Sensors {
            log_rate_hz: self.log_rate_hz,
            gnss_position: channel(
                g.rate_hz,
                g.noise_std_m,
                0.0,
                g.time_constant_s,
                g.dropout_probability,
            ),
            velocity: channel(
                v.rate_hz,
                v.noise_std_mps,
                v.bias_mps,
                0.0,
                v.dropout_probability,
            ),
            heading: channel(
                h.rate_hz,
                h.noise_std_rad,
                h.bias_rad,
                0.0,
                h.dropout_probability,
            ),
            yaw_rate: channel(
                y.rate_hz,
                y.noise_std_radps,
                y.bias_radps,
                0.0,
                y.dropout_probability,
            ),
        }
    }
}

/// Noise state of one component of a channel.
#[derive(Debug, Clone, Copy, Default)]
pub struct Noise {
    a: f64,
    b: f64,
    x: f64,
}

impl Noise {
    /// `dt_s` is the channel's sample interval.
    pub fn new<R: Rng>(ch: &Channel, dt_s: f64, rng: &mut R) -> Self {
        if ch.noise_std <= 0.0 {
            return Noise::default();
        }
        if ch.time_constant_s > 0.0 {
            let a = (-dt_s / ch.time_constant_s).exp();
            let n: f64 = rng.sample(StandardNormal);
            Noise {
                a,
                b: ch.noise_std * (1.0 - a * a).sqrt(),
                x: ch.noise_std * n,
            }
        } else {
            Noise {
                a: 0.0,
                b: ch.noise_std,
                x: 0.0,
            }
        }
    }

    /// Measures `truth` once: the noise is drawn even for a dropped sample, so that a
    /// dropout never shifts the random stream of later samples.
    #[inline]
    pub fn measure<R: Rng>(&mut self, ch: &Channel, truth: f64, rng: &mut R) -> f64 {
        if self.b != 0.0 {
            let n: f64 = rng.sample(StandardNormal);
            self.x = self.a * self.x + self.b * n;
        }
        let value = truth + ch.bias + self.x;
        if ch.dropout_probability > 0.0 {
            let u: f64 = rng.random();
            if u < ch.dropout_probability {
                return f64::NAN;
            }
        }
        value
    }
}
