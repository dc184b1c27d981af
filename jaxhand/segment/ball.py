"""The small object of the reaching task: a ball found in each frame, remembered while hidden
(ours: the thesis left object occlusion to future work, §5.3).

In a reach-to-grasp the hand closes round the object, and the object and the digits behind it
drop out of sight together; nothing in the depth says where a hidden digit went, but it touches
what the hand holds. So the host finds the ball, remembers it while it is hidden, and tells the
device step where it is while the hand holds it (``HandObservation.ball``; the refinement's
contact term, ``jaxhand.refine``). What it was measured to do: ``docs/segment_rules.md``.

* :func:`find_ball` — in one frame: the non-skin pixels that are neither the table plane nor
  the hand, within ``near_mm`` of the hand's centroid; their largest connected component; a
  sphere fitted to it (:func:`fit_sphere`), kept when it is a plausible small ball (enough
  pixels, a radius in range, a small residual, its centre behind the surface seen) and when it
  is an object at all: a patch with an inside, not a band of a sensor's edge pixels round the
  hand (``min_solid``); a surface that lies on the sphere as far as it goes in depth, past the
  search's cut, not the cut-off end of a sleeve or an arm that goes on beyond it (``max_off``);
  and a solid the hand's own points do not lie inside (``max_inside``).
* :class:`BallMemory` — across frames: a ball seen is where the data put it; a ball not seen
  stays where it was, unless the hand holds it — at least ``grasp_tips`` fingertips of the
  hand's pose within ``grasp_mm`` of its surface — and then it moves with the palm (its
  position in the palm frame fixed when the hand took it). The tracker gives it the pose its
  step starts from (the last tracked pose moved by the motion model), so that the ball does not
  lag the hand by a frame.

All host NumPy/OpenCV, deterministic (no random sampling).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from jaxhand.camera import Intrinsics, backproject
from jaxhand.hand import TIP_KEYPOINTS

__all__ = [
    "BallConfig",
    "BallMemory",
    "find_ball",
    "fit_sphere",
    "solid_share",
    "surface_of",
]


@dataclasses.dataclass(frozen=True)
class BallConfig:
    """Parameters of the ball's detection and memory (mm, pixels)."""

    near_mm: float = 120.0  # object pixels within this distance of the hand's centroid
    min_pixels: int = 60
    min_radius_mm: float = 8.0
    max_radius_mm: float = 60.0
    max_rms_mm: float = 3.0
    min_solid: float = 0.3  # share of its pixels a 3×3 erosion keeps (an edge band keeps none)
    continue_mm: float = 15.0  # a neighbour this close in depth continues the surface
    off_mm: float = 9.0  # a point of that surface this far from the sphere is not the ball's
    max_off: float = 0.2  # a surface with more of those is a larger object's (sleeve, arm)
    inside_mm: float = 10.0  # a hand point this deep inside the sphere is inside it
    max_inside: float = 0.05  # the share of hand points a ball may hold inside (noise)
    grasp_mm: float = 15.0  # a fingertip this close to the ball's surface touches it
    grasp_tips: int = 2  # the hand holds the ball when this many fingertips touch it


def fit_sphere(points) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere through ``points`` (n, 3): (centre (3,), radius, RMS distance of the
    points to the sphere). The algebraic fit (|p|² = 2 p·c + r² − |c|², linear) starts a few
    Gauss–Newton steps on the geometric distances |p − c| − r."""
    P = np.asarray(points, np.float64)
    if len(P) < 4:
        raise ValueError(f"a sphere needs at least 4 points, got {len(P)}")
    A = np.c_[2.0 * P, np.ones(len(P))]
    x, *_ = np.linalg.lstsq(A, (P**2).sum(1), rcond=None)
    c = x[:3]
    r = float(np.sqrt(max(x[3] + c @ c, 1e-9)))
    for _ in range(10):
        d = P - c
        n = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        J = np.c_[-d / n[:, None], -np.ones(len(P))]
        step, *_ = np.linalg.lstsq(J, -(n - r), rcond=None)
        c, r = c + step[:3], r + float(step[3])
        if np.abs(step).max() < 1e-4:
            break
    rms = float(np.sqrt(np.mean((np.linalg.norm(P - c, axis=1) - r) ** 2)))
    return c, abs(r), rms


def find_ball(
    depth_mm: np.ndarray,
    object_mask: np.ndarray,
    hand_mask: np.ndarray,
    intrinsics: Intrinsics,
    config: BallConfig = BallConfig(),
) -> np.ndarray | None:
    """The ball (centre x, y, z, radius; float32 (4,), camera frame mm) among the pixels of
    ``object_mask`` (the candidates: with depth, neither skin nor the table plane) near the
    hand's pixels, or None when none is found (module doc)."""
    depth = np.asarray(depth_mm, np.float32)
    hand = np.asarray(hand_mask, bool) & (depth > 0)
    if not hand.any():
        return None
    rows, cols = np.nonzero(hand)
    z_min = max(float(depth[rows, cols].min()), 1.0)
    pad = int(np.ceil(config.near_mm * intrinsics.fx / z_min))
    a, b = max(0, rows.min() - pad), min(depth.shape[0], rows.max() + pad + 1)
    c, e = max(0, cols.min() - pad), min(depth.shape[1], cols.max() + pad + 1)
    win = (slice(a, b), slice(c, e))
    cand = np.asarray(object_mask, bool)[win] & (depth[win] > 0) & ~hand[win]
    # near the hand: within near_mm of its centroid (before the components, so that the ball
    # is not joined to what lies beyond it in the image: the body, the other arm)
    hand_pts = backproject(cols, rows, depth[rows, cols], intrinsics)
    hand_centre = hand_pts.mean(axis=0)
    rr, cc = np.nonzero(cand)
    pts = backproject(cc + c, rr + a, depth[rr + a, cc + c], intrinsics)
    near = np.linalg.norm(pts - hand_centre, axis=1) < config.near_mm
    if int(near.sum()) < config.min_pixels:
        return None
    beyond = cand.copy()
    beyond[rr[near], cc[near]] = False
    cand[:] = False
    cand[rr[near], cc[near]] = True
    n, lab = cv2.connectedComponents(cand.view(np.uint8), connectivity=8)
    sizes = np.bincount(lab.ravel(), minlength=n)
    for k in np.argsort(sizes[1:])[::-1][:2] + 1:  # the two largest components
        if sizes[k] < config.min_pixels:
            break
        mask = lab == k
        kr, kc = np.nonzero(mask)
        comp = backproject(kc + c, kr + a, depth[kr + a, kc + c], intrinsics)
        centre, radius, rms = fit_sphere(comp)
        if not (
            config.min_radius_mm <= radius <= config.max_radius_mm
            and rms <= config.max_rms_mm
            and centre[2] > float(np.median(comp[:, 2]))  # behind the surface the camera sees
        ):
            continue
        if solid_share(mask) < config.min_solid:
            continue
        # the whole surface this patch belongs to, past the search's cut: a ball's lies on it
        grown = surface_of(mask, beyond, depth[win], config.continue_mm)
        gr, gc = np.nonzero(grown)
        surf = backproject(gc + c, gr + a, depth[gr + a, gc + c], intrinsics)
        off = np.abs(np.linalg.norm(surf - centre, axis=1) - radius) > config.off_mm
        if float(np.mean(off)) > config.max_off:
            continue
        inside = np.linalg.norm(hand_pts - centre, axis=1) < radius - config.inside_mm
        if float(np.mean(inside)) > config.max_inside:
            continue
        return np.array([*centre, radius], np.float32)
    return None


def solid_share(mask: np.ndarray) -> float:
    """The share of ``mask``'s pixels that a 3×3 erosion keeps: near 1 for a disc many pixels
    across, 0 for a band one or two pixels wide (the edge pixels a depth sensor smears round a
    nearer surface)."""
    n = int(mask.sum())
    if n == 0:
        return 0.0
    kept = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0)
    return float(kept.sum()) / n


def surface_of(mask: np.ndarray, candidates: np.ndarray, depth: np.ndarray,
               step_mm: float) -> np.ndarray:  # fmt: skip
    """The surface ``mask`` belongs to: ``mask`` and the ``candidates`` pixels reached from it
    through 8-neighbours within ``step_mm`` of each other in depth (a flood fill on the depth
    image)."""
    grown = np.zeros(mask.shape, bool)
    block = np.pad(~(candidates | mask), 1, constant_values=True).astype(np.uint8)
    img = np.where(candidates | mask, depth, 0.0).astype(np.float32)
    flags = 8 | cv2.FLOODFILL_MASK_ONLY | (2 << 8)
    for _ in range(8):  # a component split by a depth step seeds again from its other piece
        left = mask & ~grown
        if not left.any():
            break
        r, c = np.argwhere(left)[0]
        fill = block.copy()
        cv2.floodFill(img, fill, (int(c), int(r)), 0, step_mm, step_mm, flags)
        grown |= fill[1:-1, 1:-1] == 2
    return grown | mask


@dataclasses.dataclass
class BallMemory:
    """Where the ball is from frame to frame (module doc). ``ball`` (4,) centre and radius, or
    None before one is seen; ``held`` whether the last tracked pose holds it; ``local`` its
    centre in the palm frame while held."""

    config: BallConfig = dataclasses.field(default_factory=BallConfig)
    ball: np.ndarray | None = None
    held: bool = False
    local: np.ndarray | None = None

    def update(self, seen, palm_centre, palm_rotation, keypoints) -> np.ndarray | None:
        """This frame's ball from its detection ``seen`` ((4,) or None) and the hand's pose
        (palm centre (3,), rotation (3, 3), keypoints (21, 3)): the ball the device step
        is given — only while the hand holds it, whether seen or not — or None."""
        centre = np.asarray(palm_centre, np.float64)
        R = np.asarray(palm_rotation, np.float64)
        if seen is not None:
            self.ball = np.asarray(seen, np.float32).copy()
        elif self.ball is not None and self.held and self.local is not None:
            self.ball = np.array([*(centre + R @ self.local), self.ball[3]], np.float32)
        if self.ball is None:
            self.held = False
            return None
        c, r = self.ball[:3].astype(np.float64), float(self.ball[3])
        tips = np.asarray(keypoints, np.float64)[TIP_KEYPOINTS]
        gap = np.abs(np.linalg.norm(tips - c, axis=1) - r)
        held = int(np.sum(gap < self.config.grasp_mm)) >= self.config.grasp_tips
        if held and (not self.held or seen is not None):  # taken now, or seen: its place
            self.local = R.T @ (c - centre)
        self.held = held
        return self.ball.copy() if held else None
