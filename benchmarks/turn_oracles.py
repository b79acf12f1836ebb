"""What keeps `kalman` from settling after the bench's 90° turns in crossed weather: the
same cells with the filter told more than a boat knows.

    python benchmarks/turn_oracles.py [--base-seeds 0 1000]

For the bench's 90° turn cells in crossed weather (`bench.scenario_of`; the three vessels
that hold obliquely, the weather 45°, 135°, 225° and 315° off the bow, seeds 0 and 1, each
base seed given), `kalman` on the exact model runs:

1. as the bench runs it;
2. told the wind: the simulator's own true wind (speed and direction at each sample, gusts
   included) given to it as an anemometer's (`wind_sensor`, with the filter's default
   anemometer noise), so that only the current and the residual force are estimated;
3. told the wind, with the residual force (the NED force for what the model lacks) nearly
   off (prior 0.01 % of the summed thrust, walk 1 % of the default): the current alone then
   carries the force, and the force turns with the hull exactly as the model says.

No boat has 2 or 3 (a perfect anemometer, and no force the model lacks); they say how much
of the miss is the split between wind, current and residual at the first heading. Prints
per vessel, for each variant, the share of cells settled within 10° in ≤ 30 s of the turn
command, the share with p95 ≤ 15° in the 120 s after it, the worst p95, and (once) the
fastest the sharp truth's direction turns in those 120 s, its 2 s rate (the force of a hull
passing end-on to the current swings fastest). A diagnostic: nothing is tuned on it; its
numbers are in docs/estimators.md.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd

from windward import _core, bench
from windward.config import load_scenario, load_vessel
from windward.estimate import circular_error_deg, core_columns
from windward.sim import simulate_many

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
VARIANTS = {
    "as the bench": {},
    "told the wind": {"wind_sensor": True},
    "told the wind, no residual": {"wind_sensor": True, "residual_prior_share": 1e-4,
                                   "residual_walk_share": 0.01},
}


def run(log, vessel, env: dict) -> np.ndarray:
    """The filter's direction per sample, deg."""
    v = load_vessel(vessel).exactly_known()
    frame = log.without_truth().frame.copy()
    if env.get("wind_sensor"):  # the oracle anemometer: the simulator's true wind
        frame["ref_wind_speed_mps"] = log["true_wind_speed_mps"].to_numpy()
        frame["ref_wind_from_deg"] = log["true_wind_from_deg"].to_numpy()
    cfg = {"name": "kalman", "kalman": {"environment": env}}
    est = _core.Estimator(json.dumps(cfg), v.to_core_json())
    r = est.run(core_columns(frame, v, wind_sensor=bool(env.get("wind_sensor"))))
    return np.degrees(r["weather_from_rad"])


def turn_metrics(t: np.ndarray, est_deg: np.ndarray, sharp_deg: np.ndarray) -> tuple:
    err = np.abs(circular_error_deg(est_deg, sharp_deg))
    err = np.where(np.isfinite(err), err, np.inf)
    after = t >= bench.TURN_TIME_S
    bad = np.flatnonzero(after & (err > 10.0))
    settle = (0.0 if len(bad) == 0 else np.inf if bad[-1] == len(t) - 1
              else t[bad[-1] + 1] - bench.TURN_TIME_S)
    win = after & (t < bench.TURN_TIME_S + 120.0)
    return settle, float(np.percentile(err[win], 95))


def truth_rate_dps(t: np.ndarray, sharp_deg: np.ndarray) -> float:
    """The fastest 2 s turn of the sharp truth in the 120 s after the turn command, deg/s."""
    win = (t >= bench.TURN_TIME_S) & (t < bench.TURN_TIME_S + 120.0)
    tt, s = t[win], sharp_deg[win]
    lag = max(int(round(2.0 / max(np.median(np.diff(tt)), 1e-9))), 1)
    return float(np.nanmax(np.abs(circular_error_deg(s[lag:], s[:-lag]))) / 2.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base-seeds", type=int, nargs="+", default=[0, 1000])
    a = ap.parse_args()
    cells = [(b, bench.Cell(v, "crossed", r, s, turn_deg=90.0)) for b in a.base_seeds
             for v in VESSELS for r in bench.TURN_RELATIVE_DEG for s in range(2)]
    logs = simulate_many([load_scenario(bench.scenario_of(c, b)) for b, c in cells])
    rows = []
    for (b, c), log in zip(cells, logs, strict=True):
        t = log["time_s"].to_numpy()
        sharp = log["true_weather_from_10s_deg"].to_numpy()
        rate = truth_rate_dps(t, sharp)
        for name, env in VARIANTS.items():
            settle, p95 = turn_metrics(t, run(log, c.vessel, env), sharp)
            rows.append({"vessel": c.vessel, "variant": name, "base": b, "rel": c.relative_deg,
                         "seed": c.seed, "settle_s": settle, "p95_deg": p95,
                         "truth_rate_dps": rate})
    d = pd.DataFrame(rows)
    g = d.groupby(["vessel", "variant"], sort=False)
    out = pd.DataFrame({"cells": g.size(),
                        "settled <= 30 s": g["settle_s"].apply(lambda x: np.mean(x <= 30.0)),
                        "p95 <= 15 deg": g["p95_deg"].apply(lambda x: np.mean(x <= 15.0)),
                        "worst p95 [deg]": g["p95_deg"].max(),
                        "truth's fastest 2 s turn, median [deg/s]":
                            g["truth_rate_dps"].median()})
    print(out.round(2).to_string())
    miss = d[(d["variant"] == "as the bench") & ((d["settle_s"] > 30.0) | (d["p95_deg"] > 15.0))]
    print("\ncells that miss as the bench runs them, and the same cells in the other variants:")
    key = ["vessel", "base", "rel", "seed"]
    print(d.merge(miss[key], on=key).pivot_table(index=key, columns="variant", values=[
        "settle_s", "p95_deg"], sort=False).round(1).to_string())


if __name__ == "__main__":
    main()
