"""Where a default tracking step spends its time, stage by stage, and how far max-sum is from
this CPU's arithmetic peak.

Tracks a short synthetic ``reach`` with the default configuration (N = 8100 unless
``--hypotheses``) and, for each frame after two warm-up frames, times every stage on its own:
on the host the segmentation, the quality figures (fit, confidence, silhouette) and writing the
result row; on the device each kernel of the step compiled alone (hypotheses, evidence, ψ
tables, max-sum, collision correction, refinement), then the two compiled halves of the real
step (``step.discrete_step``, ``step.continuous_step``; fused, so they can be faster than the
sum of their kernels). Medians over the frames, in ms.

Max-sum's work is counted from ``jaxhand.belief``'s factorisation: an upward message costs
D·T·P·D·T + D·P·D·T·P max-add pairs, a downward one D·T·P·D·P + D·T·D·T·P, 15 edges each way.
Its achieved rate is set against the CPU's peak, taken as ``--lanes`` float32 lanes × ``--pipes``
vector add/max pipes per cycle / 2 operations per pair × clock × cores, and against a plain XLA
max-plus reduction of the same size measured here. Written to ``OUT/profile_step.{md,json}``.

    python benchmarks/profile_step.py                    # N = 8100, 8 frames
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn, *args, repeats: int = 3):
    """Median wall time (ms) of ``fn(*args)`` to a ready result, after one call that compiles."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times)


def _host(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, 1e3 * (time.perf_counter() - t0)


def max_sum_pairs(D: int, T: int, P: int) -> int:
    """Max-add pairs of one frame's max-sum (module doc)."""
    up = D * T * P * D * T + D * P * D * T * P
    down = D * T * P * D * P + D * T * D * T * P
    return 15 * (up + down)


def plain_rate(n_pairs: int) -> float:
    """Max-add pairs per second of XLA on a plain max-plus matrix product,
    C_ij = max_k (A_ik + B_kj), of about ``n_pairs`` pairs (cubic, float32)."""
    n = max(8, round(n_pairs ** (1 / 3)))
    a = jnp.asarray(np.random.default_rng(0).normal(size=(n, n)), jnp.float32)
    b = jnp.asarray(np.random.default_rng(1).normal(size=(n, n)), jnp.float32)
    f = jax.jit(lambda a, b: jnp.max(a[:, :, None] + b[None, :, :], axis=1))
    ms = _timed(f, a, b, repeats=5)
    return n**3 / (ms / 1e3)


def main(argv=None) -> int:
    from jaxhand import belief, collision, compat, evidence, hypotheses, refine
    from jaxhand.detect.detector import off_silhouette
    from jaxhand.results import ResultWriter
    from jaxhand.run import QUALITY_FILE_COLUMNS
    from jaxhand.step import _compiler_options, continuous_step, discrete_step
    from jaxhand.synth import make_recording
    from jaxhand.tracker import Tracker, TrackerConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hypotheses", default="20,5,81", help="D,T,P")
    ap.add_argument("--frames", type=int, default=8, help="frames timed (after two warm-up)")
    ap.add_argument("--lanes", type=int, default=16, help="float32 lanes of a vector (AVX-512)")
    ap.add_argument("--pipes", type=int, default=2, help="vector add/max pipes per cycle")
    ap.add_argument("--ghz", type=float, default=None, help="clock (default /proc/cpuinfo)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "cpu")
    args = ap.parse_args(argv)
    D, T, P = (int(x) for x in args.hypotheses.split(","))
    config = TrackerConfig.with_hypotheses(D, T, P)
    cfg = config.step

    tmp = Path(tempfile.mkdtemp())
    rec_path = tmp / "reach"
    make_recording("reach", rec_path, first=args.frames + 2, seed=0)
    from jaxhand.io import open_recording

    rec = open_recording(rec_path)
    tracker = Tracker(config)
    state = tracker.prepare(rec)
    for i in range(2):  # compiles the step; the state gets a velocity
        state, _ = tracker.step(state, rec[i], position=i)
    intr, shape, limits = tracker.intrinsics, tracker.shape, tracker.limits

    fast = _compiler_options()  # the discrete half's XLA options (fast-math sums on a CPU)
    gen = jax.jit(hypotheses.generate, static_argnames=("cfg",), compiler_options=fast)
    ev = jax.jit(evidence.log_evidence, static_argnames=("intrinsics", "cfg"),
                 compiler_options=fast)  # fmt: skip
    tab = jax.jit(compat.edge_tables, static_argnames=("config",), compiler_options=fast)
    ms = jax.jit(belief.max_sum, compiler_options=fast)
    col = jax.jit(collision.correct, static_argnames=("config",), compiler_options=fast)
    ref = jax.jit(refine.refine, static_argnames=("intr", "cfg"))
    writer = ResultWriter(tmp / "out", len(rec), quality_columns=QUALITY_FILE_COLUMNS)

    def one_frame(k, state):
        frame = rec[k]
        row = {}
        prev = state.predicted(config.prediction)
        seg, row["host: segmentation"] = _host(tracker._segment, frame, prev.centre[0])
        obs = tracker._held_ball(seg, prev)
        hyp = gen(prev, cfg=cfg.hypotheses)
        row["device: hypotheses"] = _timed(lambda: gen(prev, cfg=cfg.hypotheses))
        phi = ev(hyp, obs, shape, intrinsics=intr, cfg=cfg.evidence, reference=prev)
        row["device: evidence"] = _timed(
            lambda: ev(hyp, obs, shape, intrinsics=intr, cfg=cfg.evidence, reference=prev)
        )
        tables = tab(hyp, shape, limits, state.angles, config=cfg.compat)
        row["device: ψ tables"] = _timed(
            lambda: tab(hyp, shape, limits, state.angles, config=cfg.compat)
        )
        result = ms(phi, tables)
        row["device: max-sum"] = _timed(lambda: ms(phi, tables))
        row["device: collision"] = _timed(
            lambda: col(hyp, phi, tables, result.best, shape, config=cfg.collision)
        )
        chosen = hyp.part_poses(result.best)
        rest = jnp.float32(tracker.rest_twist)
        row["device: refinement"] = _timed(
            lambda: ref(chosen, state.parts, obs, shape, limits, intr=intr, cfg=cfg.refine,
                        predicted=prev, rest_twist=rest))  # fmt: skip
        found = discrete_step(prev, state.angles, obs, shape, limits, intr, cfg)
        row["step: discrete half"] = _timed(
            lambda: discrete_step(prev, state.angles, obs, shape, limits, intr, cfg)
        )
        row["step: continuous half"] = _timed(
            lambda: continuous_step(found, prev, obs, shape, limits, intr, cfg, state.parts,
                                    rest))  # fmt: skip
        out = jax.block_until_ready(
            continuous_step(found, prev, obs, shape, limits, intr, cfg, state.parts, rest)
        )
        _, row["host: quality (fit, confidence)"] = _host(tracker._fit_quality, seg, frame,
                                                          out.parts)  # fmt: skip
        _, row["host: silhouette"] = _host(off_silhouette, out.parts, shape,
                                           seg.region_mask | seg.hand_mask, intr)  # fmt: skip
        state, r = tracker.step(state, frame, position=k)
        q = {c: r.quality.get(c, 0) for c in QUALITY_FILE_COLUMNS}
        _, row["host: writing the row"] = _host(
            lambda: writer.write(k - 2, r.frame, r.time, centre=r.centre, rotation=r.rotation,
                                 keypoints=r.keypoints, angles=r.angles, arm=r.arm, quality=q,
                                 confidence=r.confidence))  # fmt: skip
        row["whole step (tracker.step: host_ms + device_ms)"] = (
            r.quality["host_ms"] + r.quality["device_ms"]
        )
        return state, row
        print(f"frame {k}: " + ", ".join(f"{n.split(': ')[-1]} {v:.0f}" for n, v in row.items()),
              flush=True)  # fmt: skip

    rows = []
    for k in range(2, 2 + args.frames):
        state, row = one_frame(k, state)
        rows.append(row)
        print(f"frame {k}: " + ", ".join(f"{n.split(': ')[-1]} {v:.0f}" for n, v in row.items()),
              flush=True)  # fmt: skip
    writer.close()

    median = {name: statistics.median(r[name] for r in rows) for name in rows[0]}
    pairs = max_sum_pairs(D, T, P)
    rate = pairs / (median["device: max-sum"] / 1e3)
    ghz = args.ghz
    if ghz is None:
        with open("/proc/cpuinfo") as f:
            mhz = [float(line.split(":")[1]) for line in f if line.startswith("cpu MHz")]
        ghz = (mhz[0] / 1e3) if mhz else 2.5
    cores = os.cpu_count() or 1
    peak = args.lanes * args.pipes / 2 * ghz * 1e9 * cores
    plain = plain_rate(pairs)
    report = {"hypotheses": [D, T, P], "frames": args.frames, "median_ms": median,
              "max_sum_pairs": pairs, "max_sum_rate": rate, "plain_xla_rate": plain,
              "peak_rate": peak, "ghz": ghz, "cores": cores, "lanes": args.lanes,
              "pipes": args.pipes, "load": os.getloadavg()}  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "profile_step.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [f"# One default tracking step, stage by stage (N = {D * T * P}: {D},{T},{P})", "",
             f"Median over {args.frames} frames of a synthetic `reach` after two warm-up frames, "
             f"{cores} cores, load {os.getloadavg()[0]:.1f}. Each device kernel compiled and "
             "timed alone; the halves are the step's own (fused) programs.", "",
             "| stage | ms |", "|---|---|"]  # fmt: skip
    lines += [f"| {name} | {v:.1f} |" for name, v in median.items()]
    lines += ["", f"Max-sum: {pairs / 1e6:.0f} M max-add pairs a frame in "
              f"{median['device: max-sum']:.1f} ms, {rate / 1e9:.2f} G pairs/s; a plain XLA "
              f"max-plus matrix product of the same size here {plain / 1e9:.2f} G/s; the CPU's "
              f"peak {peak / 1e9:.0f} G/s ({args.lanes} lanes × {args.pipes} pipes / 2 × "
              f"{ghz:.2f} GHz × {cores} cores): max-sum runs at {100 * rate / peak:.1f} % of "
              f"peak and {100 * rate / plain:.0f} % of the plain product."]  # fmt: skip
    (args.out / "profile_step.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
