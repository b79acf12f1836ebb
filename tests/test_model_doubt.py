"""The status that says the data contradict the boat's model (issue 10 part 2).

Evidence: the Kalman filter's velocity innovations keep a mean over a minute that white
noise would not give (its z-score, ``misfit``, past the threshold that
scripts/tune_model_doubt.py chose). Methods without innovations take it from the
environment Kalman filter run beside them on the same samples."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from test_model_uncertainty import BOAT, _held_out_boat, _light_weather

import windward as ww
from windward import _core
from windward.estimate import STATUS

SEEDS = (1, 2, 3, 4, 5, 6)


def _turn(seed: int) -> ww.Scenario:
    """The thesis boat turns 90 deg at 120 s with the weather 45 deg off the bow."""
    return ww.load_scenario({
        "name": "oblique-turn", "vessel": "thesis-30ft", "duration_s": 300.0, "seed": seed,
        "initial": {"heading_deg": 0.0}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 0.0},
                      {"time_s": 120.0, "heading_deg": 90.0}],
        "wind": {"speed_mps": 4.0, "from_deg": 45.0, "gust_std_mps": 0.5},
        "current": {"speed_mps": 0.25, "to_deg": 225.0},
    })


def _doubt_share(r) -> float:
    settled = np.asarray(r.status != "converging")
    return float(np.mean(np.asarray(r.status[settled] == "model-doubt")))


@pytest.mark.parametrize("scenario", [_light_weather, _turn], ids=["light-70-off", "turn"])
def test_the_held_out_wrong_model_is_doubted_and_the_right_one_is_not(scenario):
    """Over six seeds: the issue's held-out model (gains 20 % high and 15 % low, reverse
    factors and idle thrusts off, damping 25 % high) says model-doubt on every seed but one
    at most; the right model (as a user has it, with its default uncertainty) on one at most."""
    wrong, right = [], []
    for seed in SEEDS:
        log = ww.simulate(scenario(seed)).without_truth()
        wrong.append(_doubt_share(ww.estimate(log, _held_out_boat(), methods=["kalman"])["kalman"]))
        right.append(_doubt_share(ww.estimate(log, BOAT, methods=["kalman"])["kalman"]))
    assert sum(s > 0.05 for s in wrong) >= len(SEEDS) - 1, wrong
    assert sum(s > 0 for s in right) <= 1, right


def test_methods_without_innovations_take_the_doubt_of_the_filter_beside_them():
    log = ww.simulate(_light_weather(3)).without_truth()
    r = ww.estimate(log, _held_out_boat(), methods=["kalman", "baseline", "passive-observer"])
    k = r["kalman"]
    assert _doubt_share(k) > 0.05
    for name in ("baseline", "passive-observer"):
        o = r[name]
        # the same filter on the same samples: the same misfit, to the bit
        np.testing.assert_array_equal(o.extra["misfit"], k.extra["misfit"])
        both = np.asarray(o.status != "converging") & np.asarray(k.status != "converging")
        np.testing.assert_array_equal(np.asarray(o.status[both] == "model-doubt"),
                                      np.asarray(k.status[both] == "model-doubt"))


def test_the_misfit_of_a_right_model_stays_near_white_noise():
    """The statistic itself: with the simulator's own model its z-score stays within the
    range of a standard normal's maximum over the run (median over six seeds below 3)."""
    peaks = []
    for seed in SEEDS:
        log = ww.simulate(_turn(seed)).without_truth()
        r = ww.estimate(log, BOAT.exactly_known(), methods=["kalman"])["kalman"]
        late = r.time_s - r.time_s[0] > 60.0
        peaks.append(float(np.nanmax(r.extra["misfit"][late])))
    assert np.median(peaks) < 3.0, peaks


def test_status_names_come_from_the_core_and_live_publishes_the_new_one():
    assert STATUS == tuple(_core.STATUS_NAMES)
    assert STATUS[3] == "model-doubt"
    live = importlib.import_module("windward.live")
    assert live.STATUS is STATUS
    assert "model-doubt" in live.OUR_PATHS["environment.windward.status"][1]


@pytest.mark.parametrize("rls", [None, 0.9])
def test_a_method_run_beside_kalman_says_what_it_says_alone(rls):
    """`estimate` lets the methods without innovations take the doubt of the `kalman` run
    beside them instead of each running its own check: the results are the same."""
    log = ww.simulate(_turn(2)).without_truth()
    alone = ww.estimate(log, _held_out_boat(), methods=["baseline", "disturbance-velocity"],
                        rls_lambda_per_s=rls)
    beside = ww.estimate(log, _held_out_boat(),
                         methods=["kalman", "baseline", "disturbance-velocity"],
                         rls_lambda_per_s=rls)
    for name in ("baseline", "disturbance-velocity"):
        a, b = alone[name], beside[name]
        assert _doubt_share(a) > 0.05
        np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status))
        np.testing.assert_array_equal(a.extra["misfit"], b.extra["misfit"])
        np.testing.assert_array_equal(a.weather_from_deg, b.weather_from_deg)


def test_a_change_of_the_weather_is_followed_and_is_not_a_model_error():
    """The bench's 90 deg turn of the weather, the exact model, six seeds: the filter follows
    it in seconds (the weather's walk widened to its prior while the innovations say it
    changed) and does not call it model-doubt (one episode of the adaptation, not recurring
    ones). On these seeds it takes 9-15 s (median 11 s); without the widening it took 6-20 s
    (median 18 s) and said model-doubt on every seed."""
    from windward import bench

    late_doubt, reconverge = [], []
    for seed in SEEDS:
        cell = bench.Cell("thesis-30ft", "aligned", 60.0, seed, change=True)
        log = ww.simulate(bench.scenario_of(cell, 0))
        r = ww.estimate(log.without_truth(), BOAT.exactly_known(), methods=["kalman"])["kalman"]
        r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        change_s = 0.5 * cell.duration_s  # the bench's change comes half-way
        after = r.time_s - r.time_s[0] > change_s
        late_doubt.append(bool(np.any(np.asarray(r.status[after] == "model-doubt"))))
        reconverge.append(bench.cell_metrics(r, change_s)["reconverge_22_5_s"])
    assert sum(late_doubt) <= 1, late_doubt
    assert np.median(reconverge) <= 14.0, reconverge


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("change_detect_time_s", 0.0, "> 0 s"), ("change_detect_time_s", -4.0, "> 0 s"),
    ("change_detect_z", -1.0, ">= 0")])
def test_an_impossible_change_detector_is_refused_naming_the_field(field, value, expected):
    import json

    for name in ("kalman", "kalman-ned"):
        cfg = json.dumps({"name": name, "kalman": {field: value}})
        with pytest.raises(ValueError, match=f"kalman.{field}.*{expected}"):
            _core.Estimator(cfg, BOAT.to_core_json())
