"""The ``jaxhand`` command line: batch work on recordings.

Each subcommand is a function ``_cmd_<name>(args)`` registered in :func:`build_parser`; the
heavy imports happen inside the command so that ``jaxhand --help`` is instant.
"""

from __future__ import annotations

import argparse
import sys


def _cmd_info(args: argparse.Namespace) -> int:
    from jaxhand.io import open_recording

    rec = open_recording(args.recording)
    print(rec.summary())
    return 0


SYNTH_MOTIONS = ("abduction", "cross", "fast", "flex", "reach")
"""The motions of ``jaxhand.synth.MOTIONS`` (listed here so that ``--help`` imports nothing)."""


def _cmd_synth(args: argparse.Namespace) -> int:
    import time

    from jaxhand.synth import make_recording

    t0 = time.perf_counter()
    try:
        out = make_recording(args.motion, args.out, frames=args.frames, seed=args.seed,
                             hand_scale=args.hand_scale, overwrite=args.overwrite)  # fmt: skip
    except FileExistsError as e:
        print(f"jaxhand synth: error: {e}", file=sys.stderr)
        return 2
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


def build_parser() -> argparse.ArgumentParser:
    from jaxhand import __version__

    p = argparse.ArgumentParser(prog="jaxhand", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"jaxhand {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="print a recording's summary (format, frames, camera)")
    info.add_argument("recording", help="recording folder, TUM/NYU folder or .npz file")
    info.set_defaults(func=_cmd_info)

    synth = sub.add_parser("synth", help="generate a synthetic RGB-D recording with ground truth")
    synth.add_argument("motion", choices=SYNTH_MOTIONS, help="the movement")
    synth.add_argument("--out", required=True, help="recording folder to write")
    synth.add_argument(
        "--frames",
        type=int,
        default=None,
        help="number of frames at 30 fps (default: the motion's own length)",
    )
    synth.add_argument("--seed", type=int, default=0, help="random seed (same seed, same bytes)")
    synth.add_argument(
        "--hand-scale",
        type=float,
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
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (OSError, ValueError) as e:  # bad input: a clear message, no traceback
        print(f"jaxhand {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
