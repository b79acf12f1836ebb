"""The file sections that are the core's own structs are declared once, in Rust (issue 16):
the Python models are built from the core's schemas, and the two forms meet by the unit rule
of docs/conventions.md alone."""

from __future__ import annotations

import json
import math

import pytest
from pydantic import ValidationError

import windward as ww
from windward import _core
from windward.config import (
    AzimuthMount,
    ControllerConfig,
    CurrentConfig,
    DampingCoefficients,
    FixedMount,
    GnssConfig,
    HeadingConfig,
    Initial,
    LinearMap,
    MassProperties,
    QuadraticMap,
    SegmentConfig,
    SensorsConfig,
    SetpointConfig,
    SteerableMount,
    Thruster,
    ThrusterCommandConfig,
    ThrusterUncertainty,
    VelocityConfig,
    WavesConfig,
    WeatherChange,
    Windage,
    WindConfig,
    YawRateConfig,
    core_form,
    core_section,
)
from windward.errors import ConfigError

SCHEMAS = json.loads(_core.file_sections())
MODELS = {"wind": WindConfig, "waves": WavesConfig, "current": CurrentConfig,
          "initial": Initial, "windage": Windage, "damping": DampingCoefficients,
          "weather_change": WeatherChange, "controller": ControllerConfig,
          "setpoint": SetpointConfig, "helm_command": ThrusterCommandConfig,
          "gnss_position": GnssConfig, "velocity": VelocityConfig, "heading": HeadingConfig,
          "yaw_rate": YawRateConfig}
MOUNTS = {"steerable": SteerableMount, "azimuth": AzimuthMount, "fixed": FixedMount}


@pytest.mark.parametrize("table", sorted(MODELS))
def test_every_core_field_is_a_file_field_and_back(table):
    schema, model = SCHEMAS[table], MODELS[table]
    # a model from the core's defaults (and 1 in the file's unit for what has none), in the
    # core's form
    given = {k.replace("_rad", "_deg"): 1.0 for k in schema.get("required", [])}
    required = {k: math.radians(1.0) if k.endswith("_rad") else 1.0
                for k in schema.get("required", [])}
    core = core_form(model(**given))
    assert list(core) == list(schema["properties"])
    for name, prop in schema["properties"].items():
        # exactly: a default shown in degrees converts back to the core's float
        expected = required.get(name, prop.get("default"))
        assert core[name] == expected, name
    # documentation and ranges come along
    for name, field in model.model_fields.items():
        assert field.description, name


def test_angles_are_degrees_in_files_and_a_frequency_stays_in_radians():
    assert "from_deg" in WindConfig.model_fields and "from_rad" not in WindConfig.model_fields
    assert "r_dps" in Initial.model_fields and "heading_deg" in Initial.model_fields
    assert "peak_frequency_radps" in WavesConfig.model_fields
    assert core_form(Initial(heading_deg=90.0, r_dps=2.0)) == pytest.approx(
        {"north_m": 0.0, "east_m": 0.0, "heading_rad": math.pi / 2, "u_mps": 0.0,
         "v_mps": 0.0, "r_radps": math.radians(2.0)})


def test_a_default_in_degrees_is_the_shortest_number_that_is_the_core_s_float():
    c = ControllerConfig()
    assert (c.feed_forward_none_above_deg, c.heading_max_sigma_deg) == (90.0, 60.0)
    assert math.degrees(math.radians(60.0)) != 60.0  # what the plain conversion would show
    assert core_form(c)["heading_max_sigma_rad"] == SCHEMAS["controller"]["properties"][
        "heading_max_sigma_rad"]["default"]
    assert HeadingConfig().noise_std_deg == 0.3 and YawRateConfig().noise_std_dps == 0.2


def test_the_scenario_s_nested_sections_are_the_core_s():
    """The sensors (each channel in its units), an open-loop segment (commands by id) and
    the controller's lists are built from the core's schemas, and go back by the rule."""
    assert list(SensorsConfig.model_fields) == list(SCHEMAS["sensors"]["properties"])
    assert core_form(SensorsConfig())["heading"]["noise_std_rad"] == math.radians(0.3)
    seg = SegmentConfig(time_s=2.0, commands={"port": ThrusterCommandConfig(
        throttle_pct=40.0, gear=-1, steering_deg=10.0)})
    assert core_form(seg) == {"time_s": 2.0, "commands": {"port": {
        "throttle_pct": 40.0, "gear": -1, "shaft_rpm": 0.0,
        "steering_rad": math.radians(10.0), "azimuth_rad": 0.0}}}
    with pytest.raises(ValidationError):
        ThrusterCommandConfig(gear=2)
    with pytest.raises(ValidationError):
        ThrusterCommandConfig(throttle_pct=101.0)
    c = ControllerConfig(bandwidth_radps=[0.2, 0.2, 0.3])
    assert core_form(c)["bandwidth_radps"] == [0.2, 0.2, 0.3]  # rad/s in files too
    for bad in ([0.2, 0.2], [0.2, 0.0, 0.3]):
        with pytest.raises(ValidationError):
            ControllerConfig(bandwidth_radps=bad)
    with pytest.raises(ValidationError):
        ControllerConfig(heading_mode="sideways")
    assert SetpointConfig(heading_deg=90.0).north_m is None


def test_a_new_core_field_needs_no_python():
    """The rule on a schema the core does not have: a field `tilt_rad` with a default and a
    lower bound appears as `tilt_deg` in degrees, bounded and defaulted in degrees, and goes
    back to the core's name and radians."""
    schema = {"description": "A test section.\n\nMore,\nwrapped.\n\nThe file's table is "
                             "generated from this struct.", "required": ["size_m"],
              "properties": {
                  "size_m": {"type": "number", "exclusiveMinimum": 0.0, "description": "s"},
                  "tilt_rad": {"type": "number", "default": 0.1, "minimum": -0.2,
                               "description": "t"},
                  "spin_radps": {"type": "number", "default": 0.0, "description": "r"},
                  "count": {"type": "integer", "default": 3, "description": "n"}}}
    m = core_section("test", "TestSection", schema)
    assert m.__doc__ == "A test section.\n\nMore, wrapped."
    assert list(m.model_fields) == ["size_m", "tilt_deg", "spin_dps", "count"]
    x = m(size_m=2.0)
    assert x.tilt_deg == pytest.approx(math.degrees(0.1))
    assert core_form(x) == pytest.approx({"size_m": 2.0, "tilt_rad": 0.1, "spin_radps": 0.0,
                                          "count": 3})
    with pytest.raises(ValidationError):
        m(size_m=0.0)
    with pytest.raises(ValidationError):
        m(size_m=1.0, tilt_deg=-12.0)  # below -0.2 rad = -11.46 deg
    with pytest.raises(ValidationError):
        m(size_m=1.0, bogus=1.0)


@pytest.mark.parametrize(("table", "field", "value", "expected"), [
    ("wind", "speed_mps", 120.0, "less than or equal to 100"),
    ("wind", "gust_std_mps", -1.0, "greater than or equal to 0"),
    ("current", "speed_time_constant_s", 0.0, "greater than 0"),
    ("waves", "oscillation_std_n", -5.0, "greater than or equal to 0"),
])
def test_the_core_ranges_refuse_a_scenario_in_one_line(table, field, value, expected):
    d = {"name": "bad", "vessel": "thesis-30ft", "duration_s": 10.0, "controller": {},
         "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 0.0}],
         table: {field: value}}
    with pytest.raises(ConfigError) as e:
        ww.load_scenario(d)
    msg = str(e.value)
    assert "\n" not in msg and f"{table}.{field}" in msg and expected in msg, msg


def test_a_vessel_windage_without_its_areas_is_refused_by_name():
    d = ww.load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    del d["windage"]["lateral_area_m2"]
    with pytest.raises(ConfigError, match="windage.lateral_area_m2"):
        ww.load_vessel(d)


def test_the_mounts_are_the_core_enum_variant_by_variant():
    variants = {v["properties"]["kind"]["const"]: v for v in SCHEMAS["mount"]["oneOf"]}
    assert set(variants) == set(MOUNTS)
    for kind, model in MOUNTS.items():
        props = variants[kind]["properties"]
        given = {k: 0.5 for k in variants[kind]["required"] if k != "kind"}
        core = core_form(model(kind=kind, **{k.replace("_radps", "_dps").replace("_rad", "_deg"):
                                            v for k, v in given.items()}))
        assert list(core) == list(props)
        for k, v in given.items():
            assert core[k] == pytest.approx(math.radians(v)), (kind, k)
    assert FixedMount(kind="fixed").angle_deg == 0.0
    with pytest.raises(ValidationError):
        SteerableMount(kind="steerable", max_steering_deg=95.0, steering_rate_dps=30.0)
    d = ww.load_vessel("thesis-30ft").model_dump(mode="json", exclude_none=True)
    d["thrusters"][0]["mount"] = {"kind": "azimuth", "azimuth_rate_dps": 10.0,
                                  "max_steering_deg": 30.0}
    with pytest.raises(ConfigError, match="max_steering_deg"):
        ww.load_vessel(d)


def test_the_linear_and_quadratic_maps_and_the_uncertainty_are_the_core_s():
    variants = {v["properties"]["kind"]["const"]: v for v in SCHEMAS["thrust_map"]["oneOf"]}
    # the table map has a file form of its own (throttle in per cent): not generated
    assert set(variants) == {"linear", "quadratic", "table"}
    for kind, model in (("linear", LinearMap), ("quadratic", QuadraticMap)):
        props = variants[kind]["properties"]
        assert list(model.model_fields) == list(props)
        given = {k: 0.5 for k in props if k != "kind"}
        assert core_form(model(kind=kind, **given)) == {"kind": kind, **given}
    lin = LinearMap(kind="linear", gain_n=1000.0, reverse_factor=0.6, idle_ahead_n=50.0,
                    idle_astern_n=40.0)
    assert lin.max_thrust_ahead_n == 1050.0  # what the file format adds: its methods
    with pytest.raises(ValidationError):
        LinearMap(kind="linear", gain_n=1000.0, reverse_factor=1.6, idle_ahead_n=0.0,
                  idle_astern_n=0.0)
    props = SCHEMAS["uncertainty"]["properties"]
    u = ThrusterUncertainty()
    assert list(core_form(u)) == list(props)
    assert all(v is None for v in core_form(u).values())
    assert ThrusterUncertainty(angle_deg=2.0, gain_rel=0.1).to_core(lin) == pytest.approx(
        {"gain_rel": 0.1, "angle_rad": math.radians(2.0)})
    with pytest.raises(ValidationError):
        ThrusterUncertainty(angle_deg=91.0)
    with pytest.raises(ValidationError):
        ThrusterUncertainty(idle_ahead_n=-1.0)


def test_the_thruster_is_the_core_s_struct_with_the_file_format_s_rules():
    props = SCHEMAS["thruster"]["properties"]
    # the core's fields under their file names (radians in the core, degrees in files)
    assert list(Thruster.model_fields) == [k.removesuffix("_rad") + "_deg" if k.endswith(
        "_rad") else k for k in props]
    d = {"id": "port", "x_m": -1.0, "y_m": 0.5,
         "mount": {"kind": "fixed"},
         "map": {"kind": "linear", "gain_n": 1000.0, "reverse_factor": 0.6,
                 "idle_ahead_n": 0.0, "idle_astern_n": 0.0}}
    t = Thruster(**d)
    assert t.time_constant_s == props["time_constant_s"]["default"] == 0.5
    assert t.rpm_source == props["rpm_source"]["default"] == "commanded"
    assert t.angle_offset_deg == props["angle_offset_rad"]["default"] == 0.0
    assert Thruster(**d, angle_offset_deg=3.0).to_core()["angle_offset_rad"] == pytest.approx(
        math.radians(3.0))
    assert t.to_core()["mount"] == {"kind": "fixed", "angle_rad": 0.0}
    with pytest.raises(ValidationError):
        Thruster(**d, rpm_source="guessed")
    with pytest.raises(ValidationError, match="column-safe"):
        Thruster(**(d | {"id": "Port Engine"}))


def test_the_vessel_s_and_the_scenario_s_own_numbers_are_the_core_s():
    """The core's top-level fields are the files' too, with the core's ranges and
    defaults; what the file adds (notes, named mass and damping terms) comes beside them.
    A scenario is the core's but for its description."""
    for table, model, own in (
            ("vessel", ww.Vessel, {"description", "beam_m", "mass", "damping", "sources"}),
            ("scenario", ww.Scenario, {"description"})):
        props = SCHEMAS[table]["properties"]
        assert set(model.model_fields) == set(props) | own, table
        for name, prop in props.items():
            if "default" in prop and not isinstance(prop["default"], dict):
                assert model.model_fields[name].default == prop["default"], (table, name)
    s = ww.load_scenario({"name": "x", "vessel": "thesis-30ft", "duration_s": 5.0,
                          "controller": {}})
    assert (s.dt_s, s.seed, s.truth_window_s) == (0.02, 0, 60.0)
    for bad, field in (({"dt_s": 0.6}, "dt_s"), ({"seed": -1}, "seed"),
                       ({"duration_s": 0.0}, "duration_s")):
        with pytest.raises(ConfigError, match=field):
            ww.load_scenario({"name": "x", "vessel": "thesis-30ft", "duration_s": 5.0,
                              "controller": {}} | bad)


def test_the_mass_and_the_damping_are_assembled_by_the_core():
    """The file's named terms are the core's (``MassTerms``, ``DampingTerms``), and so is
    their assembly into M and D_L: one form of the mass or the other, refused in one line."""
    assert list(MassProperties.model_fields) == list(SCHEMAS["mass"]["properties"])
    m = MassProperties(mass_kg=1000.0, x_g_m=0.5, inertia_z_kgm2=4000.0,
                       added_mass_surge_kg=50.0, added_mass_sway_kg=300.0,
                       added_mass_sway_yaw_kgm=20.0, added_mass_yaw_kgm2=600.0)
    assert m.mass_matrix() == [[1050.0, 0.0, 0.0], [0.0, 1300.0, 520.0],
                               [0.0, 520.0, 4600.0]]
    full = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.1], [0.0, 0.1, 3.0]]
    assert MassProperties(mass_kg=1.0, matrix=full).mass_matrix() == full
    with pytest.raises(ValidationError, match="give either inertia_z_kgm2"):
        MassProperties(mass_kg=1000.0)
    with pytest.raises(ValidationError, match="not both"):
        MassProperties(mass_kg=1.0, inertia_z_kgm2=2.0, matrix=full)
    d = DampingCoefficients(surge_linear_ahead=1.0, surge_linear_astern=2.0, sway_linear=3.0,
                            yaw_linear=4.0, sway_yaw_linear=5.0, yaw_sway_linear=6.0)
    assert d.to_core()["linear"] == [[1.0, 0.0, 0.0], [0.0, 3.0, 5.0], [0.0, 6.0, 4.0]]
    assert d.to_core()["surge_linear_astern"] == 2.0
    with pytest.raises(ValidationError):
        DampingCoefficients(surge_linear_ahead=-1.0, surge_linear_astern=2.0, sway_linear=3.0,
                            yaw_linear=4.0)
