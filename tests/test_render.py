"""Tests of jaxhand.render: ray–quadric depth against a plain-NumPy solution of eq. 2.11."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import hand as H
from jaxhand import hypotheses as hy
from jaxhand import render as R
from jaxhand.camera import KINECT_V1, pixel_rays

# ----------------------------------------------------------------------------- NumPy reference
#
# Written from §2.6.2: a quadric (x − x₀)ᵀ A (x − x₀) = 1 with A = R Q Rᵀ, Q = diag(1/r²), and the
# ray t·v; the roots t = b/a ± √((b/a)² − c/a) with a = vᵀAv, b = x₀ᵀAv, c = x₀ᵀAx₀ − 1, the
# minus sign the visible one. The solid is cut by the planes through the end points orthogonal
# to the axis: its visible point is either the near root, if it lies between the planes, or a
# point of an end plane inside the quadric. Candidates are enumerated and the nearest kept.


def np_quadric_solid(v, x0, Rm, inv_r2, half_length):
    """Depth (t·v_z) of rays v (M, 3) into the solid {(x−x₀)ᵀA(x−x₀) ≤ 1, |(x−x₀)·R₁| ≤ h}."""
    v = np.asarray(v, np.float64).reshape(-1, 3)
    x0, Rm = np.asarray(x0, np.float64), np.asarray(Rm, np.float64)
    A = Rm @ np.diag(inv_r2) @ Rm.T
    a = np.einsum("mi,ij,mj->m", v, A, v)
    b = v @ A @ x0
    c = x0 @ A @ x0 - 1.0
    best = np.full(len(v), np.inf)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = (b / a) ** 2 - c / a
        t = b / a - np.sqrt(disc)
        ok = (a > 0) & (disc >= 0)
        s = (t[:, None] * v - x0) @ Rm[:, 0]
        ok &= (np.abs(s) <= half_length) & (t > 0)
        best = np.where(ok, t * v[:, 2], best)
        axis = Rm[:, 0]
        for side in (-1.0, 1.0):
            # plane through x₀ + side·h·axis, normal axis
            tp = (x0 @ axis + side * half_length) / (v @ axis)
            p = tp[:, None] * v - x0
            q = np.einsum("mi,ij,mj->m", p, A, p)
            okp = np.isfinite(tp) & (tp > 0) & (q <= 1.0)
            best = np.where(okp & (tp * v[:, 2] < best), tp * v[:, 2], best)
    return best


def np_frame(axis):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    z = helper - helper @ axis * axis
    z /= np.linalg.norm(z)
    return np.stack([axis, np.cross(z, axis), z], axis=-1)


def np_cylinder(v, centre, axis, radius, half_length):
    return np_quadric_solid(v, centre, np_frame(axis), [0.0, radius**-2, radius**-2], half_length)


def np_sphere(v, centre, radius):
    return np_quadric_solid(v, centre, np.eye(3), [radius**-2] * 3, np.inf)


def np_fingertip(v, centre, axis, radius, length):
    axis = np.asarray(axis, float)
    cyl = np_cylinder(v, centre - 0.5 * radius * axis, axis, radius, 0.5 * (length - radius))
    cap = np_sphere(v, centre + (0.5 * length - radius) * axis, radius)
    return np.minimum(cyl, cap)


def np_palm(v, centre, Rm, axes, half_length):
    return np_quadric_solid(v, centre, Rm, 1.0 / np.asarray(axes, float) ** 2, half_length)


def np_render_part(k, centre, Rm, shape, v, tip_extension=0.0):
    """Depth of part k (pose centre, Rm) for rays v (M, 3); inf on a miss."""
    L = float(shape.lengths[k])
    rho = float(shape.radii[k])
    axis = np.asarray(Rm)[:, 0]
    if k == 0:
        return np_palm(v, centre, Rm, np.asarray(shape.palm_axes), 0.5 * L)
    if k in H.DISTAL_PARTS:
        c = np.asarray(centre) + 0.5 * tip_extension * axis
        return np_fingertip(v, c, axis, rho, L + tip_extension)
    return np_cylinder(v, centre, axis, rho, 0.5 * L)


# ----------------------------------------------------------------------------- helpers

ray_cyl = jax.jit(jax.vmap(R.ray_cylinder, in_axes=(0, None, None, None, None)))
ray_sph = jax.jit(jax.vmap(R.ray_sphere, in_axes=(0, None, None)))
ray_tip = jax.jit(jax.vmap(R.ray_fingertip, in_axes=(0, None, None, None, None)))
ray_palm = jax.jit(jax.vmap(R.ray_palm, in_axes=(0, None, None, None, None)))


def grid_rays(centre, half_px=30, step=1):
    u0, v0 = (KINECT_V1.fx * centre[0] / centre[2] + KINECT_V1.cx,
              KINECT_V1.fy * centre[1] / centre[2] + KINECT_V1.cy)  # fmt: skip
    g = np.arange(-half_px, half_px + 1, step)
    uu, vv = np.meshgrid(u0 + g, v0 + g)
    return pixel_rays(uu.ravel(), vv.ravel(), KINECT_V1)


def unit(x):
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


def compare(depth_jax, depth_np, atol=0.02):
    dj, dn = np.asarray(depth_jax, np.float64), np.asarray(depth_np)
    hj, hn = np.isfinite(dj), np.isfinite(dn)
    # pixels at the silhouette can flip between hit and miss by rounding only
    assert np.mean(hj != hn) < 0.01, f"{np.sum(hj != hn)} of {len(dj)} pixels disagree on hit"
    both = hj & hn
    assert both.sum() > 20
    np.testing.assert_allclose(dj[both], dn[both], atol=atol, rtol=0)


# ----------------------------------------------------------------------------- kernels


@pytest.mark.parametrize(
    "axis",
    [(1.0, 0.2, 0.1), (0.0, 1.0, 0.0), (0.3, -0.4, 0.87), (0.0, 0.0, 1.0), (0.05, 0.0, -1.0)],
)
def test_cylinder_vs_numpy(axis):
    centre = np.array([20.0, -15.0, 900.0])
    a = unit(axis)
    v = grid_rays(centre)
    compare(
        ray_cyl(jnp.asarray(v, jnp.float32), centre, a, 9.0, 22.0),
        np_cylinder(v, centre, a, 9.0, 22.0),
    )


def test_cylinder_end_planes_cut():
    """A cylinder along x: rays beyond the end planes miss, just inside hit."""
    centre = np.array([0.0, 0.0, 1000.0])
    a = np.array([1.0, 0.0, 0.0])
    h = 20.0
    xs = np.array([-h - 0.5, -h + 0.5, 0.0, h - 0.5, h + 0.5])
    v = np.stack([xs / 990.0, np.zeros(5), np.ones(5)], axis=-1)  # through the near surface z=990
    d = np.asarray(ray_cyl(jnp.asarray(v, jnp.float32), centre, a, 10.0, h))
    assert np.isinf(d[0]) and np.isinf(d[-1])
    np.testing.assert_allclose(d[1:4], 990.0, atol=1e-2)
    # seen along its axis the solid shows its flat end (end plane inside the radius)
    d_end = np.asarray(
        ray_cyl(jnp.zeros((1, 3)).at[0, 2].set(1.0), centre, np.array([0.0, 0, 1]), 10.0, h)
    )
    np.testing.assert_allclose(d_end, 1000.0 - h, atol=1e-3)


@pytest.mark.parametrize("axis", [(1.0, 0.1, 0.0), (0.2, 0.3, -0.93), (0.0, 0.0, 1.0)])
def test_fingertip_vs_numpy(axis):
    centre = np.array([-10.0, 5.0, 700.0])
    a = unit(axis)
    v = grid_rays(centre, 40)
    compare(
        ray_tip(jnp.asarray(v, jnp.float32), centre, a, 8.0, 25.0),
        np_fingertip(v, centre, a, 8.0, 25.0),
    )


def test_sphere_vs_numpy_and_formula():
    centre = np.array([30.0, 40.0, 1200.0])
    v = grid_rays(centre, 10)
    compare(ray_sph(jnp.asarray(v, jnp.float32), centre, 12.0), np_sphere(v, centre, 12.0))
    # through the centre: depth = |c| − ρ along the ray, times v_z / |v|
    vc = centre / centre[2]
    d = float(ray_sph(jnp.asarray(vc[None], jnp.float32), centre, 12.0)[0])
    np.testing.assert_allclose(
        d, (np.linalg.norm(centre) - 12.0) * centre[2] / np.linalg.norm(centre), atol=1e-2
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_palm_vs_numpy(seed):
    rng = np.random.default_rng(seed)
    shape = H.HandShape.default()
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    Rm = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    centre = np.array([10.0, -20.0, 1100.0])
    axes, h = np.asarray(shape.palm_axes), 0.5 * float(shape.lengths[0])
    v = grid_rays(centre, 40)
    dj = ray_palm(
        jnp.asarray(v, jnp.float32),
        jnp.asarray(centre, jnp.float32),
        jnp.asarray(Rm, jnp.float32),
        axes,
        h,
    )
    compare(dj, np_palm(v, centre, Rm, axes, h))


def test_grazing_and_miss_are_finite_with_finite_gradients():
    """Rays tangent to the cylinder, parallel to its axis, and far misses: finite values/grads."""
    centre = jnp.array([0.0, 0.0, 1000.0])
    a = jnp.array([0.0, 1.0, 0.0])
    rho = 10.0
    # tangent ray: passes x = ρ at z = 1000 (grazes the side)
    tangent = jnp.array([rho / 1000.0, 0.0, 1.0])
    parallel = jnp.array([0.0, 0.0, 1.0])
    along = jnp.array([0.0, 1.0, 1e-12]) / 1.0  # nearly parallel to the axis, never in front
    far = jnp.array([0.5, 0.5, 1.0])

    def soft(c, ray):
        d = R.ray_cylinder(ray, c, a, rho, 20.0)
        return jnp.where(jnp.isfinite(d), d, 0.0)

    for ray in (tangent, parallel, along, far):
        g = jax.grad(soft)(centre, ray)
        assert np.all(np.isfinite(np.asarray(g))), ray
        assert np.isfinite(float(soft(centre, ray)))
    # slightly inside the tangent: a hit at ~ the tangent depth
    d = float(R.ray_cylinder(jnp.array([(rho - 0.01) / 1000.0, 0.0, 1.0]), centre, a, rho, 20.0))
    assert abs(d - 1000.0) < 1.0
    assert np.isinf(
        float(R.ray_cylinder(jnp.array([(rho + 0.05) / 1000.0, 0.0, 1.0]), centre, a, rho, 20.0))
    )

    def soft_palm(c, ray):
        d = R.ray_palm(ray, c, jnp.eye(3), jnp.array([40.0, 30.0, 10.0]), 25.0)
        return jnp.where(jnp.isfinite(d), d, 0.0)

    for ray in (jnp.array([0.03, 0.0, 1.0]), jnp.array([0.025, 0.0, 1.0]), far):
        assert np.all(np.isfinite(np.asarray(jax.grad(soft_palm)(centre, ray))))


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
    st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(4.0, 15.0),
)  # fmt: skip
def test_cylinder_property_vs_numpy(ax, ay, az, rx, ry, rho):
    a = np.array([ax, ay, az])
    if np.linalg.norm(a) < 0.1:
        a = np.array([0.0, 0.0, 1.0])
    a = unit(a)
    centre = np.array([5.0, -3.0, 800.0])
    v = np.array([[rx, ry, 1.0]])
    dj = float(ray_cyl(jnp.asarray(v, jnp.float32), centre, a, rho, 18.0)[0])
    dn = float(np_cylinder(v, centre, a, rho, 18.0)[0])
    if np.isfinite(dn) and np.isfinite(dj):
        assert abs(dj - dn) < 0.05
    elif np.isfinite(dn) != np.isfinite(dj):
        # only allowed right at the silhouette: a ray slightly moved agrees again
        lo = np_cylinder(v * [0.999, 0.999, 1], centre, a, rho, 18.0)[0]
        hi = np_cylinder(v * [1.001, 1.001, 1], centre, a, rho, 18.0)[0]
        assert np.isfinite(lo) != np.isfinite(hi)


# ----------------------------------------------------------------------------- patches

SHAPE = H.HandShape.default()
CFG = hy.HypothesisConfig(n_directions=5, n_twists=3, n_positions=7)
ORIGIN = jnp.array([256, 176], jnp.int32)


@pytest.fixture(scope="module")
def scene():
    parts = H.forward(H.KinematicPose.rest(wrist=(0.0, 60.0, 1200.0)), SHAPE)
    hyp = hy.generate(parts, CFG)
    return parts, hyp


_render_fingers = jax.jit(
    lambda hyp, strides: R.render_fingers(hyp, SHAPE, ORIGIN, KINECT_V1, size=26, strides=strides)
)
_render_palm = jax.jit(
    lambda hyp, s: R.render_palm(hyp, SHAPE, ORIGIN, KINECT_V1, size=32, stride=s)
)


def test_finger_patches_vs_numpy_and_shared_twists(scene):
    """(15, D, P) finger renders equal the NumPy render of each hypothesis, for every twist."""
    parts, hyp = scene
    strides = jnp.ones(15, jnp.int32)
    out = _render_fingers(hyp, strides)
    assert out.depth.shape == (15, CFG.n_directions, CFG.n_positions, 26, 26)
    flat_R = np.asarray(hyp.flat_rotation())
    flat_c = np.asarray(hyp.flat_centre())
    rng = np.random.default_rng(0)
    for k in (1, 5, 6, 15):
        for n in rng.choice(CFG.n, 3, replace=False):
            d, t, p = (int(x) for x in hyp.unravel(n))
            rows, cols = np.asarray(out.rows[k - 1, d, p]), np.asarray(out.cols[k - 1, d, p])
            uu, vv = np.meshgrid(cols + 256, rows + 176)
            v = pixel_rays(uu.ravel(), vv.ravel(), KINECT_V1)
            ref = np_render_part(k, flat_c[k, n], flat_R[k, n], SHAPE, v)  # twist t's rotation
            got = np.asarray(out.depth[k - 1, d, p]).ravel()
            got = np.where(got > 0, got, np.inf)
            compare(got, ref)
            # the patch holds the whole part: its border is empty
            border = np.concatenate(
                [got.reshape(26, 26)[[0, -1]].ravel(), got.reshape(26, 26)[:, [0, -1]].ravel()]
            )
            assert np.all(np.isinf(border))


def test_palm_patches_depend_on_twist(scene):
    parts, hyp = scene
    out = _render_palm(hyp, jnp.int32(2))
    assert out.depth.shape == (CFG.n_directions, CFG.n_twists, CFG.n_positions, 32, 32)
    flat_R = np.asarray(hyp.flat_rotation())
    flat_c = np.asarray(hyp.flat_centre())
    for n in (0, 11, CFG.n - 1):
        d, t, p = (int(x) for x in hyp.unravel(n))
        rows, cols = np.asarray(out.rows[d, t, p]), np.asarray(out.cols[d, t, p])
        assert np.all(np.diff(rows) == 2)
        uu, vv = np.meshgrid(cols + 256, rows + 176)
        v = pixel_rays(uu.ravel(), vv.ravel(), KINECT_V1)
        ref = np_render_part(0, flat_c[0, n], flat_R[0, n], SHAPE, v)
        got = np.asarray(out.depth[d, t, p]).ravel()
        compare(np.where(got > 0, got, np.inf), ref)
    # twisting the palm changes its silhouette (not rotationally symmetric)
    a, b = np.asarray(out.depth[1, 0, 0] > 0), np.asarray(out.depth[1, 2, 0] > 0)
    assert np.sum(a != b) > 10


def test_patch_stride_covers_the_part():
    b = np.asarray(R.bound_radius(SHAPE, 10.0))
    s_far = np.asarray(R.patch_stride(jnp.full(16, 1200.0), b, 28, KINECT_V1))
    s_near = np.asarray(R.patch_stride(jnp.full(16, 500.0), b, 28, KINECT_V1))
    assert np.all(s_far[1:] == 1) and np.all(s_near >= s_far) and np.any(s_near > 1)
    for z, s in ((1200.0, s_far), (500.0, s_near)):
        diameter = 2 * KINECT_V1.fx * b / (z - b)  # projected bounding ball, on axis
        assert np.all(s * 28 >= diameter)


def test_bound_radius_contains_the_part():
    """Every surface point of each part (sampled) lies within its bounding radius, and the
    radius is attained (tight)."""
    rng = np.random.default_rng(1)
    b = np.asarray(R.bound_radius(SHAPE, 10.0))
    L, rho = np.asarray(SHAPE.lengths), np.asarray(SHAPE.radii)
    for k in range(1, 16):
        s = rng.uniform(-L[k] / 2, L[k] / 2, 4000)
        ang = rng.uniform(0, 2 * np.pi, 4000)
        far = np.sqrt(s**2 + rho[k] ** 2)
        if k in H.DISTAL_PARTS:
            far = np.maximum(far, L[k] / 2 + 10.0)  # extended tip point
        assert far.max() <= b[k] + 1e-4
        assert far.max() >= b[k] - 0.5
        del ang
    a = np.asarray(SHAPE.palm_axes)
    h = L[0] / 2
    u = rng.normal(size=(20000, 3))
    p = u / np.linalg.norm(u, axis=1, keepdims=True) * a
    p = p[np.abs(p[:, 0]) <= h]
    assert np.linalg.norm(p, axis=1).max() <= b[0] + 1e-4


def test_patch_plane_matches_patch_rays():
    rows = jnp.arange(5, dtype=jnp.int32) * 2 - 3
    cols = jnp.arange(4, dtype=jnp.int32) + 60
    origin = jnp.array([100, 50], jnp.int32)
    rays = np.asarray(R.patch_rays(rows, cols, origin, KINECT_V1))
    x, y, vv = (np.asarray(a) for a in R.patch_plane(rows, cols, origin, KINECT_V1))
    xb, yb = np.broadcast_arrays(x, y)
    np.testing.assert_allclose(rays[..., 0], xb, rtol=1e-6)
    np.testing.assert_allclose(rays[..., 1], yb, rtol=1e-6)
    np.testing.assert_allclose(np.sum(rays**2, axis=-1), vv, rtol=1e-6)


PALM_HALF = 0.5 * float(SHAPE.lengths[0])
_palm_grad = jax.jit(
    jax.grad(
        lambda c, Rm, ray, axes: jnp.where(
            jnp.isfinite(d := R.ray_palm(ray, c, Rm, axes, PALM_HALF)), d, 0.0
        ),
        argnums=(0, 1),
    )
)
_ray_palm1 = jax.jit(R.ray_palm)


@settings(max_examples=12, deadline=None)
@given(st.floats(0, 2 * np.pi), st.floats(-1, 1), st.floats(0, 2 * np.pi), st.floats(0, 2 * np.pi))
def test_palm_grazing_rays_property(theta, cphi, r, beta):
    """Rays found by bisection right at the palm's silhouette (grazing the ellipsoid or an edge of
    an end plane), in a random direction from the centre: depth within the NumPy reference where
    both hit, and finite gradients on both sides of the silhouette."""
    phi = np.arcsin(cphi)
    Rm = np.asarray(H.PartPoses.from_euler(jnp.zeros(3), jnp.array([theta, phi, r])).rotation)
    centre = np.array([15.0, -10.0, 1000.0])
    axes = np.asarray(SHAPE.palm_axes)
    h = PALM_HALF
    c_img = centre[:2] / centre[2]
    step = np.array([np.cos(beta), np.sin(beta)])

    def ray_at(s):
        return np.array([*(c_img + s * step), 1.0])

    lo, hi = 0.0, 0.2  # hit at the centre, miss 200 mm off at 1 m
    assert np.isfinite(np_palm(ray_at(lo)[None], centre, Rm, axes, h)[0])
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if np.isfinite(np_palm(ray_at(mid)[None], centre, Rm, axes, h)[0]):
            lo = mid
        else:
            hi = mid
    args = (jnp.asarray(centre, jnp.float32), jnp.asarray(Rm, jnp.float32))
    for s in (lo, hi, lo - 1e-5, hi + 1e-5):
        ray = jnp.asarray(ray_at(s), jnp.float32)
        g = _palm_grad(*args, ray, jnp.asarray(axes))
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g)
    inner = ray_at(lo - 1e-4)
    dj = float(_ray_palm1(jnp.asarray(inner, jnp.float32), *args, jnp.asarray(axes), h))
    dn = float(np_palm(inner[None], centre, Rm, axes, h)[0])
    if np.isfinite(dj):
        assert abs(dj - dn) < 0.5  # 0.1 mm in from the silhouette the surface is steep
