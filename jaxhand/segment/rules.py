"""The rules we added to the thesis's steps 4 and 7, one function each (ours, not the thesis's).

* :func:`skin_near_hand` (``SegmentConfig.skin_near_hand``), after step 4: skin pixels near the
  hand point join the arm region even where they are cut off from the seed (a hand split by a
  held ball or by shadow holes between the fingers).
* :func:`arm_against_hand` (``arm_along_hand``), in step 7: an arm fit whose forearm points
  against the tracked hand's axis took the hand for a forearm (a sleeve hides the real one),
  and its cut would drop the fingers; the hand-point ball is used.
* :func:`palm_cut` (``arm_cuts_palm``), in step 7: an arm fit whose wrist cut keeps much less
  than the ball around the hand point disagrees with the hand, and the ball is used.
* :func:`wrist_in_palm` (``wrist_in_palm``), in step 7: a trusted fit whose wrist lies inside
  the palm is cut behind the hand point instead, so that the palm's base is kept.
* :func:`table_touching` (``table_rescue``), after step 7: table-plane pixels touching the
  hand above the plane (fingers resting on the table) are given back to it.

Each is called by :meth:`jaxhand.segment.Segmenter._segment` where its config is on; the arm
retry (``arm_retry``) is :meth:`jaxhand.segment.Segmenter._retry_arm`. What each was measured
to fix: ``docs/segment_rules.md``.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.segment.arm import ArmFit
from jaxhand.segment.config import PalmCutCheck, TableRescue, WristInPalm
from jaxhand.segment.hand_points import hand_pixels
from jaxhand.segment.plane import Plane, plane_distance

__all__ = ["arm_against_hand", "palm_cut", "skin_near_hand", "table_touching", "wrist_in_palm"]


def skin_near_hand(depth, skin, intr: Intrinsics, hand_point, max_hand_mm: float) -> np.ndarray:
    """Skin pixels (H, W) bool within ``max_hand_mm / 2`` of the hand point (3,) mm: the hand's
    skin, whether or not it is connected to the seed's component (ORed into the region)."""
    return hand_pixels(depth, skin, intr, hand_point=hand_point, max_hand_mm=max_hand_mm)


def arm_against_hand(arm: ArmFit, hand_axis) -> bool:
    """Whether the fit's forearm (elbow → wrist) points more than 90° from ``hand_axis`` (3,),
    the tracked palm's wrist → knuckles axis (False when that is None). The wrist bends at most
    about 80° either way, so a forearm beyond 90° of the hand runs the wrong way: its "wrist"
    lies among the fingers, and the cut past it would keep the palm and forearm without them."""
    if hand_axis is None or not np.all(np.isfinite(hand_axis)):
        return False
    return float(np.asarray(arm.lower_dir, float) @ np.asarray(hand_axis, float)) < 0.0


def palm_cut(depth, region, hand, intr: Intrinsics, hand_point, rule: PalmCutCheck, *,
             max_hand_mm: float, min_points: int) -> bool:  # fmt: skip
    """Whether the arm's wrist cut ``hand`` keeps less than ``rule.keep`` of the pixels of the
    hand-point ball (region pixels within ``max_hand_mm / 2`` of the hand point; at least
    ``min_points`` of them). A cut keeping so little disagrees with the hand (a raised hand
    whose forearm hides behind it, where a wrong straight fit puts the wrist into the palm); a
    right cut keeps about as many pixels as the ball."""
    ball = hand_pixels(depth, region, intr, hand_point=hand_point, max_hand_mm=max_hand_mm)
    n = int(ball.sum())
    return n >= min_points and int(hand.sum()) < rule.keep * n


def wrist_in_palm(arm: ArmFit, hand_point, palm_offset_mm: float, rule: WristInPalm):
    """Where to cut the hand from a trusted arm fit whose wrist lies in the palm: (3,) mm,
    ``palm_offset_mm`` behind the hand point (the palm centre) along the forearm, when the fit's
    wrist lies more than ``rule.slack_mm`` nearer the hand point than that; else None (the
    fit's wrist stands). A RANSAC fit now and then ends the forearm inside the palm, and its
    cut then drops the palm's base and the thumb's."""
    along = float((np.asarray(hand_point) - arm.wrist) @ arm.lower_dir)
    if along >= palm_offset_mm - rule.slack_mm:
        return None
    return np.asarray(hand_point, float) - palm_offset_mm * np.asarray(arm.lower_dir, float)


def table_touching(raw_depth, plane_mask, plane: Plane, hand, intr: Intrinsics,
                   rule: TableRescue) -> np.ndarray | None:  # fmt: skip
    """Table-plane pixels (H, W) bool (of ``plane_mask``, depth ``raw_depth`` mm) lying more
    than ``rule.above_plane_mm`` above ``plane`` and 8-connected to ``hand`` (H, W) bool, within
    ``rule.window_mm`` (at the hand's nearest depth) of its bounding box; None when no plane
    pixel lies that high. The caller cuts them as it cut the hand (step 7)."""
    rows, cols = np.nonzero(hand)
    pad = int(np.ceil(rule.window_mm * intr.fx / max(float(raw_depth[rows, cols].min()), 1.0)))
    a, b = max(0, rows.min() - pad), min(hand.shape[0], rows.max() + pad + 1)
    c, e = max(0, cols.min() - pad), min(hand.shape[1], cols.max() + pad + 1)
    win = (slice(a, b), slice(c, e))
    wi = dataclasses.replace(intr, width=e - c, height=b - a, cx=intr.cx - c, cy=intr.cy - a)
    pm = plane_mask[win]
    dist = plane_distance(np.where(pm, raw_depth[win], 0.0).astype(np.float32), wi, plane)
    cand = pm & (np.nan_to_num(dist, nan=-1.0) > rule.above_plane_mm)
    if not cand.any():
        return None
    h = hand[win]
    n, lab = cv2.connectedComponents((h | cand).view(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[np.unique(lab[h])] = True
    keep[0] = False
    add = np.zeros_like(hand)
    add[win] = cand & keep[lab]
    return add
