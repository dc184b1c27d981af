"""Continuous refinement (jaxhand.refine): its distances and depths against the NumPy model
distance of evaluate.py, its gradient against finite differences, finiteness where the data
or the model is missing, and recovery of a perturbed pose."""

import dataclasses

import cv2
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest
from gradients import assert_gradient_matches, f64, run_in_x64

from jaxhand import evaluate, render
from jaxhand import hand as H
from jaxhand import refine as RF
from jaxhand import rotations as rot
from jaxhand.camera import KINECT_V1
from jaxhand.observation import make_observation

SHAPE = H.HandShape.default()
LIMITS = H.JointLimits.default()
INTR = KINECT_V1
CFG = RF.RefineConfig(steps=12, data=RF.DataConfig(n_points=256))


def _pose(seed=0, spread=0.25, wrist=(30.0, -20.0, 1150.0)):
    """A random pose inside the limits: the palm facing the camera, tilted a little."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(LIMITS.lo), np.asarray(LIMITS.hi)
    mid = np.clip(0.0, lo, hi)
    angles = np.where(H.FREE_DOF, mid + spread * (rng.uniform(lo, hi) - mid), 0.0)
    R0 = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    tilt = np.asarray(rot.exp_so3(jnp.asarray(rng.normal(0, 0.2, 3), jnp.float32)))
    return H.KinematicPose(
        jnp.asarray(wrist, jnp.float32),
        jnp.asarray(R0 @ tilt, jnp.float32),
        jnp.asarray(angles, jnp.float32),
    )


def _image_rays():
    """Image-plane rays (x, y) of every pixel of a 640 × 480 image, flattened."""
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    return jnp.asarray(((u - INTR.cx) / INTR.fx).ravel()), jnp.asarray(
        ((v - INTR.cy) / INTR.fy).ravel()
    )


def _fold_index(pose):
    """``pose`` with the index finger folded into the palm (MCP 80°, PIP 95°, DIP 60°)."""
    folded = (
        H.free_angles(pose.angles)
        .at[np.asarray(RF.DIGIT_FREE[1])[[0, 2, 3]]]
        .set(jnp.deg2rad(jnp.array([80.0, 95.0, 60.0])))
    )
    return dataclasses.replace(pose, angles=H.angles_from_free(folded))


def _observe(pose, shape=SHAPE):
    """Render the model itself into a full depth image and cut its observation."""
    parts = H.forward(pose, shape)
    d = np.asarray(jax.jit(RF.model_depth)(*_image_rays(), parts, shape)).reshape(480, 640)
    mask = np.isfinite(d)
    depth = np.where(mask, d, 0.0).astype(np.float32)
    return make_observation(depth, mask, np.asarray(parts.centre[0]), INTR), parts


_refine_jit = jax.jit(RF.refine, static_argnames=("intr", "cfg"))
_residuals = jax.jit(RF.residuals, static_argnames=("intr", "cfg"))
_visible_share = jax.jit(RF.visible_share, static_argnames=("intr", "margin_mm"))


def _refine(parts, previous, obs, shape, limits, intr, cfg, predicted=None, rest_twist=np.nan):
    """``RF.refine``, jitted. With no motion model the predicted pose is ``previous`` (the same
    starts and the same hidden digits as None: the moved start is the previous one) and with
    no calibration the rest twist is NaN (the term is 0), so that every call with one
    configuration shares one compilation (each costs ~20–30 s on two cores)."""
    predicted = previous if predicted is None else predicted
    return _refine_jit(parts, previous, obs, shape, limits, intr, cfg, predicted,
                       jnp.float32(rest_twist))  # fmt: skip


def test_part_distance_matches_numpy_model_distance():
    parts = H.forward(_pose(1), SHAPE)
    rng = np.random.default_rng(0)
    pts = np.asarray(parts.centre)[rng.integers(0, 16, 2000)] + rng.normal(0, 12, (2000, 3))
    d = np.asarray(RF.part_distance(jnp.asarray(pts, jnp.float32), parts, SHAPE))
    ref = evaluate.model_distance(pts, parts, SHAPE)
    near = np.argmin(d, axis=1)
    fingers = near > 0
    # fingers are exact (up to float32 and the smoothed norm)
    np.testing.assert_allclose(d.min(1)[fingers], ref[fingers], atol=0.02)
    # the palm's first-order ellipsoid distance: same sign, close near the surface
    palm = ~fingers
    assert np.all(np.sign(d.min(1)[palm]) == np.sign(ref[palm]))
    close = palm & (np.abs(ref) < 5.0)
    np.testing.assert_allclose(d.min(1)[close], ref[close], atol=1.0)


def test_model_depth_hits_lie_on_the_model_surface():
    """A rendered depth back-projects to a point at distance 0 from the model (independent
    NumPy distance), and in front of every other surface point along the ray."""
    obs, parts = _observe(_pose(2))
    depth = np.asarray(obs.depth)
    rows, cols = np.nonzero(depth > 0)
    u = cols + int(obs.origin[0])
    v = rows + int(obs.origin[1])
    z = depth[rows, cols].astype(float)
    pts = np.stack([(u - INTR.cx) / INTR.fx * z, (v - INTR.cy) / INTR.fy * z, z], -1)
    assert len(pts) > 500
    d = evaluate.model_distance(pts, parts, SHAPE)
    assert np.percentile(np.abs(d), 99) < 0.05 and np.abs(d).max() < 0.5
    nearer = evaluate.model_distance(pts * (1 - 1.0 / z)[:, None], parts, SHAPE)  # 1 mm nearer
    assert np.all(nearer > 0.0)  # outside the model: nothing of it is nearer to the camera


def _gradient_check_x64() -> None:
    """jax's gradient of the objective against central differences along random directions,
    in float64 (``gradients``; run in its own process)."""
    pose = _pose(3)
    obs, _ = _observe(pose)
    start = _pose(3, wrist=(36.0, -14.0, 1155.0))
    start = dataclasses.replace(start, angles=start.angles + 0.1 * H.FREE_DOF)
    data = f64(RF.sample_data(obs, INTR, CFG.data.n_points))
    prior = f64(RF.Prior.of(pose))
    base = jnp.asarray(start.palm_rotation, jnp.float64)
    flat_p, unravel = jax.flatten_util.ravel_pytree(f64(RF.params_from(start, base)))
    shape, limits = f64(SHAPE), f64(LIMITS)

    @jax.jit
    def f(flat):
        r = RF.residuals(unravel(flat), base, data, prior, shape, limits, INTR, CFG)
        return jnp.sum(r * r)

    assert_gradient_matches(f, flat_p)


def test_gradient_matches_finite_differences():
    run_in_x64("test_refine", "_gradient_check_x64")


def test_gradient_finite_without_data_and_far_from_it():
    pose = _pose(4)
    obs, _ = _observe(pose)
    empty = make_observation(np.zeros((480, 640), np.float32), np.zeros((480, 640), bool),
                             np.asarray(pose.wrist), INTR)  # fmt: skip
    far = dataclasses.replace(pose, wrist=pose.wrist + jnp.array([400.0, 0.0, 0.0]))
    grazing = _pose(4)
    grazing = dataclasses.replace(  # palm edge-on to the camera
        grazing, palm_rotation=jnp.asarray(np.eye(3)[:, [1, 2, 0]] * [1, 1, 1], jnp.float32)
    )
    prior = RF.Prior.of(pose)

    @jax.jit
    def value_and_grad(params, base, data):
        def f(q):
            r = RF.residuals(q, base, data, prior, SHAPE, LIMITS, INTR, CFG)
            return jnp.sum(r * r)

        return jax.value_and_grad(f)(params)

    for o in (obs, empty):
        data = RF.sample_data(o, INTR, CFG.data.n_points)
        for p in (pose, far, grazing):
            val, g = value_and_grad(RF.params_from(p, p.palm_rotation), p.palm_rotation, data)
            assert np.isfinite(float(val))
            assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(g))


def test_refinement_recovers_a_perturbed_pose():
    """Perturb the wrist by 5 mm, the palm by ~3.5° and every free angle by ~4.5° (σ): the
    median keypoint error over six random poses falls by more than 4× (a few starts fall
    into a neighbouring minimum, e.g. a finger flexed the other way behind the palm)."""
    before, after = [], []
    for seed in range(10, 16):
        truth = _pose(seed)
        obs, parts_true = _observe(truth)
        rng = np.random.default_rng(seed)
        start = H.KinematicPose(
            truth.wrist + jnp.asarray(rng.normal(0, 5, 3), jnp.float32),
            truth.palm_rotation @ rot.exp_so3(jnp.asarray(rng.normal(0, 0.06, 3), jnp.float32)),
            truth.angles + jnp.asarray(rng.normal(0, 0.08, (15, 3)) * H.FREE_DOF, jnp.float32),
        )
        parts0 = H.forward(start, SHAPE)
        kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
        out = _refine(parts0, parts0, obs, SHAPE, LIMITS, INTR, CFG)  # both starts the same
        assert bool(out.ran) and float(out.cost) < float(out.cost_before)
        kp0, kp1 = (np.asarray(H.keypoints(p, SHAPE)) for p in (parts0, out.parts))
        before.append(np.linalg.norm(kp0 - kp_true, axis=-1).mean())
        after.append(np.linalg.norm(kp1 - kp_true, axis=-1).mean())
    assert np.median(before) > 8.0
    assert np.median(after) < 0.25 * np.median(before), (before, after)


def test_previous_start_wins_when_max_sum_jumped():
    truth = _pose(7)
    obs, parts_true = _observe(truth)
    wrong = dataclasses.replace(truth, wrist=truth.wrist + jnp.array([0.0, 60.0, 0.0]))
    out = _refine(H.forward(wrong, SHAPE), parts_true, obs, SHAPE, LIMITS, INTR, CFG)
    assert bool(out.from_previous)
    kp = np.asarray(H.keypoints(out.parts, SHAPE))
    assert np.linalg.norm(kp - np.asarray(H.keypoints(parts_true, SHAPE)), axis=-1).mean() < 2.0


def test_the_predicted_start_follows_a_fast_hand():
    """The hand moved 70 mm since the previous frame and max-sum jumped 60 mm the other way:
    from those two starts the robust terms give no way back (data beyond their scale, and
    beyond the starts' moves along the palm); the previous pose moved by the motion model
    (the third start) lands on the data."""
    truth = _pose(7)
    obs, parts_true = _observe(truth)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    step = jnp.array([70.0, 0.0, 0.0])
    wrong = dataclasses.replace(truth, wrist=truth.wrist + jnp.array([0.0, 60.0, 0.0]))
    before = H.forward(dataclasses.replace(truth, wrist=truth.wrist - step), SHAPE)
    predicted = H.PartPoses(before.centre + step, before.rotation)

    def error(out):
        return np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1).mean()

    args = (H.forward(wrong, SHAPE), before, obs, SHAPE, LIMITS, INTR)
    out = _refine(*args, CFG, predicted)
    assert bool(out.from_previous) and error(out) < 2.0
    assert error(_refine(*args, CFG)) > 10.0  # without it


def test_a_finger_stuck_folded_is_reopened():
    """Data of an open index finger, a start with it folded into the palm: the robust points
    term gives no gradient out of the fold, the reopen candidates do (and the other digits,
    already right, are not touched)."""
    truth = _pose(9, spread=0.1)
    free = H.free_angles(truth.angles)
    truth = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 1)))
    obs, parts_true = _observe(truth)
    start = H.forward(_fold_index(truth), SHAPE)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    errs = {}
    for reopen in (True, False):
        cfg = CFG.replace(starts__reopen=reopen)
        out = _refine(start, start, obs, SHAPE, LIMITS, INTR, cfg)
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        errs[reopen] = e[5:9].mean()  # the index finger's keypoints
    assert errs[True] < 3.0 and errs[False] > 15.0, errs


def test_open_angles_set_one_digits_flexions():
    free = jnp.arange(1.0, 22.0)
    for digit in range(5):
        idx = np.asarray(RF.DIGIT_FREE[digit])
        for level in (0.0, 0.6):
            out = np.asarray(RF.open_angles(free, digit, level))
            changed = np.flatnonzero(out != np.asarray(free))
            assert set(changed) <= set(idx) and len(changed) == 3
            np.testing.assert_allclose(out[changed], level)
    assert sorted(i for d in RF.DIGIT_FREE for i in d) == list(range(21))


def test_no_data_is_not_refined():
    pose = _pose(8)
    empty = make_observation(np.zeros((480, 640), np.float32), np.zeros((480, 640), bool),
                             np.asarray(pose.wrist), INTR)  # fmt: skip
    parts = H.forward(pose, SHAPE)
    out = _refine(parts, parts, empty, SHAPE, LIMITS, INTR, CFG)
    assert not bool(out.ran)
    np.testing.assert_allclose(np.asarray(out.parts.centre), np.asarray(parts.centre), atol=1e-3)


def test_config_rejects_bad_values():
    bad = [dict(steps=0), dict(points__sigma_mm=0.0), dict(data__occluder_margin_mm=-1.0),
           dict(data__n_points=0), dict(depth__occluded_robust=0.0),
           dict(starts__reopen_occluded=1.5), dict(contact__visible=-0.1),
           dict(contact__sigma_mm=0.0), dict(contact__reach_mm=0.0), dict(coupling__ratio=1.5),
           dict(coupling__sigma=0.0), dict(held__sigma=0.0), dict(temporal__angle_robust=0.0),
           dict(thumb_twist__sigma=-0.1), dict(starts__shifts_mm=(20.0, 0.0)),
           dict(starts__turns=(0.0,)), dict(starts__margin=-1.0)]  # fmt: skip
    for kwargs in bad:
        with pytest.raises(ValueError):
            RF.RefineConfig().replace(**kwargs)


# the refinement before it knew about occluders: the silhouette holds every axis sample onto
# the hand's pixels, data in front of the model cost as much as data behind it (and no
# digit was reopened)
BLIND = CFG.replace(
    data__occluder_margin_mm=None,
    depth__occluded_robust=CFG.data.robust,
    starts__reopen=False,
    collision=None,
)
NO_REOPEN = CFG.replace(starts__reopen=False)
# the depth term's occluder rule alone: neither the hand's own pixels hiding a digit nor the
# fingers' collision term (seed 20's middle and ring fingers overlap by 8 mm in the model)
RULE_ALONE = NO_REOPEN.replace(data__hand_hides=True, collision=None)
# the flexion levels without the rules that restrict them (a digit behind an object) and add
# to them (the thumb's MCP and IP alone): the two tests that need one of these rules off have
# no object near the thumb, so one compilation serves both
UNRULED = CFG.replace(starts__reopen_occluded=None, starts__thumb_distal=False)


def _render_parts(pose):
    """(16, 480, 640) depth of each part of the model (inf where missed) and the part poses."""
    parts = H.forward(pose, SHAPE)
    pd = np.asarray(jax.jit(render.part_depths)(*_image_rays(), parts, SHAPE)).reshape(16, 480, 640)
    return pd, parts


def _cover_thumb(truth, covered=slice(1, 4)):
    """The observation of ``truth`` with a flat object 40 mm in front of the thumb covering it
    (its pixels leave the hand mask, as a held ball's do), and the true part poses;
    ``covered`` the parts it covers (default the thumb's three)."""
    pd, parts = _render_parts(truth)
    d = pd.min(0)
    cover = cv2.dilate(np.isfinite(pd[covered]).any(0).astype(np.uint8), np.ones((7, 7))) > 0
    hand = np.isfinite(d) & ~cover
    depth = np.where(hand, d, 0.0)
    depth[cover] = float(np.asarray(parts.centre[covered, 2]).min()) - 40.0
    obs = make_observation(depth.astype(np.float32), hand, np.asarray(parts.centre[0]), INTR)
    return obs, parts


def test_a_digit_hidden_behind_an_object_stays_where_it_was():
    """A flat object 40 mm in front of the thumb covers it (its pixels leave the hand mask);
    from the true pose the thumb has no data to go by. With the occluder rule the silhouette
    does not drag its axis onto the visible hand, so it stays; without, it moves ~20 mm."""
    for seed in (20, 21):
        truth = _pose(seed, spread=0.15)
        obs, parts = _cover_thumb(truth)
        assert np.asarray(obs.scene)[np.asarray(obs.depth) == 0].max() > 0  # the object is seen
        kp_true = np.asarray(H.keypoints(parts, SHAPE))
        err = {}
        for name, cfg in (("rule", CFG), ("blind", BLIND)):
            out = _refine(parts, parts, obs, SHAPE, LIMITS, INTR, cfg)
            e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
            err[name] = e[1:5].mean()  # the thumb's keypoints
        assert err["rule"] < 1.0 and err["blind"] > 8.0, (seed, err)


def test_a_hidden_digit_keeps_its_abduction_though_part_of_it_shows():
    """``HeldPosture.hidden``: a digit the previous pose showed little of keeps its abduction and
    twist (the held posture) though no ball is held. An object covers the thumb's metacarpal
    and proximal parts, so a quarter of the thumb shows (its distal part), and the previous
    pose has its CMC abduction 0.25 rad off the truth. With the rule it stays off, and the
    thumb's tip with it — the rule's price for a digit partly seen (without the rule, measured:
    the tip's data bring the abduction back by 0.248 rad, the tip to 0.3 mm)."""
    truth = _pose(20, spread=0.15)
    off_free = np.asarray(H.free_angles(truth.angles)).copy()
    off_free[1] += 0.25  # the thumb's CMC abduction
    prev = H.forward(dataclasses.replace(truth, angles=H.angles_from_free(jnp.asarray(off_free))),
                     SHAPE)  # fmt: skip
    obs, parts = _cover_thumb(truth, slice(1, 3))
    data = RF.sample_data(obs, INTR, CFG.data.n_points, CFG.data.seed)
    share = np.asarray(_visible_share(prev, SHAPE, data, INTR, CFG.data.occluder_margin_mm))
    assert share[0] < CFG.contact.visible < share[1:].min(), share
    assert CFG.held.hidden
    out = _refine(prev, prev, obs, SHAPE, LIMITS, INTR, CFG)
    pose, _ = H.inverse(out.parts, SHAPE)
    moved = float(np.asarray(H.free_angles(pose.angles))[1] - off_free[1])
    kp, kt = (np.asarray(H.keypoints(p, SHAPE)) for p in (out.parts, parts))
    assert abs(moved) < 0.03 and np.linalg.norm(kp[4] - kt[4]) > 20.0, moved


def test_data_in_front_of_a_part_pulls_less_than_data_behind_it():
    """Skin 40 mm in front of a finger part (where nothing in the model is) may be something
    hiding it; bounded at ``occluded_robust`` it moves the hand ~3x less than when it costs as
    much as the model lying in front of the data. (The skin is in the hand's mask here, which by
    default says the finger is misplaced rather than hidden, ``data.hand_hides``; that rule and
    the collision term, which seed 20's fingers touch, are set aside to measure this one.)"""
    worst = {"rule": [], "blind": []}
    for seed in (20, 21):
        truth = _pose(seed, spread=0.15)
        pd, parts = _render_parts(truth)
        d = pd.min(0)
        kp_true = np.asarray(H.keypoints(parts, SHAPE))
        for part in (5, 8):  # the index and middle fingers' middle phalanges
            seen = np.isfinite(d) & (pd.argmin(0) == part)
            depth = np.where(np.isfinite(d), d, 0.0) - np.where(seen, 40.0, 0.0)
            obs = make_observation(depth.astype(np.float32), np.isfinite(d),
                                   np.asarray(parts.centre[0]), INTR)  # fmt: skip
            # the depth term alone (reopen off: a level may flex the finger towards that skin,
            # 40 mm closer, as if the finger curled towards the camera)
            for name, cfg in (("rule", RULE_ALONE), ("blind", BLIND)):
                out = _refine(parts, parts, obs, SHAPE, LIMITS, INTR, cfg)
                e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
                worst[name].append(e.max())
    assert np.mean(worst["rule"]) < 0.5 * np.mean(worst["blind"]), worst


def test_each_digit_takes_the_better_start():
    """Max-sum folded the index finger (its data unexplained) but placed the rest of the hand
    right; the previous frame's pose has the index right but the whole hand 15 mm off. The
    whole-pose choice keeps the max-sum start; ``digit_starts`` then takes the index's angles
    from the previous pose, which LM alone cannot reach (the robust points term gives no
    gradient out of the fold)."""
    truth = _pose(9, spread=0.1)
    obs, parts_true = _observe(truth)
    max_sum = H.forward(_fold_index(truth), SHAPE)
    shifted = dataclasses.replace(truth, wrist=truth.wrist + jnp.array([15.0, 0.0, 0.0]))
    previous = H.forward(shifted, SHAPE)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    errs = {}
    for digit_starts in (True, False):  # (reopen off: its levels could unfold it too)
        cfg = NO_REOPEN.replace(starts__digit_starts=digit_starts)
        out = _refine(max_sum, previous, obs, SHAPE, LIMITS, INTR, cfg)
        assert not bool(out.from_previous)  # the whole-pose choice: the max-sum start
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        errs[digit_starts] = e[5:9].mean()  # the index finger's keypoints
    assert errs[True] < 3.0 and errs[False] > 15.0, errs


def test_occluded_share_sees_an_object_not_the_hand_itself():
    """The model's own rendering hides nothing (a finger behind another finger is the hand's
    own occlusion); a flat object in front of the thumb hides all of the thumb and nothing
    else; NumPy count on the full-resolution part images agrees."""
    for seed in (20, 21):
        truth = _pose(seed, spread=0.15)
        obs, parts = _observe(truth)
        share = np.asarray(RF.occluded_share(parts, SHAPE, RF.sample_data(obs, INTR, 64), INTR,
                                             15.0))  # fmt: skip
        assert np.all(share == 0.0), share
        covered, _ = _cover_thumb(truth)
        share = np.asarray(RF.occluded_share(parts, SHAPE, RF.sample_data(covered, INTR, 64),
                                             INTR, 15.0))  # fmt: skip
        # NumPy: every 4th pixel of the crop, the front part, the scene in front of it
        pd, _ = _render_parts(truth)
        S, (u0, v0) = obs.depth.shape[0], np.asarray(covered.origin)
        g = np.arange(0, S, 4)
        rr, cc = np.meshgrid(g + v0, g + u0, indexing="ij")
        inside = (rr < 480) & (cc < 640)
        sub = pd[:, rr[inside], cc[inside]]
        scene = np.asarray(covered.scene)[np.meshgrid(g, g, indexing="ij")][inside]
        front, depth = sub.argmin(0), sub.min(0)
        shown = np.isfinite(depth) & (front > 0)
        hid = shown & (scene > 0) & (scene < depth - 15.0)
        ref = [hid[(front - 1) // 3 == k].sum() / max(shown[(front - 1) // 3 == k].sum(), 1)
               for k in range(5)]  # fmt: skip
        np.testing.assert_allclose(share, ref, atol=0.02)
        assert share[0] > 0.9 and np.all(share[1:] < 0.5), share  # the object overlaps a little
        # the visible share: of each digit's own silhouette, what is front and not behind it
        vis = np.asarray(RF.visible_share(parts, SHAPE, RF.sample_data(covered, INTR, 64),
                                          INTR, 15.0))  # fmt: skip
        seen = shown & ~((scene > 0) & (scene < depth - 15.0))
        ref = []
        for k in range(5):
            alone = np.isfinite(sub[1 + 3 * k : 4 + 3 * k]).any(0).sum()
            ref.append(1.0 if alone == 0 else (seen & ((front - 1) // 3 == k)).sum() / alone)
        np.testing.assert_allclose(vis, ref, atol=0.02)
        assert vis[0] < 0.1 and vis[1:].max() > 0.5, vis  # the covered thumb is not seen


def test_a_digit_behind_the_hands_own_pixels_is_misplaced_not_hidden():
    """The model 25 mm behind the hand it was rendered from: the hand's own pixels lie in front
    of every digit. They say the model is misplaced, so each digit counts as seen as much as
    the model's own fingers let it be in place, and none as behind an object; with
    ``hand_hides`` the hand's pixels hide them, as an object's do."""
    truth = _pose(20, spread=0.15)
    obs, parts = _observe(truth)
    back = H.forward(dataclasses.replace(truth, wrist=truth.wrist + jnp.array([0.0, 0.0, 25.0])),
                     SHAPE)  # fmt: skip
    data = RF.sample_data(obs, INTR, 64)
    share = {h: (np.asarray(RF.visible_share(back, SHAPE, data, INTR, 15.0, hand_hides=h)),
                 np.asarray(RF.occluded_share(back, SHAPE, data, INTR, 15.0, hand_hides=h)))
             for h in (False, True)}  # fmt: skip
    own = np.asarray(RF.visible_share(parts, SHAPE, data, INTR, 15.0))  # the model's own occlusion
    np.testing.assert_allclose(share[False][0], own, atol=0.15)
    assert np.all(share[False][1] == 0.0), share
    assert np.all(share[True][0] < 0.3) and np.all(share[True][1] > 0.7), share
    assert not RF.RefineConfig().data.hand_hides


def test_a_finger_folded_reopens_to_the_flexion_that_explains_it():
    """Data of a half-closed index finger (every flexion 0.6 rad), a start with it folded into
    the palm: straightening alone does not find it, the 0.6 rad level does."""
    truth = _pose(9, spread=0.1)
    free = H.free_angles(truth.angles)
    truth = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 1, 0.6)))
    obs, parts_true = _observe(truth)
    start = H.forward(_fold_index(truth), SHAPE)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    errs = {}
    for levels in ((0.0,), CFG.starts.levels):  # the default levels: CFG's compilation
        cfg = CFG.replace(starts__reopen=True, starts__levels=levels)
        out = _refine(start, start, obs, SHAPE, LIMITS, INTR, cfg)
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        errs[levels] = e[5:9].mean()  # the index finger's keypoints
    assert 0.6 in CFG.starts.levels
    assert errs[CFG.starts.levels] < 3.0 and errs[(0.0,)] > 15.0, errs


def test_a_finger_gone_sideways_and_back_returns_by_its_flexion_and_abduction_at_once():
    """The little finger half closed in the data, a start with it bent back (MCP −40°) and
    abducted 35° away from the ring finger: the flexion levels alone keep its abduction and the
    abductions alone its flexion; ``StartSearch.abductions`` (on by default) tries both at once
    and finds it."""
    truth = _pose(9, spread=0.1)
    free = H.free_angles(truth.angles)
    truth = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 4, 0.3)))
    obs, parts_true = _observe(truth)
    mcp_f, mcp_a = RF.DIGIT_FREE[4][:2]
    gone = free.at[mcp_f].set(np.deg2rad(-40.0)).at[mcp_a].set(np.deg2rad(-35.0))
    start = H.forward(dataclasses.replace(truth, angles=H.angles_from_free(gone)), SHAPE)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    errs = {}
    for abductions in (None, CFG.starts.abductions):  # the default: CFG's compilation
        cfg = CFG.replace(starts__abductions=abductions)
        out = _refine(start, start, obs, SHAPE, LIMITS, INTR, cfg)
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        errs[abductions] = e[17:21].mean()  # the little finger's keypoints
    assert errs[CFG.starts.abductions] < 3.0 and errs[None] > 10.0, errs


def test_a_digit_behind_an_object_is_not_reopened():
    """The index finger, half closed in the data, starts folded into the palm (as in the test
    above), and an object 40 mm in front covers where the folded finger is: with
    ``reopen_occluded`` a digit behind an object is left as it is (there is nothing to open it
    to: its pixels are the object's) — here wrongly, which shows the rule acts; without the
    rule the 0.6 rad level is found as before."""
    truth = _pose(9, spread=0.1)
    free = H.free_angles(truth.angles)
    truth = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 1, 0.6)))
    folded = _fold_index(truth)
    pd_f, parts_f = _render_parts(folded)
    pd, parts_true = _render_parts(truth)
    d = pd.min(0)
    seen_f = np.isin(pd_f.argmin(0), (4, 5, 6)) & np.isfinite(pd_f.min(0))
    cover = cv2.dilate(seen_f.astype(np.uint8), np.ones((7, 7))) > 0
    hand = np.isfinite(d) & ~cover
    depth = np.where(hand, d, 0.0)
    depth[cover] = float(np.asarray(parts_f.centre[4:7, 2]).min()) - 40.0
    obs = make_observation(depth.astype(np.float32), hand, np.asarray(parts_true.centre[0]), INTR)
    start = H.forward(folded, SHAPE)
    kp_true = np.asarray(H.keypoints(parts_true, SHAPE))
    errs = {}
    for occ, cfg in ((0.5, CFG), (None, UNRULED)):
        out = _refine(start, start, obs, SHAPE, LIMITS, INTR, cfg)
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        errs[occ] = e[5:9].mean()
    assert CFG.starts.reopen_occluded == 0.5 and 0.6 in CFG.starts.levels
    assert errs[0.5] > 15.0 and errs[None] < 3.0, errs


def test_opposed_point_balances_the_touching_fingers_and_the_palm():
    """NumPy: the surface point of the ball opposite, from its centre, the sum of the unit
    directions of the index and middle fingertips within ``ContactTerm.touch_mm`` of its surface
    (of the ring and little ones when neither of those touches) and, with ``ContactTerm.palm``, of
    the palm's dorsal normal — frictionless contacts in balance; NaN when no fingertip touches
    or no ball is held."""
    rng = np.random.default_rng(3)
    c, r = np.array([10.0, -5.0, 1200.0]), 20.0
    tips = c + rng.normal(0, 80.0, (5, 3))  # far from the ball
    touching = c + r * np.array([[1.0, 0.0, 0.0], [0.8, 0.6, 0.0]]) + [[5.0, 0, 0], [0, -8.0, 0]]
    palm = np.array([0.0, 0.6, 0.8])  # the palm's dorsal normal
    ball = jnp.asarray([*c, r], jnp.float32)
    no_palm = CFG.replace(contact__palm=False)
    unit = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    assert CFG.contact.palm
    for touch, lead in (([1, 3], [0]), ([3, 4], [0, 1]), ([1, 2], [0, 1])):
        t = tips.copy()
        t[touch] = touching  # tips 1, 2 index and middle; 3, 4 ring and little
        for cfg, extra in ((CFG, palm), (no_palm, 0.0)):
            got = np.asarray(RF.opposed(jnp.asarray(t, jnp.float32), ball, cfg.contact,
                                        jnp.asarray(palm, jnp.float32)))  # fmt: skip
            toward = unit(touching[lead] - c).sum(0) + extra
            np.testing.assert_allclose(got, c - r * unit(toward), atol=1e-3)
            assert abs(np.linalg.norm(got - c) - r) < 1e-3
    far = jnp.asarray(c + 300.0 + tips * 0, jnp.float32)
    assert np.isnan(np.asarray(RF.opposed(far, ball, CFG.contact, jnp.asarray(palm)))).all()
    none = jnp.full(4, jnp.nan)
    assert np.isnan(np.asarray(RF.opposed(jnp.asarray(tips, jnp.float32), none, CFG.contact))).all()


def test_a_hidden_digit_touches_the_held_ball():
    """The thumb, flexed in truth, hidden behind an object (as the ball hides it in a grasp),
    starts half-way closed, its tip 27 mm from the surface of the ball the hand holds (the
    surface through the true tip, no finger touching it). Given the ball, the tip ends on it
    and near the truth; with no ball given it does not. A thumb that starts straight, 87 mm
    from the ball, is beyond ``contact_reach_mm`` and left alone, and the index finger, which
    the cover half hides too, is never dragged onto the ball (before the reach rule it was:
    82 mm). (One compiled refinement: the ball and the starts are data.)"""
    truth = _pose(20, spread=0.15)
    free = H.free_angles(truth.angles)
    truth = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 0, 0.5)))
    obs, parts = _cover_thumb(truth)
    kp_true = np.asarray(H.keypoints(parts, SHAPE))
    tip = kp_true[4]
    out_dir = tip - np.asarray(parts.centre[0])
    centre = tip + 20.0 * out_dir / np.linalg.norm(out_dir)  # beyond the tip, touching it
    res = {}
    for level in (0.3, 0.0):
        start = H.forward(dataclasses.replace(truth, angles=H.angles_from_free(
            RF.open_angles(free, 0, level))), SHAPE)  # fmt: skip
        for name, ball in (("ball", [*centre, 20.0]), ("none", [np.nan] * 4)):
            o = dataclasses.replace(obs, ball=jnp.asarray(ball, jnp.float32))
            out = _refine(start, start, o, SHAPE, LIMITS, INTR, CFG)
            kp = np.asarray(H.keypoints(out.parts, SHAPE))
            res[level, name] = (abs(np.linalg.norm(kp[4] - centre) - 20.0),
                                np.linalg.norm(kp[4] - tip),
                                np.linalg.norm(kp[5:9] - kp_true[5:9], axis=-1).max())  # fmt: skip
    assert res[0.3, "ball"][0] < 5.0 and res[0.3, "ball"][1] < 15.0, res
    assert res[0.3, "none"][0] > 50.0, res
    assert abs(res[0.0, "ball"][0] - res[0.0, "none"][0]) < 1.0, res  # out of reach: no pull
    # the index finger stays where its data are (the others are moved apart a few mm by the
    # collision term: seed 20's middle and ring fingers overlap in the model)
    assert max(r[2] for r in res.values()) < 3.0, res


def test_dip_coupling_residual_matches_numpy():
    """The coupling's residuals are (DIP − ratio·PIP)/σ of the four fingers (NumPy from the
    free-angle layout), appended last; off, they are absent and the rest is unchanged."""
    pose = _pose(3)
    obs, _ = _observe(pose)
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    prior = RF.Prior.of(pose)
    params = RF.params_from(pose, pose.palm_rotation)
    off = CFG.replace(coupling=None, contact=None)
    on = off.replace(coupling=RF.CouplingTerm(ratio=0.6, sigma=0.2))
    r_off, r_on = (np.asarray(_residuals(params, pose.palm_rotation, data, prior, SHAPE,
                                        LIMITS, INTR, c)) for c in (off, on))  # fmt: skip
    free = np.asarray(H.free_angles(pose.angles))
    # finger k's free angles: MCP flexion, MCP abduction, PIP, DIP at 4k+1 … 4k+4
    want = [(free[4 * k + 4] - 0.6 * free[4 * k + 3]) / 0.2 for k in range(1, 5)]
    assert len(r_on) == len(r_off) + 4
    np.testing.assert_allclose(r_on[:-4], r_off, rtol=1e-6)
    np.testing.assert_allclose(r_on[-4:], want, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError):
        RF.CouplingTerm(ratio=1.5)
    with pytest.raises(ValueError):
        RF.CouplingTerm(sigma=0.0)


def test_temporal_angles_are_bounded_and_a_held_digits_posture_is_not():
    """The angles' temporal residuals are ρ(Δ/σ) = (Δ/σ)/√(1 + (Δ/σ/c)²) with σ
    ``temporal_angle_sigma`` and c ``temporal_angle_robust`` (NumPy; None: Δ/σ). The held
    posture: for a digit the contact term holds, the residuals of its abduction and twist (the
    thumb's CMC abduction and twist, free angles 1 and 2; a finger's MCP abduction, 4k + 2) are
    Δ/``held_posture_sigma`` instead, unbounded — and so for a digit only hidden, which
    ``HeldPosture.hidden`` holds too; every other residual, and every residual of a digit not
    held, is unchanged."""
    pose = _pose(3)
    obs, _ = _observe(pose)
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    moved = dataclasses.replace(pose, angles=pose.angles + 0.1 * jnp.asarray(H.FREE_DOF))
    params = RF.params_from(moved, pose.palm_rotation)
    off = CFG.replace(held=None)
    on = CFG.replace(held__sigma=0.02)
    linear = off.replace(temporal__angle_robust=None)
    sigma, c = CFG.temporal.angle_sigma, CFG.temporal.angle_robust
    assert c is not None  # the defaults bound the term
    held = jnp.array([True, False, True, False, False])  # the thumb and the middle finger
    none = jnp.zeros(5, bool)
    # held by the contact term, or only hidden (``HeldPosture.hidden``: ``held`` without contact)
    for contact, hidden, scaled in ((held, None, [1, 2, 10]), (none, held, [1, 2, 10]),
                                    (none, None, [])):  # fmt: skip
        prior = RF.Prior.of(pose, contact, jnp.full(3, jnp.nan), held=hidden)
        r_off, r_on, r_lin = (np.asarray(_residuals(params, pose.palm_rotation, data, prior,
                              SHAPE, LIMITS, INTR, k)) for k in (off, on, linear))  # fmt: skip
        # the 21 angle residuals, in free-angle order (hand.FREE_DOF): only they are bounded
        ang = np.flatnonzero(~np.isclose(r_lin, r_off, rtol=1e-6, atol=1e-7))
        assert len(ang) == 21 and np.all(np.diff(ang) == 1), ang
        np.testing.assert_allclose(r_lin[ang], 0.1 / sigma, rtol=1e-4)
        r = 0.1 / sigma
        np.testing.assert_allclose(r_off[ang], r / np.sqrt(1 + (r / c) ** 2), rtol=1e-4)
        changed = np.flatnonzero(~np.isclose(r_on, r_off, rtol=1e-6, atol=1e-7))
        np.testing.assert_array_equal(changed, ang[scaled])
        np.testing.assert_allclose(r_on[changed], 0.1 / 0.02, rtol=1e-4)
    with pytest.raises(ValueError):
        RF.HeldPosture(sigma=0.0)
    with pytest.raises(ValueError):
        RF.TemporalTerm(angle_robust=0.0)


def test_thumb_twist_residual_matches_numpy():
    """The thumb-twist term is (free angle 2 − rest twist) / σ, after the temporal terms (last
    here, with the coupling and contact off); with no rest twist (NaN) it is 0; off, it is
    absent and the rest is unchanged."""
    pose = _pose(4)
    obs, _ = _observe(pose)
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    params = RF.params_from(pose, pose.palm_rotation)
    off = CFG.replace(thumb_twist=None, coupling=None, contact=None)
    on = off.replace(thumb_twist=RF.ThumbTwistTerm(sigma=0.3))
    rest = -1.1
    res = {}
    for name, cfg, twist in (("off", off, rest), ("on", on, rest), ("none", on, None)):
        prior = RF.Prior.of(pose, twist=twist)
        res[name] = np.asarray(_residuals(params, pose.palm_rotation, data, prior, SHAPE,
                                         LIMITS, INTR, cfg))  # fmt: skip
    free = np.asarray(H.free_angles(pose.angles))
    # the thumb's free angles: CMC flexion, abduction, twist, MCP, IP at 0 … 4
    assert len(res["on"]) == len(res["off"]) + 1
    np.testing.assert_allclose(res["on"][:-1], res["off"], rtol=1e-6)
    np.testing.assert_allclose(res["on"][-1], (free[2] - rest) / 0.3, rtol=1e-5)
    assert res["none"][-1] == 0.0
    with pytest.raises(ValueError):
        RF.ThumbTwistTerm(sigma=-0.1)


def _np_centre_line(centre, axis, lengths, radii, k):
    """NumPy: link k's centre line (its two ends); distal links (3, 6, … 15) end at their cap's
    centre."""
    cap = radii[k] if k % 3 == 0 else 0.0
    return centre[k] - lengths[k] / 2 * axis[k], centre[k] + (lengths[k] / 2 - cap) * axis[k]


def test_collision_residual_matches_numpy():
    """The collision term is max(ρᵢ + ρⱼ − dᵢⱼ − slack, 0)/σ for every pair of neighbouring
    fingers' links, dᵢⱼ the distance of their centre lines (a distal link's ends at its cap's
    centre; NumPy: ``test_collision``'s segment distance), appended after the
    temporal terms (last here); the fingers crossed give overlaps, the library's hand shapes
    none; off, the rest is unchanged."""
    from test_collision import ref_segment_distance

    from jaxhand.detect.library import library_angles
    from jaxhand.refine import priors

    pose = _pose(3)
    free = H.free_angles(pose.angles)
    crossed = free.at[RF.DIGIT_FREE[1][1]].set(-0.5).at[RF.DIGIT_FREE[2][1]].set(0.4)
    pose = dataclasses.replace(pose, angles=H.angles_from_free(crossed))
    obs, parts = _observe(pose)
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    prior = RF.Prior.of(pose)
    params = RF.params_from(pose, pose.palm_rotation)
    off = CFG.replace(collision=None, thumb_twist=None, coupling=None, contact=None)
    on = off.replace(collision=RF.CollisionTerm(sigma_mm=1.5, slack_mm=1.0, thumb_palm=False))
    r_off, r_on = (np.asarray(_residuals(params, pose.palm_rotation, data, prior, SHAPE,
                                        LIMITS, INTR, c)) for c in (off, on))  # fmt: skip
    pairs = priors.COLLISION_PAIRS
    assert len(pairs) == 27 and len(r_on) == len(r_off) + 27
    np.testing.assert_allclose(r_on[:-27], r_off, rtol=1e-6)
    centre, axis = np.asarray(parts.centre), np.asarray(parts.axis)
    lengths, radii = np.asarray(SHAPE.lengths), np.asarray(SHAPE.radii)

    def line(k):
        return _np_centre_line(centre, axis, lengths, radii, k)

    want = []
    for i, j in pairs:
        d = ref_segment_distance(*line(i), *line(j))
        want.append(max(radii[i] + radii[j] - d - 1.0, 0.0) / 1.5)
    np.testing.assert_allclose(r_on[-27:], want, atol=2e-3)
    assert max(want) > 3.0  # the index crosses the middle finger
    for angles in library_angles():
        lib = dataclasses.replace(pose, angles=jnp.asarray(angles))
        r = np.asarray(_residuals(RF.params_from(lib, pose.palm_rotation), pose.palm_rotation,
                                  data, prior, SHAPE, LIMITS, INTR, on))  # fmt: skip
        np.testing.assert_array_equal(r[-27:], 0.0)
    with pytest.raises(ValueError):
        RF.CollisionTerm(sigma_mm=0.0)
    with pytest.raises(ValueError):
        RF.CollisionTerm(slack_mm=-1.0)


def test_the_thumb_inside_the_palm_costs_as_numpy_says():
    """``CollisionTerm.thumb_palm``: the thumb's proximal and distal links (their ends and
    middles, NumPy here) at their radius inside the palm's truncated ellipsoid (the first-order
    distance k₀(k₀ − 1)/k₁, k₀ = |q/a|, k₁ = |q/a²|, cut by the slab |q_x| ≤ L/2) cost
    max(ρ + depth − slack, 0)/σ, after the 27 finger pairs; a thumb folded through the palm
    (metacarpal across it, the rest back over the wrist) pays, an open thumb does not."""
    from jaxhand.refine import priors

    term = RF.CollisionTerm(sigma_mm=1.5, slack_mm=1.0, thumb_palm=True)
    cfg = CFG.replace(thumb_twist=None, coupling=None, contact=None, collision=term)
    pose = _pose(3)
    free = H.free_angles(pose.angles)
    thumb = np.asarray(RF.DIGIT_FREE[0])
    through = free.at[thumb].set(np.deg2rad([75.0, 0.0, -106.0, 88.0, 11.0]))
    free = free.at[thumb].set(np.deg2rad([10.0, 40.0, -60.0, 0.0, 0.0]))  # the library's "open"
    obs, _ = _observe(pose)
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    prior = RF.Prior.of(pose)
    lengths, radii = np.asarray(SHAPE.lengths), np.asarray(SHAPE.radii)
    a = np.asarray(SHAPE.palm_axes)
    got = {}
    for name, angles in (("open", free), ("through", through)):
        p = dataclasses.replace(pose, angles=H.angles_from_free(angles))
        parts = H.forward(p, SHAPE)
        r = np.asarray(_residuals(RF.params_from(p, p.palm_rotation), p.palm_rotation, data,
                                  prior, SHAPE, LIMITS, INTR, cfg))[-6:]  # fmt: skip
        centre, rotation = np.asarray(parts.centre), np.asarray(parts.rotation)
        pts = []
        for k in priors.THUMB_IN_PALM:
            e0, e1 = _np_centre_line(centre, rotation[:, :, 0], lengths, radii, k)
            pts.append((e0, 0.5 * (e0 + e1), e1))
        pts = np.stack(pts, axis=1).reshape(6, 3)  # ends, then middles, then far ends
        rho = radii[priors.THUMB_IN_PALM]
        q = (pts - centre[0]) @ rotation[0]
        k0, k1 = np.linalg.norm(q / a, axis=1), np.linalg.norm(q / a**2, axis=1)
        sdf = np.maximum(k0 * (k0 - 1.0) / k1, np.abs(q[:, 0]) - lengths[0] / 2)
        want = np.maximum(np.tile(rho, 3) - sdf - 1.0, 0.0) / 1.5
        np.testing.assert_allclose(r, want, atol=2e-3)
        got[name] = r
    assert np.all(got["open"] == 0.0) and got["through"].max() > 3.0, got


def test_a_straight_thumbs_twist_comes_from_the_calibration():
    """The thumb's parts are cylinders: its CMC twist shows only in the plane its MCP and IP
    bend in, and a straight thumb has none. From the true pose with a straight thumb's twist
    40° off, the data leave it there; the calibration's twist (``rest_twist``) brings it back.
    A bent thumb whose calibration is 20° off keeps the twist its data show. (No calibration is
    a NaN rest twist, so that every call shares one compiled refinement.)"""
    truth = _pose(20, spread=0.15)
    free = H.free_angles(truth.angles)
    err = {}
    for level in (0.0, 0.6):
        pose = dataclasses.replace(truth, angles=H.angles_from_free(RF.open_angles(free, 0, level)))
        obs, _ = _observe(pose)
        twist = float(pose.angles[0, 2])
        for off, rest_off in ((40.0, 0.0), (0.0, 20.0)):
            start = H.forward(dataclasses.replace(
                pose, angles=pose.angles.at[0, 2].add(np.deg2rad(off))), SHAPE)  # fmt: skip
            for rest in (np.nan, twist + np.deg2rad(rest_off)):
                out = _refine(start, start, obs, SHAPE, LIMITS, INTR, CFG, None, rest)
                a, _ = H.joint_angles(out.parts, SHAPE)
                err[level, off, bool(np.isfinite(rest))] = abs(np.rad2deg(float(a[0, 2]) - twist))
    assert err[0.0, 40.0, False] > 25.0 and err[0.0, 40.0, True] < 8.0, err
    assert err[0.6, 0.0, True] < 3.0, err  # the data win over a calibration 20° off


def test_a_thumb_bent_back_closes_at_its_mcp_and_ip():
    """A thumb closed at its MCP and IP (1.1 rad) with its CMC nearly straight (−10°), as in a
    fist; the start has it bent back (−25°, −28°). The flexion levels of every joint put its
    metacarpal 34° or 69° off and LM does not get back from there; the MCP and IP alone at a
    level (``reopen_thumb_distal``) do."""
    truth = _pose(9, spread=0.1)
    free = H.free_angles(truth.angles)
    closed = free.at[0].set(np.deg2rad(-10.0)).at[np.array([3, 4])].set(1.1)
    pose = dataclasses.replace(truth, angles=H.angles_from_free(closed))
    obs, parts = _observe(pose)
    kp_true = np.asarray(H.keypoints(parts, SHAPE))
    back = closed.at[np.array([3, 4])].set(jnp.deg2rad(jnp.array([-25.0, -28.0])))
    start = H.forward(dataclasses.replace(pose, angles=H.angles_from_free(back)), SHAPE)
    err = {}
    for distal, cfg in ((True, CFG), (False, UNRULED)):  # (no object: occlusion rule idle)
        out = _refine(start, start, obs, SHAPE, LIMITS, INTR, cfg)
        e = np.linalg.norm(np.asarray(H.keypoints(out.parts, SHAPE)) - kp_true, axis=-1)
        err[distal] = (e[1:5].mean(), e[5:].max())  # the thumb's keypoints; the others'
    assert err[True][0] < 3.0 and err[False][0] > 20.0 and err[True][1] < 3.0, err


def test_a_start_that_slid_is_moved_back_along_its_palm():
    """``starts.shifted``: of the start moved ± each distance along each palm axis, the lowest
    in cost is taken when lower than the start. With the data 40 mm along the hand's axis
    (a palm's first column, here not a camera axis) that move wins; with the start already
    best it is kept."""
    from jaxhand.refine import starts

    truth = _pose(4)
    base = truth.palm_rotation
    start = RF.params_from(truth, base)
    axis = np.asarray(truth.palm_rotation)[:, 0]
    target = np.asarray(truth.wrist) + 40.0 * axis

    def cost(p):  # a stand-in objective: distance of the wrist from the data's
        return jnp.sum((p["wrist"] - target) ** 2)

    moved = starts.shifted(cost, start, base, (20.0, 40.0))
    np.testing.assert_allclose(np.asarray(moved["wrist"]), target, atol=1e-3)
    np.testing.assert_array_equal(np.asarray(moved["angles"]), np.asarray(start["angles"]))
    at = dict(start, wrist=jnp.asarray(target, jnp.float32))
    kept = starts.shifted(cost, at, base, (20.0, 40.0))
    np.testing.assert_array_equal(np.asarray(kept["wrist"]), np.asarray(at["wrist"]))


def _cylinder_distance_by_sampling(pts, end, direction, radius, length, n=400):
    """Signed distance of pts (P, 3) to a flat-ended cylinder (axis from ``end`` back along
    −direction for ``length``), brute force: the nearest of dense samples on its side and
    both caps, negative inside."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b  # (n, 3)
    t = np.linspace(0.0, length, 120)
    side = end - t[:, None, None] * d + radius * ring[None]
    disc = np.linspace(0.0, radius, 40)[:, None, None] * ring[None]
    surface = np.concatenate([side.reshape(-1, 3), (end + disc).reshape(-1, 3),
                              (end - length * d + disc).reshape(-1, 3)])  # fmt: skip
    dist = np.concatenate([
        np.min(np.linalg.norm(chunk[:, None] - surface[None], axis=-1), axis=1)
        for chunk in np.array_split(pts, max(1, len(pts) // 20))
    ])  # fmt: skip
    along = (end - pts) @ d  # 0 at the wrist end, length at the far end
    across = np.linalg.norm((pts - end) - ((pts - end) @ d)[:, None] * d, axis=1)
    inside = (along > 0) & (along < length) & (across < radius)
    return np.where(inside, -dist, dist)


def test_forearm_distance_matches_a_sampled_cylinder():
    rng = np.random.default_rng(5)
    end = np.array([20.0, -30.0, 900.0])
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    radius, length = 25.0, 150.0
    pts = end - rng.uniform(-40, 190, (300, 1)) * direction + rng.normal(0, 22, (300, 3))
    f32 = (jnp.asarray(x, jnp.float32) for x in (pts, end, direction))
    got = np.asarray(RF.forearm_distance(*f32, radius, length))
    want = _cylinder_distance_by_sampling(pts, end, direction, radius, length)
    np.testing.assert_allclose(got, want, atol=0.6)  # the samples lie ≤ 0.4 mm apart


def _with_forearm_points(obs, pose, direction, n=300):
    """``obs``'s data plus ``n`` points on a 25 mm cylinder's visible half from the model's
    wrist back 80 mm against ``direction``, and the arm fit along ``direction``."""
    data = RF.sample_data(obs, INTR, CFG.data.n_points)
    rng = np.random.default_rng(1)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    a = np.cross(d, [0.0, 0.0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    b = -b if b[2] > 0 else b  # towards the camera
    phi = rng.uniform(-1.2, 1.2, n)
    t = rng.uniform(5.0, 80.0, n)
    wrist = np.asarray(pose.wrist, float)
    arm = wrist - t[:, None] * d + 25.0 * (np.cos(phi)[:, None] * b + np.sin(phi)[:, None] * a)
    pts = jnp.concatenate([data.points, jnp.asarray(arm, jnp.float32)])
    z = pts[:, 2]
    return dataclasses.replace(
        data, points=pts, x=pts[:, 0] / z, y=pts[:, 1] / z, depth=z,
        weight=jnp.concatenate([data.weight, jnp.ones(n)]), forearm=jnp.asarray(d, jnp.float32),
    )  # fmt: skip


def test_the_forearm_stub_explains_the_forearm_points_and_no_hand_point():
    """With the stub, points on the forearm behind the wrist cost almost nothing where the hand
    alone leaves them far from every part; the hand's own points cost what they did. Without
    an arm fit (NaN) the stub lies along the palm's axis."""
    pose = _pose(4, spread=0.1)
    obs, parts = _observe(pose)
    palm_axis = np.asarray(parts.rotation[0][:, 0])
    data = _with_forearm_points(obs, pose, palm_axis)
    prior = RF.Prior.of(pose)
    params = RF.params_from(pose, pose.palm_rotation)
    hand_only = CFG.replace(contact=None, points__forearm=None)
    stub = hand_only.replace(points__forearm=0.6)
    n_hand = RF.sample_data(obs, INTR, CFG.data.n_points).points.shape[0]

    def points_residuals(cfg, data):
        r = _residuals(params, pose.palm_rotation, data, prior, SHAPE, LIMITS, INTR, cfg)
        return np.asarray(r[: data.points.shape[0]])

    off, on = points_residuals(hand_only, data), points_residuals(stub, data)
    assert np.median(np.abs(off[n_hand:])) > 2.0  # the hand alone cannot explain them
    assert np.percentile(np.abs(on[n_hand:]), 90) < 0.5
    np.testing.assert_allclose(on[:n_hand], off[:n_hand], atol=1e-4)
    no_fit = dataclasses.replace(data, forearm=RF.sample_data(obs, INTR, 8).forearm)  # no arm
    np.testing.assert_allclose(points_residuals(stub, no_fit), on, atol=1e-4)
    with pytest.raises(ValueError):
        RF.PointsTerm(forearm=0.0)


def _params(angles=None, w=None):
    return {
        "wrist": jnp.zeros(3),
        "w": jnp.zeros(3) if w is None else jnp.asarray(w, jnp.float32),
        "angles": jnp.zeros(21) if angles is None else jnp.asarray(angles, jnp.float32),
    }


def test_the_four_fingers_move_together_where_no_one_of_them_alone_lowers_the_cost():
    """A cost that only the four fingers at 0.6 rad together lower (each finger alone there
    raises it, as when several fingers are wrong and each one's data is claimed by another):
    ``StartSearch.fingers_together`` finds it, the digit-by-digit levels alone do not."""
    from jaxhand.refine import starts
    from jaxhand.refine.parameters import flexion_index

    idx = jnp.asarray(np.stack([flexion_index(d) for d in range(1, 5)]))

    def cost(p):
        n = jnp.sum(jnp.all(jnp.abs(p["angles"][idx] - 0.6) < 1e-4, axis=1))
        return jnp.where(n == 4, 1.0, 10.0 + n)

    found = {}
    for together in (False, True):
        search = RF.StartSearch(fingers_together=together, abductions=None)
        p, c = starts.flexion_levels(cost, _params(), None, search)
        found[together] = (float(c), np.asarray(p["angles"])[np.asarray(idx)].ravel())
    assert found[False][0] == 10.0 and np.all(found[False][1] == 0.0), found
    assert found[True][0] == 1.0 and np.allclose(found[True][1], 0.6), found
    skip = jnp.array([False, False, True, False, False])  # the middle finger behind an object
    search = RF.StartSearch(fingers_together=True, abductions=None)
    p, c = starts.flexion_levels(cost, _params(), None, search, skip)
    assert float(c) == 10.0  # the fingers together would move it: not tried


def test_a_digit_candidate_is_kept_only_where_it_lowers_the_cost_by_more_than_the_margin():
    """``StartSearch.margin``: the index finger at 0.6 rad lowers the cost by 2, the middle
    finger at 0.9 by 20; with a margin of 5 only the middle finger's candidate is kept, with
    none both are."""
    from jaxhand.refine import starts
    from jaxhand.refine.parameters import flexion_index

    index, middle = (jnp.asarray(flexion_index(d)) for d in (1, 2))

    def cost(p):
        a = p["angles"]
        at = lambda idx, lv: jnp.all(jnp.abs(a[idx] - lv) < 1e-4)  # noqa: E731
        return 100.0 - 2.0 * at(index, 0.6) - 20.0 * at(middle, 0.9)

    for margin, want in ((0.0, 78.0), (5.0, 80.0)):
        search = RF.StartSearch(abductions=None, thumb_distal=False, margin=margin)
        p, c = starts.flexion_levels(cost, _params(), None, search)
        assert float(c) == want, (margin, float(c))
        a = np.asarray(p["angles"])
        assert np.allclose(a[np.asarray(middle)], 0.9)
        assert np.allclose(a[np.asarray(index)], 0.6 if margin == 0.0 else 0.0)


def test_a_start_is_turned_about_its_wrist_where_that_lowers_the_cost():
    """``starts.turned``: a cost whose minimum is the palm turned 0.2 rad about its normal
    from the start picks that turn among the ± turns of 0.1 and 0.2 rad, the wrist
    and angles unchanged; a start at a cost's minimum is kept."""
    from jaxhand.refine import starts

    base = jnp.asarray(rot.exp_so3(jnp.array([0.3, -0.2, 0.5])))
    start = _params(angles=jnp.linspace(0.0, 0.5, 21), w=[0.1, 0.0, -0.1])
    R0 = base @ rot.exp_so3(start["w"])
    target = rot.exp_so3(R0[:, 2] * -0.2) @ R0  # turned about the palm's normal

    def cost(p):
        R = base @ rot.exp_so3(p["w"])
        return jnp.sum((R - target) ** 2)

    out = starts.turned(cost, start, base, (0.1, 0.2))
    np.testing.assert_allclose(np.asarray(base @ rot.exp_so3(out["w"])), target, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(out["angles"]), np.asarray(start["angles"]))
    np.testing.assert_array_equal(np.asarray(out["wrist"]), np.asarray(start["wrist"]))
    kept = starts.turned(lambda p: jnp.sum(p["w"] ** 2), _params(), base, (0.2,))
    np.testing.assert_array_equal(np.asarray(kept["w"]), np.zeros(3))
