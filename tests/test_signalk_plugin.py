"""The Signal K plugin (issue 15, part 3): plugins/signalk with its native addon over the Rust
core (crates/windward-node), installed into the pinned real signalk-server's plugin folder
and configured the way the server's plugin settings page saves it, runs inside the server.
A simulated log goes in through ``windward replay``; ``windward live`` runs beside it on the
same server; the test reads what the server relays from each, by source, and finds the two
equal sample for sample (they step on the same heading updates), with the same metadata."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from signalk_server import SignalKServer
from test_signalk_e2e import Watcher, in_thread, wait_for, windward_cmd

import windward as ww

websockets = pytest.importorskip("websockets")
ROOT = Path(__file__).resolve().parents[1]
VESSEL = "thesis-30ft"
pytestmark = pytest.mark.skipif(shutil.which("cargo") is None or shutil.which("node") is None,
                                reason="needs cargo and node")


def _addon() -> Path:
    subprocess.run(["cargo", "build", "-q", "--release", "-p", "windward-node"], cwd=ROOT,
                   check=True)
    meta = json.loads(subprocess.run(["cargo", "metadata", "--format-version", "1",
                                      "--no-deps"], cwd=ROOT, capture_output=True,
                                     text=True, check=True).stdout)
    return Path(meta["target_directory"]) / "release" / "libwindward_node.so"


def install_plugin(config_dir: Path, configuration: dict) -> Path:
    """The plugin into the server's plugin folder (<config>/node_modules, where the app store
    puts it), with its addon, and its settings as the plugin settings page saves them."""
    dest = config_dir / "node_modules" / "signalk-windward"
    shutil.copytree(ROOT / "plugins" / "signalk", dest,
                    ignore=shutil.ignore_patterns("node_modules", "windward.node"))
    shutil.copy(_addon(), dest / "windward.node")
    data = config_dir / "plugin-config-data"
    data.mkdir(parents=True, exist_ok=True)
    (data / "windward.json").write_text(json.dumps({"enabled": True,
                                                    "configuration": configuration}))
    return dest


class SourceWatcher(Watcher):
    """A :class:`Watcher` that records each value with its update's source:
    (source, stamp, path, value)."""

    def record(self, update: dict, value: dict) -> None:
        src = update.get("$source") or (update.get("source") or {}).get("label")
        self.seen.append((src, update.get("timestamp"), value["path"], value["value"]))

    def by_stamp(self, source: str) -> dict[str, dict[str, object]]:
        """Per data time, the first value of each path: the estimate as published when its
        sample came (a publisher republishes its last estimate as stale between samples
        when its rate is above the data's)."""
        out: dict[str, dict[str, object]] = {}
        for src, stamp, p, v in self.seen:
            if src == source:
                out.setdefault(stamp, {}).setdefault(p, v)
        return out


def test_the_plugin_in_the_server_publishes_what_windward_live_publishes(tmp_path):
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=90.0))
    log_path = tmp_path / "log.parquet"
    log.write(log_path)
    vessel = tmp_path / "vessel.json"
    vessel.write_text(ww.load_vessel(VESSEL).to_core_json())
    config = tmp_path / "sk"
    server = SignalKServer(config)  # writes the settings; the plugin goes in beside them
    install_plugin(config, {"vessel": str(vessel), "method": "kalman",
                            "otherMethods": ["baseline"], "rateHz": 50,
                            "source": "windward-plugin"})
    server.start()
    live_out, replay_out = tmp_path / "live.txt", tmp_path / "replay.txt"
    watcher = SourceWatcher(server.http.replace("http", "ws"))
    wt = in_thread(watcher.run)
    live = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--rate", "50",
                        "--method", "kalman,baseline", "--no-page", "--duration", "60",
                        "--token-file", str(tmp_path / "tokens.json"), out=live_out)
    try:
        wait_for(lambda: "connected to" in live_out.read_text(), 30, "live to connect")
        replay = windward_cmd("replay", str(log_path), "--signalk", server.url, "--vessel",
                              VESSEL, "--speed", "3", out=replay_out)
        assert replay.wait(90) == 0, replay_out.read_text()
        time.sleep(1.5)
        status, plugins = server.api("GET", "/skServer/plugins")
        api_value = server.api("GET", "/signalk/v1/api/vessels/self/environment/windward/"
                                      "weatherFromSigma")
    finally:
        watcher.stop()
        if live.poll() is None:
            live.kill()
        wt.join(5)
        server.stop()
    assert "Traceback" not in live_out.read_text()
    problems = [ln for ln in server.log_tail(200000).splitlines()
                if "windward" in ln and ("rror" in ln or "missing" in ln)]
    assert not problems, problems
    ours = [p for p in plugins if p.get("id") == "windward"] if status == 200 else []
    assert ours and ours[0]["data"]["enabled"], plugins
    # the settings page's form: the plugin's JSON schema
    assert {"vessel", "method", "otherMethods", "rateHz", "publishAdvice", "weatherBranch",
            "adviceBranch"} <= set(
        ours[0]["schema"]["properties"]), ours[0]["schema"]
    assert api_value[0] == 200 and api_value[1]["meta"]["units"] == "rad", api_value

    plugin, cli = watcher.by_stamp("windward-plugin"), watcher.by_stamp("windward")
    assert len(plugin) > 0.5 * len(log) and len(cli) > 0.5 * len(log), (len(plugin), len(cli))
    common = sorted(set(plugin) & set(cli))
    # both step on every heading update and publish at 50 Hz, above the log's 10 Hz: nearly
    # every sample is published by both, stamped with the data's time
    assert len(common) > 0.9 * min(len(plugin), len(cli)), (len(common), len(plugin), len(cli))
    diffs, statuses, compared = [], 0, 0
    for stamp in common:
        a, b = plugin[stamp], cli[stamp]
        for path in ("environment.windward.weatherFromTrue",
                     "environment.windward.weatherFromSigma",
                     "environment.windward.weatherForce",
                     "environment.windward.methods.baseline.weatherFromTrue"):
            if path in a or path in b:
                assert path in a and path in b, (stamp, path)
                d = float(a[path]) - float(b[path])
                if path.endswith("weatherFromTrue"):
                    d = math.remainder(d, 2 * math.pi)
                diffs.append(abs(d) / max(1.0, abs(float(b[path]))))
        sa, sb = a.get("environment.windward.status"), b.get("environment.windward.status")
        if "stale" not in (sa, sb):  # stale: a publisher's own timing between samples
            compared += 1
            statuses += sa == sb
        if "stale" in (sa, sb):
            continue  # the advice goes only with a fresh estimate: each publisher's timing
        saving = "navigation.windward.thrustSaving"
        assert (saving in a) == (saving in b), (stamp, sa, sb)
        if saving in b:
            assert a[saving] == pytest.approx(b[saving], abs=1e-9)
        bow = "navigation.windward.bowIntoWeatherHeadingTrue"
        assert (bow in a) == (bow in b), (stamp, sa, sb)
        if bow in b:  # the advisor's heading, the same in both
            assert abs(math.remainder(float(a[bow]) - float(b[bow]), 2 * math.pi)) < 1e-6
    # the same core on the same samples: equal but for the last bits of the trigonometry
    # (V8 and numpy) in the position and velocity the bridge derives
    assert np.max(diffs) < 1e-6, np.max(diffs)
    assert compared > 0.5 * len(common) and statuses == compared, (statuses, compared)
    ok = [plugin[s] for s in common if plugin[s].get("environment.windward.status") == "ok"]
    assert ok, "the plugin reached ok"


def test_a_bad_vessel_file_is_the_plugins_error_and_the_server_runs_on(tmp_path):
    config = tmp_path / "sk"
    server = SignalKServer(config)
    install_plugin(config, {"vessel": str(tmp_path / "nowhere.json"), "method": "kalman"})
    server.start()
    try:
        def status():
            code, plugins = server.api("GET", "/skServer/plugins")
            return next((p for p in plugins if p.get("id") == "windward"), None) if code == 200 \
                else None
        ours = wait_for(status, 20, "the plugin's entry")
        code, _ = server.api("GET", "/signalk/v1/api/vessels/self")
        assert code == 200  # the server is still serving
        deadline = time.monotonic() + 10
        while "nowhere.json" not in json.dumps(ours) and time.monotonic() < deadline:
            time.sleep(0.2)
            ours = status()
        assert "nowhere.json" in json.dumps(ours) or "nowhere.json" in server.log_tail(), ours
    finally:
        server.stop()


def test_the_servers_antenna_setting_reaches_the_plugin_and_windward_live(tmp_path):
    # the server's vessel settings (baseDeltas.json, as its settings page writes them) put the
    # GNSS antenna 2 m from the bow and 0.5 m to port; the vessel file leaves it at [0, 0]:
    # the plugin says so in the server's log, windward live on its output
    vessel = tmp_path / "vessel.json"
    vessel.write_text(ww.load_vessel(VESSEL).to_core_json())
    config = tmp_path / "sk"
    server = SignalKServer(config)
    (config / "baseDeltas.json").write_text(json.dumps([{
        "context": "vessels.self", "updates": [{"values": [
            {"path": "sensors.gps.fromBow", "value": 2.0},
            {"path": "sensors.gps.fromCenter", "value": 0.5}]}]}]))
    install_plugin(config, {"vessel": str(vessel), "method": "kalman"})
    server.start()
    live_out = tmp_path / "live.txt"
    live = windward_cmd("live", "--signalk", server.url, "--vessel", VESSEL, "--no-page",
                        "--duration", "8", "--token-file", str(tmp_path / "tokens.json"),
                        out=live_out)
    try:
        wait_for(lambda: "GNSS antenna" in server.log_tail(200000) or None, 20,
                 "the plugin's word on the antenna")
        wait_for(lambda: "GNSS antenna" in live_out.read_text() or None, 20,
                 "live's word on the antenna")
        assert live.wait(30) == 0, live_out.read_text()
        log = server.log_tail(200000)
    finally:
        if live.poll() is None:
            live.kill()
        server.stop()
    line = "2 m from the bow, 0.5 m to port"
    plugin_said = [ln for ln in log.splitlines() if "GNSS antenna" in ln]
    assert len(plugin_said) == 1 and line in plugin_said[0], plugin_said
    said = [ln for ln in live_out.read_text().splitlines() if "GNSS antenna" in ln]
    assert len(said) == 1 and line in said[0], live_out.read_text()


def test_the_branches_setting_moves_every_published_path_and_its_metadata():
    script = """
    const l = require(process.argv[1]);
    const e = {weatherFromRad: 1, sigmaRad: 0.1, forceN: 100, status: 1, suggestedHeadingRad: 1.1};
    const b = {weather: 'environment.boat.weather', advice: 'navigation.boat.advice'};
    const d = l.deltaOf(e, false, true, 1.7e9, {baseline: e}, 20, 'w', true, b);
    const live = l.deltaOf(e, false, true, 1.7e9, {baseline: e}, 20, 'w');
    process.stdout.write(JSON.stringify({moved: d.updates[0], live: live.updates[0]}));
    """
    p = subprocess.run(["node", "-e", script, str(ROOT / "plugins/signalk/lib/live.js")],
                       capture_output=True, text=True, check=True)
    out = json.loads(p.stdout)
    moved = [v["path"] for v in out["moved"]["values"]] + [m["path"] for m in
                                                          out["moved"]["meta"]]
    live = [v["path"] for v in out["live"]["values"]] + [m["path"] for m in out["live"]["meta"]]
    assert len(moved) == len(live)
    for a, b in zip(moved, live, strict=True):
        assert a == b.replace("environment.windward", "environment.boat.weather").replace(
            "navigation.windward", "navigation.boat.advice"), (a, b)
    assert not any("windward" in p for p in moved)


def test_the_plugin_feeds_a_fresh_fix_without_speed_over_ground_as_live_py_does():
    # the plugin's sample rule is live.py's (tests/test_live.py): a fix and no SOG is fed,
    # neither a fix nor a SOG is stale
    script = """
    const l = require(process.argv[1]);
    const helm = [];
    for (const t of ['port', 'stbd']) {
      helm.push({path: `propulsion.${t}.throttle`, value: 0.1});
      helm.push({path: `propulsion.${t}.transmission.gear`, value: 'Forward'});
    }
    helm.push({path: 'steering.rudderAngle', value: 0.0});
    const th = [{id: 'port', usesThrottle: true, turns: true},
                {id: 'stbd', usesThrottle: true, turns: true}];
    const fix = new l.SignalState();
    fix.apply({updates: [{values: [{path: 'navigation.headingTrue', value: 0.5},
      {path: 'navigation.position', value: {latitude: 57.7, longitude: 11.9}}, ...helm]}]}, 0);
    const none = new l.SignalState();
    none.apply({updates: [{values: [{path: 'navigation.headingTrue', value: 0.5}, ...helm]}]}, 0);
    const [s, stale] = l.sampleOf(fix, th, 0, 0);
    process.stdout.write(JSON.stringify({stale, north: s.northM, u: String(s.uMps),
                                         none: l.sampleOf(none, th, 0, 0)[1]}));
    """
    p = subprocess.run(["node", "-e", script, str(ROOT / "plugins/signalk/lib/live.js")],
                       capture_output=True, text=True, check=True)
    out = json.loads(p.stdout)
    assert out == {"stale": False, "north": 0.0, "u": "NaN", "none": True}, out


def test_the_plugin_gives_the_antenna_advice_live_py_gives_word_for_word():
    # the server's sensors.gps.fromBow / fromCenter against the vessel's gnss_antenna_m: the
    # same line (or none) from the plugin's lib as from windward.live.antenna_advice
    import windward as ww
    from windward.live import SignalState, antenna_advice

    cases = [(2.0, 0.5, [0.0, 0.0]), (2.0, 0.5, [2.5, -0.5]), (2.0, -1.0, [2.5, -0.5]),
             (None, 0.0, [0.0, 0.0]), (3.25, None, [0.0, 0.0]), (None, None, [1.0, 0.0]),
             ("aft", -0.4, [0.0, 0.0]), (1.5, 0.0, [0.0, 0.0])]
    base = ww.load_vessel("thesis-30ft").model_dump(mode="python")
    expected = []
    for bow, center, antenna in cases:
        st = SignalState()
        st.apply(json.dumps({"updates": [{"values": [
            {"path": p, "value": x} for p, x in (("sensors.gps.fromBow", bow),
                                                 ("sensors.gps.fromCenter", center))
            if x is not None]}]}), 0.0)
        expected.append(antenna_advice(st, ww.load_vessel({**base, "gnss_antenna_m": antenna})))
    script = """
    const l = require(process.argv[1]);
    const cases = JSON.parse(process.argv[2]);
    process.stdout.write(JSON.stringify(cases.map(([b, c, a]) => l.antennaAdvice(b, c, a))));
    """
    p = subprocess.run(["node", "-e", script, str(ROOT / "plugins/signalk/lib/live.js"),
                        json.dumps(cases)], capture_output=True, text=True, check=True)
    got = json.loads(p.stdout)
    assert got == expected, (got, expected)
    assert sum(x is not None for x in expected) == 5, expected


def test_the_plugin_weighs_the_antenna_when_live_py_does():
    # both settings in, or a heading with one of them: live.py's antenna_due and the
    # plugin's antennaDue agree on every case
    from windward.live import SignalState, antenna_due

    cases = [([], ["navigation.headingTrue"]), (["sensors.gps.fromBow"], ["sensors.gps.fromBow"]),
             (["sensors.gps.fromBow"], ["navigation.headingTrue"]),
             (["sensors.gps.fromCenter", "sensors.gps.fromBow"], ["sensors.gps.fromCenter"]),
             (["sensors.gps.fromCenter"],
              ["navigation.headingMagnetic", "propulsion.port.throttle"]),
             (["sensors.gps.fromCenter"], ["propulsion.port.throttle"])]
    expected = []
    for known, paths in cases:
        st = SignalState()
        st.values = {p: (1.0, 0.0) for p in known}
        expected.append(antenna_due(st, set(paths)))
    script = """
    const l = require(process.argv[1]);
    const cases = JSON.parse(process.argv[2]);
    process.stdout.write(JSON.stringify(cases.map(([known, paths]) => l.antennaDue(
      new Map(known.map((p) => [p, [1.0, 0]])), new Set(paths)))));
    """
    p = subprocess.run(["node", "-e", script, str(ROOT / "plugins/signalk/lib/live.js"),
                        json.dumps(cases)], capture_output=True, text=True, check=True)
    assert json.loads(p.stdout) == expected == [False, False, True, True, True, False]
