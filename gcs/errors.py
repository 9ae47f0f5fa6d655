"""The ground station's root exception: every part's error type derives from it, and the CLI turns
any of them into one line on stderr and exit status 2 (bad input) or 1 (a flight that went wrong)."""


class GcsError(Exception):
    """Bad input to the ground station, or a vehicle that did not do what was asked; one line for the user."""
