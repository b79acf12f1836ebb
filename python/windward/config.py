"""Vessel and scenario descriptions: the file format's schemas.

Files are TOML. Each schema is a pydantic model that rejects unknown keys, NaN and
infinities, and physically impossible values; every error becomes a one-line
:class:`~windward.errors.ConfigError` naming the field, the value and what was expected.
Degrees in files, radians in the core: :meth:`Vessel.to_core` and :meth:`Scenario.to_core`
convert at this edge and produce the JSON the Rust core reads.

The sections that are the core's own structs under the same names are not declared here:
the vessel's ``[mass]``, ``[damping]``, ``[windage]`` and ``[[thrusters]]`` with their
``mount``, linear and quadratic ``map`` and ``uncertainty``; the scenario's ``[wind]``,
``[waves]``, ``[current]``, ``[initial]``, ``[weather_change]``, ``[controller]``,
``[[setpoints]]``, ``[[open_loop]]`` and ``[sensors]``; the vessel's and the scenario's own
numbers. Their models are built from the core's schemas (:func:`core_section`,
:func:`core_union`, from ``windward_core::schema``), fields, documentation, ranges and
defaults, so a new field of theirs is written once, in the Rust struct. So are the rules
that join them: M and D_L from the named terms, the controller's defaults that follow from
the vessel, setpoints that keep omitted values, commands by thruster id, control and
setpoints that fit together (``windward_core::scenario``). The rest is what the file
format adds, declared here: notes and descriptions, presets and the vessel by name or path,
the table map's per-cent throttle, a thruster id's rule, the checks across a vessel's
fields.

Frames and signs are those of ``docs/conventions.md``.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, model_validator

from windward import _core
from windward.errors import ConfigError
from windward.textfile import read_text

_PRESETS = resources.files("windward") / "presets"

PositiveFloat = Annotated[float, Field(gt=0)]
Matrix3 = Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                    Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=True)


# ----------------------------------------------------------------------------- vessel


#: The file format's angle units and the core's: degrees in files, radians inside the core.
_CORE_UNITS = {"_deg": "_rad", "_dps": "_radps"}
_SCHEMAS: dict[str, dict[str, Any]] = json.loads(_core.file_sections())
_JSON_TYPES: dict[str, type] = {"number": float, "integer": int, "boolean": bool,
                                "string": str}


def core_section(table: str, class_name: str, schema: dict[str, Any] | None = None,
                 base: type[BaseModel] | None = None,
                 composite: dict[str, tuple[Any, Any]] | None = None,
                 file_only: dict[str, tuple[Any, Any]] | None = None,
                 order: list[str] | None = None, doc: str | None = None) -> type[BaseModel]:
    """The file model of a section declared by a core struct (``windward_core::schema``):
    each field of the struct under its file name (``x_rad`` as ``x_deg``, ``x_radps`` as
    ``x_dps``, unless the schema keeps the file in rad/s), in degrees where the core has
    radians, with the struct's documentation, ranges and defaults converted alike; a
    constant field (an enum's tag) as its literal. The inverse of :func:`core_form`, which
    turns such a model back into the core's form. An optional field (``Option`` in the
    core) is ``None`` when left out, an enum of names their literals. ``schema`` replaces
    the core's (for tests of the rule); ``base`` adds what the file format adds (methods,
    cross-field checks) to the model; ``composite`` gives the (annotation, default) of the
    fields that are sections of their own (the models built for them), in the struct's
    order; ``file_only`` those the core's struct does not have (the file format's own:
    notes, a vessel by name, named terms the core gets assembled), placed by ``order``;
    ``doc`` replaces the struct's documentation where the file's section is more than it."""
    schema = _SCHEMAS[table] if schema is None else schema
    required = set(schema.get("required", []))
    defs = schema.get("$defs", {})
    fields: dict[str, Any] = {}
    for core_name, prop in schema["properties"].items():
        if composite and core_name in composite:
            ann, default = composite[core_name]
            limits = _lengths(prop)
            fields[core_name] = (Annotated[ann, Field(**limits)] if limits else ann,
                                 Field(default, description=prop.get("description")))
            continue
        if "$ref" in prop:  # an enum of names
            names = [v["const"] for v in defs[prop["$ref"].rsplit("/", 1)[1]]["oneOf"]]
            fields[core_name] = (Literal[tuple(names)], Field(
                prop.get("default", ...), description=prop.get("description")))
            continue
        name, conv = core_name, _same
        keep = prop.get("x-file-unit") == "rad/s"
        for unit, core in _CORE_UNITS.items():
            if core_name.endswith(core) and not keep:
                name, conv = core_name.removesuffix(core) + unit, _file_degrees
                break
        if "const" in prop:
            fields[name] = (Literal[prop["const"]], ...)
            continue
        types = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
        kind_name = next(t for t in types if t != "null")
        item = prop.get("items", {}) if kind_name == "array" else prop
        kind = _JSON_TYPES[item["type"] if kind_name == "array" else kind_name]
        if kind is not float:  # an integer's bounds and default as they are
            conv = _same
        limits = _bounds(item, conv)
        value = prop.get("default")
        if kind_name == "array":  # a list of numbers, its items' bounds and its length
            annotated: Any = Annotated[list[Annotated[kind, Field(**limits)]],
                                       Field(**_lengths(prop))]
            file_value: Any = None if value is None else [conv(x) for x in value]
        else:
            annotated = Annotated[kind, Field(**limits, **_lengths(prop))]
            file_value = None if value is None else conv(value)
        default = ... if core_name in required else file_value
        if "null" in types:
            annotated = annotated | None
        fields[name] = (annotated, Field(default, description=prop.get("description")))
    # the struct's documentation, without the paragraph that says it is generated
    if doc is None:
        doc = "\n\n".join(p.replace("\n", " ") for p in
                          schema.get("description", "").split("\n\n")
                          if "generated from" not in p)
    fields |= file_only or {}
    if order is not None:
        assert sorted(order) == sorted(fields), (class_name, set(order) ^ set(fields))
        fields = {k: fields[k] for k in order}
    return create_model(class_name, __base__=base or _Strict, __doc__=doc,
                        __module__=__name__, **fields)


def _same(x: Any) -> Any:
    return x


def _file_degrees(rad: float) -> float:
    """A core value in radians as the file shows it: the shortest decimal number of degrees
    that converts back to exactly the core's value (30, not 29.999999999999996), so that a
    default left out of a file and one written out are the same float in the core."""
    deg = math.degrees(rad)
    for digits in range(16):
        shown = round(deg, digits)
        if math.radians(shown) == rad:
            return shown
    return deg


def _bounds(prop: dict[str, Any], conv: Any) -> dict[str, Any]:
    """A number's bounds from a schema's property, in the file's unit."""
    return {key: conv(prop[js]) for js, key in (
        ("minimum", "ge"), ("maximum", "le"), ("exclusiveMinimum", "gt"),
        ("exclusiveMaximum", "lt")) if js in prop}


def _lengths(prop: dict[str, Any]) -> dict[str, int]:
    """A list's bounds on its length from a schema's property."""
    return {key: prop[js] for js, key in (("minItems", "min_length"), ("maxItems", "max_length"))
            if js in prop}


def core_union(table: str, class_names: dict[str, str],
               bases: dict[str, type[BaseModel]] | None = None) -> tuple[type[BaseModel], ...]:
    """The file models of a core enum tagged by ``kind`` (one :func:`core_section` per
    variant, named by ``class_names[kind]``, on ``bases[kind]`` where given), for a union
    discriminated by ``kind``, in ``class_names``' order; a variant not named there has a
    file form of its own, declared here."""
    variants = {v["properties"]["kind"]["const"]: v for v in _SCHEMAS[table]["oneOf"]}
    return tuple(core_section(table, name, variants[kind], (bases or {}).get(kind))
                 for kind, name in class_names.items())


Windage = core_section("windage", "Windage")


class _MassRules(_Strict):
    @model_validator(mode="after")
    def _one_form(self) -> _MassRules:
        self.mass_matrix()  # one of the two forms: the core's rule, written once
        # symmetric and positive definite: the core's check (Vessel._core_checks)
        return self

    def mass_matrix(self) -> list[list[float]]:
        """M of eq. 3.5, assembled by the core (``MassTerms::mass_matrix``)."""
        return [list(r) for r in _core.mass_matrix_from_terms(json.dumps(core_form(self)))]


class _DampingRules(_Strict):
    def to_core(self) -> dict[str, Any]:
        """The core's damping, assembled by the core (``DampingTerms::damping``)."""
        return json.loads(_core.damping_from_terms(json.dumps(core_form(self))))


MassProperties = core_section("mass", "MassProperties", base=_MassRules, composite={
    "matrix": (Matrix3 | None, None)})
DampingCoefficients = core_section("damping", "DampingCoefficients", base=_DampingRules)


def core_form(section: BaseModel, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """A section whose fields the core's struct has under the same names, into the core's
    form by the units in the names alone: ``x_deg`` becomes ``x_rad`` and ``x_dps``
    ``x_radps`` (in radians), a nested section likewise, every other field as it is. This
    is the one rule that joins such a section to the core (the core refuses a field it does
    not know, and checks the values). The sections built by :func:`core_section` are
    declared in the core alone."""
    out: dict[str, Any] = {}
    for name in type(section).model_fields:
        if name in skip:
            continue
        value = getattr(section, name)
        for unit, core in _CORE_UNITS.items():
            if name.endswith(unit):
                name = name.removesuffix(unit) + core
                value = None if value is None else (
                    [math.radians(x) for x in value] if isinstance(value, list)
                    else math.radians(value))
                break
        else:
            value = _core_value(value)
        out[name] = value
    return out


def _core_value(value: Any) -> Any:
    """A field's value in the core's form: a section by :func:`core_form`, a list or a
    table of sections item by item, anything else as it is."""
    if isinstance(value, BaseModel):
        return core_form(value)
    if isinstance(value, list):
        return [_core_value(v) for v in value]
    if isinstance(value, dict):
        return {k: _core_value(v) for k, v in value.items()}
    return value


SteerableMount, AzimuthMount, FixedMount = core_union(
    "mount", {"steerable": "SteerableMount", "azimuth": "AzimuthMount", "fixed": "FixedMount"})


class _LinearMapRules(_Strict):
    @property
    def max_thrust_ahead_n(self) -> float:
        return self.idle_ahead_n + self.gain_n


class _QuadraticMapRules(_Strict):
    @property
    def max_thrust_ahead_n(self) -> float:
        return self.k_ahead_n_per_rpm2 * self.max_rpm ** 2


LinearMap, QuadraticMap = core_union(
    "thrust_map", {"linear": "LinearMap", "quadratic": "QuadraticMap"},
    {"linear": _LinearMapRules, "quadratic": _QuadraticMapRules})


class TableMap(_Strict):
    """Thrust tabulated per drive, ahead and astern apart (thesis App. A): ``input`` is
    ``throttle_pct`` (with the gear: 0-100 %) or ``shaft_rpm`` (its sign ahead or astern,
    the astern table by |rpm|); ``ahead`` and ``astern`` are ``[[x, thrust_n], ...]`` with x
    increasing and thrust magnitudes not decreasing, 2 to 16 knots. Linear between knots,
    held beyond the last (docs/vessels.md)."""

    kind: Literal["table"]
    input: Literal["throttle_pct", "shaft_rpm"]
    ahead: Annotated[list[Annotated[list[float], Field(min_length=2, max_length=2)]],
                     Field(min_length=2, max_length=16)]
    astern: Annotated[list[Annotated[list[float], Field(min_length=2, max_length=2)]],
                      Field(min_length=2, max_length=16)]

    @property
    def max_thrust_ahead_n(self) -> float:
        return max(f for _, f in self.ahead)

    @model_validator(mode="after")
    def _knots(self) -> TableMap:
        for name, knots in (("ahead", self.ahead), ("astern", self.astern)):
            for i, (x, f) in enumerate(knots):
                if f < 0 or (self.input == "throttle_pct" and not 0 <= x <= 100):
                    raise ValueError(f"{name}[{i}] = {[x, f]}: expected thrust >= 0 N"
                                     + (" and throttle 0-100 %" if self.input == "throttle_pct"
                                        else ""))
                if i and not (x > knots[i - 1][0] and f >= knots[i - 1][1]):
                    raise ValueError(f"{name}[{i}] = {[x, f]} after {knots[i - 1]}: expected "
                                     "x increasing and thrust not decreasing")
        return self

    def to_core(self) -> dict[str, Any]:
        scale = 0.01 if self.input == "throttle_pct" else 1.0
        return {"kind": "table",
                "input": "throttle" if self.input == "throttle_pct" else "shaft_rpm",
                "ahead": [[x * scale, f] for x, f in self.ahead],
                "astern": [[x * scale, f] for x, f in self.astern]}


THRUSTER_ID = re.compile(r"^[a-z][a-z0-9_]*$")


class _UncertaintyRules(_Strict):
    def to_core(self, map_: LinearMap | QuadraticMap | TableMap) -> dict[str, float]:
        """The fields given, in the core's units; the core fills in the rest by the default
        rule, which lives in the core alone (``ThrusterUncertainty::default_for``);
        :meth:`Thruster.resolved_uncertainty` gives the filled-in values."""
        return {k: v for k, v in core_form(self).items() if v is not None}


ThrusterUncertainty = core_section("uncertainty", "ThrusterUncertainty",
                                   base=_UncertaintyRules)


#: A thruster whose map is known exactly (a simulator's own model of its boat).
EXACT = ThrusterUncertainty(gain_rel=0.0, reverse_factor_rel=0.0, idle_ahead_n=0.0,
                            idle_astern_n=0.0, angle_deg=0.0)


class _ThrusterRules(_Strict):
    """What the file format adds to the core's thruster: the id's rule and the methods."""

    def resolved_uncertainty(self) -> dict[str, float]:
        """The uncertainty the estimators use, in the core's units (``gain_rel``,
        ``reverse_factor_rel``, ``idle_ahead_n``, ``idle_astern_n``, ``angle_rad``): as given,
        the default rule filled in by the core."""
        import json

        return dict(_core.resolved_uncertainty(json.dumps(self.to_core())))

    @property
    def uses_throttle(self) -> bool:
        """Driven by throttle and gear (a linear map, a throttle table), else by shaft speed
        (the core's ``ThrustMap::uses_throttle``)."""
        return self.map.kind == "linear" or getattr(self.map, "input", "") == "throttle_pct"

    @model_validator(mode="after")
    def _id_ok(self) -> _ThrusterRules:
        if not THRUSTER_ID.match(self.id):
            raise ValueError(
                f"id {self.id!r} is not a column-safe name; expected lower case letters, "
                "digits and _")
        return self

    def to_core(self) -> dict[str, Any]:
        core = core_form(self)
        core["uncertainty"] = (self.uncertainty or ThrusterUncertainty()).to_core(self.map)
        if isinstance(self.map, TableMap):
            core["map"] = self.map.to_core()
        return core


#: A thruster: the core's struct, its mount, map and uncertainty the sections built above
Thruster = core_section("thruster", "Thruster", base=_ThrusterRules, composite={
    "mount": (Annotated[SteerableMount | AzimuthMount | FixedMount,
                        Field(discriminator="kind")], ...),
    "map": (Annotated[LinearMap | QuadraticMap | TableMap, Field(discriminator="kind")], ...),
    "uncertainty": (ThrusterUncertainty | None, None)})


#: How the thrusters' errors go together (the core's ``UncertaintyCorrelation``): what
#: ``windward calibrate`` writes beside the standard errors (docs/vessels.md)
UncertaintyCorrelation = core_section(
    "uncertainty_correlation", "UncertaintyCorrelation",
    composite={"matrix": (list[list[float]], ...)})


class _VesselRules(_Strict):
    """What the vessel file adds to the core's vessel: unique thruster ids, the core's
    checks when a file is loaded, the exact copy and the core's form."""

    @model_validator(mode="after")
    def _unique_ids(self) -> Vessel:
        ids = [t.id for t in self.thrusters]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"thruster ids {dup} appear more than once; expected unique ids")
        return self

    @model_validator(mode="after")
    def _core_checks(self) -> Vessel:
        # the core's physical checks (finite damping, thrusters on the hull, thrust bounds):
        # the rules live once, in the core, and a vessel file hears of them when it is loaded
        try:
            _core.check_vessel(self.to_core_json())
        except ValueError as e:
            raise ValueError(str(e).removeprefix("vessel.")) from None
        return self

    def exactly_known(self) -> Vessel:
        """The same vessel with every thruster's uncertainty zero: a model that is the truth
        (the simulator's own copy), so that sigma holds only what the data leave open."""
        return self.model_copy(update={"thrusters": [
            t.model_copy(update={"uncertainty": EXACT}) for t in self.thrusters]})

    def to_core(self) -> dict[str, Any]:
        """The vessel in the Rust core's form (SI, radians)."""
        return {
            "name": self.name,
            "length_m": self.length_m,
            "mass_kg": self.mass.mass_kg,
            "x_g_m": self.mass.x_g_m,
            "mass_matrix": self.mass.mass_matrix(),
            "damping": self.damping.to_core(),
            "windage": self.windage.model_dump(),
            "wave_drift_abeam_ratio": self.wave_drift_abeam_ratio,
            "gnss_antenna_m": list(self.gnss_antenna_m),
            "thrusters": [t.to_core() for t in self.thrusters],
            "uncertainty_correlation": (None if self.uncertainty_correlation is None
                                        else core_form(self.uncertainty_correlation)),
        }

    def to_core_json(self) -> str:
        return json.dumps(self.to_core())


#: A vessel description (the schema of the files in ``presets/vessels``): the core's
#: ``name``, ``length_m``, ``[windage]`` and ``[[thrusters]]``, and the file's own notes,
#: beam, ``[mass]`` and ``[damping]`` (named terms) and ``[sources]``
Vessel = core_section(
    "vessel", "Vessel", base=_VesselRules,
    doc="A vessel description (the schema of the files in ``presets/vessels``).",
    composite={"windage": (Windage, ...), "thrusters": (list[Thruster], ...),
               "uncertainty_correlation": (UncertaintyCorrelation | None, None)},
    file_only={"description": (str, ""), "beam_m": (PositiveFloat | None, None),
               "mass": (MassProperties, ...), "damping": (DampingCoefficients, ...),
               "sources": (dict[str, str], Field(default_factory=dict))},
    order=["name", "description", "length_m", "beam_m", "mass", "damping", "windage",
           "wave_drift_abeam_ratio", "gnss_antenna_m", "thrusters", "uncertainty_correlation",
           "sources"])


# ----------------------------------------------------------------------------- scenario


Initial = core_section("initial", "Initial")
WindConfig = core_section("wind", "WindConfig")
WavesConfig = core_section("waves", "WavesConfig")
CurrentConfig = core_section("current", "CurrentConfig")


WeatherChange = core_section("weather_change", "WeatherChange")
#: the station keeper, the estimator in its loop, its feed-forward and the weather-optimal
#: heading: the core's ``ControllerSpec`` (which resolves the defaults that follow from the
#: vessel: the bandwidths from its length, the heading's rate from its yaw authority)
ControllerConfig = core_section("controller", "ControllerConfig")
SetpointConfig = core_section("setpoint", "SetpointConfig")
ThrusterCommandConfig = core_section("helm_command", "ThrusterCommandConfig")
SegmentConfig = core_section("segment", "SegmentConfig", composite={
    "commands": (dict[str, ThrusterCommandConfig], {})})
GnssConfig = core_section("gnss_position", "GnssConfig")
VelocityConfig = core_section("velocity", "VelocityConfig")
HeadingConfig = core_section("heading", "HeadingConfig")
YawRateConfig = core_section("yaw_rate", "YawRateConfig")
SensorsConfig = core_section("sensors", "SensorsConfig", composite={
    "gnss_position": (GnssConfig, GnssConfig()), "velocity": (VelocityConfig, VelocityConfig()),
    "heading": (HeadingConfig, HeadingConfig()), "yaw_rate": (YawRateConfig, YawRateConfig())})


_SCENARIO_DOC = """A scenario (the schema of the files in ``presets/scenarios``).

    ``vessel`` is a preset name or a path to a vessel TOML (relative to the scenario file),
    or an inline vessel table. A ``controller`` table means station keeping (with
    ``setpoints``, by default holding the initial pose); ``open_loop`` segments instead
    give the helm commands directly. One of the two, not both.
    """


class _ScenarioRules(_Strict):
    """What the scenario file adds to the core's scenario: the vessel by name or path, the
    core's checks before any work, and the core's form."""

    @model_validator(mode="before")
    @classmethod
    def _resolve_vessel(cls, data: Any) -> Any:
        # the vessel and the estimator's vessel by preset name or path (relative to the file)
        if isinstance(data, dict):
            data = dict(data)
            base = data.pop("_base_dir", None)
            for key in ("vessel", "estimator_vessel"):
                if isinstance(data.get(key), str | Path):
                    data[key] = _vessel_data(str(data[key]), base, key)
        return data

    @model_validator(mode="after")
    def _core_checks(self) -> Scenario:
        # the core's checks before any work (windward_core::scenario::ScenarioSpec::resolve,
        # windward_core::sim::check): control and setpoints that fit together, thruster ids,
        # times in order, the in-loop method, the sensors' rates, run length, thrust lags and
        # stiffness against dt_s
        try:
            _core.check_scenario(self.to_core_json())
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def to_core(self) -> dict[str, Any]:
        """The scenario in the Rust core's form (SI, radians): the file by the unit rule
        (:func:`core_form`), the vessel assembled, without the description."""
        return core_form(self, skip=("description", "vessel", "estimator_vessel")) | {
            "vessel": self.vessel.to_core(),
            "estimator_vessel": None if self.estimator_vessel is None
            else self.estimator_vessel.to_core()}

    def to_core_json(self) -> str:
        return json.dumps(self.to_core())

    def with_changes(self, **changes: Any) -> Scenario:
        """A validated copy with top-level fields replaced (nested tables as dicts or models)."""
        data = self.model_dump()
        for k, val in changes.items():
            data[k] = val.model_dump() if isinstance(val, BaseModel) else val
        return _validate(Scenario, data, f"scenario {self.name!r}")


#: The core's ``name``, ``duration_s``, ``dt_s``, ``seed``, ``truth_window_s`` and
#: ``[initial]``, and the file's own tables: the vessel (by name, path or inline), the
#: weather's, the controller's and setpoints or open-loop segments, the sensors'
Scenario = core_section(
    "scenario", "Scenario", base=_ScenarioRules, doc=_SCENARIO_DOC,
    composite={"vessel": (Vessel, ...), "initial": (Initial, Initial()),
               "wind": (WindConfig, WindConfig()), "waves": (WavesConfig, WavesConfig()),
               "current": (CurrentConfig, CurrentConfig()),
               "weather_change": (WeatherChange | None, None),
               "controller": (ControllerConfig | None, None),
               "setpoints": (list[SetpointConfig], []),
               "open_loop": (list[SegmentConfig] | None, None),
               "sensors": (SensorsConfig, SensorsConfig()),
               "estimator_vessel": (Vessel | None, None)},
    file_only={"description": (str, "")},
    order=["name", "description", "vessel", "duration_s", "dt_s", "seed", "truth_window_s",
           "initial", "wind", "waves", "current", "weather_change", "controller",
           "setpoints", "open_loop", "sensors", "estimator_vessel"])


# ----------------------------------------------------------------------------- loading


def _shown(value: Any, limit: int = 80) -> str:
    """A value as an error message shows it: a list by its length, anything long cut."""
    if isinstance(value, list | tuple) and len(repr(value)) > limit:
        return f"a list of {len(value)} items"
    if isinstance(value, dict) and len(repr(value)) > limit:
        return f"a table of {len(value)} keys"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _loc(error: Any) -> list[str]:
    return [str(p) for p in error["loc"] if not str(p).startswith("function-after")]


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The schema classes a field's type can hold (through lists, unions and Optional)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in get_args(annotation) for m in _models_in(a)]


def _keys_at(model: type[BaseModel] | None, path: list[str]) -> list[str]:
    """Every key the schema allows in the table at ``path`` (list indices and union tags in
    the path are passed over), for suggesting what a mistyped key meant."""
    models = [model] if model is not None else []
    for part in path:
        inner = [m2 for m in models if part in m.model_fields
                 for m2 in _models_in(m.model_fields[part].annotation)]
        models = inner or models  # an index or a tag: the same tables, one level down
    return sorted({k for m in models for k in m.model_fields})


def _format_error(err: ValidationError, source: str,
                  model: type[BaseModel] | None = None) -> str:
    import difflib

    errors = err.errors()
    # an unknown key beside a missing one in the same table is most often a typo: name the
    # unknown key first, with the missing key it was probably meant to be
    unknown = [e for e in errors if e["type"] == "extra_forbidden"]
    first = unknown[0] if unknown else errors[0]
    loc = ".".join(_loc(first))
    msg = first["msg"].removeprefix("Value error, ")
    kind = first["type"]
    if kind == "missing":
        text = f"{loc}: missing; expected a value"
    elif kind == "extra_forbidden":
        here = _loc(first)
        missing = [_loc(e)[-1] for e in errors
                   if e["type"] == "missing" and _loc(e)[:-1] == here[:-1]]
        close = difflib.get_close_matches(here[-1], missing, n=1, cutoff=0.6) if here else []
        known = difflib.get_close_matches(here[-1], _keys_at(model, here[:-1]), n=1,
                                          cutoff=0.6) if here and not close else []
        text = (f"{loc}: unknown key (value {_shown(first['input'])}); " + (
            f"did you mean {close[0]}, which is missing?" if close
            else f"did you mean {known[0]}?" if known
            else "expected one of the documented keys"))
    elif loc:
        text = f"{loc}: got {_shown(first['input'])}; expected: {msg}" if "input" in first \
            and not isinstance(first["input"], dict) else f"{loc}: {msg}"
    else:
        text = msg
    more = len(errors) - 1
    suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    return f"{source}: {text}{suffix}"


def _validate(model: type[BaseModel], data: Any, source: str) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_format_error(e, source, model)) from None
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """A TOML file's table; an unreadable file or bad TOML is one :class:`ConfigError` line."""
    text = read_text(path, what, ConfigError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{what} {str(path)!r}: not valid TOML ({e})") from None


def vessel_presets() -> list[str]:
    """Names of the built-in vessels."""
    return sorted(p.name.removesuffix(".toml") for p in (_PRESETS / "vessels").iterdir()
                  if p.name.endswith(".toml"))


def scenario_presets() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.name.removesuffix(".toml") for p in (_PRESETS / "scenarios").iterdir()
                  if p.name.endswith(".toml"))


def _vessel_data(ref: str, base_dir: str | None, field: str = "vessel") -> dict[str, Any]:
    """A vessel's table from a preset name or a path (relative to ``base_dir``); ``field``
    names it in the error (``vessel``, ``estimator_vessel``)."""
    if ref in vessel_presets():
        return tomllib.loads((_PRESETS / "vessels" / f"{ref}.toml").read_text())
    path = Path(ref)
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    if path.suffix != ".toml" or not path.exists():
        raise ConfigError(
            f"{field}: got {ref!r}; expected a preset ({', '.join(vessel_presets())}) "
            "or the path of a vessel .toml file")
    return read_toml(path, field)


def load_vessel(ref: str | Path | dict[str, Any]) -> Vessel:
    """A vessel from a preset name, a TOML path or a dict; raises :class:`ConfigError`."""
    if isinstance(ref, dict):
        return _validate(Vessel, ref, "vessel")
    return _validate(Vessel, _vessel_data(str(ref), None), f"vessel {str(ref)!r}")


def load_scenario(ref: str | Path | dict[str, Any]) -> Scenario:
    """A scenario from a preset name, a TOML path or a dict; raises :class:`ConfigError`."""
    if isinstance(ref, Scenario):
        return ref
    if isinstance(ref, dict):
        return _validate(Scenario, ref, "scenario")
    name = str(ref)
    if name in scenario_presets():
        data = tomllib.loads((_PRESETS / "scenarios" / f"{name}.toml").read_text())
        return _validate(Scenario, data, f"scenario {name!r}")
    path = Path(name)
    if path.suffix != ".toml" or not path.exists():
        raise ConfigError(
            f"scenario: got {name!r}; expected a built-in scenario "
            f"({', '.join(scenario_presets())}) or the path of a scenario .toml file")
    data = read_toml(path, "scenario")
    data["_base_dir"] = str(path.parent)
    return _validate(Scenario, data, str(path))
