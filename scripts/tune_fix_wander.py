"""Chooses how much the Kalman filters widen a position fix that wanders
(`FIX_WANDER_FACTOR` in the core, `KalmanSettings::fix_wander_factor`).

The filters take each GNSS fix with the sensor's own error (0.5 m, white). An ordinary
receiver wanders by metres over minutes, and the filters then took the wander for motion,
and the motion for force. They now match the fixes' error variance to their innovations
(the mean over 60 s of `nu^2 - P`) and add this factor times what it shows beyond the
sensor's own variance: the filter's position follows part of a slow wander, so the
innovations show less of it than there is. A fix whose innovations show no more than the
sensor's noise keeps its weight.

Cases: the four built-in holds (thesis-away, thesis-facing, cruiser-hold, supply-hold) on
seeds the bench and the tests do not use (100-107), each with the simulator's GNSS error at
its default (0.3 m, correlated over 30 s), at 2 m over 60 s and at 5 m over 120 s (an
ordinary receiver, and a poor one), the exact model of each vessel. The metric is `kalman`'s
median error after 100 s, its median over the runs, and the share of samples within ±1σ.
The rule: among the factors that keep the default GNSS's median within 0.05° of the factor 0
(the fixes at their own weight), the smallest whose mean of the two wandering cases' medians
is within 0.1° of the best: the error keeps falling, ever more slowly, as the fixes are
widened towards not counting at all while they wander, and the velocity then carries the
motion alone. The ±1σ column is printed with the wander's own term in σ at its default
(`FIX_WANDER_SIGMA_PER_S`, scripts/tune_fix_wander_sigma.py, which chose it after this
factor); the choice here reads the medians alone, which that term does not change.
(`kalman` needs the velocity anyway: without u and v a sample has too few measurements and
is skipped.)

    python scripts/tune_fix_wander.py > docs/tune_fix_wander.txt
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd

import windward as ww
from windward import _core
from windward.config import load_scenario
from windward.estimate import LogCheck, _method_config, circular_error_deg, core_columns

HOLDS = {"thesis-away": "thesis-30ft", "thesis-facing": "thesis-30ft",
         "cruiser-hold": "cruiser-50ft", "supply-hold": "supply"}
SEEDS = range(100, 108)
GNSS = {"default (0.3 m, 30 s)": None, "2 m, 60 s": (2.0, 60.0), "5 m, 120 s": (5.0, 120.0)}
FACTORS = (0.0, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0)
KEEP_DEG = 0.05
NEAR_BEST_DEG = 0.1


def log_of(hold: str, seed: int, gnss: tuple[float, float] | None) -> pd.DataFrame:
    sc = load_scenario(hold).with_changes(seed=seed)
    if gnss is not None:
        receiver = {"noise_std_m": gnss[0], "time_constant_s": gnss[1]}
        sc = sc.with_changes(sensors=sc.sensors.model_dump() | {"gnss_position": receiver})
    return ww.simulate(sc).frame


def scored_runs(setting: str, values: tuple[float, ...]) -> pd.DataFrame:
    """`kalman` on every hold, seed and receiver, once per value of the Kalman setting
    ``setting`` (the one setting changed): per run the median error after 100 s, the median
    σ, the share within ±1σ and the share ``ok`` (shared with tune_fix_wander_sigma.py)."""
    ok = _core.STATUS_NAMES.index("ok")
    rows = []
    for hold, vessel_name in HOLDS.items():
        vessel = ww.load_vessel(vessel_name).exactly_known()
        vjson = vessel.to_core_json()
        for seed in SEEDS:
            for gnss_name, gnss in GNSS.items():
                frame = log_of(hold, seed, gnss)
                cols = core_columns(frame, vessel, LogCheck(), None)
                late = frame["time_s"].to_numpy() > 100.0
                truth = frame["true_weather_from_deg"].to_numpy()
                for value in values:
                    cfg = _method_config("kalman", vessel, None, None)
                    cfg["kalman"] = {setting: value}
                    r = _core.Estimator(json.dumps(cfg), vjson).run(cols)
                    est = np.degrees(r["weather_from_rad"])
                    sigma = np.degrees(r["sigma_rad"])
                    err = np.abs(circular_error_deg(est, truth))[late]
                    rows.append({"gnss": gnss_name, "value": value, "hold": hold,
                                 "median_deg": float(np.nanmedian(err)),
                                 "sigma_deg": float(np.nanmedian(sigma[late])),
                                 "within_1sigma": float(np.mean(err < sigma[late])),
                                 "ok": float(np.mean(np.asarray(r["status"])[late] == ok))})
    return pd.DataFrame(rows)


def main() -> None:
    warnings.simplefilter("ignore")
    d = scored_runs("fix_wander_factor", FACTORS).rename(columns={"value": "factor"})
    table = d.groupby(["gnss", "factor"]).agg(
        median_deg=("median_deg", "median"), worst_deg=("median_deg", "max"),
        within_1sigma=("within_1sigma", "mean")).reset_index()
    print(f"kalman, {len(SEEDS)} seeds x {len(HOLDS)} holds per case, exact models; "
          "median over runs of the median error after 100 s, the worst run, ±1σ share")
    print(table.to_string(index=False, float_format="%.2f"))
    med = table.set_index(["gnss", "factor"])["median_deg"]
    base = med[("default (0.3 m, 30 s)", 0.0)]
    keep = [f for f in FACTORS if med[("default (0.3 m, 30 s)", f)] <= base + KEEP_DEG]
    wandering = [g for g in GNSS if GNSS[g] is not None]
    score = {f: np.mean([med[(g, f)] for g in wandering]) for f in keep}
    best = min(score.values())
    choice = min(f for f in keep if score[f] <= best + NEAR_BEST_DEG)
    print(f"\nfactors keeping the default GNSS within {KEEP_DEG} deg of factor 0: "
          f"{', '.join(f'{f:g}' for f in keep)}")
    print("mean of the wandering cases' medians: "
          + ", ".join(f"{f:g}: {score[f]:.2f} deg" for f in keep))
    print(f"chosen: {choice:g} (the smallest within {NEAR_BEST_DEG} deg of the best)")


if __name__ == "__main__":
    main()
