"""Levenberg–Marquardt (optimistix) on residuals whose Jacobian is formed once per evaluation.

optimistix linearises the residuals (``jax.linearize``) and then both materialises that linear
map, for the QR solve of each damped step, and transposes it, for the gradient its trust region
compares the step against: the objective's forward-mode and reverse-mode derivatives are both
compiled and run. Here the residuals carry a custom JVP whose rule forms the dense Jacobian by
forward mode (the parameters' basis pushed through in one batch) beside the values, so the
linear map optimistix sees is a product with that matrix, free to materialise and transpose.
The iterations are the same; the solve compiles and runs in much less time (measured in
docs/kernels_history.md).

The custom JVP differentiates with respect to the parameters only: ``args`` are constants of
the solve (differentiate the residuals themselves, not this wrapper, for anything else).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optimistix as optx
from jax.flatten_util import ravel_pytree

__all__ = ["dense_jacobian", "solve"]


def dense_jacobian(fn):
    """``fn(y)`` (a pytree of floats → (M,) residuals) with a custom JVP: the rule returns the
    values and J·t with J (M, n) formed by forward mode over the n parameters of ``y``."""

    @jax.custom_jvp
    def f(y):
        return fn(y)

    @f.defjvp
    def f_jvp(primals, tangents):
        (y,), (t,) = primals, tangents
        flat, unravel = ravel_pytree(y)

        def g(x):
            return fn(unravel(x))

        basis = jnp.eye(flat.size, dtype=flat.dtype)
        r, J = jax.vmap(lambda e: jax.jvp(g, (flat,), (e,)), out_axes=(None, 1))(basis)
        return r, J @ ravel_pytree(t)[0]

    return f


def solve(fn, y0, args, steps: int, *, rtol: float = 0.0, atol: float = 0.0) -> optx.Solution:
    """At most ``steps`` Levenberg–Marquardt iterations on ``fn(y, args)`` from ``y0``
    (``throw=False``: a fixed budget, so the caller compiles once and judges the result);
    ``rtol``/``atol`` optimistix's Cauchy termination (0: run the whole budget)."""
    f = dense_jacobian(lambda y: fn(y, args))
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    return optx.least_squares(lambda y, _: f(y), solver, y0, None, max_steps=steps, throw=False)
