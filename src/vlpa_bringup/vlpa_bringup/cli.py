"""The `vlpa` command: run the graph, plan a mission, upload a file, benchmark.

    vlpa up [--params FILE] [--namespace NS] [--record DIR] [--output-root DIR ...]
            [--image-root DIR ...]
    vlpa plan --image TILE [--bounds NW_LAT,NW_LON,SE_LAT,SE_LON] --instruction TEXT --out DIR
    vlpa demo [--out DIR]
    vlpa replay BAG [--topics TOPIC ...] [--namespace NS] [--rate R]
    vlpa upload FILE.plan|FILE.waypoints --connection URL
    vlpa watch [--namespace NS] [--count N] [--timeout S]
    vlpa replan [--mission ID] [--circle LAT,LON,R ...] [--polygon "LAT,LON ..." ...]
                [--drop I ...] [--namespace NS]
    vlpa bench planning|perception|paper|soak|area|faults|link_faults|replan|mosaic [...]
"""
import argparse
import importlib
import logging
import os
import runpy
import signal
import sys
import threading

from vlpa_bringup.graph import NODES, GraphError, Supervisor, output_roots_args, recorder

log = logging.getLogger('vlpa')

EXAMPLE_DIR = os.path.join(os.path.dirname(__file__), 'example')


def _add_graph_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--params', help='parameter YAML for every node (default: the packaged '
                        'config/vlpa.yaml)')
    parser.add_argument('--namespace', default='/vlpa', help='namespace of the graph (/vlpa)')
    parser.add_argument('--record', metavar='DIR',
                        help='record every topic of the graph into a rosbag2 bag in DIR')
    parser.add_argument('--output-root', metavar='DIR', action='append', default=[],
                        help='the graph writes mission folders only under DIR (repeatable; '
                        'default: vlpa_out here and the temp directory)')


def _stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def cmd_up(args) -> int:
    from vlpa_bringup.ros_session import RosSession
    stop = _stop_event()
    nodes = (recorder(args.record),) + NODES if args.record else NODES
    supervisor = Supervisor(namespace=args.namespace, params_file=args.params, nodes=nodes,
                            extra_args=output_roots_args(args.output_root, args.image_root))
    with RosSession(args.namespace) as session:
        try:
            supervisor.start()
            session.wait_for_nodes(supervisor, stop, timeout_s=args.ready_timeout)
            if args.record:
                session.wait_for_recorder(supervisor, stop, timeout_s=args.ready_timeout)
            if stop.is_set():
                return 0
            print(f'vlpa up: ready: {len(supervisor.node_names)} nodes in {supervisor.namespace} '
                  f'({", ".join(supervisor.node_names)}); Ctrl-C stops them', flush=True)
            while not stop.wait(0.5):
                supervisor.poll()
            return 0
        except GraphError as exc:
            log.error('%s', exc)
            return 1
        finally:
            supervisor.stop()


def cmd_plan(args) -> int:
    from vlpa_bringup.plan_client import run_plan
    return run_plan(args, _stop_event())


def cmd_demo(args) -> int:
    from vlpa_bringup.plan_client import run_plan
    import json
    with open(os.path.join(EXAMPLE_DIR, 'example.json')) as f:
        example = json.load(f)
    args.image = os.path.join(EXAMPLE_DIR, example['image'])
    args.bounds = ','.join(str(v) for v in example['bounds'])
    args.instruction = example['instruction']
    args.home = None
    args.home_source = ''
    return run_plan(args, _stop_event())


def cmd_replay(args) -> int:
    from vlpa_bringup.bag.errors import BagError
    from vlpa_bringup.bag.replay import replay
    try:
        count = replay(args.bag, topics=args.topics or None, namespace=args.namespace,
                       rate=args.rate)
    except (BagError, ValueError) as exc:
        print(f'vlpa replay: {exc}', file=sys.stderr)
        return 1
    print(f'vlpa replay: published {count} messages from {args.bag}')
    return 0


def cmd_upload(args) -> int:
    from vlpa_bridge.upload_cli import upload_main
    return upload_main(args.rest)


def cmd_watch(args) -> int:
    from vlpa_bringup.watch import main as watch_main
    return watch_main(args, _stop_event())


def cmd_replan(args) -> int:
    from vlpa_bringup.replan_client import main as replan_main
    return replan_main(args, _stop_event())


def cmd_bench(args) -> int:
    """A packaged benchmark, or one of the checkout's benchmarks/ (they drive the test suite's
    vehicle and graph helpers, so only a checkout has them)."""
    try:
        module = importlib.import_module(f'vlpa_bringup.bench.{args.name}')
    except ModuleNotFoundError:
        script = os.path.join(os.environ.get('VLPA_CHECKOUT', ''), 'benchmarks',
                              f'{args.name}.py')
        if os.environ.get('VLPA_CHECKOUT') and os.path.isfile(script):
            sys.argv = [script] + args.rest
            try:
                runpy.run_path(script, run_name='__main__')
            except SystemExit as exit_:
                return exit_.code or 0
            return 0
        print(f'vlpa bench: no benchmark "{args.name}" (planning, perception, paper, soak, '
              'area; from a checkout also faults, link_faults, replan)', file=sys.stderr)
        return 2
    return module.main(args.rest) or 0


def _plan_args(parser: argparse.ArgumentParser, example: bool) -> None:
    if not example:
        parser.add_argument('--image', required=True, help='the tile or area: a GeoTIFF, or '
                            'a PNG/JPEG (with a world file beside it, or --bounds)')
        parser.add_argument('--bounds', metavar='NW_LAT,NW_LON,SE_LAT,SE_LON',
                            help='WGS-84 corners of an image without a geo-reference of its '
                            'own, degrees (linear in lat/lon between them)')
        parser.add_argument('--instruction', required=True, help='what to fly, in words')
        parser.add_argument('--home', metavar='LAT,LON[,ALT_AMSL]',
                            help='take-off point, with its altitude above sea level if known '
                            '(default: 10 %% / 10 %% of the tile)')
        parser.add_argument('--home-source', choices=('tile', 'given', 'vehicle', 'topic'),
                            default='', help='where home comes from: the tile or --home '
                            '(default), the vehicle\'s HOME_POSITION, or the NavSatFix topic '
                            'home_fix of the mission node')
    parser.add_argument('--out', default='vlpa_out/demo' if example else None,
                        required=not example, help='folder for the mission files and pictures')
    parser.add_argument('--backend', help='pointing backend for a graph started for this call '
                        '(classical, molmo, qwen_vl, grounding_dino, owlv2, remote)')
    parser.add_argument('--connection', help='MAVLink URL of the vehicle (e.g. udpout:'
                        '127.0.0.1:14550) for a graph started for this call: upload the '
                        'mission and verify it')
    parser.add_argument('--upload', action='store_true', help='upload and verify through the '
                        'running graph\'s own vehicle link')
    parser.add_argument('--max-flight-km', type=float, metavar='KM', help='longest flight, '
                        'km (legs as flown and orbits): the targets are split into sorties, '
                        'each a complete flight from home (over the instruction\'s limit)')
    parser.add_argument('--sortie', type=int, default=1, metavar='K', help='with --upload or '
                        '--connection: the sortie to upload and verify (1, the first, by '
                        'default)')
    parser.add_argument('--timeout', type=float, default=600.0, help='seconds for the whole plan')
    _add_graph_args(parser)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='vlpa', description=__doc__.split('\n')[0])
    parser.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    sub = parser.add_subparsers(dest='command', required=True)
    up = sub.add_parser('up', help='start and supervise the node graph')
    _add_graph_args(up)
    up.add_argument('--image-root', metavar='DIR', action='append', default=[],
                    help='the graph reads images only under DIR (repeatable; default: anywhere)')
    up.add_argument('--ready-timeout', type=float, default=120.0,
                    help='seconds to wait for every node to be discoverable')
    up.set_defaults(func=cmd_up)
    plan = sub.add_parser('plan', help='plan a mission on a running graph, or on one started '
                          'for the call')
    _plan_args(plan, example=False)
    plan.set_defaults(func=cmd_plan)
    demo = sub.add_parser('demo', help='plan the bundled example with the paper\'s instruction')
    _plan_args(demo, example=True)
    demo.set_defaults(func=cmd_demo)
    replay = sub.add_parser('replay', help='publish a recorded bag back, with its QoS')
    replay.add_argument('bag', help='bag folder written by --record')
    replay.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='only these topics (as recorded, e.g. /vlpa/scene)')
    replay.add_argument('--namespace', help='publish under this namespace instead of the '
                        'recorded one')
    replay.add_argument('--rate', type=float, default=1.0, help='playback speed factor')
    replay.set_defaults(func=cmd_replay)
    upload = sub.add_parser('upload', help='upload a .plan or .waypoints file and verify it',
                            add_help=False)
    upload.add_argument('rest', nargs=argparse.REMAINDER)
    upload.set_defaults(func=cmd_upload)
    watch = sub.add_parser('watch', help='print the vehicle\'s progress through its mission '
                           'as it flies, a line per change')
    watch.add_argument('--namespace', default='/vlpa', help='namespace of the graph (/vlpa)')
    watch.add_argument('--count', type=int, default=0, help='stop after this many lines')
    watch.add_argument('--timeout', type=float, default=0.0,
                       help='stop after this many seconds (0: never)')
    watch.set_defaults(func=cmd_watch)
    replan = sub.add_parser('replan', help='re-plan the mission in flight around new obstacles '
                            '(or without some targets): from the vehicle, through the running '
                            'graph, uploaded unless the mission node\'s replan_confirm is set')
    replan.add_argument('--mission', default='', help='the mission the vehicle flies (default: '
                        'the one the bridge reports progress of)')
    replan.add_argument('--circle', action='append', default=[], metavar='LAT,LON,RADIUS_M',
                        help='a new circular obstacle (repeatable)')
    replan.add_argument('--polygon', action='append', default=[],
                        metavar='"LAT,LON LAT,LON LAT,LON ..."',
                        help='a new polygonal obstacle, 3 or more vertices (repeatable)')
    replan.add_argument('--drop', action='append', type=int, default=[], metavar='INDEX',
                        help='a target (its index in the route\'s targets) to visit no more '
                        '(repeatable)')
    replan.add_argument('--namespace', default='/vlpa', help='namespace of the graph (/vlpa)')
    replan.add_argument('--timeout', type=float, default=120.0,
                        help='seconds to wait for the answer')
    replan.set_defaults(func=cmd_replan)
    bench = sub.add_parser('bench', help='benchmarks: planning, perception, paper, soak, area')
    bench.add_argument('name')
    bench.add_argument('rest', nargs=argparse.REMAINDER)
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    # The graph and its clients talk over DDS on this host only, unless the user chose a range
    # (SUBNET, with ROS_STATIC_PEERS for hosts discovery cannot reach): nodes started here
    # inherit it.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if hasattr(args, 'rest'):   # upload and bench parse their own options, --help included
        args.rest = unknown + args.rest
    elif unknown:
        parser.error(f'unrecognized arguments: {" ".join(unknown)}')
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format='[%(name)s] %(message)s')
    return args.func(args)


if __name__ == '__main__':
    sys.exit(main())
