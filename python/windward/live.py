"""Live on a boat through Signal K: subscribe, estimate in real time, publish the estimate.

``windward live --signalk ws://HOST:3000 --vessel V`` connects to a Signal K server's stream
(``/signalk/v1/stream?subscribe=none``, then a subscription to the paths it needs), keeps the
latest value of each signal, runs a streaming estimator at ``rate_hz`` and publishes, on paths
of its own (an estimate is not a measured wind or current):

* ``environment.windward.weatherFromTrue`` (rad, true): where the lumped force comes from;
* ``environment.windward.weatherFromSigma`` (rad), ``environment.windward.weatherForce`` (N),
  ``environment.windward.status`` (``converging``/``ok``/``unobservable``/``model-doubt``/
  ``stale``);
* ``navigation.windward.bowIntoWeatherHeadingTrue`` (rad): the heading that puts the bow into
  the weather (where the vessel's model says the lumped force then comes from dead ahead),
  and ``navigation.windward.thrustSaving`` (ratio): the share of the summed thrust the model
  predicts that heading saves (the core's ``advice`` module; both only while the estimate
  is ``ok``). This is advice: windward never commands a boat's actuators
  or autopilot, and ``live`` writes no path that any of them reads;

with Signal K metadata (units, description, the "from" convention) in the first delta. It
reconnects with back-off when the server goes away, keeps running through missing or stale data
(the status says so), and counts and skips a message it cannot parse. ``windward replay LOG``
feeds a log into a server as deltas, in real or accelerated time.

There is no standard throttle path in Signal K; windward reads ``propulsion.<id>.throttle``
(ratio 0..1) beside the standard ``propulsion.<id>.revolutions`` (Hz),
``propulsion.<id>.transmission.gear`` and ``propulsion.<id>.drive.thrustAngle`` or
``steering.rudderAngle`` (rad).
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from windward.angles import compass_deg, signed_deg
from windward.config import Vessel, load_vessel
from windward.estimate import STATUS, resolve_methods, streaming
from windward.log import Log
from windward.readers import SIGNALK_PATHS
from windward.readers.geo import (
    body_from_sog_cog_mps,
    latlon_from_ned_deg,
    ned_from_latlon_m,
    sog_cog_from_body,
    true_heading,
)
from windward.signalk import Access, LiveError, stream_url

HEADING_PATHS = {"navigation.headingTrue", "navigation.headingMagnetic"}
#: where the server's own settings put the GNSS antenna (Signal K's ``sensors.<id>``: the
#: distance from the bow, and from the centre line, positive to port)
ANTENNA_PATHS = {"sensors.gps.fromBow", "sensors.gps.fromCenter"}
#: a difference across the beam beyond this, m, is worth a word
ANTENNA_TOLERANCE_M = 0.5
OUR_PATHS = {
    "environment.windward.weatherFromTrue": (
        "rad", "Where the lumped weather force (wind, waves, current) comes from, true "
        "bearing; estimated by windward from the helm and motion, not measured. The force "
        "points the opposite way."),
    "environment.windward.weatherFromSigma": ("rad", "1-sigma uncertainty of weatherFromTrue"),
    "environment.windward.weatherForce": ("N", "Size of the lumped weather force (estimate)"),
    "environment.windward.status": (
        None, "converging, ok, unobservable, model-doubt (the data contradict the boat's "
              "model), or stale inputs"),
    "navigation.windward.bowIntoWeatherHeadingTrue": (
        "rad", "Heading that puts the bow into the weather: where the vessel's model says the "
        "lumped force then comes from dead ahead (advice only: windward commands nothing)"),
    "navigation.windward.thrustSaving": (
        "ratio", "Share of the summed thrust the vessel's model predicts turning the bow into "
        "the weather saves (advice only: windward commands nothing)"),
}


@dataclass
class SignalState:
    """The latest value of each Signal K path and when it arrived (monotonic seconds), and
    the data's own clock: the timestamp of the latest update that carried the heading, which
    a replay may run faster than real time."""

    values: dict[str, tuple[Any, float]] = field(default_factory=dict)
    bad_messages: int = 0
    origin: tuple[float, float] | None = None
    heading_stamp_s: float = math.nan

    def apply(self, message: str | bytes, now: float) -> set[str]:
        """Takes a delta; returns the paths it updated (empty, and counted, when it cannot be
        used). A message without updates (the server's hello, a reply) is not an error."""
        paths: set[str] = set()
        try:
            obj = json.loads(message)
            if not isinstance(obj, dict):
                raise TypeError("not an object")
            updates = obj.get("updates", [])
            if not isinstance(updates, list):
                raise TypeError("updates is not a list")
            for up in updates:
                got = set()
                for pv in up.get("values", []):
                    p = str(pv["path"])
                    self.values[p] = (pv["value"], now)
                    got.add(p)
                ts = up.get("timestamp")
                if ts and HEADING_PATHS & got:
                    self.heading_stamp_s = _parse_time(ts)
                paths |= got
        except (ValueError, TypeError, KeyError, AttributeError):
            self.bad_messages += 1
            return set()
        return paths

    def get(self, path: str, now: float, stale_s: float) -> Any:
        """The latest value of a path, or None when it never came or is older than stale_s."""
        v = self.values.get(path)
        if v is None or now - v[1] > stale_s:
            return None
        return v[0]


def _parse_time(ts: str) -> float:
    return datetime.fromisoformat(ts.replace("Z", "+00:00")).timestamp()



def sample_of(state: SignalState, vessel: Vessel, t_s: float, now: float,
              stale_s: float = 3.0) -> tuple[dict[str, Any], bool]:
    """The estimator's sample (core form) from the latest values; and whether any needed
    signal is stale or missing."""
    g = lambda p: state.get(p, now, stale_s)  # noqa: E731
    nan = math.nan
    heading = g("navigation.headingTrue")
    if heading is None and g("navigation.headingMagnetic") is not None:
        heading = float(true_heading(g("navigation.headingMagnetic"),
                                     g("navigation.magneticVariation") or 0.0))
    pos = g("navigation.position")
    north = east = nan
    if isinstance(pos, dict) and "latitude" in pos and "longitude" in pos:
        if state.origin is None:
            state.origin = (pos["latitude"], pos["longitude"])
        lat0, lon0 = state.origin
        north, east = (float(x) for x in ned_from_latlon_m(
            pos["latitude"], pos["longitude"], lat0, lon0))
    sog, cog = g("navigation.speedOverGround"), g("navigation.courseOverGroundTrue")
    u = v = nan
    if sog is not None and heading is not None:
        # the readers' rule: the vector however slow; no COG is a direction only at rest
        u, v = (float(x) for x in body_from_sog_cog_mps(
            sog, math.nan if cog is None else cog, heading))
    r = g("navigation.rateOfTurn")
    s: dict[str, Any] = {"time_s": t_s, "north_m": north, "east_m": east,
                         "heading_rad": nan if heading is None else heading,
                         "u_mps": u, "v_mps": v, "r_radps": nan if r is None else r,
                         "throttle": [], "gear": [], "shaft_rpm": [], "angle_rad": []}
    rudder = g("steering.rudderAngle")
    # the motion from the velocity over ground, or from the fixes alone (a receiver that
    # sends no SOG: the Kalman filters learn the velocity from the fixes)
    stale = heading is None or (math.isnan(u) and math.isnan(north))
    gears = {"Forward": 1.0, "Neutral": 0.0, "Reverse": -1.0}
    for t in vessel.thrusters:
        base = f"propulsion.{t.id}"
        thr, gear = g(f"{base}.throttle"), g(f"{base}.transmission.gear")
        rev = g(f"{base}.revolutions")
        angle = g(f"{base}.drive.thrustAngle")
        angle = rudder if angle is None else angle
        s["throttle"].append(nan if thr is None else float(thr))
        s["gear"].append(nan if gear is None else gears.get(gear, nan))
        s["shaft_rpm"].append(nan if rev is None else 60.0 * float(rev))
        s["angle_rad"].append(nan if angle is None else float(angle))
        if t.uses_throttle:
            stale |= thr is None or gear is None
        else:
            stale |= rev is None
        if t.mount.kind != "fixed":
            stale |= angle is None
    return s, stale


def antenna_due(state: SignalState, paths: set[str]) -> bool:
    """Whether to weigh the antenna now: both of the server's settings have come, or a
    heading comes and at least one has (the server sends its settings before the data)."""
    known = len(ANTENNA_PATHS & set(state.values))
    return known == 2 or (known == 1 and bool(HEADING_PATHS & paths))


def antenna_advice(state: SignalState, vessel: Vessel) -> str | None:
    """One line when the server knows where the GNSS antenna is and the vessel file does not
    agree: the vessel's ``gnss_antenna_m`` left at [0, 0] while the server gives a place,
    or the server's side of the centre line more than ANTENNA_TOLERANCE_M from the file's.
    Only advice: the server measures from the bow, the file from the body origin, which the
    server does not know, so nothing is taken over (docs/live.md)."""
    def number(path: str) -> float | None:
        v = state.values.get(path)
        ok = (v is not None and isinstance(v[0], int | float) and not isinstance(v[0], bool)
              and math.isfinite(v[0]))
        return float(v[0]) if ok else None

    from_bow, from_center = number("sensors.gps.fromBow"), number("sensors.gps.fromCenter")
    if from_bow is None and from_center is None:
        return None
    x_m, y_m = vessel.gnss_antenna_m
    place = ", ".join(p for p in (
        None if from_bow is None else f"{from_bow:g} m from the bow",
        None if from_center is None else (f"{abs(from_center):g} m to "
                                          f"{'port' if from_center > 0 else 'starboard'}"
                                          if from_center else "on the centre line")) if p)
    told = f"[{x_m:g}, {y_m:g}]"
    if x_m == 0.0 and y_m == 0.0:
        if not from_center and from_bow is None:
            return None  # on the centre line, and nothing said along the hull
        return (f"the server puts the GNSS antenna {place}; the vessel's gnss_antenna_m is "
                f"{told} (at the body origin): measure the antenna from the origin and set "
                "it, or the boat's turns read as motion (docs/vessels.md)")
    if from_center is not None and abs(-from_center - y_m) > ANTENNA_TOLERANCE_M:
        return (f"the server puts the GNSS antenna {place}; the vessel's gnss_antenna_m is "
                f"{told}, {abs(-from_center - y_m):.1f} m across the beam from it: check "
                "which is right (y is to starboard, Signal K's fromCenter to port)")
    return None


def _stamp(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, UTC).isoformat(timespec="milliseconds").replace(
        "+00:00", "Z")


def method_path(method: str) -> str:
    """A method's own branch: ``environment.windward.methods.passiveObserver``."""
    head, *rest = method.split("-")
    return "environment.windward.methods." + head + "".join(w.capitalize() for w in rest)


def delta_of(est: dict[str, Any], stale: bool, with_meta: bool,
             stamp_s: float | None = None,
             others: dict[str, dict[str, Any]] | None = None,
             saving_pct: float | None = None,
             suggested_rad: float | None = None) -> dict[str, Any]:
    """The Signal K delta that publishes an estimate (and the metadata, the first time),
    stamped with the data's time ``stamp_s`` (Unix seconds; now when None). ``others`` are
    the estimates of further methods, each on its own branch (:func:`method_path`); the
    advice (:func:`advice_of`) goes with it while it is fresh."""
    status = "stale" if stale else STATUS[int(est["status"])]
    vals = []
    if math.isfinite(est["weather_from_rad"]):
        vals.append({"path": "environment.windward.weatherFromTrue",
                     "value": est["weather_from_rad"]})
    if suggested_rad is not None and math.isfinite(suggested_rad) and not stale:
        vals.append({"path": "navigation.windward.bowIntoWeatherHeadingTrue",
                     "value": suggested_rad})
    if math.isfinite(est["sigma_rad"]):
        vals.append({"path": "environment.windward.weatherFromSigma", "value": est["sigma_rad"]})
    if math.isfinite(est["force_n"]):
        vals.append({"path": "environment.windward.weatherForce", "value": est["force_n"]})
    if saving_pct is not None and math.isfinite(saving_pct) and not stale:
        vals.append({"path": "navigation.windward.thrustSaving", "value": saving_pct / 100.0})
    vals.append({"path": "environment.windward.status", "value": status})
    for m, e in (others or {}).items():
        base = method_path(m)
        if math.isfinite(e["weather_from_rad"]):
            vals.append({"path": f"{base}.weatherFromTrue", "value": e["weather_from_rad"]})
        if math.isfinite(e["sigma_rad"]):
            vals.append({"path": f"{base}.weatherFromSigma", "value": e["sigma_rad"]})
        vals.append({"path": f"{base}.status",
                     "value": "stale" if stale else STATUS[int(e["status"])]})
    up: dict[str, Any] = {"$source": "windward", "values": vals,
                          "timestamp": _stamp(time.time() if stamp_s is None else stamp_s)}
    if with_meta:
        meta_paths = dict(OUR_PATHS)
        for m in others or {}:
            base = method_path(m)
            meta_paths[f"{base}.weatherFromTrue"] = (
                "rad", f"Where the lumped weather force comes from, true, by the {m} method "
                "(windward's estimate; the force points the opposite way)")
            meta_paths[f"{base}.weatherFromSigma"] = ("rad", f"1-sigma uncertainty of the {m} "
                                                             "estimate")
        up["meta"] = [{"path": p, "value": {"description": d, **({"units": u} if u else {})}}
                      for p, (u, d) in meta_paths.items()]
    return {"context": "vessels.self", "updates": [up]}


SUBSCRIBE = {"context": "vessels.self", "subscribe": [
    {"path": "navigation.*", "policy": "instant"},
    {"path": "propulsion.*", "policy": "instant"},
    {"path": "steering.*", "policy": "instant"},
    {"path": "sensors.gps.*", "policy": "instant"},
]}


def _why(e: BaseException) -> str:
    import urllib.error

    import websockets

    if isinstance(e, urllib.error.URLError) and isinstance(e.reason, BaseException):
        e = e.reason
    if isinstance(e, websockets.InvalidStatus):
        return f"the server answered HTTP {e.response.status_code}"
    if isinstance(e, ConnectionRefusedError):
        return "connection refused"
    if isinstance(e, TimeoutError):
        return "timed out"
    if isinstance(e, websockets.ConnectionClosed):
        return "connection closed"
    return type(e).__name__


def _rejected(e: BaseException) -> bool:
    """A handshake the server refused for the token (401/403): ask for access again."""
    import websockets

    return isinstance(e, websockets.InvalidStatus) and e.response.status_code in (401, 403)


def _deg(x: float | None) -> float | None:
    return compass_deg(math.degrees(x)) if x is not None and math.isfinite(x) else None


def advice_of(vessel_json: str, est: dict[str, Any], heading_rad: float) -> tuple[float, float]:
    """The suggested heading (rad: the bow into the weather) and the summed-thrust saving (%)
    the model predicts for it, by the core's advisor (NaN unless the estimate is ok)."""
    import numpy as np

    from windward import _core

    a = _core.advise(vessel_json, np.array([est["weather_from_rad"]]), np.array([est["force_n"]]),
                     np.array([int(est["status"])], dtype=np.uint8), np.array([heading_rad]), 0.0)
    return float(a["suggested_heading_rad"][0]), float(a["thrust_saving_pct"][0])


def _view_of(e: dict[str, Any], stale: bool, t_data: float, heading_rad: float | None,
             method: str, others: dict[str, dict[str, Any]] | None = None,
             saving_pct: float | None = None,
             suggested_rad: float | None = None) -> dict[str, Any]:
    """What the console and the live page show of an estimate, in degrees."""
    sig = lambda x: math.degrees(x["sigma_rad"]) if math.isfinite(x["sigma_rad"]) else None  # noqa: E731
    status = lambda x: "stale" if stale else STATUS[int(x["status"])]  # noqa: E731
    return {"time_s": t_data, "method": method, "status": status(e),
            "heading_deg": _deg(heading_rad), "weather_from_deg": _deg(e["weather_from_rad"]),
            "sigma_deg": sig(e),
            "suggested_heading_deg": None if stale else _deg(suggested_rad),
            "force_n": e["force_n"] if math.isfinite(e["force_n"]) else None,
            "thrust_saving_pct": saving_pct if saving_pct is not None
            and math.isfinite(saving_pct) and not stale else None,
            "others": [{"method": m, "weather_from_deg": _deg(o["weather_from_rad"]),
                        "sigma_deg": sig(o), "status": status(o)}
                       for m, o in (others or {}).items()]}


@dataclass
class Backoff:
    """Reconnection delays: from ``first_s``, doubling up to ``most_s``; reset on success."""

    first_s: float = 0.5
    most_s: float = 8.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        self.delay_s = self.first_s

    def reset(self) -> None:
        self.delay_s = self.first_s

    def step(self) -> float:
        """The delay to wait now; the next one is twice as long, up to ``most_s``."""
        d = self.delay_s
        self.delay_s = min(2.0 * d, self.most_s)
        return d


async def run_live(url: str, vessel: Vessel | str, *, method: str = "kalman",
                   rate_hz: float = 10.0, duration_s: float | None = None,
                   on_estimate: Callable[[dict[str, Any]], None] | None = None,
                   backoff_s: tuple[float, float] = (0.5, 8.0),
                   access: Access | None = None, page: Any = None,
                   say: Callable[[str], None] = lambda _m: None) -> SignalState:
    """Runs until ``duration_s`` (or forever), reconnecting with back-off.

    ``method`` is one method, a comma-separated list or ``all``: the first is published on
    the main paths, the others each on its own branch (:func:`method_path`). ``access`` gets
    a token when the server wants one (the access-request flow); ``page`` (a
    :class:`windward.live_page.LivePage`) is given every published estimate; ``say`` receives
    one-line news (connected, lost, reconnecting), never a token.
    """
    import websockets

    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    names = resolve_methods(method, v)
    if not names:
        raise LiveError(f"method: {method!r} names no estimator; expected e.g. kalman")
    estimators = {m: streaming(v, method=m) for m in names}
    vjson = v.to_core_json()
    primary = names[0]
    state = SignalState()
    access = access or Access(url, role="live", say=say)
    stream = stream_url(url)
    t_start = time.monotonic()
    backoff = Backoff(*backoff_s)
    meta_sent = False
    first_stamp = math.nan
    antenna_said = False

    def done() -> bool:
        return duration_s is not None and time.monotonic() - t_start >= duration_s

    while not done():
        try:
            headers = await access.headers()
            async with websockets.connect(stream, open_timeout=5,
                                          additional_headers=headers) as ws:
                say(f"connected to {access.base}")
                backoff.reset()
                meta_sent = False  # a restarted server has forgotten the metadata
                await ws.send(json.dumps(SUBSCRIBE))
                next_publish = time.monotonic()
                last = None
                while not done():
                    try:
                        msg = await asyncio.wait_for(ws.recv(), timeout=1.0 / rate_hz)
                    except TimeoutError:
                        msg = None
                    now = time.monotonic()
                    if msg is not None:
                        paths = state.apply(msg, now)
                        if not antenna_said and antenna_due(state, paths):
                            antenna_said = True  # once: a word, not a nag
                            advice = antenna_advice(state, v)
                            if advice is not None:
                                say(advice)
                        # one estimator step per heading update: the boat's own sample clock,
                        # on the data's time (a replay may run faster than real time)
                        if not HEADING_PATHS & paths:
                            continue
                        stamp = state.heading_stamp_s
                        if not math.isfinite(stamp):
                            stamp = time.time()
                        if math.isnan(first_stamp):
                            first_stamp = stamp
                        t_data = stamp - first_stamp
                        sample, stale = sample_of(state, v, t_data, now)
                        ests = {m: e.update_core(sample) for m, e in estimators.items()}
                        last = (ests, stale, t_data, sample["heading_rad"], stamp)
                    elif last is not None:
                        # no data: say so (stale) without feeding the estimator
                        last = (last[0], True, *last[2:])
                    if last is None or now < next_publish:
                        continue
                    # on the rate's grid, so that jitter in the data does not halve the rate
                    next_publish = max(next_publish + 1.0 / rate_hz, now - 0.5 / rate_hz)
                    ests, stale, t_data, heading, stamp = last
                    e = ests[primary]
                    others = {m: o for m, o in ests.items() if m != primary}
                    suggested, saving = advice_of(vjson, e, heading)
                    await ws.send(json.dumps(delta_of(e, stale, with_meta=not meta_sent,
                                                      stamp_s=stamp, others=others,
                                                      saving_pct=saving,
                                                      suggested_rad=suggested)))
                    meta_sent = True
                    view = _view_of(e, stale, t_data, heading, primary, others, saving,
                                    suggested)
                    if page is not None:
                        page.publish(view)
                    if on_estimate is not None:
                        on_estimate({**e, "stale": stale, "time_s": t_data, "view": view})
        except (TimeoutError, OSError, websockets.WebSocketException) as e:
            if _rejected(e) and access.token() is not None:
                say(f"{access.base} refused windward's token ({_why(e)}); asking for access "
                    "again")
                access.forget_token()
                continue
            if done():
                break
            delay = backoff.step()
            say(f"lost {access.base}: {_why(e)}; reconnecting in {delay:.1f} s")
            if page is not None:
                page.publish({"status": "disconnected", "time_s": None})
            await asyncio.sleep(delay)
    return state


# a log's reference-sensor columns on the Signal K paths the reader takes them from
_REF_PATHS = {sig: (path, factor) for path, (sig, factor) in SIGNALK_PATHS.items()
              if sig.startswith("ref_")}
_GEARS = {1: "Forward", 0: "Neutral", -1: "Reverse"}


def deltas_of_log(log: Log, vessel: Vessel, origin: tuple[float, float] = (57.7, 11.9),
                  start_stamp_s: float = 1.7e9) -> list[tuple[float, dict[str, Any]]]:
    """A log as (time_s, delta) pairs, the way a boat's instruments would publish it, stamped
    ``start_stamp_s + time_s`` (Unix seconds). Only what the log has is published: a recorded
    or imported log may lack the throttle, or have engine revolutions only; NaN is left out.
    Reference sensors (``ref_*``) go out on their standard paths."""
    f = log.frame
    lat0, lon0 = origin
    cols = set(f.columns)

    def ok(r: dict[str, Any], c: str) -> bool:
        return c in r and r[c] is not None and math.isfinite(r[c])

    out = []
    for row in f.itertuples(index=False):
        r = row._asdict()
        vals: list[dict[str, Any]] = []
        if ok(r, "heading_deg"):
            vals.append({"path": "navigation.headingTrue", "value": math.radians(r["heading_deg"])})
        if ok(r, "lat_deg") and ok(r, "lon_deg"):
            vals.append({"path": "navigation.position", "value": {"latitude": r["lat_deg"],
                                                                  "longitude": r["lon_deg"]}})
        elif ok(r, "north_m") and ok(r, "east_m"):
            lat, lon = (float(x) for x in latlon_from_ned_deg(r["north_m"], r["east_m"],
                                                               lat0, lon0))
            vals.append({"path": "navigation.position", "value": {"latitude": lat,
                                                                  "longitude": lon}})
        if ok(r, "u_mps") and ok(r, "v_mps") and ok(r, "heading_deg"):
            sog, cog = (float(x) for x in sog_cog_from_body(r["u_mps"], r["v_mps"],
                                                            math.radians(r["heading_deg"])))
            vals += [{"path": "navigation.speedOverGround", "value": sog},
                     {"path": "navigation.courseOverGroundTrue", "value": cog}]
        if ok(r, "r_dps"):
            vals.append({"path": "navigation.rateOfTurn", "value": math.radians(r["r_dps"])})
        for t in vessel.thrusters:
            base, c = f"propulsion.{t.id}", f"{t.id}_"
            if ok(r, c + "throttle_pct"):
                vals.append({"path": f"{base}.throttle", "value": r[c + "throttle_pct"] / 100})
            if ok(r, c + "gear") and int(r[c + "gear"]) in _GEARS:
                vals.append({"path": f"{base}.transmission.gear",
                             "value": _GEARS[int(r[c + "gear"])]})
            rpm = c + ("shaft_rpm" if c + "shaft_rpm" in cols else "engine_rpm")
            if ok(r, rpm):
                vals.append({"path": f"{base}.revolutions", "value": r[rpm] / 60})
            for col in (c + "steering_deg", c + "azimuth_deg"):
                if ok(r, col):
                    vals.append({"path": f"{base}.drive.thrustAngle",
                                 "value": math.radians(r[col])})
        for col, (path, factor) in _REF_PATHS.items():
            if ok(r, col):
                value = r[col] / factor
                if path.endswith("angleApparent"):  # relative to the bow: -pi..pi
                    value = math.radians(signed_deg(math.degrees(value)))
                vals.append({"path": path, "value": value})
        if not vals:
            continue
        out.append((float(r["time_s"]), {"context": "vessels.self", "updates": [
            {"$source": "windward-replay", "timestamp": _stamp(start_stamp_s + r["time_s"]),
             "values": vals}]}))
    return out


async def replay(log: Log, vessel: Vessel | str, url: str, *, speed: float = 1.0,
                 backoff_s: tuple[float, float] = (0.5, 8.0), access: Access | None = None,
                 say: Callable[[str], None] = lambda _m: None) -> int:
    """Feeds a log into a Signal K server as deltas, in real time (``speed`` 1) or faster;
    returns how many were sent. The deltas are stamped from now on, at the log's pace (an
    accelerated replay's clock runs ahead of the wall clock)."""
    import websockets

    if not speed > 0:
        raise LiveError(f"speed: {speed} is not usable; expected a number > 0")
    v = vessel if isinstance(vessel, Vessel) else load_vessel(vessel)
    t_first = float(log.frame["time_s"].iloc[0]) if len(log) else 0.0
    items = deltas_of_log(log, v, start_stamp_s=time.time() - t_first)
    access = access or Access(url, role="replay", say=say)
    stream = stream_url(url)
    sent = 0
    t0 = time.monotonic()
    backoff = Backoff(*backoff_s)
    while sent < len(items):
        try:
            headers = await access.headers()
            async with websockets.connect(stream, open_timeout=5,
                                          additional_headers=headers) as ws:
                backoff.reset()
                while sent < len(items):
                    t, delta = items[sent]
                    wait = t0 + (t - t_first) / speed - time.monotonic()
                    if wait > 0:
                        await asyncio.sleep(wait)
                    await ws.send(json.dumps(delta))
                    sent += 1
        except (TimeoutError, OSError, websockets.WebSocketException) as e:
            if _rejected(e) and access.token() is not None:
                access.forget_token()
                continue
            delay = backoff.step()
            say(f"lost {access.base}: {_why(e)}; reconnecting in {delay:.1f} s")
            await asyncio.sleep(delay)
    return sent
