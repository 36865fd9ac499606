"""Image files (PNG, JPEG) read and written with OpenCV."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from camlidar.errors import InputFormatError
from camlidar.io.atomic import write_atomic

__all__ = ["IMAGE_SUFFIXES", "check_image_suffix", "read_image", "write_image", "write_png"]

# The image formats ``write_image`` writes, by file-name suffix (OpenCV's encoders).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def read_image(path: str | Path, grey: bool = False) -> NDArray[np.uint8]:
    """(H, W) grey or (H, W, 3) RGB uint8 pixels of an image file."""
    p = Path(path)
    if not p.is_file():
        raise InputFormatError(f"{p}: no such image file")
    flag = cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_UNCHANGED
    img = cv2.imread(str(p), flag)
    if img is None:
        raise InputFormatError(f"{p}: not a readable image")
    if img.dtype != np.uint8:
        img = (img / 257).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    if img.ndim == 3:
        img = cv2.cvtColor(img[:, :, :3], cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(img)


def check_image_suffix(path: str | Path) -> str:
    """The lower-case suffix of an image file name ``write_image`` can write
    (``IMAGE_SUFFIXES``); InputFormatError for any other, before any work is done."""
    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise InputFormatError(
            f"{path}: expected an image file name ending in {', '.join(IMAGE_SUFFIXES)}"
            + (f", got {Path(path).suffix!r}" if suffix else "")
        )
    return suffix


def write_image(path: str | Path, pixels: NDArray[np.generic], bgr: bool = False) -> Path:
    """Write (H, W) grey or (H, W, 3) uint8 pixels (RGB unless ``bgr``) atomically, in the
    format the file name's suffix names (``IMAGE_SUFFIXES``; float pixels in [0, 1] are
    scaled to uint8)."""
    return _write_encoded(path, pixels, bgr, check_image_suffix(path))


def write_png(path: str | Path, pixels: NDArray[np.generic], bgr: bool = False) -> Path:
    """``write_image`` as PNG, whatever the file name's suffix (datasets name their own
    files)."""
    return _write_encoded(path, pixels, bgr, ".png")


def _write_encoded(path: str | Path, pixels: NDArray[np.generic], bgr: bool,
                   suffix: str) -> Path:
    a = np.asarray(pixels)
    if a.dtype != np.uint8:
        a = np.clip(np.asarray(a, dtype=np.float64) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if a.ndim == 3 and not bgr:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(suffix, a)
    if not ok:
        raise InputFormatError(f"{path}: could not encode the image as {suffix}")
    return write_atomic(path, lambda fh: fh.write(buf.tobytes()))
