"""The amplitude of a period-two orbit as an explicit function of ``rho``, and every phase branch.

For a period-two (n, m, rho) orbit of the sinusoidally actuated wedge (``n != 2m - 1``) the steady
state (44)-(51) is known for any ``rho``; the drive must then supply the steady edge velocities
(24) at both impacts. With ``c_r = K_r(rho)/A`` and ``c_l = K_l(rho)/A`` (``K`` the arccos
numerators of :func:`wedgejax.orbits.rotational_phases` / ``linear_phases``, so that ``K_r`` is
dimensionless for the rotational wedge and in metres for the normal actuation) the two impact
conditions and the timing of the left impact are

    cos phi_r = c_r,    cos phi_l = c_l,    phi_l = phi_r + delta  (mod 2 pi),

with ``delta = omega dt_r + pi = pi x`` (mod 2 pi), ``x = (2m - 1)(rho - 1)``. Writing
``cos phi_l = c_r cos delta - sin phi_r sin delta`` gives

    sin phi_r = (c_r cos delta - c_l) / sin delta,                                   (i)

and ``sin^2 + cos^2 = 1`` eliminates both phases (the paper's (52), multiplied by ``A^2``):

    K_r^2 + K_l^2 - 2 K_r K_l cos delta = A^2 sin^2 delta,
    A(rho) = sqrt((K_r - K_l)^2 + 4 K_r K_l sin^2(delta/2)) / |sin delta|.           (ii)

Conversely every ``rho`` with ``A(rho) = A`` is an orbit, and (i) fixes the sign of ``sin phi_r``:
the phases are unique. The principal arccos of both phases (the paper's (53)) is only the part of
a branch where both edges decelerate at their impacts (``sin phi > 0``); the orbit goes on through
``phi_r = 0`` with the right edge accelerating. ``A(rho)`` has poles where ``sin delta = 0``
(``(2m - 1) rho`` an integer) and its turning points are the folds of the family: there two
orbits (rho on either side) are born, and the two-impact map has a multiplier +1.

The paper's branch: as ``A -> infinity`` both ``c -> 0`` and the principal phases tend to
``+pi/2``, so ``phi_l = phi_r`` (mod 2 pi): ``x -> 0``, i.e. ``rho -> 1``, the pole of the square
wedge. By (i) ``sin phi_r > 0`` there on the side ``sign(x) = sign(K_r - K_l)`` at ``rho = 1``
(``rho > 1`` below 45 deg for the (2, 1) orbit). The default orbit
(:func:`paper_branch_rho`, used by :func:`wedgejax.orbits.rotational_orbit` and ``linear_orbit``) is
the monotone piece of ``A(rho)`` from that pole to its first turning point, a minimum of ``A``: the
orbit exists for ``A >= A_fold`` (:func:`paper_branch_fold`), which replaces the old limit where
an arccos argument reached 1. At exactly 45 deg (``tan^2 theta = 1`` to rounding) there is no
pole: the paper's branch is the square wedge's ``rho = 1`` (38), which ends where an arccos
argument reaches 1 (there it crosses the branch ``A(rho) = |K|/|cos(delta/2)|`` of orbits whose
edges move in opposite senses at their impacts); that is the default there. :func:`all_period_two`
returns every root in the orbit's identity
range ``2m - 3 < (2m - 1) rho < 2m + 1``, ``0 < rho < 2n/(2m - 1)``.

Every solve runs a fixed number of safeguarded Newton steps (no Python loop, no sampling that
depends on ``A``): a tabulation of ``1/A(rho)`` independent of ``A`` brackets the root and the
fold, and ``jax.lax.custom_root`` makes ``rho`` and ``A_fold`` differentiable in the parameters
(implicit function theorem). Tolerances are multiples of the dtype's machine epsilon.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .compiled import compiled
from .newton import wrap_angle
from .params import STANDARD_GRAVITY, TWO_PI, as_array
from .steady import _phase_arguments, steady_state

KINDS = ("rotational", "linear")

# Nodes in the piece's coordinate t in (0, 1): geometric next to the pole (where, near 45 deg,
# 1/A(rho) rises over a width ~|K_r - K_l|), uniform elsewhere.
_NODES = np.concatenate([np.geomspace(1e-14, 2e-2, 14), np.linspace(0.05, 0.975, 24)])
_ROOT_STEPS = 10
_FOLD_STEPS = 8
# A tabulated node is a turning point of 1/A only where it differs from a neighbour by more ulps than this.
_TURN_ULPS = 64.0


def tolerance(dtype) -> float:
    """Return the residual tolerance used for orbit conditions: ``1024 eps`` of ``dtype``."""
    return 1024.0 * float(jnp.finfo(dtype).eps)


class Terms(NamedTuple):
    """The pieces of (ii) at one ``rho``: ``K_r, K_l`` (``A`` times the arccos arguments), ``sin delta``,
    ``sin(delta/2)``, and the steady state (44)-(51)."""

    k_r: Array
    k_l: Array
    sin_delta: Array
    sin_half: Array
    steady: object


def _check(kind: str, n: int, m: int):
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if n == 2 * m - 1:
        raise ValueError(f"({n}, {m}) is a period-one orbit (rho = 1): no amplitude curve")


def _terms(kind: str, n: int, m: int, x, theta, e, omega, g) -> Terms:
    """Return :class:`Terms` at offset ``x = (2m - 1)(rho - 1)`` (``delta = pi x`` mod 2 pi exactly)."""
    rho = 1.0 + x / (2 * m - 1)
    st = steady_state(n, m, rho, theta, omega, g)
    k_r, k_l = _phase_arguments(kind, st, theta, e, 1.0, omega)  # the cosines of (24) / (53) at A = 1
    return Terms(k_r, k_l, jnp.sin(jnp.pi * x), jnp.sin(0.5 * jnp.pi * x), st)


def _numerator(t: Terms) -> Array:
    # K_r^2 + K_l^2 - 2 K_r K_l cos(delta), written without cancellation next to delta = 0.
    return (t.k_r - t.k_l) ** 2 + 4.0 * t.k_r * t.k_l * t.sin_half**2


def _params(theta, e, omega, g):
    return tuple(as_array(v) for v in (theta, e, omega, g))


@compiled("kind", "n", "m")
def amplitude_of_rho(kind: str, n: int, m: int, rho, theta, e, omega=TWO_PI, g=STANDARD_GRAVITY) -> Array:
    """Return the drive amplitude ``A(rho)`` at which the (n, m, rho) period-two orbit exists, (ii).

    ``kind``: ``"rotational"`` (``A`` in rad, (53)) or ``"linear"`` (``A`` in m, (24)). Infinite at
    the poles ``(2m - 1) rho`` integer. Independent of ``omega`` for the rotational wedge.
    """
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    x = (2 * m - 1) * (as_array(rho) - 1.0)
    t = _terms(kind, n, m, x, theta, e, omega, g)
    return jnp.sqrt(_numerator(t)) / jnp.abs(t.sin_delta)


def branch_phases(c_r, c_l, sin_delta, cos_delta):
    """Return ``(phi_r, phi_l)`` with ``cos phi_r = c_r`` and ``phi_l = phi_r + delta`` (mod 2 pi), wrapped.

    ``sin phi_r`` takes its sign from the phase relation, (i); its magnitude comes from (i) or from
    ``sqrt(1 - c_r^2)``, whichever is better conditioned (the error of (i) grows like
    ``eps/|sin delta|``, that of the square root like ``eps/|sin phi_r|``). Where the relation leaves
    the sign open (``sin delta = 0``: period-one orbits, the square wedge at ``rho = 1``) the
    principal arccos is taken. ``phi_l`` is in the mirrored convention of (53).
    """
    num = c_r * cos_delta - c_l
    eps = jnp.finfo(jnp.result_type(num)).eps
    s_rel = num / jnp.where(sin_delta == 0.0, 1.0, sin_delta)
    s_cos = jnp.sqrt(jnp.clip(1.0 - c_r**2, 0.0, None))
    # A product within rounding of zero does not decide the sign: principal branch.
    decided = jnp.abs(num * sin_delta) > 8.0 * eps * jnp.abs(sin_delta) * (jnp.abs(c_r) + jnp.abs(c_l))
    sign = jnp.where(decided & (num * sin_delta < 0.0), -1.0, 1.0)
    s = jnp.where(jnp.abs(sin_delta) >= s_cos, s_rel, sign * s_cos)
    phi_r = jnp.arctan2(s, c_r)
    delta = jnp.arctan2(sin_delta, cos_delta)
    return phi_r, wrap_angle(phi_r + delta)


@compiled("kind", "n", "m")
def phases_of_rho(kind: str, n: int, m: int, rho, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY):
    """Return ``(phi_r, phi_l)`` [rad] of the (n, m, rho) orbit at drive amplitude ``amplitude``.

    Both signs follow from the phase relation, (i): on the paper's branch away from its fold both
    phases are the principal arccos of (53); past ``phi_r = 0`` the right phase is negative. The
    result is an orbit only where ``amplitude = A(rho)`` (:func:`amplitude_of_rho`).
    """
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    x = (2 * m - 1) * (as_array(rho) - 1.0)
    t = _terms(kind, n, m, x, theta, e, omega, g)
    a = as_array(amplitude)
    return branch_phases(t.k_r / a, t.k_l / a, t.sin_delta, jnp.cos(jnp.pi * x))


# ----------------------------------------------------------------------------------------
# Safeguarded Newton in a bracket, a fixed number of steps (vmap runs every lane the same).
# ----------------------------------------------------------------------------------------


def _bracketed_newton(f, lo, hi, x0, steps: int, increasing=True):
    """Return the zero of ``f`` in ``[lo, hi]`` (``f(lo) < 0 < f(hi)`` when ``increasing``).

    Newton steps that leave the current bracket (or are not finite) are replaced by bisection;
    the bracket shrinks with the sign of ``f`` at every iterate. ``increasing`` may be a traced
    boolean: a solve whose direction depends on the data is then one loop, not two loops and a
    choice between them (the same iterates).
    """
    if isinstance(increasing, bool):
        sgn = 1.0 if increasing else -1.0

        def past(fx):  # past the root: x is the bracket's new upper end
            return sgn * fx > 0.0
    else:
        def past(fx):
            return jnp.where(increasing, fx > 0.0, fx < 0.0)

    def body(_, c):
        x, a, b = c
        fx, dfx = jax.jvp(f, (x,), (jnp.ones_like(x),))
        up = past(fx)
        a, b = jnp.where(up, a, x), jnp.where(up, x, b)
        xn = x - fx / dfx
        # A converged step may land an ulp outside the bracket (the compiled sign test and step
        # can round differently): accept it, clipped, rather than bisect away from the root.
        slack = 16.0 * jnp.finfo(x.dtype).eps * jnp.abs(x)
        ok = jnp.isfinite(xn) & (xn >= a - slack) & (xn <= b + slack)
        return jnp.where(fx == 0.0, x, jnp.where(ok, jnp.clip(xn, a, b), 0.5 * (a + b))), a, b

    x, _, _ = jax.lax.fori_loop(0, steps, body, (x0, lo, hi))
    return x


def _root_in(f, lo, hi, x0, steps: int, increasing: bool = True):
    """:func:`_bracketed_newton` with derivatives by the implicit function theorem (``custom_root``).

    The iterations run outside ``custom_root`` (its ``solve`` must not close over batched tracers
    such as the bracket under ``vmap``); ``custom_root`` then only attaches ``-f_p / f_x``.
    """
    root = jax.lax.stop_gradient(_bracketed_newton(f, lo, hi, x0, steps, increasing))

    def tangent_solve(g, y):
        return y / g(jnp.ones_like(y))

    return jax.lax.custom_root(f, root, lambda g, guess: guess, tangent_solve)


def _first(mask: Array) -> Array:
    """Return the index of the first True of ``mask`` (its length if none).

    A plain min-reduction: ``argmax`` is a two-operand reduction that XLA's CPU backend does not
    vectorise, and it cost more than the whole tabulation under ``vmap``.
    """
    idx = jnp.arange(mask.shape[-1])
    return jnp.min(jnp.where(mask, idx, mask.shape[-1]), axis=-1)


def _parabola_vertex(t0, t1, t2, f0, f1, f2):
    """Return the abscissa of the vertex of the parabola through three points (NaN if degenerate)."""
    d0, d2 = t0 - t1, t2 - t1
    num = d0**2 * (f1 - f2) - d2**2 * (f1 - f0)
    den = d0 * (f1 - f2) - d2 * (f1 - f0)
    return t1 + 0.5 * num / den


# ----------------------------------------------------------------------------------------
# The paper's branch.
# ----------------------------------------------------------------------------------------


class PaperBranch(NamedTuple):
    """The tabulated paper's branch at one ``(theta, e)``: everything that does not depend on ``A``.

    ``side``: +1 where the branch has ``rho > 1``, -1 where ``rho < 1``; ``t_fold``, ``b_fold``,
    ``curvature``: the fold in the piece coordinate ``t = |x|``, ``1/A`` there and its second
    derivative in ``t`` (< 0); ``nodes``, ``values``: an increasing
    tabulation of ``1/A`` from the pole (``t = 0``, value 0) to the fold, padded with the fold.
    """

    side: Array
    t_fold: Array
    b_fold: Array
    curvature: Array
    nodes: Array
    values: Array


class _Curve(NamedTuple):
    """Constants of (ii) at one ``(theta, e)``, so that each evaluation inside a solve is a few flops.

    With ``u = (2m - 1) rho`` the arccos numerators are ``K = F(u) p(u)``, ``p_r = (1 + e)(a^2 - 1)
    u/(2n) + 1 - e a^2`` and ``p_l = (1 + e)(1 - a^2) u/(2n) + a^2 - e`` ((48), (49) in (24)/(53)), and
    ``1/|F(u)| = scale w(u)`` with ``w = u (2n - u)`` for the rotational wedge (``R`` of (51)) and 1
    for the normal actuation.
    """

    a2: Array
    e: Array
    scale: Array


def _curve(kind, n, theta, e, omega, g) -> _Curve:
    a2 = jnp.tan(theta) ** 2
    if kind == "rotational":  # alpha R omega / (steady velocity scale), R of (51)
        scale = (1.0 + e) * (1.0 + a2) * jnp.pi / (4.0 * n * jnp.tan(theta))
    else:
        scale = a2 * (1.0 + e) * omega**2 / (n * jnp.pi * g * jnp.sin(theta))
    return _Curve(a2, e, scale)


def _numerators(c: _Curve, n, u):
    """Return ``(p_r, p_l)`` of :class:`_Curve` at ``u``: the arccos numerators of (53)/(24) over ``F(u)``."""
    p_r = (1.0 + c.e) * (c.a2 - 1.0) * u / (2 * n) + 1.0 - c.e * c.a2
    p_l = (1.0 + c.e) * (1.0 - c.a2) * u / (2 * n) + c.a2 - c.e
    return p_r, p_l


def _inverse_of_parts(kind, n, c: _Curve, u, rest, half_s, half_c, diff, sign):
    """Return ``1/A`` from ``u``, ``rest = 2n - u``, ``sin``/``cos`` of ``pi x/2`` and ``diff = p_r - p_l``."""
    p_r, p_l = _numerators(c, n, u)
    weight = u * rest if kind == "rotational" else 1.0
    return c.scale * weight * sign * 2.0 * half_s * half_c / jnp.sqrt(diff**2 + 4.0 * p_r * p_l * half_s**2)


def _inverse_amplitude(kind, n, m, c: _Curve, x, sign):
    """Return ``1/A`` at offset ``x = u - (2m - 1)``; ``sign`` is that of ``sin(pi x)`` on the piece."""
    u = (2 * m - 1) + x
    half_s, half_c = jnp.sin(0.5 * jnp.pi * x), jnp.cos(0.5 * jnp.pi * x)
    diff = (1.0 + c.e) * (c.a2 - 1.0) * (u / n - 1.0)  # p_r - p_l, without cancellation
    return _inverse_of_parts(kind, n, c, u, 2 * n - u, half_s, half_c, diff, sign)


def _inverse_amplitude_reduced(kind, n, m, c: _Curve, j, f, sign):
    """Return ``1/A`` at offset ``x = j + f`` with ``j`` an integer (a float holding one) and ``|f| <= 1/2``.

    :func:`_inverse_amplitude` with the arguments of every sine reduced exactly: ``sin(pi x)``,
    ``sin(pi x/2)`` and ``u/n - 1`` are computed from ``f`` and integers. Next to ``u = n`` with
    ``n`` odd (``x`` an even integer) the numerator and the denominator of (ii) both vanish and
    ``1/A`` has a finite limit (there the curve crosses the period-one (n, (n + 1)/2) orbit). From
    ``x`` itself the sines would carry an absolute error of a few ulps of ``pi x``, a relative error
    ``eps/|f|`` in the ratio, and the tabulated curve would show false extrema next to that point.
    """
    k = 2 * m - 1
    u = (k + j) + f
    a, b = jnp.sin(0.5 * jnp.pi * f), jnp.cos(0.5 * jnp.pi * f)
    half = jnp.floor(0.5 * j)
    flip = 1.0 - 2.0 * (half - 2.0 * jnp.floor(0.5 * half))  # (-1)^floor(j/2)
    odd = j - 2.0 * half  # 0 or 1
    # sin(pi x/2) and cos(pi x/2) for x = 2i + f and x = 2i + 1 + f.
    half_s = flip * jnp.where(odd == 0.0, a, b)
    half_c = flip * jnp.where(odd == 0.0, b, -a)
    diff = (1.0 + c.e) * (c.a2 - 1.0) * (((k - n) + j) + f) / n  # p_r - p_l, exact in its last factor
    return _inverse_of_parts(kind, n, c, u, (2 * n - k - j) - f, half_s, half_c, diff, sign)


def _square(c: _Curve) -> Array:
    return jnp.abs(c.a2 - 1.0) <= 16.0 * jnp.finfo(c.a2.dtype).eps


def _inverse_amplitude_of_t(kind, n, m, theta, e, omega, g, side):
    # 1/A along the paper's piece, x = side t with t in (0, 1): sin(pi x) side = sin(pi t) > 0.
    c = _curve(kind, n, theta, e, omega, g)

    def b(t):
        return _inverse_amplitude(kind, n, m, c, side * t, side)

    return b


def _side(kind, n, m, theta, e, omega, g):
    # sign(K_r - K_l) at rho = 1: the side of the pole where both principal phases tend to +pi/2.
    diff = (jnp.tan(theta) ** 2 - 1.0) * ((2 * m - 1) / n - 1.0)
    return jnp.where(diff >= 0.0, 1.0, -1.0).astype(jnp.result_type(theta, float))


@compiled("kind", "n", "m")
def paper_branch(kind: str, n: int, m: int, theta, e, omega=TWO_PI, g=STANDARD_GRAVITY) -> PaperBranch:
    """Return the tabulated paper's branch and its fold (see :class:`PaperBranch`); independent of ``A``."""
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    dtype = jnp.result_type(theta, e, omega, g, float)
    side = _side(kind, n, m, theta, e, omega, g)
    b = _inverse_amplitude_of_t(kind, n, m, theta, e, omega, g, side)
    nodes = jnp.asarray(_NODES, dtype)
    values = jax.vmap(b)(nodes)
    count = nodes.shape[0]
    # The first node after which 1/A decreases: the fold is between its neighbours.
    falls = jnp.concatenate([values[1:] < values[:-1], jnp.array([True])])
    j = _first(falls)
    t_ext = jnp.concatenate([jnp.zeros(1, dtype), nodes, jnp.ones(1, dtype)])
    v_ext = jnp.concatenate([jnp.zeros(1, dtype), values, jnp.zeros(1, dtype)])
    lo, mid, hi = t_ext[j], t_ext[j + 1], t_ext[j + 2]
    guess = _parabola_vertex(lo, mid, hi, v_ext[j], v_ext[j + 1], v_ext[j + 2])
    guess = jnp.where(jnp.isfinite(guess) & (guess > lo) & (guess < hi), guess, mid)

    def slope(t):
        return jax.jvp(b, (t,), (jnp.ones_like(t),))[1]

    # 1/A increases up to the fold: its slope decreases through zero there.
    t_fold = _root_in(slope, lo, hi, guess, _FOLD_STEPS, increasing=False)
    b_fold = b(t_fold)
    curvature = jax.jvp(slope, (t_fold,), (jnp.ones_like(t_fold),))[1]
    # The square wedge (tan^2 theta = 1 to rounding): no pole, the paper's branch is rho = 1 (38),
    # which ends where the larger arccos argument of (53) reaches 1.
    c = _curve(kind, n, theta, e, omega, g)
    square = _square(c)
    u = float(2 * m - 1)
    p_r, p_l = _numerators(c, n, u)
    weight = u * (2 * n - u) if kind == "rotational" else 1.0
    t_fold = jnp.where(square, 0.0, t_fold)
    b_fold = jnp.where(square, c.scale * weight / jnp.maximum(jnp.abs(p_r), jnp.abs(p_l)), b_fold)
    # Increasing tabulation: the pole (0), the nodes before the fold's bracket, then the fold.
    idx = jnp.arange(count)
    keep = idx < j
    tab_t = jnp.concatenate([jnp.zeros(1, dtype), jnp.where(keep, nodes, t_fold), t_fold[None]])
    tab_v = jnp.concatenate([jnp.zeros(1, dtype), jnp.where(keep, values, b_fold), b_fold[None]])
    return PaperBranch(side, t_fold, b_fold, curvature, tab_t, tab_v)


@compiled("kind", "n", "m")
def paper_branch_fold(kind: str, n: int, m: int, theta, e, omega=TWO_PI, g=STANDARD_GRAVITY):
    """Return ``(rho_fold, A_fold)``: the existence edge of the default (paper's) period-two orbit.

    ``A_fold`` is the minimum of ``A(rho)`` on the paper's branch (a turning point of (ii),
    ``dA/drho = 0``, located by Newton); the orbit exists for ``amplitude >= A_fold``. Differentiable
    in ``theta, e, omega, g``.
    """
    pb = paper_branch(kind, n, m, theta, e, omega, g)
    return 1.0 + pb.side * pb.t_fold / (2 * m - 1), 1.0 / pb.b_fold


@compiled("kind", "n", "m")
def paper_branch_rho(kind: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY):
    """Return ``(rho, found, above_fold)``: ``rho`` of the default period-two orbit at ``amplitude``.

    The default orbit is the continuation of the paper's principal-arccos branch (53) from large
    amplitudes (``rho -> 1``) down to its fold, through ``phi_r = 0``. ``found``: the residual of
    ``A(rho) = amplitude`` is below :func:`tolerance`; ``above_fold``: ``amplitude >= A_fold``
    (else there is no orbit on this branch: ``rho`` is NaN). Differentiable in every parameter.
    """
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    amplitude = as_array(amplitude)
    pb = paper_branch(kind, n, m, theta, e, omega, g)
    b = _inverse_amplitude_of_t(kind, n, m, theta, e, omega, g, pb.side)
    target = 1.0 / amplitude
    above = pb.b_fold >= target
    i = jnp.clip(_first(pb.values >= target), 1, pb.values.shape[0] - 1)
    lo, hi = pb.nodes[i - 1], pb.nodes[i]
    v_lo, v_hi = pb.values[i - 1], pb.values[i]
    guess = lo + (target - v_lo) / (v_hi - v_lo) * (hi - lo)
    # Next to the fold 1/A is quadratic in t: start from that parabola, not from the chord.
    near_fold = pb.t_fold - jnp.sqrt(2.0 * jnp.clip(pb.b_fold - target, 0.0, None) / jnp.abs(pb.curvature))
    guess = jnp.where(hi == pb.t_fold, near_fold, guess)
    guess = jnp.where(jnp.isfinite(guess) & (guess > lo) & (guess < hi), guess, 0.5 * (lo + hi))
    t = _root_in(lambda t: amplitude * b(t) - 1.0, lo, hi, guess, _ROOT_STEPS)
    rho = 1.0 + pb.side * t / (2 * m - 1)
    residual = jnp.abs(amplitude * b(t) - 1.0)
    # The square wedge: rho = 1 exactly (t_fold = 0); the caller checks its phases.
    square = _square(_curve(kind, n, theta, e, omega, g))
    found = above & ((residual <= tolerance(rho.dtype)) | square)
    return jnp.where(above, rho, jnp.nan), found, above


# ----------------------------------------------------------------------------------------
# Every branch.
# ----------------------------------------------------------------------------------------


def _pieces(n: int, m: int):
    """Return the static list of pieces ``(u_lo, u_hi)`` of ``u = (2m - 1) rho`` between poles."""
    k = 2 * m - 1
    u_lo, u_hi = max(0, k - 2), min(2 * n, k + 2)
    return [(j, j + 1) for j in range(u_lo, u_hi)]


def _all_nodes(dtype):
    t = jnp.asarray(_NODES, dtype)
    # Geometric at both poles of a piece: 1/A vanishes at each (for e < 1).
    return jnp.sort(jnp.concatenate([0.5 * t, 1.0 - 0.5 * t]))


class Turning(NamedTuple):
    """Turning points of ``A(rho)`` in the identity range (padded to a fixed length).

    ``rho``, ``amplitude``: where ``dA/drho = 0``; ``minimum``: True for a minimum of ``A`` (an
    existence edge: two orbits are born as ``A`` increases through it); ``valid``: True for entries
    that are turning points (padding is NaN and False).
    """

    rho: Array
    amplitude: Array
    minimum: Array
    valid: Array


def _over_pieces(kind, n, m, theta, e, omega, g, dtype, solve):
    """Return ``solve(u_lo, b, t, v, ends)`` for every piece of :func:`_pieces`, stacked on a leading axis.

    ``b(s)`` is ``1/A`` along the piece (``s`` in (0, 1)), ``(t, v)`` its tabulation at the nodes,
    ``ends`` the values at ``s = 0, 1`` (0 at a pole, else the limit). The
    pieces differ only in ``u_lo`` and the sign of ``sin(delta)``, which enter ``b`` as numbers: one
    ``vmap`` over them, so that the compiled program holds one piece's solve, not one per piece.
    """
    k = 2 * m - 1
    t = _all_nodes(dtype)
    c = _curve(kind, n, theta, e, omega, g)
    u_los = np.array([u_lo for u_lo, _ in _pieces(n, m)], dtype=float)
    signs = -((-1.0) ** u_los)  # sign of sin(delta) = sin(pi (u - k)) = -sin(pi u) on the piece
    # An end at u = n with n odd is no pole: 1/A has a finite limit there (the crossing with the
    # period-one (n, (n + 1)/2) orbit), which the node next to it holds to rounding.
    removable = np.array([[u_end == n and n % 2 == 1 for u_end in (u_lo, u_lo + 1)] for u_lo in u_los])

    def one(u_lo, sign, open_end):
        def b(s):
            # s in (0, 1) along the piece, x = u_lo + s - k reduced to the nearer end (s - 1 is exact).
            upper = s > 0.5
            return _inverse_amplitude_reduced(kind, n, m, c, jnp.where(upper, u_lo + 1.0 - k, u_lo - k),
                                              jnp.where(upper, s - 1.0, s), sign)

        v = jax.vmap(b)(t)
        ends = jnp.where(open_end, jnp.stack([v[0], v[-1]]), 0.0)
        return solve(u_lo, b, t, v, ends)

    return jax.vmap(one)(jnp.asarray(u_los, dtype), jnp.asarray(signs, dtype), jnp.asarray(removable))


def _extrema(b, t, v, ends, max_count: int):
    """Return the refined local extrema of ``b`` from its tabulation ``(t, v)``: ``(s, value, is_max, valid)``.

    ``ends``: the values of ``b`` at ``s = 0`` and ``s = 1`` (see :func:`_over_pieces`). A node is an
    extremum where the curve turns by more than rounding (:data:`_TURN_ULPS` ulps): where ``b`` is
    flat to rounding (next to a finite end, over the geometric nodes) its last-bit wiggles are not folds.
    """
    dtype = t.dtype
    t_ext = jnp.concatenate([jnp.zeros(1, dtype), t, jnp.ones(1, dtype)])
    v_ext = jnp.concatenate([ends[:1], v, ends[1:]])
    left, mid, right = v_ext[:-2], v_ext[1:-1], v_ext[2:]
    tol = _TURN_ULPS * jnp.finfo(dtype).eps * jnp.abs(mid)
    is_max = (mid >= left - tol) & (mid > right + tol)
    is_min = (mid <= left + tol) & (mid < right - tol)
    (idx,) = jnp.nonzero(is_max | is_min, size=max_count, fill_value=0)
    valid = jnp.arange(max_count) < jnp.sum(is_max | is_min)

    def slope(s):
        return jax.jvp(b, (s,), (jnp.ones_like(s),))[1]

    def refine(i, mx):
        lo, c, hi = t_ext[i], t_ext[i + 1], t_ext[i + 2]
        guess = _parabola_vertex(lo, c, hi, v_ext[i], v_ext[i + 1], v_ext[i + 2])
        guess = jnp.where(jnp.isfinite(guess) & (guess > lo) & (guess < hi), guess, c)
        # A maximum of b: its slope decreases through zero; a minimum: it increases.
        return _bracketed_newton(slope, lo, hi, guess, 2 * _FOLD_STEPS, increasing=~mx)

    mx = is_max[idx]
    s = jax.vmap(refine)(idx, mx)
    return s, jax.vmap(b)(s), mx, valid


@compiled("kind", "n", "m", "max_points")
def turning_points(kind: str, n: int, m: int, theta, e, omega=TWO_PI, g=STANDARD_GRAVITY,
                   max_points: int = 4) -> Turning:
    """Return the turning points of ``A(rho)`` in the (n, m) identity range: the folds of the family.

    Minima of ``A`` are existence edges (two orbits appear as ``A`` grows through them), maxima are
    where two orbits disappear. Located by safeguarded Newton on ``d(1/A)/drho = 0`` from a tabulation
    of ``1/A`` (geometric next to each pole). At most ``max_points``, in increasing ``rho``.
    """
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    dtype = jnp.result_type(theta, e, omega, g, float)
    k = 2 * m - 1

    def piece(u_lo, b, t, v, ends):
        s, val, mx, ok = _extrema(b, t, v, ends, max_points)
        return (u_lo + s) / k, 1.0 / val, mx, ok

    rho, amp, mn, ok = (a.reshape(-1) for a in _over_pieces(kind, n, m, theta, e, omega, g, dtype, piece))
    order = jnp.argsort(jnp.where(ok, rho, jnp.inf))[:max_points]
    ok = ok[order]
    return Turning(jnp.where(ok, rho[order], jnp.nan), jnp.where(ok, amp[order], jnp.nan), mn[order] & ok, ok)


@compiled("kind", "n", "m", "max_roots")
def all_period_two(kind: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY,
                   max_roots: int = 4):
    """Return ``(rho[max_roots], valid[max_roots])``: every period-two (n, m) orbit at ``amplitude``.

    Every root of ``A(rho) = amplitude`` (ii) in the identity range, in increasing ``rho`` (NaN and
    False past the last). Each piece between poles is tabulated (independently of ``amplitude``),
    its turning points refined (:func:`turning_points`), and each monotone stretch between them that
    crosses ``amplitude`` is solved by safeguarded Newton. The phases of each orbit follow from
    :func:`phases_of_rho`; :func:`wedgejax.orbits.rotational_orbit` with ``rho=`` builds it. A root
    ``rho`` and ``2n/(2m - 1) - rho`` (when both are in range) are the same orbit started at the
    other edge (the two flights swapped).
    """
    _check(kind, n, m)
    theta, e, omega, g = _params(theta, e, omega, g)
    amplitude = as_array(amplitude)
    dtype = jnp.result_type(theta, e, omega, g, amplitude, float)
    k = 2 * m - 1
    target = 1.0 / amplitude

    def piece(u_lo, b, t, v, ends):
        s_x, v_x, _, ok_x = _extrema(b, t, v, ends, t.shape[0])
        # Monotone stretches: the nodes and the refined extrema, sorted; the ends close the piece.
        s_all = jnp.concatenate([jnp.zeros(1, dtype), t, jnp.where(ok_x, s_x, 2.0), jnp.ones(1, dtype)])
        v_all = jnp.concatenate([ends[:1], v, jnp.where(ok_x, v_x, 0.0), ends[1:]])
        order = jnp.argsort(s_all)
        s_all, v_all = s_all[order], v_all[order]
        inside = s_all <= 1.0
        f = v_all - target
        cross = inside[:-1] & inside[1:] & ((f[:-1] < 0.0) != (f[1:] < 0.0))
        (idx,) = jnp.nonzero(cross, size=max_roots, fill_value=0)
        valid = jnp.arange(max_roots) < jnp.sum(cross)

        def solve(i):
            lo, hi, f_lo, f_hi = s_all[i], s_all[i + 1], f[i], f[i + 1]
            guess = lo + f_lo / (f_lo - f_hi) * (hi - lo)
            guess = jnp.where(jnp.isfinite(guess) & (guess > lo) & (guess < hi), guess, 0.5 * (lo + hi))
            inc = f_hi > f_lo
            s = _bracketed_newton(lambda s: amplitude * b(s) - 1.0, lo, hi, guess, 4 * _ROOT_STEPS, inc)
            return s, jnp.abs(amplitude * b(s) - 1.0)

        s, res = jax.vmap(solve)(idx)
        return (u_lo + s) / k, valid & (res <= tolerance(dtype))

    rho, ok = (a.reshape(-1) for a in _over_pieces(kind, n, m, theta, e, omega, g, dtype, piece))
    order = jnp.argsort(jnp.where(ok, rho, jnp.inf))[:max_roots]
    ok = ok[order]
    return jnp.where(ok, rho[order], jnp.nan), ok


__all__ = [
    "PaperBranch",
    "Turning",
    "all_period_two",
    "amplitude_of_rho",
    "branch_phases",
    "paper_branch",
    "paper_branch_fold",
    "paper_branch_rho",
    "phases_of_rho",
    "tolerance",
    "turning_points",
]
