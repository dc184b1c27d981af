"""Pictures: the hand model over the colour image (as the thesis's Figs. 3.2–3.6), a 3D view of
model and point cloud, and the outlier share over the frames (Fig. 3.1).

The overlay uses OpenCV only (core dependency); the 3D view and plots use matplotlib (the
``viz`` extra) and are imported lazily.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from jaxhand import hand as H
from jaxhand.camera import Intrinsics, project

__all__ = ["FINGER_COLOURS", "draw_hand", "draw_keypoints", "plot_3d", "plot_quality"]

FINGER_COLOURS = {  # RGB
    "palm": (255, 255, 255),
    "thumb": (228, 26, 28),
    "index": (55, 126, 184),
    "middle": (77, 175, 74),
    "ring": (152, 78, 163),
    "little": (255, 127, 0),
}


def _part_colour(i: int) -> tuple[int, int, int]:
    return FINGER_COLOURS["palm" if i == 0 else H.FINGERS[(i - 1) // 3]]


def palm_outline(centre, rotation, shape: H.HandShape, n: int = 48) -> np.ndarray:
    """(n, 3) points on the palm's truncated ellipse in its x–y plane (its broad face), mm."""
    a = np.asarray(shape.palm_axes, float)
    half = float(shape.lengths[0]) / 2
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x, y = a[0] * np.cos(t), a[1] * np.sin(t)
    x = np.clip(x, -half, half)  # the truncation planes
    local = np.stack([x, y, np.zeros_like(x)], -1)
    return np.asarray(centre) + local @ np.asarray(rotation).T


def draw_hand(
    image,
    centre,
    rotation,
    shape: H.HandShape,
    intrinsics: Intrinsics,
    *,
    alpha: float = 0.55,
    keypoints=None,
) -> np.ndarray:
    """Draw the 16 parts (``centre`` (16, 3), ``rotation`` (16, 3, 3)) over an RGB or depth image.

    Fingers are drawn as projected capsules (line width = the radius's projected size), the palm
    as its truncated outline, blended with ``alpha``. Returns a new uint8 RGB image.
    """
    img = _as_rgb(image)
    over = img.copy()
    centre, rotation = np.asarray(centre, float), np.asarray(rotation, float)
    lengths, radii = np.asarray(shape.lengths, float), np.asarray(shape.radii, float)
    pts = project(palm_outline(centre[0], rotation[0], shape), intrinsics)
    if np.isfinite(pts).all():
        cv2.fillPoly(over, [np.round(pts).astype(np.int32)], FINGER_COLOURS["palm"], cv2.LINE_AA)
    # far parts first, so near ones are drawn over them
    for i in sorted(range(1, 16), key=lambda i: -centre[i, 2]):
        axis = rotation[i, :, 0]
        ends = np.stack([centre[i] - axis * lengths[i] / 2, centre[i] + axis * lengths[i] / 2])
        uv = project(ends, intrinsics)
        z = max(float(centre[i, 2]), 1.0)
        width = max(1, round(2 * radii[i] * intrinsics.fx / z))
        if np.isfinite(uv).all():
            p0, p1 = (tuple(int(round(c)) for c in p) for p in uv)
            cv2.line(over, p0, p1, _part_colour(i), width, cv2.LINE_AA)
    out = cv2.addWeighted(over, alpha, img, 1 - alpha, 0)
    if keypoints is not None:
        out = draw_keypoints(out, keypoints, intrinsics)
    return out


def draw_keypoints(image, keypoints, intrinsics: Intrinsics, *, radius: int = 3) -> np.ndarray:
    """Dots at the 21 keypoints (mm, camera frame), bones as thin lines."""
    img = _as_rgb(image).copy()
    uv = project(np.asarray(keypoints, float), intrinsics)
    for a, b in H.BONES:
        if np.isfinite(uv[[a, b]]).all():
            colour = FINGER_COLOURS[H.FINGERS[(b - 1) // 4]]
            cv2.line(img, tuple(np.round(uv[a]).astype(int)), tuple(np.round(uv[b]).astype(int)),
                     colour, 1, cv2.LINE_AA)  # fmt: skip
    for k, p in enumerate(uv):
        if np.isfinite(p).all():
            colour = (255, 255, 255) if k == 0 else FINGER_COLOURS[H.FINGERS[(k - 1) // 4]]
            cv2.circle(img, tuple(np.round(p).astype(int)), radius, colour, -1, cv2.LINE_AA)
    return img


def depth_to_rgb(depth_mm, *, near: float | None = None, far: float | None = None) -> np.ndarray:
    """A depth image (mm) as a colour picture; pixels without data are blue (as Fig. 2.1)."""
    d = np.asarray(depth_mm, float)
    ok = d > 0
    if not ok.any():
        out = np.zeros((*d.shape, 3), np.uint8)
        out[...] = (0, 0, 160)
        return out
    lo = np.percentile(d[ok], 1) if near is None else near
    hi = np.percentile(d[ok], 99) if far is None else far
    g = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
    grey = (255 * (1 - g)).astype(np.uint8)
    out = np.stack([grey] * 3, -1)
    out[~ok] = (0, 0, 160)
    return out


def _as_rgb(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 2:
        return depth_to_rgb(img) if img.dtype != np.uint8 else np.stack([img] * 3, -1)
    return np.ascontiguousarray(img[..., :3].astype(np.uint8))


def save_png(path: str | Path, rgb) -> None:
    """Write an RGB image as PNG (OpenCV stores BGR)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(np.asarray(rgb, np.uint8), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def plot_3d(ax, centre, rotation, shape: H.HandShape, points=None, *, max_points: int = 4000):
    """Draw model parts as thick segments and the hand point cloud on a matplotlib 3D axis."""
    centre, rotation = np.asarray(centre, float), np.asarray(rotation, float)
    lengths, radii = np.asarray(shape.lengths, float), np.asarray(shape.radii, float)
    if points is not None:
        p = np.asarray(points, float).reshape(-1, 3)
        p = p[np.isfinite(p).all(-1)]
        if len(p) > max_points:
            p = p[np.random.default_rng(0).choice(len(p), max_points, replace=False)]
        ax.scatter(p[:, 0], p[:, 2], -p[:, 1], s=1, c="0.5", alpha=0.5)
    outline = palm_outline(centre[0], rotation[0], shape)
    outline = np.vstack([outline, outline[:1]])
    ax.plot(outline[:, 0], outline[:, 2], -outline[:, 1], color="k", lw=1.5)
    for i in range(1, 16):
        axis = rotation[i, :, 0]
        e = np.stack([centre[i] - axis * lengths[i] / 2, centre[i] + axis * lengths[i] / 2])
        c = np.array(_part_colour(i)) / 255
        ax.plot(e[:, 0], e[:, 2], -e[:, 1], color=c, lw=max(1.0, radii[i] / 1.5))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_zlabel("-y (mm)")
    return ax


def plot_quality(frames, outlier_share, *, path: str | Path | None = None, title: str = ""):
    """Outlier share per frame, as the thesis's Fig. 3.1; saved to ``path`` when given."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(np.asarray(frames), np.asarray(outlier_share), lw=1)
    ax.set_xlabel("frame")
    ax.set_ylabel("share of hand points > 5 mm from the model")
    ax.set_ylim(0, 1)
    ax.set_title(title or "Outlier share (Fig. 3.1)")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
