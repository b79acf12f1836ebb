"""A log of GNSS fixes alone: no SOG and COG, no speed log (benchmarks/gnss_errors.py
--fixes-only). The Kalman filters then learn the motion from the fixes."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.config import load_scenario
from windward.errors import LogWarning
from windward.estimate import circular_error_deg

SEEDS = range(10, 16)
HOLDS = ("thesis-away", "thesis-facing")


def _fixes_only(frame):
    out = frame.copy()
    out[["u_mps", "v_mps"]] = np.nan
    return out


def _run(scenario, method, vessel="thesis-30ft"):
    frame = _fixes_only(ww.simulate(scenario).frame)
    res = ww.estimate(frame, vessel, methods=[method])[method].to_pandas()
    err = np.abs(circular_error_deg(res["weather_from_deg"].to_numpy(),
                                    frame["true_weather_from_deg"].to_numpy()))
    return frame["time_s"].to_numpy(), err, res


@pytest.mark.parametrize("method", ["kalman", "kalman-ned"])
def test_the_kalman_filters_estimate_from_fixes_alone(method):
    # before, the filters waited for a sample with a velocity to start, and on a log of
    # fixes alone every sample was empty. Measured over these 12 runs: kalman 1.3-5.0 deg
    # (median 2.5), kalman-ned 1.5-5.3 deg; within ±1σ 64-98 % and 42-100 % of the time
    medians, within = [], []
    for hold in HOLDS:
        for seed in SEEDS:
            t, err, res = _run(load_scenario(hold).with_changes(seed=seed), method)
            assert np.isfinite(res["weather_from_deg"].to_numpy()[t > 10.0]).all()
            late = t > 100.0
            medians.append(float(np.median(err[late])))
            within.append(float(np.mean(err[late] <= res["sigma_deg"].to_numpy()[late])))
    assert np.median(medians) < 4.0, medians
    assert np.mean(np.array(medians) < 8.0) >= 0.9, medians
    assert np.mean(within) > 0.6, within


def test_fixes_that_wander_with_no_velocity_are_not_called_ok():
    # a receiver wandering 5 m over 120 s and no velocity: the filter cannot tell the wander
    # from motion, and it was 12 deg off (benchmarks/gnss_errors.py --fixes-only, median of
    # 16 runs) with a σ that held the truth 21 % of the time, `ok` throughout. The fixes'
    # matched noise now says they wander, and the estimate is `unobservable`. The exact
    # model (no map uncertainty), so that the status rests on the fixes alone: with the
    # preset's default uncertainty the σ is wide already on 5 of these 6 runs, and the
    # sixth was 52 deg off and `ok` throughout
    exact = ww.load_vessel("thesis-30ft").exactly_known()
    oks = []
    for seed in SEEDS:
        sc = load_scenario("thesis-away").with_changes(seed=seed)
        sc = sc.with_changes(sensors=sc.sensors.model_dump() | {
            "gnss_position": {"noise_std_m": 5.0, "time_constant_s": 120.0}})
        t, _, res = _run(sc, "kalman", exact)
        assert np.isfinite(res["weather_from_deg"].to_numpy()[t > 10.0]).all()
        oks.append(float(np.mean(res["status"].to_numpy()[t > 100.0] == "ok")))
    assert np.median(oks) < 0.1, oks


def test_a_log_without_any_velocity_says_where_the_motion_comes_from():
    frame = _fixes_only(ww.simulate(load_scenario("thesis-facing").with_changes(seed=1)).frame)
    with pytest.warns(LogWarning) as got:
        ww.estimate(frame, "thesis-30ft", methods=["kalman"])
    said = [str(w.message) for w in got]
    assert any(m.startswith("log: no velocity over ground in any row") for m in said), said
    # a velocity missing in some rows only is just empty cells
    some = ww.simulate(load_scenario("thesis-facing").with_changes(seed=1)).frame
    some.loc[:100, ["u_mps", "v_mps"]] = np.nan
    with pytest.warns(LogWarning) as got:
        ww.estimate(some, "thesis-30ft", methods=["kalman"])
    assert not any("no velocity over ground" in str(w.message) for w in got)


def test_a_receiver_within_its_noise_keeps_its_fixes_ok():
    # the simulator's default receiver (0.3 m over 30 s) against the filters' 0.5 m: the
    # guard above never fires (measured: `ok` on every late sample of every run)
    for seed in SEEDS[:3]:
        t, _, res = _run(load_scenario("thesis-facing").with_changes(seed=seed), "kalman")
        assert np.mean(res["status"].to_numpy()[t > 100.0] == "ok") > 0.9
