"""Simulator speed: integration steps per second per preset, one thread and all cores.

Everything is included: weather processes, sensors, controller, allocation, thruster
dynamics, RK4 and writing the log (10 Hz rows). Run: ``python benchmarks/bench_sim.py``.
Prints a table; record it in docs/performance.md.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import windward as ww
from windward import _core

PRESET_SCENARIO = {
    "thesis-30ft": "thesis-quarter-turn",
    "cruiser-50ft": "cruiser-hold",
    "otter": "otter-hold",
    "supply": "supply-hold",
}


def _steps(scn: ww.Scenario) -> int:
    return round(scn.duration_s / scn.dt_s)


def bench(duration_s: float, repeats: int, workers: int) -> None:
    print(f"simulated time per run {duration_s:.0f} s, dt 0.02 s, best of {repeats}; "
          f"{workers} workers for simulate_many")
    print(f"{'vessel':<14}{'thrusters':>10}{'1 thread [Msteps/s]':>22}{'us/step':>9}"
          f"{'all cores [Msteps/s]':>23}{'per core':>10}")
    for vessel, name in PRESET_SCENARIO.items():
        scn = ww.load_scenario(name).with_changes(duration_s=duration_s)
        js = scn.to_core_json()
        n = _steps(scn)
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            _core.simulate(js)
            best = min(best, time.perf_counter() - t0)
        many = [ww.load_scenario(name).with_changes(duration_s=duration_s, seed=s).to_core_json()
                for s in range(2 * workers)]
        best_many = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            _core.simulate_many(many, workers)
            best_many = min(best_many, time.perf_counter() - t0)
        single = n / best / 1e6
        par = len(many) * n / best_many / 1e6
        print(f"{vessel:<14}{len(scn.vessel.thrusters):>10}{single:>22.2f}{1e6 * best / n:>9.3f}"
              f"{par:>23.2f}{par / workers:>10.2f}")


def memory(duration_s: float) -> None:
    """Peak resident memory after runs of growing length: it grows with the logged rows only."""
    scn = ww.load_scenario("thesis-facing")
    print("\nmemory: peak RSS after one run (the log is the only thing that grows)")
    for d in (duration_s, 2 * duration_s, 4 * duration_s):
        cols = _core.simulate(scn.with_changes(duration_s=d).to_core_json())
        rows = len(cols["time_s"])
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"  {d:>7.0f} s: {rows:>7} rows x {len(cols)} columns = "
              f"{rows * len(cols) * 8 / 2**20:6.1f} MiB of log; peak RSS {rss:6.1f} MiB")
        del cols


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=3600.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    bench(a.duration, a.repeats, a.workers)
    memory(a.duration)
