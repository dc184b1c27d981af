"""Starting without init.json: the detector on the first frame of every world of a suite, then the
tracker's first frames from the detected start.

    .venv/bin/python benchmarks/detect_start.py --suite dev [--only w1000_spread,1003]
    .venv/bin/python benchmarks/detect_start.py --suite test --frames 10

For each recording: ``Tracker.detect_start`` (``jaxhand.detect``, the default ``DetectConfig``,
the right hand: every suite hand is a right one) on frame 0, its mean keypoint error against the
truth and its wall time (the first detection of a camera includes compiling the search for it,
so the steady-state time is measured by detecting the same frame again); then the default
tracker from the detected start for ``--frames`` frames, each graded (docs/design.md). Reported: the
share of recordings GOOD within 5 frames (the initialisation issue's target: ≥ 90 %), the
detection error, and the frame of the first GOOD. Resumable: one JSON per recording under
``OUT/detect_start_SUITE/``; the summary ``OUT/detect_start_SUITE.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def one(rec, frames: int) -> dict:
    """The detection on frame 0 of ``rec`` and the first ``frames`` frames tracked from it."""
    from jaxhand import evaluate
    from jaxhand.tracker import Tracker, TrackerConfig

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(TrackerConfig())
    t0 = time.perf_counter()
    init = tracker.detect_start(rec)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    tracker.detect_start(rec)
    steady_s = time.perf_counter() - t0
    kp0 = np.asarray(init["keypoints_mm"])
    state = tracker.prepare(rec, init=init)
    kps = [r.keypoints for r in tracker.track(rec, state=state, stop=frames)]
    grades = evaluate.grade_frames(np.stack(kps), gt[: len(kps)])
    good = [i for i, g in enumerate(grades) if g == "GOOD"]
    err = evaluate.keypoint_errors(np.stack(kps), gt[: len(kps)]).mean(axis=1)
    return {
        "detect_mm": float(np.linalg.norm(kp0 - gt[0], axis=1).mean()),
        "detect_score": init["detected"]["score"],
        "detect_first_s": first_s,
        "detect_s": steady_s,
        "first_good": good[0] if good else None,
        "good_within_5": bool(good and good[0] < 5),
        "grades": [str(g) for g in grades],
        "mean_mm": [float(e) for e in err],
    }


def main(argv=None) -> int:
    import suites

    from jaxhand.io import open_recording

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", choices=("dev", "test"), required=True)
    ap.add_argument("--only", default=None, help="these names or seeds (comma-separated)")
    ap.add_argument("--frames", type=int, default=10, help="frames tracked from the start")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    args = ap.parse_args(argv)
    folder = args.out / f"detect_start_{args.suite}"
    folder.mkdir(parents=True, exist_ok=True)
    rows = {}
    for world in suites.selected(args.suite, args.only):
        name = suites.name(world)
        path = folder / f"{name}.json"
        if path.exists():
            rows[name] = json.loads(path.read_text())
            continue
        rec = open_recording(suites.recording(args.suite_out, args.suite, world))
        r = one(rec, args.frames)
        path.write_text(json.dumps(r, indent=1))
        rows[name] = r
        print(
            f"{name}: detected {r['detect_mm']:.0f} mm ({r['detect_s']:.1f} s, first "
            f"{r['detect_first_s']:.0f} s), first GOOD frame {r['first_good']}",
            flush=True,
        )
    n = len(rows)
    within = sum(r["good_within_5"] for r in rows.values())
    det = np.array([r["detect_mm"] for r in rows.values()])
    secs = np.array([r["detect_s"] for r in rows.values()])
    summary = {
        "suite": args.suite,
        "recordings": n,
        "good_within_5": within / max(n, 1),
        "detect_mm_median": float(np.median(det)) if n else None,
        "detect_within_30mm": float(np.mean(det < 30.0)) if n else None,
        "detect_s_median": float(np.median(secs)) if n else None,
        "recordings_detail": rows,
    }
    (args.out / f"detect_start_{args.suite}.json").write_text(json.dumps(summary, indent=1))
    lines = [
        f"# Starting without init.json: suite `{args.suite}`",
        "",
        f"{n} recordings: GOOD within 5 frames in {within} ({100 * within / max(n, 1):.0f} %); "
        f"detection error median {summary['detect_mm_median']:.1f} mm, within 30 mm in "
        f"{100 * summary['detect_within_30mm']:.0f} %; detection time median "
        f"{summary['detect_s_median']:.1f} s (steady state, this machine).",
        "",
        "| recording | detected mm | score | detect s | first GOOD frame | grades |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        grades = "".join(g[0] for g in r["grades"])
        lines.append(f"| {name} | {r['detect_mm']:.1f} | {r['detect_score']:.2f} | "
                     f"{r['detect_s']:.1f} | {r['first_good']} | {grades} |")  # fmt: skip
    (args.out / f"detect_start_{args.suite}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
