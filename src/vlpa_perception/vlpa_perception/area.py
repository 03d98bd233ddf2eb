"""Perception over an area: the image cut into overlapping windows, each pointed at by the
backend on its own, the objects merged in the area's pixels.

Windows are at most `window_px` a side and overlap their neighbours by at least `overlap_px`;
an image no larger than one window is one window, so a tile is seen exactly as before. Each
window owns a core, and the cores tile the area with their seams in the middle of each overlap.
An object known by its point (a building, a VLM's point) is kept from the window whose core
holds the point: an object on a seam reaching less than half the overlap from its point is
wholly seen by that window, and found once. Objects of `region_labels` (lakes, the obstacles
of a mission), whose outlines matter more than their points, are kept from every window and
merged where outlines of one label from different windows overlap: one lake however many
windows saw it, with its most interior pixel as its point.

Only one window's pixels are read at a time (`ImageSource.read`), so memory follows the window,
not the area. The merge rasterises the outlines it joins, at most MERGE_SIDE_PX a side.
"""
import functools
import math
from dataclasses import dataclass, replace
from typing import Callable, Protocol, Sequence

import cv2
import numpy as np

from .pointing.base import PointedObject, PointingBackend
from .regions import RegionParams, obstacle_regions

MERGE_SIDE_PX = 4096
_EDGE_PX = 1e-3


@dataclass(frozen=True)
class Window:
    """A window's pixels in the area (x, y: top-left; end-exclusive sizes) and its core
    (x0, y0, x1, y1, end-exclusive): the part of the area whose points it owns."""

    x: int
    y: int
    width: int
    height: int
    core: tuple[float, float, float, float]

    def owns(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.core
        return x0 <= x < x1 and y0 <= y < y1


class ImageSource(Protocol):
    """An image that can be read a window at a time (RGB uint8)."""

    width: int
    height: int

    def read(self, window: Window) -> np.ndarray: ...


class ArraySource:
    """An image already in memory."""

    def __init__(self, image: np.ndarray):
        self.image = image
        self.height, self.width = image.shape[:2]

    def read(self, window: Window) -> np.ndarray:
        return np.ascontiguousarray(self.image[window.y:window.y + window.height,
                                               window.x:window.x + window.width])


def _spans(size: int, window_px: int, overlap_px: int) -> list[tuple[int, int, float, float]]:
    """(start, length, core start, core end) along one axis."""
    if size <= window_px:
        return [(0, size, 0.0, math.inf)]
    count = math.ceil((size - overlap_px) / (window_px - overlap_px))
    step = (size - window_px) / (count - 1)
    starts = [int(round(k * step)) for k in range(count)]
    seams = [0.0] + [(starts[k + 1] + starts[k] + window_px) / 2.0
                     for k in range(count - 1)] + [math.inf]
    return [(start, window_px, seams[k], seams[k + 1]) for k, start in enumerate(starts)]


def cut_windows(width: int, height: int, window_px: int, overlap_px: int) -> list[Window]:
    """Windows covering a width x height image, row by row. ValueError for a window that
    cannot advance (overlap_px >= window_px) or a size that is not positive."""
    if width <= 0 or height <= 0:
        raise ValueError(f'an image of {width}x{height} px has no windows')
    if not 0 <= overlap_px < window_px:
        raise ValueError(f'windows of {window_px} px cannot overlap by {overlap_px} px '
                         '(0 <= overlap < window)')
    columns = _spans(width, window_px, overlap_px)
    return [Window(x, y, w, h, (cx0, cy0, cx1, cy1))
            for y, h, cy0, cy1 in _spans(height, window_px, overlap_px)
            for x, w, cx0, cx1 in columns]


def point_window(backend: PointingBackend, image: np.ndarray, window: Window,
                 labels: Sequence[str], region_labels: frozenset[str],
                 metres_per_px: float | None, notes: list[str],
                 region_params: RegionParams = RegionParams()) -> list[PointedObject]:
    """The objects the backend finds in one window's `image`, in the area's pixels: those of
    `region_labels` with an outline (grown from the point where the backend gave none), the
    others only where the window owns their point."""
    h, w = image.shape[:2]
    # A VLM may point at the far edge (100 %): keep every point on the window's pixels.
    found = [replace(o, x=min(max(o.x, 0.0), w - _EDGE_PX), y=min(max(o.y, 0.0), h - _EDGE_PX))
             for o in backend.point(image, list(labels), notes, metres_per_px)]
    regional = [o for o in found if o.label in region_labels]
    outlines = {id(o): r.polygon for o, r in
                zip(regional, obstacle_regions(image, regional, region_params))}
    shift = np.array([window.x, window.y], np.int32)
    objects = []
    for obj in found:
        x, y = obj.x + window.x, obj.y + window.y
        if id(obj) not in outlines and not window.owns(x, y):
            continue
        region = outlines.get(id(obj), obj.region)
        objects.append(PointedObject(obj.label, x, y, obj.score,
                                     None if region is None else region + shift))
    return objects


def merge_windows(per_window: Sequence[Sequence[PointedObject]],
                  region_labels: frozenset[str]) -> list[PointedObject]:
    """The objects of all windows (as `point_window` gives them), in window order, with the
    outlines of `region_labels` that overlap across windows merged into one object each."""
    if len(per_window) == 1:
        return list(per_window[0])
    tagged = [(k, o) for k, objects in enumerate(per_window) for o in objects]
    kept = [o for _, o in tagged if o.label not in region_labels]
    regional = [(k, o) for k, o in tagged if o.label in region_labels]
    for group in _touching_groups(regional):
        kept.extend(_merged(group) if len({k for k, _ in group}) > 1
                    else [o for _, o in group])
    return kept


def _touching_groups(tagged: list[tuple[int, PointedObject]]):
    """Groups (union-find) of one label whose outlines' boxes touch across windows."""
    boxes = [(o.region.min(axis=0), o.region.max(axis=0)) for _, o in tagged]
    parent = list(range(len(tagged)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, (wi, a) in enumerate(tagged):
        for j in range(i + 1, len(tagged)):
            wj, b = tagged[j]
            if wi != wj and a.label == b.label and \
                    np.all(boxes[i][0] <= boxes[j][1]) and np.all(boxes[j][0] <= boxes[i][1]):
                parent[root(i)] = root(j)
    groups: dict[int, list] = {}
    for i, item in enumerate(tagged):
        groups.setdefault(root(i), []).append(item)
    return list(groups.values())


def _merged(group: list[tuple[int, PointedObject]]) -> list[PointedObject]:
    """One object per connected area of the group's filled outlines."""
    polygons = [o.region.astype(np.float64) for _, o in group]
    low = np.floor(np.min([p.min(axis=0) for p in polygons], axis=0)) - 2
    high = np.ceil(np.max([p.max(axis=0) for p in polygons], axis=0)) + 2
    scale = min(1.0, MERGE_SIDE_PX / float(max(high - low)))
    size = np.ceil((high - low) * scale).astype(int) + 1
    canvas = np.zeros((size[1], size[0]), np.uint8)
    scaled = [np.round((p - low) * scale).astype(np.int32) for p in polygons]
    for polygon in scaled:  # one at a time: fillPoly fills the overlaps of several as holes
        cv2.fillPoly(canvas, [polygon.reshape(-1, 1, 2)], 1)
    count, areas = cv2.connectedComponents(canvas, connectivity=8)
    members: dict[int, list[PointedObject]] = {}
    for (_, obj), polygon in zip(group, scaled):
        (x0, y0), (x1, y1) = polygon.min(axis=0), polygon.max(axis=0) + 1
        alone = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillPoly(alone, [(polygon - (x0, y0)).reshape(-1, 1, 2)], 1)
        under = areas[y0:y1, x0:x1][alone > 0]
        members.setdefault(int(np.bincount(under).argmax()) if under.size else 0, []).append(obj)
    merged = []
    for index, objects in sorted(members.items()):
        if index == 0 or len(objects) == 1:
            merged.extend(objects)
            continue
        area = (areas == index).astype(np.uint8)
        contours, _ = cv2.findContours(area, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        contour = cv2.approxPolyDP(max(contours, key=cv2.contourArea), 1.5, True)
        depth = cv2.distanceTransform(area, cv2.DIST_L2, 5)
        row, col = np.unravel_index(int(np.argmax(depth)), depth.shape)
        outline = contour.reshape(-1, 2) / scale + low
        x, y = np.array([col, row]) / scale + low
        merged.append(PointedObject(objects[0].label, float(x), float(y),
                                    max(o.score for o in objects),
                                    np.round(outline).astype(np.int32)))
    return merged


def window_tasks(backend: PointingBackend, source: ImageSource, labels: Sequence[str],
                 region_labels: frozenset[str], metres_per_px: float | None,
                 notes: list[str], window_px: int, overlap_px: int,
                 region_params: RegionParams = RegionParams()) -> list[Callable[[], list]]:
    """One task per window of `source` (ValueError for windows `cut_windows` refuses): each
    reads its window and gives `point_window`'s objects; `merge_windows` joins their results."""
    def task(window: Window) -> list[PointedObject]:
        return point_window(backend, source.read(window), window, labels, region_labels,
                            metres_per_px, notes, region_params)
    return [functools.partial(task, window)
            for window in cut_windows(source.width, source.height, window_px, overlap_px)]


def point_area(backend: PointingBackend, source: ImageSource, labels: Sequence[str],
               region_labels: frozenset[str], metres_per_px: float | None,
               notes: list[str], window_px: int, overlap_px: int,
               progress: Callable[[int, int], None] | None = None,
               region_params: RegionParams = RegionParams()) -> list[PointedObject]:
    """Every object of `labels` in `source`, window after window (`progress(done, total)`
    after each), merged."""
    tasks = window_tasks(backend, source, labels, region_labels, metres_per_px, notes,
                         window_px, overlap_px, region_params)
    per_window = []
    for done, task in enumerate(tasks, 1):
        per_window.append(task())
        if progress is not None:
            progress(done, len(tasks))
    return merge_windows(per_window, region_labels)
