"""MAVLink 2 signing without sockets: what is refused, each counted by its reason, and the valid stream
never disturbed."""

import os

import pytest
from pymavlink.dialects.v20 import common as M

from gcs.protocol.counters import LinkCounters
from gcs.protocol.framing import encode, new_parser, parse_datagram
from gcs.protocol.signing import (MAX_AGE_TICKS, SIGNING_KEY_ENV, SigningError, SigningKey, SigningState,
                                  key_from_options, signing_timestamp_now)

KEY = SigningKey(bytes(range(32)))
OTHER = SigningKey(bytes(range(1, 33)))


def _sender(key=KEY, sysid=1):
    mav = new_parser(sysid, 1)
    if key is not None:
        SigningState(key, LinkCounters()).attach(mav)
    return mav


def _heartbeat(mav):
    return encode(mav, M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))


@pytest.fixture
def receiver():
    counters = LinkCounters()
    mav = new_parser()
    SigningState(KEY, counters).attach(mav)
    return mav, counters


def test_signed_with_the_key_is_accepted(receiver):
    rx, counters = receiver
    tx = _sender()
    for _ in range(3):
        msgs, bad = parse_datagram(rx, _heartbeat(tx))
        assert [m.get_type() for m in msgs] == ["HEARTBEAT"] and bad == 0


@pytest.mark.parametrize("sender, counter", [(None, "unsigned"), (OTHER, "bad_signature")])
def test_unsigned_and_another_key_are_refused_and_counted(receiver, sender, counter):
    rx, counters = receiver
    msgs, bad = parse_datagram(rx, _heartbeat(_sender(sender)))
    assert msgs == [] and bad == 1 and getattr(counters, counter) == 1


def test_radio_status_may_come_unsigned(receiver):
    rx, _ = receiver
    msgs, _ = parse_datagram(rx, encode(_sender(None), M.MAVLink_radio_status_message(200, 190, 50, 40, 30, 0, 0)))
    assert [m.get_type() for m in msgs] == ["RADIO_STATUS"]


def test_a_replay_is_refused_even_from_another_parser_of_the_same_end():
    counters, streams = LinkCounters(), {}
    a, b = new_parser(), new_parser()  # two senders' parsers of one ground station share the streams
    SigningState(KEY, counters, streams=streams).attach(a)
    SigningState(KEY, counters, streams=streams).attach(b)
    packet = _heartbeat(_sender())
    assert parse_datagram(a, packet)[0]
    assert parse_datagram(a, packet)[0] == [] and counters.replayed == 1
    assert parse_datagram(b, packet)[0] == [] and counters.replayed == 2  # replayed from elsewhere


def test_a_timestamp_more_than_a_minute_old_is_refused(receiver):
    rx, counters = receiver
    tx = _sender()
    tx.signing.timestamp = signing_timestamp_now() - MAX_AGE_TICKS - 100_000
    packet = M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(tx)  # pack: not encode, which would refresh it
    assert parse_datagram(rx, packet)[0] == [] and counters.stale == 1


def test_a_forged_packet_with_a_future_timestamp_never_locks_out_the_real_stream(receiver):
    rx, counters = receiver
    forger = _sender(OTHER)  # same link id, system and component as the real vehicle
    forger.signing.timestamp = signing_timestamp_now() + 10**12
    forged = M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(forger)
    assert parse_datagram(rx, forged)[0] == [] and counters.bad_signature == 1
    # pymavlink 2.4.50 would have recorded the forged timestamp first, refusing every real packet after it
    assert parse_datagram(rx, _heartbeat(_sender()))[0], "the real vehicle was locked out"


def test_keys_come_from_files_or_the_environment_never_shown(tmp_path, monkeypatch):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY.secret)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.secret.hex() + "\n")
    assert SigningKey.from_file(raw) == SigningKey.from_file(hexed) == KEY
    assert KEY.secret.hex() not in repr(KEY) and KEY.key_id in repr(KEY)
    monkeypatch.setenv(SIGNING_KEY_ENV, OTHER.secret.hex())
    assert key_from_options(None) == OTHER and key_from_options(str(raw)) == KEY
    monkeypatch.delenv(SIGNING_KEY_ENV)
    assert key_from_options(None) is None
    bad = tmp_path / "bad.key"
    bad.write_text("not a key")
    for path in (bad, tmp_path / "missing.key"):
        with pytest.raises(SigningError) as e:
            SigningKey.from_file(path)
        assert str(path) in str(e.value) and "\n" not in str(e.value)
    assert os.environ.get(SIGNING_KEY_ENV) is None


def test_each_vehicle_key_is_derived_from_the_fleet_key_and_its_system_id():
    keys = [KEY.for_vehicle(s) for s in range(1, 256)]
    assert len({k.secret for k in keys}) == 255 and KEY.secret not in {k.secret for k in keys}
    assert KEY.for_vehicle(7) == SigningKey(bytes(range(32))).for_vehicle(7)  # the same on every machine
    assert OTHER.for_vehicle(7) != KEY.for_vehicle(7)
    for bad in (0, 256):
        with pytest.raises(SigningError, match="no vehicle key"):
            KEY.for_vehicle(bad)


def test_a_ground_station_checks_each_vehicle_with_its_own_key():
    counters = LinkCounters()
    gcs = new_parser(255, 190)
    SigningState(KEY, counters, per_vehicle=True).attach(gcs)
    v1, v2 = _sender(KEY.for_vehicle(1), 1), _sender(KEY.for_vehicle(2), 2)
    posing = _sender(KEY.for_vehicle(1), 2)  # vehicle 1's key on packets that say they are vehicle 2's
    fleet_key = _sender(KEY, 3)              # the fleet's secret itself, as a vehicle's key
    heard, _ = parse_datagram(gcs, _heartbeat(v1) + _heartbeat(v2) + _heartbeat(posing) + _heartbeat(fleet_key))
    assert [m.get_srcSystem() for m in heard] == [1, 2] and counters.bad_signature == 2
