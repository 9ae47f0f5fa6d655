"""Commands a test starts in their own processes, as a user starts them, with their output read as it comes.

A pipe that nobody reads fills at 64 KiB and then stops the process at its next log line, and a readline
loop can wait past its deadline for a line that never comes. Here two threads drain stdout and stderr into
memory from the start; every wait is bounded, and a process that does not end fails the test with its
output (and, for serve and worker, the stacks of their tasks)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import pytest


class Started:
    """A process and its output so far. Popen's ``poll``, ``wait``, ``terminate``, ``kill``, ``send_signal``,
    ``pid`` and ``returncode`` are the process's own."""

    def __init__(self, args: list[str], **popen_kw) -> None:
        self.args = args
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen_kw)
        self._lines: dict[str, list[str]] = {"out": [], "err": []}
        self._arrived = threading.Condition()
        self._readers = [threading.Thread(target=self._drain, args=(pipe, name), daemon=True)
                         for pipe, name in ((self.proc.stdout, "out"), (self.proc.stderr, "err"))]
        for t in self._readers:
            t.start()

    def _drain(self, pipe, name: str) -> None:
        for line in pipe:
            with self._arrived:
                self._lines[name].append(line)
                self._arrived.notify_all()
        with self._arrived:
            self._arrived.notify_all()

    def __getattr__(self, name: str):
        return getattr(self.proc, name)

    @property
    def stdout_text(self) -> str:
        """Everything the process wrote to stdout so far."""
        with self._arrived:
            return "".join(self._lines["out"])

    @property
    def stderr_text(self) -> str:
        """Everything the process wrote to stderr so far."""
        with self._arrived:
            return "".join(self._lines["err"])

    def tail(self, chars: int = 3000) -> str:
        """The end of both outputs, for a failure's message."""
        return f"stdout: ...{self.stdout_text[-chars:]}\nstderr: ...{self.stderr_text[-chars:]}"

    def wait_for_line(self, text: str, timeout_s: float) -> str | None:
        """The first stdout line holding ``text``, waited for ``timeout_s`` at most; None if the process ended
        or the time ran out first."""
        end = time.monotonic() + timeout_s
        seen = 0
        with self._arrived:
            while True:
                lines = self._lines["out"]
                for line in lines[seen:]:
                    if text in line:
                        return line
                seen = len(lines)
                left = end - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._readers[0].is_alive()):
                    return None
                self._arrived.wait(min(left, 0.5))

    def started(self, text: str, timeout_s: float, what: str) -> None:
        """Wait for the stdout line holding ``text`` (``timeout_s`` at most); if it does not come, kill the
        process and fail the test, saying that ``what`` did not start and why."""
        if self.wait_for_line(text, timeout_s) is None:
            self.proc.kill()
            pytest.fail(f"{what} did not start (exit {self.proc.poll()}): {self.tail(2000)}")

    def finish(self, timeout_s: float) -> int:
        """Wait for the process to end by itself and for its output to be read; killed (and the test failed with
        its output) if it does not within ``timeout_s``."""
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            if self.args[3:4] in (["serve"], ["worker"]):  # they log what each task waits for
                self.proc.send_signal(signal.SIGUSR1)
                time.sleep(1.0)
            self.proc.kill()
            self.proc.wait(timeout=10)
            raise AssertionError(f"{' '.join(self.args[1:5])} did not end within {timeout_s:g} s\n{self.tail()}") from None
        for t in self._readers:
            t.join(timeout=10)
        return self.proc.returncode

    def stop(self, timeout_s: float = 60, sig: int = signal.SIGTERM) -> int:
        """Send ``sig`` (SIGTERM: as a service manager stops a service) unless it has ended, then :meth:`finish`."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.finish(timeout_s)


def stop_all(*procs: Started, timeout_s: float = 60) -> None:
    """:meth:`Started.stop` each one, all of them even when one fails to end (its failure raised after)."""
    failures = []
    for p in procs:
        try:
            p.stop(timeout_s)
        except AssertionError as e:
            failures.append(e)
    if failures:
        raise failures[0]


def fm2gcs(*args: str, **popen_kw) -> Started:
    """``fm2gcs ARGS`` in its own process (``python -m gcs.cli.main``, as the installed script runs it)."""
    return Started([sys.executable, "-m", "gcs.cli.main", *args], **popen_kw)


__all__ = ["Started", "fm2gcs", "stop_all"]
