"""Property-based fuzzing of what the nodes take from strangers: instruction text, image bytes,
geo-references, target and home positions. Every input either works or raises the module's
own error with a code; nothing else may escape (a node would answer UNKNOWN)."""
import math

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from vlpa_perception.errors import PerceptionError
from vlpa_perception.instruction import parse_instruction
from vlpa_perception.pointing.image import decode_image
from vlpa_planning.errors import PlanningError
from vlpa_planning.geo import GeoReference
from vlpa_planning.grid import ObstacleGrid
from vlpa_planning.planner import order_targets, refine_route

WORDS = st.sampled_from([
    'fly', 'over', 'around', 'every', 'each', 'building', 'house', 'barn', 'lake', 'water',
    'avoid', 'at', 'm', 'ft', 'metres', 'return', 'home', 'land', 'there', 'not', "don't",
    'minus', '-', '100', '0', '1e9', 'nan', 'inf', '-50', '.', ',', 'height', 'AMSL', 'radius',
    'take-off', 'below', 'the', 'ground', 'здание', '建筑', '\u2212', '\x00', ''])
NUMBERS = st.floats(allow_nan=True, allow_infinity=True, width=64)
FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.one_of(st.text(max_size=300), st.lists(WORDS, max_size=40).map(' '.join)))
def test_the_instruction_parser_answers_every_text_with_a_spec_or_its_error(text):
    try:
        spec = parse_instruction(text)
    except PerceptionError as exc:
        assert exc.message
        return
    assert spec.targets
    assert math.isfinite(spec.altitude_m) and spec.altitude_m > 0


@FAST
@given(st.binary(max_size=2000))
def test_image_bytes_decode_or_are_bad_image(data):
    try:
        image = decode_image(data)
    except PerceptionError as exc:
        assert exc.message
        return
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8


@FAST
@given(NUMBERS, NUMBERS, NUMBERS, NUMBERS, st.integers(-5, 5000), st.integers(-5, 5000))
def test_a_geo_reference_round_trips_or_is_refused(nw_lat, nw_lon, se_lat, se_lon, width,
                                                   height):
    try:
        georef = GeoReference(nw_lat, nw_lon, se_lat, se_lon, width, height)
    except PlanningError as exc:
        assert exc.message
        return
    for x, y in ((0.0, 0.0), (width / 3.0, height / 7.0), (float(width), float(height))):
        lat, lon = georef.pixel_to_latlon(x, y)
        back = georef.latlon_to_pixel(lat, lon)
        assert math.isclose(back[0], x, abs_tol=1e-6 * max(1.0, width))
        assert math.isclose(back[1], y, abs_tol=1e-6 * max(1.0, height))


GRID = ObstacleGrid.from_obstacles(256, 256, 8.0, discs=[(128.0, 128.0, 30.0)])
POINT = st.tuples(st.one_of(NUMBERS, st.floats(-50, 300)), st.one_of(NUMBERS, st.floats(-50, 300)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(POINT, st.lists(POINT, max_size=12), st.booleans())
def test_planning_any_positions_gives_a_route_or_a_code(home, targets, closed):
    try:
        ordered = order_targets(home, targets, GRID, closed=closed, time_budget_s=0.01)
    except PlanningError as exc:
        assert exc.message
        return
    if ordered.code != 0:
        assert ordered.message
        return
    assert sorted(ordered.order) == list(range(len(targets)))
    stops = [ordered.targets_px[i] for i in ordered.order]
    refined = refine_route(home, stops, GRID, closed=closed)
    assert refined.code == 0 or refined.message
