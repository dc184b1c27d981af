"""Azure Kinect / Femto recordings (jaxhand.io.mkv): files in the Azure Kinect layout written
with PyAV read back with the right intrinsics (the SDK's calibration convention), depth unit and
timestamps; bad files; tracked end to end. Skipped without PyAV (the ``azure`` extra)."""

import json

import numpy as np
import pytest

av = pytest.importorskip("av", reason="the azure extra (PyAV) is absent")

from jaxhand.camera import AZURE_KINECT_NFOV, Intrinsics  # noqa: E402
from jaxhand.io.errors import (  # noqa: E402
    MissingIntrinsicsWarning,
    RecordingError,
    RecordingWarning,
)
from jaxhand.io.mkv import (  # noqa: E402
    MkvRecording,
    azure_calibration,
    depth_intrinsics,
    write_mkv,
)

INTR = Intrinsics(width=320, height=288, fx=252.25, fy=252.5, cx=160.75, cy=165.25)
STAMPS = [0.0, 0.033, 0.071, 0.1]  # s, whole ms (FFmpeg's Matroska muxer keeps ms)

# A real device's raw depth calibration (Azure Kinect, the calibration.json of a recording) and
# what the Azure Kinect SDK printed for it in NFOV_UNBINNED (k4a_calibration_t, depth camera).
RAW_D0 = [0.5122697949409485, 0.49451231956481934, 0.4921168386936188, 0.4921667277812958,
          3.1305770874023438, 2.324939012527466, 0.1304156482219696, 3.458651542663574,
          3.350114583969116, 0.6629416346549988, 0, 0, -5.11557373101823e-05,
          8.132171933539212e-05]  # fmt: skip
SDK_NFOV_UNBINNED = {"cx": 332.064270, "cy": 325.880615, "fx": 503.927643, "fy": 503.978729}


def _depth(n=4, intr=INTR):
    d = np.zeros((n, intr.height, intr.width), np.uint16)
    for k in range(n):
        d[k] = 1000 + 10 * k + np.arange(intr.width)[None, :]
    d[:, 0, 0] = 0  # no data
    d[:, 0, 1] = 0x0102  # the byte order shows: 258 mm, not 513
    return d


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("mkv") / "synthetic.mkv"
    color = np.zeros((4, 72, 128, 3), np.uint8)
    color[..., 0] = 200
    return write_mkv(path, _depth(), timestamps_s=STAMPS, ir=True, color=color,
                     calibration=azure_calibration(INTR, "NFOV_2X2BINNED"),
                     depth_mode="NFOV_2X2BINNED")  # fmt: skip


def test_the_layout_as_written(recorded):
    """What FFmpeg reads of the file: the Azure Kinect SDK's tracks, codecs, tags, attachment."""
    with av.open(str(recorded)) as c:
        tracks = {s.metadata.get("title"): s for s in c.streams.video}
        assert list(tracks) == ["COLOR", "DEPTH", "IR"]
        depth = tracks["DEPTH"].codec_context
        assert depth.codec_tag == "b16g" and depth.pix_fmt == "gray16be"
        assert tracks["DEPTH"].metadata["K4A_DEPTH_MODE"] == "NFOV_2X2BINNED"
        assert tracks["COLOR"].codec_context.name == "mjpeg"
        (att,) = [s for s in c.streams if s.type == "attachment"]
        assert att.name == "calibration.json" and json.loads(bytes(att.data))
        assert c.metadata["K4A_START_OFFSET_NS"] == "200000000"


def test_intrinsics_units_and_timestamps(recorded):
    rec = MkvRecording(recorded)
    assert rec.format == "mkv" and len(rec) == 4 and rec.depth_mode == "NFOV_2X2BINNED"
    got = rec.source_intrinsics
    assert (got.width, got.height, got.depth_unit_mm) == (320, 288, 1.0)
    for k in ("fx", "fy", "cx", "cy"):
        assert getattr(got, k) == pytest.approx(getattr(INTR, k), abs=1e-9)
    assert rec.depth_unit_mm == 1.0 and rec.intrinsics_source == "calibration.json"
    np.testing.assert_allclose(rec.timestamps, STAMPS, atol=1e-9)
    assert rec.start_offset_ns == 200_000_000
    assert rec.color_track and not rec.has_color  # the colour camera's track is not read
    want = 1000.0 + np.arange(320, dtype=np.float32)
    for k, frame in enumerate(rec):
        assert frame.index == k and frame.timestamp == pytest.approx(STAMPS[k])
        assert frame.depth_mm.dtype == np.float32 and frame.depth_mm.shape == (288, 320)
        np.testing.assert_array_equal(frame.depth_mm[1], want + 10 * k)
        assert frame.depth_mm[0, 0] == 0 and frame.depth_mm[0, 1] == 258  # big-endian
        assert frame.color is None and frame.flags == ()
    np.testing.assert_array_equal(rec[2].depth_mm, rec[-2].depth_mm)  # backwards: reopened
    assert rec[1].depth_mm[1, 0] == 1010 and rec[3].depth_mm[1, 0] == 1030
    assert "1 mm per count" in rec.summary() and "(calibration.json)" in rec.summary()


def test_the_sdks_calibration_convention():
    """A real raw calibration gives what the Azure Kinect SDK printed for it (NFOV unbinned),
    and the other modes follow its crop and binning table."""
    cal = {"CalibrationInformation": {"Cameras": [
        {"Location": "CALIBRATION_CameraLocationPV0",
         "Intrinsics": {"ModelParameters": [0.5] * 14}},
        {"Location": "CALIBRATION_CameraLocationD0", "SensorWidth": 1024, "SensorHeight": 1024,
         "Intrinsics": {"ModelParameters": RAW_D0,
                        "ModelType": "CALIBRATION_LensDistortionModelBrownConrady"}},
    ]}}  # fmt: skip
    intr, (model, dist) = depth_intrinsics(json.dumps(cal), None, (640, 576))
    for k, v in SDK_NFOV_UNBINNED.items():
        assert getattr(intr, k) == pytest.approx(v, abs=1e-4), k
    assert model.endswith("BrownConrady") and dist[0] == pytest.approx(3.1305770874023438)
    binned, _ = depth_intrinsics(cal, "NFOV_2X2BINNED", (320, 288))
    assert binned.fx == pytest.approx(intr.fx / 2) and binned.cx == pytest.approx(
        (intr.cx + 0.5) / 2 - 0.5
    )
    wide, _ = depth_intrinsics(cal, "WFOV_UNBINNED", (1024, 1024))
    assert wide.cx == pytest.approx(intr.cx + 192) and wide.fy == pytest.approx(intr.fy)
    with pytest.raises(RecordingError, match="NFOV_UNBINNED gives 640x576"):
        depth_intrinsics(cal, "NFOV_UNBINNED", (320, 288))
    bad_ones = ((b"{not json", "not valid JSON"), ({"x": 1}, "no CalibrationInformation"),
                ({"CalibrationInformation": {"Cameras": []}}, "no depth camera"))  # fmt: skip
    for bad, match in bad_ones:
        with pytest.raises(RecordingError, match=match):
            depth_intrinsics(bad, None, (640, 576))
    # round trip of the writer's calibration
    back, _ = depth_intrinsics(azure_calibration(AZURE_KINECT_NFOV), None, (640, 576))
    assert back.fx == pytest.approx(504.0) and back.cx == pytest.approx(319.5)


def test_without_calibration_the_nfov_default_is_used(tmp_path):
    path = write_mkv(tmp_path / "nocal.mkv", _depth(2, AZURE_KINECT_NFOV), depth_mode=None)
    with pytest.warns(MissingIntrinsicsWarning, match="no calibration.json attachment"):
        rec = MkvRecording(path)
    assert rec.source_intrinsics == AZURE_KINECT_NFOV and rec.distortion is None


def test_given_intrinsics_and_depth_unit_override(recorded):
    mine = Intrinsics(width=320, height=288, fx=250.0, fy=250.0, cx=160.0, cy=144.0)
    rec = MkvRecording(recorded, intrinsics=mine)
    assert rec.source_intrinsics == mine and rec.intrinsics_source == "given"
    rec = MkvRecording(recorded, depth_unit_mm=0.5)
    assert rec.depth_unit_mm == 0.5 and rec[0].depth_mm[1, 0] == 500
    with pytest.warns(RecordingWarning, match="this format counts 1 mm"):
        rec = MkvRecording(recorded, intrinsics=Intrinsics(**{**mine.to_dict(),
                                                              "depth_unit_mm": 0.125}))  # fmt: skip
    assert rec.depth_unit_mm == 1.0


@pytest.mark.parametrize("kind", ["empty", "random", "text", "header", "missing", "no_depth",
                                  "bad_calibration"])  # fmt: skip
def test_a_bad_file_is_a_one_line_recording_error(recorded, tmp_path, kind):
    path = tmp_path / "bad.mkv"
    good = recorded.read_bytes()
    rng = np.random.default_rng(0)
    data = {"empty": b"", "random": rng.bytes(4000), "text": b"not a matroska file\n",
            "header": good[:3000]}.get(kind)  # fmt: skip
    if data is not None:
        path.write_bytes(data)
    if kind == "no_depth":  # an 8-bit video track only
        with av.open(str(path), "w", format="matroska") as c:
            s = c.add_stream("ffv1", rate=30)
            s.width, s.height, s.pix_fmt = 32, 24, "gray"
            for p in s.encode(av.VideoFrame.from_ndarray(np.zeros((24, 32), np.uint8), "gray")):
                c.mux(p)
            for p in s.encode():
                c.mux(p)
    if kind == "bad_calibration":
        write_mkv(path, _depth(1), calibration={"CalibrationInformation": {"Cameras": "?"}},
                  depth_mode="NFOV_2X2BINNED")  # fmt: skip
    with pytest.raises(RecordingError) as e:
        MkvRecording(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg


def test_a_file_cut_short_warns_and_reads_what_is_there(recorded, tmp_path):
    path = tmp_path / "cut.mkv"
    data = recorded.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.warns(RecordingWarning, match="seems cut short"):
        rec = MkvRecording(path)
    assert 0 < len(rec) < 4
    assert rec[len(rec) - 1].depth_mm[1, 0] == 1000 + 10 * (len(rec) - 1)


def test_an_unreadable_frame_follows_on_error(recorded, monkeypatch):
    read = MkvRecording._read_raw

    def broken(self, pos):
        if pos == 1:
            raise RecordingError(f"{self.path}: depth frame 1 cannot be decoded (garbled)")
        return read(self, pos)

    monkeypatch.setattr(MkvRecording, "_read_raw", broken)
    with pytest.raises(RecordingError, match="garbled"):
        MkvRecording(recorded)[1]
    rec = MkvRecording(recorded, on_error="skip")
    with pytest.warns(RecordingWarning, match="frame 1 skipped"):
        frames = list(rec)
    assert [f.ok for f in frames] == [True, False, True, True]
    assert frames[1].flags == ("unreadable",) and not frames[1].depth_mm.any()
    assert frames[1].timestamp == pytest.approx(STAMPS[1]) and frames[2].depth_mm[1, 0] == 1020


@pytest.mark.slow
def test_tracked_end_to_end(tmp_path):
    """Two frames of a synthetic recording seen by an Azure Kinect NFOV camera, written as an
    .mkv with its calibration, tracked from the ground truth's first pose like the folder."""
    from jaxhand.io import open_recording
    from jaxhand.synth import make_recording
    from jaxhand.tracker import Tracker, TrackerConfig

    folder = open_recording(make_recording("reach", tmp_path / "reach", first=2,
                                           intrinsics=AZURE_KINECT_NFOV))  # fmt: skip
    depth = np.stack([f.depth_mm.astype(np.uint16) for f in folder])
    path = write_mkv(tmp_path / "reach.mkv", depth, timestamps_s=np.round(folder.timestamps, 3),
                     calibration=azure_calibration(AZURE_KINECT_NFOV))  # fmt: skip
    rec = MkvRecording(path)
    assert len(rec) == 2 and rec.intrinsics.shape == (576, 640)
    for k in ("fx", "fy", "cx", "cy"):
        assert getattr(rec.intrinsics, k) == pytest.approx(getattr(AZURE_KINECT_NFOV, k))
    np.testing.assert_array_equal(rec[0].depth_mm, folder[0].depth_mm)

    gt = folder.groundtruth_keypoints()
    results = {}
    for name, r in (("folder", folder), ("mkv", rec)):
        tracker = Tracker(TrackerConfig.with_hypotheses(4, 2, 9, thesis=True))
        state = tracker.state_from_keypoints(gt[0])
        results[name] = list(tracker.track(r, state=state))
    for a, b in zip(results["folder"], results["mkv"], strict=True):
        assert b.frame == a.frame and b.time == pytest.approx(a.time, abs=1e-3)
        err = np.linalg.norm(b.keypoints - gt[b.position], axis=-1).mean()
        assert err < 15.0, err
        assert np.linalg.norm(b.keypoints - a.keypoints, axis=-1).mean() < 5.0
