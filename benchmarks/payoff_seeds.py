"""The supply vessel's feed-forward payoff over more seeds than the bench's two.

    python benchmarks/payoff_seeds.py [SEEDS]      # SEEDS: how many, default 6

The bench's payoff table (`bench.payoff_scenario`, `bench.payoff_metrics`) holds the supply
beam-on to its nominal weather, which veers by 60° at 480 s, at a fixed heading and with the
Kalman filter's force fed forward. This runs both on seeds 0..SEEDS-1 (base seed 0, as the
bench) and prints per seed the ratios feed-forward / fixed of the 95 % hold radius and of the
worst excursion in the 120 s after the veer, with the mean feed-forward gain and the median σ
of the in-loop estimate in those 120 s; then the medians over the seeds. The issue's target
is 0.7 × for both.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from windward.bench import PAYOFF_CHANGE_S, load_scenario, payoff_metrics, payoff_scenario
from windward.sim import simulate_many

VESSEL = "supply"
WEATHERS = ("aligned", "crossed")


def main(seeds: int) -> None:
    keys, scenarios = [], []
    for weather in WEATHERS:
        for seed in range(seeds):
            for mode in ("fixed", "feed-forward"):
                keys.append((weather, seed, mode))
                scenarios.append(load_scenario(payoff_scenario(VESSEL, weather, mode, seed, 0)))
    rows = {}
    for key, log in zip(keys, simulate_many(scenarios), strict=True):
        m = payoff_metrics(log)
        f = log.frame
        t = f["time_s"].to_numpy()
        after = (t > PAYOFF_CHANGE_S) & (t < PAYOFF_CHANGE_S + 120.0)
        if key[2] == "feed-forward":
            m["gain_after"] = float(f["ff_gain"].to_numpy()[after].mean())
            m["sigma_after_deg"] = float(np.nanmedian(f["est_sigma_deg"].to_numpy()[after]))
        rows[key] = m
    out = []
    for weather in WEATHERS:
        for seed in range(seeds):
            fixed, ff = rows[(weather, seed, "fixed")], rows[(weather, seed, "feed-forward")]
            out.append({"weather": weather, "seed": seed,
                        "hold_p95 / fixed": ff["hold_p95_m"] / fixed["hold_p95_m"],
                        "worst_after / fixed": (ff["worst_after_change_m"]
                                                / fixed["worst_after_change_m"]),
                        "gain_after": ff["gain_after"],
                        "sigma_after_deg": ff["sigma_after_deg"]})
    d = pd.DataFrame(out)
    print(d.round(2).to_string(index=False))
    print()
    print(f"medians over {seeds} seeds (target 0.7):")
    print(d.groupby("weather")[["hold_p95 / fixed", "worst_after / fixed"]].median().round(2)
          .to_string())


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 6)
