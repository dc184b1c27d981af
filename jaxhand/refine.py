"""Continuous refinement of the max-sum result with optimistix (past the hypothesis grid, §4).

The thesis found its poses right but the fit "often slightly off": the hypotheses are a grid
around the previous frame, and a finer grid costs N². After max-sum (and collision correction)
we therefore refine the chosen configuration continuously:

    chosen part poses ─► inverse kinematics (hand.inverse) ─► kinematic pose
        ─► Levenberg–Marquardt (optimistix, a fixed number of steps) on the objective below
        ─► forward kinematics ─► refined part poses (the next frame's previous pose)

Parameters: the wrist position, a rotation vector ω of the palm about its max-sum orientation
(R = R₀·exp(ω)), and the 21 free joint angles of ``hand.FREE_DOF`` (27 DoF; the other angles
are the anatomical model's zeros). The hand's shape is the tracker's (calibrated from
``init.json``) and is not refined.

Objective, a robust sum of squares (every residual r enters as ρ(r) = r / √(1 + (r/c)²), whose
square r²/(1 + r²/c²) is the Geman–McClure loss: quadratic near 0, bounded beyond c, so that a
mis-segmented pixel cannot drag the hand):

* **points** — hand points (a fixed-size random subset of the crop's hand pixels, back-projected)
  to the model's analytic surfaces: the signed distance to the nearest of the 16 parts
  (cylinders, capped fingertips, the truncated palm ellipsoid), scale ``point_sigma_mm``;
* **depth** — at the same pixels, the depth the model renders (ray–quadric, ``render``; the
  nearest of the 16 parts) against the observed depth, where the model is hit. One-sided in
  its bound: where the model lies in front of the data (the sensor sees through it) the robust
  scale is ``robust``; where the data lie in front of the model (something may hide it there:
  a finger the model renders a little too thin, a held object's edge labelled skin) it is the
  smaller ``occluded_robust``, so that a few such pixels cannot push a part away;
* **silhouette** — points along every part's axis, projected into the image, must lie on the
  hand's silhouette: their distance (px, converted to mm at their depth) to the nearest hand
  pixel, from ``HandObservation.nearest``, bilinearly interpolated so that it has a gradient.
  A part hidden by the hand still projects onto the hand, so this term holds occluded fingers
  without pulling them onto visible pixels; a point whose pixel shows something else more than
  ``occluder_margin_mm`` in front of it (``HandObservation.scene``: a held ball, the other
  hand) may be hidden by it and is not charged — without that rule the silhouette drags a
  thumb hidden behind a ball onto the visible fingers (``reach``, frames 95–135). Outside the
  observation's crop nothing is known and the term is 0;
* **limits** — how far each angle lies outside the joint limits (``JointLimits.distance``);
* **temporal** — wrist position, palm rotation and free angles against the previous frame's.
  The angles' term is bounded: each angle's step Δ enters as ρ(Δ/σ) with σ
  ``temporal_angle_sigma`` (15°) and c ``temporal_angle_robust`` (2), so a step of a few
  degrees costs about (Δ/15°)², and leaving a wrong pose costs at most c² = 4 an angle. The
  tight scale holds a joint from jumping to a near-tie in the data (the synthetic hands move a
  joint at most 6.4° a frame, 99th percentile 3.4°); the bound lets a digit the previous pose
  got wrong (folded onto its neighbour, a thumb twisted 40°) leave it. Unbounded, 25° was the
  compromise between the two, and 15° held such digits (four recovery tests of
  ``tests/test_refine.py`` failed with it). Free runs over three draws
  (``benchmarks/accuracy.py``), BAD frames: ``reach`` 16 instead of 57 with 25° (the aim met in
  3 draws of 3 instead of 1), ``flex`` 56 instead of 58 (1 of 3 either way, other draws);
* **thumb twist** — the thumb's CMC twist (its axial rotation) against the calibration's
  (``rest_twist``: the fit to ``init.json``), scale ``thumb_twist_sigma`` (10°). The thumb's
  parts are cylinders, so its twist shows only in the plane its MCP and IP bend in: a straight
  thumb has none, and a nearly straight one little. Without the term the twist wandered
  between −112° and 12° in our ``flex`` fists (the truth −64° to −59°), and the thumb, bending
  in a wrong plane, ended 44–66 mm off (draw 1, frames 106–141). Hand models commonly give the
  thumb's base two degrees of freedom (e.g. the 26-DoF model of Oikonomidis, Kyriazis & Argyros
  2011: the trapeziometacarpal joint's axial rotation follows its flexion and abduction); the
  term is that, made soft: a bent thumb's data still set its twist (a
  calibration 20° off moves it < 3°: ``tests/test_refine.py``);
* **coupling** — each finger's DIP flexion against ``dip_ratio`` (2/3) times its PIP flexion,
  scale ``dip_sigma`` (10°): one tendon moves both joints, and the literature's hand models
  couple them so (θ_DIP ≈ ⅔ θ_PIP: Rijpkema & Girard 1991, Lee & Kunii 1995). The distal
  phalanx is short and, in a fist, hidden: without the term nothing holds its angle, and it
  wandered to its limit or to 0 in our ``flex`` fists (index DIP 76° for a true 54°, middle
  0–20° for 50°), putting the tip nearer the neighbour's true tip than its own (BAD as a
  wrong finger with every tip within 40 mm: 16 of that run's 23 BAD frames).
  A soft term: a finger whose data show its DIP otherwise keeps what the data show;
* **contact** — while the hand holds a ball (``HandObservation.ball``: found, and remembered
  while hidden, on the host: ``jaxhand.segment.ball``), the tip of each digit the previous pose
  showed little of (``visible_share`` under ``contact_visible``: hidden by the hand itself or by
  the ball) and whose tip lay within ``contact_reach_mm`` of its surface lies on the ball's
  surface (its distance to it, scale ``contact_sigma_mm``), and a
  hidden thumb's tip at the surface point where it balances the grasp's other contacts: the
  index and middle fingertips that touch the ball and the palm the ball is held against
  (``contact_palm``; a grasp's opposition: the thumb closes round the ball from the other
  side; ``_opposed``). Opposite the two fingertips alone, as the rule first was, that point
  lies 25–32 mm from the true thumb tip in our ``reach`` (six synthetic subjects, frame 120,
  from the true fingertips and ball); with the palm 12–20 mm (the thumb wraps the ball's far
  side from the palm). Tracked (with the ball's memory moved by the prediction,
  ``segment.ball``), ``reach`` draw 0: 22 BAD frames without the palm, 18 of them the thumb
  graded on the wrong finger, and 4 with it, none on the wrong finger; draws 0–5 with it 4, 3,
  3, 4, 5, 5 (92–97 % GOOD), where the fingertips alone gave 15, 5, 3, 7, 3, 3 with the
  lagging ball; a second subject's draw 0, 52 without the palm and 47 with it (its thumb's
  abduction held 17° short of the truth: it hides while still opening). A precision grasp,
  the ball between the fingertips and off the palm, is not among our recordings:
  ``contact_palm=False`` is the rule for it.
  The term reaches the digits' angles only (the wrist and palm enter it through
  ``stop_gradient``): the ball places a hidden digit on the hand, and must not drag the hand,
  whose place the data know better than a remembered ball's. (The starts below are compared with
  the term: a flexion level can then carry a hidden digit to the ball. Comparing them without it
  was measured mixed: ``reach`` 12.8 mm instead of 5.7, subject 1 15.2 instead of 19.7 — single
  chaotic runs.) Without the term a thumb that closes round the ball out of sight stays where it
  was last seen, 75–90 mm from the truth (``reach``, frames 94–135; the thumb shows no pixel
  from 92 to 138).
  **Held posture**: a digit the contact term holds keeps its abduction and twist (the thumb's
  CMC abduction and twist, a finger's MCP abduction): their temporal term's scale is
  ``held_posture_sigma`` (1°, unbounded) instead of ``temporal_angle_sigma``, and only its
  flexions close it round the ball. A grasp sets the thumb's opposition (abduction, axial
  rotation) and closes by flexion; with its tip pinned (contact, opposition) the thumb's 5-DoF
  chain keeps a 2-DoF null space that the data, behind the ball, do not see. In ``reach`` the
  true thumb holds CMC abduction 50° and twist −72° from frame 98 to the end; without the
  rule the tracked thumb's drifted to between −20° and 54° and −79° and 8° over frames 98–139
  (three draws; its tip on the ball, its keypoints a median 19–20 mm off over 104–136, worst
  34–44 mm); with it they stay within 46–69° and −89° to −70° (median 7–8 mm, worst 22–27).
  ``reach`` over three draws: 4.6 / 4.4 / 5.0 mm, 88 / 85 / 82 % GOOD, 1 / 4 / 8 % BAD, for
  5.5 / 5.6 / 6.0, 66 / 64 / 47 %, 7 / 14 / 32 % without (``benchmarks/accuracy.py``; both
  with the angles' temporal scale 25°, unbounded, as it then was).
  With ``hidden_posture`` a digit only hidden (``visible_share`` under ``contact_visible``),
  ball or none, keeps its abduction and twist so too: nothing in the data shows them, and
  the pixels round a digit that has just vanished pushed it anywhere. In a second subject's
  ``reach`` the thumb, hiding at frame 91 on its way to the ball, swung from CMC abduction 53°
  to 36° in two frames (the truth 54° to 53°; the Levenberg–Marquardt solve itself: the
  flexion levels and the digit starts off, 42° and 35°), and the contact then held it there:
  47 BAD frames; with the rule 22. ``reach`` draws 0–2: 4, 2, 1 BAD frames for 4, 3, 3;
  ``flex`` draws 0–2 3, 6, 4 for 3, 11, 4 (the fists); ``abduction`` and ``cross`` bit-identical (no
  digit hides). Its price: a digit partly seen, under the threshold, cannot correct its
  abduction from what shows (``tests/test_refine.py``: a thumb three-quarters covered, its
  abduction 0.25 rad off, stays so, its tip 35 mm off; without the rule 0.3 mm). A digit
  neither held nor hidden keeps ``temporal_angle_sigma``.

Gradients are jax's (forward mode: 27 parameters, ~1000 residuals); every kernel is finite at
misses, grazing rays and empty data (the render kernels guard their divisions and roots, the
distances use smoothed norms). The solver runs ``steps`` iterations (``throw=False``: the budget
is fixed and the shapes static, so the step compiles once) from the better (lower objective) of two
starts — the max-sum result and the previous frame's refined pose — so that a max-sum choice
that jumped to a wrong configuration does not survive when the smooth continuation explains the
data better. Then (``digit_starts``) each digit in turn takes its angles from the other start
where that lowers the objective: max-sum often gets the hand right and one finger wrong (a
finger folded onto its neighbour's data), the previous pose the finger right and the hand a
little off, and LM cannot walk a finger out of a fold (the robust points term gives it no
gradient). (Solving from both, vmapped, and keeping the better solution doubles the time and
compiles in 38 s instead of 16 s on our 2-core machine.) With the tracker's motion model
(``TrackerConfig.prediction``) the previous pose moved by it is a third start, and
(``from_predicted``) the pose whose hidden digits (``visible_share``) and fingertips (the
contact's reach, the opposition) are judged against this frame's data and ball: the previous
pose where the hand was, not where it is, sees the wrong pixels and a ball that moved with the
hand. One step from the ground truth (``benchmarks/from_truth.py``), the hand lifting the
ball in ``reach`` (frame 140): with two starts LM from the max-sum result (cost 1016) ended at
469, every fingertip 21–52 mm off, for the truth's 278; the predicted pose, 5 mm from the
truth, costs 586 and LM from it ends at 165 (the thumb's tip still 27 mm off). From the truth,
the three starts grade ``fast`` 51 % GOOD instead of 29 %, ``flex`` 99 % instead of 94 %.
Then (``reopen``) each digit in turn
is tried at a few flexion levels (``open_angles``: every flexion of the digit 0, 0.3, 0.6,
0.9 and 1.2 rad, straight to half-closed) and kept so where that lowers the objective: a finger that
stays folded while the real one opens, or flips backwards while the real one closes, gets no
gradient from the robust points term (its data lie beyond the loss's scale), and both starts
may carry it (our ``flex`` sequence: the ring finger folded while it opens, frames 249–270;
the thumb bent back in the fist, 112–143). A digit mostly behind an object (``occluded_share``
over ``reopen_occluded``: the scene shows something in front of most of its surface) is not
tried: its pixels are the object's, so any flexion costs the data nothing and the choice would
be arbitrary (without this rule the levels opened the fingers that hold the ball in ``reach``:
17.9 mm instead of 7.0). The levels lie every 0.3 rad: with 0, 0.6 and 1.2 a thumb closing in
a fist (MCP and IP at 45–48°) had no level near it and was lost for 35 frames (``flex`` draw
0, 28–62, on the machine of 2026-12-16); over six draws each, the finer levels (with the
host's arm retry) gave ``flex`` 131 BAD frames instead of 144, ``reach`` 107 instead of 181,
at +13–27 % device time (docs/results_history.md; measured before the step was split).
Then (``reopen_thumb_distal``) the thumb's MCP and IP alone at each level, its CMC kept: in a
fist the thumb closes at its MCP and IP (40–50° in ``flex``) while its CMC flexion stays
small (−20° to 7°), so a level at every joint puts its metacarpal 30–60° off, and a thumb
bent back had no candidate near the truth. The twist term and these levels were measured
together (``benchmarks/accuracy.py``, three draws, GOOD / BAD %): ``flex`` 89 / 4, 87 / 5,
83 / 10 instead of 94 / 3, 83 / 15, 69 / 26; alone the twist term made it worse (81 / 14,
61 / 33, 63 / 20), the levels alone better (draws 1, 2: 88 / 8, 76 / 15). ``reach`` lost with
them: 89 / 3, 83 / 8, 66 / 21 instead of 88 / 1, 85 / 4, 82 / 8 (draw 2: the thumb's IP closed
to 84–88° for a true 33° from frame 95); abduction and cross stay within the aim in every draw.

A frame without usable data (``obs.ok`` False) is not refined.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from jaxhand import hand as H
from jaxhand import render as R
from jaxhand import rotations as rot
from jaxhand.camera import Intrinsics, pixel_rays_jax
from jaxhand.observation import HandObservation

__all__ = ["RefineConfig", "RefineOutput", "refine", "residuals"]

_AXIS_SAMPLES = (-0.35, 0.0, 0.35)  # along each finger part's axis, fractions of its length
_PALM_SAMPLES = np.array(
    [[x, y, 0.0] for x in (-0.35, 0.0, 0.35) for y in (-0.6, 0.0, 0.6)]
)  # in the palm frame, fractions of (length, breadth/2, -)
_TINY = 1e-6


@dataclasses.dataclass(frozen=True)
class RefineConfig:
    """Parameters of the refinement (hashable, static for ``jit``). Lengths in mm, angles rad.

    ``steps`` LM iterations (fixed budget); ``n_points`` hand pixels sampled per frame;
    ``*_sigma*`` the scale of each residual (its weight is 1/σ²); ``*_robust*`` the Geman–McClure
    scale c of a term, in units of its σ; ``from_previous`` start from the previous
    frame's refined pose when its objective is lower than the max-sum result's, and
    (``digit_starts``) each digit's angles from the other start where that lowers it;
    ``occluder_margin_mm`` how far in front of an axis point the scene must lie for the point
    to count as hidden by it (None: never, every point must lie on the hand's silhouette);
    ``occluded_robust`` the depth term's robust scale where the data lie in front of the model
    (module doc; ``robust`` makes the term symmetric, as it was before); ``reopen``
    then try each digit at each flexion of ``reopen_levels`` (``open_angles``) and keep it so
    where the objective falls, except a digit whose ``occluded_share`` exceeds
    ``reopen_occluded`` (None: every digit; the rule needs ``occluder_margin_mm``, and is off
    without it); ``contact_sigma_mm`` the scale of the contact term (module doc; None: off),
    ``contact_visible`` the ``visible_share`` under which a digit counts as hidden,
    ``contact_touch_mm`` how close to the ball's surface a fingertip touches it,
    ``contact_reach_mm`` how close a hidden digit's tip must lie for the term to hold it there,
    ``contact_palm`` whether the palm is among the contacts a hidden thumb opposes
    (``_opposed``: a ball held against the palm, as in our ``reach``), ``hidden_posture``
    whether a hidden digit keeps its abduction and twist without a ball (module doc, **held
    posture**; needs ``contact_sigma_mm``);
    ``temporal_angle_robust`` the angles' temporal bound c (module doc, **temporal**; None:
    unbounded, quadratic);
    ``held_posture_sigma`` the temporal scale of a held digit's abduction and twist (module
    doc, **held posture**; None: ``temporal_angle_sigma`` like every angle);
    ``dip_ratio`` / ``dip_sigma`` the DIP–PIP coupling (module doc; None: off);
    ``from_predicted`` use the predicted previous pose, where given (module doc);
    ``thumb_twist_sigma`` the scale of the thumb-twist term (module doc; None: off);
    ``reopen_thumb_distal`` also try the thumb's MCP and IP alone at each level (module doc).
    """

    steps: int = 8
    n_points: int = 384
    point_sigma_mm: float = 4.0
    depth_sigma_mm: float = 6.0
    silhouette_sigma_mm: float = 4.0
    robust: float = 3.0
    limit_sigma: float = float(np.deg2rad(2.0))
    temporal_wrist_sigma_mm: float = 30.0
    temporal_rotation_sigma: float = float(np.deg2rad(20.0))
    temporal_angle_sigma: float = float(np.deg2rad(15.0))
    temporal_angle_robust: float | None = 2.0
    occluder_margin_mm: float | None = 15.0
    occluded_robust: float = 1.0
    from_previous: bool = True
    digit_starts: bool = True
    reopen: bool = True
    reopen_levels: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9, 1.2)
    reopen_occluded: float | None = 0.5
    contact_sigma_mm: float | None = 5.0
    contact_visible: float = 0.5
    contact_touch_mm: float = 15.0
    contact_reach_mm: float = 30.0
    contact_palm: bool = True
    hidden_posture: bool = True
    dip_ratio: float | None = 2.0 / 3.0
    dip_sigma: float = float(np.deg2rad(10.0))
    from_predicted: bool = True
    held_posture_sigma: float | None = float(np.deg2rad(1.0))
    thumb_twist_sigma: float | None = float(np.deg2rad(10.0))
    reopen_thumb_distal: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.steps < 1 or self.n_points < 1:
            raise ValueError("steps and n_points must be positive")
        sig = (self.point_sigma_mm, self.depth_sigma_mm, self.silhouette_sigma_mm, self.robust,
               self.occluded_robust,
               self.limit_sigma, self.temporal_wrist_sigma_mm, self.temporal_rotation_sigma,
               self.temporal_angle_sigma)  # fmt: skip
        if self.occluder_margin_mm is not None:
            sig = sig + (self.occluder_margin_mm,)
        if self.reopen_occluded is not None and not 0.0 <= self.reopen_occluded <= 1.0:
            raise ValueError("reopen_occluded is a share: between 0 and 1, or None")
        if not 0.0 <= self.contact_visible <= 1.0:
            raise ValueError("contact_visible is a share: between 0 and 1")
        if self.contact_sigma_mm is not None:
            sig = sig + (self.contact_sigma_mm, self.contact_touch_mm, self.contact_reach_mm)
        if self.held_posture_sigma is not None:
            sig = sig + (self.held_posture_sigma,)
        if self.temporal_angle_robust is not None:
            sig = sig + (self.temporal_angle_robust,)
        if self.thumb_twist_sigma is not None:
            sig = sig + (self.thumb_twist_sigma,)
        if self.dip_ratio is not None:
            if not 0.0 <= self.dip_ratio <= 1.0:
                raise ValueError("dip_ratio is DIP over PIP flexion: between 0 and 1, or None")
            sig = sig + (self.dip_sigma,)
        if not all(s > 0 for s in sig):
            raise ValueError("every sigma and the robust scale must be positive")


class RefineOutput(eqx.Module):
    """``pose`` the refined kinematic pose; ``parts`` its 16 part poses; ``cost_before`` /
    ``cost`` the objective at the max-sum start and at the solution; ``from_previous`` whether
    the previous-frame start won; ``ran`` whether the refinement ran (data was usable)."""

    pose: H.KinematicPose
    parts: H.PartPoses
    cost_before: jax.Array
    cost: jax.Array
    from_previous: jax.Array
    ran: jax.Array


# ----------------------------------------------------------------------------- geometry


def _norm(*xs):
    """Smoothed Euclidean norm of components (finite gradient at 0)."""
    return jnp.sqrt(sum(x * x for x in xs) + _TINY)


def _cylinder_sdf(q, half, rho):
    dx = jnp.abs(q[..., 0]) - half
    dr = _norm(q[..., 1], q[..., 2]) - rho
    return jnp.minimum(jnp.maximum(dx, dr), 0.0) + _norm(jnp.maximum(dx, 0.0), jnp.maximum(dr, 0.0))


def _tip_sdf(q, half, rho):
    s1 = jnp.maximum(half - rho, -half)
    r = _norm(q[..., 1], q[..., 2])
    cap = _norm(q[..., 0] - s1, r) - rho
    dx = -half - q[..., 0]
    dr = r - rho
    cyl = jnp.minimum(jnp.maximum(dx, dr), 0.0) + _norm(jnp.maximum(dx, 0.0), jnp.maximum(dr, 0.0))
    return jnp.where(q[..., 0] > s1, cap, cyl)


def _palm_sdf(q, axes, half):
    """Truncated ellipsoid: the first-order ellipsoid distance k₀(k₀ − 1)/k₁ (k₀ = |q/a|,
    k₁ = |q/a²|; exact on the surface, a close bound near it) intersected with the slab."""
    k0 = _norm(*(q[..., i] / axes[i] for i in range(3)))
    k1 = _norm(*(q[..., i] / (axes[i] * axes[i]) for i in range(3)))
    ell = k0 * (k0 - 1.0) / k1
    return jnp.maximum(ell, jnp.abs(q[..., 0]) - half)


def part_distance(points, parts: H.PartPoses, shape: H.HandShape):
    """(P, 16) signed distance (mm) of points (P, 3) to each part's surface (negative inside).
    Fingers exact; the palm a first-order ellipsoid distance (exact on its surface)."""
    q = jnp.einsum("kji,pkj->pki", parts.rotation, points[:, None, :] - parts.centre[None])
    L, rho = shape.lengths[1:].reshape(5, 3), shape.radii[1:].reshape(5, 3)
    qf = q[:, 1:].reshape(-1, 5, 3, 3)  # (P, finger, level, xyz)
    d_palm = _palm_sdf(q[:, 0], shape.palm_axes, shape.lengths[0] / 2)
    d_cyl = _cylinder_sdf(qf[:, :, :2], L[:, :2] / 2, rho[:, :2])
    d_tip = _tip_sdf(qf[:, :, 2], L[:, 2] / 2, rho[:, 2])
    fingers = jnp.concatenate([d_cyl, d_tip[:, :, None]], axis=2).reshape(-1, 15)
    return jnp.concatenate([d_palm[:, None], fingers], axis=1)


def model_depth(x, y, parts: H.PartPoses, shape: H.HandShape):
    """(P,) depth (mm) of the whole model along rays (x, y, 1) (P,), inf where it is missed."""
    return jnp.min(R.part_depths(x, y, parts, shape), axis=0)


def axis_samples(parts: H.PartPoses, shape: H.HandShape):
    """(15·3 + 9, 3) points inside the model: three along each finger part's axis and a 3 × 3
    grid over the palm's mid-plane."""
    s = jnp.asarray(_AXIS_SAMPLES)
    offsets = s[None, :, None] * shape.lengths[1:, None, None]
    fingers = parts.centre[1:, None] + parts.axis[1:, None] * offsets
    scale = jnp.array([shape.lengths[0], shape.palm_axes[1], 0.0])
    palm = H.palm_point((parts.centre[0], parts.rotation[0]), jnp.asarray(_PALM_SAMPLES) * scale)
    return jnp.concatenate([fingers.reshape(-1, 3), palm])


# ----------------------------------------------------------------------------- data


class _Data(eqx.Module):
    """What the objective reads from the observation (fixed shapes)."""

    points: jax.Array  # (P, 3) mm
    x: jax.Array  # (P,) image-plane ray of each point
    y: jax.Array
    depth: jax.Array  # (P,) observed depth
    weight: jax.Array  # (P,) 1 for a sampled hand pixel, 0 for padding
    silhouette: jax.Array  # (S, S) distance (px) of each crop pixel to the nearest hand pixel
    scene: jax.Array  # (S, S) observed depth of every crop pixel (0: none)
    origin: jax.Array  # (2,) crop origin (u0, v0)
    ball: jax.Array  # (4,) the held ball's centre and radius (NaN: none)


def sample_data(obs: HandObservation, intr: Intrinsics, n_points: int, seed: int = 0) -> _Data:
    """A fixed-size uniform random subset of the crop's hand pixels (padding has weight 0; the
    draw is the same every frame, so equal data give equal results) and the silhouette's
    distance map."""
    S = obs.depth.shape[0]
    valid = obs.depth.reshape(-1) > 0
    key = jax.random.PRNGKey(seed)
    score = jnp.where(valid, jax.random.uniform(key, (S * S,)) + 1.0, 0.0)
    k = min(n_points, S * S)
    top, idx = jax.lax.top_k(score, k)
    rows, cols = idx // S, idx % S
    z = obs.depth.reshape(-1)[idx]
    rays = pixel_rays_jax(cols + obs.origin[0], rows + obs.origin[1], intr)  # (P, 3), z = 1
    points = rays * z[:, None]
    grid = jnp.stack(jnp.meshgrid(jnp.arange(S), jnp.arange(S), indexing="ij"), -1)
    sil = jnp.linalg.norm((grid - obs.nearest).astype(jnp.float32), axis=-1)
    weight = (top > 0).astype(jnp.float32)
    return _Data(points, rays[:, 0], rays[:, 1], jnp.where(weight > 0, z, 1.0), weight, sil,
                 obs.scene, obs.origin, obs.ball)  # fmt: skip


def _bilinear(img, r, c):
    """Bilinear lookup of img (S, S) at continuous (row, col) and whether (row, col) lies in
    the crop (outside it the hand's pixels are unknown)."""
    S = img.shape[0]
    inside = (r >= 0) & (r <= S - 1) & (c >= 0) & (c <= S - 1)
    rc, cc = jnp.clip(r, 0.0, S - 1.0), jnp.clip(c, 0.0, S - 1.0)
    r0 = jnp.clip(jnp.floor(rc), 0, S - 2).astype(jnp.int32)
    c0 = jnp.clip(jnp.floor(cc), 0, S - 2).astype(jnp.int32)
    fr, fc = rc - r0, cc - c0
    v = (img[r0, c0] * (1 - fr) * (1 - fc) + img[r0 + 1, c0] * fr * (1 - fc)
         + img[r0, c0 + 1] * (1 - fr) * fc + img[r0 + 1, c0 + 1] * fr * fc)  # fmt: skip
    return v, inside


# ----------------------------------------------------------------------------- objective


class _Prior(eqx.Module):
    wrist: jax.Array
    rotation: jax.Array
    angles: jax.Array  # (21,) free angles
    contact: jax.Array  # (5,) bool: the digits whose tip must touch the held ball
    opposed: jax.Array  # (3,) where a hidden thumb's tip opposes the fingers (NaN: nowhere)
    twist: jax.Array  # () the calibration's thumb CMC twist (NaN: none)
    held: jax.Array  # (5,) bool: the digits that keep their abduction and twist

    @classmethod
    def of(cls, pose: H.KinematicPose, contact=None, opposed=None, twist=None,
           held=None) -> _Prior:  # fmt: skip
        contact = jnp.zeros(5, bool) if contact is None else contact
        opposed = jnp.full(3, jnp.nan) if opposed is None else opposed
        twist = jnp.asarray(jnp.nan if twist is None else twist, jnp.float32)
        held = contact if held is None else held
        return cls(pose.wrist, pose.palm_rotation, H.free_angles(pose.angles), contact, opposed,
                   twist, held)  # fmt: skip


def _front_surface(parts: H.PartPoses, shape: H.HandShape, data: _Data, intr: Intrinsics, step):
    """On a grid of every ``step``-th crop pixel: each part's rendered depth (16, G), the front
    part and depth (G,), and the scene's depth there (G,)."""
    S = data.scene.shape[0]
    g = jnp.arange(0, S, step)
    rows, cols = (a.ravel() for a in jnp.meshgrid(g, g, indexing="ij"))
    rays = pixel_rays_jax(cols + data.origin[0], rows + data.origin[1], intr)
    d = R.part_depths(rays[:, 0], rays[:, 1], parts, shape)  # (16, G)
    return d, jnp.argmin(d, axis=0), jnp.min(d, axis=0), data.scene[rows, cols]


def occluded_share(
    parts: H.PartPoses,
    shape: H.HandShape,
    data: _Data,
    intr: Intrinsics,
    margin_mm: float,
    step: int = 4,
):
    """(5,) the share of each digit's visible model surface (the pixels, on a grid of every
    ``step``-th crop pixel, where the digit is the model's front surface) behind which the
    scene shows something more than ``margin_mm`` in front of it: a digit hidden by what the
    model does not contain (a held ball, the other hand), not by its own hand. 0 for a digit
    the model does not show."""
    _, front, depth, scene = _front_surface(parts, shape, data, intr, step)
    shown = jnp.isfinite(depth) & (front > 0)
    hidden = shown & (scene > 0) & (scene < depth - margin_mm)
    digit = (front - 1) // 3  # parts 1 + 3k … 3 + 3k are digit k
    n = jnp.stack([jnp.sum(shown & (digit == k)) for k in range(5)])
    h = jnp.stack([jnp.sum(hidden & (digit == k)) for k in range(5)])
    return h / jnp.maximum(n, 1)


def visible_share(
    parts: H.PartPoses,
    shape: H.HandShape,
    data: _Data,
    intr: Intrinsics,
    margin_mm: float,
    step: int = 4,
):
    """(5,) the share of each digit's own silhouette (its three parts rendered alone, on a grid
    of every ``step``-th crop pixel) where it is the model's front surface and the scene shows
    nothing more than ``margin_mm`` in front of it: how much of the digit the camera can see,
    hidden neither by the rest of the hand nor by an object. 1 for a digit the grid misses."""
    d, front, depth, scene = _front_surface(parts, shape, data, intr, step)
    seen = jnp.isfinite(depth) & (front > 0) & ~((scene > 0) & (scene < depth - margin_mm))
    digit = (front - 1) // 3
    share = []
    for k in range(5):
        alone = jnp.sum(jnp.any(jnp.isfinite(d[1 + 3 * k : 4 + 3 * k]), axis=0))
        seen_k = jnp.sum(seen & (digit == k))
        share.append(jnp.where(alone > 0, seen_k / jnp.maximum(alone, 1), 1.0))
    return jnp.stack(share)


def _pose(params, base_rotation):
    angles = H.angles_from_free(params["angles"])
    return H.KinematicPose(params["wrist"], base_rotation @ rot.exp_so3(params["w"]), angles)


def _rho(r, c):
    return r / jnp.sqrt(1.0 + (r / c) ** 2)


def residuals(params, base_rotation, data: _Data, prior: _Prior, shape, limits, intr, cfg):
    """The objective's residual vector (module doc) at ``params`` (wrist, w, free angles)."""
    pose = _pose(params, base_rotation)
    parts = H.forward(pose, shape)
    c = cfg.robust
    wt = data.weight
    d_pts = jnp.min(part_distance(data.points, parts, shape), axis=1)
    r_pts = wt * _rho(d_pts / cfg.point_sigma_mm, c)
    m = model_depth(data.x, data.y, parts, shape)
    hit = jnp.isfinite(m) & (wt > 0)
    dd = (jnp.where(hit, m, data.depth) - data.depth) / cfg.depth_sigma_mm
    # the data in front of the model (dd > 0) may hide it: bounded by the smaller scale
    r_depth = jnp.where(hit, jnp.where(dd > 0, _rho(dd, cfg.occluded_robust), _rho(dd, c)), 0.0)
    s = axis_samples(parts, shape)
    z = jnp.maximum(s[:, 2], 100.0)
    u = intr.fx * s[:, 0] / z + intr.cx
    v = intr.fy * s[:, 1] / z + intr.cy
    r, col = v - data.origin[1], u - data.origin[0]
    px, in_crop = _bilinear(data.silhouette, r, col)
    any_data = jnp.any(data.weight > 0)
    seen = in_crop & any_data
    if cfg.occluder_margin_mm is not None:  # something in front: the sample may be hidden there
        S = data.scene.shape[0]
        ri = jnp.clip(jnp.round(r), 0, S - 1).astype(jnp.int32)
        ci = jnp.clip(jnp.round(col), 0, S - 1).astype(jnp.int32)
        front = data.scene[ri, ci]
        seen = seen & ~((front > 0) & (front < s[:, 2] - cfg.occluder_margin_mm))
    r_sil = jnp.where(seen, _rho(px * z / intr.fx / cfg.silhouette_sigma_mm, c), 0.0)
    r_lim = limits.distance(pose.angles).ravel() / cfg.limit_sigma
    r_wrist = (pose.wrist - prior.wrist) / cfg.temporal_wrist_sigma_mm
    r_rot = rot.log_so3(prior.rotation.T @ pose.palm_rotation) / cfg.temporal_rotation_sigma
    r_ang = (params["angles"] - prior.angles) / cfg.temporal_angle_sigma
    # bounded: a small step costs (Δ/σ)², leaving a wrong pose at most c² (module doc)
    r_free = r_ang if cfg.temporal_angle_robust is None else _rho(r_ang, cfg.temporal_angle_robust)
    if cfg.held_posture_sigma is not None and cfg.contact_sigma_mm is not None:
        held = prior.held[_DIGIT_OF_FREE] & _NON_FLEXION
        r_free = jnp.where(held, r_ang * cfg.temporal_angle_sigma / cfg.held_posture_sigma, r_free)
    r = [r_pts, r_depth, r_sil, r_lim, r_wrist, r_rot, r_free]
    if cfg.thumb_twist_sigma is not None:  # the thumb's CMC twist stays the calibration's
        known = jnp.isfinite(prior.twist)
        gap = params["angles"][_THUMB_TWIST] - jnp.where(known, prior.twist, 0.0)
        r.append(jnp.where(known, gap / cfg.thumb_twist_sigma, 0.0)[None])
    if cfg.dip_ratio is not None:  # a finger's DIP flexes with its PIP (tendon coupling)
        a = params["angles"]
        r.append((a[_DIP] - cfg.dip_ratio * a[_PIP]) / cfg.dip_sigma)
    if cfg.contact_sigma_mm is not None:  # a hidden digit of a hand holding a ball touches it
        # through the digits' angles only: the ball places a hidden digit on the hand, it does
        # not move the hand (whose place the data know better than the remembered ball's)
        fixed = dict(params, wrist=jax.lax.stop_gradient(params["wrist"]),
                     w=jax.lax.stop_gradient(params["w"]))  # fmt: skip
        tips = H.keypoints(H.forward(_pose(fixed, base_rotation), shape), shape)
        tips = tips[H.TIP_KEYPOINTS, :]
        ball = jnp.where(jnp.isfinite(data.ball), data.ball, 0.0)
        gap = jnp.sqrt(jnp.sum((tips - ball[:3]) ** 2, axis=-1) + _TINY) - ball[3]
        r.append(jnp.where(prior.contact, gap / cfg.contact_sigma_mm, 0.0))
        # the thumb opposes the fingers across the ball (a grasp's opposition)
        on = prior.contact[0] & jnp.all(jnp.isfinite(prior.opposed))
        to = jnp.where(on, tips[0] - jnp.where(on, prior.opposed, 0.0), 0.0)
        r.append(to / cfg.contact_sigma_mm)
    return jnp.concatenate(r)


# the free angles (hand.FREE_DOF, row-major) of each digit: thumb CMC f, a, t, MCP, IP; then
# for each finger MCP f, a, PIP, DIP
DIGIT_FREE = tuple(tuple(range(5)) if k == 0 else tuple(range(4 * k + 1, 4 * k + 5))
                   for k in range(5))  # fmt: skip
_FLEXIONS = ((0, 3, 4), (0, 2, 3))  # among a digit's free angles: the thumb's; a finger's
_PIP = np.array([DIGIT_FREE[k][2] for k in range(1, 5)])  # the fingers' PIP flexions
_DIP = np.array([DIGIT_FREE[k][3] for k in range(1, 5)])  # and their DIP flexions
_THUMB_TWIST = DIGIT_FREE[0][2]  # the thumb's CMC twist among the free angles
_THUMB_DISTAL = np.asarray(DIGIT_FREE[0][3:5])  # and its MCP and IP flexions
_DIGIT_OF_FREE = np.array([k for k in range(5) for _ in DIGIT_FREE[k]])


def _flexion_index(digit: int) -> np.ndarray:
    """The free-angle indices of digit ``digit``'s flexions."""
    return np.asarray(DIGIT_FREE[digit])[list(_FLEXIONS[min(digit, 1)])]


_NON_FLEXION = ~np.isin(np.arange(21), np.concatenate([_flexion_index(k) for k in range(5)]))


def open_angles(free, digit: int, level: float = 0.0):
    """The free angles with digit ``digit`` (0 thumb … 4 little) at flexion ``level`` (rad):
    every flexion of the digit set to it, 0 straightens it (a finger keeps its MCP abduction;
    the thumb keeps its CMC abduction and twist)."""
    return free.at[_flexion_index(digit)].set(level)


def _surface_gap(tips, ball):
    """(n,) how far each of ``tips`` (n, 3) lies from the surface of ``ball`` (centre, radius;
    NaN where the ball is NaN)."""
    return jnp.abs(jnp.linalg.norm(tips - ball[:3], axis=-1) - ball[3])


def _opposed(tips, ball, cfg, palm_normal=None):
    """(3,) the point of the ball's surface where a hidden thumb's tip balances the grasp's other
    contacts: opposite, seen from the ball's centre, the sum of their directions — the index
    and middle fingertips that touch the ball (within ``contact_touch_mm`` of its surface), the
    thumb's partners in a precision grasp (the "virtual finger" of Arbib, Iberall & Lyons 1985),
    or the ring and little fingertips that do when neither of those does — and, with
    ``contact_palm`` and ``palm_normal`` (the palm's dorsal normal, (3,): the direction from
    a ball on the palmar side towards the palm), the palm the ball is pressed against; NaN
    when no fingertip touches. (Frictionless contacts are in balance
    when their unit normals sum to zero.)"""
    c, r = ball[:3], ball[3]
    fingers = tips[1:]
    touch = (_surface_gap(fingers, ball) < cfg.contact_touch_mm) & jnp.all(jnp.isfinite(ball))
    lead = touch & jnp.array([True, True, False, False])
    use = jnp.where(jnp.any(lead), lead, touch)
    d = fingers - c
    n = d / jnp.sqrt(jnp.sum(d * d, axis=-1, keepdims=True) + _TINY)
    toward = jnp.sum(jnp.where(use[:, None], n, 0.0), axis=0)
    if cfg.contact_palm and palm_normal is not None:
        toward = toward + palm_normal
    norm = jnp.linalg.norm(toward)
    ok = jnp.any(use) & (norm > 1e-3)
    return jnp.where(ok, c - r * toward / jnp.where(ok, norm, 1.0), jnp.nan)


def _params_from(pose: H.KinematicPose, base_rotation):
    w = rot.log_so3(base_rotation.T @ pose.palm_rotation)
    return {"wrist": pose.wrist, "w": w, "angles": H.free_angles(pose.angles)}


def refine(
    parts: H.PartPoses,
    previous: H.PartPoses,
    obs: HandObservation,
    shape: H.HandShape,
    limits: H.JointLimits,
    intr: Intrinsics,
    cfg: RefineConfig = RefineConfig(),
    predicted: H.PartPoses | None = None,
    rest_twist=None,
) -> RefineOutput:
    """Refine the chosen part poses ``parts`` against ``obs`` (module doc); ``previous`` is the
    previous frame's (refined) part poses, the temporal term's centre and the second start;
    ``predicted`` (optional) the previous pose moved by the motion model (a translation of
    ``previous``, as ``HandState.predicted`` makes: its start keeps ``previous``'s angles): with
    ``from_predicted``, the third start, and the pose whose hidden digits and fingertips are
    judged against this frame's data and ball; ``rest_twist`` (optional, rad) the thumb's CMC
    twist of the calibration, the thumb-twist term's centre (None: the term is 0).
    Traceable: call it inside ``jit`` (the tracker's device step does)."""
    data = sample_data(obs, intr, cfg.n_points, cfg.seed)
    pose0, _ = H.inverse(parts, shape)
    prev_pose, _ = H.inverse(previous, shape)
    use_predicted = cfg.from_predicted and predicted is not None
    here = predicted if use_predicted else previous  # the previous pose where the hand is now
    contact = opposed = None
    if cfg.contact_sigma_mm is not None:  # the digits the previous pose showed little of
        margin = 1e9 if cfg.occluder_margin_mm is None else cfg.occluder_margin_mm
        hidden = visible_share(here, shape, data, intr, margin) < cfg.contact_visible
        tips = H.keypoints(here, shape)[H.TIP_KEYPOINTS, :]
        opposed = _opposed(tips, obs.ball, cfg, here.rotation[0][:, 2])
        # near the ball, or (the thumb) opposite fingers that touch it: a hidden digit far
        # from the ball is not pulled onto it
        near = _surface_gap(tips, obs.ball) < cfg.contact_reach_mm
        near = near.at[0].set(near[0] | jnp.all(jnp.isfinite(opposed)))
        contact = hidden & near & jnp.all(jnp.isfinite(obs.ball))
    held = None
    if cfg.contact_sigma_mm is not None and cfg.hidden_posture:
        held = contact | hidden
    prior = _Prior.of(prev_pose, contact, opposed, rest_twist, held)
    base = pose0.palm_rotation
    args = (data, prior)

    def fn(p, a):
        return residuals(p, base, a[0], a[1], shape, limits, intr, cfg)

    def cost(p):
        r = fn(p, args)
        return jnp.sum(r * r)

    def pick(m, a, b):  # b where m, else a
        return jax.tree.map(lambda x, y: jnp.where(m, y, x), a, b)

    def keep_better(start, best, cand, allowed=True):
        """(start, its cost) with ``cand`` in its place where allowed and of lower cost."""
        cc = cost(cand)
        better = (cc < best) & allowed
        return pick(better, start, cand), jnp.where(better, cc, best)

    def per_digit(start, best, candidate, skip=None):
        """Each digit in turn (but the ``skip`` ones): keep candidate(start, digit) where it
        lowers the cost; (start, its cost), ``best`` the cost of ``start`` (None: unknown)."""
        best = cost(start) if best is None else best
        for digit in range(5):
            allowed = True if skip is None else ~skip[digit]
            start, best = keep_better(start, best, candidate(start, digit), allowed)
        return start, best

    solver = optx.LevenbergMarquardt(rtol=0.0, atol=0.0)
    start = from_max_sum = _params_from(pose0, base)
    c0 = cost(start)
    # the cost of start, once a candidate has been compared with it (recomputed after the
    # whole-pose choice: carrying the chosen start's cost instead changes the rounding, 2e-4 mm
    # on frame 1, and a chaotic run goes another way from there)
    best = None
    if cfg.from_previous:
        other = _params_from(prev_pose, base)
        c_other = cost(other)
        use_prev = c_other < c0
        start = pick(use_prev, start, other)
        if use_predicted:  # the previous pose where the motion model puts it (same angles)
            moved = dict(other, wrist=other["wrist"] + predicted.centre[0] - previous.centre[0])
            use_moved = cost(moved) < jnp.minimum(c0, c_other)
            start, use_prev = pick(use_moved, start, moved), use_prev | use_moved
        if cfg.digit_starts:  # then each digit from whichever start explains it better
            alt = jnp.where(use_prev, from_max_sum["angles"], other["angles"])

            def from_other(p, digit):
                idx = np.asarray(DIGIT_FREE[digit])
                return dict(p, angles=p["angles"].at[idx].set(alt[idx]))

            start, best = per_digit(start, best, from_other)
    else:
        use_prev = jnp.asarray(False)
    if cfg.reopen:  # a digit stuck folded while it opened: no gradient reaches it (robust loss)
        skip = None
        if cfg.reopen_occluded is not None and cfg.occluder_margin_mm is not None:
            # a digit behind an object has nothing to open to: its pixels are the object's
            at = H.forward(_pose(start, base), shape)
            skip = (
                occluded_share(at, shape, data, intr, cfg.occluder_margin_mm) > cfg.reopen_occluded
            )
        for level in cfg.reopen_levels:
            start, best = per_digit(
                start,
                best,
                lambda p, digit, level=level: dict(
                    p, angles=open_angles(p["angles"], digit, level)
                ),
                skip,
            )
        if cfg.reopen_thumb_distal:  # then the thumb's MCP and IP alone, its CMC kept
            best = cost(start) if best is None else best
            allowed = True if skip is None else ~skip[0]
            for level in cfg.reopen_levels:
                cand = dict(start, angles=start["angles"].at[_THUMB_DISTAL].set(level))
                start, best = keep_better(start, best, cand, allowed)
    sol = optx.least_squares(fn, solver, start, args, max_steps=cfg.steps, throw=False)
    c = cost(sol.value)
    # LM accepts only decreasing steps; be explicit, and never refine without data
    keep = (c <= c0) & obs.ok
    value = pick(keep, from_max_sum, sol.value)
    pose = _pose(value, base)
    return RefineOutput(
        pose=pose,
        parts=H.forward(pose, shape),
        cost_before=c0,
        cost=jnp.where(keep, c, c0),
        from_previous=keep & use_prev,
        ran=obs.ok,
    )
