"""The subject's hand shape from the depth data: lengths, radii, palm size and attachments fitted
jointly with one pose per frame to K chosen frames (the thesis measured each hand by hand and
named this future work, §5.1; hmodel, Tkach et al. 2016/2017, calibrates while it tracks).

    tracked frames (their data and poses) ─► :func:`choose_frames` (poses and views that differ)
        ─► :func:`calibrate`: Levenberg–Marquardt (optimistix) over the shape θ and K poses of
           Σ_k ‖refinement residuals of frame k at (θ, pose_k)‖² + ‖(θ − θ₀) / σ‖²
        ─► the shape, each parameter's standard deviation (Gauss–Newton: (JᵀJ)⁻¹), the poses

The shape is parameterised about a base shape (the one tracking started with): log factors of the
16 lengths, the 15 finger radii and the palm's 3 semi-axes, and offsets (mm) of the 5 finger
attachments (the thumb's base among them). The prior (``ShapePrior``, widths from the spread of
Buchholz et al. 1992's proportions) holds every parameter the frames do not constrain at its
base value. The data terms are the refinement's (``jaxhand.refine``: hand points to the model's
surfaces, rendered against observed depth, axes on the silhouette; robust), so calibrating
minimises the same objective the tracker refines with, now over the shape as well.

``CalibrationConfig.mode`` says when the tracker calibrates: ``"initial"`` once, after its first
``after`` frames; ``"online"`` then again every ``every`` frames from the frames seen so far,
with a parameter whose deviation falls below ``freeze`` held where it is; ``"off"`` never.
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jaxhand import hand as H
from jaxhand import least_squares
from jaxhand import rotations as rot
from jaxhand.camera import Intrinsics
from jaxhand.refine import (
    ContourTerm,
    Data,
    Prior,
    RefineConfig,
    params_from,
    pose_of,
    residuals,
    sample_data,
)

__all__ = [
    "MODES",
    "Calibration",
    "Calibrator",
    "CalibrationConfig",
    "CalibrationFrame",
    "ShapePrior",
    "calibrate",
    "calibrate_recording",
    "choose_frames",
    "frame_data",
    "shape_of",
]

MODES = ("off", "initial", "online")


@dataclasses.dataclass(frozen=True)
class ShapePrior:
    """Standard deviations of the shape about its base: ``length`` of the lengths' log factors
    (0.12 ≈ ±12 %) and ``attach_mm`` of the finger attachments' offsets, both None to hold
    them at the base's; ``radius`` of one log factor common to all finger radii (0.10: the
    spread of finger breadth at a given hand length) and ``radius_part`` of each part's own
    about it (a subject's fingers are thicker or thinner together; a part's radius alone is
    poorly seen at a metre, and would follow the noise); ``palm`` of the palm semi-axes' log
    factors (along, across, thick). The defaults are for a base whose lengths were measured
    (fitted to a start's 21 keypoints): the keypoints fix the bones, so the depth fits only
    what they do not see, the radii and the palm's width and thickness. The depth cannot place
    the wrist (the forearm continues the palm, and a hand mask keeps some of it), and with
    thousands of residuals against one prior term it would lengthen the palm through any
    width. :data:`UNMEASURED` is the prior of a base nobody measured (a detected start's
    lengths are the library's)."""

    length: float | None = None
    radius: float = 0.10
    radius_part: float = 0.05
    palm: tuple[float, float, float] = (0.04, 0.10, 0.20)
    attach_mm: float | None = None

    def __post_init__(self) -> None:
        held = (self.length is None) == (self.attach_mm is None)
        if not (held and (self.length is None or (self.length > 0 and self.attach_mm > 0))
                and self.radius > 0 and self.radius_part > 0 and len(self.palm) == 3
                and all(p > 0 for p in self.palm)):  # fmt: skip
            raise ValueError(f"ShapePrior widths must be positive (lengths and attachments "
                             f"both None: held), got {self}")  # fmt: skip

    @property
    def holds_lengths(self) -> bool:
        """Whether the lengths and attachments are held at the base's (not fitted)."""
        return self.length is None


UNMEASURED = ShapePrior(length=0.12, radius=0.10, radius_part=0.05, palm=(0.12, 0.12, 0.20),
                        attach_mm=6.0)  # fmt: skip
"""The prior about a base shape whose lengths nobody measured (proportions of Buchholz et al.
1992 at one scale: their spread across adults is about ±10 %)."""


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """When and how the tracker calibrates the hand's shape (module doc): ``mode`` ("off",
    "initial", "online"); ``frames`` K, how many tracked frames one calibration fits; ``after``
    the frames tracked before the first; ``every`` (online) the frames between two; ``pool``
    how many usable frames are kept to choose from; ``max_outlier`` the largest outlier share
    of a usable frame; ``steps`` Levenberg–Marquardt iterations; ``n_points`` hand pixels a
    frame; ``freeze`` (online) the log-factor deviation (and ``freeze`` × 25 mm for an
    attachment) under which a parameter is frozen; ``prior`` the widths about a measured base
    (a start fitted to keypoints, or a given shape), ``unmeasured`` about any other."""

    mode: str = "off"
    frames: int = 6
    after: int = 10
    every: int = 30
    pool: int = 60
    max_outlier: float = 0.35
    steps: int = 12
    n_points: int = 384
    freeze: float = 0.01
    prior: ShapePrior = ShapePrior()
    unmeasured: ShapePrior = UNMEASURED

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"calibration mode must be one of {', '.join(MODES)}, got "
                             f"{self.mode!r}")  # fmt: skip
        for name in ("frames", "after", "every", "pool", "steps", "n_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"CalibrationConfig.{name} must be positive")
        if self.pool < self.frames:
            raise ValueError("CalibrationConfig.pool must hold at least `frames` frames")
        if not 0.0 <= self.max_outlier <= 1.0:
            raise ValueError("CalibrationConfig.max_outlier is a share: between 0 and 1")

    def usable(self, quality: dict) -> bool:
        """Whether a tracked frame (its quality.csv row) is good enough to calibrate from: it
        had data, was neither lost nor of low quality, and explains all but ``max_outlier`` of
        its hand pixels."""
        q = quality
        bad = q["no_data"] or q["lost"] or q["low_quality"]
        return bool(not bad and q["outlier_share"] <= self.max_outlier)

    def due(self, tracked: int) -> bool:
        """Whether to calibrate once ``tracked`` frames have been tracked."""
        if self.mode == "off" or tracked < self.after:
            return False
        if tracked == self.after:
            return True
        return self.mode == "online" and (tracked - self.after) % self.every == 0


class CalibrationFrame(eqx.Module):
    """One tracked frame as the calibration sees it: its ``data`` (``refine.Data``), the
    ``pose`` tracked there, its ``position`` in the recording and ``features`` (what
    :func:`choose_frames` compares: the free angles and the palm's rotation, rad)."""

    data: Data
    pose: H.KinematicPose
    features: np.ndarray
    position: int = eqx.field(static=True)


class Calibration(eqx.Module):
    """A calibrated shape: ``shape``; ``std`` each parameter's standard deviation in mm (a
    ``HandShape`` of deviations: lengths, radii, palm axes, attachments); ``theta`` and
    ``theta_std`` the log factors / offsets about the base and their deviations; ``poses``
    the fitted pose of each frame; ``cost_before`` / ``cost`` the objective at the start and
    the end; ``positions`` the frames it used."""

    shape: H.HandShape
    std: H.HandShape
    theta: dict
    theta_std: dict
    poses: H.KinematicPose
    cost_before: float
    cost: float
    positions: tuple[int, ...] = eqx.field(static=True)

    def to_dict(self) -> dict:
        """JSON-ready: the shape and its deviations (mm), the frames, the costs."""
        return {"shape": self.shape.to_dict(), "std_mm": self.std.to_dict(),
                "handedness": self.shape.handedness, "frames": list(self.positions),
                "cost_before": float(self.cost_before), "cost": float(self.cost)}  # fmt: skip


# ----------------------------------------------------------------------------- the shape θ


def zero_theta() -> dict:
    """θ at the base shape: every log factor and offset 0."""
    return {"log_len": jnp.zeros(H.N_PARTS), "log_rad": jnp.zeros(H.N_PARTS - 1),
            "log_palm": jnp.zeros(3), "attach": jnp.zeros((5, 3))}  # fmt: skip


def shape_of(theta: dict, base: H.HandShape) -> H.HandShape:
    """The shape θ stands for about ``base`` (traceable)."""
    radii = base.radii * jnp.concatenate([jnp.ones(1), jnp.exp(theta["log_rad"])])
    return H.HandShape(base.lengths * jnp.exp(theta["log_len"]), radii,
                       base.palm_axes * jnp.exp(theta["log_palm"]),
                       base.attachments + theta["attach"], side=base.side)  # fmt: skip


def theta_of(shape: H.HandShape, base: H.HandShape) -> dict:
    """θ of ``shape`` about ``base`` (the inverse of :func:`shape_of`)."""
    return {"log_len": jnp.log(shape.lengths / base.lengths),
            "log_rad": jnp.log(shape.radii[1:] / base.radii[1:]),
            "log_palm": jnp.log(shape.palm_axes / base.palm_axes),
            "attach": shape.attachments - base.attachments}  # fmt: skip


def prior_sigma(prior: ShapePrior) -> dict:
    """The prior standard deviations of the solve's variables (:func:`_split` of θ: the radii
    as a common ``rad_scale`` and each part's ``log_rad`` about it); held lengths and
    attachments get a width a ten-thousandth of the unmeasured one (they do not move)."""
    held = prior.holds_lengths
    return {"log_len": jnp.full(H.N_PARTS, 1e-4 * UNMEASURED.length if held else prior.length),
            "rad_scale": jnp.asarray(prior.radius, jnp.float32),
            "log_rad": jnp.full(H.N_PARTS - 1, prior.radius_part),
            "log_palm": jnp.asarray(prior.palm, jnp.float32),
            "attach": jnp.full((5, 3), 1e-4 * UNMEASURED.attach_mm if held
                               else prior.attach_mm)}  # fmt: skip


def _split(theta: dict) -> dict:
    """The solve's variables of θ: the radii's log factors as their mean and the rest."""
    scale = jnp.mean(theta["log_rad"])
    return {**theta, "rad_scale": scale, "log_rad": theta["log_rad"] - scale}


def _join(psi: dict) -> dict:
    """θ of the solve's variables (the inverse of :func:`_split`)."""
    theta = {k: v for k, v in psi.items() if k != "rad_scale"}
    return {**theta, "log_rad": psi["log_rad"] + psi["rad_scale"]}


def std_mm(shape: H.HandShape, theta_std: dict) -> H.HandShape:
    """θ's deviations as millimetres of ``shape`` (a factor's deviation × the size)."""
    radii = shape.radii * jnp.concatenate([jnp.zeros(1), theta_std["log_rad"]])
    return H.HandShape(shape.lengths * theta_std["log_len"], radii,
                       shape.palm_axes * theta_std["log_palm"], theta_std["attach"],
                       side=shape.side)  # fmt: skip


# ----------------------------------------------------------------------------- frames


def objective_config(refine: RefineConfig) -> RefineConfig:
    """The refinement's objective as calibration uses it: its data terms, limits, coupling and
    the pose against the tracked one, without the held ball's contact rules (a frame's ball is
    not kept) or the fingers' collision term (the radii are what it measures: fingers pressed
    together would be thinned rather than moved apart), with the model's contour on the
    silhouette (without it nothing stops a radius from growing over pixels that are not the
    hand's)."""
    return refine.replace(contact=None, held=None, collision=None, contour=ContourTerm())


@functools.partial(jax.jit, static_argnames=("intr", "n_points", "seed"))
def _frame_data(obs, parts, shape, intr: Intrinsics, n_points: int, seed: int):
    """The frame's data, its kinematic pose and :func:`choose_frames`' features, compiled once
    (this runs on every usable frame while tracking)."""
    pose, _ = H.inverse(parts, shape)
    features = jnp.concatenate([H.free_angles(pose.angles), rot.log_so3(pose.palm_rotation)])
    return sample_data(obs, intr, n_points, seed), pose, features


def frame_data(obs, parts: H.PartPoses, shape: H.HandShape, intr: Intrinsics, position: int,
               n_points: int = 384, seed: int = 0) -> CalibrationFrame:  # fmt: skip
    """A :class:`CalibrationFrame` from a tracked frame: its ``HandObservation`` ``obs`` and
    the part poses tracked there (``shape`` the shape they were tracked with)."""
    parts = H.PartPoses(jnp.asarray(parts.centre), jnp.asarray(parts.rotation))
    data, pose, features = jax.device_get(_frame_data(obs, parts, shape, intr, int(n_points),
                                                      int(seed)))  # fmt: skip
    return CalibrationFrame(data, pose, np.asarray(features, np.float64), int(position))


def choose_frames(frames: list[CalibrationFrame], k: int) -> list[CalibrationFrame]:
    """``k`` of ``frames`` whose poses and views differ most (farthest-point order in the free
    angles and the palm's rotation, rad, from the first frame): frames that show the hand
    otherwise constrain different parameters; the first ``k`` of a still hand constrain one
    view only. All of them when there are at most ``k``; returned in recording order."""
    if len(frames) <= k:
        return sorted(frames, key=lambda f: f.position)
    x = np.stack([f.features for f in frames])
    chosen = [0]
    d = np.linalg.norm(x - x[0], axis=1)
    while len(chosen) < k:
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    return sorted((frames[i] for i in chosen), key=lambda f: f.position)


# ----------------------------------------------------------------------------- the solve


def _residuals(y, args, intr, cfg):
    """Every frame's refinement residuals (masked by its weight) and the shape's prior
    residuals; ``y["theta"]`` holds the solve's variables (:func:`_split`)."""
    datas, priors, bases, mask, base_shape, centre, sigma, limits = args
    shape = shape_of(_join(y["theta"]), base_shape)

    def one(params, base, data, prior):
        return residuals(params, base, data, prior, shape, limits, intr, cfg)

    r = jax.vmap(one)(y["poses"], bases, datas, priors) * mask[:, None]
    dev = jax.tree.map(lambda t, c, s: ((t - c) / s).ravel(), y["theta"], centre, sigma)
    return jnp.concatenate([r.ravel(), *jax.tree.leaves(dev)])


@functools.partial(jax.jit, static_argnames=("intr", "cfg", "steps"))
def _solve(datas, poses, mask, base_shape, theta0, centre, sigma, limits, intr, cfg, steps):
    bases = poses.palm_rotation
    priors = jax.vmap(lambda p: Prior.of(p))(poses)
    params = jax.vmap(params_from)(poses, bases)
    args = (datas, priors, bases, mask, base_shape, centre, sigma, limits)
    y0 = {"theta": theta0, "poses": params}

    def fn(y, a):
        return _residuals(y, a, intr, cfg)

    sol = least_squares.solve(fn, y0, args, steps)
    c0, c = jnp.sum(fn(y0, args) ** 2), jnp.sum(fn(sol.value, args) ** 2)
    y = jax.tree.map(lambda a, b: jnp.where(c <= c0, a, b), sol.value, y0)
    # Gauss–Newton covariance of θ: (JᵀJ)⁻¹ at the solution, the poses' uncertainty included
    flat_theta, unravel_theta = ravel_pytree(y["theta"])
    flat_poses, unravel_poses = ravel_pytree(y["poses"])
    n_theta = flat_theta.size

    def flat_fn(v):
        return fn({"theta": unravel_theta(v[:n_theta]), "poses": unravel_poses(v[n_theta:])}, args)

    flat = jnp.concatenate([flat_theta, flat_poses])
    jac = jax.jacfwd(flat_fn)(flat)
    normal = jac.T @ jac + 1e-9 * jnp.eye(flat.size)
    cov = jnp.linalg.inv(normal)
    # θ is linear in the solve's variables: its covariance is A·Cov·Aᵀ
    flat_join, unravel_join = ravel_pytree(_join(y["theta"]))
    A = jax.jacfwd(lambda v: ravel_pytree(_join(unravel_theta(v)))[0])(flat_theta)
    cov_theta = A @ cov[:n_theta, :n_theta] @ A.T
    std = unravel_join(jnp.sqrt(jnp.clip(jnp.diag(cov_theta), 0.0)))
    pose = jax.vmap(pose_of)(y["poses"], bases)
    return _join(y["theta"]), std, pose, c0, jnp.minimum(c, c0)


def calibrate(
    frames: list[CalibrationFrame],
    base: H.HandShape,
    limits: H.JointLimits,
    intr: Intrinsics,
    *,
    refine: RefineConfig | None = None,
    config: CalibrationConfig | None = None,
    start: H.HandShape | None = None,
    frozen: dict | None = None,
) -> Calibration:
    """Fit the shape (about ``base``, the prior's centre) and one pose per frame to ``frames``
    (at most ``config.frames`` of them, e.g. :func:`choose_frames`'; fewer are padded, so
    every call of a configuration compiles once). ``start`` the shape the solve starts from
    (default ``base``); ``frozen`` a θ-like pytree of booleans: the parameters held at
    ``start``'s value instead of the prior's (online calibration freezes what earlier
    calibrations pinned down). Raises ValueError without frames."""
    config = CalibrationConfig() if config is None else config
    cfg = objective_config(RefineConfig() if refine is None else refine)
    if not frames:
        raise ValueError("calibration needs at least one tracked frame")
    frames = list(frames)[: config.frames]
    k = config.frames
    mask = np.zeros(k, np.float32)
    mask[: len(frames)] = 1.0
    padded = frames + [frames[-1]] * (k - len(frames))
    datas = jax.tree.map(lambda *xs: jnp.stack(xs), *[f.data for f in padded])
    poses = jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]),
                         *[f.pose for f in padded])  # fmt: skip
    sigma, centre = prior_sigma(config.prior), _split(zero_theta())
    theta0 = centre if start is None else _split(theta_of(start, base))
    if frozen is not None:  # a frozen parameter is held at its value in ``start``
        frozen = {**frozen, "rad_scale": np.all(frozen["log_rad"])}
        sigma = jax.tree.map(lambda s, f: jnp.where(f, 1e-4 * s, s), sigma, frozen)
        centre = jax.tree.map(lambda c, t, f: jnp.where(f, t, c), centre, theta0, frozen)
    theta, theta_std, fitted, c0, c = _solve(datas, poses, jnp.asarray(mask), base, theta0,
                                             centre, sigma, limits, intr, cfg,
                                             int(config.steps))  # fmt: skip
    theta, theta_std = jax.device_get(theta), jax.device_get(theta_std)
    shape = jax.device_get(shape_of(theta, base))
    n = len(frames)
    fitted = jax.tree.map(lambda a: np.asarray(a)[:n], jax.device_get(fitted))
    return Calibration(shape, jax.device_get(std_mm(shape, theta_std)), theta, theta_std,
                       fitted, float(c0), float(c), tuple(f.position for f in frames))  # fmt: skip


def frozen_after(calibration: Calibration, freeze: float) -> dict:
    """Which θ entries a calibration pinned down: a log factor whose deviation is below
    ``freeze``, an attachment offset below ``freeze`` × 25 mm (a θ-like pytree of booleans)."""
    s = calibration.theta_std
    return {"log_len": np.asarray(s["log_len"]) < freeze,
            "log_rad": np.asarray(s["log_rad"]) < freeze,
            "log_palm": np.asarray(s["log_palm"]) < freeze,
            "attach": np.asarray(s["attach"]) < 25.0 * freeze}  # fmt: skip


# ----------------------------------------------------------------------------- while tracking


class Calibrator:
    """The tracker's calibration memory: the usable frames seen so far (at most
    ``config.pool``; when full the frame most like another is dropped), when the next
    calibration is due, what earlier ones froze, and every calibration made (``events``: the
    position from which each shape holds, with :meth:`Calibration.to_dict`'s contents).
    ``base`` is the shape tracking started with, the prior's centre; ``measured`` whether its
    lengths were measured (``CalibrationConfig.prior``; else ``unmeasured``)."""

    def __init__(self, config: CalibrationConfig, base: H.HandShape, measured: bool = True):
        self.config = config
        if not measured:
            self.config = dataclasses.replace(config, prior=config.unmeasured)
        self.base = base
        self.frames: list[CalibrationFrame] = []
        self.frozen: dict | None = None
        self.events: list[dict] = []
        self.tracked = 0

    @property
    def version(self) -> int:
        """How many calibrations have been made (0: the start's shape is in force)."""
        return len(self.events)

    def offer(self, frame: CalibrationFrame | None) -> None:
        """Count a tracked frame and keep it when usable (``frame`` None: not usable)."""
        self.tracked += 1
        if frame is None:
            return
        self.frames.append(frame)
        if len(self.frames) > self.config.pool:
            x = np.stack([f.features for f in self.frames])
            d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.diag(np.full(len(x), np.inf))
            del self.frames[int(np.argmin(d.min(axis=1)))]

    @property
    def wants_frames(self) -> bool:
        """Whether a later calibration can use the next frame (not once "initial" is done)."""
        return self.config.mode == "online" or self.version == 0

    def due(self) -> bool:
        """Whether a calibration is due now (``CalibrationConfig.due``) and has frames."""
        return bool(self.frames) and self.config.due(self.tracked)

    def run(self, shape: H.HandShape, limits, intr, refine: RefineConfig) -> Calibration:
        """Calibrate from the chosen frames, starting from ``shape`` (the one in force), and
        remember the result (its frozen parameters, online)."""
        chosen = choose_frames(self.frames, self.config.frames)
        cal = calibrate(chosen, self.base, limits, intr, refine=refine, config=self.config,
                        start=shape, frozen=self.frozen)  # fmt: skip
        self.remember(cal.to_dict(), cal)
        return cal

    def remember(self, event: dict, cal: Calibration | None = None) -> None:
        """Record a calibration (``event`` as :meth:`Calibration.to_dict` gives it; from a
        resumed run's calibration.json when ``cal`` is None)."""
        event = {**event, "from_position": self.tracked}
        if self.config.mode == "online":
            if cal is not None:
                now = frozen_after(cal, self.config.freeze)
                event["frozen"] = {k: np.asarray(v).tolist() for k, v in now.items()}
            if "frozen" in event:
                now = {k: np.asarray(v, bool) for k, v in event["frozen"].items()}
                self.frozen = now if self.frozen is None else jax.tree.map(
                    np.logical_or, self.frozen, now)  # fmt: skip
        self.events.append(event)


# ----------------------------------------------------------------------------- a recording


def calibrate_recording(recording, *, frames=None, track: int | None = None, config=None,
                        shape: H.HandShape | None = None, hand: str | None = None,
                        progress: bool = True):  # fmt: skip
    """Track the start of ``recording`` (a path or an open ``Recording``) and fit the shape to
    it: to the frames at the positions ``frames`` when given (tracked up to the last of
    them), else to ``config.calibration.frames`` frames chosen (:func:`choose_frames`) among
    the usable ones of the first ``track`` (default ``config.calibration.pool``). ``config``
    a ``TrackerConfig`` (its calibration mode is ignored: this is one calibration); ``shape``
    the shape to start from and the prior's centre (default: fitted to the start's
    keypoints); ``hand`` as ``jaxhand track --hand``. Returns (the :class:`Calibration`, the
    shape it started from, the recording)."""
    from jaxhand.io import open_recording
    from jaxhand.run import Progress, choose_hand
    from jaxhand.tracker import Tracker, TrackerConfig

    rec = open_recording(recording) if not hasattr(recording, "intrinsics") else recording
    config = TrackerConfig() if config is None else config
    cal_cfg = config.calibration
    config = dataclasses.replace(config, calibration=CalibrationConfig(mode="off"))
    positions = None if frames is None else sorted({int(p) for p in frames})
    if positions is not None:
        if not positions or positions[0] < 0 or positions[-1] >= len(rec):
            raise ValueError(f"calibration frames must be positions 0 … {len(rec) - 1} of the "
                             f"recording, got {frames}")  # fmt: skip
        n = positions[-1] + 1
    else:
        n = min(len(rec), cal_cfg.pool if track is None else int(track))
    if shape is not None:
        config = dataclasses.replace(config, fit_shape=False)
        side = shape.handedness
    else:
        side = choose_hand(rec, hand)[0]
    tracker = Tracker(config, shape=shape if shape is not None else
                      H.HandShape.default(handedness=side))  # fmt: skip
    state = tracker.prepare(rec)
    base = tracker.shape
    pool = []
    bar = Progress(n, enabled=progress, label="tracking to calibrate")
    for p in range(n):
        state, result = tracker.step(state, rec[p], position=p)
        if (p in positions) if positions is not None else cal_cfg.usable(result.quality):
            pool.append(frame_data(tracker.last_observation,
                                   H.PartPoses(result.centre, result.rotation), tracker.shape,
                                   rec.intrinsics, p, cal_cfg.n_points))  # fmt: skip
        bar.update(p + 1)
    bar.close()
    if not pool:
        raise ValueError(f"{rec.path}: none of the first {n} frames fits well enough to calibrate "
                         "from (outlier share above max_outlier): name --frames, or check the "
                         "start")  # fmt: skip
    chosen = pool if positions is not None else choose_frames(pool, cal_cfg.frames)
    k = len(chosen)
    cfg = dataclasses.replace(cal_cfg, mode="initial", frames=k, pool=max(cal_cfg.pool, k))
    if shape is None and "detected" in tracker.start:  # the lengths are the library's
        cfg = dataclasses.replace(cfg, prior=cfg.unmeasured)
    cal = calibrate(chosen, base, tracker.limits, rec.intrinsics, refine=config.step.refine,
                    config=cfg)  # fmt: skip
    return cal, base, rec
