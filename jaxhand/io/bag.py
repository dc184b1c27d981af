"""RealSense recordings (``.bag``, and the ROS 2 ``.db3`` of librealsense >= 2.57) via pyrealsense2.

An optional extra: ``pip install 'jaxhand[realsense]'`` (pyrealsense2; on Linux it needs the
system's ``libusb-1.0``, Debian package ``libusb-1.0-0``). Without it, opening a recording raises
ImportError saying what to install (importing this module needs neither).

What is read, and the conventions:

- depth: the recording's ``z16`` depth stream (the first, if there are several). Its unit is the
  depth sensor's depth scale (``first_depth_sensor().get_depth_scale()``, metres per count, e.g.
  0.001 for the D400 series, 0.000125 for the SR300/SR305), so ``depth_unit_mm = 1000 × scale``
  (rounded to 6 significant digits: librealsense stores it as float32). Frames are delivered in
  mm like every other reader's.
- intrinsics: the depth stream's (``fx, fy, ppx, ppy, width, height``). The distortion model and
  coefficients are kept in :attr:`BagRecording.distortion` but not applied (jaxhand is pinhole;
  the D400 depth stream has none).
- timestamps: each depth frame's ``get_timestamp()`` (ms), in seconds relative to the first depth
  frame. Frames are numbered by position (0, 1, ...); the device's own frame numbers are in
  :attr:`BagRecording.device_frame_numbers`.
- colour (when the recording has a colour stream in ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` or
  ``y8``): each depth frame is paired with the colour frame nearest in time, within half the
  longer frame period, and that colour is aligned to depth with ``rs.align(rs.stream.depth)``
  (the recording's depth-to-colour extrinsics and colour intrinsics). A depth frame without a
  colour frame near it gets no colour and the flag ``missing_color``.

Reading: playback runs non-real-time (every frame is delivered, none dropped). Opening reads the
whole file once, to count the depth frames and take their timestamps (no pixels are kept). Frames
are then decoded on demand by a second playback that moves forward from frame to frame; asking
for an earlier frame than the last one read restarts that playback from the start. Memory stays
that of a few frames whatever the length of the recording; reading in order (as the tracker
does) costs one pass, random access backwards costs a pass up to the frame asked for.

A whole-file problem (not a RealSense recording, truncated header, no depth stream) raises
:class:`~jaxhand.io.errors.RecordingError` on opening; a frame that cannot be decoded follows
``on_error`` like every reader (``"skip"``: zero depth, flag ``unreadable``).

:func:`write_bag` writes such a recording from arrays (a pyrealsense2 software device recorded
with ``rs.recorder``), for tests and for converting other data.
"""

from __future__ import annotations

import atexit
import collections
import dataclasses
import gc
import threading
import time
import warnings
import weakref
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from jaxhand.camera import REALSENSE_D435, Intrinsics
from jaxhand.io.decode import counts_to_mm
from jaxhand.io.errors import RecordingError, RecordingWarning
from jaxhand.io.frame import Frame
from jaxhand.io.reader import Reader

__all__ = ["BagRecording", "write_bag"]

_STALL_S = 10.0  # a playback that delivers nothing for this long (and has not ended) is an error
_QUEUE = 8  # frames buffered between librealsense's threads and the reader, once running


def _import_rs():
    """pyrealsense2, or an ImportError saying what to install (the module or libusb)."""
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise ImportError(
            "reading RealSense recordings needs pyrealsense2: pip install 'jaxhand[realsense]' "
            f"(on Linux also the system's libusb-1.0) ({e})",
            name=e.name,
        ) from e
    return rs


def _f32(x: float) -> float:
    """A float32 value as the shortest decimal that reads back as it (385.1234, not ...39782)."""
    return float(str(np.float32(x)))


def _first_line(e: BaseException) -> str:
    s = str(e).strip().splitlines()
    return s[0] if s else type(e).__name__


_COLOR_FORMATS = ("rgb8", "bgr8", "rgba8", "bgra8", "y8")


def _to_rgb(arr: np.ndarray, fmt: str) -> np.ndarray:
    if fmt == "rgb8":
        return arr
    if fmt == "bgr8":
        return arr[..., ::-1]
    if fmt == "rgba8":
        return arr[..., :3]
    if fmt == "bgra8":
        return arr[..., 2::-1]
    return np.repeat(arr.reshape(arr.shape[0], arr.shape[1], 1), 3, axis=2)  # y8


@dataclasses.dataclass
class _Streams:
    """Which stream profiles to play: (sensor position, stream type, index, format) keys."""

    depth: tuple
    color: tuple | None


def _key(rs, p) -> tuple:
    return (p.stream_type(), p.stream_index(), p.format())


class _Playback:
    """One non-real-time playback of the file; frames in file order through a bounded buffer.

    librealsense calls back from its own threads. Once the playback is running, the callback
    waits while the buffer is full, which holds the (non-real-time) playback back instead of
    dropping frames; while it is being started, frames are taken without waiting (the start
    waits on librealsense's reader thread, which must not wait on us).
    """

    def __init__(self, rs, path: Path, streams: _Streams) -> None:
        self.rs = rs
        self.path = path
        self._buf: collections.deque = collections.deque()
        self._cv = threading.Condition()
        self._armed = False
        self._stop = False
        self._ended = threading.Event()
        self._sensors: list = []
        _LIVE.add(self)
        self.dev = rs.context().load_device(str(path))
        pb = self.dev.as_playback()
        pb.set_real_time(False)
        pb.set_status_changed_callback(self._on_status)
        wanted = [streams.depth] + ([streams.color] if streams.color is not None else [])
        for s in self.dev.query_sensors():
            profiles = [p for p in s.get_stream_profiles() if _key(rs, p) in wanted]
            if profiles:
                s.open(profiles)
                self._sensors.append(s)
        pb.pause()  # start every sensor before the first frame is read, so none misses any
        for s in self._sensors:
            s.start(self._on_frame)
        pb.resume()
        with self._cv:
            self._armed = True
        self._pb = pb

    def _on_status(self, status) -> None:
        if status == self.rs.playback_status.stopped:
            self._ended.set()

    def _on_frame(self, f) -> None:
        f.keep()
        with self._cv:
            while self._armed and len(self._buf) >= _QUEUE and not self._stop:
                self._cv.wait(0.05)
            if not self._stop:
                self._buf.append(f)
                self._cv.notify_all()

    def frames(self) -> Iterator:
        """Every frame of the opened streams, in the order the file delivers them."""
        last = time.monotonic()
        quiet_since = None
        while True:
            with self._cv:
                f = self._buf.popleft() if self._buf else None
                if f is not None:
                    self._cv.notify_all()
                else:
                    self._cv.wait(0.02)
            if f is not None:
                last, quiet_since = time.monotonic(), None
                yield f
                continue
            now = time.monotonic()
            if self._ended.is_set():
                # the end is signalled once the reader has read the last message; give the
                # dispatch threads a moment to hand over what they still hold
                quiet_since = quiet_since or now
                if now - quiet_since > 0.1:
                    return
            elif now - last > _STALL_S:
                raise RecordingError(f"{self.path}: playback stalled (no frame for {_STALL_S:g} s)")

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._buf.clear()
            self._cv.notify_all()
        for s in self._sensors:
            for stop in (s.stop, s.close):
                try:
                    stop()
                except RuntimeError:
                    pass
        self._sensors = []
        self.dev = None
        self._pb = None
        _LIVE.discard(self)


_LIVE: weakref.WeakSet = weakref.WeakSet()


@atexit.register
def _close_live() -> None:
    """Stop playbacks still running at exit: their threads must not call into a dying Python."""
    for play in list(_LIVE):
        try:
            play.close()
        except Exception:
            pass


@dataclasses.dataclass
class _Raw:
    """One depth frame off the playback, with the colour frame paired to it (rs frames)."""

    depth: object
    color: object | None


class BagRecording(Reader):
    """A RealSense ``.bag`` (or ``.db3``) recording read through pyrealsense2 (module doc).

    Parameters
    ----------
    path : Path
        The recording file.
    on_error : {"raise", "skip"}
        What an undecodable frame does (see :func:`jaxhand.io.open_recording`).
    fps : float
        Kept for the common interface; timestamps come from the recording itself.
    intrinsics : Intrinsics, optional
        Overrides the depth stream's focal lengths, principal point and size. The depth unit is
        still the recording's depth scale (it is exact in the file); only ``depth_unit_mm``
        overrides that.
    depth_unit_mm : float, optional
        Overrides the recording's depth scale (millimetres per count).

    Attributes (beyond :class:`~jaxhand.io.recording.Recording`'s)
    ----------
    device_frame_numbers : list of int
        The camera's frame number of each depth frame, in reading order.
    distortion : tuple
        ``(model name, coefficients)`` of the depth stream, not applied.
    depth_scale_source : str
        Where the depth unit came from.
    """

    format = "bag"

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
        rs = self._rs = _import_rs()
        if not self.path.is_file():
            raise RecordingError(f"{self.path}: no such file")
        try:
            dev = rs.context().load_device(str(self.path))
            sensors = list(dev.query_sensors())
            profiles = [p for s in sensors for p in s.get_stream_profiles()]
        except Exception as e:  # pyrealsense2 raises RuntimeError for every reason
            raise RecordingError(
                f"{self.path}: not a readable RealSense recording ({_first_line(e)})"
            ) from e
        depth = [p for p in profiles
                 if p.stream_type() == rs.stream.depth and p.format() == rs.format.z16]  # fmt: skip
        if not depth:
            found = ", ".join(f"{p.stream_name()} {p.format()}" for p in profiles) or "none"
            raise RecordingError(f"{self.path}: no z16 depth stream (streams: {found})")
        dprof = depth[0].as_video_stream_profile()
        colors = [p for p in profiles if p.stream_type() == rs.stream.color]
        cprof = None
        for p in colors:
            if str(p.format()).split(".")[-1] in _COLOR_FORMATS:
                cprof = p.as_video_stream_profile()
                break
        if colors and cprof is None:
            warnings.warn(
                f"{self.path}: colour stream format {str(colors[0].format()).split('.')[-1]} "
                f"is not read (only {', '.join(_COLOR_FORMATS)}); reading depth only",
                RecordingWarning,
                stacklevel=2,
            )
        self._streams = _Streams(_key(rs, dprof), _key(rs, cprof) if cprof else None)
        self._color_fmt = str(cprof.format()).split(".")[-1] if cprof else None
        self._has_color = cprof is not None

        scale, self.depth_scale_source = None, "depth sensor's depth scale"
        try:
            scale = float(dev.first_depth_sensor().get_depth_scale())
        except Exception:  # no depth sensor as such: the frames' own units, read below
            scale = None
        di = dprof.get_intrinsics()
        self.distortion = (str(di.model).split(".")[-1], [float(c) for c in di.coeffs])
        w, h = int(di.width), int(di.height)
        del dev, sensors, profiles, depth, colors, dprof, cprof

        self._index(scale)  # frames, timestamps (and the units if the sensor had none)
        if self._scale is None:
            warnings.warn(
                f"{self.path}: the recording has no depth scale; assuming 1 mm per count "
                "(give depth_unit_mm)",
                RecordingWarning,
                stacklevel=2,
            )
            self._scale, self.depth_scale_source = 0.001, "assumed"
        file_unit = float(f"{self._scale * 1000.0:.6g}")
        own = Intrinsics(width=w, height=h, fx=_f32(di.fx), fy=_f32(di.fy), cx=_f32(di.ppx),
                         cy=_f32(di.ppy), depth_unit_mm=file_unit)  # fmt: skip
        if depth_unit_mm is not None:
            self.depth_scale_source = "given"
        elif intrinsics is not None and intrinsics.depth_unit_mm != file_unit:
            warnings.warn(
                f"{self.path}: the given intrinsics' depth unit {intrinsics.depth_unit_mm:g} mm "
                f"is not used: the recording's depth scale says {file_unit:g} mm per count "
                "(depth_unit_mm overrides it)",
                RecordingWarning,
                stacklevel=2,
            )
        self._resolve_intrinsics(
            given=intrinsics,
            unit=file_unit if depth_unit_mm is None else depth_unit_mm,
            cam_json=None,
            default=REALSENSE_D435,
            default_name="RealSense D435",
            missing=None,
            own=(own, "bag depth stream"),
            probe=lambda: (h, w),
        )
        self._play: _Playback | None = None
        self._stream: Iterator[_Raw] | None = None
        self._next = 0  # position the live playback delivers next

    # ------------------------------------------------------------------ playback

    def _open_playback(self) -> _Playback:
        try:
            return _Playback(self._rs, self.path, self._streams)
        except RecordingError:
            raise
        except Exception as e:
            raise RecordingError(f"{self.path}: cannot start playback ({_first_line(e)})") from e

    def _pairs(self, play: _Playback, *, tolerance_ms: float) -> Iterator[_Raw]:
        """Depth frames in order, each with the colour frame nearest in time (or None)."""
        depth_type = self._streams.depth[0]
        pending: list = []  # depth frames waiting for a later colour frame
        colors: list = []  # colour frames not yet too old for the first pending depth
        for f in play.frames():
            if f.get_profile().stream_type() == depth_type:
                pending.append(f)
            else:
                colors.append(f)
            while pending:
                t = pending[0].get_timestamp()
                newest = colors[-1].get_timestamp() if colors else -np.inf
                if (self._streams.color is not None and newest <= t + tolerance_ms
                        and len(pending) < _QUEUE):  # fmt: skip
                    break  # a nearer colour frame may still come (unless colour stalls)
                yield _Raw(pending.pop(0), self._nearest(colors, t, tolerance_ms))
                colors = [c for c in colors if c.get_timestamp() >= t - tolerance_ms]
        for d in pending:  # the end: what colour there is
            yield _Raw(d, self._nearest(colors, d.get_timestamp(), tolerance_ms))

    @staticmethod
    def _nearest(colors: list, t: float, tol: float):
        best = min(colors, key=lambda c: abs(c.get_timestamp() - t), default=None)
        return best if best is not None and abs(best.get_timestamp() - t) <= tol else None

    def _tolerance_ms(self, play: _Playback) -> float:
        periods = []
        for s in play._sensors:
            for p in s.get_active_streams():
                fps = p.fps()
                periods.append(1000.0 / fps if fps > 0 else 1000.0 / self.fps)
        return 0.5 * max(periods, default=1000.0 / self.fps)

    def _index(self, scale: float | None) -> None:
        """One pass over the file: depth frame count, timestamps, frame numbers, colour."""
        play = self._open_playback()
        stamps, numbers = [], []
        try:
            for raw in self._pairs(play, tolerance_ms=self._tolerance_ms(play)):
                d = raw.depth
                stamps.append(d.get_timestamp())
                numbers.append(int(d.get_frame_number()))
                if scale is None:
                    try:
                        scale = float(d.as_depth_frame().get_units()) or None
                        self.depth_scale_source = "depth frames' units"
                    except Exception:
                        pass
                del raw, d
        except RecordingError:
            raise
        except Exception as e:
            raise RecordingError(
                f"{self.path}: cannot read the recording ({_first_line(e)})"
            ) from e
        finally:
            play.close()
            del play
        self._scale = scale
        self._set_indices(range(len(stamps)), numbered=False)
        t = np.asarray(stamps, dtype=np.float64)
        self._timestamps = (t - t[0]) / 1000.0
        self._stamps_ms = t
        self.device_frame_numbers = numbers

    def _restart(self) -> None:
        self._close_playback()
        self._play = self._open_playback()
        self._stream = self._pairs(self._play, tolerance_ms=self._tolerance_ms(self._play))
        self._next = 0

    def _close_playback(self, *, collect: bool = True) -> None:
        stream, play = getattr(self, "_stream", None), getattr(self, "_play", None)
        if stream is not None:
            stream.close()
        if play is not None:
            play.close()
        self._play, self._stream = None, None
        if collect:
            gc.collect()  # the rs frames of the old playback, before a new one opens the file

    def _raw_at(self, pos: int) -> _Raw:
        if self._stream is None or pos < self._next:
            self._restart()
        try:
            while True:
                raw = next(self._stream)
                here = self._next
                self._next += 1
                if here == pos:
                    break
        except StopIteration:
            self._close_playback()
            raise RecordingError(
                f"{self.path}: depth frame {pos} not delivered on re-reading (the file gave "
                f"{self._next} frames now, {len(self)} when opened)"
            ) from None
        except RecordingError:
            self._close_playback()
            raise
        except Exception as e:
            self._close_playback()
            raise RecordingError(f"{self.path}: frame {pos}: {_first_line(e)}") from e
        t = raw.depth.get_timestamp()
        if t != self._stamps_ms[pos]:
            self._close_playback()
            raise RecordingError(
                f"{self.path}: frame {pos} has timestamp {t} ms on re-reading, "
                f"{self._stamps_ms[pos]} ms when opened"
            )
        return raw

    # ------------------------------------------------------------------ frames

    def _depth_path(self, pos: int) -> str:
        return f"{self.path}#{pos}"

    def _read_raw(self, pos: int) -> np.ndarray:
        return self._decode_depth(self._raw_at(pos), pos)

    def _decode_depth(self, raw: _Raw, pos: int) -> np.ndarray:
        try:
            d = np.asanyarray(raw.depth.get_data())
        except Exception as e:
            raise RecordingError(f"{self.path}: depth frame {pos}: {_first_line(e)}") from e
        if d.dtype != np.uint16 or d.ndim != 2:
            raise RecordingError(
                f"{self.path}: depth frame {pos} is {d.dtype} {d.shape}, not 16-bit counts"
            )
        if d.shape != (self.intrinsics.height, self.intrinsics.width):
            raise RecordingError(
                f"{self.path}: depth frame {pos} is {d.shape[1]}x{d.shape[0]}, the recording "
                f"is {self.intrinsics.width}x{self.intrinsics.height}"
            )
        return d.copy()

    def _aligned_color(self, raw: _Raw, pos: int) -> np.ndarray:
        rs = self._rs
        pair = [raw.depth, raw.color]

        def compose(frame, source):
            source.frame_ready(source.allocate_composite_frame(pair))

        try:
            block = rs.processing_block(compose)
            fq = rs.frame_queue(1, keep_frames=True)
            block.start(fq)
            block.invoke(raw.depth)
            fs = fq.wait_for_frame(2000).as_frameset()
            aligned = rs.align(rs.stream.depth).process(fs)
            c = aligned.get_color_frame()
            img = np.asanyarray(c.get_data()).copy()
        except Exception as e:
            raise RecordingError(
                f"{self.path}: colour of frame {pos} cannot be aligned to depth ({_first_line(e)})"
            ) from e
        img = _to_rgb(img, self._color_fmt)
        if img.shape[:2] != self.intrinsics.shape:
            raise RecordingError(
                f"{self.path}: aligned colour of frame {pos} is {img.shape[1]}x{img.shape[0]}, "
                f"depth is {self.intrinsics.width}x{self.intrinsics.height}"
            )
        return np.ascontiguousarray(img, dtype=np.uint8)

    def _load(self, pos: int) -> Frame:
        raw = self._raw_at(pos)
        depth = self._decode_depth(raw, pos)
        color, flags = None, ()
        if self._has_color:
            if raw.color is None:
                flags = ("missing_color",)
            else:
                try:
                    color = self._aligned_color(raw, pos)
                except RecordingError as e:
                    if self.on_error == "raise":
                        raise
                    warnings.warn(
                        f"{e}; frame {pos} keeps its depth, without colour",
                        RecordingWarning,
                        stacklevel=3,
                    )
                    flags = ("color_unreadable",)
        del raw
        return Frame(
            index=pos,
            timestamp=float(self._timestamps[pos]),
            depth_mm=counts_to_mm(depth, self.depth_unit_mm),
            color=color,
            depth_path=self._depth_path(pos),
            flags=flags,
        )

    def close(self) -> None:
        """Stop the playback (it is restarted if a frame is read again)."""
        self._close_playback()

    def __del__(self) -> None:
        try:
            self._close_playback(collect=False)
        except Exception:
            pass


def write_bag(
    path: str | Path,
    depth_counts: np.ndarray,
    intrinsics: Intrinsics,
    *,
    timestamps_s=None,
    color: np.ndarray | None = None,
    color_intrinsics: Intrinsics | None = None,
    depth_to_color_mm=(0.0, 0.0, 0.0),
    fps: int = 30,
    start_ms: float = 1000.0,
) -> Path:
    """Record arrays to a RealSense file with a pyrealsense2 software device and ``rs.recorder``.

    ``depth_counts``: uint16 (T, H, W) in units of ``intrinsics.depth_unit_mm`` (written as the
    depth sensor's depth scale); ``timestamps_s`` (T,) seconds (default ``t / fps``), written as
    frame timestamps ``start_ms + 1000 t``; ``color`` uint8 (T, Hc, Wc, 3) RGB with its
    ``color_intrinsics`` (default: the depth's), translated by ``depth_to_color_mm`` from depth.

    The installed pyrealsense2 decides the container: up to 2.56 a ROS 1 ``.bag``, from 2.57 a
    ROS 2 ``.db3`` (librealsense refuses any other suffix); give ``path`` the suffix it writes.
    """
    rs = _import_rs()
    depth_counts = np.asarray(depth_counts)
    if depth_counts.ndim != 3 or depth_counts.dtype != np.uint16:
        raise ValueError(f"depth_counts must be uint16 (T, H, W), got {depth_counts.dtype} "
                         f"{depth_counts.shape}")  # fmt: skip
    n, h, w = depth_counts.shape
    if (h, w) != intrinsics.shape:
        raise ValueError(f"depth is {w}x{h}, intrinsics are {intrinsics.width}x{intrinsics.height}")
    ts = np.arange(n) / fps if timestamps_s is None else np.asarray(timestamps_s, float)
    unit_m = intrinsics.depth_unit_mm / 1000.0

    def stream(kind, fmt, bpp, intr: Intrinsics, uid):
        ri = rs.intrinsics()
        ri.width, ri.height = intr.width, intr.height
        ri.fx, ri.fy, ri.ppx, ri.ppy = intr.fx, intr.fy, intr.cx, intr.cy
        ri.model, ri.coeffs = rs.distortion.brown_conrady, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = kind, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = intr.width, intr.height, fps, bpp, fmt
        vs.intrinsics = ri
        return vs

    dev = rs.software_device()
    dsens = dev.add_sensor("Stereo Module")
    dprof = dsens.add_video_stream(stream(rs.stream.depth, rs.format.z16, 2, intrinsics, 0))
    dsens.add_read_only_option(rs.option.depth_units, unit_m)
    sensors = [(dsens, dprof)]
    if color is not None:
        color = np.asarray(color, np.uint8)
        ci = intrinsics if color_intrinsics is None else color_intrinsics
        if color.shape != (n, ci.height, ci.width, 3):
            raise ValueError(f"color must be uint8 {(n, ci.height, ci.width, 3)}, got "
                             f"{color.shape}")  # fmt: skip
        csens = dev.add_sensor("RGB Camera")
        cprof = csens.add_video_stream(stream(rs.stream.color, rs.format.rgb8, 3, ci, 1))
        ext = rs.extrinsics()
        ext.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        ext.translation = [float(v) / 1000.0 for v in depth_to_color_mm]
        dprof.register_extrinsics_to(cprof, ext)
        sensors.append((csens, cprof))
    try:
        recorder = rs.recorder(str(path), dev)
    except RuntimeError as e:
        raise ValueError(f"{path}: pyrealsense2 will not record to it ({_first_line(e)})") from e
    for s, p in sensors:
        s.open(p)
        s.start(lambda f: None)
    for k in range(n):
        t_ms = start_ms + 1000.0 * float(ts[k])
        frames = [(dsens, dprof, np.ascontiguousarray(depth_counts[k]), 2)]
        if color is not None:
            frames.append((csens, cprof, np.ascontiguousarray(color[k]), 3))
        for s, p, pixels, bpp in frames:
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, pixels.shape[1] * bpp, bpp
            f.timestamp, f.domain = t_ms, rs.timestamp_domain.hardware_clock
            f.frame_number, f.profile = k, p.as_video_stream_profile()
            if bpp == 2:
                f.depth_units = unit_m
            s.on_video_frame(f)
    for s, _ in sensors:
        s.stop()
        s.close()
    recorder.pause()
    del recorder, sensors, dsens, dprof, dev
    if color is not None:
        del csens, cprof
    gc.collect()  # the file is complete once the recorder is released
    return Path(path)
