//! Per-sample cost of each estimator in the core alone (no Python): simulates one hour of
//! thesis-quarter-turn, builds the samples a boat would log, and times each method's batch run.
//! `cargo run --release --example estimate_speed` (or under callgrind for instruction counts).
use std::time::Instant;
use windward_core::estimators::{self, arx::ArxModel, MethodConfig, Pipeline, Sample};
use windward_core::sim::{self, Scenario};

fn main() {
    let mut scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(
        include_str!("../tests/data/thesis-quarter-turn.json"),
    )
    .expect("scenario")
    .resolve()
    .expect("scenario");
    scn.duration_s = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3600.0);
    let log = sim::run(&scn).expect("runs");
    let samples: Vec<Sample> = log.samples(&scn.vessel).expect("columns");
    let arx = ArxModel {
        dt_s: 0.1,
        a: vec![[[-0.98, 0.0], [0.0, -0.96]]],
        b: vec![[[2e-5, 0.0], [0.0, 4e-5]]],
        nk: 1,
    };
    let mut scaled = estimators::kalman::KalmanSettings::default();
    scaled.environment.thrust_scales = true;
    let runs = estimators::METHOD_NAMES
        .iter()
        .map(|n| (*n, n.to_string(), None))
        .chain([("kalman", "kalman-thrust-scales".to_string(), Some(scaled))]);
    for (method, name, kalman) in runs {
        let cfg = MethodConfig {
            name: method.to_string(),
            rls_lambda_per_s: None,
            arx: Some(arx.clone()),
            kalman,
            model_check: true,
        };
        let pipe = Pipeline::new(&cfg, &scn.vessel).expect("method");
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            let out = estimators::run(&pipe, &samples);
            best = best.min(t0.elapsed().as_secs_f64());
            assert_eq!(out.len(), samples.len());
        }
        println!(
            "{name:<22} {:7.3} us/sample",
            best / samples.len() as f64 * 1e6
        );
    }
}
