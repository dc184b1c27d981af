"""Smoothing of a result folder's trajectories, written beside the raw files.

:func:`filter_results` filters ``angles.csv`` (rad), ``keypoints.csv`` and ``arm.csv`` (mm) of a
result folder ``OUT`` (``jaxhand.results``) with ``scipy.signal`` and writes copies with the same
columns and rows to ``OUT/filtered/<method>/`` with a ``filter.json`` saying how; the raw files
are left as they are. Tracking noise is frame to frame, hand motion mostly below ~6 Hz, so a
low-pass filter makes velocities and peak angles usable; which one is the analyst's choice:

* ``median``: ``medfilt`` over ``window_s`` seconds, removes isolated outliers, keeps steps;
* ``savgol``: ``savgol_filter`` (polynomial ``order`` over ``window_s``), keeps peaks' shape;
* ``butterworth``: ``butter(order, cutoff_hz)`` run forwards and backwards (``sosfiltfilt``,
  zero phase: the response at ``cutoff_hz`` is 0.5, the filter's order doubled).

The sampling rate comes from the ``time`` column's median step. A filter never reaches across
a frame it cannot trust: rows flagged ``lost`` or ``no_data`` in ``quality.csv`` and empty cells
come out empty, and a time step over ``GAP_FACTOR`` median steps (dropped frames) splits the
data too; each contiguous segment of a column is filtered on its own, and one too short for
the filter is copied raw. Joint angles are unwrapped within a segment and wrapped back to
(-pi, pi], so a twist near ±pi is not averaged through zero. Columns that are not trajectories
(``<keypoint>_confidence`` and any other) pass through unchanged.
"""

from __future__ import annotations

import csv
import json
import math
import os
import secrets
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy
from scipy import signal

from jaxhand import hand as H
from jaxhand.results import ANGLE_FILE_COLUMNS, ARM_COLUMNS, KEYPOINT_COLUMNS, read_rows

__all__ = [
    "DEFAULTS",
    "GAP_FACTOR",
    "METHODS",
    "filter_results",
    "read_table",
    "write_degrees",
]

METHODS: tuple[str, ...] = ("median", "savgol", "butterworth")

DEFAULTS: dict[str, dict[str, float]] = {
    "median": {"window_s": 0.15},
    "savgol": {"window_s": 0.25, "order": 3},
    "butterworth": {"cutoff_hz": 6.0, "order": 4},
}
"""Defaults for hand kinematics at ~30 fps. median: 5 frames, removes spikes of one or two
frames; savgol: 7 frames of a cubic, -3 dB near 5 Hz; butterworth: 6 Hz, order 4 (designed;
applied twice), the usual choice for finger kinematics."""

GAP_FACTOR = 1.5
"""A time step longer than this many median steps (dropped frames) splits the data."""

EXCLUDE_FLAGS: tuple[str, ...] = ("lost", "no_data")
"""The quality.csv flags whose frames are left out of the filtered data (empty there)."""

TABLES: dict[str, tuple[str, ...]] = {
    "angles.csv": ANGLE_FILE_COLUMNS,
    "keypoints.csv": KEYPOINT_COLUMNS,
    "arm.csv": ARM_COLUMNS,
}
"""The files filtered and their trajectory columns; their other columns pass through."""

_PERIODIC = frozenset(H.ANGLE_COLUMNS)
"""Columns on the circle (rad, in (-pi, pi]); ``elbow_flexion`` (an arccos, [0, pi]) is not."""

_FUNCTIONS = {
    "median": "scipy.signal.medfilt",
    "savgol": "scipy.signal.savgol_filter",
    "butterworth": "scipy.signal.butter(output='sos') + scipy.signal.sosfiltfilt",
}


# --------------------------------------------------------------------------------- reading
def _floats(path: Path, name: str, cells: Sequence[str]) -> np.ndarray:
    """A column's cells as floats, empty cells NaN."""
    try:
        return np.array([float(c) if c.strip() != "" else math.nan for c in cells], float)
    except ValueError as e:
        raise ValueError(f"{path}: column {name} has a cell that is not a number ({e})") from e


def _frames(path: Path, body: Sequence[Sequence[str]]) -> list[int]:
    """The frame column as whole numbers."""
    try:
        return [int(r[0]) for r in body]
    except ValueError as e:
        raise ValueError(f"{path}: a frame cell is not a whole number ({e})") from e


def read_table(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Read a raw or filtered result CSV (``angles.csv``, ``keypoints.csv``, ...): (frame
    indices, times in s, {column: values}) with empty cells NaN."""
    path = Path(path)
    header, body = read_rows(path)
    cols = {n: _floats(path, n, [r[i] for r in body]) for i, n in enumerate(header) if i}
    times = cols.pop("time")
    return np.array(_frames(path, body), int), times, cols


def _flags(out: Path, names: Sequence[str]) -> tuple[set[int], dict[str, dict[int, bool]]]:
    """The frames of quality.csv and {flag: {frame: set}}; a missing column or empty cell is 0."""
    path = out / "quality.csv"
    header, body = read_rows(path)
    frames = _frames(path, body)
    result = {}
    for name in names:
        if name in header:
            values = _floats(path, name, [r[header.index(name)] for r in body])
            on = np.nan_to_num(values, nan=0.0) != 0
        else:
            on = np.zeros(len(body), bool)
        result[name] = dict(zip(frames, on.tolist(), strict=True))
    return set(frames), result


# ------------------------------------------------------------------------------- parameters
def _odd_frames(window_s: float, fs: float) -> int:
    """The odd number of frames nearest to ``window_s`` seconds at ``fs`` Hz."""
    return 2 * math.floor(window_s * fs / 2) + 1


def _parameters(
    out: Path, method: str, fs: float, n_rows: int, window_s, order, cutoff_hz
) -> dict[str, float | int]:
    """The filter's parameters, defaults filled in and checked against the recording."""
    if method not in METHODS:
        raise ValueError(f"{out}: unknown filter method {method!r}; one of {', '.join(METHODS)}")
    given = {"window_s": window_s, "order": order, "cutoff_hz": cutoff_hz}
    for name, value in given.items():
        if value is not None and name not in DEFAULTS[method]:
            raise ValueError(f"{out}: {name} does not apply to the {method} filter")
    p: dict[str, float | int] = {
        k: (given[k] if given[k] is not None else v) for k, v in DEFAULTS[method].items()
    }
    if "order" in p:
        least = 0 if method == "savgol" else 1
        if int(p["order"]) != p["order"] or p["order"] < least:
            raise ValueError(
                f"{out}: the {method} filter's order must be a whole number, {least} or more, "
                f"not {p['order']}"
            )
        p["order"] = int(p["order"])
    if "window_s" in p:
        w = float(p["window_s"])
        if not (math.isfinite(w) and w > 0):
            raise ValueError(f"{out}: window_s must be a positive number of seconds, not {w}")
        k = _odd_frames(w, fs)
        least = 3 if method == "median" else max(3, p["order"] + 1 + p["order"] % 2)
        if k < least:
            raise ValueError(
                f"{out}: a {w:g} s window is {k} frame(s) at {fs:.4g} Hz; the {method} filter "
                f"needs at least {least} (a window of {least / fs:.3g} s or more)"
            )
        if k > n_rows:
            raise ValueError(
                f"{out}: the {w:g} s window ({k} frames at {fs:.4g} Hz) is longer than the "
                f"recording ({n_rows} frames, {n_rows / fs:.3g} s)"
            )
        p["window_s"], p["window_frames"] = w, k
    if method == "butterworth":
        c = float(p["cutoff_hz"])
        if not (math.isfinite(c) and 0 < c < fs / 2 * (1 - 1e-6)):  # timestamps are rounded
            raise ValueError(
                f"{out}: cutoff_hz={c:g} must be above 0 and below the Nyquist frequency "
                f"{fs / 2:.4g} Hz (half the {fs:.4g} Hz sampling rate)"
            )
        p["cutoff_hz"] = c
    return p


def _sampling(out: Path, times: np.ndarray) -> float:
    """The time step (s) of a table's rows: the median step, refined as the mean of the steps
    that are not gaps (the time column has 6 significant digits, one step's rounding a few
    per cent of it late in a recording). Errors where there is none."""
    t = times[np.isfinite(times)]
    if len(t) < 2:
        raise ValueError(f"{out}: angles.csv has {len(t)} timed frame(s); filtering needs two")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0:
        raise ValueError(f"{out}: the time column does not increase (median step {dt:g} s)")
    regular = steps[(steps > dt / GAP_FACTOR) & (steps <= GAP_FACTOR * dt)]
    return float(regular.mean())


# -------------------------------------------------------------------------------- filtering
class _Filter:
    """One method with its parameters at a sampling rate: applies it to one segment."""

    def __init__(self, method: str, p: dict, fs: float):
        self.method, self.p, self.fs = method, p, fs
        if method == "butterworth":
            self.sos = signal.butter(p["order"], p["cutoff_hz"], fs=fs, output="sos")
            # sosfiltfilt's default padding, and MATLAB filtfilt's least length (3 x order)
            zeros = min(int((self.sos[:, 2] == 0).sum()), int((self.sos[:, 5] == 0).sum()))
            self.padlen = 3 * (2 * len(self.sos) + 1 - zeros)
            self.min_samples = 3 * p["order"] + 1
        else:
            self.min_samples = p["window_frames"]

    def too_short(self, n: int) -> str | None:
        """Why a segment of ``n`` samples is copied raw, or None if it is filtered."""
        if n >= self.min_samples:
            return None
        if self.method == "butterworth":
            return f"{n} samples, fewer than {self.min_samples} (3 x order + 1)"
        return f"{n} samples, fewer than the {self.min_samples}-frame window"

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.method == "median":
            k = self.p["window_frames"]
            h = k // 2  # mirrored ends, not medfilt's zeros, so that an end spike goes too
            return signal.medfilt(np.pad(x, h, mode="reflect"), k)[h : h + len(x)]
        if self.method == "savgol":
            return signal.savgol_filter(x, self.p["window_frames"], self.p["order"])
        return signal.sosfiltfilt(self.sos, x, padlen=min(self.padlen, len(x) - 1))


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles (rad) into (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


def _breaks(times: np.ndarray, dt: float) -> np.ndarray:
    """Rows that start a new segment: the first, and those after a time step that is not
    forward or longer than GAP_FACTOR frame steps ``dt`` (dropped frames)."""
    step = np.diff(times, prepend=np.nan)
    start = ~((step > 0) & (step <= GAP_FACTOR * dt))
    start[0] = True
    return start


def _runs(ok: np.ndarray, start: np.ndarray) -> list[tuple[int, int]]:
    """[begin, end) of the runs of ``ok`` rows, a new one at every ``start`` row."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], ok, [False]]).astype(int)))
    runs = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        cuts = [a, *(np.flatnonzero(start[a + 1 : b]) + a + 1), b]
        runs += [(int(u), int(v)) for u, v in zip(cuts[:-1], cuts[1:], strict=True)]
    return runs


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else ""


def _filter_table(
    src: Path, dst: Path, filt: _Filter, quality: tuple[set[int], dict], dt: float
) -> dict:
    """Filter one table into ``dst`` (module doc); returns its entry of filter.json."""
    header, body = read_rows(src)
    frames = _frames(src, body)
    known, flags = quality
    missing = [f for f in frames if f not in known]
    if missing:
        raise ValueError(f"{src.parent}: quality.csv lacks frame(s) {missing[:5]} of {src.name}")
    times = _floats(src, "time", [r[1] for r in body])
    excluded = {k: np.array([on[f] for f in frames], bool) for k, on in flags.items()}
    keep = np.isfinite(times)
    for e in excluded.values():
        keep &= ~e
    start = _breaks(times, dt)

    rows = [list(r) for r in body]
    columns = [c for c in header if c in TABLES[src.name]]
    segments: dict[tuple[int, int, str | None], list[str]] = {}
    for name in columns:
        j = header.index(name)
        x = _floats(src, name, [r[j] for r in body])
        inside = np.zeros(len(body), bool)
        for a, b in _runs(keep & np.isfinite(x), start):
            inside[a:b] = True
            reason = filt.too_short(b - a)
            segments.setdefault((a, b, reason), []).append(name)
            if reason is not None:
                continue  # copied raw, cell for cell
            if name in _PERIODIC:
                y = _wrap(filt(np.unwrap(x[a:b])))
            else:
                y = filt(x[a:b])
            for i, v in enumerate(y.tolist(), start=a):
                rows[i][j] = _fmt(v)
        for i in np.flatnonzero(~inside).tolist():
            rows[i][j] = ""
    with dst.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)

    listed = []
    for (a, b, reason), names in sorted(segments.items(), key=lambda s: s[0][:2]):
        entry = {
            "first_frame": frames[a],
            "last_frame": frames[b - 1],
            "start_s": float(times[a]),
            "end_s": float(times[b - 1]),
            "samples": b - a,
            "filtered": reason is None,
            "columns": "all" if len(names) == len(columns) else names,
        }
        if reason is not None:
            entry["raw_because"] = reason
        listed.append(entry)
    gaps = np.flatnonzero(start[1:] & np.isfinite(times[1:]) & np.isfinite(times[:-1])) + 1
    return {
        "rows": len(body),
        "filtered_columns": len(columns),
        "passed_through": [c for c in header[2:] if c not in TABLES[src.name]],
        "excluded_rows": {k: int(e.sum()) for k, e in excluded.items()},
        "gaps": [
            {
                "after_frame": frames[i - 1],
                "next_frame": frames[i],
                "step_s": float(times[i] - times[i - 1]),
            }
            for i in gaps.tolist()
        ],
        "segments": listed,
    }


# ------------------------------------------------------------------------------------ public
def _check_folder(out: Path) -> None:
    if not out.is_dir():
        raise ValueError(f"{out}: no such folder (a tracking result folder was expected)")
    missing = [n for n in (*TABLES, "quality.csv") if not (out / n).is_file()]
    if missing:
        raise ValueError(f"{out}: not a tracking result folder (no {', '.join(missing)})")


def _replace_dir(tmp: Path, dst: Path) -> None:
    """Put the finished folder ``tmp`` at ``dst``, replacing an earlier one."""
    if dst.exists():
        old = dst.with_name(f".{dst.name}.{secrets.token_hex(4)}.old")
        os.replace(dst, old)
        os.replace(tmp, dst)
        shutil.rmtree(old)
    else:
        os.replace(tmp, dst)


def filter_results(
    out: str | Path,
    method: str = "savgol",
    *,
    window_s: float | None = None,
    order: int | None = None,
    cutoff_hz: float | None = None,
    degrees: bool = False,
    exclude: Sequence[str] = EXCLUDE_FLAGS,
) -> Path:
    """Filter the result folder ``out``'s angles.csv, keypoints.csv and arm.csv (module doc)
    into ``out/filtered/<method>/``, which is returned; an earlier one there is replaced.

    ``method``: one of ``METHODS``; ``window_s`` (median, savgol) the window in seconds, made
    the nearest odd number of frames; ``order`` the polynomial's (savgol) or the designed
    filter's (butterworth); ``cutoff_hz`` (butterworth). Unset ones take ``DEFAULTS``; one
    that does not apply to the method is an error. ``degrees`` also writes angles_deg.csv
    (:func:`write_degrees`). ``exclude``: the quality.csv flags whose frames are left out
    (``low_quality`` may be added). filter.json records the method, parameters, sampling
    rate and, per file, the excluded rows, time gaps and segments (those copied raw too).

    Raises ValueError naming the folder for one that is not a result, an unknown method or
    parameter, a window longer than the recording or too short for the method, a cutoff not
    below the Nyquist frequency.
    """
    out = Path(out)
    _check_folder(out)
    header, body = read_rows(out / "angles.csv")
    times = _floats(out / "angles.csv", "time", [r[1] for r in body])
    dt = _sampling(out, times)
    fs = 1.0 / dt
    p = _parameters(out, method, fs, int(np.isfinite(times).sum()), window_s, order, cutoff_hz)
    filt = _Filter(method, p, fs)
    if method == "butterworth":
        p |= {"padlen": filt.padlen, "min_samples": filt.min_samples}
    exclude = (exclude,) if isinstance(exclude, str) else tuple(exclude)
    quality = _flags(out, exclude)

    root = out / "filtered"
    root.mkdir(exist_ok=True)
    tmp = root / f".{method}.{secrets.token_hex(4)}.tmp"
    tmp.mkdir()
    try:
        files = {name: _filter_table(out / name, tmp / name, filt, quality, dt) for name in TABLES}
        if degrees:
            write_degrees(tmp / "angles.csv", tmp / "angles_deg.csv")
        info = {
            "method": method,
            "function": _FUNCTIONS[method],
            "scipy": scipy.__version__,
            "parameters": p,
            "sampling_rate_hz": fs,
            "frame_step_s": dt,
            "gap_factor": GAP_FACTOR,
            "excluded_flags": list(exclude),
            "angles": "joint angles unwrapped per segment, filtered, wrapped to (-pi, pi]",
            "files": files,
        }
        (tmp / "filter.json").write_text(json.dumps(info, indent=2) + "\n")
        _replace_dir(tmp, root / method)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root / method


def write_degrees(src: str | Path, dst: str | Path | None = None) -> Path:
    """Write the angles of ``src`` (an angles.csv, or a result folder's) in degrees to ``dst``
    (default: angles_deg.csv beside it): the same rows, each angle column (the joint angles
    and elbow_flexion) renamed ``<name>_deg``, other columns as they are. Returns ``dst``."""
    src = Path(src)
    if src.is_dir():
        if not (src / "angles.csv").is_file():
            raise ValueError(f"{src}: not a tracking result folder (no angles.csv)")
        src = src / "angles.csv"
    dst = Path(dst) if dst is not None else src.with_name("angles_deg.csv")
    header, body = read_rows(src)
    angle = [i for i, name in enumerate(header) if name in ANGLE_FILE_COLUMNS]
    if not angle:
        raise ValueError(f"{src}: has no angle columns to convert")
    for i in angle:
        _floats(src, header[i], [r[i] for r in body])  # every cell a number or empty
    rows = [list(r) for r in body]
    for r in rows:
        for i in angle:
            r[i] = _fmt(math.degrees(float(r[i]))) if r[i].strip() != "" else ""
    tmp = dst.with_name(f".{dst.name}.{secrets.token_hex(4)}.tmp")
    try:
        with tmp.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow([f"{n}_deg" if i in angle else n for i, n in enumerate(header)])
            w.writerows(rows)
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return dst
