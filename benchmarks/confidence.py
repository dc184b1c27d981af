"""Does the keypoint confidence (``jaxhand.confidence``) say where the tracker is wrong?

Reads the free runs of a suite (``accuracy.py --suite S``: one result folder per recording under
``RUNS``) and each recording's ground truth, and reports, pooled over every keypoint of every
frame: the rank correlation (Spearman) between confidence and keypoint error, and per
confidence band the keypoints' count, mean error and shares within 20 mm and beyond 40 mm; per
recording the correlation; per frame grade (GOOD / OK / BAD) the mean frame confidence.
Written as ``OUT/confidence_<suite>.{md,json}``.

    python benchmarks/accuracy.py --suite dev --out /tmp/acc --suite-out /tmp/suites
    python benchmarks/confidence.py --runs /tmp/acc/runs/suite_dev_refine --suite dev \
        --suite-out /tmp/suites
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

BANDS = (0.0, 0.25, 0.5, 0.75, 1.0001)


def confidences(out: Path, n: int) -> np.ndarray:
    """(n, 21) the confidences of keypoints.csv by position in the recording (NaN untracked)."""
    from jaxhand.results import CONFIDENCE_COLUMNS

    with (out / "keypoints.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    frames = np.load(out / "parts.npz")["frame"]
    pos = {int(fr): i for i, fr in enumerate(frames)}
    conf = np.full((n, 21), np.nan)
    for r in rows:
        i = pos[int(r["frame"])]
        conf[i] = [float(r[c]) if r[c] else np.nan for c in CONFIDENCE_COLUMNS]
    return conf


def main(argv=None) -> int:
    import suites

    from jaxhand import evaluate

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=Path, required=True, help="folder of one result per recording")
    ap.add_argument("--suite", choices=("dev", "test"), required=True)
    ap.add_argument("--suite-out", type=Path, required=True, help="where the suites were made")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    args = ap.parse_args(argv)

    conf_all, err_all, per_rec, frame_conf, grades = [], [], [], [], []
    for world in suites.selected(args.suite, None):
        name = suites.name(world)
        out = args.runs / name
        run = out / "run.json"
        if not (run.exists() and json.loads(run.read_text()).get("finished")):
            print(f"{name}: no finished run, left out")
            continue
        rec = suites.recording(args.suite_out, args.suite, world)
        truth = np.load(rec / "groundtruth" / "keypoints.npy")
        pred = np.load(out / "keypoints.npy")
        conf = confidences(out, len(pred))
        err = evaluate.keypoint_errors(pred, truth)  # (T, 21)
        ok = np.isfinite(err) & np.isfinite(conf)
        rho = stats.spearmanr(conf[ok], err[ok]).statistic
        per_rec.append({"name": name, "keypoints": int(ok.sum()), "spearman": float(rho),
                        "mean_confidence": float(np.mean(conf[ok])),
                        "mean_error_mm": float(np.mean(err[ok]))})  # fmt: skip
        conf_all.append(conf[ok])
        err_all.append(err[ok])
        tracked = np.all(np.isfinite(conf), axis=1)
        frame_conf.append(np.mean(conf[tracked], axis=1))
        grades.append(evaluate.grade_frames(pred[tracked], truth[tracked]))
        print(f"{name}: Spearman {rho:+.2f} over {ok.sum()} keypoints", flush=True)
    conf, err = np.concatenate(conf_all), np.concatenate(err_all)
    bands = []
    for lo, hi in zip(BANDS[:-1], BANDS[1:], strict=True):
        m = (conf >= lo) & (conf < hi)
        bands.append({"band": f"{lo:.2f}-{min(hi, 1):.2f}", "keypoints": int(m.sum()),
                      "mean_error_mm": float(np.mean(err[m])) if m.any() else None,
                      "within_20mm": float(np.mean(err[m] <= 20)) if m.any() else None,
                      "beyond_40mm": float(np.mean(err[m] > 40)) if m.any() else None})  # fmt: skip
    fc, gr = np.concatenate(frame_conf), np.concatenate(grades)
    by_grade = {g: float(np.mean(fc[gr == g])) for g in ("GOOD", "OK", "BAD") if np.any(gr == g)}
    pooled = float(stats.spearmanr(conf, err).statistic)
    report = {"suite": args.suite, "runs": str(args.runs), "spearman": pooled,
              "bands": bands, "frame_confidence_by_grade": by_grade,
              "recordings": per_rec}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"confidence_{args.suite}"
    stem.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [
        f"# Keypoint confidence against keypoint error, suite `{args.suite}`",
        "",
        f"Pooled over {len(conf)} keypoints of {len(per_rec)} recordings: Spearman rank "
        f"correlation between confidence and error {pooled:+.2f} (negative: the lower the "
        "confidence, the larger the error).",
        "",
        "| confidence | keypoints | mean error mm | within 20 mm | beyond 40 mm |",
        "|---|---|---|---|---|",
    ]
    for b in bands:
        if b["keypoints"]:
            near, far = 100 * b["within_20mm"], 100 * b["beyond_40mm"]
            lines.append(f"| {b['band']} | {b['keypoints']} | {b['mean_error_mm']:.1f} | "
                         f"{near:.0f} % | {far:.0f} % |")  # fmt: skip
    lines += ["", "Mean frame confidence by frame grade: " + ", ".join(
        f"{g} {v:.2f}" for g, v in by_grade.items()), "",
        "| recording | keypoints | mean confidence | mean error mm | Spearman |",
        "|---|---|---|---|---|"]  # fmt: skip
    for r in per_rec:
        lines.append(f"| {r['name']} | {r['keypoints']} | {r['mean_confidence']:.2f} | "
                     f"{r['mean_error_mm']:.1f} | {r['spearman']:+.2f} |")  # fmt: skip
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
