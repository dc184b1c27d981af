"""The calibration benchmark's pure figures: bone equivalence, the inside test, the report."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import calibration as cb  # noqa: E402 (benchmarks/calibration.py)


def test_the_generator_keypoint_bones_are_its_skeleton_bones():
    from jaxhand.synth import handmesh as hm

    skel = hm.HandSkeleton.make(1.05, jitter=0.03, rng=3)
    rng = np.random.default_rng(0)
    kps = []
    for _ in range(3):  # the bones' lengths do not change with the pose
        angles = np.deg2rad(hm.NEUTRAL_ANGLES_DEG) + rng.uniform(-0.3, 0.3, (15, 3))
        body = hm.pose_hand(skel, rng.normal(size=3) * 50, np.eye(3), angles)
        kps.append(body.keypoints())
    bones = cb.truth_bone_lengths(np.stack(kps))
    np.testing.assert_allclose(bones[:5], np.linalg.norm(skel.base, axis=1), atol=1e-9)
    np.testing.assert_allclose(bones[5:], skel.bones.ravel(), atol=1e-9)
    assert cb.hand_length(bones) == pytest.approx(
        np.linalg.norm(skel.base[2]) + skel.bones[2].sum()
    )


def test_the_model_keypoint_bones_are_its_bone_lengths():
    import jax

    from jaxhand import hand as H

    shape = H.HandShape.default(scale=0.93)
    kp = np.asarray(jax.jit(H.forward_keypoints)(H.KinematicPose.rest(), shape), float)
    np.testing.assert_allclose(cb.truth_bone_lengths(kp[None]), shape.bone_lengths(), atol=1e-3)


def test_length_errors_split_palm_bones_and_phalanges():
    truth = np.full(20, 30.0)
    bones = truth.copy()
    bones[0], bones[7] = 34.0, 28.0
    e = cb.length_errors(bones, truth)
    assert e["len_mean"] == pytest.approx(6.0 / 20) and e["len_max"] == pytest.approx(4.0)
    assert e["len_palm"] == pytest.approx(0.8) and e["len_phalanx"] == pytest.approx(2.0 / 15)


def test_frame_positions_are_even_and_bounded():
    assert cb.frame_positions(100, 5) == [0, 25, 50, 74, 99]
    assert cb.frame_positions(3, 5) == [0, 1, 2]
    assert cb.frame_positions(10, 1) == [0]


def test_inside_solid_matches_the_brute_force_test():
    rng = np.random.default_rng(1)
    centres, radii = rng.uniform(-20, 20, (300, 3)), rng.uniform(1.0, 9.0, 300)
    points = rng.uniform(-30, 30, (3000, 3))
    brute = np.min(np.linalg.norm(points[:, None] - centres[None], axis=-1) - radii, axis=1) < -0.5
    got = cb.inside_solid(points, centres, radii, 0.5)
    assert 0.1 < brute.mean() < 0.9
    np.testing.assert_array_equal(got, brute)


def test_thinned_keeps_one_point_a_cell():
    p = np.array([[0.1, 0.1, 0.1], [0.5, 0.5, 0.5], [2.5, 0.1, 0.1], [0.2, 0.3, 0.4]])
    np.testing.assert_array_equal(cb.thinned(p, 2.0), [0, 2])


def _row(name, surface, start, cal):
    figures = dict.fromkeys(cb.METRICS, 0.0)
    return {"name": name, "surface": surface, "hand_length_mm": 180.0,
            "palm_thickness_mm": 25.0, "finished": True,
            "start": {**figures, "len_mean": start}, "calibrated": {**figures, "len_mean": cal},
            }  # fmt: skip


def test_the_report_pools_over_recordings_and_per_surface():
    rows = [_row("a", "capsules", 2.0, 1.0), _row("b", "spheremesh", 4.0, 1.0),
            _row("c", "capsules", 6.0, 3.0)]  # fmt: skip
    p = cb.pooled(rows)
    assert p["recordings"] == 3 and p["start"]["len_mean"] == pytest.approx(4.0)
    s = cb.by_surface(rows)
    assert s["capsules"]["calibrated"]["len_mean"] == pytest.approx(2.0)
    text = cb.markdown(rows, "dev", Path("runs"), ["d (not finished)"])
    assert "| capsules | 2 | 4.0 → 2.0 |" in text and "Skipped: d (not finished)." in text
    table = [ln for ln in text.splitlines() if ln.startswith("| a ")]
    assert len(table) == 1 and table[0].count("|") == len(cb.COLUMNS) + 5
