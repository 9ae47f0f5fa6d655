"""The service's topic tree, QoS and retain per topic (the README's table is this module's)."""

from __future__ import annotations

import re
from dataclasses import dataclass

#: One topic level a request's id may become (a plan's trajectory, a flight's progress): no wildcard, no
#: separator, no NUL or control character, no leading ``$`` (the broker's own topics), a length bound.
LEVEL = r"^[A-Za-z0-9_.:@-]{1,64}$"
MAX_TOPIC_BYTES = 1024


def valid_level(name: str) -> bool:
    """True when ``name`` may stand as one level of a topic the service publishes on (see LEVEL)."""
    return isinstance(name, str) and re.match(LEVEL, name) is not None and name not in (".", "..")


def valid_topic(topic: str) -> bool:
    """True when ``topic`` may be published on: MQTT's rules (no ``+`` or ``#``, no NUL, not empty) and ours
    (no control character, no leading ``$``, at most MAX_TOPIC_BYTES)."""
    return (isinstance(topic, str) and 0 < len(topic.encode("utf-8", "replace")) <= MAX_TOPIC_BYTES
            and not topic.startswith("$") and re.search(r"[#+\x00-\x1f\x7f]", topic) is None)


@dataclass(frozen=True)
class Topics:
    """Topic names of one fleet: ``fm2gcs/<fleet>/...``."""

    fleet: str
    root: str = "fm2gcs"

    @property
    def base(self) -> str:
        """``fm2gcs/<fleet>``."""
        return f"{self.root}/{self.fleet}"

    @property
    def service_status(self) -> str:
        """The service's own status (retained, QoS 1; the last will says ``offline``)."""
        return f"{self.base}/service/status"

    def vehicle_state(self, sysid: int) -> str:
        """A vehicle's state at the configured rate (QoS 0, not retained: the next one comes soon)."""
        return f"{self.base}/vehicles/{sysid}/state"

    def vehicle_status(self, sysid: int) -> str:
        """A vehicle's connection status, ``online`` or ``lost`` (retained, QoS 1)."""
        return f"{self.base}/vehicles/{sysid}/status"

    def vehicle_events(self, sysid: int) -> str:
        """A vehicle's events: mode changes, texts, link loss (QoS 1, not retained)."""
        return f"{self.base}/vehicles/{sysid}/events"

    @property
    def map(self) -> str:
        """The ground the flight in progress (or the last one) flies over and its no-fly zones (retained, QoS 1),
        for the web page: :mod:`gcs.service.map_message`."""
        return f"{self.base}/map"

    @property
    def requests(self) -> str:
        """Where requests come in (the service subscribes at QoS 1)."""
        return f"{self.base}/requests"

    def trajectory(self, plan_id: str) -> str:
        """A planned trajectory of this fleet in space and time (retained, QoS 1), for other ground stations."""
        return f"{self.base}/trajectories/{plan_id}"

    @property
    def every_fleets_trajectories(self) -> str:
        """What a service subscribes to, to see the other fleets' trajectories."""
        return f"{self.root}/+/trajectories/+"

    @property
    def every_fleets_vehicle_status(self) -> str:
        """What a service subscribes to, to see the other fleets' vehicles."""
        return f"{self.root}/+/vehicles/+/status"

    def flight_progress(self, flight_id: str) -> str:
        """A flight's progress lines and alerts (QoS 1, not retained)."""
        return f"{self.base}/flights/{flight_id}/progress"

    def flight_result(self, flight_id: str) -> str:
        """How a flight ended: its summary (QoS 1, retained)."""
        return f"{self.base}/flights/{flight_id}/result"

    @property
    def replies(self) -> str:
        """The tree a request's own reply topic (MQTT 5 response topic or ``reply_to``) must lie under, unless
        the configuration names another: ``fm2gcs/<fleet>/replies``; the service publishes nothing else there."""
        return f"{self.base}/replies"

    @property
    def responses(self) -> str:
        """Where answers go unless a request names its own reply topic (QoS 1)."""
        return f"{self.base}/responses"


#: (topic, QoS, retained, what) for the README.
TABLE = (
    ("fm2gcs/<fleet>/service/status", 1, True, "the service: online (with counters) or offline (also its last will)"),
    ("fm2gcs/<fleet>/vehicles/<sysid>/state", 0, False, "position, velocity, mode, armed, battery at state_rate_hz"),
    ("fm2gcs/<fleet>/vehicles/<sysid>/status", 1, True, "online or lost"),
    ("fm2gcs/<fleet>/vehicles/<sysid>/events", 1, False, "mode changes, texts, link lost and back"),
    ("fm2gcs/<fleet>/trajectories/<plan id>", 1, True, "a planned trajectory in space and time (WGS84, unix "
                                                         "seconds), which other fleets' services keep clear of"),
    ("fm2gcs/<fleet>/flights/<request id>/progress", 1, False, "a flight's progress lines and alerts (ABORT: why)"),
    ("fm2gcs/<fleet>/flights/<request id>/result", 1, True, "how a flight ended: its summary, each vehicle's end state"),
    ("fm2gcs/<fleet>/map", 1, True, "the ground of the flight in progress or the last one (heights thinned to at most "
                                     "160 a side, where it lies on the Earth) and its no-fly zones, for the web page"),
    ("fm2gcs/<fleet>/requests", 1, False, "requests in (JSON, the schema in gcs/service/schema.py)"),
    ("fm2gcs/<fleet>/responses", 1, False, "answers: accepted, result or error, with the request's id and MQTT 5 "
                                           "correlation data"),
    ("fm2gcs/<fleet>/replies/<anything>", 1, False, "answers to a request that names its own reply topic there "
                                                    "(MQTT 5 response topic or reply_to; nowhere else)"),
)
