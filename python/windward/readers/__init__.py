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

import re
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from windward.errors import LogError
from windward.log import Log, is_log_file
from windward.readers.base import (
    GRID_GAP_S,
    KNOT_MPS,
    MAX_RATE_HZ,
    TIME_TOLERANCE_S,
    Events,
    ReadReport,
    _heaviest_chain,
    _heaviest_chain_fast,
    align,
    check_rate,
    source_lines,
    time_outliers,
)
from windward.readers.geo import EARTH_RADIUS_M
from windward.readers.mapping import (
    MAPPED_SIGNALS,
    BagMapping,
    ColumnMap,
    CsvMapping,
    FolderMapping,
    QuaternionMap,
    TimeMap,
    VelocityMap,
    frame_events,
    heading_from_quaternion_deg,
    load_mapping,
    read_csv_mapped,
    read_folder_mapped,
)
from windward.readers.nmea0183 import read_nmea0183
from windward.readers.nmea2000 import read_nmea2000
from windward.readers.rosbag import is_rosbag, message_fields, read_rosbag
from windward.readers.signalk import _RAW, SIGNALK_PATHS, read_signalk
from windward.textfile import decode, read_bytes

__all__ = [
    "EARTH_RADIUS_M", "FORMATS", "GRID_GAP_S", "KNOT_MPS", "MAPPED_SIGNALS", "MAX_RATE_HZ",
    "SIGNALK_PATHS", "TIME_TOLERANCE_S", "BagMapping", "ColumnMap", "CsvMapping", "Events",
    "FolderMapping", "QuaternionMap", "ReadReport", "TimeMap", "VelocityMap", "_heaviest_chain",
    "_heaviest_chain_fast", "align", "check_rate", "check_thrusters", "detect", "frame_events",
    "heading_from_quaternion_deg", "import_log", "is_rosbag", "load_mapping", "message_fields",
    "read", "read_csv_mapped", "read_folder_mapped", "read_nmea0183", "read_nmea2000",
    "read_rosbag", "read_signalk", "source_lines", "time_outliers",
]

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


def read(source: str | Path, mapping: str | Path | None = None, *, fmt: str = "auto",
         rate_hz: float = 10.0, thrusters: tuple[str, ...] = ("port", "stbd")) -> Log:
    """Any supported source (a file, a folder of topics, a bag) as a log in the schema: the
    one entry over every format's module; the read report's summary is in the log's
    metadata (:func:`import_log` returns the report itself)."""
    log, _ = import_log(source, mapping=mapping, fmt=fmt, rate_hz=rate_hz, thrusters=thrusters)
    return log
