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

Multipliers themselves come from the polynomial's roots (closed forms up to quartics, written
out over the batch's scalar entries for speed under ``vmap``; Aberth-Ehrlich iteration for higher
degrees), reported as complex numbers.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .compiled import compiled
from .models import iterate
from .orbits import Orbit
from .polynomial import (  # noqa: F401  (re-exported: the polynomial numerics used to live here)
    PARABOLIC_TOLERANCE,
    _computed_once,
    _deflate_unit,
    _reciprocal_marginal,
    characteristic_polynomial,
    differentiable_roots,
    polynomial_roots,
    reciprocal_margin,
    schur_cohn,
)
from .precision import decision_band


class Stability(enum.IntEnum):
    """Stability class of a periodic orbit."""

    STABLE = 0  # exponentially stable: every multiplier strictly inside the unit circle
    MARGINAL = 1  # conservative map, every multiplier on the unit circle
    UNSTABLE = 2
    NONE = 3  # no orbit
    UNDECIDED = 4  # float32 only: the margin to |lambda| = 1 is below what float32 can resolve

    @property
    def label(self) -> str:
        return self.name.lower()


#: The class names, indexed by :class:`Stability` code (``STABILITY_LABELS[code]``).
STABILITY_LABELS = tuple(s.label for s in Stability)
LABELS = STABILITY_LABELS  # the name older scripts use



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
    d = params.active_coordinates
    x0 = orbit.state.vector()

    def f(y):
        x = jnp.concatenate([y, x0[d:]])
        nxt, _ = iterate(params.state_from_vector(x), params, k)
        return nxt.vector()[:d]

    return f


@compiled()
def jacobian(orbit: Orbit) -> Array:
    """Return the Jacobian of the orbit's ``k``-impact return map at the orbit, by ``jax.jacfwd``."""
    x0 = orbit.state.vector()[: orbit.params.active_coordinates]
    return jax.jacfwd(return_map(orbit))(x0)


@compiled()
def classify_jacobian(jac: Array, exists: Array, conservative: Array, unit_multiplier: Array) -> Multipliers:
    """Return multipliers, spectral radius and stability class for a Jacobian of shape ``(d, d)``.

    ``exists`` masks non-existent orbits *before* anything is decided: their class is NONE and
    their numbers NaN, whatever the Jacobian holds. ``conservative`` and ``unit_multiplier`` say
    whether the map conserves phase volume and whether one multiplier is exactly 1.
    """
    d = jac.shape[-1]
    jac = jnp.where(exists[..., None, None], jac, jnp.eye(d, dtype=jac.dtype) * 0.5)
    poly = _computed_once(characteristic_polynomial(jac))  # used by every test below
    jury = schur_cohn(poly)
    roots = differentiable_roots(poly)
    # The class is discrete: no derivative flows through the tests (their square roots would turn
    # a selected-away branch into NaN gradients).
    fixed = jax.lax.stop_gradient(poly)
    stable = jnp.all(jnp.abs(jax.lax.stop_gradient(jury)) < 1.0, axis=-1) & jnp.all(jnp.isfinite(jury), axis=-1)

    if d in (3, 5):
        rest = _deflate_unit(poly)
        rest_roots = differentiable_roots(rest)
        one = jnp.ones(rest_roots.shape[:-1] + (1,), rest_roots.dtype)
        unit_roots = jnp.concatenate([one, rest_roots], axis=-1)
        roots = jnp.where(unit_multiplier[..., None], unit_roots, roots)
        marginal_unit = _reciprocal_marginal(_deflate_unit(fixed))
    else:
        marginal_unit = jnp.zeros_like(stable)
    marginal_plain = _reciprocal_marginal(fixed)
    marginal = jnp.where(unit_multiplier, marginal_unit, marginal_plain)

    cls = jnp.where(
        conservative,
        jnp.where(marginal, Stability.MARGINAL, Stability.UNSTABLE),
        jnp.where(stable, Stability.STABLE, Stability.UNSTABLE),
    ).astype(jnp.int32)
    band = decision_band(fixed.dtype)
    if band > 0.0:  # float32: say so where the margin is below what the precision resolves
        jury_margin = jnp.min(jnp.abs(1.0 - jnp.abs(jax.lax.stop_gradient(jury))), axis=-1)
        rest = _deflate_unit(fixed) if d in (3, 5) else fixed
        z_margin = jnp.where(unit_multiplier, reciprocal_margin(rest), reciprocal_margin(fixed)) if d in (3, 5) \
            else reciprocal_margin(fixed)
        undecided = jnp.where(conservative, z_margin < band, jury_margin < band)
        cls = jnp.where(undecided, jnp.int32(Stability.UNDECIDED), cls)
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


@compiled()
def orbit_stability(orbit: Orbit) -> Multipliers:
    """Return the multipliers and stability of a periodic orbit (NONE where it does not exist).

    The Jacobian is that of the ``k``-impact return map by ``jax.jacfwd``, with the drive offsets
    and edge laws of ``orbit.params`` held fixed.
    """
    jac = jacobian(orbit)
    conservative, unit = orbit.params.conservative()
    exists = orbit.exists & jnp.all(jnp.isfinite(jac))
    return classify_jacobian(jac, exists, conservative, unit)


# The Jacobian classifier was called ``analyse``, which also names :func:`wedgejax.family.analyse`
# (an orbit family at a parameter point); the old name stays importable for existing scripts.
analyse = classify_jacobian
