"""Serves `plan_mission`: runs one mission through the topic pipeline and reports each stage.

mission_request -> (pointing) scene -> (tsp) route/ordered -> (astar) route/refined
-> (bridge) mission/status [-> mission/upload]. Every message carries the mission id, so missions
running at once do not mix; the first stage that reports an error ends the mission with its code.

Also serves `mission/replan` (ReplanMission.srv) for a mission in flight: it keeps the latest
refined routes, the bridge's `mission/progress` and `vehicle/fix`, plans the targets left from
the vehicle (vlpa_bringup.replanning), publishes the new route on `route/refined` for the bridge
to write, and uploads it through `mission/upload` with the row to continue from, unless
`replan_confirm` leaves that to the operator. With `replan_on_scene`, a new Scene of the mission
flown re-plans it the same way, with what the scene changes (vlpa_bringup.replanning).
"""
import math
import os
import threading
import time
import traceback
import uuid
from collections import OrderedDict, deque
from dataclasses import dataclass, replace

import rclpy
from rclpy.action import ActionServer, CancelResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from vlpa_bridge.errors import BridgeError
from vlpa_bridge.output_roots import default_roots, resolve_output_dir
from sensor_msgs.msg import NavSatFix
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import (ActiveMissions, ErrorCode, HomePosition, MissionProgress,
                                 MissionRequest, MissionStatus, Route, Scene, StageProgress)
from vlpa_interfaces.srv import ReplanMission, UploadMission
from vlpa_planning.conversions import error
from vlpa_planning.errors import PlanningError
from vlpa_planning.planner import warm_up
from vlpa_planning.ros_common import (LATCHED, PROGRESS, declare_grid_parameters,
                                      declare_orbit_parameter, spin)

from vlpa_bringup.home_source import Home, HomeError, resolve_home
from vlpa_bringup.replanning import CONTINUE_ROW, replan, scene_change, vehicle_position
from vlpa_bringup.report import write_route_picture, write_summary


# Each running goal holds one executor thread while it waits, and so do a mission/replan and a
# re-plan on a scene; the rest serve the subscriptions.
MAX_MISSIONS = 6
_KEEP_ROUTES = 32  # refined routes kept for mission/replan
_KEEP_ABANDONED = 64  # missions ended unfinished, named on mission/active
_CANCELED_IN_QUEUE = 'canceled while queued'
# (topic key, stage name, progress once that stage has answered)
STAGES = (('scene', 'perception', 0.3), ('ordered', 'ordering', 0.5),
          ('refined', 'refinement', 0.7), ('status', 'mission', 0.85))
# The progress a stage's own reports (scene/progress) move through.
_STAGE_SPAN = {'perception': (0.0, 0.3)}


@dataclass
class _Run:
    """One goal in flight: its stage is named in its errors and heartbeats."""
    handle: ServerGoalHandle
    mission_id: str
    started: float
    stage: str = 'perception'
    progress: float = 0.0
    heard: float = 0.0  # when the running stage last told its progress (monotonic)


class MissionNode(Node):

    def __init__(self):
        super().__init__('mission')
        self.declare_parameter('stage_timeout_s', 180.0, ParameterDescriptor(
            description='Longest wait for one stage of the pipeline before TIMEOUT, seconds, '
                        'counted again from each progress the stage tells (a large area\'s '
                        'windows): a stage stalls when it is silent this long'))
        self.declare_parameter('mission_timeout_s', 900.0, ParameterDescriptor(
            description='Longest a whole goal may take from its start (queueing excluded), '
                        'seconds: the stage running then answers TIMEOUT'))
        self.declare_parameter('upload_timeout_s', 60.0, ParameterDescriptor(
            description='Time limit of the transfer to the vehicle, seconds: the bridge cancels '
                        'it then and the goal fails with TIMEOUT'))
        self.declare_parameter('output_roots', default_roots(), ParameterDescriptor(
            description='Folders a goal\'s output_dir may lie under (real paths); a relative '
                        'one resolves under the first, an empty one is <first root>/<mission '
                        'id>. Default: vlpa_out in the start directory, and the temp dir',
            read_only=True))
        self.declare_parameter('max_missions', 4, ParameterDescriptor(
            description='Missions planned at once; more goals wait in a queue', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=MAX_MISSIONS)]))
        self.declare_parameter('queue_limit', 16, ParameterDescriptor(
            description='Goals that may wait for a free slot; a goal past it ends at once with '
                        'NOT_READY saying the queue is full', read_only=True,
            integer_range=[IntegerRange(from_value=0, to_value=1000)]))
        self.declare_parameter('replan_confirm', False, ParameterDescriptor(
            description='true: mission/replan only writes the re-planned mission (its files '
                        'and mission/status) and the operator uploads it (mission/upload with '
                        'current_item); false: it is uploaded, verified and continued at once'))
        self.declare_parameter('replan_fix_max_age_s', 3.0, ParameterDescriptor(
            description='mission/replan refuses a vehicle/fix older than this (NOT_READY), '
                        'seconds'))
        self.declare_parameter('replan_wait_s', 5.0, ParameterDescriptor(
            description='mission/replan waits this long at most to hear the mission/progress '
                        'and vehicle/fix its caller saw (the request\'s stamps), seconds'))
        self.declare_parameter('replan_on_scene', False, ParameterDescriptor(
            description='true: a Scene of the mission flown (or one it was re-planned from), '
                        'stamped after its route, re-plans it as mission/replan does with its '
                        'new obstacles, gone targets dropped and new targets added (uploaded, '
                        'or only written with replan_confirm); false: such a scene is only '
                        'logged with what it changes'))
        self.declare_parameter('replan_scene_match_m', 25.0, ParameterDescriptor(
            description='A scene\'s target within this of a route target of its label is that '
                        'target, metres: more than perception\'s scatter and the planner\'s '
                        'moves of targets out of obstacles (two grid cell diagonals)',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1000.0)]))
        declare_grid_parameters(self)  # mission/replan plans on the planners' grid
        declare_orbit_parameter(self)
        warm_up()
        self._group = ReentrantCallbackGroup()
        self._answers: dict[str, dict] = {}
        self._abandoned: deque[str] = deque(maxlen=_KEEP_ABANDONED)
        self._cond = threading.Condition()
        self._request_pub = self.create_publisher(MissionRequest, 'mission_request', LATCHED)
        # Only the latest list matters: a restarted node must not see an old one.
        self._active_pub = self.create_publisher(ActiveMissions, 'mission/active', QoSProfile(
            depth=1, reliability=LATCHED.reliability, durability=LATCHED.durability))
        self._publish_active()
        for key, topic, kind in (('scene', 'scene', Scene), ('ordered', 'route/ordered', Route),
                                 ('refined', 'route/refined', Route),
                                 ('status', 'mission/status', MissionStatus)):
            self.create_subscription(kind, topic, lambda msg, key=key: self._on_answer(key, msg),
                                     LATCHED, callback_group=self._group)
        # In the order told, so that the feedback's windows and progress rise in order.
        self.create_subscription(StageProgress, 'scene/progress', self._on_stage_progress,
                                 PROGRESS, callback_group=MutuallyExclusiveCallbackGroup())
        self._upload = self.create_client(UploadMission, 'mission/upload',
                                          callback_group=self._group)
        self._routes: OrderedDict[str, Route] = OrderedDict()  # refined, by mission id
        self._progress: MissionProgress | None = None
        self._vehicle_fix: tuple[NavSatFix | None, float] = (None, 0.0)  # with its arrival
        self._replanning = threading.Lock()
        self._heard = threading.Condition()  # a progress, fix or route came (mission/replan)
        self._route_pub = self.create_publisher(Route, 'route/refined', LATCHED)
        # One at a time, so in the order they came: in the reentrant group a burst of progress
        # ran on several threads at once and an older message could be kept over a newer one.
        in_order = MutuallyExclusiveCallbackGroup()
        self.create_subscription(MissionProgress, 'mission/progress',
                                 lambda msg: self._on_heard('_progress', msg), LATCHED,
                                 callback_group=in_order)
        self.create_subscription(
            NavSatFix, 'vehicle/fix',
            lambda msg: self._on_heard('_vehicle_fix', (msg, time.monotonic())),
            qos_profile_sensor_data, callback_group=in_order)
        self.create_service(ReplanMission, 'mission/replan', self._on_replan,
                            callback_group=self._group)
        self._scene_after: dict[str, int] = {}  # first mission id -> newest scene taken, ns
        self._replaced = ''  # the mission a re-plan replaced on the vehicle last
        # One scene at a time, in their order; its re-plan holds this group, not the others.
        self.create_subscription(Scene, 'scene', self._on_scene, LATCHED,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._vehicle_home = self._fix = None  # the latest of each, for home_source
        self.create_subscription(HomePosition, 'vehicle/home',
                                 lambda msg: setattr(self, '_vehicle_home', msg), LATCHED,
                                 callback_group=self._group)
        self.create_subscription(NavSatFix, 'home_fix', lambda msg: setattr(self, '_fix', msg),
                                 qos_profile_sensor_data, callback_group=self._group)
        self._slots = 0  # goals executing, at most max_missions
        self._queue: deque[ServerGoalHandle] = deque()  # accepted goals waiting for a slot
        self._unslotted: dict[bytes, ErrorCode] = {}  # goal id -> why it ends without a slot
        self._slot_lock = threading.Lock()
        self._running: dict[str, _Run] = {}
        self._stopping = False
        self.create_timer(PlanMission.Feedback.HEARTBEAT_S, self._heartbeat,
                          callback_group=self._group)
        self._server = ActionServer(
            self, PlanMission, 'plan_mission', execute_callback=self._execute,
            handle_accepted_callback=self._on_accepted, cancel_callback=self._on_cancel,
            feedback_pub_qos_profile=PROGRESS, callback_group=self._group)
        self.get_logger().info('serving plan_mission')

    def _on_accepted(self, goal_handle: ServerGoalHandle) -> None:
        """Execute while a slot is free (each running goal waits in its own executor thread),
        else queue; past queue_limit the goal ends at once, saying why."""
        limit = self.get_parameter('max_missions').value
        with self._slot_lock:
            if self._slots < limit:
                self._slots += 1
            elif len(self._queue) < self.get_parameter('queue_limit').value:
                self._queue.append(goal_handle)
                goal_handle = None
            else:
                self._unslotted[bytes(goal_handle.goal_id.uuid)] = error(
                    ErrorCode.NOT_READY, f'the mission queue is full: {limit} missions run and '
                    f'{len(self._queue)} wait (queue_limit); try again later')
        if goal_handle is not None:
            goal_handle.execute()
        self._queue_feedback()

    def _on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        if self._end_queued([goal_handle], error(ErrorCode.CANCELED, _CANCELED_IN_QUEUE)):
            self._queue_feedback()
        return CancelResponse.ACCEPT

    def _end_queued(self, goal_handles, why: ErrorCode) -> int:
        """Take these goals out of the queue and end them with `why`; how many were queued."""
        with self._slot_lock:
            queued = [g for g in goal_handles if g in self._queue]
            for goal_handle in queued:
                self._queue.remove(goal_handle)
                self._unslotted[bytes(goal_handle.goal_id.uuid)] = why
        for goal_handle in queued:
            goal_handle.execute()
        return len(queued)

    def _next_in_queue(self) -> None:
        """A slot is free: the first queued goal takes it."""
        with self._slot_lock:
            waiting = self._queue.popleft() if self._queue else None
            if waiting is None:
                self._slots -= 1
        if waiting is not None:
            waiting.execute()
        self._queue_feedback()

    def _queue_feedback(self, heartbeat: bool = False) -> None:
        with self._slot_lock:
            queue, running = list(self._queue), self._slots
        for place, goal_handle in enumerate(queue, start=1):
            goal_handle.publish_feedback(PlanMission.Feedback(
                stage='queued', heartbeat=heartbeat,
                message=f'queued: {place} of {len(queue)} waiting, {running} missions running'))

    def _end_unslotted(self, goal_handle: ServerGoalHandle, why: ErrorCode):
        """A goal refused for a full queue, canceled while queued or queued at shutdown ends
        with its reason."""
        if why.message == _CANCELED_IN_QUEUE:
            deadline = time.monotonic() + 2.0  # the cancel is taken once its callback returns
            while not goal_handle.is_cancel_requested and time.monotonic() < deadline:
                time.sleep(0.01)
        run = _Run(goal_handle, '', time.monotonic(), stage='queued')
        return self._finish(run, PlanMission.Result(), 'queued', why)

    def _on_answer(self, key: str, msg) -> None:
        if key == 'refined' and msg.error.code == ErrorCode.SUCCESS:
            self._remember_route(msg)
        if key == 'scene' and msg.mission_id in self._flown_missions():
            # No goal runs it: a mission/active after it makes the stages skip it at once, so
            # that the tsp node does not plan it from home after its grace (inflight).
            self._publish_active()
        if key == 'status' and msg.state not in (MissionStatus.STATE_FILES_WRITTEN,
                                                 MissionStatus.STATE_FAILED):
            return
        with self._cond:
            if msg.mission_id in self._answers:
                self._answers[msg.mission_id].setdefault(key, msg)
                self._cond.notify_all()

    def before_shutdown(self, wait_s: float = 3.0) -> None:
        """End every running goal with CANCELED (status aborted: no client asked) while the
        node can still send results, waiting at most `wait_s` for them."""
        deadline = time.monotonic() + wait_s
        with self._slot_lock:
            queued = list(self._queue)
        self._end_queued(queued, error(ErrorCode.CANCELED, 'the mission node is shutting down'))
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
            while self._running and time.monotonic() < deadline:
                self._cond.wait(0.05)
        # rclpy sends a result once the goal's callback has returned, just after this empties.
        time.sleep(0.2)

    def _heartbeat(self) -> None:
        self._queue_feedback(heartbeat=True)
        with self._cond:
            runs = list(self._running.values())
        for run in runs:
            if run.handle.is_active:
                run.handle.publish_feedback(PlanMission.Feedback(
                    stage=run.stage, progress=run.progress,
                    elapsed_s=time.monotonic() - run.started, message=f'{run.stage} running',
                    heartbeat=True))

    def _publish_active(self) -> None:
        """Tell the stages which missions are in flight (before a mission's request, after its
        end): a restarted stage works only on those (vlpa_planning.inflight)."""
        with self._cond:
            msg = ActiveMissions(mission_ids=sorted(self._answers),
                                 abandoned_ids=list(self._abandoned))
            msg.header.stamp = self.get_clock().now().to_msg()
            self._active_pub.publish(msg)

    def _on_stage_progress(self, msg: StageProgress) -> None:
        with self._cond:
            run = self._running.get(msg.mission_id)
        if run is None or run.stage != msg.stage or not msg.total:
            return
        run.heard = time.monotonic()
        start, end = _STAGE_SPAN[msg.stage]
        self._feedback(run, msg.stage, start + (end - start) * min(msg.done / msg.total, 1.0),
                       f'{msg.stage}: {msg.message}')

    def _wait(self, run: _Run, key: str, timeout_s: float, latest: float):
        """As _wait_answer, the stage's silence counted from its latest progress, never past
        `latest` (monotonic)."""
        run.heard = time.monotonic()
        return self._wait_answer(run.mission_id, key, lambda: min(run.heard + timeout_s, latest),
                                 lambda: run.handle.is_cancel_requested)

    def _wait_answer(self, mission_id: str, key: str, deadline, canceled):
        """The stage answer `key` of a mission in _answers; 'canceled' when canceled() or the
        node stops first, None once past `deadline()` (monotonic; it may move)."""
        with self._cond:
            while key not in self._answers[mission_id]:
                if canceled() or self._stopping or not rclpy.ok():
                    return 'canceled'
                left = deadline() - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(left, 0.1))
            return self._answers[mission_id][key]

    def _execute(self, goal_handle):
        with self._slot_lock:
            why = self._unslotted.pop(bytes(goal_handle.goal_id.uuid), None)
        if why is not None:
            return self._end_unslotted(goal_handle, why)
        run = _Run(goal_handle, uuid.uuid4().hex[:12], time.monotonic())
        result = PlanMission.Result(mission_id=run.mission_id)
        with self._cond:
            self._answers[run.mission_id] = {}
            self._running[run.mission_id] = run
        self._publish_active()
        try:
            return self._plan(run, result)
        except Exception as exc:  # a bug must end the goal with a code, not an empty result
            self.get_logger().error(f'mission {run.mission_id}: {run.stage}: '
                                    f'{traceback.format_exc()}')
            return self._finish(run, result, run.stage, error(
                ErrorCode.UNKNOWN, f'{run.stage} failed: {type(exc).__name__}: {exc}'))
        finally:
            with self._cond:
                self._answers.pop(run.mission_id, None)
                if result.error.code != ErrorCode.SUCCESS:
                    self._abandoned.append(run.mission_id)
                self._running.pop(run.mission_id, None)
                self._cond.notify_all()
            self._publish_active()
            self._next_in_queue()

    def _plan(self, run: _Run, result):
        goal = run.handle.request
        times = {}
        try:
            output_dir = resolve_output_dir(goal.output_dir,
                                            self.get_parameter('output_roots').value,
                                            run.mission_id)
            home = resolve_home(goal, self._vehicle_home, self._fix)
        except BridgeError as exc:
            return self._finish(run, result, 'mission', error(exc.code, exc.message))
        except HomeError as exc:
            return self._finish(run, result, 'perception', error(exc.code, exc.message))
        self._request_pub.publish(self._request(run.mission_id, goal, output_dir, home))
        self.get_logger().info(f'mission {run.mission_id}: planning "{goal.instruction[:60]}"')
        stage_timeout = self.get_parameter('stage_timeout_s').value
        mission_timeout = self.get_parameter('mission_timeout_s').value
        answers = {}
        stage_start = run.started
        for key, name, progress in STAGES:
            run.stage = name
            answer = self._wait(run, key, stage_timeout, run.started + mission_timeout)
            if answer == 'canceled':
                why = 'the mission node is shutting down' if self._stopping else 'canceled'
                return self._finish(run, result, name, error(
                    ErrorCode.CANCELED, f'{why} during {name}'))
            if answer is None:
                why = f'the mission took longer than {mission_timeout:g} s (mission_timeout_s)' \
                    if time.monotonic() >= run.started + mission_timeout else \
                    f'no {name} answer or progress within {stage_timeout:g} s (stage_timeout_s)'
                return self._finish(run, result, name, error(ErrorCode.TIMEOUT, why))
            answers[key] = answer
            now = time.monotonic()
            times[name] = now - stage_start
            stage_start = now
            if key in ('ordered', 'refined'):
                result.route = answer
            if _failed(key, answer):
                return self._finish(run, result, name, answer.error)
            self._feedback(run, name, progress, _stage_message(key, answer))
        status = answers['status']
        result.output_files = [f for pair in zip(status.sortie_plan_files,
                                                 status.sortie_waypoints_files) for f in pair]
        if goal.upload:
            sortie = max(goal.sortie, 1)
            self._feedback(run, 'upload', 0.9, f'uploading sortie {sortie} of '
                           f'{len(status.sortie_plan_files)} to the vehicle')
            upload_error = self._upload_route(result.route, sortie)
            times['upload'] = time.monotonic() - stage_start
            if upload_error.code != ErrorCode.SUCCESS:
                return self._finish(run, result, 'upload', upload_error)
        run.stage = 'mission'
        try:
            result.output_files += self._write_outputs(goal, answers, times, status)
        except BridgeError as exc:  # summary.json: a full disk, a folder gone
            return self._finish(run, result, 'mission', error(exc.code, exc.message))
        self._feedback(run, 'done', 1.0, 'mission planned')
        return self._finish(run, result, '', error())

    def _request(self, mission_id: str, goal, output_dir: str, home: Home) -> MissionRequest:
        return MissionRequest(
            mission_id=mission_id, instruction=goal.instruction, image=goal.image,
            image_path=goal.image_path, georef=goal.georef, has_home=home.has_home,
            home_lat=home.lat, home_lon=home.lon,
            has_home_alt=math.isfinite(home.alt_amsl_m),
            home_alt_amsl_m=home.alt_amsl_m if math.isfinite(home.alt_amsl_m) else 0.0,
            override_options=goal.override_options, options=goal.options,
            max_flight_m=goal.max_flight_m, output_dir=output_dir)

    def _upload_route(self, route: Route, sortie: int, current_item: int = 0) -> ErrorCode:
        timeout = self.get_parameter('upload_timeout_s').value
        if not self._upload.wait_for_service(timeout_sec=5.0):
            return error(ErrorCode.NOT_READY, 'the bridge serves no mission/upload')
        done = threading.Event()
        future = self._upload.call_async(UploadMission.Request(
            route=route, sortie=sortie, timeout_s=timeout, current_item=current_item))
        future.add_done_callback(lambda _f: done.set())
        # The bridge cancels the transfer at `timeout` itself; the readback follows, and takes
        # about as long again. Past that the bridge is not answering at all.
        answer_within = time.monotonic() + 2.0 * timeout + 10.0
        while not done.wait(0.1):
            if self._stopping:
                return error(ErrorCode.CANCELED, 'the mission node is shutting down during the '
                             'upload; the vehicle may hold part of the mission')
            if time.monotonic() > answer_within:
                return error(ErrorCode.TIMEOUT, f'the bridge did not answer the upload within '
                             f'{2.0 * timeout + 10.0:.0f} s; the vehicle may hold part of it')
        return future.result().error

    def _remember_route(self, route: Route) -> None:
        with self._cond:
            self._routes[route.mission_id] = route
            self._routes.move_to_end(route.mission_id)
            while len(self._routes) > _KEEP_ROUTES:
                self._routes.popitem(last=False)
        self._on_heard()

    def _on_heard(self, name: str = '', value=None) -> None:
        with self._heard:
            if name:
                setattr(self, name, value)
            self._heard.notify_all()

    def _await_caller(self, request) -> str:
        """Wait (replan_wait_s at most) until this node holds a mission/progress and a
        vehicle/fix at least as new as those its caller saw (the request's stamps), and the
        route of the mission that progress names: the caller heard them from the bridge, this
        node hears them on its own time (discovery, load). '' then, else what it lacks."""
        progress_after = _ns(request.progress_stamp)
        fix_after = _ns(request.fix_stamp)

        def lacking() -> str:
            progress, (fix, _) = self._progress, self._vehicle_fix
            if progress_after and (progress is None or _ns(progress.header.stamp) <
                                   progress_after):
                return 'the mission/progress the caller saw (stamp ' \
                    f'{progress_after / 1e9:.3f}) has not come yet'
            if fix_after and (fix is None or _ns(fix.header.stamp) < fix_after):
                return f'the vehicle/fix the caller saw (stamp {fix_after / 1e9:.3f}) has ' \
                    'not come yet'
            with self._cond:
                known = request.mission_id in self._routes
            if progress_after and progress.mission_id == request.mission_id and not known:
                return f'the refined route of mission {request.mission_id} has not come yet'
            return ''

        deadline = time.monotonic() + self.get_parameter('replan_wait_s').value
        with self._heard:
            why = lacking()
            while why and not self._stopping and time.monotonic() < deadline:
                self._heard.wait(min(deadline - time.monotonic(), 0.1))
                why = lacking()
        return why

    def _on_replan(self, request, response):
        """mission/replan, one at a time (ReplanMission.srv)."""
        if not self._replanning.acquire(blocking=False):
            response.error = error(ErrorCode.NOT_READY, 'another re-plan is running; try again')
            return response
        try:
            return self._replan_logged(request, response)
        finally:
            self._replanning.release()

    def _replan_logged(self, request, response, change=None, why: str = ''):
        """Re-plan (_replanning held) and log what came of it."""
        started = time.monotonic()
        try:
            self._replan(request, response, change)
        except Exception as exc:  # a bug must answer with a code, never kill the service
            self.get_logger().error(f'mission/replan: {traceback.format_exc()}')
            response.error = error(ErrorCode.UNKNOWN,
                                   f're-planning failed: {type(exc).__name__}: {exc}')
        took = time.monotonic() - started
        if response.error.code == ErrorCode.SUCCESS:
            self.get_logger().info(f'mission {request.mission_id}: re-planned{why} as '
                                   f'{response.new_mission_id} in {took:.3f} s: '
                                   f'{response.error.message}')
        else:
            self.get_logger().warning(f'mission {request.mission_id}: re-plan{why} '
                                      f'{response.error.name}: {response.error.message}')
        return response

    def _flown_missions(self) -> list[str]:
        """The mission the bridge reports progress of and those it was re-planned from, newest
        first, as far as routes are kept; empty when none is flown."""
        progress = self._progress
        mission_id, lineage = progress.mission_id if progress is not None else '', []
        with self._cond:
            while mission_id in self._routes and mission_id not in lineage:
                lineage.append(mission_id)
                mission_id = self._routes[mission_id].replanned_from
        return lineage

    def _on_scene(self, scene: Scene) -> None:
        if scene.mission_id not in self._flown_missions():
            with self._cond:
                planned = scene.mission_id in self._routes
            # the pipeline's scenes and unknown missions' are not flown; one of a planned
            # mission may be, by a progress on its way here that its sender saw
            if not planned or self._await_caller(ReplanMission.Request(
                    mission_id=scene.mission_id, progress_stamp=scene.header.stamp)) or \
                    scene.mission_id not in self._flown_missions():
                return
            self._publish_active()  # late: the stages may not have skipped it yet
        while not self._replanning.acquire(timeout=0.1):
            if self._stopping:
                return
        try:
            self._take_scene(scene)
        except Exception:  # a bug must never stop the node
            self.get_logger().error(f'scene of {scene.mission_id}: {traceback.format_exc()}')
        finally:
            self._replanning.release()

    def _take_scene(self, scene: Scene) -> None:
        """A scene of the mission flown (or of one it was re-planned from) stamped after the
        first one's route and the scenes taken before: re-plan the mission flown with what the
        scene changes (replan_on_scene), as mission/replan would; _replanning held."""
        # the vehicle no older than the scene: its sender may have seen a progress or fix that
        # has not reached this node yet (the mission flown, its targets done, its position)
        lacking = self._await_caller(ReplanMission.Request(
            mission_id=scene.mission_id, progress_stamp=scene.header.stamp,
            fix_stamp=scene.header.stamp))
        deadline = time.monotonic() + self.get_parameter('replan_wait_s').value
        with self._heard:  # a mission just re-planned onto the vehicle is the one flown
            while self._progress.mission_id == self._replaced and not self._stopping and \
                    time.monotonic() < deadline:
                self._heard.wait(0.1)
            if self._progress.mission_id != self._replaced:
                self._replaced = ''
        lineage = self._flown_missions()
        if scene.mission_id not in lineage:
            return
        with self._cond:
            route, first = self._routes[lineage[0]], lineage[-1]
            after = self._scene_after.get(first, _ns(self._routes[first].header.stamp))
        news = f'mission {route.mission_id}: a scene of {scene.mission_id}'
        stamp = _ns(scene.header.stamp)
        if stamp <= after:
            self.get_logger().info(f'{news} stamped {stamp / 1e9:.3f}, not after its route or '
                                   f'the scene taken before ({after / 1e9:.3f}): not re-planned')
            return
        if lacking:
            self.get_logger().warning(
                f'{news}: not re-planned: {lacking} within '
                f'{self.get_parameter("replan_wait_s").value:g} s (replan_wait_s)')
            return
        self._scene_after[first] = stamp
        if scene.error.code != ErrorCode.SUCCESS:
            self.get_logger().warning(f'{news} failed ({scene.error.name}: '
                                      f'{scene.error.message}): not re-planned')
            return
        change = scene_change(scene, route, self._progress.targets_done,
                              self.get_parameter('replan_scene_match_m').value)
        said = change.describe(len(route.targets))
        log = self.get_logger().warning if change.outside else self.get_logger().info
        if not change:
            log(f'{news}: {said}: nothing to re-plan')
        elif not self.get_parameter('replan_on_scene').value:
            self.get_logger().warning(f'{news}: {said}; not re-planned (replan_on_scene is '
                                      'false: set it, or call mission/replan)')
        else:
            log(f'{news}: {said}: re-planning')
            request = ReplanMission.Request(mission_id=route.mission_id,
                                            drop_targets=change.dropped)
            response = self._replan_logged(request, ReplanMission.Response(), change,
                                           ' on the new scene')
            if change.added and response.error.code in (ErrorCode.GOAL_OCCUPIED,
                                                        ErrorCode.NO_VALID_PATH):
                # its obstacles matter more than its new targets
                self.get_logger().warning(f'{news}: re-planning once more without its new '
                                          'targets, which are not visited')
                self._replan_logged(request, ReplanMission.Response(),
                                    replace(change, added=[]), ' on the new scene')

    def _replan(self, request, response, change=None) -> None:
        lacking = self._await_caller(request)
        if lacking:
            response.error = error(ErrorCode.NOT_READY, f'{lacking} within '
                                   f'{self.get_parameter("replan_wait_s").value:g} s '
                                   '(replan_wait_s)')
            return
        with self._cond:
            route = self._routes.get(request.mission_id)
        if route is None:
            response.error = error(ErrorCode.INVALID_INPUT, f'unknown mission '
                                   f'{request.mission_id!r}: no refined route of that id seen')
            return
        progress = self._progress
        flown = progress.mission_id if progress is not None else ''
        if flown != request.mission_id:
            response.error = error(ErrorCode.NOT_READY, f'mission {request.mission_id} is not '
                                   'the one the vehicle flies: the bridge reports progress of '
                                   f'{flown or "none"} (upload it and wait for its progress)')
            return
        fix, received = self._vehicle_fix
        age, max_age = time.monotonic() - received, self.get_parameter(
            'replan_fix_max_age_s').value
        try:
            if fix is not None and age > max_age:
                raise PlanningError(ErrorCode.NOT_READY, f'the latest vehicle/fix is {age:.1f} '
                                    f's old (replan_fix_max_age_s: {max_age:g})')
            position = vehicle_position(fix)
        except PlanningError as exc:
            response.error = error(exc.code, exc.message)
            return
        response.targets_done = list(progress.targets_done)
        get = self.get_parameter
        new = replan(route, progress.targets_done, request.drop_targets, request.obstacles,
                     position, uuid.uuid4().hex[:12], self.get_clock().now().to_msg(),
                     get('cell_size_px').value, get('safety_margin_m').value,
                     get('obstacle_radius_px').value, get('min_orbit_radius_m').value,
                     progress.next_target, progress.distance_flown_m, change)
        response.route = new
        if new.error.code != ErrorCode.SUCCESS:
            response.error = new.error
            return
        response.new_mission_id, response.continue_item = new.mission_id, CONTINUE_ROW
        status = self._write_replanned(new)
        if status.state == MissionStatus.STATE_FAILED:
            response.error = status.error
            return
        self._remember_route(new)
        if get('replan_confirm').value:
            response.error = error(ErrorCode.SUCCESS, f'{new.error.message}; written to '
                                   f'{status.plan_file}: upload it (mission/upload, '
                                   f'current_item {CONTINUE_ROW}) to fly it')
            return
        uploaded = self._upload_route(new, 1, CONTINUE_ROW)
        response.uploaded = uploaded.code == ErrorCode.SUCCESS
        if response.uploaded:
            self._replaced = route.mission_id
        response.error = uploaded if not response.uploaded else \
            error(ErrorCode.SUCCESS, f'{new.error.message}; {uploaded.message}')

    def _write_replanned(self, route: Route) -> MissionStatus:
        """Publish a re-planned route on route/refined, listed in mission/active meanwhile so
        the bridge works on it at once; the bridge's status of its files (FAILED on timeout)."""
        with self._cond:
            self._answers[route.mission_id] = {}
        self._publish_active()
        status = None
        try:
            self._route_pub.publish(route)
            timeout = self.get_parameter('stage_timeout_s').value
            until = time.monotonic() + timeout
            status = self._wait_answer(route.mission_id, 'status', lambda: until, lambda: False)
        finally:
            with self._cond:
                self._answers.pop(route.mission_id, None)
                if not isinstance(status, MissionStatus):  # the bridge may yet get it
                    self._abandoned.append(route.mission_id)
            self._publish_active()
        if isinstance(status, MissionStatus):
            return status
        why = 'the mission node is shutting down' if status == 'canceled' else \
            f'the bridge wrote no files within {timeout:g} s (stage_timeout_s)'
        return MissionStatus(mission_id=route.mission_id, state=MissionStatus.STATE_FAILED,
                             error=error(ErrorCode.TIMEOUT if status is None
                                         else ErrorCode.CANCELED, why))

    def _write_outputs(self, goal, answers, times, status) -> list[str]:
        folder = os.path.dirname(status.plan_file or status.waypoints_file)
        if not folder:
            return []
        picture = os.path.join(folder, 'route.png')
        summary = os.path.join(folder, 'summary.json')
        warnings = list(answers['scene'].warnings) + list(answers['refined'].warnings)
        try:
            write_route_picture(picture, goal, answers['scene'], answers['ordered'],
                                answers['refined'])
        except (OSError, ValueError, BridgeError) as exc:
            warnings.append(f'route.png not drawn: {exc}')
            picture = None
        write_summary(summary, answers['scene'], answers['refined'], status, times, warnings)
        return [p for p in (picture, summary) if p]

    def _feedback(self, run: _Run, stage: str, progress: float, message: str):
        run.stage, run.progress = stage, progress
        run.handle.publish_feedback(PlanMission.Feedback(
            stage=stage, progress=progress, elapsed_s=time.monotonic() - run.started,
            message=message))

    def _finish(self, run: _Run, result, stage, err):
        result.failed_stage = stage if err.code != ErrorCode.SUCCESS else ''
        result.error = err
        result.route.error = err if err.code != ErrorCode.SUCCESS else result.route.error
        if run.handle.is_cancel_requested:
            run.handle.canceled()
        elif err.code == ErrorCode.SUCCESS:
            run.handle.succeed()
        else:  # failures, and a goal ended by the node's shutdown (not a client's cancel)
            run.handle.abort()
        if result.failed_stage:
            self.get_logger().warning(f'mission {result.mission_id}: {err.name} at {stage}: '
                                      f'{err.message}')
        else:
            self.get_logger().info(f'mission {result.mission_id}: done')
        return result


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _failed(key: str, answer) -> bool:
    """A stage failed; for the bridge only FAILED counts (a written mission may carry the
    link's LINK_LOST overlay, which concerns the vehicle, not the planned files)."""
    if key == 'status':
        return answer.state == MissionStatus.STATE_FAILED
    return answer.error.code != ErrorCode.SUCCESS


def _stage_message(key: str, answer) -> str:
    if key == 'scene':
        return f'{len(answer.targets)} targets, {len(answer.obstacles)} obstacles'
    if key in ('ordered', 'refined'):
        return f'{len(answer.order)} targets, {answer.length_m / 1000.0:.3f} km'
    return f'{answer.item_count} mission items written'


def main(args=None):
    spin(MissionNode, args, threads=MAX_MISSIONS + 3)


if __name__ == '__main__':
    main()
