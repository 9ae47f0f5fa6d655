"""A UDP socket on the asyncio event loop that reads every datagram waiting when it becomes readable.

asyncio's own datagram transport reads one datagram per pass of the event loop. A loop that is busy or
starved (a simulator ticking late beside a CPU-bound process, a ground station with many vehicles on one
socket) then falls behind its peer for good: the queue in the kernel grows, and what it reads is ever older
(measured: a simulated vehicle 2-3 s behind its setpoints at 0.6x of its pace). This transport reads up to
``MAX_DATAGRAMS_PER_PASS`` at each readiness (for ``READ_BUDGET_S`` at most, so that the timers due run
between passes), so a pass catches up with what has come in; sends that would
block are dropped and counted, as the network drops a datagram, never queued behind the peer's back.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time

logger = logging.getLogger(__name__)

#: Datagrams read at one readiness, at most: enough to drain a full default receive buffer (about 170 small
#: MAVLink frames), bounded so that one flooding peer cannot hold the event loop.
MAX_DATAGRAMS_PER_PASS = 512
#: Seconds of the event loop one readiness may take, at most: what is left waits for the next pass (the
#: socket is still readable), after the timers due. A hundred vehicles' telemetry read 512 at a time held
#: a 20 Hz setpoint tick up to 49 ms (asyncio's slow-callback log, 2026-12-22).
READ_BUDGET_S = 0.002
#: Receive buffer asked of the OS (it caps this at net.core.rmem_max): a second of 100 vehicles' streams.
RECEIVE_BUFFER_BYTES = 4 << 20
MAX_DATAGRAM_BYTES = 65535


class DrainingDatagramTransport(asyncio.DatagramTransport):
    """The transport :func:`open_datagram_endpoint` gives its protocol (sendto, close, get_extra_info)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, sock: socket.socket,
                 protocol: asyncio.DatagramProtocol) -> None:
        super().__init__({"socket": sock, "sockname": sock.getsockname()})
        self._loop, self._sock, self._protocol = loop, sock, protocol
        self._closing = False
        #: sends the OS refused because its buffer was full (dropped, as the network drops them)
        self.send_dropped = 0
        loop.add_reader(sock.fileno(), self._read_ready)

    def _read_ready(self) -> None:
        until = time.monotonic() + READ_BUDGET_S
        for _ in range(MAX_DATAGRAMS_PER_PASS):
            if self._closing:
                return
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:  # an ICMP error of an earlier send: the protocol decides
                self._protocol.error_received(e)
                return
            self._protocol.datagram_received(data, addr)
            if time.monotonic() > until:  # checked after a read: a pass descheduled before it still reads one
                return

    def sendto(self, data, addr=None) -> None:
        """Send one datagram to ``addr`` now; dropped (and counted) when the OS buffer is full."""
        if self._closing:
            return
        try:
            self._sock.sendto(data, addr)
        except (BlockingIOError, InterruptedError):
            self.send_dropped += 1
        except OSError as e:
            self._protocol.error_received(e)

    def is_closing(self) -> bool:
        """True once :meth:`close` was called."""
        return self._closing

    def close(self) -> None:
        """Stop reading and close the socket now (its port is free when this returns)."""
        if self._closing:
            return
        self._closing = True
        self._loop.remove_reader(self._sock.fileno())
        self._sock.close()
        self._loop.call_soon(self._protocol.connection_lost, None)

    def abort(self) -> None:
        """As :meth:`close` (a datagram socket has nothing to flush)."""
        self.close()

    def get_write_buffer_size(self) -> int:
        """Always 0: nothing is queued."""
        return 0


async def open_datagram_endpoint(protocol_factory, local_addr: tuple[str, int]
                                 ) -> tuple[DrainingDatagramTransport, asyncio.DatagramProtocol]:
    """A UDP socket bound to ``local_addr`` (port 0: the OS chooses) with ``protocol_factory()`` as its
    protocol, as ``loop.create_datagram_endpoint`` gives; OSError when it cannot be bound."""
    loop = asyncio.get_running_loop()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.setblocking(False)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        except OSError:
            logger.debug("the OS kept its own receive buffer size")
        sock.bind(local_addr)
    except BaseException:
        sock.close()
        raise
    protocol = protocol_factory()
    transport = DrainingDatagramTransport(loop, sock, protocol)
    protocol.connection_made(transport)
    return transport, protocol
