"""The full log of one run, written into its run folder (``run.log``), whatever the console shows."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_PACKAGES = ("gcs", "sim", "planner")
#: Records held before the run folder exists (a plan and a preflight log a few hundred).
MAX_HELD = 20_000


class HeldLog(logging.Handler):
    """Every record of our packages from the start of a job, held until its run folder exists (a run folder is
    made only once the preflight passed, but its ``run.log`` tells the planning and the preflight too);
    :meth:`close` stops holding. At most ``MAX_HELD`` records, the oldest dropped first."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []
        self.dropped = 0
        self._loggers = [logging.getLogger(n) for n in _PACKAGES]
        self._saved = [lg.level for lg in self._loggers]
        for lg in self._loggers:
            lg.addHandler(self)
            if lg.level == logging.NOTSET or lg.level > logging.DEBUG:
                lg.setLevel(logging.DEBUG)

    def emit(self, record: logging.LogRecord) -> None:
        if len(self.records) >= MAX_HELD:
            del self.records[0]
            self.dropped += 1
        self.records.append(record)

    def close(self) -> None:
        for lg, level in zip(self._loggers, self._saved):
            lg.removeHandler(self)
            lg.setLevel(level)
        self._loggers = []
        super().close()


@contextmanager
def held_log() -> Iterator[HeldLog]:
    """A :class:`HeldLog` for the block (closed at its end, whatever happened)."""
    held = HeldLog()
    try:
        yield held
    finally:
        held.close()


@contextmanager
def run_log(folder: Path, name: str = "run.log", mode: str = "a", held: HeldLog | None = None) -> Iterator[Path]:
    """Within the block, every record of our packages at DEBUG and above also goes to ``folder/name``,
    with its time, level, logger and any traceback; ``held``'s records first (and it stops holding)."""
    path = Path(folder) / name
    handler = logging.FileHandler(path, mode=mode, encoding="utf-8")
    handler.setLevel(logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s",
                                           datefmt="%Y-%m-%d %H:%M:%S"))
    if held is not None:
        held.close()
        if held.dropped:
            handler.stream.write(f"({held.dropped} earlier records not kept)\n")
        for record in held.records:
            handler.handle(record)
        held.records = []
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
