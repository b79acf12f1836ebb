"""The helm's mean of the wanted thrust against the hold and the shifts (`[controller]
gear_mean_s`; by default `HELM_MEAN_DWELLS` = one dwell, set a priori: docs/simulator.md).

On seeds the benchmark does not use (100-105; the bench's payoff uses 0-5): the payoff run of
each twin-outboard preset (thesis-30ft, cruiser-50ft), beam-on at a fixed heading and bow into
the weather (weather-optimal), aligned weather, the default dwell. For each mean (in dwells)
it prints the mean over the seeds of the 95 % hold radius in the steady hold before the veer
(the last 120 s before it) and the shifts a minute of both drives there, and the worst hold.
A short mean lets the station keeper's derivative of the sensors' noise through to the
gearbox, which then falls into a limit cycle with the loop; a long one lags the whole thrust.

    python benchmarks/helm_mean.py
"""

from __future__ import annotations

import numpy as np

from windward.bench import PAYOFF_CHANGE_S, PAYOFF_HOLD_S, load_scenario, payoff_scenario
from windward.sim import simulate_many

GRID = (0.5, 1.0, 2.0, 3.0, 4.0)
SEEDS = range(100, 106)
VESSELS = ("thesis-30ft", "cruiser-50ft")
MODES = ("fixed", "weather-optimal")
#: the default dwell (`[controller] gear_dwell_s`)
DWELL_S = 0.5


def measure(factor: float) -> dict[tuple[str, str], tuple[float, float]]:
    """Per boat and mode, the means over the seeds of the hold p95 and the shifts a minute."""
    keys = [(v, m, s) for v in VESSELS for m in MODES for s in SEEDS]
    scns = []
    for v, m, s in keys:
        d = payoff_scenario(v, "aligned", m, s, 0)
        d["controller"]["gear_mean_s"] = factor * DWELL_S
        scns.append(load_scenario(d))
    runs: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for (v, m, _), log in zip(keys, simulate_many(scns), strict=True):
        f = log.frame
        t = f["time_s"].to_numpy()
        hold = (t >= PAYOFF_CHANGE_S - PAYOFF_HOLD_S) & (t < PAYOFF_CHANGE_S)
        d = np.hypot(f["true_north_m"], f["true_east_m"]).to_numpy()[hold]
        shifts = sum(int((np.diff(f[c].to_numpy()[hold]) != 0).sum())
                     for c in f.columns if c.endswith("_gear"))
        runs.setdefault((v, m), []).append((float(np.percentile(d, 95)),
                                            shifts * 60.0 / PAYOFF_HOLD_S))
    return {key: tuple(np.mean(np.array(val), axis=0)) for key, val in runs.items()}


def main() -> None:
    rows = {}
    print(f"{'factor':>7} " + " ".join(f"{v[:8]}/{m[:5]:>5} p95 shifts" for v in VESSELS
                                       for m in MODES) + "   worst p95")
    for k in GRID:
        means = measure(k)
        worst = max(p for p, _ in means.values())
        rows[k] = worst
        print(f"{k:>7.1f} " + " ".join(f"{means[(v, m)][0]:>14.3f} {means[(v, m)][1]:>6.0f}"
                                       for v in VESSELS for m in MODES) + f"   {worst:.3f}")
    best = min(rows, key=lambda k: rows[k])
    print(f"smallest worst hold p95: {best} dwells, {rows[best]:.3f} m")


if __name__ == "__main__":
    main()
