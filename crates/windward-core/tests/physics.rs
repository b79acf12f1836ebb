//! Physics of the model and the simulator: analytic cases, dissipation, convergence order,
//! determinism. Each test names what it checks.
use windward_core::model::{
    rk4_step, Damping, Model, State, StepInput, Vessel, WeatherInput, Windage,
};
use windward_core::sensors::{Channel, Sensors};
use windward_core::sim::{self, CommandSpec, Control, Initial, Scenario, Segment};
use windward_core::thruster::{Mount, ThrustMap, Thruster};
use windward_core::weather::{Current, Waves, Weather, Wind};
use windward_core::MAX_THRUSTERS;

fn drive(id: &str, y_m: f64) -> Thruster {
    Thruster {
        id: id.into(),
        x_m: -4.2,
        y_m,
        mount: Mount::Steerable {
            max_steering_rad: 30f64.to_radians(),
            steering_rate_radps: 30f64.to_radians(),
        },
        map: ThrustMap::Linear {
            gain_n: 8600.0,
            reverse_factor: 0.6,
            idle_ahead_n: 500.0,
            idle_astern_n: 400.0,
        },
        time_constant_s: 0.5,
        uncertainty: None,
        rpm_source: Default::default(),
        angle_offset_rad: 0.0,
    }
}

/// A 30 ft boat like the thesis' (numbers as in the thesis-30ft preset).
fn boat() -> Vessel {
    Vessel {
        name: "test-boat".into(),
        length_m: 9.1,
        mass_kg: 5000.0,
        x_g_m: 0.3,
        mass_matrix: [
            [5500.0, 0.0, 0.0],
            [0.0, 9000.0, 1500.0],
            [0.0, 1500.0, 41400.0],
        ],
        damping: Damping {
            linear: [[275.0, 0.0, 0.0], [0.0, 900.0, 50.0], [0.0, 30.0, 8300.0]],
            surge_linear_astern: 410.0,
            surge_quadratic_ahead: 270.0,
            surge_quadratic_astern: 540.0,
            sway_quadratic: 2300.0,
            yaw_quadratic: 55000.0,
        },
        windage: Windage {
            frontal_area_m2: 4.5,
            lateral_area_m2: 12.0,
            c_x: 0.55,
            c_y: 0.9,
            c_n: 0.1,
        },
        thrusters: vec![drive("port", -0.34), drive("stbd", 0.34)],
        uncertainty_correlation: None,
        wave_drift_abeam_ratio: 1.0,
        gnss_antenna_m: [0.0, 0.0],
    }
}

fn quiet_channel() -> Channel {
    Channel {
        rate_hz: 10.0,
        noise_std: 0.0,
        bias: 0.0,
        time_constant_s: 0.0,
        dropout_probability: 0.0,
    }
}

fn open_loop(
    vessel: Vessel,
    weather: Weather,
    commands: Vec<CommandSpec>,
    duration_s: f64,
) -> Scenario {
    Scenario {
        name: "test".into(),
        vessel,
        weather,
        control: Control::OpenLoop {
            segments: vec![Segment {
                time_s: 0.0,
                commands,
            }],
        },
        sensors: Sensors {
            log_rate_hz: 10.0,
            gnss_position: quiet_channel(),
            velocity: quiet_channel(),
            heading: quiet_channel(),
            yaw_rate: quiet_channel(),
        },
        initial: Initial::default(),
        duration_s,
        dt_s: 0.02,
        seed: 7,
        truth_window_s: 60.0,
        in_loop: None,
    }
}

fn last(log: &sim::SimLog, name: &str) -> f64 {
    *log.column(name).unwrap().last().unwrap()
}

#[test]
fn drifts_with_current_when_idle() {
    let weather = Weather {
        current: Current {
            speed_mps: 0.6,
            to_rad: 60f64.to_radians(),
            ..Current::default()
        },
        ..Weather::default()
    };
    let scn = open_loop(boat(), weather, vec![CommandSpec::default(); 2], 600.0);
    let log = sim::run(&scn).unwrap();
    let psi = last(&log, "true_heading_deg").to_radians();
    let (u, v) = (last(&log, "true_u_mps"), last(&log, "true_v_mps"));
    let v_n = psi.cos() * u - psi.sin() * v;
    let v_e = psi.sin() * u + psi.cos() * v;
    assert!(
        (v_n - 0.6 * 60f64.to_radians().cos()).abs() < 1e-4,
        "v_n = {v_n}"
    );
    assert!(
        (v_e - 0.6 * 60f64.to_radians().sin()).abs() < 1e-4,
        "v_e = {v_e}"
    );
    // the lumped force of the current is what a still-water model's damping d(nu) would
    // need: M nu_dot + C nu + d(nu) = tau_env with nu_dot = 0, r = 0
    let (x_u, x_uu) = if u >= 0.0 {
        (275.0, 270.0)
    } else {
        (410.0, 540.0)
    };
    let x_expected = x_u * u + x_uu * u.abs() * u;
    let y_expected = 900.0 * v + 2300.0 * v.abs() * v;
    assert!((last(&log, "true_current_x_n") - x_expected).abs() < 1e-3 * x_expected.abs().max(1.0));
    assert!((last(&log, "true_current_y_n") - y_expected).abs() < 1e-3 * y_expected.abs().max(1.0));
}

#[test]
fn constant_thrust_reaches_analytic_terminal_speed() {
    // both drives ahead, straight, throttle 20 %: T = 2 (500 + 0.2 8600) = 4440 N
    let cmd = CommandSpec {
        throttle: 0.2,
        gear: 1,
        ..CommandSpec::default()
    };
    let scn = open_loop(boat(), Weather::default(), vec![cmd; 2], 400.0);
    let log = sim::run(&scn).unwrap();
    let thrust = 2.0 * (500.0 + 0.2 * 8600.0);
    // X_u u + X_|u|u u^2 = T
    let (a, b): (f64, f64) = (270.0, 275.0);
    let u_terminal = (-b + (b * b + 4.0 * a * thrust).sqrt()) / (2.0 * a);
    let u = last(&log, "true_u_mps");
    assert!(
        (u - u_terminal).abs() < 1e-6 * u_terminal,
        "u = {u}, analytic {u_terminal}"
    );
    assert!(last(&log, "true_v_mps").abs() < 1e-9);
    // astern in gear at zero throttle: idle astern thrust against the astern damping
    let cmd = CommandSpec {
        gear: -1,
        ..CommandSpec::default()
    };
    let log = sim::run(&open_loop(boat(), Weather::default(), vec![cmd; 2], 400.0)).unwrap();
    let (a, b, t): (f64, f64, f64) = (540.0, 410.0, 800.0);
    let u_astern = -(-b + (b * b + 4.0 * a * t).sqrt()) / (2.0 * a);
    let u = last(&log, "true_u_mps");
    assert!(
        (u - u_astern).abs() < 1e-6 * u_astern.abs(),
        "u = {u}, analytic {u_astern}"
    );
}

#[test]
fn kinetic_energy_never_increases_without_input_or_weather() {
    let model = Model::new(boat()).unwrap();
    let mut x = State {
        eta: [0.0, 0.0, 0.3],
        nu: [1.5, -0.8, 0.2],
        thrust_n: [0.0; MAX_THRUSTERS],
    };
    let input = StepInput::default();
    let mut e_prev = model.kinetic_energy_j(&x.nu);
    let e0 = e_prev;
    for _ in 0..20_000 {
        x = rk4_step(&model, &x, &input, 0.02);
        let e = model.kinetic_energy_j(&x.nu);
        assert!(
            e <= e_prev * (1.0 + 1e-12),
            "energy rose from {e_prev} to {e}"
        );
        e_prev = e;
    }
    assert!(
        e_prev < 1e-3 * e0,
        "damping dissipates: {e_prev} of {e0} left"
    );
}

#[test]
fn rk4_error_shrinks_sixteenfold_when_step_halves() {
    let model = Model::new(boat()).unwrap();
    let mut input = StepInput::default();
    input.thrust_cmd_n[0] = 3000.0;
    input.thrust_cmd_n[1] = -1500.0;
    input.set_alpha(0, 0.2);
    input.set_alpha(1, -0.1);
    input.weather = WeatherInput {
        wind_north_mps: -6.0,
        wind_east_mps: 2.0,
        air_density_kgpm3: 1.224,
        current_north_mps: 0.3,
        current_east_mps: -0.4,
        ..WeatherInput::default()
    };
    input.weather.set_wave(-200.0, 80.0, 0.05);
    let x0 = State {
        eta: [0.0, 0.0, 0.4],
        nu: [1.0, 0.5, -0.1],
        thrust_n: [0.0; MAX_THRUSTERS],
    };
    let t_end = 8.0;
    let integrate = |dt: f64| {
        let mut x = x0;
        for _ in 0..(t_end / dt).round() as usize {
            x = rk4_step(&model, &x, &input, dt);
        }
        x
    };
    let reference = integrate(0.002);
    let err = |x: State| {
        let mut e: f64 = 0.0;
        for i in 0..3 {
            e = e
                .max((x.eta[i] - reference.eta[i]).abs())
                .max((x.nu[i] - reference.nu[i]).abs());
        }
        e
    };
    let (e1, e2, e3) = (
        err(integrate(0.2)),
        err(integrate(0.1)),
        err(integrate(0.05)),
    );
    for (coarse, fine) in [(e1, e2), (e2, e3)] {
        let ratio = coarse / fine;
        assert!(
            (12.0..20.0).contains(&ratio),
            "error ratio {ratio} ({coarse} / {fine})"
        );
    }
}

fn weathered() -> Weather {
    Weather {
        wind: Wind {
            speed_mps: 5.0,
            from_rad: 0.5,
            gust_std_mps: 1.0,
            gust_time_constant_s: 8.0,
            direction_std_rad: 0.1,
            direction_time_constant_s: 100.0,
            air_density_kgpm3: 1.224,
        },
        waves: Waves {
            mean_force_n: 100.0,
            from_rad: 0.5,
            oscillation_std_n: 30.0,
            peak_frequency_radps: 0.8,
            damping_ratio: 0.1,
            slow_std_n_per_sqrt_s: 1.0,
            slow_bound_n: 50.0,
            yaw_coefficient: 0.05,
        },
        current: Current {
            speed_mps: 0.2,
            to_rad: 3.6,
            speed_std_mps: 0.02,
            speed_time_constant_s: 300.0,
            direction_std_rad: 0.05,
            direction_time_constant_s: 300.0,
        },
        ..Weather::default()
    }
}

#[test]
fn same_seed_gives_the_same_log_bit_for_bit_and_parallel_equals_serial() {
    let mut scn = open_loop(boat(), weathered(), vec![CommandSpec::default(); 2], 60.0);
    scn.sensors.gnss_position.noise_std = 0.5;
    scn.sensors.gnss_position.time_constant_s = 20.0;
    scn.sensors.heading.dropout_probability = 0.1;
    let a = sim::run(&scn).unwrap();
    let b = sim::run(&scn).unwrap();
    for (ca, cb) in a.columns.iter().zip(&b.columns) {
        for (x, y) in ca.iter().zip(cb) {
            assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
        }
    }
    let mut other = scn.clone();
    other.seed = 8;
    let many = sim::run_many(&[scn.clone(), other.clone()], Some(2));
    assert_eq!(
        many[0].as_ref().unwrap().column("true_north_m"),
        a.column("true_north_m")
    );
    let c = sim::run(&other).unwrap();
    assert_eq!(
        many[1].as_ref().unwrap().column("true_north_m"),
        c.column("true_north_m")
    );
    assert_ne!(a.column("true_north_m"), c.column("true_north_m"));
    // dropouts are NaN, about at the stated rate
    let h = a.column("heading_deg").unwrap();
    let share = h.iter().filter(|x| x.is_nan()).count() as f64 / h.len() as f64;
    assert!((0.05..0.15).contains(&share), "dropout share {share}");
}

#[test]
fn lumped_force_is_the_sum_of_its_sources() {
    // bookkeeping of the truth columns: env = wind + wave + current in every row and frame
    let scn = open_loop(boat(), weathered(), vec![CommandSpec::default(); 2], 30.0);
    let log = sim::run(&scn).unwrap();
    for q in ["x_n", "y_n", "n_nm", "north_n", "east_n"] {
        let env = log.column(&format!("true_env_{q}")).unwrap();
        let parts: Vec<&[f64]> = ["wind", "wave", "current"]
            .iter()
            .map(|s| log.column(&format!("true_{s}_{q}")).unwrap())
            .collect();
        for k in 0..env.len() {
            let sum = parts[0][k] + parts[1][k] + parts[2][k];
            assert!((env[k] - sum).abs() <= 1e-9 * (1.0 + sum.abs()));
        }
    }
}

#[test]
fn impossible_parameters_are_rejected_with_the_field_named() {
    let mut v = boat();
    v.mass_matrix[1][2] = 99.0;
    let e = Model::new(v).unwrap_err().to_string();
    assert!(e.contains("mass_matrix") && e.contains("symmetric"), "{e}");
    let mut v = boat();
    v.mass_matrix[2][2] = -1.0;
    let e = Model::new(v).unwrap_err().to_string();
    assert!(e.contains("positive definite"), "{e}");
    let mut scn = open_loop(
        boat(),
        Weather::default(),
        vec![CommandSpec::default(); 2],
        10.0,
    );
    scn.sensors.velocity.rate_hz = 3.0;
    let e = sim::run(&scn).unwrap_err().to_string();
    assert!(e.contains("sensors.velocity.rate_hz"), "{e}");
    scn.sensors.velocity.rate_hz = 10.0;
    scn.duration_s = -1.0;
    assert!(sim::run(&scn)
        .unwrap_err()
        .to_string()
        .contains("duration_s"));
}

#[test]
fn the_feed_forward_shrinkage_leaves_the_least_expected_residual_force() {
    // E|1 - g e^{i e}|^2 over a Gaussian direction error e of standard deviation sigma, by
    // quadrature over +-6 sigma: least at the shrinkage, and more at 0.9 and 1.1 times it
    let residual = |g: f64, sigma: f64| {
        let n = 4001;
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..n {
            let e = sigma * (-6.0 + 12.0 * k as f64 / (n - 1) as f64);
            let w = (-0.5 * (e / sigma).powi(2)).exp();
            num += w * (1.0 - 2.0 * g * e.cos() + g * g);
            den += w;
        }
        num / den
    };
    for sigma_deg in [5.0f64, 20.0, 48.0, 90.0] {
        let sigma = sigma_deg.to_radians();
        let g = sim::feed_forward_shrinkage(sigma);
        let best = residual(g, sigma);
        assert!(best < residual(0.9 * g, sigma) && best < residual(1.1 * g, sigma));
        assert!(best < residual(1.0, sigma) || sigma_deg < 10.0);
        // the least residual is 1 - g^2 (a share of the force squared), below no feed-forward
        assert!(
            (best - (1.0 - g * g)).abs() < 1e-7,
            "{sigma_deg}: {best} against {}",
            1.0 - g * g
        );
    }
}

#[test]
fn the_exact_reference_is_the_weathers_force_on_the_hull_at_rest() {
    // a current alone, flowing north, the bow north: on a hull at rest it pushes along +x by
    // the surge damping at the current's speed (linear + quadratic, ahead: the water comes
    // from ahead relative to the hull, which then moves astern through it), and nothing else
    let model = Model::new(boat()).unwrap();
    let v_c = 0.4;
    let w = WeatherInput {
        current_north_mps: v_c,
        air_density_kgpm3: 1.224,
        ..WeatherInput::default()
    };
    let f = sim::exact_reference_force(&model, 1.0, 0.0, &w);
    let d = model.damping(-v_c, 0.0, 0.0);
    assert!(
        (f[0] + d[0]).abs() < 1e-9 && f[0] > 0.0,
        "{f:?} against {d:?}"
    );
    assert!(f[1].abs() < 1e-9 && f[2].abs() < 1e-9, "{f:?}");
    // turned with the scene: the bow east, the same northgoing current pushes the hull to
    // port (north is its -y), by the sway damping (and its yaw coupling) at that speed
    let g = sim::exact_reference_force(&model, 0.0, 1.0, &w);
    let dy = model.damping(0.0, v_c, 0.0);
    assert!(g[0].abs() < 1e-9 && g[1] < 0.0, "{g:?}");
    assert!(
        (g[1] + dy[1]).abs() < 1e-9 && (g[2] + dy[2]).abs() < 1e-9,
        "{g:?} against {dy:?}"
    );
    // the boat's own motion does not enter: the current part of the force on a hull moving
    // through the water, d(nu) - d(nu - nu_c), differs from it by the damping of that motion
    let moving = model.env_forces(1.0, 0.0, &[0.2, 0.1, 0.0], &w);
    assert!((moving.current[0] - f[0]).abs() > 1.0, "{moving:?} {f:?}");
}

#[test]
fn the_wave_drift_turns_with_the_hull_by_its_abeam_ratio() {
    // waves of 300 N (head-sea size) going to 40 deg; a hull with 3 times the drift abeam
    let mut v = boat();
    v.wave_drift_abeam_ratio = 3.0;
    let model = Model::new(v).unwrap();
    let to = 40f64.to_radians();
    let mut w = WeatherInput::default();
    w.set_wave(300.0 * to.cos(), 300.0 * to.sin(), 0.05);
    let body = |psi: f64| {
        let (s, c) = psi.sin_cos();
        model.wave_force(c, s, &w)
    };
    // head (or following) seas: the drift as given, along the hull; beam seas: 3 times it
    let head = body(to + std::f64::consts::PI);
    assert!(
        (head[0] + 300.0).abs() < 1e-9 && head[1].abs() < 1e-9,
        "{head:?}"
    );
    let beam = body(to - 0.5 * std::f64::consts::PI);
    assert!(
        beam[0].abs() < 1e-9 && (beam[1] - 900.0).abs() < 1e-9,
        "{beam:?}"
    );
    // oblique seas: the force leans towards the beam, off the waves' own direction
    let psi = to - 45f64.to_radians();
    let f = body(psi);
    let (s, c) = psi.sin_cos();
    let ned_dir = (s * f[0] + c * f[1]).atan2(c * f[0] - s * f[1]);
    assert!(
        (ned_dir - to).to_degrees() > 20.0,
        "{}",
        (ned_dir - to).to_degrees()
    );
    // rotation equivariance: turning the waves and the hull together leaves the body force
    for turn in [0.3_f64, 1.7, -2.4] {
        let mut wr = WeatherInput::default();
        let t = to + turn;
        wr.set_wave(300.0 * t.cos(), 300.0 * t.sin(), 0.05);
        let (s, c) = (psi + turn).sin_cos();
        let g = model.wave_force(c, s, &wr);
        for i in 0..3 {
            assert!(
                (g[i] - f[i]).abs() < 1e-9 * (1.0 + f[i].abs()),
                "{turn} {i}"
            );
        }
    }
    // a ratio of 1 gives the same NED force at every heading; none is refused by name
    let plain = Model::new(boat()).unwrap();
    for psi in [0.0_f64, 1.0, 2.5] {
        let (s, c) = psi.sin_cos();
        let b = plain.wave_force(c, s, &w);
        assert!((c * b[0] - s * b[1] - 300.0 * to.cos()).abs() < 1e-9);
        assert!((s * b[0] + c * b[1] - 300.0 * to.sin()).abs() < 1e-9);
    }
    let mut bad = boat();
    bad.wave_drift_abeam_ratio = 0.0;
    let e = Model::new(bad).unwrap_err().to_string();
    assert!(e.contains("wave_drift_abeam_ratio"), "{e}");
}

#[test]
fn a_gnss_antenna_off_the_origin_moves_as_a_body_point_and_is_referred_back_exactly() {
    use windward_core::estimators::Sample;
    // the boat turning on the spot (port ahead, starboard astern) and drifting in a current,
    // its antenna 3 m forward and 0.5 m to starboard of the origin; noiseless sensors
    let mut vessel = boat();
    vessel.gnss_antenna_m = [3.0, 0.5];
    let weather = Weather {
        current: Current {
            speed_mps: 0.3,
            to_rad: 1.0,
            ..Current::default()
        },
        ..Weather::default()
    };
    let ahead = CommandSpec {
        throttle: 0.3,
        gear: 1,
        ..CommandSpec::default()
    };
    let astern = CommandSpec {
        throttle: 0.3,
        gear: -1,
        ..CommandSpec::default()
    };
    let log = sim::run(&open_loop(vessel, weather, vec![ahead, astern], 120.0)).unwrap();
    let c = |n: &str| log.column(n).unwrap();
    let (n, e, hd) = (c("north_m"), c("east_m"), c("heading_deg"));
    let (u, v, r) = (c("u_mps"), c("v_mps"), c("r_dps"));
    let (tn, te, tu, tv) = (
        c("true_north_m"),
        c("true_east_m"),
        c("true_u_mps"),
        c("true_v_mps"),
    );
    let t = c("time_s");
    assert!(r[600].abs() > 3.0, "the boat turns: {} deg/s", r[600]);
    let mut worst_kinematics: f64 = 0.0;
    for k in 1..t.len() - 1 {
        // the antenna's velocity is its fix's rate of change (central difference, 0.1 s),
        // turned into the body: d/dt (eta + R p) = R (nu + r z x p)
        let psi = hd[k].to_radians();
        let dn = (n[k + 1] - n[k - 1]) / (t[k + 1] - t[k - 1]);
        let de = (e[k + 1] - e[k - 1]) / (t[k + 1] - t[k - 1]);
        let (ub, vb) = (
            psi.cos() * dn + psi.sin() * de,
            -psi.sin() * dn + psi.cos() * de,
        );
        worst_kinematics = worst_kinematics.max((ub - u[k]).abs().max((vb - v[k]).abs()));
        // and the estimators' reference to the origin recovers the body origin's own
        let s = Sample {
            north_m: n[k],
            east_m: e[k],
            heading_rad: psi,
            u_mps: u[k],
            v_mps: v[k],
            r_radps: r[k].to_radians(),
            ..Sample::default()
        }
        .at_origin([3.0, 0.5]);
        for (got, want) in [
            (s.north_m, tn[k]),
            (s.east_m, te[k]),
            (s.u_mps, tu[k]),
            (s.v_mps, tv[k]),
        ] {
            assert!((got - want).abs() < 1e-9, "row {k}: {got} vs {want}");
        }
    }
    // central differences of a 0.1 s log: second order in the step
    assert!(worst_kinematics < 5e-3, "{worst_kinematics} m/s");
    // at the origin the reference is the identity
    let s = Sample {
        north_m: 1.0,
        east_m: -2.0,
        heading_rad: 0.3,
        u_mps: 0.2,
        v_mps: -0.1,
        r_radps: 0.05,
        wind_north_mps: 0.0,
        wind_east_mps: 0.0,
        ..Sample::default()
    };
    assert_eq!(s.at_origin([0.0, 0.0]), s);
}
