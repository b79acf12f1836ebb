//! Per-sample cost of each estimator in the core alone (no Python): simulates one hour of
//! thesis-quarter-turn, builds the samples a boat would log, and times each method's batch run.
//! `cargo run --release --example estimate_speed` (or under callgrind for instruction counts).
use std::time::Instant;
use windward_core::estimators::{self, arx::ArxModel, MethodConfig, Pipeline, Sample};
use windward_core::sim::{self, Scenario};

fn main() {
    let mut scn: Scenario =
        serde_json::from_str(include_str!("../tests/data/thesis-quarter-turn.json"))
            .expect("scenario");
    scn.duration_s = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3600.0);
    let log = sim::run(&scn).expect("runs");
    let col = |n: &str| log.column(n).expect(n);
    let (t, n, e, h, u, v, r) = (
        col("time_s"),
        col("north_m"),
        col("east_m"),
        col("heading_deg"),
        col("u_mps"),
        col("v_mps"),
        col("r_dps"),
    );
    let ids = ["port", "stbd"];
    let samples: Vec<Sample> = (0..log.len())
        .map(|k| {
            let mut s = Sample {
                time_s: t[k],
                north_m: n[k],
                east_m: e[k],
                heading_rad: h[k].to_radians(),
                u_mps: u[k],
                v_mps: v[k],
                r_radps: r[k].to_radians(),
                ..Sample::default()
            };
            for (i, id) in ids.iter().enumerate() {
                s.throttle[i] = col(&format!("{id}_throttle_pct"))[k] / 100.0;
                s.gear[i] = col(&format!("{id}_gear"))[k];
                s.angle_rad[i] = col(&format!("{id}_steering_deg"))[k].to_radians();
            }
            s
        })
        .collect();
    let arx = ArxModel {
        dt_s: 0.1,
        a: vec![[[-0.98, 0.0], [0.0, -0.96]]],
        b: vec![[[2e-5, 0.0], [0.0, 4e-5]]],
        nk: 1,
    };
    for name in estimators::METHOD_NAMES {
        let cfg = MethodConfig {
            name: name.to_string(),
            rls_lambda_per_s: None,
            arx: Some(arx.clone()),
            kalman: None,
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
