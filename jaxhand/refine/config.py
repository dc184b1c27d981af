"""The refinement's settings, one small frozen dataclass per objective term (hashable, static for
``jit``). Lengths in mm, angles in rad; every ``sigma`` is a residual's scale (its weight is
1/σ²) and every ``robust`` a Geman–McClure bound c in units of that σ (``robust.rho``). A term
whose field is None is off. Which term does what: ``jaxhand.refine`` and the term modules."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxhand.settings import replace_nested

__all__ = [
    "CollisionTerm",
    "ContactTerm",
    "ContourTerm",
    "CouplingTerm",
    "DataConfig",
    "DepthTerm",
    "HeldPosture",
    "LimitsTerm",
    "PointsTerm",
    "RefineConfig",
    "SilhouetteTerm",
    "StartSearch",
    "TemporalTerm",
    "ThumbTwistTerm",
]


def _positive(owner: str, **values) -> None:
    for name, v in values.items():
        if not v > 0:
            raise ValueError(f"{owner}.{name} must be positive, got {v}")


def _share(owner: str, name: str, v: float) -> None:
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"{owner}.{name} is a share: between 0 and 1, got {v}")


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """What the data terms read from the observation: ``n_points`` hand pixels sampled a frame
    (``seed`` fixes the draw), ``robust`` the data terms' bound c, and ``occluder_margin_mm`` how
    far in front of a model point the scene must lie to hide it (None: nothing hides the hand);
    ``hand_hides``: whether the hand's own pixels in front of a model digit count as hiding it
    (``data.visible_share``; False: the digit is misplaced, not hidden, and is free to move)."""

    n_points: int = 384
    seed: int = 0
    robust: float = 3.0
    occluder_margin_mm: float | None = 15.0
    hand_hides: bool = False

    def __post_init__(self) -> None:
        if self.n_points < 1:
            raise ValueError(f"DataConfig.n_points must be positive, got {self.n_points}")
        _positive("DataConfig", robust=self.robust)
        if self.occluder_margin_mm is not None:
            _positive("DataConfig", occluder_margin_mm=self.occluder_margin_mm)


@dataclasses.dataclass(frozen=True)
class PointsTerm:
    """Hand points to the model's surfaces (``data_terms.points``) or, nearer, to the forearm's
    stub behind the wrist: a cylinder along the arm fit's forearm (the palm's axis without one),
    ``forearm`` times the palm's half-breadth in radius, ``forearm_length`` palm lengths long
    (``forearm`` None: the hand alone)."""

    sigma_mm: float = 4.0
    forearm: float | None = 0.6
    forearm_length: float = 2.0

    def __post_init__(self) -> None:
        _positive("PointsTerm", sigma_mm=self.sigma_mm, forearm_length=self.forearm_length)
        if self.forearm is not None:
            _positive("PointsTerm", forearm=self.forearm)


@dataclasses.dataclass(frozen=True)
class DepthTerm:
    """Rendered against observed depth (``data_terms.depth``); ``occluded_robust`` the bound where
    the data lie in front of the model (``DataConfig.robust`` makes the term symmetric)."""

    sigma_mm: float = 6.0
    occluded_robust: float = 1.0

    def __post_init__(self) -> None:
        _positive("DepthTerm", sigma_mm=self.sigma_mm, occluded_robust=self.occluded_robust)


@dataclasses.dataclass(frozen=True)
class SilhouetteTerm:
    """The model's axis points on the hand's silhouette (``data_terms.silhouette``)."""

    sigma_mm: float = 4.0

    def __post_init__(self) -> None:
        _positive("SilhouetteTerm", sigma_mm=self.sigma_mm)


@dataclasses.dataclass(frozen=True)
class ContourTerm:
    """The model's occluding contour on the hand's silhouette (``data_terms.contour``)."""

    sigma_mm: float = 4.0

    def __post_init__(self) -> None:
        _positive("ContourTerm", sigma_mm=self.sigma_mm)


@dataclasses.dataclass(frozen=True)
class LimitsTerm:
    """How far each angle lies outside its joint limits (``priors.limits``)."""

    sigma: float = float(np.deg2rad(2.0))

    def __post_init__(self) -> None:
        _positive("LimitsTerm", sigma=self.sigma)


@dataclasses.dataclass(frozen=True)
class TemporalTerm:
    """The pose against the previous frame's (``priors.temporal``): wrist, palm rotation, and the
    free angles bounded at ``angle_robust`` (None: unbounded, quadratic)."""

    wrist_sigma_mm: float = 30.0
    rotation_sigma: float = float(np.deg2rad(20.0))
    angle_sigma: float = float(np.deg2rad(15.0))
    angle_robust: float | None = 2.0

    def __post_init__(self) -> None:
        _positive("TemporalTerm", wrist_sigma_mm=self.wrist_sigma_mm,
                  rotation_sigma=self.rotation_sigma, angle_sigma=self.angle_sigma)  # fmt: skip
        if self.angle_robust is not None:
            _positive("TemporalTerm", angle_robust=self.angle_robust)


@dataclasses.dataclass(frozen=True)
class CouplingTerm:
    """Each finger's DIP flexion against ``ratio`` times its PIP flexion (``priors.coupling``)."""

    ratio: float = 2.0 / 3.0
    sigma: float = float(np.deg2rad(10.0))

    def __post_init__(self) -> None:
        if not 0.0 <= self.ratio <= 1.0:
            raise ValueError(f"CouplingTerm.ratio is DIP over PIP flexion: in [0, 1], got "
                             f"{self.ratio}")  # fmt: skip
        _positive("CouplingTerm", sigma=self.sigma)


@dataclasses.dataclass(frozen=True)
class CollisionTerm:
    """Neighbouring digits do not pass through each other (``priors.collision``): each pair of
    links of ``priors.COLLISION_PAIRS`` overlapping by more than ``slack_mm`` (soft tissue gives
    a little where two fingers press together) costs the rest of the overlap over ``sigma_mm``;
    with ``thumb_palm`` (off by default; docs/refine_history.md), likewise the thumb's proximal
    and distal links inside the palm."""

    sigma_mm: float = 2.0
    slack_mm: float = 2.0
    thumb_palm: bool = False

    def __post_init__(self) -> None:
        _positive("CollisionTerm", sigma_mm=self.sigma_mm)
        if self.slack_mm < 0:
            raise ValueError(f"CollisionTerm.slack_mm must be ≥ 0, got {self.slack_mm}")


@dataclasses.dataclass(frozen=True)
class ThumbTwistTerm:
    """The thumb's CMC twist against the calibration's (``priors.thumb_twist``)."""

    sigma: float = float(np.deg2rad(10.0))

    def __post_init__(self) -> None:
        _positive("ThumbTwistTerm", sigma=self.sigma)


@dataclasses.dataclass(frozen=True)
class ContactTerm:
    """A hidden digit of a hand holding a ball touches it (``contact``): ``visible`` the visible
    share under which a digit counts as hidden, ``touch_mm`` how close to the ball's surface a
    fingertip touches it, ``reach_mm`` how close a hidden tip must be for the term to hold it,
    ``palm`` whether a hidden thumb also balances the palm the ball is held against."""

    sigma_mm: float = 5.0
    visible: float = 0.5
    touch_mm: float = 15.0
    reach_mm: float = 30.0
    palm: bool = True

    def __post_init__(self) -> None:
        _share("ContactTerm", "visible", self.visible)
        _positive("ContactTerm", sigma_mm=self.sigma_mm, touch_mm=self.touch_mm,
                  reach_mm=self.reach_mm)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class HeldPosture:
    """A held digit keeps its abduction and twist: their temporal scale is ``sigma`` (unbounded).
    Held are the digits the contact holds and, with ``hidden``, every hidden one. Needs the
    contact term (which finds the hidden digits); without it this is off."""

    sigma: float = float(np.deg2rad(1.0))
    hidden: bool = True

    def __post_init__(self) -> None:
        _positive("HeldPosture", sigma=self.sigma)


@dataclasses.dataclass(frozen=True)
class StartSearch:
    """Where the solve starts (``starts``): the max-sum result or, when lower in cost, the
    previous pose (``from_previous``) or the previous pose moved by the motion model
    (``from_predicted``); that start turned about its wrist by ± each of ``turns`` (rad)
    about its palm's normal (None: not turned); then each digit from the other start
    (``digit_starts``); then the four fingers together at each flexion of
    ``levels`` (``fingers_together``) and each digit at each (``reopen``; not a digit whose
    occluded share exceeds ``reopen_occluded``), the thumb's MCP and IP alone
    (``thumb_distal``), and each finger at each level and each MCP abduction of
    ``abductions`` (rad; None: none). ``shifts_mm``: the whole-pose start is also tried moved
    by ± each distance (mm) along each palm axis. A digit candidate (steps 2 and 3) is kept
    only where it lowers the objective by more than ``margin`` (0: by anything; a margin keeps
    a near tie from flipping a digit). ``shifts_mm``, ``turns``, ``fingers_together`` and
    ``margin`` are off by default (measured in docs/refine_history.md)."""

    from_previous: bool = True
    from_predicted: bool = True
    digit_starts: bool = True
    reopen: bool = True
    levels: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9, 1.2)
    reopen_occluded: float | None = 0.5
    thumb_distal: bool = True
    fingers_together: bool = False
    abductions: tuple[float, ...] | None = (-0.35, 0.0, 0.35)
    shifts_mm: tuple[float, ...] | None = None
    turns: tuple[float, ...] | None = None
    margin: float = 0.0

    def __post_init__(self) -> None:
        if not self.margin >= 0:
            raise ValueError(f"StartSearch.margin must be ≥ 0, got {self.margin}")
        if self.reopen_occluded is not None:
            _share("StartSearch", "reopen_occluded", self.reopen_occluded)
        if self.shifts_mm is not None and not all(d > 0 for d in self.shifts_mm):
            raise ValueError(f"StartSearch.shifts_mm must be positive, got {self.shifts_mm}")
        if self.turns is not None and not all(a > 0 for a in self.turns):
            raise ValueError(f"StartSearch.turns must be positive, got {self.turns}")


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """The refinement: ``steps`` Levenberg–Marquardt iterations (a fixed budget, so the step
    compiles once), the data it samples, each term's settings (None: the term is off) and the
    search over starts."""

    steps: int = 8
    data: DataConfig = DataConfig()
    points: PointsTerm = PointsTerm()
    depth: DepthTerm = DepthTerm()
    silhouette: SilhouetteTerm = SilhouetteTerm()
    contour: ContourTerm | None = None
    limits: LimitsTerm = LimitsTerm()
    temporal: TemporalTerm = TemporalTerm()
    coupling: CouplingTerm | None = CouplingTerm()
    collision: CollisionTerm | None = CollisionTerm()
    thumb_twist: ThumbTwistTerm | None = ThumbTwistTerm()
    contact: ContactTerm | None = ContactTerm()
    held: HeldPosture | None = HeldPosture()
    starts: StartSearch = StartSearch()

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"RefineConfig.steps must be positive, got {self.steps}")

    def replace(self, **changes) -> RefineConfig:
        """This configuration with fields of its terms changed: ``term__field=value`` (e.g.
        ``data__n_points=256``, ``starts__reopen=False``; a term that is off starts from its
        defaults) or whole fields (``contact=None``)."""
        return replace_nested(self, **changes)
