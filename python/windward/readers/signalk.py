"""Signal K: delta JSON lines and a server's raw log (millis;discriminator;data)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd

from windward.readers.base import (
    _LINE_ERRORS,
    Events,
    Line,
    ReadReport,
    _file_lines,
    _reject_times,
    _use_line,
)
from windward.readers.nmea0183 import (
    read_nmea0183,
)
from windward.readers.nmea2000 import (
    read_nmea2000,
)

# ----------------------------------------------------------------------------- Signal K

SIGNALK_PATHS = {  # path -> (signal, factor); radians to degrees at this edge
    "navigation.headingTrue": ("heading_true_deg", 180.0 / math.pi),
    "navigation.headingMagnetic": ("heading_mag_deg", 180.0 / math.pi),
    "navigation.magneticVariation": ("variation_deg", 180.0 / math.pi),
    "navigation.speedOverGround": ("sog_mps", 1.0),
    "navigation.courseOverGroundTrue": ("cog_deg", 180.0 / math.pi),
    "navigation.speedThroughWater": ("stw_mps", 1.0),
    "navigation.speedThroughWaterLongitudinal": ("stw_u_mps", 1.0),
    "navigation.speedThroughWaterTransverse": ("stw_v_mps", 1.0),
    "navigation.rateOfTurn": ("r_dps", 180.0 / math.pi),
    "environment.wind.angleApparent": ("ref_wind_apparent_angle_deg", 180.0 / math.pi),
    "environment.wind.speedApparent": ("ref_wind_apparent_speed_mps", 1.0),
    "environment.wind.directionTrue": ("ref_wind_from_deg", 180.0 / math.pi),
    "environment.wind.speedTrue": ("ref_wind_speed_mps", 1.0),
    "environment.current.setTrue": ("ref_current_set_deg", 180.0 / math.pi),
    "environment.current.drift": ("ref_current_drift_mps", 1.0),
}
_GEAR = {"Forward": 1.0, "Neutral": 0.0, "Reverse": -1.0}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _updates(obj: Any) -> list[dict[str, Any]]:
    """A delta's updates, checked for shape; raises ValueError naming what is wrong."""
    if not isinstance(obj, dict):
        raise ValueError("a delta is a JSON object")
    ups = obj.get("updates", [])
    if not isinstance(ups, list) or not all(isinstance(u, dict) for u in ups):
        raise ValueError("updates is not a list of objects")
    for u in ups:
        vals = u.get("values", [])
        if not isinstance(vals, list) or not all(isinstance(pv, dict) for pv in vals):
            raise ValueError("values is not a list of objects")
        if not isinstance(u.get("timestamp", ""), str):
            raise ValueError("timestamp is not a string")
    return ups


def _update_time(up: dict[str, Any], t_default: float | None) -> float | None:
    ts = up.get("timestamp")
    return pd.Timestamp(ts).timestamp() if ts else t_default


def _delta_time(obj: Any, t_default: float | None) -> float:
    """The time of a delta line: its first update's (or the raw log's stamp); NaN if none."""
    for up in _updates(obj):
        t = _update_time(up, t_default)
        if t is not None:
            return float(t)
    return math.nan if t_default is None else t_default


def _delta_events(obj: Any, i: int, ev: Events, thrusters: tuple[str, ...],
                  t_default: float | None = None) -> str | None:
    """The events of one delta; None when used, else the reason it is skipped."""
    used = False
    for up in _updates(obj):
        t = _update_time(up, t_default)
        if t is None:
            continue
        for pv in up.get("values", []):
            p, v = pv.get("path", ""), pv.get("value")
            if not isinstance(p, str):
                raise ValueError("path is not a string")
            if p in SIGNALK_PATHS and _is_number(v):
                sig, k = SIGNALK_PATHS[p]
                ev.add(t, sig, v * k, i)
                used = True
            elif p == "navigation.position" and isinstance(v, dict):
                ev.add(t, "lat_deg", v.get("latitude"), i)
                ev.add(t, "lon_deg", v.get("longitude"), i)
                used = True
            elif p == "environment.current" and isinstance(v, dict):
                if v.get("setTrue") is not None:
                    ev.add(t, "ref_current_set_deg", math.degrees(v["setTrue"]), i)
                ev.add(t, "ref_current_drift_mps", v.get("drift"), i)
                used = True
            elif p == "steering.rudderAngle" and _is_number(v):
                for tid in thrusters:
                    ev.add(t, f"{tid}_steering_deg", math.degrees(v), i)
                used = True
            elif p.startswith("propulsion."):
                parts = p.split(".")
                if len(parts) >= 3 and parts[1] in thrusters:
                    tid, leaf = parts[1], ".".join(parts[2:])
                    if leaf == "revolutions" and _is_number(v):
                        ev.add(t, f"{tid}_engine_rpm", 60.0 * v, i)
                        used = True
                    elif leaf == "transmission.gear" and isinstance(v, str):
                        ev.add(t, f"{tid}_gear", _GEAR.get(v), i)
                        used = True
                    elif leaf == "drive.thrustAngle" and _is_number(v):
                        ev.add(t, f"{tid}_steering_deg", math.degrees(v), i)
                        used = True
    return None if used else "delta without a used path"


_RAW = re.compile(r"^(\d{1,15});([^;]*);(.*)$")  # milliseconds: up to the year 33658


def read_signalk(path: str | Path, *, thrusters: tuple[str, ...] = ("port", "stbd")
                 ) -> tuple[Events, ReadReport]:
    """Signal K: delta JSON lines, or the server's raw log (``millis;discriminator;data`` with
    N = NMEA 0183, I = Signal K delta, A = Actisense NMEA 2000).

    Raw-log lines keep their numbers in the file whichever reader decodes them."""
    text = _file_lines(path)
    rep = ReadReport(str(path), lines=len(text))
    ev = Events()
    n0183: list[Line] = []
    n0183_t: list[float] = []
    n2k: list[Line] = []
    deltas: list[tuple[int, Any, float | None, float]] = []
    for i, line in text:
        if line.startswith("#"):
            rep.skip("comment", i)
            continue
        if line.startswith("{"):
            data, t_default = line, None
        else:
            m = _RAW.match(line)
            if m is None:
                rep.skip("not a Signal K raw-log line", i)
                continue
            millis, disc, data = int(m.group(1)), m.group(2), m.group(3)
            t_default = millis / 1000.0
            if disc == "N":
                n0183.append((i, data))
                n0183_t.append(t_default)
                continue
            if disc == "A":
                n2k.append((i, data))
                continue
            if disc != "I":
                rep.skip(f"unknown discriminator {disc!r}", i)
                continue
        try:
            obj = json.loads(data)
            t_line = _delta_time(obj, t_default)
        except _LINE_ERRORS:
            rep.skip("broken JSON line", i)
            continue
        if not math.isfinite(t_line):
            rep.skip("delta without a time stamp", i)
            continue
        deltas.append((i, obj, t_default, t_line))
    bad = _reject_times([(i, t) for i, _, _, t in deltas], rep)
    for i, obj, t_default, _ in deltas:
        if i not in bad:
            _use_line(rep, ev, i, lambda o=obj, i=i, t0=t_default: _delta_events(
                o, i, ev, thrusters, t_default=t0))
    for lines_, reader in ((n0183, lambda: read_nmea0183(path, lines=n0183, times=n0183_t,
                                                          thrusters=thrusters)),
                           (n2k, lambda: read_nmea2000(path, lines=n2k, thrusters=thrusters))):
        if lines_:
            e2, r2 = reader()
            ev.rows += e2.rows
            rep.merge(r2)
    return ev, rep

