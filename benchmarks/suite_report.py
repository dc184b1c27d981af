"""Accuracy on a suite of randomised worlds (``benchmarks/suites.py``): per recording, pooled, and
broken down by world factor, for free runs (``accuracy.py --suite``) and one step from the truth
(``from_truth.py --suite``).

Per recording: mean keypoint error, GOOD / OK / BAD (docs/design.md), BAD frames by cause, the
convention-free joint-bend error and correlation over time (``jaxhand.bend``), frames lost (BAD)
and the mean frames to recover (a BAD stretch's length until the next GOOD frame). Pooled: over
all frames of all recordings. By factor: the same pooled over the recordings sharing a value of
each factor (``suites.FACTORS``), so the factor that costs most stands out. Written as JSON, a
Markdown table and a plot of the mean error against each factor's values.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from suites import FACTORS, factor_value


def recover_frames(grades) -> tuple[int, float | None]:
    """(BAD frames, mean length of the BAD stretches that end in a GOOD frame)."""
    g = list(grades)
    bad = sum(x == "BAD" for x in g)
    runs, i = [], 0
    while i < len(g):
        if g[i] == "BAD":
            j = i
            while j < len(g) and g[j] != "GOOD":
                j += 1
            if j < len(g):
                runs.append(j - i)
            i = j
        else:
            i += 1
    return bad, (float(np.mean(runs)) if runs else None)


def row(world, report: dict, *, run: str, wall_s: float | None) -> dict:
    """One recording's figures from its ``evaluate`` report (with its bend section)."""
    shares, bend = report["shares"], report.get("bend") or {}
    grades = report["per_frame"]["grade"]
    errors = report["per_frame"]["mean_error_mm"]
    lost, recover = recover_frames(grades)
    return {
        "name": f"w{world.seed}_{world.motion}",
        "seed": world.seed,
        "factors": {f: factor_value(world, f) for f in FACTORS},
        "frames": report["frames"],
        "mean_mm": report["keypoint_error_mm"]["mean"],
        "per_keypoint_mm": report["keypoint_error_mm"]["per_keypoint"],
        "good": shares.get("GOOD", 0.0),
        "ok": shares.get("OK", 0.0),
        "bad": shares.get("BAD", 0.0),
        "bad_causes": report.get("bad_causes"),
        "bend_error_deg": bend.get("error_deg"),
        "bend_min_correlation_moving": bend.get("min_correlation_moving"),
        "bend_per_joint": bend.get("per_joint"),
        "lost_frames": lost,
        "recover_frames": recover,
        "frame_errors": errors,
        "grades": grades,
        "run": run,
        "wall_s": wall_s,
    }


def _pool(rows: list[dict]) -> dict:
    """Figures pooled over the frames of ``rows``."""
    err = np.array([e for r in rows for e in r["frame_errors"] if e is not None], float)
    grades = [g for r in rows for g in r["grades"]]
    n = max(len(grades), 1)
    bend = [r["bend_error_deg"] for r in rows if r["bend_error_deg"] is not None]
    w = [r["frames"] for r in rows if r["bend_error_deg"] is not None]
    return {
        "recordings": len(rows),
        "frames": len(grades),
        "mean_mm": float(err.mean()) if len(err) else None,
        "good": sum(g == "GOOD" for g in grades) / n,
        "bad": sum(g == "BAD" for g in grades) / n,
        "bend_error_deg": float(np.average(bend, weights=w)) if bend else None,
        "worst_mm": max((r["mean_mm"] for r in rows if r["mean_mm"] is not None), default=None),
    }


def breakdown(rows: list[dict]) -> dict:
    """{factor: {value: pooled figures}} over the recordings with that value."""
    out = {}
    for f in FACTORS:
        values = sorted({str(r["factors"][f]) for r in rows})
        out[f] = {v: _pool([r for r in rows if str(r["factors"][f]) == v]) for v in values}
    return out


def _fmt(x, spec=".1f", scale=1.0) -> str:
    return "–" if x is None else format(scale * x, spec)


def markdown(suite: str, config: str, rows: list[dict]) -> str:
    pooled = _pool(rows)
    lines = [f"# Suite `{suite}`, configuration `{config}`", "",
             f"Pooled over {pooled['recordings']} recordings, {pooled['frames']} frames: mean "
             f"{_fmt(pooled['mean_mm'])} mm, GOOD {_fmt(pooled['good'], '.0f', 100)} %, BAD "
             f"{_fmt(pooled['bad'], '.0f', 100)} %, bend error {_fmt(pooled['bend_error_deg'])}°; "
             f"worst recording {_fmt(pooled['worst_mm'])} mm.", "",
             "| recording | frames | mean mm | GOOD % | BAD % | bend ° | min r (moving) | lost |"
             " recover | camera | sensor | surface | elevation |",
             "|" + "---|" * 13]  # fmt: skip
    for r in rows:
        f = r["factors"]
        lines.append(
            f"| {r['name']} | {r['frames']} | {_fmt(r['mean_mm'])} | "
            f"{_fmt(r['good'], '.0f', 100)} | {_fmt(r['bad'], '.0f', 100)} | "
            f"{_fmt(r['bend_error_deg'])} | {_fmt(r['bend_min_correlation_moving'], '.2f')} | "
            f"{r['lost_frames']} | {_fmt(r['recover_frames'])} | {f['camera']}@{f['resolution']} "
            f"| {f['sensor']} | {f['surface']} | {f['elevation']} |"
        )
    lines += ["", "## By factor (pooled over the recordings with each value)", "",
              "| factor | value | recordings | frames | mean mm | GOOD % | BAD % | bend ° |",
              "|" + "---|" * 8]  # fmt: skip
    for f, values in breakdown(rows).items():
        for v, p in values.items():
            lines.append(
                f"| {f} | {v} | {p['recordings']} | {p['frames']} | "
                f"{_fmt(p['mean_mm'])} | {_fmt(p['good'], '.0f', 100)} | "
                f"{_fmt(p['bad'], '.0f', 100)} | {_fmt(p['bend_error_deg'])} |"
            )
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> Path | None:
    """Mean keypoint error against each factor's values (one panel a factor), or None
    without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    table = breakdown(rows)
    cols = 4
    n_rows = -(-len(table) // cols)
    fig, axes = plt.subplots(n_rows, cols, figsize=(4 * cols, 3 * n_rows), squeeze=False)
    for ax, (f, values) in zip(axes.ravel(), table.items(), strict=False):
        names = list(values)
        means = [values[v]["mean_mm"] or 0.0 for v in names]
        ax.bar(range(len(names)), means, color="tab:blue")
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
        ax.set_title(f, fontsize=10)
        ax.set_ylabel("mean keypoint error (mm)", fontsize=8)
    for ax in axes.ravel()[len(table) :]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write(out: Path, stem: str, suite: str, config: str, rows: list[dict]) -> None:
    """``OUT/STEM.json`` (every figure), ``.md`` (the tables) and ``.png`` (the factor plot)."""
    out.mkdir(parents=True, exist_ok=True)
    slim = [{k: v for k, v in r.items() if k not in ("frame_errors", "grades")} for r in rows]
    doc = {"suite": suite, "config": config, "pooled": _pool(rows),
           "by_factor": breakdown(rows), "recordings": slim}  # fmt: skip
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / f"{stem}.md").write_text(markdown(suite, config, rows))
    plot(rows, out / f"{stem}.png")
