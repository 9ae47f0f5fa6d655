"""The console log of an in-process ``main`` call writes to the stdout of the moment: a closed one (a
test's capture, gone) must not turn every later record into a "Logging error" traceback (it did, and the
tracebacks stalled a flight's event loop long enough for PX4's offboard-loss failsafe)."""

import io
import logging
import sys

from gcs.cli.logs import setup_console


def test_console_logging_survives_a_closed_stdout(monkeypatch, capsys):
    gone = io.StringIO()
    monkeypatch.setattr(sys, "stdout", gone)
    setup_console(0)
    logging.getLogger("gcs.test").info("before")
    assert "before" in gone.getvalue()
    gone.close()
    monkeypatch.undo()
    logging.getLogger("gcs.test").info("after")
    out, err = capsys.readouterr()
    assert "after" in out and "Logging error" not in err
