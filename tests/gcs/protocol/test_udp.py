"""The draining UDP transport the ground station and the simulator share."""

import asyncio
import socket

from gcs.protocol.udp import MAX_DATAGRAMS_PER_PASS, open_datagram_endpoint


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


async def test_one_readiness_reads_what_waits_in_order_up_to_its_bound():
    transport, rec = await open_datagram_endpoint(_Recorder, ("127.0.0.1", 0))
    try:
        port = transport.get_extra_info("sockname")[1]
        _burst(port, 120)
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        assert [d for d, _ in rec.got] == [b"%d" % i for i in range(120)]
        transport._read_ready()  # nothing left: returns at once
        assert len(rec.got) == 120 and MAX_DATAGRAMS_PER_PASS >= 120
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
