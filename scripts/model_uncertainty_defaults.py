"""How the default thrust-map uncertainty was chosen (docs/vessels.md, "Uncertainty").

For candidate 1-sigma gain shares it prints, for kalman:
* the issue's held-out case (the thesis boat described with gains 20 % high and 15 % low,
  reverse factors 0.72 and 0.5, idle thrusts and damping 25-30 % off, 70 deg off light
  weather; seeds 1-5): the error, the sigma, the share of samples marked ok, and the share
  that say ok while beyond 3 sigma;
* the benchmark's perturbed row (the full ``windward bench``, about 40 s a candidate): the
  ±1σ coverage.
The other parts of the rule (reverse factor 20 %, idle thrusts 30 %, angle 2 deg) are
engineering judgement, held fixed here. Choice: the smallest gain share for which the
held-out case is no longer marked ok and the perturbed coverage stays within 68 ± 10 %
(0.15; 0.10 left the held-out case "ok" on most samples at 2.8 sigma).

    python scripts/model_uncertainty_defaults.py --gains 0.10 0.15 0.20
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_model_uncertainty import _held_out_boat, _light_weather  # noqa: E402

import windward as ww  # noqa: E402
from windward.estimate import circular_error_deg  # noqa: E402


def with_gain_sigma(v: ww.Vessel, gain_rel: float) -> ww.Vessel:
    d = v.model_dump(mode="python")
    for t in d["thrusters"]:
        t["uncertainty"] = {"gain_rel": gain_rel}
    return ww.load_vessel(d)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", type=float, nargs="+", default=[0.10, 0.15, 0.20])
    a = ap.parse_args()
    logs = [ww.simulate(_light_weather(seed)) for seed in (1, 2, 3, 4, 5)]
    print(f"{'gain σ':>7} {'err':>6} {'σ':>6} {'ok':>6} {'ok>3σ':>6} {'bench cover':>12}")
    for g in a.gains:
        wrong = with_gain_sigma(_held_out_boat(), g)
        rows = []
        for log in logs:
            truth = log["true_weather_from_deg"].to_numpy()
            r = ww.estimate(log.without_truth(), wrong, methods=["kalman"])["kalman"]
            err = np.abs(circular_error_deg(r.weather_from_deg, truth))
            ok = np.asarray(r.status == "ok")
            half = len(err) // 2
            rows.append((np.median(err[half:]), np.median(r.sigma_deg[half:]), ok.mean(),
                         np.mean(ok & (err > 3 * r.sigma_deg))))
        m = np.median(np.array(rows), axis=0)
        cover = bench_cover(g)
        print(f"{g:>7.2f} {m[0]:>6.1f} {m[1]:>6.1f} {m[2]:>6.2f} {m[3]:>6.2f} {cover:>12.2f}")


def bench_cover(gain_rel: float) -> float:
    """The full bench's perturbed kalman coverage with this gain share as the default (a
    thruster without an uncertainty table takes the default rule at ``to_core``)."""
    import windward.bench as bench
    import windward.config as cfg

    rule = cfg.ThrusterUncertainty
    cfg.ThrusterUncertainty = lambda: rule(gain_rel=gain_rel)  # the default for the run
    try:
        table = bench.run_bench(Path(tempfile.mkdtemp()))
    finally:
        cfg.ThrusterUncertainty = rule
    sub = table[(table["model"] == "perturbed") & (table["method"] == "kalman")
                & ~table["change"]]
    return float(sub["coverage_1sigma"].mean())


if __name__ == "__main__":
    main()
