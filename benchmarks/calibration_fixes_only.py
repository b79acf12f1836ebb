"""`windward calibrate` from a sweep logged without a velocity (fixes alone: no SOG and COG,
no speed log), against the same sweep with it.

    python benchmarks/calibration_fixes_only.py [--base-seed 0] [--vessels ...] [--weathers ...]

For each vessel and weather of the calibration row: the bench's sweep (`bench.sweep_scenario`,
±45° in 200 s), its velocity kept or blanked, and `windward calibrate` from the bench's
perturbed model (`perturb.UNMEASURED`) on each; without a velocity the calibration takes
the fixes' slope (`readers.geo.velocity_from_fixes`). Then `kalman` on that weather's cells
(12 headings x 2 seeds, `bench.scenario_of`, with their velocity) with each calibrated
model. Prints per vessel and weather the median and the 90th percentile of the cell medians
and the mean share of samples within ±1σ, and the same over all cells. A diagnostic:
nothing is tuned on it; its numbers are in docs/identification.md (*A sweep logged without
a velocity*).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from windward import bench
from windward.config import load_vessel
from windward.identify import calibrate
from windward.log import Log
from windward.perturb import perturbed_vessel


def cell_scores(model, logs) -> np.ndarray:
    """Per cell: the median error, deg, and the share of samples within ±1σ."""
    return np.array([(m["median_error_deg"], m["coverage_1sigma"])
                     for m in bench.kalman_cell_metrics(model, logs)])


def without_velocity(log: Log) -> Log:
    frame = log.without_truth().frame.copy()
    frame[["u_mps", "v_mps"]] = np.nan
    return Log(frame, log.metadata)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base-seed", type=int, default=0)
    ap.add_argument("--vessels", nargs="+", default=["thesis-30ft", "cruiser-50ft", "supply"])
    ap.add_argument("--weathers", nargs="+", default=list(bench.WEATHER_KINDS))
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    rng = np.random.default_rng([a.base_seed, 99])  # the bench's own draw for that seed
    perturbed = {v: perturbed_vessel(load_vessel(v), rng) for v in sorted(bench.NOMINAL)}
    every: dict[str, list[np.ndarray]] = {}
    print(f"{'vessel':13s} {'weather':11s} {'sweep':20s} median    p90  ±1σ share")
    for v in a.vessels:
        for k in a.weathers:
            sweep, logs = bench.calibration_case(v, k, a.base_seed)
            sweeps = {"with its velocity": sweep.without_truth(),
                      "fixes alone": without_velocity(sweep)}
            for name, log in sweeps.items():
                m = cell_scores(calibrate(log, perturbed[v]).vessel, logs)
                every.setdefault(name, []).append(m)
                print(f"{v:13s} {k:11s} {name:20s} {np.median(m[:, 0]):5.2f}  "
                      f"{np.quantile(m[:, 0], 0.9):5.2f}  {np.mean(m[:, 1]):5.2f}", flush=True)
    for name, ms in every.items():
        m = np.concatenate(ms)
        print(f"all {len(m)} cells, {name:20s} median {np.median(m[:, 0]):5.2f}  "
              f"p90 {np.quantile(m[:, 0], 0.9):5.2f}  ±1σ share {np.mean(m[:, 1]):5.2f}")


if __name__ == "__main__":
    main()
