"""What a model must provide to plug into wedgejax: the :class:`Model` protocol.

A *model* is a parameter pytree that knows its own map. The core (:mod:`wedgejax.orbits`,
:mod:`wedgejax.multipliers`, :mod:`wedgejax.simulate`, :mod:`wedgejax.basins`, the sweeps, the
boundaries and the continuation of :mod:`wedgejax.branch`) only ever calls the methods below; it
never asks which class a model is. The wedge billiards of the paper (:mod:`wedgejax.params`), the
exact rotational wedge (:mod:`wedgejax.exact`), Holmes' bouncing ball and a user's own map
(:mod:`wedgejax.usermap`) are all the same kind of thing to it.

A model provides

* :meth:`Model.step_with_reason`: one impact (one iteration), ``state -> (state, time, reason)``,
  with a :class:`~wedgejax.reasons.Reason` code instead of an exception where the step is
  inadmissible (NaN state there);
* :attr:`Model.state_type`: the NamedTuple of its state, with ``vector()`` and ``from_vector()``;
* :attr:`Model.active_coordinates`: how many leading state coordinates the map depends on (the
  drive phase of an autonomous law is inert, so it is left out of Jacobians and Newton);
* :attr:`Model.angle_coordinates`: which coordinates are angles (wrapped into ``(-pi, pi]`` in
  residuals and distances);
* :attr:`Model.drive_omega`: the drive frequency [rad/s] (0 for an autonomous map);
* :meth:`Model.conservative`: whether the map preserves phase volume, and whether a multiplier 1 is
  then forced by a conserved quantity (it is divided out exactly in :mod:`wedgejax.multipliers`);
* :attr:`Model.parameter_units`: the names and units of its parameter leaves;
* optionally :meth:`Model.tied` (the drive that follows a candidate orbit, as the paper's offsets
  of (64) do) and :meth:`Model.state_scale` (the scales that make state differences dimensionless).

Parameter pytrees are NamedTuples whose leaves are arrays, so ``jit``, ``vmap`` and ``grad`` trace
through them. A NamedTuple cannot list a second base class, so each model is a NamedTuple of fields
subclassed together with :class:`Model` (``class RotationalWedge(_RotationalFields, Wedge)``).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import Any, ClassVar

import jax.numpy as jnp
from jax import Array

from .newton import wrap_angle


class Model(abc.ABC):
    """Abstract base of every map that wedgejax analyses (see the module docstring)."""

    __slots__ = ()

    #: The NamedTuple type of the model's state (``vector()``, ``from_vector()``).
    state_type: ClassVar[type]
    #: Names of the parameter leaves and their units, e.g. ``{"theta": "rad", "e": "1"}``.
    parameter_units: ClassVar[Mapping[str, str]] = {}
    #: Indices of the state coordinates that are angles (mod 2 pi).
    angle_coordinates: ClassVar[tuple[int, ...]] = ()

    @abc.abstractmethod
    def step_with_reason(self, state, edge=0) -> tuple[Any, Array, Array]:
        """Return ``(next_state, flight_time, reason)`` of one impact from ``state``.

        ``edge`` (0 or 1) is the edge of the impact that produced ``state``, for billiards whose
        impacts alternate between two edges; other maps ignore it. Where the step is inadmissible
        ``reason`` says why and the state and time are NaN. Pure and traceable.
        """

    @property
    def state_dimension(self) -> int:
        """Return the number of coordinates of the state vector."""
        return len(self.state_type._fields)

    @property
    def active_coordinates(self) -> int:
        """Return how many leading state coordinates the map depends on (default: all)."""
        return self.state_dimension

    @property
    def drive_omega(self) -> Array | float:
        """Return the drive frequency [rad/s]; 0 for an autonomous map."""
        return 0.0

    def conservative(self) -> tuple[Array, Array]:
        """Return ``(conservative, unit_multiplier)``: traced booleans (default: neither)."""
        false = jnp.asarray(False)
        return false, false

    def state_from_vector(self, x: Array):
        """Return the state whose coordinate vector is ``x`` (shape ``(..., state_dimension)``)."""
        return self.state_type.from_vector(x)

    def tied(self, state) -> Model:
        """Return the parameters whose drive follows ``state`` (default: unchanged).

        The paper's rotational orbits set the drive offsets of (64) from the orbit itself
        (``mu = 0`` at its impacts); Newton with ``tie_offsets=True`` solves for orbit and drive
        together through this method.
        """
        del state
        return self

    def state_scale(self, state) -> tuple[Array, ...]:
        """Return one scale per active coordinate that makes differences dimensionless (default 1)."""
        del state
        return tuple(jnp.asarray(1.0) for _ in range(self.active_coordinates))


def wrap_angles(model: Model, diff: Array) -> Array:
    """Return the coordinate differences ``diff`` (``(..., d)``) with the model's angles wrapped."""
    for i in model.angle_coordinates:
        if i < diff.shape[-1]:
            diff = diff.at[..., i].set(wrap_angle(diff[..., i]))
    return diff


def is_model(obj) -> bool:
    """Return True if ``obj`` implements :class:`Model` (the one type test of the package)."""
    return isinstance(obj, Model)
