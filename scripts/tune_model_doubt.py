"""Chooses the Kalman filters' model-doubt threshold (`MODEL_DOUBT_Z` in the core).

The statistic is `Estimate::misfit`: the z-score of the 60 s exponential mean of the
normalised u and v innovations (white innovations give it a standard normal spread; the
filters' innovations are not quite white, so the bound is set on data, not taken from a
table). A cell raises doubt when its misfit passes the threshold anywhere after the first
60 s. The threshold is the smallest of a grid for which at most 1 % of the cells whose model
is exact (steady and turning cells; the cells whose weather turns 90° are reported apart:
there the data do contradict the filter until it has followed) raise it.

Run on seeds the benchmark does not use (base seed 1000; the bench uses 0):

    python scripts/tune_model_doubt.py > docs/tune_model_doubt.txt
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_vessel
from windward.estimate import estimate
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

BASE_SEED = 1000
GRID = (3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 7.0, 8.0)
FALSE_ALARM_BOUND = 0.01
SETTLE_S = 60.0


def cell_rows() -> pd.DataFrame:
    cells = bench.matrix(False, seeds=1)
    logs = simulate_many([bench.scenario_of(c, BASE_SEED) for c in cells])
    rows = []
    for c, log in zip(cells, logs, strict=True):
        truth_vessel = load_vessel(c.vessel)
        rng = np.random.default_rng([BASE_SEED, c.seed, int(c.relative_deg), 3])
        models = (("exact", truth_vessel.exactly_known()),
                  ("perturbed", perturbed_vessel(truth_vessel, rng)))
        truth = log.frame["true_weather_from_10s_deg"].to_numpy()
        for kind, model in models:
            res = estimate(log, model, methods=["kalman"])["kalman"]
            m = res.time_s - res.time_s[0] > SETTLE_S
            err = np.abs(bench.circular_error_deg(res.weather_from_deg[m], truth[m]))
            rows.append({
                "vessel": c.vessel, "weather": c.weather, "kind": kind,
                "case": "change" if c.change else ("turn" if c.turn_deg else "steady"),
                "median_error_deg": float(np.nanmedian(err)),
                "median_error_sigmas": float(np.nanmedian(err / res.sigma_deg[m])),
                "misfit_max": float(np.nanmax(res.extra["misfit"][m])),
            })
    return pd.DataFrame(rows)


def main() -> None:
    d = cell_rows()
    exact = d[(d.kind == "exact") & (d.case != "change")]
    pert = d[d.kind == "perturbed"]
    print(f"cells: {len(d) // 2} per model (base seed {BASE_SEED}); a cell raises doubt when its "
          f"misfit passes the threshold after {SETTLE_S:.0f} s")
    print()
    print("| threshold | exact, steady+turn | exact, weather turns | perturbed, all | "
          "perturbed, error > 30° | perturbed, error > 3σ | perturbed, error < 10° |")
    print("|---|---|---|---|---|---|---|")
    chosen = None
    for z in GRID:
        def share(frame: pd.DataFrame, z: float = z) -> float:
            return float(np.mean(frame.misfit_max > z)) if len(frame) else float("nan")
        fa = share(exact)
        if chosen is None and fa <= FALSE_ALARM_BOUND:
            chosen = z
        print(f"| {z:.1f} | {fa:.3f} | {share(d[(d.kind == 'exact') & (d.case == 'change')]):.3f}"
              f" | {share(pert):.3f} | {share(pert[pert.median_error_deg > 30]):.3f}"
              f" | {share(pert[pert.median_error_sigmas > 3]):.3f}"
              f" | {share(pert[pert.median_error_deg < 10]):.3f} |")
    print()
    print(f"perturbed cells: {len(pert)}, of them {int((pert.median_error_deg > 30).sum())} with a "
          f"median error beyond 30° and {int((pert.median_error_sigmas > 3).sum())} beyond 3σ")
    print(f"chosen threshold (smallest with exact-model false alarms <= "
          f"{FALSE_ALARM_BOUND:.0%}): {chosen}")


if __name__ == "__main__":
    main()
