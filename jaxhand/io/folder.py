"""Folder reader: the native recording folder, and a flat folder of numbered depth PNGs.

- ``native`` (docs/design.md, "Recording folder"): ``REC/depth/NNNNNN.png`` (uint16 counts),
  optional ``color/`` (same names), ``camera.json``, ``timestamps.csv``, ``init.json``,
  ``groundtruth/keypoints.npy``.
- ``folder``: numbered 16-bit depth PNGs side by side (``0.png``, ``30.png``, ...), e.g. the
  SR305 sequences (open them with ``intrinsics=SR305``); optional ``camera.json``,
  ``timestamps.csv``, ``init.json`` beside them. No colour.

Frame numbers are those of the file names. Without camera.json the Kinect v1 default is used,
with a :class:`~jaxhand.io.errors.MissingIntrinsicsWarning`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from jaxhand.camera import KINECT_V1, REALSENSE_SR305, Intrinsics
from jaxhand.io.decode import counts_to_mm, decode_depth16, read_image
from jaxhand.io.errors import RecordingError
from jaxhand.io.frame import Frame
from jaxhand.io.reader import Reader

__all__ = ["SR305", "FolderRecording"]

SR305 = REALSENSE_SR305
"""Intel RealSense SR305 of the ``sr305_lada_custom`` sequences: ``camera.REALSENSE_SR305``."""

_NUM_RE = re.compile(r"^[0-9]+$")


def is_png(name: str) -> bool:
    return name.lower().endswith(".png")


def numbered_png(name: str) -> bool:
    """Whether ``name`` is a number followed by ``.png`` (``000007.png``, ``30.png``)."""
    return is_png(name) and bool(_NUM_RE.match(name[:-4]))


class FolderRecording(Reader):
    """Native folder (``depth/`` + ``color/``) or a flat folder of numbered depth PNGs."""

    def __init__(
        self,
        path: Path,
        *,
        flat: bool,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
    ) -> None:
        super().__init__(path, on_error=on_error, fps=fps)
        self.format = "folder" if flat else "native"
        depth_dir = self.path if flat else self.path / "depth"
        names = sorted(e.name for e in os.scandir(depth_dir) if e.is_file() and is_png(e.name))
        if flat:
            names = [n for n in names if numbered_png(n)]
        if not names:
            raise RecordingError(f"{depth_dir}: no depth PNGs")
        numbered = all(numbered_png(n) for n in names)
        if numbered:
            names.sort(key=lambda n: (int(n[:-4]), n))
            indices = [int(n[:-4]) for n in names]
        else:  # names that are not numbers: sorted by name, numbered by position
            indices = list(range(len(names)))
        self._files = [depth_dir / n for n in names]
        self._set_indices(indices, numbered=numbered)

        color_dir = self.path / "color"
        self._colors: list[Path | None] = [None] * len(names)
        if not flat and color_dir.is_dir():
            have = {e.name for e in os.scandir(color_dir) if e.is_file()}
            self._colors = [color_dir / n if n in have else None for n in names]
            self._has_color = any(c is not None for c in self._colors)

        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=self.path / "camera.json",
            default=KINECT_V1,
            default_name="Kinect v1",
            missing=f"{self.path}: no camera.json",
        )
        self._timestamps_from(self.path / "timestamps.csv")
        self._load_extras(self.path)

    def _depth_path(self, pos: int) -> str:
        return str(self._files[pos])

    def _read_raw(self, pos: int) -> np.ndarray:
        p = self._files[pos]
        return decode_depth16(read_image(p), p)

    def _load(self, pos: int) -> Frame:
        dpath = str(self._files[pos])
        raw = self._read_raw(pos)
        self._check_depth_shape(raw, dpath)
        color, flags = self._read_color(pos, self._colors[pos], dpath, raw.shape)
        return Frame(
            index=self._indices[pos],
            timestamp=float(self._timestamps[pos]),
            depth_mm=counts_to_mm(raw, self.depth_unit_mm),
            color=color,
            depth_path=dpath,
            flags=flags,
        )
