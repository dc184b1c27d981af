"""HandObservation: what the host hands to the JAX step each frame (fixed shapes, never recompiles).

The host segmentation (§2.2–2.3, Algorithm 3 steps 1–7) ends with the hand's pixels. The device
step needs them as arrays of a shape fixed by the configuration, so we cut a square crop of
``crop_size`` pixels centred on the hand point's projection:

* ``depth`` (S, S) float32 mm: observed depth at hand pixels, 0 elsewhere (the data patch D of
  §2.6.3 is read from it);
* ``scene`` (S, S) float32 mm: observed depth at every pixel of the crop (0 where the sensor
  has none) — the hand and whatever else is there (a held object, the table, the body), so
  that a kernel can tell a pixel where something lies in front of a model part (the part may
  be hidden there) from one where the scene lies behind it (the part would be seen);
* ``nearest`` (S, S, 2) int32: (row, col) in the crop of the nearest hand pixel — itself where
  the pixel is a hand pixel — the lookup eq. 2.12 needs where the model has depth and the data
  has none;
* ``origin`` (2,) int32: (u0, v0), the crop's top-left pixel in the full image, so that crop
  pixel (row, col) is image pixel (u0 + col, v0 + row);
* ``hand_point`` (3,) float32 mm: the hand point (previous palm while tracking, §2.1);
* ``arm`` (3, 3) float32 mm: shoulder, elbow and wrist points of the arm fit (NaN if unknown);
* ``ball`` (4,) float32 mm: centre and radius of the object the hand holds (the reaching
  task's ball, ``jaxhand.segment.ball``: seen, or remembered while hidden), NaN otherwise;
* ``n_points`` int32: number of hand pixels; ``ok`` bool: False when there is no usable data
  (the step then keeps its prediction and flags the frame, as for the thesis's frame 531).

Built on the host by :func:`make_observation` (NumPy + OpenCV).
"""

from __future__ import annotations

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand.camera import Intrinsics, project

__all__ = ["HandObservation", "make_observation", "empty_observation", "DEFAULT_CROP_SIZE"]

DEFAULT_CROP_SIZE = 128
"""Crop side in pixels: a 185 mm hand at 1.2 m spans ~80 px on a Kinect v1 (fx = 525)."""


class HandObservation(eqx.Module):
    """One frame's hand data in fixed-size arrays (module doc)."""

    depth: jax.Array
    scene: jax.Array
    nearest: jax.Array
    origin: jax.Array
    hand_point: jax.Array
    arm: jax.Array
    ball: jax.Array
    n_points: jax.Array
    ok: jax.Array

    @property
    def valid(self) -> jax.Array:
        return self.depth > 0

    @property
    def crop_size(self) -> int:
        return int(self.depth.shape[0])


def _nearest_map(valid: np.ndarray) -> np.ndarray:
    """(S, S, 2) int32 (row, col) of the nearest valid pixel, by OpenCV's labelled distance
    transform. With labels OpenCV runs a 5×5 chamfer mask, so the pixel found is the true
    nearest within 5 px of the data and at most about one pixel farther beyond (tested against
    brute force). All zeros when nothing is valid."""
    S0, S1 = valid.shape
    if not valid.any():
        return np.zeros((S0, S1, 2), np.int32)
    src = np.where(valid, 0, 255).astype(np.uint8)
    _, labels = cv2.distanceTransformWithLabels(
        src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL
    )
    # label k (1-based) is the k-th zero pixel of src in row-major order
    rows, cols = np.nonzero(valid)
    lut = np.stack([rows, cols], axis=-1).astype(np.int32)
    return lut[labels - 1]


def make_observation(
    depth_mm: np.ndarray,
    hand_mask: np.ndarray,
    hand_point,
    intrinsics: Intrinsics,
    *,
    arm=None,
    ball=None,
    crop_size: int = DEFAULT_CROP_SIZE,
    min_points: int = 20,
) -> HandObservation:
    """Cut the fixed-size observation from a full depth image (H, W) in mm and a hand mask.

    The crop is centred on the projection of ``hand_point`` (3,) mm and clipped to the image.
    ``scene`` is cut from ``depth_mm`` itself, so pass the sensor's depth (the table plane
    removed does no harm: it lies behind the hand). Frames with fewer than ``min_points`` hand
    pixels inside the crop get ``ok = False``.
    """
    depth_mm = np.asarray(depth_mm, np.float32)
    mask = np.asarray(hand_mask, bool) & (depth_mm > 0)
    H, W = depth_mm.shape
    S = int(crop_size)
    hp = np.asarray(hand_point, np.float64)
    uv = project(hp, intrinsics) if np.all(np.isfinite(hp)) else np.array([np.nan, np.nan])
    if not np.all(np.isfinite(uv)):
        uv = np.array([W / 2, H / 2])
    u0 = int(np.clip(round(uv[0]) - S // 2, 0, max(W - S, 0)))
    v0 = int(np.clip(round(uv[1]) - S // 2, 0, max(H - S, 0)))
    scene = np.zeros((S, S), np.float32)
    m = np.zeros((S, S), bool)
    hh, ww = min(S, H - v0), min(S, W - u0)
    scene[:hh, :ww] = depth_mm[v0 : v0 + hh, u0 : u0 + ww]
    scene = np.where(np.isfinite(scene) & (scene > 0), scene, 0.0).astype(np.float32)
    m[:hh, :ww] = mask[v0 : v0 + hh, u0 : u0 + ww]
    crop = np.where(m, scene, 0.0).astype(np.float32)
    n = int(m.sum())
    arm_arr = np.full((3, 3), np.nan, np.float32) if arm is None else np.asarray(arm, np.float32)
    return HandObservation(
        depth=jnp.asarray(crop),
        scene=jnp.asarray(scene),
        nearest=jnp.asarray(_nearest_map(m)),
        origin=jnp.asarray([u0, v0], jnp.int32),
        hand_point=jnp.asarray(hp, jnp.float32),
        arm=jnp.asarray(arm_arr.reshape(3, 3)),
        ball=jnp.asarray(np.full(4, np.nan) if ball is None else ball, jnp.float32).reshape(4),
        n_points=jnp.asarray(n, jnp.int32),
        ok=jnp.asarray(n >= min_points),
    )


def empty_observation(hand_point, intrinsics: Intrinsics, *, crop_size: int = DEFAULT_CROP_SIZE):
    """An observation with no data (``ok`` False), e.g. for an empty or unreadable frame."""
    H, W = intrinsics.shape
    return make_observation(
        np.zeros((H, W), np.float32), np.zeros((H, W), bool), hand_point, intrinsics,
        crop_size=crop_size,
    )  # fmt: skip
