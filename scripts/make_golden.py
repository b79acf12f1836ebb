"""Writes the golden vectors (crates/windward-core/tests/data/golden/): a short log of the
thesis boat in the core's input form, the vessel it was estimated with, and every method's
estimates. The Rust tests (tests/golden.rs) and the Python tests (tests/test_golden.py)
both check the estimators against them to 1e-9, so a change of any method's output, on
either side of the bindings, is seen. Rerun only when a change of the estimates is meant,
and say why in the commit:

    python scripts/make_golden.py                   # a new log, vessel and estimates
    python scripts/make_golden.py --expected-only   # the committed log, new estimates
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import windward as ww
from windward import _core
from windward.estimate import core_columns

OUT = Path(__file__).resolve().parent.parent / "crates/windward-core/tests/data/golden"
#: the methods checked (arx needs its own model file, and is checked by its own tests)
METHODS = ("baseline", "baseline-gain-free", "passive-observer", "disturbance-velocity",
           "kalman", "kalman-ned")
#: 60 s of thesis-quarter-turn at 10 Hz, the turn at 20 s inside it
SCENARIO = {"duration_s": 60.0, "seed": 11}


def inputs() -> tuple[pd.DataFrame, ww.Vessel]:
    scn = ww.load_scenario("thesis-quarter-turn")
    d = scn.model_dump(mode="python")
    d.update(SCENARIO)
    d["setpoints"] = [{**d["setpoints"][0]}, {**d["setpoints"][-1], "time_s": 20.0}]
    log = ww.simulate(ww.load_scenario(d)).without_truth()
    vessel = ww.load_vessel("thesis-30ft")
    cols = core_columns(log, vessel)
    frame = pd.DataFrame({k: cols[k] for k in ("time_s", "north_m", "east_m", "heading_rad",
                                               "u_mps", "v_mps", "r_radps")})
    for key in ("throttle", "gear", "shaft_rpm", "angle_rad"):
        for i, arr in enumerate(cols[key]):
            frame[f"{key}_{i}"] = arr
    return frame, vessel


def columns_of(frame: pd.DataFrame, n_thrusters: int) -> dict:
    cols = {k: frame[k].to_numpy(dtype=float) for k in
            ("time_s", "north_m", "east_m", "heading_rad", "u_mps", "v_mps", "r_radps")}
    for key in ("throttle", "gear", "shaft_rpm", "angle_rad"):
        cols[key] = [frame[f"{key}_{i}"].to_numpy(dtype=float) for i in range(n_thrusters)]
    return cols


def main(expected_only: bool = False) -> None:
    """A new log and vessel and their estimates; or, with ``expected_only``, the estimates
    of the committed log and vessel (when a method's output changes and the simulator's
    does not matter: the inputs stay as they were)."""
    OUT.mkdir(parents=True, exist_ok=True)
    if expected_only:
        frame = pd.read_csv(OUT / "inputs.csv")
        vjson = (OUT / "vessel.json").read_text()
        n = len(json.loads(vjson)["thrusters"])
    else:
        frame, vessel = inputs()
        frame.to_csv(OUT / "inputs.csv", index=False, float_format="%.17g")
        vjson = vessel.to_core_json()
        (OUT / "vessel.json").write_text(json.dumps(json.loads(vjson), indent=1) + "\n")
        n = len(vessel.thrusters)
    cols = columns_of(frame, n)
    for m in METHODS:
        # the methods' default settings: the configuration the tests read back
        cfg = json.dumps({"name": m})
        r = _core.estimate(cfg, vjson, cols)
        out = pd.DataFrame({k: np.asarray(r[k], dtype=float) for k in
                            ("weather_from_rad", "relative_rad", "force_n", "sigma_rad",
                             "misfit")})
        out["status"] = np.asarray(r["status"], dtype=int)
        out["skipped"] = np.asarray(r["skipped"], dtype=int)
        out.to_csv(OUT / f"expected-{m}.csv", index=False, float_format="%.17g")
        last = np.degrees(out["weather_from_rad"].iloc[-1])
        print(f"{m}: {len(out)} rows, last from {last:.2f} deg")


if __name__ == "__main__":
    main(expected_only="--expected-only" in sys.argv[1:])
