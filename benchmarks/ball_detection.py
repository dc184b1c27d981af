"""How often the host segmentation finds the reaching task's ball, in worlds with and without one.

A ball found where there is none is not harmless: once two fingertips lie near its surface the
hand "holds" it (``segment.ball.BallMemory``) and the refinement's contact term pulls every
hidden digit onto it (``refine.contact``). This script segments every frame along the truth
(the hand point each frame is the true palm, ``palm_from_keypoints`` of the ground truth), as
``Tracker.prepare`` sets the segmenter up (skin trained on the first frames), and counts the
frames whose ``SegmentResult.ball`` is set. Only the ``reach`` and ``precision_grasp`` motions
have a ball (radius 22 mm in every world); in every other recording each detection is false.
Where there is one, its true place each frame comes from the generator (the motion's frames, as
the recording was made, in the camera frame), and a detection is right when its centre lies
within ``RIGHT_MM`` of it and its radius within ``RIGHT_MM`` of 22 mm.

    .venv/bin/python benchmarks/ball_detection.py --suite dev --suite-out /tmp/suites
    .venv/bin/python benchmarks/ball_detection.py --motions reach,abduction

Prints one line per recording (frames, balls found, how many of them right, their radii) and
the totals, and writes ``OUT/ball_detection_SPLIT.md``. Default OUT ``benchmarks/results/suites``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from accuracy import ROOT, config_for
from accuracy import recording as own_recording

BALL_MOTIONS = ("reach", "precision_grasp")
RIGHT_MM = 10.0


def true_balls(motion: str, n: int, *, world=None, seed: int = 0) -> np.ndarray:
    """(n, 4) the generator's ball each frame (camera frame, mm; NaN where none), for a suite
    ``world`` or our own recording of ``seed``, made as ``make_world_recording`` and
    ``make_recording`` make them (a held ball moved with a wrist pulled into reach is not
    followed: the hand stays within reach in these motions)."""
    from jaxhand.synth import make_scene, motions, subject_motion_params
    from jaxhand.synth.placement import on_table

    sc = world.scene() if world is not None else make_scene(seed)[0]
    params = subject_motion_params(sc, world.seed if world is not None else seed)
    frames = world.frames if world is not None else n
    mfs = on_table(sc, motions.motion_frames(motion, frames, params))[:n]
    out = np.full((n, 4), np.nan)
    for i, mf in enumerate(mfs):
        if mf.ball is not None and np.all(np.isfinite(mf.ball)):
            out[i] = [*sc.camera.to_camera(mf.ball), sc.ball_radius_mm]
    return out


def count(rec, config) -> list:
    """The ball found in each frame of ``rec`` ((4,) or None), segmenting it along its truth."""
    from jaxhand.segment.hand_points import palm_from_keypoints
    from jaxhand.tracker import Tracker

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(config)
    tracker.prepare(rec)
    found = []
    for k in range(len(rec)):
        seg = tracker.segmenter.segment(rec[k], hand_point=palm_from_keypoints(gt[k]))
        found.append(None if seg.ball is None else np.asarray(seg.ball, float))
    return found


def right(found, truth) -> bool:
    """Whether a detection ``found`` (4,) is the true ball ``truth`` (4,; NaN: none)."""
    return bool(np.all(np.isfinite(truth)) and np.linalg.norm(found[:3] - truth[:3]) <= RIGHT_MM
                and abs(found[3] - truth[3]) <= RIGHT_MM)  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", choices=("dev", "test"), help="the randomised worlds of a suite")
    ap.add_argument("--only", default=None, help="with --suite: these names or seeds")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--motions", default="reach", help="without --suite: our own recordings")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    args = ap.parse_args(argv)
    from jaxhand.io import open_recording

    if args.suite:
        import suites

        items = [(suites.name(w), w.motion, suites.recording(args.suite_out, args.suite, w), w)
                 for w in suites.selected(args.suite, args.only)]  # fmt: skip
        split = args.suite
    else:
        out = ROOT / "benchmarks" / "results" / "accuracy"
        items = [(f"{m}_s0", m, own_recording(out, m, 0), None) for m in args.motions.split(",")]
        split = "own"
    config = config_for("refine", 0, (20, 5, 81))
    lines = ["| recording | has a ball | frames | a ball found | of them right | frames with "
             "the ball | radii found (mm) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    tot = dict(frames_without=0, false=0, frames_with=0, ball_frames=0, found=0, right=0)
    for name, motion, path, world in items:
        t0 = time.perf_counter()
        found = count(open_recording(path), config)
        n = len(found)
        has = motion in BALL_MOTIONS
        truth = true_balls(motion, n, world=world) if has else np.full((n, 4), np.nan)
        hits = [f for f in found if f is not None]
        ok = sum(right(f, t) for f, t in zip(found, truth, strict=True) if f is not None)
        with_ball = int(np.all(np.isfinite(truth), axis=1).sum())
        if has:
            tot["frames_with"] += n
            tot["ball_frames"] += with_ball
            tot["found"] += len(hits)
            tot["right"] += ok
        else:
            tot["frames_without"] += n
            tot["false"] += len(hits)
        radii = [f[3] for f in hits]
        spread = (f"{np.min(radii):.0f}–{np.median(radii):.0f}–{np.max(radii):.0f}"
                  if radii else "–")  # fmt: skip
        lines.append(f"| {name} | {'yes' if has else 'no'} | {n} | {len(hits)} | {ok} | "
                     f"{with_ball} | {spread} |")  # fmt: skip
        print(f"{name}: a ball found in {len(hits)} of {n} frames, {ok} right (the ball in "
              f"{with_ball}; radii min–median–max {spread}) ({time.perf_counter() - t0:.0f} s)",
              flush=True)  # fmt: skip
    total = (f"Without a ball: a ball found in {tot['false']} of {tot['frames_without']} frames "
             f"(all false). With one: found in {tot['found']} of {tot['frames_with']} frames "
             f"({tot['ball_frames']} with the ball in the scene), {tot['right']} of them right "
             f"(within {RIGHT_MM:.0f} mm of the true ball).")  # fmt: skip
    print(total)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"ball_detection_{split}.md"
    note = ("`benchmarks/ball_detection.py`: every frame segmented with the true palm as hand "
            f"point; only {', '.join(BALL_MOTIONS)} have a ball (radius 22 mm). Right: centre "
            f"and radius within {RIGHT_MM:.0f} mm of the generator's ball. The ball in the "
            "scene is not the ball in view: the hand hides it while it holds it.")  # fmt: skip
    body = "\n".join(lines)
    path.write_text(f"# Balls found along the truth, `{split}`\n\n{total}\n\n{body}\n\n{note}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
