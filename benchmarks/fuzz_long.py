"""A long fuzz run of every reader and of scenario files, counting outcomes (not in CI).

The same mutations as tests/test_fuzz.py (byte flips, truncation, long lines, NULs, CR and
CRLF endings, a BOM, swapped and duplicated lines), drawn from a seeded generator, many more
of them. Per file: the reader and the time base run in this process; a crash is any
exception other than windward's own error; a loss is a line used in the unmutated file,
untouched by the mutation, and not used now. Prints counts by outcome, the slowest file and
the largest time base relative to the unmutated one, and the peak memory of the process.

    python benchmarks/fuzz_long.py --files 3600 --scenarios 600
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from fuzzing import (  # noqa: E402
    FORMATS,
    NUMBER_FIELDS,
    SAMPLES,
    mutate,
    random_mutations,
    random_value,
    reader_outcome,
    scenario_outcome,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=3600, help="mutated log files in all")
    ap.add_argument("--scenarios", type=int, default=600, help="mutated scenario files")
    ap.add_argument("--seed", type=int, default=14)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    tmp = Path(tempfile.mkdtemp(prefix="windward-fuzz-"))
    (tmp / "files").mkdir()
    counts: Counter = Counter()
    examples: dict[str, str] = {}
    slowest = (0.0, "")
    most_rows = 0.0
    t_start = time.perf_counter()
    for k in range(a.files):
        kind = FORMATS[k % len(FORMATS)]
        lines = SAMPLES[kind]()
        muts = random_mutations(rng, len(lines))
        text, where = mutate(lines, muts)
        path = tmp / "files" / f"x.{kind}"
        path.write_bytes(text)
        t0 = time.perf_counter()
        out = reader_outcome(kind, path, lines, where)
        dt = time.perf_counter() - t0
        if dt > slowest[0]:
            slowest = (dt, f"{kind} {muts['ops']}")
        most_rows = max(most_rows, out.rows / max(out.reference_rows, 1))
        if out.crash is not None:
            counts["reader crash"] += 1
            examples.setdefault(f"crash {kind}", f"{out.crash} <- {muts}")
        elif out.lost_lines(where):
            counts["reader lost a valid line"] += 1
            examples.setdefault(f"loss {kind}", f"{sorted(out.lost_lines(where))[:5]} <- {muts}")
        elif out.rows == 0:
            counts["reader refused (no usable data)"] += 1
        else:
            counts["reader ok"] += 1
    t_files = time.perf_counter() - t_start
    t0 = time.perf_counter()
    for k in range(a.scenarios):
        field = NUMBER_FIELDS[int(rng.integers(0, len(NUMBER_FIELDS)))]
        value = random_value(rng)
        out = scenario_outcome(field, value, tmp / f"s{k % 10}.toml")
        if out.crash is not None:
            counts["scenario crash"] += 1
            examples.setdefault("crash scenario", f"{out.crash} <- {field} = {value!r}")
        elif out.error is not None:
            counts["scenario refused in one line" if "\n" not in out.error
                   else "scenario refused in several lines"] += 1
        elif out.finite:
            counts["scenario ran, states finite"] += 1
        else:
            counts["scenario ran, states NOT finite"] += 1
            examples.setdefault("non-finite", f"{field} = {value!r}")
    t_scn = time.perf_counter() - t0
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"log files: {a.files} ({', '.join(FORMATS)}), {t_files:.0f} s; "
          f"scenario files: {a.scenarios}, {t_scn:.0f} s")
    for what, n in sorted(counts.items()):
        print(f"  {what:36s} {n:6d}")
    print(f"slowest file: {slowest[0]:.2f} s ({slowest[1][:120]})")
    print(f"largest time base: {most_rows:.2f} x the unmutated file's")
    print(f"peak memory of the process: {peak_mib:.0f} MiB")
    for k, v in examples.items():
        print(f"example {k}: {v[:300]}")


if __name__ == "__main__":
    main()
