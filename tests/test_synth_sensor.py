"""Tests of the Kinect v1 model and the sphere-mesh renderer, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from jaxhand.camera import Intrinsics
from jaxhand.synth.sensor import KinectV1, depth_edges, projector_shadow
from jaxhand.synth.spheremesh import SphereMesh, sample_surface, splat, tangent_planes

K = KinectV1()
SMALL = Intrinsics(width=160, height=120, fx=130.0, fy=130.0, cx=79.5, cy=59.5)


def test_stated_noise_is_the_published_figure():
    # Khoshelham & Oude Elberink 2012: sigma_z = 1.425e-3 z^2 (m), ~4 cm at 5 m
    assert K.sigma_mm(1500.0) == pytest.approx(1.425e-3 * 1.5**2 * 1e3)
    assert K.sigma_mm(5000.0) == pytest.approx(35.6, abs=0.1)
    # resolution 2.85e-3 z^2 (m): one disparity step of 1/8 px at f b = 580 px * 75 mm
    assert K.resolution_mm(1500.0) == pytest.approx(2.85e-3 * 1.5**2 * 1e3, rel=0.01)


def test_measured_noise_at_1p5_m_matches_the_model():
    rng = np.random.default_rng(0)
    # a plane facing the camera, tilted so that its true disparity spans many steps
    z = np.linspace(1450.0, 1550.0, 400)[None, :].repeat(500, axis=0)
    meas = K.quantise(z, rng)
    resid = (meas - z) / K.sigma_mm(z)
    assert np.mean(resid) == pytest.approx(0.0, abs=0.01)
    assert np.std(resid) == pytest.approx(1.0, abs=0.02)
    # the values are quantised in disparity: the steps are the model's resolution
    levels = np.unique(np.round(meas[:, 200], 6))
    steps = np.diff(levels)
    assert np.median(steps) == pytest.approx(K.resolution_mm(1500.0), rel=0.03)


def test_measure_through_the_writer_rounding(tmp_path):
    from jaxhand.io import RecordingWriter, open_recording

    rng = np.random.default_rng(1)
    intr = Intrinsics(width=200, height=150, fx=160.0, fy=160.0, cx=99.5, cy=74.5)
    z = 1450.0 + 100.0 * np.linspace(0, 1, 200)[None, :].repeat(150, axis=0)
    meas, lost = K.measure(z, intr.fx, rng)
    with RecordingWriter(tmp_path / "r", intr) as w:
        w.write(meas)
    d = open_recording(tmp_path / "r")[0].depth_mm
    ok = d > 0
    assert ok[:, :-8].all() and not ok[:, -8:].any()  # only the right border is lost
    resid = (d[ok] - z[ok]) / K.sigma_mm(z[ok])
    assert np.std(resid) == pytest.approx(1.0, abs=0.03)


def test_projector_shadow_beside_the_left_edge():
    z = np.full((20, 200), 2000.0)
    z[:, 100:140] = 1000.0  # a box 1 m away in front of a wall at 2 m
    shadow = projector_shadow(z, 525.0, 75.0)
    width = 525.0 * 75.0 * (1 / 1000.0 - 1 / 2000.0)  # 19.7 px of wall the projector misses
    cols = np.nonzero(shadow[10])[0]
    assert cols.min() >= 100 - np.ceil(width) and cols.max() == 99
    assert len(cols) == pytest.approx(width, abs=1.0)
    assert not shadow[:, 100:].any()


def test_no_data_closer_than_min_range_and_at_edges():
    rng = np.random.default_rng(2)
    z = np.full((40, 60), 1200.0)
    z[:, :20] = 400.0  # too close
    z[10:30, 30:45] = 900.0  # a box: a depth edge around it
    meas, lost = K.measure(z, 100.0, rng)
    assert (meas[:, :20] == 0).all()
    edge, rim = depth_edges(z, K.edge_mm)
    assert edge[10:30, 30].all() and edge[10, 30:45].all() and not edge[15:25, 35:40].any()
    assert (meas[edge] == 0).mean() > 0.3 and (meas[15:25, 35:40] > 0).all()


def test_tangent_planes_touch_all_three_spheres():
    rng = np.random.default_rng(3)
    c = rng.uniform(-20, 20, (3, 3))
    r = np.array([6.0, 5.0, 4.0])
    normals = tangent_planes(c, r)
    for n in normals:
        assert np.linalg.norm(n) == pytest.approx(1.0)
        touch = c + r[:, None] * n  # the tangent points lie in one plane with normal n
        assert np.ptp(touch @ n) == pytest.approx(0.0, abs=1e-9)


def _round_cone_sdf(p, a, b, r1, r2):
    """Exact distance to the hull of spheres (a, r1), (b, r2) (Quilez's sdRoundCone)."""
    ba = b - a
    l2 = ba @ ba
    rr = r1 - r2
    a2 = l2 - rr * rr
    pa = p - a
    y = pa @ ba
    z = y - l2
    x2 = np.sum((pa * l2 - y[:, None] * ba) ** 2, axis=1)
    y2, z2 = y * y * l2, z * z * l2
    k = np.sign(rr) * rr * rr * x2
    return np.where(
        np.sign(z) * a2 * z2 > k,
        np.sqrt(x2 + z2) / l2 - r2,
        np.where(np.sign(y) * a2 * y2 < k, np.sqrt(x2 + y2) / l2 - r1,
                 (np.sqrt(x2 * a2 / l2) + y * rr) / l2 - r1),
    )  # fmt: skip


def _march(sdf, intr, t0=300.0, iters=200):
    """Reference depth by sphere tracing each pixel ray (z = 1 rays, so t is the depth)."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    d = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], -1)
    d = d.reshape(-1, 3)
    n = np.linalg.norm(d, axis=1)
    t = np.full(len(d), t0)
    for _ in range(iters):
        t = t + sdf(d * t[:, None]) / n
    hit = np.abs(sdf(d * t[:, None])) < 1e-3
    return np.where(hit, t, np.inf).reshape(intr.shape)


def test_splatted_pill_matches_sphere_traced_depth():
    a, b = np.array([-15.0, -5.0, 400.0]), np.array([20.0, 8.0, 420.0])
    r1, r2 = 12.0, 7.0
    mesh = SphereMesh(np.stack([a, b]), np.array([r1, r2]), np.array([[0, 1]]),
                      np.zeros((0, 3), int), np.array([1, 2]), np.array([3]),
                      np.zeros(0, int))  # fmt: skip
    surf = sample_surface(mesh, 0.42 * 380.0 / SMALL.fx)
    depth, normal, label = splat(surf, SMALL)
    ref = _march(lambda p: _round_cone_sdf(p, a, b, r1, r2), SMALL)
    both = np.isfinite(depth) & np.isfinite(ref)
    # silhouettes agree to within a pixel ring, depths to a fraction of a mm inside
    n_splat, n_ref = np.isfinite(depth).sum(), np.isfinite(ref).sum()
    assert abs(n_splat - n_ref) < 0.08 * n_ref, (n_splat, n_ref)
    assert (np.isfinite(depth) != np.isfinite(ref)).sum() < 0.1 * n_ref
    interior = both.copy()
    interior[1:-1, 1:-1] &= both[:-2, 1:-1] & both[2:, 1:-1] & both[1:-1, :-2] & both[1:-1, 2:]
    err = np.abs(depth[interior] - ref[interior])
    assert np.median(err) < 0.1 and np.percentile(err, 99) < 1.0
    assert set(np.unique(label[np.isfinite(depth)])) <= {1, 2, 3}
    assert np.allclose(np.linalg.norm(normal[np.isfinite(depth)], axis=1), 1.0)
