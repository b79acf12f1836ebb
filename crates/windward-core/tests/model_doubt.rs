//! The model-doubt status (issue 10 part 2): its latch, and that it comes from the data.
use windward_core::estimators::{self, doubt_latch, with_doubt, Estimate, Status};
use windward_core::estimators::{MethodConfig, Pipeline, Sample};
use windward_core::sim::{self, Scenario};

const SCENARIO: &str = include_str!("data/thesis-quarter-turn.json");

#[test]
fn the_latch_raises_past_the_threshold_and_releases_below_its_share() {
    let z = estimators::MODEL_DOUBT_Z;
    assert!(!doubt_latch(false, 0.9 * z, z));
    assert!(doubt_latch(false, 1.01 * z, z));
    // between the release and the threshold the doubt keeps what it was (hysteresis)
    let between = 0.5 * (1.0 + estimators::MODEL_DOUBT_RELEASE) * z;
    assert!(doubt_latch(true, between, z));
    assert!(!doubt_latch(false, between, z));
    assert!(!doubt_latch(
        true,
        0.99 * estimators::MODEL_DOUBT_RELEASE * z,
        z
    ));
    // a threshold of 0 (or not finite) never doubts
    assert!(!doubt_latch(true, 1e9, 0.0));
    assert!(!doubt_latch(true, 1e9, f64::NAN));
}

#[test]
fn a_converging_estimate_stays_converging_and_a_settled_one_says_doubt() {
    let conv = Estimate::default();
    assert_eq!(with_doubt(conv, true).status, Status::Converging);
    let ok = Estimate {
        status: Status::Ok,
        ..Estimate::default()
    };
    assert_eq!(with_doubt(ok, true).status, Status::ModelDoubt);
    assert_eq!(with_doubt(ok, false).status, Status::Ok);
    let codes: Vec<u8> = Status::ALL.iter().map(|s| *s as u8).collect();
    assert_eq!(codes, vec![0, 1, 2, 3]);
}

fn run(method: &str, scn: &Scenario, model: &windward_core::model::Vessel) -> Vec<Estimate> {
    let log = sim::run(scn).unwrap();
    let samples: Vec<Sample> = log.samples(&scn.vessel).unwrap();
    let cfg: MethodConfig = serde_json::from_str(&format!("{{\"name\": \"{method}\"}}")).unwrap();
    let pipe = Pipeline::new(&cfg, model).unwrap();
    estimators::run(&pipe, &samples)
}

#[test]
fn a_thrust_map_a_third_off_is_doubted_and_the_exact_one_is_not() {
    // the thesis boat's quarter turn: beam-on the drives work in opposite gears, and a map
    // whose starboard drive is a third too strong mispredicts every thrust change
    let scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    let exact = scn.vessel.clone();
    let mut wrong = scn.vessel.clone();
    let windward_core::thruster::ThrustMap::Linear { gain_n, .. } = &mut wrong.thrusters[1].map
    else {
        panic!("the preset's second drive has a linear map");
    };
    *gain_n *= 1.33;
    for method in ["kalman", "baseline"] {
        let doubted = |v| {
            run(method, &scn, v)
                .iter()
                .filter(|e| e.status == Status::ModelDoubt)
                .count()
        };
        assert_eq!(doubted(&exact), 0, "{method} doubts the exact model");
        assert!(
            doubted(&wrong) > 100,
            "{method} never doubts a map a third off"
        );
    }
}
