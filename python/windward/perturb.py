"""How windward draws a description of a boat away from the boat itself: the one home of the
rules by which the benchmark, identification's tests and the tuning scripts make a model
that is wrong in a known way (issue 16).

Every factor is drawn uniformly from [1 - s, 1 + s] by the caller's generator, in a fixed
order, so a seed gives the same model on every machine. There are two rules, because there
are two questions:

* :data:`UNMEASURED` (the benchmark's ``perturbed`` model, the tuning scripts): a boat whose
  thrust map nobody measured. Each drive's thrust ahead and astern on its own by ±20 % (a
  linear map's gain and reverse factor, capped at 1.5; a quadratic map's two coefficients;
  a table's two sides, each scaled whole), the masses and every damping term by ±30 %. The
  drives differ from each other, which is what turns a direction.
* :data:`IDENTIFIABLE` (identification's tests and benchmark): a truth inside the class that
  identification fits, so that recovering it is a fair test. One thrust map for every drive
  (the gain, the reverse factor and the idle thrusts of a linear map; the gains ahead and
  astern of a quadratic one; a table's knots), the sway and yaw inertia and the eight
  identified damping terms, all by ±20 %; the surge inertia, identification's known scale,
  stays; the reverse factor is capped at 1.2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windward.config import Vessel, load_vessel


@dataclass(frozen=True)
class Rule:
    """A perturbation rule: its name (docs), and the share each factor may move by."""

    name: str
    spread: float  # the thrust map's share
    body_spread: float  # the masses' and the damping's share


UNMEASURED = Rule("unmeasured", 0.2, 0.3)
IDENTIFIABLE = Rule("identifiable", 0.2, 0.2)


def perturbed_vessel(vessel: Vessel, rng: np.random.Generator, rule: Rule = UNMEASURED,
                     name: str | None = None) -> Vessel:
    """The vessel with its description drawn away by the rule (module docs); named
    ``<vessel>-perturbed`` unless ``name`` says otherwise."""
    name = name or f"{vessel.name}-perturbed"
    if rule.name == IDENTIFIABLE.name:
        return _identifiable(vessel, rng, rule, name)
    return _unmeasured(vessel, rng, rule, name)


def _unmeasured(vessel: Vessel, rng: np.random.Generator, rule: Rule, name: str) -> Vessel:
    d = vessel.model_dump(mode="python")
    m = d["mass"]
    f = lambda s=rule.body_spread: float(rng.uniform(1 - s, 1 + s))  # noqa: E731
    if m.get("matrix") is not None:
        mat = np.array(m["matrix"], dtype=float)
        scale = np.array([f(), f(), f()])
        m["matrix"] = (np.sqrt(np.outer(scale, scale)) * mat).tolist()
    else:
        for k in ("mass_kg", "inertia_z_kgm2", "added_mass_surge_kg", "added_mass_sway_kg",
                  "added_mass_yaw_kgm2"):
            m[k] = m[k] * f()
    for k in list(d["damping"]):
        d["damping"][k] = d["damping"][k] * f()
    for t in d["thrusters"]:
        mp = t["map"]
        if mp["kind"] == "linear":
            mp["gain_n"] *= f(rule.spread)
            mp["reverse_factor"] = min(mp["reverse_factor"] * f(rule.spread), 1.5)
        elif mp["kind"] == "table":
            for side in ("ahead", "astern"):
                k = f(rule.spread)
                mp[side] = [[x, y * k] for x, y in mp[side]]
        else:
            mp["k_ahead_n_per_rpm2"] *= f(rule.spread)
            mp["k_astern_n_per_rpm2"] *= f(rule.spread)
    d["name"] = name
    return load_vessel(d)


def _identifiable(vessel: Vessel, rng: np.random.Generator, rule: Rule, name: str) -> Vessel:
    # through identification's own parameters, so the truth is in the class it fits
    from windward.identify.parameters import (
        DampingTerm,
        Inertia,
        vessel_parameters,
        with_values,
    )

    params = vessel_parameters(vessel)
    spread = [rule.body_spread if isinstance(p, Inertia | DampingTerm) else rule.spread
              for p in params]
    vals = [p.value(vessel) * (1.0 + rng.uniform(-s, s)) for p, s in
            zip(params, spread, strict=True)]
    vals = [min(x, 1.2) if p.name.endswith("reverse_factor") else x
            for p, x in zip(params, vals, strict=True)]
    return with_values(vessel, params, vals, name=name)
