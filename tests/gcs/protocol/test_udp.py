"""The draining UDP transport the ground station and the simulator share."""

import asyncio
import socket
import time

from gcs.protocol.udp import READ_BUDGET_S, open_datagram_endpoint


class _Recorder(asyncio.DatagramProtocol):
    def __init__(self):
        self.got, self.errors, self.lost = [], [], False

    def datagram_received(self, data, addr):
        self.got.append((data, addr))

    def error_received(self, exc):
        self.errors.append(exc)

    def connection_lost(self, exc):
        self.lost = True


def _burst(port: int, count: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(count):
            s.sendto(b"%d" % i, ("127.0.0.1", port))


async def test_the_readinesses_read_what_waits_in_order_many_a_pass():
    transport, rec = await open_datagram_endpoint(_Recorder, ("127.0.0.1", 0))
    try:
        port = transport.get_extra_info("sockname")[1]
        _burst(port, 120)
        passes = 0
        while len(rec.got) < 120 and passes < 120:  # the readinesses the loop would give it
            transport._read_ready()
            passes += 1
        assert [d for d, _ in rec.got] == [b"%d" % i for i in range(120)]
        assert passes < 120  # many a pass, not one a datagram (one pass quiet; 57 a pass beside stress-ng)
        transport._read_ready()  # nothing left: returns at once
        assert len(rec.got) == 120
    finally:
        transport.close()


class _Slow(_Recorder):
    """Half a millisecond of work a datagram (a busy ground station parsing a hundred vehicles' telemetry)."""

    def datagram_received(self, data, addr):
        until = time.monotonic() + 0.0005
        while time.monotonic() < until:
            pass
        super().datagram_received(data, addr)


async def test_a_pass_ends_at_its_time_budget_and_the_timers_due_run_before_the_rest_is_read():
    """A 20 Hz setpoint tick must not wait for a whole burst to be parsed: a pass stops once its time
    budget is spent, the loop runs what is due (a timer here), and later passes read the rest, in order."""
    transport, rec = await open_datagram_endpoint(_Slow, ("127.0.0.1", 0))
    try:
        port = transport.get_extra_info("sockname")[1]
        _burst(port, 40)  # 20 ms of work waiting
        transport._read_ready()
        assert 0 < len(rec.got) <= READ_BUDGET_S / 0.0005 + 1
        seen_by_timer = []
        asyncio.get_running_loop().call_later(0, lambda: seen_by_timer.append(len(rec.got)))
        for _ in range(400):
            if len(rec.got) == 40:
                break
            await asyncio.sleep(0.001)
        assert [d for d, _ in rec.got] == [b"%d" % i for i in range(40)]
        assert seen_by_timer and seen_by_timer[0] < 40
    finally:
        transport.close()


async def test_sends_reach_their_address_and_close_frees_the_port_at_once():
    a, rec_a = await open_datagram_endpoint(_Recorder, ("127.0.0.1", 0))
    b, rec_b = await open_datagram_endpoint(_Recorder, ("127.0.0.1", 0))
    port_b = b.get_extra_info("sockname")[1]
    a.sendto(b"hello", ("127.0.0.1", port_b))
    for _ in range(100):
        if rec_b.got:
            break
        await asyncio.sleep(0.01)
    assert rec_b.got == [(b"hello", ("127.0.0.1", a.get_extra_info("sockname")[1]))]
    a.close()
    b.close()
    assert a.is_closing() and b.is_closing()
    a.sendto(b"after close", ("127.0.0.1", port_b))  # ignored, no error
    again, _ = await open_datagram_endpoint(_Recorder, ("127.0.0.1", port_b))  # the port is free now
    again.close()
    await asyncio.sleep(0)
    assert rec_a.lost and rec_b.lost and not rec_a.errors


async def test_a_port_in_use_is_an_oserror_and_leaves_no_socket():
    a, _ = await open_datagram_endpoint(_Recorder, ("127.0.0.1", 0))
    try:
        port = a.get_extra_info("sockname")[1]
        try:
            await open_datagram_endpoint(_Recorder, ("127.0.0.1", port))
        except OSError as e:
            assert e.errno is not None
        else:
            raise AssertionError("a second bind of a port in use succeeded")
    finally:
        a.close()
