"""How a flight is asked to stop, and why nothing but the vehicles being down ends its safe end.

A flight is stopped by a signal (Ctrl-C, SIGTERM, SIGHUP), an abort request or the service's own end.
The first stop cancels the flight, whose safe end then holds and brings every vehicle down. From then
on the safe end owns the vehicles: a second stop, any number of cancels of the flight's task, an abort
while aborting, do not cut it short; each says once what the safe end is still waiting for. Only an
operator at the keyboard may leave it: a third signal within :data:`ABANDON_WITHIN_S` of the one
before tells every vehicle not yet down to land (or return) once more, names them, and ends the safe
end, so that the process can exit 3 with those vehicles named as still in the air.
"""

from __future__ import annotations

import asyncio
import logging
import time

from gcs.flight.ending import down_command
from gcs.flight.options import AbortAction
from gcs.protocol.px4 import LandedState
from gcs.vehicles import commands
from gcs.vehicles.link import VehicleLink

logger = logging.getLogger(__name__)

#: A third signal this soon after the second abandons the safe end (after one more command down).
ABANDON_WITHIN_S = 3.0


def waiting_for(links: list[VehicleLink]) -> list[str]:
    """The vehicles not yet landed and disarmed, each with what it is doing (mode, height, link)."""
    out = []
    for link in links:
        t = link.telemetry
        if link.connected and not t.armed and t.landed_state is LandedState.ON_GROUND:
            continue
        mode = t.mode.name if t.mode else "unknown mode"
        height = f" at {t.alt_rel_m:.1f} m" if t.alt_rel_m is not None else ""
        state = t.landed_state.name if t.landed_state is not None else "landed state unknown"
        heard = "" if link.connected else ", not heard"
        out.append(f"vehicle {link.system_id} ({mode}{height}, {state}, {'armed' if t.armed else 'disarmed'}{heard})")
    return out


class FlightStop:
    """The stops asked of one flight and the safe end they may not cut short.

    ``ask`` is what a signal handler or an abort request calls; :meth:`run_safe_end` is how the flight
    runs its safe end. Plain cancels of the flight's task (``asyncio.run`` at a KeyboardInterrupt, a
    service ending) are absorbed by the safe end the same way, as stops that cannot abandon it.
    """

    def __init__(self, say=None) -> None:
        self.say = say or logger.warning
        self.flight_task: asyncio.Task | None = None  # the task a first stop cancels
        self.cancelled_by: str | None = None          # who asked the first stop ("SIGTERM", "abort request", ...)
        self.abandoned_by: str | None = None          # the signal that abandoned the safe end, if one did
        self._ending: asyncio.Task | None = None       # the safe end, while it runs
        self._links: list[VehicleLink] = []
        self._action = AbortAction.LAND
        self._last_signal_s: float | None = None       # when an operator's last signal came during the safe end

    @property
    def ending(self) -> bool:
        """True while the safe end runs."""
        return self._ending is not None and not self._ending.done()

    @property
    def stopping(self) -> bool:
        """True once a stop was asked (the flight cancelled) or the safe end runs."""
        return self.cancelled_by is not None or self.ending

    def ask(self, by: str, operator_signal: bool = False) -> str:
        """A stop asked by ``by``; returns what was done, in words. The first cancels the flight; later ones
        (or any during the safe end) leave the safe end running and say what it waits for; an operator's
        third signal within ABANDON_WITHIN_S of the one before abandons it (see the module's docstring)."""
        if not self.stopping:
            self.cancelled_by = by
            if self.flight_task is not None and not self.flight_task.done():
                self.flight_task.cancel()
            return f"{by}: the flight holds, then comes down"
        if not self.ending:
            return f"{by}: the flight is already stopping"
        if operator_signal:
            now, last = time.monotonic(), self._last_signal_s
            self._last_signal_s = now
            if last is not None and now - last <= ABANDON_WITHIN_S:
                return self._abandon(by)
        return self._still_waiting(by, operator_signal)

    def _still_waiting(self, by: str, operator_signal: bool) -> str:
        left = waiting_for(self._links)
        text = (f"{by}: still bringing the vehicles down ({self._action.value}), waiting for "
                f"{'; '.join(left) or 'the last disarm'}")
        if operator_signal:
            text += f"; another within {ABANDON_WITHIN_S:g} s leaves them to {self._action.value} on their own"
        self.say(text)
        return text

    def _abandon(self, by: str) -> str:
        """One more command down to every vehicle not down (no ack awaited), then the safe end is ended."""
        code, params = down_command(self._action)
        left = waiting_for(self._links)
        for link in self._links:
            if link.telemetry.armed or not link.connected:
                link.send(commands.build_command_long(link, code, params))
        self.abandoned_by = by
        text = (f"{by}: the safe end is abandoned; told once more to {self._action.value}: "
                f"{'; '.join(left) or 'none'}")
        self.say(text)
        self._ending.cancel()
        return text

    async def run_safe_end(self, safe_end, links: list[VehicleLink], action: AbortAction) -> None:
        """Run ``safe_end`` (an awaitable that brings ``links`` down by ``action``) to its end, whatever cancels
        the calling task meanwhile; then raise CancelledError if one came (a cancel is never swallowed), or if
        an operator abandoned the safe end."""
        self._links, self._action = list(links), action
        self._ending = asyncio.ensure_future(safe_end)
        me = asyncio.current_task()
        cancels = 0
        try:
            while not self._ending.done():
                try:
                    await asyncio.wait([self._ending])
                except asyncio.CancelledError:
                    if self._ending.done():
                        break
                    cancels += 1
                    if cancels > 1:
                        me.uncancel()  # one cancel stays counted: the one raised at the end
                    if self.cancelled_by is None:
                        self.cancelled_by = "a cancel"
                    self._still_waiting("a cancel", False)
        finally:
            self._last_signal_s = None
        if self._ending.cancelled():
            raise asyncio.CancelledError(f"safe end abandoned by {self.abandoned_by}")
        self._ending.result()  # a bug of ours in the safe end propagates
        if cancels:
            raise asyncio.CancelledError
