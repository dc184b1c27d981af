"""Losing the hand and finding it again (``jaxhand.recovery``): the loss rule, its replay on
resume, and a tracker that starts lost and is re-initialised by the detector.

The tracker runs at the small thesis setting of tests/test_cli_errors.py on the same short
recording, so the step and the detector's search compile once for both files.
"""

from __future__ import annotations

import numpy as np
import pytest

from jaxhand import evaluate
from jaxhand.io import open_recording
from jaxhand.recovery import LossMonitor, RecoveryConfig, displaced
from jaxhand.synth import make_recording
from jaxhand.tracker import HandState, Tracker, TrackerConfig


def test_a_run_of_poor_frames_is_a_loss_and_one_good_frame_ends_it():
    m = LossMonitor(RecoveryConfig(poor_score=0.6, lost_after=3, retry_every=2))
    assert [m.update(s) for s in (0.7, 0.2, 0.7, 0.9)] == [False, False, False, False]
    assert m.update(float("nan")) is True  # the third poor frame in a row (NaN is poor)
    assert m.due()  # at once on the first loss, then every retry_every frames
    m.update(0.8)
    assert not m.due()
    m.update(0.8, no_data=True)
    assert m.due()
    m.rejected()  # nothing better found: the next try waits 4 frames, then 8
    assert [(m.update(0.8), m.due())[1] for _ in range(4)] == [False, False, False, True]
    assert m.update(0.3) is False and not m.due()  # the tracker found its own way back
    m.rejected()  # a flickering hand: a new loss waits for the interval (8) since the last try
    assert [(m.update(0.9), m.due())[1] for _ in range(7)] == [False] * 6 + [True]
    m.recovered()
    assert m.interval == 2 and not m.lost
    off = LossMonitor(RecoveryConfig(enabled=False, lost_after=1))
    assert off.update(0.9) and not off.due()  # flagged, never re-detected


def test_a_detection_is_accepted_only_when_good_and_better_by_the_margin():
    m = LossMonitor(RecoveryConfig(poor_score=0.6, margin=0.1))
    assert m.accepts(0.3, 0.9) and m.accepts(0.3, float("nan"))
    assert not m.accepts(0.85, 1.5)  # itself poor
    assert not m.accepts(0.3, 0.35)  # not better by the margin
    assert not m.accepts(0.1, 0.5, cost=0.1 + 400.0 / m.config.near_mm)  # 400 mm away


def test_of_the_detections_the_one_near_the_last_good_palm_is_tried():
    import types

    m = LossMonitor(RecoveryConfig(near_mm=500.0))

    def det(x, score):
        centre = np.zeros((16, 3))
        centre[0] = (x, 0.0, 800.0)
        return types.SimpleNamespace(score=score, parts=types.SimpleNamespace(centre=centre))

    near, far = det(20.0, 0.2), det(400.0, 0.1)
    assert m.choose([far, near]) is far  # no palm known yet: the best score
    m.update(0.1, palm=(0.0, 0.0, 800.0))
    assert m.choose([far, near]) is near and m.cost(far) == pytest.approx(0.1 + 400.0 / 500.0)
    assert m.choose([]) is None
    started = LossMonitor(RecoveryConfig(near_mm=500.0))
    started.start((0.0, 0.0, 800.0))  # before any frame, the start's palm is the one known
    assert started.choose([far, near]) is near


def test_the_replay_of_a_run_leaves_the_monitor_as_the_run_did():
    cfg = RecoveryConfig(lost_after=2, retry_every=3, motion_frames=3)
    rng = np.random.default_rng(4)
    scores = rng.uniform(0.2, 1.2, 40)
    live, replayed = LossMonitor(cfg), LossMonitor(cfg)
    depth = np.zeros((4, 4), np.float32)
    for k, s in enumerate(scores):
        live.observe(depth + k)
        live.update(float(s))
        due = live.due()
        re = due and s > 1.0  # the detection accepted now and then
        if re:
            live.recovered()
        elif due:
            live.rejected()
        replayed.replay(depth + k, float(s), False, re, None)
        assert (live.poor_run, live.lost, live.since_try, live.interval) == (
            replayed.poor_run, replayed.lost, replayed.since_try, replayed.interval)  # fmt: skip
    assert [float(d[0, 0]) for d in replayed.depths] == [37.0, 38.0, 39.0]


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    path = tmp_path_factory.mktemp("recovery") / "abduction"
    make_recording("abduction", path, first=3, seed=1)  # as tests/test_cli_errors.py
    return open_recording(path)


def _run(rec, recover: bool):
    cfg = TrackerConfig.with_hypotheses(
        4, 2, 9, thesis=True, recovery=RecoveryConfig(enabled=recover, lost_after=1)
    )
    tracker = Tracker(cfg)
    start = tracker.prepare(rec)
    for k in range(len(rec)):  # the recent frames a running tracker would remember
        tracker.monitor.observe(rec[k].depth_mm)
    # where the hand was: the start's palm, which prepare gives the monitor
    np.testing.assert_allclose(tracker.monitor.last_good_palm, np.asarray(start.parts.centre[0]))
    far = displaced(start.parts, np.random.default_rng(0))  # 80 mm and 45° off the truth
    state = HandState.from_parts(far, tracker.shape)
    return list(tracker.track(rec, state=state, stop=2))


def test_a_lost_state_is_flagged_and_recovered(rec):
    gt = rec.groundtruth_keypoints()
    off = _run(rec, recover=False)
    assert all("lost" in r.flags and r.quality["lost"] == 1 for r in off)
    on = _run(rec, recover=True)
    assert "reinitialised" in on[0].flags and on[0].quality["reinitialised"] == 1
    err_on = evaluate.keypoint_errors(np.stack([r.keypoints for r in on]), gt[:2]).mean(axis=1)
    err_off = evaluate.keypoint_errors(np.stack([r.keypoints for r in off]), gt[:2]).mean(axis=1)
    assert err_on[0] < 20.0 and err_off[0] > 40.0, (err_on, err_off)
    assert on[0].quality["fit_score"] < off[0].quality["fit_score"]
