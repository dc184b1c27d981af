"""Evaluation against ground truth: the measured form of the thesis's grades (§3.1, docs/design.md).

* keypoint error: Euclidean distance (mm) of each of the 21 keypoints; mean, per keypoint,
  per finger;
* frame grades: GOOD when every keypoint is within 20 mm; BAD when any fingertip is more than
  40 mm off or sits on the wrong finger (the predicted tip is nearer another finger's true tip
  than its own); OK otherwise. A frame whose prediction has a NaN keypoint is FAILED, a frame
  the result does not reach is MISSING; both count in the shares, nothing is dropped;
* angle error: absolute difference of the kinematic angles (f, a, t), wrapped to [0, π];
* joint bend (``jaxhand.bend``, convention-free, from keypoints alone): per joint the mean
  absolute error (degrees), the correlation with the truth over time, and the truth's range;
* outlier share (Fig. 3.1): the share of the frame's hand points farther than 5 mm from the
  surface of the tracker's model (``hand.PartPoses`` + ``HandShape``: finite cylinders, the
  distal parts' hemispherical tips, the palm's truncated ellipsoid), by analytic distances
  (``jaxhand.model_distance``, re-exported here).

Result folders (``jaxhand evaluate RESULT REC``): ``keypoints.npy`` (T, 21, 3) mm, row i = the
recording's i-th frame, NaN rows for failed frames, fewer rows = missing frames; optionally
``angles.csv`` (frame + ``hand.ANGLE_COLUMNS``, radians) and ``parts.npz`` (``centre``
(T, 16, 3), ``rotation`` (T, 16, 3, 3), optional ``lengths``, ``radii``, ``palm_axes``,
``attachments`` of the shape) for the outlier share.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from jaxhand import hand as H
from jaxhand.bend import score_bends
from jaxhand.model_distance import (  # noqa: F401 (re-exported; the tests use the private ones)
    OUTLIER_MM,
    _cylinder_sdf,
    _tip_sdf,
    _truncated_ellipsoid_sdf,
    model_distance,
    outlier_share,
)

__all__ = [
    "GRADES",
    "GOOD_MM",
    "BAD_MM",
    "OUTLIER_MM",
    "keypoint_errors",
    "wrong_finger",
    "grade_frames",
    "grade_shares",
    "angle_errors",
    "model_distance",
    "outlier_share",
    "summarize",
    "read_angles_csv",
    "evaluate_dirs",
    "format_report",
    "NYU14_NAMES",
    "NYU_COMPARED",
    "nyu_compared",
    "ours_compared",
    "nyu_uvd_to_xyz",
    "hmodel_keypoints",
    "mean_error",
]

GOOD_MM = 20.0
BAD_MM = 40.0
GRADES = ("GOOD", "OK", "BAD", "FAILED", "MISSING")
FINGER_NAMES = H.FINGERS


def _check_kp(a, name: str) -> np.ndarray:
    a = np.asarray(a, float)
    if a.ndim != 3 or a.shape[1:] != (21, 3):
        raise ValueError(f"{name}: keypoints must be (T, 21, 3), got {a.shape}")
    return a


def _pad(pred: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Predictions padded with NaN to n frames, and the mask of frames the result has."""
    if len(pred) > n:
        raise ValueError(f"result has {len(pred)} frames, the ground truth only {n}")
    present = np.arange(n) < len(pred)
    out = np.full((n,) + pred.shape[1:], np.nan)
    out[: len(pred)] = pred
    return out, present


def keypoint_errors(pred, gt) -> np.ndarray:
    """(T, 21) distance (mm) of each predicted keypoint to the truth; NaN where either is."""
    pred, gt = _check_kp(pred, "pred"), _check_kp(gt, "gt")
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} differ")
    return np.linalg.norm(pred - gt, axis=-1)


def wrong_finger(pred, gt) -> np.ndarray:
    """(T, 5) True where predicted tip k is nearer another finger's true tip than its own."""
    pt = np.asarray(pred, float)[:, H.TIP_KEYPOINTS]
    gtt = np.asarray(gt, float)[:, H.TIP_KEYPOINTS]
    d = np.linalg.norm(pt[:, :, None, :] - gtt[:, None, :, :], axis=-1)  # (T, pred k, true j)
    own = np.diagonal(d, axis1=1, axis2=2)
    other = np.where(np.eye(5, dtype=bool), np.inf, np.nan_to_num(d, nan=np.inf))
    return np.isfinite(own) & (other.min(axis=2) < own)


def grade_frames(pred, gt, *, present=None, good_mm=GOOD_MM, bad_mm=BAD_MM) -> np.ndarray:
    """(T,) grades (``GRADES``) of each frame. ``present`` (T,) False marks frames the result
    lacks (MISSING); a NaN predicted keypoint where the truth is known makes a frame FAILED.
    Keypoints whose truth is NaN are left out of the criteria."""
    pred, gt = _check_kp(pred, "pred"), _check_kp(gt, "gt")
    present = np.ones(len(gt), bool) if present is None else np.asarray(present, bool)
    far, wrong, good, failed = _criteria(pred, gt, good_mm, bad_mm)
    grades = np.where(far | wrong, "BAD", np.where(good, "GOOD", "OK")).astype(object)
    grades[failed] = "FAILED"
    grades[~present] = "MISSING"
    return grades


def _criteria(pred, gt, good_mm, bad_mm):
    """(T,) masks of the grades' criteria: a fingertip beyond ``bad_mm``; a tip on the wrong
    finger; every keypoint within ``good_mm``; a NaN prediction where the truth is known."""
    known = np.all(np.isfinite(gt), axis=-1)  # (T, 21)
    failed = np.any(~np.all(np.isfinite(pred), axis=-1) & known, axis=1)
    err_k = np.where(known, keypoint_errors(pred, gt), 0.0)
    far = np.any(err_k[:, H.TIP_KEYPOINTS] > bad_mm, axis=1)
    wrong = np.any(wrong_finger(pred, gt), axis=1)
    return far, wrong, np.all(err_k <= good_mm, axis=1), failed


def bad_causes(pred, gt, *, good_mm=GOOD_MM, bad_mm=BAD_MM) -> dict[str, int]:
    """Why the BAD frames (``grade_frames``) are BAD, as frame counts: ``far`` a fingertip more
    than ``bad_mm`` off; ``wrong_finger`` none, but a tip nearer another finger's true tip
    than its own; ``touching``, among those, every keypoint within ``good_mm`` of the truth —
    fingertips that touch (a fist, a pinch) lie a few mm apart, so an error of a few mm
    towards the neighbour grades the frame BAD though no finger is confused with another.
    A reading aid beside the grades, not a grade: the done-when counts every BAD frame."""
    pred, gt = _check_kp(pred, "pred"), _check_kp(gt, "gt")
    far, wrong, good, failed = _criteria(pred, gt, good_mm, bad_mm)
    far, wrong = far & ~failed, wrong & ~far & ~failed
    return {
        "far": int(far.sum()),
        "wrong_finger": int(wrong.sum()),
        "touching": int((wrong & good).sum()),
    }


def grade_shares(grades) -> dict[str, float]:
    """Share of frames of each grade (they sum to 1 over all graded frames)."""
    g = np.asarray(grades, object)
    n = max(len(g), 1)
    return {k: float(np.sum(g == k)) / n for k in GRADES}


def angle_errors(pred, gt) -> np.ndarray:
    """|pred - gt| of kinematic angles (…, 15, 3), wrapped to [0, π] (radians)."""
    d = np.asarray(pred, float) - np.asarray(gt, float)
    return np.abs((d + np.pi) % (2 * np.pi) - np.pi)


# ----------------------------------------------------------------------------- summaries


def _nanmean(x) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def summarize(
    pred,
    gt,
    *,
    pred_angles=None,
    gt_angles=None,
    outliers=None,
    good_mm: float = GOOD_MM,
    bad_mm: float = BAD_MM,
) -> dict:
    """All figures as a JSON-ready dict. ``pred`` may have fewer frames than ``gt`` (the rest
    count as MISSING); ``pred_angles``/``gt_angles`` (T, 15, 3) rad, NaN for no value;
    ``outliers`` (T,) per-frame outlier shares (NaN for frames without a model or points)."""
    gt = _check_kp(gt, "gt")
    pred, present = _pad(_check_kp(pred, "pred"), len(gt))
    grades = grade_frames(pred, gt, present=present, good_mm=good_mm, bad_mm=bad_mm)
    err = keypoint_errors(pred, gt)
    scored = np.isin(grades, ["GOOD", "OK", "BAD"])
    e = np.where(scored[:, None], err, np.nan)
    per_kp = {n: _nanmean(e[:, k]) for k, n in enumerate(H.KEYPOINT_NAMES)}
    per_finger = {f: _nanmean(e[:, H.FINGER_KEYPOINTS[k]]) for k, f in enumerate(FINGER_NAMES)}
    fin = np.isfinite(e)
    n_fin = fin.sum(axis=1)
    frame_mean = np.where(
        n_fin > 0, np.where(fin, e, 0.0).sum(axis=1) / np.maximum(n_fin, 1), np.nan
    )
    counts = {k: int(np.sum(grades == k)) for k in GRADES}
    out = {
        "frames": len(gt),
        "frames_in_result": int(present.sum()),
        "thresholds_mm": {"good": good_mm, "bad": bad_mm},
        "counts": counts,
        "shares": grade_shares(grades),
        "bad_causes": bad_causes(pred, gt, good_mm=good_mm, bad_mm=bad_mm),
        "keypoint_error_mm": {
            "mean": _nanmean(e),
            "median": float(np.nanmedian(e)) if np.isfinite(e).any() else None,
            "per_keypoint": per_kp,
            "per_finger": per_finger,
        },
        "nan_keypoints": int(np.sum(~np.isfinite(pred).all(-1) & present[:, None])),
        "per_frame": {
            "grade": [str(g) for g in grades],
            "mean_error_mm": [None if not np.isfinite(x) else float(x) for x in frame_mean],
        },
    }
    if pred_angles is not None and gt_angles is not None:
        ga = np.asarray(gt_angles, float)
        pa, _ = _pad(np.asarray(pred_angles, float), len(ga))
        ae = angle_errors(pa, ga)
        free = np.broadcast_to(H.FREE_DOF, ae.shape)
        out["angle_error_deg"] = {
            "mean_free": _nanmean(np.degrees(ae[free])),
            "mean_all": _nanmean(np.degrees(ae)),
            "per_joint": {
                j: {k: _nanmean(np.degrees(ae[:, i, c])) for c, k in enumerate(H.ANGLE_KINDS)}
                for i, j in enumerate(H.JOINT_LABELS)
            },
            "frames_with_angles": int(np.sum(np.isfinite(pa).all(axis=(1, 2)))),
        }
    if outliers is not None:
        o = np.asarray(outliers, float)
        out["outlier_share"] = {
            "threshold_mm": OUTLIER_MM,
            "mean": _nanmean(o),
            "per_frame": [None if not np.isfinite(x) else float(x) for x in o],
        }
    # joint bend on the scored frames; the truth's range (whether a joint moves) on all frames
    out["bend"] = score_bends(np.where(scored[:, None, None], pred, np.nan), gt).to_json()
    return out


def read_angles_csv(path, frames) -> np.ndarray:
    """(T, 15, 3) angles from a CSV with ``frame`` + ``ANGLE_COLUMNS``; rows are matched to
    ``frames`` (the recording's frame numbers, in order); absent frames are NaN."""
    frames = list(frames)
    pos = {f: i for i, f in enumerate(frames)}
    out = np.full((len(frames), H.N_JOINTS * 3), np.nan)
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        missing = [c for c in ("frame", *H.ANGLE_COLUMNS) if c not in cols]
        if missing:
            raise ValueError(f"{path}: lacks columns {', '.join(missing[:5])}")
        for row in reader:
            i = pos.get(int(float(row["frame"])))
            if i is not None:
                out[i] = [float(row[c]) if row[c] not in ("", "nan") else np.nan
                          for c in H.ANGLE_COLUMNS]  # fmt: skip
    return out.reshape(len(frames), H.N_JOINTS, 3)


def _load_parts(path: Path, n: int):
    z = np.load(path)
    centre, rotation = z["centre"], z["rotation"]
    if centre.shape[1:] != (16, 3) or rotation.shape[1:] != (16, 3, 3):
        raise ValueError(f"{path}: centre must be (T, 16, 3) and rotation (T, 16, 3, 3)")
    default = H.HandShape.default()
    shape = H.HandShape(
        lengths=z["lengths"] if "lengths" in z else default.lengths,
        radii=z["radii"] if "radii" in z else default.radii,
        palm_axes=z["palm_axes"] if "palm_axes" in z else default.palm_axes,
        attachments=z["attachments"] if "attachments" in z else default.attachments,
    )
    return centre[:n], rotation[:n], shape


def evaluate_dirs(result_dir, rec_dir, *, out=None) -> dict:
    """Score RESULT_DIR against REC_DIR's ground truth; write ``evaluation.json`` (or ``out``)."""
    import cv2

    from jaxhand.camera import depth_to_points
    from jaxhand.io import open_recording

    result_dir, rec_dir = Path(result_dir), Path(rec_dir)
    kp_path = result_dir / "keypoints.npy"
    if not kp_path.exists():
        raise FileNotFoundError(f"{kp_path}: no result keypoints")
    rec = open_recording(rec_dir)
    gt = rec.groundtruth_keypoints()
    if gt is None:
        raise ValueError(f"{rec_dir}: no groundtruth/keypoints.npy")
    pred = np.load(kp_path)
    frames = rec.indices
    pred_angles = gt_angles = outliers = None
    ga_path = rec_dir / "groundtruth" / "angles.npy"
    if (result_dir / "angles.csv").exists() and ga_path.exists():
        gt_angles = np.load(ga_path)
        pred_angles = read_angles_csv(result_dir / "angles.csv", frames[: len(gt_angles)])
    parts_path = result_dir / "parts.npz"
    mask_dir = rec_dir / "groundtruth" / "hand_mask"
    if parts_path.exists() and mask_dir.exists():
        centre, rotation, shape = _load_parts(parts_path, len(gt))
        outliers = np.full(len(gt), np.nan)
        for i in range(min(len(centre), len(gt))):
            if not (np.isfinite(centre[i]).all() and np.isfinite(rotation[i]).all()):
                continue
            mpath = mask_dir / f"{frames[i]:06d}.png"
            if not mpath.exists():
                continue
            mask = cv2.imread(str(mpath), cv2.IMREAD_GRAYSCALE) > 0
            pts = depth_to_points(rec[i].depth_mm, rec.intrinsics)[mask]
            outliers[i] = outlier_share(pts, H.PartPoses(centre[i], rotation[i]), shape)
    report = summarize(pred, gt, pred_angles=pred_angles, gt_angles=gt_angles, outliers=outliers)
    report["result"] = str(result_dir)
    report["recording"] = str(rec_dir)
    out = result_dir / "evaluation.json" if out is None else Path(out)
    out.write_text(json.dumps(report, indent=1) + "\n")
    report["written_to"] = str(out)
    return report


def _fmt(x, spec=".1f") -> str:
    return "-" if x is None else format(x, spec)


def format_report(report: dict) -> str:
    """A plain-text table of a :func:`summarize` report."""
    ke = report["keypoint_error_mm"]
    sh, ct = report["shares"], report["counts"]
    lines = [
        f"frames: {report['frames']} in the ground truth, {report['frames_in_result']} in "
        f"the result, {report['nan_keypoints']} NaN keypoints",
        f"keypoint error: mean {_fmt(ke['mean'])} mm, median {_fmt(ke['median'])} mm",
        "",
        "grade      frames  share",
    ]
    lines += [f"{g:<9} {ct[g]:7d}  {sh[g]:5.2f}" for g in GRADES]
    lines += ["", "finger    error (mm)"]
    lines += [f"{f:<9} {_fmt(v):>10}" for f, v in ke["per_finger"].items()]
    lines += ["", "keypoint      error (mm)"]
    lines += [f"{k:<13} {_fmt(v):>10}" for k, v in ke["per_keypoint"].items()]
    if "angle_error_deg" in report:
        a = report["angle_error_deg"]
        lines += ["", f"angle error: {_fmt(a['mean_free'])} deg over the free DoF, "
                      f"{_fmt(a['mean_all'])} deg over all 45"]  # fmt: skip
    if "outlier_share" in report:
        lines += ["", f"outlier share (> 5 mm from the model): mean "
                      f"{_fmt(report['outlier_share']['mean'], '.3f')}"]  # fmt: skip
    if "bend" in report:
        b = report["bend"]
        n_moving = sum(j["moving"] for j in b["per_joint"].values())
        lines += ["", f"joint bend: error {_fmt(b['error_deg'])} deg; min correlation "
                      f"{_fmt(b['min_correlation_moving'], '.2f')} over the {n_moving} joints "
                      f"moving > {b['moving_deg']:g} deg"]  # fmt: skip
    if "written_to" in report:
        lines += ["", f"written to {report['written_to']}"]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- real frames
#
# NYU hand dataset (Tompson et al. 2014), the 14-joint protocol: joints 0, 3, 6, …, 32 of its 36,
# in this order (checked on test frame 1: a right hand, palm to the camera, little finger on the
# image's left). "mid" is the PIP joint (tip to mid 43–57 mm on frame 1: two phalanges, not
# one), the thumb's "mid" its IP (25 mm from the tip) and "root" its MCP (where the thumb leaves
# the palm's outline, 47 mm further); "palm left/right" are the two sides of the wrist (35 mm
# apart on the wrist line) and "palm centre" a point in the palm.
NYU14_NAMES = (
    "pinky_tip", "pinky_mid", "ring_tip", "ring_mid", "middle_tip", "middle_mid",
    "index_tip", "index_mid", "thumb_tip", "thumb_mid", "thumb_root",
    "palm_left", "palm_right", "palm_centre",
)  # fmt: skip
NYU14_FROM_OURS = (20, 18, 16, 14, 12, 10, 8, 6, 4, 3, 2)
"""Our keypoint compared with each of NYU's first 11 joints (tips, PIPs, thumb IP and MCP)."""
NYU_COMPARED = (*NYU14_NAMES[:11], "wrist", "palm_centre")
"""The 13 points compared: the 11 one-to-one, our wrist (the palm's proximal end, on the wrist
line) against the midpoint of NYU's palm left and right, and our palm centre (the mean of the
wrist and the four finger MCPs: the palm's middle, not an end of it) against NYU's palm
centre. We have no point on either side of the wrist, so left and right enter only together."""


def nyu_compared(nyu14) -> np.ndarray:
    """(…, 13, 3) the points of NYU's 14 joints (…, 14, 3) that are compared (``NYU_COMPARED``)."""
    j = np.asarray(nyu14, float)
    return np.concatenate([j[..., :11, :], j[..., 11:13, :].mean(-2, keepdims=True),
                           j[..., 13:14, :]], axis=-2)  # fmt: skip


def ours_compared(kp21) -> np.ndarray:
    """(…, 13, 3) the points of our keypoints (…, 21, 3) compared with NYU's (``NYU_COMPARED``)."""
    k = np.asarray(kp21, float)
    palm = k[..., [0, 5, 9, 13, 17], :].mean(-2, keepdims=True)
    return np.concatenate([k[..., list(NYU14_FROM_OURS), :], k[..., :1, :], palm], axis=-2)


def nyu_uvd_to_xyz(uvd, intr) -> np.ndarray:
    """NYU's (u, v, d mm) labels (…, 3) -> camera-frame points (mm) through ``intr``."""
    from jaxhand.camera import backproject

    uvd = np.asarray(uvd, float)
    return backproject(uvd[..., 0], uvd[..., 1], uvd[..., 2], intr)


# hmodel sphere-mesh (Tkach et al. 2016, hmodel-mat's 38-sphere layout, read from its semantics and
# checked on the andrii frames' blocks): per finger four spheres top (fingertip) → base (MCP),
# little 0–3, ring 4–7, middle 8–11, index 12–15; thumb top 16, middle 17 (IP), bottom 18 (MCP),
# base 19 (CMC) and an extra tip sphere 32; palm 20–27, membranes 28–31, 33; wrist (forearm stub)
# 34, 35 (the side next to the palm), 36, 37.
HMODEL_JOINTS = {1: 19, 2: 18, 3: 17, 5: 15, 6: 14, 7: 13, 9: 11, 10: 10, 11: 9,
                 13: 7, 14: 6, 15: 5, 17: 3, 18: 2, 19: 1}  # fmt: skip
"""Our joint keypoint -> the hmodel sphere whose centre it is (joints are sphere centres)."""
HMODEL_TIPS = {4: (32, 16), 8: (12, 13), 12: (8, 9), 16: (4, 5), 20: (0, 1)}
"""Our tip -> (tip sphere, the sphere before it): the tip is the tip sphere's far surface along
the last segment, as ours is the distal end of the capped distal part."""
HMODEL_WRIST = (34, 35)
"""Our wrist (the palm's proximal end) -> the midpoint of the two wrist spheres next to the palm,
where hmodel's forearm meets its palm."""


def hmodel_keypoints(centres, radii, *, y_up: bool = True) -> np.ndarray:
    """Our 21 keypoints (mm, our camera frame: y down) from a fitted hmodel sphere-mesh:
    ``centres`` (38, 3) mm, ``radii`` (38,) mm, in hmodel's camera frame (``y_up``: y points up,
    v = -y f / z + cy, as in its RealSense data). Mapping: ``HMODEL_JOINTS``, ``HMODEL_TIPS``,
    ``HMODEL_WRIST``; a keypoint without a counterpart would be NaN (none is, for 38 spheres)."""
    c = np.asarray(centres, float).reshape(-1, 3) * ([1.0, -1.0, 1.0] if y_up else 1.0)
    r = np.asarray(radii, float).ravel()
    if c.shape[0] < 38 or r.shape[0] < 38:
        raise ValueError(f"hmodel needs 38 spheres, got {c.shape[0]} centres, {r.shape[0]} radii")
    kp = np.full((21, 3), np.nan)
    kp[0] = c[list(HMODEL_WRIST)].mean(0)
    for k, s in HMODEL_JOINTS.items():
        kp[k] = c[s]
    for k, (s, before) in HMODEL_TIPS.items():
        d = c[s] - c[before]
        kp[k] = c[s] + r[s] * d / np.linalg.norm(d)
    return kp


def mean_error(pred, truth) -> float:
    """Mean Euclidean distance (mm) between corresponding points (…, 3), over the pairs where
    both are finite; NaN when none is (for the mapped real-frame joints above)."""
    d = np.linalg.norm(np.asarray(pred, float) - np.asarray(truth, float), axis=-1)
    d = d[np.isfinite(d)]
    return float(d.mean()) if d.size else float("nan")
