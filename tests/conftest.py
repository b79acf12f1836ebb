"""Shared helpers of the Python tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

import windward as ww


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
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0


@pytest.fixture(scope="session")
def facing_log() -> ww.Log:
    return ww.simulate("thesis-facing")


def rotate_ne(north, east, theta_rad):
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    n, e = np.asarray(north), np.asarray(east)
    return c * n - s * e, s * n + c * e
