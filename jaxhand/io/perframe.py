"""Per-frame folder reader: one sub-folder per frame, ``REC/1/depth.png``, ``REC/2/depth.png``, …

Each sub-folder holds its frame's 16-bit depth PNG, ``depth.png``, and optionally the colour
registered to it, ``color.png`` or ``rgb.png`` (same size); other files in it are ignored (the
hmodel RealSense frames keep a ``mask.png`` and model fits there). Sub-folders named by integers
are frame numbers (gaps warned, as in a numbered folder); other names are sorted naturally
(``2`` before ``10``, ``6`` before ``_4``: by the part before the digits, then the number) and
numbered by position. ``camera.json``, ``timestamps.csv``, ``init.json`` and
``groundtruth/keypoints.npy`` sit at the top, as in the native folder; without camera.json the
Kinect v1 default is assumed with a warning (or the recording refused, the command line's way).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.io.errors import RecordingError
from jaxhand.io.folder import FolderRecording
from jaxhand.io.recording import Recording

__all__ = ["COLOR_NAMES", "DEPTH_NAME", "PerFrameRecording", "frame_folders"]

DEPTH_NAME = "depth.png"
COLOR_NAMES = ("color.png", "rgb.png")
_INT_RE = re.compile(r"^[0-9]+$")
_SPLIT_RE = re.compile(r"^(.*?)([0-9]*)$")


def _natural(name: str) -> tuple[str, int, str]:
    prefix, digits = _SPLIT_RE.match(name).groups()
    return prefix, int(digits) if digits else -1, name


def frame_folders(path: Path) -> list[str]:
    """Names of the sub-folders of ``path`` that hold a ``depth.png``, unsorted."""
    try:
        entries = list(os.scandir(path))
    except OSError:
        return []
    return [e.name for e in entries if e.is_dir() and os.path.isfile(Path(e.path) / DEPTH_NAME)]


class PerFrameRecording(FolderRecording):
    """One sub-folder per frame holding ``depth.png`` (+ ``color.png`` / ``rgb.png``)."""

    def __init__(
        self,
        path: Path,
        *,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
    ) -> None:
        Recording.__init__(self, path, on_error=on_error, fps=fps)
        self.format = "perframe"
        names = frame_folders(self.path)
        if not names:
            raise RecordingError(f"{self.path}: no sub-folders with a {DEPTH_NAME}")
        numbered = all(_INT_RE.match(n) for n in names)
        if numbered:
            names.sort(key=lambda n: (int(n), n))
            indices = [int(n) for n in names]
        else:
            names.sort(key=_natural)
            indices = list(range(len(names)))
        folders = [self.path / n for n in names]
        self._files = [f / DEPTH_NAME for f in folders]
        self._set_indices(indices, numbered=numbered)
        self._colors = [next((f / c for c in COLOR_NAMES if (f / c).is_file()), None)
                        for f in folders]  # fmt: skip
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
