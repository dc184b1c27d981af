"""Skin model (§2.2.1, eq. 2.1): chrominance, recovery of a known Gaussian, density, I/O."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxhand.camera import KINECT_V1
from jaxhand.segment import SkinModel, SkinTrainer, chrominance, patch_pixels

MEAN = np.array([-30.0, 45.0])
COV = np.array([[40.0, -12.0], [-12.0, 25.0]])


def _rgb_from_cbcr(c, y):
    """Invert Cb = B − Y, Cr = R − Y, Y = 0.299 R + 0.587 G + 0.114 B for a given luma Y."""
    B = c[..., 0] + y
    R = c[..., 1] + y
    G = (y - 0.299 * R - 0.114 * B) / 0.587
    return np.stack([R, G, B], axis=-1)


def test_chrominance_formula():
    rgb = np.array([[200, 120, 90], [0, 0, 0], [255, 255, 255], [10, 200, 30]], np.uint8)
    for (R, G, B), (cb, cr) in zip(rgb.astype(float), chrominance(rgb), strict=True):
        Y = 0.299 * R + 0.587 * G + 0.114 * B
        assert cb == pytest.approx(B - Y, abs=1e-3) and cr == pytest.approx(R - Y, abs=1e-3)


def test_recovers_known_gaussian():
    """Frames of skin with (Cb, Cr) ~ N(μ, Σ) and varying luma: the trainer finds μ and Σ."""
    rng = np.random.default_rng(0)
    tr = SkinTrainer()
    for _ in range(5):  # five "frames" of 64 × 64 pixels
        c = rng.multivariate_normal(MEAN, COV, size=(64, 64))
        y = rng.uniform(100, 160, (64, 64))
        tr.add(_rgb_from_cbcr(c, y), np.ones((64, 64), bool))
    m = tr.model(min_std=0.0)
    assert m.n_samples == 5 * 64 * 64
    assert np.allclose(m.mean, MEAN, atol=0.3)
    assert np.allclose(m.cov, COV, rtol=0.06, atol=1.0)
    c = rng.multivariate_normal(MEAN, COV, 20000)
    direct = SkinModel.fit(chrominance(_rgb_from_cbcr(c, np.full(20000, 128.0))), min_std=0.0)
    assert np.allclose(direct.cov, COV, rtol=0.06, atol=1.0)


def test_density_is_eq_2_1():
    m = SkinModel(mean=MEAN, cov=COV)
    c = np.array([[-30.0, 45.0], [-20.0, 40.0], [0.0, 0.0]])
    P = np.linalg.inv(COV)
    ref = [np.exp(-0.5 * (x - MEAN) @ P @ (x - MEAN)) / (2 * np.pi * np.sqrt(np.linalg.det(COV)))
           for x in c]  # fmt: skip
    assert np.allclose(m.density(c), ref, rtol=1e-5)


def test_threshold_keeps_the_expected_share():
    """m² < 9.21 keeps 99 % of the model's own distribution (χ² with 2 degrees of freedom)."""
    rng = np.random.default_rng(1)
    c = rng.multivariate_normal(MEAN, COV, size=(200, 200))
    rgb = _rgb_from_cbcr(c, np.full((200, 200), 128.0))
    share = SkinModel(mean=MEAN, cov=COV).mask(rgb).mean()
    assert 0.985 < share < 0.995


@settings(max_examples=30, deadline=None)
@given(st.floats(-60, 60), st.floats(-60, 60))
def test_density_peaks_at_the_mean(dcb, dcr):
    m = SkinModel(mean=MEAN, cov=COV)
    assert m.density(MEAN + [dcb, dcr]) <= m.density(MEAN) + 1e-12


def test_save_load_roundtrip(tmp_path):
    m = SkinModel(mean=MEAN, cov=COV, n_samples=7)
    m.save(tmp_path / "skin.json")
    back = SkinModel.load(tmp_path / "skin.json")
    assert np.allclose(back.mean, MEAN) and np.allclose(back.cov, COV) and back.n_samples == 7
    (tmp_path / "bad.json").write_text(json.dumps({"mean": [0, 0]}))
    with pytest.raises(ValueError, match="not a skin model"):
        SkinModel.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="positive definite"):
        SkinModel(mean=[0, 0], cov=[[1, 2], [2, 1]])


def test_patch_is_metric():
    """The training patch has the same size in mm at any depth, and gates out the background."""
    widths = []
    for z in (600.0, 1800.0):
        d = np.full(KINECT_V1.shape, z + 400, np.float32)  # background
        d[200:280, 280:360] = z
        hp = np.array([0.0, 0.0, z])
        m = patch_pixels(d, hp, KINECT_V1, radius_mm=20.0)
        cols = np.nonzero(m.any(axis=0))[0]
        widths.append((cols.max() - cols.min() + 1) * z / KINECT_V1.fx)
        assert not m[d != z].any()
    assert abs(widths[0] - widths[1]) < 3.0 and abs(widths[0] - 40.0) < 4.0
