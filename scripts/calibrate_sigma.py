"""Reruns the calibration of the methods' sigma factors (`SIGMA_SCALE` in baseline.rs,
passive_observer.rs and disturbance_velocity.rs; the environment Kalman filter's
`sigma_scale` has its own script, tune_kalman_environment.py).

Each factor multiplies the method's own covariance of its force, so that the truth lies
within +-1 sigma 68 % of the time on calibration runs: seeds 101-103 of the three thesis
scenarios with the exact model (the tests use other seeds). The direction's sigma grows in
proportion to the factor while the ellipse is small beside the force, so the factor that
gives 68 % is the current one times the 68th percentile of |error| / sigma. The script
prints, per method, the current factor, that percentile and the factor it implies:

    python scripts/calibrate_sigma.py > docs/calibrate_sigma.txt
"""

from __future__ import annotations

import numpy as np

import windward as ww
from windward.angles import signed_deg

SCENARIOS = ("thesis-facing", "thesis-away", "thesis-quarter-turn")
SEEDS = (101, 102, 103)
#: the factors in the core now (what the rerun is compared with)
CURRENT = {"baseline": 0.56, "passive-observer": 1.3, "disturbance-velocity": 1.4}


def main() -> None:
    vessel = ww.load_vessel("thesis-30ft").exactly_known()
    ratios: dict[str, list[np.ndarray]] = {m: [] for m in CURRENT}
    for name in SCENARIOS:
        for seed in SEEDS:
            log = ww.simulate(ww.load_scenario(name).with_changes(seed=seed))
            truth = log["true_weather_from_deg"].to_numpy()
            for m, r in ww.estimate(log.without_truth(), vessel, methods=list(CURRENT)).items():
                ok = np.flatnonzero(r.status != "converging")
                sel = slice(ok[0], None)
                e = np.abs(signed_deg(r.weather_from_deg[sel] - truth[sel]))
                s = r.sigma_deg[sel]
                good = np.isfinite(e) & np.isfinite(s) & (s > 0)
                ratios[m].append(e[good] / s[good])
    print(f"calibration runs: {', '.join(SCENARIOS)} x seeds {SEEDS}, exact model")
    print(f"{'method':<22}{'current':>9}{'coverage now':>14}{'p68 |e|/sigma':>15}"
          f"{'implied':>9}")
    for m, rs in ratios.items():
        r = np.concatenate(rs)
        p68 = float(np.percentile(r, 68.27))
        print(f"{m:<22}{CURRENT[m]:>9.2f}{np.mean(r <= 1.0):>14.2f}{p68:>15.2f}"
              f"{CURRENT[m] * p68:>9.2f}")


if __name__ == "__main__":
    main()
