"""Synthetic RGB-D recordings with ground truth (the §2.9 scene, a Kinect v1, 13 motions).

``make_recording("reach", "out/reach", seed=0)`` writes a recording folder (docs/design.md) with::

    groundtruth/keypoints.npy   float32 (T, 21, 3) mm, MediaPipe order, camera frame
    groundtruth/angles.npy      float32 (T, 15, 3) rad, (f, a, t) per joint (hand.JOINT_LABELS)
    groundtruth/angles.csv      frame, t_seconds, hand.ANGLE_COLUMNS
    groundtruth/arm.npy         float32 (T, 3, 3) shoulder, elbow, wrist (mm)
    groundtruth/hand_point.npy  float32 (T, 3) palm centre (wrist + four MCPs), a hand point
    groundtruth/part_pixels.npy int32 (T, 16) observed hand pixels of each part (visibility)
    groundtruth/hand_mask/NNNNNN.png  uint8 0/255: observed depth on the hand (distal of the
                                wrist plane), only where there is depth data
    groundtruth/arm_mask/NNNNNN.png   the same for the arm's skin: upper arm below the
                                sleeve, forearm and hand
    groundtruth/meta.json       motion, seed, hand scale and length, frames, fps, sensor
                                parameters, skin tone, mean visible pixels per part

The hand is a sphere-mesh with its own skeleton (``handmesh``), not the tracker's cylinders
(§3.1 warns that such data would flatter the tracker). Deterministic: the same arguments give
the same bytes. Randomised worlds (other cameras, sensors, hands, tables): ``synth.world``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from jaxhand.camera import KINECT_V1, Intrinsics
from jaxhand.synth import handmesh, motions, scene, sensor
from jaxhand.synth.handmesh import HandSkeleton
from jaxhand.synth.motions import DEFAULT_FRAMES, MOTIONS
from jaxhand.synth.scene import Labels, Scene, look_at, render  # noqa: F401
from jaxhand.synth.sensor import KinectV1

__all__ = [
    "DEFAULT_FRAMES",
    "MOTIONS",
    "KinectV1",
    "Labels",
    "Scene",
    "SynthFrame",
    "make_recording",
    "make_scene",
    "write_recording",
    "subject_motion_params",
    "render_frame",
    "handmesh",
    "motions",
    "scene",
    "sensor",
]

FPS = 30.0
_HAND_MODELS = {
    "spheremesh": "sphere-mesh (Tkach et al. 2016 style), own skeleton; not the tracker's",
    "capsules": "tapered capsules, a thick palm with thenar and hypothenar pads "
    "(synth.capsulehand), own skeleton; not the tracker's",
}
_SKIN_LIGHT = np.array([0.80, 0.56, 0.44])  # linear RGB, very light skin
_SKIN_DARK = np.array([0.16, 0.075, 0.045])  # dark brown skin


def make_scene(
    seed: int = 0, hand_scale: float | None = None, intrinsics: Intrinsics = KINECT_V1
) -> tuple[Scene, dict]:
    """The scene and subject for ``seed``: camera placement, hand size (``hand_scale`` or a
    seeded value in [0.88, 1.12]), skin tone, shirt colour. Returns (scene, subject dict)."""
    rng = np.random.default_rng([int(seed), 1])
    scale = float(rng.uniform(0.88, 1.12)) if hand_scale is None else float(hand_scale)
    if not scale > 0:
        raise ValueError(f"hand scale must be positive, got {scale}")
    skel = HandSkeleton.make(scale, jitter=0.03, rng=rng)
    cam_pos = np.array([-60.0, -1050.0, 850.0]) + rng.uniform([-120, -80, -60], [120, 80, 60])
    target = np.array([-110.0, 250.0, 215.0]) + rng.uniform(-30, 30, 3)
    camera = look_at(cam_pos, target, intrinsics)
    tone = float(rng.uniform(0.0, 1.0))
    skin = _SKIN_LIGHT * (1 - tone) + _SKIN_DARK * tone
    skin = skin * rng.uniform(0.95, 1.05, 3)
    # the table: a wood whose colour lies in the subject's skin range (the problem of §2.2.1)
    table = skin * rng.uniform(0.78, 0.9) * rng.uniform(0.95, 1.05, 3)
    shirts = np.array([[0.08, 0.14, 0.35], [0.25, 0.25, 0.27], [0.07, 0.22, 0.10],
                       [0.30, 0.05, 0.06], [0.45, 0.42, 0.38]])  # fmt: skip
    shirt = shirts[int(rng.integers(len(shirts)))]
    body = float(np.clip(scale, 0.9, 1.1))
    sc = Scene(
        camera=camera,
        skeleton=skel,
        upper_arm_mm=300.0 * body,
        forearm_mm=255.0 * body,
        skin=skin,
        table=table,
        shirt=shirt,
    )
    subject = {
        "hand_scale": scale,
        "hand_length_mm": skel.length_mm,
        "skin_tone": tone,
        "skin_rgb_linear": skin.tolist(),
        "camera_centre_world_mm": cam_pos.tolist(),
        "camera_R_world_to_camera": camera.R.tolist(),
    }
    return sc, subject


def subject_motion_params(sc: Scene, seed: int) -> dict:
    """The seeded motion variations of ``seed``'s subject in scene ``sc``."""
    return motions.motion_params(
        np.random.default_rng([int(seed), 2]),
        sc.skeleton.length_mm,
        shoulder=sc.shoulder,
        arm_reach_mm=sc.upper_arm_mm + sc.forearm_mm,
    )


class SynthFrame:
    """One generated frame: ``depth`` (H, W) mm (0 = no data), ``color`` uint8 RGB,
    ``hand_mask``/``arm_mask`` bool, ``keypoints`` (21, 3), ``angles`` (15, 3), ``arm``
    (3, 3), ``hand_point`` (3,), ``part_pixels`` (16,), and the ideal ``rendered`` image."""

    def __init__(self, rendered: scene.Rendered, depth, color, intr: Intrinsics, lost: dict):
        self.rendered = rendered
        self.depth = depth
        self.color = color
        self.lost = lost
        has = depth > 0
        self.hand_mask = rendered.hand_pixels(intr) & has
        self.arm_mask = rendered.arm_pixels() & has
        self.keypoints = rendered.hand.keypoints()
        self.angles = rendered.hand.angles()
        self.arm = rendered.arm
        self.hand_point = rendered.hand.palm_centre()
        lab = np.where(self.hand_mask & (rendered.label < 16), rendered.label, 16)
        self.part_pixels = np.bincount(lab.ravel(), minlength=17)[:16]


def render_frame(
    sc: Scene,
    mf: motions.MotionFrame,
    rng: np.random.Generator,
    sensor_model: KinectV1 | None = None,
    *,
    still: scene.Backdrop | None = None,
) -> SynthFrame:
    """Render one motion frame and pass it through the Kinect model (``still``: the scene's
    :func:`scene.backdrop`, to reuse across frames)."""
    sensor_model = sensor_model or KinectV1()
    intr = sc.camera.intrinsics
    r = render(sc, mf.wrist, mf.palm_rotation, mf.angles, mf.ball, still=still,
               ball_held=mf.ball_held)  # fmt: skip
    depth, lost = sensor_model.measure(r.depth, intr.fx, rng)
    color = sensor_model.colour(r.rgb, rng)
    return SynthFrame(r, depth, color, intr, lost)


def _write_mask(path: Path, mask: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", np.where(mask, 255, 0).astype(np.uint8))
    if not ok:
        raise OSError(f"{path}: could not encode PNG")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)


def make_recording(
    motion: str,
    out: str | os.PathLike,
    *,
    frames: int | None = None,
    seed: int = 0,
    hand_scale: float | None = None,
    overwrite: bool = False,
    intrinsics: Intrinsics = KINECT_V1,
    sensor_model: KinectV1 | None = None,
    first: int | None = None,
) -> Path:
    """Generate the recording of ``motion`` (one of ``MOTIONS``) into folder ``out``.

    ``frames`` defaults to ``DEFAULT_FRAMES[motion]`` (30 frames/s; the whole movement is
    always played, so fewer frames make it faster); ``first`` writes only the first ``first``
    frames of it (the movement at its own speed, cut short: short tests and demos);
    ``hand_scale`` multiplies the 185 mm hand length (default: seeded in [0.88, 1.12]).
    Returns the folder.
    """
    if motion not in MOTIONS:
        raise ValueError(f"unknown motion {motion!r}; motions are {', '.join(MOTIONS)}")
    n = DEFAULT_FRAMES[motion] if frames is None else int(frames)
    if n < 1:
        raise ValueError(f"frames must be >= 1, got {n}")
    sensor_model = sensor_model or KinectV1()
    sc, subject = make_scene(seed, hand_scale, intrinsics)
    params = subject_motion_params(sc, seed)
    mfs = scene.on_table(sc, motions.motion_frames(motion, n, params))
    return write_recording(out, sc, mfs, sensor_model, fps=FPS, seed=seed, motion=motion,
                           subject=subject, overwrite=overwrite, first=first)  # fmt: skip


def write_recording(
    out: str | os.PathLike,
    sc: Scene,
    mfs: list,
    sensor_model,
    *,
    fps: float,
    seed: int,
    motion: str,
    subject: dict,
    overwrite: bool = False,
    first: int | None = None,
) -> Path:
    """Render the motion frames ``mfs`` of scene ``sc`` through ``sensor_model`` and write the
    recording folder ``out`` with its ground truth (module doc); ``first``: only the first
    frames; ``subject`` goes into ``meta.json``. Frame i's noise is seeded (``seed``, i)."""
    from jaxhand.hand import ANGLE_COLUMNS, PART_NAMES
    from jaxhand.io import RecordingWriter

    n_motion = len(mfs)
    if first is not None:
        if int(first) < 1:
            raise ValueError(f"first must be >= 1, got {first}")
        mfs = mfs[: int(first)]
    n = len(mfs)
    intrinsics = sc.camera.intrinsics
    out = Path(out)
    kps = np.zeros((n, 21, 3), np.float32)
    angs = np.zeros((n, 15, 3), np.float32)
    arms = np.zeros((n, 3, 3), np.float32)
    hps = np.zeros((n, 3), np.float32)
    parts = np.zeros((n, 16), np.int32)
    with RecordingWriter(out, intrinsics, overwrite=overwrite, fps=fps) as w:
        (out / "groundtruth" / "hand_mask").mkdir(parents=True, exist_ok=True)
        (out / "groundtruth" / "arm_mask").mkdir(parents=True, exist_ok=True)
        still = scene.backdrop(sc)
        for i, mf in enumerate(mfs):
            rng = np.random.default_rng([int(seed), 3, i])
            fr = render_frame(sc, mf, rng, sensor_model, still=still)
            w.write(fr.depth, fr.color, index=i)
            _write_mask(out / "groundtruth" / "hand_mask" / f"{i:06d}.png", fr.hand_mask)
            _write_mask(out / "groundtruth" / "arm_mask" / f"{i:06d}.png", fr.arm_mask)
            kps[i], angs[i], arms[i] = fr.keypoints, fr.angles, fr.arm
            hps[i], parts[i] = fr.hand_point, fr.part_pixels
        w.write_init(kps[0].astype(np.float64), frame=0)
        w.write_groundtruth("keypoints", kps)
        w.write_groundtruth("angles", angs)
        w.write_groundtruth("arm", arms)
        w.write_groundtruth("hand_point", hps)
        w.write_groundtruth("part_pixels", parts)
    lines = ["frame,t_seconds," + ",".join(ANGLE_COLUMNS)]
    flat = angs.reshape(n, 45)
    for i in range(n):
        lines.append(f"{i},{i / fps!r}," + ",".join(f"{float(x):.7g}" for x in flat[i]))
    (out / "groundtruth" / "angles.csv").write_text("\n".join(lines) + "\n")
    meta = {
        "generator": "jaxhand.synth",
        "motion": motion,
        "seed": int(seed),
        "frames": n,
        "frames_of_motion": n_motion,
        "fps": fps,
        **subject,
        "sensor": sensor_model.to_dict(),
        "hand_model": _HAND_MODELS[sc.skeleton.surface],
        "keypoints": "joint centres and fingertips (skin end), MediaPipe order, camera frame mm",
        "hand_mask": "observed depth on the hand, distal of the wrist plane (normal elbow->wrist)",
        "arm_mask": "observed depth on the arm's skin: upper arm below the sleeve, forearm, hand",
        "visible_pixels_mean": dict(zip(PART_NAMES, parts.mean(0).round(1).tolist(), strict=True)),
        "part_pixels": "groundtruth/part_pixels.npy (T, 16), hand.PART_NAMES order",
    }
    (out / "groundtruth" / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return out
