"""Readers of real logs: normal lines, broken lines counted and skipped, nothing valid lost."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import windward as ww
from windward.errors import LogError
from windward.readers import import_log, read_nmea0183, read_nmea2000, read_signalk

DATA = Path(__file__).parent / "data"


def _render(talker: str, kind: str, fields: list[str]) -> str:
    body = f"{talker}{kind}," + ",".join(fields)
    cs = 0
    for ch in body:
        cs ^= ord(ch)
    return f"${body}*{cs:02X}"


def nmea_file(tmp_path: Path) -> tuple[Path, dict]:
    lines = []
    for k in range(20):
        hh, mm, ss = 12, 0, k
        lines.append(_render("GP", "RMC", [f"{hh:02d}{mm:02d}{ss:02d}.00", "A", "5733.000", "N",
                                           "01150.000", "E", "1.0", "90.0", "130626", "2.0",
                                           "E"]))
        lines.append(_render("HE", "HDT", [f"{80.0 + 0.1 * k:.1f}", "T"]))
        lines.append(_render("II", "RSA", [f"{5.0:.1f}", "A", "", ""]))
        lines.append(_render("II", "RPM", ["E", "1", "800", "", "A"]))
        lines.append(_render("II", "ROT", ["6.0", "A"]))
        lines.append(_render("WI", "MWV", ["45.0", "R", "10.0", "N", "A"]))
    broken = {
        "bad checksum": _render("HE", "HDT", ["81.0", "T"])[:-2] + "00",
        "truncated (no checksum)": "$HEHDT,81.0,",
        "unknown sentence": _render("GP", "XYZ", ["1", "2"]),
        "unit mismatch (MWV speed unit)": _render("WI", "MWV", ["45.0", "R", "10.0", "X", "A"]),
        "time going backwards": _render("GP", "RMC", ["115959.00", "A", "5733.000", "N",
                                                      "01150.000", "E", "1.0", "90.0",
                                                      "130626", "2.0", "E"]),
    }
    for i, b in enumerate(broken.values()):
        lines.insert(12 + 7 * i, b)
    p = tmp_path / "nmea.log"
    p.write_text("\n".join(lines) + "\n")
    return p, broken


def test_nmea0183_reads_normal_lines_and_counts_every_broken_one(tmp_path):
    p, broken = nmea_file(tmp_path)
    ev, rep = read_nmea0183(p)
    for reason in broken:
        assert rep.skipped[reason] == 1, (reason, rep.skipped)
    assert rep.used == 20 * 6
    log, _ = import_log(p)
    f = log.frame
    # one second between RMC fixes; the sentences between take their time from them, the five
    # after the last fix continue at the same pace (1/6 s each)
    assert f["time_s"].iloc[-1] == pytest.approx(19.0 + 5 / 6, abs=0.11)
    hdt = [v for (_, sig, v, _) in ev.rows if sig == "heading_true_deg"]
    assert len(hdt) == 20  # the bad-checksum HDT is not among them, every good one is
    assert f["heading_deg"].dropna().between(80.0, 82.0).all()
    assert f["port_steering_deg"].dropna().eq(5.0).all()
    assert f["port_shaft_rpm"].dropna().eq(800.0).all()
    assert f["r_dps"].dropna().iloc[0] == pytest.approx(0.1)
    assert f["ref_wind_apparent_speed_mps"].dropna().iloc[0] == pytest.approx(10 * 1852 / 3600)
    # SOG 1 kn on COG 90 with heading ~80-82: mostly surge, a little to starboard
    u, v = f["u_mps"].dropna(), f["v_mps"].dropna()
    assert (u > 0.5).all() and (v > 0).all()


def test_nmea0183_without_time_sentences_is_timed_by_line_order():
    log, rep = import_log(DATA / "n2kd-183-merrimac.log")
    assert any("no time sentences" in n for n in rep.notes)
    assert log.frame["heading_deg"].notna().mean() > 0.9
    assert rep.used > 500


def test_nmea2000_plain_frames_from_a_real_yacht():
    log, rep = import_log(DATA / "susteranna-actisense-serial-head.raw")
    f = log.frame
    assert rep.used > 1000 and rep.used + sum(rep.skipped.values()) == rep.lines
    assert sum(n for r, n in rep.skipped.items() if r != "PGN not used") < 0.05 * rep.lines
    assert rep.skipped["PGN not used"] > 0 and any("127257" in n for n in rep.notes)
    for c in ("heading_deg", "north_m", "east_m", "u_mps", "port_steering_deg",
              "port_shaft_rpm", "r_dps", "ref_wind_apparent_angle_deg"):
        assert f[c].notna().any(), c
    assert f["heading_deg"].dropna().between(0, 360).all()
    assert f["port_shaft_rpm"].dropna().between(500, 1500).all()


def test_nmea2000_analyzer_json_with_broken_and_backward_lines(tmp_path):
    rows = []
    for k in range(10):
        t = f"2026-06-13T12:00:{k:02d}.000Z"
        rows.append(json.dumps({"timestamp": t, "pgn": 127250, "src": 1, "dst": 255,
                                "fields": {"Heading": 100.0 + k, "Reference": "True"}}))
        rows.append(json.dumps({"timestamp": t, "pgn": 127245, "src": 1, "dst": 255,
                                "fields": {"Instance": 0, "Position": -3.0}}))
    rows.insert(5, '{"timestamp": "2026-06-13T12:00:02.000Z", "pgn": 127250, "fields": ')
    rows.insert(9, json.dumps({"timestamp": "2026-06-13T11:59:00.000Z", "pgn": 127250,
                               "fields": {"Heading": 5.0, "Reference": "True"}}))
    p = tmp_path / "n2k.json"
    p.write_text("\n".join(rows))
    ev, rep = read_nmea2000(p)
    assert rep.skipped["broken JSON line"] == 1 and rep.skipped["time going backwards"] == 1
    heads = sorted(v for (_, sig, v, _) in ev.rows if sig == "heading_true_deg")
    assert heads == pytest.approx([100.0 + k for k in range(10)])
    steer = [v for (_, sig, v, _) in ev.rows if sig == "port_steering_deg"]
    assert steer == pytest.approx([-3.0] * 10)


def _delta(t: str, values: list[tuple[str, object]]) -> str:
    return json.dumps({"context": "vessels.self", "updates": [
        {"$source": "test", "timestamp": t, "values": [{"path": p, "value": v}
                                                        for p, v in values]}]})


def test_signalk_deltas_and_raw_log(tmp_path):
    lines = []
    for k in range(30):
        t = f"2026-06-13T12:00:{k // 10:02d}.{k % 10}00Z"
        lines.append(_delta(t, [("navigation.headingTrue", math.radians(10.0)),
                                ("navigation.position", {"latitude": 57.5 + 1e-6 * k,
                                                         "longitude": 11.8}),
                                ("navigation.speedOverGround", 0.5),
                                ("navigation.courseOverGroundTrue", math.radians(10.0)),
                                ("propulsion.port.revolutions", 13.0),
                                ("environment.current", {"drift": 0.2,
                                                         "setTrue": math.radians(90.0)})]))
    lines.insert(7, "{not json")
    p = tmp_path / "deltas.jsonl"
    p.write_text("\n".join(lines))
    log, rep = import_log(p)
    assert rep.skipped["broken JSON line"] == 1 and rep.used == 30
    f = log.frame
    assert f["heading_deg"].dropna().eq(10.0).all()
    assert f["u_mps"].dropna().iloc[-1] == pytest.approx(0.5)
    assert f["port_shaft_rpm"].dropna().iloc[0] == pytest.approx(780.0)
    assert f["ref_current_set_deg"].dropna().iloc[0] == pytest.approx(90.0)
    assert f["north_m"].dropna().iloc[-1] > 0
    # the server's raw format: N (NMEA 0183), I (delta), and a broken discriminator
    raw = [f"1000;N;{_render('HE', 'HDT', ['45.0', 'T'])}",
           f"1100;I;{_delta('2026-06-13T12:00:01.100Z', [('navigation.speedOverGround', 1.0)])}",
           "1200;Q;whatever",
           f"1300;N;{_render('HE', 'HDT', ['46.0', 'T'])}"]
    p2 = tmp_path / "server.log"
    p2.write_text("\n".join(raw))
    ev, rep2 = read_signalk(p2)
    assert rep2.skipped["unknown discriminator 'Q'"] == 1
    assert sorted(v for (_, sig, v, _) in ev.rows if sig == "heading_true_deg") == [45.0, 46.0]


def test_csv_mapping_converts_units_and_names_bad_columns(tmp_path):
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=60.0))
    f = log.without_truth().frame
    other = pd.DataFrame({
        "t": f["time_s"], "hdg_rad": np.radians(f["heading_deg"]), "n": f["north_m"],
        "e": f["east_m"], "surge_kn": f["u_mps"] / (1852 / 3600), "sway": f["v_mps"],
        "thr_p": f["port_throttle_pct"] / 100, "thr_s": f["stbd_throttle_pct"] / 100,
        "g_p": f["port_gear"], "g_s": f["stbd_gear"], "st_p": f["port_steering_deg"],
        "st_s": f["stbd_steering_deg"], "yaw": f["r_dps"]})
    csv = tmp_path / "helm.csv"
    other.to_csv(csv, index=False)
    mapping = tmp_path / "map.toml"
    mapping.write_text("""
time = { column = "t", unit = "s" }
[signals]
heading_deg = { column = "hdg_rad", unit = "rad" }
north_m = { column = "n", unit = "m" }
east_m = { column = "e", unit = "m" }
u_mps = { column = "surge_kn", unit = "kn" }
v_mps = { column = "sway", unit = "mps" }
port_throttle_pct = { column = "thr_p", unit = "ratio" }
stbd_throttle_pct = { column = "thr_s", unit = "ratio" }
port_gear = { column = "g_p" }
stbd_gear = { column = "g_s" }
port_steering_deg = { column = "st_p", unit = "deg" }
stbd_steering_deg = { column = "st_s", unit = "deg" }
r_dps = { column = "yaw", unit = "dps" }
""")
    imported, rep = import_log(csv, mapping=mapping)
    g = imported.frame
    np.testing.assert_allclose(g["u_mps"], f["u_mps"], atol=1e-9)
    np.testing.assert_allclose(g["port_throttle_pct"], f["port_throttle_pct"], atol=1e-9)
    np.testing.assert_allclose(g["heading_deg"] % 360, f["heading_deg"] % 360, atol=1e-9)
    # the imported log estimates like the original
    a = ww.estimate(f, "thesis-30ft", methods=["kalman"])["kalman"].weather_from_deg
    b = ww.estimate(g, "thesis-30ft", methods=["kalman"])["kalman"].weather_from_deg
    np.testing.assert_allclose(a[-100:], b[-100:], atol=1e-6)
    bad = tmp_path / "bad.toml"
    bad.write_text(mapping.read_text().replace('"surge_kn"', '"speed"'))
    with pytest.raises(LogError, match="speed"):
        import_log(csv, mapping=bad)
    unit = tmp_path / "unit.toml"
    unit.write_text(mapping.read_text().replace('unit = "kn"', 'unit = "rad"'))
    with pytest.raises(LogError, match="u_mps"):
        import_log(csv, mapping=unit)


def test_unrecognised_and_empty_files_are_named(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("hello world\n")
    with pytest.raises(LogError, match="not recognised"):
        import_log(p)
    e = tmp_path / "e.log"
    e.write_text("")
    with pytest.raises(LogError, match="empty"):
        import_log(e)


def test_nmea0183_vbw_gives_the_body_velocity_over_ground_before_sog_and_cog(tmp_path):
    """VBW's ground-referenced components are surge and sway (knots; transverse positive
    to starboard); an invalid one is counted, and SOG/COG are not needed beside it."""
    lines = []
    for k in range(10):
        lines.append(_render("GP", "RMC", [f"1200{k:02d}.00", "A", "5733.000", "N",
                                           "01150.000", "E", "", "", "130626", "", ""]))
        lines.append(_render("HE", "HDT", ["80.0", "T"]))
        lines.append(_render("VD", "VBW", ["", "", "V", "0.10", "-0.04", "A" if k else "V",
                                           "", "V", "", "V"]))
    p = tmp_path / "vbw.nmea"
    p.write_text("\n".join(lines) + "\n")
    log, rep = import_log(p)
    f = log.frame
    assert rep.skipped["VBW ground speed not valid (status V)"] == 1
    assert f["u_mps"].dropna().to_numpy() == pytest.approx(0.10 * 1852 / 3600)
    assert f["v_mps"].dropna().to_numpy() == pytest.approx(-0.04 * 1852 / 3600)


def test_nmea2000_speed_components_give_surge_and_sway(tmp_path):
    """PGN 130578's ground-referenced components (int16, 1 mm/s) are surge and sway."""
    import struct

    lines = []
    for k in range(20):
        t = f"2023-11-14T22:13:{20 + k // 10:02d}.{(k % 10) * 100:03d}Z"
        payload = struct.pack("<hhhhhh", 500, -100, 510, -120, 0, 0)
        lines.append(f"{t},2,130578,1,255,{len(payload)},"
                     + ",".join(f"{b:02x}" for b in payload))
        hdg = struct.pack("<BHhhB", 0, round(1.0 / 1e-4), 0x7FFF, 0x7FFF, 0xFC)
        lines.append(f"{t},2,127250,1,255,{len(hdg)}," + ",".join(f"{b:02x}" for b in hdg))
    p = tmp_path / "n2k.log"
    p.write_text("\n".join(lines) + "\n")
    log, rep = import_log(p)
    f = log.frame
    assert rep.used == 40, rep.summary()
    assert f["u_mps"].dropna().to_numpy() == pytest.approx(0.51)
    assert f["v_mps"].dropna().to_numpy() == pytest.approx(-0.12)
