"""Basins of attraction: which orbit each start converges to, over a grid of initial conditions.

Every start is a post-impact state on the right edge. It is iterated for ``impacts`` impacts (the
map of :func:`wedgejax.simulate.simulate`, storing only the last few states), then that short tail
is classified (:class:`Label`):

* ``TARGET``: the tail is a cycle of the target orbit's period and sits on the target orbit;
* ``MIRROR``: (period-two targets) the tail is the target's motion turned the other way round:
  in the mirrored coordinates, its right-edge state is the target's left-edge state (the (n, m)
  orbit with the two flights swapped, i.e. ``rho -> 2n/(2m - 1) - rho`` in (44)). For the linear
  law this is exactly an orbit of the same map; for the rotational model, whose drive offsets of
  (64) are tied to the target, it is found by Newton on the map (:func:`mirror_orbit`);
* ``PERIOD_ONE``, ``PERIOD_TWO``, ``PERIODIC``: some other cycle of period 1, 2 or ``3..max_period``
  (impacts);
* ``NOT_CONVERGED``: still moving after ``impacts`` impacts (chaotic, quasi-periodic, or slow);
* ``ESCAPED``: an inadmissible flight, i.e. no further impact on the other edge (the ball falls back
  on the edge it left, past the vertex, or does not leave the edge); ``reason`` says which.

States are compared with the dimensionless max-norm of :func:`wedgejax.simulate.scaled_difference`
(velocities over the orbit's ``|V_n|``, positions over its ``R``, phases in radians).
"""

from __future__ import annotations

import enum
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .orbits import Orbit, find_orbit
from .params import State
from .reasons import Reason
from .simulate import _broadcast, _wrap_phase, max_norm, orbit_cycle, orbit_scale, scaled_difference, step_with_reason


class Label(enum.IntEnum):
    """What a start converges to."""

    TARGET = 0
    MIRROR = 1
    PERIOD_ONE = 2
    PERIOD_TWO = 3
    PERIODIC = 4
    NOT_CONVERGED = 5
    ESCAPED = 6

    @property
    def text(self) -> str:
        return _TEXT[self]


_TEXT = {
    Label.TARGET: "the target orbit",
    Label.MIRROR: "the mirror orbit (the two flights swapped)",
    Label.PERIOD_ONE: "another period-one orbit",
    Label.PERIOD_TWO: "another period-two orbit",
    Label.PERIODIC: "another periodic orbit",
    Label.NOT_CONVERGED: "not converged (chaotic or slow)",
    Label.ESCAPED: "escaped: no further impact",
}

#: The basin labels, indexed by :class:`Label` code.
BASIN_LABELS = tuple(label.name.lower() for label in Label)
LABELS = BASIN_LABELS  # the name older scripts use


class Basins(NamedTuple):
    """Classification of a batch of starts; every array has the batch shape.

    ``label``: :class:`Label` code; ``reason``: Reason code of the first inadmissible flight
    (``OK`` unless ``ESCAPED``); ``period``: detected cycle length in impacts (0 if none);
    ``distance``: scaled distance of the last right-edge state to the target orbit;
    ``final``: that state.
    """

    label: Array
    reason: Array
    period: Array
    distance: Array
    final: State


@jax.jit
def mirror_orbit(orbit: Orbit) -> Orbit:
    """Return the target's mirror: the period-two orbit of the same map through the target's left-edge state.

    Newton on the map with the parameters (and drive offsets) held at the target's
    (:func:`wedgejax.orbits.find_orbit` with ``tie_offsets=False``), seeded with the target's state
    after one impact. Its reason is ``NOT_CONVERGED`` where no such orbit is found. For a
    period-one target it is the target itself.
    """
    if orbit.period != 2:
        return orbit
    seed = type(orbit.state)(*(leaf[..., 1] for leaf in orbit_cycle(orbit)))
    found = find_orbit(orbit.params, seed, 2, tie_offsets=False)
    reason = jnp.where(orbit.exists, found.reason, orbit.reason)
    return found._replace(reason=reason, params=orbit.params)


def slice_starts(orbit: Orbit, first: str, first_offsets, second: str, second_offsets, relative=True) -> State:
    """Return a 2-D grid of starts through the orbit's state, leaves of shape ``(len(first), len(second))``.

    ``first`` and ``second`` name state coordinates (for the wedges ``"vr"``, ``"vn"``, ``"r"``, ``"phase"``);
    the others stay at the orbit's values. With ``relative`` the offsets of ``vr``/``vn`` are in units
    of the orbit's ``|V_n|`` and those of ``r`` in units of its ``R`` (dimensionless, so that orbits
    at different drive frequencies compare); phase offsets are always radians.
    """
    cls = orbit.params.state_type
    fields = cls._fields
    if first not in fields or second not in fields or first == second:
        raise ValueError(f"choose two different coordinates among {fields}, got {first!r}, {second!r}")
    scales = orbit_scale(orbit)  # one per active coordinate; inactive ones (an inert phase) in radians
    units = {name: (scales[i] if i < len(scales) else 1.0) for i, name in enumerate(fields)}
    a = jnp.asarray(first_offsets)[:, None]
    b = jnp.asarray(second_offsets)[None, :]
    values = {}
    for name, leaf in zip(fields, orbit.state):
        leaf = jnp.broadcast_to(leaf, a.shape[:1] + b.shape[1:])
        if name == first:
            leaf = leaf + a * (units[name] if relative else 1.0)
        elif name == second:
            leaf = leaf + b * (units[name] if relative else 1.0)
        values[name] = leaf
    return cls(**values)


def classify(starts, orbit: Orbit, impacts: int = 400, max_period: int = 4, tol=1e-6, target_tol=1e-4,
             mirror: Orbit | bool | None = None) -> Basins:
    """Return :class:`Basins`: what each start (post-impact, right edge) converges to.

    ``impacts`` (made even, so that the last state is again after a right-edge impact) are
    iterated, then ``2 max_period`` more recorded. A cycle of period ``p <= max_period`` is detected
    when every recorded state repeats the one ``p`` impacts earlier to ``tol``; the cycle is the
    target orbit if it also has the target's period and lies within ``target_tol`` of it. ``orbit``
    is a single (unbatched) target; ``starts`` may have any batch shape. ``mirror`` is the orbit for
    the MIRROR label (default :func:`mirror_orbit` of the target; ``False``: no MIRROR label, which
    saves compiling the Newton search for it).
    """
    # Outside the kernel: compiled once per kind of orbit, not once per grid shape.
    if mirror is False:
        mirror = orbit._replace(reason=jnp.int32(Reason.NOT_CONVERGED))
    elif mirror is None:
        mirror = mirror_orbit(orbit)
    return _classify(starts, orbit, mirror, impacts + impacts % 2, max_period, tol, target_tol)


@functools.partial(jax.jit, static_argnames=("impacts", "max_period"))
def _classify(starts, orbit: Orbit, mirror: Orbit, impacts: int, max_period: int, tol, target_tol) -> Basins:
    params = orbit.params
    length = 2 * max_period
    k = orbit.period
    starts, shape = _broadcast(starts, params)
    starts = _wrap_phase(starts, params)
    cls = type(starts)

    # The transient (impacts impacts) carries the state alone; only the tail's length impacts
    # after it are recorded (a ring buffer of the last states carried through every impact
    # copied them all at each one: most of the memory traffic of a large grid).
    def body(carry, _):
        s, reason, ed = carry
        nxt, _, code = step_with_reason(s, params, ed)
        reason = jnp.where(reason != Reason.OK, reason, code)
        nxt = _wrap_phase(nxt, params)
        return (nxt, reason, 1 - ed), nxt

    init = (starts, jnp.zeros(shape, jnp.int32), jnp.int32(0))
    carry, _ = jax.lax.scan(lambda c, x: (body(c, x)[0], None), init, None, length=impacts)
    last = carry[0]
    (_, reason, _), recorded = jax.lax.scan(body, carry, None, length=length)
    scale = orbit_scale(orbit)

    # tail[j] is the state impacts + j impacts after the start; tail[0] = last (a right-edge state).
    tail = [last] + [cls(*(leaf[j] for leaf in recorded)) for j in range(length)]

    def dist(a, b):
        return max_norm(scaled_difference(a, b, params, scale))

    period = jnp.zeros(reason.shape, jnp.int32)
    for p in range(max_period, 0, -1):  # the smallest period wins
        closes = jnp.all(jnp.stack([dist(tail[j], tail[j - p]) < tol for j in range(p, length + 1)]), axis=0)
        period = jnp.where(closes, p, period)

    target = type(orbit.state)(*(leaf[..., 0] for leaf in orbit_cycle(orbit)))
    d_target = dist(last, target)
    d_mirror = dist(last, mirror.state)
    on_target = (period == k) & (d_target < target_tol)
    on_mirror = (k == 2) & mirror.exists & (period == 2) & (d_mirror < target_tol) & ~on_target
    label = jnp.select(
        [reason != Reason.OK, on_target, on_mirror, period == 1, period == 2, period > 2],
        [Label.ESCAPED, Label.TARGET, Label.MIRROR, Label.PERIOD_ONE, Label.PERIOD_TWO, Label.PERIODIC],
        Label.NOT_CONVERGED,
    ).astype(jnp.int32)
    period = jnp.where(reason == Reason.OK, period, 0)
    return Basins(label, reason, period, d_target, _wrap_phase(last, params))


def fractions(basins: Basins) -> dict[str, float]:
    """Return the fraction of starts with each label (a dict keyed by :data:`LABELS`)."""
    import numpy as np

    label = np.asarray(basins.label).ravel()
    return {name: float(np.mean(label == code)) for code, name in enumerate(LABELS)}


def connected_width(mask, offsets) -> float:
    """Return the width of the run of True entries of 1-D ``mask`` around the offset closest to 0.

    The extent (in the units of ``offsets``) of the interval of starts, containing the orbit's own
    value, that all converge: the part of a basin a small error around the orbit stays inside.
    0 if the orbit's own start is not in it.
    """
    import numpy as np

    mask = np.asarray(mask, bool)
    offsets = np.asarray(offsets, float)
    i0 = int(np.argmin(np.abs(offsets)))
    if not mask[i0]:
        return 0.0
    lo = i0
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    hi = i0
    while hi < mask.size - 1 and mask[hi + 1]:
        hi += 1
    step = (offsets[-1] - offsets[0]) / max(offsets.size - 1, 1)
    return float(offsets[hi] - offsets[lo] + step)


__all__ = ["Label", "LABELS", "Basins", "mirror_orbit", "slice_starts", "classify", "fractions", "connected_width"]
