"""The WebSocket protocol of ``lgrhp serve`` (docs/server.md), validated against the server's schema.

The schema is not redefined here: :func:`fetch_schema` downloads it from the server
(``GET /api/protocol/schema``), and :func:`repo_schema` reads the repository's copy
(``docs/protocol/ws-protocol.schema.json``, the file the server serves) for offline use and tests.

* :class:`Protocol` validates client and server messages (``$defs/ClientMessage`` and
  ``$defs/ServerMessage``) with jsonschema (draft 2020-12);
* :class:`SessionState` applies validated server messages to a session's state (terrain, cycles,
  robot state), checking that broadcasts arrive with consecutive ``seq`` numbers;
* :class:`LiveClient` follows a session from a background thread (joins it, or creates one) and
  calls back on every change; its requests are validated before they are sent.
"""

from __future__ import annotations

import asyncio
import copy
import json
import threading
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import jsonschema

from .record import Cycle, RecordError, Terrain, cycle_from_message

PROTOCOL_VERSION = 1


class ProtocolError(RuntimeError):
    """A connection, schema or protocol failure, with a message meant for the user."""


# --------------------------------------------------------------------------------------------
# the schema


def http_base(ws_url: str) -> str:
    """``ws://host:port/ws`` → ``http://host:port``."""
    u = urllib.parse.urlsplit(ws_url)
    if u.scheme not in ("ws", "wss"):
        raise ProtocolError(f"the server URL must start with ws:// or wss://, got {ws_url!r}")
    if not u.netloc:
        raise ProtocolError(f"the server URL has no host: {ws_url!r}")
    return f"{'https' if u.scheme == 'wss' else 'http'}://{u.netloc}"


def with_token(url: str, token: str | None) -> str:
    """Append ``?token=...`` (the server accepts it on every route, the WebSocket included)."""
    if not token:
        return url
    sep = "&" if "?" in url else "?"
    return f"{url}{sep}token={urllib.parse.quote(token)}"


def fetch_schema(ws_url: str, token: str | None = None, timeout: float = 10.0) -> dict:
    """The protocol schema served by the server at ``GET /api/protocol/schema``."""
    url = http_base(ws_url) + "/api/protocol/schema"
    req = urllib.request.Request(url)
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return json.loads(r.read().decode("utf-8"))
    except urllib.error.HTTPError as e:
        hint = " (wrong or missing --token?)" if e.code == 401 else ""
        raise ProtocolError(f"the server at {http_base(ws_url)} answered {e.code} for the protocol schema{hint}") from None
    except (urllib.error.URLError, OSError) as e:
        reason = getattr(e, "reason", e)
        raise ProtocolError(f"cannot reach the lgrhp server at {http_base(ws_url)}: {reason}") from None
    except json.JSONDecodeError:
        raise ProtocolError(f"{url} did not return JSON: is this an lgrhp server?") from None


def repo_schema_path() -> Path | None:
    """``docs/protocol/ws-protocol.schema.json`` of the checkout this package lives in, if any."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        p = parent / "docs" / "protocol" / "ws-protocol.schema.json"
        if p.is_file():
            return p
    return None


def repo_schema() -> dict:
    p = repo_schema_path()
    if p is None:
        raise ProtocolError("docs/protocol/ws-protocol.schema.json not found beside this package")
    return json.loads(p.read_text(encoding="utf-8"))


class Protocol:
    """Validators of the protocol messages, built from the schema document."""

    def __init__(self, schema: dict):
        if not isinstance(schema, dict) or "$defs" not in schema:
            raise ProtocolError("the protocol schema has no $defs")
        for d in ("ClientMessage", "ServerMessage"):
            if d not in schema["$defs"]:
                raise ProtocolError(f"the protocol schema has no $defs/{d}")
        self.schema = schema
        self.version = PROTOCOL_VERSION
        self._by_type: dict = {}
        self._client = self._validator("ClientMessage")
        self._server = self._validator("ServerMessage")

    def _validator(self, name: str) -> jsonschema.protocols.Validator:
        s = copy.deepcopy(self.schema)
        s.pop("oneOf", None)
        s["$ref"] = f"#/$defs/{name}"
        cls = jsonschema.validators.validator_for(s, default=jsonschema.Draft202012Validator)
        cls.check_schema(s)
        return cls(s)

    @staticmethod
    def _describe(errors: list) -> str:
        if not errors:
            return ""
        best = jsonschema.exceptions.best_match(errors)
        loc = "/".join(str(p) for p in best.absolute_path) or "(message)"
        return f"{loc}: {best.message}"

    def _errors(self, validator, side: str, msg: Any) -> str | None:
        errs = list(validator.iter_errors(msg))
        if not errs:
            return None
        # explain against the definition of the message's own type when there is one
        kind = msg.get("type") if isinstance(msg, dict) else None
        name = f"{side}.{kind}"
        if isinstance(kind, str) and name in self.schema["$defs"]:
            if name not in self._by_type:
                self._by_type[name] = self._validator(name)
            own = list(self._by_type[name].iter_errors(msg))
            if own:
                return self._describe(own)
        elif isinstance(kind, str):
            return f"type: unknown {side} message type {kind!r}"
        return self._describe(errs)

    def server_errors(self, msg: Any) -> str | None:
        """Why ``msg`` is not a valid server message, or None."""
        return self._errors(self._server, "server", msg)

    def client_errors(self, msg: Any) -> str | None:
        """Why ``msg`` is not a valid client message, or None."""
        return self._errors(self._client, "client", msg)

    def check_server(self, msg: Any) -> dict:
        why = self.server_errors(msg)
        if why is not None:
            kind = msg.get("type") if isinstance(msg, dict) else None
            raise ProtocolError(f"the server sent a message that does not match the protocol schema ({kind}): {why}")
        return msg

    def check_client(self, msg: Any) -> dict:
        why = self.client_errors(msg)
        if why is not None:
            raise ProtocolError(f"invalid request {json.dumps(msg)[:120]}: {why}")
        return msg

    def parse_server(self, text: str) -> dict:
        """Parse and validate one server text frame."""
        try:
            msg = json.loads(text)
        except json.JSONDecodeError as e:
            raise ProtocolError(f"the server sent a frame that is not JSON: {e.msg}") from None
        return self.check_server(msg)


# --------------------------------------------------------------------------------------------
# a session's state


@dataclass
class SessionState:
    """What a client knows of a session, rebuilt from the messages it receives."""

    session: str | None = None
    seq: int = 0
    terrain_json: dict | None = None
    terrain: Terrain | None = None
    terrain_id: int | None = None
    revision: int = 0
    config: dict = field(default_factory=dict)
    cycles: list[Cycle] = field(default_factory=list)
    state: dict = field(default_factory=dict)
    clients: int = 0
    done: bool = False
    running: bool = False
    locked: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)  # (expected, got)
    errors: list[dict] = field(default_factory=list)  # error messages from the server
    hello: dict | None = None
    messages: int = 0

    def _seq(self, msg: dict) -> None:
        s = msg.get("seq")
        if s is None:
            return
        if s != self.seq + 1:
            self.gaps.append((self.seq + 1, s))
        self.seq = s

    def _set_terrain(self, t: dict) -> None:
        self.terrain_json = t
        self.terrain = Terrain.from_json(t, "terrain")

    def apply(self, msg: dict) -> str:
        """Apply one validated server message; returns what changed: ``"session"``, ``"cycle"``,
        ``"terrain"``, ``"run"``, ``"clients"``, ``"error"`` or ``""``."""
        self.messages += 1
        kind = msg["type"]
        if kind == "hello":
            self.hello = msg
            return ""
        if kind == "error":
            self.errors.append(msg)
            return "error"
        if msg.get("session") not in (None, self.session) and kind != "session":
            return ""  # a broadcast of a session we left
        if kind == "session":
            self.session = msg["session"]
            self.seq = msg["seq"]
            self.terrain_id = msg.get("terrain_id")
            self.revision = msg["revision"]
            self.config = msg["config"]
            self.clients = msg["clients"]
            self._set_terrain(msg["terrain"])
            assert self.terrain is not None
            self.cycles = [cycle_from_message(c, self.terrain, f"session.cycles[{i}]") for i, c in enumerate(msg["cycles"])]
            self._state(msg["state"])
            return "session"
        self._seq(msg)
        if kind == "cycle":
            assert self.terrain is not None
            c = cycle_from_message(msg["cycle"], self.terrain)
            if c.index != len(self.cycles):
                raise ProtocolError(f"cycle {c.index} arrived after {len(self.cycles)} cycles")
            self.cycles.append(c)
            self._state(msg["state"])
            self.done = bool(msg["done"])
            return "cycle"
        if kind == "terrain":
            self.revision = msg["revision"]
            self.locked = msg["locked"]
            self._set_terrain(msg["terrain"])
            return "terrain"
        if kind == "clients":
            self.clients = msg["clients"]
            return "clients"
        if kind in ("run_started", "run_end"):
            self.running = kind == "run_started"
            if "state" in msg and msg["state"] is not None:
                self._state(msg["state"])
            return "run"
        return ""

    def _state(self, st: dict) -> None:
        self.state = st
        self.done = bool(st.get("done", False))
        self.running = bool(st.get("running", False))
        self.locked = int(st.get("locked", 0))


# --------------------------------------------------------------------------------------------
# following a session live


class LiveClient:
    """Follows a server session from a background thread.

    ``LiveClient(url, session=None, token=None, create=None, on_change=cb)``: connects, checks the
    ``hello``, then joins ``session`` (or creates one with the settings ``create``, by default
    ``{"terrain_id": 1, "method": "lg-rhp"}``). Every server message is validated against the
    server's schema and applied to :attr:`state`; ``on_change(kind, state)`` is called (from the
    client's thread) after each change. :meth:`request` sends a validated request.
    """

    def __init__(
        self,
        url: str,
        *,
        session: str | None = None,
        token: str | None = None,
        create: dict | None = None,
        protocol: Protocol | None = None,
        on_change: Callable[[str, SessionState], None] | None = None,
        connect_timeout: float = 10.0,
    ):
        self.url = url
        self.session_id = session
        self.token = token
        self.create = create if create is not None else {"terrain_id": 1, "method": "lg-rhp"}
        self.protocol = protocol or Protocol(fetch_schema(url, token))
        self.on_change = on_change
        self.connect_timeout = connect_timeout
        self.state = SessionState()
        self.failure: str | None = None
        self._cond = threading.Condition()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ws = None
        self._req = 0
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._closed = False

    # -- lifecycle

    def start(self) -> "LiveClient":
        """Connect and join; returns once the ``session`` message arrived (raises ProtocolError)."""
        self._thread = threading.Thread(target=self._run, name="lgrhp-live", daemon=True)
        self._thread.start()
        if not self._ready.wait(self.connect_timeout + 5):
            raise ProtocolError(f"no session from {self.url} within {self.connect_timeout + 5:.0f} s")
        if self.failure:
            raise ProtocolError(self.failure)
        return self

    def close(self) -> None:
        self._closed = True
        loop, ws = self._loop, self._ws
        if loop is not None and ws is not None and loop.is_running():
            try:
                asyncio.run_coroutine_threadsafe(ws.close(), loop).result(timeout=5)
            except Exception:  # noqa: BLE001 - closing a dead socket
                pass
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> "LiveClient":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- requests

    def request(self, msg: dict) -> None:
        """Send a request (``v`` and a ``req`` number are added), validated first."""
        if self._loop is None or self._ws is None:
            raise ProtocolError("not connected")
        self._req += 1
        full = {"v": PROTOCOL_VERSION, "req": self._req, **msg}
        self.protocol.check_client(full)
        fut = asyncio.run_coroutine_threadsafe(self._ws.send(json.dumps(full)), self._loop)
        fut.result(timeout=10)

    def wait_for(self, predicate: Callable[[SessionState], bool], timeout: float = 60.0) -> bool:
        """Block until ``predicate(state)`` holds (or the timeout passes, or the connection fails)."""
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self.state) or self.failure is not None, timeout) and self.failure is None

    # -- the thread

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except ProtocolError as e:
            self._fail(str(e))
        except Exception as e:  # noqa: BLE001 - reported to the user, not dumped
            self._fail(f"connection to {self.url} failed: {type(e).__name__}: {e}")
        finally:
            self._ready.set()
            with self._cond:
                self._cond.notify_all()

    def _fail(self, why: str) -> None:
        if self.failure is None and not self._closed:
            self.failure = why
        if self.on_change is not None and not self._closed:
            try:
                self.on_change("failure", self.state)
            except Exception:  # noqa: BLE001
                pass

    async def _main(self) -> None:
        import websockets

        url = with_token(self.url, self.token)
        try:
            ws = await asyncio.wait_for(websockets.connect(url, max_size=8 * 1024 * 1024), self.connect_timeout)
        except (OSError, asyncio.TimeoutError) as e:
            raise ProtocolError(f"cannot connect to {self.url}: {e or 'timed out'}") from None
        except websockets.exceptions.InvalidStatus as e:
            code = e.response.status_code
            hint = " (wrong or missing --token?)" if code == 401 else ""
            raise ProtocolError(f"the server refused the WebSocket connection to {self.url}: HTTP {code}{hint}") from None
        self._loop = asyncio.get_running_loop()
        self._ws = ws
        async with ws:
            hello = self.protocol.parse_server(await asyncio.wait_for(ws.recv(), self.connect_timeout))
            if hello["type"] != "hello":
                raise ProtocolError(f"expected hello from the server, got {hello['type']}")
            self._apply(hello)
            self._req += 1
            if self.session_id:
                first = {"v": PROTOCOL_VERSION, "type": "join", "req": self._req, "session": self.session_id}
            else:
                first = {"v": PROTOCOL_VERSION, "type": "create", "req": self._req, **self.create}
            self.protocol.check_client(first)
            await ws.send(json.dumps(first))
            async for text in ws:
                if isinstance(text, bytes):
                    continue
                msg = self.protocol.parse_server(text)
                if not self._ready.is_set() and msg["type"] == "error":
                    what = f"session {self.session_id}" if self.session_id else "a new session"
                    raise ProtocolError(f"the server refused to {'join' if self.session_id else 'create'} {what}: {msg['message']} (code {msg['code']})")
                self._apply(msg)
                if msg["type"] == "session":
                    self._ready.set()

    def _apply(self, msg: dict) -> None:
        with self._cond:
            try:
                kind = self.state.apply(msg)
            except RecordError as e:
                raise ProtocolError(f"cannot read a {msg.get('type')} message: {e}") from None
            self._cond.notify_all()
        if kind and self.on_change is not None:
            try:
                self.on_change(kind, self.state)
            except Exception as e:  # noqa: BLE001 - a display problem must not drop the session
                import sys

                print(f"lgrhp_viewer: updating the view failed: {type(e).__name__}: {e}", file=sys.stderr)
        with self._cond:
            self._cond.notify_all()  # waiters may be waiting for what on_change did
