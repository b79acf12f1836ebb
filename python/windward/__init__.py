"""windward: where the weather comes from, for boats holding station.

The package users meet: vessel and scenario descriptions (:mod:`windward.config`), the
simulator (:func:`simulate`, :func:`simulate_many`), logs (:class:`Log`) and the command
line (``windward``). The numerics live in the Rust core, ``windward._core``.
"""

from windward.config import (
    Scenario,
    Vessel,
    load_scenario,
    load_vessel,
    scenario_presets,
    vessel_presets,
)
from windward.errors import ConfigError, LogError, WindwardError
from windward.estimate import EstimateResult, estimate, streaming
from windward.log import Log
from windward.sim import simulate, simulate_many

__all__ = [
    "ConfigError",
    "EstimateResult",
    "Log",
    "LogError",
    "Scenario",
    "Vessel",
    "WindwardError",
    "load_scenario",
    "load_vessel",
    "scenario_presets",
    "estimate",
    "simulate",
    "simulate_many",
    "streaming",
    "vessel_presets",
]
__version__ = "0.1.0"
