"""The live page that ``windward live`` serves: a compass rose with the boat's heading, the
estimated weather direction with its +-1 sigma wedge, the suggested heading, and a history
plot of the last minutes.

One small server (the ``websockets`` package, which ``windward live`` already uses for Signal
K) answers ``GET /`` with the page (``live_page.html``, self-contained: no network on a boat)
and the WebSocket ``/estimates`` with every published estimate as JSON (``_view_of`` in
``windward.live``, in degrees); a page that connects first gets the history. It binds to
127.0.0.1 unless told otherwise: the page shows where the boat is heading to anyone who can
reach it, and carries no token.
"""

from __future__ import annotations

import json
import time
from collections import deque
from http import HTTPStatus
from importlib import resources
from typing import Any

from windward.signalk import LiveError


class LivePage:
    """Serves the page and pushes estimates to every open page."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765,
                 history_s: float = 600.0) -> None:
        self.host, self.port, self.history_s = host, port, history_s
        self.history: deque[dict[str, Any]] = deque()
        self._server: Any = None
        html = resources.files("windward").joinpath("live_page.html").read_text()
        self._html = html.replace("__HISTORY_S__", f"{history_s:g}").encode()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    async def start(self) -> None:
        from websockets.asyncio.server import serve

        try:
            self._server = await serve(self._stream, self.host, self.port,
                                       process_request=self._http, close_timeout=1.0)
        except OSError as e:
            raise LiveError(f"page-port: {self.port} on {self.host} cannot be used "
                            f"({e.strerror}); expected a free port (0 takes any)") from None
        self.port = self._server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    def publish(self, view: dict[str, Any]) -> None:
        """Sends an estimate to every open page; keeps the last ``history_s`` of data time."""
        from websockets.asyncio.server import broadcast

        msg = {"type": "estimate", **view}
        t = view.get("time_s")
        if t is not None:
            if self.history and t < self.history[-1]["time_s"]:
                self.history.clear()  # a new run (a replay started again)
            self.history.append(msg)
            while self.history and self.history[0]["time_s"] < t - self.history_s:
                self.history.popleft()
        if self._server is not None:
            broadcast(self._server.connections, json.dumps(msg))

    def _http(self, connection: Any, request: Any) -> Any:
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        path = request.path.split("?", 1)[0]
        if path == "/estimates":
            return None  # on to the WebSocket handshake
        if path in ("/", "/index.html"):
            headers = Headers([("Content-Type", "text/html; charset=utf-8"),
                               ("Cache-Control", "no-store"),
                               ("Content-Length", str(len(self._html)))])
            return Response(200, "OK", headers, self._html)
        return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")

    async def _stream(self, ws: Any) -> None:
        await ws.send(json.dumps({"type": "history", "items": list(self.history),
                                  "sent_at": time.time()}))
        await ws.wait_closed()
