"""Vessel and scenario descriptions: the file format's schemas.

Files are TOML. Each schema is a pydantic model that rejects unknown keys, NaN and
infinities, and physically impossible values; every error becomes a one-line
:class:`~windward.errors.ConfigError` naming the field, the value and what was expected.
Degrees in files, radians in the core: :meth:`Vessel.to_core` and :meth:`Scenario.to_core`
convert at this edge and produce the JSON the Rust core reads.

The sections that are the core's own structs under the same names (``[wind]``,
``[waves]``, ``[current]``, ``[initial]``, ``[mass]``, ``[damping]``, ``[windage]``,
``[[thrusters]]`` with their ``mount``, linear and quadratic ``map`` and ``uncertainty``,
and the scenario's and the vessel's own numbers) are not declared here: their models are
built from the core's schemas (:func:`core_section`, :func:`core_union`, from
``windward_core::schema``), fields, documentation, ranges and defaults, so a new field of
theirs is written once, in the Rust struct (and so is the assembly of M and D_L from the
named terms). The rest (notes,
presets and the vessel by name, per-vessel defaults, the controller's derived settings, the
table map's per-cent throttle, a thruster id's rule, the checks across fields) is what the
file format adds, declared here.

Frames and signs are those of ``docs/conventions.md``.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, model_validator

from windward import _core
from windward.errors import ConfigError
from windward.textfile import read_text

_PRESETS = resources.files("windward") / "presets"

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Probability = Annotated[float, Field(ge=0, lt=1)]
Triple = Annotated[list[PositiveFloat], Field(min_length=3, max_length=3)]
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
        name, conv = core_name, float
        keep = prop.get("x-file-unit") == "rad/s"
        for unit, core in _CORE_UNITS.items():
            if core_name.endswith(core) and not keep:
                name, conv = core_name.removesuffix(core) + unit, math.degrees
                break
        if "const" in prop:
            fields[name] = (Literal[prop["const"]], ...)
            continue
        types = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
        kind = _JSON_TYPES[next(t for t in types if t != "null")]
        if kind is not float:  # an integer's bounds and default as they are
            conv = _same
        limits = {key: conv(prop[js]) for js, key in (
            ("minimum", "ge"), ("maximum", "le"), ("exclusiveMinimum", "gt"),
            ("exclusiveMaximum", "lt")) if js in prop}
        limits |= _lengths(prop)
        value = prop.get("default")
        default = ... if core_name in required else (
            conv(value) if value is not None else value)
        annotated: Any = Annotated[kind, Field(**limits)]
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


def core_form(section: BaseModel) -> dict[str, Any]:
    """A section whose fields the core's struct has under the same names, into the core's
    form by the units in the names alone: ``x_deg`` becomes ``x_rad`` and ``x_dps``
    ``x_radps`` (in radians), a nested section likewise, every other field as it is. This
    is the one rule that joins such a section to the core (the core refuses a field it does
    not know, and checks the values). The sections built by :func:`core_section` are
    declared in the core alone."""
    out: dict[str, Any] = {}
    for name in type(section).model_fields:
        value = getattr(section, name)
        for unit, core in _CORE_UNITS.items():
            if name.endswith(unit):
                name = name.removesuffix(unit) + core
                value = None if value is None else math.radians(value)
                break
        else:
            if isinstance(value, BaseModel):
                value = core_form(value)
        out[name] = value
    return out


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
            "thrusters": [t.to_core() for t in self.thrusters],
        }

    def to_core_json(self) -> str:
        return json.dumps(self.to_core())


#: A vessel description (the schema of the files in ``presets/vessels``): the core's
#: ``name``, ``length_m``, ``[windage]`` and ``[[thrusters]]``, and the file's own notes,
#: beam, ``[mass]`` and ``[damping]`` (named terms) and ``[sources]``
Vessel = core_section(
    "vessel", "Vessel", base=_VesselRules,
    doc="A vessel description (the schema of the files in ``presets/vessels``).",
    composite={"windage": (Windage, ...), "thrusters": (list[Thruster], ...)},
    file_only={"description": (str, ""), "beam_m": (PositiveFloat | None, None),
               "mass": (MassProperties, ...), "damping": (DampingCoefficients, ...),
               "sources": (dict[str, str], Field(default_factory=dict))},
    order=["name", "description", "length_m", "beam_m", "mass", "damping", "windage",
           "thrusters", "sources"])


# ----------------------------------------------------------------------------- scenario


Initial = core_section("initial", "Initial")
WindConfig = core_section("wind", "WindConfig")
WavesConfig = core_section("waves", "WavesConfig")
CurrentConfig = core_section("current", "CurrentConfig")


class WeatherChange(_Strict):
    """From ``time_s`` on, every weather source's direction turns by ``turn_deg`` (clockwise)."""

    time_s: PositiveFloat
    turn_deg: float


#: Share of a vessel's yaw authority its yaw damping may take while the weather-optimal
#: heading turns it, and the rate's bounds, deg/s (:func:`weather_heading_rate_dps`)
HEADING_YAW_SHARE = 0.1
HEADING_RATE_BOUNDS_DPS = (0.1, 2.0)


def weather_heading_rate_dps(vessel: Vessel) -> float:
    """The weather-optimal heading's default rate for a vessel: the yaw rate r at which the
    hull's yaw damping, ``N_r r + N_rr r^2``, takes :data:`HEADING_YAW_SHARE` of the largest
    yaw moment its thrusters give (a pure yaw demand through the allocation), within
    :data:`HEADING_RATE_BOUNDS_DPS`. Turning a supply vessel at a small boat's 2 deg/s
    takes most of its thrust (about 900 kN of summed thrust against 300 kN holding
    beam-on); a tenth of the authority leaves the rest for holding position."""
    moment = abs(_core.allocate(vessel.to_core_json(), [0.0, 0.0, 1e12])["achieved"][2])
    m = HEADING_YAW_SHARE * moment
    lin, quad = vessel.damping.yaw_linear, vessel.damping.yaw_quadratic or 0.0
    lo, hi = HEADING_RATE_BOUNDS_DPS
    if quad > 0:
        r = (-lin + math.sqrt(lin * lin + 4.0 * quad * m)) / (2.0 * quad)
    elif lin > 0:
        r = m / lin
    else:  # no yaw damping: nothing to spend the authority on
        return hi
    return float(min(max(math.degrees(r), lo), hi))


class ControllerConfig(_Strict):
    """Nonlinear PID station keeper; bandwidths default from the vessel's length."""

    bandwidth_radps: Triple | None = None
    damping_ratio: PositiveFloat = 1.0
    reference_bandwidth_radps: Triple | None = None
    reference_speed_mps: PositiveFloat = 0.5
    reference_yaw_rate_dps: PositiveFloat = 5.0
    integral_limit_fraction: Annotated[float, Field(gt=0, le=1)] = 0.7
    rate_hz: PositiveFloat = 10.0
    #: an estimator in the loop whose force is fed forward (issue 12); none = off
    feed_forward: str | None = None
    #: full feed-forward while the estimate is ok with sigma at or below this, deg ...
    feed_forward_full_below_deg: NonNegFloat = 10.0
    #: ... none from this sigma on, deg
    feed_forward_none_above_deg: PositiveFloat = 30.0
    #: the largest change of the feed-forward gain per second
    feed_forward_gain_rate_per_s: PositiveFloat = 0.1
    #: fault injection (tests, demonstrations): the fed-forward force turned by this, deg
    feed_forward_error_deg: float = 0.0
    #: a reference for the simulator only: feed forward the simulator's own environmental
    #: force (the truth, X, Y and N) instead of the estimate, at full gain
    feed_forward_exact: bool = False
    #: "fixed" (the setpoints' heading) or "weather-optimal": the heading setpoint follows
    #: the in-loop estimate (the feed_forward method, or kalman) bow into the weather
    heading_mode: Literal["fixed", "weather-optimal"] = "fixed"
    #: 0 = bow into the weather, 180 = stern to it (boats that hold better that way)
    heading_offset_deg: float = 0.0
    #: start turning when the weather is more than this off the target, deg
    heading_dead_band_deg: PositiveFloat = 10.0
    #: the heading setpoint's largest rate, deg/s; none = the vessel's own
    #: (:func:`weather_heading_rate_dps`: yaw damping taking a tenth of its yaw authority)
    heading_rate_dps: PositiveFloat | None = None
    #: follow an estimate with sigma at or below this, deg: one that is ok, or wide only by
    #: its sigma (drives pushing against each other beam-on give a wide one, and it narrows
    #: as the bow comes round, so a first turn on a rough estimate is what sharpens it), or
    #: in model-doubt at half the rate; never one too small to mean anything or converging
    heading_max_sigma_deg: PositiveFloat = 60.0
    #: the estimated direction followed through an exponential mean over this time, s
    heading_smoothing_s: PositiveFloat = 30.0

    @model_validator(mode="after")
    def _feed_forward(self) -> ControllerConfig:
        usable = [m for m in _core.METHOD_NAMES if m not in ("arx", "baseline-gain-free")]
        if self.feed_forward is not None and self.feed_forward not in usable:
            raise ValueError(f"feed_forward = {self.feed_forward!r}: expected one of "
                             f"{', '.join(usable)} (a method that estimates a force)")
        if self.feed_forward_exact and self.feed_forward is None:
            raise ValueError("feed_forward_exact = true: expected feed_forward = <method> as "
                             "well (its estimate is still run and logged beside the truth)")
        if self.feed_forward_none_above_deg <= self.feed_forward_full_below_deg:
            raise ValueError(f"feed_forward_none_above_deg = {self.feed_forward_none_above_deg}"
                             ": expected a sigma above feed_forward_full_below_deg's "
                             f"{self.feed_forward_full_below_deg}")
        return self

    def in_loop_core(self, vessel: Vessel) -> dict[str, Any] | None:
        """The core's ``in_loop`` table (the estimator in the loop, its feed-forward and the
        weather-optimal heading), or None when neither is on."""
        optimal = self.heading_mode == "weather-optimal"
        if self.feed_forward is None and not optimal:
            return None
        rate_dps = self.heading_rate_dps or weather_heading_rate_dps(vessel)
        return {"method": {"name": self.feed_forward or "kalman"},
                "feed_forward": self.feed_forward is not None,
                "full_below_rad": math.radians(self.feed_forward_full_below_deg),
                "none_above_rad": math.radians(self.feed_forward_none_above_deg),
                "gain_rate_per_s": self.feed_forward_gain_rate_per_s,
                "error_rad": math.radians(self.feed_forward_error_deg),
                "exact_disturbance": self.feed_forward_exact,
                "heading": {"offset_rad": math.radians(self.heading_offset_deg),
                            "dead_band_rad": math.radians(self.heading_dead_band_deg),
                            "rate_radps": math.radians(rate_dps),
                            "max_sigma_rad": math.radians(self.heading_max_sigma_deg),
                            "smoothing_s": self.heading_smoothing_s}
                if optimal else None}

    def to_core(self, length_m: float) -> dict[str, Any]:
        # w_n = 0.3 sqrt(g / L): 0.31 rad/s at 9 m, 0.11 rad/s at 76 m (docs/conventions.md)
        w = 0.3 * math.sqrt(9.81 / length_m)
        bw = self.bandwidth_radps or (w, w, 1.5 * w)
        rbw = self.reference_bandwidth_radps or tuple(0.5 * b for b in bw)
        return {
            "bandwidth_radps": list(bw),
            "damping_ratio": self.damping_ratio,
            "reference_bandwidth_radps": list(rbw),
            "reference_speed_limit": [self.reference_speed_mps, self.reference_speed_mps,
                                      math.radians(self.reference_yaw_rate_dps)],
            "integral_limit_fraction": self.integral_limit_fraction,
            "rate_hz": self.rate_hz,
        }


class SetpointConfig(_Strict):
    """From ``time_s`` on, hold this position and heading; omitted fields keep their value."""

    time_s: NonNegFloat = 0.0
    north_m: float | None = None
    east_m: float | None = None
    heading_deg: float | None = None


class ThrusterCommandConfig(_Strict):
    """One thruster's helm command in an open-loop segment."""

    throttle_pct: Annotated[float, Field(ge=0, le=100)] = 0.0
    gear: Literal[-1, 0, 1] = 0
    shaft_rpm: float = 0.0
    steering_deg: float = 0.0
    azimuth_deg: float = 0.0


class SegmentConfig(_Strict):
    """Open-loop helm commands from ``time_s`` on; a thruster left out is idle (neutral)."""

    time_s: NonNegFloat = 0.0
    commands: dict[str, ThrusterCommandConfig] = Field(default_factory=dict)


def _channel(rate_hz: float, std: float, bias: float, tc: float, p: float) -> dict[str, float]:
    return {"rate_hz": rate_hz, "noise_std": std, "bias": bias, "time_constant_s": tc,
            "dropout_probability": p}


class GnssConfig(_Strict):
    """GNSS position: Gauss-Markov error (white when time_constant_s is 0)."""

    rate_hz: PositiveFloat = 10.0
    noise_std_m: NonNegFloat = 0.3
    time_constant_s: NonNegFloat = 30.0
    dropout_probability: Probability = 0.0


class VelocityConfig(_Strict):
    """Surge and sway velocity over ground (from GNSS and heading)."""

    rate_hz: PositiveFloat = 10.0
    noise_std_mps: NonNegFloat = 0.03
    bias_mps: float = 0.0
    dropout_probability: Probability = 0.0


class HeadingConfig(_Strict):
    rate_hz: PositiveFloat = 10.0
    noise_std_deg: NonNegFloat = 0.3
    bias_deg: float = 0.0
    dropout_probability: Probability = 0.0


class YawRateConfig(_Strict):
    rate_hz: PositiveFloat = 10.0
    noise_std_dps: NonNegFloat = 0.2
    bias_dps: float = 0.0
    dropout_probability: Probability = 0.0


class SensorsConfig(_Strict):
    """Each sensor samples at its own rate; the log has a row at ``log_rate_hz``."""

    log_rate_hz: PositiveFloat = 10.0
    gnss_position: GnssConfig = GnssConfig()
    velocity: VelocityConfig = VelocityConfig()
    heading: HeadingConfig = HeadingConfig()
    yaw_rate: YawRateConfig = YawRateConfig()

    @model_validator(mode="after")
    def _rates(self) -> SensorsConfig:
        for name in ("gnss_position", "velocity", "heading", "yaw_rate"):
            rate = getattr(self, name).rate_hz
            ratio = self.log_rate_hz / rate
            if rate > self.log_rate_hz * (1 + 1e-9) or abs(ratio - round(ratio)) > 1e-6:
                raise ValueError(
                    f"{name}.rate_hz = {rate} does not divide log_rate_hz = {self.log_rate_hz}; "
                    "expected log_rate_hz / rate_hz to be a whole number")
        return self

    def to_core(self) -> dict[str, Any]:
        g, v, h, y = self.gnss_position, self.velocity, self.heading, self.yaw_rate
        return {
            "log_rate_hz": self.log_rate_hz,
            "gnss_position": _channel(g.rate_hz, g.noise_std_m, 0.0, g.time_constant_s,
                                      g.dropout_probability),
            "velocity": _channel(v.rate_hz, v.noise_std_mps, v.bias_mps, 0.0,
                                 v.dropout_probability),
            "heading": _channel(h.rate_hz, math.radians(h.noise_std_deg),
                                math.radians(h.bias_deg), 0.0, h.dropout_probability),
            "yaw_rate": _channel(y.rate_hz, math.radians(y.noise_std_dps),
                                 math.radians(y.bias_dps), 0.0, y.dropout_probability),
        }


_SCENARIO_DOC = """A scenario (the schema of the files in ``presets/scenarios``).

    ``vessel`` is a preset name or a path to a vessel TOML (relative to the scenario file),
    or an inline vessel table. A ``controller`` table means station keeping (with
    ``setpoints``, by default holding the initial pose); ``open_loop`` segments instead
    give the helm commands directly. One of the two, not both.
    """


class _ScenarioRules(_Strict):
    """What the scenario file adds to the core's scenario: the vessel by name, the
    consistency of control and setpoints, the core's checks, and the core's form."""

    @model_validator(mode="before")
    @classmethod
    def _resolve_vessel(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("vessel"), str | Path):
            data = dict(data)
            data["vessel"] = _vessel_data(str(data["vessel"]), data.pop("_base_dir", None))
        elif isinstance(data, dict):
            data = {k: v for k, v in data.items() if k != "_base_dir"}
        return data

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.open_loop is not None and self.controller is not None:
            raise ValueError("give controller (station keeping) or open_loop, not both")
        if self.open_loop is not None and self.setpoints:
            raise ValueError("setpoints need a controller, but the scenario is open_loop")
        ids = {t.id for t in self.vessel.thrusters}
        for i, seg in enumerate(self.open_loop or []):
            unknown = sorted(set(seg.commands) - ids)
            if unknown:
                raise ValueError(
                    f"open_loop[{i}].commands names thrusters {unknown}; expected ids of "
                    f"vessel {self.vessel.name!r}: {sorted(ids)}")
        for name, seq in (("setpoints", self.setpoints), ("open_loop", self.open_loop or [])):
            times = [s.time_s for s in seq]
            if times != sorted(times):
                raise ValueError(f"{name} times {times} are not in increasing order")
        return self

    @model_validator(mode="after")
    def _core_checks(self) -> Scenario:
        # the simulator's checks before any work: run length, thrust lags and stiffness
        # against dt_s (the rules live in the core, windward_core::sim::check)
        try:
            _core.check_scenario(self.to_core_json())
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def core_setpoints(self) -> list[dict[str, float]]:
        i = self.initial
        cur = [i.north_m, i.east_m, i.heading_deg]
        out = []
        for sp in self.setpoints or [SetpointConfig()]:
            cur = [sp.north_m if sp.north_m is not None else cur[0],
                   sp.east_m if sp.east_m is not None else cur[1],
                   sp.heading_deg if sp.heading_deg is not None else cur[2]]
            out.append({"time_s": sp.time_s, "north_m": cur[0], "east_m": cur[1],
                        "heading_rad": math.radians(cur[2])})
        return out

    def to_core(self) -> dict[str, Any]:
        """The scenario in the Rust core's form (SI, radians)."""
        w, v, c = self.wind, self.waves, self.current
        if self.open_loop is not None:
            segments = []
            for seg in self.open_loop:
                cmds = []
                for t in self.vessel.thrusters:
                    cc = seg.commands.get(t.id, ThrusterCommandConfig())
                    angle = cc.steering_deg if t.mount.kind == "steerable" else cc.azimuth_deg
                    cmds.append({"throttle": cc.throttle_pct / 100.0, "gear": cc.gear,
                                 "shaft_rpm": cc.shaft_rpm, "angle_rad": math.radians(angle)})
                segments.append({"time_s": seg.time_s, "commands": cmds})
            control: dict[str, Any] = {"kind": "open_loop", "segments": segments}
        else:
            ctrl = self.controller or ControllerConfig()
            control = {"kind": "station_keeping",
                       "controller": ctrl.to_core(self.vessel.length_m),
                       "setpoints": self.core_setpoints()}
        i = self.initial
        in_loop = self.controller.in_loop_core(self.vessel) if (
            self.controller is not None and self.open_loop is None) else None
        return {
            "in_loop": in_loop,
            "name": self.name,
            "vessel": self.vessel.to_core(),
            "weather": {
                "wind": core_form(w),
                "waves": core_form(v),
                "current": core_form(c),
                "change_time_s": self.weather_change.time_s if self.weather_change else 0.0,
                "change_rad": math.radians(self.weather_change.turn_deg)
                if self.weather_change else 0.0,
            },
            "control": control,
            "sensors": self.sensors.to_core(),
            "initial": core_form(i),
            "duration_s": self.duration_s,
            "dt_s": self.dt_s,
            "seed": self.seed,
            "truth_window_s": self.truth_window_s,
        }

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
    composite={"initial": (Initial, Initial())},
    file_only={"description": (str, ""), "vessel": (Vessel, ...),
               "wind": (WindConfig, WindConfig()), "waves": (WavesConfig, WavesConfig()),
               "current": (CurrentConfig, CurrentConfig()),
               "weather_change": (WeatherChange | None, None),
               "controller": (ControllerConfig | None, None),
               "setpoints": (list[SetpointConfig], Field(default_factory=list)),
               "open_loop": (list[SegmentConfig] | None, None),
               "sensors": (SensorsConfig, SensorsConfig())},
    order=["name", "description", "vessel", "duration_s", "dt_s", "seed", "truth_window_s",
           "initial", "wind", "waves", "current", "weather_change", "controller",
           "setpoints", "open_loop", "sensors"])


# ----------------------------------------------------------------------------- loading


def _shown(value: Any, limit: int = 80) -> str:
    """A value as an error message shows it: a list by its length, anything long cut."""
    if isinstance(value, list | tuple) and len(repr(value)) > limit:
        return f"a list of {len(value)} items"
    if isinstance(value, dict) and len(repr(value)) > limit:
        return f"a table of {len(value)} keys"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _format_error(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"] if not str(p).startswith("function-after"))
    msg = first["msg"].removeprefix("Value error, ")
    kind = first["type"]
    if kind == "missing":
        text = f"{loc}: missing; expected a value"
    elif kind == "extra_forbidden":
        text = (f"{loc}: unknown key (value {_shown(first['input'])}); expected one of the "
                "documented keys")
    elif loc:
        text = f"{loc}: got {_shown(first['input'])}; expected: {msg}" if "input" in first \
            and not isinstance(first["input"], dict) else f"{loc}: {msg}"
    else:
        text = msg
    more = len(err.errors()) - 1
    suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    return f"{source}: {text}{suffix}"


def _validate(model: type[BaseModel], data: Any, source: str) -> Any:
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(_format_error(e, source)) from None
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


def _vessel_data(ref: str, base_dir: str | None) -> dict[str, Any]:
    if ref in vessel_presets():
        return tomllib.loads((_PRESETS / "vessels" / f"{ref}.toml").read_text())
    path = Path(ref)
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    if path.suffix != ".toml" or not path.exists():
        raise ConfigError(
            f"vessel: got {ref!r}; expected a preset ({', '.join(vessel_presets())}) "
            "or the path of a vessel .toml file")
    return read_toml(path, "vessel")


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
