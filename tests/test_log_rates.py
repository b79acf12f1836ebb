"""Logs slower than the simulator's 10 Hz, as real loggers write them (benchmarks/log_rates.py)."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.config import load_scenario
from windward.estimate import circular_error_deg

SEEDS = range(10, 16)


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
    # seed was 7-26 deg off and never `ok`. Measured after the fix: kalman 1.6-5.3 deg, `ok`
    # on 43-100 % of the samples; kalman-ned 1.3-8.5 deg
    medians, oks = [], []
    for scenario in ("thesis-away", "thesis-facing"):
        for seed in SEEDS:
            sc = load_scenario(scenario).model_copy(update={"seed": seed})
            frame = ww.simulate(sc).frame.iloc[::10].reset_index(drop=True)
            m, ok = _late_error_and_ok(frame, method)
            medians.append(m)
            oks.append(ok)
    assert np.median(medians) < 4.0, medians
    assert np.mean(np.array(medians) < 10.0) >= 0.9, medians
    if method == "kalman":
        assert np.median(oks) > 0.5, oks
