//! Weather: wind with gusts, second-order wave drift, and a slowly varying current.
//!
//! * Gusts, wind direction and current variations are first-order Gauss-Markov processes
//!   `x_dot = -x / T + w`, stepped exactly: `x_{k+1} = a x_k + sigma sqrt(1 - a^2) n_k`,
//!   `a = exp(-dt/T)`, so `sigma` is the stationary standard deviation (Fossen 2021 §10.3).
//! * Second-order wave drift (thesis eq. 3.10): the drift force magnitude is
//!   `F = F_mean + o + y`, with `y = K_w s / (s^2 + 2 lambda omega_e s + omega_e^2) w`
//!   (K_w chosen so that y has the stated standard deviation) and `o` integrated white noise
//!   for slow change, reflected at `+-slow_bound` so that it stays physical.
//!   The force points along the wave propagation direction (from `from_rad` + pi).
//!
//! Directions: wind and waves by where they come *from*, the current by where it flows *to*.
use crate::model::WeatherInput;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Mean wind from a compass direction, with Gauss-Markov gusts and direction changes.
///
/// The scenario file's `[wind]` table is generated from this struct ([`crate::schema`]):
/// its fields, their documentation, ranges and defaults are declared here once.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema, Default)]
#[serde(deny_unknown_fields, default = "Wind::file_default")]
pub struct Wind {
    /// mean wind speed, m/s (at most 100: beyond the strongest gusts)
    #[schemars(range(min = 0.0, max = 100.0))]
    pub speed_mps: f64,
    /// compass direction the wind comes from
    pub from_rad: f64,
    /// standard deviation of the gusts, m/s
    #[schemars(range(min = 0.0))]
    pub gust_std_mps: f64,
    /// the gusts' time constant, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub gust_time_constant_s: f64,
    /// standard deviation of the wind's direction about `from`
    #[schemars(range(min = 0.0))]
    pub direction_std_rad: f64,
    /// the direction changes' time constant, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub direction_time_constant_s: f64,
    /// air density, kg/m^3
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub air_density_kgpm3: f64,
}

impl Wind {
    /// What a scenario file's `[wind]` gives for a field it leaves out: calm air.
    pub fn file_default() -> Self {
        Wind {
            speed_mps: 0.0,
            from_rad: 0.0,
            gust_std_mps: 0.0,
            gust_time_constant_s: 10.0,
            direction_std_rad: 0.0,
            direction_time_constant_s: 120.0,
            air_density_kgpm3: 1.224,
        }
    }
}

/// Second-order wave drift (thesis eq. 3.10) from a compass direction.
///
/// The scenario file's `[waves]` table is generated from this struct ([`crate::schema`]).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema, Default)]
#[serde(deny_unknown_fields, default = "Waves::file_default")]
pub struct Waves {
    /// mean drift force, N
    pub mean_force_n: f64,
    /// compass direction the waves come from
    pub from_rad: f64,
    /// standard deviation of the force's oscillation about its mean, N
    #[schemars(range(min = 0.0))]
    pub oscillation_std_n: f64,
    /// peak frequency of the oscillation (omega_e of eq. 3.10), rad/s (a frequency: files
    /// keep it in rad/s, not deg/s)
    #[schemars(extend("exclusiveMinimum" = 0.0, "x-file-unit" = "rad/s"))]
    pub peak_frequency_radps: f64,
    /// damping ratio of the oscillation (lambda of eq. 3.10)
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub damping_ratio: f64,
    /// the slow change's random walk, N per sqrt(s)
    #[schemars(range(min = 0.0))]
    pub slow_std_n_per_sqrt_s: f64,
    /// bound of the slow change, N
    #[schemars(range(min = 0.0))]
    pub slow_bound_n: f64,
    /// yaw moment per force and length (the sin(2 gamma) shape of the wind's moment)
    pub yaw_coefficient: f64,
}

impl Waves {
    /// What a scenario file's `[waves]` gives for a field it leaves out: no waves.
    pub fn file_default() -> Self {
        Waves {
            mean_force_n: 0.0,
            from_rad: 0.0,
            oscillation_std_n: 0.0,
            peak_frequency_radps: 0.8,
            damping_ratio: 0.1,
            slow_std_n_per_sqrt_s: 0.0,
            slow_bound_n: 0.0,
            yaw_coefficient: 0.05,
        }
    }
}

/// Current flowing *to* a compass direction (its set), with Gauss-Markov variations.
///
/// The scenario file's `[current]` table is generated from this struct ([`crate::schema`]).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, JsonSchema, Default)]
#[serde(deny_unknown_fields, default = "Current::file_default")]
pub struct Current {
    /// mean speed, m/s (at most 10: beyond the fastest tidal races)
    #[schemars(range(min = 0.0, max = 10.0))]
    pub speed_mps: f64,
    /// compass direction the current flows to
    pub to_rad: f64,
    /// standard deviation of the speed, m/s
    #[schemars(range(min = 0.0))]
    pub speed_std_mps: f64,
    /// the speed's time constant, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub speed_time_constant_s: f64,
    /// standard deviation of the direction
    #[schemars(range(min = 0.0))]
    pub direction_std_rad: f64,
    /// the direction's time constant, s
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub direction_time_constant_s: f64,
}

impl Current {
    /// What a scenario file's `[current]` gives for a field it leaves out: slack water.
    pub fn file_default() -> Self {
        Current {
            speed_mps: 0.0,
            to_rad: 0.0,
            speed_std_mps: 0.0,
            speed_time_constant_s: 300.0,
            direction_std_rad: 0.0,
            direction_time_constant_s: 300.0,
        }
    }
}

/// All weather of a scenario.
#[derive(Debug, Clone, Copy, Default)]
pub struct Weather {
    pub wind: Wind,
    pub waves: Waves,
    pub current: Current,
    /// From this time on every source's direction is turned by `change_rad` (clockwise):
    /// a sudden change of the weather's direction; 0 = never.
    pub change_time_s: f64,
    pub change_rad: f64,
}

/// A first-order Gauss-Markov process stepped exactly.
#[derive(Debug, Clone, Copy, Default)]
struct GaussMarkov {
    a: f64,
    b: f64,
    x: f64,
}

impl GaussMarkov {
    fn new<R: Rng>(std: f64, time_constant_s: f64, dt_s: f64, rng: &mut R) -> Self {
        if std <= 0.0 || time_constant_s <= 0.0 {
            return GaussMarkov::default();
        }
        let a = (-dt_s / time_constant_s).exp();
        let n: f64 = rng.sample(StandardNormal);
        GaussMarkov {
            a,
            b: std * (1.0 - a * a).sqrt(),
            x: std * n, // start in the stationary distribution
        }
    }

    #[inline]
    fn step<R: Rng>(&mut self, rng: &mut R) -> f64 {
        if self.b != 0.0 {
            let n: f64 = rng.sample(StandardNormal);
            self.x = self.a * self.x + self.b * n;
        }
        self.x
    }
}

/// The weather's random state, advanced once per integration step.
#[derive(Debug, Clone)]
pub struct WeatherState {
    cfg: Weather,
    dt_s: f64,
    gust: GaussMarkov,
    wind_dir: GaussMarkov,
    cur_speed: GaussMarkov,
    cur_dir: GaussMarkov,
    // wave filter states: x1, x2 (y = K_w x2) and the slow part o
    wave_x1: f64,
    wave_x2: f64,
    wave_gain: f64,
    wave_slow: f64,
    // sin_cos of the last direction of each source, recomputed only when it changes
    wind_dir_cache: (f64, f64, f64),
    cur_dir_cache: (f64, f64, f64),
    wave_dir_cache: (f64, f64, f64),
    elapsed_s: f64,
}

/// (sin, cos) of `angle`, reusing the cache when the angle has not changed.
#[inline]
fn sin_cos_cached(cache: &mut (f64, f64, f64), angle: f64) -> (f64, f64) {
    if cache.0 != angle {
        let (s, c) = angle.sin_cos();
        *cache = (angle, s, c);
    }
    (cache.1, cache.2)
}

/// The weather at one instant, for the log's truth columns.
#[derive(Debug, Clone, Copy, Default)]
pub struct WeatherSample {
    pub wind_speed_mps: f64,
    pub wind_from_rad: f64,
    pub current_speed_mps: f64,
    pub current_to_rad: f64,
    pub wave_force_n: f64,
    pub wave_from_rad: f64,
    pub input: WeatherInput,
}

impl WeatherState {
    pub fn new<R: Rng>(cfg: Weather, dt_s: f64, rng: &mut R) -> Self {
        let w = cfg.wind;
        let c = cfg.current;
        let v = cfg.waves;
        let gust = GaussMarkov::new(w.gust_std_mps, w.gust_time_constant_s, dt_s, rng);
        let wind_dir =
            GaussMarkov::new(w.direction_std_rad, w.direction_time_constant_s, dt_s, rng);
        let cur_speed = GaussMarkov::new(c.speed_std_mps, c.speed_time_constant_s, dt_s, rng);
        let cur_dir = GaussMarkov::new(c.direction_std_rad, c.direction_time_constant_s, dt_s, rng);
        // y = K x2 with var(x2) = q / (4 lambda omega) for unit white-noise intensity q = 1
        let (mut x1, mut x2, mut gain) = (0.0, 0.0, 0.0);
        if v.oscillation_std_n > 0.0 && v.peak_frequency_radps > 0.0 && v.damping_ratio > 0.0 {
            let var_x2 = 1.0 / (4.0 * v.damping_ratio * v.peak_frequency_radps);
            gain = v.oscillation_std_n / var_x2.sqrt();
            let n1: f64 = rng.sample(StandardNormal);
            let n2: f64 = rng.sample(StandardNormal);
            x2 = var_x2.sqrt() * n2;
            x1 = var_x2.sqrt() / v.peak_frequency_radps * n1;
        }
        WeatherState {
            cfg,
            dt_s,
            gust,
            wind_dir,
            cur_speed,
            cur_dir,
            wave_x1: x1,
            wave_x2: x2,
            wave_gain: gain,
            wave_slow: 0.0,
            wind_dir_cache: (f64::NAN, 0.0, 1.0),
            cur_dir_cache: (f64::NAN, 0.0, 1.0),
            wave_dir_cache: (f64::NAN, 0.0, 1.0),
            elapsed_s: 0.0,
        }
    }

    /// Advances every process by one step and returns the weather to hold over it.
    #[inline]
    pub fn step<R: Rng>(&mut self, rng: &mut R) -> WeatherSample {
        let cfg = &self.cfg;
        let dt = self.dt_s;
        let turn = if cfg.change_time_s > 0.0 && self.elapsed_s >= cfg.change_time_s - 1e-9 {
            cfg.change_rad
        } else {
            0.0
        };
        self.elapsed_s += dt;
        let wind_speed = (cfg.wind.speed_mps + self.gust.step(rng)).max(0.0);
        let wind_from = cfg.wind.from_rad + turn + self.wind_dir.step(rng);
        let cur_speed = (cfg.current.speed_mps + self.cur_speed.step(rng)).max(0.0);
        let cur_to = cfg.current.to_rad + turn + self.cur_dir.step(rng);
        let v = &cfg.waves;
        let mut wave_f = v.mean_force_n;
        if self.wave_gain != 0.0 {
            // semi-implicit Euler-Maruyama of the second-order filter
            let n: f64 = rng.sample(StandardNormal);
            let w = v.peak_frequency_radps;
            self.wave_x2 += dt * (-w * w * self.wave_x1 - 2.0 * v.damping_ratio * w * self.wave_x2)
                + dt.sqrt() * n;
            self.wave_x1 += dt * self.wave_x2;
            wave_f += self.wave_gain * self.wave_x2;
        }
        if v.slow_std_n_per_sqrt_s > 0.0 {
            let n: f64 = rng.sample(StandardNormal);
            let mut o = self.wave_slow + v.slow_std_n_per_sqrt_s * dt.sqrt() * n;
            let b = v.slow_bound_n;
            if b > 0.0 {
                // reflect at the bounds: a bounded random walk
                if o > b {
                    o = 2.0 * b - o;
                } else if o < -b {
                    o = -2.0 * b - o;
                }
                o = o.clamp(-b, b);
            }
            self.wave_slow = o;
            wave_f += o;
        }
        let (sw, cw) = sin_cos_cached(&mut self.wind_dir_cache, wind_from);
        let (sc, cc) = sin_cos_cached(&mut self.cur_dir_cache, cur_to);
        let wave_from = v.from_rad + turn;
        let (sv, cv) = sin_cos_cached(&mut self.wave_dir_cache, wave_from);
        WeatherSample {
            wind_speed_mps: wind_speed,
            wind_from_rad: wind_from,
            current_speed_mps: cur_speed,
            current_to_rad: cur_to,
            wave_force_n: wave_f,
            wave_from_rad: wave_from,
            input: {
                let mut input = WeatherInput {
                    // the air moves away from where the wind comes from
                    wind_north_mps: -wind_speed * cw,
                    wind_east_mps: -wind_speed * sw,
                    air_density_kgpm3: cfg.wind.air_density_kgpm3,
                    current_north_mps: cur_speed * cc,
                    current_east_mps: cur_speed * sc,
                    ..WeatherInput::default()
                };
                input.set_wave(-wave_f * cv, -wave_f * sv, v.yaw_coefficient);
                input
            },
        }
    }
}
