"""Benchmark: hypotheses + ray–quadric render + evidence for all 16 parts (§2.6.1–2.6.4).

Prints, for the thesis's setting N = 8100 (Table 3.1: 20 directions × 5 twists × 81 positions)
and a few smaller N, the compile time and the steady-state seconds per frame (median and
minimum of repeated calls, wall clock and process CPU time), the compiled step's temporary
memory and the process's peak RSS; then the plain-NumPy reference (the same patches and
formulas, one hypothesis at a time, as the thesis's MATLAB did) on a sample of hypotheses,
its agreement with the JAX values, and its time extrapolated to N = 8100.

Run from the repository root::

    .venv/bin/python benchmarks/bench_evidence.py            # full
    .venv/bin/python benchmarks/bench_evidence.py --quick    # fewer repeats, no N sweep

The scene is a synthetic rest-pose hand at 1.2 m rendered by the NumPy reference with 2 mm
depth noise and 10 % missing pixels, observed through ``make_observation``.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the NumPy references live with the tests

from test_evidence import noisy_observation, render_image  # noqa: E402
from test_render import np_render_part  # noqa: E402

from jaxhand import evidence as E  # noqa: E402
from jaxhand import hand as H  # noqa: E402
from jaxhand import hypotheses as hy  # noqa: E402
from jaxhand import render as R  # noqa: E402
from jaxhand.camera import KINECT_V1, pixel_rays  # noqa: E402

SHAPE = H.HandShape.default()
PARTS = H.forward(H.KinematicPose.rest(wrist=(0.0, 60.0, 1200.0)), SHAPE)


def make_step(hcfg: hy.HypothesisConfig, ecfg: E.EvidenceConfig, options=None):
    def step(prev: H.PartPoses, obs):
        hyp = hy.generate(prev, hcfg)
        return E.log_evidence(hyp, obs, SHAPE, KINECT_V1, ecfg)

    return jax.jit(step, compiler_options=options)


def timed(fn, *args, repeats: int):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return first, np.array(walls), np.array(cpus)


def np_patch_log_phi(k, centre, Rm, obs, cfg: E.EvidenceConfig, stride: int):
    """NumPy evidence of one hypothesis on its patch (same placement rule as the JAX code)."""
    size = cfg.palm_patch if k == 0 else cfg.finger_patch[k - 1]
    u0, v0 = (int(x) for x in np.asarray(obs.origin))
    z = max(centre[2], 1.0)
    u = KINECT_V1.fx * centre[0] / z + KINECT_V1.cx - u0
    v = KINECT_V1.fy * centre[1] / z + KINECT_V1.cy - v0
    half = 0.5 * (size - 1) * stride
    cols = int(np.round(u - half)) + stride * np.arange(size)
    rows = int(np.round(v - half)) + stride * np.arange(size)
    jj, ii = np.meshgrid(cols, rows)
    S = obs.depth.shape[0]
    D0 = np.asarray(obs.depth, np.float64)
    inside = (ii >= 0) & (ii < S) & (jj >= 0) & (jj < S)
    ci, cj = np.clip(ii, 0, S - 1), np.clip(jj, 0, S - 1)
    D = np.where(inside, D0[ci, cj], 0.0)
    near = np.asarray(obs.nearest)[ci, cj]
    rays = pixel_rays(u0 + jj.ravel(), v0 + ii.ravel(), KINECT_V1)
    M = np_render_part(k, centre, Rm, SHAPE, rays).reshape(ii.shape)
    model = np.isfinite(M)
    w = cfg.palm_weight if k == 0 else cfg.weight
    m, n = near[..., 0], near[..., 1]
    with np.errstate(invalid="ignore"):
        nearest = np.sqrt((ii - m) ** 2 + (jj - n) ** 2 + w * (M - D0[m, n]) ** 2)
        delta = np.where(D > 0, np.abs(M - D), nearest)
    mean = delta[model].mean() if model.any() else cfg.empty_delta_mm
    eps = 0.0
    if k in H.DISTAL_PARTS and cfg.tip_extension_mm > 0:
        Me = np_render_part(k, centre, Rm, SHAPE, rays, cfg.tip_extension_mm).reshape(ii.shape)
        ext = np.isfinite(Me) & ~model
        with np.errstate(invalid="ignore"):
            inl = ext & (D > 0) & (np.abs(Me - D) < cfg.tip_inlier_mm)
        eps = inl.sum() / max(ext.sum(), 1)
    return -((mean / cfg.sigma) ** 2) - (eps / cfg.sigma_tip) ** 2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="3 repeats, N = 8100 only")
    ap.add_argument("--numpy-samples", type=int, default=16, help="hypotheses per part")
    args = ap.parse_args()
    repeats = 3 if args.quick else args.repeats

    cpu = platform.processor() or platform.machine()
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {os.cpu_count()} CPUs ({cpu}), "
          f"load average {load}")  # fmt: skip
    print("timings on a shared machine are noisy: CPU time is the steadier figure\n")

    obs = noisy_observation(render_image(PARTS), seed=0, drop=0.1)
    ecfg = E.EvidenceConfig()
    print(f"evidence config: finger patches {ecfg.finger_patch}, palm {ecfg.palm_patch} px")

    sweep = [(20, 5, 81)] if args.quick else [(7, 3, 7), (20, 5, 9), (20, 5, 27), (20, 5, 81)]
    print(f"\n{'options':>8} {'N':>6} {'D×T×P':>10} {'compile s':>10} {'wall med s':>11} "
          f"{'wall min s':>11} {'cpu med s':>10} {'XLA temp MB':>12}")  # fmt: skip
    results = {}
    runs = [(None, shape) for shape in sweep] + [("cpu", shape) for shape in sweep]
    for opt, (D, T, P) in runs:
        hcfg = hy.HypothesisConfig(n_directions=D, n_twists=T, n_positions=P)
        step = make_step(hcfg, ecfg, E.CPU_COMPILER_OPTIONS if opt else None)
        t0 = time.perf_counter()
        compiled = step.lower(PARTS, obs).compile()
        compile_s = time.perf_counter() - t0
        mem = compiled.memory_analysis()
        temp = getattr(mem, "temp_size_in_bytes", float("nan")) / 2**20 if mem else float("nan")
        _, walls, cpus = timed(compiled, PARTS, obs, repeats=repeats)
        results[opt, hcfg.n] = hcfg
        dtp = f"{D}×{T}×{P}"
        print(f"{opt or 'default':>8} {hcfg.n:>6} {dtp:>10} {compile_s:>10.2f} "
              f"{np.median(walls):>11.3f} {walls.min():>11.3f} {np.median(cpus):>10.3f} "
              f"{temp:>12.1f}")  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"process peak RSS so far: {peak:.0f} MB (includes compilation)")

    # ------------------------------------------------------------------ NumPy reference
    hcfg = results[None, 8100]
    hyp = jax.jit(hy.generate, static_argnums=1)(PARTS, hcfg)
    raw = E.EvidenceConfig(normalize=False)
    le = np.asarray(make_step(hcfg, raw)(PARTS, obs))
    le_fast = np.asarray(make_step(hcfg, raw, E.CPU_COMPILER_OPTIONS)(PARTS, obs))
    fc = np.asarray(hyp.flat_centre(), np.float64)
    fr = np.asarray(hyp.flat_rotation(), np.float64)
    bound = np.asarray(R.bound_radius(SHAPE, ecfg.tip_extension_mm))
    rng = np.random.default_rng(0)
    k_samples = args.numpy_samples
    t_total, errs, errs_fast = 0.0, [], []
    for k in range(16):
        size = ecfg.palm_patch if k == 0 else ecfg.finger_patch[k - 1]
        z0 = float(PARTS.centre[k, 2])
        stride = int(R.patch_stride(jnp.float32(z0), jnp.float32(bound[k]), size, KINECT_V1))
        ns = rng.choice(hcfg.n, k_samples, replace=False)
        t0 = time.perf_counter()
        ref = [np_patch_log_phi(k, fc[k, n], fr[k, n], obs, ecfg, stride) for n in ns]
        t_total += time.perf_counter() - t0
        errs.append(np.max(np.abs(np.array(ref) - le[k, ns])))
        errs_fast.append(np.max(np.abs(np.array(ref) - le_fast[k, ns])))
    per_hyp = t_total / (16 * k_samples)
    print(f"\nNumPy reference, {k_samples} hypotheses × 16 parts, one at a time: {t_total:.2f} s "
          f"({per_hyp * 1e3:.2f} ms a hypothesis); max |log φ_numpy − log φ_jax| = "
          f"{max(errs):.2e} (default), {max(errs_fast):.2e} (cpu options)")  # fmt: skip
    rel = np.abs(le_fast - le) / np.maximum(1.0, np.abs(le))
    print(f"cpu options vs default over all 16 × 8100: median rel. diff {np.median(rel):.1e}, "
          f"share > 1e-3: {np.mean(rel > 1e-3):.1e}, max {rel.max():.1e}; per-part argmax equal: "
          f"{bool(np.all(le_fast.argmax(1) == le.argmax(1)))}")  # fmt: skip
    print(
        f"NumPy reference extrapolated to 16 × 8100 hypotheses: {per_hyp * 16 * 8100:.0f} s "
        "a frame (no twist sharing; the JAX step renders a cylinder once for its 5 twists)"
    )
    # the cross-check of the sampled hypotheses above counts as a reference run of the same maths
    print(f"process peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
