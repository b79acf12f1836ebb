"""The simulator as physics: equivariance, drift, station keeping, balance, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import windward as ww

from conftest import circular_diff_deg, quiet_sensors, rotate_ne


def _supply_dp(theta_deg: float, weather_deg: float) -> ww.Scenario:
    return ww.load_scenario({
        "name": "eq-supply", "vessel": "supply", "duration_s": 120.0, "seed": 11,
        "initial": {"heading_deg": 10.0 + theta_deg, "north_m": 0.0, "east_m": 0.0},
        "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 3.0 * math.cos(math.radians(theta_deg)),
                       "east_m": 3.0 * math.sin(math.radians(theta_deg)),
                       "heading_deg": 25.0 + theta_deg}],
        "wind": {"speed_mps": 8.0, "from_deg": weather_deg + theta_deg, "gust_std_mps": 1.0,
                 "direction_std_deg": 5.0},
        "current": {"speed_mps": 0.4, "to_deg": weather_deg + 150.0 + theta_deg,
                    "speed_std_mps": 0.02, "direction_std_deg": 2.0},
        "waves": {"mean_force_n": 4e4, "from_deg": weather_deg - 20.0 + theta_deg,
                  "oscillation_std_n": 1e4},
        "sensors": quiet_sensors(),
    })


def _outboard_open_loop(theta_deg: float, weather_deg: float) -> ww.Scenario:
    return ww.load_scenario({
        "name": "eq-outboard", "vessel": "thesis-30ft", "duration_s": 60.0, "seed": 12,
        "initial": {"heading_deg": 40.0 + theta_deg, "u_mps": 0.5},
        "open_loop": [{"time_s": 0.0, "commands": {
            "port": {"gear": 1, "throttle_pct": 10.0, "steering_deg": 12.0},
            "stbd": {"gear": -1, "throttle_pct": 5.0, "steering_deg": -8.0}}}],
        "wind": {"speed_mps": 6.0, "from_deg": weather_deg + theta_deg, "gust_std_mps": 1.0},
        "current": {"speed_mps": 0.3, "to_deg": weather_deg + 100.0 + theta_deg},
        "waves": {"mean_force_n": 80.0, "from_deg": weather_deg + theta_deg,
                  "oscillation_std_n": 30.0},
        "sensors": quiet_sensors(),
    })


@settings(max_examples=6, deadline=None)
@given(theta=st.floats(-180.0, 180.0), weather=st.floats(0.0, 360.0),
       make=st.sampled_from([_supply_dp, _outboard_open_loop]))
def test_rotating_weather_heading_and_setpoint_rotates_the_trajectory(theta, weather, make):
    base = ww.simulate(make(0.0, weather)).frame
    rot = ww.simulate(make(theta, weather)).frame
    n, e = rotate_ne(base["true_north_m"], base["true_east_m"], math.radians(theta))
    scale = 1.0 + np.abs(base[["true_north_m", "true_east_m"]].to_numpy()).max()
    assert np.abs(rot["true_north_m"] - n).max() < 1e-6 * scale
    assert np.abs(rot["true_east_m"] - e).max() < 1e-6 * scale
    dpsi = circular_diff_deg(rot["true_heading_deg"], base["true_heading_deg"] + theta)
    assert np.abs(dpsi).max() < 1e-6
    # body-frame quantities do not change
    for col in ("true_u_mps", "true_v_mps", "true_r_dps", "true_env_x_n", "true_env_y_n"):
        tol = 1e-6 * (1.0 + np.abs(base[col]).max())
        assert np.abs(rot[col] - base[col]).max() < tol, col
    dw = circular_diff_deg(rot["true_weather_from_deg"], base["true_weather_from_deg"] + theta)
    assert np.abs(dw).max() < 1e-6


def test_idle_boat_drifts_at_the_current_velocity():
    # still air would brake a drifting boat a little (windage): take the air away
    scn = ww.load_scenario({
        "name": "drift-current", "vessel": "cruiser-50ft", "duration_s": 900.0,
        "initial": {"heading_deg": 75.0}, "open_loop": [],
        "current": {"speed_mps": 0.5, "to_deg": 300.0}, "wind": {"air_density_kgpm3": 1e-12},
        "sensors": quiet_sensors()})
    f = ww.simulate(scn).frame
    t = f["time_s"].to_numpy()
    late = t > 800.0
    v_n = np.gradient(f["true_north_m"].to_numpy(), t)[late]
    v_e = np.gradient(f["true_east_m"].to_numpy(), t)[late]
    np.testing.assert_allclose(v_n, 0.5 * math.cos(math.radians(300.0)), atol=1e-4)
    np.testing.assert_allclose(v_e, 0.5 * math.sin(math.radians(300.0)), atol=1e-4)


# hold radius (95th percentile, after the first fifth of the run) each preset's nominal
# scenario must keep; docs/vessels.md states the same numbers
HOLD = [("thesis-facing", 1.0), ("thesis-away", 1.5), ("thesis-quarter-turn", 1.5),
        ("cruiser-hold", 1.5), ("otter-hold", 2.5), ("supply-hold", 1.5)]


@pytest.mark.parametrize(("name", "radius_m"), HOLD)
def test_every_preset_holds_station_in_its_nominal_weather(name, radius_m):
    log = ww.simulate(name)
    s = log.summary()
    assert s["hold_radius_p95_m"] < radius_m, s
    assert s["weather_force_n"] > 0


def test_quarter_turn_reaches_the_new_heading(facing_log):
    f = ww.simulate("thesis-quarter-turn").frame
    late = f[f["time_s"] > 150]
    assert np.abs(circular_diff_deg(late["true_heading_deg"], 120.0)).max() < 3.0
    early = f[(f["time_s"] > 20) & (f["time_s"] < 60)]
    assert np.abs(circular_diff_deg(early["true_heading_deg"], 30.0)).max() < 3.0


def test_newtons_law_holds_for_the_lumped_force_while_drifting():
    """M nu_dot + C_RB(nu) nu + d(nu) = tau + tau_env, with tau = 0 (eq. 4.1)."""
    scn = ww.load_scenario("drift").with_changes(sensors=quiet_sensors())
    f = ww.simulate(scn).frame
    v = scn.vessel
    m = np.array(v.mass.mass_matrix())
    t = f["time_s"].to_numpy()
    nu = np.column_stack([f["true_u_mps"], f["true_v_mps"], np.radians(f["true_r_dps"])])
    nu_dot = np.gradient(nu, t, axis=0)
    u, vv, r = nu.T
    mass, xg = v.mass.mass_kg, v.mass.x_g_m
    c = np.column_stack([-mass * (xg * r + vv) * r, mass * u * r, mass * xg * r * u])
    d = v.damping
    xu = np.where(u >= 0, d.surge_linear_ahead, d.surge_linear_astern)
    xuu = np.where(u >= 0, d.surge_quadratic_ahead, d.surge_quadratic_astern)
    damp = np.column_stack([
        xu * u + xuu * np.abs(u) * u,
        d.sway_linear * vv + d.sway_yaw_linear * r + d.sway_quadratic * np.abs(vv) * vv,
        d.yaw_sway_linear * vv + d.yaw_linear * r + d.yaw_quadratic * np.abs(r) * r])
    lhs = nu_dot @ m.T + c + damp
    env = f[["true_env_x_n", "true_env_y_n", "true_env_n_nm"]].to_numpy()
    mid = slice(5, -5)
    resid = (lhs - env)[mid]
    # a 10 Hz central difference of a process with white gusts: compare 10 s means
    k = 100
    n = (len(resid) // k) * k
    block = resid[:n].reshape(-1, k, 3).mean(axis=1)
    scale = np.abs(env[mid]).mean(axis=0)
    assert (np.abs(block) < 0.05 * scale + 1e-9).all(), (np.abs(block).max(axis=0), scale)


def test_weather_truth_points_into_a_steady_head_current():
    scn = ww.load_scenario({
        "name": "head-current", "vessel": "thesis-30ft", "duration_s": 200.0,
        "initial": {"heading_deg": 30.0}, "controller": {},
        "current": {"speed_mps": 0.3, "to_deg": 210.0}, "sensors": quiet_sensors()})
    f = ww.simulate(scn).frame
    late = f[f["time_s"] > 100]
    assert np.abs(circular_diff_deg(late["true_weather_from_deg"], 30.0)).max() < 0.5


def test_same_seed_same_log_bit_for_bit_and_parallel_equals_serial():
    a = ww.simulate("thesis-away").frame
    b = ww.simulate("thesis-away").frame
    assert a.equals(b)
    scns = [ww.load_scenario("thesis-away"),
            ww.load_scenario("thesis-away").with_changes(seed=99)]
    many = ww.simulate_many(scns, workers=2)
    assert many[0].frame.equals(a)
    assert not many[1].frame["north_m"].equals(a["north_m"])


def test_sensors_sample_at_their_own_rates_and_drop_out_as_nan():
    scn = ww.load_scenario("thesis-facing").with_changes(
        duration_s=60.0,
        sensors={"gnss_position": {"rate_hz": 1.0}, "heading": {"dropout_probability": 0.2}})
    f = ww.simulate(scn).frame
    gnss = f["north_m"].notna().to_numpy()
    assert gnss[::10].all() and not gnss[1::10].any()
    share = f["heading_deg"].isna().mean()
    assert 0.12 < share < 0.28
    # the controller keeps holding on the samples it has
    assert ww.Log(f).summary()["hold_radius_p95_m"] < 1.5


def test_log_has_units_in_every_column_name(facing_log):
    units = ("_s", "_m", "_deg", "_mps", "_dps", "_pct", "_n", "_nm", "_gear", "_saturated",
             "_rpm")
    for c in facing_log.columns:
        assert c.endswith(units), c


def test_moves_to_another_point_and_holds_it():
    scn = ww.load_scenario("thesis-facing").with_changes(
        duration_s=240.0,
        setpoints=[{"time_s": 0.0}, {"time_s": 30.0, "north_m": 15.0, "east_m": -10.0}])
    f = ww.simulate(scn).frame
    late = f[f["time_s"] > 180]
    dist = np.hypot(late["true_north_m"] - 15.0, late["true_east_m"] + 10.0)
    assert dist.max() < 1.5
    assert (f["setpoint_north_m"].iloc[-1], f["setpoint_east_m"].iloc[-1]) == (15.0, -10.0)
    # the reference filter moves the boat smoothly: no faster than its speed limit and a margin
    speed = np.hypot(f["true_u_mps"], f["true_v_mps"])
    assert speed.max() < 0.5 * 1.6


def test_sensor_bias_shifts_the_measurement_only():
    scn = ww.load_scenario("thesis-facing").with_changes(duration_s=30.0)
    biased = scn.with_changes(sensors={"heading": {"bias_deg": 2.0, "noise_std_deg": 0.0}})
    f = ww.simulate(biased).frame
    assert np.allclose(circular_diff_deg(f["heading_deg"], f["true_heading_deg"]), 2.0)


def _shifts(f, drive: str) -> np.ndarray:
    """The times of a drive's gear changes, s."""
    g = f[f"{drive}_gear"].to_numpy()
    return f["time_s"].to_numpy()[1:][np.diff(g) != 0]


@pytest.mark.parametrize("seed", [41, 42, 43])
def test_the_helm_pulses_its_gears_no_faster_than_the_gearbox_shifts(seed):
    """Bow into moderate weather the thesis boat's drives need less than their idle thrust, so
    the helm pulses them (`[controller] gear_dwell_s`, 0.5 s by default). No gear is held less
    than the dwell, none goes from ahead to astern without neutral, and the position is held
    about as tightly as with a gearbox that could shift at every control step (which then
    shifts several times a second: what no boat does)."""
    base = ww.load_scenario("thesis-facing").with_changes(seed=seed, duration_s=240.0)

    def run(dwell: float):
        d = base.model_dump(mode="python")
        d["controller"]["gear_dwell_s"] = dwell
        return ww.simulate(ww.load_scenario(d)).frame

    pulsed, free = run(0.5), run(0.0)
    late = pulsed["time_s"] >= 60.0
    for drive in ("port", "stbd"):
        t = _shifts(pulsed, drive)
        assert len(t) > 20, "below idle it pulses"
        assert np.all(np.diff(t) >= 0.5 - 1e-6), np.diff(t).min()
        g = pulsed[f"{drive}_gear"].to_numpy()
        assert np.all(np.abs(np.diff(g)) <= 1), "ahead to astern through neutral"
        # the gearbox that shifts at any step does so many times a second
        assert len(_shifts(free, drive)) > 4 * len(t)

    def hold_p95(f):
        k = f["time_s"] >= 60.0
        return float(np.percentile(np.hypot(f.loc[k, "true_north_m"], f.loc[k, "true_east_m"]),
                                   95))

    assert late.any()
    assert hold_p95(pulsed) <= 1.25 * hold_p95(free) + 0.05, (hold_p95(pulsed), hold_p95(free))
