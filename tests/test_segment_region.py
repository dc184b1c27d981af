"""Arm region (§2.2.2): connected region of a mask, depth segmentation by circular patches."""

from __future__ import annotations

import numpy as np
import pytest
from test_segment_scenes import compose, hit_capsule, hit_ellipsoid, hit_plane, rays

from jaxhand.camera import KINECT_V1, project
from jaxhand.segment import connected_region, nearest_pixel, propagate_patches


def _hand_before_face(distance):
    """Forearm capsule and a flat palm ellipsoid, 150 mm in front of a face-like surface that
    touches them in the image (so that a skin mask would join them)."""
    R = rays(KINECT_V1)
    palm_c = np.array([0.0, -40.0, distance])
    wrist = palm_c + [0.0, 50.0, 0.0]
    elbow = wrist + [-60.0, 240.0, 60.0]
    palm = hit_ellipsoid(R, palm_c, np.eye(3), [42.0, 50.0, 14.0])
    forearm = hit_capsule(R, wrist, elbow, 30.0)
    face = hit_ellipsoid(R, palm_c + [70.0, -30.0, 150.0 + 90.0], np.eye(3), [80.0, 110.0, 90.0])
    wall = hit_plane(R, [0, 0, -1], [0, 0, distance + 1200.0])
    depth, lab = compose(palm, forearm, face, wall)
    return depth, lab, palm_c


@pytest.mark.parametrize("distance", [700.0, 1800.0])
def test_hand_cut_from_face_behind_it(distance):
    depth, lab, palm_c = _hand_before_face(distance)
    cand = lab <= 2  # palm, forearm and face all "skin", and connected in the image
    u, v = project(palm_c + [0, 0, -14.0], KINECT_V1)
    seed = (int(round(v)), int(round(u)))
    assert connected_region(cand, seed)[lab == 2].all()  # the skin region holds the face
    prop = propagate_patches(depth, cand, seed, KINECT_V1)
    arm = (lab == 0) | (lab == 1)
    assert prop.mask[arm].mean() > 0.97
    assert not prop.mask[lab == 2].any()
    assert not prop.mask[lab == 3].any()
    assert len(prop.centres) > 1


def test_chain_follows_the_arm():
    """The thesis's single chain (``branching=False``) steps r along a straight arm."""
    R = rays(KINECT_V1)
    a, b = np.array([0.0, -150.0, 1200.0]), np.array([0.0, 250.0, 1250.0])
    depth, lab = compose(hit_capsule(R, a, b, 35.0))
    u, v = project(a, KINECT_V1)
    prop = propagate_patches(
        depth, lab == 0, (int(v), int(u)), KINECT_V1, radius_mm=60.0, branching=False
    )
    c = prop.centres
    assert len(c) >= 5
    rows = c[:, 0]
    assert np.all(np.diff(rows) > 0)  # monotone along the arm, never back
    z = depth[c[:, 0], c[:, 1]]
    step_mm = np.hypot(np.diff(c[:, 0]), np.diff(c[:, 1])) * z[1:] / KINECT_V1.fx
    assert np.allclose(step_mm, 60.0, rtol=0.08)
    assert prop.mask[lab == 0].mean() > 0.9


def test_path_limit_and_empty_seed():
    R = rays(KINECT_V1)
    depth, lab = compose(hit_plane(R, [0, 0, -1], [0, 0, 1000.0]))  # one big surface
    prop = propagate_patches(
        depth, lab == 0, (240, 320), KINECT_V1, max_path_mm=120.0, expand_surfaces=True
    )
    pts_r = np.nonzero(prop.mask.any(axis=1))[0]
    extent_mm = (pts_r.max() - pts_r.min()) * 1000.0 / KINECT_V1.fy
    assert extent_mm < 2 * (120.0 + 60.0) + 10  # the path limit bounds the flood
    none = propagate_patches(depth, np.zeros_like(lab, bool), (240, 320), KINECT_V1)
    assert not none.mask.any() and len(none.centres) == 0


def test_connected_region_and_nearest_pixel():
    m = np.zeros((50, 50), bool)
    m[5:10, 5:10] = True
    m[30:40, 30:40] = True
    r = connected_region(m, (35, 35))
    assert r.sum() == 100 and not r[5:10, 5:10].any()
    assert not connected_region(m, (0, 0)).any()
    assert nearest_pixel(m, (20.0, 20.0), 20.0) == (30, 30)
    assert nearest_pixel(m, (20.0, 20.0), 5.0) is None
