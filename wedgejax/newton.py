"""Newton's method for periodic orbits, differentiable through its solution.

The solve runs a fixed budget of Newton steps inside ``jax.lax.custom_root``, so derivatives of
the root with respect to parameters come from the implicit function theorem (one linear solve
with the Jacobian at the root), not from differentiating the iterations. Convergence is a result:
the returned flag says whether the residual reached the tolerance, and callers mask the root.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array


class NewtonResult(NamedTuple):
    """Root ``x``, whether Newton converged, and the final scaled residual norm."""

    x: Array
    converged: Array
    residual: Array


def newton(residual: Callable[[Array], Array], x0: Array, *, tol: float = 1e-11, max_steps: int = 40) -> NewtonResult:
    """Solve ``residual(x) = 0`` from ``x0`` (shape ``(d,)``) by Newton's method.

    ``residual`` may close over traced parameters: ``jax.grad``/``jax.jacfwd`` of the returned
    root with respect to them use the implicit function theorem. Convergence means a relative
    residual ``|F(x)| <= tol (1 + |x|)`` with every entry finite; otherwise ``converged`` is False
    (and the caller should treat ``x`` as no orbit). Safe under ``vmap``: nothing raises.
    """
    x0 = jnp.asarray(x0)

    def scaled_norm(f, x):
        return jnp.max(jnp.abs(f)) / (1.0 + jnp.max(jnp.abs(x)))

    def solve(f, x_init):
        def body(carry):
            x, _, k = carry
            fx = f(x)
            jac = jax.jacfwd(f)(x)
            dx = jnp.linalg.solve(jac, fx)
            # A NaN step (singular Jacobian, inadmissible flight) leaves x as it is; the final
            # residual test then reports non-convergence.
            ok = jnp.all(jnp.isfinite(dx))
            x_new = jnp.where(ok, x - dx, x)
            err = jnp.where(ok, scaled_norm(f(x_new), x_new), jnp.inf)
            return x_new, err, k + 1

        def cond(carry):
            _, err, k = carry
            return (k < max_steps) & (err > tol) & jnp.isfinite(err)

        err0 = scaled_norm(f(x_init), x_init)
        err0 = jnp.where(jnp.isfinite(err0), err0, jnp.inf)
        x, _, _ = jax.lax.while_loop(cond, body, (x_init, jnp.where(err0 == jnp.inf, 1.0, err0), 0))
        return x

    def tangent_solve(g, y):
        return jnp.linalg.solve(jax.jacfwd(g)(y), y)

    x = jax.lax.custom_root(residual, x0, solve, tangent_solve)
    xs = jax.lax.stop_gradient(x)
    res = scaled_norm(residual(xs), xs)
    converged = jnp.isfinite(res) & (res <= tol) & jnp.all(jnp.isfinite(xs))
    return NewtonResult(x, converged, res)


def wrap_angle(x: Array) -> Array:
    """Return ``x`` wrapped into ``(-pi, pi]`` (smooth away from odd multiples of pi)."""
    return jnp.arctan2(jnp.sin(x), jnp.cos(x))
