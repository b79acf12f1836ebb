"""Self-calibration of the thrust map from ordinary station keeping, with no trial programme.

Holding station, the actuator force balances the weather (thesis eq. 4.1 averaged):
``tau(p) + F_weather(psi; current, wind) = M nu_dot + C(nu) nu + d(nu)``. At one heading a
thrust-map error cannot be told from the weather. When the boat turns, the two part ways: the
map's error turns with the hull, while the weather's force follows from a current and a wind
that hold still in NED. The current acts through the damping of the relative velocity and the
wind through the windage, so that force turns with the heading exactly as the model says.
A sweep of the heading (about ±45° in 3 minutes, or the heading changes of a normal day)
therefore separates them.

The fit (scipy ``least_squares``) works on window means of that balance in NED (Hann windows
of 20 s, one every 10 s; the boat's acceleration taken by parts onto the window, so no
velocity is differentiated: :func:`_blocks`). It fits
per drive the gain, the reverse factor and the idle thrusts ahead and astern (a linear map)
or the level ahead and astern (a quadratic or table map, every knot of a side scaled
together: a sweep fixes a drive's level, not its curve's shape) and a movable drive's angle
offset, and per log a
current, a wind and a small constant NED force (the waves, felt through the hull's
``wave_drift_abeam_ratio``, and what the model lacks). It is
regularised toward the given vessel by that vessel's 1σ uncertainty (docs/vessels.md): a
parameter the data do not reach stays at its prior with its prior sigma. The fitted vessel
carries the fitted values and their standard errors (from the Jacobian, residuals scaled
by their own spread).

With too little heading diversity the fit refuses in one line, naming the sweep it needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.angles import signed_deg
from windward.config import Vessel, load_vessel
from windward.errors import WindwardError
from windward.estimate import at_origin, check_columns, core_columns
from windward.identify.parameters import (
    REVERSE_FACTOR_MAX,
    AngleOffset,
    DriveMapValue,
    DriveScale,
    Parameter,
    with_correlation,
    with_uncertainty,
    with_values,
)
from windward.identify.weather import describe_weather, weather_line
from windward.log import Log
from windward.readers.geo import FIX_VELOCITY_SPAN_S, velocity_from_fixes

#: Step between the balance's windows, s (each window spans two steps).
BLOCK_S = 10.0
#: Time over which the balance's residuals stay correlated, s (gusts, slow drift).
CORRELATION_S = 30.0
#: Least noise of the balance, as a share of the actuator force a window carries (what the
#: model cannot say of the hull).
NOISE_FLOOR_SHARE = 0.02
#: The heading span (largest minus smallest block heading) a calibration needs, deg.
MIN_SPAN_DEG = 40.0
#: A fitted parameter whose standard error stays above this share of its prior's was barely
#: told anything by the logs; the summary names it (a reading aid, not a tuned constant).
LITTLE_LEARNED_SHARE = 0.8
#: Weak priors of each log's weather: current m/s, wind m/s, other force (share of thrust).
PRIOR_CURRENT_MPS = 1.0
PRIOR_WIND_MPS = 15.0
PRIOR_OTHER_SHARE = 0.05


class CalibrationError(WindwardError):
    """Logs that cannot calibrate the vessel (too little heading diversity)."""


@dataclass
class CalibrationResult:
    """The calibrated vessel, the fitted parameters with their standard errors, per log the
    weather that went with them, and how well the balance closes before and after."""

    vessel: Vessel
    parameters: pd.DataFrame  # name, prior, value, std_error, prior_std
    weather: list[dict[str, float]]  # per log: describe_weather
    #: the balance's RMS with the given map and no weather at all
    rms_before_n: float
    rms_after_n: float
    heading_span_deg: float
    blocks: int
    notes: list[str] = field(default_factory=list)
    #: per log the fitted current and wind as NED velocities
    weather_ne: list[tuple[tuple[float, float], tuple[float, float]]] = field(
        default_factory=list)
    #: the fitted parameters' correlation (their order: ``parameters``)
    correlation: np.ndarray | None = None
    #: the balance's RMS with the given map and each log's weather fitted to it: what the
    #: weather alone can explain, so the fall from here to ``rms_after_n`` is the map's part
    rms_given_map_n: float = float("nan")

    def summary(self) -> str:
        lines = [f"calibration from {self.blocks} windows ({2 * BLOCK_S:g} s, every "
                 f"{BLOCK_S:g} s) over "
                 f"{self.heading_span_deg:.0f} deg of heading; force balance RMS "
                 f"{self.rms_before_n:.0f} N with no weather, {self.rms_given_map_n:.0f} N "
                 f"with the given map and its weather fitted, {self.rms_after_n:.0f} N "
                 "calibrated", "",
                 f"{'parameter':<26}{'prior':>12}{'fitted':>12}{'std err':>10}{'prior σ':>10}"]
        for _, r in self.parameters.iterrows():
            lines.append(f"{r['name']:<26}{r['prior']:>12.5g}{r['value']:>12.5g}"
                         f"{r['std_error']:>10.3g}{r['prior_std']:>10.3g}")
        if self.correlation is not None and len(self.parameters) > 1:
            names = list(self.parameters["name"])
            pairs = sorted(((abs(self.correlation[a, b]), a, b) for a in range(len(names))
                            for b in range(a)), reverse=True)[:4]
            lines.append("strongest correlations of the fitted errors (written to the vessel "
                         "as [uncertainty_correlation]): " + ", ".join(
                             f"{names[a]} ~ {names[b]} {self.correlation[a, b]:+.2f}"
                             for _, a, b in pairs))
        for i, (c, w) in enumerate(self.weather_ne):
            lines.append(f"log {i}: " + weather_line(c, w))
        return "\n".join(lines + self.notes) + "\n"

    def write_vessel(self, path: str | Path) -> Path:
        import tomli_w

        from windward.log import output_file

        path = Path(path)
        data = self.vessel.model_dump(mode="json", exclude_none=True)
        data["sources"] = dict(data.get("sources", {})) | {
            "calibration": "windward calibrate from station keeping; standard errors as "
                           "the thrusters' uncertainty"}
        with output_file(path, "--output") as target:
            target.write_text(tomli_w.dumps(data))
        return path

    def report(self, folder: str | Path) -> Path:
        from windward.log import output_file

        p = Path(folder) / "calibration.md"
        with output_file(p, "--report") as target:
            target.write_text("# Calibration\n\n```\n" + self.summary() + "```\n")
        return p


@dataclass
class _Blocks:
    """One log's windows: the helm columns (kept for tau), each sample's place in the two
    windows it belongs to, and per window the heading and the known part of the balance."""

    cols: dict[str, Any]
    i_rise: np.ndarray  # per sample: the window whose rising half it is in (n_blocks: none)
    w_rise: np.ndarray  # its weight there (0 where the sample is not used)
    i_fall: np.ndarray  # the window whose falling half it is in (n_blocks: none)
    w_fall: np.ndarray
    n_blocks: int
    heading_deg: np.ndarray  # circular mean per window (NaN: window left out)
    lhs_ne: np.ndarray  # (n_blocks, 2): mean of R(psi) (M nu_dot + own) that is known
    #: samples whose velocity came from the fixes' slope (the log had none there)
    velocity_from_fixes: int = 0

    def mean(self, x: np.ndarray) -> np.ndarray:
        """Window means of the per-sample rows of ``x`` (NaN rows weigh nothing)."""
        x = x.reshape(len(self.i_rise), -1)
        good = np.all(np.isfinite(x), axis=1)
        w1, w2 = np.where(good, self.w_rise, 0.0), np.where(good, self.w_fall, 0.0)
        wsum = self.sum(w1, w2)
        out = np.full((self.n_blocks, x.shape[1]), np.nan)
        for c in range(x.shape[1]):
            xc = np.where(good, x[:, c], 0.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[:, c] = self.sum(w1 * xc, w2 * xc) / wsum
        return out

    def sum(self, rise: np.ndarray, fall: np.ndarray) -> np.ndarray:
        """Per window the sum of a per-sample quantity over its rising and falling half."""
        n = self.n_blocks + 1
        return (np.bincount(self.i_rise, rise, n) + np.bincount(self.i_fall, fall, n))[:-1]

    def mean_ne(self, body_xy: np.ndarray) -> np.ndarray:
        """Window means of body-frame [X, Y] turned to NED with each sample's heading."""
        return self.mean(_to_ne(body_xy, self.cols["heading_rad"]))


def _to_ne(body_xy: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Body-frame [X, Y] rows turned to NED, each by its own heading: R(psi) [X, Y]."""
    c, s = np.cos(psi), np.sin(psi)
    return np.vstack([c * body_xy[:, 0] - s * body_xy[:, 1],
                      s * body_xy[:, 0] + c * body_xy[:, 1]]).T


def _blocks(log: Log | pd.DataFrame, vessel: Vessel) -> _Blocks:
    """The balance's window means. Windows are Hann windows of 2 BLOCK_S, one every BLOCK_S
    (each sample in two of them, its weights there summing to one). The mean of R M nu_dot,
    a derivative, is taken by parts onto the window, which is zero at both ends:
    mean_w(d(R M nu)/dt) = -sum w'(t) R M nu dt / sum w dt, and R M nu_dot =
    d(R M nu)/dt - R S(r) M nu. So no velocity is differentiated: a single sample's noise,
    0.03 m/s at 10 Hz, differenced over a block, would give a 6 t boat 25 N of false force;
    through the window it gives about 3 N, without the bias of a fitted slope. A sample
    with no velocity takes the fixes' slope (:func:`velocity_from_fixes`), counted in
    ``velocity_from_fixes``."""
    frame = log.frame if isinstance(log, Log) else log
    check_columns(frame.columns, vessel)
    cols = at_origin(core_columns(frame, vessel), vessel)  # the antenna's lever arm
    t = cols["time_s"]
    psi = cols["heading_rad"]
    # a log with no velocity over ground (GGA alone, no SOG and COG): the fixes' own slope
    no_velocity = ~(np.isfinite(cols["u_mps"]) & np.isfinite(cols["v_mps"]))
    from_fixes = 0
    if no_velocity.any():
        u_fix, v_fix = velocity_from_fixes(t, cols["north_m"], cols["east_m"], psi)
        fill = no_velocity & np.isfinite(u_fix) & np.isfinite(v_fix)
        from_fixes = int(fill.sum())
        cols["u_mps"] = np.where(fill, u_fix, cols["u_mps"])
        cols["v_mps"] = np.where(fill, v_fix, cols["v_mps"])
    r = np.where(np.isfinite(cols["r_radps"]), cols["r_radps"], 0.0)
    ok = np.isfinite(psi) & np.isfinite(cols["u_mps"]) & np.isfinite(cols["v_mps"])
    phase = (t - t[0]) / BLOCK_S
    j = np.floor(phase).astype(int)
    frac = phase - j
    # each sample's time share (its interval, gaps capped at a second) and window weights
    dt = np.minimum(np.gradient(t), 1.0) if len(t) > 1 else np.ones_like(t)
    dt = np.where(ok, dt, 0.0)
    rise = 0.5 * (1.0 - np.cos(np.pi * frac))
    n = max(int(j.max()) if len(j) else 0, 0)  # windows b = 0..n-1: [b B, (b + 2) B]
    i_rise = np.where(ok & (j < n), j, n)
    i_fall = np.where(ok & (j >= 1) & (j <= n), j - 1, n)
    blocks = _Blocks(cols, i_rise, np.where(i_rise < n, rise * dt, 0.0), i_fall,
                     np.where(i_fall < n, (1.0 - rise) * dt, 0.0), n,
                     np.full(n, np.nan), np.full((n, 2), np.nan), from_fixes)
    if n == 0:
        return blocks
    # a window is used when its samples cover at least 95 % of it (the by-parts mean of
    # the derivative is exact only over a window without holes)
    wsum = blocks.sum(blocks.w_rise, blocks.w_fall)
    cover = wsum / BLOCK_S
    sc = blocks.mean(np.vstack([np.sin(psi), np.cos(psi)]).T)
    heading = np.degrees(np.arctan2(sc[:, 0], sc[:, 1]))
    # the boat's own motion: C nu + d(nu) from the model, sample by sample
    m = np.array(vessel.mass.mass_matrix())
    own = _core.force_balance(vessel.to_core_json(), np.where(ok, psi, 0.0),
                              np.where(ok, cols["u_mps"], 0.0), np.where(ok, cols["v_mps"], 0.0),
                              r, [0.0, 0.0], [0.0, 0.0])
    nu = np.vstack([cols["u_mps"], cols["v_mps"], r]).T
    p_body = nu @ m.T  # M nu, body frame (its first two rows: the linear momentum)
    turn = np.vstack([-r * p_body[:, 1], r * p_body[:, 0]]).T  # S(r) M nu
    lhs = blocks.mean_ne(np.vstack([own["own_x_n"], own["own_y_n"]]).T - turn)
    p_ne = _to_ne(p_body, psi)
    # by parts: the rising half's weight has the derivative +pi/(2B) sin(pi frac), the
    # falling half's its negative
    slope = 0.5 * np.pi / BLOCK_S * np.sin(np.pi * frac) * dt
    for axis in range(2):
        pk = np.where(ok, np.nan_to_num(p_ne[:, axis]), 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            lhs[:, axis] -= blocks.sum(slope * pk, -slope * pk) / wsum
    bad = cover < 0.95
    heading[bad] = np.nan
    lhs[bad] = np.nan
    blocks.heading_deg, blocks.lhs_ne = heading, lhs
    return blocks


def calibration_parameters(v: Vessel) -> tuple[list[Parameter], np.ndarray, np.ndarray]:
    """Per drive what decides the direction, with its prior (the vessel's value) and prior
    sigma (its uncertainty, docs/vessels.md): a linear map's gain, reverse factor and idle
    thrusts; a quadratic or table map's level ahead and astern (:class:`DriveScale`); a
    movable drive's angle offset (:class:`AngleOffset`; a common offset is beyond a sweep's
    reach: docs/identification.md)."""
    params: list[Parameter] = []
    prior, prior_std = [], []
    hint = "a sweep of the heading while holding station"
    for i, t in enumerate(v.thrusters):
        u = t.resolved_uncertainty()
        m = t.map
        if m.kind == "linear":
            for key, lower, std in (("gain_n", 1e-6, u["gain_rel"] * m.gain_n),
                                    ("reverse_factor", 1e-6,
                                     u["reverse_factor_rel"] * m.reverse_factor),
                                    ("idle_ahead_n", 0.0, u["idle_ahead_n"]),
                                    ("idle_astern_n", 0.0, u["idle_astern_n"])):
                params.append(DriveMapValue(
                    f"thrusters[{i}].{key}", lower, hint, thruster=i, key=key,
                    upper=REVERSE_FACTOR_MAX if key == "reverse_factor" else math.inf))
                prior.append(float(getattr(m, key)))
                prior_std.append(max(float(std), 1e-9))
        else:
            for side, rel in (("ahead", u["gain_rel"]), ("astern", u["reverse_factor_rel"])):
                p = DriveScale(f"thrusters[{i}].{side}", 1e-9, hint, thruster=i, side=side)
                level = p.value(v)
                params.append(p)
                prior.append(level)
                prior_std.append(max(rel * level, 1e-9))
        if t.mount.kind != "fixed":  # a movable drive: the zero of its angle sensor
            params.append(AngleOffset(f"thrusters[{i}].angle_offset_deg", -90.0, hint,
                                      thruster=i))
            prior.append(float(t.angle_offset_deg))
            prior_std.append(max(math.degrees(u["angle_rad"]), 1e-9))
    return params, np.array(prior), np.array(prior_std)


def _tau_ne(v: Vessel, blocks: _Blocks) -> np.ndarray:
    tau = _core.actuator_tau(v.to_core_json(), blocks.cols)
    body = np.vstack([tau["x_n"], tau["y_n"]]).T
    return blocks.mean_ne(body)


def _weather_ne(v: Vessel, blocks: _Blocks, current: np.ndarray, wind: np.ndarray
                ) -> np.ndarray:
    c = blocks.cols
    ok = np.isfinite(c["heading_rad"])
    r = np.where(np.isfinite(c["r_radps"]), c["r_radps"], 0.0)
    f = _core.force_balance(v.to_core_json(), np.where(ok, c["heading_rad"], 0.0),
                            np.nan_to_num(c["u_mps"]), np.nan_to_num(c["v_mps"]), r,
                            [float(current[0]), float(current[1])],
                            [float(wind[0]), float(wind[1])])
    body = np.vstack([f["weather_x_n"], f["weather_y_n"]]).T
    return blocks.mean_ne(body)


def _other_ne(v: Vessel, blocks: _Blocks, force_ne: np.ndarray) -> np.ndarray:
    """Window means (NED) of the other force: waves and what the model lacks, a force along
    the waves (NED, its head-sea size) whose sway component the hull feels
    ``wave_drift_abeam_ratio`` times (as the simulator's wave drift and the Kalman filter's
    ``b_NE``, ``Model::wave_force``); with the ratio 1, the NED force itself."""
    k = v.wave_drift_abeam_ratio
    if k == 1.0:
        return force_ne
    psi = blocks.cols["heading_rad"]
    c, s = np.cos(psi), np.sin(psi)
    x = c * force_ne[0] + s * force_ne[1]
    y = k * (-s * force_ne[0] + c * force_ne[1])
    return blocks.mean_ne(np.vstack([x, y]).T)


def _correlation(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix of a covariance (a zero variance: uncorrelated)."""
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(sd, sd)
    c = np.where(np.isfinite(c), c, 0.0)
    np.fill_diagonal(c, 1.0)
    return np.clip(c, -1.0, 1.0)


def _span_deg(headings: np.ndarray) -> float:
    """The span of a set of headings (largest minus smallest about their circular mean), deg."""
    h = headings[np.isfinite(headings)]
    if len(h) == 0:
        return 0.0
    ref = math.atan2(np.sin(np.radians(h)).mean(), np.cos(np.radians(h)).mean())
    rel = signed_deg(h - math.degrees(ref))
    return float(rel.max() - rel.min())


def calibrate(logs: list[Log | pd.DataFrame] | Log | pd.DataFrame, vessel: str | Path | Vessel,
              *, name: str | None = None, one_weather: bool = False) -> CalibrationResult:
    """Fits the vessel's thrust map to logs of it holding station in unknown weather.

    Each log has a weather of its own (a current, a wind and an other force), so only the
    heading changes within a log tell the map from the weather; with ``one_weather`` the logs
    share one (logs of one outing, a few holds at different headings in the same weather),
    and the heading changes between them count as well.

    Raises :class:`CalibrationError` when the heading spans less than ``MIN_SPAN_DEG`` under
    one weather."""
    from scipy.optimize import least_squares

    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    logs = logs if isinstance(logs, list) else [logs]
    params, prior, prior_std = calibration_parameters(v)
    blocks = [_blocks(lg, v) for lg in logs]
    headings = np.concatenate([b.heading_deg for b in blocks])
    headings = headings[np.isfinite(headings)]
    if len(headings) < 6:
        raise CalibrationError(f"calibrate: {len(headings)} windows of {2 * BLOCK_S:g} s "
                               "with heading and velocity (or fixes to take it from); expected "
                               "at least 3 minutes of "
                               "station keeping")
    together = _span_deg(headings)
    span = together if one_weather or len(blocks) == 1 else max(
        _span_deg(b.heading_deg) for b in blocks)
    if span < MIN_SPAN_DEG:
        if len(blocks) > 1 and not one_weather and together >= MIN_SPAN_DEG:
            raise CalibrationError(
                f"calibrate: each log has a weather of its own, and the widest log spans "
                f"{span:.0f} deg of heading (the logs together {together:.0f} deg); expected "
                f"a sweep of at least {MIN_SPAN_DEG:.0f} deg within a log, or logs of one "
                "weather (--one-weather) that span as much together")
        raise CalibrationError(
            f"calibrate: the logs span {together:.0f} deg of heading; expected a sweep of at "
            f"least {MIN_SPAN_DEG:.0f} deg (e.g. ±45 deg in 3 minutes: see the sweep in "
            "`windward trials`)")
    total = sum(t.map.max_thrust_ahead_n for t in v.thrusters) or 1.0
    n_weathers = 1 if one_weather else len(blocks)
    weather_of = [0 if one_weather else j for j in range(len(blocks))]
    nw = 6 * n_weathers
    w_scale = np.tile([PRIOR_CURRENT_MPS] * 2 + [PRIOR_WIND_MPS] * 2
                      + [PRIOR_OTHER_SHARE * total] * 2, n_weathers)

    def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return prior + z[:len(params)] * prior_std, z[len(params):] * w_scale

    def balance(z: np.ndarray) -> np.ndarray:
        x, w = unpack(z)
        vv = with_values(v, params, x)
        res = []
        for j, b in enumerate(blocks):
            wj = w[6 * weather_of[j]:6 * weather_of[j] + 6]
            r = (_tau_ne(vv, b) + _weather_ne(vv, b, wj[0:2], wj[2:4])
                 + _other_ne(vv, b, wj[4:6]) - b.lhs_ne)
            res.append(r[np.all(np.isfinite(r), axis=1)].ravel())
        return np.concatenate(res)

    sigma = [0.02 * total]  # the balance's noise, re-estimated from the first fit

    def residuals(z: np.ndarray) -> np.ndarray:
        return np.concatenate([balance(z) / sigma[0], z])  # z: priors, in their sigmas

    # start each log's weather where the balance closes on average: the other force takes
    # the mean imbalance, and a light current and wind push the same way (a wind or current
    # of exactly zero has no gradient: the forces are quadratic in them)
    z0 = np.zeros(len(params) + nw)
    for g in range(n_weathers):
        mine = [b for j, b in enumerate(blocks) if weather_of[j] == g]
        gap = -np.nanmean(np.concatenate([_tau_ne(v, b) - b.lhs_ne for b in mine]), axis=0)
        push = gap / max(float(np.hypot(*gap)), 1e-9)
        start = np.r_[0.1 * push, 3.0 * push, gap]  # wind and current go where they push
        z0[len(params) + 6 * g:len(params) + 6 * g + 6] = start / w_scale[6 * g:6 * g + 6]
    before = balance(np.r_[np.zeros(len(params)), np.zeros(nw)])
    fit = least_squares(residuals, z0, x_scale=1.0, method="trf")
    # the balance's noise from the first fit's residuals: per degree of freedom, with the
    # windows counted as independent only every CORRELATION_S (gusts, slow wave drift and
    # the controller's own motion correlate neighbouring windows, which also overlap by
    # half), and not below NOISE_FLOOR_SHARE of the actuator force a window carries. A 200 s
    # sweep has fewer such equations than parameters, so n_eff stays at 1 and CORRELATION_S
    # then sets how far sigma is widened beyond the residuals' rms (sqrt(rows * BLOCK_S /
    # CORRELATION_S)); scripts/tune_calibration_noise.py chose both constants
    r1 = balance(fit.x)
    n_eff = max(len(r1) * BLOCK_S / CORRELATION_S - len(params) - nw, 1.0)
    scale = float(np.sqrt(np.sum(r1 ** 2) / n_eff * BLOCK_S / CORRELATION_S))
    floor = NOISE_FLOOR_SHARE * float(np.nanmean([np.nanmean(np.hypot(*_tau_ne(v, b).T))
                                               for b in blocks]))
    sigma[0] = max(scale, floor, 1e-6 * total)
    given = least_squares(lambda zw: residuals(np.r_[np.zeros(len(params)), zw]),
                          fit.x[len(params):], x_scale=1.0, method="trf")
    given_map = balance(np.r_[np.zeros(len(params)), given.x])
    fit = least_squares(residuals, fit.x, x_scale=1.0, method="trf")
    after = balance(fit.x)
    jac = fit.jac
    try:
        cov_z = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov_z = np.linalg.pinv(jac.T @ jac)
    se_z = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    x, w = unpack(fit.x)
    se = se_z[:len(params)] * prior_std
    correlation = _correlation(cov_z[:len(params), :len(params)])
    out = with_correlation(with_uncertainty(with_values(v, params, x), params, x, se), params,
                           correlation)
    if name:
        out = out.model_copy(update={"name": name})
    weather_ne = [(tuple(float(x) for x in w[6 * g:6 * g + 2]),
                   tuple(float(x) for x in w[6 * g + 2:6 * g + 4])) for g in weather_of]
    weather = [describe_weather(c, wd) for c, wd in weather_ne]
    table = pd.DataFrame({"name": [p.name for p in params], "prior": prior, "value": x,
                          "std_error": se, "prior_std": prior_std})
    notes = []
    derived = sum(b.velocity_from_fixes for b in blocks)
    if derived:
        notes.append(f"the velocity of {derived} samples came from the fixes' slope over "
                     f"{FIX_VELOCITY_SPAN_S:g} s (the logs have no SOG and COG or speed log "
                     "there): the boat's motion against the receiver's wander is then unseen, "
                     "and the fit looser than with a velocity (docs/identification.md)")
    vague = [p.name for p, e, s0 in zip(params, se, prior_std, strict=True)
             if e > LITTLE_LEARNED_SHARE * s0]
    if vague:
        notes.append(f"the logs told little about {', '.join(vague)} (standard error above "
                     f"{LITTLE_LEARNED_SHARE:g} of the prior's): they keep about their given "
                     "value and uncertainty; a wider sweep or stronger weather tells more")
    return CalibrationResult(out, table, weather, float(np.sqrt(np.mean(before ** 2))),
                             float(np.sqrt(np.mean(after ** 2))), span,
                             int(sum(np.isfinite(b.heading_deg).sum() for b in blocks)),
                             weather_ne=weather_ne,
                             correlation=correlation,
                             notes=notes,
                             rms_given_map_n=float(np.sqrt(np.mean(given_map ** 2))))
