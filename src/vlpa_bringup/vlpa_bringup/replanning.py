"""Re-planning a mission in flight, between messages and the planner (message classes, no
rclpy): a new Route over the targets not yet done, from the vehicle's position, around the
route's obstacles and new ones given in lat/lon, ending as the route ends
(vlpa_planning.planner.replan_route); and what a new Scene of a mission in flight changes in
the route flown (`scene_change`)."""
import copy
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.msg import ErrorCode, PointedObject, Route, Scene
from vlpa_planning.conversions import (MIN_ORBIT_RADIUS_M, error, fill_route_geometry,
                                       georef_from_msg, move_targets, obstacle_grid,
                                       planning_frame, pointed_object, region_of, route_from,
                                       sortie_ranges)
from vlpa_planning.errors import PlanningCode, PlanningError
from vlpa_planning.geo import LocalFrame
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
           flown_m: float = 0.0, change: 'SceneChange | None' = None) -> Route:
    """The re-planned Route (its error says whether it worked) of `route`, flown by the vehicle
    now at `position` (lat, lon) with the targets `done` (indices into route.targets) done,
    `drop` no longer wanted and `obstacles` (GeoObstacle messages) new; orbits crossing an
    obstacle are flown smaller, down to `min_orbit_radius_m`, or their targets flown over. Its
    targets keep their indices; `replanned_from` names `route`; its files go to a replan_<id>
    folder inside the route's. Of a mission of several sorties only the sortie flown is
    re-planned (the one holding `next_target`, the target flown to, else the last one done),
    into one flight; the others stay as planned, and a warning says when the flight, with the
    `flown_m` already behind it, goes past the flight limit. A scene's `change` adds its
    obstacles to the new ones and its targets to those left, as targets len(route.targets)
    on (its dropped targets are for `drop`)."""
    started = time.perf_counter()
    new = route_from(route, error(), stamp)
    new.mission_id, new.replanned_from, new.closed = new_id, route.mission_id, route.closed
    new.targets = copy.deepcopy(list(route.targets))  # moved targets must not move route's
    if change is not None:
        new.targets.extend(copy.deepcopy(change.added))
    if route.output_dir:
        new.output_dir = os.path.join(route.output_dir, f'replan_{new_id}')
    try:
        _replan(route, new, done, drop, obstacles, position, cell_px, margin_m,
                obstacle_radius_px, min_orbit_radius_m, next_target, flown_m,
                change.obstacles if change is not None else [])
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
            obstacle_radius_px, min_orbit_radius_m, next_target, flown_m,
            scene_obstacles) -> None:
    others = set()  # the targets of the sorties not flown now
    if len(route.sortie_starts) > 1:
        flying = flying_sortie(route, done, next_target)
        first, end = sortie_ranges(route)[flying]
        others = set(route.order[:first]) | set(route.order[end:])
    georef = georef_from_msg(route.georef)
    vehicle_px = georef.latlon_to_pixel(*position)
    fresh = []
    for k, obstacle in enumerate(obstacles):
        name = f'new obstacle {k} ({obstacle.label or "obstacle"})'
        outline = outline_latlon(obstacle.latitudes, obstacle.longitudes, obstacle.radius_m,
                                 name)
        region = [georef.latlon_to_pixel(lat, lon) for lat, lon in outline]
        x = sum(p[0] for p in region) / len(region)
        y = sum(p[1] for p in region) / len(region)
        fresh.append((name, pointed_object(obstacle.label or 'obstacle', x, y, georef,
                                           region=region)))
    fresh.extend((f'new obstacle {k} ({obstacle.label})', obstacle)
                 for k, obstacle in enumerate(scene_obstacles, start=len(obstacles)))
    for name, obstacle in fresh:
        region = region_of(obstacle)
        if contains(region, vehicle_px) if len(region) >= 3 else \
                math.dist((obstacle.x, obstacle.y), vehicle_px) <= obstacle_radius_px:
            raise PlanningError(PlanningCode.START_OCCUPIED,
                                f'the vehicle at ({position[0]:.6f}, {position[1]:.6f}) is '
                                f'inside {name}: no route leads out of it')
        new.obstacles.append(obstacle)
    home_px = georef.latlon_to_pixel(route.home.latitude, route.home.longitude)
    frame = planning_frame(obstacle_grid(new, cell_px, margin_m, obstacle_radius_px),
                           {'home': home_px, 'the vehicle': vehicle_px})
    if frame.note:
        new.warnings.append(frame.note)
    # targets an earlier re-plan left out (done, dropped) stay out
    skip = set(range(len(route.targets))) - set(route.order) | set(done) | set(drop) | others
    vehicle_on_grid, home_on_grid = frame.on_grid([vehicle_px, home_px])
    result = replan_route(vehicle_on_grid, home_on_grid,
                          frame.on_grid([(t.x, t.y) for t in new.targets]), frame.grid,
                          route.closed, sorted(skip))
    new.warnings.extend(result.warnings)
    new.error = error(result.code, result.message)
    if result.code != ErrorCode.SUCCESS:
        return
    new.order = [int(i) for i in result.order]
    move_targets(new.targets, new.order, frame.on_tile(result.targets_px), georef)
    fit_route_orbits(new, frame.grid, result.targets_px, min_orbit_radius_m)
    fill_route_geometry(new, [frame.on_tile(leg) for leg in result.legs], georef)
    dropped = sorted(set(drop) - set(done))
    added = list(range(len(route.targets), len(new.targets)))
    new.warnings.append(f're-planned from mission {route.mission_id} at the vehicle '
                        f'({position[0]:.6f}, {position[1]:.6f}): targets {sorted(done)} done'
                        + (f', {dropped} dropped' if dropped else '')
                        + (f', {added} new' if added else '')
                        + f', {len(fresh)} new obstacle(s)'
                        + (f'; sortie {flying + 1} of {len(route.sortie_starts)} re-planned, '
                           'the others unchanged' if others else ''))
    limit = route.options.max_flight_m
    if limit > 0 and flown_m + new.sortie_lengths_m[0] > limit:
        new.warnings.append(f'this flight, {flown_m:.0f} m flown and {new.sortie_lengths_m[0]:.0f}'
                            f' m to go, is past the flight limit of {limit:.0f} m: check the '
                            'battery before going on')


# A scene's obstacle is one the route has when its label is the same and its point and every
# vertex of its outline lie this close to that one's: a moved or grown outline is new.
SAME_OBSTACLE_M = 1.0


@dataclass
class SceneChange:
    """What a Scene says that the Route flown does not: `obstacles` it lacks (PointedObject,
    in the route's pixels), `dropped` targets still to visit that it no longer has (indices
    into route.targets), `added` targets the route lacks, on its tile (PointedObject, its
    pixels) and `outside` those off the tile, which no re-plan can visit ('label at (lat,
    lon)')."""
    obstacles: list[PointedObject] = field(default_factory=list)
    dropped: list[int] = field(default_factory=list)
    added: list[PointedObject] = field(default_factory=list)
    outside: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        """Whether a re-plan would change the route."""
        return bool(self.obstacles or self.dropped or self.added)

    def describe(self, first_new: int) -> str:
        """In words; `first_new`: the index the first added target takes (len(route.targets))."""
        parts = []
        if self.obstacles:
            labels = ', '.join(sorted({o.label for o in self.obstacles}))
            parts.append(f'{len(self.obstacles)} new obstacle(s) ({labels})')
        if self.dropped:
            parts.append(f'targets {self.dropped} gone (dropped)')
        if self.added:
            parts.append(f'new targets {list(range(first_new, first_new + len(self.added)))} ('
                         + ', '.join(_where(t) for t in self.added) + ')')
        if self.outside:
            parts.append(f'new target(s) off the mission\'s tile, not visited: '
                         f'{", ".join(self.outside)}')
        return '; '.join(parts) or 'nothing new'


def scene_change(scene: Scene, route: Route, done, match_m: float) -> SceneChange:
    """What `scene` changes in `route` (flown, the targets `done` done). Targets are the same
    when their labels are and they lie within `match_m` of each other, nearest pairs first, one
    to one (the planner moves a target out of an obstacle: the route's may lie off the
    scene's); obstacles when SAME_OBSTACLE_M says so. Only targets and obstacles are read: the
    route keeps its home, tile and options."""
    frame = LocalFrame(route.home.latitude, route.home.longitude)
    georef, scene_georef = georef_from_msg(route.georef), georef_from_msg(scene.georef)
    matched = _match_targets(scene.targets, route.targets, frame, match_m)
    left = set(route.order) - set(int(t) for t in done)
    change = SceneChange(dropped=sorted(left - set(matched.values())))
    for k, target in enumerate(scene.targets):
        if k in matched:
            continue
        x, y = georef.latlon_to_pixel(target.latitude, target.longitude)
        if georef.contains_pixel(x, y):
            change.added.append(pointed_object(target.label, x, y, georef, target.score))
        else:
            change.outside.append(_where(target))
    tree = cKDTree(_points_m(route.obstacles, frame)) if route.obstacles else None
    for obstacle in scene.obstacles:
        outline = _outline_m(obstacle, scene_georef, frame)
        near = tree.query_ball_point(outline[0], SAME_OBSTACLE_M) if tree is not None else []
        if not any(route.obstacles[j].label == obstacle.label and _same_outline(
                _outline_m(route.obstacles[j], georef, frame), outline) for j in near):
            x, y = georef.latlon_to_pixel(obstacle.latitude, obstacle.longitude)
            region = [georef.latlon_to_pixel(*scene_georef.pixel_to_latlon(p.x, p.y))
                      for p in obstacle.region.points]
            change.obstacles.append(pointed_object(obstacle.label, x, y, georef,
                                                   obstacle.score, region))
    return change


def _match_targets(scene_targets, route_targets, frame, match_m) -> dict[int, int]:
    """Scene target -> route target (indices) of the pairs that are one target."""
    pairs = []
    for label in {t.label for t in scene_targets}:
        ours = [k for k, t in enumerate(scene_targets) if t.label == label]
        theirs = [k for k, t in enumerate(route_targets) if t.label == label]
        if not theirs:
            continue
        near = cKDTree(_points_m([scene_targets[k] for k in ours], frame)).sparse_distance_matrix(
            cKDTree(_points_m([route_targets[k] for k in theirs], frame)), match_m,
            output_type='ndarray')
        pairs.extend((d, ours[i], theirs[j]) for i, j, d in near)
    matched, taken = {}, set()
    for _, k, j in sorted(pairs):
        if k not in matched and j not in taken:
            matched[k] = j
            taken.add(j)
    return matched


def _points_m(objects, frame) -> np.ndarray:
    return np.array([frame.to_enu(o.latitude, o.longitude) for o in objects]).reshape(-1, 2)


def _outline_m(obstacle: PointedObject, georef, frame) -> list[tuple[float, float]]:
    """Its point, then its outline's vertices (when it has one), east-north metres."""
    return [frame.to_enu(obstacle.latitude, obstacle.longitude)] + [
        frame.to_enu(*georef.pixel_to_latlon(p.x, p.y)) for p in obstacle.region.points]


def _same_outline(a, b) -> bool:
    return len(a) == len(b) and all(math.dist(p, q) <= SAME_OBSTACLE_M for p, q in zip(a, b))


def _where(target: PointedObject) -> str:
    return f'{target.label} at ({target.latitude:.6f}, {target.longitude:.6f})'
