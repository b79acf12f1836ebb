"""The sharp truth's own spread through the bench's turns of the boat.

    python benchmarks/truth_spread.py

For every turn cell of the bench (`bench.matrix`, `bench.scenario_of`, seed 0): how far the
10 s truth of the lumped force's direction (`true_weather_from_10s_deg`) strays from the
60 s truth (`true_weather_from_deg`) from 30 s to 120 s after the turn command. An estimate of
the weather's mean force cannot follow the gusts in between, so where this exceeds 10° the
turn target ("within 10° of the 10 s truth") is out of reach for any such estimate.
Prints per vessel and weather the medians over the cells of the p95 and of the largest
deviation, and the share of cells whose largest deviation is beyond 10°.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_scenario
from windward.estimate import circular_error_deg
from windward.sim import simulate_many


def main() -> None:
    cells = [c for c in bench.matrix(False) if c.turn_deg]
    logs = simulate_many([load_scenario(bench.scenario_of(c, 0)) for c in cells])
    rows = []
    for c, lg in zip(cells, logs, strict=True):
        f = lg.frame
        t = f["time_s"].to_numpy()
        k = (t >= bench.TURN_TIME_S + 30.0) & (t < bench.TURN_TIME_S + 120.0)
        d = np.abs(circular_error_deg(f["true_weather_from_10s_deg"].to_numpy()[k],
                                      f["true_weather_from_deg"].to_numpy()[k]))
        rows.append({"vessel": c.vessel, "weather": c.weather, "p95_deg": np.percentile(d, 95),
                     "largest_deg": d.max(), "beyond_10": bool(d.max() > 10.0)})
    df = pd.DataFrame(rows)
    out = df.groupby(["vessel", "weather"]).agg(
        cells=("p95_deg", "size"), p95_deg=("p95_deg", "median"),
        largest_deg=("largest_deg", "median"), share_beyond_10=("beyond_10", "mean"))
    print(out.round(2).to_string())


if __name__ == "__main__":
    main()
