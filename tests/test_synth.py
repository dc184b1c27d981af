"""Tests of jaxhand.synth: the recording layout, ground truth against the rendered image,
determinism, and the hand's own skeleton."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand import rotations as rot
from jaxhand import synth
from jaxhand.camera import project
from jaxhand.cli import SYNTH_MOTIONS, main
from jaxhand.io import open_recording
from jaxhand.synth import handmesh, motions, scene

N = 3


@pytest.fixture(scope="module")
def rec_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "reach"
    synth.make_recording("reach", out, frames=N, seed=5)
    return out


@pytest.fixture(scope="module")
def open_hand():
    """One ideal frame of the spread hand (abduction, mid-spread), palm to the camera."""
    sc, _ = synth.make_scene(0)
    p = synth.subject_motion_params(sc, 0)
    mf = motions.abduction(1 / 16, p)  # the first full spread
    return sc, mf, synth.render_frame(sc, mf, np.random.default_rng(0))


def test_layout_and_groundtruth(rec_dir):
    g = rec_dir / "groundtruth"
    kp = np.load(g / "keypoints.npy")
    ang = np.load(g / "angles.npy")
    arm = np.load(g / "arm.npy")
    assert kp.dtype == ang.dtype == arm.dtype == np.float32
    assert kp.shape == (N, 21, 3) and ang.shape == (N, 15, 3) and arm.shape == (N, 3, 3)
    assert np.isfinite(kp).all() and (kp[..., 2] > 800).all() and (kp[..., 2] < 2200).all()
    np.testing.assert_allclose(arm[:, 2], kp[:, 0], atol=1e-3)  # the arm's wrist is the wrist
    for a, b in ((0, 1), (1, 2)):  # rigid upper arm and forearm in every frame
        seg = np.linalg.norm(arm[:, b] - arm[:, a], axis=1)
        assert np.ptp(seg) < 0.01 and seg.min() > 200
    header, *rows = (g / "angles.csv").read_text().splitlines()
    assert header.split(",") == ["frame", "t_seconds", *H.ANGLE_COLUMNS]
    assert len(rows) == N
    np.testing.assert_allclose(np.array(rows[1].split(","), float)[2:], ang[1].ravel(), atol=1e-6)
    meta = json.loads((g / "meta.json").read_text())
    assert meta["motion"] == "reach" and meta["seed"] == 5 and meta["frames"] == N
    assert meta["fps"] == 30.0 and 0.88 <= meta["hand_scale"] <= 1.12
    assert meta["sensor"]["sigma_at_1500mm_mm"] == pytest.approx(3.206, abs=1e-3)
    rec = open_recording(rec_dir)
    assert len(rec) == N and rec.has_color
    np.testing.assert_allclose(rec.groundtruth_keypoints(), kp)
    np.testing.assert_allclose(rec.init["keypoints_mm"], kp[0], atol=1e-4)
    for i in range(N):
        depth = rec[i].depth_mm
        hand = cv2.imread(str(g / "hand_mask" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        arm_m = cv2.imread(str(g / "arm_mask" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert hand.dtype == np.uint8 and set(np.unique(hand)) <= {0, 255}
        assert hand.shape == depth.shape
        assert (depth[hand > 0] > 0).all() and (depth[arm_m > 0] > 0).all()
        assert ((hand > 0) <= (arm_m > 0)).all()
        assert 500 < (hand > 0).sum() < 20000
        # hand pixels lie near the keypoints (within a hand length of the palm)
        pts = rec[i].depth_mm[hand > 0]
        assert np.median(pts) == pytest.approx(np.median(kp[i, :, 2]), abs=60)


def test_same_seed_same_bytes(rec_dir, tmp_path):
    again = tmp_path / "again"
    synth.make_recording("reach", again, frames=N, seed=5)
    files = sorted(p.relative_to(rec_dir) for p in rec_dir.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (rec_dir / f).read_bytes() == (again / f).read_bytes(), f
    other = tmp_path / "other"
    synth.make_recording("reach", other, frames=1, seed=6)
    assert (other / "depth/000000.png").read_bytes() != (rec_dir / "depth/000000.png").read_bytes()


def test_keypoints_project_onto_the_rendered_hand(open_hand):
    sc, mf, fr = open_hand
    intr = sc.camera.intrinsics
    kp = fr.keypoints
    uv = project(kp, intr)
    r = fr.rendered
    hand_px = r.hand_pixels(intr)
    # every keypoint's pixel, or (for fingertips, which sit on the skin's end) a pixel next
    # to it, shows the hand's surface in front of the keypoint, less than a finger away
    for k in range(21):
        u, v = np.rint(uv[k]).astype(int)
        rad = 1 if k in H.TIP_KEYPOINTS else 0
        win = slice(v - rad, v + rad + 1), slice(u - rad, u + rad + 1)
        assert hand_px[win].any(), H.KEYPOINT_NAMES[k]
        z = r.depth[win][hand_px[win]]
        assert (z <= kp[k, 2] + 1.0).any(), H.KEYPOINT_NAMES[k]
        assert (z >= kp[k, 2] - 45.0).all(), H.KEYPOINT_NAMES[k]
    # each finger's parts are visible in the labels; the mask covers the hand
    assert (fr.part_pixels[H.FINGER_PARTS[1:, :]] > 5).all()
    assert fr.hand_mask.sum() > 0.6 * hand_px.sum()


def test_groundtruth_angles_are_the_driving_angles(open_hand):
    sc, mf, fr = open_hand
    np.testing.assert_allclose(fr.angles, mf.angles, atol=1e-5)
    # and they are the §2.6.6 angles of the bone frames (child in parent)
    R = fr.rendered.hand.frames
    assert np.all(np.asarray(rot.is_rotation(R)))
    f, a, t, valid = rot.joint_angles(R[H.PARENT[1:]], R[1:])
    assert np.all(np.asarray(valid))
    # the bones run along the frames' x axes, from joint centre to joint centre
    kp = fr.keypoints
    for k in range(5):
        for j in range(3):
            b = kp[H.FINGER_KEYPOINTS[k, j + 1]] - kp[H.FINGER_KEYPOINTS[k, j]]
            axis = R[1 + 3 * k + j][:, 0]
            np.testing.assert_allclose(b / np.linalg.norm(b), axis, atol=1e-6)


def test_hand_scale_and_own_proportions():
    small, _ = synth.make_scene(2, hand_scale=0.9)
    big, _ = synth.make_scene(2, hand_scale=1.1)
    assert big.skeleton.length_mm / small.skeleton.length_mm == pytest.approx(1.1 / 0.9)
    np.testing.assert_allclose(big.skeleton.bones / small.skeleton.bones, 1.1 / 0.9)
    # seeds give different subjects (proportion jitter), and not the tracker's proportions
    a, _ = synth.make_scene(3, hand_scale=1.0)
    b, _ = synth.make_scene(4, hand_scale=1.0)
    assert not np.allclose(a.skeleton.bones, b.skeleton.bones)
    tracker = np.asarray(H.HandShape.default().lengths)[1:].reshape(5, 3)
    assert not np.allclose(a.skeleton.bones, tracker, rtol=0.01)
    # the skin is sphere-mesh pills with tapering radii, not constant-radius cylinders
    sk = a.skeleton
    body = handmesh.pose_hand(sk, np.zeros(3), np.eye(3), np.zeros((15, 3)))
    m = body.mesh
    r = m.radii[m.pills]
    assert (r[:, 0] > r[:, 1]).all()
    with pytest.raises(ValueError, match="scale"):
        synth.make_scene(0, hand_scale=-1.0)


def test_motions_play_whole_movements():
    p = motions.motion_params(np.random.default_rng(0), 185.0)
    assert set(motions.MOTIONS) == set(SYNTH_MOTIONS)
    ab = motions.motion_frames("abduction", 33, p)
    spread = np.array([f.angles[3, 1] - f.angles[12, 1] for f in ab])  # index - little
    peaks = np.sum((spread[1:-1] > spread[:-2]) & (spread[1:-1] >= spread[2:]))
    assert peaks == 4  # four spread-and-close movements
    fast = motions.motion_frames("fast", motions.DEFAULT_FRAMES["fast"], p)
    w = np.array([f.wrist for f in fast])
    speed = np.linalg.norm(np.diff(w, axis=0), axis=1) * 30.0  # mm/s at 30 frames/s
    assert speed.max() > 1200.0
    reach = motions.motion_frames("reach", 20, p)
    balls = np.array([f.ball for f in reach])
    assert np.ptp(balls[:5], axis=0).max() < 1e-9  # on the table until grasped
    assert np.linalg.norm(balls[-1] - balls[0]) > 150.0  # then carried back
    with pytest.raises(ValueError, match="unknown motion"):
        motions.motion_frames("wave", 3, p)


def test_hand_rests_on_the_table_never_through_it():
    """scene.on_table: every frame of the reach keeps the hand (and the held ball) out of the
    table top, the resting hand touches it, and the ball neither jumps nor floats."""
    sc, _ = synth.make_scene(3)
    p = synth.subject_motion_params(sc, 3)
    raw = motions.motion_frames("reach", 60, p)
    new = scene.on_table(sc, raw)
    r = sc.ball_radius_mm
    low_raw = [scene._lowest(sc.skeleton, mf, r) for mf in raw]
    assert min(low_raw) < -10.0  # the keyframes alone would reach through the table
    for mf in new:  # a NumPy check of the lowest hand sphere, independent of _lowest
        mesh = handmesh.pose_hand(sc.skeleton, mf.wrist, mf.palm_rotation, mf.angles).mesh
        hand = mesh.node_label < handmesh.FOREARM_LABEL
        assert (mesh.centres[hand, 2] - mesh.radii[hand]).min() > -1e-6
        if mf.ball_held:
            assert mf.ball[2] - r > -1e-6
    mesh = handmesh.pose_hand(sc.skeleton, new[0].wrist, new[0].palm_rotation,
                              new[0].angles).mesh  # fmt: skip
    hand = mesh.node_label < handmesh.FOREARM_LABEL
    assert abs((mesh.centres[hand, 2] - mesh.radii[hand]).min()) < 1e-6  # resting on it
    balls = np.array([mf.ball for mf in new])
    held = np.array([mf.ball_held for mf in new])
    assert np.allclose(balls[~held, 2], r)  # on the table until grasped
    steps = np.linalg.norm(np.diff(balls, axis=0), axis=1)
    assert steps.max() < 40.0  # carried, no jump at the grasp (60 frames: fast motion)
    g = int(np.argmax(held))
    assert steps[g - 1] < 1e-6  # the grasp frame takes the ball where it lay
    for a, b in zip(raw, new, strict=True):  # only lifted: the same angles and palm
        np.testing.assert_array_equal(a.angles, b.angles)
        assert np.all(b.wrist[:2] == a.wrist[:2]) and b.wrist[2] >= a.wrist[2]
    abd = motions.motion_frames("abduction", 5, p)  # a raised hand is left alone
    for a, b in zip(abd, scene.on_table(sc, abd), strict=True):
        np.testing.assert_array_equal(a.wrist, b.wrist)


def test_scene_confusers_are_in_view(open_hand):
    sc, mf, fr = open_hand
    lab = fr.rendered.label
    L = scene.Labels
    for name in ("TABLE", "FACE", "OTHER_ARM", "UPPER_ARM", "FOREARM", "TORSO", "WALL"):
        assert (lab == getattr(L, name)).sum() > 100, name
    # the table's colour is skin-like: its chrominance near the skin's (YCbCr, §2.2.1)
    col = fr.color.reshape(-1, 3).astype(float)

    def cbcr(c):
        y = c @ [0.299, 0.587, 0.114]
        return np.stack([c[:, 2] - y, c[:, 0] - y], -1)

    skin = cbcr(col[np.isin(lab.ravel(), L.SKIN)]).mean(0)
    table = cbcr(col[lab.ravel() == L.TABLE]).mean(0)
    wall = cbcr(col[lab.ravel() == L.WALL]).mean(0)
    assert np.linalg.norm(table - skin) < 0.5 * np.linalg.norm(wall - skin)
    # the projector's shadow leaves holes beside depth edges (Fig. 2.1)
    assert fr.lost["shadow"].sum() > 500


def test_cli_synth(tmp_path, capsys):
    out = tmp_path / "fast"
    assert main(["synth", "fast", "--out", str(out), "--frames", "2", "--seed", "1",
                 "--hand-scale", "1.05"]) == 0  # fmt: skip
    assert "2 frames" in capsys.readouterr().out
    meta = json.loads((out / "groundtruth" / "meta.json").read_text())
    assert meta["hand_scale"] == 1.05 and meta["motion"] == "fast"
    assert main(["synth", "fast", "--out", str(out), "--frames", "1"]) == 2  # exists
