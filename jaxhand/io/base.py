"""Pieces every recording reader shares: :class:`Frame`, :class:`Recording`, errors, PNG decoding.

A reader turns a layout on disk (native folder, TUM RGB-D, NYU, ``.npz``) into the one model of
DESIGN.md: frames of depth in millimetres (float32, 0 = no data) with optional registered RGB
colour, a timestamp in seconds and the frame's own number, plus the camera intrinsics of the whole
recording. Frames are read lazily, one frame's files at a time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from jaxhand.camera import Intrinsics

__all__ = [
    "Frame",
    "GapWarning",
    "MissingIntrinsicsWarning",
    "Recording",
    "RecordingError",
    "RecordingWarning",
    "UnreadableFrameWarning",
]

N_KEYPOINTS = 21


class RecordingError(ValueError):
    """A recording, or one of its files, is malformed; the message names the file."""


class RecordingWarning(UserWarning):
    """Base class of the warnings the readers give."""


class MissingIntrinsicsWarning(RecordingWarning):
    """A recording has no intrinsics of its own (no camera.json); a default is used."""


class GapWarning(RecordingWarning):
    """The numbering of a recording's frames has gaps (frames missing in between)."""


class UnreadableFrameWarning(RecordingWarning):
    """A frame could not be read and was replaced by an empty frame (``on_error="skip"``)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a recording.

    Attributes
    ----------
    index : int
        The frame's own number, true to the file numbering (``000007.png`` -> 7).
    timestamp : float
        Time in seconds (from the recording's timestamps, else ``index / fps``).
    depth_mm : np.ndarray
        float32 (H, W) depth in millimetres; 0 = no measurement.
    color : np.ndarray or None
        uint8 (H, W, 3) RGB colour registered to depth, or None.
    depth_path : str or None
        File the depth came from (None for ``.npz``).
    flags : tuple of str
        ``("unreadable",)`` for a frame that could not be read (its depth is all zeros),
        ``("color_unreadable",)`` / ``("missing_color",)`` when only its colour is lost.
    """

    index: int
    timestamp: float
    depth_mm: np.ndarray
    color: np.ndarray | None = None
    depth_path: str | None = None
    flags: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True unless the frame's depth could not be read."""
        return "unreadable" not in self.flags

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (H, W)."""
        return self.depth_mm.shape


# ----------------------------------------------------------------------------- image decoding


def describe_image(img: np.ndarray) -> str:
    """Short text for an image's type, e.g. ``'8-bit (uint8), 3 channels, 64x48'``."""
    channels = 1 if img.ndim == 2 else img.shape[2]
    h, w = img.shape[:2]
    bits = img.dtype.itemsize * 8
    return f"{bits}-bit ({img.dtype}), {channels} channel{'s' if channels != 1 else ''}, {w}x{h}"


def read_image(path: Path) -> np.ndarray:
    """Decode an image file as stored (``cv2.IMREAD_UNCHANGED``), channel order as OpenCV's.

    Raises :class:`RecordingError` naming the file when it is missing, empty, truncated or not
    an image (``cv2`` returns None for those; that is checked here).
    """
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as e:
        raise RecordingError(f"{path}: cannot read file ({e.strerror or e})") from e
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


def decode_nyu_depth(img: np.ndarray, path: Path | str) -> np.ndarray:
    """NYU hand dataset encoding: depth_mm = G << 8 | B of an 8-bit RGB PNG -> uint16 (H, W)."""
    if img.ndim != 3 or img.shape[2] < 3 or img.dtype != np.uint8:
        raise RecordingError(
            f"{path}: NYU depth must be an 8-bit RGB PNG (depth = G<<8 | B), "
            f"got {describe_image(img)}"
        )
    # OpenCV order is BGR: channel 0 = B, channel 1 = G.
    return (img[..., 1].astype(np.uint16) << 8) | img[..., 0].astype(np.uint16)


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
    d = raw.astype(np.float32)
    inv = 1.0 / unit_mm
    if abs(inv - round(inv)) < 1e-9:  # 0.2 mm -> divide by 5 exactly
        if round(inv) != 1:
            d /= np.float32(round(inv))
    else:
        d *= np.float32(unit_mm)
    if raw.dtype.kind in "fi":
        d[~np.isfinite(d) | (d < 0)] = 0.0
    return d


# ----------------------------------------------------------------------------- helpers


def index_gaps(indices: Sequence[int]) -> tuple[int, list[tuple[int, int]]]:
    """Step and missing ranges of a numbered sequence.

    The step is the greatest common divisor of the differences between consecutive numbers
    (1 for 0, 1, 2, ...; 20 for a sequence saved every 20th frame). A gap is an inclusive range
    ``(first_missing, last_missing)`` of numbers on that step that have no frame.
    """
    idx = np.asarray(indices, dtype=np.int64)
    if idx.size < 2:
        return 1, []
    d = np.diff(idx)
    step = int(np.gcd.reduce(d))
    if step <= 0:
        return 1, []
    big = np.nonzero(d > step)[0]
    return step, [(int(idx[k] + step), int(idx[k + 1] - step)) for k in big]


def format_gaps(gaps: Sequence[tuple[int, int]], limit: int = 10) -> str:
    """``[(3, 4), (7, 7)]`` -> ``'3-4, 7'`` (at most ``limit`` ranges, then a count)."""
    if not gaps:
        return "none"
    parts = [f"{a}" if a == b else f"{a}-{b}" for a, b in gaps[:limit]]
    if len(gaps) > limit:
        parts.append(f"... ({len(gaps)} gaps in all)")
    return ", ".join(parts)


def parse_init(obj: Any, where: str, indices: Sequence[int] | None = None) -> dict:
    """Validate an ``init.json`` object: ``frame`` int, ``keypoints_mm`` 21 x 3 finite numbers.

    Returns the dictionary with ``keypoints_mm`` as a float64 (21, 3) array in mm.
    """
    if not isinstance(obj, dict):
        raise RecordingError(f"{where}: must be a JSON object, got {type(obj).__name__}")
    frame = obj.get("frame")
    if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
        raise RecordingError(f"{where}: 'frame' must be an integer, got {frame!r}")
    if "keypoints_mm" not in obj:
        raise RecordingError(f"{where}: no 'keypoints_mm' (21 x 3 numbers, mm)")
    try:
        kp = np.asarray(obj["keypoints_mm"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{where}: 'keypoints_mm' must be 21 x 3 numbers ({e})") from e
    if kp.shape != (N_KEYPOINTS, 3):
        raise RecordingError(
            f"{where}: 'keypoints_mm' must be {N_KEYPOINTS} x 3 numbers, got shape {kp.shape}"
        )
    if not np.isfinite(kp).all():
        raise RecordingError(f"{where}: 'keypoints_mm' has non-finite values")
    frame = int(frame)
    if indices is not None and frame not in set(indices):
        raise RecordingError(
            f"{where}: 'frame' {frame} is not a frame of the recording "
            f"(frames {min(indices)}..{max(indices)})"
        )
    return {**obj, "frame": frame, "keypoints_mm": kp}


def check_keypoints_array(arr: np.ndarray, where: str, n_frames: int | None = None) -> None:
    """Check a ground-truth keypoint array: shape (T, 21, 3), T = ``n_frames`` if given."""
    if arr.ndim != 3 or arr.shape[1:] != (N_KEYPOINTS, 3):
        raise RecordingError(f"{where}: keypoints must be (T, 21, 3), got shape {arr.shape}")
    if n_frames is not None and arr.shape[0] != n_frames:
        raise RecordingError(
            f"{where}: keypoints have {arr.shape[0]} rows, the recording has {n_frames} frames "
            "(one row per frame, in reading order)"
        )


def fit_intrinsics(
    intr: Intrinsics, shape: tuple[int, int], *, is_default: bool, where: str, source: str
) -> tuple[Intrinsics, str | None]:
    """Make intrinsics agree with the image size ``shape`` = (H, W).

    Intrinsics of the recording itself (camera.json, given by the caller) that disagree are an
    error. A built-in default is scaled to the image size when the aspect ratio matches (a
    resized image of the same camera), else it is re-centred. Returns the intrinsics and a note
    describing the change (None when there was none).
    """
    h, w = shape
    if (intr.height, intr.width) == (h, w):
        return intr, None
    if not is_default:
        raise RecordingError(
            f"{where}: images are {w}x{h} but the intrinsics ({source}) are for "
            f"{intr.width}x{intr.height}"
        )
    sx, sy = w / intr.width, h / intr.height
    if math.isclose(sx, sy, rel_tol=1e-6):
        out = dataclasses.replace(intr.scaled(sx), width=w, height=h)
        note = f"scaled by {sx:g} to the {w}x{h} images (fx={out.fx:g}, fy={out.fy:g})"
    else:
        out = dataclasses.replace(intr, width=w, height=h, cx=(w - 1) / 2, cy=(h - 1) / 2)
        note = f"principal point moved to the centre of the {w}x{h} images"
    return out, note


def intrinsics_text(intr: Intrinsics) -> str:
    return f"fx={intr.fx:g} fy={intr.fy:g} cx={intr.cx:g} cy={intr.cy:g}"


# ----------------------------------------------------------------------------- Recording


class Recording:
    """A recording opened for lazy, frame-by-frame reading (see :func:`open_recording`).

    Attributes
    ----------
    path : Path
        What was opened (folder or file).
    format : str
        ``"native"``, ``"folder"``, ``"tum"``, ``"nyu"`` or ``"npz"``.
    intrinsics : Intrinsics
        Intrinsics of the frames as delivered. Frames are already in mm, so its
        ``depth_unit_mm`` is 1.0; the file's own unit is :attr:`depth_unit_mm`.
    source_intrinsics : Intrinsics
        The same with the raw files' ``depth_unit_mm`` (what camera.json says).
    depth_unit_mm : float
        Millimetres per raw depth count in the files.
    intrinsics_source : str
        Where the intrinsics came from (``"camera.json"``, ``"given"``, a default's name).
    fps : float
        Frame rate used for timestamps when the recording has none.
    index_step : int
        Step of the frame numbering (1 unless e.g. every 20th frame was saved).
    """

    format: str = "?"

    def __init__(self, path: Path, *, on_error: str, fps: float) -> None:
        self.path = Path(path)
        self.on_error = on_error
        self.fps = float(fps)
        self.intrinsics: Intrinsics
        self.source_intrinsics: Intrinsics
        self.depth_unit_mm: float = 1.0
        self.intrinsics_source: str = ""
        self.index_step = 1
        self._indices: list[int] = []
        self._timestamps = np.zeros(0)
        self._gaps: list[tuple[int, int]] = []
        self._has_color = False
        self._init: dict | None = None
        self._gt_path: Path | None = None

    # -- set-up helpers for the readers

    def _set_intrinsics(self, intr: Intrinsics, source: str) -> None:
        self.source_intrinsics = intr
        self.depth_unit_mm = intr.depth_unit_mm
        self.intrinsics = dataclasses.replace(intr, depth_unit_mm=1.0)
        self.intrinsics_source = source

    def _set_indices(self, indices: Sequence[int], *, numbered: bool = True) -> None:
        self._indices = [int(i) for i in indices]
        if not self._indices:
            raise RecordingError(f"{self.path}: recording has no frames")
        if len(set(self._indices)) != len(self._indices):
            dup = sorted({i for i in self._indices if self._indices.count(i) > 1})
            raise RecordingError(f"{self.path}: frame numbers occur twice: {dup[:10]}")
        if numbered:
            self.index_step, self._gaps = index_gaps(self._indices)
            if self._gaps:
                step = f" (numbering step {self.index_step})" if self.index_step != 1 else ""
                n_missing = sum((b - a) // self.index_step + 1 for a, b in self._gaps)
                warnings.warn(
                    f"{self.path}: frame numbering has gaps{step}: missing "
                    f"{format_gaps(self._gaps)}"
                    f" ({n_missing} frame{'s' if n_missing != 1 else ''}); reading goes on and "
                    "frame indices stay those of the files",
                    GapWarning,
                    stacklevel=4,
                )

    def _load_extras(self, folder: Path) -> None:
        """Read ``init.json`` and locate ``groundtruth/keypoints.npy`` in ``folder``."""
        init_path = folder / "init.json"
        if init_path.is_file():
            try:
                obj = json.loads(init_path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise RecordingError(f"{init_path}: not valid JSON ({e})") from e
            self._init = parse_init(obj, str(init_path), self._indices)
        gt = folder / "groundtruth" / "keypoints.npy"
        self._gt_path = gt if gt.is_file() else None

    # -- reading

    def _load(self, pos: int) -> Frame:
        """Read the frame at position ``pos`` (raises :class:`RecordingError`)."""
        raise NotImplementedError

    def _depth_path(self, pos: int) -> str | None:
        return None

    def _empty_frame(self, pos: int, flag: str = "unreadable") -> Frame:
        return Frame(
            index=self._indices[pos],
            timestamp=float(self._timestamps[pos]),
            depth_mm=np.zeros(self.intrinsics.shape, np.float32),
            color=None,
            depth_path=self._depth_path(pos),
            flags=(flag,),
        )

    def _get(self, pos: int) -> Frame:
        try:
            return self._load(pos)
        except RecordingError as e:
            if self.on_error == "raise":
                raise
            warnings.warn(
                f"{e}; frame {self._indices[pos]} skipped (zero depth, flag 'unreadable')",
                UnreadableFrameWarning,
                stacklevel=3,
            )
            return self._empty_frame(pos)

    def _read_color(self, pos: int, cpath: Path | None, dpath: str, shape: tuple[int, int]):
        """Colour of frame ``pos`` as uint8 (H, W, 3) RGB, and the flags its absence sets.

        A colour image of another size than the depth is an error naming both files; with
        ``on_error="skip"`` a bad colour image only drops the colour (flag ``color_unreadable``).
        """
        if not self._has_color:
            return None, ()
        if cpath is None:
            return None, ("missing_color",)
        try:
            img = decode_color(read_image(cpath), cpath)
            if img.shape[:2] != shape:
                raise RecordingError(
                    f"colour {cpath} is {img.shape[1]}x{img.shape[0]} but depth {dpath} is "
                    f"{shape[1]}x{shape[0]}: colour and depth must be the same size"
                )
        except RecordingError as e:
            if self.on_error == "raise":
                raise
            warnings.warn(
                f"{e}; frame {self._indices[pos]} keeps its depth, without colour",
                UnreadableFrameWarning,
                stacklevel=4,
            )
            return None, ("color_unreadable",)
        return img, ()

    def _check_depth_shape(self, depth: np.ndarray, where: str) -> None:
        if depth.shape != self.intrinsics.shape:
            h, w = depth.shape[:2]
            raise RecordingError(
                f"{where}: depth is {w}x{h}, the recording is "
                f"{self.intrinsics.width}x{self.intrinsics.height}"
            )

    def __len__(self) -> int:
        return len(self._indices)

    def __iter__(self) -> Iterator[Frame]:
        for pos in range(len(self)):
            yield self._get(pos)

    def __getitem__(self, i: int) -> Frame:
        """The ``i``-th frame in reading order (not the frame numbered ``i``); negative allowed."""
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise TypeError(f"frame position must be an integer, got {type(i).__name__}")
        n = len(self)
        pos = int(i) + n if i < 0 else int(i)
        if not 0 <= pos < n:
            raise IndexError(f"frame position {i} out of range for {n} frames")
        return self._get(pos)

    def position_of(self, index: int) -> int:
        """Reading position of the frame numbered ``index`` (ValueError if there is none)."""
        try:
            return self._indices.index(int(index))
        except ValueError:
            raise ValueError(f"{self.path}: no frame numbered {index}") from None

    def close(self) -> None:
        """Release open resources (only ``.npz`` recordings hold any)."""

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- metadata

    @property
    def indices(self) -> list[int]:
        """Frame numbers in reading order, true to the files."""
        return list(self._indices)

    @property
    def timestamps(self) -> np.ndarray:
        """float64 (T,) timestamps in seconds, in reading order."""
        return self._timestamps.copy()

    @property
    def gaps(self) -> list[tuple[int, int]]:
        """Missing ranges ``(first, last)`` (inclusive, on :attr:`index_step`) of the numbering."""
        return list(self._gaps)

    @property
    def has_color(self) -> bool:
        """Whether the recording has colour images."""
        return self._has_color

    @property
    def init(self) -> dict | None:
        """Parsed ``init.json`` (``frame`` int, ``keypoints_mm`` (21, 3) float mm), or None."""
        if self._init is None:
            return None
        return {**self._init, "keypoints_mm": self._init["keypoints_mm"].copy()}

    def groundtruth_keypoints(self) -> np.ndarray | None:
        """Ground-truth keypoints (T, 21, 3) in mm, NaN where unknown, memory-mapped; or None.

        Row ``t`` belongs to the ``t``-th frame in reading order.
        """
        if self._gt_path is None:
            return None
        try:
            arr = np.load(self._gt_path, mmap_mode="r", allow_pickle=False)
        except (ValueError, OSError) as e:
            raise RecordingError(f"{self._gt_path}: not a readable .npy array ({e})") from e
        check_keypoints_array(arr, str(self._gt_path), len(self))
        return arr

    def _gt_label(self) -> str | None:
        return "groundtruth/keypoints.npy" if self._gt_path is not None else None

    def summary(self) -> str:
        """Multi-line human-readable summary (reads the first frame for its depth range)."""
        intr = self.intrinsics
        idx = self._indices
        step = f", step {self.index_step}" if self.index_step != 1 else ""
        t = self._timestamps
        lines = [
            f"Recording {self.path}",
            f"  format:       {self.format}",
            f"  frames:       {len(self)} (numbers {idx[0]}..{idx[-1]}{step})",
            f"  size:         {intr.width}x{intr.height} px",
            f"  intrinsics:   {intrinsics_text(intr)} ({self.intrinsics_source})",
            f"  depth unit:   {self.depth_unit_mm:g} mm per count in the files",
            f"  colour:       {'yes' if self.has_color else 'no'}",
            f"  gaps:         {format_gaps(self._gaps)}",
            f"  duration:     {t[-1] - t[0]:.3f} s (t = {t[0]:.3f} .. {t[-1]:.3f} s)",
        ]
        try:
            first = self._load(0)
            d = first.depth_mm
            valid = d > 0
            if valid.any():
                lines.append(
                    f"  depth range:  {d[valid].min():.0f}..{d[valid].max():.0f} mm in frame "
                    f"{first.index} ({100 * valid.mean():.1f}% of pixels valid)"
                )
            else:
                lines.append(f"  depth range:  frame {first.index} has no valid depth")
        except RecordingError as e:
            lines.append(f"  depth range:  first frame unreadable ({e})")
        lines.append(
            f"  init pose:    frame {self._init['frame']}" if self._init else "  init pose:    none"
        )
        lines.append(f"  ground truth: {self._gt_label() or 'none'}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"<{type(self).__name__} {self.format} {str(self.path)!r}: {len(self)} frames "
            f"{self.intrinsics.width}x{self.intrinsics.height}"
            f"{', colour' if self.has_color else ''}>"
        )
