"""Tests of jaxhand.evidence against a plain-NumPy reference of eqs. 2.12–2.13 and §2.6.4."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_render import np_render_part  # the NumPy ray–quadric reference of §2.6.2

from jaxhand import evidence as E
from jaxhand import hand as H
from jaxhand import hypotheses as hy
from jaxhand.camera import KINECT_V1, pixel_rays
from jaxhand.observation import make_observation

SHAPE = H.HandShape.default()
HCFG = hy.HypothesisConfig(n_directions=7, n_twists=3, n_positions=7)
# One configuration for most tests (each configuration compiles anew): raw log φ, and patches
# big enough for stride 1 everywhere, so that they hold every pixel of every part.
RAW = E.EvidenceConfig(finger_patch=(32,) * 15, palm_patch=64, normalize=False)
WRIST = (0.0, 60.0, 1200.0)


def render_image(parts, k_list=range(16), window=90):
    """NumPy depth image (480, 640) mm of the given parts (0 = nothing), by the reference."""
    C, Rr = np.asarray(parts.centre, np.float64), np.asarray(parts.rotation, np.float64)
    uv = KINECT_V1.fx * C[0, :2] / C[0, 2] + [KINECT_V1.cx, KINECT_V1.cy]
    u0, v0 = int(uv[0]) - window, int(uv[1]) - window
    uu, vv = np.meshgrid(np.arange(u0, u0 + 2 * window), np.arange(v0, v0 + 2 * window))
    v = pixel_rays(uu.ravel(), vv.ravel(), KINECT_V1)
    d = np.full(len(v), np.inf)
    for k in k_list:
        d = np.minimum(d, np_render_part(k, C[k], Rr[k], SHAPE, v))
    img = np.zeros(KINECT_V1.shape)
    img[v0 : v0 + 2 * window, u0 : u0 + 2 * window] = np.where(np.isfinite(d), d, 0).reshape(
        uu.shape
    )
    return img


def noisy_observation(img, seed=0, drop=0.0):
    rng = np.random.default_rng(seed)
    mask = img > 0
    if drop:
        mask &= rng.random(img.shape) > drop
    depth = np.where(mask, img + rng.normal(0.0, 2.0, img.shape), 0.0).astype(np.float32)
    centre = np.asarray(PARTS.centre[0])
    return make_observation(depth, mask, centre, KINECT_V1)


PARTS = H.forward(H.KinematicPose.rest(wrist=WRIST), SHAPE)


@pytest.fixture(scope="module")
def hand_obs():
    return noisy_observation(render_image(PARTS), seed=0, drop=0.1)


@pytest.fixture(scope="module")
def hyp():
    return hy.generate(PARTS, HCFG)


_evidence = jax.jit(E.log_evidence, static_argnames=("intrinsics", "cfg"))
_factored = jax.jit(E.log_evidence_factored, static_argnames=("intrinsics", "cfg"))


# ----------------------------------------------------------------------------- NumPy reference


def np_log_phi(k, centre, Rm, obs, cfg: E.EvidenceConfig, margin=40, reference=None):
    """Eqs. 2.12–2.13 (+ §2.6.4) over the whole crop and a ``margin`` around it, written directly
    from the thesis: the model patch M of every pixel, δ = |M − D| where D has data, else the
    distance to the nearest data pixel (m, n) of ``obs.nearest``, the mean of δ over {M ≠ 0};
    tips: ε over the extension. Outside the crop there is no data, and the nearest data pixel
    is that of the closest crop pixel (the documented rule). With ``cfg.self_occlusion`` the
    part-pose ``reference`` is rendered part by part: where its part k lies more than the margin
    behind its front surface F, and F and the data both lie that far in front of M, the
    composite depth is F and δ = |F − D|."""
    D0 = np.asarray(obs.depth, np.float64)
    S = D0.shape[0]
    g = np.arange(-margin, S + margin)
    jj, ii = np.meshgrid(g, g)
    inside = (ii >= 0) & (ii < S) & (jj >= 0) & (jj < S)
    ci, cj = np.clip(ii, 0, S - 1), np.clip(jj, 0, S - 1)
    D = np.where(inside, D0[ci, cj], 0.0)
    near = np.asarray(obs.nearest)[ci, cj]
    u0, v0 = np.asarray(obs.origin)
    v = pixel_rays(u0 + jj.ravel(), v0 + ii.ravel(), KINECT_V1)
    M = np_render_part(k, centre, Rm, SHAPE, v).reshape(ii.shape)
    model = np.isfinite(M)
    use = model
    if cfg.occlusion:  # §5.3: data substantially in front of the model
        with np.errstate(invalid="ignore"):
            use = model & ~((D > 0) & (D < M - cfg.occlusion_margin_mm))
    w = cfg.palm_weight if k == 0 else cfg.weight
    m, n = near[..., 0], near[..., 1]
    with np.errstate(invalid="ignore"):
        nearest = np.sqrt((ii - m) ** 2 + (jj - n) ** 2 + w * (M - D0[m, n]) ** 2)
        delta = np.where(D > 0, np.abs(M - D), nearest)
    hidden_px = 0
    if cfg.self_occlusion:
        C, Rr = np.asarray(reference.centre, np.float64), np.asarray(reference.rotation, np.float64)
        ref = np.stack([np_render_part(j, C[j], Rr[j], SHAPE, v).reshape(ii.shape)
                        for j in range(16)])  # fmt: skip
        front = ref.min(axis=0)
        mm = cfg.self_occlusion_margin_mm
        with np.errstate(invalid="ignore"):
            hidden = np.isfinite(ref[k]) & (ref[k] > front + mm)
            occ = model & hidden & (front < M - mm) & (D > 0) & (D < M - mm)
        delta = np.where(occ, np.abs(front - D), delta)
        hidden_px = int(occ.sum())
    n_model = model.sum()
    mean = delta[use].mean() if use.sum() else (cfg.empty_delta_mm if not n_model else 0.0)
    alpha = use.sum() / n_model if n_model else 1.0
    eps = 0.0
    if k in H.DISTAL_PARTS and cfg.tip_extension_mm > 0:
        ext_len = cfg.tip_extension_mm
        Me = np_render_part(k, centre, Rm, SHAPE, v, tip_extension=ext_len).reshape(ii.shape)
        ext = np.isfinite(Me) & ~model
        with np.errstate(invalid="ignore"):
            inl = ext & (D > 0) & (np.abs(Me - D) < cfg.tip_inlier_mm)
        eps = inl.sum() / max(ext.sum(), 1)
    stats = dict(n_model=n_model, n_nearest=int((model & (D == 0)).sum()), eps=eps, alpha=alpha,
                 hidden=hidden_px)  # fmt: skip
    return -alpha * (mean / cfg.sigma) ** 2 - (eps / cfg.sigma_tip) ** 2, stats


def test_matches_numpy_reference(hand_obs, hyp):
    """log φ of sampled hypotheses of every part equals the NumPy reference; the nearest-pixel
    branch (eq. 2.12) and the tip term are exercised."""
    le = np.asarray(_evidence(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    assert le.shape == (16, HCFG.n) and le.dtype == np.float32
    fc, fr = np.asarray(hyp.flat_centre(), np.float64), np.asarray(hyp.flat_rotation(), np.float64)
    rng = np.random.default_rng(3)
    n_nearest, tips_with_eps = 0, 0
    for k in range(16):
        for n in [HCFG.previous_index, *rng.choice(HCFG.n, 2, replace=False)]:
            ref, stats = np_log_phi(k, fc[k, n], fr[k, n], hand_obs, RAW)
            assert stats["n_model"] > 0
            n_nearest += stats["n_nearest"]
            tips_with_eps += stats["eps"] > 0
            np.testing.assert_allclose(
                le[k, n], ref, rtol=2e-3, atol=2e-3, err_msg=f"part {k} n {n}"
            )
    assert n_nearest > 100
    assert tips_with_eps > 0


def test_true_pose_scores_best():
    """For each part, on data rendered from that part alone (+ noise), the true pose has the
    highest evidence among the perturbed hypotheses (for a cylinder, tied over its twists)."""
    h = hy.generate(PARTS, HCFG)
    for k in range(16):
        obs = noisy_observation(render_image(PARTS, [k]), seed=k)
        le = np.asarray(_evidence(h, obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
        best = le[k].max()
        assert le[k, HCFG.previous_index] >= best - 1e-6, k
        # the runner-up position/direction is clearly worse
        d, t, p = (np.asarray(x) for x in h.unravel(np.arange(HCFG.n)))
        other = (d != 0) | (p != 0)
        if k == 0:
            other |= t != HCFG.zero_twist
        assert le[k, other].max() < best - 0.05, k


def test_occlusion_option_vs_numpy(hyp):
    """§5.3: with a board 60 mm in front of part of the hand, the occlusion-aware evidence
    −α(δ̄/σ)² equals the NumPy reference, α < 1 where the board covers a part, and unoccluded
    parts are unchanged."""
    img = render_image(PARTS)
    c = KINECT_V1.fx * np.asarray(PARTS.centre[5, :2]) / 1200.0 + [KINECT_V1.cx, KINECT_V1.cy]
    u, v = int(c[0]), int(c[1])
    board = np.zeros_like(img, bool)
    board[v - 40 : v + 4, u - 30 : u + 30] = True  # over the index's intermediate phalanx
    img = np.where(board, float(PARTS.centre[5, 2]) - 60.0, img)
    obs = noisy_observation(img, seed=5)
    occ = dataclasses.replace(RAW, occlusion=True)
    le = np.asarray(_evidence(hyp, obs, SHAPE, intrinsics=KINECT_V1, cfg=occ))
    plain = np.asarray(_evidence(hyp, obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    fc, fr = np.asarray(hyp.flat_centre(), np.float64), np.asarray(hyp.flat_rotation(), np.float64)
    n = HCFG.previous_index
    alphas = {}
    for k in (0, 4, 5, 6, 13):
        ref, stats = np_log_phi(k, fc[k, n], fr[k, n], obs, occ)
        alphas[k] = stats["alpha"]
        np.testing.assert_allclose(le[k, n], ref, rtol=2e-3, atol=2e-3, err_msg=f"part {k}")
    assert alphas[5] < 0.5 and alphas[13] == 1.0
    # the true pose of the covered part scores far better with the option than without
    assert le[5, n] > plain[5, n] + 10
    np.testing.assert_allclose(le[13, n], plain[13, n], atol=1e-5)


def test_self_occlusion_vs_numpy():
    """Self-occlusion labelled by a reference pose: with the thumb's distal part lying 30 mm in
    front of the palm, on data rendered from that whole pose, (1) the evidence equals the NumPy
    reference for hypotheses of every part; (2) the palm's true pose, partly hidden, is no longer
    charged for the thumb in front of it (the thesis's evidence charges it ~|30 mm| per hidden
    pixel) and scores best among its hypotheses; (3) parts that nothing hides are unchanged."""
    centre = np.array(PARTS.centre)
    centre[3] = centre[0] + [5.0, 10.0, -30.0]  # the thumb tip over the palm, towards the camera
    ref = H.PartPoses(jnp.asarray(centre), PARTS.rotation)
    obs = noisy_observation(render_image(ref), seed=7)
    h = hy.generate(ref, HCFG)
    so = dataclasses.replace(RAW, self_occlusion=True)
    le = np.asarray(_evidence(h, obs, SHAPE, intrinsics=KINECT_V1, cfg=so, reference=ref))
    plain = np.asarray(_evidence(h, obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    fc, fr = np.asarray(h.flat_centre(), np.float64), np.asarray(h.flat_rotation(), np.float64)
    n0 = HCFG.previous_index
    rng = np.random.default_rng(4)
    hidden = {}
    for k in range(16):
        for n in [n0, *rng.choice(HCFG.n, 2, replace=False)]:
            want, stats = np_log_phi(k, fc[k, n], fr[k, n], obs, so, reference=ref)
            hidden[k] = hidden.get(k, 0) + stats["hidden"]
            np.testing.assert_allclose(le[k, n], want, rtol=2e-3, atol=2e-3, err_msg=f"{k} {n}")
    assert hidden[0] > 20  # the palm's pixels under the thumb tip took the composite branch
    assert le[0, n0] > plain[0, n0] + 5
    assert le[0, n0] >= le[0].max() - 1e-6
    # parts the reference hides nowhere (by its own render) are unchanged
    _, bits = E.reference_occlusion(ref, SHAPE, obs.origin, obs.crop_size, KINECT_V1,
                                    so.self_occlusion_margin_mm)  # fmt: skip
    bits = np.asarray(bits).astype(np.int64)
    free = [k for k in range(16) if not np.any((bits >> k) & 1)]
    assert len(free) >= 8 and 0 not in free
    for k in free:
        assert hidden[k] == 0
        np.testing.assert_allclose(le[k], plain[k], atol=1e-5, err_msg=str(k))
    with pytest.raises(ValueError, match="reference"):
        E.log_evidence(h, obs, SHAPE, KINECT_V1, so)
    with pytest.raises(ValueError, match="alternatives"):
        E.EvidenceConfig(occlusion=True, self_occlusion=True)


def test_twist_sharing_and_factored_shape(hand_obs, hyp):
    f = _factored(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW)
    assert f.fingers.shape == (15, HCFG.n_directions, HCFG.n_positions)
    assert f.palm.shape == (HCFG.n_directions, HCFG.n_twists, HCFG.n_positions)
    full = np.asarray(f.full())
    plain = np.asarray(_evidence(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    np.testing.assert_allclose(full, plain, rtol=1e-4, atol=1e-4)  # two compilations
    per = full.reshape(16, HCFG.n_directions, HCFG.n_twists, HCFG.n_positions)
    for t in range(HCFG.n_twists):
        np.testing.assert_array_equal(per[1:, :, t], np.asarray(f.fingers))
    assert np.any(per[0, :, 0] != per[0, :, 1])  # the palm is not rotationally symmetric


def test_cpu_compiler_options_agree(hand_obs, hyp):
    """The fast CPU compilation (reassociated sums, IEEE infinities/NaNs/division kept) gives
    the same evidence up to rounding, and the same best hypotheses."""
    fast = jax.jit(
        lambda h, o: E.log_evidence(h, o, SHAPE, KINECT_V1, RAW),
        compiler_options=E.CPU_COMPILER_OPTIONS,
    )
    a = np.asarray(_evidence(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    b = np.asarray(fast(hyp, hand_obs))
    assert np.all(np.isfinite(b))
    np.testing.assert_array_equal(a.argmax(axis=1), b.argmax(axis=1))
    rel = np.abs(a - b) / np.maximum(1.0, np.abs(a))
    assert np.median(rel) < 1e-4 and np.mean(rel > 1e-3) < 0.01


def test_empty_patch_and_off_crop(hand_obs):
    """A hypothesis whose model has no pixel (behind the camera) gets the finite 'empty' value;
    one far off the crop has model pixels without data: finite and bad."""
    centre = np.array(PARTS.centre)
    centre[5] = [0.0, 0.0, -300.0]  # behind the camera
    centre[9] = [400.0, 0.0, 1200.0]  # far outside the crop
    parts = H.PartPoses(jnp.asarray(centre), PARTS.rotation)
    raw = np.asarray(E.pose_log_evidence(parts, hand_obs, SHAPE, KINECT_V1, RAW))
    assert np.all(np.isfinite(raw))
    np.testing.assert_allclose(raw[5], -((RAW.empty_delta_mm / RAW.sigma) ** 2), rtol=1e-6)
    assert raw[9] < -100 and np.all(raw[[1, 12]] > -5)


def test_normalised_and_no_data(hand_obs, hyp):
    """Max-normalised per part (§2.5.1); an observation without data gives 0 everywhere."""
    norm = dataclasses.replace(RAW, normalize=True)
    raw = np.asarray(_evidence(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=RAW))
    le = np.asarray(_evidence(hyp, hand_obs, SHAPE, intrinsics=KINECT_V1, cfg=norm))
    np.testing.assert_allclose(le, raw - raw.max(axis=1, keepdims=True), atol=1e-4)
    np.testing.assert_allclose(le.max(axis=1), 0.0, atol=1e-4)
    no_data = dataclasses.replace(hand_obs, ok=jnp.asarray(False))
    out = np.asarray(_evidence(hyp, no_data, SHAPE, intrinsics=KINECT_V1, cfg=norm))
    np.testing.assert_array_equal(out, 0.0)


def _euler_parts(centre, euler):
    return H.PartPoses.from_euler(centre, euler)


@jax.jit
def _grads(centre, euler, obs):
    def total(c, e):
        return jnp.sum(E.pose_log_evidence(_euler_parts(c, e), obs, SHAPE, KINECT_V1, RAW))

    return jax.grad(total, argnums=(0, 1))(centre, euler)


def test_gradients_finite_at_misses_grazing_and_parallel(hand_obs):
    """jax.grad of the evidence with respect to every part's centre and Euler angles is finite:
    at the true pose (grazing silhouette rays), off the data, off the crop, behind the camera,
    and with a finger pointing straight at the camera (rays parallel to its axis)."""
    centre0 = np.asarray(PARTS.centre)
    euler0 = np.asarray(PARTS.euler())
    cases = {"true": (centre0, euler0)}
    c = centre0.copy()
    c[1:] += [40.0, 0.0, 0.0]
    cases["off the data"] = (c, euler0)
    c = centre0.copy()
    c[6] = [4000.0, 0.0, 1200.0]
    c[9, 2] = -100.0
    cases["off the crop / behind"] = (c, euler0)
    e = euler0.copy()
    e[7] = [0.0, -math.pi / 2, 0.0]  # axis along +z: R[:,0] = (0, 0, 1)
    e[8] = [0.3, math.pi / 2, 0.1]  # axis along −z
    cases["axis along the rays"] = (centre0, e)
    for name, (c, e) in cases.items():
        gc, ge = _grads(jnp.asarray(c, jnp.float32), jnp.asarray(e, jnp.float32), hand_obs)
        assert np.all(np.isfinite(np.asarray(gc))) and np.all(np.isfinite(np.asarray(ge))), name
    # and the gradient carries signal: pulling a displaced part's centre back reduces the error
    c = centre0.copy()
    c[15, 2] += 4.0
    gc, _ = _grads(jnp.asarray(c, jnp.float32), jnp.asarray(euler0, jnp.float32), hand_obs)
    assert float(gc[15, 2]) < 0


def test_config():
    assert E.EvidenceConfig.for_distance(1200.0) == E.EvidenceConfig()
    near = E.EvidenceConfig.for_distance(600.0)
    assert all(
        a > b for a, b in zip(near.finger_patch, E.EvidenceConfig().finger_patch, strict=True)
    )
    assert hash(E.EvidenceConfig()) == hash(E.EvidenceConfig())
    assert math.isclose(E.EvidenceConfig().sigma, math.sqrt(8))
    with pytest.raises(ValueError):
        E.EvidenceConfig(finger_patch=(10, 10, 10))
