"""The refinement's 27 parameters and the kinematic pose they stand for: the wrist (mm), a rotation
vector ω of the palm about a base orientation (R = R₀·exp(ω)) and the 21 free joint angles of
``hand.FREE_DOF`` (rad; the other angles are the anatomical model's zeros). Also which free angle
belongs to which digit, and which of them are flexions."""

from __future__ import annotations

import numpy as np

from jaxhand import hand as H
from jaxhand import rotations as rot

__all__ = ["DIGIT_FREE", "open_angles", "params_from", "pose_of"]

# the free angles (hand.FREE_DOF, row-major) of each digit: thumb CMC f, a, t, MCP, IP; then
# for each finger MCP f, a, PIP, DIP
DIGIT_FREE = tuple(tuple(range(5)) if k == 0 else tuple(range(4 * k + 1, 4 * k + 5))
                   for k in range(5))  # fmt: skip
_FLEXIONS = ((0, 3, 4), (0, 2, 3))  # among a digit's free angles: the thumb's; a finger's
PIP = np.array([DIGIT_FREE[k][2] for k in range(1, 5)])  # the fingers' PIP flexions
DIP = np.array([DIGIT_FREE[k][3] for k in range(1, 5)])  # and their DIP flexions
ABDUCTION = np.array([DIGIT_FREE[k][1] for k in range(1, 5)])  # the fingers' MCP abductions
THUMB_TWIST = DIGIT_FREE[0][2]  # the thumb's CMC twist among the free angles
THUMB_DISTAL = np.asarray(DIGIT_FREE[0][3:5])  # and its MCP and IP flexions
DIGIT_OF_FREE = np.array([k for k in range(5) for _ in DIGIT_FREE[k]])


def flexion_index(digit: int) -> np.ndarray:
    """The free-angle indices of digit ``digit``'s flexions."""
    return np.asarray(DIGIT_FREE[digit])[list(_FLEXIONS[min(digit, 1)])]


NON_FLEXION = ~np.isin(np.arange(21), np.concatenate([flexion_index(k) for k in range(5)]))


def open_angles(free, digit: int, level: float = 0.0):
    """The free angles with digit ``digit`` (0 thumb … 4 little) at flexion ``level`` (rad):
    every flexion of the digit set to it, 0 straightens it (a finger keeps its MCP abduction;
    the thumb keeps its CMC abduction and twist)."""
    return free.at[flexion_index(digit)].set(level)


def pose_of(params, base_rotation) -> H.KinematicPose:
    """The kinematic pose of ``params`` ({"wrist", "w", "angles"}) about ``base_rotation``."""
    angles = H.angles_from_free(params["angles"])
    return H.KinematicPose(params["wrist"], base_rotation @ rot.exp_so3(params["w"]), angles)


def params_from(pose: H.KinematicPose, base_rotation) -> dict:
    """The parameters of ``pose`` about ``base_rotation`` (the inverse of :func:`pose_of`)."""
    w = rot.log_so3(base_rotation.T @ pose.palm_rotation)
    return {"wrist": pose.wrist, "w": w, "angles": H.free_angles(pose.angles)}
