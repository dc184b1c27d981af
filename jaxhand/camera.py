"""Pinhole camera: intrinsics, depth image -> point cloud, points -> pixels.

Conventions (docs/design.md): millimetres; camera frame x right, y down, z forward; pixel (u, v) is
(column, row). Depth and colour are registered, so one set of intrinsics serves both.

Every function exists twice with equal results: a NumPy version for the host (segmentation,
writers) and a ``*_jax`` version for the device step (rendering, evidence). The formulas are the
same; tests check that they agree.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

__all__ = [
    "AZURE_KINECT_NFOV",
    "AZURE_KINECT_WFOV",
    "CAMERAS",
    "Intrinsics",
    "KINECT_V1",
    "KINECT_V2",
    "ORBBEC_FEMTO",
    "PRESETS",
    "REALSENSE_D415",
    "REALSENSE_D435",
    "REALSENSE_SR300",
    "REALSENSE_SR305",
    "backproject",
    "backproject_jax",
    "depth_to_points",
    "depth_to_points_jax",
    "pixel_rays",
    "pixel_rays_jax",
    "preset",
    "project",
    "project_jax",
]


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a registered depth + colour camera.

    ``fx, fy`` focal lengths and ``cx, cy`` principal point, in pixels; ``width, height`` the image
    size; ``depth_unit_mm`` how many millimetres one raw depth count is (1.0 for Kinect v1 PNGs,
    0.2 for TUM RGB-D, 0.125 for the SR305). Hashable, so it can be a static argument of ``jit``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_unit_mm: float = 1.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if not self.depth_unit_mm > 0:
            raise ValueError(f"depth_unit_mm must be positive, got {self.depth_unit_mm}")

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape as (height, width), the NumPy order."""
        return (self.height, self.width)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Intrinsics:
        """Build from a ``camera.json`` dictionary; unknown keys are ignored. A ValueError
        names what is missing or not a number (sizes must be whole numbers, the rest finite)."""
        if not isinstance(d, dict):
            raise ValueError(f"camera intrinsics must be a JSON object, got {type(d).__name__}")
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in d]
        if missing:
            raise ValueError(f"camera intrinsics lack {', '.join(missing)}")
        values: dict[str, Any] = {}
        for key in ("width", "height", "fx", "fy", "cx", "cy", "depth_unit_mm"):
            v = d.get(key, 1.0)
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise ValueError(f"camera intrinsics: {key} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"camera intrinsics: {key} must be finite, got {v!r}")
            if key in ("width", "height"):
                if v != int(v) or not 0 < v <= 1 << 16:
                    raise ValueError(f"camera intrinsics: {key} must be 1..65536 pixels, got {v!r}")
                values[key] = int(v)
            else:
                values[key] = float(v)
        return cls(**values)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Intrinsics:
        path = Path(path)
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
            raise ValueError(f"{path}: not valid JSON ({e})") from e
        try:
            return cls.from_dict(d)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from e

    def scaled(self, factor: float) -> Intrinsics:
        """Intrinsics of the same camera with the image resized by ``factor``."""
        return dataclasses.replace(
            self,
            width=round(self.width * factor),
            height=round(self.height * factor),
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
        )


KINECT_V1 = Intrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)
"""Kinect v1 / PrimeSense default (docs/design.md), used when a recording has no camera.json."""

REALSENSE_D435 = Intrinsics(width=640, height=480, fx=385.0, fy=385.0, cx=319.5, cy=239.5)
"""Intel RealSense D435 depth stream at 640×480, colour aligned to depth: fx ≈ fy ≈ 385 is
typical of the calibrated depth stream (cameras differ by a few px; the colour stream's is
≈ 615), principal point at the image centre. The depth camera's intrinsics, not the colour
camera's, because the stereo model (synth.stereo, focal_ir_px = 385) works in the left IR
camera's pixels: its σ_z, occlusion band and fattening. Depth in mm (the D4xx default)."""

REALSENSE_SR305 = Intrinsics(
    width=640, height=480, fx=476.007, fy=476.007, cx=313.683, cy=242.755, depth_unit_mm=0.125
)
"""Intel RealSense SR305 of the ``sr305_lada_custom`` sequences (their readme); 0.125 mm units.
Also ``jaxhand.io.folder.SR305``."""

AZURE_KINECT_NFOV = Intrinsics(width=640, height=576, fx=504.0, fy=504.0, cx=319.5, cy=287.5)
"""Azure Kinect depth camera, NFOV unbinned (640×576): fx ≈ fy ≈ 504 is typical of factory
calibrations (each unit has its own), principal point at the image centre. Depth in mm."""

CAMERAS: dict[str, Intrinsics] = {
    "kinect_v1": KINECT_V1,
    "d435": REALSENSE_D435,
    "sr305": REALSENSE_SR305,
    "azure_nfov": AZURE_KINECT_NFOV,
}
"""The cameras the synthetic worlds are seen through (``synth.world``), by name; every camera
jaxhand knows is in :data:`PRESETS`. NYU's (``jaxhand.io.nyu.NYU_KINECT``) is not here:
jaxhand.io imports this module, so importing it back would be a cycle."""

# The presets below are nominal: typical of the model's depth stream in that mode, not of one
# unit (each camera has its own factory calibration, a few pixels off). Where the recording
# carries its own intrinsics (a .bag, an .mkv, a camera.json) those are used instead.

KINECT_V2 = Intrinsics(width=512, height=424, fx=365.5, fy=365.5, cx=255.5, cy=211.5)
"""Microsoft Kinect v2 (Kinect for Xbox One) time-of-flight depth, 512×424 (fx ≈ fy ≈ 365, as
libfreenect2 reads from the devices). Depth in mm."""

REALSENSE_D415 = Intrinsics(width=640, height=480, fx=590.0, fy=590.0, cx=319.5, cy=239.5)
"""Intel RealSense D415 depth stream at 640×480 (its narrower lens: fx ≈ 590 here, ≈ 940 at
1280×720). Depth in mm (the D4xx default)."""

REALSENSE_SR300 = Intrinsics(
    width=640, height=480, fx=476.0, fy=476.0, cx=319.5, cy=239.5, depth_unit_mm=0.125
)
"""Intel RealSense SR300 depth stream at 640×480: the SR305's depth module (fx ≈ 476), the
principal point at the image centre; 0.125 mm units (its default depth scale)."""

AZURE_KINECT_WFOV = Intrinsics(width=1024, height=1024, fx=504.0, fy=504.0, cx=511.5, cy=511.5)
"""Azure Kinect depth camera, WFOV unbinned (1024×1024): the same sensor and lens as NFOV, the
whole image. Its 120° field is far from a pinhole's: the edges are only roughly right without
the lens distortion this model leaves out. Depth in mm."""

ORBBEC_FEMTO = Intrinsics(width=640, height=576, fx=504.0, fy=504.0, cx=319.5, cy=287.5)
"""Orbbec Femto (Bolt, Mega) depth camera in its Azure Kinect-compatible NFOV unbinned mode
(640×576, fx ≈ fy ≈ 504). Depth in mm."""

PRESETS: dict[str, Intrinsics] = {
    "kinect_v1": KINECT_V1,
    "kinect_v2": KINECT_V2,
    "d415": REALSENSE_D415,
    "d435": REALSENSE_D435,
    "sr300": REALSENSE_SR300,
    "sr305": REALSENSE_SR305,
    "azure_nfov": AZURE_KINECT_NFOV,
    "azure_wfov": AZURE_KINECT_WFOV,
    "femto": ORBBEC_FEMTO,
}
"""Every camera preset by name (``--camera NAME`` on the command line): Kinect v1 and v2,
RealSense D415, D435, SR300, SR305, Azure Kinect NFOV and WFOV (unbinned), Orbbec Femto."""

_ALIASES = {"kinect": "kinect_v1", "primesense": "kinect_v1", "azure": "azure_nfov",
            "azure_kinect": "azure_nfov", "femto_bolt": "femto", "femto_mega": "femto"}  # fmt: skip


def preset(name: str) -> Intrinsics:
    """The preset called ``name`` (case, ``-`` and spaces ignored: ``"Kinect-v2"``); a
    ValueError naming the presets when there is none."""
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    key = _ALIASES.get(key, key)
    if key not in PRESETS:
        raise ValueError(f"no camera preset {name!r}; presets: {', '.join(PRESETS)}")
    return PRESETS[key]


# ----------------------------------------------------------------------------- NumPy (host)


def backproject(u, v, z, intr: Intrinsics) -> np.ndarray:
    """Pixels (u, v) at depth z (mm) -> camera-frame points (..., 3) in mm."""
    u, v, z = np.asarray(u, float), np.asarray(v, float), np.asarray(z, float)
    x = (u - intr.cx) * z / intr.fx
    y = (v - intr.cy) * z / intr.fy
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def project(points, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (..., 3) in mm -> pixel coordinates (..., 2) as (u, v).

    Points at or behind the camera (z <= 0) give NaN.
    """
    p = np.asarray(points, float)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(z > 0, z, np.nan)
        u = intr.fx * p[..., 0] / zs + intr.cx
        v = intr.fy * p[..., 1] / zs + intr.cy
    return np.stack([u, v], axis=-1)


def depth_to_points(depth, intr: Intrinsics) -> np.ndarray:
    """Raw depth image (H, W) -> point image (H, W, 3) in mm; pixels without data are NaN.

    Raw counts are converted with ``intr.depth_unit_mm``; 0 means no measurement.
    """
    d = np.asarray(depth)
    if d.shape != intr.shape:
        raise ValueError(f"depth image is {d.shape}, intrinsics say {intr.shape}")
    z = d.astype(np.float64) * intr.depth_unit_mm
    z[d == 0] = np.nan
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    return backproject(u, v, z, intr)


def pixel_rays(u, v, intr: Intrinsics) -> np.ndarray:
    """Ray directions through pixels, on the image plane z = 1 (§2.6.2): (..., 3)."""
    return backproject(u, v, np.ones_like(np.asarray(u, float)), intr)


# ----------------------------------------------------------------------------- JAX (device)


def backproject_jax(u, v, z, intr: Intrinsics) -> jnp.ndarray:
    """JAX version of :func:`backproject`."""
    u, v, z = jnp.asarray(u), jnp.asarray(v), jnp.asarray(z)
    x = (u - intr.cx) * z / intr.fx
    y = (v - intr.cy) * z / intr.fy
    return jnp.stack(jnp.broadcast_arrays(x, y, z), axis=-1)


def project_jax(points, intr: Intrinsics) -> jnp.ndarray:
    """JAX version of :func:`project`; NaN for z <= 0, gradient-safe elsewhere."""
    p = jnp.asarray(points)
    z = p[..., 2]
    ok = z > 0
    zs = jnp.where(ok, z, 1.0)
    u = jnp.where(ok, intr.fx * p[..., 0] / zs + intr.cx, jnp.nan)
    v = jnp.where(ok, intr.fy * p[..., 1] / zs + intr.cy, jnp.nan)
    return jnp.stack([u, v], axis=-1)


def depth_to_points_jax(depth, intr: Intrinsics) -> jnp.ndarray:
    """JAX version of :func:`depth_to_points` (raw counts, 0 = no data -> NaN)."""
    d = jnp.asarray(depth)
    z = jnp.where(d > 0, d * intr.depth_unit_mm, jnp.nan)
    v, u = jnp.mgrid[0 : intr.height, 0 : intr.width]
    return backproject_jax(u, v, z, intr)


def pixel_rays_jax(u, v, intr: Intrinsics) -> jnp.ndarray:
    """JAX version of :func:`pixel_rays`."""
    return backproject_jax(u, v, jnp.ones_like(jnp.asarray(u, dtype=float)), intr)
