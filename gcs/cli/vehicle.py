"""``fm2gcs status`` and ``fm2gcs mission upload|download``: live verbs over one vehicle link."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.signing import SigningKey, signing_timestamp_now
from gcs.vehicles import mission
from gcs.vehicles.link import MavlinkSocket, VehicleLink
from gcs.vehicles.mission import MissionType
from gcs.files.qgc_plan import Plan, load_plan, save_plan
from gcs.report.status_view import render_status

CONNECT_TIMEOUT_S = 10.0


async def _with_vehicle(url: str, sysid: int | None, job, timeout_s: float = CONNECT_TIMEOUT_S,
                        signing: SigningKey | None = None):
    async with MavlinkSocket(url, signing=signing) as sock:
        link = await sock.vehicle(sysid, timeout_s)
        return await job(sock, link)


def status(url: str, sysid: int | None = None, duration_s: float | None = None, refresh_hz: float = 2.0,
           out=sys.stdout, connect_timeout_s: float = CONNECT_TIMEOUT_S, signing: SigningKey | None = None) -> int:
    """Show a vehicle's state, refreshed until Ctrl-C (or ``duration_s``); on a terminal the screen is redrawn."""
    tty = out.isatty()

    async def job(sock: MavlinkSocket, link: VehicleLink) -> int:
        await asyncio.sleep(min(1.0, duration_s or 1.0))  # collect a first full picture
        end = None if duration_s is None else sock.now() + duration_s
        while True:
            lines = render_status(link.telemetry, sock.now(), link.connected, str(sock.spec))
            if tty:
                out.write("\x1b[H\x1b[2J")
            out.write("\n".join(lines) + "\n" + ("" if tty else "\n"))
            out.flush()
            if end is not None and sock.now() >= end:
                return 0
            await asyncio.sleep(1.0 / refresh_hz if tty else 1.0)

    return asyncio.run(_with_vehicle(url, sysid, job, connect_timeout_s, signing))


def upload_plan(path: Path, url: str, sysid: int | None = None,
                connect_timeout_s: float = CONNECT_TIMEOUT_S, signing: SigningKey | None = None) -> list[str]:
    """Upload a ``.plan``'s mission, fence and rally points, each verified by a download; report lines."""
    plan = load_plan(path)

    async def job(sock, link) -> list[str]:
        return await mission.upload_lists(link, plan.mission, plan.fence, plan.rally)

    return asyncio.run(_with_vehicle(url, sysid, job, connect_timeout_s, signing))


def download_plan(url: str, path: Path, sysid: int | None = None,
                  connect_timeout_s: float = CONNECT_TIMEOUT_S, signing: SigningKey | None = None) -> list[str]:
    """Download a vehicle's mission, fence and rally points into a ``.plan``; report lines."""
    async def job(sock, link) -> list[str]:
        got = {k: await mission.download(link, k) for k in MissionType}
        save_plan(Plan(got[MissionType.MISSION], got[MissionType.FENCE], got[MissionType.RALLY], link.telemetry.home),
                  path)
        return [f"vehicle {link.system_id}: {len(got[MissionType.MISSION])} mission items, "
                f"{len(got[MissionType.FENCE])} fence items, {len(got[MissionType.RALLY])} rally points -> {path}"]

    return asyncio.run(_with_vehicle(url, sysid, job, connect_timeout_s, signing))


def setup_signing(url: str, key: SigningKey, sysid: int | None = None, current: SigningKey | None = None,
                  connect_timeout_s: float = CONNECT_TIMEOUT_S) -> list[str]:
    """Give a vehicle its own signing key, derived from the fleet key ``key`` and its system id, with
    SETUP_SIGNING (signed with ``current``'s key for it when the vehicle has one already), then hear it sign
    with the new key; run it over a link you trust, the key travels in the clear."""
    async def job(sock: MavlinkSocket, link: VehicleLink) -> list[str]:
        own = key.for_vehicle(link.system_id)  # its own key: what is signed for it is no use on another
        link.send(M.MAVLink_setup_signing_message(link.system_id, link.component_id, list(own.secret),
                                                  signing_timestamp_now()))
        sock.enable_signing(key)  # from now on only packets signed with the new key are heard
        heard = link.telemetry.heartbeat_t_s
        await link.wait_until(lambda t: t.heartbeat_t_s != heard, 5.0, "heartbeat signed with the new key")
        return [f"vehicle {link.system_id}: signing on, its key id {own.key_id} (of the fleet key {key.key_id})"]

    return asyncio.run(_with_vehicle(url, sysid, job, connect_timeout_s, current))
