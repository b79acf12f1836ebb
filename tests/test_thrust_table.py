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


KNOTS = (0.0, 25.0, 50.0, 75.0, 100.0)


def curved(vessel: ww.Vessel, ahead=(1.0,) * 5, astern=(1.0,) * 5) -> ww.Vessel:
    """The linear maps tabulated at five throttles, each knot's thrust times a factor."""
    d = vessel.model_dump(mode="python")
    for t in d["thrusters"]:
        m = t["map"]
        t["map"] = {"kind": "table", "input": "throttle_pct",
                    "ahead": [[x, (m["idle_ahead_n"] + m["gain_n"] * x / 100) * f]
                              for x, f in zip(KNOTS, ahead, strict=True)],
                    "astern": [[x, (m["idle_astern_n"]
                                    + m["reverse_factor"] * m["gain_n"] * x / 100) * f]
                               for x, f in zip(KNOTS, astern, strict=True)]}
    d["name"] = "thesis-30ft-tabulated"
    return ww.load_vessel(d)


TABLE_BASE = curved(ww.load_vessel("thesis-30ft"))
TABLE_TRUTH = curved(ww.load_vessel("thesis-30ft"), (1.3, 1.15, 0.9, 0.92, 0.95),
                     (0.8, 1.2, 1.1, 1.05, 1.0))


@pytest.fixture(scope="module")
def table_fits():
    from windward import identify as idn

    prog = idn.trials_program(TABLE_BASE)
    weather = {"current": {"speed_mps": 0.3, "to_deg": 60.0},
               "wind": {"speed_mps": 5.0, "from_deg": 200.0, "gust_std_mps": 0.5}}
    return [idn.identify(idn.simulate_trials(prog, seed=s, truth=TABLE_TRUTH, **kw), TABLE_BASE)
            for s in (5, 6) for kw in ({}, {"weather": weather})]


def _knot(v: ww.Vessel, side: str, j: int) -> float:
    return getattr(v.thrusters[0].map, side)[j][1]


def test_identification_fits_the_table_knots_the_trials_reach(table_fits):
    from windward import identify as idn

    zs = []
    for res in table_fits:
        tab = res.parameters.set_index("name")
        knots = [n for n in tab.index if n.startswith("table_")]
        assert len(knots) >= 7, knots  # every astern knot and the lower ahead ones
        for n in knots:
            p = idn.parameter(n, TABLE_TRUTH)
            zs.append((tab.loc[n, "value"] - p.value(TABLE_TRUTH)) / tab.loc[n, "std_error"])
            fit, true = _knot(res.vessel, p.side, p.knot), _knot(TABLE_TRUTH, p.side, p.knot)
            base = _knot(TABLE_BASE, p.side, p.knot)
            if abs(base / true - 1) > 0.05:  # the planted errors: the fit comes closer
                assert abs(fit - true) < abs(base - true), (n, base, true, fit)
        for t in res.vessel.thrusters:  # every drive's table moves alike, and stays monotone
            assert [k[1] for k in t.map.ahead] == [k[1] for k in res.vessel.thrusters[0].map.ahead]
    assert np.max(np.abs(zs)) < 4.0, zs
    assert np.median(np.abs(zs)) < 2.0, zs


def test_knots_beyond_the_trials_are_held_with_the_base_uncertainty(table_fits, tmp_path):
    for res in table_fits:
        # the trials never ask for more than about 60 % ahead: the 75 % and 100 % knots
        assert res.held == ["table_ahead[3]_rise_n", "table_ahead[4]_rise_n"], res.held
        rise = _knot(TABLE_BASE, "ahead", 4) - _knot(TABLE_BASE, "ahead", 2)
        assert _knot(res.vessel, "ahead", 4) - _knot(res.vessel, "ahead", 2) == pytest.approx(
            rise)
        assert res.vessel.thrusters[0].uncertainty.gain_rel >= 0.15  # the default rule's
        assert res.vessel.thrusters[0].uncertainty.reverse_factor_rel < 0.2  # astern fitted
    path = table_fits[0].write_vessel(tmp_path / "tab.toml")
    back = ww.load_vessel(path)
    assert back.thrusters[0].map == table_fits[0].vessel.thrusters[0].map


def test_identification_of_mixed_maps_is_refused_in_one_line():
    from windward import identify as idn

    d = TABLE_BASE.model_dump(mode="python")
    d["thrusters"][1] = ww.load_vessel("thesis-30ft").model_dump(mode="python")["thrusters"][1]
    mixed = ww.load_vessel(d)
    log = idn.simulate_trials(idn.trials_program(mixed), seed=2)
    with pytest.raises(idn.IdentificationError, match="same knots") as e:
        idn.identify(log, mixed)
    assert "\n" not in str(e.value)
