"""RViz markers of a route of two sorties (vlpa_planning.markers), built from a Route message by
hand: each flight's path in its own colour, its targets in that colour, numbered in order."""
import pytest
from geometry_msgs.msg import PoseStamped
from visualization_msgs.msg import Marker
from vlpa_interfaces.msg import PointedObject, Route

from vlpa_planning.geo import GeoReference
from vlpa_planning.markers import SORTIE_COLOURS, route_markers

GEOREF = GeoReference(42.8845, -85.4235, 42.877582, -85.414087, 512, 512)


def _route(sortie_starts, sortie_pose_starts):
    route = Route(mission_id='two', order=[0, 1, 2, 3], target_pose_index=[1, 2, 4, 5],
                  sortie_starts=sortie_starts, sortie_pose_starts=sortie_pose_starts)
    route.home.latitude, route.home.longitude = GEOREF.pixel_to_latlon(51.2, 51.2)
    route.targets = [PointedObject(label='building', x=x, y=y)
                     for x, y in ((100, 60), (150, 90), (60, 300), (90, 350))]
    corners = [(0, 0), (100, 50), (140, 80), (0, 0), (50, 300), (80, 340), (0, 0)]
    for east, north in corners:
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = east, -north, 60.0
        route.path.poses.append(pose)
    return route


def _by_ns(markers):
    out = {}
    for marker in markers.markers[1:]:
        out.setdefault(marker.ns, []).append(marker)
    return out


def test_each_sortie_has_its_path_and_its_targets_in_its_colour():
    markers = route_markers(_route([0, 2], [0, 3]), GEOREF, 28.0, Route().header.stamp)
    assert markers.markers[0].action == Marker.DELETEALL
    by_ns = _by_ns(markers)
    flights = by_ns['sorties']
    assert [len(f.points) for f in flights] == [4, 4]  # home, two targets, home: each
    assert flights[0].color == SORTIE_COLOURS[0] and flights[1].color == SORTIE_COLOURS[1]
    assert (flights[1].points[1].x, flights[1].points[1].y) == pytest.approx((50.0, -300.0))
    spheres = [m for m in by_ns['targets'] if m.type == Marker.SPHERE]
    assert [s.color for s in spheres] == [SORTIE_COLOURS[0]] * 2 + [SORTIE_COLOURS[1]] * 2
    labels = [m.text for m in by_ns['targets'] if m.type == Marker.TEXT_VIEW_FACING]
    assert labels == ['1', '2', '3', '4']


def test_one_flight_is_one_path_and_the_target_colour():
    route = _route([0], [0])
    route.path.poses = route.path.poses[:3] + route.path.poses[4:]
    route.target_pose_index = [1, 2, 3, 4]
    by_ns = _by_ns(route_markers(route, GEOREF, 28.0, Route().header.stamp))
    (flight,) = by_ns['sorties']
    assert len(flight.points) == 6
    spheres = [m for m in by_ns['targets'] if m.type == Marker.SPHERE]
    assert len({(s.color.r, s.color.g, s.color.b) for s in spheres}) == 1
    assert spheres[0].color not in SORTIE_COLOURS
