"""The weather both fits estimate alongside the boat: a current and a wind that hold still in
NED, acting through the vessel's own damping and windage (so their forces turn with the
hull), and a constant force for what the model lacks (waves). Identification fits one for the
whole session; calibration one per log, with weak priors (docs/identification.md)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from windward.angles import compass_deg


def describe_weather(current_ne_mps: Sequence[float], wind_ne_mps: Sequence[float]
                     ) -> dict[str, float]:
    """A fitted current (NED velocity, where it flows to) and wind (NED velocity of the
    air) as on screen: speeds, the current's set and the wind's "from" direction."""
    cn, ce = (float(x) for x in current_ne_mps)
    wn, we = (float(x) for x in wind_ne_mps)
    return {"current_mps": math.hypot(cn, ce),
            "current_to_deg": compass_deg(math.degrees(math.atan2(ce, cn))),
            "wind_mps": math.hypot(wn, we),
            "wind_from_deg": compass_deg(math.degrees(math.atan2(we, wn)) + 180.0)}


def weather_line(current_ne_mps: Sequence[float], wind_ne_mps: Sequence[float]) -> str:
    """One line of a report: "current 0.25 m/s to 210 deg; wind 3.0 m/s from 30 deg"."""
    w = describe_weather(current_ne_mps, wind_ne_mps)
    return (f"current {w['current_mps']:.2f} m/s to {w['current_to_deg']:.0f} deg; wind "
            f"{w['wind_mps']:.1f} m/s from {w['wind_from_deg']:.0f} deg")
