"""Bad vessel and scenario files: one-line messages naming field, value and expectation."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources

import numpy as np
import pytest

import windward as ww
from windward.errors import ConfigError


def _vessel_data() -> dict:
    text = (resources.files("windward") / "presets" / "vessels" / "thesis-30ft.toml").read_text()
    return tomllib.loads(text)


def _scenario_data() -> dict:
    return {"name": "t", "vessel": "thesis-30ft", "duration_s": 10.0}


def _error(fn, data) -> str:
    with pytest.raises(ConfigError) as e:
        fn(data)
    msg = str(e.value)
    assert "\n" not in msg, "one line"
    return msg


def test_every_preset_loads_and_passes_the_core_checks():
    for name in ww.vessel_presets():
        v = ww.load_vessel(name)
        ww._core.check_vessel(v.to_core_json())
    for name in ww.scenario_presets():
        ww.load_scenario(name)


def test_missing_field_is_named():
    d = _vessel_data()
    del d["mass"]["mass_kg"]
    msg = _error(ww.load_vessel, d)
    assert "mass.mass_kg" in msg and "missing" in msg


def test_unknown_key_is_rejected():
    d = _vessel_data()
    d["damping"]["surge_lineer_ahead"] = 3.0
    msg = _error(ww.load_vessel, d)
    assert "damping.surge_lineer_ahead" in msg and "unknown key" in msg
    s = _scenario_data() | {"wind": {"speed": 3.0}}
    assert "wind.speed" in _error(ww.load_scenario, s)


def test_a_mistyped_key_is_named_first_with_the_key_it_was_probably_meant_to_be():
    # a required key mistyped: the unknown key leads (not the missing one), with its likely
    # meaning; an optional key mistyped (no "missing" error beside it) is matched against
    # the keys that table allows, through lists of thrusters and their map's kind
    d = _vessel_data()
    d["mass"]["mas_kg"] = d["mass"].pop("mass_kg")
    msg = _error(ww.load_vessel, d)
    assert msg.index("mass.mas_kg: unknown key") < len(msg) // 2, msg
    assert "did you mean mass_kg, which is missing?" in msg and "\n" not in msg
    d = _vessel_data()
    d["thrusters"][1]["map"]["revers_factor"] = 0.5
    msg = _error(ww.load_vessel, d)
    assert "thrusters.1.map" in msg and "did you mean reverse_factor?" in msg, msg
    s = _scenario_data() | {"sede": 3}
    assert "did you mean seed?" in _error(ww.load_scenario, s)
    s = _scenario_data() | {"controller": {"feed_forward_exakt": True}}
    assert "did you mean feed_forward_exact?" in _error(ww.load_scenario, s)
    # nothing close: the old wording, no guess
    s = _scenario_data() | {"wind": {"colour": "blue"}}
    msg = _error(ww.load_scenario, s)
    assert "expected one of the documented keys" in msg and "did you mean" not in msg


def test_negative_mass_names_value_and_expectation():
    d = _vessel_data()
    d["mass"]["mass_kg"] = -5.0
    msg = _error(ww.load_vessel, d)
    assert "mass.mass_kg" in msg and "-5.0" in msg and "greater than 0" in msg


def test_non_symmetric_mass_matrix_is_rejected():
    d = _vessel_data()
    d["mass"] = {"mass_kg": 5000.0, "matrix": [[5500, 0, 0], [0, 9000, 10], [0, 20, 41000]]}
    msg = _error(ww.load_vessel, d)
    assert "mass_matrix" in msg and "[0.0, 9000.0, 10.0]" in msg and "a symmetric matrix" in msg
    assert "\n" not in msg


def test_non_positive_definite_mass_matrix_is_rejected():
    d = _vessel_data()
    d["mass"] = {"mass_kg": 5000.0, "matrix": [[5500, 0, 0], [0, 9000, 30000], [0, 30000, 41000]]}
    msg = _error(ww.load_vessel, d)
    assert "mass_matrix" in msg and "a positive definite matrix" in msg


def test_nan_is_rejected():
    d = _vessel_data()
    d["length_m"] = float("nan")
    msg = _error(ww.load_vessel, d)
    assert "length_m" in msg and "nan" in msg.lower()


def test_negative_duration_is_rejected():
    msg = _error(ww.load_scenario, _scenario_data() | {"duration_s": -3.0})
    assert "duration_s" in msg and "-3.0" in msg


def test_unknown_vessel_and_thruster_ids_are_named():
    msg = _error(ww.load_scenario, _scenario_data() | {"vessel": "titanic"})
    assert "titanic" in msg and "thesis-30ft" in msg
    s = _scenario_data() | {"open_loop": [{"time_s": 0, "commands": {"centre": {"gear": 1}}}]}
    msg = _error(ww.load_scenario, s)
    assert "centre" in msg and "port" in msg


def test_sensor_rate_must_divide_log_rate():
    s = _scenario_data() | {"sensors": {"log_rate_hz": 10, "velocity": {"rate_hz": 3}}}
    msg = _error(ww.load_scenario, s)
    assert "velocity.rate_hz" in msg


def test_controller_and_open_loop_are_exclusive():
    s = _scenario_data() | {"controller": {}, "open_loop": []}
    assert "not both" in _error(ww.load_scenario, s)


def test_duplicate_thruster_ids_are_rejected():
    d = _vessel_data()
    d["thrusters"][1] = copy.deepcopy(d["thrusters"][0])
    assert "more than once" in _error(ww.load_vessel, d)


def test_scenario_file_resolves_vessel_relative_to_itself(tmp_path):
    vessel = (resources.files("windward") / "presets" / "vessels" / "otter.toml").read_text()
    (tmp_path / "boats").mkdir()
    (tmp_path / "boats" / "mine.toml").write_text(vessel.replace('name = "otter"', 'name = "mine"'))
    (tmp_path / "s.toml").write_text('name = "s"\nvessel = "boats/mine.toml"\nduration_s = 5.0\n')
    scn = ww.load_scenario(tmp_path / "s.toml")
    assert scn.vessel.name == "mine"


def test_broken_toml_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    assert "not valid TOML" in _error(ww.load_scenario, p)


def test_sections_reach_the_core_by_the_units_in_their_names():
    from windward.config import WindConfig, core_form

    w = core_form(WindConfig(speed_mps=5.0, from_deg=90.0, direction_std_deg=10.0))
    assert w["from_rad"] == pytest.approx(np.pi / 2) and w["speed_mps"] == 5.0
    assert w["direction_std_rad"] == pytest.approx(np.radians(10.0))
    assert not any(k.endswith(("_deg", "_dps")) for k in w)
    # the core knows every field it is given: a whole scenario passes its check
    scn = ww.load_scenario("thesis-quarter-turn")
    core = scn.to_core()
    assert set(core["initial"]) == {"north_m", "east_m", "heading_rad", "u_mps", "v_mps",
                                    "r_radps"}
    assert core["vessel"]["thrusters"][0]["mount"]["kind"] == "steerable"
    assert "max_steering_rad" in core["vessel"]["thrusters"][0]["mount"]
