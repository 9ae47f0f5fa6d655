"""Bus messages, checked with pydantic: requests in, answers and states out.

A request is a JSON object: ``{"id": "r1", "action": "land", "vehicle": 2, "reply_to": "me/answers"}``.
``id`` (1-64 characters) comes back in every answer; ``reply_to`` (optional, for MQTT 3.1.1 clients that
have no response-topic property) is where the answers go. Actions: ``status`` (the fleet), ``hold``,
``land`` and ``return`` (one vehicle by system id), ``plan`` (:class:`PlanRequest`), ``fly``
(:class:`FlyRequest`), ``replan`` and ``abort`` (the flight in progress) and ``upload`` (:class:`UploadRequest`).
"""

from __future__ import annotations

import json
from enum import Enum
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from gcs.service.topics import LEVEL
from planner.scenarios import PAPER_START_IJK

#: A reply topic: printable, no wildcards, not a system topic (and under the service's replies tree, which
#: the service checks: :meth:`gcs.service.serve.FleetService` answers nowhere else).
REPLY_TOPIC = r"^[^#+$\x00-\x1f][^#+\x00-\x1f]{0,254}$"
#: A request's id: it may become a topic level (a plan's trajectory, a flight's topics) and part of a file name.
REQUEST_ID = LEVEL
FLIGHT_ID = r"^[A-Za-z0-9_.-]{1,64}$"


class _Request(BaseModel):
    # strict: "1" is not the vehicle 1 and true is not 1; JSON arrays still make tuples
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    id: str = Field(pattern=REQUEST_ID)
    reply_to: str | None = Field(None, pattern=REPLY_TOPIC)


class StatusRequest(_Request):
    """The fleet as the service sees it."""

    action: Literal["status"]


class VehicleCommandRequest(_Request):
    """A command to one vehicle: hold where it is, land, or return to launch."""

    action: Literal["hold", "land", "return"]
    vehicle: int = Field(ge=1, le=255)


Cell = tuple[Annotated[int, Field(ge=0, le=100_000)], Annotated[int, Field(ge=0, le=100_000)],
             Annotated[int, Field(ge=0, le=100_000)]]


class PlanRequest(_Request):
    """An FM² plan on a built-in scenario (``paper``, ``paper-x2``) between two cells; optional flight level
    (cells above the ground) and adjustment exponent. Planned off the event loop (a process pool, or the
    workers on the bus); the answer carries the path."""

    action: Literal["plan"]
    scenario: Literal["paper", "paper-x2"] = "paper"
    start: Cell
    goal: Cell
    flight_level: int | None = Field(None, ge=1, le=200)
    alpha: float = Field(1.0, gt=0, le=20, allow_inf_nan=False)
    start_at_unix_s: float | None = Field(None, gt=1.6e9, lt=4.1e9, allow_inf_nan=False)


#: A place to fly to: latitude, longitude (degrees) and height above the ground (metres).
GeoGoal = tuple[Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)],
                Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)],
                Annotated[float, Field(ge=5, le=500, allow_inf_nan=False)]]


#: A formation's shape in a request: ``fm2gcs fly --shape``'s forms but a file's (no path from the bus).
SHAPE = r"^(triangle|polygon|block|swarm)(:[0-9.eE+-]{1,16},[0-9.eE+-]{1,16})?$"
#: The most vehicles one flight flies.
MAX_FLIGHT_VEHICLES = 100
#: A map's east and north extent (m) a request may ask for.
SizeM = tuple[Annotated[float, Field(ge=200, le=20_000, allow_inf_nan=False)],
              Annotated[float, Field(ge=200, le=20_000, allow_inf_nan=False)]]


class FlyRequest(_Request):
    """Fly a formation, placed where the vehicles stand, on the vehicles ``vehicles`` (system ids; default
    the lowest ones heard), ``followers`` behind the leader: over the paper's terrain (Case 1 or 2, flight
    level 7) from ``start`` to ``goal`` (cells); or, with ``goal_geo`` instead, to a place on the Earth
    (as ``fm2gcs fly --goal LAT,LON,AGL``, at a flight level of the goal's height above the ground): from
    over the leader's home, over the service's ``--dem`` (else flat ground at the leader's home, as PX4 SITL's), around its
    ``--zones``, which the vehicles are given as their fence. The answers: accepted, progress lines, then
    the result (the flight's summary) or an error; one flight at a time. To a place, ``shape`` (``block:99,60``:
    as ``fly --shape``, distances in metres, up to 100 vehicles) takes the place of ``followers``, and
    ``size_m`` (east, north) sets the map's extent about the middle of the way (as ``fly --size-m``)."""

    action: Literal["fly"]
    id: str = Field(pattern=FLIGHT_ID)  # it names the flight's topics and run folder
    case: Literal["case1", "case2"] = "case2"
    followers: int = Field(2, ge=1, le=8)
    start: Cell = PAPER_START_IJK
    goal: Cell | None = None
    goal_geo: GeoGoal | None = None
    shape: str | None = Field(None, pattern=SHAPE)
    size_m: SizeM | None = None
    vehicles: tuple[Annotated[int, Field(ge=1, le=255)], ...] | None = Field(None, min_length=2,
                                                                             max_length=MAX_FLIGHT_VEHICLES)
    abort_action: Literal["land", "return"] = "land"
    on_lost: Literal["abort", "reform"] = "abort"

    @model_validator(mode="after")
    def _one_goal(self):
        if (self.goal is None) == (self.goal_geo is None):
            raise ValueError("give goal (cells of the paper's terrain) or goal_geo ([lat, lon, height AGL m]), one of them")
        if self.goal_geo is not None and self.model_fields_set & {"case", "start"}:
            raise ValueError("goal_geo flies from over the leader's home, at the goal's height: no case or start with it")
        if self.goal_geo is None and self.model_fields_set & {"shape", "size_m"}:
            raise ValueError("shape and size_m are for a flight to a place (goal_geo); the paper's cases fly followers")
        if self.shape is not None:
            if "followers" in self.model_fields_set:
                raise ValueError("give shape or followers, not both")
            from gcs.files.shape_spec import parse_shape
            from planner.errors import PlanningError

            try:
                n = parse_shape(self.shape, 1.0).n_vehicles
            except PlanningError as e:
                raise ValueError(str(e)) from None
            if not 2 <= n <= MAX_FLIGHT_VEHICLES:
                raise ValueError(f"shape {self.shape!r} has {n} vehicles: a flight flies 2 to {MAX_FLIGHT_VEHICLES}")
        return self

    @property
    def n_vehicles(self) -> int:
        """The formation's vehicles: its shape's, or the leader and the followers."""
        if self.shape is None:
            return self.followers + 1
        from gcs.files.shape_spec import parse_shape

        return parse_shape(self.shape, 1.0).n_vehicles


class ReplanRequest(_Request):
    """Change the flight in progress while it flies (``flight``: its request id, to be sure): a no-fly zone
    appears (``zone``, one GeoJSON feature: Polygon, MultiPolygon, or Point with ``radius_m``), or a new
    ``goal`` cell. The formation replans from where it is; the flight's progress lines say when."""

    action: Literal["replan"]
    flight: str | None = Field(None, pattern=FLIGHT_ID)
    zone: dict | None = None
    goal: Cell | None = None


class AbortRequest(_Request):
    """Abort the flight in progress (``flight``: its request id, to be sure it is that one): every vehicle
    holds, then lands or returns as the flight was asked to."""

    action: Literal["abort"]
    flight: str | None = Field(None, pattern=FLIGHT_ID)


class UploadRequest(_Request):
    """Upload a QGroundControl plan (the ``.plan`` file's JSON: mission, geofence, rally points) to one
    vehicle, each list verified by a download."""

    action: Literal["upload"]
    vehicle: int = Field(ge=1, le=255)
    plan: dict


Request = Annotated[Union[StatusRequest, VehicleCommandRequest, PlanRequest, FlyRequest, AbortRequest, UploadRequest,
                          ReplanRequest], Field(discriminator="action")]
_REQUEST = TypeAdapter(Request)


class AnswerStatus(Enum):
    """How far a request got."""

    ACCEPTED = "accepted"
    PROGRESS = "progress"
    RESULT = "result"
    ERROR = "error"


class RequestRefused(ValueError):
    """A request that is not acted on; ``request_id`` when it could be read, for the answer."""

    def __init__(self, message: str, request_id: str | None = None, reply_to: str | None = None) -> None:
        super().__init__(message)
        self.request_id = request_id
        self.reply_to = reply_to


class DuplicateKey(ValueError):
    """A JSON object that names one key twice (which json.loads would settle silently, the last one winning)."""


def _no_duplicate_keys(pairs: list[tuple[str, object]]) -> dict:
    out = {}
    for k, v in pairs:
        if k in out:
            raise DuplicateKey(k)
        out[k] = v
    return out


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def parse_request(payload: bytes, max_bytes: int):
    """The request in ``payload``; RequestRefused with one line saying why."""
    if len(payload) > max_bytes:
        raise RequestRefused(f"request of {len(payload)} bytes is larger than {max_bytes}")
    try:
        doc = json.loads(payload, object_pairs_hook=_no_duplicate_keys, parse_constant=_no_constant)
    except DuplicateKey as e:
        raise RequestRefused(f"request has the key {str(e)!r} twice") from None
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise RequestRefused(f"request is not JSON ({str(e)[:80] or type(e).__name__})") from None
    rid = doc.get("id") if isinstance(doc, dict) and isinstance(doc.get("id"), str) and len(doc["id"]) <= 64 else None
    reply = doc.get("reply_to") if isinstance(doc, dict) and isinstance(doc.get("reply_to"), str) else None
    try:
        return _REQUEST.validate_json(payload)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "request"
        raise RequestRefused(f"{where}: {err['msg'].removeprefix('Value error, ')}", rid, reply) from None


def answer(request_id: str | None, status: AnswerStatus, detail: str, **extra) -> bytes:
    """An answer's JSON."""
    return json.dumps({"id": request_id, "status": status.value, "detail": detail, **extra}).encode()
