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


def build_parser() -> argparse.ArgumentParser:
    from jaxhand import __version__

    p = argparse.ArgumentParser(prog="jaxhand", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"jaxhand {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="print a recording's summary (format, frames, camera)")
    info.add_argument("recording", help="recording folder, TUM/NYU folder or .npz file")
    info.set_defaults(func=_cmd_info)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, ValueError) as e:
        print(f"jaxhand {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
