"""The impact-to-impact maps: each a pure function ``step(state, params, edge) -> (state, time)``.

* :func:`normal_step`: wedge with edges moving along their normals, eqs. (1)-(3), for any
  edge-velocity law of :mod:`wedgejax.params` (fixed edges, elastic compensation, constant kicks,
  a sinusoid). With the sinusoid at 45 degrees it is the square-wedge cartoon of Fig. 5.
* :func:`rotational_step`: small-amplitude rotational wedge, eqs. (59)-(64).
* :func:`ball_step`: Holmes' bouncing ball on a vibrating table, small-amplitude model.

``edge`` is the edge (0 right, 1 left) of the impact that produced ``state``; the next impact is on
the other edge. Inadmissible flights (the ball falls back on the edge it left, lands beyond the
vertex, or is not leaving the edge) give NaN states; :func:`step_reason` says which.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from .flight import fly
from .impact import edge_velocity, normal_impact, rotational_impact
from .params import BouncingBall, NormalWedge, RotationalWedge, Sinusoid, State
from .reasons import Reason, first_reason


class BallState(NamedTuple):
    """Post-impact state of the bouncing ball: upward velocity ``v`` [m/s] and phase ``omega t``."""

    v: Array
    phase: Array

    def vector(self) -> Array:
        return jnp.stack(jnp.broadcast_arrays(*self), axis=-1)

    @classmethod
    def from_vector(cls, x: Array) -> BallState:
        return cls(x[..., 0], x[..., 1])


def _drive_omega(params) -> Array | float:
    if isinstance(params, RotationalWedge):
        return params.omega
    if isinstance(params, NormalWedge) and isinstance(params.law, Sinusoid):
        return params.law.omega
    return 0.0  # autonomous laws: the phase coordinate is inert


def _step_parts(state: State, params, edge):
    """Return (next state before NaN-masking, flight time, reason code)."""
    alpha = jnp.tan(params.theta)
    fl = fly(state.vr, state.vn, state.r, alpha, params.g)
    omega = _drive_omega(params)
    phase = state.phase + omega * fl.time + jnp.pi  # mirrored onto the edge now hit
    hit = 1 - jnp.asarray(edge)
    if isinstance(params, NormalWedge):
        s_dot = edge_velocity(params.law, phase, hit, fl.vn_minus, params.e, params.theta)
        vr, vn = normal_impact(fl.vr_minus, fl.vn_minus, s_dot, params.e)
    elif isinstance(params, RotationalWedge):
        phi = jnp.where(hit == 0, params.phi_right, params.phi_left)
        mu = params.amplitude * (jnp.sin(phase) - jnp.sin(phi))  # eq. (64)
        mu_dot = params.amplitude * params.omega * jnp.cos(phase)
        vr, vn = rotational_impact(fl.vr_minus, fl.vn_minus, fl.r, mu, mu_dot, alpha, params.e)
    else:
        raise TypeError(f"not a wedge parameter pytree: {type(params).__name__}")
    reason = first_reason(
        (~jnp.isfinite(fl.time), Reason.NOT_FINITE),
        (fl.time <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
        (fl.same_edge_first, Reason.SAME_EDGE_FIRST),
        (fl.r <= 0.0, Reason.NONPOSITIVE_POSITION),
        (vn <= 0.0, Reason.NOT_LEAVING),
    )
    return State(vr, vn, fl.r, phase), fl.time, reason


def _mask(state, time, reason):
    bad = reason != Reason.OK
    nan = jnp.nan
    return type(state)(*(jnp.where(bad, nan, s) for s in state)), jnp.where(bad, nan, time)


def normal_step(state: State, params: NormalWedge, edge=0) -> tuple[State, Array]:
    """Return the next post-impact state and the flight time of the normally actuated wedge.

    Composition of the flight map (2), (5) and the impact rule (1): the billiard map (3),
    with ``s_dot`` given by ``params.law``. The position is updated by energy conservation (4).
    """
    return _mask(*_step_parts(state, params, edge))


def rotational_step(state: State, params: RotationalWedge, edge=0) -> tuple[State, Array]:
    """Return the next post-impact state and the flight time of the rotational wedge, eq. (59).

    The flight is that of the fixed wedge (small-amplitude assumption); the impact is the
    rotated rule (63) with ``mu(t)`` from (64).
    """
    return _mask(*_step_parts(state, params, edge))


def step_reason(state: State, params, edge=0) -> Array:
    """Return the :class:`~wedgejax.reasons.Reason` code of one wedge step (OK if admissible)."""
    return _step_parts(state, params, edge)[2]


def ball_step(state: BallState, params: BouncingBall, edge=0) -> tuple[BallState, Array]:
    """Return the next post-impact state and flight time of the bouncing ball (Holmes 1982).

    Small-amplitude model: the table stays at height 0 for the flight, ``2 v / g``, and moves at
    ``amplitude omega cos(omega t)`` at the impact: ``v' = e v + (1 + e) amplitude omega cos(phase')``.
    ``edge`` is accepted for a uniform signature and ignored.
    """
    del edge
    time = 2.0 * state.v / params.g
    phase = state.phase + params.omega * time
    v = params.e * state.v + (1.0 + params.e) * params.amplitude * params.omega * jnp.cos(phase)
    bad = (time <= 0.0) | (v <= 0.0)
    return BallState(jnp.where(bad, jnp.nan, v), jnp.where(bad, jnp.nan, phase)), jnp.where(bad, jnp.nan, time)


def step_with_reason(state, params, edge=0):
    """Return ``(next_state, flight_time, reason)`` of one impact, from one evaluation of the map.

    The state and time are NaN where the flight is inadmissible and ``reason`` (a
    :class:`~wedgejax.reasons.Reason` code) says why. Another model plugs in with a static method
    ``step_with_reason(state, params, edge)`` on its parameter pytree.
    """
    if hasattr(type(params), "step_with_reason"):
        return type(params).step_with_reason(state, params, edge)
    if isinstance(params, BouncingBall):
        nxt, time = ball_step(state, params, edge)
        reason = first_reason(
            (~(jnp.isfinite(state.v) & jnp.isfinite(state.phase)), Reason.NOT_FINITE),
            (state.v <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
            (~jnp.isfinite(nxt.v), Reason.NOT_LEAVING),
        )
        return nxt, time, reason
    nxt, time, reason = _step_parts(state, params, edge)
    nxt, time = _mask(nxt, time, reason)
    return nxt, time, reason


def step_function(params) -> Callable:
    """Return the step function that matches a parameter pytree.

    A parameter pytree of another model (e.g. :mod:`wedgejax.exact`) plugs in by defining a
    static method ``step(state, params, edge) -> (state, time)``.
    """
    if hasattr(type(params), "step"):
        return type(params).step
    if isinstance(params, NormalWedge):
        return normal_step
    if isinstance(params, RotationalWedge):
        return rotational_step
    if isinstance(params, BouncingBall):
        return ball_step
    raise TypeError(f"no map for parameters of type {type(params).__name__}")


def iterate(state, params, k: int, edge=0):
    """Apply ``k`` impacts (alternating edges) and return ``(state, flight_times)``.

    ``flight_times`` has shape ``(..., k)``. ``k`` is a small static integer (a return map);
    long simulations belong to :mod:`wedgejax.simulate`.
    """
    step = step_function(params)
    times = []
    for j in range(k):
        state, t = step(state, params, (edge + j) % 2)
        times.append(t)
    return state, jnp.stack(times, axis=-1)
