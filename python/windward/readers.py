"""Readers for real boats' logs: NMEA 0183, NMEA 2000, Signal K, and CSV through a mapping.

Every reader turns its source into timestamped signal events; :func:`align` puts them on one
time base in the log schema (docs/log-format.md): heading (true, or magnetic plus variation),
position (lat/lon to local NED around the first fix), surge and sway from SOG/COG and heading
when no speed log gives them, rudder and engine signals per thruster, and reference wind and
current in ``ref_*`` columns (estimators never read them). Parsing is delegated to well-kept
libraries: pynmea2 for NMEA 0183, nmea2000 (canboat's PGN database) for NMEA 2000.

A broken line (bad checksum, truncated, unknown sentence, time going backwards, a unit that
does not match) is counted by reason in the :class:`ReadReport` and skipped; it never stops the
import, and the valid lines around it are kept.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections import Counter
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, time
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, ValidationError

from windward.errors import LogError
from windward.log import Log

KNOT_MPS = 1852.0 / 3600.0
EARTH_RADIUS_M = 6_371_000.0


@dataclass
class ReadReport:
    """What a reader made of its source: lines read, used, and skipped by reason."""

    source: str
    lines: int = 0
    used: int = 0
    skipped: Counter = field(default_factory=Counter)
    examples: dict[str, int] = field(default_factory=dict)  # reason -> first line number
    notes: list[str] = field(default_factory=list)

    def skip(self, reason: str, line_no: int) -> None:
        self.skipped[reason] += 1
        self.examples.setdefault(reason, line_no)

    def summary(self) -> str:
        parts = [f"{self.source}: {self.lines} lines, {self.used} used"]
        for r, n in sorted(self.skipped.items()):
            parts.append(f"{n} skipped ({r}, first at line {self.examples[r]})")
        return "; ".join(parts) + ("" if not self.notes else " | " + " | ".join(self.notes))


@dataclass
class Events:
    """Signal events: (time_s or NaN, signal, value, line number)."""

    rows: list[tuple[float, str, float, int]] = field(default_factory=list)

    def add(self, t: float, signal: str, value: float | None, line_no: int) -> None:
        if value is None:
            return
        v = float(value)
        if math.isfinite(v):
            self.rows.append((t, signal, v, line_no))


def _numbered(text: list[str], rep: ReadReport):
    """(line number, stripped line) of every non-empty line, counting them in the report."""
    for i, raw in enumerate(text, start=1):
        line = raw.strip()
        if line:
            rep.lines += 1
            yield i, line


# ----------------------------------------------------------------------------- NMEA 0183


def _nmea_time(ts: time | None, d: date | None) -> float | None:
    if ts is None:
        return None
    day = d or date(1970, 1, 1)
    return datetime.combine(day, ts.replace(tzinfo=ts.tzinfo or UTC)).timestamp()


def read_nmea0183(path: str | Path, *, line_interval_s: float = 0.1,
                  lines: list[str] | None = None, times: list[float] | None = None,
                  thrusters: tuple[str, ...] = ("port", "stbd")
                  ) -> tuple[Events, ReadReport]:
    """NMEA 0183 sentences (HDT, HDG, HDM, RMC, GGA, VTG, VHW, RSA, RPM, ROT, MWV, MWD, ZDA).

    Time comes from RMC, GGA and ZDA; the sentences between take their time from their
    neighbours (linear in line number). A log without any time sentence is timed by line order
    at ``line_interval_s``. ``times`` (e.g. from a Signal K raw log) gives each line its time.
    """
    import pynmea2

    src = str(path)
    text = lines if lines is not None else Path(path).read_text(errors="replace").splitlines()
    rep = ReadReport(src)
    parsed: list[tuple[int, Any]] = []
    stamp: dict[int, float] = {}
    last_time = -math.inf
    day: date | None = None
    for i, line in _numbered(text, rep):
        if not line.startswith(("$", "!")):
            rep.skip("not an NMEA sentence", i)
            continue
        if "*" not in line or len(line.split("*", 1)[1]) < 2:
            rep.skip("truncated (no checksum)", i)
            continue
        try:
            msg = pynmea2.parse(line, check=True)
        except pynmea2.ChecksumError:
            rep.skip("bad checksum", i)
            continue
        except pynmea2.SentenceTypeError:
            rep.skip("unknown sentence", i)
            continue
        except (pynmea2.ParseError, ValueError, TypeError):
            rep.skip("cannot be parsed (truncated?)", i)
            continue
        t = None
        kind = msg.sentence_type
        try:
            if kind == "ZDA" and msg.timestamp is not None:
                day = date(int(msg.year), int(msg.month), int(msg.day))
                t = _nmea_time(msg.timestamp, day)
            elif kind == "RMC" and msg.timestamp is not None:
                day = msg.datestamp or day
                t = _nmea_time(msg.timestamp, day)
            elif kind == "GGA" and msg.timestamp is not None:
                t = _nmea_time(msg.timestamp, day)
        except (ValueError, TypeError, AttributeError):
            t = None
        if times is not None:
            t = times[i - 1]
        if t is not None:
            if t < last_time:
                rep.skip("time going backwards", i)
                continue
            last_time = t
            stamp[len(parsed)] = t
        parsed.append((i, msg))
    # times for every parsed sentence: interpolate between time-bearing ones by position
    if stamp:
        k = np.array(sorted(stamp))
        tv = np.array([stamp[j] for j in k])
        idx = np.arange(len(parsed))
        if len(k) == 1:
            t_all = tv[0] + (idx - k[0]) * line_interval_s
        else:
            t_all = np.interp(idx, k, tv)
            slope_l = (tv[1] - tv[0]) / max(k[1] - k[0], 1)
            slope_r = (tv[-1] - tv[-2]) / max(k[-1] - k[-2], 1)
            t_all = np.where(idx < k[0], tv[0] + (idx - k[0]) * slope_l, t_all)
            t_all = np.where(idx > k[-1], tv[-1] + (idx - k[-1]) * slope_r, t_all)
    else:
        t_all = np.arange(len(parsed)) * line_interval_s
        if parsed:
            rep.notes.append(f"no time sentences: timed by line order, {line_interval_s} s "
                             "per sentence")
    ev = Events()
    for (i, msg), t in zip(parsed, t_all, strict=True):
        ok = _nmea_events(msg, float(t), i, ev, rep, thrusters)
        if ok:
            rep.used += 1
    return ev, rep


def _f(x: Any) -> float | None:
    try:
        return None if x in (None, "") else float(x)
    except (TypeError, ValueError):
        return None


def _nmea_events(msg: Any, t: float, i: int, ev: Events, rep: ReadReport,
                 thrusters: tuple[str, ...]) -> bool:
    k = msg.sentence_type
    speed_unit = {"N": KNOT_MPS, "M": 1.0, "K": 1000.0 / 3600.0}
    if k == "HDT":
        ev.add(t, "heading_true_deg", _f(msg.heading), i)
    elif k == "HDM":
        ev.add(t, "heading_mag_deg", _f(msg.heading), i)
    elif k == "HDG":
        ev.add(t, "heading_mag_deg", _f(msg.heading), i)  # magnetic sensor heading
        dev, var = _f(msg.deviation), _f(msg.variation)
        if dev is not None and msg.dev_dir in ("E", "W"):
            ev.add(t, "deviation_deg", dev if msg.dev_dir == "E" else -dev, i)
        if var is not None and msg.var_dir in ("E", "W"):
            ev.add(t, "variation_deg", var if msg.var_dir == "E" else -var, i)
    elif k == "RMC":
        if getattr(msg, "status", "A") != "A":
            rep.skip("RMC not valid (status V)", i)
            return False
        ev.add(t, "lat_deg", msg.latitude if msg.lat else None, i)
        ev.add(t, "lon_deg", msg.longitude if msg.lon else None, i)
        sog, cog = _f(msg.spd_over_grnd), _f(msg.true_course)
        ev.add(t, "sog_mps", None if sog is None else sog * KNOT_MPS, i)
        ev.add(t, "cog_deg", cog, i)
        var = _f(getattr(msg, "mag_variation", None))
        if var is not None and msg.mag_var_dir in ("E", "W"):
            ev.add(t, "variation_deg", var if msg.mag_var_dir == "E" else -var, i)
    elif k == "GGA":
        if msg.lat:
            ev.add(t, "lat_deg", msg.latitude, i)
            ev.add(t, "lon_deg", msg.longitude, i)
    elif k == "VTG":
        ev.add(t, "cog_deg", _f(msg.true_track), i)
        kts, kmh = _f(msg.spd_over_grnd_kts), _f(msg.spd_over_grnd_kmph)
        sog = kts * KNOT_MPS if kts is not None else (kmh / 3.6 if kmh is not None else None)
        ev.add(t, "sog_mps", sog, i)
    elif k == "VHW":
        kts = _f(msg.water_speed_knots)
        ev.add(t, "stw_mps", None if kts is None else kts * KNOT_MPS, i)
    elif k == "RSA":
        stb, port = _f(msg.rsa_starboard), _f(msg.rsa_port)
        if stb is not None:
            for tid in thrusters:  # one rudder sensor: the drives steer together
                ev.add(t, f"{tid}_steering_deg", stb, i)
        if port is not None and len(thrusters) > 1:
            ev.add(t, f"{thrusters[0]}_steering_deg", port, i)
    elif k == "RPM":
        if msg.source != "E":
            rep.skip("RPM of a shaft, not an engine", i)
            return False
        n = int(_f(msg.engine_no) or 0)
        tid = thrusters[n - 1] if 1 <= n <= len(thrusters) else thrusters[0]
        ev.add(t, f"{tid}_engine_rpm", _f(msg.speed), i)
    elif k == "ROT":
        rot = _f(msg.rate_of_turn)
        ev.add(t, "r_dps", None if rot is None else rot / 60.0, i)
    elif k == "MWV":
        unit = speed_unit.get(msg.wind_speed_units)
        if unit is None:
            rep.skip("unit mismatch (MWV speed unit)", i)
            return False
        a, s = _f(msg.wind_angle), _f(msg.wind_speed)
        ref = "apparent" if msg.reference == "R" else "true"
        ev.add(t, f"ref_wind_{ref}_angle_deg", a, i)
        ev.add(t, f"ref_wind_{ref}_speed_mps", None if s is None else s * unit, i)
    elif k == "MWD":
        ev.add(t, "ref_wind_from_deg", _f(msg.direction_true), i)
        ms = _f(msg.wind_speed_meters)
        kn = _f(msg.wind_speed_knots)
        ev.add(t, "ref_wind_speed_mps", ms if ms is not None else (
            None if kn is None else kn * KNOT_MPS), i)
    elif k in ("ZDA",):
        pass
    else:
        rep.skip(f"sentence {k} not used", i)
        return False
    return True


# ----------------------------------------------------------------------------- NMEA 2000


def _n2k_instance(v: Any) -> int:
    if isinstance(v, str):
        return 1 if "starboard" in v.lower() else 0
    try:
        return int(v)
    except (TypeError, ValueError):
        return 0


def read_nmea2000(path: str | Path, *, thrusters: tuple[str, ...] = ("port", "stbd"),
                  lines: list[str] | None = None) -> tuple[Events, ReadReport]:
    """NMEA 2000: canboat's plain text frames (Actisense and canboat tools) decoded with the
    nmea2000 library, or canboat analyzer JSON lines (``{"pgn": .., "fields": {..}}``)."""
    from nmea2000.decoder import NMEA2000Decoder

    text = lines if lines is not None else Path(path).read_text(errors="replace").splitlines()
    rep = ReadReport(str(path))
    ev = Events()
    dec = NMEA2000Decoder()
    last_t = -math.inf
    for i, line in _numbered(text, rep):
        if line.startswith("{"):
            try:
                obj = json.loads(line)
                pgn = int(obj["pgn"])
                t = pd.Timestamp(obj["timestamp"]).timestamp()
                fields = _analyzer_fields(obj.get("fields", {}))
            except (ValueError, KeyError, TypeError):
                rep.skip("broken JSON line", i)
                continue
        else:
            try:
                m = dec.decode(line)
            except Exception:  # noqa: BLE001 - the decoder raises several kinds
                rep.skip("truncated or malformed frame", i)
                continue
            if m is None:
                rep.skip("fast-packet part (assembled later) or unknown PGN", i)
                continue
            pgn = m.PGN
            t = m.timestamp.replace(tzinfo=m.timestamp.tzinfo or UTC).timestamp() \
                if m.timestamp else math.nan
            fields = {f.id: (f.value, f.unit_of_measurement) for f in m.fields}
        if math.isfinite(t) and t < last_t - 1e-6:
            rep.skip("time going backwards", i)
            continue
        last_t = max(last_t, t)
        if _n2k_events(pgn, fields, t, i, ev, rep, thrusters):
            rep.used += 1
    return ev, rep


_ANALYZER = {  # canboat analyzer JSON names -> decoder ids; its angles are in degrees
    "Heading": "heading", "Deviation": "deviation", "Variation": "variation",
    "Reference": "reference", "Rate": "rate", "Position": "position", "Instance": "instance",
    "Speed": "speed", "Latitude": "latitude", "Longitude": "longitude", "COG": "cog",
    "SOG": "sog", "COG Reference": "cogReference", "Wind Speed": "windSpeed",
    "Wind Angle": "windAngle", "Transmission Gear": "transmissionGear",
}
_ANALYZER_DEG = {"heading", "deviation", "variation", "position", "cog", "windAngle", "rate"}


def _analyzer_fields(fields: dict[str, Any]) -> dict[str, tuple[Any, str | None]]:
    out = {}
    for k, v in fields.items():
        key = _ANALYZER.get(k, k)
        if key in _ANALYZER_DEG and isinstance(v, int | float):
            out[key] = (math.radians(v), "rad" if key != "rate" else "rad/s")
        else:
            out[key] = (v, None)
    return out


def _n2k_events(pgn: int, f: dict[str, tuple[Any, str | None]], t: float, i: int, ev: Events,
                rep: ReadReport, thrusters: tuple[str, ...]) -> bool:
    def val(k: str) -> Any:
        return f.get(k, (None, None))[0]

    deg = lambda x: None if x is None else math.degrees(float(x))  # noqa: E731
    if pgn == 127250:
        ref = str(val("reference") or "")
        h = deg(val("heading"))
        ev.add(t, "heading_true_deg" if ref.startswith("True") else "heading_mag_deg", h, i)
        ev.add(t, "variation_deg", deg(val("variation")), i)
        ev.add(t, "deviation_deg", deg(val("deviation")), i)
    elif pgn == 127251:
        ev.add(t, "r_dps", deg(val("rate")), i)
    elif pgn == 127245:
        pos = deg(val("position"))
        n = _n2k_instance(val("instance"))
        for tid in (thrusters if val("instance") is None else thrusters[n:n + 1]):
            ev.add(t, f"{tid}_steering_deg", pos, i)
    elif pgn in (127488, 127489):
        n = _n2k_instance(val("instance"))
        if n < len(thrusters) and pgn == 127488:
            ev.add(t, f"{thrusters[n]}_engine_rpm", _f(val("speed")), i)
    elif pgn == 127493:
        n = _n2k_instance(val("instance"))
        g = str(val("transmissionGear") or "")
        gear = {"Forward": 1.0, "Neutral": 0.0, "Reverse": -1.0}.get(g)
        if n < len(thrusters):
            ev.add(t, f"{thrusters[n]}_gear", gear, i)
    elif pgn == 129025:
        ev.add(t, "lat_deg", _f(val("latitude")), i)
        ev.add(t, "lon_deg", _f(val("longitude")), i)
    elif pgn == 129026:
        if str(val("cogReference") or "True").startswith("True"):
            ev.add(t, "cog_deg", deg(val("cog")), i)
        ev.add(t, "sog_mps", _f(val("sog")), i)
    elif pgn == 130306:
        ref = str(val("reference") or "")
        kind = "apparent" if ref.startswith("Apparent") else "true"
        a = deg(val("windAngle"))
        if kind == "true" and "North" in ref:
            ev.add(t, "ref_wind_from_deg", a, i)
            ev.add(t, "ref_wind_speed_mps", _f(val("windSpeed")), i)
        else:
            ev.add(t, f"ref_wind_{kind}_angle_deg", a, i)
            ev.add(t, f"ref_wind_{kind}_speed_mps", _f(val("windSpeed")), i)
    elif pgn == 130577:
        ev.add(t, "ref_current_set_deg", deg(val("set")), i)
        ev.add(t, "ref_current_drift_mps", _f(val("drift")), i)
    else:
        return False
    return True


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


def _delta_events(obj: dict[str, Any], i: int, ev: Events, rep: ReadReport,
                  thrusters: tuple[str, ...], t_default: float | None = None) -> bool:
    used = False
    for up in obj.get("updates", []):
        ts = up.get("timestamp")
        t = pd.Timestamp(ts).timestamp() if ts else t_default
        if t is None:
            continue
        for pv in up.get("values", []):
            p, v = pv.get("path", ""), pv.get("value")
            if p in SIGNALK_PATHS and isinstance(v, int | float):
                sig, k = SIGNALK_PATHS[p]
                ev.add(t, sig, v * k, i)
                used = True
            elif p == "navigation.position" and isinstance(v, dict):
                ev.add(t, "lat_deg", v.get("latitude"), i)
                ev.add(t, "lon_deg", v.get("longitude"), i)
                used = True
            elif p == "environment.current" and isinstance(v, dict):
                if "setTrue" in v:
                    ev.add(t, "ref_current_set_deg", math.degrees(v["setTrue"]), i)
                ev.add(t, "ref_current_drift_mps", v.get("drift"), i)
                used = True
            elif p == "steering.rudderAngle" and isinstance(v, int | float):
                for tid in thrusters:
                    ev.add(t, f"{tid}_steering_deg", math.degrees(v), i)
                used = True
            elif p.startswith("propulsion."):
                parts = p.split(".")
                if len(parts) >= 3 and parts[1] in thrusters:
                    tid, leaf = parts[1], ".".join(parts[2:])
                    if leaf == "revolutions" and isinstance(v, int | float):
                        ev.add(t, f"{tid}_engine_rpm", 60.0 * v, i)
                        used = True
                    elif leaf == "transmission.gear" and isinstance(v, str):
                        ev.add(t, f"{tid}_gear", {"Forward": 1.0, "Neutral": 0.0,
                                                  "Reverse": -1.0}.get(v), i)
                        used = True
                    elif leaf == "drive.thrustAngle" and isinstance(v, int | float):
                        ev.add(t, f"{tid}_steering_deg", math.degrees(v), i)
                        used = True
    return used


def read_signalk(path: str | Path, *, thrusters: tuple[str, ...] = ("port", "stbd")
                 ) -> tuple[Events, ReadReport]:
    """Signal K: delta JSON lines, or the server's raw log (``millis;discriminator;data`` with
    N = NMEA 0183, I = Signal K delta, A = Actisense NMEA 2000)."""
    text = Path(path).read_text(errors="replace").splitlines()
    rep = ReadReport(str(path))
    ev = Events()
    n0183: list[str] = []
    n0183_t: list[float] = []
    n2k: list[str] = []
    for i, line in _numbered(text, rep):
        if line.startswith("{"):
            try:
                obj = json.loads(line)
            except ValueError:
                rep.skip("broken JSON line", i)
                continue
            if _delta_events(obj, i, ev, rep, thrusters):
                rep.used += 1
            else:
                rep.skip("delta without a used path", i)
            continue
        parts = line.split(";", 2)
        if len(parts) != 3 or not parts[0].isdigit():
            rep.skip("not a Signal K raw-log line", i)
            continue
        millis, disc, data = int(parts[0]), parts[1], parts[2]
        t = millis / 1000.0
        if disc == "I":
            try:
                obj = json.loads(data)
            except ValueError:
                rep.skip("broken JSON line", i)
                continue
            if _delta_events(obj, i, ev, rep, thrusters, t_default=t):
                rep.used += 1
            else:
                rep.skip("delta without a used path", i)
        elif disc == "N":
            n0183.append(data)
            n0183_t.append(t)
        elif disc == "A":
            n2k.append(data)
        else:
            rep.skip(f"unknown discriminator {disc!r}", i)
    if n0183:
        e2, r2 = read_nmea0183(path, lines=n0183, times=n0183_t, thrusters=thrusters)
        ev.rows += e2.rows
        rep.used += r2.used
        rep.skipped.update(r2.skipped)
        for k, v in r2.examples.items():
            rep.examples.setdefault(k, v)
    if n2k:
        e3, r3 = read_nmea2000(path, lines=n2k, thrusters=thrusters)
        ev.rows += e3.rows
        rep.used += r3.used
        rep.skipped.update(r3.skipped)
    return ev, rep


# ----------------------------------------------------------------------------- CSV mapping


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class ColumnMap(_Strict):
    """One signal: its CSV column, unit and sign."""

    column: str
    unit: Literal["deg", "rad", "mps", "kn", "kmh", "pct", "ratio", "rpm", "hz", "s", "m",
                  "dps", "radps", "iso", "none"] = "none"
    sign: Literal[1, -1] = 1


class CsvMapping(_Strict):
    """A mapping file: which CSV column is which log signal (``[signals.<name>]`` tables).

    Signal names are the log schema's (``heading_deg``, ``u_mps``, ``port_throttle_pct``, ...)
    plus ``lat_deg``, ``lon_deg``, ``sog_mps``, ``cog_deg``, ``heading_mag_deg``,
    ``variation_deg``; ``time`` names the time column (unit ``s`` or ``iso``).
    """

    time: ColumnMap
    signals: dict[str, ColumnMap]


_FACTOR = {"deg": 1.0, "rad": 180.0 / math.pi, "mps": 1.0, "kn": KNOT_MPS, "kmh": 1 / 3.6,
           "pct": 1.0, "ratio": 100.0, "rpm": 1.0, "hz": 60.0, "s": 1.0, "m": 1.0,
           "dps": 1.0, "radps": 180.0 / math.pi, "none": 1.0}
_UNIT_KIND = {"_deg": ("deg", "rad"), "_mps": ("mps", "kn", "kmh"), "_pct": ("pct", "ratio"),
              "_rpm": ("rpm", "hz"), "_dps": ("dps", "radps"), "_m": ("m",)}


def load_mapping(path: str | Path) -> CsvMapping:
    from windward.config import _format_error

    p = Path(path)
    try:
        return CsvMapping.model_validate(tomllib.loads(p.read_text()))
    except FileNotFoundError:
        raise LogError(f"mapping {str(p)!r}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise LogError(f"mapping {str(p)!r}: not valid TOML ({e})") from None
    except ValidationError as e:
        raise LogError(_format_error(e, f"mapping {str(p)!r}")) from None


def read_csv_mapped(path: str | Path, mapping: CsvMapping | str | Path
                    ) -> tuple[Events, ReadReport]:
    m = mapping if isinstance(mapping, CsvMapping) else load_mapping(mapping)
    frame = pd.read_csv(path)
    rep = ReadReport(str(path), lines=len(frame))
    missing = [c.column for c in [m.time, *m.signals.values()] if c.column not in frame.columns]
    if missing:
        raise LogError(f"mapping: columns {missing} are not in {str(path)!r} (it has "
                       f"{list(frame.columns)}); expected the CSV's own column names")
    for name, c in m.signals.items():
        kinds = next((v for k, v in _UNIT_KIND.items() if name.endswith(k)), None)
        if kinds is not None and c.unit not in kinds:
            raise LogError(f"mapping: signals.{name}.unit is {c.unit!r}; expected one of "
                           f"{list(kinds)} for a {name.rsplit('_', 1)[1]} signal")
    if m.time.unit == "iso":
        t = pd.to_datetime(frame[m.time.column], errors="coerce", utc=True)
        tt = (t - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy()
    else:
        tt = pd.to_numeric(frame[m.time.column], errors="coerce").to_numpy(dtype=float)
    ev = Events()
    bad_time = ~np.isfinite(tt)
    for k in np.flatnonzero(bad_time):
        rep.skip("time cannot be read", int(k) + 2)
    for name, c in m.signals.items():
        vals = pd.to_numeric(frame[c.column], errors="coerce").to_numpy(dtype=float)
        vals = vals * _FACTOR[c.unit] * c.sign
        for k in np.flatnonzero(np.isfinite(vals) & ~bad_time):
            ev.rows.append((float(tt[k]), name, float(vals[k]), int(k) + 2))
    rep.used = int((~bad_time).sum())
    return ev, rep


# ----------------------------------------------------------------------------- alignment


def align(ev: Events, rep: ReadReport, *, rate_hz: float = 10.0, max_hold_s: float = 2.0
          ) -> Log:
    """Puts the events on one time base (``rate_hz``) in the log schema.

    Each signal holds its last value for up to ``max_hold_s`` (a slower sensor), then is NaN.
    Heading is the true heading, or the magnetic heading plus deviation and variation; surge
    and sway come from SOG and COG relative to the heading when no speed log gives them;
    position is NED metres around the first fix.
    """
    if not ev.rows:
        raise LogError(f"{rep.source}: no usable data ({rep.summary()})")
    df = pd.DataFrame(ev.rows, columns=["t", "signal", "value", "line"])
    df = df[np.isfinite(df["t"])]
    t0 = float(df["t"].min())
    t1 = float(df["t"].max())
    n = int(math.floor((t1 - t0) * rate_hz)) + 1
    grid = t0 + np.arange(n) / rate_hz
    out = pd.DataFrame({"time_s": grid - t0})
    for sig, g in df.groupby("signal", sort=True):
        g = g.sort_values("t", kind="stable")
        ts, vs = g["t"].to_numpy(), g["value"].to_numpy()
        k = np.searchsorted(ts, grid + 1e-9, side="right") - 1
        ok = k >= 0
        vals = np.full(n, np.nan)
        vals[ok] = vs[k[ok]]
        age = np.where(ok, grid - ts[np.clip(k, 0, None)], np.inf)
        vals[age > max_hold_s] = np.nan
        out[sig] = vals
    _derive(out, rep)
    meta = {"source": rep.source, "start_unix_s": t0, "read_report": rep.summary()}
    return Log(out, meta)


def _derive(out: pd.DataFrame, rep: ReadReport) -> None:
    def col(name: str) -> pd.Series:
        return out[name] if name in out else pd.Series(np.nan, index=out.index)

    if "heading_true_deg" in out:
        hd = col("heading_true_deg")
    elif "heading_mag_deg" in out:
        hd = col("heading_mag_deg") + col("deviation_deg").fillna(0.0)
        var = col("variation_deg")
        if var.notna().any():
            hd = hd + var.ffill().bfill()
        else:
            rep.notes.append("magnetic heading without variation: heading_deg is magnetic")
    else:
        hd = None
    if hd is not None:
        out["heading_deg"] = hd % 360.0
    if "lat_deg" in out:
        lat, lon = col("lat_deg"), col("lon_deg")
        first = lat.first_valid_index()
        if first is not None:
            lat0, lon0 = lat[first], lon[first]
            out["north_m"] = np.radians(lat - lat0) * EARTH_RADIUS_M
            out["east_m"] = np.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(
                math.radians(lat0))
    if "u_mps" not in out and "sog_mps" in out and "heading_deg" in out:
        beta = np.radians(col("cog_deg") - out["heading_deg"])
        sog = col("sog_mps")
        # at rest COG is undefined: no velocity direction, but the speed is zero
        beta = beta.where(sog > 0.05, 0.0)
        out["u_mps"] = sog * np.cos(beta)
        out["v_mps"] = sog * np.sin(beta)
    for c in list(out.columns):
        if c.endswith("_engine_rpm"):
            out[c.replace("_engine_rpm", "_shaft_rpm")] = out[c]
    for name in ("north_m", "east_m", "heading_deg", "u_mps", "v_mps"):
        if name not in out:
            out[name] = np.nan
            rep.notes.append(f"no source for {name}")


def detect(path: str | Path) -> str:
    """``nmea0183``, ``nmea2000``, ``signalk`` or ``log`` (our own Parquet/CSV)."""
    p = Path(path)
    if p.suffix in (".parquet",):
        return "log"
    head = p.read_text(errors="replace")[:4000].splitlines()
    head = [ln.strip() for ln in head if ln.strip()]
    if not head:
        raise LogError(f"{str(p)!r}: empty file")
    first = head[0]
    if first.startswith(("$", "!")):
        return "nmea0183"
    if first.startswith("{"):
        return "nmea2000" if '"pgn"' in first else "signalk"
    if ";" in first and first.split(";", 1)[0].isdigit():
        return "signalk"
    if first[:4].isdigit() and first.count(",") >= 6 and "T" in first[:20]:
        return "nmea2000"
    if p.suffix == ".csv":
        return "log"
    raise LogError(f"{str(p)!r}: format not recognised; expected NMEA 0183, NMEA 2000 "
                   "(canboat plain or analyzer JSON), Signal K (delta or raw log), or a CSV "
                   "with --mapping")


def import_log(path: str | Path, *, mapping: str | Path | None = None,
               fmt: str = "auto", rate_hz: float = 10.0,
               thrusters: tuple[str, ...] = ("port", "stbd")) -> tuple[Log, ReadReport]:
    """Reads any supported source into the log schema; returns the log and its read report."""
    p = Path(path)
    if not p.exists():
        raise LogError(f"{str(p)!r}: no such file")
    if mapping is not None:
        ev, rep = read_csv_mapped(p, mapping)
        return align(ev, rep, rate_hz=rate_hz), rep
    kind = detect(p) if fmt == "auto" else fmt
    if kind == "log":
        log = Log.read(p)
        return log, ReadReport(str(p), lines=len(log), used=len(log))
    reader = {"nmea0183": read_nmea0183, "nmea2000": read_nmea2000,
              "signalk": read_signalk}.get(kind)
    if reader is None:
        raise LogError(f"--format {kind!r}: expected auto, nmea0183, nmea2000 or signalk")
    ev, rep = reader(p, thrusters=thrusters)
    return align(ev, rep, rate_hz=rate_hz), rep
