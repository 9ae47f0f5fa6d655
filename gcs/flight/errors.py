"""Errors of a formation flight."""

from gcs.errors import GcsError


class FlightError(GcsError):
    """A flight that cannot start or cannot go on."""


class PreflightRefused(FlightError):
    """A check before anything arms failed; names the vehicle and the reason. Nothing was armed."""


class FlightAborted(FlightError):
    """The safety watch stopped the flight (the reason is the message); the vehicles are brought down."""
