"""The gradient checks the kernel tests share: jax's gradient of a scalar objective against
central differences along random directions, in float64, in a process of its own."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def f64(tree):
    """``tree`` with its floating arrays in float64 (needs JAX_ENABLE_X64)."""
    return jax.tree.map(
        lambda a: jnp.asarray(a, jnp.float64) if jnp.issubdtype(a.dtype, jnp.floating) else a,
        tree,
    )


def assert_gradient_matches(f, flat, *, h: float = 1e-5, directions: int = 5) -> None:
    """jax's gradient of ``f`` (jitted, flat float64 vector to a scalar) at ``flat`` equals
    central differences (step ``h``) along ``directions`` random unit directions."""
    g = np.asarray(jax.jit(jax.grad(f))(flat))
    assert g.dtype == np.float64 and np.all(np.isfinite(g))
    rng = np.random.default_rng(0)
    for _ in range(directions):
        v = rng.normal(size=flat.shape)
        v /= np.linalg.norm(v)
        fd = (float(f(flat + h * v)) - float(f(flat - h * v))) / (2 * h)
        np.testing.assert_allclose(g @ v, fd, rtol=1e-4, atol=1e-3)


def run_in_x64(module: str, function: str) -> None:
    """Run ``module.function()`` in its own process with JAX_ENABLE_X64=1: switching x64 on
    inside the test process leaks cached index constants into later jitted code (jax 0.10)."""
    code = f"import {module}; {module}.{function}()"
    env = dict(os.environ, JAX_ENABLE_X64="1", PYTHONPATH=str(Path(__file__).parent))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
