"""The Kalman filter's online thrust scales (issue 10, part 3: "also offer it online"): a
thrust scale per drive among the filter's states, learnt from the boat's own heading changes
in ordinary station keeping, reported with its sigma. Statements over several seeds, none of
them the benchmark's (benchmarks/bench_thrust_scales.py measures the rest)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from test_calibrate import BOAT, sweep

import windward as ww
from windward import _core
from windward.angles import signed_deg
from windward.estimate import core_columns

SEEDS = (31, 32, 33, 34, 35, 36)
GAINS = (1.15, 0.9)  # the model's gains against the boat's: the port drive's too high
TRUE_SCALES = np.array([1.0 / g - 1.0 for g in GAINS])  # what the filter should learn


def planted() -> ww.Vessel:
    d = BOAT.model_dump(mode="python")
    for t, g in zip(d["thrusters"], GAINS, strict=True):
        t["map"]["gain_n"] *= g
    d["name"] = "planted-gains"
    return ww.load_vessel(d)


def scales_of(r) -> tuple[np.ndarray, np.ndarray]:
    last = r.final()
    return (np.array([last[f"{t.id}_thrust_scale"] for t in BOAT.thrusters]),
            np.array([last[f"{t.id}_thrust_scale_sigma"] for t in BOAT.thrusters]))


def late_error(r, truth: np.ndarray) -> float:
    err = np.abs(signed_deg(r.weather_from_deg - truth))
    return float(np.median(err[len(err) // 2:]))


@pytest.fixture(scope="module")
def runs():
    out = []
    for seed in SEEDS:
        log = sweep(seed)
        boat, truth = log.without_truth(), log["true_weather_from_deg"].to_numpy()
        res = {}
        for name, v in (("planted", planted()), ("exact", BOAT.exactly_known())):
            for on in (False, True):
                res[name, on] = ww.estimate(boat, v, methods=["kalman"],
                                            thrust_scales=on)["kalman"]
        out.append((truth, res))
    return out


def test_planted_gain_errors_are_learnt_within_their_sigmas_on_most_seeds(runs):
    inside, signs = 0, 0
    for _, res in runs:
        s, sd = scales_of(res["planted", True])
        z = (s - TRUE_SCALES) / sd
        inside += int(np.sum(np.abs(z) < 3.0))
        signs += int(np.sum(np.sign(s) == np.sign(TRUE_SCALES)))
        assert np.all(sd < 0.5 * 0.15), sd  # the sweep narrows the 15 % prior
    pairs = 2 * len(runs)
    assert inside >= pairs - 1, inside
    assert signs >= pairs - 1, signs


def test_with_the_scales_learnt_a_wrong_map_points_far_better(runs):
    before = np.array([late_error(res["planted", False], t) for t, res in runs])
    after = np.array([late_error(res["planted", True], t) for t, res in runs])
    assert np.mean(after < before) >= 5 / 6, (before, after)
    # medians over the six seeds: 30.3 deg without the scales, 19.3 deg with them (0.64 x;
    # the filter without them is the better since its fast change detector: 33.4 before)
    assert np.median(after) < 0.7 * np.median(before), (before, after)


def test_on_the_exact_model_the_scales_stay_near_zero_and_cost_little(runs):
    near = 0
    for _, res in runs:
        s, sd = scales_of(res["exact", True])
        near += int(np.sum(np.abs(s) < 3.0 * sd))
    assert near >= 2 * len(runs) - 1
    before = np.median([late_error(res["exact", False], t) for t, res in runs])
    after = np.median([late_error(res["exact", True], t) for t, res in runs])
    assert after < 1.5 * before + 2.0, (before, after)


def test_without_scales_nothing_is_reported_and_streaming_equals_batch():
    log = sweep(SEEDS[0]).without_truth()
    r = ww.estimate(log, planted(), methods=["kalman"])["kalman"]
    assert not any("thrust_scale" in k for k in r.extra)
    v = planted()
    cfg = json.dumps({"name": "kalman", "kalman": {"environment": {"thrust_scales": True}}})
    cols = core_columns(log, v)
    batch = _core.Estimator(cfg, v.to_core_json()).run(cols)
    stream = _core.Estimator(cfg, v.to_core_json())
    n = len(cols["time_s"])
    last = None
    for k in range(n):
        sample = {key: float(cols[key][k]) for key in
                  ("time_s", "north_m", "east_m", "heading_rad", "u_mps", "v_mps", "r_radps")}
        for key in ("throttle", "gear", "shaft_rpm", "angle_rad"):
            sample[key] = [float(a[k]) for a in cols[key]]
        last = stream.update(sample)
    assert np.allclose(last["thrust_scale"], batch["thrust_scale"][-1], atol=1e-12, rtol=0)
    assert np.allclose(last["thrust_scale_sigma"], batch["thrust_scale_sigma"][-1],
                       atol=1e-12, rtol=0)


def test_a_negative_walk_is_refused_naming_the_field():
    cfg = {"name": "kalman",
           "kalman": {"environment": {"thrust_scales": True, "thrust_scale_walk": -0.1}}}
    with pytest.raises(ValueError, match="thrust_scale_walk.*-0.1.*>= 0"):
        _core.Estimator(json.dumps(cfg), BOAT.to_core_json())


def test_the_command_line_reports_the_scales(tmp_path):
    log = tmp_path / "sweep.parquet"
    sweep(SEEDS[1]).without_truth().write(log)
    vessel = tmp_path / "planted.toml"
    import tomli_w

    vessel.write_text(tomli_w.dumps(planted().model_dump(mode="json", exclude_none=True)))
    out = tmp_path / "est.csv"
    p = subprocess.run([sys.executable, "-m", "windward.cli", "estimate", str(log), "--vessel",
                        str(vessel), "--method", "kalman", "--thrust-scales", "-o", str(out)],
                       capture_output=True, text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert "thrust scales" in p.stdout and "port" in p.stdout
    table = pd.read_csv(out)
    for t in BOAT.thrusters:
        assert np.isfinite(table[f"{t.id}_thrust_scale"].iloc[-1])
        assert table[f"{t.id}_thrust_scale_sigma"].iloc[-1] < 0.15
