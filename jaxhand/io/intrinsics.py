"""Fitting camera intrinsics to the images of a recording, describing them in text, and what is
said about a camera from outside the recording (:class:`CameraSpec`, the command line's
``--camera`` and ``--fx --fy --cx --cy --depth-unit``).

Focal lengths and principal point are in pixels. A recording's own intrinsics must match its
image size; a built-in default may be adapted (a resized image of the same camera), and so may
a preset (scaled, never re-centred: another aspect ratio is another sensor mode).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from jaxhand.camera import PRESETS, Intrinsics, preset
from jaxhand.io.errors import RecordingError

__all__ = ["CameraSpec", "fit_intrinsics", "focal_text", "intrinsics_text"]

_FIELDS = ("fx", "fy", "cx", "cy")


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


def focal_text(intr: Intrinsics) -> str:
    f = f"fx=fy={intr.fx:g}" if intr.fx == intr.fy else f"fx={intr.fx:g}, fy={intr.fy:g}"
    return f"{f}, cx={intr.cx:g}, cy={intr.cy:g} ({intr.width}x{intr.height})"


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """What a user says about a recording's camera: a ``base`` (a preset or a camera.json) and
    single values that override it or the recording's own intrinsics.

    Pass one as ``open_recording(path, intrinsics=spec)``. With ``required`` (the command
    line's way) a recording that has no camera information of its own (no camera.json, nothing
    in the file) is refused unless the spec says the camera (a base, or all of fx, fy, cx, cy)
    instead of falling back to the Kinect v1 default with a warning. A preset of another size
    than the images is scaled to them when the aspect ratio is the same (a binned mode), else
    refused; a camera.json (``scalable`` False) must match the images.
    """

    base: Intrinsics | None = None
    name: str = ""
    scalable: bool = False
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    depth_unit_mm: float | None = None
    required: bool = True

    @classmethod
    def parse(cls, camera: str | Path | None = None, *, required: bool = True,
              **overrides: float | None) -> CameraSpec:  # fmt: skip
        """``camera``: a preset's name (``camera.PRESETS``) or a camera.json path; overrides
        ``fx fy cx cy depth_unit_mm``. ValueError for an unknown name, a missing or bad file,
        or a value that is not positive (fx, fy, depth unit) or negative (cx, cy)."""
        for key, value in overrides.items():
            if key not in (*_FIELDS, "depth_unit_mm"):
                raise TypeError(f"unknown camera value {key!r}")
            if value is None:
                continue
            positive = key in ("fx", "fy", "depth_unit_mm")
            if not (value > 0 if positive else value >= 0):  # NaN fails both
                flag = "--depth-unit" if key == "depth_unit_mm" else f"--{key}"
                want = "positive" if positive else "zero or more"
                raise ValueError(f"{flag} must be {want}, got {value:g}")
        if camera is None:
            return cls(required=required, **overrides)
        text = str(camera)
        path = Path(text)
        looks_like_file = path.suffix.lower() == ".json" or path.is_file()
        if not looks_like_file:
            try:
                base = preset(text)
            except ValueError:
                raise ValueError(
                    f"--camera {text}: neither a camera preset ({', '.join(PRESETS)}) nor a "
                    "camera.json file"
                ) from None
            return cls(base, f"preset {text}", True, required=required, **overrides)
        if not path.is_file():
            raise ValueError(f"--camera {text}: no such camera.json file")
        try:
            base = Intrinsics.load(path)
        except (ValueError, UnicodeDecodeError) as e:
            raise ValueError(f"--camera {text}: {e}") from None
        return cls(base, f"camera file {path}", False, required=required, **overrides)

    @property
    def complete(self) -> bool:
        """Whether the spec alone says the camera: a base, or all of fx, fy, cx, cy."""
        return self.base is not None or self._all_four

    @property
    def _all_four(self) -> bool:
        return all(getattr(self, k) is not None for k in _FIELDS)

    def _overrides(self) -> dict[str, float]:
        keys = (*_FIELDS, "depth_unit_mm")
        return {k: float(getattr(self, k)) for k in keys if getattr(self, k) is not None}

    def resolve(
        self,
        recorded: tuple[Intrinsics, str] | None,
        shape: tuple[int, int] | None,
        *,
        where: str,
    ) -> tuple[Intrinsics, str] | None:
        """The intrinsics this spec gives a recording whose own are ``recorded`` ((intrinsics,
        source), None when it has none) and whose images are ``shape`` (H, W; None if
        unknown): ``(intrinsics, source)``, or None when neither says the camera."""
        over = self._overrides()
        if self.base is not None:
            intr, source = self.base, self.name
            if shape is not None and intr.shape != tuple(shape) and not self._all_four:
                h, w = shape
                s = w / intr.width
                if self.scalable and math.isclose(s, h / intr.height, rel_tol=1e-6):
                    intr = dataclasses.replace(intr.scaled(s), width=w, height=h)
                    source += f", scaled by {s:g} to the {w}x{h} images"
                else:
                    raise RecordingError(
                        f"{where}: the images are {w}x{h} but the {source} is for "
                        f"{intr.width}x{intr.height}: give --fx --fy --cx --cy for these "
                        "images, or a camera.json"
                    )
        elif recorded is not None:
            intr, source = recorded
        elif self._all_four and shape is not None:
            h, w = shape
            intr = Intrinsics(width=w, height=h, fx=1.0, fy=1.0, cx=0.0, cy=0.0)
            source = "given"
        else:
            return None
        if over:
            if self._all_four and shape is not None:
                over |= {"height": shape[0], "width": shape[1]}
            try:
                intr = dataclasses.replace(intr, **over)
            except ValueError as e:
                raise RecordingError(f"{where}: {e}") from e
            if source != "given":
                source += " with " + ", ".join(f"{k}={over[k]:g}" for k in self._overrides())
        return intr, source
