"""Skin colour model: a Gaussian on YCbCr chrominance (§2.2.1, eq. 2.1).

Chrominance follows the thesis exactly: Y = 0.299 R + 0.587 G + 0.114 B, Cb = B − Y, Cr = R − Y
(no offsets or scaling), c = (Cb, Cr). The model is trained from patches around the hand point
over many frames before tracking starts (§2.8): :class:`SkinTrainer` accumulates sums, so frames
can be streamed. Thresholding the density p(c | skin) is done on the equivalent Mahalanobis
distance, p > p_max · exp(−m²/2) ⇔ m² < threshold, so the threshold has a meaning that does not
depend on the spread of the model (``m² = 9.21`` keeps 99 % of the training distribution).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from jaxhand.camera import Intrinsics

__all__ = ["SkinModel", "SkinTrainer", "chrominance", "patch_pixels"]


# rows: Cb = B − Y and Cr = R − Y as weights of (R, G, B)
_CBCR = np.array([[-0.299, -0.587, 0.886], [0.701, -0.587, -0.114]], np.float32)


def chrominance(rgb) -> np.ndarray:
    """RGB (..., 3) (uint8 or float, 0..255) -> (Cb, Cr) (..., 2) float32 (§2.2.1)."""
    c = np.asarray(rgb)
    if c.ndim == 3 and c.shape[2] == 3 and c.dtype in (np.uint8, np.float32):
        return cv2.transform(c.astype(np.float32, copy=False), _CBCR)  # one pass, (H, W, 2)
    c = c.astype(np.float32)
    y = 0.299 * c[..., 0] + 0.587 * c[..., 1] + 0.114 * c[..., 2]
    return np.stack([c[..., 2] - y, c[..., 0] - y], axis=-1)


@dataclasses.dataclass(frozen=True)
class SkinModel:
    """Gaussian skin-colour model, eq. 2.1: ``mean`` (2,) and ``cov`` (2, 2) of (Cb, Cr)."""

    mean: np.ndarray
    cov: np.ndarray
    n_samples: int = 0

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, float).reshape(2)
        cov = np.asarray(self.cov, float).reshape(2, 2)
        if not (np.all(np.isfinite(cov)) and np.linalg.det(cov) > 0 and cov[0, 0] > 0):
            raise ValueError(f"skin covariance must be positive definite, got {cov.tolist()}")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cov", 0.5 * (cov + cov.T))

    @classmethod
    def fit(cls, samples, *, min_std: float = 1.0) -> SkinModel:
        """Standard estimates of mean and covariance from chrominance samples (N, 2).

        ``min_std`` (chrominance units) is added in quadrature so that a flat patch still gives
        a usable model.
        """
        s = np.asarray(samples, float).reshape(-1, 2)
        if len(s) < 3:
            raise ValueError(f"need at least 3 skin samples, got {len(s)}")
        return cls(
            mean=s.mean(0), cov=np.cov(s, rowvar=False) + min_std**2 * np.eye(2), n_samples=len(s)
        )

    def mahalanobis2(self, c) -> np.ndarray:
        """Squared Mahalanobis distance (...,) of chrominance vectors (..., 2)."""
        P = np.linalg.inv(self.cov)
        c = np.asarray(c)
        if c.ndim == 3 and c.shape[2] == 2 and c.dtype == np.float32:
            Lt = np.linalg.cholesky(P).T  # P = L Lᵀ, m² = |Lᵀ (c − μ)|²
            M = np.hstack([Lt, -(Lt @ self.mean)[:, None]]).astype(np.float32)
            w = cv2.transform(c, M)
            return w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1]
        d = c.astype(np.float32) - self.mean.astype(np.float32)
        P = P.astype(np.float32)
        return (
            P[0, 0] * d[..., 0] ** 2
            + 2 * P[0, 1] * d[..., 0] * d[..., 1]
            + P[1, 1] * d[..., 1] ** 2
        )

    def density(self, c) -> np.ndarray:
        """p(c | skin) of eq. 2.1 for chrominance (..., 2)."""
        norm = 1.0 / (2 * np.pi * np.sqrt(np.linalg.det(self.cov)))
        return (norm * np.exp(-0.5 * self.mahalanobis2(c))).astype(np.float32)

    def mask(self, rgb, *, threshold: float = 9.21) -> np.ndarray:
        """Skin mask (H, W) bool of an RGB image: m² < ``threshold`` (density threshold)."""
        return self.mahalanobis2(chrominance(rgb)) < threshold

    def to_dict(self) -> dict:
        return {
            "color_space": "CbCr = (B - Y, R - Y), Y = 0.299 R + 0.587 G + 0.114 B",
            "mean": self.mean.tolist(),
            "cov": self.cov.tolist(),
            "n_samples": int(self.n_samples),
        }

    @classmethod
    def from_dict(cls, d: dict) -> SkinModel:
        return cls(
            mean=np.asarray(d["mean"]), cov=np.asarray(d["cov"]), n_samples=d.get("n_samples", 0)
        )

    def save(self, path: str | Path) -> None:
        """Write the model as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> SkinModel:
        path = Path(path)
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except (json.JSONDecodeError, KeyError, ValueError) as e:
            raise ValueError(f"{path}: not a skin model ({e})") from e


def patch_pixels(
    depth_mm: np.ndarray,
    hand_point,
    intr: Intrinsics,
    *,
    radius_mm: float = 20.0,
    depth_gate_mm: float = 30.0,
) -> np.ndarray:
    """Mask (H, W) of the pixels within ``radius_mm`` of the hand point's projection, measured
    at its depth, whose depth lies within ``depth_gate_mm`` of it: the training patch (§2.2.1)."""
    H, W = depth_mm.shape
    hp = np.asarray(hand_point, float)
    out = np.zeros((H, W), bool)
    if not (np.all(np.isfinite(hp)) and hp[2] > 0):
        return out
    u0, v0 = intr.fx * hp[0] / hp[2] + intr.cx, intr.fy * hp[1] / hp[2] + intr.cy
    r = radius_mm * intr.fx / hp[2]
    a, b = int(max(0, np.floor(v0 - r))), int(min(H, np.ceil(v0 + r) + 1))
    c, e = int(max(0, np.floor(u0 - r))), int(min(W, np.ceil(u0 + r) + 1))
    if a >= b or c >= e:
        return out
    vv, uu = np.mgrid[a:b, c:e]
    d = depth_mm[a:b, c:e]
    inside = (uu - u0) ** 2 + (vv - v0) ** 2 <= r * r
    out[a:b, c:e] = inside & (d > 0) & (np.abs(d - hp[2]) < depth_gate_mm)
    return out


class SkinTrainer:
    """Streams chrominance samples from many frames into the sums of eq. 2.1's estimates."""

    def __init__(self) -> None:
        self.n = 0
        self.s1 = np.zeros(2)
        self.s2 = np.zeros((2, 2))

    def add(self, rgb: np.ndarray, mask: np.ndarray) -> int:
        """Add the pixels of ``rgb`` (H, W, 3) under ``mask`` (H, W); returns how many."""
        c = chrominance(np.asarray(rgb)[np.asarray(mask, bool)]).astype(float)
        self.n += len(c)
        self.s1 += c.sum(0)
        self.s2 += c.T @ c
        return len(c)

    def model(self, *, min_std: float = 1.0) -> SkinModel:
        """The fitted :class:`SkinModel` (ValueError with fewer than 3 samples)."""
        if self.n < 3:
            raise ValueError(f"need at least 3 skin samples, got {self.n}")
        mean = self.s1 / self.n
        cov = (self.s2 - self.n * np.outer(mean, mean)) / (self.n - 1)
        return SkinModel(mean=mean, cov=cov + min_std**2 * np.eye(2), n_samples=self.n)
