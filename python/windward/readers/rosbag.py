"""ROS bags (ROS 1, ROS 2 in SQLite or MCAP) through rosbags: each mapped topic's
messages become a table of their fields, read as a mapped CSV is."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward.errors import LogError
from windward.readers.base import (
    Events,
    ReadReport,
)
from windward.readers.mapping import (
    BagMapping,
    frame_events,
)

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
        for c in m.columns():
            if c not in frame.columns and len(frame):
                raise LogError(f"mapping: topics.{topic!r} has no field {c!r} (its fields: "
                               f"{[k for k in frame.columns][:20]}); expected a dotted "
                               "field path such as header.stamp.sec")
        if len(frame) == 0:
            rep.notes.append(f"{topic}: no messages")
            continue
        e, r = frame_events(frame, m, topic)
        ev.rows += e.rows
        rep.merge_part(r, topic)
        if topic in bad:
            rep.notes.append(f"{topic}: {bad[topic]} messages did not decode")
    return ev, rep


def is_rosbag(path: str | Path) -> bool:
    """A ROS 2 bag folder (``metadata.yaml``) or a ROS 1 ``.bag`` file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or \
        (p.is_file() and p.suffix.lower() == ".bag")

