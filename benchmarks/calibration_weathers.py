"""Which weather to calibrate in: the bench's perturbed models (seed 0) calibrated from its
sweeps (``bench.sweep_scenario``) in light weather, in aligned weather, in both (two logs,
each with its weather of its own) and in light, aligned and crossed, then scored in light
and in aligned weather (12 headings to the weather x 2 seeds, kalman, median error after
the first quarter of each run).

Prints per vessel and scoring weather the median and the 90th percentile of the cell
medians of each model (``exact``: the simulator's own; ``perturbed``: before calibration).
A diagnostic: nothing is tuned on it. Run: ``python benchmarks/calibration_weathers.py``;
recorded in docs/identification.md.
"""

from __future__ import annotations

import numpy as np

from windward import bench
from windward.config import load_scenario, load_vessel
from windward.estimate import circular_error_deg, estimate
from windward.identify import calibrate
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
SWEEPS = {"light": ["light"], "aligned": ["aligned"], "light+aligned": ["light", "aligned"],
          "light+aligned+crossed": ["light", "aligned", "crossed"]}


def main() -> None:
    nominal = {v: load_vessel(v) for v in bench.NOMINAL}
    rng = np.random.default_rng([0, 99])  # the bench's own draw (bench.run_bench, seed 0)
    perturbed = {v: perturbed_vessel(nominal[v], rng) for v in sorted(nominal)}
    for v in VESSELS:
        sweeps = {k: log.without_truth() for k, log in zip(
            ("light", "aligned", "crossed"),
            simulate_many([load_scenario(bench.sweep_scenario(v, k, 0))
                           for k in ("light", "aligned", "crossed")]), strict=True)}
        models = {"exact": nominal[v].exactly_known(), "perturbed": perturbed[v]}
        for name, kinds in SWEEPS.items():
            models[f"calibrated in {name}"] = calibrate([sweeps[k] for k in kinds],
                                                        perturbed[v]).vessel
        for weather in ("light", "aligned"):
            cells = [bench.Cell(v, weather, 30.0 * i, s) for i in range(12) for s in range(2)]
            logs = simulate_many([load_scenario(bench.scenario_of(c, 0)) for c in cells])
            medians: dict[str, list[float]] = {m: [] for m in models}
            for log in logs:
                truth = log["true_weather_from_deg"].to_numpy()
                for m, model in models.items():
                    r = estimate(log.without_truth(), model, methods=["kalman"])["kalman"]
                    err = np.abs(circular_error_deg(r.weather_from_deg, truth))
                    medians[m].append(float(np.nanmedian(err[len(err) // 4:])))
            for m, x in medians.items():
                print(f"{v:13s} scored in {weather:8s} {m:34s} median {np.median(x):5.1f}  "
                      f"p90 {np.quantile(x, 0.9):5.1f}", flush=True)


if __name__ == "__main__":
    main()
