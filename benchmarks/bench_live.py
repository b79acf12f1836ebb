"""Live through a real Signal K server: latency and cost of ``windward live``.

Starts the pinned signalk-server on loopback (as the end-to-end tests do; needs
``scripts/install-test-deps``), feeds a simulated log with ``windward replay`` at ``--speed``
times real time, runs ``windward live --rate R`` beside it, and reads both the boat's heading
and windward's estimate back from the server as a third client. The latency of a published
estimate is the time from the server relaying the heading update it was computed from (same
timestamp) to the server relaying the estimate: windward's whole path, from its socket through
the estimator to its answer, plus the server's relay. Also: the live process's CPU time per
second of data, and the error of the last published estimate.

Run: ``python benchmarks/bench_live.py [--speed 1] [--duration 120] [--rate 10]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from signalk_server import SignalKServer  # noqa: E402

import windward as ww  # noqa: E402


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def watch(url: str, seen: list, stop: threading.Event) -> None:
    import websockets

    async with websockets.connect(url + "/signalk/v1/stream?subscribe=none") as ws:
        await ws.send(json.dumps({"context": "vessels.self", "subscribe": [
            {"path": "navigation.headingTrue", "policy": "instant"},
            {"path": "environment.windward.weatherFromTrue", "policy": "instant"},
            {"path": "environment.windward.weatherFromSigma", "policy": "instant"}]}))
        while not stop.is_set():
            try:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
            except TimeoutError:
                continue
            now = time.perf_counter()
            for up in msg.get("updates", []):
                for v in up.get("values", []):
                    seen.append((now, up.get("timestamp"), v["path"], v["value"]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=120.0, help="log length, s")
    ap.add_argument("--rate", type=float, default=10.0, help="live publishing rate, Hz")
    a = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="windward-bench-live-"))
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=a.duration))
    log.write(tmp / "log.parquet")
    truth = float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(
        log["true_weather_from_deg"].to_numpy()[-600:]))))) % 360)
    server = SignalKServer(tmp / "sk")
    server.start()
    cmd = [sys.executable, "-m", "windward.cli"]
    live = subprocess.Popen(cmd + ["live", "--signalk", server.url, "--vessel", "thesis-30ft",
                                   "--rate", str(a.rate), "--no-page", "--token-file",
                                   str(tmp / "t.json")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    seen: list = []
    stop = threading.Event()
    th = threading.Thread(target=lambda: asyncio.run(watch(server.url, seen, stop)))
    th.start()
    time.sleep(3.0)
    cpu0, t0 = cpu_s(live.pid), time.perf_counter()
    subprocess.run(cmd + ["replay", str(tmp / "log.parquet"), "--signalk", server.url,
                          "--vessel", "thesis-30ft", "--speed", str(a.speed), "--token-file",
                          str(tmp / "t.json")], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    cpu = cpu_s(live.pid) - cpu0
    time.sleep(1.0)
    live.send_signal(signal.SIGINT)
    live.wait(20)
    stop.set()
    th.join()
    server.stop()

    heading_at = {s: t for t, s, p, _ in seen if p == "navigation.headingTrue"}
    first_estimate_at: dict[str, float] = {}
    for t, s, p, _ in seen:  # an estimate re-sent while the data is stale keeps its stamp
        if p == "environment.windward.weatherFromTrue" and s in heading_at:
            first_estimate_at.setdefault(s, t)
    lat = np.array([t - heading_at[s] for s, t in first_estimate_at.items()]) * 1e3
    last = {p: v for _, _, p, v in seen}
    est = math.degrees(last["environment.windward.weatherFromTrue"]) % 360
    err = (est - truth + 180) % 360 - 180
    print(f"signalk-server 2.23.0 on loopback; log {a.duration:g} s at 10 Hz, replay x{a.speed:g}"
          f", live publishing at {a.rate:g} Hz (kalman)")
    print(f"estimates published and relayed: {lat.size} ({lat.size / wall:.1f} per s)")
    print(f"latency heading -> estimate, ms: median {np.median(lat):.1f}, "
          f"p95 {np.percentile(lat, 95):.1f}, max {lat.max():.1f}")
    print(f"windward live CPU: {cpu:.2f} s over {wall:.1f} s wall "
          f"({100 * cpu / wall:.1f} % of a core; {cpu / (a.duration) * 1e3:.1f} ms per s of data)")
    print(f"last estimate {est:.1f} deg +- "
          f"{math.degrees(last['environment.windward.weatherFromSigma']):.1f}, "
          f"truth {truth:.1f}, error {err:+.1f}")


if __name__ == "__main__":
    main()
