"""Point normals (§2.3.1): a known sphere's normals to 2°, against a plain per-pixel SVD."""

from __future__ import annotations

import numpy as np
import pytest
from test_segment_scenes import compose, hit_plane, hit_sphere, rays

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.segment import point_normals, region_points


def _normal_ref(depth, i, j, intr: Intrinsics, k=5, T=200.0, homogeneous=False):
    """The thesis formula for one pixel, written plainly: the window I with the depth gate,
    rows x (centred, or [xᵀ 1] with ``homogeneous``), SVD, last right singular vector."""
    pts = []
    for m in range(i - k, i + k + 1):
        for n in range(j - k, j + k + 1):
            if 0 <= m < depth.shape[0] and 0 <= n < depth.shape[1] and depth[m, n] > 0:
                if abs(float(depth[m, n]) - float(depth[i, j])) < T:
                    z = float(depth[m, n])
                    pts.append([(n - intr.cx) * z / intr.fx, (m - intr.cy) * z / intr.fy, z])
    X = np.array(pts)
    if homogeneous:
        X = np.hstack([X / 1000.0, np.ones((len(X), 1))])  # metres, rows [xᵀ 1]
        p = np.linalg.svd(X)[2][-1]
        nrm = p[:3] / np.linalg.norm(p[:3])
    else:
        nrm = np.linalg.svd(X - X.mean(0))[2][-1]
    z = float(depth[i, j])
    x = np.array([(j - intr.cx) * z / intr.fx, (i - intr.cy) * z / intr.fy, z])
    return -nrm if nrm @ x > 0 else nrm


@pytest.mark.parametrize(("distance", "radius"), [(700.0, 60.0), (1500.0, 100.0)])
def test_sphere_normals_within_2_degrees(distance, radius):
    R = rays(KINECT_V1)
    c = np.array([40.0, -30.0, distance])
    depth, _ = compose(hit_sphere(R, c, radius))
    rows, cols, pts = region_points(depth, depth > 0, KINECT_V1)
    n, ok = point_normals(depth, rows, cols, KINECT_V1)
    true = (pts - c) / radius
    ang = np.degrees(np.arccos(np.clip(np.sum(n * true, 1), -1, 1)))
    # where the surface faces the camera within 40°, every normal is right to 2°; nearer the
    # rim the 11 × 11 plane fit on a curved, foreshortened surface drifts (3–5° at 45–55°)
    facing = np.linalg.norm(true[:, :2], axis=1) < np.sin(np.deg2rad(40.0))
    assert ok[facing].all() and ang[facing].max() < 2.0
    assert np.median(ang[ok]) < 2.0
    assert np.all(np.sum(n[ok] * pts[ok], 1) < 0)  # towards the camera


def test_matches_per_pixel_reference_with_gate():
    """Box-filter normals equal the per-pixel SVD, also at a depth step larger than T."""
    R = rays(KINECT_V1)
    near = hit_sphere(R, [0.0, 0.0, 900.0], 80.0)
    far = hit_plane(R, [0.1, 0.0, -1.0], [0.0, 0.0, 1300.0])
    depth, _ = compose(near, far)
    depth = np.round(depth).astype(np.float32)
    rng = np.random.default_rng(0)
    rows = rng.integers(150, 330, 60)
    cols = rng.integers(230, 410, 60)
    n, ok = point_normals(depth, rows, cols, KINECT_V1)
    ref = np.array([_normal_ref(depth, i, j, KINECT_V1) for i, j in zip(rows, cols, strict=True)])
    assert ok.all()
    assert np.allclose(n, ref, atol=1e-5)


def test_thesis_homogeneous_form_agrees_on_a_plane():
    """On exact planar data the thesis's ‖Xp‖ with rows [xᵀ 1] gives the same normal."""
    R = rays(KINECT_V1)
    depth, _ = compose(hit_plane(R, [0.2, -0.3, -1.0], [0.0, 0.0, 1200.0]))
    rows, cols = np.array([100, 240, 400]), np.array([100, 320, 500])
    n, ok = point_normals(depth, rows, cols, KINECT_V1)
    for k in range(3):
        ref = _normal_ref(depth, rows[k], cols[k], KINECT_V1, homogeneous=True)
        assert np.degrees(np.arccos(min(1.0, n[k] @ ref))) < 0.05


def test_invalid_pixels():
    depth = np.zeros(KINECT_V1.shape, np.float32)
    depth[100, 100:110] = 1000.0  # a single row: collinear points
    n, ok = point_normals(depth, [100, 200], [105, 200], KINECT_V1)
    assert not ok.any() and np.isnan(n).all()
    n, ok = point_normals(depth, [], [], KINECT_V1)
    assert n.shape == (0, 3)
