"""A new Scene of the mission in flight over real DDS: the bridge, the mission node and the tsp
node in their own processes, the MAVSDK vehicle in another (the graph of test_replan_dds, with
the tsp node, which reads every scene). A scene with an obstacle across the path ahead,
published while the vehicle flies, re-plans the targets left onto the vehicle around it; the
same scene again changes nothing. Without replan_on_scene a scene is only logged, and with
replan_confirm its re-plan is only written. A new target buried in the new obstacle does not
keep the vehicle from flying around it. A scene stamped after every progress and fix the
mission node holds waits for newer ones, and without them is not re-planned. The tsp node
never plans such a scene from home.

One graph and vehicle for the module; each test flies a mission of its own from the start."""
import subprocess
import sys
import time

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterType, ParameterValue
from vlpa_interfaces.msg import MissionStatus, Route, Scene
from vlpa_planning.conversions import error, pointed_object
from vlpa_planning.ros_common import LATCHED

from graph.test_replan_dds import (GEOREF, TARGETS_PX, WALL_PX, Flight,
                                   assert_flies_around_the_wall, crosses, flown_lines,
                                   make_route, mission_name, missions_taken, new_mission_event)

NEW_TARGET_PX = (250.0, 250.0)
TSP_GRACE_S = 3.0   # the tsp node runs a scene no mission claims after 2 s


class SceneFlight(Flight):
    """Flight, with the tsp node, and the scenes, routes and orders seen here."""

    def __init__(self, tmp):
        super().__init__(tmp)
        self.logs['tsp'] = tmp / 'tsp.log'
        with open(self.logs['tsp'], 'w') as out:
            self.processes['tsp'] = subprocess.Popen(
                [sys.executable, '-m', 'vlpa_planning.tsp_node', '--ros-args', '-r',
                 f'__ns:={self.namespace}'], stdout=out, stderr=subprocess.STDOUT)
        self.scene_pub = self.node.create_publisher(Scene, 'scene', LATCHED)
        self.routes, self.ordered = [], []
        self.node.create_subscription(Route, 'route/refined', self.routes.append, LATCHED)
        self.node.create_subscription(Route, 'route/ordered', self.ordered.append, LATCHED)

    def wait_for_tsp(self) -> None:
        """Until the tsp node takes scenes (it subscribes once it has loaded, or on a new
        machine compiled, the planner's kernels) and the mission node does: one published then
        is live to both. And until the tsp node listens to mission/active, and a little more
        for the mission node's latched one to reach it: before any, the tsp node runs a live
        scene at once (inflight), and the first test's would be ordered from home (seen once
        in ten runs)."""
        def subscribed(topic, names):
            infos = self.node.get_subscriptions_info_by_topic(self.node.resolve_topic_name(topic))
            return set(names) <= {info.node_name for info in infos}
        self.wait_for(lambda: subscribed('scene', ('tsp', 'mission')),
                      'the tsp and mission nodes on scene', 180.0)
        self.wait_for(lambda: subscribed('mission/active', ('tsp',)),
                      'the tsp node on mission/active', 30.0)
        settle = time.monotonic() + 1.0
        while time.monotonic() < settle:
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def on_scene(self, value: bool) -> None:
        self.set_parameter('replan_on_scene', ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=value))

    def publish_scene(self, mission_id: str, targets_px, obstacles=(), stamp=None) -> None:
        """A scene of `mission_id`, stamped now unless `stamp` says otherwise."""
        route = make_route(mission_id)
        scene = Scene(mission_id=mission_id, georef=route.georef, home=route.home,
                      targets=[pointed_object('building', x, y, GEOREF) for x, y in targets_px],
                      obstacles=list(obstacles), options=route.options, error=error())
        scene.header.stamp = self.node.get_clock().now().to_msg() if stamp is None else stamp
        scene.header.frame_id = 'map'
        self.scene_pub.publish(scene)

    def replanned(self, mission_id: str) -> Route:
        return self.wait_for(lambda: next((r for r in self.routes
                                           if r.replanned_from == mission_id), None),
                             f'a re-plan of {mission_id}')

    def logged(self, name: str, text: str) -> None:
        self.wait_for(lambda: text in self.logs[name].read_text(), f'{name} logging {text!r}')


@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    rclpy.init()
    flight = SceneFlight(tmp_path_factory.mktemp('scene_replan'))
    try:
        flight.wait_for_tsp()
        yield flight
    finally:
        flight.close()
        rclpy.shutdown()


def crane():
    x = sum(p[0] for p in WALL_PX) / len(WALL_PX)
    y = sum(p[1] for p in WALL_PX) / len(WALL_PX)
    return pointed_object('crane', x, y, GEOREF, region=WALL_PX)


def never_ordered(flight, mission_id: str) -> None:
    """The tsp node skipped the scene of `mission_id`, past its grace, and ordered nothing."""
    flight.logged('tsp', f'mission {mission_id}: not worked on')
    deadline = time.monotonic() + TSP_GRACE_S
    while time.monotonic() < deadline:
        rclpy.spin_once(flight.node, timeout_sec=0.05)
    assert not [r for r in flight.ordered if r.mission_id == mission_id], flight.log()


def test_a_scene_with_an_obstacle_ahead_re_plans_the_flight_around_it(flight):
    survey = mission_name('scene')
    flight.fly(survey)
    flight.on_scene(True)
    before = missions_taken(flight.vehicle)
    flight.publish_scene(survey, TARGETS_PX, [crane()])

    new = flight.replanned(survey)
    assert sorted(new.order) == [1, 2, 3] and new.obstacles[-1].label == 'crane'
    flight.status(new.mission_id, MissionStatus.STATE_UPLOADED)
    flight.logged('mission', f'mission {survey}: re-planned on the new scene as '
                             f'{new.mission_id}')
    assert_flies_around_the_wall(flight.vehicle, before)
    flight.vehicle.wait_for('current', where=lambda e: e['seq'] == 1)
    flight.wait_for(lambda: any(p.mission_id == new.mission_id for p in flight.progress),
                    'progress of the new mission')
    never_ordered(flight, survey)

    # the new mission has the crane: the same scene once more is nothing to re-plan, and an
    # older scene (a latched one, replayed) is not taken at all, whatever it says
    flight.publish_scene(survey, TARGETS_PX, [crane()])
    flight.logged('mission', f'mission {new.mission_id}: a scene of {survey}: nothing new: '
                             'nothing to re-plan')
    flight.publish_scene(survey, TARGETS_PX[:2], stamp=Time(sec=1))
    flight.logged('mission', f'mission {new.mission_id}: a scene of {survey} stamped 1.000, '
                             'not after')
    assert missions_taken(flight.vehicle) == before + 1


def test_a_scene_is_only_logged_without_replan_on_scene_and_only_written_with_confirm(flight):
    survey = mission_name('scene_off')
    flight.fly(survey)
    flight.on_scene(False)
    before = missions_taken(flight.vehicle)
    changed = [TARGETS_PX[0], TARGETS_PX[1], TARGETS_PX[3], NEW_TARGET_PX]   # 2 gone, 1 new
    flight.publish_scene(survey, changed)
    flight.logged('mission', f'mission {survey}: a scene of {survey}: targets [2] gone '
                             '(dropped); new targets [4] (building at')
    flight.logged('mission', 'not re-planned (replan_on_scene is false')
    never_ordered(flight, survey)
    assert not [r for r in flight.routes if r.replanned_from == survey]

    flight.on_scene(True)
    flight.set_confirm(True)
    flight.publish_scene(survey, changed)
    new = flight.replanned(survey)
    assert sorted(new.order) == [1, 3, 4]
    assert (new.targets[4].x, new.targets[4].y) == pytest.approx(NEW_TARGET_PX)
    written = flight.status(new.mission_id, MissionStatus.STATE_FILES_WRITTEN)
    assert written.plan_file
    flight.logged('bridge', f'mission {new.mission_id}: not auto-uploaded')
    flight.logged('mission', f're-planned on the new scene as {new.mission_id}')
    assert missions_taken(flight.vehicle) == before, 'nothing goes to the vehicle unasked'
    assert flight.progress[-1].mission_id == survey


def test_a_new_target_inside_the_new_obstacle_does_not_keep_the_vehicle_from_avoiding_it(flight):
    survey = mission_name('scene_buried')
    flight.fly(survey)
    flight.on_scene(True)
    before = missions_taken(flight.vehicle)
    buried = crane()   # its centre: 15 px deep, past the planner's two cell diagonals
    flight.publish_scene(survey, TARGETS_PX + [(buried.x, buried.y)], [buried])
    flight.logged('mission', f'mission {survey}: re-plan on the new scene GOAL_OCCUPIED')
    flight.logged('mission', 're-planning once more without its new targets')
    new = flight.replanned(survey)
    assert sorted(new.order) == [1, 2, 3] and len(new.targets) == len(TARGETS_PX)
    taken = new_mission_event(flight.vehicle, before)
    assert taken['result'] == 'SUCCESS'
    crossing = [line for line in flown_lines(taken['items']) if crosses(*line, WALL_PX)]
    assert not crossing, crossing


def test_a_scene_newer_than_the_vehicle_s_messages_is_not_re_planned_without_newer_ones(flight):
    # the sender of a scene may have seen a progress or fix this node has not: it waits for
    # messages no older than the scene (here, stamped a minute ahead: they never come)
    survey = mission_name('scene_ahead')
    flight.fly(survey)
    flight.on_scene(True)
    flight.set_wait(1.0)
    before = missions_taken(flight.vehicle)
    ahead = Time(sec=flight.node.get_clock().now().seconds_nanoseconds()[0] + 60)
    flight.publish_scene(survey, TARGETS_PX, [crane()], stamp=ahead)
    flight.logged('mission', f'mission {survey}: a scene of {survey}: not re-planned: the '
                             'mission/progress the caller saw')
    flight.logged('mission', 'within 1 s (replan_wait_s)')
    assert not [r for r in flight.routes if r.replanned_from == survey]
    assert missions_taken(flight.vehicle) == before
