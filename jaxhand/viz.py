"""Pictures: the hand model over the colour or depth image, cropped to the hand with a legend
(as the thesis's Figs. 3.2–3.6), a strip of such crops, a 3D view of model and point cloud,
joint angles over time, and the outlier share over the frames (Fig. 3.1).

Overlays use OpenCV only (core dependency); the 3D view and plots use matplotlib (the ``viz``
extra), imported lazily. Colour is drawn on only when it is registered to the depth (same
size); otherwise the depth picture (:func:`depth_to_rgb`) is, and the label says which.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from jaxhand import hand as H
from jaxhand.camera import Intrinsics, project

__all__ = [
    "FINGER_COLOURS",
    "crop_intrinsics",
    "depth_to_rgb",
    "draw_hand",
    "draw_keypoints",
    "figure",
    "frame_overlay",
    "hand_box",
    "hand_overlay",
    "legend_bar",
    "overlay_base",
    "overlay_strip",
    "plot_3d",
    "plot_angles",
    "plot_quality",
    "save_png",
]

FINGER_COLOURS = {  # RGB
    "palm": (255, 255, 255),
    "thumb": (228, 26, 28),
    "index": (55, 126, 184),
    "middle": (77, 175, 74),
    "ring": (152, 78, 163),
    "little": (255, 127, 0),
}

BAND = (24, 24, 24)
"""Background (RGB) of the label and legend bands and of the gaps of a strip."""
TEXT = (235, 235, 235)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
OVERLAY_HEIGHT = 400
"""Default height (px) of a cropped overlay's picture, without its label and legend bands."""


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
    as its truncated outline, blended with ``alpha``. Returns a new uint8 RGB image of the whole
    frame; :func:`hand_overlay` crops it to the hand, scaled up, with a legend.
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


def draw_keypoints(
    image, keypoints, intrinsics: Intrinsics, *, radius: int = 3, thickness: int = 1
) -> np.ndarray:
    """Dots at the 21 keypoints (mm, camera frame), bones as lines ``thickness`` px wide."""
    img = _as_rgb(image).copy()
    uv = project(np.asarray(keypoints, float), intrinsics)
    for a, b in H.BONES:
        if np.isfinite(uv[[a, b]]).all():
            colour = FINGER_COLOURS[H.FINGERS[(b - 1) // 4]]
            cv2.line(img, tuple(np.round(uv[a]).astype(int)), tuple(np.round(uv[b]).astype(int)),
                     colour, thickness, cv2.LINE_AA)  # fmt: skip
    for k, p in enumerate(uv):
        if np.isfinite(p).all():
            colour = (255, 255, 255) if k == 0 else FINGER_COLOURS[H.FINGERS[(k - 1) // 4]]
            cv2.circle(img, tuple(np.round(p).astype(int)), radius, colour, -1, cv2.LINE_AA)
    return img


# ------------------------------------------------------------------------------ cropped overlay


def _model_pixels(centre, rotation, shape, intrinsics, keypoints=None) -> np.ndarray:
    """(N, 2) pixels the model covers: palm outline, part ends ± their projected radius, and
    the keypoints; only finite ones."""
    centre, rotation = np.asarray(centre, float), np.asarray(rotation, float)
    lengths, radii = np.asarray(shape.lengths, float), np.asarray(shape.radii, float)
    pts = [project(palm_outline(centre[0], rotation[0], shape), intrinsics)]
    axis = rotation[1:, :, 0]
    half = (lengths[1:] / 2)[:, None]
    for end in (centre[1:] - axis * half, centre[1:] + axis * half):
        uv = project(end, intrinsics)
        r = (radii[1:] * intrinsics.fx / np.maximum(end[:, 2], 1.0))[:, None]
        pts += [uv - r, uv + r]
    if keypoints is not None:
        pts.append(project(np.asarray(keypoints, float).reshape(-1, 3), intrinsics))
    uv = np.concatenate(pts)
    return uv[np.isfinite(uv).all(-1)]


def hand_box(
    centre,
    rotation,
    shape: H.HandShape,
    intrinsics: Intrinsics,
    keypoints=None,
    *,
    image_shape: tuple[int, int] | None = None,
    margin: float = 0.2,
    min_size: int = 48,
) -> tuple[int, int, int, int]:
    """A square pixel box ``(x0, y0, x1, y1)`` (ends exclusive) around the projected model and
    ``keypoints``, grown by ``margin`` of its size on each side (at least 8 px), at least
    ``min_size`` px, moved and clipped into the image (``image_shape`` (H, W), default the
    camera's). The whole image when nothing projects into it."""
    h, w = intrinsics.shape if image_shape is None else image_shape[:2]
    uv = _model_pixels(centre, rotation, shape, intrinsics, keypoints)
    inside = (uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5)
    if not inside.any():
        return 0, 0, w, h
    lo, hi = uv.min(0), uv.max(0)
    size = float((hi - lo).max())
    side = max(size + 2 * max(margin * size, 8.0), float(min_size))
    bw, bh = min(side, w), min(side, h)
    mid = (lo + hi) / 2
    x0 = int(np.floor(np.clip(mid[0] - bw / 2, 0, w - bw)))
    y0 = int(np.floor(np.clip(mid[1] - bh / 2, 0, h - bh)))
    return x0, y0, min(w, int(np.ceil(x0 + bw))), min(h, int(np.ceil(y0 + bh)))


def crop_intrinsics(intrinsics: Intrinsics, box, width: int, height: int) -> Intrinsics:
    """The camera of the picture ``box`` (x0, y0, x1, y1) of an image cut out and resized to
    ``width`` × ``height`` px (pixel centres at integer coordinates)."""
    x0, y0, x1, y1 = box
    sx, sy = width / (x1 - x0), height / (y1 - y0)
    return Intrinsics(width=int(width), height=int(height), fx=intrinsics.fx * sx,
                      fy=intrinsics.fy * sy, cx=(intrinsics.cx - x0 + 0.5) * sx - 0.5,
                      cy=(intrinsics.cy - y0 + 0.5) * sy - 0.5,
                      depth_unit_mm=intrinsics.depth_unit_mm)  # fmt: skip


def _fit_text(text: str, width: int, scale: float) -> tuple[str, float]:
    """``text`` and a font scale at which it fits ``width`` px (shrunk, then cut with '...')."""
    while scale > 0.35 and cv2.getTextSize(text, _FONT, scale, 1)[0][0] > width:
        scale -= 0.05
    while len(text) > 4 and cv2.getTextSize(text, _FONT, scale, 1)[0][0] > width:
        text = text[:-4] + "..."
    return text, scale


def _text_band(width: int, text: str, *, scale: float = 0.6) -> np.ndarray:
    """A band ``width`` px wide holding one line of ``text``, left-aligned."""
    band_h = int(round(46 * scale))
    band = np.full((band_h, width, 3), BAND, np.uint8)
    text, scale = _fit_text(text, width - 16, scale)
    (_, th), _ = cv2.getTextSize(text, _FONT, scale, 1)
    cv2.putText(band, text, (8, (band_h + th) // 2), _FONT, scale, TEXT, 1, cv2.LINE_AA)
    return band


def _legend_rows(width: int, scale: float) -> list[list[tuple[str, tuple, int]]]:
    """The legend's entries (name, colour, width in px) laid out in rows of ``width`` px."""
    sw, gap = int(round(24 * scale)), int(round(18 * scale))
    rows: list[list] = [[]]
    used = 8
    for name, colour in FINGER_COLOURS.items():
        w = sw + 6 + cv2.getTextSize(name, _FONT, scale, 1)[0][0]
        if rows[-1] and used + w > width - 8:
            rows.append([])
            used = 8
        rows[-1].append((name, colour, w))
        used += w + gap
    return rows


def legend_bar(width: int, *, scale: float = 0.55) -> np.ndarray:
    """A band ``width`` px wide naming the part colours (palm, thumb, ..., little): a filled
    swatch of each :data:`FINGER_COLOURS` colour and its name; smaller text (down to a font
    scale of 0.4) before it takes a second row."""
    while scale > 0.4 and len(_legend_rows(width, scale)) > 1:
        scale = round(scale - 0.05, 2)
    rows = _legend_rows(width, scale)
    sw, gap = int(round(24 * scale)), int(round(18 * scale))
    row_h = int(round(40 * scale))
    band = np.full((row_h * len(rows) + 4, width, 3), BAND, np.uint8)
    th = cv2.getTextSize("palm", _FONT, scale, 1)[0][1]
    for r, row in enumerate(rows):
        x, mid = 8, 2 + r * row_h + row_h // 2
        for name, colour, w in row:
            cv2.rectangle(band, (x, mid - sw // 2), (x + sw - 1, mid + sw // 2 - 1), colour, -1)
            cv2.putText(band, name, (x + sw + 6, mid + th // 2), _FONT, scale, TEXT, 1,
                        cv2.LINE_AA)  # fmt: skip
            x += w + gap
    return band


def hand_overlay(
    image,
    centre,
    rotation,
    shape: H.HandShape,
    intrinsics: Intrinsics,
    keypoints=None,
    crop: bool = True,
    label: str = "",
    *,
    height: int = OVERLAY_HEIGHT,
    margin: float = 0.2,
    box=None,
    legend: bool = True,
    alpha: float = 0.55,
) -> np.ndarray:
    """The model (and ``keypoints``, mm) over ``image``, cropped to the hand and scaled so that
    the picture is ``height`` px tall, a band with ``label`` above it (when given) and the
    legend of part colours below (``legend``). A uint8 RGB image.

    ``image``: an RGB image, or a depth image in mm (2-D; shown as :func:`depth_to_rgb` of the
    crop, so the hand gets the crop's contrast). The crop is :func:`hand_box` (``margin``), or
    ``box`` (x0, y0, x1, y1) when given (e.g. one box for all frames of a video), or the whole
    image without ``crop``. The model is drawn at the scaled size, so lines stay sharp; colour
    is scaled smoothly, the depth picture keeps its pixels (nearest neighbour).
    """
    img = np.asarray(image)
    h, w = img.shape[:2]
    if box is None:
        box = hand_box(centre, rotation, shape, intrinsics, keypoints, image_shape=(h, w),
                       margin=margin) if crop else (0, 0, w, h)  # fmt: skip
    x0, y0, x1, y1 = (int(v) for v in box)
    depth = img.ndim == 2 and img.dtype != np.uint8
    piece = _as_rgb(img[y0:y1, x0:x1])
    s = height / (y1 - y0)
    out_w = max(1, int(round((x1 - x0) * s)))
    how = cv2.INTER_AREA if s < 1 else (cv2.INTER_NEAREST if depth else cv2.INTER_LINEAR)
    piece = cv2.resize(piece, (out_w, int(height)), interpolation=how)
    intr = crop_intrinsics(intrinsics, (x0, y0, x1, y1), out_w, int(height))
    out = draw_hand(piece, centre, rotation, shape, intr, alpha=alpha)
    if keypoints is not None:
        r = max(3, int(round(height / 110)))
        out = draw_keypoints(out, keypoints, intr, radius=r, thickness=max(1, r // 2))
    bands = [_text_band(out_w, label)] if label else []
    bands.append(out)
    if legend:
        bands.append(legend_bar(out_w))
    return np.ascontiguousarray(np.concatenate(bands, axis=0))


def overlay_base(color, depth_mm) -> tuple[np.ndarray, str]:
    """What to draw the model on: ``color`` when it is registered to the depth (same height ×
    width), else the depth (mm, 2-D; drawn as its picture). Returns (image, what it is:
    "colour", "depth (no colour)" or "depth (colour not registered)")."""
    d = np.asarray(depth_mm)
    if color is not None and np.shape(color)[:2] == d.shape[:2]:
        return _as_rgb(color), "colour"
    return d, "depth (no colour)" if color is None else "depth (colour not registered)"


def frame_overlay(
    frame,
    centre,
    rotation,
    shape: H.HandShape,
    intrinsics: Intrinsics,
    keypoints=None,
    *,
    label: str | None = None,
    say_source: bool = True,
    **kw,
) -> np.ndarray:
    """:func:`hand_overlay` of a recording's ``frame`` (an ``io.Frame``) on
    :func:`overlay_base` of its colour and depth. ``label`` defaults to the frame number and
    time; with ``say_source`` it ends with what the picture is ("on colour", "on depth (...)")."""
    image, source = overlay_base(frame.color, frame.depth_mm)
    if label is None:
        label = f"frame {frame.index}  {frame.timestamp:.2f} s"
    if say_source:
        label = f"{label}  on {source}" if label else f"on {source}"
    return hand_overlay(image, centre, rotation, shape, intrinsics, keypoints, label=label, **kw)


def overlay_strip(
    panels: Sequence[np.ndarray], *, gap: int = 6, legend: bool = True, title: str = ""
) -> np.ndarray:
    """Panels (uint8 RGB, e.g. :func:`hand_overlay` without legend) side by side, ``gap`` px
    apart and bottom-padded to one height, with ``title`` above and one legend below."""
    if not panels:
        raise ValueError("a strip needs at least one panel")
    top = max(p.shape[0] for p in panels)
    row = []
    for k, p in enumerate(panels):
        if k:
            row.append(np.full((top, gap, 3), BAND, np.uint8))
        pad = np.full((top - p.shape[0], p.shape[1], 3), BAND, np.uint8)
        row.append(np.concatenate([_as_rgb(p), pad], axis=0))
    body = np.concatenate(row, axis=1)
    parts = [_text_band(body.shape[1], title)] if title else []
    parts.append(body)
    if legend:
        parts.append(legend_bar(body.shape[1]))
    return np.ascontiguousarray(np.concatenate(parts, axis=0))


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


# ------------------------------------------------------------------------------ matplotlib


def figure(path=None, **kw):
    """A matplotlib figure: a pyplot one to show (``path`` None), else one outside pyplot, to
    save, that needs no display and leaves pyplot's figures and backend alone. ImportError
    naming the ``viz`` extra without matplotlib."""
    try:
        import matplotlib
    except ImportError as e:
        raise ImportError("pictures need matplotlib: pip install 'jaxhand[viz]'") from e
    if path is not None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(**kw)
        FigureCanvasAgg(fig)
        return fig
    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")  # no window from a script; notebooks set their own backend
    import matplotlib.pyplot as plt

    return plt.figure(**kw)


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


def _lost_spans(x, lost) -> list[tuple[float, float]]:
    """(start, end) of each run of ``lost`` samples along ``x``, widened by half a step."""
    x, lost = np.asarray(x, float), np.asarray(lost, bool)
    if not lost.any():
        return []
    step = float(np.nanmedian(np.diff(x))) if len(x) > 1 else 1.0
    step = step if np.isfinite(step) and step > 0 else 1.0
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(x[a] - step / 2, x[b] + step / 2) for a, b in zip(starts, ends, strict=True)]


def _shade_lost(ax, x, lost, label: str | None = "hand lost") -> None:
    for k, (a, b) in enumerate(_lost_spans(x, lost)):
        ax.axvspan(a, b, color="0.6", alpha=0.3, lw=0, label=label if k == 0 else None)


def _save(fig, path) -> None:
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120)


def plot_angles(
    times,
    angles: Mapping[str, np.ndarray],
    lost=None,
    path: str | Path | None = None,
    title: str = "",
    *,
    kind: str = "flexion",
):
    """Joint angles over time: one panel per finger with its three joints' ``kind`` angle
    (flexion by default; thumb CMC, MCP, IP; fingers MCP, PIP, DIP), and the elbow's flexion
    when ``angles`` has it; ``angles`` as ``angles.csv`` holds them (``results.read_angles``:
    column -> radians), drawn in degrees against ``times`` (s). Frames ``lost`` (bool per
    sample) are shaded. ``title`` names what was tracked. Saved to ``path`` when given; returns
    the figure."""
    t = np.asarray(times, float)
    panels = [(f, [(f"{f}_{j}_{kind}", j.upper()) for j in H.JOINT_NAMES[f]]) for f in H.FINGERS]
    elbow = angles.get("elbow_flexion")
    if kind == "flexion" and elbow is not None and np.isfinite(elbow).any():
        panels.append(("elbow", [("elbow_flexion", "elbow")]))
    fig = figure(path, figsize=(9, 1.45 * len(panels) + 1.0), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    styles = ("-", "--", ":")
    for ax, (name, columns) in zip(axes, panels, strict=True):
        colour = np.array(FINGER_COLOURS.get(name, (0, 0, 0))) / 255
        for (col, joint), ls in zip(columns, styles, strict=False):
            if col in angles:
                ax.plot(t, np.degrees(np.asarray(angles[col], float)), color=colour, ls=ls,
                        lw=1.5, label=joint)  # fmt: skip
        if lost is not None:
            _shade_lost(ax, t, lost, label="lost" if ax is axes[0] else None)
        ax.set_ylabel(f"{name} (°)")
        ax.grid(alpha=0.3, lw=0.5)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize=8)
    axes[-1].set_xlabel("time (s)")
    what = f"Joint {kind} (degrees)"
    fig.suptitle(f"{what}: {title}" if title else what)
    _save(fig, path)
    return fig


def plot_quality(
    frames, outlier_share, *, path: str | Path | None = None, title: str = "", lost=None
):
    """Outlier share per frame (as the thesis's Fig. 3.1): the share of the hand's points
    farther than 5 mm from the model, in per cent; frames ``lost`` (bool per frame) shaded.
    ``title`` names what was tracked (e.g. the result folder). Saved to ``path`` when given;
    returns the figure."""
    from matplotlib.ticker import PercentFormatter

    fig = figure(path, figsize=(8, 3), layout="constrained")
    ax = fig.subplots()
    x = np.asarray(frames)
    ax.plot(x, np.asarray(outlier_share, float), lw=1, color="C0")
    if lost is not None:
        _shade_lost(ax, x, lost)
        if np.asarray(lost, bool).any():
            ax.legend(loc="upper right", frameon=False, fontsize=8)
    ax.set_xlabel("frame")
    ax.set_ylabel("outliers (> 5 mm)")
    ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3, lw=0.5)
    what = "Hand points more than 5 mm from the model"
    ax.set_title(f"{title}: {what.lower()}" if title else what)
    _save(fig, path)
    return fig
