"""``fm2gcs web``: one page that shows the fleets on the bus, served by aiohttp (an asyncio HTTP and
WebSocket server in one well-kept library, no second server process: the service's own event-loop style).

Routes: ``/`` the page (its own HTML, CSS and JavaScript from ``static/``, nothing from the internet);
``POST /login`` (the web server's password, from its file) sets a session cookie; with it, ``/ws`` pushes
the latest snapshot of :class:`gcs.web.fleet_view.FleetView` at ``rate_hz`` whenever it changed (the page
draws the latest, nothing queues), and ``POST /api/command`` sends hold, land or return for a vehicle, or
abort for a flight, as the service's own request over the bus (the broker's ACL and the service decide);
``/map/<fleet>.png`` is the hillshade of the ground that fleet's flight flies over (:mod:`gcs.web.map_layer`).
Without the cookie, every route but the page and the login answers 401. Nothing here speaks MAVLink.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import re
import secrets
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path

from aiohttp import WSMsgType, web

from gcs.service.config import BrokerConfig
from gcs.web.bus_listener import BusListener
from gcs.web.fleet_view import FleetView
from gcs.web.map_layer import map_png

logger = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
COOKIE = "fm2gcs_session"
MAX_SESSIONS = 64
MAX_BODY_BYTES = 4096
FLEET = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
FLIGHT = re.compile(r"^[\x21-\x7e]{1,80}$")


@dataclass(frozen=True)
class WebConfig:
    """How the web server runs: the fleets it shows, where it listens, its broker login, its password
    (read from a file at start) and how often the page is sent a new state."""

    fleets: tuple[str, ...]
    host: str = "127.0.0.1"
    port: int = 8080
    broker: BrokerConfig = BrokerConfig()
    password: str = ""
    rate_hz: float = 5.0


def check_command(body, fleets) -> tuple[str, dict]:
    """``(fleet, request)`` of a command the page sent, checked as a bus request is (ValueError saying why)."""
    if not isinstance(body, dict) or set(body) - {"fleet", "action", "vehicle", "flight"}:
        raise ValueError("a command is an object of fleet, action and vehicle or flight")
    fleet, action = body.get("fleet"), body.get("action")
    if not (isinstance(fleet, str) and FLEET.match(fleet) and fleet in fleets):
        raise ValueError("no such fleet on this page")
    if action in ("hold", "land", "return"):
        v = body.get("vehicle")
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 255 or "flight" in body:
            raise ValueError(f"{action}: vehicle must be a system id from 1 to 255")
        return fleet, {"action": action, "vehicle": v}
    if action == "abort":
        f = body.get("flight")
        if not (isinstance(f, str) and FLIGHT.match(f)) or "vehicle" in body:
            raise ValueError("abort: flight must be a flight id")
        return fleet, {"action": "abort", "flight": f}
    raise ValueError("action must be hold, land, return or abort")


class WebServer:
    """The page, its login, its live state and its commands (see the module)."""

    def __init__(self, cfg: WebConfig) -> None:
        if not cfg.password:
            raise ValueError("the web server needs a password")
        self.cfg = cfg
        self.view = FleetView(list(cfg.fleets))
        self.bus = BusListener(cfg.broker, self.view)
        self.sessions: set[str] = set()
        self.app = web.Application(client_max_size=MAX_BODY_BYTES)
        self.app.add_routes([web.get("/", self._page), web.get("/static/{name}", self._static),
                             web.post("/login", self._login), web.get("/ws", self._ws),
                             web.get("/api/snapshot", self._snapshot), web.post("/api/command", self._command),
                             web.get("/map/{fleet}.png", self._map_png)])
        self._png_cache: dict[str, tuple[int, bytes]] = {}  # fleet -> (map version, its hillshade)

    def _logged_in(self, request: web.Request) -> bool:
        token = request.cookies.get(COOKIE, "")
        return any(hmac.compare_digest(token, s) for s in self.sessions)

    async def _page(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _static(self, request: web.Request) -> web.StreamResponse:
        name = request.match_info["name"]
        if name not in ("app.js", "style.css"):
            raise web.HTTPNotFound()
        return web.FileResponse(STATIC / name, headers={"Cache-Control": "no-store"})

    async def _login(self, request: web.Request) -> web.Response:
        try:
            form = await request.post()
        except (ValueError, web.HTTPException):
            raise web.HTTPBadRequest(text="not a form") from None
        password = form.get("password")
        if not isinstance(password, str) or not hmac.compare_digest(password.encode(), self.cfg.password.encode()):
            await asyncio.sleep(0.5)  # a guess costs time
            logger.warning("web: a failed login from %s", request.remote)
            raise web.HTTPUnauthorized(text="wrong password")
        if len(self.sessions) >= MAX_SESSIONS:
            self.sessions.pop()
        token = secrets.token_urlsafe(24)
        self.sessions.add(token)
        resp = web.json_response({"ok": True})
        resp.set_cookie(COOKIE, token, httponly=True, samesite="Strict")
        return resp

    async def _snapshot(self, request: web.Request) -> web.Response:
        if not self._logged_in(request):
            raise web.HTTPUnauthorized(text="log in first")
        return web.json_response(self.view.snapshot())

    async def _map_png(self, request: web.Request) -> web.Response:
        """The hillshade of a watched fleet's map (rendered once per map, off the event loop)."""
        if not self._logged_in(request):
            raise web.HTTPUnauthorized(text="log in first")
        fleet = self.view.fleets.get(request.match_info["fleet"])
        if fleet is None or fleet.map is None:
            raise web.HTTPNotFound(text="no map")
        name, version = request.match_info["fleet"], fleet.map_version
        cached = self._png_cache.get(name)
        if cached is None or cached[0] != version:
            cached = self._png_cache[name] = (version, await asyncio.to_thread(map_png, fleet.map))
        return web.Response(body=cached[1], content_type="image/png", headers={"Cache-Control": "no-store"})

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if not self._logged_in(request):
            raise web.HTTPUnauthorized(text="log in first")
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=1024)
        await ws.prepare(request)
        sent = -1
        reader = asyncio.create_task(self._drain(ws))
        try:
            while not ws.closed and not reader.done():
                if self.view.version != sent:
                    sent = self.view.version
                    await ws.send_str(json.dumps(self.view.snapshot()))  # the latest; a slow page waits here
                await asyncio.sleep(1.0 / self.cfg.rate_hz)
        except (ConnectionResetError, RuntimeError):
            pass  # the page went away
        finally:
            reader.cancel()
            with suppress(asyncio.CancelledError):
                await reader
            await ws.close()
        return ws

    @staticmethod
    async def _drain(ws: web.WebSocketResponse) -> None:
        """Read what the page sends (nothing is acted on: commands go through POST) until it closes."""
        async for msg in ws:
            if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                return

    async def _command(self, request: web.Request) -> web.Response:
        if not self._logged_in(request):
            raise web.HTTPUnauthorized(text="log in first")
        if request.headers.get("X-FM2GCS") != "1":  # a cross-site form cannot set it
            raise web.HTTPForbidden(text="commands come from the page")
        try:
            fleet, body = check_command(json.loads(await request.text()), self.cfg.fleets)
        except (ValueError, UnicodeDecodeError, RecursionError) as e:
            return web.json_response({"status": "error", "detail": str(e)}, status=400)
        logger.info("web: %s to fleet %s from %s", body, fleet, request.remote)
        return web.json_response(await self.bus.request(fleet, body))

    async def run(self) -> None:
        """Serve until cancelled."""
        runner = web.AppRunner(self.app, access_log=None)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.cfg.host, self.cfg.port)
            await site.start()
            logger.info("web: the page is at http://%s:%d/ (fleets %s)", self.cfg.host, self.cfg.port,
                        ", ".join(self.cfg.fleets))
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self.bus.run())
        finally:
            await runner.cleanup()
