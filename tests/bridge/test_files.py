"""QGC .plan / .waypoints files: our writers, our readers, and pymavlink's mavwp as a judge."""

import json
import math
import os
from dataclasses import replace
from pathlib import Path

import pytest

os.environ['MAVLINK20'] = '1'
from pymavlink import mavwp  # noqa: E402

from vlpa_bridge.builder import MissionOptions, build_mission, geofence_from_bounds  # noqa: E402
from vlpa_bridge.errors import BridgeCode, BridgeError  # noqa: E402
from vlpa_bridge import qgc_files  # noqa: E402
from vlpa_bridge.mission import FenceCircle, Geofence, RallyPoint  # noqa: E402
from vlpa_bridge.qgc_files import (  # noqa: E402
    read_mission_file, read_plan, read_plan_geofence, read_plan_rally, read_waypoints,
    write_plan, write_waypoints)

from bridge_helpers import HOME  # noqa: E402

BENCHMARK = Path('/work/shared/benchmark/nano30')


@pytest.fixture
def mission(route):
    options = MissionOptions(home_alt_amsl_m=259.264979, fly_around=True, orbit_radius_m=30.0,
                             orbit_turns=2.0)
    return build_mission(HOME, route, list(range(3, len(route) - 1, 9)), options)


def same(a, b, tol=1e-9):
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol


def assert_items_equal(ours, theirs, tol=1e-9):
    assert len(ours) == len(theirs)
    for i, (a, b) in enumerate(zip(ours, theirs)):
        assert (a.command, a.frame, a.autocontinue) == (b.command, b.frame, b.autocontinue), i
        assert same(a.lat, b.lat, tol) and same(a.lon, b.lon, tol) and same(a.alt, b.alt, tol), i
        assert all(same(p, q, tol) for p, q in zip(a.params, b.params)), i


def test_waypoints_round_trip_and_mavwp_reads_the_same_items(mission, tmp_path):
    path = tmp_path / 'm.waypoints'
    write_waypoints(path, mission)
    back = read_waypoints(path)
    assert (back.home_lat, back.home_lon, back.home_alt_amsl) == \
        pytest.approx((mission.home_lat, mission.home_lon, mission.home_alt_amsl), abs=1e-8)
    assert_items_equal(mission.items, back.items, tol=1e-8)

    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission.items) + 1
    home = loader.wp(0)
    assert (home.seq, home.frame, home.current) == (0, 0, 1)
    assert (home.x, home.y, home.z) == pytest.approx(
        (mission.home_lat, mission.home_lon, mission.home_alt_amsl), abs=1e-8)
    for seq, item in enumerate(mission.items, start=1):
        w = loader.wp(seq)
        assert (w.seq, w.command, w.frame, bool(w.autocontinue), w.current) == \
            (seq, item.command, item.frame, item.autocontinue, 0)
        assert (w.x, w.y) == pytest.approx((item.lat, item.lon), abs=1e-8)
        assert w.z == pytest.approx(item.alt, abs=1e-6)
        theirs = (w.param1, w.param2, w.param3, w.param4)
        assert all(same(a, b, 1e-8) for a, b in zip(item.params, theirs)), seq


def test_plan_through_qgc_schema_and_mavwp(mission, tmp_path):
    fence = geofence_from_bounds(HOME[0] + 0.001, HOME[1] - 0.001,
                                 HOME[0] - 0.006, HOME[1] + 0.005)
    plan_path = tmp_path / 'm.plan'
    write_plan(plan_path, replace(mission, fence=(fence,)), firmware='px4')
    data = json.loads(plan_path.read_text())
    assert (data['fileType'], data['version']) == ('Plan', 1)
    assert data['mission']['version'] == 2 and data['mission']['firmwareType'] == 12
    assert data['mission']['plannedHomePosition'] == \
        [mission.home_lat, mission.home_lon, mission.home_alt_amsl]
    assert data['rallyPoints'] == {'points': [], 'version': 2}
    polygon = data['geoFence']['polygons'][0]
    assert polygon['inclusion'] is True and len(polygon['polygon']) == 4
    entries = data['mission']['items']
    assert [e['doJumpId'] for e in entries] == list(range(1, len(mission.items) + 1))
    for entry, item in zip(entries, mission.items):
        assert entry['type'] == 'SimpleItem'
        assert (entry['command'], entry['frame'], entry['autoContinue']) == \
            (item.command, item.frame, item.autocontinue)
        assert len(entry['params']) == 7
        assert entry['params'][4:] == [item.lat, item.lon, item.alt]
        if item.frame == 3:
            assert entry['AltitudeMode'] == 1 and entry['Altitude'] == item.alt
        assert [math.nan if p is None else p for p in entry['params'][:4]] == \
            pytest.approx(list(item.params), nan_ok=True)

    back = read_plan(plan_path)
    assert (back.home_lat, back.home_lon, back.home_alt_amsl) == \
        (mission.home_lat, mission.home_lon, mission.home_alt_amsl)
    assert_items_equal(mission.items, back.items, tol=0.0)
    assert read_plan_geofence(plan_path) == (fence,)

    # .plan -> our reader -> .waypoints -> mavwp: the same items as the mission we planned
    wpl_path = tmp_path / 'from_plan.waypoints'
    write_waypoints(wpl_path, back)
    loader = mavwp.MAVWPLoader()
    loader.load(str(wpl_path))
    theirs = [loader.wp(i) for i in range(1, loader.count())]
    assert [(w.command, w.frame) for w in theirs] == [(i.command, i.frame) for i in mission.items]
    assert [c for w in theirs for c in (w.x, w.y)] == \
        pytest.approx([c for i in mission.items for c in (i.lat, i.lon)], abs=1e-8)


def test_amsl_plan_marks_absolute_altitude(route, tmp_path):
    options = MissionOptions(altitude_frame='amsl', home_alt_amsl_m=250.0, altitude_m=330.0)
    mission = build_mission(HOME, route, [], options)
    path = tmp_path / 'amsl.plan'
    write_plan(path, mission)
    data = json.loads(path.read_text())
    waypoint = data['mission']['items'][1]
    assert (waypoint['frame'], waypoint['AltitudeMode'], waypoint['Altitude']) == (0, 2, 330.0)
    assert data['mission']['globalPlanAltitudeMode'] == 2
    assert data['mission']['firmwareType'] == 3


def test_mavwp_written_file_is_read_by_us(mission, tmp_path):
    ours = tmp_path / 'ours.waypoints'
    theirs = tmp_path / 'theirs.waypoints'
    write_waypoints(ours, mission)
    loader = mavwp.MAVWPLoader()
    loader.load(str(ours))
    loader.wp(3).comment = 'a comment line mavwp writes'
    loader.save(str(theirs))
    back = read_waypoints(theirs)
    assert_items_equal(mission.items, back.items, tol=1e-6)


def test_crlf_and_spaces_are_read(tmp_path):
    text = ('QGC WPL 110\r\n'
            '0\t1\t0\t16\t0\t0\t0\t0\t42.8802617\t-85.4136781\t259.264979\t1\r\n'
            '1 0 3 16 0 0 0 0 42.87946870 -85.41148070 100.000000 1\r\n\r\n')
    path = tmp_path / 'crlf.waypoints'
    path.write_bytes(text.encode())
    mission = read_mission_file(path)
    assert mission.home_alt_amsl == pytest.approx(259.264979)
    assert len(mission.items) == 1 and mission.items[0].lat == pytest.approx(42.8794687)


def test_written_files_are_readable_by_others(mission, tmp_path):
    path = tmp_path / 'm.waypoints'
    write_waypoints(path, mission)
    assert path.stat().st_mode & 0o777 == 0o644
    path.chmod(0o600)
    write_waypoints(path, mission)
    assert path.stat().st_mode & 0o777 == 0o600


def test_write_is_atomic_when_the_rename_fails(mission, tmp_path, monkeypatch):
    path = tmp_path / 'm.plan'
    write_plan(path, mission)
    before = path.read_bytes()

    def failing_replace(src, dst):
        raise OSError('disk pulled')

    monkeypatch.setattr(qgc_files.os, 'replace', failing_replace)
    shorter = mission.__class__(mission.home_lat, mission.home_lon, 1.0, mission.items[:2])
    with pytest.raises(BridgeError) as error:
        write_plan(path, shorter)
    assert error.value.code == BridgeCode.FILE_ERROR and 'disk pulled' in error.value.message
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['m.plan']


@pytest.mark.parametrize('text, words', [
    ('', 'first line'),
    ('QGC WPL 100\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n', 'first line'),
    ('QGC WPL 110\n', 'no home'),
    ('QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n', '12 fields'),
    ('QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n', 'line 2'),
    ('QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n2\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n',
     'index 2, expected 1'),
    ('QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n', 'frame 0'),
])
def test_malformed_waypoints_name_the_problem(tmp_path, text, words):
    path = tmp_path / 'bad.waypoints'
    path.write_text(text)
    with pytest.raises(BridgeError) as error:
        read_waypoints(path)
    assert error.value.code == BridgeCode.FILE_ERROR
    assert words in error.value.message and str(path) in error.value.message


@pytest.mark.parametrize('data, words', [
    ('not json', 'not JSON'),
    ({'fileType': 'Mission'}, 'fileType'),
    ({'fileType': 'Plan', 'mission': {'version': 1}}, 'version 2'),
    ({'fileType': 'Plan', 'mission': {'version': 2, 'items': []}}, 'plannedHomePosition'),
    ({'fileType': 'Plan', 'mission': {'version': 2, 'plannedHomePosition': [1, 2, 3],
                                      'items': [{'type': 'ComplexItem'}]}}, 'ComplexItem'),
    ({'fileType': 'Plan', 'mission': {'version': 2, 'plannedHomePosition': [1, 2, 3],
                                      'items': [{'type': 'SimpleItem', 'command': 16,
                                                 'frame': 3, 'params': [0, 0]}]}}, '7 numbers'),
])
def test_malformed_plans_name_the_problem(tmp_path, data, words):
    path = tmp_path / 'bad.plan'
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    with pytest.raises(BridgeError) as error:
        read_plan(path)
    assert error.value.code == BridgeCode.FILE_ERROR and words in error.value.message


def test_missing_file_and_unknown_extension(tmp_path):
    with pytest.raises(BridgeError) as missing:
        read_mission_file(tmp_path / 'nope.plan')
    with pytest.raises(BridgeError) as unknown:
        read_mission_file(tmp_path / 'mission.kml')
    assert missing.value.code == unknown.value.code == BridgeCode.FILE_ERROR
    assert 'extension' in unknown.value.message


def test_all_human_benchmark_plans_parse():
    files = sorted(BENCHMARK.glob('human*/*.waypoints'))
    if not files:
        pytest.skip(f'benchmark data absent: no {BENCHMARK}/human*/*.waypoints')
    assert len(files) == 60
    counts = {}
    for path in files:
        mission = read_waypoints(path)
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == len(mission.items) + 1, path
        assert mission.home_alt_amsl == pytest.approx(loader.wp(0).z)
        assert all(item.command == 16 and item.frame == 3 and item.alt == 100.0
                   for item in mission.items), path
        counts[path.parent.name] = counts.get(path.parent.name, 0) + len(mission.items)
    assert counts == {'human': 425, 'human_avoid_lakes': 430}
    assert b'\r\n' in (BENCHMARK / 'human_avoid_lakes' / '3.waypoints').read_bytes()


def test_plan_keeps_exclusions_circles_and_rally_points(mission, tmp_path):
    inclusion = geofence_from_bounds(HOME[0] + 0.001, HOME[1] - 0.001,
                                     HOME[0] - 0.006, HOME[1] + 0.005)
    lake = Geofence(((HOME[0] - 0.002, HOME[1]), (HOME[0] - 0.002, HOME[1] + 0.001),
                     (HOME[0] - 0.003, HOME[1] + 0.0005)), inclusion=False)
    tower = FenceCircle(HOME[0] - 0.004, HOME[1] + 0.002, 42.0)
    rally = RallyPoint(HOME[0], HOME[1], 100.0)
    path = tmp_path / 'm.plan'
    write_plan(path, replace(mission, fence=(inclusion, lake, tower), rally=(rally,)))
    data = json.loads(path.read_text())
    assert data['geoFence']['version'] == 2
    assert [(p['inclusion'], len(p['polygon']), p['version'])
            for p in data['geoFence']['polygons']] == [(True, 4, 1), (False, 3, 1)]
    assert data['geoFence']['polygons'][1]['polygon'] == [list(v) for v in lake.polygon]
    assert data['geoFence']['circles'] == [
        {'circle': {'center': [tower.lat, tower.lon], 'radius': 42.0}, 'inclusion': False,
         'version': 1}]
    assert data['rallyPoints'] == {'points': [[HOME[0], HOME[1], 100.0]], 'version': 2}
    assert read_plan_geofence(path) == (inclusion, lake, tower)
    assert read_plan_rally(path) == (rally,)
    assert_items_equal(mission.items, read_plan(path).items, tol=0.0)
