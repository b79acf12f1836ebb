//! The environment-model Kalman filter (issue 11): its weather states hold still when the
//! boat turns, and batch equals streaming.
use windward_core::estimators::kalman_environment::EnvironmentKalman;
use windward_core::estimators::{self, Method, Sample, Streaming};
use windward_core::sim::{self, Scenario, SimLog};

const SCENARIO: &str = include_str!("data/thesis-quarter-turn.json");

fn samples(log: &SimLog) -> Vec<Sample> {
    let scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    log.samples(&scn.vessel).expect("the simulator's columns")
}

/// The thesis boat in a steady current only, turning by 45 deg every 40 s through 360 deg.
fn spinning(seed: u64) -> Scenario {
    let mut scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    scn.seed = seed;
    scn.duration_s = 420.0;
    let w = &mut scn.weather;
    w.wind.speed_mps = 0.0;
    w.wind.gust_std_mps = 0.0;
    w.waves.mean_force_n = 0.0;
    w.waves.oscillation_std_n = 0.0;
    w.waves.slow_std_n_per_sqrt_s = 0.0;
    w.current.speed_mps = 0.3;
    w.current.to_rad = 200f64.to_radians();
    w.current.speed_std_mps = 0.0;
    w.current.direction_std_rad = 0.0;
    if let sim::Control::StationKeeping { setpoints, .. } = &mut scn.control {
        let h0 = setpoints[0].heading_rad;
        setpoints.truncate(1);
        for k in 1..=8 {
            setpoints.push(sim::Setpoint {
                time_s: 60.0 + 40.0 * (k - 1) as f64,
                north_m: 0.0,
                east_m: 0.0,
                heading_rad: h0 + (45.0 * k as f64).to_radians(),
            });
        }
    }
    scn
}

#[test]
fn a_boat_spinning_through_360_deg_in_a_steady_current_keeps_one_current_in_ned() {
    for seed in [21, 22, 23] {
        let scn = spinning(seed);
        let log = sim::run(&scn).unwrap();
        let k = EnvironmentKalman::new(&scn.vessel).unwrap();
        let mut st = k.init();
        let (cn, ce) = (
            0.3 * 200f64.to_radians().cos(),
            0.3 * 200f64.to_radians().sin(),
        );
        let mut errs = Vec::new();
        for s in samples(&log).iter() {
            k.update(&mut st, s);
            // at one heading the split of the force between current, wind and residual is
            // the priors' (unobservable); from the second turn (90 deg of heading) on it is not
            if s.time_s >= 140.0 {
                let (c, _, _) = EnvironmentKalman::weather_of(&st.x);
                errs.push(((c[0] - cn).powi(2) + (c[1] - ce).powi(2)).sqrt());
            }
        }
        errs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let p95 = errs[(0.95 * errs.len() as f64) as usize];
        let median = errs[errs.len() / 2];
        // the heading goes on round: the current (0.3 m/s) stays put in NED within a few cm/s
        assert!(
            median < 0.03,
            "seed {seed}: median current error {median:.3} m/s"
        );
        assert!(p95 < 0.06, "seed {seed}: p95 current error {p95:.3} m/s");
    }
}

#[test]
fn batch_equals_streaming_for_the_environment_model() {
    let scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    let log = sim::run(&scn).unwrap();
    let ss = samples(&log);
    let k = EnvironmentKalman::new(&scn.vessel).unwrap();
    let batch = estimators::run(&k, &ss);
    let mut live = Streaming::new(k.clone());
    for (s, b) in ss.iter().zip(&batch) {
        let e = live.update(s);
        assert!(
            (e.weather_from_rad.is_nan() && b.weather_from_rad.is_nan())
                || e.weather_from_rad == b.weather_from_rad
        );
        assert!(e.sigma_rad.to_bits() == b.sigma_rad.to_bits() || e.sigma_rad == b.sigma_rad);
    }
}

#[test]
fn with_the_wind_sensor_the_wind_state_follows_the_anemometer_and_without_it_need_not() {
    use windward_core::estimators::kalman::KalmanSettings;
    let mut scn: Scenario = serde_json::from_str::<windward_core::scenario::ScenarioSpec>(SCENARIO)
        .unwrap()
        .resolve()
        .unwrap();
    scn.weather.wind.speed_mps = 8.0;
    scn.weather.wind.from_rad = 100f64.to_radians(); // 70 deg off the bow, 110 off the current
    scn.duration_s = 120.0;
    if let sim::Control::StationKeeping { setpoints, .. } = &mut scn.control {
        setpoints.truncate(1); // one heading: without the sensor the split is the priors'
    }
    let log = sim::run(&scn).unwrap();
    let (ws, wf) = (
        log.column("true_wind_speed_mps").unwrap(),
        log.column("true_wind_from_deg").unwrap(),
    );
    let mut ss = samples(&log);
    for (k, s) in ss.iter_mut().enumerate() {
        let to = wf[k].to_radians() + core::f64::consts::PI;
        s.wind_north_mps = ws[k] * to.cos();
        s.wind_east_mps = ws[k] * to.sin();
    }
    let mut on = KalmanSettings::default();
    on.environment.wind_sensor = true;
    let mut errs = [Vec::new(), Vec::new()];
    for (m, st) in [KalmanSettings::default(), on].iter().enumerate() {
        let k = EnvironmentKalman::with_settings(&scn.vessel, st).unwrap();
        let mut state = k.init();
        for (i, s) in ss.iter().enumerate() {
            k.update(&mut state, s);
            if s.time_s > 30.0 {
                let (_, w, _) = EnvironmentKalman::weather_of(&state.x);
                let to = wf[i].to_radians() + core::f64::consts::PI;
                let (tn, te) = (ws[i] * to.cos(), ws[i] * to.sin());
                errs[m].push(((w[0] - tn).powi(2) + (w[1] - te).powi(2)).sqrt());
            }
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v[v.len() / 2]
    };
    let (off, with) = (med(&mut errs[0]), med(&mut errs[1]));
    // an 8 m/s wind: measured, the state is within a fraction of a m/s of it (gusts and the
    // sensor's assumed error); unmeasured, the split with the current is the priors'
    assert!(
        with < 1.0,
        "with the sensor: median wind error {with:.2} m/s"
    );
    assert!(off > 2.0 * with, "without {off:.2} m/s, with {with:.2} m/s");
}

#[test]
fn a_boat_spinning_in_steady_waves_follows_their_force_better_when_told_its_hull() {
    // waves alone (200 N head-sea drift, from 200 deg) on a hull that feels 3 times as much
    // abeam: the force on the hull turns and grows with the heading, the drift does not. The
    // filter told the hull's ratio follows the force through the spin better than one told
    // 1 (a plain NED force; its current and wind states then stand in, turning by the
    // damping's and the windage's ratios). The drift state itself stays partly confounded
    // with the wind's (the windage's ratio abeam is close to 3 on this boat), so only its
    // error against the one told 1 is bounded.
    use std::f64::consts::PI;
    use windward_core::model::{Model, WeatherInput};
    for seed in [31, 32, 33] {
        let mut scn = spinning(seed);
        scn.vessel.wave_drift_abeam_ratio = 3.0;
        let w = &mut scn.weather;
        w.current.speed_mps = 0.0;
        w.waves.mean_force_n = 200.0;
        w.waves.from_rad = 200f64.to_radians();
        let log = sim::run(&scn).unwrap();
        let to = 20f64.to_radians();
        let truth = [200.0 * to.cos(), 200.0 * to.sin()];
        let hull = Model::new(scn.vessel.clone()).unwrap();
        let mut waves = WeatherInput::default();
        waves.set_wave(truth[0], truth[1], 0.0);
        let mut scores = Vec::new();
        for told in [3.0, 1.0] {
            let mut vessel = scn.vessel.clone();
            vessel.wave_drift_abeam_ratio = told;
            let k = EnvironmentKalman::new(&vessel).unwrap();
            let mut st = k.init();
            let (mut drift, mut dir) = (Vec::new(), Vec::new());
            for s in samples(&log).iter() {
                let e = k.update(&mut st, s);
                if s.time_s < 140.0 {
                    continue; // from the second turn (90 deg of heading) on
                }
                let (_, _, b) = EnvironmentKalman::weather_of(&st.x);
                drift.push(((b[0] - truth[0]).powi(2) + (b[1] - truth[1]).powi(2)).sqrt());
                // the waves' force on the hull at rest at this heading, where it comes from
                let (sp, cp) = s.heading_rad.sin_cos();
                let f = hull.wave_force(cp, sp, &waves);
                let from = (-(sp * f[0] + cp * f[1])).atan2(-(cp * f[0] - sp * f[1]));
                let d = (e.weather_from_rad - from + PI).rem_euclid(2.0 * PI) - PI;
                dir.push(d.abs().to_degrees());
            }
            for v in [&mut drift, &mut dir] {
                v.sort_by(|a, b| a.partial_cmp(b).unwrap());
            }
            scores.push((
                drift[drift.len() / 2],
                dir[(0.95 * dir.len() as f64) as usize],
            ));
        }
        let ((drift_k, p95_k), (drift_1, p95_1)) = (scores[0], scores[1]);
        assert!(
            p95_k < p95_1 && p95_k < 7.0,
            "seed {seed}: direction p95 {p95_k:.1} deg told the ratio, {p95_1:.1} told 1"
        );
        assert!(
            drift_k < 0.8 * drift_1,
            "seed {seed}: drift error median {drift_k:.0} N told the ratio, {drift_1:.0} told 1"
        );
    }
}
