"""Reading the text files a user hands windward (scenarios, vessels, mappings, ARX models, logs).

One place turns what can go wrong with a path (no such file, a directory, no permission, bytes
that are not text) into one line that names the file and what was expected, raised as the
caller's error class (:class:`~windward.errors.ConfigError` or
:class:`~windward.errors.LogError`).
"""

from __future__ import annotations

import codecs
from pathlib import Path

from windward.errors import WindwardError


def read_bytes(path: str | Path, what: str, error: type[WindwardError],
               limit: int | None = None) -> bytes:
    """The file's bytes (its first ``limit`` when given); ``what`` names the file's role in
    the message (e.g. ``mapping``)."""
    p = Path(path)
    try:
        if limit is not None:
            with p.open("rb") as f:
                return f.read(limit)
        return p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} {str(p)!r}: no such file") from None
    except IsADirectoryError:
        raise error(f"{what} {str(p)!r}: is a directory; expected a file") from None
    except PermissionError:
        raise error(f"{what} {str(p)!r}: permission denied; expected a readable file") from None
    except OSError as e:
        raise error(f"{what} {str(p)!r}: cannot be read ({e.strerror or e})") from None


def decode(data: bytes, *, strict: bool, source: str = "",
           error: type[WindwardError] = WindwardError) -> str:
    """Text from bytes: UTF-8 (a byte-order mark dropped), or UTF-16 when its mark says so.

    ``strict`` raises ``error`` naming the first byte that is not text (configuration files);
    otherwise such bytes become U+FFFD and the lines holding them fail to parse on their own
    (logs, where the valid lines around them are kept).
    """
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return data.decode("utf-16", errors="strict" if strict else "replace")
    try:
        return data.decode("utf-8-sig", errors="strict" if strict else "replace")
    except UnicodeDecodeError as e:
        raise error(f"{source}: byte 0x{data[e.start]:02x} at offset {e.start} is not "
                    "UTF-8 text; expected a text file") from None


def read_text(path: str | Path, what: str, error: type[WindwardError], *,
              strict: bool = True) -> str:
    """The file's text (see :func:`decode`), every failure as one line of ``error``."""
    data = read_bytes(path, what, error)
    return decode(data, strict=strict, source=f"{what} {str(path)!r}", error=error)
