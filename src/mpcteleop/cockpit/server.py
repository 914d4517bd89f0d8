"""The cockpit's web server: the page, and one WebSocket per page, under uvicorn.

- ``GET /`` serves the page, ``/static/...`` its script and style (package data);
  ``/ws`` is the WebSocket. Nothing else is served.
- The Host header must name the server (a DNS-rebinding page cannot reach it), and every
  browser-facing route checks the Origin: a page route with a foreign Origin gets 403, and
  a WebSocket needs an Origin of this server.
- The first page connected drives; the others are read-only viewers (their inputs and
  controls are refused with an error). When the driver leaves, the hand lets go at once (the
  robot is held) and the next page to connect drives.
- Every message is validated (:mod:`.schema`) and rate limited; a bad one gets an
  ``{"type": "error"}`` reply and changes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Awaitable, Callable, MutableMapping
from importlib import resources
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from ..avoidance.registry import ASSISTS
from ..errors import ProtocolError
from .schema import ConfigMessage, ControlMessage, InputMessage, RateLimiter, parse_message
from .session import DriveSession

__all__ = ["Hub", "build_app", "static_dir"]

_QUEUE_FRAMES = 8  # frames waiting for a slow page beyond this are dropped (never the world)

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def static_dir() -> Path:
    """The page's files (package data)."""
    return Path(str(resources.files("mpcteleop.cockpit") / "static"))


class Hub:
    """The connected pages, their outgoing queues, and who drives."""

    def __init__(self) -> None:
        self.loop: asyncio.AbstractEventLoop | None = None
        self.queues: dict[int, asyncio.Queue[str]] = {}
        self.driver: int | None = None

    def broadcast_threadsafe(self, text: str) -> None:
        """Called by the simulation thread: queue ``text`` for every page."""
        if self.loop is not None and not self.loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop is shutting down
                self.loop.call_soon_threadsafe(self._broadcast, text)

    def _broadcast(self, text: str) -> None:
        droppable = text.startswith('{"type": "frame"')
        for q in self.queues.values():
            if droppable and q.qsize() >= _QUEUE_FRAMES:
                continue
            q.put_nowait(text)


class _OriginCheck:
    """Refuses a request whose Origin is not this server (WebSockets must send one)."""

    def __init__(self, app: ASGIApp, allowed: set[str]) -> None:
        self.app, self.allowed = app, allowed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket"):
            headers = dict(scope.get("headers", []))
            origin = headers.get(b"origin", b"").decode("latin-1")
            refused = origin not in self.allowed and (origin or scope["type"] == "websocket")
            if refused:
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008})
                    return
                await PlainTextResponse("Origin not allowed", status_code=403)(scope, receive, send)
                return
        await self.app(scope, receive, send)


def build_app(session: DriveSession, hub: Hub, host: str, port: int) -> Starlette:
    """The Starlette app serving ``session`` on ``host:port``."""
    names = {host, "127.0.0.1", "localhost"} if host in ("127.0.0.1", "localhost") else {host}
    origins = {f"http://{n}:{port}" for n in names}
    workspace = session.setup.params.master.workspace

    async def index(request: Request) -> Response:
        return FileResponse(static_dir() / "index.html", headers={"Cache-Control": "no-store"})

    async def ws(socket: WebSocket) -> None:
        await socket.accept()
        me = id(socket)
        out: asyncio.Queue[str] = asyncio.Queue()
        if hub.driver is None:
            hub.driver = me
        role = "driver" if hub.driver == me else "viewer"
        out.put_nowait(json.dumps(session.hello(role)))
        out.put_nowait(session.world_text)
        hub.queues[me] = out
        sender = asyncio.create_task(_pump(socket, out))
        limiter = RateLimiter()
        try:
            while True:
                raw = await socket.receive()
                if raw["type"] == "websocket.disconnect":
                    break
                data: str | bytes | None = raw.get("text")
                if data is None:
                    data = raw.get("bytes") or b""
                reply = _handle(data, me == hub.driver, limiter, session, workspace)
                if reply is not None:
                    out.put_nowait(json.dumps({"type": "error", "error": reply}))
        except WebSocketDisconnect:
            pass
        finally:
            hub.queues.pop(me, None)
            sender.cancel()
            if hub.driver == me:
                hub.driver = None
                session.operator.release()

    async def no_icon(request: Request) -> Response:
        return Response(status_code=204)

    routes = [
        Route("/", index),
        Route("/favicon.ico", no_icon),
        Mount("/static", app=StaticFiles(directory=static_dir()), name="static"),
        WebSocketRoute("/ws", ws),
    ]
    app = Starlette(
        routes=routes,
        middleware=[
            Middleware(TrustedHostMiddleware, allowed_hosts=sorted(names)),
            Middleware(_OriginCheck, allowed=origins),
        ],
    )

    @contextlib.asynccontextmanager
    async def lifespan(_: Starlette) -> Any:
        hub.loop = asyncio.get_running_loop()
        yield

    app.router.lifespan_context = lifespan
    return app


def _handle(
    data: str | bytes,
    driving: bool,
    limiter: RateLimiter,
    session: DriveSession,
    workspace: tuple[float, float, float],
) -> str | None:
    """Validate and apply one message; the error text to reply, or None."""
    if not limiter.allow():
        return "rate limit: too many messages, this one was dropped"
    try:
        msg = parse_message(data, workspace, session.setup.worlds, ASSISTS)
    except ProtocolError as exc:
        return str(exc)
    if not driving:
        return "read-only: another page drives"
    if isinstance(msg, InputMessage):
        session.operator.set_input(msg.cursor, msg.clutch, msg.hidden, msg.seq)
    elif isinstance(msg, ControlMessage | ConfigMessage):
        session.submit(msg)
    return None


async def _pump(socket: WebSocket, out: asyncio.Queue[str]) -> None:
    with contextlib.suppress(Exception):  # the page went away; the reader ends the rest
        while True:
            await socket.send_text(await out.get())
