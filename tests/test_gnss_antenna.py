"""A GNSS antenna off the body origin (the vessel's ``gnss_antenna_m``): the receiver's fix
and velocity are the antenna's, and a turn swings it about the origin by its lever arm. The
estimators and the simulator's station keeper refer them to the origin."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward import bench
from windward.config import load_scenario, load_vessel
from windward.errors import ConfigError
from windward.estimate import circular_error_deg

ANTENNA_M = [3.0, 0.5]  # on the thesis boat's hardtop: 3 m forward, 0.5 m to starboard


def _turns(antenna_m):
    """The bench's 90° turns of the thesis boat in aligned weather (4 headings x 2 seeds),
    the antenna at ``antenna_m``: per run the log and the vessel with that antenna."""
    d = load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    d["gnss_antenna_m"] = antenna_m
    out = []
    for seed in range(2):
        for rel in (45.0, 135.0, 225.0, 315.0):
            sc = bench.scenario_of(bench.Cell("thesis-30ft", "aligned", rel, seed,
                                              turn_deg=90.0), 0)
            sc["vessel"] = d
            out.append(ww.simulate(load_scenario(sc)))
    return out, load_vessel(d).exactly_known()


def _p95_after_turn(log, vessel):
    r = ww.estimate(log.without_truth(), vessel, methods=["kalman"])["kalman"]
    err = np.abs(circular_error_deg(r.weather_from_deg, log["true_weather_from_10s_deg"]))
    t = log["time_s"].to_numpy()
    return float(np.percentile(err[(t >= bench.TURN_TIME_S) & (t < bench.TURN_TIME_S + 120)],
                               95))


def test_an_antenna_off_the_origin_is_referred_to_it_through_the_boats_turns():
    # measured: told of its antenna, kalman's p95 in the 120 s after the turn is 3.6 deg in
    # the median run, as with the antenna at the origin (3.8 deg); told nothing, the swing
    # of the antenna (4.2 m through the turn) is taken for motion: 73 deg
    logs, told = _turns(ANTENNA_M)
    not_told = load_vessel("thesis-30ft").exactly_known()
    p95_told = [_p95_after_turn(lg, told) for lg in logs]
    p95_not = [_p95_after_turn(lg, not_told) for lg in logs]
    origin_logs, at_origin = _turns([0.0, 0.0])
    p95_origin = [_p95_after_turn(lg, at_origin) for lg in origin_logs]
    assert np.median(p95_told) < 8.0, p95_told
    assert np.median(p95_told) < np.median(p95_origin) + 1.5, (p95_told, p95_origin)
    assert np.median(p95_not) > 3.0 * np.median(p95_told), (p95_not, p95_told)


def test_the_station_keeper_holds_the_origin_not_the_antenna():
    # the simulator's station keeper refers the antenna's fix to the origin as a DP system
    # with its lever arm does: through the 90° turn the origin stays about where it was held,
    # while the antenna swings by the arm (4.2 m apart at the ends of the turn)
    for lg, lg0 in zip(_turns(ANTENNA_M)[0][:4], _turns([0.0, 0.0])[0][:4], strict=True):
        f, f0 = lg.frame, lg0.frame
        late = f["time_s"].to_numpy() > 60.0
        drift = np.hypot(f["true_north_m"], f["true_east_m"])[late]
        drift0 = np.hypot(f0["true_north_m"], f0["true_east_m"])[late]
        assert np.percentile(drift, 95) < np.percentile(drift0, 95) + 0.5
        swing = np.hypot(f["north_m"] - f["true_north_m"], f["east_m"] - f["true_east_m"])
        assert abs(np.median(swing) - np.hypot(*ANTENNA_M)) < 0.6  # the arm, and the noise


def _sweep(seed, antenna_m):
    """test_calibrate's heading sweep (+-45 deg in 200 s), the antenna at ``antenna_m``."""
    d = load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    d["gnss_antenna_m"] = antenna_m
    h0 = 30.0
    return ww.simulate(load_scenario({
        "name": "sweep", "vessel": d, "duration_s": 200.0, "seed": seed,
        "initial": {"heading_deg": h0}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h0},
                      {"time_s": 40.0, "heading_deg": h0 + 45.0},
                      {"time_s": 80.0, "heading_deg": h0},
                      {"time_s": 120.0, "heading_deg": h0 - 45.0},
                      {"time_s": 160.0, "heading_deg": h0}],
        "wind": {"speed_mps": 5.0, "from_deg": 30.0, "gust_std_mps": 0.6},
        "current": {"speed_mps": 0.25, "to_deg": 250.0}})), load_vessel(d)


def test_the_offline_fits_refer_the_columns_to_the_origin_by_the_estimators_rule():
    from windward.estimate import at_origin, core_columns

    log, vessel = _sweep(3, ANTENNA_M)
    cols = core_columns(log.without_truth(), vessel)
    ref = at_origin(cols, vessel)
    f = log.frame
    # the fix, referred, is the origin's truth within the receiver's noise; as logged it is
    # off by the arm (3.04 m)
    off = np.hypot(ref["north_m"] - f["true_north_m"], ref["east_m"] - f["true_east_m"])
    raw = np.hypot(cols["north_m"] - f["true_north_m"], cols["east_m"] - f["true_east_m"])
    assert np.median(off) < 0.5 < np.hypot(*ANTENNA_M) - 0.5 < np.median(raw), (off, raw)
    # the velocity, referred where the yaw rate is known, is the origin's (the sway of a
    # point 3 m forward is 3 r more than the origin's: through the sweep's turns 0.2 m/s)
    turning = np.abs(f["true_r_dps"]) > 3.0
    assert turning.sum() > 20
    assert (np.median(np.abs(ref["v_mps"] - f["true_v_mps"])[turning])
            < 0.5 * np.median(np.abs(cols["v_mps"] - f["true_v_mps"])[turning]))
    # the surge's part, r * 0.5 m, is below the receiver's noise here: the rule itself
    r = cols["r_radps"]
    known = np.isfinite(r)
    assert known.sum() > 1000
    np.testing.assert_allclose((ref["u_mps"] - cols["u_mps"])[known], (r * ANTENNA_M[1])[known],
                               atol=1e-12)
    assert np.array_equal(ref["u_mps"][~known], cols["u_mps"][~known], equal_nan=True)
    # at the origin: the identity, the same dict
    origin = load_vessel("thesis-30ft")
    assert at_origin(cols, origin) is cols


def test_calibration_on_a_sweep_with_the_antenna_forward_recovers_the_planted_map():
    # test_calibrate's planted errors (gains 15 % high and 10 % low, reverse factors 0.72
    # and 0.5 instead of 0.6) on a boat whose antenna is 3 m forward: told of it, calibrate
    # recovers them within 2.5 standard errors as with the antenna at the origin
    from windward.identify import calibrate

    log, vessel = _sweep(7, ANTENNA_M)
    d = vessel.model_dump(mode="python")
    for t, g, rf in zip(d["thrusters"], (1.15, 0.9), (0.72, 0.5), strict=True):
        t["map"]["gain_n"] *= g
        t["map"]["reverse_factor"] = rf
    res = calibrate(log.without_truth(), load_vessel(d))
    p = res.parameters.set_index("name")
    for i in (0, 1):
        for key, true in {"gain_n": 8600.0, "reverse_factor": 0.6}.items():
            r = p.loc[f"thrusters[{i}].{key}"]
            assert abs(r["value"] - true) < 2.5 * r["std_error"], (i, key, r.to_dict())
    assert res.rms_after_n < 0.2 * res.rms_before_n
    # not told, the arm's swing through the turns is taken for motion: measured, the
    # balance's residual after the fit is 86 N against 10.5 N told
    d["gnss_antenna_m"] = [0.0, 0.0]
    assert calibrate(log.without_truth(), load_vessel(d)).rms_after_n > 3.0 * res.rms_after_n


def test_identification_of_a_boat_whose_antenna_is_forward_recovers_it_as_at_the_origin():
    # test_identify's unknown boat (perturbed from the thesis boat, seed 100) with its antenna
    # 3 m forward and 0.5 m to starboard, calm water: told of the antenna, every parameter
    # within 5 % as test_identify asks of the origin (measured: 1.4 % at most); not told,
    # the arm's sway in the turns swamps the sideways trials' sway (measured: it refuses,
    # sway damping without excitation)
    from windward import identify as idn
    from windward.perturb import IDENTIFIABLE, perturbed_vessel

    base = load_vessel("thesis-30ft")
    truth = perturbed_vessel(base, np.random.default_rng(100), IDENTIFIABLE)
    truth = load_vessel({**truth.model_dump(mode="python"), "gnss_antenna_m": ANTENNA_M})
    told = load_vessel({**base.model_dump(mode="python"), "gnss_antenna_m": ANTENNA_M})
    log = idn.simulate_trials(idn.trials_program(base), seed=0, truth=truth)
    res = idn.identify(log, told)
    tab = res.parameters.set_index("name")
    for n in ("thrust_gain", "reverse_factor", "idle_ahead_n", "idle_astern_n",
              "mass_sway_kg", "mass_yaw_kgm2"):
        rel = tab.loc[n, "value"] / idn.parameter(n, truth).value(truth) - 1
        assert abs(rel) < 0.05, (n, rel)
    assert np.abs(idn.damping_forces(res.vessel) / idn.damping_forces(truth) - 1).max() < 0.05


def test_an_antenna_off_the_hull_or_half_given_is_refused_naming_the_field():
    d = load_vessel("thesis-30ft").model_dump(mode="python")
    for bad, expected in (([200.0, 0.0], "within length_m"), ([1.0], "at least 2"),
                          ([float("nan"), 0.0], "finite")):
        with pytest.raises(ConfigError, match="gnss_antenna_m") as e:
            load_vessel({**d, "gnss_antenna_m": bad})
        assert expected in str(e.value) and "\n" not in str(e.value)


def test_a_log_without_a_yaw_rate_says_the_antennas_velocity_is_not_referred():
    import warnings

    from windward.errors import LogWarning

    log, vessel = _sweep(3, ANTENNA_M)
    no_rate = ww.Log(log.without_truth().frame.drop(columns=["r_dps"]), log.metadata)

    def said(lg, v):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            ww.estimate(lg, v, methods=["kalman"])
        return [str(x.message) for x in w if issubclass(x.category, LogWarning)
                and "yaw rate" in str(x.message)]

    msgs = said(no_rate, vessel)
    assert len(msgs) == 1 and "[3, 0.5]" in msgs[0] and "3.0 m" in msgs[0], msgs
    assert "\n" not in msgs[0]
    assert said(log.without_truth(), vessel) == []  # with the rate: referred, nothing said
    assert said(no_rate, load_vessel("thesis-30ft")) == []  # at the origin: nothing to refer
