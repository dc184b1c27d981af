"""Table plane: RANSAC plane fit on the point cloud and its removal (§2.2.1, Algorithm 3 step 2).

A plane is ``n·x + d = 0`` with unit normal ``n`` (camera frame, mm) pointing towards the camera.
RANSAC (Algorithm 1) draws point triples in vectorised batches, scores every candidate on a
random subsample of the cloud, refits the best one to its inliers by SVD and then labels every
pixel of the image. A plane is only removed when its inliers cover at least ``min_area_mm2`` of
surface (the metric area of each pixel's footprint, from the intrinsics), so a palm facing the
camera, a few hundred cm², is never taken for the table. The largest plane in view may be the
floor or a wall rather than the table; given the hand's position, the search sees only the
pixels near it, where the table is the plane the hand works above (ours).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxhand.camera import Intrinsics, backproject

__all__ = ["Plane", "PlaneFit", "fit_plane", "fit_plane_ransac", "plane_distance", "remove_plane"]


@dataclasses.dataclass(frozen=True)
class Plane:
    """Plane ``normal · x + offset = 0``; ``normal`` (3,) unit, towards the camera; mm."""

    normal: np.ndarray
    offset: float

    def distance(self, points) -> np.ndarray:
        """Signed distance (mm) of points (..., 3) mm; positive on the camera's side."""
        return np.asarray(points, float) @ self.normal + self.offset


@dataclasses.dataclass(frozen=True)
class PlaneFit:
    """Result of :func:`remove_plane`: the plane (None if none qualified), its pixel mask
    (H, W) bool, the inliers' area (mm²) and the share of valid pixels it covers."""

    plane: Plane | None
    mask: np.ndarray
    area_mm2: float
    share: float


def _orient(n: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip planes (..., 3), (...) so that the camera centre (origin) lies on the positive side."""
    s = np.where(d < 0, -1.0, 1.0)
    return n * s[..., None], d * s


def fit_plane(points) -> Plane:
    """Least-squares plane through points (N, 3) mm (N ≥ 3): smallest right singular vector of
    the centred points (the §2.3.1 construction with the offset eliminated)."""
    p = np.asarray(points, float)
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[-1]
    n, d = _orient(n, np.asarray(-n @ c))
    return Plane(normal=n, offset=float(d))


def fit_plane_ransac(
    points,
    *,
    threshold_mm: float = 10.0,
    iterations: int = 256,
    sample_size: int = 3000,
    rng: np.random.Generator | None = None,
    extra: Plane | None = None,
) -> tuple[Plane | None, np.ndarray]:
    """RANSAC plane (Algorithm 1) on points (N, 3) mm; returns (plane, inlier mask (N,)).

    All ``iterations`` triples are drawn and scored at once on a random subsample of
    ``sample_size`` points; ``extra`` (e.g. the previous frame's plane) is scored with them. The
    winner is refit to its inliers (two rounds). None when there are fewer than 3 points.
    """
    p = np.asarray(points, float)
    N = len(p)
    if N < 3:
        return None, np.zeros(N, bool)
    rng = np.random.default_rng() if rng is None else rng
    sub = p if N <= sample_size else p[rng.integers(0, N, size=sample_size)]
    tri = p[rng.integers(0, N, size=(iterations, 3))]  # (B, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=-1)
    good = norm > 1e-9
    n = n[good] / norm[good, None]
    d = -np.einsum("bi,bi->b", n, tri[good, 0])
    if extra is not None:
        n = np.vstack([n, extra.normal[None]])
        d = np.append(d, extra.offset)
    if len(n) == 0:
        return None, np.zeros(N, bool)
    counts = (np.abs(sub @ n.T + d) < threshold_mm).sum(axis=0)
    best = int(np.argmax(counts))
    plane = Plane(normal=_orient(n[best], np.asarray(d[best]))[0], offset=float(abs(d[best])))
    inl = np.abs(plane.distance(p)) < threshold_mm
    for _ in range(2):
        if inl.sum() < 3:
            break
        plane = fit_plane(p[inl])
        inl = np.abs(plane.distance(p)) < threshold_mm
    return plane, inl


def plane_distance(depth_mm: np.ndarray, intr: Intrinsics, plane: Plane) -> np.ndarray:
    """Signed distance (H, W) mm of every pixel's point to ``plane`` (NaN where depth is 0)."""
    H, W = depth_mm.shape
    u = (np.arange(W, dtype=np.float32) - intr.cx) / intr.fx
    v = (np.arange(H, dtype=np.float32) - intr.cy) / intr.fy
    n = plane.normal.astype(np.float32)
    ray_n = n[0] * u[None, :] + n[1] * v[:, None] + n[2]  # n · ray(u, v) with ray_z = 1
    z = np.where(depth_mm > 0, depth_mm, np.nan).astype(np.float32)
    return z * ray_n + np.float32(plane.offset)


def remove_plane(
    depth_mm: np.ndarray,
    intr: Intrinsics,
    *,
    threshold_mm: float = 10.0,
    min_area_mm2: float = 5.0e4,
    iterations: int = 256,
    sample_size: int = 3000,
    rng: np.random.Generator | None = None,
    previous: Plane | None = None,
    reuse_share: float = 0.2,
    near=None,
) -> PlaneFit:
    """Find the plane with the most inliers and label its pixels (§2.2.1).

    Depth (H, W) mm, 0 = no data. The plane's pixel mask is returned only when the inliers'
    surface area reaches ``min_area_mm2`` (default 0.05 m², larger than any hand); otherwise
    ``plane`` is None and the mask empty. The caller zeroes the masked depth and colour.
    ``previous`` (the last frame's plane) is refit to its inliers without a RANSAC search when
    they are still at least ``reuse_share`` of the sampled pixels. ``near`` (a point (3,) mm,
    radius mm), e.g. the hand and ``SegmentConfig.plane_near_mm``: the search and that reuse
    test sample only the pixels within the radius of the point (the area test still counts the
    plane's inliers over the whole image); None, or too few pixels there: the whole image.
    """
    depth_mm = np.asarray(depth_mm, np.float32)
    valid = depth_mm > 0
    n_valid = int(valid.sum())
    empty = PlaneFit(plane=None, mask=np.zeros(depth_mm.shape, bool), area_mm2=0.0, share=0.0)
    if n_valid < 3:
        return empty
    rng = np.random.default_rng() if rng is None else rng
    # random valid pixels: draw flat indices, keep the valid ones (no full-image nonzero)
    H, W = depth_mm.shape
    n_draw = int(min(4 * sample_size * H * W / n_valid, 50 * sample_size))
    flat = rng.integers(0, H * W, size=n_draw)
    flat = flat[valid.ravel()[flat]]
    if len(flat) < 3:
        flat = np.flatnonzero(valid)
    r, c = np.divmod(flat, W)
    pts = backproject(c, r, depth_mm[r, c], intr)
    search = pts
    if near is not None:
        local = _near_points(depth_mm, intr, near, sample_size, rng)
        if len(local) >= sample_size // 10:
            search = local
    plane = None
    if previous is not None:  # a static camera sees the same table: keep it while it holds
        inl = np.abs(previous.distance(search)) < threshold_mm
        if inl.sum() >= reuse_share * len(search) and inl.sum() >= 3:
            plane = fit_plane(search[inl])
    if plane is None:
        plane, _ = fit_plane_ransac(
            search,
            threshold_mm=threshold_mm,
            iterations=iterations,
            sample_size=sample_size,
            rng=rng,
            extra=previous,
        )
    if plane is None:
        return empty
    dist = plane_distance(depth_mm, intr, plane)
    mask = np.abs(np.nan_to_num(dist, nan=np.inf)) < threshold_mm
    # inliers' area, estimated from the random sample of pixels (scaled to all valid pixels)
    on = mask[r, c]
    area = _footprint_area(depth_mm, intr, plane, r[on], c[on]) * n_valid / len(r)
    if area < min_area_mm2:
        return PlaneFit(plane=None, mask=empty.mask, area_mm2=area, share=0.0)
    return PlaneFit(plane=plane, mask=mask, area_mm2=area, share=float(mask.sum()) / n_valid)


def _near_points(depth_mm, intr: Intrinsics, near, n: int, rng) -> np.ndarray:
    """About ``n`` random points (M, 3) mm of the valid pixels within ``near`` = (point (3,) mm,
    radius mm) of the point: drawn from the image box of that sphere, kept when within it."""
    centre, radius = np.asarray(near[0], float), float(near[1])
    H, W = depth_mm.shape
    if not (np.all(np.isfinite(centre)) and centre[2] > 0 and radius > 0):
        return np.zeros((0, 3))
    z_near = max(centre[2] - radius, 1.0)  # the sphere's box, wide enough at its nearest depth
    half_u, half_v = radius * intr.fx / z_near, radius * intr.fy / z_near
    u0, v0 = intr.cx + intr.fx * centre[0] / centre[2], intr.cy + intr.fy * centre[1] / centre[2]
    c0, c1 = int(max(u0 - half_u, 0)), int(min(u0 + half_u + 1, W))
    r0, r1 = int(max(v0 - half_v, 0)), int(min(v0 + half_v + 1, H))
    if c1 <= c0 or r1 <= r0:
        return np.zeros((0, 3))
    r = rng.integers(r0, r1, size=4 * n)
    c = rng.integers(c0, c1, size=4 * n)
    pts = backproject(c, r, depth_mm[r, c], intr)
    pts = pts[(pts[:, 2] > 0) & (np.linalg.norm(pts - centre, axis=-1) < radius)]
    return pts[:n]


def _footprint_area(depth_mm, intr: Intrinsics, plane: Plane, rows, cols) -> float:
    """Surface area (mm²) of the plane seen by pixels (rows, cols): Σ z²/(fx fy) / |n·r̂|."""
    if len(rows) == 0:
        return 0.0
    z = depth_mm[rows, cols].astype(float)
    ray = np.stack([(cols - intr.cx) / intr.fx, (rows - intr.cy) / intr.fy, np.ones(len(z))], -1)
    cos = np.abs(ray @ plane.normal) / np.linalg.norm(ray, axis=-1)
    return float(np.sum(z * z / (intr.fx * intr.fy) / np.maximum(cos, 0.1)))
