"""How much of the calibration row's error one sweep's noise leaves, with no model error at all.

    python benchmarks/calibration_noise.py [--base-seed 1000] [--vessels ...] [--weathers ...]

For each vessel and weather: the bench's sweep (`bench.sweep_scenario`, ±45° in 200 s) in
that weather, and `windward calibrate` run on it twice: from the bench's perturbed model
(`perturb.UNMEASURED`, as the calibration row) and from the simulator's own model, the
truth, with its default uncertainty. Then `kalman` on that weather's cells (12 headings to
the weather x 2 seeds, `bench.scenario_of`) with the exact model, the calibrated truth and
the calibrated perturbed model. The calibrated truth's error beyond the exact model's is
what the sweep's noise alone costs: a calibration can do no better on average than that.

Prints per vessel and weather the median and the 90th percentile of the cell medians, and
the largest move of a calibrated parameter of the truth in its prior sigmas; then the same
over all cells (the calibration row's statistics). A diagnostic:
nothing is tuned on it; its numbers are in docs/identification.md.
"""

from __future__ import annotations

import argparse

import numpy as np

from windward import bench
from windward.config import load_vessel
from windward.identify import calibrate
from windward.perturb import perturbed_vessel


def cell_medians(model, logs) -> np.ndarray:
    return np.array([m["median_error_deg"] for m in bench.kalman_cell_metrics(model, logs)])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base-seed", type=int, default=1000)
    ap.add_argument("--vessels", nargs="+", default=["thesis-30ft", "cruiser-50ft", "supply"])
    ap.add_argument("--weathers", nargs="+", default=list(bench.WEATHER_KINDS))
    a = ap.parse_args()
    rng = np.random.default_rng([a.base_seed, 99])  # the bench's own draw for that seed
    perturbed = {v: perturbed_vessel(load_vessel(v), rng) for v in sorted(bench.NOMINAL)}
    every: dict[str, list[np.ndarray]] = {}
    print(f"{'vessel':13s} {'weather':11s} {'model':22s} median    p90   (largest move of the "
          "truth's parameters, prior sigmas)")
    for v in a.vessels:
        truth = load_vessel(v)
        for k in a.weathers:
            sweep, logs = bench.calibration_case(v, k, a.base_seed)
            own = calibrate(sweep.without_truth(), truth)
            p = own.parameters
            move = float(np.max(np.abs((p["value"] - p["prior"]) / p["prior_std"])))
            models = {"exact": truth.exactly_known(), "truth, calibrated": own.vessel,
                      "perturbed, calibrated": calibrate(sweep.without_truth(),
                                                         perturbed[v]).vessel}
            for name, model in models.items():
                m = cell_medians(model, logs)
                every.setdefault(name, []).append(m)
                extra = f"   ({move:.2f})" if name == "truth, calibrated" else ""
                print(f"{v:13s} {k:11s} {name:22s} {np.median(m):5.2f}  {np.quantile(m, 0.9):5.2f}"
                      f"{extra}", flush=True)
    for name, ms in every.items():
        m = np.concatenate(ms)
        print(f"all {len(m)} cells, {name:22s} median {np.median(m):5.2f}  "
              f"p90 {np.quantile(m, 0.9):5.2f}")


if __name__ == "__main__":
    main()
