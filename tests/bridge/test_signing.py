"""MAVLink 2 signing of the link, proven against a vehicle that verifies every frame with
pymavlink's own signature checks (signing_vehicle.py): it takes a signed upload, and refuses
an upload signed with another key, an unsigned one, and a replay of a captured one."""

import logging
import os
import struct
import time

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.link import LinkConfig, LinkState, MavlinkLink
from vlpa_bridge.wire import compare_wire, to_wire

from bridge_helpers import HOME, Vehicle, free_udp_port, lawnmower_route
from signing_vehicle import SigningVehicle
from udp_proxy import UdpProxy

FAST = dict(link_timeout_s=1.5, item_timeout_s=0.4, retries=3, command_timeout_s=0.4)
KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


def key_file(folder, key: bytes, name: str = 'key', text: bool = True, mode: int = 0o600):
    path = folder / name
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    with os.fdopen(descriptor, 'wb') as handle:
        handle.write(key.hex().encode() + b'\n' if text else key)
    os.chmod(path, mode)  # whatever the umask
    return str(path)


def mission(rows: int = 11, per_row: int = 10):
    route = lawnmower_route(rows, per_row)
    return build_mission(HOME, route, list(range(5, len(route) - 1, 10)),
                         MissionOptions(home_alt_amsl_m=259.26, fly_around=True))


def holds(vehicle: SigningVehicle, sent) -> bool:
    """The vehicle (an ArduPilot) holds `sent` as ArduPilot keeps it."""
    return compare_wire(to_wire(sent), list(vehicle.mission), 'ardupilot') is None


def connected_link(url: str, **config) -> MavlinkLink:
    link = MavlinkLink(LinkConfig(url, **{**FAST, **config}))
    assert link.wait_connected(5.0), 'no heartbeat from the vehicle'
    return link


@pytest.fixture
def vehicle():
    vehicle = SigningVehicle(free_udp_port(), KEY)
    yield vehicle
    vehicle.stop()


@pytest.mark.parametrize('text', [True, False], ids=['hex-file', 'raw-file'])
def test_a_signed_upload_is_verified_taken_and_read_back(vehicle, tmp_path, text):
    sent = mission()
    with connected_link(vehicle.url, signing_key_file=key_file(tmp_path, KEY, text=text)) as link:
        result = link.upload(sent)
        link_signing = link._conn.mav.signing
    assert result.code == BridgeCode.SUCCESS, result.message
    assert holds(vehicle, sent)
    assert 'MISSION_COUNT' in vehicle.accepted and 'MISSION_REQUEST_LIST' in vehicle.accepted
    assert vehicle.signing.goodsig_count == len(vehicle.accepted)
    assert vehicle.dropped == [] and vehicle.signing.badsig_count == 0
    # and the link verified the vehicle's frames with the same key
    assert link_signing.goodsig_count > len(sent.items)
    assert link_signing.badsig_count == link_signing.reject_count == 0


@pytest.mark.parametrize('forger', ['other key', 'no key'])
def test_a_forged_upload_is_refused_and_the_mission_kept(vehicle, tmp_path, forger):
    kept = mission(3, 4)
    with connected_link(vehicle.url, signing_key=KEY) as link:
        assert link.upload(kept).ok
    accepted = len(vehicle.accepted)
    # 'other key' also accepts what it cannot verify, or it would not even hear the vehicle
    config = dict(signing_key=OTHER_KEY, accept_unsigned=True) if forger == 'other key' else {}
    started = time.monotonic()
    with connected_link(vehicle.url, **config) as link:
        result = link.upload(mission())
    assert result.code == BridgeCode.TIMEOUT, result.message
    # the link outwaits a vehicle's own 1.5 s re-request timeout once per retry
    assert time.monotonic() - started < (FAST['retries'] + 1) * 1.5 + 2.0
    assert holds(vehicle, kept)
    assert len(vehicle.accepted) == accepted, 'the vehicle took a frame of the forger'
    assert len(vehicle.dropped) >= FAST['retries'] + 1   # MISSION_COUNT and its retries
    assert set(vehicle.dropped) == {'Invalid signature'}
    refused = vehicle.signing.badsig_count if forger == 'other key' \
        else vehicle.signing.reject_count
    assert refused == len(vehicle.dropped)


def test_a_signed_link_hears_no_vehicle_signing_with_another_key(tmp_path):
    vehicle = SigningVehicle(free_udp_port(), OTHER_KEY)
    try:
        link = MavlinkLink(LinkConfig(vehicle.url, signing_key=KEY, **FAST))
        with link:
            assert not link.wait_connected(1.0)
            assert link.state == LinkState.WAITING
            assert link.upload(mission(3, 4)).code == BridgeCode.NOT_READY
            signing = link._conn.mav.signing
            assert signing.badsig_count > 0 and signing.goodsig_count == 0
    finally:
        vehicle.stop()


def test_a_signed_link_ignores_an_unsigned_vehicle():
    vehicle = Vehicle(free_udp_port())   # MAVSDK: no signing at all
    try:
        link = MavlinkLink(LinkConfig(vehicle.url, signing_key=KEY, **FAST))
        with link:
            assert not link.wait_connected(1.0)
            assert link.state == LinkState.WAITING
    finally:
        vehicle.stop()


def signature_timestamp(frame: bytes) -> int:
    """The 48-bit timestamp of a signed MAVLink 2 frame (10 us units since 2015)."""
    low, high = struct.unpack('<IH', frame[-12:-6])
    return low + (high << 32)


@pytest.mark.parametrize('signed', [True, False], ids=['signed', 'unsigned-control'])
def test_a_replayed_upload_is_refused(signed):
    """An upload captured on the wire and sent again after another one: a signed vehicle drops
    every frame of it (their timestamps are not newer than its stream's); the same replay to
    an unsigned vehicle puts the old mission back, so the replay is a real one."""
    key = KEY if signed else None
    vehicle = SigningVehicle(free_udp_port(), key)
    proxy = UdpProxy(vehicle.port)
    first, second = mission(2, 3), mission(3, 2)
    try:
        with connected_link(proxy.url, signing_key=key) as link:
            assert link.upload(first).ok
            captured = list(proxy.sent)
            assert link.upload(second).ok
        assert holds(vehicle, second)
        if signed:
            stamps = [signature_timestamp(frame) for frame in proxy.sent]
            assert all(a < b for a, b in zip(stamps, stamps[1:])), 'timestamps not monotonic'
        before = len(vehicle.dropped)
        proxy.replay(captured)
        if signed:
            assert vehicle.wait_for(lambda v: len(v.dropped) == before + len(captured))
            assert set(vehicle.dropped[before:]) == {'Invalid signature'}
            assert holds(vehicle, second)
        else:
            assert vehicle.wait_for(lambda v: holds(v, first)), 'the control replay failed'
    finally:
        proxy.close()
        vehicle.stop()


def test_a_key_file_open_to_others_is_refused(tmp_path):
    path = key_file(tmp_path, KEY, mode=0o640)
    with pytest.raises(BridgeError) as error:
        MavlinkLink(LinkConfig('udpout:127.0.0.1:14550', signing_key_file=path))
    assert error.value.code == BridgeCode.INVALID_INPUT
    assert path in error.value.message and 'chmod 600' in error.value.message


@pytest.mark.parametrize('key', [b'short', 'zz' * 32, bytes(33)])
def test_bad_signing_keys_raise(key):
    with pytest.raises(BridgeError) as error:
        MavlinkLink(LinkConfig('udpout:127.0.0.1:14550', signing_key=key))
    assert error.value.code == BridgeCode.INVALID_INPUT


def test_the_key_is_in_no_log_and_no_repr(vehicle, tmp_path, caplog):
    caplog.set_level(logging.DEBUG)
    config = LinkConfig(vehicle.url, signing_key_file=key_file(tmp_path, KEY), **FAST)
    with MavlinkLink(config) as link:
        assert link.wait_connected(5.0)
        assert link.upload(mission(2, 2)).ok
    text = caplog.text + repr(LinkConfig(vehicle.url, signing_key=KEY))
    assert 'connected' in caplog.text
    assert KEY.hex() not in text.lower() and repr(KEY) not in text
