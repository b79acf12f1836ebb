"""Signal K server access: addresses, the access-request flow, and where tokens are kept.

A Signal K server with security on (signalk-server's token security) lets a device write only
with a token, which the device gets by the access-request flow of the specification (v1.8,
"Access Requests"):

1. ``POST /signalk/v1/access/requests`` with ``{"clientId", "description", "permissions"}``;
   the server answers 202 with the request's ``href``;
2. the boat's administrator approves (or denies) it in the server's admin page, under
   Security > Access Requests;
3. polling ``GET href`` gives ``state: COMPLETED`` and ``accessRequest: {permission, token}``.

The token is then sent as ``Authorization: Bearer ...`` on the stream. windward keeps its
client id, a pending request and the token in a file of its own (``token_file``, mode 0600,
by default ``$XDG_CONFIG_HOME/windward/signalk-tokens.json``), one entry per server and
role (``live``, ``replay``), so a restart neither asks again nor loses a pending request. The
token never appears in what windward prints, logs or publishes.

Plain HTTP with the standard library (``urllib``) in a worker thread: three endpoints, no
session, no need for a client library.
"""

from __future__ import annotations

import asyncio
import json
import os
import time
import urllib.error
import urllib.request
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit, urlunsplit

from windward.errors import WindwardError

DESCRIPTIONS = {
    "live": "windward: estimates where the weather comes from and publishes it",
    "replay": "windward replay: feeds a recorded log as deltas (testing, demos)",
}


class LiveError(WindwardError):
    """A Signal K server that cannot be used: a bad address, access denied, a refusal."""


def http_base(url: str) -> str:
    """``ws://host:3000`` (or ``http://``, ``wss://``, ``https://``, with or without a path) as
    the server's HTTP root ``http://host:3000``."""
    parts = urlsplit(url if "://" in url else f"ws://{url}")
    scheme = {"ws": "http", "wss": "https", "http": "http", "https": "https"}.get(parts.scheme)
    if scheme is None or not parts.hostname:
        raise LiveError(f"signalk: {url!r} is not a server address; expected ws://HOST:PORT")
    return urlunsplit((scheme, parts.netloc, "", "", ""))


def stream_url(url: str) -> str:
    """The server's delta stream, without the server's default subscription."""
    base = http_base(url)
    return "ws" + base[4:] + "/signalk/v1/stream?subscribe=none"


def default_token_file() -> Path:
    root = os.environ.get("XDG_CONFIG_HOME") or os.path.join(os.path.expanduser("~"), ".config")
    return Path(root) / "windward" / "signalk-tokens.json"


class TokenStore:
    """windward's client ids, pending requests and tokens, per server and role, in a file
    only its owner can read."""

    def __init__(self, path: Path | str | None = None) -> None:
        self.path = Path(path) if path is not None else default_token_file()

    def _all(self) -> dict[str, Any]:
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as e:
            raise LiveError(f"token file {self.path}: cannot be read ({type(e).__name__}); "
                            "expected windward's JSON, delete it to start afresh") from None
        return data if isinstance(data, dict) else {}

    def get(self, server: str, role: str) -> dict[str, Any]:
        return dict(self._all().get(f"{role} {server}", {}))

    def put(self, server: str, role: str, entry: dict[str, Any]) -> None:
        data = self._all()
        data[f"{role} {server}"] = entry
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.chmod(tmp, 0o600)
        os.replace(tmp, self.path)


def _http(method: str, url: str, body: dict[str, Any] | None = None,
          token: str | None = None, timeout_s: float = 5.0) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, method=method)
    req.add_header("Accept", "application/json")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as r:
            status, raw = r.status, r.read()
    except urllib.error.HTTPError as e:
        status, raw = e.code, e.read()
    try:
        return status, json.loads(raw) if raw else None
    except ValueError:
        return status, raw.decode(errors="replace")


async def http_json(method: str, url: str, body: dict[str, Any] | None = None,
                    token: str | None = None) -> tuple[int, Any]:
    """One HTTP request off the event loop; (status, decoded JSON or text)."""
    return await asyncio.to_thread(_http, method, url, body, token)


async def authentication_required(base: str) -> bool:
    """Whether the server wants a token (``/skServer/loginStatus``; a server without that
    endpoint, or without security, does not)."""
    status, body = await http_json("GET", f"{base}/skServer/loginStatus")
    return status == 200 and isinstance(body, dict) and bool(body.get("authenticationRequired"))


@dataclass
class Access:
    """How windward gets and keeps its token for one server and role."""

    url: str
    role: str = "live"
    store: TokenStore | None = None
    poll_s: float = 2.0
    say: Callable[[str], None] = print

    def __post_init__(self) -> None:
        self.base = http_base(self.url)
        self.store = self.store or TokenStore()

    def token(self) -> str | None:
        return self.store.get(self.base, self.role).get("token")

    def forget_token(self) -> None:
        entry = self.store.get(self.base, self.role)
        entry.pop("token", None)
        self.store.put(self.base, self.role, entry)

    async def headers(self) -> dict[str, str]:
        """The stream's extra headers: a bearer token when the server wants one (asking for
        one first when there is none), none otherwise."""
        token = self.token()
        if token is None and await authentication_required(self.base):
            token = await self.request()
        return {"Authorization": f"Bearer {token}"} if token else {}

    async def request(self) -> str:
        """The access-request flow; returns the token once the administrator approves."""
        entry = self.store.get(self.base, self.role)
        client_id = entry.setdefault("client_id", str(uuid.uuid4()))
        href = entry.get("pending_href")
        if href is not None:
            status, body = await http_json("GET", self.base + href)
            if status != 200 or not isinstance(body, dict) or body.get("state") not in (
                    "PENDING", "COMPLETED"):
                href = None  # the server restarted and forgot it, or it expired: ask again
        if href is None:
            status, body = await http_json(
                "POST", f"{self.base}/signalk/v1/access/requests",
                {"clientId": client_id, "description": DESCRIPTIONS[self.role],
                 "permissions": "readwrite"})
            if status == 404:
                raise LiveError(f"signalk: {self.base} has no access requests (404); "
                                "expected a server with security on")
            if status == 400 and "already requested" in json.dumps(body):
                # asked before under this id, but the href is lost: ask under a new id
                entry["client_id"] = client_id = str(uuid.uuid4())
                self.store.put(self.base, self.role, entry)
                return await self.request()
            if status not in (200, 202) or not isinstance(body, dict) or "href" not in body:
                raise LiveError(f"signalk: access request to {self.base} refused "
                                f"(HTTP {status}: {_short(body)}); expected 202 with an href")
            href = body["href"]
            entry["pending_href"] = href
            self.store.put(self.base, self.role, entry)
        self.say(f"access requested from {self.base} as {client_id[:8]} ({self.role}): "
                 "approve it in the server's admin page under Security > Access Requests")
        while True:
            status, body = await http_json("GET", self.base + href)
            if status == 200 and isinstance(body, dict) and body.get("state") == "COMPLETED":
                break
            if status != 200:
                raise LiveError(f"signalk: access request {href} at {self.base} gave HTTP "
                                f"{status}; expected 200 while pending")
            await asyncio.sleep(self.poll_s)
        entry.pop("pending_href", None)
        result = body.get("accessRequest") or {}
        if result.get("permission") != "APPROVED" or not result.get("token"):
            self.store.put(self.base, self.role, entry)
            raise LiveError(f"signalk: access request to {self.base} was "
                            f"{str(result.get('permission', body.get('statusCode'))).lower()}; "
                            "expected approved (ask the boat's administrator)")
        entry["token"] = result["token"]
        entry["granted_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        self.store.put(self.base, self.role, entry)
        self.say(f"access approved by {self.base}; token kept in {self.store.path}")
        return result["token"]


def _short(body: Any) -> str:
    text = body if isinstance(body, str) else json.dumps(body)
    return text[:120]
