"""Benchmark: compatibilities + max-sum (+ collision pass) per frame, against a dense NumPy
reference in the same run.

    .venv/bin/python benchmarks/bench_belief.py [--repeats 7] [--sizes 100,200,400,800]

Prints, at the thesis's N = 8100 (Table 3.1: 20 directions × 5 twists × 81 positions):
compile time, then the steady-state median over repeats of: building the ψ tables
(``compat.edge_tables``), max-sum (``belief.max_sum``), both in one jitted call, the collision
pass forced to run, and ``collision.correct`` on a frame without crossings (the ``lax.cond``
skip). Peak memory: the process's max RSS, and XLA's own buffer sizes of the compiled step.
Then, at sizes the dense reference can manage, the plain-NumPy thesis algorithm (full N×N ψ
per edge from the geometry, eq. 2.10 dense) next to the JAX step, their ratio, and a check that
both give the same configuration. Timings on a shared machine are noisy: the load average is
printed with them.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxhand import belief, collision, compat
from jaxhand import hand as H
from jaxhand.hypotheses import HypothesisConfig, generate

SHAPE = H.HandShape.default()
LIMITS = H.JointLimits.default()


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def timed(fn, *args, repeats=7):
    """(compile + first run s, median steady-state wall s, wall runs, median process CPU s).

    CPU time counts all threads of this process; on a machine shared with other jobs it shows
    the work done, where the wall time also shows the waiting."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    runs, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return first, float(np.median(runs)), runs, float(np.median(cpu))


def frame_inputs(cfg: HypothesisConfig, seed=0):
    """Hypotheses around a rest pose turned a little, random evidence, previous angles."""
    rng = np.random.default_rng(seed)
    pose = H.KinematicPose.rest()
    parts = H.forward(pose, SHAPE)
    hyps = generate(parts, cfg)
    log_phi = jnp.asarray(-np.abs(rng.normal(size=(16, cfg.n))) * 5, jnp.float32)
    return hyps, log_phi, pose.angles


@jax.jit
def step(hyps, log_phi, prev):
    tables = compat.edge_tables(hyps, SHAPE, LIMITS, prev)
    return belief.max_sum(log_phi, tables)


tables_fn = jax.jit(lambda h, prev: compat.edge_tables(h, SHAPE, LIMITS, prev))
max_sum_fn = jax.jit(belief.max_sum)


@jax.jit
def forced_collision(hyps, log_phi, tables, best):
    struct = collision.struct_tables(hyps, SHAPE)
    return collision.correction_pass(log_phi, tables, struct, best[0])


correct_fn = jax.jit(lambda h, lp, t, b: collision.correct(h, lp, t, b, SHAPE))


# ----------------------------------------------------------------------------- dense reference


def dense_reference(hyps, log_phi, prev, cfg: compat.CompatConfig | None = None):
    """The thesis's algorithm in plain NumPy: an N×N ψ per edge from the geometry (§2.6.5–
    2.6.7), then dense max-sum (eq. 2.10). Returns (best (16,), seconds)."""
    cfg = cfg or compat.CompatConfig()
    t0 = time.perf_counter()
    v = np.asarray(hyps.direction, np.float64)
    R = np.asarray(hyps.rotation, np.float64)
    c = np.asarray(hyps.centre, np.float64)
    D, T, P = R.shape[1], R.shape[2], c.shape[2]
    N = D * T * P
    flat_v = np.broadcast_to(v[:, :, None, None], (16, D, T, P, 3)).reshape(16, N, 3)
    flat_R = np.broadcast_to(R[:, :, :, None], (16, D, T, P, 3, 3)).reshape(16, N, 3, 3)
    flat_c = np.broadcast_to(c[:, :, None], (16, D, T, P, 3)).reshape(16, N, 3)
    L = np.asarray(SHAPE.lengths, np.float64)
    att = np.asarray(SHAPE.attachments, np.float64)
    lo, hi = (np.asarray(x, np.float64) for x in compat.valid_intervals(LIMITS, prev, cfg))
    sig = np.array([cfg.sigma_flex, cfg.sigma_abd, cfg.sigma_twist])
    side = np.array([1.0, SHAPE.side, SHAPE.side])
    psi = np.zeros((16, N, N))
    for child in range(1, 16):
        par, j = H.PARENT[child], child - 1
        xc = flat_c[child] - L[child] / 2 * flat_v[child]
        if par == 0:
            k = np.flatnonzero(H.FINGER_PARTS[:, 0] == child)[0]
            xp = flat_c[0] + flat_R[0] @ att[k]
        else:
            xp = flat_c[par] + L[par] / 2 * flat_v[par]
        vm = flat_v[child][:, None] + flat_v[par][None]
        vm /= np.maximum(np.linalg.norm(vm, axis=-1, keepdims=True), 1e-12)
        d = xc[:, None] - xp[None]
        dl = np.sum(d * vm, -1)
        prox = -(np.sum(d * d, -1) - dl**2) / cfg.sigma_prox**2 - dl**2 / cfg.sigma_length**2
        E = np.einsum("pki,ckl->cpil", flat_R[par], flat_R[child])
        a = -np.arcsin(np.clip(E[..., 0, 1], -1, 1))
        f = np.arcsin(np.clip(E[..., 0, 2] / np.cos(a), -1, 1))
        t = np.arctan2(E[..., 2, 1], E[..., 1, 1])
        ang = np.stack([f, a, t], -1) * side
        dist = np.maximum(lo[j] - ang, 0) + np.maximum(ang - hi[j], 0)
        lang = -np.sum((dist / sig) ** 2, -1)
        lang = np.where(E[..., 0, 0] > 0, lang, -cfg.invalid_penalty)
        psi[child] = prox + lang
    best, _ = belief.dense_max_sum(H.PARENT, np.asarray(log_phi, np.float64), psi)
    return best, time.perf_counter() - t0


def size_config(n: int) -> HypothesisConfig:
    table = {100: (4, 5, 5), 200: (8, 5, 5), 400: (8, 5, 10), 800: (16, 5, 10), 1600: (16, 5, 20)}
    D, T, P = table[n]
    return HypothesisConfig(n_directions=D, n_twists=T, n_positions=P)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sizes", default="100,200,400,800")
    args = ap.parse_args()
    print(f"jax {jax.__version__} on {jax.devices()[0].device_kind}, {os.cpu_count()} CPU cores")
    print(f"load average at start: {os.getloadavg()}")
    base = rss_mb()

    cfg = HypothesisConfig()
    hyps, log_phi, prev = frame_inputs(cfg)
    print(f"\nN = {cfg.n} (D = {cfg.n_directions}, T = {cfg.n_twists}, P = {cfg.n_positions})")
    first, med, runs, cpu = timed(step, hyps, log_phi, prev, repeats=args.repeats)
    print(f"  ψ tables + max-sum, one jit : {med:.3f} s/frame median wall "
          f"(min {min(runs):.3f}, max {max(runs):.3f}), {cpu:.3f} CPU s; "
          f"compile + first {first:.1f} s")  # fmt: skip
    step_rss = rss_mb()
    _, med_t, _, cpu_t = timed(tables_fn, hyps, prev, repeats=args.repeats)
    tables = tables_fn(hyps, prev)
    _, med_m, _, cpu_m = timed(max_sum_fn, log_phi, tables, repeats=args.repeats)
    print(f"  of which ψ tables           : {med_t:.3f} s ({cpu_t:.3f} CPU s)   "
          f"max-sum: {med_m:.3f} s ({cpu_m:.3f} CPU s)")  # fmt: skip
    res = max_sum_fn(log_phi, tables)
    first_c, med_c, _, cpu_c = timed(forced_collision, hyps, log_phi, tables, res.best,
                                     repeats=args.repeats)  # fmt: skip
    print(f"  collision pass (forced)     : {med_c:.3f} s ({cpu_c:.3f} CPU s; "
          f"compile + first {first_c:.1f} s)")  # fmt: skip
    out = correct_fn(hyps, log_phi, tables, res.best)
    _, med_k, _, _ = timed(correct_fn, hyps, log_phi, tables, res.best, repeats=args.repeats)
    print(f"  collision.correct, ran={bool(out.ran)}: {med_k:.4f} s (detection + lax.cond skip)")
    mem = step.lower(hyps, log_phi, prev).compile().memory_analysis()
    if mem is not None:
        mb = 1024.0**2
        print(f"  XLA buffers of the step     : temp {mem.temp_size_in_bytes / mb:.0f} MB, "
              f"arguments {mem.argument_size_in_bytes / mb:.0f} MB, "
              f"outputs {mem.output_size_in_bytes / mb:.0f} MB")  # fmt: skip
    print(f"  peak RSS after the step     : {step_rss:.0f} MB (after imports {base:.0f} MB); "
          f"after all of the above {rss_mb():.0f} MB")  # fmt: skip
    print(f"  load average now            : {os.getloadavg()}")

    print("\nDense NumPy reference (N×N ψ per edge + eq. 2.10) vs the JAX step, same run")
    print("      N   numpy s   jax s   ratio   same configuration")
    last = None
    for n in (int(s) for s in args.sizes.split(",") if s):
        scfg = size_config(n)
        h, lp, pv = frame_inputs(scfg, seed=n)
        ref_best, t_ref = dense_reference(h, lp, pv)
        _, t_jax, _, _ = timed(step, h, lp, pv, repeats=3)
        got = np.asarray(step(h, lp, pv).best)
        print(f"  {n:5d}  {t_ref:8.3f}  {t_jax:6.3f}  {t_ref / t_jax:6.0f}   "
              f"{bool(np.all(got == ref_best))}")  # fmt: skip
        last = (n, t_ref)
    if last:
        n, t_ref = last
        est = t_ref * (cfg.n / n) ** 2
        print(f"  dense NumPy at N = {cfg.n}, extrapolated ∝ N² from N = {n}: ≈ {est:.0f} s "
              f"(× {est / med:.0f} the JAX step)")  # fmt: skip
    print(f"  peak RSS: {rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
