"""Cross-check against another simulator: Fossen's supply vessel in PythonVehicleSimulator,
under its own DP controller, turns 90 deg in a current; windward estimates from its log.

``python benchmarks/cross_pvs_turn.py PATH [--seeds N]``, PATH a checkout of
github.com/cybergalactic/PythonVehicleSimulator (MIT licence; imported from there, not
copied here). Its supply model (`supply.py`: linear damping of the velocity relative to the
current, six fixed thrusters with quadratic maps, forward Euler) and its nonlinear PID DP
(`DPpolePlacement`, the heading reference low-pass filtered over 25 s) run at 20 Hz; the
log has windward's schema at 10 Hz, with GNSS (0.3 m, 30 s Gauss-Markov), compass (0.3 deg),
velocity (0.03 m/s) and yaw-rate (0.2 deg/s) noise, and the commanded shaft speeds. The
truth is the current's force `D (u_c, v_c, 0)` (body), turned to NED.

Each run holds for 300 s, turns the heading setpoint by 90 deg, and holds 600 s more, at
four (initial heading, current direction) pairs, 0.5 m/s. windward is told two models:
`preset` (windward's `supply`: Fossen's masses, thrusters and linear damping, plus windward's
estimates of quadratic damping that his model does not have) and `pvs` (the same with the
quadratic terms 0, his model exactly). Prints the medians over runs of: the time after the
turn command until the error stays within 10 deg, the p95 error in the 120 s after it, and
the median error in the steady holds before and long after.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

import windward as ww
from windward.estimate import circular_error_deg

T_TURN_S = 300.0
DURATION_S = 900.0
CASES = ((0.0, 70.0), (0.0, 250.0), (30.0, 150.0), (0.0, 110.0))  # heading, current from
METHODS = ["kalman", "kalman-ned", "passive-observer", "baseline"]
#: Fossen's order of the thrusters: bow tunnels, stern tunnels, right main, left main
PVS_IDS = ("bow1", "bow2", "stern1", "stern2", "main_stbd", "main_port")


def simulate(supply_class: type, psi0_deg: float, beta_deg: float, seed: int,
             vc_mps: float = 0.5, dt: float = 0.05) -> pd.DataFrame:
    """A log of his supply vessel under his DP: windward's columns and the truth."""
    rng = np.random.default_rng(seed)
    veh = supply_class("DPcontrol", 0.0, 0.0, psi0_deg, vc_mps, beta_deg)
    eta, nu, n_actual = np.zeros(6), np.zeros(6), np.zeros(6)
    eta[5] = math.radians(psi0_deg)
    veh.x_d, veh.y_d, veh.psi_d = 0.0, 0.0, eta[5]
    gnss, a = np.zeros(2), math.exp(-0.1 / 30.0)
    rows = []
    every = round(0.1 / dt)
    for k in range(round(DURATION_S / dt)):
        t = k * dt
        if abs(t - T_TURN_S) < dt / 2:
            veh.ref[2] = math.radians(psi0_deg + 90.0)
        n_cmd = veh.DPcontrol(eta, nu, dt)
        if k % every == 0:
            psi = eta[5]
            cur = veh.D3 @ np.array([vc_mps * math.cos(veh.beta_c - psi),
                                     vc_mps * math.sin(veh.beta_c - psi), 0.0])
            f_n = math.cos(psi) * cur[0] - math.sin(psi) * cur[1]
            f_e = math.sin(psi) * cur[0] + math.cos(psi) * cur[1]
            gnss = a * gnss + math.sqrt(1 - a * a) * 0.3 * rng.standard_normal(2)
            row = {"time_s": round(t, 3), "north_m": eta[0] + gnss[0],
                   "east_m": eta[1] + gnss[1],
                   "heading_deg": (math.degrees(psi) + 0.3 * rng.standard_normal()) % 360.0,
                   "u_mps": nu[0] + 0.03 * rng.standard_normal(),
                   "v_mps": nu[1] + 0.03 * rng.standard_normal(),
                   "r_dps": math.degrees(nu[5]) + 0.2 * rng.standard_normal(),
                   "true_weather_from_deg": math.degrees(math.atan2(-f_e, -f_n)) % 360.0}
            row |= {f"{tid}_shaft_rpm": float(n) for tid, n in zip(PVS_IDS, n_cmd, strict=True)}
            rows.append(row)
        nu, n_actual = veh.dynamics(eta, nu, n_actual, n_cmd, dt)
        psi = eta[5]
        eta[0] += dt * (math.cos(psi) * nu[0] - math.sin(psi) * nu[1])
        eta[1] += dt * (math.sin(psi) * nu[0] + math.cos(psi) * nu[1])
        eta[5] += dt * nu[5]
    return pd.DataFrame(rows)


def scores(weather_from_deg: np.ndarray, frame: pd.DataFrame) -> dict[str, float]:
    t = frame["time_s"].to_numpy()
    err = np.abs(circular_error_deg(weather_from_deg, frame["true_weather_from_deg"].to_numpy()))
    after = t >= T_TURN_S
    bad = np.flatnonzero(after & ~(err <= 10.0))
    return {"settle_10_s": 0.0 if len(bad) == 0 else float(t[bad[-1]] - T_TURN_S + 0.1),
            "p95_after_turn_deg": float(np.percentile(err[after & (t < T_TURN_S + 120)], 95)),
            "before_deg": float(np.median(err[(t > T_TURN_S - 120) & (t < T_TURN_S)])),
            "late_deg": float(np.median(err[t > T_TURN_S + 300]))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("path", type=Path, help="a checkout of PythonVehicleSimulator")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    sys.path.insert(0, str(args.path / "src"))
    from python_vehicle_simulator.vehicles.supply import supply

    pvs = ww.load_vessel("supply").model_dump(mode="python")
    pvs["damping"].update(surge_quadratic_ahead=0.0, surge_quadratic_astern=0.0,
                          sway_quadratic=0.0, yaw_quadratic=0.0)
    pvs["name"] = "supply-pvs"
    models = {"preset": ww.load_vessel("supply"), "pvs": ww.load_vessel(pvs)}
    rows = []
    for psi0, beta in CASES:
        for seed in range(args.seeds):
            frame = simulate(supply, psi0, beta, seed)
            log = ww.Log(frame.drop(columns=["true_weather_from_deg"]), {})
            for model_name, model in models.items():
                for method, r in ww.estimate(log, model, methods=METHODS).items():
                    rows.append({"model": model_name, "method": method,
                                 **scores(r.weather_from_deg, frame)})
    table = pd.DataFrame(rows).groupby(["model", "method"]).median().round(1)
    print(f"{len(CASES) * args.seeds} runs; medians:")
    print(table.to_string())


if __name__ == "__main__":
    main()
