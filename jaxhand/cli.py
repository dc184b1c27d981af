"""The ``jaxhand`` command line: batch work on recordings.

Each subcommand is a function ``_cmd_<name>(args)`` registered in :func:`build_parser`; the
heavy imports happen inside the command so that ``jaxhand --help`` is instant.
"""

from __future__ import annotations

import argparse
import sys


class _Refused(ValueError):
    """A command's refusal, already phrased for the command line."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def _number(low: float, high: float | None = None, *, strict: bool = False):
    """An argparse type: a number >= ``low`` (> with ``strict``), <= ``high``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"wants a number, got {text!r}") from None
        ok = (value > low if strict else value >= low) and (high is None or value <= high)
        if not ok:  # NaN too
            if high is not None:
                raise argparse.ArgumentTypeError(f"must be {low:g} to {high:g}, got {text}")
            want = f"more than {low:g}" if strict else f"{low:g} or more"
            raise argparse.ArgumentTypeError(f"must be {want}, got {text}")
        return value

    return parse


def _camera_spec(args: argparse.Namespace, *, required: bool = True):
    """The camera the options say (``--camera``, ``--fx`` ...), an ``io.CameraSpec``; None when
    they say nothing and ``required`` is False."""
    from jaxhand.io import CameraSpec

    values = {k: getattr(args, k, None) for k in ("fx", "fy", "cx", "cy")}
    values["depth_unit_mm"] = getattr(args, "depth_unit", None)
    camera = getattr(args, "camera", None)
    if not required and camera is None and all(v is None for v in values.values()):
        return None
    return CameraSpec.parse(camera, required=required, **values)


def _open(args: argparse.Namespace, path, *, required: bool = True, on_error: str = "raise"):
    """Open a recording with the camera the options say (refused, with ``required``, when
    nothing says it)."""
    from jaxhand.io import open_recording

    fps = getattr(args, "fps", None) or 30.0
    return open_recording(path, intrinsics=_camera_spec(args, required=required), fps=fps,
                          on_error=on_error)  # fmt: skip


def _cmd_info(args: argparse.Namespace) -> int:
    import warnings

    from jaxhand.io import MissingIntrinsicsWarning
    from jaxhand.io.plausible import depth_unit_problem

    with warnings.catch_warnings():  # said once, below, in the command line's words
        warnings.simplefilter("ignore", MissingIntrinsicsWarning)
        rec = _open(args, args.recording, required=False)
    print(rec.summary())
    if rec.intrinsics_assumed:
        print(f"note: nothing says this recording's camera; the Kinect v1 default is shown. "
              f"jaxhand track refuses it until --camera NAME or a camera.json says it "
              f"(jaxhand camera {args.recording} --preset NAME)")  # fmt: skip
    problem = depth_unit_problem(rec)
    if problem:
        print(f"note: {problem}")
    return 0


def _cmd_camera(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxhand.io.intrinsics import intrinsics_text

    values = (args.fx, args.fy, args.cx, args.cy, args.depth_unit)
    if args.preset is None and all(v is None for v in values):
        raise _Refused("say the camera: --preset NAME, or --fx --fy --cx --cy [--depth-unit]")
    rec_path = Path(args.recording)
    if args.out is None:
        if not rec_path.is_dir():
            raise _Refused(f"{rec_path}: not a folder: say where to write with --out FILE.json")
        out = rec_path / "camera.json"
    else:
        out = Path(args.out)
    if out.is_dir():
        raise _Refused(f"{out}: is a folder: --out wants a file such as {out}/camera.json")
    if out.exists() and not args.overwrite:
        raise _Refused(f"{out}: exists: --overwrite replaces it")
    args.camera = args.preset
    rec = _open(args, rec_path)
    rec.close()
    intr = rec.source_intrinsics
    out.parent.mkdir(parents=True, exist_ok=True)
    intr.save(out)
    print(f"wrote {out}: {intr.width}x{intr.height}, {intrinsics_text(intr)}, depth unit "
          f"{intr.depth_unit_mm:g} mm ({rec.intrinsics_source})")  # fmt: skip
    return 0


SYNTH_MOTIONS = ("abduction", "flex", "reach", "fast", "cross", "counting", "spread", "wrist_flex",
                 "wrist_deviation", "pronation", "pinch", "tapping", "precision_grasp")  # fmt: skip
"""``jaxhand.synth.motions.MOTIONS``, written out so that ``--help`` needs no JAX import (a test
keeps the two equal)."""
"""The motions of ``jaxhand.synth.MOTIONS`` (listed here so that ``--help`` imports nothing)."""


_REC_HELP = ("recording: a folder (native, numbered PNGs, TUM, NYU, one sub-folder per frame) or "
             "a .npz, .bag or .mkv file")  # fmt: skip


def _cmd_synth(args: argparse.Namespace) -> int:
    import time

    from jaxhand.synth import make_recording

    t0 = time.perf_counter()
    try:
        out = make_recording(args.motion, args.out, frames=args.frames, seed=args.seed,
                             hand_scale=args.hand_scale, overwrite=args.overwrite,
                             first=args.first)  # fmt: skip
    except FileExistsError:
        from pathlib import Path

        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise _Refused(f"{args.out}: is a file, not a folder: choose another --out") from None
        raise _Refused(f"{args.out}: already holds a recording: --overwrite replaces it") from None
    n = len(list((out / "depth").glob("*.png")))
    dt = time.perf_counter() - t0
    print(
        f"wrote {out}: {args.motion}, {n} frames, seed {args.seed} ({dt / max(n, 1):.2f} s/frame)"
    )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from jaxhand import evaluate

    report = evaluate.evaluate_dirs(args.result, args.recording, out=args.out)
    print(evaluate.format_report(report))
    return 0


def _formats(text: str) -> tuple[str, ...]:
    """--to / --export: export formats, comma-separated."""
    names = tuple(t.strip().lower() for t in text.split(",") if t.strip())
    bad = [n for n in names if n not in ("nwb", "dlc", "csv")]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"formats are nwb, dlc, csv (comma-separated), got {text!r}"
        )
    return names


def _tracker_config(args: argparse.Namespace):
    import dataclasses

    from jaxhand.tracker import TrackerConfig

    thesis = args.thesis
    if args.hypotheses:
        try:
            d, t, p = (int(x) for x in args.hypotheses.split(","))
            if min(d, t, p) < 1:
                raise ValueError
        except ValueError:
            raise _Refused(
                f"--hypotheses wants three whole numbers D,T,P of at least 1 (e.g. 20,5,81), "
                f"got {args.hypotheses!r}"
            ) from None
        config = TrackerConfig.with_hypotheses(d, t, p, thesis=thesis)
    else:
        config = TrackerConfig.thesis() if thesis else TrackerConfig()
    if args.no_collision:
        config = dataclasses.replace(
            config, step=dataclasses.replace(config.step, collision_correction=False)
        )
    if args.refine:
        config = dataclasses.replace(config, step=dataclasses.replace(config.step, refinement=True))
    if args.predict is not None:
        config = dataclasses.replace(config, prediction=args.predict)
    if args.self_occlusion is not None:
        config = config.with_self_occlusion(args.self_occlusion)
    if args.no_recovery:
        config = dataclasses.replace(
            config, recovery=dataclasses.replace(config.recovery, enabled=False)
        )
    if getattr(args, "calibration", None):
        config = dataclasses.replace(
            config, calibration=dataclasses.replace(config.calibration, mode=args.calibration)
        )
    return config


def _cmd_track(args: argparse.Namespace) -> int:
    from jaxhand.io.plausible import depth_unit_problem
    from jaxhand.run import health_line, track_recording

    config = _tracker_config(args)
    rec = _open(args, args.recording, on_error="skip" if args.skip_bad_frames else "raise")
    problem = depth_unit_problem(rec)
    if problem:
        raise _Refused(problem)
    run = track_recording(rec, args.out, config=config, resume=args.resume, stop=args.frames,
                          progress=not args.quiet, hand=args.hand, overwrite=args.overwrite,
                          colour_model=args.colour_model, shape=args.shape)  # fmt: skip
    t = run["timings"]
    print(
        f"tracked {run['frames_done']}/{run['n_frames']} frames of {args.recording} -> {args.out}"
    )
    if t.get("device_s_per_frame") is not None:
        print(f"  host {t['host_s_per_frame']:.3f} s/frame, device {t['device_s_per_frame']:.3f} "
              f"s/frame (steady state; first frame incl. compilation "
              f"{t['first_frame_device_s']:.1f} s)")  # fmt: skip
    print(health_line(run["health"]))
    _after_track(args, args.out)
    return 0


def _after_track(args: argparse.Namespace, out) -> None:
    """The copies a finished track writes as asked: angles in degrees, exports."""
    if args.degrees:
        from jaxhand.filtering import write_degrees

        print(f"wrote {write_degrees(out)}")
    _write_exports(out, args.export, args.degrees)


def _write_exports(out, formats, degrees: bool) -> None:
    """``jaxhand.export`` of ``out`` to each of ``formats``, saying what was written."""
    from jaxhand.export import export

    for to in formats:
        for path in export(out, to, **({"degrees": degrees} if to == "csv" else {})):
            print(f"wrote {path}")


def _cmd_filter(args: argparse.Namespace) -> int:
    from jaxhand.filtering import filter_results

    dest = filter_results(args.result, args.method, window_s=args.window, order=args.order,
                          cutoff_hz=args.cutoff, degrees=args.degrees,
                          exclude=("lost", "no_data", "low_quality") if args.drop_low_quality
                          else ("lost", "no_data"))  # fmt: skip
    print(f"wrote {dest}: angles.csv, keypoints.csv, arm.csv"
          f"{', angles_deg.csv' if args.degrees else ''} and filter.json (the raw files in "
          f"{args.result} are kept)")  # fmt: skip
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    _write_exports(args.result, args.to, args.degrees)
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from jaxhand import hand as H
    from jaxhand import viz
    from jaxhand.io.plausible import depth_unit_problem
    from jaxhand.tracker import Tracker

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise _Refused(f"{out} exists: --overwrite replaces it")
    rec = _open(args, args.recording)
    problem = depth_unit_problem(rec)
    if problem:
        raise _Refused(problem)
    hand = args.hand or "right"
    tracker = Tracker(shape=H.HandShape.default(handedness=hand))
    print(f"detecting the hand in the first frame of {args.recording} ...", file=sys.stderr)
    start = tracker.detect_start(rec, either_hand=args.hand is None,
                                 colour_model=args.colour_model)  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(start, indent=1) + "\n")
    frame = rec[0]
    tracker.shape = H.HandShape.default(handedness=start["hand"])
    parts = tracker.state_from_keypoints(start["keypoints_mm"]).parts
    picture = viz.frame_overlay(frame, np.asarray(parts.centre), np.asarray(parts.rotation),
                                tracker.shape, rec.intrinsics, start["keypoints_mm"],
                                label=f"detected start, frame {frame.index}")  # fmt: skip
    png = out.with_suffix(".png")
    viz.save_png(png, picture)
    d = start["detected"]
    if d.get("source") == "mediapipe":
        how = f"MediaPipe, {d['n_measured']} of 21 landmarks on the depth"
    else:
        how = f"{100 * d['outlier_share']:.0f} % of its {d['n_points']} pixels unexplained"
    print(f"wrote {out} ({start['hand']} hand; {how}) and {png}: check the picture, then "
          f"copy {out.name} beside the frames as init.json or track as it is")  # fmt: skip
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from jaxhand import calibrate as C
    from jaxhand import hand as H
    from jaxhand import viz
    from jaxhand.io.plausible import depth_unit_problem
    from jaxhand.run import read_shape

    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise _Refused(f"{out} exists: --overwrite replaces it")
    frames = None
    if args.frames:
        try:
            frames = [int(x) for x in args.frames.split(",") if x.strip()]
        except ValueError:
            raise _Refused(
                f"--frames wants positions such as 0,15,30, got {args.frames!r}"
            ) from None
    rec = _open(args, args.recording)
    problem = depth_unit_problem(rec)
    if problem:
        raise _Refused(problem)
    shape = read_shape(args.shape) if args.shape else None
    cal, base, rec = C.calibrate_recording(rec, frames=frames, track=args.track,
                                           config=_tracker_config(args), shape=shape,
                                           hand=args.hand, progress=not args.quiet)  # fmt: skip
    doc = cal.to_dict()
    doc |= {"recording": str(Path(rec.path).resolve()), "start_shape": base.to_dict()}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    panels = []
    for i, position in enumerate(cal.positions):
        pose = H.KinematicPose(*(np.asarray(a[i]) for a in (cal.poses.wrist,
                               cal.poses.palm_rotation, cal.poses.angles)))  # fmt: skip
        parts = H.forward(pose, cal.shape)
        centre, rotation = np.asarray(parts.centre), np.asarray(parts.rotation)
        kp = np.asarray(H.keypoints(H.PartPoses(centre, rotation), cal.shape))
        panels.append(viz.frame_overlay(rec[position], centre, rotation, cal.shape,
                                        rec.intrinsics, kp, label=f"frame {position}",
                                        legend=False))  # fmt: skip
    png = out.with_suffix(".png")
    viz.save_png(png, viz.overlay_strip(panels, title="calibrated shape, fitted poses"))
    r0, r1 = np.asarray(base.radii[1:]), np.asarray(cal.shape.radii[1:])
    t0, t1 = 2 * float(base.palm_axes[2]), 2 * float(cal.shape.palm_axes[2])
    print(f"wrote {out} and {png}: from frames {', '.join(map(str, cal.positions))}; finger "
          f"radii x{np.mean(r1 / r0):.2f} (mean), palm thickness {t0:.1f} -> {t1:.1f} mm "
          f"(+/- {2 * float(cal.std.palm_axes[2]):.1f}); track with --shape {out}")  # fmt: skip
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxhand import evaluate
    from jaxhand.run import render_results, track_recording
    from jaxhand.synth import make_recording

    out = Path(args.out)
    rec = out / "recording"
    res = out / "result"
    config = _tracker_config(args)
    n = config.step.hypotheses.n
    print(f"1/4 synthesising the first {args.frames} frames of a 'reach' recording -> {rec}")
    make_recording("reach", rec, first=args.frames, seed=args.seed, overwrite=True)
    print(f"2/4 tracking it ({n} hypotheses per part) -> {res}")
    track_recording(rec, res, config=config, progress=not args.quiet,
                    overwrite=True)  # fmt: skip
    print("3/4 evaluating against the ground truth")
    report = evaluate.evaluate_dirs(res, rec)
    print(evaluate.format_report(report))
    print("4/4 pictures")
    written = render_results(res, rec, overlays=False, view3d_every=0, progress=not args.quiet)
    print(f"\nresults: {res}/angles.csv, keypoints.csv, quality.csv, parts.npz, run.json "
          f"(docs/outputs.md)")  # fmt: skip
    print(f"pictures: {written['strip']}, {written['angles']}, {written['outlier_share']}")
    print(f"next: jaxhand render {res} (every frame), jaxhand filter {res}, "
          f"jaxhand export {res} --to nwb")  # fmt: skip
    return 0


def _cmd_track_many(args: argparse.Namespace) -> int:
    from pathlib import Path

    from jaxhand import study

    source = Path(args.source)
    if not source.exists():
        raise _Refused(f"{source}: no such folder or LIST file")
    config_path = args.config
    if config_path is None:  # the study's settings beside its data
        beside = (source if source.is_dir() else source.parent) / "study.toml"
        config_path = beside if beside.is_file() else None
    config = study.read_study_config(config_path) if config_path else study.StudyConfig()
    slurm = None
    if args.slurm:
        if not config.slurm:
            where = config_path or "a study config (--config study.toml)"
            raise _Refused(
                f"--slurm wants the jobs' options: a [slurm] table (cores, memory, ...) in {where}"
            )
        slurm = study.check_slurm_options(config.slurm, config.path)
    recordings = study.find_recordings(source, exclude=[args.out])
    print(f"{len(recordings)} recordings in {source}; settings from "
          f"{config_path or 'the defaults of jaxhand track'}", file=sys.stderr)  # fmt: skip
    if args.dry_run:
        words = {"track": "to track", "resume": "to resume", "skip": "finished: skipped",
                 "fail": "fails"}  # fmt: skip
        for item in study.plan_study(recordings, args.out, config):
            done = f" ({item['frames_done']} frames done)" if item["action"] == "resume" else ""
            why = f": {item['error']}" if item["error"] else ""
            print(f"{item['name']}: {words[item['action']]}{done}{why}")
        if slurm is not None:
            print(study.slurm_script(slurm))
        return 0
    rows = study.track_many(recordings, args.out, config=config, workers=args.workers,
                            scheduler=args.scheduler, slurm=slurm,
                            progress=not args.quiet)  # fmt: skip
    count = {s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed")}
    print(f"{count['done']} tracked, {count['skipped']} skipped (finished before), "
          f"{count['failed']} failed of {len(rows)} recordings -> "
          f"{Path(args.out) / 'summary.csv'}")  # fmt: skip
    for r in rows:
        if r["status"] == "failed":
            print(f"  failed: {r['name']}: {r['error']}", file=sys.stderr)
    return 1 if count["failed"] else 0


def _cmd_render(args: argparse.Namespace) -> int:
    from jaxhand.run import render_results

    written = render_results(args.result, args.recording, every=args.every,
                             view3d_every=args.view3d_every, video=args.video,
                             progress=not args.quiet,
                             intrinsics=_camera_spec(args, required=False))  # fmt: skip
    print(f"wrote {len(written['overlay'])} overlays, {len(written['view3d'])} 3D views, "
          f"overlay_strip.png, angles.png and outlier_share.png under "
          f"{args.result}/render")  # fmt: skip
    return 0


def _add_tracking_options(p: argparse.ArgumentParser, default_hypotheses: str | None) -> None:
    p.add_argument(
        "--hypotheses",
        default=default_hypotheses,
        metavar="D,T,P",
        help="directions, twists, positions per part (default: the thesis's 20,5,81 = 8100)",
    )
    p.add_argument("--no-collision", action="store_true", help="skip the collision correction")
    p.add_argument(
        "--thesis",
        action="store_true",
        help="the thesis's configuration for comparison: max-sum alone, no motion model, no "
        "loss recovery (--refine and --predict add the first two back)",
    )
    p.add_argument(
        "--refine",
        action="store_true",
        help="refine each frame's max-sum result continuously (optimistix LM, jaxhand.refine; "
        "on unless --thesis)",
    )
    p.add_argument(
        "--predict",
        type=_number(0.0, 1.0),
        nargs="?",
        const=1.0,
        default=None,
        metavar="FACTOR",
        help="constant-velocity prediction of the hand's position (FACTOR in [0, 1] damps it; "
        "alone: 1; the default unless --thesis)",
    )
    p.add_argument(
        "--self-occlusion",
        type=_number(0.0),
        nargs="?",
        const=5.0,
        default=None,
        metavar="MM",
        help="where the previous pose hides a part behind another by more than MM, compare its "
        "hypotheses there with the composite depth (EvidenceConfig.self_occlusion; alone: 5)",
    )
    p.add_argument(
        "--no-recovery",
        action="store_true",
        help="flag a lost hand but never re-detect it (jaxhand.recovery; off with --thesis)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_camera_options(
    p: argparse.ArgumentParser, *, fps: bool = True, camera: bool = True
) -> None:
    g = p.add_argument_group(
        "camera", "what the recording's camera is, where it does not say (or says wrongly)"
    )
    if camera:
        g.add_argument(
            "--camera",
            metavar="NAME|FILE",
            default=None,
            help="a preset (kinect_v1, kinect_v2, d415, d435, sr300, sr305, azure_nfov, "
            "azure_wfov, femto) or a camera.json; replaces the recording's own",
        )
    for name in ("fx", "fy", "cx", "cy"):
        g.add_argument(
            f"--{name}",
            type=float,
            default=None,
            metavar="PX",
            help=f"{name} in pixels (overrides the camera's)",
        )
    g.add_argument(
        "--depth-unit",
        type=float,
        default=None,
        metavar="MM",
        help="millimetres per depth count in the files (0.125 for an SR305)",
    )
    if fps:
        g.add_argument(
            "--fps",
            type=_number(0.0, strict=True),
            default=None,
            help="frame rate for a recording without timestamps (default 30)",
        )


def build_parser() -> argparse.ArgumentParser:
    from jaxhand import __version__

    p = argparse.ArgumentParser(
        prog="jaxhand",
        description=__doc__.splitlines()[0],
        epilog="Compiled kernels are kept in ~/.cache/jaxhand/xla, so only a configuration's "
        "first run compiles them; JAXHAND_CACHE_DIR=PATH moves the cache, =off turns it off.",
    )
    p.add_argument("--version", action="version", version=f"jaxhand {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="print a recording's summary (format, frames, camera)")
    info.add_argument("recording", help=_REC_HELP)
    _add_camera_options(info)
    info.set_defaults(func=_cmd_info)

    cam = sub.add_parser("camera", help="write a recording's camera.json from a preset and values")
    cam.add_argument("recording", help=_REC_HELP)
    cam.add_argument(
        "--preset",
        default=None,
        metavar="NAME|FILE",
        help="the camera: a preset (see jaxhand info --help) or a camera.json",
    )
    _add_camera_options(cam, fps=False, camera=False)
    cam.add_argument("--out", default=None, help="file to write (default REC/camera.json)")
    cam.add_argument("--overwrite", action="store_true", help="replace an existing file")
    cam.set_defaults(func=_cmd_camera)

    synth = sub.add_parser("synth", help="generate a synthetic RGB-D recording with ground truth")
    synth.add_argument("motion", choices=SYNTH_MOTIONS, help="the movement")
    synth.add_argument("--out", required=True, help="recording folder to write")
    synth.add_argument(
        "--frames",
        type=_positive_int,
        default=None,
        help="number of frames at 30 fps (default: the motion's own length)",
    )
    synth.add_argument(
        "--first",
        type=_positive_int,
        default=None,
        help="write only the first K frames (the movement at its own speed, cut short)",
    )
    synth.add_argument("--seed", type=_count, default=0, help="random seed (same seed, same bytes)")
    synth.add_argument(
        "--hand-scale",
        type=_number(0.0, strict=True),
        default=None,
        help="hand length / 185 mm (default: drawn from the seed, 0.88-1.12)",
    )
    synth.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    synth.set_defaults(func=_cmd_synth)

    ev = sub.add_parser("evaluate", help="score a result folder against a recording's ground truth")
    ev.add_argument(
        "result", help="folder with keypoints.npy (T, 21, 3) mm [, angles.csv, parts.npz]"
    )
    ev.add_argument("recording", help="recording folder with groundtruth/")
    ev.add_argument("--out", default=None, help="JSON path (default RESULT/evaluation.json)")
    ev.set_defaults(func=_cmd_evaluate)

    tr = sub.add_parser("track", help="track the hand through a recording into a result folder")
    tr.add_argument(
        "recording", help=_REC_HELP + " (with init.json, or the hand is detected: jaxhand init)"
    )
    tr.add_argument("--out", required=True, help="result folder to write")
    tr.add_argument(
        "--resume",
        action="store_true",
        help="continue after the last frame written (also to more --frames)",
    )
    tr.add_argument(
        "--overwrite", action="store_true", help="replace an existing result (its pictures too)"
    )
    tr.add_argument(
        "--frames", type=_positive_int, default=None, help="track only the first N frames"
    )
    tr.add_argument(
        "--hand",
        choices=("left", "right"),
        default=None,
        help="which hand (default: init.json's 'hand', else told by its keypoints)",
    )
    tr.add_argument(
        "--skip-bad-frames",
        action="store_true",
        help="track past unreadable frames (flagged in quality.csv, pose kept)",
    )
    tr.add_argument(
        "--colour-model",
        default=None,
        metavar="PATH",
        help="without init.json, start from MediaPipe's landmarks on the colour image (as "
        "jaxhand init --colour-model); the depth detector when it cannot",
    )
    tr.add_argument(
        "--shape",
        default=None,
        metavar="FILE",
        help="the subject's hand shape, used as it is (a run.json of an earlier jaxhand track, "
        "or its folder): one shape for all of a subject's sessions",
    )
    tr.add_argument(
        "--calibration",
        choices=("off", "initial", "online"),
        default=None,
        help="fit the hand's shape to the depth while tracking: once after the first frames, "
        "or again every few frames (jaxhand.calibrate; default: the configuration's)",
    )
    tr.add_argument(
        "--degrees",
        action="store_true",
        help="also write angles_deg.csv: the angles in degrees, columns named <angle>_deg",
    )
    tr.add_argument(
        "--export",
        type=_formats,
        default=(),
        metavar="nwb,dlc,csv",
        help="when finished, also export the result (as jaxhand export)",
    )
    _add_tracking_options(tr, None)
    _add_camera_options(tr)
    tr.set_defaults(func=_cmd_track)

    cal = sub.add_parser(
        "calibrate", help="fit the subject's hand shape to a recording's depth (shape.json)"
    )
    cal.add_argument("recording", help=_REC_HELP)
    cal.add_argument(
        "--out", required=True, help="shape.json to write (a picture of the fit beside, as .png)"
    )
    cal.add_argument(
        "--frames",
        default=None,
        metavar="K,K,...",
        help="fit to these frame positions (default: frames chosen among the first tracked)",
    )
    cal.add_argument(
        "--track",
        type=_positive_int,
        default=None,
        help="without --frames, choose among the first N frames tracked (default 60)",
    )
    cal.add_argument(
        "--hand", choices=("left", "right"), default=None, help="which hand (as jaxhand track)"
    )
    cal.add_argument(
        "--shape", default=None, metavar="FILE", help="start from this shape (as jaxhand track)"
    )
    cal.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    _add_tracking_options(cal, None)
    _add_camera_options(cal)
    cal.set_defaults(func=_cmd_calibrate)

    ini = sub.add_parser(
        "init", help="detect the hand in a recording's first frame and write its init.json"
    )
    ini.add_argument("recording", help=_REC_HELP)
    ini.add_argument(
        "--out", required=True, help="init.json to write (a picture of it beside, as .png)"
    )
    ini.add_argument(
        "--hand",
        choices=("left", "right"),
        default=None,
        help="which hand (default: the better fit of both)",
    )
    ini.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    ini.add_argument(
        "--colour-model",
        default=None,
        metavar="PATH",
        help="start from MediaPipe's landmarks on the colour image (the model file or folder; "
        "needs jaxhand[mediapipe]); the depth detector when it finds no hand",
    )
    _add_camera_options(ini)
    ini.set_defaults(func=_cmd_init)

    demo = sub.add_parser(
        "demo",
        help="synthesise a short reach recording, track it (the default configuration), "
        "score it and draw it",
    )
    demo.add_argument("--out", default="jaxhand-demo", help="folder for recording and results")
    demo.add_argument("--frames", type=_positive_int, default=90, help="frames of the recording")
    demo.add_argument("--seed", type=_count, default=0, help="seed of the synthetic recording")
    _add_tracking_options(demo, None)
    demo.set_defaults(func=_cmd_demo)

    fl = sub.add_parser(
        "filter", help="smooth a result's angles, keypoints and arm (scipy.signal), kept beside"
    )
    fl.add_argument("result", help="result folder written by jaxhand track")
    fl.add_argument("--method", choices=("median", "savgol", "butterworth"), default="savgol",
                    help="median: removes spikes; savgol: keeps peaks; butterworth: zero-phase "
                    "low-pass (default savgol)")  # fmt: skip
    fl.add_argument("--window", type=_number(0.0, strict=True), default=None, metavar="S",
                    help="median / savgol window in seconds (default 0.15 / 0.25)")  # fmt: skip
    fl.add_argument("--order", type=_positive_int, default=None,
                    help="savgol polynomial order / butterworth order (default 3 / 4)")  # fmt: skip
    fl.add_argument("--cutoff", type=_number(0.0, strict=True), default=None, metavar="HZ",
                    help="butterworth cutoff frequency (default 6 Hz)")  # fmt: skip
    fl.add_argument("--degrees", action="store_true", help="also angles_deg.csv, in degrees")
    fl.add_argument("--drop-low-quality", action="store_true",
                    help="leave frames flagged low_quality out as well as lost ones")  # fmt: skip
    fl.set_defaults(func=_cmd_filter)

    ex = sub.add_parser("export", help="write a result as NWB, DeepLabCut-style or one CSV")
    ex.add_argument("result", help="result folder written by jaxhand track")
    ex.add_argument("--to", type=_formats, required=True, metavar="nwb,dlc,csv",
                    help="comma-separated: nwb (needs jaxhand[nwb]), dlc, csv")  # fmt: skip
    ex.add_argument("--degrees", action="store_true", help="csv: angles in degrees (<angle>_deg)")
    ex.set_defaults(func=_cmd_export)

    tm = sub.add_parser(
        "track-many",
        help="track every recording of a study (a folder or a list) on a Dask cluster, "
        "skipping finished ones and resuming partial ones",
    )
    tm.add_argument(
        "source",
        metavar="ROOT|LIST",
        help="a folder of recordings (sub-folders, searched in turn, or .npz, .bag, .mkv "
        "files) or a text file of recording paths, one a line",
    )
    tm.add_argument(
        "--out",
        required=True,
        metavar="OUTROOT",
        help="folder of the results: OUTROOT/<recording name>/ each, and summary.csv",
    )
    tm.add_argument(
        "--config",
        default=None,
        metavar="TOML",
        help="the study's settings (docs/study.md; default: study.toml in ROOT, or beside "
        "LIST, when there is one)",
    )
    where = tm.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="worker processes on this machine (default: one per core, as many as fit in "
        "its memory at 3 GiB each)",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on the workers of an existing Dask scheduler (tcp://host:8786)",
    )
    where.add_argument(
        "--slurm",
        action="store_true",
        help="submit SLURM jobs of workers, as the study config's [slurm] table says "
        "(needs jaxhand[slurm])",
    )
    tm.add_argument(
        "--dry-run",
        action="store_true",
        help="say what each recording needs (with --slurm, print the job script); track nothing",
    )
    tm.add_argument("--quiet", action="store_true", help="no progress bar")
    tm.set_defaults(func=_cmd_track_many)

    rd = sub.add_parser("render", help="pictures of a result: overlays, 3D views, Fig. 3.1 plot")
    rd.add_argument("result", help="result folder written by jaxhand track")
    rd.add_argument("--recording", default=None, help="recording (default: the one in run.json)")
    rd.add_argument("--every", type=_positive_int, default=1, help="overlay every K-th frame")
    rd.add_argument(
        "--view3d-every", type=_count, default=10, help="3D view every K-th frame (0: none)"
    )
    rd.add_argument("--video", action="store_true", help="also an MP4 (needs the video extra)")
    rd.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_camera_options(rd)
    rd.set_defaults(func=_cmd_render)
    return p


def _message(e: BaseException) -> str:
    """An error as one line for the command line: an OS error as 'file: what' (no errno)."""
    if isinstance(e, OSError) and e.strerror:
        where = e.filename if e.filename is not None else ""
        text = f"{where}: {e.strerror.lower()}" if where else e.strerror.lower()
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    import warnings

    from jaxhand import compile_cache

    args = build_parser().parse_args(argv)
    prefix = f"jaxhand {args.command}"
    compile_cache.enable()  # before the first compilation

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"{prefix}: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        from jaxhand.io.errors import RecordingWarning

        warnings.simplefilter("default", RecordingWarning)  # once each, one line
        warnings.showwarning = show
        try:
            return int(args.func(args) or 0)
        except (OSError, ValueError) as e:  # bad input: a clear message, no traceback
            print(f"{prefix}: error: {_message(e)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            again = " (--resume continues it)" if args.command == "track" else ""
            print(f"\n{prefix}: interrupted; the work done is kept{again}", file=sys.stderr)
            return 130


if __name__ == "__main__":
    sys.exit(main())
