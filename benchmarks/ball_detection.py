"""How often the host segmentation finds the reaching task's ball, in worlds with and without one.

A ball found where there is none is not harmless: once two fingertips lie near its surface the
hand "holds" it (``segment.ball.BallMemory``) and the refinement's contact term pulls every
hidden digit onto it (``refine.contact``). This script segments every frame along the truth
(the hand point each frame is the true palm, ``palm_from_keypoints`` of the ground truth), as
``Tracker.prepare`` sets the segmenter up (skin trained on the first frames), and counts the
frames whose ``SegmentResult.ball`` is set. Only the ``reach`` and ``precision_grasp`` motions
have a ball (radius 22 mm in every world); in every other recording each detection is false.

    .venv/bin/python benchmarks/ball_detection.py --suite dev --suite-out /tmp/suites
    .venv/bin/python benchmarks/ball_detection.py --motions reach,abduction

Prints one line per recording (frames, frames with a ball, their radii) and the totals, and
writes ``OUT/ball_detection_SPLIT.md``. Default OUT ``benchmarks/results/suites``.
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


def count(rec, config) -> tuple[int, list[float]]:
    """(frames, the radii of the balls found, mm) segmenting ``rec`` along its truth."""
    from jaxhand.segment.hand_points import palm_from_keypoints
    from jaxhand.tracker import Tracker

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(config)
    tracker.prepare(rec)
    radii = []
    for k in range(len(rec)):
        seg = tracker.segmenter.segment(rec[k], hand_point=palm_from_keypoints(gt[k]))
        if seg.ball is not None:
            radii.append(float(seg.ball[3]))
    return len(rec), radii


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

        items = [(suites.name(w), w.motion, suites.recording(args.suite_out, args.suite, w))
                 for w in suites.selected(args.suite, args.only)]  # fmt: skip
        split = args.suite
    else:
        out = ROOT / "benchmarks" / "results" / "accuracy"
        items = [(f"{m}_s0", m, own_recording(out, m, 0)) for m in args.motions.split(",")]
        split = "own"
    config = config_for("refine", 0, (20, 5, 81))
    lines = ["| recording | has a ball | frames | frames with a ball found | radii (mm) |",
             "|---|---|---|---|---|"]  # fmt: skip
    false = true = frames_without = frames_with = 0
    for name, motion, path in items:
        t0 = time.perf_counter()
        n, radii = count(open_recording(path), config)
        has = motion in BALL_MOTIONS
        if has:
            true, frames_with = true + len(radii), frames_with + n
        else:
            false, frames_without = false + len(radii), frames_without + n
        spread = (f"{np.min(radii):.0f}–{np.median(radii):.0f}–{np.max(radii):.0f}"
                  if radii else "–")  # fmt: skip
        lines.append(f"| {name} | {'yes' if has else 'no'} | {n} | {len(radii)} | {spread} |")
        print(f"{name}: {len(radii)} of {n} frames with a ball (radii min–median–max {spread})"
              f" ({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    total = (f"Without a ball: a ball found in {false} of {frames_without} frames (all false). "
             f"With one: found in {true} of {frames_with} frames.")  # fmt: skip
    print(total)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"ball_detection_{split}.md"
    note = ("`benchmarks/ball_detection.py`: every frame segmented with the true palm as hand "
            f"point; only {', '.join(BALL_MOTIONS)} have a ball (radius 22 mm).")  # fmt: skip
    body = "\n".join(lines)
    path.write_text(f"# Balls found along the truth, `{split}`\n\n{total}\n\n{body}\n\n{note}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
