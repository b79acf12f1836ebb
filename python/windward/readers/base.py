"""What every reader shares: the read report, the signal events, the time checks, and
the alignment of events onto one time base in the log schema (docs/readers.md)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward.angles import compass_deg
from windward.errors import LogError
from windward.log import Log
from windward.readers.geo import (
    body_from_ned_mps,
    body_from_sog_cog_mps,
    ned_from_latlon_m,
    true_heading,
)
from windward.textfile import read_text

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

    def merge_part(self, other: ReadReport, name: str) -> None:
        """Adds the report of one part of the source (a topic's file, a bag's topic): its
        lines and uses, its skips and notes named by the part."""
        self.lines += other.lines
        self.used += other.used
        for reason, n in other.skipped.items():
            key = f"{name}: {reason}"
            self.skipped[key] += n
            self.examples[key] = other.examples[reason]
        self.notes += [f"{name}: {n}" for n in other.notes]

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
        out["heading_deg"] = compass_deg(hd)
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

