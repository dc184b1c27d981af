"""Every reader fed broken files: truncated, corrupted, of the wrong type, random bytes.

Property tests (hypothesis): from a small valid recording of each layout (native, flat folder,
TUM, NYU, npz, one sub-folder per frame) one file is damaged, and the recording is opened and
read both ways. Opening either works or raises a :class:`RecordingError` with a message; reading
a frame either gives a frame of the recording's size or raises one (``on_error="raise"``), and
with ``on_error="skip"`` reading never raises: a frame that cannot be read comes back empty and
flagged. A damaged depth PNG that still decodes must decode to its own depth (never a wrong
frame in silence). Small images and few examples: the whole file runs in seconds.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxhand.camera import Intrinsics
from jaxhand.io import (
    RecordingError,
    RecordingWarning,
    RecordingWriter,
    open_recording,
    write_npz,
)

H, W, N = 12, 16, 3
SMALL = Intrinsics(width=W, height=H, fx=20.0, fy=20.0, cx=7.5, cy=5.5)
FUZZ = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
RNG = np.random.default_rng(3)
DEPTH = RNG.integers(300, 1500, size=(N, H, W)).astype(np.uint16)
COLOR = RNG.integers(0, 256, size=(N, H, W, 3), dtype=np.uint8)
KEYPOINTS = (np.arange(63.0).reshape(21, 3) + 100.0).tolist()


def _png(path: Path, img: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    path.write_bytes(buf.tobytes())


def _extras(root: Path) -> None:
    SMALL.save(root / "camera.json")
    (root / "init.json").write_text(json.dumps({"frame": 0, "keypoints_mm": KEYPOINTS}))


def make_native(root: Path) -> tuple[list[str], list[str]]:
    with RecordingWriter(root, SMALL) as w:
        for k in range(N):
            w.write(DEPTH[k].astype(float), COLOR[k], timestamp=0.1 * k)
        w.write_init(np.asarray(KEYPOINTS), frame=0)
    return [f"depth/{k:06d}.png" for k in range(N)], [
        "camera.json",
        "timestamps.csv",
        "init.json",
        *(f"color/{k:06d}.png" for k in range(N)),
    ]


def make_folder(root: Path):
    for k in range(N):
        _png(root / f"{10 * k}.png", DEPTH[k])
    _extras(root)
    (root / "timestamps.csv").write_text("frame,t_seconds\n0,0.0\n10,0.5\n20,1.0\n")
    return [f"{10 * k}.png" for k in range(N)], ["camera.json", "init.json", "timestamps.csv"]


def make_tum(root: Path):
    lines_d, lines_c = ["# depth"], ["# rgb"]
    for k in range(N):
        _png(root / "depth" / f"{k}.png", (DEPTH[k] * 5).astype(np.uint16))
        _png(root / "rgb" / f"{k}.png", COLOR[k])
        lines_d.append(f"{1.0 + 0.1 * k:.6f} depth/{k}.png")
        lines_c.append(f"{1.0 + 0.1 * k + 0.001:.6f} rgb/{k}.png")
    (root / "depth.txt").write_text("\n".join(lines_d) + "\n")
    (root / "rgb.txt").write_text("\n".join(lines_c) + "\n")
    SMALL.save(root / "camera.json")
    (root / "camera.json").write_text(json.dumps({**SMALL.to_dict(), "depth_unit_mm": 0.2}))
    return [f"depth/{k}.png" for k in range(N)], ["depth.txt", "rgb.txt", "camera.json"]


def make_nyu(root: Path):
    for k in range(N):
        d = DEPTH[k]
        bgr = np.stack([d & 255, d >> 8, np.zeros_like(d)], axis=-1).astype(np.uint8)
        _png(root / f"depth_1_{k + 1:07d}.png", bgr)
        _png(root / f"rgb_1_{k + 1:07d}.png", COLOR[k])
    _extras(root)
    (root / "init.json").write_text(json.dumps({"frame": 1, "keypoints_mm": KEYPOINTS}))
    return [f"depth_1_{k + 1:07d}.png" for k in range(N)], ["camera.json", "init.json"]


def make_perframe(root: Path):
    for k in range(N):
        _png(root / str(k + 1) / "depth.png", DEPTH[k])
        _png(root / str(k + 1) / ("color.png" if k % 2 else "rgb.png"), COLOR[k])
    _extras(root)
    (root / "init.json").write_text(json.dumps({"frame": 1, "keypoints_mm": KEYPOINTS}))
    return [f"{k + 1}/depth.png" for k in range(N)], [
        "camera.json",
        "init.json",
        *(f"{k + 1}/{'color' if k % 2 else 'rgb'}.png" for k in range(N)),
    ]


def make_npz(root: Path, compress: bool = False):
    root.mkdir(parents=True)
    frames = [d.astype(float) for d in DEPTH]
    write_npz(root / "rec.npz", frames, SMALL, compress=compress,
              init={"frame": 0, "keypoints_mm": KEYPOINTS})  # fmt: skip
    return [], ["rec.npz"]


LAYOUTS = {
    "native": (make_native, "."),
    "folder": (make_folder, "."),
    "tum": (make_tum, "."),
    "nyu": (make_nyu, "."),
    "perframe": (make_perframe, "."),
    "npz": (make_npz, "rec.npz"),
    "npz_compressed": (lambda r: make_npz(r, compress=True), "rec.npz"),
}
_BUILT: dict[str, Path] = {}
_KEEP = tempfile.TemporaryDirectory(prefix="jaxhand-fuzz-")


def _fresh(layout: str) -> tuple[Path, Path, list[str], list[str]]:
    """A copy of the layout's valid recording in a new folder: (folder, what to open,
    depth files, other files)."""
    make, target = LAYOUTS[layout]
    if layout not in _BUILT:
        base = Path(_KEEP.name) / layout
        depth, other = make(base / "rec")
        (base / "files.json").write_text(json.dumps([depth, other]))
        _BUILT[layout] = base
    base = _BUILT[layout]
    depth, other = json.loads((base / "files.json").read_text())
    work = Path(tempfile.mkdtemp(dir=_KEEP.name))
    shutil.copytree(base / "rec", work / "rec")
    return work / "rec", work / "rec" / target, depth, other


def _expected_depth(layout: str, depth_file: str, depths: list[str]) -> np.ndarray:
    k = depths.index(depth_file)
    return DEPTH[k].astype(np.float32)


def check(layout: str, path: Path, damaged: str | None, depths: list[str]) -> None:
    """The readers' promise on a (possibly damaged) recording at ``path`` (module doc)."""
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for on_error in ("raise", "skip"):
            try:
                rec = open_recording(path, on_error=on_error)
            except RecordingError as e:
                assert str(e).strip(), "an error without a message"
                continue
            with rec:
                shape = rec.intrinsics.shape
                frames = []
                for i in range(len(rec)):
                    try:
                        frames.append(rec[i])
                    except RecordingError as e:
                        assert on_error == "raise", f"skip mode raised: {e}"
                        assert str(e).strip()
                        frames.append(None)
                if on_error == "skip":  # the iterator too (npz streams)
                    frames = list(rec)
                    assert len(frames) == len(rec)
                for i, f in enumerate(frames):
                    if f is None:
                        continue
                    assert f.depth_mm.shape == shape and f.depth_mm.dtype == np.float32
                    assert np.isfinite(f.depth_mm).all() and (f.depth_mm >= 0).all()
                    if not f.ok:
                        assert on_error == "skip" and not f.depth_mm.any()
                    elif damaged in depths and damaged == depths[i]:
                        # a damaged depth PNG that decodes decodes to its own depth
                        want = _expected_depth(layout, damaged, depths)
                        np.testing.assert_array_equal(f.depth_mm, want)
                assert rec.summary()
    for w in seen:
        assert issubclass(w.category, RecordingWarning), f"{w.category.__name__}: {w.message}"


def _pick(data, layout: str, kind: str):
    folder, target, depths, other = _fresh(layout)
    files = (depths + other) if kind != "depth" else depths
    files = files or other
    name = data.draw(st.sampled_from(files), label="file")
    return folder, target, depths, name


LAYOUT_NAMES = sorted(LAYOUTS)


@pytest.mark.parametrize("layout", LAYOUT_NAMES)
def test_valid_recordings_read(layout):
    folder, target, depths, _ = _fresh(layout)
    check(layout, target, None, depths)
    rec = open_recording(target)
    assert len(rec) == N and rec[0].ok


@pytest.mark.parametrize("layout", LAYOUT_NAMES)
@FUZZ
@given(data=st.data())
def test_truncated_file(layout, data):
    folder, target, depths, name = _pick(data, layout, "any")
    p = folder / name
    raw = p.read_bytes()
    keep = data.draw(st.integers(0, len(raw) - 1), label="keep")
    p.write_bytes(raw[:keep])
    check(layout, target, name, depths)


@pytest.mark.parametrize("layout", LAYOUT_NAMES)
@FUZZ
@given(data=st.data())
def test_corrupted_bytes(layout, data):
    folder, target, depths, name = _pick(data, layout, "any")
    p = folder / name
    raw = bytearray(p.read_bytes())
    hits = data.draw(st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(0, 255)),
                              min_size=1, max_size=8), label="hits")  # fmt: skip
    for at, value in hits:
        raw[at] = value
    p.write_bytes(bytes(raw))
    check(layout, target, name, depths)


@pytest.mark.parametrize("layout", LAYOUT_NAMES)
@FUZZ
@given(data=st.data(), junk=st.binary(max_size=300))
def test_random_bytes(layout, data, junk):
    folder, target, depths, name = _pick(data, layout, "any")
    (folder / name).write_bytes(junk)
    check(layout, target, name, depths)


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                                 max_size=4),
    max_leaves=12,
)  # fmt: skip
_ODD = (
    st.none()
    | st.booleans()
    | st.text(max_size=4)
    | st.lists(st.integers(), max_size=3)
    | (st.floats() | st.integers(-(10**30), 10**30))
)


@pytest.mark.parametrize("layout", ["native", "folder", "perframe", "nyu", "tum"])
@FUZZ
@given(data=st.data())
def test_wrongly_typed_json(layout, data):
    """camera.json and init.json of the wrong shape: any JSON at all, or the right keys with
    values of the wrong type (None, text, lists, huge, infinite)."""
    folder, target, depths, _ = _fresh(layout)
    name = data.draw(st.sampled_from(["camera.json", "init.json"]), label="file")
    if not (folder / name).exists():
        name = "camera.json"
    good = json.loads((folder / name).read_text())
    if data.draw(st.booleans(), label="whole"):
        obj = data.draw(_JSON, label="json")
    else:
        obj = dict(good)
        key = data.draw(st.sampled_from(sorted(good)), label="key")
        obj[key] = data.draw(_ODD, label="value")
    (folder / name).write_text(json.dumps(obj))
    check(layout, target, name, depths)


_IMAGES = {
    "8-bit grey": lambda: RNG.integers(0, 256, (H, W), dtype=np.uint8),
    "16-bit colour": lambda: RNG.integers(0, 65535, (H, W, 3), dtype=np.uint16),
    "8-bit colour": lambda: RNG.integers(0, 256, (H, W, 3), dtype=np.uint8),
    "16-bit of another size": lambda: RNG.integers(0, 65535, (H + 2, W), dtype=np.uint16),
    "a JPEG": None,
}


@pytest.mark.parametrize("layout", ["native", "folder", "perframe", "nyu", "tum"])
@pytest.mark.parametrize("kind", sorted(_IMAGES))
def test_wrongly_typed_image(layout, kind):
    """A depth or colour image replaced by one of another type or size."""
    if layout == "nyu" and kind == "8-bit colour":
        pytest.skip("an 8-bit colour PNG is how NYU stores depth")
    folder, target, depths, other = _fresh(layout)
    for name in [depths[1], *[o for o in other if o.endswith(".png")][:1]]:
        if kind == "a JPEG":
            ok, buf = cv2.imencode(".jpg", COLOR[0])
            (folder / name).write_bytes(buf.tobytes())
        else:
            _png(folder / name, _IMAGES[kind]())
        check(layout, target, name, depths)


@pytest.mark.parametrize("compress", [False, True])
@pytest.mark.parametrize(
    "change",
    [
        {"depth": np.zeros((N, H), np.uint16)},
        {"depth": np.array(["a", "b"])},
        {"depth": np.zeros((N, H, W), np.complex64)},
        {"color": np.zeros((N, H, W), np.uint8)},
        {"timestamps": np.array(["x"] * N)},
        {"timestamps": np.zeros(N + 1)},
        {"indices": np.array([0, 0, 1])},
        {"indices": np.array([0.5, 1.5, 2.5])},
        {"fx": np.array("sixty"), "fy": 1.0, "cx": 1.0, "cy": 1.0},
        {"fx": np.zeros(3), "fy": 1.0, "cx": 1.0, "cy": 1.0},
        {"camera": np.array("{not json")},
        {"camera": np.array('{"width": "wide"}')},
        {"init": np.array('{"frame": "first"}')},
        {"groundtruth_keypoints": np.zeros((N, 20, 3))},
    ],
    ids=lambda c: ",".join(f"{k}:{np.asarray(v).dtype}{np.shape(v)}" for k, v in c.items()),
)
def test_npz_arrays_of_the_wrong_type(tmp_path, compress, change):
    arrays = {"depth": DEPTH, "color": COLOR, "timestamps": np.arange(N) * 0.1,
              "camera": np.array(json.dumps(SMALL.to_dict()))}  # fmt: skip
    arrays.update(change)
    path = tmp_path / "rec.npz"
    (np.savez_compressed if compress else np.savez)(path, **arrays)
    check("npz", path, None, [])
    try:
        rec = open_recording(path)
    except RecordingError:
        return
    if "groundtruth_keypoints" in change:
        with pytest.raises(RecordingError):
            rec.groundtruth_keypoints()
