"""Filtering of a result folder: each method equals scipy on each contiguous segment, keeps or
removes what it should (a cubic, a 1 Hz sine, a 12 Hz sine, a spike), never reaches across a
lost frame or a dropped-frame gap, unwraps angles, and writes nothing but the filtered copies."""

import csv
import json

import numpy as np
import pytest
from scipy import signal

from jaxhand import hand as H
from jaxhand.filtering import DEFAULTS, filter_results, read_table, write_degrees
from jaxhand.results import ANGLE_FILE_COLUMNS, ARM_COLUMNS, KEYPOINT_COLUMNS, ResultWriter

FS = 30.0
TABLES = {"angles.csv": ANGLE_FILE_COLUMNS, "keypoints.csv": KEYPOINT_COLUMNS,
          "arm.csv": ARM_COLUMNS}  # fmt: skip
SOS = signal.butter(4, 6.0, fs=FS, output="sos")


def _default(name: str, k: int, t: np.ndarray) -> np.ndarray:
    if name in H.ANGLE_COLUMNS:
        return 0.3 * np.sin(2 * np.pi * 0.5 * t + k)
    if name == "elbow_flexion":
        return 1.0 + 0.3 * np.sin(2 * np.pi * 0.4 * t)
    return 300.0 + 50.0 * np.sin(2 * np.pi * 0.7 * t + k)


def _cell(v) -> str:
    return "" if not np.isfinite(v) else repr(float(v))


def _write(path, header, rows):
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def _folder(out, times, values=None, *, frames=None, lost=(), no_data=(), low=(),
            confidence=False):  # fmt: skip
    """A result folder with every trajectory column; ``values`` {column: (T,)} overrides the
    default signals; ``lost``/``no_data``/``low`` rows are flagged in quality.csv."""
    out.mkdir(parents=True, exist_ok=True)
    times = np.asarray(times, float)
    frames = np.arange(len(times)) if frames is None else np.asarray(frames)
    values = values or {}
    for name, columns in TABLES.items():
        cols = {c: values.get(c, _default(c, k, times)) for k, c in enumerate(columns)}
        if confidence and name == "keypoints.csv":
            for kp in H.KEYPOINT_NAMES:
                cols[f"{kp}_confidence"] = np.linspace(0.2, 0.9, len(times))
        rows = [[str(f), repr(float(t)), *(_cell(c[i]) for c in cols.values())]
                for i, (f, t) in enumerate(zip(frames, times, strict=True))]  # fmt: skip
        _write(out / name, ["frame", "time", *cols], rows)
    q = [[str(f), repr(float(t)), int(i in lost), int(i in no_data), int(i in low) if low else ""]
         for i, (f, t) in enumerate(zip(frames, times, strict=True))]  # fmt: skip
    _write(out / "quality.csv", ["frame", "time", "lost", "no_data", "low_quality"], q)
    return out


def _rows(path):
    with path.open(newline="") as f:
        return list(csv.reader(f))


def _close(a, b, atol):
    np.testing.assert_allclose(a, b, rtol=2e-6, atol=atol, equal_nan=True)


def _segments(x, bounds, f):
    y = np.full_like(x, np.nan)
    for a, b in bounds:
        y[a:b] = f(x[a:b])
    return y


def _wrap(x):
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


# ---------------------------------------------------------------------- each method vs scipy
def test_savgol_keeps_a_cubic_and_equals_scipy(tmp_path):
    t = np.arange(120) / FS
    cubic = 0.1 + 0.5 * t - 0.3 * t**2 + 0.05 * t**3
    values = {c: cubic for c in ANGLE_FILE_COLUMNS} | {c: 400 + 100 * cubic for c in ARM_COLUMNS}
    raw = _folder(tmp_path / "r", t, values)
    dst = filter_results(raw, "savgol")
    assert dst == raw / "filtered" / "savgol"
    info = json.loads((dst / "filter.json").read_text())
    assert info["method"] == "savgol" and info["function"] == "scipy.signal.savgol_filter"
    assert info["parameters"] == {"window_s": 0.25, "order": 3, "window_frames": 7}
    assert info["sampling_rate_hz"] == pytest.approx(FS)
    for name in TABLES:
        assert [r[:2] for r in _rows(dst / name)] == [r[:2] for r in _rows(raw / name)]
        _, _, x = read_table(raw / name)
        frames, times, y = read_table(dst / name)
        assert list(y) == list(x)
        assert np.array_equal(frames, np.arange(120)) and np.array_equal(times, t)
        for c in x:
            _close(y[c], signal.savgol_filter(x[c], 7, 3), atol=1e-5)
            if c in values:
                _close(y[c], x[c], atol=1e-5)  # a cubic comes through unchanged
        assert info["files"][name]["segments"] == [
            {"first_frame": 0, "last_frame": 119, "start_s": 0.0, "end_s": t[-1],
             "samples": 120, "filtered": True, "columns": "all"}
        ]  # fmt: skip


def test_butterworth_passes_1hz_and_removes_12hz(tmp_path):
    t = np.arange(300) / FS
    slow, fast = 0.5 * np.sin(2 * np.pi * 1.0 * t), 0.2 * np.sin(2 * np.pi * 12.0 * t)
    c = "index_mcp_flexion"
    raw = _folder(tmp_path / "r", t, {c: slow + fast, "wrist_x": 500 + 100 * (slow + fast)})
    dst = filter_results(raw, "butterworth")
    info = json.loads((dst / "filter.json").read_text())
    assert info["parameters"] == {"cutoff_hz": 6.0, "order": 4, "padlen": 15, "min_samples": 13}
    _, _, y = read_table(dst / "angles.csv")
    mid = slice(30, -30)
    assert np.max(np.abs(y[c][mid])) == pytest.approx(0.5, rel=0.03)
    _close(y[c][mid], slow[mid], atol=0.015)  # the 12 Hz sine is gone, the 1 Hz one kept
    residual = y[c][mid] - slow[mid]
    basis = np.stack([np.sin(2 * np.pi * 12 * t[mid]), np.cos(2 * np.pi * 12 * t[mid])], 1)
    amp = np.linalg.lstsq(basis, residual, rcond=None)[0]
    assert np.hypot(*amp) < 0.01
    for name in TABLES:
        _, _, x = read_table(raw / name)
        _, _, y = read_table(dst / name)
        for col in x:
            _close(y[col], signal.sosfiltfilt(SOS, x[col]), atol=1e-5 * max(1, x[col].max()))


def test_median_removes_spikes_and_equals_scipy(tmp_path):
    t = np.arange(60) / FS
    ramp = 200 + 30 * t
    spiky = ramp.copy()
    spiky[[0, 20, 41]] += 80.0  # one at the start, two inside
    raw = _folder(tmp_path / "r", t, {"thumb_tip_z": spiky})
    dst = filter_results(raw, "median", window_s=0.15)
    assert json.loads((dst / "filter.json").read_text())["parameters"]["window_frames"] == 5
    _, _, x = read_table(raw / "keypoints.csv")
    _, _, y = read_table(dst / "keypoints.csv")
    assert np.abs(y["thumb_tip_z"] - ramp).max() <= 2.001  # every spike gone: 1 mm a frame
    for c in x:
        _close(y[c][2:-2], signal.medfilt(x[c], 5)[2:-2], atol=1e-3)
        _close(y[c], signal.medfilt(np.pad(x[c], 2, mode="reflect"), 5)[2:-2], atol=1e-3)


def test_window_is_the_nearest_odd_number_of_frames(tmp_path):
    raw = _folder(tmp_path / "r", np.arange(100) / FS)
    for window_s, frames in [(0.1, 3), (0.2, 7), (0.3, 9), (0.37, 11)]:
        dst = filter_results(raw, "median", window_s=window_s)
        assert json.loads((dst / "filter.json").read_text())["parameters"]["window_frames"] == (
            frames
        )


# -------------------------------------------------------------------------- segments, gaps
def test_lost_frames_come_out_empty_and_split_the_filter(tmp_path):
    t = np.arange(100) / FS
    lost, no_data = range(40, 45), (70,)
    raw = _folder(tmp_path / "a", t, lost=lost, no_data=no_data, low=(10, 11))
    dst = filter_results(raw, "savgol")
    bounds = [(0, 40), (45, 70), (71, 100)]
    for name in TABLES:
        _, _, x = read_table(raw / name)
        _, _, y = read_table(dst / name)
        for c in x:
            assert np.isnan(y[c][[*lost, *no_data]]).all()
            want = _segments(x[c], bounds, lambda s: signal.savgol_filter(s, 7, 3))
            if c in H.ANGLE_COLUMNS:
                want = _segments(
                    x[c], bounds, lambda s: _wrap(signal.savgol_filter(np.unwrap(s), 7, 3))
                )
            _close(y[c], want, atol=1e-3)
    entry = json.loads((dst / "filter.json").read_text())["files"]["arm.csv"]
    assert entry["excluded_rows"] == {"lost": 5, "no_data": 1}
    assert [(s["first_frame"], s["last_frame"], s["filtered"]) for s in entry["segments"]] == [
        (0, 39, True), (45, 69, True), (71, 99, True)
    ]  # fmt: skip

    # changing everything after the gap changes nothing before it
    changed = {c: _default(c, k, t) for k, c in enumerate(KEYPOINT_COLUMNS)}
    for v in changed.values():
        v[45:] = v[45:] * 3 + 7
    other = filter_results(
        _folder(tmp_path / "b", t, changed, lost=lost, no_data=no_data, low=(10, 11)), "savgol"
    )
    a, b = _rows(dst / "keypoints.csv"), _rows(other / "keypoints.csv")
    assert a[: 1 + 45] == b[: 1 + 45] and a[1 + 45 :] != b[1 + 45 :]

    # low-quality frames are filtered unless asked
    low = filter_results(raw, "savgol", exclude=("lost", "no_data", "low_quality"))
    _, _, y = read_table(low / "angles.csv")
    assert np.isnan(y["index_pip_flexion"][[10, 11]]).all() and np.isfinite(
        y["index_pip_flexion"][12]
    )


def test_a_dropped_frame_gap_splits_the_data(tmp_path):
    frames = np.r_[0:50, 54:110]  # frames 50-53 were dropped by the camera
    t = frames / FS
    raw = _folder(tmp_path / "r", t, frames=frames)
    dst = filter_results(raw, "butterworth")
    info = json.loads((dst / "filter.json").read_text())
    assert info["sampling_rate_hz"] == pytest.approx(FS)
    entry = info["files"]["keypoints.csv"]
    assert entry["gaps"] == [{"after_frame": 49, "next_frame": 54, "step_s": pytest.approx(5 / FS)}]
    assert [(s["first_frame"], s["last_frame"]) for s in entry["segments"]] == [(0, 49), (54, 109)]
    _, _, x = read_table(raw / "keypoints.csv")
    _, _, y = read_table(dst / "keypoints.csv")
    for c in x:
        want = _segments(x[c], [(0, 50), (50, 106)], lambda s: signal.sosfiltfilt(SOS, s))
        _close(y[c], want, atol=1e-3)
        assert np.abs(y[c] - signal.sosfiltfilt(SOS, x[c])).max() > 1e-2  # not across the gap


def test_rounded_timestamps_give_the_frame_rate(tmp_path):
    t = np.array([float(f"{v:.6g}") for v in 900 + np.arange(200) / FS])  # steps of 33 or 34 ms
    dst = filter_results(_folder(tmp_path / "r", t), "butterworth")
    info = json.loads((dst / "filter.json").read_text())
    assert info["sampling_rate_hz"] == pytest.approx(FS, rel=1e-3)
    assert info["files"]["angles.csv"]["gaps"] == []
    assert len(info["files"]["angles.csv"]["segments"]) == 1


def test_empty_cells_split_only_their_columns(tmp_path):
    t = np.arange(80) / FS
    values = {c: _default(c, k, t) for k, c in enumerate(ARM_COLUMNS)}
    for c in ("shoulder_x", "shoulder_y", "shoulder_z"):
        values[c][20:30] = np.nan  # the shoulder was not seen
    raw = _folder(tmp_path / "r", t, values)
    dst = filter_results(raw, "savgol")
    _, _, x = read_table(raw / "arm.csv")
    _, _, y = read_table(dst / "arm.csv")
    f = lambda s: signal.savgol_filter(s, 7, 3)  # noqa: E731
    _close(y["shoulder_x"], _segments(x["shoulder_x"], [(0, 20), (30, 80)], f), atol=1e-3)
    _close(y["wrist_x"], f(x["wrist_x"]), atol=1e-3)
    segments = json.loads((dst / "filter.json").read_text())["files"]["arm.csv"]["segments"]
    shoulder = ["shoulder_x", "shoulder_y", "shoulder_z"]
    others = [c for c in ARM_COLUMNS if c not in shoulder]
    assert [(s["first_frame"], s["last_frame"], s["columns"]) for s in segments] == [
        (0, 19, shoulder), (0, 79, others), (30, 79, shoulder)
    ]  # fmt: skip


def test_short_segments_are_copied_raw_or_use_a_shorter_padding(tmp_path):
    t = np.arange(60) / FS
    rng = np.random.default_rng(0)
    values = {c: _default(c, k, t) + rng.normal(0, 0.01, len(t))
              for k, c in enumerate(KEYPOINT_COLUMNS)}  # fmt: skip
    # segments: [0, 4) 4 samples, [5, 19) 14, [20, 32) 12, [33, 60) 27
    raw = _folder(tmp_path / "r", t, values, lost=(4, 19, 32))
    raw_rows = _rows(raw / "keypoints.csv")

    dst = filter_results(raw, "savgol")  # 7-frame window: only [0, 4) is too short
    rows = _rows(dst / "keypoints.csv")
    assert rows[1:5] == raw_rows[1:5]  # copied cell for cell
    segments = json.loads((dst / "filter.json").read_text())["files"]["keypoints.csv"]["segments"]
    assert [(s["samples"], s["filtered"]) for s in segments] == [
        (4, False), (14, True), (12, True), (27, True)
    ]  # fmt: skip
    assert segments[0]["raw_because"] == "4 samples, fewer than the 7-frame window"

    dst = filter_results(raw, "butterworth")  # at least 13 samples; padding 15 or shorter
    rows = _rows(dst / "keypoints.csv")
    assert rows[1:5] == raw_rows[1:5] and rows[21:33] == raw_rows[21:33]
    _, _, x = read_table(raw / "keypoints.csv")
    _, _, y = read_table(dst / "keypoints.csv")
    for c in x:
        _close(y[c][5:19], signal.sosfiltfilt(SOS, x[c][5:19], padlen=13), atol=1e-3)
        _close(y[c][33:], signal.sosfiltfilt(SOS, x[c][33:]), atol=1e-3)
    segments = json.loads((dst / "filter.json").read_text())["files"]["keypoints.csv"]["segments"]
    assert [(s["samples"], s["filtered"]) for s in segments] == [
        (4, False), (14, True), (12, False), (27, True)
    ]  # fmt: skip


def test_angles_are_unwrapped_across_pi(tmp_path):
    t = np.arange(60) / FS
    twist = _wrap(np.pi - 0.3 + 0.6 * t)  # passes +pi at t = 0.5 s and comes back in at -pi
    raw = _folder(tmp_path / "r", t, {"thumb_cmc_twist": twist})
    _, _, x = read_table(raw / "angles.csv")
    x = np.unwrap(x["thumb_cmc_twist"])
    scipy_filters = {
        "median": lambda s: signal.medfilt(np.pad(s, 2, mode="reflect"), 5)[2:-2],
        "savgol": lambda s: signal.savgol_filter(s, 7, 3),
        "butterworth": lambda s: signal.sosfiltfilt(SOS, s),
    }
    for method, f in scipy_filters.items():
        _, _, y = read_table(filter_results(raw, method) / "angles.csv")
        y = y["thumb_cmc_twist"]
        assert np.all((y > -np.pi) & (y <= np.pi))
        assert np.all(np.abs(y) > np.pi - 0.95)  # nothing averaged through zero
        _close(_wrap(y - _wrap(f(x))), 0.0, atol=1e-5)
        _close(np.unwrap(y), np.unwrap(twist), atol=0.021)  # a frame's step at the ends


# ---------------------------------------------------------------------------- files written
def test_other_columns_pass_through_and_raw_files_stay(tmp_path):
    t = np.arange(50) / FS
    raw = _folder(tmp_path / "r", t, confidence=True, lost=(7,))
    before = {p.name: p.read_bytes() for p in raw.iterdir()}
    dst = filter_results(raw, "savgol")
    assert {p.name: p.read_bytes() for p in raw.iterdir() if p.is_file()} == before
    a, b = _rows(raw / "keypoints.csv"), _rows(dst / "keypoints.csv")
    assert a[0] == b[0] and len(a) == len(b)
    conf = [i for i, c in enumerate(a[0]) if c.endswith("_confidence")]
    assert len(conf) == 21
    assert all([r[i] for i in conf] == [s[i] for i in conf] for r, s in zip(a, b, strict=True))
    entry = json.loads((dst / "filter.json").read_text())["files"]["keypoints.csv"]
    assert entry["filtered_columns"] == 63 and len(entry["passed_through"]) == 21


def test_a_folder_written_by_result_writer(tmp_path):
    q = ("no_data", "low_quality", "lost")
    with ResultWriter(tmp_path, 40, quality_columns=q) as w:
        for i in range(40):
            rng = np.random.default_rng(i)
            quality = {"no_data": 0, "low_quality": 0, "lost": float(i in (20, 21))}
            pose = {"centre": np.zeros((16, 3)), "rotation": np.tile(np.eye(3), (16, 1, 1))}
            w.write(i, i, i / FS, **pose, keypoints=rng.normal(size=(21, 3)) * 5 + 300,
                    angles=0.01 * rng.normal(size=45), quality=quality,
                    arm=[[0, -300, 1500], [0, 0, 1500], [250, 10 * i, 1500]])  # fmt: skip
    dst = filter_results(tmp_path, "butterworth", cutoff_hz=5.0, order=2)
    for name in TABLES:
        raw, out = _rows(tmp_path / name), _rows(dst / name)
        assert raw[0] == out[0] and [r[:2] for r in raw] == [r[:2] for r in out]
        assert all(r[2:] == [""] * (len(r) - 2) for r in out[21:23])
    info = json.loads((dst / "filter.json").read_text())
    assert info["parameters"]["cutoff_hz"] == 5.0 and info["parameters"]["order"] == 2
    assert info["files"]["angles.csv"]["excluded_rows"] == {"lost": 2, "no_data": 0}


def test_degrees(tmp_path):
    t = np.arange(40) / FS
    raw = _folder(tmp_path / "r", t, lost=(5,))
    dst = filter_results(raw, "savgol", degrees=True)
    rad, deg = _rows(dst / "angles.csv"), _rows(dst / "angles_deg.csv")
    assert deg[0] == ["frame", "time", *(f"{c}_deg" for c in ANGLE_FILE_COLUMNS)]
    assert "index_mcp_flexion_deg" in deg[0] and "elbow_flexion_deg" in deg[0]
    assert [r[:2] for r in deg] == [r[:2] for r in rad]
    _, _, y = read_table(dst / "angles.csv")
    _, _, d = read_table(dst / "angles_deg.csv")
    for c in ANGLE_FILE_COLUMNS:
        _close(d[f"{c}_deg"], np.degrees(y[c]), atol=1e-4)
    assert deg[6][2:] == [""] * 46  # the lost frame

    path = write_degrees(raw)
    assert path == raw / "angles_deg.csv"
    _, _, x = read_table(raw / "angles.csv")
    _, _, d = read_table(path)
    for c in ANGLE_FILE_COLUMNS:
        _close(d[f"{c}_deg"], np.degrees(x[c]), atol=1e-4)
    assert write_degrees(raw / "angles.csv", tmp_path / "x.csv") == tmp_path / "x.csv"
    assert sorted(p.name for p in (tmp_path).iterdir()) == ["r", "x.csv"]


def test_a_rerun_replaces_the_folder_and_leaves_no_temporary_files(tmp_path):
    raw = _folder(tmp_path / "r", np.arange(40) / FS)
    filter_results(raw, "savgol", degrees=True)
    dst = filter_results(raw, "savgol", window_s=0.35)
    filter_results(raw, "median")
    assert sorted(p.name for p in (raw / "filtered").iterdir()) == ["median", "savgol"]
    names = sorted(p.name for p in dst.iterdir())
    assert names == ["angles.csv", "arm.csv", "filter.json", "keypoints.csv"]
    assert json.loads((dst / "filter.json").read_text())["parameters"]["window_frames"] == 11


# ----------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "kalman"}, "unknown filter method 'kalman'"),
        ({"method": "savgol", "window_s": 2.0}, "longer than the recording (30 frames"),
        ({"method": "savgol", "window_s": 0.1}, "needs at least 5"),
        ({"method": "savgol", "order": 7}, "needs at least 9"),
        ({"method": "median", "window_s": -1.0}, "positive number of seconds"),
        ({"method": "butterworth", "cutoff_hz": 15.0}, "below the Nyquist frequency 15 Hz"),
        ({"method": "butterworth", "cutoff_hz": 20.0}, "below the Nyquist frequency"),
        ({"method": "butterworth", "order": 0}, "order must be a whole number, 1 or more"),
        ({"method": "savgol", "cutoff_hz": 6.0}, "cutoff_hz does not apply to the savgol"),
        ({"method": "median", "order": 3}, "order does not apply to the median"),
    ],
)
def test_bad_parameters_are_refused(tmp_path, kwargs, message):
    raw = _folder(tmp_path / "r", np.arange(30) / FS)
    with pytest.raises(ValueError, match="^" + str(raw)) as e:
        filter_results(raw, **kwargs)
    assert message in str(e.value)
    assert not (raw / "filtered").exists()


def test_bad_folders_are_refused(tmp_path):
    with pytest.raises(ValueError, match="no such folder"):
        filter_results(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="not a tracking result folder .no angles.csv, "):
        filter_results(tmp_path / "empty")
    with pytest.raises(ValueError, match="not a tracking result folder"):
        write_degrees(tmp_path / "empty")
    raw = _folder(tmp_path / "r", np.arange(30) / FS)
    (raw / "quality.csv").unlink()
    with pytest.raises(ValueError, match="no quality.csv"):
        filter_results(raw)
    raw = _folder(tmp_path / "s", np.arange(30) / FS)
    rows = _rows(raw / "quality.csv")
    _write(raw / "quality.csv", rows[0], rows[1:-1])  # last frame missing from quality.csv
    with pytest.raises(ValueError, match="quality.csv lacks frame"):
        filter_results(raw)
    assert list((raw / "filtered").iterdir()) == []  # the unfinished folder is removed
    raw = _folder(tmp_path / "t", np.zeros(30))
    with pytest.raises(ValueError, match="time column does not increase"):
        filter_results(raw)
    (tmp_path / "u").mkdir()
    for name in (*TABLES, "quality.csv"):
        _write(tmp_path / "u" / name, ["a", "b"], [])
    with pytest.raises(ValueError, match="header must start with frame, time"):
        filter_results(tmp_path / "u")


def test_defaults_are_documented():
    assert DEFAULTS["butterworth"] == {"cutoff_hz": 6.0, "order": 4}
    assert set(DEFAULTS) == {"median", "savgol", "butterworth"}
