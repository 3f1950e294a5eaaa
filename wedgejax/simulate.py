"""Juggling in time: iterate an impact map for many impacts, and draw the ball in the wedge plane.

* :func:`simulate`: ``N`` impacts by ``jax.lax.scan``, returning every post-impact state, the impact
  times and a :class:`~wedgejax.reasons.Reason` code per impact (``OK`` until the first
  inadmissible flight, that flight's code from then on). It works elementwise on batched starts and
  parameters (any broadcastable leading shape), and under ``jax.vmap``.
* :func:`final_state`: the same iteration keeping only the last state (memory ``O(batch)``), for
  long runs of large batches. :func:`step_with_reason` is the one impact both use.
* :func:`orbit_cycle`, :func:`distance_to_orbit`: how far a simulated sequence is from a periodic orbit.
* :func:`cartesian`, :func:`positions_at`, :func:`edge_segments`: the continuous motion in the
  wedge plane (vertex at the origin, ``y`` up) for plots and animations.
* :func:`perturbation_decay`: the numerical stability test of the paper's Fig. 11.

Conventions are those of :class:`wedgejax.params.State`: every impact is mirrored onto the right
edge, so the impact that produced a state alternates between the right (``edge = 0``) and the left
(``edge = 1``) edge. The simulation wraps the phase into ``[0, 2 pi)`` after every impact (the maps
depend on it through ``sin``/``cos`` only), so that 10^4 impacts lose no precision to a growing angle.

Cartesian picture (Section II, Fig. 2): after an impact on the right edge at scaled position ``R``
the ball is at ``r u`` with ``r = R cos(theta)``, ``u = (sin theta, cos theta)`` the edge direction,
and moves with ``v_r u + v_n n`` where ``v_r = V_r cos(theta)``, ``v_n = V_n sin(theta)`` and
``n = (-cos theta, sin theta)`` the inward normal. A state produced by a left-edge impact is the
mirror image ``x -> -x``. The flight is a free parabola (the flight map (2), (5) is its exact
meeting with the other edge's line); the moving edges are drawn where the actuation puts them:
displaced along their normals by ``A sin(omega t)`` (linear law) or rotated about the vertex by
``mu(t)`` of eq. (64) (rotational model), although the small-amplitude flight map ignores that motion.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .models import step_with_reason as models_step_with_reason
from .orbits import Orbit
from .params import TWO_PI, State
from .protocol import wrap_angles
from .reasons import Reason


class Simulation(NamedTuple):
    """``N`` impacts of a map, from one post-impact start.

    ``states``: post-impact states after impacts ``1..N`` (leaves of shape ``(..., N)``, phase in
    ``[0, 2 pi)``); ``times``: impact times since the start [s], ``(..., N)``; ``flight_times``:
    ``(..., N)`` [s]; ``reasons``: :class:`~wedgejax.reasons.Reason` code of each impact, sticky (the
    first failure's code from the failing flight on), ``(..., N)``; ``edges``: edge of each impact
    (0 right, 1 left), ``(N,)``.
    """

    states: Any
    times: Array
    flight_times: Array
    reasons: Array
    edges: Array

    @property
    def reason(self) -> Array:
        """Why the simulation stopped (``OK`` if all ``N`` impacts happened), shape ``(...)``."""
        return self.reasons[..., -1]


# ----------------------------------------------------------------------------------------
# Iteration.
# ----------------------------------------------------------------------------------------


def _broadcast(state, params):
    """Broadcast the state's leaves to the batch shape of state and parameters together.

    ``lax.scan`` needs a carry of fixed shape; a scalar start with a batch of parameters becomes a
    batch of starts.
    """
    shapes = [jnp.shape(x) for x in jax.tree_util.tree_leaves(params)] + [jnp.shape(x) for x in state]
    shape = jnp.broadcast_shapes(*shapes)
    dtype = jnp.result_type(float)
    return type(state)(*(jnp.broadcast_to(jnp.asarray(x, dtype), shape) for x in state)), shape


def _checked(state, nxt, time, code):
    """Return the step's Reason code, with a non-finite start or result always a failure."""
    finite = jnp.all(jnp.stack([jnp.isfinite(x) for x in nxt]), axis=0) & jnp.isfinite(time)
    start_bad = ~jnp.all(jnp.stack([jnp.isfinite(x) for x in state]), axis=0)
    code = jnp.where(start_bad, jnp.int32(Reason.NOT_FINITE), code)
    return jnp.where((code == Reason.OK) & ~finite, jnp.int32(Reason.NOT_FINITE), code).astype(jnp.int32)


def step_with_reason(state, params, edge):
    """Return ``(next_state, flight_time, reason)`` of one impact (NaN state where inadmissible).

    :func:`wedgejax.models.step_with_reason` (one evaluation of the flight and the impact, for every
    model that plugs into the core), with a non-finite start or result always reported as a failure.
    """
    nxt, dt, code = models_step_with_reason(state, params, edge)
    return nxt, dt, _checked(state, nxt, dt, code)


def _wrap_phase(state, params):
    """Return ``state`` with the model's angle coordinates (the drive phase) wrapped into ``[0, 2 pi)``."""
    leaves = list(state)
    for i in params.angle_coordinates:
        leaves[i] = jnp.mod(leaves[i], TWO_PI)
    return type(state)(*leaves)


def _scan(state, params, impacts: int, edge, keep: bool):
    state, shape = _broadcast(state, params)
    state = _wrap_phase(state, params)
    edge = jnp.asarray(edge, jnp.int32)
    zero = jnp.zeros(shape, state[0].dtype)
    ok = jnp.zeros(shape, jnp.int32)

    def body(carry, _):
        s, t, reason, ed = carry
        nxt, dt, code = step_with_reason(s, params, ed)
        reason = jnp.where(reason != Reason.OK, reason, code)
        nxt = _wrap_phase(nxt, params)
        t = t + dt
        hit = 1 - ed
        out = (nxt, t, dt, reason, hit) if keep else None
        return (nxt, t, reason, hit), out

    carry, out = jax.lax.scan(body, (state, zero, ok, edge), None, length=impacts)
    return carry, out


def _time_last(x):
    return jnp.moveaxis(x, 0, -1)


@functools.partial(jax.jit, static_argnames=("impacts",))
def simulate(state, params, impacts: int, edge=0) -> Simulation:
    """Return :class:`Simulation`: ``impacts`` iterations of the map of ``params`` from ``state``.

    ``state`` is a post-impact :class:`~wedgejax.params.State` (or
    :class:`~wedgejax.params.BallState`) produced by an impact on ``edge`` (0 right, 1 left); the
    next impact is on the other edge (eq. (3) applied ``impacts`` times, with (59) for the
    rotational wedge). State and parameter leaves may carry any broadcastable batch shape ``(...)``;
    outputs have shape ``(..., impacts)``. Nothing raises: an inadmissible flight gives NaN states
    from there on, and its code in ``reasons``.
    """
    (_, _, _, _), (states, times, flights, reasons, hits) = _scan(state, params, impacts, edge, keep=True)
    states = type(states)(*(_time_last(x) for x in states))
    return Simulation(states, _time_last(times), _time_last(flights), _time_last(reasons), hits)


@functools.partial(jax.jit, static_argnames=("impacts",))
def final_state(state, params, impacts: int, edge=0):
    """Return ``(state, time, reason)`` after ``impacts`` impacts, keeping nothing in between.

    Same iteration as :func:`simulate` (phase wrapped into ``[0, 2 pi)``), memory independent of
    ``impacts``; ``time`` is the time since the start [s], ``reason`` the sticky Reason code.
    """
    (s, t, reason, _), _ = _scan(state, params, impacts, edge, keep=False)
    return s, t, reason


@jax.jit
def prepend(start, sim: Simulation, edge=0, params=None) -> tuple[Any, Array, Array]:
    """Return ``(states, times, edges)`` with the start as impact 0 (time 0) before the simulated ones.

    Convenient for plotting: flight ``j`` leaves from ``states[..., j]`` at ``times[..., j]``. With the
    model's ``params`` the start's angles are wrapped as :func:`simulate` wraps the others.
    """
    start, _ = _broadcast(start, ())
    start = start if params is None else _wrap_phase(start, params)
    batch = sim.times.shape[:-1]
    states = type(start)(*(jnp.concatenate([jnp.broadcast_to(a, batch)[..., None], b], -1)
                           for a, b in zip(start, sim.states)))
    times = jnp.concatenate([jnp.zeros(batch + (1,), sim.times.dtype), sim.times], -1)
    edges = jnp.concatenate([jnp.asarray([edge], jnp.int32), sim.edges.astype(jnp.int32)])
    return states, times, edges


# ----------------------------------------------------------------------------------------
# Distance to a periodic orbit.
# ----------------------------------------------------------------------------------------


def orbit_cycle(orbit: Orbit):
    """Return the ``k`` post-impact states of a period-``k`` orbit: leaves of shape ``(..., k)``.

    Entry ``j`` is the state after ``j`` impacts from ``orbit.state`` (a right-edge impact), with the
    phase wrapped into ``[0, 2 pi)`` as in :func:`simulate`.
    """
    s = _wrap_phase(orbit.state, orbit.params)
    states = [s]
    for j in range(1, orbit.period):
        s, _, _ = orbit.params.step_with_reason(s, (j - 1) % 2)
        states.append(_wrap_phase(s, orbit.params))
    return type(s)(*(jnp.stack(leaf, -1) for leaf in zip(*states)))


def scaled_difference(a, b, params, scale):
    """Return the componentwise difference ``a - b`` of two states, made dimensionless.

    Each active coordinate is divided by its entry of ``scale`` (:func:`orbit_scale`: velocities by
    ``|V_n|`` [m/s], positions by ``R`` [m]); angle differences (the phase) are wrapped into
    ``(-pi, pi]`` and kept in radians. Coordinates the map does not depend on (the phase of an
    autonomous edge law) are dropped. Shape ``(..., d)``.
    """
    d = params.active_coordinates
    diff = wrap_angles(params, a.vector() - b.vector())[..., :d]
    return diff / jnp.stack(jnp.broadcast_arrays(*scale), -1)


def orbit_scale(orbit: Orbit):
    """Return one scale per active coordinate of the orbit (the protocol's ``state_scale``).

    Wedges: ``(|V_n|, |V_n|, R, 1)`` [m/s, m/s, m, rad]; the ball: ``(|v|, 1)``; a user's map: ones.
    """
    return orbit.params.state_scale(orbit.state)


@functools.partial(jax.jit, static_argnames=("offset",))
def distance_to_orbit(sim: Simulation, orbit: Orbit, offset: int = 0) -> Array:
    """Return the scaled distance of each simulated state to the orbit state of the same impact, ``(..., N)``.

    Impact ``j`` of the simulation (1-based) is compared with cycle entry ``(j + offset) mod k``
    (``offset = 0`` for a start on ``orbit.state``). The distance is the max-norm of
    :func:`scaled_difference` with the orbit's scales (:func:`orbit_scale`): dimensionless.
    """
    cycle = orbit_cycle(orbit)
    k = orbit.period
    n = sim.times.shape[-1]
    idx = (jnp.arange(1, n + 1) + offset) % k
    ref = type(cycle)(*(jnp.take(leaf, idx, axis=-1) for leaf in cycle))
    # The orbit's leaves carry the batch shape of the orbit; add the impact axis to its scales.
    scale = tuple(jnp.asarray(s)[..., None] for s in orbit_scale(orbit))
    diff = scaled_difference(sim.states, ref, orbit.params, scale)
    return max_norm(diff)


def max_norm(x: Array) -> Array:
    """Return ``max |x|`` over the last axis, NaN wherever any entry is NaN.

    Written out because XLA's CPU max-reduction returns ``-inf`` instead of NaN for all-NaN rows
    of larger arrays (seen with jax 0.10.2), which would make an escaped start look converged.
    """
    x = jnp.abs(x)
    return jnp.where(jnp.any(jnp.isnan(x), axis=-1), jnp.nan, jnp.max(jnp.where(jnp.isnan(x), 0.0, x), axis=-1))


# ----------------------------------------------------------------------------------------
# The wedge plane.
# ----------------------------------------------------------------------------------------


def cartesian(state: State, theta, edge=0, angle=None) -> tuple[Array, Array]:
    """Return ``(position, velocity)`` of the ball just after the impact that produced ``state``.

    Shapes ``(..., 2)`` [m, m/s], vertex at the origin, ``y`` up, right edge at ``+x``. ``edge = 1``
    mirrors the picture (``x -> -x``): that impact happened on the left edge. ``angle`` is the edge's
    true angle from the vertical at the impact where it differs from ``theta`` (the exact model, whose
    impact point lies on the rotated edge, see :func:`impact_angle`); the velocity components are
    always along the fixed directions of ``theta``.
    """
    c, s = jnp.cos(theta), jnp.sin(theta)
    u = jnp.stack([s, c], -1)
    n = jnp.stack([-c, s], -1)
    r = state.r * c
    vr, vn = state.vr * c, state.vn * s
    at = u if angle is None else jnp.stack([jnp.sin(angle), jnp.cos(angle)], -1)
    pos = r[..., None] * at
    vel = vr[..., None] * u + vn[..., None] * n
    mirror = jnp.where(jnp.asarray(edge)[..., None] == 1, jnp.array([-1.0, 1.0]), jnp.array([1.0, 1.0]))
    return pos * mirror, vel * mirror


def impact_angle(state: State, params, edge=0):
    """Return the edge's angle from the vertical at the impact that produced ``state``, or None.

    None for every model whose impacts happen on the fixed edge (the small-amplitude assumption of
    Fig. 6 keeps the rotational model's impact at angle ``theta``); ``theta - mu`` for the exact
    rotational wedge (:mod:`wedgejax.exact`), ``mu`` from (64). The model says which
    (``params.impact_angle``).
    """
    return params.impact_angle(state, edge)


def flight_position(state: State, theta, g, edge, elapsed, angle=None) -> Array:
    """Return the ball's position ``(..., 2)`` [m] a time ``elapsed`` [s] after the impact that produced ``state``."""
    pos, vel = cartesian(state, theta, edge, angle)
    elapsed = jnp.asarray(elapsed)[..., None]
    return pos + vel * elapsed + jnp.array([0.0, -0.5]) * g * elapsed**2


@jax.jit
def positions_at(states: State, times: Array, edges: Array, params, t: Array) -> Array:
    """Return the ball's positions ``(T, 2)`` [m] at the sample times ``t`` (shape ``(T,)``).

    ``states, times, edges``: the impacts of one trajectory with the start included (see
    :func:`prepend`), leaves of shape ``(N + 1,)``; ``params`` gives ``theta`` and ``g``. Samples
    beyond the last impact, or after an inadmissible flight, are NaN.
    """
    j = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, times.shape[-1] - 1)
    s = type(states)(*(leaf[j] for leaf in states))
    angle = impact_angle(s, params, edges[j])
    p = flight_position(s, params.theta, params.g, edges[j], t - times[j], angle)
    beyond = (t > times[-1]) | (t < 0.0) | ~jnp.isfinite(times[j])
    return jnp.where(beyond[..., None], jnp.nan, p)


@jax.jit
def drive_time(start: State, params, edge=0) -> Array:
    """Return the drive time [s] of the impact that produced ``start``, in ``[0, 2 pi / omega)``.

    The mirrored phase is ``omega t`` on the right edge and ``omega t + pi`` on the left one
    (:class:`~wedgejax.params.State`); autonomous laws have no drive clock and give 0.
    """
    omega = jnp.asarray(params.drive_omega)
    phase = jnp.mod(start.phase - jnp.pi * jnp.asarray(edge), TWO_PI)
    return jnp.where(omega > 0.0, phase / jnp.where(omega > 0.0, omega, 1.0), 0.0)


@jax.jit
def edge_segments(params, t, length) -> Array:
    """Return the two edges at absolute drive time ``t`` [s] as segments, shape ``(..., 2, 2, 2)``.

    Index order: edge (0 right, 1 left), end point (0 near the vertex, 1 far end), coordinate.
    ``length`` [m] is the drawn length. Rotational model: each edge rotated about the vertex by
    ``mu(t)`` of (64) towards the inside of the wedge (the sense in which the impact rule (63)
    pushes the ball), with the left edge's drive half a period later (the "wiper": both edges
    turn in the same sense). Linear law: each edge translated along its inward normal by
    ``A sin(omega t)`` (``A sin(omega t + pi)`` on the left). Other laws: the fixed edges.
    """
    t = jnp.asarray(t)
    phase_r = params.drive_omega * t
    phase_l = phase_r + jnp.pi  # the mirrored phase of the left edge
    ang_r, shift_r = params.edge_pose(phase_r, 0)
    ang_l, shift_l = params.edge_pose(phase_l, 1)

    def segment(angle, shift, sign):
        u = jnp.stack([sign * jnp.sin(angle), jnp.cos(angle)], -1)
        n = jnp.stack([-sign * jnp.cos(angle), jnp.sin(angle)], -1)
        base = shift[..., None] * n
        return jnp.stack([base, base + length * u], -2)

    return jnp.stack([segment(ang_r, shift_r, 1.0), segment(ang_l, shift_l, -1.0)], -3)




# ----------------------------------------------------------------------------------------
# Perturbation decay: the numerical stability test of the paper's Fig. 11.
# ----------------------------------------------------------------------------------------


def _state_vector_info(orbit: Orbit):
    """Return ``(x0, d, cls)``: the orbit's state vector, its number of active coordinates, its type."""
    cls = type(orbit.state)
    x0 = orbit.state.vector()
    d = orbit.params.active_coordinates
    return x0, d, cls


def _directions(key, count: int, d: int, total: int, dtype):
    """Return ``count`` random unit directions in the first ``d`` of ``total`` coordinates."""
    key = jax.random.PRNGKey(0) if key is None else key
    v = jax.random.normal(key, (count, d), dtype)
    v = v / jnp.linalg.norm(v, axis=-1, keepdims=True)
    return jnp.concatenate([v, jnp.zeros((count, total - d), dtype)], -1)


def decay_distances(orbit: Orbit, size=1e-7, periods: int = 60, key=None, directions: int = 8) -> Array:
    """Return the distances to the orbit of perturbed starts after each period, shape ``(periods, directions)``.

    Each of ``directions`` starts is ``orbit.state`` moved by ``size`` (state units: m/s, m, rad)
    along a random unit direction of the active coordinates; the ``k``-impact return map
    (:func:`wedgejax.models.iterate` with ``orbit.params``) is applied ``periods`` times. The
    distance is Euclidean on the active coordinates, with the phase difference wrapped.
    Single (unbatched) orbit; ``jax.vmap`` it over a batch.
    """
    from .models import iterate

    params, k = orbit.params, orbit.period
    x0, d, cls = _state_vector_info(orbit)
    starts = x0 + size * _directions(key, directions, d, x0.shape[-1], x0.dtype)
    unit = (jnp.ones((), x0.dtype),) * d  # state units: no scaling

    def body(x, _):
        s, _ = iterate(cls.from_vector(x), params, k)
        s = _wrap_phase(s, params)
        dist = jnp.linalg.norm(scaled_difference(s, orbit.state, params, unit), axis=-1)
        return s.vector(), dist

    _, dist = jax.lax.scan(body, starts, None, length=periods)
    return dist


def fit_decay_rate(distances: Array, transient: int | None, floor, cap) -> Array:
    """Return ``exp(slope)`` of a least-squares line through ``log D_j`` (the per-period factor).

    ``D_j`` is the root-mean-square over directions of ``distances[j]``. The fit uses the periods
    before the distance first leaves ``(floor, cap)``, less the first ``transient`` of them (where the
    faster-decaying directions still matter; at most a third of them; a third by default, ``None``):
    below ``floor`` round-off dominates, above ``cap`` the dynamics are no longer linear. NaN with fewer
    than 3 usable periods.
    """
    rms = jnp.sqrt(jnp.mean(distances**2, axis=-1))
    j = jnp.arange(1, rms.shape[0] + 1, dtype=rms.dtype)
    inside = jnp.isfinite(rms) & (rms > floor) & (rms < cap)
    run = jnp.cumprod(inside).astype(bool)  # the periods before the distance first leaves (floor, cap)
    # A fast decay (or growth) may leave the linear range within a few tens of periods: never skip
    # more than the first third of that range.
    skip = jnp.sum(run) // 3 if transient is None else jnp.minimum(transient, jnp.sum(run) // 3)
    usable = run & (j > skip)
    w = usable.astype(rms.dtype)
    y = jnp.log(jnp.where(usable, rms, 1.0))
    sw = jnp.sum(w)
    jm = jnp.sum(w * j) / jnp.where(sw > 0, sw, 1.0)
    ym = jnp.sum(w * y) / jnp.where(sw > 0, sw, 1.0)
    slope = jnp.sum(w * (j - jm) * (y - ym)) / jnp.sum(w * (j - jm) ** 2)
    return jnp.where(sw >= 3, jnp.exp(slope), jnp.nan)


def decay_growth(orbit: Orbit, size=1e-7, periods: int = 60, key=None, directions: int = 8) -> Array:
    """Return the logarithm of the growth of perturbations in each period, shape ``(periods, directions)``.

    As :func:`decay_distances`, but after every period each perturbation is scaled back to ``size``
    along its current direction (Benettin's renormalisation): it never falls to the round-off floor
    nor leaves the linear range, so any number of periods can be used. The cumulative sum of a column
    is the logarithm of the distance that perturbation would have reached in the linearised dynamics.
    """
    from .models import iterate

    params, k = orbit.params, orbit.period
    x0, d, cls = _state_vector_info(orbit)
    total = x0.shape[-1]
    deltas = size * _directions(key, directions, d, total, x0.dtype)
    unit = (jnp.ones((), x0.dtype),) * d  # state units: no scaling

    def body(delta, _):
        s, _ = iterate(cls.from_vector(x0 + delta), params, k)
        diff = scaled_difference(s, orbit.state, params, unit)  # active coordinates, phase wrapped
        norm = jnp.linalg.norm(diff, axis=-1)
        growth = norm / jnp.linalg.norm(delta, axis=-1)
        diff = jnp.concatenate([diff, jnp.zeros(diff.shape[:-1] + (total - d,), diff.dtype)], -1)
        return diff * (size / norm)[..., None], jnp.log(growth)

    _, logs = jax.lax.scan(body, deltas, None, length=periods)
    return logs


@functools.partial(jax.jit, static_argnames=("periods", "directions", "transient"))
def perturbation_decay(orbit: Orbit, size=1e-7, periods: int = 60, key=None, directions: int = 8,
                       transient: int | None = None) -> Array:
    """Return the estimated per-period contraction factor of perturbations of a periodic orbit.

    The method of the paper's Fig. 11: perturb the orbit's state by ``size`` (along ``directions``
    random directions of the active coordinates), iterate the ``k``-impact return map
    (:func:`wedgejax.models.iterate` with ``orbit.params``) ``periods`` times, and fit the geometric
    decay rate of the distance to the orbit: the least-squares slope of log distance against the
    period, averaged over the directions, skipping ``transient`` periods (default a quarter) while
    the perturbation aligns with the slowest direction. The perturbation is renormalised to ``size``
    every period (:func:`decay_growth`), so that neither round-off nor nonlinearity limits the fit.

    On a stable orbit this estimates the spectral radius of the return-map Jacobian (the largest
    ``|multiplier|``, :func:`wedgejax.multipliers.orbit_stability`); above 1 the orbit is unstable.
    With complex multipliers the distance oscillates from period to period, which biases a fit over
    ``W`` periods by about ``log(oscillation range) / W``: use a few hundred periods for 0.1 %.
    NaN where the orbit does not exist. Single (unbatched) orbit; ``jax.vmap`` it over a batch.
    """
    logs = decay_growth(orbit, size, periods, key, directions)
    transient = periods // 4 if transient is None else transient
    y = jnp.mean(jnp.cumsum(logs, axis=0), axis=-1)
    j = jnp.arange(1, periods + 1, dtype=y.dtype)
    w = (j > transient).astype(y.dtype)
    jm = jnp.sum(w * j) / jnp.sum(w)
    ym = jnp.sum(w * y) / jnp.sum(w)
    slope = jnp.sum(w * (j - jm) * (y - ym)) / jnp.sum(w * (j - jm) ** 2)
    return jnp.where(orbit.exists & (periods - transient >= 3), jnp.exp(slope), jnp.nan)


__all__ = [
    "Simulation",
    "simulate",
    "final_state",
    "step_with_reason",
    "prepend",
    "orbit_cycle",
    "scaled_difference",
    "orbit_scale",
    "distance_to_orbit",
    "max_norm",
    "cartesian",
    "impact_angle",
    "flight_position",
    "positions_at",
    "drive_time",
    "edge_segments",
    "decay_distances",
    "fit_decay_rate",
    "decay_growth",
    "perturbation_decay",
]
