"""CSV from another source through a mapping, and a folder of one CSV per topic (the
ROS 2 bag CSV export and similar): ROS header times, local ISO times, quaternion headings,
NED velocity components."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from windward.angles import compass_deg
from windward.errors import LogError
from windward.readers.base import (
    KNOT_MPS,
    Events,
    ReadReport,
    time_outliers,
)
from windward.textfile import decode, read_bytes, read_text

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
    """The heading from an orientation quaternion's columns (``x``, ``y``, ``z``, ``w``, or
    ``field = "pose.orientation"`` for its four sub-fields). ``frame = "enu"``: ROS's
    convention (REP 103: x east, y north, z up; body x forward, y left), the yaw counted
    anticlockwise from east; ``"ned"``: x north, y east, z down (body forward, starboard,
    down), the yaw is the heading."""

    field: str | None = None
    x: str | None = None
    y: str | None = None
    z: str | None = None
    w: str | None = None
    frame: Literal["enu", "ned"] = "enu"

    @model_validator(mode="after")
    def _parts(self) -> QuaternionMap:
        parts = (self.x, self.y, self.z, self.w)
        if self.field is not None and any(p is not None for p in parts):
            raise ValueError("give field, or x, y, z and w, not both")
        if self.field is None and any(p is None for p in parts):
            raise ValueError("give field (e.g. pose.orientation) or all of x, y, z, w")
        return self

    def columns(self) -> list[str]:
        if self.field is not None:
            return [f"{self.field}.{c}" for c in "xyzw"]
        return [self.x, self.y, self.z, self.w]  # type: ignore[list-item]


class VelocityMap(_Strict):
    """A velocity given as two components in a frame: ``enu`` (x east, y north: ROS's world
    frame), ``ned`` (x north, y east), ``flu`` (ROS's body: x forward, y to port) or ``frd``
    (body: x forward, y to starboard). Columns ``x`` and ``y``, or ``field =
    "twist.linear"`` for its ``.x`` and ``.y``; metres per second."""

    field: str | None = None
    x: str | None = None
    y: str | None = None
    frame: Literal["enu", "ned", "flu", "frd"]

    @model_validator(mode="after")
    def _parts(self) -> VelocityMap:
        both = self.x is not None and self.y is not None
        partial = (self.x is None) != (self.y is None)
        if partial or (self.field is not None) == both:
            raise ValueError("give field (e.g. twist.linear), or both x and y, not both")
        return self

    def columns(self) -> list[str]:
        if self.field is not None:
            return [f"{self.field}.x", f"{self.field}.y"]
        return [self.x, self.y]  # type: ignore[list-item]

    def signals(self) -> tuple[tuple[str, int, float], tuple[str, int, float]]:
        """(signal, component index, sign) of each log signal the components give."""
        return {"enu": (("velocity_north_mps", 1, 1.0), ("velocity_east_mps", 0, 1.0)),
                "ned": (("velocity_north_mps", 0, 1.0), ("velocity_east_mps", 1, 1.0)),
                "flu": (("u_mps", 0, 1.0), ("v_mps", 1, -1.0)),
                "frd": (("u_mps", 0, 1.0), ("v_mps", 1, 1.0))}[self.frame]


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
    velocity: VelocityMap | None = None

    def columns(self) -> list[str]:
        """Every column (field path) the mapping reads."""
        return self.time.columns() + [c.column for c in self.signals.values()] + (
            self.orientation.columns() if self.orientation is not None else []) + (
            self.velocity.columns() if self.velocity is not None else [])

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
    schema: type[BaseModel] = CsvMapping  # the one the file is checked against, for hints
    try:
        data = tomllib.loads(text)
        if "files" in data:
            schema = FolderMapping
            return FolderMapping.model_validate(data)
        if "topics" in data:
            schema = BagMapping
            return BagMapping.model_validate(data)
        if "ardupilot" in data:
            from windward.readers.ardupilot import ArduPilotMapping

            if set(data) != {"ardupilot"}:
                raise LogError(f"mapping {str(p)!r}: an [ardupilot] mapping has nothing else "
                               f"(it has {sorted(set(data) - {'ardupilot'})})")
            schema = ArduPilotMapping
            return ArduPilotMapping.model_validate(data["ardupilot"])
        return CsvMapping.model_validate(data)
    except tomllib.TOMLDecodeError as e:
        raise LogError(f"mapping {str(p)!r}: not valid TOML ({e})") from None
    except ValidationError as e:
        raise LogError(_format_error(e, f"mapping {str(p)!r}", schema)) from None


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
    missing = [c for c in m.columns() if c not in frame.columns]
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
    if m.velocity is not None:
        comp = [pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float)
                for c in m.velocity.columns()]
        for name, j, sign in m.velocity.signals():
            vals = sign * comp[j]
            for k in np.flatnonzero(np.isfinite(vals) & ~bad_time):
                ev.rows.append((float(tt[k]), name, float(vals[k]), int(line_no[k])))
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
    return compass_deg((90.0 - yaw) if frame == "enu" else yaw)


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
        rep.merge_part(r, name)
    return ev, rep

