"""The ground station's exception types."""


class GcsError(Exception):
    """Bad input to the ground station or a vehicle that did not do what was asked; one line for the user."""


class CommandRefused(GcsError):
    """A vehicle answered a command with a result other than ACCEPTED."""


class LinkTimeout(GcsError):
    """A vehicle did not answer in time."""
