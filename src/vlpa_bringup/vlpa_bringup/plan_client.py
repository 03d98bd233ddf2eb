"""`vlpa plan`: send one PlanMission goal, show its stages, exit non-zero on failure."""
import math
import os
import tempfile
import time
import uuid
from contextlib import contextmanager

import yaml
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from unique_identifier_msgs.msg import UUID
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode
from vlpa_perception.errors import PerceptionError
from vlpa_perception.raster import GEOREF_SOURCES, read_info, resolve_georef
from vlpa_planning.conversions import georef_to_msg
from vlpa_planning.errors import PlanningError
from vlpa_planning.geo import GeoReference
from vlpa_planning.ros_common import PROGRESS

from vlpa_bringup.graph import (NODES, GraphError, Supervisor, default_params_file,
                                output_roots_args, recorder)
from vlpa_bringup.ros_session import RosSession


DISCOVERY_S = 5.0
ACCEPTANCE_S = 10.0
# The server sends a heartbeat every PlanMission.Feedback.HEARTBEAT_S while a goal runs; this
# long without one, it is gone (dead, stopped or cut off from us).
SILENCE_S = 10.0


def _floats(text: str, count: int, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        values = []
    if len(values) != count:
        raise SystemExit(f'vlpa plan: {what} needs {count} comma-separated numbers, got "{text}"')
    return values


def _refused(exc: PerceptionError | PlanningError) -> SystemExit:
    return SystemExit(f'vlpa plan: {exc.code.name} ({int(exc.code)}): {exc.message}')


def build_goal(args) -> PlanMission.Goal:
    """The goal of `vlpa plan`. The image's header (never its pixels) gives its size and its own
    geo-reference, if any; --bounds is needed without one and must agree with one."""
    try:
        info = read_info(args.image)
    except PerceptionError as exc:
        raise _refused(exc) from exc
    goal = PlanMission.Goal(
        instruction=args.instruction, image_path=os.path.abspath(args.image),
        output_dir=os.path.abspath(args.out), upload=bool(args.connection or args.upload))
    if args.bounds:
        try:
            bounds = GeoReference(*_floats(args.bounds, 4, '--bounds'), info.width_px,
                                  info.height_px)
            resolve_georef(bounds, info, '--bounds')
        except (PerceptionError, PlanningError) as exc:
            raise _refused(exc) from exc
        goal.georef = georef_to_msg(bounds)
    elif info.georef is None:
        raise SystemExit(f'vlpa plan: INVALID_INPUT ({ErrorCode.INVALID_INPUT}): {args.image} '
                         f'has no geo-reference ({GEOREF_SOURCES}): give --bounds '
                         'NW_LAT,NW_LON,SE_LAT,SE_LON')
    for note in info.notes:
        print(f'vlpa plan: {note}')
    goal.home_source = args.home_source
    if args.home:
        goal.has_home = True
        values = _floats(args.home, 3 if args.home.count(',') == 2 else 2, '--home')
        goal.home_lat, goal.home_lon = values[:2]
        if len(values) == 3:
            goal.has_home_alt, goal.home_alt_amsl_m = True, values[2]
    return goal


def set_sorties(goal: PlanMission.Goal, args) -> None:
    """--max-flight-km and --sortie into the goal."""
    if args.max_flight_km is not None:
        if not (math.isfinite(args.max_flight_km) and args.max_flight_km > 0):
            raise SystemExit(f'vlpa plan: INVALID_INPUT ({ErrorCode.INVALID_INPUT}): '
                             f'--max-flight-km must be > 0, got {args.max_flight_km}')
        goal.max_flight_m = 1000.0 * args.max_flight_km
    if args.sortie < 1:
        raise SystemExit(f'vlpa plan: INVALID_INPUT ({ErrorCode.INVALID_INPUT}): --sortie counts '
                         f'from 1, got {args.sortie}')
    goal.sortie = args.sortie


def _params_overlay(args) -> str | None:
    """A parameter file with --backend / --connection applied, for a graph started here."""
    if not (args.backend or args.connection):
        return args.params
    with open(args.params or default_params_file()) as f:
        params = yaml.safe_load(f)
    if args.backend:
        params.setdefault('/**/pointing', {}).setdefault('ros__parameters', {})[
            'backend'] = args.backend
    if args.connection:
        params.setdefault('/**/bridge', {}).setdefault('ros__parameters', {})[
            'connection_url'] = args.connection
    fd, path = tempfile.mkstemp(prefix='vlpa-params-', suffix='.yaml')
    with os.fdopen(fd, 'w') as f:
        yaml.safe_dump(params, f)
    return path


def _print_feedback(started: float):
    def show(msg):
        fb = msg.feedback
        print(f'[{time.monotonic() - started:7.2f} s] {fb.stage:<10} {fb.progress * 100:3.0f} %  '
              f'{fb.message}', flush=True)
    return show


def accepted_goal(executor, client: ActionClient, goal, on_feedback=None,
                  say=print) -> tuple[ClientGoalHandle, bool]:
    """Send `goal`; (its handle, whether its acceptance was lost). GraphError if rejected.

    A server can take a goal from a participant it has not fully discovered yet and then
    have nowhere to send its acceptance (seen under load with Fast DDS). Without one after
    ACCEPTANCE_S, the goal's id makes the handle: its result, asked for by that id, tells
    whether the server has the goal (STATUS_UNKNOWN if it never got it). A goal is never
    sent twice."""
    goal_id = UUID(uuid=list(uuid.uuid4().bytes))
    sent = client.send_goal_async(goal, feedback_callback=on_feedback, goal_uuid=goal_id)
    executor.spin_until_future_complete(sent, timeout_sec=ACCEPTANCE_S)
    if not sent.done():
        say(f'vlpa plan: no acceptance within {ACCEPTANCE_S:.0f} s; asking for the result '
            'of the goal by its id')
        response = PlanMission.Impl.SendGoalService.Response(accepted=True)
        return ClientGoalHandle(client, goal_id, response), True
    if not sent.result().accepted:
        raise GraphError('the plan_mission goal was rejected')
    return sent.result(), False


def send_goal(session: RosSession, client: ActionClient, goal, stop, timeout_s: float,
              on_feedback=None, say=print):
    """Send one goal and wait for its result; a set `stop` event cancels the goal. After a
    lost acceptance (see `accepted_goal`) the result is asked for again every ACCEPTANCE_S
    until an answer gets through. GraphError when the server goes silent (SILENCE_S) or past
    `timeout_s`. `on_feedback` gets every feedback but the heartbeats."""
    started = time.monotonic()
    heard = [started]

    def on_message(msg):
        heard[0] = time.monotonic()
        if on_feedback is not None and not msg.feedback.heartbeat:
            on_feedback(msg)
    handle, acceptance_lost = accepted_goal(session.executor, client, goal, on_message, say)
    result = handle.get_result_async()
    asked = heard[0] = time.monotonic()
    deadline = started + timeout_s
    while not result.done():
        if acceptance_lost and time.monotonic() - asked > ACCEPTANCE_S:
            result = handle.get_result_async()
            asked = time.monotonic()
        # After a lost acceptance the feedback may not reach us either: the result asks decide.
        if not acceptance_lost and time.monotonic() - heard[0] > SILENCE_S:
            raise GraphError(f'the plan_mission server went silent: no heartbeat for '
                             f'{SILENCE_S:.0f} s (its node died, is stopped, or lost DDS '
                             'connectivity); the mission\'s state is unknown')
        if stop.is_set():
            cancel = handle.cancel_goal_async()
            session.executor.spin_until_future_complete(cancel, timeout_sec=5.0)
            stop.clear()
        if time.monotonic() > deadline:
            raise GraphError(f'no result within {timeout_s:.0f} s')
        session.executor.spin_once(timeout_sec=0.1)
    response = result.result()
    if response.status == GoalStatus.STATUS_UNKNOWN:
        raise GraphError('the plan_mission server does not know the goal: it never arrived')
    if response.status != GoalStatus.STATUS_SUCCEEDED and \
            response.result.error.code == ErrorCode.SUCCESS:
        response.result.error = ErrorCode(code=ErrorCode.UNKNOWN, name='UNKNOWN',
                                          message=f'the goal ended with status {response.status} '
                                                  'and no error code')
    return response.result


@contextmanager
def planning_graph(namespace: str, params_file: str | None, stop, say=print,
                   record: str | None = None, own_options: str = '',
                   output_roots: tuple[str, ...] = ()):
    """(session, plan_mission client) on the running graph, or on one started for the block
    (recording every topic into the bag folder `record` when given, writing mission folders
    under `output_roots`). `own_options` names the options that need a graph of our own (a
    running one is then an error)."""
    supervisor = None
    with RosSession(namespace) as session:
        client = ActionClient(session.node, PlanMission, 'plan_mission',
                              feedback_sub_qos_profile=PROGRESS)
        try:
            # A new DDS participant can take a few seconds to see the graph: wait long enough
            # that a running graph is never missed (and started a second time).
            if client.wait_for_server(timeout_sec=DISCOVERY_S):
                if own_options:
                    raise GraphError(f'a graph already runs in {namespace}: {own_options} apply '
                                     'to a graph started for the call (set them on vlpa up)')
                say(f'vlpa plan: using the running graph in {namespace} (its parameters apply)')
            else:
                say(f'vlpa plan: starting a graph in {namespace} for this call')
                nodes = (recorder(record),) + NODES if record else NODES
                supervisor = Supervisor(namespace=namespace, params_file=params_file,
                                        nodes=nodes, extra_args=output_roots_args(
                                            list(output_roots)))
                supervisor.start()
                session.wait_for_nodes(supervisor, stop, timeout_s=120.0)
                if record:
                    session.wait_for_recorder(supervisor, stop, timeout_s=30.0)
                if not client.wait_for_server(timeout_sec=30.0):
                    raise GraphError('plan_mission is not served')
            yield session, client
        finally:
            client.destroy()
            if supervisor:
                supervisor.stop()


def _report(result) -> int:
    err = result.error
    if err.code != ErrorCode.SUCCESS:
        print(f'vlpa plan: FAILED at {result.failed_stage or "?"}: {err.name} ({err.code}): '
              f'{err.message}')
        return 1
    route = result.route
    print(f'vlpa plan: mission {result.mission_id}: {len(route.order)} targets, '
          f'{route.length_m / 1000.0:.3f} km ({"closed" if route.closed else "open"})')
    if len(route.sortie_starts) > 1:
        print(f'  {len(route.sortie_starts)} sorties of at most '
              f'{route.options.max_flight_m / 1000.0:g} km: ' + ', '.join(
                  f'{length / 1000.0:.3f} km' for length in route.sortie_lengths_m))
    for warning in route.warnings:
        print(f'  warning: {warning}')
    for path in result.output_files:
        print(f'  {path}')
    return 0


def run_plan(args, stop) -> int:
    goal = build_goal(args)
    set_sorties(goal, args)
    os.makedirs(goal.output_dir, exist_ok=True)
    own = ', '.join(flag for flag, value in (('--record', args.record),
                                             ('--backend', args.backend),
                                             ('--connection', args.connection),
                                             ('--output-root', args.output_root)) if value)
    params = _params_overlay(args)
    try:
        # A graph of our own writes where --out says, and under any --output-root.
        roots = (goal.output_dir, *args.output_root)
        with planning_graph(args.namespace, params, stop, record=args.record,
                            own_options=own, output_roots=roots) as (session, client):
            started = time.monotonic()
            return _report(send_goal(session, client, goal, stop, args.timeout,
                                     _print_feedback(started)))
    except GraphError as exc:
        print(f'vlpa plan: {exc}')
        return 1
    finally:
        if params != args.params:
            os.unlink(params)
