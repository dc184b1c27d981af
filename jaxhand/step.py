"""The device step: one frame of Algorithm 2 (+ collision correction) as two jitted halves.

    previous part poses ─► hypotheses (§2.6.1) ─► evidence log Φ (§2.6.2–2.6.4)
        ─► compatibility tables log ψ (§2.6.5–2.6.7) ─► max-sum (eq. 2.10, §2.6.9)
        ─► collision correction (§2.7) ─► [continuous refinement, ``refine``, optional]
        ─► new part poses, kinematic angles, quality

Shapes are fixed by the configuration (hypothesis counts, crop and patch sizes), never by the
data, so the step compiles once per configuration and intrinsics (both static). A frame whose
observation has no usable data (``obs.ok`` False, the thesis's frame 531) keeps the previous
pose and is flagged; nothing inside raises.
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxhand import aot, belief, collision, compat, evidence, hypotheses, refine
from jaxhand import hand as H
from jaxhand.camera import Intrinsics
from jaxhand.observation import HandObservation

__all__ = [
    "Discrete",
    "StepConfig",
    "StepOutput",
    "continuous_step",
    "device_step",
    "discrete_step",
]


@dataclasses.dataclass(frozen=True)
class StepConfig:
    """Static configuration of the device step: the thesis's hypotheses, evidence, compatibility
    and collision correction (Table 3.1, §2.6.3–2.6.7, §2.7), then our continuous refinement
    (``refinement``, on by default; ``StepConfig.thesis()`` is max-sum alone)."""

    hypotheses: hypotheses.HypothesisConfig = hypotheses.HypothesisConfig()
    evidence: evidence.EvidenceConfig = evidence.EvidenceConfig()
    compat: compat.CompatConfig = compat.CompatConfig()
    collision: collision.CollisionConfig = collision.CollisionConfig()
    collision_correction: bool = True
    refinement: bool = True
    refine: refine.RefineConfig = refine.RefineConfig()

    @classmethod
    def thesis(cls, **kwargs) -> StepConfig:
        """The thesis's device step: max-sum and collision correction, no refinement."""
        return cls(**{"refinement": False, **kwargs})


class StepOutput(eqx.Module):
    """What one step returns (all arrays; see :func:`device_step`).

    ``parts`` the new 16 part poses; ``angles`` (15, 3) kinematic angles and ``valid`` (15,)
    their Ê₁₁ > 0 flags; ``keypoints`` (21, 3) mm; ``best`` (16,) chosen hypothesis indices;
    ``log_joint`` Σ log Φ + Σ log ψ of the chosen configuration (the belief of the best
    configuration, eq. 2.7 in the log domain); ``log_evidence`` (16,) log Φ of each chosen part;
    ``collision_ran`` whether the correction pass ran; ``crossing_after`` (5,) crossings left;
    ``no_data`` the observation had no usable data (the pose was kept); ``refined`` whether the
    continuous refinement ran, ``refine_cost_before`` / ``refine_cost`` its objective at the
    max-sum configuration and after (NaN when it did not run). With the refinement, ``parts``,
    ``angles`` and ``keypoints`` are the refined pose's, while ``best``, ``log_joint``,
    ``log_evidence`` and ``crossing_after`` describe the max-sum configuration it started from.
    """

    parts: H.PartPoses
    angles: jax.Array
    valid: jax.Array
    keypoints: jax.Array
    best: jax.Array
    log_joint: jax.Array
    log_evidence: jax.Array
    collision_ran: jax.Array
    crossing_after: jax.Array
    no_data: jax.Array
    refined: jax.Array
    refine_cost_before: jax.Array
    refine_cost: jax.Array


def _compiler_options():
    """XLA options of the discrete half: on CPU, fast-math reassociation of float sums (IEEE
    infinities, NaNs, division and functions kept), ~3× faster evidence; see
    evidence.CPU_COMPILER_OPTIONS."""
    return evidence.CPU_COMPILER_OPTIONS if jax.default_backend() == "cpu" else None


def device_step(
    prev: H.PartPoses,
    prev_angles: jax.Array,
    obs: HandObservation,
    shape: H.HandShape,
    limits: H.JointLimits,
    intrinsics: Intrinsics,
    config: StepConfig = StepConfig(),
    anchor: H.PartPoses | None = None,
    rest_twist: jax.Array | None = None,
) -> StepOutput:
    """One tracking step from the previous part poses and angles (15, 3) and this frame's
    observation. Compiled once per (``intrinsics``, ``config``) and array shapes.

    ``anchor``: the previous frame's pose itself when ``prev`` is a prediction of it (the
    tracker's motion model); the refinement's second start and temporal centre, and the pose
    kept by a frame without data, so that a wrong prediction cannot carry the hand away
    (``prev`` is the refinement's third start). Default: ``prev``. ``rest_twist``: the thumb's
    CMC twist of the calibration (``refine.refine``; None: no thumb-twist term).

    Two compiled halves, the data staying on the device between them: the discrete search
    (hypotheses to collision correction, ``discrete_step``) with the CPU's fast-math options,
    and the rest (refinement, angles, keypoints, ``continuous_step``) without them. Compiled
    into one function with fast math, the Levenberg–Marquardt solve of the refinement took no
    step at all on 4–15 % of the frames of the benchmark's flex and reach runs (the wrist
    exactly where it started; on flex frame 255 of draw 0 its cost stayed at 416.4 where the
    same solve compiled on its own reaches 309.8), so that the hand lagged a fast movement."""
    anchor = prev if anchor is None else anchor
    static = {"intrinsics": intrinsics, "config": config}
    found = aot.call("discrete_step", discrete_step, (prev, prev_angles, obs, shape, limits), {},
                     static, _DISCRETE_TEMPLATE, _compiler_options())  # fmt: skip
    return aot.call("continuous_step", continuous_step, (found, prev, obs, shape, limits),
                    {"anchor": anchor, "rest_twist": rest_twist}, static,
                    _OUTPUT_TEMPLATE)  # fmt: skip


class Discrete(eqx.Module):
    """What the discrete half finds (see ``StepOutput`` for the fields but ``chosen``, the
    max-sum configuration's part poses after collision correction)."""

    chosen: H.PartPoses
    best: jax.Array
    log_joint: jax.Array
    log_evidence: jax.Array
    collision_ran: jax.Array
    crossing_after: jax.Array


_DISCRETE_TEMPLATE = Discrete(H.PartPoses(0, 0), 0, 0, 0, 0, 0)
_OUTPUT_TEMPLATE = StepOutput(H.PartPoses(0, 0), *range(12))
"""Instances of the two halves' output types, whose structure rebuilds an exported half's
output (``jaxhand.aot``)."""


@functools.partial(
    jax.jit, static_argnames=("intrinsics", "config"), compiler_options=_compiler_options()
)
def discrete_step(prev, prev_angles, obs, shape, limits, intrinsics, config: StepConfig):
    """The discrete half of :func:`device_step`: hypotheses around ``prev``, evidence,
    compatibility, max-sum and collision correction (``best`` is ``previous_index`` everywhere
    for a frame without data)."""
    hyp = hypotheses.generate(prev, config.hypotheses)
    log_phi = evidence.log_evidence(hyp, obs, shape, intrinsics, config.evidence, prev)
    tables = compat.edge_tables(hyp, shape, limits, prev_angles, config.compat)
    result = belief.max_sum(log_phi, tables)
    best = result.best
    if config.collision_correction:
        col = collision.correct(hyp, log_phi, tables, best, shape, config.collision)
        best, ran, crossing_after = col.best, col.ran, col.crossing_after
    else:
        ran = jnp.asarray(False)
        crossing_after = collision.crossings(hyp.part_poses(best), shape, config.collision)
    no_data = ~obs.ok
    chosen = hyp.part_poses(best)
    best = jnp.where(no_data, config.hypotheses.previous_index, best)
    k = jnp.arange(H.N_PARTS)
    log_joint = belief.log_joint(best, log_phi, tables)
    return Discrete(chosen, best, log_joint, log_phi[k, best], ran & ~no_data, crossing_after)


@functools.partial(jax.jit, static_argnames=("intrinsics", "config"))
def continuous_step(
    found: Discrete, prev, obs, shape, limits, intrinsics, config: StepConfig, anchor, rest_twist
) -> StepOutput:
    """The continuous half of :func:`device_step` (default XLA options): the refinement of
    ``found.chosen`` (when configured), the pose kept for a frame without data, angles,
    keypoints."""
    chosen, no_data = found.chosen, ~obs.ok
    nan = jnp.asarray(jnp.nan, jnp.float32)
    refined, cost_before, cost = jnp.asarray(False), nan, nan
    if config.refinement:
        ref = refine.refine(chosen, anchor, obs, shape, limits, intrinsics, config.refine, prev,
                            rest_twist)  # fmt: skip
        chosen, refined = ref.parts, ref.ran
        cost_before = jnp.where(ref.ran, ref.cost_before, nan)
        cost = jnp.where(ref.ran, ref.cost, nan)
    parts = jax.tree.map(lambda new, old: jnp.where(no_data, old, new), chosen, anchor)
    angles, valid = H.joint_angles(parts, shape)
    return StepOutput(
        parts=parts,
        angles=angles,
        valid=valid,
        keypoints=H.keypoints(parts, shape),
        best=found.best,
        log_joint=found.log_joint,
        log_evidence=found.log_evidence,
        collision_ran=found.collision_ran,
        crossing_after=found.crossing_after,
        no_data=no_data,
        refined=refined,
        refine_cost_before=cost_before,
        refine_cost=cost,
    )
