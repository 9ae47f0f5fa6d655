"""Checked types for the command line's numbers and paths: a bad value is refused by the parser itself,
in one line naming the option, before anything is planned, armed or written."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

from gcs.files.input_file import GIB, KIB, MIB, check_input_file  # noqa: F401 (KIB, MIB, GIB: the options' sizes)


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def positive(text: str) -> float:
    """A finite number > 0 (rates, speeds, sizes, times)."""
    v = _number(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def float_in(low: float, high: float, what: str = "a number"):
    """A finite number ``low..high`` (a bound a vehicle or the machine can honour)."""
    def parse(text: str) -> float:
        v = _number(text)
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be {what} from {low:g} to {high:g}, got {text!r}")
        return v
    return parse


def non_negative(text: str) -> float:
    """A finite number >= 0 (gains, delays)."""
    v = _number(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return v


def exponent(text: str) -> float:
    """A finite number from 0.01 to 100 (FM²'s exponents: beyond either end, W is all 0 or all 1)."""
    v = positive(text)
    if not 0.01 <= v <= 100:
        raise argparse.ArgumentTypeError(f"must be from 0.01 to 100, got {text!r}")
    return v


def int_in(low: int, high: int, what: str = "an integer"):
    """An integer ``low..high``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} from {low} to {high}, got {text!r}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be {what} from {low} to {high}, got {text!r}")
        return v
    parse.__name__ = what
    return parse


#: MAVLink system ids (0 is broadcast, never a vehicle).
sysid = int_in(1, 255, "a MAVLink system id")
#: A UDP port, 0 for the default.
port = int_in(0, 65535, "a UDP port")
#: A count of things (vehicles, repeats, uploads, layers, cells).
count = int_in(1, 1_000_000, "a whole number")


def out_dir(text: str) -> str:
    """A folder to write into: it may not exist yet, but it is not a file, nor under one, and the folder
    it is (or would be made in) takes new files: probed with an empty folder made and removed at once."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty name is no folder")
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    _probe_writable(text, p if p.is_dir() else p.parent)
    return text


def out_file(text: str) -> str:
    """A file to write: it may exist (it is replaced whole), but it is not a folder, and its folder (or
    the nearest one there is above it) takes new files."""
    p = Path(text)
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty name is no file")
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    _probe_writable(text, p.parent)
    return text


def _probe_writable(text: str, folder: Path) -> None:
    """ArgumentTypeError unless ``folder``, or the nearest existing folder above it, is a folder in which
    a new folder can be made (as root, permission bits say nothing: a read-only or virtual file system does)."""
    here = folder if str(folder) else Path(".")
    while not here.exists():
        here = here.parent
    if not here.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is under {str(here)!r}, which is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".fm2gcs-probe-", dir=here))
    except OSError as e:
        raise argparse.ArgumentTypeError(f"{text!r}: nothing can be written in {str(here)!r} "
                                         f"({e.strerror or e})") from None


def in_file(max_bytes: int, what: str = "file"):
    """A file to read: it exists, it is a regular file (never a FIFO, a device or a socket: reading one
    may block for ever or never end) and holds at most ``max_bytes``; refused before it is opened
    (:func:`gcs.files.input_file.check_input_file`)."""
    def parse(text: str) -> str:
        try:
            check_input_file(text, max_bytes, what)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text
    return parse
