"""The camera as a user says it: presets, camera.json, single values, and the checks that
refuse a recording whose camera nothing says or whose depth cannot be a hand at a table."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from jaxhand import camera
from jaxhand.camera import CAMERAS, KINECT_V1, PRESETS, Intrinsics, preset
from jaxhand.cli import main
from jaxhand.io import CameraSpec, RecordingError, open_recording, write_recording
from jaxhand.io.plausible import depth_unit_problem, hand_depth_mm

H, W = 48, 64
SMALL = Intrinsics(width=W, height=H, fx=60.0, fy=60.0, cx=31.5, cy=23.5)


def _flat(folder, depth_counts, n=2, camera_json=None):
    """A flat folder of numbered 16-bit PNGs (no camera.json unless given)."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        cv2.imwrite(str(folder / f"{k}.png"), np.asarray(depth_counts, np.uint16))
    if camera_json is not None:
        camera_json.save(folder / "camera.json")
    return folder


def test_presets_cover_the_cameras_labs_use():
    assert set(PRESETS) == {"kinect_v1", "kinect_v2", "d415", "d435", "sr300", "sr305",
                            "azure_nfov", "azure_wfov", "femto"}  # fmt: skip
    for name, intr in CAMERAS.items():  # the synthetic worlds' cameras are unchanged
        assert PRESETS[name] is intr
    for name, intr in PRESETS.items():
        assert Intrinsics.from_dict(intr.to_dict()) == intr, name
        assert 0 < intr.cx < intr.width - 1 and 0 < intr.cy < intr.height - 1, name
        hfov = 2 * np.degrees(np.arctan(intr.width / 2 / intr.fx))
        assert 50 < hfov < 95, name
    assert PRESETS["kinect_v2"].shape == (424, 512)
    assert PRESETS["azure_wfov"].shape == (1024, 1024)
    assert PRESETS["sr300"].depth_unit_mm == PRESETS["sr305"].depth_unit_mm == 0.125
    assert preset("Kinect-V2") is camera.KINECT_V2 and preset("azure") is camera.AZURE_KINECT_NFOV
    with pytest.raises(ValueError, match="presets: kinect_v1, kinect_v2"):
        preset("kinect_v3")


def test_camera_json_of_the_wrong_types_is_a_clear_error():
    good = SMALL.to_dict()
    cases = [
        ({**good, "fx": None}, "fx must be a number"),
        ({**good, "width": 1e400}, "width must be finite"),
        ({**good, "height": 2.5}, "height must be 1..65536"),
        ({**good, "cx": "1"}, "cx must be a number"),
        ([1, 2], "JSON object"),
    ]
    for bad, what in cases:
        with pytest.raises(ValueError, match=what):
            Intrinsics.from_dict(bad)


def test_spec_parses_presets_files_and_values(tmp_path):
    spec = CameraSpec.parse("sr305")
    assert spec.base is camera.REALSENSE_SR305 and spec.scalable and spec.complete
    SMALL.save(tmp_path / "cam.json")
    spec = CameraSpec.parse(str(tmp_path / "cam.json"), fx=70.0)
    assert spec.base == SMALL and not spec.scalable and spec.fx == 70.0
    with pytest.raises(ValueError, match="neither a camera preset .* nor a camera.json"):
        CameraSpec.parse("realsense")
    with pytest.raises(ValueError, match="no such camera.json"):
        CameraSpec.parse(str(tmp_path / "missing.json"))
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        CameraSpec.parse(str(tmp_path / "bad.json"))
    with pytest.raises(ValueError, match="--depth-unit must be positive"):
        CameraSpec.parse(None, depth_unit_mm=0.0)
    assert not CameraSpec.parse(None, fx=1.0, fy=1.0, cx=1.0).complete
    assert CameraSpec.parse(None, fx=1.0, fy=1.0, cx=1.0, cy=2.0).complete


def test_a_recording_whose_camera_nothing_says_is_refused_by_a_required_spec(tmp_path):
    rec = _flat(tmp_path / "rec", np.full((480, 640), 700))
    with pytest.raises(RecordingError, match=r"no camera.json, so its camera is unknown.*--camera"):
        open_recording(rec, intrinsics=CameraSpec())  # no warning either (warnings are errors)
    with pytest.raises(RecordingError, match="camera is unknown"):
        open_recording(rec, intrinsics=CameraSpec(fx=500.0, depth_unit_mm=0.125))
    r = open_recording(rec, intrinsics=CameraSpec.parse("kinect_v1"))
    assert r.intrinsics == KINECT_V1 and r.intrinsics_source == "preset kinect_v1"
    assert not r.intrinsics_assumed
    r = open_recording(rec, intrinsics=CameraSpec(fx=500.0, fy=501.0, cx=300.0, cy=200.0))
    assert (r.intrinsics.fx, r.intrinsics.fy, r.intrinsics.cx, r.intrinsics.cy) == (
        500.0, 501.0, 300.0, 200.0)  # fmt: skip
    assert r.intrinsics.shape == (480, 640) and r.intrinsics_source == "given"
    # The Python API still opens it, assuming the default with a warning, or as told
    with pytest.warns(UserWarning, match="no camera.json"):
        assert open_recording(rec).intrinsics_assumed
    assert open_recording(rec, intrinsics=SMALL.scaled(10)).intrinsics_source == "given"


def test_presets_scale_to_binned_images_and_refuse_other_modes(tmp_path):
    half = _flat(tmp_path / "half", np.full((240, 320), 700))
    r = open_recording(half, intrinsics=CameraSpec.parse("d435"))
    assert r.intrinsics == camera.REALSENSE_D435.scaled(0.5)
    assert "scaled by 0.5 to the 320x240 images" in r.intrinsics_source
    wide = _flat(tmp_path / "wide", np.full((480, 848), 700))
    with pytest.raises(RecordingError, match=r"848x480 but the preset d435 is for 640x480: give"):
        open_recording(wide, intrinsics=CameraSpec.parse("d435"))
    r = open_recording(wide, intrinsics=CameraSpec.parse("d435", fx=421.0, fy=421.0, cx=424.0,
                                                          cy=240.0))  # fmt: skip
    assert r.intrinsics.shape == (480, 848) and r.intrinsics.fx == 421.0
    SMALL.save(tmp_path / "small.json")  # a camera.json is never scaled
    with pytest.raises(RecordingError, match="camera file"):
        open_recording(half, intrinsics=CameraSpec.parse(str(tmp_path / "small.json")))


def test_values_override_the_recordings_own_camera(tmp_path):
    rec = _flat(tmp_path / "rec", np.full((H, W), 5600), camera_json=SMALL)
    r = open_recording(rec, intrinsics=CameraSpec(fx=80.0, depth_unit_mm=0.125))
    assert r.source_intrinsics == Intrinsics(W, H, 80.0, 60.0, 31.5, 23.5, 0.125)
    assert r.intrinsics_source == "camera.json with fx=80, depth_unit_mm=0.125"
    assert r[0].depth_mm.max() == 700.0
    # a preset replaces a camera.json, even a broken one
    (rec / "camera.json").write_text("{broken")
    with pytest.raises(RecordingError, match="camera.json: not valid JSON"):
        open_recording(rec, intrinsics=CameraSpec())
    big = _flat(tmp_path / "big", np.full((480, 640), 5600))
    (big / "camera.json").write_text("{broken")
    assert open_recording(big, intrinsics=CameraSpec.parse("sr305"))[0].depth_mm.max() == 700.0


def test_hand_depth_is_the_nearest_tenth():
    d = np.full((100, 100), 1500.0)
    d[:20, :50] = 600.0  # the hand and arm: a tenth of the frame
    d[0, 0] = 50.0  # a speck of clutter
    d[50:, :] = 0.0
    assert hand_depth_mm(d) == 600.0
    assert hand_depth_mm(np.zeros((4, 4))) is None


def test_depth_in_the_wrong_unit_names_the_likely_one(tmp_path):
    # SR305 counts (0.125 mm) read as mm: a hand at 600 mm looks 4.8 m away
    sr = _flat(tmp_path / "sr", np.full((H, W), 4800), camera_json=SMALL)
    msg = depth_unit_problem(open_recording(sr))
    assert "depth 4800..4800 mm in frame 0" in msg and "too far" in msg
    assert "if the unit is 0.125 mm say --depth-unit 0.125 or --camera sr305" in msg
    assert depth_unit_problem(open_recording(sr, depth_unit_mm=0.125)) is None
    # depth in metres, as floats in an .npz
    from jaxhand.io import write_npz

    np.savez(tmp_path / "m.npz", depth=np.full((2, H, W), 0.6, np.float32),
             camera=json.dumps(SMALL.to_dict()))  # fmt: skip
    msg = depth_unit_problem(open_recording(tmp_path / "m.npz"))
    assert "too near" in msg and "--depth-unit 1000" in msg
    write_npz(tmp_path / "ok.npz", [np.full((H, W), 650.0)] * 2, SMALL)
    assert depth_unit_problem(open_recording(tmp_path / "ok.npz")) is None


def test_cli_refuses_an_unknown_camera_and_a_wrong_unit(tmp_path, capsys):
    rec = _flat(tmp_path / "rec", np.full((480, 640), 4800))
    assert main(["track", str(rec), "--out", str(tmp_path / "res")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "camera is unknown" in err and "--camera NAME" in err
    assert main(["track", str(rec), "--out", str(tmp_path / "res"), "--camera", "kinect_v1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--depth-unit 0.125 or --camera sr305" in err
    assert not (tmp_path / "res").exists()
    # info shows what it can and says both, without refusing
    assert main(["info", str(rec)]) == 0
    out = capsys.readouterr().out
    assert "nothing says this recording's camera" in out and "--camera sr305" in out
    assert main(["info", str(rec), "--camera", "sr305"]) == 0
    out = capsys.readouterr().out
    assert "preset sr305" in out and "depth range:  600..600 mm" in out and "note" not in out


def test_jaxhand_camera_writes_a_camera_json(tmp_path, capsys):
    rec = _flat(tmp_path / "rec", np.full((240, 320), 4800))
    assert main(["camera", str(rec), "--preset", "sr305"]) == 0
    written = Intrinsics.load(rec / "camera.json")
    assert written == camera.REALSENSE_SR305.scaled(0.5)
    assert "wrote" in capsys.readouterr().out
    assert main(["camera", str(rec), "--preset", "sr305"]) == 2
    assert "exists: --overwrite replaces it" in capsys.readouterr().err
    assert main(["camera", str(rec), "--fx", "250", "--overwrite"]) == 0  # on top of its own
    assert Intrinsics.load(rec / "camera.json").fx == 250.0
    assert main(["camera", str(rec)]) == 2
    assert "--preset NAME" in capsys.readouterr().err
    out = tmp_path / "elsewhere" / "cam.json"
    assert main(["camera", str(rec), "--preset", "sr300", "--out", str(out)]) == 0
    assert Intrinsics.load(out).shape == (240, 320)
    assert main(["info", str(rec)]) == 0
    assert "(camera.json)" in capsys.readouterr().out


def test_sr305_real_frames_with_the_preset_alone(tmp_path, capsys):
    from test_io import data_dir

    d = data_dir("sr305_lada_custom") / "20210326-230536"
    r = open_recording(d, intrinsics=CameraSpec.parse("sr305"))
    assert r.intrinsics_source == "preset sr305" and depth_unit_problem(r) is None
    assert 300 < hand_depth_mm(r[0].depth_mm) < 800
    # the camera and unit pass; without init.json the start is detected, then tracked
    out = tmp_path / "res"
    fast = ["--frames", "2", "--thesis", "--hypotheses", "4,2,9", "--quiet"]
    assert main(["track", str(d), "--out", str(out), "--camera", "sr305", *fast]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["start"]["detected"]["n_points"] > 0 and run["camera_source"] == "preset sr305"


def test_write_recording_round_trips_the_presets(tmp_path):
    for name in ("kinect_v2", "azure_wfov"):
        intr = PRESETS[name]
        write_recording(tmp_path / name, [np.full(intr.shape, 800.0)], intr)
        assert open_recording(tmp_path / name, intrinsics=CameraSpec()).intrinsics == intr
