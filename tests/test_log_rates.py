"""Logs slower than the simulator's 10 Hz, as real loggers write them (benchmarks/log_rates.py)."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.config import load_scenario
from windward.estimate import circular_error_deg

SEEDS = range(10, 16)


def _runs(method, log_of):
    """Median late error and `ok` share of each thesis-boat hold, its log made by `log_of`."""
    medians, oks = [], []
    for scenario in ("thesis-away", "thesis-facing"):
        for seed in SEEDS:
            sc = load_scenario(scenario).with_changes(seed=seed)
            m, ok = _late_error_and_ok(log_of(ww.simulate(sc).frame), method)
            medians.append(m)
            oks.append(ok)
    return medians, oks


def _late_error_and_ok(frame, method):
    res = ww.estimate(frame, "thesis-30ft", methods=[method])[method].to_pandas()
    late = frame["time_s"].to_numpy() > 100.0
    err = np.abs(circular_error_deg(res["weather_from_deg"].to_numpy(),
                                    frame["true_weather_from_deg"].to_numpy()))
    return float(np.median(err[late])), float(np.mean(res["status"].to_numpy()[late] == "ok"))


@pytest.mark.parametrize("method", ["kalman", "kalman-ned"])
def test_kalman_filters_keep_their_accuracy_on_a_log_written_once_a_second(method):
    # the thesis boat holding station facing and away from the weather, every tenth row of
    # the simulated log kept (a logger at 1 Hz). The filters' bound on their innovations'
    # 10 s mean follows the rate the innovations come at: set for 10 Hz, it was passed most
    # of the time at 1 Hz, the weather walked its prior's width all the while, and every
    # seed was 7-26 deg off and never `ok`. Measured with that fix: kalman 1.6-5.3 deg, `ok`
    # on 43-100 % of the samples; kalman-ned 1.3-8.5 deg; and with the rows' hold of the helm
    # taken into the velocity's noise (`Drive::held_force_var`): kalman 1.5-3.8 deg, `ok` on
    # 68-100 %; kalman-ned 1.4-5.5 deg
    medians, oks = _runs(method, lambda frame: frame.iloc[::10].reset_index(drop=True))
    assert np.median(medians) < 4.0, medians
    assert np.mean(np.array(medians) < 10.0) >= 0.9, medians
    if method == "kalman":
        assert np.median(oks) > 0.5, oks


def _helm_held_for_a_second(frame):
    """The helm signals as a reader's 10 Hz grid holds a helm logged once a second."""
    out = frame.copy()
    ends = ("_throttle_pct", "_gear", "_shaft_rpm", "_steering_deg", "_azimuth_deg")
    keep = np.arange(len(out)) % 10 == 0
    for c in out.columns:
        if c.endswith(ends) and not c.startswith("true_"):
            out[c] = out[c].where(keep).ffill()
    return out


@pytest.mark.parametrize("method", ["kalman", "kalman-ned"])
def test_a_helm_held_by_the_log_is_not_taken_for_a_wrong_model(method):
    # the thesis boat's holds with the helm logged once a second on the 10 Hz grid (the
    # DP pulses its gears ten times as often): the thrust between the helm's samples is
    # unknown, and the filters widen their velocity measurements by what a hold hides, from
    # how the held command changes (`Drive::held_force_var`). Without it the velocity
    # innovations misfit at every helm sample and the filters said `model-doubt` on 82-100 %
    # of the samples (kalman-ned 63-100 %; kalman 1.3-7.3 deg off); with it kalman is
    # 1.1-4.7 deg off and `ok` on 76-100 %, kalman-ned `ok` on 75-100 %
    medians, oks = _runs(method, _helm_held_for_a_second)
    assert np.median(oks) > 0.7, oks
    assert np.median(medians) < (3.0 if method == "kalman" else 4.0), medians
