"""One frame's refinement: the max-sum result (and the previous pose) in, a refined pose out.

    chosen part poses ─► inverse kinematics ─► kinematic pose ─► the search over starts
        (whole poses, moved along the palm, each digit's angles and flexions)
        ─► Levenberg–Marquardt (``jaxhand.least_squares``, ``RefineConfig.steps`` iterations)
        on the objective ─► forward kinematics ─► refined part poses (the next frame's previous)

The budget is fixed and the shapes static (``throw=False``), so the step compiles once; the
Jacobian is jax's forward mode, dense (27 parameters, ~1000 residuals). The result is kept only
where it lowers the objective below the max-sum result's, and never without data."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxhand import hand as H
from jaxhand import least_squares
from jaxhand.camera import Intrinsics
from jaxhand.observation import HandObservation
from jaxhand.refine import starts
from jaxhand.refine.config import RefineConfig
from jaxhand.refine.contact import contact_prior
from jaxhand.refine.context import Prior
from jaxhand.refine.data import occluded_share, sample_data
from jaxhand.refine.objective import residuals
from jaxhand.refine.parameters import params_from, pose_of

__all__ = ["RefineOutput", "refine"]


class RefineOutput(eqx.Module):
    """``pose`` the refined kinematic pose; ``parts`` its 16 part poses; ``cost_before`` /
    ``cost`` the objective at the max-sum start and at the solution; ``from_previous`` whether
    the previous-frame start won; ``ran`` whether the refinement ran (data was usable)."""

    pose: H.KinematicPose
    parts: H.PartPoses
    cost_before: jax.Array
    cost: jax.Array
    from_previous: jax.Array
    ran: jax.Array


def refine(
    parts: H.PartPoses,
    previous: H.PartPoses,
    obs: HandObservation,
    shape: H.HandShape,
    limits: H.JointLimits,
    intr: Intrinsics,
    cfg: RefineConfig | None = None,
    predicted: H.PartPoses | None = None,
    rest_twist=None,
) -> RefineOutput:
    """Refine the chosen part poses ``parts`` against ``obs``; ``previous`` is the previous
    frame's (refined) part poses, the temporal terms' centre and the second start;
    ``predicted`` (optional) the previous pose moved by the motion model (a translation of
    ``previous``, as ``HandState.predicted`` makes): with ``StartSearch.from_predicted`` the
    third start, and the pose whose hidden digits and fingertips are judged against this
    frame's data and ball; ``rest_twist`` (optional, rad) the calibration's thumb CMC twist,
    the thumb-twist term's centre (None: the term is 0); ``cfg`` None is ``RefineConfig()``.
    Traceable: call it inside ``jit``."""
    cfg = RefineConfig() if cfg is None else cfg
    search = cfg.starts
    data = sample_data(obs, intr, cfg.data.n_points, cfg.data.seed)
    pose0, _ = H.inverse(parts, shape)
    prev_pose, _ = H.inverse(previous, shape)
    use_predicted = search.from_predicted and predicted is not None
    here = predicted if use_predicted else previous  # the previous pose where the hand is now
    contact = opposed = held = None
    if cfg.contact is not None:
        contact, opposed, held = contact_prior(here, shape, data, obs.ball, intr, cfg)
    prior = Prior.of(prev_pose, contact, opposed, rest_twist, held)
    base = pose0.palm_rotation
    args = (data, prior)

    def fn(p, a):
        return residuals(p, base, a[0], a[1], shape, limits, intr, cfg)

    def cost(p):
        r = fn(p, args)
        return jnp.sum(r * r)

    start = from_max_sum = params_from(pose0, base)
    c0 = cost(start)
    # the cost of start, once a candidate has been compared with it (recomputed after the
    # whole-pose choice: carrying the chosen start's cost changes the rounding, and a chaotic
    # run goes another way from there)
    best = None
    use_prev = jnp.asarray(False)
    if search.from_previous:
        other = params_from(prev_pose, base)
        move = (predicted.centre[0], previous.centre[0]) if use_predicted else None
        start, use_prev = starts.whole_pose(cost, start, c0, other, move)
    if search.shifts_mm:  # then that start moved along its palm's axes, where it slid
        start = starts.shifted(cost, start, base, search.shifts_mm)
    if search.turns:  # then that start turned about its wrist, where the wrist turned fast
        start = starts.turned(cost, start, base, search.turns)
    if search.from_previous and search.digit_starts:  # each digit from the better start
        alt = jnp.where(use_prev, from_max_sum["angles"], other["angles"])
        start, best = starts.digit_swaps(cost, start, best, alt, search.margin)
    if search.reopen:
        skip = None
        margin = cfg.data.occluder_margin_mm
        if search.reopen_occluded is not None and margin is not None:
            # a digit behind an object has nothing to open to: its pixels are the object's
            at = H.forward(pose_of(start, base), shape)
            hidden = occluded_share(at, shape, data, intr, margin, hand_hides=cfg.data.hand_hides)
            skip = hidden > search.reopen_occluded
        start, best = starts.flexion_levels(cost, start, best, search, skip)
    sol = least_squares.solve(fn, start, args, cfg.steps)
    c = cost(sol.value)
    # LM accepts only decreasing steps; be explicit, and never refine without data
    keep = (c <= c0) & obs.ok
    value = starts.pick(keep, from_max_sum, sol.value)
    pose = pose_of(value, base)
    return RefineOutput(
        pose=pose,
        parts=H.forward(pose, shape),
        cost_before=c0,
        cost=jnp.where(keep, c, c0),
        from_previous=keep & use_prev,
        ran=obs.ok,
    )
