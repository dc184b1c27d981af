"""Readers for the recording layouts, and :func:`open_recording`, which picks one.

Layouts (DESIGN.md, "Recording folder"):

- ``native``: ``REC/depth/NNNNNN.png`` (uint16), optional ``color/``, ``camera.json``,
  ``timestamps.csv``, ``init.json``, ``groundtruth/keypoints.npy``.
- ``folder``: a flat folder of numbered 16-bit depth PNGs (``0.png``, ``30.png``, ...), e.g. the
  SR305 sequences; optional ``camera.json``/``timestamps.csv``/``init.json`` beside them. No colour.
- ``tum``: TUM RGB-D (``depth.txt``, ``rgb.txt``), depth unit 0.2 mm, colour associated with
  each depth image by nearest timestamp.
- ``nyu``: NYU hand dataset, ``depth_<cam>_<7 digits>.png`` (depth_mm = G << 8 | B) with
  ``rgb_<cam>_<7 digits>.png``.
- ``npz``: arrays ``depth`` (T, H, W), optional ``color`` (T, H, W, 3), ``timestamps`` (T,),
  ``indices`` (T,), intrinsics as keys ``fx fy cx cy`` (+ ``width height depth_unit_mm``) or a
  ``camera`` JSON string, optional ``init`` (JSON string) and ``groundtruth_keypoints``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import struct
import warnings
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.io.base import (
    Frame,
    MissingIntrinsicsWarning,
    Recording,
    RecordingError,
    check_keypoints_array,
    counts_to_mm,
    decode_depth16,
    decode_nyu_depth,
    fit_intrinsics,
    parse_init,
    read_image,
)

__all__ = [
    "FORMATS",
    "NYU_KINECT",
    "SR305",
    "TUM_FR1",
    "detect_format",
    "open_recording",
]

FORMATS = ("native", "folder", "tum", "nyu", "npz")

TUM_FR1 = Intrinsics(
    width=640, height=480, fx=517.3, fy=516.5, cx=318.6, cy=255.3, depth_unit_mm=0.2
)
"""TUM RGB-D freiburg1 intrinsics; depth PNGs count 1/5000 m = 0.2 mm."""

NYU_KINECT = Intrinsics(width=640, height=480, fx=588.03, fy=587.07, cx=320.0, cy=240.0)
"""Intrinsics used throughout the NYU hand dataset literature; depth in mm."""

SR305 = Intrinsics(
    width=640, height=480, fx=476.007, fy=476.007, cx=313.683, cy=242.755, depth_unit_mm=0.125
)
"""Intel RealSense SR305 of the ``sr305_lada_custom`` sequences (their readme); 0.125 mm units."""

_NUM_RE = re.compile(r"^[0-9]+$")
_NYU_RE = re.compile(r"^depth_([0-9]+)_([0-9]{7})\.png$")
_PROBE_LIMIT = 50


def _is_png(name: str) -> bool:
    return name.lower().endswith(".png")


def _numbered_png(name: str) -> bool:
    return _is_png(name) and bool(_NUM_RE.match(name[:-4]))


def _focal_text(intr: Intrinsics) -> str:
    f = f"fx=fy={intr.fx:g}" if intr.fx == intr.fy else f"fx={intr.fx:g}, fy={intr.fy:g}"
    return f"{f}, cx={intr.cx:g}, cy={intr.cy:g} ({intr.width}x{intr.height})"


def _read_timestamps_csv(path: Path) -> dict[int, float]:
    """``timestamps.csv`` (``frame,t_seconds``, header optional) -> {frame: seconds}."""
    out: dict[int, float] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        parts = [p.strip() for p in s.split(",")]
        if n == 1 and parts[:1] == ["frame"]:
            continue
        try:
            if len(parts) != 2:
                raise ValueError
            out[int(parts[0])] = float(parts[1])
        except ValueError:
            raise RecordingError(
                f"{path}, line {n}: expected 'frame,t_seconds' (an integer and seconds), got {s!r}"
            ) from None
    return out


class _Reader(Recording):
    """Shared set-up: intrinsics resolution, probing of the image size, timestamps."""

    def _read_raw(self, pos: int) -> np.ndarray:
        """Raw depth counts (H, W) of the frame at ``pos`` (raises RecordingError)."""
        raise NotImplementedError

    def _probe_shape(self) -> tuple[int, int] | None:
        """Size (H, W) of the first readable frame (only the first one with on_error="raise")."""
        n = min(len(self), _PROBE_LIMIT) if self.on_error == "skip" else 1
        for pos in range(n):
            try:
                return self._read_raw(pos).shape[:2]
            except RecordingError:
                if self.on_error == "raise":
                    raise
        return None

    def _resolve_intrinsics(
        self,
        *,
        given: Intrinsics | None,
        unit: float | None,
        cam_json: Path | None,
        default: Intrinsics,
        default_name: str,
        missing: str | None,
        own: tuple[Intrinsics, str] | None = None,
        probe: Callable[[], tuple[int, int] | None] | None = None,
    ) -> None:
        """Pick the intrinsics: ``given`` > the recording's ``own`` > ``cam_json`` > default.

        ``missing`` is the start of the MissingIntrinsicsWarning given when the default is used
        (None: the default is documented for the layout and only a size mismatch warns).
        """
        is_default = False
        if given is not None:
            if not isinstance(given, Intrinsics):
                raise TypeError(f"intrinsics must be an Intrinsics, got {type(given).__name__}")
            intr, source = given, "given"
        elif own is not None:
            intr, source = own
        elif cam_json is not None and cam_json.is_file():
            try:
                intr = Intrinsics.load(cam_json)
            except ValueError as e:
                raise RecordingError(str(e)) from e
            source = "camera.json"
        else:
            intr, source, is_default = default, f"default {default_name}", True
        if unit is not None:
            intr = dataclasses.replace(intr, depth_unit_mm=float(unit))
        shape = (probe or self._probe_shape)()
        note = None
        if shape is not None:
            intr, note = fit_intrinsics(
                intr, shape, is_default=is_default, where=str(self.path), source=source
            )
        if is_default and missing:
            msg = (
                f"{missing}; using the {default_name} default intrinsics "
                f"{_focal_text(default)}, depth unit {intr.depth_unit_mm:g} mm"
            )
            warnings.warn(
                msg + (f"; {note}" if note else ""), MissingIntrinsicsWarning, stacklevel=4
            )
        elif note:
            warnings.warn(
                f"{self.path}: no camera.json and the images are not "
                f"{default.width}x{default.height}: the {default_name} default intrinsics "
                f"were {note}",
                MissingIntrinsicsWarning,
                stacklevel=4,
            )
        self._set_intrinsics(intr, source + (", adapted to the image size" if note else ""))

    def _timestamps_from(self, csv: Path | None) -> None:
        table = _read_timestamps_csv(csv) if csv is not None and csv.is_file() else {}
        self._timestamps = np.array(
            [table.get(i, i / self.fps) for i in self._indices], dtype=np.float64
        )


# ----------------------------------------------------------------------------- native / folder


class FolderRecording(_Reader):
    """Native folder (``depth/`` + ``color/``) or a flat folder of numbered depth PNGs."""

    def __init__(
        self,
        path: Path,
        *,
        flat: bool,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
    ) -> None:
        super().__init__(path, on_error=on_error, fps=fps)
        self.format = "folder" if flat else "native"
        depth_dir = self.path if flat else self.path / "depth"
        names = sorted(e.name for e in os.scandir(depth_dir) if e.is_file() and _is_png(e.name))
        if flat:
            names = [n for n in names if _numbered_png(n)]
        if not names:
            raise RecordingError(f"{depth_dir}: no depth PNGs")
        numbered = all(_numbered_png(n) for n in names)
        if numbered:
            names.sort(key=lambda n: (int(n[:-4]), n))
            indices = [int(n[:-4]) for n in names]
        else:  # names that are not numbers: sorted by name, numbered by position
            indices = list(range(len(names)))
        self._files = [depth_dir / n for n in names]
        self._set_indices(indices, numbered=numbered)

        color_dir = self.path / "color"
        self._colors: list[Path | None] = [None] * len(names)
        if not flat and color_dir.is_dir():
            have = {e.name for e in os.scandir(color_dir) if e.is_file()}
            self._colors = [color_dir / n if n in have else None for n in names]
            self._has_color = any(c is not None for c in self._colors)

        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=self.path / "camera.json",
            default=KINECT_V1,
            default_name="Kinect v1",
            missing=f"{self.path}: no camera.json",
        )
        self._timestamps_from(self.path / "timestamps.csv")
        self._load_extras(self.path)

    def _depth_path(self, pos: int) -> str:
        return str(self._files[pos])

    def _read_raw(self, pos: int) -> np.ndarray:
        p = self._files[pos]
        return decode_depth16(read_image(p), p)

    def _load(self, pos: int) -> Frame:
        dpath = str(self._files[pos])
        raw = self._read_raw(pos)
        self._check_depth_shape(raw, dpath)
        color, flags = self._read_color(pos, self._colors[pos], dpath, raw.shape)
        return Frame(
            index=self._indices[pos],
            timestamp=float(self._timestamps[pos]),
            depth_mm=counts_to_mm(raw, self.depth_unit_mm),
            color=color,
            depth_path=dpath,
            flags=flags,
        )


# ----------------------------------------------------------------------------- TUM RGB-D


def _read_tum_list(path: Path) -> tuple[np.ndarray, list[str]]:
    """TUM ``rgb.txt``/``depth.txt`` -> timestamps (s) and file names (relative)."""
    ts: list[float] = []
    files: list[str] = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            if len(parts) < 2:
                raise ValueError
            ts.append(float(parts[0]))
        except ValueError:
            raise RecordingError(
                f"{path}, line {n}: expected 'timestamp filename', got {s!r}"
            ) from None
        files.append(parts[1])
    return np.asarray(ts, dtype=np.float64), files


class TumRecording(FolderRecording):
    """TUM RGB-D folder: ``depth.txt`` (+ ``rgb.txt``), colour by nearest timestamp."""

    format = "tum"

    def __init__(
        self,
        path: Path,
        *,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
        max_dt: float = 0.02,
    ) -> None:
        Recording.__init__(self, path, on_error=on_error, fps=fps)
        self.format = "tum"
        self.max_dt = float(max_dt)
        depth_ts, depth_files = _read_tum_list(self.path / "depth.txt")
        self._files = [self.path / f for f in depth_files]
        self._set_indices(range(len(self._files)), numbered=False)
        self._timestamps = depth_ts
        self._colors = [None] * len(self._files)
        rgb_txt = self.path / "rgb.txt"
        if rgb_txt.is_file():
            rgb_ts, rgb_files = _read_tum_list(rgb_txt)
            if rgb_ts.size:
                order = np.argsort(rgb_ts, kind="stable")
                rt = rgb_ts[order]
                j = np.searchsorted(rt, depth_ts)
                lo = np.clip(j - 1, 0, rt.size - 1)
                hi = np.clip(j, 0, rt.size - 1)
                best = np.where(np.abs(rt[hi] - depth_ts) < np.abs(rt[lo] - depth_ts), hi, lo)
                ok = np.abs(rt[best] - depth_ts) <= self.max_dt
                self._colors = [
                    self.path / rgb_files[order[b]] if good else None
                    for b, good in zip(best, ok, strict=True)
                ]
                self._has_color = bool(ok.any())
        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=self.path / "camera.json",
            default=TUM_FR1,
            default_name="TUM fr1",
            missing=None,
        )
        self._load_extras(self.path)


# ----------------------------------------------------------------------------- NYU


class NyuRecording(FolderRecording):
    """NYU hand dataset: ``depth_<cam>_<7 digits>.png`` with depth = G << 8 | B (mm)."""

    def __init__(
        self,
        path: Path,
        *,
        on_error: str,
        fps: float,
        intrinsics: Intrinsics | None,
        depth_unit_mm: float | None,
        camera: int | None = None,
    ) -> None:
        Recording.__init__(self, path, on_error=on_error, fps=fps)
        self.format = "nyu"
        folder = self.path.parent if self.path.is_file() else self.path
        names = {e.name for e in os.scandir(folder) if e.is_file()}
        if self.path.is_file():
            matches = [_NYU_RE.match(self.path.name)]
        else:
            matches = [m for m in map(_NYU_RE.match, sorted(names)) if m]
        by_cam: dict[int, list[re.Match]] = {}
        for m in matches:
            if m is not None:
                by_cam.setdefault(int(m.group(1)), []).append(m)
        if not by_cam:
            raise RecordingError(f"{self.path}: no NYU depth_<cam>_<7 digits>.png files")
        if camera is None:
            camera = min(by_cam)
        if camera not in by_cam:
            raise RecordingError(
                f"{self.path}: no NYU files of camera {camera} (cameras: {sorted(by_cam)})"
            )
        self.camera = int(camera)
        ms = sorted(by_cam[self.camera], key=lambda m: int(m.group(2)))
        self._files = [folder / m.group(0) for m in ms]
        self._set_indices([int(m.group(2)) for m in ms], numbered=True)
        rgb = [f"rgb_{m.group(1)}_{m.group(2)}.png" for m in ms]
        self._colors = [folder / r if r in names else None for r in rgb]
        self._has_color = any(c is not None for c in self._colors)
        self._resolve_intrinsics(
            given=intrinsics,
            unit=depth_unit_mm,
            cam_json=folder / "camera.json",
            default=NYU_KINECT,
            default_name="NYU",
            missing=None,
        )
        self._timestamps_from(folder / "timestamps.csv")
        self._load_extras(folder)

    def _read_raw(self, pos: int) -> np.ndarray:
        p = self._files[pos]
        return decode_nyu_depth(read_image(p), p)


# ----------------------------------------------------------------------------- npz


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
        except (OSError, zipfile.BadZipFile, EOFError) as e:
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


class NpzRecording(_Reader):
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
            except (RecordingError, OSError, zipfile.BadZipFile, EOFError):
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
        with np.load(self.path, allow_pickle=False) as z:
            arr = z["groundtruth_keypoints"]
        check_keypoints_array(arr, f"{self.path}: groundtruth_keypoints", len(self))
        return arr

    def close(self) -> None:
        self._depth.close()
        if self._color is not None:
            self._color.close()


# ----------------------------------------------------------------------------- detection


_LOOKED_FOR = (
    "looked for a depth/ folder (native), depth.txt and rgb.txt (TUM RGB-D), "
    "depth_<cam>_<7 digits>.png files (NYU), numbered depth PNGs such as 000000.png (plain "
    "folder), or a .npz file"
)


def detect_format(path: str | os.PathLike) -> tuple[str, Path]:
    """Layout of a recording: ``(format, root)`` with format one of :data:`FORMATS`.

    ``root`` is what the reader opens (the folder above when ``path`` is a native ``depth/``).
    Raises FileNotFoundError for a missing path, :class:`RecordingError` (a ValueError) for an
    unknown layout, naming the path and what was looked for.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file or folder")
    if p.is_file():
        if p.suffix.lower() == ".npz":
            return "npz", p
        if _NYU_RE.match(p.name):
            return "nyu", p
        raise RecordingError(f"{p}: unknown recording file; {_LOOKED_FOR}")
    if (p / "depth.txt").is_file():
        return "tum", p
    if (p / "depth").is_dir():
        return "native", p
    names = [e.name for e in os.scandir(p) if e.is_file()]
    if any(_NYU_RE.match(n) for n in names):
        return "nyu", p
    if any(_numbered_png(n) for n in names):
        if p.name == "depth" and (p.parent / "camera.json").is_file():
            return "native", p.parent
        return "folder", p
    raise RecordingError(f"{p}: unknown recording layout; {_LOOKED_FOR}")


def open_recording(
    path: str | os.PathLike,
    *,
    on_error: str = "raise",
    fps: float = 30.0,
    intrinsics: Intrinsics | None = None,
    depth_unit_mm: float | None = None,
    format: str | None = None,
    nyu_camera: int | None = None,
    tum_max_dt: float = 0.02,
) -> Recording:
    """Open a recording for lazy frame-by-frame reading, detecting its layout.

    Parameters
    ----------
    path : str or Path
        Native folder, flat folder of numbered depth PNGs, TUM RGB-D folder, NYU folder or
        ``depth_<cam>_<7 digits>.png`` file, or ``.npz`` file.
    on_error : {"raise", "skip"}
        What an unreadable frame does: raise :class:`RecordingError` naming its file, or give a
        Frame with zero depth and ``flags=("unreadable",)`` plus an
        :class:`UnreadableFrameWarning`.
    fps : float
        Frame rate (Hz) for timestamps when the recording has none: ``t = index / fps``.
    intrinsics : Intrinsics, optional
        Overrides the recording's own (camera.json, npz keys) or default intrinsics, e.g.
        :data:`SR305` for the SR305 sequences. Its ``depth_unit_mm`` is the files' unit.
    depth_unit_mm : float, optional
        Overrides the millimetres per raw depth count (0.125 for the SR305).
    format : str, optional
        Force a layout instead of detecting it.
    nyu_camera : int, optional
        NYU camera number to read (default: the lowest present).
    tum_max_dt : float
        TUM: largest colour-depth time difference (s) for a colour image to be associated.

    Returns
    -------
    Recording
        ``rec.intrinsics.depth_unit_mm`` is 1.0 since frames are delivered in mm.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    p = Path(path)
    if format is None:
        format, p = detect_format(p)
    elif format not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {format!r}")
    elif not p.exists():
        raise FileNotFoundError(f"{p}: no such file or folder")
    common = dict(on_error=on_error, fps=fps, intrinsics=intrinsics, depth_unit_mm=depth_unit_mm)
    if format in ("native", "folder"):
        return FolderRecording(p, flat=format == "folder", **common)
    if format == "tum":
        return TumRecording(p, max_dt=tum_max_dt, **common)
    if format == "nyu":
        return NyuRecording(p, camera=nyu_camera, **common)
    return NpzRecording(p, **common)
