//! Runs a core-form scenario JSON file and prints the steps per second (for profiling).
use std::time::Instant;
use windward_core::sim::{self, Scenario};

fn main() {
    let path = std::env::args()
        .nth(1)
        .expect("usage: run_json SCENARIO.json");
    let text = std::fs::read_to_string(&path).expect("readable file");
    let scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(&text)
        .expect("core-form scenario JSON")
        .resolve()
        .expect("core-form scenario JSON");
    let steps = (scn.duration_s / scn.dt_s).round();
    let t0 = Instant::now();
    let log = sim::run(&scn).expect("scenario runs");
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{} rows, {:.2} M steps/s, {:.1} ns/step",
        log.len(),
        steps / dt / 1e6,
        dt / steps * 1e9
    );
}
