"""Shape calibration (jaxhand.calibrate): a shape recovered from depth frames of our own model, a
parameter no frame shows keeps its prior, the objective's gradient against finite differences,
the choice of frames and when a calibration is due."""

from __future__ import annotations

import dataclasses

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
from gradients import assert_gradient_matches, f64, run_in_x64
from test_refine import INTR, LIMITS, SHAPE, _image_rays, _pose

from jaxhand import calibrate as C
from jaxhand import hand as H
from jaxhand import refine as RF
from jaxhand import render as R
from jaxhand.observation import make_observation

TRUE_THETA = {
    "log_len": jnp.full(16, 0.05),
    "log_rad": jnp.full(15, 0.15),
    "log_palm": jnp.array([0.0, 0.05, -0.2]),
    "attach": jnp.zeros((5, 3)).at[0].set(jnp.array([3.0, -2.0, 2.0])),
}
TRUE = C.shape_of(TRUE_THETA, SHAPE)  # thicker fingers, a longer and thinner hand
# the same with the base's lengths and attachments, as the default prior assumes (measured)
MEASURED = C.shape_of({**TRUE_THETA, "log_len": jnp.zeros(16), "attach": jnp.zeros((5, 3))},
                      SHAPE)  # fmt: skip
WIDE = C.ShapePrior(length=1.0, radius=1.0, radius_part=1.0, palm=(1.0, 1.0, 1.0),
                    attach_mm=50.0)  # fmt: skip
CFG = C.CalibrationConfig(frames=4, steps=30, n_points=512)
LITTLE = [13, 14, 15]  # the little finger's parts


@jax.jit
def _depth(parts, shape, keep):
    d = R.part_depths(*_image_rays(), parts, shape)  # (16, pixels)
    return jnp.min(jnp.where(keep[:, None], d, jnp.inf), axis=0).reshape(480, 640)


def _frames(shape=TRUE, hide=()):
    """Four frames of our own model in ``shape`` at four poses, rendered noise-free (the parts
    ``hide`` left out of the image), each with the true pose as the tracked one."""
    keep = np.ones(16, bool)
    keep[list(hide)] = False
    frames = []
    for seed in range(4):
        parts = H.forward(_pose(seed, spread=0.3), shape)
        d = np.asarray(_depth(parts, shape, jnp.asarray(keep)))
        mask = np.isfinite(d)
        obs = make_observation(np.where(mask, d, 0.0).astype(np.float32), mask,
                               np.asarray(parts.centre[0]), INTR)  # fmt: skip
        frames.append(C.frame_data(obs, parts, shape, INTR, seed, n_points=CFG.n_points))
    return frames


def test_a_shape_is_recovered_from_frames_of_our_own_model():
    cfg = dataclasses.replace(CFG, prior=WIDE)
    cal = C.calibrate(_frames(), SHAPE, LIMITS, INTR, config=cfg)
    assert cal.cost < 0.05 * cal.cost_before

    def err(shape, field):
        return np.abs(np.asarray(getattr(shape, field)) - np.asarray(getattr(TRUE, field)))

    # the radii are 15 % off at the start (1.0–2.1 mm), the palm's thickness 20 %
    assert err(SHAPE, "radii").max() > 1.0
    assert err(cal.shape, "radii").max() < 0.5
    assert err(cal.shape, "palm_axes").max() < 0.3
    assert err(cal.shape, "attachments").max() < 1.0
    # a phalanx's length shows only where its joints bend, and trades against its
    # neighbours' and the joint angles: recovered less sharply
    assert err(cal.shape, "lengths").mean() < 0.7 * err(SHAPE, "lengths").mean()
    assert cal.positions == (0, 1, 2, 3)
    assert np.all(np.asarray(cal.std.radii[1:]) > 0)
    assert cal.shape.handedness == "right"


def test_a_part_no_frame_shows_follows_the_hands_common_factor():
    """The radii share one log factor (a hand's fingers are thicker together) and each part
    has its own small deviation about it: a finger no frame shows keeps its deviation's prior
    (0), so it takes the factor the seen fingers give."""
    cal = C.calibrate(_frames(MEASURED, hide=LITTLE), SHAPE, LIMITS, INTR, config=CFG)
    rad, std = np.asarray(cal.theta["log_rad"]), np.asarray(cal.theta_std["log_rad"])
    little = np.array(LITTLE) - 1  # log_rad has no palm entry
    index = np.array([4, 5, 6]) - 1
    assert np.all(np.abs(rad[index] - 0.15) < 0.05), rad[index]  # the index finger is seen
    common = np.median(rad[np.setdiff1d(np.arange(15), little)])
    assert abs(common - 0.15) < 0.06
    # within its prior's deviation of the common factor (the silhouette terms see the missing
    # finger as absent, not hidden, and pull it in a little)
    assert np.all(np.abs(rad[little] - common) < CFG.prior.radius_part), rad[little]
    assert std[little[0]] > std[index].max()  # less sure of the finger it cannot see


def test_without_data_every_parameter_keeps_its_prior():
    frames = [dataclasses.replace(f, data=dataclasses.replace(f.data, weight=0 * f.data.weight))
              for f in _frames()]  # fmt: skip
    cal = C.calibrate(frames, SHAPE, LIMITS, INTR, config=CFG)
    ps = {k: np.asarray(v) for k, v in C.prior_sigma(CFG.prior).items()}
    sigma = {**ps, "log_rad": np.hypot(ps["rad_scale"], ps["log_rad"])}
    assert np.all(ps["log_len"] < 1e-4) and np.all(ps["attach"] < 1e-3)  # measured: held
    for k in ("log_len", "log_rad", "log_palm", "attach"):
        np.testing.assert_allclose(cal.theta[k], 0.0, atol=1e-3 * float(np.max(sigma[k])))
        np.testing.assert_allclose(cal.theta_std[k], sigma[k], rtol=0.05)


def _gradient_check_x64() -> None:
    """jax's gradient of the calibration objective (shape and poses) against central
    differences in float64 (``gradients``; run in its own process)."""
    frames = _frames()[:2]
    cfg = C.objective_config(RF.RefineConfig())
    datas = f64(jax.tree.map(lambda *x: jnp.stack(x), *[f.data for f in frames]))
    poses = f64(jax.tree.map(lambda *x: jnp.stack([jnp.asarray(a) for a in x]),
                             *[f.pose for f in frames]))  # fmt: skip
    bases = poses.palm_rotation
    priors = jax.vmap(lambda p: RF.Prior.of(p))(poses)
    params = jax.vmap(RF.params_from)(poses, bases)
    theta = f64(C._split(jax.tree.map(lambda t: 0.3 * t, TRUE_THETA)))
    args = (datas, priors, bases, jnp.ones(2), f64(SHAPE), f64(C._split(C.zero_theta())),
            f64(C.prior_sigma(C.ShapePrior())), f64(LIMITS))  # fmt: skip
    flat, unravel = jax.flatten_util.ravel_pytree({"theta": theta, "poses": params})

    @jax.jit
    def f(v):
        r = C._residuals(unravel(v), args, INTR, cfg)
        return jnp.sum(r * r)

    assert_gradient_matches(f, flat)


def test_gradient_matches_finite_differences():
    run_in_x64("test_calibrate", "_gradient_check_x64")


def _frame(position, features):
    return C.CalibrationFrame(None, None, np.asarray(features, float), position)


def test_frames_are_chosen_for_how_they_differ():
    still = [_frame(i, [0.0, 0.0]) for i in range(5)]
    moved = [_frame(5, [1.0, 0.0]), _frame(6, [0.0, 1.0]), _frame(7, [0.9, 0.1])]
    chosen = C.choose_frames(still + moved, 3)
    assert [f.position for f in chosen] == [0, 5, 6]  # the start, then the farthest views
    assert [f.position for f in C.choose_frames(moved, 5)] == [5, 6, 7]  # all, in order


def test_when_a_calibration_is_due():
    initial = C.CalibrationConfig(mode="initial", after=10)
    assert [t for t in range(1, 100) if initial.due(t)] == [10]
    online = C.CalibrationConfig(mode="online", after=10, every=30)
    assert [t for t in range(1, 100) if online.due(t)] == [10, 40, 70]
    assert not any(C.CalibrationConfig().due(t) for t in range(100))  # "off"


def test_the_calibrator_keeps_the_frames_that_differ():
    cal = C.Calibrator(C.CalibrationConfig(mode="initial", frames=2, pool=3), SHAPE)
    for i, x in enumerate([0.0, 0.01, 1.0, 2.0]):
        cal.offer(_frame(i, [x]))
    cal.offer(None)  # counted, not kept
    assert cal.tracked == 5
    assert sorted(f.position for f in cal.frames) == [1, 2, 3]  # 0 and 1 alike: one went


@pytest.mark.parametrize(
    "bad",
    [dict(mode="sometimes"), dict(frames=0), dict(pool=2, frames=4), dict(max_outlier=1.5)],
)
def test_config_refuses_bad_values(bad):
    with pytest.raises(ValueError):
        C.CalibrationConfig(**bad)


def test_tracker_config_takes_the_mode_alone():
    from jaxhand.tracker import TrackerConfig

    assert TrackerConfig(calibration="online").calibration == C.CalibrationConfig(mode="online")
    assert TrackerConfig.thesis().calibration.mode == "off"
    with pytest.raises(ValueError):
        TrackerConfig(calibration="always")


def test_contour_samples_lie_on_the_model_where_the_view_grazes_it():
    """Each finger sample lies on its own part's surface, where the surface's normal is at a
    right angle to the camera ray (the rim the camera sees, to within the perspective's
    ρ²/distance); each palm sample on the palm."""
    from jaxhand.refine.geometry import contour_samples, part_distance

    parts = H.forward(_pose(2, spread=0.3), SHAPE)
    pts = np.asarray(contour_samples(parts, SHAPE))
    assert pts.shape == (15 * 3 * 2 + 3 * 2, 3)
    d = np.asarray(part_distance(jnp.asarray(pts), parts, SHAPE))  # (N, 16)
    own = np.concatenate([np.tile(np.repeat(np.arange(1, 16), 3), 2), np.zeros(6, int)])
    np.testing.assert_allclose(d[np.arange(len(pts)), own], 0.0, atol=0.05)
    centre, axis = np.asarray(parts.centre), np.asarray(parts.axis)
    fingers = pts[:90].reshape(2, 15, 3, 3)
    for side in fingers:
        for k in range(15):
            for q in side[k]:
                radial = (q - centre[k + 1]) - ((q - centre[k + 1]) @ axis[k + 1]) * axis[k + 1]
                # at a right angle to the ray to the axis point: within ρ²/distance of the
                # exact perspective rim (0.1 mm at a metre)
                ray = q / np.linalg.norm(q)
                rho = np.linalg.norm(radial)
                assert abs(radial @ ray) <= 1.05 * rho * rho / np.linalg.norm(q) + 1e-4
