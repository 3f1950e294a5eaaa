"""One entry point for every orbit family: build the orbit of a named family and analyse it.

``orbit_of(model, n, m, theta, e, amplitude, omega, g)`` looks the family up in
:mod:`wedgejax.registry` and builds its orbit (closed forms of :mod:`wedgejax.orbits`, or Newton for
the exact model); :func:`analyse` adds the multipliers and the stability class. Both are pure and
traceable in ``theta, e, amplitude, omega, g`` (radians, metres, seconds; ``model, n, m`` are
static), so sweeps ``vmap`` them and boundary finders differentiate them.

Families (the ``--model`` names of the command line; :func:`wedgejax.registry.names`):

* ``rotational``: small-amplitude rotational wedge (Section V), amplitude in radians;
* ``linear``: sinusoidal actuation along the edges' normals (Section IV), amplitude in metres;
* ``square``: the cartoon square wedge of Fig. 5, i.e. ``linear`` at theta = 45 deg (theta unused);
* ``exact``: the rotational wedge without the small-angle assumption (:mod:`wedgejax.exact`);
* ``ball``: Holmes' bouncing ball (theta unused, amplitude in metres), period ``n`` drive periods.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from . import registry
from .compiled import compiled
from .multipliers import Multipliers, orbit_stability
from .orbits import Orbit
from .params import STANDARD_GRAVITY, TWO_PI, strongly_typed
from .precision import warn_if_single
from .reasons import Reason

#: The built-in family names (the registry may hold more: :func:`wedgejax.registry.names`).
MODELS = tuple(registry.BUILTIN)


def amplitude_units() -> dict[str, str]:
    """Return ``{family name: package amplitude unit}`` for every registered family."""
    return {name: registry.get(name).amplitude_unit for name in registry.names()}


@compiled("model", "n", "m")
def orbit_of(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY) -> Orbit:
    """Return the (n, m) orbit of the family ``model`` (see the module docstring for the names)."""
    warn_if_single()
    return registry.get(model).orbit(n, m, theta, e, amplitude, omega, g)


class Analysis(NamedTuple):
    """Everything known about one orbit at one parameter point (all arrays, vmappable).

    ``exists``: bool, the orbit exists (``reason == OK``); ``reason``: :class:`~wedgejax.reasons.Reason`
    code, why not; ``stability``: :class:`~wedgejax.multipliers.Stability` code (stable, marginal,
    unstable, none); ``spectral_radius``: largest multiplier modulus (NaN without an orbit);
    ``multipliers``: complex, shape ``(..., d)`` for the ``d`` active coordinates; ``state``: the
    post-impact state at a right-edge impact (for the wedges ``V_r, |V_n|`` [m/s, scaled by (1)],
    ``R`` [m], ``phase`` [rad]); ``flight_times``: ``(..., k)`` [s], right to left first; ``orbit``:
    the :class:`~wedgejax.orbits.Orbit` (with the map's parameters); ``stability_detail``: the
    :class:`~wedgejax.multipliers.Multipliers` (Schur-Cohn coefficients, characteristic polynomial).
    """

    exists: Array
    reason: Array
    stability: Array
    spectral_radius: Array
    multipliers: Array
    state: object
    flight_times: Array
    orbit: Orbit
    stability_detail: Multipliers


def analyse(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY) -> Analysis:
    """Return the (n, m) orbit of the family ``model`` with its multipliers and stability class.

    ``theta`` [rad], ``e`` [1], ``amplitude`` [rad for rotational/exact, m for linear/square/ball],
    ``omega`` [rad/s], ``g`` [m/s^2]; ``model, n, m`` static. See :class:`Analysis` for the fields.
    Jitted inside (one compiled program per family and argument shape): a direct call, and
    ``jax.grad`` of one, run compiled rather than operation by operation; under ``jax.jit``,
    ``jax.vmap`` and ``jax.grad`` it is traced into the caller's program as before.
    """
    if not isinstance(model, str):  # not a hashable name: traced as it is
        return _analyse(model, n, m, theta, e, amplitude, omega, g)
    warn_if_single()
    # Python numbers as arrays: a float and a float64 array of one value share one compiled program.
    return _analyse_jitted(model, n, m, *strongly_typed((theta, e, amplitude, omega, g)))


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _analyse_jitted(model, n, m, theta, e, amplitude, omega, g) -> Analysis:
    return _analyse(model, n, m, theta, e, amplitude, omega, g)


def _analyse(model, n, m, theta, e, amplitude, omega, g) -> Analysis:
    orbit = orbit_of(model, n, m, theta, e, amplitude, omega, g)
    mult = orbit_stability(orbit)
    reason = jnp.where(
        orbit.exists & ~jnp.isfinite(mult.spectral_radius), jnp.int32(Reason.NOT_FINITE), orbit.reason
    )
    exists = reason == Reason.OK
    return Analysis(exists, reason, mult.stability, mult.spectral_radius, mult.multipliers, orbit.state,
                    orbit.flight_times, orbit, mult)
