"""A new user's command line: every refusal one line that names the flag or file that fixes it,
bad frames survived, runs extended and overwritten, pictures rendered from anywhere.

Tracking is kept to 1-3 frames of one short synthetic recording at a small setting of the
thesis's configuration, compiled once for the whole file (and not the setting
tests/test_tracker.py compiles: its test that the first frame compiles would see none).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from result_files import result_files

from jaxhand.cli import main
from jaxhand.synth import make_recording

FAST = ["--thesis", "--hypotheses", "4,2,9", "--quiet"]
PYTHON_TALK = ("Tracker.", "HandState", "overwrite=True", "Errno", "Traceback", ">= 1",
               "negative dimensions", "state_from_keypoints", "numpy")  # fmt: skip


def one_line_error(capsys, *needles: str) -> str:
    """The command's stderr: one line, in the command line's words, holding ``needles``."""
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert "error:" in err, err
    for n in needles:
        assert n in err, err
    for word in PYTHON_TALK:
        assert word not in err, err
    return err


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "abduction"
    make_recording("abduction", path, first=3, seed=1)
    return path


@pytest.fixture(scope="module")
def trial(rec, tmp_path_factory):
    """A trial run over the first 2 frames."""
    out = tmp_path_factory.mktemp("trial") / "res"
    assert main(["track", str(rec), "--out", str(out), "--frames", "2", *FAST]) == 0
    return out


@pytest.fixture(scope="module")
def full(rec, tmp_path_factory):
    out = tmp_path_factory.mktemp("full") / "res"
    assert main(["track", str(rec), "--out", str(out), *FAST]) == 0
    return out


def test_a_run_ends_with_its_health_and_stores_absolute_paths(trial, rec, tmp_path, capsys):
    run = json.loads((trial / "run.json").read_text())
    assert run["recording"] == str(rec.resolve()) and run["recording_frames"] == 3
    assert run["handedness"] == "right" and run["hand_source"] == "init.json's keypoints"
    assert run["camera"]["fx"] == 525.0 and run["camera_source"] == "camera.json"
    h = run["health"]
    assert h["frames"] == 2 and h["lost_from"] is None and h["no_data"] == 0
    quality = (trial / "quality.csv").read_text().splitlines()
    assert quality[0].endswith(",frame_flags") and len(quality) == 3
    # the line jaxhand track prints at the end
    from jaxhand.run import health_line

    assert health_line(h).startswith("health: 2 frames tracked, ")


def test_health_finds_where_the_hand_was_lost(tmp_path):
    from jaxhand.run import health_line, run_health

    rows = ["frame,low_quality,no_data,frame_flags"]
    lows = [0, 1, 0, 1, 1, 1, 1, 1, 1, 0]  # lost from frame 13: five low frames in a row
    rows += [f"{10 + i},{q},{int(i == 4)},{'unreadable' if i == 4 else ''}"
             for i, q in enumerate(lows)]  # fmt: skip
    (tmp_path / "quality.csv").write_text("\n".join(rows) + "\n")
    h = run_health(tmp_path / "quality.csv")
    assert h == {"frames": 10, "low_quality": 7, "no_data": 1, "unreadable": 1, "lost": 0,
                 "reinitialised": 0, "lost_from": 13}  # fmt: skip
    line = health_line(h)
    assert "7 low quality" in line and "1 unreadable" in line
    assert "hand probably lost from frame 13" in line
    # a run of today's tracker flags the frames it lost (jaxhand.recovery)
    rows = ["frame,low_quality,no_data,lost,reinitialised,frame_flags"]
    rows += [f"{i},1,0,{int(2 <= i <= 4)},{int(i == 5)}," for i in range(8)]
    (tmp_path / "quality.csv").write_text("\n".join(rows) + "\n")
    h = run_health(tmp_path / "quality.csv")
    assert (h["lost"], h["reinitialised"], h["lost_from"]) == (3, 1, 2)
    assert "hand lost from frame 2, 3 frames flagged lost, 1 re-initialisations" in health_line(h)


def test_resume_extends_a_trial_run_to_the_whole_recording(trial, full, rec, tmp_path, capsys):
    out = tmp_path / "res"
    shutil.copytree(trial, out)
    assert main(["track", str(rec), "--out", str(out), "--resume", *FAST]) == 0
    assert "tracked 3/3 frames" in capsys.readouterr().out
    assert result_files(out) == result_files(full)
    assert json.loads((out / "run.json").read_text())["health"]["frames"] == 3


def test_an_existing_result_is_refused_unless_overwritten(trial, rec, tmp_path, capsys):
    out = tmp_path / "res"
    shutil.copytree(trial, out)
    (out / "render").mkdir()
    (out / "render" / "overlay_000001.png").write_bytes(b"stale")
    (out / "run.json.tmp").write_text("{")  # left by a write cut short: still a result folder
    before = (out / "keypoints.csv").read_bytes()
    assert main(["track", str(rec), "--out", str(out), *FAST]) == 2
    one_line_error(capsys, "already holds a result", "--resume", "--overwrite")
    assert (out / "keypoints.csv").read_bytes() == before  # untouched
    assert main(["track", str(rec), "--out", str(out), "--overwrite", "--frames", "1", *FAST]) == 0
    assert not (out / "render").exists() and not (out / "run.json.tmp").exists()
    assert json.loads((out / "run.json").read_text())["frames_done"] == 1


def test_resume_refuses_another_hand_or_recording(trial, rec, tmp_path, capsys):
    out = tmp_path / "res"
    shutil.copytree(trial, out)
    assert main(["track", str(rec), "--out", str(out), "--resume", "--hand", "left", *FAST]) == 2
    one_line_error(capsys, "tracked the right hand", "--hand right", "--overwrite")
    other = tmp_path / "other"
    shutil.copytree(rec, other)
    assert main(["track", str(other), "--out", str(out), "--resume", *FAST]) == 2
    one_line_error(capsys, "is a run on", "resume it with that recording, or --overwrite")


def test_a_truncated_frame_stops_the_run_or_is_skipped(rec, tmp_path, capsys):
    bad = tmp_path / "rec"
    shutil.copytree(rec, bad)
    png = bad / "depth" / "000001.png"
    png.write_bytes(png.read_bytes()[:100])
    # skin training reads the first frames: the run stops before any tracking
    assert main(["track", str(bad), "--out", str(tmp_path / "a"), *FAST]) == 2
    one_line_error(capsys, "000001.png", "unreadable image")
    out = tmp_path / "b"
    assert main(["track", str(bad), "--out", str(out), "--skip-bad-frames", *FAST]) == 0
    captured = capsys.readouterr()
    assert "warning:" in captured.err and "000001.png" in captured.err
    assert "1 unreadable (skipped)" in captured.out
    rows = (out / "quality.csv").read_text().splitlines()
    cols = rows[0].split(",")
    second = dict(zip(cols, rows[2].split(","), strict=True))
    assert second["no_data"] == "1" and second["low_quality"] == "1"
    assert second["frame_flags"] == "unreadable"
    kp = np.load(out / "keypoints.npy")
    np.testing.assert_array_equal(kp[1], kp[0])  # the pose kept (no motion model: --thesis)
    assert np.isfinite(kp[2]).all()


def test_the_number_of_frames_must_be_positive(rec, tmp_path, capsys):
    for bad in ("0", "-2", "two"):
        with pytest.raises(SystemExit) as e:
            main(["track", str(rec), "--out", str(tmp_path / "r"), "--frames", bad])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "--frames" in err and ("at least 1" in err or "whole number" in err)
    with pytest.raises(SystemExit):
        main(["synth", "reach", "--out", str(tmp_path / "s"), "--first", "0"])
    assert "--first: must be at least 1" in capsys.readouterr().err
    odd = [
        (["--predict", "2"], "--predict: must be 0 to 1"),
        (["--fps", "0"], "--fps: must be more than 0"),
        (["--self-occlusion", "-1"], "--self-occlusion: must be 0 or more"),
    ]
    for flags, said in odd:
        with pytest.raises(SystemExit):
            main(["track", str(rec), "--out", str(tmp_path / "r"), *flags])
        assert said in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["synth", "reach", "--out", str(tmp_path / "s"), "--seed", "-1"])
    assert "--seed: must be 0 or more" in capsys.readouterr().err
    assert not (tmp_path / "r").exists() and not (tmp_path / "s").exists()
    assert main(["track", str(rec), "--out", str(tmp_path / "r"), "--hypotheses", "4,0,9"]) == 2
    one_line_error(capsys, "--hypotheses wants three whole numbers")


def test_out_must_be_a_result_folder(rec, tmp_path, capsys):
    file = tmp_path / "notes.txt"
    file.write_text("mine")
    assert main(["track", str(rec), "--out", str(file), *FAST]) == 2
    one_line_error(capsys, "is a file, not a result folder", "--out")
    assert main(["track", str(rec), "--out", str(rec), *FAST]) == 2  # the recording itself
    one_line_error(capsys, "not a result folder of jaxhand track", "choose a new or empty --out")
    assert main(["synth", "reach", "--out", str(file), "--first", "1"]) == 2
    one_line_error(capsys, "is a file, not a folder", "--out")
    assert main(["synth", "abduction", "--out", str(rec), "--first", "1"]) == 2
    one_line_error(capsys, "already holds a recording: --overwrite replaces it")
    assert file.read_text() == "mine"


def test_without_init_json_the_start_is_detected_and_tracked(rec, tmp_path, capsys):
    bare = tmp_path / "rec"
    shutil.copytree(rec, bare)
    (bare / "init.json").unlink()
    out = tmp_path / "r"
    # a colour model that cannot run (no file there, perhaps no mediapipe) falls back to depth
    missing = ["--colour-model", str(tmp_path / "none.task")]
    assert main(["track", str(bare), "--out", str(out), *missing, *FAST]) == 0
    assert "the depth detector starts instead" in capsys.readouterr().err
    run = json.loads((out / "run.json").read_text())
    assert run["hand_source"] == "detected" and run["start"]["detected"]["n_points"] > 0
    assert run["start"]["detected"].get("source") != "mediapipe"
    assert np.load(out / "keypoints.npy").shape == (3, 21, 3)
    # jaxhand init writes the same start, with its picture
    capsys.readouterr()
    init = tmp_path / "init.json"
    assert main(["init", str(bare), "--out", str(init)]) == 0
    assert init.with_suffix(".png").exists()
    written = json.loads(init.read_text())
    np.testing.assert_allclose(written["keypoints_mm"], run["start"]["keypoints_mm"], atol=1e-3)
    capsys.readouterr()
    assert main(["init", str(bare), "--out", str(init)]) == 2
    one_line_error(capsys, "--overwrite")


def test_render_from_anywhere_and_its_errors(full, rec, tmp_path, monkeypatch, capsys):
    out = tmp_path / "res"
    shutil.copytree(full, out)
    (out / "render").mkdir()
    (out / "render" / "overlay_000009.png").write_bytes(b"stale")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["render", str(out), "--every", "2", "--view3d-every", "0", "--quiet"]) == 0
    assert sorted(p.name for p in (out / "render").iterdir()) == [
        "angles.png", "outlier_share.png", "overlay_000000.png", "overlay_000002.png",
        "overlay_strip.png"]  # fmt: skip
    # a run.json of before (a relative recording path) points at --recording
    run = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**run, "recording": "abduction"}))
    assert main(["render", str(out), "--quiet"]) == 2
    one_line_error(capsys, "is not found from here", "--recording REC")
    args = ["render", str(out), "--recording", str(rec), "--every", "3", "--view3d-every", "0"]
    assert main([*args, "--quiet"]) == 0
    assert main(["render", str(tmp_path / "missing"), "--quiet"]) == 2
    one_line_error(capsys, "missing: no such folder", "jaxhand track")
    assert main(["render", str(elsewhere), "--quiet"]) == 2
    one_line_error(capsys, "no run.json", "jaxhand track")


def test_the_hand_comes_from_the_flag_init_json_or_its_keypoints(rec, tmp_path):
    from jaxhand.io import open_recording
    from jaxhand.run import choose_hand

    r = open_recording(rec)
    assert choose_hand(r) == ("right", "init.json's keypoints")
    assert choose_hand(r, "left") == ("left", "given")
    mirrored = tmp_path / "mirrored"
    shutil.copytree(rec, mirrored)
    init = json.loads((rec / "init.json").read_text())
    kp = np.asarray(init["keypoints_mm"]) * [-1.0, 1.0, 1.0]
    (mirrored / "init.json").write_text(json.dumps({**init, "keypoints_mm": kp.tolist()}))
    assert choose_hand(open_recording(mirrored)) == ("left", "init.json's keypoints")
    (mirrored / "init.json").write_text(json.dumps({**init, "hand": "left"}))
    assert choose_hand(open_recording(mirrored)) == ("left", "init.json")


def test_the_hand_reaches_the_tracker(rec, tmp_path, monkeypatch):
    """``--hand left`` builds the tracker with a left hand's shape (stopped before the fit, so
    that nothing compiles for it here)."""
    import jaxhand.run as run_module

    seen = {}

    class Stop(Exception):
        pass

    class Probe(run_module.Tracker):
        def prepare(self, recording, **kw):
            seen["shape"] = self.shape
            raise Stop

    monkeypatch.setattr(run_module, "Tracker", Probe)
    with pytest.raises(Stop):
        main(["track", str(rec), "--out", str(tmp_path / "r"), "--hand", "left", *FAST])
    assert seen["shape"].handedness == "left" and seen["shape"].side == -1.0
    assert not (tmp_path / "r").exists()


def test_demo_then_degrees_filter_and_exports_as_a_user_runs_them(rec, tmp_path, capsys):
    demo = tmp_path / "demo"
    assert main(["demo", "--out", str(demo), "--frames", "3", *FAST]) == 0
    res = demo / "result"
    assert {"overlay_strip.png", "angles.png", "outlier_share.png"} <= {
        p.name for p in (res / "render").iterdir()}  # fmt: skip
    assert not [p.name for p in res.iterdir() if p.name.startswith(".")]  # no working files
    out = tmp_path / "res"
    args = ["track", str(rec), "--out", str(out), "--degrees", "--export", "csv,dlc", *FAST]
    assert main(args) == 0
    assert (out / "angles_deg.csv").read_text().startswith("frame,time,thumb_cmc_flexion_deg")
    assert (out / "export" / "res.csv").exists() and (out / "export" / "res_dlc.csv").exists()
    assert main(["filter", str(out), "--method", "median", "--window", "0.1", "--degrees"]) == 0
    filtered = out / "filtered" / "median"
    assert {"angles.csv", "keypoints.csv", "arm.csv", "angles_deg.csv", "filter.json"} <= {
        p.name for p in filtered.iterdir()}  # fmt: skip
    capsys.readouterr()
    assert main(["filter", str(out), "--method", "butterworth", "--cutoff", "20"]) == 2
    one_line_error(capsys, "Nyquist")  # 20 Hz at 30 frames a second
    assert main(["filter", str(tmp_path), "--method", "savgol"]) == 2
    one_line_error(capsys, str(tmp_path))
    with pytest.raises(SystemExit):
        main(["export", str(out), "--to", "xls"])
    assert "nwb, dlc, csv" in capsys.readouterr().err
    pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    assert main(["export", str(out), "--to", "nwb"]) == 0
    assert (out / "export" / "res.nwb").stat().st_size > 0


def test_a_subjects_shape_carries_to_another_session(rec, full, tmp_path, capsys):
    run = json.loads((full / "run.json").read_text())
    assert run["shape_source"] == "fitted to the start's keypoints"
    shape = {k: (np.asarray(v) * 1.1).tolist() for k, v in run["shape"].items()}
    file = tmp_path / "s01.json"
    file.write_text(json.dumps({"shape": shape, "handedness": run["handedness"]}))
    out = tmp_path / "session2"
    args = ["track", str(rec), "--out", str(out), "--frames", "1", "--shape", str(file), *FAST]
    assert main(args) == 0
    again = json.loads((out / "run.json").read_text())
    assert again["shape_source"] == str(file) and not again["config"]["fit_shape"]
    np.testing.assert_allclose(again["shape"]["lengths"], shape["lengths"], rtol=1e-6)
    # resumed without --shape, the run keeps the shape it was given
    assert main(["track", str(rec), "--out", str(out), "--resume", *FAST]) == 0
    resumed = json.loads((out / "run.json").read_text())
    assert resumed["shape"] == again["shape"] and resumed["frames_done"] == 3
    # a result folder is a shape file too; a shape of the other hand than --hand is refused
    other = "left" if run["handedness"] == "right" else "right"
    capsys.readouterr()
    args = ["track", str(rec), "--out", str(tmp_path / "x"), "--shape", str(full), "--hand",
            other, *FAST]  # fmt: skip
    assert main(args) == 2
    one_line_error(capsys, "--hand", run["handedness"])
    (tmp_path / "bad.json").write_text(json.dumps({"shape": {"lengths": [1.0]}}))
    args = ["track", str(rec), "--out", str(tmp_path / "y"), "--shape",
            str(tmp_path / "bad.json"), *FAST]  # fmt: skip
    assert main(args) == 2
    one_line_error(capsys, "bad.json", "no hand shape")


def test_calibrate_writes_a_shape_that_track_reuses(rec, tmp_path, capsys):
    shape_file = tmp_path / "s01" / "shape.json"
    args = ["calibrate", str(rec), "--out", str(shape_file), "--frames", "0,2", *FAST]
    assert main(args) == 0
    said = capsys.readouterr().out
    assert "from frames 0, 2" in said and f"--shape {shape_file}" in said
    doc = json.loads(shape_file.read_text())
    assert doc["frames"] == [0, 2] and doc["cost"] <= doc["cost_before"]
    assert set(doc["std_mm"]) == set(doc["shape"]) == set(doc["start_shape"])
    assert shape_file.with_suffix(".png").stat().st_size > 0
    out = tmp_path / "session"
    args = ["track", str(rec), "--out", str(out), "--frames", "1", "--shape", str(shape_file),
            *FAST]  # fmt: skip
    assert main(args) == 0
    run = json.loads((out / "run.json").read_text())
    np.testing.assert_allclose(run["shape"]["radii"], doc["shape"]["radii"], rtol=1e-6)
    capsys.readouterr()
    args = ["calibrate", str(rec), "--out", str(tmp_path / "x.json"), "--frames", "0,7", *FAST]
    assert main(args) == 2
    one_line_error(capsys, "0 … 2")
    args = ["calibrate", str(rec), "--out", str(tmp_path / "x.json"), "--frames", "a", *FAST]
    assert main(args) == 2
    one_line_error(capsys, "--frames")
