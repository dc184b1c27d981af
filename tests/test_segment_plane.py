"""Table plane (§2.2.1): a known plane is found and removed; a palm-sized plane is not."""

from __future__ import annotations

import numpy as np
import pytest
from test_segment_scenes import compose, hit_capsule, hit_plane, rays

from jaxhand.camera import KINECT_V1, depth_to_points
from jaxhand.segment import fit_plane, fit_plane_ransac, remove_plane


def _table_scene(height_mm=800.0, tilt_deg=35.0):
    """A table plane seen obliquely from above, and an arm capsule 60+ mm above it."""
    R = rays(KINECT_V1)
    t = np.deg2rad(tilt_deg)
    n = np.array([0.0, -np.cos(t), -np.sin(t)])  # faces the camera (up in the image is −y)
    p0 = np.array([0.0, 0.0, 1500.0]) + 0 * n
    table = hit_plane(R, n, p0)
    arm = hit_capsule(R, p0 + 110 * -n + [-200, 0, 0], p0 + 110 * -n + [150, 0, -100], 40.0)
    depth, lab = compose(table, arm)
    depth[depth > 4000] = 0  # far beyond the sensor's range
    return depth, lab, n, p0


def test_known_plane_removed():
    depth, lab, n, p0 = _table_scene()
    noisy = depth + np.random.default_rng(0).normal(0, 1.5, depth.shape).astype(np.float32)
    noisy[depth == 0] = 0
    fit = remove_plane(noisy, KINECT_V1, rng=np.random.default_rng(1))
    assert fit.plane is not None
    cos = abs(fit.plane.normal @ n)
    assert np.degrees(np.arccos(min(cos, 1.0))) < 0.5
    assert abs(fit.plane.distance(p0)) < 1.0
    table = (lab == 0) & (depth > 0)
    assert fit.mask[table].mean() > 0.99
    assert not fit.mask[lab == 1].any()  # the arm stays
    assert fit.plane.distance(np.zeros(3)) > 0  # oriented towards the camera


@pytest.mark.parametrize("distance", [500.0, 2000.0])
def test_palm_sized_plane_is_kept(distance):
    """A 100 × 90 mm plate is far below the minimum table area at any distance."""
    R = rays(KINECT_V1)
    c = np.array([0.0, 0.0, distance])
    plate = hit_plane(R, [0, 0, -1], c, centre=c, axes=[[1, 0, 0], [0, 1, 0]], half=[50.0, 45.0])
    depth, _ = compose(plate)
    fit = remove_plane(depth, KINECT_V1, rng=np.random.default_rng(0))
    assert fit.plane is None and not fit.mask.any()
    assert 0.7 * 9000 < fit.area_mm2 < 1.3 * 9000  # its area is measured right


def test_ransac_matches_least_squares_on_inliers():
    """RANSAC's plane equals an SVD plane fit (reference) of the true inliers."""
    rng = np.random.default_rng(3)
    u, v = rng.uniform(-300, 300, (2, 2000))
    n = np.array([0.2, -0.9, -0.4])
    n /= np.linalg.norm(n)
    a = np.cross(n, [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    pts = np.array([0, 0, 1500.0]) + u[:, None] * a + v[:, None] * b
    pts += rng.normal(0, 1.0, (2000, 1)) * n
    out = rng.uniform([-500, -500, 500], [500, 500, 2500], (1500, 3))
    plane, inl = fit_plane_ransac(np.vstack([pts, out]), rng=rng)
    ref = fit_plane(pts[np.abs((pts - pts.mean(0)) @ n) < 10])
    assert abs(abs(plane.normal @ ref.normal) - 1) < 1e-4
    assert inl[:2000].mean() > 0.99
    assert inl[2000:].mean() < 0.05


def test_empty_and_tiny_inputs():
    fit = remove_plane(np.zeros(KINECT_V1.shape, np.float32), KINECT_V1)
    assert fit.plane is None and not fit.mask.any()
    plane, inl = fit_plane_ransac(np.zeros((2, 3)))
    assert plane is None and not inl.any()


def test_previous_plane_is_kept_as_candidate():
    depth, _, n, _ = _table_scene()
    first = remove_plane(depth, KINECT_V1, rng=np.random.default_rng(0))
    again = remove_plane(depth, KINECT_V1, iterations=1, previous=first.plane)
    assert again.plane is not None and abs(again.plane.normal @ n) > 0.9999
    pts = depth_to_points(depth, KINECT_V1)
    assert np.nanmax(np.abs(again.plane.distance(pts[again.mask]))) < 10.0


def _floor_and_table():
    """A 0.5 × 0.4 m table top 700 mm above a floor that fills the rest of the view, seen from
    above at 35°; the hand point 150 mm above the table's centre."""
    R = rays(KINECT_V1)
    t = np.deg2rad(35.0)
    n = np.array([0.0, -np.cos(t), -np.sin(t)])  # up, towards the camera
    top = np.array([0.0, 0.0, 1800.0])
    a = np.array([1.0, 0.0, 0.0])
    b = np.cross(n, a)
    table = hit_plane(R, n, top, centre=top, axes=[a, b], half=[250.0, 200.0])
    floor = hit_plane(R, n, top - 700.0 * n)
    depth, lab = compose(table, floor)
    depth[depth > 4000] = 0
    return depth, lab, n, top


def test_table_near_the_hand_not_the_largest_plane():
    """The floor is the largest plane; near the hand point the table is, and it is removed."""
    depth, lab, n, top = _floor_and_table()
    hand = top + 150.0 * n
    far = remove_plane(depth, KINECT_V1, rng=np.random.default_rng(0))
    assert abs(far.plane.distance(top) - 700.0) < 5.0  # the whole image: the floor
    fit = remove_plane(depth, KINECT_V1, rng=np.random.default_rng(0), near=(hand, 500.0))
    assert abs(fit.plane.distance(top)) < 2.0
    assert fit.mask[(lab == 0) & (depth > 0)].mean() > 0.99
    assert not fit.mask[lab == 1].any()
    # a hand point with no pixels near it falls back on the whole image
    away = remove_plane(depth, KINECT_V1, rng=np.random.default_rng(0),
                        near=(np.array([0.0, 0.0, 200.0]), 50.0))  # fmt: skip
    assert abs(away.plane.distance(top) - 700.0) < 5.0
