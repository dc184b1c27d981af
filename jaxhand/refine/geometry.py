"""The model's analytic surfaces in millimetres: signed distances to the 16 parts (cylinders,
capped fingertips, the truncated palm ellipsoid), rendered depth, and points inside the model.
Smoothed norms keep every gradient finite, at the axis and at misses."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxhand import hand as H
from jaxhand import render as R

__all__ = ["axis_samples", "contour_samples", "forearm_distance", "model_depth", "palm_distance",
           "part_distance"]  # fmt: skip

TINY = 1e-6
AXIS_SAMPLES = (-0.35, 0.0, 0.35)  # along each finger part's axis, fractions of its length
PALM_SAMPLES = np.array(
    [[x, y, 0.0] for x in (-0.35, 0.0, 0.35) for y in (-0.6, 0.0, 0.6)]
)  # in the palm frame, fractions of (length, breadth/2, -)


def norm(*xs):
    """Smoothed Euclidean norm of components (finite gradient at 0)."""
    return jnp.sqrt(sum(x * x for x in xs) + TINY)


def _slab_tube(dx, dr):
    """Signed distance to the intersection of a slab and a tube, from the signed distances
    ``dx`` past the slab's faces and ``dr`` past the tube's wall: a flat-ended cylinder."""
    return jnp.minimum(jnp.maximum(dx, dr), 0.0) + norm(jnp.maximum(dx, 0.0), jnp.maximum(dr, 0.0))


def _cylinder_sdf(q, half, rho):
    return _slab_tube(jnp.abs(q[..., 0]) - half, norm(q[..., 1], q[..., 2]) - rho)


def _tip_sdf(q, half, rho):
    s1 = jnp.maximum(half - rho, -half)
    r = norm(q[..., 1], q[..., 2])
    cap = norm(q[..., 0] - s1, r) - rho
    cyl = _slab_tube(-half - q[..., 0], r - rho)
    return jnp.where(q[..., 0] > s1, cap, cyl)


def _palm_sdf(q, axes, half):
    """Truncated ellipsoid: the first-order ellipsoid distance k₀(k₀ − 1)/k₁ (k₀ = |q/a|,
    k₁ = |q/a²|; exact on the surface, a close bound near it) intersected with the slab."""
    k0 = norm(*(q[..., i] / axes[i] for i in range(3)))
    k1 = norm(*(q[..., i] / (axes[i] * axes[i]) for i in range(3)))
    ell = k0 * (k0 - 1.0) / k1
    return jnp.maximum(ell, jnp.abs(q[..., 0]) - half)


def palm_distance(points, parts: H.PartPoses, shape: H.HandShape):
    """(P,) signed distance (mm) of points (P, 3) to the palm's surface (negative inside), as
    :func:`part_distance`'s palm column."""
    q = (points - parts.centre[0]) @ parts.rotation[0]
    return _palm_sdf(q, shape.palm_axes, shape.lengths[0] / 2)


def part_distance(points, parts: H.PartPoses, shape: H.HandShape):
    """(P, 16) signed distance (mm) of points (P, 3) to each part's surface (negative inside).
    Fingers exact; the palm a first-order ellipsoid distance (exact on its surface)."""
    q = jnp.einsum("kji,pkj->pki", parts.rotation, points[:, None, :] - parts.centre[None])
    L, rho = shape.lengths[1:].reshape(5, 3), shape.radii[1:].reshape(5, 3)
    qf = q[:, 1:].reshape(-1, 5, 3, 3)  # (P, finger, level, xyz)
    d_palm = _palm_sdf(q[:, 0], shape.palm_axes, shape.lengths[0] / 2)
    d_cyl = _cylinder_sdf(qf[:, :, :2], L[:, :2] / 2, rho[:, :2])
    d_tip = _tip_sdf(qf[:, :, 2], L[:, 2] / 2, rho[:, 2])
    fingers = jnp.concatenate([d_cyl, d_tip[:, :, None]], axis=2).reshape(-1, 15)
    return jnp.concatenate([d_palm[:, None], fingers], axis=1)


def forearm_distance(points, wrist, direction, radius, length):
    """(P,) signed distance (mm) of points (P, 3) to the forearm's stub: a flat-ended cylinder of
    ``radius`` running ``length`` mm back from ``wrist`` (3,) against the unit ``direction``
    (3,), elbow → wrist. The hand mask keeps a band of forearm behind the wrist cut; the stub
    explains those points, so no part of the hand is drawn onto them."""
    centre = wrist - direction * (length / 2)
    rel = points - centre
    along = rel @ direction
    across = rel - along[:, None] * direction
    return _slab_tube(jnp.abs(along) - length / 2,
                      norm(across[:, 0], across[:, 1], across[:, 2]) - radius)  # fmt: skip


def model_depth(x, y, parts: H.PartPoses, shape: H.HandShape):
    """(P,) depth (mm) of the whole model along rays (x, y, 1) (P,), inf where it is missed
    (ray–quadric, ``render``; the nearest of the 16 parts)."""
    return jnp.min(R.part_depths(x, y, parts, shape), axis=0)


def axis_samples(parts: H.PartPoses, shape: H.HandShape):
    """(15·3 + 9, 3) points inside the model: three along each finger part's axis and a 3 × 3
    grid over the palm's mid-plane."""
    s = jnp.asarray(AXIS_SAMPLES)
    offsets = s[None, :, None] * shape.lengths[1:, None, None]
    fingers = parts.centre[1:, None] + parts.axis[1:, None] * offsets
    scale = jnp.array([shape.lengths[0], shape.palm_axes[1], 0.0])
    palm = H.palm_point((parts.centre[0], parts.rotation[0]), jnp.asarray(PALM_SAMPLES) * scale)
    return jnp.concatenate([fingers.reshape(-1, 3), palm])


def _unit(v):
    return v / norm(v[..., 0], v[..., 1], v[..., 2])[..., None]


def contour_samples(parts: H.PartPoses, shape: H.HandShape):
    """(15·3·2 + 3·2, 3) points on the model's occluding contour as the camera (at the origin)
    sees it: at three places along each finger part's axis, the two points of its rim farthest
    sideways in the image (the radius across the axis and the ray to the axis point, within
    ρ²/distance of the exact perspective rim; on a fingertip's cap, the cap's narrower radius
    there); at three slices along the palm, the two sideways extremes of the ellipsoid's
    cross-section there. Where these lie outside the hand's silhouette the model is wider than
    the hand."""
    s = jnp.asarray(AXIS_SAMPLES)
    axis = parts.axis[1:, None]
    L, rho = shape.lengths[1:, None], shape.radii[1:, None]
    x = s[None, :] * L  # (15, 3) along each axis, from the part's centre
    on_axis = parts.centre[1:, None] + axis * x[..., None]
    # a distal part's rim narrows over its fingertip's cap (``_tip_sdf``)
    cap = jnp.maximum(L / 2 - rho, -L / 2)
    tip = jnp.sqrt(jnp.clip(rho * rho - (x - cap) ** 2, 1e-6))
    distal = (jnp.arange(15) % 3 == 2)[:, None]
    r = jnp.where(distal & (x > cap), tip, rho)
    across = _unit(jnp.cross(axis, _unit(on_axis))) * r[..., None]
    fingers = jnp.concatenate([on_axis + across, on_axis - across]).reshape(-1, 3)
    R, a = parts.rotation[0], shape.palm_axes
    x = s * shape.lengths[0]
    shrink = jnp.sqrt(jnp.clip(1.0 - (x / a[0]) ** 2, 1e-3, 1.0))
    b, c = a[1] * shrink, a[2] * shrink  # the cross-section's semi-axes at x
    mid = parts.centre[0] + x[:, None] * R[:, 0]
    n = _unit(jnp.cross(R[:, 0], _unit(mid)))  # sideways in the image, across the palm's axis
    ny, nz = n @ R[:, 1], n @ R[:, 2]
    k = norm(b * ny, c * nz)
    side = ((b * b * ny / k)[:, None] * R[:, 1]) + ((c * c * nz / k)[:, None] * R[:, 2])
    palm = jnp.concatenate([mid + side, mid - side])
    return jnp.concatenate([fingers, palm])
