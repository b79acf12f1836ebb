//! The thrust map's uncertainty as the estimators carry it (issue 10): the covariance of the
//! actuator force from the parameters' 1-sigma, analytic for drives in a known state, turning
//! with the heading; and the direction's spread from a force covariance.
use core::f64::consts::PI;
use windward_core::estimators::{direction_sigma_rad, ActuatorModel, ActuatorState, Sample};
use windward_core::model::Vessel;

fn vessel() -> Vessel {
    serde_json::from_str(include_str!("data/vessel-thesis-30ft.json")).unwrap()
}

fn both_ahead(heading_rad: f64, time_s: f64) -> Sample {
    let mut s = Sample {
        time_s,
        heading_rad,
        ..Sample::default()
    };
    for i in 0..2 {
        s.throttle[i] = 0.5;
        s.gear[i] = 1.0;
        s.angle_rad[i] = 0.0;
    }
    s
}

#[test]
fn the_force_covariance_is_the_sum_of_each_parameters_share() {
    // two drives ahead at half throttle, straight: the gain (15 % of 8600 N x 0.5) and the
    // idle thrust (30 % of 500 N) act along the hull, the angle (2 deg of the thrust) across
    let v = vessel();
    let act = ActuatorModel::new(&v, false);
    let (st, _) = act
        .tau(&ActuatorState::default(), &both_ahead(0.0, 0.0), 0.0)
        .unwrap();
    let c = act.model_cov(&st);
    let gain = 0.15 * 8600.0 * 0.5;
    let idle = 0.3 * 500.0;
    let angle = (500.0 + 8600.0 * 0.5) * 2f64.to_radians();
    let xx = 2.0 * (gain * gain + idle * idle);
    let yy = 2.0 * angle * angle;
    assert!((c[0][0] - xx).abs() < 1e-6 * xx, "{} vs {xx}", c[0][0]);
    assert!((c[1][1] - yy).abs() < 1e-6 * yy, "{} vs {yy}", c[1][1]);
    assert!(c[0][1].abs() < 1e-6 * xx);
    // the same drives with the bow east: the covariance turns with the hull
    let (st, _) = act
        .tau(&ActuatorState::default(), &both_ahead(0.5 * PI, 0.0), 0.0)
        .unwrap();
    let c = act.model_cov(&st);
    assert!((c[1][1] - xx).abs() < 1e-6 * xx && (c[0][0] - yy).abs() < 1e-6 * xx);
}

#[test]
fn a_model_known_exactly_adds_nothing() {
    let mut v = vessel();
    for t in v.thrusters.iter_mut() {
        t.uncertainty = Some(
            windward_core::thruster::ThrusterUncertainty {
                gain_rel: 0.0,
                reverse_factor_rel: 0.0,
                idle_ahead_n: 0.0,
                idle_astern_n: 0.0,
                angle_rad: 0.0,
            }
            .into(),
        );
    }
    let act = ActuatorModel::new(&v, false);
    let (st, _) = act
        .tau(&ActuatorState::default(), &both_ahead(0.3, 0.0), 0.0)
        .unwrap();
    assert_eq!(act.model_cov(&st), [[0.0; 2]; 2]);
}

/// `steps` samples of 0.1 s with both drives ahead from a fresh state: the state and the
/// time after them.
fn ahead_for(act: &ActuatorModel, steps: usize) -> (ActuatorState, f64) {
    let mut st = ActuatorState::default();
    for k in 0..steps {
        st = act
            .tau(&st, &both_ahead(0.0, 0.1 * k as f64), 0.1)
            .unwrap()
            .0;
    }
    (st, 0.1 * steps as f64)
}

#[test]
fn the_sensitivities_are_averaged_over_the_window() {
    // half the time ahead, then as long in neutral: the mean sensitivity halves
    let v = vessel();
    let act = ActuatorModel::new(&v, false);
    let (mut st, t) = ahead_for(&act, 300);
    let full = act.model_cov(&st)[0][0];
    let mut neutral = both_ahead(0.0, t);
    neutral.gear = [0.0; windward_core::MAX_THRUSTERS];
    for k in 0..300 {
        neutral.time_s = t + 0.1 * k as f64;
        st = act.tau(&st, &neutral, 0.1).unwrap().0;
    }
    let half = act.model_cov(&st)[0][0];
    assert!((half / full - 0.25).abs() < 0.01, "{}", half / full); // (1/2)^2
}

#[test]
fn a_restarted_mean_holds_the_thrust_since_the_restart_alone() {
    // a minute ahead, then a restart (a Kalman filter's weather let walk to its prior) and
    // 5 s in neutral: the sensitivities are neutral's alone (the idle thrust's), where the
    // running mean would still hold most of the minute ahead
    let v = vessel();
    let act = ActuatorModel::new(&v, false);
    let (mut st, mut t) = ahead_for(&act, 600);
    let mut kept = st;
    st.restart_model_mean();
    let mut neutral = both_ahead(0.0, t);
    neutral.gear = [0.0; windward_core::MAX_THRUSTERS];
    let (mut alone, _) = act.tau(&ActuatorState::default(), &neutral, 0.0).unwrap();
    for _ in 0..50 {
        neutral.time_s = t;
        st = act.tau(&st, &neutral, 0.1).unwrap().0;
        kept = act.tau(&kept, &neutral, 0.1).unwrap().0;
        alone = act.tau(&alone, &neutral, 0.1).unwrap().0;
        t += 0.1;
    }
    let (restarted, running, neutral_only) = (
        act.model_cov(&st)[0][0],
        act.model_cov(&kept)[0][0],
        act.model_cov(&alone)[0][0],
    );
    assert!(
        (restarted - neutral_only).abs() <= 1e-9 * neutral_only.max(1.0),
        "{restarted} vs {neutral_only}"
    );
    assert!(running > 10.0 * restarted, "{running} vs {restarted}");
}

#[test]
fn the_direction_spread_is_first_order_for_a_small_ellipse_and_pi_around_the_origin() {
    let f: [f64; 2] = [300.0, -200.0];
    let p = [[40.0, 10.0], [10.0, 90.0]];
    let mag: f64 = (f[0] * f[0] + f[1] * f[1]).sqrt();
    let (tn, te) = (-f[1] / mag, f[0] / mag);
    let lin = (tn * tn * p[0][0] + 2.0 * tn * te * p[0][1] + te * te * p[1][1]).sqrt() / mag;
    let s = direction_sigma_rad(f[0], f[1], p);
    assert!((s - lin).abs() < 1e-3 * lin, "{s} vs {lin}");
    // an ellipse of 1-sigma wider than the force: the direction is anyone's guess
    let wide = direction_sigma_rad(10.0, 0.0, [[400.0, 0.0], [0.0, 400.0]]);
    assert!(wide > 0.5 * PI, "{wide}");
    assert_eq!(
        direction_sigma_rad(1.0, 0.0, [[f64::MAX, 0.0], [0.0, 1.0]]),
        PI
    );
}

#[test]
fn a_field_left_out_takes_the_default_rule_and_only_that_field() {
    let mut v = vessel();
    let map = v.thrusters[0].map;
    let rule = windward_core::thruster::ThrusterUncertainty::default_for(&map);
    v.thrusters[0].uncertainty = Some(windward_core::thruster::UncertaintySpec {
        gain_rel: Some(0.05),
        ..Default::default()
    });
    let u = v.thrusters[0].uncertainty();
    assert_eq!(u.gain_rel, 0.05);
    assert_eq!(u.reverse_factor_rel, rule.reverse_factor_rel);
    assert_eq!(u.idle_ahead_n, rule.idle_ahead_n);
    assert_eq!(u.angle_rad, rule.angle_rad);
    v.thrusters[0].uncertainty = None;
    assert_eq!(v.thrusters[0].uncertainty(), rule);
}

#[test]
fn the_advice_says_no_saving_where_the_thrusters_cannot_hold_the_force() {
    use windward_core::advice::Advisor;
    use windward_core::estimators::{Estimate, Status};
    let v = vessel();
    let adv = Advisor::new(&v, 0.0).unwrap();
    let est = |force_n: f64| Estimate {
        weather_from_rad: 0.0,
        force_n,
        status: Status::Ok,
        ..Estimate::default()
    };
    // held beam-on: holdable at a modest force, with a saving to say
    let a = adv.advise(&est(500.0), std::f64::consts::FRAC_PI_2);
    assert!(
        a.thrust_now_n.is_finite() && a.thrust_saving_pct > 0.0,
        "{a:?}"
    );
    // a force the drives cannot give abeam: the thrust there is no figure, nor the saving
    let a = adv.advise(&est(1e6), std::f64::consts::FRAC_PI_2);
    assert!(
        a.thrust_now_n.is_nan() && a.thrust_saving_pct.is_nan(),
        "{a:?}"
    );
}

#[test]
fn the_least_thrust_search_finds_the_heading_where_the_force_is_smallest() {
    // a force that always pushes the bow astern (the same body-frame demand at every
    // heading), whose size grows away from psi0 as 1 + sin^2: the summed thrust scales with
    // it, so the cheapest heading is psi0, wherever the search is centred within its span
    use windward_core::advice::{Advisor, LEAST_THRUST_STEP_RAD};
    let adv = Advisor::new(&vessel(), 0.0).unwrap();
    let psi0 = 1.0_f64;
    let force_at = |psi: f64| {
        let f = 300.0 * (1.0 + (psi - psi0).sin().powi(2));
        [-f * psi.cos(), -f * psi.sin()]
    };
    let (best, there, center) = adv.least_thrust(force_at, psi0 + 0.7, 1.05).unwrap();
    assert!(
        (best - psi0).abs() <= 0.5 * LEAST_THRUST_STEP_RAD + 1e-9,
        "best {best}, expected {psi0}"
    );
    assert!(there < 0.8 * center, "{there} against {center}");
    // a span that does not reach psi0 stops at its edge nearest to it
    let (edge, _, _) = adv.least_thrust(force_at, psi0 + 0.7, 0.35).unwrap();
    assert!(
        (edge - (psi0 + 0.7 - 0.35)).abs() < LEAST_THRUST_STEP_RAD,
        "{edge}"
    );
    // a force of one size at every heading: nothing is cheaper than the centre
    let flat = |psi: f64| [-300.0 * psi.cos(), -300.0 * psi.sin()];
    let (b, t, c) = adv.least_thrust(flat, 0.3, 1.05).unwrap();
    assert!((t - c).abs() <= 1e-6 * c, "{b} {t} {c}");
    // no force to ask for (NaN, an estimator that has not started): no search
    assert!(adv.least_thrust(|_| [f64::NAN; 2], 0.3, 1.05).is_none());
}

/// The thesis boat's two drives in opposite gears (port ahead, starboard astern, straight):
/// the net force is a small difference of two large thrusts.
fn opposed() -> Sample {
    let mut s = both_ahead(0.0, 0.0);
    s.gear[1] = -1.0;
    s.throttle[1] = 0.5 / 0.6; // astern at the reverse factor 0.6: as much thrust as ahead
    s
}

fn correlated(r: f64) -> Vessel {
    let mut v = vessel();
    v.uncertainty_correlation = Some(windward_core::thruster::UncertaintyCorrelation {
        parameters: vec!["port.gain".into(), "stbd.gain".into()],
        matrix: vec![vec![1.0, r], vec![r, 1.0]],
    });
    v
}

#[test]
fn correlated_errors_of_two_drives_add_as_their_correlation_says() {
    // port pushes ahead by g kappa, starboard astern by rf g kappa': with both gains wrong by
    // the same share (correlation 1), their errors cancel along the hull as their thrusts
    // do; uncorrelated they add in squares; anti-correlated they add
    let xx = |v: &Vessel| {
        let act = ActuatorModel::new(v, false);
        let (st, _) = act.tau(&ActuatorState::default(), &opposed(), 0.0).unwrap();
        act.model_cov(&st)[0][0]
    };
    let independent = xx(&vessel());
    let g = 0.15 * 8600.0 * 0.5; // each drive's gain share, the astern one through rf
    let rest = independent - 2.0 * g * g; // the reverse factor's and idle thrusts' shares
    assert!(rest > 0.0 && (xx(&correlated(0.0)) - independent).abs() < 1e-6 * independent);
    assert!((xx(&correlated(1.0)) - rest).abs() < 1e-6 * independent);
    assert!((xx(&correlated(-1.0)) - (rest + 4.0 * g * g)).abs() < 1e-6 * independent);
    assert!((xx(&correlated(0.5)) - (rest + g * g)).abs() < 1e-6 * independent);
}

#[test]
fn a_correlation_that_is_not_one_is_refused_naming_the_field() {
    let model = |v: Vessel| {
        windward_core::model::Model::new(v)
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    assert!(model(correlated(1.5)).contains("uncertainty_correlation.matrix[0][1]"));
    let mut v = correlated(0.3);
    v.uncertainty_correlation.as_mut().unwrap().parameters[1] = "bow.gain".into();
    assert!(model(v).contains("uncertainty_correlation.parameters[1]"));
    let mut v = correlated(0.9);
    let c = v.uncertainty_correlation.as_mut().unwrap();
    c.parameters.push("port.angle".into());
    c.matrix = vec![
        vec![1.0, 0.9, 0.9],
        vec![0.9, 1.0, -0.9],
        vec![0.9, -0.9, 1.0],
    ];
    assert!(model(v).contains("not positive semi-definite"));
}

/// A 7 m RIB (the thesis boat's hull data): one steerable outboard (35 deg) at the stern
/// and a bow thruster.
fn rib() -> Vessel {
    serde_json::from_str(include_str!("data/vessel-rib-7m.json")).unwrap()
}

#[test]
fn an_oblique_force_a_single_outboard_cannot_hold_without_a_moment_gets_the_cheapest_one() {
    use windward_core::advice::Advisor;
    let adv = Advisor::new(&rib(), 0.0).unwrap();
    // 200 N pushing 70 deg off the bow: 68 N ahead, 188 N abeam. With no yaw moment the
    // outboard (sideways at most tan 35 deg of its lengthwise force) and the bow thruster
    // cannot share it; with one they can
    let (psi, push) = (0.0_f64, 70f64.to_radians() + PI);
    let f = [200.0 * push.cos(), 200.0 * push.sin()];
    assert!(adv.thrust_to_hold_n(f, psi).is_nan());
    let free = adv.thrust_to_hold_free_moment_n(f, psi);
    assert!(free.is_finite(), "{free}");
    // the least over the moments: no moment on a fine grid needs less, beyond the 1 % of
    // the force a hold may fall short by (which the grid may spend, the search does not)
    let mut least = f64::INFINITY;
    for k in -2000..=2000 {
        let t = adv.thrust_to_hold_with_moment_n(f, psi, k as f64);
        if t.is_finite() {
            least = least.min(t);
        }
    }
    assert!(least.is_finite());
    assert!(free <= least + 0.01 * 200.0, "{free} against {least}");
    assert!(free >= least - 0.01 * 200.0, "{free} against {least}");
    // at least the force itself (every newton of it comes from some drive)
    assert!(free >= 200.0 * (1.0 - 1e-9));
    // bow-on, no moment is needed and the two agree
    let ahead = [-200.0, 0.0];
    let zero = adv.thrust_to_hold_n(ahead, psi);
    assert!(zero.is_finite());
    assert_eq!(adv.thrust_to_hold_free_moment_n(ahead, psi), zero);
    // and the advice gives a saving where it gave none
    let est = windward_core::estimators::Estimate {
        weather_from_rad: 70f64.to_radians(),
        force_n: 200.0,
        status: windward_core::estimators::Status::Ok,
        ..Default::default()
    };
    let a = adv.advise(&est, psi);
    assert!(
        a.thrust_saving_pct > 0.0 && a.thrust_saving_pct < 100.0,
        "{a:?}"
    );
}
