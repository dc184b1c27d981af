"""Where in a depth frame a hand may be: the geodesic extremities of the scene's surfaces.

A hand at the end of an arm is an extremity of the body's surface: the point farthest from the
rest of the body when distances are measured along the surface (geodesically), as Plagemann et
al. (2010, "Real-time identification and localization of body parts from depth images", ICRA)
find heads, hands and feet as accumulative geodesic extrema (AGEX). Here, depth-only:

1. the table plane removed (``segment.plane``) and, of the rest, only the workspace kept: up
   to ``max_height_mm`` above the table, within ``table_margin_mm`` of its extent and
   ``max_from_table_mm`` of its middle (the
   table: of the ``planes`` largest planes the first of at most ``max_table_m2``, since the
   largest may be a wall or the floor; without one: within ``no_table_depth_mm`` behind the
   nearest surface, as when nothing of hand size lies above the plane taken for the table),
   the depth image reduced to at most ``work_width`` pixels across;
2. the surfaces cut at depth discontinuities (a neighbour farther than ``jump_mm``, or
   ``jump_share`` of the depth, away), so a hand held in front of the torso is its own surface;
3. on each surface of hand size or more, the AGEX points: from the surface's centroid, the
   pixel of largest geodesic distance, then the largest distance to all points found so far,
   ``extrema`` times;
4. each extremity's candidate palm centre: the centroid of the surface points within
   ``palm_from_tip_mm`` (geodesic) of it, i.e. the fingers' and palm's points of a hand
   whose tip that is; an extremity whose surface that close covers more than
   ``max_tip_area_mm2`` is no protrusion (the corner of a wall, a shoulder) and is dropped: a
   hand seen whole covers about 10 000–20 000 mm², a disc of that radius 53 000.

A recording adds a cue a single frame lacks: the hand doing the task moves, the head and torso
much less, the table and walls not at all. :func:`motion_map` is each pixel's depth change over
a few frames, :func:`motion_near` a candidate's share of it; the detector tries the moving
candidates first. :func:`motion_candidate` adds the place in the workspace where the frame moves
most, for a hand that is no geodesic extremity (held against the torso, its arm foreshortened).
Which candidate is the hand is then decided by the hand model's fit (``jaxhand.detect.search``).
Everything here is host NumPy/OpenCV; units mm, pixels of the full image.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from jaxhand.camera import Intrinsics, backproject
from jaxhand.segment.plane import remove_plane

__all__ = [
    "Candidate",
    "CandidateConfig",
    "geodesic_distance",
    "hand_candidates",
    "motion_candidate",
    "motion_map",
    "motion_near",
    "workspace_depth",
]


@dataclasses.dataclass(frozen=True)
class CandidateConfig:
    """How candidates are found (module doc); lengths in mm."""

    work_width: int = 160
    jump_mm: float = 25.0
    jump_share: float = 0.03
    min_area_mm2: float = 3000.0
    extrema: int = 5
    palm_from_tip_mm: float = 130.0
    min_tip_separation_mm: float = 60.0
    max_candidates: int = 12
    max_tip_area_mm2: float = 30000.0
    max_height_mm: float = 600.0
    table_margin_mm: float = 300.0
    max_from_table_mm: float = 1000.0
    no_table_depth_mm: float = 700.0
    planes: int = 3
    max_table_m2: float = 2.5


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One possible hand: ``tip`` and ``palm`` (3,) mm in the camera frame, the ``surface`` it
    lies on (label), and ``geodesic_mm``, the tip's geodesic distance from the surface's other
    extremities (larger: more protruding)."""

    tip: np.ndarray
    palm: np.ndarray
    surface: int
    geodesic_mm: float


_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))


def geodesic_distance(points: np.ndarray, mask: np.ndarray, sources) -> np.ndarray:
    """Geodesic distance (H, W) mm over the 8-connected pixel graph of ``mask`` from the
    nearest of ``sources`` (K, 2) (row, col), each edge weighted by the 3D distance of its
    pixels' ``points`` (H, W, 3); inf off the mask or where unreachable (Dijkstra, scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    H, W = mask.shape
    index = np.full((H, W), -1)
    index[mask] = np.arange(int(mask.sum()))
    i, j, w = [], [], []
    for dr, dc in _NEIGHBOURS:  # pixel (r, c) to (r + dr, c + dc)
        a = (slice(0, H - dr), slice(max(0, -dc), W - max(0, dc)))
        b = (slice(dr, H), slice(max(0, dc), W - max(0, -dc)))
        ok = mask[a] & mask[b]
        i.append(index[a][ok])
        j.append(index[b][ok])
        w.append(np.linalg.norm(points[a][ok] - points[b][ok], axis=-1) + 1e-6)
    n = int(mask.sum())
    graph = coo_matrix((np.concatenate(w), (np.concatenate(i), np.concatenate(j))), (n, n))
    src = [index[r, c] for r, c in np.asarray(sources, int).reshape(-1, 2)]
    d = dijkstra(graph.tocsr(), directed=False, indices=src, min_only=True)
    out = np.full((H, W), np.inf)
    out[mask] = d
    return out


def _surfaces(depth: np.ndarray, cfg: CandidateConfig) -> tuple[int, np.ndarray]:
    """Labels of the surfaces of ``depth`` cut at its depth discontinuities."""
    valid = depth > 0
    jump = np.zeros(depth.shape, bool)
    for dr, dc in ((0, 1), (1, 0)):
        a = depth[: depth.shape[0] - dr, : depth.shape[1] - dc]
        b = depth[dr:, dc:]
        thr = np.maximum(cfg.jump_mm, cfg.jump_share * np.maximum(a, b))
        j = (np.abs(a - b) > thr) & (a > 0) & (b > 0)
        jump[: depth.shape[0] - dr, : depth.shape[1] - dc] |= j & (a > b)  # the far side
        jump[dr:, dc:] |= j & (b > a)
    fg = (valid & ~jump).astype(np.uint8)
    return cv2.connectedComponents(fg, connectivity=4)


def _workspace(depth, fit, intr: Intrinsics, cfg: CandidateConfig) -> np.ndarray:
    """Pixels (H, W) bool in the workspace above the table (module doc, step 1)."""
    rows, cols = np.nonzero(depth > 0)
    keep = np.zeros(depth.shape, bool)
    if not len(rows):
        return keep
    z = depth[rows, cols].astype(float)
    pts = np.stack([(cols - intr.cx) * z / intr.fx, (rows - intr.cy) * z / intr.fy, z], -1)
    if fit is None:
        near = np.quantile(z, 0.02)
        keep[rows, cols] = z < near + cfg.no_table_depth_mm
        return keep
    n = fit.plane.normal
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    uv = np.stack([pts @ e1, pts @ e2], -1)
    table = fit.mask[rows, cols]
    lo = np.quantile(uv[table], 0.01, axis=0) - cfg.table_margin_mm
    hi = np.quantile(uv[table], 0.99, axis=0) + cfg.table_margin_mm
    h = fit.plane.distance(pts)
    inside = np.all((uv >= lo) & (uv <= hi), axis=1) & (h > 0) & (h < cfg.max_height_mm)
    inside &= np.linalg.norm(pts - np.median(pts[table], axis=0), axis=1) < cfg.max_from_table_mm
    keep[rows, cols] = inside
    return keep


def workspace_depth(depth_mm, intr: Intrinsics, cfg: CandidateConfig | None = None,
                    rng: np.random.Generator | None = None) -> np.ndarray:  # fmt: skip
    """``depth_mm`` (H, W) with only the workspace above the table kept (module doc, step 1).
    The largest plane in view may be a wall or the floor, so of the ``planes`` largest the table
    is the first whose area (surface facing the camera) is at most ``max_table_m2``; every
    plane's own pixels go."""
    cfg = CandidateConfig() if cfg is None else cfg
    rng = np.random.default_rng(0) if rng is None else rng
    depth = rest = np.asarray(depth_mm, np.float32)
    table = None
    for _ in range(cfg.planes):
        fit = remove_plane(rest, intr, rng=rng)
        if fit.plane is None:
            break
        if table is None and fit.area_mm2 <= cfg.max_table_m2 * 1e6:
            table = fit
        rest = np.where(fit.mask, 0.0, rest).astype(np.float32)
    keep = _workspace(depth, table, intr, cfg)
    out = np.where(keep & (rest > 0), depth, 0.0).astype(np.float32)
    if table is not None and not _holds_a_hand(out, intr, cfg):
        # the plane taken for the table is not one (a wall behind the subject): nothing of
        # hand size lies above it, so the workspace is the nearest surfaces' instead
        keep = _workspace(depth, None, intr, cfg)
        out = np.where(keep, depth, 0.0).astype(np.float32)
    return out


def _holds_a_hand(depth, intr: Intrinsics, cfg: CandidateConfig) -> bool:
    """Whether ``depth`` (H, W) mm holds at least ``min_area_mm2`` of surface."""
    z = depth[depth > 0].astype(float)
    return float(np.sum(z * z) / (intr.fx * intr.fy)) >= cfg.min_area_mm2


def hand_candidates(depth_mm: np.ndarray, intr: Intrinsics, cfg: CandidateConfig | None = None,
                    rng: np.random.Generator | None = None, *,
                    workspace: np.ndarray | None = None) -> list[Candidate]:  # fmt: skip
    """The candidate hands of a depth frame (H, W) mm, most protruding first (module doc);
    ``workspace`` its :func:`workspace_depth` when the caller has it already."""
    cfg = CandidateConfig() if cfg is None else cfg
    depth = workspace_depth(depth_mm, intr, cfg, rng) if workspace is None else workspace
    step = max(1, int(np.ceil(intr.width / cfg.work_width)))
    small = depth[step // 2 :: step, step // 2 :: step]
    cols = (np.arange(small.shape[1]) * step + step // 2).astype(float)
    rows = (np.arange(small.shape[0]) * step + step // 2).astype(float)
    uu, vv = np.meshgrid(cols, rows)
    pts = np.stack([(uu - intr.cx) * small / intr.fx, (vv - intr.cy) * small / intr.fy, small], -1)
    pixel_area = (small * step) ** 2 / (intr.fx * intr.fy)  # mm² of surface facing the camera
    n, labels = _surfaces(small, cfg)
    out: list[Candidate] = []
    for label in range(1, n):
        mask = labels == label
        if pixel_area[mask].sum() < cfg.min_area_mm2:
            continue
        r, c = np.nonzero(mask)
        centroid = pts[r, c].mean(axis=0)
        start = np.argmin(np.linalg.norm(pts[r, c] - centroid, axis=1))
        sources = [(r[start], c[start])]
        dist = geodesic_distance(pts, mask, np.array(sources))
        found = []
        for _ in range(cfg.extrema):
            d = np.where(np.isfinite(dist) & mask, dist, -1.0)
            k = np.unravel_index(np.argmax(d), d.shape)
            if d[k] <= 0:
                break
            tip = pts[k]
            if all(np.linalg.norm(tip - f[0]) >= cfg.min_tip_separation_mm for f in found):
                found.append((tip, k, float(d[k])))
            dist = np.minimum(dist, geodesic_distance(pts, mask, np.array([k])))
        for tip, k, g in found:
            near = geodesic_distance(pts, mask, np.array([k]))
            sel = mask & (near < cfg.palm_from_tip_mm)
            if pixel_area[sel].sum() > cfg.max_tip_area_mm2:
                continue
            palm = pts[sel].mean(axis=0) if sel.any() else tip
            out.append(Candidate(tip=tip, palm=palm, surface=label, geodesic_mm=g))
    out.sort(key=lambda cand: -cand.geodesic_mm)
    return out[: cfg.max_candidates]


def motion_map(depths, clip_mm: float = 50.0, noise_mm: float = 8.0,
               noise_at_1m_mm: float = 12.0) -> np.ndarray:  # fmt: skip
    """(H, W) mm: each pixel's summed depth change between consecutive frames of ``depths``
    (a sequence of (H, W) mm). A step counts only where both frames have depth, it exceeds the
    sensor's noise (``noise_mm`` or ``noise_at_1m_mm`` × (z / 1 m)², whichever is larger:
    depth noise grows with z²) and its pixel lies in a moving patch, not alone (an opening by
    3 × 3 removes a noisy sensor's speckle); it counts at most ``clip_mm`` (a pixel that
    changes from the hand to the wall counts once, not by metres)."""
    total = None
    prev = None
    for d in depths:
        d = np.asarray(d, np.float32)
        if prev is not None:
            both = (d > 0) & (prev > 0)
            dz = np.abs(d - prev)
            floor = np.maximum(noise_mm, noise_at_1m_mm * (np.maximum(d, prev) / 1000.0) ** 2)
            moved = (both & (dz > floor)).astype(np.uint8)
            moved = cv2.morphologyEx(moved, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
            step = np.where(moved, np.minimum(dz, clip_mm), 0.0)
            total = step if total is None else total + step
        prev = d
    if total is None:
        raise ValueError("motion_map needs at least two frames")
    return total


def motion_candidate(motion: np.ndarray, workspace: np.ndarray, intr: Intrinsics,
                     window_mm: float = 120.0,
                     palm_mm: float = 80.0) -> Candidate | None:  # fmt: skip
    """The candidate where the frame moves most: the peak of ``motion`` (H, W) summed over a
    window of hand size (``window_mm`` across at the depth there) among the pixels of
    ``workspace`` (H, W) mm, a frame's :func:`workspace_depth` (not the floor behind a moving
    hand), its palm the mean of the workspace's points within ``palm_mm`` of the peak's. A
    hand that is not a geodesic extremity of the body's surface (held against the torso, its
    arm pointing at the camera) is still where the frame moves. None when nothing moves
    there."""
    d = np.asarray(workspace, np.float32)
    valid = d > 0
    if not valid.any() or not np.any(motion[valid] > 0):
        return None
    z = float(np.median(d[valid & (motion > 0)]))
    k = max(3, int(round(window_mm * intr.fx / max(z, 1.0))) | 1)
    summed = cv2.boxFilter(np.where(valid, motion, 0.0).astype(np.float32), -1, (k, k),
                           normalize=False)  # fmt: skip
    summed[~valid] = -1.0
    r, c = np.unravel_index(np.argmax(summed), summed.shape)
    if summed[r, c] <= 0:
        return None
    p = backproject(c, r, d[r, c], intr)
    rows, cols = np.nonzero(valid)
    pts = backproject(cols, rows, d[rows, cols], intr)
    near = np.linalg.norm(pts - p, axis=1) < palm_mm
    palm = pts[near].mean(axis=0) if near.any() else p
    return Candidate(tip=p, palm=palm, surface=-1, geodesic_mm=0.0)


def motion_near(motion: np.ndarray, depth_mm: np.ndarray, point, intr: Intrinsics,
                radius_mm: float = 120.0) -> float:  # fmt: skip
    """Mean of ``motion`` (H, W) over the pixels of ``depth_mm`` within ``radius_mm`` of
    ``point`` (3,) mm (0 when none)."""
    from jaxhand.camera import project

    p = np.asarray(point, float)
    uv = project(p, intr)
    if not np.all(np.isfinite(uv)):
        return 0.0
    r_px = radius_mm * intr.fx / max(p[2], 1.0)
    u0, v0 = int(max(0, uv[0] - r_px)), int(max(0, uv[1] - r_px))
    h, w = np.shape(depth_mm)
    u1, v1 = int(min(w, uv[0] + r_px + 1)), int(min(h, uv[1] + r_px + 1))
    if u1 <= u0 or v1 <= v0:
        return 0.0
    d = np.asarray(depth_mm, np.float32)[v0:v1, u0:u1]
    vv, uu = np.mgrid[v0:v1, u0:u1]
    pts = np.stack([(uu - intr.cx) * d / intr.fx, (vv - intr.cy) * d / intr.fy, d], -1)
    sel = (d > 0) & (np.linalg.norm(pts - p, axis=-1) < radius_mm)
    return float(motion[v0:v1, u0:u1][sel].mean()) if sel.any() else 0.0
