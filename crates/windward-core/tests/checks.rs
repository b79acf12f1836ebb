//! The core refuses what it cannot integrate or hold, in one message naming the field, and
//! never aborts, hangs or returns NaN (issue 14): parameters beyond physical bounds, a run
//! longer than memory allows, thrust lags and stiffness against the step, and a state that
//! turns non-finite during a run.
use windward_core::estimators::{MethodConfig, Pipeline};
use windward_core::model::Model;
use windward_core::sim::{self, Scenario};
use windward_core::thruster::ThrustMap;
use windward_core::CoreError;

const SCENARIO: &str = include_str!("data/thesis-quarter-turn.json");

fn scenario() -> Scenario {
    let mut s: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    s.duration_s = 5.0;
    s
}

fn field_of(e: &CoreError) -> String {
    match e {
        CoreError::InvalidParameter { field, .. } => field.clone(),
        other => format!("{other}"),
    }
}

#[test]
fn a_run_longer_than_the_log_can_hold_is_refused_before_any_work() {
    for d in [1e9, 1e300, f64::MAX] {
        let mut s = scenario();
        s.duration_s = d;
        let e = sim::run(&s).unwrap_err();
        assert_eq!(field_of(&e), "duration_s");
        assert!(e.to_string().len() < 200, "{e}");
    }
}

#[test]
fn a_thrust_lag_shorter_than_the_step_is_refused() {
    let mut s = scenario();
    s.vessel.thrusters[0].time_constant_s = 0.005;
    let e = sim::run(&s).unwrap_err();
    assert_eq!(field_of(&e), "vessel.thrusters[0].time_constant_s");
}

#[test]
fn a_stiff_vessel_for_the_step_is_refused() {
    let mut s = scenario();
    for i in 0..3 {
        s.vessel.mass_matrix[i][i] = 1e-12;
    }
    s.vessel.mass_matrix[1][2] = 0.0;
    s.vessel.mass_matrix[2][1] = 0.0;
    let e = sim::run(&s).unwrap_err();
    assert_eq!(field_of(&e), "dt_s", "{e}");
    // the rate the check measured: far beyond what a 20 ms step can follow
    let model = Model::new(s.vessel.clone()).unwrap();
    assert!(model.stiffness_per_s() > 1e14);
}

#[test]
fn thrusts_and_positions_beyond_any_vessel_are_refused_at_once() {
    let mut s = scenario();
    if let ThrustMap::Linear { gain_n, .. } = &mut s.vessel.thrusters[0].map {
        *gain_n = 1e200;
    }
    let e = sim::run(&s).unwrap_err();
    assert_eq!(field_of(&e), "vessel.thrusters[0].map");
    assert!(e.to_string().contains("1e200"), "{e}");
    let mut s = scenario();
    s.vessel.thrusters[1].x_m = 1e308;
    assert_eq!(
        field_of(&sim::run(&s).unwrap_err()),
        "vessel.thrusters[1].x_m"
    );
    let mut s = scenario();
    s.vessel.damping.sway_quadratic = f64::NAN;
    assert!(sim::run(&s).is_err());
}

#[test]
fn a_state_that_turns_non_finite_stops_the_run_with_its_time() {
    let mut s = scenario();
    s.initial.u_mps = 1e6;
    match sim::run(&s) {
        Err(CoreError::Diverged { time_s }) => assert!(time_s > 0.0 && time_s < 5.0),
        other => panic!("expected Diverged, got {other:?}"),
    }
}

#[test]
fn estimators_refuse_a_vessel_the_core_cannot_hold() {
    let mut v = scenario().vessel;
    let t = v.thrusters[0].clone();
    v.thrusters = (0..9)
        .map(|i| {
            let mut t = t.clone();
            t.id = format!("t{i}");
            t
        })
        .collect();
    let cfg: MethodConfig = serde_json::from_str(r#"{"name": "kalman"}"#).unwrap();
    let Err(e) = Pipeline::new(&cfg, &v) else {
        panic!("nine thrusters accepted")
    };
    assert_eq!(field_of(&e), "vessel.thrusters");
}

#[test]
fn an_arx_model_with_a_sample_time_out_of_range_is_refused() {
    let v = scenario().vessel;
    for dt in [1e-12, 0.0, 1e6, f64::NAN] {
        let json = format!(
            r#"{{"name": "arx", "arx": {{"dt_s": {}, "nk": 1,
                "a": [[[0.9, 0.0], [0.0, 0.9]]], "b": [[[1e-4, 0.0], [0.0, 1e-4]]]}}}}"#,
            if dt.is_nan() {
                "1e400".into()
            } else {
                format!("{dt:e}")
            }
        );
        match serde_json::from_str::<MethodConfig>(&json) {
            Ok(cfg) => {
                let Err(e) = Pipeline::new(&cfg, &v) else {
                    panic!("dt_s {dt} accepted")
                };
                assert_eq!(field_of(&e), "arx.dt_s");
            }
            Err(_) => assert!(dt.is_nan()), // 1e400 is not a JSON number serde takes
        }
    }
}
