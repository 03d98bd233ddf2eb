"""MISSION_ITEM_INT encoding and the readback comparison, without a vehicle."""

import math
import select
import socket
import threading

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.link import LinkConfig, MavlinkLink
from vlpa_bridge.wire import compare_wire, to_wire

from bridge_helpers import HOME, free_udp_port


@pytest.fixture
def mission(route):
    return build_mission(HOME, route, [5, 25], MissionOptions(home_alt_amsl_m=259.26,
                                                              fly_around=True))


def test_ardupilot_convention_puts_home_at_seq_0(mission):
    ardupilot = to_wire(mission, 'ardupilot')
    px4 = to_wire(mission, 'px4')
    assert len(ardupilot) == len(px4) + 1 == len(mission.items) + 1
    home = ardupilot[0]
    assert (home.seq, home.frame, home.command) == (0, 0, 16)
    assert (home.x, home.y, home.z) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7), 259.26)
    assert [w.seq for w in px4] == list(range(len(px4)))
    for ours, theirs in zip(ardupilot[1:], px4):
        assert (ours.frame, ours.command, ours.x, ours.y, ours.z) == \
            (theirs.frame, theirs.command, theirs.x, theirs.y, theirs.z)
    assert all(isinstance(w.x, int) and isinstance(w.y, int) for w in px4)
    # PX4 keeps the heading with a NaN yaw; ArduPilot Copter stores no yaw: it goes as 0
    takeoff_px4, takeoff_ardupilot = px4[0], ardupilot[1]
    assert math.isnan(takeoff_px4.param4) and takeoff_ardupilot.param4 == 0.0


def _ardupilot_readback(sent):
    """What ArduPilot reads back of `sent` (AP_Mission, see vlpa_bridge.wire): altitudes in
    whole centimetres, frames with the _INT suffix, no param2-4 where it stores none, its own
    home at seq 0."""
    int_frame = {0: 5, 3: 6, 10: 11}
    got = []
    for w in sent:
        w = w._replace(z=round(w.z * 100) / 100, frame=int_frame.get(w.frame, w.frame))
        if w.command in (16, 21, 22):
            w = w._replace(param2=0.0, param3=0.0, param4=0.0)
        got.append(w)
    got[0] = got[0]._replace(z=263.0)
    return got


def test_an_ardupilot_readback_matches_within_what_it_stores_and_not_beyond(route):
    mission = build_mission(HOME, route, [5, 25], MissionOptions(
        altitude_m=60.123, home_alt_amsl_m=259.26, fly_around=True, orbit_radius_m=27.6,
        orbit_turns=1.0))
    sent = to_wire(mission, 'ardupilot')
    loiter = next(w for w in sent if w.command == 18)
    assert (loiter.param1, loiter.param3) == (1.0, 28.0), 'whole turns and metres, as stored'
    got = _ardupilot_readback(sent)
    assert compare_wire(sent, got, 'ardupilot') is None
    assert compare_wire(to_wire(mission, 'px4'), got[1:], 'px4') is not None  # PX4 stays exact
    higher = list(got)
    higher[3] = higher[3]._replace(z=higher[3].z + 0.02)
    assert 'z sent' in compare_wire(sent, higher, 'ardupilot')
    other_loiter = [w._replace(param3=30.0) if w.command == 18 else w for w in got]
    assert 'param3' in compare_wire(sent, other_loiter, 'ardupilot')


def test_an_orbit_ardupilot_cannot_store_is_refused(route):
    mission = build_mission(HOME, route, [5], MissionOptions(
        altitude_m=60.0, fly_around=True, orbit_radius_m=300.0, home_alt_amsl_m=259.26))
    with pytest.raises(BridgeError) as caught:
        to_wire(mission, 'ardupilot')
    assert caught.value.code == BridgeCode.INVALID_MISSION and '255 m' in caught.value.message


def test_unknown_convention_is_refused(mission):
    with pytest.raises(BridgeError) as error:
        to_wire(mission, 'inav')
    assert error.value.code == BridgeCode.INVALID_INPUT


def test_readback_equal_after_float32_transport(mission):
    sent = to_wire(mission, 'px4')
    as_float32 = [w._replace(z=float(f'{w.z:.7g}'), param3=float(f'{w.param3:.7g}'))
                  for w in sent]
    assert compare_wire(sent, as_float32, 'px4') is None


@pytest.mark.parametrize('field, value, words', [
    ('x', 1, 'x sent'), ('command', 17, 'command sent'), ('frame', 0, 'frame sent'),
    ('z', 0.5, 'z sent'), ('param3', 99.0, 'param3 sent'), ('param4', 0.0, 'param4 sent'),
    ('autocontinue', 0, 'autocontinue'),
])
def test_readback_differences_are_named(mission, field, value, words):
    sent = to_wire(mission, 'px4')
    got = list(sent)
    got[7] = got[7]._replace(**{field: value + (getattr(got[7], field) if field in
                                                ('x', 'z') else 0)})
    difference = compare_wire(sent, got, 'px4')
    assert difference is not None and difference.startswith('item 7: ') and words in difference


def test_readback_count_and_ardupilot_home(mission):
    sent = to_wire(mission, 'ardupilot')
    assert 'holds' in compare_wire(sent, sent[:-1], 'ardupilot')
    moved_home = [sent[0]._replace(x=sent[0].x + 100, z=0.0)] + sent[1:]
    assert compare_wire(sent, moved_home, 'ardupilot') is None
    assert compare_wire(sent, moved_home, 'px4') is not None


class LossyRelay:
    """UDP relay between the link and the vehicle dropping every `drop_every`-th non-heartbeat
    datagram from the ground station."""

    def __init__(self, vehicle_port: int, drop_every: int):
        self.port = free_udp_port()
        self.ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ground.bind(('127.0.0.1', self.port))
        self.air = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.air.bind(('127.0.0.1', 0))
        self.vehicle = ('127.0.0.1', vehicle_port)
        self.drop_every = drop_every
        self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        ground_peer = None
        forwarded = 0
        while not self._stop.is_set():
            ready, _, _ = select.select([self.ground, self.air], [], [], 0.05)
            for sock in ready:
                data, peer = sock.recvfrom(65536)
                if sock is self.ground:
                    ground_peer = peer
                    is_heartbeat = len(data) > 9 and data[0] == 0xFD and data[7:10] == b'\0\0\0'
                    if not is_heartbeat:
                        forwarded += 1
                        if forwarded % self.drop_every == 0:
                            self.dropped += 1
                            continue
                    self.air.sendto(data, self.vehicle)
                elif ground_peer is not None:
                    self.ground.sendto(data, ground_peer)

    def close(self):
        self._stop.set()
        self._thread.join(2)
        self.ground.close()
        self.air.close()


def test_upload_survives_a_lossy_link_by_retrying(vehicle, mission):
    relay = LossyRelay(vehicle.port, drop_every=12)
    try:
        link = MavlinkLink(LinkConfig(f'udpout:127.0.0.1:{relay.port}', item_timeout_s=0.2,
                                      retries=4, link_timeout_s=3.0))
        with link:
            assert link.wait_connected(5.0)
            result = link.upload(mission)
    finally:
        relay.close()
    assert relay.dropped >= 10
    assert result.code == BridgeCode.SUCCESS, result.message
    assert len(vehicle.wait_for('mission')['items']) == len(mission.items) + 1
