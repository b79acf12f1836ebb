"""What feeding the estimated weather force forward gains the station keeper (issue 12).

``python benchmarks/bench_feed_forward.py [--seeds N]``: the thesis boat, told the
uncertainty of a calibrated boat (3 % gain, 5 % reverse factor, 30 N idle, 0.5 deg steering),
holds station 60 deg off moderate weather (6 m/s wind, 0.35 m/s current, 80 N wave drift)
that turns by 90 deg at 200 s. Prints, as medians over the seeds (101+), the p95 distance
from the setpoint from 60 s to the change and in the 120 s after it, and the mean summed
|demand|, without feed-forward, with the Kalman filter's force fed forward (gated by its
status and sigma), ungated, and with the fed-forward force turned 90 and 180 deg off.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import windward as ww

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_feed_forward import position_error_m, scenario  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    a = ap.parse_args()
    ungated = {"feed_forward_full_below_deg": 179.0, "feed_forward_none_above_deg": 180.0,
               "feed_forward_gain_rate_per_s": 10.0}
    cases = [("no feed-forward", {}), ("kalman", {"feed_forward": "kalman"}),
             ("kalman, ungated", {"feed_forward": "kalman", **ungated}),
             ("kalman, 90 deg wrong", {"feed_forward": "kalman", "feed_forward_error_deg": 90.0}),
             ("kalman, 180 deg wrong", {"feed_forward": "kalman",
                                        "feed_forward_error_deg": 180.0})]
    print(f"{'':24}{'p95 60-200 s':>14}{'p95 after change':>18}{'mean |demand|':>15}"
          f"{'gain':>7}")
    for name, ctrl in cases:
        rows = []
        for seed in range(101, 101 + a.seeds):
            s = scenario(seed)
            log = ww.simulate(s.with_changes(controller=ctrl))
            f = log.frame
            rows.append((np.percentile(position_error_m(log, 60.0)[:1400], 95),
                         np.percentile(position_error_m(log, 200.0)[:1200], 95),
                         float(np.mean(np.hypot(f["demand_x_n"], f["demand_y_n"]))),
                         float(f["ff_gain"].median()) if "ff_gain" in f else 0.0))
        m = np.median(np.array(rows), axis=0)
        print(f"{name:24}{m[0]:>12.3f} m{m[1]:>16.3f} m{m[2]:>13.0f} N{m[3]:>7.2f}")


if __name__ == "__main__":
    main()
