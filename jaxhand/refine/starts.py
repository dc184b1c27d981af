"""The search over starts: where the Levenberg–Marquardt solve begins. LM walks downhill from one
point, and the robust data terms give no gradient to a digit whose data lie beyond their bound
(a finger folded onto its neighbour, one bent back), so a discrete choice comes first, each
candidate kept only where it lowers the objective:

1. the whole pose: the max-sum result, the previous frame's refined pose, and the previous pose
   moved by the motion model (``from_previous``, ``from_predicted``);
   then, with ``StartSearch.shifts_mm`` (off by default), that start moved as a whole along
   the palm's axes (``shifted``): a hand that slid along its forearm, or off its data, gets
   no gradient from the robust terms towards the data it left; and, with ``StartSearch.turns``,
   that start turned about its wrist about the palm's normal (``turned``): a wrist that turned
   faster than the motion model follows leaves each finger on its neighbour's data;
2. each digit's angles from the start not chosen (``digit_starts``): max-sum often gets the hand
   right and one finger wrong, the previous pose the finger right and the hand a little off;
3. the four fingers at each flexion level at once (``fingers_together``), then each digit at
   each flexion level (``reopen``, ``levels``), except a digit mostly behind an
   object (its pixels are the object's, so any flexion would cost the data nothing); then the
   thumb's MCP and IP alone (``thumb_distal``): in a fist the thumb closes there, its CMC still;
   then each finger at each level and each MCP abduction of ``abductions`` at once: a finger
   that went sideways, bent back past its neighbour, is not brought back by either alone.

Every function takes ``cost`` (params → objective) and returns the chosen start (and, for the
digit steps, its cost)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import rotations as rot
from jaxhand.refine.parameters import (
    ABDUCTION,
    DIGIT_FREE,
    THUMB_DISTAL,
    flexion_index,
    pose_of,
)

__all__ = ["digit_swaps", "flexion_levels", "pick", "sequential", "shifted", "turned",
           "whole_pose"]  # fmt: skip


def pick(m, a, b):
    """``b`` where ``m``, else ``a`` (leaf by leaf)."""
    return jax.tree.map(lambda x, y: jnp.where(m, y, x), a, b)


def _mask(index) -> np.ndarray:
    """(21,) bool: the free angles ``index``."""
    m = np.zeros(21, bool)
    m[np.asarray(index)] = True
    return m


def sequential(cost, start, best, masks, targets, allowed, margin=0.0):
    """Each candidate in turn, kept where it lowers the cost by more than ``margin``: candidate
    k is ``start`` with the free angles ``masks[k]`` (K, 21) set to ``targets[k]`` (K, 21),
    tried where ``allowed[k]`` (K,). Later candidates start from what the earlier ones kept. A
    ``lax.scan``, so the objective is compiled once for all K candidates. (start, its cost);
    ``best`` the cost of ``start`` (None: unknown)."""
    best = cost(start) if best is None else best

    def step(carry, cand):
        p, c = carry
        mask, target, ok = cand
        q = dict(p, angles=jnp.where(mask, target, p["angles"]))
        cq = cost(q)
        better = (cq < c - margin) & ok
        return (pick(better, p, q), jnp.where(better, cq, c)), None

    xs = (jnp.asarray(masks), jnp.asarray(targets, jnp.float32), jnp.asarray(allowed))
    (start, best), _ = jax.lax.scan(step, (start, best), xs)
    return start, best


def whole_pose(cost, from_max_sum, c0, previous, move=None):
    """Step 1: (start, whether it is the previous pose) — the lowest in cost of the max-sum
    result (cost ``c0``), the ``previous`` pose and, given the motion model's ``move`` (the
    palm's predicted and previous centres, (3,) mm each), the previous pose moved by it."""
    if move is None:
        c_other = cost(previous)
    else:  # the previous pose where the motion model puts it (same angles), costed together
        moved = dict(previous, wrist=previous["wrist"] + move[0] - move[1])
        both = jax.tree.map(lambda a, b: jnp.stack([a, b]), previous, moved)
        c_other, c_moved = jax.vmap(cost)(both)
    use_prev = c_other < c0
    start = pick(use_prev, from_max_sum, previous)
    if move is not None:
        use_moved = c_moved < jnp.minimum(c0, c_other)
        start, use_prev = pick(use_moved, start, moved), use_prev | use_moved
    return start, use_prev


def shifted(cost, start, base, distances):
    """Step 1, then: ``start`` moved by ± each of ``distances`` (mm) along each axis of its palm
    (the hand's axis, across the palm, its normal), the lowest in cost of those moves where
    it is lower than ``start``'s. One batch (``vmap``): 6 × len(distances) candidates."""
    R = pose_of(start, base).palm_rotation
    steps = np.concatenate([np.eye(3) * d * sign for d in distances for sign in (1.0, -1.0)])
    moves = jnp.asarray(steps, jnp.float32) @ R.T  # (K, 3) in the camera frame
    return _lowest(cost, start, wrist=start["wrist"] + moves)


def _lowest(cost, start, **batched):
    """Of ``start`` with its entries ``batched`` (each (K, …)) replaced, the lowest in cost,
    where it is lower than ``start``'s; else ``start``. One batch (``vmap``)."""
    k = len(next(iter(batched.values())))
    cands = jax.tree.map(lambda x: jnp.broadcast_to(x, (k,) + x.shape), start)
    cands = dict(cands, **batched)
    costs = jax.vmap(cost)(cands)
    i = jnp.argmin(costs)
    best = jax.tree.map(lambda x: x[i], cands)
    return pick(costs[i] < cost(start), start, best)


def turned(cost, start, base, angles):
    """Step 1, then: ``start`` turned about its wrist by ± each of ``angles`` (rad) about its
    palm's normal (the wrist's deviation: the turn that moves each finger towards its
    neighbour's place), the lowest in cost of those turns where it is lower than ``start``'s.
    A wrist that turned faster than the motion model follows leaves the fingers each on its
    neighbour's data, a basin the solve does not leave. One batch (``vmap``): 2 × len(angles)
    candidates."""
    R = pose_of(start, base).palm_rotation
    turns = np.array([a * sign for a in angles for sign in (1.0, -1.0)], np.float32)
    axes = jnp.asarray(turns)[:, None] * R[:, 2]  # (K, 3) rotation vectors, camera frame

    def one(t):
        return rot.log_so3(base.T @ rot.exp_so3(t) @ R)

    return _lowest(cost, start, w=jax.vmap(one)(axes))


def digit_swaps(cost, start, best, alt_angles, margin=0.0):
    """Step 2: each digit's angles from ``alt_angles`` (21,) where that lowers the cost by
    more than ``margin``."""
    masks = np.stack([_mask(DIGIT_FREE[d]) for d in range(5)])
    targets = jnp.broadcast_to(alt_angles, (5, 21))
    return sequential(cost, start, best, masks, targets, np.ones(5, bool), margin)


_FINGERS = 5
"""The digit index, in ``flexion_levels``, of a candidate that moves the four fingers at once."""


def flexion_levels(cost, start, best, search, skip=None):
    """Step 3: with ``search.fingers_together``, the four fingers at each of ``search.levels`` at
    once (when several fingers are wrong, the data each would return to is claimed by another,
    and no one of them alone lowers the cost); each digit (but the ``skip`` ones, (5,) bool;
    the fingers together only where none is skipped) at each of ``search.levels``, then,
    with ``search.thumb_distal``, the thumb's MCP and IP alone at each level, then, with
    ``search.abductions``, each finger at each level and each of those MCP abductions at once
    (a finger that left its data sideways, onto or past its neighbour, comes back by both);
    each kept where it lowers the cost by more than ``search.margin``."""
    digits, masks, targets = [], [], []
    if search.fingers_together:  # first the four fingers at each level at once (a grasp's shape)
        together = _mask(np.concatenate([flexion_index(d) for d in range(1, 5)]))
        digits += [_FINGERS] * len(search.levels)
        masks += [together] * len(search.levels)
        targets += [np.full(21, lv, np.float32) for lv in search.levels]
    digits += [d for _ in search.levels for d in range(5)]
    masks += [_mask(flexion_index(d)) for _ in search.levels for d in range(5)]
    targets += [np.full(21, lv, np.float32) for lv in search.levels for _ in range(5)]
    if search.thumb_distal:  # then the thumb's MCP and IP alone, its CMC kept
        digits += [0] * len(search.levels)
        masks += [_mask(THUMB_DISTAL)] * len(search.levels)
        targets += [np.full(21, lv, np.float32) for lv in search.levels]
    for lv in search.levels:
        for ab in search.abductions or ():
            for d in range(1, 5):
                digits.append(d)
                masks.append(_mask(np.append(flexion_index(d), ABDUCTION[d - 1])))
                targets.append(np.full(21, lv, np.float32))
                targets[-1][ABDUCTION[d - 1]] = ab
    if skip is None:
        allowed = jnp.ones(len(digits), bool)
    else:  # a candidate that moves a skipped digit is not tried
        skip_any = jnp.append(skip, jnp.any(skip[1:]))  # index _FINGERS: any finger skipped
        allowed = ~skip_any[np.asarray(digits)]
    return sequential(cost, start, best, np.stack(masks), np.stack(targets), allowed,
                      search.margin)  # fmt: skip
