"""The estimator in the simulator's loop and the feed-forward of its force (issue 12, parts
1 and 2): the in-loop estimate is the offline one, a right estimate tightens the hold while
the integral winds up and costs nothing after a change of the weather, and a wrong one
(90 deg off) does not destabilise it."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.errors import ConfigError


def calibrated_boat() -> dict:
    """The thesis boat as a calibrated one knows itself: 3 % on each drive's gain, 5 % on the
    reverse factor, 30 N on the idle thrusts, 0.5 deg on the steering (the in-loop estimator
    is told this uncertainty; the simulator's boat is the preset)."""
    d = ww.load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    for t in d["thrusters"]:
        t["uncertainty"] = {"gain_rel": 0.03, "reverse_factor_rel": 0.05, "idle_ahead_n": 30.0,
                            "idle_astern_n": 30.0, "angle_deg": 0.5}
    return d


def scenario(seed: int, ff: str | None = None, error_deg: float = 0.0,
             change: bool = True) -> ww.Scenario:
    """The calibrated thesis boat 60 deg off moderate weather that turns by 90 deg at 200 s."""
    ctrl: dict = {}
    if ff:
        ctrl = {"feed_forward": ff, "feed_forward_error_deg": error_deg}
    d = {"name": "ff", "vessel": calibrated_boat(), "duration_s": 400.0, "seed": seed,
         "initial": {"heading_deg": 0.0}, "controller": ctrl,
         "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 0.0}],
         "wind": {"speed_mps": 6.0, "from_deg": 60.0, "gust_std_mps": 0.8},
         "current": {"speed_mps": 0.35, "to_deg": 240.0},
         "waves": {"mean_force_n": 80.0, "from_deg": 60.0, "oscillation_std_n": 30.0}}
    if change:
        d["weather_change"] = {"time_s": 200.0, "turn_deg": 90.0}
    return ww.load_scenario(d)


def position_error_m(log: ww.Log, after_s: float = 0.0) -> np.ndarray:
    f = log.frame
    k = f["time_s"] >= after_s
    return np.hypot(f["true_north_m"][k], f["true_east_m"][k]).to_numpy()


def test_without_feed_forward_nothing_changes_and_no_est_columns_are_written():
    a = ww.simulate(scenario(1))
    assert not any(c.startswith(("est_", "ff_")) for c in a.columns)
    b = ww.simulate(scenario(1).with_changes(controller={"feed_forward": None}))
    assert a.frame.equals(b.frame)


def test_the_in_loop_estimate_is_the_offline_estimate_of_the_same_log():
    log = ww.simulate(scenario(2, ff="kalman"))
    off = ww.estimate(log.without_truth(), ww.load_vessel(calibrated_boat()),
                      methods=["kalman"])["kalman"]
    inloop = log["est_weather_from_deg"].to_numpy()
    ok = np.isfinite(off.weather_from_deg)
    assert np.array_equal(ok, np.isfinite(inloop))
    d = (inloop[ok] - off.weather_from_deg[ok] + 180.0) % 360.0 - 180.0
    assert np.abs(d).max() < 1e-9
    assert np.allclose(log["est_sigma_deg"].to_numpy()[ok], off.sigma_deg[ok], rtol=1e-12)
    assert np.array_equal(log["est_status"].to_numpy(), np.asarray(
        off.status.codes if hasattr(off.status, "codes") else off.status))
    # the gain rose once the estimate said ok (its sigma, some 20 deg here, holds it below 1)
    g = log["ff_gain"].to_numpy()
    assert g.min() >= 0.0 and g.max() <= 1.0 and np.median(g[1000:]) > 0.3


def test_the_in_loop_estimator_runs_on_its_own_model_of_the_boat():
    """With ``estimator_vessel`` (a description of the boat that is not the simulator's: here
    its gains 15 % low and 10 % high, its damping 20 % high) the in-loop estimate is the
    offline estimate of the log on that description, not on the simulator's boat; one whose
    thrusters do not match is refused in one line."""
    wrong = calibrated_boat()
    for t, k in zip(wrong["thrusters"], (0.85, 1.10), strict=True):
        t["map"]["gain_n"] *= k
    wrong["damping"] = {key: 1.2 * v for key, v in wrong["damping"].items()}
    wrong["name"] = "thesis-30ft-described"
    scn = scenario(2, ff="kalman").with_changes(estimator_vessel=wrong)
    log = ww.simulate(scn)
    boat = log.without_truth()
    own = ww.estimate(boat, ww.load_vessel(wrong), methods=["kalman"])["kalman"]
    true = ww.estimate(boat, ww.load_vessel(calibrated_boat()), methods=["kalman"])["kalman"]
    inloop = log["est_weather_from_deg"].to_numpy()
    ok = np.isfinite(own.weather_from_deg)
    assert np.array_equal(ok, np.isfinite(inloop))
    d = lambda a, b: (a - b + 180.0) % 360.0 - 180.0  # noqa: E731
    assert np.abs(d(inloop[ok], own.weather_from_deg[ok])).max() < 1e-9
    assert np.median(np.abs(d(inloop[ok], true.weather_from_deg[ok]))) > 1.0
    other = ww.load_vessel("otter").model_dump(mode="json", exclude_none=True)
    with pytest.raises(ConfigError, match="estimator_vessel.thrusters") as e:
        scenario(2, ff="kalman").with_changes(estimator_vessel=other)
    assert "\n" not in str(e.value)


def test_feed_forward_holds_tighter_while_the_integral_winds_up_and_no_worse_after_a_change():
    """Over five seeds (medians): the p95 distance from the setpoint from 60 s to the change
    at 200 s is smaller with the Kalman filter's force fed forward (the integral alone is
    still taking up the weather), and in the 120 s after the weather turns by 90 deg it is
    no more than 10 % larger (the estimate re-converges about as fast as the integral)."""
    before: dict = {None: [], "kalman": []}
    after: dict = {None: [], "kalman": []}
    for seed in range(11, 16):
        for ff in before:
            log = ww.simulate(scenario(seed, ff=ff))
            before[ff].append(float(np.percentile(position_error_m(log, 60.0)[:1400], 95)))
            after[ff].append(float(np.percentile(position_error_m(log, 200.0)[:1200], 95)))
    assert np.median(before["kalman"]) < 0.95 * np.median(before[None]), before
    assert np.median(after["kalman"]) < 1.1 * np.median(after[None]), after


def test_a_90_deg_wrong_estimate_degrades_gracefully():
    """The fed-forward force turned 90 deg off (fault injection): the integral takes it
    up; the hold stays bounded, its p95 within 1.5 times the hold without feed-forward."""
    for seed in (21, 22, 23):
        base = position_error_m(ww.simulate(scenario(seed, change=False)), 60.0)
        wrong = position_error_m(ww.simulate(scenario(seed, ff="kalman", error_deg=90.0,
                                                      change=False)), 60.0)
        assert np.all(np.isfinite(wrong))
        assert np.percentile(wrong, 95) < 1.5 * np.percentile(base, 95), seed
        assert wrong.max() < 10.0, seed


def test_a_method_that_gives_no_force_is_refused_naming_the_field():
    with pytest.raises(ConfigError, match="feed_forward") as e:
        scenario(1, ff="baseline-gain-free")
    assert "\n" not in str(e.value)


def test_feed_forward_is_gated_by_the_status_and_shrunk_by_the_sigma():
    """The gain never rises while the estimate converges, never past the shrinkage
    exp(-sigma^2/2) of its sigma (the gain that leaves the least expected residual force),
    nor past half of that in model-doubt; it does engage."""
    log = ww.simulate(scenario(5, "kalman"))
    f = log.frame
    status = f["est_status"].to_numpy().astype(int)
    gain = f["ff_gain"].to_numpy()
    sigma = np.radians(f["est_sigma_deg"].to_numpy())
    rise = np.diff(gain, prepend=0.0) > 1e-12
    from windward import _core
    names = np.array(_core.STATUS_NAMES)[status]
    assert not np.any(rise & (names == "converging"))
    assert np.all(gain[: np.argmax(names != "converging")] == 0.0)
    assert np.all(gain[rise] <= np.exp(-0.5 * sigma[rise] ** 2) + 1e-9)
    # in doubt the gain does not rise past half (its rate step above that at most)
    doubt_rise = rise & (names == "model-doubt")
    assert np.all(gain[doubt_rise] <= 0.5 * np.exp(-0.5 * sigma[doubt_rise] ** 2) + 1e-9)
    assert gain.max() > 0.2  # it did engage


def test_no_feed_forward_of_a_force_too_small_to_have_a_direction():
    """In a calm (0.5 m/s of wind, no current, no waves) the estimate is unobservable by its
    force, not only by its sigma: nothing is fed forward, even with the sigma's ramp opened
    wide (its shrinkage alone would feed some 9 % of that force forward)."""
    d = scenario(6, "kalman", change=False).model_dump(mode="python")
    d.update(wind={"speed_mps": 0.5, "from_deg": 60.0}, current={"speed_mps": 0.0},
             waves={"mean_force_n": 0.0})
    d["controller"].update(feed_forward_full_below_deg=179.0, feed_forward_none_above_deg=180.0)
    f = ww.simulate(ww.load_scenario(d)).frame
    from windward import _core
    names = np.array(_core.STATUS_NAMES)[f["est_status"].to_numpy().astype(int)]
    assert np.mean(names == "unobservable") > 0.5
    assert f["ff_gain"].max() == 0.0


def test_the_live_bridge_has_no_path_that_commands_the_boat():
    """windward advises only (docs/live.md): every path it publishes is its own, under
    environment.windward or navigation.windward, and it sends no PUT request."""
    import inspect

    from windward import live

    est = {"weather_from_rad": 1.0, "sigma_rad": 0.1, "force_n": 300.0, "status": 1}
    delta = live.delta_of(est, False, True, saving_pct=40.0,
                          others={"baseline": dict(est)})
    paths = [v["path"] for u in delta["updates"] for v in u.get("values", [])]
    assert paths
    for p in paths:
        assert p.startswith(("environment.windward.", "navigation.windward.")), p
    source = inspect.getsource(live)
    # a Signal K PUT (a request to change a value, e.g. an autopilot's) carries "put" and a
    # requestId; the helm's paths (propulsion.*) are only subscribed to
    for command in ('"put"', "'put'", "requestId", "steering.autopilot"):
        assert command not in source, command


def _with(seed: int, controller: dict | None = None, quiet: bool = False) -> ww.Log:
    d = scenario(seed, None).model_dump(mode="python")
    d["controller"].update(controller or {})
    if quiet:
        d["sensors"] = {"gnss_position": {"noise_std_m": 0.0},
                        "velocity": {"noise_std_mps": 0.0}, "heading": {"noise_std_deg": 0.0},
                        "yaw_rate": {"noise_std_dps": 0.0}}
    return ww.simulate(ww.load_scenario(d))


EXACT = {"feed_forward": "kalman", "feed_forward_exact": True}


def test_feed_forward_of_the_exact_disturbance_cancels_it_down_to_the_sensor_noise():
    """Five seeds of gusty weather that turns by 90 deg: fed the simulator's own
    environmental force, the hold's p95 radius is the GNSS error's own p95 (the controller
    follows the position it measures), and with perfect sensors the weather moves the boat
    by a few centimetres where the plain station keeper is half a metre off."""
    noisy, quiet = [], []
    for seed in (1, 2, 3, 4, 5):
        log = _with(seed, EXACT)
        f = log.frame
        late = (f["time_s"] >= 60.0).to_numpy()
        gnss = np.hypot(f["north_m"] - f["true_north_m"], f["east_m"] - f["true_east_m"])
        noisy.append(np.percentile(position_error_m(log, 60.0), 95)
                     / np.nanpercentile(gnss[late], 95))
        exact = np.percentile(position_error_m(_with(seed, EXACT, quiet=True), 60.0), 95)
        plain = np.percentile(position_error_m(_with(seed, quiet=True), 60.0), 95)
        assert exact < 0.3 * plain, (seed, exact, plain)
        quiet.append(exact)
    assert np.median(noisy) < 1.15, noisy
    assert np.median(quiet) < 0.15, quiet


def test_the_exact_reference_needs_a_method_beside_it():
    with pytest.raises(ConfigError, match="feed_forward_exact"):
        d = scenario(1, None).model_dump(mode="python")
        d["controller"]["feed_forward_exact"] = True
        ww.load_scenario(d)


def test_the_smoothed_exact_reference_loses_what_the_mean_does_not_see():
    """The exact reference through a mean over T seconds: what an estimate as good as the
    truth's mean, lagging by T, would give. With perfect sensors (five seeds of gusty weather
    that turns by 90 deg) the hold loosens as T grows, from the instantaneous force's few
    centimetres towards the plain station keeper, and stays tighter than it."""
    p95 = {t: [] for t in (0.0, 5.0, 60.0)}
    plain = []
    for seed in (1, 2, 3, 4, 5):
        for t in p95:
            log = _with(seed, EXACT | {"feed_forward_exact_smoothing_s": t}, quiet=True)
            p95[t].append(np.percentile(position_error_m(log, 60.0), 95))
        plain.append(np.percentile(position_error_m(_with(seed, quiet=True), 60.0), 95))
    med = {t: float(np.median(v)) for t, v in p95.items()}
    assert med[0.0] < med[5.0] < med[60.0] < float(np.median(plain)), (med, plain)


def test_the_exact_reference_smoothing_is_checked_naming_the_field():
    d = scenario(1, None).model_dump(mode="python")
    cases = (({"feed_forward_exact_smoothing_s": 10.0}, "feed_forward_exact = true"),
             (EXACT | {"feed_forward_exact_smoothing_s": -1.0}, "greater than or equal to 0"))
    for ctrl, expected in cases:
        d["controller"] = ctrl
        with pytest.raises(ConfigError, match="feed_forward_exact_smoothing_s") as e:
            ww.load_scenario(d)
        assert expected in str(e.value)


def test_after_a_sudden_veer_the_estimate_follows_in_seconds_and_keeps_its_gain():
    # the payoff's veer (60 deg, a step) with RTK, on the two boats whose drives push against
    # each other beam-on (their sigma is mostly the thrust map's), seeds the bench does not
    # use: the fast change detector sees the step within seconds (before stop 29: 5.4-8.5 s
    # to be within 10 deg), and the thrust map's share of sigma is the thrust since the
    # change, not the minute's before it, so the gain is not taken away (before: its mean
    # over the minute after fell to 0.48-0.69 of the minute before's; now 1.09-1.14)
    from windward import bench

    lags, ratios = [], []
    for vessel in ("thesis-30ft", "cruiser-50ft"):
        for seed in range(3):
            d = bench.payoff_scenario(vessel, "aligned", "feed-forward, RTK", seed, 7)
            f = ww.simulate(ww.load_scenario(d)).frame
            t, veer = f["time_s"].to_numpy(), bench.PAYOFF_CHANGE_S
            err = np.abs(bench.circular_error_deg(f["est_weather_from_deg"].to_numpy(),
                                                  f["true_weather_from_10s_deg"].to_numpy()))
            lags.append(t[(t > veer + 1.0) & (err <= 10.0)][0] - veer)
            g = f["ff_gain"].to_numpy()
            ratios.append(g[(t >= veer) & (t < veer + 60.0)].mean()
                          / g[(t >= veer - 60.0) & (t < veer)].mean())
    assert np.median(lags) <= 5.0, lags
    assert min(ratios) >= 0.9, ratios
