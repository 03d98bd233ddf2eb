"""Obstacle grid over an image tile, and its `nav_msgs/OccupancyGrid` form.

Cells are squares of `cell_px` image pixels. Cell (row, col) covers pixels
x in [col * cell_px, (col + 1) * cell_px) and y in [row * cell_px, (row + 1) * cell_px):
row 0 is the image top (north), rows grow down like image y. When width or height is not a
multiple of `cell_px`, the last column/row is partial and its centre may lie up to cell_px / 2
outside the tile.

Lengths are in "ground units": metres when `metres_per_px` comes from the tile's geo-reference
(`GeoReference.metres_per_pixel()`), pixels when it is left at (1, 1). Pixels need not be square
on the ground (about 2 % apart at 43 N), so x and y steps have their own lengths.

A pixel is an obstacle when its centre lies in a disc, a polygon (even-odd rule) or a mask;
the safety margin then grows obstacles by that ground distance (Euclidean, per-axis scale);
a cell is occupied when any pixel whose centre lies in it is an obstacle.

Building costs time linear in the pixels, whatever the margin: polygons are filled scanline by
scanline, and the margin is grown row by row from each column's nearest obstacle pixel above and
below (kept incrementally), straight into the cells, so the grown pixels are never stored.
"""

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numba
import numpy as np

from vlpa_planning.errors import PlanningCode, PlanningError

FREE = 0
OCCUPIED = 100
UNKNOWN = -1


def cell_px_for_metres(cell_m: float, metres_per_px: tuple[float, float]) -> float:
    """Cell size in pixels whose larger ground side is `cell_m` metres."""
    if not cell_m > 0:
        raise PlanningError(PlanningCode.INVALID_INPUT, f'cell size {cell_m} m is not positive')
    return cell_m / max(metres_per_px)


@dataclass(frozen=True)
class OccupancyGridData:
    """What a node copies into `nav_msgs/OccupancyGrid` (frame `map`: ENU, origin at home).

    `data` is row-major from the grid origin (its south-west corner): row 0 is the southmost,
    x grows east along a row, y north across rows (the opposite of image rows). The origin pose
    is (origin_x_m, origin_y_m, 0) with identity orientation. Cells are square, `resolution_m`
    wide; the image grid is resampled by nearest cell centre, pixels outside the tile are UNKNOWN.
    """

    resolution_m: float
    width: int
    height: int
    origin_x_m: float
    origin_y_m: float
    data: np.ndarray  # int8, length width * height


@dataclass(frozen=True, eq=False)
class ObstacleGrid:
    """Boolean occupancy over square pixel cells; see the module docstring for conventions."""

    occupied: np.ndarray  # bool, shape (n_rows, n_cols), row 0 at the image top
    cell_px: float
    width_px: int
    height_px: int
    metres_per_px: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self):
        occ = np.array(self.occupied, dtype=bool, order='C')  # a private, read-only copy:
        occ.flags.writeable = False                          # searches and caches rely on it
        object.__setattr__(self, 'occupied', occ)
        if occ.ndim != 2 or occ.size == 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                'occupancy must be a non-empty 2-D array')
        if not self.cell_px >= 1.0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'cell size {self.cell_px} px must be at least one pixel')
        if min(self.metres_per_px) <= 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'metres per pixel {self.metres_per_px} must be positive')
        rows = math.ceil(self.height_px / self.cell_px)
        cols = math.ceil(self.width_px / self.cell_px)
        if occ.shape != (rows, cols):
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'occupancy shape {occ.shape} != {(rows, cols)} for a '
                                f'{self.width_px}x{self.height_px} px tile at {self.cell_px} px')

    @classmethod
    def from_obstacles(cls, width_px: int, height_px: int, cell_px: float = 5.0,
                       discs: Sequence[tuple[float, float, float]] = (),
                       polygons: Sequence[Sequence[tuple[float, float]]] = (),
                       masks: Sequence[np.ndarray] = (), margin_m: float = 0.0,
                       metres_per_px: tuple[float, float] = (1.0, 1.0)) -> 'ObstacleGrid':
        """Rasterise discs (x, y, r_px), polygons [(x, y), ...] and HxW boolean masks."""
        if width_px <= 0 or height_px <= 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'tile size {width_px}x{height_px} px is not positive')
        if margin_m < 0:
            raise PlanningError(PlanningCode.INVALID_INPUT, f'margin {margin_m} is negative')
        pixels = np.zeros((height_px, width_px), dtype=bool)
        ys = np.arange(height_px) + 0.5
        xs = np.arange(width_px) + 0.5
        for disc in discs:
            x, y, r = (float(v) for v in disc)
            if not r >= 0:
                raise PlanningError(PlanningCode.INVALID_INPUT, f'disc radius {r} is negative')
            rows, cols = _window(ys, y - r, y + r), _window(xs, x - r, x + r)
            pixels[rows, cols] |= ((xs[None, cols] - x) ** 2 + (ys[rows, None] - y) ** 2) <= r * r
        for polygon in polygons:
            poly = np.asarray(polygon, dtype=float)
            if poly.ndim != 2 or poly.shape[0] < 3 or poly.shape[1] != 2:
                raise PlanningError(PlanningCode.INVALID_INPUT, f'polygon needs >= 3 (x, y) '
                                    f'vertices, got shape {poly.shape}')
            if not np.isfinite(poly).all():
                raise PlanningError(PlanningCode.INVALID_INPUT,
                                    'polygon vertices must be finite')
            _fill_polygon(pixels, np.ascontiguousarray(poly))
        for mask in masks:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != pixels.shape:
                raise PlanningError(PlanningCode.INVALID_INPUT,
                                    f'mask shape {mask.shape} != tile {pixels.shape}')
            pixels |= mask
        if not cell_px >= 1.0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'cell size {cell_px} px must be at least one pixel')
        mx, my = (float(v) for v in metres_per_px)
        if not min(mx, my) > 0:
            raise PlanningError(PlanningCode.INVALID_INPUT,
                                f'metres per pixel {metres_per_px} must be positive')
        cells = np.zeros((math.ceil(height_px / cell_px), math.ceil(width_px / cell_px)), bool)
        cell_of_col = np.floor((np.arange(width_px) + 0.5) / cell_px).astype(np.int64)
        cell_of_row = np.floor((np.arange(height_px) + 0.5) / cell_px).astype(np.int64)
        _grow_into_cells(pixels, _half_widths(margin_m, mx, my), cell_of_row, cell_of_col,
                         cells)
        return cls(cells, float(cell_px), width_px, height_px, (mx, my))

    def reaching(self, points, pad_cells: int = 4,
                 max_cells: int = 0) -> tuple['ObstacleGrid', tuple[float, float]]:
        """(grid, (dx, dy)): a grid whose frame holds every pixel point at least `pad_cells`
        cells inside, this one pasted at whole cells, the ground around it free; a point
        (x, y) here is (x + dx, y + dy) there. This grid and (0, 0) when every point is on it.
        OUTSIDE_MAP when the grid would pass `max_cells` (0: no bound)."""
        pts = np.asarray(points, np.float64).reshape(-1, 2)
        if all(self.in_map(x, y) for x, y in pts):
            return self, (0.0, 0.0)
        cp = self.cell_px
        left = max(0, math.ceil(-pts[:, 0].min() / cp) + pad_cells)
        top = max(0, math.ceil(-pts[:, 1].min() / cp) + pad_cells)
        right = max(0, math.ceil((pts[:, 0].max() - self.width_px) / cp) + pad_cells)
        bottom = max(0, math.ceil((pts[:, 1].max() - self.height_px) / cp) + pad_cells)
        rows, cols = self.n_rows + top + bottom, self.n_cols + left + right
        if max_cells and rows * cols > max_cells:
            raise PlanningError(PlanningCode.OUTSIDE_MAP, f'a grid reaching {pts.tolist()} '
                                f'would hold {rows * cols} cells, more than {max_cells}')
        occupied = np.zeros((rows, cols), bool)
        occupied[top:top + self.n_rows, left:left + self.n_cols] = self.occupied
        return ObstacleGrid(occupied, cp, _span_px(cols, cp), _span_px(rows, cp),
                            self.metres_per_px), (left * cp, top * cp)

    @property
    def n_rows(self) -> int:
        return self.occupied.shape[0]

    @property
    def n_cols(self) -> int:
        return self.occupied.shape[1]

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding pixel point (x, y); may be outside the grid."""
        return math.floor(y / self.cell_px), math.floor(x / self.cell_px)

    def cell_centre(self, row: int, col: int) -> tuple[float, float]:
        """Pixel point (x, y) at the centre of cell (row, col)."""
        return (col + 0.5) * self.cell_px, (row + 0.5) * self.cell_px

    def in_map(self, x: float, y: float) -> bool:
        """True when pixel point (x, y) lies on the tile."""
        return 0.0 <= x < self.width_px and 0.0 <= y < self.height_px

    def is_free(self, x: float, y: float) -> bool:
        """True when (x, y) is on the tile and its cell is free."""
        if not self.in_map(x, y):
            return False
        row, col = self.cell_of(x, y)
        return not self.occupied[row, col]

    def step_lengths(self) -> tuple[float, float, float]:
        """Ground length of one cell step: along a row (x), along a column (y), diagonal."""
        sx = self.cell_px * self.metres_per_px[0]
        sy = self.cell_px * self.metres_per_px[1]
        return sx, sy, math.hypot(sx, sy)

    def ground_distance(self, p: Sequence[float], q: Sequence[float]) -> float:
        """Straight-line ground length between two pixel points."""
        return math.hypot((q[0] - p[0]) * self.metres_per_px[0],
                          (q[1] - p[1]) * self.metres_per_px[1])

    def nearest_free(self, x: float, y: float,
                     tolerance: float) -> Optional[tuple[float, float]]:
        """Centre of the free cell nearest to (x, y) within `tolerance` ground units, or None.

        Ties go to the lowest (row, col), so the answer is deterministic.
        """
        if self.is_free(x, y):
            return float(x), float(y)
        sx, sy, _ = self.step_lengths()
        reach_r = int(math.ceil(tolerance / sy)) + 1
        reach_c = int(math.ceil(tolerance / sx)) + 1
        row, col = self.cell_of(x, y)
        r0, r1 = max(0, row - reach_r), min(self.n_rows, row + reach_r + 1)
        c0, c1 = max(0, col - reach_c), min(self.n_cols, col + reach_c + 1)
        if r0 >= r1 or c0 >= c1:
            return None
        rr, cc = np.mgrid[r0:r1, c0:c1]
        cx = (cc + 0.5) * self.cell_px
        cy = (rr + 0.5) * self.cell_px
        d = np.hypot((cx - x) * self.metres_per_px[0], (cy - y) * self.metres_per_px[1])
        d[self.occupied[r0:r1, c0:c1]] = np.inf
        best = int(np.argmin(d))
        if not d.flat[best] <= tolerance:
            return None
        return float(cx.flat[best]), float(cy.flat[best])

    def circle_touches_obstacle(self, x: float, y: float, radius: float) -> bool:
        """True when the circle of ground radius `radius` about pixel point (x, y) touches an
        occupied cell (boundary included): some closed cell has points both at most and at
        least `radius` from the centre. Parts of the circle off the tile are not checked."""
        mx, my = self.metres_per_px
        cp = self.cell_px
        rows = slice(max(0, math.floor((y - radius / my) / cp)),
                     max(0, min(self.n_rows, math.floor((y + radius / my) / cp) + 1)))
        cols = slice(max(0, math.floor((x - radius / mx) / cp)),
                     max(0, min(self.n_cols, math.floor((x + radius / mx) / cp) + 1)))
        rr, cc = np.nonzero(self.occupied[rows, cols])
        if rr.size == 0:
            return False
        x0 = (cc + cols.start) * cp - x  # cell edges relative to the centre, pixels
        y0 = (rr + rows.start) * cp - y
        x1, y1 = x0 + cp, y0 + cp
        near = np.hypot(np.maximum(0.0, np.maximum(x0, -x1)) * mx,
                        np.maximum(0.0, np.maximum(y0, -y1)) * my)
        far = np.hypot(np.maximum(np.abs(x0), np.abs(x1)) * mx,
                       np.maximum(np.abs(y0), np.abs(y1)) * my)
        return bool(np.any((near <= radius) & (far >= radius)))

    def to_occupancy_grid(self, home_px: Sequence[float]) -> OccupancyGridData:
        """The grid in the `map` frame (ENU metres, origin at `home_px`), square cells.

        Resolution: the smaller ground side of a cell. Uses the tile's linear metres-per-pixel
        model, so `metres_per_px` should come from the geo-reference.
        """
        mx, my = self.metres_per_px
        res = self.cell_px * min(mx, my)
        hx, hy = float(home_px[0]), float(home_px[1])
        west, east = -hx * mx, (self.width_px - hx) * mx
        south, north = -(self.height_px - hy) * my, hy * my
        width = max(1, math.ceil((east - west) / res))
        height = max(1, math.ceil((north - south) / res))
        e = west + (np.arange(width) + 0.5) * res
        n = south + (np.arange(height) + 0.5) * res
        px = hx + e / mx
        py = hy - n / my
        cols = np.floor(px / self.cell_px).astype(int)
        rows = np.floor(py / self.cell_px).astype(int)
        inside = ((px >= 0) & (px < self.width_px))[None, :] & \
            ((py >= 0) & (py < self.height_px))[:, None]
        rr = np.clip(rows, 0, self.n_rows - 1)[:, None]
        cc = np.clip(cols, 0, self.n_cols - 1)[None, :]
        data = np.where(self.occupied[rr, cc], OCCUPIED, FREE).astype(np.int8)
        data[~inside] = UNKNOWN
        return OccupancyGridData(res, width, height, west, south, data.reshape(-1))


def _span_px(cells: int, cell_px: float) -> int:
    """The most whole pixels that `cells` cells of `cell_px` span (the last cell may be partial,
    never empty)."""
    span = int(math.floor(cells * cell_px))
    while math.ceil(span / cell_px) > cells:
        span -= 1
    return span


def _window(centres: np.ndarray, lo: float, hi: float) -> slice:
    """The pixels whose centres (sorted, 0.5 apart from the edges) may lie in [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return slice(None)
    return slice(max(0, math.floor(lo)), max(0, min(centres.size, math.ceil(hi) + 1)))


def _half_widths(margin_m: float, mx: float, my: float) -> np.ndarray:
    """half_widths[dy]: the most pixels dx with (dx mx)^2 + (dy my)^2 <= margin^2, for every
    row offset dy the margin reaches (one entry, 0, without a margin)."""
    reach = int(math.floor(margin_m / my)) if margin_m > 0 else 0
    while reach > 0 and (reach * my) ** 2 > margin_m * margin_m:
        reach -= 1
    out = np.zeros(reach + 1, np.int64)
    for dy in range(reach + 1):
        left = margin_m * margin_m - (dy * my) ** 2
        dx = int(math.floor(math.sqrt(max(left, 0.0)) / mx))
        while dx > 0 and (dx * mx) ** 2 > left:
            dx -= 1
        while ((dx + 1) * mx) ** 2 <= left:
            dx += 1
        out[dy] = dx
    return out


@numba.njit(cache=True, nogil=True)
def _fill_polygon(pixels, poly):
    """OR into `pixels` the pixels whose centres the polygon holds (even-odd rule): on each
    row, a crossing edge at x flips every pixel whose centre lies left of x."""
    height, width = pixels.shape
    n = poly.shape[0]
    y_lo, y_hi = poly[:, 1].min(), poly[:, 1].max()
    row0 = max(0, int(math.floor(y_lo - 0.5)))
    row1 = min(height, int(math.ceil(y_hi + 0.5)) + 1)
    flips = np.zeros(width + 1, np.uint8)
    for row in range(row0, row1):
        py = row + 0.5
        flips[:] = 0
        crossed = False
        for i in range(n):
            x0, y0 = poly[i, 0], poly[i, 1]
            x1, y1 = poly[(i + 1) % n, 0], poly[(i + 1) % n, 1]
            if y0 == y1 or py < min(y0, y1) or py >= max(y0, y1):
                continue
            x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
            # pixels with centre col + 0.5 < x_at: cols 0 .. ceil(x_at - 0.5) - 1
            end = int(math.ceil(x_at - 0.5))
            if end > 0:
                flips[0] ^= 1
                flips[min(end, width)] ^= 1
                crossed = True
        if crossed:
            inside = 0
            for col in range(width):
                inside ^= flips[col]
                if inside:
                    pixels[row, col] = True


@numba.njit(cache=True, nogil=True)
def _grow_into_cells(pixels, half_widths, cell_of_row, cell_of_col, cells):
    """Mark the cells holding a pixel within the margin of an obstacle pixel.

    A pixel is within it when some obstacle pixel dx columns and dy rows away has
    dy <= reach and |dx| <= half_widths[dy]; per column only its nearest obstacle pixel above or
    below counts, as the half width shrinks with dy. `above` holds each column's last obstacle
    row up to the current one; `below` its first obstacle row from the current one, searched
    forward only when the previous one has been passed, so each row is examined once or twice.
    """
    height, width = pixels.shape
    reach = half_widths.size - 1
    none = -(1 << 40)
    above = np.full(width, none, np.int64)
    below = np.full(width, none, np.int64)
    searched = np.full(width, -1, np.int64)   # rows up to this were searched for `below`
    nearest_dy = np.empty(width, np.int64)   # -1: no obstacle pixel within reach
    span_end = np.empty(width, np.int64)     # at a span's first column, the last it covers
    for row in range(height):
        last = min(height - 1, row + reach)
        any_near = False
        for col in range(width):
            if pixels[row, col]:
                above[col] = row
            if below[col] < row:
                below[col] = none
                r = max(searched[col] + 1, row)
                while r <= last:
                    if pixels[r, col]:
                        below[col] = r
                        break
                    r += 1
                searched[col] = r if below[col] != none else last
            dy = reach + 1
            if row - above[col] <= reach:
                dy = row - above[col]
            if below[col] != none and below[col] - row < dy:
                dy = below[col] - row
            if dy <= reach:
                nearest_dy[col] = dy
                any_near = True
            else:
                nearest_dy[col] = -1
        if not any_near:
            continue
        span_end[:] = -1
        for col in range(width):
            dy = nearest_dy[col]
            if dy >= 0:
                w = half_widths[dy]
                lo = max(0, col - w)
                span_end[lo] = max(span_end[lo], col + w)
        reach_to = -1
        cell_row = cell_of_row[row]
        for col in range(width):
            if span_end[col] > reach_to:
                reach_to = span_end[col]
            if col <= reach_to:
                cells[cell_row, cell_of_col[col]] = True
