"""The tracker: Algorithm 3 end to end on a recording, as researchers use it.

    frame ─► host segmentation (OpenCV, §2.2–2.3) ─► HandObservation
          (+ the ball the hand holds: ``segment.ball.BallMemory``, from the predicted pose)
          ─► device step (JAX, §2.4–2.7, two jitted halves) ─► part poses, angles
          ─► quality on the host (outlier share of Fig. 3.1, residual) ─► FrameResult

``Tracker.track(recording)`` yields one :class:`FrameResult` per frame; ``Tracker.step(state,
frame)`` is the research entry (one frame from an explicit :class:`HandState`). The tracker is
initialised from ``init.json``'s keypoints — a fit of the hand model, the subject's proportions
included (``fit.fit_keypoints``) —, from the hand detected in the first frame when there is no
``init.json`` (``jaxhand.detect``), or from an explicit state. All configuration is one frozen
:class:`TrackerConfig` whose defaults are the best configuration measured (the thesis's
pipeline with our refinement and motion model); ``TrackerConfig.thesis()`` is the thesis's.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Iterator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import calibrate, confidence, evaluate, fit
from jaxhand import hand as H
from jaxhand.camera import Intrinsics, backproject
from jaxhand.detect.detector import off_silhouette
from jaxhand.model_distance import part_distances
from jaxhand.recovery import LossMonitor
from jaxhand.segment import Segmenter
from jaxhand.segment.ball import BallMemory
from jaxhand.step import device_step
from jaxhand.tracker_config import TrackerConfig

__all__ = [
    "FrameResult",
    "HandState",
    "MAX_MOVE_MM",
    "QUALITY_COLUMNS",
    "Tracker",
    "TrackerConfig",
    "palm_velocity",
]

MAX_MOVE_MM = 100.0
"""The largest palm displacement per frame the motion prediction extrapolates (mm)."""


_keypoints = jax.jit(H.keypoints)


def palm_axis(parts: H.PartPoses) -> np.ndarray:
    """The palm's long axis (3,), wrist → knuckles, camera frame: what the host segmentation
    checks an arm fit's direction against."""
    return np.asarray(parts.rotation[0], float)[:, 0]


def palm_velocity(palm, previous_palm, no_data: bool) -> np.ndarray:
    """The motion model's velocity after a frame (float32 (3,), mm per frame): the palm's
    displacement, capped at ``MAX_MOVE_MM``, and zero after a frame without data (extrapolating
    it would run away). Shared by ``Tracker.step`` and the resume of ``run.track_recording``."""
    if no_data:
        return np.zeros(3, np.float32)
    move = np.asarray(palm, np.float32) - np.asarray(previous_palm, np.float32)
    norm = max(float(np.linalg.norm(move)), 1e-6)
    return move * np.float32(min(1.0, MAX_MOVE_MM / norm))


QUALITY_COLUMNS = (
    "n_points",
    "outlier_share",
    "mean_residual_mm",
    "log_joint",
    "no_data",
    "collision_ran",
    "refined",
    "refine_cost_before",
    "refine_cost",
    "ball_held",
    "low_quality",
    "host_ms",
    "device_ms",
    "segment_flags",
    "off_silhouette",
    "fit_score",
    "lost",
    "reinitialised",
    "shape_version",
)


class HandState(eqx.Module):
    """The tracker's state between frames: the 16 part poses and the kinematic angles (15, 3)
    of the last frame (the angular windows of §2.6.7 are centred on them), and ``velocity``
    (3,), the palm centre's displacement over the last frame in mm (for
    ``TrackerConfig.prediction``; zero at the start)."""

    parts: H.PartPoses
    angles: jax.Array
    velocity: jax.Array

    @classmethod
    def from_parts(cls, parts: H.PartPoses, shape: H.HandShape, velocity=None) -> HandState:
        parts = H.PartPoses(jnp.asarray(parts.centre, jnp.float32),
                            jnp.asarray(parts.rotation, jnp.float32))  # fmt: skip
        angles, _ = H.joint_angles(parts, shape)
        v = jnp.zeros(3, jnp.float32) if velocity is None else jnp.asarray(velocity, jnp.float32)
        return cls(parts, angles, v)

    def predicted(self, factor: float) -> H.PartPoses:
        """The part poses moved by ``factor`` × ``velocity`` (the constant-velocity guess)."""
        if factor == 0.0:
            return self.parts
        return H.PartPoses(self.parts.centre + factor * self.velocity, self.parts.rotation)

    @classmethod
    def from_pose(cls, pose: H.KinematicPose, shape: H.HandShape) -> HandState:
        return cls.from_parts(H.forward(pose, shape), shape)


@dataclasses.dataclass(frozen=True, eq=False)
class FrameResult:
    """One tracked frame. Arrays are NumPy, mm and radians, camera frame.

    ``centre`` (16, 3) and ``rotation`` (16, 3, 3) the part poses; ``keypoints`` (21, 3);
    ``angles`` (15, 3) (f, a, t) per joint (``hand.ANGLE_COLUMNS`` order) and ``valid`` (15,);
    ``arm`` (3, 3) shoulder, elbow, wrist (NaN if the arm fit failed); ``quality`` the figures
    of ``QUALITY_COLUMNS``; ``flags`` the names of the flags that are set; ``ball`` (4,) the
    reaching task's ball (centre, radius; NaN before one is seen) and ``ball_seen`` whether
    this frame showed it (else it is remembered: where it was, or moved with the hand holding
    it, ``quality["ball_held"]``); ``support`` (16,) how much of each part the data show and
    ``confidence`` (21,) each keypoint's confidence in [0, 1] (``jaxhand.confidence``).
    """

    position: int
    frame: int
    time: float
    centre: np.ndarray
    rotation: np.ndarray
    keypoints: np.ndarray
    angles: np.ndarray
    valid: np.ndarray
    arm: np.ndarray
    quality: dict
    flags: tuple[str, ...]
    ball: np.ndarray = dataclasses.field(default_factory=lambda: np.full(4, np.nan))
    ball_seen: bool = False
    support: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(H.N_PARTS))
    confidence: np.ndarray = dataclasses.field(default_factory=lambda: np.full(21, np.nan))

    def angle(self, name: str) -> float:
        """One angle by its docs/design.md column name, e.g. ``index_mcp_flexion``."""
        return float(self.angles.reshape(-1)[H.ANGLE_COLUMNS.index(name)])

    @property
    def elbow_flexion(self) -> float:
        """Elbow flexion (rad) from the arm fit; NaN when the shoulder or elbow is unknown."""
        from jaxhand.results import elbow_flexion

        return elbow_flexion(self.arm)


class Tracker:
    """Tracks a hand through a recording (module doc).

    ``shape`` / ``limits`` default to the adult hand and the widened joint limits; with
    ``config.fit_shape`` the shape is replaced by the fit to ``init.json`` when tracking starts
    from it. ``rest_twist`` (rad) is the thumb's CMC twist of that fit (or, tracking from an
    explicit state without one, of the first state stepped from): the refinement's thumb-twist
    term holds the thumb to it (``RefineConfig.thumb_twist``).
    """

    def __init__(
        self,
        config: TrackerConfig | None = None,
        *,
        shape: H.HandShape | None = None,
        limits: H.JointLimits | None = None,
    ) -> None:
        self.config = TrackerConfig() if config is None else config
        self.shape = H.HandShape.default() if shape is None else shape
        self.limits = H.JointLimits.default() if limits is None else limits
        self.segmenter: Segmenter | None = None
        self.intrinsics: Intrinsics | None = None
        self.ball = BallMemory(self.config.segment.ball)
        self.rest_twist: float | None = None
        self.start: dict | None = None  # the init.json (given or detected) tracking began from
        self.monitor = LossMonitor(self.config.recovery)
        self.calibrator: calibrate.Calibrator | None = None  # set up when tracking starts
        self.recorded_calibrations: list[dict] = []  # a resumed run's, replayed in order
        self.last_observation = None  # the HandObservation of the last frame tracked

    # ------------------------------------------------------------------ initialisation

    def state_from_keypoints(self, keypoints_mm) -> HandState:
        """Fit the hand model to 21 keypoints (mm) and start from it; with ``fit_shape`` the
        fitted proportions become this tracker's shape."""
        kp = np.asarray(keypoints_mm, np.float32)
        result = fit.fit_keypoints(kp, self.shape, limits=self.limits,
                                   fit_shape=self.config.fit_shape)  # fmt: skip
        if self.config.fit_shape:
            self.shape = result.shape
        self.rest_twist = float(result.pose.angles[0, 2])
        return HandState.from_pose(result.pose, self.shape)

    def detect_start(self, recording, position: int = 0, *, either_hand: bool = False,
                     colour_model=None) -> dict:  # fmt: skip
        """Detect the hand in frame ``position`` of ``recording`` (``jaxhand.detect``, with this
        tracker's shape — or, with ``either_hand``, the default shape of both hands, the better
        fit kept — and the motion of the frames that follow it as the cue to which candidate
        is the moving hand): an ``init.json``-like dict (``frame``, ``keypoints_mm``,
        ``hand``, ``detected`` with the detection's score and its parts), or ValueError when
        no hand is found. With ``colour_model`` (a MediaPipe model path, or True: the one
        ``detect.colour.find_model`` finds) and registered colour, MediaPipe's landmarks lifted
        by the depth start it instead (``jaxhand.detect.colour``), the depth detector the
        fallback when MediaPipe cannot run or finds no hand."""
        from jaxhand.detect import detect
        from jaxhand.detect.candidates import motion_map

        frame = recording[position]
        if colour_model is not None and frame.color is not None:
            from jaxhand.detect.colour import ColourUnavailable, colour_start

            path = None if colour_model is True else colour_model
            hand = None if either_hand else self.shape.handedness
            try:
                return colour_start(frame, recording.intrinsics, path, hand, shape=self.shape)
            except (ColourUnavailable, ValueError) as e:
                print(f"colour start: {e}; the depth detector starts instead", file=sys.stderr)
        end = min(len(recording), position + self.config.detect_motion_frames)
        ahead = np.unique(np.linspace(position, end - 1, min(10, end - position)).astype(int))
        motion = motion_map(recording[int(i)].depth_mm for i in ahead) if len(ahead) > 1 else None
        shape = None if either_hand else self.shape
        found = detect(frame, recording.intrinsics, shape=shape, limits=self.limits,
                       config=self.config.detect, segment=self.config.segment,
                       motion=motion)  # fmt: skip
        if found is None:
            raise ValueError(
                f"{recording.path}: no hand found in frame {frame.index}: give its 21 keypoints "
                "in init.json (docs/design.md), or start at another frame"
            )
        return {
            "frame": int(frame.index),
            "keypoints_mm": np.asarray(found.keypoints, float).tolist(),
            "hand": found.handedness,
            "detected": {
                "score": found.score,
                "outlier_share": found.outlier_share,
                "off_silhouette": found.off_silhouette,
                "n_points": found.n_points,
            },
        }

    def prepare(self, recording, *, train_skin: bool = True, init: dict | None = None) -> HandState:
        """Set up the host segmentation for ``recording`` (its camera; the skin model trained on
        its first frames, §2.8) and return the initial state: from ``init`` (an ``init.json``
        dict) when given, else the recording's ``init.json``, else the detected hand
        (:meth:`detect_start`; kept in :attr:`start`)."""
        init = recording.init if init is None else init
        if init is None:
            init = self.detect_start(recording)
        self.start = init
        state = self.state_from_keypoints(init["keypoints_mm"])
        self._new_segmenter(recording.intrinsics, state.parts.centre[0], init["keypoints_mm"])
        self._new_calibrator()
        if train_skin and recording.has_color and self.config.skin_training_frames > 0:
            n = min(self.config.skin_training_frames, len(recording))
            self.segmenter.train_skin(recording[i] for i in range(n))
            self.segmenter.set_init(init["keypoints_mm"])
        return state

    def _new_segmenter(self, intrinsics: Intrinsics, palm, init_keypoints=None) -> None:
        """A fresh host memory for a recording of camera ``intrinsics`` whose tracking starts
        with the palm at ``palm`` (3,) mm: segmenter, ball and loss monitor."""
        self.intrinsics = intrinsics
        self.ball = BallMemory(self.config.segment.ball)
        self.monitor = LossMonitor(self.config.recovery)
        self.monitor.start(np.asarray(palm))
        self.segmenter = Segmenter(
            intrinsics,
            config=self.config.segment,
            init_keypoints=init_keypoints,
            seed=self.config.seed,
        )

    def _new_calibrator(self) -> None:
        """The shape calibration's memory (``jaxhand.calibrate``), about the shape in force."""
        cal = self.config.calibration
        measured = self.start is None or "detected" not in self.start  # keypoints or a state
        self.calibrator = None if cal.mode == "off" else calibrate.Calibrator(cal, self.shape,
                                                                              measured)  # fmt: skip

    def _calibrate(self, state: HandState, result, obs, replaying: bool = False) -> HandState:
        """Offer the frame just tracked to the shape calibration and, when one is due, fit the
        shape (replaying a resumed run: take the one it recorded); the state's angles are
        re-read with the new shape."""
        cal = self.calibrator
        frame = None
        if cal.wants_frames and cal.config.usable(result.quality):
            parts = H.PartPoses(result.centre, result.rotation)
            frame = calibrate.frame_data(obs, parts, self.shape, self.intrinsics,
                                         result.position, cal.config.n_points)  # fmt: skip
        cal.offer(frame)
        if not cal.due():
            return state
        if replaying:
            if self.recorded_calibrations:
                event = self.recorded_calibrations.pop(0)
                cal.remember(event)  # its from_position is where the replay is now
                self.shape = H.HandShape.from_dict(event["shape"], side=self.shape.side)
            return state
        self.shape = cal.run(self.shape, self.limits, self.intrinsics,
                             self.config.step.refine).shape  # fmt: skip
        return HandState.from_parts(state.parts, self.shape, velocity=state.velocity)

    def _segment(self, frame, hand_point, hand_axis=None):
        self.segmenter.rng = np.random.default_rng([self.config.seed, int(frame.index)])
        return self.segmenter.segment(frame, hand_point=np.asarray(hand_point, float),
                                      hand_axis=hand_axis)  # fmt: skip

    def replay_segmentation(self, frame, hand_point, previous: H.PartPoses | None = None,
                            quality: dict | None = None, palm=None, tracked=None):  # fmt: skip
        """Run only the host segmentation of an already tracked frame, to bring the segmenter's
        memory (table plane, arm) and the ball's to where an uninterrupted run has them (used by
        resume); ``previous`` the part poses the frame's step started from (the previous pose
        moved by the prediction: the ball's memory needs them); ``quality`` the frame's
        quality.csv row (``fit_score``, ``no_data``, ``reinitialised``) and ``palm`` its tracked
        palm centre (3,) mm, for the loss monitor's memory; ``tracked`` (a ``FrameResult``-like
        object with the frame's position, part poses and quality) rebuilds the shape
        calibration's memory and applies the calibrations the run recorded
        (:attr:`recorded_calibrations`)."""
        seg = self._segment(frame, hand_point, None if previous is None else palm_axis(previous))
        obs = seg.observation
        if previous is not None:
            obs = self._held_ball(seg, previous)
        if quality is not None:
            q = quality
            self.monitor.replay(frame.depth_mm, float(q["fit_score"]), bool(q["no_data"]),
                                bool(q["reinitialised"]), palm)  # fmt: skip
        if tracked is not None and self.calibrator is not None:
            self._calibrate(None, tracked, obs, replaying=True)

    def _held_ball(self, seg, previous: H.PartPoses):
        """The segmentation's observation with the ball the hand holds (``BallMemory``)."""
        kp = np.asarray(_keypoints(previous, self.shape))
        centre, rotation = np.asarray(previous.centre), np.asarray(previous.rotation)
        ball = self.ball.update(seg.ball, centre[0], rotation[0], kp)
        nan = np.full(4, np.nan, np.float32)
        return dataclasses.replace(seg.observation, ball=jnp.asarray(nan if ball is None else ball))

    # ------------------------------------------------------------------ one frame

    def step(self, state: HandState, frame, *, position: int | None = None):
        """Track one ``jaxhand.io.Frame`` from ``state``: (new state, FrameResult).

        The hand point for segmentation is the previous palm (§2.1's replacement, see
        ``jaxhand.segment.hand_points``). Never raises for bad frame data: a frame without
        depth near the hand keeps the previous pose and is flagged ``no_data``.

        Like the segmenter's memory (table plane, arm), the tracker's ``ball``
        (``BallMemory``) carries over from frame to frame: where the reaching task's ball is,
        and whether the hand holds it (quality column ``ball_held``): the ball moves with the
        pose the step starts from (the previous pose moved by the prediction). So does the
        ``monitor`` (``jaxhand.recovery``): after a run of poorly fitting frames the hand is
        flagged ``lost`` and, with ``config.recovery`` on, re-detected; a detection that
        explains the frame better replaces the state and the frame is tracked again from it
        (flagged ``reinitialised``).
        """
        if self.segmenter is None:
            raise RuntimeError("call Tracker.prepare(recording) (or track) before step")
        if self.rest_twist is None:
            self.rest_twist = float(state.angles[0, 2])
        new_state, result = self._track_frame(state, frame, position)
        monitor = self.monitor
        monitor.observe(frame.depth_mm)
        monitor.update(result.quality["fit_score"], bool(result.quality["no_data"]),
                       result.centre[0])  # fmt: skip
        reinitialised = False
        if monitor.due():
            found = monitor.choose(self._redetect(frame))
            tracked = result.quality["fit_score"]
            if found is not None and monitor.accepts(found.score, tracked, monitor.cost(found)):
                new_state, result = self._track_frame(
                    HandState.from_pose(found.pose, self.shape), frame, position
                )
                monitor.recovered(result.centre[0])
                reinitialised = True
            else:
                monitor.rejected()
        lost = monitor.lost
        flags = result.flags + tuple(
            name for name, on in (("lost", lost), ("reinitialised", reinitialised)) if on
        )
        version = 0 if self.calibrator is None else self.calibrator.version
        quality = {**result.quality, "lost": int(lost), "reinitialised": int(reinitialised),
                   "shape_version": version}  # fmt: skip
        conf = confidence.keypoint_confidence(result.support, lost=lost,
                                              no_data=bool(quality["no_data"]),
                                              low_quality=bool(quality["low_quality"]))  # fmt: skip
        result = dataclasses.replace(result, quality=quality, flags=flags, confidence=conf)
        if self.calibrator is not None:
            new_state = self._calibrate(new_state, result, self.last_observation)
        return new_state, result

    def _redetect(self, frame):
        """The detector on ``frame`` with the subject's shape, the recent frames' motion and
        where the hand was last seen well (``jaxhand.detect.detections``): its detections."""
        from jaxhand.detect import detections

        return detections(frame, self.intrinsics, shape=self.shape, limits=self.limits,
                      config=self.config.detect, segment=self.config.segment,
                      motion=self.monitor.motion(), near=self.monitor.near())  # fmt: skip

    def _track_frame(self, state: HandState, frame, position: int | None):
        """:meth:`step` without the loss monitor: segmentation, device step, quality."""
        t0 = time.perf_counter()
        # 1. host: the previous pose moved by the motion model, the frame segmented around it
        prev = state.predicted(self.config.prediction)
        seg = self._segment(frame, prev.centre[0], palm_axis(prev))
        obs = self._held_ball(seg, prev)  # the held ball rides with the pose the step starts from
        self.last_observation = obs
        t1 = time.perf_counter()
        # 2. device: the discrete search, then the continuous refinement (``jaxhand.step``)
        dev = device_step(prev, state.angles, obs, self.shape, self.limits,
                          self.intrinsics, self.config.step, state.parts,
                          jnp.float32(self.rest_twist))  # fmt: skip
        out = jax.device_get(dev)
        t2 = time.perf_counter()
        # 3. host: how well the pose explains the frame's hand points and silhouette
        n_points, outlier, residual, support = self._fit_quality(seg, frame, out.parts)
        off = off_silhouette(out.parts, self.shape, seg.region_mask | seg.hand_mask,
                             self.intrinsics)  # fmt: skip
        t3 = time.perf_counter()
        # 4. bookkeeping: the frame's result, the next state
        no_data = bool(out.no_data)
        low = bool(no_data or not outlier <= self.config.low_quality_outlier_share)
        quality = {
            "n_points": n_points,
            "outlier_share": outlier,
            "mean_residual_mm": residual,
            "log_joint": float(out.log_joint),
            "no_data": int(no_data),
            "collision_ran": int(bool(out.collision_ran)),
            "refined": int(bool(out.refined)),
            "refine_cost_before": float(out.refine_cost_before),
            "refine_cost": float(out.refine_cost),
            "ball_held": int(self.ball.held),
            "low_quality": int(low),
            "host_ms": 1e3 * ((t1 - t0) + (t3 - t2)),
            "device_ms": 1e3 * (t2 - t1),
            "segment_flags": " ".join(seg.flags),
            "off_silhouette": off,
            "fit_score": (1.0 if not np.isfinite(outlier) else outlier) + off,
            "lost": 0,
            "reinitialised": 0,
            "shape_version": 0,
        }
        flags = tuple(
            name for name, on in (("no_data", no_data), ("collision_corrected",
                                  bool(out.collision_ran)), ("refined", bool(out.refined)),
                                  ("low_quality", low)) if on
        )  # fmt: skip
        centre, rotation = np.asarray(out.parts.centre), np.asarray(out.parts.rotation)
        result = FrameResult(
            position=-1 if position is None else position,
            frame=int(frame.index),
            time=float(frame.timestamp),
            centre=centre,
            rotation=rotation,
            keypoints=np.asarray(out.keypoints),
            angles=np.asarray(out.angles),
            valid=np.asarray(out.valid),
            arm=np.asarray(seg.observation.arm, float),
            quality=quality,
            flags=flags,
            ball=np.full(4, np.nan) if self.ball.ball is None else self.ball.ball.copy(),
            ball_seen=seg.ball is not None,
            support=support,
        )
        velocity = palm_velocity(centre[0], state.parts.centre[0], no_data)
        return HandState(dev.parts, dev.angles, velocity), result  # stays on the device

    def _fit_quality(self, seg, frame, parts: H.PartPoses):
        """(hand pixels, outlier share, mean residual mm, part support (16,)) of ``parts``
        against the frame's hand pixels: the share farther than ``evaluate.OUTLIER_MM`` from
        the model (Fig. 3.1), the mean distance (NaN without hand pixels) and each part's
        support (``jaxhand.confidence``)."""
        rows, cols = np.nonzero(seg.hand_mask & (frame.depth_mm > 0))  # hand pixels only
        points = backproject(cols, rows, frame.depth_mm[rows, cols], self.intrinsics)
        if not len(points):
            return 0, float("nan"), float("nan"), np.zeros(H.N_PARTS)
        parts = H.PartPoses(np.asarray(parts.centre), np.asarray(parts.rotation))
        each = part_distances(points, parts, self.shape)  # (N, 16)
        support = confidence.support_from_distances(each, parts, self.shape, self.intrinsics)
        dist = np.abs(each.min(axis=1))
        outlier = float(np.mean(dist > evaluate.OUTLIER_MM))
        return int(len(points)), outlier, float(np.mean(dist)), support

    # ------------------------------------------------------------------ a recording

    def track(
        self, recording, *, state: HandState | None = None, start: int = 0, stop: int | None = None
    ) -> Iterator[FrameResult]:
        """Yield a :class:`FrameResult` for each frame ``start`` ≤ position < ``stop``.

        Without ``state`` the tracker starts from the recording's ``init.json`` (which must
        describe frame ``start``'s hand) after training the skin model.
        """
        if state is None:
            state = self.prepare(recording)
        elif self.segmenter is None or self.intrinsics != recording.intrinsics:
            self._new_segmenter(recording.intrinsics, state.parts.centre[0])
            if self.calibrator is None:
                self._new_calibrator()
            self.segmenter.last_hand_point = np.asarray(state.parts.centre[0], float)
        stop = len(recording) if stop is None else min(stop, len(recording))
        for position in range(start, stop):
            state, result = self.step(state, recording[position], position=position)
            yield result
