"""The scenario file's rules live in the core (issue 16; ``windward_core::scenario``): the
controller's defaults that follow from the vessel, setpoints that keep omitted values,
helm commands by thruster id, and what does not fit together. Each rule is checked against
the same scenario written out in full, log for log, or by its one-line refusal."""

from __future__ import annotations

import math

import numpy as np
import pytest

import windward as ww
from windward import _core
from windward.errors import ConfigError

BASE = {"name": "t", "vessel": "thesis-30ft", "duration_s": 30.0, "seed": 4,
        "initial": {"heading_deg": 20.0},
        "current": {"speed_mps": 0.3, "to_deg": 250.0},
        "wind": {"speed_mps": 6.0, "from_deg": 100.0}}


def _log(data: dict) -> dict[str, np.ndarray]:
    return _core.simulate(ww.load_scenario(data).to_core_json())


def _same(a: dict, b: dict) -> None:
    la, lb = _log(a), _log(b)
    assert list(la) == list(lb)
    for k in la:
        np.testing.assert_array_equal(la[k], lb[k], err_msg=k)


def _refused(data: dict) -> str:
    with pytest.raises(ConfigError) as e:
        ww.load_scenario(data)
    msg = str(e.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_the_controller_s_bandwidths_default_from_the_vessel_s_length():
    length = ww.load_vessel("thesis-30ft").length_m
    w = 0.3 * math.sqrt(9.81 / length)
    bw = [w, w, 1.5 * w]
    _same(BASE | {"controller": {}},
          BASE | {"controller": {"bandwidth_radps": bw,
                                 "reference_bandwidth_radps": [0.5 * b for b in bw]}})
    # and they matter: another bandwidth gives another run
    other = _log(BASE | {"controller": {"bandwidth_radps": [2 * b for b in bw]}})
    assert not np.array_equal(other["true_north_m"], _log(BASE)["true_north_m"])


@pytest.mark.parametrize("vessel", ["thesis-30ft", "supply"])
def test_the_weather_optimal_rate_defaults_to_a_tenth_of_the_yaw_authority(vessel):
    """Written out here from the documented rule: the yaw rate at which N_r r + N_rr r^2
    takes a tenth of the largest yaw moment the allocation gives, within 0.1-2 deg/s."""
    v = ww.load_vessel(vessel)
    moment = abs(_core.allocate(v.to_core_json(), [0.0, 0.0, 1e12])["achieved"][2])
    lin, quad = v.damping.yaw_linear, v.damping.yaw_quadratic or 0.0
    m = 0.1 * moment
    r = (-lin + math.sqrt(lin * lin + 4.0 * quad * m)) / (2.0 * quad) if quad > 0 else m / lin
    rate_dps = min(max(math.degrees(r), 0.1), 2.0)
    d = BASE | {"vessel": vessel, "duration_s": 20.0}
    _same(d | {"controller": {"heading_mode": "weather-optimal"}},
          d | {"controller": {"heading_mode": "weather-optimal",
                              "heading_rate_dps": rate_dps}})


def test_a_setpoint_keeps_what_it_leaves_out():
    short = [{"time_s": 0.0, "heading_deg": 35.0}, {"time_s": 10.0, "north_m": 2.0},
             {"time_s": 20.0, "east_m": -1.0}]
    full = [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 35.0},
            {"time_s": 10.0, "north_m": 2.0, "east_m": 0.0, "heading_deg": 35.0},
            {"time_s": 20.0, "north_m": 2.0, "east_m": -1.0, "heading_deg": 35.0}]
    _same(BASE | {"setpoints": short}, BASE | {"setpoints": full})
    # no setpoints: hold the initial pose
    _same(BASE, BASE | {"setpoints": [{"north_m": 0.0, "east_m": 0.0, "heading_deg": 20.0}]})


def test_helm_commands_go_by_thruster_id_and_one_left_out_is_idle():
    port = {"throttle_pct": 30.0, "gear": 1, "steering_deg": 12.0}
    idle = {"throttle_pct": 0.0, "gear": 0, "steering_deg": 0.0}
    a = BASE | {"open_loop": [{"time_s": 0.0, "commands": {"port": port}}]}
    b = BASE | {"open_loop": [{"time_s": 0.0, "commands": {"stbd": idle, "port": port}}]}
    _same(a, b)
    log = _log(a)
    assert np.nanmax(log["port_throttle_pct"]) == pytest.approx(30.0)
    assert np.nanmax(np.abs(log["stbd_throttle_pct"])) == 0.0


@pytest.mark.parametrize(("change", "names"), [
    ({"controller": {}, "open_loop": []}, ["controller", "not both"]),
    ({"open_loop": [], "setpoints": [{"time_s": 0.0}]}, ["setpoints", "need a controller"]),
    ({"setpoints": [{"time_s": 5.0}, {"time_s": 1.0}]}, ["setpoints", "increasing"]),
    ({"open_loop": [{"time_s": 5.0}, {"time_s": 1.0}]}, ["open_loop", "increasing"]),
    ({"open_loop": [{"commands": {"centre": {"gear": 1}}}]}, ["centre", "port", "stbd"]),
    ({"controller": {"feed_forward": "arx"}}, ["controller.feed_forward", "arx", "kalman"]),
    ({"controller": {"feed_forward_exact": True}}, ["feed_forward_exact", "feed_forward ="]),
    ({"controller": {"feed_forward": "kalman", "feed_forward_none_above_deg": 5.0}},
     ["feed_forward_none_above_deg", "5"]),
    ({"controller": {"feed_forward": "kalman"}, "estimator_vessel": "titanic"},
     ["estimator_vessel", "titanic", "thesis-30ft"]),
    ({"estimator_vessel": "thesis-30ft"}, ["estimator_vessel", "feed_forward"]),
    ({"open_loop": [], "estimator_vessel": "thesis-30ft"}, ["estimator_vessel", "open_loop"]),
    ({"dt_s": 0.01, "sensors": {"heading": {"rate_hz": 4.0}}},
     ["sensors.heading.rate_hz", "4", "divides"]),
])
def test_what_does_not_fit_together_is_refused_in_one_line(change, names):
    msg = _refused(BASE | change)
    for name in names:
        assert name in msg, msg
