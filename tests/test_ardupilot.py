"""ArduPilot Rover boats' logs (issue 13): a simulated log written as a dataflash log (by a
small writer of the format here, the messages as ArduPilot 4 writes them) and as a
telemetry log (MAVLink packed by pymavlink), read back through the servo-channel mapping
and estimated, equal to the estimate from the log to within PWM resolution (a drive in
gear at idle is at trim, and reads as neutral)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from test_topic_folder import LAT0, LON0, R_EARTH, START_UNIX_S

import windward as ww
from windward.errors import LogError
from windward.readers import import_log
from windward.readers.ardupilot import ArduPilotMapping

pytest.importorskip("pymavlink")

MAPPING = """
[ardupilot]
pwm_min = 1100
pwm_trim = 1500
pwm_max = 1900
drives.port = { throttle_channel = 1, steering_channel = 2, max_steering_deg = 30 }
drives.stbd = { throttle_channel = 3, steering_channel = 4, max_steering_deg = 30 }
"""
GPS_EPOCH_UNIX_S, LEAP_S = 315_964_800, 18

# name, type id, format, columns (ArduPilot 4's layouts of the fields read)
FORMATS = [
    ("GPS", 130, "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,"
                                    "VZ,Yaw,U"),
    ("ATT", 131, "QccccCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"),
    ("XKF1", 132, "QBccCffffffffff", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ"),
    ("IMU", 133, "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
    ("RCOU", 134, "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15))),
    ("MODE", 135, "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
]
_STRUCT = {"Q": "Q", "B": "B", "M": "B", "I": "I", "H": "H", "c": "h", "C": "H", "L": "i", "e": "i",
           "n": "4s", "N": "16s", "Z": "64s",
           "f": "f"}
_SCALE = {"c": 100.0, "C": 100.0, "L": 1e7, "e": 100.0}


def _pack(type_id: int, fmt: str, values: list[float]) -> bytes:
    vals = [int(round(v * _SCALE[f])) if f in _SCALE else (int(v) if f in "QBIHM" else v)
            for f, v in zip(fmt, values, strict=True)]
    return bytes([0xA3, 0x95, type_id]) + struct.pack("<" + "".join(_STRUCT[f] for f in fmt),
                                                      *vals)


def _fmt_message(name: str, type_id: int, fmt: str, cols: str) -> bytes:
    length = 3 + struct.calcsize("<" + "".join(_STRUCT[f] for f in fmt))
    return bytes([0xA3, 0x95, 0x80]) + struct.pack("<BB4s16s64s", type_id, length,
                                                    name.encode(), fmt.encode(), cols.encode())


def _pwm(x: float) -> float:
    """A share of full deflection as the PWM output (1 us resolution)."""
    return round(1500.0 + 400.0 * max(-1.0, min(1.0, x)))


def _helm_pwm(f, k: int) -> list[float]:
    out = [0.0] * 14
    for d, (ct, cs) in (("port", (1, 2)), ("stbd", (3, 4))):
        gear = f[f"{d}_gear"].iat[k]
        out[ct - 1] = _pwm(gear * f[f"{d}_throttle_pct"].iat[k] / 100.0)
        out[cs - 1] = _pwm(f[f"{d}_steering_deg"].iat[k] / 30.0)
    return out


def _nav(f, k: int) -> tuple[float, float, float, float, float]:
    psi = math.radians(f["heading_deg"].iat[k])
    u, v = f["u_mps"].iat[k], f["v_mps"].iat[k]
    vn, ve = u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi)
    lat = LAT0 + math.degrees(f["north_m"].iat[k] / R_EARTH)
    lon = LON0 + math.degrees(f["east_m"].iat[k] / (R_EARTH * math.cos(math.radians(LAT0))))
    return lat, lon, vn, ve, psi


def write_dataflash(log: ww.Log, path: Path) -> None:
    f = log.frame
    out = bytearray()
    out += _fmt_message("FMT", 0x80, "BBnNZ", "Type,Length,Name,Format,Columns")
    for spec in FORMATS:
        out += _fmt_message(*spec)
    for k in range(len(f)):
        t = float(f["time_s"].iat[k])
        us = int(round(1e6 * (10.0 + t)))  # since boot
        lat, lon, vn, ve, psi = _nav(f, k)
        if k in (0, len(f) // 2):  # manual, then loiter half way
            out += _pack(135, "QMBB", [us, 0 if k == 0 else 5, 0 if k == 0 else 5, 1])
        if k % 2 == 0:  # 5 Hz GPS
            gps_s = START_UNIX_S + t - GPS_EPOCH_UNIX_S + LEAP_S
            week = int(gps_s // 604800)
            gms = int(round((gps_s - 604800 * week) * 1000.0))
            out += _pack(130, FORMATS[0][2], [us, 0, 3, gms, week, 12, 0.8, lat, lon, 1.0,
                                              math.hypot(vn, ve),
                                              math.degrees(math.atan2(ve, vn)) % 360.0,
                                              0.0, 0.0, 1])
        heading = f["heading_deg"].iat[k]
        out += _pack(131, FORMATS[1][2], [us, 0.0, 0.0, 0.0, 0.0, heading, heading])
        out += _pack(132, FORMATS[2][2], [us, 0, 0.0, 0.0, heading, vn, ve, 0.0, 0.0,
                                          0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        out += _pack(133, FORMATS[3][2], [us, 0, 0.0, 0.0, math.radians(f["r_dps"].iat[k]),
                                          0.0, 0.0, -9.81])
        out += _pack(134, FORMATS[4][2], [us, *_helm_pwm(f, k)])
    path.write_bytes(bytes(out))


def write_tlog(log: ww.Log, path: Path) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    f = log.frame
    with path.open("wb") as fh:
        def put(t_unix: float, msg) -> None:
            fh.write(struct.pack(">Q", int(round(t_unix * 1e6))) + msg.pack(mav))

        for k in range(len(f)):
            t = START_UNIX_S + float(f["time_s"].iat[k])
            ms = int(round(1000.0 * f["time_s"].iat[k]))
            if k % 10 == 0:  # 1 Hz heartbeats: the vehicle's (manual, then loiter), and a GCS
                put(t, mavlink.MAVLink_heartbeat_message(
                    10, 3, 0, 0 if k < len(f) // 2 else 5, 4, 3))
                put(t, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            lat, lon, vn, ve, psi = _nav(f, k)
            put(t, mavlink.MAVLink_global_position_int_message(
                ms, int(round(lat * 1e7)), int(round(lon * 1e7)), 0, 0,
                int(round(vn * 100)), int(round(ve * 100)), 0,
                int(round(f["heading_deg"].iat[k] * 100)) % 36000))
            put(t, mavlink.MAVLink_attitude_message(
                ms, 0.0, 0.0, math.atan2(math.sin(psi), math.cos(psi)), 0.0, 0.0,
                math.radians(f["r_dps"].iat[k])))
            pwm = [int(p) for p in _helm_pwm(f, k)]
            put(t, mavlink.MAVLink_servo_output_raw_message(ms * 1000, 0, *pwm[:8]))


@pytest.fixture(scope="module")
def simulated():
    return ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=200.0))


@pytest.mark.parametrize("kind", ["bin", "tlog"])
def test_an_ardupilot_log_reads_back_and_estimates_as_the_log(simulated, tmp_path, kind):
    path = tmp_path / f"00000012.{kind}"
    (write_dataflash if kind == "bin" else write_tlog)(simulated, path)
    mapping = tmp_path / "rover.toml"
    mapping.write_text(MAPPING)
    got, rep = import_log(path, mapping=mapping)
    assert rep.used == rep.lines > 0, rep.summary()
    f, g = simulated.frame, got.frame
    assert got.metadata["start_unix_s"] == pytest.approx(START_UNIX_S, abs=1e-3)
    n = min(len(f), len(g))
    sl = slice(20, n - 20)
    # the formats' resolutions: a dataflash yaw in centidegrees, a telemetry velocity in
    # cm/s; PWM to 1 us in 400
    tol = {"heading_deg": 0.006 if kind == "bin" else 1e-3,
           "u_mps": 0.01 if kind == "tlog" else 1e-3,
           "v_mps": 0.01 if kind == "tlog" else 1e-3, "r_dps": 1e-3}
    for c, atol in tol.items():
        np.testing.assert_allclose(g[c][sl], f[c][sl], atol=atol, err_msg=c)
    # a pulse within half a microsecond of trim is trim: the gear is known beyond that
    for d in ("port", "stbd"):
        off = (4.0 * f[f"{d}_throttle_pct"][sl] >= 0.5).to_numpy()
        np.testing.assert_array_equal(g[f"{d}_gear"][sl][off], f[f"{d}_gear"][sl][off])
        np.testing.assert_allclose(g[f"{d}_throttle_pct"][sl], f[f"{d}_throttle_pct"][sl],
                                   atol=0.13)
    np.testing.assert_allclose(g["port_steering_deg"][sl], f["port_steering_deg"][sl],
                               atol=0.04)
    # the mode holds until it changes: manual, then loiter from half way
    mode = g["aux_mode"].to_numpy()
    half = g["time_s"].to_numpy() >= f["time_s"].iat[len(f) // 2] - 1e-6
    assert set(mode[half & np.isfinite(mode)]) == {5.0}
    assert set(mode[~half & np.isfinite(mode)]) == {0.0}
    assert np.isfinite(mode[10:]).mean() > 0.99
    a = ww.estimate(simulated.without_truth(), "thesis-30ft", methods=["kalman"])["kalman"]
    b = ww.estimate(got, "thesis-30ft", methods=["kalman"])["kalman"]
    da = np.nanmedian(a.weather_from_deg[a.time_s > 100.0])
    db = np.nanmedian(b.weather_from_deg[b.time_s > 100.0])
    # a drive in gear at zero throttle (the simulated joystick's gear logic at idle) is at
    # trim, and reads as neutral: PWM cannot tell the two apart (about 1 deg here)
    assert abs(((da - db + 180.0) % 360.0) - 180.0) < 2.0, (da, db)


def test_the_pwm_mapping_is_linear_about_trim_and_neutral_in_its_dead_band():
    m = ArduPilotMapping(pwm_min=1000, pwm_trim=1500, pwm_max=1900)
    assert m.deflection(1900) == 1.0 and m.deflection(1000) == -1.0
    assert m.deflection(1700) == pytest.approx(0.5) and m.deflection(1250) == pytest.approx(-0.5)
    assert m.deflection(1700, reversed_=True) == pytest.approx(-0.5)
    assert m.deflection(2500) == 1.0  # clipped
    assert math.isnan(m.deflection(0))  # no pulse
    with pytest.raises(ValueError, match="min < trim < max"):
        ArduPilotMapping(pwm_min=1500, pwm_trim=1500, pwm_max=1900)


def test_the_default_mapping_is_skid_steering_and_a_broken_log_is_refused(tmp_path):
    m = ArduPilotMapping()
    assert (m.drives["port"].throttle_channel, m.drives["stbd"].throttle_channel) == (1, 3)
    bad = tmp_path / "junk.bin"
    bad.write_bytes(b"\x00" * 100)
    with pytest.raises(LogError, match="junk.bin"):
        import_log(bad)


def test_the_cli_imports_and_estimates_a_dataflash_log(simulated, tmp_path):
    from typer.testing import CliRunner

    from windward.cli import app

    path = tmp_path / "00000012.BIN"
    write_dataflash(simulated, path)
    mapping = tmp_path / "rover.toml"
    mapping.write_text(MAPPING)
    out = tmp_path / "log.parquet"
    r = CliRunner().invoke(app, ["import", str(path), "--mapping", str(mapping), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "used" in r.output
    r = CliRunner().invoke(app, ["estimate", str(path), "--mapping", str(mapping),
                                 "--vessel", "thesis-30ft", "--method", "kalman"])
    assert r.exit_code == 0, r.output
    # without a mapping: Rover's skid-steering outputs (C1 port, C3 starboard throttle)
    log, _ = import_log(path)
    assert {"port_throttle_pct", "stbd_gear"} <= set(log.columns)
    assert "port_steering_deg" not in log.columns
