"""Frame numbers and their times: gaps in a numbering, and ``timestamps.csv``.

Frame numbers are those of the files (``000007.png`` -> 7); a recording saved every 20th frame
has step 20 and no gaps. Times are in seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxhand.io.decode import read_text
from jaxhand.io.errors import RecordingError

__all__ = ["format_gaps", "index_gaps", "read_timestamps_csv"]


def index_gaps(indices: Sequence[int]) -> tuple[int, list[tuple[int, int]]]:
    """Step and missing ranges of a numbered sequence.

    The step is the greatest common divisor of the differences between consecutive numbers
    (1 for 0, 1, 2, ...; 20 for a sequence saved every 20th frame). A gap is an inclusive range
    ``(first_missing, last_missing)`` of numbers on that step that have no frame.
    """
    idx = np.asarray(indices, dtype=np.int64)
    if idx.size < 2:
        return 1, []
    d = np.diff(idx)
    step = int(np.gcd.reduce(d))
    if step <= 0:
        return 1, []
    big = np.nonzero(d > step)[0]
    return step, [(int(idx[k] + step), int(idx[k + 1] - step)) for k in big]


def format_gaps(gaps: Sequence[tuple[int, int]], limit: int = 10) -> str:
    """``[(3, 4), (7, 7)]`` -> ``'3-4, 7'`` (at most ``limit`` ranges, then a count)."""
    if not gaps:
        return "none"
    parts = [f"{a}" if a == b else f"{a}-{b}" for a, b in gaps[:limit]]
    if len(gaps) > limit:
        parts.append(f"... ({len(gaps)} gaps in all)")
    return ", ".join(parts)


def read_timestamps_csv(path: Path) -> dict[int, float]:
    """``timestamps.csv`` (``frame,t_seconds``, header optional) -> {frame: seconds}."""
    out: dict[int, float] = {}
    for n, line in enumerate(read_text(path).splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        parts = [p.strip() for p in s.split(",")]
        if n == 1 and parts[:1] == ["frame"]:
            continue
        try:
            if len(parts) != 2:
                raise ValueError
            t = float(parts[1])
            if not np.isfinite(t):
                raise ValueError
            out[int(parts[0])] = t
        except ValueError:
            raise RecordingError(
                f"{path}, line {n}: expected 'frame,t_seconds' (an integer and seconds), got {s!r}"
            ) from None
    return out
