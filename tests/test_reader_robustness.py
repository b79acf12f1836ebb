"""Readers on broken input: one bad line costs that line, never the log, the memory or a
traceback (issue 14's reader classes, each as a regression test)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from windward.errors import ConfigError, LogError
from windward.readers import (
    detect,
    import_log,
    read_nmea0183,
    read_nmea2000,
    read_signalk,
    time_outliers,
)

from fuzzing import hms, nmea

DATA = Path(__file__).parent / "data"
N2K = DATA / "susteranna-actisense-serial-head.raw"


def rmc(hhmmss: str, ddmmyy: str = "130626") -> str:
    return nmea("RMC", [f"{hhmmss}.00", "A", "5733.000", "N", "01150.000", "E", "0.5", "90.0",
                        ddmmyy, "2.0", "E"])


def gga(hhmmss: str, lat: str = "5733.000") -> str:
    return nmea("GGA", [f"{hhmmss}.00", lat, "N", "01150.000", "E", "1", "08", "0.9", "1.0",
                        "M", "40.0", "M", "", ""])


def hdt(deg: float) -> str:
    return nmea("HDT", [f"{deg:.1f}", "T"], talker="HE")


def accounted(rep) -> bool:
    return rep.used + sum(rep.skipped.values()) == rep.lines


def test_signalk_raw_log_with_nmea2000_lines_counts_them_by_reason(tmp_path):
    p = tmp_path / "a.log"
    p.write_text("1;A;x\n")
    ev, rep = read_signalk(p)
    assert rep.skipped["truncated or malformed frame"] == 1 and rep.examples[
        "truncated or malformed frame"] == 1
    with pytest.raises(LogError, match="no usable data"):
        import_log(p)


def test_raw_log_lines_keep_their_numbers_in_the_file(tmp_path):
    lines = [f"{1000 + 100 * k};N;{hdt(10.0 + k)}" for k in range(6)]
    lines.insert(4, "1350;N;$HEHDT,13.5,T*00")  # bad checksum on line 5
    frames = N2K.read_text().splitlines()[:3]
    lines += [f"2000;A;{f}" for f in frames] + ["2100;A;garbage"]  # line 11
    p = tmp_path / "raw.log"
    p.write_text("\n".join(lines) + "\n")
    _, rep = read_signalk(p)
    assert rep.examples["bad checksum"] == 5
    assert rep.examples["truncated or malformed frame"] == 11
    assert accounted(rep)


def test_gga_before_the_first_rmc_takes_the_rmc_date():
    lines = []
    for k in range(60):
        lines.append(gga(hms(43200 + k)))
        if k >= 5:  # the receiver starts giving RMC only after 5 s
            lines.append(rmc(hms(43200 + k)))
        lines.append(hdt(45.0))
    ev, rep = read_nmea0183("x", lines=list(enumerate(lines, start=1)))
    t = np.array([r[0] for r in ev.rows])
    assert t.max() - t.min() == pytest.approx(59.0, abs=1.0)
    log, _ = import_log_lines(lines)
    assert len(log) < 700 and log.frame["time_s"].iloc[-1] == pytest.approx(59.0, abs=1.0)


def import_log_lines(lines, suffix=".nmea"):
    import tempfile

    d = Path(tempfile.mkdtemp())
    p = d / f"x{suffix}"
    p.write_text("\n".join(lines) + "\n")
    return import_log(p)


def test_gga_only_log_across_utc_midnight_keeps_every_fix():
    lines = [gga(hms(86400 - 30 + k)) for k in range(60)]  # 23:59:30 .. 00:00:29
    ev, rep = read_nmea0183("x", lines=list(enumerate(lines, start=1)))
    assert rep.used == 60 and accounted(rep)
    t = np.sort([r[0] for r in ev.rows if r[1] == "lat_deg"])
    assert len(t) == 60 and np.allclose(np.diff(t), 1.0)


def test_one_nmea2000_stamp_ahead_costs_one_line(tmp_path):
    lines = N2K.read_text().splitlines()
    _, ref = read_nmea2000("ref", lines=list(enumerate(lines, start=1)))
    for wrong in ("2016-04-09T16:49:", "2019-04-09T16:41:"):  # 8 min ahead; a year typo
        bad = list(lines)
        bad[99] = wrong + bad[99].split(":", 2)[2]
        ev, rep = read_nmea2000("bad", lines=list(enumerate(bad, start=1)))
        assert rep.skipped["time out of line with its neighbours"] == 1
        assert rep.used >= ref.used - 1 and accounted(rep)
    p = tmp_path / "typo.raw"
    p.write_text("\n".join(bad) + "\n")
    log, rep = import_log(p)
    assert log.frame["time_s"].iloc[-1] < 60.0  # no grid across three years


def test_time_outliers_keeps_gaps_and_rejects_isolated_stamps():
    t = np.r_[np.arange(50.0), 50.0 + 480.0, np.arange(51.0, 100.0)]
    r = time_outliers(t)
    assert list(np.flatnonzero(r != "")) == [50]
    gap = np.r_[np.arange(20.0), 3600.0 + np.arange(3.0)]  # a gap, then a short run: kept
    assert (time_outliers(gap) == "").all()
    back = np.r_[np.arange(20.0), 5.0, np.arange(20.0, 40.0)]
    assert list(np.flatnonzero(time_outliers(back) == "time going backwards")) == [20]
    first = np.r_[1e9, np.arange(30.0)]  # the very first stamp is corrupt
    assert list(np.flatnonzero(time_outliers(first) != "")) == [0]


def test_a_lost_stretch_of_time_is_left_out_of_the_grid(tmp_path):
    lines = [rmc(hms(43200 + k)) for k in range(20)]
    lines += [rmc(hms(43200 + 7200 + k)) for k in range(20)]  # two hours later
    log, rep = import_log_lines(lines)
    assert len(log) < 400 and any("left out" in n for n in rep.notes)
    assert log.frame["time_s"].iloc[-1] == pytest.approx(7219.0, abs=0.2)


def test_unused_nmea2000_pgns_are_counted():
    _, rep = read_nmea2000(N2K)
    assert accounted(rep) and rep.skipped["PGN not used"] > 800


@pytest.mark.parametrize("prefix", ["E,A*3F\n", "# a comment\n", "\ufeff", "time,data\n"])
def test_format_is_found_past_a_partial_line_a_comment_a_header_or_a_bom(tmp_path, prefix):
    body = "\n".join(rmc(hms(43200 + k)) for k in range(5))
    p = tmp_path / "x.log"
    p.write_text(prefix + body + "\n", encoding="utf-8")
    assert detect(p) == "nmea0183"
    log, rep = import_log(p)
    assert rep.used == 5 and accounted(rep)
    raw = tmp_path / "n2k.raw"
    raw.write_text(prefix + "\n".join(N2K.read_text().splitlines()[:50]) + "\n")
    assert detect(raw) == "nmea2000"


def test_utf16_log_is_read(tmp_path):
    p = tmp_path / "u16.log"
    p.write_text("\n".join(rmc(hms(43200 + k)) for k in range(5)), encoding="utf-16")
    _, rep = import_log(p)
    assert rep.used == 5


@pytest.mark.parametrize("line", [
    gga("120001", lat="57A2.0001"),
    '{"updates":5}', '{"updates":[5]}', '{"updates":[{"values":"x"}]}', "[1]", "5",
    '{"updates":[{"timestamp":"not a time","values":[{"path":"navigation.headingTrue",'
    '"value":1.0}]}]}',
    '{"updates":[{"timestamp":"2026-06-13T12:00:00Z","values":[{"path":"navigation.position",'
    '"value":{"latitude":"57.5","longitude":11.8}}]}]}',
    '{"timestamp":"2026-06-13T12:00:01Z","pgn":127250,"fields":[1]}',
    '{"timestamp":"2026-06-13T12:00:01Z","pgn":127250,"fields":{"Heading":"abc"}}',
    '{"timestamp":"2026-06-13T12:00:01Z","pgn":"x","fields":{}}',
])
def test_wrongly_typed_fields_skip_their_line_only(tmp_path, line):
    if line.startswith("$"):
        good = [gga(hms(43200 + k)) for k in range(10)]
        reader, n_good = read_nmea0183, 10
    elif '"pgn"' in line:
        good = [json.dumps({"timestamp": f"2026-06-13T12:00:0{k}Z", "pgn": 127250,
                            "fields": {"Heading": 10.0, "Reference": "True"}})
                for k in range(10)]
        reader, n_good = read_nmea2000, 10
    else:
        good = [json.dumps({"updates": [{"timestamp": f"2026-06-13T12:00:0{k}Z", "values": [
            {"path": "navigation.headingTrue", "value": 0.5}]}]}) for k in range(10)]
        reader, n_good = read_signalk, 10
    lines = good[:5] + [line] + good[5:]
    p = tmp_path / "x.log"
    p.write_text("\n".join(lines) + "\n")
    ev, rep = reader(p)
    assert rep.used == n_good and sum(rep.skipped.values()) == 1 and accounted(rep)
    assert next(iter(rep.examples.values())) == 6


def test_line_numbers_count_only_newlines(tmp_path):
    lines = [hdt(1.0), "junk\fmore", hdt(2.0), "x\r\r", hdt(3.0), "bad"]
    p = tmp_path / "x.log"
    p.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    _, rep = read_nmea0183(p)
    assert rep.lines == 6 and rep.used == 3
    assert rep.examples["not an NMEA sentence"] == 2


@pytest.mark.parametrize("kind", ["binary", "utf16", "directory"])
def test_unreadable_config_files_are_one_line(tmp_path, kind):
    import windward as ww
    from windward.estimate import load_arx
    from windward.readers import load_mapping

    p = tmp_path / "x.toml"
    if kind == "binary":
        p.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    elif kind == "utf16":
        p.write_text('name = "x"\n', encoding="utf-16")
    else:
        p.mkdir()
    for load, err in ((ww.load_scenario, ConfigError), (ww.load_vessel, ConfigError),
                      (load_arx, ConfigError), (load_mapping, LogError)):
        with pytest.raises(err) as e:
            load(p)
        msg = str(e.value)
        assert "\n" not in msg and str(p) in msg, msg


def test_no_time_in_a_log_is_not_a_grid_of_years(tmp_path):
    # a GGA whose time reads as 1970 beside RMC in 2026 would once ask for a 56-year grid
    lines = [gga("120000"), rmc("120001"), hdt(5.0)]
    log, rep = import_log_lines(lines)
    assert len(log) < 100 and math.isfinite(log.frame["time_s"].iloc[-1])


@pytest.mark.parametrize("line", [
    "1" * 400 + ";N;" + hdt(45.0),  # milliseconds beyond any float
    '{"updates":' + "[" * 50000,  # nesting deeper than the JSON parser recurses
    "[" * 100000,
])
def test_pathological_lines_skip_their_line_only(tmp_path, line):
    good = json.dumps({"updates": [{"timestamp": "2026-06-13T12:00:00Z", "values": [
        {"path": "navigation.headingTrue", "value": 0.5}]}]})
    p = tmp_path / "x.log"
    p.write_text(good + "\n" + line + "\n" + good.replace(":00Z", ":01Z") + "\n")
    _, rep = read_signalk(p)
    assert rep.used == 2 and sum(rep.skipped.values()) == 1 and rep.examples and accounted(rep)


def test_both_chain_searches_keep_equally_many_lines():
    """The exact search (ties broken by least overlap) and the fast one for many runs
    (Fenwick tree) find chains of the same weight, and each is a valid chain."""
    from windward.readers import _heaviest_chain, _heaviest_chain_fast

    rng = np.random.default_rng(5)
    for _ in range(200):
        m = int(rng.integers(1, 60))
        lo = np.cumsum(rng.normal(0.5, 2.0, m))
        hi = lo + rng.uniform(0, 1.5, m)
        w = rng.integers(1, 20, m).astype(float)
        a, b = _heaviest_chain(lo, hi, w, 1.0), _heaviest_chain_fast(lo, hi, w, 1.0)
        assert w[a].sum() == w[b].sum()
        for on in (a, b):
            k = np.flatnonzero(on)
            assert (lo[k[1:]] >= hi[k[:-1]] - 1.0).all()
