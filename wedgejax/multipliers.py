"""Return-map Jacobians, their multipliers and the stability class of a periodic orbit.

The Jacobian of the ``k``-impact return map is ``jax.jacfwd`` of the map itself at the orbit, on
the coordinates the map depends on: ``(V_r, V_n, R)`` for autonomous edge laws (the paper's 3-D
map), ``(V_r, V_n, R, phase)`` for driven edges (the paper's (65)), ``(v, phase)`` for the ball.

Stability is decided from the characteristic polynomial, without an eigen-solver, so that it runs
on any device:

* dissipative maps: the Schur-Cohn (Jury) test, all roots strictly inside the unit circle;
* conservative maps (``e = 1``, or the elastic-compensation law): one multiplier is exactly 1 where
  energy is conserved or the orbits form a one-parameter family, and the rest come in reciprocal
  pairs. The factor ``(lambda - 1)`` is divided out exactly and the reciprocal rest is tested with
  ``z = lambda + 1/lambda``: all multipliers lie on the unit circle (marginal) iff every ``z`` is
  real and in ``(-2, 2)``. No tolerance on ``|lambda| = 1`` is involved. The parabolic case
  ``|z| = 2`` (the square wedge, Proposition 1) is unstable: the dynamics there are linear and
  perturbations grow linearly.

Multipliers themselves come from the polynomial's roots (closed forms up to quartics, written
out over the batch's scalar entries for speed under ``vmap``; Aberth-Ehrlich iteration for higher
degrees), reported as complex numbers.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .models import BallState, iterate, step_function
from .orbits import Orbit, active_coordinates
from .params import BouncingBall, ElasticCompensation, NormalWedge, RotationalWedge, Sinusoid, State


class Stability(enum.IntEnum):
    """Stability class of a periodic orbit."""

    STABLE = 0  # exponentially stable: every multiplier strictly inside the unit circle
    MARGINAL = 1  # conservative map, every multiplier on the unit circle
    UNSTABLE = 2
    NONE = 3  # no orbit

    @property
    def label(self) -> str:
        return self.name.lower()


LABELS = tuple(s.label for s in Stability)

# A conservative pair with |z| = |lambda + 1/lambda| within this relative distance of 2 is parabolic
# (a double multiplier -1 or +1): at 45 degrees, tan(pi/4) rounds to 1 - 1.1e-16.
PARABOLIC_TOLERANCE = 1e-12


class Multipliers(NamedTuple):
    """Floquet multipliers of a periodic orbit and its stability.

    ``multipliers``: complex, shape ``(..., d)``; ``spectral_radius``: largest modulus;
    ``stability``: :class:`Stability` code; ``jury``: Schur-Cohn reflection coefficients of the
    characteristic polynomial (stable iff all have modulus < 1), shape ``(..., d)``;
    ``polynomial``: monic characteristic polynomial, highest power first, shape ``(..., d + 1)``.
    """

    multipliers: Array
    spectral_radius: Array
    stability: Array
    jury: Array
    polynomial: Array


def return_map(orbit: Orbit):
    """Return ``f(x) -> P^k(x)`` on the active coordinates, with the rest of the state held at the orbit."""
    params = orbit.params
    k = orbit.period
    if isinstance(params, BouncingBall):
        def f(x):
            s, _ = iterate_ball(BallState.from_vector(x), params, k)
            return s.vector()
        return f
    d = active_coordinates(params)
    x0 = orbit.state.vector()

    def f(y):
        x = jnp.concatenate([y, x0[d:]])
        nxt, _ = iterate(State.from_vector(x), params, k)
        return nxt.vector()[:d]

    return f


def iterate_ball(state: BallState, params: BouncingBall, k: int):
    step = step_function(params)
    times = []
    for _ in range(k):
        state, t = step(state, params)
        times.append(t)
    return state, jnp.stack(times, -1)


def jacobian(orbit: Orbit) -> Array:
    """Return the Jacobian of the orbit's ``k``-impact return map at the orbit, by ``jax.jacfwd``."""
    f = return_map(orbit)
    if isinstance(orbit.params, BouncingBall):
        x0 = orbit.state.vector()
    else:
        x0 = orbit.state.vector()[: active_coordinates(orbit.params)]
    return jax.jacfwd(f)(x0)


def characteristic_polynomial(jac: Array) -> Array:
    """Return the monic characteristic polynomial ``det(lambda I - J)``, highest power first.

    Shape ``(..., d + 1)``. For ``d <= 4`` the coefficients are the sums of principal minors
    (``(-1)^k E_k``), written out over the scalar entries: under ``vmap`` this is many times cheaper
    than batched 3x3/4x4 matrix products, and more accurate (no cancellation between the large
    traces of ``J^k``: the determinant of a one-impact Jacobian, exactly ``e``, comes out to 1e-14
    where the Faddeev-LeVerrier recursion loses eight digits). Larger ``d`` use Faddeev-LeVerrier.
    """
    d = jac.shape[-1]
    one = jnp.ones(jac.shape[:-2], jac.dtype)
    if d > 4:
        coeffs = [one]
        eye = jnp.eye(d, dtype=jac.dtype)
        mk = jnp.zeros_like(jac)
        for k in range(1, d + 1):
            mk = jac @ mk + coeffs[-1][..., None, None] * eye
            coeffs.append(-jnp.trace(jac @ mk, axis1=-2, axis2=-1) / k)
        return jnp.stack(coeffs, axis=-1)
    a = [[jac[..., i, j] for j in range(d)] for i in range(d)]

    def minor2(r0, r1, c0, c1):
        return a[r0][c0] * a[r1][c1] - a[r0][c1] * a[r1][c0]

    def minor3(i, j, k):  # principal minor on rows and columns (i, j, k), expanded along row i
        return a[i][i] * minor2(j, k, j, k) - a[i][j] * minor2(j, k, i, k) + a[i][k] * minor2(j, k, i, j)

    coeffs = [one, -sum(a[i][i] for i in range(d))]
    if d >= 2:
        coeffs.append(sum(minor2(i, j, i, j) for i in range(d) for j in range(i + 1, d)))
    if d == 3:
        coeffs.append(-minor3(0, 1, 2))
    if d == 4:
        coeffs.append(-(minor3(0, 1, 2) + minor3(0, 1, 3) + minor3(0, 2, 3) + minor3(1, 2, 3)))
        # Laplace expansion along rows (0, 1): complementary 2x2 minors.
        det = (minor2(0, 1, 0, 1) * minor2(2, 3, 2, 3) - minor2(0, 1, 0, 2) * minor2(2, 3, 1, 3)
               + minor2(0, 1, 0, 3) * minor2(2, 3, 1, 2) + minor2(0, 1, 1, 2) * minor2(2, 3, 0, 3)
               - minor2(0, 1, 1, 3) * minor2(2, 3, 0, 2) + minor2(0, 1, 2, 3) * minor2(2, 3, 0, 1))
        coeffs.append(det)
    return jnp.stack(coeffs, axis=-1)


def schur_cohn(poly: Array) -> Array:
    """Return the Schur-Cohn reflection coefficients of a real polynomial (highest power first).

    All roots lie strictly inside the unit circle iff every coefficient has modulus < 1 (the Jury
    stability criterion in its recursive form). Shape ``(..., d)``.
    """
    p = poly[..., ::-1]  # lowest power first: p[0] + p[1] z + ... + p[d] z^d
    refl = []
    d = p.shape[-1] - 1
    for _ in range(d):
        lead, const = p[..., -1], p[..., 0]
        k = const / lead
        refl.append(k)
        # p_{j-1}(z) = (p(z) - k p*(z)) / z, with p*(z) = z^j p(1/z); then normalise.
        q = (p - k[..., None] * p[..., ::-1])[..., 1:]
        p = q
    return jnp.stack(refl, axis=-1)


def _quadratic_roots(b: Array, c: Array, cdtype) -> tuple[Array, Array]:
    """Return the roots of ``z^2 + b z + c`` for real ``b, c``, without cancellation."""
    disc = b * b - 4.0 * c
    sq = jnp.sqrt(jnp.abs(disc))
    r1 = -(b + jnp.where(b >= 0, sq, -sq)) / 2.0  # the root of larger modulus
    r2 = jnp.where(r1 == 0, 0.0, c / jnp.where(r1 == 0, 1.0, r1))  # from the product of the roots
    real = disc >= 0
    z1 = jnp.where(real, r1, -b / 2.0) + 1j * jnp.where(real, 0.0, sq / 2.0)
    z2 = jnp.where(real, r2, -b / 2.0) - 1j * jnp.where(real, 0.0, sq / 2.0)
    return z1.astype(cdtype), z2.astype(cdtype)


def _cubic_largest_real_root(b: Array, c: Array, d: Array) -> Array:
    """Return the largest real root of ``u^3 + b u^2 + c u + d`` (Cardano / Viete, then Newton)."""
    p = c - b * b / 3.0
    q = 2.0 * b**3 / 27.0 - b * c / 3.0 + d
    delta = (q / 2.0) ** 2 + (p / 3.0) ** 3
    # One real root (delta > 0): Cardano, with the cube roots combined without cancellation.
    big = -jnp.where(q >= 0, 1.0, -1.0) * jnp.cbrt(jnp.abs(q) / 2.0 + jnp.sqrt(jnp.maximum(delta, 0.0)))
    one_real = jnp.where(big == 0, 0.0, big - p / (3.0 * jnp.where(big == 0, 1.0, big)))
    # Three real roots (delta <= 0, so p <= 0): Viete's trigonometric form, the largest branch.
    rt = jnp.sqrt(jnp.maximum(-p, 0.0) / 3.0)
    arg = jnp.where(rt == 0, 0.0, -q / (2.0 * jnp.where(rt == 0, 1.0, rt**3)))
    three_real = 2.0 * rt * jnp.cos(jnp.arccos(jnp.clip(arg, -1.0, 1.0)) / 3.0)
    u = jnp.where(delta > 0, one_real, three_real) - b / 3.0
    for _ in range(2):  # Newton restores full relative accuracy lost to cancellation above
        f = ((u + b) * u + c) * u + d
        df = (3.0 * u + 2.0 * b) * u + c
        u_new = u - f / jnp.where(df == 0, 1.0, df)
        u = jnp.where((df != 0) & jnp.isfinite(u_new), u_new, u)
    return u


def _newton_polish(c: Array, z: Array, steps: int) -> Array:
    """Return the roots ``z`` of the polynomial ``c`` (complex, highest power first) after Newton steps."""
    d = c.shape[-1] - 1
    for _ in range(steps):
        val = jnp.ones_like(z)
        der = jnp.zeros_like(z)
        for i in range(1, d + 1):
            der = der * z + val
            val = val * z + c[..., i : i + 1]
        w = val / jnp.where(der == 0, 1.0, der)
        z = jnp.where((der != 0) & jnp.isfinite(w), z - w, z)
    return z


def _cubic_roots(poly: Array, cdtype) -> Array:
    a, b, c = poly[..., 1], poly[..., 2], poly[..., 3]
    r = _cubic_largest_real_root(a, b, c)
    # Deflate: z^3 + a z^2 + b z + c = (z - r)(z^2 + (a + r) z + b + r (a + r)).
    z1, z2 = _quadratic_roots(a + r, b + r * (a + r), cdtype)
    return jnp.stack([r.astype(cdtype), z1, z2], axis=-1)


def _quartic_roots(poly: Array, cdtype) -> Array:
    """Ferrari-Descartes: shift out the cubic term, factor into two real quadratics via the resolvent."""
    a, b, c, d = poly[..., 1], poly[..., 2], poly[..., 3], poly[..., 4]
    a4 = a / 4.0
    # z = y - a/4: y^4 + P y^2 + Q y + R.
    p = b - 6.0 * a4 * a4
    q = c - 2.0 * b * a4 + 8.0 * a4**3
    r = d - c * a4 + b * a4 * a4 - 3.0 * a4**4
    # y^4 + P y^2 + Q y + R = (y^2 + s y + t)(y^2 - s y + v) with u = s^2 a root of the resolvent
    # u^3 + 2P u^2 + (P^2 - 4R) u - Q^2; its largest root is >= 0, so s, t, v are real.
    u = jnp.maximum(_cubic_largest_real_root(2.0 * p, p * p - 4.0 * r, -q * q), 0.0)
    s = jnp.sqrt(u)
    flat = s == 0  # then Q = 0 and P^2 >= 4R: a biquadratic with real t, v
    q_s = q / jnp.where(flat, 1.0, s)
    half = jnp.sqrt(jnp.maximum(p * p - 4.0 * r, 0.0))
    t = jnp.where(flat, (p - half) / 2.0, (p + u - q_s) / 2.0)
    v = jnp.where(flat, (p + half) / 2.0, (p + u + q_s) / 2.0)
    z1, z2 = _quadratic_roots(s, t, cdtype)
    z3, z4 = _quadratic_roots(-s, v, cdtype)
    return jnp.stack([z1, z2, z3, z4], axis=-1) - a4[..., None].astype(cdtype)


def polynomial_roots(poly: Array, iterations: int = 80) -> Array:
    """Return the complex roots of a monic real polynomial (highest power first), shape ``(..., d)``.

    Degrees up to 4 in closed form (quadratic formula; Cardano/Viete for cubics; Ferrari-Descartes
    for quartics, via two real quadratic factors), each root polished by one Newton step on the
    polynomial; higher degrees by ``iterations`` steps of the Aberth-Ehrlich simultaneous
    iteration. Only arithmetic, no eigen-solver: it runs on any device, and under ``vmap`` the
    closed forms cost a small fraction of an iteration scheme. Roots agree with
    ``numpy.linalg.eigvals`` of the companion matrix to rounding except at multiple roots, where
    both are only ``sqrt(eps)`` accurate.
    """
    d = poly.shape[-1] - 1
    cdtype = jnp.result_type(poly.dtype, jnp.complex64)
    c = poly.astype(cdtype)
    if d == 1:
        return -c[..., 1:2]
    if d == 2:
        b, cc = c[..., 1], c[..., 2]
        sq = jnp.sqrt(b * b - 4.0 * cc)
        # Avoid cancellation: the larger root first, the other from the product of the roots.
        s = jnp.where(jnp.real(jnp.conj(b) * sq) >= 0, sq, -sq)
        r1 = -(b + s) / 2.0
        r2 = jnp.where(r1 == 0, 0.0, cc / jnp.where(r1 == 0, 1.0, r1))
        return jnp.stack([r1, r2], axis=-1)
    if d in (3, 4):
        real = jnp.real(poly) if jnp.iscomplexobj(poly) else poly
        z = _cubic_roots(real, cdtype) if d == 3 else _quartic_roots(real, cdtype)
        return _newton_polish(c, z, 1)
    radius = jnp.maximum(jnp.abs(c[..., -1]) ** (1.0 / d), 1e-3)
    angles = 2.0 * jnp.pi * jnp.arange(d) / d + 0.4
    z = radius[..., None] * jnp.exp(1j * angles).astype(cdtype)

    def horner(z):
        val = jnp.ones_like(z)
        der = jnp.zeros_like(z)
        for i in range(1, d + 1):
            der = der * z + val
            val = val * z + c[..., i : i + 1]
        return val, der

    def body(_, z):
        val, der = horner(z)
        ratio = val / jnp.where(der == 0, 1.0, der)
        diff = z[..., :, None] - z[..., None, :]
        eye = jnp.eye(d, dtype=bool)
        inv = jnp.where(eye, 0.0, 1.0 / jnp.where(eye, 1.0, diff))
        s = jnp.sum(inv, axis=-1)
        w = ratio / (1.0 - ratio * s)
        return jnp.where(jnp.isfinite(w), z - w, z)

    return jax.lax.fori_loop(0, iterations, body, z)


def _is_conservative(params):
    """Return ``(conservative, unit_multiplier)``: traced booleans for the map's structure.

    Other models declare it with a method ``conservative() -> (conservative, unit_multiplier)``.
    """
    if hasattr(params, "conservative"):
        return params.conservative()
    if isinstance(params, NormalWedge):
        if isinstance(params.law, ElasticCompensation):
            true = jnp.ones_like(params.e, dtype=bool)
            return true, true
        elastic = params.e == 1.0
        unit = elastic if not isinstance(params.law, Sinusoid) else jnp.zeros_like(elastic)
        return elastic, unit
    if isinstance(params, (RotationalWedge, BouncingBall)):
        elastic = params.e == 1.0
        return elastic, jnp.zeros_like(elastic)
    raise TypeError(f"unknown parameters {type(params).__name__}")


def _reciprocal_marginal(poly: Array) -> Array:
    """Return True where a reciprocal polynomial of degree 2 or 4 has all roots on the unit circle."""
    d = poly.shape[-1] - 1
    lim = 2.0 * (1.0 - PARABOLIC_TOLERANCE)
    if d == 2:
        return jnp.abs(poly[..., 1]) < lim
    if d == 4:
        # lambda^4 + a lambda^3 + b lambda^2 + a lambda + 1 = lambda^2 (z^2 + a z + b - 2).
        a, b = poly[..., 1], poly[..., 2]
        disc = a * a - 4.0 * (b - 2.0)
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        z1, z2 = (-a + sq) / 2.0, (-a - sq) / 2.0
        return (disc > 0.0) & (jnp.abs(z1) < lim) & (jnp.abs(z2) < lim)
    return jnp.zeros(poly.shape[:-1], dtype=bool)


@jax.custom_jvp
def differentiable_roots(poly: Array) -> Array:
    """:func:`polynomial_roots` with derivatives by implicit differentiation of ``p(z) = 0``.

    ``dz = -(dp)(z) / p'(z)`` for each simple root: exact, cheap, and free of the square roots and
    iterations inside the root formulas (whose own derivatives can be NaN where a branch is
    selected away). At a multiple root the derivative is genuinely infinite.
    """
    return polynomial_roots(poly)


@differentiable_roots.defjvp
def _differentiable_roots_jvp(primals, tangents):
    (poly,), (dpoly,) = primals, tangents
    z = polynomial_roots(poly)
    d = poly.shape[-1] - 1
    c = poly.astype(z.dtype)[..., None, :]
    dc = dpoly.astype(z.dtype)[..., None, :]
    powers = z[..., :, None] ** jnp.arange(d, -1, -1)  # z^d ... z^0
    dp = jnp.sum(dc * powers, axis=-1)
    deriv = jnp.sum(c[..., :-1] * jnp.arange(d, 0, -1) * powers[..., 1:], axis=-1)  # p'(z)
    return z, -dp / deriv


def _deflate_unit(poly: Array) -> Array:
    """Divide a monic polynomial by ``(lambda - 1)`` (synthetic division), dropping the remainder."""
    out = [poly[..., 0]]
    for i in range(1, poly.shape[-1] - 1):
        out.append(poly[..., i] + out[-1])
    return jnp.stack(out, axis=-1)


def analyse(jac: Array, exists: Array, conservative: Array, unit_multiplier: Array) -> Multipliers:
    """Return multipliers, spectral radius and stability class for a Jacobian of shape ``(d, d)``.

    ``exists`` masks non-existent orbits *before* anything is decided: their class is NONE and
    their numbers NaN, whatever the Jacobian holds. ``conservative`` and ``unit_multiplier`` say
    whether the map conserves phase volume and whether one multiplier is exactly 1.
    """
    d = jac.shape[-1]
    jac = jnp.where(exists[..., None, None], jac, jnp.eye(d, dtype=jac.dtype) * 0.5)
    poly = characteristic_polynomial(jac)
    jury = schur_cohn(poly)
    roots = differentiable_roots(poly)
    # The class is discrete: no derivative flows through the tests (their square roots would turn
    # a selected-away branch into NaN gradients).
    fixed = jax.lax.stop_gradient(poly)
    stable = jnp.all(jnp.abs(jax.lax.stop_gradient(jury)) < 1.0, axis=-1) & jnp.all(jnp.isfinite(jury), axis=-1)

    if d in (3, 5):
        rest = _deflate_unit(poly)
        rest_roots = differentiable_roots(rest)
        one = jnp.ones(rest_roots.shape[:-1] + (1,), rest_roots.dtype)
        unit_roots = jnp.concatenate([one, rest_roots], axis=-1)
        roots = jnp.where(unit_multiplier[..., None], unit_roots, roots)
        marginal_unit = _reciprocal_marginal(_deflate_unit(fixed))
    else:
        marginal_unit = jnp.zeros_like(stable)
    marginal_plain = _reciprocal_marginal(fixed)
    marginal = jnp.where(unit_multiplier, marginal_unit, marginal_plain)

    cls = jnp.where(
        conservative,
        jnp.where(marginal, Stability.MARGINAL, Stability.UNSTABLE),
        jnp.where(stable, Stability.STABLE, Stability.UNSTABLE),
    ).astype(jnp.int32)
    cls = jnp.where(exists, cls, jnp.int32(Stability.NONE))
    radius = jnp.max(jnp.abs(roots), axis=-1)
    nan = jnp.nan
    return Multipliers(
        jnp.where(exists[..., None], roots, nan),
        jnp.where(exists, radius, nan),
        cls,
        jnp.where(exists[..., None], jury, nan),
        jnp.where(exists[..., None], poly, nan),
    )


def orbit_stability(orbit: Orbit) -> Multipliers:
    """Return the multipliers and stability of a periodic orbit (NONE where it does not exist).

    The Jacobian is that of the ``k``-impact return map by ``jax.jacfwd``, with the drive offsets
    and edge laws of ``orbit.params`` held fixed.
    """
    jac = jacobian(orbit)
    conservative, unit = _is_conservative(orbit.params)
    exists = orbit.exists & jnp.all(jnp.isfinite(jac))
    return analyse(jac, exists, conservative, unit)
