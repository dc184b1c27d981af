"""How long a run takes to reach its first frame, with a cold and a warm compilation cache.

Runs ``jaxhand track`` (the default configuration unless ``--args`` says otherwise) on a short
synthetic recording twice, each in a fresh process, against a cache folder that starts empty
(``JAXHAND_CACHE_DIR``): the first run compiles and fills it, the second finds its kernels
there. For each run it reports the process's wall time, ``run.json``'s ``prepare_s`` (opening
the recording, the start) and ``first_frame_device_s`` (the first step, compilation included),
and their sum, the time to the first frame. Written as ``OUT/first_frame.{md,json}``.

    python benchmarks/first_frame.py            # the default configuration, 3 frames
    python benchmarks/first_frame.py --args "--thesis"
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_run(rec: Path, out: Path, cache: Path, extra: list[str]) -> dict:
    """One ``jaxhand track`` in a fresh process: its wall time and run.json's timings."""
    env = {**os.environ, "JAXHAND_CACHE_DIR": str(cache)}
    cmd = [sys.executable, "-m", "jaxhand.cli", "track", str(rec), "--out", str(out),
           "--overwrite", "--quiet", *extra]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    t = json.loads((out / "run.json").read_text())["timings"]
    first = t["prepare_s"] + t["first_frame_device_s"]
    return {"wall_s": wall, "prepare_s": t["prepare_s"],
            "first_frame_device_s": t["first_frame_device_s"], "to_first_frame_s": first,
            "device_s_per_frame": t["device_s_per_frame"]}  # fmt: skip


def main(argv=None) -> int:
    from jaxhand.synth import make_recording

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=3, help="frames of the recording")
    ap.add_argument("--args", default="", help="more jaxhand track options, e.g. '--thesis'")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cpu")
    args = ap.parse_args(argv)
    extra = shlex.split(args.args)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rec = tmp / "reach"
        make_recording("reach", rec, first=args.frames, seed=0)
        cache = tmp / "cache"
        runs = {}
        for which in ("cold", "warm"):
            runs[which] = one_run(rec, tmp / f"out_{which}", cache, extra)
            r = runs[which]
            print(f"{which}: {r['to_first_frame_s']:.1f} s to the first frame (prepare "
                  f"{r['prepare_s']:.1f} s + first step {r['first_frame_device_s']:.1f} s), "
                  f"process {r['wall_s']:.1f} s", flush=True)  # fmt: skip
    report = {"track_options": args.args or "(default configuration)", "frames": args.frames,
              "cpu_count": os.cpu_count(), **runs}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    tag = "first_frame" + ("_" + "_".join(a.strip("-") for a in extra) if extra else "")
    (args.out / f"{tag}.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [f"# Time to the first frame, `jaxhand track {args.args}`".rstrip() + ", cold and "
             "warm compilation cache", "",
             "| cache | to first frame s | prepare s | first step s | process wall s |",
             "|---|---|---|---|---|"]  # fmt: skip
    for which, r in runs.items():
        lines.append(f"| {which} | {r['to_first_frame_s']:.1f} | {r['prepare_s']:.1f} | "
                     f"{r['first_frame_device_s']:.1f} | {r['wall_s']:.1f} |")  # fmt: skip
    (args.out / f"{tag}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
