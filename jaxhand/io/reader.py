""":class:`Reader`, the base of the readers of image-file recordings (and of ``.npz``).

It adds to :class:`~jaxhand.io.recording.Recording` what they all do on opening: probe the image
size, pick the intrinsics (given > the recording's own > camera.json > a default for the layout,
warning when a default is used or adapted) and take timestamps from ``timestamps.csv`` or
``index / fps``. A new reader implements ``_read_raw(pos)`` (raw depth counts) and ``_load``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jaxhand.camera import PRESETS, Intrinsics
from jaxhand.io.errors import MissingIntrinsicsWarning, RecordingError
from jaxhand.io.intrinsics import CameraSpec, fit_intrinsics, focal_text
from jaxhand.io.numbering import read_timestamps_csv
from jaxhand.io.recording import Recording

__all__ = ["Reader"]

_PROBE_LIMIT = 50


class Reader(Recording):
    """Shared set-up: intrinsics resolution, probing of the image size, timestamps."""

    def _read_raw(self, pos: int) -> np.ndarray:
        """Raw depth counts (H, W) of the frame at ``pos`` (raises RecordingError)."""
        raise NotImplementedError

    def _probe_shape(self) -> tuple[int, int] | None:
        """Size (H, W) of the first readable frame (only the first one with on_error="raise")."""
        n = min(len(self), _PROBE_LIMIT) if self.on_error == "skip" else 1
        for pos in range(n):
            try:
                return self._read_raw(pos).shape[:2]
            except RecordingError:
                if self.on_error == "raise":
                    raise
        return None

    def _resolve_intrinsics(
        self,
        *,
        given: Intrinsics | CameraSpec | None,
        unit: float | None,
        cam_json: Path | None,
        default: Intrinsics,
        default_name: str,
        missing: str | None,
        own: tuple[Intrinsics, str] | None = None,
        probe: Callable[[], tuple[int, int] | None] | None = None,
    ) -> None:
        """Pick the intrinsics: ``given`` > the recording's ``own`` > ``cam_json`` > default.

        ``missing`` is the start of the MissingIntrinsicsWarning given when the default is used
        (None: the default is documented for the layout and only a size mismatch warns); such a
        recording is :attr:`intrinsics_assumed`. ``given`` may be a :class:`CameraSpec`: its
        base replaces the recording's own, its values override them, and a ``required`` spec
        refuses a recording whose camera nothing says instead of assuming the default.
        """
        spec = given if isinstance(given, CameraSpec) else None
        if spec is not None:
            given = None
        is_default = False
        if given is not None:
            if not isinstance(given, Intrinsics):
                raise TypeError(f"intrinsics must be an Intrinsics, got {type(given).__name__}")
            intr, source = given, "given"
        elif spec is not None and spec.base is not None:
            intr, source = spec.base, spec.name  # the recording's own are not even read
        elif own is not None:
            intr, source = own
        elif cam_json is not None and cam_json.is_file():
            try:
                intr = Intrinsics.load(cam_json)  # its errors name the file
            except ValueError as e:
                raise RecordingError(str(e)) from e
            except OSError as e:
                raise RecordingError(f"{cam_json}: cannot read file ({e.strerror})") from e
            source = "camera.json"
        else:
            intr, source, is_default = default, f"default {default_name}", True
        if unit is not None:
            intr = dataclasses.replace(intr, depth_unit_mm=float(unit))
        shape = (probe or self._probe_shape)()
        if spec is not None:
            got = spec.resolve(None if is_default else (intr, source), shape, where=str(self.path))
            if got is not None:
                intr, source = got
                is_default = False
            elif spec.required and missing:
                raise RecordingError(
                    f"{missing}, so its camera is unknown: say it with --camera NAME "
                    f"({', '.join(PRESETS)}) or --camera FILE.json, or write a camera.json "
                    "with jaxhand camera"
                )
            elif spec.depth_unit_mm is not None:
                intr = dataclasses.replace(intr, depth_unit_mm=float(spec.depth_unit_mm))
        note = None
        if shape is not None:
            intr, note = fit_intrinsics(
                intr, shape, is_default=is_default, where=str(self.path), source=source
            )
        if is_default and missing:
            self.intrinsics_assumed = True
            msg = (
                f"{missing}; using the {default_name} default intrinsics "
                f"{focal_text(default)}, depth unit {intr.depth_unit_mm:g} mm"
            )
            warnings.warn(
                msg + (f"; {note}" if note else ""), MissingIntrinsicsWarning, stacklevel=4
            )
        elif note:
            warnings.warn(
                f"{self.path}: no camera.json and the images are not "
                f"{default.width}x{default.height}: the {default_name} default intrinsics "
                f"were {note}",
                MissingIntrinsicsWarning,
                stacklevel=4,
            )
        self._set_intrinsics(intr, source + (", adapted to the image size" if note else ""))

    def _timestamps_from(self, csv: Path | None) -> None:
        table = read_timestamps_csv(csv) if csv is not None and csv.is_file() else {}
        self._timestamps = np.array(
            [table.get(i, i / self.fps) for i in self._indices], dtype=np.float64
        )
