"""Azure Kinect / Orbbec Femto recordings (``.mkv``, the Azure Kinect SDK's layout) via PyAV.

An optional extra: ``pip install 'jaxhand[azure]'`` (PyAV). Depth is the ``DEPTH`` track
(``b16g``: 16-bit big-endian grey, 1 count = 1 mm, 0 = no data; never the ``IR`` track);
timestamps are the depth packets' pts in seconds from the first depth frame; intrinsics come
from the ``calibration.json`` attachment, converted for the track's depth mode as the SDK does
(without it: ``jaxhand.camera.AZURE_KINECT_NFOV`` and a ``MissingIntrinsicsWarning``). Lens
distortion is kept in :attr:`MkvRecording.distortion`, not applied (jaxhand's camera is
pinhole); the ``COLOR`` track is not registered to depth and is not read. Frames are decoded on
demand moving forward (going back reopens the file), so memory stays that of one frame. A bad
file raises :class:`~jaxhand.io.errors.RecordingError`; a bad frame follows ``on_error``.
:func:`write_mkv` (and :func:`azure_calibration`) write the layout, for tests and conversions.
The conventions in full (calibration layout, mode table, byte order): ``docs/readers.md``.
"""

from __future__ import annotations

import fractions
import json
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from jaxhand.camera import AZURE_KINECT_NFOV, Intrinsics
from jaxhand.io.decode import counts_to_mm
from jaxhand.io.errors import RecordingError, RecordingWarning
from jaxhand.io.frame import Frame
from jaxhand.io.reader import Reader

__all__ = ["DEPTH_MODES", "MkvRecording", "azure_calibration", "depth_intrinsics", "write_mkv"]

DEPTH_MODES: dict[str, tuple[tuple[int, int], tuple[int, int], tuple[int, int]]] = {
    "NFOV_2X2BINNED": ((512, 512), (96, 90), (320, 288)),
    "NFOV_UNBINNED": ((1024, 1024), (192, 180), (640, 576)),
    "WFOV_2X2BINNED": ((512, 512), (0, 0), (512, 512)),
    "WFOV_UNBINNED": ((1024, 1024), (0, 0), (1024, 1024)),
    "PASSIVE_IR": ((1024, 1024), (0, 0), (1024, 1024)),
}
"""Azure Kinect depth modes: (binned calibration resolution, crop offset, output size), the
SDK's ``mode_specific_calibration.c``."""

_DEPTH_LOCATION = "CALIBRATION_CameraLocationD0"
_DEPTH_PURPOSE = "CALIBRATION_CameraPurposeDepth"
_GRAY16 = ("gray16be", "gray16le")


def _import_av():
    """PyAV, or an ImportError saying what to install."""
    try:
        import av
    except ImportError as e:
        raise ImportError(
            f"reading Azure Kinect / Femto .mkv files needs PyAV: pip install 'jaxhand[azure]' "
            f"({e})",
            name=e.name,
        ) from e
    return av


def _first_line(e: BaseException) -> str:
    s = str(e).strip().splitlines()
    return s[0] if s else type(e).__name__


def _mode_for(mode: str | None, size: tuple[int, int], where: str) -> str:
    """The depth mode of a track of ``size`` = (W, H), from its tag or else its size."""
    if mode is not None:
        m = mode.strip().upper()
        if m not in DEPTH_MODES:
            raise RecordingError(
                f"{where}: unknown depth mode {mode!r} (known: {', '.join(DEPTH_MODES)})"
            )
        if DEPTH_MODES[m][2] != size:
            w, h = DEPTH_MODES[m][2]
            raise RecordingError(
                f"{where}: depth mode {m} gives {w}x{h} images, the depth track is "
                f"{size[0]}x{size[1]}"
            )
        return m
    for m, (_, _, out) in DEPTH_MODES.items():
        if out == size:
            return m
    raise RecordingError(
        f"{where}: no Azure Kinect depth mode gives {size[0]}x{size[1]} images and the track "
        "names none (K4A_DEPTH_MODE); give the intrinsics"
    )


def depth_intrinsics(
    calibration: dict | str | bytes, mode: str | None, size: tuple[int, int], *, where: str = ""
) -> tuple[Intrinsics, tuple[str, list[float]]]:
    """Depth intrinsics of an Azure Kinect raw calibration (module doc) for ``mode`` / ``size``.

    ``calibration``: the ``calibration.json`` content (parsed or not); ``size`` = (W, H) of the
    depth images; ``mode`` the ``K4A_DEPTH_MODE`` tag or None (then found from ``size``).
    Returns the intrinsics (depth unit 1 mm) and ``(ModelType, distortion parameters)``.
    Raises :class:`RecordingError` naming ``where`` and what is missing.
    """
    where = where or "calibration.json"
    try:
        cal = json.loads(calibration) if isinstance(calibration, str | bytes) else calibration
    except (ValueError, UnicodeDecodeError) as e:
        raise RecordingError(f"{where}: calibration.json is not valid JSON ({e})") from e
    try:
        cameras = cal["CalibrationInformation"]["Cameras"]
        if not isinstance(cameras, list):
            raise TypeError
    except (KeyError, TypeError):
        raise RecordingError(
            f"{where}: calibration.json has no CalibrationInformation.Cameras list"
        ) from None
    cams = [c for c in cameras if isinstance(c, dict)]
    cam = next((c for c in cams if c.get("Location") == _DEPTH_LOCATION), None)
    cam = cam or next((c for c in cams if c.get("Purpose") == _DEPTH_PURPOSE), None)
    if cam is None:
        raise RecordingError(
            f"{where}: calibration.json has no depth camera (Location {_DEPTH_LOCATION})"
        )
    try:
        intr = cam["Intrinsics"]
        p = [float(v) for v in intr["ModelParameters"]]
        if len(p) < 4:
            raise ValueError(f"{len(p)} model parameters")
        sensor = (int(cam.get("SensorWidth", 1024)), int(cam.get("SensorHeight", 1024)))
    except (KeyError, TypeError, ValueError) as e:
        raise RecordingError(
            f"{where}: the depth camera's Intrinsics.ModelParameters are unreadable ({e})"
        ) from None
    if sensor != (1024, 1024):
        raise RecordingError(
            f"{where}: the depth camera's calibration is for {sensor[0]}x{sensor[1]}, "
            "expected the 1024x1024 sensor"
        )
    m = _mode_for(mode, size, where)
    (bw, bh), (ox, oy), (w, h) = DEPTH_MODES[m]
    try:
        out = Intrinsics(
            width=w,
            height=h,
            fx=p[2] * bw,
            fy=p[3] * bh,
            cx=p[0] * bw - ox - 0.5,
            cy=p[1] * bh - oy - 0.5,
        )
    except ValueError as e:
        raise RecordingError(f"{where}: the depth camera's intrinsics are invalid ({e})") from e
    return out, (str(intr.get("ModelType", "")), p[4:])


def azure_calibration(intr: Intrinsics, mode: str = "NFOV_UNBINNED") -> dict:
    """A minimal Azure Kinect raw calibration (``calibration.json``) whose depth camera has the
    pinhole ``intr`` in ``mode`` (no distortion): the inverse of :func:`depth_intrinsics`."""
    (bw, bh), (ox, oy), (w, h) = DEPTH_MODES[mode]
    if (intr.width, intr.height) != (w, h):
        raise ValueError(f"{mode} gives {w}x{h} images, the intrinsics are {intr.width}x"
                         f"{intr.height}")  # fmt: skip
    params = [(intr.cx + 0.5 + ox) / bw, (intr.cy + 0.5 + oy) / bh, intr.fx / bw, intr.fy / bh]
    return {
        "CalibrationInformation": {
            "Cameras": [
                {
                    "Intrinsics": {
                        "ModelParameterCount": 14,
                        "ModelParameters": params + [0.0] * 10,
                        "ModelType": "CALIBRATION_LensDistortionModelBrownConrady",
                    },
                    "Location": _DEPTH_LOCATION,
                    "Purpose": _DEPTH_PURPOSE,
                    "MetricRadius": 1.74,
                    "Rt": {"Rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "Translation": [0, 0, 0]},
                    "SensorHeight": 1024,
                    "SensorWidth": 1024,
                    "Shutter": "CALIBRATION_ShutterTypeUndefined",
                }
            ],
            "InertialSensors": [],
            "Metadata": {"SerialId": "jaxhand", "Version": {"Major": 1, "Minor": 2}},
        }
    }


def _title(stream) -> str:
    md = {k.lower(): v for k, v in stream.metadata.items()}
    return str(md.get("title", "")).strip().upper()


def _is_depth(stream) -> bool:
    keys = {k.upper() for k in stream.metadata}
    return _title(stream) == "DEPTH" or "K4A_DEPTH_TRACK" in keys


def _pix_fmt(stream) -> str | None:
    try:
        return stream.codec_context.pix_fmt
    except Exception:
        return None


class MkvRecording(Reader):
    """An Azure Kinect / Orbbec Femto ``.mkv`` read through PyAV (module doc).

    Parameters
    ----------
    path : Path
        The recording file.
    on_error : {"raise", "skip"}
        What an undecodable frame does (see :func:`jaxhand.io.open_recording`).
    fps : float
        Kept for the common interface; timestamps come from the file.
    intrinsics : Intrinsics, optional
        Overrides the calibration attachment's focal lengths, principal point and size. The
        depth unit stays 1 mm (the format's); only ``depth_unit_mm`` overrides that.
    depth_unit_mm : float, optional
        Overrides the millimetres per count (1.0 in this format).

    Attributes (beyond :class:`~jaxhand.io.recording.Recording`'s)
    ----------
    depth_mode : str or None
        The Azure Kinect depth mode (the track's tag, else from the image size).
    distortion : tuple or None
        ``(ModelType, [k1, k2, k3, k4, k5, k6, codx, cody, p2, p1])`` of the depth camera, not
        applied; None without a calibration.
    start_offset_ns : int or None
        The file's ``K4A_START_OFFSET_NS``.
    color_track : bool
        Whether the file has a ``COLOR`` track (not read, see the module doc).
    """

    format = "mkv"

    def __init__(
        self,
        path: Path,
        *,
        on_error: str = "raise",
        fps: float = 30.0,
        intrinsics: Intrinsics | None = None,
        depth_unit_mm: float | None = None,
    ) -> None:
        super().__init__(path, on_error=on_error, fps=fps)
        self._av = _import_av()
        if not self.path.is_file():
            raise RecordingError(f"{self.path}: no such file")
        self._container = None
        self._packets: Iterator | None = None
        self._next = 0
        container = self._open()
        try:
            self._read_layout(container)
            self._index(container)
        finally:
            container.close()
        if intrinsics is not None and intrinsics.depth_unit_mm != 1.0 and depth_unit_mm is None:
            warnings.warn(
                f"{self.path}: the given intrinsics' depth unit {intrinsics.depth_unit_mm:g} mm "
                "is not used: this format counts 1 mm (depth_unit_mm overrides it)",
                RecordingWarning,
                stacklevel=2,
            )
        own = None
        if self._calibration is not None:
            intr, self.distortion = depth_intrinsics(
                self._calibration, self.depth_mode, (self._w, self._h), where=str(self.path)
            )
            own = (intr, "calibration.json")
        self._resolve_intrinsics(
            given=intrinsics,
            unit=1.0 if depth_unit_mm is None else depth_unit_mm,
            cam_json=None,
            default=AZURE_KINECT_NFOV,
            default_name="Azure Kinect NFOV",
            missing=f"{self.path}: no calibration.json attachment",
            own=own,
            probe=lambda: (self._h, self._w),
        )

    # ------------------------------------------------------------------ opening

    def _open(self):
        av = self._av
        try:
            return av.open(str(self.path), mode="r")
        except Exception as e:  # av.FFmpegError and its many subclasses, OSError
            raise RecordingError(
                f"{self.path}: not a readable Matroska (.mkv) file ({_first_line(e)})"
            ) from e

    def _read_layout(self, container) -> None:
        video = list(container.streams.video)
        depth = [s for s in video if _is_depth(s)]
        if not depth:  # a single 16-bit grey track that is not the IR one
            depth = [s for s in video if _pix_fmt(s) in _GRAY16 and _title(s) != "IR"]
            if len(depth) != 1:
                found = ", ".join(f"#{s.index} {_title(s) or '(no name)'} {_pix_fmt(s)}"
                                  for s in video) or "none"  # fmt: skip
                raise RecordingError(
                    f"{self.path}: no DEPTH track (Azure Kinect layout); video tracks: {found}"
                )
        s = depth[0]
        self._stream_index = s.index
        ctx = s.codec_context
        self._w, self._h = int(ctx.width), int(ctx.height)
        if self._w <= 0 or self._h <= 0:
            raise RecordingError(f"{self.path}: the DEPTH track has no image size")
        md = {k.upper(): v for k, v in s.metadata.items()}
        self.depth_mode = md.get("K4A_DEPTH_MODE")
        self.color_track = any(_title(v) == "COLOR" for v in video)
        cmd = {k.upper(): v for k, v in container.metadata.items()}
        try:
            self.start_offset_ns = int(cmd["K4A_START_OFFSET_NS"])
        except (KeyError, ValueError):
            self.start_offset_ns = None
        self._calibration = None
        self.distortion = None
        for a in container.streams:
            if a.type != "attachment":
                continue
            amd = {k.upper(): v for k, v in a.metadata.items()}
            name = str(amd.get("FILENAME", getattr(a, "name", "")))
            if name.lower() == "calibration.json" or "K4A_CALIBRATION_FILE" in amd:
                try:
                    self._calibration = bytes(a.data)
                except Exception as e:
                    raise RecordingError(
                        f"{self.path}: cannot read the calibration.json attachment "
                        f"({_first_line(e)})"
                    ) from e
                break
        if self.depth_mode is None and self._calibration is not None:
            self.depth_mode = _mode_for(None, (self._w, self._h), str(self.path))

    def _index(self, container) -> None:
        stream = container.streams[self._stream_index]
        tb = stream.time_base or fractions.Fraction(1, 1000)
        stamps = []
        try:
            for packet in container.demux(stream):
                if packet.size == 0:  # the flush packet at the end
                    continue
                t = packet.pts if packet.pts is not None else packet.dts
                stamps.append(np.nan if t is None else float(t * tb))
        except Exception as e:
            if not stamps:
                raise RecordingError(
                    f"{self.path}: cannot read the DEPTH track ({_first_line(e)})"
                ) from e
            # a file cut short: the frames before the break are readable
            self._truncated = _first_line(e)
        else:
            self._truncated = None
        if not stamps:
            raise RecordingError(f"{self.path}: the DEPTH track has no frames")
        self._set_indices(range(len(stamps)), numbered=False)
        t = np.asarray(stamps, np.float64)
        # a file cut short loses its last clusters silently: the header's duration tells
        duration = container.duration / 1e6 if container.duration else None
        step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0 / self.fps
        if self._truncated or (duration is not None and np.isfinite(t[-1])
                               and duration - t[-1] > max(0.05, 2.5 * step)):  # fmt: skip
            why = self._truncated or f"the file says {duration:.3f} s, depth ends at {t[-1]:.3f} s"
            warnings.warn(
                f"{self.path}: the recording seems cut short ({why}); reading its "
                f"{len(t)} depth frames",
                RecordingWarning,
                stacklevel=3,
            )
        if np.isnan(t).any():  # no timestamps: the frame rate
            t = np.arange(len(t)) / self.fps
        self._timestamps = t - t[0]

    # ------------------------------------------------------------------ frames

    def _depth_path(self, pos: int) -> str:
        return f"{self.path}#{pos}"

    def _packet_at(self, pos: int):
        if self._packets is None or pos < self._next:
            self.close()
            self._container = self._open()
            self._packets = self._container.demux(self._container.streams[self._stream_index])
            self._next = 0
        try:
            while True:
                packet = next(self._packets)
                if packet.size == 0:
                    continue
                here = self._next
                self._next += 1
                if here == pos:
                    return packet
        except StopIteration:
            self.close()
            raise RecordingError(
                f"{self.path}: depth frame {pos} not found on re-reading"
            ) from None
        except RecordingError:
            raise
        except Exception as e:
            self.close()
            raise RecordingError(f"{self.path}: depth frame {pos}: {_first_line(e)}") from e

    def _read_raw(self, pos: int) -> np.ndarray:
        packet = self._packet_at(pos)
        try:
            frames = list(packet.decode())
            if not frames:
                raise RecordingError(f"{self.path}: depth frame {pos} decodes to no image")
            img = frames[0]
            fmt = img.format.name
            if fmt not in _GRAY16:
                raise RecordingError(
                    f"{self.path}: depth frame {pos} is {fmt}, not 16-bit greyscale"
                )
            arr = img.to_ndarray()
        except RecordingError:
            raise
        except Exception as e:
            raise RecordingError(
                f"{self.path}: depth frame {pos} cannot be decoded ({_first_line(e)})"
            ) from e
        return np.ascontiguousarray(arr, dtype=np.uint16)

    def _load(self, pos: int) -> Frame:
        raw = self._read_raw(pos)
        self._check_depth_shape(raw, self._depth_path(pos))
        return Frame(
            index=pos,
            timestamp=float(self._timestamps[pos]),
            depth_mm=counts_to_mm(raw, self.depth_unit_mm),
            color=None,
            depth_path=self._depth_path(pos),
        )

    def close(self) -> None:
        """Close the file (it is reopened if a frame is read again)."""
        c, self._container, self._packets = getattr(self, "_container", None), None, None
        if c is not None:
            try:
                c.close()
            except Exception:
                pass


def write_mkv(
    path: str | Path,
    depth_mm: np.ndarray,
    *,
    timestamps_s=None,
    calibration: dict | None = None,
    depth_mode: str | None = "NFOV_UNBINNED",
    fps: int = 30,
    ir: bool = False,
    color: np.ndarray | None = None,
    start_offset_ns: int = 200_000_000,
) -> Path:
    """Write depth (uint16 (T, H, W) mm) as an Azure Kinect ``.mkv`` with PyAV (module doc).

    The DEPTH track is raw ``b16g`` (big-endian 16-bit grey), the ``calibration`` dict (e.g.
    :func:`azure_calibration`) the ``calibration.json`` attachment, ``timestamps_s`` (default
    ``t / fps``) the packets' times: FFmpeg's Matroska muxer keeps whole milliseconds. ``ir``
    adds an IR track (the depth again) and ``color`` uint8 (T, Hc, Wc, 3) RGB an MJPEG COLOR
    track before it, as the SDK orders them.
    """
    av = _import_av()
    depth_mm = np.asarray(depth_mm)
    if depth_mm.ndim != 3 or depth_mm.dtype != np.uint16:
        raise ValueError(f"depth_mm must be uint16 (T, H, W), got {depth_mm.dtype} "
                         f"{depth_mm.shape}")  # fmt: skip
    n, h, w = depth_mm.shape
    ts = np.arange(n) / fps if timestamps_s is None else np.asarray(timestamps_s, float)
    tb = fractions.Fraction(1, 1_000_000)
    # b16g in Matroska is a VFW track: FFmpeg needs both options to write the tag
    c = av.open(str(path), mode="w", format="matroska",
                options={"allow_raw_vfw": "1", "strict": "unofficial"})  # fmt: skip
    try:
        c.metadata["title"] = "Azure Kinect"
        c.metadata["K4A_START_OFFSET_NS"] = str(int(start_offset_ns))
        tracks = []
        if color is not None:
            color = np.asarray(color, np.uint8)
            cs = c.add_stream("mjpeg", rate=fps)
            cs.width, cs.height, cs.pix_fmt = color.shape[2], color.shape[1], "yuvj420p"
            cs.codec_context.time_base, cs.time_base = tb, tb
            cs.metadata["title"] = "COLOR"
            cs.metadata["K4A_COLOR_TRACK"] = "1"
            cs.metadata["K4A_COLOR_MODE"] = "MJPG"
            tracks.append((cs, "rgb24", color))
        names = [("DEPTH", depth_mode)] + ([("IR", "ACTIVE")] if ir else [])
        for name, mode in names:
            s = c.add_stream("rawvideo", rate=fps)
            s.width, s.height, s.pix_fmt = w, h, "gray16be"
            s.codec_context.codec_tag = "b16g"
            s.codec_context.time_base, s.time_base = tb, tb
            s.metadata["title"] = name
            s.metadata[f"K4A_{name}_TRACK"] = str(len(tracks) + 2)
            if mode is not None:
                s.metadata[f"K4A_{name}_MODE"] = mode
            tracks.append((s, "gray16le", depth_mm))
        if calibration is not None:
            a = c.add_attachment("calibration.json", "application/octet-stream",
                                 json.dumps(calibration).encode())  # fmt: skip
            a.metadata["K4A_CALIBRATION_FILE"] = "calibration.json"
        for k in range(n):
            for s, fmt, data in tracks:
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(data[k]), format=fmt)
                frame = frame.reformat(format=s.pix_fmt)
                frame.pts, frame.time_base = round(float(ts[k]) * 1e6), tb
                for p in s.encode(frame):
                    c.mux(p)
        for s, _, _ in tracks:
            for p in s.encode():
                c.mux(p)
    finally:
        c.close()
    return Path(path)
