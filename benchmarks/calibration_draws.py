"""The bench's calibration row over several draws of the perturbed model.

The bench (``windward bench``) scores one perturbation draw (``[seed, 99]``). A change to
``windward calibrate`` is judged here over ``--draws`` draws: each vessel's perturbed model
(every vessel but the otter) calibrated from the bench's own 200 s sweep in each kind of
weather, then ``kalman`` scored on that weather's steady cells of seed 0 (12 headings).
Prints per vessel and weather the median cell median, and over all cells the median, the
90th percentile, the share beyond 30°, the ±1σ coverage, the median σ, the share of cells
mostly `ok` (and how many of them are beyond 3σ) and the calibration time.
With ``--idle-angle`` each perturbed model is further wrong where the bench's rule leaves it
right: each linear map's idle thrusts by ±30 % and each movable drive's angle offset by ±2°
(uniform; the default uncertainty rule's σs as the spread, as the rule does for the gains),
and the perturbed models are scored beside the calibrated ones.
Run: ``python benchmarks/calibration_draws.py [--draws 3] [--idle-angle]``; record it in
docs/identification.md when calibration changes.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_scenario, load_vessel
from windward.estimate import estimate
from windward.perturb import perturbed_vessel
from windward.sim import simulate_many

VESSELS = ("cruiser-50ft", "supply", "thesis-30ft")


def with_idle_and_angle_errors(v, rng: np.random.Generator):
    """The vessel with each linear map's idle thrusts off by up to ±30 % and each movable
    drive's angle offset by up to ±2° (uniform, in the thrusters' order)."""
    d = v.model_dump(mode="python")
    for t in d["thrusters"]:
        if t["map"]["kind"] == "linear":
            t["map"]["idle_ahead_n"] *= float(rng.uniform(0.7, 1.3))
            t["map"]["idle_astern_n"] *= float(rng.uniform(0.7, 1.3))
        if t["mount"]["kind"] != "fixed":
            t["angle_offset_deg"] = float(rng.uniform(-2.0, 2.0))
    return load_vessel(d)


def summary(df: pd.DataFrame, what: str) -> None:
    e = df.median_error_deg
    print(f"{what}: {len(df)} cells, median {e.median():.2f}°, p90 {e.quantile(0.9):.2f}°, "
          f"beyond 30° {100 * (e > 30).mean():.1f} %, coverage {df.coverage.median():.2f}, "
          f"median sigma {df.sigma_deg.median():.1f}°, cells mostly ok "
          f"{100 * (df.ok_share > 0.5).mean():.0f} %, of them beyond 3σ: {int(df.dishonest.sum())}")


def main(draws: int, seed: int, idle_angle: bool = False) -> None:
    nominal = {v: load_vessel(v) for v in bench.NOMINAL}
    cells = [c for c in bench.matrix(False, 1) if c.vessel in VESSELS and not c.turn_deg
             and not c.change]
    logs = simulate_many([load_scenario(bench.scenario_of(c, seed)) for c in cells])
    rows = []
    for draw in range(draws):
        rng = np.random.default_rng([draw, 99])  # the bench's rule, draw by draw
        pert = {v: perturbed_vessel(nominal[v], rng) for v in bench.NOMINAL}
        if idle_angle:
            more = np.random.default_rng([draw, 98])
            pert = {v: with_idle_and_angle_errors(pert[v], more) for v in bench.NOMINAL}
        calib = bench.calibrated_models(list(VESSELS), pert, list(bench.WEATHER_KINDS), seed)

        def score(i: int, calib=calib, draw=draw, pert=pert, kind="calibrated") -> dict:
            c, lg = cells[i], logs[i]
            model, _, secs = calib[(c.vessel, c.weather)]
            if kind == "perturbed":
                model, secs = pert[c.vessel], 0.0
            r = estimate(lg.without_truth(), model, methods=["kalman"])["kalman"]
            r.truth_from_deg = lg["true_weather_from_deg"].to_numpy()
            m = bench.cell_metrics(r, None, None, lg["true_weather_from_10s_deg"].to_numpy())
            half = len(r.sigma_deg) // 2
            return {"draw": draw, "model": kind, "vessel": c.vessel, "weather": c.weather,
                    "median_error_deg": m["median_error_deg"],
                    "sigma_deg": float(np.median(r.sigma_deg[half:])),
                    "coverage": m["coverage_1sigma"], "ok_share": m["ok_share"],
                    "dishonest": m["ok_share"] > 0.5 and m["ok_error_over_sigma"] > 3,
                    "calibrate_s": secs}

        with ThreadPoolExecutor() as pool:
            rows += list(pool.map(score, range(len(cells))))
            if idle_angle:
                rows += list(pool.map(lambda i, s=score: s(i, kind="perturbed"),
                                      range(len(cells))))
    df = pd.DataFrame(rows)
    calibrated = df[df.model == "calibrated"]
    print(calibrated.pivot_table(index=["vessel", "weather"], columns="draw",
                                 values="median_error_deg", aggfunc="median").round(1).to_string())
    if idle_angle:
        summary(df[df.model == "perturbed"], "\nperturbed (idle thrusts and angle offsets too)")
    summary(calibrated, f"\ncalibrated, {draws} draws")
    df = calibrated
    print(f"median sigma outside light weather "
          f"{df[df.weather != 'light'].sigma_deg.median():.1f}°; calibration "
          f"{df.calibrate_s.median():.1f} s median ({df.calibrate_s.max():.1f} s max)")
    for d, g in df.groupby("draw"):
        print(f"draw {d}: median {g.median_error_deg.median():.2f}°, "
              f"p90 {g.median_error_deg.quantile(0.9):.2f}°")
    light = df[df.weather == "light"].median_error_deg
    rest = df[df.weather != "light"].median_error_deg
    print(f"light cells: median {light.median():.2f}°; the others: median "
          f"{rest.median():.2f}°, p90 {rest.quantile(0.9):.2f}°")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--idle-angle", action="store_true",
                    help="the perturbed models' idle thrusts and angle offsets wrong as well")
    a = ap.parse_args()
    main(a.draws, a.seed, a.idle_angle)
