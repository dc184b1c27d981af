"""The data terms: how far the model lies from this frame's observation (mm, over σ, bounded by
``DataConfig.robust`` so a mis-segmented pixel cannot drag the hand).

* ``points`` — each sampled hand point's signed distance to the nearest of the 16 parts (or,
  with ``PointsTerm.forearm``, to the forearm's stub the hand mask keeps behind the wrist);
* ``depth`` — the model's rendered depth at those pixels against the observed (§2.6.2's
  evidence, made continuous). One-sided in its bound: where the data lie in front of the model
  something may hide it (a held object's edge labelled skin, a finger rendered a little thin),
  so there the smaller ``DepthTerm.occluded_robust`` bounds it;
* ``silhouette`` — points along every part's axis, projected, lie on the hand's silhouette
  (px to the nearest hand pixel, bilinear, in mm at their depth). A part the hand hides still
  projects onto the hand; a point behind something the scene shows in front of it (a ball,
  the other hand) is not charged; outside the crop nothing is known and the term is 0;
* ``contour`` — likewise the model's occluding contour (off in tracking; the shape
  calibration's: ``jaxhand.calibrate``), so that a part cannot grow wider than the hand."""

from __future__ import annotations

import jax.numpy as jnp

from jaxhand.refine.context import Context, Model
from jaxhand.refine.data import bilinear
from jaxhand.refine.geometry import (
    axis_samples,
    contour_samples,
    forearm_distance,
    model_depth,
    part_distance,
)
from jaxhand.refine.robust import rho

__all__ = ["contour", "depth", "points", "silhouette"]


def points(model: Model, ctx: Context, cfg):
    """(P,) hand points to the model's surface (or the forearm's stub, ``PointsTerm.forearm``),
    ``PointsTerm.sigma_mm``; 0 for padding."""
    data, term = ctx.data, cfg.points
    d_pts = jnp.min(part_distance(data.points, model.parts, ctx.shape), axis=1)
    if term.forearm is not None:
        d_pts = jnp.minimum(d_pts, _forearm(model, ctx, term))
    return data.weight * rho(d_pts / term.sigma_mm, cfg.data.robust)


def _forearm(model: Model, ctx: Context, term):
    """(P,) the points' distance to the forearm's stub at the model's wrist: along the arm fit's
    forearm where it points the hand's way (within 90° of the palm's axis), else the palm's."""
    shape, palm_axis = ctx.shape, model.parts.rotation[0][:, 0]
    fit = ctx.data.forearm
    direction = jnp.where(fit @ palm_axis > 0.0, fit, palm_axis)
    return forearm_distance(ctx.data.points, model.pose.wrist, direction,
                            term.forearm * shape.palm_axes[1],
                            term.forearm_length * shape.lengths[0])  # fmt: skip


def depth(model: Model, ctx: Context, cfg):
    """(P,) rendered against observed depth, ``DepthTerm.sigma_mm``; 0 where the model is missed."""
    data, c = ctx.data, cfg.data.robust
    m = model_depth(data.x, data.y, model.parts, ctx.shape)
    hit = jnp.isfinite(m) & (data.weight > 0)
    dd = (jnp.where(hit, m, data.depth) - data.depth) / cfg.depth.sigma_mm
    # the data in front of the model (dd > 0) may hide it: bounded by the smaller scale
    return jnp.where(hit, jnp.where(dd > 0, rho(dd, cfg.depth.occluded_robust), rho(dd, c)), 0.0)


def silhouette(model: Model, ctx: Context, cfg):
    """(54,) the axis points' distance to the hand's silhouette, ``SilhouetteTerm.sigma_mm``."""
    return _off_silhouette(axis_samples(model.parts, ctx.shape), ctx, cfg,
                           cfg.silhouette.sigma_mm)  # fmt: skip


def contour(model: Model, ctx: Context, cfg):
    """(96,) the model's occluding contour's distance to the hand's silhouette,
    ``ContourTerm.sigma_mm``: a part wider than the hand's image costs (the silhouette term's
    axis points cannot see a radius)."""
    return _off_silhouette(contour_samples(model.parts, ctx.shape), ctx, cfg,
                           cfg.contour.sigma_mm, edge_px=0.5)  # fmt: skip


def _off_silhouette(s, ctx: Context, cfg, sigma_mm: float, edge_px: float = 0.0):
    """Model points ``s`` (N, 3) projected: their distance to the hand's silhouette in mm at
    their depth, over ``sigma_mm``, bounded; 0 outside the crop and behind what the scene
    shows in front of them. The distance map runs between pixel centres, so a point on the
    silhouette's edge reads half a pixel: ``edge_px`` is taken off for points meant to lie
    on the edge."""
    data, intr = ctx.data, ctx.intr
    z = jnp.maximum(s[:, 2], 100.0)
    u = intr.fx * s[:, 0] / z + intr.cx
    v = intr.fy * s[:, 1] / z + intr.cy
    r, col = v - data.origin[1], u - data.origin[0]
    px, in_crop = bilinear(data.silhouette, r, col)
    px = jnp.maximum(px - edge_px, 0.0)
    any_data = jnp.any(data.weight > 0)
    seen = in_crop & any_data
    margin = cfg.data.occluder_margin_mm
    if margin is not None:  # something in front: the sample may be hidden there
        S = data.scene.shape[0]
        ri = jnp.clip(jnp.round(r), 0, S - 1).astype(jnp.int32)
        ci = jnp.clip(jnp.round(col), 0, S - 1).astype(jnp.int32)
        front = data.scene[ri, ci]
        seen = seen & ~((front > 0) & (front < s[:, 2] - margin))
    return jnp.where(seen, rho(px * z / intr.fx / sigma_mm, cfg.data.robust), 0.0)
