"""Identification from sea trials (thesis §4.1, §4.4): the joint fit of the open-loop
simulation to every trial segment at once, the weather estimated alongside, and the thesis'
stepwise procedure. See the package's docstring."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.config import Vessel, load_vessel
from windward.identify.parameters import (
    AsternGain,
    IdentificationError,
    Parameter,
    SharedMapValue,
    TableKnot,
    drive_families,
    parameter,
    table_knot_weights,
    vessel_parameters,
    with_uncertainty,
    with_values,
)
from windward.identify.trials import drive_capacity, trial_columns
from windward.identify.weather import weather_line
from windward.log import Log


@dataclass
class SegmentFit:
    index: int
    name: str
    nrmse: dict[str, float]


@dataclass
class IdentificationResult:
    """The identified vessel, each parameter with its standard error, and the fit."""

    vessel: Vessel
    method: str
    parameters: pd.DataFrame  # name, value, std_error, base
    segments: list[SegmentFit]
    current_ne_mps: tuple[float, float]
    wind_ne_mps: tuple[float, float] = (0.0, 0.0)
    force_ne_n: tuple[float, float] = (0.0, 0.0)
    measured: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    simulated: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    segment: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=np.int64))
    time_s: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    #: parameters the vessel cannot excite (no sway force: sway held at the base)
    held: list[str] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"identified {self.vessel.name} ({self.method} fit)"]
        families = drive_families(self.vessel)
        if len(families) > 1 or any(len(f) > 1 for f in families):
            ids = [t.id for t in self.vessel.thrusters]
            lines.append("one map per family of alike drives: " + "; ".join(
                "+".join(ids[i] for i in f) for f in families))
        lines += ["", f"{'parameter':<24}{'value':>14}{'std error':>12}{'base':>14}"]
        for _, r in self.parameters.iterrows():
            lines.append(f"{r['name']:<24}{r['value']:>14.5g}{r['std_error']:>12.3g}"
                         f"{r['base']:>14.5g}")
        if self.held:
            lines += ["", "held at the base (this vessel cannot excite them): "
                      + ", ".join(self.held)]
        lines += ["", "weather during the trials: "
                  + weather_line(self.current_ne_mps, self.wind_ne_mps)
                  + f"; other force N {self.force_ne_n[0]:.0f} N, E {self.force_ne_n[1]:.0f} N",
                  "",
                  f"{'segment':<22}{'NRMSE u':>9}{'v':>7}{'r':>7}"]
        for s in self.segments:
            lines.append(f"{s.name:<22}{s.nrmse['u']:>9.3f}{s.nrmse['v']:>7.3f}"
                         f"{s.nrmse['r']:>7.3f}")
        return "\n".join(lines) + "\n"

    def write_vessel(self, path: str | Path) -> Path:
        """The identified vessel as a TOML file in the presets' format."""
        import tomli_w

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.vessel.model_dump(mode="json", exclude_none=True)
        data["sources"] = dict(data.get("sources", {})) | {
            "identification": f"windward identify ({self.method}); standard errors in the report"}
        path.write_text(tomli_w.dumps(data))
        return path

    def report(self, folder: str | Path) -> Path:
        """summary.txt, parameters.csv, segments.csv and pictures of measured against
        simulated motion for every segment."""
        from windward.plot import plot_identification

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "summary.txt").write_text(self.summary())
        self.parameters.to_csv(folder / "parameters.csv", index=False)
        pd.DataFrame([{"segment": s.name, **{f"nrmse_{k}": v for k, v in s.nrmse.items()}}
                      for s in self.segments]).to_csv(folder / "segments.csv", index=False)
        plot_identification(self, folder)
        return folder


_SIGMA = np.array([0.05, 0.05, math.radians(0.5)])  # residual scales of u, v, r
#: Time the trials must weigh a thrust table's knot for it to be identified, s
MIN_KNOT_S = 3.0


def identify(trials: Log | list[Log] | str | Path | list[str | Path],
             base: str | Path | Vessel, method: str = "joint",
             name: str | None = None, verbose: bool = False) -> IdentificationResult:
    """Identifies a vessel from trial logs (with a ``segment`` column), starting from ``base``.

    ``method`` is ``"joint"`` (default; tolerates weather) or ``"stepwise"`` (thesis §4.1).
    Raises :class:`IdentificationError` when a parameter is not excited by the trials, naming
    the parameter and the manoeuvre that is missing.
    """
    from scipy.optimize import least_squares

    b = base if isinstance(base, Vessel) else load_vessel(base)
    if not isinstance(trials, list):
        trials = [trials]
    logs = [t if isinstance(t, Log) else Log.read(t) for t in trials]
    cols, seg, labels = trial_columns(logs, b)
    n_seg = len(labels)
    meas = np.column_stack([cols["u_mps"], cols["v_mps"], cols["r_radps"]])
    if np.isnan(meas[:, 2]).all():
        meas[:, 2] = np.nan  # no yaw rate logged: fit u, v only
    params = vessel_parameters(b)
    cap = drive_capacity(b)
    held: list[str] = []
    # the trials' sample step, s (how long a knot is weighed or a drive runs astern)
    dt = float(np.nanmedian(np.diff(cols["time_s"]))) if len(cols["time_s"]) > 1 else 0.0
    if cap[1] < 1e-3 * max(cap[0], 1.0):
        # no sway force at all (the Otter's fixed twin propellers): sway cannot be excited
        held = ["mass_sway_kg", "sway_linear", "sway_quadratic"]
        params = [p for p in params if p.name not in held]
    # a table's knot that no sample of the trials weighs (a throttle the trials never set)
    # is held at the base, as the sway of a boat without sway force is
    for side in ("ahead", "astern"):
        knots = [p for p in params if isinstance(p, TableKnot) and p.side == side]
        if knots:
            w = table_knot_weights(b, cols, side)
            idle = [p.name for p in knots if np.sum(w[:, p.knot] > 0.05) * dt < MIN_KNOT_S]
            held += idle
            params = [p for p in params if p.name not in idle]
    # the astern gain of a family of shaft-speed drives that the trials never reverse
    # (azimuths turn rather than reverse) is held at the base, with the base's doubt
    astern = [p.name for p in params if isinstance(p, AsternGain)
              and _astern_samples(tuple(i for f in p.families for i in f), cols) * dt
              < MIN_KNOT_S]
    held += astern
    params = [p for p in params if p.name not in astern]
    base_vals = np.array([p.value(b) for p in params])
    # scales: the base value (or a floor for zero-valued quadratic terms)
    lin = dict(zip([p.name for p in params], base_vals, strict=True))
    floor = {q: 0.5 * lin.get(q.replace("quadratic", "linear"), 1.0) or 1.0
             for q in ("surge_quadratic_ahead", "surge_quadratic_astern", "sway_quadratic",
                       "yaw_quadratic")}
    scale = np.array([abs(v) if abs(v) > 0 else floor.get(p.name, 1.0) for p, v in
                      zip(params, base_vals, strict=True)])
    f_scale = np.array([0.02 * cap[0], 0.02 * cap[0], 0.02 * cap[2]])
    n_p = len(params)
    vj_cache: dict[bytes, str] = {}

    def unpack(x: np.ndarray):
        """x = [vessel parameters / scale, current N E / 0.1 m/s, wind N E / 1 m/s,
        constant force N E and moment / f_scale]."""
        vals = {p.name: float(x[i] * scale[i]) for i, p in enumerate(params)}
        cur = x[n_p:n_p + 2] * 0.1
        wind = x[n_p + 2:n_p + 4] * 1.0
        force = (x[n_p + 4:n_p + 7] * f_scale).tolist()
        return vals, cur, wind, force

    # each segment starts from the measured velocity: take it from a centred 0.5 s mean, so
    # that one noisy sample does not bias a whole segment
    cols_sim = dict(cols)
    for k in ("u_mps", "v_mps", "r_radps"):
        cols_sim[k] = pd.Series(cols[k]).rolling(5, center=True, min_periods=1).mean() \
            .to_numpy()

    def simulate(x: np.ndarray) -> np.ndarray:
        vals, cur, wind, force = unpack(x)
        key = x[:n_p].tobytes()
        if key not in vj_cache:
            vj_cache.clear()
            vj_cache[key] = with_values(b, params, [vals[p.name] for p in params]
                                        ).to_core_json()
        r = _core.trial_response(vj_cache[key], cols_sim, seg, [float(cur[0]), float(cur[1])],
                                 [float(wind[0]), float(wind[1])], [force] * n_seg)
        return np.column_stack([r["u_mps"], r["v_mps"], r["r_radps"]])

    def residuals(x: np.ndarray) -> np.ndarray:
        sim = simulate(x)
        res = (meas - sim) / _SIGMA
        return np.nan_to_num(res, nan=0.0).ravel()

    x0 = np.concatenate([base_vals / scale, np.zeros(7)])
    lower = np.concatenate([np.array([p.lower for p in params]) / scale, np.full(7, -np.inf)])
    upper = np.concatenate([np.array([p.upper for p in params]) / scale, np.full(7, np.inf)])
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    if method == "stepwise":
        x0[:n_p] = _stepwise_start(b, params, logs, cols, seg, labels) / scale
        x = _stepwise_refine(x0, params, labels, seg, meas, simulate)
        res = _result(b, "stepwise", params, x, _Fit(x, residuals), scale, unpack, simulate,
                      meas, seg, labels, cols, name, check=False)
        res.held = held
        res.vessel = _held_knots_keep_their_doubt(res.vessel, b, held)
        return res
    if method != "joint":
        raise IdentificationError(f"method: got {method!r}; expected joint or stepwise")
    _check_excitation(params, x0, upper, residuals)
    fit = least_squares(residuals, x0, bounds=(lower, upper), x_scale=1.0, max_nfev=100,
                        xtol=1e-10, ftol=1e-10)
    if verbose:
        print(f"least_squares: status {fit.status}, nfev {fit.nfev}, cost {fit.cost:.1f}, "
              f"{fit.message}")
    res = _result(b, "joint", params, fit.x, fit, scale, unpack, simulate, meas, seg, labels,
                  cols, name)
    res.held = held
    res.vessel = _held_knots_keep_their_doubt(res.vessel, b, held)
    return res


def _astern_samples(drives: tuple[int, ...], cols: dict[str, Any]) -> int:
    """In how many samples of the trials any of these shaft-speed drives runs astern."""
    astern = np.zeros(len(cols["time_s"]), dtype=bool)
    for i in drives:
        astern |= np.nan_to_num(np.asarray(cols["shaft_rpm"][i], dtype=float)) < 0.0
    return int(astern.sum())


def _held_knots_keep_their_doubt(v: Vessel, base: Vessel, held: list[str]) -> Vessel:
    """A thrust table's knots the trials did not reach keep the base's rise, and so the
    base's uncertainty: the side's field (``gain_rel`` ahead, ``reverse_factor_rel``
    astern) is then at least the base's (its default rule when it has none). So does a
    held astern gain (``reverse_factor_rel``)."""
    sides = {n.split("[")[0].removeprefix("table_") for n in held if n.startswith("table_")}
    if "astern_gain" in held:
        sides.add("astern")
    if not sides:
        return v
    d = v.model_dump(mode="python")
    for t, tb in zip(d["thrusters"], base.thrusters, strict=True):
        u = dict(t.get("uncertainty") or {})
        ub = tb.resolved_uncertainty()  # the base's, its default rule filled in
        for side, key in (("ahead", "gain_rel"), ("astern", "reverse_factor_rel")):
            if side in sides:
                u[key] = max(float(u.get(key) or 0.0), float(ub[key]))
        t["uncertainty"] = u
    return load_vessel(d)


def _check_excitation(params: list[Parameter], x0: np.ndarray, upper: np.ndarray,
                      residuals) -> None:
    """A parameter whose change moves no residual cannot be identified: say which trial."""
    r0 = residuals(x0)
    for i, p in enumerate(params):
        x = x0.copy()
        # a 30 % change (down, where up would pass the schema's bound), or 0.3 scale units
        # for a parameter at (nearly) zero
        x[i] = 0.3 if abs(x[i]) < 1e-6 else 1.3 * x[i] if 1.3 * x[i] <= upper[i] else 0.7 * x[i]
        moved = np.abs(residuals(x) - r0)
        if np.sqrt(np.sum(moved**2)) < 1e-3 * max(1.0, math.sqrt(len(r0))):
            raise IdentificationError(
                f"parameter {p.name}: the trials do not excite it (a 30 % change moves no "
                f"measurement); expected the manoeuvre {p.manoeuvre}")


def _result(b: Vessel, method: str, params: list[Parameter], x: np.ndarray, fit, scale,
            unpack, simulate, meas, seg, labels, cols, name,
            check: bool = True) -> IdentificationResult:
    vals, cur, wind, force = unpack(x)
    n_p = len(params)
    se = np.full(n_p, np.nan)
    if fit is not None:
        jac = fit.jac.toarray() if hasattr(fit.jac, "toarray") else np.asarray(fit.jac)
        dof = max(len(fit.fun) - len(x), 1)
        # residuals of an open-loop simulation are correlated in time: inflate the variance
        # by the integrated autocorrelation time 1 + 2 sum rho_k (lags within segments, up to
        # 30 s, summed while positive)
        res = fit.fun.reshape(-1, 3)
        var = float(np.sum(res * res))
        tau_int = 1.0
        for lag in range(1, 301):
            same = seg[lag:] == seg[:-lag]
            rho = float(np.sum(res[lag:][same] * res[:-lag][same])) / max(var, 1e-300)
            if rho <= 0.0:
                break
            tau_int += 2.0 * rho
        s2 = 2.0 * fit.cost / dof * tau_int
        try:
            cov = np.linalg.pinv(jac.T @ jac) * s2
            se = np.sqrt(np.clip(np.diag(cov)[:n_p], 0, None)) * scale
        except np.linalg.LinAlgError:
            pass
        for i, p in enumerate(params):
            v = vals[p.name]
            if not check:
                break
            # too uncertain: a standard error above half the value (or, for a value near
            # zero, above a tenth of the parameter's scale)
            if not np.isfinite(se[i]) or se[i] > 0.5 * max(abs(v), 0.2 * scale[i]):
                raise IdentificationError(
                    f"parameter {p.name}: too little excitation (value {v:.4g} +- {se[i]:.2g}); "
                    f"expected the manoeuvre {p.manoeuvre}")
    values = [vals[p.name] for p in params]
    vessel = with_uncertainty(with_values(b, params, values, name=name or f"{b.name}-identified"),
                              params, values, se, gain_rel=0.10, reverse_factor_rel=0.20)
    # the base's correlation (a calibration's) belongs to the errors it had, not to these
    vessel = vessel.model_copy(update={"uncertainty_correlation": None})
    sim = simulate(x)
    segs = []
    stds = np.nanstd(meas, axis=0)
    for s, lab in enumerate(labels):
        k = seg == s
        nr = {}
        for j, sig in enumerate(("u", "v", "r")):
            d = meas[k, j] - sim[k, j]
            ok = np.isfinite(d)
            nr[sig] = float(np.sqrt(np.mean(d[ok] ** 2)) / max(stds[j], 1e-9)) if ok.any() \
                else math.nan
        segs.append(SegmentFit(s, lab, nr))
    table = pd.DataFrame({"name": [p.name for p in params],
                          "value": [vals[p.name] for p in params],
                          "std_error": se,
                          "base": [p.value(b) for p in params]})
    return IdentificationResult(vessel, method, table, segs, (float(cur[0]), float(cur[1])),
                                (float(wind[0]), float(wind[1])), (force[0], force[1]),
                                measured={"u": meas[:, 0], "v": meas[:, 1], "r": meas[:, 2]},
                                simulated={"u": sim[:, 0], "v": sim[:, 1], "r": sim[:, 2]},
                                segment=seg, time_s=cols["time_s"])


class _Fit:
    """What _result needs of a fit (x, residuals, Jacobian, cost), for a solution found
    otherwise: the Jacobian by forward differences."""

    def __init__(self, x: np.ndarray, residuals) -> None:
        self.x = x
        self.fun = residuals(x)
        self.cost = 0.5 * float(self.fun @ self.fun)
        cols = []
        for i in range(len(x)):
            h = 1e-6 * max(abs(x[i]), 1.0)
            xp = x.copy()
            xp[i] += h
            cols.append((residuals(xp) - self.fun) / h)
        self.jac = np.column_stack(cols)


def _stepwise_refine(x: np.ndarray, params: list[Parameter], labels: list[str], seg: np.ndarray,
                     meas: np.ndarray, simulate) -> np.ndarray:
    """Thesis §4.1.2, one parameter group at a time, each a one-dimensional least squares:
    the sway and yaw inertia from the sideways and turn runs with detrended velocities
    (eq. 4.4-4.9: J(m) = sum (dnu - dnu_hat)^2, dnu = nu - mean nu per segment), then the
    damping ahead, astern, in sway and in yaw, each pair (linear, quadratic) scaled together on
    the runs and coasts of its axis (the thesis tunes these by comparing runs, §4.1.2)."""
    from scipy.optimize import minimize_scalar

    names = [p.name for p in params]

    def group(segment_prefixes: tuple[str, ...], signal: int, which: list[str],
              detrend: bool) -> None:
        rows = np.isin(seg, [i for i, lab in enumerate(labels) if lab.startswith(
            segment_prefixes)])
        if not rows.any():
            return
        idx = [names.index(w) for w in which if w in names]

        def cost(c: float) -> float:
            xx = x.copy()
            xx[idx] = x[idx] * c
            sim = simulate(xx)[:, signal]
            m = meas[:, signal]
            s = 0.0
            for k in np.unique(seg[rows]):
                sel = (seg == k) & np.isfinite(m) & np.isfinite(sim)
                dm, ds = m[sel], sim[sel]
                if detrend:
                    dm, ds = dm - dm.mean(), ds - ds.mean()
                s += float(np.sum((dm - ds) ** 2))
            return s

        c = minimize_scalar(cost, bounds=(0.3, 3.0), method="bounded",
                            options={"xatol": 1e-4}).x
        x[idx] = x[idx] * c

    for _ in range(2):
        group(("sideways",), 1, ["mass_sway_kg"], detrend=True)
        group(("turn",), 2, ["mass_yaw_kgm2"], detrend=True)
        group(("accelerate-ahead", "ahead", "coast-1"), 0,
              ["surge_linear_ahead", "surge_quadratic_ahead"], detrend=False)
        group(("astern",), 0, ["surge_linear_astern", "surge_quadratic_astern"], detrend=False)
        group(("sideways", "coast-4", "coast-5"), 1, ["sway_linear", "sway_quadratic"],
              detrend=False)
        group(("turn", "coast-6"), 2, ["yaw_linear", "yaw_quadratic"], detrend=False)
    return x


def _stepwise_start(b: Vessel, params: list[Parameter], logs, cols, seg, labels) -> np.ndarray:
    """Thesis §4.1.1: gain and idle thrust from steady runs with the base damping d0
    (eq. 4.2), the reverse factor from the sideways run (eq. 4.3)."""
    from scipy.optimize import brentq

    vals = {p.name: p.value(b) for p in params}
    tau = _core.actuator_tau(b.to_core_json(), cols)
    x_n = tau["x_n"]
    u = cols["u_mps"]
    d = b.damping

    def steady(name: str) -> np.ndarray:
        if name not in labels:
            return np.zeros(len(u), dtype=bool)
        k = np.flatnonzero(seg == labels.index(name))
        return np.isin(np.arange(len(u)), k[len(k) // 2:])  # the second half: steady

    def drag(uu: float) -> float:
        if uu >= 0:
            return d.surge_linear_ahead * uu + d.surge_quadratic_ahead * uu * uu
        return d.surge_linear_astern * uu - d.surge_quadratic_astern * uu * uu

    lin = [t.map for t in b.thrusters if t.map.kind == "linear"]
    if lin:
        # the idle thrusts are the first family's (the boat's map); the other drives keep
        # their own (a bow thruster's), which the steady speed at idle also carries
        fam = next(f for f in drive_families(b) if b.thrusters[f[0]].map.kind == "linear")
        shared = {p.key: p.name for p in params
                  if isinstance(p, SharedMapValue) and p.thrusters == fam}
        base_idle = {key: sum(getattr(m, key) for m in lin)
                     for key in ("idle_ahead_n", "idle_astern_n")}
        others = {key: base_idle[key] - len(fam) * getattr(lin[0], key) for key in base_idle}
        for nm, key in (("idle-ahead", "idle_ahead_n"), ("idle-astern", "idle_astern_n")):
            k = steady(nm)
            if k.any() and key in shared:
                vals[shared[key]] = max(abs(drag(float(np.nanmean(u[k])))) - others[key],
                                        0.0) / len(fam)
        k = steady("accelerate-ahead")
        if k.any():
            # tau at base gain; the gain part scales, the idle part is the identified one
            t_model = float(np.nanmean(x_n[k]))
            idle_now = others["idle_ahead_n"] + len(fam) * vals.get(
                shared.get("idle_ahead_n", ""), lin[0].idle_ahead_n)
            g = (drag(float(np.nanmean(u[k]))) - idle_now) / max(
                t_model - base_idle["idle_ahead_n"], 1e-9) * parameter("thrust_gain", b).value(b)
            vals["thrust_gain"] = max(g, 1e-3)
        k = steady("sideways-starboard")
        # eq. 4.3 needs a drive of the family reversed in the sideways run (twin drives; a
        # RIB's outboard idles there while its bow thruster pushes)
        reversed_ = any(np.nanmin(np.asarray(cols["gear"][i], dtype=float)[k]) < 0
                        for i in fam) if k.any() else False
        if reversed_ and "reverse_factor" in shared:
            rf = parameter(shared["reverse_factor"], b)

            def angle_err(r: float) -> float:  # eq. 4.3: the sideways push points abeam
                v = with_values(b, [rf], [r])
                tt = _core.actuator_tau(v.to_core_json(), cols)
                return math.atan2(np.nanmean(tt["y_n"][k]), np.nanmean(tt["x_n"][k])) - \
                    math.pi / 2
            try:
                vals[rf.name] = brentq(angle_err, 0.2, 1.2, xtol=1e-4)
            except ValueError:
                pass
    return np.array([vals[p.name] for p in params])
