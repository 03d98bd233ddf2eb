"""The embedded default backend: OpenCV on RGB satellite tiles, no model weights.

Sizes are in metres. The tile is resampled to the working grid of ``work_m_per_px`` (1.5 m/px,
the resolution the cues were made for) from its own ground resolution, the ``metres_per_px``
given to :meth:`point` (a tile without one is taken to be on the working grid already; within
5 % of it a tile is not resampled); points and outlines are mapped back to the tile's pixels.
The work is linear in the pixels of the working grid: whole-image filters, then per connected
component only its bounding box.

What it does, on the working grid (for buildings smoothed by a Gaussian of ``smooth_m``:
sensor noise and JPEG blocks otherwise pass for texture):

* ``water``: smooth (low local standard deviation), dark, not-yellow regions of at least
  ``min_water_m2``, darker than the tile's typical ground by ``water_darkness``; one point
  per water body (its most interior pixel) and its outline as the region.
* ``building``: compact blobs that stand out from the local background (median over
  ``background_m``) by brightness (bright or dark roofs) or colour (red, blue roofs), of
  ``min_building_m2``..``max_building_m2``, filling their minimum-area rectangle well,
  not too elongated, not green (vegetation), not water, dark ones only with a uniform
  interior (``dark_max_texture``) and a near-rectangular outline (``dark_min_fill``), with
  vegetation on at least ``min_vegetation_ring`` of a ring 6-18 m around them (houses stand
  in yards; blobs in leafless woods, parking lots and bare fields mostly do not); the point is
  the blob centroid and the region its rotated rectangle.
* large ``building`` roofs (warehouses, schools, barns; too big for the local background):
  bright (Lab L above ``large_min_lightness``), grey (chroma below ``large_max_chroma``),
  smooth (``large_max_texture``; grown to their bright grey edge) regions of
  ``large_min_m2``..``large_max_m2`` that fill
  their minimum-area rectangle well (``large_min_fill``); the point is the centroid (or the
  most interior pixel of an L-shaped roof). Small blobs on a large roof are dropped.
* buildings scoring below ``min_score`` are dropped (a small roof scores its contrast times
  its fill, a large one its fill).

Honest limits: it does not know what a building is. Its cues suit nadir daylight tiles; finer
tiles lose their detail on the working grid and tiles much coarser than it hold houses of a few
pixels, which it mostly misses. It misses roofs with the colour of the ground and
low-contrast ponds and large dark roofs, merges adjacent buildings, and can take vehicles,
bright bare soil, concrete yards, silos or hay bales for buildings and deep shadows for water.
Other labels are not supported (use a VLM backend). It is fast (~0.16 s per 512x512 tile on
one core). Its defaults are the parameter set ``vlpa bench perception --cv 5`` picks on the
nano30 tiles 1-20; its held-out figures are the cross-validation's.
"""
import cv2
import numpy as np

from .base import PointedObject, PointingBackend

WORK_M_PER_PX = 1.5
_RESAMPLE_TOLERANCE = 0.05


class ClassicalBackend(PointingBackend):
    """OpenCV building and water finder (see the module docstring for what it can and cannot)."""

    name = 'classical'
    supported_labels = frozenset({'building', 'water'})
    # Windows of 1.5 km on the working grid, overlapping by 288 m: roofs up to ~290 m across
    # on a seam are seen whole by one window.
    overlap_px = 192

    def __init__(self, min_building_m2: float = 38.0, max_building_m2: float = 7910.0,
                 background_m: float = 46.5, bright_contrast: float = 56.9,
                 dark_contrast: float = 50.3, colour_contrast: float = 26.1,
                 min_fill: float = 0.418, max_aspect: float = 4.58,
                 min_water_m2: float = 675.0, water_darkness: float = 30.0,
                 water_max_texture: float = 4.0, dark_max_texture: float = 11.7,
                 dark_min_fill: float = 0.552, min_vegetation_ring: float = 0.157,
                 large_min_m2: float = 1200.0, large_max_m2: float = 135000.0,
                 large_min_lightness: float = 214.0, large_max_chroma: float = 16.3,
                 large_max_texture: float = 5.24, large_min_fill: float = 0.516,
                 smooth_m: float = 1.01, min_score: float = 0.078,
                 work_m_per_px: float = WORK_M_PER_PX, **kwargs):
        super().__init__(**kwargs)
        self.work_m_per_px = float(work_m_per_px)
        pixel_m2 = self.work_m_per_px ** 2
        self.min_building_px = float(min_building_m2) / pixel_m2
        self.max_building_px = float(max_building_m2) / pixel_m2
        self.background_px = int(round(float(background_m) / self.work_m_per_px)) | 1
        self.bright_contrast = float(bright_contrast)
        self.dark_contrast = float(dark_contrast)
        self.colour_contrast = float(colour_contrast)
        self.min_fill = float(min_fill)
        self.max_aspect = float(max_aspect)
        self.min_water_px = float(min_water_m2) / pixel_m2
        self.water_darkness = float(water_darkness)
        self.water_max_texture = float(water_max_texture)
        self.dark_max_texture = float(dark_max_texture)
        self.dark_min_fill = float(dark_min_fill)
        self.min_vegetation_ring = float(min_vegetation_ring)
        self.large_min_px = float(large_min_m2) / pixel_m2
        self.large_max_px = float(large_max_m2) / pixel_m2
        self.large_min_lightness = float(large_min_lightness)
        self.large_max_chroma = float(large_max_chroma)
        self.large_max_texture = float(large_max_texture)
        self.large_min_fill = float(large_min_fill)
        self.smooth_px = float(smooth_m) / self.work_m_per_px
        self.min_score = float(min_score)

    def windowing(self, metres_per_px: float | None) -> tuple[int, int]:
        """The working grid's windows in the image's pixels."""
        scale = self.work_m_per_px / (metres_per_px or self.work_m_per_px)
        return int(round(self.window_px * scale)), int(round(self.overlap_px * scale))

    def _point(self, image_rgb: np.ndarray, labels: list[str], unused: list[str],
               metres_per_px: float | None) -> list[PointedObject]:
        height, width = image_rgb.shape[:2]
        scale = (metres_per_px or self.work_m_per_px) / self.work_m_per_px
        if abs(scale - 1.0) <= _RESAMPLE_TOLERANCE:
            return self._detect(image_rgb, labels)
        size = (max(int(round(width * scale)), 1), max(int(round(height * scale)), 1))
        work = cv2.resize(image_rgb, size,
                          interpolation=cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR)
        factor = np.array([width / size[0], height / size[1]])
        found = []
        for obj in self._detect(work, labels):
            x, y = (np.array([obj.x, obj.y]) + 0.5) * factor - 0.5
            region = None if obj.region is None else \
                np.round((obj.region + 0.5) * factor - 0.5).astype(np.int32)
            found.append(PointedObject(obj.label, float(x), float(y), obj.score, region))
        return found

    def _detect(self, image_rgb, labels):
        water_mask, water = self._water(cv2.cvtColor(image_rgb, cv2.COLOR_RGB2LAB))
        found = []
        if 'building' in labels:
            if self.smooth_px > 0.0:
                image_rgb = cv2.GaussianBlur(image_rgb, (0, 0), self.smooth_px)
            lab = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2LAB)
            large, roofs = self._large_roofs(lab, water_mask)
            small = [o for o in self._buildings(image_rgb, lab, water_mask)
                     if not roofs[int(o.y), int(o.x)]]
            found += [o for o in large + small if o.score >= self.min_score]
        if 'water' in labels:
            found += water
        return found

    def _water(self, lab):
        lightness = lab[:, :, 0].astype(np.float32)
        smooth = cv2.GaussianBlur(lightness, (3, 3), 0)
        mean = cv2.blur(smooth, (7, 7))
        texture = np.sqrt(np.maximum(cv2.blur(smooth * smooth, (7, 7)) - mean * mean, 0.0))
        ground = float(np.median(lightness))
        yellowness = lab[:, :, 2].astype(np.float32) - 128.0
        mask = ((texture < self.water_max_texture) & (mean < ground - self.water_darkness)
                & (yellowness < 14.0)).astype(np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        mean_lightness = np.bincount(labels.ravel(), lightness.ravel(), count) / \
            np.maximum(stats[:, cv2.CC_STAT_AREA], 1)
        keep = np.zeros_like(mask)
        objects = []
        for index in range(1, count):
            area = stats[index, cv2.CC_STAT_AREA]
            if area < self.min_water_px:
                continue
            component, (x0, y0) = _component(labels, stats, index)
            contour = _outline(component, (x0, y0))
            (_, (w, h), _) = cv2.minAreaRect(contour)
            if area < 2000 and area > 0.85 * w * h:
                continue
            keep[y0:y0 + component.shape[0], x0:x0 + component.shape[1]] |= component
            x, y = _most_interior(component, (x0, y0))
            darkness = (ground - float(mean_lightness[index])) / 100.0
            outline = cv2.approxPolyDP(contour, 1.5, True).reshape(-1, 2).astype(np.int32)
            objects.append(PointedObject('water', x, y, float(np.clip(darkness, 0.0, 1.0)),
                                         outline))
        return keep, objects

    def _buildings(self, image_rgb, lab, water_mask):
        blurred = cv2.GaussianBlur(lab, (3, 3), 0)
        background = cv2.medianBlur(blurred, self.background_px).astype(np.float32)
        values = blurred.astype(np.float32)
        delta_l = values[:, :, 0] - background[:, :, 0]
        delta_c = np.hypot(values[:, :, 1] - background[:, :, 1],
                           values[:, :, 2] - background[:, :, 2])
        contrast = np.maximum.reduce([delta_l / self.bright_contrast,
                                      -delta_l / self.dark_contrast,
                                      delta_c / self.colour_contrast])
        lightness = lab[:, :, 0].astype(np.float32)
        mean = cv2.blur(lightness, (3, 3))
        texture = np.sqrt(np.maximum(cv2.blur(lightness * lightness, (3, 3)) - mean * mean, 0.0))
        hsv = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2HSV)
        green = (hsv[:, :, 0] > 33) & (hsv[:, :, 0] < 90) & (hsv[:, :, 1] > 50)
        vegetation = (hsv[:, :, 0] > 30) & (hsv[:, :, 0] < 90) & (hsv[:, :, 1] > 40)
        mask = ((contrast > 1.0) & ~green & (water_mask == 0)).astype(np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        interior = cv2.erode(labels.astype(np.float32), np.ones((3, 3), np.uint8))
        objects = []
        for index in range(1, count):
            area = stats[index, cv2.CC_STAT_AREA]
            if not self.min_building_px <= area <= self.max_building_px:
                continue
            left, top, box_w, box_h = stats[index, :4]
            ys, xs = np.nonzero(labels[top:top + box_h, left:left + box_w] == index)
            ys, xs = ys + top, xs + left
            points = np.column_stack([xs, ys]).astype(np.float32)
            rect = cv2.minAreaRect(points)
            (_, (w, h), _) = rect
            w, h = w + 1.0, h + 1.0
            fill = area / (w * h)
            if fill < self.min_fill or max(w, h) / min(w, h) > self.max_aspect or min(w, h) < 4:
                continue
            dark = float(delta_l[ys, xs].mean()) < 0.0
            roughness = float(texture[ys, xs][interior[ys, xs] == index].mean()
                              if (interior[ys, xs] == index).any() else texture[ys, xs].mean())
            if dark and (roughness > self.dark_max_texture or fill < self.dark_min_fill):
                continue
            box = np.round(cv2.boxPoints(rect)).astype(np.int32)
            if self._vegetation_around(vegetation, box) < self.min_vegetation_ring:
                continue
            strength = float(np.clip(contrast[ys, xs].mean() / 3.0, 0.0, 1.0))
            cx, cy = centroids[index]
            objects.append(PointedObject('building', float(cx), float(cy),
                                         float(np.clip(strength * fill, 0.0, 1.0)), box))
        return objects

    @staticmethod
    def _vegetation_around(vegetation, box) -> float:
        """Fraction of vegetation pixels in a ring 4-12 px around the box."""
        x0, y0 = np.maximum(box.min(axis=0) - 12, 0)
        x1, y1 = box.max(axis=0) + 13
        window = vegetation[y0:y1, x0:x1]
        inner = np.zeros(window.shape, np.uint8)
        cv2.fillPoly(inner, [(box - [x0, y0]).reshape(-1, 1, 2)], 1)
        near = cv2.dilate(inner, np.ones((9, 9), np.uint8))
        far = cv2.dilate(inner, np.ones((25, 25), np.uint8))
        ring = (far > 0) & (near == 0)
        return float(window[ring].mean()) if ring.any() else 0.0

    def _large_roofs(self, lab, water_mask):
        """Large bright roofs, and a mask (dilated by 3 px) of the pixels they cover."""
        lightness = cv2.GaussianBlur(lab[:, :, 0].astype(np.float32), (3, 3), 0)
        mean = cv2.blur(lightness, (5, 5))
        texture = np.sqrt(np.maximum(cv2.blur(lightness * lightness, (5, 5)) - mean * mean, 0))
        chroma = np.hypot(lab[:, :, 1].astype(np.float32) - 128.0,
                          lab[:, :, 2].astype(np.float32) - 128.0)
        roof_like = (lightness > self.large_min_lightness) & (chroma < self.large_max_chroma) \
            & (water_mask == 0)
        mask = ((mean > self.large_min_lightness) & roof_like
                & (texture < self.large_max_texture)).astype(np.uint8)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        # The texture window is rough along every edge: grow the smooth cores back to the
        # roof's edge through bright grey pixels, so that fill and area are the roof's own.
        mask = cv2.dilate(mask, np.ones((5, 5), np.uint8)) & roof_like.astype(np.uint8)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=4)
        roofs = np.zeros_like(mask)
        objects = []
        for index in range(1, count):
            area = stats[index, cv2.CC_STAT_AREA]
            if not self.large_min_px <= area <= self.large_max_px:
                continue
            component, (x0, y0) = _component(labels, stats, index)
            rect = cv2.minAreaRect(_outline(component, (x0, y0)))
            (_, (w, h), _) = rect
            w, h = w + 1.0, h + 1.0
            fill = area / (w * h)
            if fill < self.large_min_fill or max(w, h) / min(w, h) > self.max_aspect:
                continue
            cx, cy = centroids[index]
            if labels[int(cy), int(cx)] != index:
                cx, cy = _most_interior(component, (x0, y0))
            roofs[y0:y0 + component.shape[0], x0:x0 + component.shape[1]] |= component
            objects.append(PointedObject('building', float(cx), float(cy), float(fill),
                                         np.round(cv2.boxPoints(rect)).astype(np.int32)))
        return objects, cv2.dilate(roofs, np.ones((7, 7), np.uint8)).astype(bool)


def _component(labels: np.ndarray, stats: np.ndarray, index: int):
    """Component `index` as a uint8 mask of its bounding box grown by 1 px (clipped to the
    image), and the box's top-left (x, y)."""
    left, top, width, height = stats[index, :4]
    x0, y0 = max(left - 1, 0), max(top - 1, 0)
    window = labels[y0:top + height + 1, x0:left + width + 1]
    return (window == index).astype(np.uint8), (int(x0), int(y0))


def _outline(component: np.ndarray, offset) -> np.ndarray:
    """The largest external contour of a component mask, in image pixels."""
    contours, _ = cv2.findContours(component, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE,
                                   offset=offset)
    return max(contours, key=cv2.contourArea)


def _most_interior(component: np.ndarray, offset) -> tuple[float, float]:
    """(x, y) in image pixels of the component pixel farthest from its edge."""
    distance = cv2.distanceTransform(component, cv2.DIST_L2, 5)
    y, x = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return float(x + offset[0]), float(y + offset[1])
