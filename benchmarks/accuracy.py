"""Accuracy over draws: the tracker on synthetic recordings with ground truth, several runs each.

A run is chaotic: a change that does not act on a recording still changes float rounding, a
near-tie between two hypotheses or two starts flips, and the run goes on from another pose.
One run's figure is one draw from that spread, so this script runs each recording several
times, each *draw* k with the host RANSAC's seed and the refinement's point sampling seeded k
(``TrackerConfig(seed=k)``, ``RefineConfig().replace(data__seed=k)``; draw 0 is exactly what
``jaxhand track --hypotheses 20,5,81`` runs), and reports every draw, the median over draws
and how many draws meet the tracker issue's done-when (mean keypoint error <= 10 mm, GOOD
>= 80 %, BAD <= 5 %; docs/design.md grades).
A draw reproduces bit for bit on one machine and installation, not across them: on a fresh
machine (another CPU, a fresh install) the same configuration's ``flex`` draw 0 graded 76 % GOOD,
15 % BAD, where the previous machine's had 88 / 6 — a rounding differs, a near-tie flips, and
the run is another draw of the same spread. Compare configurations on one machine, over
several draws.

    .venv/bin/python benchmarks/accuracy.py                        # refine+predict, draws 0,1,2
    .venv/bin/python benchmarks/accuracy.py --config thesis        # max-sum alone (the thesis)
    .venv/bin/python benchmarks/accuracy.py --motions reach --draws 0,1 --subjects 0,1
    .venv/bin/python benchmarks/accuracy.py --quick                # 20 frames, N = 7·3·9: smoke

Recordings are synthesised once into ``OUT/recordings`` (``jaxhand synth MOTION --seed S``);
each run goes to ``OUT/runs/CONFIG/MOTION_sS_dK`` and is resumed where it stopped, and skipped
when complete, so an interrupted benchmark continues where it was. Writes
``OUT/accuracy_CONFIG.json`` (every run's figures) and ``.md`` (the table). Default OUT:
``benchmarks/results/accuracy``. One process: the step compiles once per configuration.
Expect about 25 minutes per draw of the five recordings at N = 8100 on a 2-core machine.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MOTIONS = ("abduction", "flex", "reach", "cross", "fast")
DONE_WHEN = {"mean_mm": 10.0, "good": 0.80, "bad": 0.05}  # the tracker issue's targets


def refine_changes(items) -> dict:
    """``--refine KEY=VALUE`` options as ``RefineConfig.replace`` arguments: each VALUE a Python
    literal (``collision=None``, ``starts__shifts_mm=(20.0,)``, ``steps=12``)."""
    changes = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--refine wants KEY=VALUE, got {item!r}")
        try:
            changes[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError) as err:
            raise ValueError(f"--refine {key}: {value!r} is not a Python literal") from err
    return changes


def add_refine_option(ap: argparse.ArgumentParser) -> None:
    """``--refine KEY=VALUE`` (repeatable) on a benchmark's command line; read it with
    :func:`parsed_refine`."""
    ap.add_argument(
        "--refine",
        action="append",
        metavar="KEY=VALUE",
        help="change a refinement setting (RefineConfig.replace; repeatable)",
    )


def parsed_refine(ap: argparse.ArgumentParser, args) -> dict:
    """``args.refine`` as :func:`refine_changes` reads it; a bad item is a usage error."""
    try:
        return refine_changes(args.refine)
    except ValueError as err:
        ap.error(str(err))


def config_for(name: str, draw: int, hypotheses: tuple[int, int, int],
               calibration: str | None = None, refine: dict | None = None):  # fmt: skip
    """The tracker configuration of a draw: ``thesis`` (max-sum alone, ``TrackerConfig.thesis``)
    or ``refine`` (the default configuration, ``jaxhand track``; the refinement's point sample
    seeded with the draw too); ``calibration`` a shape-calibration mode other than the
    default's (``jaxhand.calibrate``); ``refine`` changes to the refinement's settings
    (``refine_changes``)."""
    from jaxhand.tracker import TrackerConfig

    extra = {} if calibration is None else {"calibration": calibration}
    if name == "thesis":
        return TrackerConfig.with_hypotheses(*hypotheses, thesis=True, seed=draw, **extra)
    if name != "refine":
        raise ValueError(f"unknown config {name!r}: thesis or refine")
    cfg = TrackerConfig.with_hypotheses(*hypotheses, seed=draw, **extra)
    changes = {"data__seed": draw, **(refine or {})}
    step = dataclasses.replace(cfg.step, refine=cfg.step.refine.replace(**changes))
    return dataclasses.replace(cfg, step=step)


def config_tag(args, hyp) -> str:
    """The configuration's part of result names: ``refine``, ``thesis``, then the hypothesis
    counts where not the thesis's, ``_cal-MODE`` with ``--calibration`` and each ``--refine``
    change (``_KEY-VALUE``, commas made ``_``, other characters than letters, digits, ``.``
    and ``-`` dropped)."""
    tag = args.config + hypotheses_tag(hyp)
    calibration = getattr(args, "calibration", None)
    tag += f"_cal-{calibration}" if calibration else ""
    for item in getattr(args, "refine", None) or ():
        key, _, value = item.partition("=")
        text = f"{key.replace('__', '.')}-{value.replace(',', '_')}"
        tag += "_" + re.sub(r"[^A-Za-z0-9._-]", "", text)
    return tag


def recording(out: Path, motion: str, subject: int) -> Path:
    """The synthetic recording of ``motion`` for ``subject`` under ``out/recordings``, made
    there (``jaxhand synth MOTION --seed SUBJECT``) the first time it is asked for."""
    from jaxhand.synth import make_recording

    rec = out / "recordings" / f"{motion}_s{subject}"
    if not (rec / "groundtruth" / "keypoints.npy").exists():
        print(f"synthesising {rec}", flush=True)
        make_recording(motion, rec, seed=subject, overwrite=True)
    return rec


def hypotheses_tag(hyp: tuple[int, int, int]) -> str:
    """'' at the thesis's hypothesis counts, else '_DxTxP' (for result names)."""
    return "" if tuple(hyp) == (20, 5, 81) else "_" + "x".join(map(str, hyp))


def figures(report: dict) -> dict:
    shares = report["shares"]
    row = {
        "mean_mm": report["keypoint_error_mm"]["mean"],
        "good": shares.get("GOOD", 0.0),
        "ok": shares.get("OK", 0.0),
        "bad": shares.get("BAD", 0.0),
        "frames": report["frames"],
        "bad_causes": report.get("bad_causes"),
    }
    row["meets"] = bool(
        row["mean_mm"] is not None
        and row["mean_mm"] <= DONE_WHEN["mean_mm"]
        and row["good"] >= DONE_WHEN["good"]
        and row["bad"] <= DONE_WHEN["bad"]
    )
    return row


def _cell(r: dict) -> str:
    return f"{r['mean_mm']:.1f}, {100 * r['good']:.0f}/{100 * r['bad']:.0f}" + (
        " ✓" if r["meets"] else ""
    )


def table(rows: list[dict], draws: list[int]) -> str:
    """Markdown: one line per recording, a column per draw (mean mm, GOOD % / BAD %), the
    median over draws and the number of draws meeting the done-when; then the BAD frames of
    each draw by cause (``jaxhand.evaluate.bad_causes``)."""
    head = ["recording", *[f"draw {d}" for d in draws], "median", "meets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    recs = sorted({(r["motion"], r["subject"]) for r in rows},
                  key=lambda x: (MOTIONS.index(x[0]), x[1]))  # fmt: skip
    by_rec = {rec: {r["draw"]: r for r in rows if (r["motion"], r["subject"]) == rec}
              for rec in recs}  # fmt: skip
    for motion, subject in recs:
        mine = by_rec[motion, subject]
        cells = [_cell(mine[d]) if d in mine else "–" for d in draws]
        got = [mine[d] for d in draws if d in mine]
        med = "–"
        if got:
            m = statistics.median(r["mean_mm"] for r in got)
            g = statistics.median(r["good"] for r in got)
            b = statistics.median(r["bad"] for r in got)
            med = f"{m:.1f}, {100 * g:.0f}/{100 * b:.0f}"
        n_meet = sum(r["meets"] for r in got)
        name = motion + (f" (subject {subject})" if subject else "") + f", {got[0]['frames']}"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {med} | {n_meet}/{len(got)} |")
    lines += ["", "BAD frames by cause, far / wrong finger (of which touching), "
              "`jaxhand.evaluate.bad_causes`:", "",
              "| recording | " + " | ".join(f"draw {d}" for d in draws) + " |",
              "|" + "---|" * (1 + len(draws))]  # fmt: skip
    for motion, subject in recs:
        mine = by_rec[motion, subject]
        cells = []
        for d in draws:
            c = mine[d].get("bad_causes") if d in mine else None
            cells.append(f"{c['far']} / {c['wrong_finger']} ({c['touching']})" if c else "–")
        name = motion + (f" (subject {subject})" if subject else "")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _finished(out: Path, frames: int | None) -> dict | None:
    """The run summary of a complete run in ``out`` (None if absent or interrupted)."""
    path = out / "run.json"
    if not path.exists():
        return None
    run = json.loads(path.read_text())
    n = run.get("n_frames", 0) if frames is None else min(frames, run.get("n_frames", 0))
    return run if run.get("frames_done", 0) >= n > 0 and run.get("finished") else None


def run_suite(args, hyp, frames, refine: dict) -> int:
    """Free runs (draw 0, the chosen configuration) on every world of ``args.suite``
    (``benchmarks/suites.py``; ``--only`` a chunk of it), scored by ``suite_report``."""
    import numpy as np
    import suite_report
    import suites

    from jaxhand.evaluate import evaluate_dirs, summarize
    from jaxhand.run import track_recording

    tag = f"suite_{args.suite}_" + config_tag(args, hyp)
    rows = []
    for world in suites.selected(args.suite, args.only):
        name = suites.name(world)
        rec = suites.recording(args.suite_out, args.suite, world)
        out = args.out / "runs" / tag / name
        t0 = time.perf_counter()
        tracked = _finished(out, frames) is None
        if tracked:  # new, or interrupted: (re)start where it stopped
            config = config_for(args.config, 0, hyp, args.calibration, refine)
            track_recording(rec, out, config=config, resume=True, stop=frames, progress=False)
        if frames is None:
            report = evaluate_dirs(out, rec)
        else:  # score the frames tracked, not the rest as missing
            report = summarize(np.load(out / "keypoints.npy")[:frames],
                               np.load(rec / "groundtruth" / "keypoints.npy")[:frames])  # fmt: skip
        row = suite_report.row(world, report, run=str(out),
                               wall_s=time.perf_counter() - t0 if tracked else None)  # fmt: skip
        rows.append(row)
        took = f"{row['wall_s']:.0f} s" if tracked else "done before"
        print(f"{name}: {row['mean_mm']:.1f} mm, GOOD {100 * row['good']:.0f} %, BAD "
              f"{100 * row['bad']:.0f} % ({took})", flush=True)  # fmt: skip
    stem = tag + ("_part" if args.only else "")
    suite_report.write(args.out, stem, args.suite, args.config, rows)
    print((args.out / f"{stem}.md").read_text())
    return 0


def main(argv=None) -> int:
    import suites

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "accuracy")
    ap.add_argument("--config", default="refine", choices=("refine", "thesis"))
    ap.add_argument(
        "--calibration",
        choices=("off", "initial", "online"),
        default=None,
        help="the shape calibration's mode (default: the configuration's)",
    )
    add_refine_option(ap)
    ap.add_argument("--motions", default=",".join(MOTIONS))
    ap.add_argument("--subjects", default="0", help="synthetic subjects (jaxhand synth --seed)")
    ap.add_argument("--draws", default="0,1,2", help="draw seeds (module doc)")
    ap.add_argument("--hypotheses", default="20,5,81", help="D,T,P (default: the thesis's)")
    ap.add_argument("--frames", type=int, default=None, help="track only the first FRAMES")
    ap.add_argument("--quick", action="store_true", help="20 frames at 7,3,9: a smoke run")
    ap.add_argument("--suite", choices=tuple(suites.SEEDS), help="the randomised worlds of a suite")
    ap.add_argument("--only", default=None, help="with --suite: these names or seeds (a chunk)")
    ap.add_argument(
        "--suite-out",
        type=Path,
        default=ROOT / "benchmarks" / "results" / "suites",
        help="where the suites' recordings are made (benchmarks/suites.py)",
    )
    args = ap.parse_args(argv)
    refine = parsed_refine(ap, args)

    import numpy as np

    from jaxhand.evaluate import evaluate_dirs, summarize
    from jaxhand.run import track_recording

    motions = [m for m in args.motions.split(",") if m]
    bad = [m for m in motions if m not in MOTIONS]
    if bad:
        ap.error(f"unknown motion(s) {', '.join(bad)}; motions are {', '.join(MOTIONS)}")
    subjects = [int(s) for s in args.subjects.split(",")]
    draws = [int(d) for d in args.draws.split(",")]
    hyp = tuple(int(x) for x in args.hypotheses.split(","))
    frames = args.frames
    if args.quick:
        hyp, frames = (7, 3, 9), 20
    if len(hyp) != 3:
        ap.error("--hypotheses wants D,T,P")
    if args.suite:
        return run_suite(args, hyp, frames, refine)
    tag = config_tag(args, hyp)
    if frames is not None:
        tag += f"_{frames}f"
    rows = []
    for subject in subjects:
        for motion in motions:
            rec = recording(args.out, motion, subject)
            for draw in draws:
                out = args.out / "runs" / tag / f"{motion}_s{subject}_d{draw}"
                t0 = time.perf_counter()
                run = _finished(out, frames)
                tracked = run is None
                if tracked:  # new, or interrupted: (re)start where it stopped
                    cfg = config_for(args.config, draw, hyp, args.calibration, refine)
                    run = track_recording(rec, out, config=cfg,
                                          resume=True, stop=frames, progress=False)  # fmt: skip
                if frames is None:
                    report = evaluate_dirs(out, rec)
                else:  # score the frames tracked, not the rest as missing
                    report = summarize(
                        np.load(out / "keypoints.npy")[:frames],
                        np.load(rec / "groundtruth" / "keypoints.npy")[:frames],
                    )
                row = dict(motion=motion, subject=subject, draw=draw, run=str(out),
                           **figures(report), wall_s=time.perf_counter() - t0 if tracked else None,
                           timings=run.get("timings"))  # fmt: skip
                rows.append(row)
                took = f"{row['wall_s']:.0f} s" if tracked else "done before"
                print(f"{motion} s{subject} d{draw}: {_cell(row)} ({took})", flush=True)
    md = table(rows, draws)
    (args.out / f"accuracy_{tag}.json").write_text(json.dumps(
        {"config": args.config, "hypotheses": hyp, "frames": frames, "done_when": DONE_WHEN,
         "runs": rows}, indent=1) + "\n")  # fmt: skip
    (args.out / f"accuracy_{tag}.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
