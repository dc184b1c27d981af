"""The prior terms: what a hand does whatever the data show (residuals over their σ).

* ``limits`` — how far each angle lies outside its joint limits (``JointLimits.distance``);
* ``temporal`` — wrist, palm rotation and free angles against the previous frame's. Each
  angle's step Δ enters as ρ(Δ/σ, c): a step of a few degrees costs about (Δ/σ)², leaving a
  wrong pose at most c², so a tight σ holds a joint from jumping to a near-tie in the data
  while a digit the previous pose got wrong can still leave it. A held digit's abduction and
  twist (``HeldPosture``; which digits: ``contact``) take the unbounded ``HeldPosture.sigma``;
* ``thumb_twist`` — the thumb's CMC twist against the calibration's. The thumb's parts are
  cylinders, so its twist shows only in the plane its MCP and IP bend in; hand models give the
  thumb's base two degrees of freedom (Oikonomidis, Kyriazis & Argyros 2011), this makes the
  third soft;
* ``coupling`` — a finger's DIP flexion against ⅔ of its PIP flexion: one tendon moves both
  (Rijpkema & Girard 1991, Lee & Kunii 1995); the distal phalanx is short and often hidden;
* ``collision`` — neighbouring digits' links do not pass through each other (capsule overlap,
  as the collision correction tests it; hmodel's collision energy, Tkach et al. 2016). The data
  terms alone let a finger lie across its neighbour's data or through it: each explains its
  pixels as well either way round."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxhand import collision as C
from jaxhand import rotations as rot
from jaxhand.refine import parameters as P
from jaxhand.refine.context import Context, Model
from jaxhand.refine.geometry import palm_distance
from jaxhand.refine.robust import rho

__all__ = [
    "COLLISION_PAIRS",
    "THUMB_IN_PALM",
    "collision",
    "coupling",
    "limits",
    "temporal",
    "thumb_twist",
]


COLLISION_PAIRS = np.array([(i, j) for d in range(1, 4)  # digit d's parts are 1 + 3d … 3 + 3d
                            for i in range(1 + 3 * d, 4 + 3 * d)
                            for j in range(4 + 3 * d, 7 + 3 * d)])  # fmt: skip
"""(27, 2) the part pairs the collision term tests: every link of each finger against every link
of its neighbour (index–middle, middle–ring, ring–little). Not the thumb: the fingers fold
onto it in a fist and its links, cylinders round a bone, lie inside the index's there."""


def limits(model: Model, ctx: Context, cfg):
    """(45,) each kinematic angle's distance outside its limits, ``LimitsTerm.sigma``."""
    return ctx.limits.distance(model.pose.angles).ravel() / cfg.limits.sigma


def temporal(model: Model, ctx: Context, cfg):
    """(3,), (3,), (21,): the wrist's, the palm rotation's and the free angles' steps from the
    previous frame (``TemporalTerm``; a held digit's abduction and twist: ``HeldPosture``)."""
    t, prior, pose = cfg.temporal, ctx.prior, model.pose
    r_wrist = (pose.wrist - prior.wrist) / t.wrist_sigma_mm
    r_rot = rot.log_so3(prior.rotation.T @ pose.palm_rotation) / t.rotation_sigma
    r_ang = (model.params["angles"] - prior.angles) / t.angle_sigma
    r_free = r_ang if t.angle_robust is None else rho(r_ang, t.angle_robust)
    if cfg.held is not None and cfg.contact is not None:
        held = prior.held[P.DIGIT_OF_FREE] & P.NON_FLEXION
        r_free = jnp.where(held, r_ang * t.angle_sigma / cfg.held.sigma, r_free)
    return r_wrist, r_rot, r_free


def thumb_twist(model: Model, ctx: Context, cfg):
    """(1,) the thumb's CMC twist from the calibration's (0 without one), ``ThumbTwistTerm``."""
    twist = ctx.prior.twist
    known = jnp.isfinite(twist)
    gap = model.params["angles"][P.THUMB_TWIST] - jnp.where(known, twist, 0.0)
    return jnp.where(known, gap / cfg.thumb_twist.sigma, 0.0)[None]


def coupling(model: Model, ctx: Context, cfg):
    """(4,) each finger's DIP flexion from ``CouplingTerm.ratio`` × its PIP flexion."""
    a = model.params["angles"]
    return (a[P.DIP] - cfg.coupling.ratio * a[P.PIP]) / cfg.coupling.sigma


THUMB_IN_PALM = np.array([2, 3])
"""The thumb's proximal and distal links, which the ``thumb_palm`` collision keeps out of the
palm (its metacarpal starts inside the thenar)."""


def collision(model: Model, ctx: Context, cfg):
    """(P,) each pair of ``COLLISION_PAIRS``: how far its two capsules overlap (the sum of their
    radii less the distance of their centre lines) beyond ``CollisionTerm.slack_mm``, over
    ``CollisionTerm.sigma_mm``; 0 for links apart. With ``CollisionTerm.thumb_palm`` then (6,):
    how far the thumb's proximal and distal links (their ends and middles, at their radius)
    lie inside the palm, likewise: a thumb folded through the palm onto the forearm's data
    explains those points as well as the forearm does."""
    i, j = COLLISION_PAIRS[:, 0], COLLISION_PAIRS[:, 1]
    shape = ctx.shape
    overlap = shape.radii[i] + shape.radii[j] - C.pair_distance(model.parts, shape, COLLISION_PAIRS)
    t = cfg.collision
    r = [overlap]
    if t.thumb_palm:
        parts = model.parts
        p0, p1 = C.link_segments(parts.centre[THUMB_IN_PALM], parts.axis[THUMB_IN_PALM],
                                 THUMB_IN_PALM, shape)  # fmt: skip
        pts = jnp.concatenate([p0, 0.5 * (p0 + p1), p1])  # (6, 3)
        inside = -palm_distance(pts, parts, shape)  # mm inside the palm's surface
        r.append(jnp.tile(shape.radii[THUMB_IN_PALM], 3) + inside)
    return jnp.maximum(jnp.concatenate(r) - t.slack_mm, 0.0) / t.sigma_mm
