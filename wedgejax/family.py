"""One entry point for every orbit family: build the orbit of a named model and analyse it.

``orbit_of(model, n, m, theta, e, amplitude, omega, g)`` dispatches to the closed forms of
:mod:`wedgejax.orbits`; :func:`analyse` adds the multipliers and the stability class. Both are pure
and traceable in ``theta, e, amplitude, omega, g`` (radians; ``model, n, m`` are static), so
sweeps ``vmap`` them and boundary finders differentiate them.

Models (the ``--model`` names of the command line):

* ``rotational``: small-amplitude rotational wedge (Section V), amplitude in radians;
* ``linear``: sinusoidal actuation along the edges' normals (Section IV), amplitude in metres;
* ``square``: the cartoon square wedge of Fig. 5, i.e. ``linear`` at theta = 45 deg (theta ignored);
* ``exact``: the rotational wedge without the small-angle assumption (:mod:`wedgejax.exact`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .multipliers import Multipliers, orbit_stability
from .orbits import Orbit, linear_orbit, rotational_orbit, square_orbit
from .params import STANDARD_GRAVITY, State
from .reasons import Reason

MODELS = ("rotational", "linear", "square", "exact")
AMPLITUDE_UNITS = {"rotational": "rad", "linear": "m", "square": "m", "exact": "rad"}


def orbit_of(model: str, n: int, m: int, theta, e, amplitude, omega=2.0 * jnp.pi, g=STANDARD_GRAVITY) -> Orbit:
    """Return the (n, m) orbit of ``model`` (see the module docstring for the names)."""
    if model == "rotational":
        return rotational_orbit(n, m, theta, e, amplitude, omega, g)
    if model == "linear":
        return linear_orbit(n, m, theta, e, amplitude, omega, g)
    if model == "square":
        return square_orbit(n, m, e, amplitude, omega, g, model="linear")
    if model == "exact":
        from .exact import exact_orbit  # issue 6: the rotational wedge without small-angle assumption

        return exact_orbit(n, m, theta, e, amplitude, omega, g)
    raise ValueError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")


class Analysis(NamedTuple):
    """Everything known about one orbit at one parameter point (all arrays, vmappable)."""

    exists: Array
    reason: Array  # Reason code
    stability: Array  # Stability code
    spectral_radius: Array
    multipliers: Array  # complex (..., d)
    state: State
    flight_times: Array  # (..., k) [s]
    orbit: Orbit
    stability_detail: Multipliers


def analyse(model: str, n: int, m: int, theta, e, amplitude, omega=2.0 * jnp.pi, g=STANDARD_GRAVITY) -> Analysis:
    """Return the orbit of ``model`` with its multipliers and stability class."""
    orbit = orbit_of(model, n, m, theta, e, amplitude, omega, g)
    mult = orbit_stability(orbit)
    reason = jnp.where(
        orbit.exists & ~jnp.isfinite(mult.spectral_radius), jnp.int32(Reason.NOT_FINITE), orbit.reason
    )
    exists = reason == Reason.OK
    return Analysis(exists, reason, mult.stability, mult.spectral_radius, mult.multipliers, orbit.state,
                    orbit.flight_times, orbit, mult)
