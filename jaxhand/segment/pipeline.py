"""The host segmentation of one frame: Algorithm 3 steps 1–7, ending in a HandObservation.

:meth:`Segmenter._segment` runs the thesis's steps in order, with our added rules (each its own
function and ``SegmentConfig`` field) between them:

1. depth image in mm (the point cloud comes with each step that needs it)  — Alg. 3 step 1
2. table plane removed (:mod:`.plane`)                                      — §2.2.1, step 2
3. skin mask (:mod:`.skin`, eq. 2.1); the skin region holding the seed      — §2.2.1, step 3
   (ours: the seed pixel is searched near the hand point, :meth:`Segmenter._seed`)
4. depth segmentation by circular patches (:mod:`.region`)                  — §2.2.2, step 4
   + ours: ``skin_near_hand`` (:mod:`.rules`)
5. point normals (:mod:`.normals`)                                          — §2.3.1, step 5
6. two-cylinder arm fit (:mod:`.arm`)                                       — §2.3.2, step 6
   + ours: ``calibration`` on the init frame (:mod:`.calibrate`)
7. hand pixels distal of the wrist (:mod:`.hand_points`)                    — step 7
   + ours: ``arm_along_hand``, ``arm_cuts_palm``, ``wrist_in_palm``, ``table_rescue``
   (:mod:`.rules`); the next
   hand point without a tracker (:mod:`.follow`); ``arm_retry`` (:meth:`Segmenter.segment`)
+ ours: the ball near the hand (:mod:`.ball`), then :func:`jaxhand.observation.make_observation`.

Frames without colour, or a :class:`Segmenter` without a skin model, run depth-only. Bad input
gives a result whose observation has ``ok`` False and whose ``flags`` say why; ``segment`` never
raises inside the tracking loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import cv2
import numpy as np

from jaxhand.camera import Intrinsics
from jaxhand.observation import make_observation
from jaxhand.segment import rules
from jaxhand.segment.arm import ArmFit, fit_arm
from jaxhand.segment.ball import find_ball
from jaxhand.segment.calibrate import arm_for_hand, calibrate_forearm
from jaxhand.segment.config import SegmentConfig
from jaxhand.segment.follow import settle_offset
from jaxhand.segment.hand_cut import cut, hand_step
from jaxhand.segment.hand_points import nearest_region_point, palm_from_keypoints, region_points
from jaxhand.segment.normals import point_normals
from jaxhand.segment.plane import Plane, remove_plane
from jaxhand.segment.region import connected_region, nearest_pixel, propagate_patches
from jaxhand.segment.result import Laps, SegmentResult, failed_result
from jaxhand.segment.skin import SkinModel, SkinTrainer, chrominance, patch_pixels

__all__ = ["SegmentConfig", "SegmentResult", "Segmenter"]


class Segmenter:
    """Runs Algorithm 3 steps 1–7 on :class:`jaxhand.io.Frame` s (module doc).

    ``skin`` None means depth-only. Between frames the segmenter remembers the table plane (a
    RANSAC candidate for the next frame), the arm fit (likewise), the palm estimate (the hand
    point when the caller gives none: :mod:`.hand_points`), the last forearm direction, and the
    shoulder of the last fit that saw the elbow bent (``straight_from_shoulder``).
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
        self._init_wrist: np.ndarray | None = None  # set until the init frame is segmented
        self._arm_base = self.config.arm
        if init_keypoints is not None:
            self.set_init(init_keypoints)

    def set_init(self, keypoints_mm) -> None:
        """Use ``init.json``'s keypoints (21, 3) mm for the next frame: its palm centre is the
        hand point, its wrist calibrates the follow offset (:mod:`.follow`) and, with
        ``calibration``, the arm's lengths (:mod:`.calibrate`)."""
        kp = np.asarray(keypoints_mm, float).reshape(21, 3)
        self.last_hand_point = palm_from_keypoints(kp)
        self._init_wrist = kp[0]
        if self.config.calibration is not None:
            arm = arm_for_hand(self._arm_base, kp, self.config.calibration)
            if arm is not self._arm_base:
                self.config = dataclasses.replace(self.config, arm=arm)

    def train_skin(self, frames: Iterable, hand_points=None) -> SkinModel:
        """Train the skin model from patches around the hand point in many frames (§2.2.1, §2.8).

        Each frame is segmented depth-only; the patch is its hand pixels (less a one-pixel
        border of mixed colours) within ``skin_patch_mm`` of the hand point, so the model sees
        the shading of the whole hand. ``hand_points`` (one per frame, or None) overrides the
        hand-point rule. Sets and returns :attr:`skin`."""
        saved_skin, saved_hp = self.skin, self.last_hand_point
        self.skin = None
        trainer = SkinTrainer()
        hps = None if hand_points is None else list(hand_points)
        for i, frame in enumerate(frames):
            if frame.color is None:
                continue
            res = self.segment(frame, hand_point=None if hps is None else hps[i])
            if not res.ok:
                continue
            patch = patch_pixels(
                frame.depth_mm, res.hand_point, self.intrinsics, radius_mm=self.config.skin_patch_mm
            )
            inner = cv2.erode(res.hand_mask.view(np.uint8), np.ones((3, 3), np.uint8)) > 0
            trainer.add(frame.color, patch & inner)
        self.last_hand_point, self.skin = saved_hp, saved_skin
        self.skin = trainer.model()
        return self.skin

    # ------------------------------------------------------------------ one frame

    def segment(self, frame, *, hand_point=None, hand_axis=None) -> SegmentResult:
        """Segment one frame (``frame.depth_mm``, ``frame.color``); never raises. ``hand_axis``
        (3,), the tracked palm's long axis (wrist → knuckles), when known: an arm fit pointing
        against it is not trusted (``arm_along_hand``). With ``arm_retry`` a frame without an
        arm fit is tried again (:meth:`_retry_arm`)."""
        try:
            result = self._segment(frame, hand_point, hand_axis)
            if self.config.arm_retry and "no_arm" in result.flags:
                result = self._retry_arm(frame, result, hand_axis)
            return result
        except Exception as e:  # the tracking loop must go on: report, flag, continue
            return self._failed(("error",), hand_point, error=f"{type(e).__name__}: {e}")

    def _retry_arm(self, frame, result: SegmentResult, hand_axis=None) -> SegmentResult:
        """Rule ``arm_retry`` (ours): ``result`` (a frame without an arm fit) segmented again from
        its ``next_hand_point`` (the hand point the data lead to, :mod:`.follow`), kept, flagged
        ``arm_retry``, where that finds an arm it trusts; else ``result``, with the segmenter
        (memory and random state) exactly as the first try left it. A hand point off the hand
        seeds the region at the hand's edge, the region misses the forearm and the fit fails."""
        hp, again = np.asarray(result.hand_point, float), np.asarray(result.next_hand_point)
        if not (np.all(np.isfinite(again)) and np.linalg.norm(again - hp) > 1.0):
            return result
        memory = {name: getattr(self, name) for name in self._MEMORY}
        rng_state = self.rng.bit_generator.state
        retry = self._segment(frame, again, hand_axis)
        if retry.ok and not {"no_arm", "arm_cuts_palm"} & set(retry.flags):
            return dataclasses.replace(retry, flags=retry.flags + ("arm_retry",))
        for name, value in memory.items():
            setattr(self, name, value)
        self.rng.bit_generator.state = rng_state
        return result

    # what a segmentation changes in the segmenter (its memory between frames), but the rng
    _MEMORY = ("plane", "last_hand_point", "last_shoulder", "last_arm", "_last_dir",
               "_shift_offset", "_init_wrist", "config")  # fmt: skip

    def _failed(self, flags, hand_point, **kwargs) -> SegmentResult:
        return failed_result(self.intrinsics, self.config.crop_size, flags, hand_point, **kwargs)

    def _segment(self, frame, hand_point, hand_axis=None) -> SegmentResult:
        cfg, intr = self.config, self.intrinsics
        lap = Laps()
        depth = np.asarray(frame.depth_mm, np.float32)  # step 1
        if depth.shape != intr.shape:
            raise ValueError(f"frame is {depth.shape}, intrinsics are {intr.shape}")
        flags: list[str] = []
        own_hp = hand_point is None  # no tracker: the hand point is our own last estimate
        if own_hp:
            hand_point = self.last_hand_point
        if not getattr(frame, "ok", True) or not (depth > 0).any():
            return self._failed(("empty",), hand_point)
        images: dict = {}
        plane = None  # step 2: table plane (§2.2.1)
        if cfg.remove_plane:  # the table near the hand point, when there is one
            near = None if cfg.plane_near_mm is None or hand_point is None else (
                hand_point, cfg.plane_near_mm)  # fmt: skip
            pf = remove_plane(
                depth, intr, threshold_mm=cfg.plane_threshold_mm,
                min_area_mm2=cfg.plane_min_area_mm2, iterations=cfg.plane_iterations,
                rng=self.rng, previous=self.plane, near=near,
            )  # fmt: skip
            plane = self.plane = pf.plane
            if plane is None:
                flags.append("no_plane")
            raw_depth = depth
            depth = np.where(pf.mask, 0.0, depth).astype(np.float32)
            images["plane"] = pf.mask
        lap("plane")
        valid = depth > 0
        color = getattr(frame, "color", None)  # step 3: skin (§2.2.1, eq. 2.1)
        skin_on = self.skin is not None and color is not None
        if skin_on:
            candidate = images["skin"] = self._skin(color, valid, images)
        else:
            flags.append("depth_only")
            candidate = valid
        lap("skin")
        hp = None if hand_point is None else np.asarray(hand_point, float)  # seed (ours)
        if hp is None or not np.all(np.isfinite(hp)) or hp[2] <= 0:
            hp = nearest_region_point(depth, candidate, intr)
            if hp is None:
                return self._failed(flags + ["no_hand_point"], hand_point, images=images,
                                    timings=lap.ms, plane=plane)  # fmt: skip
        seed = self._seed(depth, candidate, hp)
        if seed is None:
            return self._failed(flags + (["no_skin"] if skin_on else ["no_region"]), hp,
                                images=images, timings=lap.ms, plane=plane)  # fmt: skip
        if skin_on:  # the skin region holding the seed (§2.2.1)
            candidate = images["skin_region"] = connected_region(candidate, seed)
        lap("seed")
        prop = propagate_patches(  # step 4: depth segmentation (§2.2.2)
            depth, candidate, seed, intr, radius_mm=cfg.patch_radius_mm, tau_mm=cfg.patch_tau_mm,
            min_arc_mm=cfg.min_arc_mm, max_path_mm=cfg.max_path_mm,
            max_patches=cfg.max_patches, branching=cfg.branching,
        )  # fmt: skip
        region = prop.mask
        if skin_on and cfg.skin_near_hand:  # rule (ours)
            region = region | rules.skin_near_hand(depth, images["skin"], intr, hp, cfg.max_hand_mm)
        images["region"] = region
        lap("region")
        if not region.any():
            return self._failed(flags + ["no_region"], hp, images=images, timings=lap.ms,
                                plane=plane)  # fmt: skip
        seg_depth = np.where(region, depth, 0.0).astype(np.float32)  # step 5: normals (§2.3.1)
        rows, cols, pts = region_points(depth, region, intr)
        if len(rows) > cfg.fit_points:
            take = self.rng.choice(len(rows), cfg.fit_points, replace=False)
            rows, cols, pts = rows[take], cols[take], pts[take]
        normals, nok = point_normals(
            seg_depth, rows, cols, intr, k=cfg.normal_k, gate_mm=cfg.normal_gate_mm
        )
        lap("normals")
        arm = self._fit_arm(pts[nok], normals[nok], hp)  # step 6: arm (§2.3.2)
        if self._init_wrist is not None:  # the init frame (ours: follow offset, calibration)
            arm = self._init_frame(arm, depth, region, pts[nok], normals[nok], hp)
        lap("arm")
        hand, arm_ok, next_hp = hand_step(  # step 7, with its rules
            depth, region, intr, self.config, arm, hp, own_hp=own_hp, last_dir=self._last_dir,
            shift_offset=self._shift_offset, flags=flags, hand_axis=hand_axis,
        )  # fmt: skip
        if plane is not None and cfg.table_rescue is not None and hand.any():  # rule (ours)
            add = rules.table_touching(raw_depth, pf.mask, plane, hand, intr, cfg.table_rescue)
            if add is not None:
                hand = hand | cut(raw_depth, add, intr, cfg.max_hand_mm, arm if arm_ok else None,
                                  hp, ball_mm=cfg.hand_ball_mm)  # fmt: skip
        images["hand"] = hand
        ball = None
        if skin_on and cfg.find_ball:  # the ball (ours): neither skin nor table, near the hand
            ball = find_ball(depth, valid & ~images["skin"], hand, intr, cfg.ball)
        lap("ball")
        if int(hand.sum()) < cfg.min_hand_points:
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
            observation=obs, flags=tuple(flags), images=images, timings_ms=lap.ms, plane=plane,
            ball=ball,
        )  # fmt: skip

    # ------------------------------------------------------------------ the steps' parts

    def _skin(self, color, valid, images) -> np.ndarray:
        """Step 3: skin mask (H, W) bool, eq. 2.1's density thresholded as m² < ``skin_threshold``
        (``images["skin_m2"]``), closed by ``skin_close_px`` (ours), on pixels with depth."""
        cfg = self.config
        m2 = images["skin_m2"] = self.skin.mahalanobis2(chrominance(color))
        skin = m2 < cfg.skin_threshold
        if cfg.skin_close_px > 0:
            k = np.ones((2 * cfg.skin_close_px + 1,) * 2, np.uint8)
            skin = cv2.morphologyEx(skin.view(np.uint8), cv2.MORPH_CLOSE, k) > 0
        return skin & valid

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

    def _fit_arm(self, pts, normals, hp, *, model=None, previous=True) -> ArmFit:
        """Step 6 on the points (N, 3) and normals: this config's arm (or ``model``), the last
        fit as a candidate (``previous``) and, with ``straight_from_shoulder``, its shoulder."""
        cfg = self.config
        return fit_arm(
            pts, normals, hp, model=cfg.arm if model is None else model, batch=cfg.ransac_batch,
            max_batches=cfg.ransac_batches, rng=self.rng,
            previous=self.last_arm if previous else None,
            shoulder=self.last_shoulder if previous and cfg.straight_from_shoulder else None,
        )  # fmt: skip

    def _init_frame(self, arm, depth, region, pts, normals, hp) -> ArmFit:
        """On the init frame (ours): the follow offset measured at the known palm, and the
        forearm length calibrated (``calibration``); returns the (re)fitted arm."""
        cfg, wrist, self._init_wrist = self.config, self._init_wrist, None
        if arm.ok:
            region_pts = region_points(depth, region, self.intrinsics)[2]
            self._shift_offset = settle_offset(
                region_pts, hp, arm.lower_dir, cfg.follow,
                max_hand_mm=cfg.max_hand_mm, min_points=cfg.min_hand_points,
            )  # fmt: skip
        if cfg.calibration is None:
            return arm

        def refit(model):
            return self._fit_arm(pts, normals, hp, model=model, previous=False)

        arm, model = calibrate_forearm(arm, wrist, cfg.arm, cfg.calibration, refit)
        if model is not cfg.arm:
            self.config = dataclasses.replace(cfg, arm=model)
        return arm
