"""Readers for real boats' logs: NMEA 0183, NMEA 2000, Signal K, and CSV through a mapping.

Every reader turns its source into timestamped signal events; :func:`align` puts them on one
time base in the log schema (docs/log-format.md): heading (true, or magnetic plus variation),
position (lat/lon to local NED around the first fix), surge and sway from SOG/COG and heading
when no speed log gives them, rudder and engine signals per thruster, and reference wind and
current in ``ref_*`` columns (estimators never read them). Parsing is delegated to well-kept
libraries: pynmea2 for NMEA 0183, nmea2000 (canboat's PGN database) for NMEA 2000.

Every line of a source is either used or counted as skipped with its reason in the
:class:`ReadReport` (bad checksum, truncated, unknown sentence, a field that cannot be read,
a time stamp out of line with its neighbours, a PGN not used, ...): a broken line never stops
the import, and the valid lines around it are kept. The time base is robust (docs/readers.md):
a short run of stamps that jumps away from its neighbours and back is rejected line by line,
a stamp behind the time already reached is dropped, and the grid covers only the stretches
that have data, so one corrupt stamp costs one line, never the log or the memory.
"""

from __future__ import annotations

import json
import logging
import math
import re
import tomllib
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, timedelta
from datetime import time as dt_time
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from windward.errors import LogError
from windward.log import Log, is_log_file
from windward.readers.geo import (
    EARTH_RADIUS_M as EARTH_RADIUS_M,  # re-exported: the readers' constant
)
from windward.readers.geo import (
    body_from_ned_mps,
    body_from_sog_cog_mps,
    ned_from_latlon_m,
    true_heading,
)
from windward.textfile import decode, read_bytes, read_text

KNOT_MPS = 1852.0 / 3600.0

#: A stamp this far (s) out of line with its neighbours is a corrupt stamp, not a gap.
TIME_TOLERANCE_S = 1.0
#: A stretch without any data longer than this (s) is left out of the time base.
GRID_GAP_S = 30.0
#: The time base's rate must lie in (0, MAX_RATE_HZ].
MAX_RATE_HZ = 100.0

# the exceptions a parser or a field conversion raises on a malformed line
_LINE_ERRORS = (ValueError, TypeError, AttributeError, KeyError, IndexError, OverflowError,
                ArithmeticError, LookupError, RecursionError)


@dataclass
class ReadReport:
    """What a reader made of its source: lines read, used, and skipped by reason.

    Every non-empty line is counted once: ``lines == used + sum(skipped.values())``.
    """

    source: str
    lines: int = 0
    used: int = 0
    skipped: Counter = field(default_factory=Counter)
    examples: dict[str, int] = field(default_factory=dict)  # reason -> first line number
    notes: list[str] = field(default_factory=list)

    def skip(self, reason: str, line_no: int) -> None:
        self.skipped[reason] += 1
        if reason not in self.examples or line_no < self.examples[reason]:
            self.examples[reason] = line_no

    def merge(self, other: ReadReport) -> None:
        """Adds another report of lines of the same source (e.g. a raw log's NMEA lines)."""
        self.used += other.used
        for reason, n in other.skipped.items():
            self.skipped[reason] += n
            line = other.examples[reason]
            self.examples[reason] = min(self.examples.get(reason, line), line)
        self.notes += [n for n in other.notes if n not in self.notes]

    def summary(self) -> str:
        parts = [f"{self.source}: {self.lines} lines, {self.used} used"]
        for r, n in sorted(self.skipped.items()):
            parts.append(f"{n} skipped ({r}, first at line {self.examples[r]})")
        return "; ".join(parts) + ("" if not self.notes else " | " + " | ".join(self.notes))


@dataclass
class Events:
    """Signal events: (time_s, signal, value, line number)."""

    rows: list[tuple[float, str, float, int]] = field(default_factory=list)

    def add(self, t: float, signal: str, value: Any, line_no: int) -> None:
        if value is None:
            return
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError(f"{signal}: {value!r} is not a number")
        v = float(value)
        if math.isfinite(v) and math.isfinite(t):
            self.rows.append((t, signal, v, line_no))

    def drop_lines(self, lines: set[int]) -> None:
        if lines:
            self.rows = [r for r in self.rows if r[3] not in lines]


Line = tuple[int, str]  # (line number in the source, stripped text)


def source_lines(text: str) -> list[Line]:
    """The non-empty lines of a text with their numbers in the file.

    Only ``\\n`` ends a line (``\\r`` before it is dropped), so a form feed or a stray
    carriage return inside a line never shifts the numbers an editor shows; a file whose
    lines end in a lone ``\\r`` (old Mac) has those as its ends.
    """
    lone_cr = text.count("\r") - text.count("\r\n")
    if lone_cr > text.count("\n"):  # old Mac endings: a lone CR ends each line
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    out = []
    for i, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip()
        if line:
            out.append((i, line))
    return out


def _file_lines(path: str | Path) -> list[Line]:
    return source_lines(read_text(path, "log", LogError, strict=False))


_TIME_ONLY = "time only"  # a line that carries only time (ZDA): used, no signal


def _use_line(rep: ReadReport, ev: Events, i: int, fn: Callable[[], str | None]) -> bool:
    """Runs one line's event function; counts the line as used or skipped by reason.

    ``fn`` returns None when it used the line, a reason when it skips it; a malformed field
    (any conversion error) skips the line with its partial events taken back.
    """
    mark = len(ev.rows)
    try:
        reason = fn()
    except _LINE_ERRORS:
        del ev.rows[mark:]
        reason = "a field cannot be read"
    if reason is None and len(ev.rows) == mark:
        reason = "no usable value"
    if reason is None or reason == _TIME_ONLY:
        rep.used += 1
        return True
    rep.skip(reason, i)
    return False


def time_outliers(t: np.ndarray, tol_s: float = TIME_TOLERANCE_S) -> np.ndarray:
    """Why each stamp (in line order) is rejected, or "" when it is kept.

    The stamps are cut into runs where they jump by more than ``tol_s`` either way (within a
    run, jitter below ``tol_s`` is kept). Of the runs, the chain that holds the most stamps
    with time going forward (each run starting no more than ``tol_s`` before the end of the
    one before it) is the log's time; a forward jump between runs is a gap and is kept
    (:func:`align` leaves it out of the time base). A run off that chain is rejected line by
    line: "time going backwards" when it starts behind the time the chain had reached, else
    "time out of line with its neighbours" (a corrupt stamp ahead). So one bad stamp, or a
    short stretch of them, costs its own lines, never the rest of the log.
    """
    t = np.asarray(t, dtype=float)
    n = len(t)
    reason = np.full(n, "", dtype=object)
    if n == 0:
        return reason
    cuts = np.flatnonzero(np.abs(np.diff(t)) > tol_s) + 1
    if len(cuts) == 0:
        return reason
    starts = np.r_[0, cuts]
    ends = np.r_[cuts, n]
    lo = np.minimum.reduceat(t, starts)
    hi = np.maximum.reduceat(t, starts)
    on_chain = _heaviest_chain(lo, hi, ends - starts, tol_s)
    reached = -np.inf
    for j in range(len(starts)):
        if on_chain[j]:
            reached = max(reached, hi[j])
            continue
        why = "time going backwards" if lo[j] < reached - tol_s else \
            "time out of line with its neighbours"
        reason[starts[j]:ends[j]] = why
    return reason


def _heaviest_chain(lo: np.ndarray, hi: np.ndarray, weight: np.ndarray, tol_s: float
                    ) -> np.ndarray:
    """Which runs form the heaviest chain in order with ``lo[next] >= hi[prev] - tol_s``
    (a weighted longest non-decreasing subsequence). Of chains equally heavy, the one whose
    links overlap least in time wins: a run ahead of its neighbours never ties with the
    neighbour it displaced. Exact in O(m^2) (vectorised) up to 4096 runs; beyond, O(m log m)
    with a Fenwick tree of prefix maxima, ties broken by the earlier end."""
    m = len(lo)
    if m > 4096:
        return _heaviest_chain_fast(lo, hi, weight, tol_s)
    count = np.zeros(m)
    overlap = np.zeros(m)
    prev = np.full(m, -1, dtype=np.int64)
    for j in range(m):
        cand = np.flatnonzero(hi[:j] <= lo[j] + tol_s)
        count[j], overlap[j] = weight[j], 0.0
        if len(cand):
            c = count[cand]
            best = cand[c == c.max()]
            o = overlap[best] + np.maximum(hi[best] - lo[j], 0.0)
            k = int(np.argmin(o))
            count[j] += c.max()
            overlap[j] = o[k]
            prev[j] = best[k]
    top = np.flatnonzero(count == count.max())
    j = int(top[np.argmin(overlap[top])])
    on = np.zeros(m, dtype=bool)
    while j >= 0:
        on[j] = True
        j = int(prev[j])
    return on


def _heaviest_chain_fast(lo: np.ndarray, hi: np.ndarray, weight: np.ndarray, tol_s: float
                         ) -> np.ndarray:
    """:func:`_heaviest_chain` for many runs: O(m log m) with a Fenwick tree of prefix
    maxima over the runs' ends; of predecessors equally heavy, the one that ends earliest."""
    m = len(lo)
    keys = np.unique(hi)
    size = len(keys)
    tree_w = np.zeros(size + 1)
    tree_j = np.full(size + 1, -1, dtype=np.int64)
    best_w = np.zeros(m)
    prev = np.full(m, -1, dtype=np.int64)
    for j in range(m):
        q = int(np.searchsorted(keys, lo[j] + tol_s, side="right"))  # ends <= lo + tol
        w, arg = 0.0, -1
        while q > 0:  # the heaviest predecessor; of equal ones, the one ending earliest
            cand = tree_j[q]
            if tree_w[q] > w or (cand >= 0 and tree_w[q] == w and arg >= 0
                                 and hi[cand] < hi[arg]):
                w, arg = tree_w[q], cand
            q -= q & -q
        best_w[j] = w + weight[j]
        prev[j] = arg
        r = int(np.searchsorted(keys, hi[j])) + 1
        while r <= size:
            if best_w[j] > tree_w[r] or (best_w[j] == tree_w[r] and hi[j] < hi[tree_j[r]]):
                tree_w[r], tree_j[r] = best_w[j], j
            r += r & -r
    on = np.zeros(m, dtype=bool)
    j = int(np.argmax(best_w))
    while j >= 0:
        on[j] = True
        j = int(prev[j])
    return on


def _reject_times(stamps: list[tuple[int, float]], rep: ReadReport) -> set[int]:
    """Line numbers whose stamp :func:`time_outliers` rejects, counted in the report."""
    if not stamps:
        return set()
    lines = np.array([s[0] for s in stamps])
    reasons = time_outliers(np.array([s[1] for s in stamps]))
    bad = set()
    for k in np.flatnonzero(reasons != ""):
        rep.skip(str(reasons[k]), int(lines[k]))
        bad.add(int(lines[k]))
    return bad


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
    """NMEA 0183 sentences (HDT, HDG, HDM, RMC, GGA, VTG, VHW, RSA, RPM, ROT, MWV, MWD, ZDA).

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
N2K_PGNS = frozenset({127250, 127251, 127245, 127488, 127493, 129025, 129026, 130306, 130577})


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
    elif pgn == 130577:
        ev.add(t, "ref_current_set_deg", deg(val("set")), i)
        ev.add(t, "ref_current_drift_mps", _f(val("drift")), i)
    else:
        return f"PGN {pgn} not used"
    return None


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


# ----------------------------------------------------------------------------- CSV mapping


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class ColumnMap(_Strict):
    """One signal: its CSV column, unit and sign."""

    column: str
    unit: Literal["deg", "rad", "mps", "kn", "kmh", "pct", "ratio", "rpm", "hz", "s", "m",
                  "dps", "radps", "iso", "none"] = "none"
    sign: Literal[1, -1] = 1


class TimeMap(_Strict):
    """The time of a row: one column in seconds (``unit = "s"``) or ISO 8601 strings
    (``unit = "iso"``; ``timezone`` for strings without one, an IANA name such as
    ``"Europe/Oslo"``, UTC when not given), or a ROS header's whole seconds and nanoseconds
    (``sec`` and ``nanosec``: exact, whatever the strings of an export make of them)."""

    column: str | None = None
    unit: Literal["s", "iso"] = "s"
    timezone: str | None = None
    sec: str | None = None
    nanosec: str | None = None

    @model_validator(mode="after")
    def _one_source(self) -> TimeMap:
        if (self.column is None) == (self.sec is None):
            raise ValueError("give either column (with unit s or iso) or sec and nanosec")
        if self.sec is not None and self.nanosec is None:
            raise ValueError("sec needs nanosec (the header's fraction of a second)")
        if self.timezone is not None:
            if self.unit != "iso" or self.column is None:
                raise ValueError(f"timezone {self.timezone!r}: only for unit = \"iso\"")
            from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

            try:
                ZoneInfo(self.timezone)
            except (ZoneInfoNotFoundError, ValueError):
                raise ValueError(f"timezone {self.timezone!r} is not a known time zone; "
                                 "expected an IANA name such as Europe/Oslo or UTC") from None
        return self

    def columns(self) -> list[str]:
        return [c for c in (self.column, self.sec, self.nanosec) if c is not None]


class QuaternionMap(_Strict):
    """The heading from an orientation quaternion's columns. ``frame = "enu"``: ROS's
    convention (REP 103: x east, y north, z up; body x forward, y left), the yaw counted
    anticlockwise from east; ``"ned"``: x north, y east, z down (body forward, starboard,
    down), the yaw is the heading."""

    x: str
    y: str
    z: str
    w: str
    frame: Literal["enu", "ned"] = "enu"

    def columns(self) -> list[str]:
        return [self.x, self.y, self.z, self.w]


#: The signals a CSV mapping may name (besides a thruster's helm signals and ref_* columns).
MAPPED_SIGNALS = frozenset({
    "north_m", "east_m", "heading_deg", "heading_true_deg", "heading_mag_deg", "deviation_deg",
    "variation_deg", "u_mps", "v_mps", "r_dps", "lat_deg", "lon_deg", "sog_mps", "cog_deg",
    "stw_mps", "stw_u_mps", "stw_v_mps", "velocity_north_mps", "velocity_east_mps",
    "demand_x_n", "demand_y_n", "demand_n_nm"})
_THRUSTER_SIGNAL = re.compile(
    r"^[A-Za-z0-9-]+_(throttle_pct|gear|shaft_rpm|engine_rpm|steering_deg|azimuth_deg)$")


class CsvMapping(_Strict):
    """A mapping file: which CSV column is which log signal (``[signals.<name>]`` tables).

    Signal names are the log schema's (``heading_deg``, ``u_mps``, ``port_throttle_pct``, ...)
    plus ``lat_deg``, ``lon_deg``, ``sog_mps``, ``cog_deg``, ``heading_mag_deg``,
    ``variation_deg``, ``velocity_north_mps``/``velocity_east_mps`` (the velocity over
    ground as NED components); ``time`` says where the time is (:class:`TimeMap`);
    ``orientation`` gives the heading from a quaternion (:class:`QuaternionMap`).
    """

    time: TimeMap
    signals: dict[str, ColumnMap] = Field(default_factory=dict)
    orientation: QuaternionMap | None = None

    @model_validator(mode="after")
    def _known_signals(self) -> CsvMapping:
        for name in self.signals:
            if name not in MAPPED_SIGNALS and not _THRUSTER_SIGNAL.match(name) \
                    and not name.startswith(("ref_", "aux_")):
                import difflib

                near = difflib.get_close_matches(name, sorted(MAPPED_SIGNALS), n=1)
                raise ValueError(
                    f"signals.{name}: not a log signal"
                    + (f" (did you mean {near[0]}?)" if near else "")
                    + "; expected one of " + ", ".join(sorted(MAPPED_SIGNALS))
                    + ", <thruster>_throttle_pct/_gear/_shaft_rpm/_steering_deg/_azimuth_deg"
                    ", ref_* or aux_* (kept as it is: a mode, a joystick's state)")
        return self


_FACTOR = {"deg": 1.0, "rad": 180.0 / math.pi, "mps": 1.0, "kn": KNOT_MPS, "kmh": 1 / 3.6,
           "pct": 1.0, "ratio": 100.0, "rpm": 1.0, "hz": 60.0, "s": 1.0, "m": 1.0,
           "dps": 1.0, "radps": 180.0 / math.pi, "none": 1.0}
_UNIT_KIND = {"_deg": ("deg", "rad"), "_mps": ("mps", "kn", "kmh"), "_pct": ("pct", "ratio"),
              "_rpm": ("rpm", "hz"), "_dps": ("dps", "radps"), "_m": ("m",)}


class FolderMapping(_Strict):
    """A mapping for a folder of one CSV per topic (the ``ros2 bag`` CSV export and similar):
    ``[files."<name>.csv"]`` tables, each a :class:`CsvMapping` of its own file. Every file
    keeps its own rate; the events of all of them go onto one time base."""

    files: dict[str, CsvMapping] = Field(min_length=1)


class BagMapping(_Strict):
    """A mapping for a ROS bag (ROS 2: its folder with ``metadata.yaml``, SQLite or MCAP
    storage; ROS 1: a ``.bag``): ``[topics."/<topic>"]`` tables, each a :class:`CsvMapping`
    whose columns are the message's fields by dotted path (``header.stamp.sec``,
    ``twist.linear.x``, ``orientation.w``; array elements as ``data.0``), plus
    ``bag.timestamp_s``, the time the bag recorded the message (for messages without a
    header)."""

    topics: dict[str, CsvMapping] = Field(min_length=1)


def load_mapping(path: str | Path) -> CsvMapping | FolderMapping | BagMapping | Any:
    """A mapping file (TOML), validated: one CSV's (``time`` and ``[signals]``) or a topic
    folder's (``[files."<name>"]``); raises :class:`LogError` naming the bad field."""
    from windward.config import _format_error

    p = Path(path)
    text = read_text(p, "mapping", LogError)
    try:
        data = tomllib.loads(text)
        if "files" in data:
            return FolderMapping.model_validate(data)
        if "topics" in data:
            return BagMapping.model_validate(data)
        if "ardupilot" in data:
            from windward.readers.ardupilot import ArduPilotMapping

            if set(data) != {"ardupilot"}:
                raise LogError(f"mapping {str(p)!r}: an [ardupilot] mapping has nothing else "
                               f"(it has {sorted(set(data) - {'ardupilot'})})")
            return ArduPilotMapping.model_validate(data["ardupilot"])
        return CsvMapping.model_validate(data)
    except tomllib.TOMLDecodeError as e:
        raise LogError(f"mapping {str(p)!r}: not valid TOML ({e})") from None
    except ValidationError as e:
        raise LogError(_format_error(e, f"mapping {str(p)!r}")) from None


def read_csv_mapped(path: str | Path, mapping: CsvMapping | str | Path
                    ) -> tuple[Events, ReadReport]:
    """A CSV from another source, through a mapping; a row whose time cannot be read, or is
    out of line with its neighbours, is skipped and counted (line numbers count the header)."""
    import io

    m = mapping if isinstance(mapping, CsvMapping) else load_mapping(mapping)
    if not isinstance(m, CsvMapping):
        kind = "files" if isinstance(m, FolderMapping) else "topics"
        raise LogError(f"mapping: names {kind} but {str(path)!r} is one CSV; expected a "
                       "mapping with time and [signals] for it")
    text = decode(read_bytes(path, "log", LogError), strict=False)
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LogError(f"log {str(path)!r}: not a readable CSV ({first}); expected a header "
                       "line and comma-separated rows") from None
    return frame_events(frame, m, str(path), first_line=2)  # the header is line 1


def frame_events(frame: pd.DataFrame, m: CsvMapping, source: str, first_line: int = 1
                 ) -> tuple[Events, ReadReport]:
    """The events of one table through a mapping (a CSV's rows, a bag topic's messages);
    row k is line ``first_line + k`` of ``source``."""
    path = source
    rep = ReadReport(source, lines=len(frame))
    wanted = m.time.columns() + [c.column for c in m.signals.values()] + (
        m.orientation.columns() if m.orientation is not None else [])
    missing = [c for c in wanted if c not in frame.columns]
    if missing:
        raise LogError(f"mapping: columns {missing} are not in {str(path)!r} (it has "
                       f"{list(frame.columns)[:20]}); expected the CSV's own column names")
    for name, c in m.signals.items():
        kinds = next((v for k, v in _UNIT_KIND.items() if name.endswith(k)), None)
        if kinds is not None and c.unit not in kinds:
            raise LogError(f"mapping: signals.{name}.unit is {c.unit!r}; expected one of "
                           f"{list(kinds)} for a {name.rsplit('_', 1)[1]} signal")
    tt = _row_times(frame, m.time)
    line_no = np.arange(len(frame)) + first_line
    bad_time = ~np.isfinite(tt)
    for k in np.flatnonzero(bad_time):
        rep.skip("time cannot be read", int(line_no[k]))
    ok = np.flatnonzero(~bad_time)
    reasons = time_outliers(tt[ok])
    for k in np.flatnonzero(reasons != ""):
        rep.skip(str(reasons[k]), int(line_no[ok[k]]))
    bad_time[ok[reasons != ""]] = True
    ev = Events()
    for name, c in m.signals.items():
        vals = pd.to_numeric(frame[c.column], errors="coerce").to_numpy(dtype=float)
        vals = vals * _FACTOR[c.unit] * c.sign
        for k in np.flatnonzero(np.isfinite(vals) & ~bad_time):
            ev.rows.append((float(tt[k]), name, float(vals[k]), int(line_no[k])))
    if m.orientation is not None:
        q = [pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
             for c in m.orientation.columns()]
        hd = heading_from_quaternion_deg(*q, frame=m.orientation.frame)
        for k in np.flatnonzero(np.isfinite(hd) & ~bad_time):
            ev.rows.append((float(tt[k]), "heading_deg", float(hd[k]), int(line_no[k])))
    rep.used = int((~bad_time).sum())
    return ev, rep


def _row_times(frame: pd.DataFrame, tm: TimeMap) -> np.ndarray:
    """Unix seconds of each row (NaN where unreadable), as the time map says."""
    if tm.sec is not None:
        sec = pd.to_numeric(frame[tm.sec], errors="coerce").to_numpy(dtype=float)
        ns = pd.to_numeric(frame[tm.nanosec], errors="coerce").to_numpy(dtype=float)
        ns = np.where((ns >= 0) & (ns < 1e9), ns, np.nan)  # a fraction of a second, or bad
        return sec + 1e-9 * ns
    col = frame[tm.column]
    if tm.unit != "iso":
        return pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
    t = pd.to_datetime(col, errors="coerce", format="mixed", utc=tm.timezone is None)
    if tm.timezone is not None:
        if getattr(t.dt, "tz", None) is None:  # local strings without a zone: that zone's
            t = t.dt.tz_localize(tm.timezone, ambiguous="NaT", nonexistent="NaT")
        t = t.dt.tz_convert("UTC")
    return (t - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(dtype=float)


def heading_from_quaternion_deg(x: Any, y: Any, z: Any, w: Any, *, frame: str = "enu"
                                ) -> np.ndarray:
    """Compass heading (deg, [0, 360)) of an orientation quaternion: its yaw (the z-y-x
    Euler angle, ``atan2(2(wz + xy), 1 - 2(y^2 + z^2))``), which in NED is the heading and in
    ENU (ROS, REP 103) is counted anticlockwise from east, so the heading is 90 deg - yaw."""
    x, y, z, w = (np.asarray(a, dtype=float) for a in (x, y, z, w))
    yaw = np.degrees(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return ((90.0 - yaw) if frame == "enu" else yaw) % 360.0


#: Elements of an array field taken as columns (``data.0`` ...); longer arrays are left out
MAX_ARRAY_FIELDS = 16


def message_fields(msg: Any, prefix: str = "") -> dict[str, float]:
    """A deserialised ROS message's numeric fields by dotted path, nested messages
    flattened, short arrays by index (constants and strings left out)."""
    out: dict[str, float] = {}
    for name in getattr(msg, "__dataclass_fields__", {}):
        if name.startswith("__") or name.isupper():
            continue
        v = getattr(msg, name)
        key = prefix + name
        if isinstance(v, bool | int | float | np.integer | np.floating):
            out[key] = float(v)
        elif hasattr(v, "__dataclass_fields__"):
            out.update(message_fields(v, key + "."))
        elif isinstance(v, np.ndarray | list | tuple) and 0 < len(v) <= MAX_ARRAY_FIELDS:
            for i, x in enumerate(v):
                if isinstance(x, bool | int | float | np.integer | np.floating):
                    out[f"{key}.{i}"] = float(x)
    return out


def read_rosbag(path: str | Path, mapping: BagMapping) -> tuple[Events, ReadReport]:
    """A ROS bag through a :class:`BagMapping` (rosbags reads ROS 1 and ROS 2 bags, SQLite
    and MCAP, with the message definitions the bag carries or the standard ROS 2 ones):
    each mapped topic's messages become a table of their fields, read as
    :func:`frame_events` reads a CSV; message k of a topic is its line k + 1."""
    from rosbags.highlevel import AnyReader

    p = Path(path)
    rep = ReadReport(str(p))
    ev = Events()
    try:
        reader_cm = AnyReader([p])
        reader = reader_cm.__enter__()
    except Exception as e:  # noqa: BLE001 - rosbags raises its own kinds; one line for all
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LogError(f"log {str(p)!r}: not a readable ROS bag ({first}); expected a ROS 2 "
                       "bag folder (metadata.yaml) or a ROS 1 .bag") from None
    try:
        have = sorted({c.topic for c in reader.connections})
        missing = [t for t in mapping.topics if t not in have]
        if missing:
            raise LogError(f"mapping: topics {missing} are not in {str(p)!r} (it has "
                           f"{have[:20]}); expected the bag's topic names")
        rows: dict[str, list[dict[str, float]]] = {t: [] for t in mapping.topics}
        bad: dict[str, int] = {}
        conns = [c for c in reader.connections if c.topic in mapping.topics]
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            try:
                d = message_fields(reader.deserialize(raw, conn.msgtype))
            except Exception:  # noqa: BLE001 - a message that does not decode is counted
                bad[conn.topic] = bad.get(conn.topic, 0) + 1
                d = {}
            d["bag.timestamp_s"] = stamp_ns * 1e-9
            rows[conn.topic].append(d)
    finally:
        reader_cm.__exit__(None, None, None)
    for topic, m in mapping.topics.items():
        frame = pd.DataFrame(rows[topic])
        for c in m.time.columns() + [c.column for c in m.signals.values()] + (
                m.orientation.columns() if m.orientation is not None else []):
            if c not in frame.columns and len(frame):
                raise LogError(f"mapping: topics.{topic!r} has no field {c!r} (its fields: "
                               f"{[k for k in frame.columns][:20]}); expected a dotted "
                               "field path such as header.stamp.sec")
        if len(frame) == 0:
            rep.notes.append(f"{topic}: no messages")
            continue
        e, r = frame_events(frame, m, topic)
        ev.rows += e.rows
        rep.lines += r.lines
        rep.used += r.used
        for reason, n in r.skipped.items():
            key = f"{topic}: {reason}"
            rep.skipped[key] += n
            rep.examples[key] = r.examples[reason]
        if topic in bad:
            rep.notes.append(f"{topic}: {bad[topic]} messages did not decode")
    return ev, rep


def is_rosbag(path: str | Path) -> bool:
    """A ROS 2 bag folder (``metadata.yaml``) or a ROS 1 ``.bag`` file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or \
        (p.is_file() and p.suffix.lower() == ".bag")


def read_folder_mapped(path: str | Path, mapping: FolderMapping) -> tuple[Events, ReadReport]:
    """A folder of per-topic CSVs through a :class:`FolderMapping`: each file read as
    :func:`read_csv_mapped` reads one, its events merged; the report counts every file's
    lines, its skips named by file."""
    folder = Path(path)
    rep = ReadReport(str(folder))
    ev = Events()
    for name, m in mapping.files.items():
        f = folder / name
        if not f.is_file():
            have = sorted(p.name for p in folder.iterdir() if p.suffix.lower() == ".csv")
            raise LogError(f"mapping: files.{name!r} is not in {str(folder)!r} (it has "
                           f"{have[:20]}); expected the export's file names")
        e, r = read_csv_mapped(f, m)
        ev.rows += e.rows
        rep.lines += r.lines
        rep.used += r.used
        for reason, n in r.skipped.items():
            key = f"{name}: {reason}"
            rep.skipped[key] += n
            rep.examples[key] = r.examples[reason]
        rep.notes += [f"{name}: {n}" for n in r.notes]
    return ev, rep


# ----------------------------------------------------------------------------- alignment


def check_rate(rate_hz: Any, field_name: str = "--rate") -> float:
    """A time-base rate, checked: a finite number in (0, MAX_RATE_HZ] Hz."""
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        r = math.nan
    if not (math.isfinite(r) and 0.0 < r <= MAX_RATE_HZ):
        raise LogError(f"{field_name}: {rate_hz!r} is not usable; expected a rate in "
                       f"(0, {MAX_RATE_HZ:g}] Hz")
    return r


def _grid(times: np.ndarray, rate_hz: float, gap_s: float) -> np.ndarray:
    """The time base: ``rate_hz`` over each stretch of data, stretches cut where no event
    arrives for more than ``gap_s``. Never longer than the data justify: at most
    ``gap_s * rate_hz + 1`` rows per distinct event time."""
    u = np.unique(times)
    cut = np.flatnonzero(np.diff(u) > gap_s) + 1
    parts = []
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(u)], strict=True):
        t0, t1 = u[a], u[b - 1]
        # up to and including the last event (a span of 485.8 s at 10 Hz is 4 859 rows,
        # however its floating-point product rounds)
        n = int(math.ceil((t1 - t0) * rate_hz - 1e-6)) + 1
        parts.append(t0 + np.arange(n) / rate_hz)
    return np.concatenate(parts)


def align(ev: Events, rep: ReadReport, *, rate_hz: float = 10.0, max_hold_s: float = 2.0
          ) -> Log:
    """Puts the events on one time base (``rate_hz``) in the log schema.

    Each signal holds its last value for up to ``max_hold_s`` (a slower sensor), then is NaN;
    an ``aux_*`` signal (a mode, a joystick's state) holds until its next value.
    Stretches of more than ``GRID_GAP_S`` without any data are left out: ``time_s`` jumps
    over them (the estimators restart their motion states after a gap). Heading is the true
    heading, or the magnetic heading plus deviation and variation; surge and sway come from
    SOG and COG relative to the heading when no speed log gives them; position is NED metres
    around the first fix.
    """
    rate_hz = check_rate(rate_hz, "rate_hz")
    if not ev.rows:
        raise LogError(f"{rep.source}: no usable data ({rep.summary()})")
    df = pd.DataFrame(ev.rows, columns=["t", "signal", "value", "line"])
    df = df[np.isfinite(df["t"])]
    t_ev = df["t"].to_numpy()
    grid = _grid(t_ev, rate_hz, max(GRID_GAP_S, 2.0 * max_hold_s))
    n = len(grid)
    t0 = float(grid[0])
    span = float(t_ev.max() - t0)
    if n < span * rate_hz - 1e-6:
        rep.notes.append(f"{span - (n - 1) / rate_hz:.0f} s without data left out of the "
                         f"time base (gaps over {GRID_GAP_S:g} s)")
    out = pd.DataFrame({"time_s": grid - t0})
    for sig, g in df.groupby("signal", sort=True):
        g = g.sort_values("t", kind="stable")
        ts, vs = g["t"].to_numpy(), g["value"].to_numpy()
        # within a microsecond is at the same time: Unix seconds near 1.7e9 carry 2.4e-7 s
        # of rounding, and a stamp in ns turned to seconds lands either side of the grid
        k = np.searchsorted(ts, grid + 1e-6, side="right") - 1
        ok = k >= 0
        vals = np.full(n, np.nan)
        vals[ok] = vs[k[ok]]
        age = np.where(ok, grid - ts[np.clip(k, 0, None)], np.inf)
        if not str(sig).startswith("aux_"):  # a mode is a state: it holds until it changes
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
        var = col("variation_deg")
        if not var.notna().any():
            rep.notes.append("magnetic heading without variation: heading_deg is magnetic")
        hd = true_heading(col("heading_mag_deg"), var.ffill().bfill().fillna(0.0),
                          col("deviation_deg").fillna(0.0))
    elif "heading_deg" in out:  # given as such (a mapped CSV): wrapped like the others
        hd = col("heading_deg")
    else:
        hd = None
    if hd is not None:
        out["heading_deg"] = hd % 360.0
    if "lat_deg" in out:
        lat, lon = col("lat_deg"), col("lon_deg")
        first = lat.first_valid_index()
        if first is not None:
            lat0, lon0 = lat[first], lon[first]
            out["north_m"], out["east_m"] = ned_from_latlon_m(lat, lon, lat0, lon0)
    if "u_mps" not in out and "velocity_north_mps" in out and "heading_deg" in out:
        # the velocity over ground as NED components (a GNSS receiver's), into the body
        out["u_mps"], out["v_mps"] = body_from_ned_mps(
            col("velocity_north_mps"), col("velocity_east_mps"), np.radians(out["heading_deg"]))
    if "u_mps" not in out and "sog_mps" in out and "heading_deg" in out:
        out["u_mps"], out["v_mps"] = body_from_sog_cog_mps(
            col("sog_mps").to_numpy(), np.radians(col("cog_deg").to_numpy()),
            np.radians(out["heading_deg"].to_numpy()))
    for c in list(out.columns):
        if c.endswith("_engine_rpm"):
            out[c.replace("_engine_rpm", "_shaft_rpm")] = out[c]
    for name in ("north_m", "east_m", "heading_deg", "u_mps", "v_mps"):
        if name not in out:
            out[name] = np.nan
            rep.notes.append(f"no source for {name}")


_CANBOAT = re.compile(r"^\d{4}-\d\d-\d\d[T-]\d\d:\d\d:\d\d(\.\d+)?Z?,\d+,\d+,\d+,\d+,\d+,")
FORMATS = ("nmea0183", "nmea2000", "signalk", "ardupilot")


def _classify(line: str) -> str | None:
    if line.startswith(("$", "!")):
        return "nmea0183"
    if line.startswith("{"):
        return "nmea2000" if '"pgn"' in line else "signalk"
    if _RAW.match(line):
        return "signalk"
    if _CANBOAT.match(line):
        return "nmea2000"
    return None


def detect(path: str | Path, *, sample_lines: int = 200) -> str:
    """``nmea0183``, ``nmea2000``, ``signalk``, ``ardupilot`` (a ``.bin`` or ``.tlog``) or
    ``log`` (our own Parquet/CSV).

    The most common format among the first ``sample_lines`` lines that have one decides, so
    a partial first line, comments, a header or a byte-order mark do not hide the format.
    """
    p = Path(path)
    if is_log_file(p, ".parquet"):
        return "log"
    from windward.readers.ardupilot import is_ardupilot_log

    if is_ardupilot_log(p):
        return "ardupilot"
    data = read_bytes(p, "log", LogError, limit=256 * 1024)
    votes: Counter = Counter()
    seen = 0
    for _, line in source_lines(decode(data, strict=False)):
        if line.startswith("#"):
            continue
        seen += 1
        kind = _classify(line)
        if kind is not None:
            votes[kind] += 1
        if seen >= sample_lines:
            break
    if votes:
        return votes.most_common(1)[0][0]
    if is_log_file(p, ".csv"):
        return "log"
    if seen == 0:
        raise LogError(f"{str(p)!r}: empty file")
    raise LogError(f"{str(p)!r}: format not recognised; expected NMEA 0183, NMEA 2000 "
                   "(canboat plain or analyzer JSON), Signal K (delta or raw log), an "
                   "ArduPilot .bin or .tlog, or a CSV with --mapping")


def check_thrusters(ids: Iterable[str]) -> tuple[str, ...]:
    """Thruster ids for the readers' engine and rudder instances, checked like a vessel's."""
    from windward.config import THRUSTER_ID

    out = tuple(ids)
    bad = [t for t in out if not THRUSTER_ID.match(t)]
    if not out or bad:
        raise LogError(f"--thrusters: {','.join(out)!r} has ids {bad or ['(none)']} that are "
                       "not column-safe; expected lower case letters, digits and _, "
                       "comma-separated")
    if len(set(out)) != len(out):
        raise LogError(f"--thrusters: {','.join(out)!r} names a thruster twice; expected "
                       "unique ids")
    return out


def import_log(path: str | Path, *, mapping: str | Path | None = None,
               fmt: str = "auto", rate_hz: float = 10.0,
               thrusters: tuple[str, ...] = ("port", "stbd")) -> tuple[Log, ReadReport]:
    """Reads any supported source into the log schema; returns the log and its read report."""
    p = Path(path)
    rate_hz = check_rate(rate_hz)
    thrusters = check_thrusters(thrusters)
    if fmt not in ("auto", "log", *FORMATS):
        raise LogError(f"--format {fmt!r}: expected auto, {', '.join(FORMATS)} or log")
    if not p.exists():
        raise LogError(f"{str(p)!r}: no such file")
    m = load_mapping(mapping) if mapping is not None else None
    from windward.readers.ardupilot import ArduPilotMapping, is_ardupilot_log, read_ardupilot

    if isinstance(m, ArduPilotMapping) or (m is None and (
            fmt == "ardupilot" or (fmt == "auto" and is_ardupilot_log(p)))):
        if p.is_dir():
            raise LogError(f"log {str(p)!r}: is a directory; expected an ArduPilot .bin or "
                           ".tlog file")
        ev, rep = read_ardupilot(p, m)
        return align(ev, rep, rate_hz=rate_hz), rep
    if isinstance(m, BagMapping) or (m is None and is_rosbag(p)):
        if m is None:
            raise LogError(f"log {str(p)!r}: is a ROS bag; expected --mapping FILE naming "
                           "its topics ([topics.\"/<topic>\"] tables, docs/readers.md)")
        ev, rep = read_rosbag(p, m)
        return align(ev, rep, rate_hz=rate_hz), rep
    if p.is_dir():
        if not isinstance(m, FolderMapping):
            raise LogError(f"log {str(p)!r}: is a directory; expected a file, or a folder of "
                           "per-topic CSVs with --mapping FILE naming them ([files.\"<name>\"] "
                           "tables, docs/readers.md)")
        ev, rep = read_folder_mapped(p, m)
        return align(ev, rep, rate_hz=rate_hz), rep
    if isinstance(m, FolderMapping):
        raise LogError(f"mapping: names files ({', '.join(list(m.files)[:4])}) but "
                       f"{str(p)!r} is a file; expected the folder that holds them")
    if m is not None:
        ev, rep = read_csv_mapped(p, m)
        return align(ev, rep, rate_hz=rate_hz), rep
    kind = detect(p) if fmt == "auto" else fmt
    if kind == "log":
        log = Log.read(p)
        from windward.estimate import _REQUIRED

        missing = [c for c in _REQUIRED if c not in log.columns]
        if missing:
            raise LogError(
                f"log {str(p)!r}: not in windward's log schema (missing {', '.join(missing)}; "
                f"it has {', '.join(list(log.columns)[:8])}"
                + (", ..." if len(log.columns) > 8 else "") + "); expected a windward log "
                "(docs/log-format.md), or --mapping FILE for a CSV from another source")
        return log, ReadReport(str(p), lines=len(log), used=len(log))
    reader = {"nmea0183": read_nmea0183, "nmea2000": read_nmea2000,
              "signalk": read_signalk}[kind]
    ev, rep = reader(p, thrusters=thrusters)
    return align(ev, rep, rate_hz=rate_hz), rep
