"""Distance of depth points to the tracker's hand model, and the outlier share (Fig. 3.1).

The model is ``hand.PartPoses`` + ``HandShape`` as the tracker sees it: finite cylinders for the
phalanges, the distal parts closed by hemispherical tips, the palm a truncated ellipsoid. Each
part's exact signed distance (mm, negative inside) is computed analytically in its local frame
(x along the axis); the model's is the minimum over the 16 parts. The outlier share is the share
of a frame's hand points farther than ``OUTLIER_MM`` from that surface, the thesis's measure of
how well the model explains the data (§3.1, Fig. 3.1). Host NumPy, evaluation only.
"""

from __future__ import annotations

import math

import numpy as np

from jaxhand import hand as H

__all__ = ["OUTLIER_MM", "model_distance", "outlier_share", "part_distances"]

OUTLIER_MM = 5.0


def _ellipse_root(y: np.ndarray, e: np.ndarray, iters: int = 80) -> np.ndarray:
    """Nearest points on the ellipse/ellipsoid Σ (x_i / e_i)² = 1 to points y (N, d) with
    y ≥ 0: x_i = e_i² y_i / (t + e_i²) for the root t of Σ (e_i y_i / (t + e_i²))² = 1, found
    by bisection on (-min e², max e · |y|] where the function is decreasing (Eberly 2013,
    "Distance from a point to an ellipse, an ellipsoid, or a hyperellipsoid")."""
    y = np.maximum(y, 1e-9)
    e2 = e**2
    lo = np.full(len(y), -e2.min() + 1e-12 * e2.min())
    hi = np.full(len(y), float(e.max())) * np.linalg.norm(y, axis=1) + 1e-9
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        f = np.sum((e * y / (mid[:, None] + e2)) ** 2, axis=1) - 1.0
        lo = np.where(f > 0, mid, lo)
        hi = np.where(f > 0, hi, mid)
    t = 0.5 * (lo + hi)
    return e2 * y / (t[:, None] + e2)


def _truncated_ellipsoid_sdf(q: np.ndarray, axes: np.ndarray, half: float) -> np.ndarray:
    """Signed distance (N,) of local points q (N, 3) to the ellipsoid with semi-axes ``axes``
    cut by the planes x = ±``half`` (negative inside; exact inside and outside)."""
    a, b, c = (float(v) for v in axes)
    y = np.abs(q)
    x_e = _ellipse_root(y, np.array([a, b, c]))
    d_ell = np.linalg.norm(y - x_e, axis=1)
    in_ell = np.sum((q / axes) ** 2, axis=1) < 1.0
    if half >= a:  # the planes do not cut
        return np.where(in_ell, -d_ell, d_ell)
    in_slab = y[:, 0] <= half
    inside = in_ell & in_slab
    k = math.sqrt(1.0 - (half / a) ** 2)
    eb, ec = b * k, c * k
    yz = y[:, 1:]
    in_disc = np.sum((yz / [eb, ec]) ** 2, axis=1) <= 1.0
    d2 = np.linalg.norm(yz - _ellipse_root(yz, np.array([eb, ec])), axis=1)
    dx = np.abs(y[:, 0] - half)  # to the nearer plane (|x| to +half by symmetry)
    d_cap = np.where(in_disc, dx, np.hypot(dx, d2))
    d_out = np.where(~in_ell & (x_e[:, 0] <= half), d_ell, d_cap)
    d_in = np.minimum(d_ell, half - y[:, 0])
    return np.where(inside, -d_in, d_out)


def _cylinder_sdf(q: np.ndarray, half: float, rho: float) -> np.ndarray:
    """Signed distance to the finite cylinder |x| ≤ half, y² + z² ≤ ρ² (flat ends)."""
    dx = np.abs(q[:, 0]) - half
    dr = np.hypot(q[:, 1], q[:, 2]) - rho
    return np.minimum(np.maximum(dx, dr), 0.0) + np.hypot(np.maximum(dx, 0), np.maximum(dr, 0))


def _tip_sdf(q: np.ndarray, half: float, rho: float) -> np.ndarray:
    """Signed distance to a distal part: a cylinder from x = -half to x = half - ρ, closed by
    a hemisphere of radius ρ reaching x = half."""
    s0 = -half
    s1 = max(half - rho, s0)
    r = np.hypot(q[:, 1], q[:, 2])
    cap = np.hypot(q[:, 0] - s1, r) - rho
    dx = s0 - q[:, 0]
    dr = r - rho
    cyl = np.minimum(np.maximum(dx, dr), 0.0) + np.hypot(np.maximum(dx, 0), np.maximum(dr, 0))
    return np.where(q[:, 0] > s1, cap, cyl)


def part_distances(points, parts: H.PartPoses, shape: H.HandShape) -> np.ndarray:
    """(N, 16) signed distance (mm) of camera-frame points (N, 3) to each of the 16 parts
    (negative inside): the palm a truncated ellipsoid, the distal parts capped cylinders."""
    p = np.asarray(points, float).reshape(-1, 3)
    c = np.asarray(parts.centre, float)
    R = np.asarray(parts.rotation, float)
    L = np.asarray(shape.lengths, float)
    rho = np.asarray(shape.radii, float)
    out = np.empty((len(p), H.N_PARTS))
    for i in range(H.N_PARTS):
        q = (p - c[i]) @ R[i]  # local coordinates R^T (p - c)
        if i == 0:
            out[:, i] = _truncated_ellipsoid_sdf(q, np.asarray(shape.palm_axes, float), L[0] / 2)
        elif i in H.DISTAL_PARTS:
            out[:, i] = _tip_sdf(q, L[i] / 2, rho[i])
        else:
            out[:, i] = _cylinder_sdf(q, L[i] / 2, rho[i])
    return out


def model_distance(points, parts: H.PartPoses, shape: H.HandShape) -> np.ndarray:
    """(N,) signed distance (mm) of camera-frame points (N, 3) to the tracker's hand model:
    min over the 16 parts of each part's exact signed distance (negative inside)."""
    return part_distances(points, parts, shape).min(axis=1)


def outlier_share(points, parts: H.PartPoses, shape: H.HandShape, threshold_mm=OUTLIER_MM):
    """Share of hand points (N, 3) farther than ``threshold_mm`` from the model surface
    (Fig. 3.1); NaN when there are no points."""
    p = np.asarray(points, float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return float("nan")
    return float(np.mean(np.abs(model_distance(p, parts, shape)) > threshold_mm))
