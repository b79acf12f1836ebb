"""Identification speed and parameter recovery over several unknown boats.

Simulates the standard trial set (``windward trials``) on random perturbations of thesis-30ft
(every identified parameter by up to ±20 %), in calm water and with a 0.3 m/s current and
5 m/s wind, identifies each from the base preset, and prints the time and the errors.
Run: ``python benchmarks/bench_identify.py``; record the numbers in docs/performance.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import windward as ww
from windward import identify as idn
from windward.perturb import IDENTIFIABLE, perturbed_vessel

WEATHER = {"current": {"speed_mps": 0.3, "to_deg": 60.0},
           "wind": {"speed_mps": 5.0, "from_deg": 200.0, "gust_std_mps": 0.5}}
NON_DAMPING = ["thrust_gain", "reverse_factor", "idle_ahead_n", "idle_astern_n",
               "mass_sway_kg", "mass_yaw_kgm2"]


def _value(v, name: str) -> float:
    """The vessel's value of an identified parameter."""
    return idn.parameter(name, v).value(v)


def main(n: int) -> None:
    base = ww.load_vessel("thesis-30ft")
    prog = idn.trials_program(base)
    print(f"trials: {len(prog.manoeuvres)} manoeuvres, {prog.duration_s / 60:.1f} min")
    print(f"{'boat':>5}{'weather':>9}{'identify [s]':>14}{'ARX [s]':>9}{'max param err':>15}"
          f"{'max damping-force err':>23}{'max |z|':>9}")
    for s in range(n):
        truth = perturbed_vessel(base, np.random.default_rng(100 + s), IDENTIFIABLE)
        for name, weather in (("calm", None), ("wind", WEATHER)):
            log = idn.simulate_trials(prog, seed=s, truth=truth, weather=weather)
            t0 = time.perf_counter()
            res = idn.identify(log, base)
            t1 = time.perf_counter()
            idn.fit_arx(log, res.vessel)
            t2 = time.perf_counter()
            tab = res.parameters.set_index("name")
            err = max(abs(tab.loc[p, "value"] / _value(truth, p) - 1) for p in NON_DAMPING)
            ferr = np.abs(idn.damping_forces(res.vessel) / idn.damping_forces(truth) - 1).max()
            z = max(abs((r["value"] - _value(truth, r["name"])) / r["std_error"])
                    for _, r in res.parameters.iterrows())
            print(f"{s:>5}{name:>9}{t1 - t0:>14.2f}{t2 - t1:>9.2f}{100 * err:>14.1f}%"
                  f"{100 * ferr:>22.1f}%{z:>9.1f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("-n", type=int, default=5)
    main(ap.parse_args().n)
