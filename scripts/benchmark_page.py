"""Builds docs/benchmark.md from the bench's own report and the page's hand-written notes.

    windward bench -o docs/benchmark && python scripts/benchmark_page.py

The page is `docs/benchmark/report.md` (what `windward bench` writes) with the picture paths
made relative to docs/, a paragraph on how to regenerate it, and `docs/benchmark/notes.md`
(findings that are not the bench's: the 180° turns, the sharp truth's own spread, a
cross-check in another simulator) placed before the per-vessel tables.
"""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
HEADER = (
    "Regenerate with `windward bench -o docs/benchmark` and `python scripts/benchmark_page.py` "
    "(the bench writes `docs/benchmark/report.md`, of which this page is a copy with the "
    "picture paths adjusted and the notes of `docs/benchmark/notes.md`: the 180° turns, the "
    "sharp truth's own spread, a cross-check in another simulator; about 2 minutes on this 2-core "
    "machine, the payoff runs included; `--quick`, a representative subset, about 10 s). The "
    "matrix, the metrics and the choices are described in `python/windward/bench.py`.")
ANCHOR = "## By vessel (exact model)"


def main() -> None:
    report = (DOCS / "benchmark" / "report.md").read_text()
    notes = (DOCS / "benchmark" / "notes.md").read_text().strip()
    title, _, body = report.partition("\n")
    body = re.sub(r"\]\((?!https?:)([^)/]+\.png)\)", r"](benchmark/\1)", body)
    if ANCHOR not in body:
        raise SystemExit(f"benchmark_page: no {ANCHOR!r} in the report")
    body = body.replace(ANCHOR, notes + "\n\n" + ANCHOR, 1)
    (DOCS / "benchmark.md").write_text(title + "\n\n" + HEADER + "\n" + body)


if __name__ == "__main__":
    main()
