"""Chooses the advice's prior share of the lumped force for the waves (the core's
``advice::WAVE_SHARE``; the current and the wind share the rest equally).

At one heading the data cannot say how much of the lumped force is current, wind or waves,
and the advice's prediction of the force bow-on needs a split (crates/windward-core/src/
advice.rs). For each candidate share, over the presets that can hold station obliquely
(thesis-30ft, cruiser-50ft, supply), the bench's five kinds of weather at their nominal
sizes (``bench.NOMINAL``; in ``crossed`` the wind 90 deg from the current) and the weather
30-150 deg off the bow, the weather is planted through the vessel's own model, its lumped
force at the heading is given to the advisor as the estimate, and the saving it predicts
for its suggested heading is set against the saving the planted weather gives there (the
same allocation, the true force at that heading). Prints per share and kind of weather the
mean absolute error of the saving (points) and, where the weather comes from one direction,
of the suggested heading against it; picks the share with the least mean saving error over
all cells. The held-out boats (tests/data/vessels) are printed beside it, not used.

Run: ``python scripts/tune_advice_shares.py``; its output is docs/tune_advice_shares.txt.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

import windward as ww
from windward import _core
from windward.bench import NOMINAL, WEATHER_KINDS

SHARES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.33)
RELATIVE_DEG = (30.0, 60.0, 90.0, 120.0, 150.0)
VESSELS = ("thesis-30ft", "cruiser-50ft", "supply")
HELD_OUT = Path(__file__).resolve().parents[1] / "tests/data/vessels"
#: the held-out boats' weather as benchmarks/heldout_boats.py has it: current, wind, waves
HELD_OUT_WEATHER = {"rib-7m": (0.2, 5.0, 40.0), "yacht-15m": (0.2, 8.0, 300.0),
                    "ferry-40m": (0.4, 10.0, 3000.0)}


def weather(kind: str, nominal: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """Current m/s, wind m/s, wave drift N, and the wind's direction off the current's (rad),
    as the bench's scenario of that kind of weather has them (``bench.scenario_of``)."""
    cur, wind, wave = nominal
    if kind == "light":
        return 0.15 * cur, 0.15 * wind, 0.0, 0.0
    if kind == "current":
        return cur, 0.0, 0.0, 0.0
    if kind == "gusty-waves":
        return 0.0, wind, wave, 0.0
    if kind == "crossed":
        return cur, wind, 0.0, 0.5 * np.pi
    return cur, wind, wave, 0.0  # aligned


def lumped_ne(vj: str, k: float, heading: float, c: float, w: float, wave: float,
              wind_off: float) -> np.ndarray:
    """The lumped force (NED, where it pushes) on the boat at rest at ``heading`` with the
    current and the waves from 0 deg and the wind from ``wind_off``: the vessel's own model
    (damping, windage, the wave drift through the hull's abeam ratio k)."""
    cur_to, wind_to = np.pi, wind_off + np.pi
    f = _core.force_balance(vj, np.array([heading]), np.zeros(1), np.zeros(1), np.zeros(1),
                            [c * np.cos(cur_to), c * np.sin(cur_to)],
                            [w * np.cos(wind_to), w * np.sin(wind_to)])
    x, y = float(f["weather_x_n"][0]), float(f["weather_y_n"][0])
    cs, sn = np.cos(heading), np.sin(heading)
    dn, de = wave * np.cos(cur_to), wave * np.sin(cur_to)  # the waves' drift, from 0 deg
    x += cs * dn + sn * de
    y += k * (-sn * dn + cs * de)
    return np.array([cs * x - sn * y, sn * x + cs * y])


def advise(vj: str, force_ne: np.ndarray, heading: float, share: float | None) -> dict:
    frm = np.arctan2(-force_ne[1], -force_ne[0])
    a = _core.advise(vj, np.array([frm]), np.array([np.hypot(*force_ne)]),
                     np.array([1], dtype=np.uint8), np.array([heading]), 0.0, share)
    return {key: float(v[0]) for key, v in a.items()}


def cell(vessel: ww.Vessel, kind: str, nominal, rel_deg: float, share: float | None
         ) -> tuple[float, float]:
    """(predicted minus true saving in points, suggested heading minus the weather's
    direction in deg, NaN in crossed weather) for the weather ``rel_deg`` off the bow."""
    vj, k = vessel.to_core_json(), vessel.wave_drift_abeam_ratio
    c, w, wave, off = weather(kind, nominal)
    heading = -np.radians(rel_deg)  # the weather (the current) from 0 deg
    f = lumped_ne(vj, k, heading, c, w, wave, off)
    a = advise(vj, f, heading, share)
    there = a["suggested_heading_rad"]
    truth = advise(vj, lumped_ne(vj, k, there, c, w, wave, off), there, share)
    true_saving = 100.0 * (1.0 - truth["thrust_now_n"] / a["thrust_now_n"])
    err_h = float(np.degrees(np.angle(np.exp(1j * there)))) if off == 0.0 else np.nan
    return a["thrust_saving_pct"] - true_saving, err_h


def main() -> None:
    presets = {v: ww.load_vessel(v) for v in VESSELS}
    held = {n: ww.load_vessel(tomllib.loads((HELD_OUT / f"{n}.toml").read_text()))
            for n in HELD_OUT_WEATHER}
    best = None
    print("wave share | per kind of weather: mean |saving error| (points) / mean |heading "
          "error| (deg) | all presets | held-out boats (not used)")
    for share in SHARES:
        per = {kind: [cell(v, kind, NOMINAL[name], r, share) for name, v in presets.items()
                      for r in RELATIVE_DEG] for kind in WEATHER_KINDS}
        every = np.array([e for errs in per.values() for e in errs])
        score = float(np.nanmean(np.abs(every[:, 0])))
        out = [np.array([cell(v, kind, HELD_OUT_WEATHER[n], r, share) for r in RELATIVE_DEG])
               for n, v in held.items() for kind in ("aligned",)]
        held_err = float(np.mean([np.nanmean(np.abs(o[:, 0])) for o in out]))
        print(f"{share:10.2f} | " + "  ".join(
            f"{kind} {np.nanmean(np.abs(np.array(e)[:, 0])):4.1f}/"
            f"{np.nanmean(np.abs(np.array(e)[:, 1])):4.1f}" if kind != "crossed" else
            f"{kind} {np.nanmean(np.abs(np.array(e)[:, 0])):4.1f}/ -  "
            for kind, e in per.items())
            + f" | {score:5.2f} points, {np.nanmean(np.abs(every[:, 1])):4.1f} deg"
            + f" | {held_err:5.2f} points")
        if best is None or score < best[1]:
            best = (share, score)
    print(f"chosen: wave share {best[0]:g} (least mean saving error over the presets' cells, "
          f"{best[1]:.2f} points)")


if __name__ == "__main__":
    main()
