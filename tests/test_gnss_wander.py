"""A GNSS that wanders by metres over minutes, as an ordinary receiver does (docs/estimators.md,
*A position fix that wanders*; scripts/tune_fix_wander.py)."""

from __future__ import annotations

import numpy as np

import windward as ww
from windward.config import load_scenario
from windward.estimate import circular_error_deg

VESSEL = ww.load_vessel("thesis-30ft").exactly_known()


def _hold_with_receiver(scenario: str, seed: int, std_m: float, time_s: float) -> ww.Log:
    sc = load_scenario(scenario)
    receiver = {"noise_std_m": std_m, "time_constant_s": time_s}
    return ww.simulate(sc.with_changes(seed=seed, sensors=sc.sensors.model_dump()
                                       | {"gnss_position": receiver}))


def test_kalman_takes_a_wandering_fix_for_a_wandering_fix_not_for_motion():
    # the thesis boat holding station with a receiver whose error wanders 2 m over 60 s (the
    # simulator's default is 0.3 m over 30 s; the filters take a fix as 0.5 m, white). The
    # fixes' weight now follows what their innovations show: before, the wander was taken
    # for motion and the motion for force, and kalman was 2.4-9.6 deg off (median 6.1, the
    # truth within 1 sigma 32 % of the time); measured now 0.7-6.0 deg (median 1.9, 67 %;
    # 72 % since the wander's term widened the published sigma)
    medians, within = [], []
    for scenario in ("thesis-away", "thesis-facing"):
        for seed in range(10, 16):
            log = _hold_with_receiver(scenario, seed, 2.0, 60.0)
            res = ww.estimate(log, VESSEL, methods=["kalman"])["kalman"].to_pandas()
            late = log["time_s"].to_numpy() > 100.0
            err = np.abs(circular_error_deg(res["weather_from_deg"].to_numpy(),
                                            log["true_weather_from_deg"].to_numpy()))[late]
            medians.append(float(np.median(err)))
            within.append(float(np.mean(err < res["sigma_deg"].to_numpy()[late])))
    assert np.median(medians) < 3.0, medians
    assert np.mean(within) > 0.5, within


def test_a_fix_that_jumps_for_twenty_seconds_does_not_throw_the_estimate():
    # multipath: the fix jumps 8 m north for 20 s and back. Before, the filters took the jump
    # for motion and force (benchmarks/gnss_errors.py, the p95 error after 100 s of the four
    # built-in holds, 4 seeds: median 25.6 deg, worst 37.5); the jump's innovations now
    # widen the fixes until it is over (2.3, worst 4.6). Measured on these 12 runs: p95
    # 1.8-6.2 deg
    p95s = []
    for scenario in ("thesis-away", "thesis-facing"):
        for seed in range(10, 16):
            log = ww.simulate(load_scenario(scenario).with_changes(seed=seed))
            frame = log.frame.copy()
            t = frame["time_s"].to_numpy()
            frame.loc[(t >= 150.0) & (t < 170.0), "north_m"] += 8.0
            res = ww.estimate(frame, VESSEL, methods=["kalman"])["kalman"].to_pandas()
            err = np.abs(circular_error_deg(res["weather_from_deg"].to_numpy(),
                                            frame["true_weather_from_deg"].to_numpy()))
            p95s.append(float(np.percentile(err[t > 100.0], 95)))
    assert max(p95s) < 10.0, p95s


def _within_1sigma(hold: str, vessel: ww.Vessel, seed: int, receiver, wander_sigma):
    """kalman's share of samples after 100 s within ±1σ, and its σ, on one hold with the
    receiver (None: the simulator's default), the σ's wander term at ``wander_sigma`` (None:
    the default, FIX_WANDER_SIGMA_PER_S)."""
    import json

    from windward import _core
    from windward.estimate import LogCheck, _method_config, core_columns

    sc = load_scenario(hold).with_changes(seed=seed)
    if receiver is not None:
        sc = sc.with_changes(sensors=sc.sensors.model_dump() | {"gnss_position": {
            "noise_std_m": receiver[0], "time_constant_s": receiver[1]}})
    frame = ww.simulate(sc).frame
    cfg = _method_config("kalman", vessel, None, None)
    if wander_sigma is not None:
        cfg["kalman"] = {"fix_wander_sigma_per_s": wander_sigma}
    r = _core.Estimator(json.dumps(cfg), vessel.to_core_json()).run(
        core_columns(frame, vessel, LogCheck(), None))
    late = frame["time_s"].to_numpy() > 100.0
    err = np.abs(circular_error_deg(np.degrees(r["weather_from_rad"]),
                                    frame["true_weather_from_deg"].to_numpy()))[late]
    sigma = np.degrees(r["sigma_rad"])[late]
    return float(np.mean(err < sigma)), sigma


def test_a_wandering_fix_widens_sigma_towards_the_errors_it_causes_and_a_good_one_does_not():
    # the four built-in holds on seeds 10-12 (scripts/tune_fix_wander_sigma.py chose the
    # factor on 100-107), receivers wandering 2 m over 60 s and 5 m over 120 s: what the
    # widened fixes still pass on of the wander is correlated over a minute and the filter
    # takes it as white, so its σ was too narrow (measured: the truth within ±1σ 0.56 and
    # 0.59 of the time); with the wander's term in the published σ, 0.61 and 0.83. With the
    # simulator's default receiver (0.3 m, within the sensor's 0.5 m) σ is the same to the
    # last bit
    holds = {"thesis-away": "thesis-30ft", "thesis-facing": "thesis-30ft",
             "cruiser-hold": "cruiser-50ft", "supply-hold": "supply"}
    with_term, without = [], []
    for hold, name in holds.items():
        vessel = ww.load_vessel(name).exactly_known()
        for seed in (10, 11, 12):
            for receiver in ((2.0, 60.0), (5.0, 120.0)):
                with_term.append(_within_1sigma(hold, vessel, seed, receiver, None)[0])
                without.append(_within_1sigma(hold, vessel, seed, receiver, 0.0)[0])
            _, s_default = _within_1sigma(hold, vessel, seed, None, None)
            _, s_off = _within_1sigma(hold, vessel, seed, None, 0.0)
            np.testing.assert_array_equal(s_default, s_off)
    assert np.mean(with_term) > 0.65, with_term
    assert np.mean(with_term) > np.mean(without) + 0.08, (with_term, without)
    assert min(w - wo for w, wo in zip(with_term, without, strict=True)) >= 0.0
