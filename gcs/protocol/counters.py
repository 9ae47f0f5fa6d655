"""What one end of a link counted: the same counters on the ground station's sockets and the
simulator's links, so a bad packet is dropped and counted the same way on both sides."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LinkCounters:
    """Packets seen on a link.

    ``bad_frames``: datagrams or frames that did not parse (dropped); ``dropped``: packets a fault
    or a cut link swallowed; ``ignored``: messages addressed to another system, or that could not
    be handled; ``refused_setpoints``: offboard setpoints refused as invalid; ``foreign``: packets
    from systems that are not vehicles (other ground stations) or not yet heard; ``impostors``:
    packets claiming the system id of a vehicle that is heard from another address. With signing on
    (:mod:`gcs.protocol.signing`): ``unsigned``, ``bad_signature`` (another key, or forged),
    ``replayed`` (a timestamp not newer than its stream's last), ``stale`` (more than a minute old).
    ``handler_errors``: messages whose handling raised (a bug of ours, logged with its traceback).
    """

    rx_packets: int = 0
    tx_packets: int = 0
    bad_frames: int = 0
    dropped: int = 0
    ignored: int = 0
    refused_setpoints: int = 0
    foreign: int = 0
    impostors: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    stale: int = 0
    handler_errors: int = 0
