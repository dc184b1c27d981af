"""The objective: one residual vector whose sum of squares the solve minimises, assembled from the
terms in a fixed order (data, priors, contact; a term that is off contributes nothing)."""

from __future__ import annotations

import jax.numpy as jnp

from jaxhand import hand as H
from jaxhand.refine import contact, data_terms, priors
from jaxhand.refine.context import Context, Model
from jaxhand.refine.parameters import pose_of

__all__ = ["residuals"]


def residuals(params, base_rotation, data, prior, shape, limits, intr, cfg):
    """The objective's residual vector at ``params`` (wrist, w, free angles): points, depth,
    silhouette, limits, temporal (wrist, rotation, angles), then the collision, the contour,
    the thumb twist, the DIP coupling and the contact, each where configured."""
    pose = pose_of(params, base_rotation)
    model = Model(params, pose, H.forward(pose, shape))
    ctx = Context(base_rotation, data, prior, shape, limits, intr)
    r = [data_terms.points(model, ctx, cfg), data_terms.depth(model, ctx, cfg),
         data_terms.silhouette(model, ctx, cfg), priors.limits(model, ctx, cfg),
         *priors.temporal(model, ctx, cfg)]  # fmt: skip
    if cfg.collision is not None:
        r.append(priors.collision(model, ctx, cfg))
    if cfg.contour is not None:
        r.append(data_terms.contour(model, ctx, cfg))
    if cfg.thumb_twist is not None:
        r.append(priors.thumb_twist(model, ctx, cfg))
    if cfg.coupling is not None:
        r.append(priors.coupling(model, ctx, cfg))
    if cfg.contact is not None:
        r.extend(contact.residuals(model, ctx, cfg))
    return jnp.concatenate(r)
