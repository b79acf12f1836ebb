"""The supply vessel's feed-forward payoff over more seeds than the bench's two.

    python benchmarks/payoff_seeds.py [SEEDS]      # SEEDS: how many, default 6

The bench's payoff table (`bench.payoff_scenario`, `bench.payoff_metrics`) holds the supply
beam-on to its nominal weather, which veers by 60° at 480 s, at a fixed heading and with the
Kalman filter's force fed forward. This runs both on seeds 0..SEEDS-1 (base seed 0, as the
bench) and prints per seed the ratios feed-forward / fixed of the 95 % hold radius and of the
worst excursion in the 120 s after the veer, with the mean feed-forward gain and the median σ
of the in-loop estimate in those 120 s; then the medians over the seeds, beside the same
ratios for the exact reference (the simulator's own force fed forward) at each control step
and through a mean over 10 s and 30 s (`feed_forward_exact_smoothing_s`: what an estimate
as good as the truth's own mean, lagging by that much, would give). The issue's target is
0.7 × for both.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from windward.bench import PAYOFF_CHANGE_S, load_scenario, payoff_metrics, payoff_scenario
from windward.sim import simulate_many

VESSEL = "supply"
WEATHERS = ("aligned", "crossed")
#: the exact reference's modes: name, smoothing s
EXACT = (("exact", 0.0), ("exact, 10 s mean", 10.0), ("exact, 30 s mean", 30.0))


def scenario(weather: str, seed: int, mode: str) -> dict:
    smoothing = dict(EXACT).get(mode)
    if smoothing is None:
        return payoff_scenario(VESSEL, weather, mode, seed, 0)
    d = payoff_scenario(VESSEL, weather, "exact feed-forward", seed, 0)
    d["controller"]["feed_forward_exact_smoothing_s"] = smoothing
    return d


def main(seeds: int) -> None:
    keys, scenarios = [], []
    for weather in WEATHERS:
        for seed in range(seeds):
            for mode in ("fixed", "feed-forward", *dict(EXACT)):
                keys.append((weather, seed, mode))
                scenarios.append(load_scenario(scenario(weather, seed, mode)))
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
    print()
    ref = [{"weather": w, "reference": name,
            "hold_p95 / fixed": np.median([rows[(w, s, name)]["hold_p95_m"]
                                           / rows[(w, s, "fixed")]["hold_p95_m"]
                                           for s in range(seeds)]),
            "worst_after / fixed": np.median([rows[(w, s, name)]["worst_after_change_m"]
                                              / rows[(w, s, "fixed")]["worst_after_change_m"]
                                              for s in range(seeds)])}
           for w in WEATHERS for name in dict(EXACT)]
    print(f"the exact reference, medians over {seeds} seeds:")
    print(pd.DataFrame(ref).round(2).to_string(index=False))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 6)
