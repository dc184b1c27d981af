"""Tests of jaxhand.evaluate on hand-made cases, and its distances against brute force."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import evaluate as ev
from jaxhand import hand as H
from jaxhand.camera import Intrinsics
from jaxhand.cli import main
from jaxhand.io import RecordingWriter


def truth(n: int = 4) -> np.ndarray:
    """n frames of a plausible hand: the rest pose's keypoints, moved a little each frame."""
    kp = np.asarray(H.forward_keypoints(H.KinematicPose.rest(), H.HandShape.default()), float)
    return np.stack([kp + [10.0 * i, 0.0, 0.0] for i in range(n)])


def test_known_offset_gives_that_error():
    gt = truth()
    rep = ev.summarize(gt + [3.0, 4.0, 0.0], gt)
    ke = rep["keypoint_error_mm"]
    assert ke["mean"] == pytest.approx(5.0)
    assert all(v == pytest.approx(5.0) for v in ke["per_keypoint"].values())
    assert all(v == pytest.approx(5.0) for v in ke["per_finger"].values())
    assert rep["shares"]["GOOD"] == 1.0
    assert ev.keypoint_errors(gt + [0, 0, 12.0], gt) == pytest.approx(np.full((4, 21), 12.0))


@pytest.mark.parametrize(("offset", "grade"), [(19.0, "GOOD"), (25.0, "OK"), (41.0, "BAD")])
def test_grade_thresholds(offset, grade):
    gt = truth(2)
    grades = ev.grade_frames(gt + [0.0, 0.0, offset], gt)  # along z: no tip nears another
    assert list(grades) == [grade, grade]


def test_tip_on_wrong_finger_is_bad():
    gt = truth(1)
    pred = gt.copy()
    # the index tip lands on the middle fingertip: under 40 mm off, yet on the wrong finger
    pred[0, 8] = gt[0, 12] + [0.0, 0.0, 1.0]
    assert np.linalg.norm(pred[0, 8] - gt[0, 8]) < ev.BAD_MM
    wf = ev.wrong_finger(pred, gt)
    assert wf[0].tolist() == [False, True, False, False, False]
    assert ev.grade_frames(pred, gt)[0] == "BAD"
    # as far off, but out of the hand's plane (still nearest its own tip), is only OK
    pred2 = gt.copy()
    pred2[0, 8] = gt[0, 8] + [0.0, 0.0, 25.0]
    assert not ev.wrong_finger(pred2, gt).any()
    assert ev.grade_frames(pred2, gt)[0] == "OK"


def test_bad_causes_tell_a_far_tip_from_touching_fingertips():
    """Three BAD frames: a thumb tip 50 mm off (far); the index tip on the middle fingertip
    (wrong finger, 20–40 mm off); and, with the true thumb and index tips 6 mm apart, a thumb
    tip 4 mm off towards the index (wrong finger, touching: every keypoint within 20 mm)."""
    gt = truth(4)
    pred = gt.copy()
    pred[0, 4] += [0.0, 0.0, 50.0]
    pred[1, 8] = gt[1, 12] + [0.0, 0.0, 1.0]
    gt[2, 4] = gt[2, 8] + [6.0, 0.0, 0.0]
    pred[2] = gt[2]
    pred[2, 4] = gt[2, 4] - [4.0, 0.0, 0.0]
    grades = ev.grade_frames(pred, gt)
    assert list(grades) == ["BAD", "BAD", "BAD", "GOOD"]
    assert ev.bad_causes(pred, gt) == {"far": 1, "wrong_finger": 2, "touching": 1}
    assert ev.summarize(pred, gt)["bad_causes"] == ev.bad_causes(pred, gt)


def test_missing_and_failed_frames_are_counted():
    gt = truth(5)
    pred = gt[:4].copy()  # frame 4 missing
    pred[1] = np.nan  # frame 1 failed
    pred[2, 3] = np.nan  # one NaN keypoint: failed too
    rep = ev.summarize(pred, gt)
    assert rep["counts"] == {"GOOD": 2, "OK": 0, "BAD": 0, "FAILED": 2, "MISSING": 1}
    assert sum(rep["shares"].values()) == pytest.approx(1.0)
    assert rep["shares"]["MISSING"] == pytest.approx(0.2)
    assert rep["nan_keypoints"] == 22
    assert rep["frames_in_result"] == 4
    assert rep["per_frame"]["grade"] == ["GOOD", "FAILED", "FAILED", "GOOD", "MISSING"]
    assert rep["per_frame"]["mean_error_mm"][4] is None
    with pytest.raises(ValueError, match="frames"):
        ev.summarize(np.concatenate([gt, gt]), gt)


def test_unknown_truth_is_left_out():
    gt = truth(1)
    gt[0, 8] = np.nan
    pred = gt.copy()
    pred[0, 8] = 1e4  # predicted where the truth is unknown: no effect
    assert ev.grade_frames(pred, gt)[0] == "GOOD"


def test_angle_error_wraps():
    gt = np.zeros((2, 15, 3))
    pred = gt + 2 * np.pi - 0.1
    assert ev.angle_errors(pred, gt) == pytest.approx(np.full((2, 15, 3), 0.1))
    rep = ev.summarize(truth(2), truth(2), pred_angles=pred[:1], gt_angles=gt)
    a = rep["angle_error_deg"]
    assert a["mean_free"] == pytest.approx(np.degrees(0.1))
    assert a["frames_with_angles"] == 1


# ----------------------------------------------------------------------------- distances


def _brute_unsigned(points, surface):
    """Distance of each point to the nearest of many surface samples (chunked)."""
    return np.array([np.sqrt(np.min(np.sum((surface - p) ** 2, axis=1))) for p in points])


def _cylinder_surface(half, rho, n=160):
    s = np.linspace(-half, half, n)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    S, A = np.meshgrid(s, a)
    side = np.stack([S, rho * np.cos(A), rho * np.sin(A)], -1).reshape(-1, 3)
    r = np.linspace(0, rho, n // 4)
    Rr, A2 = np.meshgrid(r, a)
    disc = np.stack([np.zeros_like(Rr), Rr * np.cos(A2), Rr * np.sin(A2)], -1).reshape(-1, 3)
    return side, disc


def test_cylinder_and_tip_distance_match_brute_force():
    rng = np.random.default_rng(0)
    half, rho = 20.0, 8.0
    pts = rng.uniform([-35, -20, -20], [35, 20, 20], size=(300, 3))
    side, disc = _cylinder_surface(half, rho)
    cyl = np.concatenate([side, disc + [-half, 0, 0], disc + [half, 0, 0]])
    got = ev._cylinder_sdf(pts, half, rho)
    inside = (np.abs(pts[:, 0]) <= half) & (np.hypot(pts[:, 1], pts[:, 2]) <= rho)
    assert np.array_equal(got < 0, inside)
    np.testing.assert_allclose(np.abs(got), _brute_unsigned(pts, cyl), atol=0.35)
    # distal part: cylinder from -half to half - rho, a hemisphere to +half
    side_t, _ = _cylinder_surface((2 * half - rho) / 2, rho)
    side_t = side_t + [-rho / 2, 0, 0]
    u = rng.normal(size=(20000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    hemi = u[u[:, 0] > 0] * rho + [half - rho, 0, 0]
    tip = np.concatenate([side_t, disc + [-half, 0, 0], hemi])
    got = ev._tip_sdf(pts, half, rho)
    s1 = half - rho
    inside = np.where(
        pts[:, 0] > s1,
        np.linalg.norm(pts - [s1, 0, 0], axis=1) <= rho,
        (pts[:, 0] >= -half) & (np.hypot(pts[:, 1], pts[:, 2]) <= rho),
    )
    assert np.array_equal(got < 0, inside)
    np.testing.assert_allclose(np.abs(got), _brute_unsigned(pts, tip), atol=0.4)


def test_truncated_ellipsoid_distance_matches_brute_force():
    rng = np.random.default_rng(1)
    axes = np.array([60.0, 40.0, 14.0])
    half = 45.0
    # dense surface of the solid: the ellipsoid's band |x| <= half and the two cut discs
    th = np.linspace(0, np.pi, 300)
    ph = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    T, P = np.meshgrid(th, ph)
    e = np.stack([axes[0] * np.cos(T), axes[1] * np.sin(T) * np.cos(P),
                  axes[2] * np.sin(T) * np.sin(P)], -1).reshape(-1, 3)  # fmt: skip
    e = e[np.abs(e[:, 0]) <= half]
    k = np.sqrt(1 - (half / axes[0]) ** 2)
    r = np.sqrt(np.linspace(0, 1, 60))
    R_, P2 = np.meshgrid(r, ph)
    disc = np.stack([np.zeros_like(R_), axes[1] * k * R_ * np.cos(P2),
                     axes[2] * k * R_ * np.sin(P2)], -1).reshape(-1, 3)  # fmt: skip
    surf = np.concatenate([e, disc + [half, 0, 0], disc - [half, 0, 0]])
    pts = rng.uniform(-1.3 * axes, 1.3 * axes, size=(150, 3))
    got = ev._truncated_ellipsoid_sdf(pts, axes, half)
    inside = (np.sum((pts / axes) ** 2, axis=1) < 1) & (np.abs(pts[:, 0]) <= half)
    assert np.array_equal(got < 0, inside)
    np.testing.assert_allclose(np.abs(got), _brute_unsigned(pts, surf), atol=0.6)


def _rest_model():
    shape = H.HandShape.default()
    parts = H.forward(H.KinematicPose.rest(wrist=(0.0, 0.0, 800.0)), shape)
    return parts, shape


def _index_surface_points(parts, shape, lift_mm):
    """Points on the dorsal side of the index proximal phalanx, lifted off it by lift_mm."""
    i = 4
    c = np.asarray(parts.centre[i], float)
    R = np.asarray(parts.rotation[i], float)
    rho = float(shape.radii[i])
    s = np.linspace(-0.3, 0.3, 15) * float(shape.lengths[i])
    return c + s[:, None] * R[:, 0] + (rho + lift_mm) * R[:, 2]


def test_outlier_share_on_and_off_the_model():
    parts, shape = _rest_model()
    on = _index_surface_points(parts, shape, 0.0)
    assert np.abs(ev.model_distance(on, parts, shape)).max() < 1e-3
    assert ev.outlier_share(on, parts, shape) == 0.0
    off = _index_surface_points(parts, shape, 10.0)
    np.testing.assert_allclose(ev.model_distance(off, parts, shape), 10.0, atol=1e-3)
    assert ev.outlier_share(off, parts, shape) == 1.0
    assert ev.outlier_share(np.concatenate([on, off]), parts, shape) == 0.5
    assert np.isnan(ev.outlier_share(np.zeros((0, 3)), parts, shape))


# ----------------------------------------------------------------------------- folders and CLI

SMALL = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5)


def test_evaluate_dirs_and_cli(tmp_path, capsys):
    parts, shape = _rest_model()
    gt = np.stack([np.asarray(H.keypoints(parts, shape), np.float32)] * 3)
    rec = tmp_path / "rec"
    with RecordingWriter(rec, SMALL) as w:
        for _ in range(3):
            w.write(np.full(SMALL.shape, 800.0))
        w.write_groundtruth("keypoints", gt)
        w.write_groundtruth("angles", np.zeros((3, 15, 3), np.float32))
    res = tmp_path / "res"
    res.mkdir()
    pred = gt[:2] + np.float32(6.0)
    np.save(res / "keypoints.npy", pred)
    header = "frame," + ",".join(H.ANGLE_COLUMNS)
    rows = [f"{i}," + ",".join(["0.05"] * 45) for i in range(2)]
    (res / "angles.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    assert main(["evaluate", str(res), str(rec)]) == 0
    printed = capsys.readouterr().out
    assert "MISSING" in printed and "keypoint error" in printed
    rep = json.loads((res / "evaluation.json").read_text())
    assert rep["keypoint_error_mm"]["mean"] == pytest.approx(6.0 * np.sqrt(3), rel=1e-5)
    assert rep["counts"]["MISSING"] == 1 and rep["counts"]["GOOD"] == 2
    assert rep["angle_error_deg"]["mean_all"] == pytest.approx(np.degrees(0.05), rel=1e-5)
    assert rep["angle_error_deg"]["frames_with_angles"] == 2
    assert main(["evaluate", str(tmp_path / "nothing"), str(rec)]) == 2


def test_evaluate_dirs_outlier_share_from_the_hand_mask(tmp_path):
    import cv2

    from jaxhand.camera import depth_to_points

    parts, shape = _rest_model()
    gt = np.stack([np.asarray(H.keypoints(parts, shape), np.float32)] * 2)
    depth = np.full(SMALL.shape, 800.0)
    depth[:, 16:] = 790.0
    rec = tmp_path / "rec"
    with RecordingWriter(rec, SMALL) as w:
        for _ in range(2):
            w.write(depth)
        w.write_groundtruth("keypoints", gt)
    (rec / "groundtruth" / "hand_mask").mkdir(parents=True)
    mask = np.zeros(SMALL.shape, np.uint8)
    mask[8:16, 10:22] = 255
    for i in range(2):
        cv2.imwrite(str(rec / "groundtruth" / "hand_mask" / f"{i:06d}.png"), mask)
    res = tmp_path / "res"
    res.mkdir()
    np.save(res / "keypoints.npy", gt)
    centre = np.stack([np.asarray(parts.centre)] * 2)
    rotation = np.stack([np.asarray(parts.rotation)] * 2)
    centre[1, 3] = np.nan  # frame 1: no model
    np.savez(res / "parts.npz", centre=centre, rotation=rotation)
    rep = ev.evaluate_dirs(res, rec)
    pts = depth_to_points(depth, SMALL)[mask > 0]
    expect = ev.outlier_share(pts, parts, shape)
    assert 0.0 < expect < 1.0  # the plane at 790/800 mm cuts the model (its face at 800 mm)
    assert rep["outlier_share"]["per_frame"] == [pytest.approx(expect), None]
    assert json.loads((res / "evaluation.json").read_text())["outlier_share"]["mean"] == (
        pytest.approx(expect)
    )


finite = st.floats(-200.0, 200.0, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(t=st.tuples(finite, finite, finite), o=st.tuples(finite, finite, finite))
def test_errors_follow_offsets_and_ignore_translations(t, o):
    gt = truth(2)
    pred = gt + np.asarray(o)
    err = ev.keypoint_errors(pred, gt)
    np.testing.assert_allclose(err, np.linalg.norm(o), atol=1e-9)
    moved = ev.keypoint_errors(pred + np.asarray(t), gt + np.asarray(t))
    np.testing.assert_allclose(moved, err, atol=1e-6)
    g = ev.grade_frames(pred, gt)
    assert list(g) == list(ev.grade_frames(pred + np.asarray(t), gt + np.asarray(t)))
    tips = gt[0][np.asarray(H.TIP_KEYPOINTS)]
    apart = min(np.linalg.norm(a - b) for i, a in enumerate(tips) for b in tips[i + 1 :])
    # within GOOD_MM, and no tip nearer another finger's true tip than its own (the wrong-finger
    # criterion: rest pose's neighbouring tips lie ~20 mm apart)
    if np.linalg.norm(o) <= ev.GOOD_MM and np.linalg.norm(o) < apart / 2:
        assert set(g) == {"GOOD"}
    if np.linalg.norm(o) > ev.BAD_MM:
        assert set(g) == {"BAD"}


def test_truncated_ellipsoid_degenerate_points():
    axes = np.array([60.0, 40.0, 14.0])
    # the centre (on every symmetry plane) and points on the axes
    q = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [0.0, 0.0, 20.0], [50.0, 0.0, 0.0]])
    d = ev._truncated_ellipsoid_sdf(q, axes, 45.0)
    th = np.linspace(0, 2 * np.pi, 200001)
    ref = np.min(np.hypot(60.0 * np.cos(th) - 30.0, 14.0 * np.sin(th)))  # in the x-z section
    np.testing.assert_allclose(d[:3], [-14.0, -ref, 6.0], atol=1e-4)
    assert d[3] == pytest.approx(5.0)  # beyond the cut plane x = 45, inside the full ellipsoid


def test_bend_section_scores_the_scored_frames_only():
    """The index DIP of the truth bends 0..50° over 6 frames; the prediction is the truth moved
    by a translation (same bends), but frame 2 FAILED (a NaN thumb keypoint, a wrong index tip)
    and frame 5 MISSING: the bend error is 0 over the scored frames, the truth's range is 50°."""
    from jaxhand.bend import bend_angles

    gt = truth(6)
    dip = H.JOINT_LABELS.index("index_dip")
    for i, a in enumerate(np.radians(np.linspace(0.0, 50.0, 6))):
        d = gt[i, 7] - gt[i, 6]
        d /= np.linalg.norm(d)
        n = np.cross(d, [0.0, 0.0, 1.0])
        n /= np.linalg.norm(n)
        gt[i, 8] = gt[i, 7] + np.linalg.norm(gt[i, 8] - gt[i, 7]) * (np.cos(a) * d + np.sin(a) * n)
    assert np.ptp(bend_angles(gt)[:, dip]) == pytest.approx(50.0)  # it does bend
    pred = gt[:5] + [1.0, 2.0, 3.0]
    pred[2, 3] = np.nan
    pred[2, 8] += [30.0, 0.0, 0.0]
    rep = ev.summarize(pred, gt)
    b = rep["bend"]
    assert b["error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert b["per_joint"]["index_dip"]["range_deg"] == pytest.approx(50.0, abs=1e-6)
    assert b["per_joint"]["index_dip"]["correlation"] == pytest.approx(1.0)
    assert [j for j, v in b["per_joint"].items() if v["moving"]] == ["index_dip"]
    assert b["min_correlation_moving"] == pytest.approx(1.0)
    assert b["per_joint"]["index_pip"]["correlation"] is None  # the truth's PIP is still
    assert "joint bend: error 0.0 deg" in ev.format_report(rep)
    json.dumps(rep, allow_nan=False)  # JSON-ready: no NaN
