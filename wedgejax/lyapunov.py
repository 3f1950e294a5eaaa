"""Largest Lyapunov exponent of the impact maps, by tangent propagation along simulated orbits.

Along a simulated sequence of impacts, a tangent vector is pushed forward by the map's derivative
(``jax.jvp`` of one impact, the Jacobians (65)-(67) of Appendix II without forming them) and
renormalised after every impact; the mean of the logarithms of the growth factors is the largest
exponent, per impact. On a stable period-``k`` orbit it equals ``log(spectral radius) / k``, the
spectral radius being that of the ``k``-impact return map (:func:`wedgejax.multipliers.orbit_stability`);
on a chaotic attractor it is positive.

:func:`lyapunov_map` runs this for every point of a parameter grid, started next to the (n, m)
orbit of a model (:func:`wedgejax.family.orbit_of`), in one ``vmap``.
:func:`~wedgejax.simulate.perturbation_decay` (the paper's Fig. 11 method) is re-exported here: it
measures the same rate by finite perturbations instead of tangents.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .params import STANDARD_GRAVITY, TWO_PI
from .reasons import Reason
from .simulate import _broadcast, _wrap_phase, perturbation_decay, step_with_reason


class Lyapunov(NamedTuple):
    """Largest Lyapunov exponent and what the trajectory did.

    ``exponent``: per impact (NaN where the trajectory stopped); ``reason``: Reason code of the first
    inadmissible flight (``OK`` where all impacts happened); ``state``: the final state.
    """

    exponent: Array
    reason: Array
    state: object


def _active_mask(state, params, dtype):
    total = len(state)
    d = params.active_coordinates
    return jnp.asarray([1.0] * d + [0.0] * (total - d), dtype)


@functools.partial(jax.jit, static_argnames=("impacts", "transient"))
def lyapunov_exponent(state, params, impacts: int, transient: int = 0, edge=0, key=None) -> Lyapunov:
    """Return the largest Lyapunov exponent per impact of the map of ``params`` from ``state``.

    ``impacts`` impacts are simulated (as :func:`wedgejax.simulate.simulate`), the first
    ``transient`` of which only align the tangent vector and are left out of the average. The
    tangent lives on the active coordinates (the phase of an autonomous law is inert: its trivial
    multiplier 1 is not an exponent of the dynamics). Works elementwise on batched starts and
    parameters; ``key`` seeds the initial tangent direction (a fixed one by default).
    """
    state, shape = _broadcast(state, params)
    state = _wrap_phase(state, params)
    cls = type(state)
    dtype = state[0].dtype
    mask = _active_mask(state, params, dtype)
    key = jax.random.PRNGKey(0) if key is None else key
    v0 = jax.random.normal(key, (len(state),), dtype) * mask
    v0 = jnp.broadcast_to(v0 / jnp.linalg.norm(v0), shape + (len(state),))

    def body(carry, j):
        x, v, total, reason, ed = carry

        def f(y):
            nxt, dt, code = step_with_reason(cls.from_vector(y), params, ed)
            return nxt.vector(), code

        xn, dv, code = jax.jvp(f, (x,), (v,), has_aux=True)
        reason = jnp.where(reason != Reason.OK, reason, code)
        dv = dv * mask
        norm = jnp.linalg.norm(dv, axis=-1)
        total = total + jnp.where(j >= transient, jnp.log(norm), 0.0)
        v = dv / norm[..., None]
        for i in params.angle_coordinates:  # the phase into [0, 2 pi), as in simulate()
            xn = xn.at[..., i].set(jnp.mod(xn[..., i], TWO_PI))
        return (xn, v, total, reason, 1 - ed), None

    init = (state.vector(), v0, jnp.zeros(shape, dtype), jnp.zeros(shape, jnp.int32), jnp.asarray(edge, jnp.int32))
    (x, _, total, reason, _), _ = jax.lax.scan(body, init, jnp.arange(impacts))
    exponent = total / max(impacts - transient, 1)
    return Lyapunov(jnp.where(reason == Reason.OK, exponent, jnp.nan), reason, cls.from_vector(x))


class LyapunovMap(NamedTuple):
    """Lyapunov exponents over a parameter grid, beside what the multipliers say.

    All arrays have the grid's shape. ``exponent``: largest exponent per impact of the trajectory
    started ``perturb`` away from the orbit (NaN where the orbit does not exist or the trajectory
    stopped); ``reason``: Reason code of the orbit where it does not exist, else of the trajectory;
    ``orbit_exists``, ``stability`` (:class:`~wedgejax.multipliers.Stability` code) and
    ``spectral_radius`` of the orbit; ``period``: ``k``. ``log(spectral_radius) / k`` is the exponent
    predicted where the orbit is stable.
    """

    exponent: Array
    reason: Array
    orbit_exists: Array
    stability: Array
    spectral_radius: Array
    period: int


def lyapunov_map(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY,
                 impacts: int = 2000, transient: int = 500, perturb=1e-6, stability: bool = True) -> LyapunovMap:
    """Return :class:`LyapunovMap` for every point of broadcastable ``theta, e, amplitude`` arrays.

    At each point the (n, m) orbit of ``model`` (radians, metres as in :func:`wedgejax.family.analyse`)
    is built, its state moved by ``perturb`` along a fixed direction of the active coordinates, and
    :func:`lyapunov_exponent` run from there. Where the orbit is stable the trajectory stays on it
    and the exponent is ``log(rho)/k``; where it is unstable the exponent is that of whatever the
    trajectory settles on (another orbit, a chaotic set), or NaN if the ball stops bouncing. With
    ``stability=False`` the multipliers are not computed (``stability`` is -1 and ``spectral_radius``
    NaN everywhere), which compiles faster.
    """
    out = _lyapunov_grid(model, n, m, theta, e, amplitude, omega, g, impacts, transient, perturb, stability)
    return LyapunovMap(*out, period=1 if n == 2 * m - 1 else 2)


@functools.partial(jax.jit, static_argnames=("model", "n", "m", "impacts", "transient", "stability"))
def _lyapunov_grid(model, n, m, theta, e, amplitude, omega, g, impacts, transient, perturb, stability):
    from .family import analyse, orbit_of

    theta, e, amplitude, omega, g = jnp.broadcast_arrays(*(jnp.asarray(x, jnp.result_type(float))
                                                           for x in (theta, e, amplitude, omega, g)))
    shape = theta.shape

    def one(th, ee, a, w, gg):
        if stability:
            an = analyse(model, n, m, th, ee, a, w, gg)
            orbit, exists, code, cls, radius = an.orbit, an.exists, an.reason, an.stability, an.spectral_radius
        else:
            orbit = orbit_of(model, n, m, th, ee, a, w, gg)
            exists, code, cls, radius = orbit.exists, orbit.reason, jnp.int32(-1), jnp.nan
        x0 = orbit.state.vector()
        d = orbit.params.active_coordinates
        direction = jnp.asarray([1.0, -0.5, 0.25, 0.75][:d] + [0.0] * (x0.shape[-1] - d), x0.dtype)
        start = orbit.params.state_from_vector(x0 + perturb * direction / jnp.linalg.norm(direction))
        lyap = lyapunov_exponent(start, orbit.params, impacts, transient)
        reason = jnp.where(exists, lyap.reason, code)
        exponent = jnp.where(exists, lyap.exponent, jnp.nan)
        return exponent, reason, exists, cls, jnp.asarray(radius, exponent.dtype)

    flat = [x.reshape(-1) for x in (theta, e, amplitude, omega, g)]
    out = jax.vmap(one)(*flat)
    return tuple(x.reshape(shape) for x in out)


__all__ = ["Lyapunov", "lyapunov_exponent", "LyapunovMap", "lyapunov_map", "perturbation_decay"]
