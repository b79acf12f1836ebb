"""What the hull's wave drift coefficient (`wave_drift_abeam_ratio`) gains through a turn of
the boat in waves.

    python benchmarks/wave_drift_turns.py [--seeds 4] [--ratio 3] [--told 1]

Each preset that turns freely (thesis-30ft, cruiser-50ft, supply) is given a hull that
feels the waves' drift `--ratio` times more abeam than head-on (a long, slender hull; the
presets themselves have 1). It holds station in seas that dominate the weather: wave drift
of the size of the preset's whole nominal force, from 45°, 135°, 225° or 315° off the bow,
with a light current and wind (0.3 of nominal) from the same side, and turns by 90° at
150 s (300 s in all). The lumped force then turns and grows or shrinks with the hull. Scored
as the bench scores its turns, against the sharp truth (`true_weather_from_10s_deg`): the
share of runs settled within 10° in ≤ 30 s of the turn command, the share with p95 ≤ 15° in
the 120 s after it, the median of those p95s, and the median error against the 60 s truth
between 60 s and the turn. Models: the truth (told the ratio) and the same model told
`--told` (1: the waves' force taken as a plain NED force, as before the ratio existed; with
`--ratio 1 --told 3`, what a wrong guess of the hull's ratio costs), each with
`kalman` (its residual NED force is the wave drift state) and `kalman-ned` (a NED bias,
blind to the hull's angle either way). Nothing is tuned on these numbers; they are in
docs/estimators.md.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

import windward as ww
from windward import bench
from windward.estimate import circular_error_deg, estimate

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
OFFSETS_DEG = (45.0, 135.0, 225.0, 315.0)
FROM_DEG = 200.0
TURN_DEG = 90.0


def wave_force_n(vessel: str) -> float:
    """Wave drift of the size of the preset's nominal lumped force (aligned weather)."""
    cur, wind, _wave = bench.NOMINAL[vessel]
    v = ww.load_vessel(vessel)
    d = v.to_core()["damping"]
    w = v.windage
    # head-on current and wind on the hull at rest: quadratic damping and windage
    current_n = (d["surge_quadratic_ahead"] * cur + d["linear"][0][0]) * cur
    wind_n = 0.5 * 1.225 * w.c_x * w.frontal_area_m2 * wind ** 2
    return float(current_n + wind_n)


def scenario(vessel: dict, name: str, off_deg: float, seed: int) -> ww.Scenario:
    cur, wind, _ = bench.NOMINAL[name]
    wave = wave_force_n(name)
    h = FROM_DEG - off_deg
    return ww.load_scenario({
        "name": f"{name}-waves-turn", "vessel": vessel, "duration_s": 300.0, "seed": seed,
        "initial": {"heading_deg": h}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
                      {"time_s": bench.TURN_TIME_S, "heading_deg": h + TURN_DEG}],
        "wind": {"speed_mps": 0.3 * wind, "from_deg": FROM_DEG,
                 "gust_std_mps": 0.05 * wind, "direction_std_deg": 5.0},
        "current": {"speed_mps": 0.3 * cur, "to_deg": FROM_DEG - 180.0,
                    "speed_std_mps": 0.015 * cur, "direction_std_deg": 3.0},
        "waves": {"mean_force_n": wave, "from_deg": FROM_DEG, "oscillation_std_n": 0.4 * wave,
                  "slow_std_n_per_sqrt_s": 0.01 * wave, "slow_bound_n": 0.5 * wave}})


def runs(seeds: list[int], ratio: float, told: float = 1.0) -> pd.DataFrame:
    rows = []
    for name in VESSELS:
        truth = ww.load_vessel(name).model_copy(update={"wave_drift_abeam_ratio": ratio})
        vd = truth.model_dump(mode="json")
        cases = [(off, seed) for off in OFFSETS_DEG for seed in seeds]
        logs = ww.simulate_many([scenario(vd, name, off, 7919 * seed + int(off))
                                 for off, seed in cases])
        models = {"told the ratio": truth.exactly_known(),
                  f"told {told:g}": truth.model_copy(update={"wave_drift_abeam_ratio": told})
                  .exactly_known()}
        for log in logs:
            t = log["time_s"].to_numpy()
            sharp = log["true_weather_from_10s_deg"].to_numpy()
            mean60 = log["true_weather_from_deg"].to_numpy()
            before = (t >= 60.0) & (t < bench.TURN_TIME_S)
            turn = np.abs(circular_error_deg(sharp[t >= bench.TURN_TIME_S][-1],
                                             sharp[before][-1]))
            for model_name, model in models.items():
                for method, r in estimate(log.without_truth(), model,
                                          methods=["kalman", "kalman-ned"]).items():
                    r.truth_from_deg = mean60
                    m = bench.cell_metrics(r, None, bench.TURN_TIME_S, sharp)
                    e = np.abs(circular_error_deg(r.weather_from_deg, mean60))[before]
                    rows.append({"vessel": name, "model": model_name, "method": method,
                                 "settle_s": m["turn_settle_10_s"],
                                 "p95_deg": m["turn_p95_error_deg"],
                                 "steady_deg": float(np.nanmedian(e)),
                                 "truth_turn_deg": float(turn)})
    return pd.DataFrame(rows)


def summary(d: pd.DataFrame) -> pd.DataFrame:
    g = d.groupby(["vessel", "method", "model"], sort=False)
    return pd.DataFrame({
        "runs": g.size(),
        "settled <= 30 s": g["settle_s"].apply(lambda x: np.mean(x <= 30.0)),
        "p95 <= 15 deg": g["p95_deg"].apply(lambda x: np.mean(x <= 15.0)),
        "p95 median [deg]": g["p95_deg"].median(),
        "before the turn, median [deg]": g["steady_deg"].median(),
        "truth turns [deg]": g["truth_turn_deg"].median()})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--ratio", type=float, default=3.0)
    ap.add_argument("--told", type=float, default=1.0)
    a = ap.parse_args()
    print(f"wave drift {a.ratio:g} times more abeam; {len(OFFSETS_DEG)} offsets x {a.seeds} "
          "seeds per vessel")
    print(summary(runs(list(range(a.seeds)), a.ratio, a.told)).round(2).to_string())


if __name__ == "__main__":
    main()
