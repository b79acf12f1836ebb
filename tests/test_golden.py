"""Golden vectors (issue 16): the estimates of every method on a committed short log, the
same file the Rust tests check (crates/windward-core/tests/golden.rs), through the bindings
to 1e-9. Written by scripts/make_golden.py; a change of an estimate shows here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from windward import _core

DIR = Path(__file__).resolve().parent.parent / "crates/windward-core/tests/data/golden"
METHODS = ("baseline", "baseline-gain-free", "passive-observer", "disturbance-velocity",
           "kalman", "kalman-ned")


def _columns() -> tuple[dict, str]:
    vjson = (DIR / "vessel.json").read_text()
    n = len(json.loads(vjson)["thrusters"])
    f = pd.read_csv(DIR / "inputs.csv")
    cols = {k: f[k].to_numpy(dtype=float) for k in
            ("time_s", "north_m", "east_m", "heading_rad", "u_mps", "v_mps", "r_radps")}
    for key in ("throttle", "gear", "shaft_rpm", "angle_rad"):
        cols[key] = [f[f"{key}_{i}"].to_numpy(dtype=float) for i in range(n)]
    return cols, vjson


@pytest.mark.parametrize("method", METHODS)
def test_the_bindings_give_the_golden_estimates(method):
    cols, vjson = _columns()
    got = _core.estimate(json.dumps({"name": method}), vjson, cols)
    want = pd.read_csv(DIR / f"expected-{method}.csv")
    for key in ("weather_from_rad", "relative_rad", "force_n", "sigma_rad", "misfit"):
        np.testing.assert_allclose(np.asarray(got[key], dtype=float), want[key].to_numpy(),
                                   rtol=1e-9, atol=1e-9, equal_nan=True, err_msg=key)
    np.testing.assert_array_equal(np.asarray(got["status"], dtype=int), want["status"])
    np.testing.assert_array_equal(np.asarray(got["skipped"], dtype=int), want["skipped"])
    # and the vectors say something: most rows carry a direction after the first seconds
    assert np.isfinite(want["weather_from_rad"]).mean() > 0.8
