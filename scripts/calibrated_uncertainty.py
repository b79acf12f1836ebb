"""How the payoff runs' calibrated-boat uncertainty was chosen (`bench.CALIBRATED_UNCERTAINTY`).

The payoff's in-loop estimator on the boat's own map is told the uncertainty a calibrated
boat has. This prints what `windward calibrate` reports: the standard errors of the bench's
calibration row (each vessel's perturbed model calibrated from one 200 s heading sweep in
each kind of weather; the vessels that can hold obliquely). Per vessel and weather: the gain's
and the reverse factor's relative standard errors and the idle thrusts' as shares of each
drive's largest thrust ahead, each the median over the drives; then the medians over all,
which are the constants (rounded to two significant digits). Calibration does not fit the
steering angle, so its uncertainty stays the default rule's (docs/vessels.md).

    python scripts/calibrated_uncertainty.py
"""

from __future__ import annotations

import numpy as np

import windward as ww
from windward import bench
from windward.perturb import perturbed_vessel

VESSELS = ["cruiser-50ft", "supply", "thesis-30ft"]


def main() -> None:
    nominal = {v: ww.load_vessel(v) for v in bench.NOMINAL}
    rng = np.random.default_rng([0, 99])  # the bench's perturbed models, seed 0
    perturbed = {v: perturbed_vessel(nominal[v], rng) for v in sorted(bench.NOMINAL)}
    calib = bench.calibrated_models(VESSELS, perturbed, list(bench.WEATHER_KINDS), 0)
    rows = []
    print(f"{'vessel':14s}{'weather':13s}{'gain_rel':>10s}{'reverse_rel':>12s}"
          f"{'idle_ahead/top':>16s}{'idle_astern/top':>17s}")
    for (v, k), (model, note, _) in sorted(calib.items()):
        if model is None:
            print(f"{v:14s}{k:13s} {note}")
            continue
        per = []
        for t in model.thrusters:
            u = t.resolved_uncertainty()
            top = t.map.max_thrust_ahead_n
            per.append([u["gain_rel"], u["reverse_factor_rel"], u["idle_ahead_n"] / top,
                        u["idle_astern_n"] / top])
        m = np.median(np.array(per), axis=0)
        rows.append(m)
        print(f"{v:14s}{k:13s}{m[0]:10.3f}{m[1]:12.3f}{m[2]:16.4f}{m[3]:17.4f}")
    med = np.median(np.array(rows), axis=0)
    print(f"\nmedian over {len(rows)}: gain_rel {med[0]:.2g}, reverse_factor_rel {med[1]:.2g}, "
          f"idle_ahead {med[2]:.2g} and idle_astern {med[3]:.2g} of the top thrust")


if __name__ == "__main__":
    main()
