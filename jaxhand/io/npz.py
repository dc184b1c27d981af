"""``.npz`` reader: a whole recording as arrays in one NumPy archive.

Arrays: ``depth`` (T, H, W) counts, optional ``color`` uint8 (T, H, W, 3) RGB, ``timestamps``
(T,) s, ``indices`` (T,), intrinsics as keys ``fx fy cx cy`` (+ ``width height depth_unit_mm``)
or a ``camera`` JSON string, optional ``init`` (JSON string) and ``groundtruth_keypoints``
(T, 21, 3) mm. Frames are read one at a time (memory-mapped when stored uncompressed), so a long
recording need not fit in memory.
"""

from __future__ import annotations

import json
import struct
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.io.decode import counts_to_mm
from jaxhand.io.errors import RecordingError
from jaxhand.io.frame import Frame
from jaxhand.io.keypoints import check_keypoints_array, parse_init
from jaxhand.io.reader import Reader

__all__ = ["NpzRecording"]

_BROKEN = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, struct.error,
           NotImplementedError, OverflowError)  # fmt: skip
"""What a damaged archive raises from zipfile and NumPy's .npy reading (ValueError: a bad
header, a member shorter than its header says, ...)."""


class _NpzArray:
    """One array inside an ``.npz``, read one item (frame) at a time.

    Uncompressed members (``np.savez``) are memory-mapped; compressed ones (``np.savez_compressed``)
    are decompressed as a stream, so a frame costs a seek in the member (cheap going forward).
    """

    def __init__(self, zpath: Path, zf: zipfile.ZipFile, name: str) -> None:
        self.zpath, self.name = zpath, name
        info = zf.getinfo(name)
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise RecordingError(f"{zpath}: {name} has unsupported .npy version {version}")
            self.header_len = f.tell()
        if fortran or dtype.hasobject:
            raise RecordingError(
                f"{zpath}: {name} must be a C-ordered numeric array "
                f"(got {'Fortran order' if fortran else 'object dtype'})"
            )
        self.shape, self.dtype = tuple(shape), dtype
        self.item_bytes = int(np.prod(self.shape[1:], dtype=np.int64)) * dtype.itemsize
        self._mm: np.memmap | None = None
        if info.compress_type == zipfile.ZIP_STORED and self.shape and self.shape[0] > 0:
            with open(zpath, "rb") as fh:
                fh.seek(info.header_offset)
                local = fh.read(30)
            if local[:4] == b"PK\x03\x04":
                n_name, n_extra = struct.unpack("<HH", local[26:30])
                start = info.header_offset + 30 + n_name + n_extra + self.header_len
                self._mm = np.memmap(zpath, dtype=dtype, mode="r", offset=start, shape=self.shape)

    def _decode(self, buf: bytes, i: int) -> np.ndarray:
        if len(buf) != self.item_bytes:
            raise RecordingError(f"{self.zpath}: {self.name} is truncated at item {i}")
        return np.frombuffer(buf, dtype=self.dtype).reshape(self.shape[1:]).copy()

    def read(self, i: int) -> np.ndarray:
        if self._mm is not None:
            return np.array(self._mm[i])
        try:
            with zipfile.ZipFile(self.zpath) as zf, zf.open(self.name) as f:
                f.seek(self.header_len + i * self.item_bytes)
                return self._decode(f.read(self.item_bytes), i)
        except RecordingError:
            raise
        except _BROKEN as e:
            raise RecordingError(f"{self.zpath}: cannot read {self.name}[{i}] ({e})") from e

    def iterate(self) -> Iterator[np.ndarray]:
        if self._mm is not None:
            for i in range(self.shape[0]):
                yield np.array(self._mm[i])
            return
        with zipfile.ZipFile(self.zpath) as zf, zf.open(self.name) as f:
            f.seek(self.header_len)
            for i in range(self.shape[0]):
                yield self._decode(f.read(self.item_bytes), i)

    def close(self) -> None:
        self._mm = None


class NpzRecording(Reader):
    """``.npz`` recording; depth, colour and ground truth are read one frame at a time."""

    def __init__(
        self,
        path: Path,
        *,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
    ) -> None:
        super().__init__(path, on_error=on_error, fps=fps)
        self.format = "npz"
        try:
            self._open(intrinsics, depth_unit_mm)
        except RecordingError:
            raise
        except _BROKEN as e:
            raise RecordingError(f"{self.path}: not a readable .npz recording ({e})") from e

    def _open(self, intrinsics: Intrinsics | None, depth_unit_mm: float | None) -> None:
        try:
            zf = zipfile.ZipFile(self.path)
        except (zipfile.BadZipFile, OSError) as e:
            raise RecordingError(f"{self.path}: not a readable .npz file ({e})") from e
        with zf:
            members = {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}
            if "depth" not in members:
                raise RecordingError(
                    f"{self.path}: no 'depth' array (T, H, W); arrays found: {sorted(members)}"
                )
            self._depth = _NpzArray(self.path, zf, members["depth"])
            self._color = _NpzArray(self.path, zf, members["color"]) if "color" in members else None
        d = self._depth
        if len(d.shape) != 3:
            raise RecordingError(f"{self.path}: 'depth' must be (T, H, W), got shape {d.shape}")
        if d.dtype.kind not in "uif":
            raise RecordingError(f"{self.path}: 'depth' must be numeric, got {d.dtype}")
        n, h, w = d.shape
        if self._color is not None:
            c = self._color
            if c.shape != (n, h, w, 3) or c.dtype != np.uint8:
                raise RecordingError(
                    f"{self.path}: 'color' must be uint8 {(n, h, w, 3)} to match 'depth' "
                    f"{d.shape}, got {c.dtype} {c.shape}"
                )
            self._has_color = True

        small = {}
        with np.load(self.path, allow_pickle=False) as z:
            for k in ("timestamps", "indices", "camera", "fx", "fy", "cx", "cy", "width", "height",
                      "depth_unit_mm", "init"):  # fmt: skip
                if k in members:
                    small[k] = z[k]
        indices = np.asarray(small.get("indices", np.arange(n)))
        if indices.shape != (n,) or indices.dtype.kind not in "ui":
            raise RecordingError(
                f"{self.path}: 'indices' must be {n} integers, got {indices.dtype} {indices.shape}"
            )
        self._set_indices(indices.tolist(), numbered=True)
        if "timestamps" in small:
            ts = np.asarray(small["timestamps"], dtype=np.float64)
            if ts.shape != (n,):
                raise RecordingError(
                    f"{self.path}: 'timestamps' must have {n} values (one per frame), "
                    f"got shape {ts.shape}"
                )
            self._timestamps = ts
        else:
            self._timestamps = np.asarray(self._indices, dtype=np.float64) / self.fps

        file_intr: Intrinsics | None = None
        try:
            if "camera" in small:
                file_intr = Intrinsics.from_dict(json.loads(str(small["camera"])))
            elif all(k in small for k in ("fx", "fy", "cx", "cy")):
                file_intr = Intrinsics(
                    width=int(small["width"]) if "width" in small else w,
                    height=int(small["height"]) if "height" in small else h,
                    fx=float(small["fx"]),
                    fy=float(small["fy"]),
                    cx=float(small["cx"]),
                    cy=float(small["cy"]),
                    depth_unit_mm=float(small.get("depth_unit_mm", 1.0)),
                )
        except (ValueError, TypeError) as e:
            raise RecordingError(f"{self.path}: bad intrinsics ({e})") from e
        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=None,
            default=KINECT_V1,
            default_name="Kinect v1",
            missing=f"{self.path}: no intrinsics (keys fx, fy, cx, cy or 'camera')",
            own=(file_intr, "npz") if file_intr is not None else None,
            probe=lambda: (h, w),
        )
        if "init" in small:
            try:
                obj = json.loads(str(small["init"]))
            except json.JSONDecodeError as e:
                raise RecordingError(f"{self.path}: 'init' is not valid JSON ({e})") from e
            self._init = parse_init(obj, f"{self.path}: init", self._indices)
        self._has_gt = "groundtruth_keypoints" in members

    def _load(self, pos: int) -> Frame:
        return self._make(
            pos, self._depth.read(pos), self._color.read(pos) if self._color else None
        )

    def _make(self, pos: int, raw: np.ndarray, color: np.ndarray | None) -> Frame:
        return Frame(
            index=self._indices[pos],
            timestamp=float(self._timestamps[pos]),
            depth_mm=counts_to_mm(raw, self.depth_unit_mm),
            color=color,
            depth_path=None,
        )

    def __iter__(self) -> Iterator[Frame]:
        # One stream through each member: cheap even for a compressed npz.
        depth = self._depth.iterate()
        color = self._color.iterate() if self._color is not None else None
        for pos in range(len(self)):
            try:
                frame = self._make(pos, next(depth), next(color) if color is not None else None)
            except (RecordingError, *_BROKEN):
                # The stream is broken: go on frame by frame (raises or skips per on_error).
                for rest in range(pos, len(self)):
                    yield self._get(rest)
                return
            yield frame

    def _gt_label(self) -> str | None:
        return "groundtruth_keypoints (npz)" if self._has_gt else None

    def groundtruth_keypoints(self) -> np.ndarray | None:
        """Ground truth (T, 21, 3) mm from the ``groundtruth_keypoints`` array, or None."""
        if not self._has_gt:
            return None
        try:
            with np.load(self.path, allow_pickle=False) as z:
                arr = z["groundtruth_keypoints"]
        except _BROKEN as e:
            raise RecordingError(f"{self.path}: cannot read groundtruth_keypoints ({e})") from e
        check_keypoints_array(arr, f"{self.path}: groundtruth_keypoints", len(self))
        return arr

    def close(self) -> None:
        self._depth.close()
        if self._color is not None:
            self._color.close()
