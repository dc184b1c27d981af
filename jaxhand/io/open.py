""":func:`open_recording`: detect a recording's layout and open it with that layout's reader.

Layouts (:data:`FORMATS`) and their readers:

- ``native``, ``folder``: :mod:`jaxhand.io.folder` (``depth/`` folder, or numbered depth PNGs)
- ``tum``: :mod:`jaxhand.io.tum` (``depth.txt`` + ``rgb.txt``)
- ``nyu``: :mod:`jaxhand.io.nyu` (``depth_<cam>_<7 digits>.png``)
- ``npz``: :mod:`jaxhand.io.npz` (one ``.npz`` file)
- ``perframe``: :mod:`jaxhand.io.perframe` (one sub-folder per frame: ``1/depth.png``, ...)
- ``bag``: :mod:`jaxhand.io.bag` (a RealSense ``.bag`` or ``.db3``; the ``realsense`` extra)
- ``mkv``: :mod:`jaxhand.io.mkv` (an Azure Kinect / Orbbec Femto ``.mkv``; the ``azure`` extra)

A new layout is one more reader module, one more entry in :data:`FORMATS`, a test in
:func:`detect_format` and a branch in :func:`open_recording`. The readers of ``.bag`` and
``.mkv`` are imported only when such a file is opened: their dependencies are optional.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from jaxhand.camera import Intrinsics
from jaxhand.io.errors import RecordingError
from jaxhand.io.folder import FolderRecording, numbered_png
from jaxhand.io.intrinsics import CameraSpec
from jaxhand.io.npz import NpzRecording
from jaxhand.io.nyu import NYU_NAME_RE, NyuRecording
from jaxhand.io.perframe import PerFrameRecording, frame_folders
from jaxhand.io.recording import Recording
from jaxhand.io.tum import TumRecording

__all__ = ["FORMATS", "detect_format", "open_recording"]

FORMATS = ("native", "folder", "tum", "nyu", "npz", "perframe", "bag", "mkv")

_OPTIONAL = {  # format: (module, class, pip extra, what it reads)
    "bag": ("jaxhand.io.bag", "BagRecording", "realsense", "a RealSense .bag"),
    "mkv": ("jaxhand.io.mkv", "MkvRecording", "azure", "an Azure Kinect / Femto .mkv"),
}

_LOOKED_FOR = (
    "looked for a depth/ folder (native), depth.txt and rgb.txt (TUM RGB-D), "
    "depth_<cam>_<7 digits>.png files (NYU), numbered depth PNGs such as 000000.png (plain "
    "folder), sub-folders holding a depth.png (one per frame), or a .npz, .bag or .mkv file"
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
        suffix = p.suffix.lower()
        if suffix == ".npz":
            return "npz", p
        if suffix in (".bag", ".db3"):  # .db3: the ROS 2 bag librealsense >= 2.57 records
            return "bag", p
        if suffix == ".mkv":
            return "mkv", p
        if NYU_NAME_RE.match(p.name):
            return "nyu", p
        raise RecordingError(f"{p}: unknown recording file; {_LOOKED_FOR}")
    if (p / "depth.txt").is_file():
        return "tum", p
    if (p / "depth").is_dir():
        return "native", p
    names = [e.name for e in os.scandir(p) if e.is_file()]
    if any(NYU_NAME_RE.match(n) for n in names):
        return "nyu", p
    if any(numbered_png(n) for n in names):
        if p.name == "depth" and (p.parent / "camera.json").is_file():
            return "native", p.parent
        return "folder", p
    if frame_folders(p):
        return "perframe", p
    raise RecordingError(f"{p}: unknown recording layout; {_LOOKED_FOR}")


def open_recording(
    path: str | os.PathLike,
    *,
    on_error: str = "raise",
    fps: float = 30.0,
    intrinsics: Intrinsics | CameraSpec | None = None,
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
        ``depth_<cam>_<7 digits>.png`` file, folder of one sub-folder per frame, ``.npz``
        file, RealSense ``.bag`` or Azure Kinect / Femto ``.mkv`` (optional extras).
    on_error : {"raise", "skip"}
        What an unreadable frame does: raise :class:`RecordingError` naming its file, or give a
        Frame with zero depth and ``flags=("unreadable",)`` plus an
        :class:`UnreadableFrameWarning`.
    fps : float
        Frame rate (Hz) for timestamps when the recording has none: ``t = index / fps``.
    intrinsics : Intrinsics or CameraSpec, optional
        Overrides the recording's own (camera.json, npz keys) or default intrinsics, e.g.
        :data:`SR305` for the SR305 sequences. Its ``depth_unit_mm`` is the files' unit. A
        :class:`~jaxhand.io.intrinsics.CameraSpec` (a preset or camera.json and single values,
        as the command line says them) is resolved against the recording's own and its
        image size; a ``required`` one refuses a recording whose camera nothing says.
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
    if format in _OPTIONAL:
        return _open_optional(p, format, intrinsics, on_error=on_error, fps=fps,
                              depth_unit_mm=depth_unit_mm)  # fmt: skip
    common = dict(on_error=on_error, fps=fps, intrinsics=intrinsics, depth_unit_mm=depth_unit_mm)
    if format == "perframe":
        return PerFrameRecording(p, **common)
    if format in ("native", "folder"):
        return FolderRecording(p, flat=format == "folder", **common)
    if format == "tum":
        return TumRecording(p, max_dt=tum_max_dt, **common)
    if format == "nyu":
        return NyuRecording(p, camera=nyu_camera, **common)
    return NpzRecording(p, **common)


def _open_optional(p: Path, format: str, intrinsics, **common) -> Recording:
    """Open a ``.bag`` or ``.mkv`` with its reader, imported now (its dependency is an extra).

    Those files carry their own intrinsics, so a :class:`CameraSpec` is resolved against what
    the file says (the file is opened again with the result when it changes anything)."""
    module, name, extra, what = _OPTIONAL[format]

    def missing(e: ImportError) -> RecordingError:
        name = getattr(e, "name", None) or ""
        lacking = f" ({name} is not installed)" if name and "jaxhand" not in name else ""
        return RecordingError(
            f"{p}: reading {what} needs the {extra} extra{lacking}: pip install 'jaxhand[{extra}]'"
        )

    try:
        cls = getattr(importlib.import_module(module), name)
    except ImportError as e:
        raise missing(e) from e
    except AttributeError as e:
        raise RecordingError(f"{p}: this jaxhand cannot read {what} yet") from e
    try:
        if not isinstance(intrinsics, CameraSpec):
            return cls(p, intrinsics=intrinsics, **common)
        rec = cls(p, intrinsics=None, **common)
        own = rec.source_intrinsics
        got = intrinsics.resolve((own, rec.intrinsics_source), own.shape, where=str(p))
        if got is None or got[0] == own:
            return rec
        rec.close()
        rec = cls(p, intrinsics=got[0], **common)
        rec.intrinsics_source = got[1]
        return rec
    except ImportError as e:  # a reader that imports its dependency when it opens a file
        raise missing(e) from e
