"""Commanded or measured shaft speed per drive (issue 10 part 4): a commanded rpm reaches the
water through the drive's lag, a measured one carries that lag already. The simulator logs
what the vessel says its signal is, and the estimators' thruster model follows the same
rule, so either gives the produced thrust; mixing them up lags the thrust twice."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward import _core
from windward.config import ConfigError
from windward.estimate import core_columns


def supply(source: str) -> ww.Vessel:
    d = ww.load_vessel("supply").model_dump(mode="json", exclude_none=True)
    for t in d["thrusters"]:
        t["rpm_source"] = source
    d["name"] = f"supply-{source}"
    return ww.load_vessel(d)


def busy_log(vessel: ww.Vessel, seed: int = 3) -> ww.Log:
    """Station keeping through a 60 deg turn of the boat in gusty wind: the thrusts move."""
    return ww.simulate(ww.load_scenario({
        "name": "busy", "vessel": vessel.model_dump(mode="json", exclude_none=True),
        "duration_s": 240.0, "seed": seed, "initial": {"heading_deg": 0.0}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 0.0},
                      {"time_s": 100.0, "heading_deg": 60.0}],
        "wind": {"speed_mps": 10.0, "from_deg": 40.0, "gust_std_mps": 2.0},
        "current": {"speed_mps": 0.4, "to_deg": 220.0}}))


def tau_error_n(log: ww.Log, model: ww.Vessel) -> float:
    """RMS over the run of the model's actuator force against the simulator's, N."""
    tau = _core.actuator_tau(model.to_core_json(), core_columns(log, model))
    f = log.frame
    err = [np.asarray(tau[k]) - f[c].to_numpy()
           for k, c in (("x_n", "true_tau_x_n"), ("y_n", "true_tau_y_n"))]
    return float(np.sqrt(np.mean(np.square(err))))


def summed_thrust_n(log: ww.Log) -> float:
    f = log.frame
    cols = [c for c in f.columns if c.startswith("true_") and c.endswith("_thrust_n")
            and c not in ("true_weather_force_n", "true_wave_force_n")]
    return float(f[cols].abs().sum(axis=1).mean())


def test_a_measured_rpm_gives_the_produced_thrust_and_a_commanded_one_its_lag():
    measured, commanded = supply("measured"), supply("commanded")
    m_log, c_log = busy_log(measured), busy_log(commanded)
    scale = summed_thrust_n(m_log)
    # each signal read as what it is: the force the drives produced (the lag's discretisation
    # between log rows is the only difference for the commanded one)
    assert tau_error_n(m_log, measured) < 1e-6 * scale
    right = tau_error_n(c_log, commanded)
    assert right < 0.01 * scale
    # the measured signal read as a command lags the thrust twice
    twice = tau_error_n(m_log, commanded)
    assert twice > 3.0 * max(right, tau_error_n(m_log, measured)), (twice, right)


def test_the_logged_rpm_is_the_shaft_speed_of_the_produced_thrust():
    m_log = busy_log(supply("measured"))
    f = m_log.frame
    v = supply("measured")
    for t in v.thrusters:
        k = t.map.k_ahead_n_per_rpm2
        rpm = f[f"{t.id}_shaft_rpm"].to_numpy()
        np.testing.assert_allclose(np.sign(rpm) * k * rpm ** 2, f[f"true_{t.id}_thrust_n"],
                                   rtol=1e-9, atol=1e-6)


def test_an_estimate_from_measured_rpm_is_as_good_as_from_commands():
    """Over four seeds the kalman estimate with measured rpm is within 1 deg (median) of the
    one from commands: both tell it the produced thrust."""
    diffs = []
    for seed in (1, 2, 3, 4):
        errs = []
        for v in (supply("measured"), supply("commanded")):
            log = busy_log(v, seed)
            r = ww.estimate(log, v, methods=["kalman"])["kalman"]
            late = r.time_s > 160.0
            e = np.abs(((r.weather_from_deg - log["true_weather_from_10s_deg"].to_numpy()
                         + 180.0) % 360.0) - 180.0)
            errs.append(float(np.nanmedian(e[late])))
        diffs.append(abs(errs[0] - errs[1]))
    assert np.median(diffs) < 1.0, diffs


def test_a_measured_rpm_on_a_throttle_map_is_refused_naming_the_field():
    d = ww.load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    d["thrusters"][0]["rpm_source"] = "measured"
    with pytest.raises((ConfigError, ValueError), match="rpm_source"):
        ww.load_vessel(d)
