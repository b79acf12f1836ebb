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
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.angles import compass_deg, signed_deg
from windward.config import Vessel, load_vessel
from windward.errors import ConfigError, LogError, LogWarning
from windward.log import Log
from windward.textfile import read_text

METHODS: tuple[str, ...] = tuple(_core.METHOD_NAMES)
STATUS = tuple(_core.STATUS_NAMES)  # the core's status names, by code

_REQUIRED = ("time_s", "north_m", "east_m", "heading_deg", "u_mps", "v_mps")


def circular_error_deg(estimate_deg: Any, truth_deg: Any) -> np.ndarray:
    """Smallest signed difference estimate - truth, degrees in [-180, 180)."""
    return np.asarray(signed_deg(np.asarray(estimate_deg, dtype=float)
                                 - np.asarray(truth_deg, dtype=float)))


def thruster_signals(vessel: Vessel) -> dict[str, list[str]]:
    """The log columns each thruster of the vessel needs, by thruster id."""
    out: dict[str, list[str]] = {}
    for t in vessel.thrusters:
        cols = ([f"{t.id}_throttle_pct", f"{t.id}_gear"] if t.uses_throttle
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


#: The anemometer's columns read with ``wind_sensor`` (the readers' true wind).
WIND_SENSOR_COLUMNS = ("ref_wind_speed_mps", "ref_wind_from_deg")


def check_wind_sensor(columns: Iterable[str]) -> None:
    """Raises :class:`LogError` when a log lacks the anemometer's true wind."""
    missing = [c for c in WIND_SENSOR_COLUMNS if c not in list(columns)]
    if missing:
        raise LogError(f"log: --wind-sensor needs columns {missing}; expected the true wind "
                       "of an anemometer (ref_wind_speed_mps, ref_wind_from_deg)")


def check_columns(columns: Iterable[str], vessel: Vessel) -> None:
    """Raises :class:`LogError` naming what a log lacks for the vessel, or has too much of."""
    columns = list(columns)
    missing = [c for c in _REQUIRED if c not in columns]
    if missing:
        raise LogError(f"log: missing required columns {missing}; expected the schema of "
                       "docs/log-format.md")
    needed = thruster_signals(vessel)
    lacking = {tid: [c for c in cols if c not in columns] for tid, cols in needed.items()}
    lacking = {k: v for k, v in lacking.items() if v}
    if lacking:
        # what the log does have of those drives (a reader may find only rpm and steering)
        have = sorted(c for c in columns if not c.startswith(("true_", "ref_"))
                      and any(c.startswith(f"{tid}_") for tid in lacking))
        has = (f"has of them only {have}" if have
               else f"has thrusters {_log_thruster_ids(columns)}")
        raise LogError(
            f"log: no signals for thrusters {sorted(lacking)} of vessel {vessel.name!r} "
            f"(missing {sum(lacking.values(), [])}); the log {has}; expected each drive's "
            "helm signals as its thrust map reads them (docs/log-format.md, docs/vessels.md)")
    extra = sorted(set(_log_thruster_ids(columns)) - set(needed))
    if extra:
        raise LogError(f"log: thrusters {extra} are not in vessel {vessel.name!r} "
                       f"(its thrusters: {sorted(needed)}); expected the vessel the log is from")


def read_columns(vessel: Vessel, *, truth: bool = True, wind_sensor: bool = False
                 ) -> list[str]:
    """The log columns estimation reads for the vessel (and the truth, for scoring)."""
    cols = [*_REQUIRED, "r_dps"] + sum(thruster_signals(vessel).values(), [])
    cols += list(WIND_SENSOR_COLUMNS) if wind_sensor else []
    return cols + (["true_weather_from_deg"] if truth else [])


@dataclass
class LogCheck:
    """What the sample checks found over a log read block by block (see :func:`core_columns`).

    A row whose time is missing, not finite, behind the time already reached or out of line
    with its neighbours, text where a number belongs, an infinite value, and a helm value
    outside its range (throttle beyond 0-100 %, a gear other than -1, 0, 1) are made
    missing: the methods skip that sample and keep the rest. An empty cell in a signal the
    methods read per sample (position, heading, velocity, each drive's helm) is counted too.
    :meth:`finish` warns once per kind.
    """

    rows: int = 0
    latest_time_s: float = -math.inf
    first_time_s: float = math.nan
    bad_time: int = 0
    backwards: int = 0
    first_backwards: int = -1
    not_numeric: dict[str, tuple[int, Any, int]] = field(default_factory=dict)
    out_of_range: dict[str, tuple[int, float, int]] = field(default_factory=dict)
    empty: dict[str, tuple[int, int]] = field(default_factory=dict)
    not_finite: dict[str, tuple[int, float, int]] = field(default_factory=dict)
    #: the vessel's GNSS antenna off the origin (``gnss_antenna_m``), and the rows that
    #: came with a yaw rate: without one the antenna's velocity cannot be referred
    antenna_m: tuple[float, float] = (0.0, 0.0)
    rate_rows: int = 0

    def number(self, frame: pd.DataFrame, name: str) -> np.ndarray:
        """A column as floats; text that is not a number, and an infinite value, is counted
        and becomes NaN."""
        col = frame[name]
        try:  # a copy: the checks may mark samples missing, never in the caller's frame
            out = np.array(col.to_numpy(dtype=float), dtype=float, copy=True)
        except (TypeError, ValueError):
            num = pd.to_numeric(col, errors="coerce")
            bad = np.flatnonzero(num.isna().to_numpy() & col.notna().to_numpy())
            if len(bad):
                n, first, row = self.not_numeric.get(name, (0, col.iloc[bad[0]],
                                                            self.rows + int(bad[0])))
                self.not_numeric[name] = (n + len(bad), first, row)
            out = np.ascontiguousarray(num.to_numpy(dtype=float))
        inf = np.flatnonzero(np.isinf(out))
        if len(inf) and name != "time_s":  # a time that is not finite: times() counts it
            n, first, row = self.not_finite.get(name, (0, float(out[inf[0]]),
                                                       self.rows + int(inf[0])))
            self.not_finite[name] = (n + len(inf), first, row)
            out[inf] = np.nan
        return out

    def count_empty(self, frame: pd.DataFrame, names: list[str], unusable: np.ndarray) -> None:
        """Counts the empty cells (NaN, none) of these columns at rows with a usable time."""
        for name in names:
            bad = np.flatnonzero(frame[name].isna().to_numpy() & ~unusable)
            if len(bad):
                n, row = self.empty.get(name, (0, self.rows + int(bad[0])))
                self.empty[name] = (n + len(bad), row)

    def in_range(self, name: str, values: np.ndarray, ok: np.ndarray) -> np.ndarray:
        bad = np.flatnonzero(~ok & np.isfinite(values))
        if len(bad):
            n, first, row = self.out_of_range.get(name, (0, float(values[bad[0]]),
                                                         self.rows + int(bad[0])))
            self.out_of_range[name] = (n + len(bad), first, row)
            values = values.copy()
            values[bad] = np.nan
        return values

    def times(self, time: np.ndarray, reasons: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """Times for the core and the mask of rows whose time is not usable.

        ``reasons`` are :func:`windward.readers.time_outliers` over the whole log's finite
        times (a stamp out of line with its neighbours, or behind the time reached); without
        them, a stamp behind the latest one is the only reason. An unusable row gets the
        latest usable time, so the times the core sees never go backwards.
        """
        from windward.readers import TIME_TOLERANCE_S

        finite = np.isfinite(time)
        self.bad_time += int((~finite).sum())
        if reasons is None:
            t = np.where(finite, time, -np.inf)
            reached = np.maximum.accumulate(np.r_[self.latest_time_s, t])[:-1]
            back = finite & (t < reached - TIME_TOLERANCE_S)
        else:
            back = finite & (reasons != 0)
        if back.any() and self.first_backwards < 0:
            self.first_backwards = self.rows + int(np.flatnonzero(back)[0])
        self.backwards += int(back.sum())
        unusable = ~finite | back
        use = np.where(unusable, np.nan, time)
        if not math.isfinite(self.first_time_s) and (~unusable).any():
            self.first_time_s = float(use[~unusable][0])
        carry = self.latest_time_s if math.isfinite(self.latest_time_s) else self.first_time_s
        filled = pd.Series(np.r_[carry, use]).ffill().to_numpy()[1:]
        filled = np.maximum.accumulate(np.where(np.isfinite(filled), filled, -np.inf))
        start = self.first_time_s if math.isfinite(self.first_time_s) else 0.0
        filled = np.where(np.isfinite(filled), filled, start)
        if len(filled):
            self.latest_time_s = max(self.latest_time_s, float(filled[-1]))
        return filled, unusable

    def finish(self) -> None:
        """Raises for a log nothing can be estimated from; warns of what was made missing."""
        if self.rows == 0:
            raise LogError("log: no rows; expected samples in the schema of docs/log-format.md")
        usable = self.rows - self.bad_time - self.backwards
        if usable < 2 or not self.latest_time_s > self.first_time_s:
            raise LogError(
                f"log: time_s does not advance ({usable} of {self.rows} rows usable"
                + (f", {self.backwards} going backwards" if self.backwards else "")
                + (f", {self.bad_time} not a time" if self.bad_time else "")
                + "); expected increasing times in seconds")
        if self.backwards:
            _warn(f"log: time_s goes backwards or out of line with its neighbours at "
                  f"{self.backwards} rows (first at row {self.first_backwards}); those "
                  "samples are skipped")
        if self.bad_time:
            _warn(f"log: time_s is missing or not finite at {self.bad_time} rows; those "
                  "samples are skipped")
        for name, (n, first, row) in self.not_numeric.items():
            what = "values that are not numbers" if n > 1 else "value that is not a number"
            _warn(f"log: {name} has {n} {what} (first {first!r} at row {row}); read as "
                  "missing")
        for name, (n, first, row) in self.not_finite.items():
            _warn(f"log: {name} has {n} infinite value{'s' if n > 1 else ''} (first {first:g} "
                  f"at row {row}); expected a finite number; read as missing")
        if self.empty:
            first = min(row for _, row in self.empty.values())
            _warn("log: empty cells in " + ", ".join(
                f"{name} ({n} row{'s' if n > 1 else ''})" for name, (n, _) in self.empty.items())
                + f", first at row {first}; expected a number in each row (a method skips a "
                "sample that lacks a signal it reads)")
            usable = self.rows - self.bad_time - self.backwards
            if all(self.empty.get(c, (0, 0))[0] >= usable for c in ("u_mps", "v_mps")):
                _warn("log: no velocity over ground in any row (u_mps, v_mps: no SOG and COG "
                      "or speed log); the Kalman filters take the motion from the position "
                      "fixes (docs/estimators.md, *A log of fixes alone*)")
        if any(self.antenna_m) and self.rate_rows == 0:
            x_m, y_m = self.antenna_m
            _warn(f"log: no yaw rate (r_dps) in any row, and the vessel's GNSS antenna is at "
                  f"[{x_m:g}, {y_m:g}] m: its fixes are referred to the body origin, its "
                  f"velocity is not (off by the turn rate times {math.hypot(x_m, y_m):.1f} m "
                  "while the boat turns); expected a rate of turn (ROT, PGN 127251) "
                  "(docs/vessels.md)")
        for name, (n, first, row) in self.out_of_range.items():
            _warn(f"log: {name} has {n} value{'s' if n > 1 else ''} out of range (first "
                  f"{first:g} at row {row}; expected {_RANGES[name.rsplit('_', 1)[-1]]}); "
                  "read as missing")


_RANGES = {"pct": "0 to 100 %", "gear": "-1, 0 or 1"}
_TIME_REASONS = ("", "time going backwards", "time out of line with its neighbours")


def time_reasons(time_s: Any) -> np.ndarray:
    """Per row, whether :func:`windward.readers.time_outliers` rejects its time (a code of
    :data:`_TIME_REASONS`, 0 for a row kept; a missing time is left to :class:`LogCheck`)."""
    from windward.readers import time_outliers

    t = pd.to_numeric(pd.Series(np.asarray(time_s)), errors="coerce").to_numpy(dtype=float)
    out = np.zeros(len(t), dtype=np.uint8)
    ok = np.flatnonzero(np.isfinite(t))
    why = time_outliers(t[ok])
    for code, reason in enumerate(_TIME_REASONS[1:], start=1):
        out[ok[why == reason]] = code
    return out


def _warn(message: str) -> None:
    warnings.warn(LogWarning(message), stacklevel=3)


def at_origin(cols: dict[str, Any], vessel: Vessel) -> dict[str, Any]:
    """The core columns with the GNSS fix and velocity referred from the vessel's antenna
    (``gnss_antenna_m``) to its body origin, by the estimators' own rule (the core's
    ``Sample::at_origin``: the fix less R(psi) p, the velocity less r z x p where the yaw
    rate is known). For the offline fits, which read the columns without the core's
    pipeline (the pipeline refers every sample itself). The same dict at [0, 0]."""
    if not any(vessel.gnss_antenna_m):
        return cols
    keys = ("north_m", "east_m", "heading_rad", "u_mps", "v_mps", "r_radps")
    ref = _core.at_origin(list(vessel.gnss_antenna_m),
                          *(np.ascontiguousarray(cols[k], dtype=float) for k in keys))
    return {**cols, **{k: np.asarray(v) for k, v in ref.items()}}


def core_columns(log: Log | pd.DataFrame, vessel: Vessel,
                 check: LogCheck | None = None,
                 reasons: np.ndarray | None = None,
                 wind_sensor: bool = False) -> dict[str, Any]:
    """The boat's signals in the core's form (SI, radians); raises LogError naming what is missing.

    Only these columns are read: position, heading, surge and sway velocity, yaw rate when
    present, and each thruster's helm signals. Truth and reference columns never are. With
    ``check`` (a :class:`LogCheck` carried over the blocks of one log) the rows are checked:
    a sample with an unusable time or helm value is made missing (its heading NaN), so every
    method skips it. Without, the whole log is one block, checked, and its findings warned.
    """
    frame = log.frame if isinstance(log, Log) else log
    check_columns(frame.columns, vessel)
    whole = check is None
    chk = LogCheck() if whole else check
    raw_time = chk.number(frame, "time_s")
    if whole and reasons is None:
        reasons = time_reasons(raw_time)
    time, unusable = chk.times(raw_time, reasons)
    n = len(time)
    nan = np.full(n, np.nan)
    zeros = np.zeros(n)
    heading = np.radians(chk.number(frame, "heading_deg"))
    cols: dict[str, Any] = {
        "time_s": time,
        "north_m": chk.number(frame, "north_m"),
        "east_m": chk.number(frame, "east_m"),
        "heading_rad": heading,
        "u_mps": chk.number(frame, "u_mps"),
        "v_mps": chk.number(frame, "v_mps"),
        "r_radps": (np.radians(chk.number(frame, "r_dps")) if "r_dps" in frame.columns
                    else nan.copy()),
        "throttle": [], "gear": [], "shaft_rpm": [], "angle_rad": [],
    }
    chk.antenna_m = tuple(vessel.gnss_antenna_m)
    chk.rate_rows += int(np.isfinite(cols["r_radps"]).sum())
    if wind_sensor:  # the anemometer's true wind as the air's velocity (where it blows to)
        speed = chk.number(frame, "ref_wind_speed_mps")
        speed = np.where(speed >= 0.0, speed, np.nan)
        to = np.radians(chk.number(frame, "ref_wind_from_deg")) + np.pi
        cols["wind_north_mps"] = speed * np.cos(to)
        cols["wind_east_mps"] = speed * np.sin(to)
    for t in vessel.thrusters:
        if t.uses_throttle:
            thr = chk.number(frame, f"{t.id}_throttle_pct")
            thr = chk.in_range(f"{t.id}_throttle_pct", thr, (thr >= 0.0) & (thr <= 100.0))
            gear = chk.number(frame, f"{t.id}_gear")
            gear = chk.in_range(f"{t.id}_gear", gear, np.isin(gear, (-1.0, 0.0, 1.0)))
            cols["throttle"].append(thr / 100.0)
            cols["gear"].append(gear)
            cols["shaft_rpm"].append(zeros)
        else:
            cols["throttle"].append(zeros)
            cols["gear"].append(zeros)
            cols["shaft_rpm"].append(chk.number(frame, f"{t.id}_shaft_rpm"))
        if t.mount.kind == "steerable":
            cols["angle_rad"].append(np.radians(chk.number(frame, f"{t.id}_steering_deg")))
        elif t.mount.kind == "azimuth":
            cols["angle_rad"].append(np.radians(chk.number(frame, f"{t.id}_azimuth_deg")))
        else:
            cols["angle_rad"].append(zeros)
    chk.count_empty(frame, [*_REQUIRED[1:], *sum(thruster_signals(vessel).values(), [])],
                    unusable)
    if unusable.any():  # a sample at no usable time: every signal missing, every method skips
        for key, v in cols.items():
            if key == "time_s":
                continue
            for arr in (v if isinstance(v, list) else [v]):
                if arr is zeros:
                    continue
                arr[unusable] = np.nan
    chk.rows += n
    if whole:
        chk.finish()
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
        out = {"weather_from_deg": float(self.weather_from_deg[k]),
               "sigma_deg": float(self.sigma_deg[k]), "force_n": float(self.force_n[k]),
               "status": str(self.status[k])}
        for key in self.extra:
            if key in ("suggested_heading_deg", "thrust_saving_pct") or "_thrust_scale" in key:
                out[key] = float(self.extra[key][k])
        return out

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
    if rls_lambda_per_s is not None and not (
            isinstance(rls_lambda_per_s, int | float) and 0.0 < rls_lambda_per_s < 1.0):
        raise ConfigError(f"rls_lambda_per_s (--rls): {rls_lambda_per_s!r} is not usable; "
                          "expected a forgetting "
                          "factor per second in (0, 1), e.g. 0.95")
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
        if arx is None and vessel.name not in arx_presets():
            _warn(f"method arx left out of all: vessel {vessel.name!r} has no ARX model "
                  "(give one with --arx FILE; windward identify --arx writes it)")
            return [m for m in METHODS if m != "arx"]
        return list(METHODS)
    return list(methods)


#: Rows estimated at a time: memory stays bounded by the output, not by the log.
BLOCK_ROWS = 65_536


def estimate(log: Log | pd.DataFrame, vessel: str | Path | Vessel,
             methods: str | Sequence[str] = "all", rls_lambda_per_s: float | None = None,
             arx: str | Path | dict | None = None,
             wind_sensor: bool = False, thrust_scales: bool = False
             ) -> dict[str, EstimateResult]:
    """Runs each method over the log; returns {method: EstimateResult}.

    ``vessel`` is a preset name, a vessel TOML or a :class:`Vessel`. ``rls_lambda_per_s``
    (e.g. 0.95) smooths every method's output by RLS (thesis §4.5). ``arx`` is the ARX model
    for the ``arx`` method (default: the one shipped for the vessel). The log is estimated
    in blocks of :data:`BLOCK_ROWS` rows, each method's state carried from block to block
    (equal to one pass, tested). Samples the checks of :class:`LogCheck` find unusable are
    skipped with a :class:`~windward.errors.LogWarning`; a log with nothing to estimate from
    raises :class:`~windward.errors.LogError`. With ``wind_sensor`` the ``kalman`` method
    reads the anemometer's true wind (``ref_wind_speed_mps``, ``ref_wind_from_deg``) and
    estimates only the current and the residual (docs/estimators.md); the other methods do
    not use it. With ``thrust_scales`` the ``kalman`` method also learns a thrust scale per
    thruster (the thrust is 1 + scale times the model's) from the boat's heading changes,
    reported per sample as ``<id>_thrust_scale`` and ``<id>_thrust_scale_sigma`` in its
    ``extra`` columns (docs/estimators.md).
    """
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    frame = log.frame if isinstance(log, Log) else log
    check_columns(frame.columns, v)
    if wind_sensor:
        check_wind_sensor(frame.columns)
    blocks = (frame.iloc[a:a + BLOCK_ROWS] for a in range(0, max(len(frame), 1), BLOCK_ROWS))
    return estimate_blocks(blocks, v, methods=methods, rls_lambda_per_s=rls_lambda_per_s,
                           arx=arx, rows=len(frame), reasons=time_reasons(frame["time_s"]),
                           wind_sensor=wind_sensor, thrust_scales=thrust_scales)


def estimate_file(path: str | Path, vessel: str | Path | Vessel,
                  methods: str | Sequence[str] = "all", rls_lambda_per_s: float | None = None,
                  arx: str | Path | dict | None = None,
                  wind_sensor: bool = False, thrust_scales: bool = False
                  ) -> dict[str, EstimateResult]:
    """:func:`estimate` on a log file (Parquet or CSV in the log schema), read block by
    block and only the columns estimation needs: memory is bounded by the output."""
    from windward.log import log_blocks, log_column

    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    columns, rows, blocks = log_blocks(path, read_columns(v, wind_sensor=wind_sensor),
                                       BLOCK_ROWS)
    check_columns(columns, v)
    if wind_sensor:
        check_wind_sensor(columns)
    reasons = time_reasons(log_column(path, "time_s"))  # one column: 8 bytes a row
    return estimate_blocks(blocks, v, methods=methods, rls_lambda_per_s=rls_lambda_per_s,
                           arx=arx, rows=rows, reasons=reasons, wind_sensor=wind_sensor,
                           thrust_scales=thrust_scales)


class _Output:
    """A column filled block by block: preallocated when the row count is known."""

    def __init__(self, rows: int | None, dtype: Any) -> None:
        self.array = np.empty(rows, dtype=dtype) if rows is not None else None
        self.parts: list[np.ndarray] = []
        self.at = 0
        self.dtype = dtype

    def put(self, values: np.ndarray) -> None:
        if self.array is not None:
            self.array[self.at:self.at + len(values)] = values
            self.at += len(values)
        else:
            self.parts.append(np.asarray(values, dtype=self.dtype))

    def result(self) -> np.ndarray:
        if self.array is not None:
            return self.array[:self.at]
        return np.concatenate(self.parts) if self.parts else np.empty(0, dtype=self.dtype)


_KALMAN_METHODS = ("kalman", "kalman-ned")
_CONVERGING, _DOUBT = STATUS.index("converging"), STATUS.index("model-doubt")

_RESULT_COLUMNS = (("weather_from_deg", "weather_from_rad", float),
                   ("relative_deg", "relative_rad", float), ("force_n", "force_n", float),
                   ("sigma_deg", "sigma_rad", float), ("status", "status", np.uint8),
                   ("skipped", "skipped", bool))


def estimate_blocks(blocks: Iterable[pd.DataFrame], vessel: Vessel, *,
                    methods: str | Sequence[str] = "all",
                    rls_lambda_per_s: float | None = None,
                    arx: str | Path | dict | None = None,
                    rows: int | None = None,
                    reasons: np.ndarray | None = None,
                    wind_sensor: bool = False,
                    thrust_scales: bool = False) -> dict[str, EstimateResult]:
    """:func:`estimate` over a log given as consecutive blocks of rows (``rows`` in all,
    when known, so that the outputs are allocated once; ``reasons``: :func:`time_reasons`
    of the whole time column)."""
    names = resolve_methods(methods, vessel, arx)
    if not names:
        raise ConfigError(f"method: got {methods!r}; expected one or more of "
                          f"{', '.join(METHODS)}, comma-separated, or all")
    vjson = vessel.to_core_json()
    runners = {}
    # the methods without innovations take model-doubt from the environment Kalman filter
    # run beside them (the core's model check); when `kalman` itself runs here with those
    # settings, they take its doubt instead of each running a copy (the same filter on the
    # same samples gives the same result: tested)
    shared_check = "kalman" in names and not wind_sensor and not thrust_scales
    for name in names:
        cfg = _method_config(name, vessel, rls_lambda_per_s, arx)
        if (wind_sensor or thrust_scales) and name == "kalman":
            cfg["kalman"] = {"environment": {"wind_sensor": wind_sensor,
                                             "thrust_scales": thrust_scales}}
        if shared_check and name not in _KALMAN_METHODS:
            cfg["model_check"] = False
        try:
            runners[name] = _core.Estimator(json.dumps(cfg), vjson)
        except ValueError as e:
            raise ConfigError(f"method {name}: {e}") from None
    actuators = _core.Actuators(vjson)
    out = {name: {key: _Output(rows, dt) for key, _, dt in _RESULT_COLUMNS} for name in names}
    misfit = {name: _Output(rows, float) for name in names}
    scales: dict[str, list[_Output]] = {}  # per method with thrust scales: scale, sigma
    time_in, yaw, heading = _Output(rows, float), _Output(rows, float), _Output(rows, float)
    demand: dict[str, _Output] = {}  # the boat's own DP controller's demand, when logged
    truth: _Output | None = None
    chk = LogCheck()
    at = 0
    for block in blocks:
        if len(block) == 0:
            continue
        why = None if reasons is None else reasons[at:at + len(block)]
        at += len(block)
        cols = core_columns(block, vessel, chk, why, wind_sensor=wind_sensor)
        time_in.put(pd.to_numeric(block["time_s"], errors="coerce").to_numpy(dtype=float))
        if "true_weather_from_deg" in block.columns:
            truth = truth or _Output(rows, float)
            truth.put(chk.number(block, "true_weather_from_deg"))
        yaw.put(actuators.run(cols)["n_nm"])
        heading.put(cols["heading_rad"])
        for c in DEMAND_COLUMNS:
            if c in block.columns:
                demand.setdefault(c, _Output(rows, float)).put(chk.number(block, c))
        for name, est in runners.items():
            r = est.run(cols)
            o = out[name]
            for key, core_key, _ in _RESULT_COLUMNS:
                v = r[core_key]
                if key.endswith("_deg"):
                    v = np.degrees(v)
                o[key].put(v)
            misfit[name].put(r["misfit"])
            if "thrust_scale" in r:
                sc = scales.setdefault(name, [_Output(rows, float)
                                              for _ in range(2 * len(vessel.thrusters))])
                for i in range(len(vessel.thrusters)):
                    sc[2 * i].put(r["thrust_scale"][:, i])
                    sc[2 * i + 1].put(r["thrust_scale_sigma"][:, i])
    chk.finish()
    t = time_in.result()
    truth_deg = truth.result() if truth is not None else None
    # thesis §4.6: the actuators' mean yaw moment over 60 s, beside every method's estimates
    t_reached = np.maximum.accumulate(np.where(np.isfinite(t), t, -np.inf))
    mean_n = rolling_mean(t_reached, yaw.result(), 60.0, in_place=True)
    heading_rad = heading.result()
    demand_from = (demand_from_deg(t_reached, heading_rad, demand["demand_x_n"].result(),
                                   demand["demand_y_n"].result())
                   if {"demand_x_n", "demand_y_n"} <= set(demand) else None)
    if shared_check:
        kalman_doubt = out["kalman"]["status"].result() == _DOUBT
    results = {}
    for name in names:
        o = {key: out[name][key].result() for key, _, _ in _RESULT_COLUMNS}
        name_misfit = misfit[name].result()
        if shared_check and name not in _KALMAN_METHODS:
            o["status"] = np.where(kalman_doubt & (o["status"] != _CONVERGING), _DOUBT,
                                   o["status"]).astype(np.uint8)
            name_misfit = misfit["kalman"].result()
        # advice (issue 12): bow into the estimated weather, and the thrust it saves
        adv = _core.advise(vjson, np.radians(o["weather_from_deg"]), o["force_n"],
                           o["status"], heading_rad, 0.0)
        # one byte a sample, compared with strings like an array of them
        o["status"] = pd.Categorical.from_codes(o["status"], categories=list(STATUS))
        extra = {"actuator_yaw_moment_nm": mean_n,
                 "suggested_heading_deg": np.degrees(adv["suggested_heading_rad"]),
                 "thrust_saving_pct": adv["thrust_saving_pct"],
                 "misfit": name_misfit}
        if demand_from is not None:
            extra["demand_from_deg"] = demand_from
        for i, th in enumerate(vessel.thrusters if name in scales else ()):
            extra[f"{th.id}_thrust_scale"] = scales[name][2 * i].result()
            extra[f"{th.id}_thrust_scale_sigma"] = scales[name][2 * i + 1].result()
        results[name] = EstimateResult(method=name, time_s=t, truth_from_deg=truth_deg,
                                       extra=extra, **o)
    return results


#: A DP controller's force demand (body frame), when a log carries it (docs/log-format.md)
DEMAND_COLUMNS = ("demand_x_n", "demand_y_n", "demand_n_nm")


def demand_from_deg(time_s: np.ndarray, heading_rad: np.ndarray, demand_x_n: np.ndarray,
                    demand_y_n: np.ndarray, window_s: float = 60.0) -> np.ndarray:
    """Where the boat's own DP controller says the weather comes from: its force demand
    turned to NED and averaged over ``window_s`` (the demand resists the weather, so the
    weather comes from where the mean demand points; thesis §4.6's second check, with the
    controller's demand in place of the modelled actuator force). NaN where the mean is
    zero or unknown. ``time_s`` must not decrease."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    d_n = c * demand_x_n - s * demand_y_n
    d_e = s * demand_x_n + c * demand_y_n
    ok = np.isfinite(d_n) & np.isfinite(d_e)
    m_n = rolling_mean(time_s, np.where(ok, d_n, np.nan), window_s)
    m_e = rolling_mean(time_s, np.where(ok, d_e, np.nan), window_s)
    out = compass_deg(np.degrees(np.arctan2(m_e, m_n)))
    out[~((np.abs(m_n) + np.abs(m_e)) > 0.0)] = np.nan
    return out


def rolling_mean(time_s: np.ndarray, x: np.ndarray, window_s: float,
                 block: int = 1 << 20, in_place: bool = False) -> np.ndarray:
    """Mean of the finite ``x`` over the window (t - window_s, t] of non-decreasing times
    (a time of -inf: no window), a block at a time so that its temporaries stay small;
    ``in_place`` writes the means over ``x`` (its sums are taken first)."""
    ok = np.isfinite(x)
    cs = np.zeros(len(x) + 1)
    np.cumsum(np.where(ok, x, 0.0), out=cs[1:])
    cn = np.zeros(len(x) + 1, dtype=np.int32 if len(x) < 2**31 else np.int64)
    np.cumsum(ok, out=cn[1:])
    del ok
    out = x if in_place else np.empty(len(x))
    for a in range(0, len(time_s), block):
        t = time_s[a:a + block]
        lo = np.searchsorted(time_s, t - window_s, side="right")
        hi = np.arange(a + 1, a + 1 + len(t))
        count = cn[hi] - cn[lo]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[a:a + len(t)] = np.where(count > 0, (cs[hi] - cs[lo]) / np.maximum(count, 1),
                                         np.nan)
    return out


class StreamingEstimator:
    """One method, one sample at a time, in the log's columns and units
    (docs/log-format.md): ``update(row) -> estimate``, the row a mapping of the columns a
    log carries (``time_s``, ``north_m``, ``east_m``, ``heading_deg``, ``u_mps``,
    ``v_mps``, ``r_dps`` and each thruster's helm columns, e.g. ``port_throttle_pct``,
    ``port_gear``, ``port_steering_deg``), the estimate a dict in the same units
    (``weather_from_deg``, ``relative_deg``, ``force_n``, ``sigma_deg``, ``status`` by
    name, ``skipped``, ``misfit``). Missing columns are missing measurements; an unknown
    column is refused by name. Equal to :func:`estimate` over the same rows (tested).
    ``update_core`` takes the core's own form (radians, per-thruster lists), as the live
    bridge does."""

    def __init__(self, vessel: Vessel, method: str, rls_lambda_per_s: float | None,
                 arx: str | Path | dict | None) -> None:
        self.vessel, self.method = vessel, method
        cfg = _method_config(method, vessel, rls_lambda_per_s, arx)
        self._core = _core.Estimator(json.dumps(cfg), vessel.to_core_json())
        self._drives = [(t, thruster_signals(vessel)[t.id]) for t in vessel.thrusters]
        self.columns = frozenset(
            ("time_s", "north_m", "east_m", "heading_deg", "u_mps", "v_mps", "r_dps")
            + tuple(c for _, cols in self._drives for c in cols))

    def update_core(self, sample: dict[str, Any]) -> dict[str, Any]:
        """One sample in the core's form (radians, per-thruster lists); the core's result."""
        return self._core.update(sample)

    def update(self, row: Any) -> dict[str, Any]:
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            import difflib

            near = difflib.get_close_matches(str(unknown[0]), sorted(self.columns), n=1)
            raise ValueError(f"row: unknown column {unknown[0]!r}"
                             + (f" (did you mean {near[0]}?)" if near else "")
                             + f"; expected some of {', '.join(sorted(self.columns))}")

        def num(key: str) -> float:
            try:
                x = float(row.get(key, math.nan))
            except (TypeError, ValueError):
                return math.nan
            return x if math.isfinite(x) else math.nan

        sample: dict[str, Any] = {
            "time_s": num("time_s"), "north_m": num("north_m"), "east_m": num("east_m"),
            "heading_rad": math.radians(num("heading_deg")), "u_mps": num("u_mps"),
            "v_mps": num("v_mps"), "r_radps": math.radians(num("r_dps")),
            "throttle": [], "gear": [], "shaft_rpm": [], "angle_rad": []}
        for t, _ in self._drives:
            if t.uses_throttle:  # as core_columns: out-of-range helm values are missing
                thr, gear = num(f"{t.id}_throttle_pct"), num(f"{t.id}_gear")
                sample["throttle"].append(thr / 100.0 if 0.0 <= thr <= 100.0 else math.nan)
                sample["gear"].append(gear if gear in (-1.0, 0.0, 1.0) else math.nan)
                sample["shaft_rpm"].append(0.0)
            else:
                sample["throttle"].append(0.0)
                sample["gear"].append(0.0)
                sample["shaft_rpm"].append(num(f"{t.id}_shaft_rpm"))
            kind = t.mount.kind
            sample["angle_rad"].append(
                math.radians(num(f"{t.id}_steering_deg")) if kind == "steerable" else
                math.radians(num(f"{t.id}_azimuth_deg")) if kind == "azimuth" else 0.0)
        if not math.isfinite(sample["time_s"]):  # no usable time: every signal missing
            for key in ("north_m", "east_m", "heading_rad", "u_mps", "v_mps", "r_radps"):
                sample[key] = math.nan
        e = self._core.update(sample)
        deg = lambda x: math.degrees(x)  # noqa: E731
        return {"weather_from_deg": deg(e["weather_from_rad"]),
                "relative_deg": deg(e["relative_rad"]), "force_n": e["force_n"],
                "sigma_deg": deg(e["sigma_rad"]), "status": STATUS[int(e["status"])],
                "skipped": bool(e["skipped"]), "misfit": e["misfit"]}


def streaming(vessel: str | Path | Vessel, *, method: str = "kalman",
              rls_lambda_per_s: float | None = None,
              arx: str | Path | dict | None = None) -> StreamingEstimator:
    """A streaming estimator for a vessel, speaking the log's columns and units:
    ``ww.streaming("thesis-30ft", method="kalman").update(row)``; the arguments in
    :func:`estimate`'s order (the vessel, then the method by keyword). See
    :class:`StreamingEstimator`."""
    if isinstance(vessel, str) and vessel in METHODS and not Path(vessel).exists():
        raise ConfigError(f"streaming: {vessel!r} is a method; expected the vessel first and "
                          f"the method by keyword: streaming(vessel, method={vessel!r})")
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    return StreamingEstimator(v, method, rls_lambda_per_s, arx)
