"""Fit a kinematic hand pose, and the hand's proportions, to 21 keypoints (for ``init.json``).

The keypoints a user gives describe that subject's hand, which the default proportions do not,
so the fit solves for the pose (wrist 6 DoF and the free joint angles of ``hand.FREE_DOF``) and
the shape together: a global scale, a length factor per phalanx and an offset of each finger's
attachment point on the palm. Robust nonlinear least squares with optimistix's
Levenberg–Marquardt; residuals (all in units of the keypoint noise):

* model keypoint − given keypoint, per coordinate, divided by ``sigma_mm`` (NaN keypoints are
  ignored: their residual is zero);
* log length factors / ``sigma_length`` (a weak prior towards the default proportions);
* attachment offsets / ``sigma_attach_mm``;
* joint-limit excess d_R(angle) / ``sigma_limit`` (§2.6.7's distance, as a soft penalty).

Three starts of the thumb metacarpal's frame (its CMC twist is seen only through the thumb's
bending plane) are solved in one vmapped call and the lowest cost wins. Compiled once per
configuration.
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from jaxhand import aot, least_squares
from jaxhand import hand as H
from jaxhand import rotations as rot

__all__ = ["KeypointFit", "fit_keypoints", "initial_pose"]


class KeypointFit(eqx.Module):
    """Result of :func:`fit_keypoints`.

    ``pose`` and ``shape`` the fitted hand; ``keypoints`` (21, 3) its keypoints; ``error_mm``
    mean distance to the given keypoints (over the finite ones); ``converged`` whether the
    solver met its tolerance within ``max_steps``; ``steps`` the iterations used.
    """

    pose: H.KinematicPose
    shape: H.HandShape
    keypoints: jax.Array
    error_mm: jax.Array
    converged: jax.Array
    steps: jax.Array


def initial_pose(kp, shape: H.HandShape, thumb_normal=None) -> H.KinematicPose:
    """Closed-form starting pose from keypoints (21, 3): the palm frame from wrist and MCP row,
    each part's axis along its bone with the parent's flexion axis carried over (twist 0), angles
    read off by inverse kinematics and restricted to the free DoF. ``thumb_normal`` (3,), if
    given, is the thumb metacarpal's dorsal direction (it sets the CMC twist). Needs the wrist and
    the index, middle and little MCPs finite."""
    kp = jnp.asarray(kp, jnp.float32)
    x = kp[9] - kp[0]
    radial = (kp[5] - kp[17]) * shape.side
    R_palm = rot.rotation_from_axis_normal(x, jnp.cross(x, radial))
    rots = [R_palm]
    for k in range(5):
        R = R_palm
        for level in range(3):
            a, b = H.FINGER_KEYPOINTS[k, level], H.FINGER_KEYPOINTS[k, level + 1]
            if k == 0 and level == 0 and thumb_normal is not None:
                R = rot.rotation_from_axis_normal(kp[b] - kp[a], thumb_normal)
            else:  # keep the parent's flexion axis (y): no sign flip past 90° of flexion
                x = kp[b] - kp[a]
                R = rot.rotation_from_axis_normal(x, jnp.cross(x, R[:, 1]))
            rots.append(R)
    parts = H.PartPoses(jnp.zeros((16, 3)), jnp.stack(rots))
    angles, _ = H.joint_angles(parts, shape)
    angles = jnp.where(H.FREE_DOF, angles, 0.0)
    return H.KinematicPose(kp[0], R_palm, angles)


def _thumb_normals(kp, R_palm):
    """Candidate dorsal normals of the thumb metacarpal (3 starts): away from the thumb's
    bending plane (a flexed thumb bends towards its palmar side), the opposite, and the palm's
    normal turned 60° about the metacarpal (the resting opposition)."""
    axis = kp[2] - kp[1]
    axis = axis / jnp.linalg.norm(axis)
    d = kp[4] - kp[1]
    bend = -(d - jnp.dot(d, axis) * axis)
    bend = jnp.where(jnp.linalg.norm(bend) > 1e-3, bend, R_palm[:, 2])
    rest = rot.rotation_from_axis_normal(axis, R_palm[:, 2]) @ rot.rot_x(jnp.deg2rad(-60.0))
    return jnp.stack([bend, -bend, rest[:, 2]])


@dataclasses.dataclass(frozen=True)
class _Config:
    sigma_mm: float
    sigma_length: float
    sigma_attach_mm: float
    sigma_limit: float
    fit_shape: bool


def _unpack(params, base_pose: H.KinematicPose, base_shape: H.HandShape, fit_shape: bool):
    R = base_pose.palm_rotation @ rot.exp_so3(params["w"])
    angles = H.angles_from_free(params["angles"])
    pose = H.KinematicPose(params["wrist"], R, angles)
    if not fit_shape:
        return pose, base_shape
    s = jnp.exp(params["log_scale"])
    factors = jnp.concatenate([jnp.ones(1), jnp.exp(params["log_len"])])
    shape = dataclasses.replace(
        base_shape,
        lengths=base_shape.lengths * s * factors,
        radii=base_shape.radii * s,
        palm_axes=base_shape.palm_axes * s,
        attachments=base_shape.attachments * s + params["attach"],
    )
    return pose, shape


def _residuals(params, args, cfg: _Config):
    kp_obs, base_pose, base_shape, limits = args
    pose, shape = _unpack(params, base_pose, base_shape, cfg.fit_shape)
    kp = H.forward_keypoints(pose, shape)
    finite = jnp.isfinite(kp_obs)
    r_kp = jnp.where(finite, kp - jnp.where(finite, kp_obs, 0.0), 0.0) / cfg.sigma_mm
    r_lim = limits.distance(pose.angles).ravel() / cfg.sigma_limit
    res = [r_kp.ravel(), r_lim]
    if cfg.fit_shape:
        res += [
            params["log_len"] / cfg.sigma_length,
            params["attach"].ravel() / cfg.sigma_attach_mm,
        ]
    return jnp.concatenate(res)


@functools.partial(jax.jit, static_argnames=("cfg", "max_steps"))
def _solve(kp_obs, base_shape, limits, cfg: _Config, max_steps: int):
    finite_kp = jnp.where(jnp.isfinite(kp_obs), kp_obs, 0.0)
    bone_obs = jnp.linalg.norm(finite_kp[H.BONES[:, 1]] - finite_kp[H.BONES[:, 0]], axis=-1)
    bone_ok = jnp.all(jnp.isfinite(kp_obs[H.BONES]), axis=(-1, -2))
    ratio = jnp.where(bone_ok, bone_obs / base_shape.bone_lengths(), jnp.nan)
    s0 = jnp.where(cfg.fit_shape, jnp.nanmedian(ratio), 1.0)
    s0 = jnp.where(jnp.isfinite(s0) & (s0 > 0), s0, 1.0)
    start_shape = base_shape.scaled(s0) if cfg.fit_shape else base_shape
    pose0 = initial_pose(finite_kp, start_shape)
    starts = jax.vmap(lambda n: initial_pose(finite_kp, start_shape, n).angles)(
        _thumb_normals(finite_kp, pose0.palm_rotation)
    )

    def one(angles0):
        params = {
            "wrist": pose0.wrist,
            "w": jnp.zeros(3),
            "angles": H.free_angles(angles0),
        }
        if cfg.fit_shape:
            params |= {
                "log_scale": jnp.log(s0),
                "log_len": jnp.zeros(H.N_PARTS - 1),
                "attach": jnp.zeros((5, 3)),
            }
        args = (kp_obs, pose0, base_shape, limits)
        fn = lambda p, a: _residuals(p, a, cfg)  # noqa: E731
        sol = least_squares.solve(fn, params, args, max_steps, rtol=1e-6, atol=1e-6)
        cost = jnp.sum(fn(sol.value, args) ** 2)
        return sol.value, cost, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]

    values, costs, ok, steps = jax.vmap(one)(starts)
    best = jnp.argmin(costs)
    value = jax.tree.map(lambda v: v[best], values)
    pose, shape = _unpack(value, pose0, base_shape, cfg.fit_shape)
    kp = H.forward_keypoints(pose, shape)
    d = jnp.linalg.norm(kp - finite_kp, axis=-1)
    ok_kp = jnp.all(jnp.isfinite(kp_obs), axis=-1)
    err = jnp.sum(jnp.where(ok_kp, d, 0.0)) / jnp.maximum(jnp.sum(ok_kp), 1)
    return KeypointFit(pose, shape, kp, err, ok[best], steps[best])


def fit_keypoints(
    keypoints,
    shape: H.HandShape | None = None,
    *,
    limits: H.JointLimits | None = None,
    fit_shape: bool = True,
    sigma_mm: float = 2.0,
    sigma_length: float = 0.08,
    sigma_attach_mm: float = 4.0,
    sigma_limit: float = float(np.deg2rad(5.0)),
    max_steps: int = 200,
) -> KeypointFit:
    """Fit pose (and, with ``fit_shape``, proportions) to keypoints (21, 3) in mm.

    ``shape`` is the starting shape and the prior's centre (default: adult default proportions,
    right hand; pass a left-hand shape for a left hand). NaN rows are unknown keypoints; the wrist
    and the index, middle and little MCPs must be known. Raises ``ValueError`` on bad input.
    """
    kp = np.asarray(keypoints, np.float32)
    if kp.shape != (H.N_KEYPOINTS, 3):
        raise ValueError(f"keypoints must have shape (21, 3), got {kp.shape}")
    need = [0, 5, 9, 17]
    if not np.all(np.isfinite(kp[need])):
        missing = [H.KEYPOINT_NAMES[i] for i in need if not np.all(np.isfinite(kp[i]))]
        raise ValueError(f"keypoint fit needs the wrist and MCP row; missing: {', '.join(missing)}")
    kp = np.where(np.isfinite(kp).all(axis=-1, keepdims=True), kp, np.nan)
    cfg = _Config(float(sigma_mm), float(sigma_length), float(sigma_attach_mm),
                  float(sigma_limit), bool(fit_shape))  # fmt: skip
    args = (jnp.asarray(kp), shape if shape is not None else H.HandShape.default(),
            limits if limits is not None else H.JointLimits.default())  # fmt: skip
    static = {"cfg": cfg, "max_steps": int(max_steps)}
    return aot.call("fit_keypoints", _solve, args, {}, static, _FIT_TEMPLATE)


_FIT_TEMPLATE = KeypointFit(H.KinematicPose(0, 0, 0), H.HandShape(0, 0, 0, 0, side=0), 0, 0, 0, 0)
"""A KeypointFit whose structure rebuilds an exported fit's output (``jaxhand.aot``)."""
