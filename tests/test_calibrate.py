"""Self-calibration of the thrust map from ordinary station keeping (issue 10, part 3): a
heading sweep separates a map's error, which turns with the hull, from the weather, whose
current and wind hold still in NED."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import windward as ww
from windward.estimate import circular_error_deg
from windward.identify import CalibrationError, calibrate

BOAT = ww.load_vessel("thesis-30ft")


def sweep(seed: int, h0: float = 30.0, span: float = 45.0, wfrom: float = 30.0) -> ww.Log:
    """Holding station while the heading steps +45, back, -45, back (200 s)."""
    return ww.simulate(ww.load_scenario({
        "name": "sweep", "vessel": "thesis-30ft", "duration_s": 200.0, "seed": seed,
        "initial": {"heading_deg": h0}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h0},
                      {"time_s": 40.0, "heading_deg": h0 + span},
                      {"time_s": 80.0, "heading_deg": h0},
                      {"time_s": 120.0, "heading_deg": h0 - span},
                      {"time_s": 160.0, "heading_deg": h0}],
        "wind": {"speed_mps": 5.0, "from_deg": wfrom, "gust_std_mps": 0.6},
        "current": {"speed_mps": 0.25, "to_deg": wfrom + 220.0}}))


def planted() -> ww.Vessel:
    """Gains 15 % high and 10 % low, reverse factors 0.72 and 0.5 instead of 0.6."""
    d = BOAT.model_dump(mode="python")
    for t, g, rf in zip(d["thrusters"], (1.15, 0.9), (0.72, 0.5), strict=True):
        t["map"]["gain_n"] *= g
        t["map"]["reverse_factor"] = rf
    d["name"] = "planted"
    return ww.load_vessel(d)


@pytest.mark.parametrize("seed", [3, 7])
def test_a_sweep_recovers_planted_thrust_errors_within_their_standard_errors(seed):
    res = calibrate(sweep(seed).without_truth(), planted())
    p = res.parameters.set_index("name")
    truth = {"gain_n": 8600.0, "reverse_factor": 0.6}
    for i in (0, 1):
        for key, true in truth.items():
            r = p.loc[f"thrusters[{i}].{key}"]
            assert abs(r["value"] - true) < 2.5 * r["std_error"], (i, key, r.to_dict())
            assert abs(r["value"] - true) < abs(r["prior"] - true) or abs(
                r["prior"] - true) < r["std_error"], (i, key, r.to_dict())
    assert res.rms_after_n < 0.2 * res.rms_before_n
    # the weather alone cannot close the balance on the planted map; the calibrated one can
    assert res.rms_after_n < 0.2 * res.rms_given_map_n, (res.rms_given_map_n, res.rms_after_n)
    assert res.vessel.thrusters[0].uncertainty.gain_rel < 0.15  # narrower than the prior


@pytest.mark.parametrize("seed", [3, 7])
def test_the_true_map_gains_little_from_calibration_and_the_summary_says_so(seed):
    # with the boat's own map the weather alone closes the balance nearly as well as the
    # calibrated map (the summary's middle number is what a user checks for that), and the
    # parameters the sweep barely told are named in one note
    res = calibrate(sweep(seed).without_truth(), BOAT)
    assert res.rms_after_n > 0.6 * res.rms_given_map_n, (res.rms_given_map_n, res.rms_after_n)
    assert res.rms_given_map_n < 0.05 * res.rms_before_n
    text = res.summary()
    assert f"{res.rms_given_map_n:.0f} N with the given map and its weather fitted" in text
    p = res.parameters.set_index("name")
    vague = [n for n, r in p.iterrows() if r["std_error"] > 0.8 * r["prior_std"]]
    told = [n for n, r in p.iterrows() if r["std_error"] < 0.7 * r["prior_std"]]
    assert vague and told, p
    note = next(n for n in res.notes if n.startswith("the logs told little about"))
    assert all(n in note for n in vague) and not any(n in note for n in told), note


def test_the_calibrated_boat_points_the_right_way_at_other_headings():
    res = calibrate(sweep(3).without_truth(), planted())
    for heading, wfrom in ((120.0, 70.0), (0.0, 200.0)):
        test = ww.simulate(ww.load_scenario("thesis-facing").with_changes(
            initial={"heading_deg": heading}, setpoints=[{"time_s": 0.0, "heading_deg": heading}],
            wind={"speed_mps": 5.0, "from_deg": wfrom},
            current={"speed_mps": 0.2, "to_deg": wfrom + 180}, duration_s=240.0))
        truth = test["true_weather_from_deg"].to_numpy()
        errs = {}
        for name, v in (("planted", planted()), ("calibrated", res.vessel)):
            r = ww.estimate(test.without_truth(), v, methods=["kalman"])["kalman"]
            err = np.abs(circular_error_deg(r.weather_from_deg, truth))
            errs[name] = float(np.median(err[len(err) // 2:]))
            if name == "calibrated":  # and says honestly how well it knows that
                assert np.mean(err[len(err) // 2:] <= r.sigma_deg[len(err) // 2:]) > 0.5
        assert errs["calibrated"] < 0.4 * errs["planted"], errs


def test_without_heading_diversity_it_refuses_naming_the_sweep():
    with pytest.raises(CalibrationError, match=r"span \d+ deg of heading; expected a sweep") as e:
        calibrate(sweep(3, span=5.0).without_truth(), planted())
    assert "\n" not in str(e.value)
    # two such logs, at one heading together: the same message (not --one-weather's)
    still = sweep(3, span=5.0).without_truth()
    with pytest.raises(CalibrationError, match=r"the logs span \d+ deg of heading; expected"):
        calibrate([still, still], planted())


def test_calibrate_command_writes_the_vessel_and_refuses_in_one_line(tmp_path):
    log = tmp_path / "sweep.parquet"
    sweep(3).without_truth().write(log)
    out = tmp_path / "boat.toml"
    import tomli_w

    base = tmp_path / "planted.toml"
    base.write_text(tomli_w.dumps(planted().model_dump(mode="json", exclude_none=True)))
    r = subprocess.run([sys.executable, "-m", "windward.cli", "calibrate", str(log),
                        "--vessel", str(base), "-o", str(out), "--report", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    v = ww.load_vessel(out)
    assert abs(v.thrusters[0].map.gain_n - 8600.0) < abs(9890.0 - 8600.0)
    # the file keeps the fit's correlation as the fit left it
    direct = calibrate(sweep(3).without_truth(), planted()).vessel.uncertainty_correlation
    assert v.uncertainty_correlation.parameters == direct.parameters
    np.testing.assert_allclose(v.uncertainty_correlation.matrix, direct.matrix, atol=1e-6)
    assert (tmp_path / "r" / "calibration.md").exists()
    still = tmp_path / "still.parquet"
    sweep(3, span=2.0).without_truth().write(still)
    r = subprocess.run([sys.executable, "-m", "windward.cli", "calibrate", str(still),
                        "--vessel", str(base), "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.startswith("error: calibrate: the logs span")
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_table_map_is_calibrated_by_its_level_ahead_and_astern():
    """Issue 10, part 4: the thesis boat's maps as throttle tables, each drive's knots ahead
    and astern planted 15 % / 20 % off; one sweep recovers each side's level within 2.5 SE."""
    from test_thrust_table import as_table

    truth = as_table(BOAT)
    d = truth.model_dump(mode="python")
    for t, (ka, ks) in zip(d["thrusters"], ((1.15, 0.8), (0.9, 1.2)), strict=True):
        t["map"]["ahead"] = [[x, f * ka] for x, f in t["map"]["ahead"]]
        t["map"]["astern"] = [[x, f * ks] for x, f in t["map"]["astern"]]
        t.pop("uncertainty")  # the default rule: 15 % ahead, 20 % astern
    wrong = ww.load_vessel(d)
    log = ww.simulate(ww.load_scenario(sweep(3).metadata["scenario"] | {
        "vessel": truth.model_dump(mode="json", exclude_none=True)}))
    res = calibrate(log.without_truth(), wrong)
    p = res.parameters.set_index("name")
    for i in (0, 1):
        for side in ("ahead", "astern"):
            r = p.loc[f"thrusters[{i}].{side}"]
            true = max(f for _, f in getattr(truth.thrusters[i].map, side))
            assert abs(r["value"] - true) < 2.5 * r["std_error"], (i, side, r.to_dict())
            assert abs(r["value"] - true) < abs(r["prior"] - true) or abs(
                r["prior"] - true) < 1.2 * r["std_error"], (i, side, r.to_dict())
    # the knots keep their shape: every knot of a side scaled by one factor
    m = res.vessel.thrusters[0].map
    assert m.kind == "table" and len(m.ahead) == 2
    assert m.ahead[1][1] / m.ahead[0][1] == pytest.approx(9100.0 / 500.0)
    # and the calibrated boat points better at another heading than the planted one
    test = ww.simulate(ww.load_scenario("thesis-facing").with_changes(
        vessel=truth.model_dump(mode="json", exclude_none=True),
        initial={"heading_deg": 120.0}, setpoints=[{"time_s": 0.0, "heading_deg": 120.0}],
        wind={"speed_mps": 5.0, "from_deg": 70.0},
        current={"speed_mps": 0.2, "to_deg": 250.0}, duration_s=240.0))
    tr = test["true_weather_from_deg"].to_numpy()
    errs = {}
    for name, v in (("planted", wrong), ("calibrated", res.vessel)):
        r = ww.estimate(test.without_truth(), v, methods=["kalman"])["kalman"]
        errs[name] = float(np.median(np.abs(circular_error_deg(r.weather_from_deg, tr))[1200:]))
    assert errs["calibrated"] < 0.5 * errs["planted"], errs


def with_offsets(v: ww.Vessel, offsets_deg: tuple[float, float], prior_deg: float | None = None
                 ) -> ww.Vessel:
    """The vessel with each drive's angle offset set (and its 1σ, when given)."""
    d = v.model_dump(mode="python")
    for t, off in zip(d["thrusters"], offsets_deg, strict=True):
        t["angle_offset_deg"] = off
        if prior_deg is not None:
            t["uncertainty"] = {"angle_deg": prior_deg}
    d["name"] = "offset"
    return ww.load_vessel(d)


@pytest.mark.parametrize("seed", [2, 5])
def test_an_angle_offset_is_the_steering_sensors_zero_for_simulator_and_estimator_alike(seed):
    # a boat whose steering sensors read 4 deg short: told so, kalman is as right as on the
    # boat without; told nothing, its direction turns by about the offset
    boat = with_offsets(BOAT, (4.0, 4.0))
    scn = ww.load_scenario("thesis-facing").with_changes(
        vessel=boat.model_dump(mode="json", exclude_none=True), seed=seed, duration_s=240.0,
        initial={"heading_deg": 60.0}, setpoints=[{"time_s": 0.0, "heading_deg": 60.0}],
        wind={"speed_mps": 5.0, "from_deg": 20.0}, current={"speed_mps": 0.2, "to_deg": 200.0})
    log = ww.simulate(scn)
    truth = log["true_weather_from_deg"].to_numpy()
    err = {}
    for name, v in (("told", boat.exactly_known()), ("untold", BOAT.exactly_known())):
        r = ww.estimate(log.without_truth(), v, methods=["kalman"])["kalman"]
        e = circular_error_deg(r.weather_from_deg, truth)
        err[name] = float(np.median(e[len(e) // 2:]))
    assert abs(err["told"]) < 1.5, err
    assert 2.0 < abs(err["untold"]) < 8.0, err


@pytest.mark.parametrize("seed", [3, 7])
def test_a_common_steering_offset_stays_out_of_the_force_balances_reach(seed):
    # turning every drive's thrust by d in the body turns their sum by d in NED at any
    # heading, as a weather turned by d would (rotations of the plane commute): a sweep
    # barely reaches a common offset, and the fit must say so rather than claim it
    res = calibrate(sweep(seed).without_truth(), with_offsets(BOAT, (6.0, 6.0), prior_deg=10.0))
    p = res.parameters.set_index("name")
    for i in (0, 1):
        r = p.loc[f"thrusters[{i}].angle_offset_deg"]
        assert abs(r["value"] - 0.0) < 2.5 * r["std_error"], r.to_dict()
        assert r["std_error"] > 0.4 * r["prior_std"], r.to_dict()
    assert res.vessel.thrusters[0].uncertainty.angle_deg == pytest.approx(
        p.loc["thrusters[0].angle_offset_deg", "std_error"])


def test_the_calibrated_boat_says_how_its_errors_go_together_so_its_sigma_narrows_honestly():
    # the sweep knows the two drives' gains together far better than either: written as
    # independent standard errors the boat's sigma is about 50 deg; with the fit's
    # correlation it narrows, the estimate is the same, and the truth still lies within it
    cells = []
    for seed in (3, 7):
        res = calibrate(sweep(seed).without_truth(), planted())
        c = res.vessel.uncertainty_correlation
        fitted = {f"{BOAT.thrusters[i].id}.{k}" for i in (0, 1) for k in
                  ("gain", "reverse_factor", "idle_ahead", "idle_astern", "angle")}
        assert set(c.parameters) == fitted
        m = np.array(c.matrix)
        assert np.allclose(m, m.T) and np.allclose(np.diag(m), 1.0)
        assert np.all(np.linalg.eigvalsh(m) > -1e-9)
        independent = res.vessel.model_copy(update={"uncertainty_correlation": None})
        for heading, wfrom in ((120.0, 70.0), (0.0, 200.0), (60.0, 0.0), (200.0, 90.0)):
            test = ww.simulate(ww.load_scenario("thesis-facing").with_changes(
                initial={"heading_deg": heading},
                setpoints=[{"time_s": 0.0, "heading_deg": heading}],
                wind={"speed_mps": 5.0, "from_deg": wfrom},
                current={"speed_mps": 0.2, "to_deg": wfrom + 180}, duration_s=240.0))
            truth = test["true_weather_from_deg"].to_numpy()
            r = {name: ww.estimate(test.without_truth(), v, methods=["kalman"])["kalman"]
                 for name, v in (("with", res.vessel), ("independent", independent))}
            np.testing.assert_array_equal(r["with"].weather_from_deg,
                                          r["independent"].weather_from_deg)
            half = len(truth) // 2
            err = np.abs(circular_error_deg(r["with"].weather_from_deg, truth))[half:]
            cells.append((np.median(r["with"].sigma_deg[half:]),
                          np.median(r["independent"].sigma_deg[half:]),
                          np.mean(err <= r["with"].sigma_deg[half:])))
    cells = np.array(cells)
    assert np.all(cells[:, 0] <= 0.75 * cells[:, 1]), cells
    assert np.mean(cells[:, 2] >= 0.68) >= 7 / 8, cells


def test_holds_at_two_headings_calibrate_only_when_they_share_one_weather():
    # two holds 60 deg apart with no heading change within either: each log's own weather
    # takes all its imbalance, so they are refused as they are; told they share one weather,
    # the change between them separates the map from it as a sweep does
    holds = [sweep(seed, h0=h0, span=0.0).without_truth() for seed, h0 in ((3, 0.0), (4, 60.0))]
    with pytest.raises(CalibrationError, match=r"widest log spans \d+ deg.*--one-weather") as e:
        calibrate(holds, planted())
    assert "\n" not in str(e.value)
    res = calibrate(holds, planted(), one_weather=True)
    p = res.parameters.set_index("name")
    for i in (0, 1):
        r = p.loc[f"thrusters[{i}].gain_n"]
        assert abs(r["value"] - 8600.0) < 2.5 * r["std_error"], r.to_dict()
    assert abs(p.loc["thrusters[0].gain_n", "value"] - 8600.0) < abs(9890.0 - 8600.0)
    assert res.rms_after_n < 0.3 * res.rms_before_n
    assert len(res.weather) == 2 and res.weather[0] == res.weather[1]


def _fixes_alone(log: ww.Log) -> ww.Log:
    frame = log.frame.copy()
    frame[["u_mps", "v_mps"]] = np.nan
    return ww.Log(frame, log.metadata)


@pytest.mark.parametrize("seed", [3, 7])
def test_a_sweep_logged_without_a_velocity_calibrates_from_the_fixes_slope(seed):
    # a logger with GGA and no RMC: no SOG and COG. Before, calibrate found "0 windows of
    # 20 s with heading and velocity"; now it takes the fixes' slope, and the planted
    # errors are recovered as from the velocity (within 2.5 standard errors, and closer than
    # the planted prior or within one standard error of it)
    log = sweep(seed).without_truth()
    res = calibrate(_fixes_alone(log), planted())
    with_velocity = calibrate(log, planted()).parameters.set_index("name")
    p = res.parameters.set_index("name")
    for i in (0, 1):
        for key, true in {"gain_n": 8600.0, "reverse_factor": 0.6}.items():
            r = p.loc[f"thrusters[{i}].{key}"]
            assert abs(r["value"] - true) < 2.5 * r["std_error"], (i, key, r.to_dict())
            assert abs(r["value"] - true) < abs(r["prior"] - true) or abs(
                r["prior"] - true) < r["std_error"], (i, key, r.to_dict())
            # and about where the velocity put it
            w = with_velocity.loc[f"thrusters[{i}].{key}"]
            assert abs(r["value"] - w["value"]) < w["std_error"], (i, key, r["value"], w)
    assert res.rms_after_n < 0.2 * res.rms_before_n
    assert any("came from the fixes' slope" in n for n in res.notes), res.notes
    assert not any("fixes' slope" in n for n in calibrate(log, planted()).notes)


def test_the_fixes_slope_is_the_velocity_of_a_known_path():
    from windward.readers.geo import velocity_from_fixes

    # a boat drifting on a parabola and a sine (a quadratic fit is exact on the first and
    # follows the second within its span), heading 30 deg, fixes at 10 Hz with a gap
    t = np.arange(0.0, 120.0, 0.1)
    north = 0.5 * 0.002 * t ** 2 + 0.05 * t
    east = 0.4 * np.sin(2 * np.pi * t / 60.0)
    psi = np.full_like(t, np.radians(30.0))
    gap = (t > 50.0) & (t < 60.0)
    north[gap] = np.nan
    u, v = velocity_from_fixes(t, north, east, psi)
    vn, ve = 0.002 * t + 0.05, 0.4 * 2 * np.pi / 60.0 * np.cos(2 * np.pi * t / 60.0)
    u_true = vn * np.cos(psi) + ve * np.sin(psi)
    v_true = -vn * np.sin(psi) + ve * np.cos(psi)
    inside = (t > 3.0) & (t < 117.0) & ~((t > 46.0) & (t < 64.0))
    assert np.max(np.abs(u[inside] - u_true[inside])) < 2e-3
    assert np.max(np.abs(v[inside] - v_true[inside])) < 2e-3
    # no fix within half the span: no velocity
    assert np.isnan(u[(t > 53.0) & (t < 57.0)]).all()
    # fewer than three fixes: nothing
    assert np.isnan(velocity_from_fixes(t[:2], north[:2], east[:2], psi[:2])[0]).all()
