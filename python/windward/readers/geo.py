"""The derivations every reader and the live bridge share, written once: latitude and
longitude to NED metres about an origin and back, the velocity over ground into the body
frame (from SOG and COG, or from NED components), and the true heading from a magnetic one.

Scalars or numpy arrays alike; angles in radians except where a name says degrees.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Mean Earth radius, m (a local tangent plane: the error is below 1 m within 100 km)
EARTH_RADIUS_M = 6_371_000.0
#: Below this speed over ground a missing course means at rest, m/s
REST_SPEED_MPS = 0.05


def ned_from_latlon_m(lat_deg: Any, lon_deg: Any, lat0_deg: float, lon0_deg: float
                      ) -> tuple[Any, Any]:
    """North and east metres of a position about the origin (lat0, lon0)."""
    north = np.radians(np.subtract(lat_deg, lat0_deg)) * EARTH_RADIUS_M
    east = np.radians(np.subtract(lon_deg, lon0_deg)) * EARTH_RADIUS_M * math.cos(
        math.radians(lat0_deg))
    return north, east


def latlon_from_ned_deg(north_m: Any, east_m: Any, lat0_deg: float, lon0_deg: float
                        ) -> tuple[Any, Any]:
    """The inverse of :func:`ned_from_latlon_m`."""
    lat = lat0_deg + np.degrees(np.divide(north_m, EARTH_RADIUS_M))
    lon = lon0_deg + np.degrees(np.divide(east_m, EARTH_RADIUS_M * math.cos(
        math.radians(lat0_deg))))
    return lat, lon


def body_from_sog_cog_mps(sog_mps: Any, cog_rad: Any, heading_rad: Any) -> tuple[Any, Any]:
    """Surge and sway from speed and course over ground: the vector however slow (at DP
    speeds, 0.02-0.08 m/s, its course is noisy but its sway is real). A missing course is a
    known direction only at rest (speed at or below :data:`REST_SPEED_MPS`)."""
    beta = np.subtract(cog_rad, heading_rad)
    beta = np.where(np.isnan(beta) & (np.asarray(sog_mps) <= REST_SPEED_MPS), 0.0, beta)
    return np.multiply(sog_mps, np.cos(beta)), np.multiply(sog_mps, np.sin(beta))


def sog_cog_from_body(u_mps: Any, v_mps: Any, heading_rad: Any) -> tuple[Any, Any]:
    """The inverse of :func:`body_from_sog_cog_mps`: speed over ground, course in [0, 2 pi)."""
    return (np.hypot(u_mps, v_mps),
            np.mod(np.add(heading_rad, np.arctan2(v_mps, u_mps)), 2.0 * math.pi))


def body_from_ned_mps(v_north_mps: Any, v_east_mps: Any, heading_rad: Any
                      ) -> tuple[Any, Any]:
    """Surge and sway from the velocity's NED components (a GNSS receiver's, an EKF's)."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return (np.multiply(v_north_mps, c) + np.multiply(v_east_mps, s),
            -np.multiply(v_north_mps, s) + np.multiply(v_east_mps, c))


def true_heading(magnetic: Any, variation: Any = 0.0, deviation: Any = 0.0) -> Any:
    """A true heading from a magnetic one: plus the deviation (compass to magnetic) and the
    variation (magnetic to true), east positive; in whatever unit they share."""
    return np.add(np.add(magnetic, deviation), variation)


#: The span of the fixes a velocity is taken from when a log has none, s: long beside the
#: receiver's white noise, short beside a 20 s window of the calibration's balance.
FIX_VELOCITY_SPAN_S = 5.0


def velocity_from_fixes(time_s: Any, north_m: Any, east_m: Any, heading_rad: Any,
                        span_s: float = FIX_VELOCITY_SPAN_S) -> tuple[np.ndarray, np.ndarray]:
    """Surge and sway over ground from the position fixes alone (a log with no SOG and COG
    and no speed log), for the offline fits: the fixes' slope by a centred quadratic
    Savitzky-Golay fit over ``span_s`` (scipy's ``savgol_filter``, on a uniform grid at the
    log's median step, the fixes interpolated onto it), turned into the body with the
    heading. NaN where a sample has no heading or no fix within half the span. Centred, so
    not for a live filter (the Kalman filters learn the velocity from the fixes
    themselves)."""
    from scipy.signal import savgol_filter

    t = np.asarray(time_s, dtype=float)
    n, e = np.asarray(north_m, dtype=float), np.asarray(east_m, dtype=float)
    nan = np.full(len(t), np.nan)
    fix = np.isfinite(t) & np.isfinite(n) & np.isfinite(e)
    if fix.sum() < 3:
        return nan, nan.copy()
    tf = t[fix]
    order = np.argsort(tf)
    tf, nf, ef = tf[order], n[fix][order], e[fix][order]
    step = float(np.median(np.diff(tf))) if len(tf) > 1 else 0.0
    if not step > 0.0:
        return nan, nan.copy()
    points = max(int(round(span_s / step)) | 1, 5)  # odd, at least a quadratic's 3 + 2
    grid = np.arange(tf[0], tf[-1] + 0.5 * step, step)
    if len(grid) < points:
        return nan, nan.copy()
    vn = savgol_filter(np.interp(grid, tf, nf), points, 2, deriv=1, delta=step)
    ve = savgol_filter(np.interp(grid, tf, ef), points, 2, deriv=1, delta=step)
    ok = np.isfinite(t)
    vn_t = np.where(ok, np.interp(np.where(ok, t, grid[0]), grid, vn), np.nan)
    ve_t = np.where(ok, np.interp(np.where(ok, t, grid[0]), grid, ve), np.nan)
    # a sample with no fix within half the span (a gap, or beyond the ends) has no velocity
    i = np.clip(np.searchsorted(tf, np.where(ok, t, tf[0])), 1, len(tf) - 1)
    near = np.minimum(np.abs(t - tf[i - 1]), np.abs(tf[i] - t))
    far = ~ok | (near > 0.5 * span_s) | (t < tf[0]) | (t > tf[-1])
    u, v = body_from_ned_mps(vn_t, ve_t, np.asarray(heading_rad, dtype=float))
    return np.where(far, np.nan, u), np.where(far, np.nan, v)
