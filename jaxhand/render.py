"""Ray–quadric rendering of the hand model's parts into depth patches (§2.6.2, eq. 2.11).

A pixel's ray is 0 + t·v with v on the image plane z = 1 (``camera.pixel_rays_jax``), so the
ray parameter t of a hit is its depth. Inserting the ray into the quadric (x − x₀)ᵀA(x − x₀) = 1,
A = R Q Rᵀ, gives t²·vᵀAv − 2t·x₀ᵀAv + x₀ᵀAx₀ − 1 = 0; the nearer root is the visible surface.
We evaluate the discriminant in the cancellation-free forms that follow from Lagrange's
identity (e.g. cylinder: disc = vᵀAv·ρ² − (x₀·(v × a))², up to the factor ρ²), which equal the
thesis's expression in exact arithmetic and keep float32 accurate at 1–2 m.

Primitives are solids: the quadric's interior intersected with the slab between the two end
planes (the thesis "cuts off" the quadric with planes at the end points; intersecting the
solids also renders the flat ends, so a finger pointing at the camera is seen as a disc
rather than nothing). The visible depth is the entry point max(t_quadric_in, t_slab_in) when
it precedes both exits and lies in front of the camera.

* finger phalanx: cylinder of radius ρ, length L, centred on the pose, axis R[:, 0];
* distal phalanx: cylinder over the first L − ρ plus a sphere of radius ρ at L − ρ (the
  hemispherical fingertip: the sphere's other half lies inside the cylinder);
* palm: ellipsoid with semi-axes ``palm_axes`` in the palm frame, cut by x = ±L_palm/2.

Kernels are written for one ray and one primitive and return the depth in mm, ``inf`` on a
miss (MJX style); patch renders vmap them and store 0 for "no model" (the thesis's M). Every
division and square root is guarded, so values and gradients are finite at grazing rays, rays
parallel to an axis, and misses; the gradient of a hit's depth is clamped where the
discriminant is below ``1e-8`` of its scale (grazing), the only place it is unbounded.

Patches: a fixed K × K grid of crop pixels (``HandObservation`` crop coordinates: crop pixel
(row, col) is image pixel (u0 + col, v0 + row)) centred on the projection of the hypothesis'
centre, with an integer stride per part chosen so that the grid covers the part's bounding
sphere at the previous frame's depth (stride 1 whenever K is big enough; see
``patch_stride``). A cylinder's render does not depend on the twist (§2.6.8), so fingers are
rendered per (part, direction, position) and the palm per (direction, twist, position).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import hand as H
from jaxhand.camera import Intrinsics, pixel_rays_jax
from jaxhand.hypotheses import Hypotheses

__all__ = [
    "BIG",
    "FINGER_TIP",
    "PatchRender",
    "bound_radius",
    "patch_grid",
    "patch_rays",
    "patch_stride",
    "ray_cylinder",
    "ray_fingertip",
    "ray_finger",
    "ray_palm",
    "ray_sphere",
    "render_fingers",
    "render_palm",
]

BIG = 1e9
"""Finite stand-in for ±∞ inside ray intervals (keeps gradients free of inf·0)."""
_EPS_A = 1e-10
_REL_EPS_DISC = 1e-8
FINGER_TIP = np.isin(np.arange(1, 16), H.DISTAL_PARTS)
"""(15,) bool: which of the finger parts 1..15 are distal (rendered with a fingertip cap)."""


# ----------------------------------------------------------------------------- one ray


def _safe_sqrt(x, eps):
    return jnp.sqrt(jnp.where(x > eps, x, eps))


def _roots(A, B, disc, eps):
    """Interval [t0, t1] of A t² + 2B t + C ≤ 0 given disc = B² − AC; hit where disc > 0."""
    ok = (disc > 0) & (A > _EPS_A)
    A_s = jnp.where(A > _EPS_A, A, 1.0)
    sq = _safe_sqrt(disc, eps)
    return (-B - sq) / A_s, (-B + sq) / A_s, ok


def _slab(o_x, d_x, half_length):
    """Interval of t with |o_x + t d_x| ≤ half_length (the two end planes)."""
    par = jnp.abs(d_x) <= _EPS_A
    d_s = jnp.where(par, 1.0, d_x)
    ta, tb = (-half_length - o_x) / d_s, (half_length - o_x) / d_s
    inside = jnp.abs(o_x) <= half_length
    t0 = jnp.where(par, jnp.where(inside, -BIG, BIG), jnp.minimum(ta, tb))
    t1 = jnp.where(par, jnp.where(inside, BIG, -BIG), jnp.maximum(ta, tb))
    return t0, t1


def _entry(t0, t1, ok):
    """Visible depth of an interval: its entry, inf when empty or not in front of the camera."""
    hit = ok & (t0 <= t1) & (t0 > 0)
    return jnp.where(hit, t0, jnp.inf)


def _cylinder_interval(ray, centre, axis, radius, half_length):
    o = -centre
    o_a, d_a = o @ axis, ray @ axis
    o_p, d_p = o - o_a * axis, ray - d_a * axis
    A = d_p @ d_p
    B = o_p @ d_p
    cross = o @ jnp.cross(ray, axis)
    r2 = radius * radius
    disc = A * r2 - cross * cross
    q0, q1, ok = _roots(A, B, disc, _REL_EPS_DISC * r2)
    par = A <= _EPS_A
    inside = o_p @ o_p <= r2
    q0 = jnp.where(par, jnp.where(inside, -BIG, BIG), q0)
    q1 = jnp.where(par, jnp.where(inside, BIG, -BIG), q1)
    ok = jnp.where(par, inside, ok)
    s0, s1 = _slab(o_a, d_a, half_length)
    return jnp.maximum(q0, s0), jnp.minimum(q1, s1), ok


def ray_cylinder(ray, centre, axis, radius, half_length):
    """Depth (mm) where ray 0 + t·v first enters the solid cylinder |x − c|_⊥a ≤ ρ, |(x − c)·a|
    ≤ half_length; inf on a miss. ray (3,) with z = 1, centre (3,) mm, axis (3,) unit."""
    return _entry(*_cylinder_interval(ray, centre, axis, radius, half_length))


def _sphere_interval(ray, centre, radius):
    o = -centre
    A = ray @ ray
    B = o @ ray
    c = jnp.cross(o, ray)
    r2 = radius * radius
    disc = A * r2 - c @ c
    return _roots(A, B, disc, _REL_EPS_DISC * r2)


def ray_sphere(ray, centre, radius):
    """Depth (mm) of the first hit of the ray with the ball |x − c| ≤ ρ; inf on a miss."""
    return _entry(*_sphere_interval(ray, centre, radius))


def ray_fingertip(ray, centre, axis, radius, length):
    """Depth of a distal phalanx: cylinder over [−L/2, L/2 − ρ] along the axis from the centre,
    capped by the ball of radius ρ at L/2 − ρ (the hemispherical tip); inf on a miss."""
    cyl = ray_cylinder(ray, centre - 0.5 * radius * axis, axis, radius, 0.5 * (length - radius))
    cap = ray_sphere(ray, centre + (0.5 * length - radius) * axis, radius)
    return jnp.minimum(cyl, cap)


def ray_finger(ray, centre, axis, radius, length, tip: bool):
    """Depth of a finger part: :func:`ray_fingertip` if ``tip`` (static) else a cylinder."""
    if tip:
        return ray_fingertip(ray, centre, axis, radius, length)
    return ray_cylinder(ray, centre, axis, radius, 0.5 * length)


def ray_palm(ray, centre, rotation, axes, half_length):
    """Depth of the palm: ellipsoid with semi-axes ``axes`` (3,) in the frame ``rotation``,
    truncated by the planes x = ±half_length of that frame; inf on a miss."""
    o_l = -(centre @ rotation)
    d_l = ray @ rotation
    o_s, d_s = o_l / axes, d_l / axes
    A = d_s @ d_s
    B = o_s @ d_s
    c = jnp.cross(o_s, d_s)
    disc = A - c @ c
    q0, q1, ok = _roots(A, B, disc, _REL_EPS_DISC)
    s0, s1 = _slab(o_l[0], d_l[0], half_length)
    return _entry(jnp.maximum(q0, s0), jnp.minimum(q1, s1), ok)


# ----------------------------------------------------------------------------- patches


def bound_radius(shape: H.HandShape, tip_extension_mm: float = 0.0) -> jax.Array:
    """(16,) radius (mm) of a ball about each part's centre that contains the part (and, for
    distal parts, the tip extended by ``tip_extension_mm``, §2.6.4)."""
    L, r = shape.lengths, shape.radii
    ext = jnp.where(jnp.isin(jnp.arange(16), H.DISTAL_PARTS), tip_extension_mm, 0.0)
    fingers = jnp.sqrt((0.5 * L + ext) ** 2 + r**2)
    h = jnp.minimum(0.5 * L[0], shape.palm_axes[0])
    palm = jnp.sqrt(h**2 + shape.palm_axes[1] ** 2 + shape.palm_axes[2] ** 2)
    return fingers.at[0].set(palm)


def patch_stride(depth_mm, bound_mm, size: int, intr: Intrinsics, max_stride: int = 8):
    """Integer pixel stride so that a ``size``-pixel grid spans the projection 2f·b/(z − b) of a
    ball of radius b at depth z (z − b floored at 50 mm); 1 when the part fits. int32, no grad."""
    depth_mm, bound_mm = jax.lax.stop_gradient((depth_mm, bound_mm))
    f = max(intr.fx, intr.fy)
    extent = 2.0 * f * bound_mm / jnp.maximum(depth_mm - bound_mm, 50.0)
    return jnp.clip(jnp.ceil(extent / size), 1, max_stride).astype(jnp.int32)


def patch_grid(centre, stride, size: int, origin, intr: Intrinsics):
    """Crop rows (K,) and columns (K,) int32 of a K-pixel grid with ``stride`` centred on the
    projection of ``centre`` (3,) mm (depth floored at 1 mm so any centre is finite)."""
    c = jax.lax.stop_gradient(centre)
    z = jnp.maximum(c[2], 1.0)
    u = intr.fx * c[0] / z + intr.cx - origin[0]
    v = intr.fy * c[1] / z + intr.cy - origin[1]
    half = 0.5 * (size - 1) * stride
    big = 1e6  # keeps the int cast defined for absurd centres; such a patch simply misses
    u0 = jnp.round(jnp.clip(u - half, -big, big)).astype(jnp.int32)
    v0 = jnp.round(jnp.clip(v - half, -big, big)).astype(jnp.int32)
    steps = jnp.arange(size, dtype=jnp.int32) * stride
    return v0 + steps, u0 + steps


def patch_rays(rows, cols, origin, intr: Intrinsics):
    """(K, K, 3) rays on z = 1 through crop pixels (rows[i], cols[j])."""
    u = (cols + origin[0]).astype(jnp.float32)[None, :]
    v = (rows + origin[1]).astype(jnp.float32)[:, None]
    u, v = jnp.broadcast_arrays(u, v)
    return pixel_rays_jax(u, v, intr)


class PatchRender(eqx.Module):
    """Rendered patches: ``depth`` (…, K, K) mm with 0 where the model is not hit, and the crop
    ``rows`` (…, K), ``cols`` (…, K) int32 of the patch pixels."""

    depth: jax.Array
    rows: jax.Array
    cols: jax.Array


def _depth_or_zero(d):
    return jnp.where(jnp.isfinite(d), d, 0.0)


def _finger_patch(centre, axis, radius, length, stride, *, origin, intr, size, tip):
    rows, cols = patch_grid(centre, stride, size, origin, intr)
    rays = patch_rays(rows, cols, origin, intr)
    kern = jax.vmap(jax.vmap(lambda r: ray_finger(r, centre, axis, radius, length, tip)))
    return PatchRender(_depth_or_zero(kern(rays)), rows, cols)


def render_fingers(
    hyp: Hypotheses,
    shape: H.HandShape,
    origin,
    intr: Intrinsics,
    *,
    size: int,
    strides,
    tip_extension_mm: float = 0.0,
) -> PatchRender:
    """Render the 15 finger parts once per (direction, position), shared by the twists (§2.6.8).

    ``strides`` (15,) int pixel strides (``patch_stride``); distal parts are rendered
    ``tip_extension_mm`` longer (the extension model of §2.6.4) when that is non-zero.
    Returns a PatchRender at (15, D, P, K, K).
    """
    out = []
    for tip in (False, True):
        idx = np.flatnonzero(FINGER_TIP == tip)
        parts = idx + 1
        ext = tip_extension_mm if tip else 0.0
        one = functools.partial(_finger_patch, origin=origin, intr=intr, size=size, tip=tip)
        over_p = jax.vmap(one, in_axes=(0, None, None, None, None))
        over_d = jax.vmap(over_p, in_axes=(0, 0, None, None, None))
        over_parts = jax.vmap(over_d, in_axes=(0, 0, 0, 0, 0))
        axis = hyp.direction[parts]
        centre = hyp.centre[parts] + 0.5 * ext * axis[:, :, None, :]
        r = over_parts(
            centre, axis, shape.radii[parts], shape.lengths[parts] + ext, jnp.asarray(strides)[idx]
        )
        out.append((idx, r))
    order = np.argsort(np.concatenate([o[0] for o in out]))
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b])[order], out[0][1], out[1][1])


def _palm_patch(centre, rotation, axes, half_length, stride, *, origin, intr, size):
    rows, cols = patch_grid(centre, stride, size, origin, intr)
    rays = patch_rays(rows, cols, origin, intr)
    kern = jax.vmap(jax.vmap(lambda r: ray_palm(r, centre, rotation, axes, half_length)))
    return PatchRender(_depth_or_zero(kern(rays)), rows, cols)


def render_palm(
    hyp: Hypotheses, shape: H.HandShape, origin, intr: Intrinsics, *, size: int, stride
) -> PatchRender:
    """Render the palm for every (direction, twist, position): PatchRender at (D, T, P, K, K)."""

    def one(c, R):
        half = 0.5 * shape.lengths[0]
        return _palm_patch(c, R, shape.palm_axes, half, stride, origin=origin, intr=intr, size=size)

    over_p = jax.vmap(one, in_axes=(0, None))
    over_t = jax.vmap(over_p, in_axes=(None, 0))
    over_d = jax.vmap(over_t, in_axes=(0, 0))
    return over_d(hyp.centre[0], hyp.rotation[0])
