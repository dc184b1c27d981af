"""Recordings per hour of ``jaxhand track-many`` on this machine, with 1 and 2 workers.

Synthesises a small study (by default 4 recordings of 20 frames, four motions) and tracks it
with ``jaxhand.study.track_many`` on its own LocalCluster of N single-threaded worker
processes, for each N twice: against an empty compilation cache (every worker compiles: a
machine's first study) and against the cache that run filled (every later study). Each run
starts a fresh cluster and an empty OUTROOT; its wall time includes starting and stopping the
cluster. Reports recordings per hour and frames per second of each run, the workers' steady
seconds per frame, and the load average before and after (other work on the machine slows it).
Written as ``OUT/track_many.{md,json}``.

    python benchmarks/track_many.py                  # the default configuration
    python benchmarks/track_many.py --config study.toml --recordings 8 --frames 30
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ("abduction", "flex", "reach", "counting")


def one_run(data: Path, out: Path, config, workers: int, cache: Path) -> dict:
    """``track_many`` of the study in ``data`` on a fresh LocalCluster of ``workers``."""
    from jaxhand.study import track_many

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    rows = track_many(data, out, config=config, workers=workers, progress=False,
                      cache_dir=cache, dashboard=":0")  # fmt: skip
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["status"] != "done"]
    if bad:
        raise SystemExit(f"{bad[0]['name']}: {bad[0]['status']}: {bad[0]['error']}")
    frames = sum(int(r["frames"]) for r in rows)
    return {
        "workers": workers,
        "wall_s": round(wall, 1),
        "recordings": len(rows),
        "frames": frames,
        "recordings_per_hour": round(len(rows) / wall * 3600, 1),
        "frames_per_s": round(frames / wall, 3),
        "s_per_frame_steady": round(statistics.mean(float(r["s_per_frame"]) for r in rows), 3),
        "recording_wall_s": [r["wall_s"] for r in rows],
        "load_before": round(load0, 2),
        "load_after": round(os.getloadavg()[0], 2),
    }


def main(argv=None) -> int:
    from jaxhand.study import StudyConfig, read_study_config
    from jaxhand.synth import make_recording

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--recordings", type=int, default=4, help="recordings in the study")
    ap.add_argument("--frames", type=int, default=20, help="frames of each recording")
    ap.add_argument("--workers", default="1,2", help="worker counts to run, comma-separated")
    ap.add_argument("--config", type=Path, default=None,
                    help="a study.toml (default: the default configuration)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cpu")
    args = ap.parse_args(argv)
    config = read_study_config(args.config) if args.config else StudyConfig()
    counts = [int(x) for x in args.workers.split(",")]
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = tmp / "study"
        for k in range(args.recordings):
            make_recording(MOTIONS[k % len(MOTIONS)], data / f"s{k + 1:02d}", first=args.frames,
                           seed=k)  # fmt: skip
        for n in counts:
            cache = tmp / f"cache{n}"
            for which in ("cold", "warm"):
                r = one_run(data, tmp / f"out{n}_{which}", config, n, cache)
                r["cache"] = which
                runs.append(r)
                print(f"{n} worker(s), {which} cache: {r['wall_s']:.0f} s, "
                      f"{r['recordings_per_hour']:.0f} recordings/h, {r['frames_per_s']:.2f} "
                      f"frames/s (load {r['load_before']:.1f} -> {r['load_after']:.1f})",
                      flush=True)  # fmt: skip
    what = str(args.config) if args.config else "the default configuration"
    report = {"configuration": what, "recordings": args.recordings, "frames": args.frames,
              "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
              "runs": runs}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "track_many.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [f"# `jaxhand track-many`: {args.recordings} synthetic recordings of {args.frames} "
             f"frames, {what}, {os.cpu_count()} cores", "",
             "Each run: a fresh LocalCluster (single-threaded worker processes) and OUTROOT; "
             "cold: an empty compilation cache, warm: the one the cold run filled. Load: the "
             "1-minute load average before and after the run.", "",
             "| workers | cache | wall s | recordings/h | frames/s | steady s/frame | load |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in runs:
        lines.append(f"| {r['workers']} | {r['cache']} | {r['wall_s']:.0f} | "
                     f"{r['recordings_per_hour']:.0f} | {r['frames_per_s']:.2f} | "
                     f"{r['s_per_frame_steady']:.2f} | {r['load_before']:.1f} -> "
                     f"{r['load_after']:.1f} |")  # fmt: skip
    (args.out / "track_many.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
