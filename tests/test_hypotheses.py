"""Tests of jaxhand.hypotheses: counts, Fig. 2.10's rings, twists about the direction, positions."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import hand as H
from jaxhand import hypotheses as hy
from jaxhand import rotations as rot

CFG = hy.HypothesisConfig()  # Table 3.1
SMALL = hy.HypothesisConfig(n_directions=7, n_twists=3, n_positions=7)
generate = jax.jit(hy.generate, static_argnums=1)


def rest_parts():
    return H.forward(H.KinematicPose.rest(wrist=(0.0, 60.0, 1200.0)), H.HandShape.default())


def np_unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def table31():
    parts = rest_parts()
    return parts, generate(parts, CFG)


def test_counts_and_shapes(table31):
    parts, h = table31
    assert CFG.n == 8100 and (h.D, h.T, h.P, h.N) == (20, 5, 81, 8100)
    assert h.direction.shape == (16, 20, 3)
    assert h.rotation.shape == (16, 20, 5, 3, 3)
    assert h.centre.shape == (16, 20, 81, 3)
    assert h.flat_centre().shape == (16, 8100, 3) and h.flat_rotation().shape == (16, 8100, 3, 3)
    assert hash(CFG) == hash(hy.HypothesisConfig())
    assert CFG.ring_counts() == (7, 12)


def test_previous_pose_is_a_hypothesis(table31):
    parts, h = table31
    pp = h.part_poses(jnp.full(16, CFG.previous_index))
    np.testing.assert_allclose(pp.centre, parts.centre, atol=1e-4)
    np.testing.assert_allclose(pp.rotation, parts.rotation, atol=1e-5)
    d, t, p = (np.asarray(x) for x in h.unravel(CFG.previous_index))
    assert (d, t, p) == (0, CFG.n_twists // 2, 0)


def test_flat_index_order(table31):
    """n = (d·T + t)·P + p for the flat arrays and part_poses."""
    _, h = table31
    rng = np.random.default_rng(0)
    fc, fr = np.asarray(h.flat_centre()), np.asarray(h.flat_rotation())
    for _ in range(20):
        k, d, t, p = rng.integers(16), rng.integers(20), rng.integers(5), rng.integers(81)
        n = (d * 5 + t) * 81 + p
        np.testing.assert_array_equal(fc[k, n], np.asarray(h.centre)[k, d, p])
        np.testing.assert_array_equal(fr[k, n], np.asarray(h.rotation)[k, d, t])
        idx = jnp.full(16, n)
        np.testing.assert_array_equal(np.asarray(h.part_poses(idx).centre)[k], fc[k, n])


def test_directions_on_rings(table31):
    """Directions at the ring angles kΔ from the previous axis, evenly spaced on each ring, with
    neighbours about as far apart on every ring as the rings are from each other (Fig. 2.10)."""
    parts, h = table31
    prev = np.asarray(parts.axis)
    dirs = np.asarray(h.direction)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-5)
    ang = np.arccos(np.clip(np.einsum("kdi,ki->kd", dirs, prev), -1, 1))
    step = CFG.direction_range / 2
    expected = np.array([0.0] + [step] * 7 + [2 * step] * 12)
    np.testing.assert_allclose(ang, np.broadcast_to(expected, ang.shape), atol=2e-3)
    spacings = []
    for start, count in ((1, 7), (8, 12)):
        ring = dirs[:, start : start + count]
        chord = np.linalg.norm(ring - np.roll(ring, -1, axis=1), axis=-1)
        np.testing.assert_allclose(chord, chord[:, :1] * np.ones_like(chord), rtol=1e-3)
        # and each is the nearest neighbour of the previous one around the ring
        spacings.append(chord.mean())
    gap = 2 * math.sin(step / 2)
    assert all(abs(s / gap - 1) < 0.2 for s in spacings), (spacings, gap)


def test_twists_about_the_direction(table31):
    """Columns: first = the direction; t = zero twist has the previous normal projected onto the
    direction's normal plane; the other twists are rotations about the direction by ±k·range/2."""
    parts, h = table31
    Rh = np.asarray(h.rotation, np.float64)
    dirs = np.asarray(h.direction, np.float64)
    n0 = np.asarray(parts.normal, np.float64)
    np.testing.assert_allclose(
        Rh[..., :, 0], np.broadcast_to(dirs[:, :, None], Rh[..., 0].shape), atol=1e-5
    )
    assert np.all(np.asarray(rot.is_rotation(jnp.asarray(Rh, jnp.float32), atol=1e-4)))
    proj = n0[:, None] - np.einsum("kdi,ki->kd", dirs, n0)[..., None] * dirs
    np.testing.assert_allclose(Rh[:, :, 2, :, 2], np_unit(proj), atol=1e-5)
    tw = CFG.twist_angles()
    np.testing.assert_allclose(tw, np.linspace(-2 * np.pi / 9, 2 * np.pi / 9, 5))
    z0 = Rh[:, :, 2, :, 2]
    for t in range(5):
        zt = Rh[:, :, t, :, 2]
        # signed angle of zt from z0 about the direction
        s = np.einsum("kdi,kdi->kd", np.cross(z0, zt), dirs)
        c = np.einsum("kdi,kdi->kd", z0, zt)
        np.testing.assert_allclose(np.arctan2(s, c), tw[t], atol=1e-4)


def test_positions_in_the_sphere(table31):
    parts, h = table31
    off = CFG.position_offsets()
    assert off.shape == (81, 3)
    np.testing.assert_array_equal(off[0], 0.0)
    r = np.linalg.norm(off, axis=-1)
    assert r.max() <= CFG.position_range_mm + 1e-9
    np.testing.assert_allclose(r.max(), CFG.position_range_mm)
    h_mm = CFG.grid_spacing_mm()
    np.testing.assert_allclose(h_mm, 18.0 / math.sqrt(6))
    lattice = off / h_mm
    np.testing.assert_allclose(lattice, np.round(lattice), atol=1e-9)
    # 81 is exactly the lattice ball i² + j² + k² ≤ 6: symmetric, every point unique
    assert len({tuple(p) for p in np.round(lattice).astype(int)}) == 81
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(
        np.asarray(h.centre) - np.asarray(parts.centre)[:, None, None],
        np.broadcast_to(off, (16, 20, 81, 3)),
        atol=1e-3,
    )


@pytest.mark.parametrize("n", [1, 2, 7, 27, 30, 100])
def test_position_counts(n):
    off = hy.HypothesisConfig(n_positions=n).position_offsets()
    assert off.shape == (n, 3)
    np.testing.assert_array_equal(off[0], 0.0)
    assert np.linalg.norm(off, axis=-1).max() <= 18.0 + 1e-9
    assert len({tuple(np.round(p, 6)) for p in off}) == n


@pytest.mark.parametrize("D", [1, 2, 5, 9, 20, 33])
def test_direction_counts(D):
    cfg = hy.HypothesisConfig(n_directions=D)
    t = cfg.direction_table()
    assert t.shape == (D, 3) and sum(cfg.ring_counts()) == D - 1
    np.testing.assert_array_equal(t[0], [1.0, 0.0, 0.0])
    assert np.all(np.arccos(np.clip(t[:, 0], -1, 1)) <= cfg.direction_range + 1e-9)


def test_config_validation():
    with pytest.raises(ValueError):
        hy.HypothesisConfig(n_twists=0)
    with pytest.raises(ValueError):
        hy.HypothesisConfig(direction_range=math.pi)
    with pytest.raises(ValueError):
        hy.HypothesisConfig(n_directions=5, n_rings=5)


def _rotation_from(axis, normal):
    return np.asarray(
        rot.rotation_from_axis_normal(jnp.asarray(axis), jnp.asarray(normal)), np.float64
    )


unit3 = st.tuples(*[st.floats(-1, 1)] * 3).map(np.array).filter(lambda v: np.linalg.norm(v) > 0.2)


@settings(max_examples=20, deadline=None)
@given(axis=unit3, normal=unit3, camera_z=st.booleans(), wide=st.booleans())
def test_property_degenerate_frames(axis, normal, camera_z, wide):
    """Any previous frame, including an axis along the camera z, and directions that reach the
    previous normal (range π/2: the projection of the normal degenerates there): rotations stay
    orthonormal, first column = direction, previous pose included."""
    if camera_z:
        axis = np.array([0.0, 0.0, 1.0])
    if abs(np.dot(np_unit(axis), np_unit(normal))) > 0.99:
        normal = normal + np.array([0.3, -0.5, 0.2])
    R0 = _rotation_from(axis, normal)
    cfg = hy.HypothesisConfig(
        n_directions=5,
        n_twists=3,
        n_positions=3,
        n_rings=1,
        direction_range=math.pi / 2 if wide else 0.6,
    )
    centre = np.tile([10.0, -5.0, 900.0], (16, 1))
    prev = H.PartPoses(
        jnp.asarray(centre, jnp.float32), jnp.asarray(np.tile(R0, (16, 1, 1)), jnp.float32)
    )
    h = generate(prev, cfg)
    Rh = np.asarray(h.rotation)
    assert np.all(np.isfinite(Rh))
    assert np.all(np.asarray(rot.is_rotation(h.rotation, atol=1e-4)))
    np.testing.assert_allclose(
        Rh[..., :, 0],
        np.broadcast_to(np.asarray(h.direction)[:, :, None], Rh[..., 0].shape),
        atol=1e-5,
    )
    np.testing.assert_allclose(Rh[:, 0, cfg.zero_twist], np.tile(R0, (16, 1, 1)), atol=1e-5)
    if wide:
        # ring of 4 at π/2: one direction is the previous normal itself
        assert np.max(np.abs(np.asarray(h.direction)[0] @ R0[:, 2])) > 0.9999
