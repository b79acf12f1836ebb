"""Segments for identification cut from a mode or joystick signal (issue 13:
``windward identify --segment-from COLUMN``)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import windward as ww
from windward import identify as idn
from windward.cli import app
from windward.identify import IdentificationError, segments_from
from windward.perturb import IDENTIFIABLE, perturbed_vessel


def _log(values: list[float], dt: float = 1.0) -> ww.Log:
    t = np.arange(len(values)) * dt
    return ww.Log(pd.DataFrame({"time_s": t, "aux_mode": values}))


def test_each_long_run_of_one_value_is_a_segment_in_order():
    vals = [1.0] * 10 + [2.0] * 3 + [np.nan] * 8 + [2.0] * 12 + [1.0] * 7
    out = segments_from(_log(vals), "aux_mode", min_duration_s=5.0)
    seg = out.frame["segment"].to_numpy()
    # the 3 s run is too short, NaN is no segment
    np.testing.assert_array_equal(seg, [0] * 10 + [-1] * 3 + [-1] * 8 + [1] * 12 + [2] * 7)
    assert out.metadata["segments"] == ["aux_mode=1#1", "aux_mode=2#2", "aux_mode=1#3"]
    only = segments_from(_log(vals), "aux_mode", values=[2.0])
    assert only.metadata["segments"] == ["aux_mode=2#1"]


def test_a_missing_column_or_no_long_run_is_refused_in_one_line():
    with pytest.raises(IdentificationError, match="'aux_joy': not a column"):
        segments_from(_log([1.0] * 10), "aux_joy")
    with pytest.raises(IdentificationError, match="no run of one value lasts 5 s"):
        segments_from(_log([1.0, 2.0] * 10), "aux_mode")


def test_identification_from_a_step_signal_equals_identification_from_the_segments(tmp_path):
    """The trial programme's own step numbers, logged as a signal: identify with
    --segment-from finds the same boat as from the segment column."""
    truth = ww.load_vessel("thesis-30ft")
    prog = idn.trials_program(truth)
    log = idn.simulate_trials(prog, seed=4)
    base = perturbed_vessel(truth, np.random.default_rng(3), IDENTIFIABLE)
    ref = idn.identify(log, base)
    f = log.frame.copy()
    f["aux_step"] = f.pop("segment")
    stepped = ww.Log(f, {k: v for k, v in log.metadata.items() if k != "segments"})
    got = idn.identify(segments_from(stepped, "aux_step", min_duration_s=0.0), base)
    a, b = ref.vessel.model_dump(), got.vessel.model_dump()
    a.pop("name"), b.pop("name")
    assert a == b
    # and through the command line
    p = tmp_path / "trials.parquet"
    stepped.write(p)
    r = CliRunner().invoke(app, ["identify", str(p), "--base", "thesis-30ft",
                                 "--segment-from", "aux_step", "--segment-min-s", "0",
                                 "-o", str(tmp_path / "boat.toml")])
    assert r.exit_code == 0, r.output


def test_a_mode_published_on_change_holds_until_it_changes(tmp_path):
    from windward.readers import import_log

    rows = ["t,hdg,mode"] + [f"{0.1 * k:.1f},{10.0},{'' if k not in (0, 300) else (3 if k else 1)}"
                             for k in range(600)]
    p = tmp_path / "log.csv"
    p.write_text("\n".join(rows) + "\n")
    m = tmp_path / "m.toml"
    m.write_text('time = { column = "t", unit = "s" }\n[signals]\n'
                 'heading_deg = { column = "hdg", unit = "deg" }\n'
                 'aux_mode = { column = "mode" }\n')
    log, _ = import_log(p, mapping=m)
    mode = log.frame["aux_mode"].to_numpy()
    assert (mode[:300] == 1.0).all() and (mode[300:] == 3.0).all()
    segs = segments_from(log, "aux_mode")
    assert segs.metadata["segments"] == ["aux_mode=1#1", "aux_mode=3#2"]
