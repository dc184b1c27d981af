"""Point normals by a plane fit to each pixel's neighbourhood (§2.3.1).

For pixel (i, j) the window is I = {(m, n): |i − m| ≤ k, |j − n| ≤ k, |D_mn − D_ij| < T} with
k = 5 (11 × 11) and T = 20 cm, on the segmented depth image (0 = not an arm pixel). The normal is
the singular vector of the smallest singular value of the window's points. The thesis writes the
fit as min ‖X p‖ over ‖p‖ = 1 with rows [xᵀ 1]; we eliminate the offset (rows x − x̄, ‖n‖ = 1),
which gives the same plane when the fit is exact and does not depend on the unit of length.
Normals are oriented towards the camera (n · x < 0).

Fast path: the window sums (count, Σx, Σxxᵀ) come from box filters over the bounding box of the
requested pixels; they are exact wherever the window's depth range is below T, and the few
pixels where it is not (depth edges inside the window) are recomputed by gathering the window.
"""

from __future__ import annotations

import cv2
import numpy as np

from jaxhand.camera import Intrinsics

__all__ = ["point_normals"]


def point_normals(
    depth_mm: np.ndarray,
    rows,
    cols,
    intr: Intrinsics,
    *,
    k: int = 5,
    gate_mm: float = 200.0,
    min_count: int = 6,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3) at pixels (rows, cols) of ``depth_mm`` (H, W) mm, and a valid mask (N,).

    A normal is invalid (NaN) where the pixel has no depth, or its window holds fewer than
    ``min_count`` points or only collinear ones.
    """
    D = np.asarray(depth_mm, np.float32)
    H, W = D.shape
    rows = np.asarray(rows, np.intp).ravel()
    cols = np.asarray(cols, np.intp).ravel()
    N = len(rows)
    if N == 0:
        return np.full((0, 3), np.nan, np.float32), np.zeros(0, bool)
    a, b = max(0, rows.min() - k), min(H, rows.max() + k + 1)
    c, e = max(0, cols.min() - k), min(W, cols.max() + k + 1)
    Dc = D[a:b, c:e].astype(np.float64)
    w = (Dc > 0).astype(np.float64)
    vv, uu = np.mgrid[a:b, c:e]
    X = (uu - intr.cx) * Dc / intr.fx
    Y = (vv - intr.cy) * Dc / intr.fy
    ref = np.array([X[w > 0].mean(), Y[w > 0].mean(), Dc[w > 0].mean()]) if w.any() else np.zeros(3)
    comp = [(X - ref[0]) * w, (Y - ref[1]) * w, (Dc - ref[2]) * w]
    ks = (2 * k + 1, 2 * k + 1)

    def box(img):
        return cv2.boxFilter(img, cv2.CV_64F, ks, normalize=False, borderType=cv2.BORDER_CONSTANT)

    r, q = rows - a, cols - c
    n = box(w)[r, q]
    S1 = np.stack([box(comp[i])[r, q] for i in range(3)], axis=-1)
    S2 = np.empty((N, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            S2[:, i, j] = S2[:, j, i] = box(comp[i] * comp[j])[r, q]
    nn = np.maximum(n, 1.0)
    mean = S1 / nn[:, None]
    cov = S2 / nn[:, None, None] - mean[:, :, None] * mean[:, None, :]
    # exactness of the box sums: the window's depth range must be below the gate
    kern = np.ones(ks, np.uint8)
    Df = D[a:b, c:e]
    dmax = cv2.dilate(Df, kern, borderType=cv2.BORDER_CONSTANT, borderValue=0)[r, q]
    dmin = cv2.erode(np.where(Df > 0, Df, np.float32(1e9)), kern,
                     borderType=cv2.BORDER_CONSTANT, borderValue=1e9)[r, q]  # fmt: skip
    edge = (dmax - dmin >= gate_mm) & (D[rows, cols] > 0)
    out, ok = _from_cov(cov, n, D[rows, cols], rows, cols, intr, min_count)
    if edge.any():
        out[edge], ok[edge] = _gathered(D, rows[edge], cols[edge], intr, k, gate_mm, min_count)
    return out, ok


def _from_cov(cov, n, zc, rows, cols, intr, min_count):
    """Normals (N, 3) float32 and valid (N,) from window covariances (N, 3, 3) and counts (N,)."""
    normal, lo, mid, hi = _smallest_eigvec(cov)
    pt = np.stack([(cols - intr.cx) * zc / intr.fx, (rows - intr.cy) * zc / intr.fy, zc], -1)
    flip = np.einsum("ni,ni->n", normal, pt) > 0
    normal[flip] *= -1
    ok = (n >= min_count) & (zc > 0) & (mid > 1e-6 * np.maximum(hi, 1e-12)) & (mid - lo > 0)
    ok &= np.all(np.isfinite(normal), axis=1)
    out = np.full((len(n), 3), np.nan, np.float32)
    out[ok] = normal[ok]
    return out, ok


def _gathered(D, rows, cols, intr, k, gate_mm, min_count):
    """Exact windows by gathering (N, (2k+1)², 3) points, with the depth gate per centre."""
    H, W = D.shape
    d = np.arange(-k, k + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    rr = rows[:, None] + dr.ravel()[None]
    cc = cols[:, None] + dc.ravel()[None]
    inb = (rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)
    rr, cc = np.clip(rr, 0, H - 1), np.clip(cc, 0, W - 1)
    z = D[rr, cc].astype(np.float64)
    zc = D[rows, cols].astype(np.float64)
    w = inb & (z > 0) & (np.abs(z - zc[:, None]) < gate_mm) & (zc[:, None] > 0)
    x = (cc - intr.cx) * z / intr.fx - ((cols - intr.cx) * zc / intr.fx)[:, None]
    y = (rr - intr.cy) * z / intr.fy - ((rows - intr.cy) * zc / intr.fy)[:, None]
    P = np.stack([x, y, z - zc[:, None]], axis=-1) * w[..., None]
    n = w.sum(axis=1).astype(np.float64)
    nn = np.maximum(n, 1.0)
    mean = P.sum(axis=1) / nn[:, None]
    cov = np.einsum("nmi,nmj->nij", P, P) / nn[:, None, None] - mean[:, :, None] * mean[:, None, :]
    return _from_cov(cov, n, zc, rows, cols, intr, min_count)


def _smallest_eigvec(A):
    """Eigenvector of the smallest eigenvalue of symmetric (N, 3, 3) matrices, and the three
    eigenvalues (ascending), in closed form (trigonometric solution of the characteristic cubic;
    the vector is the largest cross product of two rows of A − λI)."""
    a00, a11, a22 = A[:, 0, 0], A[:, 1, 1], A[:, 2, 2]
    a01, a02, a12 = A[:, 0, 1], A[:, 0, 2], A[:, 1, 2]
    q = (a00 + a11 + a22) / 3
    p1 = a01**2 + a02**2 + a12**2
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2 * p1
    p = np.sqrt(np.maximum(p2, 0.0) / 6)
    ps = np.where(p > 0, p, 1.0)
    b00, b11, b22 = (a00 - q) / ps, (a11 - q) / ps, (a22 - q) / ps
    b01, b02, b12 = a01 / ps, a02 / ps, a12 / ps
    det = (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    phi = np.arccos(np.clip(det / 2, -1.0, 1.0)) / 3
    hi = q + 2 * p * np.cos(phi)
    lo = q + 2 * p * np.cos(phi + 2 * np.pi / 3)
    mid = 3 * q - hi - lo
    M = A - lo[:, None, None] * np.eye(3)
    c = np.stack(
        [np.cross(M[:, 0], M[:, 1]), np.cross(M[:, 0], M[:, 2]), np.cross(M[:, 1], M[:, 2])], 1
    )
    norms = np.linalg.norm(c, axis=-1)
    best = np.argmax(norms, axis=1)
    idx = np.arange(len(A))
    v = c[idx, best] / np.where(norms[idx, best] > 0, norms[idx, best], np.nan)[:, None]
    return v, lo, mid, hi
