"""What the objective reads from a frame's ``HandObservation``, in fixed shapes: a random subset of
the crop's hand pixels as 3D points (mm), the silhouette's distance map (px), the scene's depth,
the held ball, the arm fit's forearm direction; and how much of each digit the camera can see on
it (``visible_share``) or an object hides (``occluded_share``), judged on a grid of the crop."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxhand import hand as H
from jaxhand import render as R
from jaxhand.camera import Intrinsics, pixel_rays_jax
from jaxhand.observation import HandObservation

__all__ = ["Data", "bilinear", "occluded_share", "sample_data", "visible_share"]


class Data(eqx.Module):
    """What the objective reads from the observation (fixed shapes)."""

    points: jax.Array  # (P, 3) mm
    x: jax.Array  # (P,) image-plane ray of each point
    y: jax.Array
    depth: jax.Array  # (P,) observed depth
    weight: jax.Array  # (P,) 1 for a sampled hand pixel, 0 for padding
    silhouette: jax.Array  # (S, S) distance (px) of each crop pixel to the nearest hand pixel
    scene: jax.Array  # (S, S) observed depth of every crop pixel (0: none)
    origin: jax.Array  # (2,) crop origin (u0, v0)
    ball: jax.Array  # (4,) the held ball's centre and radius (NaN: none)
    forearm: jax.Array  # (3,) the arm fit's unit forearm direction, elbow → wrist (0: none)


def sample_data(obs: HandObservation, intr: Intrinsics, n_points: int, seed: int = 0) -> Data:
    """A fixed-size uniform random subset of the crop's hand pixels (padding has weight 0; the
    draw is the same every frame, so equal data give equal results), the silhouette's
    distance map and the arm fit's forearm direction."""
    S = obs.depth.shape[0]
    valid = obs.depth.reshape(-1) > 0
    key = jax.random.PRNGKey(seed)
    score = jnp.where(valid, jax.random.uniform(key, (S * S,)) + 1.0, 0.0)
    k = min(n_points, S * S)
    top, idx = jax.lax.top_k(score, k)
    rows, cols = idx // S, idx % S
    z = obs.depth.reshape(-1)[idx]
    rays = pixel_rays_jax(cols + obs.origin[0], rows + obs.origin[1], intr)  # (P, 3), z = 1
    points = rays * z[:, None]
    grid = jnp.stack(jnp.meshgrid(jnp.arange(S), jnp.arange(S), indexing="ij"), -1)
    sil = jnp.linalg.norm((grid - obs.nearest).astype(jnp.float32), axis=-1)
    weight = (top > 0).astype(jnp.float32)
    along = obs.arm[2] - obs.arm[1]
    forearm = jnp.nan_to_num(along / jnp.linalg.norm(along))  # 0 where the arm fit failed
    return Data(points, rays[:, 0], rays[:, 1], jnp.where(weight > 0, z, 1.0), weight, sil,
                obs.scene, obs.origin, obs.ball, forearm)  # fmt: skip


def bilinear(img, r, c):
    """Bilinear lookup of img (S, S) at continuous (row, col) and whether (row, col) lies in
    the crop (outside it the hand's pixels are unknown)."""
    S = img.shape[0]
    inside = (r >= 0) & (r <= S - 1) & (c >= 0) & (c <= S - 1)
    rc, cc = jnp.clip(r, 0.0, S - 1.0), jnp.clip(c, 0.0, S - 1.0)
    r0 = jnp.clip(jnp.floor(rc), 0, S - 2).astype(jnp.int32)
    c0 = jnp.clip(jnp.floor(cc), 0, S - 2).astype(jnp.int32)
    fr, fc = rc - r0, cc - c0
    v = (img[r0, c0] * (1 - fr) * (1 - fc) + img[r0 + 1, c0] * fr * (1 - fc)
         + img[r0, c0 + 1] * (1 - fr) * fc + img[r0 + 1, c0 + 1] * fr * fc)  # fmt: skip
    return v, inside


def _front_surface(parts: H.PartPoses, shape: H.HandShape, data: Data, intr: Intrinsics, step):
    """On a grid of every ``step``-th crop pixel: each part's rendered depth (16, G), the front
    part and depth (G,), and the scene's depth and the silhouette's distance (px) there (G,)."""
    S = data.scene.shape[0]
    g = jnp.arange(0, S, step)
    rows, cols = (a.ravel() for a in jnp.meshgrid(g, g, indexing="ij"))
    rays = pixel_rays_jax(cols + data.origin[0], rows + data.origin[1], intr)
    d = R.part_depths(rays[:, 0], rays[:, 1], parts, shape)  # (16, G)
    return (d, jnp.argmin(d, axis=0), jnp.min(d, axis=0), data.scene[rows, cols],
            data.silhouette[rows, cols])  # fmt: skip


def _in_front(scene, depth, margin_mm, silhouette, hand_hides):
    """Where the scene shows something more than ``margin_mm`` in front of the model's depth:
    only what is not the hand (``silhouette`` > 0: off the hand's pixels) unless
    ``hand_hides``. The hand's own pixels in front of a model digit say the digit is misplaced
    (the data show the hand where the model shows a gap), not hidden."""
    front = (scene > 0) & (scene < depth - margin_mm)
    return front if hand_hides else front & (silhouette > 0.5)


def occluded_share(parts: H.PartPoses, shape: H.HandShape, data: Data, intr: Intrinsics,
                   margin_mm: float, step: int = 4, hand_hides: bool = False):  # fmt: skip
    """(5,) the share of each digit's visible model surface (the pixels, on a grid of every
    ``step``-th crop pixel, where the digit is the model's front surface) behind which the
    scene shows something other than the hand more than ``margin_mm`` in front of it
    (``_in_front``): a digit hidden by what the model does not contain (a held ball, the other
    hand), not by its own hand. 0 for a digit the model does not show."""
    _, front, depth, scene, sil = _front_surface(parts, shape, data, intr, step)
    shown = jnp.isfinite(depth) & (front > 0)
    hidden = shown & _in_front(scene, depth, margin_mm, sil, hand_hides)
    digit = (front - 1) // 3  # parts 1 + 3k … 3 + 3k are digit k
    n = jnp.stack([jnp.sum(shown & (digit == k)) for k in range(5)])
    h = jnp.stack([jnp.sum(hidden & (digit == k)) for k in range(5)])
    return h / jnp.maximum(n, 1)


def visible_share(parts: H.PartPoses, shape: H.HandShape, data: Data, intr: Intrinsics,
                  margin_mm: float, step: int = 4, hand_hides: bool = False):  # fmt: skip
    """(5,) the share of each digit's own silhouette (its three parts rendered alone, on a grid
    of every ``step``-th crop pixel) where it is the model's front surface and the scene shows
    nothing but the hand more than ``margin_mm`` in front of it (``_in_front``): how much of
    the digit the camera can see, hidden neither by the rest of the model hand nor by an
    object. 1 for a digit the grid misses."""
    d, front, depth, scene, sil = _front_surface(parts, shape, data, intr, step)
    seen = jnp.isfinite(depth) & (front > 0) & ~_in_front(scene, depth, margin_mm, sil, hand_hides)
    digit = (front - 1) // 3
    share = []
    for k in range(5):
        alone = jnp.sum(jnp.any(jnp.isfinite(d[1 + 3 * k : 4 + 3 * k]), axis=0))
        seen_k = jnp.sum(seen & (digit == k))
        share.append(jnp.where(alone > 0, seen_k / jnp.maximum(alone, 1), 1.0))
    return jnp.stack(share)
