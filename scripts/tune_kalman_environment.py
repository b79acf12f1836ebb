"""Chooses the environment-model Kalman filter's priors and walks (issue 11).

``python scripts/tune_kalman_environment.py [--quick]`` simulates its own cells (seeds
1000+, used by no test and not by the benchmark): every preset vessel holding station in
current, wind and waves from 0, 30, 60, 120 or 180 deg off the bow, the boat turning 90 deg
at 150 s (the 150 s before the turn are the steady part); then runs the filter over a grid
of settings and prints per setting, for the worst vessel, the median over its cells of

* the settle time after the turn (until the error stays within 10 deg; truth: the lumped
  force averaged over a centred 10 s window),
* the p95 error in the 120 s after the turn,
* the steady median error before the turn (against the 60 s truth),
and the ±1σ coverage before the turn over all cells (against the 60 s truth; exact model:
the simulator's vessel, known exactly),

and, over all cells, the share settled within 30 s and the share with p95 <= 15 deg (the
bench's targets, cell by cell); and the setting chosen: the smallest p95 after the turn
(ties: the shortest settle time, then the coverage nearest 68 %) among those whose coverage
lies within 0.50-0.86 (the tests' band) and whose steady median is within 0.3 deg of the
best;
then ``sigma_scale``, the factor on the filter's own sigma that brings the coverage on these
cells to 68 % (the 68th percentile of error over sigma). The defaults in
``EnvironmentSettings`` are that choice.

``--crossed`` adds each cell's twin with the wind 90 deg from the current and no waves (the
bench's crossed weather, where its turn misses are) and a residual prior of 0.005 to the
grid: a check of the choice on the weather it was not chosen in (docs/estimators.md).
"""

from __future__ import annotations

import argparse
import itertools
import json

import numpy as np

from windward import _core
from windward.bench import NOMINAL
from windward.config import load_scenario, load_vessel
from windward.estimate import circular_error_deg, core_columns
from windward.sim import simulate_many

TURN_S = 150.0


def scenario(vessel: str, rel: float, turn: float, seed: int, crossed: bool = False) -> dict:
    cur, wind, wave = NOMINAL[vessel]
    wf = float(np.random.default_rng(seed).uniform(0, 360))
    h = (wf - rel) % 360
    return {"name": f"{vessel}-{rel:.0f}-{turn:.0f}-{seed}", "vessel": vessel,
            "duration_s": 330.0, "seed": seed,
            "initial": {"heading_deg": h}, "controller": {},
            "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
                          {"time_s": TURN_S, "heading_deg": h + turn}],
            "current": {"speed_mps": cur, "to_deg": (wf + 180) % 360,
                        "speed_std_mps": 0.05 * cur, "direction_std_deg": 3.0},
            "wind": {"speed_mps": wind, "from_deg": (wf + (90 if crossed else 20)) % 360,
                     "gust_std_mps": 0.15 * wind, "direction_std_deg": 5.0},
            "waves": {"mean_force_n": 0.0 if crossed else wave, "from_deg": wf,
                      "oscillation_std_n": 0.4 * wave,
                      "slow_std_n_per_sqrt_s": 0.01 * wave, "slow_bound_n": 0.5 * wave}}


def metrics(log, vessel, settings: dict) -> dict:
    v = load_vessel(vessel).exactly_known()
    # the filter's own sigma, unscaled: the factor is what this script measures
    cfg = {"name": "kalman", "kalman": {"environment": {"sigma_scale": 1.0, **settings}}}
    est = _core.Estimator(json.dumps(cfg), v.to_core_json())
    r = est.run(core_columns(log.without_truth(), v))
    t = log["time_s"].to_numpy()
    sharp = log["true_weather_from_10s_deg"].to_numpy()
    est_deg = np.degrees(r["weather_from_rad"])
    err = np.abs(circular_error_deg(est_deg, sharp))
    steady_err = np.abs(circular_error_deg(est_deg, log["true_weather_from_deg"].to_numpy()))
    sig = np.degrees(r["sigma_rad"])
    after = t >= TURN_S
    bad = np.flatnonzero(after & ~(err <= 10.0))
    settle = 0.0 if len(bad) == 0 else (np.inf if bad[-1] == len(t) - 1
                                        else t[bad[-1] + 1] - TURN_S)
    win = after & (t < TURN_S + 120.0)
    steady = (t > 60.0) & (t < TURN_S)
    ratio = (steady_err / np.maximum(sig, 1e-9))[steady]
    return {"settle_s": settle, "p95_after": float(np.nanpercentile(err[win], 95)),
            "ratio": ratio,
            "steady": float(np.nanmedian(steady_err[steady])),
            "coverage": float(np.mean((steady_err <= sig)[steady]))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--crossed", action="store_true")
    a = ap.parse_args()
    vessels = ["thesis-30ft", "supply"] if a.quick else ["thesis-30ft", "cruiser-50ft",
                                                           "supply"]
    cells = [(v, rel, 90.0, 1000 + s, cr) for v in vessels
             for rel in (0.0, 30.0, 60.0, 120.0, 180.0)
             for s in range(1 if a.quick else 2)
             for cr in ((False, True) if a.crossed else (False,))]
    logs = simulate_many([load_scenario(scenario(*c)) for c in cells])
    grid = {"force_isotropic_prior": [False, True],
            "residual_prior_share": [0.005] * a.crossed + [0.01, 0.02, 0.04],
            "residual_walk_share": [0.3, 1.0],
            "current_walk_mps": [0.005, 0.01, 0.03, 0.05],
            "wind_walk_pa": [0.25, 1.0, 3.0]}
    rows = []
    for values in itertools.product(*grid.values()):
        st = dict(zip(grid, values, strict=True))
        ms = [metrics(lg, c[0], st) for lg, c in zip(logs, cells, strict=True)]
        # per vessel the median over its cells, then the worst vessel (the coverage: mean)
        per = {v: [m for m, c in zip(ms, cells, strict=True) if c[0] == v] for v in vessels}
        agg = {k: float(max(np.median([m[k] for m in per[v]]) for v in vessels))
               for k in ("settle_s", "p95_after", "steady")}
        agg["coverage"] = float(np.mean([m["coverage"] for m in ms]))
        agg["settled_30_share"] = float(np.mean([m["settle_s"] <= 30.0 for m in ms]))
        agg["p95_15_share"] = float(np.mean([m["p95_after"] <= 15.0 for m in ms]))
        # the factor on the filter's own sigma that makes the coverage 68 % on these cells
        agg["sigma_scale"] = float(np.quantile(np.concatenate([m["ratio"] for m in ms]), 0.68))
        rows.append((st, agg))
        print(json.dumps(st), " ".join(f"{k} {v:.2f}" for k, v in agg.items()), flush=True)
    best_steady = min(r[1]["steady"] for r in rows)
    ok = [r for r in rows if 0.50 <= r[1]["coverage"] <= 0.86
          and r[1]["steady"] <= best_steady + 0.3]
    pick = min(ok or rows, key=lambda r: (r[1]["p95_after"], r[1]["settle_s"],
                                          abs(r[1]["coverage"] - 0.68)))
    print("chosen:", json.dumps(pick[0]), json.dumps(pick[1]))


if __name__ == "__main__":
    main()
