"""How `windward calibrate`'s noise model was chosen: `calibrate.CORRELATION_S` (the time over
which the balance's windows count as one independent equation) and
`calibrate.NOISE_FLOOR_SHARE` (the least noise of the balance, as a share of the actuator
force a window carries).

    python scripts/tune_calibration_noise.py [--base-seeds 1000 2000 3000 4000]
        [--correlation-s 10 30 60 120] [--floor 0.01 0.02 0.04]

The calibration row of the bench on other seeds than the bench's (its seed 0 stays held
out): for each base seed, the bench's perturbed models of that seed (`perturb.UNMEASURED`),
each calibrated from the bench's sweep (`bench.sweep_scenario`, ±45° in 200 s) in each kind
of weather, on the three vessels that hold obliquely; then `kalman` with the calibrated
model on that weather's cells (12 headings to the weather x 2 seeds, `bench.scenario_of`).
For each setting of the grid it prints, over all cells: the median and the 90th percentile of
the cell medians (the row's targets: 2° and 5°), the mean ±1σ coverage, the share of samples
`ok`, and how many cells marked `ok` (most of their samples) have their `ok` estimates
beyond 3σ (median; `bench.honesty_table`; the honesty target: none).

The rule: among the settings with no `ok` cell marked beyond 3σ, the one with the smallest
median of cell medians over all base seeds replaces the current one only if it is at least
0.1° better there (less is within what the draws of the perturbed models and the seeds
move it) and its p90 is no worse by more than 0.5°; otherwise the current setting stands.
A candidate is then run against the current setting on the held-out bench seed
(`--base-seeds 0 --correlation-s <current> <candidate> --floor <floor>`) and adopted only if
its median is no worse there either. Both outputs are kept in docs/tune_calibration_noise.txt.
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import time

import numpy as np

from windward import bench
from windward.config import load_vessel
from windward.identify import calibrate
from windward.perturb import perturbed_vessel

VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
# the function `calibrate` shadows its module's name in windward.identify
calibrate_module = importlib.import_module("windward.identify.calibrate")


def cell_scores(model, logs) -> list[dict]:
    return [{"median": m["median_error_deg"], "cover": m.get("coverage_1sigma", np.nan),
             "ok": m.get("ok_share", np.nan),
             "ok_over_sigma": m.get("ok_error_over_sigma", np.nan)}
            for m in bench.kalman_cell_metrics(model, logs)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--base-seeds", type=int, nargs="+", default=[1000, 2000, 3000, 4000])
    ap.add_argument("--correlation-s", type=float, nargs="+", default=[10, 30, 60, 120])
    ap.add_argument("--floor", type=float, nargs="+", default=[0.01, 0.02, 0.04])
    a = ap.parse_args()
    cases = []  # (base seed, vessel, weather, perturbed model, sweep, cell logs)
    for base in a.base_seeds:
        rng = np.random.default_rng([base, 99])  # the bench's own draw for that seed
        perturbed = {v: perturbed_vessel(load_vessel(v), rng) for v in sorted(bench.NOMINAL)}
        for v in VESSELS:
            for k in bench.WEATHER_KINDS:
                sweep, logs = bench.calibration_case(v, k, base)
                cases.append((base, v, k, perturbed[v], sweep.without_truth(), logs))
    print(f"{len(cases)} calibrations per setting, {sum(len(c[5]) for c in cases)} cells; "
          f"base seeds {a.base_seeds}")
    print(f"{'corr_s':>7}{'floor':>7}{'seed':>6}{'median':>8}{'p90':>7}{'cover':>7}{'ok':>6}"
          f"{'ok>3sig':>8}{'s':>6}")
    saved = (calibrate_module.CORRELATION_S, calibrate_module.NOISE_FLOOR_SHARE)
    rows = []
    try:
        for corr, floor in itertools.product(a.correlation_s, a.floor):
            calibrate_module.CORRELATION_S, calibrate_module.NOISE_FLOOR_SHARE = corr, floor
            per_seed: dict[int, list[dict]] = {}
            t0 = time.perf_counter()
            for base, _v, _k, model, sweep, logs in cases:
                cal = calibrate(sweep, model).vessel
                per_seed.setdefault(base, []).extend(cell_scores(cal, logs))
            secs = time.perf_counter() - t0
            for base, sc in [*per_seed.items(), ("all", sum(per_seed.values(), []))]:
                med = np.array([s["median"] for s in sc])
                # the bench's honesty rule (`bench.honesty_table`): a cell marked ok (most
                # of its samples say so) whose ok estimates are beyond 3 sigma (median)
                beyond = int(sum(s["ok"] >= 0.5 and s["ok_over_sigma"] > 3.0 for s in sc))
                row = {"corr": corr, "floor": floor, "seed": base,
                       "median": float(np.median(med)), "p90": float(np.quantile(med, 0.9)),
                       "cover": float(np.nanmean([s["cover"] for s in sc])),
                       "ok": float(np.nanmean([s["ok"] for s in sc])), "beyond": beyond}
                rows.append(row)
                print(f"{corr:7g}{floor:7g}{base!s:>6}{row['median']:8.2f}{row['p90']:7.2f}"
                      f"{row['cover']:7.2f}{row['ok']:6.2f}{beyond:8d}"
                      f"{secs if base == 'all' else 0:6.0f}", flush=True)
    finally:
        calibrate_module.CORRELATION_S, calibrate_module.NOISE_FLOOR_SHARE = saved
    allrows = [r for r in rows if r["seed"] == "all"]
    honest = [r for r in allrows if r["beyond"] == 0]
    now = [r for r in allrows if (r["corr"], r["floor"]) == saved]
    if not honest:
        print("\nno setting without an ok cell beyond 3 sigma")
        return
    best = min(honest, key=lambda r: r["median"])
    if now and not (best["median"] <= now[0]["median"] - 0.1
                    and best["p90"] <= now[0]["p90"] + 0.5):
        print(f"\nthe current setting stands: CORRELATION_S = {saved[0]:g}, NOISE_FLOOR_SHARE = "
              f"{saved[1]:g} (median {now[0]['median']:.2f}, p90 {now[0]['p90']:.2f}; the best "
              f"median, {best['median']:.2f} at {best['corr']:g} s and {best['floor']:g}, p90 "
              f"{best['p90']:.2f}, is not 0.1 deg better)")
    else:
        print(f"\ncandidate: CORRELATION_S = {best['corr']:g}, NOISE_FLOOR_SHARE = "
              f"{best['floor']:g} (median {best['median']:.2f}, p90 {best['p90']:.2f}; now "
              f"{saved[0]:g} and {saved[1]:g}, median {now[0]['median']:.2f}, p90 "
              f"{now[0]['p90']:.2f}); check it on the held-out seed (--base-seeds 0) before "
              f"adopting it")


if __name__ == "__main__":
    main()
