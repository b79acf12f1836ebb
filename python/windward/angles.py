"""Angle wrapping, in one place (docs/conventions.md).

Compass directions are in [0, 360); signed differences in [-180, 180), the core's
``angle::ssa`` (Fossen's smallest signed angle) in degrees, so that a relative bearing
computed here equals the one the core reports. Scalars or numpy arrays alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def compass_deg(deg: Any) -> Any:
    """A direction wrapped to [0, 360)."""
    out = np.mod(deg, 360.0)
    return float(out) if np.ndim(out) == 0 else out


def signed_deg(deg: Any) -> Any:
    """An angle wrapped to [-180, 180): the smallest signed angle (the core's ``ssa``)."""
    out = np.mod(np.add(deg, 180.0), 360.0) - 180.0
    return float(out) if np.ndim(out) == 0 else out


def circular_mean_deg(deg: Any) -> float:
    """The circular mean of directions, [0, 360) (NaN when there are none)."""
    a = np.radians(np.asarray(deg, dtype=float))
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return float("nan")
    return compass_deg(np.degrees(np.arctan2(np.sin(a).mean(), np.cos(a).mean())))
