"""The benchmark: a Monte Carlo matrix of station-keeping runs with truth, every method scored.

``windward bench [--quick] [--workers N] [--seed S] -o DIR`` (or :func:`run_bench`) simulates
the matrix with ``simulate_many`` (all cores), runs the batch estimators on every log with the
model under test (threads; the core releases the GIL), scores them against
``true_weather_from_deg`` and writes ``report.md``, ``cells.csv`` and pictures. Deterministic
for a seed. The matrix:

* vessels thesis-30ft, cruiser-50ft, otter (bow or stern to the weather only: it has no sway
  force) and supply, each in its nominal weather (docs/vessels.md);
* weather: current only; wind and current from one direction; wind 90° from the current; gusty
  wind with waves; light weather near the limit where the direction stops being observable;
* 12 headings relative to the weather (every 30°), and a 90° turn of the weather in mid-run;
* turns of the boat: 45°, 90° and 180° at 150 s with the weather at four oblique angles (45°,
  135°, 225°, 315° off the bow), aligned or crossed (the wind 90° from the current), on every
  vessel that can hold station obliquely (not the otter, which has no sway force), scored
  against the sharp truth ``true_weather_from_10s_deg`` (a 10 s average keeps the turn) by
  the settle time after the turn command (until the error stays within 10°) and the p95
  error in the 120 s after it; and beside each 90° turn its control, the same weather and
  seed held at the turn's final heading from the start (no turn), scored by the same
  metrics from the same time: what they give without any turn (the sharp truth's gusts);
* the estimators' model: exact; identified from simulated trials (starting from a perturbed
  base); perturbed (±30 % masses and damping, ±20 % thrust gain per drive, ahead and astern
  independently); and the thesis' generality test, the 30 ft model on the 50 ft boat (§5.4).
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.angles import compass_deg
from windward.config import Vessel, load_scenario, load_vessel
from windward.estimate import EstimateResult, circular_error_deg, estimate
from windward.log import Log
from windward.perturb import IDENTIFIABLE, perturbed_vessel

NOMINAL = {  # current m/s, wind m/s, wave drift N: each preset's nominal weather
    "thesis-30ft": (0.25, 3.0, 60.0),
    "cruiser-50ft": (0.22, 3.0, 150.0),
    "otter": (0.3, 2.0, 5.0),
    "supply": (0.5, 10.0, 6.0e4),
}
WEATHER_KINDS = ("current", "aligned", "crossed", "gusty-waves", "light")
MODEL_KINDS = ("exact", "identified", "perturbed", "calibrated", "generality")
THESIS = {"thesis (best, §7)": 45.0, "thesis trivial baseline (§5.1)": 40.0}


@dataclass(frozen=True)
class Cell:
    vessel: str
    weather: str
    relative_deg: float
    seed: int
    change: bool = False
    turn_deg: float = 0.0  # the boat turns by this much at TURN_TIME_S
    #: a turn's control: no turn, the heading already the turn's final one (relative_deg is
    #: then the final relative heading), scored by the turn metrics from TURN_TIME_S
    control: bool = False

    @property
    def duration_s(self) -> float:
        return 480.0 if self.change else 300.0


TURN_TIME_S = 150.0
TURNS_DEG = (45.0, 90.0, 180.0)
TURN_RELATIVE_DEG = (45.0, 135.0, 225.0, 315.0)
#: wind, current and waves from one direction, and the wind 90° from the current
TURN_WEATHER = ("aligned", "crossed")


def matrix(quick: bool, seeds: int | None = None, controls: bool = False) -> list[Cell]:
    """The cells of the full matrix, or of the quick representative subset; with
    ``controls`` also each 90° turn's control (:class:`Cell`, ``control``)."""
    if quick:
        vessels, kinds, rel, n = ["thesis-30ft", "supply"], ["aligned", "crossed"], \
            [0.0, 90.0, 180.0, 270.0], seeds or 1
    else:
        vessels, kinds, rel, n = list(NOMINAL), list(WEATHER_KINDS), \
            [30.0 * i for i in range(12)], seeds or 2
    cells = []
    for v in vessels:
        for s in range(n):
            for k in kinds:
                for r in (rel if v != "otter" else [0.0, 180.0]):
                    cells.append(Cell(v, k, r, s))
            cells.append(Cell(v, "aligned", 0.0, s, change=True))
            if v == "otter":  # no sway force: it cannot hold obliquely to the weather
                continue
            for turn in ((90.0,) if quick else TURNS_DEG):
                for r in ((45.0, 315.0) if quick else TURN_RELATIVE_DEG):
                    for k in (("aligned",) if quick else TURN_WEATHER):
                        cells.append(Cell(v, k, r, s, turn_deg=turn))
                        if controls and turn == 90.0:
                            cells.append(Cell(v, k, compass_deg(r - turn), s, control=True))
    return cells


def scenario_of(cell: Cell, base_seed: int) -> dict[str, Any]:
    """The scenario (a dict in the scenario schema) of a cell."""
    rng = np.random.default_rng([base_seed, cell.seed, zlib.crc32(cell.vessel.encode())])
    weather_from = float(rng.uniform(0.0, 360.0))
    heading = compass_deg(weather_from - cell.relative_deg)
    cur, wind, wave = NOMINAL[cell.vessel]
    k = cell.weather
    if k == "light":
        cur, wind, wave = 0.15 * cur, 0.15 * wind, 0.0
    d: dict[str, Any] = {
        "name": f"{cell.vessel}-{k}-{cell.relative_deg:.0f}-{cell.seed}"
                + ("-change" if cell.change else "")
                + (f"-turn{cell.turn_deg:.0f}" if cell.turn_deg else "")
                + ("-control" if cell.control else ""),
        "vessel": cell.vessel, "duration_s": cell.duration_s,
        "seed": int(rng.integers(0, 2**31)),
        "initial": {"heading_deg": heading}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": heading}],
        "current": {"speed_mps": cur if k != "gusty-waves" else 0.0,
                    "to_deg": compass_deg(weather_from + 180.0), "speed_std_mps": 0.05 * cur,
                    "direction_std_deg": 3.0},
        "wind": {"speed_mps": 0.0 if k == "current" else wind,
                 "from_deg": compass_deg(weather_from + (90.0 if k == "crossed" else 0.0)),
                 "gust_std_mps": (0.3 if k == "gusty-waves" else 0.15) * wind,
                 "direction_std_deg": 5.0},
        "waves": {"mean_force_n": wave if k in ("gusty-waves", "aligned") else 0.0,
                  "from_deg": weather_from, "oscillation_std_n": 0.4 * wave,
                  "slow_std_n_per_sqrt_s": 0.01 * wave, "slow_bound_n": 0.5 * wave},
    }
    if cell.change:
        d["weather_change"] = {"time_s": 0.5 * cell.duration_s, "turn_deg": 90.0}
    if cell.turn_deg:
        d["setpoints"].append({"time_s": TURN_TIME_S, "heading_deg": heading + cell.turn_deg})
    return d


def identified_models(vessels: list[str], base_seed: int) -> dict[str, tuple[Any, str]]:
    """Each vessel identified from simulated trials in light weather, starting from a
    perturbed base; (vessel or None, note) per name."""
    from windward import identify as idn

    out: dict[str, tuple[Any, str]] = {}
    for name in vessels:
        truth = load_vessel(name)
        rng = np.random.default_rng([base_seed, 7, len(name)])
        try:
            prog = idn.trials_program(truth)
            log = idn.simulate_trials(prog, seed=base_seed, weather={
                "current": {"speed_mps": 0.3 * NOMINAL[name][0], "to_deg": 45.0},
                "wind": {"speed_mps": 0.3 * NOMINAL[name][1], "from_deg": 200.0}})
            res = idn.identify(log, perturbed_vessel(truth, rng, IDENTIFIABLE))
            arx: dict[str, Any] | None = idn.fit_arx(log, res.vessel).to_core()
            note = "identified"
            try:  # an ARX model is usable only if its step responses are invertible
                _core.Estimator(json.dumps({"name": "arx", "arx": arx}),
                                res.vessel.to_core_json())
            except ValueError as e:
                arx, note = None, f"identified; no ARX model ({e})"
            out[name] = (res.vessel, note, arx)
        except Exception as e:  # noqa: BLE001 - reported in the report, not hidden
            out[name] = (None, f"identification failed: {e}", None)
    return out


def sweep_scenario(vessel: str, weather: str, base_seed: int) -> dict[str, Any]:
    """The calibration row's sweep (a dict in the scenario schema): the vessel holding station
    in that kind of weather while its heading steps +45, back, -45, back (200 s)."""
    d = scenario_of(Cell(vessel, weather, 0.0, 97), base_seed)
    h = d["initial"]["heading_deg"]
    d.update(name=f"{vessel}-{weather}-sweep", duration_s=200.0, setpoints=[
        {"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": h},
        {"time_s": 40.0, "heading_deg": h + 45.0}, {"time_s": 80.0, "heading_deg": h},
        {"time_s": 120.0, "heading_deg": h - 45.0}, {"time_s": 160.0, "heading_deg": h}])
    d.pop("weather_change", None)
    return d


def calibration_case(vessel: str, weather: str, base_seed: int) -> tuple[Log, list[Log]]:
    """The calibration row's sweep in one weather (:func:`sweep_scenario`) and that weather's
    cells (12 headings to the weather x 2 seeds), simulated: what the calibration
    diagnostics (benchmarks/calibration_*.py, scripts/tune_calibration_noise.py) fit and
    score."""
    from windward.sim import simulate_many

    sweep = simulate_many([load_scenario(sweep_scenario(vessel, weather, base_seed))])[0]
    cells = [Cell(vessel, weather, 30.0 * i, s) for s in range(2) for i in range(12)]
    return sweep, simulate_many([load_scenario(scenario_of(c, base_seed)) for c in cells])


def kalman_cell_metrics(model: Vessel, logs: list[Log]) -> list[dict[str, float]]:
    """`kalman` on each log with ``model``, scored against its truth (:func:`cell_metrics`)."""
    out = []
    for log in logs:
        r = estimate(log.without_truth(), model, methods=["kalman"])["kalman"]
        r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        out.append(cell_metrics(r, None))
    return out


def calibrated_models(vessels: list[str], perturbed: dict[str, Vessel], weathers: list[str],
                      base_seed: int, workers: int | None = None
                      ) -> dict[tuple[str, str], tuple[Vessel | None, str, float]]:
    """Each vessel's perturbed model calibrated (``windward calibrate``) from one simulated
    sweep of the heading (+45, back, -45, back; 200 s) in each kind of weather of the
    matrix: (vessel or None, note, seconds) per (vessel, weather). The otter is left out: it
    has no sway force, so it cannot hold station through a sweep of ±45° off the weather."""
    import time

    from windward.identify import calibrate
    from windward.sim import simulate_many

    out: dict[tuple[str, str], tuple[Vessel | None, str, float]] = {}
    jobs = [(v, k) for v in vessels for k in weathers if v != "otter"]
    scns = [load_scenario(sweep_scenario(v, k, base_seed)) for v, k in jobs]
    logs = simulate_many(scns, workers=workers) if scns else []
    for (v, k), log in zip(jobs, logs, strict=True):
        t0 = time.perf_counter()
        try:
            res = calibrate(log.without_truth(), perturbed[v], name=f"{v}-calibrated")
            out[(v, k)] = (res.vessel, "calibrated", time.perf_counter() - t0)
        except Exception as e:  # noqa: BLE001 - reported in the report, not hidden
            out[(v, k)] = (None, f"calibration failed: {e}", time.perf_counter() - t0)
    return out


#: Seeds of each payoff run (the quick bench: 1); its figures are medians over them.
PAYOFF_SEEDS = 6

#: `exact feed-forward` is a reference, not a mode a boat has: the simulator's own
#: environmental force fed forward at full gain (what perfect knowledge of the weather gives)
#: `weather-optimal + feed-forward` is both at once: the bow turned into the estimated
#: weather and the same estimate's force fed forward (what a boat that knows its weather would
#: do with it; each can be had alone)
PAYOFF_MODES = ("fixed", "feed-forward", "exact feed-forward", "weather-optimal",
                "weather-optimal + feed-forward")
#: the same two modes with the in-loop estimator on the boat as one sweep calibrated it
#: (`estimator_vessel`: the perturbed model after `windward calibrate`, its standard errors
#: as its uncertainty), what a boat that learnt itself from its own logs would have
CALIBRATED_MODES = ("feed-forward, calibrated model", "weather-optimal, calibrated model",
                    "weather-optimal + feed-forward, calibrated model")
#: the same with RTK positioning (:data:`PAYOFF_RTK_GNSS`) in place of the default GNSS:
#: with a position error of 0.3 m correlated over 30 s, the station keeper of a small boat
#: holds the position it measures, so its hold radius is that error's own p95 (0.73 m)
#: whatever it knows of the weather; with 2 cm it is the weather that moves the boat
RTK = ", RTK"
RTK_MODES = tuple(m + RTK for m in ("fixed", "feed-forward", "exact feed-forward",
                                     "feed-forward, calibrated model", "weather-optimal",
                                     "weather-optimal + feed-forward"))
#: RTK positioning: 2 cm per axis, correlated over 30 s (the simulator's GNSS error model)
PAYOFF_RTK_GNSS = {"noise_std_m": 0.02, "time_constant_s": 30.0}
#: the weather veers by 60° half way through a payoff run, long enough for the slowest
#: turner (the supply vessel, 0.42°/s) to bring its bow round and hold before and after
PAYOFF_DURATION_S = 960.0
PAYOFF_CHANGE_S = 480.0
#: the steady holds in which the hold's thrust is taken: the last 120 s before the veer and
#: the last 120 s of the run (each after the heading has come round)
PAYOFF_HOLD_S = 120.0
#: the uncertainty the in-loop estimator is told in the payoff runs: what `windward calibrate`
#: reports for a boat after one heading sweep (the calibration row's standard errors, medians
#: over vessels and weathers: `scripts/calibrated_uncertainty.py`); the steering angle, which
#: calibration does not fit, keeps the default rule's
CALIBRATED_UNCERTAINTY = {"gain_rel": 0.12, "reverse_factor_rel": 0.12}
#: ... and its idle thrusts ahead and astern, as shares of each drive's largest thrust ahead
CALIBRATED_IDLE_SHARE = (0.011, 0.011)


def payoff_scenario(vessel: str, weather: str, mode: str, seed: int, base_seed: int,
                    calibrated: Vessel | None = None) -> dict[str, Any]:
    """A payoff run: the vessel starts beam-on to its nominal weather, which veers by 60°
    at 480 s (960 s in all); the station keeper holds a fixed heading, feeds the Kalman
    filter's force forward, or turns the bow into the weather. The in-loop estimator is told the
    uncertainty a calibration sweep leaves (:data:`CALIBRATED_UNCERTAINTY`: 12 % gain, 12 %
    reverse factor, idle thrusts 1.1 % and 1.1 % of each drive's largest thrust); the boat
    itself is the preset. In the
    ``..., calibrated model`` modes the estimator runs on ``calibrated`` instead (its values
    and its standard errors: :data:`CALIBRATED_MODES`)."""
    d = scenario_of(Cell(vessel, weather, 90.0, seed), base_seed)
    boat = load_vessel(vessel)
    v = boat.model_dump(mode="json", exclude_none=True)
    for t, th in zip(v["thrusters"], boat.thrusters, strict=True):
        top = th.map.max_thrust_ahead_n
        ahead, astern = CALIBRATED_IDLE_SHARE
        t["uncertainty"] = CALIBRATED_UNCERTAINTY | {"idle_ahead_n": ahead * top,
                                                     "idle_astern_n": astern * top}
    d.update(name=f"{vessel}-{weather}-payoff-{mode}-{seed}", vessel=v,
             duration_s=PAYOFF_DURATION_S,
             weather_change={"time_s": PAYOFF_CHANGE_S, "turn_deg": 60.0})
    if mode.endswith(RTK):
        d["sensors"] = {"gnss_position": dict(PAYOFF_RTK_GNSS)}
        mode = mode.removesuffix(RTK)
    base_mode = mode.removesuffix(", calibrated model")
    d["controller"] = {
        "feed-forward": {"feed_forward": "kalman"},
        "exact feed-forward": {"feed_forward": "kalman", "feed_forward_exact": True},
        "weather-optimal": {"heading_mode": "weather-optimal"},
        "weather-optimal + feed-forward": {"heading_mode": "weather-optimal",
                                           "feed_forward": "kalman"}}.get(base_mode, {})
    if mode in CALIBRATED_MODES:
        if calibrated is None:
            raise ValueError(f"payoff mode {mode!r} needs the calibrated vessel")
        d["estimator_vessel"] = calibrated.model_dump(mode="json", exclude_none=True)
    return d


def payoff_metrics(log: Log) -> dict[str, float]:
    """From the truth: the 95 % hold radius (from 60 s on, and in the steady holds), the
    worst excursion in the 120 s after the weather veers, the recovery time (until the
    distance stays within the hold's p95 before the veer), mean summed |thrust| over the
    whole run and in the steady holds (the last :data:`PAYOFF_HOLD_S` before the veer and at
    the end), a fuel proxy (mean of the summed |thrust|^1.5, N^1.5: a propeller's power
    goes as thrust^1.5 at zero speed), the time the allocation spent saturated, and, with
    an estimator in the loop, the share of the time from 60 s on that its estimate lies
    within 10 deg of the sharp truth (``true_weather_from_10s_deg``; through the boat's own
    turns and the veer; NaN without one); and the same share for the 60 s truth
    (``true_weather_from_deg``): what a perfect estimate of the minute's mean force would
    score against the sharp truth, the reference for the estimate's share."""
    f = log.frame
    t = f["time_s"].to_numpy()
    dist = np.hypot(f["true_north_m"], f["true_east_m"]).to_numpy()
    thrust = f[[c for c in f.columns if c.startswith("true_") and c.endswith("_thrust_n")
                and c not in ("true_weather_force_n", "true_wave_force_n")]].abs().to_numpy()
    summed = thrust.sum(axis=1)
    before = dist[(t >= 60.0) & (t < PAYOFF_CHANGE_S)]
    after = (t >= PAYOFF_CHANGE_S) & (t < PAYOFF_CHANGE_S + 120.0)
    bound = float(np.percentile(before, 95))
    hold = (((t >= PAYOFF_CHANGE_S - PAYOFF_HOLD_S) & (t < PAYOFF_CHANGE_S))
            | (t >= t[-1] - PAYOFF_HOLD_S))
    bad = np.flatnonzero((t >= PAYOFF_CHANGE_S) & (dist > bound))
    return {"hold_p95_m": float(np.percentile(dist[t >= 60.0], 95)),
            "hold_p95_steady_m": float(np.percentile(dist[hold], 95)),
            "worst_after_change_m": float(dist[after].max()),
            "recovery_s": 0.0 if len(bad) == 0 else float(t[bad[-1]] - PAYOFF_CHANGE_S),
            "thrust_mean_n": float(summed.mean()),
            "thrust_hold_n": float(summed[hold].mean()),
            "fuel_proxy": float((thrust ** 1.5).sum(axis=1).mean()),
            "saturated_share": float(f["alloc_saturated"].mean()),
            "est_within_10_share": _within_share(f, t >= 60.0, 10.0),
            "truth_60s_within_10_share": _within_share(f, t >= 60.0, 10.0,
                                                       "true_weather_from_deg")}


def _within_share(f: pd.DataFrame, rows: np.ndarray, bound_deg: float,
                  column: str = "est_weather_from_deg") -> float:
    """The share of ``rows`` whose direction in ``column`` (the in-loop estimate by default)
    is within ``bound_deg`` of the sharp truth (a direction not given counts as outside);
    NaN for a log without that column."""
    if column not in f.columns:
        return math.nan
    err = np.abs(circular_error_deg(f[column].to_numpy()[rows],
                                    f["true_weather_from_10s_deg"].to_numpy()[rows]))
    return float(np.mean(np.where(np.isfinite(err), err, np.inf) <= bound_deg))


def payoff_table(base_seed: int, quick: bool, workers: int | None = None,
                 calib: dict[tuple[str, str], tuple[Vessel | None, str, float]] | None = None
                 ) -> pd.DataFrame:
    """Every vessel that can turn freely (not the otter) in aligned and crossed weather,
    each mode, 1 (quick) or :data:`PAYOFF_SEEDS` seeds; medians over the seeds, and of each
    seed's ratio to fixed on the same seed (the same gusts and sensor noise). With ``calib``
    (:func:`calibrated_models`) also the :data:`CALIBRATED_MODES` of each vessel and weather
    that calibrated; and the :data:`RTK_MODES`, whose ratios are to ``fixed, RTK``."""
    from windward.sim import simulate_many

    vessels = ["thesis-30ft", "supply"] if quick else ["thesis-30ft", "cruiser-50ft", "supply"]
    calib = calib or {}

    def model(v: str, k: str) -> Vessel | None:
        return calib.get((v, k), (None,))[0]

    runs = [(v, k, m, s) for v in vessels for k in ("aligned", "crossed")
            for m in PAYOFF_MODES + tuple(c for c in CALIBRATED_MODES if model(v, k))
            + tuple(c for c in RTK_MODES if model(v, k) or "calibrated" not in c)
            for s in range(1 if quick else PAYOFF_SEEDS)]
    logs = simulate_many([load_scenario(payoff_scenario(*r, base_seed, model(r[0], r[1])))
                          for r in runs], workers=workers)
    rows = pd.DataFrame([{"vessel": v, "weather": k, "mode": m, "seed": s, **payoff_metrics(lg)}
                         for (v, k, m, s), lg in zip(runs, logs, strict=True)])
    # each mode's ratio to the fixed heading with the same positioning
    rows["positioning"] = np.where(rows["mode"].str.endswith(RTK), "rtk", "gnss")
    keys = ["vessel", "weather", "positioning", "seed"]
    fixed = rows[rows["mode"].isin(["fixed", "fixed" + RTK])].set_index(keys)
    at = pd.MultiIndex.from_frame(rows[keys])
    for col in ("hold_p95_m", "hold_p95_steady_m", "worst_after_change_m", "thrust_mean_n",
                "thrust_hold_n"):
        rows[f"{col} / fixed"] = rows[col].to_numpy() / fixed[col].reindex(at).to_numpy()
    return rows.drop(columns="positioning").groupby(
        ["vessel", "weather", "mode"], sort=False).median(numeric_only=True).drop(columns="seed")


def cell_metrics(r: EstimateResult, change_time_s: float | None,
                 turn_time_s: float | None = None,
                 sharp_truth_deg: np.ndarray | None = None) -> dict[str, float]:
    """The result's metrics plus, for a weather change, the time after it until the error
    stays within 22.5 deg (and 10 deg); for a turn of the boat, against the sharp truth, the
    time after the turn command until the error stays within 10 deg and the p95 error in the
    120 s after it."""
    m = r.metrics()
    if turn_time_s is not None and sharp_truth_deg is not None:
        t = r.time_s - r.time_s[0]
        err = np.abs(circular_error_deg(r.weather_from_deg, sharp_truth_deg))
        err = np.where(np.isfinite(err), err, np.inf)
        after = t >= turn_time_s
        bad = np.flatnonzero(after & (err > 10.0))
        m["turn_settle_10_s"] = (0.0 if len(bad) == 0 else math.inf if bad[-1] == len(err) - 1
                                 else float(t[bad[-1] + 1] - turn_time_s))
        win = after & (t < turn_time_s + 120.0)
        m["turn_p95_error_deg"] = float(np.percentile(err[win], 95)) if win.any() else math.nan
    err = np.abs(circular_error_deg(r.weather_from_deg, r.truth_from_deg))
    conv = np.flatnonzero(np.asarray(r.status != "converging"))
    if len(conv):
        sel = np.arange(conv[0], len(err))
        ok = sel[np.asarray(r.status[sel] == "ok") & np.isfinite(err[sel])]
        # how far off the estimates are that say "ok", in their own sigmas
        m["ok_share"] = len(ok) / len(sel)
        m["doubt_share"] = float(np.mean(np.asarray(r.status[sel] == "model-doubt")))
        m["ok_error_over_sigma"] = (float(np.median(err[ok] / np.maximum(r.sigma_deg[ok],
                                                                            1e-9)))
                                    if len(ok) else math.nan)
    if change_time_s is not None:
        t = r.time_s - r.time_s[0]
        after = t >= change_time_s
        err = np.abs(circular_error_deg(r.weather_from_deg, r.truth_from_deg))
        err = np.where(np.isfinite(err), err, np.inf)
        for bound, key in ((22.5, "reconverge_22_5_s"), (10.0, "reconverge_10_s")):
            bad = np.flatnonzero(after & (err > bound))
            if len(bad) == 0:
                m[key] = 0.0
            elif bad[-1] == len(err) - 1:
                m[key] = math.inf
            else:
                m[key] = float(t[bad[-1] + 1] - change_time_s)
    return m


def run_bench(out_dir: str | Path, *, quick: bool = False, workers: int | None = None,
              seed: int = 0, seeds: int | None = None,
              progress: Callable[[str, int, int], None] | None = None) -> pd.DataFrame:
    """Runs the matrix and writes the report; returns the table of cell metrics."""
    from windward.sim import simulate_many

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cells = matrix(quick, seeds, controls=True)
    say = progress or (lambda what, i, n: None)
    vessels = sorted({c.vessel for c in cells})
    say("identifying vessels from simulated trials", 0, 1)
    ident = identified_models(["thesis-30ft"] if quick else vessels, seed)
    say("identifying vessels from simulated trials", 1, 1)
    scns = [load_scenario(scenario_of(c, seed)) for c in cells]
    logs: list[Log] = []
    batch = 16
    for i in range(0, len(scns), batch):
        logs += simulate_many(scns[i:i + batch], workers=workers)
        say("simulating", min(i + batch, len(scns)), len(scns))
    nominal = {v: load_vessel(v) for v in vessels}
    # the exact model is the simulator's own: known exactly, so sigma holds only what the
    # data leave open; the perturbed and generality models have the default uncertainty of
    # a boat whose map nobody measured; the identified ones their standard errors
    exact = {v: nominal[v].exactly_known() for v in vessels}
    rng = np.random.default_rng([seed, 99])
    perturbed = {v: perturbed_vessel(nominal[v], rng) for v in vessels}
    say("calibrating the perturbed models from simulated sweeps", 0, 1)
    calib = calibrated_models(vessels, perturbed, sorted({c.weather for c in cells}), seed,
                              workers)
    say("calibrating the perturbed models from simulated sweeps", 1, 1)
    from windward.estimate import arx_presets

    def models_for(cell: Cell) -> list[tuple[str, Vessel, Any]]:
        v = cell.vessel
        arx_id = ident.get(v, (None, "", None))[2]
        ms = [("exact", exact[v], None if v in arx_presets() else arx_id),
              ("perturbed", perturbed[v], arx_id)]
        if cell.turn_deg or cell.control:  # turns: the exact and the perturbed model
            return ms
        if ident.get(v, (None,))[0] is not None:
            ms.append(("identified", ident[v][0], arx_id))
        if calib.get((v, cell.weather), (None,))[0] is not None:
            ms.append(("calibrated", calib[(v, cell.weather)][0], None))
        if v == "cruiser-50ft":
            ms.append(("generality", nominal["thesis-30ft"], None))
        return ms

    def score(i: int) -> list[dict[str, Any]]:
        cell, log = cells[i], logs[i]
        rows = []
        boat = log.without_truth()
        truth = log["true_weather_from_deg"].to_numpy()
        sharp = log["true_weather_from_10s_deg"].to_numpy()
        force = float(log["true_weather_force_n"].mean())
        for kind, model, arx in models_for(cell):
            methods = "all" if (arx is not None or model.name in arx_presets()) else [
                "baseline", "baseline-gain-free", "passive-observer", "disturbance-velocity",
                "kalman", "kalman-ned"]
            res = estimate(boat, model, methods=methods, arx=arx)
            for name, r in res.items():
                r.truth_from_deg = truth
                m = cell_metrics(r, 0.5 * cell.duration_s if cell.change else None,
                                 TURN_TIME_S if cell.turn_deg or cell.control else None,
                                 sharp)
                rows.append({"vessel": cell.vessel, "weather": cell.weather,
                             "relative_deg": cell.relative_deg, "seed": cell.seed,
                             "change": cell.change, "turn_deg": cell.turn_deg,
                             "control": cell.control,
                             "model": kind, "method": name, "force_n": force, **m})
        return rows

    rows: list[dict[str, Any]] = []
    with ThreadPoolExecutor(max_workers=workers or None) as pool:
        for k, part in enumerate(pool.map(score, range(len(cells)))):
            rows += part
            say("estimating", k + 1, len(cells))
    table = pd.DataFrame(rows)
    table.to_csv(out / "cells.csv", index=False)
    say("payoff runs: fixed, feed-forward, weather-optimal", 0, 1)
    payoff = payoff_table(seed, quick, workers, calib)
    payoff.to_csv(out / "payoff.csv")
    say("payoff runs: fixed, feed-forward, weather-optimal", 1, 1)
    say("writing the report", 0, 1)
    write_report(table, out, ident, quick=quick, seed=seed, n_cells=len(cells), calib=calib,
                 payoff=payoff)
    say("writing the report", 1, 1)
    return table


def _agg(df: pd.DataFrame) -> pd.DataFrame:
    g = df.groupby("method", sort=False)
    return pd.DataFrame({
        "median error [deg]": g["median_error_deg"].median(),
        "p95 error [deg]": g["p95_error_deg"].median(),
        "to 22.5 deg [s]": g["time_to_22_5_s"].median(),
        "to 10 deg [s]": g["time_to_10_s"].median(),
        "±1σ coverage": g["coverage_1sigma"].mean(),
        "unobservable": g["unobservable_share"].mean(),
    })


def steady_cells(table: pd.DataFrame) -> pd.DataFrame:
    """The cells with neither a change of the weather nor a turn of the boat (nor a turn's
    control)."""
    turn = table["turn_deg"] if "turn_deg" in table else 0.0
    control = table["control"].astype(bool) if "control" in table else False
    return table[~table["change"] & (turn == 0.0) & ~control]


def turn_controls(table: pd.DataFrame, turn_deg: float = 90.0) -> pd.DataFrame:
    """Per model, method, vessel and weather, the turns of one size beside their controls
    (the same weather and seed held at the final heading, no turn): the share of each that
    settles within 30 s and keeps p95 <= 15 deg, and how many of the turns miss a target
    that their control meets (the misses the turn itself causes)."""
    if "control" not in table:
        return pd.DataFrame()
    turns = table[table["turn_deg"] == turn_deg].copy()
    ctrl = table[table["control"].astype(bool)].copy()
    if not len(turns) or not len(ctrl):
        return pd.DataFrame()
    turns["final_deg"] = compass_deg(turns["relative_deg"].to_numpy() - turn_deg)
    key = ["model", "method", "vessel", "weather", "seed"]
    both = turns.merge(ctrl, left_on=key + ["final_deg"], right_on=key + ["relative_deg"],
                       suffixes=("", "_control"))
    for k, col, bound in (("settle", "turn_settle_10_s", 30.0),
                          ("p95", "turn_p95_error_deg", 15.0)):
        both[f"{k}_turn"] = both[col] <= bound
        both[f"{k}_control"] = both[f"{col}_control"] <= bound
        both[f"{k}_caused"] = both[f"{k}_control"] & ~both[f"{k}_turn"]
    g = both.groupby(["model", "method", "vessel", "weather"], sort=True)
    return pd.DataFrame({
        "cells": g.size(),
        "settled ≤ 30 s, turns": g["settle_turn"].mean(),
        "settled ≤ 30 s, controls": g["settle_control"].mean(),
        "settle misses the turn causes": g["settle_caused"].sum(),
        "p95 ≤ 15°, turns": g["p95_turn"].mean(),
        "p95 ≤ 15°, controls": g["p95_control"].mean(),
        "p95 misses the turn causes": g["p95_caused"].sum(),
    }).astype({"cells": int, "settle misses the turn causes": int,
               "p95 misses the turn causes": int})


def turn_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per model, method and size of the turn: the median settle time after the turn (until
    within 10 deg of the sharp truth), its worst cell, and the median p95 error in the 120 s
    after the turn."""
    t = table[table["turn_deg"] > 0]
    g = t.groupby(["model", "method", "turn_deg"], sort=False)
    return pd.DataFrame({"cells": g.size(),
                         "settle, median [s]": g["turn_settle_10_s"].median(),
                         "settle, worst [s]": g["turn_settle_10_s"].max(),
                         "share settled ≤ 30 s": g["turn_settle_10_s"].apply(
                             lambda x: float(np.mean(x <= 30.0))),
                         "p95 after, median [deg]": g["turn_p95_error_deg"].median(),
                         "share p95 ≤ 15°": g["turn_p95_error_deg"].apply(
                             lambda x: float(np.mean(x <= 15.0)))}).astype({"cells": int})


def turn_by_vessel(table: pd.DataFrame, turn_deg: float = 90.0) -> pd.DataFrame:
    """The exact model's turns of one size, per method, vessel and weather: the worst settle
    time and the worst p95 error after the turn (the targets hold on every vessel and
    weather or they do not)."""
    t = table[(table["turn_deg"] == turn_deg) & (table["model"] == "exact")
              & table["method"].isin(["kalman", "kalman-ned", "passive-observer"])]
    g = t.groupby(["method", "vessel", "weather"], sort=True)
    return pd.DataFrame({"cells": g.size(),
                         "settle, worst [s]": g["turn_settle_10_s"].max(),
                         "p95 after, worst [deg]": g["turn_p95_error_deg"].max()}
                        ).astype({"cells": int})


def _control_md(table: pd.DataFrame) -> str:
    c = turn_controls(table)
    if not len(c):
        return "(no controls in this run)"
    c = c.reset_index()
    c = c[(c["model"] == "exact") & c["method"].isin(["kalman", "kalman-ned"])]
    return _md(c.assign(row=lambda d: d["method"] + " / " + d["vessel"] + " / " + d["weather"])
               .set_index("row").drop(columns=["model", "method", "vessel", "weather"]),
               "method / vessel / weather")


def summary_table(table: pd.DataFrame) -> pd.DataFrame:
    """One screen: each method on the exact model (steady cells), re-convergence after the
    weather's 90° turn, and the median error with the perturbed and identified models."""
    steady = steady_cells(table)
    s = _agg(steady[steady["model"] == "exact"])
    ch = table[table["change"] & (table["model"] == "exact")]
    if len(ch) and "reconverge_22_5_s" in ch:
        s["re-converge 22.5 deg [s]"] = ch.groupby("method")["reconverge_22_5_s"].median()
        s["re-converge 10 deg [s]"] = ch.groupby("method")["reconverge_10_s"].median()
    turns = table[(table["turn_deg"] == 90.0) & (table["model"] == "exact")]
    if len(turns):
        s["settle after 90° turn [s]"] = turns.groupby("method")["turn_settle_10_s"].median()
        s["p95 after 90° turn [deg]"] = turns.groupby("method")["turn_p95_error_deg"].median()
    for kind in ("perturbed", "calibrated", "identified", "generality"):
        sub = steady[steady["model"] == kind]
        if len(sub):
            s[f"median, {kind} [deg]"] = sub.groupby("method")["median_error_deg"].median()
    return s


def honesty_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per model and method over the steady cells: how often the cell median is beyond
    30 deg, the 90th percentile of cell medians, the ±1σ coverage, how many cells are
    marked ok (most of their samples say "ok") and how many of those have their "ok"
    estimates beyond 3 sigma (median error over sigma > 3); the share of samples in
    ``model-doubt``, and of the cells beyond 30 deg the share that say ``model-doubt`` at
    some time after converging, against that share among the cells within 10 deg."""
    steady = steady_cells(table)
    g = steady.groupby(["model", "method"], sort=False)
    marked_ok = steady["ok_share"] >= 0.5  # a cell is marked ok when most samples say so
    over = steady.assign(
        beyond=steady["median_error_deg"] > 30.0, marked_ok=marked_ok,
        dishonest=marked_ok & (steady["ok_error_over_sigma"] > 3),
        doubted_far=np.where(steady["median_error_deg"] > 30.0, steady["doubt_share"] > 0,
                             np.nan),
        doubted_near=np.where(steady["median_error_deg"] < 10.0, steady["doubt_share"] > 0,
                              np.nan))
    h = over.groupby(["model", "method"], sort=False)
    out = pd.DataFrame({
        "cells": g.size(),
        "share > 30 deg": h["beyond"].mean(),
        "p90 of cell medians [deg]": g["median_error_deg"].quantile(0.9),
        "±1σ coverage": g["coverage_1sigma"].mean(),
        "cells marked ok": h["marked_ok"].sum(),
        "of them beyond 3σ": h["dishonest"].sum(),
        "ok share": g["ok_share"].mean(),
        "model-doubt share": g["doubt_share"].mean(),
        "cells > 30° in doubt": h["doubted_far"].mean(),
        "cells < 10° in doubt": h["doubted_near"].mean(),
    })
    return out.astype({"cells": int, "cells marked ok": int, "of them beyond 3σ": int})


def _md(df: pd.DataFrame, index_name: str = "method") -> str:
    d = df.copy()
    cols = [index_name] + [str(c) for c in d.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for idx, row in zip(d.index, d.itertuples(index=False), strict=True):
        vals = []
        for v in row:  # itertuples keeps each column's type (counts stay integers)
            if isinstance(v, float):
                vals.append("never" if math.isinf(v) else ("–" if math.isnan(v) else
                                                          (f"{v:.2f}" if abs(v) < 1 else
                                                           f"{v:.1f}")))
            else:
                vals.append(str(v))
        lines.append("| " + " | ".join([str(idx)] + vals) + " |")
    return "\n".join(lines)


def write_report(table: pd.DataFrame, out: Path, ident: dict, *, quick: bool, seed: int,
                 n_cells: int, calib: dict | None = None,
                 payoff: pd.DataFrame | None = None) -> Path:
    from windward.plot import bench_figures

    figs = bench_figures(table, out)
    s = summary_table(table)
    thesis = pd.DataFrame({"median error [deg]": list(THESIS.values())},
                          index=list(THESIS.keys()))
    steady = steady_cells(table)
    lines = [
        "# windward benchmark", "",
        f"`windward bench{' --quick' if quick else ''} --seed {seed}`: {n_cells} simulated runs "
        f"({'quick subset' if quick else 'full matrix'}), every method scored against the "
        "simulator's `true_weather_from_deg`. Errors are circular, after each method's own "
        "convergence; times are until the error stays within the bound; medians over cells.", "",
        "## Summary", "", _md(s), "", "The thesis, for comparison:", "", _md(thesis, "source"),
        "",
        "## By model of the boat", "",
        _md(steady.groupby(["model", "method"])["median_error_deg"].median().unstack(0)
            .rename_axis(None)), "",
        "## Honesty of the uncertainty, by model of the boat", "",
        "Over the steady cells: the share whose median error is beyond 30°, the 90th "
        "percentile of cell medians, the share of samples within ±1σ, the cells marked `ok` "
        "(most of their samples say so) and how many of them have their `ok` estimates "
        "beyond 3σ (median error over σ), the share of samples marked `ok`, the share "
        "in `model-doubt` (the data contradict the model: docs/estimators.md), and the "
        "share of the cells beyond 30° (within 10°) that say `model-doubt` at some time "
        "after converging. The exact "
        "model is known exactly (zero uncertainty); the perturbed and generality models "
        "carry the default uncertainty of a boat whose map was never measured; the "
        "identified ones their standard errors (docs/vessels.md).", "",
        _md(honesty_table(table).reset_index().assign(
            row=lambda d: d["model"] + " / " + d["method"]).set_index("row").drop(
            columns=["model", "method"]), "model / method"), "",
        "## Turns of the boat", "",
        "The boat turns by 45°, 90° or 180° at 150 s with the weather 45°, 135°, 225° or 315° "
        "off the bow, aligned or crossed (the wind 90° from the current). Scored against the "
        "sharp truth (`true_weather_from_10s_deg`): the time "
        "after the turn command until the error stays within 10° and the p95 error in the "
        "120 s after it. `kalman` carries current, wind and a residual force through the "
        "vessel's model, so its force turns with the hull; `kalman-ned` is the NED-bias "
        "filter it replaced. Targets: within 10° in ≤ 30 s, p95 ≤ 15°.", "",
        _md(turn_table(table).reset_index().assign(
            row=lambda d: d["model"] + " / " + d["method"] + " / "
            + d["turn_deg"].map(lambda x: f"{x:.0f}°")).set_index("row").drop(
            columns=["model", "method", "turn_deg"]), "model / method / turn"), "",
        "The 90° turns per vessel and weather (exact model), worst cell:", "",
        _md(turn_by_vessel(table).reset_index().assign(
            row=lambda d: d["method"] + " / " + d["vessel"] + " / " + d["weather"]).set_index(
            "row").drop(columns=["method", "vessel", "weather"]),
            "method / vessel / weather"), "",
        "Each 90° turn beside its control: the same weather and seed, the boat held at the "
        "turn's final heading from the start, scored by the same metrics from the same time "
        "(150 s). A control misses only where the estimate strays from the sharp truth "
        "without any turn (a gust that swings the 10 s mean); a turn that misses where its "
        "control does not is a miss the turn causes (exact model, `kalman` and "
        "`kalman-ned`):", "",
        _control_md(table), "",
        "## By vessel (exact model)", "",
        _md(steady[steady["model"] == "exact"].groupby(["vessel", "method"])
            ["median_error_deg"].median().unstack(0).rename_axis(None)), "",
        "## By weather (exact model)", "",
        _md(steady[steady["model"] == "exact"].groupby(["weather", "method"])
            ["median_error_deg"].median().unstack(0).rename_axis(None)), "",
        "## Identification", "",
    ]
    for v, (model, note, _) in ident.items():
        lines.append(f"- {v}: {note}" + ("" if model is None else f" ({model.name})"))
    if calib:
        lines += ["", "## Calibration from a heading sweep", "",
                  "Each vessel's perturbed model calibrated by `windward calibrate` from one "
                  "simulated 200 s sweep of the heading (±45°) in each kind of weather, then "
                  "scored on that weather's cells (model `calibrated`; every vessel but the "
                  "otter, which cannot hold station obliquely):", ""]
        for (v, k), (_model, note, sec) in sorted(calib.items(), key=lambda kv: kv[0]):
            lines.append(f"- {v}, {k}: {note}, {sec:.1f} s")
    if payoff is not None:
        lines += ["", "## Payoff: fixed heading, feed-forward, weather-optimal heading", "",
                  "Each vessel that can turn freely starts beam-on to its nominal weather "
                  "(aligned, or the wind 90° from the current), which veers by 60° at 480 s; "
                  + ("960 s, one seed. " if quick else
                     f"960 s, medians over {PAYOFF_SEEDS} seeds (ratios: of each seed's ratio "
                     "to `fixed` on the same seed). ")
                  + "The station keeper holds the heading "
                  "(`fixed`), feeds the Kalman filter's force forward (`feed-forward`), or "
                  "turns the bow into it (`weather-optimal`), or both at once "
                  "(`weather-optimal + feed-forward`); `exact feed-forward` is a "
                  "reference no boat has, the simulator's own environmental force on "
                  "the hull at rest fed forward at full gain (what perfect knowledge of the "
                  "weather gives); the "
                  "in-loop estimator is told the uncertainty one calibration sweep leaves "
                  "(`bench.CALIBRATED_UNCERTAINTY`) on the boat's own map, or, in the `..., "
                  "calibrated model` modes, runs on the perturbed model as one sweep in that "
                  "weather calibrated it (the calibration row's vessel: its fitted values "
                  "and standard errors). The `..., RTK` modes position the boat by RTK "
                  "(2 cm, `bench.PAYOFF_RTK_GNSS`) instead of the default GNSS (0.3 m "
                  "correlated over 30 s, whose own p95 of 0.73 m is the floor of every small "
                  "boat's hold radius: the station keeper holds the position it measures); "
                  "their ratios are to `fixed, RTK`. From the truth: "
                  "the 95 % hold radius (from 60 s on, and in the steady holds: "
                  "`hold_p95_steady_m`), the worst excursion in the 120 s after the veer, the "
                  "recovery time (until the distance stays within the hold's p95 before it), "
                  "mean summed |thrust| over the run and in the steady holds (`thrust_hold_n`: "
                  "the 120 s before the veer and the last 120 s, once the heading has come "
                  "round; the whole run's mean also pays for the turns), a fuel proxy (mean "
                  "summed |thrust|^1.5), the share of time saturated, with an estimator in "
                  "the loop the share of the time from 60 s on that its estimate is within "
                  "10° of the sharp truth (`est_within_10_share`: through the boat's own "
                  "turns and the veer) beside the same share for the 60 s truth "
                  "(`truth_60s_within_10_share`: what a perfect estimate of the minute's "
                  "mean force would score, since the gusts swing the 10 s mean), and ratios "
                  "to `fixed`. "
                  "Targets: feed-forward hold p95 and worst excursion ≤ 0.7 × fixed; "
                  "weather-optimal thrust in the holds ≤ 0.5 × fixed with a hold p95 no "
                  "worse (the weather-optimal modes); the estimate within 10° through the "
                  "boat's own heading changes. "
                  "Data: `payoff.csv`.", "",
                  _md(payoff.reset_index().assign(
                      row=lambda d: d["vessel"] + " / " + d["weather"] + " / " + d["mode"])
                      .set_index("row").drop(columns=["vessel", "weather", "mode"]),
                      "vessel / weather / mode")]
    lines += ["", "## Pictures", ""]
    for title, p in figs.items():
        lines += [f"### {title}", "", f"![{title}]({p.name})", ""]
    lines += ["## Data", "", "Every cell and method: `cells.csv`."]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
