"""A MAVLink 2 ground-station link to one vehicle (pymavlink): mission upload with verified
readback, clear, set current, start, and telemetry callbacks.

One background thread reads every message and dispatches it (heartbeat -> link state, mission
and command replies -> the operation waiting for them, MISSION_CURRENT / MISSION_ITEM_REACHED ->
progress, GLOBAL_POSITION_INT -> position, with the latest GPS_RAW_INT fix, changes of the
HEARTBEAT -> vehicle status); another sends our heartbeat; a third declares the link lost when
the vehicle's heartbeat stops. Callbacks run on the reader thread and must return quickly.
Operations are serialised, so the link may be shared between threads. Operations report
failures as results with a BridgeCode; only a bad configuration raises.
"""

from __future__ import annotations

import binascii
import contextlib
import enum
import logging
import math
import os
import queue
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable

os.environ['MAVLINK20'] = '1'
from pymavlink import mavutil  # noqa: E402  (MAVLINK20 must be set before the import)

from .builder import validate_mission  # noqa: E402
from .errors import BridgeCode, BridgeError  # noqa: E402
from .mission import Mission  # noqa: E402
from .wire import (CONVENTIONS, WireItem, compare_points, compare_wire,  # noqa: E402
                   fence_to_wire, rally_to_wire, to_wire)

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != '2.0':
    mavutil.set_dialect(mavutil.current_dialect)

_LOG = logging.getLogger(__name__)
_mav = mavutil.mavlink

_URL_SCHEMES = ('udpin', 'udpout', 'udp', 'udpbcast', 'tcp', 'tcpin', 'serial')
_MISSION_TYPE = _mav.MAV_MISSION_TYPE_MISSION
_FENCE_TYPE = _mav.MAV_MISSION_TYPE_FENCE
_RALLY_TYPE = _mav.MAV_MISSION_TYPE_RALLY
_MISSION_REPLIES = ('MISSION_REQUEST_INT', 'MISSION_REQUEST', 'MISSION_ACK', 'MISSION_COUNT',
                    'MISSION_ITEM_INT', 'COMMAND_ACK', 'MISSION_CURRENT')

# PX4 custom mode AUTO (main 4) / MISSION (sub 4).
_PX4_AUTO_MISSION = (4, 4)
# https://mavlink.io/en/services/mission.html#timeout: a vehicle re-requests after this long
_VEHICLE_RETRY_S = 1.5
_UPLOAD_PASSES = 3   # transfers started from MISSION_COUNT before an upload gives up
_CONVENTION_OF_AUTOPILOT = {_mav.MAV_AUTOPILOT_ARDUPILOTMEGA: 'ardupilot',
                            _mav.MAV_AUTOPILOT_PX4: 'px4'}


def ardupilot_auto_mode(mav_type: int | None) -> int:
    """ArduPilot's custom mode number of AUTO for a HEARTBEAT's MAV_TYPE, from pymavlink's
    per-vehicle tables: Copter and Sub 3, Plane (VTOLs included) and Rover 10; the numbers
    differ per vehicle (3 is TRAINING on Plane, STEERING on Rover), see
    https://ardupilot.org/dev/docs/mavlink-get-set-flightmode.html. BridgeError when the type
    is unknown or has no AUTO mode: a wrong mode number is never sent."""
    if mav_type is None:
        raise BridgeError(BridgeCode.NOT_READY,
                          'the vehicle\'s type is not known yet (no HEARTBEAT from it)')
    modes = mavutil.mode_mapping_byname(mav_type) or {}
    if 'AUTO' not in modes:
        name = _mav.enums['MAV_TYPE'][mav_type].name if mav_type in _mav.enums['MAV_TYPE'] \
            else str(mav_type)
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'no ArduPilot AUTO mode is known for vehicle type {name}; '
                          'switch modes on the vehicle or use firmware px4')
    return modes['AUTO']


class LinkState(enum.Enum):
    WAITING = 'waiting'      # no heartbeat from the vehicle yet
    CONNECTED = 'connected'
    LOST = 'link lost'       # no heartbeat within link_timeout_s


@dataclass(frozen=True)
class LinkConfig:
    """How to reach the vehicle and how patient to be with it.

    url: 'udpin:HOST:PORT', 'udpout:HOST:PORT', 'tcp:HOST:PORT', 'tcpin:HOST:PORT',
    'serial:DEVICE[:BAUD]' (also 'scheme://...'). convention: 'ardupilot' sends home as
    seq 0 and the mission items from seq 1; 'px4' sends the items from seq 0.
    signing_key: 32 bytes or 64 hex characters; signing_key_file: a file holding either, which
    only its owner may read or write (mode 600), else the link refuses it.
    With a key every outgoing message is signed and unsigned incoming ones are dropped unless
    accept_unsigned.
    """

    url: str
    convention: str = 'ardupilot'
    source_system: int = 255
    source_component: int = 190          # MAV_COMP_ID_MISSIONPLANNER
    target_system: int | None = None     # None: the first vehicle heard
    target_component: int | None = None
    heartbeat_period_s: float = 1.0
    link_timeout_s: float = 3.0
    item_timeout_s: float = 1.0
    retries: int = 5
    command_timeout_s: float = 1.5
    baud: int = 57600
    signing_key: bytes | str | None = field(default=None, repr=False)
    signing_key_file: str | None = None
    signing_link_id: int = 0
    accept_unsigned: bool = False   # with signing: also accept unsigned messages from the vehicle


@dataclass(frozen=True)
class UploadResult:
    """code SUCCESS only when the vehicle ACKed ACCEPTED and its readback equals what was sent.

    ack_type: the vehicle's MAV_MISSION_RESULT (None when none came); ack_name its name.
    """

    code: BridgeCode
    message: str
    ack_type: int | None = None
    ack_name: str = ''
    items_sent: int = 0
    duration_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.code == BridgeCode.SUCCESS


@dataclass(frozen=True)
class CommandResult:
    """Outcome of clear / set_current / start; result is the vehicle's MAV_RESULT or ACK type."""

    code: BridgeCode
    message: str
    result: int | None = None

    @property
    def ok(self) -> bool:
        return self.code == BridgeCode.SUCCESS


@dataclass(frozen=True)
class DownloadResult:
    """The vehicle's mission as read back, in its own seq numbering."""

    code: BridgeCode
    message: str
    items: tuple[WireItem, ...] = ()

    @property
    def ok(self) -> bool:
        return self.code == BridgeCode.SUCCESS


@dataclass(frozen=True)
class Progress:
    """kind 'current' (the vehicle's active item changed) or 'reached' (it reached an item).

    seq is the vehicle's sequence number; item_index the index into Mission.items (None for
    the ArduPilot home at seq 0); total the number of mission items last uploaded (or 0).
    """

    kind: str
    seq: int
    item_index: int | None
    total: int


@dataclass(frozen=True)
class VehicleStatus:
    """The vehicle as its HEARTBEAT tells it (mode by name, from pymavlink's mode tables), and
    the mission_state of its latest MISSION_CURRENT (MISSION_STATE_*, 0 when not sent)."""

    autopilot: int
    vehicle_type: int
    armed: bool
    mode: str
    system_status: int
    mission_state: int = 0


@dataclass(frozen=True)
class GpsFix:
    """The GNSS receiver's state from GPS_RAW_INT; None where the vehicle does not say."""

    fix_type: int                         # GPS_FIX_TYPE: 0/1 none, 2 2D, 3 3D, 4 DGPS, 5/6 RTK
    satellites: int | None
    alt_ellipsoid_m: float | None         # above the WGS-84 ellipsoid
    horizontal_accuracy_m: float | None   # 1-sigma
    vertical_accuracy_m: float | None


@dataclass(frozen=True)
class VehiclePosition:
    lat: float
    lon: float
    alt_amsl_m: float
    relative_alt_m: float
    velocity_ned_m_s: tuple[float, float, float]
    heading_deg: float        # NaN when unknown
    time_boot_ms: int
    gps: GpsFix | None = None  # the latest GPS_RAW_INT, when the vehicle sends it


def gps_fix(msg) -> GpsFix:
    """GpsFix of a GPS_RAW_INT message. Its MAVLink 2 extension fields read 0 when the
    vehicle leaves them out, which here means unknown."""
    def extension(name: str, scale: float) -> float | None:
        value = getattr(msg, name, 0) or 0
        return value * scale if value else None
    return GpsFix(msg.fix_type, None if msg.satellites_visible == 255 else msg.satellites_visible,
                  extension('alt_ellipsoid', 1e-3), extension('h_acc', 1e-3),
                  extension('v_acc', 1e-3))


def _mission_result_name(value: int) -> str:
    entry = _mav.enums['MAV_MISSION_RESULT'].get(value)
    return entry.name if entry is not None else f'MAV_MISSION_RESULT({value})'


def _command_result_name(value: int) -> str:
    entry = _mav.enums['MAV_RESULT'].get(value)
    return entry.name if entry is not None else f'MAV_RESULT({value})'


def _connection_target(url: str) -> tuple[str, int | None]:
    """(pymavlink device string, baud or None) for a connection URL."""
    scheme, sep, rest = url.partition(':')
    rest = rest[2:] if rest.startswith('//') else rest
    if not sep or scheme not in _URL_SCHEMES or not rest:
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'connection URL {url!r}: expected one of '
                          f'{", ".join(s + ":..." for s in _URL_SCHEMES)}')
    if scheme != 'serial':
        host, _, port = rest.rpartition(':')
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              f'connection URL {url!r}: expected {scheme}:HOST:PORT')
        return f'{scheme}:{host}:{port}', None
    device, _, baud = rest.rpartition(':')
    if device and baud.isdigit():
        return device, int(baud)
    return rest, None


def _load_signing_key(config: LinkConfig) -> bytes | None:
    key = config.signing_key
    if config.signing_key_file is not None:
        if key is not None:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              'give signing_key or signing_key_file, not both')
        try:
            with open(config.signing_key_file, 'rb') as handle:
                mode = os.fstat(handle.fileno()).st_mode
                key = handle.read()
        except OSError as exc:
            raise BridgeError(BridgeCode.FILE_ERROR,
                              f'signing key file {config.signing_key_file}: {exc}') from exc
        if mode & 0o077:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              f'signing key file {config.signing_key_file} has mode '
                              f'{mode & 0o777:o}: group and others must have no access '
                              f'(chmod 600 {config.signing_key_file})')
        if len(key) != 32:
            key = key.strip()
    if key is None:
        return None
    if isinstance(key, str):
        key = key.encode('ascii', errors='replace')
    if len(key) == 64:
        try:
            key = binascii.unhexlify(key)
        except binascii.Error as exc:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              f'signing key: 64 characters but not hex ({exc})') from exc
    if len(key) != 32:
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'signing key must be 32 bytes (or 64 hex characters), got {len(key)}')
    return key


class MavlinkLink:
    """A ground-station link to one vehicle. Use as a context manager or call close()."""

    def __init__(self, config: LinkConfig, *,
                 on_link_state: Callable[[LinkState], None] | None = None,
                 on_progress: Callable[[Progress], None] | None = None,
                 on_position: Callable[[VehiclePosition], None] | None = None,
                 on_home: Callable[[float, float, float], None] | None = None,
                 on_vehicle_status: Callable[[VehicleStatus], None] | None = None):
        if config.convention not in CONVENTIONS:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              f'convention must be one of {CONVENTIONS}, '
                              f'got {config.convention!r}')
        for name in ('heartbeat_period_s', 'link_timeout_s', 'item_timeout_s',
                     'command_timeout_s'):
            if not getattr(config, name) > 0:
                raise BridgeError(BridgeCode.INVALID_INPUT, f'{name} must be positive')
        if config.retries < 0:
            raise BridgeError(BridgeCode.INVALID_INPUT, 'retries must be >= 0')
        device, baud = _connection_target(config.url)
        key = _load_signing_key(config)
        self.config = config
        self._on_link_state = on_link_state
        self._on_progress = on_progress
        self._on_position = on_position
        self._on_home = on_home  # (lat, lon, altitude AMSL m) of each HOME_POSITION
        self._on_vehicle_status = on_vehicle_status  # each change of VehicleStatus
        self._vehicle_status: VehicleStatus | None = None
        self._gps: GpsFix | None = None
        try:
            self._conn = mavutil.mavlink_connection(
                device, baud=baud or config.baud, source_system=config.source_system,
                source_component=config.source_component, autoreconnect=True,
                retries=1)  # TCP: one connection attempt per call, never a blocking retry loop
        except Exception as exc:  # pymavlink raises OSError, SerialException, ...
            raise BridgeError(BridgeCode.NOT_READY,
                              f'cannot open {config.url}: {exc}') from exc
        if key is not None:
            self._conn.setup_signing(
                key, sign_outgoing=True, link_id=config.signing_link_id,
                allow_unsigned_callback=(lambda _mav, _msg_id: True) if config.accept_unsigned
                else None)
        self._target_system = config.target_system
        self._target_component = config.target_component
        self._send_lock = threading.Lock()
        self._op_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._replies: queue.Queue = queue.Queue()
        self._state = LinkState.WAITING
        self._last_heartbeat = 0.0
        self._vehicle_type: int | None = None  # MAV_TYPE of the vehicle's HEARTBEAT
        self._vehicle_autopilot: int | None = None  # its MAV_AUTOPILOT
        self._state_changed = threading.Condition(self._state_lock)
        self._collecting = threading.Event()
        self._total = 0
        self._last_current: int | None = None
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._read_loop, name='vlpa-mav-rx',
                                          daemon=True),
                         threading.Thread(target=self._heartbeat_loop, name='vlpa-mav-hb',
                                          daemon=True),
                         threading.Thread(target=self._watchdog_loop, name='vlpa-mav-watchdog',
                                          daemon=True)]
        for thread in self._threads:
            thread.start()

    # ---- lifecycle and state ----------------------------------------------------------------

    def close(self) -> None:
        """Stop the threads and close the connection (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=5.0)
        try:
            self._conn.close()
        except (OSError, AttributeError):  # a TCP port that failed to reconnect is None
            pass

    def __enter__(self) -> 'MavlinkLink':
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    @property
    def state(self) -> LinkState:
        with self._state_lock:
            return self._state

    @property
    def target(self) -> tuple[int | None, int | None]:
        return self._target_system, self._target_component

    def wait_connected(self, timeout_s: float) -> bool:
        """Block until a vehicle heartbeat has been heard (True) or `timeout_s` passed."""
        with self._state_changed:
            return self._state_changed.wait_for(lambda: self._state == LinkState.CONNECTED,
                                                timeout_s)

    def _set_state(self, state: LinkState) -> None:
        with self._state_lock:
            if state == self._state:
                return
            self._state = state
            self._state_changed.notify_all()
        _LOG.info('MAVLink link %s: %s', self.config.url, state.value)
        if self._on_link_state is not None:
            self._on_link_state(state)

    # ---- threads ----------------------------------------------------------------------------

    def _send(self, send: Callable, *args) -> None:
        with self._send_lock:
            try:
                send(*args)
            except (OSError, AttributeError) as exc:  # AttributeError: TCP port mid-reconnect
                _LOG.warning('MAVLink send failed on %s: %s', self.config.url, exc)

    def _heartbeat_loop(self) -> None:
        while not self._stop.is_set():
            self._send(self._conn.mav.heartbeat_send, _mav.MAV_TYPE_GCS,
                       _mav.MAV_AUTOPILOT_INVALID, 0, 0, _mav.MAV_STATE_ACTIVE)
            self._stop.wait(self.config.heartbeat_period_s)

    def _watchdog_loop(self) -> None:
        """Declares the link lost; does no I/O, which a reconnecting TCP or serial port
        can block."""
        while not self._stop.wait(0.05):
            if (self._last_heartbeat and self.state == LinkState.CONNECTED
                    and time.monotonic() - self._last_heartbeat > self.config.link_timeout_s):
                self._set_state(LinkState.LOST)

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.05)
            except Exception as exc:  # a dropped serial/TCP link raises from deep inside
                _LOG.debug('MAVLink receive error on %s: %s', self.config.url, exc)
                msg = None
                self._stop.wait(0.2)
            if msg is None:
                continue
            try:
                self._dispatch(msg)
            except Exception:  # a failing callback must not end the reader (nor the link)
                _LOG.exception('MAVLink: handling %s failed', msg.get_type())

    def _from_target(self, msg) -> bool:
        return (msg.get_srcSystem() == self._target_system
                and (self._target_component is None
                     or msg.get_srcComponent() == self._target_component))

    def _addressed_to_us(self, msg) -> bool:
        system = getattr(msg, 'target_system', None)
        component = getattr(msg, 'target_component', None)
        return (system in (None, 0, self.config.source_system)
                and component in (None, 0, self.config.source_component))

    def _dispatch(self, msg) -> None:
        kind = msg.get_type()
        if kind == 'BAD_DATA':
            return
        if kind == 'HEARTBEAT':
            if self._target_system is None and msg.type != _mav.MAV_TYPE_GCS \
                    and msg.autopilot != _mav.MAV_AUTOPILOT_INVALID:
                self._target_system = msg.get_srcSystem()
                self._target_component = msg.get_srcComponent()
            if self._target_system is not None and self._from_target(msg):
                self._last_heartbeat = time.monotonic()
                self._vehicle_type = msg.type
                self._vehicle_autopilot = msg.autopilot
                previous = self._vehicle_status
                self._status_changed(VehicleStatus(
                    msg.autopilot, msg.type, bool(msg.base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED),
                    self._mode_name(msg), msg.system_status,
                    previous.mission_state if previous is not None else 0))
                if self.state != LinkState.CONNECTED and self._on_home is not None:
                    # Autopilots send HOME_POSITION when it changes or when asked.
                    self._send(self._conn.mav.command_long_send, self._target_system,
                               self._target_component, _mav.MAV_CMD_REQUEST_MESSAGE, 0,
                               _mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
                self._set_state(LinkState.CONNECTED)
            return
        if self._target_system is None or not self._from_target(msg):
            return
        if kind in _MISSION_REPLIES and self._collecting.is_set() and self._addressed_to_us(msg):
            self._replies.put(msg)
        if kind == 'MISSION_CURRENT':
            if msg.seq != self._last_current:
                self._last_current = msg.seq
                self._progress('current', msg.seq)
            if self._vehicle_status is not None:
                self._status_changed(replace(self._vehicle_status,
                                             mission_state=getattr(msg, 'mission_state', 0)))
        elif kind == 'MISSION_ITEM_REACHED':
            self._progress('reached', msg.seq)
        elif kind == 'HOME_POSITION' and self._on_home is not None:
            self._on_home(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == 'GPS_RAW_INT':
            self._gps = gps_fix(msg)
        elif kind == 'GLOBAL_POSITION_INT' and self._on_position is not None:
            heading = math.nan if msg.hdg == 65535 else msg.hdg / 100.0
            self._on_position(VehiclePosition(
                msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, msg.relative_alt / 1000.0,
                (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0), heading, msg.time_boot_ms,
                self._gps))

    def _mode_name(self, heartbeat) -> str:
        """The flight mode by name; a generic autopilot's custom mode is read the way this
        link's firmware numbers modes."""
        if heartbeat.autopilot not in _CONVENTION_OF_AUTOPILOT and \
                self.config.convention == 'px4':
            return mavutil.interpret_px4_mode(heartbeat.base_mode, heartbeat.custom_mode)
        return mavutil.mode_string_v10(heartbeat)

    def _status_changed(self, status: VehicleStatus) -> None:
        if status == self._vehicle_status:
            return
        self._vehicle_status = status
        if self._on_vehicle_status is not None:
            self._on_vehicle_status(status)

    def _progress(self, kind: str, seq: int) -> None:
        if self._on_progress is None:
            return
        index = seq - 1 if self.config.convention == 'ardupilot' else seq
        self._on_progress(Progress(kind, seq, index if index >= 0 else None, self._total))

    # ---- request / reply helpers ------------------------------------------------------------

    @contextlib.contextmanager
    def _operation(self):
        """Serialise operations and collect replies only while one runs.

        Yields None when the vehicle is reachable, else the (code, message) to return.
        """
        with self._op_lock:
            while True:
                try:
                    self._replies.get_nowait()
                except queue.Empty:
                    break
            self._collecting.set()
            try:
                yield self._ready()
            finally:
                self._collecting.clear()

    def _firmware_mismatch(self) -> tuple[BridgeCode, str] | None:
        """The (code, message) to refuse an upload or start with when the vehicle's HEARTBEAT
        names the other autopilot than this link's convention: sequence numbers, stored params
        and mode numbers would all be read the wrong way. Generic autopilots pass."""
        heard = _CONVENTION_OF_AUTOPILOT.get(self._vehicle_autopilot)
        if heard is None or heard == self.config.convention:
            return None
        return (BridgeCode.INVALID_INPUT,
                f'the vehicle\'s HEARTBEAT says {heard} but this link is set up for '
                f'{self.config.convention}: set firmware to {heard}')

    def _wait_reply(self, kinds: tuple[str, ...], timeout_s: float, accept=None,
                    mission_type: int = _MISSION_TYPE):
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self.state == LinkState.LOST or self._stop.is_set():
                return None
            try:
                msg = self._replies.get(timeout=min(remaining, 0.05))
            except queue.Empty:
                continue
            if msg.get_type() in kinds and getattr(msg, 'mission_type', 0) == mission_type \
                    and (accept is None or accept(msg)):
                return msg

    def _restartable(self, code: BridgeCode, sent: int, count: int, deadline: float) -> bool:
        # a vehicle that never answered MISSION_COUNT was asked again already
        return (code == BridgeCode.TIMEOUT and 0 < sent < count and self.state != LinkState.LOST
                and not self._stop.is_set() and time.monotonic() < deadline)

    def _stall_s(self) -> float:
        """How long an upload waits for the vehicle's next request, resending the last message
        every item_timeout_s meanwhile. The vehicle drives an upload: when our item or its
        request is lost it requests again after its own timeout (the protocol's default, 1.5 s;
        MAVSDK's), which a wait of retries x 250 ms would not outlast."""
        return (self.config.retries + 1) * max(self.config.item_timeout_s, _VEHICLE_RETRY_S)

    def _no_reply(self, what: str, tries: int) -> tuple[BridgeCode, str]:
        if self.state == LinkState.LOST or self._stop.is_set():
            return BridgeCode.LINK_LOST, f'link lost while waiting for {what}'
        return BridgeCode.TIMEOUT, f'no {what} after {tries} tries'

    def _ready(self) -> tuple[BridgeCode, str] | None:
        if self._stop.is_set():
            return BridgeCode.NOT_READY, 'the link is closed'
        if self.state != LinkState.CONNECTED or self._target_system is None:
            return (BridgeCode.LINK_LOST if self.state == LinkState.LOST
                    else BridgeCode.NOT_READY), f'no vehicle heartbeat ({self.state.value})'
        return None

    def _targets(self) -> tuple[int, int]:
        return self._target_system, self._target_component or 0

    # ---- mission protocol -------------------------------------------------------------------

    def upload(self, mission: Mission, *, min_altitude_m: float = 10.0,
               max_altitude_m: float = 120.0, max_items: int = 700,
               on_item_sent: Callable[[int, int], None] | None = None,
               timeout_s: float = 0.0) -> UploadResult:
        """Upload `mission`, then read it back; SUCCESS only when both agree.

        Its geofence (MAV_MISSION_TYPE_FENCE) and rally points (MAV_MISSION_TYPE_RALLY) go
        first, each read back and compared; a vehicle that answers one with
        MAV_MISSION_UNSUPPORTED gets the rest and the answer says so, any other failure of
        either ends the upload before the mission is sent.

        Never starts the mission. The vehicle's MISSION_ACK type is returned in ack_type.
        on_item_sent(seq, count) is called after each MISSION_ITEM_INT (upload feedback).
        timeout_s > 0: a transfer not ACKed by then is cancelled and the answer is TIMEOUT. The
        vehicle gets MISSION_ACK OPERATION_CANCELLED, as the mission protocol says; a vehicle
        that ignores it (MAVSDK does) ends its side on its own timeout and may keep the items
        it took, which the answer says.
        """
        started = time.monotonic()
        try:
            validate_mission(mission, min_altitude_m=min_altitude_m,
                             max_altitude_m=max_altitude_m, max_items=max_items)
        except BridgeError as exc:
            return UploadResult(exc.code, exc.message)
        wire = to_wire(mission, self.config.convention)
        with self._operation() as not_ready:
            if not_ready is not None:
                return UploadResult(*not_ready)
            mismatch = self._firmware_mismatch()
            if mismatch is not None:
                return UploadResult(*mismatch)
            deadline = started + timeout_s if timeout_s > 0 else math.inf
            said = ''
            for what, items, mission_type in (
                    ('geofence', fence_to_wire(mission.fence), _FENCE_TYPE),
                    ('rally points', rally_to_wire(mission.rally), _RALLY_TYPE)):
                if not items:
                    continue
                put = self._put(items, None, deadline, mission_type, compare_points)
                if put.ack_type == _mav.MAV_MISSION_UNSUPPORTED:
                    said += f'; the vehicle takes no {what} (MAV_MISSION_UNSUPPORTED)'
                elif not put.ok:
                    return replace(put, message=f'{what}: {put.message}; the mission was not '
                                   'sent', duration_s=time.monotonic() - started)
                else:
                    said += f'; {what} verified ({put.items_sent} items)'
            result = self._put(wire, on_item_sent, deadline, _MISSION_TYPE,
                               lambda a, b: compare_wire(a, b, self.config.convention),
                               on_taken=lambda: self._taken(mission))
        return replace(result, message=result.message + (said if result.ok else ''),
                       duration_s=time.monotonic() - started)

    def _taken(self, mission: Mission) -> None:
        self._total = len(mission.items)
        self._last_current = None

    def _put(self, wire: list[WireItem], on_item_sent, deadline: float, mission_type: int,
             compare, on_taken=None) -> UploadResult:
        """Transfer `wire` as `mission_type` and read it back; SUCCESS only when compare(sent,
        read) finds no difference. A stalled transfer starts again (_UPLOAD_PASSES at most)."""
        for transfer in range(1, _UPLOAD_PASSES + 1):
            code, message, ack, sent = self._send_items(wire, on_item_sent, deadline,
                                                        mission_type)
            if transfer == _UPLOAD_PASSES or \
                    not self._restartable(code, sent, len(wire), deadline):
                break
            # stalled mid-transfer: the vehicle may have ended its side; start again
            self._send(self._conn.mav.mission_ack_send, *self._targets(),
                       _mav.MAV_MISSION_OPERATION_CANCELLED, mission_type)
            _LOG.info('upload stalled (%s); starting it again (%d of %d)', message,
                      transfer + 1, _UPLOAD_PASSES)
        # Every item went but the ACK did not come (lost, or never sent): the readback
        # tells whether the vehicle took them.
        ack_lost = code == BridgeCode.TIMEOUT and sent == len(wire) \
            and time.monotonic() < deadline
        if code != BridgeCode.SUCCESS and not ack_lost:
            if transfer > 1:
                message = f'{message} (the last of {transfer} transfers)'
            return UploadResult(code, message, ack, _ack_name(ack), sent)
        if on_taken is not None:
            on_taken()
        readback = self._download(deadline, mission_type)
        ack_said = f'ACK {_ack_name(ack)}' if not ack_lost else 'no MISSION_ACK came'
        if readback.code != BridgeCode.SUCCESS:
            return UploadResult(code if ack_lost else readback.code,
                                f'{ack_said}; readback failed: {readback.message}', ack,
                                _ack_name(ack), sent)
        difference = compare(wire, list(readback.items))
        if difference is not None:
            return UploadResult(code if ack_lost else BridgeCode.READBACK_MISMATCH,
                                f'{ack_said}; the vehicle holds another mission: {difference}',
                                ack, _ack_name(ack), sent)
        return UploadResult(BridgeCode.SUCCESS,
                            f'{len(wire)} items uploaded, {ack_said}, readback verified',
                            ack, _ack_name(ack), sent)

    def _send_items(self, wire: list[WireItem], on_item_sent, deadline: float,
                    mission_type: int = _MISSION_TYPE):
        """MISSION_COUNT -> (MISSION_REQUEST_INT -> MISSION_ITEM_INT)* -> MISSION_ACK, cancelled
        at `deadline` (time.monotonic())."""
        ts, tc = self._targets()
        mav = self._conn.mav

        def send_count():
            self._send(mav.mission_count_send, ts, tc, len(wire), mission_type)

        def send_item(item: WireItem):
            self._send(mav.mission_item_int_send, ts, tc, item.seq, item.frame, item.command,
                       0, item.autocontinue, item.param1, item.param2, item.param3,
                       item.param4, item.x, item.y, item.z, mission_type)

        resend = send_count
        resend()
        requested: set[int] = set()
        tries = 1
        progressed = time.monotonic()
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._send(mav.mission_ack_send, ts, tc, _mav.MAV_MISSION_OPERATION_CANCELLED,
                           mission_type)
                return (BridgeCode.TIMEOUT,
                        f'upload cancelled at its time limit with {len(requested)} of '
                        f'{len(wire)} items taken; the vehicle was told to drop them '
                        '(MISSION_ACK OPERATION_CANCELLED), but some autopilots keep what they '
                        'took: read the mission back or clear it before flying', None,
                        len(requested))
            msg = self._wait_reply(('MISSION_REQUEST_INT', 'MISSION_REQUEST', 'MISSION_ACK'),
                                   min(self.config.item_timeout_s, remaining),
                                   mission_type=mission_type)
            if msg is None:
                if time.monotonic() >= deadline:
                    continue
                stalled = time.monotonic() - progressed > self._stall_s()
                if stalled or self.state == LinkState.LOST:
                    waiting_for = (f'request for item {max(requested) + 1}' if requested
                                   else 'reply to MISSION_COUNT')
                    if len(requested) == len(wire):
                        waiting_for = 'MISSION_ACK'
                    code, message = self._no_reply(waiting_for, tries)
                    return code, message, None, len(requested)
                tries += 1
                resend()
                continue
            progressed = time.monotonic()
            if msg.get_type() == 'MISSION_ACK':
                if msg.type != _mav.MAV_MISSION_ACCEPTED:
                    return (BridgeCode.VEHICLE_REJECTED,
                            f'vehicle rejected the mission: {_mission_result_name(msg.type)}',
                            msg.type, len(requested))
                if len(requested) < len(wire):
                    return (BridgeCode.VEHICLE_REJECTED,
                            f'vehicle ACKed after requesting {len(requested)} of {len(wire)} '
                            'items', msg.type, len(requested))
                return BridgeCode.SUCCESS, '', msg.type, len(requested)
            if not 0 <= msg.seq < len(wire):
                return (BridgeCode.VEHICLE_REJECTED,
                        f'vehicle requested item {msg.seq} of a {len(wire)}-item mission',
                        None, len(requested))
            item = wire[msg.seq]
            send_item(item)
            requested.add(msg.seq)
            if on_item_sent is not None:
                on_item_sent(msg.seq, len(wire))
            resend = (lambda it=item: send_item(it))
            tries = 1

    def download(self, *, timeout_s: float = 0.0) -> DownloadResult:
        """Read the vehicle's mission (MISSION_REQUEST_LIST) as MISSION_ITEM_INT items.

        timeout_s > 0: a download not done by then is cancelled and answered TIMEOUT.
        """
        started = time.monotonic()
        with self._operation() as not_ready:
            if not_ready is not None:
                return DownloadResult(*not_ready)
            return self._download(started + timeout_s if timeout_s > 0 else math.inf)

    def _download(self, deadline: float = math.inf,
                  mission_type: int = _MISSION_TYPE) -> DownloadResult:
        """MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT for each item in
        order, each request retried; SUCCESS only when one pass read every item.

        A pass that fails (a count or an item still does not come, or the vehicle ends it with
        an error) is cancelled (MISSION_ACK OPERATION_CANCELLED) and the download starts again,
        at most `retries` times and not past `deadline`: the vehicle may have ended its side or
        be stuck in it (MAVSDK ends it ~1.5 s after the last request and ignores list requests
        until then, or until cancelled). Every pass asks from seq 0 again, as some vehicles
        (MAVSDK) answer requests in order only.
        """
        ts, tc = self._targets()
        passes = self.config.retries + 1
        for attempt in range(1, passes + 1):
            result = self._download_pass(deadline, mission_type)
            if result.ok:
                self._send(self._conn.mav.mission_ack_send, ts, tc, _mav.MAV_MISSION_ACCEPTED,
                           mission_type)
                if attempt > 1:
                    return replace(result, message=f'{result.message} ({attempt} passes)')
                return result
            self._send(self._conn.mav.mission_ack_send, ts, tc,
                       _mav.MAV_MISSION_OPERATION_CANCELLED, mission_type)
            if self.state == LinkState.LOST or self._stop.is_set():
                return result
            if time.monotonic() >= deadline:
                return DownloadResult(BridgeCode.TIMEOUT, 'download cancelled at its time limit '
                                      f'after {attempt} passes, the last: {result.message}')
        return replace(result, message=f'{result.message}, in each of {passes} passes')

    def _download_pass(self, deadline: float, mission_type: int) -> DownloadResult:
        ts, tc = self._targets()
        mav = self._conn.mav
        count_msg = self._request(lambda: self._send(mav.mission_request_list_send, ts, tc,
                                                     mission_type), ('MISSION_COUNT',),
                                  deadline=deadline, mission_type=mission_type)
        if count_msg is None:
            return DownloadResult(*self._no_reply('MISSION_COUNT', self.config.retries + 1))
        items = []
        for seq in range(count_msg.count):
            # an ACCEPTED ack here is a late or repeated one of the upload, not an answer
            msg = self._request(
                lambda s=seq: self._send(mav.mission_request_int_send, ts, tc, s, mission_type),
                ('MISSION_ITEM_INT', 'MISSION_ACK'),
                accept=lambda m, s=seq: m.seq == s if m.get_type() == 'MISSION_ITEM_INT'
                else m.type != _mav.MAV_MISSION_ACCEPTED, deadline=deadline,
                mission_type=mission_type)
            if msg is None:
                return DownloadResult(*self._no_reply(f'item {seq}', self.config.retries + 1))
            if msg.get_type() == 'MISSION_ACK':
                return DownloadResult(BridgeCode.VEHICLE_REJECTED,
                                      f'vehicle ended the download at item {seq}: '
                                      f'{_mission_result_name(msg.type)}')
            items.append(WireItem(msg.seq, msg.frame, msg.command, msg.autocontinue,
                                  msg.param1, msg.param2, msg.param3, msg.param4,
                                  msg.x, msg.y, msg.z))
        return DownloadResult(BridgeCode.SUCCESS, f'{len(items)} items', tuple(items))

    def _request(self, send: Callable[[], None], kinds: tuple[str, ...], accept=None,
                 deadline: float = math.inf, mission_type: int = _MISSION_TYPE):
        for _ in range(self.config.retries + 1):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            send()
            msg = self._wait_reply(kinds, min(self.config.item_timeout_s, remaining), accept,
                                   mission_type)
            if msg is not None or self.state == LinkState.LOST:
                return msg
        return None

    def clear(self) -> CommandResult:
        """MISSION_CLEAR_ALL; SUCCESS when the vehicle ACKs ACCEPTED."""
        with self._operation() as not_ready:
            if not_ready is not None:
                return CommandResult(*not_ready)
            ts, tc = self._targets()
            msg = self._request(lambda: self._send(self._conn.mav.mission_clear_all_send, ts, tc,
                                                   _MISSION_TYPE), ('MISSION_ACK',))
            if msg is None:
                return CommandResult(*self._no_reply('MISSION_ACK', self.config.retries + 1))
            if msg.type != _mav.MAV_MISSION_ACCEPTED:
                return CommandResult(BridgeCode.VEHICLE_REJECTED,
                                     f'clear rejected: {_mission_result_name(msg.type)}', msg.type)
            self._total = 0
            self._last_current = None
            return CommandResult(BridgeCode.SUCCESS, 'mission cleared', msg.type)

    def set_current(self, seq: int) -> CommandResult:
        """Make vehicle item `seq` current (MISSION_SET_CURRENT, confirmed by MISSION_CURRENT).

        `seq` is the vehicle's number: with the ArduPilot convention Mission.items[i] is i + 1.
        """
        if seq < 0:
            return CommandResult(BridgeCode.INVALID_INPUT, f'seq must be >= 0, got {seq}')
        with self._operation() as not_ready:
            if not_ready is not None:
                return CommandResult(*not_ready)
            ts, tc = self._targets()
            msg = self._request(
                lambda: self._send(self._conn.mav.mission_set_current_send, ts, tc, seq),
                ('MISSION_CURRENT',), accept=lambda m: m.seq == seq)
            if msg is None:
                return CommandResult(*self._no_reply(f'MISSION_CURRENT {seq}',
                                                     self.config.retries + 1))
            return CommandResult(BridgeCode.SUCCESS, f'current item is {seq}')

    def _command(self, command: int, params: tuple, what: str) -> CommandResult:
        ts, tc = self._targets()
        for confirmation in range(self.config.retries + 1):
            self._send(self._conn.mav.command_long_send, ts, tc, command, confirmation,
                       *params)
            deadline = time.monotonic() + self.config.command_timeout_s
            while True:
                msg = self._wait_reply(('COMMAND_ACK',), deadline - time.monotonic(),
                                       accept=lambda m: m.command == command)
                if msg is None:
                    break
                if msg.result == _mav.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + self.config.command_timeout_s
                    continue
                if msg.result != _mav.MAV_RESULT_ACCEPTED:
                    return CommandResult(BridgeCode.VEHICLE_REJECTED,
                                         f'{what} rejected: {_command_result_name(msg.result)}',
                                         msg.result)
                return CommandResult(BridgeCode.SUCCESS, f'{what} accepted', msg.result)
            if self.state == LinkState.LOST:
                break
        return CommandResult(*self._no_reply(f'COMMAND_ACK for {what}',
                                             self.config.retries + 1))

    def start(self, *, arm: bool = True, set_mode: bool = True,
              mission_start: bool = True) -> CommandResult:
        """Arm, switch to the mission mode (ArduPilot AUTO / PX4 AUTO.MISSION) and send
        MAV_CMD_MISSION_START, in that order, each step confirmed by COMMAND_ACK.

        Separate from upload on purpose. The first step that fails is reported by name.
        """
        with self._operation() as not_ready:
            if not_ready is not None:
                return CommandResult(*not_ready)
            mismatch = self._firmware_mismatch()
            if mismatch is not None:
                return CommandResult(*mismatch)
            if self.config.convention == 'ardupilot' and set_mode:
                try:
                    auto = ardupilot_auto_mode(self._vehicle_type)
                except BridgeError as exc:
                    return CommandResult(exc.code, f'mission mode: {exc.message}')
                mode = (float(_mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(auto), 0.0)
            else:
                mode = (float(_mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        *(float(m) for m in _PX4_AUTO_MISSION))
            steps = []
            if arm:
                steps.append((_mav.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0), 'arm'))
            if set_mode:
                steps.append((_mav.MAV_CMD_DO_SET_MODE, (*mode, 0, 0, 0, 0), 'mission mode'))
            if mission_start:
                steps.append((_mav.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0),
                              'mission start'))
            done = []
            for command, params, what in steps:
                result = self._command(command, params, what)
                if not result.ok:
                    return result
                done.append(what)
            return CommandResult(BridgeCode.SUCCESS, 'started: ' + ', '.join(done) if done
                                 else 'nothing requested')


def _ack_name(ack: int | None) -> str:
    return '' if ack is None else _mission_result_name(ack)
