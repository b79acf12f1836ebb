"""Turns of the boat (issue 11): the environment-model Kalman filter's weather holds still
in NED while its force turns with the hull, so a turn does not throw the estimate off.

A statistical bound over many cells (vessels, oblique weather, seeds 0-2 of base seed 5: not
the benchmark's base seed 0 nor the tuning script's 1000+), scored against the sharp truth.
"""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.bench import TURN_TIME_S, Cell, cell_metrics, scenario_of
from windward.config import load_scenario
from windward.sim import simulate_many

CELLS = [Cell(v, "aligned", rel, seed, turn_deg=90.0)
         for v in ("thesis-30ft", "cruiser-50ft", "supply")
         for rel in (45.0, 135.0, 225.0, 315.0) for seed in (0, 1)]


@pytest.fixture(scope="module")
def scored():
    logs = simulate_many([load_scenario(scenario_of(c, 5)) for c in CELLS])
    out: dict[str, list[dict]] = {"kalman": [], "kalman-ned": []}
    for c, log in zip(CELLS, logs, strict=True):
        vessel = ww.load_vessel(c.vessel).exactly_known()
        res = ww.estimate(log.without_truth(), vessel, methods=list(out))
        for m, r in res.items():
            r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
            out[m].append(cell_metrics(r, None, TURN_TIME_S,
                                       log["true_weather_from_10s_deg"].to_numpy()))
    return out


def test_after_a_90_deg_turn_of_the_boat_kalman_is_within_10_deg_in_30_s(scored):
    settle = np.array([m["turn_settle_10_s"] for m in scored["kalman"]])
    p95 = np.array([m["turn_p95_error_deg"] for m in scored["kalman"]])
    assert np.mean(settle <= 30.0) >= 0.9, settle
    assert np.median(settle) <= 10.0, settle
    assert np.median(p95) <= 10.0 and np.mean(p95 <= 15.0) >= 0.9, p95


def test_the_ned_bias_filter_does_not_hold_through_the_same_turns(scored):
    # the case the environment model exists for: a force constant in NED is wrong after a
    # turn. Its adaptation (the bias may walk its prior's width while the innovations say
    # the weather changed) catches up within half a minute or so (it took over a minute
    # before), but only after being well off, where the environment model follows the turn
    # (the fast change detector, stop 29, took its median p95 here from over 20 deg to 15)
    def metric(method: str, key: str) -> np.ndarray:
        return np.array([m[key] for m in scored[method]])
    settle = metric("kalman-ned", "turn_settle_10_s")
    p95 = metric("kalman-ned", "turn_p95_error_deg")
    assert np.median(p95) > 10.0, p95
    assert np.median(p95) > 2.0 * np.median(metric("kalman", "turn_p95_error_deg")), p95
    assert np.median(settle) > np.median(metric("kalman", "turn_settle_10_s")) + 10.0, settle


def test_the_median_over_the_run_stays_within_5_deg(scored):
    for m in ("kalman", "kalman-ned"):
        med = np.median([x["median_error_deg"] for x in scored[m]])
        assert med <= 5.0, (m, med)


def test_the_wind_sensor_needs_its_columns_and_is_read_only_by_kalman(tmp_path):
    from windward.errors import LogError
    from windward.sim import with_anemometer

    log = ww.simulate("thesis-quarter-turn")
    with pytest.raises(LogError, match="ref_wind_speed_mps"):
        ww.estimate(log.without_truth(), "thesis-30ft", methods=["kalman"], wind_sensor=True)
    boat = with_anemometer(log, seed=1).without_truth()
    on = ww.estimate(boat, "thesis-30ft", methods=["kalman", "baseline"], wind_sensor=True)
    off = ww.estimate(boat, "thesis-30ft", methods=["kalman", "baseline"])
    assert np.array_equal(on["baseline"].weather_from_deg, off["baseline"].weather_from_deg,
                          equal_nan=True)
    assert not np.allclose(on["kalman"].weather_from_deg[100:],
                           off["kalman"].weather_from_deg[100:])
    # the wind measured, the estimate is no worse than without over the run
    truth = log["true_weather_from_deg"].to_numpy()
    for r in (on["kalman"], off["kalman"]):
        r.truth_from_deg = truth
    assert on["kalman"].metrics()["median_error_deg"] <= 3.0
    # the command line: one line and a non-zero exit without the columns
    import subprocess
    import sys

    path = tmp_path / "log.parquet"
    log.without_truth().write(path)
    r = subprocess.run([sys.executable, "-m", "windward.cli", "estimate", str(path),
                        "--vessel", "thesis-30ft", "--method", "kalman", "--wind-sensor"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "ref_wind_speed_mps" in r.stderr + r.stdout
    assert "Traceback" not in r.stderr
    path2 = tmp_path / "wind.parquet"
    boat.write(path2)
    r = subprocess.run([sys.executable, "-m", "windward.cli", "estimate", str(path2),
                        "--vessel", "thesis-30ft", "--method", "kalman", "--wind-sensor"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_a_hull_that_feels_the_waves_more_abeam_is_followed_through_its_turn():
    # the supply given a hull with 3 times the wave drift abeam (the presets have 1), in
    # waves that dominate a light current, turning by 90 deg with the waves 45-315 deg off
    # the bow: the waves' force turns and grows with the hull. Told the hull's ratio, the
    # filter's wave drift state pushes as the simulator's does; told 1 it is a plain NED
    # force and the current's state has to stand in (benchmarks/wave_drift_turns.py)
    truth = ww.load_vessel("supply").model_copy(update={"wave_drift_abeam_ratio": 3.0})
    vd = truth.model_dump(mode="json")
    scns = []
    for off in (45.0, 135.0, 225.0, 315.0):
        for seed in (100, 101):
            h = 200.0 - off
            scns.append(load_scenario({
                "name": "waves-turn", "vessel": vd, "duration_s": 300.0,
                "seed": seed + int(off), "initial": {"heading_deg": h}, "controller": {},
                "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
                              {"time_s": TURN_TIME_S, "heading_deg": h + 90.0}],
                "current": {"speed_mps": 0.1, "to_deg": 20.0},
                "waves": {"mean_force_n": 5e4, "from_deg": 200.0, "oscillation_std_n": 2e4}}))
    logs = simulate_many(scns)
    settled = {}
    for told in (3.0, 1.0):
        model = truth.model_copy(update={"wave_drift_abeam_ratio": told}).exactly_known()
        settle = []
        for log in logs:
            r = ww.estimate(log.without_truth(), model, methods=["kalman"])["kalman"]
            r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
            settle.append(cell_metrics(r, None, TURN_TIME_S,
                                       log["true_weather_from_10s_deg"].to_numpy())
                          ["turn_settle_10_s"])
        settled[told] = np.mean(np.array(settle) <= 30.0)
    assert settled[3.0] >= 7 / 8 and settled[3.0] > settled[1.0], settled
