"""Simulation from Python: one scenario, or many in parallel on all cores.

The work happens in the Rust core (``windward._core``) with the GIL released.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from windward import _core
from windward.angles import compass_deg
from windward.config import Scenario, load_scenario
from windward.errors import ConfigError
from windward.log import Log

ScenarioLike = Scenario | str | Path | dict[str, Any]


def _log(scn: Scenario, columns: dict[str, Any]) -> Log:
    frame = pd.DataFrame(columns)
    for c in frame.columns:
        if c.endswith("_gear") or c in ("alloc_saturated", "est_status"):
            frame[c] = frame[c].astype("int8")
    meta = {"source": "windward.simulate", "scenario": scn.model_dump(mode="json")}
    return Log(frame, meta)


def simulate(scenario: ScenarioLike) -> Log:
    """Runs one scenario (a :class:`Scenario`, a built-in name, a TOML path or a dict).

    Examples
    --------
    >>> log = simulate("thesis-facing")
    >>> round(log["time_s"].iloc[-1])
    300
    """
    scn = load_scenario(scenario)
    try:
        cols = _core.simulate(scn.to_core_json())
    except ValueError as e:
        raise ConfigError(f"scenario {scn.name!r}: {e}") from None
    return _log(scn, cols)


def simulate_many(scenarios: Iterable[ScenarioLike], workers: int | None = None) -> list[Log]:
    """Runs many scenarios in parallel on ``workers`` threads (all cores by default)."""
    scns = [load_scenario(s) for s in scenarios]
    try:
        results = _core.simulate_many([s.to_core_json() for s in scns], workers)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return [_log(s, c) for s, c in zip(scns, results, strict=True)]


def with_anemometer(log: Log, *, seed: int = 0, speed_std_mps: float = 0.3,
                    direction_std_deg: float = 5.0) -> Log:
    """The log with a simulated anemometer's true wind added (``ref_wind_speed_mps``,
    ``ref_wind_from_deg``): the simulator's wind at the boat (gusts included) with white
    noise of ``speed_std_mps`` and ``direction_std_deg``, as the readers give a real one."""
    import numpy as np

    rng = np.random.default_rng(seed)
    f = log.frame.copy()
    n = len(f)
    f["ref_wind_speed_mps"] = np.maximum(
        f["true_wind_speed_mps"].to_numpy() + rng.normal(0.0, speed_std_mps, n), 0.0)
    f["ref_wind_from_deg"] = compass_deg(f["true_wind_from_deg"].to_numpy()
                                         + rng.normal(0.0, direction_std_deg, n))
    return Log(f, dict(log.metadata))
