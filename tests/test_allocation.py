"""Thrust allocation reproduces random feasible demands for every preset."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import windward as ww
from windward import _core


def _thruster_limits(t):
    m = t.map
    if m.kind == "linear":
        return m.idle_ahead_n + m.gain_n, m.idle_astern_n + m.reverse_factor * m.gain_n
    return m.k_ahead_n_per_rpm2 * m.max_rpm**2, m.k_astern_n_per_rpm2 * m.max_rpm**2


def _tau(t, thrust_n, alpha_rad):
    fx, fy = thrust_n * math.cos(alpha_rad), thrust_n * math.sin(alpha_rad)
    return np.array([fx, fy, t.x_m * fy - t.y_m * fx])


def _random_feasible_demand(vessel, draw):
    """tau of random thrusts (within 30 % of each limit) and angles within the mounts' range."""
    tau = np.zeros(3)
    for t in vessel.thrusters:
        ahead, astern = _thruster_limits(t)
        frac = draw(st.floats(-1.0, 1.0))
        thrust = 0.3 * frac * (ahead if frac >= 0 else astern)
        if t.mount.kind == "steerable":
            delta = draw(st.floats(-t.mount.max_steering_deg, t.mount.max_steering_deg))
            alpha = -math.radians(delta)
        elif t.mount.kind == "azimuth":
            alpha = math.radians(draw(st.floats(-180.0, 180.0)))
        else:
            alpha = math.radians(t.mount.angle_deg)
        tau += _tau(t, thrust, alpha)
    return tau


VESSELS = {name: ww.load_vessel(name) for name in ww.vessel_presets()}


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(sorted(VESSELS)), data=st.data())
def test_allocation_reproduces_random_feasible_demands(name, data):
    vessel = VESSELS[name]
    demand = _random_feasible_demand(vessel, data.draw)
    res = _core.allocate(vessel.to_core_json(), demand.tolist())
    achieved = np.array(res["achieved"])
    scale = np.array([1.0, 1.0, 1.0 / vessel.length_m])  # moments compared as force x length
    err = np.abs((achieved - demand) * scale).max()
    capacity = sum(max(_thruster_limits(t)) for t in vessel.thrusters)
    tol = 1e-6 * np.abs(demand * scale).max() + 1e-9 * capacity
    assert err <= tol, f"{name}: demand {demand}, achieved {achieved}"
    assert not res["saturated"]
    # every thruster within its limits
    for t, thrust, alpha in zip(vessel.thrusters, res["thrust_n"], res["alpha_rad"], strict=True):
        ahead, astern = _thruster_limits(t)
        assert -astern - 1e-9 <= thrust <= ahead + 1e-9
        if t.mount.kind == "steerable":
            assert abs(math.degrees(alpha)) <= t.mount.max_steering_deg + 1e-9


def test_pure_sway_on_twin_outboards_uses_toed_drives():
    """A joystick's sideways push: one drive ahead, one astern, thrust lines through the pivot."""
    v = VESSELS["thesis-30ft"]
    res = _core.allocate(v.to_core_json(), [0.0, 500.0, 0.0])
    np.testing.assert_allclose(res["achieved"], [0.0, 500.0, 0.0], atol=1e-6)
    t_port, t_stbd = res["thrust_n"]
    assert t_port > 0 > t_stbd
    assert not res["saturated"]


def test_demand_beyond_capacity_is_scaled_in_its_own_direction_and_flagged():
    v = VESSELS["supply"]
    demand = np.array([5e6, 2e6, 0.0])
    res = _core.allocate(v.to_core_json(), demand.tolist())
    achieved = np.array(res["achieved"])
    assert res["saturated"]
    assert np.linalg.norm(achieved[:2]) < np.linalg.norm(demand[:2])
    cos = achieved[:2] @ demand[:2] / np.linalg.norm(achieved[:2]) / np.linalg.norm(demand[:2])
    assert cos > 1 - 1e-9


def test_underactuated_otter_gives_least_squares_answer():
    v = VESSELS["otter"]
    res = _core.allocate(v.to_core_json(), [50.0, 30.0, 5.0])
    # no sway force can be made; surge and yaw are met
    np.testing.assert_allclose(res["achieved"], [50.0, 0.0, 5.0], atol=1e-6)
