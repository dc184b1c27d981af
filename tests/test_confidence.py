"""Keypoint confidence (jaxhand.confidence): the expected silhouette against a brute-force
ray march, the support of a part seen, hidden and missed, and the frame flags."""

import numpy as np
import pytest

from jaxhand import confidence as C
from jaxhand import hand as H
from jaxhand import model_distance as M
from jaxhand import rotations as rot
from jaxhand.camera import Intrinsics, backproject
from jaxhand.model_distance import part_distances

INTR = Intrinsics(fx=575.0, fy=575.0, cx=160.0, cy=120.0, width=320, height=240)
SHAPE = H.HandShape.default()


def _alone(part: int, centre, rotation) -> H.PartPoses:
    """Part poses with ``part`` at (centre, rotation) and every other part far off to the side
    (outside the image, so it neither hides nor is hit by the rays)."""
    c = np.tile(np.array([5000.0, 0.0, 600.0]), (H.N_PARTS, 1))
    R = np.tile(np.eye(3), (H.N_PARTS, 1, 1))
    c[part], R[part] = centre, rotation
    return H.PartPoses(c, R)


def _ray_march(parts: H.PartPoses, part: int, step: float = 0.5):
    """(pixel count, front-surface points) of ``part``'s silhouette by marching every pixel's
    ray through depth and testing the part's signed distance: independent of the area formula."""
    z0 = float(parts.centre[part][2])
    u, v = np.meshgrid(np.arange(INTR.width), np.arange(INTR.height))
    centre_px = (INTR.fx * parts.centre[part][0] / z0 + INTR.cx,
                 INTR.fy * parts.centre[part][1] / z0 + INTR.cy)  # fmt: skip
    box = (np.abs(u - centre_px[0]) < 70) & (np.abs(v - centre_px[1]) < 70)
    u, v = u[box], v[box]
    depths = np.arange(z0 - 60, z0 + 60, step)
    hit = np.zeros(len(u), bool)
    front = np.full(len(u), np.nan)
    c, R = np.asarray(parts.centre[part]), np.asarray(parts.rotation[part])
    L, rho = float(SHAPE.lengths[part]), float(SHAPE.radii[part])
    for z in depths:
        q = (backproject(u, v, np.full(len(u), z), INTR) - c) @ R
        if part == 0:  # inside the ellipsoid and between the cut planes
            axes = np.asarray(SHAPE.palm_axes, float)
            d = np.where((np.sum((q / axes) ** 2, axis=1) < 1) & (np.abs(q[:, 0]) <= L / 2), -1, 1)
        elif part in H.DISTAL_PARTS:
            d = M._tip_sdf(q, L / 2, rho)
        else:
            d = M._cylinder_sdf(q, L / 2, rho)
        inside = d < 0
        new = inside & ~hit
        front[new] = z
        hit |= inside
    pts = backproject(u[hit], v[hit], front[hit], INTR)
    return int(hit.sum()), pts


@pytest.mark.parametrize(
    ("part", "axis_angle"),
    [
        (2, (0.0, 0.0, 0.0)),  # a middle phalanx across the view
        (3, (0.0, 0.6, 0.0)),  # a distal one turned 34° towards the camera
        (5, (0.0, 1.2, 0.3)),  # steeply foreshortened
        (0, (0.3, 0.0, 0.0)),  # the palm, rolled
        (0, (0.0, 1.0, 0.0)),  # the palm seen edge-on
    ],
)
def test_expected_pixels_matches_a_ray_marched_silhouette(part, axis_angle):
    R = np.asarray(rot.exp_so3(np.asarray(axis_angle, float)))
    parts = _alone(part, np.array([10.0, -5.0, 450.0]), R)
    counted, _ = _ray_march(parts, part)
    expected = C.expected_pixels(parts, SHAPE, INTR)[part]
    assert counted > 50
    assert expected == pytest.approx(counted, rel=0.15)


def test_a_part_the_data_show_is_supported_and_one_they_miss_is_not():
    R = np.asarray(rot.exp_so3(np.array([0.0, 0.4, 0.0])))
    parts = _alone(2, np.array([0.0, 0.0, 500.0]), R)
    _, pts = _ray_march(parts, 2)
    support = C.part_support(pts, parts, SHAPE, INTR)
    assert support[2] > 0.85  # the visible half of the part, each pixel on its surface
    assert np.all(np.delete(support, 2) == 0)
    assert C.part_support(pts[::3], parts, SHAPE, INTR)[2] < 0.45  # two thirds of it missing
    moved = pts + np.array([0.0, 30.0, 0.0])  # the data more than a finger's width away
    assert C.part_support(moved, parts, SHAPE, INTR)[2] == 0
    assert np.all(C.part_support(np.zeros((0, 3)), parts, SHAPE, INTR) == 0)


def test_support_from_distances_equals_part_support():
    rng = np.random.default_rng(3)
    parts = H.forward(H.KinematicPose.rest(wrist=(0.0, 0.0, 500.0)), SHAPE)
    parts = H.PartPoses(np.asarray(parts.centre), np.asarray(parts.rotation))
    pts = np.asarray(parts.centre)[rng.integers(0, 16, 400)] + rng.normal(0, 6, (400, 3))
    d = part_distances(pts, parts, SHAPE)
    np.testing.assert_array_equal(C.support_from_distances(d, parts, SHAPE, INTR),
                                  C.part_support(pts, parts, SHAPE, INTR))  # fmt: skip


def test_keypoint_confidence_follows_its_parts_and_the_flags():
    support = np.linspace(0.0, 1.0, H.N_PARTS)
    conf = C.keypoint_confidence(support)
    assert conf[0] == support[0]  # the wrist: the palm
    for f in range(5):
        parts = H.FINGER_PARTS[f]
        kp = H.FINGER_KEYPOINTS[f]
        assert conf[kp[0]] == pytest.approx((support[0] + support[parts[0]]) / 2)
        assert conf[kp[1]] == pytest.approx((support[parts[0]] + support[parts[1]]) / 2)
        assert conf[kp[3]] == pytest.approx(support[parts[2]])  # the tip: its distal part
    np.testing.assert_allclose(C.keypoint_confidence(support, low_quality=True), conf / 2)
    assert np.all(C.keypoint_confidence(support, lost=True) == 0)
    assert np.all(C.keypoint_confidence(support, no_data=True) == 0)
    assert np.all((conf >= 0) & (conf <= 1))
