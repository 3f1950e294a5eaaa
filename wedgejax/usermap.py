"""Any map of yours, analysed like the paper's: :class:`UserMap`.

Hand wedgejax a pure JAX function ``step(x, params) -> (x_next, reason)`` on a state vector ``x`` of
shape ``(dimension,)`` and a pytree of parameters, and it becomes a :class:`~wedgejax.protocol.Model`:

>>> import jax.numpy as jnp
>>> def henon(x, p):
...     return jnp.stack([1.0 - p["a"] * x[0] ** 2 + x[1], p["b"] * x[0]]), jnp.int32(0)
>>> model = UserMap(henon, 2, {"a": jnp.asarray(0.5), "b": jnp.asarray(0.3)})

Then everything in wedgejax works on it unchanged: :func:`wedgejax.find_orbit` (Newton on the
``k``-fold map), :func:`wedgejax.orbit_stability` (jacfwd Jacobian, multipliers, Schur-Cohn class),
the typed margins of :mod:`wedgejax.polynomial`, atlases through :func:`wedgejax.batch` /
:func:`wedgejax.sweep.map_grid` over any parameter, :func:`wedgejax.simulate.simulate`,
:func:`wedgejax.basins.classify` and the continuation of :mod:`wedgejax.branch`. ``reason`` is a
:class:`~wedgejax.reasons.Reason` code (0 = OK) that says where the map is not defined; return
``jnp.int32(0)`` if it always is. A worked example (the Henon and delayed logistic maps, with
their published bifurcation points) is in ``docs/usermap.md``.

The parameters are the pytree's leaves: ``jit``, ``vmap`` and ``grad`` trace through them, and
:meth:`UserMap.replace` gives the same map at other parameter values (no recompilation).
"""

from __future__ import annotations

import collections
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array

from .protocol import Model
from .reasons import Reason


@functools.cache
def state_class(names: tuple[str, ...]) -> type:
    """Return the NamedTuple state type with one leaf per coordinate ``names`` (cached: one type per names).

    One leaf per coordinate, as the wedges' :class:`~wedgejax.params.State`, so that batches of
    states, simulations and basins work alike; ``vector()`` stacks the leaves on the last axis.
    """
    cls = collections.namedtuple("UserState", names)

    def vector(self) -> Array:
        return jnp.stack(jnp.broadcast_arrays(*self), axis=-1)

    def from_vector(klass, x: Array):
        return klass(*(x[..., i] for i in range(len(klass._fields))))

    cls.vector = vector
    cls.from_vector = classmethod(from_vector)
    cls.__doc__ = f"State of a user's map: coordinates {', '.join(names)}."
    return cls


@jax.tree_util.register_pytree_node_class
class UserMap(Model):
    """A user's map ``step(x, params) -> (x_next, reason)`` as a :class:`~wedgejax.protocol.Model`.

    ``step``: pure JAX function; ``dimension``: length of ``x``; ``params``: pytree of array leaves
    (a dict, a NamedTuple, ...). Optional: ``angles``, indices of coordinates that are angles (wrapped
    mod 2 pi in residuals); ``conservative``: True if the map preserves area/volume (its
    multipliers then come in reciprocal pairs and are classed marginal, not stable);
    ``names``/``units``: of the state coordinates (identifiers; default ``x0, x1, ...``), which name the
    leaves of its state type (:func:`state_class`). One step takes unit time.
    """

    def __init__(self, step: Callable, dimension: int, params: Any, *, angles: tuple[int, ...] = (),
                 conservative: bool = False, names: tuple[str, ...] | None = None,
                 units: tuple[str, ...] | None = None):
        self.step = step
        self.dimension = int(dimension)
        self.params = params
        self.angles = tuple(angles)
        self.is_conservative = bool(conservative)
        self.names = tuple(names) if names is not None else tuple(f"x{i}" for i in range(self.dimension))
        self.units = tuple(units) if units is not None else ("1",) * self.dimension

    # pytree: the parameters are the children; the function and the settings are static.
    def tree_flatten(self):
        aux = (self.step, self.dimension, self.angles, self.is_conservative, self.names, self.units)
        return (self.params,), aux

    @classmethod
    def tree_unflatten(cls, aux, children):
        step, dimension, angles, conservative, names, units = aux
        return cls(step, dimension, children[0], angles=angles, conservative=conservative, names=names,
                   units=units)

    def replace(self, params) -> UserMap:
        """Return the same map with other parameters."""
        return UserMap(self.step, self.dimension, params, angles=self.angles, conservative=self.is_conservative,
                       names=self.names, units=self.units)

    @property
    def state_type(self) -> type:
        return state_class(self.names)

    @property
    def state_dimension(self) -> int:
        return self.dimension

    @property
    def angle_coordinates(self) -> tuple[int, ...]:
        return self.angles

    @property
    def parameter_units(self) -> dict:
        return {}

    def conservative(self):
        flag = jnp.asarray(self.is_conservative)
        return flag, jnp.zeros_like(flag)

    def state_from_vector(self, x: Array):
        return self.state_type.from_vector(x)

    def step_with_reason(self, state, edge=0):
        del edge  # not a billiard: no edges
        x = state.vector()

        def one(y):  # the user's step sees one state vector of shape (dimension,)
            nxt, reason = self.step(y, self.params)
            return jnp.asarray(nxt, y.dtype), jnp.asarray(reason, jnp.int32)

        nxt, reason = jnp.vectorize(one, signature="(d)->(d),()")(x)
        finite = jnp.all(jnp.isfinite(nxt), axis=-1) & jnp.all(jnp.isfinite(x), axis=-1)
        reason = jnp.where((reason == Reason.OK) & ~finite, jnp.int32(Reason.NOT_FINITE), reason)
        bad = reason != Reason.OK
        nxt = jnp.where(bad[..., None], jnp.nan, nxt)
        return self.state_from_vector(nxt), jnp.where(bad, jnp.nan, jnp.ones_like(nxt[..., 0])), reason

    def __repr__(self) -> str:
        name = getattr(self.step, "__name__", "step")
        return f"UserMap({name}, dimension={self.dimension}, params={self.params!r})"


def fixed_point(model: Model, seed, k: int = 1):
    """Return the period-``k`` orbit of ``model`` nearest ``seed`` (a vector or a state), by Newton.

    A convenience over :func:`wedgejax.orbits.find_orbit` that accepts a bare vector for a
    :class:`UserMap`; the drive is held fixed (``tie_offsets=False``).
    """
    from .orbits import find_orbit

    if not hasattr(seed, "vector"):
        seed = model.state_from_vector(jnp.asarray(seed, dtype=jnp.result_type(float)))
    return find_orbit(model, seed, k, tie_offsets=False)


__all__ = ["UserMap", "state_class", "fixed_point"]
