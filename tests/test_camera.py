"""Camera: back-projection then projection is the identity; NumPy and JAX versions agree."""

import json

import numpy as np
import pytest

from jaxhand import camera
from jaxhand.camera import KINECT_V1, Intrinsics


def test_roundtrip_pixels():
    rng = np.random.default_rng(0)
    u = rng.uniform(0, 639, 500)
    v = rng.uniform(0, 479, 500)
    z = rng.uniform(500, 4000, 500)
    p = camera.backproject(u, v, z, KINECT_V1)
    uv = camera.project(p, KINECT_V1)
    np.testing.assert_allclose(uv, np.stack([u, v], -1), atol=1e-9)
    np.testing.assert_allclose(p[:, 2], z)


def test_numpy_and_jax_agree():
    rng = np.random.default_rng(1)
    intr = Intrinsics(320, 240, 287.26, 287.26, 160, 120)
    depth = rng.integers(0, 3000, (240, 320)).astype(np.uint16)
    depth[rng.random(depth.shape) < 0.2] = 0
    a = camera.depth_to_points(depth, intr)
    b = np.asarray(camera.depth_to_points_jax(depth.astype(np.float32), intr))
    assert np.array_equal(np.isnan(a[..., 2]), np.isnan(b[..., 2]))
    ok = ~np.isnan(a[..., 2])
    np.testing.assert_allclose(b[ok], a[ok], rtol=1e-5, atol=1e-3)
    pts = a[ok][:1000]
    np.testing.assert_allclose(
        np.asarray(camera.project_jax(pts.astype(np.float32), intr)),
        camera.project(pts, intr),
        atol=2e-3,
    )
    uu, vv = np.meshgrid(np.arange(5.0), np.arange(3.0))
    np.testing.assert_allclose(
        np.asarray(camera.pixel_rays_jax(uu, vv, intr)), camera.pixel_rays(uu, vv, intr), atol=1e-6
    )


def test_depth_units_and_holes():
    intr = Intrinsics(4, 3, 100.0, 100.0, 1.5, 1.0, depth_unit_mm=0.2)
    depth = np.full((3, 4), 5000, np.uint16)
    depth[0, 0] = 0
    p = camera.depth_to_points(depth, intr)
    assert np.isnan(p[0, 0]).all()
    assert p[1, 1, 2] == pytest.approx(1000.0)
    with pytest.raises(ValueError, match="intrinsics say"):
        camera.depth_to_points(np.zeros((4, 4), np.uint16), intr)


def test_points_behind_camera_are_nan():
    uv = camera.project(np.array([[0.0, 0.0, -5.0], [0.0, 0.0, 0.0]]), KINECT_V1)
    assert np.isnan(uv).all()
    assert np.isnan(np.asarray(camera.project_jax(np.array([[1.0, 1.0, -1.0]]), KINECT_V1))).all()


def test_intrinsics_json_roundtrip(tmp_path):
    path = tmp_path / "camera.json"
    KINECT_V1.save(path)
    assert Intrinsics.load(path) == KINECT_V1
    assert json.loads(path.read_text())["fx"] == 525.0
    (tmp_path / "bad.json").write_text('{"width": 640}')
    with pytest.raises(ValueError, match="lack height"):
        Intrinsics.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="focal"):
        Intrinsics(640, 480, 0.0, 525.0, 319.5, 239.5)


def test_scaled_intrinsics_keep_rays():
    half = KINECT_V1.scaled(0.5)
    assert half.shape == (240, 320)
    # the centre of pixel (u, v) at full size lies at ((u + .5) * s - .5) at scale s
    p = camera.backproject(100.0, 200.0, 1000.0, KINECT_V1)
    uv = camera.project(p, half)
    np.testing.assert_allclose(uv, [(100.5) * 0.5 - 0.5, (200.5) * 0.5 - 0.5], atol=1e-9)
