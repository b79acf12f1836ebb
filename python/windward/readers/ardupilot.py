"""ArduPilot Rover boats' logs: dataflash logs (``.bin``, ``.log``) and telemetry logs
(``.tlog``), read with pymavlink (issue 13).

What is read, per message:

* dataflash: ``GPS`` (Lat, Lng, Spd, GCrs), ``ATT`` (Yaw) or ``XKF1``/``NKF1`` (Yaw; VN, VE:
  the EKF's velocity over ground in NED), ``IMU`` (GyrZ: the body z axis points down, so it
  is the compass rate), ``RCOU`` (servo outputs C1..C14, PWM in microseconds);
* telemetry: ``GLOBAL_POSITION_INT`` (lat, lon, vx, vy: NED, cm/s), ``ATTITUDE`` (yaw,
  yawspeed), ``SERVO_OUTPUT_RAW`` (servo1_raw...);
* the mode (dataflash ``MODE.ModeNum``, the vehicle's ``HEARTBEAT.custom_mode``) as
  ``aux_mode``, repeated with every attitude message so that it holds until it changes
  (Rover: 0 manual, 4 hold, 5 loiter, 10 auto, ...): ``windward identify --segment-from
  aux_mode`` cuts segments from it.

Times are pymavlink's message timestamps: Unix seconds (a dataflash log's from its GPS
clock, a telemetry log's as recorded).

The helm comes from the servo outputs through a small channel mapping
(:class:`ArduPilotMapping`). PWM ``trim`` is neutral, ``max`` full ahead (or full starboard
steering), ``min`` full astern (port); in between linearly. A throttle output becomes
``<id>_gear`` (its sign; within ``dead_band_pct`` of trim, neutral) and
``<id>_throttle_pct`` (its magnitude); a steering output becomes ``<id>_steering_deg``. The
default is Rover's skid steering, a boat with two fixed drives: ``SERVO1_FUNCTION = 73``
(throttle left) as ``port`` and ``SERVO3_FUNCTION = 74`` (throttle right) as ``stbd``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from windward.angles import compass_deg
from windward.errors import LogError

#: message types read from a dataflash log, and from a telemetry log
DATAFLASH_TYPES = ["GPS", "ATT", "XKF1", "NKF1", "IMU", "RCOU", "MODE"]
TLOG_TYPES = ["GLOBAL_POSITION_INT", "ATTITUDE", "SERVO_OUTPUT_RAW", "HEARTBEAT"]
#: MAV_TYPE_GCS: a ground station's heartbeat carries no vehicle mode
_GCS = 6
#: recognised by their suffix (a text dataflash ``.log`` only with ``--format ardupilot``:
#: NMEA logs end in .log too)
SUFFIXES = (".bin", ".tlog")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Drive(_Strict):
    """One drive's servo outputs (channel numbers from 1, as ``SERVOn``)."""

    throttle_channel: int = Field(ge=1, le=16)
    steering_channel: int | None = Field(default=None, ge=1, le=16)
    #: the steering angle at full PWM deflection, deg
    max_steering_deg: float = Field(default=30.0, gt=0, le=90)
    #: the output's sense is reversed (SERVOn_REVERSED = 1)
    reversed: bool = False


class ArduPilotMapping(_Strict):
    """The ``[ardupilot]`` table of a mapping file: drives by thruster id, and the PWM range."""

    drives: dict[str, Drive] = Field(default_factory=lambda: {
        "port": Drive(throttle_channel=1), "stbd": Drive(throttle_channel=3)}, min_length=1)
    pwm_min: float = 1100.0
    pwm_trim: float = 1500.0
    pwm_max: float = 1900.0
    #: within this share of full output of trim a throttle output is neutral, % (0: any
    #: pulse off trim is in gear, as a drive with idle thrust needs; raise it for an ESC
    #: with a dead zone)
    dead_band_pct: float = Field(default=0.0, ge=0, lt=50)

    @model_validator(mode="after")
    def _range(self) -> ArduPilotMapping:
        if not self.pwm_min < self.pwm_trim < self.pwm_max:
            raise ValueError(f"pwm_min, pwm_trim, pwm_max = {self.pwm_min}, {self.pwm_trim}, "
                             f"{self.pwm_max}: expected min < trim < max")
        return self

    def deflection(self, pwm: float, reversed_: bool = False) -> float:
        """A PWM output as a share of full deflection, in [-1, 1] (NaN when not a pulse)."""
        if not (isinstance(pwm, int | float) and math.isfinite(pwm) and pwm > 0):
            return math.nan
        if pwm >= self.pwm_trim:
            x = (pwm - self.pwm_trim) / (self.pwm_max - self.pwm_trim)
        else:
            x = -(self.pwm_trim - pwm) / (self.pwm_trim - self.pwm_min)
        x = max(-1.0, min(1.0, x))
        return -x if reversed_ else x


def is_ardupilot_log(path: str | Path) -> bool:
    """A dataflash ``.bin`` or a telemetry ``.tlog`` file."""
    return Path(path).suffix.lower() in SUFFIXES and Path(path).is_file()


def _helm(ev: Any, m: ArduPilotMapping, t: float, pwm: dict[int, float], line: int) -> None:
    for tid, d in m.drives.items():
        if d.throttle_channel in pwm:
            x = m.deflection(pwm[d.throttle_channel], d.reversed)
            if math.isfinite(x):
                gear = 0.0 if x == 0.0 or abs(x) * 100.0 < m.dead_band_pct else \
                    math.copysign(1.0, x)
                ev.add(t, f"{tid}_gear", gear, line)
                ev.add(t, f"{tid}_throttle_pct", 0.0 if gear == 0.0 else 100.0 * abs(x), line)
        if d.steering_channel is not None and d.steering_channel in pwm:
            x = m.deflection(pwm[d.steering_channel], d.reversed)
            if math.isfinite(x):
                ev.add(t, f"{tid}_steering_deg", x * d.max_steering_deg, line)


def read_ardupilot(path: str | Path, mapping: ArduPilotMapping | None = None) -> tuple[Any, Any]:
    """A dataflash or telemetry log as events and a read report (one "line" per message)."""
    from pymavlink import mavutil

    from windward.readers.base import Events, ReadReport

    m = mapping or ArduPilotMapping()
    p = Path(path)
    tlog = p.suffix.lower() == ".tlog"
    try:
        conn = mavutil.mavlink_connection(str(p), dialect="ardupilotmega")
    except Exception as e:  # noqa: BLE001 - pymavlink raises its own kinds; one line for all
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise LogError(f"log {str(p)!r}: not a readable ArduPilot log ({first}); expected a "
                       "dataflash .bin/.log or a telemetry .tlog") from None
    ev, rep = Events(), ReadReport(str(p))
    types = TLOG_TYPES if tlog else DATAFLASH_TYPES
    k = 0
    mode = [math.nan]  # the latest mode, repeated with each attitude message
    while True:
        try:
            msg = conn.recv_match(type=types, blocking=False)
        except Exception:  # noqa: BLE001 - a message that does not decode: counted, skipped
            k += 1
            rep.lines += 1
            rep.skip("message does not decode", k)
            continue
        if msg is None:
            break
        k += 1
        rep.lines += 1
        if msg.get_type() == "BAD_DATA":
            rep.skip("bad data", k)
            continue
        t = float(getattr(msg, "_timestamp", math.nan))
        if not math.isfinite(t):
            rep.skip("no time", k)
            continue
        try:
            (_tlog_events if tlog else _dataflash_events)(msg, t, k, ev, m, mode)
        except (TypeError, ValueError, AttributeError) as e:
            rep.skip(f"unreadable {msg.get_type()} ({type(e).__name__})", k)
            continue
        rep.used += 1
    if k == 0:
        raise LogError(f"log {str(p)!r}: no ArduPilot messages ({', '.join(types)}); expected "
                       "a Rover's dataflash or telemetry log")
    return ev, rep


def _dataflash_events(msg: Any, t: float, k: int, ev: Any, m: ArduPilotMapping,
                      mode: list[float]) -> None:
    kind = msg.get_type()
    if kind == "MODE":
        mode[0] = float(msg.ModeNum)
        ev.add(t, "aux_mode", mode[0], k)
    if kind == "GPS":
        if getattr(msg, "Status", 3) >= 3:  # a 3D fix
            ev.add(t, "lat_deg", float(msg.Lat), k)
            ev.add(t, "lon_deg", float(msg.Lng), k)
            ev.add(t, "sog_mps", float(msg.Spd), k)
            ev.add(t, "cog_deg", float(msg.GCrs), k)
    elif kind == "ATT":
        ev.add(t, "heading_true_deg", compass_deg(float(msg.Yaw)), k)
        ev.add(t, "aux_mode", mode[0], k)
    elif kind in ("XKF1", "NKF1"):
        if getattr(msg, "C", 0) == 0:  # the primary core
            ev.add(t, "velocity_north_mps", float(msg.VN), k)
            ev.add(t, "velocity_east_mps", float(msg.VE), k)
    elif kind == "IMU":
        if getattr(msg, "I", 0) == 0:
            ev.add(t, "r_dps", math.degrees(float(msg.GyrZ)), k)
    elif kind == "RCOU":
        pwm = {c: float(getattr(msg, f"C{c}")) for c in range(1, 17) if hasattr(msg, f"C{c}")}
        _helm(ev, m, t, pwm, k)


def _tlog_events(msg: Any, t: float, k: int, ev: Any, m: ArduPilotMapping,
                 mode: list[float]) -> None:
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        if msg.type != _GCS:
            mode[0] = float(msg.custom_mode)
            ev.add(t, "aux_mode", mode[0], k)
    if kind == "GLOBAL_POSITION_INT":
        ev.add(t, "lat_deg", msg.lat * 1e-7, k)
        ev.add(t, "lon_deg", msg.lon * 1e-7, k)
        ev.add(t, "velocity_north_mps", msg.vx * 0.01, k)
        ev.add(t, "velocity_east_mps", msg.vy * 0.01, k)
    elif kind == "ATTITUDE":
        ev.add(t, "heading_true_deg", compass_deg(math.degrees(msg.yaw)), k)
        ev.add(t, "r_dps", math.degrees(msg.yawspeed), k)
        ev.add(t, "aux_mode", mode[0], k)
    elif kind == "SERVO_OUTPUT_RAW":
        pwm = {c: float(getattr(msg, f"servo{c}_raw")) for c in range(1, 17)
               if hasattr(msg, f"servo{c}_raw")}
        _helm(ev, m, t, pwm, k)
