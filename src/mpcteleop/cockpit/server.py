"""The cockpit's web server: the page, and one WebSocket per page, under uvicorn.

- ``GET /`` serves the page, ``/static/...`` its script and style (package data);
  ``/ws`` is the WebSocket. Nothing else is served.
- The Host header must name the server (a DNS-rebinding page cannot reach it), and every
  browser-facing route checks the Origin: a page route with a foreign Origin gets 403, and
  a WebSocket needs an Origin of this server.
- The first page connected drives; the others are read-only viewers (their inputs and
  controls are refused with an error). When the driver leaves, the hand lets go at once (the
  robot is held) and the seat is free: every page is told (``{"type": "role"}``), a viewer
  takes control with ``{"type": "control", "action": "take"}`` (its "Take control" button),
  and a page that connects while no page drives drives. Control is taken, never handed: a
  page that only watches (a second screen, a supervisor) does not start driving unasked.
- Every message is validated (:mod:`.schema`) and rate limited; a bad one gets an
  ``{"type": "error"}`` reply and changes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
from collections.abc import Awaitable, Callable, MutableMapping
from importlib import resources
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from ..avoidance.registry import ASSISTS
from ..errors import ProtocolError
from .hosts import host_names, host_of, origins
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
    """The connected pages (numbered in the order they came), their queues, and who drives."""

    def __init__(self) -> None:
        self.loop: asyncio.AbstractEventLoop | None = None
        self.queues: dict[int, asyncio.Queue[str]] = {}
        self.driver: int | None = None
        self._numbers = itertools.count(1)

    def join(self) -> tuple[int, asyncio.Queue[str]]:
        """A new page: its number and queue; it drives if no page does."""
        me = next(self._numbers)
        self.queues[me] = asyncio.Queue()
        if self.driver is None:
            self.driver = me
        return me, self.queues[me]

    def role(self, me: int) -> str:
        """'driver' or 'viewer'."""
        return "driver" if self.driver == me else "viewer"

    def take(self, me: int) -> bool:
        """Page ``me`` takes control if no page drives (True), or already drives."""
        if self.driver is None:
            self.driver = me
        return self.driver == me

    def leave(self, me: int) -> bool:
        """Page ``me`` went away; whether it was the driver (the seat is then free)."""
        self.queues.pop(me, None)
        if self.driver != me:
            return False
        self.driver = None
        return True

    def tell_roles(self) -> None:
        """Send every page its role and whether a page drives (a viewer may take control
        only when none does)."""
        for me, q in self.queues.items():
            q.put_nowait(
                json.dumps(
                    {"type": "role", "role": self.role(me), "driven": self.driver is not None}
                )
            )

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


class _Gate:
    """Refuses a request whose Host is not this server's (400) or whose Origin is not a page
    of this server (403; a WebSocket must send one): :mod:`.hosts`."""

    def __init__(self, app: ASGIApp, names: set[str], allowed: set[str]) -> None:
        self.app, self.names, self.allowed = app, names, allowed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] in ("http", "websocket"):
            headers = dict(scope.get("headers", []))
            host = host_of(headers.get(b"host", b"").decode("latin-1"))
            origin = headers.get(b"origin", b"").decode("latin-1")
            refused = None
            if host not in self.names:
                refused = PlainTextResponse("Invalid host header", status_code=400)
            elif origin not in self.allowed and (origin or scope["type"] == "websocket"):
                refused = PlainTextResponse("Origin not allowed", status_code=403)
            if refused is not None:
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008})
                else:
                    await refused(scope, receive, send)
                return
        await self.app(scope, receive, send)


def build_app(session: DriveSession, hub: Hub, host: str, port: int) -> Starlette:
    """The Starlette app serving ``session`` on ``host:port``."""
    names = host_names(host)
    workspace = session.setup.params.master.workspace

    async def index(request: Request) -> Response:
        return FileResponse(static_dir() / "index.html", headers={"Cache-Control": "no-store"})

    async def ws(socket: WebSocket) -> None:
        await socket.accept()
        me, out = hub.join()
        out.put_nowait(json.dumps(session.hello(hub.role(me))))
        out.put_nowait(session.world_text)
        hub.tell_roles()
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
                reply = _handle(data, me, hub, limiter, session, workspace)
                if reply is not None:
                    out.put_nowait(json.dumps({"type": "error", "error": reply}))
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            if hub.leave(me):
                session.operator.release()  # the hand lets go at once: the robot is held
            hub.tell_roles()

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
        middleware=[Middleware(_Gate, names=names, allowed=origins(names, port))],
    )

    @contextlib.asynccontextmanager
    async def lifespan(_: Starlette) -> Any:
        hub.loop = asyncio.get_running_loop()
        yield

    app.router.lifespan_context = lifespan
    return app


def _handle(
    data: str | bytes,
    me: int,
    hub: Hub,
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
    if isinstance(msg, ControlMessage) and msg.action == "take":
        if not hub.take(me):
            return "read-only: another page drives"
        hub.tell_roles()
        return None
    if hub.driver != me:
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
