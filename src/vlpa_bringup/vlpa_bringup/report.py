"""What a planned mission leaves beside its files: `route.png` and `summary.json`."""
import json
import math

import cv2
import numpy as np
from nav_msgs.msg import Path
from vlpa_bridge.qgc_files import atomic_write
from vlpa_perception.errors import PerceptionError
from vlpa_perception.raster import read_overview
from vlpa_perception.ros_image import image_from_msg
from vlpa_planning.conversions import (georef_from_msg, orbit_radii, path_to_pixels,
                                       region_of, sortie_path, sortie_ranges)

SCALE = 2  # a tile is drawn at twice its size, so labels stay readable
MAX_PICTURE_PX = 4096  # an area's picture: at most this a side, drawn from a shrunk read
_HOME = (60, 200, 60)
_TARGET = (0, 215, 255)
_OBSTACLE = (60, 60, 230)
_ORDERED = (200, 200, 200)
_REFINED = (255, 80, 230)
# Sortie k's path (BGR), cycling: the first is the single flight's colour.
_SORTIES = (_REFINED, (255, 200, 0), (0, 140, 255), (80, 220, 80), (255, 90, 60),
            (0, 230, 230), (180, 120, 255), (40, 40, 255))
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_ROW = 24


def _tile(goal) -> np.ndarray:
    """The goal's image, shrunk to at most MAX_PICTURE_PX a side (a file as it is read)."""
    if goal.image_path:
        try:
            rgb = read_overview(goal.image_path, MAX_PICTURE_PX)
        except PerceptionError as exc:
            raise ValueError(exc.message) from exc
    else:
        rgb = image_from_msg(goal.image)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


def picture_scale(width_px: int, height_px: int) -> float:
    """Picture pixels per image pixel: SCALE for a tile, less for an area."""
    return min(float(SCALE), MAX_PICTURE_PX / max(width_px, height_px))


def _pt(x: float, y: float, scale: float) -> tuple[int, int]:
    return int(round(x * scale)), int(round(y * scale))


def _label(img, text, org, scale=0.6, color=(255, 255, 255)):
    cv2.putText(img, text, org, _FONT, scale, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, scale, color, 1, cv2.LINE_AA)


def _scale_bar(metres_per_px: float, tile_width_px: int, scale: float) -> tuple[str, int]:
    """A round length near a fifth of the tile's width: its label and its length in pixels."""
    target = 0.2 * tile_width_px * metres_per_px
    bar_m = 10 ** math.floor(math.log10(target))
    bar_m *= 5 if target / bar_m >= 5 else 2 if target / bar_m >= 2 else 1
    return f'{bar_m:.0f} m', int(round(bar_m / metres_per_px * scale))


def _legend_rows(fly_around: bool, sortie_lengths_m=()):
    if len(sortie_lengths_m) > 1:
        rows = [(_SORTIES[k % len(_SORTIES)], 3, f'sortie {k + 1}: {length / 1000.0:.3f} km')
                for k, length in enumerate(sortie_lengths_m)]
    else:
        rows = [(_REFINED, 3, 'flight path (A*)')]
    rows += [(_ORDERED, 1, 'TSP order (straight)'), (_OBSTACLE, 2, 'obstacle'),
             (_TARGET, -1, 'target, visit order')]
    if fly_around:
        rows.append((_TARGET, 1, 'orbit'))
    return rows


def _band_below(width: int, metres_per_px: float, tile_width_px: int, scale: float,
                fly_around: bool, sortie_lengths_m=()) -> np.ndarray:
    """The strip under the tile: scale bar, then the legend, wrapped to the width."""
    bar_text, bar_px = _scale_bar(metres_per_px, tile_width_px, scale)
    places, line = [], 0
    x = 20 + bar_px + 8 + cv2.getTextSize(bar_text, _FONT, 0.55, 1)[0][0] + 30
    for color, thickness, text in _legend_rows(fly_around, sortie_lengths_m):
        item = 40 + cv2.getTextSize(text, _FONT, 0.5, 1)[0][0] + 24
        if x + item > width and x > 20:
            x, line = 20, line + 1
        places.append((x, line, color, thickness, text))
        x += item
    band = np.zeros((_ROW * (line + 1) + 16, width, 3), np.uint8)
    cv2.line(band, (20, 20), (20 + bar_px, 20), (255, 255, 255), 3)
    for end_x in (20, 20 + bar_px):
        cv2.line(band, (end_x, 12), (end_x, 24), (255, 255, 255), 2)
    _label(band, bar_text, (20 + bar_px + 8, 25), 0.55)
    for x, line, color, thickness, text in places:
        y = 25 + _ROW * line
        if thickness < 0:
            cv2.circle(band, (x + 15, y - 5), 7, color, -1, cv2.LINE_AA)
        else:
            cv2.line(band, (x, y - 5), (x + 30, y - 5), color, thickness, cv2.LINE_AA)
        _label(band, text, (x + 40, y), 0.5)
    return band


def draw_route(tile_bgr: np.ndarray, scene, ordered, refined) -> np.ndarray:
    """The tile (or a shrunk copy of it) with obstacles, the TSP order, the A* path (each
    sortie in its own colour), home and numbered targets, at `picture_scale`; the title above
    it and the scale bar and legend below, so they hide nothing."""
    georef = georef_from_msg(refined.georef)
    home = (refined.home.latitude, refined.home.longitude)
    scale = picture_scale(georef.width_px, georef.height_px)
    size = (int(round(georef.width_px * scale)), int(round(georef.height_px * scale)))
    img = cv2.resize(tile_bgr, size, interpolation=cv2.INTER_CUBIC
                     if size[0] > tile_bgr.shape[1] else cv2.INTER_AREA)
    shade = img.copy()
    for obstacle in scene.obstacles:
        region = region_of(obstacle)
        if len(region) >= 3:
            poly = np.array([_pt(x, y, scale) for x, y in region], np.int32)
            cv2.fillPoly(shade, [poly], _OBSTACLE)
            cv2.polylines(img, [poly], True, _OBSTACLE, 2, cv2.LINE_AA)
        else:
            cv2.drawMarker(img, _pt(obstacle.x, obstacle.y, scale), _OBSTACLE,
                           cv2.MARKER_TILTED_CROSS, 18, 3)
    img = cv2.addWeighted(shade, 0.35, img, 0.65, 0)
    flights = [Path(poses=sortie_path(refined, k)[0]) for k in range(len(sortie_ranges(refined)))]
    for path, color, width in [(ordered.path, _ORDERED, 1)] + [
            (flight, _SORTIES[k % len(_SORTIES)], 3) for k, flight in enumerate(flights)]:
        pixels = path_to_pixels(path, georef, home)
        if len(pixels) >= 2:
            cv2.polylines(img, [np.array([_pt(x, y, scale) for x, y in pixels], np.int32)],
                          False, color, width, cv2.LINE_AA)
    mx, my = georef.metres_per_pixel()
    metres_per_px = 0.5 * (mx + my)
    for index, radius_m in zip(refined.order, orbit_radii(refined)):
        if radius_m > 0:
            target = refined.targets[index]
            cv2.circle(img, _pt(target.x, target.y, scale),
                       int(round(radius_m / metres_per_px * scale)), _TARGET, 1, cv2.LINE_AA)
    tx, ty = georef.latlon_to_pixel(*home)
    ex, ey = min(max(tx, 0.0), georef.width_px), min(max(ty, 0.0), georef.height_px)
    hx, hy = _pt(ex, ey, scale)
    # home off the tile: drawn on its edge where the legs leave it, with how far it is
    hx, hy = min(max(hx, 12), img.shape[1] - 13), min(max(hy, 12), img.shape[0] - 13)
    cv2.circle(img, (hx, hy), 12, _HOME, -1, cv2.LINE_AA)
    _label(img, 'H', (hx - 7, hy + 7), 0.6)
    off_m = math.hypot((tx - ex) * mx, (ty - ey) * my)
    if off_m > 0:
        _label(img, f'home {off_m:.0f} m off', (min(hx + 16, img.shape[1] - 150), hy + 6), 0.5)
    for rank, index in enumerate(refined.order, start=1):
        target = refined.targets[index]
        centre = _pt(target.x, target.y, scale)
        cv2.circle(img, centre, 9, _TARGET, -1, cv2.LINE_AA)
        cv2.circle(img, centre, 9, (0, 0, 0), 1, cv2.LINE_AA)
        _label(img, str(rank), (centre[0] + 10, centre[1] - 8), 0.5)
    kind = 'closed tour' if refined.closed else 'open path'
    if len(flights) > 1:
        kind = f'{len(flights)} sorties of at most {refined.options.max_flight_m / 1000.0:g} km'
    title = (f'{_count(len(refined.order), "target")}, '
             f'{_count(len(scene.obstacles), "obstacle")}, '
             f'{refined.length_m / 1000.0:.3f} km ({kind})')
    top = np.zeros((_ROW + 16, img.shape[1], 3), np.uint8)
    _label(top, title, (10, 27), 0.7)
    below = _band_below(img.shape[1], metres_per_px, georef.width_px, scale,
                        refined.options.fly_around, refined.sortie_lengths_m)
    return np.vstack([top, img, below])


def _count(n: int, noun: str) -> str:
    return f'{n} {noun}' + ('' if n == 1 else 's')


def write_route_picture(path: str, goal, scene, ordered, refined) -> None:
    img = draw_route(_tile(goal), scene, ordered, refined)
    ok, png = cv2.imencode('.png', img)
    if not ok:
        raise ValueError('PNG encoding failed')
    atomic_write(path, png.tobytes())


def _sorties(refined, status) -> list[dict]:
    """Per sortie: its files, flight length (legs and orbits), items and targets (indices into
    the route's targets, in visiting order)."""
    return [{'index': k + 1,
             'files': {'plan': status.sortie_plan_files[k],
                       'waypoints': status.sortie_waypoints_files[k]},
             'length_m': refined.sortie_lengths_m[k],
             'mission_items': status.sortie_item_counts[k],
             'targets': [int(t) for t in refined.order[first:end]]}
            for k, (first, end) in enumerate(sortie_ranges(refined))]


def summary(scene, refined, status, times: dict, warnings: list[str]) -> dict:
    """Counts, lengths, times per stage and warnings of one planned mission. `sorties`: one
    entry per flight (one for a mission without a flight limit); the top-level files and item
    count are the first sortie's."""
    return {
        'mission_id': refined.mission_id,
        'instruction': scene.instruction,
        'understood': list(scene.understood),
        'targets_found': len(scene.targets),
        'targets_visited': len(refined.order),
        'obstacles': len(scene.obstacles),
        'closed': refined.closed,
        'length_m': refined.length_m,
        'leg_lengths_m': list(refined.leg_lengths_m),
        'mission_items': status.item_count,
        'files': {'plan': status.plan_file, 'waypoints': status.waypoints_file},
        'max_flight_m': refined.options.max_flight_m or None,
        'sorties': _sorties(refined, status),
        'stage_times_s': {k: round(v, 4) for k, v in times.items()},
        'warnings': warnings,
    }


def write_summary(path: str, scene, refined, status, times: dict, warnings: list[str]) -> None:
    text = json.dumps(summary(scene, refined, status, times, warnings), indent=2)
    atomic_write(path, (text + '\n').encode())
