"""Joint bend from keypoints alone: a convention-free joint angle (docs/design.md, Evaluation).

The bend at each of the 15 joints is the angle, in degrees, between the bone into the joint and
the bone out of it: 0 for a straight joint, up to 180. For the MCPs and the thumb's CMC the bone
in is wrist → joint. Being a function of the 21 keypoints only, it compares a tracker with any
ground truth, whatever either's skeleton or angle convention (``angles.csv``'s flexion,
abduction and twist are the tracker's own). It folds sign (a joint swinging through straight
bends back up), mixes flexion with abduction at the MCPs and the CMC, and cannot see twist.

Joints in ``hand.JOINT_LABELS`` order: thumb_cmc, thumb_mcp, thumb_ip, then mcp, pip, dip of
index, middle, ring, little; ``BEND_TRIPLES`` holds their (in, joint, out) keypoints.

:func:`score_bends` gives, per joint, the mean absolute error over the frames where both bends
are finite, the Pearson correlation over time (NaN where either series is constant: its range
under ``CONSTANT_DEG``, or fewer than 2 frames), and the truth's bend range (max - min over the
frames where the truth is known); a joint ``moves`` when that range exceeds ``moving_deg``.
Plain NumPy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxhand.topology import FINGER_KEYPOINTS, JOINT_LABELS

__all__ = ["BEND_TRIPLES", "CONSTANT_DEG", "BendScores", "bend_angles", "score_bends"]

BEND_TRIPLES = np.array(
    [
        (int(prev), int(joint), int(nxt))
        for kps in FINGER_KEYPOINTS
        for prev, joint, nxt in zip((0, *kps[:2]), kps[:3], kps[1:], strict=True)
    ]
)
"""(15, 3) keypoints (in, joint, out) of each joint, rows in ``JOINT_LABELS`` order."""
CONSTANT_DEG = 1e-3
"""A bend series whose range is below this (degrees) is constant: its correlation is NaN."""


def bend_angles(keypoints) -> np.ndarray:
    """Bend (degrees) of the 15 joints of keypoints (..., 21, 3): (..., 15); NaN where a bone
    has zero length or a keypoint is not finite."""
    kp = np.asarray(keypoints, float)
    if kp.shape[-2:] != (21, 3):
        raise ValueError(f"keypoints must be (..., 21, 3), got {kp.shape}")
    p, j, n = (kp[..., BEND_TRIPLES[:, c], :] for c in range(3))
    with np.errstate(invalid="ignore", over="ignore"):
        u, v = j - p, n - j
        cross = np.linalg.norm(np.cross(u, v), axis=-1)
        dot = np.sum(u * v, axis=-1)
        ok = (np.linalg.norm(u, axis=-1) > 0) & (np.linalg.norm(v, axis=-1) > 0)
        ok &= np.isfinite(cross) & np.isfinite(dot)
    return np.where(ok, np.degrees(np.arctan2(cross, dot)), np.nan)


@dataclasses.dataclass(frozen=True)
class BendScores:
    """Per-joint (15,) arrays in ``JOINT_LABELS`` order and the pooled figures (degrees)."""

    error_deg: np.ndarray
    correlation: np.ndarray
    range_deg: np.ndarray
    moving: np.ndarray
    pooled_error_deg: float
    min_correlation_moving: float
    moving_deg: float

    def to_json(self) -> dict:
        """JSON-ready dict (None for NaN): pooled ``error_deg``, ``min_correlation_moving``,
        ``moving_deg``, and per joint ``error_deg``, ``correlation``, ``range_deg``, ``moving``."""

        def f(x):
            return float(x) if np.isfinite(x) else None

        per = {
            name: {
                "error_deg": f(self.error_deg[i]),
                "correlation": f(self.correlation[i]),
                "range_deg": f(self.range_deg[i]),
                "moving": bool(self.moving[i]),
            }
            for i, name in enumerate(JOINT_LABELS)
        }
        return {
            "moving_deg": float(self.moving_deg),
            "error_deg": f(self.pooled_error_deg),
            "min_correlation_moving": f(self.min_correlation_moving),
            "per_joint": per,
        }


def _bends(a, name: str) -> np.ndarray:
    a = np.asarray(a, float)
    if a.ndim == 3 and a.shape[1:] == (21, 3):
        return bend_angles(a)
    if a.ndim != 2 or a.shape[1] != 15:
        raise ValueError(f"{name}: need bends (T, 15) or keypoints (T, 21, 3), got {a.shape}")
    return a


def score_bends(pred, truth, moving_deg: float = 20.0) -> BendScores:
    """Score predicted against true bends; each is (T, 15) degrees or (T, 21, 3) keypoints.

    ``min_correlation_moving`` is the smallest correlation among the moving joints: NaN when no
    joint moves, or when a moving joint's correlation is undefined (so it passes no threshold)."""
    p, t = _bends(pred, "pred"), _bends(truth, "truth")
    if p.shape != t.shape:
        raise ValueError(f"pred {p.shape} and truth {t.shape} differ")
    both = np.isfinite(p) & np.isfinite(t)
    diff = np.abs(np.where(both, p - t, 0.0))
    n = both.sum(axis=0)
    error = np.where(n > 0, diff.sum(axis=0) / np.maximum(n, 1), np.nan)
    pooled = float(diff.sum() / both.sum()) if both.any() else np.nan
    corr = np.full(p.shape[1], np.nan)
    rng = np.full(p.shape[1], np.nan)
    for i in range(p.shape[1]):
        known = t[np.isfinite(t[:, i]), i]
        if known.size:
            rng[i] = np.ptp(known)
        x, y = p[both[:, i], i], t[both[:, i], i]
        if x.size < 2 or np.ptp(x) < CONSTANT_DEG or np.ptp(y) < CONSTANT_DEG:
            continue
        dx, dy = x - x.mean(), y - y.mean()
        corr[i] = np.clip(np.sum(dx * dy) / np.sqrt(np.sum(dx**2) * np.sum(dy**2)), -1.0, 1.0)
    moving = np.nan_to_num(rng, nan=0.0) > moving_deg
    min_corr = float(np.min(corr[moving])) if moving.any() else np.nan
    return BendScores(error, corr, rng, moving, pooled, min_corr, float(moving_deg))
