"""The page's HTTP server (aiohttp): the page and its assets, a WebSocket per page, controls.

`GET /` is the page, `/view.js` and `/view.css` its assets (package data, no build step, no
CDN), `/ws?robot=ID` the WebSocket of one robot's `Hub`, `/robots` the robots served and
`/snapshot?robot=ID` the newest snapshot as JSON (for scripts). On a WebSocket the server
sends the scene first, then snapshots, at most `max_hz` a second (latest-value: the newest
when the page is ready for one); the page may send control messages (`Control`) that the
simulator's `Controls` apply, answered with `{"type": "control", "ok": ..., ...}`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from importlib import resources
from typing import Annotated, Literal, Protocol

from aiohttp import WSMsgType, web
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from controller.view.hub import Hub
from controller.view.state import Json
from protocol.errors import KheperaError

log = logging.getLogger(__name__)
MAX_HZ = 30.0  # snapshots per second and page, at most
# Generous: lock-step training or the ground truth's rollouts may hold the event loop for many
# seconds, and a page must not be dropped for that.
HEARTBEAT_S = 120.0
ASSETS = {"index.html": "text/html", "view.js": "text/javascript", "view.css": "text/css"}


class ViewError(KheperaError, OSError):
    """The view cannot be served as asked (e.g. its port is taken)."""


class ControlRejected(KheperaError, ValueError):
    """A control message that cannot be applied (its message is sent back to the page)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class Pause(_Strict):
    cmd: Literal["pause", "resume", "step"]


class Speed(_Strict):
    cmd: Literal["speed"]
    factor: float = Field(ge=0.0, le=1000.0)  # 0: as fast as the CPU allows (in process)


class Place(_Strict):
    cmd: Literal["place"]
    x: float = Field(allow_inf_nan=False)
    y: float = Field(allow_inf_nan=False)
    theta: float | None = Field(default=None, allow_inf_nan=False)


Control = Annotated[Pause | Speed | Place, Field(discriminator="cmd")]
CONTROL = TypeAdapter(Control)


class Controls(Protocol):
    """What a simulator lets the page do; `apply` raises `ControlRejected`."""

    def apply(self, control: Pause | Speed | Place) -> None: ...


class ViewServer:
    """Serves `hubs` (robot id → Hub) on `host`:`port` (0: a free one). `async with`."""

    def __init__(self, hubs: dict[str, Hub], host: str, port: int,
                 controls: Controls | None = None, max_hz: float = MAX_HZ) -> None:
        self.hubs, self.host, self.port = hubs, host, port
        self.controls = controls
        self.period = 1.0 / max_hz
        self.pages = 0  # open now, every robot
        self._runner: web.AppRunner | None = None
        self._sockets: set[web.WebSocketResponse] = set()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self._asset)
        app.router.add_get("/robots", self._robots)
        app.router.add_get("/snapshot", self._snapshot)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/{name}", self._asset)
        return app

    async def start(self) -> str:
        runner = web.AppRunner(self.app(), access_log=None, handle_signals=False,
                               shutdown_timeout=0.5)
        await runner.setup()
        site = web.TCPSite(runner, self.host, self.port)
        try:
            await site.start()
        except OSError as exc:
            await runner.cleanup()
            raise ViewError(f"--view {self.host}:{self.port}: cannot listen "
                            f"({exc.strerror or exc})") from None
        self._runner = runner
        server = site._server  # the port actually bound (port 0: a free one)
        sockets = getattr(server, "sockets", None) or []
        if sockets:
            self.port = int(sockets[0].getsockname()[1])
        return self.url

    async def close(self) -> None:
        for ws in list(self._sockets):
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.close(), 0.5)
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    async def __aenter__(self) -> ViewServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # --- handlers --------------------------------------------------------------------------
    async def _asset(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info.get("name", "index.html")
        if name == "favicon.ico":
            return web.Response(status=204)
        if name not in ASSETS:
            raise web.HTTPNotFound()
        body = resources.files("controller.view").joinpath("assets", name).read_bytes()
        return web.Response(body=body, content_type=ASSETS[name], charset="utf-8",
                            headers={"Cache-Control": "no-cache"})

    async def _robots(self, request: web.Request) -> web.StreamResponse:
        return web.json_response(sorted(self.hubs))

    def _hub(self, request: web.Request) -> Hub:
        robot = request.query.get("robot")
        if robot is None and self.hubs:
            robot = sorted(self.hubs)[0]
        hub = self.hubs.get(robot or "")
        if hub is None:
            raise web.HTTPNotFound(text=f"no robot {robot!r}; robots: {sorted(self.hubs)}")
        return hub

    async def _snapshot(self, request: web.Request) -> web.StreamResponse:
        latest = self._hub(request).text()
        if latest is None:
            return web.json_response(None)
        return web.Response(text=latest[1], content_type="application/json")

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        hub = self._hub(request)
        # uncompressed: a snapshot is small and deflating it would cost the loop CPU time
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT_S, compress=False)
        await ws.prepare(request)
        self._sockets.add(ws)
        self.pages += 1
        hub.clients += 1
        lock = asyncio.Lock()  # one frame at a time on the socket: snapshots and answers
        sender = asyncio.create_task(self._send(ws, hub, lock))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    answer = json.dumps(self._control(msg.data, hub))
                    async with lock:
                        await ws.send_str(answer)
        finally:
            sender.cancel()
            await asyncio.gather(sender, return_exceptions=True)
            hub.clients -= 1
            self.pages -= 1
            self._sockets.discard(ws)
        return ws

    async def _send(self, ws: web.WebSocketResponse, hub: Hub, lock: asyncio.Lock) -> None:
        """Scene, then the newest snapshot whenever there is a newer one, at most one per
        period: a page that reads slowly is sent fewer snapshots, never a backlog."""
        version, scene_version = 0, -1
        try:
            while not ws.closed:
                await hub.wait_newer(version, scene_version)
                if hub.scene_version > scene_version:
                    scene_version = hub.scene_version
                    scene = json.dumps({**hub.scene, "robots": sorted(self.hubs),
                                        "robot_key": _key(self.hubs, hub)})
                    async with lock:
                        await ws.send_str(scene)
                try:
                    latest = hub.text()
                except ValueError as exc:  # a NaN or infinity in a snapshot: skip that one
                    log.warning("view: snapshot %d not sent: %s", hub.version, exc)
                    version = hub.version
                    continue
                if latest is not None and latest[0] > version:
                    version = latest[0]
                    started = time.monotonic()
                    async with lock:
                        await ws.send_str(latest[1])
                    hub.sent += 1
                    await asyncio.sleep(max(0.0, self.period - (time.monotonic() - started)))
        except (ConnectionResetError, RuntimeError) as exc:  # the page went away mid-send
            log.debug("view page closed: %s", exc)

    def _control(self, text: str, hub: Hub) -> Json:
        try:
            control = CONTROL.validate_json(text)
        except ValidationError as exc:
            return {"type": "control", "ok": False,
                    "error": f"invalid control: {exc.errors()[0]['msg']}"}
        if self.controls is None:
            return {"type": "control", "ok": False, "error": "this run takes no controls"}
        try:
            self.controls.apply(control)
        except ControlRejected as exc:
            return {"type": "control", "ok": False, "cmd": control.cmd, "error": str(exc)}
        hub.touch()  # the page sees the new state (paused, speed, pose) at once
        return {"type": "control", "ok": True, "cmd": control.cmd}


def _key(hubs: dict[str, Hub], hub: Hub) -> str:
    return next((k for k, v in hubs.items() if v is hub), "")


def parse_view(text: str) -> tuple[str, int]:
    """`HOST:PORT` of `--view` (port 0: any free one)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        from controller.experiments.errors import InputError
        raise InputError(f"--view: expected HOST:PORT (port 0..65535, 0 = any free), "
                         f"got {text!r}")
    return host.strip("[]"), int(port)
