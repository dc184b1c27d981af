"""Exports of a result folder (NWB, DeepLabCut, wide CSV) read back equal to the folder."""

import csv
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from jaxhand import export as E
from jaxhand import hand as H
from jaxhand.camera import KINECT_V1, project
from jaxhand.results import (
    ANGLE_FILE_COLUMNS,
    ARM_COLUMNS,
    CONFIDENCE_COLUMNS,
    KEYPOINT_COLUMNS,
    ResultWriter,
)
from jaxhand.run import QUALITY_FILE_COLUMNS

N = 6
FIRST_FRAME = 10
LOST, NO_DATA = 3, 4  # positions flagged lost / without data


def _quality(i):
    q = {c: 0.0 for c in QUALITY_FILE_COLUMNS}
    q |= {"n_points": 900 - i, "outlier_share": 0.05 * i, "mean_residual_mm": 2.5 + i,
          "host_ms": 12.0, "device_ms": 30.0, "fit_score": 0.8, "segment_flags": "",
          "frame_flags": "missing_color" if i == 2 else "", "lost": i == LOST,
          "low_quality": i in (LOST, NO_DATA), "no_data": i == NO_DATA}  # fmt: skip
    return q


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A 6-frame result folder: a rest-pose right hand moving across the image."""
    out = tmp_path_factory.mktemp("run") / "trial01"
    shape = H.HandShape.default()
    rest = np.asarray(H.keypoints(H.forward(H.KinematicPose.rest(), shape), shape), float)
    rng = np.random.default_rng(0)
    with ResultWriter(out, N, quality_columns=QUALITY_FILE_COLUMNS) as w:
        w.update_run(
            recording="/data/trial01", format="folder", fps=30.0,
            intrinsics=KINECT_V1.to_dict(), camera=KINECT_V1.to_dict(),
            camera_source="camera.json", handedness="right",
            shape=shape.to_dict(),
            versions={"jaxhand": "0.1.0"},
        )  # fmt: skip
        for i in range(N):
            kp = rest + np.array([4.0 * i, -2.0 * i, 3.0 * i]) + rng.normal(0, 0.5, (21, 3))
            conf = rng.uniform(0.2, 1.0, 21)
            conf[0] = np.nan if i == 1 else conf[0]  # an unknown confidence
            conf = np.zeros(21) if i == LOST else conf
            w.write(i, FIRST_FRAME + i, (FIRST_FRAME + i) / 30, centre=np.zeros((16, 3)),
                    rotation=np.broadcast_to(np.eye(3), (16, 3, 3)), keypoints=kp,
                    angles=rng.uniform(-0.5, 0.5, (15, 3)),
                    arm=[[-50.0, -300, 900 + i], [0, 0, 700], [0, 150 + i, 600]],
                    quality=_quality(i), confidence=conf)  # fmt: skip
    return out


def _table(path):
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    cols = {h: np.array([float(r[j]) if r[j] else np.nan for r in rows[1:]])
            for j, h in enumerate(header)}  # fmt: skip
    return header, cols


# ----------------------------------------------------------------------------- NWB


def test_nwb_reads_back_as_the_folder(result):
    pynwb = pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    path = E.to_nwb(result, subject_id="P01", sex="F", age="P34Y")
    assert path == result / "export" / "trial01.nwb"
    _, kp = _table(result / "keypoints.csv")
    _, ang = _table(result / "angles.csv")
    _, arm = _table(result / "arm.csv")
    with pynwb.NWBHDF5IO(str(path), mode="r", load_namespaces=True) as io:
        nwb = io.read()
        behavior = nwb.processing["behavior"]
        pose = behavior["PoseEstimation"]
        assert pose.source_software == "jaxhand" and pose.source_software_version == "0.1.0"
        assert sorted(pose.pose_estimation_series) == sorted(H.KEYPOINT_NAMES)  # read: by name
        for name in H.KEYPOINT_NAMES:
            s = pose.pose_estimation_series[name]
            assert s.unit == "meters" and s.conversion == pytest.approx(1e-3)
            xyz = np.stack([kp[f"{name}_{c}"] for c in "xyz"], axis=-1)
            np.testing.assert_allclose(s.data[:], xyz, rtol=1e-6)  # mm, as stored
            np.testing.assert_allclose(s.timestamps[:], kp["time"], rtol=1e-12)
            np.testing.assert_allclose(s.confidence[:], kp[f"{name}_confidence"], rtol=1e-6)
        assert np.isnan(pose.pose_estimation_series["wrist"].confidence[1])
        assert (pose.pose_estimation_series["index_tip"].confidence[LOST]) == 0.0
        skeleton = behavior["Skeletons"]["right_hand"]
        assert pose.skeleton is skeleton and skeleton.subject is nwb.subject
        assert len(skeleton.nodes) == 21 and list(skeleton.nodes[:]) == list(H.KEYPOINT_NAMES)
        assert skeleton.edges.shape == (20, 2)
        np.testing.assert_array_equal(skeleton.edges[:], H.BONES)
        camera = pose.device
        assert camera.name == "camera" and '"fx": 525.0' in camera.description
        np.testing.assert_allclose(camera.intrinsic_matrix[:],
                                   [[525, 0, 319.5], [0, 525, 239.5], [0, 0, 1]])  # fmt: skip
        angles = behavior["joint_angles"]
        assert sorted(angles.time_series) == sorted(ANGLE_FILE_COLUMNS)
        for name in ANGLE_FILE_COLUMNS:
            assert angles[name].unit == "radians"
            np.testing.assert_allclose(angles[name].data[:], ang[name], rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(angles[name].timestamps[:], kp["time"])
        for p in ("shoulder", "elbow", "wrist"):
            xyz = np.stack([arm[f"{p}_{c}"] for c in "xyz"], axis=-1)
            np.testing.assert_allclose(behavior["arm"][p].data[:], xyz, rtol=1e-6)
        quality = behavior["tracking_quality"]
        np.testing.assert_array_equal(quality["lost"].data[:], np.arange(N) == LOST)
        np.testing.assert_array_equal(quality["no_data"].data[:], np.arange(N) == NO_DATA)
        assert "frame_flags" not in quality.time_series  # text, not a series
        assert quality["mean_residual_mm"].conversion == pytest.approx(1e-3)
        table = behavior["hand_shape"].to_dataframe()
        np.testing.assert_allclose(table["length"], H.HandShape.default().lengths, rtol=1e-6)
        assert nwb.subject.subject_id == "P01" and "right" in nwb.subject.description
        assert nwb.session_start_time.tzinfo is not None
    nwbinspector = pytest.importorskip("nwbinspector")
    bad = (nwbinspector.Importance.CRITICAL, nwbinspector.Importance.PYNWB_VALIDATION,
           nwbinspector.Importance.ERROR)  # fmt: skip
    messages = [m for m in nwbinspector.inspect_nwbfile(nwbfile_path=path) if m is not None]
    assert not [m for m in messages if m.importance in bad], messages


def test_movement_reads_the_nwb(result, tmp_path):
    pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    load_poses = pytest.importorskip("movement.io.load_poses")
    path = E.to_nwb(result, tmp_path / "x.nwb")
    ds = load_poses.from_nwb_file(path)
    _, kp = _table(result / "keypoints.csv")
    assert ds.sizes["time"] == N and ds.sizes["space"] == 3
    wrist = ds.position.sel(keypoints="wrist").isel(individuals=0).values
    np.testing.assert_allclose(wrist, np.stack([kp[f"wrist_{c}"] for c in "xyz"], -1), rtol=1e-6)


# ----------------------------------------------------------------------------- DeepLabCut


def test_dlc_files_read_by_movement(result):
    load_poses = pytest.importorskip("movement.io.load_poses")
    paths = E.to_dlc(result)
    assert paths[0] == result / "export" / "trial01_dlc.csv"
    _, kp = _table(result / "keypoints.csv")
    xyz = np.stack([kp[c] for c in KEYPOINT_COLUMNS], -1).reshape(N, 21, 3)
    conf = np.stack([kp[c] for c in CONFIDENCE_COLUMNS], -1)
    uv = project(xyz, KINECT_V1)
    assert ((uv > 0) & (uv < [640, 480])).all()  # in the image: a real projection
    for path in paths:
        ds = load_poses.from_dlc_file(path, fps=30)
        assert ds.sizes["time"] == N and ds.sizes["individuals"] == 1
        assert list(ds.keypoints.values) == list(H.KEYPOINT_NAMES)
        pos = ds.position.isel(individuals=0).transpose("time", "keypoints", "space").values
        np.testing.assert_allclose(pos, uv, rtol=1e-12)
        c = ds.confidence.isel(individuals=0).transpose("time", "keypoints").values
        np.testing.assert_allclose(c, conf, rtol=1e-12)  # NaN where unknown, 0 when lost
        assert np.isnan(c[1, 0]) and (c[LOST] == 0).all()
    if len(paths) == 2:
        pd = pytest.importorskip("pandas")
        df = pd.read_hdf(paths[1], key="df_with_missing")
        assert list(df.index) == list(range(FIRST_FRAME, FIRST_FRAME + N))
        assert df.columns.names == ["scorer", "bodyparts", "coords"]


def test_dlc_without_h5(result, tmp_path):
    paths = E.to_dlc(result, tmp_path / "pose.h5", h5=False)
    assert paths == [tmp_path / "pose.csv"]
    with paths[0].open() as f:
        head = [next(f).split(",")[0] for _ in range(4)]
    assert head == ["scorer", "bodyparts", "coords", str(FIRST_FRAME)]


# ----------------------------------------------------------------------------- wide CSV


def test_csv_round_trips(result, tmp_path):
    path = E.to_csv(result, tmp_path / "wide.csv")
    header, wide = _table(path)
    arm_points = [c for c in ARM_COLUMNS if c != "elbow_flexion"]
    assert header == ["frame", "time", *KEYPOINT_COLUMNS, *CONFIDENCE_COLUMNS,
                      *ANGLE_FILE_COLUMNS, *(f"arm_{c}" for c in arm_points),
                      "lost", "low_quality", "no_data"]  # fmt: skip
    _, kp = _table(result / "keypoints.csv")
    _, ang = _table(result / "angles.csv")
    _, arm = _table(result / "arm.csv")
    for c in ("frame", "time", *KEYPOINT_COLUMNS, *CONFIDENCE_COLUMNS):
        np.testing.assert_array_equal(wide[c], kp[c], err_msg=c)
    for c in ANGLE_FILE_COLUMNS:
        np.testing.assert_array_equal(wide[c], ang[c], err_msg=c)
    for c in arm_points:  # prefixed: the arm's wrist_x is not the hand's wrist_x keypoint
        np.testing.assert_array_equal(wide[f"arm_{c}"], arm[c], err_msg=c)
    np.testing.assert_array_equal(wide["lost"], np.arange(N) == LOST)
    np.testing.assert_array_equal(wide["low_quality"], np.isin(np.arange(N), [LOST, NO_DATA]))

    deg_header, deg = _table(E.to_csv(result, tmp_path / "deg.csv", degrees=True))
    assert [f"{c}_deg" for c in ANGLE_FILE_COLUMNS] == [h for h in deg_header if "_deg" in h]
    for c in ANGLE_FILE_COLUMNS:
        np.testing.assert_allclose(deg[f"{c}_deg"], np.degrees(wide[c]), rtol=1e-12)
    np.testing.assert_array_equal(deg["index_tip_x"], wide["index_tip_x"])


def test_folder_without_confidences(result, tmp_path):
    """A folder written before keypoint confidences existed: unknown likelihoods and cells."""
    old = tmp_path / "old"
    shutil.copytree(result, old, ignore=shutil.ignore_patterns("export"))
    with (old / "keypoints.csv").open(newline="") as f:
        rows = [r[: 2 + len(KEYPOINT_COLUMNS)] for r in csv.reader(f)]
    with (old / "keypoints.csv").open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    _, wide = _table(E.to_csv(old))
    assert np.isnan([wide[c] for c in CONFIDENCE_COLUMNS]).all()
    load_poses = pytest.importorskip("movement.io.load_poses")
    ds = load_poses.from_dlc_file(E.to_dlc(old, h5=False)[0])
    assert np.isnan(ds.confidence.values).all() and np.isfinite(ds.position.values).all()


def test_export_dispatches(result, tmp_path):
    assert E.export(result, "csv", tmp_path / "a.csv") == [tmp_path / "a.csv"]
    assert E.export(result, "DLC", tmp_path / "b.csv", h5=False) == [tmp_path / "b.csv"]
    with pytest.raises(ValueError, match="formats: nwb, dlc, csv"):
        E.export(result, "xlsx")


# ----------------------------------------------------------------------------- errors


def test_not_a_result_folder(tmp_path):
    for fn in (E.to_csv, E.to_dlc, E.to_nwb):
        with pytest.raises(
            ValueError, match=f"{re.escape(str(tmp_path))}.*lacks run.json, keypoints.csv"
        ):
            fn(tmp_path)
    with pytest.raises(ValueError, match="no such folder"):
        E.to_csv(tmp_path / "absent")


def test_missing_package_is_named(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pynwb", None)  # import pynwb raises ImportError
    with pytest.raises(ValueError, match=r"pip install 'jaxhand\[nwb\]'"):
        E.to_nwb(result)
    monkeypatch.setitem(sys.modules, "tables", None)
    with pytest.raises(ValueError, match=r"pip install 'jaxhand\[dlc\]'"):
        E.to_dlc(result, h5=True)
    assert len(E.to_dlc(result)) == 1  # only the CSV, without PyTables


def test_core_imports_without_the_optional_packages(result):
    block = "pynwb ndx_pose hdmf pandas tables h5py movement".split()
    script = (
        "import sys\n"
        f"sys.modules.update(dict.fromkeys({block!r}))\n"
        "import jaxhand.export as e\n"
        f"print(e.to_csv({str(result)!r}).name)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "trial01.csv"
