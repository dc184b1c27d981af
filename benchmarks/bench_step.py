"""Benchmark: the whole device step (hypotheses, render, evidence, ψ tables, max-sum, collision
correction) in seconds per frame, against the plain-NumPy reference in the same run.

    .venv/bin/python benchmarks/bench_step.py              # N = 8100 and a sweep, NumPy to 567
    .venv/bin/python benchmarks/bench_step.py --quick      # N = 8100 only, 3 repeats

The frame is a real synthetic one: frame 1 of ``jaxhand synth abduction`` (made in a temporary
folder), its ground-truth hand mask as the segmentation, the state fitted to its ``init.json``.
Each repeat starts from the same state, so every call does the same work. Reported: compile
time, wall and CPU seconds per frame (median over repeats), the compiled step's XLA temporary
memory and the process's peak RSS. The NumPy reference evaluates the same evidence formulas one
hypothesis at a time (as the thesis's MATLAB did) and runs dense N×N max-sum on the same tables;
its time is measured where it can run (N ≤ 567) and the ratio given at those sizes. The thesis's
own figure is about 60 s a frame at N = 8100 (MATLAB, 4-core laptop, §3.1).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "tests"))

import bench_evidence  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from bench_evidence import np_patch_log_phi  # noqa: E402

from jaxhand import belief, compat, fit, hypotheses  # noqa: E402
from jaxhand import evidence as E  # noqa: E402
from jaxhand import hand as H  # noqa: E402
from jaxhand import render as R  # noqa: E402
from jaxhand.io import open_recording  # noqa: E402
from jaxhand.observation import make_observation  # noqa: E402
from jaxhand.step import StepConfig, discrete_step  # noqa: E402
from jaxhand.synth import make_recording  # noqa: E402


def frame_inputs(tmp: Path):
    rec_path = make_recording("abduction", tmp / "rec", first=2, seed=0)
    rec = open_recording(rec_path)
    init = fit.fit_keypoints(rec.init["keypoints_mm"])
    shape = init.shape
    parts = H.forward(init.pose, shape)
    angles, _ = H.joint_angles(parts, shape)
    frame = rec[1]
    mask = cv2.imread(str(rec_path / "groundtruth" / "hand_mask" / "000001.png"), 0) > 0
    obs = make_observation(frame.depth_mm, mask, np.asarray(parts.centre[0]), rec.intrinsics)
    return rec.intrinsics, shape, parts, angles, obs


def timed(fn, repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn())
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return first, np.median(walls), np.median(cpus)


def measure_step(hcfg, inputs, limits, repeats):
    """Compile the device step's discrete half for ``hcfg`` (hypotheses to collision correction:
    without the refinement the other half only computes angles and keypoints) and time it:
    (compile s, wall s, CPU s, XLA temp MB)."""
    intr, shape, parts, angles, obs = inputs
    cfg = StepConfig(hypotheses=hcfg)
    t0 = time.perf_counter()
    compiled = discrete_step.lower(parts, angles, obs, shape, limits, intr, cfg).compile()
    compile_s = time.perf_counter() - t0
    mem = compiled.memory_analysis()
    temp = getattr(mem, "temp_size_in_bytes", float("nan")) / 2**20 if mem else float("nan")
    _, wall, cpu = timed(lambda: compiled(parts, angles, obs, shape, limits), repeats)
    return compile_s, wall, cpu, temp


def numpy_step(intr, shape, parts, angles, obs, hcfg, ecfg, limits):
    """Plain NumPy: evidence hypothesis by hypothesis, then dense max-sum on N×N tables."""
    if intr.fx != 525.0:
        raise ValueError("the NumPy evidence reference assumes the Kinect v1 intrinsics")
    bench_evidence.SHAPE = shape  # the reference renders the module's SHAPE: use this hand's
    hyp = hypotheses.generate(parts, hcfg)
    centres = np.asarray(hyp.flat_centre(), float)
    rots = np.asarray(hyp.flat_rotation(), float)
    bound = np.asarray(R.bound_radius(shape, ecfg.tip_extension_mm))
    strides = []
    for k in range(16):
        size = ecfg.palm_patch if k == 0 else ecfg.finger_patch[k - 1]
        z0 = jnp.float32(float(parts.centre[k, 2]))
        strides.append(int(R.patch_stride(z0, jnp.float32(bound[k]), size, intr)))
    t0 = time.perf_counter()
    log_phi = np.zeros((16, hcfg.n))
    for k in range(16):
        for n in range(hcfg.n):
            log_phi[k, n] = np_patch_log_phi(k, centres[k, n], rots[k, n], obs, ecfg, strides[k])
    t_evidence = time.perf_counter() - t0
    tables = compat.edge_tables(hyp, shape, limits, angles, compat.CompatConfig())
    psi = belief.dense_log_psi(tables)
    psi = np.concatenate([np.zeros_like(psi[:1]), psi])  # row 0 (the palm) unused
    t0 = time.perf_counter()
    best = np.asarray(belief.dense_max_sum(H.PARENT, log_phi, psi)[0])
    t_maxsum = time.perf_counter() - t0
    jax_phi = np.asarray(E.log_evidence(hyp, obs, shape, intr, ecfg))
    ref = log_phi - log_phi.max(axis=1, keepdims=True)
    err = float(np.max(np.abs(ref - jax_phi) / np.maximum(1.0, np.abs(ref))))
    return t_evidence, t_maxsum, err, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats = 3 if args.quick else args.repeats
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPUs, "
          f"load average {load} (CPU seconds are steadier on a shared machine)")  # fmt: skip
    limits = H.JointLimits.default()
    with tempfile.TemporaryDirectory() as tmp:
        intr, shape, parts, angles, obs = frame_inputs(Path(tmp))
    sweep = (
        [(20, 5, 81)]
        if args.quick
        else [(7, 3, 3), (7, 3, 9), (7, 3, 27), (20, 5, 27), (20, 5, 81)]
    )
    print(f"\n{'N':>6} {'D×T×P':>9} {'compile s':>10} {'wall s':>8} {'cpu s':>7} {'XLA MB':>8} "
          f"{'NumPy s':>9} {'ratio':>7}")  # fmt: skip
    notes = []
    for D, T, P in sweep:
        hcfg = hypotheses.HypothesisConfig(n_directions=D, n_twists=T, n_positions=P)
        inputs = (intr, shape, parts, angles, obs)
        compile_s, wall, cpu, temp = measure_step(hcfg, inputs, limits, repeats)
        np_s, ratio = float("nan"), float("nan")
        if hcfg.n <= 567:
            te, tm, err, best = numpy_step(intr, shape, parts, angles, obs, hcfg,
                                           E.EvidenceConfig(), limits)  # fmt: skip
            np_s = te + tm
            ratio = np_s / wall
            notes.append(f"N = {hcfg.n}: NumPy evidence {te:.2f} s + dense max-sum {tm:.2f} s; "
                         f"max relative |log φ numpy − jax| = {err:.1e}; NumPy max-sum "
                         "configuration "
                         f"{best.tolist()}")  # fmt: skip
        print(f"{hcfg.n:>6} {f'{D}×{T}×{P}':>9} {compile_s:>10.1f} {wall:>8.3f} {cpu:>7.3f} "
              f"{temp:>8.0f} {np_s:>9.2f} {ratio:>7.0f}")  # fmt: skip
    print("\n".join(notes))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    print(f"\npeak RSS of the whole process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
