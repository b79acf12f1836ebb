"""Memory and time of batch estimation against the log's length, a fresh process per size.

Builds logs of 1, 3 and 10 million rows (a simulated hour of thesis-quarter-turn at 10 Hz,
without its truth, repeated with time running on; written as Parquet row group by row
group), then runs ``windward estimate LOG --vessel thesis-30ft --method M`` on each in a new
process and reports that process's peak resident memory (ru_maxrss) and wall time. Record
the numbers in docs/performance.md.

    python benchmarks/bench_memory.py --rows 1e6 3e6 1e7 --methods kalman all
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = """
import resource, sys, time
from windward.estimate import estimate_file
t0 = time.perf_counter()
r = estimate_file(sys.argv[1], "thesis-30ft", methods=sys.argv[2])
dt = time.perf_counter() - t0
n = len(next(iter(r.values())).weather_from_deg)
print(n, dt, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def build(rows: int, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    import windward as ww

    scn = ww.load_scenario("thesis-quarter-turn").with_changes(duration_s=3600.0)
    hour = ww.simulate(scn).without_truth().frame
    span = float(hour["time_s"].iloc[-1]) + 0.1
    table = pa.Table.from_pandas(hour, preserve_index=False)
    with pq.ParquetWriter(path, table.schema) as w:
        done, k = 0, 0
        while done < rows:
            part = hour.iloc[:rows - done].copy()
            part["time_s"] += k * span
            w.write_table(pa.Table.from_pandas(part, preserve_index=False, schema=table.schema))
            done += len(part)
            k += 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=float, nargs="+", default=[1e6, 3e6, 1e7])
    ap.add_argument("--methods", nargs="+", default=["kalman", "all"])
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="windward-mem-"))
    base = subprocess.run([sys.executable, "-c", "import resource, windward.estimate; "
                           "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024)"],
                          capture_output=True, text=True, check=True)
    print(f"a process that imports windward: {float(base.stdout):.0f} MiB")
    print(f"{'rows':>10} {'method':>8} {'peak MiB':>9} {'s':>7} {'µs/row':>7}")
    for rows in (int(r) for r in a.rows):
        path = tmp / f"log-{rows}.parquet"
        build(rows, path)
        for m in a.methods:
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", CHILD, str(path), m],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                print(f"{rows:>10} {m:>8} failed: {out.stderr.strip().splitlines()[-1]}")
                continue
            n, dt, peak = out.stdout.split()
            print(f"{int(n):>10} {m:>8} {float(peak):>9.0f} {float(dt):>7.1f} "
                  f"{1e6 * float(dt) / int(n):>7.2f}", flush=True)
            del t0
        path.unlink()
    print(f"(this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB)")


if __name__ == "__main__":
    main()
