"""The TSP node: `scene` -> `route/ordered` (latched), plus the `order_waypoints` service.

Orders the scene's targets from home on obstacle-aware distances (vlpa_planning.planner); the
ordered route's legs are straight, the A* node refines them on the obstacle grid the route
carries (`grid`), so a mission's grid is built once. A mission that returns home gets
the return leg (the route is closed) whatever the `tour` parameter, which only chooses the
ordering objective; `tour: closed` also closes the route of a mission that does not return.
With a flight limit (options.max_flight_m > 0) the targets are split into sorties, closed
flights from home each within it (vlpa_planning.sorties), and the route is closed. The split
measures legs on the grid, at the image centre's scale, and the A* node measures them on
WGS-84: the limit it splits to is less the grid's scale error (`geo.scale_spread`), so that no
flight goes over the limit as flown.
"""
import time

from rclpy.node import Node
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from vlpa_interfaces.msg import ErrorCode, Route, Scene
from vlpa_interfaces.srv import OrderWaypoints

from vlpa_planning.conversions import (error, fill_route_geometry, flight_limit, georef_from_msg,
                                       move_targets, returns_home, route_from, visit_length)
from vlpa_planning.geo import scale_spread
from vlpa_planning.planner import order_sorties, order_targets, warm_up
from vlpa_planning.ros_common import (LATCHED, PipelineSubscription, declare_grid_parameters,
                                      frame_msg, frame_of, spin, stage_error)
from vlpa_planning.sorties import ROUTING_BUDGET_S


class TspNode(Node):

    def __init__(self):
        super().__init__('tsp')
        declare_grid_parameters(self)
        warm_up()
        self.declare_parameter('tour', 'auto', ParameterDescriptor(
            description='Ordering objective. auto: closed tour when the mission returns home, '
                        'else open path; or force "open" / "closed". A mission that returns '
                        'home always gets its return leg'))
        if self.get_parameter('tour').value not in ('auto', 'open', 'closed'):
            raise ValueError(f'tour must be auto, open or closed, got '
                             f'{self.get_parameter("tour").value!r}')
        self.declare_parameter('time_budget_s', 0.3, ParameterDescriptor(
            description='Time the TSP solver may use beyond exact small cases, seconds',
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=60.0)]))
        self.declare_parameter('routing_budget_s', ROUTING_BUDGET_S, ParameterDescriptor(
            description='Work for splitting targets into sorties with PyVRP, in seconds of '
                        'this machine (a counted number of iterations, so the same scene '
                        'gives the same sorties; 0: the cut tour alone)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=600.0)]))
        # the input before the outputs: a client that sees them and publishes is live input
        self._input = PipelineSubscription(self, Scene, 'scene', self._on_scene)
        self._pub = self.create_publisher(Route, 'route/ordered', LATCHED)
        self.create_service(OrderWaypoints, 'order_waypoints', self._on_order)

    def _closed_objective(self, scene: Scene) -> bool:
        tour = self.get_parameter('tour').value
        return returns_home(scene.options) if tour == 'auto' else tour == 'closed'

    def order(self, scene: Scene) -> Route:
        started = time.perf_counter()
        route = route_from(scene, scene.error, self.get_clock().now().to_msg())
        if scene.error.code != ErrorCode.SUCCESS:
            return route
        try:
            limit = flight_limit(scene.options)
            route.closed = limit > 0 or returns_home(scene.options) or \
                self._closed_objective(scene)
            self._order(scene, route, limit)
        except Exception as exc:  # every failure becomes the route's code, none kills the node
            route.error = stage_error(self, scene.mission_id, 'ordering', exc)
        route.planning_time_s = time.perf_counter() - started
        return route

    def _order(self, scene: Scene, route: Route, limit: float) -> None:
        georef = georef_from_msg(scene.georef)
        home_px = georef.latlon_to_pixel(scene.home.latitude, scene.home.longitude)
        targets_px = [(t.x, t.y) for t in scene.targets]
        budget = self.get_parameter('time_budget_s').value
        frame = frame_of(self, scene, {'home': home_px})
        if frame.note:
            route.warnings.append(frame.note)
        (home_on_grid,) = frame.on_grid([home_px])
        if limit > 0:
            result = order_sorties(home_on_grid, frame.on_grid(targets_px), frame.grid,
                                   limit / (1.0 + scale_spread(georef)),
                                   [visit_length(scene.options)] * len(targets_px),
                                   time_budget_s=budget,
                                   routing_budget_s=self.get_parameter('routing_budget_s').value)
        else:
            result = order_targets(home_on_grid, frame.on_grid(targets_px), frame.grid,
                                   closed=self._closed_objective(scene), time_budget_s=budget)
        route.warnings.extend(result.warnings)
        route.error = error(result.code, result.message)
        if result.code != ErrorCode.SUCCESS:
            return
        route.order = [int(i) for i in result.order]
        route.grid = frame_msg(self, frame)
        move_targets(route.targets, range(len(route.targets)), frame.on_tile(result.targets_px),
                     georef)
        legs = []
        for part in _parts(route.order, result.sortie_starts):
            stops = [home_px] + [(route.targets[i].x, route.targets[i].y) for i in part] + \
                [home_px] * route.closed
            legs.extend(zip(stops, stops[1:]))
        fill_route_geometry(route, legs, georef, result.sortie_starts)

    def _on_scene(self, scene: Scene) -> None:
        route = self.order(scene)
        if route.error.code == ErrorCode.SUCCESS:
            self.get_logger().info(
                f'mission {scene.mission_id}: ordered {len(route.order)} targets in '
                f'{len(route.sortie_starts)} flight(s), {route.length_m:.0f} m straight, '
                f'{route.planning_time_s * 1e3:.1f} ms')
        elif scene.error.code == ErrorCode.SUCCESS:
            self.get_logger().warning(f'mission {scene.mission_id}: {route.error.name}: '
                                      f'{route.error.message}')
        self._pub.publish(route)

    def _on_order(self, request, response):
        response.route = self.order(request.scene)
        return response


def _parts(order, starts):
    """`order` cut at `starts`."""
    ends = list(starts[1:]) + [len(order)]
    return [order[a:b] for a, b in zip(starts, ends)]


def main(args=None):
    spin(TspNode, args)


if __name__ == '__main__':
    main()
