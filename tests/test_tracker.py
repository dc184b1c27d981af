"""The tracker end to end on short synthetic recordings, at small N (the big settings live in
benchmarks/)."""

import dataclasses

import jax
import jax.monitoring
import numpy as np
import pytest
from result_files import result_files

from jaxhand import refine
from jaxhand import tracker as tracker_module
from jaxhand.io import open_recording
from jaxhand.run import track_recording
from jaxhand.segment.ball import BallMemory
from jaxhand.step import discrete_step
from jaxhand.synth import make_recording
from jaxhand.tracker import HandState, Tracker, TrackerConfig

CONFIG = TrackerConfig.with_hypotheses(7, 3, 27, thesis=True, skin_training_frames=4)
FRAMES = 6
STATED_ERROR_MM = 15.0  # mean keypoint error of the short raised-hand sequence at N = 567


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "abduction"
    make_recording("abduction", path, first=FRAMES, seed=1)
    return open_recording(path)


@pytest.fixture(scope="module")
def tracked(recording):
    """Track every frame; count XLA compilations after the first frame."""
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        tracker = Tracker(CONFIG)
        state = tracker.prepare(recording)
        state, first = tracker.step(state, recording[0], position=0)
        at_first = len(compiles)
        results = [first]
        for i in range(1, len(recording)):
            state, r = tracker.step(state, recording[i], position=i)
            results.append(r)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    return results, at_first, len(compiles) - at_first


def test_step_compiles_once(tracked):
    results, at_first, after_first = tracked
    assert len(results) == FRAMES
    assert at_first > 0  # the listener sees compilations (the fit's and the step's)
    assert after_first == 0  # the first frame compiled the step; no frame after it


def test_short_recording_stays_within_stated_error(tracked, recording):
    results, _, _ = tracked
    gt = recording.groundtruth_keypoints()
    err = np.array([np.linalg.norm(r.keypoints - gt[r.position], axis=-1).mean() for r in results])
    assert np.all(np.isfinite(err))
    assert err.mean() < STATED_ERROR_MM, err
    r = results[-1]
    assert r.angles.shape == (15, 3) and r.keypoints.shape == (21, 3)
    assert np.isfinite(r.angle("index_mcp_flexion"))
    assert 0.0 <= r.quality["outlier_share"] <= 1.0 and r.quality["n_points"] > 100
    assert np.isfinite(r.arm[1:]).all()  # elbow and wrist (the shoulder may be out of view)


def test_frame_of_zeros_is_flagged_not_fatal(recording):
    tracker = Tracker(CONFIG)
    state = tracker.prepare(recording)
    state, first = tracker.step(state, recording[0], position=0)
    zero = dataclasses.replace(recording[1], depth_mm=np.zeros_like(recording[1].depth_mm))
    state2, res = tracker.step(state, zero, position=1)
    assert "no_data" in res.flags and res.quality["no_data"] == 1
    np.testing.assert_allclose(res.centre, first.centre)  # the pose is kept
    _, after = tracker.step(state2, recording[2], position=2)
    assert "no_data" not in after.flags


def _interrupted_run(recording, out, config, monkeypatch, at: int) -> None:
    """Track into ``out`` with a Ctrl-C during frame ``at``."""
    step = Tracker.step

    def interrupted(self, state, frame, *, position=None):
        if position == at:
            raise KeyboardInterrupt
        return step(self, state, frame, position=position)

    monkeypatch.setattr(Tracker, "step", interrupted)
    with pytest.raises(KeyboardInterrupt):
        track_recording(recording, out, config=config, progress=False)
    monkeypatch.setattr(Tracker, "step", step)


def test_interrupted_and_resumed_equals_uninterrupted(recording, tmp_path, monkeypatch):
    track_recording(recording, tmp_path / "a", config=CONFIG, progress=False)
    _interrupted_run(recording, tmp_path / "b", CONFIG, monkeypatch, 3)  # the fourth frame
    assert len((tmp_path / "b" / "angles.csv").read_text().splitlines()) == 1 + 3
    run = track_recording(recording, tmp_path / "b", config=CONFIG, resume=True, progress=False)
    assert run["frames_done"] == FRAMES
    assert result_files(tmp_path / "a") == result_files(tmp_path / "b")


PREDICTED = dataclasses.replace(CONFIG, prediction=1.0)  # host-side: the same compiled step


def test_motion_prediction_moves_the_previous_pose(recording, monkeypatch):
    """With ``prediction`` the hypotheses and the hand point are centred on the previous pose
    moved by the last palm displacement, a held ball rides with that moved pose (its memory is
    given it: ``BallMemory.update``) and the segmenter is given its palm's axis; the new
    velocity is the palm's observed displacement (from the unmoved previous pose), and a frame
    without data zeroes it."""
    seen = {}
    real_step, real_segment = tracker_module.device_step, Tracker._segment

    def device_step(prev, *args):
        seen["prev"] = np.asarray(prev.centre)
        return real_step(prev, *args)

    def segment(self, frame, hand_point, hand_axis=None):
        seen["hand_point"], seen["hand_axis"] = np.asarray(hand_point), hand_axis
        return real_segment(self, frame, hand_point, hand_axis)

    real_update = BallMemory.update

    def update(self, ball, palm_centre, palm_rotation, keypoints):
        seen["ball_palm"], seen["ball_tips"] = np.asarray(palm_centre), np.asarray(keypoints)
        return real_update(self, ball, palm_centre, palm_rotation, keypoints)

    monkeypatch.setattr(tracker_module, "device_step", device_step)
    monkeypatch.setattr(Tracker, "_segment", segment)
    monkeypatch.setattr(BallMemory, "update", update)
    tracker = Tracker(PREDICTED)
    start = tracker.prepare(recording)
    v = np.array([6.0, -4.0, 3.0], np.float32)
    state = HandState.from_parts(start.parts, tracker.shape, velocity=v)
    new, res = tracker.step(state, recording[0], position=0)
    c0 = np.asarray(start.parts.centre)
    np.testing.assert_allclose(seen["prev"], c0 + v, atol=1e-4)
    np.testing.assert_allclose(seen["hand_point"], c0[0] + v, atol=1e-4)
    # the arm fit is checked against the palm's axis, which the prediction does not turn
    np.testing.assert_allclose(seen["hand_axis"], np.asarray(start.parts.rotation[0])[:, 0])
    np.testing.assert_allclose(seen["ball_palm"], c0[0] + v, atol=1e-4)
    kp0 = np.asarray(tracker_module._keypoints(start.parts, tracker.shape))
    np.testing.assert_allclose(seen["ball_tips"], kp0 + v, atol=1e-3)
    np.testing.assert_allclose(np.asarray(new.velocity), res.centre[0] - c0[0], atol=1e-4)
    zero = dataclasses.replace(recording[1], depth_mm=np.zeros_like(recording[1].depth_mm))
    after, res = tracker.step(new, zero, position=1)
    assert "no_data" in res.flags and not np.asarray(after.velocity).any()
    np.testing.assert_allclose(res.centre, np.asarray(new.parts.centre), atol=1e-4)  # unmoved
    with pytest.raises(ValueError, match="prediction"):
        TrackerConfig(prediction=1.5)


def test_resumed_run_with_prediction_equals_uninterrupted(recording, tmp_path, monkeypatch):
    """The velocity is rebuilt from the frames written, so a resumed predicted run repeats the
    uninterrupted one."""
    a = track_recording(recording, tmp_path / "a", config=PREDICTED, progress=False)
    assert a["config"]["prediction"] == 1.0
    _interrupted_run(recording, tmp_path / "b", PREDICTED, monkeypatch, 4)
    track_recording(recording, tmp_path / "b", config=PREDICTED, resume=True, progress=False)
    assert result_files(tmp_path / "a") == result_files(tmp_path / "b")
    plain = tmp_path / "plain"  # and the prediction does change the result
    track_recording(recording, plain, config=CONFIG, progress=False)
    assert not np.array_equal(np.load(plain / "keypoints.npy"),
                              np.load(tmp_path / "a" / "keypoints.npy"))  # fmt: skip


def test_recording_without_init_is_a_clear_error(tmp_path):
    from jaxhand.camera import KINECT_V1
    from jaxhand.io import write_recording

    write_recording(tmp_path / "r", [np.full((480, 640), 1000.0, np.float32)], KINECT_V1)
    with pytest.raises(ValueError, match="init.json"):
        Tracker(CONFIG).prepare(open_recording(tmp_path / "r"))


REFINED = dataclasses.replace(CONFIG, step=dataclasses.replace(CONFIG.step, refinement=True))
REFINED_ERROR_MM = 6.0  # the same sequence with the continuous refinement (jaxhand.refine)


def test_refinement_runs_is_recorded_and_stays_within_its_stated_error(recording, tmp_path):
    run = track_recording(recording, tmp_path / "r", config=REFINED, progress=False)
    assert run["config"]["step"]["refinement"] is True
    lines = (tmp_path / "r" / "quality.csv").read_text().splitlines()
    cols = lines[0].split(",")
    rows = [dict(zip(cols, line.split(","), strict=True)) for line in lines[1:]]
    assert len(rows) == FRAMES and all(r["refined"] == "1" for r in rows)
    assert all(float(r["refine_cost"]) <= float(r["refine_cost_before"]) for r in rows)
    kp = np.load(tmp_path / "r" / "keypoints.npy")
    gt = recording.groundtruth_keypoints()
    err = np.linalg.norm(kp - gt[: len(kp)], axis=-1).mean(axis=-1)
    assert err.mean() < REFINED_ERROR_MM, err


def test_the_steps_refinement_is_the_refinement_compiled_on_its_own(tmp_path, monkeypatch):
    """``device_step``'s refinement reaches what ``refine.refine`` jitted on its own reaches
    from the same max-sum choice. Compiled into one function with the discrete search and the
    CPU's fast-math options, its Levenberg–Marquardt solve took fewer steps or none (frames 0,
    1 and 3 of this fast sweep: cost 299.3, 439.1, 484.4 where the solve alone reaches 292.3,
    437.8, 458.0; on 4–15 % of the benchmark's flex and reach frames the wrist stayed exactly
    where it started), so the step compiles its two halves apart."""
    path = tmp_path / "fast"
    make_recording("fast", path, first=4, seed=1)
    rec = open_recording(path)
    alone = jax.jit(refine.refine, static_argnames=("intr", "cfg"))
    costs = []
    real_step = tracker_module.device_step

    def device_step(prev, prev_angles, obs, shape, limits, intr, config, anchor, rest_twist):
        out = real_step(prev, prev_angles, obs, shape, limits, intr, config, anchor, rest_twist)
        chosen = discrete_step(prev, prev_angles, obs, shape, limits, intr, config).chosen
        ref = alone(chosen, anchor, obs, shape, limits, intr, config.refine, prev, rest_twist)
        costs.append((float(out.refine_cost), float(ref.cost), float(ref.cost_before)))
        return out

    monkeypatch.setattr(tracker_module, "device_step", device_step)
    tracker = Tracker(dataclasses.replace(REFINED, prediction=1.0))  # REFINED's compilation
    state = tracker.prepare(rec)
    for i in range(len(rec)):
        state, _ = tracker.step(state, rec[i], position=i)
    step_cost, alone_cost, before = np.asarray(costs).T
    assert np.all(alone_cost < before)  # the solve made progress on every frame
    np.testing.assert_allclose(step_cost, alone_cost, rtol=1e-3)


@pytest.fixture(scope="module")
def reach(tmp_path_factory):
    """The whole reach in 30 frames: the ball on the table, grasped from frame ~15."""
    path = tmp_path_factory.mktemp("rec") / "reach"
    make_recording("reach", path, frames=30, seed=0)
    return open_recording(path)


def test_the_held_ball_is_remembered_across_a_resume(reach, tmp_path, monkeypatch):
    """The tracker finds the reaching task's ball and notes the frames the hand holds it
    (``ball_held``); the ball's memory is rebuilt on resume, so a run interrupted while the
    hand holds the ball and resumed gives the same files as an uninterrupted one."""
    config = dataclasses.replace(REFINED, prediction=1.0)
    a = tmp_path / "a"
    track_recording(reach, a, config=config, progress=False)
    rows = (a / "quality.csv").read_text().splitlines()
    col = rows[0].split(",").index("ball_held")
    held = np.array([int(r.split(",")[col]) for r in rows[1:]])
    assert held.sum() >= 3, held  # the hand holds the ball for a few frames at least
    ball = np.genfromtxt(a / "ball.csv", delimiter=",", names=True)
    assert np.array_equal(ball["ball_held"], held)
    assert ball["ball_seen"].sum() >= 5  # on the table before the grasp, at least
    seen = ball["ball_seen"] == 1
    assert np.all(np.abs(ball["ball_radius"][seen] - 22.0) < 3.0)  # the synthetic ball: 22 mm
    stop = int(np.flatnonzero(held)[1]) + 1  # interrupt while it is held
    _interrupted_run(reach, tmp_path / "b", config, monkeypatch, stop)
    track_recording(reach, tmp_path / "b", config=config, resume=True, progress=False)
    assert result_files(a) == result_files(tmp_path / "b")


def test_online_calibration_is_written_and_survives_a_resume(recording, tmp_path, monkeypatch):
    """With online calibration the shape is fitted after the second frame and again every two
    (``jaxhand.calibrate``): calibration.json lists each, quality.csv's ``shape_version`` says
    which shape each frame was tracked with, run.json keeps the last for ``--shape``; a run
    interrupted between two calibrations resumes to the same files."""
    import json

    from jaxhand.calibrate import CalibrationConfig
    from jaxhand.run import read_shape

    cal = CalibrationConfig(mode="online", after=2, every=2, frames=2, pool=3)
    config = dataclasses.replace(CONFIG, calibration=cal)
    a = tmp_path / "a"
    track_recording(recording, a, config=config, progress=False)
    events = json.loads((a / "calibration.json").read_text())
    assert [e["from_position"] for e in events] == [2, 4, 6]
    assert all(len(e["frames"]) == 2 and e["cost"] <= e["cost_before"] for e in events)
    rows = (a / "quality.csv").read_text().splitlines()
    col = rows[0].split(",").index("shape_version")
    assert [int(r.split(",")[col]) for r in rows[1:]] == [0, 0, 1, 1, 2, 2]
    run = json.loads((a / "run.json").read_text())
    assert run["calibrated_shape"] == events[-1]["shape"]
    assert run["shape"] != run["calibrated_shape"]  # the start's shape stays beside it
    np.testing.assert_allclose(read_shape(a).radii, events[-1]["shape"]["radii"], rtol=1e-6)
    _interrupted_run(recording, tmp_path / "b", config, monkeypatch, 3)
    track_recording(recording, tmp_path / "b", config=config, resume=True, progress=False)
    assert result_files(a) == result_files(tmp_path / "b")
    assert json.loads((tmp_path / "b" / "calibration.json").read_text()) == events
