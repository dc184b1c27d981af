"""The depth-only hand detector: a whole hand pose from one frame, no previous frame needed.

    depth frame ─► candidate hands (geodesic extremities, ``candidates``)
        ─► per candidate: the host segmentation around it (arm fit, hand pixels, observation)
        ─► palm frames (``palm``) × finger configurations (``library``) ─► the global search
           (``search``: all starts scored, the best few solved by Levenberg–Marquardt)
        ─► the candidate whose best pose explains its hand pixels best

A candidate's fit is judged on the host like a tracked frame's (``evaluate.model_distance``):
the share of its hand pixels the model leaves unexplained (farther than
``evaluate.OUTLIER_MM``) plus the share of the model's axis samples that fall off the hand's
silhouette (``coverage``), so that neither a small blob the hand covers easily nor a large
surface the hand sits in wins. Left and right are both tried unless the hand is given.
"""

from __future__ import annotations

import dataclasses

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import evaluate
from jaxhand import hand as H
from jaxhand.camera import Intrinsics, backproject, project
from jaxhand.detect.candidates import (
    Candidate,
    CandidateConfig,
    hand_candidates,
    motion_candidate,
    motion_near,
    workspace_depth,
)
from jaxhand.detect.library import LIBRARY, library_angles
from jaxhand.detect.palm import palm_axes, palm_frames
from jaxhand.detect.search import detection_objective, score_starts, search_poses
from jaxhand.refine.config import RefineConfig
from jaxhand.segment import Segmenter
from jaxhand.segment.config import SegmentConfig

__all__ = ["DetectConfig", "Detection", "detect", "detections", "fit_shares", "near_cost",
           "off_silhouette", "order_candidates"]  # fmt: skip


@dataclasses.dataclass(frozen=True)
class DetectConfig:
    """The detector's settings: candidate search, palm frames (``rolls`` about each axis,
    ``flexions_deg``), the finger configurations (``library`` names), how many starts are
    solved (``keep``) for how many LM ``steps``, the objective (``objective``: None is the
    tracker's refinement objective as ``search.detection_objective`` widens it), how many
    candidates are scored at their best start (``max_candidates``) and how many of those, the
    best, are solved (``solve_candidates``); with a motion map, only candidates moving at least
    ``moving_share`` as much as the most moving one; with ``motion_candidate`` (off by
    default: docs/results.md) the place where the frame moves most is tried too. Without a
    given shape, the best solved candidate is solved again with the default hand scaled by
    each of ``scales`` (hands differ by ±10 % in length) and the best-scoring size kept."""

    candidates: CandidateConfig = CandidateConfig()
    rolls: int = 8
    flexions_deg: tuple[float, ...] = (-30.0, 0.0, 30.0)
    library: tuple[str, ...] = tuple(LIBRARY)
    keep: int = 6
    steps: int = 20
    objective: RefineConfig | None = None
    max_candidates: int = 8
    solve_candidates: int = 3
    moving_share: float = 0.25
    depth_offset_mm: float = 10.0
    scales: tuple[float, ...] = (0.9, 1.1)
    motion_candidate: bool = False


@dataclasses.dataclass(frozen=True, eq=False)
class Detection:
    """A detected hand: ``pose`` (kinematic, ``shape``'s handedness), ``parts`` (16 poses),
    ``keypoints`` (21, 3) mm camera frame; ``score`` the unexplained share (module doc: lower
    is better, 0 … 2), ``outlier_share`` and ``off_silhouette`` its two halves, ``cost`` the
    objective; ``candidate`` the image hand it came from, ``hand_point`` the palm the
    segmentation used, ``n_points`` its hand pixels; ``shape`` the hand model fitted."""

    pose: H.KinematicPose
    parts: H.PartPoses
    keypoints: np.ndarray
    score: float
    outlier_share: float
    off_silhouette: float
    cost: float
    candidate: Candidate | None
    hand_point: np.ndarray
    n_points: int
    shape: H.HandShape

    @property
    def handedness(self) -> str:
        return self.shape.handedness


_keypoints = jax.jit(H.keypoints)
_forward = jax.jit(H.forward)


def _starts(seg, shape: H.HandShape, intr: Intrinsics, cfg: DetectConfig):
    """(wrists, rotations, angles) of every start on this segmentation (module doc)."""
    rows, cols = np.nonzero(seg.hand_mask)
    pts = backproject(cols, rows, seg.observation_depth[rows, cols], intr)
    arm = seg.arm
    wrist = arm.wrist if arm.ok and np.all(np.isfinite(arm.wrist)) else None
    forearm = arm.lower_dir if wrist is not None else None
    tip = None
    if wrist is not None and len(pts):
        tip = pts[np.argmax(np.linalg.norm(pts - wrist, axis=1))]
    axes = palm_axes(pts, wrist=wrist, forearm=forearm, tip=tip)
    axes = np.concatenate([axes, axes])[:2]  # always two: one compiled shape
    frames = palm_frames(axes, cfg.rolls, cfg.flexions_deg)
    centre = pts.mean(axis=0)
    centre = centre + cfg.depth_offset_mm * centre / np.linalg.norm(centre)
    lib = library_angles(cfg.library)
    n_f, n_l = len(frames), len(lib)
    R = np.repeat(frames, n_l, axis=0)
    A = np.tile(lib, (n_f, 1, 1)).astype(np.float32)
    # each start twice: its wrist at the arm fit's wrist, and its model's centroid on the hand
    # points' (an arm fit's wrist may sit in the palm or down the forearm)
    centred = centre - np.asarray(_centroid_offsets(jnp.asarray(R), jnp.asarray(A), shape))
    first = centred if wrist is None else np.repeat(wrist[None], len(R), axis=0)
    W = np.concatenate([first, centred]).astype(np.float32)  # always 2×: one compiled shape
    return W, np.concatenate([R, R]), np.concatenate([A, A])


@jax.jit
def _centroid_offsets(rotations, angles, shape: H.HandShape):
    """(S, 3) mm: each start's area-weighted centroid of its parts relative to its wrist (the
    palm π a b, each phalanx 2 r L: the area the parts show the camera)."""
    ax = shape.palm_axes
    w = jnp.concatenate([jnp.pi * ax[:1] * ax[1:2], 2.0 * shape.radii[1:] * shape.lengths[1:]])
    w = w / jnp.sum(w)

    def one(R, a):
        parts = H.forward(H.KinematicPose(jnp.zeros(3), R, a), shape)
        return jnp.sum(w[:, None] * parts.centre, axis=0)

    return jax.vmap(one)(rotations, angles)


def off_silhouette(parts, shape, region_mask, intr: Intrinsics) -> float:
    """The share (0 … 1) of the model's part-axis samples (7 along each part's long axis) that
    project off ``region_mask`` (H, W) bool dilated by two pixels, or out of the image: model
    put where the segmented hand is not."""
    c, R = np.asarray(parts.centre), np.asarray(parts.rotation)
    L = np.asarray(shape.lengths)
    t = np.linspace(-0.45, 0.45, 7)
    samples = c[:, None, :] + (t[None, :, None] * L[:, None, None]) * R[:, None, :, 0]
    uv = project(samples.reshape(-1, 3), intr)
    inside = np.isfinite(uv).all(axis=1)
    uv = np.where(inside[:, None], uv, -1.0)
    inside &= (uv[:, 0] >= 0) & (uv[:, 0] < intr.width) & (uv[:, 1] >= 0)
    inside &= uv[:, 1] < intr.height
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, intr.width - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, intr.height - 1)
    mask = cv2.dilate(np.asarray(region_mask, np.uint8), np.ones((5, 5), np.uint8)) > 0
    return float(1.0 - (inside & mask[v, u]).mean())


def fit_shares(parts, shape, points, region_mask, intr: Intrinsics) -> tuple[float, float]:
    """How well part poses ``parts`` of ``shape`` explain a segmented hand: (the share of its
    hand ``points`` (N, 3) mm farther than ``evaluate.OUTLIER_MM`` from the model (1 without
    points), :func:`off_silhouette`). Lower is better; their sum is the detector's ``score``
    and the tracker's ``fit_score`` (``jaxhand.recovery``)."""
    parts_np = H.PartPoses(np.asarray(parts.centre), np.asarray(parts.rotation))
    outlier = 1.0
    if len(points):
        dist = np.abs(evaluate.model_distance(points, parts_np, shape))
        outlier = float(np.mean(dist > evaluate.OUTLIER_MM))
    return outlier, off_silhouette(parts_np, shape, region_mask, intr)


def _quality(parts, shape, pts, seg, intr: Intrinsics) -> tuple[float, float]:
    return fit_shares(parts, shape, pts, seg.region_mask, intr)


class _Seg:
    """The pieces of a segmentation the detector reads."""

    def __init__(self, res, depth):
        self.hand_mask = res.hand_mask & (depth > 0)
        self.region_mask = res.region_mask | res.hand_mask
        self.arm = res.arm
        self.observation = res.observation
        self.observation_depth = depth
        self.hand_point = res.hand_point
        self.flags = res.flags


def near_cost(palm, near) -> float:
    """The prior towards where the hand was last seen, ``near`` ``(point, scale_mm)``: the
    distance (mm) of ``palm`` (3,) from ``point`` over ``scale_mm`` (a hand does not jump
    across the scene while lost). Added to a detection's score by the detector's stage 1 and
    by ``recovery.LossMonitor.cost``."""
    return float(np.linalg.norm(np.asarray(palm, float) - near[0]) / near[1])


def order_candidates(cands, moves=None, moving_share: float = 0.25, near=None) -> list:
    """The candidates to try, in order: with ``near`` ``(point, scale_mm)``, those whose palm
    lies within ``scale_mm`` of ``point`` (:func:`near_cost` ≤ 1), nearest first, whatever they
    move; then the others by how much they move (``moves`` (K,), each one's ``motion_near``),
    the most first, only those moving at least ``moving_share`` as much as the most moving of
    them (without ``moves``: all, in their order)."""
    close = []
    if near is not None:
        cost = np.array([near_cost(c.palm, near) for c in cands])
        close = [int(i) for i in np.argsort(cost, kind="stable") if cost[i] <= 1.0]
    rest = [i for i in range(len(cands)) if i not in close]
    if moves is not None and rest:
        m = np.asarray(moves, float)[rest]
        rest = [rest[j] for j in np.argsort(-m, kind="stable") if m[j] >= moving_share * m.max()]
    return [cands[i] for i in close + rest]


def detect(frame, intr: Intrinsics, **kwargs) -> Detection | None:
    """Detect the hand in ``frame`` (a ``jaxhand.io.Frame``; depth in mm) seen through
    ``intr``: the best of :func:`detections` (lowest ``score``), None when no candidate gives
    hand pixels. Keyword arguments as :func:`detections`."""
    found = detections(frame, intr, **kwargs)
    return min(found, key=lambda d: d.score) if found else None


def detections(
    frame,
    intr: Intrinsics,
    *,
    shape: H.HandShape | None = None,
    hand: str | None = None,
    limits: H.JointLimits | None = None,
    config: DetectConfig | None = None,
    segment: SegmentConfig | None = None,
    hand_point=None,
    motion: np.ndarray | None = None,
    near: tuple | None = None,
) -> list[Detection]:
    """The best pose at the most promising candidate hands of ``frame`` (each handedness
    tried), best first by their rough score (stage 1: each candidate's lowest-cost start).

    ``shape`` the subject's hand model (default: the adult default); ``hand`` "left" /
    "right" (None: both are tried; a given ``shape`` fixes it); ``hand_point`` (3,) mm, when
    known, replaces the candidate search by the one candidate there (re-initialisation near a
    lost pose); ``motion`` (H, W) the recording's ``candidates.motion_map`` around this frame:
    only the candidates moving at least ``moving_share`` as much as the most moving one are
    tried, the most moving first. ``near`` ``(point, scale_mm)``, where the hand was last seen
    (re-initialisation while tracking): the candidates within ``scale_mm`` of ``point`` are
    kept whatever their motion (a moving arm may move more than the hand at its end) and tried
    nearest first, and stage 1 ranks by rough score + :func:`near_cost`, the prior that
    ``recovery.LossMonitor.cost`` judges the detections by."""
    cfg = DetectConfig() if config is None else config
    limits = H.JointLimits.default() if limits is None else limits
    objective = detection_objective(cfg.objective)
    if shape is not None:
        shapes = [shape]
    elif hand is not None:
        shapes = [H.HandShape.default(handedness=hand)]
    else:
        shapes = [H.HandShape.default(handedness=h) for h in ("right", "left")]
    depth = np.asarray(frame.depth_mm, np.float32)
    if hand_point is not None:
        cands = [None]
        points = [np.asarray(hand_point, float)]
    else:
        workspace = workspace_depth(depth, intr, cfg.candidates)
        cands = hand_candidates(depth, intr, cfg.candidates, workspace=workspace)
        moves = None
        if motion is not None:
            moves = np.array([motion_near(motion, depth, c.palm, intr) for c in cands])
        cands = order_candidates(cands, moves, cfg.moving_share, near)
        if motion is not None and cfg.motion_candidate:  # tried first, not a filter's measure
            moving = motion_candidate(motion, workspace, intr)
            cands = ([moving] if moving is not None else []) + cands
        cands = cands[: cfg.max_candidates]
        points = [c.palm for c in cands]
    prepared = []  # stage 1: every candidate scored at its lowest-cost start
    for cand, hp in zip(cands, points, strict=True):
        res = Segmenter(intr, config=segment).segment(frame, hand_point=hp)
        if not res.ok:
            continue
        seg = _Seg(res, depth)
        rows, cols = np.nonzero(seg.hand_mask)
        pts = backproject(cols, rows, depth[rows, cols], intr)
        for sh in shapes:
            W, R, A = (jnp.asarray(x) for x in _starts(seg, sh, intr, cfg))
            _, k = score_starts(W, R, A, res.observation, sh, limits, intr, objective)
            k = int(k)
            parts = _forward(H.KinematicPose(W[k], R[k], A[k]), sh)
            rough = sum(_quality(parts, sh, pts, seg, intr))
            if near is not None:
                rough += near_cost(np.asarray(parts.centre)[0], near)
            prepared.append((rough, cand, res, seg, pts, sh, (W, R, A)))
    prepared.sort(key=lambda item: item[0])
    found: list[Detection] = []  # stage 2: the best candidates solved
    for _, cand, res, seg, pts, sh, starts in prepared[: cfg.solve_candidates]:
        found.append(_solve(cand, res, seg, pts, sh, starts, limits, intr, objective, cfg))
    if shape is None and found and cfg.scales:  # the best candidate at other hand sizes
        best = min(range(len(found)), key=lambda i: found[i].score)
        _, cand, res, seg, pts, sh, _ = prepared[best]
        for scale in cfg.scales:
            sized = H.HandShape.default(scale=scale, handedness=sh.handedness)
            starts = tuple(jnp.asarray(x) for x in _starts(seg, sized, intr, cfg))
            found.append(_solve(cand, res, seg, pts, sized, starts, limits, intr, objective, cfg))
    return found


def _solve(cand, res, seg, pts, sh, starts, limits, intr, objective, cfg) -> Detection:
    """Stage 2 at one candidate: the search solved, its fit judged (module doc)."""
    W, R, A = starts
    out = search_poses(W, R, A, res.observation, sh, limits, intr, objective,
                       min(cfg.keep, len(W)), cfg.steps)  # fmt: skip
    parts = _forward(out.pose, sh)
    outlier, off = _quality(parts, sh, pts, seg, intr)
    return Detection(
        pose=jax.device_get(out.pose),
        parts=jax.device_get(parts),
        keypoints=np.asarray(_keypoints(parts, sh)),
        score=outlier + off,
        outlier_share=outlier,
        off_silhouette=off,
        cost=float(out.cost),
        candidate=cand,
        hand_point=np.asarray(res.hand_point, float),
        n_points=int(len(pts)),
        shape=sh,
    )
