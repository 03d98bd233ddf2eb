"""A vehicle for the bridge tests: MAVSDK configured as an autopilot, in its own process.

Usage: python vehicle_sim.py PORT [--scheme udpin|tcpin] [--lat LAT --lon LON]

Listens on SCHEME://127.0.0.1:PORT (udpin by default). Prints one JSON object per line on stdout:
  {"event": "ready"}
  {"event": "mission", "result": NAME, "items": [{MISSION_ITEM_INT fields}, ...]}
  {"event": "current", "seq": N}
  {"event": "arm", "armed": BOOL} / {"event": "mode", "mode": NAME} / {"event": "clear"}
  {"event": "completed"} / {"event": "moved", "lat": LAT, "lon": LON} (after those commands)
Reads commands from stdin, one per line: "complete" (the current item is reached),
"goto LAT LON" (the vehicle is there from now on), "quit".
"""

import argparse
import json
import sys
import threading
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes
from mavsdk.plugins.mission_raw_server import MissionRawServer
from mavsdk.plugins.telemetry_server import (FixType, GpsInfo, Heading, Position, RawGps,
                                             TelemetryServer, VelocityNed)

GPS_ALT_ELLIPSOID_M = 266.0  # 300 m above mean sea level, where the geoid lies 34 m below
_print_lock = threading.Lock()
_ITEM_FIELDS = ('seq', 'frame', 'command', 'current', 'autocontinue', 'param1', 'param2',
                'param3', 'param4', 'x', 'y', 'z', 'mission_type')


def emit(**event):
    with _print_lock:
        sys.stdout.write(json.dumps(event) + '\n')
        sys.stdout.flush()


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('port', type=int)
    parser.add_argument('--scheme', choices=('udpin', 'tcpin'), default='udpin')
    parser.add_argument('--lat', type=float, default=42.88)
    parser.add_argument('--lon', type=float, default=-85.41)
    args = parser.parse_args()

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    mavsdk.add_any_connection(f'{args.scheme}://127.0.0.1:{args.port}')
    component = mavsdk.server_component()
    mission_server = MissionRawServer(component)
    telemetry = TelemetryServer(component)
    action = ActionServer(component)
    action.set_armable(True, True)
    action.set_disarmable(True, True)
    action.set_allow_takeoff(True)
    action.set_allowable_flight_modes(AllowableFlightModes(
        can_auto_mode=True, can_guided_mode=True, can_stabilize_mode=True,
        can_auto_rtl_mode=True, can_auto_takeoff_mode=True, can_auto_land_mode=True,
        can_auto_loiter_mode=True))

    def on_mission(result, plan, _ud):
        items = [{name: getattr(item, name) for name in _ITEM_FIELDS}
                 for item in plan.mission_items]
        emit(event='mission', result=result.name, items=items)

    mission_server.subscribe_incoming_mission(on_mission)
    mission_server.subscribe_current_item_changed(
        lambda item, _ud: emit(event='current', seq=item.seq))
    mission_server.subscribe_clear_all(lambda _data, _ud: emit(event='clear'))
    action.subscribe_arm_disarm(lambda _r, data, _ud: emit(event='arm', armed=bool(data.arm)))
    action.subscribe_flight_mode_change(
        lambda _r, mode, _ud: emit(event='mode', mode=getattr(mode, 'name', str(mode))))

    stop = threading.Event()
    where = [args.lat, args.lon]

    def publish_positions():
        # MAVSDK 4.1 sends this home's altitude as 0 (seen here); test_link checks altitudes
        telemetry.publish_home(Position(args.lat, args.lon, 0.0, 0.0))
        while not stop.is_set():
            lat, lon = where
            position = Position(lat, lon, 300.0, 100.0)
            telemetry.publish_position(position, VelocityNed(0.0, 0.0, 0.0), Heading(90.0))
            telemetry.publish_raw_gps(
                RawGps(int(time.time() * 1e6), lat, lon, 300.0, 0.9, 1.2, 0.0, 0.0,
                       GPS_ALT_ELLIPSOID_M, 0.8, 1.5, 0.1, 1.0, 0.0),
                GpsInfo(11, FixType.FIX_3D))
            time.sleep(0.1)

    threading.Thread(target=publish_positions, daemon=True).start()
    emit(event='ready')
    for line in sys.stdin:
        command = line.strip()
        if command == 'complete':
            mission_server.set_current_item_complete()
            emit(event='completed')
        elif command.startswith('goto '):
            where[:] = [float(v) for v in command.split()[1:3]]
            emit(event='moved', lat=where[0], lon=where[1])
        elif command == 'quit':
            break
    stop.set()


if __name__ == '__main__':
    main()
