"""Mutations of real logs and of scenarios, and what a reader or the simulator made of them:
shared by tests/test_fuzz.py (bounded) and benchmarks/fuzz_long.py (long, counting)."""

from __future__ import annotations

import copy
import json
import math
import re
import traceback
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

DATA = Path(__file__).parent / "data"
FORMATS = ("nmea0183", "nmea0183-timed", "nmea2000", "signalk-deltas", "signalk-raw")


def nmea(kind: str, fields: list[str], talker: str = "GP") -> str:
    """An NMEA 0183 sentence with its checksum."""
    body = f"{talker}{kind}," + ",".join(fields)
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    return f"${body}*{cs:02X}"


def hms(s: int) -> str:
    """hhmmss of a second of the day (wrapping at midnight)."""
    s %= 86400
    return f"{s // 3600:02d}{s % 3600 // 60:02d}{s % 60:02d}"


@cache
def _merrimac() -> tuple[str, ...]:
    return tuple(ln for ln in (DATA / "n2kd-183-merrimac.log").read_text().splitlines()[:250])


@cache
def _timed() -> tuple[str, ...]:
    out = []
    for k in range(60):  # a GPS and compass stream across UTC midnight, GGA first
        t = hms(86400 - 30 + k)
        out.append(nmea("GGA", [f"{t}.00", f"{5733 + k * 1e-4:.4f}", "N", "01150.000", "E",
                                 "1", "08", "0.9", "1.0", "M", "40.0", "M", "", ""]))
        if k >= 3:
            out.append(nmea("RMC", [f"{t}.00", "A", f"{5733 + k * 1e-4:.4f}", "N",
                                     "01150.000", "E", "0.5", "90.0",
                                     "130626" if k < 30 else "140626", "2.0", "E"]))
        out.append(nmea("HDT", [f"{80 + 0.1 * k:.1f}", "T"], talker="HE"))
        out.append(nmea("RSA", ["5.0", "A", "", ""], talker="II"))
    return tuple(out)


@cache
def _n2k() -> tuple[str, ...]:
    return tuple((DATA / "susteranna-actisense-serial-head.raw").read_text().splitlines()[:400])


def _delta(k: int) -> str:
    t = f"2026-06-13T12:{k // 600:02d}:{k // 10 % 60:02d}.{k % 10}00Z"
    return json.dumps({"context": "vessels.self", "updates": [{"timestamp": t, "values": [
        {"path": "navigation.headingTrue", "value": 0.5 + 1e-3 * k},
        {"path": "navigation.position", "value": {"latitude": 57.5 + 1e-6 * k,
                                                   "longitude": 11.8}},
        {"path": "propulsion.port.revolutions", "value": 13.0}]}]})


@cache
def _deltas() -> tuple[str, ...]:
    return tuple(_delta(k) for k in range(200))


@cache
def _raw() -> tuple[str, ...]:
    out, n, a = [], _merrimac(), _n2k()
    for k in range(300):
        millis = 1_000_000 + 50 * k
        if k % 3 == 0:
            out.append(f"{millis};N;{n[k // 3]}")
        elif k % 3 == 1:
            out.append(f"{millis};A;{a[k // 3]}")
        else:
            out.append(f"{millis};I;{_delta(k)}")
    return tuple(out)


SAMPLES = {"nmea0183": lambda: list(_merrimac()), "nmea0183-timed": lambda: list(_timed()),
           "nmea2000": lambda: list(_n2k()), "signalk-deltas": lambda: list(_deltas()),
           "signalk-raw": lambda: list(_raw())}
_READER_FORMAT = {"nmea0183": "nmea0183", "nmea0183-timed": "nmea0183",
                  "nmea2000": "nmea2000", "signalk-deltas": "signalk", "signalk-raw": "signalk"}

NUMBER_FIELDS = [
    ("wind", "speed_mps"), ("wind", "gust_std_mps"), ("current", "speed_mps"),
    ("waves", "mean_force_n"), ("waves", "oscillation_std_n"), ("initial", "u_mps"),
    ("initial", "r_dps"), ("vessel", "length_m"), ("vessel.mass", "mass_kg"),
    ("vessel.mass", "inertia_z_kgm2"), ("vessel.damping", "sway_linear"),
    ("vessel.damping", "yaw_quadratic"), ("vessel.windage", "lateral_area_m2"),
    ("vessel.thrusters.0", "x_m"), ("vessel.thrusters.0", "time_constant_s"),
    ("vessel.thrusters.0.map", "gain_n"), ("vessel.thrusters.0.map", "reverse_factor"),
    ("vessel.thrusters.0.mount", "max_steering_deg"), ("", "dt_s"), ("", "duration_s"),
    ("", "truth_window_s"), ("sensors", "log_rate_hz"), ("sensors.heading", "noise_std_deg"),
    ("controller", "damping_ratio"), ("controller", "rate_hz"),
]

_BYTES = [b for b in range(256) if b not in (0x0A, 0x0D)]  # new lines are their own op


def mutations(n_lines: int):
    """A strategy: whole-file options and 1-5 line operations on a log of n_lines."""
    line = st.integers(0, n_lines - 1)
    pos = st.integers(0, 400)
    op = st.one_of(
        st.tuples(st.just("flip"), line, pos, st.sampled_from(_BYTES)),
        st.tuples(st.just("truncate"), line, pos),
        st.tuples(st.just("long"), line, st.integers(1000, 50_000)),
        st.tuples(st.just("nul"), line, pos),
        st.tuples(st.just("swap"), line, line),
        st.tuples(st.just("duplicate"), line, line),
        st.tuples(st.just("cr"), st.integers(0, max(n_lines - 2, 0))),
    )
    return st.fixed_dictionaries({
        "ending": st.sampled_from(["\n", "\r\n", "\r"]), "bom": st.booleans(),
        "ops": st.lists(op, min_size=1, max_size=5)})


def random_mutations(rng: Any, n_lines: int) -> dict[str, Any]:
    """The same mutations as :func:`mutations`, drawn from a numpy Generator (long runs)."""
    def line() -> int:
        return int(rng.integers(0, n_lines))

    def pos() -> int:
        return int(rng.integers(0, 401))

    ops = []
    for _ in range(int(rng.integers(1, 6))):
        kind = str(rng.choice(["flip", "truncate", "long", "nul", "swap", "duplicate", "cr"]))
        if kind == "flip":
            ops.append((kind, line(), pos(), int(rng.choice(_BYTES))))
        elif kind in ("truncate", "nul"):
            ops.append((kind, line(), pos()))
        elif kind == "long":
            ops.append((kind, line(), int(rng.integers(1000, 50_001))))
        elif kind in ("swap", "duplicate"):
            ops.append((kind, line(), line()))
        else:
            ops.append((kind, int(rng.integers(0, max(n_lines - 1, 1)))))
    return {"ending": str(rng.choice(["\n", "\r\n", "\r"])), "bom": bool(rng.integers(0, 2)),
            "ops": ops}


def random_value(rng: Any) -> Any:
    """A value for a scenario field, within or far outside its range, or of the wrong type."""
    kind = int(rng.integers(0, 7))
    if kind == 0:
        return float(rng.choice([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e-300, 1e-12,
                                 1e12, 1e200, 1e308]))
    if kind == 1:
        return float(rng.uniform(-1e3, 1e3))
    if kind == 2:
        return float(10.0 ** rng.uniform(-15, 15) * rng.choice([-1, 1]))
    if kind == 3:
        return int(rng.integers(-(2 ** 62), 2 ** 62))
    if kind == 4:
        return str(rng.choice(["", "3", "abc", "1e3", "nan"]))
    if kind == 5:
        return bool(rng.integers(0, 2))
    return [float(x) for x in rng.normal(size=int(rng.integers(0, 4)))]


def mutate(lines: list[str], m: dict[str, Any]) -> tuple[bytes, dict[int, int | None]]:
    """The mutated file, and where each original line (1-based) is now: its new line number,
    or None when it was touched (changed, moved, merged)."""
    recs = [ln.encode() for ln in lines]
    touched: set[int] = set()
    joined: set[int] = set()  # record i ends with a lone CR instead of the ending
    for op in m["ops"]:
        kind, i = op[0], op[1]
        if kind == "flip":
            r = bytearray(recs[i])
            if r:
                r[op[2] % len(r)] = op[3]
            recs[i] = bytes(r)
        elif kind == "truncate":
            recs[i] = recs[i][:op[2] % (len(recs[i]) + 1)]
        elif kind == "long":
            recs[i] = recs[i] + b"A7,;{$" * (op[2] // 6)
        elif kind == "nul":
            p = op[2] % (len(recs[i]) + 1)
            recs[i] = recs[i][:p] + b"\x00" + recs[i][p:]
        elif kind == "swap":
            j = op[2]
            recs[i], recs[j] = recs[j], recs[i]
            touched.add(j)
        elif kind == "duplicate":
            j = op[2]
            recs[j] = recs[i]
            touched.add(j)
            continue  # line i itself is unchanged
        elif kind == "cr":
            joined.add(i)
            touched.add(i + 1)
        touched.add(i)
    ending = m["ending"].encode()
    out = bytearray(b"\xef\xbb\xbf" if m["bom"] else b"")
    where: dict[int, int | None] = {}
    number = 1
    for k, r in enumerate(recs):
        where[k + 1] = None if k in touched else number
        out += r
        if k in joined and ending != b"\r":
            out += b"\r"
        else:
            out += ending
            number += 1
    return bytes(out), where


_CANBOAT = re.compile(r"^(?:\d+;A;)?[^,]*,\d+,(\d+),(\d+),")


def _frame_key(text: str) -> tuple[str, str] | None:
    m = _CANBOAT.match(text)
    return (m.group(1), m.group(2)) if m else None


@dataclass
class ReaderOutcome:
    """What a reader made of a mutated file, beside what it made of the original."""

    crash: str | None
    rows: int
    reference_rows: int
    used: set[int]
    reference_used: set[int]
    lines: list[str] = field(default_factory=list)
    where: dict[int, int | None] = field(default_factory=dict)

    def lost_lines(self, where: dict[int, int | None] | set) -> set[int]:
        """Original lines used before, untouched, and not used now. A NMEA 2000 fast-packet
        message spans frames: a frame of the same PGN and source within 40 lines of a
        touched one is excused, since the message it belongs to may have lost a part."""
        if isinstance(where, set):
            where = {k: (None if k in where else k) for k in range(1, len(self.lines) + 1)}
        touched = [k for k, v in where.items() if v is None]
        keys = {}
        for k in touched:
            key = _frame_key(self.lines[k - 1])
            if key is not None:
                keys.setdefault(key, []).append(k)
        lost = set()
        for k in self.reference_used:
            new = where.get(k)
            if new is None or new in self.used:
                continue
            key = _frame_key(self.lines[k - 1])
            if key is not None and any(abs(k - t) <= 40 for t in keys.get(key, [])):
                continue
            lost.add(k)
        return lost


def _read(kind: str, path: Path) -> tuple[set[int], int]:
    from windward.errors import LogError
    from windward.readers import align, read_nmea0183, read_nmea2000, read_signalk

    reader = {"nmea0183": read_nmea0183, "nmea2000": read_nmea2000,
              "signalk": read_signalk}[_READER_FORMAT[kind]]
    ev, rep = reader(path)
    assert rep.used + sum(rep.skipped.values()) == rep.lines, rep.summary()
    used = {r[3] for r in ev.rows}
    try:
        rows = len(align(ev, rep))
    except LogError:
        rows = 0
    return used, rows


@cache
def _reference(kind: str, tmp: str) -> tuple[frozenset[int], int]:
    p = Path(tmp) / f"ref.{kind}"
    p.write_bytes(("\n".join(SAMPLES[kind]()) + "\n").encode())
    used, rows = _read(kind, p)
    return frozenset(used), rows


def reader_outcome(kind: str, path: Path, lines: list[str],
                   where: dict[int, int | None] | None = None) -> ReaderOutcome:
    """Runs the format's reader and the alignment on ``path``; any exception other than
    windward's own error is a crash (with its traceback's last line)."""
    ref_used, ref_rows = _reference(kind, str(path.parent.parent))
    try:
        used, rows = _read(kind, path)
        crash = None
    except Exception as e:  # noqa: BLE001 - anything but LogError is what we look for
        from windward.errors import WindwardError

        if isinstance(e, WindwardError):
            used, rows, crash = set(), 0, None
        else:
            used, rows = set(), 0
            crash = traceback.format_exception_only(e)[-1].strip()
    return ReaderOutcome(crash, rows, ref_rows, used, set(ref_used), lines, where or {})


@dataclass
class ScenarioOutcome:
    crash: str | None
    error: str | None
    finite: bool


_BASE: dict[str, Any] = {}


def _base() -> dict[str, Any]:
    if not _BASE:
        import windward as ww

        s = _without_none(ww.load_scenario("thesis-facing").model_dump(mode="json"))
        s["duration_s"] = 3.0
        s["controller"] = {"rate_hz": 10.0}
        _BASE.update(s)
    return copy.deepcopy(_BASE)


def _without_none(x: Any) -> Any:
    """A dump without None values (TOML has no null: a key left out takes its default)."""
    if isinstance(x, dict):
        return {k: _without_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_without_none(v) for v in x]
    return x


def scenario_outcome(field_path: tuple[str, str], value: Any, path: Path) -> ScenarioOutcome:
    """Writes the base scenario with one field set to ``value`` as TOML, loads and runs it."""
    import tomli_w

    import windward as ww
    from windward.errors import WindwardError

    data = _base()
    table: Any = data
    for part in [p for p in field_path[0].split(".") if p]:
        table = table[int(part)] if part.isdigit() else table.setdefault(part, {})
    table[field_path[1]] = value
    if field_path[1] == "duration_s" and isinstance(value, int | float) and 60 < value < 1e6:
        table["duration_s"] = 60.0  # a long valid run proves nothing more and takes time
    try:
        path.write_text(tomli_w.dumps(data))
    except (TypeError, ValueError, OverflowError):
        return ScenarioOutcome(None, "not representable in TOML", False)
    try:
        log = ww.simulate(ww.load_scenario(path))
    except WindwardError as e:
        return ScenarioOutcome(None, str(e), False)
    except Exception as e:  # noqa: BLE001 - anything but windward's own error is a crash
        return ScenarioOutcome(traceback.format_exception_only(e)[-1].strip(), None, False)
    f = log.frame
    state = f[["true_north_m", "true_east_m", "true_heading_deg", "true_u_mps", "true_v_mps",
               "true_r_dps"]].to_numpy()
    return ScenarioOutcome(None, None, bool(len(f) and math.isfinite(state.sum())))
