"""The impact-to-impact maps as plain functions: ``step(state, params, edge) -> (state, time)``.

Each model's map is a method of its parameter pytree (the :class:`~wedgejax.protocol.Model`
protocol, :mod:`wedgejax.params`); this module gives the functional forms that the rest of the
package and the user call, for every model alike:

* :func:`step_with_reason`: one impact, ``(next_state, flight_time, reason)``;
* :func:`normal_step`: wedge with edges moving along their normals, eqs. (1)-(3), for any
  edge-velocity law (fixed edges, elastic compensation, constant kicks, a sinusoid). With the
  sinusoid at 45 degrees it is the square-wedge cartoon of Fig. 5.
* :func:`rotational_step`: small-amplitude rotational wedge, eqs. (59)-(64).
* :func:`ball_step`: Holmes' bouncing ball on a vibrating table, small-amplitude model.
* :func:`iterate`: ``k`` impacts, a return map.

``edge`` is the edge (0 right, 1 left) of the impact that produced ``state``; the next impact is on
the other edge. Inadmissible flights (the ball falls back on the edge it left, lands beyond the
vertex, or is not leaving the edge) give NaN states; :func:`step_reason` says which.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
from jax import Array

from .compiled import compiled
from .params import BallState, BouncingBall, NormalWedge, RotationalWedge, State
from .protocol import Model

__all__ = ["BallState", "step_with_reason", "step_reason", "normal_step", "rotational_step", "ball_step",
           "step_function", "iterate"]


def step_with_reason(state, params: Model, edge=0):
    """Return ``(next_state, flight_time, reason)`` of one impact, from one evaluation of the map.

    The state and time are NaN where the flight is inadmissible and ``reason`` (a
    :class:`~wedgejax.reasons.Reason` code) says why. Any :class:`~wedgejax.protocol.Model` works.
    """
    return params.step_with_reason(state, edge)


def _step(state, params: Model, edge=0):
    nxt, time, _ = params.step_with_reason(state, edge)
    return nxt, time


def normal_step(state: State, params: NormalWedge, edge=0) -> tuple[State, Array]:
    """Return the next post-impact state and the flight time of the normally actuated wedge.

    Composition of the flight map (2), (5) and the impact rule (1): the billiard map (3),
    with ``s_dot`` given by ``params.law``. The position is updated by energy conservation (4).
    """
    return _step(state, params, edge)


def rotational_step(state: State, params: RotationalWedge, edge=0) -> tuple[State, Array]:
    """Return the next post-impact state and the flight time of the rotational wedge, eq. (59).

    The flight is that of the fixed wedge (small-amplitude assumption); the impact is the
    rotated rule (63) with ``mu(t)`` from (64).
    """
    return _step(state, params, edge)


def ball_step(state: BallState, params: BouncingBall, edge=0) -> tuple[BallState, Array]:
    """Return the next post-impact state and flight time of the bouncing ball (Holmes 1982).

    Small-amplitude model: the table stays at height 0 for the flight, ``2 v / g``, and moves at
    ``amplitude omega cos(omega t)`` at the impact: ``v' = e v + (1 + e) amplitude omega cos(phase')``.
    ``edge`` is accepted for a uniform signature and ignored.
    """
    return _step(state, params, edge)


def step_reason(state, params: Model, edge=0) -> Array:
    """Return the :class:`~wedgejax.reasons.Reason` code of one step (OK if admissible)."""
    return params.step_with_reason(state, edge)[2]


def step_function(params: Model) -> Callable:
    """Return ``step(state, params, edge) -> (state, time)`` for the model of ``params``."""
    del params
    return _step


@compiled("k", "edge")
def iterate(state, params: Model, k: int, edge=0):
    """Apply ``k`` impacts (alternating edges) and return ``(state, flight_times)``.

    ``flight_times`` has shape ``(..., k)``. ``k`` is a small static integer (a return map);
    long simulations belong to :mod:`wedgejax.simulate`.
    """
    times = []
    for j in range(k):
        state, t, _ = params.step_with_reason(state, (edge + j) % 2)
        times.append(t)
    return state, jnp.stack(times, axis=-1)
