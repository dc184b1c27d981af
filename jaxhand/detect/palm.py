"""Palm frames a detection starts from, from the hand's points and the arm fit (host NumPy).

The palm's long axis x (wrist → middle MCP) is close to the forearm's axis (elbow → wrist)
when the arm fit found one, and to the direction from the wrist to the hand's farthest point
(the fingertips of an open hand); without an arm, the hand points' principal axis, either
way round. About each axis the dorsal normal z may point anywhere (pronation and supination):
``rolls`` of them evenly round; the wrist may flex: ``flexions`` about the palm's y. Frames
are right-handed, columns (x, y, z) in the camera frame (``hand`` module doc).
"""

from __future__ import annotations

import numpy as np

__all__ = ["palm_axes", "palm_frames"]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else v


def palm_axes(points, wrist=None, forearm=None, tip=None, min_angle_deg: float = 15.0):
    """Candidate long axes (A, 3) unit of the palm: the ``forearm`` direction (elbow → wrist)
    and the direction ``wrist`` → ``tip`` when given, else both signs of the principal axis of
    ``points`` (N, 3) mm; axes within ``min_angle_deg`` of one already listed are dropped."""
    axes = []
    if forearm is not None and np.all(np.isfinite(forearm)):
        axes.append(_unit(forearm))
    if wrist is not None and tip is not None and np.all(np.isfinite(wrist)):
        axes.append(_unit(np.asarray(tip, float) - wrist))
    if not axes:
        p = np.asarray(points, float)
        c = p - p.mean(axis=0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        axes += [vt[0], -vt[0]]
    keep = []
    cos = np.cos(np.deg2rad(min_angle_deg))
    for a in axes:
        if all(float(a @ b) < cos for b in keep):
            keep.append(a)
    return np.stack(keep)


def palm_frames(axes, rolls: int = 12, flexions_deg=(-30.0, 0.0, 30.0)) -> np.ndarray:
    """(A × rolls × F, 3, 3) palm rotations: each axis of ``axes`` (A, 3), its dorsal normal
    turned ``rolls`` times evenly about it, the whole frame then flexed by each angle of
    ``flexions_deg`` about its y (positive: towards the palm)."""
    out = []
    for x in np.asarray(axes, float):
        x = _unit(x)
        ref = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = _unit(ref - (ref @ x) * x)
        e2 = np.cross(x, e1)
        for k in range(rolls):
            t = 2 * np.pi * k / rolls
            z = np.cos(t) * e1 + np.sin(t) * e2
            y = np.cross(z, x)
            R = np.stack([x, y, z], axis=1)
            for f in np.deg2rad(np.asarray(flexions_deg, float)):
                c, s = np.cos(f), np.sin(f)
                # about the palm's y: x tips towards -z (the palm side) for positive flexion
                Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
                out.append(R @ Ry)
    return np.asarray(out, np.float32)
