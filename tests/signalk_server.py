"""A real signalk-server (npm, pinned in tests/signalk) for the end-to-end tests.

It runs on loopback only: the test binds the listening socket to 127.0.0.1 itself and hands
it over as systemd socket activation does (``LISTEN_FDS=1``, the socket as descriptor 3,
which signalk-server 2.x supports and its Raspberry Pi install uses), because the server's
own listen binds every interface. Its other listeners (the Signal K and NMEA 0183 TCP
streams, the MFD announcements over UDP) are switched off in its settings, as are mDNS, the
app store and the online update check. The parent closes its copy of the socket, so a killed
server leaves the port closed (connection refused) until ``restart`` binds it again.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

from conftest import signalk_server_path

ADMIN = ("admin", "admin-pass-for-tests")


class SignalKServer:
    def __init__(self, config_dir: Path, security: bool = False) -> None:
        self.config_dir = config_dir
        self.security = security
        self.port = 0
        self.proc: subprocess.Popen | None = None
        self.log_path = config_dir / "server.log"
        config_dir.mkdir(parents=True, exist_ok=True)
        settings = {
            "interfaces": {"tcp": False, "nmea-tcp": False, "mfd_webapp": False,
                           "appstore": False},
            "mdns": False, "ssl": False, "pipedProviders": [], "accessLogging": False,
        }
        if security:
            settings["security"] = {"strategy": "./tokensecurity"}
            (config_dir / "security.json").write_text(json.dumps({
                "allow_readonly": False, "allowDeviceAccessRequests": True,
                "allowNewUserRegistration": False, "expiration": "1d",
                "secretKey": os.urandom(32).hex(),
                "users": [{"username": ADMIN[0], "type": "admin",
                           "password": self._bcrypt(ADMIN[1])}],
                "devices": [], "acls": []}))
        (config_dir / "settings.json").write_text(json.dumps(settings))

    @staticmethod
    def _bcrypt(password: str) -> str:
        modules = signalk_server_path().parent.parent.parent
        return subprocess.run(
            ["node", "-e", "process.stdout.write(require('bcryptjs').hashSync(process.argv[1],"
             " 8))", password], cwd=modules, capture_output=True, text=True,
            check=True).stdout

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 30.0) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", self.port))
        sock.listen(128)
        self.port = sock.getsockname()[1]
        # descriptor 3 in the child (kept open: the child closes every other one after
        # preexec_fn runs)
        fd = sock.fileno()
        env = dict(os.environ, LISTEN_FDS="1", SIGNALK_DISABLE_SERVER_UPDATES="1",
                   SCARF_ANALYTICS="false", SKIP_ADMINUI_VERSION_CHECK="1")
        env.pop("PORT", None)
        with open(self.log_path, "a") as log:
            self.proc = subprocess.Popen(
                ["node", str(signalk_server_path()), "-c", str(self.config_dir)], env=env,
                pass_fds=(fd, 3), preexec_fn=lambda: os.dup2(fd, 3), stdout=log,
                stderr=subprocess.STDOUT, start_new_session=True)
        sock.close()
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                with urllib.request.urlopen(self.http + "/signalk", timeout=1) as r:
                    if r.status == 200:
                        return
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"signalk-server did not start: {self.log_tail()}")
            time.sleep(0.1)

    def kill(self) -> None:
        """Gone at once, as when the boat's computer loses power."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def restart(self) -> None:
        self.kill()
        self.start()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.kill()

    def log_tail(self, n: int = 2000) -> str:
        try:
            return self.log_path.read_text()[-n:]
        except OSError:
            return ""

    def api(self, method: str, path: str, body: dict | None = None,
            token: str | None = None) -> tuple[int, object]:
        from windward.signalk import _http

        return _http(method, self.http + path, body, token)

    def admin_token(self) -> str:
        status, body = self.api("POST", "/signalk/v1/auth/login",
                                {"username": ADMIN[0], "password": ADMIN[1]})
        assert status == 200, (status, body)
        return body["token"]
