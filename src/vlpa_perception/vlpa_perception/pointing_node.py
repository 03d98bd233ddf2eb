"""The pointing node: `point_objects` and `parse_instruction` services, mission_request -> scene.

Thin adapter over the pure perception core (instruction parser, pointing backends, windows of an
area, obstacle regions). The backend, and the LLM instruction parser where one is chosen, load
once, in the background; until they are ready their requests are answered with NOT_READY, and
after a failed load with BACKEND_FAILURE. An image is pointed at in windows (one for a tile),
window by window, the requests in flight taking turns (vlpa_perception.scheduler), each
window's end told on `scene/progress`. No request can take the node down: failures become error
codes.
"""
import functools
import math
import threading

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from vlpa_interfaces.msg import MissionOptions, MissionRequest, Scene, StageProgress
from vlpa_interfaces.srv import ParseInstruction, PointObjects
from vlpa_planning.conversions import (default_home_pixel, error, georef_from_msg,
                                       georef_to_msg, pointed_object)
from vlpa_planning.errors import PlanningError
from vlpa_planning.ros_common import LATCHED, PROGRESS, PipelineSubscription, spin

from vlpa_perception.area import ArraySource, merge_windows, window_tasks
from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.image_roots import EVERYWHERE, confine_image_path
from vlpa_perception.instruction import parse_instruction
from vlpa_perception.labels import AREA_LABELS
from vlpa_perception.llm_instruction import make_instruction_parser
from vlpa_perception.pointing import make_backend, validate_image
from vlpa_perception.raster import GEOREF_SOURCES, MAX_AREA_PX, open_image, resolve_georef
from vlpa_perception.regions import RegionParams
from vlpa_perception.ros_image import image_from_msg
from vlpa_perception.scheduler import Dropped, FairScheduler, Job


_PARAMS = (
    ('backend', 'classical', 'Pointing backend: classical (no weights), molmo, qwen_vl, '
     'grounding_dino, owlv2 or remote'),
    ('model', '', 'Model folder or hub id of a transformers backend (empty: the backend default)'),
    ('device', 'cpu', 'torch device of a transformers backend (cpu, cuda, cuda:1)'),
    ('dtype', 'float32', 'torch dtype of a transformers backend (float32, bfloat16, float16)'),
    ('load_in_4bit', False, 'Quantise a transformers backend to 4-bit NF4 (bitsandbytes)'),
    ('allow_download', False, 'Let a transformers backend download weights from the hub'),
    ('trust_remote_code', False, 'Run the checkpoint\'s own code (Molmo-7B-O v1 needs it)'),
    ('remote_url', '', 'Base URL of the OpenAI-compatible endpoint of the remote backend'),
    ('remote_reply_format', 'molmo', 'What the remote model answers: molmo, qwen2.5 or qwen3'),
    ('instruction_parser', 'rules', 'Instruction parser: rules (offline, no weights), llm (a '
     'local transformers causal LM; loading parameters as the backend\'s) or remote_llm (a chat '
     'model on the OpenAI-compatible endpoint remote_url)'),
    ('instruction_model', '', 'llm: model folder or hub id of the causal LM; remote_llm: the '
     'served model name (empty: the model parameter)'),
    ('detector_threshold', -1.0, 'Box score threshold of grounding_dino and owlv2, in [0, 1); '
     'negative: the backend default'),
    ('default_altitude_m', 100.0, 'Cruise altitude above home when the instruction gives none, m'),
    ('orbit_radius_m', 30.0, 'Orbit radius for "fly around" when the instruction gives none, m'),
    ('obstacle_radius_px', 28.0, 'Obstacle disc radius where no region can be grown, pixels'),
    ('image_roots', EVERYWHERE, 'Folders image_path may name (real paths); default /: any'),
    ('window_px', 0, 'Side of the windows an image is pointed at in, pixels of the image (an '
     'image no larger is one window; at least 64); 0: what the backend sees well (classical: '
     '1.5 km)'),
    ('window_overlap_px', -1, 'Overlap of neighbouring windows, pixels; an object on a seam '
     'is seen whole where it reaches less than half of it from its point; at most half a '
     'window; -1: the backend\'s'),
    ('window_workers', 1, 'Windows pointed at at once, of one request or of several (more for '
     'a remote inference server that serves requests in parallel, or a local VLM on a GPU that '
     'batches them)'),
    ('batch_size', 8, 'Prompts a local VLM (qwen_vl, molmo) generates in one batch: one per '
     'label of each window in flight (window_workers), at most this many'),
    ('max_area_px', MAX_AREA_PX, 'Largest GeoTIFF, in pixels, a request may name; larger '
     'ones are refused (BAD_IMAGE). JPEG, PNG: at most 8192 px a side'),
)


def _backend_params(node: Node) -> dict:
    get = node.get_parameter
    name = get('backend').value
    if name == 'classical':
        return {}
    if name == 'remote':
        return {'base_url': get('remote_url').value, 'model': get('model').value,
                'reply_format': get('remote_reply_format').value}
    params = {'model_path': get('model').value, 'device': get('device').value,
              'dtype': get('dtype').value, 'load_in_4bit': get('load_in_4bit').value,
              'allow_download': get('allow_download').value,
              'trust_remote_code': get('trust_remote_code').value}
    if name in ('grounding_dino', 'owlv2') and get('detector_threshold').value >= 0.0:
        params['threshold'] = get('detector_threshold').value
    if name in ('qwen_vl', 'molmo'):
        params['batch_size'] = get('batch_size').value
    return params


def _parser_params(node: Node) -> dict:
    get = node.get_parameter
    if get('instruction_parser').value == 'remote_llm':
        return {'base_url': get('remote_url').value,
                'model': get('instruction_model').value or get('model').value}
    return {'model_path': get('instruction_model').value, 'device': get('device').value,
            'dtype': get('dtype').value, 'load_in_4bit': get('load_in_4bit').value,
            'allow_download': get('allow_download').value,
            'trust_remote_code': get('trust_remote_code').value}


def _options_msg(spec) -> MissionOptions:
    frame = MissionOptions.ALTITUDE_AMSL if spec.altitude_frame == 'amsl' else \
        MissionOptions.ALTITUDE_RELATIVE
    return MissionOptions(
        altitude_m=float(spec.altitude_m), altitude_frame=frame,
        takeoff_altitude_m=float(spec.takeoff_altitude_m or 0.0), fly_around=spec.fly_around,
        orbit_radius_m=float(spec.orbit_radius_m), orbit_turns=1.0,
        return_home=spec.return_home, land=spec.land,
        land_at_last_target=spec.land_at_last_target, max_flight_m=float(spec.max_flight_m))


class _Loading:
    """A backend or parser built and loaded once, in a background thread. `get()` gives it when
    ready; before, NOT_READY; after a failed load, BACKEND_FAILURE with the cause."""

    def __init__(self, what: str, kind: str, logger, make):
        self.what = what
        self.kind = kind
        self._value = None
        self._error = None
        threading.Thread(target=self._load, args=(logger, make), daemon=True).start()

    def _load(self, logger, make) -> None:
        try:
            value = make()
            value.load()
            self._value = value
            logger.info(f'{self.what} "{self.kind}" ready')
        except Exception as exc:  # any failure must leave an answer, not "still loading"
            self._error = exc if isinstance(exc, PerceptionError) else PerceptionError(
                PerceptionCode.BACKEND_FAILURE, f'{type(exc).__name__}: {exc}')
            logger.error(f'{self.what} "{self.kind}" failed to load: {self._error.message}')

    def get(self):
        if self._value is not None:
            return self._value
        if self._error is not None:
            raise PerceptionError(PerceptionCode.BACKEND_FAILURE,
                                  f'{self.what} failed to load: {self._error.message}')
        raise PerceptionError(PerceptionCode.NOT_READY, f'{self.what} is still loading')


NO_IMAGERY = 'no imagery'   # the obstacle label of an image's areas without data

# Used once, when the backend and parser load: read-only, since changing them would not reload;
# image_roots too, so that no DDS peer can widen what the node reads.
_READ_AT_START = {'backend', 'model', 'device', 'dtype', 'load_in_4bit', 'allow_download',
                  'trust_remote_code', 'remote_url', 'remote_reply_format', 'detector_threshold',
                  'instruction_parser', 'instruction_model', 'image_roots', 'window_workers',
                  'batch_size'}
_RANGES = {'window_workers': IntegerRange(from_value=1, to_value=64),
           'batch_size': IntegerRange(from_value=1, to_value=256),
           'window_px': IntegerRange(from_value=0, to_value=1 << 16),
           'window_overlap_px': IntegerRange(from_value=-1, to_value=1 << 12)}
MIN_WINDOW_PX = 64


class PointingNode(Node):

    def __init__(self):
        super().__init__('pointing')
        for name, default, description in _PARAMS:
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=name in _READ_AT_START,
                integer_range=[_RANGES[name]] if name in _RANGES else []))
        self._scheduler = FairScheduler(self.get_parameter('window_workers').value, 'pointing')
        # the input before the output: a client that sees it and publishes is live input
        self._input = PipelineSubscription(self, MissionRequest, 'mission_request',
                                           self._on_request,
                                           callback_group=MutuallyExclusiveCallbackGroup())
        self._scene_pub = self.create_publisher(Scene, 'scene', LATCHED)
        self._progress_pub = self.create_publisher(StageProgress, 'scene/progress', PROGRESS)
        self.create_service(PointObjects, 'point_objects', self._on_point,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(ParseInstruction, 'parse_instruction', self._on_parse,
                            callback_group=ReentrantCallbackGroup())
        backend = self.get_parameter('backend').value
        self._backend = _Loading('pointing backend', backend, self.get_logger(),
                                 lambda: make_backend(backend, **_backend_params(self)))
        parser = self.get_parameter('instruction_parser').value
        self._parser = None if parser == 'rules' else _Loading(
            'instruction parser', parser, self.get_logger(),
            lambda: make_instruction_parser(parser, **_parser_params(self)))

    def _parse(self, text: str):
        defaults = {'default_altitude_m': self.get_parameter('default_altitude_m').value,
                    'default_orbit_radius_m': self.get_parameter('orbit_radius_m').value}
        if self._parser is None:
            return parse_instruction(text, **defaults)
        return self._parser.get().parse(text, **defaults)

    def _on_parse(self, request, response):
        try:
            spec = self._parse(request.instruction)
            response.targets, response.obstacles = spec.targets, spec.obstacles
            response.options = _options_msg(spec)
            response.recognised = spec.recognised
            response.error = error()
        except PerceptionError as exc:
            response.error = error(exc.code, exc.message)
        except Exception as exc:  # a request must not take the node down
            response.error = self._unexpected('parse_instruction', exc)
        return response

    def _image(self, request):
        """The image as a source of windows, its geo-reference (None when neither the request
        nor the file gives one), notes on the file and its areas without data (raster.NoData).
        The file's own geo-reference wins; a request's georef that contradicts it is
        INVALID_INPUT."""
        given = georef_from_msg(request.georef) if request.georef.width_px else None
        if request.image.width or request.image.height or request.image.data:
            source, info = ArraySource(validate_image(image_from_msg(request.image))), None
        elif request.image_path:
            source, info = open_image(
                confine_image_path(request.image_path, self.get_parameter('image_roots').value),
                self.get_parameter('max_area_px').value)
        else:
            raise PerceptionError(PerceptionCode.BAD_IMAGE, 'neither an image nor a path given')
        if given is not None:
            self._check_size(source, given)
        if info is None:
            return source, given, [], ()
        return source, resolve_georef(given, info), list(info.notes), info.no_data

    @staticmethod
    def _check_size(source, georef) -> None:
        if (source.height, source.width) != (georef.height_px, georef.width_px):
            raise PerceptionError(
                PerceptionCode.BAD_IMAGE,
                f'the image is {source.width}x{source.height} px but the geo-reference says '
                f'{georef.width_px}x{georef.height_px}')

    def _window_tasks(self, source, labels, georef, notes: list[str], region_labels):
        """One task per window of `source`: the objects of `labels` the backend finds there
        (area.point_window). What the backend could not use is appended to `notes`."""
        backend = self._backend.get()
        metres_per_px = None if georef is None else \
            math.sqrt(math.prod(georef.metres_per_pixel()))
        window_px, overlap_px = backend.windowing(metres_per_px)
        window_px = max(self.get_parameter('window_px').value or window_px, MIN_WINDOW_PX)
        overlap = self.get_parameter('window_overlap_px').value
        overlap_px = min(overlap if overlap >= 0 else overlap_px, window_px // 2)
        params = RegionParams(
            fallback_radius_px=int(round(self.get_parameter('obstacle_radius_px').value)))
        try:
            return window_tasks(backend, source, labels, region_labels, metres_per_px, notes,
                                window_px, overlap_px, params)
        except ValueError as exc:
            raise PerceptionError(PerceptionCode.INVALID_INPUT, str(exc)) from exc

    @staticmethod
    def _messages(per_window, region_labels, georef):
        return [pointed_object(o.label, o.x, o.y, georef, o.score,
                               None if o.region is None else o.region.tolist())
                for o in merge_windows(per_window, region_labels)]

    def _report(self, mission_id: str, done: int, total: int) -> None:
        msg = StageProgress(mission_id=mission_id, stage='perception', done=done, total=total,
                            message=f'window {done} of {total} pointed at')
        msg.header.stamp = self.get_clock().now().to_msg()
        self._progress_pub.publish(msg)

    def _on_point(self, request, response):
        finished = threading.Event()
        state = {}

        def prepare():
            source, georef, notes, _no_data = self._image(request)
            state.update(georef=georef, notes=notes)
            return self._window_tasks(source, list(request.labels), georef, notes,
                                      AREA_LABELS)

        def done(objects, exc):
            state.update(objects=objects, exc=exc)
            finished.set()

        self._scheduler.submit(Job(
            prepare, lambda per_window: self._messages(per_window, AREA_LABELS,
                                                       state['georef']), done))
        finished.wait()
        exc = state['exc']
        if exc is None:
            response.objects = state['objects']
            response.warnings = state['notes']
            response.error = error()
        elif isinstance(exc, (PerceptionError, PlanningError)):
            response.error = error(exc.code, exc.message)
        else:  # a request must not take the node down
            response.error = self._unexpected('point_objects', exc)
        return response

    def _unexpected(self, what: str, exc: Exception):
        self.get_logger().error(f'{what}: unexpected {type(exc).__name__}: {exc}')
        return error(PerceptionCode.UNKNOWN, f'{what}: {type(exc).__name__}: {exc}')

    def _on_request(self, request: MissionRequest) -> None:
        scene = Scene(mission_id=request.mission_id, instruction=request.instruction,
                      georef=request.georef, output_dir=request.output_dir)
        scene.header.frame_id = 'map'
        scene.header.stamp = self.get_clock().now().to_msg()
        state = {}

        def prepare():
            source, *found = self._prepare_scene(scene, request)
            state.update(zip(('georef', 'notes', 'no_data', 'spec'), found))
            return self._window_tasks(source, state['spec'].targets + state['spec'].obstacles,
                                      state['georef'], state['notes'],
                                      self._region_labels(state['spec']))

        def finish(per_window):
            self._fill_scene(scene, request, per_window, **state)

        self._scheduler.submit(Job(
            prepare, finish, lambda _, exc: self._publish_scene(scene, exc),
            progress=functools.partial(self._report, request.mission_id),
            alive=lambda: self._input.in_flight(request.mission_id)))

    @staticmethod
    def _region_labels(spec) -> frozenset[str]:
        return frozenset(spec.obstacles) | AREA_LABELS

    def _publish_scene(self, scene: Scene, exc: BaseException | None) -> None:
        mission = f'mission {scene.mission_id}'
        if isinstance(exc, Dropped):
            self.get_logger().info(f'{mission}: not pointed at any longer: it has ended')
            return
        if exc is None:
            scene.error = error()
            self.get_logger().info(f'{mission}: {len(scene.targets)} targets, '
                                   f'{len(scene.obstacles)} obstacles')
        elif isinstance(exc, (PerceptionError, PlanningError)):
            scene.error = error(exc.code, exc.message)
            self.get_logger().warning(f'{mission}: {scene.error.name}: {exc.message}')
        else:  # a request must not take the node down
            scene.error = self._unexpected(mission, exc)
        self._scene_pub.publish(scene)

    def _prepare_scene(self, scene: Scene, request: MissionRequest):
        """What the instruction says and the image, before any window is read."""
        spec = self._parse(request.instruction)
        scene.understood = spec.recognised
        if spec.ignored:
            scene.warnings.append(f'words not understood: {", ".join(spec.ignored)}')
        scene.options = request.options if request.override_options else _options_msg(spec)
        if request.max_flight_m != 0:  # a bad one (< 0, NaN) reaches the tsp node, which says so
            scene.options.max_flight_m = request.max_flight_m
        source, georef, notes, no_data = self._image(request)
        if georef is None:
            raise PerceptionError(
                PerceptionCode.INVALID_INPUT,
                "no geo-reference: the request's georef is empty and "
                + (f'{request.image_path} has none of its own ({GEOREF_SOURCES})'
                   if request.image_path else 'an image message carries none')
                + ': give georef (the corners) or a georeferenced image')
        scene.georef = georef_to_msg(georef)
        return source, georef, notes, no_data, spec

    def _fill_scene(self, scene: Scene, request: MissionRequest, per_window, georef, notes,
                    no_data, spec) -> None:
        objects = self._messages(per_window, self._region_labels(spec), georef)
        scene.warnings.extend(notes)
        scene.targets = [o for o in objects if o.label in spec.targets]
        scene.obstacles = [o for o in objects if o.label in spec.obstacles] + [
            pointed_object(NO_IMAGERY, *area.inside, georef, 1.0, area.outline.tolist())
            for area in no_data]   # unknown ground is no-fly, not free space
        if not scene.targets:
            raise PerceptionError(PerceptionCode.NO_TARGETS_FOUND,
                                  f'no {", ".join(spec.targets)} found in the image')
        if request.has_home:
            home_lat, home_lon = request.home_lat, request.home_lon
        else:
            home_lat, home_lon = georef.pixel_to_latlon(*default_home_pixel(georef))
        scene.home.latitude, scene.home.longitude = home_lat, home_lon
        scene.home.altitude = request.home_alt_amsl_m if request.has_home_alt else math.nan
        scene.home.header = scene.header


def main(args=None):
    spin(PointingNode, args, threads=3)


if __name__ == '__main__':
    main()
