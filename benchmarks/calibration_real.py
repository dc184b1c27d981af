"""The shape calibration (``jaxhand.calibrate``) on real depth: the 11 hmodel RealSense frames
of one subject, each frame's fitted sphere-mesh (hmodel, Tkach et al. 2016) the pseudo-truth of
the hand's surface. All figures are in mm.

    .venv/bin/python benchmarks/calibration_real.py

* Base shape: ``Tracker.state_from_keypoints`` (``fit_shape=True``, the right hand, as
  ``real_frames.py`` tracks these frames) of the first frame's sphere-mesh keypoints (folder
  ``1``, ``hm_1``; ``evaluate.hmodel_keypoints``), as a user's init.json for that frame would
  give it. Its keypoint-fit residual (mean keypoint distance) is reported.
* Calibration frames: on every frame one default tracker step (``TrackerConfig()`` with
  ``fit_shape=False``, so every frame keeps the base shape) from a start fitted to that frame's
  own sphere-mesh keypoints, the skin model trained on that frame only (as
  ``real_frames.step_from``; one tracker is reused, prepared anew on each frame), then
  ``calibrate.frame_data`` of its observation and tracked part poses. The step's keypoint
  error against the frame's sphere-mesh keypoints is reported; a frame whose step lands more
  than ``FAR_MM`` from them is marked (kept in the calibration and the table, and the means are
  also given without it).
* Calibration: ``calibrate.calibrate`` once over all 11 frames (``CalibrationConfig(frames=11)``,
  its default prior: lengths and attachments held, radii and the palm's width and thickness
  fitted), about the base shape, with the tracker's refinement objective.
* Surface score, per frame, for the base and the calibrated shape: the frame's sphere-mesh
  (``_C.txt``, ``_R.txt``, ``_B.txt``; y flipped to our camera frame, y down) without its
  forearm stub (spheres 34-37's blocks) is sampled ~``SPACING_MM`` apart on every piece
  (``synth.spheremesh.sample_surface``); samples more than 0.5 mm inside the hand's solid are
  dropped, the rest thinned to one a ``SPACING_MM`` cell and kept distal of the wrist plane
  (through the wrist keypoint, normal forearm -> wrist). The model is put in the sphere-mesh's
  pose (``fit.fit_keypoints`` of its keypoints with the shape, ``fit_shape=False``;
  ``calibration.model_distances``) and each sample's signed distance to the model's nearest
  part (positive outside the model) taken. Reported: the mean |distance| (``surface``), its
  mean signed value (positive: the model lies inside the sphere-mesh, too thin), and both on
  the samples the camera sees (``visible``: inside the hand mask, with depth, and within
  ``VISIBLE_TOL_MM`` of the observed depth at their pixel), the part the depth constrains; and
  the posed model's keypoint-fit residual (``pose_fit_mm``).

Writes ``benchmarks/results/real/calibration_real.{md,json}`` and prints the table.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from calibration import INSIDE_MARGIN_MM, SPACING_MM  # noqa: E402 (as the synthetic suites')

VISIBLE_TOL_MM = 3.0
"""A sample is visible when the observed depth at its pixel is this near its depth."""
FAR_MM = 20.0
"""A step whose keypoints are this far (mean) from the frame's sphere-mesh keypoints is marked."""
FOREARM = (34, 35, 36, 37)
"""hmodel's forearm-stub spheres (``evaluate.HMODEL_WRIST`` are 34, 35; 36, 37 further out)."""
NO_SPHERE = 32767
"""``_B.txt``'s third index of a two-sphere block (a pill)."""
BASE_FRAME = "hm_1"
"""The frame whose sphere-mesh keypoints give the base shape (folder ``1``)."""
HAND = "right"
"""The subject's hand in these frames (``real_frames.py``'s truth fits and steps)."""
OUT = ROOT / "benchmarks" / "results" / "real"


# ----------------------------------------------------------------------------- the sphere-mesh


def read_numbers(path: Path) -> np.ndarray:
    """The numbers of one hmodel ``_C/_R/_B.txt``, without the leading count."""
    x = np.loadtxt(path).ravel()
    return x[1:]


def hmodel_mesh(folder: Path):
    """The frame's fitted sphere-mesh in our camera frame (y down) as a ``SphereMesh``: label 0
    the hand's pieces, 1 the forearm stub's (any block with a ``FOREARM`` sphere)."""
    from jaxhand.synth.spheremesh import SphereMesh

    c = read_numbers(folder / "_C.txt").reshape(-1, 3) * [1.0, -1.0, 1.0]
    r = read_numbers(folder / "_R.txt")
    blocks = read_numbers(folder / "_B.txt").reshape(-1, 3).astype(int)
    pills = blocks[blocks[:, 2] == NO_SPHERE][:, :2]
    wedges = blocks[blocks[:, 2] != NO_SPHERE]

    def label(idx):
        return np.isin(idx, FOREARM).any(axis=1).astype(int)

    node = np.isin(np.arange(len(c)), FOREARM).astype(int)
    return SphereMesh(c, r, pills, wedges, node, label(pills), label(wedges))


def mesh_surface(folder: Path, depth: np.ndarray, mask: np.ndarray, intr) -> dict:
    """The sphere-mesh's outer hand surface (module doc): ``points`` (M, 3) mm, our camera
    frame, and whether the camera sees each (``visible`` (M,))."""
    from calibration import inside_solid, thinned

    from jaxhand.synth import handvariation
    from jaxhand.synth.spheremesh import sample_surface

    mesh = hmodel_mesh(folder)
    s = sample_surface(mesh, SPACING_MM)
    p = s.points[s.labels == 0]
    c = mesh.centres
    wrist = c[[34, 35]].mean(0)
    forearm = wrist - c[[36, 37]].mean(0)
    p = p[(p - wrist) @ forearm > 0]
    centres, radii = handvariation.balls(mesh, 1.0, labels=[0])
    p = p[~inside_solid(p, centres, radii, INSIDE_MARGIN_MM)]
    p = p[thinned(p, SPACING_MM)]
    u = np.rint(intr.fx * p[:, 0] / p[:, 2] + intr.cx).astype(int)
    v = np.rint(intr.fy * p[:, 1] / p[:, 2] + intr.cy).astype(int)
    h, w = depth.shape
    on = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    uc, vc = np.clip(u, 0, w - 1), np.clip(v, 0, h - 1)
    z = depth[vc, uc].astype(float)
    seen = on & mask[vc, uc] & (z > 0) & (np.abs(p[:, 2] - z) < VISIBLE_TOL_MM)
    return {"points": p, "visible": seen, "on_mask": on & mask[vc, uc]}


def score(surface: dict, keypoints: np.ndarray, shape) -> dict:
    """The shape's figures on one frame (module doc)."""
    from calibration import model_distances

    d, fit = model_distances(surface["points"], keypoints, shape)
    v = d[surface["visible"]]
    return {"surface": float(np.mean(np.abs(d))), "signed": float(np.mean(d)),
            "visible": float(np.mean(np.abs(v))) if v.size else None,
            "visible_signed": float(np.mean(v)) if v.size else None,
            "pose_fit_mm": fit}  # fmt: skip


# ----------------------------------------------------------------------------- tracking


def track_frame(tracker, item: dict) -> tuple:
    """One step of ``tracker`` on the frame from a start fitted to its sphere-mesh keypoints,
    the skin trained on this frame only (as ``real_frames.step_from``, with this tracker and
    its shape): the ``FrameResult`` and the observation it tracked."""
    rec, frame = item["rec"], item["rec"][item["pos"]]
    init = {"frame": int(frame.index), "keypoints_mm": np.asarray(item["gt21"]).tolist()}
    state = tracker.prepare(rec, init=init, train_skin=False)
    if frame.color is not None and tracker.config.skin_training_frames > 0:
        tracker.segmenter.train_skin([frame])
        tracker.segmenter.set_init(init["keypoints_mm"])
    _, result = tracker.step(state, frame, position=item["pos"])
    return result, tracker.last_observation


# ----------------------------------------------------------------------------- the report


def arrays(shape) -> dict:
    return {k: np.round(v, 3).tolist() for k, v in shape.to_dict().items()}


def shape_summary(base, cal) -> dict:
    """The calibrated radii's common factor and the palm's size against the base, with the
    calibration's deviations (mm; ``Calibration.std``)."""
    rb, rc = np.asarray(base.radii, float)[1:], np.asarray(cal.shape.radii, float)[1:]
    factor = rc / rb
    theta_std = np.asarray(cal.theta_std["log_rad"], float)
    pb, pc = np.asarray(base.palm_axes, float), np.asarray(cal.shape.palm_axes, float)
    ps = np.asarray(cal.std.palm_axes, float)
    return {
        "radius_factor": float(np.exp(np.mean(np.log(factor)))),
        "radius_factor_min": float(factor.min()),
        "radius_factor_max": float(factor.max()),
        "radius_factor_part_std_mean": float(np.mean(theta_std)),
        "radius_std_mm_mean": float(np.mean(np.asarray(cal.std.radii, float)[1:])),
        "finger_radius_mean_mm": [float(rb.mean()), float(rc.mean())],
        "palm_length_mm": [2 * pb[0], 2 * pc[0], 2 * ps[0]],
        "palm_width_mm": [2 * pb[1], 2 * pc[1], 2 * ps[1]],
        "palm_thickness_mm": [2 * pb[2], 2 * pc[2], 2 * ps[2]],
    }


def means(rows: list[dict]) -> dict:
    out = {"frames": len(rows)}
    for key in ("base", "calibrated"):
        out[key] = {}
        for m in ("surface", "signed", "visible", "visible_signed", "pose_fit_mm"):
            vals = [r[key][m] for r in rows if r[key][m] is not None]
            out[key][m] = float(np.mean(vals)) if vals else None
    out["step_error_mm"] = float(np.mean([r["step_error_mm"] for r in rows])) if rows else None
    return out


def _pair(a, b) -> str:
    return "–" if a is None or b is None else f"{a:.2f} → {b:.2f}"


def _signed(a, b) -> str:
    return "–" if a is None or b is None else f"{a:+.2f} → {b:+.2f}"


def markdown(doc: dict) -> str:
    head = ["frame", "step kp err", "points (visible)", "surface dist", "surface signed",
            "visible dist", "visible signed", "pose fit"]  # fmt: skip
    lines = ["# Shape calibration on the hmodel RealSense frames", "",
             "Written by `benchmarks/calibration_real.py` (its doc says what each figure is). "
             f"Base shape: fitted to {doc['base_frame']}'s sphere-mesh keypoints (right hand); "
             "calibrated: `calibrate.calibrate` over all 11 frames, each tracked by one step "
             "from its own sphere-mesh fit. Distances: the frame's sphere-mesh surface to the "
             "model posed on its keypoints, base → calibrated, mm; signed positive where the "
             "model lies inside (too thin); visible: the samples the camera sees. "
             f"\\* step lands > {FAR_MM:.0f} mm from the frame's keypoints.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip

    def row(label, r, extra=""):
        b, c = r["base"], r["calibrated"]
        return ("| " + " | ".join([
            label, extra, _pair(b["surface"], c["surface"]), _signed(b["signed"], c["signed"]),
            _pair(b["visible"], c["visible"]), _signed(b["visible_signed"], c["visible_signed"]),
            _pair(b["pose_fit_mm"], c["pose_fit_mm"])]) + " |")  # fmt: skip

    for r in doc["rows"]:
        mark = " \\*" if r["far"] else ""
        extra = f"{r['step_error_mm']:.1f} | {r['points']} ({r['visible_points']})"
        lines.append(row(r["frame"] + mark, r, extra))
    m = doc["means"]
    lines.append(row("**mean**", m, f"{m['step_error_mm']:.1f} | "))
    if doc["means_near"] is not None:
        n = doc["means_near"]
        lines.append(row(f"mean without \\* ({n['frames']})", n, f"{n['step_error_mm']:.1f} | "))
    s, cal = doc["shape_summary"], doc["calibration"]
    lines += [
        "",
        f"Calibration: cost {cal['cost_before']:.1f} → {cal['cost']:.1f} over frames "
        f"{cal['frames']} ({doc['seconds']['calibrate']:.0f} s).",
        "",
        "| shape | base | calibrated | std |",
        "|---|---|---|---|",
        f"| finger radius factor (geometric mean over 15 parts) | 1 | {s['radius_factor']:.3f} "
        f"(parts {s['radius_factor_min']:.3f}–{s['radius_factor_max']:.3f}) | "
        f"{s['radius_factor_part_std_mean']:.3f} a part (log), "
        f"{s['radius_std_mm_mean']:.2f} mm |",
        f"| finger radius mean, mm | {s['finger_radius_mean_mm'][0]:.2f} | "
        f"{s['finger_radius_mean_mm'][1]:.2f} | |",
    ]
    for key, label in (("palm_length_mm", "palm length (2 × axis 0), mm"),
                       ("palm_width_mm", "palm width (2 × axis 1), mm"),
                       ("palm_thickness_mm", "palm thickness (2 × axis 2), mm")):  # fmt: skip
        a, b, sd = s[key]
        lines.append(f"| {label} | {a:.2f} | {b:.2f} | {sd:.2f} |")
    lines += ["", f"Base keypoint fit ({doc['base_frame']}): mean residual "
              f"{doc['base_fit_mm']:.2f} mm. Step quality per frame in the JSON."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> int:
    import real_frames

    from jaxhand import calibrate
    from jaxhand import hand as H
    from jaxhand.calibrate import CalibrationConfig
    from jaxhand.fit import fit_keypoints
    from jaxhand.tracker import Tracker, TrackerConfig

    t_start = time.perf_counter()
    items = [it for it in real_frames.frames() if it["name"].startswith("hm_")]
    if not items:
        print(f"no hmodel frames under {real_frames.HMODEL}")
        return 1
    intr = items[0]["rec"].intrinsics
    first = next(it for it in items if it["name"] == BASE_FRAME)

    t0 = time.perf_counter()
    fitter = Tracker(TrackerConfig(), shape=H.HandShape.default(handedness=HAND))
    fitter.state_from_keypoints(first["gt21"])
    base = fitter.shape
    base_fit = float(fit_keypoints(np.asarray(first["gt21"], np.float32), base,
                                   fit_shape=False).error_mm)  # fmt: skip
    t_base = time.perf_counter() - t0

    config = dataclasses.replace(TrackerConfig(), fit_shape=False)
    tracker = Tracker(config, shape=base)
    n_points = CalibrationConfig().n_points
    cal_frames, tracked = [], []
    t0 = time.perf_counter()
    for item in items:
        t1 = time.perf_counter()
        result, obs = track_frame(tracker, item)
        parts = H.PartPoses(result.centre, result.rotation)
        cal_frames.append(calibrate.frame_data(obs, parts, tracker.shape, intr, item["pos"],
                                               n_points=n_points))  # fmt: skip
        err = real_frames.error(item, result.keypoints)
        q = {k: (float(v) if np.isscalar(v) else v) for k, v in result.quality.items()
             if k in ("n_points", "outlier_share", "mean_residual_mm", "fit_score",
                      "low_quality", "no_data", "lost")}  # fmt: skip
        tracked.append({"step_error_mm": err, "quality": q, "flags": list(result.flags)})
        print(f"  {item['name']:>6}: step {err:5.1f} mm  ({time.perf_counter() - t1:.1f} s)",
              flush=True)  # fmt: skip
    t_track = time.perf_counter() - t0

    t0 = time.perf_counter()
    cal = calibrate.calibrate(cal_frames, base, tracker.limits, intr, refine=config.step.refine,
                              config=CalibrationConfig(frames=len(cal_frames)))  # fmt: skip
    t_cal = time.perf_counter() - t0
    print(f"calibrated: cost {cal.cost_before:.1f} -> {cal.cost:.1f} ({t_cal:.0f} s)", flush=True)

    t0 = time.perf_counter()
    rows = []
    for item, tr in zip(items, tracked, strict=True):
        folder = Path(item["rec"][item["pos"]].depth_path).parent
        depth = item["rec"][item["pos"]].depth_mm
        mask = cv2.imread(str(folder / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
        surf = mesh_surface(folder, depth, mask, intr)
        rows.append({
            "frame": item["name"],
            **tr,
            "far": bool(tr["step_error_mm"] > FAR_MM),
            "points": int(len(surf["points"])),
            "visible_points": int(surf["visible"].sum()),
            "on_mask_points": int(surf["on_mask"].sum()),
            "base": score(surf, item["gt21"], base),
            "calibrated": score(surf, item["gt21"], cal.shape),
        })  # fmt: skip
    t_score = time.perf_counter() - t0

    near = [r for r in rows if not r["far"]]
    doc = {
        "base_frame": BASE_FRAME,
        "hand": HAND,
        "spacing_mm": SPACING_MM,
        "visible_tol_mm": VISIBLE_TOL_MM,
        "far_mm": FAR_MM,
        "base_fit_mm": base_fit,
        "rows": rows,
        "means": means(rows),
        "means_near": means(near) if len(near) < len(rows) else None,
        "shape_summary": shape_summary(base, cal),
        "calibration": cal.to_dict(),
        "base_shape": arrays(base),
        "calibrated_std_mm": arrays(cal.std),
        "seconds": {
            "base": t_base,
            "track": t_track,
            "calibrate": t_cal,
            "score": t_score,
            "total": time.perf_counter() - t_start,
        },
        "git": real_frames._git(),
    }
    text = markdown(doc)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "calibration_real.md").write_text(text)
    (OUT / "calibration_real.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(text)
    print(f"written to {OUT / 'calibration_real.md'} ({doc['seconds']['total']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
