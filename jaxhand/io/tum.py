"""TUM RGB-D reader: a folder with ``depth.txt`` (and ``rgb.txt``) listing timestamped images.

Depth PNGs count 0.2 mm (1/5000 m) by default. Each depth image gets the colour image nearest in
time, if within ``max_dt`` seconds (0.02 s: the two cameras are not synchronised); frames are
numbered by position and timed by ``depth.txt``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.io.decode import read_text
from jaxhand.io.errors import RecordingError
from jaxhand.io.folder import FolderRecording
from jaxhand.io.recording import Recording

__all__ = ["TUM_FR1", "TumRecording"]

TUM_FR1 = Intrinsics(
    width=640, height=480, fx=517.3, fy=516.5, cx=318.6, cy=255.3, depth_unit_mm=0.2
)
"""TUM RGB-D freiburg1 intrinsics; depth PNGs count 1/5000 m = 0.2 mm."""


def _read_tum_list(path: Path) -> tuple[np.ndarray, list[str]]:
    """TUM ``rgb.txt``/``depth.txt`` -> timestamps (s) and file names (relative)."""
    ts: list[float] = []
    files: list[str] = []
    for n, line in enumerate(read_text(path).splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            if len(parts) < 2:
                raise ValueError
            t = float(parts[0])
            if not np.isfinite(t):
                raise ValueError
            ts.append(t)
        except ValueError:
            raise RecordingError(
                f"{path}, line {n}: expected 'timestamp filename', got {s!r}"
            ) from None
        files.append(parts[1])
    return np.asarray(ts, dtype=np.float64), files


class TumRecording(FolderRecording):
    """TUM RGB-D folder: ``depth.txt`` (+ ``rgb.txt``), colour by nearest timestamp."""

    format = "tum"

    def __init__(
        self,
        path: Path,
        *,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
        max_dt: float = 0.02,
    ) -> None:
        Recording.__init__(self, path, on_error=on_error, fps=fps)
        self.format = "tum"
        self.max_dt = float(max_dt)
        depth_ts, depth_files = _read_tum_list(self.path / "depth.txt")
        self._files = [self.path / f for f in depth_files]
        self._set_indices(range(len(self._files)), numbered=False)
        self._timestamps = depth_ts
        self._colors = [None] * len(self._files)
        rgb_txt = self.path / "rgb.txt"
        if rgb_txt.is_file():
            rgb_ts, rgb_files = _read_tum_list(rgb_txt)
            if rgb_ts.size:
                order = np.argsort(rgb_ts, kind="stable")
                rt = rgb_ts[order]
                j = np.searchsorted(rt, depth_ts)
                lo = np.clip(j - 1, 0, rt.size - 1)
                hi = np.clip(j, 0, rt.size - 1)
                best = np.where(np.abs(rt[hi] - depth_ts) < np.abs(rt[lo] - depth_ts), hi, lo)
                ok = np.abs(rt[best] - depth_ts) <= self.max_dt
                self._colors = [
                    self.path / rgb_files[order[b]] if good else None
                    for b, good in zip(best, ok, strict=True)
                ]
                self._has_color = bool(ok.any())
        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=self.path / "camera.json",
            default=TUM_FR1,
            default_name="TUM fr1",
            missing=None,
        )
        self._load_extras(self.path)
