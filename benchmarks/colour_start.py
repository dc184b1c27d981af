"""The colour start (``jaxhand.detect.colour``) on real and synthetic colour frames.

    JAXHAND_MEDIAPIPE_MODEL=/path/hand_landmarker.task python benchmarks/colour_start.py hmodel
    JAXHAND_MEDIAPIPE_MODEL=... python benchmarks/colour_start.py synth REC [REC ...] [--frames N]

``hmodel``: the 11 hmodel RealSense frames (``../shared/data`` or ``$JAXHAND_SHARED_DATA``):
per frame whether MediaPipe finds the hand (and in which channel order), how many of the 21
keypoints got their depth from the depth image, and, as a rough check against the sphere-mesh
fit (``_C.txt``: 38 sphere centres, y up), the mean distance from each lifted keypoint to the
nearest sphere centre and from each measured skin point to the nearest sphere surface (centre
distance − radius). With ``--fit`` also the ``fit.fit_keypoints`` error (compiles once, ~1 min).
``synth``: the share of frames of jaxhand's own recordings (their ``color/``) where MediaPipe
finds a hand, and the lifted keypoints' error against the ground truth.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.detect import colour as C
from jaxhand.io.base import Frame

SHARED = Path(
    os.environ.get("JAXHAND_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
HMODEL_INTR = dict(width=320, height=240, fx=287.26, fy=287.26, cx=160.0, cy=120.0)


def hmodel_spheres(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """The fitted sphere-mesh's centres (38, 3) in our camera frame (y down) and radii (38,)."""
    c = np.loadtxt(folder / "_C.txt").ravel()
    r = np.loadtxt(folder / "_R.txt").ravel()
    centres = c[1:].reshape(int(c[0]), 3) * np.array([1.0, -1.0, 1.0])
    return centres, r[1 : 1 + int(r[0])]


def hmodel_blocks(folder: Path) -> list[tuple[int, ...]]:
    """The sphere-mesh's blocks (pairs and triples of sphere indices, 0-based)."""
    b = np.loadtxt(folder / "_B.txt").ravel().astype(int)
    return [tuple(int(i) for i in t if i != 32767) for t in b[1:].reshape(int(b[0]), 3)]


def _signed(points, centres, radii, blocks=()) -> np.ndarray:
    """Signed distance (negative inside) of each point to the sphere-mesh: the union of its
    spheres and of its blocks' hulls, a pair's as a capsule of linearly varying radius, a
    triple's as its three edges and its triangle with barycentric radius (approximations)."""
    p = np.asarray(points, float)
    best = (np.linalg.norm(p[:, None] - centres[None], axis=-1) - radii).min(axis=1)
    edges = {tuple(sorted((t[i], t[j]))) for t in blocks for i in range(len(t))
             for j in range(i + 1, len(t))}  # fmt: skip
    for i, j in edges:
        a, b = centres[i], centres[j]
        ab = b - a
        t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - (
            radii[i] + t * (radii[j] - radii[i])
        )
        best = np.minimum(best, d)
    for tri in (t for t in blocks if len(t) == 3):
        a, b, c = centres[list(tri)]
        n = np.cross(b - a, c - a)
        n2 = n @ n
        if n2 == 0:
            continue
        q = p - ((p - a) @ n / n2)[:, None] * n  # projection onto the plane
        w1 = np.cross(c - b, q - b) @ n / n2
        w2 = np.cross(a - c, q - c) @ n / n2
        w = np.stack([w1, w2, 1 - w1 - w2], axis=1)
        inside = (w >= 0).all(axis=1)
        r = w @ radii[list(tri)]
        d = np.where(inside, np.linalg.norm(p - q, axis=1) - r, np.inf)
        best = np.minimum(best, d)
    return best


def hmodel_frame(folder: Path) -> Frame:
    depth = cv2.imread(str(folder / "depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float32)
    color = cv2.cvtColor(cv2.imread(str(folder / "color.png")), cv2.COLOR_BGR2RGB)
    return Frame(index=0, timestamp=0.0, depth_mm=depth, color=color)


def cmd_hmodel(args) -> None:
    root = SHARED / "hmodel_realsense_andrii"
    intr = Intrinsics(**HMODEL_INTR)
    rows = []
    for d in sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.name):
        frame = hmodel_frame(d)
        t0 = time.perf_counter()
        hands = C.colour_landmarks(frame.color, channels=args.channels, fx=intr.fx)
        dt = time.perf_counter() - t0
        if not hands:
            print(f"{d.name:3s} no hand ({dt:.2f} s)", flush=True)
            rows.append(None)
            continue
        h = hands[0]
        lifted = C.lift_landmarks(h.pixels, frame.depth_mm, intr, h.relative_mm)
        centres, radii = hmodel_spheres(d)
        blocks = hmodel_blocks(d)
        kp = lifted.keypoints
        d_kp = np.linalg.norm(kp[:, None] - centres[None], axis=-1).min(axis=1)
        # skin points (before the push to the joint centre) to the sphere-mesh surface
        rays = np.column_stack([(h.pixels[:, 0] - intr.cx) / intr.fx,
                                (h.pixels[:, 1] - intr.cy) / intr.fy, np.ones(21)])  # fmt: skip
        skin = rays * lifted.surface_mm[:, None]
        d_skin = _signed(skin, centres, radii, blocks)
        m = lifted.measured
        row = {
            "name": d.name,
            "channels": h.channels,
            "hand": h.handedness,
            "score": h.score,
            "n_measured": int(m.sum()),
            "kp_to_centre_mm": float(np.nanmean(d_kp)),
            "kp_to_centre_measured_mm": float(np.nanmean(d_kp[m])),
            "kp_to_centre_filled_mm": float(np.nanmean(d_kp[~m])) if (~m).any() else np.nan,
            "skin_to_surface_mm": float(np.nanmedian(np.abs(d_skin[m]))),
            "kp_depth_in_mesh_mm": float(np.nanmedian(_signed(kp[m], centres, radii, blocks))),
            "seconds": dt,
        }
        if args.fit:
            from jaxhand.fit import fit_keypoints

            fit = fit_keypoints(kp)
            row["fit_error_mm"] = float(fit.error_mm)
            fk = np.asarray(fit.keypoints)
            row["fit_to_centre_mm"] = float(
                np.linalg.norm(fk[:, None] - centres[None], axis=-1).min(axis=1).mean()
            )
        rows.append(row)
        print(" ".join(f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}"
                       for k, v in row.items()), flush=True)  # fmt: skip
    got = [r for r in rows if r is not None]
    print(f"hmodel: hand found in {len(got)} of {len(rows)} frames")
    if got:
        for key in got[0]:
            if key in ("name", "channels", "hand"):
                continue
            vals = np.array([r[key] for r in got], float)
            print(f"  {key}: median {np.nanmedian(vals):.2f}, mean {np.nanmean(vals):.2f}")


def cmd_synth(args) -> None:
    from jaxhand.camera import project
    from jaxhand.io import open_recording

    found = total = anyf = 0
    errs, pxs = [], []
    for path in args.recordings:
        rec = open_recording(path)
        if not rec.has_color:
            print(f"{path}: no colour", file=sys.stderr)
            continue
        gt = rec.groundtruth_keypoints()
        idx = np.unique(np.linspace(0, len(rec) - 1, min(args.frames, len(rec))).astype(int))
        n = any_hand = 0
        for i in idx:
            f = rec[int(i)]
            total += 1
            hands = C.colour_landmarks(f.color, channels="auto", fx=rec.intrinsics.fx)
            any_hand += bool(hands)
            h = C._pick(hands, args.hand)
            if h is None:
                continue
            n += 1
            lifted = C.lift_landmarks(h.pixels, f.depth_mm, rec.intrinsics, h.relative_mm)
            if gt is not None:
                e = np.linalg.norm(lifted.keypoints - gt[int(i)], axis=-1)
                errs.append(float(np.nanmean(e)))
                px = np.linalg.norm(h.pixels - project(gt[int(i)], rec.intrinsics), axis=-1)
                pxs.append(float(np.median(px)))
        found += n
        anyf += any_hand
        print(f"{path}: the {args.hand} hand in {n} of {len(idx)} frames (any hand in "
              f"{any_hand})", flush=True)  # fmt: skip
    print(f"synth: the {args.hand} hand in {found} of {total} frames (any hand in {anyf})")
    if errs:
        print(f"  landmarks vs the truth's projection: median {np.median(pxs):.1f} px")
        print(f"  lifted keypoints vs truth: mean per frame, median {np.median(errs):.1f} mm, "
              f"max {np.max(errs):.1f} mm over {len(errs)} frames")  # fmt: skip


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    h = sub.add_parser("hmodel")
    h.add_argument("--channels", default="auto", choices=["rgb", "bgr", "auto"])
    h.add_argument("--fit", action="store_true", help="also fit.fit_keypoints (compiles once)")
    s = sub.add_parser("synth")
    s.add_argument("recordings", nargs="+")
    s.add_argument("--frames", type=int, default=10)
    s.add_argument("--hand", default="right", help="the recording's tracked hand (synth: right)")
    args = p.parse_args(argv)
    {"hmodel": cmd_hmodel, "synth": cmd_synth}[args.cmd](args)


if __name__ == "__main__":
    main()
