"""Does the host segmentation's hand mask hold the hand? Fingertips in the mask, along the truth.

The refinement can only fit what the mask keeps: a fingertip cut off is pulled back by nothing.
This script segments every ``--every``-th frame along the truth, as ``Tracker.prepare`` sets the
segmenter up (skin trained on the first frames): the hand point each frame is the true palm
(``palm_from_keypoints``) and the hand axis the true wrist → middle-MCP direction (what the
tracker's predicted palm gives, ``arm_along_hand``). It counts the five fingertip keypoints
whose pixel (within 2 px) lies in the hand mask, and how often the arm fit's forearm runs more
than 90° from the hand (the fit took the hand for the forearm) or fails.

    .venv/bin/python benchmarks/hand_mask.py --suite dev --suite-out /tmp/suites
    .venv/bin/python benchmarks/hand_mask.py --suite dev --set hand_ball_mm=None \
        --set arm_along_hand=False                     # without the two rules of 2026-12-25

``--set FIELD=VALUE`` changes the default ``SegmentConfig`` (``SegmentConfig.replace``). Prints
one line per recording and writes ``OUT/hand_mask_SPLIT[_set].md``. Default OUT
``benchmarks/results/suites``.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from accuracy import ROOT, config_for
from accuracy import recording as own_recording

TIPS = (4, 8, 12, 16, 20)
WINDOW_PX = 2


def in_mask(mask, keypoints, intr) -> np.ndarray:
    """(21,) bool: whether each keypoint (21, 3) mm projects within ``WINDOW_PX`` of a mask
    pixel."""
    u = np.round(intr.fx * keypoints[:, 0] / keypoints[:, 2] + intr.cx).astype(int)
    v = np.round(intr.fy * keypoints[:, 1] / keypoints[:, 2] + intr.cy).astype(int)
    h, w = mask.shape
    out = np.zeros(len(keypoints), bool)
    for i, (uu, vv) in enumerate(zip(u, v, strict=True)):
        if 0 <= vv < h and 0 <= uu < w:
            out[i] = mask[max(vv - WINDOW_PX, 0) : vv + WINDOW_PX + 1,
                          max(uu - WINDOW_PX, 0) : uu + WINDOW_PX + 1].any()  # fmt: skip
    return out


def along_truth(rec, config, every: int):
    """Per sampled frame: (frame, fingertips in the mask, arm fit's forearm · hand axis (NaN:
    no fit), flags)."""
    from jaxhand.segment.hand_points import palm_from_keypoints
    from jaxhand.tracker import Tracker

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(config)
    tracker.prepare(rec)
    rows = []
    for k in range(0, len(rec), every):
        g = np.asarray(gt[k], float)
        axis = (g[9] - g[0]) / np.linalg.norm(g[9] - g[0])
        seg = tracker.segmenter.segment(rec[k], hand_point=palm_from_keypoints(g), hand_axis=axis)
        dot = float(seg.arm.lower_dir @ axis) if seg.arm.ok else np.nan
        tips = int(in_mask(seg.hand_mask, g, rec.intrinsics)[list(TIPS)].sum())
        rows.append((k, tips, dot, seg.flags))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", choices=("dev", "test"), help="the randomised worlds of a suite")
    ap.add_argument("--only", default=None, help="with --suite: these names or seeds")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--motions", default="reach", help="without --suite: our own recordings")
    ap.add_argument("--every", type=int, default=6, help="every n-th frame")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="a SegmentConfig field changed (repeatable)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    args = ap.parse_args(argv)
    from jaxhand.io import open_recording
    from jaxhand.segment import SegmentConfig

    if args.suite:
        import suites

        items = [(suites.name(w), suites.recording(args.suite_out, args.suite, w))
                 for w in suites.selected(args.suite, args.only)]  # fmt: skip
        split = args.suite
    else:
        out = ROOT / "benchmarks" / "results" / "accuracy"
        items = [(f"{m}_s0", own_recording(out, m, 0)) for m in args.motions.split(",")]
        split = "own"
    config = config_for("refine", 0, (20, 5, 81))
    changes = {k: ast.literal_eval(v) for k, v in (a.split("=", 1) for a in args.set)}
    config = dataclasses.replace(config, segment=SegmentConfig().replace(**changes))
    lines = ["| recording | frames | fingertips in the mask (of 5) | frames with < 4 | arm fit "
             "against the hand | no arm fit |", "|---|---|---|---|---|---|"]  # fmt: skip
    all_tips = []
    for name, path in items:
        t0 = time.perf_counter()
        rows = along_truth(open_recording(path), config, args.every)
        tips = np.array([r[1] for r in rows])
        dots = np.array([r[2] for r in rows])
        all_tips.append(tips)
        against, none = int(np.sum(dots < 0)), int(np.sum(np.isnan(dots)))
        lines.append(f"| {name} | {len(rows)} | {tips.mean():.1f} | {int(np.sum(tips < 4))} | "
                     f"{against} | {none} |")  # fmt: skip
        print(f"{name}: {len(rows)} frames, fingertips in the mask {tips.mean():.1f} of 5, "
              f"{int(np.sum(tips < 4))} frames with fewer than 4; arm fit against the hand in "
              f"{against}, none in {none} ({time.perf_counter() - t0:.0f} s)",
              flush=True)  # fmt: skip
    tips = np.concatenate(all_tips)
    total = (f"{len(tips)} frames: fingertips in the mask {tips.mean():.2f} of 5, "
             f"{int(np.sum(tips < 4))} frames with fewer than 4.")  # fmt: skip
    print(total)
    args.out.mkdir(parents=True, exist_ok=True)
    tag = "_set" if changes else ""
    path = args.out / f"hand_mask_{split}{tag}.md"
    note = (f"`benchmarks/hand_mask.py --every {args.every}`: the true palm as hand point and the "
            "true palm axis as hand axis; a fingertip is in the mask when its pixel lies within "
            f"{WINDOW_PX} px of a mask pixel. The arm fit counts as against the hand when its "
            "forearm runs more than 90° from the hand axis (then not trusted, by "
            "default).")  # fmt: skip
    body = "\n".join(lines)
    title = f"the default segmentation{' with ' + ', '.join(args.set) if changes else ''}"
    path.write_text(f"# Fingertips in the hand mask along the truth, `{split}`, {title}\n\n"
                    f"{total}\n\n{body}\n\n{note}\n")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
