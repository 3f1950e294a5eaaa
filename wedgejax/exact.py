"""The exact rotational wedge: the edges keep rotating while the ball flies (no small-angle assumption).

Section V of the paper keeps the flight map of the *fixed* wedge and rotates only the impact frame
(the "small-amplitude" assumption of Fig. 6, right); relaxing it "leads to an implicit billiard map
that is much more complicated to solve" (Section VI-A). This module solves that implicit map,
exactly and differentiably.

Model
-----
* The edges are rays from the vertex O. Each is at the angle ``theta - mu(t)`` from the vertical,
  ``mu`` being its rotation in the sense that pushes the ball (towards the bisector), with the drive
  of eq. (64), ``mu(t) = A (sin(phase) - sin(phi_edge))``, in the mirrored phase of
  :class:`~wedgejax.params.State`: both edges turn in the same sense ("Wiper"), so the left edge seen
  in the mirror moves like the right one half a drive period later. ``phi_edge`` is the steady
  impact phase of that edge, so that ``mu = 0`` at its steady impact. Each edge sweeps the angles
  ``theta + A sin(phi_edge) -/+ A``.
* Between impacts the ball flies a parabola under gravity while both edges move. The next impact is
  the first time after the last one at which the ball meets a moving edge on its ray (r > 0). It is
  found by :func:`_search`: bracketed by the times at which the parabola crosses the innermost and
  outermost positions that edge can reach, sampled with a certified bound on the second derivative
  of the ball-edge distance (so that no earlier crossing or grazing can hide between samples), and
  polished by safeguarded Newton/bisection. The edge just left is checked the same way (the ball
  must not fall back on it first); a flight that cannot be certified is reported, never guessed.
* The impact is Newton's restitution law on the velocity relative to the edge's material point at
  the impact point (``r mu_dot`` along the edge's normal), frictionless: the rule (63) of
  :func:`wedgejax.impact.rotational_impact`, now applied at the true impact position and angle.
* The impact time is an implicit function of the state; its derivatives come from the implicit
  function theorem on the impact-time equation (:func:`_attach`), not from differentiating the
  search, so ``jax.jacfwd`` of the map is its exact Jacobian.

State
-----
The state is that of the core (:class:`~wedgejax.params.State`, mirrored onto the right edge):
``vr, vn`` are the post-impact velocity components along the *fixed* edge direction (angle
``theta``) and its inward normal, scaled by ``cos(theta)`` and ``sin(theta)``; ``r`` is the distance of
the impact point from O divided by ``cos(theta)`` (the point lies on the edge at its true angle
``theta - mu(phase)``); ``phase`` is the mirrored drive phase. At an impact with ``mu = 0`` -- every
steady impact of the orbits of (64) -- this is exactly the small-amplitude model's state, so both
maps, their orbits and their Jacobians are compared coordinate by coordinate.

Result codes
------------
Beyond the core's codes the exact model needs three: an edge that would pass the vertical or the
horizontal, a steady impact that is not the ball's first crossing of a moving edge, and a flight
whose first crossing cannot be certified (grazing). They are taken from
:class:`~wedgejax.reasons.Reason` when it defines ``EDGE_OUT_OF_RANGE``, ``EARLIER_CROSSING`` and
``GRAZING``, and fall back to ``NO_SOLUTION`` otherwise.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from . import registry
from .compiled import compiled
from .impact import rotational_impact
from .newton import wrap_angle
from .orbits import Orbit, _masked, rotational_orbit
from .params import STANDARD_GRAVITY, TWO_PI, RotationalWedge, State, as_array
from .precision import is_double
from .reasons import Reason

# Codes of the exact model (see the module docstring): the core's own where it defines them.
EDGE_OUT_OF_RANGE = getattr(Reason, "EDGE_OUT_OF_RANGE", Reason.NO_SOLUTION)
EARLIER_CROSSING = getattr(Reason, "EARLIER_CROSSING", Reason.NO_SOLUTION)
GRAZING = getattr(Reason, "GRAZING", Reason.NO_SOLUTION)

# Most certified marching steps per edge and flight (see _march); a flight that needs more is
# reported as grazing. Flights of the orbits of Fig. 7 need 5 to 18 (both edges together).
MARCH_STEPS = 100


class ExactWedge(RotationalWedge):
    """Parameters of the exact rotational wedge: the leaves of :class:`~wedgejax.params.RotationalWedge`.

    ``theta``: edge angle from the vertical at rest [rad]; ``e``: coefficient of restitution;
    ``amplitude``: rotation amplitude ``A`` [rad]; ``omega`` [rad/s]; ``g`` [m/s^2]; ``phi_right``,
    ``phi_left``: the offsets of (64) in the mirrored phase convention (the steady impact phases).
    Only the map differs (the edges keep moving during the flight); the drive, the tied offsets,
    the drawn edges and the conservation structure are the rotational wedge's.
    """

    __slots__ = ()

    def step_with_reason(self, state: State, edge=0):
        out = exact_step_parts(state, self, edge)
        bad = out.reason != Reason.OK
        masked = State(*(jnp.where(bad, jnp.nan, v) for v in out.state))
        return masked, jnp.where(bad, jnp.nan, out.time), out.reason

    def tied(self, state: State) -> ExactWedge:
        """Return ``self``: the exact flight depends on the offsets, so tying them to an orbit is an
        implicit equation, solved together with the orbit by :func:`exact_orbit` (``_newton_tied``)."""
        del state
        return self

    def impact_angle(self, state: State, edge=0):
        """Return ``theta - mu`` (64): the impacts happen on the moving edge at its true angle."""
        return self.theta - self.mu(state.phase, jnp.asarray(edge))


def edge_angle_range(params: ExactWedge):
    """Return ``(lowest, highest)`` angle from the vertical reached by either edge [rad].

    Each edge sweeps ``theta + A sin(phi_edge) -/+ A`` (eq. (64) with the offsets of the steady
    impacts). The model needs both within ``(0, pi/2)``: an edge must not pass the vertical (the two
    edges would cross) nor the horizontal.
    """
    a = params.amplitude
    s_r, s_l = jnp.sin(params.phi_right), jnp.sin(params.phi_left)
    lo = params.theta + a * (jnp.minimum(s_r, s_l) - 1.0)
    hi = params.theta + a * (jnp.maximum(s_r, s_l) + 1.0)
    return lo, hi


def edges_in_range(params: ExactWedge) -> Array:
    """Return True where both edges stay strictly between the vertical and the horizontal."""
    lo, hi = edge_angle_range(params)
    return (lo > 0.0) & (hi < 0.5 * jnp.pi)


# ----------------------------------------------------------------------------------------
# The flight, in the mirrored frame where the ball has just left the right edge.
# ----------------------------------------------------------------------------------------


class _Flight(NamedTuple):
    """Cartesian data of one flight (x right, y up, origin at the vertex), mirrored onto the right edge.

    The ball leaves the right edge at ``(px, py)`` with velocity ``(vx, vy)`` at drive ``phase``; the
    edge just left has offset ``phi_same``, the other (left) edge ``phi_other``.
    """

    px: Array
    py: Array
    vx: Array
    vy: Array
    phase: Array
    theta: Array
    amplitude: Array
    omega: Array
    g: Array
    phi_same: Array
    phi_other: Array


def _ball(tau, f: _Flight):
    x = f.px + f.vx * tau
    y = f.py + f.vy * tau - 0.5 * f.g * tau**2
    return x, y, f.vx + 0.0 * tau, f.vy - f.g * tau


def _beta_other(tau, f: _Flight):
    # The left edge pushes with mu = A (sin(phase + omega tau + pi) - sin(phi_other)); its angle from
    # the vertical is theta - mu.
    return f.theta + f.amplitude * (jnp.sin(f.phase + f.omega * tau) + jnp.sin(f.phi_other))


def _beta_same(tau, f: _Flight):
    return f.theta - f.amplitude * (jnp.sin(f.phase + f.omega * tau) - jnp.sin(f.phi_same))


def _h_other(tau, f: _Flight):
    """Signed distance [m] of the ball from the left edge's line, positive inside the wedge."""
    x, y, _, _ = _ball(tau, f)
    b = _beta_other(tau, f)
    return x * jnp.cos(b) + y * jnp.sin(b)


def _dh_other(tau, f: _Flight):
    """Time derivative of :func:`_h_other`: the ball's normal velocity relative to the moving edge."""
    x, y, vx, vy = _ball(tau, f)
    b = _beta_other(tau, f)
    b_dot = f.amplitude * f.omega * jnp.cos(f.phase + f.omega * tau)
    return vx * jnp.cos(b) + vy * jnp.sin(b) + b_dot * (-x * jnp.sin(b) + y * jnp.cos(b))


def _h_same(tau, f: _Flight):
    """Signed distance [m] of the ball from the right edge's (the edge just left) line."""
    x, y, _, _ = _ball(tau, f)
    b = _beta_same(tau, f)
    return -x * jnp.cos(b) + y * jnp.sin(b)


def _dh_same(tau, f: _Flight):
    x, y, vx, vy = _ball(tau, f)
    b = _beta_same(tau, f)
    b_dot = -f.amplitude * f.omega * jnp.cos(f.phase + f.omega * tau)
    return -vx * jnp.cos(b) + vy * jnp.sin(b) + b_dot * (x * jnp.sin(b) + y * jnp.cos(b))


def _h_dh_other(tau, f: _Flight, sin_phi_other=None):
    """Return ``(_h_other, _dh_other)`` at ``tau`` with their sines and cosines computed once (the same values).

    ``sin_phi_other``: ``sin(f.phi_other)`` where the caller has it (a march: once, not per step).
    """
    s_o = jnp.sin(f.phi_other) if sin_phi_other is None else sin_phi_other
    x, y, vx, vy = _ball(tau, f)
    ph = f.phase + f.omega * tau
    b = f.theta + f.amplitude * (jnp.sin(ph) + s_o)
    cb, sb = jnp.cos(b), jnp.sin(b)
    b_dot = f.amplitude * f.omega * jnp.cos(ph)
    return x * cb + y * sb, vx * cb + vy * sb + b_dot * (-x * sb + y * cb)


def _h_dh_same(tau, f: _Flight, sin_phi_same=None):
    """Return ``(_h_same, _dh_same)`` at ``tau``, sharing their sines and cosines (see :func:`_h_dh_other`)."""
    s_s = jnp.sin(f.phi_same) if sin_phi_same is None else sin_phi_same
    x, y, vx, vy = _ball(tau, f)
    ph = f.phase + f.omega * tau
    b = f.theta - f.amplitude * (jnp.sin(ph) - s_s)
    cb, sb = jnp.cos(b), jnp.sin(b)
    b_dot = -f.amplitude * f.omega * jnp.cos(ph)
    return -x * cb + y * sb, -vx * cb + vy * sb + b_dot * (x * sb + y * cb)


def _line_crossing(f: _Flight, beta):
    """Return the first time > 0 at which the parabola crosses the fixed left line at angle ``beta``.

    The signed distance ``c + b tau - (g sin(beta)/2) tau^2`` starts positive, so there is exactly one
    positive root; the two forms avoid cancellation.
    """
    c = f.px * jnp.cos(beta) + f.py * jnp.sin(beta)
    b = f.vx * jnp.cos(beta) + f.vy * jnp.sin(beta)
    a = 0.5 * f.g * jnp.sin(beta)
    sq = jnp.sqrt(b * b + 4.0 * a * c)
    return jnp.where(b > 0.0, (b + sq) / (2.0 * a), 2.0 * c / (sq - b))


def _curvature_bound(f: _Flight, t_a, t_b):
    """Return a bound on ``|d^2 h / d tau^2|`` over ``[t_a, t_b]`` for the distance to either moving edge [m/s^2].

    With ``h = p . n(beta(t))``: ``h'' = p'' . n + 2 beta' p' . d + beta'' p . d - beta'^2 h``, and
    ``|beta'| <= A omega``, ``|beta''| <= A omega^2``, ``|p . d|, |h| <= |p|``. The speed is largest at an
    end of the interval (``|v|^2`` is convex in time) and ``|p| <= |p(t_a)| + speed (t_b - t_a)``.
    """
    xa, ya, vxa, vya = _ball(t_a, f)
    _, _, vxb, vyb = _ball(t_b, f)
    speed = jnp.maximum(jnp.hypot(vxa, vya), jnp.hypot(vxb, vyb))
    reach = jnp.hypot(xa, ya) + speed * (t_b - t_a)
    aw = f.amplitude * f.omega
    return f.g + 2.0 * aw * speed + (aw * f.omega + aw**2) * reach


# Relative tolerance under which the ball's normal velocity relative to the edge just left counts
# as zero (a plastic impact, e = 0): some 10^4 ulps of the flight's speed scale.
CONTACT_TOLERANCE = 1e-11


class _Separation(NamedTuple):
    """How the ball leaves the edge it has just hit (the edge ``_h_same`` of the flight)."""

    speed: Array  # w0 = h'(0): relative normal velocity [m/s] (e times the approach speed)
    acceleration: Array  # a0 = h''(0): relative normal acceleration of the free ball [m/s^2]
    contact: Array  # |w0| is zero to rounding (a plastic impact): a0 decides
    leaving: Array  # w0 > 0, or contact and a0 > 0: the ball separates at once


def _separation(f: _Flight) -> _Separation:
    """Return how the ball leaves the edge just hit: to first order by ``w0``, at contact by ``a0``.

    ``a0 = h''(0)`` (the expression of :func:`_curvature_bound` with ``h = 0``): gravity's pull
    towards the edge ``-g sin(beta)``, minus the edge's own normal acceleration at the contact point
    (``r mu_ddot``: away from the ball when the edge decelerates), plus the Coriolis term
    ``2 beta' p' . d``. After a plastic impact (``e = 0``: ``w0 = 0``) a contact force would have to
    pull to keep the ball on the edge when ``a0 > 0``, so the ball flies off at once; when ``a0 < 0``
    the ball stays on the edge, a contact phase that the map does not model (``NOT_LEAVING``).
    """
    zero = jnp.zeros_like(f.px)
    w0, a0 = jax.jvp(lambda t: _dh_same(t, f), (zero,), (jnp.ones_like(zero),))
    scale = jnp.hypot(f.vx, f.vy) + f.amplitude * f.omega * jnp.hypot(f.px, f.py)
    contact = jnp.abs(w0) <= CONTACT_TOLERANCE * scale
    return _Separation(w0, a0, contact, jnp.where(contact, a0 > 0.0, w0 > 0.0))


def _jerk_bound(f: _Flight, t_a, t_b):
    """Return a bound on ``|d^3 h / d tau^3|`` over ``[t_a, t_b]`` for either moving edge [m/s^3].

    With ``h = p . n(beta)`` and ``p''' = 0``: ``h''' = 3 p'' . (n o beta)' + 3 p' . (n o beta)''
    + p . (n o beta)'''``, where ``(n o beta)' = beta' n1``, ``(n o beta)'' = beta'' n1 + beta'^2 n2``
    and ``(n o beta)''' = beta''' n1 + 3 beta' beta'' n2 + beta'^3 n3`` (the ``n_k`` unit vectors),
    with ``|beta^(k)| <= A omega^k``. Speed and reach as in :func:`_curvature_bound`.
    """
    xa, ya, vxa, vya = _ball(t_a, f)
    _, _, vxb, vyb = _ball(t_b, f)
    speed = jnp.maximum(jnp.hypot(vxa, vya), jnp.hypot(vxb, vyb))
    reach = jnp.hypot(xa, ya) + speed * (t_b - t_a)
    aw, w = f.amplitude * f.omega, f.omega
    return 3.0 * f.g * aw + 3.0 * speed * (aw * w + aw**2) + reach * (aw * w**2 + 3.0 * aw**2 * w + aw**3)


def _contact_clearance(f: _Flight, sep: _Separation, t_end):
    """Return a time in ``[0, t_end]`` before which the ball is certainly off the edge it left (``h > 0``).

    Taylor from ``h(0) = 0`` (the ball starts on the edge): ``h(s) >= w0 s + a0 s^2 / 2 - M3 s^3 / 6``
    with ``M3`` from :func:`_jerk_bound` over ``[0, t_end]``: half the bound's positive root (``w0``
    taken as 0 where rounding made it negative). 0 where the ball does not leave.
    """
    zero = jnp.zeros_like(t_end)
    c0 = jnp.maximum(sep.speed, 0.0)
    c1 = 0.5 * sep.acceleration
    c2 = jnp.maximum(_jerk_bound(f, zero, t_end) / 6.0, jnp.finfo(t_end.dtype).tiny)
    root = (c1 + jnp.sqrt(c1 * c1 + 4.0 * c2 * c0)) / (2.0 * c2)
    return jnp.where(sep.leaving, 0.5 * root, 0.0)


class _Search(NamedTuple):
    time: Array  # the first impact time on the other edge [s] (not differentiable: see _attach)
    certified: Array  # no crossing can hide before it, and it is not a graze
    same_edge_first: Array  # the ball falls back on the edge it left
    leaving: Array  # the ball leaves the edge just hit (relative normal velocity > 0)
    approach: Array  # relative normal speed towards the other edge at the impact [m/s]
    steps: Array  # marching steps taken (both edges), for the benchmarks


def _march(h, dh, f: _Flight, t_start, t_end, max_steps: int, h_dh=None):
    """March from ``t_start`` (where ``h >= 0``) towards the first root of ``h`` with steps that cannot skip one.

    From ``t`` Taylor's bound ``h(t + s) >= h(t) + h'(t) s - M s^2 / 2`` (``M`` from
    :func:`_curvature_bound` over ``[t, t_end]``) stays positive for ``s < s*``, the positive root of
    the bound, so no root lies in ``[t, t + s*)``. Far from the edge the steps are long; onto a
    transversal root they converge from the left quadratically (``s*`` is then a Newton step that
    never overshoots); at a graze they shrink only linearly and the march runs out of steps.

    Returns ``(t, reached_end, converged, steps)``: ``reached_end`` where no root lies in
    ``[t_start, t_end)``, ``converged`` where ``t`` is a root (to rounding) with none before it (or the
    flight is NaN); neither where ``max_steps`` ran out. ``h_dh(t, f)``, where given, returns
    ``(h, dh)`` together (the same values, their sines and cosines computed once per step).
    """
    h_dh = h_dh or (lambda t, ff: (h(t, ff), dh(t, ff)))
    # The ball's speed at t_end, once: the curvature bound over [t, max(t_end, t)] reads it every step.
    _, _, vx_end, vy_end = _ball(t_end, f)
    speed_end = jnp.hypot(vx_end, vy_end)

    def bound_from(t):
        # _curvature_bound(f, t, max(t_end, t)), its end point's speed read from speed_end.
        xa, ya, vxa, vya = _ball(t, f)
        speed_a = jnp.hypot(vxa, vya)
        speed = jnp.where(t > t_end, speed_a, jnp.maximum(speed_a, speed_end))
        reach = jnp.hypot(xa, ya) + speed * (jnp.maximum(t_end, t) - t)
        aw = f.amplitude * f.omega
        return f.g + 2.0 * aw * speed + (aw * f.omega + aw**2) * reach

    def safe_step(t):
        hv, slope = h_dh(t, f)
        hv = jnp.maximum(hv, 0.0)
        bound = bound_from(t)
        disc = jnp.sqrt(slope * slope + 2.0 * bound * hv)
        # Two forms of the same root, each free of cancellation in its own case.
        grow = (slope + disc) / bound
        shrink = 2.0 * hv / jnp.where(disc - slope > 0.0, disc - slope, 1.0)
        return jnp.where(slope > 0.0, grow, jnp.where(disc - slope > 0.0, shrink, 0.0))

    def status(t, s):
        end = t + s >= t_end
        # A NaN flight (an inadmissible seed under vmap) stops at once instead of holding the batch.
        root = ~end & ((s <= 1e-13 * (1.0 + jnp.abs(t))) | ~jnp.isfinite(t + s))
        return end, root

    def cond(carry):
        _, _, k, end, root = carry
        return jnp.any(~(end | root)) & (k < max_steps)

    def body(carry):
        t, s, k, end, root = carry
        going = ~(end | root)
        t = jnp.where(going, t + s, t)
        s_new = safe_step(t)
        s = jnp.where(going, s_new, s)
        e_new, r_new = status(t, s)
        return t, s, k + 1, end | (going & e_new), root | (going & r_new)

    s0 = safe_step(t_start)
    e0, r0 = status(t_start, s0)
    t, _, k, end, root = jax.lax.while_loop(cond, body, (t_start, s0, jnp.int32(0), e0, r0))
    return t, end, root, k


def _search(f: _Flight, max_steps: int = MARCH_STEPS) -> _Search:
    """Find the next impact time: bracket, certified march, Newton polish; then check the edge just left.

    The left edge's angle stays in ``[beta_in, beta_out] = theta + A sin(phi_other) -/+ A``: before the
    parabola crosses the fixed line ``beta_in`` the ball is inside the wedge whatever the edge does,
    and once it has crossed ``beta_out`` it is outside, so the first impact lies in that window; the
    march (:func:`_march`) starts at its beginning and stops on the first root. Two Newton steps polish
    the root to rounding. The edge just left is marched over ``(0, tau]`` from its own start
    (``h = 0`` with slope ``w0 > 0``). Where a march cannot finish (a graze, or a flight that the bound
    cannot resolve in ``max_steps``) or the ball meets the edge with no relative normal velocity,
    ``certified`` is False and the step is reported, never guessed.
    """
    s_o = jnp.sin(f.phi_other)
    t_in = _line_crossing(f, f.theta + f.amplitude * (s_o - 1.0))
    t_out = _line_crossing(f, f.theta + f.amplitude * (s_o + 1.0))
    other = functools.partial(_h_dh_other, sin_phi_other=s_o)
    t_hit, _, found, k_other = _march(_h_other, _dh_other, f, t_in, t_out, max_steps, other)
    tau = t_hit
    for _ in range(2):
        hv, slope = other(tau, f)
        tau = tau - hv / slope
    tau = jnp.where(jnp.abs(tau - t_hit) <= 1e-9 * (1.0 + t_hit), tau, t_hit)
    approach = -other(tau, f)[1]

    # The edge just left: the ball leaves it at relative normal speed w0 (e times the approach);
    # after a plastic impact (w0 = 0 to rounding, "contact") it separates iff the relative normal
    # acceleration a0 is positive, and the march starts where the third-order bound certifies h > 0.
    sep = _separation(f)
    t_start = jnp.where(sep.contact, jnp.minimum(_contact_clearance(f, sep, tau), tau), 0.0)
    same = functools.partial(_h_dh_same, sin_phi_same=jnp.sin(f.phi_same))
    t_back, clear, back, k_same = _march(_h_same, _dh_same, f, t_start, tau, max_steps, same)

    # A root at which the ball meets the edge with (almost) no relative normal velocity is a graze,
    # on either edge: the march converges onto a tangency too (linearly), so say so.
    _, _, vx, vy = _ball(tau, f)
    scale = jnp.hypot(vx, vy) + f.amplitude * f.omega * jnp.hypot(f.px, f.py)
    transversal = approach > 1e-9 * scale
    back_transversal = -_dh_same(t_back, f) > 1e-9 * scale
    certified = found & transversal & (clear | (back & back_transversal))
    return _Search(tau, certified, back & back_transversal, sep.leaving, approach, k_other + k_same)


@jax.custom_jvp
def _attach(tau, f: _Flight):
    """Return ``tau`` (a root of ``_h_other(tau, f) = 0``), differentiable in ``f`` by the implicit function theorem."""
    return tau


@_attach.defjvp
def _attach_jvp(primals, tangents):
    # d tau = -(dh/df . df) / (dh/dtau): one linear solve, exact whatever the search did. The
    # tangent of tau itself is ignored: tau came from the (stopped) search.
    tau, f = primals
    _, df = tangents
    _, dh = jax.jvp(lambda ff: _h_other(tau, ff), (f,), (df,))
    return tau, -dh / _dh_other(tau, f)


def _flight_of(state: State, params: ExactWedge, edge) -> _Flight:
    """Return the Cartesian flight data of the ball leaving ``state`` (mirrored onto the right edge)."""
    edge = jnp.asarray(edge)
    theta = params.theta
    c, s = jnp.cos(theta), jnp.sin(theta)
    phi_same = jnp.where(edge == 0, params.phi_right, params.phi_left)
    phi_other = jnp.where(edge == 0, params.phi_left, params.phi_right)
    beta0 = theta - params.amplitude * (jnp.sin(state.phase) - jnp.sin(phi_same))
    dist = state.r * c  # true distance from the vertex
    # Velocity from its components along the fixed edge (sin, cos) and inward normal (-cos, sin).
    vx = state.vr * c * s - state.vn * s * c
    vy = state.vr * c * c + state.vn * s * s
    bcast = jnp.broadcast_arrays(dist, state.vr, state.vn, state.phase, theta, params.amplitude, params.omega,
                                 params.g, phi_same, phi_other, params.e)
    dist, _, _, phase, theta, amplitude, omega, g, phi_same, phi_other, _ = bcast
    vx, vy = jnp.broadcast_to(vx, dist.shape), jnp.broadcast_to(vy, dist.shape)
    return _Flight(dist * jnp.sin(beta0), dist * jnp.cos(beta0), vx, vy, phase, theta, amplitude, omega, g,
                   phi_same, phi_other)


class ExactStep(NamedTuple):
    """One step of the exact map before masking: next state, flight time, reason, and diagnostics."""

    state: State
    time: Array
    reason: Array
    leaving_speed: Array  # ball's normal velocity relative to the edge hit, after the impact (e x approach) [m/s]
    approach_speed: Array  # ball's normal velocity towards the edge hit, relative to it, before the impact [m/s]
    mu: Array  # rotation of the edge hit at the impact [rad]


@jax.jit
def exact_step_parts(state: State, params: ExactWedge, edge=0) -> ExactStep:
    """Return the unmasked exact step and its diagnostics (see :func:`exact_step`).

    Jitted here (``edge`` traced) so that eager callers -- ``jax.jacfwd`` of the map outside ``jit``,
    the command line -- compile the search once, not at every call; inside ``jit`` it inlines.
    """
    return _finish(state, params, edge, _find(state, params, edge))


def _find(state: State, params: ExactWedge, edge) -> _Search:
    """Return the certified search (:func:`_search`) of the flight leaving ``state``: no derivatives flow through it."""
    return _search(jax.tree_util.tree_map(jax.lax.stop_gradient, _flight_of(state, params, edge)))


def _finish(state: State, params: ExactWedge, edge, found: _Search) -> ExactStep:
    """Return the exact step given its search ``found`` (:func:`_find` of the same ``state, params, edge``).

    The differentiable part of :func:`exact_step_parts`: the impact time is ``found.time`` with its
    implicit derivative (:func:`_attach`), then the impact and the codes. Straight-line code (no
    loops), so ``jax.jvp`` columns of it share their primal (the fused atlas kernel's Jacobian).
    """
    nxt, tau, mu = _impact_state(state, params, edge, found.time)
    vr, vn, r = nxt.vr, nxt.vn, nxt.r

    inputs_finite = jnp.isfinite(state.vr) & jnp.isfinite(state.vn) & jnp.isfinite(state.r) & jnp.isfinite(
        state.phase)
    outputs_finite = jnp.isfinite(vr) & jnp.isfinite(vn) & jnp.isfinite(r) & jnp.isfinite(tau)
    leaving = params.e * found.approach  # relative normal speed after the impact (restitution)
    # Whether the ball leaves the edge it now hits: by its speed, or (plastic impact, e = 0) by the
    # sign of its relative normal acceleration there, as the next step will ask (_separation).
    after = _separation(_flight_of(nxt, params, 1 - jnp.asarray(edge)))
    leaves = jnp.where(after.contact, after.acceleration > 0.0, leaving > 0.0)
    reason = jnp.full(jnp.shape(tau), jnp.int32(Reason.OK))
    for bad, code in reversed((
        (~inputs_finite, Reason.NOT_FINITE),
        (~edges_in_range(params), EDGE_OUT_OF_RANGE),
        (~(state.r > 0.0), Reason.NONPOSITIVE_POSITION),
        (~found.leaving, Reason.NOT_LEAVING),
        (found.same_edge_first, Reason.SAME_EDGE_FIRST),
        (~found.certified, GRAZING),
        (~(tau > 0.0), Reason.NONPOSITIVE_FLIGHT_TIME),
        (~(r > 0.0), Reason.NONPOSITIVE_POSITION),
        (~leaves, Reason.NOT_LEAVING),
        (~outputs_finite, Reason.NOT_FINITE),
    )):
        reason = jnp.where(bad, jnp.int32(code), reason)
    return ExactStep(nxt, tau, reason, leaving, found.approach, mu)


def _impact_state(state: State, params: ExactWedge, edge, time, store=None):
    """Return ``(next state, tau, mu)`` of the step whose impact time is ``time`` (a root of the search), differentiably.

    ``tau`` carries the implicit derivative of the impact time (:func:`_attach`). The composition of
    :func:`_flight_of`, :func:`_impact_ball` and :func:`_impact_of_ball` (the fused atlas kernel
    pushes its Jacobian's columns through them one stage at a time). ``store``, when given, is
    applied to the flight and to the ball at the impact; it changes no value.
    """
    store = store or (lambda *xs: xs)
    f, = store(_flight_of(state, params, edge))
    ball = store(*_impact_ball(f, time))
    return _impact_of_ball(f.phase, *ball, params)


def _impact_ball(f: _Flight, time):
    """Return ``(x, y, vx, vy, beta, tau)``: the ball and the angle of the edge hit at the impact time ``time``.

    ``tau`` is ``time`` with the implicit derivative of the impact time (:func:`_attach`).
    """
    tau = _attach(time, f)
    x, y, vx, vy = _ball(tau, f)
    return x, y, vx, vy, _beta_other(tau, f), tau


def _impact_of_ball(phase0, x, y, vx, vy, beta, tau, params: ExactWedge):
    """Return ``(next state, tau, mu)`` from the ball at the impact (:func:`_impact_ball`); ``phase0``: the flight's phase."""
    # Mirror onto the right edge (x -> -x): the left edge at angle beta becomes the right one.
    xm, vxm = -x, -vx
    theta = params.theta
    c, s, alpha = jnp.cos(theta), jnp.sin(theta), jnp.tan(theta)
    vr_minus = (vxm * s + vy * c) / c
    vn_component = (-vxm * c + vy * s) / s  # < 0 towards the fixed edge
    dist = xm * jnp.sin(beta) + y * jnp.cos(beta)  # along the edge: > 0 on the ray
    r = dist / c
    phase = phase0 + params.omega * tau + jnp.pi  # mirrored onto the edge now hit
    mu = theta - beta
    mu_dot = params.amplitude * params.omega * jnp.cos(phase)
    vr, vn = rotational_impact(vr_minus, -vn_component, r, mu, mu_dot, alpha, params.e)
    nxt = State(vr, vn, r, phase)
    return nxt, tau, mu


def exact_step(state: State, params: ExactWedge, edge=0) -> tuple[State, Array]:
    """Return the next post-impact state and the flight time of the exact rotational wedge.

    The ball leaves ``state`` (post-impact, on edge ``edge``, mirrored onto the right edge) on a
    parabola while both edges rotate as in (64); the next impact is the first meeting with the other
    edge and follows Newton's restitution law relative to the edge's material point (63). NaN where
    the flight is inadmissible (:func:`exact_step_reason` says why). Differentiable: the impact time
    carries its implicit derivative.
    """
    nxt, time, _ = params.step_with_reason(state, edge)
    return nxt, time


def exact_step_reason(state: State, params: ExactWedge, edge=0) -> Array:
    """Return the :class:`~wedgejax.reasons.Reason` code of one exact step (OK where admissible)."""
    return exact_step_parts(state, params, edge).reason


@compiled("k", "edge")
def iterate_exact(state: State, params: ExactWedge, k: int, edge=0):
    """Apply ``k`` exact impacts and return ``(state, flight_times (..., k))`` (as :func:`wedgejax.models.iterate`)."""
    times = []
    for j in range(k):
        state, t = exact_step(state, params, (edge + j) % 2)
        times.append(t)
    return state, jnp.stack(times, axis=-1)


# ----------------------------------------------------------------------------------------
# Periodic orbits: Newton on the exact return map, drive offsets tied to the orbit.
# ----------------------------------------------------------------------------------------


def _tie(params: ExactWedge, y: Array, k: int) -> ExactWedge:
    """Return parameters whose offsets put ``mu = 0`` at the candidate orbit's impacts.

    Period one: both impacts are at the same mirrored phase, ``y[3]``. Period two: the right impact at
    ``y[3]`` and the left one at the extra unknown ``y[4]``.
    """
    if k == 1:
        return params._replace(phi_right=y[3], phi_left=y[3])
    return params._replace(phi_right=y[3], phi_left=y[4])


def _residual_parts(y: Array, params: ExactWedge, k: int):
    """Return ``(residual, reason, flight_times)`` of the tied period-``k`` problem at ``y``.

    The residual is NaN where a flight is inadmissible, so that Newton cannot settle there.
    """
    if k not in (1, 2):
        raise ValueError(f"period {k}: the exact model has orbits of period one and two")
    p = _tie(params, y, k)
    state = State.from_vector(y[:4])
    codes, times, first = [], [], None
    for j in range(k):
        out = exact_step_parts(state, p, j % 2)
        codes.append(out.reason)
        times.append(out.time)
        state = out.state
        first = state if first is None else first
    diff = state.vector() - y[:4]
    diff = diff.at[3].set(wrap_angle(diff[3]))
    if k == 2:
        diff = jnp.concatenate([diff, wrap_angle(first.phase - y[4])[None]])
    code = _first_code(codes)
    return jnp.where(code == Reason.OK, diff, jnp.nan), code, jnp.stack(times, -1)


def exact_orbit_residual(y: Array, params: ExactWedge, k: int) -> Array:
    """Return the residual of the period-``k`` orbit with tied offsets (zero on an orbit).

    ``y = (vr, vn, r, phase)`` for ``k = 1``; ``(vr, vn, r, phase, phi_left)`` for ``k = 2``, where the
    last equation asks that the left impact happen at the phase ``phi_left`` (so ``mu = 0`` there).
    """
    return _residual_parts(y, params, k)[0]


def _first_code(codes):
    code = jnp.int32(Reason.OK)
    for c in reversed(codes):
        code = jnp.where(c != Reason.OK, c, code)
    return code


class _Solve(NamedTuple):
    converged: Array
    reason: Array  # of the flights at the solution
    flight_times: Array  # at the solution (not differentiable)
    seed_reason: Array  # of the flights from the seed
    seed_flight_times: Array


def _newton_tied(params: ExactWedge, y0: Array, k: int, tol: float, max_steps: int = 30):
    """Solve the tied orbit equations by Newton; return ``(y, _Solve)``, ``y`` differentiable by the IFT.

    One ``jacfwd`` per iteration gives the residual, its Jacobian and the flights' codes and times
    together, in a do-while loop: the exact step is costly to compile, so it appears once in the
    program, not six times as with :func:`wedgejax.newton.newton`. The iterations run inside
    ``jax.lax.custom_root``: derivatives of the root in the parameters come from one linear solve at
    the root.
    """

    def residual(y):
        return _residual_parts(y, params, k)[0]

    def evaluate(y):
        def with_aux(z):
            r, code, times = _residual_parts(z, params, k)
            return r, (r, code, times)

        jac, (r, code, times) = jax.jacfwd(with_aux, has_aux=True)(y)
        err = jnp.max(jnp.abs(r)) / (1.0 + jnp.max(jnp.abs(y)))
        return jac, r, code, times, jnp.where(jnp.isfinite(err), err, jnp.inf)

    def solve(_, y_init):
        # A do-while loop: each pass applies the pending step, then evaluates once, so the step is
        # compiled once. The first pass (no pending step) records the seed's flights.
        zero_jac = jnp.zeros((y_init.size, y_init.size), y_init.dtype)
        nan_times = jnp.full((k,), jnp.nan, y_init.dtype)

        def cond(c):
            *_, err, i = c
            return (i == 0) | ((i <= max_steps) & (err > tol) & jnp.isfinite(err))

        def body(c):
            y, jac, r, _, _, seed_code, seed_times, _, i = c
            dy = jnp.where(i == 0, jnp.zeros_like(y), jnp.linalg.solve(jac, r))
            ok = jnp.all(jnp.isfinite(dy))
            y = jnp.where(ok, y - dy, y)
            jac, r, code, times, err = evaluate(y)
            seed_code = jnp.where(i == 0, code, seed_code)
            seed_times = jnp.where(i == 0, times, seed_times)
            return y, jac, r, code, times, seed_code, seed_times, jnp.where(ok, err, jnp.inf), i + 1

        init = (y_init, zero_jac, jnp.zeros_like(y_init), jnp.int32(Reason.OK), nan_times, jnp.int32(Reason.OK),
                nan_times, jnp.asarray(jnp.inf, y_init.dtype), jnp.int32(0))
        y, _, _, code_n, times_n, seed_code, seed_times, err_n, _ = jax.lax.while_loop(cond, body, init)
        # The aux outputs travel as floats: custom_root's JVP rule mishandles integer ones.
        as_float = lambda x: jnp.asarray(x, y.dtype)  # noqa: E731
        return y, _Solve(as_float(err_n <= tol), as_float(code_n), times_n, as_float(seed_code), seed_times)

    def tangent_solve(g, y):
        return jnp.linalg.solve(jax.jacfwd(g)(y), y)

    return jax.lax.custom_root(residual, y0, solve, tangent_solve, has_aux=True)


@compiled("k")
def find_exact_orbit(params: ExactWedge, seed: State, k: int, tol: float = 1e-11) -> Orbit:
    """Return the period-``k`` orbit of the exact map nearest ``seed``, by Newton with tied offsets.

    The drive offsets of (64) follow the candidate (``mu = 0`` at every impact, as the paper's
    actuation law asks); the offsets in ``params`` are ignored except ``phi_left`` as the seed of the
    left phase when ``k = 2``. The state is differentiable in the parameters (implicit function
    theorem); the flight times are not. ``NOT_CONVERGED`` where Newton fails; then NaN.
    """
    return _orbit_from_seed(params, seed, k, tol)[0]


def _orbit_from_seed(params: ExactWedge, seed: State, k: int, tol: float):
    x0 = seed.vector()
    y0 = x0 if k == 1 else jnp.concatenate([x0, jnp.asarray(params.phi_left)[None]])
    y, info = _newton_tied(params, y0, k, tol)
    info = info._replace(converged=info.converged > 0.5, reason=info.reason.astype(jnp.int32),
                         seed_reason=info.seed_reason.astype(jnp.int32))
    y = y.at[3].set(wrap_angle(y[3]))
    if k == 2:
        y = y.at[4].set(wrap_angle(y[4]))
    reason = jnp.where(~info.converged, jnp.int32(Reason.NOT_CONVERGED), info.reason)
    orbit = _masked(State.from_vector(y[:4]), info.flight_times, _tie(params, y, k), reason)
    return orbit, info


@compiled()
def exact_orbit_from_seed(params: ExactWedge, seed: State, seed_flight_times: Array, tol: float = 1e-10) -> Orbit:
    """Return the exact orbit continued from a steady state ``seed`` whose offsets put ``mu = 0`` at its impacts.

    ``seed_flight_times`` (shape ``(..., k)``) are the seed's flight times under the small-amplitude
    assumption. Newton runs with tied offsets from the seed (:func:`find_exact_orbit`); the reason
    is ``EDGE_OUT_OF_RANGE`` where an edge would pass the vertical or the horizontal, and
    ``EARLIER_CROSSING`` where the exact flights from the seed are shorter than the seed's: the ball
    would meet a moving edge before the steady impact (the first crossing is never later, since
    the steady impact is a crossing). A non-admissible flight from the seed gives that flight's code.
    """
    k = seed_flight_times.shape[-1]
    range_ok = edges_in_range(params)
    # An inadmissible seed becomes NaN, which stops Newton (and the flight search) at once.
    seed = State(*(jnp.where(range_ok, v, jnp.nan) for v in seed))
    orbit, info = _orbit_from_seed(params, seed, k, tol)
    earlier = jnp.any(info.seed_flight_times < seed_flight_times * (1.0 - 1e-9), axis=-1)
    seed_code = jnp.where((info.seed_reason == Reason.OK) & earlier, jnp.int32(EARLIER_CROSSING), info.seed_reason)
    reason = jnp.where(~range_ok, jnp.int32(EDGE_OUT_OF_RANGE),
                       jnp.where(seed_code != Reason.OK, seed_code, orbit.reason)).astype(jnp.int32)
    return _masked(orbit.state, orbit.flight_times, orbit.params, reason)


@functools.partial(jax.jit, static_argnums=(0, 1))
def exact_orbit(n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY) -> Orbit:
    """Return the (n, m) orbit of the exact rotational wedge, found by Newton on its return map.

    Seeded from the small-amplitude orbit (:func:`wedgejax.orbits.rotational_orbit`: (54)-(58) for
    period one, ``n = 2m - 1``; (46)-(53) with ``rho`` solved from (52) for period two). Because
    ``mu = 0`` at the steady impacts, the edge is exactly at ``theta`` there and the fixed-wedge
    parabola meets it at the same point and time: the small-amplitude orbit is an orbit of the exact
    map too, *provided* that meeting is the ball's first crossing of a moving edge. So the orbit
    exists where the small-amplitude one does and in addition (result codes otherwise):

    * both edges stay strictly between the vertical and the horizontal (:func:`edges_in_range`,
      ``EDGE_OUT_OF_RANGE``);
    * the exact map from the seed reproduces the seed's flight times: no earlier crossing of the
      moving edge (``EARLIER_CROSSING``), no return onto the edge just left (``SAME_EDGE_FIRST``), a
      certified, transversal first crossing (``GRAZING``);
    * Newton with tied offsets converges (``NOT_CONVERGED``).

    ``amplitude`` in radians. Vmappable over ``theta, e, amplitude``; nothing raises. Jitted (``n, m``
    static), so that eager callers such as ``wedgejax orbit`` compile it once.
    """
    theta, e, amplitude, omega, g = map(as_array, (theta, e, amplitude, omega, g))
    seed = rotational_orbit(n, m, theta, e, amplitude, omega, g)
    params = ExactWedge(theta, e, amplitude, omega, g, seed.params.phi_right, seed.params.phi_left)
    exists = seed.reason == Reason.OK
    orbit = exact_orbit_from_seed(params, State(*(jnp.where(exists, v, jnp.nan) for v in seed.state)),
                                  seed.flight_times)
    reason = jnp.where(exists, orbit.reason, seed.reason).astype(jnp.int32)
    if not is_double(theta.dtype):
        # The certified first-impact search (_search) bounds the ball-edge distance to rounding:
        # float32 cannot certify it. Say so instead of reporting a spurious crossing or graze.
        reason = jnp.where(exists, jnp.int32(Reason.INSUFFICIENT_PRECISION), reason)
    return _masked(orbit.state, orbit.flight_times, orbit.params, reason)


registry.register(registry.Family(
    "exact", "the rotational wedge without the small-angle assumption (amplitude an angle)", exact_orbit,
    amplitude_unit="rad"), replace=True)

# The stable-interval search (exact and small-amplitude models side by side) lives in
# :mod:`wedgejax.intervals`; its names stay importable from here for existing scripts.
from .intervals import Interval, stable_amplitude_intervals  # noqa: E402
from .intervals import classify_points as classify  # noqa: E402

__all__ = [
    "ExactWedge",
    "ExactStep",
    "EDGE_OUT_OF_RANGE",
    "EARLIER_CROSSING",
    "GRAZING",
    "edge_angle_range",
    "edges_in_range",
    "exact_step",
    "exact_step_parts",
    "exact_step_reason",
    "iterate_exact",
    "exact_orbit_residual",
    "find_exact_orbit",
    "exact_orbit_from_seed",
    "exact_orbit",
    "classify",
    "Interval",
    "stable_amplitude_intervals",
]
