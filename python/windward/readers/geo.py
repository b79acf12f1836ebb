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
