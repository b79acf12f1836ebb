//! The simulator allocates only before its loop: the number of heap allocations of a run
//! does not grow with the number of steps (the log's columns are reserved up front). The
//! estimators allocate nothing per sample.
//!
//! Allocations are counted per thread (the test harness's own threads allocate at times of
//! their choosing, which made a global count flaky on a loaded machine).
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use windward_core::estimators::{MethodConfig, Pipeline, Streaming, METHOD_NAMES};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // try_with: a thread being torn down has no counter left, and must not panic here
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const SCENARIO: &str = include_str!("data/thesis-quarter-turn.json");

fn allocations_of_run(duration_s: f64) -> usize {
    allocations_of(SCENARIO, duration_s)
}

fn allocations_of(json: &str, duration_s: f64) -> usize {
    let mut scn: windward_core::sim::Scenario =
        serde_json::from_str::<windward_core::scenario::ScenarioSpec>(json)
            .unwrap()
            .resolve()
            .unwrap();
    scn.duration_s = duration_s;
    let before = allocations();
    let log = windward_core::sim::run(&scn).unwrap();
    let after = allocations();
    assert!(!log.is_empty());
    after - before
}

#[test]
fn allocations_do_not_grow_with_the_number_of_steps() {
    let short = allocations_of_run(20.0);
    let long = allocations_of_run(200.0);
    assert_eq!(
        short, long,
        "a run of 10x the steps made {long} allocations against {short}"
    );
}

#[test]
fn the_estimator_in_the_loop_and_the_weather_optimal_heading_allocate_nothing_per_step() {
    // feed-forward and the weather-optimal heading with its least-thrust search (every
    // 5 s): a run of 10x the steps makes no more allocations
    let mut spec: serde_json::Value = serde_json::from_str(SCENARIO).unwrap();
    let c = spec["controller"].as_object_mut().unwrap();
    c.insert("feed_forward".into(), "kalman".into());
    c.insert("heading_mode".into(), "weather-optimal".into());
    let json = spec.to_string();
    let (short, long) = (allocations_of(&json, 20.0), allocations_of(&json, 200.0));
    assert_eq!(
        short, long,
        "a run of 10x the steps made {long} allocations against {short}"
    );
}

#[test]
fn no_estimator_allocates_per_sample() {
    let scn: windward_core::sim::Scenario =
        serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
            .unwrap()
            .resolve()
            .unwrap();
    let log = windward_core::sim::run(&scn).unwrap();
    let samples = log.samples(&scn.vessel).unwrap();
    let arx: windward_core::estimators::arx::ArxModel = serde_json::from_str(
        r#"{"dt_s": 0.1, "a": [[[-0.98, 0.0], [0.0, -0.96]]], "b": [[[2e-5, 0.0], [0.0, 4e-5]]], "nk": 1}"#,
    )
    .unwrap();
    let mut scales = windward_core::estimators::kalman::KalmanSettings::default();
    scales.environment.thrust_scales = true;
    // and every method again on the vessel with its thrusters' errors correlated (a
    // calibrated vessel's `uncertainty_correlation`)
    let mut correlated = scn.vessel.clone();
    let names: Vec<String> = correlated
        .thrusters
        .iter()
        .flat_map(|t| ["gain", "reverse_factor", "idle_ahead"].map(|p| format!("{}.{p}", t.id)))
        .collect();
    let n = names.len();
    correlated.uncertainty_correlation = Some(windward_core::thruster::UncertaintyCorrelation {
        parameters: names,
        matrix: (0..n)
            .map(|a| (0..n).map(|b| if a == b { 1.0 } else { 0.3 }).collect())
            .collect(),
    });
    assert!(windward_core::estimators::correlation_matrix(&correlated)
        .unwrap()
        .is_some());
    let runs = METHOD_NAMES
        .iter()
        .map(|n| (*n, None, &scn.vessel))
        .chain([("kalman", Some(scales), &scn.vessel)])
        .chain(METHOD_NAMES.iter().map(|n| (*n, None, &correlated)));
    for (name, kalman, vessel) in runs {
        let cfg = MethodConfig {
            name: name.to_string(),
            rls_lambda_per_s: Some(0.95),
            arx: Some(arx.clone()),
            kalman,
            model_check: true,
        };
        let mut est = Streaming::new(Pipeline::new(&cfg, vessel).unwrap());
        let before = allocations();
        for s in &samples {
            est.update(s);
        }
        let made = allocations() - before;
        assert_eq!(
            made,
            0,
            "{name}: {made} allocations over {} samples",
            samples.len()
        );
    }
}

#[test]
fn the_advice_allocates_nothing_per_sample_even_when_it_searches_a_yaw_moment() {
    use windward_core::advice::Advisor;
    use windward_core::estimators::{Estimate, Status};
    // a RIB held 70 deg off the weather: its force needs a yaw moment, which the advice
    // searches for (advice.rs)
    let v: windward_core::model::Vessel =
        serde_json::from_str(include_str!("data/vessel-rib-7m.json")).unwrap();
    let adv = Advisor::new(&v, 0.0).unwrap();
    let est = Estimate {
        weather_from_rad: 70f64.to_radians(),
        force_n: 200.0,
        status: Status::Ok,
        ..Default::default()
    };
    let before = allocations();
    let mut saving = 0.0;
    for k in 0..100 {
        saving += adv.advise(&est, 1e-3 * k as f64).thrust_saving_pct;
    }
    assert_eq!(allocations() - before, 0);
    assert!(saving.is_finite() && saving > 0.0);
}
