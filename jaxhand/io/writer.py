"""Writers: the native recording folder of docs/design.md, and ``.npz``.

Native folder written by :class:`RecordingWriter`::

    REC/camera.json         written on open
    REC/depth/NNNNNN.png    uint16 depth counts (mm with the default depth_unit_mm = 1)
    REC/color/NNNNNN.png    8-bit colour, stored RGB (converted from OpenCV's BGR order)
    REC/timestamps.csv      frame,t_seconds, one row appended per frame
    REC/init.json           write_init
    REC/groundtruth/*.npy   write_groundtruth

Every frame is complete on disk when :meth:`RecordingWriter.write` returns (each PNG is written to
a temporary name and renamed; the timestamp row is appended and flushed), so an interrupted
recording keeps every frame written so far.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import cv2
import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.io.frame import Frame
from jaxhand.io.keypoints import check_keypoints_array, parse_init

__all__ = ["RecordingWriter", "depth_to_counts", "write_npz", "write_recording"]

_OWNED = ("camera.json", "depth", "color", "timestamps.csv", "init.json", "groundtruth")
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


def depth_to_counts(
    depth_mm: np.ndarray, unit_mm: float = 1.0, *, where: str = "depth"
) -> np.ndarray:
    """Depth in mm -> uint16 counts of ``unit_mm`` (rounded); NaN and values <= 0 become 0.

    Raises ValueError when a depth exceeds what 16 bits hold (65535 counts).
    """
    d = np.asarray(depth_mm, dtype=np.float64)
    counts = np.rint(np.where(np.isfinite(d) & (d > 0), d, 0.0) / unit_mm)
    top = counts.max(initial=0.0)
    if top > 65535:
        raise ValueError(
            f"{where}: depth {top * unit_mm:g} mm does not fit 16 bits at "
            f"{unit_mm:g} mm per count (max {65535 * unit_mm:g} mm)"
        )
    return counts.astype(np.uint16)


def _write_bytes_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _write_png(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the PNG")
    _write_bytes_atomic(path, buf.tobytes())


class RecordingWriter:
    """Write a native recording folder frame by frame.

    Parameters
    ----------
    path : str or Path
        The recording folder (created if needed).
    intrinsics : Intrinsics
        Camera of the frames; saved as camera.json. Depth PNGs store counts of its
        ``depth_unit_mm`` (1.0: rounded millimetres).
    overwrite : bool
        Replace a recording already in ``path`` (only the recording's own files and folders are
        removed). Without it, an existing recording is a FileExistsError.
    fps : float
        Frame rate (Hz) for the timestamp of a frame written without one: ``index / fps``.

    Use as a context manager; nothing is held open between writes.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        intrinsics: Intrinsics,
        *,
        overwrite: bool = False,
        fps: float = 30.0,
    ) -> None:
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
        self.path = Path(path)
        self.intrinsics = intrinsics
        self.fps = float(fps)
        if self.path.exists() and not self.path.is_dir():
            raise FileExistsError(f"{self.path}: exists and is not a folder")
        present = [n for n in _OWNED if (self.path / n).exists()]
        if present:
            if not overwrite:
                raise FileExistsError(
                    f"{self.path}: already holds a recording ({', '.join(present)}); "
                    "pass overwrite=True to replace it"
                )
            for n in present:
                p = self.path / n
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
        (self.path / "depth").mkdir(parents=True, exist_ok=True)
        intrinsics.save(self.path / "camera.json")
        self._csv = self.path / "timestamps.csv"
        with open(self._csv, "w") as f:
            f.write("frame,t_seconds\n")
        self._last: int | None = None
        self.count = 0
        self.closed = False

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Finish writing (every frame is already on disk; this only refuses further writes)."""
        self.closed = True

    def _check_open(self) -> None:
        if self.closed:
            raise ValueError(f"{self.path}: writer is closed")

    def write(
        self,
        depth_mm: np.ndarray,
        color: np.ndarray | None = None,
        timestamp: float | None = None,
        index: int | None = None,
    ) -> int:
        """Write one frame; returns its index.

        Parameters
        ----------
        depth_mm : array (H, W)
            Depth in mm (0 or NaN = no data), stored as uint16 counts (rounded).
        color : uint8 array (H, W, 3), optional
            RGB colour registered to depth.
        timestamp : float, optional
            Seconds; default ``index / fps``.
        index : int, optional
            Frame number (file name); default one after the last. Must increase.
        """
        self._check_open()
        index = (0 if self._last is None else self._last + 1) if index is None else int(index)
        if index < 0 or (self._last is not None and index <= self._last):
            raise ValueError(
                f"{self.path}: frame index {index} must be >= 0 and greater than the last "
                f"written ({self._last})"
            )
        name = f"{index:06d}.png"
        d = np.asarray(depth_mm)
        if d.shape != self.intrinsics.shape:
            raise ValueError(
                f"{self.path}: depth of frame {index} is {d.shape}, the intrinsics say "
                f"{self.intrinsics.shape} (H, W)"
            )
        counts = depth_to_counts(d, self.intrinsics.depth_unit_mm, where=f"frame {index}")
        bgr = None
        if color is not None:
            c = np.asarray(color)
            if c.shape != d.shape + (3,) or c.dtype != np.uint8:
                raise ValueError(
                    f"{self.path}: colour of frame {index} must be uint8 {d.shape + (3,)} RGB, "
                    f"got {c.dtype} {c.shape}"
                )
            bgr = cv2.cvtColor(c, cv2.COLOR_RGB2BGR)
        t = index / self.fps if timestamp is None else float(timestamp)
        if bgr is not None:
            (self.path / "color").mkdir(exist_ok=True)
            _write_png(self.path / "color" / name, bgr)
        _write_png(self.path / "depth" / name, counts)
        with open(self._csv, "a") as f:
            f.write(f"{index},{t!r}\n")
            f.flush()
        self._last = index
        self.count += 1
        return index

    def write_init(self, keypoints_mm: np.ndarray, frame: int = 0) -> None:
        """Write ``init.json``: the initial hand pose, 21 keypoints (mm) at frame ``frame``."""
        self._check_open()
        kp = np.asarray(keypoints_mm, dtype=np.float64)
        where = str(self.path / "init.json")
        parse_init({"frame": frame, "keypoints_mm": kp}, where)
        text = json.dumps({"frame": int(frame), "keypoints_mm": kp.tolist()}) + "\n"
        _write_bytes_atomic(self.path / "init.json", text.encode())

    def write_groundtruth(self, name: str, array: np.ndarray) -> Path:
        """Write ``groundtruth/<name>.npy``; ``keypoints`` must be (T, 21, 3) mm."""
        self._check_open()
        if not _NAME_RE.match(name) or name.endswith(".npy"):
            raise ValueError(f"ground-truth name must be a plain file stem, got {name!r}")
        arr = np.asarray(array)
        if name == "keypoints":
            check_keypoints_array(arr, f"{self.path}: ground truth {name}")
        folder = self.path / "groundtruth"
        folder.mkdir(exist_ok=True)
        out = folder / f"{name}.npy"
        tmp = folder / f".{name}.tmp.npy"
        np.save(tmp, arr, allow_pickle=False)
        os.replace(tmp, out)
        return out


def _frame_parts(item: Frame | np.ndarray):
    if isinstance(item, Frame):
        return item.depth_mm, item.color, item.timestamp, item.index
    return np.asarray(item), None, None, None


def write_recording(
    path: str | os.PathLike,
    frames: Iterable[Frame | np.ndarray],
    intrinsics: Intrinsics,
    *,
    overwrite: bool = False,
    fps: float = 30.0,
    init: Mapping | None = None,
    groundtruth: Mapping[str, np.ndarray] | np.ndarray | None = None,
    skip_unreadable: bool = True,
) -> Path:
    """Write ``frames`` (Frames or depth arrays in mm) as a native recording folder.

    Frames keep their index, timestamp and colour. ``init`` is a dict with ``frame`` and
    ``keypoints_mm``; ``groundtruth`` a ``{name: array}`` dict or the keypoint array (T, 21, 3).
    Frames flagged ``unreadable`` are left out (their number becomes a gap) unless
    ``skip_unreadable`` is False. To convert a recording:
    ``write_recording(out, rec, rec.intrinsics, init=rec.init)``.
    """
    with RecordingWriter(path, intrinsics, overwrite=overwrite, fps=fps) as w:
        for item in frames:
            if skip_unreadable and isinstance(item, Frame) and not item.ok:
                continue
            depth, color, t, index = _frame_parts(item)
            w.write(depth, color, timestamp=t, index=index)
        if init is not None:
            w.write_init(init["keypoints_mm"], frame=init.get("frame", 0))
        if groundtruth is not None:
            items = (
                groundtruth.items()
                if isinstance(groundtruth, Mapping)
                else [("keypoints", groundtruth)]
            )
            for name, arr in items:
                if arr is not None:
                    w.write_groundtruth(name, arr)
    return Path(path)


def write_npz(
    path: str | os.PathLike,
    frames: Iterable[Frame | np.ndarray],
    intrinsics: Intrinsics,
    *,
    overwrite: bool = False,
    fps: float = 30.0,
    compress: bool = False,
    init: Mapping | None = None,
    groundtruth_keypoints: np.ndarray | None = None,
) -> Path:
    """Write ``frames`` to one ``.npz`` readable by :func:`open_recording`.

    Arrays: ``depth`` uint16 (T, H, W) counts of ``intrinsics.depth_unit_mm``, ``color`` uint8
    (T, H, W, 3) RGB when the first frame has colour (frames without it get zeros),
    ``timestamps`` (s), ``indices``, ``camera`` (JSON), and ``init``/``groundtruth_keypoints``
    when given. Frames are staged one at a time in memory-mapped temporary files, so a
    :class:`Recording` (which has a length) is converted without being loaded whole; other
    iterables are first made into a list.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists; pass overwrite=True to replace it")
    if not hasattr(frames, "__len__"):
        frames = list(frames)
    n = len(frames)  # type: ignore[arg-type]
    h, w = intrinsics.shape
    if n == 0:
        raise ValueError(f"{path}: no frames to write")
    indices = np.zeros(n, np.int64)
    times = np.zeros(n, np.float64)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmp:
        depth = np.lib.format.open_memmap(
            Path(tmp) / "depth.npy", mode="w+", dtype=np.uint16, shape=(n, h, w)
        )
        color = None
        last = -1
        k = -1
        for k, item in enumerate(frames):
            if k >= n:
                raise ValueError(f"{path}: frames yielded more than their length {n}")
            d, c, t, i = _frame_parts(item)
            i = last + 1 if i is None else int(i)
            if i <= last:
                raise ValueError(f"{path}: frame index {i} must be greater than {last}")
            last = i
            if np.shape(d) != (h, w):
                raise ValueError(
                    f"{path}: frame {i} depth is {np.shape(d)}, intrinsics say {(h, w)}"
                )
            depth[k] = depth_to_counts(d, intrinsics.depth_unit_mm, where=f"{path}: frame {i}")
            if k == 0 and c is not None:
                color = np.lib.format.open_memmap(
                    Path(tmp) / "color.npy", mode="w+", dtype=np.uint8, shape=(n, h, w, 3)
                )
            if color is not None and c is not None:
                if np.shape(c) != (h, w, 3):
                    raise ValueError(
                        f"{path}: frame {i} colour is {np.shape(c)}, expected {(h, w, 3)}"
                    )
                color[k] = c
            indices[k] = i
            times[k] = i / fps if t is None else float(t)
        if k + 1 != n:
            raise ValueError(f"{path}: got {k + 1} frames, expected {n}")
        depth.flush()
        del depth
        members = {"depth": Path(tmp) / "depth.npy"}
        if color is not None:
            color.flush()
            del color
            members["color"] = Path(tmp) / "color.npy"
        small: dict[str, np.ndarray] = {
            "timestamps": times,
            "indices": indices,
            "camera": np.array(json.dumps(intrinsics.to_dict())),
        }
        if init is not None:
            kp = np.asarray(init["keypoints_mm"], dtype=np.float64)
            frame = init.get("frame", 0)
            parse_init({"frame": frame, "keypoints_mm": kp}, f"{path}: init", indices.tolist())
            small["init"] = np.array(json.dumps({"frame": int(frame), "keypoints_mm": kp.tolist()}))
        if groundtruth_keypoints is not None:
            gt = np.asarray(groundtruth_keypoints)
            check_keypoints_array(gt, f"{path}: groundtruth_keypoints", n)
            small["groundtruth_keypoints"] = gt
        for name, arr in small.items():
            p = Path(tmp) / f"{name}.npy"
            np.save(p, arr, allow_pickle=False)
            members[name] = p
        mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
        part = Path(tmp) / "out.npz"
        with zipfile.ZipFile(part, "w", compression=mode, allowZip64=True) as zf:
            for name, p in members.items():
                zf.write(p, f"{name}.npy")
        os.replace(part, path)
    return path
