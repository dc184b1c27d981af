"""Collision correction (§2.7, Fig. 2.11): part crossing fingers after max-sum.

Detection (§2.7.2): two links cross when the minimum distance between their centre-line segments
(mm) is below the sum of their radii. A segment runs from the link's proximal to its distal end,
for a distal link to the centre of its hemispherical cap (tip − ρ·axis), so that for fingertips
the test is exactly the overlap of two capsules. Checked: the distal links of adjacent fingers
(thumb–index, …, ring–little) and the thumb's distal link against the index's proximal link.

Correction, when any pair crosses: the palm's chosen hypothesis x_P becomes an observation, the
proximal links' evidence Φ_p(x) = ψ(x, x_P)·Φ(x) (§2.7.1), and the distal links are chained
thumb–index–middle–ring–little by ψ_struct (1 where two links do not cross, 0 where they do; log
0 made the finite −``penalty``). That graph is a tree, so max-sum on it is exact: messages
proximal → intermediate → distal (fingers vmapped), along the tip chain into the thumb's tip
(``lax.scan``), then decoding back along the chain and down each finger. Fig. 2.11's messages
back to the proximal links only serve the other nodes' beliefs and are not computed. The main
pass's hypotheses, evidence and ψ tables are reused; ψ_struct depends on distal (d, p) only, so
chain messages are (D·P)² max-plus products. The thumb–index-proximal test triggers the pass
but has no ψ_struct factor: one would close a loop through the index finger (Fig. 2.11 chains
fingertips only).

Jit: ``correct`` runs the pass under ``lax.cond`` on the detection flag (default): it costs
about half the main max-sum and most frames have no crossing, while the output shapes are the
same either way; under ``vmap`` JAX turns the cond into a select of both branches.
``CollisionConfig(always=True)`` computes it every frame and selects, for a constant step time.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import hand as H
from jaxhand.belief import (
    _best_parents,
    _down,
    _sanitise,
    normalise,
    unravel_state,
)
from jaxhand.compat import EdgeTables, ProxTable

__all__ = [
    "CHAIN_PAIRS",
    "CHECK_PAIRS",
    "CollisionConfig",
    "CollisionResult",
    "chain_objective",
    "correct",
    "correction_pass",
    "crossings",
    "link_segments",
    "pair_distance",
    "segment_distance",
    "struct_tables",
]

CHECK_PAIRS = np.array([(3, 6), (6, 9), (9, 12), (12, 15), (3, 4)])
"""(5, 2) part pairs tested for crossing: adjacent distal links, thumb distal – index proximal."""
CHAIN_PAIRS = CHECK_PAIRS[:4]
"""(4, 2) neighbouring distal links joined by ψ_struct in the correction pass."""
_EPS = 1e-12


@dataclasses.dataclass(frozen=True)
class CollisionConfig:
    """Collision correction settings; frozen and hashable.

    ``margin_mm``: links closer than ρ_i + ρ_j + margin count as crossing (0: touching is
    allowed); ``penalty``: −log ψ_struct of a crossing pair (log 0 made finite); ``always``:
    run the pass on every frame and select, instead of ``lax.cond``.
    """

    margin_mm: float = 0.0
    penalty: float = 1.0e4
    always: bool = False


class CollisionResult(eqx.Module):
    """``best`` (16,) flat hypothesis indices after correction (the input where it did not
    run); ``ran`` whether the pass ran; ``crossing`` (5,) the pairs of ``CHECK_PAIRS`` found
    crossing in the input configuration, ``crossing_after`` in the returned one."""

    best: jax.Array
    ran: jax.Array
    crossing: jax.Array
    crossing_after: jax.Array


# ----------------------------------------------------------------------------- geometry


def _recip(x, ok):
    return jnp.where(ok, 1.0 / jnp.where(ok, x, 1.0), 0.0)


def _gap2(r, d1, d2):
    """Squared minimum distance between the segments p0 + s·d1 and q0 + t·d2 (s, t ∈ [0, 1]),
    r = p0 − q0; each argument a tuple of 3 broadcastable component arrays.

    Closest points by clamped parameters (Ericson, Real-Time Collision Detection, §5.1.9).
    Terms of the segment directions alone (a, e, b, the reciprocals) keep their own, usually
    small, shapes; the divisions are guarded for parallel and zero-length segments.
    """

    def dot(x, y):
        return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]

    a, e, b = dot(d1, d1), dot(d2, d2), dot(d1, d2)
    c, f = dot(d1, r), dot(d2, r)
    denom = a * e - b * b
    inv_den = _recip(denom, denom > 1e-9 * a * e + _EPS)  # parallel: s = 0 (any s will do)
    inv_a, inv_e = _recip(a, a > _EPS), _recip(e, e > _EPS)
    s = jnp.clip((b * f - c * e) * inv_den, 0.0, 1.0)
    t = (b * s + f) * inv_e
    s_lo = jnp.clip(-c * inv_a, 0.0, 1.0)  # t = 0: the point of the first closest to q0
    s_hi = jnp.clip((b - c) * inv_a, 0.0, 1.0)  # t = 1: closest to q1
    s = jnp.where((t < 0) | (e <= _EPS), s_lo, jnp.where(t > 1, s_hi, s))
    t = jnp.clip(t, 0.0, 1.0)
    gap = [r[i] + s * d1[i] - t * d2[i] for i in range(3)]
    return dot(gap, gap)


def _split(x):
    return tuple(x[..., i] for i in range(3))


def segment_distance(p0, p1, q0, q1):
    """Minimum distance between segments [p0, p1] and [q0, q1] (…, 3), mm; broadcasts.

    Finite, with finite gradients, for parallel, touching and zero-length segments.
    """
    g2 = _gap2(_split(p0 - q0), _split(p1 - p0), _split(q1 - q0))
    return jnp.sqrt(jnp.maximum(g2, _EPS * _EPS))


def link_segments(centre, axis, parts, shape: H.HandShape):
    """Centre-line segments (p0, p1) of the given parts (module doc): centre, axis (…, 3) of
    parts ``parts`` (static ints, broadcast against the leading axes)."""
    parts = np.asarray(parts)
    L = shape.lengths[parts]
    cap = jnp.where(jnp.asarray(np.isin(parts, H.DISTAL_PARTS)), shape.radii[parts], 0.0)
    half, tip = L / 2, L / 2 - cap
    while half.ndim < centre.ndim - 1:  # broadcast over hypothesis axes after the part axis
        half, tip = half[..., None], tip[..., None]
    return centre - half[..., None] * axis, centre + tip[..., None] * axis


def pair_distance(parts: H.PartPoses, shape: H.HandShape, pairs) -> jax.Array:
    """(K,) the distance (mm) between the centre lines of each pair of links ``pairs`` ((K, 2)
    static part indices) in the 16 part poses ``parts``: the two overlap where it is below the
    sum of their radii."""
    i, j = np.asarray(pairs)[:, 0], np.asarray(pairs)[:, 1]
    p0, p1 = link_segments(parts.centre[i], parts.axis[i], i, shape)
    q0, q1 = link_segments(parts.centre[j], parts.axis[j], j, shape)
    return segment_distance(p0, p1, q0, q1)


def crossings(parts: H.PartPoses, shape: H.HandShape, config: CollisionConfig = CollisionConfig()):
    """(5,) True where the pairs of ``CHECK_PAIRS`` cross in the 16 part poses ``parts``."""
    i, j = CHECK_PAIRS[:, 0], CHECK_PAIRS[:, 1]
    limit = shape.radii[i] + shape.radii[j] + config.margin_mm
    return pair_distance(parts, shape, CHECK_PAIRS) < limit


def struct_tables(hyps, shape: H.HandShape, config: CollisionConfig = CollisionConfig()):
    """log ψ_struct (§2.7.2) of the four fingertip pairs: (4, D, P, D, P), [k][d_k, p_k,
    d_k+1, p_k+1]: 0 where distal links k and k + 1 do not cross, −penalty where they do."""
    parts = H.DISTAL_PARTS
    c = jnp.asarray(hyps.centre)[parts]  # (5, D, P, 3)
    v = jnp.asarray(hyps.direction)[parts][:, :, None]  # (5, D, 1, 3)
    p0, p1 = link_segments(c, v, parts, shape)  # (5, D, P, 3)
    # components first, one parent/child pair of hypotheses per entry of (4, D, P, D, P)
    p0 = jnp.moveaxis(p0, -1, 0)
    d = jnp.moveaxis((p1 - p0.transpose(1, 2, 3, 0))[:, :, :1], -1, 0)  # (3, 5, D, 1) core axes
    r = tuple(p0[i][:4, :, :, None, None] - p0[i][1:, None, None] for i in range(3))
    d1 = tuple(d[i][:4, :, :, None, None] for i in range(3))
    d2 = tuple(d[i][1:, None, None] for i in range(3))
    limit = shape.radii[parts[:4]] + shape.radii[parts[1:]] + config.margin_mm
    cross = _gap2(r, d1, d2) < jnp.square(limit)[:, None, None, None, None]
    return jnp.where(cross, -config.penalty, 0.0).astype(jnp.float32)


# ----------------------------------------------------------------------------- the pass


def _prox_level(tables: EdgeTables, level: int):
    return ProxTable(tables.finger.table, jnp.full(5, level - 1))


def _proximal_evidence(lp, tables: EdgeTables, palm_state):
    """log Φ_p = log ψ(x, x_P) + log Φ(x) of the five proximal links (5, D, T, P), §2.7.1."""
    D, T, P = tables.sizes
    dp, tp, pp = unravel_state(palm_state, T, P)
    first = H.FINGER_PARTS[:, 0]
    ang = tables.ang[first - 1][:, :, :, dp, tp]  # (5, Dc, Tc)
    at = jax.vmap(lambda m: m.at(dp, tp, pp))(tables.palm)  # (5, Dc, Pc)
    return lp[first] + ang[..., None] + at[:, :, None, :]


def correction_pass(log_phi, tables: EdgeTables, struct, palm_state):
    """Max-sum with the palm fixed at ``palm_state`` (Fig. 2.11); ``struct`` (4, D, P, D, P)
    log ψ_struct. Returns the decoded (16,) flat indices (palm kept)."""
    D, T, P = tables.sizes
    lp = normalise(_sanitise(log_phi).reshape(H.N_PARTS, D, T, P), axis=(1, 2, 3))
    ang = tables.ang[H.FINGER_PARTS - 1]  # (5, 3, Dc, Tc, Dp, Tp)
    prox1, prox2 = _prox_level(tables, 1), _prox_level(tables, 2)
    e_prox = _proximal_evidence(lp, tables, palm_state)
    inter, distal = lp[H.FINGER_PARTS[:, 1]], lp[H.FINGER_PARTS[:, 2]]
    # leaves (proximal) -> intermediate -> distal, fingers vmapped
    m_pi = _down(e_prox, ang[:, 1], prox1)
    m_id = _down(inter + m_pi, ang[:, 2], prox2)
    a_dist = distal + m_id  # (5, D, T, P)
    folded = jnp.max(a_dist, axis=2).reshape(5, D * P)  # twist folded: ψ_struct ignores it
    S = struct.reshape(4, D * P, D * P)

    def bwd(b, xs):
        a, s = xs
        m = normalise(jnp.max(s + (a + b)[None], axis=1))
        return m, m

    zero = jnp.zeros(D * P, jnp.float32)
    _, b_msgs = jax.lax.scan(bwd, zero, (folded[1:], S), reverse=True)  # into tip k from k + 1
    b_in = jnp.concatenate([b_msgs, zero[None]]).reshape(5, D, 1, P)
    # decode along the chain from the thumb's tip (left to right)
    tip_score = (a_dist + b_in).reshape(5, -1)  # without the message from the left
    first_tip = jnp.argmax(tip_score[0]).astype(jnp.int32)

    def decode(prev, xs):
        score, s = xs  # s: (D·P, D·P) rows the left tip's (d, p)
        d, _, p = unravel_state(prev, T, P)
        row = s[d * P + p].reshape(D, 1, P)
        x = jnp.argmax((score.reshape(D, T, P) + row).reshape(-1)).astype(jnp.int32)
        return x, x

    _, rest = jax.lax.scan(decode, first_tip, (tip_score[1:], S))
    tips = jnp.concatenate([first_tip[None], rest])
    # back down each finger: intermediate given its distal link, proximal given intermediate
    x_i = _best_parents(inter + m_pi, ang[:, 2], prox2, tips)
    x_p = _best_parents(e_prox, ang[:, 1], prox1, x_i)
    fingers = jnp.stack([x_p, x_i, tips], axis=1).reshape(15)
    return jnp.concatenate([jnp.asarray(palm_state, jnp.int32)[None], fingers])


def chain_objective(states, log_phi, tables: EdgeTables, struct):
    """The correction pass's objective of one configuration (16,), palm fixed at states[0]:
    Σ log Φ (proximal links with Φ_p) + Σ finger ψ + Σ ψ_struct (tests)."""
    D, T, P = tables.sizes
    lp = _sanitise(log_phi).reshape(H.N_PARTS, D, T, P)
    d, t, p = unravel_state(states, T, P)
    e_prox = _proximal_evidence(lp, tables, states[0])
    first = H.FINGER_PARTS[:, 0]
    total = jnp.sum(e_prox[jnp.arange(5), d[first], t[first], p[first]])
    for level in (1, 2):
        c = H.FINGER_PARTS[:, level]
        par = H.PARENT[c]
        prox = _prox_level(tables, level)
        ang = tables.ang[c - 1, d[c], t[c], d[par], t[par]]
        at = jax.vmap(lambda m, a, b, e: m.at(a, b, e))(prox, d[par], t[par], p[par])
        total = total + jnp.sum(lp[c, d[c], t[c], p[c]]) + jnp.sum(ang)
        total = total + jnp.sum(at[jnp.arange(5), d[c], p[c]])
    tips = H.DISTAL_PARTS
    k = jnp.arange(4)
    return total + jnp.sum(struct[k, d[tips[:4]], p[tips[:4]], d[tips[1:]], p[tips[1:]]])


def correct(
    hyps,
    log_phi,
    tables: EdgeTables,
    best,
    shape: H.HandShape,
    config: CollisionConfig = CollisionConfig(),
) -> CollisionResult:
    """Detect crossing links in the max-sum result ``best`` (16,) and, if any, run the
    palm-fixed correction pass (module doc). Jittable; see the module doc on ``lax.cond``."""
    best = jnp.asarray(best, jnp.int32)

    def poses(states):
        D, T, P = tables.sizes
        d, t, p = unravel_state(states, T, P)
        k = jnp.arange(H.N_PARTS)
        return H.PartPoses(jnp.asarray(hyps.centre)[k, d, p], jnp.asarray(hyps.rotation)[k, d, t])

    crossing = crossings(poses(best), shape, config)
    ran = jnp.any(crossing)

    def run():
        return correction_pass(log_phi, tables, struct_tables(hyps, shape, config), best[0])

    if config.always:
        out = jnp.where(ran, run(), best)
    else:
        out = jax.lax.cond(ran, run, lambda: best)
    return CollisionResult(best=out, ran=ran, crossing=crossing,
                           crossing_after=crossings(poses(out), shape, config))  # fmt: skip
