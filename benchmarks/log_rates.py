"""Accuracy when a log's signals come slower than the simulator's 10 Hz, as real logs do.

A real log is rarely the simulator's: a logger may write once a second, a GNSS receiver
update at 1 Hz while the compass and the helm come at 10 Hz, and the readers put every
signal onto one 10 Hz time base by holding its last value (docs/readers.md). Each
variant below takes the built-in station-keeping scenarios, several seeds, and thins or
holds their signals the way such a log would; every method then runs on it and is scored
against the simulator's truth (median error after 100 s, then the median over runs; the
share of samples marked ``ok``).

    python benchmarks/log_rates.py [--seeds 4] [--methods kalman,kalman-ned,baseline]
        [--heldout]

``--heldout``: the boats unlike the presets instead (benchmarks/heldout_boats.py: a 7 m RIB,
a 15 m yacht, a 40 m ferry, each holding 60° off its moderate weather), with their exact
models.

A diagnostic: nothing is tuned on it. The numbers are in docs/estimators.md (*A helm held by
the log*).
"""

from __future__ import annotations

import argparse
import tomllib
import warnings
from collections.abc import Callable

import numpy as np
import pandas as pd

import windward as ww
from windward.config import load_scenario
from windward.estimate import circular_error_deg

SCENARIOS = {"thesis-away": "thesis-30ft", "thesis-facing": "thesis-30ft",
             "cruiser-hold": "cruiser-50ft", "supply-hold": "supply"}
GNSS = ["north_m", "east_m", "u_mps", "v_mps"]


def _helm(frame: pd.DataFrame) -> list[str]:
    ends = ("_throttle_pct", "_gear", "_shaft_rpm", "_steering_deg", "_azimuth_deg")
    return [c for c in frame.columns if c.endswith(ends) and not c.startswith("true_")]


def _held(frame: pd.DataFrame, columns: list[str], every: int) -> pd.DataFrame:
    """The columns sampled every `every` rows and held in between (a reader's grid)."""
    out = frame.copy()
    keep = np.arange(len(out)) % every == 0
    for c in columns:
        out[c] = out[c].where(keep).ffill()
    return out


def _quantised(frame: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """The helm as a bus carries it: throttle in whole per cent, angles in whole degrees,
    shaft speed in tens of rpm."""
    out = frame.copy()
    for c in columns:
        if c.endswith("_shaft_rpm"):
            out[c] = (out[c] / 10.0).round() * 10.0
        elif not c.endswith("_gear"):
            out[c] = out[c].round()
    return out


def variants(frame: pd.DataFrame) -> dict[str, pd.DataFrame]:
    gnss_gaps = frame.copy()
    gnss_gaps.loc[np.arange(len(frame)) % 10 != 0, GNSS] = np.nan
    helm = _helm(frame)
    fixes_only = frame.copy()  # a receiver that gives no SOG and COG, and no speed log
    fixes_only[["u_mps", "v_mps"]] = np.nan
    return {
        "10 Hz (as simulated)": frame,
        "rows at 2 Hz": frame.iloc[::5].reset_index(drop=True),
        "rows at 1 Hz": frame.iloc[::10].reset_index(drop=True),
        "GNSS at 1 Hz, missing between": gnss_gaps,
        "GNSS at 1 Hz, held": _held(frame, GNSS, 10),
        "helm at 5 Hz, held": _held(frame, helm, 2),
        "helm at 2 Hz, held": _held(frame, helm, 5),
        "helm at 1 Hz, held": _held(frame, helm, 10),
        "helm quantised (1 %, 1 deg)": _quantised(frame, helm),
        "heading at 1 Hz, held": _held(frame, ["heading_deg", "r_dps"], 10),
        "all at 1 Hz, held on 10 Hz": _held(frame, GNSS + helm + ["heading_deg", "r_dps"], 10),
        "fixes only (no velocity)": fixes_only,
        "fixes only, rows at 1 Hz": fixes_only.iloc[::10].reset_index(drop=True),
    }


def _cases(heldout: bool) -> list[tuple[Callable[[int], ww.Scenario], ww.Vessel | str]]:
    """(scenario by seed, the estimators' vessel) per hold."""
    if not heldout:
        return [(lambda seed, name=name: load_scenario(name).with_changes(seed=seed),
                 vessel) for name, vessel in SCENARIOS.items()]
    from heldout_boats import VESSELS, WEATHER, scenario  # the sibling benchmark's boats

    out = []
    for name, weather in WEATHER.items():
        data = tomllib.loads((VESSELS / f"{name}.toml").read_text())
        out.append((lambda seed, data=data, weather=weather: scenario(data, weather, seed, {}),
                    ww.load_vessel(data).exactly_known()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--methods", default="kalman,kalman-ned,baseline,passive-observer")
    ap.add_argument("--heldout", action="store_true", help="the held-out boats instead")
    args = ap.parse_args()
    methods = args.methods.split(",")
    warnings.simplefilter("ignore")
    rows = []
    for scenario_of, vessel in _cases(args.heldout):
        for seed in range(args.seeds):
            frame = ww.simulate(scenario_of(seed)).frame
            for name, log in variants(frame).items():
                res = ww.estimate(log, vessel, methods=methods)
                late = log["time_s"].to_numpy() > 100.0
                truth = log["true_weather_from_deg"].to_numpy()
                for method, r in res.items():
                    f = r.to_pandas()
                    err = np.abs(circular_error_deg(f["weather_from_deg"].to_numpy(), truth))
                    rows.append({"variant": name, "method": method,
                                 "median_deg": float(np.nanmedian(err[late])),
                                 "ok_share": float(np.mean(f["status"].to_numpy()[late] == "ok"))})
    d = pd.DataFrame(rows)
    order = list(variants(frame).keys())
    table = d.groupby(["variant", "method"]).agg(median_deg=("median_deg", "median"),
                                                 worst_deg=("median_deg", "max"),
                                                 ok_share=("ok_share", "mean")).reset_index()
    table["variant"] = pd.Categorical(table["variant"], order, ordered=True)
    print(f"{len(d) // len(methods)} runs per method ({args.seeds} seeds x "
          f"{len(_cases(args.heldout))} boats' holds x {len(order)} variants)")
    print(table.sort_values(["variant", "method"]).to_string(index=False, float_format="%.2f"))


if __name__ == "__main__":
    main()
