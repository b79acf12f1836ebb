"""Chooses how much a wandering position fix widens the Kalman filters' published σ
(`FIX_WANDER_SIGMA_PER_S` in the core, `KalmanSettings::fix_wander_sigma_per_s`).

A receiver that wanders by metres over minutes is widened in the filters' measurement update
(`FIX_WANDER_FACTOR`, scripts/tune_fix_wander.py), but what the widened fixes still pass on
of the wander is correlated over a minute, and the filter takes it as white: with a receiver
wandering 2 m over 60 s the truth lay within ±1σ about half the time (0.50-0.54). The
published covariance now adds `(k D sqrt(e))^2` per NED axis, `e` the wander the fixes'
innovations show beyond the sensor's variance, `D` the hull's mean linear damping in surge
and sway (`ekf::Common::wander_force_var`): a position error drifting over minutes reads
as a velocity, which the damping turns into force. (Scaled by the mass instead, the
coverage of light and heavy boats lay far apart: docs/estimators.md.) The term is zero
while the fixes show no more than the sensor's noise, so the simulator's default receiver,
and the bench, are unchanged; and the estimate itself is unchanged (the term enters the
published σ and status only).

Cases: tune_fix_wander.py's, the four built-in holds on seeds 100-107 (not the bench's or
the tests'), the simulator's default receiver, one wandering 2 m over 60 s and one 5 m over
120 s, exact models. The metric: `kalman`'s share of samples after 100 s within ±1σ, its
mean over runs. The rule: the smallest k whose mean share over the two wandering receivers
reaches 0.68, the share a Gaussian error's 1σ holds (honest, not wider than needed).

    python scripts/tune_fix_wander_sigma.py > docs/tune_fix_wander_sigma.txt
"""

from __future__ import annotations

import warnings

import numpy as np
from tune_fix_wander import GNSS, HOLDS, SEEDS, scored_runs

KS = (0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.008, 0.012, 0.025)
TARGET = 0.68


def main() -> None:
    warnings.simplefilter("ignore")
    d = scored_runs("fix_wander_sigma_per_s", KS).rename(columns={"value": "k_per_s"})
    table = d.groupby(["gnss", "k_per_s"]).agg(
        median_deg=("median_deg", "median"), sigma_deg=("sigma_deg", "median"),
        within_1sigma=("within_1sigma", "mean"), ok=("ok", "mean")).reset_index()
    print(f"kalman, {len(SEEDS)} seeds x {len(HOLDS)} holds per case, exact models; median "
          "over runs of the median error and of the median sigma after 100 s, the mean ±1σ "
          "share and share ok")
    print(table.to_string(index=False, float_format="%.4g"))
    by_hold = d[d["gnss"] != "default (0.3 m, 30 s)"].groupby(["hold", "k_per_s"])[
        "within_1sigma"].mean().unstack()
    print("\n±1σ share of the wandering receivers by hold")
    print(by_hold.to_string(float_format="%.2f"))
    share = table.set_index(["gnss", "k_per_s"])["within_1sigma"]
    wandering = [g for g in GNSS if GNSS[g] is not None]
    score = {k: float(np.mean([share[(g, k)] for g in wandering])) for k in KS}
    print("\nmean ±1σ share of the wandering receivers: "
          + ", ".join(f"{k:g}: {score[k]:.3f}" for k in KS))
    reach = [k for k in KS if score[k] >= TARGET]
    choice = min(reach) if reach else max(KS)
    print(f"chosen: {choice:g} 1/s (the smallest reaching {TARGET})")


if __name__ == "__main__":
    main()
