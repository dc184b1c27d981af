"""Continuous refinement of the max-sum result (past the hypothesis grid, the thesis's §4).

The thesis found its poses right but the fit "often slightly off": the hypotheses are a grid
around the previous frame, and a finer grid costs N². After max-sum and collision correction the
chosen configuration is therefore refined continuously: the kinematic hand (wrist, palm
rotation, 21 free joint angles; ``parameters``) fitted by Levenberg–Marquardt (``solve``) from
the best of several starts (``starts``) to a robust sum of squares (``objective``) of

* data terms (``data_terms``): hand points to the model's surfaces, rendered against observed
  depth, the model's axes on the hand's silhouette — read from the frame by ``data``;
* priors (``priors``): joint limits, the step from the previous frame, the thumb's twist
  against the calibration's, the DIP–PIP coupling, neighbouring fingers not passing through
  each other;
* the held object (``contact``): a hidden digit of a hand holding a ball touches it and keeps
  its posture.

Each term has its own settings in ``RefineConfig`` (``config``); a term set to None is off. The
hand's shape is the tracker's and is not refined. What each rule was measured to do:
docs/refine_history.md."""

from jaxhand.refine.config import (
    CollisionTerm,
    ContactTerm,
    ContourTerm,
    CouplingTerm,
    DataConfig,
    DepthTerm,
    HeldPosture,
    LimitsTerm,
    PointsTerm,
    RefineConfig,
    SilhouetteTerm,
    StartSearch,
    TemporalTerm,
    ThumbTwistTerm,
)
from jaxhand.refine.contact import opposed
from jaxhand.refine.context import Prior
from jaxhand.refine.data import Data, occluded_share, sample_data, visible_share
from jaxhand.refine.geometry import (
    axis_samples,
    contour_samples,
    forearm_distance,
    model_depth,
    part_distance,
)
from jaxhand.refine.objective import residuals
from jaxhand.refine.parameters import DIGIT_FREE, open_angles, params_from, pose_of
from jaxhand.refine.solve import RefineOutput, refine

__all__ = [
    "DIGIT_FREE",
    "CollisionTerm",
    "ContactTerm",
    "ContourTerm",
    "CouplingTerm",
    "Data",
    "DataConfig",
    "DepthTerm",
    "HeldPosture",
    "LimitsTerm",
    "PointsTerm",
    "Prior",
    "RefineConfig",
    "RefineOutput",
    "SilhouetteTerm",
    "StartSearch",
    "TemporalTerm",
    "ThumbTwistTerm",
    "axis_samples",
    "contour_samples",
    "forearm_distance",
    "model_depth",
    "occluded_share",
    "open_angles",
    "opposed",
    "params_from",
    "part_distance",
    "pose_of",
    "refine",
    "residuals",
    "sample_data",
    "visible_share",
]
