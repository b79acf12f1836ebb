"""Logs: round trips, metadata and truth-free views."""

from __future__ import annotations

import numpy as np
import pytest

import windward as ww
from windward.errors import LogError


def test_parquet_round_trip_keeps_data_types_and_metadata(tmp_path, facing_log):
    p = facing_log.write(tmp_path / "a.parquet")
    back = ww.Log.read(p)
    assert back.frame.equals(facing_log.frame)
    assert back.metadata["scenario"]["name"] == "thesis-facing"
    assert back.frame["port_gear"].dtype == np.int8


def test_without_truth_drops_every_true_column(facing_log):
    plain = facing_log.without_truth()
    assert not [c for c in plain.columns if c.startswith("true_")]
    assert "port_throttle_pct" in plain.columns and "heading_deg" in plain.columns


def test_reading_a_missing_or_broken_file_is_a_log_error(tmp_path):
    with pytest.raises(LogError, match="no such file"):
        ww.Log.read(tmp_path / "none.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet at all")
    with pytest.raises(LogError, match="cannot be read"):
        ww.Log.read(bad)
