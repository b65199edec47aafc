"""The web side of ``aara teach``: the page, a websocket for live frames and commands,
and plain REST equivalents.

Routes:

- ``GET /``: the page (``static/index.html``; its script and style under ``/static/``,
  all served by the package: nothing is fetched from the internet);
- ``WS /ws``: the server pushes frames ``{"type": "frame", "version", "state": {...},
  "eye_t", "eye": <JPEG, base64>, "scene_t", "scene": <JPEG, base64>}`` (the scene view
  only when it is new to this viewer), about 10 a second while the robot moves; the page
  sends commands (JSON text, see :func:`aara.teach.commands.parse_command`) and gets
  ``{"type": "reply", "ok": true, ...}`` or ``{"type": "reply", "ok": false,
  "error": "..."}`` (with the command's ``"id"`` if it had one) for every message, even
  a malformed one; a connection is never dropped without a close frame;
- ``POST /api/command``: the same commands; 200 with ``{"ok": true, ...}``, 400 with
  ``{"ok": false, "error": "..."}``, 413 for a body over
  :data:`~aara.teach.commands.MAX_MESSAGE_BYTES`;
- ``GET /api/state``: the latest state (the ``state`` of a frame);
- ``GET /api/eye.jpg``, ``GET /api/scene.jpg``: the latest images.

Replies are ASCII JSON, so a command that took effect is always answered. Every request
passes :class:`LocalOnly` first: its ``Host`` (name and port), its ``Origin``, and, off
loopback, its token.

The simulation runs in one thread (:class:`~aara.teach.runner.SessionRunner`); any
number of viewers may watch; a viewer that closes, reloads or sends nonsense changes
nothing but its own connection.

Command line: ``aara teach [--port N] [--host H] [--token T] [--load MODEL]
[--learner NAME] [--models DIR] [--out RUN] ...`` (:func:`main`).
"""

import argparse
import asyncio
import contextlib
import hmac
import ipaddress
import json
import os
import re
import secrets
import signal
import socket
import sys
import threading
import traceback
from collections.abc import Mapping
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl

from aara.cli import HelpLines, tutor_help, tutor_preset_arg
from aara.learners.registry import NAMES, load_learner
from aara.teach.commands import MAX_MESSAGE_BYTES, MAX_SPEED, MIN_SPEED, MessageTooLarge
from aara.teach.runner import SessionRunner, _error_reply
from aara.teach.session import TeachSession
from aara.tutor.policy import DEFAULT_PRESET
from aara.tutor.situations import ENVIRONMENTS
from aara.world import REAL_WORLDS, WORLDS

STATIC = Path(__file__).parent / "static"
#: Seconds a websocket viewer waits between looks for a new frame.
PUSH_POLL = 0.02
#: Seconds a command waits in the queue before it is withdrawn.
COMMAND_TIMEOUT = 60.0
#: The largest websocket message the protocol layer accepts (it closes the connection
#: with code 1009 beyond); messages above MAX_MESSAGE_BYTES get an error reply.
WS_MAX_SIZE = 1 << 20

_MISSING_EXTRA = (
    "aara teach needs the web stack of the 'teach' extra: pip install \"aara[teach]\" "
    "(fastapi, uvicorn, websockets)"
)


class LocalOnly:
    """ASGI middleware: refuse requests that are not for this server, or not allowed.

    Every HTTP request and websocket is checked, before anything else sees it:

    - The ``Host`` header (exactly one) must be well formed: a host name, an IPv4
      address or a bracketed IPv6 address, then optionally ``:PORT`` (1..65535); no
      userinfo (``@``), no second colon (:func:`parse_host`). Its port must be this
      server's own. Its name must be this machine's (``127.0.0.1``, ``localhost``,
      ``::1``) unless ``any_host`` (a server on another interface): a page of another
      site whose name was made to point here (DNS rebinding) is refused.
    - A websocket, and any request but GET and HEAD, from a page (``Origin`` header)
      must come from this server's own page (same name and port): another site open in
      the same browser cannot drive the robot or save and load models.
    - With a ``token``, the request must carry it: ``?token=...`` in the address, an
      ``Authorization: Bearer ...`` header, or the cookie set when the page was first
      opened with ``?token=`` (compared with :func:`hmac.compare_digest`).

    Parameters
    ----------
    app : ASGI app
    any_host : bool
        Accept any well-formed host name (the port is still checked).
    token : str, optional
        The token every request must carry (None: none needed).
    """

    def __init__(self, app: Any, any_host: bool = False, token: str | None = None) -> None:
        self.app, self.any_host = app, any_host
        self.token = token.encode("ascii") if token else None

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        status, why, via_query = self.check(scope)
        if why:
            if scope["type"] == "websocket":
                reason = why.encode("ascii", "replace")[:120].decode("ascii")
                await send({"type": "websocket.close", "code": 1008, "reason": reason})
                return
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
            await _json({"ok": False, "error": why}, status_code=status, headers=headers)(
                scope, receive, send
            )
            return
        if via_query and scope["type"] == "http":
            cookie = (
                f"{_cookie_name(scope)}={self.token.decode('ascii')}; HttpOnly; "
                "SameSite=Strict; Path=/"
            ).encode("ascii")

            async def send_with_cookie(message: dict) -> None:
                if message["type"] == "http.response.start":
                    message = {
                        **message,
                        "headers": [*message.get("headers", []), (b"set-cookie", cookie)],
                    }
                await send(message)

            await self.app(scope, receive, send_with_cookie)
            return
        await self.app(scope, receive, send)

    def check(self, scope: dict) -> tuple[int, str, bool]:
        """``(status, why, token_from_query)``: ``why`` is "" for a request let through."""
        headers = scope.get("headers") or []
        hosts = [v for k, v in headers if k.lower() == b"host"]
        if len(hosts) != 1:
            return 400, f"a request needs one Host header, not {len(hosts)}", False
        host = hosts[0].decode("latin-1")
        try:
            name, port = parse_host(host)
        except ValueError as exc:
            return 400, str(exc), False
        if not self.any_host and not _is_loopback(name):
            return 403, f"this server answers only to this machine's names, not {_cut(host)}", False
        secure = scope.get("scheme") in ("https", "wss")
        own = _own_port(scope)
        if own is not None and (port if port is not None else (443 if secure else 80)) != own:
            return 403, f"this server is on port {own}, not the Host header's {_cut(host)}", False
        method = scope.get("method")
        if scope["type"] == "websocket" or method not in ("GET", "HEAD"):
            origin = _header(headers, b"origin")
            if origin is not None and not _same_origin(origin, name, port, secure):
                return 403, f"a page from {_cut(origin)} may not drive this robot", False
        if self.token is None:
            return 200, "", False
        via_query = False
        for candidate, from_query in _token_candidates(scope, headers):
            if hmac.compare_digest(candidate, self.token):
                via_query = from_query
                break
        else:
            return (
                401,
                "this server needs its token: open the address it printed "
                "(http://HOST:PORT/?token=...)",
                False,
            )
        return 200, "", via_query


_LABEL = r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)"
_HOSTNAME = re.compile(rf"{_LABEL}(?:\.{_LABEL})*\.?")
_PORT = re.compile(r"[1-9][0-9]{0,4}")


def parse_host(value: str) -> tuple[str, int | None]:
    """Split a ``Host`` header (or an origin's ``host[:port]``) into its name (lower
    case; an IPv6 address without brackets) and port (None if absent).

    Raises
    ------
    ValueError
        Not a host name, an IPv4 address or ``[IPv6]``, with an optional ``:PORT`` of
        1..65535: e.g. userinfo (``a@b``), a second colon, an empty or bad port.
    """
    bad = ValueError(f"malformed Host {_cut(value)}: expected NAME or NAME:PORT")
    if value.startswith("["):
        end = value.find("]")
        name, rest = value[1:end], value[end + 1 :]
        if end < 0 or "%" in name:
            raise bad
        try:
            name = str(ipaddress.IPv6Address(name))
        except ValueError:
            raise bad from None
    else:
        name, colon, port = value.partition(":")
        rest = colon + port
        if len(name) > 253 or not _HOSTNAME.fullmatch(name):
            raise bad
    if not rest:
        return name.lower(), None
    if rest[0] != ":" or not _PORT.fullmatch(rest[1:]) or int(rest[1:]) > 65535:
        raise bad
    return name.lower(), int(rest[1:])


def _cut(text: str, limit: int = 60) -> str:
    shown = repr(text)
    return shown if len(shown) <= limit else shown[: limit - 3] + "..."


def _header(headers: list, key: bytes) -> str | None:
    for k, v in headers:
        if k.lower() == key:
            return v.decode("latin-1")
    return None


def _own_port(scope: dict) -> int | None:
    server = scope.get("server")
    if server and len(server) > 1 and isinstance(server[1], int):
        return server[1]
    return None


def _same_origin(origin: str, name: str, port: int | None, secure: bool) -> bool:
    m = re.fullmatch(r"(https?)://([^/?#]*)", origin)
    if not m:
        return False
    try:
        o_name, o_port = parse_host(m.group(2))
    except ValueError:
        return False
    o_default = 443 if m.group(1) == "https" else 80
    default = 443 if secure else 80
    return o_name == name and (o_port or o_default) == (port or default)


def _cookie_name(scope: dict) -> str:
    return f"aara_teach_token_{_own_port(scope) or 0}"


def _token_candidates(scope: dict, headers: list) -> list[tuple[bytes, bool]]:
    """The tokens a request offers: ``(token, came_from_the_query)``."""
    out: list[tuple[bytes, bool]] = []
    query = scope.get("query_string") or b""
    # latin-1 both ways: every %XX decodes to the very byte it names, never an error
    pairs = parse_qsl(query.decode("latin-1"), keep_blank_values=True, encoding="latin-1")
    for key, value in pairs:
        if key == "token":
            out.append((value.encode("latin-1"), True))
    cookie_name = _cookie_name(scope).encode("ascii")
    for k, v in headers:
        k = k.lower()
        if k == b"authorization":
            scheme, _, value = v.strip().partition(b" ")
            if scheme.lower() == b"bearer":
                out.append((value.strip(), False))
        elif k == b"cookie":
            for part in v.split(b";"):
                ck, eq, cv = part.strip().partition(b"=")
                if eq and ck == cookie_name:
                    out.append((cv, False))
    return out


def _encode(data: Any) -> str:
    """JSON text of a reply: ASCII only (a lone surrogate or any odd character is
    escaped, so encoding the reply can never fail once a command took effect)."""
    return json.dumps(data, ensure_ascii=True, separators=(",", ":"), default=str)


def _json(data: Any, status_code: int = 200, headers: dict[str, str] | None = None):
    from fastapi.responses import Response

    return Response(
        _encode(data), status_code=status_code, media_type="application/json", headers=headers
    )


def create_app(
    runner: SessionRunner,
    manage: bool = True,
    any_host: bool = False,
    token: str | None = None,
):
    """The FastAPI app around ``runner``: the page, the REST API and the websocket.

    Parameters
    ----------
    runner : SessionRunner
    manage : bool
        Start the runner when the app starts (if not yet started) and stop it when the
        app shuts down (the session then writes its record).
    any_host : bool
        Answer requests to any host name (a server on a non-loopback interface); see
        :class:`LocalOnly`.
    token : str, optional
        Every request must carry this token (see :class:`LocalOnly`); None: none needed.
    """
    from fastapi import FastAPI, WebSocket
    from fastapi.staticfiles import StaticFiles

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if manage:
            await asyncio.to_thread(runner.start)
        try:
            yield
        finally:
            if manage:
                await asyncio.to_thread(runner.stop)

    app = FastAPI(title="aara teach", lifespan=lifespan, docs_url=None, redoc_url=None)
    app.state.runner = runner
    app.add_middleware(LocalOnly, any_host=any_host, token=token)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    _add_http_routes(app, runner)

    @app.websocket("/ws")
    async def ws_endpoint(ws: WebSocket) -> None:
        await _serve_viewer(ws, runner)

    return app


NO_CACHE = {"Cache-Control": "no-store"}


def _add_http_routes(app: Any, runner: SessionRunner) -> None:
    """The page, the state, the commands and the two images, over HTTP."""
    from fastapi import Request
    from fastapi.responses import FileResponse, Response
    from starlette.requests import ClientDisconnect

    @app.get("/", include_in_schema=False)
    async def index() -> Response:
        return FileResponse(STATIC / "index.html", headers=NO_CACHE)

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/api/state")
    async def state() -> Response:
        frame = runner.frame
        if frame is None:
            return _json({"ok": False, "error": "not started"}, status_code=503)
        return Response(frame.state_json, media_type="application/json", headers=NO_CACHE)

    @app.post("/api/command")
    async def command(request: Request) -> Response:
        try:
            body = await _read_body(request)
        except MessageTooLarge as exc:
            return _json({"ok": False, "error": str(exc)}, status_code=413)
        except ClientDisconnect:
            return _json({"ok": False, "error": "the request ended early"}, status_code=400)
        reply = await _reply(runner, body)
        return _json(reply, status_code=200 if reply["ok"] else 400)

    @app.get("/api/eye.jpg")
    async def eye() -> Response:
        return await _image(runner, "eye")

    @app.get("/api/scene.jpg")
    async def scene() -> Response:
        return await _image(runner, "scene")


async def _image(runner: SessionRunner, which: str) -> Any:
    """The latest ``which`` image ("eye" or "scene") as JPEG; 404 if none comes in 2 s."""
    from fastapi.responses import Response

    runner.want_images()
    for _ in range(200):  # up to 2 s for the first image
        frame = runner.frame
        data = getattr(frame, which, None) if frame else None
        if data is not None:
            return Response(data, media_type="image/jpeg", headers=NO_CACHE)
        await asyncio.sleep(0.01)
    return _json({"ok": False, "error": f"no {which} image"}, status_code=404)


async def _serve_viewer(ws: Any, runner: SessionRunner) -> None:
    """One viewer's websocket: frames pushed as they change, commands answered in turn.

    A viewer that goes away changes nothing; a bug or a broken connection closes the
    socket with code 1011, never without a close frame.
    """
    from fastapi import WebSocketDisconnect

    await ws.accept()
    runner.add_viewer()
    lock = asyncio.Lock()

    async def send(text: str) -> None:
        async with lock:
            await ws.send_text(text)

    async def push() -> None:
        sent, scene_sent = -1, -1
        while True:
            frame = runner.frame
            if frame is not None and frame.version != sent:
                new_scene = frame.scene_serial != scene_sent
                await send(frame.message(with_scene=new_scene))
                sent, scene_sent = frame.version, frame.scene_serial
            await asyncio.sleep(PUSH_POLL)

    pusher = asyncio.create_task(push())
    gone = False  # the viewer closed the connection
    try:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                gone = True
                break
            text = msg.get("text")
            if text is None:
                reply = _error_reply("send commands as JSON text, not binary messages")
            else:
                reply = await _reply(runner, text)
            await send(_encode({"type": "reply", **reply}))
            if pusher.done():
                break
    except WebSocketDisconnect:
        gone = True
    except Exception:  # a bug, or the connection broke: close it properly below
        traceback.print_exc()
    finally:
        pusher.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await pusher
        runner.remove_viewer()
        if not gone:
            with contextlib.suppress(Exception):
                await ws.close(code=1011)


async def _read_body(request: Any) -> bytes:
    """The request's body; :class:`MessageTooLarge` past :data:`MAX_MESSAGE_BYTES`
    (without reading more than that)."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > MAX_MESSAGE_BYTES:
        raise MessageTooLarge(
            f"a command is at most {MAX_MESSAGE_BYTES} bytes; this request has {length}"
        )
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_MESSAGE_BYTES:
            raise MessageTooLarge(f"a command is at most {MAX_MESSAGE_BYTES} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def _reply(runner: SessionRunner, msg: Any) -> dict[str, Any]:
    """Submit ``msg`` and wait for its reply. A command still queued after
    :data:`COMMAND_TIMEOUT` is withdrawn (and said so); one already being carried out is
    waited for, so a command is never done without its reply."""
    fut = runner.submit(msg)
    waiting = asyncio.wrap_future(fut)
    try:
        return await asyncio.wait_for(asyncio.shield(waiting), COMMAND_TIMEOUT)
    except TimeoutError:
        if fut.cancel():
            waiting.cancel()
            return _error_reply("the session was busy; the command was not carried out")
        return await waiting


# --------------------------------------------------------------------------- command line
def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _speed(text: str) -> float | None:
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or 'max': {text!r}") from None
    if not MIN_SPEED <= value <= MAX_SPEED:
        raise argparse.ArgumentTypeError(f"speed must be {MIN_SPEED}..{MAX_SPEED:g} or 'max'")
    return value


def _port(text: str) -> int:
    if not re.fullmatch(r"[0-9]{1,5}", text) or int(text) > 65535:
        raise argparse.ArgumentTypeError(
            f"a port is an integer 0..65535 (0: any free port), not {text!r}"
        )
    return int(text)


def _seed(text: str) -> int:
    if not re.fullmatch(r"[0-9]{1,19}", text):
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, not {text!r}")
    return int(text)


def _host(text: str) -> str:
    name = text[1:-1] if text.startswith("[") and text.endswith("]") else text
    try:
        ipaddress.ip_address(name)
        return name
    except ValueError:
        pass
    if len(name) > 253 or not _HOSTNAME.fullmatch(name):
        raise argparse.ArgumentTypeError(
            f"an interface is an IP address (e.g. 127.0.0.1, 0.0.0.0, ::1) or a host name, "
            f"not {text!r}"
        )
    return name


#: What a token given with ``--token`` (or ``AARA_TEACH_TOKEN``) may be made of.
TOKEN_PATTERN = re.compile(r"[A-Za-z0-9._~-]{16,256}")
#: The environment variable that gives the token without showing it in the process list.
TOKEN_ENV = "AARA_TEACH_TOKEN"


def _token(text: str) -> str:
    if not TOKEN_PATTERN.fullmatch(text):
        raise argparse.ArgumentTypeError(
            "a token is 16..256 characters of letters, digits and . _ ~ - "
            "(e.g. from: python -c 'import secrets; print(secrets.token_urlsafe())')"
        )
    return text


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="aara teach",
        description="Teach the simulated iCub yourself: a local web page shows the robot "
        "live (its eye with the 16 x 12 abstraction grid, the scene, each unit's state "
        "and lability, the element activity, the NPs) with buttons and keys for "
        '"good" and "bad" per unit, the tutor\'s ball actions, reset, pause/step/speed, '
        "save/load of the model and an autopilot (the scripted tutor). Everything is "
        "recorded in a run folder like `aara demo`'s: `aara plot RUN` draws its Figure 5.",
        epilog="Served on this machine only (127.0.0.1, the default), the page needs no "
        "login. Served on another interface (--host 0.0.0.0, or an address of this "
        "machine on a network), anyone on that network could teach the robot and save "
        "and load models, so every request must then carry a token: a new one is made "
        "for each start (or given with --token) and printed in the address to open, "
        "http://HOST:PORT/?token=...; the page keeps it in a cookie. The page saves and "
        "loads models only by name, in one folder (--models; default RUN/models).",
        formatter_class=HelpLines,
    )
    ap.add_argument(
        "--port", type=_port, default=8000, help="TCP port 0..65535 (default 8000; 0: any)"
    )
    ap.add_argument(
        "--host",
        type=_host,
        default="127.0.0.1",
        help="interface to serve on (default 127.0.0.1, this machine only; any other "
        "needs the token, see below)",
    )
    ap.add_argument(
        "--token",
        type=_token,
        help="the token the page needs (16..256 of A-Z a-z 0-9 . _ ~ -); default: the "
        f"environment variable {TOKEN_ENV} if set, else a new random one when --host is "
        "not this machine's, none otherwise. Other users of this machine can see a "
        f"command line's options, not another user's environment: prefer {TOKEN_ENV}",
    )
    ap.add_argument(
        "--load", metavar="MODEL", help="go on teaching a model saved before (.npz, any path)"
    )
    ap.add_argument(
        "--models",
        metavar="DIR",
        help="the folder where the page saves and loads models, by name (default RUN/models)",
    )
    ap.add_argument(
        "--learner",
        choices=NAMES,
        help="who is taught: aara (the default), aara-multiplicative (footnote 6's rule), "
        "Ashby's ultrastable system or accumulator of adaptations, or tamer; the page can "
        "start afresh with another. With --load, the file's learner (default: whatever "
        "it holds)",
    )
    ap.add_argument("--seed", type=_seed, default=0, help="seed of a new model (default 0)")
    ap.add_argument("--out", metavar="RUN", help="run folder (default runs/teach-<time>)")
    ap.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    ap.add_argument(
        "--world",
        choices=WORLDS + REAL_WORLDS,
        default="mujoco",
        help="mujoco: the simulated iCub (default); abstract: the fast symbolic stand-in; "
        "yarp: a real iCub (or iCub_SIM) over YARP, where you move the balls by hand "
        "(the page says which) and the autopilot cannot teach",
    )
    yarp = ap.add_argument_group("--world yarp")
    yarp.add_argument(
        "--robot", default="icub", help="the robot's port prefix: icub (default) or icubSim"
    )
    yarp.add_argument(
        "--yarp-config",
        metavar="FILE",
        help="the robot's configuration file (ports, postures, hand states, speeds, "
        "hues; default: the package's icub.toml); checked against the board's limits "
        "before anything moves",
    )
    yarp.add_argument(
        "--dry-run",
        action="store_true",
        help="only read the robot (encoders, camera): no command is sent, nothing moves",
    )
    yarp.add_argument(
        "--yes",
        action="store_true",
        help="do not ask before the first motion (the space around the robot is clear)",
    )
    ap.add_argument(
        "--env", choices=ENVIRONMENTS, default="E1", help="environment at the start (E1)"
    )
    ap.add_argument("--autopilot", action="store_true", help="start with the scripted tutor on")
    ap.add_argument(
        "--tutor",
        type=tutor_preset_arg,
        default=DEFAULT_PRESET,
        metavar="PRESET",
        help=tutor_help("the autopilot's reward preset"),
    )
    ap.add_argument(
        "--speed", type=_speed, default=1.0, help="speed factor 0.25..20 or 'max' (default 1)"
    )
    ap.add_argument("--paused", action="store_true", help="start paused")
    return ap


def given_token(option: str | None, environ: Mapping[str, str]) -> str | None:
    """The token the user gave: ``--token`` (``option``, checked by the parser) if any,
    else the environment variable :data:`TOKEN_ENV` (not shown in the process list), else
    None.

    Raises
    ------
    ValueError
        :data:`TOKEN_ENV` is set to something that is not a token (:data:`TOKEN_PATTERN`).
    """
    if option is not None:
        return option
    value = environ.get(TOKEN_ENV)
    if value is None:
        return None
    if not TOKEN_PATTERN.fullmatch(value):
        raise ValueError(
            f"{TOKEN_ENV}: a token is 16..256 characters of letters, digits and . _ ~ - "
            f"(it has {len(value)} characters)"
        )
    return value


def serving_token(host: str, given: str | None = None) -> str | None:
    """The token a server on ``host`` needs: ``given`` if any, else a new random one
    (:func:`secrets.token_urlsafe`) off loopback, else None (this machine only: no token,
    as a page on 127.0.0.1 always was)."""
    if given:
        return given
    return None if _is_loopback(host) else secrets.token_urlsafe(32)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _check_model_file(path: str, learner: str | None = None) -> str:
    """Why ``aara teach --load path [--learner NAME]`` cannot start ("" if it can)."""
    from aara.perception import Perception
    from aara.teach.session import check_model, learner_name

    try:
        model = load_learner(Path(path).expanduser())
        check_model(model, Perception().n_elements)
        name = learner_name(model)
    except FileNotFoundError:
        return f"--load: no such file {path}"
    except (ValueError, OSError) as exc:  # ModelFileError, LearnerFileError: ValueErrors
        return f"--load {path}: {_one_line(exc)}"
    if learner is not None and learner != name:
        return f"--load {path} holds a {name!r} learner, not --learner {learner}"
    return ""


def main(argv: list[str] | None = None) -> int:
    """``aara teach``: serve the teaching page until Ctrl-C. Returns the exit status."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        import fastapi  # noqa: F401
        import uvicorn
    except ImportError:
        print(f"error: {_MISSING_EXTRA}", file=sys.stderr)
        return 2
    local = _is_loopback(args.host)
    try:
        given = given_token(args.token, os.environ)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    token = serving_token(args.host, given)
    if not local:
        print(
            f"WARNING: serving on {args.host}, not this machine only: anyone who can reach "
            "it and has the token can drive the robot and save or load models in the "
            "models folder.",
            file=sys.stderr,
            flush=True,
        )
    if args.models is not None and Path(args.models).expanduser().exists():
        if not Path(args.models).expanduser().is_dir():
            print(f"error: --models: {args.models} is not a folder", file=sys.stderr)
            return 2
    if args.world == "yarp" and args.autopilot:
        print(
            "error: --autopilot: the scripted tutor cannot teach on the yarp world (a real "
            "table does not report where the balls are); teach by hand",
            file=sys.stderr,
        )
        return 2
    if args.load:
        why = _check_model_file(args.load, args.learner)
        if why:
            print(f"error: {why}", file=sys.stderr)
            return 2
    try:
        sock = _bind(args.host, args.port)
    except (OSError, ValueError, OverflowError) as exc:
        print(f"error: cannot serve on {args.host}:{args.port}: {_one_line(exc)}", file=sys.stderr)
        return 2

    world: Any = args.world
    if args.world == "yarp":

        def world() -> Any:
            from aara.world import make_world

            return make_world(
                "yarp",
                robot=args.robot,
                config=args.yarp_config,
                dry_run=args.dry_run,
                confirm=(lambda question: True) if args.yes else None,
            )

    def factory() -> TeachSession:
        session = TeachSession(
            args.out,
            world=world,
            model=args.load,
            learner=args.learner,
            seed=args.seed,
            env=args.env,
            autopilot=args.autopilot,
            tutor=args.tutor,
            overwrite=args.overwrite,
            argv=["aara", "teach", *_without_token(sys.argv[1:] if argv is None else argv)],
            models=args.models,
        )
        session.speed = args.speed
        session.paused = args.paused
        return session

    runner = SessionRunner(factory)
    print(f"Starting the {args.world} world ...", flush=True)
    try:
        runner.start()
    except (OSError, ValueError, RuntimeError) as exc:  # a run folder that exists, a bad
        sock.close()  # model file, a robot that cannot be reached (YarpError, YarpWorldError)
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    host, port = sock.getsockname()[:2]
    query = f"?token={token}" if token else ""
    urls = [_url(host, port) + query]
    if ipaddress.ip_address(host).is_unspecified:
        urls.append(_url("127.0.0.1" if ":" not in host else "::1", port) + query)
    # started already; stopped when the server stops
    app = create_app(runner, manage=True, any_host=not local, token=token)
    config = uvicorn.Config(
        app,
        log_level="warning",
        lifespan="on",
        timeout_graceful_shutdown=3,
        ws="auto",
        ws_max_size=WS_MAX_SIZE,
    )
    server = uvicorn.Server(config)
    print(f"aara teach: open {' or '.join(urls)} in a browser (Ctrl-C to stop)", flush=True)
    print(f"  recording into {runner.folder}", flush=True)
    if threading.current_thread() is threading.main_thread():
        # uvicorn re-raises the signal that stopped it; let SIGTERM end like Ctrl-C
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    finally:
        runner.stop()
        sock.close()
    print(f"stopped; the run is in {runner.folder} (aara plot {runner.folder})", flush=True)
    return 0


def _url(host: str, port: int) -> str:
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


def _without_token(argv: list[str]) -> list[str]:
    """The command line for the run's record, with a --token's value left out."""
    out, skip = [], False
    for arg in argv:
        if skip:
            out.append("***")
            skip = False
        elif arg == "--token":
            out.append(arg)
            skip = True
        elif arg.startswith("--token="):
            out.append("--token=***")
        else:
            out.append(arg)
    return out


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(128)
    except BaseException:
        sock.close()
        raise
    sock.set_inheritable(True)
    return sock


if __name__ == "__main__":
    sys.exit(main())
