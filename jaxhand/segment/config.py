"""The host segmentation's settings (:class:`SegmentConfig`): the thesis's steps, then ours.

Lengths in mm (converted to pixels at each frame's depth). The fields of the thesis's steps
(Algorithm 3 steps 2–7, §2.2–2.3) come first, grouped by step; small choices of ours inside a
step are marked "ours". Each rule we added beyond the thesis has its own field: a small frozen
dataclass (None: the rule is off) or a bool for a rule without settings. What each rule does:
:mod:`.rules`, :mod:`.follow`, :mod:`.calibrate`, :mod:`.ball`; what each was measured to fix:
``docs/segment_rules.md``.
"""

from __future__ import annotations

import dataclasses

from jaxhand.observation import DEFAULT_CROP_SIZE
from jaxhand.segment.arm import ArmModel
from jaxhand.segment.ball import BallConfig
from jaxhand.settings import replace_nested

__all__ = [
    "Calibration",
    "HandPointFollow",
    "PalmCutCheck",
    "SegmentConfig",
    "TableRescue",
    "WristInPalm",
]


@dataclasses.dataclass(frozen=True)
class PalmCutCheck:
    """Rule ``arm_cuts_palm`` (:func:`.rules.palm_cut`): an arm fit whose wrist cut keeps less
    than ``keep`` of the hand-point ball's pixels is not trusted; the ball is the hand."""

    keep: float = 0.6

    def __post_init__(self) -> None:
        if not 0.0 < self.keep <= 1.0:
            raise ValueError(f"PalmCutCheck.keep is a share in (0, 1], got {self.keep} "
                             "(arm_cuts_palm=None turns the rule off)")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class WristInPalm:
    """Rule ``wrist_in_palm`` (:func:`.rules.wrist_in_palm`): a trusted fit whose wrist lies more
    than ``slack_mm`` nearer the hand point than the arm's palm offset is cut that offset
    behind the hand point instead."""

    slack_mm: float = 15.0


@dataclasses.dataclass(frozen=True)
class TableRescue:
    """Rule ``table_rescue`` (:func:`.rules.table_touching`): table-plane pixels more than
    ``above_plane_mm`` above the plane and connected to the hand are given back to it (fingers
    resting on the table); searched within ``window_mm`` of the hand's bounding box."""

    above_plane_mm: float = 4.0
    window_mm: float = 40.0

    def __post_init__(self) -> None:
        if not self.above_plane_mm > 0:
            raise ValueError(f"TableRescue.above_plane_mm must be positive, got "
                             f"{self.above_plane_mm} (table_rescue=None turns it off)")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Rule ``calibration`` (:mod:`.calibrate`): with init keypoints, the arm's lengths scale by
    the hand's length over the default (clipped to ``hand_ratio``), and the forearm length is
    refitted up to ``refits`` times from the init wrist when that is within ``forearm_ratio``
    of the model's."""

    hand_ratio: tuple[float, float] = (0.75, 1.25)
    forearm_ratio: tuple[float, float] = (0.75, 1.25)
    refits: int = 2


@dataclasses.dataclass(frozen=True)
class HandPointFollow:
    """Rule "hand point follows the data" (:mod:`.follow`, no tracker or no arm): the mean shift
    over the region stops after ``iterations`` or once it moves less than ``settled_mm``."""

    iterations: int = 8
    settled_mm: float = 0.5


@dataclasses.dataclass(frozen=True)
class SegmentConfig:
    """Parameters of the host segmentation (module doc); lengths in mm."""

    # step 2, table plane (§2.2.1; the minimum area, which keeps a palm from being the table, ours)
    remove_plane: bool = True
    plane_threshold_mm: float = 10.0
    plane_min_area_mm2: float = 5.0e4
    plane_iterations: int = 256
    # ours: the table is looked for within this distance of the hand point (the floor or a wall
    # may be the largest plane in view); None: the largest plane in the whole image
    plane_near_mm: float | None = 500.0
    # step 3, skin (§2.2.1, eq. 2.1): squared Mahalanobis threshold (13.8 = 99.9 % of the model)
    skin_threshold: float = 13.8
    skin_close_px: int = 1  # ours: a closing of the skin mask against sensor-noise pinholes
    skin_patch_mm: float = 100.0  # training patch radius: the whole hand around the palm (ours)
    # seed pixel near the hand point (ours: the thesis seeded at the Kinect hand point, §2.1)
    seed_search_mm: float = 80.0
    seed_depth_gate_mm: float = 120.0
    # step 4, depth segmentation (§2.2.2; branching, a tree of patches, is ours: .region)
    patch_radius_mm: float = 60.0
    patch_tau_mm: float | None = None
    min_arc_mm: float = 8.0
    max_path_mm: float = 650.0  # palm offset + forearm + upper arm, with a margin
    max_patches: int = 150
    branching: bool = True
    # step 5, normals (§2.3.1), on a random subset of fit_points region points (ours)
    normal_k: int = 5
    normal_gate_mm: float = 200.0
    fit_points: int = 3000
    # step 6, arm (§2.3.2)
    arm: ArmModel = ArmModel()
    ransac_batch: int = 256
    ransac_batches: int = 4  # without a previous fit; with one, a single batch
    straight_from_shoulder: bool = False  # ours: a straight arm's elbow from the last shoulder
    # step 7, hand pixels; max_hand_mm / 2 is also the ball arm_cuts_palm compares a cut with
    max_hand_mm: float = 230.0
    # ours: without a trusted arm fit the hand is the region within this distance of the hand
    # point, the palm's centre: far enough for an open hand's fingertips (max_hand_mm less the
    # palm offset); None: max_hand_mm / 2
    hand_ball_mm: float | None = 190.0
    crop_size: int = DEFAULT_CROP_SIZE
    min_hand_points: int = 20
    # added rules (ours; False or None: off, as the thesis)
    skin_near_hand: bool = True  # skin within max_hand_mm / 2 of the hand point joins the region
    arm_along_hand: bool = True  # an arm fit against the tracked hand's axis is not trusted
    arm_cuts_palm: PalmCutCheck | None = PalmCutCheck()
    wrist_in_palm: WristInPalm | None = WristInPalm()
    arm_retry: bool = True  # a failed arm fit is tried once more from next_hand_point
    table_rescue: TableRescue | None = TableRescue()
    calibration: Calibration | None = Calibration()
    follow: HandPointFollow = HandPointFollow()
    find_ball: bool = True  # the reaching task's ball near the hand (.ball)
    ball: BallConfig = BallConfig()

    def replace(self, **changes) -> SegmentConfig:
        """This configuration with fields changed: whole fields (``arm_retry=False``,
        ``wrist_in_palm=None``) or a rule's field, ``rule__field=value`` (``wrist_in_palm__slack_mm
        =10.0``; a rule that is off starts from its defaults)."""
        return replace_nested(self, **changes)

    @classmethod
    def thesis(cls, **changes) -> SegmentConfig:
        """The thesis's segmentation: every added rule off (the hand point still follows the data
        without a tracker: the thesis had the Kinect's hand point, §2.1); ``changes`` as
        :meth:`replace`."""
        off = cls(skin_near_hand=False, arm_along_hand=False, arm_cuts_palm=None,
                  wrist_in_palm=None, arm_retry=False, table_rescue=None, calibration=None,
                  find_ball=False, plane_near_mm=None, hand_ball_mm=None)  # fmt: skip
        return off.replace(**changes)
