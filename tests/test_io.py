"""Tests of jaxhand.io: recording readers (native, folder, TUM, NYU, npz) and the writer."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.io import (
    NYU_KINECT,
    SR305,
    TUM_FR1,
    Frame,
    GapWarning,
    MissingIntrinsicsWarning,
    RecordingError,
    RecordingWriter,
    UnreadableFrameWarning,
    open_recording,
    write_npz,
    write_recording,
)

H, W = 48, 64
SMALL = Intrinsics(width=W, height=H, fx=60.0, fy=61.0, cx=31.5, cy=23.5)


def shared_data() -> Path:
    env = os.environ.get("JAXHAND_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def data_dir(name: str) -> Path:
    d = shared_data() / name
    if not d.exists():
        pytest.skip(f"real data {d} not present (shared data folder; set JAXHAND_SHARED_DATA)")
    return d


def make_frames(n: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(300.0, 1500.0, size=(n, H, W))
    depth[:, :5, :5] = 0.0  # no data
    color = rng.integers(0, 256, size=(n, H, W, 3), dtype=np.uint8)
    times = 0.5 + np.arange(n) * 0.04
    return depth, color, times


def make_native(folder: Path, n: int = 4, *, with_extras: bool = True, indices=None):
    depth, color, times = make_frames(n)
    indices = list(range(n)) if indices is None else indices
    with RecordingWriter(folder, SMALL) as w:
        for k in range(n):
            w.write(depth[k], color[k], timestamp=times[k], index=indices[k])
        if with_extras:
            w.write_init(np.arange(63.0).reshape(21, 3) + 100.0, frame=indices[1])
            w.write_groundtruth("keypoints", np.full((n, 21, 3), 7.5))
    return depth, color, times


# ----------------------------------------------------------------------------- native folder


def test_native_round_trip(tmp_path):
    rec_dir = tmp_path / "rec"
    depth, color, times = make_native(rec_dir)
    rec = open_recording(rec_dir)
    assert rec.format == "native"
    assert len(rec) == 4 and rec.indices == [0, 1, 2, 3] and rec.gaps == []
    assert rec.has_color
    assert rec.intrinsics == SMALL
    frames = list(rec)
    for k, f in enumerate(frames):
        assert isinstance(f, Frame) and f.index == k and f.flags == ()
        assert f.depth_mm.dtype == np.float32 and f.depth_mm.shape == (H, W)
        np.testing.assert_array_equal(f.depth_mm, np.rint(depth[k]))
        assert f.color.dtype == np.uint8
        np.testing.assert_array_equal(f.color, color[k])
        assert f.timestamp == times[k]
        assert f.depth_path == str(rec_dir / "depth" / f"{k:06d}.png")
    assert rec[-1].index == 3
    np.testing.assert_array_equal(rec[-1].depth_mm, frames[3].depth_mm)
    with pytest.raises(IndexError):
        rec[4]
    init = rec.init
    assert init["frame"] == 1
    np.testing.assert_array_equal(init["keypoints_mm"], np.arange(63.0).reshape(21, 3) + 100.0)
    gt = rec.groundtruth_keypoints()
    assert isinstance(gt, np.memmap) and gt.shape == (4, 21, 3) and np.all(gt == 7.5)
    s = rec.summary()
    for text in (
        "native",
        "4 (numbers 0..3)",
        "64x48",
        "fx=60",
        "colour:       yes",
        "gaps:         none",
    ):
        assert text in s
    assert "depth range:  300..1499 mm in frame 0" in s


def test_colour_is_stored_rgb_on_disk(tmp_path):
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0] = 200  # red
    with RecordingWriter(tmp_path / "rec", SMALL) as w:
        w.write(np.full((H, W), 500.0), rgb)
    on_disk = cv2.imread(str(tmp_path / "rec" / "color" / "000000.png"))  # BGR
    assert on_disk[0, 0].tolist() == [0, 0, 200]
    assert open_recording(tmp_path / "rec")[0].color[0, 0].tolist() == [200, 0, 0]
    raw = cv2.imread(str(tmp_path / "rec" / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw[0, 0] == 500


def test_timestamps_default_to_index_over_fps(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 3, with_extras=False)
    (rec_dir / "timestamps.csv").unlink()
    rec = open_recording(rec_dir, fps=10.0)
    assert [f.timestamp for f in rec] == [0.0, 0.1, 0.2]
    assert rec.init is None and rec.groundtruth_keypoints() is None


def test_interrupted_write_keeps_written_frames(tmp_path):
    rec_dir = tmp_path / "rec"
    depth, _, _ = make_frames(3)
    with pytest.raises(RuntimeError), RecordingWriter(rec_dir, SMALL) as w:
        w.write(depth[0])
        w.write(depth[1])
        raise RuntimeError("camera unplugged")
    (rec_dir / "depth" / ".000002.png.tmp").write_bytes(b"\x89PNG half")  # a half-written file
    rec = open_recording(rec_dir)
    assert rec.indices == [0, 1] and not rec.has_color
    assert [f.timestamp for f in rec] == [0.0, 1 / 30]


def test_writer_refuses_existing_recording_unless_overwrite(tmp_path):
    make_native(tmp_path / "rec", 2, with_extras=False)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        RecordingWriter(tmp_path / "rec", SMALL)
    with RecordingWriter(tmp_path / "rec", SMALL, overwrite=True) as w:
        w.write(np.zeros((H, W)))
    assert len(open_recording(tmp_path / "rec")) == 1


def test_writer_rejects_bad_frames(tmp_path):
    with RecordingWriter(tmp_path / "rec", SMALL) as w:
        with pytest.raises(ValueError, match=r"\(48, 64\)"):
            w.write(np.zeros((10, 10)))
        with pytest.raises(ValueError, match="16 bits"):
            w.write(np.full((H, W), 70000.0))
        with pytest.raises(ValueError, match="uint8"):
            w.write(np.zeros((H, W)), np.zeros((H, W, 3), np.float32))
        w.write(np.zeros((H, W)), index=5)
        with pytest.raises(ValueError, match="greater than the last"):
            w.write(np.zeros((H, W)), index=5)
        with pytest.raises(RecordingError, match="21 x 3"):
            w.write_init(np.zeros((20, 3)))


def test_write_recording_converts_a_recording(tmp_path):
    make_native(tmp_path / "a", 3)
    src = open_recording(tmp_path / "a")
    write_recording(tmp_path / "b", src, src.intrinsics, init=src.init,
                    groundtruth=src.groundtruth_keypoints())  # fmt: skip
    dst = open_recording(tmp_path / "b")
    assert dst.indices == src.indices and dst.init["frame"] == src.init["frame"]
    for a, b in zip(src, dst, strict=True):
        np.testing.assert_array_equal(a.depth_mm, b.depth_mm)
        np.testing.assert_array_equal(a.color, b.color)
        assert a.timestamp == b.timestamp
    np.testing.assert_array_equal(dst.groundtruth_keypoints(), src.groundtruth_keypoints())


# ----------------------------------------------------------------------------- bad input


def test_missing_camera_json_warns_and_uses_kinect_default(tmp_path):
    rec_dir = tmp_path / "rec"
    with RecordingWriter(rec_dir, KINECT_V1) as w:
        w.write(np.full(KINECT_V1.shape, 800.0))
    (rec_dir / "camera.json").unlink()
    with pytest.warns(MissingIntrinsicsWarning, match=r"rec: no camera.json.*Kinect v1.*fx=fy=525"):
        rec = open_recording(rec_dir)
    assert rec.intrinsics == KINECT_V1
    assert rec[0].depth_mm[0, 0] == 800.0


def test_missing_camera_json_small_images_scale_the_default(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 1, with_extras=False)
    (rec_dir / "camera.json").unlink()
    with pytest.warns(MissingIntrinsicsWarning, match=r"fx=fy=525.*scaled by 0.1") as rec_w:
        rec = open_recording(rec_dir)
    assert len(rec_w) == 1  # warned once
    assert (rec.intrinsics.width, rec.intrinsics.height) == (W, H)
    assert rec.intrinsics.fx == pytest.approx(52.5)


def test_camera_json_size_mismatch_is_an_error(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 1, with_extras=False)
    KINECT_V1.save(rec_dir / "camera.json")
    with pytest.raises(RecordingError, match=r"rec: images are 64x48 but .*camera.json.*640x480"):
        open_recording(rec_dir)


def test_8bit_depth_png_is_an_error_naming_file_and_dtype(tmp_path):
    rec_dir = tmp_path / "rec"
    (rec_dir / "depth").mkdir(parents=True)
    SMALL.save(rec_dir / "camera.json")
    cv2.imwrite(str(rec_dir / "depth" / "000000.png"), np.full((H, W), 90, np.uint8))
    with pytest.raises(RecordingError, match=r"000000\.png: depth must be a 16-bit.*uint8"):
        open_recording(rec_dir)


def test_colour_and_depth_of_different_sizes(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 2, with_extras=False)
    cv2.imwrite(str(rec_dir / "color" / "000001.png"), np.zeros((32, 32, 3), np.uint8))
    rec = open_recording(rec_dir)
    rec[0]
    pattern = r"colour .*color/000001\.png is 32x32 but depth .*depth/000001\.png is 64x48"
    with pytest.raises(RecordingError, match=pattern):
        rec[1]
    skipping = open_recording(rec_dir, on_error="skip")
    with pytest.warns(UnreadableFrameWarning, match="keeps its depth"):
        f = skipping[1]
    assert f.color is None and f.flags == ("color_unreadable",) and f.depth_mm.any()


def test_gaps_are_reported_and_indices_stay_true(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 6, with_extras=False, indices=[0, 1, 2, 5, 6, 9])
    with pytest.warns(GapWarning, match=r"rec: frame numbering has gaps: missing 3-4, 7-8"):
        rec = open_recording(rec_dir)
    assert rec.gaps == [(3, 4), (7, 8)]
    assert rec.indices == [0, 1, 2, 5, 6, 9]
    assert [f.index for f in rec] == [0, 1, 2, 5, 6, 9]
    assert "gaps:         3-4, 7-8" in rec.summary()


def test_truncated_png_raises_or_is_skipped(tmp_path):
    rec_dir = tmp_path / "rec"
    depth, _, _ = make_native(rec_dir, 3, with_extras=False)
    bad = rec_dir / "depth" / "000001.png"
    bad.write_bytes(bad.read_bytes()[:60])
    rec = open_recording(rec_dir)
    with pytest.raises(RecordingError, match=r"depth/000001\.png: unreadable image"):
        list(rec)
    rec = open_recording(rec_dir, on_error="skip")
    with pytest.warns(UnreadableFrameWarning, match=r"000001\.png.*frame 1 skipped"):
        frames = list(rec)
    assert [f.flags for f in frames] == [(), ("unreadable",), ()]
    assert not frames[1].depth_mm.any() and frames[1].depth_mm.shape == (H, W)
    assert frames[1].depth_path == str(bad) and not frames[1].ok
    np.testing.assert_array_equal(frames[2].depth_mm, np.rint(depth[2]))


def test_unknown_layout_names_path_and_what_was_looked_for(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(ValueError, match=r"unknown recording layout.*depth/.*depth\.txt.*\.npz"):
        open_recording(tmp_path)
    with pytest.raises(FileNotFoundError, match="nothing_here"):
        open_recording(tmp_path / "nothing_here")


def test_bad_init_and_groundtruth(tmp_path):
    rec_dir = tmp_path / "rec"
    make_native(rec_dir, 2)
    (rec_dir / "init.json").write_text(json.dumps({"frame": 0, "keypoints_mm": [[0, 0, 0]] * 20}))
    with pytest.raises(RecordingError, match=r"init\.json: 'keypoints_mm' must be 21 x 3"):
        open_recording(rec_dir)
    (rec_dir / "init.json").write_text(json.dumps({"frame": "0", "keypoints_mm": []}))
    with pytest.raises(RecordingError, match=r"init\.json: 'frame' must be an integer"):
        open_recording(rec_dir)
    (rec_dir / "init.json").unlink()
    np.save(rec_dir / "groundtruth" / "keypoints.npy", np.zeros((3, 21, 3)))
    with pytest.raises(RecordingError, match=r"keypoints\.npy: keypoints have 3 rows.*2 frames"):
        open_recording(rec_dir).groundtruth_keypoints()


# ----------------------------------------------------------------------------- TUM RGB-D


def test_tum_folder(tmp_path):
    (tmp_path / "depth").mkdir()
    (tmp_path / "rgb").mkdir()
    h, w = TUM_FR1.height, TUM_FR1.width
    d_ts = [1305031102.160407, 1305031102.194330, 1305031102.260000]
    c_ts = [1305031102.175304, 1305031102.211214, 1305031102.300000]  # last one too far
    d_lines, c_lines = ["# depth maps", "# timestamp filename"], ["# color images"]
    for k, (td, tc) in enumerate(zip(d_ts, c_ts, strict=True)):
        cv2.imwrite(str(tmp_path / "depth" / f"{td:.6f}.png"), np.full((h, w), 5000 + k, np.uint16))
        cv2.imwrite(
            str(tmp_path / "rgb" / f"{tc:.6f}.png"), np.full((h, w, 3), (k, 0, 255), np.uint8)
        )
        d_lines.append(f"{td:.6f} depth/{td:.6f}.png")
        c_lines.append(f"{tc:.6f} rgb/{tc:.6f}.png")
    (tmp_path / "depth.txt").write_text("\n".join(d_lines) + "\n")
    (tmp_path / "rgb.txt").write_text("\n".join(c_lines) + "\n")
    rec = open_recording(tmp_path)
    assert rec.format == "tum" and len(rec) == 3 and rec.has_color
    assert rec.intrinsics == dataclasses.replace(TUM_FR1, depth_unit_mm=1.0)
    assert rec.depth_unit_mm == 0.2
    frames = list(rec)
    assert frames[0].depth_mm[0, 0] == 1000.0  # 5000 counts = 1 m
    assert frames[1].depth_mm[0, 0] == pytest.approx(1000.2)
    assert [f.timestamp for f in frames] == d_ts
    # nearest colour: depth 0 -> rgb 0 (15 ms), depth 1 -> rgb 1 (17 ms), depth 2 -> none (40 ms)
    assert frames[0].color[0, 0].tolist() == [255, 0, 0]  # stored BGR (0, 0, 255) -> RGB
    assert frames[1].color[0, 0].tolist() == [255, 0, 1]
    assert frames[2].color is None and frames[2].flags == ("missing_color",)
    bad = tmp_path / "depth.txt"
    bad.write_text(bad.read_text() + "1305031102.3\n")
    with pytest.raises(RecordingError, match=r"depth\.txt, line 6: expected 'timestamp filename'"):
        open_recording(tmp_path)


# ----------------------------------------------------------------------------- NYU


def nyu_encode(depth_mm: np.ndarray) -> np.ndarray:
    """Depth (mm) -> NYU PNG pixels in OpenCV's BGR order: B = low byte, G = high byte, R = 0."""
    d = depth_mm.astype(np.uint16)
    return np.stack([d & 0xFF, d >> 8, np.zeros_like(d)], axis=-1).astype(np.uint8)


def test_nyu_synthetic_decoding(tmp_path):
    h, w = NYU_KINECT.height, NYU_KINECT.width
    depth = np.tile(np.linspace(0, 4000, w).astype(np.uint16), (h, 1))
    for k in (1, 2, 4):
        cv2.imwrite(str(tmp_path / f"depth_1_{k:07d}.png"), nyu_encode(depth + k))
        cv2.imwrite(str(tmp_path / f"rgb_1_{k:07d}.png"), np.zeros((h, w, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "depth_2_0000001.png"), nyu_encode(depth))  # another camera
    with pytest.warns(GapWarning, match="missing 3"):
        rec = open_recording(tmp_path)
    assert rec.format == "nyu" and rec.indices == [1, 2, 4] and rec.has_color
    assert rec.intrinsics == NYU_KINECT
    f = rec[-1]
    np.testing.assert_array_equal(f.depth_mm, (depth + 4).astype(np.float32))
    assert f.timestamp == pytest.approx(4 / 30)
    one = open_recording(tmp_path / "depth_2_0000001.png")
    assert one.indices == [1] and not one.has_color
    cv2.imwrite(str(tmp_path / "depth_3_0000001.png"), depth)  # 16-bit: not NYU-encoded
    with pytest.raises(RecordingError, match=r"depth_3_0000001\.png: NYU depth must be an 8-bit"):
        open_recording(tmp_path / "depth_3_0000001.png")


def test_nyu_real_frame():
    d = data_dir("nyu_test_frame1")
    rec = open_recording(d)
    assert rec.format == "nyu" and rec.indices == [1] and rec.has_color
    f = rec[0]
    valid = f.depth_mm[f.depth_mm > 0]
    assert abs(valid.min() - 731) <= 5 and abs(valid.max() - 2001) <= 5
    assert f.color.shape == (480, 640, 3)
    assert "731..2001 mm" in rec.summary()


# ----------------------------------------------------------------------------- SR305 / flat folder


def test_sr305_real_sequence_with_intrinsics_override():
    d = data_dir("sr305_lada_custom") / "20210326-230536"
    rec = open_recording(d, intrinsics=SR305)
    assert rec.format == "folder" and not rec.has_color
    assert rec.indices == [30, 50, 70, 90, 110, 130, 150, 170]
    assert rec.gaps == [] and rec.index_step == 20
    assert rec.depth_unit_mm == 0.125 and rec.intrinsics.fx == 476.007
    f = rec[0]
    assert f.index == 30 and f.timestamp == pytest.approx(1.0)
    assert np.median(f.depth_mm[f.depth_mm > 0]) == pytest.approx(733.125)  # SOURCE.md: ~733 mm
    same = open_recording(d, intrinsics=dataclasses.replace(SR305, depth_unit_mm=1.0),
                          depth_unit_mm=0.125)  # fmt: skip
    np.testing.assert_array_equal(same[0].depth_mm, f.depth_mm)


def test_sr305_real_sequence_with_a_gap():
    d = data_dir("sr305_lada_custom") / "20210326-231615"
    with pytest.warns(GapWarning, match=r"numbering step 20\): missing 120 \(1 frame\)"):
        rec = open_recording(d, intrinsics=SR305)
    assert rec.gaps == [(120, 120)] and len(rec) == 11


def test_flat_folder_without_camera_json_warns(tmp_path):
    for k in (0, 1):
        cv2.imwrite(str(tmp_path / f"{k}.png"), np.full((480, 640), 8000, np.uint16))
    with pytest.warns(MissingIntrinsicsWarning, match="no camera.json"):
        rec = open_recording(tmp_path, depth_unit_mm=0.125)
    assert rec.format == "folder" and rec[1].depth_mm[0, 0] == 1000.0
    with pytest.raises(RecordingError, match=r"images are 640x480 but the intrinsics \(given\)"):
        open_recording(tmp_path, intrinsics=SMALL)


# ----------------------------------------------------------------------------- npz


@pytest.mark.parametrize("compress", [False, True])
def test_npz_round_trip(tmp_path, compress):
    make_native(tmp_path / "rec", 4)
    src = open_recording(tmp_path / "rec")
    out = write_npz(tmp_path / "rec.npz", src, src.intrinsics, compress=compress, init=src.init,
                    groundtruth_keypoints=src.groundtruth_keypoints())  # fmt: skip
    rec = open_recording(out)
    assert rec.format == "npz" and rec.has_color and rec.intrinsics == SMALL
    assert rec.indices == src.indices and rec.init["frame"] == 1
    for a, b in zip(src, rec, strict=True):
        np.testing.assert_array_equal(a.depth_mm, b.depth_mm)
        np.testing.assert_array_equal(a.color, b.color)
        assert a.timestamp == b.timestamp and a.index == b.index
    np.testing.assert_array_equal(rec[2].depth_mm, src[2].depth_mm)  # random access
    np.testing.assert_array_equal(rec.groundtruth_keypoints(), src.groundtruth_keypoints())
    rec.close()


def test_npz_plain_arrays_with_intrinsic_keys(tmp_path):
    depth, color, times = make_frames(3)
    path = tmp_path / "plain.npz"
    np.savez(path, depth=depth.astype(np.float32), fx=500.0, fy=501.0, cx=31.0, cy=23.0)
    rec = open_recording(path)
    assert rec.intrinsics == Intrinsics(W, H, 500.0, 501.0, 31.0, 23.0)
    assert not rec.has_color and [f.timestamp for f in rec] == [0.0, 1 / 30, 2 / 30]
    np.testing.assert_allclose(rec[1].depth_mm, depth[1], rtol=1e-6)
    np.savez_compressed(path, depth=depth.astype(np.uint16), color=color, timestamps=times,
                        camera=json.dumps(dataclasses.asdict(SMALL)))  # fmt: skip
    rec = open_recording(path)
    assert rec.has_color and rec.intrinsics == SMALL
    np.testing.assert_array_equal(rec[-1].color, color[-1])
    np.savez(path, depth=depth)
    with pytest.warns(MissingIntrinsicsWarning, match=r"plain\.npz: no intrinsics"):
        open_recording(path)
    np.savez(path, depth=depth, color=color[:, :10])
    with pytest.raises(RecordingError, match=r"plain\.npz: 'color' must be uint8"):
        open_recording(path)
    np.savez(path, frames=depth)
    with pytest.raises(RecordingError, match=r"plain\.npz: no 'depth' array"):
        open_recording(path)


# ----------------------------------------------------------------------------- one folder per frame


def make_perframe(root: Path, names=("1", "2", "3"), colour=("color.png", "rgb.png", None)):
    depth, color, _ = make_frames(len(names))
    for k, name in enumerate(names):
        (root / name).mkdir(parents=True)
        cv2.imwrite(str(root / name / "depth.png"), np.rint(depth[k]).astype(np.uint16))
        if colour[k % len(colour)]:
            cv2.imwrite(str(root / name / colour[k % len(colour)]), color[k][..., ::-1])
        (root / name / "mask.png").write_bytes(b"ignored")
    SMALL.save(root / "camera.json")
    return depth, color


def test_one_folder_per_frame(tmp_path):
    depth, color = make_perframe(tmp_path / "rec")
    (tmp_path / "rec" / "init.json").write_text(
        json.dumps({"frame": 2, "keypoints_mm": np.ones((21, 3)).tolist()})
    )
    rec = open_recording(tmp_path / "rec")
    assert rec.format == "perframe" and rec.indices == [1, 2, 3] and rec.has_color
    assert rec.intrinsics == SMALL and rec.init["frame"] == 2
    frames = list(rec)
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(f.depth_mm, np.rint(depth[k]))
        assert f.depth_path == str(tmp_path / "rec" / str(k + 1) / "depth.png")
    np.testing.assert_array_equal(frames[0].color, color[0])  # color.png
    np.testing.assert_array_equal(frames[1].color, color[1])  # rgb.png
    assert frames[2].color is None and frames[2].flags == ("missing_color",)
    assert "perframe" in rec.summary()


def test_one_folder_per_frame_named_otherwise_is_sorted_naturally(tmp_path):
    make_perframe(tmp_path / "rec", names=("10", "2", "_4", "_10", "b"), colour=(None,))
    rec = open_recording(tmp_path / "rec")
    order = [Path(rec[i].depth_path).parent.name for i in range(len(rec))]
    assert order == ["2", "10", "_4", "_10", "b"] and rec.indices == [0, 1, 2, 3, 4]
    assert not rec.has_color
    with pytest.warns(GapWarning):  # integer names are frame numbers
        assert open_recording(_numbered(tmp_path)).indices == [1, 2, 5]


def _numbered(tmp_path):
    make_perframe(tmp_path / "numbered", names=("5", "2", "1"), colour=(None,))
    return tmp_path / "numbered"


def test_one_folder_per_frame_truncated_depth_is_skipped(tmp_path):
    make_perframe(tmp_path / "rec")
    p = tmp_path / "rec" / "2" / "depth.png"
    p.write_bytes(p.read_bytes()[:40])
    with pytest.raises(RecordingError, match="2/depth.png"):
        open_recording(tmp_path / "rec")[1]
    with pytest.warns(UnreadableFrameWarning):
        frames = list(open_recording(tmp_path / "rec", on_error="skip"))
    assert [f.ok for f in frames] == [True, False, True]


def test_hmodel_real_frames_one_folder_each():
    d = data_dir("hmodel_realsense_andrii")
    from jaxhand.io import CameraSpec

    spec = CameraSpec(fx=287.26, fy=287.26, cx=160.0, cy=120.0)
    rec = open_recording(d, intrinsics=spec)
    assert rec.format == "perframe" and len(rec) == 11 and rec.has_color
    assert rec.intrinsics.shape == (240, 320) and rec.intrinsics.fx == 287.26
    f = rec[0]
    assert f.color.shape == (240, 320, 3) and 200 < f.depth_mm[f.depth_mm > 0].min() < 400


@pytest.mark.parametrize(("suffix", "extra"), [(".bag", "realsense"), (".mkv", "azure")])
def test_bag_and_mkv_need_their_extra(tmp_path, monkeypatch, suffix, extra):
    """``.bag`` and ``.mkv`` are registered; their readers are imported only when one is opened,
    and a missing dependency is a one-line error naming the pip extra."""
    import sys

    from jaxhand.io import detect_format

    p = tmp_path / f"rec{suffix}"
    p.write_bytes(b"")
    assert detect_format(p) == (suffix[1:], p)
    if suffix == ".bag":  # the ROS 2 bag of librealsense >= 2.57
        (tmp_path / "rec.db3").write_bytes(b"")
        assert detect_format(tmp_path / "rec.db3")[0] == "bag"
    module = {".bag": "jaxhand.io.bag", ".mkv": "jaxhand.io.mkv"}[suffix]
    monkeypatch.setitem(sys.modules, module, None)  # as if absent
    with pytest.raises(RecordingError, match=rf"pip install 'jaxhand\[{extra}\]'"):
        open_recording(p)


# ----------------------------------------------------------------------------- which hand


def test_keypoints_tell_a_left_hand_from_a_right_one():
    import jax.numpy as jnp

    from jaxhand import hand as H
    from jaxhand.io.keypoints import keypoints_hand
    from jaxhand.rotations import exp_so3

    angles = np.zeros((15, 3))
    angles[:, 0] = 0.3  # a relaxed hand: every joint a little flexed
    rng = np.random.default_rng(0)
    for side in ("right", "left"):
        shape = H.HandShape.default(handedness=side)
        for _ in range(3):  # any orientation and place
            R = exp_so3(jnp.asarray(rng.normal(size=3)))
            pose = H.KinematicPose(jnp.asarray(rng.uniform(-200, 200, 3)), R, jnp.asarray(angles))
            kp = np.asarray(H.forward_keypoints(pose, shape))
            assert keypoints_hand(kp) == side
            mirrored = kp * np.array([-1.0, 1.0, 1.0])  # a mirror makes the other hand
            assert keypoints_hand(mirrored) == ("left" if side == "right" else "right")
    flat = np.array(H.forward_keypoints(H.KinematicPose(jnp.zeros(3), jnp.eye(3),
                                                        jnp.zeros((15, 3))), shape))  # fmt: skip
    flat[:, 2] = 0.0  # drawn in a plane: its own mirror image
    assert keypoints_hand(flat) is None
    assert keypoints_hand(np.full((21, 3), np.nan)) is None


def test_init_json_may_name_the_hand(tmp_path):
    from jaxhand.io.keypoints import parse_init

    kp = np.ones((21, 3)).tolist()
    assert parse_init({"frame": 0, "keypoints_mm": kp, "hand": "left"}, "x")["hand"] == "left"
    with pytest.raises(RecordingError, match="'hand' must be"):
        parse_init({"frame": 0, "keypoints_mm": kp, "hand": "L"}, "x")
