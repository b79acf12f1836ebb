"""The C path's cost beside the Rust-only one (issue 15, part 4).

``python benchmarks/bench_ffi.py [--repeats N]`` simulates one hour of thesis-quarter-turn
at 10 Hz, writes it as CSV, builds the C ABI (``cargo build --release -p windward-ffi``) and
the C example (examples/c/estimate_csv.c, linked statically), and times, per method, the
C example's loop of ``ww_estimator_update`` calls (the log read first) against the core's
own batch loop over the same samples (``windward._core.Estimator.run``, the columns
converted before the clock starts). Best of N runs each (the machine's other load only
ever adds time), in µs per sample, and their ratio. The thrust advice is off in both (the
Python batch estimate computes it apart, through ``_core.advise``); with it on, the C path
is also timed for ``kalman``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import windward as ww
from windward import _core
from windward.estimate import core_columns, load_arx

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        sys.exit("bench_ffi: needs a C compiler (cc)")
    tmp = Path(tempfile.mkdtemp())
    subprocess.run(["cargo", "build", "-q", "--release", "-p", "windward-ffi"], cwd=ROOT,
                   check=True)
    meta = json.loads(subprocess.run(["cargo", "metadata", "--format-version", "1",
                                      "--no-deps"], cwd=ROOT, capture_output=True,
                                     text=True, check=True).stdout)
    exe = tmp / "estimate_csv"
    subprocess.run([cc, "-O2", "-std=c11", "-D_POSIX_C_SOURCE=200809L",
                    f"-I{ROOT / 'crates/windward-ffi/include'}",
                    str(ROOT / "examples/c/estimate_csv.c"),
                    str(Path(meta["target_directory"]) / "release" / "libwindward.a"),
                    "-lm", "-lpthread", "-ldl", "-o", str(exe)], check=True)
    vessel = ww.load_vessel("thesis-30ft")
    vfile = tmp / "vessel.json"
    vfile.write_text(vessel.to_core_json())
    log_path = tmp / "hour.csv"
    log = ww.simulate(ww.load_scenario("thesis-quarter-turn").with_changes(duration_s=3600.0))
    log.write(log_path)
    cols = core_columns(ww.Log.read(log_path), vessel)
    n = len(cols["time_s"])

    def c_us(method: str, *flags: str) -> float:
        best = float("inf")
        for _ in range(a.repeats):
            p = subprocess.run([str(exe), *flags, str(vfile), method, str(log_path)],
                               capture_output=True, text=True, check=True)
            best = min(best, float(re.search(r"([0-9.]+) us per sample", p.stderr)[1]))
        return best

    print(f"{n} samples (one hour at 10 Hz); best of {a.repeats}; µs per sample")
    print(f"{'method':<22}{'Rust only':>11}{'C ABI':>9}{'ratio':>8}")
    for name in _core.METHOD_NAMES:
        cfg: dict = {"name": name}
        if name == "arx":
            cfg["arx"] = load_arx("thesis-30ft")
        method = json.dumps(cfg)
        best = float("inf")
        for _ in range(a.repeats):
            est = _core.Estimator(method, vessel.to_core_json())
            t0 = time.perf_counter()
            est.run(cols)
            best = min(best, time.perf_counter() - t0)
        rust = 1e6 * best / n
        c = c_us(method)
        print(f"{name:<22}{rust:>11.3f}{c:>9.3f}{c / rust:>8.3f}")
    print(f"{'kalman, thrust advice':<22}{'':>11}{c_us('kalman', '--thrust-advice'):>9.3f}")


if __name__ == "__main__":
    main()
