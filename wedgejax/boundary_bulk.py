"""Typed stability boundaries of the rotational period-one orbits along the amplitude, in bulk.

For the (2m - 1, m) orbits of the rotational wedge (closed form (54)-(58), map (59)-(64), the
family :mod:`wedgejax.kernels` covers) the search along ``A`` at fixed ``theta, e`` needs no scan.
At the orbit ``V_r = 0`` and ``(V_n, R)`` (55), (57) depend on ``theta`` only, and ``A`` enters the
impact (63), (64) only through ``A cos(phi) = A_min`` (58) and

    w = A sin(phi) = sqrt(A^2 - A_min^2),

so every entry of the exact Jacobian is affine in ``w`` (the impact's tangents read
``mu = A (sin(phase) - sin(phi))`` and ``mu_dot = A omega cos(phase)`` at ``mu = 0``). The
characteristic-polynomial coefficients are then affine in ``w`` too, ``c(w) = c0 + w c1``, and the
margins of :mod:`wedgejax.boundary` are polynomials in ``w``:

* fold / branch point ``p(1) = det(I - J)`` and flip ``p(-1) = det(I + J)``: affine, one root each;
* Neimark-Sacker ``det(I - J ^ J)`` (the 3x3 Schur-Cohn inner determinant, cubic in ``c``): a
  cubic in ``w``, at most three roots. Its four coefficients come exactly from nested ``jax.jvp``
  at ``w = 0``; its critical points (roots of a quadratic) cut ``[w_lo, w_hi]`` into monotone
  pieces, the inflection point halves a piece once more, and each piece with a sign change is
  solved by Newton on the cubic from the end where Fourier's condition holds (monotone
  convergence inside the bracket). A root is a Neimark-Sacker point only where the pair of product
  one is complex: with ``p = (lambda^2 - q lambda + 1)(lambda^2 + s lambda + t)``,
  ``q = (c3 - c1) / (1 - c4)`` and ``|q| < 2``;
* existence: ``A = A_min``, in closed form.

``c0, c1`` come from one forward-mode pass per line (``jax.jvp`` in ``w`` of the Jacobian's own
``jvp`` columns), so the per-line cost is one Jacobian with its tangent, independent of the
accuracy asked for, and no point is sampled: nothing thin is missed near the existence edge
(stable slivers 1e-4 of ``A`` wide, branch points however close above ``A_min``). Working in
``w`` also avoids the arccos of (53), whose rounding near ``A_min`` is ``sqrt(eps)`` in ``phi``.

Types follow :func:`wedgejax.boundary.find_boundaries`: a fold-margin zero between two existing
points is a ``branch-point`` (the family does not turn there; it turns only at ``A_min``, which is
the ``existence`` boundary). :func:`wedgejax.boundary.search_lines` is the general route (any model,
any path); this module agrees with it (tests/test_boundary_bulk.py: types equal, locations within
1e-9 rad, about 1e-13 seen), and the classes of the sweep change across the boundaries and nowhere
else. float64 only: float32 is refused (:func:`amplitude_boundaries`). docs/boundaries.md gives the
speed (``benchmarks/bench_boundaries_bulk.py``).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .boundary import BOUNDARY_TYPES, EXISTENCE, FLIP, FOLD, NEIMARK_SACKER
from .kernels import _char_poly, _rows, _stored, covers
from .params import STANDARD_GRAVITY

TWO_PI = 2.0 * np.pi
#: Slots per line: the existence edge, a fold-margin zero, a flip, up to three Neimark-Sacker points.
SLOTS = 6
SLOT_KINDS = (EXISTENCE, FOLD, FLIP, NEIMARK_SACKER, NEIMARK_SACKER, NEIMARK_SACKER)
#: A fold-margin zero inside the family (it exists on both sides) is a branch point (boundary.py).
SLOT_TYPES = tuple(BOUNDARY_TYPES.index(t) for t in
                   ("existence", "branch-point", "flip", "neimark-sacker", "neimark-sacker", "neimark-sacker"))
CHUNK = 16384  # lines per vmapped chunk (memory stays bounded for any number of lines)
NEWTON_STEPS = 64  # the most Newton steps on a Neimark-Sacker piece (monotone, quadratic: ~6 suffice)


class BulkBoundaries(NamedTuple):
    """Boundaries of the (2m - 1, m) orbit on each line ``A in [lo, hi]``; arrays of shape ``(..., SLOTS)``.

    ``amplitude`` [rad]: ascending along the last axis, NaN in unused slots; ``kind``: index in
    :data:`wedgejax.boundary.MARGINS` (``EXISTENCE``: the existence limit ``A_min``), -1 unused;
    ``type``: index in :data:`wedgejax.boundary.BOUNDARY_TYPES`, -1 unused; ``valid``: the slot holds
    a boundary; ``converged``: its Newton steps reached the rounding of ``w`` or a zero of the cubic
    (always for the closed-form slots); ``residual``: the margin of its kind recomputed through the map at the
    boundary (NaN for existence and unused slots). Per line (shape ``(...)``):
    ``minimum_amplitude`` (58) [rad] (NaN where the orbit exists nowhere on the row) and ``count``.
    """

    amplitude: Array
    kind: Array
    type: Array
    valid: Array
    converged: Array
    residual: Array
    minimum_amplitude: Array
    count: Array


# ----------------------------------------------------------------------------------------
# The Jacobian as a function of w = A sin(phi).
# ----------------------------------------------------------------------------------------


def _impact(vr_minus, vn_minus, r, dphase, alpha, e, omega, a_min, w, cos_adv, sin_adv):
    """Return ``(V_r, V_n)`` after the rotated impact (63), with ``A``, ``phi`` as ``(A_min, w)``.

    The impact phase is ``phi + advance + dphase``; with ``A cos(phi) = A_min`` and ``A sin(phi) = w``,
    ``mu = A (sin(phase) - sin(phi)) = w (cos psi - 1) + A_min sin psi`` and
    ``mu_dot = A omega cos(phase) = omega (A_min cos psi - w sin psi)``, ``psi = advance + dphase``,
    expanded to first order in ``dphase`` (exact in value and first derivative at ``dphase = 0``,
    which is all the Jacobian's ``jvp`` columns read). As ``kernels._impact`` otherwise.
    """
    cos_psi, sin_psi = cos_adv - sin_adv * dphase, sin_adv + cos_adv * dphase
    mu = w * (cos_psi - 1.0) + a_min * sin_psi
    mu_dot = omega * (a_min * cos_psi - w * sin_psi)
    c, s = jnp.cos(mu), jnp.sin(mu)
    vn_in = -vn_minus
    kick = (1.0 + e) * r * mu_dot / alpha
    vr = (c**2 - e * s**2) * vr_minus + alpha * (1.0 + e) * s * c * vn_in - kick * alpha * s
    vn = (1.0 + e) * s * c / alpha * vr_minus + (s**2 - e * c**2) * vn_in + kick * c
    return vr, vn


def _polynomial(rows, e, omega, a_min, w):
    """Return ``(c1, c2, c3, c4)`` (stacked, shape (4,)) of the exact Jacobian at ``w``, and ``V_n`` after the impact.

    Four ``jax.jvp`` columns of the map: the three flight tangents of the row (``kernels._rows``)
    pushed through the impact, and the phase column.
    """
    cos_adv, sin_adv = jnp.cos(rows["advance"]), jnp.sin(rows["advance"])

    def impact(vr_minus, vn_minus, r, dphase):
        return _impact(vr_minus, vn_minus, r, dphase, rows["alpha"], e, omega, a_min, w, cos_adv, sin_adv)

    state = (rows["vr_m"], rows["vn_m"], rows["r_n"], jnp.zeros_like(w))
    vn_new = impact(*state)[1]
    cols = []
    for dvr, dvn, dr, dtime in rows["columns"]:
        dphase = omega * dtime
        jvr, jvn = jax.jvp(impact, state, (dvr, dvn, dr, dphase))[1]
        cols.append((jvr, jvn, dr, dphase))
    jvr, jvn = jax.jvp(lambda d: impact(*state[:3], d), (state[3],), (jnp.ones_like(w),))[1]
    cols.append((jvr, jvn, jnp.zeros_like(w), jnp.ones_like(w)))
    a = [[cols[j][i] for j in range(4)] for i in range(4)]
    return jnp.stack(_char_poly(a)), vn_new


def _fold(c):
    return 1.0 + c[0] + c[1] + c[2] + c[3]  # p(1) = det(I - J)


def _flip(c):
    return 1.0 - c[0] + c[1] - c[2] + c[3]  # (-1)^4 p(-1) = det(I + J)


def _neimark_sacker(c):
    """Return ``det`` of the Schur-Cohn inner matrix of ``lambda^4 + c1 lambda^3 + ... + c4`` = ``prod_{i<j}(1 - l_i l_j)``."""
    c1, c2, c3, c4 = c[0], c[1], c[2], c[3]
    # [[1, c1, c2 - c4], [0, 1 - c4, c1 - c3], [-c4, -c3, 1 - c2]] (polynomial.schur_cohn_inner), by its first column
    return ((1.0 - c4) * (1.0 - c2) + c3 * (c1 - c3)) - c4 * (c1 * (c1 - c3) - (c2 - c4) * (1.0 - c4))


MARGIN_FUNCTIONS = {FOLD: _fold, FLIP: _flip, NEIMARK_SACKER: _neimark_sacker}


def _derivatives(f, x, order):
    """Return ``[f(x), f'(x), ..., f^(order)(x)]`` by nested ``jax.jvp`` (exact for a polynomial)."""
    fs = [f]
    for _ in range(order):
        fs.append(partial(lambda g, y: jax.jvp(g, (y,), (jnp.ones_like(y),))[1], fs[-1]))
    return [g(x) for g in fs]


def _quadratic_roots(a, b, c):
    """Return the real roots of ``a x^2 + b x + c`` (NaN where none), in the cancellation-free form."""
    disc = b * b - 4.0 * a * c
    q = -0.5 * (b + jnp.where(b < 0.0, -1.0, 1.0) * jnp.sqrt(jnp.maximum(disc, 0.0)))
    real = disc >= 0.0
    r1 = jnp.where(real & (a != 0.0), q / jnp.where(a != 0.0, a, 1.0), jnp.nan)
    r2 = jnp.where(real & (q != 0.0), c / jnp.where(q != 0.0, q, 1.0), jnp.nan)
    return r1, r2


def _cubic(coef, w):
    """Return ``(N(w), N'(w))`` of the cubic ``N(w) = n0 + n1 w + n2 w^2 + n3 w^3`` (Horner)."""
    n0, n1, n2, n3 = coef
    return n0 + w * (n1 + w * (n2 + w * n3)), n1 + w * (2.0 * n2 + 3.0 * n3 * w)


def _cubic_roots(coef, w_lo, w_hi):
    """Return ``(roots (3,), bracketed (3,), converged (3,))``: the simple roots of the cubic in ``(w_lo, w_hi)``.

    The critical points (the roots of ``N'``) cut ``[w_lo, w_hi]`` into three monotone pieces; a
    piece is bracketed where ``N`` changes sign across it. The inflection point ``-n2 / (3 n3)``
    cuts a piece once more, and the root lies in one half, on which ``N`` is monotone and convex or
    concave: Newton from the end where ``N N'' > 0`` (Fourier's condition) then converges
    monotonically and never leaves the bracket. All three pieces iterate together, until each
    step is at the rounding of ``w`` or ``N`` is exactly 0 (at most ``NEWTON_STEPS`` steps).
    """
    n0, n1, n2, n3 = coef
    r1, r2 = _quadratic_roots(3.0 * n3, 2.0 * n2, n1)
    lo_c, hi_c = jnp.fmin(r1, r2), jnp.fmax(r1, r2)  # NaN where a root is missing

    def clamp(x, a, b):
        return jnp.where(jnp.isfinite(x), jnp.clip(x, a, b), a)

    k1 = clamp(lo_c, w_lo, w_hi)
    k2 = jnp.where(jnp.isfinite(hi_c), jnp.clip(hi_c, k1, w_hi), k1)
    left, right = jnp.stack([w_lo, k1, k2]), jnp.stack([k1, k2, w_hi])
    f_left, f_right = _cubic(coef, left)[0], _cubic(coef, right)[0]
    bracketed = (right > left) & jnp.isfinite(f_left) & jnp.isfinite(f_right) & ((f_left < 0.0) != (f_right < 0.0))
    # Keep the half (cut at the inflection point) that holds the sign change.
    infl = -n2 / (3.0 * n3)
    s = clamp(infl, left, right)
    f_s = _cubic(coef, s)[0]
    first = (f_left < 0.0) != (f_s < 0.0)
    a, b = jnp.where(first, left, s), jnp.where(first, s, right)
    f_a, f_b = jnp.where(first, f_left, f_s), jnp.where(first, f_s, f_right)
    curvature = 2.0 * n2 + 3.0 * n3 * (a + b)  # N'' at the middle: one sign on the half
    x0 = jnp.where((f_a > 0.0) == (curvature > 0.0), a, b)
    x0 = jnp.where(f_a == 0.0, a, jnp.where(f_b == 0.0, b, x0))
    x0 = jnp.where(bracketed, x0, 0.5 * (left + right))

    def cond(state):
        _, done, i = state
        return (i < NEWTON_STEPS) & ~jnp.all(done)

    def body(state):
        x, done, i = state
        f, df = _cubic(coef, x)
        x_new = jnp.clip(x - f / df, a, b)
        stop = (f == 0.0) | ~jnp.isfinite(x_new) | (jnp.abs(x_new - x) <= 4e-16 * jnp.abs(x))
        x_new = jnp.where(stop | done, x, x_new)
        return x_new, done | stop, i + 1

    x, done, _ = jax.lax.while_loop(cond, body, (x0, ~bracketed, jnp.zeros((), jnp.int32)))
    return x, bracketed, done


_SORT_NETWORK = ((0, 5), (1, 3), (2, 4), (1, 2), (3, 4), (0, 3), (2, 5), (0, 1), (2, 3), (4, 5), (1, 2), (3, 4))


def _sort_slots(key):
    """Return ``(key, slot)``: ``key`` (SLOTS,) ascending and the slot each entry came from (ties: lower slot first).

    A 12-comparator sorting network: XLA's sort on CPU costs more than the whole root finding.
    """
    key = list(key)
    slot = [jnp.int32(i) for i in range(SLOTS)]
    for i, j in _SORT_NETWORK:
        swap = (key[i] > key[j]) | ((key[i] == key[j]) & (slot[i] > slot[j]))
        key[i], key[j] = jnp.where(swap, key[j], key[i]), jnp.where(swap, key[i], key[j])
        slot[i], slot[j] = jnp.where(swap, slot[j], slot[i]), jnp.where(swap, slot[i], slot[j])
    return jnp.stack(key), jnp.stack(slot)


def _take(values, slot):
    """Return ``values[slot]`` for a static tuple or a (SLOTS,) array ``values`` (a chain of selects, no gather)."""
    out = jnp.zeros(slot.shape, jnp.asarray(values[0]).dtype)
    for s in range(SLOTS):
        out = jnp.where(slot == s, values[s], out)
    return out


# ----------------------------------------------------------------------------------------
# One line.
# ----------------------------------------------------------------------------------------


def _line(n, m, theta, e, lo, hi, omega, g, residuals):
    """Return the :class:`BulkBoundaries` fields of one line (scalars in, ``(SLOTS,)`` out)."""
    rows = _rows(n, m, theta, e, omega, g)
    f64 = rows["alpha"].dtype
    e, lo, hi, omega, g = (jnp.asarray(x).astype(f64) for x in (e, lo, hi, omega, g))
    a_min = jnp.abs(rows["arg_row"])  # (58): the arccos argument of (53) is A_min / A
    zero = jnp.zeros((), f64)
    (c0, vn_new), (c1, _) = jax.jvp(lambda w: _polynomial(rows, e, omega, a_min, w), (zero,), (jnp.ones_like(zero),))
    # Stored once: else XLA copies the Jacobian's whole chain into every fusion that reads c(w).
    c0, c1, vn_new = _stored(c0, c1, vn_new)
    time = rows["time"]
    # The row conditions of kernels._block (and of the parameters): the orbit exists for every A >= A_min or nowhere.
    row_ok = ((theta > 0.0) & (theta < 0.5 * jnp.pi) & (e >= 0.0) & (e <= 1.0) & (omega > 0.0) & (g > 0.0)
              & (rows["dt"] > 0.0) & (rows["r0"] > 0.0) & jnp.isfinite(time) & (time > 0.0)
              & ~(time > 2.0 * rows["vn0"] / g) & (rows["r_n"] > 0.0) & (vn_new > 0.0)
              & jnp.all(jnp.isfinite(c0)) & jnp.all(jnp.isfinite(c1)) & (lo < hi) & jnp.isfinite(lo + hi))

    def w_of(amplitude):
        return jnp.sqrt(jnp.maximum(amplitude - a_min, 0.0) * (amplitude + a_min))

    w_lo, w_hi = w_of(lo), w_of(hi)
    line_ok = row_ok & (w_hi > w_lo)

    def coefficients(w):
        return c0 + w * c1

    values, valid, converged = [zero], [row_ok & (lo < a_min) & (a_min < hi)], [jnp.ones((), bool)]
    # Fold and flip margins: affine in w, one root each.
    for k in (FOLD, FLIP):
        f0, f1 = jax.jvp(lambda w, k=k: MARGIN_FUNCTIONS[k](coefficients(w)), (zero,), (jnp.ones_like(zero),))
        root = -f0 / jnp.where(f1 != 0.0, f1, jnp.nan)
        values.append(root)
        valid.append(line_ok & jnp.isfinite(root) & (root > w_lo) & (root < w_hi))
        converged.append(jnp.ones((), bool))

    # Neimark-Sacker: a cubic in w; its coefficients exactly, by nested jvp at w = 0.
    d = _derivatives(lambda w: _neimark_sacker(coefficients(w)), zero, 3)
    coef = _stored(d[0], d[1], 0.5 * d[2], d[3] / 6.0, w_lo, w_hi)
    roots, bracketed, done = _cubic_roots(coef[:4], *coef[4:])
    conservative = e == 1.0  # reciprocal multipliers zero the margin identically (boundary.margins_of: NaN)
    c = c0[:, None] + roots[None, :] * c1[:, None]
    q = (c[2] - c[0]) / (1.0 - c[3])  # the sum of the pair with product 1
    ns_valid = line_ok & ~conservative & bracketed & (jnp.abs(q) < 2.0)

    w = jnp.concatenate([jnp.stack(values), roots])
    valid = jnp.concatenate([jnp.stack(valid), ns_valid])
    converged = jnp.concatenate([jnp.stack(converged), done])
    amplitude = jnp.where(jnp.arange(SLOTS) == 0, a_min, jnp.hypot(a_min, w))
    if residuals:  # each margin through the map at its boundary (not the affine form): the check of c(w)
        coeffs = jax.vmap(lambda x: _polynomial(rows, e, omega, a_min, x)[0])(jnp.where(valid, w, 0.0))
        res = jnp.stack([jnp.nan * coeffs[0, 0]] + [MARGIN_FUNCTIONS[k](coeffs[s])
                                                   for s, k in enumerate(SLOT_KINDS) if s > 0])
    else:
        res = jnp.full((SLOTS,), jnp.nan, f64)
    key, slot = _sort_slots(jnp.where(valid, amplitude, jnp.inf))
    valid = key < jnp.inf
    converged, res = _take(converged, slot), _take(res, slot)
    kind = jnp.where(valid, _take(SLOT_KINDS, slot), -1).astype(jnp.int32)
    typ = jnp.where(valid, _take(SLOT_TYPES, slot), -1).astype(jnp.int32)
    return BulkBoundaries(jnp.where(valid, key, jnp.nan), kind, typ, valid, valid & converged,
                          jnp.where(valid, res, jnp.nan), jnp.where(row_ok, a_min, jnp.nan),
                          jnp.sum(valid).astype(jnp.int32))


def amplitude_boundaries(theta, e, lo, hi, omega=TWO_PI, g=STANDARD_GRAVITY, *, model: str = "rotational",
                         n: int = 1, m: int = 1, residuals: bool = False) -> BulkBoundaries:
    """Return every typed boundary of the (2m - 1, m) orbit along ``A in [lo, hi]``, one line per ``theta``.

    ``theta`` [rad], ``e``, ``lo``, ``hi`` [rad], ``omega`` [rad/s], ``g`` [m/s^2] broadcast to the
    lines' shape ``(...)``; the result's arrays have shape ``(..., SLOTS)`` (:class:`BulkBoundaries`):
    the existence limit ``A_min`` (58) where it lies in ``(lo, hi)``, the zeros of the fold margin
    (typed ``branch-point``: the family exists on both sides, as :func:`wedgejax.boundary.find_boundaries`
    types them) and of the flip margin, and up to three Neimark-Sacker points, located to rounding.
    A line with no boundary, or where the orbit exists nowhere, has ``count = 0`` (no error: it is a
    result). ``residuals=True`` also recomputes each margin through the map at its boundary (the
    check of the affine form; about twice the work). Jitted inside; ``jax.jit`` and ``jax.vmap``
    work on it. Inputs of any float dtype are computed in float64.

    Raises ``ValueError`` for another family (it covers the rotational ``(2m - 1, m)`` orbits,
    :func:`wedgejax.kernels.covers`) and where float64 is off (``jax_enable_x64``): in float32 the
    branch points within about 1e-6 of ``A_min`` and the flips near it are lost or misplaced, and
    rows at the family's limits gain boundaries, so float32 is refused rather than answered wrongly.
    """
    if not covers(model, n, m):
        raise ValueError(f"amplitude_boundaries covers the rotational (2m - 1, m) orbits, not {model} ({n}, {m})")
    if jax.dtypes.canonicalize_dtype(jnp.float64) != jnp.float64:  # jax_enable_x64 is off
        raise ValueError("amplitude_boundaries needs float64: enable it with jax.config.update('jax_enable_x64', "
                         "True) (in float32 boundaries near the existence limit are lost or misplaced)")
    # float64 arrays here (not inside the jit): float32 or Python-float inputs reuse the same compilation
    args = (jnp.asarray(x, jnp.float64) for x in (theta, e, lo, hi, omega, g))
    return _amplitude_boundaries(*args, n=int(n), m=int(m), residuals=bool(residuals))


@partial(jax.jit, static_argnames=("n", "m", "residuals"))
def _amplitude_boundaries(theta, e, lo, hi, omega, g, *, n: int, m: int, residuals: bool) -> BulkBoundaries:
    arrays = jnp.broadcast_arrays(*(jnp.asarray(x, jnp.float64) for x in (theta, e, lo, hi, omega, g)))
    shape = arrays[0].shape
    flat = [x.reshape(-1) for x in arrays]
    line = partial(_line, n, m, residuals=residuals)
    size = flat[0].size
    if size > CHUNK:  # chunks of CHUNK lines: one vmapped body, looped (padded: one program); memory stays bounded
        blocks = -(-size // CHUNK)
        padded = [jnp.concatenate([x, jnp.broadcast_to(x[:1], (blocks * CHUNK - size,))]).reshape(blocks, CHUNK)
                  for x in flat]
        out = jax.lax.map(lambda xs: jax.vmap(line)(*xs), padded)
        out = [x.reshape((blocks * CHUNK,) + x.shape[2:])[:size] for x in out]
    else:
        out = jax.vmap(line)(*flat)
    return BulkBoundaries(*(x.reshape(shape + x.shape[1:]) for x in out))


class Hits(NamedTuple):
    """Every valid boundary of a :class:`BulkBoundaries`, flat, sorted by line then ``A``.

    ``line``: the flat index of the line; ``amplitude`` [rad]; ``kind``: index in
    :data:`wedgejax.boundary.MARGINS` (as :class:`wedgejax.boundary.LineHits`); ``type``: index in
    :data:`wedgejax.boundary.BOUNDARY_TYPES`.
    """

    line: np.ndarray
    amplitude: np.ndarray
    kind: np.ndarray
    type: np.ndarray


def hits(result: BulkBoundaries) -> Hits:
    """Return NumPy :class:`Hits` of every valid boundary, sorted by line then ``A`` (flat line index)."""
    valid = np.asarray(result.valid).reshape(-1, SLOTS)
    line, slot = np.nonzero(valid)

    def take(x):
        return np.asarray(x).reshape(-1, SLOTS)[line, slot]

    return Hits(line, take(result.amplitude), take(result.kind), take(result.type))


__all__ = ["SLOTS", "BulkBoundaries", "Hits", "amplitude_boundaries", "hits"]
