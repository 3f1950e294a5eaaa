"""Periodic orbits in closed form, with the conditions under which they exist, and by Newton.

Every function returns an :class:`Orbit`: the post-impact state at an impact on the right edge,
the flight times (right to left first), the parameter pytree of the map that sustains the orbit
(its edge-velocity law or its drive offsets), and a :class:`~wedgejax.reasons.Reason` code. Where
an orbit does not exist the code says why and the numbers are NaN; nothing raises under ``vmap``.

Equation numbers refer to Ronsse, Lefevre & Sepulchre (2006). Each closed form is checked in the
tests to be a fixed point of its map (:mod:`wedgejax.models`) to 1e-10.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from . import registry
from .amplitude_curve import branch_phases, paper_branch_rho, tolerance
from .compiled import compiled
from .newton import newton, wrap_angle
from .params import (
    STANDARD_GRAVITY,
    TWO_PI,
    BallState,
    BouncingBall,
    ConstantKick,
    ElasticCompensation,
    NormalWedge,
    RotationalWedge,
    Sinusoid,
    State,
    as_array,
)
from .precision import warn_if_single
from .protocol import wrap_angles
from .reasons import Reason, first_reason
from .steady import Steady, _phase_arguments, square_steady_state, steady_state  # noqa: F401 (public here too)


class Orbit(NamedTuple):
    """A periodic orbit of one of the maps.

    ``state``: post-impact :class:`~wedgejax.params.State` at a right-edge impact;
    ``flight_times``: shape ``(..., k)`` for a period-``k`` orbit [s];
    ``params``: the map's parameters (with the actuation that sustains the orbit);
    ``reason``: :class:`~wedgejax.reasons.Reason` code, ``OK`` where the orbit exists.
    """

    state: State
    flight_times: Array
    params: Any
    reason: Array

    @property
    def exists(self) -> Array:
        return self.reason == Reason.OK

    @property
    def period(self) -> int:
        return self.flight_times.shape[-1]


def _masked(state: State, times: Array, params, reason: Array) -> Orbit:
    bad = reason != Reason.OK
    state = type(state)(*(jnp.where(bad, jnp.nan, s) for s in state))
    return Orbit(state, jnp.where(bad[..., None], jnp.nan, times), params, reason)


# ----------------------------------------------------------------------------------------
# Section III: the elastic (or elastically compensated) wedge.
# ----------------------------------------------------------------------------------------


@compiled()
def fixed_period_one(theta, energy, g=STANDARD_GRAVITY, e=1.0, law=None) -> Orbit:
    """Return the period-one orbit of energy ``energy`` [J/kg], eqs. (10)-(12).

    Exists for every ``theta`` in (0, pi/2) and ``energy > 0`` (Proposition 1). The map is the
    fixed elastic wedge when ``e = 1``; for ``e < 1`` the elastic-compensation law of Section III
    sustains the same orbit (pass ``law`` to choose another law).
    """
    theta, energy, g, e = map(as_array, (theta, energy, g, e))
    a2 = jnp.tan(theta) ** 2
    root = jnp.sqrt(2.0 * energy / (3.0 + a2))
    vn = (1.0 + a2) / jnp.sqrt(a2) * root  # (10)
    r = 2.0 * (1.0 + a2) * energy / (g * (3.0 + a2))  # (11)
    dt = 2.0 * jnp.sqrt(a2) / g * root  # (12)
    reason = first_reason((~(energy > 0.0), Reason.NONPOSITIVE_POSITION))
    params = NormalWedge(theta, e, g, ElasticCompensation() if law is None else law)
    return _masked(State(jnp.zeros_like(vn), vn, r, jnp.zeros_like(vn)), dt[..., None], params, reason)


@compiled()
def period_two(theta, vn_right, vn_left, g=STANDARD_GRAVITY, e=1.0) -> Orbit:
    """Return the period-two orbit with normal velocities ``|V_n^r|, |V_n^l|``, eqs. (20)-(30).

    The edges must move at the steady velocities (24) at their impacts; here they are held at
    those values (:class:`~wedgejax.params.ConstantKick`), the "actuated elastic wedge" of
    Proposition 2 when ``e = 1``. Exists where both flight times (30) and the impact position (28)
    are positive: for ``theta < 45 deg``, ``alpha^2 < tau_1 < 1/alpha^2`` and (28) > 0. The square
    wedge (``theta = 45 deg``) is singular here: use :func:`square_period_two`.
    """
    theta, vr_, vl, g, e = map(as_array, (theta, vn_right, vn_left, g, e))
    a2 = jnp.tan(theta) ** 2
    vr = a2 / (a2 - 1.0) * (vr_ - vl)  # (27)
    r = a2 * ((1.0 + a2) ** 2 * vr_ * vl - a2 * (vr_ + vl) ** 2) / (g * (1.0 + a2) * (a2 - 1.0) ** 2)  # (28)
    dt_r = 2.0 * a2 * (a2 * vr_ - vl) / (g * (a2**2 - 1.0))  # (30)
    dt_l = 2.0 * a2 * (a2 * vl - vr_) / (g * (a2**2 - 1.0))
    law = ConstantKick((vr_ - e * vl) / (1.0 + e), (vl - e * vr_) / (1.0 + e))  # (24)
    reason = first_reason(
        (~jnp.isfinite(r + dt_r + dt_l), Reason.NOT_FINITE),
        ((dt_r <= 0.0) | (dt_l <= 0.0), Reason.NONPOSITIVE_FLIGHT_TIME),
        (r <= 0.0, Reason.NONPOSITIVE_POSITION),
    )
    state = State(vr, vr_, r, jnp.zeros_like(r))
    return _masked(state, jnp.stack([dt_r, dt_l], -1), NormalWedge(theta, e, g, law), reason)


@compiled()
def period_two_tau(theta, tau, vn_left=1.0, g=STANDARD_GRAVITY, e=1.0) -> Orbit:
    """Return :func:`period_two` parametrised by ``tau_1 = |V_n^r| / |V_n^l|`` as in Fig. 4."""
    tau, vn_left = as_array(tau), as_array(vn_left)
    return period_two(theta, tau * vn_left, vn_left, g, e)


@compiled()
def square_period_two(vn, vr, g=STANDARD_GRAVITY, e=1.0) -> Orbit:
    """Return the period-two orbit of the square wedge with ``|V_n| = vn`` and ``V_r = vr``, (31)-(34).

    The two flights have equal normal velocities (31), the edges need no velocity when ``e = 1``
    (35), and ``R = (vn^2 - vr^2)/(2 g)`` (33). Exists for ``|vr| < vn``.
    """
    vn, vr, g, e = map(as_array, (vn, vr, g, e))
    theta = jnp.full_like(vn, jnp.pi / 4)
    r = (vn**2 - vr**2) / (2.0 * g)  # (33), with E = vn^2 / 2 (32)
    dt_r, dt_l = (vn + vr) / g, (vn - vr) / g  # (34); the sign follows from (5) with alpha = 1
    kick = (1.0 - e) / (1.0 + e) * vn
    reason = first_reason(
        ((dt_r <= 0.0) | (dt_l <= 0.0), Reason.NONPOSITIVE_FLIGHT_TIME),
        (r <= 0.0, Reason.NONPOSITIVE_POSITION),
    )
    state = State(vr, vn, r, jnp.zeros_like(r))
    return _masked(state, jnp.stack([dt_r, dt_l], -1), NormalWedge(theta, e, g, ConstantKick(kick, kick)), reason)


# ----------------------------------------------------------------------------------------
# Section IV: frequency-locked orbits of the sinusoidally actuated wedge.
# ----------------------------------------------------------------------------------------


def table_one(n_max: int = 5) -> list[dict]:
    """Return Table I: for each ``1 <= m <= n <= n_max`` the flight-time ratio of the square wedge.

    ``ratio`` is right-to-left : left-to-right in lowest terms, as the paper prints it (its caption
    names the two flights the other way round; the text's convention (38) is used here);
    ``half_periods`` is the unreduced ``(2m - 1):(2n - 2m + 1)`` and ``siteswap`` its digits (the
    three-ball shower (3, 1) is "15", i.e. the paper's "51" read cyclically).
    """
    from math import gcd

    rows = []
    for n in range(1, n_max + 1):
        for m in range(1, n + 1):
            a, b = 2 * m - 1, 2 * n - 2 * m + 1
            k = gcd(a, b)
            rows.append({"n": n, "m": m, "ratio": f"{a // k}:{b // k}", "half_periods": f"{a}:{b}",
                         "siteswap": f"{a}{b}", "period_one": a == b})
    return rows


def _arccos_checked(c):
    ok = jnp.abs(c) <= 1.0
    return jnp.arccos(jnp.clip(c, -1.0, 1.0)), ok


def _branch(kind: str, st: Steady, theta, e, amplitude, omega, advance):
    c_r, c_l = _phase_arguments(kind, st, theta, e, amplitude, omega)
    # delta = omega dt_r + pi; ``advance`` = delta / pi (mod 2), exact where the caller knows rho.
    advance = omega * st.dt_right / jnp.pi + 1.0 if advance is None else advance
    phi_r, phi_l = branch_phases(c_r, c_l, jnp.sin(jnp.pi * advance), jnp.cos(jnp.pi * advance))
    limit = 1.0 + tolerance(jnp.result_type(c_r))
    return phi_r, phi_l, (jnp.abs(c_r) <= limit) & (jnp.abs(c_l) <= limit)


def linear_phases(st: Steady, theta, e, amplitude, omega, advance=None):
    """Return the steady impact phases ``(phi_r, phi_l, ok)`` of the normal sinusoidal actuation.

    The edge hit must move at ``s_dot = (|V_n| - e |V_n^-|)/(1 + e)`` (24), and the sinusoid gives
    ``s_dot = amplitude omega cos(phi) / sin(theta)``. ``ok``: both cosines are in [-1, 1]. The sign
    of ``sin phi_r`` follows from the phase relation ``phi_l = phi_r + delta`` (``delta = omega dt_r
    + pi``, or ``pi advance`` if given), and ``phi_l = phi_r + delta``
    (:func:`wedgejax.amplitude_curve.branch_phases`): on the paper's branch away from its fold both are
    the principal arccos (the edge decelerating at the impact, the stable branch of the bouncing
    ball); past ``phi_r = 0`` the right phase is negative. Where ``sin delta = 0`` (period-one
    orbits) the principal arccos is taken.
    """
    return _branch("linear", st, theta, e, amplitude, omega, advance)


def rotational_phases(st: Steady, theta, e, amplitude, omega, advance=None):
    """Return the steady impact phases ``(phi_r, phi_l, ok)`` of the rotational actuation, eq. (53).

    At the steady impact ``mu = 0`` and the edge's material point moves at ``R mu_dot / alpha``
    (scaled), with ``mu_dot = amplitude omega cos(phi)``; (53) is this with (48)-(51) inserted.
    ``phi_l`` is in the mirrored convention (the paper's ``phi^l* + pi``). Branches and ``ok`` as in
    :func:`linear_phases`: (53)'s principal arccos only where both edges decelerate.
    """
    return _branch("rotational", st, theta, e, amplitude, omega, advance)


def rotational_minimum_amplitude(m: int, theta, e):
    """Return the minimum amplitude [rad] of the rotational period-one orbit: (58) argument = 1."""
    theta, e = as_array(theta), as_array(e)
    return (1.0 - e) / (1.0 + e) * 2.0 * jnp.tan(theta) / ((2 * m - 1) * jnp.pi)


def rotational_period_one_closed_form(m: int, theta, omega, g=STANDARD_GRAVITY) -> Steady:
    """Return the period-one steady state (54)-(57) of the (2m - 1, m) orbit, written out."""
    theta, omega, g = map(as_array, (theta, omega, g))
    a2 = jnp.tan(theta) ** 2
    vn = (1.0 + a2) / a2 * (2 * m - 1) * jnp.pi * g / (2.0 * omega)  # (55)
    r = (1.0 + a2) / (4.0 * a2) * ((2 * m - 1) * jnp.pi / omega) ** 2 * g  # (57)
    dt = (2 * m - 1) * jnp.pi / omega
    return Steady(jnp.zeros_like(vn), vn, vn, r, dt, dt)


def _phase_mismatch(kind, st, theta, e, amplitude, omega, phi_r, phi_l):
    """Return the largest residual of the three orbit conditions on the phases (dimensionless).

    The left impact happens a flight dt_r after the right one, and mirroring adds pi: the phases
    must satisfy phi_l = phi_r + omega dt_r + pi (mod 2 pi), the relation that the paper writes as
    (52); and each edge must supply its steady velocity, cos phi = c of (24) / (53).
    """
    c_r, c_l = _phase_arguments(kind, st, theta, e, amplitude, omega)
    timing = jnp.abs(wrap_angle(phi_l - phi_r - omega * st.dt_right - jnp.pi))
    return jnp.maximum(timing, jnp.maximum(jnp.abs(jnp.cos(phi_r) - c_r), jnp.abs(jnp.cos(phi_l) - c_l)))


def _solve_rho(kind, n, m, theta, e, amplitude, omega, g):
    """Return ``(rho, found, above_fold)``: ``rho`` (44) of the default period-two orbit, from (52).

    ``A(rho)`` is explicit (:mod:`wedgejax.amplitude_curve`, eq. (ii) there), so the phase relation
    (52) with (53) is solved as ``A(rho) = amplitude`` on the paper's branch: the piece of ``A(rho)``
    from the pole ``rho = 1`` (where both principal phases tend to pi/2) down to its first turning
    point, the fold. This continues the paper's principal-arccos branch through ``phi_r = 0``
    (the right edge then accelerates at the impact) down to the fold ``A_fold``, below which the
    orbit does not exist (``above_fold`` False). The branch keeps the orbit's identity: it lies in
    ``2m - 2 < (2m - 1) rho < 2m``, inside ``(2m - 3, 2m + 1)`` and ``0 < rho < 2n/(2m - 1)``, so the
    root is never the (n, m +/- 1) orbit in disguise. Other roots (coexisting orbits) are
    :func:`wedgejax.amplitude_curve.all_period_two`. A tabulation of ``1/A(rho)`` that does not depend
    on ``amplitude`` brackets the root, then a few safeguarded Newton steps run inside
    ``custom_root``, so ``rho`` is differentiable in the parameters.
    """
    return paper_branch_rho(kind, n, m, theta, e, amplitude, omega, g)


def _actuated_orbit(kind: str, n: int, m: int, theta, e, amplitude, omega, g, rho, period_one: bool | None = None):
    theta, e, amplitude, omega, g = map(as_array, (theta, e, amplitude, omega, g))
    phases = linear_phases if kind == "linear" else rotational_phases
    if period_one is None:  # else n and m may be arrays: with rho given they enter as arithmetic only
        period_one = n == 2 * m - 1
    rho_solved = reachable = jnp.asarray(True)
    if rho is None and not period_one:
        rho, rho_solved, reachable = _solve_rho(kind, n, m, theta, e, amplitude, omega, g)
    elif rho is None:
        rho = jnp.ones_like(theta)
    rho = as_array(rho)
    st = steady_state(n, m, rho, theta, omega, g)
    # delta / pi = (2m - 1)(rho - 1) (mod 2), exact next to the pole rho = 1.
    phi_r, phi_l, ok = phases(st, theta, e, amplitude, omega, advance=(2 * m - 1) * (rho - 1.0))
    mismatch = _phase_mismatch(kind, st, theta, e, amplitude, omega, phi_r, phi_l)
    reason = first_reason(
        # Below the fold of A(rho) on the paper's branch: the amplitude is too small.
        (~rho_solved & ~reachable, Reason.BELOW_MINIMUM_AMPLITUDE),
        (~rho_solved | ~(rho > 0.0) | ~(rho < 2 * n / (2 * m - 1)), Reason.NO_SOLUTION),
        (~ok, Reason.BELOW_MINIMUM_AMPLITUDE),
        ((st.dt_right <= 0.0) | (st.dt_left <= 0.0), Reason.NONPOSITIVE_FLIGHT_TIME),
        (st.r <= 0.0, Reason.NONPOSITIVE_POSITION),
        (~(mismatch <= tolerance(mismatch.dtype)), Reason.NO_SOLUTION),
    )
    state = State(st.vr, st.vn_right, st.r, phi_r)
    times = jnp.stack([st.dt_right], -1) if period_one else jnp.stack([st.dt_right, st.dt_left], -1)
    if kind == "linear":
        params = NormalWedge(theta, e, g, Sinusoid(amplitude, omega))
    else:
        params = RotationalWedge(theta, e, amplitude, omega, g, phi_r, phi_r if period_one else phi_l)
    return _masked(state, times, params, reason)


@compiled("n", "m")
def linear_orbit(n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY, rho=None) -> Orbit:
    """Return the (n, m) orbit of the wedge with sinusoidal normal actuation, (37)-(51).

    ``amplitude`` is the normal displacement amplitude [m]. Period-one (``n = 2m - 1``) orbits have
    ``rho = 1`` and one flight time; others are period two, and ``rho`` (44) is solved from the
    phase relation (52) unless given. At ``theta = 45 deg`` this is the square wedge of Fig. 5.
    """
    return _actuated_orbit("linear", n, m, theta, e, amplitude, omega, g, rho)


@compiled("n", "m")
def rotational_orbit(n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY, rho=None) -> Orbit:
    """Return the (n, m) orbit of the small-amplitude rotational wedge, (46)-(58) and (64).

    ``amplitude`` is the rotation amplitude [rad]. The drive offsets of (64) are set from the
    steady phases (53) so that ``mu = 0`` at the steady impacts. Period-one orbits are (54)-(58);
    for period-two orbits of a non-square wedge ``rho`` solves (52) by Newton (the paper: "not
    invertible"); :func:`find_orbit` then confirms the orbit on the map itself.
    """
    return _actuated_orbit("rotational", n, m, theta, e, amplitude, omega, g, rho)


@compiled("n", "m", "model", "period_one")
def square_orbit(n: int, m: int, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY, model: str = "linear", *,
                 period_one: bool | None = None) -> Orbit:
    """Return the (n, m) orbit of the square wedge (``theta = 45 deg``, ``rho = 1``), (37)-(42).

    ``period_one``: whether ``n = 2m - 1`` (the default computes it). Given, ``n`` and ``m`` may be
    arrays, traced under ``jit``: with ``rho = 1`` they enter the orbit as arithmetic only, so one
    compiled program serves every orbit of a period.
    """
    integers = all(isinstance(k, numbers.Integral) for k in (n, m))  # not arrays: the period is known
    if period_one is not None and integers and period_one != (n == 2 * m - 1):
        raise ValueError(f"period_one={period_one} contradicts (n, m) = ({n}, {m}): period one is n = 2m - 1")
    e = as_array(e)
    theta = jnp.full_like(e, jnp.pi / 4)
    return _actuated_orbit(model, n, m, theta, e, amplitude, omega, g, jnp.ones_like(e), period_one)


@compiled("n")
def ball_orbit(n: int, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY) -> Orbit:
    """Return the period-``n`` orbit of Holmes' bouncing ball (one impact every ``n`` drive periods).

    Flight ``2 v / g = 2 pi n / omega`` gives ``v* = n pi g / omega``; the table must supply the lost
    velocity, ``(1 - e) v* = (1 + e) A omega cos(phi*)``. The stable branch has the table decelerating
    (``sin(phi*) > 0``). Exists for ``A omega^2 / g >= n pi (1 - e)/(1 + e)``, the left side of (43).
    """
    e, amplitude, omega, g = map(as_array, (e, amplitude, omega, g))
    v = n * jnp.pi * g / omega
    phi, ok = _arccos_checked((1.0 - e) * v / ((1.0 + e) * amplitude * omega))
    reason = first_reason((~ok, Reason.BELOW_MINIMUM_AMPLITUDE))
    bad = reason != Reason.OK
    state = BallState(jnp.where(bad, jnp.nan, v), jnp.where(bad, jnp.nan, phi))
    times = jnp.where(bad, jnp.nan, 2.0 * v / g)[..., None]
    return Orbit(state, times, BouncingBall(e, amplitude, omega, g), reason)


# ----------------------------------------------------------------------------------------
# Newton on the map itself.
# ----------------------------------------------------------------------------------------


def active_coordinates(params) -> int:
    """Return the number of state coordinates the map of ``params`` depends on (the protocol's attribute).

    3 for the autonomous edge laws (the phase is inert), 4 for driven wedges, 2 for the ball.
    """
    return params.active_coordinates


def orbit_residual(x: Array, params, k: int, tie_offsets: bool = True) -> Array:
    """Return ``P^k(x) - x`` on the active coordinates, with the angle differences wrapped.

    ``P^k`` is the ``k``-impact return map starting on the right edge. With ``tie_offsets`` the
    drive follows the candidate orbit (``params.tied``: for the rotational wedge the offsets of (64)
    put ``mu = 0`` at its impacts).
    """
    from .models import iterate

    d = params.active_coordinates
    state = params.state_from_vector(x)
    p = params.tied(state) if tie_offsets else params
    nxt, _ = iterate(state, p, k)
    return wrap_angles(params, nxt.vector() - x)[:d]


@compiled("k", "tie_offsets")
def find_orbit(params, seed, k: int, tie_offsets: bool = True, tol: float | None = None) -> Orbit:
    """Return the period-``k`` orbit of ``params`` nearest ``seed``, found by Newton on the map.

    Works for any :class:`~wedgejax.protocol.Model` (a user's map too): ``seed`` is a state of
    ``params.state_type``. Use it where no closed form exists (e.g. the period-two orbits of the
    exact wedge). Differentiable through the solution (implicit function theorem). Where Newton
    does not converge, the orbit's reason is ``NOT_CONVERGED`` and its numbers are NaN. ``tol`` is
    the relative residual (default :func:`default_tolerance` of the dtype: 1e-11 in float64, 1.2e-5 in float32).
    The elastic wedge's orbits come in one-parameter families (a multiplier 1), where the
    Jacobian of the residual is singular: use the closed forms there.
    """
    from .models import iterate

    warn_if_single()
    d = params.active_coordinates
    x0 = seed.vector()
    tol = default_tolerance(x0.dtype) if tol is None else tol
    tail = x0[d:]

    def residual(y):
        return orbit_residual(jnp.concatenate([y, tail]), params, k, tie_offsets)

    sol = newton(residual, x0[:d], tol=tol)
    x = jnp.concatenate([sol.x, tail])
    x = wrap_angles(params, x) if d == x.shape[-1] else x
    state = params.state_from_vector(x)
    p = params.tied(state) if tie_offsets else params
    _, times = iterate(state, p, k)
    reason = first_reason(
        (~sol.converged, Reason.NOT_CONVERGED),
        (jnp.any(~(times > 0.0)), Reason.NONPOSITIVE_FLIGHT_TIME),
    )
    return _masked(state, times, p, reason)


def default_tolerance(dtype) -> float:
    """Return the Newton tolerance for ``dtype``: 1e-11 in float64, ``100 eps`` = 1.2e-5 in float32.

    Fixed tolerances such as 1e-11 cannot be met in float32 (eps 1.2e-7), where every orbit would
    then silently not exist; scaling with the dtype keeps answers float32-accurate instead.
    """
    return max(1e-11, float(100.0 * jnp.finfo(dtype).eps))


# ----------------------------------------------------------------------------------------
# The orbit families of this module, by their command-line names (:mod:`wedgejax.registry`).
# ----------------------------------------------------------------------------------------


def _square_family_orbit(n, m, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY):
    del theta  # the square wedge is theta = 45 deg
    return square_orbit(n, m, e, amplitude, omega, g, model="linear")


def _square_rotational_family_orbit(n, m, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY):
    del theta  # the square wedge is theta = 45 deg
    return square_orbit(n, m, e, amplitude, omega, g, model="rotational")


def _ball_family_orbit(n, m, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY):
    del m, theta  # one impact every n drive periods; no wedge
    return ball_orbit(n, e, amplitude, omega, g)


registry.register(registry.Family(
    "rotational", "small-amplitude rotational wedge (Section V; amplitude an angle)", rotational_orbit,
    amplitude_unit="rad"), replace=True)
registry.register(registry.Family(
    "linear", "edges vibrating along their normals (Section IV; amplitude in metres)", linear_orbit,
    amplitude_unit="m"), replace=True)
registry.register(registry.Family(
    "square", "the cartoon square wedge of Fig. 5 (linear at theta = 45 deg)", _square_family_orbit,
    amplitude_unit="m", uses_theta=False, fixed_theta=math.pi / 4), replace=True)
registry.register(registry.Family(
    "square-rotational", "the square wedge of Fig. 8: rotational at theta = 45 deg with rho = 1 (38) (amplitude an "
    "angle)", _square_rotational_family_orbit, amplitude_unit="rad", uses_theta=False, fixed_theta=math.pi / 4),
    replace=True)
registry.register(registry.Family(
    "ball", "Holmes' ball on a vibrating table (the model of (43); amplitude in metres)", _ball_family_orbit,
    amplitude_unit="m", uses_theta=False, indices="ball"), replace=True)


__all__ = [
    "Orbit",
    "Steady",
    "fixed_period_one",
    "period_two",
    "period_two_tau",
    "square_period_two",
    "steady_state",
    "square_steady_state",
    "table_one",
    "linear_phases",
    "rotational_phases",
    "rotational_minimum_amplitude",
    "rotational_period_one_closed_form",
    "linear_orbit",
    "rotational_orbit",
    "square_orbit",
    "ball_orbit",
    "active_coordinates",
    "orbit_residual",
    "find_orbit",
    "default_tolerance",
]
