"""System identification from sea trials (thesis §4.1, §4.4, §6.1).

* :func:`trials_program`: the manoeuvres of thesis §4.1 and §6.1 (accelerate ahead and hold a
  speed, astern, sideways with one drive reversed, zero throttle in gear ahead and astern, turns)
  plus a programmed routine of random input steps (§6.2) for the ARX model; as a checklist a
  crew can follow and as an open-loop scenario for the simulator.
* :func:`identify`: the default is a joint nonlinear least-squares fit of the open-loop
  simulation (the Rust core's ``trial_response``) to all trial segments at once, with the
  weather estimated alongside so that trials in moderate weather still give unbiased
  parameters: one current and one wind for the session (acting through the vessel's own
  damping and windage, so their forces turn with the boat) and one constant force (waves).
  A free constant force *per segment*, as first planned, cannot work: within a segment at one
  heading it is indistinguishable from a body-fixed thrust error (notes.md, identifiability),
  and the fit used it to bend the thrust gain by 20 %. ``method="stepwise"`` is the
  thesis' procedure (gain and idle thrust from steady runs with the base damping, the reverse
  factor from eq. 4.3, the masses from eq. 4.6-4.9). Every parameter carries a standard error
  from the Jacobian; the fit an NRMSE per segment and signal.
* :func:`fit_arx`: the 2×2 MIMO ARX model (thesis eq. 4.14) from the programmed-routine steps,
  its order chosen on validation segments, written in the file format the ``arx`` estimator
  reads.

Motion alone determines forces only relative to inertia (scaling M, D and every thrust by the
same factor leaves the motion unchanged), so one absolute quantity must be known: the surge
inertia ``M11 = mass_kg + added_mass_surge_kg`` of the base vessel, from the boat's weight. The
direction of the weather, which is what windward needs, does not depend on that scale.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.config import Scenario, Vessel, load_scenario, load_vessel
from windward.errors import WindwardError
from windward.estimate import core_columns
from windward.log import Log


class IdentificationError(WindwardError):
    """Trials that cannot give a parameter (too little excitation) or cannot be read."""


# ----------------------------------------------------------------------------- trials


@dataclass(frozen=True)
class Manoeuvre:
    """One trial segment: what the crew does, for how long, and what it identifies."""

    name: str
    instruction: str
    duration_s: float
    demand: tuple[float, float, float] | None  # share of [X, Y, N] capacity; None = special
    special: str | None = None  # "neutral", "idle-ahead", "idle-astern"
    identifies: tuple[str, ...] = ()


@dataclass
class TrialsProgram:
    """The trials for a vessel: manoeuvres with their helm commands."""

    vessel: Vessel
    manoeuvres: list[Manoeuvre]
    commands: list[dict[str, dict[str, float]]]

    def start_times(self) -> list[float]:
        return list(itertools.accumulate([0.0] + [m.duration_s for m in self.manoeuvres[:-1]]))

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.manoeuvres))

    def checklist(self) -> str:
        """A checklist a crew can follow on a real boat (Markdown)."""
        lines = [f"# Sea trials for {self.vessel.name}", "",
                 "Log every signal (helm commands per drive, heading, GNSS position and "
                 "velocity) at 10 Hz or faster. Calm water is best, but moderate wind and "
                 "current are allowed: the fit estimates them. Note the clock time at the start "
                 "of each step, or give the log a `segment` column with the step number.", "",
                 "| # | start | step | what to do | helm | for | identifies |",
                 "|---|---|---|---|---|---|---|"]
        for i, (t, m, c) in enumerate(zip(self.start_times(), self.manoeuvres, self.commands,
                                          strict=True)):
            helm = "; ".join(f"{tid}: " + ", ".join(f"{k} {v:g}" for k, v in cmd.items())
                             for tid, cmd in c.items()) or "all neutral"
            lines.append(f"| {i} | {t:.0f} s | {m.name} | {m.instruction} | {helm} | "
                         f"{m.duration_s:.0f} s | {', '.join(m.identifies) or '–'} |")
        lines += ["", f"Total: {self.duration_s / 60:.1f} minutes.", "",
                  "## Without the trials: a heading sweep for `windward calibrate`", "",
                  "Hold station (joystick or DP hold) in whatever weather there is, and turn "
                  "the heading setpoint: +45 deg, back, -45 deg, back, about 40 s at each, "
                  "3 minutes in all. Log the same signals. `windward calibrate LOG --vessel "
                  f"{self.vessel.name}.toml -o calibrated.toml` fits each drive's gain, reverse "
                  "factor and idle thrusts from it (docs/identification.md). The normal "
                  "heading changes of a day at anchor-hold do as well, once they span "
                  "40 deg or more."]
        return "\n".join(lines) + "\n"

    def scenario_dict(self, *, name: str = "trials", seed: int = 0,
                      weather: dict[str, Any] | None = None) -> dict[str, Any]:
        """The trials as an open-loop scenario (a dict in the scenario schema)."""
        segs = [{"time_s": t, "commands": c} for t, c in zip(self.start_times(), self.commands,
                                                               strict=True)]
        d: dict[str, Any] = {"name": name,
                             "vessel": self.vessel.model_dump(mode="json", exclude_none=True),
                             "duration_s": self.duration_s, "seed": seed, "open_loop": segs,
                             "description": f"sea trials of {self.vessel.name} (windward trials)"}
        d.update(weather or {})
        return d

    def scenario(self, **kw: Any) -> Scenario:
        return load_scenario(self.scenario_dict(**kw))

    def segment_of(self, time_s: np.ndarray) -> np.ndarray:
        """Segment index of each time (the manoeuvre running then)."""
        starts = np.array(self.start_times())
        return (np.searchsorted(starts, np.asarray(time_s), side="right") - 1).astype(np.int64)


def _capacity(vessel: Vessel) -> np.ndarray:
    vj = vessel.to_core_json()
    return np.array([abs(_core.allocate(vj, [1e12 if i == j else 0.0 for j in range(3)])
                         ["achieved"][i]) for i in range(3)])


def _helm(vessel: Vessel, demand: np.ndarray) -> dict[str, dict[str, float]]:
    vj = vessel.to_core_json()
    a = _core.allocate(vj, demand.tolist())
    cmds = _core.helm_commands(vj, a["thrust_n"], a["alpha_rad"])
    out = {}
    for t, c in zip(vessel.thrusters, cmds, strict=True):
        d: dict[str, float] = {}
        if t.uses_throttle:
            d["gear"] = int(c["gear"])
            d["throttle_pct"] = round(100.0 * c["throttle"], 2)
        else:
            d["shaft_rpm"] = round(c["shaft_rpm"], 1)
        if t.mount.kind == "steerable":
            d["steering_deg"] = round(math.degrees(c["angle_rad"]), 2) + 0.0  # no "-0"
        elif t.mount.kind == "azimuth":
            d["azimuth_deg"] = round(math.degrees(c["angle_rad"]), 2) + 0.0
        out[t.id] = d
    return out


def trials_program(vessel: str | Path | Vessel, seed: int = 1) -> TrialsProgram:
    """The standard trial set for a vessel (11 minutes for a 30 ft boat; steps last
    sqrt(L / 9.1 m) times longer on a larger vessel, at most 3 times)."""
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    linear = any(t.map.kind == "linear" for t in v.thrusters)
    M = Manoeuvre
    plan = [
        M("accelerate-ahead", "from rest, both drives ahead, hold the helm until the speed is "
          "steady", 45, (0.12, 0, 0), identifies=("thrust_gain", "mass", "surge damping ahead")),
        M("ahead-faster", "more throttle ahead, hold to a steady speed", 30, (0.3, 0, 0),
          identifies=("surge_quadratic_ahead",)),
        M("coast-1", "all drives in neutral, let her slow down", 30, None, "neutral",
          identifies=("surge damping",)),
    ]
    if linear:
        plan.append(M("idle-ahead", "all drives in gear ahead at zero throttle", 40, None,
                      "idle-ahead", identifies=("idle_ahead_n",)))
        plan.append(M("coast-2", "neutral", 25, None, "neutral"))
    plan += [M("astern", "both drives astern, hold to a steady speed", 40, (-0.15, 0, 0),
               identifies=("reverse_factor", "surge damping astern")),
             M("astern-faster", "more throttle astern, hold to a steady speed", 30,
               (-0.35, 0, 0), identifies=("surge_quadratic_astern",))]
    if linear:
        plan.append(M("idle-astern", "all drives in gear astern at zero throttle", 40, None,
                      "idle-astern", identifies=("idle_astern_n",)))
    plan += [
        M("coast-3", "neutral", 25, None, "neutral"),
        M("sideways-starboard", "sideways to starboard: one drive ahead, the other reversed, "
          "drives toed so the bow holds", 60, (0, 0.4, 0),
          identifies=("reverse_factor", "sway damping", "sway mass")),
        M("coast-4", "neutral", 20, None, "neutral"),
        M("sideways-port", "sideways to port, mirrored, with more thrust", 60, (0, -0.8, 0),
          identifies=("sway_quadratic",)),
        M("coast-5", "neutral", 20, None, "neutral"),
        M("turn-starboard", "turn on the spot to starboard (one drive ahead, one astern)", 30,
          (0, 0, 0.25), identifies=("yaw damping", "yaw inertia")),
        M("turn-port", "turn on the spot to port, with more thrust", 30, (0, 0, -0.6),
          identifies=("yaw_quadratic",)),
        M("coast-6", "neutral", 20, None, "neutral"),
    ]
    rng = np.random.default_rng(seed)
    for i in range(16):
        d = rng.uniform(-0.25, 0.25, size=3)
        d[0] = rng.uniform(-0.15, 0.3)
        plan.append(M(f"routine-{i + 1:02d}", "programmed step: set the helm as listed", 8,
                      tuple(float(x) for x in d), identifies=("ARX steps",)))
    # a larger vessel responds more slowly: stretch every step by sqrt(L / 9.1 m), 1x to 3x
    stretch = min(max(math.sqrt(v.length_m / 9.1), 1.0), 3.0)
    plan = [Manoeuvre(m.name, m.instruction, round(m.duration_s * stretch), m.demand, m.special,
                      m.identifies) for m in plan]
    cap = _capacity(v)
    commands = []
    for m in plan:
        if m.demand is not None:
            commands.append(_helm(v, np.array(m.demand) * cap))
        elif m.special == "neutral":
            commands.append({})
        else:
            gear = 1 if m.special == "idle-ahead" else -1
            commands.append({t.id: {"gear": gear, "throttle_pct": 0.0}
                             for t in v.thrusters if t.map.kind == "linear"})
    return TrialsProgram(v, plan, commands)


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class _Param:
    name: str
    lower: float
    manoeuvre: str  # what excites it, for the message when it is not identifiable


def _vessel_params(v: Vessel) -> list[_Param]:
    P = _Param
    out = [P("thrust_gain", 1e-6, "accelerate-ahead (a run ahead from rest)")]
    kinds = {t.map.kind for t in v.thrusters}
    if "table" in kinds:
        raise IdentificationError(
            f"vessel {v.name!r}: thrust tables are not identified yet; expected linear or "
            "quadratic maps (identify those, then tabulate)")
    if "linear" in kinds:
        out += [P("reverse_factor", 0.05, "astern or sideways-starboard (a drive in reverse)"),
                P("idle_ahead_n", 0.0, "idle-ahead (in gear ahead at zero throttle)"),
                P("idle_astern_n", 0.0, "idle-astern (in gear astern at zero throttle)")]
    else:
        out += [P("astern_gain", 1e-6, "astern (propellers reversed)")]
    out += [P("mass_sway_kg", 1e-6, "sideways-starboard / sideways-port (sway from rest)"),
            P("mass_yaw_kgm2", 1e-6, "turn-starboard / turn-port (turns from rest)"),
            P("surge_linear_ahead", 0.0, "accelerate-ahead and coast (two speeds ahead)"),
            P("surge_quadratic_ahead", 0.0, "ahead-faster (a second steady speed ahead)"),
            P("surge_linear_astern", 0.0, "astern (a steady speed astern)"),
            P("surge_quadratic_astern", 0.0, "astern (a steady speed astern)"),
            P("sway_linear", 0.0, "sideways-starboard / sideways-port"),
            P("sway_quadratic", 0.0, "sideways-starboard / sideways-port"),
            P("yaw_linear", 0.0, "turn-starboard / turn-port"),
            P("yaw_quadratic", 0.0, "turn-starboard / turn-port")]
    return out


def _get(v: Vessel, name: str) -> float:
    d = v.damping
    m = np.array(v.mass.mass_matrix())
    t0 = v.thrusters[0].map
    if name == "thrust_gain":
        return t0.gain_n if t0.kind == "linear" else t0.k_ahead_n_per_rpm2
    if name == "astern_gain":
        return t0.k_astern_n_per_rpm2
    if name in ("reverse_factor", "idle_ahead_n", "idle_astern_n"):
        return getattr(next(t.map for t in v.thrusters if t.map.kind == "linear"), name)
    if name == "mass_sway_kg":
        return float(m[1, 1])
    if name == "mass_yaw_kgm2":
        return float(m[2, 2])
    return float(getattr(d, name))


def _with(base: Vessel, values: dict[str, float], name: str | None = None) -> Vessel:
    """The base vessel with the given parameters replaced (thrusters share one thrust map)."""
    d = base.model_dump(mode="python")
    if name:
        d["name"] = name
    g0 = _get(base, "thrust_gain")
    for t in d["thrusters"]:
        mp = t["map"]
        if "thrust_gain" in values:
            if mp["kind"] == "linear":
                mp["gain_n"] = mp["gain_n"] / g0 * values["thrust_gain"]
            else:
                mp["k_ahead_n_per_rpm2"] = mp["k_ahead_n_per_rpm2"] / g0 * values["thrust_gain"]
        if "astern_gain" in values and mp["kind"] == "quadratic":
            a0 = _get(base, "astern_gain")
            mp["k_astern_n_per_rpm2"] = mp["k_astern_n_per_rpm2"] / a0 * values["astern_gain"]
        for k in ("reverse_factor", "idle_ahead_n", "idle_astern_n"):
            if k in values and mp["kind"] == "linear":
                mp[k] = values[k]
    mass = d["mass"]
    if "mass_sway_kg" in values or "mass_yaw_kgm2" in values:
        if mass.get("matrix") is not None:
            mat = [list(r) for r in mass["matrix"]]
            mat[1][1] = values.get("mass_sway_kg", mat[1][1])
            mat[2][2] = values.get("mass_yaw_kgm2", mat[2][2])
            mass["matrix"] = mat
        else:
            m = mass["mass_kg"]
            if "mass_sway_kg" in values:
                mass["added_mass_sway_kg"] = max(values["mass_sway_kg"] - m, 0.0)
            if "mass_yaw_kgm2" in values:
                mass["added_mass_yaw_kgm2"] = max(values["mass_yaw_kgm2"]
                                                  - mass["inertia_z_kgm2"], 0.0)
    for k in d["damping"]:
        if k in values:
            d["damping"][k] = values[k]
    return load_vessel(d)


def _with_uncertainty(v: Vessel, vals: dict[str, float], se: dict[str, float]) -> Vessel:
    """The identified vessel carrying its standard errors as its thrusters' uncertainty
    (the angle offset, which trials do not identify, keeps the default rule)."""
    d = v.model_dump(mode="python")

    def rel(name: str, default: float) -> float:
        e, x = se.get(name), vals.get(name)
        if e is None or x is None or not (math.isfinite(e) and x):
            return default
        return abs(float(e) / float(x))

    for t in d["thrusters"]:
        unc = {"gain_rel": rel("thrust_gain", 0.10),
               "reverse_factor_rel": rel("reverse_factor" if t["map"]["kind"] == "linear"
                                         else "astern_gain", 0.20)}
        for k in ("idle_ahead_n", "idle_astern_n"):
            e = se.get(k)
            if t["map"]["kind"] == "linear" and e is not None and math.isfinite(e):
                unc[k] = abs(float(e))
        t["uncertainty"] = unc
    return load_vessel(d)


# ----------------------------------------------------------------------------- identify


@dataclass
class SegmentFit:
    index: int
    name: str
    nrmse: dict[str, float]


@dataclass
class IdentificationResult:
    """The identified vessel, each parameter with its standard error, and the fit."""

    vessel: Vessel
    method: str
    parameters: pd.DataFrame  # name, value, std_error, base
    segments: list[SegmentFit]
    current_ne_mps: tuple[float, float]
    wind_ne_mps: tuple[float, float] = (0.0, 0.0)
    force_ne_n: tuple[float, float] = (0.0, 0.0)
    measured: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    simulated: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    segment: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=np.int64))
    time_s: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    #: parameters the vessel cannot excite (no sway force: sway held at the base)
    held: list[str] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"identified {self.vessel.name} ({self.method} fit)", "",
                 f"{'parameter':<24}{'value':>14}{'std error':>12}{'base':>14}"]
        for _, r in self.parameters.iterrows():
            lines.append(f"{r['name']:<24}{r['value']:>14.5g}{r['std_error']:>12.3g}"
                         f"{r['base']:>14.5g}")
        if self.held:
            lines += ["", "held at the base (this vessel cannot excite them): "
                      + ", ".join(self.held)]
        cn, ce = self.current_ne_mps
        wn, we = self.wind_ne_mps
        lines += ["", f"weather during the trials: current {math.hypot(cn, ce):.2f} m/s to "
                      f"{math.degrees(math.atan2(ce, cn)) % 360:.0f} deg; wind "
                      f"{math.hypot(wn, we):.1f} m/s from "
                      f"{(math.degrees(math.atan2(we, wn)) + 180) % 360:.0f} deg; other force "
                      f"N {self.force_ne_n[0]:.0f} N, E {self.force_ne_n[1]:.0f} N", "",
                  f"{'segment':<22}{'NRMSE u':>9}{'v':>7}{'r':>7}"]
        for s in self.segments:
            lines.append(f"{s.name:<22}{s.nrmse['u']:>9.3f}{s.nrmse['v']:>7.3f}"
                         f"{s.nrmse['r']:>7.3f}")
        return "\n".join(lines) + "\n"

    def write_vessel(self, path: str | Path) -> Path:
        """The identified vessel as a TOML file in the presets' format."""
        import tomli_w

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.vessel.model_dump(mode="json", exclude_none=True)
        data["sources"] = dict(data.get("sources", {})) | {
            "identification": f"windward identify ({self.method}); standard errors in the report"}
        path.write_text(tomli_w.dumps(data))
        return path

    def report(self, folder: str | Path) -> Path:
        """summary.txt, parameters.csv, segments.csv and pictures of measured against
        simulated motion for every segment."""
        from windward.plot import plot_identification

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "summary.txt").write_text(self.summary())
        self.parameters.to_csv(folder / "parameters.csv", index=False)
        pd.DataFrame([{"segment": s.name, **{f"nrmse_{k}": v for k, v in s.nrmse.items()}}
                      for s in self.segments]).to_csv(folder / "segments.csv", index=False)
        plot_identification(self, folder)
        return folder


_SIGMA = np.array([0.05, 0.05, math.radians(0.5)])  # residual scales of u, v, r


def _segments_of(log: Log, names: list[str] | None) -> tuple[np.ndarray, list[str]]:
    f = log.frame
    if "segment" in f.columns:
        seg = f["segment"].to_numpy()
        if not np.all(np.isfinite(seg)):
            raise IdentificationError("log: column segment has NaN; expected a step number "
                                      "on every row (or -1 for none)")
        seg = seg.astype(np.int64)
    else:
        raise IdentificationError("log: no segment column; expected the trial step number per "
                                  "row (windward trials writes it into simulated trials)")
    n = int(seg.max()) + 1 if len(seg) else 0
    labels = names if names is not None and len(names) >= n else [f"segment-{i}" for i in
                                                                  range(n)]
    return seg, labels[:n]


def _prepare(logs: list[Log], vessel: Vessel) -> tuple[dict[str, Any], np.ndarray, list[str]]:
    """Concatenates the logs' core columns and segment ids (segments numbered across logs)."""
    cols_all: list[dict[str, Any]] = []
    segs, labels = [], []
    offset = 0
    t_offset = 0.0
    for log in logs:
        names = log.metadata.get("segments")
        seg, lab = _segments_of(log, names)
        cols = core_columns(log, vessel)
        bad = [k for k in ("u_mps", "v_mps", "heading_rad") if np.isnan(cols[k]).all()]
        if bad:
            raise IdentificationError(f"log: columns {bad} have no values")
        cols = dict(cols)
        cols["time_s"] = cols["time_s"] - cols["time_s"][0] + t_offset
        t_offset = cols["time_s"][-1] + 1000.0  # logs never touch
        cols_all.append(cols)
        segs.append(np.where(seg >= 0, seg + offset, -1))
        labels += lab
        offset += len(lab)
    out: dict[str, Any] = {}
    for k in cols_all[0]:
        if isinstance(cols_all[0][k], list):
            out[k] = [np.concatenate([c[k][i] for c in cols_all])
                      for i in range(len(cols_all[0][k]))]
        else:
            out[k] = np.concatenate([c[k] for c in cols_all])
    return out, np.concatenate(segs).astype(np.int64), labels


def identify(trials: Log | list[Log] | str | Path | list[str | Path],
             base: str | Path | Vessel, method: str = "joint",
             name: str | None = None, verbose: bool = False) -> IdentificationResult:
    """Identifies a vessel from trial logs (with a ``segment`` column), starting from ``base``.

    ``method`` is ``"joint"`` (default; tolerates weather) or ``"stepwise"`` (thesis §4.1).
    Raises :class:`IdentificationError` when a parameter is not excited by the trials, naming
    the parameter and the manoeuvre that is missing.
    """
    from scipy.optimize import least_squares

    b = base if isinstance(base, Vessel) else load_vessel(base)
    if not isinstance(trials, list):
        trials = [trials]
    logs = [t if isinstance(t, Log) else Log.read(t) for t in trials]
    cols, seg, labels = _prepare(logs, b)
    n_seg = len(labels)
    meas = np.column_stack([cols["u_mps"], cols["v_mps"], cols["r_radps"]])
    if np.isnan(meas[:, 2]).all():
        meas[:, 2] = np.nan  # no yaw rate logged: fit u, v only
    params = _vessel_params(b)
    cap = _capacity(b)
    held: list[str] = []
    if cap[1] < 1e-3 * max(cap[0], 1.0):
        # no sway force at all (the Otter's fixed twin propellers): sway cannot be excited
        held = ["mass_sway_kg", "sway_linear", "sway_quadratic"]
        params = [p for p in params if p.name not in held]
    base_vals = np.array([_get(b, p.name) for p in params])
    # scales: the base value (or a floor for zero-valued quadratic terms)
    lin = dict(zip([p.name for p in params], base_vals, strict=True))
    floor = {q: 0.5 * lin.get(q.replace("quadratic", "linear"), 1.0) or 1.0
             for q in ("surge_quadratic_ahead", "surge_quadratic_astern", "sway_quadratic",
                       "yaw_quadratic")}
    scale = np.array([abs(v) if abs(v) > 0 else floor.get(p.name, 1.0) for p, v in
                      zip(params, base_vals, strict=True)])
    f_scale = np.array([0.02 * cap[0], 0.02 * cap[0], 0.02 * cap[2]])
    n_p = len(params)
    vj_cache: dict[bytes, str] = {}

    def unpack(x: np.ndarray):
        """x = [vessel parameters / scale, current N E / 0.1 m/s, wind N E / 1 m/s,
        constant force N E and moment / f_scale]."""
        vals = {p.name: float(x[i] * scale[i]) for i, p in enumerate(params)}
        cur = x[n_p:n_p + 2] * 0.1
        wind = x[n_p + 2:n_p + 4] * 1.0
        force = (x[n_p + 4:n_p + 7] * f_scale).tolist()
        return vals, cur, wind, force

    # each segment starts from the measured velocity: take it from a centred 0.5 s mean, so
    # that one noisy sample does not bias a whole segment
    cols_sim = dict(cols)
    for k in ("u_mps", "v_mps", "r_radps"):
        cols_sim[k] = pd.Series(cols[k]).rolling(5, center=True, min_periods=1).mean() \
            .to_numpy()

    def simulate(x: np.ndarray) -> np.ndarray:
        vals, cur, wind, force = unpack(x)
        key = x[:n_p].tobytes()
        if key not in vj_cache:
            vj_cache.clear()
            vj_cache[key] = _with(b, vals).to_core_json()
        r = _core.trial_response(vj_cache[key], cols_sim, seg, [float(cur[0]), float(cur[1])],
                                 [float(wind[0]), float(wind[1])], [force] * n_seg)
        return np.column_stack([r["u_mps"], r["v_mps"], r["r_radps"]])

    def residuals(x: np.ndarray) -> np.ndarray:
        sim = simulate(x)
        res = (meas - sim) / _SIGMA
        return np.nan_to_num(res, nan=0.0).ravel()

    x0 = np.concatenate([base_vals / scale, np.zeros(7)])
    lower = np.concatenate([np.array([p.lower for p in params]) / scale, np.full(7, -np.inf)])
    upper = np.full_like(lower, np.inf)
    x0 = np.maximum(x0, lower + 1e-9)
    if method == "stepwise":
        x0[:n_p] = _stepwise_start(b, params, logs, cols, seg, labels) / scale
        x = _stepwise_refine(x0, params, labels, seg, meas, simulate)
        res = _result(b, "stepwise", params, x, _Fit(x, residuals), scale, unpack, simulate,
                      meas, seg, labels, cols, name, check=False)
        res.held = held
        return res
    if method != "joint":
        raise IdentificationError(f"method: got {method!r}; expected joint or stepwise")
    _check_excitation(params, x0, residuals)
    fit = least_squares(residuals, x0, bounds=(lower, upper), x_scale=1.0, max_nfev=100,
                        xtol=1e-10, ftol=1e-10)
    if verbose:
        print(f"least_squares: status {fit.status}, nfev {fit.nfev}, cost {fit.cost:.1f}, "
              f"{fit.message}")
    res = _result(b, "joint", params, fit.x, fit, scale, unpack, simulate, meas, seg, labels,
                  cols, name)
    res.held = held
    return res


def _check_excitation(params: list[_Param], x0: np.ndarray, residuals) -> None:
    """A parameter whose change moves no residual cannot be identified: say which trial."""
    r0 = residuals(x0)
    for i, p in enumerate(params):
        x = x0.copy()
        # a 30 % change, or 0.3 scale units for a parameter at (nearly) zero
        x[i] = 0.3 if abs(x[i]) < 1e-6 else 1.3 * x[i]
        moved = np.abs(residuals(x) - r0)
        if np.sqrt(np.sum(moved**2)) < 1e-3 * max(1.0, math.sqrt(len(r0))):
            raise IdentificationError(
                f"parameter {p.name}: the trials do not excite it (a 30 % change moves no "
                f"measurement); expected the manoeuvre {p.manoeuvre}")


def _result(b: Vessel, method: str, params: list[_Param], x: np.ndarray, fit, scale,
            unpack, simulate, meas, seg, labels, cols, name,
            check: bool = True) -> IdentificationResult:
    vals, cur, wind, force = unpack(x)
    n_p = len(params)
    se = np.full(n_p, np.nan)
    if fit is not None:
        jac = fit.jac.toarray() if hasattr(fit.jac, "toarray") else np.asarray(fit.jac)
        dof = max(len(fit.fun) - len(x), 1)
        # residuals of an open-loop simulation are correlated in time: inflate the variance
        # by the integrated autocorrelation time 1 + 2 sum rho_k (lags within segments, up to
        # 30 s, summed while positive)
        res = fit.fun.reshape(-1, 3)
        var = float(np.sum(res * res))
        tau_int = 1.0
        for lag in range(1, 301):
            same = seg[lag:] == seg[:-lag]
            rho = float(np.sum(res[lag:][same] * res[:-lag][same])) / max(var, 1e-300)
            if rho <= 0.0:
                break
            tau_int += 2.0 * rho
        s2 = 2.0 * fit.cost / dof * tau_int
        try:
            cov = np.linalg.pinv(jac.T @ jac) * s2
            se = np.sqrt(np.clip(np.diag(cov)[:n_p], 0, None)) * scale
        except np.linalg.LinAlgError:
            pass
        for i, p in enumerate(params):
            v = vals[p.name]
            if not check:
                break
            # too uncertain: a standard error above half the value (or, for a value near
            # zero, above a tenth of the parameter's scale)
            if not np.isfinite(se[i]) or se[i] > 0.5 * max(abs(v), 0.2 * scale[i]):
                raise IdentificationError(
                    f"parameter {p.name}: too little excitation (value {v:.4g} +- {se[i]:.2g}); "
                    f"expected the manoeuvre {p.manoeuvre}")
    vessel = _with_uncertainty(_with(b, vals, name=name or f"{b.name}-identified"),
                               vals, dict(zip([p.name for p in params], se, strict=True)))
    sim = simulate(x)
    segs = []
    stds = np.nanstd(meas, axis=0)
    for s, lab in enumerate(labels):
        k = seg == s
        nr = {}
        for j, sig in enumerate(("u", "v", "r")):
            d = meas[k, j] - sim[k, j]
            ok = np.isfinite(d)
            nr[sig] = float(np.sqrt(np.mean(d[ok] ** 2)) / max(stds[j], 1e-9)) if ok.any() \
                else math.nan
        segs.append(SegmentFit(s, lab, nr))
    table = pd.DataFrame({"name": [p.name for p in params],
                          "value": [vals[p.name] for p in params],
                          "std_error": se,
                          "base": [_get(b, p.name) for p in params]})
    return IdentificationResult(vessel, method, table, segs, (float(cur[0]), float(cur[1])),
                                (float(wind[0]), float(wind[1])), (force[0], force[1]),
                                measured={"u": meas[:, 0], "v": meas[:, 1], "r": meas[:, 2]},
                                simulated={"u": sim[:, 0], "v": sim[:, 1], "r": sim[:, 2]},
                                segment=seg, time_s=cols["time_s"])


class _Fit:
    """What _result needs of a fit (x, residuals, Jacobian, cost), for a solution found
    otherwise: the Jacobian by forward differences."""

    def __init__(self, x: np.ndarray, residuals) -> None:
        self.x = x
        self.fun = residuals(x)
        self.cost = 0.5 * float(self.fun @ self.fun)
        cols = []
        for i in range(len(x)):
            h = 1e-6 * max(abs(x[i]), 1.0)
            xp = x.copy()
            xp[i] += h
            cols.append((residuals(xp) - self.fun) / h)
        self.jac = np.column_stack(cols)


def _stepwise_refine(x: np.ndarray, params: list[_Param], labels: list[str], seg: np.ndarray,
                     meas: np.ndarray, simulate) -> np.ndarray:
    """Thesis §4.1.2, one parameter group at a time, each a one-dimensional least squares:
    the sway and yaw inertia from the sideways and turn runs with detrended velocities
    (eq. 4.4-4.9: J(m) = sum (dnu - dnu_hat)^2, dnu = nu - mean nu per segment), then the
    damping ahead, astern, in sway and in yaw, each pair (linear, quadratic) scaled together on
    the runs and coasts of its axis (the thesis tunes these by comparing runs, §4.1.2)."""
    from scipy.optimize import minimize_scalar

    names = [p.name for p in params]

    def group(segment_prefixes: tuple[str, ...], signal: int, which: list[str],
              detrend: bool) -> None:
        rows = np.isin(seg, [i for i, lab in enumerate(labels) if lab.startswith(
            segment_prefixes)])
        if not rows.any():
            return
        idx = [names.index(w) for w in which if w in names]

        def cost(c: float) -> float:
            xx = x.copy()
            xx[idx] = x[idx] * c
            sim = simulate(xx)[:, signal]
            m = meas[:, signal]
            s = 0.0
            for k in np.unique(seg[rows]):
                sel = (seg == k) & np.isfinite(m) & np.isfinite(sim)
                dm, ds = m[sel], sim[sel]
                if detrend:
                    dm, ds = dm - dm.mean(), ds - ds.mean()
                s += float(np.sum((dm - ds) ** 2))
            return s

        c = minimize_scalar(cost, bounds=(0.3, 3.0), method="bounded",
                            options={"xatol": 1e-4}).x
        x[idx] = x[idx] * c

    for _ in range(2):
        group(("sideways",), 1, ["mass_sway_kg"], detrend=True)
        group(("turn",), 2, ["mass_yaw_kgm2"], detrend=True)
        group(("accelerate-ahead", "ahead", "coast-1"), 0,
              ["surge_linear_ahead", "surge_quadratic_ahead"], detrend=False)
        group(("astern",), 0, ["surge_linear_astern", "surge_quadratic_astern"], detrend=False)
        group(("sideways", "coast-4", "coast-5"), 1, ["sway_linear", "sway_quadratic"],
              detrend=False)
        group(("turn", "coast-6"), 2, ["yaw_linear", "yaw_quadratic"], detrend=False)
    return x


def _stepwise_start(b: Vessel, params: list[_Param], logs, cols, seg, labels) -> np.ndarray:
    """Thesis §4.1.1: gain and idle thrust from steady runs with the base damping d0
    (eq. 4.2), the reverse factor from the sideways run (eq. 4.3)."""
    from scipy.optimize import brentq

    vals = {p.name: _get(b, p.name) for p in params}
    tau = _core.actuator_tau(b.to_core_json(), cols)
    x_n = tau["x_n"]
    u = cols["u_mps"]
    d = b.damping

    def steady(name: str) -> np.ndarray:
        if name not in labels:
            return np.zeros(len(u), dtype=bool)
        k = np.flatnonzero(seg == labels.index(name))
        return np.isin(np.arange(len(u)), k[len(k) // 2:])  # the second half: steady

    def drag(uu: float) -> float:
        if uu >= 0:
            return d.surge_linear_ahead * uu + d.surge_quadratic_ahead * uu * uu
        return d.surge_linear_astern * uu - d.surge_quadratic_astern * uu * uu

    lin = [t.map for t in b.thrusters if t.map.kind == "linear"]
    n = len(b.thrusters)
    if lin:
        for nm, key in (("idle-ahead", "idle_ahead_n"), ("idle-astern", "idle_astern_n")):
            k = steady(nm)
            if k.any():
                vals[key] = abs(drag(float(np.nanmean(u[k])))) / n
        k = steady("accelerate-ahead")
        if k.any():
            # tau at base gain; the gain part scales, the idle part is the identified one
            t_model = float(np.nanmean(x_n[k]))
            idle_part = n * lin[0].idle_ahead_n
            g = (drag(float(np.nanmean(u[k]))) - n * vals["idle_ahead_n"]) / max(
                t_model - idle_part, 1e-9) * lin[0].gain_n
            vals["thrust_gain"] = max(g, 1e-3)
        k = steady("sideways-starboard")
        if k.any():
            def angle_err(r: float) -> float:  # eq. 4.3: the sideways push points abeam
                v = _with(b, {"reverse_factor": r})
                tt = _core.actuator_tau(v.to_core_json(), cols)
                return math.atan2(np.nanmean(tt["y_n"][k]), np.nanmean(tt["x_n"][k])) - \
                    math.pi / 2
            try:
                vals["reverse_factor"] = brentq(angle_err, 0.2, 1.2, xtol=1e-4)
            except ValueError:
                pass
    return np.array([vals[p.name] for p in params])


# ----------------------------------------------------------------------------- ARX


@dataclass
class ArxFit:
    """A 2x2 MIMO ARX model, its order and its validation scores."""

    na: int
    nb: int
    nk: int
    dt_s: float
    a: list[np.ndarray]
    b: list[np.ndarray]
    validation: dict[str, float]
    orders: pd.DataFrame

    def to_core(self) -> dict[str, Any]:
        return {"dt_s": self.dt_s, "nk": self.nk, "a": [m.tolist() for m in self.a],
                "b": [m.tolist() for m in self.b]}

    def write(self, path: str | Path, vessel: str = "") -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)

        def fmt(m: np.ndarray) -> str:
            return "[" + ", ".join("[" + ", ".join(f"{x:.10e}" for x in r) + "]" for r in m) + "]"

        v = self.validation
        text = (f"# 2x2 MIMO ARX model (thesis eq. 4.14) fitted by windward identify\n"
                f"# inputs tau_x, tau_y [N] from the thruster model, outputs u, v [m/s]\n"
                f"# validation NRMSE one step ahead u {v['one_step_u']:.3f} v "
                f"{v['one_step_v']:.3f}, simulation u {v['sim_u']:.3f} v {v['sim_v']:.3f}\n"
                f'vessel = "{vessel}"\ndt_s = {self.dt_s}\nna = {self.na}\nnb = {self.nb}\n'
                f"nk = {self.nk}\n"
                "a = [" + ", ".join(fmt(m) for m in self.a) + "]\n"
                "b = [" + ", ".join(fmt(m) for m in self.b) + "]\n")
        path.write_text(text)
        return path


def _arx_regress(y: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int):
    k0 = max(na, nk + nb - 1)
    phi = np.hstack([-y[k0 - i:len(y) - i] for i in range(1, na + 1)]
                    + [u[k0 - nk - j:len(u) - nk - j] for j in range(nb)])
    target = y[k0:]
    ok = np.isfinite(phi).all(axis=1) & np.isfinite(target).all(axis=1)
    theta, *_ = np.linalg.lstsq(phi[ok], target[ok], rcond=None)
    a = [theta[2 * i:2 * i + 2].T for i in range(na)]
    bb = [theta[2 * na + 2 * j:2 * na + 2 * j + 2].T for j in range(nb)]
    return a, bb


def _arx_predict(a, b, nk, y: np.ndarray, u: np.ndarray, simulate: bool) -> np.ndarray:
    na, nb = len(a), len(b)
    k0 = max(na, nk + nb - 1)
    out = np.full_like(y, np.nan)
    hist = y.copy()
    for k in range(k0, len(u)):
        yk = np.zeros(2)
        for i in range(na):
            yk -= a[i] @ hist[k - 1 - i]
        for j in range(nb):
            yk += b[j] @ u[k - nk - j]
        out[k] = yk
        if simulate:
            hist[k] = yk
    return out


def fit_arx(trials: Log | list[Log], vessel: str | Path | Vessel, prefix: str = "routine",
            orders: tuple[int, ...] = (1, 2, 3)) -> ArxFit:
    """Fits the 2x2 ARX model on the trial segments whose names start with ``prefix`` (the
    programmed routine); the last third of them is kept for validation, which chooses the
    order by the simulation NRMSE."""
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    logs = trials if isinstance(trials, list) else [trials]
    cols, seg, labels = _prepare(logs, v)
    tau = _core.actuator_tau(v.to_core_json(), cols)
    u_in = np.column_stack([tau["x_n"], tau["y_n"]])
    y = np.column_stack([cols["u_mps"], cols["v_mps"]])
    chosen = [i for i, lab in enumerate(labels) if lab.startswith(prefix)]
    if len(chosen) < 3:
        raise IdentificationError(
            f"ARX: {len(chosen)} programmed-routine segments; expected at least 3 (the "
            f"manoeuvres {prefix}-* of windward trials)")
    n_val = max(1, len(chosen) // 3)
    k_fit = np.isin(seg, chosen[:-n_val])
    k_val = np.isin(seg, chosen[-n_val:])
    first, last = np.flatnonzero(k_fit)[[0, -1]]
    vfirst, vlast = np.flatnonzero(k_val)[[0, -1]]
    dt = float(np.nanmedian(np.diff(cols["time_s"][first:last + 1])))
    rows = []
    best = None
    for na, nb in itertools.product(orders, orders):
        a, b = _arx_regress(y[first:last + 1], u_in[first:last + 1], na, nb, 1)
        yv, uv = y[vfirst:vlast + 1], u_in[vfirst:vlast + 1]
        sd = np.nanstd(yv, axis=0)
        one = _arx_predict(a, b, 1, yv, uv, simulate=False)
        sim = _arx_predict(a, b, 1, yv, uv, simulate=True)
        s1 = np.sqrt(np.nanmean((one - yv) ** 2, axis=0)) / sd
        ss = np.sqrt(np.nanmean((sim - yv) ** 2, axis=0)) / sd
        rows.append({"na": na, "nb": nb, "one_step_u": s1[0], "one_step_v": s1[1],
                     "sim_u": ss[0], "sim_v": ss[1]})
        score = float(ss.mean())
        if best is None or score < best[0]:
            best = (score, na, nb, a, b, rows[-1])
    _, na, nb, a, b, val = best
    return ArxFit(na, nb, 1, dt, a, b, {k: float(val[k]) for k in
                                         ("one_step_u", "one_step_v", "sim_u", "sim_v")},
                  pd.DataFrame(rows))


def simulate_trials(program: TrialsProgram, *, seed: int = 0,
                    weather: dict[str, Any] | None = None, truth: Vessel | None = None) -> Log:
    """Runs the trials in the simulator (on ``truth``, default the program's vessel) and
    returns the log with its ``segment`` column and the segment names in its metadata."""
    from windward.sim import simulate

    d = program.scenario_dict(seed=seed, weather=weather)
    if truth is not None:
        d["vessel"] = truth.model_dump(mode="json", exclude_none=True)
    log = simulate(load_scenario(d))
    log.frame["segment"] = program.segment_of(log.frame["time_s"].to_numpy())
    log.metadata["segments"] = [m.name for m in program.manoeuvres]
    return log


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


def perturbed(vessel: Vessel, rng: np.random.Generator, spread: float = 0.2) -> Vessel:
    """A random perturbation of a vessel (every identified parameter by up to ±spread;
    the surge inertia, the known scale, stays)."""
    vals = {}
    for p in _vessel_params(vessel):
        v = _get(vessel, p.name)
        f = 1.0 + rng.uniform(-spread, spread)
        vals[p.name] = v * f
    if "reverse_factor" in vals:
        vals["reverse_factor"] = min(vals["reverse_factor"], 1.2)
    return _with(vessel, vals, name=f"{vessel.name}-perturbed")


__all__ = ["ArxFit", "IdentificationError", "damping_forces", "IdentificationResult", "Manoeuvre",
           "TrialsProgram", "fit_arx", "identify", "perturbed", "simulate_trials",
           "trials_program"]
