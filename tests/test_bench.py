"""Benchmark metrics against hand-computed cases, and a small run whose report is complete."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from windward.bench import (
    Cell,
    cell_metrics,
    matrix,
    run_bench,
    scenario_of,
    steady_cells,
    turn_controls,
)
from windward.estimate import EstimateResult, circular_error_deg


def _result(est, truth, sigma, status=None, dt=1.0):
    n = len(est)
    return EstimateResult(
        method="m", time_s=np.arange(n) * dt, weather_from_deg=np.asarray(est, float),
        relative_deg=np.zeros(n), force_n=np.ones(n), sigma_deg=np.asarray(sigma, float),
        status=np.asarray(status if status is not None else ["ok"] * n),
        skipped=np.zeros(n, bool), truth_from_deg=np.asarray(truth, float))


def test_circular_error_across_north():
    assert circular_error_deg(359.0, 1.0) == pytest.approx(-2.0)
    assert circular_error_deg(1.0, 359.0) == pytest.approx(2.0)
    assert circular_error_deg(180.0, 0.0) == pytest.approx(-180.0)
    assert circular_error_deg(90.0, 270.0 + 720.0) == pytest.approx(-180.0)


def test_median_p95_coverage_and_convergence_times_by_hand():
    # truth 0 deg; estimate errors: 40, 30, 20, 15, 5, then 2 x 6 (across north: 358 = -2)
    est = [40, 30, 20, 15, 5, 2, 358, 2, 358, 2, 358]
    sigma = [50, 50, 50, 10, 10, 3, 3, 1, 1, 1, 1]
    status = ["converging"] * 3 + ["ok"] * 8
    m = _result(est, np.zeros(len(est)), sigma, status).metrics()
    # after convergence (index 3 on): |err| = 15, 5, 2, 2, 2, 2, 2, 2
    assert m["median_error_deg"] == pytest.approx(2.0)
    assert m["p95_error_deg"] == pytest.approx(np.percentile([15, 5, 2, 2, 2, 2, 2, 2], 95))
    # within sigma: 15<=10 no, 5<=10 yes, 2<=3 yes x2, 2<=1 no x4 -> 3 of 8
    assert m["coverage_1sigma"] == pytest.approx(3 / 8)
    # error > 22.5 last at index 1 -> settled from t = 2 s; > 10 last at index 3 -> t = 4 s
    assert m["time_to_22_5_s"] == pytest.approx(2.0)
    assert m["time_to_10_s"] == pytest.approx(4.0)
    assert m["converged_at_s"] == pytest.approx(3.0)


def test_never_settling_is_infinite_and_reconvergence_counts_from_the_change():
    est = [0, 0, 0, 0, 90, 90, 60, 20, 5, 0]
    truth = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    m = cell_metrics(_result(est, truth, np.ones(10)), change_time_s=4.0)
    assert m["reconverge_22_5_s"] == pytest.approx(3.0)  # last > 22.5 at t = 6 -> 7 - 4
    assert m["reconverge_10_s"] == pytest.approx(4.0)
    # a turn of the boat at 4 s, scored against the sharp truth given apart
    m = cell_metrics(_result(est, truth, np.ones(10)), None, turn_time_s=4.0,
                     sharp_truth_deg=np.asarray(truth, dtype=float))
    assert m["turn_settle_10_s"] == pytest.approx(4.0)
    assert m["turn_p95_error_deg"] > 10.0
    never = _result([0, 0, 50], [0, 0, 0], [1, 1, 1]).metrics()
    assert math.isinf(never["time_to_22_5_s"])


def test_matrix_has_the_issue_dimensions():
    cells = matrix(quick=False)
    assert {c.vessel for c in cells} == {"thesis-30ft", "cruiser-50ft", "otter", "supply"}
    assert {c.weather for c in cells} == {"current", "aligned", "crossed", "gusty-waves",
                                          "light"}
    assert len({c.relative_deg for c in cells if c.vessel == "supply" and not c.turn_deg}) == 12
    assert any(c.change for c in cells)
    # issue 11: turns of the boat of 45, 90 and 180 deg at four oblique angles, not the otter
    turns = [c for c in cells if c.turn_deg]
    assert {c.turn_deg for c in turns} == {45.0, 90.0, 180.0}
    assert {c.relative_deg for c in turns} == {45.0, 135.0, 225.0, 315.0}
    assert {c.vessel for c in turns} == {"thesis-30ft", "cruiser-50ft", "supply"}
    assert {c.weather for c in turns} == {"aligned", "crossed"}
    sp = scenario_of(turns[0], 1)["setpoints"]
    assert sp[-1]["time_s"] == 150.0 and sp[-1]["heading_deg"] == pytest.approx(
        sp[0]["heading_deg"] + turns[0].turn_deg)
    assert not any(c.control for c in cells)  # controls only when asked for


def test_a_turns_control_is_its_weather_held_at_the_final_heading():
    cells = matrix(quick=False, controls=True)
    controls = [c for c in cells if c.control]
    turns = [c for c in cells if c.turn_deg == 90.0]
    assert len(controls) == len(turns) and not any(c.turn_deg or c.change for c in controls)
    for t in turns[:8]:
        c = Cell(t.vessel, t.weather, (t.relative_deg - 90.0) % 360.0, t.seed, control=True)
        assert c in controls
        st, sc = scenario_of(t, 3), scenario_of(c, 3)
        # the same weather and seed; one setpoint, the turn's final heading
        for key in ("seed", "current", "wind", "waves", "duration_s"):
            assert st[key] == sc[key], key
        assert len(sc["setpoints"]) == 1
        assert sc["setpoints"][0]["heading_deg"] % 360.0 == pytest.approx(
            st["setpoints"][-1]["heading_deg"] % 360.0)
    assert len({c.seed for c in cells}) >= 2
    # deterministic for a seed, different for another
    c = Cell("supply", "crossed", 60.0, 0)
    assert scenario_of(c, 1) == scenario_of(c, 1)
    assert scenario_of(c, 1)["seed"] != scenario_of(c, 2)["seed"]


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return out, run_bench(out, quick=True, workers=2, seed=5)


def test_small_bench_report_has_every_section(small_bench):
    out, table = small_bench
    text = (out / "report.md").read_text()
    for section in ("## Summary", "## By model of the boat", "## By vessel", "## By weather",
                    "## Identification", "## Pictures", "Error against relative heading",
                    "Error against weather strength", "Convergence", "thesis Figs 5.4-5.6",
                    "thesis Fig 5.11", "thesis (best"):
        assert section in text, section
    for p in ("polar.png", "strength.png", "convergence.png", "cells.csv"):
        assert (out / p).stat().st_size > 1000, p
    assert {"exact", "perturbed", "identified"} <= set(table["model"])
    assert "reconverge_22_5_s" in table.columns


def test_small_bench_is_deterministic_and_scores_the_kalman_filter(small_bench, tmp_path):
    _, table = small_bench
    again = run_bench(tmp_path, quick=True, workers=1, seed=5)
    cols = ["vessel", "weather", "relative_deg", "model", "method", "median_error_deg"]
    a = table[cols].sort_values(cols[:5]).reset_index(drop=True)
    b = again[cols].sort_values(cols[:5]).reset_index(drop=True)
    np.testing.assert_allclose(a["median_error_deg"], b["median_error_deg"], rtol=1e-12)
    k = table[(table["method"] == "kalman") & (table["model"] == "exact") & ~table["change"]]
    assert k["median_error_deg"].median() < 5.0


def test_the_payoff_counts_the_time_the_in_loop_estimate_is_within_10_degrees():
    """est_within_10_share: the share of rows whose in-loop estimate is within 10 deg of the
    sharp truth, across north (359 vs 5 is 6 deg off), a missing estimate counting as out;
    NaN without an estimator in the loop."""
    import pandas as pd

    from windward.bench import _within_share

    f = pd.DataFrame({"est_weather_from_deg": [359.0, 10.0, 40.0, np.nan, 100.0],
                      "true_weather_from_10s_deg": [5.0, 0.0, 10.0, 10.0, 95.0]})
    rows = np.ones(len(f), dtype=bool)
    assert _within_share(f, rows, 10.0) == 3 / 5
    assert math.isnan(_within_share(f.drop(columns="est_weather_from_deg"), rows, 10.0))
    # the 60 s truth's own share, the reference for the estimate's
    f["true_weather_from_deg"] = [0.0, 8.0, 10.0, 30.0, 95.0]
    assert _within_share(f, rows, 10.0, "true_weather_from_deg") == 4 / 5


def test_the_payoff_has_rtk_modes_whose_ratios_are_to_the_fixed_heading_with_rtk(small_bench):
    """The `..., RTK` modes position the boat by RTK (2 cm) and are compared with the fixed
    heading under the same positioning: `fixed, RTK` is its own 1.0, and with RTK the fixed
    heading of the thesis boat holds tighter than with the default GNSS (whose own error's
    p95, 0.73 m, bounds a small boat's hold)."""
    import pandas as pd

    from windward.bench import PAYOFF_RTK_GNSS, RTK_MODES, payoff_scenario

    d = payoff_scenario("thesis-30ft", "aligned", "feed-forward, RTK", 0, 5)
    assert d["sensors"]["gnss_position"] == PAYOFF_RTK_GNSS
    assert d["controller"] == {"feed_forward": "kalman"}
    assert "sensors" not in payoff_scenario("thesis-30ft", "aligned", "feed-forward", 0, 5)
    out, _ = small_bench
    p = pd.read_csv(out / "payoff.csv").set_index(["vessel", "weather", "mode"])
    modes = set(p.index.get_level_values("mode"))
    assert {m for m in RTK_MODES if "calibrated" not in m} <= modes
    rtk = p.loc[("thesis-30ft", "aligned", "fixed, RTK")]
    gnss = p.loc[("thesis-30ft", "aligned", "fixed")]
    assert rtk["hold_p95_m / fixed"] == 1.0 and gnss["hold_p95_m / fixed"] == 1.0
    assert rtk["hold_p95_m"] < 0.5 * gnss["hold_p95_m"]
    ff = p.loc[("thesis-30ft", "aligned", "feed-forward, RTK")]
    assert ff["hold_p95_m / fixed"] == pytest.approx(ff["hold_p95_m"] / rtk["hold_p95_m"])

def test_turn_controls_count_only_the_misses_the_turn_causes():
    """A turn paired with the control at its final heading (relative - 90 deg): a miss whose
    control meets the target is the turn's; a miss that its control shares is not."""
    def row(rel, seed, turn, control, settle, p95):
        return {"model": "exact", "method": "kalman", "vessel": "supply", "weather": "crossed",
                "relative_deg": rel, "seed": seed, "turn_deg": turn, "control": control,
                "change": False, "turn_settle_10_s": settle, "turn_p95_error_deg": p95}
    table = pd.DataFrame([
        row(45.0, 0, 90.0, False, 50.0, 25.0),   # misses both; its control (315) meets both
        row(315.0, 0, 0.0, True, 0.0, 4.0),
        row(225.0, 0, 90.0, False, 90.0, 12.0),  # misses the settle, as its control (135) does
        row(135.0, 0, 0.0, True, 88.0, 11.0),
        row(135.0, 1, 90.0, False, 0.0, 3.0),    # meets both; control (45, seed 1) misses
        row(45.0, 1, 0.0, True, 60.0, 20.0),
        row(135.0, 0, 90.0, False, 10.0, 5.0),   # its control (45, seed 0) is absent: unpaired
    ])
    c = turn_controls(table).loc[("exact", "kalman", "supply", "crossed")]
    assert c["cells"] == 3
    assert c["settled ≤ 30 s, turns"] == pytest.approx(1 / 3)
    assert c["settled ≤ 30 s, controls"] == pytest.approx(1 / 3)
    assert c["settle misses the turn causes"] == 1
    assert c["p95 misses the turn causes"] == 1
    # the controls are no steady cells
    assert steady_cells(table).empty
