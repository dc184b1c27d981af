"""The finger configurations a detection starts from: hand shapes people make at a table.

Each entry is the 15 joints' (flexion, abduction, twist) in degrees (``hand.JOINT_LABELS``
rows, anatomical signs: flexion towards the palm, abduction radial), inside the default joint
limits. The continuous solve moves each start to the nearest fit, so the library need only
put one start in each basin: open and spread, relaxed, half closed (a grasp), a fist, pointing,
a pinch, and the counting shapes that leave some fingers out.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LIBRARY", "library_angles"]


def _hand(fingers, thumb, spread=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """(15, 3) degrees: ``fingers`` four (MCP, PIP, DIP) flexions (index … little),
    ``thumb`` (CMC flexion, CMC abduction, CMC twist, MCP, IP), ``spread`` MCP abductions."""
    a = np.zeros((15, 3))
    cf, ca, ct, mcp, ip = thumb
    a[0] = (cf, ca, ct)
    a[1, 0], a[2, 0] = mcp, ip
    for k, (flex, ab) in enumerate(zip(fingers, spread, strict=True)):
        a[3 + 3 * k : 6 + 3 * k, 0] = flex
        a[3 + 3 * k, 1] = ab
    return a


_OPEN, _RELAXED, _HALF, _CLOSED = (0, 0, 0), (20, 30, 20), (45, 55, 35), (85, 100, 60)
_SPREAD = (12.0, 0.0, -10.0, -20.0)
_THUMB_OUT, _THUMB_REST = (10, 40, -60, 0, 0), (20, 30, -65, 15, 15)
_THUMB_OPPOSED, _THUMB_IN = (40, 35, -90, 20, 20), (45, 10, -80, 40, 40)

LIBRARY: dict[str, np.ndarray] = {
    "open": _hand([_OPEN] * 4, _THUMB_OUT),
    "spread": _hand([_OPEN] * 4, _THUMB_OUT, _SPREAD),
    "relaxed": _hand([_RELAXED] * 4, _THUMB_REST),
    "grasp": _hand([_HALF] * 4, _THUMB_OPPOSED),
    "fist": _hand([_CLOSED] * 4, _THUMB_IN),
    "point": _hand([_OPEN] + [_CLOSED] * 3, _THUMB_IN),
    "pinch": _hand([_HALF, _RELAXED, _RELAXED, _RELAXED], _THUMB_OPPOSED),
    "two": _hand([_OPEN, _OPEN, _CLOSED, _CLOSED], _THUMB_IN, _SPREAD),
    "three": _hand([_OPEN, _OPEN, _OPEN, _CLOSED], _THUMB_IN, _SPREAD),
}
"""The start library by name: (15, 3) degrees each."""


def library_angles(names=None) -> np.ndarray:
    """(F, 15, 3) radians of the library entries ``names`` (default: all, in order)."""
    names = tuple(LIBRARY) if names is None else tuple(names)
    return np.deg2rad(np.stack([LIBRARY[n] for n in names])).astype(np.float32)
