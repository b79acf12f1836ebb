"""The command line: it works, and bad input gives one line on stderr and exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import windward as ww


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "windward.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_simulate_writes_parquet_and_csv(tmp_path):
    for name in ("log.parquet", "log.csv"):
        r = run("simulate", "thesis-facing", "-o", str(tmp_path / name), "--seed", "5")
        assert r.returncode == 0, r.stderr
        assert "hold radius" in r.stdout
    pq = ww.Log.read(tmp_path / "log.parquet")
    csv = ww.Log.read(tmp_path / "log.csv")
    assert pq.metadata["scenario"]["seed"] == 5
    assert list(pq.frame.columns) == list(csv.frame.columns)
    pd.testing.assert_frame_equal(pq.frame, csv.frame, check_dtype=False, rtol=1e-9)


def test_vessels_and_scenarios_list_and_show(tmp_path):
    r = run("vessels")
    assert r.returncode == 0 and all(n in r.stdout for n in ww.vessel_presets())
    r = run("vessels", "supply")
    assert r.returncode == 0 and "main_port" in r.stdout
    r = run("scenarios")
    assert r.returncode == 0 and "thesis-quarter-turn" in r.stdout
    # a preset written as a vessel file (TOML) to start a boat's own from: it loads back as
    # the same vessel; the core's JSON is not written into a .toml
    mine = tmp_path / "mine.toml"
    r = run("vessels", "supply", "-o", str(mine))
    assert r.returncode == 0, r.stderr
    assert ww.load_vessel(str(mine)) == ww.load_vessel("supply")
    r = run("vessels", "supply", "--core", "-o", str(tmp_path / "core.toml"))
    assert r.returncode == 2 and "expected a .json file with --core" in r.stderr
    # likewise a scenario, its preset boat by name
    r = run("scenarios", "thesis-away", "-o", str(tmp_path / "away.toml"))
    assert r.returncode == 0, r.stderr
    assert 'vessel = "thesis-30ft"' in (tmp_path / "away.toml").read_text()
    assert ww.load_scenario(str(tmp_path / "away.toml")) == ww.load_scenario("thesis-away")
    r = run("scenarios", "thesis-away", "-o", str(tmp_path / "away.json"))
    assert r.returncode == 2 and "expected a .toml file" in r.stderr
    r = run("scenarios", "thesis-away")
    assert r.returncode == 0 and "210" in r.stdout


def test_demo_writes_log_and_picture(tmp_path):
    r = run("demo", "-o", str(tmp_path / "demo"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "demo" / "thesis-quarter-turn.png").stat().st_size > 10_000
    assert (tmp_path / "demo" / "thesis-quarter-turn.parquet").exists()
    assert "weather from" in r.stdout


BAD_SCENARIOS = {
    "missing.toml": ('name = "x"\nvessel = "thesis-30ft"\n', "duration_s: missing"),
    "unknown.toml": ('name = "x"\nvessel = "thesis-30ft"\nduration_s = 5.0\nspeed = 3\n',
                     "speed: unknown key"),
    "negative.toml": ('name = "x"\nvessel = "thesis-30ft"\nduration_s = -5.0\n', "duration_s"),
    "broken.toml": ('name = "x\n', "not valid TOML"),
    "vessel.toml": ('name = "x"\nvessel = "nope.toml"\nduration_s = 5.0\n', "vessel"),
}


@pytest.mark.parametrize("fname", sorted(BAD_SCENARIOS))
def test_bad_scenario_exits_2_with_one_line_and_no_traceback(tmp_path, fname):
    text, expected = BAD_SCENARIOS[fname]
    (tmp_path / fname).write_text(text)
    r = run("simulate", str(tmp_path / fname), "-o", str(tmp_path / "o.parquet"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr + r.stdout
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert expected in lines[0]


def test_bad_vessel_in_scenario_names_the_vessel_field(tmp_path):
    (tmp_path / "v.toml").write_text("name = 'v'\nlength_m = 5\n")
    (tmp_path / "s.toml").write_text('name = "s"\nvessel = "v.toml"\nduration_s = 5.0\n')
    r = run("simulate", str(tmp_path / "s.toml"))
    assert r.returncode == 2 and "vessel.mass: missing" in r.stderr


def test_unknown_output_suffix_exits_2(tmp_path):
    r = run("simulate", "thesis-facing", "-o", str(tmp_path / "o.txt"))
    assert r.returncode == 2 and ".parquet or .csv" in r.stderr


def test_estimate_prints_a_table_and_writes_estimates_and_a_picture(tmp_path):
    log = tmp_path / "log.parquet"
    assert run("simulate", "thesis-away", "-o", str(log)).returncode == 0
    r = run("estimate", str(log), "--vessel", "thesis-30ft", "--method", "all",
            "-o", str(tmp_path / "est.parquet"), "--plot", str(tmp_path / "est.png"))
    assert r.returncode == 0, r.stderr
    for m in ("baseline", "kalman", "arx", "passive-observer", "disturbance-velocity"):
        assert m in r.stdout
    est = pd.read_parquet(tmp_path / "est.parquet")
    assert {"method", "weather_from_deg", "sigma_deg", "status"} <= set(est.columns)
    assert (tmp_path / "est.png").stat().st_size > 20_000
    r = run("estimate", str(log), "--vessel", "thesis-30ft", "--method", "kalman,baseline",
            "--rls", "0.95", "-o", str(tmp_path / "est.csv"))
    assert r.returncode == 0, r.stderr
    assert set(pd.read_csv(tmp_path / "est.csv")["method"]) == {"kalman", "baseline"}


@pytest.mark.parametrize(("args", "expected"), [
    (("--method", "kalmann"), "kalmann"),
    (("--vessel", "supply"), "bow1"),
    (("--rls", "1.5"), "rls_lambda_per_s"),
])
def test_estimate_bad_input_exits_2(tmp_path, args, expected):
    log = tmp_path / "log.parquet"
    run("simulate", "thesis-facing", "-o", str(log))
    base = ["estimate", str(log), "--vessel", "thesis-30ft"]
    r = run(*base, *args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert expected in r.stderr


def test_estimate_names_missing_columns_in_a_csv(tmp_path):
    ww.simulate("thesis-facing").frame.drop(columns=["v_mps"]).to_csv(tmp_path / "l.csv")
    r = run("estimate", str(tmp_path / "l.csv"), "--vessel", "thesis-30ft")
    assert r.returncode == 2 and "v_mps" in r.stderr


def test_trials_then_identify_end_to_end(tmp_path):
    r = run("trials", "--vessel", "thesis-30ft", "-o", str(tmp_path / "t"), "--simulate")
    assert r.returncode == 0, r.stderr
    assert "accelerate-ahead" in (tmp_path / "t" / "checklist.md").read_text()
    ww.load_scenario(tmp_path / "t" / "trials-scenario.toml")
    r = run("identify", str(tmp_path / "t" / "trials.parquet"), "--base", "thesis-30ft",
            "-o", str(tmp_path / "boat.toml"), "--report", str(tmp_path / "rep"),
            "--arx", str(tmp_path / "arx.toml"))
    assert r.returncode == 0, r.stderr
    assert "thrust_gain" in r.stdout and "NRMSE" in r.stdout
    assert ww.load_vessel(tmp_path / "boat.toml").name == "boat"
    assert (tmp_path / "rep" / "parameters.csv").exists()
    r = run("estimate", str(tmp_path / "t" / "trials.parquet"), "--vessel",
            str(tmp_path / "boat.toml"), "--method", "arx", "--arx", str(tmp_path / "arx.toml"))
    assert r.returncode == 0, r.stderr


def test_identify_bad_input_exits_2(tmp_path):
    log = tmp_path / "log.parquet"
    run("simulate", "thesis-facing", "-o", str(log))
    r = run("identify", str(log), "--base", "thesis-30ft", "-o", str(tmp_path / "b.toml"))
    assert r.returncode == 2 and "segment" in r.stderr and "Traceback" not in r.stderr
    r = run("identify", str(tmp_path / "none.parquet"), "--base", "thesis-30ft")
    assert r.returncode == 2 and "no such file" in r.stderr


def test_import_real_logs_and_estimate_accepts_sources(tmp_path):
    data = Path(__file__).parent / "data"
    r = run("import", str(data / "susteranna-actisense-serial-head.raw"), "-o",
            str(tmp_path / "y.parquet"))
    assert r.returncode == 0, r.stderr
    assert "lines" in r.stdout and "used" in r.stdout
    y = ww.Log.read(tmp_path / "y.parquet")
    assert y["heading_deg"].notna().any() and y["port_shaft_rpm"].notna().any()
    r = run("import", str(data / "n2kd-183-merrimac.log"), "-o", str(tmp_path / "m.csv"))
    assert r.returncode == 0, r.stderr
    # an unrecognised file: exit 2, one line
    (tmp_path / "x.txt").write_text("hello\n")
    r = run("import", str(tmp_path / "x.txt"))
    assert r.returncode == 2 and "not recognised" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(("args", "expected"), [
    (("--signalk", "ftp://boat:3000"), "signalk: 'ftp://boat:3000' is not a server address"),
    (("--rate", "0"), "--rate: 0.0"),
    (("--method", "kalmann"), "kalmann"),
    (("--vessel", "no-such-boat"), "no-such-boat"),
])
def test_live_bad_input_exits_2_with_one_line(args, expected, tmp_path):
    base = {"--signalk": "ws://127.0.0.1:9", "--vessel": "thesis-30ft"}
    base.update(dict([args]))
    flat = [x for kv in base.items() for x in kv]
    r = run("live", *flat, "--no-page", "--duration", "2", "--token-file",
            str(tmp_path / "t.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and expected in lines[-1], lines


def test_live_without_a_server_keeps_trying_and_says_why(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = run("live", "--signalk", f"ws://127.0.0.1:{port}", "--vessel", "thesis-30ft",
            "--no-page", "--duration", "2.5", "--token-file", str(tmp_path / "t.json"))
    assert r.returncode == 0, r.stderr
    assert "connection refused; reconnecting in 0.5 s" in r.stderr
    assert "connection refused; reconnecting in 1.0 s" in r.stderr  # backing off


@pytest.mark.parametrize(("log_name", "speed", "expected"), [
    ("log.parquet", "0", "speed: 0.0"),
    ("missing.parquet", "1", "missing.parquet"),
])
def test_replay_bad_input_exits_2(tmp_path, log_name, speed, expected):
    ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=5.0)).write(
        tmp_path / "log.parquet")
    r = run("replay", str(tmp_path / log_name), "--signalk", "ws://127.0.0.1:9", "--vessel",
            "thesis-30ft", "--speed", speed, "--token-file", str(tmp_path / "t.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert expected in r.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_live_stops_on_sigint_or_sigterm_even_started_with_sigint_ignored(sig):
    """A background job starts with SIGINT ignored, and a service manager stops with
    SIGTERM: live must still stop cleanly (it hung until killed when SIGINT was ignored)."""
    import signal
    import time

    p = subprocess.Popen([sys.executable, "-m", "windward.cli", "live", "--signalk",
                          "ws://127.0.0.1:9", "--vessel", "thesis-30ft", "--no-page"],
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(4.0)  # running: reconnecting to a server that is not there
        assert p.poll() is None
        p.send_signal(getattr(signal, sig))
        assert p.wait(15) == 0
        assert "Traceback" not in p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()


def test_the_advice_column_says_a_saving_a_cost_or_the_heading_alone():
    from windward.cli import _advice

    nan = float("nan")
    assert _advice({"suggested_heading_deg": 201.2, "thrust_saving_pct": 91.4}) == "201° −91%"
    # a predicted saving a hair below zero is no saving, and no "−-0%"
    assert _advice({"suggested_heading_deg": 201.2, "thrust_saving_pct": -0.3}) == "201° −0%"
    assert _advice({"suggested_heading_deg": 201.2, "thrust_saving_pct": -5.2}) == "201° +5%"
    assert _advice({"suggested_heading_deg": 201.2, "thrust_saving_pct": nan}) == "201°"
    assert _advice({"suggested_heading_deg": nan, "thrust_saving_pct": nan}) == "–"
