"""Batch runs: track a recording into a result folder, with progress, timings and resume.

This is what ``jaxhand track`` and ``jaxhand demo`` do; it is a function so that notebooks and
scripts can call it too. The result folder layout is :mod:`jaxhand.results`'.
"""

from __future__ import annotations

import csv
import platform
import sys
import time
from pathlib import Path

import numpy as np

from jaxhand import hand as H
from jaxhand.io import open_recording
from jaxhand.results import ResultWriter
from jaxhand.tracker import QUALITY_COLUMNS, HandState, Tracker, TrackerConfig, palm_velocity

__all__ = ["Progress", "render_results", "shape_from_run", "track_recording"]


class Progress:
    """A one-line progress bar on a stream: frames done, frames per second, time left."""

    def __init__(self, total: int, *, stream=None, label: str = "tracking", enabled=True):
        self.total, self.label = int(total), label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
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
            rate = (done - self.done0) / dt if dt > 0 else float("nan")
        left = (self.total - done) / rate if rate and rate == rate and rate > 0 else float("nan")
        width = 30
        fill = int(width * done / max(self.total, 1))
        bar = "#" * fill + "-" * (width - fill)
        eta = "?" if left != left else f"{int(left) // 60}:{int(left) % 60:02d}"
        fps = "?" if rate != rate else f"{rate:.2f}"
        self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total}  {fps} frames/s  "
                          f"{eta} left  {note}   ")  # fmt: skip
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


def track_recording(
    recording,
    out,
    *,
    config: TrackerConfig | None = None,
    resume: bool = False,
    stop: int | None = None,
    progress: bool = True,
) -> dict:
    """Track ``recording`` (a path or an open ``Recording``) into the folder ``out``.

    Results are written as frames finish; with ``resume`` a folder left by an interrupted run is
    continued after its last frame (the host segmentation of the frames already done is replayed
    so that its state, and hence every later frame, is exactly as in an uninterrupted run).
    Returns the run summary also written to ``run.json``. A recording that cannot be read stops
    the run with a clear error, keeping every result written so far.
    """
    rec = open_recording(recording) if isinstance(recording, str | Path) else recording
    config = TrackerConfig() if config is None else config
    n = len(rec) if stop is None else min(int(stop), len(rec))
    tracker = Tracker(config)
    run_info = {
        "recording": str(rec.path),
        "format": rec.format,
        "intrinsics": rec.intrinsics.to_dict(),
        "config": config.to_dict(),
        "versions": _versions(),
    }
    t_start = time.perf_counter()
    state = tracker.prepare(rec)
    t_prepared = time.perf_counter()
    writer = ResultWriter(out, n, quality_columns=QUALITY_COLUMNS, run=run_info, resume=resume)
    writer.update_run(shape={k: np.asarray(getattr(tracker.shape, k)).tolist()
                             for k in ("lengths", "radii", "palm_axes", "attachments")},
                      handedness=tracker.shape.handedness)  # fmt: skip
    start = writer.done
    if start > 0:  # resume: replay the host segmentation, restart from the last pose written
        centres = np.load(Path(out) / ".parts_centre.npy", mmap_mode="r")
        rotations = np.load(Path(out) / ".parts_rotation.npy", mmap_mode="r")
        palm = [np.asarray(state.parts.centre[0], np.float32)]  # palm before each position
        palm += [np.asarray(centres[i, 0], np.float32) for i in range(start)]
        no_data = _read_quality(Path(out) / "quality.csv")["no_data"]
        velocity = [np.zeros(3, np.float32)] + [
            palm_velocity(palm[i], palm[i - 1], bool(no_data[i - 1])) for i in range(1, start + 1)
        ]
        previous = state.parts  # the pose each frame was tracked from
        for position in range(start):  # the start pose each frame had (tracker.step): the
            move = np.float32(config.prediction) * velocity[position]  # previous one, predicted
            start_pose = H.PartPoses(np.asarray(previous.centre) + move, previous.rotation)
            tracker.replay_segmentation(rec[position], start_pose.centre[0], start_pose)
            previous = H.PartPoses(np.asarray(centres[position]), np.asarray(rotations[position]))
        centre, rotation = writer.last_parts()
        state = HandState.from_parts(H.PartPoses(centre, rotation), tracker.shape,
                                     velocity=velocity[start])  # fmt: skip
    bar = Progress(n, enabled=progress)
    bar.update(start)
    host = device = 0.0
    done_now = 0
    first_device = None
    try:
        for result in tracker.track(rec, state=state, start=start, stop=n):
            writer.write(result.position, result.frame, result.time, centre=result.centre,
                         rotation=result.rotation, keypoints=result.keypoints,
                         angles=result.angles, arm=result.arm, quality=result.quality,
                         ball=result.ball, ball_seen=result.ball_seen)  # fmt: skip
            if first_device is None:
                first_device = result.quality["device_ms"]  # includes compilation
            else:
                host += result.quality["host_ms"]
                device += result.quality["device_ms"]
                done_now += 1
            note = " ".join(result.flags)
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
            }
        )
        writer.close()
    return writer.run


def shape_from_run(run: dict) -> H.HandShape:
    """The hand shape a run tracked with (``run.json``'s ``shape``)."""
    import jax.numpy as jnp

    s = run["shape"]
    return H.HandShape(
        lengths=jnp.asarray(s["lengths"], jnp.float32),
        radii=jnp.asarray(s["radii"], jnp.float32),
        palm_axes=jnp.asarray(s["palm_axes"], jnp.float32),
        attachments=jnp.asarray(s["attachments"], jnp.float32),
        handedness=run.get("handedness", "right"),
    )


def render_results(
    out,
    recording=None,
    *,
    every: int = 1,
    view3d_every: int = 10,
    video: bool = False,
    progress: bool = True,
) -> dict:
    """Pictures of a result folder into ``out/render/``: the model over the colour image (or
    the depth picture) of each ``every``-th frame, a 3D view of model and point cloud every
    ``view3d_every`` frames, the outlier share over the frames (Fig. 3.1), and with ``video`` an
    MP4 of the overlays (needs the ``video`` extra). Returns the paths written."""
    import json

    from jaxhand import viz
    from jaxhand.camera import depth_to_points

    out = Path(out)
    run = json.loads((out / "run.json").read_text())
    rec = open_recording(recording or run["recording"])
    shape = shape_from_run(run)
    parts = np.load(out / "parts.npz")
    frames, centre, rotation = parts["frame"], parts["centre"], parts["rotation"]
    kp = np.load(out / "keypoints.npy")
    dest = out / "render"
    dest.mkdir(exist_ok=True)
    written = {"overlay": [], "view3d": []}
    positions = range(0, len(frames), max(1, every))
    bar = Progress(len(positions), label="rendering", enabled=progress)
    for j, i in enumerate(positions):
        frame = rec[rec.position_of(int(frames[i]))]
        base = frame.color if frame.color is not None else frame.depth_mm
        img = viz.draw_hand(base, centre[i], rotation[i], shape, rec.intrinsics, keypoints=kp[i])
        path = dest / f"overlay_{int(frames[i]):06d}.png"
        viz.save_png(path, img)
        written["overlay"].append(str(path))
        if view3d_every and i % view3d_every == 0:
            written["view3d"].append(str(_view3d(dest, frame, centre[i], rotation[i], shape,
                                                 rec.intrinsics, depth_to_points)))  # fmt: skip
        bar.update(j + 1)
    bar.close()
    q = _read_quality(out / "quality.csv")
    plot = dest / "outlier_share.png"
    viz.plot_quality(q["frame"], q["outlier_share"], path=plot, title=f"{rec.path.name}")
    written["outlier_share"] = str(plot)
    if video:
        try:
            import imageio.v2 as imageio
        except ImportError as e:
            raise ValueError(
                "MP4 output needs the video extra: pip install 'jaxhand[video]'"
            ) from e
        mp4 = dest / "overlay.mp4"
        with imageio.get_writer(mp4, fps=30) as w:
            for p in written["overlay"]:
                w.append_data(imageio.imread(p))
        written["video"] = str(mp4)
    return written


def _read_quality(path: Path) -> dict:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {
        "frame": np.array([int(r["frame"]) for r in rows]),
        "outlier_share": np.array(
            [float(r["outlier_share"]) if r["outlier_share"] else np.nan for r in rows]
        ),
        "no_data": np.array([r["no_data"] not in ("", "0") for r in rows], bool),
    }


def _view3d(dest: Path, frame, centre, rotation, shape, intrinsics, depth_to_points) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxhand import viz

    pts = depth_to_points(frame.depth_mm, intrinsics).reshape(-1, 3)
    near = np.linalg.norm(pts - centre[0], axis=-1) < 200.0
    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(projection="3d")
    viz.plot_3d(ax, centre, rotation, shape, points=pts[near])
    ax.set_title(f"frame {frame.index}")
    path = dest / f"view3d_{frame.index:06d}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
