"""The mission protocol server of a simulated PX4 vehicle (missions, fences, rally points), as PX4's
``mavlink_mission.cpp`` answered on SITL (``gcs/protocol/px4_behaviour.md``): requests re-sent every
0.26 s, "Operation timeout" after 5 s without progress, busy refusals, frames handed back in their
``_INT`` form, unsupported commands and frames refused at once with the old mission kept."""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs.protocol.mission_item import item_from_message, item_refusal, item_message, legacy_item_message
from gcs.protocol.px4 import PX4_MISSION_FRAMES
from gcs.protocol.px4 import MAVLINK as M
from sim.messages import build_mission_current
from sim.udp_link import SimLink

RE_REQUEST_S = 0.26
TRANSFER_TIMEOUT_S = 5.0


@dataclass
class _Transfer:
    direction: str          # "up" (GCS uploads) or "down"
    mission_type: int
    count: int
    items: list = field(default_factory=list)
    expected: int = 0
    last_progress_s: float = 0.0
    last_request_s: float = 0.0



#: Items a plan of any type may have. PX4 answers NO_SPACE beyond its dataman's room (its size depends
#: on the build; this is the simulator's, not a measured PX4 figure): a count of 65535 takes no memory.
MAX_ITEMS = 2000


class MissionServer:
    """Mission transfers of one vehicle over any of its links (one transfer at a time, as PX4)."""

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle

    def _busy(self, link) -> bool:
        return any(l.transfer is not None for l in self.vehicle.links.values())

    def _mission_ack(self, link, result: int, mission_type: int) -> None:
        if result != M.MAV_MISSION_ACCEPTED:
            link.counters.ignored += 1  # every refusal is counted
        link.send(M.MAVLink_mission_ack_message(*link.peer, result, mission_type))

    def _request_item(self, link, tr: _Transfer, now: float) -> None:
        tr.last_request_s = now
        if link.legacy_items:
            link.send(M.MAVLink_mission_request_message(*link.peer, tr.expected, tr.mission_type))
        else:
            link.send(M.MAVLink_mission_request_int_message(*link.peer, tr.expected, tr.mission_type))

    def _known_type(self, link, msg, allow_all: bool = False) -> bool:
        """False (answered MAV_MISSION_UNSUPPORTED and counted) for a mission type that is not mission,
        fence or rally (or, for a clear, all): as QGroundControl's MockLink answers; nothing is stored."""
        if msg.mission_type in MISSION_TYPES or (allow_all and msg.mission_type == M.MAV_MISSION_TYPE_ALL):
            return True
        self._mission_ack(link, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
        return False

    def on_mission_count(self, link, msg, now) -> None:
        if not self._known_type(link, msg):
            return
        mtype = msg.mission_type
        tr = link.transfer
        if tr is not None and tr.direction == "up":
            if tr.expected == 0:  # PX4: "looks like our MISSION_REQUEST was lost, try again"
                self._request_item(link, tr, now)
                return
            self.vehicle.ap.say("WPM: REJ. CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, mtype)  # a new COUNT mid-upload
            link.transfer = None
            return
        if self._busy(link):
            self.vehicle.ap.say("WPM: REJ. CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, mtype)
            return
        if msg.count > MAX_ITEMS:  # PX4: more than its storage holds
            self._mission_ack(link, M.MAV_MISSION_NO_SPACE, mtype)
            return
        if msg.count == 0:
            self._commit(mtype, [])
            self._mission_ack(link, M.MAV_MISSION_ACCEPTED, mtype)
            return
        link.transfer = _Transfer("up", mtype, msg.count, last_progress_s=now)
        self._request_item(link, link.transfer, now)

    def on_mission_item_int(self, link, msg, now) -> None:
        link.legacy_items = False
        self._item(link, msg, now)

    def on_mission_item(self, link, msg, now) -> None:
        link.legacy_items = True
        self._item(link, msg, now)

    def _item(self, link, msg, now) -> None:
        tr = link.transfer
        if tr is None:
            last = link.last_upload
            if last is not None and last[0] == msg.mission_type and msg.seq == last[1] - 1:
                # PX4: the GCS missed the final ack and sent the last item again
                self._mission_ack(link, M.MAV_MISSION_ACCEPTED, msg.mission_type)
            else:
                self.vehicle.ap.say("IGN MISSION_ITEM: No transfer", M.MAV_SEVERITY_CRITICAL)
                self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        if tr.direction != "up" or msg.seq != tr.expected:
            return  # out of order: ignored, re-requested by the timer
        item = item_from_message(msg)
        refusal = (M.MAV_MISSION_UNSUPPORTED if msg.command not in _KNOWN_ITEMS
                   else M.MAV_MISSION_UNSUPPORTED_FRAME if msg.frame not in PX4_MISSION_FRAMES
                   else item_refusal(item))
        if refusal is not None:  # PX4: refused at once, the old mission kept
            self._mission_ack(link, refusal, tr.mission_type)
            link.transfer = None
            return
        tr.items.append(item)
        tr.expected += 1
        tr.last_progress_s = now
        if tr.expected == tr.count:
            link.transfer = None
            link.last_upload = (tr.mission_type, tr.count)
            self._commit(tr.mission_type, tr.items)
            self._mission_ack(link, M.MAV_MISSION_ACCEPTED, tr.mission_type)
        else:
            self._request_item(link, tr, now)

    def _commit(self, mission_type: int, items: list) -> None:
        self.vehicle.ap.store_mission(mission_type, items)

    def on_mission_request_list(self, link, msg, now) -> None:
        if not self._known_type(link, msg):
            return
        tr = link.transfer
        if tr is not None and tr.direction == "down" and tr.mission_type == msg.mission_type:
            link.transfer = None  # PX4: a new list request restarts its own download (SENDLIST)
        if self._busy(link):
            self.vehicle.ap.say("WPM: REJ. CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        items = self.vehicle.ap.missions.get(msg.mission_type, [])
        link.send(M.MAVLink_mission_count_message(*link.peer, len(items), msg.mission_type))
        if items:
            link.transfer = _Transfer("down", msg.mission_type, len(items), list(items), last_progress_s=now)

    def on_mission_request_int(self, link, msg, now) -> None:
        self._send_item(link, msg, now, legacy=False)

    def on_mission_request(self, link, msg, now) -> None:
        self._send_item(link, msg, now, legacy=True)

    def _send_item(self, link, msg, now, legacy: bool) -> None:
        tr = link.transfer
        if tr is None or tr.direction != "down" or msg.seq >= tr.count or msg.seq > tr.expected:
            self.vehicle.ap.say("WPM: REJ. CMD: Req. WP was unexpected", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        # PX4 hands back the frame's _INT form, and a fence point as it stores one (no autocontinue)
        it = tr.items[msg.seq].as_px4_returns(fence=tr.mission_type == M.MAV_MISSION_TYPE_FENCE)
        tr.expected = max(tr.expected, msg.seq + 1)
        tr.last_progress_s = now
        build = legacy_item_message if legacy else item_message
        link.send(build(link.peer, msg.seq, it, tr.mission_type, current=msg.seq == 0))

    def on_mission_ack(self, link, msg, now) -> None:
        if link.transfer is not None and link.transfer.direction == "down":
            link.transfer = None
        else:
            link.counters.ignored += 1  # an ack of nothing: dropped and counted

    def on_mission_clear_all(self, link, msg, now) -> None:
        if not self._known_type(link, msg, allow_all=True):
            return
        if self._busy(link):
            self.vehicle.ap.say("WPM: IGN CLEAR CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            return
        for mtype in (MISSION_TYPES if msg.mission_type == M.MAV_MISSION_TYPE_ALL else (msg.mission_type,)):
            self._commit(mtype, [])
        self._mission_ack(link, M.MAV_MISSION_ACCEPTED, msg.mission_type)

    def on_mission_set_current(self, link, msg, now) -> None:
        if self._busy(link):
            self.vehicle.ap.say("WPM: IGN WP CURR CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            return
        items = self.vehicle.ap.missions[M.MAV_MISSION_TYPE_MISSION]
        if msg.seq >= len(items):
            self.vehicle.ap.say("WPM: WP CURR CMD: Not in list", M.MAV_SEVERITY_CRITICAL)
            return
        self.vehicle.ap.mission_seq, self.vehicle.ap.mission_finished = msg.seq, False
        link.send(build_mission_current(self.vehicle.ap, now))

    def timers(self, link: SimLink, now: float) -> None:
        tr = link.transfer
        if tr is None:
            return
        if now - tr.last_progress_s > TRANSFER_TIMEOUT_S:
            link.transfer = None
            self.vehicle.ap.say("Operation timeout", M.MAV_SEVERITY_CRITICAL)
        elif tr.direction == "up" and now - tr.last_request_s >= RE_REQUEST_S:
            self._request_item(link, tr, now)


#: The item lists a vehicle keeps.
MISSION_TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)

_KNOWN_ITEMS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_DO_CHANGE_SPEED,
                M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_RALLY_POINT}
