"""The optional colour start (jaxhand.detect.colour): landmark order, depth lifting and refusals
run everywhere (plain NumPy); MediaPipe itself only where it and a hand model are installed
(``JAXHAND_MEDIAPIPE_MODEL`` or one bundled with mediapipe), on the hmodel RealSense frames."""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand.camera import Intrinsics
from jaxhand.detect import colour as C
from jaxhand.io.frame import Frame

INTR = Intrinsics(width=320, height=240, fx=287.26, fy=287.26, cx=160.0, cy=120.0)
DATA = Path(
    os.environ.get("JAXHAND_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
HMODEL = DATA / "hmodel_realsense_andrii"


def _plane_frame(z=300.0, color=True) -> Frame:
    depth = np.full(INTR.shape, z, np.float32)
    rgb = np.zeros((*INTR.shape, 3), np.uint8) if color else None
    return Frame(index=3, timestamp=0.1, depth_mm=depth, color=rgb)


def _pixels(seed=0) -> np.ndarray:
    """21 pixels on a 7 × 3 grid 30 px apart (jittered), well inside the image."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(70.0 + 30.0 * np.arange(7), 90.0 + 30.0 * np.arange(3))
    return np.column_stack([u.ravel(), v.ravel()]) + rng.uniform(-3, 3, (21, 2))


# ----------------------------------------------------------------------------- order


def test_landmark_order_matches_ours_name_for_name():
    """MediaPipe's 21 landmarks are ours in the same order (pinky = little, FINGER_ dropped)."""
    assert len(C.MEDIAPIPE_NAMES) == len(H.KEYPOINT_NAMES) == 21
    ours = [n.lower().replace("_finger", "").replace("pinky", "little") for n in C.MEDIAPIPE_NAMES]
    mapped = [ours[i] for i in C.MEDIAPIPE_TO_OURS]
    assert mapped == list(H.KEYPOINT_NAMES)


def test_landmark_names_are_mediapipes_own():
    mp_vision = pytest.importorskip("mediapipe.tasks.python.vision.hand_landmarker")
    assert [m.name for m in mp_vision.HandLandmark] == list(C.MEDIAPIPE_NAMES)


# ----------------------------------------------------------------------------- lifting


def test_lift_on_a_plane_pushes_back_along_the_ray():
    px = _pixels()
    off = C.surface_offsets()
    lifted = C.lift_landmarks(px, _plane_frame(300.0).depth_mm, INTR)
    assert lifted.measured.all() and not lifted.filled.any()
    rays = np.column_stack([(px[:, 0] - INTR.cx) / INTR.fx, (px[:, 1] - INTR.cy) / INTR.fy,
                            np.ones(21)])  # fmt: skip
    skin = rays * 300.0
    kp = lifted.keypoints
    # each keypoint on its pixel's ray, ``offset`` behind the skin point
    np.testing.assert_allclose(np.linalg.norm(kp - skin, axis=1), off, atol=1e-6)
    unit = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    np.testing.assert_allclose(np.cross(kp, unit), 0.0, atol=1e-6)
    np.testing.assert_allclose(lifted.surface_mm, 300.0)
    assert lifted.hand_depth_mm == 300.0


def test_surface_offsets_follow_the_shape():
    off = C.surface_offsets()
    shape = H.HandShape.default()
    half_palm = float(shape.palm_axes[2])
    assert off[0] == pytest.approx(half_palm) and off[9] == pytest.approx(half_palm)
    assert off[8] == pytest.approx(float(shape.radii[6]))  # index tip: index_distal's radius
    assert off[1] == pytest.approx(float(shape.radii[1]))  # thumb CMC: metacarpal's radius
    np.testing.assert_allclose(C.surface_offsets(shape.scaled(2.0)), 2 * off, rtol=1e-6)
    assert np.all((off > 4) & (off < 20))


def test_lift_keeps_a_fingers_edge_off_the_background():
    """A landmark whose window is half on a finger (280 mm) and half on the background
    (900 mm), or speckled with holes, takes the finger's depth."""
    depth = np.full(INTR.shape, 900.0, np.float32)
    depth[:, :160] = 280.0
    depth[::3, ::3] = 0.0  # holes
    px = _pixels()
    px[:, 0] = np.clip(px[:, 0], 100, 150)
    px[0] = (159.6, 120.0)  # right on the edge
    lifted = C.lift_landmarks(px, depth, INTR, offsets=np.zeros(21))
    assert lifted.measured.all()
    np.testing.assert_allclose(lifted.keypoints[:, 2], 280.0)


def test_lift_rejects_an_occluder_and_fills_behind_it():
    """A landmark whose pixel shows something 60 mm in front (a finger over it) is rejected and
    placed at MediaPipe's relative depth, behind the occluder; with ``fill=False`` it is NaN.
    MediaPipe's depth scale is fitted (here it reads depths at twice the scale)."""
    depth = np.full(INTR.shape, 300.0, np.float32)
    px = _pixels()
    true_z = 300.0 + np.linspace(-40, 40, 21)  # a tilted hand: the true skin depths
    rel = 2.0 * (true_z - 300.0) + 7.0  # MediaPipe: right order, twice the scale, any origin
    iu, iv = np.round(px).astype(int).T
    for i in range(21):  # each landmark's neighbourhood at its true depth
        depth[iv[i] - 6 : iv[i] + 7, iu[i] - 6 : iu[i] + 7] = true_z[i]
    occluded = 7
    depth[iv[occluded] - 6 : iv[occluded] + 7, iu[occluded] - 6 : iu[occluded] + 7] -= 60.0
    lifted = C.lift_landmarks(px, depth, INTR, rel, offsets=np.zeros(21))
    assert lifted.filled[occluded] and not lifted.measured[occluded]
    assert lifted.measured.sum() == 20
    np.testing.assert_allclose(lifted.keypoints[lifted.measured, 2], true_z[lifted.measured])
    assert lifted.keypoints[occluded, 2] == pytest.approx(true_z[occluded], abs=1.0)
    bare = C.lift_landmarks(px, depth, INTR, rel, offsets=np.zeros(21), fill=False)
    assert (
        np.isnan(bare.keypoints[occluded]).all()
        and np.isfinite(np.delete(bare.keypoints, occluded, 0)).all()
    )


def test_lift_without_depth_and_outside_the_image():
    px = _pixels()
    px[3] = (-50.0, 10.0)  # outside the image
    px[4] = (np.nan, np.nan)
    depth = _plane_frame(300.0).depth_mm
    depth[:, 200:] = 0.0  # no data on the right
    rel = np.zeros(21)
    lifted = C.lift_landmarks(px, depth, INTR, rel, offsets=np.zeros(21))
    lost = (px[:, 0] >= 200 + 6) | ~np.isfinite(px[:, 0]) | (px[:, 0] < 0)
    assert not lifted.measured[lost].any()
    assert lifted.filled[3] and np.isnan(lifted.keypoints[4]).all()  # no ray, no point
    none = C.lift_landmarks(px, np.zeros(INTR.shape), INTR, rel)
    assert not none.measured.any() and np.isnan(none.keypoints).all()


def test_lifted_keypoints_fit(monkeypatch):
    """What the lift leaves NaN is what fit.fit_keypoints ignores; it needs the wrist and the
    MCP row, which colour_keypoints therefore requires (checked without MediaPipe)."""
    hand = C.ColourHand(_pixels(), np.zeros(21), None, "right", 0.9)
    monkeypatch.setattr(C, "colour_landmarks", lambda *a, **k: [hand])
    frame = _plane_frame(300.0)
    kp = C.colour_keypoints(frame, INTR)
    assert kp.shape == (21, 3) and np.isfinite(kp).all()
    start = C.colour_start(frame, INTR)
    assert set(start) == {"frame", "keypoints_mm", "hand", "detected"}
    assert start["frame"] == 3 and start["hand"] == "right"
    assert start["detected"]["source"] == "mediapipe" and start["detected"]["n_measured"] == 21
    assert np.asarray(start["keypoints_mm"]).shape == (21, 3)
    frame.depth_mm[:] = 0.0  # no depth anywhere: no keypoints
    assert C.colour_keypoints(frame, INTR) is None
    with pytest.raises(ValueError, match="no wrist and MCP row"):
        C.colour_start(frame, INTR)
    monkeypatch.setattr(C, "colour_landmarks", lambda *a, **k: [])
    assert C.colour_keypoints(_plane_frame(), INTR) is None
    with pytest.raises(ValueError, match="found no hand"):
        C.colour_start(_plane_frame(), INTR)


def test_hand_picks_that_hand(monkeypatch):
    a = C.ColourHand(_pixels(seed=1), np.zeros(21), None, "left", 0.95)
    b = C.ColourHand(_pixels(seed=2), np.zeros(21), None, "right", 0.7)
    monkeypatch.setattr(C, "colour_landmarks", lambda *a_, **k: [a, b])
    assert C.colour_start(_plane_frame(), INTR)["hand"] == "left"
    s = C.colour_start(_plane_frame(), INTR, hand="right")
    assert s["hand"] == "right" and s["detected"]["mediapipe_hand"] == "right"
    assert s["detected"]["n_hands"] == 2
    monkeypatch.setattr(C, "colour_landmarks", lambda *a_, **k: [a])  # surely the other hand
    assert C.colour_keypoints(_plane_frame(), INTR, hand="right") is None
    unsure = dataclasses.replace(a, score=0.55)  # an unsure label may be wrong: taken
    monkeypatch.setattr(C, "colour_landmarks", lambda *a_, **k: [unsure])
    assert C.colour_start(_plane_frame(), INTR, hand="right")["hand"] == "right"


# ----------------------------------------------------------------------------- refusals


def test_refuses_without_colour_or_with_unregistered_colour():
    with pytest.raises(C.ColourUnavailable, match="frame 3 has no colour"):
        C.colour_keypoints(_plane_frame(color=False), INTR)
    f = dataclasses.replace(_plane_frame(), color=np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(C.ColourUnavailable, match="not registered to depth"):
        C.colour_start(f, INTR)
    f = dataclasses.replace(_plane_frame(), color=np.zeros((*INTR.shape, 3), np.float32))
    with pytest.raises(C.ColourUnavailable, match="uint8"):
        C.colour_start(f, INTR)


def test_without_mediapipe_one_line_with_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mediapipe", None)  # import mediapipe -> ImportError
    with pytest.raises(C.ColourUnavailable, match=r"pip install jaxhand\[mediapipe\]") as e:
        C.colour_start(_plane_frame(), INTR)
    assert "\n" not in str(e.value)
    monkeypatch.delenv(C.ENV_MODEL, raising=False)
    with pytest.raises(C.ColourUnavailable, match="not installed"):
        C.find_model()


def test_model_path_and_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(C.ENV_MODEL, str(tmp_path / "nothing.task"))
    with pytest.raises(C.ColourUnavailable, match=f"{C.ENV_MODEL}: no MediaPipe hand model at"):
        C.find_model()
    with pytest.raises(C.ColourUnavailable, match="model_path: no MediaPipe hand model"):
        C.find_model(tmp_path / "missing.task")  # the argument wins over the variable
    with pytest.raises(C.ColourUnavailable, match="holds no hand_landmarker.task"):
        C.find_model(tmp_path)
    task = tmp_path / "hand_landmarker.task"
    task.write_bytes(b"x")
    assert C.find_model(task) == (str(task), task)
    assert C.find_model(tmp_path)[1] == task  # a folder holding one
    legacy = tmp_path / "old"
    (legacy / "modules" / "a").mkdir(parents=True)
    (legacy / "modules" / "a" / "palm_detection_full.tflite").write_bytes(b"det")
    (legacy / "modules" / "a" / "hand_landmark_full.tflite").write_bytes(b"lm")
    monkeypatch.setenv(C.ENV_MODEL, str(legacy))
    how, bundle = C.find_model()
    assert "palm_detection_full.tflite" in how and isinstance(bundle, bytes)
    import io
    import zipfile

    with zipfile.ZipFile(io.BytesIO(bundle)) as z:  # a .task bundle with the Tasks API's names
        assert sorted(z.namelist()) == ["hand_detector.tflite", "hand_landmarks_detector.tflite"]
        assert z.read("hand_detector.tflite") == b"det"


# ----------------------------------------------------------------------------- MediaPipe


def _model_or_skip():
    pytest.importorskip("mediapipe")
    try:
        C.find_model()
    except C.ColourUnavailable as e:
        pytest.skip(str(e))


def _hmodel(name: str) -> Frame:
    d = HMODEL / name
    if not d.is_dir():
        pytest.skip(f"hmodel frames not found at {HMODEL}")
    depth = cv2.imread(str(d / "depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float32)
    color = cv2.cvtColor(cv2.imread(str(d / "color.png")), cv2.COLOR_BGR2RGB)
    return Frame(index=0, timestamp=0.0, depth_mm=depth, color=color)


def test_mediapipe_on_a_real_frame():
    """hmodel frame 2 (an open right hand at 0.3 m; its colour.png stores blue and red swapped):
    found in the swapped order, a right hand, the keypoints on the hand's depth and inside the
    fitted sphere-mesh's reach (within 20 mm of a sphere centre)."""
    _model_or_skip()
    frame = _hmodel("2")
    start = C.colour_start(frame, INTR)
    det = start["detected"]
    assert det["channels"] == "bgr" and start["hand"] == "right" and det["score"] > 0.8
    assert det["n_measured"] >= 18
    kp = np.asarray(start["keypoints_mm"])
    assert np.isfinite(kp).all() and np.all((kp[:, 2] > 200) & (kp[:, 2] < 400))
    c = np.loadtxt(HMODEL / "2" / "_C.txt").ravel()
    centres = c[1:].reshape(-1, 3) * np.array([1.0, -1.0, 1.0])  # y up in the file
    near = np.linalg.norm(kp[:, None] - centres[None], axis=-1).min(axis=1)
    assert np.median(near) < 12.0 and near.max() < 30.0
    with pytest.raises(C.ColourUnavailable, match="no colour"):
        C.colour_start(dataclasses.replace(frame, color=None), INTR)


def test_mediapipe_finds_no_hand_in_a_blank_image():
    _model_or_skip()
    assert C.colour_landmarks(np.zeros((240, 320, 3), np.uint8)) == []
