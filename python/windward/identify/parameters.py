"""The numbers identification and calibration fit, as typed objects.

Each :class:`Parameter` knows how to read its value from a vessel, how to set it in a vessel
description, what lower bound it has, which manoeuvre excites it (for the one-line refusal
when the trials do not), and which of the thrusters' uncertainty fields its standard error
becomes (docs/vessels.md). :func:`with_values` builds a vessel from a base and fitted values,
:func:`with_uncertainty` writes the standard errors into it; both are shared by
:func:`~windward.identify.identify` (one shared thrust map, masses and damping) and
:func:`~windward.identify.calibrate` (each drive's map on its own).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from windward.config import LinearMap, Vessel, load_vessel
from windward.errors import WindwardError


class IdentificationError(WindwardError):
    """Trials that cannot give a parameter (too little excitation) or cannot be read."""


@dataclass(frozen=True)
class Parameter:
    """One identified number of a vessel."""

    name: str
    lower: float
    manoeuvre: str  # what excites it, for the message when it is not identifiable
    upper: float = math.inf  # the vessel schema's own bound, where it has one

    def value(self, v: Vessel) -> float:
        raise NotImplementedError

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        """Sets the value in ``d``, a ``model_dump`` of ``base``."""
        raise NotImplementedError

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        """Where the standard error goes: (thruster index, uncertainty field, relative?)."""
        return []

    def reference(self, v: Vessel, value: float) -> float:
        """What a relative standard error is relative to: the value itself."""
        return value


@dataclass(frozen=True)
class ThrustGain(Parameter):
    """Every drive's gain ahead scaled together (a linear map's ``gain_n`` or a quadratic
    one's ``k_ahead_n_per_rpm2``); the value is the first drive's. The drives of a family
    (``families``, :func:`drive_families`) share one value, as they share one map: the
    first family's is the value, another's the value times the base's ratio of their first
    drives. Its standard error is the uncertainty of the drives in ``known`` (None: every
    drive); a family with a :class:`FamilyGain` of its own (a bow thruster beside the mains)
    is set by that afterwards."""

    known: tuple[int, ...] | None = None
    families: tuple[tuple[int, ...], ...] = ()

    def value(self, v: Vessel) -> float:
        return _gain(v.thrusters[0].map)

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        g0 = self.value(base)
        lead = {i: fam[0] for fam in self.families for i in fam}
        for i, t in enumerate(d["thrusters"]):
            key = "gain_n" if t["map"]["kind"] == "linear" else "k_ahead_n_per_rpm2"
            if i in lead:
                t["map"][key] = _gain(base.thrusters[lead[i]].map) / g0 * value
            else:
                t["map"][key] = t["map"][key] / g0 * value

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        drives = range(len(d["thrusters"])) if self.known is None else self.known
        return [(i, "gain_rel", True) for i in drives]


@dataclass(frozen=True)
class FamilyGain(Parameter):
    """The gain ahead of one family of alike drives beside the boat's first (a bow thruster
    beside the mains, :func:`drive_families`), shared by its drives; the value is the
    family's first drive's ``gain_n`` or ``k_ahead_n_per_rpm2``. Set after
    :class:`ThrustGain`, which scales every drive, so it overrides that for its family."""

    thrusters: tuple[int, ...] = ()

    def value(self, v: Vessel) -> float:
        m = v.thrusters[self.thrusters[0]].map
        return float(m.gain_n if m.kind == "linear" else m.k_ahead_n_per_rpm2)

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        for i in self.thrusters:
            m = d["thrusters"][i]["map"]
            m["gain_n" if m["kind"] == "linear" else "k_ahead_n_per_rpm2"] = value

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        return [(i, "gain_rel", True) for i in self.thrusters]


@dataclass(frozen=True)
class AsternGain(Parameter):
    """Every shaft-speed drive's gain astern (``k_astern_n_per_rpm2``) scaled together; the
    value is the first such drive's. The drives of a family (``families``) share one value:
    the first family's is the value, another's the value times the base's ratio of their
    first drives."""

    families: tuple[tuple[int, ...], ...] = ()

    def value(self, v: Vessel) -> float:
        return v.thrusters[self.families[0][0]].map.k_astern_n_per_rpm2

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        a0 = self.value(base)
        for fam in self.families:
            k = base.thrusters[fam[0]].map.k_astern_n_per_rpm2 / a0 * value
            for i in fam:
                d["thrusters"][i]["map"]["k_astern_n_per_rpm2"] = k

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        return [(i, "reverse_factor_rel", True) for fam in self.families for i in fam]


_UNCERTAINTY = {"gain_n": ("gain_rel", True), "reverse_factor": ("reverse_factor_rel", True),
                "idle_ahead_n": ("idle_ahead_n", False), "idle_astern_n": ("idle_astern_n", False)}


@dataclass(frozen=True)
class SharedMapValue(Parameter):
    """A linear map's ``reverse_factor``, ``idle_ahead_n`` or ``idle_astern_n`` (``key``),
    one value for every drive of one family of alike drives (:func:`drive_families`; the
    first drive of the family reads it)."""

    key: str = "reverse_factor"
    thrusters: tuple[int, ...] = (0,)

    def value(self, v: Vessel) -> float:
        return float(getattr(v.thrusters[self.thrusters[0]].map, self.key))

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        for i in self.thrusters:
            d["thrusters"][i]["map"][self.key] = value

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        field, rel = _UNCERTAINTY[self.key]
        return [(i, field, rel) for i in self.thrusters]


#: The vessel schema's largest reverse factor (``LinearMap.reverse_factor``).
REVERSE_FACTOR_MAX = next(m.le for m in LinearMap.model_fields["reverse_factor"].metadata
                          if hasattr(m, "le"))


def _gain(m: Any) -> float:
    return float(m.gain_n if m.kind == "linear" else m.k_ahead_n_per_rpm2)


def drive_families(v: Vessel) -> list[tuple[int, ...]]:
    """The drives with a linear or a shaft-speed (quadratic) map grouped into families of
    alike drives, in the thrusters' order: the same kind of map and of mount (for a fixed
    one, a parallel line of thrust), in the same half of the hull (fore or aft of the body
    origin, or within a tenth of the length of each other) and with gains within a factor
    of 2 of the family's first. Twin or triple outboards are one family, and so are two bow
    tunnel thrusters. A bow thruster beside the outboards is one of its own, whose gain,
    reverse factor and idle thrusts are not theirs, and so is a stern thruster beside the
    bow thruster (the yaw moment they must share tells their gains apart)."""
    families: list[list[int]] = []
    for i, t in enumerate(v.thrusters):
        if t.map.kind not in ("linear", "quadratic"):
            continue
        for fam in families:
            f = v.thrusters[fam[0]]
            if f.mount.kind != t.mount.kind or f.map.kind != t.map.kind:
                continue
            parallel = (t.mount.kind != "fixed" or abs(math.cos(math.radians(
                t.mount.angle_deg - f.mount.angle_deg))) > 0.9)
            station = t.x_m * f.x_m > 0.0 or abs(t.x_m - f.x_m) <= 0.1 * v.length_m
            if parallel and station and 0.5 <= _gain(t.map) / _gain(f.map) <= 2.0:
                fam.append(i)
                break
        else:
            families.append([i])
    return [tuple(f) for f in families]


@dataclass(frozen=True)
class DriveMapValue(Parameter):
    """One drive's linear-map value (``gain_n``, ``reverse_factor``, ``idle_ahead_n``,
    ``idle_astern_n``), as calibration fits them drive by drive."""

    thruster: int = 0
    key: str = "gain_n"

    def value(self, v: Vessel) -> float:
        return float(getattr(v.thrusters[self.thruster].map, self.key))

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        d["thrusters"][self.thruster]["map"][self.key] = float(min(max(value, self.lower),
                                                                   self.upper))

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        field, rel = _UNCERTAINTY[self.key]
        return [(self.thruster, field, rel)]


@dataclass(frozen=True)
class AngleOffset(Parameter):
    """One movable drive's angle offset (``angle_offset_deg``: the zero of its steering or
    azimuth sensor; the thrust points along the logged angle plus it), in degrees as the
    file gives it. Its standard error becomes the thruster's ``angle_deg`` uncertainty."""

    thruster: int = 0

    def value(self, v: Vessel) -> float:
        return float(v.thrusters[self.thruster].angle_offset_deg)

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        d["thrusters"][self.thruster]["angle_offset_deg"] = float(max(value, self.lower))

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        return [(self.thruster, "angle_deg", False)]


@dataclass(frozen=True)
class DriveScale(Parameter):
    """One drive's thrust ahead or astern (``side``) of a quadratic or table map, scaled as a
    whole: the value is ``k_ahead_n_per_rpm2`` / ``k_astern_n_per_rpm2``, or the table's
    largest thrust on that side, and setting it scales every knot of that side by the same
    factor (a sweep fixes a drive's level, not the shape of its curve; the shape stays the
    given table's). Its standard error becomes ``gain_rel`` (ahead) or
    ``reverse_factor_rel`` (astern), as docs/vessels.md defines them for these maps."""

    thruster: int = 0
    side: str = "ahead"

    @staticmethod
    def _level(m: dict[str, Any], side: str) -> float:
        if m["kind"] == "quadratic":
            return float(m[f"k_{side}_n_per_rpm2"])
        return float(max(f for _, f in m[side]))

    def value(self, v: Vessel) -> float:
        return self._level(v.thrusters[self.thruster].map.model_dump(mode="python"), self.side)

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        m = d["thrusters"][self.thruster]["map"]
        k = max(value, self.lower) / max(self.value(base), 1e-300)
        if m["kind"] == "quadratic":
            m[f"k_{self.side}_n_per_rpm2"] *= k
        else:
            m[self.side] = [[x, f * k] for x, f in m[self.side]]

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        return [(self.thruster, "gain_rel" if self.side == "ahead" else "reverse_factor_rel",
                 True)]


@dataclass(frozen=True)
class TableKnot(Parameter):
    """One knot of the thrust tables, ``side`` ahead or astern, knot ``knot``, shared by
    every drive (identification fits one thrust map for the boat, as :class:`ThrustGain`
    does for linear and quadratic maps). The value is the knot's *rise*, its thrust less the
    knot's before (the first knot: its thrust), N, of the first drive; a rise is at least 0,
    so every table the fit tries stays monotone. Setting it scales every drive's rise by the
    same factor and moves the knots after it with it, so that each keeps its own rise. Its
    standard error, relative to the knot's thrust, becomes ``gain_rel`` (ahead) or
    ``reverse_factor_rel`` (astern); of several knots the widest (:func:`with_uncertainty`).
    """

    side: str = "ahead"
    knot: int = 0

    def _rise(self, knots: list[list[float]]) -> float:
        return knots[self.knot][1] - (knots[self.knot - 1][1] if self.knot else 0.0)

    def value(self, v: Vessel) -> float:
        return float(self._rise(v.thrusters[0].map.model_dump(mode="python")[self.side]))

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        r0 = self.value(base)
        value = max(value, self.lower)
        for t, tb in zip(d["thrusters"], base.thrusters, strict=True):
            knots = [list(k) for k in t["map"][self.side]]
            rb = self._rise(tb.map.model_dump(mode="python")[self.side])
            shift = (value * rb / r0 if r0 > 0 else value) - self._rise(knots)
            for k in range(self.knot, len(knots)):
                knots[k][1] += shift
            t["map"][self.side] = knots

    def uncertainty(self, d: dict[str, Any]) -> list[tuple[int, str, bool]]:
        field = "gain_rel" if self.side == "ahead" else "reverse_factor_rel"
        return [(i, field, True) for i in range(len(d["thrusters"]))]

    def reference(self, v: Vessel, value: float) -> float:
        return float(v.thrusters[0].map.model_dump(mode="python")[self.side][self.knot][1])


def table_knot_weights(v: Vessel, cols: dict[str, Any], side: str) -> np.ndarray:
    """Per sample and knot of ``side``, the largest weight any drive's interpolation puts
    on that knot (linear between knots, the last held beyond: docs/vessels.md): a knot that
    no sample weighs cannot be identified."""
    m = v.thrusters[0].map
    xs = np.array([x for x, _ in getattr(m, side)]) * (0.01 if m.input == "throttle_pct"
                                                        else 1.0)
    out = np.zeros((len(cols["time_s"]), len(xs)))
    sign = 1.0 if side == "ahead" else -1.0
    for i in range(len(v.thrusters)):
        if m.input == "throttle_pct":
            gear = np.asarray(cols["gear"][i])
            x = np.where(np.round(gear) == sign, np.asarray(cols["throttle"][i]), np.nan)
        else:
            rpm = np.asarray(cols["shaft_rpm"][i])
            x = np.where(np.sign(rpm) == sign, np.abs(rpm), np.nan)
        for j in range(len(xs)):
            w = np.interp(x, xs, np.eye(len(xs))[j])
            out[:, j] = np.maximum(out[:, j], np.nan_to_num(w, nan=0.0))
    return out


@dataclass(frozen=True)
class Inertia(Parameter):
    """The sway (axis 1) or yaw (axis 2) diagonal of the mass matrix, rigid body plus added
    mass; set through the added mass (or the matrix, when the vessel gives one)."""

    axis: int = 1

    def value(self, v: Vessel) -> float:
        return float(np.array(v.mass.mass_matrix())[self.axis, self.axis])

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        mass = d["mass"]
        if mass.get("matrix") is not None:
            mat = [list(r) for r in mass["matrix"]]
            mat[self.axis][self.axis] = value
            mass["matrix"] = mat
        elif self.axis == 1:
            mass["added_mass_sway_kg"] = max(value - mass["mass_kg"], 0.0)
        else:
            mass["added_mass_yaw_kgm2"] = max(value - mass["inertia_z_kgm2"], 0.0)


@dataclass(frozen=True)
class DampingTerm(Parameter):
    """One damping coefficient (the name is the key in ``[damping]``)."""

    def value(self, v: Vessel) -> float:
        return float(getattr(v.damping, self.name))

    def apply(self, d: dict[str, Any], value: float, base: Vessel) -> None:
        d["damping"][self.name] = value


def vessel_parameters(v: Vessel) -> list[Parameter]:
    """What the trials identify for this vessel: the thrust map shared by its drives, the
    sway and yaw inertia and every damping term (the surge inertia is the known scale)."""
    kinds = {t.map.kind for t in v.thrusters}
    out: list[Parameter] = []
    if "table" in kinds:
        maps = [t.map for t in v.thrusters]
        if kinds != {"table"} or any(
                (m.input, [x for x, _ in m.ahead], [x for x, _ in m.astern])
                != (maps[0].input, [x for x, _ in maps[0].ahead],
                    [x for x, _ in maps[0].astern]) for m in maps):
            raise IdentificationError(
                f"vessel {v.name!r}: thrust tables are identified as one map for the boat; "
                "expected every drive with a table on the same knots (input, throttle or "
                "rpm per knot)")
        for side, trial in (("ahead", "accelerate-ahead / ahead-faster"),
                            ("astern", "astern / astern-faster")):
            for j, (x, _) in enumerate(getattr(maps[0], side)):
                out.append(TableKnot(f"table_{side}[{j}]_rise_n", 0.0,
                                     f"{trial} (the helm near {x:g} "
                                     f"{'%' if maps[0].input == 'throttle_pct' else 'rpm'})",
                                     side=side, knot=j))
    else:
        families = drive_families(v)
        # every family beside the first gets a gain ahead of its own; the astern gain of
        # shaft-speed maps is one for the boat, the families at the base's ratio (with one
        # per family the supply's weathered trials drifted: docs/identification.md)
        own = families[1:]
        out.append(ThrustGain("thrust_gain", 1e-6, "accelerate-ahead (a run ahead from rest)",
                              known=families[0] if own else None, families=tuple(families)))
        shaft = tuple(fam for fam in families if v.thrusters[fam[0]].map.kind == "quadratic")
        if shaft:
            out.append(AsternGain("astern_gain", 1e-6, "astern (propellers reversed)",
                                  families=shaft))
        for k, fam in enumerate(families):
            # the first family's names are the boat's map's; another family (a bow
            # thruster beside the mains) is named by its drives
            prefix = "" if k == 0 else "+".join(v.thrusters[i].id for i in fam) + "."
            m = v.thrusters[fam[0]].map
            if fam in own:
                key = "gain_n" if m.kind == "linear" else "k_ahead_n_per_rpm2"
                out.append(FamilyGain(f"{prefix}{key}", 1e-6,
                                      "sideways-starboard / turn-starboard (the drive at work)",
                                      thrusters=fam))
            if m.kind != "linear":
                continue
            out.append(SharedMapValue(f"{prefix}reverse_factor", 0.05,
                                      "astern or sideways-starboard (a drive in reverse)",
                                      upper=REVERSE_FACTOR_MAX, key="reverse_factor",
                                      thrusters=fam))
            # an idle thrust the vessel gives as 0 (an electric thruster) stays 0
            for key, trial in (("idle_ahead_n", "idle-ahead (in gear ahead at zero throttle)"),
                               ("idle_astern_n",
                                "idle-astern (in gear astern at zero throttle)")):
                if getattr(m, key) > 0.0:
                    out.append(SharedMapValue(f"{prefix}{key}", 0.0, trial, key=key,
                                              thrusters=fam))
    D = DampingTerm
    out += [Inertia("mass_sway_kg", 1e-6, "sideways-starboard / sideways-port (sway from rest)",
                    axis=1),
            Inertia("mass_yaw_kgm2", 1e-6, "turn-starboard / turn-port (turns from rest)",
                    axis=2),
            D("surge_linear_ahead", 0.0, "accelerate-ahead and coast (two speeds ahead)"),
            D("surge_quadratic_ahead", 0.0, "ahead-faster (a second steady speed ahead)"),
            D("surge_linear_astern", 0.0, "astern (a steady speed astern)"),
            D("surge_quadratic_astern", 0.0, "astern (a steady speed astern)"),
            D("sway_linear", 0.0, "sideways-starboard / sideways-port"),
            D("sway_quadratic", 0.0, "sideways-starboard / sideways-port"),
            D("yaw_linear", 0.0, "turn-starboard / turn-port"),
            D("yaw_quadratic", 0.0, "turn-starboard / turn-port")]
    return out


def parameter(name: str, v: Vessel) -> Parameter:
    """The parameter of that name among the vessel's (for reports and tests)."""
    for p in vessel_parameters(v):
        if p.name == name:
            return p
    raise KeyError(name)


def with_values(base: Vessel, params: Sequence[Parameter], values: Sequence[float],
                name: str | None = None) -> Vessel:
    """The base vessel with the parameters set to the values."""
    d = base.model_dump(mode="python")
    if name:
        d["name"] = name
    for p, val in zip(params, values, strict=True):
        p.apply(d, float(val), base)
    return load_vessel(d)


def with_uncertainty(v: Vessel, params: Sequence[Parameter], values: Sequence[float],
                     std_errors: Sequence[float], *, gain_rel: float | None = None,
                     reverse_factor_rel: float | None = None) -> Vessel:
    """The vessel carrying the standard errors as its thrusters' uncertainty: a relative
    field as |SE / reference| (the value, or what the parameter says: a table knot's
    thrust), an absolute one as |SE|; of several parameters on one field, the widest. A
    drive's fields no parameter reaches keep what the vessel had, or, when given,
    ``gain_rel`` and ``reverse_factor_rel`` where the vessel had none (identification: a fit
    that replaces the uncertainty)."""
    d = v.model_dump(mode="python")
    unc = [dict(t.get("uncertainty") or {}) for t in d["thrusters"]]
    for u in unc:
        for key, default in (("gain_rel", gain_rel), ("reverse_factor_rel", reverse_factor_rel)):
            if default is not None:
                u.setdefault(key, default)
    written: set[tuple[int, str]] = set()  # of several parameters on one field, the widest
    for p, x, e in zip(params, values, std_errors, strict=True):
        if e is None or not math.isfinite(float(e)):
            continue
        for i, field, rel in p.uncertainty(d):
            ref = p.reference(v, float(x))
            if rel and not ref:
                continue
            val = abs(float(e) / ref) if rel else abs(float(e))
            if (i, field) in written:
                val = max(val, unc[i][field])
            unc[i][field] = val
            written.add((i, field))
    for t, u in zip(d["thrusters"], unc, strict=True):
        t["uncertainty"] = u or t.get("uncertainty")
    return load_vessel(d)


#: The thrusters' uncertainty fields (docs/vessels.md) by the names the vessel's
#: ``uncertainty_correlation`` gives their parameters (the core's ``UNCERTAIN_PARAMETERS``).
_CORRELATED = {"gain_rel": "gain", "reverse_factor_rel": "reverse_factor",
               "idle_ahead_n": "idle_ahead", "idle_astern_n": "idle_astern", "angle_deg": "angle"}


def with_correlation(v: Vessel, params: Sequence[Parameter], correlation: np.ndarray) -> Vessel:
    """The vessel carrying the fitted parameters' correlation as its
    ``uncertainty_correlation``, for the uncertainty fields :func:`with_uncertainty` wrote
    their standard errors to. A parameter that reaches several fields (one map shared by
    every drive) makes them correlated by one; a field reached by several parameters takes
    the first's."""
    d = v.model_dump(mode="python")
    names: list[str] = []
    owner: list[int] = []
    for k, p in enumerate(params):
        for i, field, _ in p.uncertainty(d):
            name = f"{d['thrusters'][i]['id']}.{_CORRELATED[field]}"
            if name not in names:
                names.append(name)
                owner.append(k)
    c = np.asarray(correlation, dtype=float)
    matrix = [[1.0 if a == b else float(c[owner[a], owner[b]]) for b in range(len(names))]
              for a in range(len(names))]
    d["uncertainty_correlation"] = {"parameters": names, "matrix": matrix} if names else None
    return load_vessel(d)


def damping_forces(v: Vessel) -> np.ndarray:
    """Damping force (N, N m) at speeds the standard trials reach: surge 0.3 and 1 m/s ahead,
    0.3 and 0.8 m/s astern, sway 0.2 and 0.4 m/s, yaw 0.05 and 0.2 rad/s. Linear and quadratic
    terms apart are ill-conditioned at such low speeds; their sum at these speeds is what a
    model needs and what the trials determine."""
    d = v.damping
    return np.array(
        [d.surge_linear_ahead * u + d.surge_quadratic_ahead * u * u for u in (0.3, 1.0)]
        + [d.surge_linear_astern * u + d.surge_quadratic_astern * u * u for u in (0.3, 0.8)]
        + [d.sway_linear * u + d.sway_quadratic * u * u for u in (0.2, 0.4)]
        + [d.yaw_linear * u + d.yaw_quadratic * u * u for u in (0.05, 0.2)])
