"""Return-map Jacobians, their multipliers and the stability class of a periodic orbit.

The Jacobian of the ``k``-impact return map is ``jax.jacfwd`` of the map itself at the orbit, on
the coordinates the map depends on: ``(V_r, V_n, R)`` for autonomous edge laws (the paper's 3-D
map), ``(V_r, V_n, R, phase)`` for driven edges (the paper's (65)), ``(v, phase)`` for the ball.

Stability is decided from the characteristic polynomial, without an eigen-solver, so that it runs
on any device:

* dissipative maps: the Schur-Cohn (Jury) test, all roots strictly inside the unit circle;
* conservative maps (``e = 1``, or the elastic-compensation law): one multiplier is exactly 1 where
  energy is conserved or the orbits form a one-parameter family, and the rest come in reciprocal
  pairs. The factor ``(lambda - 1)`` is divided out exactly and the reciprocal rest is tested with
  ``z = lambda + 1/lambda``: all multipliers lie on the unit circle (marginal) iff every ``z`` is
  real and in ``(-2, 2)``. No tolerance on ``|lambda| = 1`` is involved. The parabolic case
  ``|z| = 2`` (the square wedge, Proposition 1) is unstable: the dynamics there are linear and
  perturbations grow linearly.

Multipliers themselves come from the polynomial's roots (closed form for quadratics,
Aberth-Ehrlich iteration otherwise), reported as complex numbers.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .models import BallState, iterate, step_function
from .orbits import Orbit, active_coordinates
from .params import BouncingBall, ElasticCompensation, NormalWedge, RotationalWedge, Sinusoid, State


class Stability(enum.IntEnum):
    """Stability class of a periodic orbit."""

    STABLE = 0  # exponentially stable: every multiplier strictly inside the unit circle
    MARGINAL = 1  # conservative map, every multiplier on the unit circle
    UNSTABLE = 2
    NONE = 3  # no orbit

    @property
    def label(self) -> str:
        return self.name.lower()


LABELS = tuple(s.label for s in Stability)

# A conservative pair with |z| = |lambda + 1/lambda| within this relative distance of 2 is parabolic
# (a double multiplier -1 or +1): at 45 degrees, tan(pi/4) rounds to 1 - 1.1e-16.
PARABOLIC_TOLERANCE = 1e-12


class Multipliers(NamedTuple):
    """Floquet multipliers of a periodic orbit and its stability.

    ``multipliers``: complex, shape ``(..., d)``; ``spectral_radius``: largest modulus;
    ``stability``: :class:`Stability` code; ``jury``: Schur-Cohn reflection coefficients of the
    characteristic polynomial (stable iff all have modulus < 1), shape ``(..., d)``;
    ``polynomial``: monic characteristic polynomial, highest power first, shape ``(..., d + 1)``.
    """

    multipliers: Array
    spectral_radius: Array
    stability: Array
    jury: Array
    polynomial: Array


def return_map(orbit: Orbit):
    """Return ``f(x) -> P^k(x)`` on the active coordinates, with the rest of the state held at the orbit."""
    params = orbit.params
    k = orbit.period
    if isinstance(params, BouncingBall):
        def f(x):
            s, _ = iterate_ball(BallState.from_vector(x), params, k)
            return s.vector()
        return f
    d = active_coordinates(params)
    x0 = orbit.state.vector()

    def f(y):
        x = jnp.concatenate([y, x0[d:]])
        nxt, _ = iterate(State.from_vector(x), params, k)
        return nxt.vector()[:d]

    return f


def iterate_ball(state: BallState, params: BouncingBall, k: int):
    step = step_function(params)
    times = []
    for _ in range(k):
        state, t = step(state, params)
        times.append(t)
    return state, jnp.stack(times, -1)


def jacobian(orbit: Orbit) -> Array:
    """Return the Jacobian of the orbit's ``k``-impact return map at the orbit, by ``jax.jacfwd``."""
    f = return_map(orbit)
    if isinstance(orbit.params, BouncingBall):
        x0 = orbit.state.vector()
    else:
        x0 = orbit.state.vector()[: active_coordinates(orbit.params)]
    return jax.jacfwd(f)(x0)


def characteristic_polynomial(jac: Array) -> Array:
    """Return the monic characteristic polynomial ``det(lambda I - J)``, highest power first.

    Faddeev-LeVerrier recursion written out for small ``d``; shape ``(..., d + 1)``.
    """
    d = jac.shape[-1]
    coeffs = [jnp.ones(jac.shape[:-2], jac.dtype)]
    eye = jnp.eye(d, dtype=jac.dtype)
    mk = jnp.zeros_like(jac)
    for k in range(1, d + 1):
        mk = jac @ mk + coeffs[-1][..., None, None] * eye
        coeffs.append(-jnp.trace(jac @ mk, axis1=-2, axis2=-1) / k)
    return jnp.stack(coeffs, axis=-1)


def schur_cohn(poly: Array) -> Array:
    """Return the Schur-Cohn reflection coefficients of a real polynomial (highest power first).

    All roots lie strictly inside the unit circle iff every coefficient has modulus < 1 (the Jury
    stability criterion in its recursive form). Shape ``(..., d)``.
    """
    p = poly[..., ::-1]  # lowest power first: p[0] + p[1] z + ... + p[d] z^d
    refl = []
    d = p.shape[-1] - 1
    for _ in range(d):
        lead, const = p[..., -1], p[..., 0]
        k = const / lead
        refl.append(k)
        # p_{j-1}(z) = (p(z) - k p*(z)) / z, with p*(z) = z^j p(1/z); then normalise.
        q = (p - k[..., None] * p[..., ::-1])[..., 1:]
        p = q
    return jnp.stack(refl, axis=-1)


def polynomial_roots(poly: Array, iterations: int = 80) -> Array:
    """Return the complex roots of a monic real polynomial (highest power first), shape ``(..., d)``.

    Quadratics in closed form; higher degrees by the Aberth-Ehrlich simultaneous iteration, which
    uses only arithmetic (no eigen-solver) and runs on any device.
    """
    d = poly.shape[-1] - 1
    cdtype = jnp.result_type(poly.dtype, jnp.complex64)
    c = poly.astype(cdtype)
    if d == 1:
        return -c[..., 1:2]
    if d == 2:
        b, cc = c[..., 1], c[..., 2]
        sq = jnp.sqrt(b * b - 4.0 * cc)
        # Avoid cancellation: the larger root first, the other from the product of the roots.
        s = jnp.where(jnp.real(jnp.conj(b) * sq) >= 0, sq, -sq)
        r1 = -(b + s) / 2.0
        r2 = jnp.where(r1 == 0, 0.0, cc / jnp.where(r1 == 0, 1.0, r1))
        return jnp.stack([r1, r2], axis=-1)
    radius = jnp.maximum(jnp.abs(c[..., -1]) ** (1.0 / d), 1e-3)
    angles = 2.0 * jnp.pi * jnp.arange(d) / d + 0.4
    z = radius[..., None] * jnp.exp(1j * angles).astype(cdtype)

    def horner(z):
        val = jnp.ones_like(z)
        der = jnp.zeros_like(z)
        for i in range(1, d + 1):
            der = der * z + val
            val = val * z + c[..., i : i + 1]
        return val, der

    def body(_, z):
        val, der = horner(z)
        ratio = val / jnp.where(der == 0, 1.0, der)
        diff = z[..., :, None] - z[..., None, :]
        eye = jnp.eye(d, dtype=bool)
        inv = jnp.where(eye, 0.0, 1.0 / jnp.where(eye, 1.0, diff))
        s = jnp.sum(inv, axis=-1)
        w = ratio / (1.0 - ratio * s)
        return jnp.where(jnp.isfinite(w), z - w, z)

    return jax.lax.fori_loop(0, iterations, body, z)


def _is_conservative(params):
    """Return ``(conservative, unit_multiplier)``: traced booleans for the map's structure.

    Other models declare it with a method ``conservative() -> (conservative, unit_multiplier)``.
    """
    if hasattr(params, "conservative"):
        return params.conservative()
    if isinstance(params, NormalWedge):
        if isinstance(params.law, ElasticCompensation):
            true = jnp.ones_like(params.e, dtype=bool)
            return true, true
        elastic = params.e == 1.0
        unit = elastic if not isinstance(params.law, Sinusoid) else jnp.zeros_like(elastic)
        return elastic, unit
    if isinstance(params, (RotationalWedge, BouncingBall)):
        elastic = params.e == 1.0
        return elastic, jnp.zeros_like(elastic)
    raise TypeError(f"unknown parameters {type(params).__name__}")


def _reciprocal_marginal(poly: Array) -> Array:
    """Return True where a reciprocal polynomial of degree 2 or 4 has all roots on the unit circle."""
    d = poly.shape[-1] - 1
    lim = 2.0 * (1.0 - PARABOLIC_TOLERANCE)
    if d == 2:
        return jnp.abs(poly[..., 1]) < lim
    if d == 4:
        # lambda^4 + a lambda^3 + b lambda^2 + a lambda + 1 = lambda^2 (z^2 + a z + b - 2).
        a, b = poly[..., 1], poly[..., 2]
        disc = a * a - 4.0 * (b - 2.0)
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        z1, z2 = (-a + sq) / 2.0, (-a - sq) / 2.0
        return (disc > 0.0) & (jnp.abs(z1) < lim) & (jnp.abs(z2) < lim)
    return jnp.zeros(poly.shape[:-1], dtype=bool)


def _deflate_unit(poly: Array) -> Array:
    """Divide a monic polynomial by ``(lambda - 1)`` (synthetic division), dropping the remainder."""
    out = [poly[..., 0]]
    for i in range(1, poly.shape[-1] - 1):
        out.append(poly[..., i] + out[-1])
    return jnp.stack(out, axis=-1)


def analyse(jac: Array, exists: Array, conservative: Array, unit_multiplier: Array) -> Multipliers:
    """Return multipliers, spectral radius and stability class for a Jacobian of shape ``(d, d)``.

    ``exists`` masks non-existent orbits *before* anything is decided: their class is NONE and
    their numbers NaN, whatever the Jacobian holds. ``conservative`` and ``unit_multiplier`` say
    whether the map conserves phase volume and whether one multiplier is exactly 1.
    """
    d = jac.shape[-1]
    jac = jnp.where(exists[..., None, None], jac, jnp.eye(d, dtype=jac.dtype) * 0.5)
    poly = characteristic_polynomial(jac)
    jury = schur_cohn(poly)
    roots = polynomial_roots(poly)
    stable = jnp.all(jnp.abs(jury) < 1.0, axis=-1) & jnp.all(jnp.isfinite(jury), axis=-1)

    if d in (3, 5):
        rest = _deflate_unit(poly)
        rest_roots = polynomial_roots(rest)
        one = jnp.ones(rest_roots.shape[:-1] + (1,), rest_roots.dtype)
        unit_roots = jnp.concatenate([one, rest_roots], axis=-1)
        roots = jnp.where(unit_multiplier[..., None], unit_roots, roots)
        marginal_unit = _reciprocal_marginal(rest)
    else:
        marginal_unit = jnp.zeros_like(stable)
    marginal_plain = _reciprocal_marginal(poly)
    marginal = jnp.where(unit_multiplier, marginal_unit, marginal_plain)

    cls = jnp.where(
        conservative,
        jnp.where(marginal, Stability.MARGINAL, Stability.UNSTABLE),
        jnp.where(stable, Stability.STABLE, Stability.UNSTABLE),
    ).astype(jnp.int32)
    cls = jnp.where(exists, cls, jnp.int32(Stability.NONE))
    radius = jnp.max(jnp.abs(roots), axis=-1)
    nan = jnp.nan
    return Multipliers(
        jnp.where(exists[..., None], roots, nan),
        jnp.where(exists, radius, nan),
        cls,
        jnp.where(exists[..., None], jury, nan),
        jnp.where(exists[..., None], poly, nan),
    )


def orbit_stability(orbit: Orbit) -> Multipliers:
    """Return the multipliers and stability of a periodic orbit (NONE where it does not exist).

    The Jacobian is that of the ``k``-impact return map by ``jax.jacfwd``, with the drive offsets
    and edge laws of ``orbit.params`` held fixed.
    """
    jac = jacobian(orbit)
    conservative, unit = _is_conservative(orbit.params)
    exists = orbit.exists & jnp.all(jnp.isfinite(jac))
    return analyse(jac, exists, conservative, unit)
