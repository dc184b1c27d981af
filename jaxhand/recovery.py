"""Losing the hand and finding it again: loss detection and re-initialisation while tracking.

    each tracked frame ─► its fit score (outlier share + off-silhouette share, the detector's
        ``score``; ``detect.fit_shares``) ─► :class:`LossMonitor`: ``lost_after`` poor frames
        in a row (score above ``poor_score``, or no data) and the hand is called lost
    while lost, at once, then ``retry_every`` frames after the last try, twice as long after
        each rejected try (up to ``max_retry_every``; reset by an accepted one): a long loss
        costs a detection now and then, not every frame
        ─► the detector on the frame (``jaxhand.detect``,
        the subject's shape, the motion of the last frames as the cue to the moving hand; the
        candidates within ``near_mm`` of the last well-fitting palm tried first, nearest
        first, whatever they move: a swinging arm moves more than the hand at its end)
        ─► of its detections the one of lowest score + (distance of its palm from the last
        well-fitting palm, at first the start's) / ``near_mm`` (a hand does not jump across
        the scene while lost; the other hand, the forearm or the head may fit a hand model as
        well as the hand)
        ─► accepted only when its score is itself good (below ``poor_score``) and that cost
        lower than the tracked pose's score by ``margin``; the tracker then steps the frame
        again from it

A tracked pose that slid off the hand explains little of the hand's pixels and puts model where
the silhouette is not, so the two shares (each 0 … 1) that judge a detection also judge the
tracker. But the tracker's segmentation follows its own pose, so a pose that slid off the hand
soon explains the pixels around it: a sudden loss is poor for a frame or two only, and one poor
frame is enough (``lost_after`` 1; ``docs/results.md`` has the measurement). A false alarm costs
one detection, never the pose: the acceptance rule keeps the tracked pose unless the detection
is better, and the retry interval grows. Slow drift, where the pose and its segmentation slide
together, keeps a fair score and is not caught. Frames from the loss to the recovery are flagged
``lost``; the frame re-initialised is flagged ``reinitialised``; nothing is filled in between.
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

__all__ = ["LossMonitor", "RecoveryConfig", "displaced"]


@dataclasses.dataclass(frozen=True)
class RecoveryConfig:
    """Loss detection and re-initialisation (module doc). ``enabled`` False: losses are still
    flagged, never recovered. ``motion_frames``: recent depth frames kept for the motion cue."""

    enabled: bool = True
    poor_score: float = 0.6
    lost_after: int = 1
    retry_every: int = 3
    max_retry_every: int = 24
    margin: float = 0.1
    near_mm: float = 500.0
    motion_frames: int = 8

    def __post_init__(self) -> None:
        if self.lost_after < 1 or self.retry_every < 1 or self.motion_frames < 2:
            raise ValueError("lost_after and retry_every must be ≥ 1, motion_frames ≥ 2")
        if self.max_retry_every < self.retry_every:
            raise ValueError("max_retry_every must be ≥ retry_every")


class LossMonitor:
    """The tracker's memory of how the last frames fitted (host, per recording): the run of
    poor frames, whether the hand is lost and since when a re-detection was last tried, and the
    last ``motion_frames`` depth images (for ``detect.candidates.motion_map``)."""

    def __init__(self, config: RecoveryConfig | None = None) -> None:
        self.config = RecoveryConfig() if config is None else config
        self.poor_run = 0
        self.lost = False
        self.since_try = self.config.max_retry_every  # the first loss is tried at once
        self.interval = self.config.retry_every
        self.last_good_palm: np.ndarray | None = None
        self.depths: collections.deque = collections.deque(maxlen=self.config.motion_frames)

    def start(self, palm) -> None:
        """Tracking starts with the palm at ``palm`` (3,) mm (the given ``init.json``, or the
        detected start): the last palm known good until a frame fits well, so that a loss on
        the first frames is looked for near the start, not anywhere in the scene."""
        self.last_good_palm = np.asarray(palm, float)

    def observe(self, depth_mm) -> None:
        """Remember a frame's depth (H, W) mm for the motion cue."""
        self.depths.append(np.asarray(depth_mm, np.float32))

    def update(self, score: float, no_data: bool = False, palm=None) -> bool:
        """Account one tracked frame of fit ``score`` (NaN or ``no_data``: poor) and palm centre
        ``palm`` (3,) mm; True when the hand is lost after it."""
        poor = bool(no_data or not score <= self.config.poor_score)
        if not poor and palm is not None:
            self.last_good_palm = np.asarray(palm, float)
        self.poor_run = self.poor_run + 1 if poor else 0
        self.since_try += 1
        if self.poor_run >= self.config.lost_after:
            self.lost = True
        elif not poor:
            self.lost = False
        return self.lost

    def due(self) -> bool:
        """Whether a re-detection is due on this frame: lost, recovery on, and the retry
        interval passed since the last try (counted over all frames, lost or not, so that a
        hand that flickers between poor and fair frames costs no more detections than one
        lost for good)."""
        if self.lost and self.config.enabled and self.since_try >= self.interval:
            self.since_try = 0
            return True
        return False

    def accepts(
        self, detected_score: float, tracked_score: float, cost: float | None = None
    ) -> bool:
        """Whether a detection of ``detected_score`` (and :meth:`cost`, the score with the
        distance prior; default the score) replaces a tracked pose of ``tracked_score``: the
        detection itself good, and its cost lower than the tracked score by ``margin`` (a
        detection across the scene must explain the frame much better than the tracked pose)."""
        c = self.config
        cost = detected_score if cost is None else cost
        tracked = tracked_score if np.isfinite(tracked_score) else np.inf
        return bool(detected_score <= c.poor_score and cost + c.margin < tracked)

    def rejected(self) -> None:
        """A re-detection found nothing better: the next waits twice as long."""
        self.interval = min(2 * self.interval, self.config.max_retry_every)

    def recovered(self, palm=None) -> None:
        """The hand was found again (at ``palm``): the poor run ends."""
        self.poor_run, self.lost = 0, False
        self.interval = self.config.retry_every
        if palm is not None:
            self.last_good_palm = np.asarray(palm, float)

    def cost(self, detection) -> float:
        """A detection's score plus the distance of its palm from the last well-fitting palm
        over ``near_mm`` (module doc)."""
        if self.last_good_palm is None:
            return float(detection.score)
        from jaxhand.detect.detector import near_cost

        palm = np.asarray(detection.parts.centre)[0]
        return float(detection.score) + near_cost(palm, self.near())

    def near(self) -> tuple | None:
        """(last well-fitting palm (3,) mm, ``near_mm``): where the detector looks first while
        the hand is lost (``detect.detections``' ``near``); None before tracking starts."""
        if self.last_good_palm is None:
            return None
        return self.last_good_palm, self.config.near_mm

    def choose(self, found):
        """The detection of lowest :meth:`cost` of ``found`` (``jaxhand.detect.Detection``
        list), or None."""
        return min(found, key=self.cost) if found else None

    def replay(self, depth_mm, score: float, no_data: bool, reinitialised: bool, palm) -> None:
        """Account an already tracked frame as :meth:`jaxhand.tracker.Tracker.step` did (a
        resumed run), from what its quality.csv row says and its palm centre (3,) mm."""
        self.observe(depth_mm)
        if reinitialised:  # the frame was lost, a detection tried and accepted
            self.since_try = 0
            self.recovered(palm)
            return
        self.update(score, no_data, palm)
        if self.due():
            self.rejected()

    def motion(self):
        """The motion map of the remembered frames (None with fewer than two)."""
        from jaxhand.detect.candidates import motion_map

        return motion_map(self.depths) if len(self.depths) >= 2 else None


def displaced(parts, rng: np.random.Generator, offset_mm: float = 80.0, turn_deg: float = 45.0):
    """A forced loss (tests, ``benchmarks/recovery.py``): part poses ``parts`` turned
    ``turn_deg`` about a random axis through the palm centre and moved ``offset_mm`` in a random
    direction, drawn from ``rng``."""
    from jaxhand import hand as H

    c, R = np.asarray(parts.centre, float), np.asarray(parts.rotation, float)
    k = rng.normal(size=3)
    k /= np.linalg.norm(k)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = np.deg2rad(turn_deg)
    Q = np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K  # Rodrigues
    move = rng.normal(size=3)
    move *= offset_mm / np.linalg.norm(move)
    c2 = c[0] + (c - c[0]) @ Q.T + move
    return H.PartPoses(c2.astype(np.float32), (Q @ R).astype(np.float32))
