"""Fuzzing the readers and the configuration (bounded, derandomised, so CI stays quick and
repeatable; benchmarks/fuzz_long.py runs the same mutations for long and counts outcomes).

Readers: the shared real samples, mutated (byte flips, truncation, long lines, NULs, CR and
CRLF endings, a BOM, swapped and duplicated lines). Each reader must raise nothing but
windward's own error, stay within time and memory, and still use every line that was used
before and not mutated. Configuration: one field of a scenario set to a random value within
or outside its range; validation refuses it, or the run finishes with finite states.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzing import (
    FORMATS,
    NUMBER_FIELDS,
    SAMPLES,
    mutate,
    mutations,
    reader_outcome,
    scenario_outcome,
)

READER_SETTINGS = settings(max_examples=30, deadline=None, derandomize=True,
                           suppress_health_check=list(HealthCheck))


@pytest.mark.parametrize("kind", FORMATS)
@READER_SETTINGS
@given(data=st.data())
def test_reader_survives_mutations_and_keeps_every_untouched_line(tmp_path_factory, kind,
                                                                  data):
    lines = SAMPLES[kind]()
    muts = data.draw(mutations(len(lines)))
    text, where = mutate(lines, muts)
    path = tmp_path_factory.mktemp("fuzz") / f"x.{kind}"
    path.write_bytes(text)
    t0 = time.perf_counter()
    out = reader_outcome(kind, path, lines, where)
    assert out.crash is None, (muts, out.crash)
    assert time.perf_counter() - t0 < 20.0
    assert out.rows <= 2 * out.reference_rows + 1000, (muts, out.rows)
    lost = out.lost_lines(where)
    assert not lost, (muts, sorted(lost)[:10])



VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-1e3, max_value=1e3),
    st.sampled_from([0.0, -1.0, 1e-300, 1e-12, 1e12, 1e200, 1e308]),
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70),
    st.text(max_size=5), st.booleans(), st.lists(st.floats(), max_size=3),
)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
@given(field=st.sampled_from(NUMBER_FIELDS), value=VALUES)
def test_scenario_field_out_of_range_is_refused_or_runs_finite(tmp_path_factory, field,
                                                              value):
    path = tmp_path_factory.mktemp("cfg") / "s.toml"
    out = scenario_outcome(field, value, path)
    assert out.crash is None, (field, value, out.crash)
    if out.error is not None:
        assert "\n" not in out.error and len(out.error) < 400, out.error
    else:
        assert out.finite, (field, value)


def test_fuzz_helpers_run_the_base_scenario_and_find_a_planted_loss(tmp_path):
    """The fuzz tests' own checks: the unchanged scenario runs (so a refusal means the
    value), and a reader that lost a line would be caught."""
    ok = scenario_outcome(("wind", "speed_mps"), 3.0, tmp_path / "s.toml")
    assert ok.error is None and ok.crash is None and ok.finite, ok
    lines = SAMPLES["nmea2000"]()
    path = tmp_path / "x.nmea2000"
    path.write_bytes(("\n".join(lines) + "\n").encode())
    out = reader_outcome("nmea2000", path, lines)
    assert not out.lost_lines(set())
    some = sorted(out.reference_used)[5]
    out.used.discard(some)
    assert out.lost_lines(set()) == {some}
    assert math.isfinite(out.rows) and json.dumps(list(FORMATS))
    assert isinstance(Path(path), Path) and np.isfinite(out.reference_rows)


FOUND = [  # mutations the long fuzz run (benchmarks/fuzz_long.py) once crashed on
    ("nmea0183-timed", {"ending": "\r", "bom": False,
                        "ops": [("flip", 35, 392, 145), ("nul", 198, 392)]}),
    ("signalk-raw", {"ending": "\r", "bom": False,  # two chains of equal weight
                     "ops": [("swap", 183, 210), ("swap", 5, 259), ("long", 136, 32224),
                             ("swap", 204, 177)]}),
]


@pytest.mark.parametrize("kind,muts", FOUND)
def test_mutations_found_by_the_long_fuzz_run(tmp_path, kind, muts):
    lines = SAMPLES[kind]()
    text, where = mutate(lines, muts)
    (tmp_path / "files").mkdir()
    path = tmp_path / "files" / f"x.{kind}"
    path.write_bytes(text)
    out = reader_outcome(kind, path, lines, where)
    assert out.crash is None and not out.lost_lines(where), out.crash
