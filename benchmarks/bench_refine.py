"""Benchmark: the continuous refinement (jaxhand.refine) alone, in seconds per frame, and what
it recovers, over its two cost knobs (LM steps, sampled hand points).

    .venv/bin/python benchmarks/bench_refine.py            # steps 4/8/16 × points 128/256/384
    .venv/bin/python benchmarks/bench_refine.py --quick    # the default configuration only
    .venv/bin/python benchmarks/bench_refine.py --quick --refine collision=None  # one rule off

The frame is frame 1 of ``jaxhand synth abduction`` with its ground-truth hand mask (as
bench_step.py). The start is the ground-truth-fitted pose perturbed (wrist 6 mm, palm 3°,
free angles 5° σ, fixed seed), as a max-sum result a grid step off would be; reported: compile
time, wall and CPU seconds per call (median over repeats), keypoint error against the
unperturbed pose before and after. The tracker's extra time per frame is the wall figure of
its configuration (bench_step.py measures the rest of the step).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from accuracy import add_refine_option, parsed_refine  # noqa: E402
from bench_step import frame_inputs, timed  # noqa: E402

from jaxhand import hand as H  # noqa: E402
from jaxhand import refine as RF  # noqa: E402
from jaxhand import rotations as rot  # noqa: E402
from jaxhand.step import _compiler_options  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    add_refine_option(ap)
    args = ap.parse_args()
    changes = parsed_refine(ap, args)
    with tempfile.TemporaryDirectory() as tmp:
        intr, shape, parts, _, obs = frame_inputs(Path(tmp))
    limits = H.JointLimits.default()
    truth, _ = H.inverse(parts, shape)
    rng = np.random.default_rng(0)
    start = H.KinematicPose(
        truth.wrist + jnp.asarray(rng.normal(0, 6, 3), jnp.float32),
        truth.palm_rotation @ rot.exp_so3(jnp.asarray(rng.normal(0, 0.05, 3), jnp.float32)),
        truth.angles + jnp.asarray(rng.normal(0, 0.09, (15, 3)) * H.FREE_DOF, jnp.float32),
    )
    parts0 = H.forward(start, shape)
    kp_true = np.asarray(H.keypoints(parts, shape))
    err0 = np.linalg.norm(np.asarray(H.keypoints(parts0, shape)) - kp_true, axis=-1).mean()
    default = RF.RefineConfig().replace(**changes)
    grid = [(default.steps, default.data.n_points)]
    if not args.quick:
        grid = [(s, p) for s in (4, 8, 16) for p in (128, 256, 384)]
    fn = jax.jit(RF.refine, static_argnames=("intr", "cfg"), compiler_options=_compiler_options())
    print(f"backend {jax.default_backend()}, start error {err0:.1f} mm")
    print("steps points  compile_s  wall_s  cpu_s  error_mm")
    for steps, n_points in grid:
        cfg = default.replace(steps=steps, data__n_points=n_points)
        # the previous frame = the start, so the temporal term does not know the answer
        t0 = time.perf_counter()
        compiled = fn.lower(parts0, parts0, obs, shape, limits, intr, cfg).compile()
        compile_s = time.perf_counter() - t0
        _, wall, cpu = timed(lambda c=compiled: c(parts0, parts0, obs, shape, limits), args.repeats)
        out = compiled(parts0, parts0, obs, shape, limits)
        err = np.linalg.norm(np.asarray(H.keypoints(out.parts, shape)) - kp_true, axis=-1).mean()
        print(f"{steps:5d} {n_points:6d} {compile_s:10.1f} {wall:7.3f} {cpu:6.3f} {err:9.2f}")


if __name__ == "__main__":
    main()
