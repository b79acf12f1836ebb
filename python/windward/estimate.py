"""Weather-heading estimation over a log: the methods of the Rust core, from Python.

Each method is its own module in ``crates/windward-core/src/estimators`` (theory and
equation numbers there and in ``docs/estimators.md``). This module reads only what a boat
has from a log (never a ``true_*`` or ``ref_*`` column), runs the chosen methods in batch,
and scores them against the log's truth when it has one.

Examples
--------
>>> import windward as ww
>>> log = ww.simulate("thesis-facing")
>>> res = ww.estimate(log, "thesis-30ft", methods=["kalman"])["kalman"]
>>> bool(abs(res.final()["weather_from_deg"] - 30.0) < 15.0)
True
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.config import Vessel, load_vessel
from windward.errors import ConfigError, LogError
from windward.log import Log
from windward.textfile import read_text

METHODS: tuple[str, ...] = tuple(_core.METHOD_NAMES)
STATUS = np.array(["converging", "ok", "unobservable"])

_REQUIRED = ("time_s", "north_m", "east_m", "heading_deg", "u_mps", "v_mps")


def circular_error_deg(estimate_deg: Any, truth_deg: Any) -> np.ndarray:
    """Smallest signed difference estimate - truth, degrees in [-180, 180)."""
    d = np.asarray(estimate_deg, dtype=float) - np.asarray(truth_deg, dtype=float)
    return (d + 180.0) % 360.0 - 180.0


def thruster_signals(vessel: Vessel) -> dict[str, list[str]]:
    """The log columns each thruster of the vessel needs, by thruster id."""
    out: dict[str, list[str]] = {}
    for t in vessel.thrusters:
        cols = ([f"{t.id}_throttle_pct", f"{t.id}_gear"] if t.map.kind == "linear"
                else [f"{t.id}_shaft_rpm"])
        if t.mount.kind == "steerable":
            cols.append(f"{t.id}_steering_deg")
        elif t.mount.kind == "azimuth":
            cols.append(f"{t.id}_azimuth_deg")
        out[t.id] = cols
    return out


def _log_thruster_ids(columns: Iterable[str]) -> list[str]:
    suffixes = ("_throttle_pct", "_gear", "_shaft_rpm", "_steering_deg", "_azimuth_deg")
    ids = set()
    for c in columns:
        if c.startswith(("true_", "ref_")):
            continue
        for s in suffixes:
            if c.endswith(s):
                ids.add(c.removesuffix(s))
    return sorted(ids)


def core_columns(log: Log | pd.DataFrame, vessel: Vessel) -> dict[str, Any]:
    """The boat's signals in the core's form (SI, radians); raises LogError naming what is missing.

    Only these columns are read: position, heading, surge and sway velocity, yaw rate when
    present, and each thruster's helm signals. Truth and reference columns never are.
    """
    frame = log.frame if isinstance(log, Log) else log
    missing = [c for c in _REQUIRED if c not in frame.columns]
    if missing:
        raise LogError(f"log: missing required columns {missing}; expected the schema of "
                       "docs/log-format.md")
    needed = thruster_signals(vessel)
    lacking = {tid: [c for c in cols if c not in frame.columns] for tid, cols in needed.items()}
    lacking = {k: v for k, v in lacking.items() if v}
    if lacking:
        in_log = _log_thruster_ids(frame.columns)
        raise LogError(
            f"log: no signals for thrusters {sorted(lacking)} of vessel {vessel.name!r} "
            f"(missing {sum(lacking.values(), [])}); the log has thrusters {in_log}")
    extra = sorted(set(_log_thruster_ids(frame.columns)) - set(needed))
    if extra:
        raise LogError(f"log: thrusters {extra} are not in vessel {vessel.name!r} "
                       f"(its thrusters: {sorted(needed)}); expected the vessel the log is from")

    def col(name: str) -> np.ndarray:
        return np.ascontiguousarray(frame[name].to_numpy(dtype=float))

    time = col("time_s")
    n = len(time)
    nan = np.full(n, np.nan)
    zeros = np.zeros(n)
    cols: dict[str, Any] = {
        "time_s": time,
        "north_m": col("north_m"),
        "east_m": col("east_m"),
        "heading_rad": np.radians(col("heading_deg")),
        "u_mps": col("u_mps"),
        "v_mps": col("v_mps"),
        "r_radps": np.radians(col("r_dps")) if "r_dps" in frame.columns else nan.copy(),
        "throttle": [], "gear": [], "shaft_rpm": [], "angle_rad": [],
    }
    for t in vessel.thrusters:
        if t.map.kind == "linear":
            cols["throttle"].append(col(f"{t.id}_throttle_pct") / 100.0)
            cols["gear"].append(col(f"{t.id}_gear"))
            cols["shaft_rpm"].append(zeros)
        else:
            cols["throttle"].append(zeros)
            cols["gear"].append(zeros)
            cols["shaft_rpm"].append(col(f"{t.id}_shaft_rpm"))
        if t.mount.kind == "steerable":
            cols["angle_rad"].append(np.radians(col(f"{t.id}_steering_deg")))
        elif t.mount.kind == "azimuth":
            cols["angle_rad"].append(np.radians(col(f"{t.id}_azimuth_deg")))
        else:
            cols["angle_rad"].append(zeros)
    return cols


def arx_presets() -> list[str]:
    """Vessels with a shipped ARX model."""
    d = resources.files("windward") / "presets" / "arx"
    return sorted(p.name.removesuffix(".toml") for p in d.iterdir() if p.name.endswith(".toml"))


def load_arx(ref: str | Path) -> dict[str, Any]:
    """An ARX model (core form) from a vessel name with a shipped model, or a TOML path."""
    if str(ref) in arx_presets():
        text = (resources.files("windward") / "presets" / "arx" / f"{ref}.toml").read_text()
    else:
        p = Path(ref)
        if not p.exists():
            raise ConfigError(f"arx: got {str(ref)!r}; expected a vessel with a shipped ARX "
                              f"model ({', '.join(arx_presets())}) or an ARX .toml file")
        text = read_text(p, "arx", ConfigError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"arx {str(ref)!r}: not valid TOML ({e})") from None
    try:
        return {"dt_s": float(data["dt_s"]), "nk": int(data["nk"]),
                "a": [[list(map(float, r)) for r in m] for m in data["a"]],
                "b": [[list(map(float, r)) for r in m] for m in data["b"]]}
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"arx {str(ref)!r}: {e!r}; expected dt_s, nk, a and b") from None


@dataclass
class EstimateResult:
    """One method's estimates over a log: per-sample direction, uncertainty and status."""

    method: str
    time_s: np.ndarray
    weather_from_deg: np.ndarray
    relative_deg: np.ndarray
    force_n: np.ndarray
    sigma_deg: np.ndarray
    status: np.ndarray
    skipped: np.ndarray
    truth_from_deg: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``time_s``, ``weather_from_deg``, ``relative_deg``, ``force_n``,
        ``sigma_deg``, ``status``, ``skipped`` (and ``true_weather_from_deg`` when known)."""
        d = {"time_s": self.time_s, "weather_from_deg": self.weather_from_deg,
             "relative_deg": self.relative_deg, "force_n": self.force_n,
             "sigma_deg": self.sigma_deg, "status": self.status, "skipped": self.skipped}
        d.update(self.extra)
        if self.truth_from_deg is not None:
            d["true_weather_from_deg"] = self.truth_from_deg
        return pd.DataFrame(d)

    def final(self) -> dict[str, Any]:
        """The last estimate."""
        ok = np.flatnonzero(np.isfinite(self.weather_from_deg))
        if len(ok) == 0:
            return {"weather_from_deg": math.nan, "sigma_deg": math.nan, "status": "converging"}
        k = ok[-1]
        return {"weather_from_deg": float(self.weather_from_deg[k]),
                "sigma_deg": float(self.sigma_deg[k]), "force_n": float(self.force_n[k]),
                "status": str(self.status[k])}

    def metrics(self) -> dict[str, float]:
        """Scores against the truth (``true_weather_from_deg``); empty without truth.

        * ``median_error_deg``, ``p95_error_deg``: |circular error| from the first sample the
          method no longer says ``converging`` (its own claim of convergence) to the end;
        * ``time_to_22_5_s``, ``time_to_10_s``: from the start of the log until the error
          stays within 22.5 deg (10 deg) for the rest of the log (inf if it never does);
        * ``coverage_1sigma``: share of those samples with |error| <= sigma;
        * ``unobservable_share``: share of all samples flagged ``unobservable``.
        """
        if self.truth_from_deg is None:
            return {}
        err = np.abs(circular_error_deg(self.weather_from_deg, self.truth_from_deg))
        t = self.time_s - self.time_s[0]
        err_filled = np.where(np.isfinite(err), err, np.inf)
        out: dict[str, float] = {}
        for bound, key in ((22.5, "time_to_22_5_s"), (10.0, "time_to_10_s")):
            bad = np.flatnonzero(err_filled > bound)
            if len(bad) == 0:
                out[key] = 0.0
            elif bad[-1] == len(err) - 1:
                out[key] = math.inf
            else:
                out[key] = float(t[bad[-1] + 1])
        conv = np.flatnonzero(self.status != "converging")
        if len(conv):
            sel = slice(conv[0], None)
            e = err[sel]
            good = np.isfinite(e)
            out["median_error_deg"] = float(np.median(e[good])) if good.any() else math.nan
            out["p95_error_deg"] = float(np.percentile(e[good], 95)) if good.any() else math.nan
            s = self.sigma_deg[sel][good]
            out["coverage_1sigma"] = float(np.mean(e[good] <= s)) if good.any() else math.nan
            out["converged_at_s"] = float(t[conv[0]])
        else:
            out.update(median_error_deg=math.nan, p95_error_deg=math.nan,
                       coverage_1sigma=math.nan, converged_at_s=math.inf)
        out["unobservable_share"] = float(np.mean(self.status == "unobservable"))
        return out

    def plot(self, ax=None):
        """Estimate, its ±1σ band and the truth over time (thesis Figs 5.4-5.10)."""
        from windward.plot import plot_estimate

        return plot_estimate(self, ax=ax)


def _method_config(name: str, vessel: Vessel, rls_lambda_per_s: float | None,
                   arx: str | Path | dict | None) -> dict[str, Any]:
    if name not in METHODS:
        raise ConfigError(f"method: got {name!r}; expected one of {', '.join(METHODS)} or all")
    cfg: dict[str, Any] = {"name": name, "rls_lambda_per_s": rls_lambda_per_s}
    if name == "arx":
        if arx is None:
            if vessel.name not in arx_presets():
                raise ConfigError(
                    f"method arx: vessel {vessel.name!r} has no shipped ARX model; expected "
                    "--arx FILE (vessels with a model: " + ", ".join(arx_presets()) + ")")
            arx = vessel.name
        cfg["arx"] = arx if isinstance(arx, dict) else load_arx(arx)
    return cfg


def resolve_methods(methods: str | Sequence[str], vessel: Vessel,
                    arx: str | Path | dict | None = None) -> list[str]:
    """Method names from ``"all"``, a comma-separated string or a list."""
    if isinstance(methods, str):
        methods = [m.strip() for m in methods.split(",") if m.strip()]
    if list(methods) == ["all"]:
        return [m for m in METHODS if m != "arx" or arx is not None or vessel.name in arx_presets()]
    return list(methods)


def estimate(log: Log | pd.DataFrame, vessel: str | Path | Vessel,
             methods: str | Sequence[str] = "all", rls_lambda_per_s: float | None = None,
             arx: str | Path | dict | None = None) -> dict[str, EstimateResult]:
    """Runs each method over the log; returns {method: EstimateResult}.

    ``vessel`` is a preset name, a vessel TOML or a :class:`Vessel`. ``rls_lambda_per_s``
    (e.g. 0.95) smooths every method's output by RLS (thesis §4.5). ``arx`` is the ARX model
    for the ``arx`` method (default: the one shipped for the vessel).
    """
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    frame = log.frame if isinstance(log, Log) else log
    cols = core_columns(frame, v)
    truth = (frame["true_weather_from_deg"].to_numpy(dtype=float)
             if "true_weather_from_deg" in frame.columns else None)
    vjson = v.to_core_json()
    out: dict[str, EstimateResult] = {}
    for name in resolve_methods(methods, v, arx):
        cfg = _method_config(name, v, rls_lambda_per_s, arx)
        try:
            r = _core.estimate(json.dumps(cfg), vjson, cols)
        except ValueError as e:
            raise ConfigError(f"method {name}: {e}") from None
        out[name] = EstimateResult(
            method=name,
            time_s=cols["time_s"],
            weather_from_deg=np.degrees(r["weather_from_rad"]),
            relative_deg=np.degrees(r["relative_rad"]),
            force_n=r["force_n"],
            sigma_deg=np.degrees(r["sigma_rad"]),
            status=STATUS[r["status"]],
            skipped=r["skipped"],
            truth_from_deg=truth,
        )
    if out:
        _add_sanity_check(out, v, cols)
    return out


def _add_sanity_check(results: dict[str, EstimateResult], vessel: Vessel,
                      cols: dict[str, Any]) -> None:
    """Thesis §4.6: the actuators' mean yaw moment over 60 s; near zero means the bow or the
    stern is into the weather. Reported beside every method's estimates."""
    tau = _core.actuator_tau(vessel.to_core_json(), cols)
    t = pd.Series(tau["n_nm"], index=pd.to_timedelta(cols["time_s"], unit="s"))
    mean_n = t.rolling("60s", min_periods=1).mean().to_numpy()
    for r in results.values():
        r.extra["actuator_yaw_moment_nm"] = mean_n


def streaming(method: str, vessel: str | Path | Vessel, rls_lambda_per_s: float | None = None,
              arx: str | Path | dict | None = None) -> Any:
    """A streaming estimator (``windward._core.Estimator``): ``update(sample) -> estimate``.

    A sample is a dict in the core's form: ``time_s``, ``north_m``, ``east_m``,
    ``heading_rad``, ``u_mps``, ``v_mps``, ``r_radps`` and per-thruster lists ``throttle``
    (0..1), ``gear``, ``shaft_rpm``, ``angle_rad``.
    """
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    cfg = _method_config(method, v, rls_lambda_per_s, arx)
    return _core.Estimator(json.dumps(cfg), v.to_core_json())
