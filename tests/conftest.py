"""Shared helpers of the Python tests."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import windward as ww
from windward.angles import signed_deg

ROOT = Path(__file__).resolve().parent.parent
SETUP = "scripts/install-test-deps (the README's test command runs it)"


def chromium_path() -> str:
    """Debian's Chromium (or $WINDWARD_CHROMIUM); a missing browser fails the test, since a
    skipped browser test would let CI pass without it."""
    for c in (os.environ.get("WINDWARD_CHROMIUM"), "chromium", "chromium-browser"):
        if c and (found := shutil.which(c)):
            return found
    pytest.fail(f"chromium: not found; expected Debian's chromium, installed by {SETUP}")


def signalk_server_path() -> Path:
    """The signalk-server that tests/signalk/package-lock.json pins (or
    $WINDWARD_SIGNALK_SERVER)."""
    p = Path(os.environ.get("WINDWARD_SIGNALK_SERVER") or
             ROOT / "tests/signalk/node_modules/signalk-server/bin/signalk-server")
    if not p.exists():
        pytest.fail(f"signalk-server: {p} not found; expected it installed by {SETUP}")
    return p


def quiet_sensors() -> dict:
    """Sensors without noise, bias or dropouts."""
    return {
        "gnss_position": {"noise_std_m": 0.0, "time_constant_s": 0.0},
        "velocity": {"noise_std_mps": 0.0},
        "heading": {"noise_std_deg": 0.0},
        "yaw_rate": {"noise_std_dps": 0.0},
    }


def circular_diff_deg(a, b):
    """Smallest signed difference a - b in degrees."""
    return signed_deg(np.asarray(a) - np.asarray(b))


@pytest.fixture(scope="session")
def facing_log() -> ww.Log:
    return ww.simulate("thesis-facing")


def rotate_ne(north, east, theta_rad):
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    n, e = np.asarray(north), np.asarray(east)
    return c * n - s * e, s * n + c * e
