"""Time per frame against the number of hypotheses: the counterpart of the thesis's Figs. 3.16–3.17.

Sweeps the whole device step (hypotheses, render, evidence, ψ tables, max-sum, collision) over
the total number of hypotheses per part N = D·T·P (about 100 to 8100), and over each kind varied
alone around the thesis's setting (Table 3.1: D = 20 directions, T = 5 twists, P = 81
positions). For each configuration: compile time, steady-state wall and CPU seconds (medians over
repeats, each repeat from the same state on the same frame), the compiled step's XLA temporary
memory; at the end the process's peak RSS. The growth exponent k of time ∝ N^k is fitted on a
log–log scale (the thesis found about N², §3.5). In the same run, the plain-NumPy reference (the
evidence one hypothesis at a time and dense N×N max-sum, as the thesis's MATLAB did) at the sizes
it can manage, so each speed-up is a ratio measured side by side.

    .venv/bin/python benchmarks/hypotheses_vs_time.py                       # CPU, writes results
    .venv/bin/python benchmarks/hypotheses_vs_time.py --device gpu          # on a GPU
    .venv/bin/python benchmarks/hypotheses_vs_time.py --quick               # fewer sizes

Writes ``OUT/hypotheses_vs_time.csv``, ``.json`` and ``.png`` (default OUT:
``benchmarks/results/<device>``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TOTAL = [(5, 3, 7), (7, 3, 9), (7, 3, 27), (20, 5, 9), (20, 5, 27), (20, 5, 57), (20, 5, 81)]
POSITIONS = [(20, 5, p) for p in (7, 19, 27, 57, 81)]
DIRECTIONS = [(d, 5, 81) for d in (5, 10, 15, 20, 30)]
TWISTS = [(20, t, 81) for t in (1, 3, 5, 7, 9)]
QUICK = {"total": [(7, 3, 9), (20, 5, 27), (20, 5, 81)], "positions": [(20, 5, 27)],
         "directions": [(10, 5, 81)], "twists": [(20, 3, 81)]}  # fmt: skip
NUMPY_MAX_N = 567


def fit_exponent(ns, ts):
    """Least-squares slope k of log t = k log N + c (on the points with N ≥ 500)."""
    import numpy as np

    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    keep = (ns >= 500) & np.isfinite(ts) & (ts > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns[keep]), np.log(ts[keep]), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu", choices=["cpu", "gpu"], help="JAX platform")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="a few sizes only")
    ap.add_argument("--no-numpy", action="store_true", help="skip the NumPy reference")
    ap.add_argument("--out", default=None, help="output folder")
    args = ap.parse_args()
    os.environ["JAX_PLATFORMS"] = args.device if args.device == "cpu" else "cuda"

    import jax
    import numpy as np

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_step import frame_inputs, measure_step, numpy_step

    from jaxhand import hand as H
    from jaxhand import hypotheses
    from jaxhand.evidence import EvidenceConfig

    out = Path(args.out) if args.out else ROOT / "benchmarks" / "results" / args.device
    out.mkdir(parents=True, exist_ok=True)
    dev = jax.devices()[0]
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"jax {jax.__version__} on {dev.platform} ({dev.device_kind}), {os.cpu_count()} CPUs, "
          f"load average {load}")  # fmt: skip
    limits = H.JointLimits.default()
    with tempfile.TemporaryDirectory() as tmp:
        intr, shape, parts, angles, obs = frame_inputs(Path(tmp))
    sweeps = QUICK if args.quick else {
        "total": TOTAL, "positions": POSITIONS, "directions": DIRECTIONS, "twists": TWISTS,
    }  # fmt: skip
    rows, compiled_cache = [], {}
    header = (f"{'sweep':>10} {'N':>6} {'D×T×P':>9} {'compile s':>9} {'wall s':>8} {'cpu s':>7} "
              f"{'XLA MB':>7} {'NumPy s':>8} {'ratio':>6}")  # fmt: skip
    print(header)
    for sweep, configs in sweeps.items():
        for D, T, P in configs:
            hcfg = hypotheses.HypothesisConfig(n_directions=D, n_twists=T, n_positions=P)
            key = (D, T, P)
            if key not in compiled_cache:
                inputs = (intr, shape, parts, angles, obs)
                compile_s, wall, cpu, temp = measure_step(hcfg, inputs, limits, args.repeats)
                np_s = np.nan
                if not args.no_numpy and hcfg.n <= NUMPY_MAX_N:
                    te, tm, _, _ = numpy_step(intr, shape, parts, angles, obs, hcfg,
                                              EvidenceConfig(), limits)  # fmt: skip
                    np_s = te + tm
                compiled_cache[key] = (compile_s, wall, cpu, temp, np_s)
            compile_s, wall, cpu, temp, np_s = compiled_cache[key]
            row = {"sweep": sweep, "N": hcfg.n, "directions": D, "twists": T, "positions": P,
                   "compile_s": compile_s, "wall_s": wall, "cpu_s": cpu, "xla_temp_mb": temp,
                   "numpy_s": np_s,
                   "ratio": np_s / wall if np.isfinite(np_s) else np.nan}  # fmt: skip
            rows.append(row)
            print(f"{sweep:>10} {hcfg.n:>6} {f'{D}×{T}×{P}':>9} {compile_s:>9.1f} {wall:>8.3f} "
                  f"{cpu:>7.3f} {temp:>7.0f} {np_s:>8.2f} {row['ratio']:>6.0f}")  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10
    exponents = {}
    for sweep in sweeps:
        sel = [r for r in rows if r["sweep"] == sweep]
        exponents[sweep] = fit_exponent([r["N"] for r in sel], [r["wall_s"] for r in sel])
    print("\nfitted growth exponent k (wall ∝ N^k, N ≥ 500): "
          + ", ".join(f"{k} {v:.2f}" for k, v in exponents.items()))  # fmt: skip
    print(f"peak RSS of the process: {peak:.0f} MB")

    with (out / "hypotheses_vs_time.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    meta = {
        "device": dev.device_kind if dev.platform != "cpu" else "cpu", "cpus": os.cpu_count(),
        "machine": platform.machine(), "jax": jax.__version__, "load_average": os.getloadavg(),
        "repeats": args.repeats, "peak_rss_mb": peak, "exponents": exponents, "rows": rows,
        "thesis_seconds_per_frame_at_8100": 60.0,
    }  # fmt: skip
    (out / "hypotheses_vs_time.json").write_text(json.dumps(meta, indent=1, default=float) + "\n")
    _plot(rows, exponents, out / "hypotheses_vs_time.png", meta["device"])
    print(f"wrote {out}/hypotheses_vs_time.csv, .json, .png")


def _plot(rows, exponents, path, device):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    tot = [r for r in rows if r["sweep"] == "total"]
    n = np.array([r["N"] for r in tot])
    a.loglog(n, [r["wall_s"] for r in tot], "o-", label=f"JAX ({device})")
    npy = [(r["N"], r["numpy_s"]) for r in tot if np.isfinite(r["numpy_s"])]
    if npy:
        a.loglog(*zip(*npy, strict=True), "s--", label="plain NumPy reference")
    a.set_xlabel("hypotheses per part N")
    a.set_ylabel("seconds per frame")
    a.set_title(f"whole step vs N (k = {exponents.get('total', float('nan')):.2f}), cf. Fig. 3.16")
    a.legend()
    for sweep, key, colour in (("positions", "positions", "r"), ("directions", "directions", "g"),
                               ("twists", "twists", "b")):  # fmt: skip
        sel = [r for r in rows if r["sweep"] == sweep]
        if sel:
            k = exponents.get(sweep, float("nan"))
            b.plot([r[key] for r in sel], [r["wall_s"] for r in sel], "o-", color=colour,
                   label=f"{sweep} varied (k = {k:.2f})")  # fmt: skip
    b.set_xlabel("count of the varied kind (others at 20 × 5 × 81)")
    b.set_ylabel("seconds per frame")
    b.set_title("each kind alone, cf. Fig. 3.17")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
