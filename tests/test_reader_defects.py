"""Reader defects a real log exposed (issue 13's list), each as a regression test."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest

import windward as ww
from windward.errors import LogError, LogWarning
from windward.readers import import_log, load_mapping


def _mapping(tmp_path, signals: str, time_unit: str = "s"):
    p = tmp_path / "map.toml"
    p.write_text(f'[time]\ncolumn = "t"\nunit = "{time_unit}"\n' + signals)
    return p


def test_a_csv_that_is_not_a_log_is_refused_on_import_naming_what_a_log_needs(tmp_path):
    src = tmp_path / "topic.csv"
    pd.DataFrame({"stamp": [1.0, 2.0], "x": [0.1, 0.2]}).to_csv(src, index=False)
    with pytest.raises(LogError, match="missing time_s, north_m") as e:
        import_log(src)
    assert "--mapping" in str(e.value) and "\n" not in str(e.value)
    r = subprocess.run([sys.executable, "-m", "windward.cli", "import", str(src), "-o",
                        str(tmp_path / "out.parquet")], capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert not (tmp_path / "out.parquet").exists()


def test_a_mapping_naming_an_unknown_signal_is_refused_with_the_likely_one(tmp_path):
    p = _mapping(tmp_path, '[signals.heading_dge]\ncolumn = "h"\nunit = "deg"\n')
    with pytest.raises(LogError, match=r"heading_dge.*did you mean heading_deg") as e:
        load_mapping(p)
    assert "\n" not in str(e.value)
    # a thruster's helm signals and reference columns are fine
    ok = _mapping(tmp_path, '[signals.port_throttle_pct]\ncolumn = "p"\nunit = "pct"\n'
                            '[signals.ref_wind_speed_mps]\ncolumn = "w"\nunit = "mps"\n')
    assert set(load_mapping(ok).signals) == {"port_throttle_pct", "ref_wind_speed_mps"}
    # a mistyped key of the mapping's own schema gets the likely one too
    p = tmp_path / "typo.toml"
    p.write_text('[tmie]\ncolumn = "t"\nunit = "s"\n[signals.heading_deg]\ncolumn = "h"\n'
                 'unit = "deg"\n')
    with pytest.raises(LogError, match=r"tmie: unknown key.*did you mean time, which is miss"):
        load_mapping(p)


def _dp_csv(tmp_path, n: int = 4859) -> tuple:
    t = np.arange(n) * 0.1 + 1e-7 * np.sin(np.arange(n))  # a 10 Hz logger's float stamps
    src = tmp_path / "dp.csv"
    pd.DataFrame({"t": t, "h": np.full(n, 5.5), "sog": np.full(n, 0.03),
                  "cog": np.full(n, 5.5 + np.pi / 2)}).to_csv(src, index=False)
    m = _mapping(tmp_path, '[signals.heading_deg]\ncolumn = "h"\nunit = "rad"\n'
                           '[signals.sog_mps]\ncolumn = "sog"\nunit = "mps"\n'
                           '[signals.cog_deg]\ncolumn = "cog"\nunit = "rad"\n')
    return src, m


def test_align_keeps_the_last_row_and_a_heading_in_radians_is_wrapped(tmp_path):
    src, m = _dp_csv(tmp_path)
    log, _ = import_log(src, mapping=m)
    assert len(log) == 4859  # was 4 858: the last row lost to a floor of 4857.99999
    h = log["heading_deg"].to_numpy()
    assert np.all((h >= 0.0) & (h < 360.0))
    assert h[0] == pytest.approx(np.degrees(5.5) % 360.0)


def test_sog_and_cog_at_dp_speed_keep_the_sway(tmp_path):
    """0.03 m/s on a course 90 deg to starboard of the heading: pure sway. It used to be
    taken as straight ahead below 0.05 m/s."""
    src, m = _dp_csv(tmp_path, n=200)
    log, _ = import_log(src, mapping=m)
    assert np.nanmedian(log["v_mps"]) == pytest.approx(0.03, abs=1e-6)
    assert abs(np.nanmedian(log["u_mps"])) < 1e-6
    # the live path derives it the same way
    import json

    from windward.live import SignalState, sample_of

    st = SignalState()
    st.apply(json.dumps({"updates": [{"values": [
        {"path": "navigation.headingTrue", "value": 1.0},
        {"path": "navigation.speedOverGround", "value": 0.03},
        {"path": "navigation.courseOverGroundTrue", "value": 1.0 + np.pi / 2}]}]}), 0.0)
    s, _ = sample_of(st, ww.load_vessel("thesis-30ft"), 0.0, 0.0)
    assert s["v_mps"] == pytest.approx(0.03) and abs(s["u_mps"]) < 1e-12


def test_all_methods_says_when_arx_is_left_out():
    boat = ww.load_vessel(ww.load_vessel("cruiser-50ft").model_dump(mode="json")
                          | {"name": "my-boat"})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        from windward.estimate import resolve_methods

        names = resolve_methods("all", boat)
    assert "arx" not in names
    assert any(issubclass(x.category, LogWarning) and "arx left out" in str(x.message)
               for x in w)


def test_without_truth_estimates_near_north_stay_inside_the_plot():
    """Estimates between 350 and 10 deg: a non-circular median put the axes near 180 deg
    and left the panel empty."""
    import matplotlib

    matplotlib.use("Agg")
    from windward.estimate import EstimateResult
    from windward.plot import plot_estimate

    t = np.arange(200.0)
    est = (np.where(t % 2 == 0, 355.0, 5.0) + np.random.default_rng(0).normal(0, 2, 200)) % 360
    r = EstimateResult("kalman", t, est, est, np.full(200, 100.0), np.full(200, 3.0),
                       np.zeros(200, dtype=np.uint8), np.zeros(200, dtype=bool))
    ax = plot_estimate(r)
    lo, hi = ax.get_ylim()
    y = ax.lines[0].get_ydata()
    assert np.all((y > lo) & (y < hi)) and hi - lo < 200.0


def test_the_gain_free_variant_is_never_surer_than_the_model_based_baseline():
    """It has no force, so no force test could flag it: it said "ok" 70 deg off beside a
    baseline that said "unobservable". Now it takes the baseline's sigma as a floor and its
    status whenever that is not ok."""
    log = ww.simulate("thesis-quarter-turn")
    res = ww.estimate(log.without_truth(), "thesis-30ft",
                      methods=["baseline", "baseline-gain-free"])
    b, g = res["baseline"], res["baseline-gain-free"]
    not_ok = np.asarray(b.status != "ok")
    assert not_ok.any()
    assert not np.any(np.asarray(g.status == "ok") & not_ok)
    both = np.isfinite(g.sigma_deg) & np.isfinite(b.sigma_deg)
    assert np.all(g.sigma_deg[both] >= b.sigma_deg[both] - 1e-9)
    assert np.isnan(g.force_n).all()  # still a direction only
