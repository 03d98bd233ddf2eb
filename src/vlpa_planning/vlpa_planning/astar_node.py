"""The A* node: `route/ordered` -> `route/refined`, `path` (the first sortie's: the whole route
for one flight), `grid` and `markers` (RViz; all latched), and `plan_path`
(nav_msgs/srv/GetPlan) for one leg on the latest mission's grid.

Every leg of the ordered route is replaced by an 8-connected A* path, shortened by line of sight,
on the obstacle grid (vlpa_planning.planner): the one the ordered route carries, when its
parameters are this node's, else one built here. A leg that cannot be planned fails the route with
NO_VALID_PATH naming the target: no leg is ever dropped. When the mission orbits its targets
(options.fly_around), an orbit whose circle would cross an obstacle is flown smaller, or the
target is flown over (route.orbit_radii_m), and a warning names it. With a flight limit
(options.max_flight_m) each sortie is refined and measured as flown (true WGS-84 legs plus its
orbits); one over the limit is cut into more sorties in its order, so none flies over it.
"""
import time

from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from nav_msgs.msg import OccupancyGrid, Path
from nav_msgs.srv import GetPlan
from visualization_msgs.msg import MarkerArray
from vlpa_interfaces.msg import ErrorCode, Route

from vlpa_planning.conversions import (MAP_FRAME, error, fill_route_geometry, flight_limit,
                                       georef_from_msg, path_from_pixels, path_to_pixels,
                                       pixel_path_length_m, route_from, sortie_path,
                                       visit_length)
from vlpa_planning.errors import PlanningError
from vlpa_planning.markers import route_markers
from vlpa_planning.orbits import fit_route_orbits
from vlpa_planning.planner import plan_leg, refine_route, refine_sorties, warm_up
from vlpa_planning.ros_common import (LATCHED, PipelineSubscription, declare_grid_parameters,
                                      declare_orbit_parameter, frame_of, spin, stage_error)


def occupancy_msg(grid, home_px, stamp) -> OccupancyGrid:
    data = grid.to_occupancy_grid(home_px)
    msg = OccupancyGrid()
    msg.header.frame_id = MAP_FRAME
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(data.resolution_m)
    msg.info.width, msg.info.height = data.width, data.height
    msg.info.origin.position.x = float(data.origin_x_m)
    msg.info.origin.position.y = float(data.origin_y_m)
    msg.info.origin.orientation.w = 1.0
    msg.data = data.data.tolist()
    return msg


class AstarNode(Node):

    def __init__(self):
        super().__init__('astar')
        declare_grid_parameters(self)
        warm_up()
        self.declare_parameter('smooth', True, ParameterDescriptor(
            description='Shorten A* paths by line of sight (any-angle), collision-free'))
        declare_orbit_parameter(self)
        self._latest = None  # (route, planning frame, georef) of the last mission, for plan_path
        # the input before the outputs: a client that sees them and publishes is live input
        self._input = PipelineSubscription(self, Route, 'route/ordered', self._on_ordered)
        self._route_pub = self.create_publisher(Route, 'route/refined', LATCHED)
        self._path_pub = self.create_publisher(Path, 'path', LATCHED)
        self._grid_pub = self.create_publisher(OccupancyGrid, 'grid', LATCHED)
        self._markers_pub = self.create_publisher(MarkerArray, 'markers', LATCHED)
        self.create_service(GetPlan, 'plan_path', self._on_plan_path)

    def refine(self, ordered: Route):
        started = time.perf_counter()
        stamp = self.get_clock().now().to_msg()
        route = route_from(ordered, ordered.error, stamp)
        route.order, route.closed = ordered.order, ordered.closed
        route.path = ordered.path
        if ordered.error.code != ErrorCode.SUCCESS:
            return route, None
        planned = None
        try:
            georef = georef_from_msg(ordered.georef)
            home_px = georef.latlon_to_pixel(ordered.home.latitude, ordered.home.longitude)
            frame = frame_of(self, ordered, {'home': home_px})
            grid, (home_on_grid,) = frame.grid, frame.on_grid([home_px])
            stops = frame.on_grid([(ordered.targets[i].x, ordered.targets[i].y)
                                   for i in ordered.order])
            smooth = self.get_parameter('smooth').value
            limit = flight_limit(ordered.options)
            if limit > 0:
                result = refine_sorties(
                    home_on_grid, stops, list(ordered.sortie_starts) or [0], grid, limit,
                    [visit_length(ordered.options)] * len(stops),
                    lambda points: pixel_path_length_m(frame.on_tile(points), georef), smooth,
                    target_ids=ordered.order)
            else:
                result = refine_route(home_on_grid, stops, grid, closed=ordered.closed,
                                      smooth=smooth, target_ids=ordered.order)
            route.warnings.extend(result.warnings)
            route.error = error(result.code, result.message)
            if result.code == ErrorCode.SUCCESS:
                fit_route_orbits(route, grid, result.targets_px,
                                 self.get_parameter('min_orbit_radius_m').value)
                fill_route_geometry(route, [frame.on_tile(leg) for leg in result.legs], georef,
                                    result.sortie_starts)
                planned = (frame, georef, home_on_grid)
        except Exception as exc:  # every failure becomes the route's code, none kills the node
            route.error = stage_error(self, ordered.mission_id, 'refinement', exc)
        route.planning_time_s = time.perf_counter() - started
        return route, planned

    def _on_ordered(self, ordered: Route) -> None:
        route, planned = self.refine(ordered)
        self._route_pub.publish(route)
        if route.error.code != ErrorCode.SUCCESS:
            if ordered.error.code == ErrorCode.SUCCESS:
                self.get_logger().warning(f'mission {route.mission_id}: {route.error.name}: '
                                          f'{route.error.message}')
            return
        frame, georef, home_on_grid = planned
        self._latest = (route, frame, georef)
        first = Path(header=route.path.header, poses=sortie_path(route, 0)[0])
        self._path_pub.publish(first)
        self._grid_pub.publish(occupancy_msg(frame.grid, home_on_grid, route.header.stamp))
        self._markers_pub.publish(route_markers(route, georef,
                                                self.get_parameter('obstacle_radius_px').value,
                                                route.header.stamp))
        self.get_logger().info(
            f'mission {route.mission_id}: refined {len(route.leg_lengths_m)} legs in '
            f'{len(route.sortie_starts)} flight(s), {route.length_m:.0f} m, '
            f'{route.planning_time_s * 1e3:.1f} ms')

    def _on_plan_path(self, request, response):
        """start/goal in `map` of the latest mission; `tolerance` (m) lets the goal move to the
        nearest free cell. An empty plan means no path; the reason is logged."""
        response.plan.header.frame_id = MAP_FRAME
        if self._latest is None:
            self.get_logger().warning('plan_path: no mission grid yet (publish a route first)')
            return response
        frames = {request.start.header.frame_id, request.goal.header.frame_id} - {'', MAP_FRAME}
        if frames:
            self.get_logger().warning(f'plan_path: start and goal must be in "{MAP_FRAME}", '
                                      f'got {sorted(frames)} (no tf here to transform them)')
            return response
        route, frame, georef = self._latest
        home = (route.home.latitude, route.home.longitude)
        try:
            ends = Path(poses=[request.start, request.goal])
            start, goal = frame.on_grid(path_to_pixels(ends, georef, home))
            leg = plan_leg(frame.grid, start, goal, smooth=self.get_parameter('smooth').value,
                           goal_tolerance=request.tolerance if request.tolerance > 0 else None)
            if leg.code != ErrorCode.SUCCESS:
                self.get_logger().warning(f'plan_path: {leg.code.name}: {leg.message}')
                return response
            response.plan = path_from_pixels(frame.on_tile(leg.points), georef, home,
                                             request.start.pose.position.z,
                                             self.get_clock().now().to_msg())
        except (PlanningError, ValueError, OverflowError) as exc:
            self.get_logger().warning(f'plan_path: bad request: {exc}')
        return response


def main(args=None):
    spin(AstarNode, args)


if __name__ == '__main__':
    main()
