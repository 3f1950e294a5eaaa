"""Characteristic polynomials of return-map Jacobians: coefficients, roots, Schur-Cohn tests and margins.

Pure numerics, no model: everything here takes a Jacobian ``(..., d, d)`` or a monic polynomial
``(..., d + 1)`` (highest power first) and works under ``jit``, ``vmap`` and ``grad``.

* :func:`characteristic_polynomial`: principal-minor sums written out over scalars (``d <= 4``);
* :func:`schur_cohn`: the Schur-Cohn (Jury) reflection coefficients, all of modulus < 1 iff every
  root is strictly inside the unit circle;
* :func:`polynomial_roots`, :func:`differentiable_roots`: closed forms up to quartics (Aberth-Ehrlich
  beyond), with derivatives by implicit differentiation of ``p(z) = 0``;
* the *margins* that vanish where a multiplier crosses the unit circle: :func:`fold_margin`
  (``det(I - J)``, a multiplier +1), :func:`flip_margin` (``det(I + J)``, -1),
  :func:`neimark_sacker_margin` (``det(I - J ^ J)``, a product 1), and :func:`critical_pair`.

Used by :mod:`wedgejax.multipliers` (classes) and :mod:`wedgejax.boundary` (typed boundaries).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .compiled import compiled

# A conservative pair with |z| = |lambda + 1/lambda| within this relative distance of 2 is parabolic
# (a double multiplier -1 or +1): at 45 degrees, tan(pi/4) rounds to 1 - 1.1e-16.
PARABOLIC_TOLERANCE = 1e-12


@compiled()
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


@compiled()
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
        # p_{j-1}(z) = (p(z) - k p*(z)) / z, with p*(z) = z^j p(1/z); its leading coefficient is
        # lead (1 - k^2), so for the degrees used here (<= 4) no rescaling is needed.
        q = (p - k[..., None] * p[..., ::-1])[..., 1:]
        p = q
    return jnp.stack(refl, axis=-1)


# The closed forms below work on real and imaginary parts as separate real arrays: XLA's CPU
# code for complex square roots and divisions is scalar and many times slower than the same
# arithmetic written out over real arrays.


def _real_quadratic(b: Array, c: Array):
    """Return ``(re1, im1, re2, im2)``: the roots of ``z^2 + b z + c`` for real ``b, c``, without cancellation."""
    disc = b * b - 4.0 * c
    sq = jnp.sqrt(jnp.abs(disc))
    real = disc >= 0
    r1 = -(b + jnp.where(b >= 0, sq, -sq)) / 2.0  # the root of larger modulus
    r2 = jnp.where(r1 == 0, 0.0, c / jnp.where(r1 == 0, 1.0, r1))  # from the product of the roots
    im = jnp.where(real, 0.0, sq / 2.0)
    return jnp.where(real, r1, -b / 2.0), im, jnp.where(real, r2, -b / 2.0), -im


def _complex_sqrt(x: Array, y: Array):
    """Return the principal square root of ``x + i y`` as ``(re, im)``, without cancellation."""
    m = jnp.hypot(x, y)
    big = jnp.sqrt((m + jnp.abs(x)) / 2.0)
    other = jnp.where(big == 0, 0.0, y / (2.0 * jnp.where(big == 0, 1.0, big)))
    re = jnp.where(x >= 0, big, jnp.abs(other))
    im = jnp.where(x >= 0, other, jnp.where(y >= 0, big, -big))
    return re, im


def _complex_divide(a: Array, b: Array, c: Array, d: Array):
    """Return ``(a + i b) / (c + i d)`` as ``(re, im)`` (Smith's scaling, no overflow)."""
    flip = jnp.abs(c) >= jnp.abs(d)
    ratio = jnp.where(flip, d / jnp.where(c == 0, 1.0, c), c / jnp.where(d == 0, 1.0, d))
    den = jnp.where(flip, c + d * ratio, d + c * ratio)
    den = jnp.where(den == 0, 1.0, den)
    re = jnp.where(flip, a + b * ratio, a * ratio + b) / den
    im = jnp.where(flip, b - a * ratio, b * ratio - a) / den
    return re, im


def _computed_once(*xs):
    """Return ``xs`` unchanged, but computed once and stored.

    XLA counts ``sin``, ``cos``, products and sums as cheap and fuses a value's whole chain into
    every consumer: the resolvent root below was recomputed in 15 fusions (root finding 3.5x
    slower), the characteristic polynomial in each of its uses (3,400 operations a point in a
    sweep instead of 2,200). A loop boundary is where fusion stops: a two-trip loop that adds
    ``0.0`` (not an identity, which XLA would remove) stores the values. Adding zero changes
    nothing but the sign of a zero; derivatives pass through unchanged.
    """
    xs = tuple(jnp.asarray(x) for x in xs)
    floats = [i for i, x in enumerate(xs) if jnp.issubdtype(x.dtype, jnp.inexact)]
    stored = jax.lax.fori_loop(0, 2, lambda i, v: tuple(x + 0.0 * i for x in v), tuple(xs[i] for i in floats))
    out = list(xs)  # integer and boolean values pass as they are
    for i, x in zip(floats, stored):
        out[i] = x
    return out[0] if len(out) == 1 else tuple(out)


def _polish_cubic(u: Array, b: Array, c: Array, d: Array, steps: int = 2) -> Array:
    """Return ``u`` after Newton steps on ``u^3 + b u^2 + c u + d`` (restores full relative accuracy).

    The steps run in a loop, not unrolled, on purpose: a loop boundary makes ``u`` computed once
    (see :func:`_computed_once`; the Cardano/Viete chain was copied into 15 consumers). A step is
    taken only where it is small against the size of the roots: at a double root ``f'`` is
    rounding noise, and a full step threw the root across the axis (a quartic with a double real
    root got four complex roots, its spectral radius 60 % off).
    """
    scale = jnp.abs(b) + jnp.sqrt(jnp.abs(c)) + jnp.cbrt(jnp.abs(d))  # bounds every root's modulus (Fujiwara)

    def step(_, u):
        f = ((u + b) * u + c) * u + d
        df = (3.0 * u + 2.0 * b) * u + c
        du = f / jnp.where(df == 0, 1.0, df)
        ok = (df != 0) & jnp.isfinite(du) & (jnp.abs(du) <= 1e-6 * (scale + jnp.abs(u)))
        return jnp.where(ok, u - du, u)

    return jax.lax.fori_loop(0, steps, step, u)


def _cubic_dominant_real_root(b: Array, c: Array, d: Array) -> Array:
    """Return the real root of largest modulus of ``u^3 + b u^2 + c u + d`` (Cardano / Viete, then Newton).

    The root of largest modulus is the best conditioned one to deflate or to build a quartic's
    factorisation from: near a multiple root the others cluster, and an error ``eps`` there
    becomes ``sqrt(eps)`` in what is built from it.
    """
    p = c - b * b / 3.0
    q = 2.0 * b**3 / 27.0 - b * c / 3.0 + d
    delta = (q / 2.0) ** 2 + (p / 3.0) ** 3
    # One real root (delta > 0): Cardano, with the cube roots combined without cancellation.
    big = -jnp.where(q >= 0, 1.0, -1.0) * jnp.cbrt(jnp.abs(q) / 2.0 + jnp.sqrt(jnp.maximum(delta, 0.0)))
    one_real = jnp.where(big == 0, 0.0, big - p / (3.0 * jnp.where(big == 0, 1.0, big)))
    # Three real roots (delta <= 0, so p <= 0): Viete's trigonometric form; the largest and the
    # smallest are the candidates for the largest modulus.
    rt = jnp.sqrt(jnp.maximum(-p, 0.0) / 3.0)
    arg = jnp.where(rt == 0, 0.0, -q / (2.0 * jnp.where(rt == 0, 1.0, rt**3)))
    third = jnp.arccos(jnp.clip(arg, -1.0, 1.0)) / 3.0
    hi = 2.0 * rt * jnp.cos(third)
    lo = 2.0 * rt * jnp.cos(third + 2.0 * jnp.pi / 3.0)
    shift = b / 3.0
    three_real = jnp.where(jnp.abs(hi - shift) >= jnp.abs(lo - shift), hi, lo)
    return _polish_cubic(jnp.where(delta > 0, one_real, three_real) - shift, b, c, d)


def _newton_polish(c: Array, re: Array, im: Array, steps: int):
    """Return the roots ``re + i im`` of the real polynomial ``c`` (highest power first) after Newton steps.

    A step is taken only where it is small (relative 1e-6): it removes the rounding of a closed
    form; at a multiple root, where the derivative vanishes, Newton would throw the root away.
    """
    d = c.shape[-1] - 1
    for _ in range(steps):
        vr, vi = jnp.ones_like(re), jnp.zeros_like(re)
        dr, di = jnp.zeros_like(re), jnp.zeros_like(re)
        for i in range(1, d + 1):
            dr, di = dr * re - di * im + vr, dr * im + di * re + vi
            vr, vi = vr * re - vi * im + c[..., i : i + 1], vr * im + vi * re
        wr, wi = _complex_divide(vr, vi, dr, di)
        ok = ((dr != 0) | (di != 0)) & (jnp.hypot(wr, wi) <= 1e-6 * (1.0 + jnp.hypot(re, im)))
        re, im = jnp.where(ok, re - wr, re), jnp.where(ok, im - wi, im)
    return re, im


def _cubic_roots(poly: Array):
    a, b, c = poly[..., 1], poly[..., 2], poly[..., 3]
    r = _cubic_dominant_real_root(a, b, c)
    # Deflate: z^3 + a z^2 + b z + c = (z - r)(z^2 + (a + r) z + b + r (a + r)).
    r1, i1, r2, i2 = _real_quadratic(a + r, b + r * (a + r))
    return jnp.stack([r, r1, r2], axis=-1), jnp.stack([jnp.zeros_like(r), i1, i2], axis=-1)


def _quartic_roots(poly: Array):
    """Ferrari-Descartes: shift out the cubic term, factor into two quadratics via the resolvent."""
    a, b, c, d = poly[..., 1], poly[..., 2], poly[..., 3], poly[..., 4]
    a4 = a / 4.0
    # z = y - a/4: y^4 + P y^2 + Q y + R.
    p = b - 6.0 * a4 * a4
    q = c - 2.0 * b * a4 + 8.0 * a4**3
    r = d - c * a4 + b * a4 * a4 - 3.0 * a4**4
    # y^4 + P y^2 + Q y + R = (y^2 + s y + t)(y^2 - s y + v) where u = s^2 solves the resolvent
    # u^3 + 2P u^2 + (P^2 - 4R) u - Q^2 = 0, whose roots are (y_i + y_j)^2 over the ways of pairing
    # the roots. The real one of largest modulus is simple even where the quartic is a perfect
    # square (the square wedge: both pairings {a, -a} give a double root 0).
    u = _cubic_dominant_real_root(2.0 * p, p * p - 4.0 * r, -q * q)
    # u >= 0: s real, two real quadratic factors.
    s = jnp.sqrt(jnp.maximum(u, 0.0))
    flat = s == 0  # Q = 0, the other resolvent roots complex: a biquadratic, t v = R, t + v = P
    q_s = q / jnp.where(flat, 1.0, s)
    half = jnp.sqrt(jnp.maximum(p * p - 4.0 * r, 0.0))
    t = jnp.where(flat, (p - half) / 2.0, (p + u - q_s) / 2.0)
    v = jnp.where(flat, (p + half) / 2.0, (p + u + q_s) / 2.0)
    a1, b1, a2, b2 = _real_quadratic(s, t)
    a3, b3, a4_, b4 = _real_quadratic(-s, v)
    # u < 0: s = i sigma, t = alpha + i beta, v = conj(t); the second factor is the conjugate of the
    # first, so its roots are the conjugates: solve y^2 + i sigma y + t = 0 only.
    sigma = jnp.sqrt(jnp.maximum(-u, 0.0))
    alpha = (p + u) / 2.0
    beta = q / (2.0 * jnp.where(sigma == 0, 1.0, sigma))
    wr, wi = _complex_sqrt(-sigma * sigma - 4.0 * alpha, -4.0 * beta)  # sqrt of the discriminant
    sign = jnp.where(wi >= 0, 1.0, -1.0)  # the sign that avoids cancellation with i sigma
    c1r, c1i = -sign * wr / 2.0, -(sigma + sign * wi) / 2.0  # the root of larger modulus
    c2r, c2i = _complex_divide(alpha, beta, c1r, c1i)  # from the product of the roots
    neg = u < 0
    re = jnp.stack([jnp.where(neg, c1r, a1), jnp.where(neg, c2r, a2), jnp.where(neg, c1r, a3),
                    jnp.where(neg, c2r, a4_)], axis=-1) - a4[..., None]
    im = jnp.stack([jnp.where(neg, c1i, b1), jnp.where(neg, c2i, b2), jnp.where(neg, -c1i, b3),
                    jnp.where(neg, -c2i, b4)], axis=-1)
    return re, im


@compiled("iterations")
def polynomial_roots(poly: Array, iterations: int = 80) -> Array:
    """Return the complex roots of a monic real polynomial (highest power first), shape ``(..., d)``.

    Degrees up to 4 in closed form (quadratic formula; Cardano/Viete for cubics; Ferrari-Descartes
    for quartics, via two quadratic factors), each root polished by one Newton step on the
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
        re, im = _cubic_roots(real) if d == 3 else _quartic_roots(real)
        re, im = _newton_polish(real, re, im, 1)
        return jax.lax.complex(re, im).astype(cdtype)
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


@jax.custom_jvp
def spectral_radius_quartic(c1: Array, c2: Array, c3: Array, c4: Array) -> Array:
    """Return the largest root modulus of ``z^4 + c1 z^3 + c2 z^2 + c3 z + c4`` (real coefficients, any shape).

    :func:`polynomial_roots`' Ferrari-Descartes factorisation written over the four coefficient
    arrays (no stacked ``(..., 5)`` polynomial, no complex dtype): the four candidate roots, the
    one of largest modulus, one guarded Newton step on that root only, its modulus. The same
    roots as :func:`polynomial_roots` (and ``numpy.roots``) to rounding, except at multiple roots,
    where every method is only ``sqrt(eps)`` accurate; it skips the sorting, the stacking and
    the polishing of the three roots whose modulus is not asked for (about a third of the work).
    Derivatives: the implicit-function rule at the root (the closed form's branches would give NaN).
    """
    re, im = _dominant_quartic_root(c1, c2, c3, c4)
    return jnp.sqrt(re * re + im * im)


@spectral_radius_quartic.defjvp
def _spectral_radius_quartic_jvp(primals, tangents):
    """``d|z| = Re(conj(z) dz) / |z|`` with ``dz = -(sum_k dc_k z^(4-k)) / p'(z)`` at the dominant root ``z``."""
    c1, c2, c3, c4 = primals
    re, im = _dominant_quartic_root(c1, c2, c3, c4)
    rho = jnp.sqrt(re * re + im * im)
    # p'(z) = 4 z^3 + 3 c1 z^2 + 2 c2 z + c3 and s = dc1 z^3 + dc2 z^2 + dc3 z + dc4, by Horner over (re, im).
    dpr, dpi = 4.0 * jnp.ones_like(re), jnp.zeros_like(re)
    sr, si = tangents[0] * jnp.ones_like(re), jnp.zeros_like(re)
    for k, (c, dc) in enumerate(zip(primals[:3], tangents[1:])):
        w = 3.0 - k  # the coefficient of z^(2-k) in p'(z)
        dpr, dpi = dpr * re - dpi * im + w * c, dpr * im + dpi * re
        sr, si = sr * re - si * im + dc, sr * im + si * re
    dzr, dzi = _complex_divide(-sr, -si, dpr, dpi)
    return rho, (re * dzr + im * dzi) / rho


spectral_radius_quartic = compiled()(spectral_radius_quartic)  # direct calls: one program (its rule kept)


def _dominant_quartic_root(c1, c2, c3, c4):
    """Return ``(re, im)`` of the root of largest modulus of the real quartic (see :func:`spectral_radius_quartic`)."""
    a4 = c1 / 4.0
    # z = y - c1/4: y^4 + p y^2 + q y + r.
    p = c2 - 6.0 * a4 * a4
    q = c3 - 2.0 * c2 * a4 + 8.0 * a4**3
    r = c4 - c3 * a4 + c2 * a4 * a4 - 3.0 * a4**4
    u = _cubic_dominant_real_root(2.0 * p, p * p - 4.0 * r, -q * q)  # the resolvent, as _quartic_roots
    # u >= 0: (y^2 + s y + t)(y^2 - s y + v), two real quadratic factors.
    s = jnp.sqrt(jnp.maximum(u, 0.0))
    flat = s == 0
    q_s = q / jnp.where(flat, 1.0, s)
    half = jnp.sqrt(jnp.maximum(p * p - 4.0 * r, 0.0))
    t = jnp.where(flat, (p - half) / 2.0, (p + u - q_s) / 2.0)
    v = jnp.where(flat, (p + half) / 2.0, (p + u + q_s) / 2.0)
    real_candidates = (*_real_quadratic(s, t), *_real_quadratic(-s, v))
    # u < 0: one complex factor and its conjugate (see _quartic_roots); conjugates share a modulus.
    sigma = jnp.sqrt(jnp.maximum(-u, 0.0))
    alpha = (p + u) / 2.0
    beta = q / (2.0 * jnp.where(sigma == 0, 1.0, sigma))
    wr, wi = _complex_sqrt(-sigma * sigma - 4.0 * alpha, -4.0 * beta)
    sign = jnp.where(wi >= 0, 1.0, -1.0)
    c1r, c1i = -sign * wr / 2.0, -(sigma + sign * wi) / 2.0
    c2r, c2i = _complex_divide(alpha, beta, c1r, c1i)
    neg = u < 0
    pairs = [(jnp.where(neg, cr, real_candidates[2 * k]) - a4, jnp.where(neg, ci, real_candidates[2 * k + 1]))
             for k, (cr, ci) in enumerate(((c1r, c1i), (c2r, c2i), (c1r, c1i), (c2r, c2i)))]
    re, im = pairs[0]
    best = re * re + im * im
    for pr, pi in pairs[1:]:
        mod = pr * pr + pi * pi
        take = mod > best
        re, im, best = jnp.where(take, pr, re), jnp.where(take, pi, im), jnp.where(take, mod, best)
    # One Newton step on the chosen root, taken only where it is small (as _newton_polish).
    coeffs = (c1, c2, c3, c4)
    vr, vi = jnp.ones_like(re), jnp.zeros_like(re)
    dr, di = jnp.zeros_like(re), jnp.zeros_like(re)
    for c in coeffs:
        dr, di = dr * re - di * im + vr, dr * im + di * re + vi
        vr, vi = vr * re - vi * im + c, vr * im + vi * re
    wr, wi = _complex_divide(vr, vi, dr, di)
    ok = ((dr != 0) | (di != 0)) & (wr * wr + wi * wi <= 1e-12 * (1.0 + best))
    return jnp.where(ok, re - wr, re), jnp.where(ok, im - wi, im)


#: A discriminant of the ``z`` quadratic within this many float64 ulps of its scale is a double pair.
DOUBLE_PAIR_ULPS = 256.0


@compiled()
def reciprocal_quartic_marginal(a: Array, b: Array) -> Array:
    """Return True where ``lambda^4 + a lambda^3 + b lambda^2 + a lambda + 1`` has all roots on the unit circle.

    It is ``lambda^2 (z^2 + a z + b - 2)`` with ``z = lambda + 1/lambda``: marginal where both ``z``
    are real with ``|z| < 2``. A discriminant zero to rounding is a double pair of multipliers on
    the circle, marginal: it is structural where the wedge decouples (``theta = 45`` deg, where the
    two pairs of a period-two orbit coincide), and there its sign is only rounding, so a strict
    ``disc > 0`` would make the class depend on the order of the arithmetic.
    """
    lim = 2.0 * (1.0 - PARABOLIC_TOLERANCE)
    disc = a * a - 4.0 * (b - 2.0)
    scale = 1.0 + a * a + 4.0 * jnp.abs(b - 2.0)
    # float64's ulps in every dtype: below float32's resolution, where its own margins decide.
    band = DOUBLE_PAIR_ULPS * float(np.finfo(np.float64).eps) * scale
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    z1, z2 = (-a + sq) / 2.0, (-a - sq) / 2.0
    return (disc > -band) & (jnp.abs(z1) < lim) & (jnp.abs(z2) < lim)


def _reciprocal_marginal(poly: Array) -> Array:
    """Return True where a reciprocal polynomial of degree 2 or 4 has all roots on the unit circle."""
    d = poly.shape[-1] - 1
    lim = 2.0 * (1.0 - PARABOLIC_TOLERANCE)
    if d == 2:
        return jnp.abs(poly[..., 1]) < lim
    if d == 4:
        return reciprocal_quartic_marginal(poly[..., 1], poly[..., 2])
    return jnp.zeros(poly.shape[:-1], dtype=bool)


@compiled()
def reciprocal_margin(poly: Array) -> Array:
    """Return how far a reciprocal polynomial of degree 2 or 4 is from changing :func:`_reciprocal_marginal`.

    The smallest of the distances of its decision quantities from their thresholds (``|z| = 2`` for
    each ``z = lambda + 1/lambda``, and the discriminant of the ``z`` quadratic, scaled by its
    coefficients): where it is below the working precision the marginal/unstable verdict is not
    decided. Infinite for other degrees.
    """
    d = poly.shape[-1] - 1
    if d == 2:
        return jnp.abs(2.0 - jnp.abs(poly[..., 1]))
    if d == 4:
        a, b = poly[..., 1], poly[..., 2]
        disc = a * a - 4.0 * (b - 2.0)
        sq = jnp.sqrt(jnp.abs(disc))
        z1, z2 = (-a + sq) / 2.0, (-a - sq) / 2.0
        scale = 1.0 + a * a + 4.0 * jnp.abs(b - 2.0)
        return jnp.minimum(jnp.abs(disc) / scale, jnp.minimum(jnp.abs(2.0 - jnp.abs(z1)), jnp.abs(2.0 - jnp.abs(z2))))
    return jnp.full(poly.shape[:-1], jnp.inf, poly.dtype)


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


differentiable_roots = compiled()(differentiable_roots)  # direct calls: one program (its rule kept)


def _deflate_unit(poly: Array) -> Array:
    """Divide a monic polynomial by ``(lambda - 1)`` (synthetic division), dropping the remainder."""
    out = [poly[..., 0]]
    for i in range(1, poly.shape[-1] - 1):
        out.append(poly[..., i] + out[-1])
    return jnp.stack(out, axis=-1)


# ----------------------------------------------------------------------------------------
# Test functions of the characteristic polynomial.
# ----------------------------------------------------------------------------------------


def companion(poly: Array) -> Array:
    """Return the companion matrix of a monic polynomial (highest power first), shape ``(..., d, d)``.

    Its characteristic polynomial is ``poly``, so it has the same eigenvalues as ``J``.
    """
    d = poly.shape[-1] - 1
    top = -poly[..., None, 1:]
    below = jnp.broadcast_to(jnp.eye(d - 1, d, dtype=poly.dtype), poly.shape[:-1] + (d - 1, d))
    return jnp.concatenate([top, below], axis=-2)


def second_compound(mat: Array) -> Array:
    """Return the second compound (bialternate square) of ``mat``: all 2x2 minors.

    Rows and columns are the pairs ``i < j`` in lexicographic order; its eigenvalues are the
    products ``lambda_i lambda_j`` of the eigenvalues of ``mat``. Shape ``(..., D, D)``, ``D = d(d-1)/2``.
    """
    d = mat.shape[-1]
    i, j = np.triu_indices(d, 1)
    a = mat[..., i[:, None], i[None, :]] * mat[..., j[:, None], j[None, :]]
    b = mat[..., i[:, None], j[None, :]] * mat[..., j[:, None], i[None, :]]
    return a - b


def fold_margin(poly: Array) -> Array:
    """Return ``p(1) = det(I - J)``: zero where a multiplier is 1 (fold)."""
    return jnp.sum(poly, axis=-1)


def flip_margin(poly: Array) -> Array:
    """Return ``(-1)^d p(-1) = det(I + J)``: zero where a multiplier is -1 (flip)."""
    d = poly.shape[-1] - 1
    signs = (-1.0) ** (d - np.arange(d + 1))  # (-1)^(power) for each coefficient
    return (-1.0) ** d * jnp.sum(poly * signs, axis=-1)


def _determinant(mat: Array) -> Array:
    """Return the determinant of a small matrix by cofactor expansion (no pivoting: smooth, cheap to compile)."""
    d = mat.shape[-1]
    if d == 1:
        return mat[..., 0, 0]
    if d == 2:
        return mat[..., 0, 0] * mat[..., 1, 1] - mat[..., 0, 1] * mat[..., 1, 0]
    if d > 5:
        return jnp.linalg.det(mat)
    total = 0.0
    for j in range(d):
        minor = jnp.delete(jnp.delete(mat, 0, axis=-2), j, axis=-1)
        total = total + (-1.0) ** j * mat[..., 0, j] * _determinant(minor)
    return total


def schur_cohn_inner(poly: Array) -> Array:
    """Return the Schur-Cohn (Jury) inner matrix ``X - Y`` of size ``d - 1`` of a polynomial.

    With ``a_k`` the coefficient of ``lambda^k``: ``X`` is upper-triangular Toeplitz with first row
    ``a_d, a_{d-1}, ..., a_2`` and ``Y`` lower-anti-triangular Hankel with last row ``a_0, ..., a_{d-2}``.
    Its determinant is ``prod_{i<j} (1 - lambda_i lambda_j)`` for a monic polynomial (the
    classical result behind Jury's "inners" test; checked in the tests against the second compound).
    """
    d = poly.shape[-1] - 1
    a = poly[..., ::-1]  # a[..., k] multiplies lambda^k
    n = d - 1
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x_idx = np.where(j >= i, d - (j - i), 0)
    y_idx = np.where(i + j >= n - 1, i + j - (n - 1), 0)
    x = jnp.where(j >= i, a[..., x_idx], 0.0)
    y = jnp.where(i + j >= n - 1, a[..., y_idx], 0.0)
    return x - y


def neimark_sacker_margin(poly: Array) -> Array:
    """Return ``det(I - J ^ J) = prod_{i<j} (1 - lambda_i lambda_j)`` of a monic polynomial.

    Zero where two multipliers have product 1: a complex pair on the unit circle (Neimark-Sacker)
    or a real reciprocal pair. Evaluated as the determinant of the Schur-Cohn inner matrix
    (:func:`schur_cohn_inner`, size ``d - 1``): a polynomial in the coefficients, smooth everywhere.
    """
    d = poly.shape[-1] - 1
    if d < 2:
        return jnp.ones(poly.shape[:-1], poly.dtype)
    return _determinant(schur_cohn_inner(poly))


def stability_margins(poly: Array) -> Array:
    """Return ``(fold, flip, neimark-sacker)`` margins, shape ``(..., 3)``; all > 0 where stable."""
    return jnp.stack([fold_margin(poly), flip_margin(poly), neimark_sacker_margin(poly)], axis=-1)


def critical_pair(roots: Array) -> tuple[Array, Array]:
    """Return ``(q, product)`` of the pair of multipliers whose product is nearest 1.

    ``q = lambda_i + lambda_j`` (real for a conjugate or a real pair): ``|q| < 2`` for a complex pair
    on the unit circle, ``q = 2 cos(phi)`` with ``phi`` the pair's angle; ``|q| > 2`` for a real
    reciprocal pair. Strong resonances: ``q = 2`` (1:1), ``-2`` (1:2), ``-1`` (1:3), ``0`` (1:4).
    """
    d = roots.shape[-1]
    i, j = np.triu_indices(d, 1)
    prod = roots[..., i] * roots[..., j]
    best = jnp.argmin(jnp.abs(prod - 1.0), axis=-1)
    q = jnp.take_along_axis(roots[..., i] + roots[..., j], best[..., None], -1)[..., 0]
    return jnp.real(q), jnp.take_along_axis(prod, best[..., None], -1)[..., 0]
