"""The derivations the readers and the live bridge share (windward.readers.geo): one home,
and each the inverse of its counterpart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from windward.readers import geo

RNG = np.random.default_rng(7)


def test_positions_round_trip_and_a_minute_of_latitude_is_a_nautical_mile():
    lat0, lon0 = 57.7, 11.9
    n, e = RNG.normal(0, 500, 50), RNG.normal(0, 500, 50)
    lat, lon = geo.latlon_from_ned_deg(n, e, lat0, lon0)
    n2, e2 = geo.ned_from_latlon_m(lat, lon, lat0, lon0)
    np.testing.assert_allclose(n2, n, atol=1e-6)
    np.testing.assert_allclose(e2, e, atol=1e-6)
    north, _ = geo.ned_from_latlon_m(lat0 + 1 / 60, lon0, lat0, lon0)
    assert north == pytest.approx(1852.0, rel=0.002)


def test_velocities_round_trip_in_every_direction_and_at_dp_speeds():
    u, v = RNG.normal(0, 0.05, 200), RNG.normal(0, 0.05, 200)  # DP speeds
    psi = RNG.uniform(0, 2 * math.pi, 200)
    sog, cog = geo.sog_cog_from_body(u, v, psi)
    u2, v2 = geo.body_from_sog_cog_mps(sog, cog, psi)
    np.testing.assert_allclose(u2, u, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    # the NED components: the same body velocity
    vn, ve = u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi)
    u3, v3 = geo.body_from_ned_mps(vn, ve, psi)
    np.testing.assert_allclose(u3, u, atol=1e-12)
    np.testing.assert_allclose(v3, v, atol=1e-12)
    # no course: a direction only at rest
    u4, v4 = geo.body_from_sog_cog_mps(np.array([0.03, 0.5]), np.array([np.nan, np.nan]), 0.0)
    assert (u4[0], v4[0]) == (0.03, 0.0) and np.isnan(u4[1])


def test_the_live_bridge_uses_the_readers_derivations():
    from windward import live
    from windward.readers import EARTH_RADIUS_M

    assert EARTH_RADIUS_M is geo.EARTH_RADIUS_M
    for name in ("ned_from_latlon_m", "body_from_sog_cog_mps", "latlon_from_ned_deg",
                 "sog_cog_from_body", "true_heading"):
        assert getattr(live, name) is getattr(geo, name)
    assert not hasattr(live, "EARTH_RADIUS_M")
