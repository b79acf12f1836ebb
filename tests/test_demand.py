"""The boat's own DP controller's demand beside the estimate (issue 13): read from a log when
present (``demand_x_n``, ``demand_y_n``), its 60 s mean direction reported and drawn."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.estimate import circular_error_deg, demand_from_deg


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_the_mean_demand_points_where_the_weather_comes_from(seed):
    """Holding station, the controller's mean demand resists the weather: its direction is
    the weather's (within 10 deg after two minutes, median over the rest of the run)."""
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(seed=seed))
    r = ww.estimate(log, "thesis-30ft", methods=["kalman"])["kalman"]
    d = r.extra["demand_from_deg"]
    late = r.time_s > 120.0
    err = np.abs(circular_error_deg(d[late], log["true_weather_from_deg"].to_numpy()[late]))
    assert np.nanmedian(err) < 10.0


def test_the_direction_is_the_demand_turned_to_ned():
    t = np.arange(0.0, 100.0, 0.1)
    heading = np.full(len(t), np.radians(90.0))  # facing east
    # pushing ahead (east) and a little to starboard (south)
    d = demand_from_deg(t, heading, np.full(len(t), 100.0), np.full(len(t), 10.0))
    assert d[-1] == pytest.approx((90.0 + np.degrees(np.arctan2(10.0, 100.0))) % 360.0)
    # no demand at all: no direction
    z = demand_from_deg(t, heading, np.zeros(len(t)), np.zeros(len(t)))
    assert np.isnan(z).all()


def test_a_log_without_demand_has_none_and_the_plot_draws_it_when_there(tmp_path):
    log = ww.simulate("thesis-facing")
    bare = ww.Log(log.frame.drop(columns=["demand_x_n", "demand_y_n", "demand_n_nm"]))
    r = ww.estimate(bare, "thesis-30ft", methods=["kalman"])["kalman"]
    assert "demand_from_deg" not in r.extra
    from windward.plot import plot_estimates

    res = ww.estimate(log, "thesis-30ft", methods=["kalman"])
    path = plot_estimates(res, tmp_path / "e.png")
    assert path.stat().st_size > 10_000
    ax = res["kalman"].plot()
    assert any("DP demand" in line.get_label() for line in ax.get_lines())
