"""Lookup-table thrust maps (issue 10, part 4): a third kind of map beside linear and
quadratic, tabulated per drive ahead and astern, linear between knots."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.config import ConfigError


def as_table(vessel: ww.Vessel) -> ww.Vessel:
    """The vessel with each linear map written as a throttle table (exact: the map is
    linear in throttle, so two knots per side reproduce it)."""
    d = vessel.model_dump(mode="python")
    for t in d["thrusters"]:
        m = t["map"]
        t["map"] = {"kind": "table", "input": "throttle_pct",
                    "ahead": [[0.0, m["idle_ahead_n"]], [100.0, m["idle_ahead_n"] + m["gain_n"]]],
                    "astern": [[0.0, m["idle_astern_n"]],
                               [100.0, m["idle_astern_n"] + m["reverse_factor"] * m["gain_n"]]]}
        t["uncertainty"] = {"gain_rel": 0.0, "reverse_factor_rel": 0.0, "idle_ahead_n": 0.0,
                            "idle_astern_n": 0.0, "angle_deg": 0.0}
    d["name"] = f"{vessel.name}-table"
    return ww.load_vessel(d)


def test_a_linear_map_as_a_table_simulates_and_estimates_the_same():
    lin = ww.load_vessel("thesis-30ft").exactly_known()
    tab = as_table(lin)
    scn = ww.load_scenario("thesis-quarter-turn").with_changes(duration_s=150.0)
    a = ww.simulate(scn.with_changes(vessel=lin.model_dump()))
    b = ww.simulate(scn.with_changes(vessel=tab.model_dump()))
    assert list(a.columns) == list(b.columns)
    np.testing.assert_allclose(b.frame.to_numpy(float), a.frame.to_numpy(float), rtol=1e-9,
                               atol=1e-6, equal_nan=True)
    ea = ww.estimate(a.without_truth(), lin, methods=["kalman", "baseline"])
    eb = ww.estimate(a.without_truth(), tab, methods=["kalman", "baseline"])
    for m in ea:
        np.testing.assert_allclose(eb[m].weather_from_deg, ea[m].weather_from_deg, atol=1e-9,
                                   equal_nan=True)


def test_a_curved_table_interpolates_between_its_knots():
    v = ww.load_vessel("thesis-30ft").model_dump(mode="python")
    for t in v["thrusters"]:
        t["map"] = {"kind": "table", "input": "throttle_pct",
                    "ahead": [[0, 500], [20, 1000], [60, 5000], [100, 9000]],
                    "astern": [[0, 400], [100, 3000]]}
    tab = ww.load_vessel(v)
    # the allocation inverts the table: a demand it can meet comes back exactly
    from windward import _core

    for demand in ([2000.0, 0.0, 0.0], [-1500.0, 0.0, 0.0], [0.0, 300.0, 0.0]):
        a = _core.allocate(tab.to_core_json(), demand)
        np.testing.assert_allclose(a["achieved"], demand, atol=1e-6 * 9000)
        cmds = _core.helm_commands(tab.to_core_json(), a["thrust_n"], a["alpha_rad"])
        for c, f in zip(cmds, a["thrust_n"], strict=True):
            if c["gear"] > 0:  # the command lands on the table's line through its knots
                x = 100 * c["throttle"]
                assert f == pytest.approx(np.interp(x, [0, 20, 60, 100],
                                                    [500, 1000, 5000, 9000]), abs=1e-6)


@pytest.mark.parametrize("table,word", [
    ({"ahead": [[0, 500]], "astern": [[0, 400], [100, 3000]]}, "ahead"),
    ({"ahead": [[0, 500], [50, 400]], "astern": [[0, 400], [100, 3000]]}, "not decreasing"),
    ({"ahead": [[0, 500], [150, 900]], "astern": [[0, 400], [100, 3000]]}, "0-100"),
    ({"ahead": [[50, 500], [20, 900]], "astern": [[0, 400], [100, 3000]]}, "increasing"),
])
def test_bad_tables_are_refused_naming_the_knot(table, word):
    v = ww.load_vessel("thesis-30ft").model_dump(mode="python")
    v["thrusters"][0]["map"] = {"kind": "table", "input": "throttle_pct", **table}
    with pytest.raises(ConfigError, match=word):
        ww.load_vessel(v)


def test_identification_of_a_table_is_refused_in_one_line():
    from windward import identify as idn

    tab = as_table(ww.load_vessel("thesis-30ft"))
    log = idn.simulate_trials(idn.trials_program(tab), seed=2)  # a table boat runs trials
    with pytest.raises(idn.IdentificationError, match="tables") as e:
        idn.identify(log, tab)
    assert "\n" not in str(e.value)
