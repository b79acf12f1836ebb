"""NMEA 0183 through pynmea2 (checksums checked): heading, position, speeds, rudder,
engines, wind; times from ZDA/RMC with the date, or by line order."""

from __future__ import annotations

from datetime import UTC, date, datetime, timedelta
from datetime import time as dt_time
from pathlib import Path
from typing import Any

import numpy as np

from windward.readers.base import (
    _LINE_ERRORS,
    _TIME_ONLY,
    KNOT_MPS,
    Events,
    Line,
    ReadReport,
    _file_lines,
    _reject_times,
    _use_line,
)

# ----------------------------------------------------------------------------- NMEA 0183

_EPOCH = date(1970, 1, 1)


def _time_of_day_s(ts: Any) -> float | None:
    if not isinstance(ts, dt_time):
        return None
    return ts.hour * 3600.0 + ts.minute * 60.0 + ts.second + ts.microsecond * 1e-6


def _absolute_times(stamps: list[tuple[float, date | None]]) -> tuple[list[float], bool]:
    """Unix times for (time of day, date or None) stamps in line order.

    A stamp without a date (GGA) takes the date of the dated stamps (RMC, ZDA) around it:
    the last one before it, or for stamps before the first date, that first date counted
    back over any midnight between. A time of day more than 12 h below the previous one is
    the next day (a log across UTC midnight), more than 12 h above it the day before.
    Returns the times and whether any date was known (without one, the day is 1970-01-01).
    """
    out: list[float] = []
    cur: date | None = None
    prov_day = 0  # day count before the first date is known
    pending: list[tuple[int, int]] = []  # (index, provisional day) awaiting a date
    last_tod: float | None = None
    for j, (tod, d) in enumerate(stamps):
        rolled = last_tod is not None and tod < last_tod - 43200.0
        unrolled = last_tod is not None and tod > last_tod + 43200.0
        last_tod = tod
        if d is not None:
            if cur is None:
                now_day = prov_day + (1 if rolled else 0)
                for jj, day_k in pending:
                    base = d - timedelta(days=now_day - day_k)
                    out[jj] = _unix(base, stamps[jj][0])
            cur = d
        elif cur is not None:
            if rolled:
                cur = cur + timedelta(days=1)
            elif unrolled:
                cur = cur - timedelta(days=1)
        else:
            prov_day += 1 if rolled else (-1 if unrolled else 0)
            pending.append((j, prov_day))
        day = cur if cur is not None else _EPOCH + timedelta(days=prov_day)
        out.append(_unix(day, tod))
    return out, cur is not None


def _unix(d: date, tod_s: float) -> float:
    return datetime(d.year, d.month, d.day, tzinfo=UTC).timestamp() + tod_s


def read_nmea0183(path: str | Path, *, line_interval_s: float = 0.1,
                  lines: list[Line] | None = None, times: list[float] | None = None,
                  thrusters: tuple[str, ...] = ("port", "stbd")
                  ) -> tuple[Events, ReadReport]:
    """NMEA 0183 sentences (HDT, HDG, HDM, RMC, GGA, VTG, VHW, VBW, RSA, RPM, ROT, MWV, MWD, ZDA).

    Time comes from RMC, GGA and ZDA (dates from RMC and ZDA, see :func:`_absolute_times`);
    the sentences between take their time from their neighbours (linear in line order). A
    log without any time sentence is timed by line order at ``line_interval_s``. ``lines``
    gives (line number, text) pairs instead of reading ``path``; ``times`` (e.g. from a
    Signal K raw log) then gives each of those lines its time.
    """
    import pynmea2

    src = str(path)
    text = lines if lines is not None else _file_lines(path)
    rep = ReadReport(src, lines=len(text))
    parsed: list[tuple[int, Any]] = []
    stamp_at: list[int] = []  # index into parsed of each time-bearing sentence
    stamp_val: list[tuple[float, date | None]] = []
    given: list[float] = []
    for k, (i, line) in enumerate(text):
        if line.startswith("#"):
            rep.skip("comment", i)
            continue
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
        except (pynmea2.ParseError, *_LINE_ERRORS):
            rep.skip("cannot be parsed (truncated?)", i)
            continue
        if times is not None:
            stamp_at.append(len(parsed))
            given.append(float(times[k]))
        else:
            tod, day = None, None
            try:
                kind = msg.sentence_type
                if kind in ("ZDA", "RMC", "GGA"):
                    tod = _time_of_day_s(msg.timestamp)
                if kind == "ZDA" and tod is not None:
                    day = date(int(msg.year), int(msg.month), int(msg.day))
                elif kind == "RMC" and tod is not None:
                    day = msg.datestamp
                if not isinstance(day, date):
                    day = None  # a corrupt date field: timed by its neighbours' date
            except _LINE_ERRORS:
                if tod is None:
                    rep.skip("time field cannot be read", i)
                    continue
                day = None
            if tod is not None:
                stamp_at.append(len(parsed))
                stamp_val.append((tod, day))
        parsed.append((i, msg))
    if times is None and stamp_val:
        given, dated = _absolute_times(stamp_val)
        if not dated:
            rep.notes.append("no date in the log (RMC or ZDA): times are of 1970-01-01")
    # a corrupt stamp costs its own line: reject it before the others are timed from it
    bad = _reject_times([(parsed[j][0], t) for j, t in zip(stamp_at, given, strict=True)], rep)
    keep = [k for k, (i, _) in enumerate(parsed) if i not in bad]
    kept_stamp = {j: t for j, t in zip(stamp_at, given, strict=True) if parsed[j][0] not in bad}
    parsed = [parsed[k] for k in keep]
    new_index = {old: new for new, old in enumerate(keep)}
    stamp = {new_index[j]: t for j, t in kept_stamp.items()}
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
        _use_line(rep, ev, i, lambda m=msg, t=float(t), i=i: _nmea_events(m, t, i, ev,
                                                                             thrusters))
    return ev, rep


def _f(x: Any) -> float | None:
    """A number from a sentence's field; None when the field is empty or not a number."""
    try:
        return None if x in (None, "") else float(x)
    except (TypeError, ValueError):
        return None


def _nmea_events(msg: Any, t: float, i: int, ev: Events,
                 thrusters: tuple[str, ...]) -> str | None:
    """The events of one sentence; None when used, else the reason it is skipped."""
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
            return "RMC not valid (status V)"
        ev.add(t, "lat_deg", msg.latitude if msg.lat else None, i)
        ev.add(t, "lon_deg", msg.longitude if msg.lon else None, i)
        sog, cog = _f(msg.spd_over_grnd), _f(msg.true_course)
        ev.add(t, "sog_mps", None if sog is None else sog * KNOT_MPS, i)
        ev.add(t, "cog_deg", cog, i)
        var = _f(getattr(msg, "mag_variation", None))
        if var is not None and msg.mag_var_dir in ("E", "W"):
            ev.add(t, "variation_deg", var if msg.mag_var_dir == "E" else -var, i)
    elif k == "GGA":
        if not msg.lat:
            return _TIME_ONLY  # no fix: the sentence still times its neighbours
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
    elif k == "VBW":
        # dual ground/water speed: the ground-referenced body components (longitudinal
        # ahead, transverse to starboard), the velocity over ground without SOG/COG
        if getattr(msg, "data_validity_grnd_spd", "V") != "A":
            return "VBW ground speed not valid (status V)"
        lon, tr = _f(msg.lon_grnd_spd), _f(msg.trans_grnd_spd)
        ev.add(t, "u_mps", None if lon is None else lon * KNOT_MPS, i)
        ev.add(t, "v_mps", None if tr is None else tr * KNOT_MPS, i)
    elif k == "RSA":
        stb, port = _f(msg.rsa_starboard), _f(msg.rsa_port)
        if stb is not None:
            for tid in thrusters:  # one rudder sensor: the drives steer together
                ev.add(t, f"{tid}_steering_deg", stb, i)
        if port is not None and len(thrusters) > 1:
            ev.add(t, f"{thrusters[0]}_steering_deg", port, i)
    elif k == "RPM":
        if msg.source != "E":
            return "RPM of a shaft, not an engine"
        n = int(_f(msg.engine_no) or 0)
        tid = thrusters[n - 1] if 1 <= n <= len(thrusters) else thrusters[0]
        ev.add(t, f"{tid}_engine_rpm", _f(msg.speed), i)
    elif k == "ROT":
        rot = _f(msg.rate_of_turn)
        ev.add(t, "r_dps", None if rot is None else rot / 60.0, i)
    elif k == "MWV":
        unit = speed_unit.get(msg.wind_speed_units)
        if unit is None:
            return "unit mismatch (MWV speed unit)"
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
    elif k == "ZDA":
        return _TIME_ONLY
    else:
        return f"sentence {k} not used"
    return None

