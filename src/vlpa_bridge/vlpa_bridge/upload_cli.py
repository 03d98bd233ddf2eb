"""`vlpa upload FILE.plan|FILE.waypoints --connection URL`: upload a mission file and verify it.

The file's heights are checked before connecting: AMSL items against the file's home altitude
(.plan plannedHomePosition, .waypoints row 0; refused when it has none), every flight item within
--min-altitude..--max-altitude above home, landings not below home. A .plan's geofence and rally
points go before the mission, each read back (--no-fence, --no-rally: the mission alone), as
QGroundControl uploads a plan.
Exit status 0 when the vehicle ACKed the mission and its readback equals the file; 1 on any
failure, with `upload failed: <BridgeCode name>: <message>` on stderr; 2 for usage errors.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from .builder import validate_mission
from .errors import BridgeCode, BridgeError
from .link import CONVENTIONS, LinkConfig, MavlinkLink
from .qgc_files import read_mission_file, read_plan_geofence, read_plan_rally


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='vlpa upload',
        description='Upload a QGC .plan or .waypoints mission to a vehicle and verify it by '
                    'reading it back. Never arms or starts the vehicle.')
    parser.add_argument('file', help='mission file (.plan or .waypoints)')
    parser.add_argument('--connection', required=True,
                        help='MAVLink URL: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, '
                             'serial:DEVICE[:BAUD]')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for the vehicle heartbeat (default 10)')
    parser.add_argument('--convention', choices=CONVENTIONS, default='ardupilot',
                        help='ardupilot: home is seq 0; px4: items from seq 0')
    parser.add_argument('--min-altitude', type=float, default=10.0,
                        help='refuse flight items (waypoints, loiters, take-off) lower than '
                             'this above home, metres (default 10); landings must be at or '
                             'above home')
    parser.add_argument('--max-altitude', type=float, default=120.0,
                        help='refuse items higher than this above home, metres (default 120)')
    parser.add_argument('--max-items', type=int, default=700)
    parser.add_argument('--signing-key-file', help='MAVLink 2 signing key (32 bytes or hex)')
    parser.add_argument('--no-fence', action='store_true',
                        help="leave a .plan's geofence off the vehicle")
    parser.add_argument('--no-rally', action='store_true',
                        help="leave a .plan's rally points off the vehicle")
    return parser


def _fail(code: BridgeCode, message: str) -> int:
    print(f'upload failed: {code.name}: {message}', file=sys.stderr)
    return 1


def upload_main(argv: list[str] | None = None) -> int:
    """Run the upload command line; returns the process exit status."""
    args = _parser().parse_args(argv)
    if not args.timeout > 0:
        return _fail(BridgeCode.INVALID_INPUT, '--timeout must be positive')
    try:
        mission = read_mission_file(args.file)
        if Path(args.file).suffix.lower() == '.plan':
            mission = replace(mission,
                              fence=() if args.no_fence else read_plan_geofence(args.file),
                              rally=() if args.no_rally else read_plan_rally(args.file))
        validate_mission(mission, min_altitude_m=args.min_altitude,
                         max_altitude_m=args.max_altitude, max_items=args.max_items)
        link = MavlinkLink(LinkConfig(args.connection, convention=args.convention,
                                      signing_key_file=args.signing_key_file))
    except BridgeError as exc:
        return _fail(exc.code, exc.message)
    with link:
        if not link.wait_connected(args.timeout):
            return _fail(BridgeCode.NOT_READY,
                         f'no vehicle heartbeat on {args.connection} within {args.timeout} s')
        result = link.upload(mission, min_altitude_m=args.min_altitude,
                             max_altitude_m=args.max_altitude, max_items=args.max_items)
    if not result.ok:
        return _fail(result.code, result.message)
    print(f'uploaded {args.file}: {result.message} ({result.duration_s:.2f} s)')
    return 0
