"""Every frame's whole step from the ground truth: where does the tracker's step itself go wrong?

A free run is chaotic (``benchmarks/accuracy.py``): one wrong frame sends it elsewhere and the
rest of the run measures the recovery, not the step. Here every frame k is tracked from the
truth of frame k − 1 instead of from the tracker's own last pose — the tracker's model fitted to
the ground-truth keypoints of frame k − 1 (``fit.fit_keypoints``, the tracker's calibrated
shape), the palm's velocity from the truth of frames k − 2 and k − 1 (``--predict``) — through
the tracker's own ``Tracker.step``: host segmentation (its memory of table, arm and ball carried
along the truth), max-sum, collision correction and, with ``--config refine``, the refinement.
Each frame is graded (docs/design.md) against frame k's truth; a frame that fails here fails the
step even from the best start, so its cause lies in the objective or the data, not in the run's
history (our ``reach``: one step from the truth flings a just-hidden thumb 48–56 mm, frames
94–95, pulled by ball pixels labelled skin).

    .venv/bin/python benchmarks/from_truth.py                        # five recordings, refine
    .venv/bin/python benchmarks/from_truth.py --motions reach --frames 88:160
    .venv/bin/python benchmarks/from_truth.py --config thesis        # max-sum alone
    .venv/bin/python benchmarks/from_truth.py --suite dev            # the randomised worlds

Recordings as ``benchmarks/accuracy.py`` (``OUT/recordings``, made if absent). Writes
``OUT/from_truth_CONFIG/MOTION_sS.csv`` (per frame: grade, mean and worst keypoint error, the
fingertips' errors, the segmentation's flags) and ``OUT/from_truth_CONFIG.md`` (the grades'
shares per recording and the frames graded BAD). Default OUT ``benchmarks/results/accuracy``.
With ``--suite``, each world's keypoints are kept in ``OUT/from_truth_suite_SUITE_CONFIG/``
as it finishes, and a rerun (or a chunk run beside it, ``--only``) skips the worlds kept.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from accuracy import (
    MOTIONS,
    ROOT,
    add_refine_option,
    config_for,
    config_tag,
    parsed_refine,
    recording,
)


def from_truth(rec, config, first: int = 1, stop: int | None = None):
    """Track frames ``first`` ≤ k < ``stop`` of ``rec`` (an open recording with ground truth),
    each from the truth of frame k − 1 (module doc); the frames before ``first`` run free
    (frame 0 starts from ``init.json``). Returns (positions, keypoints (n, 21, 3), flags)."""
    import jax.numpy as jnp

    from jaxhand import fit
    from jaxhand.tracker import HandState, Tracker

    gt = rec.groundtruth_keypoints()
    if gt is None:
        raise ValueError(f"{rec.path}: no groundtruth/keypoints.npy")
    n = len(rec) if stop is None else min(stop, len(rec))
    if not 1 <= first < n:
        raise ValueError(f"first frame {first} must lie in [1, {n})")
    tracker = Tracker(config)
    state = tracker.prepare(rec)
    cache = {}

    def truth(k):  # the model fitted to frame k's truth, with the tracker's shape
        if k not in cache:
            kp = np.asarray(gt[k], np.float32)
            pose = fit.fit_keypoints(kp, tracker.shape, limits=tracker.limits, fit_shape=False)
            cache[k] = HandState.from_pose(pose.pose, tracker.shape)
        return cache[k]

    positions, kps, flags = [], [], []
    for k in range(n):
        if k >= first:
            prev = truth(k - 1)
            v = prev.parts.centre[0] - truth(k - 2).parts.centre[0] if k >= 2 else jnp.zeros(3)
            state = HandState(prev.parts, prev.angles, jnp.asarray(v, jnp.float32))
        state, result = tracker.step(state, rec[k], position=k)
        if k >= first:
            positions.append(k)
            kps.append(result.keypoints)
            flags.append(result.quality["segment_flags"])
    return np.array(positions), np.array(kps), flags


def run_suite(args, hyp, refine: dict) -> int:
    """Every world of ``args.suite`` one step from the truth (``--only`` a chunk of it), scored
    by ``suite_report`` like the free runs of ``accuracy.py --suite``."""
    import suite_report
    import suites

    from jaxhand.evaluate import summarize
    from jaxhand.io import open_recording

    tag = f"from_truth_suite_{args.suite}_" + config_tag(args, hyp)
    keep = args.out / tag  # each world's keypoints as it finishes: a rerun skips it
    keep.mkdir(parents=True, exist_ok=True)
    rows = []
    for world in suites.selected(args.suite, args.only):
        name = suites.name(world)
        rec = open_recording(suites.recording(args.suite_out, args.suite, world))
        t0 = time.perf_counter()
        done = keep / f"{name}.npz"
        if done.exists():
            with np.load(done) as z:
                pos, kp, wall = z["positions"], z["keypoints"], None
        else:
            pos, kp, _ = from_truth(rec, config_for(args.config, 0, hyp, refine=refine), 1, None)
            wall = time.perf_counter() - t0
            np.savez(keep / f"{name}.tmp.npz", positions=pos, keypoints=kp)
            (keep / f"{name}.tmp.npz").replace(done)
        report = summarize(kp, rec.groundtruth_keypoints()[pos])
        rows.append(suite_report.row(world, report, run=name, wall_s=wall))
        r = rows[-1]
        took = "done before" if wall is None else f"{wall:.0f} s"
        print(f"{name}: {r['mean_mm']:.1f} mm, GOOD {100 * r['good']:.0f} %, BAD "
              f"{100 * r['bad']:.0f} % ({took})", flush=True)  # fmt: skip
    stem = tag + ("_part" if args.only else "")
    suite_report.write(args.out, stem, args.suite, args.config + " from the truth", rows)
    print((args.out / f"{stem}.md").read_text())
    return 0


def main(argv=None) -> int:
    import suites

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "accuracy")
    ap.add_argument("--config", default="refine", choices=("refine", "thesis"))
    add_refine_option(ap)
    ap.add_argument("--motions", default=",".join(MOTIONS))
    ap.add_argument("--subject", type=int, default=0)
    ap.add_argument("--frames", default=None, metavar="A:B", help="frames A..B-1 from the truth")
    ap.add_argument("--hypotheses", default="20,5,81", help="D,T,P (default: the thesis's)")
    ap.add_argument("--suite", choices=tuple(suites.SEEDS), help="the randomised worlds of a suite")
    ap.add_argument("--only", default=None, help="with --suite: these names or seeds (a chunk)")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    args = ap.parse_args(argv)
    refine = parsed_refine(ap, args)

    from jaxhand import evaluate as E
    from jaxhand import hand as H
    from jaxhand.io import open_recording

    hyp = tuple(int(x) for x in args.hypotheses.split(","))
    if args.suite:
        return run_suite(args, hyp, refine)
    first, stop = 1, None
    if args.frames:
        a, b = args.frames.split(":")
        first, stop = max(1, int(a)), int(b)
    tag = "from_truth_" + config_tag(args, hyp)
    (args.out / tag).mkdir(parents=True, exist_ok=True)
    lines = [
        "| recording | frames | mean mm | GOOD | OK | BAD | BAD frames |",
        "|---|---|---|---|---|---|---|",
    ]
    for motion in [m for m in args.motions.split(",") if m]:
        if motion not in MOTIONS:
            ap.error(f"unknown motion {motion!r}; motions are {', '.join(MOTIONS)}")
        rec = open_recording(recording(args.out, motion, args.subject))
        t0 = time.perf_counter()
        pos, kp, flags = from_truth(
            rec, config_for(args.config, 0, hyp, refine=refine), first, stop
        )
        gt = rec.groundtruth_keypoints()[pos]
        grades = E.grade_frames(kp, gt)
        err = E.keypoint_errors(kp, gt)
        with open(args.out / tag / f"{motion}_s{args.subject}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frame", "grade", "mean_mm", "worst_mm", "worst_keypoint",
                        *[f"{f}_tip_mm" for f in E.FINGER_NAMES], "segment_flags"])  # fmt: skip
            for j, k in enumerate(pos):
                tips = err[j, H.TIP_KEYPOINTS]
                w.writerow([k, grades[j], f"{err[j].mean():.2f}", f"{err[j].max():.2f}",
                            H.KEYPOINT_NAMES[int(err[j].argmax())],
                            *[f"{x:.2f}" for x in tips], flags[j]])  # fmt: skip
        share = {g: float(np.mean(grades == g)) for g in ("GOOD", "OK", "BAD")}
        bad = ",".join(str(k) for k in pos[grades == "BAD"]) or "–"
        lines.append(f"| {motion} (subject {args.subject}) | {pos[0]}–{pos[-1]} | "
                     f"{err.mean():.1f} | {100 * share['GOOD']:.0f} % | {100 * share['OK']:.0f} % "
                     f"| {100 * share['BAD']:.0f} % | {bad} |")  # fmt: skip
        print(lines[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
    (args.out / f"{tag}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
