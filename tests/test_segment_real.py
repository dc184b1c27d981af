"""Segmentation on the real frames in ../shared/data (skipped when absent): NYU frame 1 (the
hand in front of the face) and the hmodel RealSense frames with hand masks (0.3 m)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from jaxhand.camera import Intrinsics
from jaxhand.io import open_recording
from jaxhand.io.base import Frame
from jaxhand.segment import Segmenter

DATA = Path(
    os.environ.get("JAXHAND_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)
NYU = DATA / "nyu_test_frame1"
HMODEL = DATA / "hmodel_realsense_andrii"
needs_nyu = pytest.mark.skipif(not NYU.is_dir(), reason=f"real NYU frame not found at {NYU}")
needs_hmodel = pytest.mark.skipif(
    not HMODEL.is_dir(), reason=f"hmodel frames not found at {HMODEL}"
)


@pytest.fixture(scope="module")
def nyu():
    rec = open_recording(NYU)
    uvd = np.loadtxt(NYU / "groundtruth_frame1_uvd.txt").reshape(14, 3)
    return rec, rec[0], uvd


@needs_nyu
@pytest.mark.parametrize("color", [False, True])
def test_nyu_hand_separated_from_face(nyu, color):
    """Hand points lie near the 14 labelled joints (u, v, d), none on the face behind."""
    rec, frame, uvd = nyu
    seg = Segmenter(rec.intrinsics, seed=0)
    if color:
        seg.train_skin([frame])
        seg.last_hand_point = None
    else:
        frame = dataclasses.replace(frame, color=None)
    r = seg.segment(frame)  # no init: the hand point comes from the nearest region
    assert r.ok, r.flags
    rows, cols = np.nonzero(r.hand_mask)
    d = frame.depth_mm[rows, cols]
    u, v, dj = uvd.T
    px = np.sqrt((cols[:, None] - u) ** 2 + (rows[:, None] - v) ** 2)
    # every joint has a hand pixel within 6 px (≈ 8 mm at 0.75 m); in colour, 13 of 14
    assert (px.min(axis=0) <= 6).sum() >= (13 if color else 14)
    # hand pixels: within 50 px (≈ 65 mm) of a joint and at the hand's depth, not the face's
    assert np.mean(px.min(axis=1) < 50) > 0.99
    assert d.max() < dj.max() + 60.0  # the face is ≥ 100 mm behind the farthest joint
    face = (slice(70, 225), slice(290, 410))  # rows, cols of face and hair in this frame
    assert not r.hand_mask[face].any()
    assert r.hand_mask.sum() > 8000  # the whole hand, not a piece of it


@needs_hmodel
def test_hmodel_mask_iou_depth_only():
    """Close range (0.3 m, RealSense, other intrinsics): the same metric parameters work."""
    intr = Intrinsics(width=320, height=240, fx=287.26, fy=287.26, cx=160.0, cy=120.0)
    ious = []
    for d in sorted(p for p in HMODEL.iterdir() if p.is_dir()):
        depth = cv2.imread(str(d / "depth.png"), -1).astype(np.float32)
        gt = cv2.imread(str(d / "mask.png"), -1) > 0
        r = Segmenter(intr, seed=0).segment(Frame(index=0, timestamp=0.0, depth_mm=depth))
        ious.append((gt & r.hand_mask).sum() / (gt | r.hand_mask).sum())
    assert len(ious) == 11
    assert np.median(ious) > 0.93 and np.min(ious) > 0.75
