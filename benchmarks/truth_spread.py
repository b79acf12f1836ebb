"""The sharp truth's own spread through the bench's turns of the boat, and the turn metrics
against a gust-free twin's truth.

    python benchmarks/truth_spread.py

For every turn cell of the bench (`bench.matrix`, `bench.scenario_of`, seed 0):

1. how far the 10 s truth of the lumped force's direction (`true_weather_from_10s_deg`)
   strays from the 60 s truth (`true_weather_from_deg`) from 30 s to 120 s after the turn
   command. An estimate of the weather's mean force cannot follow the gusts in between, so
   where this exceeds 10° the turn target ("within 10° of the 10 s truth") is out of reach
   for any such estimate;
2. the same cell's gust-free twin: the same seed and mean weather without gusts, wind
   direction wander, current variation, wave oscillation or slow wave drift. Its 10 s truth
   is the force of the mean weather on a boat making (nearly) the same turn. `kalman`, told
   the exact model, runs on the gusty cell as the bench runs it and is scored against both
   truths: the settle time (until within 10° for good) and the p95 error in the 120 s after
   the turn command.

Prints per vessel and weather: the spread (medians over the cells of the p95 and the largest
deviation, the share of cells beyond 10°), and kalman's settle share (≤ 30 s) and median p95
against the bench's truth and against the twin's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from windward import bench
from windward.config import load_scenario, load_vessel
from windward.estimate import circular_error_deg, estimate
from windward.sim import simulate_many


def gust_free(d: dict) -> dict:
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    d["current"].update(speed_std_mps=0.0, direction_std_deg=0.0)
    d["wind"].update(gust_std_mps=0.0, direction_std_deg=0.0)
    d["waves"].update(oscillation_std_n=0.0, slow_std_n_per_sqrt_s=0.0, slow_bound_n=0.0)
    return d


def main() -> None:
    cells = [c for c in bench.matrix(False) if c.turn_deg]
    dicts = [bench.scenario_of(c, 0) for c in cells]
    logs = simulate_many([load_scenario(d) for d in dicts])
    twins = simulate_many([load_scenario(gust_free(d)) for d in dicts])
    models = {v: load_vessel(v).exactly_known() for v in {c.vessel for c in cells}}
    rows = []
    for c, lg, tw in zip(cells, logs, twins, strict=True):
        f = lg.frame
        t = f["time_s"].to_numpy()
        k = (t >= bench.TURN_TIME_S + 30.0) & (t < bench.TURN_TIME_S + 120.0)
        d = np.abs(circular_error_deg(f["true_weather_from_10s_deg"].to_numpy()[k],
                                      f["true_weather_from_deg"].to_numpy()[k]))
        r = estimate(lg.without_truth(), models[c.vessel], methods=["kalman"])["kalman"]
        r.truth_from_deg = f["true_weather_from_deg"].to_numpy()
        # the bench's own turn metrics, against each sharp truth
        on = {name: bench.cell_metrics(r, None, bench.TURN_TIME_S,
                                       x["true_weather_from_10s_deg"].to_numpy())
              for name, x in (("bench", f), ("twin", tw))}
        s_bench, p_bench = on["bench"]["turn_settle_10_s"], on["bench"]["turn_p95_error_deg"]
        s_twin, p_twin = on["twin"]["turn_settle_10_s"], on["twin"]["turn_p95_error_deg"]
        rows.append({"vessel": c.vessel, "weather": c.weather, "turn": c.turn_deg,
                     "spread_p95": np.percentile(d, 95), "spread_max": d.max(),
                     "beyond_10": bool(d.max() > 10.0),
                     "settled_bench": s_bench <= 30.0, "p95_bench": p_bench,
                     "settled_twin": s_twin <= 30.0, "p95_twin": p_twin})
    df = pd.DataFrame(rows)
    out = df.groupby(["vessel", "weather"]).agg(
        cells=("spread_p95", "size"), spread_p95=("spread_p95", "median"),
        spread_max=("spread_max", "median"), beyond_10=("beyond_10", "mean"),
        settled_bench=("settled_bench", "mean"), settled_twin=("settled_twin", "mean"),
        p95_bench=("p95_bench", "median"), p95_twin=("p95_twin", "median"))
    print(out.round(2).to_string())
    n90 = df[df["turn"] == 90.0]
    print(f"\n90° turns, kalman: settled within 30 s {n90['settled_bench'].mean():.2f} "
          f"(bench truth), {n90['settled_twin'].mean():.2f} (gust-free twin); p95 <= 15°: "
          f"{(n90['p95_bench'] <= 15).mean():.2f}, {(n90['p95_twin'] <= 15).mean():.2f}")


if __name__ == "__main__":
    main()
