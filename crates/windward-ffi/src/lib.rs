//! windward's C ABI: the streaming estimator for C and C++ (drive and helm controllers on
//! embedded Linux, ArduPilot, pypilot), behind one header, `include/windward.h`, generated
//! from this file by cbindgen (a test fails when the committed header is stale).
//!
//! The surface is small and versioned ([`WW_ABI_VERSION`]): create an estimator from a
//! vessel (the core's form, JSON or TOML text; `windward vessels NAME --core` writes it) and
//! a method (a name, or the method's JSON with its options), feed it one [`WwSample`] at a
//! time, read one [`WwEstimate`] back; reset, free, and the version. docs/embedding.md
//! documents it with a C example.
//!
//! Rules of the boundary:
//! * Everything is allocated at creation; [`ww_estimator_update`] and
//!   [`ww_estimator_reset`] allocate nothing (the core's per-sample functions do not, and
//!   the state is a fixed-size value: [`ww_estimator_state_size`]).
//! * No panic crosses it: every entry point catches one and returns
//!   [`WwResult::Internal`]; an estimator that panicked answers so until it is reset.
//! * Errors are a [`WwResult`] code, and at creation a one-line message written into the
//!   caller's buffer (field, value, what was expected, as everywhere in windward).
//! * SI units and radians, as inside the core; NaN for a signal that is missing
//!   ([`ww_sample_init`] fills a sample with NaN).
//!
//! The C functions are `unsafe` for Rust callers: they take raw pointers that the caller
//! promises valid (or null, which is refused).
#![allow(clippy::missing_safety_doc)] // the contract of every pointer is in docs/embedding.md

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use windward_core::advice::Advisor;
use windward_core::estimators::{Method, MethodConfig, Pipeline, Sample, Status};
use windward_core::model::Vessel;
use windward_core::thruster::Mount;

/// The ABI's version: raised whenever a struct, a constant or a signature changes.
pub const WW_ABI_VERSION: u32 = 1;
/// The most thrusters a vessel may have: the length of [`WwSample`]'s per-thruster arrays.
pub const WW_MAX_THRUSTERS: usize = 8;
/// Longest thruster id, bytes, with its terminating NUL ([`WwThruster::id`]).
pub const WW_ID_LEN: usize = 32;

/// A thruster's helm is logged as throttle (0-1) and gear (-1, 0, 1).
pub const WW_SIGNAL_THROTTLE: u32 = 1;
/// A thruster's helm is logged as shaft speed, rpm (signed: negative astern).
pub const WW_SIGNAL_RPM: u32 = 2;
/// A thruster steers: its angle is the steering angle, rad.
pub const WW_SIGNAL_STEERING: u32 = 4;
/// A thruster is an azimuth: its angle is the azimuth angle, rad.
pub const WW_SIGNAL_AZIMUTH: u32 = 8;

const _: () = assert!(WW_MAX_THRUSTERS == windward_core::MAX_THRUSTERS);

/// What an entry point says.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WwResult {
    Ok = 0,
    /// a pointer that must not be null was null
    NullArgument = -1,
    /// a text was not UTF-8
    InvalidText = -2,
    /// the vessel could not be read or is not a valid vessel (message at creation)
    InvalidVessel = -3,
    /// the method could not be read or is not a valid method (message at creation)
    InvalidMethod = -4,
    /// an index beyond the vessel's thrusters
    OutOfRange = -5,
    /// windward failed inside (a caught panic); the estimator answers so until reset
    Internal = -6,
}

/// Is the estimate to be trusted yet? (docs/estimators.md)
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WwStatus {
    /// not enough data yet: the window or the filter has not settled
    Converging = 0,
    Ok = 1,
    /// the force is too small, or its direction too uncertain, to mean anything
    Unobservable = 2,
    /// the data contradict the boat's model
    ModelDoubt = 3,
}

impl From<Status> for WwStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::Converging => WwStatus::Converging,
            Status::Ok => WwStatus::Ok,
            Status::Unobservable => WwStatus::Unobservable,
            Status::ModelDoubt => WwStatus::ModelDoubt,
        }
    }
}

/// One sample of what the boat logs: SI units and radians, NaN where a signal is missing.
/// Per-thruster arrays are in the vessel's thruster order; entries beyond its thrusters are
/// ignored.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WwSample {
    /// time, s (any epoch; non-decreasing)
    pub time_s: f64,
    /// position north and east of any fixed origin, m
    pub north_m: f64,
    pub east_m: f64,
    /// heading, clockwise from true north, rad
    pub heading_rad: f64,
    /// surge and sway velocity over ground in the body frame, m/s
    pub u_mps: f64,
    pub v_mps: f64,
    /// yaw rate, rad/s
    pub r_radps: f64,
    /// an anemometer's true wind as the air's velocity (where it blows to), NED, m/s; read
    /// only by `kalman` with `wind_sensor`
    pub wind_north_mps: f64,
    pub wind_east_mps: f64,
    /// throttle, 0-1 (with `gear`), for a thruster with [`WW_SIGNAL_THROTTLE`]
    pub throttle: [f64; WW_MAX_THRUSTERS],
    /// gear: -1 astern, 0 neutral, 1 ahead
    pub gear: [f64; WW_MAX_THRUSTERS],
    /// shaft speed, rpm, for a thruster with [`WW_SIGNAL_RPM`]
    pub shaft_rpm: [f64; WW_MAX_THRUSTERS],
    /// steering or azimuth angle, rad, for a thruster that turns
    pub angle_rad: [f64; WW_MAX_THRUSTERS],
}

impl WwSample {
    /// The core's sample of the first `n` thrusters.
    fn to_core(self, n: usize) -> Sample {
        let mut core = Sample {
            time_s: self.time_s,
            north_m: self.north_m,
            east_m: self.east_m,
            heading_rad: self.heading_rad,
            u_mps: self.u_mps,
            v_mps: self.v_mps,
            r_radps: self.r_radps,
            wind_north_mps: self.wind_north_mps,
            wind_east_mps: self.wind_east_mps,
            ..Sample::default()
        };
        core.throttle[..n].copy_from_slice(&self.throttle[..n]);
        core.gear[..n].copy_from_slice(&self.gear[..n]);
        core.shaft_rpm[..n].copy_from_slice(&self.shaft_rpm[..n]);
        core.angle_rad[..n].copy_from_slice(&self.angle_rad[..n]);
        core
    }
}

/// The core's sample as the ABI's (for Rust callers, the tests and the benchmark).
impl From<&Sample> for WwSample {
    fn from(s: &Sample) -> Self {
        WwSample {
            time_s: s.time_s,
            north_m: s.north_m,
            east_m: s.east_m,
            heading_rad: s.heading_rad,
            u_mps: s.u_mps,
            v_mps: s.v_mps,
            r_radps: s.r_radps,
            wind_north_mps: s.wind_north_mps,
            wind_east_mps: s.wind_east_mps,
            throttle: s.throttle,
            gear: s.gear,
            shaft_rpm: s.shaft_rpm,
            angle_rad: s.angle_rad,
        }
    }
}

/// What the estimator says at a sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WwEstimate {
    /// compass direction the lumped weather force comes from, [0, 2 pi) rad; NaN before the
    /// first estimate
    pub weather_from_rad: f64,
    /// the same relative to the bow, [-pi, pi): 0 from ahead, +pi/2 from starboard
    pub relative_rad: f64,
    /// size of the lumped force, N (NaN where the method gives none)
    pub force_n: f64,
    /// 1-sigma uncertainty of the direction, rad (the boat model's uncertainty included)
    pub sigma_rad: f64,
    pub status: WwStatus,
    /// 1 when the sample lacked something the method needs (the state was held), else 0
    pub skipped: u8,
    /// the Kalman filter's misfit z-score (docs/estimators.md); NaN for methods without one
    pub misfit: f64,
    /// advice: the heading with the bow into the weather, rad (NaN unless the status is ok)
    pub suggested_heading_rad: f64,
    /// advice: the summed thrust the model predicts that heading saves, % (NaN unless ok,
    /// and unless asked for: [`ww_estimator_set_thrust_advice`])
    pub thrust_saving_pct: f64,
}

/// A thruster as the estimator reads it: its id and which signals its helm gives.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WwThruster {
    /// the vessel's thruster id, NUL-terminated (the log's column prefix, e.g. "port")
    pub id: [c_char; WW_ID_LEN],
    /// [`WW_SIGNAL_THROTTLE`] or [`WW_SIGNAL_RPM`], with [`WW_SIGNAL_STEERING`] or
    /// [`WW_SIGNAL_AZIMUTH`] for a thruster that turns
    pub signals: u32,
}

type State = <Pipeline as Method>::State;

/// A streaming estimator: one vessel, one method (opaque to C).
pub struct WwEstimator {
    pipe: Pipeline,
    state: State,
    initial: State,
    advisor: Advisor,
    thrusters: Vec<WwThruster>,
    poisoned: bool,
    thrust_advice: bool,
}

/// The library's version, e.g. "0.1.0" (static; do not free).
#[no_mangle]
pub extern "C" fn ww_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The ABI's version ([`WW_ABI_VERSION`]): compare it with the header's before use.
#[no_mangle]
pub extern "C" fn ww_abi_version() -> u32 {
    WW_ABI_VERSION
}

/// Fills a sample with NaN: every signal missing until set.
#[no_mangle]
pub unsafe extern "C" fn ww_sample_init(sample: *mut WwSample) -> WwResult {
    let Some(s) = (unsafe { sample.as_mut() }) else {
        return WwResult::NullArgument;
    };
    let nan = [f64::NAN; WW_MAX_THRUSTERS];
    *s = WwSample {
        time_s: f64::NAN,
        north_m: f64::NAN,
        east_m: f64::NAN,
        heading_rad: f64::NAN,
        u_mps: f64::NAN,
        v_mps: f64::NAN,
        r_radps: f64::NAN,
        wind_north_mps: f64::NAN,
        wind_east_mps: f64::NAN,
        throttle: nan,
        gear: nan,
        shaft_rpm: nan,
        angle_rad: nan,
    };
    WwResult::Ok
}

/// Writes `msg` into the caller's buffer of `len` bytes, NUL-terminated (cut if longer).
unsafe fn write_message(buf: *mut c_char, len: usize, msg: &str) {
    if buf.is_null() || len == 0 {
        return;
    }
    let n = msg.len().min(len - 1);
    // cut on a character boundary
    let n = (0..=n)
        .rev()
        .find(|&k| msg.is_char_boundary(k))
        .unwrap_or(0);
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
        *buf.add(n) = 0;
    }
}

unsafe fn text<'a>(p: *const c_char) -> Result<&'a str, WwResult> {
    if p.is_null() {
        return Err(WwResult::NullArgument);
    }
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| WwResult::InvalidText)
}

/// A vessel in the core's form, JSON (starting with `{`) or TOML.
fn parse_vessel(t: &str) -> Result<Vessel, String> {
    let v: Vessel = if t.trim_start().starts_with('{') {
        serde_json::from_str(t).map_err(|e| format!("vessel (JSON): {e}"))?
    } else {
        toml::from_str(t).map_err(|e| format!("vessel (TOML): {}", e.message()))?
    };
    windward_core::model::Model::new(v.clone()).map_err(|e| e.to_string())?;
    Ok(v)
}

/// A method: its name (`kalman`, `baseline`, ...: docs/estimators.md), or its JSON with its
/// options (`{"name": "kalman", "rls_lambda_per_s": 0.95, "kalman": {...}}`).
fn parse_method(t: &str) -> Result<MethodConfig, String> {
    let t = t.trim();
    if t.starts_with('{') {
        serde_json::from_str(t).map_err(|e| format!("method (JSON): {e}"))
    } else {
        serde_json::from_value(serde_json::json!({ "name": t })).map_err(|e| format!("method: {e}"))
    }
}

fn thruster_of(t: &windward_core::thruster::Thruster) -> Result<WwThruster, String> {
    if t.id.len() >= WW_ID_LEN || t.id.contains('\0') {
        return Err(format!(
            "thrusters.id: {:?} is not usable; expected at most {} bytes",
            t.id,
            WW_ID_LEN - 1
        ));
    }
    let mut id = [0 as c_char; WW_ID_LEN];
    for (d, b) in id.iter_mut().zip(t.id.bytes()) {
        *d = b as c_char;
    }
    let mut signals = if t.map.uses_throttle() {
        WW_SIGNAL_THROTTLE
    } else {
        WW_SIGNAL_RPM
    };
    signals |= match t.mount {
        Mount::Steerable { .. } => WW_SIGNAL_STEERING,
        Mount::Azimuth { .. } => WW_SIGNAL_AZIMUTH,
        Mount::Fixed { .. } => 0,
    };
    Ok(WwThruster { id, signals })
}

fn create(vessel: &str, method: &str) -> Result<WwEstimator, (WwResult, String)> {
    let v = parse_vessel(vessel).map_err(|m| (WwResult::InvalidVessel, m))?;
    let cfg = parse_method(method).map_err(|m| (WwResult::InvalidMethod, m))?;
    let pipe = Pipeline::new(&cfg, &v).map_err(|e| (WwResult::InvalidMethod, e.to_string()))?;
    let advisor = Advisor::new(&v, 0.0).map_err(|e| (WwResult::InvalidVessel, e.to_string()))?;
    let thrusters = v
        .thrusters
        .iter()
        .map(thruster_of)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|m| (WwResult::InvalidVessel, m))?;
    let state = pipe.init();
    Ok(WwEstimator {
        initial: state.clone(),
        state,
        pipe,
        advisor,
        thrusters,
        poisoned: false,
        thrust_advice: false,
    })
}

/// Creates an estimator for a vessel (the core's form: JSON or TOML text) and a method (a
/// name or its JSON), NUL-terminated UTF-8. On success `*out` is the estimator (free it with
/// [`ww_estimator_free`]); on failure `*out` is null and a one-line message is written into
/// `err` (`err_len` bytes; `err` may be null).
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_new(
    vessel: *const c_char,
    method: *const c_char,
    out: *mut *mut WwEstimator,
    err: *mut c_char,
    err_len: usize,
) -> WwResult {
    if out.is_null() {
        return WwResult::NullArgument;
    }
    unsafe { *out = std::ptr::null_mut() };
    let run = || -> Result<Box<WwEstimator>, (WwResult, String)> {
        let v = unsafe { text(vessel) }.map_err(|r| (r, "vessel: not a UTF-8 text".into()))?;
        let m = unsafe { text(method) }.map_err(|r| (r, "method: not a UTF-8 text".into()))?;
        create(v, m).map(Box::new)
    };
    match catch_unwind(AssertUnwindSafe(run)) {
        Ok(Ok(est)) => {
            unsafe { *out = Box::into_raw(est) };
            WwResult::Ok
        }
        Ok(Err((code, msg))) => {
            unsafe { write_message(err, err_len, &msg) };
            code
        }
        Err(_) => {
            unsafe { write_message(err, err_len, "windward: internal error (a panic)") };
            WwResult::Internal
        }
    }
}

/// Frees an estimator (null is ignored).
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_free(est: *mut WwEstimator) {
    if !est.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(est) })));
    }
}

/// Back to the state at creation (as if no sample had come); clears a caught panic.
/// Allocates nothing.
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_reset(est: *mut WwEstimator) -> WwResult {
    let Some(e) = (unsafe { est.as_mut() }) else {
        return WwResult::NullArgument;
    };
    e.state.clone_from(&e.initial);
    e.poisoned = false;
    WwResult::Ok
}

/// One sample in, one estimate out; the estimator keeps its state. Allocates nothing.
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_update(
    est: *mut WwEstimator,
    sample: *const WwSample,
    out: *mut WwEstimate,
) -> WwResult {
    let (Some(e), Some(s), Some(o)) = (
        unsafe { est.as_mut() },
        unsafe { sample.as_ref() },
        unsafe { out.as_mut() },
    ) else {
        return WwResult::NullArgument;
    };
    if e.poisoned {
        return WwResult::Internal;
    }
    let step = catch_unwind(AssertUnwindSafe(|| {
        let core = s.to_core(e.thrusters.len());
        let est = e.pipe.update(&mut e.state, &core);
        let (suggested, saving) = if !e.thrust_advice {
            (e.advisor.suggest(&est, s.heading_rad), f64::NAN)
        } else {
            let a = e.advisor.advise(&est, s.heading_rad);
            (a.suggested_heading_rad, a.thrust_saving_pct)
        };
        WwEstimate {
            weather_from_rad: est.weather_from_rad,
            relative_rad: est.relative_rad,
            force_n: est.force_n,
            sigma_rad: est.sigma_rad,
            status: est.status.into(),
            skipped: est.skipped as u8,
            misfit: est.misfit,
            suggested_heading_rad: suggested,
            thrust_saving_pct: saving,
        }
    }));
    match step {
        Ok(estimate) => {
            *o = estimate;
            WwResult::Ok
        }
        Err(_) => {
            e.poisoned = true;
            WwResult::Internal
        }
    }
}

/// Whether [`WwEstimate::thrust_saving_pct`] is computed (`on` non-zero; off at creation):
/// the prediction allocates the thrust at two headings through the vessel's allocation, about
/// half a microsecond a sample, which a controller that only wants the direction need not pay.
/// Allocates nothing.
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_set_thrust_advice(est: *mut WwEstimator, on: u8) -> WwResult {
    let Some(e) = (unsafe { est.as_mut() }) else {
        return WwResult::NullArgument;
    };
    e.thrust_advice = on != 0;
    WwResult::Ok
}

/// The size of the estimator's state, bytes: fixed at creation (no per-sample growth).
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_state_size(est: *const WwEstimator) -> usize {
    match unsafe { est.as_ref() } {
        Some(_) => std::mem::size_of::<State>(),
        None => 0,
    }
}

/// How many thrusters the vessel has (0 for null).
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_thruster_count(est: *const WwEstimator) -> usize {
    unsafe { est.as_ref() }.map_or(0, |e| e.thrusters.len())
}

/// Thruster `index`'s id and signals, in the vessel's order.
#[no_mangle]
pub unsafe extern "C" fn ww_estimator_thruster(
    est: *const WwEstimator,
    index: usize,
    out: *mut WwThruster,
) -> WwResult {
    let (Some(e), Some(o)) = (unsafe { est.as_ref() }, unsafe { out.as_mut() }) else {
        return WwResult::NullArgument;
    };
    match e.thrusters.get(index) {
        Some(t) => {
            *o = *t;
            WwResult::Ok
        }
        None => WwResult::OutOfRange,
    }
}

/// What a result code means, one line (static; do not free): the message of every error
/// that has no buffer of its own (those of `ww_estimator_new` are more precise).
#[no_mangle]
pub extern "C" fn ww_result_message(result: WwResult) -> *const c_char {
    let s: &'static str = match result {
        WwResult::Ok => "ok\0",
        WwResult::NullArgument => "a pointer argument was null; expected a valid pointer\0",
        WwResult::InvalidText => "a text was not UTF-8; expected NUL-terminated UTF-8\0",
        WwResult::InvalidVessel => "the vessel is not valid; expected windward's core form\0",
        WwResult::InvalidMethod => "the method is not valid; expected a method's name or JSON\0",
        WwResult::OutOfRange => "the index is beyond the vessel's thrusters\0",
        WwResult::Internal => {
            "windward failed inside (a caught panic); reset the estimator to use it again\0"
        }
    };
    s.as_ptr().cast()
}

/// The name of a status ("converging", "ok", "unobservable", "model-doubt"; static).
#[no_mangle]
pub extern "C" fn ww_status_name(status: WwStatus) -> *const c_char {
    let s: &'static str = match status {
        WwStatus::Converging => "converging\0",
        WwStatus::Ok => "ok\0",
        WwStatus::Unobservable => "unobservable\0",
        WwStatus::ModelDoubt => "model-doubt\0",
    };
    s.as_ptr().cast()
}
