"""Re-planning a mission in flight, between messages and the planner (message classes, no
rclpy): a new Route over the targets not yet done, from the vehicle's position, around the
route's obstacles and new ones given in lat/lon, ending as the route ends
(vlpa_planning.planner.replan_route)."""
import copy
import math
import os
import time

from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.msg import ErrorCode, Route
from vlpa_planning.conversions import (MIN_ORBIT_RADIUS_M, error, fill_route_geometry,
                                       georef_from_msg, obstacle_grid, pointed_object,
                                       route_from, sortie_ranges)
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo_obstacles import contains, outline_latlon
from vlpa_planning.orbits import fit_route_orbits
from vlpa_planning.planner import replan_route

# The waypoints row a re-planned mission continues from: row 1 is its take-off at home (kept,
# so the mission is whole on its own), row 2 the waypoint where the vehicle was.
CONTINUE_ROW = 2


def vehicle_position(fix: NavSatFix | None) -> tuple[float, float]:
    """(lat, lon) of a usable fix; PlanningError(NOT_READY) without one."""
    if fix is None:
        raise PlanningError(PlanningCode.NOT_READY,
                            'no vehicle position yet (vehicle/fix from the bridge)')
    if fix.status.status < NavSatStatus.STATUS_FIX or not (
            math.isfinite(fix.latitude) and math.isfinite(fix.longitude)):
        raise PlanningError(PlanningCode.NOT_READY, f'the vehicle has no position fix (status '
                            f'{fix.status.status}, {fix.latitude}, {fix.longitude})')
    return fix.latitude, fix.longitude


def replan(route: Route, done, drop, obstacles, position: tuple[float, float], new_id: str,
           stamp, cell_px: float, margin_m: float, obstacle_radius_px: float,
           min_orbit_radius_m: float = MIN_ORBIT_RADIUS_M, next_target: int = -1,
           flown_m: float = 0.0) -> Route:
    """The re-planned Route (its error says whether it worked) of `route`, flown by the vehicle
    now at `position` (lat, lon) with the targets `done` (indices into route.targets) done,
    `drop` no longer wanted and `obstacles` (GeoObstacle messages) new; orbits crossing an
    obstacle are flown smaller, down to `min_orbit_radius_m`, or their targets flown over. Its
    targets keep their indices; `replanned_from` names `route`; its files go to a replan_<id>
    folder inside the route's. Of a mission of several sorties only the sortie flown is
    re-planned (the one holding `next_target`, the target flown to, else the last one done),
    into one flight; the others stay as planned, and a warning says when the flight, with the
    `flown_m` already behind it, goes past the flight limit."""
    started = time.perf_counter()
    new = route_from(route, error(), stamp)
    new.mission_id, new.replanned_from, new.closed = new_id, route.mission_id, route.closed
    new.targets = copy.deepcopy(list(route.targets))  # moved targets must not move route's
    if route.output_dir:
        new.output_dir = os.path.join(route.output_dir, f'replan_{new_id}')
    try:
        _replan(route, new, done, drop, obstacles, position, cell_px, margin_m,
                obstacle_radius_px, min_orbit_radius_m, next_target, flown_m)
    except PlanningError as exc:
        new.error = error(exc.code, exc.message)
    new.planning_time_s = time.perf_counter() - started
    return new


def flying_sortie(route: Route, done, next_target: int) -> int:
    """The sortie (index into sortie_ranges) holding `next_target`, else the last target of
    `done`; NOT_READY when neither is one of the route's."""
    order = [int(t) for t in route.order]
    for target in ([next_target] if next_target >= 0 else []) + list(done)[::-1]:
        if target in order:
            at = order.index(target)
            return next(k for k, (first, end) in enumerate(sortie_ranges(route))
                        if first <= at < end)
    raise PlanningError(PlanningCode.NOT_READY, f'mission {route.mission_id} flies '
                        f'{len(route.sortie_starts)} sorties and its progress names none of its '
                        'targets yet: which one the vehicle flies is not known')


def _replan(route, new, done, drop, obstacles, position, cell_px, margin_m,
            obstacle_radius_px, min_orbit_radius_m, next_target, flown_m) -> None:
    others = set()  # the targets of the sorties not flown now
    if len(route.sortie_starts) > 1:
        flying = flying_sortie(route, done, next_target)
        first, end = sortie_ranges(route)[flying]
        others = set(route.order[:first]) | set(route.order[end:])
    georef = georef_from_msg(route.georef)
    vehicle_px = georef.latlon_to_pixel(*position)
    for k, obstacle in enumerate(obstacles):
        name = f'new obstacle {k} ({obstacle.label or "obstacle"})'
        outline = outline_latlon(obstacle.latitudes, obstacle.longitudes, obstacle.radius_m,
                                 name)
        region = [georef.latlon_to_pixel(lat, lon) for lat, lon in outline]
        if contains(region, vehicle_px):
            raise PlanningError(PlanningCode.START_OCCUPIED,
                                f'the vehicle at ({position[0]:.6f}, {position[1]:.6f}) is '
                                f'inside {name}: no route leads out of it')
        x = sum(p[0] for p in region) / len(region)
        y = sum(p[1] for p in region) / len(region)
        new.obstacles.append(pointed_object(obstacle.label or 'obstacle', x, y, georef,
                                            region=region))
    grid = obstacle_grid(new, cell_px, margin_m, obstacle_radius_px)
    home_px = georef.latlon_to_pixel(route.home.latitude, route.home.longitude)
    # targets an earlier re-plan left out (done, dropped) stay out
    skip = set(range(len(route.targets))) - set(route.order) | set(done) | set(drop) | others
    result = replan_route(vehicle_px, home_px, [(t.x, t.y) for t in route.targets], grid,
                          route.closed, sorted(skip))
    new.warnings.extend(result.warnings)
    new.error = error(result.code, result.message)
    if result.code != ErrorCode.SUCCESS:
        return
    new.order = [int(i) for i in result.order]
    for i, planned in zip(new.order, result.targets_px):
        target = new.targets[i]
        if (target.x, target.y) != tuple(planned):
            target.x, target.y = (float(v) for v in planned)
            target.latitude, target.longitude = georef.pixel_to_latlon(*planned)
    fit_route_orbits(new, grid, result.targets_px, min_orbit_radius_m)
    fill_route_geometry(new, result.legs, georef)
    dropped = sorted(set(drop) - set(done))
    new.warnings.append(f're-planned from mission {route.mission_id} at the vehicle '
                        f'({position[0]:.6f}, {position[1]:.6f}): targets {sorted(done)} done'
                        + (f', {dropped} dropped' if dropped else '')
                        + f', {len(obstacles)} new obstacle(s)'
                        + (f'; sortie {flying + 1} of {len(route.sortie_starts)} re-planned, '
                           'the others unchanged' if others else ''))
    limit = route.options.max_flight_m
    if limit > 0 and flown_m + new.sortie_lengths_m[0] > limit:
        new.warnings.append(f'this flight, {flown_m:.0f} m flown and {new.sortie_lengths_m[0]:.0f}'
                            f' m to go, is past the flight limit of {limit:.0f} m: check the '
                            'battery before going on')
