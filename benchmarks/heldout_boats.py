"""windward on boats unlike the presets (tests/data/vessels): a 7 m RIB with one outboard and
a bow thruster, a 15 m yacht with twin shafts and bow and stern thrusters, a 40 m ferry with
four azimuths. Each holds station 60° off moderate weather (wind, current and waves from one
side, sized to the boat) for 300 s, over ``--seeds`` seeds, with a fixed heading, with the
Kalman filter's force fed forward, with the true force fed forward (the reference: the
simulator's own, over 60 s) and with the weather-optimal heading.

Prints per boat (medians over the seeds): kalman's median error on its exact model after
60 s; the advice's predicted summed-thrust saving (the last 150 s of the fixed run) beside
what the weather-optimal run then saved (its last 150 s against the fixed run's); the 95 %
hold radius after 60 s of the fixed run, and those of the other three runs as ratios to it
seed by seed (the hold radius scatters by a factor of 2 from seed to seed, its ratio on one
seed much less); the lumped force the weather-optimal boat holds against the fixed one's.
Nothing here is tuned on these numbers.
Run: ``python benchmarks/heldout_boats.py [--seeds 10]``; recorded in docs/live.md.
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

import windward as ww
from windward.estimate import circular_error_deg

VESSELS = Path(__file__).resolve().parents[1] / "tests/data/vessels"
#: per boat: wind m/s, current m/s, mean wave drift force N (its oscillation a third)
WEATHER = {"rib-7m": (5.0, 0.2, 40.0), "yacht-15m": (8.0, 0.2, 300.0),
           "ferry-40m": (10.0, 0.4, 3000.0)}
FROM_DEG, OFF_DEG = 200.0, 60.0


def scenario(vessel: dict, weather: tuple[float, float, float], seed: int,
             controller: dict) -> ww.Scenario:
    wind, current, wave = weather
    h = FROM_DEG - OFF_DEG
    return ww.load_scenario({
        "name": f"{vessel['name']}-heldout", "vessel": vessel, "duration_s": 300.0,
        "seed": seed, "initial": {"heading_deg": h}, "controller": controller,
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h}],
        "wind": {"speed_mps": wind, "from_deg": FROM_DEG, "gust_std_mps": 0.15 * wind},
        "current": {"speed_mps": current, "to_deg": FROM_DEG - 180.0},
        "waves": {"mean_force_n": wave, "from_deg": FROM_DEG, "oscillation_std_n": wave / 3}})


def tail(log: ww.Log, col: str, after_s: float) -> np.ndarray:
    return log[col].to_numpy()[log["time_s"].to_numpy() >= after_s]


def summed_thrust_n(log: ww.Log, after_s: float) -> float:
    cols = [c for c in log.columns if c.startswith("true_") and c.endswith("_thrust_n")]
    k = log["time_s"].to_numpy() >= after_s
    return float(log.frame.loc[k, cols].abs().sum(axis=1).mean())


def hold_p95_m(log: ww.Log) -> float:
    return float(np.percentile(np.hypot(tail(log, "true_north_m", 60.0),
                                        tail(log, "true_east_m", 60.0)), 95))


def main(seeds: int) -> None:
    print(f"{'boat':<11}{'error':>7}{'saving: said':>14}{'made':>7}{'hold p95 fixed':>16}"
          f"{'ff /fixed':>11}{'exact ff':>10}{'w-opt':>7}{'force w-opt/fixed':>19}")
    for name, weather in WEATHER.items():
        vessel = tomllib.loads((VESSELS / f"{name}.toml").read_text())
        rows = []
        for seed in range(seeds):
            fixed = ww.simulate(scenario(vessel, weather, seed, {}))
            ff = ww.simulate(scenario(vessel, weather, seed, {"feed_forward": "kalman"}))
            exact = ww.simulate(scenario(vessel, weather, seed, {
                "feed_forward": "kalman", "feed_forward_exact": True,
                "feed_forward_exact_smoothing_s": 60.0}))
            opt = ww.simulate(scenario(vessel, weather, seed,
                                       {"heading_mode": "weather-optimal"}))
            r = ww.estimate(fixed.without_truth(), ww.load_vessel(vessel),
                            methods=["kalman"])["kalman"]
            t = r.time_s
            err = circular_error_deg(r.weather_from_deg[t >= 60.0],
                                     tail(fixed, "true_weather_from_deg", 60.0))
            said = np.nanmedian(r.extra["thrust_saving_pct"][t >= 150.0])
            made = 100.0 * (1.0 - summed_thrust_n(opt, 150.0) / summed_thrust_n(fixed, 150.0))
            force = (np.mean(tail(opt, "true_weather_force_n", 150.0))
                     / np.mean(tail(fixed, "true_weather_force_n", 150.0)))
            hold = hold_p95_m(fixed)
            rows.append([np.median(np.abs(err)), said, made, hold, hold_p95_m(ff) / hold,
                         hold_p95_m(exact) / hold, hold_p95_m(opt) / hold, force])
        m = np.nanmedian(np.array(rows), axis=0)
        print(f"{name:<11}{m[0]:>6.1f}°{m[1]:>13.0f}%{m[2]:>6.0f}%{m[3]:>14.2f} m"
              f"{m[4]:>11.2f}{m[5]:>10.2f}{m[6]:>7.2f}{m[7]:>19.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=10)
    main(ap.parse_args().seeds)
