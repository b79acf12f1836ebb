//! The C ABI's cost beside the core's own: one hour of thesis-quarter-turn at 10 Hz, each
//! method run through `ww_estimator_update` and through the core's `Method::update` on the
//! same samples, alternately, best of 7 each (`cargo run --release -p windward-ffi --example
//! ffi_speed`). benchmarks/bench_ffi.py times the same through a C program.
use std::ffi::CString;
use std::time::Instant;

use windward::*;
use windward_core::estimators::{self, Method, MethodConfig, Pipeline, METHOD_NAMES};

fn main() {
    let text = include_str!("../../windward-core/tests/data/thesis-quarter-turn.json");
    let mut scn: windward_core::sim::Scenario =
        serde_json::from_str::<windward_core::scenario::ScenarioSpec>(text)
            .expect("scenario")
            .resolve()
            .expect("scenario");
    scn.duration_s = 3600.0;
    let log = windward_core::sim::run(&scn).expect("runs");
    let samples = log.samples(&scn.vessel).expect("columns");
    let c_samples: Vec<WwSample> = samples.iter().map(WwSample::from).collect();
    let v: serde_json::Value = serde_json::from_str(text).expect("json");
    let vessel = CString::new(v["vessel"].to_string()).expect("text");
    let n = samples.len() as f64;
    println!(
        "{:<22} {:>10} {:>10} {:>7}",
        "method", "core us", "C ABI us", "ratio"
    );
    for name in METHOD_NAMES.iter().filter(|m| **m != "arx") {
        let cfg: MethodConfig =
            serde_json::from_value(serde_json::json!({ "name": name })).expect("method");
        let pipe = Pipeline::new(&cfg, &scn.vessel).expect("pipeline");
        let method = CString::new(*name).expect("text");
        let mut est = std::ptr::null_mut();
        let r = unsafe {
            ww_estimator_new(
                vessel.as_ptr(),
                method.as_ptr(),
                &mut est,
                std::ptr::null_mut(),
                0,
            )
        };
        assert_eq!(r, WwResult::Ok);
        let mut out = vec![unsafe { std::mem::zeroed::<WwEstimate>() }; samples.len()];
        let (mut core_best, mut abi_best) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..7 {
            let t0 = Instant::now();
            let e = estimators::run(&pipe, &samples);
            core_best = core_best.min(t0.elapsed().as_secs_f64());
            std::hint::black_box(e);
            unsafe { ww_estimator_reset(est) };
            let t0 = Instant::now();
            for (s, o) in c_samples.iter().zip(out.iter_mut()) {
                unsafe { ww_estimator_update(est, s, o) };
            }
            abi_best = abi_best.min(t0.elapsed().as_secs_f64());
            std::hint::black_box(&out);
        }
        let _ = pipe.init();
        unsafe { ww_estimator_free(est) };
        println!(
            "{name:<22} {:>10.3} {:>10.3} {:>7.3}",
            core_best / n * 1e6,
            abi_best / n * 1e6,
            abi_best / core_best
        );
    }
}
