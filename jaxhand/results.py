"""A tracking result folder, written frame by frame so that an interrupted run keeps its work.

Layout of ``OUT/`` (radians and millimetres, camera frame; one row per tracked frame)::

    angles.csv      frame, time, the 45 joint-angle columns of docs/design.md, elbow_flexion
    keypoints.csv   frame, time, <keypoint>_x, _y, _z for the 21 keypoints (MediaPipe order),
                    then <keypoint>_confidence for each, in [0, 1] (``jaxhand.confidence``)
    keypoints.npy   float32 (T, 21, 3); row i is the recording's i-th frame, NaN until tracked
    arm.csv         frame, time, shoulder_x.., elbow_x.., wrist_x.., elbow_flexion
    quality.csv     frame, time, the quality figures and flags of each frame
    ball.csv        frame, time, ball_x, _y, _z, ball_radius, ball_seen, ball_held: the
                    reaching task's ball (``segment.ball``; empty before one is seen)
    parts.npz       centre (T, 16, 3), rotation (T, 16, 3, 3), frame (T,): the 16 part poses
    run.json        configuration, versions, timings, how far the run got

CSV rows are appended and flushed as each frame finishes; the arrays live in memory-mapped
``.npy`` files (``keypoints.npy`` and the working ``.parts_*.npy``, ``.frames.npy``) flushed with
them, and ``parts.npz`` is packed from those on :meth:`ResultWriter.close`; a finished run's
working files are then removed (a resume rebuilds them from ``parts.npz``). ``resume=True``
reopens a folder and continues after the last frame written: rows of frames written after the
last complete one are dropped, so a run interrupted and resumed gives the same files as one
that was not; with ``extend=True`` a run over fewer frames (a trial of the first few) grows to
the new length. Times are written to the microsecond, values to 6 significant digits.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jaxhand import hand as H

__all__ = [
    "ResultWriter",
    "read_angles",
    "read_rows",
    "elbow_flexion",
    "ANGLE_FILE_COLUMNS",
    "ARM_COLUMNS",
    "CONFIDENCE_COLUMNS",
    "KEYPOINT_COLUMNS",
]

KEYPOINT_COLUMNS: tuple[str, ...] = tuple(f"{name}_{c}" for name in H.KEYPOINT_NAMES for c in "xyz")
CONFIDENCE_COLUMNS: tuple[str, ...] = tuple(f"{name}_confidence" for name in H.KEYPOINT_NAMES)
ARM_COLUMNS: tuple[str, ...] = tuple(
    f"{p}_{c}" for p in ("shoulder", "elbow", "wrist") for c in "xyz"
) + ("elbow_flexion",)
ANGLE_FILE_COLUMNS: tuple[str, ...] = (*H.ANGLE_COLUMNS, "elbow_flexion")
BALL_COLUMNS: tuple[str, ...] = ("ball_x", "ball_y", "ball_z", "ball_radius", "ball_seen",
                                 "ball_held")  # fmt: skip


def elbow_flexion(arm) -> float:
    """Elbow flexion (rad) from shoulder, elbow, wrist points (3, 3): 0 for a straight arm,
    the angle between the upper-arm and forearm directions. NaN when a point is unknown."""
    arm = np.asarray(arm, float)
    upper, fore = arm[1] - arm[0], arm[2] - arm[1]
    nu, nf = np.linalg.norm(upper), np.linalg.norm(fore)
    if not (np.isfinite(nu) and np.isfinite(nf)) or nu == 0 or nf == 0:
        return math.nan
    c = float(np.clip(upper @ fore / (nu * nf), -1.0, 1.0))
    return math.acos(c)


def _fmt(x) -> str:
    if isinstance(x, str):
        return x
    x = float(x)
    return "" if not math.isfinite(x) else f"{x:.6g}"


class _Csv:
    """Append-only CSV with a header; ``truncate_after`` drops rows past a frame on resume."""

    def __init__(self, path: Path, columns: Sequence[str], resume: bool, keep_frames: int):
        self.path = path
        header = ["frame", "time", *columns]
        if resume and path.exists():
            with path.open(newline="") as f:
                rows = list(csv.reader(f))
            old = rows[0] if rows else header
            if old != header[: len(old)]:
                raise ValueError(f"{path}: columns differ from this run's; cannot resume")
            pad = [""] * (len(header) - len(old))  # columns added since: empty for old rows
            rows = [r + pad for r in rows[1 : 1 + keep_frames]]
            self._f = path.open("w", newline="")
            self._w = csv.writer(self._f)
            self._w.writerow(header)
            self._w.writerows(rows)
        else:
            self._f = path.open("w", newline="")
            self._w = csv.writer(self._f)
            self._w.writerow(header)
        self._f.flush()

    def write(self, frame: int, t: float, values) -> None:
        t = float(t)
        time_cell = f"{t:.6f}".rstrip("0").rstrip(".") if math.isfinite(t) else ""
        self._w.writerow([int(frame), time_cell, *(_fmt(v) for v in values)])
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class ResultWriter:
    """Writes a result folder frame by frame (module doc).

    ``n_frames`` is the recording's length (rows of the arrays); ``quality_columns`` the names
    of the per-frame quality figures and flags (written to quality.csv in that order); ``run``
    the configuration and versions for run.json. With ``resume`` a folder's run is continued;
    a run over another number of frames is refused (another recording) unless ``extend``
    (the caller has checked the recording): then one over fewer frames grows to
    ``n_frames``, and one over more keeps its length (``n_frames`` becomes its).
    """

    def __init__(
        self,
        out: str | Path,
        n_frames: int,
        *,
        quality_columns: Sequence[str],
        run: Mapping[str, Any] | None = None,
        resume: bool = False,
        extend: bool = False,
    ):
        self.out = Path(out)
        self.n_frames = int(n_frames)
        self.quality_columns = tuple(quality_columns)
        self.out.mkdir(parents=True, exist_ok=True)
        self._run_path = self.out / "run.json"
        previous = {}
        if resume and self._run_path.exists():
            previous = json.loads(self._run_path.read_text())
            before = previous.get("n_frames")
            if extend and isinstance(before, int):
                self.n_frames = max(self.n_frames, before)
            elif before != self.n_frames:
                raise ValueError(
                    f"{self._run_path}: was a run over {previous.get('n_frames')} frames, "
                    f"this recording has {self.n_frames}; cannot resume"
                )
        self.done = int(previous.get("frames_done", 0)) if resume else 0
        kp_path = self.out / "keypoints.npy"
        mode = "r+" if (resume and kp_path.exists() and self.done > 0) else "w+"
        shapes = {"keypoints": (21, 3), ".parts_centre": (16, 3), ".parts_rotation": (16, 3, 3)}
        if mode == "r+":
            self._restore_hidden()
        self._arrays = {}
        for name, tail in shapes.items():
            path = self.out / f"{name}.npy"
            if mode == "r+" and path.exists():
                arr = self._reopen(path, (self.n_frames, *tail), np.nan, extend)
                arr[self.done :] = np.nan
            else:
                arr = np.lib.format.open_memmap(
                    path, mode="w+", dtype=np.float32, shape=(self.n_frames, *tail)
                )
                arr[:] = np.nan
            self._arrays[name] = arr
        frames_path = self.out / ".frames.npy"
        if mode == "r+" and frames_path.exists():
            self._frame_index = self._reopen(frames_path, (self.n_frames,), -1, extend)
            self._frame_index[self.done :] = -1
        else:
            self._frame_index = np.lib.format.open_memmap(
                frames_path, mode="w+", dtype=np.int64, shape=(self.n_frames,)
            )
            self._frame_index[:] = -1
        keep = self.done
        self._csv = {
            "angles": _Csv(self.out / "angles.csv", ANGLE_FILE_COLUMNS, resume, keep),
            "keypoints": _Csv(
                self.out / "keypoints.csv", (*KEYPOINT_COLUMNS, *CONFIDENCE_COLUMNS), resume, keep
            ),  # fmt: skip
            "arm": _Csv(self.out / "arm.csv", ARM_COLUMNS, resume, keep),
            "quality": _Csv(self.out / "quality.csv", self.quality_columns, resume, keep),
            "ball": _Csv(self.out / "ball.csv", BALL_COLUMNS, resume, keep),
        }
        self.run = dict(previous) | dict(run or {})
        self.run["n_frames"] = self.n_frames
        self.run["frames_done"] = self.done
        self.run.setdefault("started", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        self._write_run()

    def _restore_hidden(self) -> None:
        """Rebuild the working arrays a finished run removed (``.parts_*.npy``, ``.frames.npy``)
        from its ``parts.npz``, so that it can be resumed or grown."""
        hidden = [self.out / f"{name}.npy" for name in (".parts_centre", ".parts_rotation",
                                                        ".frames")]  # fmt: skip
        packed = self.out / "parts.npz"
        if all(p.exists() for p in hidden) or not packed.exists():
            return
        with np.load(packed) as z:
            saved = {".parts_centre": z["centre"], ".parts_rotation": z["rotation"],
                     ".frames": z["frame"]}  # fmt: skip
        n = max(self.n_frames, len(saved[".frames"]))
        for name, values in saved.items():
            fill = -1 if name == ".frames" else np.nan
            shape = (n, *values.shape[1:])
            arr = np.lib.format.open_memmap(self.out / f"{name}.npy", mode="w+",
                                            dtype=values.dtype, shape=shape)  # fmt: skip
            arr[:] = fill
            arr[: len(values)] = values
            arr.flush()
            del arr

    @staticmethod
    def _reopen(path: Path, shape: tuple[int, ...], fill, extend: bool) -> np.memmap:
        """Open an array of a run being resumed; with ``extend`` one with fewer rows than
        ``shape`` is first grown to it (new rows ``fill``), through a temporary file."""
        arr = np.lib.format.open_memmap(path, mode="r+")
        if extend and arr.shape[1:] == shape[1:] and arr.shape[0] < shape[0]:
            tmp = path.with_name(f"{path.stem}.tmp.npy")
            grown = np.lib.format.open_memmap(tmp, mode="w+", dtype=arr.dtype, shape=shape)
            grown[: arr.shape[0]] = arr
            grown[arr.shape[0] :] = fill
            grown.flush()
            del arr, grown
            os.replace(tmp, path)
            arr = np.lib.format.open_memmap(path, mode="r+")
        if arr.shape != shape:
            raise ValueError(f"{path}: shape {arr.shape} does not fit this recording")
        return arr

    # -------------------------------------------------------------------------------------------
    def write(
        self,
        position: int,
        frame: int,
        t: float,
        *,
        centre,
        rotation,
        keypoints,
        angles,
        arm,
        quality: Mapping[str, float],
        ball=None,
        ball_seen: bool = False,
        confidence=None,
    ) -> None:
        """Record the result of the recording's ``position``-th frame (file index ``frame``);
        ``ball`` (4,) the ball's centre and radius (None or NaN: none known), ``ball_seen``
        whether this frame's data showed it (else it is remembered); ``confidence`` (21,) the
        keypoints' confidences (``jaxhand.confidence``; None: unknown, empty cells)."""
        if position != self.done:
            raise ValueError(
                f"frames must be written in order: expected {self.done}, got {position}"
            )
        kp = np.asarray(keypoints, np.float32).reshape(21, 3)
        arm = np.asarray(arm, np.float32).reshape(3, 3)
        flex = elbow_flexion(arm)
        self._arrays["keypoints"][position] = kp
        self._arrays[".parts_centre"][position] = np.asarray(centre, np.float32)
        self._arrays[".parts_rotation"][position] = np.asarray(rotation, np.float32)
        for arr in self._arrays.values():
            arr.flush()
        self._frame_index[position] = frame
        self._frame_index.flush()
        self._csv["angles"].write(frame, t, [*np.asarray(angles).reshape(45), flex])
        conf = np.full(21, np.nan) if confidence is None else np.asarray(confidence, float)
        self._csv["keypoints"].write(frame, t, [*kp.reshape(-1), *conf.reshape(21)])
        self._csv["arm"].write(frame, t, [*arm.reshape(-1), flex])
        self._csv["quality"].write(frame, t, [quality[c] for c in self.quality_columns])
        b = np.full(4, np.nan) if ball is None else np.asarray(ball, float).reshape(4)
        held = int(quality.get("ball_held", 0))
        self._csv["ball"].write(frame, t, [*b, int(bool(ball_seen)), held])
        self.done = position + 1
        self.run["frames_done"] = self.done
        self._write_run()  # last: a frame counts as done once every file has it

    def last_parts(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(centre, rotation) of the last frame written, to resume tracking from; None if none."""
        if self.done == 0:
            return None
        i = self.done - 1
        return (np.array(self._arrays[".parts_centre"][i]),
                np.array(self._arrays[".parts_rotation"][i]))  # fmt: skip

    def update_run(self, **entries) -> None:
        self.run.update(entries)
        self._write_run()

    def close(self) -> None:
        """Flush everything and pack ``parts.npz`` from the frames written so far."""
        n = self.done
        tmp = self.out / "parts.npz.tmp.npz"
        np.savez(
            tmp,
            frame=np.asarray(self._frame_index[:n]),
            centre=np.asarray(self._arrays[".parts_centre"][:n]),
            rotation=np.asarray(self._arrays[".parts_rotation"][:n]),
        )
        os.replace(tmp, self.out / "parts.npz")
        for c in self._csv.values():
            c.close()
        if n >= self.n_frames:  # finished: the working arrays are in parts.npz
            for name in (".parts_centre", ".parts_rotation"):
                self._arrays.pop(name)
            self._frame_index = None
            for name in (".parts_centre", ".parts_rotation", ".frames"):
                (self.out / f"{name}.npy").unlink(missing_ok=True)
        for arr in self._arrays.values():
            arr.flush()
        self.run["frames_done"] = n
        self.run["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self._write_run()

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _write_run(self) -> None:
        tmp = self._run_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.run, indent=2, default=_json_default) + "\n")
        os.replace(tmp, self._run_path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def read_rows(path: str | Path) -> tuple[list[str], list[list[str]]]:
    """Header and body rows (strings) of a result CSV, whose header starts with ``frame,
    time``; blank lines are skipped. A ValueError for another file or a row of another width."""
    path = Path(path)
    with path.open(newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    if not rows or rows[0][:2] != ["frame", "time"]:
        raise ValueError(f"{path}: not a result table (its header must start with frame, time)")
    header, body = rows[0], rows[1:]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ValueError(
                f"{path}: row {i + 1} has {len(r)} cells, the header {len(header)} columns"
            )
    return header, body


def read_angles(out: str | Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Read ``angles.csv``: (frame indices, times, {column: values}); empty cells are NaN."""
    with (Path(out) / "angles.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    data = np.array([[float(x) if x != "" else np.nan for x in r] for r in body], float)
    data = data.reshape(len(body), len(header))
    cols = {name: data[:, i] for i, name in enumerate(header[2:], start=2)}
    return data[:, 0].astype(int), data[:, 1], cols
