"""Where the weather-optimal heading should point on a boat whose drives shift gears: bow
into the weather (the least thrust) or a fixed angle off it, which keeps a drive in gear.

The bench's payoff runs (``bench.payoff_scenario``: beam-on to the nominal weather, which
veers 60° at 480 s, 960 s in all) of one vessel and weather, with the default GNSS and with
RTK, over ``--seeds`` seeds from base seed 1000 (not the bench's): the fixed heading, the
weather-optimal heading as it is (its least-thrust search on), and the weather-optimal
heading at each ``--offsets`` angle off the bow with the search off (and, with ``--rates``,
each of them at those heading rates). Prints per mode the
medians over the seeds of its ratios to the fixed heading on the same seed: the 95 % hold
radius from 60 s on (turns included) and in the steady holds, the summed thrust in the
steady holds, and the worst excursion after the veer. A diagnostic: nothing is tuned on it.
Run: ``python benchmarks/heading_offset.py [--vessel cruiser-50ft] [--weather aligned]``;
recorded in docs/simulator.md.
"""

from __future__ import annotations

import argparse

import numpy as np

from windward import bench
from windward.config import load_scenario
from windward.sim import simulate_many


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vessel", default="cruiser-50ft")
    ap.add_argument("--weather", default="aligned")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--offsets", type=float, nargs="+", default=[20.0, 35.0, 50.0])
    ap.add_argument("--rates", type=float, nargs="*", default=[],
                    help="also each mode's heading rate set to these, deg/s")
    a = ap.parse_args()
    modes = {"fixed": {}, "weather-optimal": {"heading_mode": "weather-optimal"}}
    for off in a.offsets:
        modes[f"weather-optimal {off:g} deg off the bow"] = {
            "heading_mode": "weather-optimal", "heading_offset_deg": off,
            "heading_least_thrust_span_deg": 0.0}
    for rate in a.rates:
        for name, controller in list(modes.items()):
            if name != "fixed" and "deg/s" not in name:
                modes[f"{name} at {rate:g} deg/s"] = controller | {"heading_rate_dps": rate}
    keys, scenarios = [], []
    for name, controller in modes.items():
        for seed in range(a.seeds):
            for rtk in (False, True):
                d = bench.payoff_scenario(a.vessel, a.weather, "fixed" + (bench.RTK if rtk
                                                                           else ""), seed, 1000)
                d["controller"] = dict(d["controller"], **controller)
                scenarios.append(load_scenario(d))
                keys.append((name, seed, rtk))
    metrics = {k: bench.payoff_metrics(log)
               for k, log in zip(keys, simulate_many(scenarios), strict=True)}
    print(f"{a.vessel}, {a.weather} weather, {a.seeds} seeds: medians of the ratios to fixed")
    for rtk in (False, True):
        for name in modes:
            pairs = [(metrics[(name, s, rtk)], metrics[("fixed", s, rtk)])
                     for s in range(a.seeds)]

            def ratio(key: str, pairs=pairs) -> float:
                return float(np.median([m[key] / f[key] for m, f in pairs]))

            print(f"{'RTK ' if rtk else 'GNSS'} {name:50s} hold p95 {ratio('hold_p95_m'):.2f}"
                  f"  steady {ratio('hold_p95_steady_m'):.2f}  thrust in the holds "
                  f"{ratio('thrust_hold_n'):.2f}  worst after the veer "
                  f"{ratio('worst_after_change_m'):.2f}")


if __name__ == "__main__":
    main()
