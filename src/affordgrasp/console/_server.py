"""The console's web server: a Starlette app on uvicorn, run on a thread beside the robot loop.

Routes: ``/ws`` (the websocket: commands in, offers, state, log, clouds and the robot's joint
states out), ``/schema.json`` (every message's JSON schema), ``/image/{look}.png`` (the current
look's camera image), ``/robot/armar6.urdf`` and ``/robot/mesh/NAME`` (the robot's model for
the view, made from the ``armar`` package at run time: ``_robot_model``), ``/``
(the page: ``console/web/index.html``, the token written into it), ``/page/NAME.js`` (the
page's own modules) and ``/vendor/PACKAGE/...`` (the npm packages' modules the page uses, from
``web/node_modules``, which ``make install`` fills with ``npm ci``; ``_modules.SERVED`` says
which parts of them).

The page's modules load through an import map that names each of them with the token in its
query (``_modules.ModuleMap``), since a module's imports drop the query it was loaded with; the
gate stays the same for them.

The console commands a robot, so every request, HTTP or websocket, must carry the token, as
``?token=`` or an ``Authorization: Bearer`` header; without it the answer is 401 and nothing
else (a websocket is refused at the handshake, before it is accepted). A websocket whose
``Origin`` is not the server's own is refused too (403): a page from another site must not
command the robot through the operator's browser.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import itertools
import secrets
import threading
from collections.abc import AsyncIterator, Sequence
from pathlib import Path
from urllib.parse import parse_qs, quote

import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.types import ASGIApp, Receive, Scope, Send
from starlette.websockets import WebSocket, WebSocketDisconnect

from affordgrasp.console._messages import (
    MessageError,
    OfferMessage,
    RefusedMessage,
    ServerMessage,
    dump,
    message_schema,
    parse_client,
)
from affordgrasp.console._modules import (
    SERVED,
    ModuleMap,
    page_file,
    page_module_names,
    vendor_path,
)
from affordgrasp.console._operator import ConsoleOperator
from affordgrasp.console._robot_model import MESH_PATH, URDF_PATH, ViewModelError, view_model
from affordgrasp.console._stream import CloudStream, CropRegion
from affordgrasp.errors import InputError

HEARTBEAT_S = 2.0  # a state message this often, so a page tells a quiet link from a dead one
QUEUE_SIZE = 1000  # messages waiting for one client before it starts again from a snapshot
LOOPBACK = ("127.0.0.1", "localhost", "::1")
# The npm modules the page loads (web/package.json), beside src/ in the source tree.
WEB_MODULES = Path(__file__).resolve().parents[3] / "web" / "node_modules"


def token_of(scope: Scope) -> str | None:
    """The token a request carries: ``Authorization: Bearer T`` first, else ``?token=T``."""
    for name, value in scope.get("headers", []):
        if name == b"authorization":
            scheme, _, token = value.decode("latin-1").partition(" ")
            if scheme.lower() == "bearer" and token.strip():
                return token.strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    values = query.get("token")
    return values[0] if values else None


def origin_of(scope: Scope) -> str | None:
    for name, value in scope.get("headers", []):
        if name == b"origin":
            return str(value.decode("latin-1"))
    return None


class _Gate:
    """Refuses every request without the right token (401), and websockets from another
    origin (403), before the app sees them."""

    def __init__(self, app: ASGIApp, server: ConsoleServer) -> None:
        self.app, self.server = app, server

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)  # lifespan
            return
        given = token_of(scope)
        if given is None or not secrets.compare_digest(
            given.encode("utf-8"), self.server.token.encode("utf-8")
        ):
            await self._deny(scope, receive, send, 401, "unauthorized")
            return
        origin = origin_of(scope)
        websocket = scope["type"] == "websocket"
        if websocket and origin is not None and origin not in self.server.origins():
            await self._deny(scope, receive, send, 403, "origin refused")
            return
        await self.app(scope, receive, send)

    async def _deny(
        self, scope: Scope, receive: Receive, send: Send, status: int, text: str
    ) -> None:
        headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
        response = PlainTextResponse(text, status_code=status, headers=headers)
        if scope["type"] == "http" or "websocket.http.response" in scope.get("extensions", {}):
            await response(scope, receive, send)
        else:  # a server without the denial extension: closed before accepting (its 403)
            await send({"type": "websocket.close", "code": 1008})


class ConsoleServer:
    """The console's server for one operator, run by uvicorn on a thread of its own.

    Args:
        operator: The operator the pages are (its commands in, its messages out).
        host: Address to bind; loopback unless told otherwise (see the README on reaching it
            from another machine).
        port: TCP port; 0 takes a free one (``port`` says which once started).
        token: What every request must carry; None generates one.
        voxel: Downsampling grid of the clouds sent, m.
        crop: The part of the view the clouds keep (``_stream.CropRegion``: the known boxes,
            with a margin); None sends the whole view. A server started before the cell is
            built is given it with :meth:`crop_to`.
        web_modules: The npm ``node_modules`` folder the page's packages are served from
            (default: the source tree's ``web/node_modules``, which ``make install`` fills).
        allow_origins: Other origins a websocket may come from, as ``https://host[:port]``:
            a reverse proxy's that terminates TLS and serves the page under its own name.
        queue_size: Messages waiting for one client (a slow link) beyond which what waits is
            dropped and the client is sent what is current instead, as on reconnecting.

    Attributes:
        token: The token.
        port: The port it listens on (known once started).
    """

    def __init__(
        self,
        operator: ConsoleOperator,
        *,
        host: str = "127.0.0.1",
        port: int = 8000,
        token: str | None = None,
        voxel: float = 0.01,
        crop: CropRegion | None = None,
        web_modules: Path | None = None,
        allow_origins: Sequence[str] = (),
        queue_size: int = QUEUE_SIZE,
    ) -> None:
        if not 0 <= port < 65536:
            raise InputError(f"a TCP port is 0-65535, got {port}")
        for o in allow_origins:
            scheme, sep, rest = o.partition("://")
            if scheme not in ("http", "https") or not sep or not rest or "/" in rest:
                raise InputError(
                    f"an allowed origin is scheme://host[:port] with http or https and no path, "
                    f"got {o!r} (e.g. https://robot.example.org, the reverse proxy's address)"
                )
        self.allow_origins = tuple(allow_origins)
        if queue_size < 16:
            raise InputError(
                f"queue_size must be at least 16 (a snapshot's messages), got {queue_size}"
            )
        self.queue_size = int(queue_size)
        if token is not None and not token.strip():
            raise InputError("the token must not be empty; leave it out to have one generated")
        self.operator = operator
        self.host, self.port = host, port
        self.token = token if token is not None else secrets.token_urlsafe(24)
        self.stream = CloudStream(voxel=voxel, crop=crop)
        if web_modules is not None and not Path(web_modules).is_dir():
            raise InputError(
                f"no such folder for the page's npm packages: {web_modules} "
                "(npm ci on web/package-lock.json makes it)"
            )
        self.web_modules = Path(web_modules) if web_modules is not None else WEB_MODULES
        self._clients: dict[str, asyncio.Queue[str | bytes]] = {}
        self._names = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None
        self._cloud_look = -1
        self._image: tuple[int, bytes] | None = None
        self._modules: ModuleMap | None = None
        self.app = _Gate(
            Starlette(
                routes=[
                    Route("/", self._index),
                    Route("/page/{name}", self._module),
                    Route("/vendor/{path:path}", self._vendor),
                    Route("/schema.json", self._schema),
                    Route("/image/{look:int}.png", self._image_png),
                    Route(URDF_PATH, self._robot_urdf),
                    Route(MESH_PATH + "{name}", self._robot_mesh),
                    WebSocketRoute("/ws", self._ws),
                ],
                lifespan=self._lifespan,
            ),
            self,
        )
        operator.attach(self._publish)

    def __repr__(self) -> str:
        return f"ConsoleServer(host={self.host!r}, port={self.port}, clients={len(self._clients)})"

    @property
    def url(self) -> str:
        """The ready-to-open address, token included."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/?token={self.token}"

    def origins(self) -> set[str]:
        """The origins a websocket may come from: the server's own (on loopback, under
        either name) and ``allow_origins`` (a reverse proxy's, which serves the page)."""
        names = LOOPBACK[:2] if self.host in LOOPBACK else (self.host,)
        return {f"http://{n}:{self.port}" for n in names} | set(self.allow_origins)

    @property
    def modules(self) -> ModuleMap:
        """The page's module graph (found on first use): ``missing`` lists what the page
        imports but is not installed."""
        if self._modules is None:
            self._modules = ModuleMap.build(self.web_modules)
        return self._modules

    def crop_to(self, crop: CropRegion | None) -> None:
        """Crop the clouds sent from now on to ``crop`` (None: the whole view); the next look's
        cloud is sent whatever it holds."""
        self.stream = CloudStream(
            voxel=self.stream.voxel,
            crop=crop,
            threshold=self.stream.threshold,
            tolerance=self.stream.tolerance,
        )

    # --- running ----------------------------------------------------------------------------

    def start(self, *, timeout_s: float = 10.0) -> None:
        """Serve on a thread of its own; returns once it listens."""
        config = uvicorn.Config(
            self.app, host=self.host, port=self.port, log_level="warning", ws="websockets-sansio"
        )
        config.timeout_graceful_shutdown = 2
        self._server = server = uvicorn.Server(config)
        self._thread = threading.Thread(target=server.run, daemon=True, name="console-server")
        self._thread.start()
        for _ in range(int(timeout_s / 0.02)):
            if server.started or not self._thread.is_alive():
                break
            threading.Event().wait(0.02)
        if not server.started:
            raise InputError(f"the console could not listen on {self.host}:{self.port}")
        self.port = server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        """The operator is told the console shuts down (a waiting decision becomes Stop),
        then the server stops."""
        self.operator.close()
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10)

    @contextlib.asynccontextmanager
    async def _lifespan(self, app: Starlette) -> AsyncIterator[None]:
        self._loop = asyncio.get_running_loop()
        beat = asyncio.create_task(self._heartbeat())
        yield
        beat.cancel()
        self._loop = None

    async def _heartbeat(self) -> None:
        """The state (with the server's clock) to every page every ``HEARTBEAT_S``: while the
        robot waits for a decision nothing else is sent, and the page must still see that its
        link is alive and how old what it shows is."""
        while True:
            await asyncio.sleep(HEARTBEAT_S)
            if self._clients:
                self._deliver([dump(self.operator.state())], None)

    # --- messages out -----------------------------------------------------------------------

    def _publish(self, message: ServerMessage, to: str | None) -> None:
        """From any thread: ``message`` to client ``to`` or to all; with an offer of a new
        look, its cloud too if it changed."""
        loop = self._loop
        if loop is None:
            return
        items: list[str | bytes] = [dump(message)]
        offer = self.operator.offer
        if (
            isinstance(message, OfferMessage)
            and offer is not None
            and offer.look != self._cloud_look
        ):
            self._cloud_look = offer.look
            c = offer.cloud_robot
            sent = self.stream.update(c.points, c.colors, look=offer.look)
            if sent is not None:
                items += [dump(sent[0]), sent[1]]
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(self._deliver, items, to)

    def _deliver(self, items: list[str | bytes], to: str | None) -> None:
        for name, queue in list(self._clients.items()):
            if to is not None and name != to:
                continue
            try:
                for item in items:
                    queue.put_nowait(item)
            except asyncio.QueueFull:
                # A client this far behind starts again from what is current, as on reconnecting.
                while not queue.empty():
                    queue.get_nowait()
                self._welcome(queue)

    # --- routes -----------------------------------------------------------------------------

    async def _index(self, request: Request) -> Response:
        """The page, with the token (percent-encoded: safe in HTML, JSON and URLs alike) in its
        import map and for its websocket."""
        imports = self.modules.import_map(self.token)
        html = page_file("index.html").replace("{{importmap}}", imports)
        html = html.replace("{{token}}", quote(self.token, safe=""))
        return Response(html, media_type="text/html", headers={"Cache-Control": "no-store"})

    async def _module(self, request: Request) -> Response:
        name = str(request.path_params["name"])
        if name not in page_module_names():
            return PlainTextResponse(f"no such module of the page: {name}", 404)
        return Response(page_file(name), media_type="text/javascript")

    async def _vendor(self, request: Request) -> Response:
        """A module of an npm package the page uses: only the parts ``_modules.SERVED`` names."""
        rel = str(request.path_params["path"])
        package = rel.partition("/")[0]
        if package in SERVED and not (self.web_modules / package).is_dir():
            return PlainTextResponse(
                f"{package} is not installed in {self.web_modules}: run make install "
                "(npm ci --prefix web), or name the folder with --web-modules",
                503,
            )
        path = vendor_path(self.web_modules, rel)
        if path is None:
            return PlainTextResponse(f"no such module served: {rel}", 404)
        return FileResponse(path, media_type="text/javascript")

    async def _schema(self, request: Request) -> Response:
        return JSONResponse(message_schema())

    async def _image_png(self, request: Request) -> Response:
        look = int(request.path_params["look"])
        offer = self.operator.offer
        if offer is None or offer.look != look or offer.frame.rgb is None:
            return PlainTextResponse(f"no image of look {look}: not the current look", 404)
        if self._image is None or self._image[0] != look:
            buffer = io.BytesIO()
            offer.frame.rgb.save(buffer, format="PNG")
            self._image = (look, buffer.getvalue())
        return Response(self._image[1], media_type="image/png")

    async def _robot_urdf(self, request: Request) -> Response:
        """The view's URDF of ARMAR-6 (``_robot_model``); 503 saying why when the ``armar``
        package is missing."""
        try:
            model = view_model()
        except ViewModelError as e:
            return PlainTextResponse(str(e), 503)
        return Response(model.urdf, media_type="application/xml")

    async def _robot_mesh(self, request: Request) -> Response:
        """A mesh the view's URDF names, from the installed package; any other name is 404."""
        name = str(request.path_params["name"])
        try:
            path = view_model().mesh_file(name)
        except ViewModelError as e:
            return PlainTextResponse(str(e), 503)
        if path is None:
            return PlainTextResponse(f"no such mesh of the robot's model: {name}", 404)
        kind = "model/stl" if path.suffix.lower() == ".stl" else "model/obj"
        headers = {"Cache-Control": "private, max-age=3600"}  # the package's files do not change
        return FileResponse(path, media_type=kind, headers=headers)

    async def _ws(self, websocket: WebSocket) -> None:
        await websocket.accept()
        name = f"client {next(self._names)}"
        queue: asyncio.Queue[str | bytes] = asyncio.Queue(self.queue_size)
        self._welcome(queue)
        self._clients[name] = queue
        self.operator.set_clients(len(self._clients))
        sender = asyncio.create_task(self._send(websocket, queue))
        try:
            while True:
                event = await websocket.receive()
                if event["type"] == "websocket.disconnect":
                    break
                text = event.get("text")
                if text is None:
                    reply: RefusedMessage | None = RefusedMessage(
                        reason="commands are JSON text messages, not binary"
                    )
                else:
                    try:
                        reply = self.operator.submit(parse_client(text), name)
                    except MessageError as e:
                        reply = RefusedMessage(reason=str(e), of=e.of)
                if reply is not None:
                    queue.put_nowait(dump(reply))
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            del self._clients[name]
            self.operator.set_clients(len(self._clients))

    def _welcome(self, queue: asyncio.Queue[str | bytes]) -> None:
        """What is current, for a client that (re)connects: the operator's snapshot and the
        latest cloud."""
        for m in self.operator.snapshot():
            queue.put_nowait(dump(m))
        if self.stream.latest is not None:
            queue.put_nowait(dump(self.stream.latest[0]))
            queue.put_nowait(self.stream.latest[1])

    async def _send(self, websocket: WebSocket, queue: asyncio.Queue[str | bytes]) -> None:
        with contextlib.suppress(WebSocketDisconnect, RuntimeError):
            while True:
                item = await queue.get()
                if isinstance(item, bytes):
                    await websocket.send_bytes(item)
                else:
                    await websocket.send_text(item)
