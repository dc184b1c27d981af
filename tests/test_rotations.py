"""Rotations: property tests of the Euler and kinematic-angle round trips (§2.4.1, §2.6.6)."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import rotations as rot

PI = np.pi
angle = st.floats(-PI + 1e-6, PI, allow_nan=False)
half = st.floats(-PI / 2 + 1e-6, PI / 2 - 1e-6, allow_nan=False)
near_half = st.sampled_from([1.0, -1.0]).flatmap(
    lambda s: st.floats(1e-7, 1e-3).map(lambda e: s * (PI / 2 - e))
)
near_pi = st.sampled_from([1.0, -1.0]).flatmap(
    lambda s: st.floats(1e-7, 1e-3).map(lambda e: s * (PI - e))
)
SETTINGS = settings(max_examples=150, deadline=None)


def _np(x):
    return np.asarray(x, np.float64)


def _wrap(a):
    return (a + PI) % (2 * PI) - PI


def test_elementary_matrices_match_thesis():
    r = 0.3
    np.testing.assert_allclose(
        _np(rot.rot_x(r)),
        [[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]],
        atol=1e-7,
    )
    np.testing.assert_allclose(
        _np(rot.rot_y(r)),
        [[np.cos(r), 0, np.sin(r)], [0, 1, 0], [-np.sin(r), 0, np.cos(r)]],
        atol=1e-7,
    )
    np.testing.assert_allclose(
        _np(rot.rot_z(r)),
        [[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]],
        atol=1e-7,
    )


def test_joint_matrix_closed_form():
    """R(f, a, t) = Rx(t) Rz(a) Ry(f) equals the thesis's written-out matrix (§2.6.6)."""
    f, a, t = 0.4, -0.3, 1.1
    c, s = np.cos, np.sin
    ref = np.array([
        [c(f) * c(a), -s(a), c(a) * s(f)],
        [c(f) * c(t) * s(a) + s(f) * s(t), c(a) * c(t), c(t) * s(f) * s(a) - c(f) * s(t)],
        [c(f) * s(a) * s(t) - c(t) * s(f), c(a) * s(t), c(f) * c(t) + s(f) * s(a) * s(t)],
    ])  # fmt: skip
    np.testing.assert_allclose(_np(rot.joint_to_matrix(f, a, t)), ref, atol=1e-6)


@SETTINGS
@given(angle, half, angle)
def test_euler_roundtrip(theta, phi, r):
    with jax.enable_x64(True):
        R = rot.euler_to_matrix(jnp.float64(theta), jnp.float64(phi), jnp.float64(r))
        assert bool(rot.is_rotation(R, 1e-12))
        th2, ph2, r2 = (float(x) for x in rot.matrix_to_euler(R))
    np.testing.assert_allclose([_wrap(th2 - theta), ph2 - phi, _wrap(r2 - r)], 0, atol=1e-6)


@SETTINGS
@given(st.floats(-PI / 2 + 1e-6, PI / 2 - 1e-6), half, angle)
def test_joint_roundtrip_valid_range(f, a, t):
    """angles -> matrix -> angles over the valid range (Ê₁₁ > 0): exact recovery."""
    with jax.enable_x64(True):
        E = rot.joint_to_matrix(jnp.float64(f), jnp.float64(a), jnp.float64(t))
        assert bool(rot.is_rotation(E, 1e-12))
        f2, a2, t2, valid = (np.asarray(x) for x in rot.matrix_to_joint(E))
    assert valid
    tol = 1e-6 / max(np.cos(a), 1e-3)  # f and t are ill-conditioned as cos a -> 0
    np.testing.assert_allclose([f2 - f, a2 - a, _wrap(t2 - t)], 0, atol=max(tol, 1e-7))


@SETTINGS
@given(st.floats(-1.4, 1.4), near_half, near_pi)
def test_joint_roundtrip_near_limits(f, a, t):
    """Abduction near ±π/2 and twist near ±π: the matrix is recovered, angles stay finite."""
    with jax.enable_x64(True):
        E = rot.joint_to_matrix(jnp.float64(f), jnp.float64(a), jnp.float64(t))
        f2, a2, t2, valid = rot.matrix_to_joint(E)
        assert np.all(np.isfinite([float(f2), float(a2), float(t2)]))
        E2 = rot.joint_to_matrix(f2, a2, t2)
        np.testing.assert_allclose(np.asarray(E2), np.asarray(E), atol=1e-9)
    assert abs(float(a2) - a) < 1e-6
    if np.cos(a) > 1e-4:
        assert abs(_wrap(float(t2) - t)) < 1e-4 and abs(float(f2) - f) < 1e-4


@SETTINGS
@given(st.floats(PI / 2 + 1e-3, PI - 1e-3), st.floats(-1.2, 1.2), angle)
def test_invalid_decomposition_is_flagged_not_nan(f, a, t):
    """Past ±π/2 of flexion the thesis's condition Ê₁₁ > 0 fails: a flag, finite angles."""
    E = rot.joint_to_matrix(jnp.float32(f), jnp.float32(a), jnp.float32(t))
    f2, a2, t2, valid = rot.matrix_to_joint(E)
    assert not bool(valid)
    assert np.all(np.isfinite([float(f2), float(a2), float(t2)]))
    np.testing.assert_allclose(
        np.asarray(rot.joint_to_matrix(f2, a2, t2)), np.asarray(E), atol=1e-5
    )


def test_aligned_child_has_zero_angles():
    rng = np.random.default_rng(3)
    R = rot.euler_to_matrix(*rng.uniform(-3, 3, (3, 20)))
    f, a, t, valid = rot.joint_angles(R, R)
    assert bool(jnp.all(valid))
    np.testing.assert_allclose(np.stack([f, a, t]), 0, atol=1e-6)


@SETTINGS
@given(angle, half, angle, angle, half, angle)
def test_relative_rotation_composes(t1, p1, r1, f, a, t):
    """A child made as R_parent · R(f, a, t) reads back (f, a, t) in the parent's frame."""
    a = float(np.clip(a, -1.4, 1.4))
    f = float(np.clip(f, -1.4, 1.4))
    with jax.enable_x64(True):
        Rp = rot.euler_to_matrix(jnp.float64(t1), jnp.float64(p1), jnp.float64(r1))
        Rc = Rp @ rot.joint_to_matrix(jnp.float64(f), jnp.float64(a), jnp.float64(t))
        f2, a2, t2, valid = (float(x) for x in rot.joint_angles(Rp, Rc))
    assert valid
    np.testing.assert_allclose([f2 - f, a2 - a, _wrap(t2 - t)], 0, atol=1e-8)


def test_matrices_are_rotations_in_batch():
    rng = np.random.default_rng(5)
    ang = rng.uniform(-PI, PI, (3, 1000)).astype(np.float32)
    for R in (rot.euler_to_matrix(*ang), rot.joint_to_matrix(*ang)):
        assert R.shape == (1000, 3, 3)
        assert bool(jnp.all(rot.is_rotation(R, 1e-5)))


def test_rotation_from_axis_normal():
    x = jnp.array([[1.0, 2.0, 3.0]])
    n = jnp.array([[0.0, 0.0, 5.0]])
    R = rot.rotation_from_axis_normal(x, n)
    assert bool(rot.is_rotation(R[0]))
    np.testing.assert_allclose(np.asarray(R[0, :, 0]), np.array([1, 2, 3]) / np.sqrt(14), atol=1e-6)
    assert float(R[0, :, 2] @ jnp.array([0.0, 0.0, 1.0])) > 0


def test_exp_log_so3_round_trip_and_rodrigues():
    rng = np.random.default_rng(3)
    for w in [np.zeros(3), *rng.normal(0, 1.0, (20, 3)), np.array([1e-7, 0.0, -2e-7])]:
        w = w * min(1.0, 3.0 / max(np.linalg.norm(w), 1e-12))  # angles below π
        R = np.asarray(rot.exp_so3(jnp.asarray(w, jnp.float32)))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-5)
        th = np.linalg.norm(w)
        if th > 1e-3:  # NumPy Rodrigues, independent of the series branch
            k = w / th
            K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            ref = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
            np.testing.assert_allclose(R, ref, atol=1e-5)
        np.testing.assert_allclose(np.asarray(rot.log_so3(jnp.asarray(R))), w, atol=2e-4)
    g = jax.grad(lambda v: jnp.sum(rot.log_so3(rot.exp_so3(v)) ** 2))(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(g)))
