"""The models' parameter pytrees, each a :class:`~wedgejax.protocol.Model` that knows its own map.

Every physical quantity is an array leaf, so that ``jit``, ``vmap`` and ``grad`` trace
through it and a new value never triggers a recompilation. Angles are in radians here;
the command line speaks degrees and converts at the boundary (:mod:`wedgejax.cli`).

Units: lengths in metres, times in seconds, ``g`` in m/s^2, ``omega`` in rad/s.

* :class:`NormalWedge`: edges moving along their normals (eqs. (1)-(5)) with an edge law
  (:class:`FixedEdges`, :class:`ElasticCompensation`, :class:`ConstantKick`, :class:`Sinusoid`);
  with the sinusoid at 45 degrees it is the square-wedge cartoon of Fig. 5;
* :class:`RotationalWedge`: the small-amplitude rotational wedge (eqs. (59)-(64));
* :class:`BouncingBall`: Holmes' ball on a vibrating table.

The exact rotational wedge is :class:`wedgejax.exact.ExactWedge`; a user's own map is
:class:`wedgejax.usermap.UserMap`. The functional forms of the maps (``normal_step``, ...) are in
:mod:`wedgejax.models`. Validation of user input is at the bottom of this module.
"""

from __future__ import annotations

import functools
import math
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .flight import fly
from .impact import normal_impact, rotational_impact
from .protocol import Model
from .reasons import Reason, first_reason

#: Standard gravity [m/s^2], the default ``g`` everywhere.
STANDARD_GRAVITY = 9.81
#: One drive period of phase [rad].
TWO_PI = 2.0 * math.pi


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


class BallState(NamedTuple):
    """Post-impact state of the bouncing ball: upward velocity ``v`` [m/s] and phase ``omega t`` [rad]."""

    v: Array
    phase: Array

    def vector(self) -> Array:
        """Return the state as one array of shape ``(..., 2)``."""
        return jnp.stack(jnp.broadcast_arrays(*self), axis=-1)

    @classmethod
    def from_vector(cls, x: Array) -> BallState:
        """Inverse of :meth:`vector`."""
        return cls(x[..., 0], x[..., 1])


# ----------------------------------------------------------------------------------------
# Edge-velocity laws of the normally actuated wedge (Sections II-IV). Each gives the edge
# velocity along its inward normal at an impact, in the paper's scaled units
# ``s_dot = s~_dot / sin(theta)`` (eq. (1)), and says whether the wedge it drives is
# conservative.
# ----------------------------------------------------------------------------------------


class FixedEdges(NamedTuple):
    """Edges at rest: ``s_dot = 0`` (Section III)."""

    autonomous = True
    drive_omega = 0.0

    def velocity(self, phase, edge, vn_minus, e, theta):
        """Return the scaled inward velocity of the edge hit: 0."""
        return jnp.zeros_like(vn_minus)

    def conservative(self, e):
        """Return ``(e == 1, e == 1)``: the elastic fixed wedge keeps the energy (a multiplier 1)."""
        elastic = jnp.asarray(e) == 1.0
        return elastic, elastic


class ElasticCompensation(NamedTuple):
    """Edges that cancel the dissipation: ``s_dot = (1 - e)/(1 + e) |V_n^-|`` (Section III)."""

    autonomous = True
    drive_omega = 0.0

    def velocity(self, phase, edge, vn_minus, e, theta):
        """Return ``(1 - e)/(1 + e) |V_n^-|``: the wedge then behaves as an elastic one."""
        return (1.0 - e) / (1.0 + e) * vn_minus

    def conservative(self, e):
        """Return ``(True, True)`` for every ``e``: the compensated wedge is the elastic one."""
        true = jnp.ones_like(jnp.asarray(e), dtype=bool)
        return true, true


class ConstantKick(NamedTuple):
    """Constant edge velocities, ``right`` on the right edge and ``left`` on the left one.

    In the steady state of a period-two orbit the edges must move at the velocities (24);
    holding them constant gives the "actuated elastic wedge" of Proposition 2. Both are
    inward (pushing) velocities in scaled units, m/s.
    """

    right: Array
    left: Array
    autonomous = True
    drive_omega = 0.0

    def velocity(self, phase, edge, vn_minus, e, theta):
        """Return ``right`` or ``left`` by the edge hit (0 right, 1 left)."""
        return jnp.where(edge == 0, self.right, self.left) + jnp.zeros_like(vn_minus)

    def conservative(self, e):
        """Return ``(e == 1, e == 1)``: Proposition 2's actuated elastic wedge keeps a multiplier 1."""
        elastic = jnp.asarray(e) == 1.0
        return elastic, elastic


class Sinusoid(NamedTuple):
    """Both edges oscillate along their normals, ``s~(t) = amplitude sin(omega t)``.

    The two edges move in the same sense of rotation (the "wiper" convention of eq. (64)),
    so the inward velocity of the edge hit is ``amplitude omega cos(phase)`` with the mirrored
    phase of :class:`State`. ``amplitude`` is a length in metres.
    """

    amplitude: Array
    omega: Array
    autonomous = False

    @property
    def drive_omega(self):
        return self.omega

    def velocity(self, phase, edge, vn_minus, e, theta):
        """Return ``amplitude omega cos(phase) / sin(theta)`` (scaled by (1))."""
        return self.amplitude * self.omega * jnp.cos(phase) / jnp.sin(theta)

    def conservative(self, e):
        """Return ``(e == 1, False)``: a driven elastic wedge keeps volume but no conserved energy."""
        elastic = jnp.asarray(e) == 1.0
        return elastic, jnp.zeros_like(elastic)


EdgeLaw = FixedEdges | ElasticCompensation | ConstantKick | Sinusoid


# ----------------------------------------------------------------------------------------
# The models.
# ----------------------------------------------------------------------------------------


def _mask(state, time, reason):
    bad = reason != Reason.OK
    return type(state)(*(jnp.where(bad, jnp.nan, s) for s in state)), jnp.where(bad, jnp.nan, time)


class Wedge(Model):
    """What the wedge billiards share: the flight map (2), (5), the mirrored state, alternating edges.

    A subclass gives the impact rule (:meth:`impact`); :meth:`step_parts` composes it with the
    flight of the fixed wedge and the admissibility checks.
    """

    __slots__ = ()
    state_type: ClassVar[type] = State
    angle_coordinates: ClassVar[tuple[int, ...]] = (3,)

    def impact(self, fl, phase, hit):
        """Return the post-impact ``(V_r, V_n)`` of the edge ``hit`` at the mirrored ``phase``."""
        raise NotImplementedError

    def step_parts(self, state: State, edge=0):
        """Return ``(next state before NaN-masking, flight time, reason code)`` of one impact."""
        alpha = jnp.tan(self.theta)
        fl = fly(state.vr, state.vn, state.r, alpha, self.g)
        phase = state.phase + self.drive_omega * fl.time + jnp.pi  # mirrored onto the edge now hit
        hit = 1 - jnp.asarray(edge)
        vr, vn = self.impact(fl, phase, hit)
        reason = first_reason(
            (~jnp.isfinite(fl.time), Reason.NOT_FINITE),
            (fl.time <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
            (fl.same_edge_first, Reason.SAME_EDGE_FIRST),
            (fl.r <= 0.0, Reason.NONPOSITIVE_POSITION),
            (vn <= 0.0, Reason.NOT_LEAVING),
        )
        return State(vr, vn, fl.r, phase), fl.time, reason

    def step_with_reason(self, state: State, edge=0):
        nxt, time, reason = self.step_parts(state, edge)
        nxt, time = _mask(nxt, time, reason)
        return nxt, time, reason

    def state_scale(self, state: State):
        """Return ``(|V_n|, |V_n|, R, 1)`` on the active coordinates: velocities, position, phase."""
        v, r = jnp.abs(state.vn), jnp.abs(state.r)
        return (v, v, r, jnp.ones_like(v))[: self.active_coordinates]

    # Geometry of the drawn edges (:func:`wedgejax.simulate.edge_segments`): the angle from the
    # vertical and the shift along the inward normal of an edge at the mirrored ``phase``.
    def edge_pose(self, phase, edge):
        """Return ``(angle [rad], normal shift [m])`` of ``edge`` (0 right, 1 left) at mirrored ``phase``."""
        zero = jnp.zeros_like(jnp.asarray(phase) + self.theta)
        return self.theta + zero, zero

    def impact_angle(self, state: State, edge=0):
        """Return the edge's angle at the impact that produced ``state``, or None where it is ``theta``."""
        return None


class _NormalFields(NamedTuple):
    theta: Array
    e: Array
    g: Array
    law: EdgeLaw


class NormalWedge(_NormalFields, Wedge):
    """Wedge billiard whose edges move along their normals (eqs. (1)-(5)).

    ``theta``: edge angle from the vertical [rad]; ``e``: coefficient of restitution;
    ``g``: gravity [m/s^2]; ``law``: the edge-velocity law.
    """

    __slots__ = ()
    parameter_units: ClassVar[dict] = {"theta": "rad", "e": "1", "g": "m/s^2", "law": "edge law"}

    @property
    def active_coordinates(self) -> int:
        # An autonomous law makes the phase inert: the map acts on (V_r, V_n, R) alone.
        return 3 if self.law.autonomous else 4

    @property
    def drive_omega(self):
        return self.law.drive_omega

    def conservative(self):
        return self.law.conservative(self.e)

    def impact(self, fl, phase, hit):
        s_dot = self.law.velocity(phase, hit, fl.vn_minus, self.e, self.theta)
        return normal_impact(fl.vr_minus, fl.vn_minus, s_dot, self.e)

    def edge_pose(self, phase, edge):
        angle, zero = Wedge.edge_pose(self, phase, edge)
        if self.law.autonomous:
            return angle, zero
        return angle, self.law.amplitude * jnp.sin(phase) + zero


class _RotationalFields(NamedTuple):
    theta: Array
    e: Array
    amplitude: Array
    omega: Array
    g: Array
    phi_right: Array
    phi_left: Array


class RotationalWedge(_RotationalFields, Wedge):
    """Small-amplitude rotational wedge of Section V / Appendix I (eqs. (59)-(64)).

    Each edge rotates about the vertex O by ``mu(t) = amplitude (sin(omega t) - sin(phi))``
    (eq. (64)), in the sense that pushes the ball, with the offset phase ``phi`` of that edge
    chosen so that ``mu = 0`` at its steady impact. ``phi_right`` and ``phi_left`` are those
    phases in the mirrored convention of :class:`State` (equal for period-one orbits).
    ``amplitude`` is an angle [rad].
    """

    __slots__ = ()
    parameter_units: ClassVar[dict] = {"theta": "rad", "e": "1", "amplitude": "rad", "omega": "rad/s",
                                       "g": "m/s^2", "phi_right": "rad", "phi_left": "rad"}

    @property
    def drive_omega(self):
        return self.omega

    def conservative(self):
        elastic = jnp.asarray(self.e) == 1.0
        return elastic, jnp.zeros_like(elastic)

    def mu(self, phase, edge):
        """Return the rotation ``mu`` (64) of ``edge`` at mirrored ``phase`` [rad]."""
        phi = jnp.where(edge == 0, self.phi_right, self.phi_left)
        return self.amplitude * (jnp.sin(phase) - jnp.sin(phi))

    def impact(self, fl, phase, hit):
        mu = self.mu(phase, hit)  # eq. (64)
        mu_dot = self.amplitude * self.omega * jnp.cos(phase)
        return rotational_impact(fl.vr_minus, fl.vn_minus, fl.r, mu, mu_dot, jnp.tan(self.theta), self.e)

    def tied(self, state: State) -> RotationalWedge:
        """Return the drive whose offsets (64) put ``mu = 0`` at the impacts of the orbit through ``state``."""
        first = fly(state.vr, state.vn, state.r, jnp.tan(self.theta), self.g)
        phi_left = state.phase + self.omega * first.time + jnp.pi
        return self._replace(phi_right=state.phase, phi_left=phi_left)

    def edge_pose(self, phase, edge):
        zero = jnp.zeros_like(jnp.asarray(phase) + self.theta)
        return self.theta - self.mu(phase, jnp.asarray(edge)) + zero, zero


class _BallFields(NamedTuple):
    e: Array
    amplitude: Array
    omega: Array
    g: Array


class BouncingBall(_BallFields, Model):
    """Holmes' ball on a table vibrating as ``amplitude sin(omega t)`` (small amplitude).

    State :class:`BallState` ``(v, phase)``: the upward velocity after an impact and ``omega t`` at
    that impact. ``amplitude`` [m].
    """

    __slots__ = ()
    state_type: ClassVar[type] = BallState
    angle_coordinates: ClassVar[tuple[int, ...]] = (1,)
    parameter_units: ClassVar[dict] = {"e": "1", "amplitude": "m", "omega": "rad/s", "g": "m/s^2"}

    @property
    def drive_omega(self):
        return self.omega

    def conservative(self):
        elastic = jnp.asarray(self.e) == 1.0
        return elastic, jnp.zeros_like(elastic)

    def step_with_reason(self, state: BallState, edge=0):
        """One impact of Holmes' small-amplitude map: flight ``2 v / g``, then
        ``v' = e v + (1 + e) amplitude omega cos(phase')``. ``edge`` is ignored."""
        del edge
        time = 2.0 * state.v / self.g
        phase = state.phase + self.omega * time
        v = self.e * state.v + (1.0 + self.e) * self.amplitude * self.omega * jnp.cos(phase)
        reason = first_reason(
            (~(jnp.isfinite(state.v) & jnp.isfinite(state.phase)), Reason.NOT_FINITE),
            (state.v <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
            (~(v > 0.0), Reason.NOT_LEAVING),
        )
        nxt, time = _mask(BallState(v, phase), time, reason)
        return nxt, time, reason

    def state_scale(self, state: BallState):
        """Return ``(|v|, 1)``: the velocity scale and radians."""
        v = jnp.abs(state.v)
        return v, jnp.ones_like(v)


def as_array(x) -> Array:
    """Return ``x`` as a floating JAX array of the default float dtype."""
    return jnp.asarray(x, dtype=jnp.result_type(float))


def strongly_typed(args: tuple) -> tuple:
    """Return ``args`` with each Python number (and weakly typed JAX scalar) as an array of the dtype it computes in.

    A jitted function compiles once per argument signature, and the signature tells a Python
    float (weakly typed) from a float64 array: ``kernel(theta, 0.5, ...)`` and then
    ``kernel(theta, np.float64(0.5), ...)`` would compile the same program twice. The dtype is
    the one JAX's promotion gives the weak numbers among the other arguments
    (:func:`jax.numpy.result_type` of them all: float64 for Python floats alone under x64, float32
    beside float32 arrays), so no value and no promotion changes. NumPy scalars, arrays and
    tracers pass through as they are.
    """
    def weak(a):
        return type(a) in (int, float) or (isinstance(a, jax.Array) and not isinstance(a, jax.core.Tracer)
                                            and a.weak_type)

    if not any(weak(a) for a in args):
        return tuple(args)
    dtype = jnp.result_type(*args)
    # A Python number becomes what a NumPy scalar of that dtype is to jit: one cache entry for both.
    return tuple((np.asarray(a, dtype) if type(a) in (int, float) else jnp.asarray(a, dtype)) if weak(a) else a
                 for a in args)


class StronglyTyped:
    """A jitted function called with :func:`strongly_typed` arguments: one compilation per shape and dtype.

    Every other attribute (``lower``, ``trace``, ...) is the jitted function's.
    """

    def __init__(self, jitted):
        self._jitted = jitted
        functools.update_wrapper(self, jitted)

    def __call__(self, *args):
        return self._jitted(*strongly_typed(args))

    def __getattr__(self, name):
        if name == "_jitted":  # not set yet (a copy or an unpickling in progress): no recursion
            raise AttributeError(name)
        return getattr(self._jitted, name)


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
