"""Bad input to the simulator, to estimation and to the command line: one line naming the
field, the value and what was expected (exit code 2), or a run that uses what is usable and
says what it skipped; never a traceback, an abort, a hang or a silent NaN (issue 14)."""

from __future__ import annotations

import copy
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest

import windward as ww
from windward import _core
from windward.errors import ConfigError, LogError, LogWarning
from windward.estimate import BLOCK_ROWS, estimate_file


def cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "windward.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def one_line_error(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture(scope="module")
def base() -> dict:
    s = ww.load_scenario("thesis-facing").model_dump(mode="json")
    s["duration_s"] = 5.0
    return s


def changed(base: dict, fn) -> dict:
    s = copy.deepcopy(base)
    fn(s)
    return s


@pytest.mark.parametrize("what,change,words", [
    ("a run too long for memory", lambda s: s.update(duration_s=1e9), ["duration_s", "1e9"]),
    ("a duration beyond any count", lambda s: s.update(duration_s=1e300), ["duration_s"]),
    ("a thrust lag below the step",
     lambda s: s["vessel"]["thrusters"][0].update(time_constant_s=0.005),
     ["time_constant_s", "0.005", "dt_s"]),
    ("a thrust beyond any thruster",
     lambda s: s["vessel"]["thrusters"][0]["map"].update(gain_n=1e200), ["map", "1e200"]),
    ("a thruster off the hull", lambda s: s["vessel"]["thrusters"][0].update(x_m=1e308),
     ["x_m", "1e308"]),
    ("a mass too small for the step", lambda s: s["vessel"]["mass"].update(
        matrix=[[1e-12, 0, 0], [0, 1e-12, 0], [0, 0, 1e-12]], inertia_z_kgm2=None,
        added_mass_surge_kg=0, added_mass_sway_kg=0, added_mass_yaw_kgm2=0,
        added_mass_sway_yaw_kgm=0), ["dt_s"]),
    ("a number given as text", lambda s: s["wind"].update(speed_mps="3"),
     ["wind.speed_mps", "'3'"]),
    ("wind beyond any gust", lambda s: s["wind"].update(speed_mps=1e4), ["wind.speed_mps"]),
    ("nine thrusters", lambda s: s["vessel"].update(thrusters=[
        dict(s["vessel"]["thrusters"][0], id=f"t{i}") for i in range(9)]), ["thrusters", "9"]),
])
def test_impossible_scenarios_are_refused_in_one_short_line(base, what, change, words):
    with pytest.raises(ConfigError) as e:
        ww.simulate(changed(base, change))
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 300, msg
    for w in words:
        assert w in msg, (w, msg)


@pytest.mark.parametrize("change", [
    lambda s: s["waves"].update(mean_force_n=1e12),
    lambda s: s["initial"].update(u_mps=1e6),
])
def test_a_state_that_turns_non_finite_stops_the_run_in_one_line(base, change):
    with pytest.raises(ConfigError, match="non-finite at t = "):
        ww.simulate(changed(base, change))


def test_arx_with_a_tiny_sample_time_is_refused_at_once():
    arx = {"dt_s": 1e-12, "nk": 1, "a": [[[0.9, 0.0], [0.0, 0.9]]],
           "b": [[[1e-4, 0.0], [0.0, 1e-4]]]}
    vj = ww.load_vessel("thesis-30ft").to_core_json()
    import json

    with pytest.raises(ValueError, match="arx.dt_s"):
        _core.Estimator(json.dumps({"name": "arx", "arx": arx}), vj)


def test_more_thrusters_than_the_core_holds_is_an_error_not_a_panic():
    import json

    v = ww.load_vessel("thesis-30ft").to_core()
    v["thrusters"] = [dict(v["thrusters"][0], id=f"t{i}") for i in range(9)]
    cols = {k: np.zeros(3) for k in ("time_s", "north_m", "east_m", "heading_rad", "u_mps",
                                     "v_mps", "r_radps")}
    for k in ("throttle", "gear", "shaft_rpm", "angle_rad"):
        cols[k] = [np.zeros(3)] * 9
    with pytest.raises(ValueError, match="thrusters"):
        _core.actuator_tau(json.dumps(v), cols)


@pytest.fixture(scope="module")
def boat_log() -> pd.DataFrame:
    scn = ww.load_scenario("thesis-facing").with_changes(duration_s=120.0)
    return ww.simulate(scn).without_truth().frame


def kalman(frame, method="kalman"):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = ww.estimate(frame, "thesis-30ft", methods=[method])[method]
    return r, [str(x.message) for x in w if issubclass(x.category, LogWarning)]


@pytest.mark.parametrize("what,change,rows_lost", [
    ("one missing time", lambda g: g.loc[100, "time_s"].__class__ and g.__setitem__(
        "time_s", g["time_s"].where(g.index != 100)), 1),
    ("one stamp of 1e300", lambda g: g.__setitem__(
        "time_s", g["time_s"].where(g.index != 600, 1e300)), 1),
    ("one infinite stamp", lambda g: g.__setitem__(
        "time_s", g["time_s"].where(g.index != 600, np.inf)), 1),
    ("text in a number column", lambda g: g.__setitem__(
        "heading_deg", g["heading_deg"].astype(object).where(g.index != 10, "abc")), 1),
    ("a throttle of 1e9", lambda g: g.__setitem__(
        "port_throttle_pct", g["port_throttle_pct"].where(g.index != 50, 1e9)), 1),
    ("a gear of 7", lambda g: g.__setitem__(
        "stbd_gear", g["stbd_gear"].where(g.index != 60, 7)), 1),
    ("an empty heading", lambda g: g.__setitem__(
        "heading_deg", g["heading_deg"].where(g.index != 70)), 1),
    ("an infinite velocity", lambda g: g.__setitem__(
        "u_mps", g["u_mps"].where(g.index != 80, np.inf)), 0),  # the baseline reads no u
    ("an infinite throttle", lambda g: g.__setitem__(
        "port_throttle_pct", g["port_throttle_pct"].where(g.index != 90, np.inf)), 1),
    ("a heading of -inf", lambda g: g.__setitem__(
        "heading_deg", g["heading_deg"].where(g.index != 95, -np.inf)), 1),
])
def test_a_bad_value_costs_its_own_sample_with_a_warning(boat_log, what, change, rows_lost):
    ref, _ = kalman(boat_log, "baseline")  # the baseline marks every sample it skips
    g = boat_log.copy()
    change(g)
    r, warned = kalman(g, "baseline")
    assert len(warned) == 1, warned
    if what.startswith(("an infinite", "a heading of -inf")):
        assert "infinite value (first" in warned[0] and "read as missing" in warned[0], warned
    assert int(r.skipped.sum()) - int(ref.skipped.sum()) == rows_lost
    assert abs((r.final()["weather_from_deg"] - ref.final()["weather_from_deg"] + 180) % 360
               - 180) < 1.0


def test_empty_cells_are_named_with_their_count_and_first_row(boat_log):
    g = boat_log.copy()
    g["heading_deg"] = g["heading_deg"].where((g.index < 200) | (g.index >= 230))
    g["stbd_throttle_pct"] = g["stbd_throttle_pct"].where(g.index != 500)
    g["r_dps"] = np.nan  # optional: its absence is no defect
    r, warned = kalman(g, "baseline")
    assert warned == ["log: empty cells in heading_deg (30 rows), stbd_throttle_pct (1 row), "
                      "first at row 200; expected a number in each row (a method skips a "
                      "sample that lacks a signal it reads)"]
    assert r.skipped[200:230].all() and r.skipped[500] and not r.skipped[240:499].any()


def test_a_backward_time_jump_skips_the_rows_behind_and_keeps_the_rest(boat_log):
    g = boat_log.copy()
    g.loc[500:, "time_s"] -= 30.0
    r, warned = kalman(g, "baseline")
    assert any("backwards" in w for w in warned)
    # the clock went back 30 s at row 500: the longer consistent stretch (rows 500 on) is
    # the log's time, the shorter one before it is skipped, nothing else
    assert r.skipped[:500].all() and not r.skipped[510:].any()
    g.loc[:1000, "time_s"] -= 30.0  # now the stretch after the step is the shorter one
    g.loc[500:1000, "time_s"] += 30.0
    g.loc[1001:, "time_s"] -= 30.0
    r, _ = kalman(g, "baseline")
    assert r.skipped[1001:].all() and not r.skipped[10:1000].any()


@pytest.mark.parametrize("what,frame_of", [
    ("no rows", lambda f: f.iloc[:0]),
    ("no time at all", lambda f: f.assign(time_s=np.nan)),
    ("time running backwards throughout", lambda f: f.iloc[::-1].reset_index(drop=True)),
    ("time standing still", lambda f: f.assign(time_s=5.0)),
])
def test_a_log_with_nothing_to_estimate_from_says_so(boat_log, what, frame_of):
    with pytest.raises(LogError, match="log: "):
        kalman(frame_of(boat_log))


def test_estimation_in_blocks_equals_one_pass(boat_log, tmp_path, monkeypatch):
    est = sys.modules["windward.estimate"]  # the package's `estimate` is the function
    whole = ww.estimate(boat_log, "thesis-30ft", methods="all")
    monkeypatch.setattr(est, "BLOCK_ROWS", 97)  # many blocks, none aligned with anything
    blocks = ww.estimate(boat_log, "thesis-30ft", methods="all")
    p = tmp_path / "log.parquet"
    ww.Log(boat_log).write(p)
    from_file = estimate_file(p, "thesis-30ft", methods="all")
    assert BLOCK_ROWS > 97
    for m, r in whole.items():
        for other in (blocks[m], from_file[m]):
            np.testing.assert_allclose(other.weather_from_deg, r.weather_from_deg,
                                       rtol=0, atol=1e-12, equal_nan=True)
            np.testing.assert_allclose(other.sigma_deg, r.sigma_deg, rtol=0, atol=1e-12,
                                       equal_nan=True)
            assert (other.status == r.status).all()
            np.testing.assert_allclose(other.extra["actuator_yaw_moment_nm"],
                                       r.extra["actuator_yaw_moment_nm"], atol=1e-9)


def test_estimate_command_on_bad_logs(tmp_path, boat_log):
    empty = tmp_path / "empty.parquet"
    ww.Log(boat_log.iloc[:0]).write(empty)
    one_line_error(cli("estimate", str(empty), "--vessel", "thesis-30ft"), "no rows")
    header = tmp_path / "header.csv"
    header.write_text(",".join(boat_log.columns) + "\n")
    one_line_error(cli("estimate", str(header), "--vessel", "thesis-30ft"), "no rows")
    upper = tmp_path / "LOG.PARQUET"
    ww.Log(boat_log).write(upper)
    r = cli("estimate", str(upper), "--vessel", "thesis-30ft", "--method", "baseline")
    assert r.returncode == 0, r.stderr
    strings = tmp_path / "strings.csv"
    g = boat_log.astype({"heading_deg": object})
    g.loc[5, "heading_deg"] = "abc"
    g.to_csv(strings, index=False)
    r = cli("estimate", str(strings), "--vessel", "thesis-30ft", "--method", "baseline")
    assert r.returncode == 0
    assert "warning: log: heading_deg has 1 value that is not a number" in r.stderr
    assert "Traceback" not in r.stderr
    (tmp_path / "out.csv").mkdir()
    for args, words in [
        (("--method", ","), ["method"]), (("--rls", "nan"), ["rls", "nan"]),
        (("--plot", "x.xyz"), ["--plot", ".xyz"]),
        (("-o", str(tmp_path / "out.csv")), ["--output", "directory"]),
        (("-o", str(upper / "x.csv")), ["is a file"]),
    ]:
        one_line_error(cli("estimate", str(upper), "--vessel", "thesis-30ft", *args), *words)


def test_a_log_without_a_drives_helm_signals_names_what_it_has(boat_log):
    # a reader that found only rpm and steering (as the NMEA 2000 sample gives)
    rpm_only = boat_log.drop(columns=["port_throttle_pct", "port_gear"]).assign(
        port_shaft_rpm=1000.0)
    with pytest.raises(LogError) as e:
        ww.estimate(rpm_only, "thesis-30ft", methods=["baseline"])
    msg = str(e.value)
    assert "['port']" in msg and "port_throttle_pct" in msg and "port_gear" in msg
    assert "has of them only ['port_shaft_rpm', 'port_steering_deg']" in msg, msg
    # other names for the drives: the log's own thrusters are named
    renamed = boat_log.rename(columns=lambda c: c.replace("port_", "p1_").replace(
        "stbd_", "p2_"))
    with pytest.raises(LogError, match=r"has thrusters \['p1', 'p2'\]"):
        ww.estimate(renamed, "thesis-30ft", methods=["baseline"])


def test_command_line_values_out_of_range_are_one_line(tmp_path):
    log = tmp_path / "f.parquet"
    ww.Log(pd.DataFrame({"time_s": [0.0, 1.0]})).write(log)
    for args, words in [
        (("import", str(log), "--rate", "-1"), ["--rate", "-1"]),
        (("import", str(log), "--rate", "nan"), ["--rate", "nan"]),
        (("import", str(log), "--rate", "0"), ["--rate"]),
        (("import", str(log), "--rate", "1e6"), ["--rate"]),
        (("import", str(log), "--thrusters", "Port Side"), ["--thrusters", "Port Side"]),
        (("import", str(log), "-o", str(tmp_path)), ["--output"]),
        (("trials", "--vessel", "thesis-30ft", "--seed", "-1"), ["--seed", "-1"]),
        (("trials", "--vessel", "thesis-30ft", "-o", str(log)), ["--output", "is a file"]),
        (("bench", "--seeds", "-1"), ["--seeds"]), (("bench", "--seeds", "0"), ["--seeds"]),
        (("bench", "--workers", "0"), ["--workers"]),
        (("simulate", "thesis-facing", "-o", str(log / "x.csv")), ["is a file"]),
        (("live", "--signalk", "ws://127.0.0.1:9", "--vessel", "thesis-30ft",
          "--page-port", "99999"), ["--page-port", "99999"]),
    ]:
        one_line_error(cli(*args), *words)


def test_a_full_disk_is_one_line(tmp_path, monkeypatch):
    import errno

    import pyarrow.parquet as pq

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pq, "write_table", full)
    with pytest.raises(LogError, match="No space left on device") as e:
        ww.Log(pd.DataFrame({"time_s": [0.0]})).write(tmp_path / "x.parquet")
    assert "\n" not in str(e.value)
    assert not list(tmp_path.iterdir())  # no half-written file left behind


def test_replay_backs_off_like_live():
    from windward.live import Backoff

    b = Backoff(0.5, 8.0)
    assert [b.step() for _ in range(7)] == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0]
    b.reset()
    assert b.step() == 0.5
    import inspect

    from windward.live import replay

    assert inspect.signature(replay).parameters["backoff_s"].default == (0.5, 8.0)


def test_a_streaming_sample_with_a_misspelt_key_is_refused_by_name():
    est = ww.streaming("thesis-30ft", method="kalman")
    with pytest.raises(ValueError, match="unknown column 'heading' \\(did you mean heading_deg") \
            as e:
        est.update({"heading": 30.0, "time_s": 0.0})
    assert "\n" not in str(e.value)
    assert est.update({"heading_deg": 30.0, "time_s": 0.0})["skipped"]  # known keys: fine
    # the core's own form, as the live bridge sends it, is checked by the core
    with pytest.raises(ValueError, match="unknown key \"heading\""):
        est.update_core({"heading": 0.5, "time_s": 0.0})
    # the old argument order says what changed
    with pytest.raises(ww.ConfigError, match="vessel first"):
        ww.streaming("kalman", method="kalman")
