"""Hand model: forward/inverse kinematics, keypoints, shape and limits (§2.4, §2.6.6-2.6.7)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand import rotations as rot

LIMITS = H.JointLimits.default()


def random_pose(rng, *, free_only=False, wrist=None):
    lo, hi = np.asarray(LIMITS.lo), np.asarray(LIMITS.hi)
    angles = rng.uniform(lo, hi)
    if free_only:
        angles = np.where(H.FREE_DOF, angles, 0.0)
    R = np.asarray(rot.euler_to_matrix(*rng.uniform(-np.pi, np.pi, 3)))
    w = rng.uniform([-150, -150, 500], [150, 150, 1500]) if wrist is None else wrist
    return H.KinematicPose(
        jnp.asarray(w, jnp.float32), jnp.asarray(R, jnp.float32), jnp.asarray(angles, jnp.float32)
    )


forward = jax.jit(H.forward)
inverse = jax.jit(H.inverse)
keypoints = jax.jit(H.keypoints)


def test_topology_tables():
    assert len(H.PART_NAMES) == 16 and len(H.KEYPOINT_NAMES) == 21
    assert H.PARENT[0] == -1 and all(H.PARENT[H.FINGER_PARTS[:, 0]] == 0)
    assert all(H.PARENT[H.FINGER_PARTS[:, 1:]].ravel() == H.FINGER_PARTS[:, :2].ravel())
    assert len(H.ANGLE_COLUMNS) == 45 and H.ANGLE_COLUMNS[0] == "thumb_cmc_flexion"
    assert "index_mcp_flexion" in H.ANGLE_COLUMNS and "little_dip_twist" in H.ANGLE_COLUMNS
    assert [H.KEYPOINT_NAMES[i] for i in H.TIP_KEYPOINTS] == [f"{f}_tip" for f in H.FINGERS]
    assert H.FREE_DOF.sum() == 21  # + 6 wrist DoF = 27


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_forward_then_inverse_recovers_pose(handedness):
    rng = np.random.default_rng(0 if handedness == "right" else 1)
    shape = H.HandShape.default(scale=1.07, handedness=handedness)
    worst = 0.0
    for _ in range(40):
        pose = random_pose(rng)
        parts = forward(pose, shape)
        assert bool(jnp.all(rot.is_rotation(parts.rotation, 1e-5)))
        back, valid = inverse(parts, shape)
        err = np.abs(np.asarray(back.angles) - np.asarray(pose.angles))
        err[:, 2] = np.minimum(err[:, 2], 2 * np.pi - err[:, 2])
        worst = max(worst, float(err.max()))
        np.testing.assert_allclose(np.asarray(back.wrist), np.asarray(pose.wrist), atol=1e-3)
        np.testing.assert_allclose(
            np.asarray(back.palm_rotation), np.asarray(pose.palm_rotation), atol=1e-6
        )
        # the thesis's validity condition: child not pointing back (|f| < π/2 for cos a > 0)
        f = np.asarray(pose.angles)[:, 0]
        np.testing.assert_array_equal(np.asarray(valid), np.abs(f) < np.pi / 2)
    assert worst < 1e-4, worst


def test_bone_lengths_equal_shape():
    rng = np.random.default_rng(2)
    shape = H.HandShape.default(scale=0.93, lengths={"index_intermediate": 30.0})
    for _ in range(10):
        kp = np.asarray(keypoints(forward(random_pose(rng), shape), shape))
        bones = np.linalg.norm(kp[H.BONES[:, 1]] - kp[H.BONES[:, 0]], axis=-1)
        np.testing.assert_allclose(bones, np.asarray(shape.bone_lengths()), atol=2e-3)
        np.testing.assert_allclose(bones[5:], np.asarray(shape.lengths[1:]), atol=2e-3)
    assert float(shape.lengths[H.PART_NAMES.index("index_intermediate")]) == 30.0


def test_flat_hand_matches_hand_length():
    """With every angle zero the middle finger is straight: wrist to tip = hand length."""
    pose = H.KinematicPose(jnp.zeros(3), jnp.eye(3), jnp.zeros((15, 3)))
    shape = H.HandShape.default(hand_length=200.0)
    kp = np.asarray(H.forward_keypoints(pose, shape))
    assert kp[12, 0] - kp[0, 0] == pytest.approx(200.0, rel=1e-5)  # along the palm axis
    assert np.allclose(kp[9:13, 1], kp[9, 1])  # the middle finger runs along the palm axis
    # radial side (+y for a right hand) holds index and thumb; the little finger is ulnar
    assert kp[5, 1] > kp[9, 1] > kp[13, 1] > kp[17, 1] and kp[1, 1] > 0


def test_left_hand_mirrors_right():
    rng = np.random.default_rng(4)
    pose = random_pose(rng, wrist=np.zeros(3))
    pose = dataclasses.replace(pose, palm_rotation=jnp.eye(3))
    right = np.asarray(H.forward_keypoints(pose, H.HandShape.default()))
    left = np.asarray(H.forward_keypoints(pose, H.HandShape.default(handedness="left")))
    np.testing.assert_allclose(left, right * np.array([1.0, -1.0, 1.0]), atol=1e-3)


def test_flexion_bends_towards_palm():
    shape = H.HandShape.default()
    assert H.JOINT_LABELS[6] == "middle_mcp"  # joint j joins part j + 1 to its parent
    angles = jnp.zeros((15, 3)).at[6, 0].set(0.5)
    pose = H.KinematicPose(jnp.zeros(3), jnp.eye(3), angles)
    kp = np.asarray(H.forward_keypoints(pose, shape))
    assert kp[12, 2] < -10.0  # the palm faces -z (the dorsal normal is +z)


def test_keypoints_of_redundant_parts_are_joint_midpoints():
    rng = np.random.default_rng(5)
    shape = H.HandShape.default()
    parts = forward(random_pose(rng), shape)
    shift = jnp.zeros((16, 3)).at[5].set(jnp.array([4.0, 0.0, 0.0]))  # index intermediate moves
    moved = H.PartPoses(parts.centre + shift, parts.rotation)
    kp0, kp1 = np.asarray(keypoints(parts, shape)), np.asarray(keypoints(moved, shape))
    np.testing.assert_allclose(kp1[6] - kp0[6], [2.0, 0.0, 0.0], atol=1e-3)  # pip: half
    np.testing.assert_allclose(kp1[7] - kp0[7], [2.0, 0.0, 0.0], atol=1e-3)  # dip: half
    np.testing.assert_allclose(kp1[8], kp0[8], atol=1e-3)  # tip: unmoved


def test_shape_validation_and_overrides():
    with pytest.raises(ValueError, match="unknown part"):
        H.HandShape.default(lengths={"index_middle": 20.0})
    with pytest.raises(ValueError, match="handedness"):
        H.HandShape.default(handedness="both")
    with pytest.raises(ValueError, match="positive"):
        H.HandShape.default(radii={"index_distal": -1.0})
    s = H.HandShape.default()
    np.testing.assert_allclose(np.asarray(s.scaled(1.1).lengths), np.asarray(s.lengths) * 1.1)
    big = H.HandShape.default(scale=1.1)
    np.testing.assert_allclose(np.asarray(big.lengths), np.asarray(s.lengths) * 1.1, rtol=1e-6)


def test_joint_limits_distance():
    lim = H.JointLimits.default()
    inside = (lim.lo + lim.hi) / 2
    assert float(jnp.max(lim.distance(inside))) == 0.0 and bool(lim.contains(inside))
    out = inside.at[3, 0].set(lim.hi[3, 0] + 0.2)
    d = np.asarray(lim.distance(out))
    assert d[3, 0] == pytest.approx(0.2, abs=1e-6) and d.sum() == pytest.approx(0.2, abs=1e-6)
    assert np.all(np.asarray(lim.lo) < np.asarray(lim.hi))
    assert np.all(np.asarray(lim.hi[:, 1]) < np.pi / 2)  # no joint reaches the gimbal lock


def test_gradients_of_keypoints_are_finite():
    shape = H.HandShape.default()
    pose = H.KinematicPose.rest()

    def loss(angles, lengths):
        s = dataclasses.replace(shape, lengths=lengths)
        p = dataclasses.replace(pose, angles=angles)
        return jnp.sum(H.forward_keypoints(p, s) ** 2)

    ga, gl = jax.grad(loss, argnums=(0, 1))(pose.angles, shape.lengths)
    assert np.all(np.isfinite(np.asarray(ga))) and np.all(np.isfinite(np.asarray(gl)))
    assert float(jnp.abs(gl).sum()) > 0


def test_euler_part_poses_roundtrip():
    rng = np.random.default_rng(6)
    parts = forward(random_pose(rng), H.HandShape.default())
    again = H.PartPoses.from_euler(parts.centre, parts.euler())
    np.testing.assert_allclose(np.asarray(again.rotation), np.asarray(parts.rotation), atol=1e-5)


def test_angle_table_names():
    table = H.angle_table(np.arange(45.0).reshape(15, 3))
    assert list(table) == list(H.ANGLE_COLUMNS)
    assert table["thumb_cmc_abduction"] == 1.0 and table["little_dip_twist"] == 44.0
