"""The held object: a hidden digit of a hand holding a ball touches it, and keeps its posture.

Which digits (``contact_prior``, from the previous pose where the hand is now): a digit the
camera sees little of (``visible_share`` under ``ContactTerm.visible``) whose tip lay within
``reach_mm`` of the ball's surface is held on it; a hidden thumb goes to the surface point where
it balances the grasp's other contacts (``opposed``: the touching index and middle fingertips,
else ring and little, and with ``palm`` the palm the ball is held against — a grasp's
opposition). With ``HeldPosture`` those digits, and with ``HeldPosture.hidden`` every hidden
one, keep their abduction and twist (``priors.temporal``): a grasp sets the thumb's opposition
and closes by flexion, and with its tip pinned a 5-DoF thumb keeps a null space the data, behind
the ball, do not see.

The residuals (``residuals``) reach the digits' angles only: the wrist and palm enter through
``stop_gradient``, so a remembered ball places a hidden digit on the hand and never drags the
hand, whose place the data know better. The ball itself is found, and remembered while hidden,
on the host (``jaxhand.segment.ball``). Figures: docs/refine_history.md."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxhand import hand as H
from jaxhand.camera import Intrinsics
from jaxhand.refine.context import Context, Model
from jaxhand.refine.data import Data, visible_share
from jaxhand.refine.geometry import TINY
from jaxhand.refine.parameters import pose_of

__all__ = ["contact_prior", "opposed", "residuals"]


def surface_gap(tips, ball):
    """(n,) how far each of ``tips`` (n, 3) lies from the surface of ``ball`` (centre, radius;
    NaN where the ball is NaN)."""
    return jnp.abs(jnp.linalg.norm(tips - ball[:3], axis=-1) - ball[3])


def opposed(tips, ball, term, palm_normal=None):
    """(3,) the point of the ball's surface where a hidden thumb's tip balances the grasp's other
    contacts: opposite, seen from the ball's centre, the sum of their directions — the index
    and middle fingertips that touch the ball (within ``term.touch_mm`` of its surface), the
    thumb's partners in a precision grasp (the "virtual finger" of Arbib, Iberall & Lyons 1985),
    or the ring and little fingertips that do when neither of those does — and, with
    ``term.palm`` and ``palm_normal`` (the palm's dorsal normal, (3,): the direction from a ball
    on the palmar side towards the palm), the palm the ball is pressed against; NaN when no
    fingertip touches. (Frictionless contacts are in balance when their unit normals sum to
    zero.) ``term`` a ``ContactTerm``."""
    c, r = ball[:3], ball[3]
    fingers = tips[1:]
    touch = (surface_gap(fingers, ball) < term.touch_mm) & jnp.all(jnp.isfinite(ball))
    lead = touch & jnp.array([True, True, False, False])
    use = jnp.where(jnp.any(lead), lead, touch)
    d = fingers - c
    n = d / jnp.sqrt(jnp.sum(d * d, axis=-1, keepdims=True) + TINY)
    toward = jnp.sum(jnp.where(use[:, None], n, 0.0), axis=0)
    if term.palm and palm_normal is not None:
        toward = toward + palm_normal
    norm = jnp.linalg.norm(toward)
    ok = jnp.any(use) & (norm > 1e-3)
    return jnp.where(ok, c - r * toward / jnp.where(ok, norm, 1.0), jnp.nan)


def contact_prior(here: H.PartPoses, shape: H.HandShape, data: Data, ball, intr: Intrinsics,
                  cfg):  # fmt: skip
    """(contact (5,) bool, opposed (3,), held (5,) bool or None) judged on ``here``, the previous
    pose where the hand is now: the digits the contact holds on ``ball`` (4,), the hidden
    thumb's target, and the digits that keep their posture (None without ``HeldPosture.hidden``:
    the contact's digits)."""
    term = cfg.contact
    margin = 1e9 if cfg.data.occluder_margin_mm is None else cfg.data.occluder_margin_mm
    seen = visible_share(here, shape, data, intr, margin, hand_hides=cfg.data.hand_hides)
    hidden = seen < term.visible
    tips = H.keypoints(here, shape)[H.TIP_KEYPOINTS, :]
    target = opposed(tips, ball, term, here.rotation[0][:, 2])
    # near the ball, or (the thumb) opposite fingers that touch it: a hidden digit far from the
    # ball is not pulled onto it
    near = surface_gap(tips, ball) < term.reach_mm
    near = near.at[0].set(near[0] | jnp.all(jnp.isfinite(target)))
    contact = hidden & near & jnp.all(jnp.isfinite(ball))
    held = contact | hidden if cfg.held is not None and cfg.held.hidden else None
    return contact, target, held


def residuals(model: Model, ctx: Context, cfg):
    """(5,), (3,): each held digit's tip to the ball's surface, and a hidden thumb's tip to its
    opposed point (``ContactTerm.sigma_mm``; 0 for the others)."""
    params, data, prior = model.params, ctx.data, ctx.prior
    fixed = dict(params, wrist=jax.lax.stop_gradient(params["wrist"]),
                 w=jax.lax.stop_gradient(params["w"]))  # fmt: skip
    tips = H.keypoints(H.forward(pose_of(fixed, ctx.base_rotation), ctx.shape), ctx.shape)
    tips = tips[H.TIP_KEYPOINTS, :]
    ball = jnp.where(jnp.isfinite(data.ball), data.ball, 0.0)
    gap = jnp.sqrt(jnp.sum((tips - ball[:3]) ** 2, axis=-1) + TINY) - ball[3]
    on_ball = jnp.where(prior.contact, gap / cfg.contact.sigma_mm, 0.0)
    # the thumb opposes the fingers across the ball (a grasp's opposition)
    on = prior.contact[0] & jnp.all(jnp.isfinite(prior.opposed))
    to = jnp.where(on, tips[0] - jnp.where(on, prior.opposed, 0.0), 0.0)
    return on_ball, to / cfg.contact.sigma_mm
