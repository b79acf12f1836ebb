"""A folder of one CSV per topic (the ros2 bag CSV export and similar; issue 13): each topic
at its own rate, the header's sec/nanosec as time, velocity as ENU components, heading as an
ENU quaternion, ISO times in local time with a zone. A round trip from a simulated log:
written as topics, imported, estimated, equal to the estimate from the log to within
resampling."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import windward as ww
from windward.cli import app
from windward.errors import LogError
from windward.readers import heading_from_quaternion_deg, import_log, load_mapping

START_UNIX_S = 1_700_000_000.25  # 2023-11-14 22:13:20.25 UTC
LAT0, LON0 = 57.7, 11.9
R_EARTH = 6_371_000.0

MAPPING = """
[files."fix.csv"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
signals.lat_deg = { column = "latitude", unit = "deg" }
signals.lon_deg = { column = "longitude", unit = "deg" }

[files."vel.csv"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
signals.velocity_north_mps = { column = "twist.linear.y", unit = "mps" }
signals.velocity_east_mps = { column = "twist.linear.x", unit = "mps" }

[files."imu.csv"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
orientation = { x = "orientation.x", y = "orientation.y", z = "orientation.z", \
                w = "orientation.w", frame = "enu" }
signals.r_dps = { column = "angular_velocity.z", unit = "radps", sign = -1 }

[files."helm.csv"]
time = { column = "stamp", unit = "iso", timezone = "Europe/Stockholm" }
signals.port_throttle_pct = { column = "port_thr", unit = "ratio" }
signals.port_gear = { column = "port_gear" }
signals.port_steering_deg = { column = "port_angle", unit = "rad" }
signals.stbd_throttle_pct = { column = "stbd_thr", unit = "ratio" }
signals.stbd_gear = { column = "stbd_gear" }
signals.stbd_steering_deg = { column = "stbd_angle", unit = "rad" }
"""


def _stamp(frame: pd.DataFrame, t_s: np.ndarray) -> None:
    unix = START_UNIX_S + t_s
    sec = np.floor(unix)
    frame["header.stamp.sec"] = sec.astype(np.int64)
    frame["header.stamp.nanosec"] = np.round((unix - sec) * 1e9).astype(np.int64)


def write_topics(log: ww.Log, folder: Path) -> None:
    """The simulated log as a ROS-like export: GNSS fix at 5 Hz, its ENU velocity at 10 Hz,
    the IMU at 20 Hz (so every 2nd row repeats a log row), the helm at 5 Hz with local ISO
    times; every topic's rows in its own file."""
    f = log.frame
    t = f["time_s"].to_numpy()
    folder.mkdir(parents=True, exist_ok=True)
    k5, k10 = np.arange(0, len(f), 2), np.arange(len(f))
    fix = pd.DataFrame({
        "latitude": LAT0 + np.degrees(f["north_m"].to_numpy()[k5] / R_EARTH),
        "longitude": LON0 + np.degrees(
            f["east_m"].to_numpy()[k5] / (R_EARTH * math.cos(math.radians(LAT0))))})
    _stamp(fix, t[k5])
    fix.to_csv(folder / "fix.csv", index=False)
    psi = np.radians(f["heading_deg"].to_numpy())
    u, v = f["u_mps"].to_numpy(), f["v_mps"].to_numpy()
    vn, ve = u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi)
    vel = pd.DataFrame({"twist.linear.x": ve[k10], "twist.linear.y": vn[k10]})
    _stamp(vel, t[k10])
    vel.to_csv(folder / "vel.csv", index=False)
    yaw_enu = np.pi / 2 - psi  # anticlockwise from east
    k20 = np.repeat(k10, 2)
    imu = pd.DataFrame({"orientation.x": 0.0, "orientation.y": 0.0,
                        "orientation.z": np.sin(yaw_enu / 2)[k20],
                        "orientation.w": np.cos(yaw_enu / 2)[k20],
                        "angular_velocity.z": -np.radians(f["r_dps"].to_numpy())[k20]})
    _stamp(imu, t[k20] + np.tile([0.0, 0.05], len(k10)))
    imu.to_csv(folder / "imu.csv", index=False)
    local = (pd.to_datetime(START_UNIX_S + t[k5], unit="s", utc=True)
             .tz_convert("Europe/Stockholm").tz_localize(None))
    helm = pd.DataFrame({"stamp": local.strftime("%Y-%m-%dT%H:%M:%S.%f")})
    for d in ("port", "stbd"):
        helm[f"{d}_thr"] = f[f"{d}_throttle_pct"].to_numpy()[k5] / 100.0
        helm[f"{d}_gear"] = f[f"{d}_gear"].to_numpy()[k5]
        helm[f"{d}_angle"] = np.radians(f[f"{d}_steering_deg"].to_numpy()[k5])
    helm.to_csv(folder / "helm.csv", index=False)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    log = ww.simulate("thesis-facing")
    folder = tmp_path_factory.mktemp("export") / "topics"
    write_topics(log, folder)
    mapping = folder.parent / "topics.toml"
    mapping.write_text(MAPPING)
    return log, folder, mapping


def test_the_quaternion_gives_the_compass_heading():
    for heading in (0.0, 45.0, 90.0, 200.0, 359.0):
        yaw = math.radians(90.0 - heading)  # ENU
        assert heading_from_quaternion_deg(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) \
            == pytest.approx(heading % 360.0, abs=1e-9)
        ned = math.radians(heading)
        assert heading_from_quaternion_deg(0.0, 0.0, math.sin(ned / 2), math.cos(ned / 2),
                                           frame="ned") == pytest.approx(heading, abs=1e-9)


def test_a_topic_folder_imports_onto_one_time_base_in_the_log_schema(exported):
    log, folder, mapping = exported
    got, rep = import_log(folder, mapping=mapping)
    f, g = log.frame, got.frame
    # the sec/nanosec time is exact: the log starts at the first event, at the export's start
    assert got.metadata["start_unix_s"] == pytest.approx(START_UNIX_S, abs=1e-6)
    n = min(len(f), len(g))
    assert abs(len(f) - len(g)) <= 1
    sl = slice(20, n - 20)
    np.testing.assert_allclose(g["heading_deg"][sl], f["heading_deg"][sl], atol=1e-6)
    # velocity: ENU components turned into the body with the quaternion's heading
    np.testing.assert_allclose(g["u_mps"][sl], f["u_mps"][sl], atol=1e-6)
    np.testing.assert_allclose(g["v_mps"][sl], f["v_mps"][sl], atol=1e-6)
    # the local ISO times of the helm topic land on the same instants as the headers'
    np.testing.assert_allclose(g["port_throttle_pct"][sl][::2],
                               f["port_throttle_pct"][sl][::2], atol=1e-6)
    # position from the 5 Hz fix (held between fixes), NED metres about the first fix
    for c in ("north_m", "east_m"):
        d = g[c][sl].to_numpy() - f[c][sl].to_numpy() + f[c].iloc[0]
        assert np.percentile(np.abs(d), 95) < 0.1, c
    assert rep.lines == sum(len(pd.read_csv(p)) for p in folder.glob("*.csv"))
    assert rep.used == rep.lines


def test_the_estimate_from_the_topics_equals_the_estimate_from_the_log(exported):
    log, folder, mapping = exported
    got, _ = import_log(folder, mapping=mapping)
    a = ww.estimate(log.without_truth(), "thesis-30ft", methods=["kalman", "baseline"])
    b = ww.estimate(got, "thesis-30ft", methods=["kalman", "baseline"])
    for m in a:
        late_a = a[m].time_s > 120.0
        late_b = b[m].time_s > 120.0
        da = np.nanmedian(a[m].weather_from_deg[late_a])
        db = np.nanmedian(b[m].weather_from_deg[late_b])
        assert abs(((da - db + 180.0) % 360.0) - 180.0) < 1.0, (m, da, db)


def test_the_cli_imports_a_folder_with_its_mapping(exported, tmp_path):
    _, folder, mapping = exported
    out = tmp_path / "log.parquet"
    r = CliRunner().invoke(app, ["import", str(folder), "--mapping", str(mapping),
                                 "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "fix.csv" not in r.output or "skipped" not in r.output
    assert ww.Log.read(out).frame["heading_deg"].notna().mean() > 0.99


def test_bad_times_are_counted_by_file_and_the_rest_kept(exported, tmp_path):
    log, folder, mapping = exported
    bad = tmp_path / "topics"
    write_topics(log, bad)
    vel = pd.read_csv(bad / "vel.csv")
    vel.loc[100, "header.stamp.nanosec"] = 2_000_000_000  # not a fraction of a second
    vel.loc[200, "header.stamp.sec"] -= 3600  # an hour back
    vel.to_csv(bad / "vel.csv", index=False)
    got, rep = import_log(bad, mapping=mapping)
    reasons = " ".join(rep.skipped)
    assert sum(rep.skipped.values()) == 2, rep.summary()
    assert "vel.csv: time cannot be read" in reasons
    assert all(k.startswith("vel.csv: ") for k in rep.skipped)
    assert rep.used == rep.lines - 2
    assert got.frame["u_mps"].notna().mean() > 0.99


def test_a_folder_without_a_mapping_or_a_missing_file_is_refused_in_one_line(exported, tmp_path):
    _, folder, mapping = exported
    with pytest.raises(LogError, match="folder of per-topic CSVs"):
        import_log(folder)
    m = tmp_path / "m.toml"
    m.write_text(MAPPING.replace('"fix.csv"', '"gnss.csv"'))
    with pytest.raises(LogError, match=r"files.'gnss.csv' is not in"):
        import_log(folder, mapping=m)
    m.write_text(MAPPING.replace('timezone = "Europe/Stockholm"', 'timezone = "Mars/Olympus"'))
    with pytest.raises(LogError, match="Mars/Olympus"):
        load_mapping(m)
    with pytest.raises(LogError, match="is a file"):
        import_log(folder / "fix.csv", mapping=mapping)


def test_estimate_reads_the_folder_too(exported):
    _, folder, mapping = exported
    r = CliRunner().invoke(app, ["estimate", str(folder), "--mapping", str(mapping),
                                 "--vessel", "thesis-30ft", "--method", "kalman"])
    assert r.exit_code == 0, r.output
    assert "kalman" in r.output


def test_one_read_entry_over_every_format_module(exported):
    from windward import readers

    _, folder, mapping = exported
    log = readers.read(folder, mapping)
    same, _ = import_log(folder, mapping=mapping)
    pd.testing.assert_frame_equal(log.frame, same.frame)
    assert "used" in log.metadata["read_report"]
    import importlib

    for module in ("base", "geo", "nmea0183", "nmea2000", "signalk", "mapping", "rosbag",
                   "ardupilot"):
        importlib.import_module(f"windward.readers.{module}")


@pytest.mark.parametrize("frame, x, y, want", [
    ("enu", 0.3, 0.4, {"velocity_north_mps": 0.4, "velocity_east_mps": 0.3}),
    ("ned", 0.3, 0.4, {"velocity_north_mps": 0.3, "velocity_east_mps": 0.4}),
    ("flu", 0.3, 0.4, {"u_mps": 0.3, "v_mps": -0.4}),   # ROS body: y to port
    ("frd", 0.3, 0.4, {"u_mps": 0.3, "v_mps": 0.4}),
])
def test_a_velocity_is_read_in_its_frame(tmp_path, frame, x, y, want):
    from windward.readers import read_csv_mapped

    p = tmp_path / "v.csv"
    p.write_text(f"t,vx,vy\n0,{x:g},{y:g}\n0.1,{x:g},{y:g}\n")
    m = tmp_path / "m.toml"
    m.write_text(f'time = {{ column = "t", unit = "s" }}\n'
                 f'velocity = {{ x = "vx", y = "vy", frame = "{frame}" }}\n')
    ev, _ = read_csv_mapped(p, load_mapping(m))
    got = {sig: v for (_, sig, v, _) in ev.rows}
    assert got == pytest.approx(want)


def test_a_half_given_quaternion_or_velocity_is_refused_naming_it(tmp_path):
    m = tmp_path / "m.toml"
    m.write_text('time = { column = "t", unit = "s" }\n'
                 'orientation = { x = "qx", y = "qy", z = "qz" }\n')
    with pytest.raises(LogError, match="orientation"):
        load_mapping(m)
    m.write_text('time = { column = "t", unit = "s" }\n'
                 'velocity = { field = "twist.linear", x = "vx", frame = "enu" }\n')
    with pytest.raises(LogError, match="velocity"):
        load_mapping(m)
