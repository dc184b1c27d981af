"""Algorithm 3 step 7 with our rules on it: which region pixels are the hand, and the next hand
point.

The thesis cuts the hand from the arm region at the fitted wrist (:func:`cut`). Ours
(:func:`hand_step`): without an arm fit, the hand is the ball of ``hand_ball_mm`` (None:
``max_hand_mm / 2``) around the hand point; ``arm_along_hand``, ``arm_cuts_palm`` and
``wrist_in_palm`` (:mod:`.rules`) check the arm fit and its wrist cut against the hand; and the
next hand point is the fit's palm (wrist + palm offset along the forearm) where a bent fit
places it, else where the data lead (:mod:`.follow`). Positions in mm.
"""

from __future__ import annotations

import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.segment import rules
from jaxhand.segment.arm import ArmFit
from jaxhand.segment.config import SegmentConfig
from jaxhand.segment.follow import follow
from jaxhand.segment.hand_points import hand_pixels, region_points

__all__ = ["cut", "hand_step"]


def cut(depth, region, intr: Intrinsics, max_hand_mm: float, arm: ArmFit | None, hand_point,
        wrist=None, ball_mm: float | None = None) -> np.ndarray:  # fmt: skip
    """Hand mask (H, W) bool of ``region``: past the wrist plane of ``arm`` (at ``wrist`` (3,)
    mm when given, else the fit's), within ``max_hand_mm`` of the wrist; without an arm
    (None), the pixels within ``ball_mm`` (None: ``max_hand_mm / 2``) of ``hand_point``."""
    if arm is None:
        ball = max_hand_mm if ball_mm is None else 2.0 * ball_mm
        return hand_pixels(depth, region, intr, hand_point=hand_point, max_hand_mm=ball)
    return hand_pixels(depth, region, intr, wrist=arm.wrist if wrist is None else wrist,
                       lower_dir=arm.lower_dir, max_hand_mm=max_hand_mm)  # fmt: skip


def hand_step(depth, region, intr: Intrinsics, cfg: SegmentConfig, arm: ArmFit, hp, *,
              own_hp: bool, last_dir, shift_offset, flags: list,
              hand_axis=None):  # fmt: skip
    """(hand mask, whether the arm fit is trusted, next hand point (3,)) of one frame; appends
    the flags of the rules that fired. ``own_hp``: the hand point is the segmenter's own (no
    tracker); ``last_dir`` the last trusted forearm direction; ``shift_offset`` the follow
    offset (:func:`.follow.follow`); ``hand_axis`` the tracked palm's axis (None: unknown)."""

    def ball():
        return cut(depth, region, intr, cfg.max_hand_mm, None, hp, ball_mm=cfg.hand_ball_mm)

    def data_lead(v):  # where the data lead the hand point
        return follow(region_points(depth, region, intr)[2], hp, v, shift_offset, cfg.follow,
                      max_hand_mm=cfg.max_hand_mm, min_points=cfg.min_hand_points)  # fmt: skip

    if not arm.ok:
        flags.append("no_arm")
        return ball(), False, data_lead(last_dir)
    if cfg.arm_along_hand and rules.arm_against_hand(arm, hand_axis):
        flags.append("arm_against_hand")
        return ball(), False, data_lead(last_dir)
    hand = cut(depth, region, intr, cfg.max_hand_mm, arm, hp)
    if cfg.arm_cuts_palm is not None and rules.palm_cut(
        depth, region, hand, intr, hp, cfg.arm_cuts_palm, max_hand_mm=cfg.max_hand_mm,
        min_points=cfg.min_hand_points,
    ):  # fmt: skip
        flags.append("arm_cuts_palm")
        return ball(), False, data_lead(last_dir)
    offset = cfg.arm.palm_offset_mm
    follows = own_hp and arm.straight  # the wrist hung on our own hand point: follow the data
    next_hp = data_lead(arm.lower_dir) if follows else arm.wrist + offset * arm.lower_dir
    if cfg.wrist_in_palm is not None:
        wrist = rules.wrist_in_palm(arm, hp, offset, cfg.wrist_in_palm)
        if wrist is not None:
            flags.append("wrist_in_palm")
            hand = cut(depth, region, intr, cfg.max_hand_mm, arm, hp, wrist=wrist)
            if not follows:
                next_hp = np.asarray(hp, float)  # the cut's wrist + palm offset
    return hand, True, next_hp
