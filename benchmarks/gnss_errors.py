"""Accuracy with the errors of an ordinary GNSS receiver rather than the simulator's default.

The simulator's receiver wanders 0.3 m over 30 s (`[sensors.gnss_position]`), and the
filters take a fix as 0.5 m, white. Here the four built-in holds run with a receiver that
wanders 2 m over 60 s and 5 m over 120 s (the simulator's own receiver model, so the
station keeper follows the wander as a real one would), with a fix that jumps 8 m north for
20 s at 150 s and back (multipath), and with the fix lost for 60 s from 150 s. Each method
runs on the exact model and is scored against the simulator's truth after 100 s: the median
error and the p95 error per run (their median over runs, and the worst run's p95), and the
share of samples ``ok``.

    python benchmarks/gnss_errors.py [--seeds 4] [--methods kalman,kalman-ned,baseline]
        [--fixes-only]

``--fixes-only``: every log without its velocity (a receiver that gives fixes alone, no SOG
and COG, and no speed log): the filters then learn the motion from the fixes. The share of
samples within ±1σ is printed beside the errors.

A diagnostic: nothing is tuned on it (the fixes' weighting was chosen by
scripts/tune_fix_wander.py on other seeds). The numbers are in docs/estimators.md (*A
position fix that wanders*).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
import pandas as pd

import windward as ww
from windward.config import load_scenario
from windward.estimate import circular_error_deg

HOLDS = {"thesis-away": "thesis-30ft", "thesis-facing": "thesis-30ft",
         "cruiser-hold": "cruiser-50ft", "supply-hold": "supply"}
RECEIVERS = {"default receiver (0.3 m, 30 s)": None, "receiver 2 m, 60 s": (2.0, 60.0),
             "receiver 5 m, 120 s": (5.0, 120.0)}


def simulate(hold: str, seed: int, receiver: tuple[float, float] | None) -> pd.DataFrame:
    sc = load_scenario(hold).with_changes(seed=seed)
    if receiver is not None:
        gnss = {"noise_std_m": receiver[0], "time_constant_s": receiver[1]}
        sc = sc.with_changes(sensors=sc.sensors.model_dump() | {"gnss_position": gnss})
    return ww.simulate(sc).frame


def variants(hold: str, seed: int, fixes_only: bool = False) -> dict[str, pd.DataFrame]:
    out = {name: simulate(hold, seed, spec) for name, spec in RECEIVERS.items()}
    if fixes_only:
        for frame in out.values():
            frame[["u_mps", "v_mps"]] = np.nan
    base = out["default receiver (0.3 m, 30 s)"]
    t = base["time_s"].to_numpy()
    jump = base.copy()
    jump.loc[(t >= 150.0) & (t < 170.0), "north_m"] += 8.0
    lost = base.copy()
    lost.loc[(t >= 150.0) & (t < 210.0), ["north_m", "east_m"]] = np.nan
    out["fix jumps 8 m for 20 s"] = jump
    out["fix lost for 60 s"] = lost
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--methods", default="kalman,kalman-ned,baseline")
    ap.add_argument("--fixes-only", action="store_true", help="the logs without velocity")
    args = ap.parse_args()
    methods = args.methods.split(",")
    warnings.simplefilter("ignore")
    rows = []
    for hold, vessel_name in HOLDS.items():
        vessel = ww.load_vessel(vessel_name).exactly_known()
        for seed in range(args.seeds):
            for name, frame in variants(hold, seed, args.fixes_only).items():
                late = frame["time_s"].to_numpy() > 100.0
                truth = frame["true_weather_from_deg"].to_numpy()
                for method, r in ww.estimate(frame, vessel, methods=methods).items():
                    f = r.to_pandas()
                    err = np.abs(circular_error_deg(f["weather_from_deg"].to_numpy(), truth))
                    rows.append({"variant": name, "method": method,
                                 "median_deg": float(np.nanmedian(err[late])),
                                 "p95_deg": float(np.nanpercentile(err[late], 95)),
                                 "within_1sigma": float(np.mean(
                                     err[late] <= f["sigma_deg"].to_numpy()[late])),
                                 "ok_share": float(np.mean(f["status"].to_numpy()[late] == "ok"))})
    d = pd.DataFrame(rows)
    table = d.groupby(["variant", "method"], sort=False).agg(
        median_deg=("median_deg", "median"), p95_deg=("p95_deg", "median"),
        worst_p95_deg=("p95_deg", "max"), within_1sigma=("within_1sigma", "mean"),
        ok_share=("ok_share", "mean")).reset_index()
    print(f"{args.seeds} seeds x {len(HOLDS)} holds per variant, exact models"
          + (", fixes only (no velocity)" if args.fixes_only else ""))
    print(table.to_string(index=False, float_format="%.2f"))


if __name__ == "__main__":
    main()
