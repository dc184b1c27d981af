""":class:`Frame`, the one frame model every reader delivers (docs/design.md, "Recording folder").

Depth in millimetres (float32, 0 = no data), optional registered RGB colour, a timestamp in
seconds and the frame's own number, whatever the layout on disk.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Frame"]


@dataclasses.dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a recording.

    Attributes
    ----------
    index : int
        The frame's own number, true to the file numbering (``000007.png`` -> 7).
    timestamp : float
        Time in seconds (from the recording's timestamps, else ``index / fps``).
    depth_mm : np.ndarray
        float32 (H, W) depth in millimetres; 0 = no measurement.
    color : np.ndarray or None
        uint8 (H, W, 3) RGB colour registered to depth, or None.
    depth_path : str or None
        File the depth came from (None for ``.npz``).
    flags : tuple of str
        ``("unreadable",)`` for a frame that could not be read (its depth is all zeros),
        ``("color_unreadable",)`` / ``("missing_color",)`` when only its colour is lost.
    """

    index: int
    timestamp: float
    depth_mm: np.ndarray
    color: np.ndarray | None = None
    depth_path: str | None = None
    flags: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True unless the frame's depth could not be read."""
        return "unreadable" not in self.flags

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (H, W)."""
        return self.depth_mm.shape
