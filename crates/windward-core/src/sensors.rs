//! Sensor models: each channel samples at its own rate with noise, bias and dropouts.
//!
//! A channel's noise is white, or first-order Gauss-Markov when `time_constant_s > 0`
//! (GNSS position errors are correlated over tens of seconds). A dropped sample is NaN:
//! "missing", as a real log has it.
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::Deserialize;

/// One sensor channel (applied to each of its components).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Channel {
    pub rate_hz: f64,
    pub noise_std: f64,
    pub bias: f64,
    pub time_constant_s: f64,
    pub dropout_probability: f64,
}

/// The sensors of a scenario. Units SI: m, m/s, rad, rad/s.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    pub log_rate_hz: f64,
    pub gnss_position: Channel,
    pub velocity: Channel,
    pub heading: Channel,
    pub yaw_rate: Channel,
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
