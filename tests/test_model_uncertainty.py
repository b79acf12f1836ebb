"""The thrust map's uncertainty carried into sigma (issue 10): an estimate made with a model
that is somewhat wrong must say how wrong it may be, and most of all where drives push
against each other, whose small net force turns far with a small error in either."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.config import ConfigError
from windward.estimate import circular_error_deg
from windward.perturb import IDENTIFIABLE, perturbed_vessel

BOAT = ww.load_vessel("thesis-30ft")


def _sigma_late(r) -> float:
    half = len(r.sigma_deg) // 2
    return float(np.nanmedian(r.sigma_deg[half:]))


def test_near_cancelling_drives_show_a_wide_sigma_and_aligned_ones_a_narrow_one():
    # facing the weather both drives push ahead; beam-on (thesis-quarter-turn after the turn)
    # one works ahead and one astern, and the net force is their small difference
    facing = ww.estimate(ww.simulate("thesis-facing"), BOAT, methods=["kalman"])["kalman"]
    beam = ww.estimate(ww.simulate("thesis-quarter-turn"), BOAT, methods=["kalman"])["kalman"]
    assert _sigma_late(facing) < 10.0
    assert _sigma_late(beam) > 3.0 * _sigma_late(facing)
    # the model known exactly leaves only what the data leave open
    exact = ww.estimate(ww.simulate("thesis-quarter-turn"), BOAT.exactly_known(),
                        methods=["kalman"])["kalman"]
    assert _sigma_late(exact) < 0.2 * _sigma_late(beam)


def _held_out_boat() -> ww.Vessel:
    """The issue's held-out case: gains 20 % high and 15 % low per drive, reverse factors
    0.72 and 0.5 instead of 0.6, idle thrusts and damping off by 25-30 %."""
    d = BOAT.model_dump(mode="python")
    for t, g, rf, idle in zip(d["thrusters"], (1.2, 0.85), (0.72, 0.5), (1.3, 0.75),
                              strict=True):
        t["map"]["gain_n"] *= g
        t["map"]["reverse_factor"] = rf
        t["map"]["idle_ahead_n"] *= idle
        t["map"]["idle_astern_n"] *= 2.0 - idle
    for k in d["damping"]:
        d["damping"][k] *= 1.25
    d["name"] = "thesis-30ft-held-out"
    return ww.load_vessel(d)


def _light_weather(seed: int, off_bow_deg: float = 70.0) -> ww.Scenario:
    return ww.load_scenario({
        "name": "light-oblique", "vessel": "thesis-30ft", "duration_s": 300.0, "seed": seed,
        "initial": {"heading_deg": 0.0}, "controller": {},
        "wind": {"speed_mps": 2.0, "from_deg": off_bow_deg, "gust_std_mps": 0.3},
        "current": {"speed_mps": 0.1, "to_deg": off_bow_deg + 180.0},
    })


def _ok_beyond_3_sigma(r, truth) -> float:
    """Share of all samples that say "ok" while the truth lies beyond 3 sigma."""
    err = np.abs(circular_error_deg(r.weather_from_deg, truth))
    ok = np.asarray(r.status == "ok") & np.isfinite(err)
    return float(np.mean(ok & (err > 3.0 * r.sigma_deg)))


def test_a_wrong_thrust_map_is_no_longer_confidently_wrong():
    """The issue's held-out case: every method is some 60 deg off (the map is), and it used
    to say sigma 0.4 deg and "ok" on every sample. Now the sigma is wide and few samples
    say "ok" while beyond 3 sigma (over five seeds)."""
    wrong = _held_out_boat()
    shares: dict[str, list[float]] = {}
    ok_shares: dict[str, list[float]] = {}
    for seed in (1, 2, 3, 4, 5):
        log = ww.simulate(_light_weather(seed))
        truth = log["true_weather_from_deg"].to_numpy()
        for m, r in ww.estimate(log.without_truth(), wrong,
                                methods=["kalman", "kalman-ned", "baseline",
                                         "passive-observer"]).items():
            assert _sigma_late(r) > 20.0, (seed, m)
            ok_shares.setdefault(m, []).append(float(np.mean(np.asarray(r.status == "ok"))))
            shares.setdefault(m, []).append(_ok_beyond_3_sigma(r, truth))
    # few samples say "ok" at all (it was every one): a median over the seeds
    for m, sh in ok_shares.items():
        assert float(np.median(sh)) < 0.3 and max(sh) < 0.4, (m, sh)
    # (it was 1.0 for every method; the case sits near 3 sigma of the default rule, so a
    # method whose status flickers near 30 deg keeps a few such samples)
    for m, sh in shares.items():
        assert float(np.median(sh)) < 0.15 and max(sh) < 0.25, (m, sh)
    # the NED-bias filter, whose own sigma is not scaled, keeps fewer (the environment
    # model's sigma factor, calibrated on exact models, leaves about 9 % here)
    assert float(np.median(shares["kalman-ned"])) < 0.05


def test_sigma_covers_the_truth_over_many_perturbed_models():
    """A statistical bound over 16 seeds, each its own perturbed model (±20 % thrust gain
    per drive ahead and astern, ±30 % masses and damping) and weather angles, in moderate
    weather (in light weather a small net force from large uncertain thrusts is honestly
    unobservable, see above)."""
    cover, beyond, sigmas, errors = [], [], [], []
    for seed in range(16):
        rng = np.random.default_rng([seed, 10])
        model = perturbed_vessel(BOAT, rng)
        scn = _light_weather(100 + seed, off_bow_deg=float(rng.uniform(0, 360))).with_changes(
            wind={"speed_mps": 7.0, "from_deg": float(rng.uniform(0, 360)),
                  "gust_std_mps": 1.0},
            duration_s=240.0)
        log = ww.simulate(scn)
        r = ww.estimate(log.without_truth(), model, methods=["kalman"])["kalman"]
        r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        cover.append(r.metrics()["coverage_1sigma"])
        sigmas.append(_sigma_late(r))
        errors.append(r.metrics()["median_error_deg"])
        beyond.append(_ok_beyond_3_sigma(r, r.truth_from_deg))
    # not overconfident (with the model taken as exact it is 0.0 here; the bench's perturbed
    # row over every vessel and weather: 0.76), and not so wide that it says nothing: the
    # sigma stays within a few times the error it covers (this row's perturbation leaves the
    # idle thrusts exact, while the default rule allows them 30 %)
    assert float(np.nanmean(cover)) >= 0.5, cover
    assert float(np.median(np.array(sigmas) / np.maximum(errors, 1.0))) < 4.0, (sigmas, errors)
    assert float(np.median(beyond)) < 0.02 and np.mean(np.array(beyond) > 0.1) <= 2 / 16


def test_uncertainty_fields_are_validated_and_default_when_left_out():
    d = BOAT.model_dump(mode="python")
    d["thrusters"][0]["uncertainty"] = {"gain_rel": 0.05, "angle_deg": 1.0}
    v = ww.load_vessel(d)
    assert v.to_core()["thrusters"][0]["uncertainty"] == {"gain_rel": 0.05,
                                                          "angle_rad": np.radians(1.0)}
    core = v.thrusters[0].resolved_uncertainty()  # the rest by the core's default rule
    assert core["gain_rel"] == 0.05 and core["reverse_factor_rel"] == 0.2
    assert core["idle_ahead_n"] == pytest.approx(0.3 * v.thrusters[0].map.idle_ahead_n)
    assert core["angle_rad"] == pytest.approx(np.radians(1.0))
    for bad in ({"gain_rel": -0.1}, {"angle_deg": 400.0}, {"gain": 0.1},
                {"idle_ahead_n": float("nan")}):
        d["thrusters"][0]["uncertainty"] = bad
        with pytest.raises(ConfigError, match="uncertainty"):
            ww.load_vessel(d)


def test_an_identified_vessel_carries_its_standard_errors(tmp_path):
    from windward import identify as idn

    prog = idn.trials_program(BOAT)
    log = idn.simulate_trials(prog, seed=4)
    res = idn.identify(log, perturbed_vessel(BOAT, np.random.default_rng(4), IDENTIFIABLE))
    p = res.parameters.set_index("name")
    u = res.vessel.thrusters[0].uncertainty
    assert u.gain_rel == pytest.approx(p.loc["thrust_gain", "std_error"]
                                       / p.loc["thrust_gain", "value"])
    assert u.gain_rel < 0.05  # trials pin the map far tighter than the default 10 %
    back = ww.load_vessel(res.write_vessel(tmp_path / "boat.toml"))
    assert back.thrusters[0].uncertainty == u
