"""The host segmentation of one frame: Algorithm 3 steps 1–7, ending in a HandObservation.

Steps: point cloud → table plane removed (:mod:`.plane`) → skin region holding the hand point
(:mod:`.skin`, :mod:`.region`) → depth segmentation by circular patches, plus the skin near
the hand point that is cut off from the seed (ours) → point normals (:mod:`.normals`) →
two-cylinder arm fit (:mod:`.arm`) → hand pixels distal of the wrist (:mod:`.hand_points`;
the ball around the hand point instead when the fit's wrist cut disagrees with the hand,
ours) → the ball near the hand (:mod:`.ball`, ours) →
:func:`jaxhand.observation.make_observation`. Frames without colour,
or a :class:`Segmenter` without a skin model, run depth-only: no skin step, plane removal,
depth connectivity and the arm fit do the work. Bad input (an empty frame, no region, no arm)
gives a result whose observation has ``ok`` False and whose ``flags`` say why; ``segment``
never raises inside the tracking loop.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable

import cv2
import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.hand import DEFAULT_HAND_LENGTH_MM
from jaxhand.observation import DEFAULT_CROP_SIZE, HandObservation, make_observation
from jaxhand.segment.arm import ArmFit, ArmModel, fit_arm
from jaxhand.segment.ball import BallConfig, find_ball
from jaxhand.segment.hand_points import (
    hand_pixels,
    nearest_region_point,
    palm_from_keypoints,
    region_points,
)
from jaxhand.segment.normals import point_normals
from jaxhand.segment.plane import Plane, plane_distance, remove_plane
from jaxhand.segment.region import connected_region, nearest_pixel, propagate_patches
from jaxhand.segment.skin import SkinModel, SkinTrainer, chrominance, patch_pixels

__all__ = ["SegmentConfig", "SegmentResult", "Segmenter"]


@dataclasses.dataclass(frozen=True)
class SegmentConfig:
    """Parameters of the host segmentation; lengths in mm (converted to pixels per frame)."""

    # plane (§2.2.1)
    remove_plane: bool = True
    plane_threshold_mm: float = 10.0
    plane_min_area_mm2: float = 5.0e4
    plane_iterations: int = 256
    # skin (§2.2.1, eq. 2.1): squared Mahalanobis threshold (13.8 = 99.9 % of the model)
    skin_threshold: float = 13.8
    skin_close_px: int = 1
    skin_patch_mm: float = 100.0  # training patch radius: the whole hand around the palm
    # depth segmentation (§2.2.2); then, beyond the thesis, the skin pixels within max_hand_mm/2
    # of the hand point join the region even where they are not connected to the seed (a hand
    # split by a held ball or by shadow holes between the fingers)
    skin_near_hand: bool = True
    patch_radius_mm: float = 60.0
    patch_tau_mm: float | None = None
    min_arc_mm: float = 8.0
    max_path_mm: float = 650.0  # palm offset + forearm + upper arm, with a margin
    max_patches: int = 150
    branching: bool = True
    seed_search_mm: float = 80.0
    seed_depth_gate_mm: float = 120.0
    # normals (§2.3.1)
    normal_k: int = 5
    normal_gate_mm: float = 200.0
    fit_points: int = 3000
    # arm (§2.3.2)
    arm: ArmModel = ArmModel()
    ransac_batch: int = 256
    ransac_batches: int = 4  # without a previous fit; with one, a single batch
    straight_from_shoulder: bool = False  # place a straight arm's elbow from the last shoulder
    # hand points (step 7)
    max_hand_mm: float = 230.0
    # the wrist cut never lies nearer the hand point (the palm centre) than the arm model's
    # palm offset less this slack: a fit whose wrist lies in the palm is cut palm_offset_mm
    # behind the hand point instead (flag ``wrist_in_palm``; None: the fit's wrist, as the thesis)
    wrist_slack_mm: float | None = 15.0
    # a failed arm fit is tried once more from the hand point the data lead to (Segmenter.segment)
    arm_retry: bool = True
    arm_keep: float = 0.6  # a wrist cut keeping less than this share of the hand-point ball
    # (the hand without an arm fit) disagrees with the hand: the ball is used (Segmenter._cuts_palm)
    rescue_above_plane_mm: float = 4.0  # plane pixels this far above it, touching the hand
    crop_size: int = DEFAULT_CROP_SIZE
    min_hand_points: int = 20
    # the reaching task's ball (ours, :mod:`.ball`): non-skin, off the table, near the hand
    find_ball: bool = True
    ball: BallConfig = BallConfig()


@dataclasses.dataclass(frozen=True, eq=False)
class SegmentResult:
    """One frame's segmentation. Masks are (H, W) bool; ``images`` holds the intermediate
    images for pictures (``plane``, ``skin_m2`` the squared Mahalanobis distance of eq. 2.1,
    ``skin``, ``skin_region``, ``region``, ``hand``); ``timings_ms`` the time of each step;
    ``flags`` what went wrong or was skipped (``empty``, ``depth_only``, ``no_plane``,
    ``no_hand_point``, ``no_skin``, ``no_region``, ``no_arm``, ``wrist_in_palm`` (the arm
    fit's wrist lay in the palm: the hand is cut behind the hand point instead,
    ``Segmenter._wrist_cut``), ``arm_cuts_palm`` (the arm fit's wrist cut keeps much less than
    the ball around the hand point: the hand is then that ball, as without an arm),
    ``arm_retry`` (the arm was found on a second try from the hand point the data lead to:
    ``Segmenter.segment``), ``few_hand_points``, ``error``).
    ``next_hand_point`` is this frame's palm estimate (the hand point rule without a tracker);
    ``ball`` the small object found near the hand (centre, radius; :mod:`.ball`) or None."""

    hand_mask: np.ndarray
    region_mask: np.ndarray
    arm: ArmFit
    hand_point: np.ndarray
    next_hand_point: np.ndarray
    observation: HandObservation
    flags: tuple[str, ...]
    images: dict
    timings_ms: dict
    plane: Plane | None = None
    error: str | None = None
    ball: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return bool(self.observation.ok)


class Segmenter:
    """Runs Algorithm 3 steps 1–7 on :class:`jaxhand.io.Frame` s (module doc).

    ``skin`` None means depth-only. The segmenter remembers the last table plane (a RANSAC
    candidate for the next frame), the last fitted palm centre, used as the hand point when
    the caller gives none (the hand-point rule of :mod:`.hand_points`), and the shoulder of the
    last fit that saw the elbow bent, which can place the elbow of a straight arm
    (``straight_from_shoulder``; off by default: one wrong bent fit would then be kept).
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        *,
        config: SegmentConfig | None = None,
        skin: SkinModel | None = None,
        init_keypoints=None,
        seed: int = 0,
    ) -> None:
        self.intrinsics = intrinsics
        self.config = SegmentConfig() if config is None else config
        self.skin = skin
        self.rng = np.random.default_rng(seed)
        self.plane: Plane | None = None
        self.last_hand_point: np.ndarray | None = None
        self.last_shoulder: np.ndarray | None = None
        self.last_arm: ArmFit | None = None
        self._last_dir: np.ndarray | None = None
        self._shift_offset = (0.0, 0.0)  # mean-shift point to palm, mm: along forearm, sight
        self._init_wrist: np.ndarray | None = None
        self._arm_base = self.config.arm
        if init_keypoints is not None:
            self.set_init(init_keypoints)

    def set_init(self, keypoints_mm) -> None:
        """Use ``init.json``'s keypoints (21, 3) mm for the next frame: its palm centre is the
        hand point; the arm's lengths are scaled by the subject's hand length (wrist to middle
        fingertip along the bones, over the 185 mm adult default, clipped to ±25 %: forearm and
        upper-arm lengths grow with hand length, Winter's segment proportions), and its wrist
        calibrates the forearm length further (|wrist − fitted elbow|, kept when within ±25 % of
        that) if that frame shows the elbow bent."""
        kp = np.asarray(keypoints_mm, float).reshape(21, 3)
        self.last_hand_point = palm_from_keypoints(kp)
        self._init_wrist = kp[0]
        chain = kp[[0, 9, 10, 11, 12]]
        hand_length = float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=-1)))
        if np.isfinite(hand_length) and hand_length > 0:
            ratio = float(np.clip(hand_length / DEFAULT_HAND_LENGTH_MM, 0.75, 1.25))
            base = self._arm_base
            arm = dataclasses.replace(
                base,
                lower_length_mm=base.lower_length_mm * ratio,
                upper_length_mm=base.upper_length_mm * ratio,
            )
            self.config = dataclasses.replace(self.config, arm=arm)

    # ------------------------------------------------------------------ skin training (§2.8)

    def train_skin(self, frames: Iterable, hand_points=None) -> SkinModel:
        """Train the skin model from patches around the hand point in many frames (§2.2.1).

        Each frame is first segmented depth-only; the patch is the hand pixels (less a
        one-pixel border of mixed colours) within ``skin_patch_mm`` of the hand point, so the
        model sees the shading of the whole hand, not of the palm's centre only.
        ``hand_points`` (one per frame, or None) overrides the rule. Sets and returns :attr:`skin`.
        """
        saved_skin, saved_hp = self.skin, self.last_hand_point
        self.skin = None
        trainer = SkinTrainer()
        hps = None if hand_points is None else list(hand_points)
        for i, frame in enumerate(frames):
            if frame.color is None:
                continue
            hp = None if hps is None else hps[i]
            res = self.segment(frame, hand_point=hp)
            if not res.ok:
                continue
            patch = patch_pixels(
                frame.depth_mm, res.hand_point, self.intrinsics, radius_mm=self.config.skin_patch_mm
            )
            inner = cv2.erode(res.hand_mask.view(np.uint8), np.ones((3, 3), np.uint8)) > 0
            trainer.add(frame.color, patch & inner)
        self.last_hand_point = saved_hp
        self.skin = saved_skin
        self.skin = trainer.model()
        return self.skin

    # ------------------------------------------------------------------ one frame

    def segment(self, frame, *, hand_point=None) -> SegmentResult:
        """Segment one frame (``frame.depth_mm``, ``frame.color``); never raises.

        With ``SegmentConfig.arm_retry``, a frame whose arm fit fails (``no_arm``) is segmented
        once more from the hand point the data lead to (``next_hand_point``: the mean shift of
        ``_follow``), and that result is kept, flagged ``arm_retry``, where it finds an arm it
        trusts (not ``no_arm`` nor ``arm_cuts_palm``); else the first result stands. A
        given hand point that lies off the hand (a tracker's constant-velocity guess lags
        10–20 mm when a fast arm turns round: ``flex``, frames 273–275) seeds the depth
        segmentation at the hand's edge; its region then misses the forearm, the arm fit
        fails, and the hand pixels become a ball around the wrong point, which takes in
        forearm pixels and drags the tracked hand 30–55 mm onto the forearm."""
        try:
            result = self._segment(frame, hand_point)
            if self.config.arm_retry and "no_arm" in result.flags:
                result = self._retry_arm(frame, result)
            return result
        except Exception as e:  # the tracking loop must go on: report, flag, continue
            return self._failed(("error",), hand_point, error=f"{type(e).__name__}: {e}")

    def _retry_arm(self, frame, result: SegmentResult) -> SegmentResult:
        """``result`` (a frame without an arm fit) segmented again from its
        ``next_hand_point``, where that finds an arm it trusts; else ``result``, the segmenter
        left exactly as the first try left it (memory and random state)."""
        hp, again = np.asarray(result.hand_point, float), np.asarray(result.next_hand_point)
        if not (np.all(np.isfinite(again)) and np.linalg.norm(again - hp) > 1.0):
            return result
        memory = {name: getattr(self, name) for name in self._MEMORY}
        rng_state = self.rng.bit_generator.state
        retry = self._segment(frame, again)
        if retry.ok and not {"no_arm", "arm_cuts_palm"} & set(retry.flags):
            return dataclasses.replace(retry, flags=retry.flags + ("arm_retry",))
        for name, value in memory.items():
            setattr(self, name, value)
        self.rng.bit_generator.state = rng_state
        return result

    # what a segmentation changes in the segmenter (its memory between frames), but the rng
    _MEMORY = ("plane", "last_hand_point", "last_shoulder", "last_arm", "_last_dir",
               "_shift_offset", "_init_wrist", "config")  # fmt: skip

    def _failed(self, flags, hand_point, *, error=None, images=None, timings=None, plane=None):
        H, W = self.intrinsics.shape
        hp = np.full(3, np.nan) if hand_point is None else np.asarray(hand_point, float)
        obs = make_observation(
            np.zeros((H, W), np.float32), np.zeros((H, W), bool), hp, self.intrinsics,
            crop_size=self.config.crop_size,
        )  # fmt: skip
        z = np.zeros((H, W), bool)
        return SegmentResult(
            hand_mask=z, region_mask=z, arm=ArmFit.failed(0), hand_point=hp,
            next_hand_point=hp, observation=obs, flags=tuple(flags), images=images or {},
            timings_ms=timings or {}, plane=plane, error=error,
        )  # fmt: skip

    def _segment(self, frame, hand_point) -> SegmentResult:
        cfg, intr = self.config, self.intrinsics
        t = {}
        t0 = time.perf_counter()

        def lap(name):
            nonlocal t0
            t1 = time.perf_counter()
            t[name] = 1000 * (t1 - t0)
            t0 = t1

        depth = np.asarray(frame.depth_mm, np.float32)
        if depth.shape != intr.shape:
            raise ValueError(f"frame is {depth.shape}, intrinsics are {intr.shape}")
        flags: list[str] = []
        own_hp = hand_point is None  # no tracker: the hand point is our own last estimate
        if own_hp:
            hand_point = self.last_hand_point
        if not getattr(frame, "ok", True) or not (depth > 0).any():
            return self._failed(("empty",), hand_point)
        images: dict = {}
        # step 2: table plane
        plane = None
        if cfg.remove_plane:
            pf = remove_plane(
                depth, intr, threshold_mm=cfg.plane_threshold_mm,
                min_area_mm2=cfg.plane_min_area_mm2, iterations=cfg.plane_iterations,
                rng=self.rng, previous=self.plane,
            )  # fmt: skip
            plane = self.plane = pf.plane
            if plane is None:
                flags.append("no_plane")
            raw_depth = depth
            depth = np.where(pf.mask, 0.0, depth).astype(np.float32)
            images["plane"] = pf.mask
        lap("plane")
        valid = depth > 0
        # step 3: skin
        color = getattr(frame, "color", None)
        skin_on = self.skin is not None and color is not None
        if skin_on:
            m2 = self.skin.mahalanobis2(chrominance(color))
            skin = m2 < cfg.skin_threshold
            if cfg.skin_close_px > 0:  # close pinholes of sensor noise in the skin mask
                k = np.ones((2 * cfg.skin_close_px + 1,) * 2, np.uint8)
                skin = cv2.morphologyEx(skin.view(np.uint8), cv2.MORPH_CLOSE, k) > 0
            skin &= valid
            images["skin_m2"] = m2  # density = exp(−m²/2) / (2π √det Σ), eq. 2.1
            images["skin"] = skin
            candidate = skin
        else:
            flags.append("depth_only")
            candidate = valid
        lap("skin")
        # hand point and seed pixel
        hp = None if hand_point is None else np.asarray(hand_point, float)
        if hp is None or not np.all(np.isfinite(hp)) or hp[2] <= 0:
            hp = nearest_region_point(depth, candidate, intr)
            if hp is None:
                return self._failed(flags + ["no_hand_point"], hand_point, images=images,
                                    timings=t, plane=plane)  # fmt: skip
        seed = self._seed(depth, candidate, hp)
        if seed is None:
            return self._failed(flags + (["no_skin"] if skin_on else ["no_region"]), hp,
                                images=images, timings=t, plane=plane)  # fmt: skip
        if skin_on:
            candidate = connected_region(candidate, seed)
            images["skin_region"] = candidate
        lap("seed")
        # step 4: depth segmentation
        prop = propagate_patches(
            depth, candidate, seed, intr, radius_mm=cfg.patch_radius_mm, tau_mm=cfg.patch_tau_mm,
            min_arc_mm=cfg.min_arc_mm, max_path_mm=cfg.max_path_mm,
            max_patches=cfg.max_patches, branching=cfg.branching,
        )  # fmt: skip
        region = prop.mask
        if skin_on and cfg.skin_near_hand:  # the hand's skin cut off from the seed's component
            region = region | hand_pixels(depth, skin, intr, hand_point=hp,
                                          max_hand_mm=cfg.max_hand_mm)  # fmt: skip
        images["region"] = region
        lap("region")
        if not region.any():
            return self._failed(flags + ["no_region"], hp, images=images, timings=t, plane=plane)
        # steps 5-6: normals on a random subset of the region, arm fit
        seg_depth = np.where(region, depth, 0.0).astype(np.float32)
        rows, cols, pts = region_points(depth, region, intr)
        if len(rows) > cfg.fit_points:
            take = self.rng.choice(len(rows), cfg.fit_points, replace=False)
            rows, cols, pts = rows[take], cols[take], pts[take]
        normals, nok = point_normals(
            seg_depth, rows, cols, intr, k=cfg.normal_k, gate_mm=cfg.normal_gate_mm
        )
        lap("normals")
        arm = fit_arm(
            pts[nok], normals[nok], hp, model=cfg.arm, batch=cfg.ransac_batch,
            max_batches=cfg.ransac_batches, rng=self.rng, previous=self.last_arm,
            shoulder=self.last_shoulder if cfg.straight_from_shoulder else None,
        )  # fmt: skip
        if self._init_wrist is not None:
            if arm.ok:  # where the mean shift of the hand point settles, relative to the palm
                self._shift_offset = self._settle_offset(depth, region, hp, arm.lower_dir)
            arm = self._calibrate(arm, pts[nok], normals[nok], hp)
        lap("arm")
        # step 7: hand pixels
        arm_ok = arm.ok
        if arm_ok:
            hand = hand_pixels(depth, region, intr, wrist=arm.wrist, lower_dir=arm.lower_dir,
                               max_hand_mm=cfg.max_hand_mm)  # fmt: skip
            next_hp = arm.wrist + cfg.arm.palm_offset_mm * arm.lower_dir
            if own_hp and arm.straight:  # the wrist hung on our own hand point: follow the data
                next_hp = self._follow(depth, region, hp, arm.lower_dir)
            ball = self._cuts_palm(depth, region, hand, hp)
            if ball is not None:
                flags.append("arm_cuts_palm")
                arm_ok, hand = False, ball
                next_hp = self._follow(depth, region, hp, self._last_dir)
            elif (wrist := self._wrist_cut(arm, hp)) is not arm.wrist:  # its wrist in the palm
                flags.append("wrist_in_palm")
                hand = hand_pixels(depth, region, intr, wrist=wrist, lower_dir=arm.lower_dir,
                                   max_hand_mm=cfg.max_hand_mm)  # fmt: skip
                if not (own_hp and arm.straight):
                    next_hp = np.asarray(hp, float)  # the cut's wrist + palm offset
        else:
            flags.append("no_arm")
            hand = hand_pixels(depth, region, intr, hand_point=hp, max_hand_mm=cfg.max_hand_mm)
            next_hp = self._follow(depth, region, hp, self._last_dir)  # follow the data
        if plane is not None and cfg.rescue_above_plane_mm > 0 and hand.any():
            hand = self._rescue(raw_depth, pf.mask, plane, hand,
                                arm if arm_ok else ArmFit.failed(0), hp)  # fmt: skip
        images["hand"] = hand
        ball = None
        if skin_on and cfg.find_ball:  # the object: neither skin nor table, near the hand
            ball = find_ball(depth, valid & ~images["skin"], hand, intr, cfg.ball)
        lap("ball")
        n_hand = int(hand.sum())
        if n_hand < cfg.min_hand_points:
            flags.append("few_hand_points")
        obs = make_observation(
            depth, hand, hp, intr, arm=arm.points if arm_ok else None,
            crop_size=cfg.crop_size, min_points=cfg.min_hand_points,
        )  # fmt: skip
        lap("observation")
        self.last_hand_point = next_hp
        self.last_arm = arm if arm_ok else None
        if arm_ok:
            self._last_dir = arm.lower_dir
        if arm_ok and not arm.straight:
            self.last_shoulder = arm.shoulder
        return SegmentResult(
            hand_mask=hand, region_mask=region, arm=arm, hand_point=hp, next_hand_point=next_hp,
            observation=obs, flags=tuple(flags), images=images, timings_ms=t, plane=plane,
            ball=ball,
        )  # fmt: skip

    def _wrist_cut(self, arm: ArmFit, hp):
        """Where the hand pixels are cut from the arm: the fit's wrist, or ``palm_offset_mm``
        behind the hand point along the forearm when the fit's wrist lies more than
        ``wrist_slack_mm`` nearer the palm than that. A RANSAC fit sometimes ends the forearm
        inside the palm (``flex``: 17 of 300 frames, 25–58 mm from the true wrist) and its cut
        then drops the palm's base and the thumb's (200–400 of ~1800 hand pixels). Applied to
        a fit that passed ``_cuts_palm``: one that cuts away most of the hand (a forearm
        fitted the wrong way round) is not used at all."""
        cfg = self.config
        if cfg.wrist_slack_mm is None:
            return arm.wrist
        offset = cfg.arm.palm_offset_mm
        if float((np.asarray(hp) - arm.wrist) @ arm.lower_dir) >= offset - cfg.wrist_slack_mm:
            return arm.wrist
        return np.asarray(hp, float) - offset * np.asarray(arm.lower_dir, float)

    def _cuts_palm(self, depth, region, hand, hp):
        """The hand-point ball (the region within ``max_hand_mm / 2`` of the previous palm, the
        hand pixels without an arm fit) when the arm's wrist cut keeps less than ``arm_keep``
        of its size, else None. A cut that keeps so little disagrees with the hand: e.g. a
        raised hand whose forearm is hidden behind it, where a wrong straight fit puts the
        wrist into the palm. (A right cut keeps about as many pixels as the ball, which takes
        in some forearm and loses the farthest fingertips: 0.87–1.06 on the reach recording.)"""
        cfg = self.config
        if cfg.arm_keep <= 0:
            return None
        ball = hand_pixels(depth, region, self.intrinsics, hand_point=hp,
                           max_hand_mm=cfg.max_hand_mm)  # fmt: skip
        n = int(ball.sum())
        return ball if n >= cfg.min_hand_points and int(hand.sum()) < cfg.arm_keep * n else None

    def _calibrate(self, arm: ArmFit, pts, normals, hp) -> ArmFit:
        """Forearm length from the init wrist and this frame's elbow (see :meth:`set_init`)."""
        wrist, self._init_wrist = self._init_wrist, None
        if not arm.ok or arm.straight:
            return arm
        m0 = self.config.arm
        for _ in range(2):  # the elbow moves a little once the length is right: twice
            L = float(np.linalg.norm(wrist - arm.elbow))
            if not 0.75 * m0.lower_length_mm < L < 1.25 * m0.lower_length_mm:
                return arm
            model = dataclasses.replace(m0, lower_length_mm=L)
            refit = fit_arm(pts, normals, hp, model=model, batch=self.config.ransac_batch,
                            max_batches=self.config.ransac_batches, rng=self.rng)  # fmt: skip
            if not refit.ok or refit.straight:
                break
            arm = refit
            self.config = dataclasses.replace(self.config, arm=model)
        return arm

    def _rescue(self, raw_depth, plane_mask, plane, hand, arm, hp):
        """Give back to the hand the table-plane pixels connected to it that lie more than
        ``rescue_above_plane_mm`` above the plane (fingers resting on the table)."""
        cfg, intr = self.config, self.intrinsics
        rows, cols = np.nonzero(hand)
        pad = int(np.ceil(40.0 * intr.fx / max(float(raw_depth[rows, cols].min()), 1.0)))
        a, b = max(0, rows.min() - pad), min(hand.shape[0], rows.max() + pad + 1)
        c, e = max(0, cols.min() - pad), min(hand.shape[1], cols.max() + pad + 1)
        win = (slice(a, b), slice(c, e))
        wi = dataclasses.replace(intr, width=e - c, height=b - a, cx=intr.cx - c, cy=intr.cy - a)
        pm = plane_mask[win]
        dist = plane_distance(np.where(pm, raw_depth[win], 0.0).astype(np.float32), wi, plane)
        cand = pm & (np.nan_to_num(dist, nan=-1.0) > cfg.rescue_above_plane_mm)
        if not cand.any():
            return hand
        h = hand[win]
        n, lab = cv2.connectedComponents((h | cand).view(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[np.unique(lab[h])] = True
        keep[0] = False
        add = np.zeros_like(hand)
        add[win] = cand & keep[lab]
        if arm.ok:
            add = hand_pixels(raw_depth, add, intr, wrist=arm.wrist, lower_dir=arm.lower_dir,
                              max_hand_mm=cfg.max_hand_mm)  # fmt: skip
        else:
            add = hand_pixels(raw_depth, add, intr, hand_point=hp, max_hand_mm=cfg.max_hand_mm)
        return hand | add

    def _ball_centroid(self, pts, hp):
        """Centroid (3,) mm of the points (N, 3) within ``max_hand_mm / 2`` of ``hp`` (None if
        fewer than ``min_hand_points``): one mean-shift step over the data."""
        near = pts[np.linalg.norm(pts - hp, axis=1) < 0.5 * self.config.max_hand_mm]
        return near.mean(axis=0) if len(near) >= self.config.min_hand_points else None

    @staticmethod
    def _offset_axes(g, v):
        """Unit forearm direction v and the line of sight at g made perpendicular to it."""
        ray = g / max(np.linalg.norm(g), 1e-9)
        ray = ray - (ray @ v) * v
        return v, ray / max(np.linalg.norm(ray), 1e-9)

    def _settle(self, pts, g, iterations: int = 8):
        """Mean-shift g over pts until it moves less than 0.5 mm (None if it runs out of data)."""
        for _ in range(iterations):
            new = self._ball_centroid(pts, g)
            if new is None:
                return None
            done = np.linalg.norm(new - g) < 0.5
            g = new
            if done:
                break
        return g

    def _follow(self, depth, region, hp, v):
        """Next hand point without a tracker: the hand point mean-shifted over the region's
        points (hand and end of the forearm) until it settles, plus the offset from the settled
        point to the palm along the forearm ``v`` and the line of sight, measured on the
        ``init.json`` frame (none without one)."""
        _, _, pts = region_points(depth, region, self.intrinsics)
        a, b = self._shift_offset
        if v is None:
            a = b = 0.0
            v = np.array([1.0, 0.0, 0.0])
        e1, e2 = self._offset_axes(hp, v)
        g = self._settle(pts, hp - a * e1 - b * e2)
        if g is None:
            return hp
        e1, e2 = self._offset_axes(g, v)
        return g + a * e1 + b * e2

    def _settle_offset(self, depth, region, palm, v) -> tuple[float, float]:
        """Offset (mm along the forearm, along the line of sight) from the settled mean-shift
        point to the known palm."""
        _, _, pts = region_points(depth, region, self.intrinsics)
        g = self._settle(pts, palm)
        if g is None:
            return (0.0, 0.0)
        e1, e2 = self._offset_axes(g, v)
        return (float((palm - g) @ e1), float((palm - g) @ e2))

    def _seed(self, depth, candidate, hp):
        """Pixel (row, col) of the candidate nearest the hand point's projection whose depth is
        within ``seed_depth_gate_mm`` of it, searched within ``seed_search_mm``; or None."""
        intr, cfg = self.intrinsics, self.config
        u = intr.fx * hp[0] / hp[2] + intr.cx
        v = intr.fy * hp[1] / hp[2] + intr.cy
        if not (np.isfinite(u) and np.isfinite(v)):
            return None
        near = candidate & (np.abs(depth - hp[2]) < cfg.seed_depth_gate_mm)
        return nearest_pixel(near, (v, u), cfg.seed_search_mm * intr.fx / hp[2])
