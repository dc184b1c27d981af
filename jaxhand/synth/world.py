"""Randomised synthetic worlds: every factor of a recording drawn from one seed, independently.

Our five recordings share one camera, one sensor, one table and one hand surface, so a tracker
tuned on them learns that world. A :class:`World` draws each factor on its own — the motion
and its speed, the frame rate, the camera (intrinsics preset, resolution, distance, elevation
above the table, azimuth round the workspace, roll), the depth sensor's model, the hand
(surface model, length, proportions, finger radii, palm thickness), skin tone, table colour,
sleeve, shirt, wall, the other hand in view or not, the face near the workspace or not — so
that accuracy can be broken down by factor. ``World.draw(seed)`` is deterministic;
``World.to_dict`` / ``from_dict`` round-trip it through a manifest;
``make_world_recording(world, out)`` writes the recording like ``make_recording``.

Azimuth 0 is the camera across the table from the subject (our five recordings' view);
elevation 0 looks along the table top, 90 straight down. Distances are from the camera to the
workspace's centre, in mm, and never nearer than the sensor's range allows.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from jaxhand import camera as C
from jaxhand.synth import handmesh, motions, scene
from jaxhand.synth.arm import SLEEVES
from jaxhand.synth.handmesh import HandSkeleton
from jaxhand.synth.sensor import KinectV1

__all__ = ["CAMERAS", "SENSORS", "TABLES", "World", "make_world_recording"]

CAMERAS = ("kinect_v1", "d435", "sr305", "azure_nfov")
"""Intrinsics presets of ``jaxhand.camera.CAMERAS`` a world is seen through."""
RESOLUTIONS = (1.0, 0.5)
"""Image scale of the preset: full size, or half (e.g. 320 × 240)."""
FRAME_RATES = (15.0, 30.0, 60.0)
TABLES = {  # linear RGB; "skin" is a wood within the subject's skin range (§2.2.1's problem)
    "skin": None,
    "wood": (0.34, 0.19, 0.09),
    "white": (0.78, 0.78, 0.74),
    "dark": (0.04, 0.04, 0.05),
}
_SHIRTS = ((0.08, 0.14, 0.35), (0.25, 0.25, 0.27), (0.07, 0.22, 0.10), (0.30, 0.05, 0.06),
           (0.45, 0.42, 0.38))  # fmt: skip
_SKIN_LIGHT = np.array([0.80, 0.56, 0.44])  # linear RGB, very light skin
_SKIN_DARK = np.array([0.16, 0.075, 0.045])  # dark brown skin
_TARGET = np.array([-110.0, 250.0, 215.0])  # the centre of the reaching workspace (world mm)
_FRAMES = (90, 200)  # a world's recording is this long (the speed is bounded to keep it)


def _sensors() -> dict:
    from jaxhand.synth.stereo import ActiveStereo
    from jaxhand.synth.tof import TimeOfFlight

    return {"kinect_v1": KinectV1, "active_stereo": ActiveStereo, "tof": TimeOfFlight}


SENSORS = ("kinect_v1", "active_stereo", "tof")
"""Depth-sensor models (``synth.sensor``, ``synth.stereo``, ``synth.tof``)."""


def _hand_factors(rng: np.random.Generator) -> dict:
    """The hand's drawn factors (``handvariation.draw_factors``: surface model, hand length,
    proportions, finger radii, palm thickness)."""
    from jaxhand.synth import handvariation

    return handvariation.draw_factors(rng)


@dataclasses.dataclass(frozen=True)
class World:
    """One randomised recording's factors (module doc). Angles in degrees, lengths in mm."""

    seed: int
    motion: str
    speed: float
    fps: float
    camera: str
    resolution: float
    distance_mm: float
    elevation_deg: float
    azimuth_deg: float
    roll_deg: float
    sensor: str
    hand: dict
    skin_tone: float
    table: str
    sleeve: str
    shirt: int
    wall_grey: float
    other_hand: bool
    face_near: bool

    @classmethod
    def draw(cls, seed: int, motions_: tuple[str, ...] | None = None) -> World:
        """The world of ``seed``; ``motions_`` the motions to draw from (default: all)."""
        rng = np.random.default_rng([int(seed), 7])
        names = tuple(motions.MOTIONS) if motions_ is None else tuple(motions_)
        motion = names[int(rng.integers(len(names)))]
        # the speed in [0.5, 2] and such that the recording has _FRAMES[0]..[1] frames; the
        # frame rates that allow it
        base = motions.DEFAULT_FRAMES[motion] / 30.0
        lo = {f: max(0.5, base * f / _FRAMES[1]) for f in FRAME_RATES}
        hi = {f: min(2.0, base * f / _FRAMES[0]) for f in FRAME_RATES}
        rates = [f for f in FRAME_RATES if lo[f] <= hi[f]]
        fps = float(rates[int(rng.integers(len(rates)))])
        speed = float(np.exp(rng.uniform(np.log(lo[fps]), np.log(hi[fps]))))
        sensor = SENSORS[int(rng.integers(len(SENSORS)))]
        near = max(450.0, _sensors()[sensor]().min_range_mm + 150.0)
        return cls(
            seed=int(seed),
            motion=motion,
            speed=speed,
            fps=fps,
            camera=CAMERAS[int(rng.integers(len(CAMERAS)))],
            resolution=float(RESOLUTIONS[int(rng.integers(len(RESOLUTIONS)))]),
            distance_mm=round(float(rng.uniform(near, 1300.0)), 1),
            elevation_deg=round(float(rng.uniform(0.0, 70.0)), 1),
            azimuth_deg=round(float(rng.uniform(-70.0, 70.0)), 1),
            roll_deg=round(float(rng.uniform(-15.0, 15.0)), 1),
            sensor=sensor,
            hand=_hand_factors(rng),
            skin_tone=round(float(rng.uniform(0.0, 1.0)), 3),
            table=tuple(TABLES)[int(rng.integers(len(TABLES)))],
            sleeve=SLEEVES[int(rng.integers(len(SLEEVES)))],
            shirt=int(rng.integers(len(_SHIRTS))),
            wall_grey=round(float(rng.uniform(0.15, 0.85)), 3),
            other_hand=bool(rng.random() < 0.5),
            face_near=bool(rng.random() < 0.5),
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def matches(self, other: World, rtol: float = 1e-12) -> bool:
        """The same factors, floats equal to ``rtol``: NumPy builds may differ in the last bit
        of a value drawn through a transcendental function (a speed, an angle)."""

        def same(a, b):
            if isinstance(a, float) or isinstance(b, float):
                return math.isclose(a, b, rel_tol=rtol, abs_tol=rtol)
            if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
                return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
            return a == b

        x, y = self.to_dict(), other.to_dict()
        return x.keys() == y.keys() and all(same(x[k], y[k]) for k in x)

    @classmethod
    def from_dict(cls, d: dict) -> World:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown world factors {sorted(unknown)}")
        return cls(**{k: d[k] for k in names})

    @property
    def frames(self) -> int:
        """Frames of the whole movement at this world's speed and frame rate."""
        return max(1, round(motions.DEFAULT_FRAMES[self.motion] * self.fps / 30.0 / self.speed))

    def intrinsics(self) -> C.Intrinsics:
        intr = C.CAMERAS[self.camera]
        return intr if self.resolution == 1.0 else intr.scaled(self.resolution)

    def sensor_model(self):
        """The depth sensor's model; an active-stereo camera's IR focal length is the image's
        (its disparity noise is in the image's pixels)."""
        if self.sensor == "active_stereo":
            return _sensors()[self.sensor](focal_ir_px=self.intrinsics().fx)
        return _sensors()[self.sensor]()

    def camera_pose(self) -> scene.Camera:
        """The camera ``distance_mm`` from the workspace's centre, at the drawn elevation and
        azimuth, looking at it with the world's z up, then rolled about its axis."""
        el, az, roll = np.deg2rad([self.elevation_deg, self.azimuth_deg, self.roll_deg])
        direction = np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
        cam = scene.look_at(_TARGET + self.distance_mm * direction, _TARGET, self.intrinsics())
        c, s = np.cos(roll), np.sin(roll)
        spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return dataclasses.replace(cam, R=spin @ cam.R)

    def skeleton(self) -> HandSkeleton:
        return HandSkeleton.from_factors(self.hand)

    def scene(self) -> scene.Scene:
        skin = _SKIN_LIGHT * (1 - self.skin_tone) + _SKIN_DARK * self.skin_tone
        table = TABLES[self.table]
        table = skin * 0.84 if table is None else np.asarray(table)
        skel = self.skeleton()
        body = float(np.clip(skel.length_mm / handmesh.HAND_LENGTH_MM, 0.9, 1.1))
        extra = {}
        if not self.other_hand:  # the other arm hangs beside the body, out of the workspace
            extra["other_wrist"] = np.array([330.0, 560.0, -150.0])
        if self.face_near:  # the subject leans over the table
            extra["head_centre"] = np.array([0.0, 470.0, 520.0])
        return scene.Scene(
            camera=self.camera_pose(),
            skeleton=skel,
            upper_arm_mm=300.0 * body,
            forearm_mm=255.0 * body,
            skin=skin,
            table=table,
            shirt=np.asarray(_SHIRTS[self.shirt]),
            wall=np.full(3, self.wall_grey),
            sleeve=self.sleeve,
            **extra,
        )


def make_world_recording(
    world: World, out: str | os.PathLike, *, overwrite: bool = False, first: int | None = None
) -> Path:
    """Write ``world``'s recording into folder ``out`` (the layout of ``make_recording``, its
    ``groundtruth/meta.json`` with the world's factors); ``first`` writes only its first
    frames. Deterministic: the same world gives the same bytes."""
    from jaxhand.synth import subject_motion_params, write_recording

    sc = world.scene()
    params = subject_motion_params(sc, world.seed)
    mfs = scene.on_table(sc, motions.motion_frames(world.motion, world.frames, params))
    subject = {"hand_length_mm": sc.skeleton.length_mm, "world": world.to_dict()}
    return write_recording(out, sc, mfs, world.sensor_model(), fps=world.fps, seed=world.seed,
                           motion=world.motion, subject=subject, overwrite=overwrite,
                           first=first)  # fmt: skip
