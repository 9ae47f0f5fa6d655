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


def test_a_command_whose_stdout_is_data_logs_on_stderr(capsys):
    import logging

    from gcs.cli.logs import setup_console

    setup_console(0, to_stderr=True)
    logging.getLogger("sim.server").warning("the simulator runs at 3.1x instead of 10x")
    out, err = capsys.readouterr()
    assert out == "" and "the simulator runs at 3.1x" in err
    setup_console(0)
    logging.getLogger("gcs.flight").info("progress")
    out, err = capsys.readouterr()
    assert "progress" in out and err == ""


def test_version_and_defaults_in_help():
    import subprocess
    import sys

    v = subprocess.run([sys.executable, "-m", "gcs.cli", "--version"], capture_output=True, text=True, timeout=30)
    assert v.returncode == 0 and v.stdout.startswith("fm2gcs ")
    h = subprocess.run([sys.executable, "-m", "gcs.cli", "fly", "--help"], capture_output=True, text=True, timeout=30)
    text = " ".join(h.stdout.split())
    for shown in ("(default offboard)", "(default land)", "(default runs/fly)", "(default 20.0)"):
        assert shown in text, shown
