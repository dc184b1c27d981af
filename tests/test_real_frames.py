"""The real-frame mappings of ``jaxhand.evaluate`` (NYU's 14 joints, hmodel's 38 spheres), on the
frames in ../shared/data (skipped when absent) and on our own keypoints. Host NumPy only: no
detector, no compilation."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxhand import evaluate as E
from jaxhand.camera import Intrinsics, project
from jaxhand.io.keypoints import keypoints_hand
from jaxhand.io.nyu import NYU_KINECT, decode_nyu_depth

DATA = Path(
    os.environ.get("JAXHAND_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
NYU = DATA / "nyu_test_frame1"
HMODEL = DATA / "hmodel_realsense_andrii"
HMODEL_INTR = Intrinsics(width=320, height=240, fx=287.26, fy=287.26, cx=160.0, cy=120.0)
needs_nyu = pytest.mark.skipif(not NYU.is_dir(), reason=f"real NYU frame not found at {NYU}")
needs_hmodel = pytest.mark.skipif(
    not HMODEL.is_dir(), reason=f"hmodel frames not found at {HMODEL}"
)


def _hmodel_folders():
    return sorted(p for p in HMODEL.iterdir() if (p / "_C.txt").is_file())


def _hmodel(d: Path):
    kp = E.hmodel_keypoints(np.loadtxt(d / "_C.txt")[1:], np.loadtxt(d / "_R.txt")[1:])
    depth = cv2.imread(str(d / "depth.png"), cv2.IMREAD_UNCHANGED).astype(float)
    mask = cv2.imread(str(d / "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
    return kp, depth, mask


def _at(img, uv):
    u = np.clip(np.round(uv[:, 0]).astype(int), 0, img.shape[1] - 1)
    v = np.clip(np.round(uv[:, 1]).astype(int), 0, img.shape[0] - 1)
    return img[v, u]


def test_compared_points_of_our_own_keypoints():
    """Both sides of the NYU comparison pick the same points: NYU joints made from our
    keypoints compare at 0 mm, and each compared point is the stated one."""
    rng = np.random.default_rng(0)
    kp = rng.normal(size=(21, 3)) * 50 + [0, 0, 600]
    nyu = np.full((14, 3), np.nan)
    nyu[:11] = kp[list(E.NYU14_FROM_OURS)]
    side = np.array([15.0, 0, 0])
    nyu[11], nyu[12] = kp[0] - side, kp[0] + side  # the wrist's two sides
    nyu[13] = kp[[0, 5, 9, 13, 17]].mean(0)
    ours, theirs = E.ours_compared(kp), E.nyu_compared(nyu)
    assert ours.shape == theirs.shape == (13, 3) and len(E.NYU_COMPARED) == 13
    assert E.mean_error(ours, theirs) < 1e-9
    assert np.allclose(ours[0], kp[20]) and np.allclose(ours[10], kp[2])  # little tip, thumb MCP
    assert [E.NYU14_NAMES[i] for i in (0, 1, 8, 9, 10)] == [
        "pinky_tip", "pinky_mid", "thumb_tip", "thumb_mid", "thumb_root"
    ]  # fmt: skip
    # batched, and NaN left out of the mean
    assert E.ours_compared(np.stack([kp, kp])).shape == (2, 13, 3)
    theirs[3] = np.nan
    assert E.mean_error(ours + [1.0, 0, 0], theirs) == pytest.approx(1.0)


@needs_nyu
def test_nyu_truth_lands_on_the_hand():
    """NYU frame 1's labels projected land on hand depth (a few mm to 4 cm inside the
    surface), and the names fit the image: the little finger on the left of this right hand,
    the thumb on the right, tips above their mid joints, the wrist points lowest."""
    depth = decode_nyu_depth(cv2.imread(str(NYU / "depth_1_0000001.png")), NYU).astype(float)
    uvd = np.loadtxt(NYU / "groundtruth_frame1_uvd.txt").reshape(14, 3)
    behind = uvd[:, 2] - _at(depth, uvd[:, :2])
    assert np.all((behind > 0) & (behind < 40)), behind
    u, v = uvd[:, 0], uvd[:, 1]
    assert u[0] < u[2] < u[4] < u[6] < u[8]  # little … index tips, then the thumb's
    assert np.all(v[[0, 2, 4, 6, 8]] < v[[1, 3, 5, 7, 9]])  # tips above mid joints
    assert v[11:13].min() > v[:11].max()  # palm left / right: the wrist, below everything
    xyz = E.nyu_uvd_to_xyz(uvd, NYU_KINECT)
    tip_mid = np.linalg.norm(xyz[[0, 2, 4, 6]] - xyz[[1, 3, 5, 7]], axis=1)
    assert np.all((tip_mid > 35) & (tip_mid < 65))  # two phalanges: "mid" is the PIP
    assert 15 < np.linalg.norm(xyz[8] - xyz[9]) < 35  # one: the thumb's "mid" is its IP
    assert 25 < np.linalg.norm(xyz[11] - xyz[12]) < 60  # the wrist's breadth
    # the published V2V-PoseNet prediction is 3.1 mm off on NYU's 14 joints (SOURCE.md)
    p = np.loadtxt(NYU / "predictions_frame1" / "CVPR18_NYU_V2V_PoseNet.txt").reshape(14, 3)
    v2v = E.nyu_uvd_to_xyz(p, NYU_KINECT)
    assert E.mean_error(v2v, xyz) == pytest.approx(3.1, abs=0.05)
    assert E.mean_error(E.nyu_compared(v2v), E.nyu_compared(xyz)) < 4.0


@needs_hmodel
def test_hmodel_keypoints_lie_in_the_hand():
    """The keypoints from every fitted sphere-mesh: a right hand; on the hand mask; no joint
    far in front of the observed surface (the fit explains the data), most a finger's radius
    or so behind it (sphere centres; more where curled fingers hide the palm)."""
    folders = _hmodel_folders()
    assert len(folders) == 11
    for d in folders:
        kp, depth, mask = _hmodel(d)
        assert np.isfinite(kp).all() and keypoints_hand(kp) == "right", d.name
        uv = project(kp, HMODEL_INTR)
        assert _at(mask, uv).sum() >= 15, d.name  # most project onto the hand mask
        z = _at(depth, uv)
        seen = _at(mask, uv) & (z > 0)
        seen[[4, 8, 12, 16, 20]] = False  # tips sit on the surface, at the silhouette's edge
        behind = kp[seen, 2] - z[seen]
        # at most one joint (at a silhouette edge, where the pixel sees what lies behind) in front
        assert np.sum(behind < -10) <= 1 and 0 < np.median(behind) < 30, (d.name, behind)
        # the order along each finger: MCP, PIP, DIP, tip, each step 10–50 mm
        steps = np.linalg.norm(np.diff(kp[1:].reshape(5, 4, 3), axis=1), axis=-1)
        assert np.all((steps > 8) & (steps < 50)), (d.name, steps)
        assert 50 < np.linalg.norm(kp[9] - kp[0]) < 90  # wrist to middle MCP


@needs_hmodel
def test_hmodel_mapping_follows_the_block_structure():
    """The spheres used are joined as stated: each finger's four spheres in a chain of
    two-sphere blocks (tip to base), the thumb's tip sphere 32 on its top sphere 16, the wrist
    spheres 34-37 in the wrist's blocks."""
    b = np.loadtxt(_hmodel_folders()[0] / "_B.txt")[1:].astype(int).reshape(-1, 3)
    blocks = {tuple(sorted(x for x in row if x != 32767)) for row in b}
    chains = [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11), (12, 13, 14, 15), (16, 17, 18)]
    for chain in chains:
        for a, c in zip(chain, chain[1:], strict=False):
            assert (a, c) in blocks, (a, c)
    assert (16, 32) in blocks and (18, 19, 33) in blocks  # thumb tip sphere; base + membrane
    assert (34, 35, 36) in blocks and (35, 36, 37) in blocks
    used = set(E.HMODEL_JOINTS.values()) | set(E.HMODEL_WRIST)
    used |= {s for pair in E.HMODEL_TIPS.values() for s in pair}
    assert used <= set(range(20)) | {32, 34, 35}
