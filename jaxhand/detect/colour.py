"""Optional colour start: MediaPipe's 21 hand landmarks lifted to 3D by the depth.

``colour_start(frame, intr)`` runs MediaPipe's hand landmarker on ``frame.color`` (registered to
depth), lifts the landmarks to camera-frame mm with ``frame.depth_mm`` and returns an
``init.json``-like dict, the keys of ``Tracker.detect_start``; ``colour_keypoints`` gives the
(21, 3) keypoints alone. MediaPipe's landmark order is ours (:data:`MEDIAPIPE_TO_OURS`, the
identity, kept explicit). Lifting (:func:`lift_landmarks`, plain NumPy): each landmark's depth is
the front-most surface in a small window, pushed back along the ray by the part's radius (joints
lie inside the finger); MediaPipe's relative depth, line-fitted to the measured depths, rejects
occluded landmarks and places them and depthless ones on their rays. Model file: ``model_path``,
else ``$JAXHAND_MEDIAPIPE_MODEL``, else one bundled with ``mediapipe``; nothing is downloaded.
Without ``mediapipe`` (``pip install jaxhand[mediapipe]``), a model or registered colour,
:class:`ColourUnavailable` says so in one line. ``hand=`` picks the tracked hand and refuses one
surely labelled the other way; ``channels="auto"`` also tries swapped colour channels. The
method's details and measurements: ``docs/colour_start.md``.
"""

from __future__ import annotations

import dataclasses
import io
import os
import zipfile
from pathlib import Path

import numpy as np

from jaxhand.camera import Intrinsics

__all__ = [
    "ENV_MODEL",
    "MEDIAPIPE_NAMES",
    "MEDIAPIPE_TO_OURS",
    "ColourHand",
    "ColourUnavailable",
    "Lifted",
    "colour_keypoints",
    "colour_landmarks",
    "colour_start",
    "find_model",
    "lift_landmarks",
    "surface_offsets",
]

ENV_MODEL = "JAXHAND_MEDIAPIPE_MODEL"
SURE_LABEL = 0.8
"""A handedness score from which ``hand=`` trusts MediaPipe's label: with ``hand`` given, a hand
labelled the other way this surely is never taken (on jaxhand's synthetic reaches MediaPipe
often finds the resting other hand first)."""
INSTALL_HINT = "pip install jaxhand[mediapipe]"

MEDIAPIPE_NAMES: tuple[str, ...] = (
    "WRIST",
    "THUMB_CMC", "THUMB_MCP", "THUMB_IP", "THUMB_TIP",
    "INDEX_FINGER_MCP", "INDEX_FINGER_PIP", "INDEX_FINGER_DIP", "INDEX_FINGER_TIP",
    "MIDDLE_FINGER_MCP", "MIDDLE_FINGER_PIP", "MIDDLE_FINGER_DIP", "MIDDLE_FINGER_TIP",
    "RING_FINGER_MCP", "RING_FINGER_PIP", "RING_FINGER_DIP", "RING_FINGER_TIP",
    "PINKY_MCP", "PINKY_PIP", "PINKY_DIP", "PINKY_TIP",
)  # fmt: skip
"""MediaPipe's ``HandLandmark`` enum names, in its index order."""

MEDIAPIPE_TO_OURS = np.arange(21)
"""Our keypoint ``k`` is MediaPipe landmark ``MEDIAPIPE_TO_OURS[k]`` (the identity: same order)."""

# The two models inside a hand_landmarker.task bundle, and the legacy files that are the same nets.
_TASK_MEMBERS = ("hand_detector.tflite", "hand_landmarks_detector.tflite")
_LEGACY_FILES = (
    ("palm_detection_full.tflite", "hand_landmark_full.tflite"),
    ("palm_detection_lite.tflite", "hand_landmark_lite.tflite"),
)


class ColourUnavailable(RuntimeError):
    """The colour start cannot run here (no mediapipe, no model file, no registered colour);
    the message is one line saying why. Fall back to the depth detector."""


@dataclasses.dataclass(frozen=True)
class ColourHand:
    """One hand found by MediaPipe in a colour image.

    ``pixels`` (21, 2) landmark (u, v) in pixels (pixel centres at integers, the depth image's
    grid since colour is registered to it), our keypoint order; ``relative_mm`` (21,) MediaPipe's
    relative depth of each landmark in mm (from its metric world landmarks when present, else its
    normalised z scaled as x at ``nominal_depth_mm``; only differences matter); ``world_mm``
    (21, 3) the world landmarks in mm (hand-centred) or None; ``handedness`` "right"/"left" (the
    subject's hand); ``score`` MediaPipe's handedness score; ``channels`` the order it was
    found in ("rgb" or "bgr").
    """

    pixels: np.ndarray
    relative_mm: np.ndarray
    world_mm: np.ndarray | None
    handedness: str
    score: float
    channels: str = "rgb"


@dataclasses.dataclass(frozen=True)
class Lifted:
    """Landmarks lifted to 3D (:func:`lift_landmarks`).

    ``keypoints`` (21, 3) mm, camera frame (NaN where unknown and not filled); ``measured``
    (21,) bool, whose depth came from the depth image; ``surface_mm`` (21,) the surface depth
    read at each landmark (NaN where none or rejected); ``hand_depth_mm`` the hand's median
    depth; ``filled`` (21,) bool, placed from MediaPipe's relative depth.
    """

    keypoints: np.ndarray
    measured: np.ndarray
    surface_mm: np.ndarray
    hand_depth_mm: float
    filled: np.ndarray


# ----------------------------------------------------------------------------- lifting (NumPy)


def surface_offsets(shape=None) -> np.ndarray:
    """(21,) mm from the skin seen at each keypoint to the keypoint (a joint centre), from a
    ``HandShape`` (default: adult default proportions): module doc, step 2."""
    from jaxhand import hand as H

    shape = shape if shape is not None else H.HandShape.default()
    radii = np.asarray(shape.radii, float)
    half_palm = float(np.asarray(shape.palm_axes)[2])
    off = np.empty(21)
    off[0] = half_palm  # wrist: the palm's proximal end, mid-plane
    for f in range(5):
        parts = H.FINGER_PARTS[f]
        k = H.FINGER_KEYPOINTS[f]
        off[k[0]] = radii[parts[0]] if f == 0 else half_palm  # thumb CMC / finger MCP
        off[k[1]] = radii[parts[1]]
        off[k[2]] = radii[parts[2]]
        off[k[3]] = radii[parts[2]]  # tip: the distal part's axis end
    return off


def _window_samples(depth: np.ndarray, u: float, v: float, r: int) -> np.ndarray:
    h, w = depth.shape
    if not (np.isfinite(u) and np.isfinite(v)):
        return np.empty(0)
    iu, iv = int(round(u)), int(round(v))
    if not (0 <= iu < w and 0 <= iv < h):
        return np.empty(0)
    win = depth[max(iv - r, 0) : iv + r + 1, max(iu - r, 0) : iu + r + 1]
    return win[np.isfinite(win) & (win > 0)].astype(float)


def _front_median(s: np.ndarray, front_mm: float, min_samples: int) -> float:
    """Median of the samples on the front-most surface of a window (within ``front_mm`` behind
    its 20th percentile): a landmark on a finger's edge keeps the finger, not the background."""
    if s.size < min_samples:
        return float("nan")
    front = np.percentile(s, 20)
    s = s[(s >= front - front_mm) & (s <= front + front_mm)]
    return float(np.median(s)) if s.size >= min_samples else float("nan")


def _robust_line(x, y, tolerance: float, max_scale: float, min_points: int = 6):
    """(a, b) with y ≈ a x + b, 0 ≤ a ≤ ``max_scale``, fitted by least squares on the points
    within twice, then once ``tolerance`` of the previous fit (from all points), or None when
    fewer than ``min_points`` agree."""
    if x.size < min_points:
        return None
    keep, a, b = np.ones(x.size, bool), 0.0, 0.0
    for it in range(5):
        if it:
            keep = np.abs(y - a * x - b) <= tolerance * (2.0 if it == 1 else 1.0)
        if keep.sum() < min_points:
            return None
        xs, ys = x[keep], y[keep]
        var = np.var(xs)
        a = float(np.clip(np.mean((xs - xs.mean()) * ys) / var, 0.0, max_scale)) if var else 0.0
        b = float(np.mean(ys - a * xs))
    keep = np.abs(y - a * x - b) <= tolerance
    return (a, b) if keep.sum() >= min_points else None


def lift_landmarks(
    pixels,
    depth_mm,
    intr: Intrinsics,
    relative_mm=None,
    *,
    offsets=None,
    window_mm: float = 8.0,
    front_mm: float = 15.0,
    min_samples: int = 3,
    tolerance_mm: float = 30.0,
    max_spread_mm: float = 150.0,
    max_scale: float = 1.5,
    fill: bool = True,
) -> Lifted:
    """Lift 21 landmark pixels (21, 2) to camera-frame keypoints (21, 3) mm with the depth image
    (H, W) in mm (0 = none): module doc. ``relative_mm`` (21,) MediaPipe's relative depth (None:
    no consistency check and no filling); ``offsets`` (21,) skin-to-joint distances (default
    :func:`surface_offsets`); ``window_mm`` the window's width at the hand's depth;
    ``front_mm`` how far behind a window's front surface samples still count."""
    px = np.asarray(pixels, float).reshape(21, 2)
    depth = np.asarray(depth_mm, float)
    if depth.shape != intr.shape:
        raise ValueError(f"depth image is {depth.shape}, intrinsics say {intr.shape}")
    off = surface_offsets() if offsets is None else np.asarray(offsets, float).reshape(21)
    rel = None if relative_mm is None else np.asarray(relative_mm, float).reshape(21)
    none = np.zeros(21, bool)

    # 1. the hand's depth from a first look with small windows, then each landmark's surface.
    first = np.array([_front_median(_window_samples(depth, u, v, 1), front_mm, min_samples)
                      for u, v in px])  # fmt: skip
    if not np.isfinite(first).any():
        return Lifted(np.full((21, 3), np.nan), none, np.full(21, np.nan), float("nan"), none)
    z_hand = float(np.nanmedian(first))
    r = max(1, int(np.ceil(0.5 * window_mm * intr.fx / z_hand)))
    surf = np.array([_front_median(_window_samples(depth, u, v, r), front_mm, min_samples)
                     for u, v in px])  # fmt: skip
    surf[np.abs(surf - z_hand) > max_spread_mm] = np.nan

    # 2. pushed back along the viewing ray by the skin-to-joint offset.
    rays = np.column_stack([(px[:, 0] - intr.cx) / intr.fx, (px[:, 1] - intr.cy) / intr.fy,
                            np.ones(21)])  # fmt: skip
    norm = np.linalg.norm(rays, axis=1)
    z_joint = surf + off / norm

    filled = none.copy()
    if rel is not None and np.isfinite(rel).all():
        # 3. MediaPipe's relative depth, scaled and shifted to the measured depths (robust line
        # fit); measured depth far from it is rejected.
        ok = np.isfinite(z_joint)
        line = _robust_line(rel[ok], z_joint[ok], tolerance_mm, max_scale)
        if line is not None:
            pred = line[0] * rel + line[1]
            bad = ok & (np.abs(z_joint - pred) > tolerance_mm)
            z_joint[bad] = np.nan
            surf[bad] = np.nan
            # 4. the rest on their rays at MediaPipe's depth: a landmark rejected for an
            # occluder in front lies behind it, one rejected for the background in front of it.
            if fill:
                filled = ~np.isfinite(z_joint) & np.isfinite(px).all(axis=1)
                z_joint[filled] = pred[filled]
    measured = np.isfinite(z_joint) & ~filled
    return Lifted(rays * z_joint[:, None], measured, surf, z_hand, filled)


# ----------------------------------------------------------------------------- MediaPipe


def _mediapipe():
    try:
        import mediapipe as mp
    except ImportError as e:  # also when sys.modules["mediapipe"] is None
        raise ColourUnavailable(
            f"the colour start needs MediaPipe, which is not installed: {INSTALL_HINT}"
        ) from e
    return mp


def _bundle(detector: Path, landmarks: Path) -> bytes:
    """A hand_landmarker.task (a zip of the two nets), built in memory."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        z.write(detector, _TASK_MEMBERS[0])
        z.write(landmarks, _TASK_MEMBERS[1])
    return buf.getvalue()


def _model_in(folder: Path) -> tuple[str, bytes | Path] | None:
    """A model inside ``folder``: a .task file, else a pair of .tflite nets."""
    tasks = sorted(folder.glob("hand_landmarker*.task"))
    if tasks:
        return str(tasks[0]), tasks[0]
    for det, lm in (_TASK_MEMBERS, *_LEGACY_FILES):
        hits = [next(iter(sorted(folder.rglob(n))), None) for n in (det, lm)]
        if all(hits):
            return f"{hits[0]} + {hits[1]}", _bundle(*hits)
    return None


def find_model(model_path=None) -> tuple[str, bytes | Path]:
    """Where the hand landmarker model comes from: (a description, a path or a .task bundle's
    bytes). ``model_path``, else ``$JAXHAND_MEDIAPIPE_MODEL``, else one bundled with mediapipe
    (module doc); :class:`ColourUnavailable` when none is found. Never downloads."""
    given, source = model_path, "model_path"
    if given is None and os.environ.get(ENV_MODEL):
        given, source = os.environ[ENV_MODEL], ENV_MODEL
    if given is not None:
        p = Path(given).expanduser()
        if p.is_file():
            return str(p), p
        if p.is_dir():
            found = _model_in(p)
            if found is not None:
                return found
            raise ColourUnavailable(
                f"{source}: {p} holds no hand_landmarker.task and no pair of hand .tflite models"
            )
        raise ColourUnavailable(f"{source}: no MediaPipe hand model at {p}")
    mp = _mediapipe()
    root = Path(mp.__file__).parent
    found = _model_in(root)
    if found is not None:
        return f"bundled with mediapipe {getattr(mp, '__version__', '?')}: {found[0]}", found[1]
    raise ColourUnavailable(
        f"no MediaPipe hand model: mediapipe {getattr(mp, '__version__', '?')} bundles none; "
        f"give model_path or set {ENV_MODEL} to a hand_landmarker.task (nothing is downloaded)"
    )


def _check_colour(frame, intr: Intrinsics | None) -> np.ndarray:
    color = getattr(frame, "color", None)
    index = getattr(frame, "index", "?")
    if color is None:
        raise ColourUnavailable(
            f"frame {index} has no colour: the colour start needs colour registered to depth"
        )
    color = np.asarray(color)
    depth_shape = tuple(np.asarray(frame.depth_mm).shape)
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise ColourUnavailable(
            f"frame {index}: colour must be uint8 (H, W, 3) RGB, got {color.dtype} {color.shape}"
        )
    if color.shape[:2] != depth_shape or (intr is not None and depth_shape != intr.shape):
        raise ColourUnavailable(
            f"frame {index}: colour is {color.shape[1]}x{color.shape[0]}, depth "
            f"{depth_shape[1]}x{depth_shape[0]}: colour not registered to depth, refused"
        )
    return color


def _swap(label: str) -> str:
    return {"right": "left", "left": "right"}.get(label, label)


def colour_landmarks(
    color,
    model_path=None,
    *,
    channels: str = "auto",
    mirrored: bool = False,
    max_hands: int = 2,
    min_confidence: float = 0.5,
    nominal_depth_mm: float = 400.0,
    fx: float | None = None,
) -> list[ColourHand]:
    """MediaPipe's hands in an uint8 (H, W, 3) image, best first (:class:`ColourHand`, our
    keypoint order). ``channels`` "rgb", "bgr" or "auto" (module doc); ``mirrored`` swaps the
    handedness of a mirrored (selfie) image; ``fx`` the focal length (only to scale MediaPipe's
    normalised z when the model gives no world landmarks)."""
    if channels not in ("rgb", "bgr", "auto"):
        raise ValueError(f"channels must be 'rgb', 'bgr' or 'auto', got {channels!r}")
    mp = _mediapipe()
    _, model = find_model(model_path)
    color = np.asarray(color, np.uint8)
    h, w = color.shape[:2]
    base = (mp.tasks.BaseOptions(model_asset_buffer=model) if isinstance(model, bytes)
            else mp.tasks.BaseOptions(model_asset_path=str(model)))  # fmt: skip
    options = mp.tasks.vision.HandLandmarkerOptions(
        base_options=base,
        num_hands=int(max_hands),
        min_hand_detection_confidence=float(min_confidence),
        min_hand_presence_confidence=float(min_confidence),
    )
    fx = float(fx) if fx else float(w)
    orders = ["bgr"] if channels == "bgr" else ["rgb"]
    hands: list[ColourHand] = []
    with mp.tasks.vision.HandLandmarker.create_from_options(options) as landmarker:
        while orders:
            order = orders.pop(0)
            data = np.ascontiguousarray(color if order == "rgb" else color[..., ::-1])
            result = landmarker.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=data))
            for k, lms in enumerate(result.hand_landmarks):
                norm = np.array([[p.x, p.y, p.z] for p in lms], float)[MEDIAPIPE_TO_OURS]
                pixels = np.column_stack([norm[:, 0] * w - 0.5, norm[:, 1] * h - 0.5])
                world = None
                if k < len(result.hand_world_landmarks) and result.hand_world_landmarks[k]:
                    wl = result.hand_world_landmarks[k]
                    world = 1000.0 * np.array([[p.x, p.y, p.z] for p in wl], float)
                    world = world[MEDIAPIPE_TO_OURS]
                rel = world[:, 2] if world is not None else norm[:, 2] * w * nominal_depth_mm / fx
                cat = result.handedness[k][0] if k < len(result.handedness) else None
                label = (cat.category_name or "").lower() if cat is not None else ""
                label = _swap(label) if mirrored else label
                score = float(cat.score) if cat is not None else float("nan")
                hands.append(ColourHand(pixels, rel, world, label, score, order))
            best = max((c.score for c in hands), default=0.0)
            if channels == "auto" and order == "rgb" and not best >= 0.8:
                orders.append("bgr")
    hands.sort(key=lambda c: -c.score if np.isfinite(c.score) else 0.0)
    return hands


def _pick(hands: list[ColourHand], hand: str | None) -> ColourHand | None:
    if not hands:
        return None
    if hand is not None:
        if hand not in ("right", "left"):
            raise ValueError(f"hand must be 'right', 'left' or None, got {hand!r}")
        same = [c for c in hands if c.handedness == hand]
        unsure = [c for c in hands if not c.score >= SURE_LABEL]
        return same[0] if same else unsure[0] if unsure else None
    return hands[0]


def _detect(frame, intr: Intrinsics, model_path, hand, shape, lift_options, **mp_options):
    color = _check_colour(frame, intr)
    hands = colour_landmarks(color, model_path, fx=intr.fx, **mp_options)
    found = _pick(hands, hand)
    if found is None:
        return None, None, len(hands)
    offsets = surface_offsets(shape)
    lifted = lift_landmarks(found.pixels, frame.depth_mm, intr, found.relative_mm,
                            offsets=offsets, **(lift_options or {}))  # fmt: skip
    return found, lifted, len(hands)


def colour_keypoints(
    frame,
    intr: Intrinsics,
    model_path=None,
    hand: str | None = None,
    *,
    shape=None,
    lift_options: dict | None = None,
    **mp_options,
) -> np.ndarray | None:
    """The hand's 21 keypoints (21, 3) mm, camera frame, from ``frame.color`` (MediaPipe) and
    ``frame.depth_mm``, or None when MediaPipe finds no hand or the lift leaves the wrist and the
    MCP row unknown. ``hand`` "right"/"left" picks that hand among several; ``shape`` a
    ``HandShape`` for the skin-to-joint offsets; ``lift_options`` go to :func:`lift_landmarks`,
    the rest (``channels``, ``mirrored``, ``max_hands``, ``min_confidence``) to
    :func:`colour_landmarks`. :class:`ColourUnavailable` when it cannot run."""
    _, lifted, _ = _detect(frame, intr, model_path, hand, shape, lift_options, **mp_options)
    if lifted is None or not np.isfinite(lifted.keypoints[[0, 5, 9, 17]]).all():
        return None
    return lifted.keypoints


def colour_start(
    frame,
    intr: Intrinsics,
    model_path=None,
    hand: str | None = None,
    *,
    shape=None,
    lift_options: dict | None = None,
    **mp_options,
) -> dict:
    """An ``init.json``-like dict from the colour start, the keys of ``Tracker.detect_start``:
    ``frame``, ``keypoints_mm`` (21 × 3, NaN-free unless ``lift_options={"fill": False}``),
    ``hand`` ("right"/"left", MediaPipe's label unless ``hand`` is given), and ``detected``
    (``source`` "mediapipe", ``score``, ``mediapipe_hand``, ``channels``, ``n_hands``,
    ``measured`` 21 bools, ``n_measured``, ``hand_depth_mm``). ValueError when no hand is found;
    :class:`ColourUnavailable` when the colour start cannot run (module doc)."""
    found, lifted, n = _detect(frame, intr, model_path, hand, shape, lift_options, **mp_options)
    index = int(getattr(frame, "index", 0))
    if found is None:
        raise ValueError(f"frame {index}: MediaPipe found no hand in the colour image")
    if not np.isfinite(lifted.keypoints[[0, 5, 9, 17]]).all():
        raise ValueError(
            f"frame {index}: MediaPipe found a hand but the depth gives no wrist and MCP row"
        )
    label = found.handedness if found.handedness in ("right", "left") else None
    return {
        "frame": index,
        "keypoints_mm": np.asarray(lifted.keypoints, float).tolist(),
        "hand": hand or label or "right",
        "detected": {
            "source": "mediapipe",
            "score": found.score,
            "mediapipe_hand": label,
            "channels": found.channels,
            "n_hands": int(n),
            "measured": [bool(b) for b in lifted.measured],
            "n_measured": int(lifted.measured.sum()),
            "hand_depth_mm": float(lifted.hand_depth_mm),
        },
    }
