"""How close the shape calibration (``jaxhand.calibrate``) brings the hand model to the true hand.

Reads the free runs of a suite (one result folder per recording under ``RUNS``, named like the
recordings; e.g. ``accuracy.py --suite dev`` with calibration on) and, for every recording whose
folder holds a ``calibration.json``, compares two shapes with the world's true hand: the start
shape (``run.json``'s ``shape``, fitted to init.json's keypoints) and the calibrated one (the
last calibration event). All figures are in mm.

* Segment lengths. ``HandShape.bone_lengths()`` gives the 20 keypoint bones (``hand.BONES``);
  the truth's are the median over frames of the distance between each bone's two keypoints in
  ``groundtruth/keypoints.npy``. The equivalence is exact on both sides: bones 0-4 run from the
  wrist to each finger's first joint (thumb CMC, finger MCPs; the model's palm attachments, the
  generator's rigid palm), bone 5 + 3k + j is phalanx j of finger k (thumb: metacarpal,
  proximal, distal; fingers: proximal, intermediate, distal), joint centre to joint centre and
  the distal one joint to fingertip (model part 1 + 3k + j; generator ``HandSkeleton.bones``).
  Reported: mean and max absolute error over the 20 bones, and the means over the 5 palm bones
  and the 15 phalanges; also the hand length's error (wrist -> middle MCP plus the middle
  finger's phalanges, on both sides) and the palm thickness's (the model palm ellipsoid's
  2 × ``palm_axes[2]``, through its centre, against the world's ``palm_thickness_mm``, the
  generator's thickness through the palm centre; the two sections are close, not the same).
* Surface. At K evenly spaced frames the true hand surface is sampled (see below), the model is
  put in the true pose (``fit.fit_keypoints`` of that frame's true keypoints with the shape,
  ``fit_shape=False``) and each true surface point's signed distance to the model's nearest part
  surface (``model_distance.part_distances``; positive outside the model) is taken. Reported:
  the mean |distance| over all points of the K frames, its mean signed value (positive: the model
  lies inside the true skin, too thin), the same on the palm's and on the fingers' points, and
  on the points the camera sees (``visible``); and the posed model's mean keypoint distance to
  the true keypoints (``pose_fit_mm``: what the shape's lengths leave of the pose).

The true surface at frame t is the world's own: ``World.scene()``, the motion frames as
``World``'s recording makes them (``scene.on_table`` of ``motions.motion_frames``), and
``scene.render`` of frame t (as ``synth.write_recording`` does, so the wrist is moved into the
arm's reach as in the recording; checked against the recording's keypoints). Its hand
sphere-mesh (camera frame) is sampled ~2 mm apart on every piece (``spheremesh.sample_surface``);
samples of the hand's labels only (parts 0-15; the forearm piece, label 16, dropped) that lie
inside the solid by more than 0.5 mm (another piece's interior) are dropped, the rest thinned to
one a 2 mm cell (so every area counts alike) and kept distal of the wrist plane (normal elbow ->
wrist, as ``groundtruth/hand_mask``). A point is visible where the ideal render's nearest
surface at its pixel is a hand part and the point lies at most 3 mm behind that surface's
tangent plane (so the ball, the arm and the other fingers occlude).

    .venv/bin/python benchmarks/calibration.py --suite dev --runs DIR [--suite-out /tmp/suites] \
        [--out OUTDIR] [--only SEEDS] [--frames-per-recording 5] [--include-unfinished] \
        [--make N [--hypotheses D,T,P]]

With ``--make N`` a recording without a calibration in DIR is first calibrated as ``jaxhand
calibrate`` does (its first N frames tracked, the frames chosen among them), so the shapes can
be scored without tracking whole recordings.

writes ``OUT/calibration_SUITE.{md,json}`` (default OUT ``benchmarks/results/suites``): a row per
recording (surface model, hand length and palm thickness from the world's factors, the errors
of the start and calibrated shapes), pooled means over the recordings, and the means per
surface model; the JSON adds every figure above and both shapes' bone lengths. Runs not
finished (``run.json``'s ``finished``) are skipped unless asked for; ``--suite-out`` defaults,
as for ``accuracy.py``, to where ``suites.py --make`` writes (``benchmarks/results/suites``).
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

SPACING_MM = 2.0
"""Spacing of the true surface's samples."""
INSIDE_MARGIN_MM = 0.5
"""A sample this far inside the true solid lies on a hidden piece and is dropped."""
VISIBLE_TOL_MM = 3.0
"""A sample is visible when the render's nearest hand surface at its pixel is this near."""
HAND_LABELS = 16
"""Labels 0..15 are the hand's parts (``scene.Labels``); 16 the forearm piece."""
MIDDLE_BONES = (2, 11, 12, 13)
"""Wrist -> middle MCP, then the middle finger's phalanges: their sum is the hand length."""
METRICS = ("len_mean", "len_max", "len_palm", "len_phalanx", "hand_length_err", "palm_err", "surf",
           "surf_signed", "surf_palm", "surf_fingers", "visible", "pose_fit_mm")  # fmt: skip
"""The per-shape figures a row holds (module doc), each for ``start`` and ``calibrated``."""


# ----------------------------------------------------------------------------- lengths


def truth_bone_lengths(keypoints: np.ndarray) -> np.ndarray:
    """(20,) median over frames of each ``hand.BONES`` bone's length in keypoints (T, 21, 3)."""
    from jaxhand.hand import BONES

    kp = np.asarray(keypoints, float)
    d = np.linalg.norm(kp[:, BONES[:, 1]] - kp[:, BONES[:, 0]], axis=-1)
    return np.nanmedian(d, axis=0)


def length_errors(bones: np.ndarray, truth: np.ndarray) -> dict:
    """Absolute bone-length errors (mm): mean and max over the 20 bones, mean over the 5 palm
    bones and over the 15 phalanges."""
    err = np.abs(np.asarray(bones, float) - np.asarray(truth, float))
    return {"len_mean": float(err.mean()), "len_max": float(err.max()),
            "len_palm": float(err[:5].mean()), "len_phalanx": float(err[5:].mean())}  # fmt: skip


def hand_length(bones: np.ndarray) -> float:
    """Wrist to the middle fingertip along the middle finger's bones (mm)."""
    return float(np.sum(np.asarray(bones, float)[list(MIDDLE_BONES)]))


def frame_positions(n: int, k: int) -> list[int]:
    """``k`` frames evenly spaced over ``n`` (first and last included; fewer when n < k)."""
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, max(1, min(k, n)))})


# ----------------------------------------------------------------------------- the true surface


def inside_solid(points, centres, radii, margin: float, width: float = 1.0) -> np.ndarray:
    """(M,) bool: each point lies inside the union of the balls (centres (B, 3), radii (B,)) by
    more than ``margin`` (exact; a k-d tree per ``width`` mm band of radii)."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, float).reshape(-1, 3)
    c_all, r_all = np.asarray(centres, float), np.asarray(radii, float)
    out = np.zeros(len(p), bool)
    for lo in np.arange(r_all.min(), r_all.max() + width, width):
        sel = (r_all >= lo) & (r_all < lo + width)
        todo = np.nonzero(~out)[0]
        if not sel.any() or not len(todo):
            continue
        c, r = c_all[sel], r_all[sel]
        near, far = r.min() - margin, r.max() - margin  # surely inside / maybe inside
        if far <= 0:
            continue
        tree = cKDTree(c)
        d, _ = tree.query(p[todo], k=1, distance_upper_bound=far)
        out[todo[d < near]] = True
        maybe = todo[(d >= near) & (d < far)]
        for i, js in zip(maybe, tree.query_ball_point(p[maybe], far), strict=True):
            js = np.asarray(js, int)
            out[i] = bool(np.any(np.linalg.norm(c[js] - p[i], axis=1) < r[js] - margin))
    return out


def thinned(points: np.ndarray, cell: float) -> np.ndarray:
    """Indices of one point per ``cell`` mm cube (the first), in order."""
    keys = np.floor(np.asarray(points, float) / cell).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def hand_surface(rendered, intr) -> dict:
    """The true hand surface of one rendered frame (``scene.Rendered``, camera frame): its
    ``points`` (M, 3) mm, their part ``labels`` (M,) and whether each is ``visible`` (M,)."""
    from jaxhand.synth import handvariation
    from jaxhand.synth.spheremesh import sample_surface

    mesh = rendered.hand.mesh
    s = sample_surface(mesh, SPACING_MM)
    hand = s.labels < HAND_LABELS
    p, lab = s.points[hand], s.labels[hand]
    distal = (p - rendered.hand.wrist) @ rendered.forearm_dir > 0
    p, lab = p[distal], lab[distal]
    centres, radii = handvariation.balls(mesh, 1.0)
    outer = ~inside_solid(p, centres, radii, INSIDE_MARGIN_MM)
    p, lab = p[outer], lab[outer]
    keep = thinned(p, SPACING_MM)
    p, lab = p[keep], lab[keep]
    u = np.rint(intr.fx * p[:, 0] / p[:, 2] + intr.cx).astype(int)
    v = np.rint(intr.fy * p[:, 1] / p[:, 2] + intr.cy).astype(int)
    h, w = rendered.depth.shape
    on = (u >= 0) & (u < w) & (v >= 0) & (v < h) & (p[:, 2] > 0)
    uc, vc = np.clip(u, 0, w - 1), np.clip(v, 0, h - 1)
    # the rendered surface's tangent plane at the pixel, met by the ray through the point
    centre = np.stack([(uc - intr.cx) / intr.fx, (vc - intr.cy) / intr.fy, np.ones(len(p))], -1)
    n = rendered.normal[vc, uc]
    ray = p / p[:, 2:3]
    with np.errstate(invalid="ignore", divide="ignore"):
        plane = np.sum(n * centre, -1) * rendered.depth[vc, uc] / np.sum(n * ray, -1)
    z = np.where(np.abs(np.sum(n * ray, -1)) > 0.2, plane, rendered.depth[vc, uc])
    seen_label = rendered.label[vc, uc]
    seen = on & (p[:, 2] < z + VISIBLE_TOL_MM) & (seen_label >= 0)
    seen &= seen_label < HAND_LABELS
    return {"points": p, "labels": lab, "visible": seen}


def true_surfaces(world, positions: list[int], keypoints: np.ndarray) -> dict[int, dict]:
    """The true hand surface (:func:`hand_surface`) at each frame of ``positions``, frame t
    rendered from the world's motion as its recording was (module doc); raises when the posed
    hand's keypoints do not match the recording's ``keypoints`` (T, 21, 3)."""
    from jaxhand.synth import motions, scene, subject_motion_params

    sc = world.scene()
    params = subject_motion_params(sc, world.seed)
    mfs = scene.on_table(sc, motions.motion_frames(world.motion, world.frames, params))
    still = scene.backdrop(sc)
    out = {}
    for t in positions:
        mf = mfs[t]
        r = scene.render(sc, mf.wrist, mf.palm_rotation, mf.angles, mf.ball, still=still,
                         ball_held=mf.ball_held)  # fmt: skip
        off = float(np.max(np.abs(r.hand.keypoints() - keypoints[t])))
        if not off < 0.1:
            raise RuntimeError(f"w{world.seed} frame {t}: the re-posed hand is {off:.2f} mm "
                               "from the recording's keypoints")  # fmt: skip
        out[t] = hand_surface(r, sc.camera.intrinsics)
    return out


# ----------------------------------------------------------------------------- the model


def model_distances(points: np.ndarray, keypoints: np.ndarray, shape) -> tuple[np.ndarray, float]:
    """(M,) signed distance (mm, positive outside) of ``points`` to the model of ``shape`` in
    the pose that best fits the true ``keypoints`` (21, 3) with that shape, and that pose's
    mean keypoint distance to them (mm)."""
    from jaxhand import hand as H
    from jaxhand.fit import fit_keypoints
    from jaxhand.model_distance import part_distances

    fit = fit_keypoints(np.asarray(keypoints, np.float32), shape, fit_shape=False)
    parts = H.forward(fit.pose, shape)
    return part_distances(points, parts, shape).min(axis=1), float(fit.error_mm)


def surface_errors(surfaces: dict[int, dict], keypoints: np.ndarray, shape) -> dict:
    """Mean |distance| (and signed) of the true surface points of every frame to the model of
    ``shape`` posed there: all points, the palm's, the fingers', the visible ones; and the
    posed model's mean keypoint error (mm)."""
    d, lab, seen, fit = [], [], [], []
    for t, s in surfaces.items():
        dist, err = model_distances(s["points"], keypoints[t], shape)
        d.append(dist)
        fit.append(err)
        lab.append(s["labels"])
        seen.append(s["visible"])
    d, lab, seen = np.concatenate(d), np.concatenate(lab), np.concatenate(seen)

    def mean_abs(mask):
        return float(np.mean(np.abs(d[mask]))) if mask.any() else None

    every = np.ones(len(d), bool)
    return {"surf": mean_abs(every), "surf_signed": float(np.mean(d)),
            "surf_palm": mean_abs(lab == 0), "surf_fingers": mean_abs(lab > 0),
            "visible": mean_abs(seen), "pose_fit_mm": float(np.mean(fit))}  # fmt: skip


# ----------------------------------------------------------------------------- a recording


def read_json(path: Path):
    """The JSON at ``path``, or None when it is missing or half written."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def score_recording(world, rec: Path, out: Path, k: int) -> dict:
    """One recording's row: its factors and the start and calibrated shapes' figures."""
    import suites

    from jaxhand.hand import HandShape
    from jaxhand.run import shape_from_run

    run = read_json(out / "run.json")
    events = read_json(out / "calibration.json")
    start = shape_from_run(run)
    calibrated = HandShape.from_dict(events[-1]["shape"], side=start.side)
    keypoints = np.load(rec / "groundtruth" / "keypoints.npy").astype(float)
    truth = truth_bone_lengths(keypoints)
    positions = frame_positions(len(keypoints), k)
    surfaces = true_surfaces(world, positions, keypoints)
    row = {
        "name": suites.name(world),
        "seed": world.seed,
        "surface": world.hand["surface"],
        "hand_length_mm": float(world.hand["hand_length_mm"]),
        "palm_thickness_mm": float(world.hand["palm_thickness_mm"]),
        "finished": bool(run.get("finished")),
        "events": len(events),
        "calibrated_from": [e.get("from_position") for e in events],
        "frames": positions,
        "points": int(sum(len(s["points"]) for s in surfaces.values())),
        "visible_points": int(sum(int(s["visible"].sum()) for s in surfaces.values())),
        "truth_bones_mm": truth.round(2).tolist(),
        "truth_hand_length_mm": hand_length(truth),
    }
    for key, shape in (("start", start), ("calibrated", calibrated)):
        bones = np.asarray(shape.bone_lengths(), float)
        palm = 2.0 * float(shape.palm_axes[2])  # the ellipsoid's thickness through its centre
        row[key] = {
            **length_errors(bones, truth),
            "hand_length_err": abs(hand_length(bones) - row["truth_hand_length_mm"]),
            "palm_err": abs(palm - row["palm_thickness_mm"]),
            **surface_errors(surfaces, keypoints, shape),
            "hand_length_mm": hand_length(bones),
            "palm_thickness_mm": palm,
            "bones_mm": bones.round(2).tolist(),
        }
    return row


# ----------------------------------------------------------------------------- the report


def pooled(rows: list[dict]) -> dict:
    """Means over ``rows`` of every figure (``METRICS``) of each shape; None where none has it."""
    out = {"recordings": len(rows)}
    for key in ("start", "calibrated"):
        out[key] = {}
        for m in METRICS:
            vals = [r[key][m] for r in rows if r[key].get(m) is not None]
            out[key][m] = float(np.mean(vals)) if vals else None
    return out


def by_surface(rows: list[dict]) -> dict:
    """:func:`pooled` of the rows of each surface model."""
    return {s: pooled([r for r in rows if r["surface"] == s])
            for s in sorted({r["surface"] for r in rows})}  # fmt: skip


def _pair(row: dict, m: str) -> str:
    a, b = row["start"].get(m), row["calibrated"].get(m)
    if a is None or b is None:
        return "–"
    return f"{a:.1f} → {b:.1f}"


COLUMNS = (("len_mean", "length err mean"), ("len_max", "length err max"),
           ("palm_err", "palm thickness err"), ("surf", "surface dist"),
           ("surf_signed", "surface signed"), ("visible", "visible dist"))  # fmt: skip
"""The table's start → calibrated columns: (figure, heading)."""


def markdown(rows: list[dict], suite: str, runs: Path, skipped: list[str]) -> str:
    """The report: a row per recording, the pooled means and the means per surface model."""
    head = ["recording", "surface", "HL mm", "palm mm", *(h for _, h in COLUMNS)]
    lines = [
        f"# Shape calibration on the {suite} suite",
        "",
        f"Runs: `{runs}`. Start shape (run.json `shape`) → calibrated shape (last event of "
        "calibration.json), mm. Length errors: |bone length − the true keypoints' median| over "
        "the 20 keypoint bones. Palm thickness err: |the palm ellipsoid's thickness − the "
        "world's palm thickness|. Surface dist: mean absolute distance of the true hand "
        "surface (at the frames listed in the JSON) to the model posed on the true keypoints; "
        "signed: its mean, positive when the model lies inside the true skin; visible dist: on "
        "the points the camera sees.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        cells = [r["name"] + ("" if r["finished"] else " *"), r["surface"],
                 f"{r['hand_length_mm']:.0f}", f"{r['palm_thickness_mm']:.1f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells + [_pair(r, m) for m, _ in COLUMNS]) + " |")
    groups = [("all", pooled(rows))] + list(by_surface(rows).items())
    lines += ["", "Means over recordings (start → calibrated):", "",
              "| recordings | n | " + " | ".join(h for _, h in COLUMNS) + " |",
              "|" + "---|" * (len(COLUMNS) + 2)]  # fmt: skip
    for label, p in groups:
        lines.append(f"| {label} | {p['recordings']} | "
                     + " | ".join(_pair(p, m) for m, _ in COLUMNS) + " |")  # fmt: skip
    if any(not r["finished"] for r in rows):
        lines += ["", "\\* run not finished: its last calibration so far."]
    if skipped:
        lines += ["", "Skipped: " + "; ".join(skipped) + "."]
    return "\n".join(lines) + "\n"


def make_calibration(rec: Path, out: Path, track: int, hypotheses: str | None) -> None:
    """Calibrate ``rec`` as ``jaxhand calibrate`` does (the first ``track`` frames tracked, the
    frames chosen among them) into ``out``: a run.json with the start's shape and a
    calibration.json with the one calibration, as a tracking run with calibration writes."""
    from jaxhand.calibrate import calibrate_recording
    from jaxhand.tracker import TrackerConfig

    cfg = TrackerConfig()
    if hypotheses:
        cfg = TrackerConfig.with_hypotheses(*(int(x) for x in hypotheses.split(",")))
    t0 = time.perf_counter()
    cal, base, _ = calibrate_recording(rec, track=track, config=cfg, progress=False)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps({"shape": base.to_dict(),
                                              "handedness": base.handedness,
                                              "finished": True}) + "\n")  # fmt: skip
    (out / "calibration.json").write_text(
        json.dumps([{**cal.to_dict(), "from_position": track}]) + "\n")  # fmt: skip
    print(f"{rec.name}: calibrated from frames {list(cal.positions)} in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip


def main(argv=None) -> int:
    import suites

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", choices=tuple(suites.SEEDS), required=True)
    ap.add_argument("--runs", type=Path, required=True, help="folder of one result per recording")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites",
                    help="where the recordings were made (suites.py --make)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--only", help="comma-separated recording names or seeds")
    ap.add_argument("--frames-per-recording", type=int, default=5, help="K surface frames")
    ap.add_argument("--include-unfinished", action="store_true",
                    help="also score runs still going (their last calibration so far)")  # fmt: skip
    ap.add_argument("--make", type=int, default=None, metavar="N",
                    help="first calibrate each recording without one into RUNS (jaxhand "
                    "calibrate: tracked N frames, the default configuration)")  # fmt: skip
    ap.add_argument(
        "--hypotheses",
        default=None,
        metavar="D,T,P",
        help="with --make: the tracking's hypothesis counts (default 20,5,81)",
    )
    args = ap.parse_args(argv)
    if args.frames_per_recording < 1:
        ap.error("--frames-per-recording must be at least 1")

    rows, skipped = [], []
    for world in suites.selected(args.suite, args.only):
        name = suites.name(world)
        out, rec = args.runs / name, args.suite_out / "recordings" / args.suite / name
        if args.make and not (out / "calibration.json").exists() and rec.exists():
            make_calibration(rec, out, args.make, args.hypotheses)
        run = read_json(out / "run.json")
        if run is None or read_json(out / "calibration.json") is None:
            skipped.append(f"{name} ({'no calibration' if run else 'no run'})")
            continue
        if not run.get("finished") and not args.include_unfinished:
            skipped.append(f"{name} (not finished)")
            continue
        if not (rec / "groundtruth" / "keypoints.npy").exists():
            skipped.append(f"{name} (no recording under {rec.parent})")
            continue
        rows.append(score_recording(world, rec, out, args.frames_per_recording))
        r = rows[-1]
        print(f"{name}: length {_pair(r, 'len_mean')} mm, surface {_pair(r, 'surf')} mm",
              flush=True)  # fmt: skip
    text = markdown(rows, args.suite, args.runs, skipped)
    doc = {"suite": args.suite, "runs": str(args.runs), "frames_per_recording":
           args.frames_per_recording, "spacing_mm": SPACING_MM, "rows": rows,
           "pooled": pooled(rows), "by_surface": by_surface(rows), "skipped": skipped}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"calibration_{args.suite}.md").write_text(text)
    (args.out / f"calibration_{args.suite}.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(text)
    return 0 if rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
