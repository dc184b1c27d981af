"""Segmenter (Algorithm 3 steps 1–7) end to end on a constructed scene, and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_segment_scenes import SKIN_CBCR, SKIN_COV, seated_scene

from jaxhand.camera import KINECT_V1
from jaxhand.io.base import Frame
from jaxhand.observation import HandObservation
from jaxhand.segment import (
    PalmCutCheck,
    SegmentConfig,
    Segmenter,
    SkinModel,
    TableRescue,
    WristInPalm,
    palm_from_keypoints,
)

SKIN = SkinModel(mean=SKIN_CBCR, cov=SKIN_COV)


@pytest.fixture(scope="module", params=[900.0, 1900.0])
def scene(request):
    return seated_scene(distance=request.param)


def _frame(s, color=True):
    return Frame(index=0, timestamp=0.0, depth_mm=s["depth"], color=s["color"] if color else None)


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.mark.parametrize("color", [True, False])
def test_hand_mask_and_arm(scene, color):
    """Table (skin-coloured) removed, arm fitted, hand pixels distal of the wrist found."""
    seg = Segmenter(KINECT_V1, skin=SKIN if color else None, seed=0)
    r = seg.segment(_frame(scene, color), hand_point=scene["palm"])
    assert r.error is None and r.ok
    assert ("depth_only" in r.flags) != color
    assert r.plane is not None and "no_plane" not in r.flags
    assert _iou(r.hand_mask, scene["hand"]) > 0.95
    assert np.linalg.norm(r.arm.elbow - scene["arm"][1]) < 10.0
    assert np.linalg.norm(r.arm.wrist - scene["arm"][2]) < 10.0
    obs = r.observation
    assert isinstance(obs, HandObservation) and obs.depth.shape == (128, 128)
    assert int(obs.n_points) == int(r.hand_mask[obs_window(obs)].sum())
    assert np.allclose(np.asarray(obs.arm), r.arm.points, atol=1e-3)
    assert set(r.images) >= {"plane", "region", "hand"}


def obs_window(obs):
    u0, v0 = (int(x) for x in np.asarray(obs.origin))
    S = obs.crop_size
    return slice(v0, v0 + S), slice(u0, u0 + S)


def test_first_frame_without_hand_point(scene):
    """No init, no tracking: the region nearest the camera gives the hand point."""
    seg = Segmenter(KINECT_V1, skin=SKIN, seed=1)
    r = seg.segment(_frame(scene))
    assert r.ok and _iou(r.hand_mask, scene["hand"]) > 0.9
    # the next frame's hand point is the fitted palm, near the true one
    assert np.linalg.norm(seg.last_hand_point - scene["palm"]) < 30.0


def test_skin_training_from_depth_only_segmentation(scene):
    seg = Segmenter(KINECT_V1, seed=0)
    seg.last_hand_point = scene["palm"]
    model = seg.train_skin([_frame(scene)] * 2)
    assert np.allclose(model.mean, SKIN_CBCR, atol=1.5)
    assert seg.skin is model


def test_init_keypoints_give_hand_point_and_forearm_length():
    s = seated_scene(distance=1300.0)
    kp = np.zeros((21, 3))
    kp[0] = s["arm"][2]  # wrist
    kp[9] = 2 * s["palm"] - s["arm"][2]  # middle MCP: the palm centre is their midpoint
    assert np.allclose(palm_from_keypoints(kp), s["palm"])
    cfg = SegmentConfig(arm=dataclasses.replace(SegmentConfig().arm, lower_length_mm=230.0))
    seg = Segmenter(KINECT_V1, config=cfg, skin=SKIN, init_keypoints=kp, seed=0)
    r = seg.segment(_frame(s))
    assert abs(seg.config.arm.lower_length_mm - 250.0) < 8.0  # calibrated from 230 to ≈ 250
    assert np.linalg.norm(r.arm.wrist - s["arm"][2]) < 10.0
    off = Segmenter(KINECT_V1, config=cfg.replace(calibration=None), skin=SKIN,
                    init_keypoints=kp, seed=0)  # fmt: skip
    off.segment(_frame(s))
    assert off.config.arm == cfg.arm  # without the rule: the configured lengths


def test_config_groups_each_added_rule():
    """Each added rule is its own field (None or False: off); ``replace`` reaches a rule's
    fields; ``thesis()`` turns every added rule off."""
    cfg = SegmentConfig()
    assert cfg.arm_cuts_palm == PalmCutCheck(keep=0.6) and cfg.wrist_in_palm == WristInPalm()
    assert cfg.replace(wrist_in_palm__slack_mm=5.0).wrist_in_palm == WristInPalm(slack_mm=5.0)
    off = cfg.replace(table_rescue=None)
    assert off.replace(table_rescue__above_plane_mm=2.0).table_rescue == TableRescue(2.0)
    thesis = SegmentConfig.thesis()
    assert not (thesis.skin_near_hand or thesis.arm_retry or thesis.find_ball
                or thesis.arm_along_hand)  # fmt: skip
    assert thesis.hand_ball_mm is None and cfg.hand_ball_mm == 190.0
    assert {thesis.arm_cuts_palm, thesis.wrist_in_palm, thesis.table_rescue,
            thesis.calibration} == {None}  # fmt: skip
    assert thesis.arm == cfg.arm and thesis.ball == cfg.ball and hash(thesis) != hash(cfg)
    with pytest.raises(ValueError, match="arm_cuts_palm=None"):
        PalmCutCheck(keep=0.0)
    with pytest.raises(ValueError, match="table_rescue=None"):
        TableRescue(above_plane_mm=0.0)


def test_bad_input_is_flagged_not_raised():
    seg = Segmenter(KINECT_V1, skin=SKIN, seed=0)
    H, W = KINECT_V1.shape
    empty = Frame(index=0, timestamp=0.0, depth_mm=np.zeros((H, W), np.float32))
    r = seg.segment(empty)
    assert not r.ok and "empty" in r.flags and r.observation.depth.shape == (128, 128)
    unreadable = dataclasses.replace(empty, flags=("unreadable",))
    assert "empty" in seg.segment(unreadable).flags
    s = seated_scene(distance=1300.0)
    blue = np.zeros_like(s["color"])
    blue[...] = (20, 40, 220)
    r = seg.segment(Frame(index=1, timestamp=0.0, depth_mm=s["depth"], color=blue),
                    hand_point=s["palm"])  # fmt: skip
    assert not r.ok and "no_skin" in r.flags
    wrong = Frame(index=2, timestamp=0.0, depth_mm=np.ones((10, 10), np.float32))
    r = seg.segment(wrong, hand_point=s["palm"])
    assert not r.ok and "error" in r.flags and "intrinsics" in r.error
    far = seg.segment(_frame(s), hand_point=s["palm"] + [0.0, 0.0, 1500.0])
    assert not far.ok and {"no_skin", "no_region"} & set(far.flags)


def test_hand_resting_on_the_table_is_kept():
    """A hand whose lower side is within the plane threshold of the table: the pixels that the
    plane removal takes are given back where they touch the hand above the plane."""
    s = seated_scene(distance=1300.0, palm_height=8.0)  # palm half-thickness is 16 mm
    f = _frame(s)
    r = Segmenter(KINECT_V1, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    assert (r.images["plane"] & s["hand"]).sum() > 50  # the plane did take hand pixels
    cfg = SegmentConfig(table_rescue=None)
    r0 = Segmenter(KINECT_V1, config=cfg, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    assert _iou(r.hand_mask, s["hand"]) > _iou(r0.hand_mask, s["hand"]) + 0.01
    assert _iou(r.hand_mask, s["hand"]) > 0.95


def _straight_arm_frame(shift_mm):
    """A straight forearm with a flat hand at its end, moved ``shift_mm`` along the arm."""
    from test_segment_scenes import compose, hit_capsule, hit_ellipsoid, rays

    R = rays(KINECT_V1)
    v = np.array([0.6, -0.8, 0.0])
    wrist = np.array([0.0, 0.0, 1200.0]) + shift_mm * v
    elbow = wrist - 250.0 * v
    palm = wrist + 45.0 * v
    rot = np.stack([v, np.cross([0.0, 0.0, -1.0], v), [0.0, 0.0, -1.0]], axis=1)
    depth, _ = compose(
        hit_capsule(R, elbow, wrist, 33.0), hit_ellipsoid(R, palm, rot, [70, 45, 15])
    )
    kp = np.zeros((21, 3))
    kp[0], kp[9] = wrist, 2 * palm - wrist
    return Frame(index=0, timestamp=0.0, depth_mm=np.round(depth)), kp, palm


def test_hand_point_follows_the_data_without_a_tracker():
    """A straight arm gives no elbow: without a tracker, the next hand point comes from a
    mean-shift step over the data (offset calibrated on the init frame), so it follows a hand
    that slides along the arm instead of staying where it was."""
    f0, kp0, palm0 = _straight_arm_frame(0.0)
    seg = Segmenter(KINECT_V1, init_keypoints=kp0, seed=0)
    r0 = seg.segment(f0)
    assert r0.arm.ok and r0.arm.straight
    for shift in (15.0, 30.0, 45.0):
        f, _, palm = _straight_arm_frame(shift)
        r = seg.segment(f)
    assert np.linalg.norm(r.next_hand_point - palm) < 12.0
    assert np.linalg.norm(r.next_hand_point - palm0) > 30.0


def test_arm_fit_that_cuts_the_palm_is_not_trusted(monkeypatch):
    """An arm fit whose wrist plane runs through the palm (a wrong straight fit, as for a raised
    hand whose forearm hides behind it) would leave a sliver of the hand: the hand-point ball
    is used instead, the frame flagged, and the wrong arm neither reported nor remembered."""
    import jaxhand.segment.pipeline as pipeline

    s = seated_scene(distance=1300.0)
    f = _frame(s)
    good = Segmenter(KINECT_V1, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    assert "arm_cuts_palm" not in good.flags and _iou(good.hand_mask, s["hand"]) > 0.95
    real_fit = pipeline.fit_arm

    def wrong_fit(*args, **kwargs):  # the same fit with its wrist moved 60 mm into the hand
        arm = real_fit(*args, **kwargs)
        return dataclasses.replace(arm, wrist=arm.wrist + 60.0 * arm.lower_dir)

    monkeypatch.setattr(pipeline, "fit_arm", wrong_fit)
    seg = Segmenter(KINECT_V1, skin=SKIN, seed=0)
    r = seg.segment(f, hand_point=s["palm"])
    assert "arm_cuts_palm" in r.flags and r.ok
    assert (r.hand_mask & s["hand"]).sum() > 0.9 * s["hand"].sum()  # the hand is kept
    assert not np.isfinite(np.asarray(r.observation.arm)).any() and seg.last_arm is None
    off = Segmenter(KINECT_V1, config=SegmentConfig(arm_cuts_palm=None, wrist_in_palm=None),
                    skin=SKIN, seed=0)  # fmt: skip
    r0 = off.segment(f, hand_point=s["palm"])  # without the checks: the sliver
    assert "arm_cuts_palm" not in r0.flags
    assert (r0.hand_mask & s["hand"]).sum() < 0.6 * s["hand"].sum()


def test_a_wrist_fitted_into_the_palm_is_cut_behind_the_hand_point(monkeypatch):
    """An arm fit right but for its wrist, 40 mm into the palm (RANSAC ends the forearm
    there now and then). With the keep check loosened (``arm_cuts_palm__keep=0.3``: the fit is
    used) the cut moves to ``palm_offset_mm`` behind the hand point and the palm's base is kept;
    the arm is still reported. Without the rule (``wrist_in_palm=None``) the base is lost."""
    import jaxhand.segment.pipeline as pipeline

    s = seated_scene(distance=1300.0)
    f = _frame(s)
    real_fit = pipeline.fit_arm

    def short_fit(*args, **kwargs):
        arm = real_fit(*args, **kwargs)
        return dataclasses.replace(arm, wrist=arm.wrist + 40.0 * arm.lower_dir)

    monkeypatch.setattr(pipeline, "fit_arm", short_fit)
    cfg = SegmentConfig().replace(arm_cuts_palm__keep=0.3)
    r = Segmenter(KINECT_V1, config=cfg, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    assert "wrist_in_palm" in r.flags and "arm_cuts_palm" not in r.flags and r.ok
    assert _iou(r.hand_mask, s["hand"]) > 0.9
    assert np.isfinite(np.asarray(r.observation.arm)).all()
    off = Segmenter(KINECT_V1, config=cfg.replace(wrist_in_palm=None), skin=SKIN, seed=0)
    r0 = off.segment(f, hand_point=s["palm"])
    assert "wrist_in_palm" not in r0.flags and "arm_cuts_palm" not in r0.flags
    assert (r0.hand_mask & s["hand"]).sum() < 0.85 * (r.hand_mask & s["hand"]).sum()


def test_hand_split_from_the_seed_is_kept():
    """A hand cut in two by a band without depth (a held ball's shadow, holes between the
    fingers): the skin beyond the band, near the hand point, still joins the region."""
    s = seated_scene(distance=1300.0)
    rows, cols = np.nonzero(s["hand"])
    cut = int(np.median(cols))  # a 3-pixel band through the middle of the hand
    depth = s["depth"].copy()
    band = np.zeros_like(s["hand"])
    band[rows.min() - 5 : rows.max() + 6, cut - 1 : cut + 2] = True
    depth[band] = 0.0
    f = Frame(index=0, timestamp=0.0, depth_mm=depth, color=s["color"])
    hand = s["hand"] & ~band
    r = Segmenter(KINECT_V1, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    off = SegmentConfig(skin_near_hand=False)
    r0 = Segmenter(KINECT_V1, config=off, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    assert _iou(r.hand_mask, hand) > 0.95
    assert _iou(r0.hand_mask, hand) < _iou(r.hand_mask, hand) - 0.1  # the thesis's rule loses it


def test_a_failed_arm_fit_is_tried_again_from_where_the_data_lead(monkeypatch):
    """A hand point off the hand (a tracker's guess lagging a fast arm) seeds the region at the
    hand's edge and the arm fit fails. Here the fit is made to fail whenever the hand point
    lies more than 25 mm from the palm: the frame is segmented again from the mean-shifted
    hand point (``next_hand_point``), which lies on the hand, the arm is found there and the
    hand mask is the hand's (``arm_retry``). When the second try fails too, the first result
    stands, with the memory it left (as without the rule)."""
    import jaxhand.segment.pipeline as pipeline
    from jaxhand.segment.arm import ArmFit

    s = seated_scene(distance=1300.0)
    f = _frame(s)
    real_fit = pipeline.fit_arm
    reach = {"mm": 25.0}

    def picky_fit(points, normals, hand_point, **kwargs):
        if np.linalg.norm(np.asarray(hand_point) - s["palm"]) > reach["mm"]:
            return ArmFit.failed(len(points))
        return real_fit(points, normals, hand_point, **kwargs)

    monkeypatch.setattr(pipeline, "fit_arm", picky_fit)
    off_hand = s["palm"] + np.array([0.0, 0.0, 40.0])
    off = Segmenter(KINECT_V1, config=SegmentConfig(arm_retry=False), skin=SKIN, seed=0)
    r0 = off.segment(f, hand_point=off_hand)
    assert "no_arm" in r0.flags and _iou(r0.hand_mask, s["hand"]) < 0.75
    seg = Segmenter(KINECT_V1, skin=SKIN, seed=0)
    r = seg.segment(f, hand_point=off_hand)
    assert "arm_retry" in r.flags and "no_arm" not in r.flags and r.ok
    assert np.linalg.norm(r.hand_point - s["palm"]) < 25.0  # where the data led
    assert np.linalg.norm(r.arm.wrist - s["arm"][2]) < 10.0 and seg.last_arm is r.arm
    assert _iou(r.hand_mask, s["hand"]) > 0.95
    reach["mm"] = 5.0  # the second try fails as well
    seg = Segmenter(KINECT_V1, skin=SKIN, seed=0)
    r1 = seg.segment(f, hand_point=off_hand)
    assert "no_arm" in r1.flags and "arm_retry" not in r1.flags
    assert np.array_equal(r1.hand_mask, r0.hand_mask)
    assert np.allclose(seg.last_hand_point, off.last_hand_point) and seg.last_arm is None
    assert seg.rng.bit_generator.state == off.rng.bit_generator.state


def test_an_arm_fit_against_the_tracked_hand_is_not_trusted(monkeypatch):
    """A fit that took the hand for the forearm (a sleeve hides the real one) runs the other way:
    its "wrist" among the fingers, its cut keeping the palm and forearm without them. Given the
    tracked palm's axis (``hand_axis``) such a fit is flagged ``arm_against_hand`` and the
    hand-point ball is the hand; without the axis, or with the rule off, the cut drops the
    fingers."""
    import jaxhand.segment.pipeline as pipeline

    s = seated_scene(distance=1300.0)
    f = _frame(s)
    real_fit = pipeline.fit_arm

    def reversed_fit(*args, **kwargs):
        arm = real_fit(*args, **kwargs)
        v = arm.lower_dir
        return dataclasses.replace(arm, lower_dir=-v, wrist=np.asarray(s["palm"]) + 40.0 * v)

    good = Segmenter(KINECT_V1, skin=SKIN, seed=0).segment(f, hand_point=s["palm"])
    axis = good.arm.lower_dir  # the hand points along its forearm in this scene
    monkeypatch.setattr(pipeline, "fit_arm", reversed_fit)
    cfg = SegmentConfig(arm_along_hand=True, hand_ball_mm=190.0)
    r = Segmenter(KINECT_V1, config=cfg, skin=SKIN, seed=0).segment(
        f, hand_point=s["palm"], hand_axis=axis
    )
    assert "arm_against_hand" in r.flags and r.ok
    assert (r.hand_mask & s["hand"]).sum() > 0.95 * s["hand"].sum()
    assert not np.isfinite(np.asarray(r.observation.arm)).any()
    for seg, kw in ((Segmenter(KINECT_V1, config=cfg, skin=SKIN, seed=0), {}),
                    (Segmenter(KINECT_V1, config=cfg.replace(arm_along_hand=False), skin=SKIN,
                               seed=0), {"hand_axis": axis})):  # fmt: skip
        r0 = seg.segment(f, hand_point=s["palm"], **kw)
        assert "arm_against_hand" not in r0.flags
        assert (r0.hand_mask & s["hand"]).sum() < 0.85 * s["hand"].sum()


def test_the_ball_without_an_arm_fit_reaches_an_open_hands_fingertips():
    """Without a trusted arm fit the hand is the region round the hand point, the palm's centre:
    an open hand's fingertips lie up to ~150 mm from it, beyond ``max_hand_mm / 2`` (115 mm), so
    that ball cuts them off; ``hand_ball_mm`` = 190 keeps them."""
    from test_segment_scenes import hit_ellipsoid, rays

    from jaxhand.segment.hand_cut import cut
    from jaxhand.segment.hand_points import region_points

    centre = np.array([0.0, 0.0, 800.0])  # a flat 200 mm hand along x, its palm 55 mm in
    depth = hit_ellipsoid(rays(KINECT_V1), centre, np.eye(3), [100.0, 40.0, 12.0])
    depth = np.where(np.isfinite(depth) & (depth < 4000), depth, 0.0).astype(np.float32)
    region = depth > 0
    palm = centre - np.array([45.0, 0.0, 12.0])
    small = cut(depth, region, KINECT_V1, 230.0, None, palm)
    whole = cut(depth, region, KINECT_V1, 230.0, None, palm, ball_mm=190.0)
    rows, cols, pts = region_points(depth, region, KINECT_V1)
    tip = np.linalg.norm(pts - palm, axis=1) > 120.0  # the distal 25 mm of the hand
    assert tip.sum() > 50 and whole.sum() == region.sum()
    assert not small[rows[tip], cols[tip]].any() and not (small & ~whole).any()
