"""HandObservation: the crop, the nearest-data-pixel map of eq. 2.12, and empty frames."""

import numpy as np

from jaxhand.camera import KINECT_V1, backproject
from jaxhand.observation import empty_observation, make_observation


def test_nearest_map_matches_brute_force():
    rng = np.random.default_rng(0)
    depth = np.zeros((480, 640), np.float32)
    mask = np.zeros((480, 640), bool)
    blob = rng.random((60, 60)) < 0.05
    mask[200:260, 300:360] = blob
    depth[mask] = 1500.0
    hp = backproject(330, 230, 1500.0, KINECT_V1)
    obs = make_observation(depth, mask, hp, KINECT_V1, crop_size=96)
    valid = np.asarray(obs.valid)
    assert valid.sum() == blob.sum() == int(obs.n_points)
    rows, cols = np.nonzero(valid)
    near = np.asarray(obs.nearest)
    rr, cc = np.mgrid[0:96, 0:96]
    d2 = (rr[..., None] - rows) ** 2 + (cc[..., None] - cols) ** 2  # brute force
    best = d2.min(-1)
    got = (rr - near[..., 0]) ** 2 + (cc - near[..., 1]) ** 2
    # OpenCV's labelled distance transform runs a 5x5 chamfer mask: exact near the data, within
    # a few per cent of the true nearest distance far from it (documented in observation.py)
    assert np.all(np.sqrt(got) - np.sqrt(best) <= 1.0)
    near_data = best <= 25
    np.testing.assert_array_equal(got[near_data], best[near_data])
    assert valid[near[..., 0], near[..., 1]].all()
    u0, v0 = np.asarray(obs.origin)
    np.testing.assert_array_equal(
        np.asarray(obs.depth), np.where(valid, depth[v0 : v0 + 96, u0 : u0 + 96], 0)
    )


def test_scene_keeps_every_pixel_of_the_crop():
    """``scene`` is the sensor's depth over the whole crop — hand or not; NaN and negative
    depths (no return) become 0."""
    rng = np.random.default_rng(1)
    depth = rng.uniform(800, 2000, (480, 640)).astype(np.float32)
    depth[100:110, 600:640] = np.nan
    depth[120:130, 600:640] = -5.0
    mask = np.zeros((480, 640), bool)
    mask[90:140, 610:630] = True
    obs = make_observation(depth, mask, backproject(620, 115, 1000.0, KINECT_V1), KINECT_V1)
    u0, v0 = (int(a) for a in np.asarray(obs.origin))
    scene, want = np.asarray(obs.scene), depth[v0 : v0 + 128, u0 : u0 + 128]
    ok = np.isfinite(want) & (want > 0)
    np.testing.assert_array_equal(scene[ok], want[ok])
    assert not scene[~ok].any() and (~ok).sum() == 10 * 40 * 2
    hand = np.asarray(obs.depth) > 0
    np.testing.assert_array_equal(np.asarray(obs.depth)[hand], scene[hand])
    assert hand.sum() == (mask[v0 : v0 + 128, u0 : u0 + 128] & ok).sum() > 0


def test_crop_is_clipped_to_the_image_and_centred():
    depth = np.full((480, 640), 1000.0, np.float32)
    mask = np.ones((480, 640), bool)
    obs = make_observation(depth, mask, backproject(5, 470, 1000.0, KINECT_V1), KINECT_V1)
    assert tuple(np.asarray(obs.origin)) == (0, 480 - 128)
    obs = make_observation(depth, mask, backproject(320, 240, 1000.0, KINECT_V1), KINECT_V1)
    assert tuple(np.asarray(obs.origin)) == (320 - 64, 240 - 64)
    assert bool(obs.ok) and obs.crop_size == 128


def test_empty_frame_is_flagged():
    obs = empty_observation([0.0, 0.0, 1000.0], KINECT_V1)
    assert not bool(obs.ok) and int(obs.n_points) == 0
    assert np.isnan(np.asarray(obs.arm)).all()
    obs = make_observation(
        np.zeros((480, 640)), np.ones((480, 640), bool), [np.nan, np.nan, np.nan], KINECT_V1
    )
    assert not bool(obs.ok)
