"""The full log of one run, written into its run folder (``run.log``), whatever the console shows."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_PACKAGES = ("gcs", "sim", "planner")


@contextmanager
def run_log(folder: Path, name: str = "run.log", mode: str = "a") -> Iterator[Path]:
    """Within the block, every record of our packages at DEBUG and above also goes to ``folder/name``,
    with its time, level, logger and any traceback."""
    path = Path(folder) / name
    handler = logging.FileHandler(path, mode=mode, encoding="utf-8")
    handler.setLevel(logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s",
                                           datefmt="%Y-%m-%d %H:%M:%S"))
    loggers = [logging.getLogger(n) for n in _PACKAGES]
    saved = [lg.level for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        if lg.level == logging.NOTSET or lg.level > logging.DEBUG:
            lg.setLevel(logging.DEBUG)
    try:
        yield path
    finally:
        for lg, level in zip(loggers, saved):
            lg.removeHandler(handler)
            lg.setLevel(level)
        handler.close()
