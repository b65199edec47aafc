"""The web side of ``aara teach``: the page, a websocket for live frames and commands,
and plain REST equivalents.

Routes:

- ``GET /``: the page (``static/index.html``; its script and style under ``/static/``,
  all served by the package: nothing is fetched from the internet);
- ``WS /ws``: the server pushes frames ``{"type": "frame", "version", "state": {...},
  "eye_t", "eye": <JPEG, base64>, "scene_t", "scene": <JPEG, base64>}`` (the scene view
  only when it is new to this viewer), about 10 a second while the robot moves; the page
  sends commands (JSON text, see :func:`aara.teach.session.parse_command`) and gets
  ``{"type": "reply", "ok": true, ...}`` or ``{"type": "reply", "ok": false,
  "error": "..."}`` (with the command's ``"id"`` if it had one);
- ``POST /api/command``: the same commands; 200 with ``{"ok": true, ...}`` or 400 with
  ``{"ok": false, "error": "..."}``;
- ``GET /api/state``: the latest state (the ``state`` of a frame);
- ``GET /api/eye.jpg``, ``GET /api/scene.jpg``: the latest images.

The simulation runs in one thread (:class:`~aara.teach.runner.SessionRunner`); any
number of viewers may watch; a viewer that closes, reloads or sends nonsense changes
nothing but its own connection.

Command line: ``aara teach [--port N] [--host H] [--load MODEL] [--out RUN] ...``
(:func:`main`).
"""

import argparse
import asyncio
import contextlib
import ipaddress
import json
import signal
import socket
import sys
import threading
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from aara.teach.commands import MAX_SPEED, MIN_SPEED
from aara.teach.runner import SessionRunner, _error_reply
from aara.teach.session import TeachSession
from aara.tutor.situations import ENVIRONMENTS

STATIC = Path(__file__).parent / "static"
#: Seconds a websocket viewer waits between looks for a new frame.
PUSH_POLL = 0.02
#: Seconds an HTTP command waits for its reply.
COMMAND_TIMEOUT = 60.0

_MISSING_EXTRA = (
    "aara teach needs the web stack of the 'teach' extra: pip install \"aara[teach]\" "
    "(fastapi, uvicorn, websockets)"
)


class LocalOnly:
    """ASGI middleware: refuse requests another web site could make through the browser.

    - The ``Host`` header must name this machine (``127.0.0.1``, ``localhost``, ``::1``)
      unless ``any_host`` (a server on another interface): a page of another site whose
      name was made to point here (DNS rebinding) is refused.
    - A websocket, and a POST, from a page (``Origin`` header) must come from this
      server's own page: another site open in the same browser cannot drive the robot
      or save and load model files.
    """

    def __init__(self, app: Any, any_host: bool = False) -> None:
        self.app, self.any_host = app, any_host

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] in ("http", "websocket"):
            headers = {
                k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]
            }
            why = _refusal(
                headers,
                self.any_host,
                scope["type"] == "websocket" or (scope.get("method") not in ("GET", "HEAD")),
            )
            if why:
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008, "reason": why})
                    return
                from fastapi.responses import JSONResponse

                await JSONResponse({"ok": False, "error": why}, status_code=403)(
                    scope, receive, send
                )
                return
        await self.app(scope, receive, send)


def _refusal(headers: dict[str, str], any_host: bool, check_origin: bool) -> str:
    """Why a request is refused ("" if it is not); see :class:`LocalOnly`."""
    host = headers.get("host", "")
    name = host.rsplit("]", 1)[0].lstrip("[") if host.startswith("[") else host.split(":")[0]
    if not any_host and not _is_loopback(name):
        return f"this server answers only to this machine's names, not {host!r}"
    origin = headers.get("origin")
    if check_origin and origin is not None and urlsplit(origin).netloc != host:
        return f"a page from {origin!r} may not drive this robot"
    return ""


def create_app(runner: SessionRunner, manage: bool = True, any_host: bool = False):
    """The FastAPI app around ``runner``.

    Parameters
    ----------
    runner : SessionRunner
    manage : bool
        Start the runner when the app starts (if not yet started) and stop it when the
        app shuts down (the session then writes its record).
    any_host : bool
        Answer requests to any host name (a server on a non-loopback interface); see
        :class:`LocalOnly`.
    """
    from fastapi import FastAPI, Request, WebSocket, WebSocketDisconnect
    from fastapi.responses import FileResponse, JSONResponse, Response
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
    app.add_middleware(LocalOnly, any_host=any_host)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    no_cache = {"Cache-Control": "no-store"}

    @app.get("/", include_in_schema=False)
    async def index() -> Response:
        return FileResponse(STATIC / "index.html", headers=no_cache)

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return Response(status_code=204)

    @app.get("/api/state")
    async def state() -> Response:
        frame = runner.frame
        if frame is None:
            return JSONResponse({"ok": False, "error": "not started"}, status_code=503)
        return Response(frame.state_json, media_type="application/json", headers=no_cache)

    @app.post("/api/command")
    async def command(request: Request) -> Response:
        body = await request.body()
        reply = await _reply(runner, body)
        return JSONResponse(reply, status_code=200 if reply["ok"] else 400)

    async def image(which: str) -> Response:
        runner.want_images()
        for _ in range(200):  # up to 2 s for the first image
            frame = runner.frame
            data = getattr(frame, which, None) if frame else None
            if data is not None:
                return Response(data, media_type="image/jpeg", headers=no_cache)
            await asyncio.sleep(0.01)
        return JSONResponse({"ok": False, "error": f"no {which} image"}, status_code=404)

    @app.get("/api/eye.jpg")
    async def eye() -> Response:
        return await image("eye")

    @app.get("/api/scene.jpg")
    async def scene() -> Response:
        return await image("scene")

    @app.websocket("/ws")
    async def ws_endpoint(ws: WebSocket) -> None:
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
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                text = msg.get("text")
                if text is None:
                    reply = _error_reply("send commands as JSON text, not binary messages")
                else:
                    reply = await _reply(runner, text)
                await send(json.dumps({"type": "reply", **reply}))
                if pusher.done():
                    break
        except (WebSocketDisconnect, RuntimeError):
            pass  # the viewer went away; the session goes on
        finally:
            pusher.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await pusher
            runner.remove_viewer()

    return app


async def _reply(runner: SessionRunner, msg: Any) -> dict[str, Any]:
    fut = runner.submit(msg)
    try:
        return await asyncio.wait_for(asyncio.wrap_future(fut), COMMAND_TIMEOUT)
    except TimeoutError:
        return _error_reply("the session did not answer in time", msg)


# --------------------------------------------------------------------------- command line
def _is_loopback(host: str) -> bool:
    if host == "localhost":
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


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="aara teach",
        description="Teach the simulated iCub yourself: a local web page shows the robot "
        "live (its eye with the 16 x 12 abstraction grid, the scene, each unit's state "
        "and lability, the element activity, the NPs) with buttons and keys for "
        '"good" and "bad" per unit, the tutor\'s ball actions, reset, pause/step/speed, '
        "save/load of the model and an autopilot (the scripted tutor). Everything is "
        "recorded in a run folder like `aara demo`'s: `aara plot RUN` draws its Figure 5.",
    )
    ap.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0: any)")
    ap.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to serve on (default 127.0.0.1, this machine only)",
    )
    ap.add_argument("--load", metavar="MODEL", help="go on teaching a model saved before (.npz)")
    ap.add_argument("--seed", type=int, default=0, help="seed of a new model (default 0)")
    ap.add_argument("--out", metavar="RUN", help="run folder (default runs/teach-<time>)")
    ap.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    ap.add_argument(
        "--world",
        choices=("mujoco", "abstract"),
        default="mujoco",
        help="mujoco: the simulated iCub (default); abstract: the fast symbolic stand-in",
    )
    ap.add_argument(
        "--env", choices=ENVIRONMENTS, default="E1", help="environment at the start (E1)"
    )
    ap.add_argument("--autopilot", action="store_true", help="start with the scripted tutor on")
    ap.add_argument(
        "--speed", type=_speed, default=1.0, help="speed factor 0.25..20 or 'max' (default 1)"
    )
    ap.add_argument("--paused", action="store_true", help="start paused")
    return ap


def main(argv: list[str] | None = None) -> int:
    """``aara teach``: serve the teaching page until Ctrl-C. Returns the exit status."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        import fastapi  # noqa: F401
        import uvicorn
    except ImportError:
        print(f"error: {_MISSING_EXTRA}", file=sys.stderr)
        return 2
    if not _is_loopback(args.host):
        print(
            f"WARNING: serving on {args.host}, not this machine only: anyone who can reach "
            "it can drive the robot and save or load model files here. There is no login.",
            file=sys.stderr,
            flush=True,
        )
    if args.load and not Path(args.load).is_file():
        print(f"error: --load: no such file {args.load}", file=sys.stderr)
        return 2
    try:
        sock = _bind(args.host, args.port)
    except OSError as exc:
        print(f"error: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2

    def factory() -> TeachSession:
        session = TeachSession(
            args.out,
            world=args.world,
            model=args.load,
            seed=args.seed,
            env=args.env,
            autopilot=args.autopilot,
            overwrite=args.overwrite,
            argv=["aara", "teach", *(sys.argv[1:] if argv is None else argv)],
        )
        session.speed = args.speed
        session.paused = args.paused
        return session

    runner = SessionRunner(factory)
    print(f"Starting the {args.world} world ...", flush=True)
    try:
        runner.start()
    except (OSError, ValueError) as exc:  # a run folder that exists, a bad model file
        sock.close()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{port}/"
    # started already; stopped when the server stops
    app = create_app(runner, manage=True, any_host=not _is_loopback(args.host))
    config = uvicorn.Config(
        app, log_level="warning", lifespan="on", timeout_graceful_shutdown=3, ws="auto"
    )
    server = uvicorn.Server(config)
    print(f"aara teach: open {url} in a browser (Ctrl-C to stop)", flush=True)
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
