"""jaxhand: markerless hand and arm motion capture from RGB-D video.

The method is Bore & Holmquist (2012): skin and depth segmentation of the arm, a two-cylinder arm
fit, a redundant 16-part hand model tracked by max-sum belief propagation, in JAX.

Modules, in the order data flows through them:
``camera`` (intrinsics, projection), ``io`` (recordings), ``rotations``, ``hand`` (model and
kinematics), ``fit`` (kinematic pose and proportions from keypoints), then segmentation, the
JAX step, writers and evaluation as they are added.
"""

from jaxhand import camera, hand, rotations
from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.hand import HandShape, JointLimits, KinematicPose, PartPoses

__version__ = "0.1.0"

__all__ = [
    "HandShape",
    "Intrinsics",
    "JointLimits",
    "KINECT_V1",
    "KinematicPose",
    "PartPoses",
    "camera",
    "hand",
    "rotations",
    "__version__",
]
