"""Parameters of a vehicle (mavlink.io/en/services/parameter.html): read by name with PARAM_REQUEST_READ.

PX4 answers an unknown name with silence (measured), so a name that gets no PARAM_VALUE after the
retries is reported missing, not an error. Values are taken as the vehicle sends them: PX4 does no
range check, so a caller that uses one checks it first.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import param_float_to_value
from gcs.vehicles.link import VehicleLink

READ_TIMEOUT_S = 0.5
#: PX4 does not answer a name it has not: "missing" is told from "lost" only by asking often enough
#: (six tries fail together on a link losing 30 % each way once in 55).
READ_RETRIES = 5


def param_name(raw) -> str:
    """PARAM_VALUE.param_id as text (bytes or str, NUL-padded to 16)."""
    text = raw.decode("ascii", "ignore") if isinstance(raw, (bytes, bytearray)) else str(raw)
    return text.split("\x00", 1)[0]


async def read_param(link: VehicleLink, name: str, timeout_s: float = READ_TIMEOUT_S,
                     retries: int = READ_RETRIES) -> float | None:
    """The value of parameter ``name`` (an int for integer types), or None when the vehicle does not answer."""
    if not 0 < len(name) <= 16:
        raise ValueError(f"a parameter name has 1 to 16 characters, got {name!r}")
    request = M.MAVLink_param_request_read_message(link.system_id, link.component_id, name.encode("ascii"), -1)
    msg, _ = await link.ask(lambda _: link.send(request), "PARAM_VALUE", lambda m: param_name(m.param_id) == name,
                            timeout_s, timeout_s * (retries + 1), max_tries=retries + 1)
    return None if msg is None else param_float_to_value(msg.param_value, msg.param_type)


async def read_params(link: VehicleLink, names: Iterable[str]) -> dict[str, float]:
    """The values of ``names`` the vehicle has (a missing name is left out), read all at once."""
    names = list(names)
    values = await asyncio.gather(*(read_param(link, n) for n in names))
    return {n: v for n, v in zip(names, values) if v is not None}
