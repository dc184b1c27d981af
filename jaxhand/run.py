"""Batch runs: track a recording into a result folder, with progress, timings and resume.

This is what ``jaxhand track`` and ``jaxhand demo`` do; it is a function so that notebooks and
scripts can call it too. The result folder layout is :mod:`jaxhand.results`'.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxhand import hand as H
from jaxhand.io import open_recording
from jaxhand.results import ResultWriter
from jaxhand.tracker import QUALITY_COLUMNS, HandState, Tracker, TrackerConfig, palm_velocity

__all__ = [
    "Progress",
    "choose_hand",
    "health_line",
    "render_results",
    "read_shape",
    "run_health",
    "shape_from_run",
    "track_recording",
]


class Progress:
    """A one-line progress bar on a stream: ``unit`` done of all, their rate (per second, or
    with ``per_hour`` per hour) and the time left."""

    def __init__(self, total: int, *, stream=None, label: str = "tracking", enabled=True,
                 unit: str = "frames", per_hour: bool = False):  # fmt: skip
        self.total, self.label = int(total), label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.unit, self.per_hour = unit, per_hour
        self.t0 = time.perf_counter()
        self.done0 = None

    def update(self, done: int, note: str = "") -> None:
        if not self.enabled:
            return
        if self.done0 is None:
            self.done0, self.t0 = done, time.perf_counter()
            rate = float("nan")
        else:
            dt = time.perf_counter() - self.t0
            rate = (done - self.done0) / dt if dt > 0 and done > self.done0 else float("nan")
        left = (self.total - done) / rate if rate and rate == rate and rate > 0 else float("nan")
        width = 30
        fill = int(width * done / max(self.total, 1))
        bar = "#" * fill + "-" * (width - fill)
        eta = "?" if left != left else f"{int(left) // 60}:{int(left) % 60:02d}"
        scale, per = (3600.0, "h") if self.per_hour else (1.0, "s")
        speed = "?" if rate != rate else f"{rate * scale:.2f}"
        self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total} {self.unit}  {speed}/{per}"
                          f"  {eta} left  {note[:60]}   ")  # fmt: skip
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _versions() -> dict:
    import cv2
    import jax
    import optimistix

    from jaxhand import __version__

    return {
        "jaxhand": __version__,
        "python": platform.python_version(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "optimistix": optimistix.__version__,
        "device": str(jax.devices()[0]),
    }


RESULT_FILES = ("angles.csv", "keypoints.csv", "keypoints.npy", "arm.csv", "quality.csv",
                "ball.csv", "parts.npz", "run.json", "evaluation.json", ".parts_centre.npy",
                ".parts_rotation.npy", ".frames.npy", "render", "angles_deg.csv", "filtered",
                "export", "calibration.json")  # fmt: skip
"""What a result folder holds (``jaxhand.results``, ``render/``, ``evaluation.json``, the
degrees, filtered and exported copies of ``jaxhand.filtering`` and ``jaxhand.export``, the shape
calibrations of ``jaxhand.calibrate``): what ``overwrite`` removes, and all that an existing
folder may hold to be taken for a result."""

LOST_RUN = 5
"""Consecutive low-quality frames from which the hand is called probably lost."""

QUALITY_FILE_COLUMNS = (*QUALITY_COLUMNS, "frame_flags")
"""quality.csv's columns: the tracker's, and the reader's flags of the frame (``unreadable``
for a frame that could not be read and was skipped, ``missing_color``, ...)."""


class _FlagsSeen:
    """The recording as the tracker reads it, remembering each frame's reader flags."""

    def __init__(self, rec) -> None:
        self._rec = rec
        self.flags: dict[int, tuple[str, ...]] = {}

    def __len__(self) -> int:
        return len(self._rec)

    def __getitem__(self, position: int):
        frame = self._rec[position]
        self.flags[int(position)] = frame.flags
        return frame

    def __getattr__(self, name: str):
        return getattr(self._rec, name)


def choose_hand(rec, hand: str | None = None) -> tuple[str, str]:
    """Which hand to track, and what said so: ``hand`` when given, else the ``hand`` that
    ``init.json`` names, else the chirality of its keypoints (``io.keypoints.keypoints_hand``),
    else the right."""
    from jaxhand.io.keypoints import HANDS, keypoints_hand

    if hand is not None:
        if hand not in HANDS:
            raise ValueError(f"--hand must be left or right, got {hand!r}")
        return hand, "given"
    init = rec.init
    if init is None:
        return "right", "default"
    if init.get("hand") in HANDS:
        return init["hand"], "init.json"
    side = keypoints_hand(init["keypoints_mm"])
    return (side, "init.json's keypoints") if side else ("right", "default")


def _check_out(out: Path, *, resume: bool, overwrite: bool) -> list[str]:
    """Refuse a result folder that is a file, someone else's folder, or (without ``resume``
    or ``overwrite``) an earlier result. Returns what ``overwrite`` is to remove."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: is a file, not a result folder: choose another --out")
    if not out.exists():
        return []
    present = sorted(e.name for e in os.scandir(out))
    if not present:
        return []
    ours = all(_ours(name) for name in present)
    if not ours or not (resume or (out / "run.json").exists()):
        raise ValueError(
            f"{out}: not empty and not a result folder of jaxhand track (it holds "
            f"{', '.join(present[:3])}{', ...' if len(present) > 3 else ''}): choose a new "
            "or empty --out"
        )
    if resume:
        return []
    if not overwrite:
        raise ValueError(
            f"{out}: already holds a result: --resume continues it, --overwrite replaces it"
        )
    return present


def _ours(name: str) -> bool:
    """A name a result folder holds: one of RESULT_FILES, or the temporary file of one that
    an interrupted write left (``run.json.tmp``, ``.parts_centre.tmp.npy``)."""
    base = name.split(".tmp")[0]
    return name in RESULT_FILES or base in RESULT_FILES or base + ".npy" in RESULT_FILES


def _remove(out: Path, names: list[str]) -> None:
    for name in names:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def _previous_run(out: Path) -> dict:
    """The run.json of a run to resume ({} when there is none)."""
    path = out / "run.json"
    if not path.exists():
        return {}
    try:
        run = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not readable ({e}): --overwrite starts afresh") from e
    if not isinstance(run, dict):
        raise ValueError(f"{path}: not a run of jaxhand track: --overwrite starts afresh")
    return run


def _check_resume(out: Path, run: dict, rec, side: str) -> None:
    """A run is resumed only on its own recording and hand."""
    if not run:
        return
    before = run.get("recording")
    if before and Path(before).is_absolute() and Path(before) != _absolute(rec.path):
        raise ValueError(
            f"{out}: is a run on {before}, not on {_absolute(rec.path)}: resume it with that "
            "recording, or --overwrite"
        )
    if run.get("recording_frames", len(rec)) != len(rec):
        raise ValueError(
            f"{out}: is a run on a recording of {run['recording_frames']} frames, this one has "
            f"{len(rec)}: resume it with that recording, or --overwrite"
        )
    if run.get("handedness", side) != side:
        raise ValueError(
            f"{out}: tracked the {run['handedness']} hand, this run the {side}: say "
            f"--hand {run['handedness']} to resume it, or --overwrite"
        )


def _absolute(path) -> Path:
    return Path(os.path.abspath(Path(path).expanduser()))


def track_recording(
    recording,
    out,
    *,
    config: TrackerConfig | None = None,
    resume: bool = False,
    stop: int | None = None,
    progress: bool = True,
    hand: str | None = None,
    overwrite: bool = False,
    on_error: str = "raise",
    colour_model=None,
    shape=None,
) -> dict:
    """Track ``recording`` (a path or an open ``Recording``) into the folder ``out``.

    Results are written as frames finish; with ``resume`` a folder left by an interrupted run is
    continued after its last frame (the host segmentation of the frames already done is replayed
    so that its state, and hence every later frame, is exactly as in an uninterrupted run), and
    a run over fewer frames (``stop``) is extended to ``stop`` (all frames without it). An
    existing result folder is refused unless ``resume`` or ``overwrite`` (which removes it,
    pictures and all). ``hand`` "left" or "right" (default: the resumed run's, else
    :func:`choose_hand`).
    ``on_error="skip"`` (for a path) tracks past unreadable frames: such a frame has no data,
    keeps the pose, and is flagged in quality.csv (``no_data``, ``frame_flags`` unreadable).
    Without init.json the start is detected (``Tracker.detect_start``; from MediaPipe's
    landmarks with ``colour_model``, a model path or True). ``shape``: the subject's hand shape
    (a ``HandShape``, or a file :func:`read_shape` reads), used as it is instead of fitting
    proportions to the start; its handedness is the hand tracked. A resumed run keeps the
    shape it was given. Returns the run summary also
    written to ``run.json``, with its ``health`` (:func:`run_health`). A recording that cannot
    be read stops the run with a clear error, keeping every result written so far.
    """
    if stop is not None and int(stop) < 1:
        raise ValueError(f"the number of frames to track must be at least 1, got {stop}")
    out = Path(out)
    stale = _check_out(out, resume=resume, overwrite=overwrite)
    if isinstance(recording, str | os.PathLike):
        rec = open_recording(recording, on_error=on_error)
    else:
        rec = recording
    config = TrackerConfig() if config is None else config
    n = len(rec) if stop is None else min(int(stop), len(rec))
    previous = _previous_run(out) if resume else {}
    shape_source = "fitted to the start's keypoints"
    if shape is None and previous.get("shape_source", shape_source) != shape_source:
        shape, shape_source = shape_from_run(previous), previous["shape_source"]
    elif isinstance(shape, str | os.PathLike):
        shape, shape_source = read_shape(shape), str(_absolute(shape))
    elif shape is not None:
        shape_source = "given"
    if shape is not None:
        config = dataclasses.replace(config, fit_shape=False)
        if hand is not None and hand != shape.handedness:
            raise ValueError(f"the shape ({shape_source}) is of a {shape.handedness} hand, not "
                             f"the {hand} one --hand names")  # fmt: skip
        hand = shape.handedness
    if hand is None and previous.get("handedness") in ("left", "right"):
        side, side_source = previous["handedness"], previous.get("hand_source", "the run's")
    else:
        side, side_source = choose_hand(rec, hand)
    if shape is not None:
        side_source = "the shape"
    _check_resume(out, previous, rec, side)
    tracker = Tracker(config, shape=shape or H.HandShape.default(handedness=side))
    run_info = {
        "recording": str(_absolute(rec.path)),
        "format": rec.format,
        "recording_frames": len(rec),
        "intrinsics": rec.intrinsics.to_dict(),
        "camera": rec.source_intrinsics.to_dict(),
        "camera_source": rec.intrinsics_source,
        "fps": rec.fps,
        "on_error": rec.on_error,
        "hand_source": side_source,
        "config": config.to_dict(),
        "versions": _versions(),
    }
    t_start = time.perf_counter()
    # The start: init.json's keypoints, fitted; without init.json, the hand detected in the
    # first frame (jaxhand.detect; a resumed run reuses the start it detected)
    start_init = previous.get("start") if rec.init is None else None
    if rec.init is None and start_init is None:
        if progress:
            print(f"{rec.path}: no init.json: detecting the hand in the first frame "
                  "(jaxhand init writes the start, with a picture to check)",
                  file=sys.stderr)  # fmt: skip
        start_init = tracker.detect_start(rec, either_hand=side_source == "default",
                                          colour_model=colour_model)  # fmt: skip
        if shape is None and (start_init["hand"] != side or side_source == "default"):
            side, side_source = start_init["hand"], "detected"
            tracker.shape = H.HandShape.default(handedness=side)
            run_info["hand_source"] = side_source
    state = tracker.prepare(rec, init=start_init)
    if rec.init is None:
        run_info["start"] = tracker.start
    t_prepared = time.perf_counter()
    _remove(out, stale)  # only now: a run refused above leaves the earlier result as it was
    writer = ResultWriter(out, n, quality_columns=QUALITY_FILE_COLUMNS, run=run_info,
                          resume=resume, extend=True)  # fmt: skip
    writer.update_run(shape=tracker.shape.to_dict(), handedness=tracker.shape.handedness,
                      shape_source=shape_source)  # fmt: skip
    start = writer.done
    calibrations = out / CALIBRATION_FILE
    if 0 < start < n and tracker.calibrator is not None and calibrations.exists():
        tracker.recorded_calibrations = [e for e in json.loads(calibrations.read_text())
                                         if e["from_position"] <= start]  # fmt: skip
    if 0 < start < n:  # resume: replay the host segmentation, restart from the last pose written
        centres = np.load(out / ".parts_centre.npy", mmap_mode="r")
        rotations = np.load(out / ".parts_rotation.npy", mmap_mode="r")
        palm = [np.asarray(state.parts.centre[0], np.float32)]  # palm before each position
        palm += [np.asarray(centres[i, 0], np.float32) for i in range(start)]
        written = _read_quality(out / "quality.csv")
        no_data = written["no_data"]
        velocity = [np.zeros(3, np.float32)] + [
            palm_velocity(palm[i], palm[i - 1], bool(no_data[i - 1])) for i in range(1, start + 1)
        ]
        previous = state.parts  # the pose each frame was tracked from
        for position in range(start):  # the start pose each frame had (tracker.step): the
            move = np.float32(config.prediction) * velocity[position]  # previous one, predicted
            start_pose = H.PartPoses(np.asarray(previous.centre) + move, previous.rotation)
            row = {k: written[k][position] for k in ("fit_score", "no_data", "reinitialised")}
            tracked = _Tracked(position, np.asarray(centres[position]),
                               np.asarray(rotations[position]),
                               {k: written[k][position] for k in
                                ("no_data", "lost", "low_quality", "outlier_share")})  # fmt: skip
            tracker.replay_segmentation(rec[position], start_pose.centre[0], start_pose, row,
                                        palm=np.asarray(centres[position, 0]),
                                        tracked=tracked)  # fmt: skip
            previous = H.PartPoses(np.asarray(centres[position]), np.asarray(rotations[position]))
        centre, rotation = writer.last_parts()
        state = HandState.from_parts(H.PartPoses(centre, rotation), tracker.shape,
                                     velocity=velocity[start])  # fmt: skip
    watched = _FlagsSeen(rec)
    bar = Progress(n, enabled=progress)
    bar.update(min(start, n))
    host = device = 0.0
    done_now = 0
    first_device = None
    n_calibrations = 0 if tracker.calibrator is None else tracker.calibrator.version
    try:
        for result in tracker.track(watched, state=state, start=start, stop=n):
            quality = {**result.quality,
                       "frame_flags": " ".join(watched.flags.get(result.position, ()))}  # fmt: skip
            writer.write(result.position, result.frame, result.time, centre=result.centre,
                         rotation=result.rotation, keypoints=result.keypoints,
                         angles=result.angles, arm=result.arm, quality=quality,
                         ball=result.ball, ball_seen=result.ball_seen,
                         confidence=result.confidence)  # fmt: skip
            if first_device is None:
                first_device = result.quality["device_ms"]  # includes compilation
            else:
                host += result.quality["host_ms"]
                device += result.quality["device_ms"]
                done_now += 1
            note = " ".join(result.flags)
            if tracker.calibrator is not None and tracker.calibrator.version > n_calibrations:
                n_calibrations = _write_calibrations(out, writer, tracker)
                note = (note + " shape calibrated").strip()
            bar.update(result.position + 1, note)
    finally:
        bar.close()
        steady = max(done_now, 1)
        writer.update_run(
            timings={
                "prepare_s": t_prepared - t_start,
                "first_frame_device_s": None if first_device is None else first_device / 1e3,
                "host_s_per_frame": host / 1e3 / steady if done_now else None,
                "device_s_per_frame": device / 1e3 / steady if done_now else None,
                "wall_s": time.perf_counter() - t_start,
                "frames_this_run": done_now + (first_device is not None),
            },
            health=run_health(out / "quality.csv"),
        )
        writer.close()
    return writer.run


CALIBRATION_FILE = "calibration.json"
"""Where a run keeps its shape calibrations (``jaxhand.calibrate``): a list, each with the
position from which its shape holds (``from_position``; quality.csv's ``shape_version`` k is
the k-th), the shape and each parameter's deviation in mm, and the frames it was fitted to."""


class _Tracked(NamedTuple):
    """A frame already tracked, as the resume replays it to the shape calibration."""

    position: int
    centre: np.ndarray
    rotation: np.ndarray
    quality: dict


def _write_calibrations(out: Path, writer, tracker) -> int:
    """calibration.json and run.json's ``calibrated_shape`` after a new calibration; returns
    how many calibrations are written."""
    events = tracker.calibrator.events
    tmp = out / (CALIBRATION_FILE + ".tmp")
    tmp.write_text(json.dumps(events, indent=1) + "\n")
    tmp.replace(out / CALIBRATION_FILE)
    writer.update_run(calibrated_shape=events[-1]["shape"],
                      calibrated_std_mm=events[-1]["std_mm"])  # fmt: skip
    return len(events)


def run_health(quality_csv) -> dict:
    """How a run went, from its quality.csv: frames tracked, flagged low quality, without data
    (``no_data``), unreadable (skipped), flagged ``lost`` and ``reinitialised``
    (``jaxhand.recovery``), and ``lost_from``: the first frame flagged lost (in a file without
    that column: the first of :data:`LOST_RUN` consecutive low-quality frames), None if none."""
    path = Path(quality_csv)
    rows = []
    if path.exists():
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))

    def on(row, key):
        return (row.get(key) or "0") not in ("0", "")

    low = [on(r, "low_quality") for r in rows]
    lost_from, run_len, first = None, 0, None
    if rows and "lost" in rows[0]:
        lost_from = next((int(r["frame"]) for r in rows if on(r, "lost")), None)
    else:
        for r, bad in zip(rows, low, strict=True):
            run_len = run_len + 1 if bad else 0
            if run_len == 1:
                first = int(r["frame"])
            if run_len == LOST_RUN and lost_from is None:
                lost_from = first
    return {
        "frames": len(rows),
        "low_quality": int(sum(low)),
        "no_data": sum(on(r, "no_data") for r in rows),
        "unreadable": sum("unreadable" in (r.get("frame_flags") or "").split() for r in rows),
        "lost": sum(on(r, "lost") for r in rows),
        "reinitialised": sum(on(r, "reinitialised") for r in rows),
        "lost_from": lost_from,
    }


def health_line(health: dict) -> str:
    """One line of :func:`run_health`, as ``jaxhand track`` prints it at the end."""
    h = health
    frames = f"{h['frames']} frame{'s' if h['frames'] != 1 else ''}"
    parts = [f"{frames} tracked", f"{h['low_quality']} low quality"]
    parts.append(f"{h['no_data']} without data")
    if h.get("unreadable"):
        parts.append(f"{h['unreadable']} unreadable (skipped)")
    lost = h.get("lost_from")
    if lost is None:
        tail = "hand not lost"
    elif "lost" in h and h.get("lost"):
        tail = (f"hand lost from frame {lost}, {h['lost']} frames flagged lost, "
                f"{h['reinitialised']} re-initialisations")  # fmt: skip
    else:
        tail = f"hand probably lost from frame {lost} ({LOST_RUN}+ low-quality frames in a row)"
    return "health: " + ", ".join(parts) + "; " + tail


def read_run(out) -> dict:
    """A result folder's run.json; a ValueError saying what is wrong when there is none."""
    out = Path(out)
    if not out.is_dir():
        what = "is a file, not" if out.exists() else "no such folder: not"
        raise ValueError(f"{out}: {what} a result folder (jaxhand track REC --out {out})")
    path = out / "run.json"
    if not path.is_file():
        raise ValueError(f"{out}: no run.json: not a result folder written by jaxhand track")
    try:
        run = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not readable ({e})") from e
    if not isinstance(run, dict) or "shape" not in run:
        raise ValueError(f"{path}: not a run of jaxhand track (no hand shape)")
    return run


def read_shape(path) -> H.HandShape:
    """A subject's hand shape from a file: a ``run.json`` of ``jaxhand track`` (its
    ``calibrated_shape`` where the run calibrated one, else its ``shape``; and ``handedness``),
    a result folder holding one, or any JSON file with ``shape`` and ``handedness`` (lengths,
    radii, palm axes and attachments in mm, as ``run.json`` and ``jaxhand calibrate`` write
    them)."""
    path = Path(path).expanduser()
    if path.is_dir():
        data = read_run(path)
    else:
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"{path}: no such shape file (a run.json of jaxhand track, or "
                             "its folder)") from None  # fmt: skip
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: not JSON ({e.msg}, line {e.lineno})") from None
    keys = H.HandShape.FIELDS
    if isinstance(data, dict) and isinstance(data.get("calibrated_shape"), dict):
        data = {**data, "shape": data["calibrated_shape"]}  # the run's calibration, if any
    s = data.get("shape") if isinstance(data, dict) else None
    if not isinstance(s, dict) or any(k not in s for k in keys):
        raise ValueError(f"{path}: holds no hand shape (a 'shape' with {', '.join(keys)})")
    sizes = {"lengths": (16,), "radii": (16,), "palm_axes": (3,), "attachments": (5, 3)}
    for k, size in sizes.items():
        a = np.asarray(s[k], float)
        low = {"lengths": a <= 0, "palm_axes": a <= 0, "radii": a < 0}.get(k, False)
        if a.shape != size or not np.all(np.isfinite(a)) or np.any(low):
            raise ValueError(f"{path}: the shape's {k} must be {size} finite values in mm"
                             f"{'' if k == 'attachments' else ', none negative'}")  # fmt: skip
    if data.get("handedness", "right") not in ("left", "right"):
        raise ValueError(f"{path}: handedness must be 'left' or 'right'")
    return shape_from_run(data)


def shape_from_run(run: dict) -> H.HandShape:
    """The hand shape a run tracked with (``run.json``'s ``shape``)."""
    return H.HandShape.from_dict(run["shape"], run.get("handedness", "right"))


def render_results(
    out,
    recording=None,
    *,
    every: int = 1,
    view3d_every: int = 10,
    video: bool = False,
    progress: bool = True,
    intrinsics=None,
    overlays: bool = True,
    strip: int = 6,
    size: int = 400,
) -> dict:
    """Pictures of a result folder into ``out/render/``: ``overlay_<frame>.png``, the model
    over the frame cropped to the hand and scaled to ``size`` px tall, with a legend, for each
    ``every``-th frame (none without ``overlays``); ``overlay_strip.png``, ``strip`` evenly
    spaced frames' crops side by side; ``angles.png``, the finger joints' flexion (degrees)
    over time with lost frames shaded; ``outlier_share.png``, the share of hand points > 5 mm
    from the model per frame (Fig. 3.1); ``view3d_<frame>.png``, model and point cloud, of
    the ``every``-th frames those a multiple of ``view3d_every`` (0: none); with ``video`` an
    MP4 of the ``every``-th frames' overlays at one crop for all (needs the ``video`` extra).
    ``overlays=False, view3d_every=0`` reads only the strip's frames: cheap enough for a demo.
    The model is drawn on the colour image when it is registered to the depth, else on the
    depth picture (each picture says which).

    The recording is ``recording`` or the one run.json names, opened with the camera the run
    used (``intrinsics``, an Intrinsics or ``io.CameraSpec``, overrides it). Pictures of an
    earlier rendering are removed first. Returns the paths written: ``overlay`` and
    ``view3d`` lists, ``strip``, ``angles``, ``outlier_share`` and ``video`` (None when not
    written)."""
    from jaxhand import viz
    from jaxhand.camera import Intrinsics, depth_to_points
    from jaxhand.results import read_angles

    out = Path(out)
    run = read_run(out)
    if recording is None:
        recording = run.get("recording")
        if not recording or not Path(recording).exists():
            raise ValueError(
                f"{out}: its recording {recording} is not found from here: say where it is "
                "with --recording REC"
            )
    if intrinsics is None and isinstance(run.get("camera"), dict):
        intrinsics = Intrinsics.from_dict(run["camera"])
    rec = open_recording(recording, intrinsics=intrinsics, on_error=run.get("on_error", "raise"),
                         fps=run.get("fps", 30.0))  # fmt: skip
    shape = shape_from_run(run)
    for name in ("parts.npz", "keypoints.npy", "quality.csv"):
        if not (out / name).exists():
            raise ValueError(f"{out}: no {name}: the run wrote no frame (jaxhand track again)")
    try:
        import matplotlib  # noqa: F401 (the plots need it: say so before any work)
    except ImportError as e:
        raise ValueError("the plots need matplotlib: pip install 'jaxhand[viz]'") from e
    parts = np.load(out / "parts.npz")
    frames, centre, rotation = parts["frame"], parts["centre"], parts["rotation"]
    kp = np.load(out / "keypoints.npy")
    dest = out / "render"
    dest.mkdir(exist_ok=True)
    for old in [*dest.glob("overlay_*.png"), *dest.glob("view3d_*.png"), dest / "overlay.mp4",
                dest / "angles.png", dest / "outlier_share.png"]:  # fmt: skip
        old.unlink(missing_ok=True)
    name = _result_name(out)
    n = len(frames)
    every = max(1, int(every))
    overlay_at = set(range(0, n, every)) if overlays else set()
    video_at = set(range(0, n, every)) if video else set()
    view_at = {i for i in range(0, n, every) if view3d_every and i % view3d_every == 0}
    k = min(max(int(strip), 0), n)  # the strip's frames: K evenly spaced, first and last
    strip_at = set(np.unique(np.linspace(0, n - 1, k).round().astype(int)).tolist())
    written = {"overlay": [], "view3d": [], "strip": None, "angles": None,
               "outlier_share": None, "video": None}  # fmt: skip
    writer = None
    if video_at:
        try:
            import imageio.v2 as imageio
        except ImportError as e:
            raise ValueError(
                "MP4 output needs the video extra: pip install 'jaxhand[video]'"
            ) from e
        boxes = np.array([viz.hand_box(centre[i], rotation[i], shape, rec.intrinsics, kp[i])
                          for i in sorted(video_at)])  # fmt: skip
        video_box = (*boxes[:, :2].min(0), *boxes[:, 2:].max(0))  # one crop: a steady picture
        mp4 = dest / "overlay.mp4"
        writer = imageio.get_writer(mp4, fps=rec.fps or 30)
        written["video"] = str(mp4)
    panels, sources = [], set()
    todo = sorted(overlay_at | video_at | view_at | strip_at)
    bar = Progress(len(todo), label="rendering", enabled=progress)
    try:
        for j, i in enumerate(todo):
            frame = rec[rec.position_of(int(frames[i]))]
            draw = (frame, centre[i], rotation[i], shape, rec.intrinsics, kp[i])
            if i in overlay_at:
                path = dest / f"overlay_{int(frames[i]):06d}.png"
                viz.save_png(path, viz.frame_overlay(*draw, height=size))
                written["overlay"].append(str(path))
            if i in video_at:
                img = viz.frame_overlay(*draw, height=size, box=video_box)
                writer.append_data(_pad_to(img, 16))
            if i in strip_at:
                panels.append(viz.frame_overlay(*draw, height=size, legend=False,
                                                say_source=False))  # fmt: skip
                sources.add(viz.overlay_base(frame.color, frame.depth_mm)[1])
            if i in view_at:
                written["view3d"].append(str(_view3d(dest, frame, centre[i], rotation[i], shape,
                                                     rec.intrinsics, depth_to_points)))  # fmt: skip
            bar.update(j + 1)
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    if panels:
        on = sources.pop() if len(sources) == 1 else "colour or depth"
        title = f"{name}: {len(panels)} of {n} tracked frames, model on {on}"
        path = dest / "overlay_strip.png"
        viz.save_png(path, viz.overlay_strip(panels, title=title))
        written["strip"] = str(path)
    q = _read_quality(out / "quality.csv")
    plot = dest / "outlier_share.png"
    viz.plot_quality(q["frame"], q["outlier_share"], path=plot, title=name, lost=q["lost"])
    written["outlier_share"] = str(plot)
    if (out / "angles.csv").exists():
        a_frames, times, angles = read_angles(out)
        if len(a_frames):
            if not np.isfinite(times).all():
                times = a_frames / float(rec.fps or 30.0)
            lost = np.isin(a_frames, q["frame"][q["lost"]])
            plot = dest / "angles.png"
            viz.plot_angles(times, angles, lost=lost, path=plot, title=name)
            written["angles"] = str(plot)
    return written


def _read_quality(path: Path) -> dict:
    """The columns of a quality.csv the resume replays (a flag missing from an older file: 0)."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))

    def flag(key):
        return np.array([(r.get(key) or "0") != "0" for r in rows], bool)

    return {
        "frame": np.array([int(r["frame"]) for r in rows]),
        "outlier_share": np.array(
            [float(r["outlier_share"]) if r["outlier_share"] else np.nan for r in rows]
        ),
        "fit_score": np.array([float(r.get("fit_score") or "nan") for r in rows]),
        **{key: flag(key) for key in ("no_data", "reinitialised", "lost", "low_quality")},
    }


def _view3d(dest: Path, frame, centre, rotation, shape, intrinsics, depth_to_points) -> Path:
    from jaxhand import viz

    pts = depth_to_points(frame.depth_mm, intrinsics).reshape(-1, 3)
    near = np.linalg.norm(pts - centre[0], axis=-1) < 200.0
    path = dest / f"view3d_{frame.index:06d}.png"
    fig = viz.figure(path, figsize=(5, 5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    viz.plot_3d(ax, centre, rotation, shape, points=pts[near])
    ax.set_title(f"frame {frame.index}  {frame.timestamp:.2f} s")
    fig.savefig(path, dpi=100)
    return path


def _result_name(out: Path) -> str:
    """A result folder's name for titles: its last two path parts (``demo/result``)."""
    parts = Path(os.path.abspath(out)).parts
    return "/".join(parts[-2:]) if len(parts) > 2 else str(out)


def _pad_to(img: np.ndarray, multiple: int) -> np.ndarray:
    """``img`` padded at the bottom and right to a multiple of ``multiple`` px (video codecs)."""
    h, w = img.shape[:2]
    ph, pw = -h % multiple, -w % multiple
    return np.pad(img, ((0, ph), (0, pw), (0, 0))) if ph or pw else img
