"""The reaching task's ball (jaxhand.segment.ball): the sphere fit, its detection in a depth
image beside a hand, and the memory that carries a hidden ball with the hand holding it."""

import numpy as np
import pytest

from jaxhand import rotations as rot
from jaxhand.camera import KINECT_V1
from jaxhand.segment.ball import (
    BallConfig,
    BallMemory,
    find_ball,
    fit_sphere,
    solid_share,
    surface_of,
)

INTR = KINECT_V1


def _cap(centre, radius, n, rng, noise=0.0):
    """Points on the camera-facing half of a sphere."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 2] = -np.abs(d[:, 2])  # the half towards the camera (smaller z)
    return np.asarray(centre) + radius * d + rng.normal(0.0, noise, (n, 3))


def test_fit_sphere_recovers_a_sphere_from_its_visible_half():
    rng = np.random.default_rng(0)
    c, r, rms = fit_sphere(_cap([10.0, -20.0, 1200.0], 22.0, 300, rng))
    np.testing.assert_allclose(c, [10.0, -20.0, 1200.0], atol=1e-6)
    assert abs(r - 22.0) < 1e-6 and rms < 1e-6
    c, r, rms = fit_sphere(_cap([10.0, -20.0, 1200.0], 22.0, 300, rng, noise=1.5))
    assert np.linalg.norm(c - [10.0, -20.0, 1200.0]) < 2.0 and abs(r - 22.0) < 1.5
    assert 1.0 < rms < 2.0
    with pytest.raises(ValueError):
        fit_sphere(np.zeros((3, 3)))


def _rays():
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width].astype(np.float64)
    return np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], -1)


def _sphere_depth(centre, radius):
    """(H, W) depth of a ray-cast sphere, inf where the rays miss it."""
    rays, c = _rays(), np.asarray(centre, float)
    a, b = (rays**2).sum(-1), rays @ c
    disc = b**2 - a * (c @ c - radius**2)
    return np.where(disc > 0, (b - np.sqrt(np.maximum(disc, 0.0))) / a, np.inf)


def _hand_scene():
    """A flat hand-sized patch at 1180 mm: (depth, hand mask, its centroid's x in mm)."""
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
    hand = (np.abs(u - 300) < 30) & (np.abs(v - 240) < 40)
    depth = np.where(hand, 1180.0, 0.0)
    return depth, hand, (299.5 - INTR.cx) / INTR.fx * 1180.0


def _scene(ball_centre, ball_radius=22.0, box=False):
    """A depth image: a flat hand-sized patch at 1180 mm and, beside it, a sphere (ray-cast)
    or the face of a box; the hand mask and the object mask (what is not skin)."""
    depth, hand, _ = _hand_scene()
    if box:
        v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
        obj = (np.abs(u - 345) < 15) & (np.abs(v - 240) < 15)
        depth[obj] = 1190.0
    else:
        ray_cast = _sphere_depth(ball_centre, ball_radius)
        obj = np.isfinite(ray_cast)
        depth[obj] = ray_cast[obj]
    return depth.astype(np.float32), hand & ~obj, obj


def test_find_ball_beside_a_hand():
    # the ball's centre ~95 mm right of the hand patch's centre, at about its depth
    centre = np.array([(342 - INTR.cx) / INTR.fx * 1200, (240 - INTR.cy) / INTR.fy * 1200, 1200.0])
    depth, hand, obj = _scene(centre)
    ball = find_ball(depth, obj, hand, INTR)
    assert ball is not None
    assert np.linalg.norm(ball[:3] - centre) < 1.0 and abs(ball[3] - 22.0) < 0.5
    # a box's face is not a ball; the same ball far from the hand is not the hand's
    depth_b, hand_b, obj_b = _scene(None, box=True)
    assert find_ball(depth_b, obj_b, hand_b, INTR) is None
    far = centre + np.array([400.0, 0.0, 0.0])
    depth_f, hand_f, obj_f = _scene(far)
    assert find_ball(depth_f, obj_f, hand_f, INTR) is None
    assert find_ball(depth, obj, np.zeros_like(hand), INTR) is None  # no hand


def _x_capsule_depth(start, length, radius):
    """(H, W) depth of a capsule along +x from ``start`` (its rounded end there; a sleeve)."""
    rays, (x0, y0, z0) = _rays(), np.asarray(start, float)
    # the cylinder (y - y0)² + (z - z0)² = r², t along the ray (z = t)
    a = rays[..., 1] ** 2 + 1.0
    b = rays[..., 1] * y0 + z0
    disc = b**2 - a * (y0**2 + z0**2 - radius**2)
    t = np.where(disc > 0, (b - np.sqrt(np.maximum(disc, 0.0))) / a, np.inf)
    x = t * rays[..., 0]
    t = np.where((x >= x0) & (x <= x0 + length), t, np.inf)
    return np.minimum(t, _sphere_depth(start, radius))


def _with_object(depth, hand, obj_depth):
    obj = np.isfinite(obj_depth) & ~hand
    out = np.where(obj, obj_depth, depth).astype(np.float32)
    return out, obj


def test_solid_share_tells_a_patch_from_an_edge_band():
    disc = np.hypot(*np.mgrid[-20:21, -20:21]) < 10
    band = np.zeros((41, 41), bool)
    band[5:35, 10:12] = True
    assert solid_share(disc) > 0.6 and solid_share(band) == 0.0 and solid_share(band & ~band) == 0


def test_surface_of_follows_depth_and_stops_at_a_step():
    depth = np.full((20, 30), 1000.0, np.float32)
    depth[:, 20:] = 1100.0  # a step of 100 mm at column 20
    cand = np.ones((20, 30), bool)
    seed = np.zeros_like(cand)
    seed[5:8, 2:5] = True
    grown = surface_of(seed, cand, depth, 15.0)
    assert grown[:, :20].all() and not grown[:, 20:].any()
    cand[:, 10] = False  # a column that is not a candidate cuts the surface too
    assert surface_of(seed, cand, depth, 15.0)[:, :10].all()
    assert not surface_of(seed, cand, depth, 15.0)[:, 11:].any()


def test_a_ball_half_past_the_search_is_still_a_ball():
    depth, hand, x_hand = _hand_scene()
    centre = np.array([x_hand + 118.0, 0.0, 1200.0])  # its far side beyond near_mm (120)
    d, obj = _with_object(depth, hand, _sphere_depth(centre, 22.0))
    ball = find_ball(d, obj, hand, INTR)
    assert ball is not None and np.linalg.norm(ball[:3] - centre) < 2.0


def test_a_sleeve_end_and_a_sphere_round_the_hand_are_not_balls():
    """The rounded end of a sleeve fits a sphere where the search cuts it, but its surface goes
    on as a cylinder; a sphere that would hold the hand's own points is no object."""
    depth, hand, x_hand = _hand_scene()
    sleeve = _x_capsule_depth([x_hand + 95.0, 0.0, 1200.0], 300.0, 22.0)
    d, obj = _with_object(depth, hand, sleeve)
    loose = BallConfig(max_off=1.0)  # the same search without the surface test finds it
    assert find_ball(d, obj, hand, INTR, loose) is not None
    assert find_ball(d, obj, hand, INTR) is None
    # a 50 mm sphere centred just beside the hand, the hand's points pushed into it
    centre = np.array([x_hand + 75.0, 0.0, 1200.0])
    d, obj = _with_object(depth, hand, _sphere_depth(centre, 50.0))
    d = np.where(hand, 1200.0, d).astype(np.float32)
    assert find_ball(d, obj, hand, INTR, BallConfig(max_inside=1.0)) is not None
    assert find_ball(d, obj, hand, INTR) is None


def _pose(t, w):
    """Palm centre (3,) and rotation for a translation and rotation vector."""
    return np.asarray(t, float), np.asarray(rot.exp_so3(np.asarray(w, np.float32)), float)


def test_a_hidden_ball_moves_with_the_hand_that_holds_it():
    """Seen, it is where the data put it; hidden, it stays, unless two fingertips touch it:
    then it keeps its place in the palm frame; it is given to the device step while held."""
    ball = np.array([0.0, 0.0, 1200.0, 20.0], np.float32)
    keypoints = np.zeros((21, 3))
    keypoints[:] = [500.0, 0.0, 1200.0]  # every keypoint far from the ball
    mem = BallMemory(BallConfig())
    palm, R = _pose([0.0, 60.0, 1200.0], [0.0, 0.0, 0.0])
    assert mem.update(ball, palm, R, keypoints) is None and not mem.held  # seen, not held
    # hidden, not held: it stays where it was seen
    palm2, R2 = _pose([50.0, 60.0, 1200.0], [0.0, 0.0, 0.3])
    assert mem.update(None, palm2, R2, keypoints) is None
    np.testing.assert_allclose(mem.ball, ball)
    # two fingertips on its surface (one 5 mm inside, one 10 mm outside): the hand holds it
    keypoints[8] = ball[:3] + [0.0, 15.0, 0.0]
    keypoints[12] = ball[:3] + [0.0, 0.0, -30.0]
    held = mem.update(None, palm, R, keypoints)
    assert held is not None and mem.held
    np.testing.assert_allclose(held, ball)
    # held and seen: given, from the data
    seen = ball + np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    np.testing.assert_allclose(mem.update(seen, palm, R, keypoints), seen)
    mem.update(ball, palm, R, keypoints)
    # the hand moves and turns with it hidden: the ball keeps its place in the palm frame
    palm3, R3 = _pose([30.0, 80.0, 1150.0], [0.2, -0.1, 0.5])
    tips = palm3 + (R3 @ R.T @ (keypoints[[8, 12]] - palm).T).T
    keypoints[[8, 12]] = tips
    moved = mem.update(None, palm3, R3, keypoints)
    expect = palm3 + R3 @ R.T @ (ball[:3] - palm)
    np.testing.assert_allclose(moved[:3], expect, atol=1e-3)
    assert moved[3] == ball[3]
    # a fingertip alone is no grasp
    keypoints[12] = [500.0, 0.0, 1200.0]
    assert mem.update(None, palm3, R3, keypoints) is None and not mem.held
