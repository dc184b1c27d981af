"""Hypotheses around the previous frame's part poses (§2.6.1, Fig. 2.10, Table 3.1).

Each of the 16 parts gets N = D·T·P hypotheses in factored form: D directions, T twists about
each direction, P positions. Hypothesis n = (d·T + t)·P + p. The factors are the ones the
algorithm exploits (§2.6.8): a cylinder's render and ψ_prox do not depend on t, ψ_ang not on p.

* Directions: the previous direction (d = 0, the centre of Fig. 2.10) and ``n_rings`` circles
  around it at polar angles kΔ, Δ = direction_range / n_rings. Ring k gets a number of points
  proportional to its circumference sin(kΔ) (largest-remainder rounding), so that neighbouring
  points are (as nearly as integer counts allow) equally far apart on every ring; with
  ``n_rings = 0`` the ring count is chosen so that this spacing best matches the ring gap
  (Table 3.1's 20 directions over ±2π/9 give 2 rings of 7 and 12 points).
* Twists: the previous normal projected onto the normal plane of each direction gives twist 0
  (§2.6.1); T twists are spaced linearly over ±twist_range about the direction. Where the
  projection degenerates (a direction along the previous normal, only possible for ranges near
  π/2) the previous frame is carried to the direction by the minimal rotation instead.
* Positions: the points of a cubic grid inside a sphere of radius position_range_mm around the
  previous centre (camera axes). For a count P we take lattice points (i, j, k) by increasing
  i² + j² + k² (ties in lexicographic order) and set the spacing h = range / √m, m the largest
  i² + j² + k² taken, so the outermost points lie on the sphere. P = 81 is exactly the lattice
  ball i² + j² + k² ≤ 6: h = 18 / √6 ≈ 7.35 mm.

Directions and twists are built on the host (float64) in the previous part's frame, so a part
pointing along the camera z or any other direction is no special case on the device: the
device only computes R_prev · (table).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import hand as H
from jaxhand import rotations as rot

__all__ = ["HypothesisConfig", "Hypotheses", "generate"]


@dataclasses.dataclass(frozen=True)
class HypothesisConfig:
    """Counts and ranges of the hypotheses (Table 3.1 defaults). Hashable: static for ``jit``.

    ``n_rings = 0`` picks the number of direction rings automatically (module doc).
    Ranges in mm and radians; the twist and direction ranges are the largest offsets sampled.
    """

    n_directions: int = 20
    n_twists: int = 5
    n_positions: int = 81
    position_range_mm: float = 18.0
    direction_range: float = 2 * math.pi / 9
    twist_range: float = 2 * math.pi / 9
    n_rings: int = 0

    def __post_init__(self) -> None:
        for name in ("n_directions", "n_twists", "n_positions"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.n_rings < 0 or (self.n_directions > 1 and self.n_rings > self.n_directions - 1):
            raise ValueError(
                f"n_rings must be in 0..{self.n_directions - 1} for {self.n_directions} "
                f"directions, got {self.n_rings}"
            )
        if not 0 < self.direction_range < math.pi:
            raise ValueError(f"direction_range must be in (0, π), got {self.direction_range}")
        if self.twist_range < 0 or self.position_range_mm < 0:
            raise ValueError("twist_range and position_range_mm must be non-negative")

    @property
    def n(self) -> int:
        """Hypotheses per part, D·T·P."""
        return self.n_directions * self.n_twists * self.n_positions

    @property
    def zero_twist(self) -> int:
        """Index of the twist closest to 0 (exactly 0 when n_twists is odd)."""
        return self.n_twists // 2

    @property
    def previous_index(self) -> int:
        """Flat index n of the previous pose itself: d = 0, t = zero_twist, p = 0."""
        return self.zero_twist * self.n_positions

    def ring_counts(self) -> tuple[int, ...]:
        return _ring_counts(self.n_directions, self.direction_range, self.n_rings)

    def direction_table(self) -> np.ndarray:
        """(D, 3) unit directions in the previous part's frame (x = previous axis)."""
        return _direction_table(self.n_directions, self.direction_range, self.n_rings)

    def twist_angles(self) -> np.ndarray:
        """(T,) twist offsets, radians, linear over ±twist_range."""
        if self.n_twists == 1:
            return np.zeros(1)
        return np.linspace(-self.twist_range, self.twist_range, self.n_twists)

    def rotation_table(self) -> np.ndarray:
        """(D, T, 3, 3) hypothesis rotations in the previous part's frame."""
        return _rotation_table(self)

    def position_offsets(self) -> np.ndarray:
        """(P, 3) position offsets in mm, camera axes; row 0 is the zero offset."""
        return _position_offsets(self.n_positions, self.position_range_mm)

    def grid_spacing_mm(self) -> float:
        """Spacing h of the position grid, mm."""
        m = _lattice(self.n_positions)[1]
        return self.position_range_mm / math.sqrt(m) if m > 0 else 0.0


# ----------------------------------------------------------------------------- host tables


def _apportion(weights: np.ndarray, total: int) -> np.ndarray:
    """Integers ≥ 1 proportional to ``weights`` summing to ``total`` (largest remainder)."""
    k = len(weights)
    share = weights / weights.sum() * (total - k)
    n = np.floor(share).astype(int)
    rest = total - k - n.sum()
    order = np.argsort(-(share - n), kind="stable")
    n[order[:rest]] += 1
    return n + 1


def _ring_spread(counts: np.ndarray, step: float) -> float:
    """max |log(spacing / ring gap)| over the rings, chord distances on the unit sphere."""
    alpha = step * np.arange(1, len(counts) + 1)
    along = 2 * np.sin(alpha) * np.sin(np.pi / np.maximum(counts, 2))
    gap = 2 * np.sin(step / 2)
    return float(np.max(np.abs(np.log(along / gap))))


@functools.lru_cache(maxsize=64)
def _ring_counts(n_directions: int, direction_range: float, n_rings: int) -> tuple[int, ...]:
    rest = n_directions - 1
    if rest == 0:
        return ()
    candidates = [n_rings] if n_rings > 0 else range(1, rest + 1)
    best, best_spread = None, np.inf
    for k in candidates:
        step = direction_range / k
        counts = _apportion(np.sin(step * np.arange(1, k + 1)), rest)
        spread = _ring_spread(counts, step)
        if spread < best_spread - 1e-12:
            best, best_spread = counts, spread
    return tuple(int(c) for c in best)


@functools.lru_cache(maxsize=64)
def _direction_table(n_directions: int, direction_range: float, n_rings: int) -> np.ndarray:
    counts = _ring_counts(n_directions, direction_range, n_rings)
    dirs = [np.array([1.0, 0.0, 0.0])]
    step = direction_range / max(len(counts), 1)
    for k, c in enumerate(counts, start=1):
        alpha = k * step
        beta = 2 * np.pi * np.arange(c) / c
        ring = np.stack(
            [np.full(c, np.cos(alpha)), np.sin(alpha) * np.cos(beta), np.sin(alpha) * np.sin(beta)],
            axis=-1,
        )
        dirs.append(ring)
    table = np.vstack(dirs)
    table.setflags(write=False)
    return table


def _base_frame(u: np.ndarray) -> np.ndarray:
    """Frame with axis u whose normal is the previous normal e_z projected onto u's normal plane
    (§2.6.1), or e_z carried by the minimal rotation e_x → u where the projection degenerates."""
    ez = np.array([0.0, 0.0, 1.0])
    z = ez - u[2] * u
    nz = np.linalg.norm(z)
    if nz < 1e-6:
        z = ez - (u[2] / (1.0 + u[0])) * (u + np.array([1.0, 0.0, 0.0]))
        nz = np.linalg.norm(z)
    z = z / nz
    return np.stack([u, np.cross(z, u), z], axis=-1)


def _rot_x(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@functools.lru_cache(maxsize=64)
def _rotation_table(cfg: HypothesisConfig) -> np.ndarray:
    dirs = cfg.direction_table()
    twists = cfg.twist_angles()
    table = np.stack([np.stack([_base_frame(u) @ _rot_x(t) for t in twists]) for u in dirs])
    table.setflags(write=False)
    return table


@functools.lru_cache(maxsize=64)
def _lattice(n_positions: int) -> tuple[np.ndarray, int]:
    """The first ``n_positions`` lattice points by (norm², lexicographic); the largest norm²."""
    r = 0
    while _count_ball(r) < n_positions:
        r += 1
    g = np.arange(-r, r + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    n2 = np.sum(pts**2, axis=-1)
    order = np.lexsort((pts[:, 2], pts[:, 1], pts[:, 0], n2))
    chosen = pts[order[:n_positions]]
    return chosen, int(np.max(np.sum(chosen**2, axis=-1)))


def _count_ball(r: int) -> int:
    g = np.arange(-r, r + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    return int(np.sum(np.sum(pts**2, axis=-1) <= r * r))


@functools.lru_cache(maxsize=64)
def _position_offsets(n_positions: int, position_range_mm: float) -> np.ndarray:
    pts, m = _lattice(n_positions)
    h = position_range_mm / math.sqrt(m) if m > 0 else 0.0
    out = pts.astype(np.float64) * h
    out.setflags(write=False)
    return out


# ----------------------------------------------------------------------------- device


class Hypotheses(eqx.Module):
    """Hypotheses of the 16 parts in factored form (module doc); n = (d·T + t)·P + p.

    ``direction`` (16, D, 3) unit axes; ``rotation`` (16, D, T, 3, 3), first column the
    direction, third the dorsal normal; ``centre`` (16, D, P, 3) mm (the same offsets for every
    direction here, kept per direction so that end points centre ± L/2·direction index alike).
    """

    direction: jax.Array
    rotation: jax.Array
    centre: jax.Array

    @property
    def D(self) -> int:
        return int(self.direction.shape[-2])

    @property
    def T(self) -> int:
        return int(self.rotation.shape[-3])

    @property
    def P(self) -> int:
        return int(self.centre.shape[-2])

    @property
    def N(self) -> int:
        return self.D * self.T * self.P

    def flat_centre(self) -> jax.Array:
        """(16, N, 3) centre of every hypothesis, mm."""
        c = jnp.broadcast_to(self.centre[:, :, None], (16, self.D, self.T, self.P, 3))
        return c.reshape(16, self.N, 3)

    def flat_rotation(self) -> jax.Array:
        """(16, N, 3, 3) rotation of every hypothesis."""
        R = jnp.broadcast_to(self.rotation[:, :, :, None], (16, self.D, self.T, self.P, 3, 3))
        return R.reshape(16, self.N, 3, 3)

    def unravel(self, indices) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Flat indices -> (d, t, p)."""
        indices = jnp.asarray(indices)
        return indices // (self.T * self.P), (indices // self.P) % self.T, indices % self.P

    def part_poses(self, indices) -> H.PartPoses:
        """The poses picked by one flat hypothesis index per part, ``indices`` (16,)."""
        d, t, p = self.unravel(indices)
        k = jnp.arange(16)
        return H.PartPoses(self.centre[k, d, p], self.rotation[k, d, t])


def _generate_one(centre, rotation, rot_table, offsets):
    """Hypotheses of one part: centre (3,), rotation (3, 3) -> direction, rotation, centre."""
    R0 = rot.rotation_from_axis_normal(rotation[:, 0], rotation[:, 2])
    R = jnp.einsum("ij,dtjk->dtik", R0, rot_table)
    D = rot_table.shape[0]
    c = jnp.broadcast_to(centre + offsets, (D, *offsets.shape))
    return R[:, 0, :, 0], R, c


def generate(prev: H.PartPoses, cfg: HypothesisConfig = HypothesisConfig()) -> Hypotheses:
    """Hypotheses for all 16 parts around the previous poses ``prev`` (16 parts), §2.6.1.

    jit-able with ``cfg`` static. The previous pose is hypothesis ``cfg.previous_index``.
    """
    dtype = prev.centre.dtype
    rot_table = jnp.asarray(cfg.rotation_table(), dtype)
    offsets = jnp.asarray(cfg.position_offsets(), dtype)
    d, R, c = jax.vmap(_generate_one, in_axes=(0, 0, None, None))(
        prev.centre, prev.rotation, rot_table, offsets
    )
    return Hypotheses(direction=d, rotation=R, centre=c)
