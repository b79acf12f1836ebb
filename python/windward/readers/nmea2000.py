"""NMEA 2000 through nmea2000 (canboat's PGN database): canboat/Actisense plain text and
canboat analyzer JSON lines."""

from __future__ import annotations

import json
import logging
import math
from collections import Counter
from datetime import UTC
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
    _f,
)

# ----------------------------------------------------------------------------- NMEA 2000


def _n2k_instance(v: Any) -> int:
    if isinstance(v, str):
        return 1 if "starboard" in v.lower() else 0
    try:
        return int(v)
    except (TypeError, ValueError, OverflowError):
        return 0


def _analyzer_line(line: str) -> tuple[int, float, dict[str, tuple[Any, str | None]]]:
    obj = json.loads(line)
    if not isinstance(obj, dict) or not isinstance(obj.get("timestamp"), str):
        raise ValueError("not an analyzer record with a timestamp")
    pgn = obj["pgn"]
    if not isinstance(pgn, int) or isinstance(pgn, bool):
        raise ValueError(f"pgn {pgn!r} is not a number")
    fields = obj.get("fields", {})
    if not isinstance(fields, dict):
        raise ValueError("fields is not an object")
    return pgn, pd.Timestamp(obj["timestamp"]).timestamp(), _analyzer_fields(fields)


def read_nmea2000(path: str | Path, *, thrusters: tuple[str, ...] = ("port", "stbd"),
                  lines: list[Line] | None = None) -> tuple[Events, ReadReport]:
    """NMEA 2000: canboat's plain text frames (Actisense and canboat tools) decoded with the
    nmea2000 library, or canboat analyzer JSON lines (``{"pgn": .., "fields": {..}}``).

    Each line carries its own time; :func:`time_outliers` rejects the corrupt ones."""
    from nmea2000.decoder import NMEA2000Decoder

    # the decoder logs each PGN it lacks a definition for; the report counts them instead
    logging.getLogger("nmea2000").addHandler(logging.NullHandler())
    text = lines if lines is not None else _file_lines(path)
    rep = ReadReport(str(path), lines=len(text))
    ev = Events()
    dec = NMEA2000Decoder()
    frames: list[tuple[int, int, dict, float]] = []
    for i, line in text:
        if line.startswith("#"):
            rep.skip("comment", i)
            continue
        if line.startswith("{"):
            try:
                pgn, t, fields = _analyzer_line(line)
            except _LINE_ERRORS:
                rep.skip("broken JSON line", i)
                continue
        else:
            try:
                m = dec.decode(line)
                if m is None:
                    rep.skip("fast-packet part (assembled later) or unknown PGN", i)
                    continue
                pgn = int(m.PGN)
                ts = m.timestamp
                t = ts.replace(tzinfo=ts.tzinfo or UTC).timestamp() if ts else math.nan
                fields = {f.id: (f.value, f.unit_of_measurement) for f in m.fields}
            except Exception:  # noqa: BLE001 - the decoder raises several kinds
                rep.skip("truncated or malformed frame", i)
                continue
        if not math.isfinite(t):
            rep.skip("no time stamp", i)
            continue
        frames.append((i, pgn, fields, t))
    bad = _reject_times([(i, t) for i, _, _, t in frames], rep)
    unused: Counter = Counter()
    for i, pgn, fields, t in frames:
        if i in bad:
            continue
        if pgn not in N2K_PGNS:
            rep.skip("PGN not used", i)
            unused[pgn] += 1
        else:
            _use_line(rep, ev, i, lambda p=pgn, f=fields, t=t, i=i: _n2k_events(
                p, f, t, i, ev, thrusters))
    if unused:
        kinds = ", ".join(str(p) for p, _ in unused.most_common(8))
        more = f" and {len(unused) - 8} more" if len(unused) > 8 else ""
        rep.notes.append(f"PGNs not used: {kinds}{more}")
    return ev, rep


#: The PGNs windward reads: heading, rate of turn, rudder, engine, transmission, position,
#: COG/SOG, wind, current.
N2K_PGNS = frozenset({127250, 127251, 127245, 127488, 127493, 129025, 129026, 130306, 130577,
                      130578})


_ANALYZER = {  # canboat analyzer JSON names -> decoder ids; its angles are in degrees
    "Heading": "heading", "Deviation": "deviation", "Variation": "variation",
    "Reference": "reference", "Rate": "rate", "Position": "position", "Instance": "instance",
    "Speed": "speed", "Latitude": "latitude", "Longitude": "longitude", "COG": "cog",
    "SOG": "sog", "COG Reference": "cogReference", "Wind Speed": "windSpeed",
    "Wind Angle": "windAngle", "Transmission Gear": "transmissionGear",
    "Longitudinal Speed, Ground-referenced": "longitudinalSpeedGroundReferenced",
    "Transverse Speed, Ground-referenced": "transverseSpeedGroundReferenced",
}
_ANALYZER_DEG = {"heading", "deviation", "variation", "position", "cog", "windAngle", "rate"}


def _analyzer_fields(fields: dict[str, Any]) -> dict[str, tuple[Any, str | None]]:
    out = {}
    for k, v in fields.items():
        key = _ANALYZER.get(k, k)
        if key in _ANALYZER_DEG and isinstance(v, int | float) and not isinstance(v, bool):
            out[key] = (math.radians(v), "rad" if key != "rate" else "rad/s")
        else:
            out[key] = (v, None)
    return out


def _n2k_events(pgn: int, f: dict[str, tuple[Any, str | None]], t: float, i: int, ev: Events,
                thrusters: tuple[str, ...]) -> str | None:
    """The events of one decoded PGN; None when used, else the reason it is skipped."""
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
    elif pgn == 127488:
        n = _n2k_instance(val("instance"))
        if n < len(thrusters):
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
    elif pgn == 130578:
        # vessel speed components: the ground-referenced ones are surge and sway over ground
        ev.add(t, "u_mps", _f(val("longitudinalSpeedGroundReferenced")), i)
        ev.add(t, "v_mps", _f(val("transverseSpeedGroundReferenced")), i)
    elif pgn == 130577:
        ev.add(t, "ref_current_set_deg", deg(val("set")), i)
        ev.add(t, "ref_current_drift_mps", _f(val("drift")), i)
    else:
        return f"PGN {pgn} not used"
    return None

