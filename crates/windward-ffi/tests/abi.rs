//! The C ABI's contract, called as C calls it: null pointers refused, errors as codes with a
//! one-line message that fits the caller's buffer, reset equal to a fresh estimator, the
//! estimate equal to the core's streaming one, and no allocation per sample.
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

use windward::*;
use windward_core::estimators::{MethodConfig, Pipeline, Streaming, METHOD_NAMES};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const SCENARIO: &str = include_str!("../../windward-core/tests/data/thesis-quarter-turn.json");

fn scenario() -> windward_core::sim::Scenario {
    let mut scn: windward_core::sim::Scenario =
        serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
            .unwrap()
            .resolve()
            .unwrap();
    scn.duration_s = 60.0;
    scn
}

fn vessel_json() -> CString {
    let v: serde_json::Value = serde_json::from_str(SCENARIO).unwrap();
    CString::new(v["vessel"].to_string()).unwrap()
}

fn new(vessel: &CString, method: &str) -> Result<*mut WwEstimator, (WwResult, String)> {
    let m = CString::new(method).unwrap();
    let mut est = null_mut();
    let mut err = [0 as c_char; 256];
    let r =
        unsafe { ww_estimator_new(vessel.as_ptr(), m.as_ptr(), &mut est, err.as_mut_ptr(), 256) };
    if r == WwResult::Ok {
        Ok(est)
    } else {
        assert!(est.is_null());
        let msg = unsafe { CStr::from_ptr(err.as_ptr()) }
            .to_str()
            .unwrap()
            .to_string();
        Err((r, msg))
    }
}

fn c_sample(s: &windward_core::estimators::Sample) -> WwSample {
    WwSample::from(s)
}

fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b
}

#[test]
fn every_method_through_the_abi_equals_the_cores_streaming_estimate() {
    let scn = scenario();
    let log = windward_core::sim::run(&scn).unwrap();
    let samples = log.samples(&scn.vessel).unwrap();
    let vj = vessel_json();
    for name in METHOD_NAMES.iter().filter(|n| **n != "arx") {
        let est = new(&vj, name).unwrap();
        let cfg: MethodConfig =
            serde_json::from_value(serde_json::json!({ "name": name })).unwrap();
        let mut core = Streaming::new(Pipeline::new(&cfg, &scn.vessel).unwrap());
        let mut out = std::mem::MaybeUninit::<WwEstimate>::uninit();
        for s in &samples {
            let c = c_sample(s);
            assert_eq!(
                unsafe { ww_estimator_update(est, &c, out.as_mut_ptr()) },
                WwResult::Ok
            );
            let o = unsafe { out.assume_init() };
            let e = core.update(s);
            assert!(same(o.weather_from_rad, e.weather_from_rad), "{name}");
            assert!(same(o.sigma_rad, e.sigma_rad), "{name}");
            assert!(same(o.force_n, e.force_n), "{name}");
            assert_eq!(o.status as u8, e.status as u8, "{name}");
            assert_eq!(o.skipped != 0, e.skipped, "{name}");
        }
        unsafe { ww_estimator_free(est) };
    }
}

#[test]
fn updates_and_resets_allocate_nothing_and_a_reset_starts_afresh() {
    let scn = scenario();
    let log = windward_core::sim::run(&scn).unwrap();
    let samples: Vec<WwSample> = log
        .samples(&scn.vessel)
        .unwrap()
        .iter()
        .map(c_sample)
        .collect();
    let est = new(&vessel_json(), "kalman").unwrap();
    let mut first = vec![];
    let mut out = std::mem::MaybeUninit::<WwEstimate>::uninit();
    for s in &samples {
        unsafe { ww_estimator_update(est, s, out.as_mut_ptr()) };
        first.push(unsafe { out.assume_init() });
    }
    let mut again = Vec::with_capacity(samples.len());
    let before = allocations();
    assert_eq!(unsafe { ww_estimator_reset(est) }, WwResult::Ok);
    for s in &samples {
        unsafe { ww_estimator_update(est, s, out.as_mut_ptr()) };
        again.push(unsafe { out.assume_init() });
    }
    assert_eq!(allocations() - before, 0, "allocations in reset and update");
    for (a, b) in first.iter().zip(&again) {
        assert!(same(a.weather_from_rad, b.weather_from_rad) && same(a.sigma_rad, b.sigma_rad));
    }
    assert!(unsafe { ww_estimator_state_size(est) } > 0);
    unsafe { ww_estimator_free(est) };
}

#[test]
fn null_pointers_and_bad_text_are_refused_with_a_code() {
    let vj = vessel_json();
    let m = CString::new("kalman").unwrap();
    let mut est = null_mut();
    unsafe {
        assert_eq!(
            ww_estimator_new(null(), m.as_ptr(), &mut est, null_mut(), 0),
            WwResult::NullArgument
        );
        assert_eq!(
            ww_estimator_new(vj.as_ptr(), m.as_ptr(), null_mut(), null_mut(), 0),
            WwResult::NullArgument
        );
        let bad = [0xffu8, 0xfe, 0];
        assert_eq!(
            ww_estimator_new(bad.as_ptr().cast(), m.as_ptr(), &mut est, null_mut(), 0),
            WwResult::InvalidText
        );
        assert!(est.is_null());
        let mut out = std::mem::MaybeUninit::<WwEstimate>::uninit();
        assert_eq!(
            ww_estimator_update(null_mut(), null(), out.as_mut_ptr()),
            WwResult::NullArgument
        );
        assert_eq!(ww_estimator_reset(null_mut()), WwResult::NullArgument);
        assert_eq!(ww_sample_init(null_mut()), WwResult::NullArgument);
        assert_eq!(ww_estimator_thruster_count(null()), 0);
        ww_estimator_free(null_mut()); // ignored
        for code in [
            WwResult::Ok,
            WwResult::NullArgument,
            WwResult::InvalidText,
            WwResult::InvalidVessel,
            WwResult::InvalidMethod,
            WwResult::OutOfRange,
            WwResult::Internal,
        ] {
            let m = CStr::from_ptr(ww_result_message(code)).to_str().unwrap();
            assert!(!m.is_empty() && !m.contains('\n'));
        }
    }
}

#[test]
fn bad_vessels_and_methods_say_what_in_one_line_within_the_buffer() {
    let vj = vessel_json();
    let (code, msg) = new(&vj, "kalmann").unwrap_err();
    assert_eq!(code, WwResult::InvalidMethod);
    assert!(
        msg.contains("kalmann") && msg.contains("one of") && !msg.contains('\n'),
        "{msg}"
    );
    let (code, msg) = new(&vj, r#"{"name": "kalman", "rls_lambda_per_s": 2.0}"#).unwrap_err();
    assert_eq!(code, WwResult::InvalidMethod);
    assert!(msg.contains("rls_lambda_per_s"), "{msg}");
    let bad = CString::new(r#"{"name": "x"}"#).unwrap();
    let (code, msg) = new(&bad, "kalman").unwrap_err();
    assert_eq!(code, WwResult::InvalidVessel);
    assert!(msg.starts_with("vessel (JSON)"), "{msg}");
    let toml = CString::new("name = 'x'\nlength_m = [").unwrap();
    assert_eq!(new(&toml, "kalman").unwrap_err().0, WwResult::InvalidVessel);
    // a buffer too small: cut, still NUL-terminated
    let m = CString::new("kalmann").unwrap();
    let mut est = null_mut();
    let mut err = [1 as c_char; 8];
    unsafe { ww_estimator_new(vj.as_ptr(), m.as_ptr(), &mut est, err.as_mut_ptr(), 8) };
    assert_eq!(err[7], 0);
    assert_eq!(unsafe { CStr::from_ptr(err.as_ptr()) }.to_bytes().len(), 7);
}

#[test]
fn thrusters_versions_and_status_names_are_what_the_core_says() {
    let est = new(&vessel_json(), "baseline").unwrap();
    let n = unsafe { ww_estimator_thruster_count(est) };
    assert_eq!(n, scenario().vessel.thrusters.len());
    let mut t = std::mem::MaybeUninit::<WwThruster>::uninit();
    for i in 0..n {
        assert_eq!(
            unsafe { ww_estimator_thruster(est, i, t.as_mut_ptr()) },
            WwResult::Ok
        );
        let t = unsafe { t.assume_init() };
        let id = unsafe { CStr::from_ptr(t.id.as_ptr()) }.to_str().unwrap();
        assert_eq!(id, scenario().vessel.thrusters[i].id);
        assert_ne!(t.signals & (WW_SIGNAL_THROTTLE | WW_SIGNAL_RPM), 0);
    }
    assert_eq!(
        unsafe { ww_estimator_thruster(est, n, t.as_mut_ptr()) },
        WwResult::OutOfRange
    );
    unsafe { ww_estimator_free(est) };
    assert_eq!(ww_abi_version(), WW_ABI_VERSION);
    let v = unsafe { CStr::from_ptr(ww_version()) }.to_str().unwrap();
    assert_eq!(v, env!("CARGO_PKG_VERSION"));
    for (code, status) in windward_core::estimators::Status::ALL.iter().enumerate() {
        let s: WwStatus = (*status).into();
        assert_eq!(s as usize, code);
        let name = unsafe { CStr::from_ptr(ww_status_name(s)) }
            .to_str()
            .unwrap();
        assert_eq!(name, status.as_str());
    }
}
