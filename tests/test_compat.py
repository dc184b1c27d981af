"""Compatibilities ψ (§2.6.5–2.6.7) against plain-NumPy references written from the thesis."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import compat
from jaxhand import hand as H
from jaxhand import rotations as rot
from jaxhand.hypotheses import Hypotheses, HypothesisConfig, generate

CFG = compat.CompatConfig()
LIMITS = H.JointLimits.default()


# ----------------------------------------------------------------------------- NumPy reference


def ref_prox(xc, vc, xp, vp, cfg=CFG):
    """§2.6.5 for one pair of end points, as written in the thesis."""
    v = vc + vp
    v = v / np.linalg.norm(v)
    d = xc - xp
    d_length = d @ v
    d_prox2 = d @ d - d_length**2
    return -d_prox2 / cfg.sigma_prox**2 - d_length**2 / cfg.sigma_length**2


def ref_angles(R0, R1):
    """§2.6.6: Ê = E0ᵀ E1, a = −asin Ê12, f = asin(Ê13 / cos a), t = atan2(Ê32, Ê22)."""
    E = R0.T @ R1
    a = -math.asin(np.clip(E[0, 1], -1, 1))
    f = math.asin(np.clip(E[0, 2] / math.cos(a), -1, 1))
    t = math.atan2(E[2, 1], E[1, 1])
    return np.array([f, a, t]), E[0, 0] > 0


def ref_interval(lo, hi, prev, w):
    """§2.6.7: limits ∩ window around the previous value, else the closest limit point."""
    a, b = max(lo, prev - w), min(hi, prev + w)
    if a > b:
        c = min(max(prev, lo), hi)
        return c, c
    return a, b


def ref_log_ang(angles, valid, lo, hi, cfg=CFG):
    if not valid:
        return -cfg.invalid_penalty
    sig = [cfg.sigma_flex, cfg.sigma_abd, cfg.sigma_twist]
    total = 0.0
    for k in range(3):
        inside = lo[k] <= angles[k] <= hi[k]
        dist = 0.0 if inside else min(abs(angles[k] - lo[k]), abs(angles[k] - hi[k]))
        total -= (dist / sig[k]) ** 2
    return total


def ref_intervals(prev, cfg=CFG):
    lo, hi = np.asarray(LIMITS.lo, float), np.asarray(LIMITS.hi, float)
    w = [cfg.window_flex, cfg.window_abd, cfg.window_twist]
    out_lo, out_hi = np.zeros((15, 3)), np.zeros((15, 3))
    for j in range(15):
        for k in range(3):
            out_lo[j, k], out_hi[j, k] = ref_interval(lo[j, k], hi[j, k], prev[j, k], w[k])
    return out_lo, out_hi


# ----------------------------------------------------------------------------- hypotheses


def random_hyps(rng, D, T, P, *, spread=0.25, pos=12.0, handedness="right"):
    """Hypotheses scattered around a random hand pose (wide enough for invalid joints)."""
    shape = H.HandShape.default(handedness=handedness)
    angles = rng.uniform(np.asarray(LIMITS.lo), np.asarray(LIMITS.hi)) * 0.5
    pose = H.KinematicPose(
        jnp.asarray([10.0, -20.0, 650.0], jnp.float32),
        jnp.asarray(rot.euler_to_matrix(*rng.uniform(-1, 1, 3)), jnp.float32),
        jnp.asarray(angles, jnp.float32),
    )
    parts = H.forward(pose, shape)
    R0 = np.asarray(parts.rotation, float)
    axis = R0[:, None, :, 0] + spread * rng.normal(size=(16, D, 3))
    base = np.asarray(rot.rotation_from_axis_normal(axis, R0[:, None, :, 2] + 0 * axis))
    twist = rng.uniform(-1.0, 1.0, size=(16, D, T))
    R = base[:, :, None] @ np.asarray(rot.rot_x(twist))
    centre = np.asarray(parts.centre)[:, None, None] + pos * rng.normal(size=(16, D, P, 3))
    hyps = Hypotheses(
        direction=jnp.asarray(R[:, :, 0, :, 0], jnp.float32),
        rotation=jnp.asarray(R, jnp.float32),
        centre=jnp.asarray(centre, jnp.float32),
    )
    return hyps, shape, pose


def np_hyps(hyps):
    return (np.asarray(hyps.direction, float), np.asarray(hyps.rotation, float),
            np.asarray(hyps.centre, float))  # fmt: skip


# ----------------------------------------------------------------------------- formulas


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-3.5, 3.5), min_size=3, max_size=3),
    st.lists(st.floats(0.0, 1.5), min_size=3, max_size=3),
)
def test_valid_intervals_property(prev_row, width):
    """Window ∩ limits, and the closest limit point where they do not meet (§2.6.7)."""
    cfg = compat.CompatConfig(window_flex=width[0], window_abd=width[1], window_twist=width[2])
    prev = np.tile(np.asarray(prev_row), (15, 1))
    lo, hi = compat.valid_intervals(LIMITS, jnp.asarray(prev, jnp.float32), cfg)
    rlo, rhi = ref_intervals(prev, cfg)
    np.testing.assert_allclose(np.asarray(lo), rlo, atol=1e-6)
    np.testing.assert_allclose(np.asarray(hi), rhi, atol=1e-6)
    assert np.all(np.asarray(lo) <= np.asarray(hi))


def test_valid_intervals_cases():
    """Inside, overlapping, and both empty-intersection fallbacks, by hand."""
    lo0, hi0 = float(LIMITS.lo[3, 0]), float(LIMITS.hi[3, 0])  # index MCP flexion
    w = CFG.window_flex
    prev = np.zeros((15, 3))
    cases = [
        (0.1, (0.1 - w, 0.1 + w)),  # window inside the limits
        (hi0 + 0.1, (hi0 + 0.1 - w, hi0)),  # overlapping the upper limit
        (hi0 + w + 0.3, (hi0, hi0)),  # beyond: the closest limit point
        (lo0 - w - 0.3, (lo0, lo0)),
    ]
    for value, (elo, ehi) in cases:
        prev[3, 0] = value
        lo, hi = compat.valid_intervals(LIMITS, jnp.asarray(prev, jnp.float32))
        assert float(lo[3, 0]) == pytest.approx(elo, abs=1e-6)
        assert float(hi[3, 0]) == pytest.approx(ehi, abs=1e-6)
    lo, hi = compat.valid_intervals(LIMITS, None)
    np.testing.assert_array_equal(np.asarray(lo), np.asarray(LIMITS.lo))


def test_log_psi_prox_formula():
    rng = np.random.default_rng(1)
    xc, xp = rng.normal(size=(50, 3)) * 20, rng.normal(size=(50, 3)) * 20
    vc = rng.normal(size=(50, 3))
    vp = rng.normal(size=(50, 3))
    vc /= np.linalg.norm(vc, axis=1, keepdims=True)
    vp /= np.linalg.norm(vp, axis=1, keepdims=True)
    got = np.asarray(compat.log_psi_prox(*(jnp.asarray(a, jnp.float32) for a in (xc, vc, xp, vp))))
    want = [ref_prox(xc[i], vc[i], xp[i], vp[i]) for i in range(50)]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    # opposite axes: no mean direction; finite, and the whole distance counts as d_prox
    v = np.array([1.0, 0.0, 0.0])
    d = jnp.asarray([3.0, 4.0, 0.0])
    val = compat.log_psi_prox(d, jnp.asarray(v), jnp.zeros(3), jnp.asarray(-v))
    assert np.isfinite(float(val)) and float(val) == pytest.approx(-25.0 / 225.0, rel=1e-5)


def test_log_psi_ang_invalid_is_finite_penalty():
    R0 = jnp.eye(3)
    R1 = rot.rot_z(jnp.asarray(np.linspace(-np.pi, np.pi, 41)))  # passes through Ê11 ≤ 0
    lo, hi = LIMITS.lo[3], LIMITS.hi[3]
    val = np.asarray(compat.log_psi_ang(R0, R1, lo, hi))
    assert np.all(np.isfinite(val))
    E11 = np.cos(np.linspace(-np.pi, np.pi, 41))
    assert np.all(val[E11 <= 0] == -CFG.invalid_penalty)
    assert np.all(val[E11 > 1e-3] > -CFG.invalid_penalty)


# ----------------------------------------------------------------------------- tables

ang_tables = jax.jit(compat.ang_tables, static_argnames="config")
finger_tables = jax.jit(compat.finger_prox_tables)
palm_prox = jax.jit(compat.palm_prox)


@pytest.mark.parametrize("handedness", ["right", "left"])
def test_ang_tables_vs_reference(handedness):
    rng = np.random.default_rng(2 if handedness == "right" else 3)
    D, T, P = 3, 2, 2
    hyps, shape, pose = random_hyps(rng, D, T, P, spread=0.6, handedness=handedness)
    prev = np.asarray(pose.angles) + rng.normal(size=(15, 3)) * 0.3
    lo, hi = compat.valid_intervals(LIMITS, jnp.asarray(prev, jnp.float32))
    got = np.asarray(ang_tables(hyps, shape, lo, hi))
    rlo, rhi = ref_intervals(prev)
    _, R, _ = np_hyps(hyps)
    side = np.array([1.0, shape.side, shape.side])
    n_invalid = 0
    for j in range(15):
        c, p = j + 1, H.PARENT[j + 1]
        for dc in range(D):
            for tc in range(T):
                for dp in range(D):
                    for tp in range(T):
                        ang, valid = ref_angles(R[p, dp, tp], R[c, dc, tc])
                        n_invalid += not valid
                        want = ref_log_ang(ang * side, valid, rlo[j], rhi[j])
                        assert got[j, dc, tc, dp, tp] == pytest.approx(want, rel=2e-4, abs=2e-3)
    assert n_invalid > 0  # the sample reaches Ê11 ≤ 0
    assert np.all(np.isfinite(got))


def test_finger_prox_tables_vs_reference():
    rng = np.random.default_rng(4)
    D, T, P = 3, 2, 4
    hyps, shape, _ = random_hyps(rng, D, T, P)
    got = np.asarray(finger_tables(hyps, shape))  # (5, 2, Dp, Dc, Pc, Pp)
    v, _, c = np_hyps(hyps)
    L = np.asarray(shape.lengths, float)
    for k in range(5):
        for lv in (1, 2):
            ch, pa = H.FINGER_PARTS[k, lv], H.FINGER_PARTS[k, lv - 1]
            for dp in range(D):
                for dc in range(D):
                    for pc in range(P):
                        for pp in range(P):
                            xc = c[ch, dc, pc] - L[ch] / 2 * v[ch, dc]
                            xp = c[pa, dp, pp] + L[pa] / 2 * v[pa, dp]
                            want = ref_prox(xc, v[ch, dc], xp, v[pa, dp])
                            assert got[k, lv - 1, dp, dc, pc, pp] == pytest.approx(
                                want, rel=1e-4, abs=1e-3
                            )


def ref_palm_table(hyps, shape, k):
    """(Dc, Pc, Dp, Tp, Pp) ψ_prox of finger k's first part against the palm, from palm_point."""
    v, R, c = np_hyps(hyps)
    D, T, P = R.shape[1], R.shape[2], c.shape[2]
    ch = H.FINGER_PARTS[k, 0]
    L = np.asarray(shape.lengths, float)
    att = np.asarray(shape.attachments, float)[k]
    out = np.zeros((D, P, D, T, P))
    for dc in range(D):
        for pc in range(P):
            xc = c[ch, dc, pc] - L[ch] / 2 * v[ch, dc]
            for dp in range(D):
                for tp in range(T):
                    for pp in range(P):
                        xp = c[0, dp, pp] + R[0, dp, tp] @ att
                        out[dc, pc, dp, tp, pp] = ref_prox(xc, v[ch, dc], xp, v[0, dp])
    return out


def test_palm_prox_vs_reference():
    """The factored palm form (K + X + h) and all its reductions against the dense reference."""
    rng = np.random.default_rng(5)
    D, T, P = 3, 3, 4
    hyps, shape, _ = random_hyps(rng, D, T, P)
    pp = palm_prox(hyps, shape)
    G = jnp.asarray(rng.normal(size=(T, D, P)), jnp.float32)
    A = jnp.asarray(rng.normal(size=(T, P)), jnp.float32)
    for k in (0, 2):
        ref = ref_palm_table(hyps, shape, k)
        m = jax.tree.map(lambda x, k=k: x[k], pp)
        # the palm's twist changes the attachment point: ψ_prox depends on t_p here
        assert np.ptp(ref, axis=3).max() > 1e-3
        for dp in range(D):
            tab = np.asarray(m.table(dp))  # (Tp, Dc, Pc, Pp)
            np.testing.assert_allclose(tab, np.transpose(ref[:, :, dp], (2, 0, 1, 3)),
                                       rtol=1e-4, atol=2e-3)  # fmt: skip
            up = np.max(np.asarray(G)[..., None] + np.transpose(ref[:, :, dp], (2, 0, 1, 3)),
                        axis=(1, 2))  # fmt: skip
            np.testing.assert_allclose(np.asarray(m.up(G, dp)), up, rtol=1e-4, atol=2e-3)
            down = np.max(np.asarray(A)[:, None, None] + np.transpose(ref[:, :, dp], (2, 0, 1, 3)),
                          axis=-1)  # fmt: skip
            np.testing.assert_allclose(np.asarray(m.down(A, dp)), down, rtol=1e-4, atol=2e-3)
        np.testing.assert_allclose(np.asarray(m.at(1, 2, 3)), ref[:, :, 1, 2, 3], atol=2e-3)
        np.testing.assert_allclose(np.asarray(m.child_at(2, 1)), ref[2, 1], atol=2e-3)


def test_edge_tables_finite_and_twist_free_fingers():
    rng = np.random.default_rng(6)
    hyps, shape, pose = random_hyps(rng, 2, 3, 2, spread=0.8)
    tables = jax.jit(compat.edge_tables)(hyps, shape, LIMITS, pose.angles)
    for leaf in jax.tree.leaves(tables):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert tables.finger.table.shape == (5, 2, 2, 1, 2, 2, 2)  # no twist axis
    assert tables.sizes == (2, 3, 2)


def test_generated_hypotheses_prefer_the_previous_pose():
    """On hypotheses of the hypothesis module around a kinematic pose, the previous pose's own
    hypothesis is fully compatible in angle (inside limits and window) with its parent's."""
    shape = H.HandShape.default()
    pose = H.KinematicPose.rest()
    parts = H.forward(pose, shape)
    cfg = HypothesisConfig(n_directions=3, n_twists=3, n_positions=1)
    hyps = generate(parts, cfg)
    lo, hi = compat.valid_intervals(LIMITS, pose.angles)
    tab = np.asarray(ang_tables(hyps, shape, lo, hi))
    z = cfg.zero_twist
    np.testing.assert_allclose(tab[:, 0, z, 0, z], 0.0, atol=1e-5)
    assert np.all(tab <= 1e-6)
