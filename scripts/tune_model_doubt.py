"""Chooses the Kalman filters' model-doubt threshold (`MODEL_DOUBT_Z` in the core) on
`kalman`, and prints `kalman-ned`'s table beside it (they share the noise rule, the
adaptation and the statistic; the NED bias is a wrong model of the weather whenever the boat
turns, and its misfit says so in the turning cells).

The statistic is `Estimate::misfit`: the z-score of the 60 s exponential mean of the
normalised u and v innovations (white innovations give it a standard normal spread; the
filters' innovations are not quite white, so the bound is set on data, not taken from a
table). A cell raises doubt when its misfit passes the threshold anywhere after the first
60 s. The threshold is the smallest of a grid for which at most 1 % of `kalman`'s cells
whose model is exact (steady and turning cells; the cells whose weather turns 90° are
reported apart: there the data contradict the filter until it has followed the change) raise
it.

Run on seeds the benchmark does not use (base seed 1000; the bench uses 0):

    python scripts/tune_model_doubt.py > docs/tune_model_doubt.txt
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_vessel
from windward.estimate import estimate
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

BASE_SEED = 1000
GRID = (3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 7.0, 8.0)
METHODS = ("kalman", "kalman-ned")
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
        for (kind, model), method in itertools.product(models, METHODS):
            res = estimate(log, model, methods=[method])[method]
            m = res.time_s - res.time_s[0] > SETTLE_S
            err = np.abs(bench.circular_error_deg(res.weather_from_deg[m], truth[m]))
            rows.append({
                "method": method, "vessel": c.vessel, "weather": c.weather, "kind": kind,
                "case": "change" if c.change else ("turn" if c.turn_deg else "steady"),
                "median_error_deg": float(np.nanmedian(err)),
                "median_error_sigmas": float(np.nanmedian(err / res.sigma_deg[m])),
                "misfit_max": float(np.nanmax(res.extra["misfit"][m])),
                # the status itself: the core's threshold, or recurring adaptation
                "doubted": bool(np.any(res.status[m] == "model-doubt")),
            })
    return pd.DataFrame(rows)


def table(d: pd.DataFrame) -> list[float]:
    """Prints one filter's table; returns the thresholds meeting the false-alarm bound."""
    exact = d[(d.kind == "exact") & (d.case != "change")]
    pert = d[d.kind == "perturbed"]
    print("| threshold | exact, steady+turn | exact, weather turns | perturbed, all | "
          "perturbed, error > 30° | perturbed, error > 3σ | perturbed, error < 10° |")
    print("|---|---|---|---|---|---|---|")
    meets = []
    for z in GRID:
        def share(frame: pd.DataFrame, z: float = z) -> float:
            return float(np.mean(frame.misfit_max > z)) if len(frame) else float("nan")
        fa = share(exact)
        if fa <= FALSE_ALARM_BOUND:
            meets.append(z)
        print(f"| {z:.1f} | {fa:.3f} | {share(d[(d.kind == 'exact') & (d.case == 'change')]):.3f}"
              f" | {share(pert):.3f} | {share(pert[pert.median_error_deg > 30]):.3f}"
              f" | {share(pert[pert.median_error_sigmas > 3]):.3f}"
              f" | {share(pert[pert.median_error_deg < 10]):.3f} |")
    print()
    print(f"perturbed cells: {len(pert)}, of them {int((pert.median_error_deg > 30).sum())} with a "
          f"median error beyond 30° and {int((pert.median_error_sigmas > 3).sum())} beyond 3σ")
    print()

    def said(frame: pd.DataFrame) -> str:
        return f"{frame.doubted.mean():.3f}" if len(frame) else "nan"
    turns = d[(d.kind == "exact") & (d.case == "change")]
    print("The status itself (the core's `MODEL_DOUBT_Z`, or episodes of the adaptation that "
          f"recur within two minutes): exact, steady+turn {said(exact)}; exact, weather turns "
          f"{said(turns)}; "
          f"perturbed, all {said(pert)}; error > 30° {said(pert[pert.median_error_deg > 30])}; "
          f"error < 10° {said(pert[pert.median_error_deg < 10])}")
    print()
    return meets


def main() -> None:
    d = cell_rows()
    print(f"cells: {len(d) // (2 * len(METHODS))} per model (base seed {BASE_SEED}); a cell "
          f"raises doubt when its misfit passes the threshold after {SETTLE_S:.0f} s")
    print()
    meets = {}
    for method in METHODS:
        print(f"`{method}`:")
        print()
        meets[method] = table(d[d.method == method])
    print(f"chosen threshold (smallest with `kalman`'s exact-model false alarms <= "
          f"{FALSE_ALARM_BOUND:.0%}): {min(meets['kalman'], default=None)}")


if __name__ == "__main__":
    main()
