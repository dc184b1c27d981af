"""Losing the hand and finding it again: forced losses, and free runs with and without recovery.

    .venv/bin/python benchmarks/recovery.py --suite dev --forced [--only w1000_spread,1003]
    .venv/bin/python benchmarks/recovery.py --suite dev --free [--frames 60]

``--forced``: for each recording, ``--cases`` frames k drawn (seeded by the world) from
[10, T − 15]; the tracker (default configuration, N = 8100) starts at k from the truth of frame
k − 1 (the hand model fitted to its keypoints) turned 45° about a random axis through the palm
and moved 80 mm in a random direction, and tracks ``--after`` frames, once with recovery
(``jaxhand.recovery``) and once without. A case recovers when a frame within the first 10 is
GOOD (docs/design.md); the initialisation issue's target: ≥ 90 % of cases.
``--free``: every recording from its ``init.json``, with recovery and without: BAD frames
(target: recovery at least halves them), frames flagged lost, re-initialisations.
Per frame the fit score (``quality["fit_score"]``), the flags and the grade are kept, so the
loss rule's threshold can be read against the grades. Resumable: one JSON per (recording,
mode, case) under ``OUT/recovery_SUITE[_lN][_pX]/``; summaries beside it, ``…_forced.md`` and
``…_free.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

OFFSET_MM = 80.0
TURN_DEG = 45.0
WITHIN = 10


LOST_AFTER = None  # --lost-after: the loss rule's run length (None: RecoveryConfig's)
POOR_SCORE = None  # --poor-score: the loss rule's threshold (None: RecoveryConfig's)


def _config(recover: bool):
    from jaxhand.recovery import RecoveryConfig
    from jaxhand.tracker import TrackerConfig

    extra = {} if LOST_AFTER is None else {"lost_after": LOST_AFTER}
    extra.update({} if POOR_SCORE is None else {"poor_score": POOR_SCORE})
    return TrackerConfig(recovery=RecoveryConfig(enabled=recover, **extra))


def _frames(results, gt) -> dict:
    from jaxhand import evaluate

    kps = np.stack([r.keypoints for r in results])
    grades = evaluate.grade_frames(kps, gt)
    return {
        "grades": [str(g) for g in grades],
        "mean_mm": [float(e) for e in evaluate.keypoint_errors(kps, gt).mean(axis=1)],
        "fit_score": [float(r.quality["fit_score"]) for r in results],
        "outlier_share": [float(r.quality["outlier_share"]) for r in results],
        "off_silhouette": [float(r.quality["off_silhouette"]) for r in results],
        "lost": [int(r.quality["lost"]) for r in results],
        "reinitialised": [int(r.quality["reinitialised"]) for r in results],
    }


def forced_case(rec, k: int, after: int, recover: bool, rng_seed: int) -> dict:
    from jaxhand.recovery import displaced
    from jaxhand.tracker import HandState, Tracker

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(_config(recover))
    tracker.prepare(rec)
    truth = tracker.state_from_keypoints(gt[k - 1])
    far = displaced(truth.parts, np.random.default_rng(rng_seed), OFFSET_MM, TURN_DEG)
    start = HandState.from_parts(far, tracker.shape)
    for j in range(max(0, k - tracker.config.recovery.motion_frames), k):
        tracker.monitor.observe(rec[j].depth_mm)  # the recent frames a free run remembers
    tracker.monitor.last_good_palm = np.asarray(truth.parts.centre[0])  # and its last good palm
    t0 = time.perf_counter()
    results = list(tracker.track(rec, state=start, start=k, stop=k + after))
    out = _frames(results, gt[k : k + len(results)])
    good = [i for i, g in enumerate(out["grades"]) if g == "GOOD"]
    out.update(frame=k, recovered=bool(good and good[0] < WITHIN),
               first_good=good[0] if good else None, wall_s=time.perf_counter() - t0)  # fmt: skip
    return out


def free_run(rec, recover: bool, frames: int | None) -> dict:
    from jaxhand.tracker import Tracker

    gt = rec.groundtruth_keypoints()
    tracker = Tracker(_config(recover))
    t0 = time.perf_counter()
    results = list(tracker.track(rec, stop=frames))
    out = _frames(results, gt[: len(results)])
    out["wall_s"] = time.perf_counter() - t0
    return out


def _cases(world, n_frames: int, cases: int) -> list[int]:
    rng = np.random.default_rng([world.seed, 27])
    hi = max(11, n_frames - 15)
    return sorted(int(x) for x in rng.choice(np.arange(10, hi), size=min(cases, hi - 10),
                                              replace=False))  # fmt: skip


def _cached(path: Path, make, *args):
    if path.exists():
        return json.loads(path.read_text())
    r = make(*args)
    path.write_text(json.dumps(r))
    return r


def main(argv=None) -> int:
    import suites

    from jaxhand.io import open_recording

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", choices=("dev", "test"), required=True)
    ap.add_argument("--only", default=None, help="these names or seeds (comma-separated)")
    ap.add_argument("--forced", action="store_true", help="forced losses (module doc)")
    ap.add_argument("--free", action="store_true", help="free runs with and without recovery")
    ap.add_argument("--cases", type=int, default=3, help="forced losses per recording")
    ap.add_argument("--after", type=int, default=15, help="frames tracked after a forced loss")
    ap.add_argument("--frames", type=int, default=None, help="free runs: only the first FRAMES")
    ap.add_argument("--suite-out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "suites")
    ap.add_argument("--lost-after", type=int, default=None, help="RecoveryConfig.lost_after")
    ap.add_argument("--poor-score", type=float, default=None, help="RecoveryConfig.poor_score")
    args = ap.parse_args(argv)
    ap_poor = args.poor_score
    global LOST_AFTER, POOR_SCORE
    LOST_AFTER, POOR_SCORE = args.lost_after, ap_poor
    if not (args.forced or args.free):
        ap.error("say --forced, --free or both")
    tag = "" if args.lost_after is None else f"_l{args.lost_after}"
    tag += "" if args.poor_score is None else f"_p{args.poor_score:g}"
    folder = args.out / f"recovery_{args.suite}{tag}"
    folder.mkdir(parents=True, exist_ok=True)
    forced, free = {}, {}
    for world in suites.selected(args.suite, args.only):
        name = suites.name(world)
        rec = open_recording(suites.recording(args.suite_out, args.suite, world))
        if args.forced:
            for j, k in enumerate(_cases(world, len(rec), args.cases)):
                for mode in ("on", "off"):
                    path = folder / f"{name}_forced{j}_{mode}.json"
                    seed = world.seed * 100 + j
                    r = _cached(path, forced_case, rec, k, args.after, mode == "on", seed)
                    forced[(name, j, mode)] = r
                    print(f"{name} loss at {k} recovery {mode}: first GOOD {r['first_good']}, "
                          f"{''.join(g[0] for g in r['grades'])}", flush=True)  # fmt: skip
        if args.free:
            frames = "" if args.frames is None else f"_f{args.frames}"
            for mode in ("on", "off"):
                path = folder / f"{name}_free{frames}_{mode}.json"
                r = _cached(path, free_run, rec, mode == "on", args.frames)
                free[(name, mode)] = r
                bad = sum(g == "BAD" for g in r["grades"])
                print(f"{name} free, recovery {mode}: BAD {bad}/{len(r['grades'])}, lost "
                      f"{sum(r['lost'])}, re-initialised {sum(r['reinitialised'])}",
                      flush=True)  # fmt: skip
    if forced:
        _forced_summary(args, forced, tag)
    if free:
        _free_summary(args, free, tag)
    return 0


def _forced_summary(args, forced: dict, tag: str) -> None:
    lines = [f"# Forced losses: suite `{args.suite}`", ""]
    for mode in ("on", "off"):
        rs = [r for (_, _, m), r in forced.items() if m == mode]
        n = len(rs)
        ok = sum(r["recovered"] for r in rs)
        lines.append(f"- recovery {mode}: GOOD within {WITHIN} frames in {ok} of {n} cases "
                     f"({100 * ok / max(n, 1):.0f} %)")  # fmt: skip
    lines += ["", f"The state replaced by a pose {OFFSET_MM:.0f} mm and {TURN_DEG:.0f}° off "
              f"(benchmarks/recovery.py --forced).", "",
              "| recording | case | frame | recovery on | first GOOD | recovery off | first GOOD |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for (name, j, mode), r in forced.items():
        if mode != "on":
            continue
        o = forced.get((name, j, "off"))
        lines.append(f"| {name} | {j} | {r['frame']} | {''.join(g[0] for g in r['grades'])} | "
                     f"{r['first_good']} | {''.join(g[0] for g in o['grades']) if o else ''} | "
                     f"{o['first_good'] if o else ''} |")  # fmt: skip
    (args.out / f"recovery_{args.suite}{tag}_forced.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _free_summary(args, free: dict, tag: str) -> None:
    lines = [f"# Free runs with and without recovery: suite `{args.suite}`", ""]
    tot = {}
    for mode in ("on", "off"):
        rs = [r for (_, m), r in free.items() if m == mode]
        frames = sum(len(r["grades"]) for r in rs)
        bad = sum(sum(g == "BAD" for g in r["grades"]) for r in rs)
        good = sum(sum(g == "GOOD" for g in r["grades"]) for r in rs)
        mean = np.mean([e for r in rs for e in r["mean_mm"]]) if rs else float("nan")
        tot[mode] = bad
        share = 100 * bad / max(frames, 1)
        lines.append(f"- recovery {mode}: {frames} frames, BAD {bad} ({share:.1f} %), "
                     f"GOOD {100 * good / max(frames, 1):.1f} %, mean {mean:.1f} mm, lost "
                     f"{sum(sum(r['lost']) for r in rs)}, re-initialisations "
                     f"{sum(sum(r['reinitialised']) for r in rs)}")  # fmt: skip
    # the loss rule read against the grades (recovery off: the tracker's own frames)
    off = [r for (_, m), r in free.items() if m == "off"]
    score = np.array([s for r in off for s in r["fit_score"]])
    grade = np.array([g for r in off for g in r["grades"]])
    if len(score):
        lines += ["", "Fit score by grade (recovery off): quantiles 10 / 50 / 90 %", ""]
        for g in ("GOOD", "OK", "BAD"):
            s = score[(grade == g) & np.isfinite(score)]
            if len(s):
                q = np.quantile(s, [0.1, 0.5, 0.9])
                lines.append(f"- {g} ({len(s)} frames): {q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f}")
    lines += ["", "| recording | BAD on | BAD off | lost on | re-init on | mean mm on | off |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for (name, mode), r in free.items():
        if mode != "on":
            continue
        o = free.get((name, "off"), {"grades": [], "mean_mm": [float("nan")]})
        lines.append(f"| {name} | {sum(g == 'BAD' for g in r['grades'])} | "
                     f"{sum(g == 'BAD' for g in o['grades'])} | {sum(r['lost'])} | "
                     f"{sum(r['reinitialised'])} | {np.mean(r['mean_mm']):.1f} | "
                     f"{np.mean(o['mean_mm']):.1f} |")  # fmt: skip
    (args.out / f"recovery_{args.suite}{tag}_free.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
