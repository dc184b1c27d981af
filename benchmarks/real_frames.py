"""Real depth frames: the depth-only detector alone and after one tracker step, against the truth.

    .venv/bin/python benchmarks/real_frames.py [--only nyu1,hm_1] [--overwrite]

Frames (``../shared/data``, or ``$JAXHAND_SHARED_DATA``): NYU test frame 1 (Kinect v1, 14
labelled joints, scored on the 13 points of ``evaluate.NYU_COMPARED``) and the 11 hmodel
RealSense frames (keypoints from the fitted sphere-meshes, ``evaluate.hmodel_keypoints``, scored
on all 21). Rows per frame, each a mean distance in mm:

* ``detector``: ``jaxhand.detect.detect`` on the frame alone (default ``TrackerConfig``'s
  detector and segmentation settings, both hands tried, no motion cue: each frame is a still);
* ``detector + step``: one default tracker step from that start on the same frame;
* ``truth fit`` / ``truth fit + step``: ``Tracker.state_from_keypoints`` fitted to the truth (NYU:
  its 11 finger joints, the wrist as the middle of palm left/right and the three MCPs the fit
  needs extrapolated along each straight finger, tip through PIP, by the default proportions),
  then one step: what the model and the step reach when the start is right;
* ``given hand`` / ``given hand + step``: the detector given the hand's location
  (``hand_point``: NYU the mean of its 14 joints, hmodel the centroid of the masked points), a
  help the real detector does not have, labelled as such.

Writes ``benchmarks/results/real/``: one JSON per frame (``frames/``, resumable), overlays
(``<frame>.png``: truth as white rings, each row's keypoints as the coloured skeleton),
``real_frames.md`` and ``real_frames.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
DATA = Path(os.environ.get("JAXHAND_SHARED_DATA", ROOT.parent / "shared" / "data"))
NYU = DATA / "nyu_test_frame1"
HMODEL = DATA / "hmodel_realsense_andrii"
HMODEL_CAMERA = dict(fx=287.26, fy=287.26, cx=160.0, cy=120.0)
OUT = ROOT / "benchmarks" / "results" / "real"
ROWS = ("detector", "detector + step", "truth fit", "truth fit + step", "given hand",
        "given hand + step")  # fmt: skip
PUBLISHED = ("CVPR18_NYU_V2V_PoseNet", "ICCVW17_NYU_DeepPrior++", "CVPR18_NYU_DeepPrior++_FM")


def frames() -> list[dict]:
    """Every real frame: name, recording, position, truth (what is compared), hand point."""
    from jaxhand import evaluate as E
    from jaxhand.camera import backproject
    from jaxhand.io import CameraSpec, open_recording

    out = []
    if NYU.is_dir():
        rec = open_recording(NYU)
        gt14 = E.nyu_uvd_to_xyz(np.loadtxt(NYU / "groundtruth_frame1_uvd.txt").reshape(14, 3),
                                rec.intrinsics)  # fmt: skip
        out.append(dict(name="nyu1", rec=rec, pos=0, gt14=gt14, hand_point=gt14.mean(0)))
    if HMODEL.is_dir():
        rec = open_recording(HMODEL, intrinsics=CameraSpec(**HMODEL_CAMERA))
        for pos in range(len(rec)):  # the sub-folders in the reader's order
            d = Path(rec[pos].depth_path).parent
            kp = E.hmodel_keypoints(np.loadtxt(d / "_C.txt")[1:], np.loadtxt(d / "_R.txt")[1:])
            mask = cv2.imread(str(d / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
            depth = rec[pos].depth_mm
            rows, cols = np.nonzero(mask & (depth > 0))
            pts = backproject(cols, rows, depth[rows, cols], rec.intrinsics)
            out.append(dict(name=f"hm_{d.name}", rec=rec, pos=pos, gt21=kp,
                            hand_point=pts.mean(0)))  # fmt: skip
    return out


def error(item: dict, kp21) -> float:
    """Mean distance (mm) of 21 keypoints to the frame's truth, on its compared points."""
    from jaxhand import evaluate as E

    if kp21 is None:
        return float("nan")
    if "gt14" in item:
        return E.mean_error(E.ours_compared(kp21), E.nyu_compared(item["gt14"]))
    return E.mean_error(kp21, item["gt21"])


def nyu_fit_target(gt14) -> np.ndarray:
    """21 keypoints for ``fit.fit_keypoints`` from NYU's 14 (module doc; NaN where unknown)."""
    from jaxhand import evaluate as E
    from jaxhand import hand as H

    kp = np.full((21, 3), np.nan)
    kp[list(E.NYU14_FROM_OURS)] = gt14[:11]
    kp[0] = gt14[11:13].mean(0)
    L = np.asarray(H.HandShape.default().lengths, float)
    for k, (mcp, pip, tip) in {1: (5, 6, 8), 2: (9, 10, 12), 4: (17, 18, 20)}.items():
        prox, inter, dist = L[1 + 3 * k : 4 + 3 * k]
        kp[mcp] = kp[pip] + (kp[pip] - kp[tip]) * prox / (inter + dist)
    return kp


def step_from(item: dict, keypoints, hand: str = "right") -> tuple[np.ndarray, dict]:
    """One default tracker step on the frame from a start at ``keypoints`` (21, 3) of a
    ``hand`` ("left" or "right", the model the start was fitted with): the refined keypoints
    and the step's quality."""
    from jaxhand import hand as H
    from jaxhand.tracker import Tracker, TrackerConfig

    tracker = Tracker(TrackerConfig(), shape=H.HandShape.default(handedness=hand))
    rec, frame = item["rec"], item["rec"][item["pos"]]
    init = {"frame": int(frame.index), "keypoints_mm": np.asarray(keypoints).tolist()}
    state = tracker.prepare(rec, init=init, train_skin=False)
    if frame.color is not None and tracker.config.skin_training_frames > 0:
        tracker.segmenter.train_skin([frame])  # this frame only: the hmodel frames are stills
        tracker.segmenter.set_init(init["keypoints_mm"])
    _, result = tracker.step(state, frame, position=item["pos"])
    q = {k: result.quality[k] for k in ("n_points", "outlier_share", "mean_residual_mm")}
    return np.asarray(result.keypoints, float), q


def run_one(item: dict) -> dict:
    """Every row of ``ROWS`` on one frame (module doc)."""
    from jaxhand import hand as H
    from jaxhand.detect import detect
    from jaxhand.tracker import Tracker, TrackerConfig

    cfg = TrackerConfig()
    base = Tracker(cfg)
    frame, intr = item["rec"][item["pos"]], item["rec"].intrinsics
    res: dict = {"frame": item["name"], "rows": {}, "keypoints": {}}

    def put(row, kp, t, **extra):
        res["rows"][row] = {"error_mm": error(item, kp), "seconds": t, **extra}
        res["keypoints"][row] = None if kp is None else np.asarray(kp, float).tolist()
        print(f"  {item['name']:>7} {row:<18} {res['rows'][row]['error_mm']:7.1f} mm "
              f"({t:.1f} s)", flush=True)  # fmt: skip

    for label, hp in (("detector", None), ("given hand", item["hand_point"])):
        t0 = time.perf_counter()
        found = detect(frame, intr, limits=base.limits, config=cfg.detect, segment=cfg.segment,
                       hand_point=hp)  # fmt: skip
        t = time.perf_counter() - t0
        if found is None:
            put(label, None, t, found=False)
            put(f"{label} + step", None, 0.0)
            continue
        info = dict(found=True, hand=found.handedness, score=found.score,
                    outlier_share=found.outlier_share, off_silhouette=found.off_silhouette,
                    n_points=found.n_points, hand_point=found.hand_point.tolist())  # fmt: skip
        put(label, found.keypoints, t, **info)
        t0 = time.perf_counter()
        kp, q = step_from(item, found.keypoints, found.handedness)
        put(f"{label} + step", kp, time.perf_counter() - t0, **q)
    target = nyu_fit_target(item["gt14"]) if "gt14" in item else item["gt21"]
    t0 = time.perf_counter()
    state = base.state_from_keypoints(target)
    fitted = np.asarray(H.keypoints(state.parts, base.shape), float)
    put("truth fit", fitted, time.perf_counter() - t0)
    t0 = time.perf_counter()
    kp, q = step_from(item, fitted)
    put("truth fit + step", kp, time.perf_counter() - t0, **q)
    if "gt14" in item:
        res["truth_compared"] = _nyu_truth(item)
    return res


def _nyu_truth(item) -> dict:
    """The published methods' frame-1 errors: NYU's 14 joints and our 13 compared points."""
    from jaxhand import evaluate as E

    out = {}
    for name in PUBLISHED:
        p = E.nyu_uvd_to_xyz(
            np.loadtxt(NYU / "predictions_frame1" / f"{name}.txt").reshape(14, 3),
            item["rec"].intrinsics,
        )
        out[name] = {"nyu14_mm": E.mean_error(p, item["gt14"]),
                     "compared13_mm": E.mean_error(E.nyu_compared(p),
                                                   E.nyu_compared(item["gt14"]))}  # fmt: skip
    return out


def overlay(item: dict, res: dict) -> None:
    """Depth picture of the frame: truth as white rings, each row's keypoints (detector, its
    step, given hand + step) side by side, cropped around the hand."""
    from jaxhand import viz
    from jaxhand.camera import project

    rec = item["rec"]
    frame, intr = rec[item["pos"]], rec.intrinsics
    truth = item["gt14"] if "gt14" in item else item["gt21"]
    uv_t = project(truth, intr)
    c = np.nanmean(uv_t, axis=0)
    half = 110 if "gt14" in item else 95
    u0 = int(np.clip(c[0] - half, 0, intr.width - 2 * half))
    v0 = int(np.clip(c[1] - half, 0, intr.height - 2 * half))
    near = np.nanmin(truth[:, 2]) - 60
    far = np.nanmax(truth[:, 2]) + 60
    d = np.where((frame.depth_mm > near) & (frame.depth_mm < far), frame.depth_mm, 0)
    panels = []
    for row in ("detector", "detector + step", "given hand + step", "truth fit + step"):
        img = viz.depth_to_rgb(d, near=near, far=far)
        kp = res["keypoints"].get(row)
        if kp is not None:
            img = viz.draw_keypoints(img, np.asarray(kp), intr, radius=2)
        for p in uv_t:
            if np.isfinite(p).all():
                cv2.circle(img, tuple(np.round(p).astype(int)), 4, (255, 255, 255), 1, cv2.LINE_AA)
        crop = img[v0 : v0 + 2 * half, u0 : u0 + 2 * half]
        crop = cv2.resize(crop, (240, 240), interpolation=cv2.INTER_AREA) // 16 * 16  # small PNG
        e = res["rows"][row]["error_mm"]
        text = f"{row}: {e:.1f} mm" if np.isfinite(e) else f"{row}: none"
        cv2.putText(crop, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (255, 255, 0), 1,
                    cv2.LINE_AA)  # fmt: skip
        panels.append(crop)
    viz.save_png(OUT / f"{item['name']}.png", np.concatenate(panels, axis=1))


def summary(results: list[dict]) -> dict:
    """Per row: the NYU error, the hmodel mean (and median) over its frames."""
    hm = [r for r in results if r["frame"].startswith("hm_")]
    nyu = next((r for r in results if r["frame"] == "nyu1"), None)
    out = {}
    for row in ROWS:
        e = np.array([r["rows"][row]["error_mm"] for r in hm], float)
        out[row] = {
            "nyu1_mm": None if nyu is None else nyu["rows"][row]["error_mm"],
            "hmodel_mean_mm": float(np.nanmean(e)) if np.isfinite(e).any() else None,
            "hmodel_median_mm": float(np.nanmedian(e)) if np.isfinite(e).any() else None,
            "hmodel_within_10mm": int(np.sum(e <= 10.0)),
            "hmodel_frames": len(hm),
        }
    return out


def write_tables(results: list[dict]) -> None:
    def f(x):
        return "—" if x is None or not np.isfinite(x) else f"{x:.1f}"

    summ = summary(results)
    lines = ["# Real frames: the detector alone and after one step (mm)", "",
             "Written by `benchmarks/real_frames.py` (its doc says what each row is). NYU: mean "
             "over the 13 compared points of `evaluate.NYU_COMPARED`; hmodel: mean over the 21 "
             "keypoints taken from the fitted sphere-meshes (`evaluate.hmodel_keypoints`).", "",
             "| frame | " + " | ".join(ROWS) + " |", "|---" * (len(ROWS) + 1) + "|"]  # fmt: skip
    for r in results:
        lines.append(f"| {r['frame']} | " + " | ".join(f(r["rows"][k]["error_mm"]) for k in ROWS)
                     + " |")  # fmt: skip
    for key, label in (("hmodel_mean_mm", "hmodel mean"), ("hmodel_median_mm", "hmodel median")):
        lines.append(f"| **{label}** | " + " | ".join(f(summ[k][key]) for k in ROWS) + " |")
    within = [f"{summ[k]['hmodel_within_10mm']} / {summ[k]['hmodel_frames']}" for k in ROWS]
    lines.append("| hmodel ≤ 10 mm | " + " | ".join(within) + " |")
    nyu = next((r for r in results if r["frame"] == "nyu1"), None)
    if nyu and "truth_compared" in nyu:
        lines += ["", "Published methods on NYU frame 1 (their predictions against the same "
                  "labels): NYU's 14 joints / our 13 compared points, mm", ""]  # fmt: skip
        for name, v in nyu["truth_compared"].items():
            lines.append(f"- {name}: {v['nyu14_mm']:.1f} / {v['compared13_mm']:.1f}")
    lines += ["", "Detector rows, per frame: handedness found, score (unexplained share, "
              "lower is better), hand pixels:", ""]  # fmt: skip
    for r in results:
        parts = []
        for k in ("detector", "given hand"):
            x = r["rows"][k]
            parts.append(f"{k}: " + (f"{x['hand']}, score {x['score']:.2f}, {x['n_points']} px"
                                     if x.get("found") else "no hand"))  # fmt: skip
        lines.append(f"- {r['frame']}: " + "; ".join(parts))
    (OUT / "real_frames.md").write_text("\n".join(lines) + "\n")
    rows = [{k: v for k, v in r.items() if k != "keypoints"} for r in results]
    meta = {"git": _git(), "summary": summ, "frames": rows}
    (OUT / "real_frames.json").write_text(json.dumps(meta, indent=1) + "\n")


def _git() -> dict:
    def run(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout

    return {"commit": run("rev-parse", "HEAD").strip(),
            "modified": run("status", "--short", "--untracked-files=no").split()[1::2]}  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", help="comma-separated frame names (nyu1, hm_1, hm__4, …)")
    ap.add_argument("--overwrite", action="store_true", help="recompute frames already done")
    args = ap.parse_args(argv)
    items = frames()
    if not items:
        print(f"no real frames under {DATA}")
        return 1
    only = set(args.only.split(",")) if args.only else None
    (OUT / "frames").mkdir(parents=True, exist_ok=True)
    results = []
    for i, item in enumerate(items):
        path = OUT / "frames" / f"{item['name']}.json"
        if only is not None and item["name"] not in only:
            if path.exists():
                results.append(json.loads(path.read_text()))
            continue
        if path.exists() and not args.overwrite:
            print(f"[{i + 1}/{len(items)}] {item['name']}: done before", flush=True)
            res = json.loads(path.read_text())
        else:
            print(f"[{i + 1}/{len(items)}] {item['name']}", flush=True)
            res = run_one(item)
            path.write_text(json.dumps(res, indent=1) + "\n")
        overlay(item, res)
        results.append(res)
    write_tables(results)
    print(f"written to {OUT / 'real_frames.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
