"""Host segmentation (jaxhand.segment): speed per 640×480 frame and accuracy figures.

    python benchmarks/bench_segment.py speed [REC ...]      median ms per frame (per step too)
    python benchmarks/bench_segment.py synth REC [REC ...]  hand-mask IoU, elbow/wrist error
    python benchmarks/bench_segment.py hmodel               IoU per frame, hmodel_realsense_andrii
    python benchmarks/bench_segment.py nyu                  hand/face separation, NYU frame 1

``synth`` runs each recording in two hand-point modes: ``tracking`` (the hand point of frame t is
the ground-truth palm centre of frame t − 1, standing in for the tracker's previous palm) and
``self`` (no tracker: init.json on the first frame, then the segmenter's own arm fit), each
with colour (skin model trained on the first ``--train`` frames) and depth-only. Real data are
read from ``../shared/data`` (or ``$JAXHAND_SHARED_DATA``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from jaxhand.io import open_recording
from jaxhand.io.base import Frame
from jaxhand.segment import Segmenter, palm_from_keypoints

SHARED = Path(
    os.environ.get("JAXHAND_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
HMODEL_INTR = dict(width=320, height=240, fx=287.26, fy=287.26, cx=160.0, cy=120.0)


def _iou(a, b) -> float:
    u = (a | b).sum()
    return float((a & b).sum() / u) if u else float("nan")


def _no_color(f: Frame) -> Frame:
    return dataclasses.replace(f, color=None)


def run_synth(path: Path, *, mode: str, color: bool, train: int, seed: int = 0) -> dict:
    rec = open_recording(path)
    gt_arm = np.load(path / "groundtruth" / "arm.npy")
    gt_kp = rec.groundtruth_keypoints()
    init = rec.init
    seg = Segmenter(rec.intrinsics, seed=seed)
    if color and rec.has_color:
        if init is not None:
            seg.set_init(init["keypoints_mm"])
        seg.train_skin([rec[i] for i in range(min(train, len(rec)))])
    seg = Segmenter(rec.intrinsics, skin=seg.skin, seed=seed)
    if init is not None:
        seg.set_init(init["keypoints_mm"])
    ious, el, wr, ms, flags = [], [], [], [], []
    for i, f in enumerate(rec):
        if not color:
            f = _no_color(f)
        hp = None
        if mode == "tracking" and i > 0:
            hp = palm_from_keypoints(gt_kp[i - 1])
        t0 = time.perf_counter()
        r = seg.segment(f, hand_point=hp)
        ms.append(1000 * (time.perf_counter() - t0))
        gt = cv2.imread(str(path / "groundtruth" / "hand_mask" / f"{f.index:06d}.png"), -1) > 0
        ious.append(_iou(gt, r.hand_mask))
        el.append(np.linalg.norm(r.arm.elbow - gt_arm[i, 1]) if r.arm.ok else np.nan)
        wr.append(np.linalg.norm(r.arm.wrist - gt_arm[i, 2]) if r.arm.ok else np.nan)
        flags.append(r.flags)
    el, wr = np.asarray(el), np.asarray(wr)
    fore = np.linalg.norm(gt_arm[:, 2] - gt_arm[:, 1], axis=1)
    rigid = np.abs(fore - np.median(fore)) < 2.0  # frames whose forearm has its own length
    ious_a = np.asarray(ious)
    return {
        "frames": len(ious),
        "iou_median_rigid": float(np.nanmedian(ious_a[rigid])) if rigid.any() else float("nan"),
        "elbow_median_mm_rigid": float(np.nanmedian(el[rigid])) if rigid.any() else float("nan"),
        "iou_median": float(np.nanmedian(ious)),
        "iou_mean": float(np.nanmean(ious)),
        "iou_ge_0.9": float(np.mean(np.asarray(ious) >= 0.9)),
        "elbow_median_mm": float(np.nanmedian(el)),
        "wrist_median_mm": float(np.nanmedian(wr)),
        "arm_found": float(np.mean(np.isfinite(el))),
        "rigid_frames": int(rigid.sum()),
        "wrist_median_mm_rigid": float(np.nanmedian(wr[rigid])) if rigid.any() else float("nan"),
        "ms_median": float(np.median(ms[1:] if len(ms) > 1 else ms)),
        "lost": int(sum("no_region" in fl or "no_hand_point" in fl for fl in flags)),
    }


def cmd_synth(args) -> None:
    for p in args.recordings:
        for mode in args.modes.split(","):
            for color in (True, False):
                res = run_synth(Path(p), mode=mode, color=color, train=args.train)
                tag = f"{Path(p).name:12s} {mode:8s} {'colour' if color else 'depth '}"
                print(tag, " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                    for k, v in res.items()), flush=True)  # fmt: skip


def cmd_speed(args) -> None:
    """Median ms per frame of ``Segmenter.segment`` (640×480), as in the tracking loop: the hand
    point is the previous frame's ground-truth palm where the recording has ground truth, else
    the segmenter's own. The skin model is trained first; one warm-up frame is not counted."""
    for p in args.recordings or [SHARED / "nyu_test_frame1"]:
        rec = open_recording(p)
        if rec.intrinsics.shape != (480, 640):
            sys.exit(f"{p}: speed is measured on 640x480 frames, this is {rec.intrinsics.shape}")
        n = min(len(rec), args.frames)
        frames = [rec[i] for i in range(n)]
        kp = rec.groundtruth_keypoints()
        hps = (
            [None] + [palm_from_keypoints(kp[i - 1]) for i in range(1, n)]
            if kp is not None
            else None
        )
        for color in (True, False):
            src = frames if color else [_no_color(f) for f in frames]
            skin = None
            if color and frames[0].color is not None:
                tr = Segmenter(rec.intrinsics, seed=0)
                if rec.init is not None:
                    tr.set_init(rec.init["keypoints_mm"])
                skin = tr.train_skin(src[: min(5, n)])
            total, cpu, steps = [], [], {}
            for rep in range(args.repeat + 1):
                seg = Segmenter(rec.intrinsics, skin=skin, seed=rep)
                if rec.init is not None:
                    seg.set_init(rec.init["keypoints_mm"])
                for i, f in enumerate(src):
                    t0, c0 = time.perf_counter(), time.process_time()
                    r = seg.segment(f, hand_point=None if hps is None else hps[i])
                    dt = 1000 * (time.perf_counter() - t0)
                    dc = 1000 * (time.process_time() - c0)
                    if rep == 0 and i == 0:
                        continue  # warm-up: imports, first JAX transfer
                    total.append(dt)
                    cpu.append(dc)
                    for k, v in r.timings_ms.items():
                        steps.setdefault(k, []).append(v)
            step_txt = " ".join(f"{k}={np.median(v):.1f}" for k, v in steps.items())
            print(f"{Path(p).name:16s} {'colour' if color else 'depth '} n={len(total)} "
                  f"median={np.median(total):.1f} ms p90={np.percentile(total, 90):.1f} ms "
                  f"(CPU time median {np.median(cpu):.1f} ms)  "
                  f"steps(median ms): {step_txt}", flush=True)  # fmt: skip


def cmd_hmodel(args) -> None:
    from jaxhand.camera import Intrinsics

    root = SHARED / "hmodel_realsense_andrii"
    intr = Intrinsics(**HMODEL_INTR)
    ious = []
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        depth = cv2.imread(str(d / "depth.png"), -1).astype(np.float32)
        color = cv2.cvtColor(cv2.imread(str(d / "color.png")), cv2.COLOR_BGR2RGB)
        gt = cv2.imread(str(d / "mask.png"), -1) > 0
        f = Frame(index=0, timestamp=0.0, depth_mm=depth, color=color)
        seg = Segmenter(intr, seed=0)  # no init, no tracking: the nearest-region rule
        if args.color:  # skin model trained on the frame itself (its depth-only hand pixels)
            seg.train_skin([f])
            seg.last_hand_point = None
        r = seg.segment(f if args.color else _no_color(f))
        ious.append(_iou(gt, r.hand_mask))
        print(f"{d.name:3s} IoU={ious[-1]:.3f} flags={r.flags}", flush=True)
    print(f"hmodel: median IoU {np.median(ious):.3f}, mean {np.mean(ious):.3f} over {len(ious)}")


def nyu_separation(seg_result, joints_uvd, face_box) -> dict:
    """Hand points near the 14 labelled joints and none on the face."""
    m = seg_result.hand_mask
    rows, cols = np.nonzero(m)
    u, v = joints_uvd[:, 0], joints_uvd[:, 1]
    d2 = (cols[:, None] - u[None]) ** 2 + (rows[:, None] - v[None]) ** 2
    near = np.sqrt(d2.min(axis=1))  # px from each hand pixel to the nearest joint
    joint_cov = np.sqrt(d2.min(axis=0))  # px from each joint to the nearest hand pixel
    r0, r1, c0, c1 = face_box
    return {
        "hand_pixels": int(m.sum()),
        "max_px_to_joint": float(near.max()) if len(near) else float("nan"),
        "joints_within_5px": int((joint_cov <= 5).sum()),
        "face_pixels": int(m[r0:r1, c0:c1].sum()),
    }


NYU_FACE_BOX = (70, 225, 290, 410)  # rows, cols of the face and hair in nyu_test_frame1 (px)


def cmd_nyu(args) -> None:
    root = SHARED / "nyu_test_frame1"
    rec = open_recording(root)
    f = rec[0]
    uvd = np.loadtxt(root / "groundtruth_frame1_uvd.txt").reshape(14, 3)
    for color in (False, True):
        seg = Segmenter(rec.intrinsics, seed=0)
        if color:
            seg.train_skin([f])
            seg.last_hand_point = None
        r = seg.segment(f if color else _no_color(f))
        res = nyu_separation(r, uvd, NYU_FACE_BOX)
        print(f"nyu {'colour' if color else 'depth '} {res} flags={r.flags}")


def _load() -> str:
    try:
        a, b, c = os.getloadavg()
        return f"load average {a:.2f} {b:.2f} {c:.2f}"
    except OSError:
        return "load average unknown"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("recordings", nargs="*")
    s.add_argument("--frames", type=int, default=30)
    s.add_argument("--repeat", type=int, default=3)
    s = sub.add_parser("synth")
    s.add_argument("recordings", nargs="+")
    s.add_argument("--train", type=int, default=10)
    s.add_argument("--modes", default="tracking,self", help="comma-separated: tracking, self")
    s = sub.add_parser("hmodel")
    s.add_argument("--color", action="store_true")
    sub.add_parser("nyu")
    args = ap.parse_args()
    print(f"# {args.cmd}: {os.cpu_count()} CPUs, {_load()}", flush=True)
    {"speed": cmd_speed, "synth": cmd_synth, "hmodel": cmd_hmodel, "nyu": cmd_nyu}[args.cmd](args)


if __name__ == "__main__":
    main()
