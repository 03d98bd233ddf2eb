"""A MAVLink 2 vehicle for the signing and storage tests: pymavlink on udpin, in a thread of
the test.

MAVSDK has no message signing and stores every item as it came; this vehicle signs, with
pymavlink's own verification: given a key it signs what it sends and refuses every frame that is
unsigned, signed with another key or replayed (a timestamp not above the last one of its
stream), so such frames never reach the mission protocol below. It sends heartbeats as an
ArduPilot or PX4 autopilot, takes uploads of missions, fences and rally points, each type
stored apart (MISSION_COUNT -> MISSION_REQUEST_INT per seq -> MISSION_ACK, replaced only when
every item came; MAVSDK's MissionRawServer is built for missions and takes a fence or rally
upload as the mission), or answers MISSION_COUNT of the types it is told not to support with
MAV_MISSION_UNSUPPORTED, answers downloads
(MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT -> item) and MISSION_CLEAR_ALL, and
records what it accepted and what pymavlink dropped.

As 'ardupilot' it keeps what ArduPilot's AP_Mission is documented to keep (its
mavlink_int_to_mission_cmd / mission_cmd_to_mavlink_int, and the Copter mission command list):
seq 0 is its own home, whatever was sent; no param2-4 of NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND;
altitudes in whole centimetres; LOITER_TURNS' turns and radius as whole numbers; frames read
back without the _INT suffix. As 'px4' it keeps every item as sent.
"""

import os
import threading
import time

os.environ['MAVLINK20'] = '1'
from pymavlink import mavutil  # noqa: E402  (MAVLINK20 must be set before the import)

from vlpa_bridge.wire import WireItem  # noqa: E402

_mav = mavutil.mavlink
_MISSION = _mav.MAV_MISSION_TYPE_MISSION
_FENCE = _mav.MAV_MISSION_TYPE_FENCE
_RALLY = _mav.MAV_MISSION_TYPE_RALLY
_AUTOPILOTS = {'ardupilot': _mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 'px4': _mav.MAV_AUTOPILOT_PX4}
_NO_P2_P4 = (_mav.MAV_CMD_NAV_WAYPOINT, _mav.MAV_CMD_NAV_TAKEOFF, _mav.MAV_CMD_NAV_LAND)
_WITHOUT_INT = {_mav.MAV_FRAME_GLOBAL_INT: _mav.MAV_FRAME_GLOBAL,
                _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT}
# Its own home (seq 0 as 'ardupilot'): far from any mission a test sends.
VEHICLE_HOME = WireItem(0, _mav.MAV_FRAME_GLOBAL, _mav.MAV_CMD_NAV_WAYPOINT, 1, 0.0, 0.0, 0.0,
                        0.0, 473977420, 85455940, 488.0)
HEARTBEAT_PERIOD_S = 0.25
REQUEST_TIMEOUT_S = 0.25
REQUEST_RETRIES = 5


class SigningVehicle:
    """The vehicle on udpin:127.0.0.1:PORT; `url` is what a ground station connects to."""

    def __init__(self, port: int, key: bytes | None = None, system: int = 1, component: int = 1,
                 firmware: str = 'ardupilot', unsupported: tuple[int, ...] = ()):
        self.port = port
        self.firmware = firmware
        self._autopilot = _AUTOPILOTS[firmware]
        self.url = f'udpout:127.0.0.1:{port}'
        self.system = system
        self.conn = mavutil.mavlink_connection(f'udpin:127.0.0.1:{port}', source_system=system,
                                               source_component=component)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, link_id=0,
                                    allow_unsigned_callback=lambda _mav, _msg_id: False)
        self.held: dict[int, tuple[WireItem, ...]] = {_MISSION: (), _FENCE: (), _RALLY: ()}
        self.unsupported = unsupported   # mission types answered MAV_MISSION_UNSUPPORTED
        self.accepted: list[str] = []        # types of the frames that passed verification
        self.dropped: list[str] = []         # pymavlink's reason for each frame it refused
        self._changed = threading.Condition()
        self._incoming: list[WireItem] | None = None   # the upload under way
        self._expected = 0
        self._type = _MISSION    # of the upload under way
        self.uploads: list[int] = []  # the mission type of every MISSION_COUNT, in order
        self._partner = (0, 0)
        self._requested_at = 0.0
        self._requests = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='signing-vehicle', daemon=True)
        self._thread.start()

    @property
    def mission(self) -> tuple[WireItem, ...]:
        return self.held[_MISSION]

    @mission.setter
    def mission(self, items) -> None:
        self.held[_MISSION] = tuple(items)

    @property
    def fence(self) -> tuple[WireItem, ...]:
        return self.held[_FENCE]

    @property
    def rally(self) -> tuple[WireItem, ...]:
        return self.held[_RALLY]

    @property
    def signing(self):
        """pymavlink's counters: goodsig_count, badsig_count, reject_count, unsigned_count."""
        return self.conn.mav.signing

    def wait_for(self, condition, timeout: float = 5.0) -> bool:
        """Wait until condition(self) holds (checked whenever a frame was handled)."""
        with self._changed:
            return self._changed.wait_for(lambda: condition(self), timeout)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.conn.close()

    def _run(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_heartbeat:
                self.conn.mav.heartbeat_send(_mav.MAV_TYPE_QUADROTOR, self._autopilot, 0, 0,
                                             _mav.MAV_STATE_STANDBY)
                next_heartbeat = now + HEARTBEAT_PERIOD_S
            if self._incoming is not None and now - self._requested_at > REQUEST_TIMEOUT_S:
                if self._requests >= REQUEST_RETRIES:
                    self._incoming = None
                else:
                    self._request_next()
            if not self.conn.select(0.02):
                continue
            msg = self.conn.recv_msg()
            if msg is None:
                continue
            with self._changed:
                if msg.get_type() == 'BAD_DATA':
                    self.dropped.append(msg.reason)
                else:
                    self.accepted.append(msg.get_type())
                    self._handle(msg)
                self._changed.notify_all()

    def _handle(self, msg) -> None:
        mission_type = getattr(msg, 'mission_type', _MISSION)
        if getattr(msg, 'target_system', self.system) not in (0, self.system) \
                or mission_type not in self.held:
            return
        kind = msg.get_type()
        mav = self.conn.mav
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == 'MISSION_COUNT' and mission_type in self.unsupported:
            self.uploads.append(mission_type)
            mav.mission_ack_send(*partner, _mav.MAV_MISSION_UNSUPPORTED, mission_type)
        elif kind == 'MISSION_COUNT':
            self.uploads.append(mission_type)
            self._partner = partner
            self._type = mission_type
            self._incoming = []
            self._expected = msg.count
            if msg.count == 0:
                self._finish_upload()
            else:
                self._requests = 0
                self._request_next()
        elif kind == 'MISSION_ITEM_INT' and self._incoming is not None \
                and partner == self._partner and mission_type == self._type:
            if msg.seq == len(self._incoming):
                self._incoming.append(WireItem(msg.seq, msg.frame, msg.command,
                                               msg.autocontinue, msg.param1, msg.param2,
                                               msg.param3, msg.param4, msg.x, msg.y, msg.z))
                self._requests = 0
            if len(self._incoming) == self._expected:
                self._finish_upload()
            else:
                self._request_next()
        elif kind == 'MISSION_ACK' and self._incoming is not None and partner == self._partner:
            self._incoming = None   # the ground station cancelled the upload
        elif kind == 'MISSION_REQUEST_LIST':
            mav.mission_count_send(*partner, len(self.held[mission_type]), mission_type)
        elif kind in ('MISSION_REQUEST_INT', 'MISSION_REQUEST') \
                and msg.seq < len(self.held[mission_type]):
            item = self.held[mission_type][msg.seq]
            mav.mission_item_int_send(*partner, item.seq, item.frame, item.command, 0,
                                      item.autocontinue, item.param1, item.param2,
                                      item.param3, item.param4, item.x, item.y, item.z,
                                      mission_type)
        elif kind == 'MISSION_CLEAR_ALL':
            self.held[mission_type] = ()
            mav.mission_ack_send(*partner, _mav.MAV_MISSION_ACCEPTED, mission_type)

    def _request_next(self) -> None:
        self._requests += 1
        self._requested_at = time.monotonic()
        self.conn.mav.mission_request_int_send(*self._partner, len(self._incoming), self._type)

    def _finish_upload(self) -> None:
        keeps = _as_ardupilot_keeps if self.firmware == 'ardupilot' and \
            self._type == _MISSION else (lambda item: item)
        self.held[self._type] = tuple(keeps(item) for item in self._incoming)
        self._incoming = None
        self.conn.mav.mission_ack_send(*self._partner, _mav.MAV_MISSION_ACCEPTED, self._type)


def _as_ardupilot_keeps(item: WireItem) -> WireItem:
    if item.seq == 0:
        return VEHICLE_HOME
    kept = item._replace(frame=_WITHOUT_INT.get(item.frame, item.frame),
                         z=round(item.z * 100.0) / 100.0)
    if item.command in _NO_P2_P4:
        return kept._replace(param2=0.0, param3=0.0, param4=0.0)
    if item.command == _mav.MAV_CMD_NAV_LOITER_TURNS:
        return kept._replace(param1=float(min(255, int(item.param1))), param2=0.0,
                             param3=float(int(item.param3)), param4=0.0)
    return kept
