"""jaxhand.least_squares: the dense-Jacobian JVP against jax's own, and the solve against NumPy's
least squares (linear) and optimistix's plain Levenberg–Marquardt (nonlinear)."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from jaxhand import least_squares as LS


def _curve(y, args):
    """Residuals of a two-exponential fit to samples ``args`` = (t, v), parameters a dict."""
    t, v = args
    model = y["a"][0] * jnp.exp(-y["k"] * t) + y["a"][1] * jnp.sin(y["k"] * t)
    return model - v


def _data():
    t = jnp.linspace(0.0, 3.0, 40)
    return t, 1.5 * jnp.exp(-0.7 * t) - 0.4 * jnp.sin(0.7 * t)


def test_the_jvp_is_jaxs_own():
    args = _data()
    y = {"a": jnp.array([1.0, 0.2]), "k": jnp.array(0.5)}
    t = {"a": jnp.array([0.3, -1.1]), "k": jnp.array(0.7)}
    plain = lambda y: _curve(y, args)  # noqa: E731
    r0, dr0 = jax.jvp(plain, (y,), (t,))
    r1, dr1 = jax.jvp(LS.dense_jacobian(plain), (y,), (t,))
    np.testing.assert_allclose(r1, r0, rtol=1e-6)
    np.testing.assert_allclose(dr1, dr0, rtol=1e-5, atol=1e-6)
    # the linearised map and its transpose (what optimistix uses) are J and Jᵀ
    J = np.asarray(jax.jacfwd(lambda x: plain({"a": x[:2], "k": x[2]}))(jnp.array([1.0, 0.2, 0.5])))
    _, lin = jax.linearize(LS.dense_jacobian(plain), y)
    ct = jnp.arange(40.0) / 40
    (back,) = jax.linear_transpose(lin, y)(ct)
    np.testing.assert_allclose(np.r_[back["a"], back["k"]], J.T @ np.asarray(ct), rtol=1e-5)


def test_a_linear_problem_is_solved_as_numpy_solves_it():
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(30, 4)), rng.normal(size=30)
    sol = LS.solve(lambda x, a: a[0] @ x - a[1], jnp.zeros(4), (jnp.asarray(A), jnp.asarray(b)), 20)
    np.testing.assert_allclose(sol.value, np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-4)


def test_a_nonlinear_fit_follows_optimistix_step_for_step():
    args = _data()
    y0 = {"a": jnp.array([1.0, 0.0]), "k": jnp.array(0.3)}
    for steps in (1, 3, 30):
        ours = LS.solve(_curve, y0, args, steps).value
        lm = optx.LevenbergMarquardt(rtol=0.0, atol=0.0)
        theirs = optx.least_squares(_curve, lm, y0, args, max_steps=steps, throw=False).value
        for k in ("a", "k"):
            np.testing.assert_allclose(ours[k], theirs[k], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(ours["a"], [1.5, -0.4], atol=1e-4)
    np.testing.assert_allclose(ours["k"], 0.7, atol=1e-4)


def test_it_runs_batched():
    args = _data()
    starts = {"a": jnp.array([[1.0, 0.0], [2.0, 0.5]]), "k": jnp.array([0.3, 1.0])}
    one = lambda y: LS.solve(_curve, y, args, 30).value  # noqa: E731
    batched = jax.jit(jax.vmap(one))(starts)
    for i in range(2):
        alone = one({"a": starts["a"][i], "k": starts["k"][i]})
        np.testing.assert_allclose(batched["k"][i], alone["k"], rtol=1e-5)
