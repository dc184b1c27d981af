"""Max-sum on the hand tree (eqs. 2.9–2.10) against brute-force enumeration and the dense
N×N reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxhand import belief, compat
from jaxhand import hand as H
from jaxhand import rotations as rot
from jaxhand.hypotheses import Hypotheses

LIMITS = H.JointLimits.default()
max_sum = jax.jit(belief.max_sum)
log_joint = jax.jit(belief.log_joint)
edge_tables = jax.jit(compat.edge_tables)


def random_hyps(rng, D, T, P, spread=0.3, pos=15.0):
    shape = H.HandShape.default()
    parts = H.forward(H.KinematicPose.rest(), shape)
    R0 = np.asarray(parts.rotation, float)
    axis = R0[:, None, :, 0] + spread * rng.normal(size=(16, D, 3))
    base = np.asarray(rot.rotation_from_axis_normal(axis, R0[:, None, :, 2] + 0 * axis))
    R = base[:, :, None] @ np.asarray(rot.rot_x(rng.uniform(-0.6, 0.6, size=(16, D, T))))
    centre = np.asarray(parts.centre)[:, None, None] + pos * rng.normal(size=(16, D, P, 3))
    return Hypotheses(
        direction=jnp.asarray(R[:, :, 0, :, 0], jnp.float32),
        rotation=jnp.asarray(R, jnp.float32),
        centre=jnp.asarray(centre, jnp.float32),
    ), shape


def random_tables(rng, D, T, P, *, integer=False):
    """Arbitrary factored tables (palm as a stored ProxTable with a twist axis)."""

    def draw(*shape):
        if integer:  # few distinct values: many ties
            return jnp.asarray(rng.integers(-2, 1, size=shape), jnp.float32)
        return jnp.asarray(rng.normal(size=shape) * 2, jnp.float32)

    return compat.EdgeTables(
        ang=draw(15, D, T, D, T),
        finger=compat.ProxTable(draw(5, 2, D, 1, D, P, P)),
        palm=compat.ProxTable(draw(5, D, T, D, P, P)),
    )


def dense_psi16(tables):
    psi = belief.dense_log_psi(tables)
    return np.concatenate([np.zeros((1, *psi.shape[1:])), psi])


def hand_brute_force(lp, psi16):
    """Exact max of the hand joint: for each palm state the five chains are independent,
    and each chain's 3 states are enumerated exhaustively."""
    lp = np.asarray(lp, np.float64)
    N = lp.shape[1]
    best_total, best_cfg = -np.inf, None
    for s in range(N):
        total, cfg = lp[0, s], [s] + [0] * 15
        for k in range(5):
            a, b, c = H.FINGER_PARTS[k]
            score = (
                (lp[a] + psi16[a][:, s])[:, None, None]
                + (lp[b][None, :] + psi16[b].T)[:, :, None]  # [x_a, x_b]
                + (lp[c][None, :] + psi16[c].T)[None, :, :]  # [x_b, x_c]
            )
            i = np.unravel_index(np.argmax(score), score.shape)
            total += score[i]
            cfg[a], cfg[b], cfg[c] = (int(v) for v in i)
        if total > best_total:
            best_total, best_cfg = total, cfg
    return np.array(best_cfg), best_total


def dense_joint(cfg, lp, psi16):
    lp = np.asarray(lp, np.float64)
    return sum(lp[i, cfg[i]] for i in range(16)) + sum(
        psi16[i][cfg[i], cfg[H.PARENT[i]]] for i in range(1, 16)
    )


# ----------------------------------------------------------------------------- NumPy reference


def random_tree(rng, n):
    return np.array([-1] + [int(rng.integers(0, i)) for i in range(1, n)])


@pytest.mark.parametrize("seed", range(6))
def test_dense_reference_is_exact_on_random_trees(seed):
    rng = np.random.default_rng(seed)
    n, N = int(rng.integers(3, 7)), int(rng.integers(2, 5))
    parent = random_tree(rng, n) if seed % 2 else np.array([-1] + list(range(n - 1)))  # chains
    lp = rng.normal(size=(n, N))
    psi = rng.normal(size=(n, N, N))
    best, bel = belief.dense_max_sum(parent, lp, psi)
    bf_cfg, bf_val = belief.brute_force_max(parent, lp, psi)
    score = sum(lp[i, best[i]] for i in range(n)) + sum(
        psi[i][best[i], best[parent[i]]] for i in range(1, n)
    )
    assert score == pytest.approx(bf_val, abs=1e-9)
    np.testing.assert_array_equal(best, bf_cfg)
    # beliefs are max-marginals: b_i(x) = max over configurations with x_i = x, up to a constant
    grids = np.stack(np.meshgrid(*[np.arange(N)] * n, indexing="ij"), -1).reshape(-1, n)
    all_scores = sum(lp[i, grids[:, i]] for i in range(n)) + sum(
        psi[i][grids[:, i], grids[:, parent[i]]] for i in range(1, n)
    )
    for i in range(n):
        mm = np.array([all_scores[grids[:, i] == x].max() for x in range(N)])
        np.testing.assert_allclose(bel[i], mm - mm.max(), atol=1e-9)


def test_brute_force_reference_enumerates():
    parent = np.array([-1, 0])
    lp = np.array([[0.0, 1.0], [0.0, 0.0]])
    psi = np.zeros((2, 2, 2))
    psi[1][0, 1] = 5.0  # child 0 with parent 1
    cfg, val = belief.brute_force_max(parent, lp, psi)
    np.testing.assert_array_equal(cfg, [1, 0])
    assert val == pytest.approx(6.0)


# ----------------------------------------------------------------------------- JAX max-sum


@pytest.mark.parametrize("seed,kind", [(0, "geometric"), (1, "random"), (2, "ties"), (3, "random")])
def test_max_sum_is_the_exact_maximiser_on_the_hand_tree(seed, kind):
    """The real 16-part tree at D = T = P = 2 (N = 8) against exhaustive enumeration."""
    rng = np.random.default_rng(seed)
    D, T, P = 2, 2, 2
    if kind == "geometric":
        hyps, shape = random_hyps(rng, D, T, P)
        tables = edge_tables(hyps, shape, LIMITS, jnp.zeros((15, 3)))
    else:
        tables = random_tables(rng, D, T, P, integer=kind == "ties")
    lp = jnp.asarray(rng.normal(size=(16, D * T * P)) * (1 if kind == "ties" else 3), jnp.float32)
    if kind == "ties":
        lp = jnp.round(lp)
    res = max_sum(lp, tables)
    psi16 = dense_psi16(tables)
    bf_cfg, bf_val = hand_brute_force(lp, psi16)
    got = np.asarray(res.best)
    assert dense_joint(got, lp, psi16) == pytest.approx(bf_val, abs=1e-3)
    assert float(log_joint(res.best, lp, tables)) == pytest.approx(bf_val, abs=1e-3)
    if kind != "ties":
        np.testing.assert_array_equal(got, bf_cfg)
    # beliefs equal the dense reference's, and every part's state is an argmax of its belief
    ref_best, ref_bel = belief.dense_max_sum(H.PARENT, lp, psi16)
    np.testing.assert_allclose(np.asarray(res.belief), ref_bel, atol=1e-3)
    bel = np.asarray(res.belief)
    assert np.allclose(bel[np.arange(16), got], 0.0, atol=1e-3)


def test_separable_messages_equal_dense():
    """Each message of the separated schedule equals max over the full N×N table (eq. 2.10)."""
    rng = np.random.default_rng(7)
    D, T, P = 3, 2, 3
    N = D * T * P
    hyps, shape = random_hyps(rng, D, T, P)
    tables = edge_tables(hyps, shape, LIMITS, jnp.zeros((15, 3)))
    lp = rng.normal(size=(16, N)) * 3
    res = max_sum(jnp.asarray(lp, jnp.float32), tables)
    psi16 = dense_psi16(tables)
    lp = lp - lp.max(axis=1, keepdims=True)
    up, down = np.asarray(res.up), np.asarray(res.down)  # (5, 3, N)

    def norm(m):
        return m - m.max()

    for k in range(5):
        a, b, c = H.FINGER_PARTS[k]
        # upward
        np.testing.assert_allclose(up[k, 2], norm(np.max(lp[c][:, None] + psi16[c], 0)), atol=1e-3)
        np.testing.assert_allclose(
            up[k, 1], norm(np.max((lp[b] + up[k, 2])[:, None] + psi16[b], 0)), atol=1e-3
        )
        np.testing.assert_allclose(
            up[k, 0], norm(np.max((lp[a] + up[k, 1])[:, None] + psi16[a], 0)), atol=1e-3
        )
        # downward
        palm = lp[0] + up[:, 0].sum(0) - up[k, 0]
        np.testing.assert_allclose(down[k, 0], norm(np.max(palm[None] + psi16[a], 1)), atol=1e-3)
        np.testing.assert_allclose(
            down[k, 1], norm(np.max((lp[a] + down[k, 0])[None] + psi16[b], 1)), atol=1e-3
        )
        np.testing.assert_allclose(
            down[k, 2], norm(np.max((lp[b] + down[k, 1])[None] + psi16[c], 1)), atol=1e-3
        )


def test_max_sum_handles_bad_evidence():
    """−inf and NaN evidence are floored: finite beliefs, and such states are never chosen
    while finite ones exist."""
    rng = np.random.default_rng(8)
    D, T, P = 2, 2, 2
    tables = random_tables(rng, D, T, P)
    lp = rng.normal(size=(16, 8))
    lp[:, :4] = -np.inf
    lp[3, 4] = np.nan
    res = max_sum(jnp.asarray(lp, jnp.float32), tables)
    assert np.all(np.isfinite(np.asarray(res.belief)))
    assert np.all(np.asarray(res.best) >= 4) and int(res.best[3]) != 4


def test_max_sum_compiles_once_across_frames():
    """New evidence and tables of the same configuration reuse one executable."""
    f = jax.jit(lambda lp, tables: belief.max_sum(lp, tables))  # its own cache
    for seed in range(3):
        rng = np.random.default_rng(20 + seed)
        tables = random_tables(rng, 2, 2, 2)
        f(jnp.asarray(rng.normal(size=(16, 8)), jnp.float32), tables)
    assert f._cache_size() == 1
