"""Parameter and state pytrees, and validation of user input.

Every physical quantity is an array leaf, so that ``jit``, ``vmap`` and ``grad`` trace
through it and a new value never triggers a recompilation. Angles are in radians here;
the command line speaks degrees and converts at the boundary (``cli.py``).

Units: lengths in metres, times in seconds, ``g`` in m/s^2, ``omega`` in rad/s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

STANDARD_GRAVITY = 9.81


class State(NamedTuple):
    """Post-impact state of the ball, in the paper's scaled variables (Section II).

    ``vr = v_r / cos(theta)``, ``vn = v_n / sin(theta)`` (normal velocity, positive away from
    the edge just hit), ``r = R = r / cos(theta)``, and ``phase`` the drive phase seen by the
    edge just hit: ``omega * t`` on the right edge and ``omega * t + pi`` on the left one.

    The wedge is symmetric about its bisector, so every impact is mirrored onto the right
    edge (the paper's ``|V_n|`` convention). With the "wiper" drive of both edges (same
    sense of rotation, eq. (64)), the left edge seen in the mirror moves like the right edge
    half a drive period later: mirroring adds ``pi`` to the phase.
    """

    vr: Array
    vn: Array
    r: Array
    phase: Array

    def vector(self) -> Array:
        """Return the state as one array of shape ``(..., 4)``."""
        return jnp.stack(jnp.broadcast_arrays(*self), axis=-1)

    @classmethod
    def from_vector(cls, x: Array) -> State:
        """Inverse of :meth:`vector`."""
        return cls(x[..., 0], x[..., 1], x[..., 2], x[..., 3])


# ----------------------------------------------------------------------------------------
# Edge-velocity laws of the normally actuated wedge (Sections II-IV). Each gives the edge
# velocity along its inward normal at an impact, in the paper's scaled units
# ``s_dot = s~_dot / sin(theta)`` (eq. (1)).
# ----------------------------------------------------------------------------------------


class FixedEdges(NamedTuple):
    """Edges at rest: ``s_dot = 0`` (Section III)."""

    autonomous = True


class ElasticCompensation(NamedTuple):
    """Edges that cancel the dissipation: ``s_dot = (1 - e)/(1 + e) |V_n^-|`` (Section III)."""

    autonomous = True


class ConstantKick(NamedTuple):
    """Constant edge velocities, ``right`` on the right edge and ``left`` on the left one.

    In the steady state of a period-two orbit the edges must move at the velocities (24);
    holding them constant gives the "actuated elastic wedge" of Proposition 2. Both are
    inward (pushing) velocities in scaled units, m/s.
    """

    right: Array
    left: Array
    autonomous = True


class Sinusoid(NamedTuple):
    """Both edges oscillate along their normals, ``s~(t) = amplitude sin(omega t)``.

    The two edges move in the same sense of rotation (the "wiper" convention of eq. (64)),
    so the inward velocity of the edge hit is ``amplitude omega cos(phase)`` with the mirrored
    phase of :class:`State`. ``amplitude`` is a length in metres.
    """

    amplitude: Array
    omega: Array
    autonomous = False


EdgeLaw = FixedEdges | ElasticCompensation | ConstantKick | Sinusoid


class NormalWedge(NamedTuple):
    """Wedge billiard whose edges move along their normals (eqs. (1)-(5)).

    ``theta``: edge angle from the vertical [rad]; ``e``: coefficient of restitution;
    ``g``: gravity [m/s^2]; ``law``: the edge-velocity law.
    """

    theta: Array
    e: Array
    g: Array
    law: EdgeLaw


class RotationalWedge(NamedTuple):
    """Small-amplitude rotational wedge of Section V / Appendix I (eqs. (59)-(64)).

    Each edge rotates about the vertex O by ``mu(t) = amplitude (sin(omega t) - sin(phi))``
    (eq. (64)), in the sense that pushes the ball, with the offset phase ``phi`` of that edge
    chosen so that ``mu = 0`` at its steady impact. ``phi_right`` and ``phi_left`` are those
    phases in the mirrored convention of :class:`State` (equal for period-one orbits).
    ``amplitude`` is an angle [rad].
    """

    theta: Array
    e: Array
    amplitude: Array
    omega: Array
    g: Array
    phi_right: Array
    phi_left: Array


class BouncingBall(NamedTuple):
    """Holmes' ball on a table vibrating as ``amplitude sin(omega t)`` (small amplitude).

    State ``(v, phase)``: the upward velocity after an impact and ``omega t`` at that impact.
    """

    e: Array
    amplitude: Array
    omega: Array
    g: Array


def as_array(x) -> Array:
    """Return ``x`` as a floating JAX array of the default float dtype."""
    return jnp.asarray(x, dtype=jnp.result_type(float))


# ----------------------------------------------------------------------------------------
# Validation of user input. These run on concrete Python values, outside of jit, and raise
# one ValueError that names the bad value.
# ----------------------------------------------------------------------------------------


def _values(x):
    try:
        import numpy as np

        arr = np.asarray(x, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"expected a number, got {x!r}") from None
    return arr


def check_theta_deg(theta_deg) -> None:
    """Raise ValueError unless every wedge angle lies in the open interval (0, 90) degrees."""
    for v in _values(theta_deg):
        if not (0.0 < v < 90.0) or math.isnan(v):
            raise ValueError(f"theta = {v:g} deg is outside (0, 90) degrees")


def check_restitution(e) -> None:
    """Raise ValueError unless every coefficient of restitution lies in [0, 1]."""
    for v in _values(e):
        if not (0.0 <= v <= 1.0) or math.isnan(v):
            raise ValueError(f"e = {v:g} is outside [0, 1]")


def check_amplitude(amplitude, name: str = "amplitude") -> None:
    """Raise ValueError if any amplitude is negative or not finite."""
    for v in _values(amplitude):
        if not (v >= 0.0) or not math.isfinite(v):
            raise ValueError(f"{name} = {v:g} must be a finite number >= 0")


def check_positive(x, name: str) -> None:
    """Raise ValueError unless every value of ``x`` is finite and > 0."""
    for v in _values(x):
        if not (v > 0.0) or not math.isfinite(v):
            raise ValueError(f"{name} = {v:g} must be a finite number > 0")


def check_orbit_indices(n: int, m: int) -> None:
    """Raise ValueError unless ``1 <= m <= n`` (the frequency-locking indices of (37)-(38))."""
    if int(n) != n or n < 1:
        raise ValueError(f"n = {n} must be an integer >= 1")
    if int(m) != m or m < 1:
        raise ValueError(f"m = {m} must be an integer >= 1")
    if m > n:
        raise ValueError(f"m = {m} > n = {n}: the orbits (37)-(38) need m <= n")
