""":class:`Recording`, the base class every reader subclasses, and what a user gets back.

A recording is read lazily, one frame's files at a time, in reading order. A reader (one module
per layout: ``folder``, ``tum``, ``nyu``, ``npz``) fills in the frame numbers, timestamps and
intrinsics in its ``__init__`` with the ``_set_*`` helpers below and implements ``_load(pos)``;
frame access, ``on_error`` handling, metadata and :meth:`Recording.summary` are shared.
Readers of image files start from :class:`jaxhand.io.reader.Reader`, which adds intrinsics
resolution and timestamps.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.io.decode import decode_color, read_image, read_text
from jaxhand.io.errors import GapWarning, RecordingError, UnreadableFrameWarning
from jaxhand.io.frame import Frame
from jaxhand.io.intrinsics import intrinsics_text
from jaxhand.io.keypoints import check_keypoints_array, parse_init
from jaxhand.io.numbering import format_gaps, index_gaps

__all__ = ["Recording"]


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
    intrinsics_assumed : bool
        True when nothing said the camera and a default was assumed (a
        :class:`~jaxhand.io.errors.MissingIntrinsicsWarning` was given).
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
        self.intrinsics_assumed = False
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
                obj = json.loads(read_text(init_path))
            except (json.JSONDecodeError, RecursionError) as e:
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
