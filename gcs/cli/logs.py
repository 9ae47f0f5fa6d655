"""Logging for the command line: the console shows progress at the level ``-v``/``-q`` set, and each
run folder gets the full log of its run (see :func:`gcs.jobs.run_log.run_log`)."""

from __future__ import annotations

import logging
import sys

#: Loggers of our own packages (the library logs under these names; nothing else is shown at DEBUG).
OUR_LOGGERS = ("gcs", "sim", "planner")


class _ConsoleHandler(logging.StreamHandler):
    """A stream handler on whatever ``sys.stdout`` (or ``sys.stderr``) is when it writes: one set up by an
    in-process ``main`` call never writes to a stream closed since (a test's captured output), which would
    make every later record print a "Logging error" traceback, slowly, from inside a flight's event loop."""

    def __init__(self, to_stderr: bool = False) -> None:
        super().__init__()
        self.to_stderr = to_stderr

    @property
    def stream(self):
        return sys.stderr if self.to_stderr else sys.stdout

    @stream.setter
    def stream(self, value) -> None:
        pass


def setup_console(verbosity: int, to_stderr: bool = False) -> None:
    """Console logging on stdout (on stderr with ``to_stderr``: a command whose stdout is data, such as
    ``--json``): ``verbosity`` -1 (``-q``: warnings and errors only), 0 (progress), 1 (``-v``: debug, with
    the logger's name). Replaces an earlier setup (a second ``main`` call)."""
    level = logging.WARNING if verbosity < 0 else logging.INFO if verbosity == 0 else logging.DEBUG
    fmt = "[%(asctime)s] %(message)s" if verbosity <= 0 else "[%(asctime)s] %(levelname)s %(name)s: %(message)s"
    handler = _ConsoleHandler(to_stderr)
    handler.setFormatter(logging.Formatter(fmt, datefmt="%H:%M:%S"))
    handler.set_name("fm2gcs-console")
    handler.setLevel(level)
    for name in OUR_LOGGERS:
        logger = logging.getLogger(name)
        for old in [h for h in logger.handlers if h.get_name() == "fm2gcs-console"]:
            logger.removeHandler(old)
        logger.addHandler(handler)
        logger.setLevel(logging.DEBUG)  # the run folder's log takes everything; the console filters
