//! Golden vectors (issue 16): a short log of the thesis boat in the core's input form and
//! every method's estimates, written by `scripts/make_golden.py` and checked here and by the
//! Python tests (tests/test_golden.py) to 1e-9, so a change of any method's output, on
//! either side of the bindings, is seen.
use std::collections::HashMap;
use windward_core::estimators::{self, MethodConfig, Pipeline, Sample};
use windward_core::model::Vessel;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden");
const METHODS: [&str; 6] = [
    "baseline",
    "baseline-gain-free",
    "passive-observer",
    "disturbance-velocity",
    "kalman",
    "kalman-ned",
];

/// A numeric CSV by column name (an empty field is NaN).
fn read_csv(name: &str) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(format!("{DIR}/{name}")).expect(name);
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: HashMap<String, Vec<f64>> =
        header.iter().map(|h| (h.clone(), Vec::new())).collect();
    for line in lines.filter(|l| !l.is_empty()) {
        for (h, field) in header.iter().zip(line.split(',')) {
            let v = if field.is_empty() {
                f64::NAN
            } else {
                field.parse().expect("a number")
            };
            cols.get_mut(h).unwrap().push(v);
        }
    }
    cols
}

fn samples(n_thrusters: usize) -> Vec<Sample> {
    let c = read_csv("inputs.csv");
    (0..c["time_s"].len())
        .map(|k| {
            let mut s = Sample {
                time_s: c["time_s"][k],
                north_m: c["north_m"][k],
                east_m: c["east_m"][k],
                heading_rad: c["heading_rad"][k],
                u_mps: c["u_mps"][k],
                v_mps: c["v_mps"][k],
                r_radps: c["r_radps"][k],
                ..Sample::default()
            };
            for i in 0..n_thrusters {
                s.throttle[i] = c[&format!("throttle_{i}")][k];
                s.gear[i] = c[&format!("gear_{i}")][k];
                s.shaft_rpm[i] = c[&format!("shaft_rpm_{i}")][k];
                s.angle_rad[i] = c[&format!("angle_rad_{i}")][k];
            }
            s
        })
        .collect()
}

fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-9 * (1.0 + b.abs())
}

#[test]
fn every_method_gives_its_golden_estimates() {
    let text = std::fs::read_to_string(format!("{DIR}/vessel.json")).unwrap();
    let vessel: Vessel = serde_json::from_str(&text).unwrap();
    let input = samples(vessel.thrusters.len());
    for m in METHODS {
        let cfg: MethodConfig = serde_json::from_str(&format!("{{\"name\": \"{m}\"}}")).unwrap();
        let pipe = Pipeline::new(&cfg, &vessel).unwrap();
        let got = estimators::run(&pipe, &input);
        let want = read_csv(&format!("expected-{m}.csv"));
        assert_eq!(got.len(), want["status"].len(), "{m}: rows");
        for (k, e) in got.iter().enumerate() {
            for (name, v) in [
                ("weather_from_rad", e.weather_from_rad),
                ("relative_rad", e.relative_rad),
                ("force_n", e.force_n),
                ("sigma_rad", e.sigma_rad),
                ("misfit", e.misfit),
            ] {
                assert!(
                    same(v, want[name][k]),
                    "{m} row {k} {name}: {v} vs {}",
                    want[name][k]
                );
            }
            assert_eq!(
                e.status as u8 as f64, want["status"][k],
                "{m} row {k} status"
            );
            assert_eq!(
                e.skipped as u8 as f64, want["skipped"][k],
                "{m} row {k} skipped"
            );
        }
    }
}
