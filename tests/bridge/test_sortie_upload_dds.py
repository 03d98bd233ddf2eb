"""A route of two sorties through the bridge node over real DDS: one complete file pair per
sortie (an earlier plan's sortie files removed), and mission/upload of sortie 2 puts exactly
its files on the vehicle, verified."""
import json

import pytest
import rclpy
from vlpa_interfaces.msg import ErrorCode, MissionStatus
from vlpa_interfaces.srv import UploadMission

from sortie_readback import RTL, TAKEOFF, flight_length_m
from test_bridge_node_dds import (GEOREF, HOME_PX, TARGETS_PX, Bridge,
                                  assert_vehicle_holds_the_files, make_route)
from vlpa_planning.conversions import fill_route_geometry

# sortie 1: home -> targets[1] -> targets[0] -> home; sortie 2: home -> targets[2] -> home
LEGS_PX = [[HOME_PX, (180.0, 60.0), TARGETS_PX[1]],
           [TARGETS_PX[1], (380.0, 250.0), TARGETS_PX[0]],
           [TARGETS_PX[0], (300.0, 300.0), HOME_PX],
           [HOME_PX, (60.0, 200.0), TARGETS_PX[2]],
           [TARGETS_PX[2], HOME_PX]]


def two_sorties(mission_id: str):
    route = make_route(mission_id)
    route.options.max_flight_m = 5000.0
    fill_route_geometry(route, LEGS_PX, GEOREF, [0, 2])
    return route


@pytest.fixture(scope='module')
def px4(tmp_path_factory):
    rclpy.init()
    bridge = Bridge(tmp_path_factory.mktemp('sorties'), firmware='px4')
    yield bridge
    bridge.close()
    rclpy.shutdown()


def test_each_sortie_is_a_complete_file_pair(px4):
    folder = px4.output_root / 'two'
    folder.mkdir(parents=True)
    for stale in ('mission.plan', 'mission_3.waypoints'):
        (folder / stale).write_text('an earlier plan')
    (folder / 'notes.txt').write_text('kept')
    route = two_sorties('two')
    px4.route_pub.publish(route)
    status = px4.status('two', MissionStatus.STATE_FILES_WRITTEN)
    assert status.error.code == ErrorCode.SUCCESS, status.error.message
    assert list(status.sortie_plan_files) == [str(folder / 'mission_1.plan'),
                                              str(folder / 'mission_2.plan')]
    assert list(status.sortie_waypoints_files) == [str(folder / 'mission_1.waypoints'),
                                                   str(folder / 'mission_2.waypoints')]
    assert (status.plan_file, status.sortie) == (status.sortie_plan_files[0], 1)
    assert sorted(p.name for p in folder.iterdir()) == [
        'mission_1.plan', 'mission_1.waypoints', 'mission_2.plan', 'mission_2.waypoints',
        'notes.txt']
    for k, waypoints in enumerate(status.sortie_waypoints_files):
        _flown, _centres, items = flight_length_m(waypoints)  # asserts home to home
        assert items[0][0] == TAKEOFF and items[-1][0] == RTL  # the route returns, no land
        plan = json.loads((folder / f'mission_{k + 1}.plan').read_text())
        assert len(plan['mission']['items']) == len(items) == status.sortie_item_counts[k]


def test_upload_of_sortie_2_puts_exactly_its_files_on_the_vehicle(px4):
    px4.route_pub.publish(two_sorties('up2'))   # its files first: this test's own mission
    written = px4.status('up2', MissionStatus.STATE_FILES_WRITTEN)
    assert written.error.code == ErrorCode.SUCCESS, written.error.message
    response = px4.call('upload', UploadMission.Request(route=two_sorties('up2'), sortie=2))
    assert response.error.code == ErrorCode.SUCCESS, response.error.message
    status = px4.status('up2', MissionStatus.STATE_UPLOADED)
    assert status.sortie == 2 and status.plan_file.endswith('mission_2.plan')
    assert response.item_count == status.sortie_item_counts[1] != status.sortie_item_counts[0]
    received = px4.vehicle.wait_for('mission')
    assert received['result'] == 'SUCCESS'
    assert_vehicle_holds_the_files(received['items'], status, offset=0)
    bad = px4.call('upload', UploadMission.Request(route=two_sorties('up2'), sortie=3))
    assert bad.error.code == ErrorCode.INVALID_INPUT and 'sorties 1..2' in bad.error.message
