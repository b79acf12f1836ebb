"""What the Kalman filter's online thrust scales gain (issue 10, part 3, "also online").

``python benchmarks/bench_thrust_scales.py [--seeds N]`` simulates each vessel that holds
station obliquely (thesis-30ft, cruiser-50ft, supply) in three kinds of its nominal weather
(current, aligned, crossed), sweeping the heading as the calibration row of the bench does
(+45°, back, -45°, back over 200 s) and then holding for 100 s. Each run is estimated by
``kalman`` with and without ``thrust_scales``, on the simulator's own model (``exact``) and
on a model with the bench's perturbation (``perturbed``: ±20 % thrust gains per drive, ±30 %
masses and damping; its own draw per run). It prints, per model, the median and the 90th
percentile of the runs' median errors over the last 100 s (60 s truth), the share of those
samples within ±1σ, the share `ok`, and the core's cost per sample. Seeds 700+, none of
them a test's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from windward.angles import signed_deg
from windward.bench import Cell, scenario_of
from windward.config import load_scenario, load_vessel
from windward.estimate import estimate
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
WEATHERS = ("current", "aligned", "crossed")
HOLD_S = 100.0


def sweep_scenario(vessel: str, weather: str, seed: int) -> dict:
    d = scenario_of(Cell(vessel, weather, 0.0, seed), 700)
    h = d["initial"]["heading_deg"]
    d.update(name=f"{vessel}-{weather}-{seed}-sweep", duration_s=200.0 + HOLD_S, setpoints=[
        {"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
        {"time_s": 40.0, "heading_deg": h + 45.0}, {"time_s": 80.0, "heading_deg": h},
        {"time_s": 120.0, "heading_deg": h - 45.0}, {"time_s": 160.0, "heading_deg": h}])
    d.pop("weather_change", None)
    return d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    a = ap.parse_args()
    runs = [(v, k, s) for v in VESSELS for k in WEATHERS for s in range(a.seeds)]
    logs = simulate_many([load_scenario(sweep_scenario(*r)) for r in runs])
    rows: dict[tuple[str, bool], list[tuple[float, float, float]]] = {}
    cost: dict[bool, list[float]] = {False: [], True: []}
    for (v, k, s), log in zip(runs, logs, strict=True):
        nominal = load_vessel(v)
        models = {"exact": nominal.exactly_known(),
                  "perturbed": perturbed_vessel(nominal, np.random.default_rng([700, s, len(k)]))}
        boat = log.without_truth()
        truth = log["true_weather_from_deg"].to_numpy()
        t = log["time_s"].to_numpy()
        last = t >= t[-1] - HOLD_S
        for kind, model in models.items():
            for scales in (False, True):
                t0 = time.perf_counter()
                r = estimate(boat, model, methods=["kalman"], thrust_scales=scales)["kalman"]
                cost[scales].append((time.perf_counter() - t0) / len(t))
                err = np.abs(signed_deg(r.weather_from_deg - truth))[last]
                cover = float(np.mean(err <= r.sigma_deg[last]))
                ok = float(np.mean(np.asarray(r.status)[last] == "ok"))
                rows.setdefault((kind, scales), []).append((float(np.median(err)), cover, ok))
    print(f"{len(runs)} runs: {', '.join(VESSELS)} in {', '.join(WEATHERS)}, "
          f"a ±45° sweep then {HOLD_S:.0f} s held; errors over the last {HOLD_S:.0f} s")
    print(f"{'model':12}{'thrust scales':>15}{'median':>9}{'p90':>8}{'±1σ':>7}{'ok':>7}")
    for (kind, scales), rs in rows.items():
        e = np.array([r[0] for r in rs])
        print(f"{kind:12}{'on' if scales else 'off':>15}{np.median(e):>8.1f}°"
              f"{np.percentile(e, 90):>7.1f}°{np.mean([r[1] for r in rs]):>7.0%}"
              f"{np.mean([r[2] for r in rs]):>7.0%}")
        if kind == "perturbed":
            for v in VESSELS:
                sub = [r[0] for r, (vv, _, _) in zip(rs, runs, strict=True) if vv == v]
                print(f"  {v:26}{np.median(sub):>8.1f}°{np.percentile(sub, 90):>7.1f}°")
    for scales in (False, True):
        print(f"cost, kalman {'with' if scales else 'without'} thrust scales: "
              f"{1e6 * np.median(cost[scales]):.1f} µs per sample (estimate() end to end)")


if __name__ == "__main__":
    main()
