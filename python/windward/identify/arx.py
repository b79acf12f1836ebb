"""The 2x2 MIMO ARX model (thesis eq. 4.14) from the programmed-routine steps of the trials,
its order chosen on validation segments, written in the file format the ``arx`` estimator
reads."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from windward import _core
from windward.config import Vessel, load_vessel
from windward.identify.parameters import IdentificationError
from windward.identify.trials import trial_columns
from windward.log import Log


@dataclass
class ArxFit:
    """A 2x2 MIMO ARX model, its order and its validation scores."""

    na: int
    nb: int
    nk: int
    dt_s: float
    a: list[np.ndarray]
    b: list[np.ndarray]
    validation: dict[str, float]
    orders: pd.DataFrame

    def to_core(self) -> dict[str, Any]:
        return {"dt_s": self.dt_s, "nk": self.nk, "a": [m.tolist() for m in self.a],
                "b": [m.tolist() for m in self.b]}

    def write(self, path: str | Path, vessel: str = "") -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)

        def fmt(m: np.ndarray) -> str:
            return "[" + ", ".join("[" + ", ".join(f"{x:.10e}" for x in r) + "]" for r in m) + "]"

        v = self.validation
        text = (f"# 2x2 MIMO ARX model (thesis eq. 4.14) fitted by windward identify\n"
                f"# inputs tau_x, tau_y [N] from the thruster model, outputs u, v [m/s]\n"
                f"# validation NRMSE one step ahead u {v['one_step_u']:.3f} v "
                f"{v['one_step_v']:.3f}, simulation u {v['sim_u']:.3f} v {v['sim_v']:.3f}\n"
                f'vessel = "{vessel}"\ndt_s = {self.dt_s}\nna = {self.na}\nnb = {self.nb}\n'
                f"nk = {self.nk}\n"
                "a = [" + ", ".join(fmt(m) for m in self.a) + "]\n"
                "b = [" + ", ".join(fmt(m) for m in self.b) + "]\n")
        path.write_text(text)
        return path


def arx_regress(y: np.ndarray, u: np.ndarray, na: int, nb: int, nk: int):
    k0 = max(na, nk + nb - 1)
    phi = np.hstack([-y[k0 - i:len(y) - i] for i in range(1, na + 1)]
                    + [u[k0 - nk - j:len(u) - nk - j] for j in range(nb)])
    target = y[k0:]
    ok = np.isfinite(phi).all(axis=1) & np.isfinite(target).all(axis=1)
    theta, *_ = np.linalg.lstsq(phi[ok], target[ok], rcond=None)
    a = [theta[2 * i:2 * i + 2].T for i in range(na)]
    bb = [theta[2 * na + 2 * j:2 * na + 2 * j + 2].T for j in range(nb)]
    return a, bb


def arx_predict(a, b, nk, y: np.ndarray, u: np.ndarray, simulate: bool) -> np.ndarray:
    na, nb = len(a), len(b)
    k0 = max(na, nk + nb - 1)
    out = np.full_like(y, np.nan)
    hist = y.copy()
    for k in range(k0, len(u)):
        yk = np.zeros(2)
        for i in range(na):
            yk -= a[i] @ hist[k - 1 - i]
        for j in range(nb):
            yk += b[j] @ u[k - nk - j]
        out[k] = yk
        if simulate:
            hist[k] = yk
    return out


def fit_arx(trials: Log | list[Log], vessel: str | Path | Vessel, prefix: str = "routine",
            orders: tuple[int, ...] = (1, 2, 3)) -> ArxFit:
    """Fits the 2x2 ARX model on the trial segments whose names start with ``prefix`` (the
    programmed routine); the last third of them is kept for validation, which chooses the
    order by the simulation NRMSE."""
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    logs = trials if isinstance(trials, list) else [trials]
    cols, seg, labels = trial_columns(logs, v)
    tau = _core.actuator_tau(v.to_core_json(), cols)
    u_in = np.column_stack([tau["x_n"], tau["y_n"]])
    y = np.column_stack([cols["u_mps"], cols["v_mps"]])
    chosen = [i for i, lab in enumerate(labels) if lab.startswith(prefix)]
    if len(chosen) < 3:
        raise IdentificationError(
            f"ARX: {len(chosen)} programmed-routine segments; expected at least 3 (the "
            f"manoeuvres {prefix}-* of windward trials)")
    n_val = max(1, len(chosen) // 3)
    k_fit = np.isin(seg, chosen[:-n_val])
    k_val = np.isin(seg, chosen[-n_val:])
    first, last = np.flatnonzero(k_fit)[[0, -1]]
    vfirst, vlast = np.flatnonzero(k_val)[[0, -1]]
    dt = float(np.nanmedian(np.diff(cols["time_s"][first:last + 1])))
    rows = []
    best = None
    for na, nb in itertools.product(orders, orders):
        a, b = arx_regress(y[first:last + 1], u_in[first:last + 1], na, nb, 1)
        yv, uv = y[vfirst:vlast + 1], u_in[vfirst:vlast + 1]
        sd = np.nanstd(yv, axis=0)
        one = arx_predict(a, b, 1, yv, uv, simulate=False)
        sim = arx_predict(a, b, 1, yv, uv, simulate=True)
        s1 = np.sqrt(np.nanmean((one - yv) ** 2, axis=0)) / sd
        ss = np.sqrt(np.nanmean((sim - yv) ** 2, axis=0)) / sd
        rows.append({"na": na, "nb": nb, "one_step_u": s1[0], "one_step_v": s1[1],
                     "sim_u": ss[0], "sim_v": ss[1]})
        score = float(ss.mean())
        if best is None or score < best[0]:
            best = (score, na, nb, a, b, rows[-1])
    _, na, nb, a, b, val = best
    return ArxFit(na, nb, 1, dt, a, b, {k: float(val[k]) for k in
                                         ("one_step_u", "one_step_v", "sim_u", "sim_v")},
                  pd.DataFrame(rows))
