"""The global search over hand poses on one observation: many starts scored, the best solved.

    starts (palm frames × finger configurations, stacked) ─► the refinement's objective at
    each (vmapped) ─► the ``keep`` lowest ─► Levenberg–Marquardt from each (vmapped,
    ``steps`` iterations) ─► the lowest final cost

The objective is the tracker's refinement objective (``jaxhand.refine.objective``) with the
previous frame replaced by each start itself and the temporal scales widened
(``detection_objective``): with no previous frame, the temporal term only keeps a start from
wandering into a far basin. Compiled once per (camera, configuration, number of starts).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import hand as H
from jaxhand import least_squares
from jaxhand.camera import Intrinsics
from jaxhand.observation import HandObservation
from jaxhand.refine.config import RefineConfig
from jaxhand.refine.context import Prior
from jaxhand.refine.data import sample_data
from jaxhand.refine.objective import residuals
from jaxhand.refine.parameters import params_from, pose_of

__all__ = ["SearchResult", "detection_objective", "score_starts", "search_poses"]


def detection_objective(cfg: RefineConfig | None = None) -> RefineConfig:
    """The refinement's objective as the detection uses it: no contact or held-posture rules and
    no thumb-twist calibration (there is no previous frame to judge them by), the temporal
    term a weak pull towards the start (wrist 100 mm, rotation 60°, angles 40°), half the
    hand pixels sampled (192: many starts are scored)."""
    cfg = RefineConfig() if cfg is None else cfg
    return cfg.replace(
        data__n_points=192,
        contact=None,
        held=None,
        thumb_twist=None,
        temporal__wrist_sigma_mm=100.0,
        temporal__rotation_sigma=float(np.deg2rad(60.0)),
        temporal__angle_sigma=float(np.deg2rad(40.0)),
    )


class SearchResult(eqx.Module):
    """``pose`` the best solved start's kinematic pose; ``cost`` its objective; ``costs`` (K,)
    the final objective of each solved start and ``starts`` (K,) their indices among the
    given starts; ``start_costs`` (S,) every start's objective before solving."""

    pose: H.KinematicPose
    cost: jax.Array
    costs: jax.Array
    starts: jax.Array
    start_costs: jax.Array


def _setup(wrists, rotations, angles):
    def one(w, R, a):
        pose = H.KinematicPose(w, R, a)
        return params_from(pose, R), Prior.of(pose)

    return jax.vmap(one)(wrists, rotations, angles)


@functools.partial(jax.jit, static_argnames=("intr", "cfg"))
def score_starts(wrists, rotations, angles, obs, shape, limits, intr: Intrinsics,
                 cfg: RefineConfig):  # fmt: skip
    """(S,) the objective at each start (inf where not finite) and the index of the lowest."""
    data = sample_data(obs, intr, cfg.data.n_points, cfg.data.seed)
    params, priors = _setup(wrists, rotations, angles)

    def cost(p, base, prior):
        r = residuals(p, base, data, prior, shape, limits, intr, cfg)
        return jnp.sum(r * r)

    c = jax.vmap(cost)(params, rotations, priors)
    c = jnp.where(jnp.isfinite(c), c, jnp.inf)
    return c, jnp.argmin(c)


@functools.partial(jax.jit, static_argnames=("intr", "cfg", "keep", "steps"))
def search_poses(
    wrists,
    rotations,
    angles,
    obs: HandObservation,
    shape: H.HandShape,
    limits: H.JointLimits,
    intr: Intrinsics,
    cfg: RefineConfig,
    keep: int,
    steps: int,
) -> SearchResult:
    """Score the starts (``wrists`` (S, 3) mm, ``rotations`` (S, 3, 3) palm frames, ``angles``
    (S, 15, 3) rad) on ``obs`` with the objective ``cfg``, solve the ``keep`` lowest for
    ``steps`` LM iterations each and return the best (module doc)."""
    data = sample_data(obs, intr, cfg.data.n_points, cfg.data.seed)
    params, priors = _setup(wrists, rotations, angles)

    def fn(p, args):
        base, prior = args
        return residuals(p, base, data, prior, shape, limits, intr, cfg)

    def cost(p, base, prior):
        r = fn(p, (base, prior))
        return jnp.sum(r * r)

    start_costs = jax.vmap(cost)(params, rotations, priors)
    start_costs = jnp.where(jnp.isfinite(start_costs), start_costs, jnp.inf)
    _, top = jax.lax.top_k(-start_costs, keep)
    take = functools.partial(jax.tree.map, lambda x: x[top])
    p0, bases, pri = take(params), rotations[top], take(priors)

    def solve(p, base, prior):
        sol = least_squares.solve(fn, p, (base, prior), steps)
        c1 = cost(sol.value, base, prior)
        c0 = cost(p, base, prior)
        better = jnp.isfinite(c1) & (c1 <= c0)
        value = jax.tree.map(lambda a, b: jnp.where(better, a, b), sol.value, p)
        return value, jnp.where(better, c1, c0)

    values, costs = jax.vmap(solve)(p0, bases, pri)
    best = jnp.argmin(costs)
    pose = pose_of(jax.tree.map(lambda x: x[best], values), bases[best])
    return SearchResult(pose, costs[best], costs, top, start_costs)
