"""Image files and their own geo-reference: GeoTIFF tags, or a world file beside a plain image.

A TIFF is read with rasterio (GDAL): its GeoTIFF transform and CRS, then its bands as RGB. Other
images (JPEG, PNG, ...) are decoded by `decode_image`; their geo-reference is a world file
beside them (`tile.jgw`, `tile.pgw`, `tile.tfw`, `tile.jpgw`, ... or `tile.wld`). A transform
without a CRS (a world file, a TIFF without GeoKeys) takes the CRS of a `.prj` or `.aux.xml`
beside the image, else EPSG:4326 when its corners are degrees (a note says so), else the file is
refused. `read_info` reads headers only, never the pixels. `open_image` gives a TIFF as a
source read a window at a time (an orthomosaic of any size in the memory of one window; its
areas without data from a mask read at most MASK_SIDE_PX a side) and decodes other images
whole; `read_overview` reads an image shrunk to a size, for pictures.
"""
import contextlib
import math
import warnings
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import rasterio
from PIL import Image
from pyproj import CRS
from pyproj.exceptions import CRSError
from rasterio.enums import ColorInterp, MaskFlags, Resampling
from rasterio.errors import NotGeoreferencedWarning, RasterioError
from rasterio.windows import Window as RasterWindow
from vlpa_planning.errors import PlanningError
from vlpa_planning.geo import AffineGeoReference, AnyGeoReference, corner_mismatch_px

from vlpa_perception.area import ArraySource, ImageSource, Window
from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.pointing.image import MAX_SIDE_PX, decode_image

# Two references of one image agree when they put every corner within this of each other.
MAX_MISMATCH_PX = 0.5
GEOREF_SOURCES = 'GeoTIFF tags, or a world file (.jgw, .pgw, .tfw, .wld) beside it'
_TIFF_MAGIC = (b'II*\x00', b'MM\x00*', b'II+\x00', b'MM\x00+')
# The largest TIFF `open_image` takes by default: 1 Gpx, about 32000 px square.
MAX_AREA_PX = 1 << 30
# The mask of an area's missing data is read shrunk to at most this a side.
MASK_SIDE_PX = 4096
GDAL_CACHE_BYTES = 64 << 20


@dataclass(frozen=True)
class RasterInfo:
    """What an image file's header and sidecars say. `georef` is None when it has none;
    `source` says where it came from; `notes` are worth telling the user (assumed CRS, nodata).
    `no_data`: the areas without data (nodata value or alpha 0) as NoData outlines, once the
    pixels are read."""

    path: str
    width_px: int
    height_px: int
    georef: AffineGeoReference | None
    source: str = ''
    notes: tuple[str, ...] = ()
    no_data: tuple['NoData', ...] = ()


@dataclass(frozen=True, eq=False)
class NoData:
    """One connected area without imagery: its outline (N x 2 pixel x, y) and a pixel inside it,
    the farthest from its edge."""

    outline: np.ndarray
    inside: tuple[float, float]


def no_data_areas(valid: np.ndarray, min_area_px: int = 16) -> tuple[NoData, ...]:
    """The areas where `valid` is False, each as a NoData; specks under `min_area_px` pixels
    (compression noise at a mask's edge) are left out. Work per area stays in its bounding
    box."""
    missing = (~valid).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(missing, connectivity=8)
    areas = []
    for index in range(1, count):
        x, y, w, h, area = stats[index]
        if area < min_area_px:
            continue
        # a one-pixel frame, so an area touching the image's edge gets a closed outline
        box = np.pad((labels[y:y + h, x:x + w] == index).astype(np.uint8), 1)
        contours, _ = cv2.findContours(box, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        contour = cv2.approxPolyDP(max(contours, key=cv2.contourArea), 1.0, True)
        outline = contour.reshape(-1, 2).astype(np.float64) + (x - 1, y - 1)
        outline[:, 0] = np.clip(outline[:, 0], 0.0, valid.shape[1] - 1.0)
        outline[:, 1] = np.clip(outline[:, 1], 0.0, valid.shape[0] - 1.0)
        depth = cv2.distanceTransform(box, cv2.DIST_L2, 3)
        row, col = np.unravel_index(int(np.argmax(depth)), depth.shape)
        if len(outline) >= 3:
            areas.append(NoData(outline, (float(x + col - 1), float(y + row - 1))))
    return tuple(areas)


def read_info(path: str | Path) -> RasterInfo:
    """Size and geo-reference of an image file, from its header and sidecars only.

    Raises PerceptionError(BAD_IMAGE) naming the reason for an unreadable or unsupported file.
    """
    path = Path(path)
    if _is_tiff(path):
        with _open_tiff(path) as dataset:
            return _tiff_info(path, dataset)
    try:
        with Image.open(path) as header:
            width, height = header.size
    except Image.DecompressionBombError as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE, f'{path}: {exc}') from exc
    except (OSError, ValueError, SyntaxError) as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{path}: not an image whose header can be read ({exc})') from exc
    return _world_file_info(path, width, height)


def read_image(path: str | Path, max_side_px: int = MAX_SIDE_PX
               ) -> tuple[np.ndarray, RasterInfo]:
    """The RGB uint8 pixels of an image file and its `RasterInfo`. A TIFF larger than
    `max_side_px` a side is refused before its pixels are read. BAD_IMAGE on any failure."""
    path = Path(path)
    if not _is_tiff(path):
        image = decode_image(path, max_side_px)
        return image, _world_file_info(path, image.shape[1], image.shape[0])
    with _open_tiff(path) as dataset:
        info = _tiff_info(path, dataset)
        if max(info.width_px, info.height_px) > max_side_px:
            raise PerceptionError(
                PerceptionCode.BAD_IMAGE,
                f'{path}: the header says {info.width_px}x{info.height_px} px, larger than '
                f'{max_side_px} px a side (refused before reading)')
        try:
            image, valid = _masked_rgb(dataset, _rgb_bands(path, dataset))
        except RasterioError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                  f'{path}: unreadable pixels ({exc})') from exc
    return image, _with_no_data(path, info, valid)


class RasterSource:
    """A TIFF's RGB pixels, read a window at a time (the file opened per read, so windows may
    be read from several threads); pixels without data read black."""

    def __init__(self, path: Path, width: int, height: int, bands: list[int]):
        self.path, self.width, self.height, self._bands = path, width, height, bands

    def read(self, window: Window) -> np.ndarray:
        area = RasterWindow(window.x, window.y, window.width, window.height)
        try:
            with _open_tiff(self.path) as dataset:
                return _masked_rgb(dataset, self._bands, area)[0]
        except RasterioError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                  f'{self.path}: unreadable pixels ({exc})') from exc


def open_image(path: str | Path, max_area_px: int = MAX_AREA_PX
               ) -> tuple[ImageSource, RasterInfo]:
    """An image file as a source of windows, and its `RasterInfo` (its areas without data
    included). A TIFF is read only a window at a time and refused past `max_area_px` pixels;
    other formats are decoded whole (at most MAX_SIDE_PX a side: convert a larger one to a
    GeoTIFF). BAD_IMAGE on any failure."""
    path = Path(path)
    if not _is_tiff(path):
        image, info = read_image(path)
        return ArraySource(image), info
    with _open_tiff(path) as dataset:
        info = _tiff_info(path, dataset)
        pixels = info.width_px * info.height_px
        if pixels > max_area_px:
            raise PerceptionError(
                PerceptionCode.BAD_IMAGE,
                f'{path}: {info.width_px}x{info.height_px} px ({pixels / 1e6:.0f} Mpx), more '
                f'than the {max_area_px / 1e6:.0f} Mpx an area may have (max_area_px)')
        bands = _rgb_bands(path, dataset)
        try:
            info = _with_no_data(path, info, _shrunk_mask(dataset))
        except RasterioError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                  f'{path}: unreadable mask ({exc})') from exc
    return RasterSource(path, info.width_px, info.height_px, bands), info


def read_overview(path: str | Path, max_side_px: int) -> np.ndarray:
    """The RGB pixels of an image file shrunk (by area averaging) to at most `max_side_px` a
    side, never larger than the file; a TIFF is shrunk as it is read. BAD_IMAGE on failure."""
    path = Path(path)
    if not _is_tiff(path):
        image = decode_image(path)
        factor = max(image.shape[:2]) / max_side_px
        if factor <= 1.0:
            return image
        size = (max(1, round(image.shape[1] / factor)), max(1, round(image.shape[0] / factor)))
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    with _open_tiff(path) as dataset:
        factor = max(1.0, max(dataset.width, dataset.height) / max_side_px)
        shape = (max(1, round(dataset.height / factor)), max(1, round(dataset.width / factor)))
        try:
            image = dataset.read(_rgb_bands(path, dataset), out_shape=(3,) + shape,
                                 resampling=Resampling.average)
        except RasterioError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                  f'{path}: unreadable pixels ({exc})') from exc
    return np.ascontiguousarray(np.moveaxis(image, 0, -1))


def _shrunk_mask(dataset) -> np.ndarray:
    """Where the dataset has data, read at most MASK_SIDE_PX a side (all True without a
    nodata value or an alpha band, read nothing)."""
    if all(MaskFlags.all_valid in flags for flags in dataset.mask_flag_enums):
        return np.ones((1, 1), bool)
    factor = math.ceil(max(dataset.width, dataset.height) / MASK_SIDE_PX)
    shape = (math.ceil(dataset.height / factor), math.ceil(dataset.width / factor))
    return dataset.dataset_mask(out_shape=shape) > 0


def _with_no_data(path: Path, info: RasterInfo, valid: np.ndarray) -> RasterInfo:
    """`info` with the areas where `valid` (the image's mask, maybe shrunk) is False."""
    masked = 1.0 - float(np.count_nonzero(valid)) / valid.size
    if not masked:
        return info
    factor = np.array([info.width_px / valid.shape[1], info.height_px / valid.shape[0]])
    areas = no_data_areas(valid)
    if not np.allclose(factor, 1.0):
        areas = tuple(NoData(np.clip((a.outline + 0.5) * factor - 0.5, 0.0,
                                     [info.width_px - 1.0, info.height_px - 1.0]),
                             tuple((np.array(a.inside) + 0.5) * factor - 0.5))
                      for a in areas)
    return replace(info, no_data=areas, notes=info.notes + (
        f'{100.0 * masked:.3g} % of {path.name} has no data (nodata or transparent): kept '
        'out of the route as "no imagery" areas, read as black by the backend',))


def resolve_georef(given: AnyGeoReference | None, info: RasterInfo,
                   what: str = "the request's georef") -> AnyGeoReference | None:
    """The geo-reference to use: the file's own when it has one, else `given` (None when
    neither). INVALID_INPUT, naming both, when `given` contradicts the file's by more than
    MAX_MISMATCH_PX at a corner."""
    if info.georef is None:
        return given
    if given is not None:
        mismatch = corner_mismatch_px(info.georef, given)
        if not mismatch <= MAX_MISMATCH_PX:
            north, west, south, east = info.georef.bounds_latlon()
            raise PerceptionError(
                PerceptionCode.INVALID_INPUT,
                f'{what} contradicts the geo-reference of {info.path} ({info.source}, '
                f'{_crs_name(info.georef.crs)}, bounding box N {north:.6f} W {west:.6f} '
                f'S {south:.6f} E {east:.6f}): a corner lies {mismatch:.1f} px from where the '
                f'file puts it (at most {MAX_MISMATCH_PX} px); leave {what} out to use the '
                "file's")
    return info.georef


def _is_tiff(path: Path) -> bool:
    try:
        with open(path, 'rb') as handle:
            return handle.read(4) in _TIFF_MAGIC
    except OSError as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE, f'cannot read {path}: {exc}') from exc


@contextlib.contextmanager
def _open_tiff(path: Path):
    # GDAL's block cache would otherwise grow to 5 % of the machine's memory on a large read
    with rasterio.Env(GDAL_CACHEMAX=GDAL_CACHE_BYTES):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore', NotGeoreferencedWarning)
                # The file's own tags only: world files and .aux.xml are read here, as for
                # any image.
                dataset = rasterio.open(path, driver='GTiff', GEOREF_SOURCES='INTERNAL')
        except RasterioError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                  f'{path}: not a readable TIFF ({exc})') from exc
        with dataset:
            yield dataset


def _tiff_info(path: Path, dataset) -> RasterInfo:
    width, height = dataset.width, dataset.height
    if dataset.transform.is_identity and dataset.crs is None:
        if dataset.gcps[0] or dataset.rpcs:
            raise PerceptionError(
                PerceptionCode.BAD_IMAGE,
                f'{path}: georeferenced by ground control points or RPCs only, which vlpa does '
                'not read: warp it onto a transform first (gdalwarp)')
        return _world_file_info(path, width, height)
    crs = CRS.from_wkt(dataset.crs.to_wkt()) if dataset.crs is not None else None
    return _georeferenced(path, width, height, dataset.transform.to_gdal(), crs, 'GeoTIFF tags')


def _masked_rgb(dataset, bands: list[int], window: RasterWindow | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """The RGB pixels of `bands` (of the window, or all), black where there is no data, and
    the mask of the pixels with data."""
    image = np.ascontiguousarray(np.moveaxis(dataset.read(bands, window=window), 0, -1))
    valid = dataset.dataset_mask(window=window) > 0
    image[~valid] = 0
    return image, valid


def _rgb_bands(path: Path, dataset) -> list[int]:
    """The band numbers to read as R, G, B (grey: the first, thrice); BAD_IMAGE for samples
    other than 8-bit and for palettes."""
    if set(dataset.dtypes) != {'uint8'}:
        raise PerceptionError(
            PerceptionCode.BAD_IMAGE,
            f'{path}: {"/".join(sorted(set(dataset.dtypes)))} samples; vlpa reads 8-bit images '
            '(convert with gdal_translate -ot Byte -scale)')
    colours = dataset.colorinterp
    if colours[0] == ColorInterp.palette:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{path}: a palette image; vlpa reads grey or RGB bands (expand '
                              'it with gdal_translate -expand rgb)')
    if dataset.count >= 3:
        named = [colours.index(c) + 1 if c in colours else None
                 for c in (ColorInterp.red, ColorInterp.green, ColorInterp.blue)]
        return named if None not in named else [1, 2, 3]
    return [1, 1, 1]


def _world_file_info(path: Path, width: int, height: int) -> RasterInfo:
    world = _world_file(path)
    if world is None:
        return RasterInfo(str(path), width, height, None)
    try:
        values = [float(v) for v in world.read_text().split()]
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{world}: not a readable world file ({exc})') from exc
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{world}: a world file holds 6 numbers, it has {len(values)}')
    a, d, b, e, c, f = values
    # A world file places the centre of the top-left pixel; GDAL's transform its outer corner.
    transform = (c - 0.5 * a - 0.5 * b, a, b, f - 0.5 * d - 0.5 * e, d, e)
    return _georeferenced(path, width, height, transform, None, f'world file {world.name}')


def _world_file(path: Path) -> Path | None:
    ext = path.suffix[1:]
    if not ext:
        return None
    for name in (ext[0] + ext[-1] + 'w', ext + 'w', 'wld'):
        for candidate in (name.lower(), name.upper()):
            world = path.with_suffix('.' + candidate)
            if world.is_file():
                return world
    return None


def _georeferenced(path: Path, width: int, height: int, transform, crs: CRS | None,
                   source: str) -> RasterInfo:
    notes = ()
    if crs is None:
        crs, where = _sidecar_crs(path)
        if crs is None:
            notes = (f'{path.name}: {source} names no CRS and no .prj or .aux.xml is beside it: '
                     'read as EPSG:4326 degrees',)
            crs = CRS.from_epsg(4326)
        source = f'{source}, CRS from {where}' if where else source
    try:
        georef = AffineGeoReference(_crs_text(crs), transform, width, height)
    except PlanningError as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{path}: unusable geo-reference ({source}): {exc.message}') from exc
    return RasterInfo(str(path), width, height, georef, source, notes)


def _sidecar_crs(path: Path) -> tuple[CRS | None, str]:
    prj = path.with_suffix('.prj')
    aux = path.with_name(path.name + '.aux.xml')
    try:
        if prj.is_file():
            return CRS.from_user_input(prj.read_text().strip()), prj.name
        if aux.is_file():
            srs = ElementTree.parse(aux).getroot().findtext('SRS')
            if srs:
                return CRS.from_user_input(srs.strip()), aux.name
    except (OSError, UnicodeDecodeError, ElementTree.ParseError, CRSError) as exc:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{path}: unreadable CRS beside it ({exc})') from exc
    return None, ''


def _crs_text(crs: CRS) -> str:
    """'EPSG:32616' when the CRS is exactly an authority's, else its WKT."""
    authority = crs.to_authority(min_confidence=100)
    return ':'.join(authority) if authority else crs.to_wkt()


def _crs_name(text: str) -> str:
    return text if len(text) < 40 else CRS.from_user_input(text).name
