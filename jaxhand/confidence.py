"""A confidence in [0, 1] for each keypoint of a tracked frame, from how much of the data
supports the parts it sits on.

A part that the camera sees and the model explains covers about as many hand pixels as its
projected area predicts, each within ``OUTLIER_MM`` of the part; a part hidden behind the palm,
cut off by the segmentation, or placed where there is no hand covers few or none. So a part's
*support* is the number of hand pixels nearest to it and within ``OUTLIER_MM`` of its surface,
divided by the pixels its silhouette would cover at its depth (``expected_pixels``), capped
at 1. A keypoint's confidence is the support of the part it ends (a fingertip, the wrist) or the
mean of the two parts it joins, set to 0 in a frame flagged ``lost`` or ``no_data`` and halved
in one flagged ``low_quality``: those frames' poses are guesses or poorly fitted.

It is a measure of evidence, not a calibrated probability: a keypoint of low confidence is one
the frame's data say little about, whose position comes mostly from the model and the motion.
Host NumPy, once per frame on the points the quality figures already use.
"""

from __future__ import annotations

import math

import numpy as np

from jaxhand import hand as H
from jaxhand.camera import Intrinsics
from jaxhand.model_distance import OUTLIER_MM, part_distances

__all__ = [
    "KEYPOINT_PARTS",
    "expected_pixels",
    "keypoint_confidence",
    "part_support",
    "support_from_distances",
]


def _keypoint_parts() -> np.ndarray:
    """(21, 2) the parts each keypoint lies on: the wrist and the tips one part (twice), each
    joint its parent and child."""
    out = np.zeros((H.N_KEYPOINTS, 2), int)
    for f in range(5):
        parts = H.FINGER_PARTS[f]
        for j in range(3):
            parent = 0 if j == 0 else int(parts[j - 1])
            out[H.FINGER_KEYPOINTS[f, j]] = (parent, int(parts[j]))
        out[H.FINGER_KEYPOINTS[f, 3]] = (int(parts[2]), int(parts[2]))
    return out


KEYPOINT_PARTS = _keypoint_parts()
"""(21, 2) part indices each keypoint's confidence is averaged over (module doc)."""


def expected_pixels(parts: H.PartPoses, shape: H.HandShape, intr: Intrinsics) -> np.ndarray:
    """(16,) pixels each part's silhouette covers seen on its own: its projected area (mm²)
    times fx·fy / z² at its centre's depth, for the view direction v at angle θ to its axis.
    A phalanx (length L, radius ρ) covers 2ρL sin θ + πρ² |cos θ|; a distal one, a cylinder
    of length L − ρ ended by a hemisphere, 2ρ(L − ρ) sin θ + πρ² (1 + |cos θ|) / 2. The palm,
    an ellipsoid (a, b, c) cut at x = ±h, covers π a b c |(v_x/a, v_y/b, v_z/c)| times the
    share of its broad ellipse the cut keeps, that share weighted by sin of the view's angle
    to x (an end-on view loses nothing to the cut)."""
    c = np.asarray(parts.centre, float)
    R = np.asarray(parts.rotation, float)
    L = np.asarray(shape.lengths, float)
    rho = np.asarray(shape.radii, float)
    view = c / np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-9)
    area = np.zeros(H.N_PARTS)
    for i in range(H.N_PARTS):
        v = R[i].T @ view[i]  # the view direction in the part's frame
        cos = min(1.0, abs(float(v[0])))
        sin = math.sqrt(1.0 - cos * cos)
        if i == 0:
            a, b, cc = np.asarray(shape.palm_axes, float)
            k = min(1.0, L[0] / 2 / a)  # the cut's half-width over the semi-axis
            kept = 2 / math.pi * (math.asin(k) + k * math.sqrt(1.0 - k * k))
            full = math.pi * a * b * cc * math.sqrt((v[0] / a) ** 2 + (v[1] / b) ** 2
                                                    + (v[2] / cc) ** 2)  # fmt: skip
            area[i] = full * (1.0 - (1.0 - kept) * sin)
        elif i in H.DISTAL_PARTS:
            r = rho[i]
            area[i] = 2 * r * max(L[i] - r, 0.0) * sin + math.pi * r * r * (1.0 + cos) / 2
        else:
            area[i] = 2 * rho[i] * L[i] * sin + math.pi * rho[i] ** 2 * cos
    z = np.maximum(c[:, 2], 1.0)
    return area * intr.fx * intr.fy / z**2


def part_support(points, parts: H.PartPoses, shape: H.HandShape, intr: Intrinsics) -> np.ndarray:
    """(16,) support of each part (module doc): hand points (N, 3) mm nearest to it and within
    ``OUTLIER_MM`` of its surface, over its ``expected_pixels``, capped at 1; zeros without
    points."""
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    return support_from_distances(part_distances(p, parts, shape), parts, shape, intr)


def support_from_distances(d, parts: H.PartPoses, shape: H.HandShape, intr: Intrinsics):
    """:func:`part_support` from the points' signed distances to each part (N, 16) mm
    (``model_distance.part_distances``), for a caller that has them already."""
    d = np.asarray(d, float).reshape(-1, H.N_PARTS)
    if not len(d):
        return np.zeros(H.N_PARTS)
    nearest = np.argmin(d, axis=1)
    near = np.abs(d[np.arange(len(d)), nearest]) <= OUTLIER_MM
    counts = np.bincount(nearest[near], minlength=H.N_PARTS).astype(float)
    expected = expected_pixels(parts, shape, intr)
    return np.clip(counts / np.maximum(expected, 1.0), 0.0, 1.0)


def keypoint_confidence(support, *, lost=False, no_data=False, low_quality=False) -> np.ndarray:
    """(21,) keypoint confidences from the parts' ``support`` (16,) and the frame's flags
    (module doc)."""
    s = np.asarray(support, float)
    conf = s[KEYPOINT_PARTS].mean(axis=1)
    if lost or no_data:
        return np.zeros(H.N_KEYPOINTS)
    return conf * (0.5 if low_quality else 1.0)
