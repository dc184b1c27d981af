"""Everything that configures a tracking run, in one frozen, hashable object recorded in
``run.json``: the device step's static configuration, the host segmentation's, and the tracker's
own (shape calibration, skin training, motion model, quality threshold, seed)."""

from __future__ import annotations

import dataclasses

from jaxhand.calibrate import CalibrationConfig
from jaxhand.detect.detector import DetectConfig
from jaxhand.hypotheses import HypothesisConfig
from jaxhand.recovery import RecoveryConfig
from jaxhand.segment import SegmentConfig
from jaxhand.step import StepConfig

__all__ = ["TrackerConfig"]


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Everything that configures a run (frozen, hashable; recorded in ``run.json``). The
    defaults are the best configuration we have measured (README); ``TrackerConfig.thesis()``
    is the thesis's (max-sum alone, no motion model), for comparison.

    ``step``: hypotheses (counts and ranges), evidence σs and patches, compatibility σs and
    windows, collision correction, and the continuous refinement (``refinement``, ``refine``:
    ``jaxhand.refine``) — the device step's static configuration (``StepConfig``);
    ``segment``: the host segmentation's parameters; ``fit_shape``: calibrate the hand's
    proportions from the initial keypoints; ``skin_training_frames``: frames used to train the
    skin model before tracking (§2.8); ``low_quality_outlier_share``: frames whose outlier share
    exceeds it are flagged ``low_quality``; ``seed``: the host RANSAC's random seed (reseeded
    per frame from it and the frame's index, so that a resumed run repeats an uninterrupted one).
    ``prediction``: constant-velocity motion model (beyond the thesis, which centres everything
    on the previous frame): the previous pose and the hand point are moved by ``prediction`` ×
    the palm's last displacement before the hypotheses are drawn around them (0 = the thesis;
    1 = full constant velocity; in between, a damped prediction). The unmoved previous pose
    stays the refinement's second start (``device_step``'s ``anchor``) and the predicted one is
    its third, so a prediction the data do not confirm is dropped instead of feeding itself;
    a frame without data keeps that pose and sets the velocity to zero; the velocity is capped
    at ``MAX_MOVE_MM`` per frame (3 m/s at 30 frames/s).
    ``detect``: the detector that finds the start of a recording without ``init.json``
    (``jaxhand.detect``), its cue to the moving hand taken from the first
    ``detect_motion_frames`` frames (10 of them, evenly spaced); ``recovery``: loss detection
    and re-initialisation by that detector while tracking (``jaxhand.recovery``; the thesis had
    none). ``calibration``: the hand's shape fitted to the depth data while tracking
    (``jaxhand.calibrate``; a ``CalibrationConfig``, or its mode "off", "initial", "online").
    """

    step: StepConfig = StepConfig()
    segment: SegmentConfig = SegmentConfig()
    fit_shape: bool = True
    skin_training_frames: int = 30
    low_quality_outlier_share: float = 0.5
    prediction: float = 1.0
    seed: int = 0
    detect: DetectConfig = DetectConfig()
    detect_motion_frames: int = 30
    recovery: RecoveryConfig = RecoveryConfig()
    calibration: CalibrationConfig = CalibrationConfig()

    def __post_init__(self) -> None:
        if isinstance(self.calibration, str):  # the mode alone: the rest at its defaults
            object.__setattr__(self, "calibration", CalibrationConfig(mode=self.calibration))
        if not 0.0 <= self.prediction <= 1.0:
            raise ValueError(f"prediction must be in [0, 1], got {self.prediction}")

    @classmethod
    def thesis(cls, **kwargs) -> TrackerConfig:
        """The thesis's configuration: max-sum alone (``StepConfig.thesis()``), no motion model;
        ``kwargs`` set other fields (a given ``step`` loses its refinement)."""
        step = dataclasses.replace(kwargs.pop("step", StepConfig()), refinement=False)
        defaults = {
            "prediction": 0.0,
            "recovery": RecoveryConfig(enabled=False),
            "calibration": CalibrationConfig(mode="off"),
        }
        return cls(step=step, **{**defaults, **kwargs})

    @classmethod
    def with_hypotheses(
        cls, n_directions: int, n_twists: int, n_positions: int, *, thesis: bool = False,
        **kwargs,
    ) -> TrackerConfig:  # fmt: skip
        """The default configuration (``thesis``: the thesis's) with other hypothesis counts
        (e.g. small N for tests); ``kwargs`` set other fields."""
        hyp = HypothesisConfig(
            n_directions=n_directions, n_twists=n_twists, n_positions=n_positions
        )
        base = cls.thesis(**kwargs) if thesis else cls(**kwargs)
        return dataclasses.replace(base, step=dataclasses.replace(base.step, hypotheses=hyp))

    def with_self_occlusion(self, margin_mm: float | None = None) -> TrackerConfig:
        """This configuration with the evidence's self-occlusion labelling on
        (``EvidenceConfig.self_occlusion``; ``margin_mm`` None keeps its margin)."""
        ev = self.step.evidence
        margin = ev.self_occlusion_margin_mm if margin_mm is None else float(margin_mm)
        ev = dataclasses.replace(ev, self_occlusion=True, self_occlusion_margin_mm=margin)
        return dataclasses.replace(self, step=dataclasses.replace(self.step, evidence=ev))

    def to_dict(self) -> dict:
        return _asdict(self)


def _asdict(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _asdict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_asdict(x) for x in obj]
    return obj
