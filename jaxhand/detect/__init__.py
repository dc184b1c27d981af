"""Detection: the hand's pose from one depth frame alone, to start tracking and to recover.

``detect(frame, intrinsics)`` finds the candidate hands (``candidates``), searches each one's
pose from many starts (``palm``, ``library``, ``search``) and returns the best
(:class:`Detection`); ``detector`` holds the pipeline.
"""

from jaxhand.detect.candidates import Candidate, CandidateConfig, hand_candidates
from jaxhand.detect.detector import DetectConfig, Detection, detect, detections

__all__ = [
    "Candidate",
    "CandidateConfig",
    "DetectConfig",
    "Detection",
    "detect",
    "detections",
    "hand_candidates",
]
