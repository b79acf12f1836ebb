"""Are the calibration's standard errors right? Their z-scores over perturbation draws.

    python benchmarks/calibration_z.py [--draws 4] [--first 10]

Simulates the bench's 200 s sweep (`bench.sweep_scenario`) for each vessel but
the otter in each kind of weather, calibrates each draw of the perturbed model (draws
``first`` .. ``first + draws - 1`` of the bench's rule) from it, and prints per parameter
(and per vessel and parameter) the median of |fitted - true| / SE, which is 0.67 for a
standard error that is the error's true σ, beside the median SE as a share of the prior σ.
The perturbed models are wrong in each drive's gain and reverse factor (levels ahead and
astern) and right in the idle thrusts and angle offsets: for those the z-scores say only how
far the fit strays from a prior that happens to be the truth.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_scenario, load_vessel
from windward.identify import calibrate
from windward.identify.calibrate import calibration_parameters
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

VESSELS = ("cruiser-50ft", "supply", "thesis-30ft")


def main(draws: int, first: int) -> None:
    nominal = {v: load_vessel(v) for v in bench.NOMINAL}
    jobs = [(v, k) for v in VESSELS for k in bench.WEATHER_KINDS]
    logs = simulate_many([load_scenario(bench.sweep_scenario(v, k, 0)) for v, k in jobs])
    rows = []
    for draw in range(first, first + draws):
        rng = np.random.default_rng([draw, 99])  # the bench's rule, draw by draw
        pert = {v: perturbed_vessel(nominal[v], rng) for v in bench.NOMINAL}
        for (v, k), log in zip(jobs, logs, strict=True):
            res = calibrate(log.without_truth(), pert[v])
            params, _, _ = calibration_parameters(nominal[v])
            for p, (_, r) in zip(params, res.parameters.iterrows(), strict=True):
                rows.append({"vessel": v, "weather": k, "parameter": r["name"].split(".")[-1],
                             "z": (r["value"] - p.value(nominal[v])) / r["std_error"],
                             "se_share": r["std_error"] / r["prior_std"]})
    df = pd.DataFrame(rows)
    agg = {"median |z|": ("z", lambda z: float(np.median(np.abs(z)))),
           "SE / prior σ": ("se_share", "median")}
    print(f"{draws} draws x {len(jobs)} sweeps")
    print(df.groupby("parameter").agg(**agg).round(2).to_string())
    print(df.groupby(["vessel", "parameter"]).agg(**agg).round(2).to_string())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--first", type=int, default=10)
    a = ap.parse_args()
    main(a.draws, a.first)
