"""Arm region: connected region of a mask, and depth segmentation by circular patches (§2.2.2).

Depth segmentation grows the arm mask from the hand point by circular patches of metric radius
``r`` (converted to pixels at each centre's depth). A patch keeps the pixels of the candidate
mask whose depth differs from its centre's by less than τ (slightly more than r), connected to
the centre. We measure that difference from the centre's tangent plane (a plane fitted to the
patch's inner half) rather than from the centre's depth: the same for a surface facing the
camera, but a forearm receding steeply from the camera is followed instead of cut. The next
centres lie on the patch's circular boundary, at the middle of each boundary arc of the kept
mask longer than τ_br.

The thesis follows one chain, the arc furthest from the previous centre (``branching=False``).
By default every new arc starts a patch (a breadth-first tree of patches, stopped after a path
of ``max_path_mm`` from the hand point), so that the fingers, which branch off the palm, are
kept as well as the arm; with one arc per step both rules give the same chain.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import cv2
import numpy as np

from jaxhand.camera import Intrinsics

__all__ = ["Propagation", "connected_region", "nearest_pixel", "propagate_patches"]


def connected_region(mask: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """The 8-connected region (H, W) bool of ``mask`` that holds pixel ``seed`` = (row, col);
    all False when the seed is not in the mask (Fig. 2.2 C–D)."""
    m = np.asarray(mask, bool)
    r, c = seed
    if not (0 <= r < m.shape[0] and 0 <= c < m.shape[1]) or not m[r, c]:
        return np.zeros_like(m)
    _, labels = cv2.connectedComponents(m.view(np.uint8), connectivity=8)
    return labels == labels[r, c]


def nearest_pixel(mask: np.ndarray, seed: tuple[float, float], radius_px: float):
    """(row, col) of the mask pixel nearest to ``seed`` (row, col) within ``radius_px``, or None."""
    H, W = mask.shape
    r0, c0 = seed
    R = max(1, int(np.ceil(radius_px)))
    a, b = max(0, int(round(r0)) - R), min(H, int(round(r0)) + R + 1)
    c, e = max(0, int(round(c0)) - R), min(W, int(round(c0)) + R + 1)
    if a >= b or c >= e:
        return None
    rr, cc = np.nonzero(mask[a:b, c:e])
    if len(rr) == 0:
        return None
    d2 = (rr + a - r0) ** 2 + (cc + c - c0) ** 2
    k = int(np.argmin(d2))
    if d2[k] > radius_px**2:
        return None
    return int(rr[k] + a), int(cc[k] + c)


@dataclasses.dataclass(frozen=True)
class Propagation:
    """Result of :func:`propagate_patches`: ``mask`` (H, W) bool, the patch ``centres`` (K, 2)
    (row, col), their radii in pixels ``radii_px`` (K,) and path lengths ``path_mm`` (K,)."""

    mask: np.ndarray
    centres: np.ndarray
    radii_px: np.ndarray
    path_mm: np.ndarray


def _arcs(on: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a circular boolean array, as (start, length)."""
    K = len(on)
    if not on.any():
        return []
    if on.all():
        return [(0, K)]
    start = int(np.argmin(on))  # rotate so that the array starts with False
    rolled = np.roll(on, -start)
    d = np.diff(np.concatenate([[0], rolled.astype(np.int8), [0]]))
    s, e = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return [((int(a) + start) % K, int(b - a)) for a, b in zip(s, e, strict=True)]


def _tangent_depth(Dw, Cw, vv, uu, zc, tau, rp, mm_per_px, max_slope=4.0):
    """Depth (window) of the tangent plane at the centre, D ≈ d0 + gu·du + gv·dv, fitted to the
    candidate pixels within rp/2 whose depth is within τ of the centre's (flat if fewer than
    10); its slope is limited to ``max_slope`` mm of depth per mm across (76°)."""
    inner = Cw & (vv * vv + uu * uu <= 0.25 * rp * rp) & (np.abs(Dw - zc) < tau)
    dv, du = np.nonzero(inner)
    if len(dv) < 10:
        return np.float32(zc)
    A = np.stack([np.ones(len(dv)), du + uu[0, 0], dv + vv[0, 0]], axis=1).astype(np.float64)
    d0, gu, gv = np.linalg.lstsq(A, Dw[inner].astype(np.float64), rcond=None)[0]
    lim = max_slope * mm_per_px
    k = min(1.0, lim / max(np.hypot(gu, gv), 1e-12))
    return (d0 + k * gu * uu + k * gv * vv).astype(np.float32)


def propagate_patches(
    depth_mm: np.ndarray,
    candidate: np.ndarray,
    seed: tuple[int, int],
    intr: Intrinsics,
    *,
    radius_mm: float = 60.0,
    tau_mm: float | None = None,
    min_arc_mm: float = 8.0,
    max_path_mm: float = 750.0,
    max_patches: int = 200,
    branching: bool = True,
    tangent: bool = True,
    expand_surfaces: bool = False,
) -> Propagation:
    """Depth segmentation by circular patches from ``seed`` (row, col) (§2.2.2).

    ``depth_mm`` (H, W) mm; ``candidate`` (H, W) bool: pixels that may belong to the arm (the
    skin region, or all non-plane depth in depth-only mode). τ defaults to 1.25 r. With
    ``tangent`` the gate is |D_p − D̂_p| < τ with D̂ the centre's tangent plane (module doc);
    without it, the thesis's |D_p − D_c| < τ. A patch whose whole boundary circle is kept lies
    on a surface wider than an arm (r exceeds the arm's radius); it starts no new patches unless
    ``expand_surfaces``, which floods such a surface with six new patches per patch.
    """
    D = np.asarray(depth_mm, np.float32)
    C = np.asarray(candidate, bool) & (D > 0)
    H, W = D.shape
    tau = 1.25 * radius_mm if tau_mm is None else float(tau_mm)
    total = np.zeros((H, W), bool)
    core = np.zeros((H, W), bool)  # inner disks (0.6 r) of the patches laid so far
    centres, radii, paths = [], [], []
    r0, c0 = seed
    if not (0 <= r0 < H and 0 <= c0 < W) or not C[r0, c0]:
        return Propagation(total, np.zeros((0, 2), int), np.zeros(0), np.zeros(0))
    queue = deque([((int(r0), int(c0)), None, 0.0)])
    while queue and len(centres) < max_patches:
        (r, c), prev, path = queue.popleft()
        if prev is not None and core[r, c]:
            continue
        a, b = max(0, r - 1), min(H, r + 2)
        e, f = max(0, c - 1), min(W, c + 2)
        near = D[a:b, e:f][C[a:b, e:f]]
        zc = float(np.median(near)) if near.size else float(D[r, c])
        rp = radius_mm * intr.fx / zc
        R = int(np.ceil(rp))
        a, b, e, f = max(0, r - R), min(H, r + R + 1), max(0, c - R), min(W, c + R + 1)
        vv, uu = np.ogrid[a - r : b - r, e - c : f - c]
        Dw, Cw = D[a:b, e:f], C[a:b, e:f]
        disk = vv * vv + uu * uu <= rp * rp
        pred = _tangent_depth(Dw, Cw & disk, vv, uu, zc, tau, rp, zc / intr.fx) if tangent else zc
        M = disk & Cw & (np.abs(Dw - pred) < tau)
        if not M[r - a, c - e]:
            continue
        _, lab = cv2.connectedComponents(M.view(np.uint8), connectivity=8)
        M = lab == lab[r - a, c - e]
        total[a:b, e:f] |= M
        core[a:b, e:f] |= vv * vv + uu * uu <= (0.6 * rp) ** 2
        centres.append((r, c))
        radii.append(rp)
        paths.append(path)
        # boundary arcs of M on the circle of radius rp (sampled just inside it)
        K = int(np.clip(np.ceil(2 * np.pi * rp), 16, 720))
        ang = 2 * np.pi * np.arange(K) / K
        br = np.rint(r + (rp - 0.7) * np.sin(ang)).astype(int)
        bc = np.rint(c + (rp - 0.7) * np.cos(ang)).astype(int)
        inside = (br >= a) & (br < b) & (bc >= e) & (bc < f)
        on = np.zeros(K, bool)
        on[inside] = M[br[inside] - a, bc[inside] - e]
        arcs = _arcs(on)
        step_mm = 2 * np.pi * radius_mm / K
        if len(arcs) == 1 and arcs[0][1] == K:  # the patch lies inside a surface
            if not expand_surfaces:  # wider than an arm every way (torso, table): stop here
                continue
            arcs = [(i * K // 6, K // 6) for i in range(6)]  # six arcs around it
        if path + radius_mm > max_path_mm:
            continue
        mids, lengths = [], []
        for s, n in arcs:
            k = (s + n // 2) % K
            m = (int(br[k]), int(bc[k]))
            if n * step_mm >= min_arc_mm and not core[m]:
                mids.append(m)
                lengths.append(n)
        if not branching and mids:
            if prev is None:  # first patch: the widest arc (the arm is wider than a finger)
                mids = [mids[int(np.argmax(lengths))]]
            else:  # thesis: the arc centre furthest from the previous centre
                mids = [max(mids, key=lambda m: (m[0] - prev[0]) ** 2 + (m[1] - prev[1]) ** 2)]
        for m in mids:
            queue.append((m, (r, c), path + radius_mm))
    return Propagation(
        total, np.asarray(centres, int).reshape(-1, 2), np.asarray(radii), np.asarray(paths)
    )
