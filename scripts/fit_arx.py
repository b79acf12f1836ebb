"""Fits the 2x2 MIMO ARX model (thesis §4.4) that the `arx` estimator ships for a vessel.

Simulated step trials in calm water: the station keeper steps its setpoint to points a few
metres away every 25 s (the thesis' "programmed routine that covers a wider range", §6.2; open
loop steps of single inputs make the boat yaw, which a linear 2x2 model cannot follow);
inputs tau_x, tau_y from the estimators' thruster model, outputs the measured u, v; least
squares for each output; the order (na, nb) chosen by the simulation
NRMSE on a separate validation run. The identification issue will do this for real trials;
this script only makes the model the tests and the demo need. (`windward identify --arx` fits one
from the standard trials' open-loop steps with the same least squares, `windward.identify`.)

    python scripts/fit_arx.py thesis-30ft -o python/windward/presets/arx/thesis-30ft.toml
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import windward as ww
from windward import _core
from windward.estimate import core_columns
from windward.identify import arx_predict, arx_regress


def trials(vessel: str, seed: int, points: list[tuple[float, float]]) -> ww.Log:
    """Station keeping with the setpoint stepped to each (north, east) for 25 s."""
    sps = [{"time_s": 25.0 * i, "north_m": n, "east_m": e, "heading_deg": 0.0}
           for i, (n, e) in enumerate(points)]
    scn = ww.load_scenario({"name": "arx-trials", "vessel": vessel,
                            "duration_s": 25.0 * len(points), "seed": seed, "controller": {},
                            "setpoints": sps})
    return ww.simulate(scn)


def design(rng: np.random.Generator, n: int) -> list[tuple[float, float]]:
    return [(float(rng.uniform(-6, 6)), float(rng.uniform(-6, 6))) for _ in range(n)]


def regress(y, u, na, nb, nk):
    return arx_regress(y, u, na, nb, nk)


def simulate_arx(a, b, nk, y0, u):
    return arx_predict(a, b, nk, y0, u, simulate=True)


def io(log: ww.Log, vessel: ww.Vessel):
    cols = core_columns(log, vessel)
    tau = _core.actuator_tau(vessel.to_core_json(), cols)
    u = np.column_stack([tau["x_n"], tau["y_n"]])
    y = np.column_stack([log["u_mps"], log["v_mps"]])
    return y, u


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("vessel")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    v = ww.load_vessel(a.vessel)
    rng = np.random.default_rng(1)
    train = trials(a.vessel, 1, design(rng, 40))
    valid = trials(a.vessel, 2, design(rng, 12))
    y, u = io(train, v)
    yv, uv = io(valid, v)
    dt = float(np.median(np.diff(train["time_s"])))
    best = None
    for na, nb in itertools.product((1, 2, 3), (1, 2, 3)):
        am, bm = regress(y, u, na, nb, 1)
        ys = simulate_arx(am, bm, 1, yv.copy(), uv)
        nrmse = np.sqrt(np.nanmean((ys - yv) ** 2, axis=0)) / np.std(yv, axis=0)
        score = float(nrmse.mean())
        print(f"na={na} nb={nb}: validation simulation NRMSE u {nrmse[0]:.3f} v {nrmse[1]:.3f}")
        if best is None or score < best[0]:
            best = (score, na, nb, am, bm, nrmse)
    score, na, nb, am, bm, nrmse = best
    fmt = lambda m: "[" + ", ".join("[" + ", ".join(f"{x:.10e}" for x in r) + "]" for r in m) + "]"  # noqa: E731
    with open(a.output, "w") as f:
        f.write(f"# 2x2 MIMO ARX model of {a.vessel} (thesis §4.4), fitted by scripts/fit_arx.py\n")
        f.write("# from 40 simulated setpoint steps of 25 s in calm water; inputs tau_x,\n")
        f.write("# tau_y [N] from the estimators' thruster model, outputs u, v [m/s].\n")
        f.write(f"# validation (12 other segments), simulation NRMSE: u {nrmse[0]:.3f}, "
                f"v {nrmse[1]:.3f}\n")
        f.write(f'vessel = "{a.vessel}"\ndt_s = {dt}\nna = {na}\nnb = {nb}\nnk = 1\n')
        f.write("a = [" + ", ".join(fmt(m) for m in am) + "]\n")
        f.write("b = [" + ", ".join(fmt(m) for m in bm) + "]\n")
    print(f"chose na={na} nb={nb}; wrote {a.output}")


if __name__ == "__main__":
    main()
