"""Result folder: incremental writing, interruption and resume give the same files."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand.results import ResultWriter, elbow_flexion, read_angles

Q = ("outlier_share", "mean_residual_mm", "no_data")


def _frame(i):
    rng = np.random.default_rng(i)
    return dict(
        centre=rng.normal(size=(16, 3)),
        rotation=np.broadcast_to(np.eye(3), (16, 3, 3)),
        keypoints=rng.normal(size=(21, 3)) * 10,
        angles=rng.normal(size=(15, 3)),
        arm=np.array([[0, -300, 1500], [0, 0, 1500], [250, 0, 1500.0]]),
        quality={"outlier_share": 0.1 * i, "mean_residual_mm": 2.0, "no_data": i == 3},
        ball=None if i < 2 else [10.0 * i, 0.0, 1200.0, 22.0],
        ball_seen=i == 2,
    )


def _run(out, frames, *, resume=False):
    with ResultWriter(out, 6, quality_columns=Q, run={"config": {"n": 8}}, resume=resume) as w:
        for i in frames:
            if i < w.done:
                continue
            w.write(i, 10 + i, i / 30, **_frame(i))
    return w


def _files(out):
    names = ["angles.csv", "keypoints.csv", "arm.csv", "quality.csv", "ball.csv", "keypoints.npy"]
    data = {n: (out / n).read_bytes() for n in names}
    z = np.load(out / "parts.npz")
    data |= {f"parts.{k}": z[k].tobytes() for k in z.files}
    return data


def test_interrupted_then_resumed_equals_uninterrupted(tmp_path):
    _run(tmp_path / "a", range(6))
    _run(tmp_path / "b", range(4))  # stopped after 4 frames
    run = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run["frames_done"] == 4
    _run(tmp_path / "b", range(6), resume=True)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    with (tmp_path / "a" / "ball.csv").open() as f:  # no ball known, then one seen, then kept
        rows = list(csv.reader(f))
    assert rows[0] == ["frame", "time", "ball_x", "ball_y", "ball_z", "ball_radius",
                       "ball_seen", "ball_held"]  # fmt: skip
    assert rows[1][2:] == ["", "", "", "", "0", "0"]
    assert rows[3][2:] == ["20", "0", "1200", "22", "1", "0"] and rows[4][6] == "0"


def test_rows_written_as_frames_finish(tmp_path):
    w = ResultWriter(tmp_path, 6, quality_columns=Q)
    w.write(0, 10, 0.0, **_frame(0))
    w.write(1, 11, 1 / 30, **_frame(1))
    # without close(): a crash here keeps both rows and the keypoints
    with (tmp_path / "angles.csv").open() as f:
        rows = list(csv.reader(f))
    assert len(rows) == 3 and rows[0][:3] == ["frame", "time", H.ANGLE_COLUMNS[0]]
    kp = np.load(tmp_path / "keypoints.npy")
    assert np.isfinite(kp[:2]).all() and np.isnan(kp[2:]).all()
    assert w.last_parts()[0].shape == (16, 3)
    with pytest.raises(ValueError, match="in order"):
        w.write(3, 13, 0.1, **_frame(3))
    w.close()
    frames, t, cols = read_angles(tmp_path)
    assert list(frames) == [10, 11]
    np.testing.assert_allclose(
        cols["index_mcp_flexion"], [_frame(i)["angles"][3, 0] for i in (0, 1)], rtol=1e-5
    )
    np.testing.assert_allclose(cols["elbow_flexion"], np.pi / 2, rtol=1e-5)


def test_resume_refuses_another_recording(tmp_path):
    _run(tmp_path, range(2))
    with pytest.raises(ValueError, match="6 frames"):
        ResultWriter(tmp_path, 9, quality_columns=Q, resume=True)


def test_elbow_flexion():
    assert elbow_flexion([[0, 0, 0], [0, 0, 300], [0, 0, 550]]) == pytest.approx(0.0)
    assert elbow_flexion([[0, 0, 0], [0, 0, 300], [0, 250, 300]]) == pytest.approx(np.pi / 2)
    assert np.isnan(elbow_flexion(np.full((3, 3), np.nan)))


def test_resume_after_a_hard_stop(tmp_path):
    """A process killed mid-run (no close, no flush at exit): the files suffice to resume."""
    _run(tmp_path / "a", range(6))
    script = f"""
import os, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_results import ResultWriter, Q, _frame
w = ResultWriter({str(tmp_path / "b")!r}, 6, quality_columns=Q, run={{"config": {{"n": 8}}}})
for i in range(3):
    w.write(i, 10 + i, i / 30, **_frame(i))
os._exit(1)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr
    assert not (tmp_path / "b" / "parts.npz").exists()
    _run(tmp_path / "b", range(6), resume=True)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")


def test_a_finished_folder_keeps_no_working_files_and_still_grows(tmp_path):
    with ResultWriter(tmp_path, 3, quality_columns=Q) as w:
        for i in range(3):
            w.write(i, 10 + i, i / 30, **_frame(i), confidence=np.linspace(0, 1, 21))
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    packed = dict(np.load(tmp_path / "parts.npz"))
    with ResultWriter(tmp_path, 5, quality_columns=Q, resume=True, extend=True) as w:
        assert w.done == 3
        np.testing.assert_array_equal(w.last_parts()[0], packed["centre"][2])
        for i in range(3, 5):
            w.write(i, 10 + i, i / 30, **_frame(i))
    z = np.load(tmp_path / "parts.npz")
    np.testing.assert_array_equal(z["centre"][:3], packed["centre"])
    assert list(z["frame"]) == [10, 11, 12, 13, 14]
    with (tmp_path / "keypoints.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][-21:] == [f"{k}_confidence" for k in H.KEYPOINT_NAMES]
    assert rows[3][-1] == "1" and rows[4][-1] == ""  # unknown confidence: an empty cell
    assert rows[2][1] == "0.033333"  # times to the microsecond
