"""Collision correction (§2.7): segment distances, crossing detection, ψ_struct and the
palm-fixed pass (Fig. 2.11) against NumPy references and brute-force enumeration."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand import belief, collision, compat
from jaxhand import hand as H
from jaxhand import rotations as rot
from jaxhand.hypotheses import Hypotheses

LIMITS = H.JointLimits.default()
SHAPE = H.HandShape.default()
CFG = collision.CollisionConfig()

# ----------------------------------------------------------------------------- NumPy reference


def ref_point_segment(x, a, b):
    ab = b - a
    L2 = ab @ ab
    t = 0.0 if L2 == 0 else min(max((x - a) @ ab / L2, 0.0), 1.0)
    return np.linalg.norm(a + t * ab - x)


def ref_segment_distance(p0, p1, q0, q1):
    """Min of the convex |P(s) − Q(t)| over [0, 1]²: the interior stationary point if it is
    inside, else the best of the four edge problems (an endpoint against the other segment)."""
    cands = [
        ref_point_segment(p0, q0, q1),
        ref_point_segment(p1, q0, q1),
        ref_point_segment(q0, p0, p1),
        ref_point_segment(q1, p0, p1),
    ]
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    M = np.array([[d1 @ d1, -d1 @ d2], [-d1 @ d2, d2 @ d2]])
    if abs(np.linalg.det(M)) > 1e-9 * (d1 @ d1) * (d2 @ d2) + 1e-12:
        s, t = np.linalg.solve(M, [-(d1 @ r), d2 @ r])
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append(np.linalg.norm(r + s * d1 - t * d2))
    return min(cands)


segment_distance = jax.jit(collision.segment_distance)
coord = st.floats(-60, 60, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)


@settings(max_examples=150, deadline=None)
@given(point, point, point, point, st.sampled_from(["free", "parallel", "point", "collinear"]))
def test_segment_distance_vs_reference(p0, p1, q0, q1, kind):
    if kind == "parallel":
        q1 = q0 + 0.7 * (p1 - p0)
    elif kind == "point":
        q1 = q0.copy()
    elif kind == "collinear":
        q0, q1 = p0 + 0.3 * (p1 - p0), p0 + 1.8 * (p1 - p0)
    want = ref_segment_distance(p0, p1, q0, q1)
    got = float(segment_distance(*(jnp.asarray(x, jnp.float32) for x in (p0, p1, q0, q1))))
    assert got == pytest.approx(want, abs=2e-3, rel=1e-4)


def test_segment_distance_gradient_finite_when_parallel_or_touching():
    g = jax.grad(lambda p: collision.segment_distance(p, p + jnp.array([10.0, 0, 0]),
                                                      jnp.array([0.0, 5, 0]),
                                                      jnp.array([10.0, 5, 0])))  # fmt: skip
    assert np.all(np.isfinite(np.asarray(g(jnp.zeros(3)))))
    g2 = jax.grad(lambda q: collision.segment_distance(jnp.zeros(3), jnp.array([1.0, 0, 0]), q, q))
    assert np.all(np.isfinite(np.asarray(g2(jnp.array([0.5, 0.0, 0.0])))))


# ----------------------------------------------------------------------------- detection


def rest_parts():
    return H.forward(H.KinematicPose.rest(), SHAPE)


def crossed_parts():
    """Rest pose with the index's distal link laid across the middle finger's."""
    parts = rest_parts()
    c, R = np.array(parts.centre), np.array(parts.rotation)
    c[6] = c[9] + np.array([0.0, 0.0, 2.0])
    R[6] = R[9] @ np.asarray(rot.rot_z(0.6))
    return H.PartPoses(jnp.asarray(c), jnp.asarray(R))


crossings = jax.jit(collision.crossings)


def test_crossings_detected_on_constructed_poses():
    assert not np.any(np.asarray(crossings(rest_parts(), SHAPE)))
    flags = np.asarray(crossings(crossed_parts(), SHAPE))
    assert flags[1] and not flags[2:4].any()  # index–middle only
    # thumb tip onto the index's proximal link
    parts = rest_parts()
    c = np.array(parts.centre)
    c[3] = c[4]
    flags = np.asarray(crossings(H.PartPoses(jnp.asarray(c), parts.rotation), SHAPE))
    assert flags[4]


def test_crossings_match_reference_distance():
    rng = np.random.default_rng(0)
    parts = rest_parts()
    for _ in range(20):
        c = np.asarray(parts.centre) + rng.normal(size=(16, 3)) * 8
        turn = np.asarray(rot.euler_to_matrix(*rng.normal(size=(3, 16)) * 0.3))
        R = np.asarray(parts.rotation) @ turn
        poses = H.PartPoses(jnp.asarray(c, jnp.float32), jnp.asarray(R, jnp.float32))
        flags = np.asarray(crossings(poses, SHAPE))
        L, rad = np.asarray(SHAPE.lengths), np.asarray(SHAPE.radii)
        for k, (i, j) in enumerate(collision.CHECK_PAIRS):
            ends = []
            for q in (i, j):
                cap = rad[q] if q in H.DISTAL_PARTS else 0.0
                ends += [c[q] - L[q] / 2 * R[q][:, 0], c[q] + (L[q] / 2 - cap) * R[q][:, 0]]
            d = ref_segment_distance(*ends)
            if abs(d - (rad[i] + rad[j])) > 1e-3:
                assert flags[k] == (d < rad[i] + rad[j])


# ----------------------------------------------------------------------------- correction pass


def random_hyps(rng, D, T, P, spread=0.3, pos=6.0):
    parts = rest_parts()
    R0 = np.asarray(parts.rotation, float)
    axis = R0[:, None, :, 0] + spread * rng.normal(size=(16, D, 3))
    base = np.asarray(rot.rotation_from_axis_normal(axis, R0[:, None, :, 2] + 0 * axis))
    R = base[:, :, None] @ np.asarray(rot.rot_x(rng.uniform(-0.5, 0.5, size=(16, D, T))))
    centre = np.asarray(parts.centre)[:, None, None] + pos * rng.normal(size=(16, D, P, 3))
    return Hypotheses(
        direction=jnp.asarray(R[:, :, 0, :, 0], jnp.float32),
        rotation=jnp.asarray(R, jnp.float32),
        centre=jnp.asarray(centre, jnp.float32),
    )


def test_struct_tables_vs_reference():
    rng = np.random.default_rng(1)
    D, T, P = 3, 1, 3
    hyps = random_hyps(rng, D, T, P, spread=0.5, pos=10.0)
    S = np.asarray(jax.jit(collision.struct_tables)(hyps, SHAPE))
    c, v = np.asarray(hyps.centre), np.asarray(hyps.direction)
    L, rad = np.asarray(SHAPE.lengths), np.asarray(SHAPE.radii)
    n_cross = 0
    for k in range(4):
        i, j = H.DISTAL_PARTS[k], H.DISTAL_PARTS[k + 1]
        for di, pi, dj, pj in itertools.product(range(D), range(P), range(D), range(P)):
            seg_i = (
                c[i, di, pi] - L[i] / 2 * v[i, di],
                c[i, di, pi] + (L[i] / 2 - rad[i]) * v[i, di],
            )
            seg_j = (
                c[j, dj, pj] - L[j] / 2 * v[j, dj],
                c[j, dj, pj] + (L[j] / 2 - rad[j]) * v[j, dj],
            )
            d = ref_segment_distance(*seg_i, *seg_j)
            if abs(d - rad[i] - rad[j]) > 1e-3:
                want = -CFG.penalty if d < rad[i] + rad[j] else 0.0
                assert S[k, di, pi, dj, pj] == want
                n_cross += want < 0
    assert 0 < n_cross < 4 * (D * P) ** 2  # both cases present


def chain_brute_force(lp, psi16, struct, palm, D, T, P):
    """Exact max of the pass's objective: per finger, for each tip state, the best proximal
    and intermediate states by enumeration; then all N^5 combinations of the tips."""
    lp = np.asarray(lp, np.float64)
    N = D * T * P
    g = np.zeros((5, N))
    arg = np.zeros((5, N, 2), int)
    for k in range(5):
        a, b, c = H.FINGER_PARTS[k]
        e_prox = lp[a] + psi16[a][:, palm]
        score = (e_prox[:, None, None] + (lp[b][None] + psi16[b].T)[:, :, None]
                 + (lp[c][None] + psi16[c].T)[None])  # [x_a, x_b, x_c]  # fmt: skip
        flat = score.reshape(N * N, N)
        g[k] = flat.max(0)
        arg[k] = np.stack(np.unravel_index(flat.argmax(0), (N, N)), -1)
    S = np.asarray(struct, np.float64).reshape(4, D, P, D, P)
    d_of, p_of = np.arange(N) // (T * P), np.arange(N) % P
    grids = np.stack(np.meshgrid(*[np.arange(N)] * 5, indexing="ij"), -1).reshape(-1, 5)
    total = sum(g[k][grids[:, k]] for k in range(5))
    for k in range(4):
        x, y = grids[:, k], grids[:, k + 1]
        total = total + S[k, d_of[x], p_of[x], d_of[y], p_of[y]]
    i = int(np.argmax(total))
    cfg = np.zeros(16, int)
    cfg[0] = palm
    for k in range(5):
        a, b, c = H.FINGER_PARTS[k]
        cfg[c] = grids[i, k]
        cfg[a], cfg[b] = arg[k, grids[i, k]]
    return cfg, float(total[i])


correction_pass = jax.jit(collision.correction_pass)
chain_objective = jax.jit(collision.chain_objective)


@pytest.mark.parametrize("seed,kind", [(0, "geometric"), (1, "random"), (2, "random")])
def test_correction_pass_is_exact(seed, kind):
    rng = np.random.default_rng(seed)
    D, T, P = 2, 2, 1
    N = D * T * P
    hyps = random_hyps(rng, D, T, P)
    if kind == "geometric":
        tables = jax.jit(compat.edge_tables)(hyps, SHAPE, LIMITS, jnp.zeros((15, 3)))
    else:
        tables = compat.EdgeTables(
            ang=jnp.asarray(rng.normal(size=(15, D, T, D, T)) * 2, jnp.float32),
            finger=compat.ProxTable(
                jnp.asarray(rng.normal(size=(5, 2, D, 1, D, P, P)) * 2, jnp.float32)
            ),
            palm=compat.ProxTable(
                jnp.asarray(rng.normal(size=(5, D, T, D, P, P)) * 2, jnp.float32)
            ),
        )
    # ψ_struct with crossings on about a third of the pairs (finite penalty, as in the pass)
    struct = jnp.asarray(
        np.where(rng.random((4, D, P, D, P)) < 0.35, -CFG.penalty, 0.0), jnp.float32
    )
    lp = jnp.asarray(rng.normal(size=(16, N)) * 3, jnp.float32)
    palm = int(rng.integers(N))
    got = np.asarray(correction_pass(lp, tables, struct, palm))
    psi = belief.dense_log_psi(tables)
    psi16 = np.concatenate([np.zeros((1, *psi.shape[1:])), psi])
    lp_n = np.asarray(lp) - np.asarray(lp).max(axis=1, keepdims=True)
    bf_cfg, bf_val = chain_brute_force(lp_n, psi16, struct, palm, D, T, P)
    assert got[0] == palm
    val = float(chain_objective(jnp.asarray(got), jnp.asarray(lp_n), tables, struct))
    assert val == pytest.approx(bf_val, abs=2e-2)  # float32 with −1e4 penalties in the sums
    ref_val = float(chain_objective(jnp.asarray(bf_cfg), jnp.asarray(lp_n), tables, struct))
    assert ref_val == pytest.approx(bf_val, abs=2e-2)  # the objective matches the reference's
    np.testing.assert_array_equal(got, bf_cfg)


def crossing_hyps():
    """D = 2 hypotheses at the rest pose; the index tip's d = 0 lies across the middle tip."""
    parts, crossed = rest_parts(), crossed_parts()
    c = np.repeat(np.asarray(parts.centre)[:, None, None], 2, axis=1)  # (16, 2, 1, 3)
    R = np.repeat(np.asarray(parts.rotation)[:, None, None], 2, axis=1)  # (16, 2, 1, 3, 3)
    c[6, 0, 0], R[6, 0, 0] = np.asarray(crossed.centre)[6], np.asarray(crossed.rotation)[6]
    return Hypotheses(direction=jnp.asarray(R[:, :, 0, :, 0]), rotation=jnp.asarray(R),
                      centre=jnp.asarray(c))  # fmt: skip


@pytest.mark.parametrize("always", [False, True])
def test_correct_runs_only_on_crossings_and_parts_them(always):
    cfg = collision.CollisionConfig(always=always)
    hyps = crossing_hyps()
    tables = jax.jit(compat.edge_tables)(hyps, SHAPE, LIMITS, None)
    lp = np.zeros((16, 2), np.float32)
    lp[6, 0] = 5.0  # the evidence prefers the crossing tip
    correct = jax.jit(collision.correct, static_argnames="config")
    crossed = jnp.zeros(16, jnp.int32)
    res = correct(hyps, jnp.asarray(lp), tables, crossed, SHAPE, config=cfg)
    assert bool(res.ran) and bool(res.crossing[1])
    assert int(res.best[6]) == 1 and not np.any(np.asarray(res.crossing_after))
    fine = crossed.at[6].set(1)
    res = correct(hyps, jnp.asarray(lp), tables, fine, SHAPE, config=cfg)
    assert not bool(res.ran)
    np.testing.assert_array_equal(np.asarray(res.best), np.asarray(fine))
