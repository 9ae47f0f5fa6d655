"""Errors of files read from outside."""

from gcs.errors import GcsError


class FileFormatError(GcsError):
    """A file that cannot be read as what it should be; the message names the file and the place."""
