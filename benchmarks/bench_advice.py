"""The advice's cost per sample (issue 12, part 4: ``suggested_heading_deg``,
``thrust_saving_pct``), through ``windward._core.advise`` on 100 000 samples of one estimate.

Two cases: the thesis boat held 70° off the weather, whose drives hold the force with no yaw
moment (two allocations a sample), and a 7 m RIB with one outboard and a bow thruster held
the same way, which cannot (the advice then searches the yaw moment that needs the least
thrust: about 35 allocations a sample; crates/windward-core/src/advice.rs). Best of
``--repeats`` runs, µs per sample.
Run: ``python benchmarks/bench_advice.py [--repeats 5]``; recorded in docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from windward import _core
from windward.config import load_vessel

RIB = Path(__file__).resolve().parents[1] / "crates/windward-core/tests/data/vessel-rib-7m.json"


def per_sample_us(vessel_json: str, n: int, repeats: int) -> tuple[float, float]:
    """Best µs per sample, and the median saving the advice gives."""
    w = np.full(n, np.radians(70.0))
    f = np.full(n, 200.0)
    st = np.ones(n, dtype=np.uint8)
    h = np.linspace(0.0, 1e-3, n)
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = _core.advise(vessel_json, w, f, st, h, 0.0)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / n, float(np.median(out["thrust_saving_pct"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--samples", type=int, default=100_000)
    a = ap.parse_args()
    thesis = load_vessel("thesis-30ft").to_core_json()
    rib = json.dumps(json.loads(RIB.read_text()))
    for name, vj in (("thesis-30ft (no moment needed)", thesis),
                     ("rib-7m (moment searched)", rib)):
        us, saving = per_sample_us(vj, a.samples, a.repeats)
        print(f"{name:<32}{us:>8.3f} µs/sample   saving {saving:5.1f} %")


if __name__ == "__main__":
    main()
