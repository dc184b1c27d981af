"""The hand model's static structure (§2.4, docs/design.md): parts, tree, joints, keypoints,
free DoF.

Parts (tree root first)::

     0 palm
     1 thumb_metacarpal   2 thumb_proximal      3 thumb_distal
     4 index_proximal     5 index_intermediate  6 index_distal
     7 middle_proximal    8 middle_intermediate 9 middle_distal
    10 ring_proximal     11 ring_intermediate  12 ring_distal
    13 little_proximal   14 little_intermediate 15 little_distal

The tree is the palm and five chains of three (``PARENT``); joint j (0..14) is between part j + 1
and its parent, with the angles (flexion, abduction, twist) in radians (``ANGLE_COLUMNS``). The
21 keypoints are in the MediaPipe order; ``FREE_DOF`` masks the anatomical degrees of freedom
among the 15 × 3 joint angles (see ``hand``). Host NumPy constants, static under ``jit``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "ANGLE_COLUMNS",
    "ANGLE_KINDS",
    "BONES",
    "DISTAL_PARTS",
    "FINGERS",
    "FINGER_KEYPOINTS",
    "FINGER_PARTS",
    "FREE_DOF",
    "JOINT_LABELS",
    "JOINT_NAMES",
    "KEYPOINT_NAMES",
    "N_JOINTS",
    "N_KEYPOINTS",
    "N_PARTS",
    "PARENT",
    "PART_NAMES",
    "TIP_KEYPOINTS",
    "angles_from_free",
    "free_angles",
]

PART_NAMES: tuple[str, ...] = (
    "palm",
    "thumb_metacarpal", "thumb_proximal", "thumb_distal",
    "index_proximal", "index_intermediate", "index_distal",
    "middle_proximal", "middle_intermediate", "middle_distal",
    "ring_proximal", "ring_intermediate", "ring_distal",
    "little_proximal", "little_intermediate", "little_distal",
)  # fmt: skip
N_PARTS = 16
FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")
FINGER_PARTS = np.arange(1, 16).reshape(5, 3)
"""(5, 3): part index of each finger's three parts, proximal to distal."""
PARENT = np.array([-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14])
"""Parent part of each part; -1 for the palm (the root)."""
DISTAL_PARTS = FINGER_PARTS[:, 2]
JOINT_NAMES: dict[str, tuple[str, str, str]] = {
    "thumb": ("cmc", "mcp", "ip"),
    **{f: ("mcp", "pip", "dip") for f in FINGERS[1:]},
}
N_JOINTS = 15
"""Joint j (0..14) is between part j + 1 and its parent."""
JOINT_LABELS: tuple[str, ...] = tuple(f"{f}_{j}" for f in FINGERS for j in JOINT_NAMES[f])
ANGLE_KINDS = ("flexion", "abduction", "twist")
ANGLE_COLUMNS: tuple[str, ...] = tuple(f"{j}_{k}" for j in JOINT_LABELS for k in ANGLE_KINDS)
"""The 45 angle column names of docs/design.md, row-major over (joint, kind)."""

KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "little_mcp", "little_pip", "little_dip", "little_tip",
)  # fmt: skip
N_KEYPOINTS = 21
FINGER_KEYPOINTS = np.arange(1, 21).reshape(5, 4)
"""(5, 4): keypoints of each finger: its three joints then its tip."""
TIP_KEYPOINTS = FINGER_KEYPOINTS[:, 3]
BONES = np.array(
    [(0, int(FINGER_KEYPOINTS[k, 0])) for k in range(5)]
    + [
        (int(FINGER_KEYPOINTS[k, j]), int(FINGER_KEYPOINTS[k, j + 1]))
        for k in range(5)
        for j in range(3)
    ]
)
"""(20, 2) keypoint pairs: wrist→first joint of each finger, then along each finger. Bone b ≥ 5
has the length of part b - 4."""

FREE_DOF = np.zeros((N_JOINTS, 3), bool)
FREE_DOF[0] = True  # thumb CMC: flexion, abduction, twist
FREE_DOF[1:3, 0] = True  # thumb MCP, IP: flexion
for _k in range(1, 5):
    FREE_DOF[3 * _k, :2] = True  # MCP: flexion, abduction
    FREE_DOF[3 * _k + 1 : 3 * _k + 3, 0] = True  # PIP, DIP: flexion
del _k
_FREE_INDEX = np.flatnonzero(FREE_DOF.ravel())


def free_angles(angles) -> jax.Array:
    """The 21 free angles (``FREE_DOF``, row-major) of joint angles (15, 3)."""
    return jnp.asarray(angles).reshape(N_JOINTS * 3)[_FREE_INDEX]


def angles_from_free(free) -> jax.Array:
    """Joint angles (15, 3) with the 21 ``free`` angles set and the others zero."""
    return jnp.zeros(N_JOINTS * 3).at[_FREE_INDEX].set(free).reshape(N_JOINTS, 3)
