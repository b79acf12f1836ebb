"""Live estimation over a Signal K stream, against an in-process stand-in of the server.

The stand-in fans every delta out to the other connected clients, as a Signal K server does
for its stream; it runs on loopback in the test. (The end-to-end test against a real
signalk-server is the next part of the issue.)
"""

from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest

import windward as ww
from windward.live import SignalState, delta_of, replay, run_live, sample_of

websockets = pytest.importorskip("websockets")


class Hub:
    """Relays each client's messages to every other client; records what it relays."""

    def __init__(self) -> None:
        self.clients: set = set()
        self.seen: list[str] = []
        self.server = None
        self.port = 0

    async def handler(self, ws) -> None:
        self.clients.add(ws)
        try:
            async for msg in ws:
                self.seen.append(msg)
                for c in list(self.clients):
                    if c is not ws:
                        try:
                            await c.send(msg)
                        except websockets.ConnectionClosed:
                            pass
        finally:
            self.clients.discard(ws)

    async def start(self, port: int = 0) -> None:
        self.server = await websockets.serve(self.handler, "127.0.0.1", port)
        self.port = self.server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        self.server.close()
        for c in list(self.clients):
            await c.close()
        await self.server.wait_closed()


def test_state_counts_bad_deltas_and_keeps_going():
    st = SignalState()
    assert st.apply('{"updates": [{"values": [{"path": "navigation.headingTrue", '
                    '"value": 1.0}]}]}', 0.0) == {"navigation.headingTrue"}
    assert st.apply("{broken", 0.1) == set()
    assert st.apply('{"updates": 5}', 0.2) == set()
    assert st.bad_messages == 2
    assert st.get("navigation.headingTrue", 0.3, stale_s=3.0) == 1.0
    assert st.get("navigation.headingTrue", 10.0, stale_s=3.0) is None  # stale


def test_missing_helm_signals_mark_the_sample_stale():
    st = SignalState()
    st.apply(json.dumps({"updates": [{"values": [
        {"path": "navigation.headingTrue", "value": 0.5},
        {"path": "navigation.speedOverGround", "value": 0.0}]}]}), 0.0)
    s, stale = sample_of(st, ww.load_vessel("thesis-30ft"), 0.0, 0.0)
    assert stale and math.isnan(s["throttle"][0])
    d = delta_of({"weather_from_rad": 1.0, "sigma_rad": 0.1, "force_n": 100.0, "status": 1},
                 stale, with_meta=True)
    vals = {v["path"]: v["value"] for v in d["updates"][0]["values"]}
    assert vals["environment.windward.status"] == "stale"
    meta = {m["path"]: m["value"] for m in d["updates"][0]["meta"]}
    assert meta["environment.windward.weatherFromTrue"]["units"] == "rad"
    assert "comes from" in meta["environment.windward.weatherFromTrue"]["description"]


def test_a_fresh_fix_without_speed_over_ground_is_not_stale():
    # a receiver that sends positions and no SOG or COG: the Kalman filters learn the
    # motion from the fixes (tests/test_fixes_only.py), so the sample is fed, not stale
    st = SignalState()
    helm = [{"path": f"propulsion.{t}.{k}", "value": v} for t in ("port", "stbd")
            for k, v in (("throttle", 0.1), ("transmission.gear", "Forward"))]
    helm.append({"path": "steering.rudderAngle", "value": 0.0})
    st.apply(json.dumps({"updates": [{"values": [
        {"path": "navigation.headingTrue", "value": 0.5},
        {"path": "navigation.position", "value": {"latitude": 57.7, "longitude": 11.9}},
        *helm]}]}), 0.0)
    vessel = ww.load_vessel("thesis-30ft")
    s, stale = sample_of(st, vessel, 0.0, 0.0)
    assert not stale and math.isnan(s["u_mps"]) and s["north_m"] == 0.0
    # with neither a fix nor a velocity the motion is unknown: stale
    later = SignalState()
    later.apply(json.dumps({"updates": [{"values": [
        {"path": "navigation.headingTrue", "value": 0.5}, *helm]}]}), 0.0)
    assert sample_of(later, vessel, 0.0, 0.0)[1]


def test_further_methods_publish_on_their_own_branches_with_metadata():
    from windward.live import method_path

    assert method_path("passive-observer") == "environment.windward.methods.passiveObserver"
    e = {"weather_from_rad": 1.0, "sigma_rad": 0.1, "force_n": 100.0, "status": 1}
    o = {"weather_from_rad": 1.2, "sigma_rad": 0.2, "force_n": 90.0, "status": 0}
    d = delta_of(e, False, with_meta=True, others={"baseline": o})
    vals = {v["path"]: v["value"] for v in d["updates"][0]["values"]}
    assert vals["environment.windward.weatherFromTrue"] == 1.0
    assert vals["environment.windward.methods.baseline.weatherFromTrue"] == 1.2
    assert vals["environment.windward.methods.baseline.status"] == "converging"
    meta = {m["path"]: m["value"] for m in d["updates"][0]["meta"]}
    assert meta["environment.windward.methods.baseline.weatherFromSigma"]["units"] == "rad"


def test_replay_feeds_every_sample_through_a_server_restart():
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=60.0))

    async def main() -> tuple[int, int]:
        hub = Hub()
        await hub.start()
        port = hub.port
        feeder = asyncio.create_task(replay(log, "thesis-30ft", f"ws://127.0.0.1:{port}",
                                            speed=20.0, backoff_s=(0.1, 0.5)))
        await asyncio.sleep(1.0)
        await hub.stop()
        await asyncio.sleep(0.5)
        hub2 = Hub()
        await hub2.start(port)
        sent = await feeder
        await hub2.stop()
        return sent, len(hub.seen) + len(hub2.seen)

    sent, seen = asyncio.run(main())
    assert sent == len(log)
    assert seen >= len(log) - 2  # at most the message in flight at the break is lost


def test_live_estimate_matches_the_truth_and_survives_a_server_restart():
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=150.0))
    vessel = ww.load_vessel("thesis-30ft")
    from windward.live import deltas_of_log

    items = deltas_of_log(log, vessel)
    truth = float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(
        log["true_weather_from_deg"].to_numpy()[-600:]))))) % 360)
    got: list[dict] = []

    async def main() -> list[str]:
        hub = Hub()
        await hub.start()
        port = hub.port
        live = asyncio.create_task(run_live(f"ws://127.0.0.1:{port}", vessel, duration_s=12.0,
                                            on_estimate=got.append, backoff_s=(0.1, 0.5)))
        while not hub.clients:
            await asyncio.sleep(0.05)
        current = hub
        for k, (_, delta) in enumerate(items):
            if k == 600:  # the server goes away and comes back on the same port
                await hub.stop()
                await asyncio.sleep(0.5)
                current = Hub()
                await current.start(port)
                while not current.clients:
                    await asyncio.sleep(0.05)
            if k % 200 == 100:
                for c in list(current.clients):
                    await c.send("{not a delta")  # must be skipped, not fatal
            for c in list(current.clients):
                await c.send(json.dumps(delta))
            await asyncio.sleep(0.004)
        await asyncio.sleep(0.5)
        await live
        published = hub.seen + current.seen
        await current.stop()
        return published

    published = asyncio.run(main())
    assert any("weatherFromTrue" in m and '"meta"' in m for m in published)
    late = [g for g in got if g["time_s"] > 110 and not g["stale"]]
    assert late, [round(g["time_s"]) for g in got][-5:]
    est = float(np.degrees(late[-1]["weather_from_rad"]) % 360)
    sigma = float(np.degrees(late[-1]["sigma_rad"]))
    err = (est - truth + 180) % 360 - 180
    assert abs(err) < max(3 * sigma, 5.0), (est, truth, sigma)
    # advice only: every path live published is windward's own, none an actuator reads
    paths = {v["path"] for m in published if m.startswith("{") and "windward" in m
             for u in json.loads(m).get("updates", []) if u.get("$source") == "windward"
             for v in u.get("values", [])}
    assert paths and all(p.startswith(("environment.windward.", "navigation.windward."))
                         for p in paths), paths


def test_replay_of_an_imported_real_log_round_trips_through_the_signalk_reader(tmp_path):
    # a recorded log (the yacht's NMEA 2000 sample) has engine revolutions and a rudder but
    # no throttle: the replay publishes what it has, and reading its deltas back gives the log
    from windward.live import deltas_of_log
    from windward.readers import import_log

    log, _ = import_log("tests/data/susteranna-actisense-serial-head.raw", thrusters=("port",))
    items = deltas_of_log(log, ww.load_vessel("thesis-30ft"))
    (tmp_path / "d.jsonl").write_text("\n".join(json.dumps(d) for _, d in items))
    back, rep = import_log(tmp_path / "d.jsonl", thrusters=("port",))
    assert rep.used == len(items) and not rep.skipped
    paths = {v["path"] for _, d in items for v in d["updates"][0]["values"]}
    assert "propulsion.port.throttle" not in paths and "propulsion.port.revolutions" in paths
    for col in ("heading_deg", "north_m", "u_mps", "v_mps", "port_shaft_rpm",
                "port_steering_deg", "ref_wind_from_deg", "ref_wind_apparent_angle_deg"):
        a, b = log[col].to_numpy(), back[col].to_numpy()
        both = np.isfinite(a) & np.isfinite(b)
        assert both.sum() >= len(a) - 1, col
        diff = (a[both] - b[both] + 180.0) % 360.0 - 180.0 if col.endswith("deg") else \
            a[both] - b[both]
        assert np.abs(diff).max() < 1e-6, col


def test_the_thrust_saving_is_published_as_a_ratio_only_when_ok_and_fresh():
    e = {"weather_from_rad": 1.0, "sigma_rad": 0.1, "force_n": 100.0, "status": 1}
    d = delta_of(e, False, with_meta=True, saving_pct=62.0)
    vals = {v["path"]: v["value"] for v in d["updates"][0]["values"]}
    assert vals["navigation.windward.thrustSaving"] == pytest.approx(0.62)
    meta = {m["path"]: m["value"] for m in d["updates"][0]["meta"]}
    assert meta["navigation.windward.thrustSaving"]["units"] == "ratio"
    for stale, saving in ((True, 62.0), (False, float("nan")), (False, None)):
        d = delta_of(e, stale, with_meta=False, saving_pct=saving)
        assert "navigation.windward.thrustSaving" not in {
            v["path"] for v in d["updates"][0]["values"]}


def test_the_bow_heading_published_is_the_advisors_and_goes_with_a_fresh_ok_estimate():
    # weather 60 deg off the thesis boat's bow: the advisor's heading (into the flow the
    # vessel's model finds) is not the force's direction, and it is what live publishes
    from windward.live import advice_of

    vjson = ww.load_vessel("thesis-30ft").to_core_json()
    e = {"weather_from_rad": math.radians(85.0), "sigma_rad": 0.1, "force_n": 300.0,
         "status": 1}
    heading = math.radians(25.0)
    suggested, saving = advice_of(vjson, e, heading)
    off = math.degrees(math.remainder(suggested - e["weather_from_rad"], 2 * math.pi))
    assert -40.0 < off < -3.0, off  # the flow comes from nearer the bow than the force
    assert 0.0 < saving < 100.0
    bow = "navigation.windward.bowIntoWeatherHeadingTrue"
    d = delta_of(e, False, with_meta=True, saving_pct=saving, suggested_rad=suggested)
    assert {v["path"]: v["value"] for v in d["updates"][0]["values"]}[bow] == suggested
    assert "dead ahead" in {m["path"]: m["value"] for m in d["updates"][0]["meta"]}[bow][
        "description"]
    for stale, s in ((True, suggested), (False, float("nan")), (False, None)):
        d = delta_of(e, stale, with_meta=False, saving_pct=saving, suggested_rad=s)
        assert bow not in {v["path"] for v in d["updates"][0]["values"]}
    e["status"] = 2  # not ok: no advice at all
    assert all(math.isnan(x) for x in advice_of(vjson, e, heading))


def _with_antenna(from_bow=None, from_center=None) -> SignalState:
    st = SignalState()
    values = [{"path": p, "value": x} for p, x in (("sensors.gps.fromBow", from_bow),
                                                    ("sensors.gps.fromCenter", from_center))
              if x is not None]
    st.apply(json.dumps({"updates": [{"values": values}]}), 0.0)
    return st


def test_the_servers_antenna_place_is_advice_when_the_vessel_file_disagrees():
    from windward.live import antenna_advice

    at_origin = ww.load_vessel("thesis-30ft")
    d = at_origin.model_dump(mode="python")
    told = ww.load_vessel({**d, "gnss_antenna_m": [2.5, -0.5]})  # 0.5 m to port
    # the server knows the antenna, the file leaves it at the origin: say so, naming both
    msg = antenna_advice(_with_antenna(2.0, 0.5), at_origin)
    assert msg and "2 m from the bow" in msg and "0.5 m to port" in msg
    assert "gnss_antenna_m is [0, 0]" in msg and "\n" not in msg
    # the file agrees across the beam (Signal K's fromCenter is positive to port): silence
    assert antenna_advice(_with_antenna(2.0, 0.5), told) is None
    # it does not: the difference named
    msg = antenna_advice(_with_antenna(2.0, -1.0), told)
    assert msg and "1.5 m across the beam" in msg
    # nothing from the server, or an antenna on the centre line with no distance from the
    # bow, when the file is at the origin: nothing to say
    assert antenna_advice(SignalState(), at_origin) is None
    assert antenna_advice(_with_antenna(None, 0.0), at_origin) is None
    assert antenna_advice(_with_antenna("aft", None), at_origin) is None  # not a number


def test_live_says_once_where_the_server_puts_the_antenna():
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=10.0))
    vessel = ww.load_vessel("thesis-30ft")
    from windward.live import deltas_of_log

    items = deltas_of_log(log, vessel)
    said: list[str] = []

    async def main() -> None:
        hub = Hub()
        await hub.start()
        live = asyncio.create_task(run_live(f"ws://127.0.0.1:{hub.port}", vessel,
                                            duration_s=3.0, say=said.append,
                                            backoff_s=(0.1, 0.5)))
        while not hub.clients:
            await asyncio.sleep(0.05)
        gps = {"updates": [{"values": [{"path": "sensors.gps.fromBow", "value": 3.0},
                                       {"path": "sensors.gps.fromCenter", "value": -0.4}]}]}
        for k, (_, delta) in enumerate(items[:100]):
            if k in (5, 50):  # the server's settings, sent twice
                for c in list(hub.clients):
                    await c.send(json.dumps(gps))
            for c in list(hub.clients):
                await c.send(json.dumps(delta))
            await asyncio.sleep(0.004)
        await live
        await hub.stop()

    asyncio.run(main())
    antenna = [m for m in said if "GNSS antenna" in m]
    assert len(antenna) == 1, said
    assert "3 m from the bow, 0.4 m to starboard" in antenna[0]
