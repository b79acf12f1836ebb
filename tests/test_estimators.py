"""Weather-heading estimators against known truth (thesis scenarios, exact and wrong models)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import windward as ww
from windward import _core
from windward.errors import ConfigError, LogError, LogWarning
from windward.estimate import _method_config, core_columns, resolve_methods

from conftest import circular_diff_deg, quiet_sensors

SCENARIOS = ["thesis-facing", "thesis-away", "thesis-quarter-turn"]
VESSEL = ww.load_vessel("thesis-30ft").exactly_known()  # the simulator's own model
MODEL_METHODS = ["baseline", "passive-observer", "disturbance-velocity", "arx", "kalman"]


@pytest.fixture(scope="module")
def logs():
    return {n: ww.simulate(n) for n in SCENARIOS}


@pytest.fixture(scope="module")
def results(logs):
    out = {}
    for n, log in logs.items():
        # the estimators get the log as a boat has it; the truth is attached afterwards
        res = ww.estimate(log.without_truth(), VESSEL, methods="all")
        for r in res.values():
            r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        out[n] = res
    return out


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("method", ["baseline", "kalman"])
def test_baseline_and_kalman_within_5_deg_median_with_the_exact_model(results, scenario,
                                                                      method):
    m = results[scenario][method].metrics()
    assert m["median_error_deg"] <= 5.0, m


SEEDS = range(1, 21)


@pytest.fixture(scope="module")
def seeded(logs):
    """Each scenario on 20 seeds, every model-based method's result with its truth (the
    60 s one) and kalman's metrics against the sharp truth: the claims below are statements
    about many runs, not about one seed (issue 16)."""
    out: dict[str, list] = {n: [] for n in SCENARIOS}
    for n in SCENARIOS:
        for seed in SEEDS:
            log = ww.simulate(ww.load_scenario(n).with_changes(seed=seed))
            res = ww.estimate(log.without_truth(), VESSEL, methods=MODEL_METHODS)
            for r in res.values():
                r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
            sharp = dataclasses.replace(
                res["kalman"], truth_from_deg=log["true_weather_from_10s_deg"].to_numpy())
            out[n].append((res, sharp.metrics()))
    return out


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_kalman_meets_the_target_accuracy_and_speed(seeded, scenario):
    """Over 20 seeds, scored against the sharp truth (the quarter turn's force swings within
    seconds while the boat turns, which the 60 s truth smears over a minute): the median of
    the seeds' median errors within 5 deg; 90 % of the seeds with their p95 within 12 deg and
    within 22.5 deg 10 s after the start (and, on the quarter turn, after the turn command at
    60 s); 75 % within 10 deg 30 s after it (issue 11's target)."""
    ms = [m for _, m in seeded[scenario]]
    turn_s = 60.0 if scenario == "thesis-quarter-turn" else 0.0
    share = lambda ok: float(np.mean(ok))  # noqa: E731
    assert np.median([m["median_error_deg"] for m in ms]) <= 5.0
    assert share([m["p95_error_deg"] <= 12.0 for m in ms]) >= 0.9
    assert share([m["time_to_22_5_s"] <= turn_s + 10.0 for m in ms]) >= 0.9
    assert share([m["time_to_10_s"] <= turn_s + 30.0 for m in ms]) >= 0.75


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("method", ["passive-observer", "disturbance-velocity", "arx"])
def test_thesis_methods_beat_the_thesis_half_quadrant(results, scenario, method):
    """The thesis reached "about half a quadrant" (45 deg); with the exact model ours must do
    clearly better: median within 10 deg, 95 % of the time within 22.5 deg."""
    m = results[scenario][method].metrics()
    assert m["median_error_deg"] <= 10.0, m
    assert m["p95_error_deg"] <= 22.5, m


def test_gain_free_variant_gives_a_direction_but_no_force(results):
    r = results["thesis-away"]["baseline-gain-free"]
    assert np.isnan(r.force_n).all()
    assert np.isfinite(r.weather_from_deg[50:]).all()
    # with the stern to the weather both drives push ahead: the thesis' trivial answer works
    assert r.metrics()["median_error_deg"] < 10.0


@pytest.mark.parametrize("method", MODEL_METHODS)
def test_truth_lies_within_one_sigma_about_68_percent_of_the_time(seeded, method):
    """The share of samples within +-1 sigma, per run, over 20 seeds of each scenario: its
    median within [0.55, 0.86], and no more than a tenth of the runs below 0.4."""
    cover = []
    for n in SCENARIOS:
        for res, _ in seeded[n]:
            r = res[method]
            ok = np.flatnonzero(r.status != "converging")
            sel = slice(ok[0], None)
            e = np.abs(circular_diff_deg(r.weather_from_deg, r.truth_from_deg))[sel]
            good = np.isfinite(e)
            cover.append(float(np.mean(e[good] <= r.sigma_deg[sel][good])))
    assert 0.55 <= np.median(cover) <= 0.86, np.median(cover)
    assert np.mean(np.array(cover) < 0.4) <= 0.1, sorted(cover)[:6]


def test_estimators_never_read_truth_columns(logs):
    log = logs["thesis-away"]
    with_truth = ww.estimate(log, VESSEL)
    without = ww.estimate(log.without_truth(), VESSEL)
    # scramble every truth column: nothing may change
    scrambled = log.frame.copy()
    for c in scrambled.columns:
        if c.startswith("true_"):
            scrambled[c] = np.random.default_rng(0).permutation(scrambled[c].to_numpy())
    scr = ww.estimate(scrambled, VESSEL)
    for m in with_truth:
        for other in (without[m], scr[m]):
            np.testing.assert_array_equal(with_truth[m].weather_from_deg, other.weather_from_deg)
            np.testing.assert_array_equal(with_truth[m].sigma_deg, other.sigma_deg)


def _damaged(log: ww.Log, seed: int = 0) -> ww.Log:
    """NaN in some rows, a 20 s gap, and 10 % of the rows dropped (irregular time steps)."""
    f = log.frame.copy()
    rng = np.random.default_rng(seed)
    rows = rng.random(len(f)) < 0.05
    f.loc[rows, ["heading_deg", "u_mps", "north_m"]] = np.nan
    f.loc[rng.random(len(f)) < 0.03, "port_throttle_pct"] = np.nan
    gap = (f["time_s"] > 150) & (f["time_s"] < 170)
    keep = ~gap & (rng.random(len(f)) > 0.10)
    return ww.Log(f[keep].reset_index(drop=True))


@pytest.mark.parametrize("method", resolve_methods("all", VESSEL))
def test_batch_equals_streaming(logs, method):
    log = _damaged(logs["thesis-quarter-turn"])
    with pytest.warns(LogWarning, match="empty cells"):
        cols = core_columns(log, VESSEL)
    cfg = json.dumps(_method_config(method, VESSEL, 0.97 if method == "kalman" else None, None))
    batch = _core.estimate(cfg, VESSEL.to_core_json(), cols)
    est = _core.Estimator(cfg, VESSEL.to_core_json())
    n = 2500
    for k in range(n):
        sample = {key: (float(v[k]) if not isinstance(v, list) else [float(a[k]) for a in v])
                  for key, v in cols.items()}
        e = est.update(sample)
        for key in ("weather_from_rad", "sigma_rad", "force_n", "relative_rad"):
            a, b = e[key], batch[key][k]
            assert (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-12 * (1 + abs(b)), \
                (method, k, key, a, b)
        assert e["status"] == batch["status"][k] and e["skipped"] == batch["skipped"][k]


@pytest.mark.parametrize("method", ["baseline", "kalman", "disturbance-velocity"])
def test_nan_rows_and_gaps_are_skipped_and_marked_not_spread(logs, method):
    log = logs["thesis-facing"]
    damaged = _damaged(log)
    with pytest.warns(LogWarning, match=r"empty cells in north_m \(\d+ rows\), heading_deg "
                      r"\(\d+ rows\), u_mps \(\d+ rows\), port_throttle_pct \(\d+ rows\)"):
        r = ww.estimate(damaged, VESSEL, methods=[method])[method]
    r.truth_from_deg = damaged["true_weather_from_deg"].to_numpy()
    started = np.flatnonzero(np.isfinite(r.weather_from_deg))[0]
    assert np.isfinite(r.weather_from_deg[started:]).all(), "NaN spread into the estimates"
    nan_rows = damaged["heading_deg"].isna().to_numpy()
    assert r.skipped[nan_rows].all()
    assert r.metrics()["median_error_deg"] <= 6.0


@pytest.mark.parametrize("method", ["baseline", "passive-observer", "kalman"])
@pytest.mark.parametrize("scenario,gap_start_s", [("thesis-facing", 100.0),
                                                  ("thesis-away", 140.0),
                                                  ("thesis-quarter-turn", 60.0)])
def test_after_a_30_s_gap_the_weather_is_kept_not_lost(method, scenario, gap_start_s):
    """No rows for 30 s (a logger stopped, a server restarted): predicting the motion open
    loop across it, or letting one sample's force stand for the whole gap, threw the estimates
    20-90 deg off; restarting the motion and keeping the weather holds them. Over seeds 1-10:
    from 3 s after the gap to 30 s after it the largest error is at most 10 deg in the median
    and within 15 deg on at least 8 of the 10 (on the quarter turn the boat turns inside the
    gap: the largest errors were 4-18 deg, median 8.5); and on at least 8 of the 10, in the
    first 3 s every sample is either not "ok" or within 3 sigma (a model whose force turns
    with the hull must first see the new heading's balance; on the quarter turn one or two
    seeds of ten have a few samples past it). One seed was the test until 2026-12-15, and
    2 of 12 seeds were beyond its 12 deg on the quarter turn even then."""
    worst, clean = [], 0
    for seed in range(1, 11):
        f = ww.simulate(ww.load_scenario(scenario).with_changes(seed=seed)).frame
        keep = ~((f["time_s"] > gap_start_s) & (f["time_s"] < gap_start_s + 30.0))
        log = ww.Log(f[keep].reset_index(drop=True))
        r = ww.estimate(log.without_truth(), VESSEL, methods=[method])[method]
        t = log["time_s"].to_numpy()
        err = np.abs(circular_diff_deg(r.weather_from_deg, log["true_weather_from_deg"]
                                       .to_numpy()))
        worst.append(float(err[(t > gap_start_s + 33.0) & (t < gap_start_s + 60.0)].max()))
        first = (t > gap_start_s + 30.0) & (t <= gap_start_s + 33.0)
        ok = np.asarray(r.status == "ok")[first]
        clean += int(not np.any(ok & (err[first] > 3.0 * r.sigma_deg[first])))
    assert np.median(worst) <= 10.0, (method, scenario, worst)
    assert np.sum(np.array(worst) <= 15.0) >= 8, (method, scenario, worst)
    assert clean >= 8, (method, scenario, clean)


@pytest.mark.parametrize("method", MODEL_METHODS)
def test_a_clock_jump_of_years_is_a_bounded_gap_not_a_hang(logs, method):
    # a live clock set mid-run (or a logger restarted): the time jumps by three years
    f = logs["thesis-facing"].frame.copy()
    f.loc[f["time_s"] > 200.0, "time_s"] += 1.0e8
    r = ww.estimate(ww.Log(f), VESSEL, methods=[method])[method]
    r.truth_from_deg = f["true_weather_from_deg"].to_numpy()
    after = f["time_s"].to_numpy() > 1.0e8 + 290.0
    err = np.abs(circular_diff_deg(r.weather_from_deg[after], r.truth_from_deg[after]))
    assert np.isfinite(err).all() and np.median(err) < 10.0, (method, np.median(err))


def _rotated(theta: float, weather_from: float) -> ww.Scenario:
    base = ww.load_scenario("thesis-facing")
    return base.with_changes(
        duration_s=150.0, sensors=quiet_sensors(),
        initial={"heading_deg": weather_from + theta},
        setpoints=[{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0,
                    "heading_deg": weather_from + theta}],
        wind=base.wind.model_dump() | {"from_deg": weather_from + theta},
        waves=base.waves.model_dump() | {"from_deg": weather_from + theta},
        current=base.current.model_dump() | {"to_deg": weather_from + 180.0 + theta})


@pytest.mark.parametrize("method", MODEL_METHODS)
def test_rotating_the_whole_scenario_rotates_the_estimate(method):
    theta = 137.0
    a = ww.estimate(ww.simulate(_rotated(0.0, 30.0)), VESSEL, methods=[method])[method]
    b = ww.estimate(ww.simulate(_rotated(theta, 30.0)), VESSEL, methods=[method])[method]
    ok = np.isfinite(a.weather_from_deg)
    d = circular_diff_deg(b.weather_from_deg[ok], a.weather_from_deg[ok] + theta)
    assert np.abs(d).max() < 1e-5
    # sigma points take square roots of the covariance's eigenvalues: round-off of 1e-16 in a
    # near-singular covariance shows as 1e-8 deg where the force is still near zero
    np.testing.assert_allclose(b.sigma_deg[ok], a.sigma_deg[ok], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("weather_from", [359.0, 1.0])
def test_weather_from_near_north_has_no_wrap_jump(weather_from):
    log = ww.simulate(_rotated(0.0, weather_from).with_changes(sensors={}, duration_s=300.0))
    for method in ("kalman", "baseline"):
        r = ww.estimate(log, VESSEL, methods=[method], rls_lambda_per_s=0.95)[method]
        r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        m = r.metrics()
        assert m["median_error_deg"] < 5.0, (method, m)
        est = r.weather_from_deg[r.time_s > 60.0]  # after the window and the smoother filled
        step = np.abs(circular_diff_deg(est[1:], est[:-1]))
        assert step.max() < 5.0  # no 360 jump: the circular step is what changes
        assert ((est > 300) | (est < 60)).all()


def test_a_wrong_model_costs_accuracy_but_not_the_answer(logs):
    """Robustness: the estimators' vessel differs from the simulator's (mass +25 %,
    damping -25 %, thrust gain +10 %); the direction is still found."""
    v = ww.load_vessel("thesis-30ft").model_dump()
    v["mass"] = v["mass"] | {k: v["mass"][k] * 1.25 for k in (
        "mass_kg", "inertia_z_kgm2", "added_mass_surge_kg", "added_mass_sway_kg",
        "added_mass_yaw_kgm2")}
    v["damping"] = {k: x * 0.75 for k, x in v["damping"].items()}
    for t in v["thrusters"]:
        t["map"]["gain_n"] *= 1.10
    wrong = ww.load_vessel(v)
    assert wrong != VESSEL
    for n in SCENARIOS:
        res = ww.estimate(logs[n], wrong, methods=["baseline", "kalman"])
        for r in res.values():
            m = r.metrics()
            assert m["median_error_deg"] <= 10.0, (n, r.method, m)


def test_calm_water_is_reported_unobservable():
    scn = ww.load_scenario({"name": "calm", "vessel": "thesis-30ft", "duration_s": 200.0,
                            "controller": {}})
    res = ww.estimate(ww.simulate(scn), VESSEL, methods=["kalman", "baseline"])
    for r in res.values():
        late = r.time_s > 60
        assert np.mean(r.status[late] == "unobservable") > 0.9, r.method


def test_yaw_moment_sanity_check_is_near_zero_with_the_bow_into_the_weather(results):
    """Thesis §4.6. The weather's yaw moment goes as sin(2 gamma): zero with the weather on
    the bow, the stern or the beam, largest at 45 deg; so the check compares with 45 deg."""
    n_face = results["thesis-facing"]["kalman"].extra["actuator_yaw_moment_nm"]
    oblique = ww.load_scenario("thesis-facing").with_changes(
        initial={"heading_deg": 75.0}, setpoints=[{"time_s": 0.0, "heading_deg": 75.0}])
    n_45 = ww.estimate(ww.simulate(oblique), VESSEL, methods=["baseline"])["baseline"]
    n_45 = n_45.extra["actuator_yaw_moment_nm"]
    t = results["thesis-facing"]["kalman"].time_s
    late = t > 150
    assert np.abs(n_face[late]).mean() < 0.5 * np.abs(n_45[late]).mean()


def test_missing_columns_are_named():
    log = ww.simulate("thesis-facing").frame.drop(columns=["u_mps", "heading_deg"])
    with pytest.raises(LogError, match=r"u_mps") as e:
        ww.estimate(log, VESSEL)
    assert "heading_deg" in str(e.value)


def test_vessel_whose_thrusters_do_not_match_the_log_says_which(logs):
    with pytest.raises(LogError) as e:
        ww.estimate(logs["thesis-facing"], "supply")
    msg = str(e.value)
    assert "bow1" in msg and "port" in msg


def test_unknown_method_is_a_config_error(logs):
    with pytest.raises(ConfigError, match="kalmann"):
        ww.estimate(logs["thesis-facing"], VESSEL, methods=["kalmann"])


def test_results_are_objects_with_a_table_and_a_picture(results, tmp_path):
    r = results["thesis-facing"]["kalman"]
    df = r.to_pandas()
    assert {"time_s", "weather_from_deg", "sigma_deg", "status", "skipped",
            "relative_deg", "force_n", "true_weather_from_deg"} <= set(df.columns)
    assert set(df["status"]) <= {"converging", "ok", "unobservable"}
    ax = r.plot()
    ax.figure.savefig(tmp_path / "k.png")
    assert (tmp_path / "k.png").stat().st_size > 5000
    rel = circular_diff_deg(df["weather_from_deg"], results["thesis-facing"]["kalman"].time_s * 0
                            + ww.simulate("thesis-facing")["heading_deg"].to_numpy())
    ok = np.isfinite(df["relative_deg"])
    assert np.abs(circular_diff_deg(df["relative_deg"][ok], rel[ok])).max() < 2.0


@pytest.mark.parametrize("method", ["kalman", "baseline", "passive-observer"])
def test_streaming_in_log_units_equals_the_batch_estimate(logs, method):
    """ww.streaming(vessel, method=...).update(row) over a damaged log's rows, in the log's
    columns and units, gives what ww.estimate gives over the log."""
    log = _damaged(logs["thesis-quarter-turn"]).without_truth()
    with pytest.warns(LogWarning, match="empty cells"):
        batch = ww.estimate(log, VESSEL, methods=[method])[method]
    est = ww.streaming(VESSEL, method=method)
    cols = [c for c in log.columns if c in est.columns]
    for k, row in enumerate(log.frame[cols].head(2500).to_dict("records")):
        e = est.update(row)
        for key, want in (("weather_from_deg", batch.weather_from_deg[k]),
                          ("sigma_deg", batch.sigma_deg[k]), ("force_n", batch.force_n[k])):
            a = e[key]
            assert (math.isnan(a) and math.isnan(want)) or abs(a - want) <= 1e-9 * (
                1 + abs(want)), (method, k, key, a, want)
        assert e["status"] == batch.status[k] and e["skipped"] == batch.skipped[k]
