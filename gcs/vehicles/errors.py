"""Errors of one vehicle's conversation, with fields a caller can act on (as MAVSDK-Python's
``ActionError`` carries its ``ActionResult``): a refusal worth retrying is told from a final one."""

from __future__ import annotations

from gcs.errors import GcsError
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import CommandResult


class VehicleError(GcsError):
    """Something a vehicle did not do, or a link that cannot carry the request."""


class LinkTimeout(VehicleError):
    """A vehicle did not answer in time."""


class CommandRefused(VehicleError):
    """A vehicle answered a command with a COMMAND_ACK result other than ACCEPTED.

    Attributes: ``system_id``, ``command`` (MAV_CMD number), ``name`` (what was asked),
    ``result`` (:class:`CommandResult`, or the raw number when it is not a known MAV_RESULT),
    ``text`` (the vehicle's STATUSTEXTs sent with the refusal, "" if none).
    """

    def __init__(self, system_id: int, command: int, name: str, result: int, text: str = "") -> None:
        self.system_id, self.command, self.name, self.text = system_id, command, name, text
        try:
            self.result: CommandResult | int = CommandResult(result)
        except ValueError:
            self.result = result
        why = f" ({text})" if text else ""
        super().__init__(f"vehicle {system_id}: {name} refused: {CommandResult.name_of(result)}{why}")

    @property
    def retryable(self) -> bool:
        """TEMPORARILY_REJECTED: the vehicle may accept the same command a little later."""
        return self.result == CommandResult.TEMPORARILY_REJECTED


def mission_result_name(result: int) -> str:
    """``MAV_MISSION_DENIED`` style name of a MISSION_ACK.type."""
    entry = M.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"result {result}"


class MissionError(VehicleError):
    """A mission transfer refused by the vehicle, or a plan it holds that is not what was sent.

    ``result`` is the MISSION_ACK's MAV_MISSION_RESULT (None for a verify that found a difference).
    """

    def __init__(self, message: str, result: int | None = None) -> None:
        self.result = result
        super().__init__(message)

    @property
    def retryable(self) -> bool:
        """MAV_MISSION_ERROR: PX4's answer while another transfer is under way ("Busy")."""
        return self.result == M.MAV_MISSION_ERROR
