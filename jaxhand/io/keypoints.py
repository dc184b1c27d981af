"""Checks of the hand annotations a recording may carry: ``init.json`` and ground truth, and
which hand (left or right) 21 keypoints are.

``init.json`` gives the starting pose, ``{"frame": int, "keypoints_mm": 21 x 3}``, optionally
``"hand": "left"`` or ``"right"``; ground truth is a (T, 21, 3) array in mm, one row per frame
in reading order. Shared by readers and writer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from jaxhand.io.errors import RecordingError

__all__ = ["HANDS", "N_KEYPOINTS", "check_keypoints_array", "keypoints_hand", "parse_init"]

N_KEYPOINTS = 21
HANDS = ("left", "right")


def parse_init(obj: Any, where: str, indices: Sequence[int] | None = None) -> dict:
    """Validate an ``init.json`` object: ``frame`` int, ``keypoints_mm`` 21 x 3 finite numbers.

    Returns the dictionary with ``keypoints_mm`` as a float64 (21, 3) array in mm.
    """
    if not isinstance(obj, dict):
        raise RecordingError(f"{where}: must be a JSON object, got {type(obj).__name__}")
    frame = obj.get("frame")
    if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
        raise RecordingError(f"{where}: 'frame' must be an integer, got {frame!r}")
    if "keypoints_mm" not in obj:
        raise RecordingError(f"{where}: no 'keypoints_mm' (21 x 3 numbers, mm)")
    try:
        kp = np.asarray(obj["keypoints_mm"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{where}: 'keypoints_mm' must be 21 x 3 numbers ({e})") from e
    if kp.shape != (N_KEYPOINTS, 3):
        raise RecordingError(
            f"{where}: 'keypoints_mm' must be {N_KEYPOINTS} x 3 numbers, got shape {kp.shape}"
        )
    if not np.isfinite(kp).all():
        raise RecordingError(f"{where}: 'keypoints_mm' has non-finite values")
    hand = obj.get("hand")
    if hand is not None and hand not in HANDS:
        raise RecordingError(f'{where}: \'hand\' must be "left" or "right", got {hand!r}')
    frame = int(frame)
    if indices is not None and frame not in set(indices):
        raise RecordingError(
            f"{where}: 'frame' {frame} is not a frame of the recording "
            f"(frames {min(indices)}..{max(indices)})"
        )
    return {**obj, "frame": frame, "keypoints_mm": kp}


def check_keypoints_array(arr: np.ndarray, where: str, n_frames: int | None = None) -> None:
    """Check a ground-truth keypoint array: shape (T, 21, 3), T = ``n_frames`` if given."""
    if arr.ndim != 3 or arr.shape[1:] != (N_KEYPOINTS, 3):
        raise RecordingError(f"{where}: keypoints must be (T, 21, 3), got shape {arr.shape}")
    if n_frames is not None and arr.shape[0] != n_frames:
        raise RecordingError(
            f"{where}: keypoints have {arr.shape[0]} rows, the recording has {n_frames} frames "
            "(one row per frame, in reading order)"
        )


_DIGITS = (1, 2, 3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19, 20)  # all but wrist and MCPs
_FLAT = 0.02  # below this share of the palm's length off its plane: a flat hand, undecided


def keypoints_hand(keypoints_mm) -> str | None:
    """Which hand 21 keypoints (MediaPipe order, mm, camera frame) are: ``"right"``,
    ``"left"``, or None when they cannot tell.

    A left hand is a mirrored right one, and a mirror flips the sign of a triple product: with
    the palm's axis ``a`` (wrist to middle MCP) and its breadth ``b`` (little MCP to index MCP),
    the thumb and the flexed fingers lie on the palmar side of the palm, along ``a × b`` on a
    left hand and against it on a right one. The sign of the digits' mean offset along it is
    the answer; a hand flatter than 2 % of its palm's length (a hand drawn in a plane, which is
    its own mirror image) and keypoints with NaN cannot tell.
    """
    kp = np.asarray(keypoints_mm, np.float64)
    if kp.shape != (N_KEYPOINTS, 3) or not np.isfinite(kp).all():
        return None
    a, b = kp[9] - kp[0], kp[5] - kp[17]
    n = np.cross(a, b)
    size = float(np.linalg.norm(a))
    if not size > 0 or not np.linalg.norm(n) > 0:
        return None
    n /= np.linalg.norm(n)
    centre = kp[[0, 5, 9, 13, 17]].mean(axis=0)
    offset = float(np.mean((kp[list(_DIGITS)] - centre) @ n))
    if abs(offset) < _FLAT * size:
        return None
    return "left" if offset > 0 else "right"
