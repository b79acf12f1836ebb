"""The sea trials (thesis §4.1, §6.1): the manoeuvres, as a checklist a crew can follow and
as an open-loop scenario for the simulator, and their simulation."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.config import Scenario, Vessel, load_scenario, load_vessel
from windward.estimate import at_origin, core_columns
from windward.identify.parameters import IdentificationError
from windward.log import Log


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
                  f"{self.vessel.name}.toml -o calibrated.toml` fits each drive's thrust map "
                  "(its gain, reverse factor and idle thrusts, or its levels ahead and "
                  "astern) and angle offset from it (docs/identification.md). The normal "
                  "heading changes of a day at anchor-hold do as well, once they span "
                  "40 deg or more within a log (or across the logs of one outing in the "
                  "same weather, with `--one-weather`)."]
        x_m, y_m = self.vessel.gnss_antenna_m
        lines += ["", "## At the dock: where the GNSS antenna is", "",
                  "The receiver's fix and velocity are the antenna's; through a turn an "
                  "antenna away from the body origin swings about it, which every fit and "
                  "estimate would take for motion. Measure the antenna's place from the "
                  f"origin ({self.vessel.name}'s, docs/conventions.md), metres forward and to "
                  "starboard, and write it as `gnss_antenna_m` in the vessel file "
                  f"(docs/vessels.md; now [{x_m:g}, {y_m:g}])."]
        movable = [t.id for t in self.vessel.thrusters if t.mount.kind != "fixed"]
        if movable:
            lines += ["", "## At the dock: the zero of each steering or azimuth sensor", "",
                      "A sweep cannot tell an angle sensor's zero error shared by the "
                      "drives from the weather's direction (`windward identify` does not fit "
                      "it either), and it goes into the direction one for one. With each "
                      "drive ("
                      + ", ".join(movable) + ") set straight ahead by eye or by its "
                      "mechanical stop's centre, read its logged angle, and write the "
                      "negative of the reading as the drive's `angle_offset_deg` in the "
                      "vessel file (docs/vessels.md)."]
        idling = [t.id for t in self.vessel.thrusters if t.map.kind == "linear"]
        if idling:
            lines += ["", "## At the dock: each drive's idle thrust (for light weather)", "",
                      "In light weather the drives work at idle, and their idle thrusts "
                      "decide the direction; a heading sweep pins them only to about 0.8 of "
                      "their default uncertainty. Made fast to the dock through a load cell, "
                      "put each drive (" + ", ".join(idling) + ") in gear at idle, ahead and "
                      "then astern, for a minute each: the mean pull is its `idle_ahead_n` "
                      "or `idle_astern_n`, and its spread over the minute (or the cell's "
                      "accuracy, if larger) the uncertainty's `idle_ahead_n` or "
                      "`idle_astern_n` (docs/vessels.md)."]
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


def drive_capacity(vessel: Vessel) -> np.ndarray:
    """The largest force [X, Y, N] the allocation achieves along each axis alone."""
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
        M("accelerate-ahead", "from rest, the drives ahead as listed, hold the helm until the "
          "speed is steady", 45, (0.12, 0, 0),
          identifies=("thrust_gain", "mass", "surge damping ahead")),
        M("ahead-faster", "more throttle ahead, hold to a steady speed", 30, (0.3, 0, 0),
          identifies=("surge_quadratic_ahead",)),
        M("coast-1", "all drives in neutral, let her slow down", 30, None, "neutral",
          identifies=("surge damping",)),
    ]
    if linear:
        plan.append(M("idle-ahead", "all drives in gear ahead at zero throttle", 40, None,
                      "idle-ahead", identifies=("idle_ahead_n",)))
        plan.append(M("coast-2", "neutral", 25, None, "neutral"))
    plan += [M("astern", "the drives astern as listed, hold to a steady speed", 40, (-0.15, 0, 0),
               identifies=("reverse_factor", "surge damping astern")),
             M("astern-faster", "more throttle astern, hold to a steady speed", 30,
               (-0.35, 0, 0), identifies=("surge_quadratic_astern",))]
    if linear:
        plan.append(M("idle-astern", "all drives in gear astern at zero throttle", 40, None,
                      "idle-astern", identifies=("idle_astern_n",)))
    plan += [
        M("coast-3", "neutral", 25, None, "neutral"),
        M("sideways-starboard", "sideways to starboard, the bow holding, with the helm as listed "
          "(twin drives: one ahead, the other reversed, toed)", 60, (0, 0.4, 0),
          identifies=("reverse_factor", "sway damping", "sway mass")),
        M("coast-4", "neutral", 20, None, "neutral"),
        M("sideways-port", "sideways to port, mirrored, with more thrust", 60, (0, -0.8, 0),
          identifies=("sway_quadratic",)),
        M("coast-5", "neutral", 20, None, "neutral"),
        M("turn-starboard", "turn on the spot to starboard with the helm as listed (twin drives: "
          "one ahead, one astern)", 30,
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
    cap = drive_capacity(v)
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


def trial_columns(logs: list[Log], vessel: Vessel
                  ) -> tuple[dict[str, Any], np.ndarray, list[str]]:
    """The trial logs' core columns and segment ids, concatenated (segments numbered across
    logs, the logs' times 1000 s apart so that they never touch)."""
    cols_all: list[dict[str, Any]] = []
    segs, labels = [], []
    offset = 0
    t_offset = 0.0
    for log in logs:
        names = log.metadata.get("segments")
        seg, lab = _segments_of(log, names)
        cols = at_origin(core_columns(log, vessel), vessel)  # the antenna's lever arm
        bad = [k for k in ("u_mps", "v_mps", "heading_rad") if np.isnan(cols[k]).all()]
        if bad:
            what = ("the heading" if bad == ["heading_rad"] else
                    "the velocity over ground (SOG and COG, or a speed log), which the "
                    "trials' fit compares the boat's response with")
            raise IdentificationError(f"log: columns {bad} have no values; expected {what}")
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


#: Shortest run of one value that :func:`segments_from` makes a segment, s
MIN_SEGMENT_S = 5.0


def segments_from(log: Log, column: str, *, min_duration_s: float = MIN_SEGMENT_S,
                  values: list[float] | None = None) -> Log:
    """The log with a ``segment`` column cut from another column: each run of one value (a
    DP or autopilot mode, a joystick's state, a step number) is a segment, numbered in
    order. Runs shorter than ``min_duration_s``, NaN, and values not in ``values`` (when
    given) are no segment (-1). The segment names, ``<column>=<value>`` and the run's
    number, go into the metadata as the trial programme's do. A log without the column, or
    without one run long enough, raises :class:`IdentificationError` in one line."""
    if column not in log.columns:
        raise IdentificationError(f"--segment-from {column!r}: not a column of the log (it has "
                       f"{', '.join(list(log.columns)[:12])}, ...); expected e.g. aux_mode, "
                       "read through a mapping (docs/readers.md)")
    f = log.frame
    x = pd.to_numeric(f[column], errors="coerce").to_numpy(dtype=float)
    t = f["time_s"].to_numpy(dtype=float)
    seg = np.full(len(x), -1, dtype=np.int64)
    names: list[str] = []
    change = np.r_[True, ~((x[1:] == x[:-1]) | (np.isnan(x[1:]) & np.isnan(x[:-1])))]
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], len(x)]
    for a, b in zip(starts, ends, strict=True):
        v = x[a]
        if np.isnan(v) or (values is not None and v not in values):
            continue
        if t[b - 1] - t[a] < min_duration_s:
            continue
        seg[a:b] = len(names)
        names.append(f"{column}={v:g}#{len(names) + 1}")
    if not names:
        raise IdentificationError(f"--segment-from {column!r}: no run of one value lasts "
                       f"{min_duration_s:g} s; expected the column to mark segments")
    out = Log(f.assign(segment=seg), dict(log.metadata))
    out.metadata["segments"] = names
    return out
