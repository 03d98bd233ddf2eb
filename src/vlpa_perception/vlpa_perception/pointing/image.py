"""Image decoding and validation for the pointing backends (RGB, HxWx3, uint8)."""
import io
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from ..errors import PerceptionCode, PerceptionError

MAX_SIDE_PX = 8192
MAX_FILE_BYTES = 64 * 1024 * 1024


def validate_image(image, max_side_px: int = MAX_SIDE_PX) -> np.ndarray:
    """Return ``image`` if it is a non-empty HxWx3 uint8 array no larger than max_side_px a side.

    Raises PerceptionError(BAD_IMAGE) naming what is wrong otherwise.
    """
    if not isinstance(image, np.ndarray):
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'image must be a numpy array, got {type(image).__name__}')
    if image.dtype != np.uint8:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'image dtype must be uint8, got {image.dtype}')
    if image.ndim != 3 or image.shape[2] != 3:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'image must be HxWx3 (RGB), got shape {image.shape}')
    height, width = image.shape[:2]
    if height == 0 or width == 0:
        raise PerceptionError(PerceptionCode.BAD_IMAGE, f'image is empty ({width}x{height})')
    if max(height, width) > max_side_px:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'image is {width}x{height}, larger than {max_side_px} px a side')
    return image


def decode_image(source: bytes | str | Path, max_side_px: int = MAX_SIDE_PX) -> np.ndarray:
    """Decode encoded image bytes (PNG, JPEG, ...) or an image file into an RGB uint8 array.

    Raises PerceptionError(BAD_IMAGE) for a missing, unreadable, oversized or corrupt input.
    """
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            size = path.stat().st_size
            if size > MAX_FILE_BYTES:
                raise PerceptionError(PerceptionCode.BAD_IMAGE,
                                      f'{path}: {size} bytes, more than {MAX_FILE_BYTES}')
            data = path.read_bytes()
        except OSError as exc:
            raise PerceptionError(PerceptionCode.BAD_IMAGE, f'cannot read {path}: {exc}') from exc
        where = str(path)
    elif isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        where = f'{len(data)} bytes'
    else:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'image source must be bytes or a path, got {type(source).__name__}')
    if not data:
        raise PerceptionError(PerceptionCode.BAD_IMAGE, f'{where}: empty input')
    size = _header_size(data, where)
    if size is not None and max(size) > max_side_px:
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{where}: the header says {size[0]}x{size[1]} px, larger than '
                              f'{max_side_px} px a side (refused before decoding)')
    try:
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    except cv2.error as exc:  # e.g. a header past OpenCV's own pixel limit
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{where}: not a decodable image ({exc.err or exc})') from exc
    if bgr is None:
        raise PerceptionError(PerceptionCode.BAD_IMAGE, f'{where}: not a decodable image')
    return validate_image(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), max_side_px)


def _header_size(data: bytes, where: str) -> tuple[int, int] | None:
    """(width, height) from the header alone, any format Pillow knows (it parses headers
    lazily), so a decompression bomb is refused before a pixel is decoded; None when Pillow
    cannot tell (OpenCV then decides)."""
    try:
        with Image.open(io.BytesIO(data)) as header:
            return header.size
    except Image.DecompressionBombError as exc:  # past Pillow's own limit, far past ours
        raise PerceptionError(PerceptionCode.BAD_IMAGE,
                              f'{where}: {exc} (refused before decoding)') from exc
    except (OSError, ValueError, SyntaxError):
        return None
