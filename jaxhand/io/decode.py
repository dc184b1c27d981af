"""Image decoding shared by the readers: PNG files -> raw depth counts, RGB colour; counts -> mm.

Every failure is a :class:`RecordingError` naming the file and what was found in it, so a bad
frame can be reported (or skipped, ``on_error="skip"``) without guessing.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from jaxhand.io.errors import RecordingError

__all__ = [
    "counts_to_mm",
    "decode_color",
    "decode_depth16",
    "describe_image",
    "read_image",
    "read_text",
]


def read_text(path: Path) -> str:
    """A text file (UTF-8) of a recording; :class:`RecordingError` naming it when it cannot be
    read or is not text."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a text file (not UTF-8)") from None
    except (OSError, ValueError) as e:
        raise RecordingError(
            f"{path}: cannot read file ({getattr(e, 'strerror', None) or e})"
        ) from e


def describe_image(img: np.ndarray) -> str:
    """Short text for an image's type, e.g. ``'8-bit (uint8), 3 channels, 64x48'``."""
    channels = 1 if img.ndim == 2 else img.shape[2]
    h, w = img.shape[:2]
    bits = img.dtype.itemsize * 8
    return f"{bits}-bit ({img.dtype}), {channels} channel{'s' if channels != 1 else ''}, {w}x{h}"


_PNG = b"\x89PNG\r\n\x1a\n"


def read_image(path: Path) -> np.ndarray:
    """Decode an image file as stored (``cv2.IMREAD_UNCHANGED``), channel order as OpenCV's.

    Raises :class:`RecordingError` naming the file when it is missing, empty, truncated or not
    an image (``cv2`` returns None for those; that is checked here), or named ``.png`` and not
    a PNG (a lossy JPEG decodes, but cannot hold depth).
    """
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except (OSError, ValueError) as e:  # ValueError: a name with a NUL byte in it
        raise RecordingError(
            f"{path}: cannot read file ({getattr(e, 'strerror', None) or e})"
        ) from e
    head = data[:8].tobytes()
    if Path(path).suffix.lower() == ".png" and data.size and head != _PNG:
        what = " (it is a JPEG)" if head[:3] == b"\xff\xd8\xff" else ""
        raise RecordingError(f"{path}: not a PNG{what}: depth and colour must be PNG images")
    img = None
    if data.size:
        try:
            img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            img = None
    if img is None:
        raise RecordingError(f"{path}: unreadable image (empty, truncated or not a PNG)")
    return img


def decode_depth16(img: np.ndarray, path: Path | str) -> np.ndarray:
    """Check that ``img`` is a 16-bit single-channel depth image and return it (raw counts)."""
    if img.ndim != 2 or img.dtype != np.uint16:
        raise RecordingError(
            f"{path}: depth must be a 16-bit single-channel PNG, got {describe_image(img)}"
        )
    return img


def decode_color(img: np.ndarray, path: Path | str) -> np.ndarray:
    """OpenCV image (grey, BGR or BGRA, 8-bit) -> uint8 (H, W, 3) RGB."""
    if img.dtype != np.uint8:
        raise RecordingError(f"{path}: colour must be an 8-bit image, got {describe_image(img)}")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    raise RecordingError(f"{path}: colour must have 1, 3 or 4 channels, got {describe_image(img)}")


def counts_to_mm(raw: np.ndarray, unit_mm: float) -> np.ndarray:
    """Raw depth counts -> float32 mm; NaN, inf and negative values become 0 (no data)."""
    raw = np.asarray(raw)
    with np.errstate(over="ignore", invalid="ignore"):  # beyond float32: inf, set to 0 below
        d = raw.astype(np.float32)
        inv = 1.0 / unit_mm
        if abs(inv - round(inv)) < 1e-9:  # 0.2 mm -> divide by 5 exactly
            if round(inv) != 1:
                d /= np.float32(round(inv))
        else:
            d *= np.float32(unit_mm)
    if raw.dtype.kind in "fi" or unit_mm > 1:
        d[~np.isfinite(d) | (d < 0)] = 0.0
    return d
