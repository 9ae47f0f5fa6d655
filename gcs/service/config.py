"""The service's configuration: a TOML file (and flags over it), checked field by field.

Example::

    fleet = "alpha"
    connections = ["udpin://0.0.0.0:14550"]
    state_rate_hz = 5.0

    [broker]
    host = "127.0.0.1"
    port = 1883
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from gcs.errors import GcsError
from gcs.files.input_file import KIB, MIB, check_input_file, read_text_file

#: A fleet name is one MQTT topic level: no wildcards, no separators.
FLEET_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"


class BrokerConfig(BaseModel):
    """Where the MQTT broker is, how to log in (``username``, the password in ``password_file``), and the
    certificate authority of its TLS listener (``tls_ca_file``; none: plain TCP)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    host: str = Field("127.0.0.1", min_length=1, max_length=253)
    port: int = Field(1883, ge=1, le=65535)
    username: str | None = Field(None, max_length=256)
    password_file: str | None = None
    keepalive_s: int = Field(10, ge=2, le=3600)
    reconnect_max_s: float = Field(10.0, gt=0, le=600)
    tls_ca_file: str | None = None

    @field_validator("password_file")
    @classmethod
    def _password_file(cls, v):
        if v is not None:
            check_input_file(v, 4 * KIB, "password file")  # at start, not at the first connect
        return v

    @field_validator("tls_ca_file")
    @classmethod
    def _ca_file(cls, v):
        import ssl

        if v is not None:
            check_input_file(v, 1 * MIB, "CA file")
            try:
                ssl.create_default_context(cafile=v)
            except ssl.SSLError as e:
                raise ValueError(f"{v!r} holds no certificate authority this machine can load ({e.reason or e})") from None
        return v

    def client_options(self) -> dict:
        """aiomqtt.Client keyword arguments for this broker: login (the password read from its file) and TLS."""
        import aiomqtt

        password = None
        if self.password_file is not None:
            password = read_text_file(self.password_file, "broker password file").strip()
        tls = aiomqtt.TLSParameters(ca_certs=self.tls_ca_file) if self.tls_ca_file else None
        return {"username": self.username, "password": password, "tls_params": tls, "keepalive": self.keepalive_s}


class ServiceConfig(BaseModel):
    """The whole service configuration.

    Attributes:
        fleet: the fleet's name, the second level of every topic.
        connections: MAVLink connections to listen on (``udpin://...``, ``udpout://...``).
        state_rate_hz: how often each vehicle's state is published.
        max_request_bytes: larger requests are refused unread.
        obey_commands: False: a telemetry-only service that refuses every command.
        plan_processes: worker processes of the service's own planning pool; 0: plans go to ``fm2gcs
            worker`` processes on the bus (a shared subscription).
        plan_timeout_s: a plan not done by then is answered with an error.
        plan_retry_s: a job sent to the workers with no result by then is sent again (same job id).
        grid_origin: where the built-in scenarios' corner cell lies (lat, lon, alt AMSL), so that their
            plans are trajectories on the Earth that other fleets can keep clear of.
        cruise_mps: the speed a plan is timed at; safe_distance_m: how close another fleet's trajectory
            may come at the same time; max_delay_s: how long a plan may be delayed to keep clear.
        max_other_trajectories, max_other_points: how many of the other fleets' trajectories (and points
            in all, 32 bytes each) are kept; the excess is refused and counted
            (:mod:`gcs.service.trajectories`).
        runs_dir: where each flight's run folder is made (``<runs_dir>/<UTC time>-<request id>``).
        time_scale: the vehicles' clock against the wall's (1 for real vehicles; a simulator's speed).
        setpoint_rate_hz: the offboard setpoint stream of a flight (wall time).
        endurance_s: the vehicles' flight time on a full battery (the preflight wants a flight's time and a
            quarter in reserve).
        zone_clearance_m: how far a flight keeps from a zone a replan request adds.
        replies_topic: the topic tree a request's own reply topic must lie under (default
            ``fm2gcs/<fleet>/replies``); a request naming one elsewhere is refused, its answer on the
            fleet's responses topic.
        client_id: the service's MQTT client id (default ``fm2gcs-serve-<fleet>-<random>``, new each start:
            a client that connects with it would throw the service off the broker).
        dem: the elevation model a flight to a place (``goal_geo``) flies over (None: flat ground at the
            leader's home); zones: GeoJSON or ``.plan`` files of no-fly zones and fences those flights keep
            to (and upload as the vehicles' fence); map_cell_m: the cell of those flights' grids.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    fleet: str = Field("fleet", pattern=FLEET_PATTERN)
    connections: tuple[str, ...] = Field(("udpin://0.0.0.0:14550",), min_length=1, max_length=64)
    broker: BrokerConfig = BrokerConfig()
    state_rate_hz: float = Field(2.0, gt=0, le=50)
    max_request_bytes: int = Field(65536, ge=256, le=16 * 1024 * 1024)
    obey_commands: bool = True
    plan_processes: int = Field(1, ge=0, le=64)
    plan_timeout_s: float = Field(600.0, gt=0, le=86400)
    plan_retry_s: float = Field(30.0, gt=0, le=86400)
    grid_origin: tuple[float, float, float] = (47.38, 8.52, 0.0)
    cruise_mps: float = Field(5.0, gt=0, le=50)
    safe_distance_m: float = Field(30.0, ge=0, le=10_000)
    max_delay_s: float = Field(120.0, ge=0, le=86400)
    max_other_trajectories: int = Field(200, ge=0, le=10_000)
    max_other_points: int = Field(1_000_000, ge=0, le=50_000_000)
    runs_dir: str = Field("runs", min_length=1, max_length=4096)
    time_scale: float = Field(1.0, ge=0.1, le=50)
    setpoint_rate_hz: float = Field(20.0, ge=2, le=200)
    endurance_s: float = Field(1200.0, gt=0, le=86400)
    zone_clearance_m: float = Field(15.0, ge=0, le=1000)
    replies_topic: str | None = Field(None, pattern=r"^[A-Za-z0-9_.:@-]{1,64}(/[A-Za-z0-9_.:@-]{1,64}){0,7}$")
    client_id: str | None = Field(None, pattern=r"^[A-Za-z0-9_.:@-]{1,64}$")
    dem: str | None = Field(None, min_length=1, max_length=4096)
    zones: tuple[Annotated[str, Field(min_length=1, max_length=4096)], ...] = Field((), max_length=16)
    map_cell_m: float = Field(15.0, ge=2, le=200)

    @field_validator("grid_origin")
    @classmethod
    def _origin(cls, v):
        from gcs.protocol.geo import GeoPoint

        if not GeoPoint(*v).is_on_earth():
            raise ValueError("grid_origin must be [latitude, longitude, altitude AMSL m] on Earth")
        return v

    @field_validator("connections")
    @classmethod
    def _urls(cls, v):
        from gcs.vehicles.connection import parse_connection

        for url in v:
            parse_connection(url)
        return v


def _first_error(e: ValidationError) -> str:
    err = e.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "the file"
    return f"{where}: {err['msg'].removeprefix('Value error, ')}"


def load_config(path: Path | str | None, overrides: dict) -> ServiceConfig:
    """The configuration of a TOML file (None: the defaults) with ``overrides`` (flags) over it."""
    data: dict = {}
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(read_text_file(p, "configuration"))
        except tomllib.TOMLDecodeError as e:
            raise GcsError(f"{p}: not TOML ({e})") from None
    for key, value in overrides.items():
        if value is None:
            continue
        if key.startswith("broker_"):
            data.setdefault("broker", {})[key.removeprefix("broker_")] = value
        else:
            data[key] = value
    try:
        return ServiceConfig.model_validate(data)
    except ValidationError as e:
        raise GcsError(f"{path or 'the options'}: {_first_error(e)}") from None
    except GcsError as e:
        raise GcsError(f"{path or 'the options'}: connections: {e}") from None
