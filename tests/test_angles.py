"""One home for angle wrapping in Python (issue 16): windward.angles, equal to the core's
ssa, and no module wraps angles by hand."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import windward as ww
from windward.angles import circular_mean_deg, compass_deg, signed_deg

PACKAGE = Path(ww.__file__).parent


def test_the_intervals_are_the_cores():
    assert signed_deg(180.0) == -180.0 and signed_deg(-180.0) == -180.0
    assert signed_deg(179.5) == 179.5 and compass_deg(-10.0) == 350.0
    assert compass_deg(360.0) == 0.0
    x = np.linspace(-1000.0, 1000.0, 2001)
    s = signed_deg(x)
    assert ((s >= -180.0) & (s < 180.0)).all()
    np.testing.assert_allclose(np.cos(np.radians(s)), np.cos(np.radians(x)), atol=1e-12)
    assert circular_mean_deg([350.0, 10.0, np.nan]) == pytest.approx(0.0, abs=1e-9) or \
        circular_mean_deg([350.0, 10.0, np.nan]) == pytest.approx(360.0, abs=1e-9)


def test_the_relative_bearing_here_equals_the_one_the_core_reports():
    log = ww.simulate("thesis-quarter-turn")
    r = ww.estimate(log, "thesis-30ft", methods=["kalman"])["kalman"]
    ok = np.isfinite(r.weather_from_deg)
    mine = signed_deg(r.weather_from_deg[ok] - log["heading_deg"].to_numpy()[ok])
    np.testing.assert_allclose(mine, r.relative_deg[ok], atol=1e-9)


def test_no_module_wraps_angles_by_hand():
    by_hand = re.compile(r"%\s*360|%\s*\(2(\.0)?\s*\*\s*math\.pi\)")
    offenders = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                 if p.name != "angles.py" and by_hand.search(p.read_text())]
    assert offenders == []
