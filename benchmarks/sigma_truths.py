"""What the environment Kalman filter's own sigma is the uncertainty of: its ±1σ coverage,
without the calibrated factor (``sigma_scale`` 1), against three truths of the same run: the
lumped force at each sample (wind, waves and current as they act, gusts and wave oscillation
included), its centred 10 s mean (``true_weather_from_10s_deg``) and its centred 60 s mean
(``true_weather_from_deg``, what the bench scores and the reported sigma is scaled to).

Cells: the three vessels that hold obliquely, in aligned, crossed, gusty-waves and current
weather, 8 headings to the weather, the bench's scenarios with base seed 1000 (not the
bench's), exact model, the samples after 60 s. Prints per truth the coverage and the 68th
percentile of error over sigma (1.0 = honest). A diagnostic: nothing is tuned on it.
Run: ``python benchmarks/sigma_truths.py``; recorded in docs/estimators.md.
"""

from __future__ import annotations

import json

import numpy as np

from windward import _core, bench
from windward.config import load_scenario, load_vessel
from windward.estimate import circular_error_deg, core_columns
from windward.sim import simulate_many

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
WEATHERS = ("aligned", "crossed", "gusty-waves", "current")


def main() -> None:
    cells = [bench.Cell(v, k, 45.0 * i, 0) for v in VESSELS for k in WEATHERS for i in range(8)]
    logs = simulate_many([load_scenario(bench.scenario_of(c, 1000)) for c in cells])
    cfg = json.dumps({"name": "kalman", "kalman": {"environment": {"sigma_scale": 1.0}}})
    inside: dict[str, list[float]] = {"each sample": [], "10 s mean": [], "60 s mean": []}
    ratio: dict[str, list[np.ndarray]] = {k: [] for k in inside}
    for cell, log in zip(cells, logs, strict=True):
        v = load_vessel(cell.vessel).exactly_known()
        r = _core.Estimator(cfg, v.to_core_json()).run(core_columns(log.without_truth(), v))
        f = log.frame
        t = f["time_s"].to_numpy()
        est = np.degrees(r["weather_from_rad"])
        sigma = np.degrees(r["sigma_rad"])
        each = np.degrees(np.arctan2(-f["true_env_east_n"], -f["true_env_north_n"])) % 360.0
        after = t > 60.0
        for name, truth in (("each sample", each.to_numpy()),
                            ("10 s mean", f["true_weather_from_10s_deg"].to_numpy()),
                            ("60 s mean", f["true_weather_from_deg"].to_numpy())):
            err = np.abs(circular_error_deg(est, truth))[after]
            inside[name].append(float(np.mean(err <= sigma[after])))
            ratio[name].append(err / np.maximum(sigma[after], 1e-9))
    print(f"{len(cells)} cells, kalman on the exact model, its own sigma (sigma_scale 1)")
    for name in inside:
        print(f"truth: {name:12s} ±1σ coverage {np.mean(inside[name]):.2f}   68th percentile of "
              f"error / σ {np.quantile(np.concatenate(ratio[name]), 0.68):.2f}")


if __name__ == "__main__":
    main()
