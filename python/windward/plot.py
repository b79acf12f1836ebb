"""Pictures of a log: track, heading, forces and the weather's direction over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from windward.angles import circular_mean_deg, compass_deg, signed_deg
from windward.log import Log  # noqa: E402


def plot_log(log: Log, path: str | Path, title: str | None = None) -> Path:
    """Writes a four-panel picture of a simulated log (it needs the ``true_*`` columns)."""
    f = log.frame
    t = f["time_s"].to_numpy()
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    a = ax[0, 0]
    a.plot(f["east_m"], f["north_m"], ".", ms=1.5, alpha=0.35, label="GNSS")
    a.plot(f["true_east_m"], f["true_north_m"], "-", lw=1.2, label="true track")
    if "setpoint_north_m" in f and f["setpoint_north_m"].notna().any():
        a.plot(f["setpoint_east_m"], f["setpoint_north_m"], "k+", ms=12, label="setpoint")
    a.set_xlabel("east [m]")
    a.set_ylabel("north [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.set_title("track (NED)")
    a.legend(loc="best", fontsize=8)

    a = ax[0, 1]
    a.plot(t, f["heading_deg"], ".", ms=1.5, alpha=0.35, label="compass")
    a.plot(t, f["true_heading_deg"], "-", lw=1.2, label="true heading")
    if "setpoint_heading_deg" in f and f["setpoint_heading_deg"].notna().any():
        a.plot(t, f["setpoint_heading_deg"], "k--", lw=1, label="setpoint")
    a.set_xlabel("time [s]")
    a.set_ylabel("heading [deg]")
    a.set_title("heading")
    a.legend(loc="best", fontsize=8)

    a = ax[1, 0]
    psi = np.radians(f["true_heading_deg"].to_numpy())
    c, s = np.cos(psi), np.sin(psi)
    tau_n = c * f["true_tau_x_n"] - s * f["true_tau_y_n"]
    tau_e = s * f["true_tau_x_n"] + c * f["true_tau_y_n"]
    a.plot(t, tau_n, lw=0.8, label="actuators north")
    a.plot(t, tau_e, lw=0.8, label="actuators east")
    a.plot(t, f["true_env_north_n"], lw=0.8, label="weather north")
    a.plot(t, f["true_env_east_n"], lw=0.8, label="weather east")
    a.set_xlabel("time [s]")
    a.set_ylabel("force [N]")
    a.set_title("actuator and weather forces (NED)")
    a.legend(loc="best", fontsize=8, ncol=2)

    a = ax[1, 1]
    a.plot(t, f["true_weather_from_deg"], lw=1.2, label="lumped force from (60 s mean)")
    a.plot(t, f["true_wind_from_deg"], lw=0.6, alpha=0.6, label="wind from")
    a.plot(t, compass_deg(f["true_current_to_deg"] + 180.0), lw=0.6, alpha=0.6,
           label="current from")
    a.set_ylim(0, 360)
    a.set_yticks(range(0, 361, 45))
    a.set_xlabel("time [s]")
    a.set_ylabel("direction [deg, from]")
    a.set_title("where the weather comes from (truth)")
    a.legend(loc="best", fontsize=8)
    return _save(fig, path, dpi=110, title=title)


def _unwrap_near(deg: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """deg moved by whole turns to lie within 180 of ref, so lines do not jump at 0/360."""
    return ref + signed_deg(deg - ref)


def plot_estimate(result, ax=None):
    """One method: estimate with its ±1σ band and the truth (thesis Figs 5.4-5.10 analogue)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(8, 3))
    t = result.time_s
    est = np.asarray(result.weather_from_deg, dtype=float)
    if result.truth_from_deg is not None:
        ref = np.asarray(result.truth_from_deg, dtype=float)
        ref = np.where(np.isfinite(ref), ref, np.nanmedian(ref))
    else:  # the estimates' circular mean: a median of angles near 0/360 lands across the rose
        mean = circular_mean_deg(est)
        ref = np.full_like(est, 0.0 if np.isnan(mean) else signed_deg(mean))
    e = _unwrap_near(est, ref)
    s = np.minimum(np.asarray(result.sigma_deg, dtype=float), 90.0)
    ax.fill_between(t, e - s, e + s, alpha=0.25, lw=0, label="±1σ")
    ax.plot(t, e, lw=1.0, label=f"{result.method}")
    if result.truth_from_deg is not None:
        ax.plot(t, ref, "k--", lw=1.0, label="truth")
    demand = result.extra.get("demand_from_deg")
    if demand is not None:  # the boat's own DP controller: its mean demand's direction
        d = np.asarray(demand, dtype=float)
        ax.plot(t, _unwrap_near(d, np.where(np.isfinite(ref), ref, 0.0)), ":", color="C3",
                lw=1.2, label="DP demand (60 s mean)")
    span = ref if result.truth_from_deg is not None else e
    lo, hi = np.nanpercentile(span, 1) - 60, np.nanpercentile(span, 99) + 60
    ax.set_ylim(lo, hi)
    ax.set_ylabel("weather from [deg]")
    ax.set_title(result.method, fontsize=10)
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    return ax


def plot_estimates(results: dict, path: str | Path, title: str | None = None) -> Path:
    """Every method in its own panel, estimate ±1σ against truth over time."""
    n = len(results)
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n + 0.6), sharex=True,
                             constrained_layout=True, squeeze=False)
    for ax, r in zip(axes[:, 0], results.values(), strict=True):
        plot_estimate(r, ax=ax)
    axes[-1, 0].set_xlabel("time [s]")
    return _save(fig, path, title=title)


def plot_identification(result, folder: str | Path, per_figure: int = 8) -> list[Path]:
    """Measured against simulated u, v, r for every trial segment, a few segments per file."""
    folder = Path(folder)
    paths = []
    segs = result.segments
    for f0 in range(0, len(segs), per_figure):
        chunk = segs[f0:f0 + per_figure]
        fig, axes = plt.subplots(len(chunk), 3, figsize=(12, 1.9 * len(chunk) + 0.8),
                                 constrained_layout=True, squeeze=False)
        for row, s in zip(axes, chunk, strict=True):
            k = result.segment == s.index
            t = result.time_s[k] - result.time_s[k][0]
            for ax, sig, unit, scale in zip(row, ("u", "v", "r"), ("m/s", "m/s", "deg/s"),
                                            (1.0, 1.0, 180.0 / np.pi), strict=True):
                ax.plot(t, result.measured[sig][k] * scale, ".", ms=1.5, label="measured")
                ax.plot(t, result.simulated[sig][k] * scale, "-", lw=1.0, label="simulated")
                ax.set_title(f"{s.name}: {sig} (NRMSE {s.nrmse[sig]:.2f})", fontsize=8)
                ax.set_ylabel(unit, fontsize=8)
                ax.tick_params(labelsize=7)
        axes[0, 0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel("time in segment [s]", fontsize=8)
        paths.append(_save(fig, folder / f"segments-{f0 // per_figure + 1:02d}.png", dpi=90))
    return paths


def bench_figures(table, out: Path) -> dict[str, Path]:
    """The benchmark's pictures; returns {title: path}."""
    import pandas as pd

    from windward.bench import steady_cells
    from windward.estimate import estimate
    from windward.sim import simulate

    out = Path(out)
    figs: dict[str, Path] = {}
    steady = steady_cells(table)
    steady = steady[steady["model"] == "exact"]
    methods = [m for m in steady["method"].unique() if m != "baseline-gain-free"]

    # error against relative heading (polar)
    fig = plt.figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    for m in methods:
        g = steady[steady["method"] == m].groupby("relative_deg")["median_error_deg"].median()
        th = np.radians(np.r_[g.index.to_numpy(), g.index[0]])
        ax.plot(th, np.r_[g.to_numpy(), g.iloc[0]], "-o", ms=3, label=m)
    ax.set_title("median error [deg] against the weather's bearing from the bow", fontsize=10)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.1, -0.15), ncol=3)
    figs["Error against relative heading"] = _save(fig, out / "polar.png")

    # error against weather strength
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for m in methods:
        g = steady[steady["method"] == m]
        ax.loglog(g["force_n"], g["median_error_deg"].clip(lower=0.05), ".", ms=4, label=m)
    ax.set_xlabel("weather force (60 s mean) [N]")
    ax.set_ylabel("median error [deg]")
    ax.axhline(45.0, color="k", lw=0.8, ls="--")
    ax.text(ax.get_xlim()[0], 47, " thesis: 45 deg", fontsize=7)
    ax.legend(fontsize=7)
    figs["Error against weather strength"] = _save(fig, out / "strength.png")

    # convergence: share of cells settled within 22.5 and 10 deg by time t
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True, sharey=True)
    t = np.linspace(0, 300, 301)
    for ax, key, bound in zip(axes, ("time_to_22_5_s", "time_to_10_s"), (22.5, 10.0),
                              strict=True):
        for m in methods:
            v = steady[steady["method"] == m][key].to_numpy()
            ax.plot(t, [(v <= x).mean() for x in t], label=m)
        ax.set_xlabel("time since the start [s]")
        ax.set_title(f"share of runs settled within {bound} deg", fontsize=10)
    axes[0].set_ylabel("share of runs")
    axes[1].legend(fontsize=7)
    figs["Convergence"] = _save(fig, out / "convergence.png")

    # the thesis' three experiments (Figs 5.4-5.10) and its generality test (Fig 5.11)
    for name, vessel, title in (("thesis-away", "thesis-30ft", "Facing away (thesis Figs 5.4-5.6)"),
                                ("thesis-facing", "thesis-30ft", "Facing (thesis Figs 5.8-5.10)"),
                                ("thesis-quarter-turn", "thesis-30ft", "Quarter turn"),
                                ("cruiser-hold", "thesis-30ft",
                                 "30 ft model on the 50 ft boat (thesis Fig 5.11)")):
        log = simulate(name)
        res = estimate(log.without_truth(), vessel, methods="all")
        for r in res.values():
            r.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        figs[title] = plot_estimates(res, out / f"{name}-{vessel}.png", title=title)
    del pd
    return figs


def _save(fig, path: str | Path, dpi: int = 100, title: str | None = None) -> Path:
    """Writes a figure (and its folder), then frees it."""
    if title:
        fig.suptitle(title)
    from windward.log import output_file

    path = Path(path)
    try:
        with output_file(path, "picture") as target:
            fig.savefig(target, dpi=dpi, format=path.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return path
