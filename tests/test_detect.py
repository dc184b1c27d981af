"""The detector (``jaxhand.detect``): geodesic distances, palm frames, the start library, the motion
cue, candidates and a whole detection on a synthetic frame.

The whole detection runs at the default ``DetectConfig`` on the 3-frame recording that
tests/test_cli_errors.py tracks without init.json (same camera, same configuration), so the
search compiles once for both files.
"""

from __future__ import annotations

import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand.camera import KINECT_V1, backproject
from jaxhand.detect import detect, hand_candidates
from jaxhand.detect.candidates import (
    Candidate,
    geodesic_distance,
    motion_candidate,
    motion_map,
    motion_near,
    workspace_depth,
)
from jaxhand.detect.detector import order_candidates
from jaxhand.detect.library import LIBRARY, library_angles
from jaxhand.detect.palm import palm_axes, palm_frames
from jaxhand.io import open_recording
from jaxhand.synth import make_recording


def _grid_points(depth, intr=KINECT_V1):
    h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    return backproject(uu, vv, depth, intr)


def test_geodesic_distance_on_a_plane_is_the_straight_line_and_bends_round_a_gap():
    depth = np.full((30, 40), 1000.0)
    pts = _grid_points(depth)
    mask = np.ones(depth.shape, bool)
    d = geodesic_distance(pts, mask, [(0, 0)])
    # along a row of a fronto-parallel plane the path is straight: the 3D distance exactly
    assert d[0, 39] == pytest.approx(np.linalg.norm(pts[0, 39] - pts[0, 0]), rel=1e-6)
    # a wall with one gap: the way round it is longer than the straight line through it
    mask[:, 20] = False
    mask[29, 20] = True
    d2 = geodesic_distance(pts, mask, [(0, 19)])
    straight = np.linalg.norm(pts[0, 21] - pts[0, 19])
    assert d2[0, 21] > 20 * straight
    assert np.isinf(geodesic_distance(pts, mask & (np.arange(40) != 20), [(0, 0)])[0, 39])


def test_palm_frames_are_right_handed_rotations_about_the_given_axes():
    axes = palm_axes(np.zeros((3, 3)), wrist=np.zeros(3), forearm=np.array([0.0, -1.0, 0.2]),
                     tip=np.array([100.0, 0.0, 0.0]))  # fmt: skip
    assert axes.shape == (2, 3)
    frames = palm_frames(axes, rolls=8, flexions_deg=(-30.0, 0.0, 30.0))
    assert frames.shape == (2 * 8 * 3, 3, 3)
    for R in frames:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-5)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-5)
    unflexed = frames[1::3]  # flexion 0: the palm's x is the axis itself
    np.testing.assert_allclose(unflexed[:8, :, 0], np.repeat(axes[:1], 8, 0), atol=1e-6)
    # positive flexion tips the palm's x towards its palm side (-z)
    assert float(frames[2][:, 0] @ frames[1][:, 2]) < 0


def test_the_start_library_lies_inside_the_joint_limits():
    lim = H.JointLimits.default()
    angles = library_angles()
    assert angles.shape == (len(LIBRARY), 15, 3)
    assert float(np.max(np.asarray(lim.distance(angles)))) == 0.0


def test_motion_map_sees_a_moving_block_not_noise_or_stillness():
    rng = np.random.default_rng(0)
    still = np.full((60, 80), 900.0, np.float32)
    assert not motion_map([still, still, still]).any()
    frames = []
    for k in range(4):
        d = still.copy()
        d[20:30, 10 + 5 * k : 20 + 5 * k] = 700.0  # a block sliding in front of the wall
        speckle = rng.random(d.shape) < 0.01  # isolated pixels jumping by 100 mm
        frames.append(np.where(speckle, d + 100.0, d).astype(np.float32))
    m = motion_map(frames)
    assert m[20:30, 10:35].sum() > 0
    assert m[45:, :].sum() == 0  # the speckle alone moved nothing
    centre = backproject(22.0, 25.0, 700.0, KINECT_V1)
    far = backproject(70.0, 50.0, 900.0, KINECT_V1)
    assert motion_near(m, frames[0], centre, KINECT_V1, 60.0) > motion_near(
        m, frames[0], far, KINECT_V1, 60.0
    )
    with pytest.raises(ValueError, match="two frames"):
        motion_map([still])


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    path = tmp_path_factory.mktemp("detect") / "abduction"
    make_recording("abduction", path, first=3, seed=1)  # as tests/test_cli_errors.py
    return open_recording(path)


def test_a_candidate_lies_on_the_hand(rec):
    gt = rec.groundtruth_keypoints()[0]
    cands = hand_candidates(rec[0].depth_mm, rec.intrinsics)
    assert cands
    tips = gt[list(H.TIP_KEYPOINTS)]
    nearest = min(float(np.linalg.norm(tips - c.tip, axis=1).min()) for c in cands)
    assert nearest < 30.0


def test_the_pose_search_at_the_hand_finds_it(rec):
    """Given where the hand is (the true palm), the search over palm frames and finger
    configurations lands on it: palm and fingers within a few centimetres (a far candidate or a
    broken search is off by 100s of mm). Which candidate is the hand is the benchmark's
    question (benchmarks/detect_start.py)."""
    gt = rec.groundtruth_keypoints()[0]
    palm = 0.5 * (gt[0] + gt[9])
    found = detect(rec[0], rec.intrinsics, hand="right", hand_point=palm)
    assert found is not None and found.handedness == "right"
    err = np.linalg.norm(found.keypoints - gt, axis=1)
    assert float(err.mean()) < 60.0, err.round(1)
    found_palm = 0.5 * (found.keypoints[0] + found.keypoints[9])
    assert float(np.linalg.norm(found_palm - palm)) < 40.0
    assert 0.0 <= found.outlier_share <= 1.0 and 0.0 <= found.off_silhouette <= 1.0


def test_nothing_to_detect_in_an_empty_scene():
    from jaxhand.io import Frame

    depth = np.full((480, 640), 1000.0, np.float32)  # a wall, nothing in front of it
    frame = Frame(index=0, timestamp=0.0, depth_mm=depth, color=None)
    assert detect(frame, KINECT_V1, hand="right") is None


def test_a_wall_behind_the_subject_is_not_taken_for_the_table():
    """A plane of table size 2 m away with an arm-like bar 1.2 m in front of it (NYU's frames:
    no table, a wall behind the subject): nothing lies within reach above the 'table', so the
    workspace falls back to the nearest surfaces and the bar's end is a candidate."""
    depth = np.zeros((480, 640), np.float32)
    depth[100:400, 120:520] = 2000.0  # a wall facing the camera, about 1.4 × 1.0 m
    depth[200:230, 250:420] = 800.0  # an arm ending in a hand, about 230 × 40 mm
    cands = hand_candidates(depth, KINECT_V1)
    assert cands, "no candidate: the wall was taken for the table"
    ends = [c.tip for c in cands if abs(c.tip[2] - 800.0) < 50.0]
    assert ends and min(abs(t[0] - _grid_points(depth)[215, 419][0]) for t in ends) < 40.0


def test_the_motion_candidate_is_where_the_workspace_moves():
    """A still blob (a face) and a moving one (the hand) in front of a wall: the candidate is
    the moving blob's centre, not the still one, and not the wall behind the hand where the
    depth changes most (a hand moving over the floor changes it by metres)."""
    intr = KINECT_V1
    depth = np.full((480, 640), 1800.0, np.float32)
    v, u = np.mgrid[0:480, 0:640]
    face = (u - 200) ** 2 + (v - 240) ** 2 < 40**2
    hand = (u - 450) ** 2 + (v - 240) ** 2 < 25**2
    depth[face], depth[hand] = 900.0, 950.0
    motion = np.zeros_like(depth)
    motion[hand] = 30.0
    motion[((u - 450) ** 2 + (v - 240) ** 2 < 45**2) & ~hand] = 50.0  # the wall around it
    workspace = workspace_depth(depth, intr)
    cand = motion_candidate(motion, workspace, intr)
    rows, cols = np.nonzero(hand)
    centre = backproject(cols, rows, depth[rows, cols], intr).mean(axis=0)
    assert cand is not None and np.linalg.norm(cand.palm - centre) < 15.0, (cand, centre)
    assert motion_candidate(np.zeros_like(depth), workspace, intr) is None


def test_near_the_last_seen_hand_a_candidate_is_tried_first_whatever_it_moves():
    """``order_candidates``: by motion alone, the swinging arm is tried and the hand at its end,
    moving a tenth as much, is dropped; with the place the hand was last seen, the hand comes
    first and the arm after it; a still wall far away is dropped either way."""

    def cand(x):
        p = np.array([x, 0.0, 700.0])
        return Candidate(tip=p, palm=p, surface=1, geodesic_mm=200.0)

    hand, arm, wall = cand(0.0), cand(-250.0), cand(400.0)
    moves = np.array([6.0, 60.0, 0.0])
    assert order_candidates([hand, arm, wall], moves, 0.25) == [arm]
    near = (np.array([30.0, 0.0, 690.0]), 200.0)
    assert order_candidates([hand, arm, wall], moves, 0.25, near) == [hand, arm]
    assert order_candidates([arm, hand, wall], None, 0.25, near) == [hand, arm, wall]
