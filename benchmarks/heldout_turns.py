"""The turn targets of issue 11 on boats unlike the presets (tests/data/vessels: a 7 m RIB
with one outboard and a bow thruster, a 15 m yacht with twin shafts and bow and stern
thrusters, a 40 m ferry with four azimuths).

    python benchmarks/heldout_turns.py [--seeds 4]

Each boat holds station in its moderate weather (as `benchmarks/heldout_boats.py` sizes
it), aligned (wind, current and waves from one side) or crossed (the wind 90° from the
current, no waves), with the weather 45°, 135°, 225° or 315° off the bow, and turns by 90°
at 150 s (300 s in all). `kalman` and `kalman-ned` on the boat's exact model are scored as
the bench scores its turns, against the sharp truth (`true_weather_from_10s_deg`): the
share of runs settled within 10° in ≤ 30 s of the turn command and with p95 ≤ 15° in the
120 s after it. Beside them, from the turn command on: the median error against the 60 s
truth (`true_weather_from_deg`), the share of the time the sharp truth itself lies within
10° of the 60 s truth (where it does not, a gust swings the 10 s mean and no estimate of
the weather's mean force follows it), and the lumped force after the turn as a share of
the force before it. Nothing is tuned on these numbers; they are in docs/benchmark/notes.md.
"""

from __future__ import annotations

import argparse
import tomllib

import numpy as np
import pandas as pd
from heldout_boats import FROM_DEG, VESSELS, WEATHER

import windward as ww
from windward import bench
from windward.config import Vessel
from windward.estimate import circular_error_deg, estimate

OFFSETS_DEG = (45.0, 135.0, 225.0, 315.0)
TURN_DEG = 90.0


def scenario(vessel: dict, weather: tuple[float, float, float], off_deg: float,
             crossed: bool, seed: int) -> ww.Scenario:
    wind, current, wave = weather
    h = FROM_DEG - off_deg
    return ww.load_scenario({
        "name": f"{vessel['name']}-turn", "vessel": vessel, "duration_s": 300.0,
        "seed": seed, "initial": {"heading_deg": h}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
                      {"time_s": bench.TURN_TIME_S, "heading_deg": h + TURN_DEG}],
        "wind": {"speed_mps": wind, "from_deg": FROM_DEG + (90.0 if crossed else 0.0),
                 "gust_std_mps": 0.15 * wind, "direction_std_deg": 5.0},
        "current": {"speed_mps": current, "to_deg": FROM_DEG - 180.0,
                    "speed_std_mps": 0.05 * current, "direction_std_deg": 3.0},
        "waves": {"mean_force_n": 0.0 if crossed else wave, "from_deg": FROM_DEG,
                  "oscillation_std_n": 0.0 if crossed else wave / 3.0}})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    a = ap.parse_args()
    rows = []
    for name, weather in WEATHER.items():
        vd = tomllib.loads((VESSELS / f"{name}.toml").read_text())
        model = Vessel.model_validate(vd).exactly_known()
        runs = [(off, crossed, seed) for off in OFFSETS_DEG for crossed in (False, True)
                for seed in range(a.seeds)]
        logs = ww.simulate_many([scenario(vd, weather, *r) for r in runs])
        for (_off, crossed, _seed), log in zip(runs, logs, strict=True):
            t = log["time_s"].to_numpy()
            sharp = log["true_weather_from_10s_deg"].to_numpy()
            mean60 = log["true_weather_from_deg"].to_numpy()
            force = log["true_weather_force_n"].to_numpy()
            after = t >= bench.TURN_TIME_S
            before = (t >= 60.0) & (t < bench.TURN_TIME_S)
            spread = np.abs(circular_error_deg(sharp, mean60))[after]
            for method, r in estimate(log.without_truth(), model,
                                      methods=["kalman", "kalman-ned"]).items():
                r.truth_from_deg = mean60
                m = bench.cell_metrics(r, None, bench.TURN_TIME_S, sharp)
                err60 = np.abs(circular_error_deg(r.weather_from_deg, mean60))[after]
                rows.append({"boat": name, "weather": "crossed" if crossed else "aligned",
                             "method": method, "settle_s": m["turn_settle_10_s"],
                             "p95_deg": m["turn_p95_error_deg"],
                             "err60_deg": float(np.nanmedian(err60)),
                             "truth_within": float(np.mean(spread <= 10.0)),
                             "force_after": float(np.mean(force[after & (t >= 210.0)])
                                                  / np.mean(force[before]))})
    d = pd.DataFrame(rows)
    g = d.groupby(["boat", "weather", "method"], sort=False)
    out = pd.DataFrame({
        "runs": g.size(),
        "settled <= 30 s": g["settle_s"].apply(lambda x: np.mean(x <= 30.0)),
        "p95 <= 15 deg": g["p95_deg"].apply(lambda x: np.mean(x <= 15.0)),
        "p95 median [deg]": g["p95_deg"].median(),
        "vs 60 s truth, median [deg]": g["err60_deg"].median(),
        "sharp truth within 10 deg of 60 s": g["truth_within"].median(),
        "force after / before": g["force_after"].median()})
    print(out.round(2).to_string())


if __name__ == "__main__":
    main()
