"""Arm fit (§2.3.2): a known cylinder pair rendered into depth is recovered to 5 mm and 2°."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_segment_scenes import arm_scene, compose

from jaxhand.camera import KINECT_V1
from jaxhand.segment import ArmModel, fit_arm, point_normals, region_points, segment_distance

MODEL = ArmModel(lower_length_mm=250.0, upper_length_mm=315.0)


def _angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def _fit_scene(distance, elbow_deg, seed=0):
    s = arm_scene(distance=distance, elbow_deg=elbow_deg)
    depth, _ = compose(s["lower"], s["upper"])
    depth = np.round(depth)  # 1 mm depth quantisation, as a Kinect PNG
    rows, cols, pts = region_points(depth, depth > 0, KINECT_V1)
    n, ok = point_normals(depth, rows, cols, KINECT_V1)
    hand = s["wrist"] + MODEL.palm_offset_mm * s["lower_dir"]
    fit = fit_arm(pts[ok], n[ok], hand, model=MODEL, rng=np.random.default_rng(seed))
    return s, fit


@pytest.mark.parametrize(
    ("distance", "elbow_deg"), [(800.0, 90.0), (1200.0, 45.0), (1200.0, 110.0), (1800.0, 70.0)]
)
def test_bent_arm_recovered(distance, elbow_deg):
    s, fit = _fit_scene(distance, elbow_deg)
    assert fit.ok and not fit.straight
    assert np.linalg.norm(fit.elbow - s["elbow"]) < 5.0
    assert np.linalg.norm(fit.wrist - s["wrist"]) < 5.0
    assert _angle_deg(fit.lower_dir, s["lower_dir"]) < 2.0
    assert _angle_deg(fit.upper_dir, s["upper_dir"]) < 2.0
    assert fit.share > 0.9
    assert abs(np.degrees(fit.elbow_flexion) - elbow_deg) < 3.0


def test_straight_arm_uses_hand_point():
    """No bend: e = h − (L_L + palm offset) v (the thesis's straight case)."""
    s, fit = _fit_scene(1200.0, 0.0)
    assert fit.ok and fit.straight
    assert np.linalg.norm(fit.wrist - s["wrist"]) < 5.0
    assert _angle_deg(fit.lower_dir, s["lower_dir"]) < 2.0


def test_too_few_points_fail_cleanly():
    fit = fit_arm(np.zeros((10, 3)), np.tile([0, 0, -1.0], (10, 1)), [0, 0, 1000.0])
    assert not fit.ok and np.all(np.isnan(fit.points))


def test_hand_point_far_from_arm_fails():
    """A hand point nowhere near the end of either cylinder admits no hypothesis."""
    s = arm_scene(distance=1200.0, elbow_deg=90.0)
    depth, _ = compose(s["lower"], s["upper"])
    rows, cols, pts = region_points(depth, depth > 0, KINECT_V1)
    n, ok = point_normals(depth, rows, cols, KINECT_V1)
    fit = fit_arm(pts[ok], n[ok], s["elbow"] + [0, 0, 800.0], model=MODEL)
    assert not fit.ok


def _segment_distance_ref(p, a, v, L):
    """Brute force: minimum over a fine sampling of the segment."""
    t = np.linspace(0, L, 20001)
    q = a[None] + t[:, None] * v[None]
    return np.min(np.linalg.norm(q - p, axis=1))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-200, 200), min_size=3, max_size=3),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
    st.floats(1.0, 300.0),
)
def test_segment_distance_matches_brute_force(p, v, L):
    v = np.asarray(v) / np.linalg.norm(v)
    a = np.array([5.0, -3.0, 2.0])
    d = segment_distance(np.asarray(p), a, v, L)
    assert abs(d - _segment_distance_ref(np.asarray(p), a, v, L)) < 0.02
