"""Constructed depth scenes for the segmentation tests (plain NumPy ray casting), and checks of
the ray caster itself. Other ``test_segment_*`` modules import the scene builders from here."""

from __future__ import annotations

import numpy as np
import pytest

from jaxhand.camera import KINECT_V1, Intrinsics, backproject


def rays(intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) pixel rays with z = 1, so the ray parameter is the depth."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    return backproject(u, v, np.ones(u.shape), intr)


def hit_plane(R, normal, point, *, centre=None, axes=None, half=None) -> np.ndarray:
    """Depth (H, W) of the plane through ``point`` with ``normal`` (inf on a miss); optionally
    bounded to the rectangle centre ± half[k] along the in-plane unit ``axes[k]``."""
    n = np.asarray(normal, float)
    den = R @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (np.asarray(point, float) @ n) / den
    t = np.where((t > 0) & np.isfinite(t), t, np.inf)
    if centre is not None:
        X = R * t[..., None] - np.asarray(centre, float)
        for ax, h in zip(axes, half, strict=True):
            t = np.where(np.abs(np.nan_to_num(X @ np.asarray(ax, float))) <= h, t, np.inf)
    return t


def hit_capsule(R, a, b, r) -> np.ndarray:
    """Depth (H, W) of the capsule (cylinder a–b of radius r with hemispherical caps)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    L = np.linalg.norm(b - a)
    v = (b - a) / L
    # cylinder: |(tR − a) × v|² = r²
    Rp = R - (R @ v)[..., None] * v
    ap = a - (a @ v) * v
    A = np.sum(Rp * Rp, -1)
    B = -2 * (Rp @ ap)
    C = ap @ ap - r * r
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    s = (R * t[..., None] - a) @ v
    t = np.where((disc >= 0) & (s >= 0) & (s <= L) & (t > 0), t, np.inf)
    for c in (a, b):
        t = np.minimum(t, hit_sphere(R, c, r))
    return t


def hit_sphere(R, c, r) -> np.ndarray:
    c = np.asarray(c, float)
    A = np.sum(R * R, -1)
    B = -2 * (R @ c)
    C = c @ c - r * r
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def hit_ellipsoid(R, c, rot, axes) -> np.ndarray:
    """Depth of the ellipsoid centred at c with semi-axes ``axes`` along the columns of ``rot``."""
    Q = rot @ np.diag(1.0 / np.asarray(axes, float) ** 2) @ rot.T
    c = np.asarray(c, float)
    A = np.einsum("...i,ij,...j->...", R, Q, R)
    B = -2 * (R @ Q @ c)
    C = c @ Q @ c - 1
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def compose(*depths) -> tuple[np.ndarray, np.ndarray]:
    """Nearest surface: depth (H, W) float32 mm (0 = miss) and label (H, W) (index, −1 = miss)."""
    D = np.stack(depths)
    lab = np.argmin(D, axis=0)
    d = np.min(D, axis=0)
    lab = np.where(np.isfinite(d), lab, -1)
    return np.where(np.isfinite(d), d, 0.0).astype(np.float32), lab


def arm_scene(
    intr: Intrinsics = KINECT_V1,
    *,
    distance: float = 1200.0,
    elbow_deg: float = 90.0,
    lower_len: float = 250.0,
    upper_len: float = 315.0,
    lower_r: float = 35.0,
    upper_r: float = 45.0,
    tilt_deg: float = 20.0,
):
    """Upper and lower arm capsules with an elbow at ``distance`` mm in front of the camera; the
    forearm points up-left, the upper arm down-right, both tilted ``tilt_deg`` out of the image
    plane. Returns a dict with ``shoulder``, ``elbow``, ``wrist``, unit ``lower_dir``, ``upper_dir``
    and the capsules' depths ``lower``, ``upper`` (H, W)."""
    e = np.array([40.0, 60.0, distance])
    tl = np.deg2rad(tilt_deg)
    lower = np.array([-np.cos(tl) * 0.6, -np.cos(tl) * 0.8, -np.sin(tl)])
    # upper arm: bent by the elbow angle within the plane of the forearm and an image-plane
    # direction perpendicular to it
    perp = np.cross(lower, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    ang = np.pi - np.deg2rad(elbow_deg)  # angle between lower_dir and upper_dir
    upper = lower * np.cos(ang) + perp * np.sin(ang)
    R = rays(intr)
    wrist = e + lower_len * lower
    shoulder = e + upper_len * upper
    return {
        "elbow": e,
        "wrist": wrist,
        "shoulder": shoulder,
        "lower_dir": lower,
        "upper_dir": upper,
        "lower": hit_capsule(R, e, wrist, lower_r),
        "upper": hit_capsule(R, e, shoulder, upper_r),
        "rays": R,
    }


SKIN_CBCR = np.array([-25.0, 30.0])
SKIN_COV = np.array([[12.0, -4.0], [-4.0, 9.0]])


def skin_rgb(mask_shape, rng, mean=SKIN_CBCR, cov=SKIN_COV, luma=(90.0, 170.0)) -> np.ndarray:
    """uint8 RGB pixels whose (Cb, Cr) = (B − Y, R − Y) follow N(mean, cov), luma uniform."""
    c = rng.multivariate_normal(mean, cov, size=mask_shape)
    y = rng.uniform(*luma, size=mask_shape)
    B = c[..., 0] + y
    R = c[..., 1] + y
    G = (y - 0.299 * R - 0.114 * B) / 0.587
    return np.clip(np.rint(np.stack([R, G, B], -1)), 0, 255).astype(np.uint8)


def seated_scene(
    intr: Intrinsics = KINECT_V1, *, distance: float = 1300.0, seed: int = 0, palm_height=None
):
    """A table seen from above (skin-coloured wood), an arm resting on it with the elbow bent,
    the hand (a flat ellipsoid) raised just above the table, a face behind. Returns a dict:
    ``depth`` (H, W) float32 mm (1 mm steps), ``color`` uint8 RGB, ``hand`` mask (pixels of
    hand points distal of the wrist), ``arm`` (3, 3) shoulder/elbow/wrist, ``palm`` (3,)."""
    rng = np.random.default_rng(seed)
    R = rays(intr)
    tilt = np.deg2rad(40.0)
    up = np.array([0.0, -np.cos(tilt), -np.sin(tilt)])  # table normal, towards the camera
    fwd = np.array([0.0, -np.sin(tilt), np.cos(tilt)])  # along the table, away from the camera
    right = np.array([1.0, 0.0, 0.0])
    p0 = np.array([0.0, 120.0, distance])
    table = hit_plane(R, up, p0, centre=p0, axes=[right, fwd], half=[600.0, 500.0])
    lift = 60.0  # forearm axis height above the table
    wrist = p0 + lift * up - 180.0 * fwd + 20.0 * right
    elbow = wrist + 250.0 * fwd - 60.0 * right
    shoulder = elbow + 315.0 * (0.6 * up + 0.8 * right)
    lower = hit_capsule(R, elbow, wrist, 35.0)
    upper = hit_capsule(R, elbow, shoulder, 45.0)
    v = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    palm = wrist + 45.0 * v + 10.0 * up
    if palm_height is not None:  # the palm's centre this high above the table (mm)
        palm = palm + (palm_height - (palm - p0) @ up) * up
    rot = np.stack([v, np.cross(up, v), up], axis=1)
    hand = hit_ellipsoid(R, palm, rot, [75.0, 45.0, 16.0])
    face = hit_sphere(R, shoulder + 300.0 * fwd + 150 * up - 200 * right, 100.0)
    depth, lab = compose(table, lower, upper, hand, face)
    depth = np.round(depth).astype(np.float32)
    depth[depth > 4000] = 0
    color = np.zeros(depth.shape + (3,), np.uint8)
    skinlike = (lab >= 0) & (lab != 0)
    color[skinlike] = skin_rgb(int(skinlike.sum()), rng)
    wood = lab == 0
    color[wood] = skin_rgb(int(wood.sum()), rng, luma=(120.0, 160.0))  # skin-like table
    color[lab < 0] = (30, 60, 200)
    P = R * depth[..., None]
    distal = ((P - wrist) @ v > 0) & (np.linalg.norm(P - wrist, axis=-1) < 230.0)
    hand_mask = (depth > 0) & np.isin(lab, [1, 3]) & distal
    return {
        "depth": depth,
        "color": color,
        "label": lab,
        "hand": hand_mask,
        "arm": np.stack([shoulder, elbow, wrist]),
        "palm": palm,
    }


# ----------------------------------------------------------------------------- ray-caster checks


def test_plane_depth_is_analytic():
    R = rays(KINECT_V1)
    t = hit_plane(R, [0, 0, 1], [0, 0, 1500.0])
    assert np.allclose(t, 1500.0)


@pytest.mark.parametrize("r", [20.0, 60.0])
def test_sphere_points_lie_on_sphere(r):
    R = rays(KINECT_V1)
    c = np.array([30.0, -20.0, 900.0])
    t = hit_sphere(R, c, r)
    P = R[np.isfinite(t)] * t[np.isfinite(t)][:, None]
    assert len(P) > 50
    assert np.allclose(np.linalg.norm(P - c, axis=1), r, atol=1e-6)


def test_capsule_points_lie_at_radius():
    R = rays(KINECT_V1)
    a, b = np.array([-100.0, 0, 1000]), np.array([100.0, 50, 1100])
    t = hit_capsule(R, a, b, 30.0)
    P = R[np.isfinite(t)] * t[np.isfinite(t)][:, None]
    v = (b - a) / np.linalg.norm(b - a)
    s = np.clip((P - a) @ v, 0, np.linalg.norm(b - a))
    d = np.linalg.norm(P - a - s[:, None] * v, axis=1)
    assert np.allclose(d, 30.0, atol=1e-6)
