"""Keypoint fit (for init.json): pose and proportions from noisy keypoints of a hand that is not
the default size."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxhand import fit
from jaxhand import hand as H
from jaxhand import rotations as rot

LIMITS = H.JointLimits.default()


def _pose(rng):
    lo, hi = np.asarray(LIMITS.lo), np.asarray(LIMITS.hi)
    angles = np.where(H.FREE_DOF, rng.uniform(lo, hi), 0.0)
    R = rot.euler_to_matrix(*rng.uniform(-np.pi, np.pi, 3))
    wrist = rng.uniform([-100, -100, 600], [100, 100, 1500])
    return H.KinematicPose(
        jnp.asarray(wrist, jnp.float32),
        jnp.asarray(R, jnp.float32),
        jnp.asarray(angles, jnp.float32),
    )


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_fit_recovers_pose_and_proportions(scale):
    """2 mm (per coordinate) noise, a hand 10 % smaller or larger: < 3 mm mean keypoint error
    against the true keypoints, and the size recovered."""
    rng = np.random.default_rng(int(scale * 10))
    true_shape = H.HandShape.default(scale=scale)
    errors = []
    for _ in range(5):
        pose = _pose(rng)
        kp_true = np.asarray(H.forward_keypoints(pose, true_shape))
        kp = kp_true + rng.normal(0.0, 2.0, kp_true.shape)
        result = fit.fit_keypoints(kp)
        assert bool(result.converged)
        err = np.linalg.norm(np.asarray(result.keypoints) - kp_true, axis=-1).mean()
        errors.append(err)
        # proportions: the fitted middle finger (3 phalanges) within 5 % of the truth
        mid = slice(7, 10)
        ratio = float(result.shape.lengths[mid].sum() / true_shape.lengths[mid].sum())
        assert abs(ratio - 1) < 0.05, ratio
    assert max(errors) < 3.0, errors


def test_fit_without_noise_is_exact():
    rng = np.random.default_rng(7)
    shape = H.HandShape.default(scale=1.05)
    pose = _pose(rng)
    kp = np.asarray(H.forward_keypoints(pose, shape))
    result = fit.fit_keypoints(kp)
    assert float(result.error_mm) < 0.3
    np.testing.assert_allclose(
        np.asarray(result.pose.angles)[H.FREE_DOF & (np.arange(3) < 2)],
        np.asarray(pose.angles)[H.FREE_DOF & (np.arange(3) < 2)],
        atol=np.deg2rad(2.0),
    )


def test_fit_pose_only_and_missing_keypoints():
    rng = np.random.default_rng(8)
    shape = H.HandShape.default()
    pose = _pose(rng)
    kp = np.asarray(H.forward_keypoints(pose, shape)).copy()
    kp[8] = np.nan  # index tip unknown
    result = fit.fit_keypoints(kp, fit_shape=False)
    np.testing.assert_allclose(np.asarray(result.shape.lengths), np.asarray(shape.lengths))
    assert float(result.error_mm) < 0.5


def test_fit_rejects_bad_input():
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        fit.fit_keypoints(np.zeros((20, 3)))
    kp = np.zeros((21, 3))
    kp[0] = np.nan
    with pytest.raises(ValueError, match="wrist"):
        fit.fit_keypoints(kp)
