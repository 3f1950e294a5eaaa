"""Steady states of the frequency-locked (n, m, rho) orbits, eqs. (37)-(51), and their phase cosines.

Independent of the actuation model and of the phase branch: :mod:`wedgejax.orbits` builds the
orbits from these, and :mod:`wedgejax.amplitude_curve` eliminates the phases to give A(rho).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .params import STANDARD_GRAVITY, as_array


class Steady(NamedTuple):
    """Steady state of an (n, m, rho) orbit, eqs. (44)-(51) (independent of the actuation model)."""

    vr: Array  # radial velocity after the right impact (50)
    vn_right: Array  # (48)
    vn_left: Array  # (49)
    r: Array  # (51)
    dt_right: Array  # right to left, (44)
    dt_left: Array  # left to right, (37) - (44)


def steady_state(n: int, m: int, rho, theta, omega, g=STANDARD_GRAVITY) -> Steady:
    """Return the steady state (44)-(51) of the (n, m, rho) orbit.

    Frequency locking: ``dt_r + dt_l = 2 pi n / omega`` (37) and ``dt_r = (2m - 1) rho pi / omega`` (44).
    """
    rho, theta, omega, g = map(as_array, (rho, theta, omega, g))
    a2 = jnp.tan(theta) ** 2
    q = (2 * m - 1) * rho / (2 * n)
    scale = n * jnp.pi * g / omega
    vn_r = scale * ((a2 - 1.0) * q + 1.0) / a2  # (48)
    vn_l = scale * ((1.0 - a2) * q + a2) / a2  # (49)
    vr = -jnp.pi * g / omega * (n - (2 * m - 1) * rho)  # (50)
    r = g * (1.0 + a2) / (4.0 * a2) * (jnp.pi / omega) ** 2 * (2 * m - 1) * rho * (2 * n - (2 * m - 1) * rho)  # (51)
    dt_r = (2 * m - 1) * rho * jnp.pi / omega
    dt_l = (2 * n - (2 * m - 1) * rho) * jnp.pi / omega
    return Steady(vr, vn_r, vn_l, r, dt_r, dt_l)


def square_steady_state(n: int, m: int, omega, g=STANDARD_GRAVITY) -> Steady:
    """Return the (n, m) orbit of the square wedge, eqs. (39)-(42) (Table I)."""
    omega, g = as_array(omega), as_array(g)
    vn = n * jnp.pi * g / omega  # (40)
    vr = -(n - 2 * m + 1) * jnp.pi * g / omega  # (41)
    r = g / 2.0 * (jnp.pi / omega) ** 2 * (2 * m - 1) * (2 * n - 2 * m + 1)  # (42)
    return Steady(vr, vn, vn, r, (2 * m - 1) * jnp.pi / omega, (2 * n - 2 * m + 1) * jnp.pi / omega)


def _phase_arguments(kind: str, st: Steady, theta, e, amplitude, omega):
    """Return the cosines ``(c_r, c_l)`` of the steady impact phases, (24) / (53): ``cos phi = c``."""
    if kind == "rotational":
        k = jnp.tan(theta) / ((1.0 + e) * st.r * amplitude * omega)
    else:
        k = jnp.sin(theta) / ((1.0 + e) * amplitude * omega)
    return k * (st.vn_right - e * st.vn_left), k * (st.vn_left - e * st.vn_right)


__all__ = ["Steady", "steady_state", "square_steady_state"]
