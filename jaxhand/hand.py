"""The hand model of §2.4: shape, joint limits, poses and kinematics of the 16 parts.

Parts, tree, joints and keypoints are the static ``topology`` (re-exported here). Each part has
a 6-DoF pose in the camera frame, mm: a centre and a rotation R (§2.4.1); its axis R[:, 0] points
away from the palm, its dorsal normal is R[:, 2]. Fingers are cylinders of length L and radius ρ
centred on the pose; a distal part runs from its joint to the fingertip, its last ρ a
hemispherical cap. The palm is an ellipsoid with semi-axes ``palm_axes`` cut by the planes
x = ±L_palm/2 of its frame: the wrist on the proximal plane, the knuckles on the distal edge.

Kinematic pose (the 24-DoF model of §2.4, redundant-model edition): of the thesis's 19 links, the
four finger metacarpals, which carry no joint DoF, are merged into the palm (§2.4.1), one rigid
part with the wrist's 6 DoF; the thumb metacarpal stays a part. All three angles (f, a, t) of
the 15 joints are stored, so that inverse kinematics of any 16 part poses is exact; the
anatomical DoF are ``FREE_DOF``: finger MCP flexion + abduction, PIP and DIP flexion; thumb CMC
flexion + abduction + twist (opposition needs the metacarpal's axial rotation, which the
thesis's 2-DoF CMC cannot express), MCP and IP flexion. Wrist 6 + 16 + 5 = 27 free DoF; the
other angles are kept near zero by the joint limits, not removed.

Keypoints (21, MediaPipe order): a joint is the midpoint of the parent's joint point (its distal
end, or the palm's attachment point) and the child's proximal end, which coincide for a
kinematic pose; a tip is a distal part's distal end; the wrist is the palm's proximal end. A
left hand mirrors the attachments across the palm's x–z plane and negates abduction and twist
inside the kinematics (frames stay right-handed), so that an angle means the same motion on
both hands: abduction positive towards the thumb (radial), flexion towards the palm.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import rotations as rot
from jaxhand.topology import (  # noqa: F401 (re-exported: the hand's static structure)
    ANGLE_COLUMNS,
    ANGLE_KINDS,
    BONES,
    DISTAL_PARTS,
    FINGER_KEYPOINTS,
    FINGER_PARTS,
    FINGERS,
    FREE_DOF,
    JOINT_LABELS,
    JOINT_NAMES,
    KEYPOINT_NAMES,
    N_JOINTS,
    N_KEYPOINTS,
    N_PARTS,
    PARENT,
    PART_NAMES,
    TIP_KEYPOINTS,
    angles_from_free,
    free_angles,
)

# ----------------------------------------------------------------------------- anthropometry
#
# Segment lengths: Buchholz, Armstrong & Goldstein (1992), "Anthropometric data for describing the
# kinematics of the human hand", Ergonomics 35(3):261-273, Table 2: phalanx (joint-centre to
# joint-centre; distal: joint to tip) lengths as fractions of hand length HL (wrist crease to the
# middle fingertip). Hand length: about 190 mm for adult men and 175 mm for adult women (e.g.
# Pheasant & Haslegrave, "Bodyspace", 3rd ed. 2006, hand dimensions table; Greiner 1991, US Army
# hand anthropometry, Natick TR-92/011); we take HL = 185 mm. Breadths (finger breadth at the
# joints ≈ 0.1 HL at the proximal phalanx, hand breadth at the metacarpals ≈ 0.45 HL, hand
# thickness ≈ 0.16 HL) are rounded from the same tables; they set the radii below.

DEFAULT_HAND_LENGTH_MM = 185.0
_LENGTH_FRACTION = np.array([
    0.445,                  # palm: wrist to the middle MCP, HL minus the middle finger's digits
    0.251, 0.196, 0.158,    # thumb metacarpal, proximal, distal
    0.265, 0.143, 0.097,    # index
    0.277, 0.170, 0.108,    # middle
    0.259, 0.165, 0.107,    # ring
    0.206, 0.117, 0.093,    # little
])  # fmt: skip
_RADIUS_FRACTION = np.array([
    0.0,                    # palm: unused, see palm axes
    0.070, 0.060, 0.055,    # thumb
    0.050, 0.045, 0.040,    # index
    0.052, 0.046, 0.041,    # middle
    0.048, 0.043, 0.039,    # ring
    0.042, 0.038, 0.035,    # little
])  # fmt: skip
_BREADTH_FRACTION = 0.45
_THICKNESS_FRACTION = 0.16
# Joint points of each finger's first part on the palm, in the palm frame relative to the wrist:
# x (along the palm, fractions of HL), y (radial, fractions of hand breadth), z (dorsal,
# fractions of hand thickness). MCP row after the metacarpal length differences of Buchholz.
_ATTACH_X = np.array([0.12, 0.435, 0.445, 0.415, 0.375])
_ATTACH_Y = np.array([0.25, 0.33, 0.11, -0.11, -0.31])
_ATTACH_Z = np.array([-0.15, 0.0, 0.0, 0.0, 0.0])
_PALM_AXIS_X_FRACTION = 0.75  # ellipsoid semi-axis along x as a fraction of the palm length


def _side(handedness: str) -> float:
    """+1.0 for "right", -1.0 for "left"; ValueError otherwise."""
    if handedness not in ("right", "left"):
        raise ValueError(f"handedness must be 'right' or 'left', got {handedness!r}")
    return 1.0 if handedness == "right" else -1.0


class HandShape(eqx.Module):
    """Shape parameters of one subject's hand, in mm (a PyTree of arrays).

    ``lengths`` (16,): palm length (wrist to the middle finger's MCP) then each phalanx;
    ``radii`` (16,): cylinder radius of each phalanx (index 0 unused); ``palm_axes`` (3,):
    semi-axes of the palm ellipsoid; ``attachments`` (5, 3): joint point of each finger's first
    part in the palm frame, relative to the palm's centre; ``side`` () +1 for a right hand, -1
    for a left one (the sign of abduction and twist): an array, not a static field, so that one
    compilation serves both hands. Build one with :meth:`default` (or with ``handedness``,
    "right" or "left"); the arrays can be traced (calibration, refinement).
    """

    lengths: jax.Array
    radii: jax.Array
    palm_axes: jax.Array
    attachments: jax.Array
    side: jax.Array

    FIELDS = ("lengths", "radii", "palm_axes", "attachments")  # the sizes, in mm

    def __init__(self, lengths, radii, palm_axes, attachments, handedness="right", side=None):
        self.side = jnp.asarray(_side(handedness) if side is None else side, jnp.float32)
        self.lengths = lengths
        self.radii = radii
        self.palm_axes = palm_axes
        self.attachments = attachments

    @classmethod
    def default(
        cls,
        *,
        hand_length: float = DEFAULT_HAND_LENGTH_MM,
        scale: float = 1.0,
        handedness: str = "right",
        lengths: Mapping[str, float] | None = None,
        radii: Mapping[str, float] | None = None,
    ) -> HandShape:
        """Adult default proportions for a hand of ``hand_length`` × ``scale`` mm.

        ``lengths`` / ``radii`` override single parts by name, in mm, after scaling, e.g.
        ``HandShape.default(scale=1.1, lengths={"index_proximal": 47.0})``.
        """
        side = _side(handedness)
        if not scale > 0 or not hand_length > 0:
            raise ValueError("hand_length and scale must be positive")
        hl = hand_length * scale
        lens = _LENGTH_FRACTION * hl
        rads = _RADIUS_FRACTION * hl
        for table, values in ((lens, lengths), (rads, radii)):
            for name, value in (values or {}).items():
                if name not in PART_NAMES:
                    raise ValueError(f"unknown part {name!r}; parts are {', '.join(PART_NAMES)}")
                if not value > 0:
                    raise ValueError(f"{name}: size must be positive, got {value}")
                table[PART_NAMES.index(name)] = value
        breadth, thickness = _BREADTH_FRACTION * hl, _THICKNESS_FRACTION * hl
        palm_len = lens[0]
        attach = np.stack(
            [_ATTACH_X * hl * (palm_len / (_LENGTH_FRACTION[0] * hl)) - palm_len / 2,
             side * _ATTACH_Y * breadth,
             _ATTACH_Z * thickness],
            axis=-1,
        )  # fmt: skip
        axes = np.array([_PALM_AXIS_X_FRACTION * palm_len, breadth / 2, thickness / 2])
        return cls(
            lengths=jnp.asarray(lens, jnp.float32),
            radii=jnp.asarray(rads, jnp.float32),
            palm_axes=jnp.asarray(axes, jnp.float32),
            attachments=jnp.asarray(attach, jnp.float32),
            side=side,
        )

    @property
    def handedness(self) -> str:
        """The hand, "right" or "left", read from ``side`` (on the host: not inside ``jit``)."""
        return "right" if float(self.side) > 0 else "left"

    def to_dict(self) -> dict:
        """The four size arrays as lists of floats, mm (``FIELDS``; as run.json and
        calibration.json store a shape; ``side`` is the file's ``handedness``)."""
        return {k: np.asarray(getattr(self, k), float).tolist() for k in self.FIELDS}

    @classmethod
    def from_dict(cls, sizes: Mapping, handedness: str = "right", side=None) -> HandShape:
        """The shape :meth:`to_dict` wrote (``side``, when given, instead of ``handedness``)."""
        arrays = (jnp.asarray(sizes[k], jnp.float32) for k in cls.FIELDS)
        return cls(*arrays, handedness=handedness, side=side)

    def scaled(self, factor) -> HandShape:
        """The same proportions, every size multiplied by ``factor``."""
        return dataclasses.replace(
            self,
            lengths=self.lengths * factor,
            radii=self.radii * factor,
            palm_axes=self.palm_axes * factor,
            attachments=self.attachments * factor,
        )

    def bone_lengths(self) -> jax.Array:
        """(20,) lengths of the keypoint bones ``BONES`` implied by this shape, in mm."""
        wrist = jnp.array([-1.0, 0.0, 0.0]) * self.lengths[0] / 2
        palm_bones = jnp.linalg.norm(self.attachments - wrist, axis=-1)
        return jnp.concatenate([palm_bones, self.lengths[1:]])


# ----------------------------------------------------------------------------- joint limits


def _deg(x):
    return np.deg2rad(np.asarray(x, float))


class JointLimits(eqx.Module):
    """Valid kinematic angle ranges per joint (§2.6.7), radians: ``lo``, ``hi`` of shape (15, 3).

    Column order (flexion, abduction, twist); rows in joint order (``JOINT_LABELS``). The
    defaults are anatomical ranges for the free hand (Lee & Kunii 1995; Lin, Wu & Huang 2000,
    "Modeling the constraints of human hand motion"; Cobos et al. 2008) widened, as the thesis
    and Hamer et al. 2009 do, for a hand that holds an object: a little hyperextension and
    lateral play at every joint, a small twist allowance where the anatomy has none.
    """

    lo: jax.Array
    hi: jax.Array

    @classmethod
    def default(cls) -> JointLimits:
        # (flexion lo, hi), (abduction lo, hi), (twist lo, hi) in degrees
        thumb = [
            ((-30, 70), (-20, 80), (-110, 20)),  # CMC: abduction is radial spread from the palm
            ((-30, 90), (-20, 20), (-20, 20)),   # MCP
            ((-30, 100), (-15, 15), (-15, 15)),  # IP
        ]  # fmt: skip
        finger = [
            ((-45, 100), (-35, 35), (-15, 15)),  # MCP
            ((-15, 125), (-10, 10), (-10, 10)),  # PIP
            ((-25, 100), (-10, 10), (-10, 10)),  # DIP
        ]  # fmt: skip
        table = np.array(thumb + finger * 4, float)  # (15, 3, 2)
        return cls(lo=jnp.asarray(_deg(table[..., 0]), jnp.float32),
                   hi=jnp.asarray(_deg(table[..., 1]), jnp.float32))  # fmt: skip

    def distance(self, angles) -> jax.Array:
        """d_R(angle) of §2.6.7: how far each angle (…, 15, 3) lies outside its range (≥ 0)."""
        return jnp.maximum(self.lo - angles, 0.0) + jnp.maximum(angles - self.hi, 0.0)

    def contains(self, angles) -> jax.Array:
        return jnp.all((angles >= self.lo) & (angles <= self.hi), axis=(-1, -2))


# ----------------------------------------------------------------------------- poses


class PartPoses(eqx.Module):
    """Poses of the 16 parts in the camera frame: ``centre`` (…, 16, 3) mm, ``rotation``
    (…, 16, 3, 3). This is the redundant model's state (96 DoF, §2.4.1)."""

    centre: jax.Array
    rotation: jax.Array

    @property
    def axis(self) -> jax.Array:
        return self.rotation[..., :, 0]

    @property
    def normal(self) -> jax.Array:
        return self.rotation[..., :, 2]

    def euler(self) -> jax.Array:
        """(…, 16, 3) Euler angles (θ, φ, r) of each part."""
        return jnp.stack(rot.matrix_to_euler(self.rotation), axis=-1)

    @classmethod
    def from_euler(cls, centre, euler) -> PartPoses:
        euler = jnp.asarray(euler)
        return cls(
            jnp.asarray(centre), rot.euler_to_matrix(euler[..., 0], euler[..., 1], euler[..., 2])
        )


class KinematicPose(eqx.Module):
    """Kinematic hand pose: ``wrist`` (3,) position of the wrist keypoint (the palm's proximal
    end) in mm, ``palm_rotation`` (3, 3) the palm's orientation, ``angles`` (15, 3) (f, a, t) of
    each joint in radians, rows in ``JOINT_LABELS`` order (anatomical signs, see module doc)."""

    wrist: jax.Array
    palm_rotation: jax.Array
    angles: jax.Array

    @classmethod
    def rest(cls, wrist=(0.0, 0.0, 600.0), palm_rotation=None) -> KinematicPose:
        """A flat open hand (all angles zero, the thumb spread 40° and turned 60° to face the
        fingers) at ``wrist``, by default pointing up the image with the palm to the camera."""
        if palm_rotation is None:
            # axis towards -y (up the image), dorsal normal towards +z (away from the camera)
            palm_rotation = jnp.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        angles = jnp.zeros((N_JOINTS, 3)).at[0].set(jnp.deg2rad(jnp.array([10.0, 40.0, -60.0])))
        return cls(jnp.asarray(wrist, jnp.float32), jnp.asarray(palm_rotation, jnp.float32), angles)


def _side_signs(shape: HandShape) -> jax.Array:
    return jnp.array([1.0, shape.side, shape.side])


def palm_point(palm: PartPoses | tuple, local) -> jax.Array:
    """World position of points given in the palm frame relative to its centre."""
    c, R = (palm.centre, palm.rotation) if isinstance(palm, PartPoses) else palm
    return c + jnp.einsum("...ij,...kj->...ki", R, jnp.atleast_2d(local))


def forward(pose: KinematicPose, shape: HandShape) -> PartPoses:
    """Forward kinematics: kinematic pose -> the 16 part poses (camera frame, mm).

    Each child's rotation is R_parent · R(f, a, t) (§2.6.6) and its proximal end sits on the
    parent's joint point; the chains are run level by level, the five fingers batched.
    """
    angles = pose.angles * _side_signs(shape)
    K = rot.joint_to_matrix(angles[:, 0], angles[:, 1], angles[:, 2]).reshape(5, 3, 3, 3)
    Rp = pose.palm_rotation
    half = shape.lengths[0] / 2
    cp = pose.wrist + Rp[:, 0] * half
    L = shape.lengths[FINGER_PARTS]  # (5, 3)
    joint = cp + shape.attachments @ Rp.T  # (5, 3): joint points on the palm
    R = jnp.broadcast_to(Rp, (5, 3, 3))
    centres, rots = [], []
    for level in range(3):
        R = R @ K[:, level]
        axis = R[:, :, 0]
        centres.append(joint + axis * (L[:, level, None] / 2))
        rots.append(R)
        joint = joint + axis * L[:, level, None]
    centre = jnp.concatenate([cp[None], jnp.stack(centres, axis=1).reshape(15, 3)])
    rotation = jnp.concatenate([Rp[None], jnp.stack(rots, axis=1).reshape(15, 3, 3)])
    return PartPoses(centre, rotation)


def endpoints(parts: PartPoses, shape: HandShape) -> tuple[jax.Array, jax.Array]:
    """Proximal and distal end points (…, 16, 3) of each part's axis, mm."""
    half = (shape.lengths / 2)[:, None]
    return parts.centre - parts.axis * half, parts.centre + parts.axis * half


def joint_points(parts: PartPoses, shape: HandShape) -> jax.Array:
    """(…, 5, 3, 2, 3): for each finger and level, the parent's joint point and the child's
    proximal end — the two points a joint connects (ψ_prox, §2.6.5, measures their distance)."""
    prox, dist = endpoints(parts, shape)
    palm = (parts.centre[..., 0, :], parts.rotation[..., 0, :, :])
    attach = palm_point(palm, shape.attachments)  # (…, 5, 3)
    parent_end = jnp.concatenate([attach[..., None, :], dist[..., FINGER_PARTS[:, :2], :]], axis=-2)
    child_end = prox[..., FINGER_PARTS, :]
    return jnp.stack([parent_end, child_end], axis=-2)


def keypoints(parts: PartPoses, shape: HandShape) -> jax.Array:
    """The 21 keypoints (…, 21, 3) in mm, MediaPipe order, from 16 part poses (module doc)."""
    prox, dist = endpoints(parts, shape)
    wrist = prox[..., 0, :]
    joints = jnp.mean(joint_points(parts, shape), axis=-2)  # (…, 5, 3, 3)
    tips = dist[..., DISTAL_PARTS, :]  # (…, 5, 3)
    fingers = jnp.concatenate([joints, tips[..., None, :]], axis=-2)  # (…, 5, 4, 3)
    lead = fingers.shape[:-3]
    return jnp.concatenate([wrist[..., None, :], fingers.reshape(*lead, 20, 3)], axis=-2)


def joint_angles(parts: PartPoses, shape: HandShape) -> tuple[jax.Array, jax.Array]:
    """Kinematic angles (…, 15, 3) of every joint and their validity (…, 15) (§2.6.6)."""
    R = parts.rotation
    f, a, t, valid = rot.joint_angles(R[..., PARENT[1:], :, :], R[..., 1:, :, :])
    return jnp.stack([f, a, t], axis=-1) * _side_signs(shape), valid


def inverse(parts: PartPoses, shape: HandShape) -> tuple[KinematicPose, jax.Array]:
    """Inverse kinematics: 16 part poses -> (kinematic pose, validity (15,) of each joint).

    Wrist and palm orientation come from the palm; each joint's angles from the child's
    rotation in its parent's frame. Exact for poses made by :func:`forward`; for the redundant
    model's independent parts it is the kinematic reading of the rotations (positions ignored).
    """
    prox, _ = endpoints(parts, shape)
    angles, valid = joint_angles(parts, shape)
    return KinematicPose(prox[..., 0, :], parts.rotation[..., 0, :, :], angles), valid


def forward_keypoints(pose: KinematicPose, shape: HandShape) -> jax.Array:
    """Keypoints (21, 3) of a kinematic pose."""
    return keypoints(forward(pose, shape), shape)


def angle_table(angles) -> dict[str, np.ndarray]:
    """(…, 15, 3) angles -> {column name: values}, in the docs/design.md column order."""
    a = np.asarray(angles)
    flat = a.reshape(*a.shape[:-2], N_JOINTS * 3)
    return {name: flat[..., i] for i, name in enumerate(ANGLE_COLUMNS)}
