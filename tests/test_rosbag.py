"""ROS bags (issue 13): a simulated log written as a ROS 2 bag with rosbags itself (SQLite
and MCAP storage; standard message types: NavSatFix, TwistStamped, Imu, and Float64 helm
topics without a header, timed by the bag), imported through a topic mapping and estimated,
equal to the estimate from the log to within resampling."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_topic_folder import LAT0, LON0, R_EARTH, START_UNIX_S

import windward as ww
from windward.errors import LogError
from windward.readers import import_log

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Ros1Writer  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
ROS1_STORE = get_typestore(Stores.ROS1_NOETIC)
T = STORE.types

MAPPING = """
[topics."/gnss/fix"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
signals.lat_deg = { column = "latitude", unit = "deg" }
signals.lon_deg = { column = "longitude", unit = "deg" }

[topics."/gnss/vel"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
velocity = { field = "twist.linear", frame = "enu" }

[topics."/imu"]
time = { sec = "header.stamp.sec", nanosec = "header.stamp.nanosec" }
orientation = { field = "orientation", frame = "enu" }
signals.r_dps = { column = "angular_velocity.z", unit = "radps", sign = -1 }
"""
for d in ("port", "stbd"):
    for sig, unit in (("throttle_pct", "ratio"), ("gear", "none"), ("steering_deg", "rad")):
        MAPPING += (f'\n[topics."/{d}/{sig}"]\ntime = {{ column = "bag.timestamp_s", '
                    f'unit = "s" }}\nsignals.{d}_{sig} = {{ column = "data", unit = "{unit}" }}\n')


def write_bag(log: ww.Log, path: Path, storage: StoragePlugin | None) -> None:
    """A ROS 2 bag in ``storage``, or a ROS 1 bag when None."""
    store = STORE if storage is not None else ROS1_STORE
    T = store.types  # noqa: N806 - the message classes, as rosbags names them

    def _header(t_unix: float):
        sec = math.floor(t_unix)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t_unix - sec) * 1e9))
        if storage is None:
            return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="base_link")
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id="base_link")

    def ser(msg) -> bytes:
        return (store.serialize_cdr(msg, msg.__msgtype__) if storage is not None
                else store.serialize_ros1(msg, msg.__msgtype__))

    f = log.frame
    t = f["time_s"].to_numpy()
    psi = np.radians(f["heading_deg"].to_numpy())
    u, v = f["u_mps"].to_numpy(), f["v_mps"].to_numpy()
    vn, ve = u * np.cos(psi) - v * np.sin(psi), u * np.sin(psi) + v * np.cos(psi)
    yaw = np.pi / 2 - psi
    vec = T["geometry_msgs/msg/Vector3"]
    writer = (Writer(path, version=9, storage_plugin=storage) if storage is not None
              else Ros1Writer(path))
    with writer as w:
        c = {name: w.add_connection(name, typ, typestore=store) for name, typ in (
            ("/gnss/fix", "sensor_msgs/msg/NavSatFix"),
            ("/gnss/vel", "geometry_msgs/msg/TwistStamped"),
            ("/imu", "sensor_msgs/msg/Imu"),
            *[(f"/{d}/{s}", "std_msgs/msg/Float64") for d in ("port", "stbd")
              for s in ("throttle_pct", "gear", "steering_deg")])}
        for k in range(len(f)):
            tu = START_UNIX_S + t[k]
            ns = round(tu * 1e9)
            if k % 2 == 0:  # the fix at 5 Hz
                fix = T["sensor_msgs/msg/NavSatFix"](
                    header=_header(tu), status=T["sensor_msgs/msg/NavSatStatus"](
                        status=0, service=1),
                    latitude=LAT0 + math.degrees(f["north_m"].iat[k] / R_EARTH),
                    longitude=LON0 + math.degrees(
                        f["east_m"].iat[k] / (R_EARTH * math.cos(math.radians(LAT0)))),
                    altitude=0.0, position_covariance=np.zeros(9),
                    position_covariance_type=0)
                w.write(c["/gnss/fix"], ns, ser(fix))
            tw = T["geometry_msgs/msg/TwistStamped"](
                header=_header(tu), twist=T["geometry_msgs/msg/Twist"](
                    linear=vec(x=ve[k], y=vn[k], z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)))
            w.write(c["/gnss/vel"], ns, ser(tw))
            imu = T["sensor_msgs/msg/Imu"](
                header=_header(tu), orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(yaw[k] / 2), w=math.cos(yaw[k] / 2)),
                orientation_covariance=np.zeros(9),
                angular_velocity=vec(x=0.0, y=0.0, z=-math.radians(f["r_dps"].iat[k])),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=vec(x=0.0, y=0.0, z=0.0),
                linear_acceleration_covariance=np.zeros(9))
            w.write(c["/imu"], ns, ser(imu))
            for d in ("port", "stbd"):
                for s, x in (("throttle_pct", f[f"{d}_throttle_pct"].iat[k] / 100.0),
                             ("gear", f[f"{d}_gear"].iat[k]),
                             ("steering_deg", math.radians(f[f"{d}_steering_deg"].iat[k]))):
                    m = T["std_msgs/msg/Float64"](data=float(x))
                    w.write(c[f"/{d}/{s}"], ns, ser(m))


@pytest.fixture(scope="module")
def simulated():
    return ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=200.0))


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP, None],
                         ids=["ros2-sqlite3", "ros2-mcap", "ros1"])
def test_a_bag_round_trip_estimates_as_the_log(simulated, tmp_path, storage):
    bag = tmp_path / ("bag" if storage is not None else "run.bag")
    write_bag(simulated, bag, storage)
    mapping = tmp_path / "bag.toml"
    mapping.write_text(MAPPING)
    got, rep = import_log(bag, mapping=mapping)
    f, g = simulated.frame, got.frame
    assert got.metadata["start_unix_s"] == pytest.approx(START_UNIX_S, abs=1e-6)
    assert rep.used == rep.lines == (len(f) + 1) // 2 + 8 * len(f)  # every message used
    n = min(len(f), len(g))
    sl = slice(20, n - 20)
    for c in ("heading_deg", "u_mps", "v_mps", "port_throttle_pct", "stbd_steering_deg"):
        np.testing.assert_allclose(g[c][sl], f[c][sl], atol=1e-6, err_msg=c)
    a = ww.estimate(simulated.without_truth(), "thesis-30ft", methods=["kalman"])["kalman"]
    b = ww.estimate(got, "thesis-30ft", methods=["kalman"])["kalman"]
    da = np.nanmedian(a.weather_from_deg[a.time_s > 100.0])
    db = np.nanmedian(b.weather_from_deg[b.time_s > 100.0])
    assert abs(((da - db + 180.0) % 360.0) - 180.0) < 1.0


def test_a_bag_without_a_mapping_or_with_a_wrong_topic_is_refused_in_one_line(simulated,
                                                                              tmp_path):
    bag = tmp_path / "bag"
    write_bag(ww.Log(simulated.frame.iloc[:50].copy()), bag, StoragePlugin.SQLITE3)
    with pytest.raises(LogError, match="is a ROS bag"):
        import_log(bag)
    m = tmp_path / "m.toml"
    m.write_text(MAPPING.replace('"/gnss/fix"', '"/gps/fix"'))
    with pytest.raises(LogError, match=r"topics \['/gps/fix'\] are not in"):
        import_log(bag, mapping=m)
    m.write_text(MAPPING.replace('column = "latitude"', 'column = "lattitude"'))
    with pytest.raises(LogError, match="has no field 'lattitude'"):
        import_log(bag, mapping=m)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    m.write_text(MAPPING)
    with pytest.raises(LogError, match="not a readable ROS bag"):
        import_log(broken, mapping=m)
