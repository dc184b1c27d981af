"""What shape calibration costs while tracking: seconds per frame with calibration off, initial
(once, after the first frames) and online (again every few frames), on one synthetic recording.

    .venv/bin/python benchmarks/calibration_cost.py [--frames 90] [--hypotheses 20,5,81]

Each mode tracks the same recording in one process (``jaxhand.tracker.Tracker``, the default
configuration with that calibration mode); a frame's time is the wall time of its
``Tracker.step``, calibration included. The first frame (compilation) and the first
calibration's compilation are left out: the figure is the steady cost, total seconds over the
frames after the first, and how much each mode adds to "off". Writes
``benchmarks/results/cpu/calibration_cost.md``. Run it on an idle machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def per_frame(rec, config) -> tuple[list[float], list[int]]:
    """Wall seconds of each frame's step, and the positions where a calibration ran."""
    from jaxhand.tracker import Tracker

    tracker = Tracker(config)
    state = tracker.prepare(rec)
    times, calibrated = [], []
    for i in range(len(rec)):
        before = 0 if tracker.calibrator is None else tracker.calibrator.version
        t0 = time.perf_counter()
        state, _ = tracker.step(state, rec[i], position=i)
        times.append(time.perf_counter() - t0)
        if tracker.calibrator is not None and tracker.calibrator.version > before:
            calibrated.append(i)
    return times, calibrated


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--hypotheses", default="20,5,81", metavar="D,T,P")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cpu")
    args = ap.parse_args(argv)

    from jaxhand.calibrate import CalibrationConfig
    from jaxhand.io import open_recording
    from jaxhand.synth import make_recording
    from jaxhand.tracker import TrackerConfig

    hyp = tuple(int(x) for x in args.hypotheses.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        make_recording("reach", Path(tmp) / "reach", frames=args.frames, seed=0)
        rec = open_recording(Path(tmp) / "reach")
        # compile the calibration once beforehand, so no mode pays for it in its frames
        warm = TrackerConfig.with_hypotheses(*hyp, calibration=CalibrationConfig(
            mode="initial", after=2))  # fmt: skip
        per_frame(open_recording(Path(tmp) / "reach"), warm)
        rows = []
        for mode in ("off", "initial", "online"):
            cfg = TrackerConfig.with_hypotheses(*hyp)
            cfg = dataclasses.replace(cfg, calibration=dataclasses.replace(cfg.calibration,
                                                                           mode=mode))  # fmt: skip
            times, calibrated = per_frame(rec, cfg)
            steady = times[1:]
            rows.append((mode, sum(steady) / len(steady), calibrated,
                         [round(times[i], 2) for i in calibrated]))  # fmt: skip
            print(f"{mode}: {rows[-1][1]:.3f} s a frame; calibrated at {calibrated}", flush=True)
    off = rows[0][1]
    lines = [f"# Shape calibration's cost while tracking ({args.frames} frames of `reach`, "
             f"N = {hyp[0] * hyp[1] * hyp[2]})", "",
             "| mode | s a frame (frames 2 …) | added to off | calibrated after frames | "
             "those frames' s |", "|---|---|---|---|---|"]  # fmt: skip
    for mode, s, cal, t in rows:
        lines.append(
            f"| {mode} | {s:.3f} | {100 * (s / off - 1):+.1f} % | "
            f"{', '.join(map(str, cal)) or '–'} | {', '.join(map(str, t)) or '–'} |"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration_cost.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
