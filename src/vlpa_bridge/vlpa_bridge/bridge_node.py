"""The MAVLink bridge node: refined route -> mission files, verified upload, vehicle progress.

Subscribes `route/refined`; for each mission writes `mission.plan` and `mission.waypoints` (a
route of several sorties: `mission_1.plan`, `mission_1.waypoints`, `mission_2.plan`, ..., each a
complete flight from take-off to RTL or landing at home) and publishes `mission/status`
(latched). Uploading, clearing and starting are explicit services (`mission/upload`, with the
sortie to upload, `mission/clear`, `mission/start`); only the `auto_upload` parameter makes a
refined route (its first sortie) go to the vehicle by itself, and nothing ever starts a mission
implicitly. A route re-planned in flight (`replanned_from`, from the mission node's
`mission/replan`) is written like any other but never auto-uploaded: its upload asks
`mission/upload` to make the row to continue from current once the mission is verified.

`mission/progress` and `mission/start` number items as the rows of `mission.waypoints` (home
row 0, the first flight item 1), whatever the firmware's own sequence numbers are. Progress also
tells which of the route's targets are done and the distance and time left (progress.py);
`vehicle/state` (latched) carries the vehicle's arming, mode and mission state.
"""
import time
import math
from dataclasses import replace
import os
import re
import traceback
import threading
from collections import OrderedDict

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.time import Time
from rclpy.qos import qos_profile_sensor_data
from rcl_interfaces.msg import ParameterDescriptor
from nav_msgs.msg import Path
from sensor_msgs.msg import NavSatFix, NavSatStatus
from vlpa_interfaces.msg import (ErrorCode, HomePosition, MissionOptions, MissionProgress,
                                 MissionStatus, Route, VehicleState)
from vlpa_interfaces.srv import ClearMission, StartMission, UploadMission
from vlpa_planning.conversions import (error, flight_limit, georef_from_msg, orbit_radii,
                                       path_to_latlon, region_of, returns_home, sortie_path,
                                       sortie_ranges)
from vlpa_planning.errors import PlanningError
from vlpa_planning.ros_common import LATCHED, PipelineSubscription, spin

from vlpa_bridge.builder import MissionOptions as BuildOptions
from vlpa_bridge.builder import (ALTITUDE_FRAMES, build_mission, check_inside_fence,
                                 geofence_from_bounds, height_above_home)
from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.fence import Obstacle, exclusion_zones, rally_at_home
from vlpa_bridge.link import CommandResult, LinkConfig, LinkState, MavlinkLink
from vlpa_bridge.output_roots import default_roots, resolve_output_dir
from vlpa_bridge.progress import mission_track, target_progress
from vlpa_bridge.wire import compare_wire, to_wire
from vlpa_bridge.qgc_files import read_mission_file, write_plan, write_waypoints

_KEEP_MISSIONS = 32
_SORTIE_FILE_RE = re.compile(r'mission(?:_\d+)?\.(?:plan|waypoints)')
# Upload failures that happen before any mission message goes out
_NOTHING_SENT = (BridgeCode.INVALID_MISSION, BridgeCode.LIMIT_VIOLATION, BridgeCode.NOT_READY)

_PARAMS = (
    ('connection_url', '', 'MAVLink URL of the vehicle (udpin:/udpout:/tcp:HOST:PORT, '
     'serial:DEVICE:BAUD); empty: files only, no vehicle'),
    ('output_roots', default_roots(), 'Folders mission files may be written under (real '
     'paths); a relative output_dir resolves under the first, a route without one gets '
     '<first root>/<mission_id>. Default: vlpa_out in the start directory, and the temp dir'),
    ('auto_upload', False, 'Upload every refined route to the vehicle as it arrives (of several '
     'sorties, the first)'),
    ('firmware', 'ardupilot', 'ardupilot (home is seq 0) or px4 (items from seq 0)'),
    ('home_alt_amsl_m', math.nan, 'Home altitude above mean sea level, m, used by AMSL '
     "missions whose route's home has no altitude; NaN (default): unknown, AMSL missions "
     'without a home altitude are refused'),
    ('min_altitude_m', 10.0, 'Lowest flight altitude allowed above home, m (landings excepted); '
     'lower is an error'),
    ('max_altitude_m', 120.0, 'Highest altitude allowed above home, m; higher is an error'),
    ('max_items', 700, 'Most mission items allowed; more is an error'),
    ('fence_margin_m', 30.0, 'The geofence is the tile bounds this far outside them, m; a '
     'mission item (an orbit: its circle) outside the fence is an error'),
    ('upload_fence', True, 'Upload the geofence (MAV_MISSION_TYPE_FENCE, read back) before the '
     'mission; a vehicle that answers UNSUPPORTED gets the mission alone, with a warning'),
    ('fence_max_vertices', 12, "Most vertices of an obstacle's exclusion polygon: a longer "
     'outline is simplified outward (the zone still covers the obstacle), never into the '
     'flight path (then it keeps more, with a warning)'),
    ('fence_max_items', 64, 'Most fence items the vehicle keeps (PX4: 64; ArduPilot: what its '
     'fence storage holds); with upload_fence, exclusion polygons are simplified further to '
     'fit, else the route is refused (LIMIT_VIOLATION)'),
    ('obstacle_radius_px', 28.0, 'Exclusion circle radius, px, of an obstacle known only as a '
     "point: the planners' obstacle_radius_px"),
    ('upload_rally', True, 'Upload the rally point (home, at the cruise altitude; '
     'MAV_MISSION_TYPE_RALLY, read back) before the mission; a vehicle that answers '
     'UNSUPPORTED gets the mission without it, and the answer says so'),
    ('link_timeout_s', 3.0, 'No heartbeat for this long means the link is lost, s'),
    ('item_timeout_s', 1.0, 'Wait this long for each mission protocol reply before a retry, s'),
    ('command_timeout_s', 1.5, 'Wait this long for each COMMAND_ACK before a retry, s'),
    ('retries', 5, 'Retries of a mission message or command before giving up'),
    ('mission_start_command', True, 'mission/start sends MAV_CMD_MISSION_START after arming '
     'and the mode switch (ArduPilot needs it to leave the ground); false: arm and mode only, '
     'which starts a PX4 mission'),
    ('signing_key_file', '', 'File with the MAVLink 2 signing key (32 bytes or 64 hex); empty: '
     'unsigned'),
    ('cruise_speed_m_s', 10.0, 'Ground speed that time_remaining_s on mission/progress assumes, '
     "m/s (10: ArduPilot Copter's WPNAV_SPEED default); 0: no time estimate"),
)
_POSITION_PROGRESS_S = 1.0  # progress republished this often while the vehicle moves


def same_mission(a, b) -> bool:
    """True when `a` and `b` have the same home and put the same items on the wire (NaN params
    and unknown home altitudes compare equal)."""
    same_alt = a.home_alt_amsl == b.home_alt_amsl or \
        (math.isnan(a.home_alt_amsl) and math.isnan(b.home_alt_amsl))
    return (a.home_lat, a.home_lon) == (b.home_lat, b.home_lon) and same_alt \
        and compare_wire(to_wire(a, 'px4'), to_wire(b, 'px4'), 'px4') is None


# Used once, to open the link: changing them later would not change it, so they are read-only;
# output_roots too, so that no DDS peer can widen where the bridge writes.
_READ_AT_START = {'connection_url', 'firmware', 'link_timeout_s', 'item_timeout_s',
                  'command_timeout_s', 'retries', 'signing_key_file', 'output_roots'}


_FIX_STATUS = {2: NavSatStatus.STATUS_FIX, 3: NavSatStatus.STATUS_FIX,
               4: NavSatStatus.STATUS_SBAS_FIX, 5: NavSatStatus.STATUS_GBAS_FIX,
               6: NavSatStatus.STATUS_GBAS_FIX, 7: NavSatStatus.STATUS_FIX,
               8: NavSatStatus.STATUS_FIX}


def navsat_fix(position) -> NavSatFix:
    """The vehicle's global position as NavSatFix. NavSatFix altitudes are above the WGS-84
    ellipsoid, which GPS_RAW_INT gives; GLOBAL_POSITION_INT's altitude is above mean sea level,
    so without it the altitude is NaN, as the message asks, not a height in another datum."""
    gps = position.gps
    fix = NavSatFix(latitude=position.lat, longitude=position.lon, altitude=math.nan)
    fix.status.service = NavSatStatus.SERVICE_GPS
    fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    if gps is None:
        fix.status.status = NavSatStatus.STATUS_FIX  # a fused global position, fix unknown
        return fix
    fix.status.status = _FIX_STATUS.get(gps.fix_type, NavSatStatus.STATUS_NO_FIX)
    if gps.alt_ellipsoid_m is not None:
        fix.altitude = gps.alt_ellipsoid_m
    if gps.horizontal_accuracy_m is not None and gps.vertical_accuracy_m is not None:
        h2, v2 = gps.horizontal_accuracy_m ** 2, gps.vertical_accuracy_m ** 2
        fix.position_covariance = [h2, 0.0, 0.0, 0.0, h2, 0.0, 0.0, 0.0, v2]
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return fix


def _sortie_status(status: MissionStatus, index: int) -> MissionStatus:
    """A copy of a written mission's status about its sortie `index` (0-based)."""
    return MissionStatus(mission_id=status.mission_id,
                         item_count=status.sortie_item_counts[index],
                         plan_file=status.sortie_plan_files[index],
                         waypoints_file=status.sortie_waypoints_files[index], sortie=index + 1,
                         sortie_plan_files=status.sortie_plan_files,
                         sortie_waypoints_files=status.sortie_waypoints_files,
                         sortie_item_counts=status.sortie_item_counts)


class BridgeNode(Node):

    def __init__(self):
        super().__init__('bridge')
        self._started = self.get_clock().now()
        for name, default, description in _PARAMS:
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=name in _READ_AT_START))
        self._missions: OrderedDict[str, tuple] = OrderedDict()
        self._lock = threading.RLock()  # status and progress: executor and link threads
        self._last_status = MissionStatus()
        self._hidden_error: ErrorCode | None = None  # what the LINK_LOST overlay replaced
        self._uploaded: tuple | None = None  # (mission, status) the vehicle holds, verified
        self._link_state = LinkState.WAITING  # set by the link's threads, maybe before _link
        self._progress = MissionProgress(last_reached_seq=-1, next_target=-1)
        self._track = None  # (mission, its progress.Track) of the verified upload
        self._flight = (None, None, None)  # current item, reached item, (lat, lon) position
        self._progress_sent = 0.0
        self._vehicle_state = VehicleState()
        self._status_pub = self.create_publisher(MissionStatus, 'mission/status', LATCHED)
        # latched: a node that joins mid-flight (the mission node's re-planning) gets the latest
        self._progress_pub = self.create_publisher(MissionProgress, 'mission/progress', LATCHED)
        self._fix_pub = self.create_publisher(NavSatFix, 'vehicle/fix', qos_profile_sensor_data)
        self._home_pub = self.create_publisher(HomePosition, 'vehicle/home', LATCHED)
        self._state_pub = self.create_publisher(VehicleState, 'vehicle/state', LATCHED)
        # The input first: the link's first status (link_up) may go out before this returns,
        # and a route published on seeing it must count as live, not as history.
        self._link = None
        vehicle = MutuallyExclusiveCallbackGroup()
        self._input = PipelineSubscription(self, Route, 'route/refined', self._on_route,
                                           callback_group=vehicle)
        self.create_service(UploadMission, 'mission/upload', self._on_upload,
                            callback_group=vehicle)
        self.create_service(ClearMission, 'mission/clear', self._on_clear, callback_group=vehicle)
        self.create_service(StartMission, 'mission/start', self._on_start, callback_group=vehicle)
        self._link = self._open_link()

    def _open_link(self):
        url = self.get_parameter('connection_url').value
        if not url:
            self.get_logger().info('no connection_url: writing mission files only')
            return None
        config = LinkConfig(
            url=url, convention=self.get_parameter('firmware').value,
            link_timeout_s=self.get_parameter('link_timeout_s').value,
            item_timeout_s=self.get_parameter('item_timeout_s').value,
            command_timeout_s=self.get_parameter('command_timeout_s').value,
            retries=self.get_parameter('retries').value,
            signing_key_file=self.get_parameter('signing_key_file').value or None)
        try:
            link = MavlinkLink(config, on_link_state=self._on_link_state,
                               on_progress=self._on_progress, on_position=self._on_position,
                               on_home=self._on_home,
                               on_vehicle_status=self._on_vehicle_status)
        except BridgeError as exc:
            self.get_logger().error(f'cannot open {url}: {exc.message}; files only')
            return None
        self.get_logger().info(f'MAVLink link on {url}')
        return link

    # ---- route -> mission -> files --------------------------------------------------------

    def _build(self, route: Route) -> list:
        """The missions of a route, one per sortie, its altitudes in the options' frame. The
        home altitude AMSL is the route home's when finite, else the `home_alt_amsl_m`
        parameter (NaN: unknown). With a flight limit every sortie returns home."""
        home = (route.home.latitude, route.home.longitude)
        options = route.options
        try:
            limited = flight_limit(options) > 0
        except PlanningError as exc:
            raise BridgeError(BridgeCode.INVALID_INPUT, f'bad route: {exc.message}') from exc
        home_alt = route.home.altitude if math.isfinite(route.home.altitude) else \
            self.get_parameter('home_alt_amsl_m').value
        build_options = BuildOptions(
            altitude_m=options.altitude_m,
            altitude_frame='amsl' if options.altitude_frame == MissionOptions.ALTITUDE_AMSL
            else 'relative',
            home_alt_amsl_m=home_alt,
            takeoff_altitude_m=options.takeoff_altitude_m or None,
            fly_around=options.fly_around, orbit_radius_m=options.orbit_radius_m,
            orbit_turns=options.orbit_turns or 1.0,
            return_home=limited or returns_home(options),
            land=options.land, land_at_last_target=options.land_at_last_target,
            firmware=self.get_parameter('firmware').value,
            min_altitude_m=self.get_parameter('min_altitude_m').value,
            max_altitude_m=self.get_parameter('max_altitude_m').value,
            max_items=self.get_parameter('max_items').value)
        g, lat, lon = route.georef, route.home.latitude, route.home.longitude
        # the tile's bounds, and home where it lies off the tile (the planner extends to it)
        fence = geofence_from_bounds(max(g.nw_lat, lat), min(g.nw_lon, lon), min(g.se_lat, lat),
                                     max(g.se_lon, lon),
                                     self.get_parameter('fence_margin_m').value)
        obstacles = self._obstacles(route)
        missions = []
        radii = orbit_radii(route)
        for k, (first, end) in enumerate(sortie_ranges(route)):
            poses, targets = sortie_path(route, k)
            try:
                route_latlon = path_to_latlon(Path(poses=poses), home)
            except PlanningError as exc:
                raise BridgeError(BridgeCode.INVALID_INPUT, f'bad route: {exc.message}') from exc
            try:
                mission = build_mission(home, route_latlon, targets, build_options,
                                        radii[first:end])
                check_inside_fence(mission, fence)
                rally_height = height_above_home(
                    build_options.altitude_m, ALTITUDE_FRAMES[build_options.altitude_frame],
                    home_alt, 'the rally point altitude')
                excluded = exclusion_zones(
                    obstacles, mission, self.get_parameter('fence_max_vertices').value,
                    max_items=self.get_parameter('fence_max_items').value
                    if self.get_parameter('upload_fence').value else None,
                    inclusion_items=len(fence.polygon), first_leg=not route.replanned_from)
            except BridgeError as exc:
                if len(sortie_ranges(route)) == 1:
                    raise
                raise BridgeError(exc.code, f'sortie {k + 1}: {exc.message}') from exc
            for warning in excluded.warnings:
                self.get_logger().warning(f'mission {route.mission_id}: {warning}')
            missions.append(replace(mission, fence=(fence, *excluded.zones),
                                    rally=(rally_at_home(mission, rally_height),),
                                    target_ids=tuple(route.order[first:end])))
        return missions

    def _obstacles(self, route: Route) -> list[Obstacle]:
        """The route's obstacles in WGS-84: outlines where they have one, else their point and
        the planners' obstacle radius (its larger extent where pixels are not square)."""
        if not route.obstacles:
            return []
        try:
            georef = georef_from_msg(route.georef)
        except PlanningError as exc:
            raise BridgeError(BridgeCode.INVALID_INPUT, f'bad route: {exc.message}') from exc
        radius_m = self.get_parameter('obstacle_radius_px').value * \
            max(georef.metres_per_pixel())
        obstacles = []
        for obstacle in route.obstacles:
            region = region_of(obstacle)
            if len(region) >= 3:
                outline = tuple(georef.pixel_to_latlon(x, y) for x, y in region)
                obstacles.append(Obstacle(obstacle.label, outline))
            else:
                obstacles.append(Obstacle(obstacle.label,
                                          centre=georef.pixel_to_latlon(obstacle.x, obstacle.y),
                                          radius_m=radius_m))
        return obstacles

    def _write_files(self, route: Route, missions) -> list[tuple[str, str]]:
        """(plan, waypoints) per sortie: mission.* for one flight, mission_K.* for several.
        Other mission files in the folder (an earlier plan's sorties) are removed."""
        folder = resolve_output_dir(route.output_dir, self.get_parameter('output_roots').value,
                                    route.mission_id)
        stems = ['mission'] if len(missions) == 1 else \
            [f'mission_{k}' for k in range(1, len(missions) + 1)]
        files = [(os.path.join(folder, f'{stem}.plan'), os.path.join(folder, f'{stem}.waypoints'))
                 for stem in stems]
        # All written aside first, then renamed: the folder holds the old files or the new ones,
        # never a new .plan beside an old .waypoints (a full disk fails a later write).
        staged = [os.path.join(folder, f'.{os.path.basename(p)}.new')
                  for pair in files for p in pair]
        try:
            os.makedirs(folder, exist_ok=True)
            for mission, (plan, waypoints) in zip(missions, zip(staged[::2], staged[1::2])):
                write_plan(plan, mission, firmware=self.get_parameter('firmware').value)
                write_waypoints(waypoints, mission)
            for path, final in zip(staged, [p for pair in files for p in pair]):
                os.replace(path, final)
            written = {os.path.basename(p) for pair in files for p in pair}
            for name in os.listdir(folder):
                if _SORTIE_FILE_RE.fullmatch(name) and name not in written:
                    os.unlink(os.path.join(folder, name))
        except OSError as exc:
            raise BridgeError(BridgeCode.FILE_ERROR, f'cannot write to {folder}: {exc}') from exc
        finally:
            for path in staged:
                if os.path.exists(path):
                    os.unlink(path)
        return files

    def _on_route(self, route: Route) -> None:
        status = MissionStatus(mission_id=route.mission_id)
        if route.error.code != ErrorCode.SUCCESS:
            self._publish(status, MissionStatus.STATE_FAILED, route.error)
            return
        try:
            missions = self._build(route)
            files = self._write_files(route, missions)
        except BridgeError as exc:
            self._publish(status, MissionStatus.STATE_FAILED, error(exc.code, exc.message))
            return
        except Exception as exc:  # a bad route must fail with a code, never kill the node
            self.get_logger().error(f'mission {route.mission_id}: {traceback.format_exc()}')
            self._publish(status, MissionStatus.STATE_FAILED,
                          error(ErrorCode.UNKNOWN, f'mission building failed: {exc!r}'))
            return
        status.sortie_plan_files = [plan for plan, _ in files]
        status.sortie_waypoints_files = [waypoints for _, waypoints in files]
        status.sortie_item_counts = [len(m.items) for m in missions]
        status = _sortie_status(status, 0)
        self._remember(route.mission_id, missions, status)
        self._publish(status, MissionStatus.STATE_FILES_WRITTEN, error())
        self.get_logger().info(f'mission {route.mission_id}: {len(missions)} sortie(s), '
                               f'{sum(status.sortie_item_counts)} items -> {status.plan_file}')
        if self.get_parameter('auto_upload').value:
            if route.replanned_from:
                self.get_logger().info(
                    f'mission {route.mission_id}: not auto-uploaded: it re-plans mission '
                    f'{route.replanned_from} in flight, and mission/replan uploads it (or the '
                    'operator, after replan_confirm) with the item to continue from')
                return
            if Time.from_msg(route.header.stamp) < self._started:
                self.get_logger().warning(
                    f'mission {route.mission_id}: not auto-uploaded: the route predates this '
                    'node (a latched or replayed one); use mission/upload to send it')
                return
            self._upload(route.mission_id, missions[0], status)

    def _remember(self, mission_id: str, missions, status: MissionStatus) -> None:
        """A route's missions, one per sortie, and the status of its written files."""
        self._missions[mission_id] = (missions, status)
        while len(self._missions) > _KEEP_MISSIONS:
            self._missions.popitem(last=False)

    # ---- vehicle ----------------------------------------------------------------------------

    def _upload(self, mission_id: str, mission, status: MissionStatus,
                timeout_s: float = 0.0) -> ErrorCode:
        if self._link is None:
            result = error(ErrorCode.NOT_READY, 'no vehicle: the bridge has no connection_url')
            self._publish(status, MissionStatus.STATE_FAILED, result)
            return result
        self._publish(status, MissionStatus.STATE_UPLOADING, error())
        if not self.get_parameter('upload_fence').value:
            mission = replace(mission, fence=())
        if not self.get_parameter('upload_rally').value:
            mission = replace(mission, rally=())
        outcome = self._link.upload(mission,
                                    min_altitude_m=self.get_parameter('min_altitude_m').value,
                                    max_altitude_m=self.get_parameter('max_altitude_m').value,
                                    max_items=self.get_parameter('max_items').value,
                                    timeout_s=timeout_s)
        result = error(outcome.code, outcome.message)
        state = MissionStatus.STATE_UPLOADED if outcome.ok else MissionStatus.STATE_FAILED
        with self._lock:
            if outcome.ok:
                self._uploaded = (mission, status)
            elif outcome.code not in _NOTHING_SENT:
                self._uploaded = None   # the vehicle may hold half of it: nothing we verified
            self._publish(status, state, result)
        if outcome.ok:
            self.get_logger().info(f'mission {mission_id}: uploaded and verified, '
                                   f'{len(mission.items)} items')
        else:
            self.get_logger().error(f'mission {mission_id}: upload {result.name}: '
                                    f'{outcome.message}')
        return result

    def _on_upload(self, request, response):
        try:
            if not (math.isfinite(request.timeout_s) and request.timeout_s >= 0):
                raise BridgeError(BridgeCode.INVALID_INPUT,
                                  f'timeout_s must be >= 0 (0: no limit), got {request.timeout_s}')
            if request.file:
                mission = read_mission_file(request.file)
                path = os.path.abspath(request.file)
                status = MissionStatus(mission_id=path, item_count=len(mission.items))
                if path.endswith('.plan'):
                    status.plan_file = path
                else:
                    status.waypoints_file = path
            else:
                mission, status = self._mission_of(request.route, request.sortie)
            response.item_count = len(mission.items)
            if request.current_item > len(mission.items):
                raise BridgeError(BridgeCode.INVALID_INPUT,
                                  f'current_item {request.current_item}: the mission has rows '
                                  f'1..{len(mission.items)}')
            response.error = self._upload(status.mission_id, mission, status,
                                          request.timeout_s)
            if response.error.code == ErrorCode.SUCCESS and request.current_item > 0:
                response.error = self._continue_at(request.current_item, response.error)
        except BridgeError as exc:
            response.error = error(exc.code, exc.message)
        except Exception as exc:  # a bad request must fail with a code, never kill the node
            self.get_logger().error(f'mission/upload: {traceback.format_exc()}')
            response.error = error(ErrorCode.UNKNOWN, f'upload failed: {exc!r}')
        return response

    def _continue_at(self, row: int, uploaded: ErrorCode) -> ErrorCode:
        """After a verified upload, make waypoints row `row` current (MISSION_SET_CURRENT)."""
        current = self._set_row(row)
        self.get_logger().info(f'current row {row}: {current.code.name}: {current.message}')
        if not current.ok:
            return error(current.code, f'{uploaded.message}; but making row {row} current '
                         f'failed: {current.message}')
        return error(ErrorCode.SUCCESS, f'{uploaded.message}; row {row} current')

    def _set_row(self, row: int) -> CommandResult:
        """MISSION_SET_CURRENT of a waypoints row: seq = row on ArduPilot, row - 1 on PX4."""
        offset = 0 if self._link.config.convention == 'ardupilot' else 1
        return self._link.set_current(row - offset)

    def _mission_of(self, route: Route, sortie: int = 0):
        """The mission of sortie `sortie` (1-based, 0: the first) a route asks to upload, with
        the status of its written files when they hold exactly this mission. A route without a
        path names one written before."""
        if route.error.code != ErrorCode.SUCCESS:
            raise BridgeError(BridgeCode.INVALID_MISSION, f'the route failed: {route.error.name}'
                              f' {route.error.message}')
        written = self._missions.get(route.mission_id)
        if not route.path.poses:
            if written is None:
                raise BridgeError(BridgeCode.INVALID_MISSION,
                                  f'route {route.mission_id!r} has no path and no mission was '
                                  'written for it')
            missions, status = written
        else:
            missions, status = self._build(route), None
        index = max(int(sortie), 1) - 1
        if index >= len(missions):
            raise BridgeError(BridgeCode.INVALID_INPUT, f'sortie {sortie}: route '
                              f'{route.mission_id!r} has sorties 1..{len(missions)}')
        mission = missions[index]
        if status is None and written is not None and len(written[0]) == len(missions) \
                and same_mission(written[0][index], mission):
            status = written[1]
        if status is None:
            return mission, MissionStatus(mission_id=route.mission_id,
                                          item_count=len(mission.items), sortie=index + 1)
        return mission, _sortie_status(status, index)

    def _command(self, name: str, run):
        if self._link is None:
            return error(ErrorCode.NOT_READY, 'no vehicle: the bridge has no connection_url')
        outcome = run()
        self.get_logger().info(f'{name}: {outcome.code.name}: {outcome.message}')
        return error(outcome.code, outcome.message)

    def _on_clear(self, _request, response):
        response.error = self._command('clear', lambda: self._link.clear())
        if response.error.code == ErrorCode.SUCCESS:
            with self._lock:
                uploaded, self._uploaded = self._uploaded, None
                if uploaded is not None:
                    status = uploaded[1]
                    has_files = status.plan_file or status.waypoints_file
                    self._publish(status, MissionStatus.STATE_FILES_WRITTEN if has_files
                                  else MissionStatus.STATE_IDLE, response.error)
        return response

    def _on_start(self, request, response):
        """Read the vehicle's mission back and compare it with the verified upload, then make
        waypoints row `first_item` (0 or 1: the first flight item) current, arm, switch to the
        mission mode and, with `mission_start_command`, send MAV_CMD_MISSION_START."""
        uploaded = self._uploaded
        if self._link is not None and uploaded is None:
            response.error = error(ErrorCode.NOT_READY, 'no verified mission on the vehicle: '
                                   'upload one through mission/upload first')
            return response
        first = max(int(request.first_item), 1)
        count = len(uploaded[0].items) if uploaded is not None else 0
        if self._link is not None and first > count:
            response.error = error(ErrorCode.INVALID_INPUT,
                                   f'first_item {request.first_item}: the mission has rows '
                                   f'1..{count}')
            return response

        def run():
            # Arm only what the vehicle holds now: another ground station or a reboot may have
            # changed it since our upload was verified.
            convention = self._link.config.convention
            held = self._link.download()
            if not held.ok:
                return CommandResult(held.code, f'not arming: reading the mission back failed: '
                                     f'{held.message}')
            difference = compare_wire(to_wire(uploaded[0], convention), list(held.items),
                                      convention)
            if difference is not None:
                return CommandResult(BridgeCode.READBACK_MISMATCH,
                                     f'not arming: the vehicle no longer holds the verified '
                                     f'mission ({difference}); upload it again')
            current = self._set_row(first)
            if not current.ok:
                return current
            return self._link.start(
                mission_start=self.get_parameter('mission_start_command').value)
        response.error = self._command('start', run)
        if response.error.code == ErrorCode.SUCCESS:
            with self._lock:
                if self._uploaded is uploaded:
                    self._publish(uploaded[1], MissionStatus.STATE_ACTIVE, response.error)
        return response

    # ---- link callbacks (reader thread) -------------------------------------------------

    def _publish(self, status: MissionStatus, state: int, err: ErrorCode, *,
                 hides: ErrorCode | None = None) -> None:
        with self._lock:
            self._hidden_error = hides
            status.header.stamp = self.get_clock().now().to_msg()
            status.state = state
            status.error = err
            status.link_up = self._link_state == LinkState.CONNECTED
            self._last_status = status
            self._status_pub.publish(status)

    def _on_link_state(self, state: LinkState) -> None:
        """Republish the latest status with link_up; LINK_LOST replaces its error while the
        link is down and the error it had comes back with the link."""
        self.get_logger().info(f'vehicle link: {state.value}')
        with self._lock:
            if state == LinkState.CONNECTED and self._link_state == LinkState.LOST \
                    and self._uploaded is not None:
                # not on this (the link's reader) thread: the readback needs it to read
                threading.Thread(target=self._check_after_link_loss, args=(self._uploaded,),
                                 name='vlpa-bridge-recheck', daemon=True).start()
            self._link_state = state
            last, hidden = self._last_status, self._hidden_error
            original = last.error if hidden is None else hidden
            if state == LinkState.LOST:
                timeout = self.get_parameter('link_timeout_s').value
                err = error(ErrorCode.LINK_LOST,
                            f'no heartbeat from the vehicle within {timeout} s')
            else:
                err, original = original, None
            self._publish(MissionStatus(mission_id=last.mission_id, item_count=last.item_count,
                                        plan_file=last.plan_file,
                                        waypoints_file=last.waypoints_file, sortie=last.sortie,
                                        sortie_plan_files=last.sortie_plan_files,
                                        sortie_waypoints_files=last.sortie_waypoints_files,
                                        sortie_item_counts=last.sortie_item_counts),
                          last.state, err, hides=original)
            self._publish_state()

    def _check_after_link_loss(self, uploaded) -> None:
        """The link is back: read the vehicle's mission and compare it with the verified upload.
        The same -> progress goes on as before. Another mission (a reboot, another ground
        station) -> the upload is no longer ours to follow or start; FAILED with
        READBACK_MISMATCH, and the vehicle's mission is left as it is until someone uploads."""
        mission, status = uploaded
        convention = self._link.config.convention
        held = self._link.download()
        with self._lock:
            if self._uploaded is not uploaded:
                return   # uploaded or cleared meanwhile: that result stands
            if not held.ok:
                self.get_logger().warning(
                    f'mission {status.mission_id}: link back, but reading the vehicle\'s '
                    f'mission failed ({held.code.name}: {held.message}); mission/start reads '
                    'it again before arming')
                return
            difference = compare_wire(to_wire(mission, convention), list(held.items),
                                      convention)
            if difference is None:
                self.get_logger().info(f'mission {status.mission_id}: link back, the vehicle '
                                       'still holds it (read back)')
                return
            self._uploaded = None
            message = (f'the link came back and the vehicle no longer holds this mission '
                       f'({difference}); its mission was left as it is: upload again to '
                       'replace it')
            self.get_logger().error(f'mission {status.mission_id}: {message}')
            self._publish(status, MissionStatus.STATE_FAILED,
                          error(BridgeCode.READBACK_MISMATCH, message))
            self._publish_progress()

    def _on_home(self, lat: float, lon: float, alt_amsl_m: float) -> None:
        msg = HomePosition(latitude=lat, longitude=lon, altitude_amsl_m=alt_amsl_m)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._home_pub.publish(msg)

    def _on_progress(self, progress) -> None:
        """Vehicle seq -> waypoints row: ArduPilot's seq is the row, PX4's seq 0 is row 1."""
        row = 0 if progress.item_index is None else progress.item_index + 1
        with self._lock:
            msg = self._progress_of_upload()
            current, reached, position = self._flight
            msg.item_count = progress.total
            if progress.kind == 'current':
                msg.current_seq = row
                current = progress.item_index
            else:
                msg.last_reached_seq = row
                reached = progress.item_index
            self._flight = (current, reached, position)
            self._publish_progress()
            if self._vehicle_state.current_seq != row and progress.kind == 'current':
                self._vehicle_state.current_seq = row
                self._publish_state()

    def _progress_of_upload(self) -> MissionProgress:
        """The progress message of the verified upload: a new upload starts a new one, and
        forgets where the vehicle was in the previous mission (lock held)."""
        uploaded = self._uploaded
        mission_id = uploaded[1].mission_id if uploaded is not None else ''
        if self._progress.mission_id != mission_id:
            self._progress = MissionProgress(mission_id=mission_id, last_reached_seq=-1,
                                             next_target=-1)
            self._flight = (None, None, self._flight[2])
        return self._progress

    def _publish_progress(self) -> None:
        """mission/progress: where the vehicle is in the verified upload (lock held)."""
        msg = self._progress_of_upload()
        uploaded = self._uploaded
        if uploaded is not None:
            mission = uploaded[0]
            if self._track is None or self._track[0] is not mission:
                self._track = (mission, mission_track(mission))
            current, reached, position = self._flight
            done = target_progress(mission, self._track[1], current, reached, position)
            ids = mission.target_ids or tuple(range(len(mission.target_items)))
            msg.target_count = len(mission.target_items)
            msg.targets_done = [ids[k] for k in done.done]
            msg.next_target = ids[done.next] if done.next is not None else -1
            msg.distance_flown_m = done.flown_m
            msg.distance_remaining_m = done.remaining_m
            speed = self.get_parameter('cruise_speed_m_s').value
            msg.time_remaining_s = done.remaining_m / speed if speed > 0 else math.nan
        msg.header.stamp = self.get_clock().now().to_msg()
        self._progress_sent = time.monotonic()
        self._progress_pub.publish(msg)

    def _on_vehicle_status(self, status) -> None:
        with self._lock:
            state = self._vehicle_state
            state.autopilot, state.vehicle_type = status.autopilot, status.vehicle_type
            state.armed, state.mode = status.armed, status.mode
            state.system_status, state.mission_state = status.system_status, status.mission_state
            self._publish_state()

    def _publish_state(self) -> None:
        with self._lock:
            self._vehicle_state.link_up = self._link_state == LinkState.CONNECTED
            self._vehicle_state.header.stamp = self.get_clock().now().to_msg()
            self._state_pub.publish(self._vehicle_state)

    def _on_position(self, position) -> None:
        fix = navsat_fix(position)
        fix.header.stamp = self.get_clock().now().to_msg()
        fix.header.frame_id = 'gps'
        self._fix_pub.publish(fix)
        with self._lock:
            current, reached, _ = self._flight
            self._flight = (current, reached, (position.lat, position.lon))
            if self._uploaded is not None and current is not None and \
                    time.monotonic() - self._progress_sent >= _POSITION_PROGRESS_S:
                self._publish_progress()

    def destroy_node(self) -> None:
        if self._link is not None:
            self._link.close()
        super().destroy_node()


def main(args=None):
    spin(BridgeNode, args, threads=2)


if __name__ == '__main__':
    main()
