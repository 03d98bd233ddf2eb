"""The link to the MAVSDK vehicle through a faulty UDP proxy (udp_proxy.py: seeded loss,
duplication and reordering of datagrams, both directions), with the mission protocol's
timeouts (250 ms per item, 5 retries): an upload and a readback at 20 % loss succeed with
exactly what the vehicle holds, and no answer at any loss is SUCCESS for a mission the
vehicle does not hold.

Success rates over many seeds: benchmarks/link_faults.py.
"""

import time

import pytest

from vlpa_bridge.builder import MissionOptions, build_mission
from vlpa_bridge.errors import BridgeCode
from vlpa_bridge.link import LinkConfig, MavlinkLink
from vlpa_bridge.wire import compare_wire, to_wire

from bridge_helpers import HOME, lawnmower_route
from udp_proxy import UdpProxy

PROTOCOL = dict(item_timeout_s=0.25, retries=5, link_timeout_s=5.0)
FAILURES = (BridgeCode.TIMEOUT, BridgeCode.LINK_LOST, BridgeCode.VEHICLE_REJECTED,
            BridgeCode.READBACK_MISMATCH)


def mission(rows: int = 2, per_row: int = 5):
    route = lawnmower_route(rows, per_row)
    return build_mission(HOME, route, [5], MissionOptions(home_alt_amsl_m=259.26,
                                                          fly_around=True))


@pytest.fixture
def proxy(vehicle, request):
    proxy = UdpProxy(vehicle.port, seed=request.param if hasattr(request, 'param') else 0)
    yield proxy
    proxy.close()


@pytest.fixture
def link(proxy):
    with MavlinkLink(LinkConfig(proxy.url, **PROTOCOL)) as link:
        assert link.wait_connected(5.0), 'no heartbeat from the vehicle'
        yield link


def holds(vehicle, sent) -> bool:
    got = vehicle.mission()
    return got is not None and compare_wire(to_wire(sent), got, 'px4') is None


@pytest.mark.parametrize('proxy', [0, 1], indirect=True)
@pytest.mark.parametrize('faults', [{}, dict(duplicate=0.1, reorder=0.1)],
                         ids=['clean', 'duplicated-reordered'])
def test_an_upload_without_loss_succeeds(vehicle, proxy, link, faults):
    sent = mission()
    proxy.duplicate, proxy.reorder = faults.get('duplicate', 0.0), faults.get('reorder', 0.0)
    result = link.upload(sent, timeout_s=5.0)
    assert result.code == BridgeCode.SUCCESS, result.message
    assert result.duration_s < 3.0
    time.sleep(0.2)   # the vehicle's event comes through a pipe
    assert holds(vehicle, sent)


@pytest.mark.parametrize('proxy', [0, 1, 2], indirect=True)
@pytest.mark.parametrize('faults', [{}, dict(duplicate=0.05, reorder=0.05)],
                         ids=['lossy', 'lossy-duplicated-reordered'])
def test_a_readback_at_20_percent_loss_reads_what_the_vehicle_holds(vehicle, proxy, link,
                                                                    faults):
    sent = mission()
    assert link.upload(sent).ok
    proxy.loss = 0.2
    proxy.duplicate, proxy.reorder = faults.get('duplicate', 0.0), faults.get('reorder', 0.0)
    started = time.monotonic()
    result = link.download(timeout_s=15.0)
    assert result.code == BridgeCode.SUCCESS, result.message
    assert time.monotonic() - started < 15.0
    assert compare_wire(to_wire(sent), list(result.items), 'px4') is None
    assert proxy.counts['dropped'] > 0


@pytest.mark.parametrize('proxy', [0, 3], indirect=True)
def test_an_upload_at_20_percent_loss_succeeds(vehicle, proxy, link):
    """The vehicle drives an upload: the link outwaits its re-requests, starts a stalled
    transfer again, and takes a lost final ACK to the readback, which alone says SUCCESS."""
    sent = mission()
    proxy.loss = 0.2
    result = link.upload(sent, timeout_s=60.0)
    assert result.code == BridgeCode.SUCCESS, result.message
    time.sleep(0.2)   # the vehicle's event comes through a pipe
    assert holds(vehicle, sent)
    assert proxy.counts['dropped'] > 0


@pytest.mark.parametrize('proxy', [0, 1], indirect=True)
def test_a_readback_at_50_percent_loss_is_right_or_a_clear_failure(vehicle, proxy, link):
    sent = mission(1, 4)
    assert link.upload(sent).ok
    proxy.loss = 0.5
    started = time.monotonic()
    result = link.download(timeout_s=4.0)
    elapsed = time.monotonic() - started
    assert elapsed < 4.0 + PROTOCOL['item_timeout_s'] + 0.5
    if result.ok:
        assert compare_wire(to_wire(sent), list(result.items), 'px4') is None
    else:
        assert result.code in (BridgeCode.TIMEOUT, BridgeCode.LINK_LOST), result.message


@pytest.mark.parametrize('proxy', [0, 1], indirect=True)
@pytest.mark.parametrize('faults', [dict(loss=0.2), dict(loss=0.5),
                                    dict(loss=0.2, duplicate=0.1, reorder=0.1)],
                         ids=['20%', '50%', '20%-duplicated-reordered'])
def test_a_lossy_upload_is_never_a_false_success(vehicle, proxy, link, faults):
    """SUCCESS only for the mission the vehicle holds; else a failure code."""
    sent = mission(1, 4)
    proxy.loss = faults['loss']
    proxy.duplicate, proxy.reorder = faults.get('duplicate', 0.0), faults.get('reorder', 0.0)
    result = link.upload(sent, timeout_s=4.0)
    time.sleep(0.2)
    if result.ok:
        assert holds(vehicle, sent), 'SUCCESS for a mission the vehicle does not hold'
    else:
        assert result.code in FAILURES, result.message
