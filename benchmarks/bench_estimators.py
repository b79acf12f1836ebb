"""Estimator accuracy, honesty of the uncertainty, and speed.

Accuracy and ±1σ coverage per method over the built-in thesis scenarios with other seeds
(the tests use the built-in seeds), and samples per second per method, batch and streaming.
Run: ``python benchmarks/bench_estimators.py`` (``--correlated``: the speed only, the vessel
carrying a correlation of all its thrust-map parameters, as a calibrated one does); record the
numbers in docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import windward as ww
from windward import _core
from windward.estimate import _method_config, core_columns, resolve_methods

SCENARIOS = ["thesis-facing", "thesis-away", "thesis-quarter-turn"]


def accuracy(seeds: list[int]) -> None:
    rows: dict[str, list[dict]] = {}
    for name in SCENARIOS:
        for seed in seeds:
            log = ww.simulate(ww.load_scenario(name).with_changes(seed=seed))
            for m, r in ww.estimate(log, "thesis-30ft").items():
                rows.setdefault(m, []).append(r.metrics())
    print(f"accuracy over {len(SCENARIOS)} thesis scenarios x seeds {seeds} (the simulator's "
          "vessel, with its default map uncertainty)")
    print(f"{'method':<22}{'median':>8}{'p95':>8}{'->22.5':>8}{'->10':>8}{'cover':>8}"
          f"{'worst med':>10}{'worst p95':>10}")
    for m, ms in rows.items():
        def g(k: str, ms: list[dict] = ms) -> np.ndarray:
            return np.array([x.get(k, np.nan) for x in ms])
        print(f"{m:<22}{np.median(g('median_error_deg')):>8.2f}"
              f"{np.median(g('p95_error_deg')):>8.2f}"
              f"{np.median(g('time_to_22_5_s')):>8.1f}{np.median(g('time_to_10_s')):>8.1f}"
              f"{np.mean(g('coverage_1sigma')):>8.2f}{np.max(g('median_error_deg')):>10.2f}"
              f"{np.max(g('p95_error_deg')):>10.2f}")


def correlated(v: ww.Vessel, r: float = 0.3) -> ww.Vessel:
    """The vessel with every pair of its thrusters' uncertain parameters correlated by ``r``
    (what a calibrated vessel carries: its cost, not its numbers)."""
    names = [f"{t.id}.{p}" for t in v.thrusters
             for p in ("gain", "reverse_factor", "idle_ahead", "idle_astern", "angle")]
    d = v.model_dump(mode="python")
    d["uncertainty_correlation"] = {
        "parameters": names,
        "matrix": [[1.0 if a == b else r for b in range(len(names))] for a in range(len(names))]}
    return ww.load_vessel(d)


def speed(hours: float, with_correlation: bool = False) -> None:
    scn = ww.load_scenario("thesis-facing").with_changes(duration_s=3600.0 * hours)
    log = ww.simulate(scn).without_truth()
    v = correlated(scn.vessel) if with_correlation else scn.vessel
    if with_correlation:
        print("\nthe vessel's thrusters' parameters all correlated ([uncertainty_correlation])")
    cols = core_columns(log, v)
    n = len(cols["time_s"])
    print(f"\nspeed over a {hours:g} h 10 Hz log ({n} samples), best of 3")
    print(f"{'method':<22}{'batch [M samples/s]':>21}{'us/sample':>11}"
          f"{'streaming [us/sample]':>23}")
    total = 0.0
    for m in resolve_methods("all", v):
        cfg = json.dumps(_method_config(m, v, None, None))
        vj = v.to_core_json()
        best = min(_timed(lambda c=cfg, vj=vj: _core.estimate(c, vj, cols)) for _ in range(3))
        total += best
        est = _core.Estimator(cfg, v.to_core_json())
        k = min(n, 20000)
        samples = [{key: (float(cols[key][i]) if not isinstance(cols[key], list)
                          else [float(a[i]) for a in cols[key]]) for key in cols} for i in range(k)]
        t0 = time.perf_counter()
        for s in samples:
            est.update(s)
        stream = (time.perf_counter() - t0) / k
        print(f"{m:<22}{n / best / 1e6:>21.2f}{1e6 * best / n:>11.3f}{1e6 * stream:>23.2f}")
    print(f"all methods together, batch, each with its own model check: {total:.3f} s for "
          f"{hours:g} h of 10 Hz log")
    names = resolve_methods("all", v)
    best = min(_timed(lambda: ww.estimate(log, v, methods=names)) for _ in range(3))
    print(f"ww.estimate(all methods), one model check shared, columns converted: {best:.3f} s")


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103, 104, 105])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--correlated", action="store_true",
                    help="speed only, with every thrust-map parameter correlated")
    a = ap.parse_args()
    if not a.correlated:
        accuracy(a.seeds)
    speed(a.hours, a.correlated)
