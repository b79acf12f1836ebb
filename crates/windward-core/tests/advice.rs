//! The advice's prediction (issue 12): the weather taken as one flow whose force, through the
//! vessel's own damping, windage and wave drift ratio, comes from where the estimate says.
//! Physics checks: symmetry, rotation equivariance, recovery of a flow planted through the
//! simulator's own force model, and the force bow-on.
use std::f64::consts::{FRAC_PI_2, PI};
use windward_core::advice::Advisor;
use windward_core::angle::ssa;
use windward_core::estimators::{Estimate, Status};
use windward_core::model::{Model, Vessel, WeatherInput};

fn thesis() -> Vessel {
    serde_json::from_str(include_str!("data/vessel-thesis-30ft.json")).unwrap()
}

fn rib() -> Vessel {
    serde_json::from_str(include_str!("data/vessel-rib-7m.json")).unwrap()
}

/// The lumped force (NED, where it pushes) the simulator's model makes on the boat at rest at
/// `heading_rad` in a current, a wind and a wave drift all from `from_rad`.
fn lumped_ne(
    v: &Vessel,
    heading_rad: f64,
    from_rad: f64,
    current: f64,
    wind: f64,
    wave: f64,
) -> [f64; 2] {
    let m = Model::new(v.clone()).unwrap();
    let to = from_rad + PI;
    let mut w = WeatherInput {
        wind_north_mps: wind * to.cos(),
        wind_east_mps: wind * to.sin(),
        air_density_kgpm3: 1.224,
        current_north_mps: current * to.cos(),
        current_east_mps: current * to.sin(),
        ..Default::default()
    };
    w.set_wave(wave * to.cos(), wave * to.sin(), 0.0);
    let (s, c) = heading_rad.sin_cos();
    let f = m.env_forces(c, s, &[0.0; 3], &w);
    let x = f.wind[0] + f.wave[0] + f.current[0];
    let y = f.wind[1] + f.wave[1] + f.current[1];
    [c * x - s * y, s * x + c * y]
}

fn from_of(f: [f64; 2]) -> f64 {
    (-f[1]).atan2(-f[0])
}

#[test]
fn a_force_from_dead_ahead_or_abeam_is_its_own_flow() {
    // a hull symmetric about its centre line: a flow from ahead or abeam makes a force from
    // the same direction, so the flow found is the force's own
    let adv = Advisor::new(&thesis(), 0.0).unwrap();
    for (heading, rel) in [(0.3, 0.0), (0.3, FRAC_PI_2), (2.0, -FRAC_PI_2)] {
        let flow = adv.flow(heading + rel, 400.0, heading).unwrap();
        // within the bisection's resolution (pi / 2^10)
        assert!(
            ssa(flow.from_rad - (heading + rel)).abs() < 2e-3,
            "{flow:?}"
        );
    }
}

#[test]
fn the_flow_turns_with_the_scene() {
    // rotation equivariance: the boat and the force turned together, the flow turns as much
    let adv = Advisor::new(&rib(), 0.0).unwrap();
    let a = adv.flow(1.0, 150.0, 0.2).unwrap();
    for d in [0.7, -2.5, 3.0] {
        let b = adv.flow(1.0 + d, 150.0, 0.2 + d).unwrap();
        assert!(ssa(b.from_rad - a.from_rad - d).abs() < 1e-3, "{a:?} {b:?}");
        let fa = adv.flow_force_ne(&a, 0.9);
        let fb = adv.flow_force_ne(&b, 0.9 + d);
        assert!((fa[0].hypot(fa[1]) - fb[0].hypot(fb[1])).abs() < 1e-6 * fa[0].hypot(fa[1]));
    }
}

#[test]
fn a_planted_aligned_weather_is_found_from_its_oblique_force() {
    // current, wind and waves all from 200 deg on the RIB and the thesis boat held 60 deg
    // off: the lumped force comes from 20-25 deg further towards the beam; the flow found from
    // it (its split a prior, not the planted one) is within a few degrees of the weather's,
    // far nearer than the force's own direction, and its force at the boat's heading is the
    // lumped force itself
    for (v, current, wind, wave) in [(rib(), 0.2, 5.0, 40.0), (thesis(), 0.3, 6.0, 80.0)] {
        let adv = Advisor::new(&v, 0.0).unwrap();
        let (from, heading) = (200f64.to_radians(), 140f64.to_radians());
        let f = lumped_ne(&v, heading, from, current, wind, wave);
        let force_from = from_of(f);
        let flow = adv.flow(force_from, f[0].hypot(f[1]), heading).unwrap();
        let off = ssa(flow.from_rad - from).to_degrees();
        let force_off = ssa(force_from - from).to_degrees();
        assert!(force_off.abs() > 10.0, "{force_off}");
        assert!(
            off.abs() < 6.0 && off.abs() < 0.4 * force_off.abs(),
            "{off} {force_off}"
        );
        let back = adv.flow_force_ne(&flow, heading);
        assert!(
            (back[0] - f[0]).hypot(back[1] - f[1]) < 1e-3 * f[0].hypot(f[1]),
            "{back:?} {f:?}"
        );
    }
}

#[test]
fn bow_into_the_flow_the_force_comes_from_ahead_and_is_smaller_than_abeam() {
    // the suggested heading puts the flow's force dead ahead; on a hull with more windage
    // and sway damping abeam it is then a fraction of the force abeam, and the planted
    // weather's own force there agrees with the prediction within its split's spread
    let v = thesis();
    let adv = Advisor::new(&v, 0.0).unwrap();
    let (from, heading) = (50f64.to_radians(), 320f64.to_radians());
    let f = lumped_ne(&v, heading, from, 0.3, 6.0, 80.0);
    let est = Estimate {
        weather_from_rad: from_of(f),
        force_n: f[0].hypot(f[1]),
        status: Status::Ok,
        ..Estimate::default()
    };
    let a = adv.advise(&est, heading);
    let flow = adv
        .flow(est.weather_from_rad, est.force_n, heading)
        .unwrap();
    assert!(ssa(a.suggested_heading_rad - flow.from_rad).abs() < 1e-12);
    let there = adv.flow_force_ne(&flow, a.suggested_heading_rad);
    assert!(ssa(from_of(there) - a.suggested_heading_rad).abs() < 1e-3);
    let size = there[0].hypot(there[1]);
    assert!(size < 0.6 * est.force_n, "{size} {}", est.force_n);
    let truth = lumped_ne(&v, a.suggested_heading_rad, from, 0.3, 6.0, 80.0);
    let true_size = truth[0].hypot(truth[1]);
    assert!(
        (size - true_size).abs() < 0.35 * true_size,
        "{size} {true_size}"
    );
    assert!(
        a.thrust_saving_pct > 0.0 && a.thrust_saving_pct < 100.0,
        "{a:?}"
    );
    // stern-to: the offset turns the suggestion by half a turn, the flow from astern
    let stern = Advisor::new(&v, PI).unwrap().advise(&est, heading);
    assert!(ssa(stern.suggested_heading_rad - flow.from_rad - PI).abs() < 1e-9);
}

#[test]
fn no_force_or_no_heading_gives_no_flow() {
    let adv = Advisor::new(&thesis(), 0.0).unwrap();
    assert!(adv.flow(1.0, 0.0, 0.0).is_none());
    assert!(adv.flow(1.0, f64::NAN, 0.0).is_none());
    assert!(adv.flow(f64::NAN, 10.0, 0.0).is_none());
    assert!(adv.flow(1.0, 10.0, f64::NAN).is_none());
}
