"""What an anemometer gains the environment-model Kalman filter (issue 11, part 2).

``python benchmarks/bench_wind_sensor.py [--seeds N]`` simulates every vessel that holds
station obliquely in wind and current from different directions (the wind 90° from the
current: the case where the split matters), holding 45° or 135° off the current and turning
90° at 150 s; adds a simulated anemometer (the wind at the boat plus 0.3 m/s and 5° of white
noise, ``windward.sim.with_anemometer``); and prints, with and without ``wind_sensor``, the
median over cells of the steady median error (60 s truth, before the turn), the settle time
after the turn and the p95 error in the 120 s after it (sharp 10 s truth). Seeds 500+.
"""

from __future__ import annotations

import argparse

import numpy as np

from windward.bench import NOMINAL, TURN_TIME_S, Cell, cell_metrics, scenario_of
from windward.config import load_scenario, load_vessel
from windward.estimate import estimate
from windward.sim import simulate_many, with_anemometer


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    a = ap.parse_args()
    cells = [Cell(v, "crossed", rel, s, turn_deg=90.0) for v in NOMINAL if v != "otter"
             for rel in (45.0, 135.0, 225.0, 315.0) for s in range(a.seeds)]
    logs = simulate_many([load_scenario(scenario_of(c, 500)) for c in cells])
    rows: dict[bool, list[dict]] = {False: [], True: []}
    for c, log in zip(cells, logs, strict=True):
        boat = with_anemometer(log, seed=c.seed).without_truth()
        vessel = load_vessel(c.vessel).exactly_known()
        for sensor in (False, True):
            r = estimate(boat, vessel, methods=["kalman"], wind_sensor=sensor)["kalman"]
            r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
            m = cell_metrics(r, None, TURN_TIME_S, log["true_weather_from_10s_deg"].to_numpy())
            t = r.time_s - r.time_s[0]
            steady = (t > 60.0) & (t < TURN_TIME_S)
            err = np.abs((r.weather_from_deg - r.truth_from_deg + 180.0) % 360.0 - 180.0)
            m["steady_deg"] = float(np.nanmedian(err[steady]))
            m["vessel"] = c.vessel
            rows[sensor].append(m)
    print(f"{len(cells)} cells (wind 90° from the current, a 90° turn of the boat)")
    print(f"{'':22}{'steady median':>15}{'settle after turn':>19}{'p95 after turn':>16}")
    for sensor in (False, True):
        ms = rows[sensor]
        med = {k: float(np.median([m[k] for m in ms]))
               for k in ("steady_deg", "turn_settle_10_s", "turn_p95_error_deg")}
        print(f"{'with anemometer' if sensor else 'without':22}{med['steady_deg']:>13.2f}° "
              f"{med['turn_settle_10_s']:>16.1f} s{med['turn_p95_error_deg']:>14.1f}°")
        for v in sorted({m["vessel"] for m in ms}):
            sub = [m for m in ms if m["vessel"] == v]
            print(f"  {v:20}{np.median([m['steady_deg'] for m in sub]):>13.2f}° "
                  f"{np.median([m['turn_settle_10_s'] for m in sub]):>16.1f} s"
                  f"{np.median([m['turn_p95_error_deg'] for m in sub]):>14.1f}°")


if __name__ == "__main__":
    main()
