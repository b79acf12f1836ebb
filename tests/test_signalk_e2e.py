"""End to end against a real signalk-server (npm 2.23.0, tests/signalk), started by the tests
on loopback with mDNS, the update check and its other listeners off (tests/signalk_server.py).

A simulated log is fed into the server by ``windward replay``; ``windward live`` (the command,
as a separate process) subscribes, estimates and publishes back; the test reads what the
server holds and relays, as any other Signal K client would. Mid-run the server is killed and
started again on the same port.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from signalk_server import SignalKServer

import windward as ww

from conftest import chromium_path

websockets = pytest.importorskip("websockets")
VESSEL = "thesis-30ft"


def windward_cmd(*args: str, out: Path) -> subprocess.Popen:
    f = open(out, "w")  # noqa: SIM115 - the process owns it
    return subprocess.Popen([sys.executable, "-m", "windward.cli", *args], stdout=f,
                            stderr=subprocess.STDOUT, env=dict(os.environ, COLUMNS="120"))


def wait_for(pred, timeout_s: float, what: str, poll_s: float = 0.1):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = pred()
        if got:
            return got
        time.sleep(poll_s)
    raise AssertionError(f"timed out waiting for {what}")


class Watcher:
    """A Signal K client of the test's own: subscribes to windward's paths and records what
    the server relays, reconnecting when the server goes away."""

    def __init__(self, url: str, token: str | None = None) -> None:
        self.url, self.token = url, token
        self.seen: list[tuple[float, str, str, float | str]] = []  # (t, stamp, path, value)
        self.connects = 0
        self._stop = False

    async def run(self) -> None:
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        while not self._stop:
            try:
                async with websockets.connect(self.url + "/signalk/v1/stream?subscribe=none",
                                              additional_headers=headers,
                                              open_timeout=3) as ws:
                    self.connects += 1
                    await ws.send(json.dumps({"context": "vessels.self", "subscribe": [
                        {"path": "environment.windward.*", "policy": "instant"},
                        {"path": "navigation.windward.*", "policy": "instant"}]}))
                    while not self._stop:
                        try:
                            msg = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
                        except TimeoutError:
                            continue
                        for up in msg.get("updates", []):
                            for v in up.get("values", []):
                                self.record(up, v)
            except (OSError, TimeoutError, websockets.WebSocketException):
                await asyncio.sleep(0.3)

    def stop(self) -> None:
        self._stop = True

    def record(self, update: dict, value: dict) -> None:
        self.seen.append((time.monotonic(), update.get("timestamp"), value["path"],
                          value["value"]))


def in_thread(coro_fn):
    """Runs an asyncio client in a thread beside the test's synchronous steps."""
    import threading

    loop = asyncio.new_event_loop()
    t = threading.Thread(target=lambda: loop.run_until_complete(coro_fn()), daemon=True)
    t.start()
    return t


def circular_mean_deg(a) -> float:
    return float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(a))))) % 360)


@pytest.fixture
def sim_log(tmp_path):
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=160.0))
    path = tmp_path / "log.parquet"
    log.write(path)
    return log, path


def test_live_through_a_real_server_matches_the_truth_and_survives_a_restart(tmp_path, sim_log):
    log, log_path = sim_log
    truth = circular_mean_deg(log["true_weather_from_deg"].to_numpy()[-600:])
    server = SignalKServer(tmp_path / "sk")
    server.start()
    live_out, replay_out = tmp_path / "live.txt", tmp_path / "replay.txt"
    live = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--rate", "5",
                        "--method", "kalman,baseline",
                        "--duration", "120", "--page-port", "0", "--token-file",
                        str(tmp_path / "tokens.json"), out=live_out)
    watcher = Watcher(server.http.replace("http", "ws"))
    wt = in_thread(watcher.run)
    try:
        wait_for(lambda: "connected to" in live_out.read_text(), 30, "live to connect")
        replay = windward_cmd("replay", str(log_path), "--signalk", server.url, "--vessel",
                              VESSEL, "--speed", "8", out=replay_out)
        wait_for(lambda: watcher.seen, 30, "a first published estimate")
        page_url = re.search(r"live page at (\S+)", live_out.read_text()).group(1)
        from_page = _page_shows_estimates(page_url)
        time.sleep(3.0)

        # the boat's computer loses power; it is back a few seconds later on the same port
        server.kill()
        killed_at = time.monotonic()
        time.sleep(2.5)
        server.start()
        restarted_at = time.monotonic()

        assert replay.wait(90) == 0, replay_out.read_text()
        time.sleep(2.0)
        live.send_signal(signal.SIGINT)
        assert live.wait(20) == 0
    finally:
        watcher.stop()
        for p in ("live", "replay"):
            proc = locals().get(p)
            if proc is not None and proc.poll() is None:
                proc.kill()
        wt.join(5)
        api_value = server.api("GET", "/signalk/v1/api/vessels/self/environment/windward/"
                                      "weatherFromTrue")
        server.stop()

    text = live_out.read_text()
    assert "Traceback" not in text and "Traceback" not in replay_out.read_text()
    assert text.count("connected to") >= 2, text[-2000:]
    assert re.search(r"lost http://127\.0\.0\.1:\d+: .*; reconnecting in", text), text[-2000:]
    assert f"sent {len(log)} deltas" in replay_out.read_text()

    before = [p for t, _, p, _ in watcher.seen if t < killed_at]
    after = [p for t, _, p, _ in watcher.seen if t > restarted_at]
    assert "environment.windward.weatherFromTrue" in before, "published before the kill"
    assert "environment.windward.weatherFromTrue" in after, "and after the restart"
    assert watcher.connects >= 2
    # one published estimate = the values with one timestamp (the server relays them path by
    # path); once the replay has ended the inputs go stale, and the status says so
    estimates: dict[str, dict] = {}
    for _, stamp, p, v in watcher.seen:
        estimates.setdefault(stamp, {})[p] = v
    statuses = [e.get("environment.windward.status") for e in estimates.values()]
    assert statuses[-1] == "stale", statuses[-5:]
    final = [e for e in estimates.values() if e.get("environment.windward.status") == "ok"][-1]
    est = math.degrees(final["environment.windward.weatherFromTrue"]) % 360
    sigma = math.degrees(final["environment.windward.weatherFromSigma"])
    err = (est - truth + 180) % 360 - 180
    print(f"e2e: published {est:.1f} deg +- {sigma:.1f}, truth {truth:.1f}, error {err:+.1f}")
    assert sigma < 10.0 and abs(err) <= 3.0 * sigma, (est, truth, sigma)
    # the bow into the weather: where the model puts the force dead ahead, near where it comes
    # from on this boat facing the weather (the flow and the force differ more obliquely)
    bow = final["navigation.windward.bowIntoWeatherHeadingTrue"]
    assert abs(math.degrees(math.remainder(
        bow - final["environment.windward.weatherFromTrue"], 2 * math.pi))) < 10.0
    # the second method on its own branch, within its own bounds too
    b = "environment.windward.methods.baseline"
    est_b = math.degrees(final[f"{b}.weatherFromTrue"]) % 360
    sigma_b = math.degrees(final[f"{b}.weatherFromSigma"])
    assert abs((est_b - truth + 180) % 360 - 180) <= 3.0 * sigma_b, (est_b, truth, sigma_b)
    # the server holds the estimate with the metadata windward sent (again, after the restart)
    status, body = api_value
    assert status == 200, body
    assert body["meta"]["units"] == "rad" and "comes from" in body["meta"]["description"]
    assert from_page[0] != from_page[1]


def _page_shows_estimates(url: str) -> tuple[str, str]:
    """The live page of the running ``windward live`` in headless Chromium: the rose is
    drawn, the weather arrow placed, and the page follows new estimates (their data time)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(),
                                    args=["--no-sandbox", "--disable-gpu",
                                          "--disable-dev-shm-usage"])
        page = browser.new_page()
        page.goto(url)
        page.wait_for_function("document.getElementById('weather').dataset.fromDeg !== ''")
        assert page.locator("#ticks line").count() == 36
        t_first = page.text_content("#readout-time")
        page.wait_for_function(f"document.getElementById('readout-time').textContent !== "
                               f"{json.dumps(t_first)}", timeout=10_000)
        t_second = page.text_content("#readout-time")
        browser.close()
    return t_first, t_second


def _pending(server: SignalKServer, admin: str) -> list[dict]:
    status, body = server.api("GET", "/skServer/security/access/requests", token=admin)
    assert status == 200, body
    return body


def _decide(server: SignalKServer, admin: str, request: dict, decision: str) -> None:
    status, body = server.api("PUT", f"/skServer/security/access/requests/"
                                     f"{request['accessIdentifier']}/{decision}",
                              {"permissions": "readwrite", "expiration": "1d"}, token=admin)
    assert status == 200, (status, body)


def test_with_security_on_live_asks_for_access_and_never_shows_its_token(tmp_path, sim_log):
    log, log_path = sim_log
    server = SignalKServer(tmp_path / "sk", security=True)
    server.start()
    tokens = tmp_path / "tokens.json"
    outs = [tmp_path / f"{n}.txt" for n in ("live", "replay", "live2", "denied")]
    procs: list[subprocess.Popen] = []
    try:
        admin = server.admin_token()
        live = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--rate", "5",
                            "--duration", "60", "--no-page", "--token-file", str(tokens),
                            out=outs[0])
        procs.append(live)
        req = wait_for(lambda: _pending(server, admin), 30, "windward's access request")[0]
        assert "windward" in req["accessDescription"] and req["permissions"] == "readwrite"
        wait_for(lambda: "access requested" in outs[0].read_text(), 10, "live to say so")
        _decide(server, admin, req, "approved")
        wait_for(lambda: "connected to" in outs[0].read_text(), 20, "live to connect")

        # the replay asks for its own access (it writes the boat's data)
        replay = windward_cmd("replay", str(log_path), "--signalk", server.url, "--vessel",
                              VESSEL, "--speed", "20", "--token-file", str(tokens), out=outs[1])
        procs.append(replay)
        req = wait_for(lambda: _pending(server, admin), 30, "the replay's access request")[0]
        _decide(server, admin, req, "approved")
        assert replay.wait(60) == 0, outs[1].read_text()

        watcher = Watcher(server.http.replace("http", "ws"), token=admin)
        wt = in_thread(watcher.run)
        # the estimate is on the server, which lets only a token holder read it
        status, body = wait_for(lambda: (r := server.api(
            "GET", "/signalk/v1/api/vessels/self/environment/windward/weatherFromTrue",
            token=admin))[0] == 200 and r, 20, "the published estimate")
        assert 0.0 <= body["value"] < 2 * math.pi
        assert server.api("GET", "/signalk/v1/api/vessels/self/environment/windward/"
                                 "weatherFromTrue")[0] == 401
        live.send_signal(signal.SIGINT)
        assert live.wait(20) == 0

        # a second run keeps the token: no new request, straight to work
        live2 = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--duration",
                             "3", "--no-page", "--token-file", str(tokens), out=outs[2])
        procs.append(live2)
        assert live2.wait(30) == 0, outs[2].read_text()
        assert "access requested" not in outs[2].read_text()
        assert "connected to" in outs[2].read_text()
        assert not _pending(server, admin)

        # a token the server does not know (revoked, or from another server) is dropped and
        # access asked for again; a denied request ends the run with one line and exit code 2
        from windward.signalk import TokenStore

        TokenStore(tmp_path / "other.json").put(server.http, "live", {
            "client_id": "0badc0de-0000-4000-8000-000000000000",
            "token": "eyJhbGciOiJIUzI1NiJ9.eyJkZXZpY2UiOiJ4In0.c2lnbmF0dXJl"})
        denied = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--no-page",
                              "--token-file", str(tmp_path / "other.json"), out=outs[3])
        procs.append(denied)
        req = wait_for(lambda: _pending(server, admin), 30, "a third access request")[0]
        _decide(server, admin, req, "denied")
        assert denied.wait(30) == 2
        watcher.stop()
        wt.join(5)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        server.stop()

    stored = json.loads(tokens.read_text())
    secrets = [e["token"] for e in stored.values()]
    assert len(secrets) == 2 and all(len(t) > 20 for t in secrets)
    assert (tokens.stat().st_mode & 0o777) == 0o600
    for out in outs:
        text = out.read_text()
        assert "Traceback" not in text, text
        assert not any(t in text for t in secrets + [admin]), f"a token in {out.name}"
    assert "refused windward's token (the server answered HTTP 401)" in outs[3].read_text()
    last = outs[3].read_text().strip().splitlines()[-1]
    assert last.startswith("error: signalk: access request to") and "denied" in last, last
