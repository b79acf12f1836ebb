"""Logs: a table of samples in the schema of ``docs/log-format.md`` plus its metadata.

Simulated and real logs share the schema; estimators and identification read it.
Parquet keeps the metadata (scenario, vessel) in the file's schema metadata; CSV keeps
only the table.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward.angles import circular_mean_deg
from windward.errors import LogError

_META_KEY = b"windward"


def _check_log_path(path: Path) -> None:
    """One line for a log path that is not a file."""
    if not path.exists():
        raise LogError(f"log {str(path)!r}: no such file")
    if path.is_dir():
        raise LogError(f"log {str(path)!r}: is a directory; expected a file")


def _unreadable(path: Path, e: Exception) -> LogError:
    """One line for a log file its reader refuses: the first line of the reader's word."""
    first = (str(e).splitlines() or [type(e).__name__])[0][:200]
    return LogError(f"log {str(path)!r}: cannot be read ({first})")


def is_log_file(path: str | Path, suffix: str) -> bool:
    """Whether ``path`` ends in ``suffix`` (``.parquet`` or ``.csv``), in any letter case."""
    return Path(path).suffix.lower() == suffix


@dataclass
class Log:
    """One log: ``frame`` holds a row per sample, ``metadata`` what produced it."""

    frame: pd.DataFrame
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frame)

    def __getitem__(self, column: str) -> pd.Series:
        return self.frame[column]

    @property
    def columns(self) -> list[str]:
        return list(self.frame.columns)

    def to_pandas(self) -> pd.DataFrame:
        return self.frame

    def without_truth(self) -> Log:
        """The log as a boat would have it: no ``true_*`` columns."""
        keep = [c for c in self.frame.columns if not c.startswith("true_")]
        return Log(self.frame[keep].copy(), dict(self.metadata))

    def write(self, path: str | Path) -> Path:
        """Writes ``.parquet`` (with metadata) or ``.csv``, by the file's suffix."""
        path = Path(path)
        if not (is_log_file(path, ".parquet") or is_log_file(path, ".csv")):
            raise LogError(
                f"output {str(path)!r}: suffix {path.suffix!r}; expected .parquet or .csv")
        with output_file(path) as target:
            if is_log_file(path, ".parquet"):
                import pyarrow as pa
                import pyarrow.parquet as pq

                table = pa.Table.from_pandas(self.frame, preserve_index=False)
                meta = dict(table.schema.metadata or {})
                meta[_META_KEY] = json.dumps(self.metadata).encode()
                pq.write_table(table.replace_schema_metadata(meta), target)
            else:
                self.frame.to_csv(target, index=False, float_format="%.10g")
        return path

    @classmethod
    def read(cls, path: str | Path) -> Log:
        """Reads a log written by :meth:`write` (or any CSV/Parquet in the log schema)."""
        path = Path(path)
        _check_log_path(path)
        try:
            if is_log_file(path, ".parquet"):
                import pyarrow.parquet as pq

                table = pq.read_table(path)
                raw = (table.schema.metadata or {}).get(_META_KEY)
                meta = json.loads(raw) if raw else {}
                return cls(table.to_pandas(), meta)
            if is_log_file(path, ".csv"):
                return cls(pd.read_csv(path), {})
        except (OSError, ValueError, UnicodeError) as e:
            raise _unreadable(path, e) from None
        raise LogError(f"log {str(path)!r}: suffix {path.suffix!r}; expected .parquet or .csv")

    def summary(self) -> dict[str, float]:
        """Hold radius and weather truth, for the demo and the command line."""
        f = self.frame
        out: dict[str, float] = {"duration_s": float(f["time_s"].iloc[-1] - f["time_s"].iloc[0])}
        if "true_north_m" in f:
            sp_n = f.get("setpoint_north_m", pd.Series(np.zeros(len(f)))).fillna(0.0)
            sp_e = f.get("setpoint_east_m", pd.Series(np.zeros(len(f)))).fillna(0.0)
            dist = np.hypot(f["true_north_m"] - sp_n, f["true_east_m"] - sp_e)
            late = f["time_s"] >= f["time_s"].iloc[0] + 0.2 * out["duration_s"]
            out["hold_radius_p95_m"] = float(np.percentile(dist[late], 95))
            out["hold_radius_max_m"] = float(dist[late].max())
            out["weather_from_deg"] = circular_mean_deg(f["true_weather_from_deg"])
            out["weather_force_n"] = float(f["true_weather_force_n"].mean())
            out["saturated_share"] = float(f["alloc_saturated"].mean())
        return out




def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


@contextmanager
def output_file(path: str | Path, what: str = "output") -> Iterator[Path]:
    """Where to write ``path``: a temporary file beside it, moved into place when the block
    ends; any failure (a directory in the way, no permission, a full disk) becomes one
    :class:`LogError` line naming the path, and no half-written file is left behind."""
    import os
    import tempfile

    p = Path(path)
    if p.is_dir():
        raise LogError(f"{what} {str(p)!r}: is a directory; expected a file path")
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise LogError(f"{what} {str(p)!r}: {str(parent)!r} is a file, not a folder; "
                           "expected a path in a folder")
    tmp: Path | None = None
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=p.suffix, dir=p.parent)
        os.close(fd)
        tmp = Path(name)
        yield tmp
        # mkstemp makes the file private; give it the mode a plain open() would have
        os.chmod(tmp, p.stat().st_mode & 0o7777 if p.exists() else 0o666 & ~_UMASK)
        os.replace(tmp, p)
        tmp = None
    except OSError as e:
        raise LogError(f"{what} {str(p)!r}: cannot be written ({e.strerror or e}); expected "
                       "a writable path") from None
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)


def log_blocks(path: str | Path, columns: list[str], rows: int
               ) -> tuple[list[str], int | None, Iterator[pd.DataFrame]]:
    """A log file read in blocks of ``rows``, only the wanted ``columns`` that it has.

    Returns the file's column names, its row count (None for CSV, which is not counted
    ahead) and the blocks. Errors are one :class:`LogError` line naming the file."""
    path = Path(path)
    _check_log_path(path)
    try:
        if is_log_file(path, ".parquet"):
            import pyarrow.parquet as pq

            pf = pq.ParquetFile(path)
            names = list(pf.schema_arrow.names)
            wanted = [c for c in columns if c in names]
            # row group by row group: iter_batches reads ahead through the whole file
            blocks = (g.iloc[a:a + rows] for i in range(pf.num_row_groups)
                      for g in [pf.read_row_group(i, columns=wanted).to_pandas()]
                      for a in range(0, len(g), rows))
            return names, pf.metadata.num_rows, _guarded(path, blocks)
        if is_log_file(path, ".csv"):
            names = list(pd.read_csv(path, nrows=0).columns)
            wanted = [c for c in columns if c in names]
            reader = pd.read_csv(path, usecols=wanted, chunksize=rows)
            return names, None, _guarded(path, iter(reader))
    except (OSError, ValueError, UnicodeError) as e:
        raise _unreadable(path, e) from None
    raise LogError(f"log {str(path)!r}: suffix {path.suffix!r}; expected .parquet or .csv")


def _guarded(path: Path, blocks: Iterator[pd.DataFrame]) -> Iterator[pd.DataFrame]:
    try:
        yield from blocks
    except (OSError, ValueError, UnicodeError) as e:
        raise _unreadable(path, e) from None


def log_column(path: str | Path, name: str) -> np.ndarray:
    """One column of a log file (Parquet or CSV), read alone; NaN-filled when it is absent."""
    path = Path(path)
    try:
        if is_log_file(path, ".parquet"):
            import pyarrow.parquet as pq

            pf = pq.ParquetFile(path)
            if name not in pf.schema_arrow.names:
                return np.full(pf.metadata.num_rows, np.nan)
            col = pq.read_table(path, columns=[name]).column(0).to_pandas()
        else:
            head = list(pd.read_csv(path, nrows=0).columns)
            if name not in head:
                return np.full(0, np.nan)
            col = pd.read_csv(path, usecols=[name])[name]
    except (OSError, ValueError, UnicodeError) as e:
        raise _unreadable(path, e) from None
    return pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
