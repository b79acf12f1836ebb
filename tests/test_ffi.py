"""The core through its C ABI (issue 15): the library built by cargo, the C example
(examples/c/estimate_csv.c) built with the system C compiler and linked to it statically,
its estimates equal to the Python batch estimate on a simulated log, for every method."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import windward as ww
from windward import _core
from windward.estimate import load_arx

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
pytestmark = pytest.mark.skipif(CC is None or shutil.which("cargo") is None,
                                reason="needs cargo and a C compiler")


def _target_dir() -> Path:
    meta = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps"],
                          cwd=ROOT, capture_output=True, text=True, check=True)
    return Path(json.loads(meta.stdout)["target_directory"])


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    subprocess.run(["cargo", "build", "-q", "--release", "-p", "windward-ffi"], cwd=ROOT,
                   check=True)
    exe = tmp_path_factory.mktemp("c") / "estimate_csv"
    subprocess.run([CC, "-O2", "-Wall", "-Wextra", "-Werror", "-std=c11",
                    "-D_POSIX_C_SOURCE=200809L", f"-I{ROOT / 'crates/windward-ffi/include'}",
                    str(ROOT / "examples/c/estimate_csv.c"),
                    str(_target_dir() / "release" / "libwindward.a"),
                    "-lm", "-lpthread", "-ldl", "-o", str(exe)], check=True)
    return exe


def _vessel_file(tmp: Path, name: str) -> Path:
    """The vessel in the core's form, as the command line writes it."""
    path = tmp / f"{name}.json"
    subprocess.run([sys.executable, "-m", "windward.cli", "vessels", name, "--core", "-o",
                    str(path)], check=True, capture_output=True)
    return path


def _log(tmp: Path, scenario: str, seconds: float) -> Path:
    path = tmp / f"{scenario}.csv"
    ww.simulate(ww.load_scenario(scenario).with_changes(duration_s=seconds)).write(path)
    return path


def _run(exe: Path, vessel: Path, method: str, log: Path, *flags: str) -> pd.DataFrame:
    p = subprocess.run([str(exe), *flags, str(vessel), method, str(log)], capture_output=True,
                       text=True, check=False)
    assert p.returncode == 0, p.stderr
    assert "us per sample" in p.stderr
    return pd.read_csv(pd.io.common.StringIO(p.stdout))


def _same(c: pd.DataFrame, r, what: str) -> None:
    for key in ("weather_from_deg", "relative_deg", "sigma_deg", "force_n"):
        a, b = np.asarray(getattr(r, key), float), c[key].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), (what, key)
        ok = np.isfinite(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-9, (what, key)
    assert list(np.asarray(r.status).astype(str)) == list(c["status"]), what
    for key in ("suggested_heading_deg", "thrust_saving_pct"):
        a, b = r.extra[key], c[key].to_numpy(float)
        assert np.array_equal(np.isnan(a), np.isnan(b)), (what, key)
        ok = np.isfinite(a)
        assert np.max(np.abs(a[ok] - b[ok]), initial=0.0) <= 1e-9, (what, key)


def test_the_c_example_equals_the_batch_estimate_for_every_method(example, tmp_path):
    vessel = _vessel_file(tmp_path, "thesis-30ft")
    log = _log(tmp_path, "thesis-quarter-turn", 150.0)
    boat = ww.Log.read(log)
    for name in _core.METHOD_NAMES:
        method = name
        if name == "arx":  # its model goes in the method's JSON
            method = json.dumps({"name": "arx", "arx": load_arx("thesis-30ft")})
        r = ww.estimate(boat, "thesis-30ft", methods=[name])[name]
        _same(_run(example, vessel, method, log, "--thrust-advice"), r, name)
    # without the thrust advice: the same estimate and heading, and no saving computed
    c = _run(example, vessel, "kalman", log)
    r = ww.estimate(boat, "thesis-30ft", methods=["kalman"])["kalman"]
    assert np.isnan(c["thrust_saving_pct"]).all()
    np.testing.assert_allclose(c["suggested_heading_deg"], r.extra["suggested_heading_deg"],
                               atol=1e-9, rtol=0)
    assert np.isfinite(c["suggested_heading_deg"]).any()


def test_rpm_maps_and_azimuths_go_through_too(example, tmp_path):
    vessel = _vessel_file(tmp_path, "supply")
    log = _log(tmp_path, "supply-hold", 120.0)
    r = ww.estimate(ww.Log.read(log), "supply", methods=["kalman"])["kalman"]
    _same(_run(example, vessel, "kalman", log, "--thrust-advice"), r, "supply kalman")


def test_a_bad_vessel_or_method_is_one_line_and_no_crash(example, tmp_path):
    log = _log(tmp_path, "thesis-facing", 20.0)
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "x", "length_m": -1}')
    p = subprocess.run([str(example), str(bad), "kalman", str(log)], capture_output=True,
                       text=True, check=False)
    assert p.returncode == 1 and p.stderr.startswith("error: vessel"), p.stderr
    assert p.stderr.count("\n") == 1
    vessel = _vessel_file(tmp_path, "thesis-30ft")
    p = subprocess.run([str(example), str(vessel), "kalmann", str(log)], capture_output=True,
                       text=True, check=False)
    assert p.returncode == 1 and "kalmann" in p.stderr and "one of" in p.stderr, p.stderr
