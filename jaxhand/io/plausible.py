"""Is a recording's depth that of a hand at a table? A check of the depth unit before tracking.

Depth read in the wrong unit (an SR305's 0.125 mm counts taken for millimetres: everything 8×
too far) does not fail: the tracker finds no hand points and reports frames "tracked". So the
command line looks first. The hand's depth is the median of the nearest tenth of a frame's valid
depth: a hand reaching over a table is the nearest thing to the camera, and a tenth of the
pixels is more than any speck of clutter or flying pixels in front. Outside
:data:`HAND_RANGE_MM` (0.2–2.5 m) the unit is probably wrong, and the units that would put the
hand inside it are named, most common first.
"""

from __future__ import annotations

import numpy as np

from jaxhand.io.errors import RecordingError

__all__ = ["HAND_RANGE_MM", "UNITS", "depth_unit_problem", "hand_depth_mm"]

HAND_RANGE_MM = (200.0, 2500.0)
"""Depths (mm) at which a hand at a table can be: near range of the closest sensors to a
camera across a room."""

UNITS: tuple[tuple[float, str | None], ...] = (
    (1.0, None),  # mm: Kinect v1/v2, RealSense D4xx, Azure Kinect, Femto
    (0.125, "sr305"),  # RealSense SR300 / SR305
    (0.1, None),  # RealSense D4xx set to 100 µm units
    (0.2, None),  # TUM RGB-D: 1/5000 m
    (1000.0, None),  # metres (float depth)
)
"""Depth units (mm per count) files are written in, most common first, with a preset that has
that unit where the unit alone does not say the camera."""

_NEAREST = 0.1
_FRAMES = 5


def hand_depth_mm(depth_mm: np.ndarray) -> float | None:
    """The median of the nearest tenth of the valid (positive, finite) depth, mm; None if the
    frame has none."""
    d = np.asarray(depth_mm, np.float64)
    v = d[np.isfinite(d) & (d > 0)]
    if v.size == 0:
        return None
    k = max(1, int(np.ceil(_NEAREST * v.size)))
    near = np.partition(v, k - 1)[:k]
    return float(np.median(near))


def depth_unit_problem(rec) -> str | None:
    """One line saying why ``rec``'s depth cannot be a hand at a table and which unit would
    be (``--depth-unit``, ``--camera``), or None when it can (or no frame among the first few
    has depth to judge by)."""
    for pos in range(min(_FRAMES, len(rec))):
        try:
            frame = rec[pos]
        except RecordingError:
            continue
        hand = hand_depth_mm(frame.depth_mm)
        if hand is not None:
            break
    else:
        return None
    lo, hi = HAND_RANGE_MM
    if lo <= hand <= hi:
        return None
    d = frame.depth_mm
    valid = d[np.isfinite(d) & (d > 0)]
    where = "near" if hand < lo else "far"
    unit = float(rec.depth_unit_mm)
    counts = hand / unit
    fits = [(u, p) for u, p in UNITS if not np.isclose(u, unit) and lo <= counts * u <= hi]
    head = (
        f"{rec.path}: depth {valid.min():.0f}..{valid.max():.0f} mm in frame {frame.index} "
        f"(the nearest at about {hand:.0f} mm) is too {where} for a hand at a table "
        f"({lo / 1000:g}-{hi / 1000:g} m) with depth unit {unit:g} mm"
    )
    if not fits:
        return head + ": check the recording's depth unit (--depth-unit MM, --camera)"
    (u, p), rest = fits[0], fits[1:]
    say = f"--depth-unit {u:g}" + (f" or --camera {p}" if p else "")
    more = "".join(f"; {v:g} mm: --depth-unit {v:g}" for v, _ in rest)
    return f"{head}: if the unit is {u:g} mm say {say}" + (f" ({more[2:]})" if more else "")
