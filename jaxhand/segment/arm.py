"""Arm fit: two connected cylinders by RANSAC on normal-shifted points (§2.3.2, Fig. 2.4).

Each arm point is moved inwards along its normal by the cylinder radius, x' = x − r n, so that
the points of a cylinder fall on its axis. A hypothesis comes from three shifted points with
their normals: two of them lie on one axis l₁ when the line through them is perpendicular to
both normals (the thesis's "normals pointing the same way", made precise: a cylinder's normals
are perpendicular to its axis); the elbow e is where l₁ meets the plane through the third point
whose normal is the third normal (that plane holds the second axis); the axis nearer the hand
point h is the lower arm. When all three are on one line the arm is straight and
e = h − (L_L + palm offset) v. The cylinders run L_L and L_U from e; a point is an inlier when
its shifted point is within T = 1.5 cm of either axis segment. Hypotheses are drawn and scored
in vectorised batches (Algorithm 1, stopped once the inlier share passes ``stop_share``); the
winner is refined by line fits to its inliers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["ArmFit", "ArmModel", "fit_arm", "segment_distance"]


@dataclasses.dataclass(frozen=True)
class ArmModel:
    """Fixed arm cylinders, mm, adult defaults. Lengths, joint centre to joint centre: upper arm
    0.186 H and forearm 0.146 H of stature H (Winter 2009, "Biomechanics and Motor Control of
    Human Movement", Table 4.1) at H ≈ 1.70 m (mean of men and women): 315 and 250 mm. Radii
    from ANSUR II circumferences (Gordon et al. 2014), mean of men and women: forearm ≈ 215 mm
    around midway between its flexed maximum (≈ 275) and the wrist (≈ 165), radius ≈ 35 mm;
    upper arm ≈ 290 mm, radius ≈ 45 mm. ``palm_offset_mm``: wrist to palm centre (the hand
    point), half the default palm length of :class:`jaxhand.hand.HandShape`."""

    lower_length_mm: float = 250.0
    upper_length_mm: float = 315.0
    lower_radius_mm: float = 35.0
    upper_radius_mm: float = 45.0
    palm_offset_mm: float = 41.0
    inlier_mm: float = 15.0


@dataclasses.dataclass(frozen=True)
class ArmFit:
    """Arm fit result, camera frame mm: ``shoulder`` (NaN when the upper arm was not seen),
    ``elbow``, ``wrist`` (3,), unit axis
    directions ``lower_dir`` (elbow → wrist) and ``upper_dir`` (elbow → shoulder), inlier masks
    over the input points, ``share`` of inliers, ``straight`` (no bend seen), ``ok``."""

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    lower_dir: np.ndarray
    upper_dir: np.ndarray
    lower_inliers: np.ndarray
    upper_inliers: np.ndarray
    share: float
    straight: bool
    ok: bool

    @property
    def points(self) -> np.ndarray:
        """(3, 3) shoulder, elbow, wrist (the ``arm`` of a HandObservation)."""
        return np.stack([self.shoulder, self.elbow, self.wrist])

    @property
    def elbow_flexion(self) -> float:
        """Elbow flexion, rad: π minus the angle between the two axes at the elbow."""
        c = float(np.clip(self.lower_dir @ self.upper_dir, -1.0, 1.0))
        return float(np.pi - np.arccos(c))

    @classmethod
    def failed(cls, n: int) -> ArmFit:
        nan = np.full(3, np.nan)
        z = np.zeros(n, bool)
        return cls(nan, nan, nan, nan, nan, z, z, 0.0, False, False)


def segment_distance(p, a, v, length) -> np.ndarray:
    """Distance (…) of points p (…, 3) to the segments a + t v, t ∈ [0, length] (v unit)."""
    d = p - a
    t = np.clip(np.sum(d * v, axis=-1), 0.0, length)
    return np.linalg.norm(d - t[..., None] * v, axis=-1)


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0), n[..., 0]


def _hypotheses(Xs, Ns, h, m: ArmModel, max_perp: float, min_sep: float, shoulder=None):
    """Minimal solver, vectorised over B triples: shifted points Xs (B, 3, 3), normals Ns.

    Returns elbow (B, 3), lower and upper directions (B, 3), straight (B,) and valid (B,).
    """
    pairs = np.array([[0, 1], [1, 2], [0, 2]])
    third = np.array([2, 0, 1])
    d, L = _unit(Xs[:, pairs[:, 1]] - Xs[:, pairs[:, 0]])  # (B, 3 pairs, 3)
    perp = np.maximum(
        np.abs(np.sum(Ns[:, pairs[:, 0]] * d, -1)), np.abs(np.sum(Ns[:, pairs[:, 1]] * d, -1))
    )
    perp = np.where(L > min_sep, perp, np.inf)
    best = np.argmin(perp, axis=1)
    B = len(Xs)
    idx = np.arange(B)
    valid = perp[idx, best] < max_perp
    i, k = pairs[best, 0], third[best]
    xi, xk, nk, d1 = Xs[idx, i], Xs[idx, k], Ns[idx, k], d[idx, best]
    # distance of the third point from line l1
    rel = xk - xi
    off = np.linalg.norm(rel - np.sum(rel * d1, -1, keepdims=True) * d1, axis=-1)
    straight = off < m.inlier_mm
    # elbow: l1 ∩ plane through xk with normal nk
    den = np.sum(nk * d1, -1)
    t = np.sum(nk * rel, -1) / np.where(np.abs(den) > 1e-6, den, 1.0)
    e_bent = xi + t[:, None] * d1
    d2, L2 = _unit(xk - e_bent)
    valid &= straight | ((np.abs(den) > 0.1) & (L2 > min_sep))
    # which axis is the lower arm: the one nearer the hand point
    dist1 = np.linalg.norm(np.cross(h - xi, d1), axis=-1)
    dist2 = np.linalg.norm(np.cross(h - e_bent, d2), axis=-1)
    l1_lower = dist1 <= dist2
    mid_pair = 0.5 * (xi + Xs[idx, pairs[best, 1]])
    s1 = np.where(np.sum(d1 * (h - e_bent), -1) >= 0, 1.0, -1.0)[:, None]
    s2 = np.where(np.sum(d2 * (h - e_bent), -1) >= 0, 1.0, -1.0)[:, None]
    sp = np.where(np.sum(d1 * (mid_pair - e_bent), -1) >= 0, 1.0, -1.0)[:, None]
    lower = np.where(l1_lower[:, None], s1 * d1, s2 * d2)
    upper = np.where(l1_lower[:, None], d2, sp * d1)
    # straight arm: along l1 towards h
    vs = np.where(np.sum(d1 * (h - xi), -1) >= 0, 1.0, -1.0)[:, None] * d1
    if shoulder is None:
        h_on = xi + np.sum((h - xi) * vs, -1, keepdims=True) * vs  # h projected onto l1
        e_str = h_on - (m.lower_length_mm + m.palm_offset_mm) * vs
    else:
        s_on = xi + np.sum((shoulder - xi) * vs, -1, keepdims=True) * vs
        e_str = s_on + m.upper_length_mm * vs
    elbow = np.where(straight[:, None], e_str, e_bent)
    lower = np.where(straight[:, None], vs, lower)
    upper = np.where(straight[:, None], -vs, upper)
    return elbow, lower, upper, straight, valid


def _score(XL, XU, e, vl, vu, m: ArmModel):
    """Inlier counts (B,) of hypotheses (elbow e, directions vl, vu (B, 3)) on shifted points
    XL, XU (M, 3); squared segment distances from matrix products (float32)."""
    T2 = np.float32(m.inlier_mm**2)
    inl = None
    for P, v, L in ((XL, vl, m.lower_length_mm), (XU, vu, m.upper_length_mm)):
        P = P.astype(np.float32)
        a, v = e.astype(np.float32), v.astype(np.float32)
        s = P @ v.T - np.sum(a * v, -1)  # (M, B): (p − a) · v
        d2 = np.sum(P * P, -1)[:, None] - 2 * (P @ a.T) + np.sum(a * a, -1)  # |p − a|²
        t = np.clip(s, 0.0, np.float32(L))
        hit = d2 - 2 * t * s + t * t < T2
        inl = hit if inl is None else inl | hit
    return inl.sum(axis=0)


def _line_fit(P):
    c = P.mean(0)
    _, _, vt = np.linalg.svd(P - c, full_matrices=False)
    return c, vt[0]


def _closest_points(c1, v1, c2, v2):
    """Closest points of two lines c + t v; None when (nearly) parallel."""
    w = c1 - c2
    a, b, c = v1 @ v1, v1 @ v2, v2 @ v2
    den = a * c - b * b
    if den < 1e-3:
        return None
    s = (b * (v2 @ w) - c * (v1 @ w)) / den
    t = (a * (v2 @ w) - b * (v1 @ w)) / den
    return c1 + s * v1, c2 + t * v2


def fit_arm(
    points,
    normals,
    hand_point,
    *,
    model: ArmModel = ArmModel(),  # noqa: B008 - frozen dataclass
    batch: int = 256,
    max_batches: int = 2,
    score_points: int = 800,
    stop_share: float = 0.9,
    max_perp_deg: float = 15.0,
    min_sep_mm: float = 30.0,
    wrist_window_mm: tuple[float, float, float] = (-10.0, 90.0, 50.0),
    min_points: int = 50,
    min_share: float = 0.15,
    shoulder=None,
    previous: ArmFit | None = None,
    rng: np.random.Generator | None = None,
) -> ArmFit:
    """Fit the two-cylinder arm to points (N, 3) mm with normals (N, 3) (§2.3.2).

    ``hand_point`` (3,) mm orients the arm (the lower arm is the axis nearer it) and places the
    elbow of a straight arm. ``wrist_window_mm`` = (lo, hi, lateral): a hypothesis is refused
    unless the hand point lies between lo and hi mm past its wrist along the lower arm and
    within ``lateral`` mm of the lower arm's axis (the palm centre is ``palm_offset_mm`` past
    the wrist), so that the hand itself is not taken for the forearm. Returns
    :meth:`ArmFit.failed` (``ok`` False) with fewer than ``min_points`` points, no acceptable
    hypothesis, or fewer than ``min_points`` lower-arm inliers or ``min_share`` inliers.
    ``shoulder`` (3,) mm, when known (the last fit that saw the elbow bent), places the elbow
    of a straight arm instead: L_U from the shoulder along the arm. ``previous`` (the last
    frame's fit) is scored with the first batch of hypotheses, and then one batch is enough.
    """
    X = np.asarray(points, np.float64)
    Nn = np.asarray(normals, np.float64)
    h = np.asarray(hand_point, np.float64)
    if shoulder is not None:
        shoulder = np.asarray(shoulder, np.float64)
        shoulder = shoulder if np.all(np.isfinite(shoulder)) else None
    N = len(X)
    keep = np.all(np.isfinite(X), 1) & np.all(np.isfinite(Nn), 1)
    if N < min_points or keep.sum() < min_points or not np.all(np.isfinite(h)):
        return ArmFit.failed(N)
    rng = np.random.default_rng() if rng is None else rng
    ids = np.nonzero(keep)[0]
    r_mean = 0.5 * (model.lower_radius_mm + model.upper_radius_mm)
    XL_all = X - model.lower_radius_mm * Nn
    XU_all = X - model.upper_radius_mm * Nn
    Xm = X - r_mean * Nn
    sub = ids if len(ids) <= score_points else rng.choice(ids, score_points, replace=False)
    XL, XU = XL_all[sub], XU_all[sub]
    max_perp = np.sin(np.deg2rad(max_perp_deg))
    best_score, best = -1, None
    if previous is not None and previous.ok:
        max_batches = 1  # the last frame's fit is a strong candidate: one batch around it
    for b in range(max_batches):
        tri = ids[rng.integers(0, len(ids), size=(batch, 3))]
        e, vl, vu, straight, valid = _hypotheses(
            Xm[tri], Nn[tri], h, model, max_perp, min_sep_mm, shoulder
        )
        if b == 0 and previous is not None and previous.ok:  # last frame's fit competes too
            e = np.vstack([e, previous.elbow])
            vl = np.vstack([vl, previous.lower_dir])
            vu = np.vstack([vu, previous.upper_dir])
            straight = np.append(straight, previous.straight)
            valid = np.append(valid, True)
        win = _in_window(e, vl, h, model, wrist_window_mm)
        # a straight arm placed from the shoulder does not depend on the hand point
        valid &= win | (straight & (shoulder is not None))
        if not valid.any():
            continue
        e, vl, vu, straight = e[valid], vl[valid], vu[valid], straight[valid]
        score = _score(XL, XU, e, vl, vu, model)
        j = int(np.argmax(score))
        if score[j] > best_score:
            best_score, best = int(score[j]), (e[j], vl[j], vu[j], bool(straight[j]))
        if best_score >= stop_share * len(sub):
            break
    if best is None:
        return ArmFit.failed(N)
    e, vl, vu, straight = best
    for _ in range(3):
        new = _refine(XL_all, XU_all, keep, e, vl, vu, h, model, shoulder=shoulder)
        if (new[3] and shoulder is not None) or _in_window(
            new[0][None], new[1][None], h, model, wrist_window_mm
        )[0]:
            e, vl, vu, straight = new[:4]
        inl_l, inl_u = new[4:]
    inl_l, inl_u = _inliers(XL_all, XU_all, keep, e, vl, vu, model)
    share = float((inl_l | inl_u).sum()) / max(1, int(keep.sum()))
    if inl_l.sum() < min_points or share < min_share:
        return ArmFit.failed(N)
    # the shoulder is only known when the upper arm was seen
    seen_upper = inl_u.sum() >= min_points
    return ArmFit(
        shoulder=e + model.upper_length_mm * vu if seen_upper else np.full(3, np.nan),
        elbow=e,
        wrist=e + model.lower_length_mm * vl,
        lower_dir=vl,
        upper_dir=vu,
        lower_inliers=inl_l,
        upper_inliers=inl_u,
        share=share,
        straight=straight,
        ok=True,
    )


def _in_window(e, vl, h, m: ArmModel, window) -> np.ndarray:
    """(B,) whether the hand point h lies in the window past each hypothesis's wrist."""
    lo, hi, lat = window
    d = h - (e + m.lower_length_mm * vl)
    ax = np.sum(d * vl, -1)
    side = np.linalg.norm(d - ax[..., None] * vl, axis=-1)
    return (ax >= lo) & (ax <= hi) & (side <= lat)


def _inliers(XL, XU, keep, e, vl, vu, m: ArmModel):
    dl = segment_distance(XL, e, vl, m.lower_length_mm)
    du = segment_distance(XU, e, vu, m.upper_length_mm)
    return keep & (dl < m.inlier_mm) & (dl <= du), keep & (du < m.inlier_mm) & (du < dl)


def _refine(XL, XU, keep, e, vl, vu, h, m: ArmModel, min_inliers: int = 20, shoulder=None):
    """One refinement: line fits to each cylinder's inliers, elbow at their closest approach."""
    inl_l, inl_u = _inliers(XL, XU, keep, e, vl, vu, m)
    straight = True
    if inl_l.sum() >= min_inliers:
        cl, dirl = _line_fit(XL[inl_l])
        dirl = dirl if dirl @ vl >= 0 else -dirl
    else:
        return e, vl, vu, True, inl_l, inl_u
    e_new = None
    if inl_u.sum() >= min_inliers:
        cu, diru = _line_fit(XU[inl_u])
        diru = diru if diru @ vu >= 0 else -diru
        if abs(dirl @ diru) < np.cos(np.deg2rad(15.0)):
            cp = _closest_points(cl, dirl, cu, diru)
            if cp is not None:
                e_new = 0.5 * (cp[0] + cp[1])
                straight = False
                vu = diru
    if e_new is None:  # no bend seen: the lower arm ends at the hand point (thesis)
        if shoulder is None:
            hp = cl + ((h - cl) @ dirl) * dirl
            e_new = hp - (m.lower_length_mm + m.palm_offset_mm) * dirl
        else:
            e_new = cl + ((shoulder - cl) @ dirl) * dirl + m.upper_length_mm * dirl
        vu = -dirl
    return e_new, dirl, vu, straight, inl_l, inl_u
