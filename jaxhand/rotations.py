"""Rotations of the hand model: part orientation (Euler θ, φ, r) and joint angles (f, a, t).

Two parameterisations from the thesis:

* A part's orientation in the camera frame, §2.4.1 eqs. 2.2–2.4::

      R(θ, φ, r) = Rz(θ) Ry(φ) Rx(r)

  The part's axis (pointing away from the palm) is R's first column, its dorsal ("up") normal the
  third. θ ∈ (-π, π], φ ∈ [-π/2, π/2] give the direction, r ∈ (-π, π] the roll about it.

* The kinematic angles of a child part in its parent's frame, §2.6.6::

      Ê = R_parentᵀ R_child = R(f, a, t) = Rx(t) Rz(a) Ry(f)

  flexion f (about the child's y axis, positive towards the palm, i.e. towards the parent's -z),
  abduction a (about z, positive towards the parent's +y), twist t (about the child's axis).

All functions are written for one instance with ``jnp`` and broadcast over leading axes; they
follow the input's dtype. Inverse maps use ``atan2`` on both arguments so that they are finite
and gradient-safe everywhere, including at the gimbal-lock points (jaxlie-style guarding).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "euler_to_matrix",
    "matrix_to_euler",
    "joint_to_matrix",
    "matrix_to_joint",
    "relative_rotation",
    "joint_angles",
    "rotation_from_axis_normal",
    "is_rotation",
]


def _stack3x3(rows) -> jnp.ndarray:
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def rot_x(r) -> jnp.ndarray:
    """Rx(r), eq. 2.2: counter-clockwise rotation about the x axis. Shape (..., 3, 3)."""
    r = jnp.asarray(r)
    c, s = jnp.cos(r), jnp.sin(r)
    o, z = jnp.ones_like(r), jnp.zeros_like(r)
    return _stack3x3([(o, z, z), (z, c, -s), (z, s, c)])


def rot_y(phi) -> jnp.ndarray:
    """Ry(φ), eq. 2.3. Shape (..., 3, 3)."""
    phi = jnp.asarray(phi)
    c, s = jnp.cos(phi), jnp.sin(phi)
    o, z = jnp.ones_like(phi), jnp.zeros_like(phi)
    return _stack3x3([(c, z, s), (z, o, z), (-s, z, c)])


def rot_z(theta) -> jnp.ndarray:
    """Rz(θ), eq. 2.4. Shape (..., 3, 3)."""
    theta = jnp.asarray(theta)
    c, s = jnp.cos(theta), jnp.sin(theta)
    o, z = jnp.ones_like(theta), jnp.zeros_like(theta)
    return _stack3x3([(c, -s, z), (s, c, z), (z, z, o)])


def euler_to_matrix(theta, phi, r) -> jnp.ndarray:
    """Part orientation R(θ, φ, r) = Rz(θ) Ry(φ) Rx(r), §2.4.1. Shape (..., 3, 3)."""
    return rot_z(theta) @ rot_y(phi) @ rot_x(r)


def matrix_to_euler(R) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Inverse of :func:`euler_to_matrix`: (θ, φ, r) with φ ∈ [-π/2, π/2].

    The first column of Rz Ry Rx is (cos θ cos φ, sin θ cos φ, -sin φ); the last row is
    (-sin φ, cos φ sin r, cos φ cos r). At φ = ±π/2 (axis along the camera's z) θ and r are not
    separable; the result is then still a valid decomposition of R up to rounding.
    """
    R = jnp.asarray(R)
    c_phi = jnp.hypot(R[..., 0, 0], R[..., 1, 0])
    phi = jnp.arctan2(-R[..., 2, 0], c_phi)
    theta = jnp.arctan2(R[..., 1, 0], R[..., 0, 0])
    r = jnp.arctan2(R[..., 2, 1], R[..., 2, 2])
    return theta, phi, r


def joint_to_matrix(f, a, t) -> jnp.ndarray:
    """Kinematic joint rotation R(f, a, t) = Rx(t) Rz(a) Ry(f), §2.6.6. Shape (..., 3, 3)."""
    return rot_x(t) @ rot_z(a) @ rot_y(f)


def matrix_to_joint(E) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Kinematic angles (f, a, t) of a relative rotation Ê, and the validity flag Ê₁₁ > 0.

    From the closed form of §2.6.6: Ê₁₂ = -sin a, Ê₁₃ = cos a sin f, Ê₁₁ = cos a cos f,
    Ê₂₂ = cos a cos t, Ê₃₂ = cos a sin t. We take a ∈ [-π/2, π/2] from atan2(-Ê₁₂, |(Ê₂₂, Ê₃₂)|),
    f = atan2(Ê₁₃, Ê₁₁) and t = atan2(Ê₃₂, Ê₂₂). Where Ê₁₁ > 0 (the thesis's condition: child and
    parent do not point in opposite half-spaces) f lies in (-π/2, π/2) and equals the thesis's
    asin(Ê₁₃ / cos a); elsewhere ``valid`` is False and f is the hyper-flexion angle beyond ±π/2,
    still finite (never NaN). Returns (f, a, t, valid).
    """
    E = jnp.asarray(E)
    ca = jnp.hypot(E[..., 1, 1], E[..., 2, 1])
    a = jnp.arctan2(-E[..., 0, 1], ca)
    f = jnp.arctan2(E[..., 0, 2], E[..., 0, 0])
    t = jnp.arctan2(E[..., 2, 1], E[..., 1, 1])
    valid = E[..., 0, 0] > 0
    return f, a, t, valid


def relative_rotation(R_parent, R_child) -> jnp.ndarray:
    """Ê = R_parentᵀ R_child: the child's rotation in the parent's frame (§2.6.6)."""
    return jnp.swapaxes(jnp.asarray(R_parent), -1, -2) @ jnp.asarray(R_child)


def joint_angles(R_parent, R_child) -> tuple[jnp.ndarray, ...]:
    """(f, a, t, valid) of a child in its parent's frame: :func:`matrix_to_joint` of Ê."""
    return matrix_to_joint(relative_rotation(R_parent, R_child))


def rotation_from_axis_normal(axis, normal) -> jnp.ndarray:
    """Rotation whose first column is ``axis`` and third is ``normal`` made orthogonal to it.

    Gram–Schmidt; both inputs (..., 3) need not be unit length. Used to build part frames from
    keypoints and to project the previous normal onto a new direction's normal plane (§2.6.1).
    """
    x = jnp.asarray(axis)
    x = x / jnp.linalg.norm(x, axis=-1, keepdims=True)
    n = jnp.asarray(normal)
    z = n - jnp.sum(n * x, axis=-1, keepdims=True) * x
    z = z / jnp.linalg.norm(z, axis=-1, keepdims=True)
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=-1)


def is_rotation(R, atol: float = 1e-5) -> jnp.ndarray:
    """True where R is orthonormal with determinant +1 (within ``atol``)."""
    R = jnp.asarray(R)
    eye = jnp.eye(3, dtype=R.dtype)
    ortho = jnp.all(jnp.abs(jnp.swapaxes(R, -1, -2) @ R - eye) < atol, axis=(-1, -2))
    return ortho & (jnp.abs(jnp.linalg.det(R) - 1) < atol)


def exp_so3(w) -> jnp.ndarray:
    """Rotation matrix of the rotation vector w (3,) (Rodrigues), safe at w = 0 (series)."""
    th2 = jnp.sum(w * w)
    small = th2 < 1e-12
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / jnp.where(small, 1.0, th2))
    W = jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    return jnp.eye(3) + a * W + b * (W @ W)


def log_so3(R) -> jnp.ndarray:
    """Rotation vector (3,) of a rotation matrix, the inverse of :func:`exp_so3` for angles
    below π (smooth there; finite gradient at the identity)."""
    w = jnp.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    s = jnp.sqrt(jnp.sum(w * w) + 1e-12)
    c = jnp.clip((jnp.trace(R) - 1.0) / 2, -1.0, 1.0)
    return w * (jnp.arctan2(s, c) / s)
