"""Chooses the Kalman filters' fast change detector (`CHANGE_DETECT_TIME_S` and
`CHANGE_DETECT_Z` in the core, `crates/windward-core/src/estimators/kalman.rs`).

The detector widens the weather states' walk (the innovation-based adaptation) when the mean
of the normalised velocity innovations over a second or two departs from their minute's mean
by more than `z` of the spread that departure has had (`ekf::walk_gain`). The 10 s mean's
bound for white innovations stays beside it. A lower bound or a shorter time sees a change of
the weather sooner; it also fires on gusts, on waves and on the boat's own turns, and every
firing widens sigma for a while, and two within two minutes say `model-doubt`.

Scored on `kalman` with each vessel's exact model (and the perturbed model for the doubt it
raises) over the benchmark's matrix, on seeds the benchmark does not use (base seed 1000; the
bench uses 0):
- re-convergence after the 90° turn of the weather (median time until the error stays within
  10° of the sharp truth, `true_weather_from_10s_deg`, which turns within 10 s where the 60 s
  truth takes a minute; and of the 60 s truth);
- the same on the slowest vessel, whose innovations build up the slowest (the supply's);
- the steady cells' episodes of the adaptation per hour, as the exact model's σ shows them;
- the steady cells' median error and ±1σ coverage (medians over cells);
- the 90° turns of the boat: the share settled within 10° of the sharp truth by 30 s;
- the share of exact-model cells that say `model-doubt` at any time after 60 s, and of the
  perturbed cells within 10° of the truth that do (doubt there is a false alarm too).

The choice: the fastest re-convergence to the sharp truth on the slowest vessel (the median
over its cells; then over all cells) among the grid points whose steady
median error is within 0.05° of the detector off, whose coverage is within 1 point of it, and
whose exact-model cells and perturbed cells within 10° raise doubt no more often than with it
off; ties go to the larger bound (the later firing).

    python scripts/tune_change_detector.py > docs/tune_change_detector.txt
"""

from __future__ import annotations

import itertools
import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd

from windward import _core, bench
from windward.config import load_vessel
from windward.estimate import core_columns
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

BASE_SEED = 1000
SETTLE_S = 60.0
#: (time s, bound z); z 0 = the fast detector off (the 10 s mean's bound alone)
GRID = [(2.0, 0.0)] + list(itertools.product((1.0, 2.0, 4.0), (3.0, 4.0, 5.0, 6.0, 8.0)))


def run(cols: dict, vjson: str, time_s: float, z: float) -> dict:
    cfg = {"name": "kalman", "kalman": {"change_detect_time_s": time_s, "change_detect_z": z}}
    return _core.Estimator(json.dumps(cfg), vjson).run(cols)


def settle_s(t: np.ndarray, err: np.ndarray, after_s: float) -> float:
    err = np.where(np.isfinite(err), err, np.inf)
    bad = np.flatnonzero((t >= after_s) & (err > 10.0))
    if len(bad) == 0:
        return 0.0
    return math.inf if bad[-1] == len(err) - 1 else float(t[bad[-1] + 1] - after_s)


def firings_per_h(t: np.ndarray, sigma_rad: np.ndarray, rows: np.ndarray) -> float:
    """Episodes of the adaptation per hour, as the exact model's sigma shows them (it is then
    the filter's own, and the adaptation widens it): rises of sigma by half within a second,
    at least 10 s apart."""
    ts, sg = t[rows], sigma_rad[rows]
    if len(ts) < 2:
        return math.nan
    lag = np.searchsorted(ts, ts - 1.0)
    rise = np.flatnonzero(sg > 1.5 * sg[lag])
    n, last = 0, -math.inf
    for i in rise:
        if ts[i] - last >= 10.0:
            n += 1
        last = ts[i]
    return n * 3600.0 / (ts[-1] - ts[0])


def cell_rows() -> pd.DataFrame:
    cells = bench.matrix(False, seeds=1)
    logs = simulate_many([bench.scenario_of(c, BASE_SEED) for c in cells])

    def score(i: int) -> list[dict]:
        c, log = cells[i], logs[i]
        truth_vessel = load_vessel(c.vessel)
        rng = np.random.default_rng([BASE_SEED, c.seed, int(c.relative_deg), 3])
        f = log.frame
        t = f["time_s"].to_numpy() - f["time_s"].iloc[0]
        truth, sharp = f["true_weather_from_deg"].to_numpy(), f["true_weather_from_10s_deg"]
        rows = []
        for kind, model in (("exact", truth_vessel.exactly_known()),
                            ("perturbed", perturbed_vessel(truth_vessel, rng))):
            cols, vjson = core_columns(log.without_truth(), model), model.to_core_json()
            for time_s, z in GRID:
                r = run(cols, vjson, time_s, z)
                est = np.degrees(r["weather_from_rad"])
                err = np.abs(bench.circular_error_deg(est, truth))
                late = t > SETTLE_S
                row = {"vessel": c.vessel, "kind": kind, "time_s": time_s, "z": z,
                       "case": "change" if c.change else ("turn" if c.turn_deg else "steady"),
                       "turn_deg": c.turn_deg,
                       "median_error_deg": float(np.nanmedian(err[late])),
                       "coverage": float(np.mean(err[late] <= np.degrees(r["sigma_rad"][late]))),
                       "doubted": bool(np.any(r["status"][late] == 3)),
                       "firings_per_h": firings_per_h(t, r["sigma_rad"], late)}
                e_sharp = np.abs(bench.circular_error_deg(est, sharp.to_numpy()))
                if c.change:
                    row["reconverge_10_s"] = settle_s(t, err, 0.5 * c.duration_s)
                    row["reconverge_sharp_10_s"] = settle_s(t, e_sharp, 0.5 * c.duration_s)
                if c.turn_deg:
                    row["turn_settle_10_s"] = settle_s(t, e_sharp, bench.TURN_TIME_S)
                rows.append(row)
        return rows

    with ThreadPoolExecutor() as pool:
        parts = list(pool.map(score, range(len(cells))))
    return pd.DataFrame([r for p in parts for r in p])


def main() -> None:
    d = cell_rows()
    ex, pert = d[d.kind == "exact"], d[d.kind == "perturbed"]
    rows = []
    for (time_s, z), g in ex.groupby(["time_s", "z"]):
        p = pert[(pert.time_s == time_s) & (pert.z == z)]
        steady, turns = g[g.case == "steady"], g[(g.case == "turn") & (g.turn_deg == 90.0)]
        rows.append({
            "time_s": time_s, "z": z,
            "reconverge_10_s": float(g[g.case == "change"].reconverge_10_s.median()),
            "reconverge_sharp_10_s": float(g[g.case == "change"].reconverge_sharp_10_s.median()),
            "reconverge_sharp_slowest_vessel_s": float(
                g[g.case == "change"].groupby("vessel").reconverge_sharp_10_s.median().max()),
            "steady_firings_per_h": float(steady.firings_per_h.mean()),
            "steady_median_deg": float(steady.median_error_deg.median()),
            "steady_coverage": float(steady.coverage.median()),
            "turn90_settled_30s": float(np.mean(turns.turn_settle_10_s <= 30.0)),
            "exact_doubted": float(g.doubted.mean()),
            "perturbed_within_10_doubted": float(p[p.median_error_deg < 10].doubted.mean()),
            "perturbed_over_30_doubted": float(p[p.median_error_deg > 30].doubted.mean())})
    t = pd.DataFrame(rows)
    off = t[t.z == 0.0].iloc[0]
    ok = t[(t.z > 0.0)
           & (t.steady_median_deg <= off.steady_median_deg + 0.05)
           & (t.steady_coverage >= off.steady_coverage - 0.01)
           & (t.exact_doubted <= off.exact_doubted)
           & (t.perturbed_within_10_doubted <= off.perturbed_within_10_doubted)]
    print(f"cells per model: {len(ex) // len(GRID)} (base seed {BASE_SEED}); kalman; "
          "z 0 = the fast detector off")
    print()
    print("| " + " | ".join(t.columns) + " |")
    print("|" + "---|" * len(t.columns))
    for r in t.itertuples(index=False):
        print("| " + " | ".join(f"{x:.3f}" for x in r) + " |")
    print()
    if len(ok):
        best = ok.sort_values(["reconverge_sharp_slowest_vessel_s", "reconverge_sharp_10_s", "z"],
                              ascending=[True, True, False]).iloc[0]
        print(f"chosen: time {best.time_s:.0f} s, z {best.z:.0f} (re-convergence to the sharp "
              f"truth on the slowest vessel {best.reconverge_sharp_slowest_vessel_s:.1f} s "
              f"against {off.reconverge_sharp_slowest_vessel_s:.1f} s off, over all "
              f"{best.reconverge_sharp_10_s:.1f} s against {off.reconverge_sharp_10_s:.1f} s; to "
              f"the 60 s truth {best.reconverge_10_s:.1f} s against {off.reconverge_10_s:.1f} s)")
    else:
        print("no grid point meets the bounds: keep the detector off")


if __name__ == "__main__":
    main()
