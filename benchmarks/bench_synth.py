"""Benchmark of the synthetic-recording generator, and the README picture.

    .venv/bin/python benchmarks/bench_synth.py [--frames 20] [--motion abduction]
    .venv/bin/python benchmarks/bench_synth.py --picture docs/synth_frame.png
    .venv/bin/python benchmarks/bench_synth.py --model-floor --frames 8

``--model-floor`` fits the tracker's model (``fit.fit_keypoints``) to the ground-truth
keypoints of each frame and reports the outlier share (Fig. 3.1) of the synthetic hand's
points against it: the share a tracker with perfect keypoints would still see, because the
synthetic hand is a sphere-mesh and not the tracker's cylinders.

Prints the median wall time per 640×480 frame of each stage (render: sphere-mesh sampling and
splatting over the precomputed still backdrop; sensor: Kinect v1 model and colour; write: the
PNGs of depth, colour and both masks) and of the whole frame. One process, one core in use.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from jaxhand.synth import KinectV1, make_scene, motions, scene, subject_motion_params


def picture(path: Path, motion: str = "abduction", seed: int = 0, phase: float = 1 / 16) -> None:
    """Depth (no data in blue, as the thesis's Fig. 2.1) beside colour, with the hand mask."""
    sc, _ = make_scene(seed)
    p = subject_motion_params(sc, seed)
    mf = motions.MOTIONS[motion](phase, p)
    r = scene.render(sc, mf.wrist, mf.palm_rotation, mf.angles, mf.ball)
    rng = np.random.default_rng(0)
    k = KinectV1()
    depth, _ = k.measure(r.depth, sc.camera.intrinsics.fx, rng)
    color = k.colour(r.rgb, rng)
    d = np.clip((depth - 700.0) / 2800.0, 0, 1)
    grey = (255 * (1 - d) ** 1.2).astype(np.uint8)
    vis = np.dstack([grey] * 3)
    vis[depth == 0] = (40, 60, 200)  # RGB blue: no measurement
    hand = r.hand_pixels(sc.camera.intrinsics) & (depth > 0)
    over = color.copy()
    over[hand] = (0.5 * over[hand] + [0, 110, 0]).astype(np.uint8)
    img = np.hstack([vis, over])
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    print(f"wrote {path}")


def bench(motion: str, frames: int, seed: int) -> None:
    from jaxhand.synth import _write_mask
    from jaxhand.synth.scene import backdrop

    sc, _ = make_scene(seed)
    p = subject_motion_params(sc, seed)
    mfs = motions.motion_frames(motion, frames, p)
    k = KinectV1()
    t0 = time.perf_counter()
    still = backdrop(sc)
    t_still = time.perf_counter() - t0
    times = {"render": [], "sensor": [], "write": [], "frame": []}
    with tempfile.TemporaryDirectory() as tmp:
        from jaxhand.io import RecordingWriter

        with RecordingWriter(Path(tmp) / "r", sc.camera.intrinsics) as w:
            for i, mf in enumerate(mfs):
                rng = np.random.default_rng([seed, 3, i])
                a = time.perf_counter()
                r = scene.render(sc, mf.wrist, mf.palm_rotation, mf.angles, mf.ball, still=still,
                                 ball_held=mf.ball_held)  # fmt: skip
                b = time.perf_counter()
                depth, _ = k.measure(r.depth, sc.camera.intrinsics.fx, rng)
                color = k.colour(r.rgb, rng)
                hand = r.hand_pixels(sc.camera.intrinsics) & (depth > 0)
                c = time.perf_counter()
                w.write(depth, color)
                _write_mask(Path(tmp) / f"h{i}.png", hand)
                _write_mask(Path(tmp) / f"a{i}.png", r.arm_pixels() & (depth > 0))
                d = time.perf_counter()
                for name, dt in (("render", b - a), ("sensor", c - b), ("write", d - c),
                                 ("frame", d - a)):  # fmt: skip
                    times[name].append(dt)
    print(f"motion {motion}, {frames} frames of 640x480, seed {seed}")
    print(f"  backdrop (once per recording): {t_still * 1e3:7.1f} ms")
    for name, ts in times.items():
        print(f"  {name:<8} median {np.median(ts) * 1e3:7.1f} ms   max {np.max(ts) * 1e3:7.1f} ms")


def model_floor(motion: str, frames: int, seed: int) -> None:
    from jaxhand import evaluate, fit
    from jaxhand import hand as H
    from jaxhand.synth import make_recording

    with tempfile.TemporaryDirectory() as tmp:
        rec = make_recording(motion, Path(tmp) / "rec", frames=frames, seed=seed)
        gt = np.load(rec / "groundtruth" / "keypoints.npy")
        res = Path(tmp) / "res"
        res.mkdir()
        kps, centre, rotation = [], [], []
        for k in gt:
            r = fit.fit_keypoints(k)
            parts = H.forward(r.pose, r.shape)
            kps.append(np.asarray(r.keypoints))
            centre.append(np.asarray(parts.centre))
            rotation.append(np.asarray(parts.rotation))
        np.save(res / "keypoints.npy", np.array(kps))
        sh = r.shape
        shape = {n: np.asarray(getattr(sh, n)) for n in ("lengths", "radii", "palm_axes")}
        shape["attachments"] = np.asarray(sh.attachments)
        np.savez(res / "parts.npz", centre=np.array(centre), rotation=np.array(rotation), **shape)
        rep = evaluate.evaluate_dirs(res, rec)
    o = np.array([x for x in rep["outlier_share"]["per_frame"] if x is not None])
    print(f"motion {motion}, {frames} frames, seed {seed}: tracker model fitted to the truth")
    print(f"  keypoint error of the fit: mean {rep['keypoint_error_mm']['mean']:.2f} mm")
    print(f"  outlier share (> 5 mm): mean {o.mean():.3f}, min {o.min():.3f}, max {o.max():.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motion", default="abduction", choices=sorted(motions.MOTIONS))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--picture", type=Path, default=None, help="write the picture here instead")
    ap.add_argument("--model-floor", action="store_true", help="outlier share of a perfect fit")
    args = ap.parse_args()
    if args.picture is not None:
        picture(args.picture)
    elif args.model_floor:
        model_floor(args.motion, args.frames, args.seed)
    else:
        bench(args.motion, args.frames, args.seed)


if __name__ == "__main__":
    main()
