"""Fused atlas kernels: the period-one orbits of the rotational wedge, classified in one pass.

The plain path (:func:`wedgejax.family.analyse`) builds an :class:`~wedgejax.orbits.Orbit`, takes
``jax.jacfwd`` of the return map on stacked state vectors, and finds every root of the
characteristic polynomial. For an atlas of the (2m - 1, m) orbits (closed form (54)-(58), map
(59)-(64)) most of that is not needed, and much of the rest depends on one grid axis only:

* the map is written over scalar tuples (no stacked vectors), and its Jacobian is four
  ``jax.jvp`` columns of that map: exact forward-mode AD, no hand-derived formula;
* at the orbit ``V_r = 0`` and ``(V_n, R)`` (55), (57) depend on ``theta`` only, so the flight (2),
  (5) and its tangents are computed once per ``theta`` row and pushed through the per-point impact
  (63) by the chain rule of forward mode;
* the characteristic polynomial is the sums of principal minors over the sixteen scalar entries,
  and the class is the Schur-Cohn (Jury) test on it, as in :mod:`wedgejax.multipliers`, or the
  reciprocal test ``z = lambda + 1/lambda`` where ``e = 1``;
* the spectral radius (closed-form quartic roots, the costly part) only when asked for;
* ``n`` and ``m`` enter (55)-(58) through arithmetic only, so they are arguments of the block
  kernel's program, not part of it: every (2m - 1, m) family runs one compiled program
  (:class:`FamilyKernel`), and a sweep of a new family compiles nothing.

``precision="mixed"`` runs the kernel in float32, carries a first-order rounding bound through the
polynomial and the Schur-Cohn recursion, and recomputes in float64 every point whose verdict is
within that bound of flipping (tests check the verdict equals float64's on every point).

:func:`atlas_kernel` works on a ``theta`` row times an ``A`` row; :func:`point_function` is the same
computation per point, with the outputs of ``wedgejax.sweep._point_function``. Both reproduce
:func:`wedgejax.family.analyse`'s ``exists``, ``reason`` and ``stability`` (and its spectral radius
to rounding). Angles in radians, ``omega`` in rad/s, ``g`` in m/s^2.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .multipliers import PARABOLIC_TOLERANCE, Stability
from .newton import wrap_angle
from .params import StronglyTyped
from .polynomial import reciprocal_quartic_marginal, spectral_radius_quartic
from .reasons import Reason, first_reason

PRECISIONS = ("float64", "mixed")
FLOAT32_EPS = float(np.finfo(np.float32).eps)
# Rounding of the float32 characteristic polynomial, in units of float32 epsilon times the
# polynomial of |J| (the sum of the magnitudes of each coefficient's terms) times the conditioning
# of sin(phi) near the existence edge. Largest ratio seen on atlases of m = 1..5, e in [0, 1]: 4.2.
JACOBIAN_ROUNDING = 30.0
# Recompute where a decision is within this many rounding bounds of its threshold.
SAFETY = 4.0
RECOMPUTE_BATCH = 4096


def covers(model: str, n: int, m: int) -> bool:
    """Return True where this module has a fused kernel: the rotational (2m - 1, m) orbits."""
    return model == "rotational" and int(n) == 2 * int(m) - 1 and int(m) >= 1


# ----------------------------------------------------------------------------------------
# The map (59)-(64) over scalar tuples.
# ----------------------------------------------------------------------------------------


def _stored(*xs):
    """Return ``xs``, computed once and stored (an optimisation barrier; derivatives pass through).

    XLA counts ``sin``, ``cos`` and ``tan`` as cheap and copies a value's whole chain into every
    fusion that consumes it: without the barriers the per-row ``tan(theta)`` was recomputed per
    point and each transcendental of the impact seven times. ``lax.optimization_barrier`` is
    dropped by XLA's CPU pipeline; a loop boundary is kept (as ``multipliers._computed_once``): a
    two-trip loop that adds ``0.0 * i`` (integers: ``i >> 1``), which changes nothing but the sign of
    a zero.
    """
    def body(i, v):  # i >> 1 is 0 on both trips; XLA would fold an integer 0 * i away
        return jax.tree_util.tree_map(lambda x: x + (0.0 * i if jnp.issubdtype(x.dtype, jnp.inexact)
                                                     else (i >> 1).astype(x.dtype)), v)

    return jax.lax.fori_loop(0, 2, body, xs)


def _flight(vr, vn, r, a2, g):
    """Return ``(V_r^-, |V_n^-|, R', t)``: the flight (2), (5) from the right edge, as :func:`wedgejax.flight.fly`."""
    b = (2.0 * vr + (a2 - 1.0) * vn) / (1.0 + a2)
    vn_minus = jnp.sqrt(b**2 + 4.0 * g * r / (1.0 + a2))
    vr_minus = vn - vr - vn_minus
    time = (vn_minus + b) / g
    r_next = r + (vr**2 - vr_minus**2 + a2 * (vn**2 - vn_minus**2)) / (2.0 * g)
    return vr_minus, vn_minus, r_next, time


def _impact(vr_minus, vn_minus, r, dphase, alpha, e, amplitude, omega, sin_phi, sin_phase, cos_phase):
    """Return ``(V_r, V_n)`` after the rotated impact (63), ``mu`` of (64), as in ``impact.rotational_impact``.

    The phase of the impact enters as ``phase + dphase`` with ``sin_phase``, ``cos_phase`` its sine
    and cosine and ``dphase = 0``: the first-order expansion below is exact at ``dphase = 0`` and
    so are its first derivatives (all that the Jacobian's ``jvp`` columns read), and no sine or
    cosine of the phase is evaluated per point (the kernel's costliest operations).
    """
    sin_phase, cos_phase = sin_phase + cos_phase * dphase, cos_phase - sin_phase * dphase
    mu = amplitude * (sin_phase - sin_phi)
    mu_dot = amplitude * omega * cos_phase
    c, s = jnp.cos(mu), jnp.sin(mu)
    vn_in = -vn_minus
    kick = (1.0 + e) * r * mu_dot / alpha
    vr = (c**2 - e * s**2) * vr_minus + alpha * (1.0 + e) * s * c * vn_in - kick * alpha * s
    vn = (1.0 + e) * s * c / alpha * vr_minus + (s**2 - e * c**2) * vn_in + kick * c
    return vr, vn


# ----------------------------------------------------------------------------------------
# Characteristic polynomial and Schur-Cohn over scalars.
# ----------------------------------------------------------------------------------------


def _char_poly(a, sign=True):
    """Return ``(c1, c2, c3, c4)`` of ``det(lambda I - J) = lambda^4 + c1 lambda^3 + ...`` for the 4x4 ``a``.

    As :func:`wedgejax.multipliers.characteristic_polynomial` (sums of principal minors). With
    ``sign=False`` every product enters with a plus sign on ``|a|``: the bound on the terms that
    rounding errors scale with.
    """
    if not sign:
        a = [[jnp.abs(x) for x in row] for row in a]
    pm = 1.0 if sign else -1.0  # -1 turns every subtraction below into an addition

    def minor2(r0, r1, c0, c1):
        return a[r0][c0] * a[r1][c1] - pm * a[r0][c1] * a[r1][c0]

    def minor3(i, j, k):
        return a[i][i] * minor2(j, k, j, k) - pm * a[i][j] * minor2(j, k, i, k) + a[i][k] * minor2(j, k, i, j)

    c1 = -pm * (a[0][0] + a[1][1] + a[2][2] + a[3][3])
    c2 = sum(minor2(i, j, i, j) for i in range(4) for j in range(i + 1, 4))
    c3 = -pm * (minor3(0, 1, 2) + minor3(0, 1, 3) + minor3(0, 2, 3) + minor3(1, 2, 3))
    c4 = (minor2(0, 1, 0, 1) * minor2(2, 3, 2, 3) - pm * minor2(0, 1, 0, 2) * minor2(2, 3, 1, 3)
          + minor2(0, 1, 0, 3) * minor2(2, 3, 1, 2) + minor2(0, 1, 1, 2) * minor2(2, 3, 0, 3)
          - pm * minor2(0, 1, 1, 3) * minor2(2, 3, 0, 2) + minor2(0, 1, 2, 3) * minor2(2, 3, 0, 1))
    return c1, c2, c3, c4


def _schur_cohn(p):
    """Return the Schur-Cohn reflection coefficients of ``p`` (lowest power first) as (numerator, denominator).

    As :func:`wedgejax.multipliers.schur_cohn` (``k = numerator / denominator``) without its
    divisions: each step multiplies through by the leading coefficient, ``p' = (lead p - const p*) / z``.
    XLA keeps every division in a fusion of its own and copies the whole Jacobian into each of
    them; the test ``|k| < 1`` is ``|numerator| < |denominator|``.
    """
    p = list(p)
    pairs = []
    while len(p) > 1:
        const, lead = p[0], p[-1]
        pairs.append((const, lead))
        p = [lead * p[i + 1] - const * p[-2 - i] for i in range(len(p) - 1)]
    return pairs


def _quartic_class(c, e, exists, *, radius: bool):
    """Return ``(class, spectral radius or None, finite)`` of ``lambda^4 + c1 lambda^3 + ... + c4`` (float64).

    As :func:`wedgejax.multipliers.orbit_stability` for a period-one or period-two Jacobian: the
    Schur-Cohn test for ``e < 1``, the reciprocal test at ``e = 1`` (``lambda^2 (z^2 + c1 z + c2 - 2)``,
    with the double-pair rule of :func:`~wedgejax.polynomial.reciprocal_quartic_marginal`), NONE
    where ``exists`` is False. With ``radius`` the largest root modulus
    (:func:`~wedgejax.polynomial.spectral_radius_quartic`; NaN where the orbit is missing) and
    ``finite`` whether it is finite; else ``finite`` is whether the coefficients are. Shared by the
    period-two and the exact kernels (this module's own kernel carries float32 bounds instead).
    """
    c1, c2, c3, c4 = c
    finite_poly = jnp.isfinite(c1) & jnp.isfinite(c2) & jnp.isfinite(c3) & jnp.isfinite(c4)
    stable = finite_poly
    for num, den in _schur_cohn([c4, c3, c2, c1, jnp.ones_like(c1)]):
        stable = stable & (jnp.abs(num) < jnp.abs(den))
    marginal = reciprocal_quartic_marginal(c1, c2)
    cls = jnp.where(e == 1.0, jnp.where(marginal, Stability.MARGINAL, Stability.UNSTABLE),
                    jnp.where(stable, Stability.STABLE, Stability.UNSTABLE))
    cls = jnp.where(exists, cls, Stability.NONE).astype(jnp.int8)
    if not radius:
        return cls, None, finite_poly
    # A harmless polynomial ((z - 1/2)^4) where the orbit or its Jacobian is missing.
    safe = [jnp.where(exists, x, jnp.asarray(v, x.dtype)) for x, v in zip(c, (-2.0, 1.5, -0.5, 0.0625))]
    rho = spectral_radius_quartic(*safe)
    return cls, jnp.where(exists, rho, jnp.nan), jnp.isfinite(rho)


# ----------------------------------------------------------------------------------------
# The kernel on a block.
# ----------------------------------------------------------------------------------------


def _rows(n, m, theta, e, omega, g):
    """Return the per-``theta`` quantities of the (2m - 1, m) orbit in float64: steady state, flight, tangents.

    At the orbit ``V_r = 0`` and ``V_n``, ``R`` of (55), (57) depend on ``theta`` only, so the flight
    (2), (5) and its three ``jax.jvp`` tangent columns are computed once per row. The phase advance
    ``omega t + pi`` is reduced modulo ``2 pi`` here, in float64: the impact sees the phase only
    through ``sin`` and ``cos``, and a float32 kernel then gets ``mu = 0`` at the orbit instead of
    ``(2m - 1) pi`` worth of ulps.
    """
    theta, e, omega, g = (jnp.asarray(x).astype(jnp.float64) for x in (theta, e, omega, g))
    pi = jnp.pi
    # The steady state (48)-(51) at rho = 1, in the operation order of wedgejax.orbits.
    alpha = jnp.tan(theta)
    a2 = alpha**2
    scale = n * pi * g / omega
    vn0 = scale * ((a2 - 1.0) * 0.5 + 1.0) / a2  # (48) = (49) = (55)
    r0 = g * (1.0 + a2) / (4.0 * a2) * (pi / omega) ** 2 * (2 * m - 1) * 1.0 * (2 * n - (2 * m - 1) * 1.0)  # (51)
    dt = (2 * m - 1) * 1.0 * pi / omega

    def flight(vr, vn, r):
        return _flight(vr, vn, r, a2, g)

    zero, one = jnp.zeros_like(vn0), jnp.ones_like(vn0)
    vr_m, vn_m, r_n, time = flight(zero, vn0, r0)
    columns = [jax.jvp(flight, (zero, vn0, r0), tangent)[1]
               for tangent in ((one, zero, zero), (zero, one, zero), (zero, zero, one))]
    advance = omega * time + pi  # the phase seen by the edge hit: phi + omega t + pi
    advance = advance - 2.0 * pi * jnp.round(advance / (2.0 * pi))
    return _stored({"alpha": alpha, "a2": a2, "vn0": vn0, "r0": r0, "dt": dt, "vr_m": vr_m, "vn_m": vn_m, "r_n": r_n,
            "time": time, "advance": advance, "cos_advance": jnp.cos(advance), "sin_advance": jnp.sin(advance),
            "columns": columns,
            # (53), (58) without the amplitude: arg = arg_row / A (float32 path only)
            "arg_row": alpha / ((1.0 + e) * r0 * omega) * (vn0 - e * vn0)})[0]


def _block(n, m, theta, e, amplitude, omega, g, *, radius, dtype, bounds=False):
    """Return the (2m - 1, m) results on the broadcast of ``theta`` and ``amplitude`` (and a robustness mask).

    ``theta`` of shape ``(N, 1)`` and ``amplitude`` of shape ``(1, M)`` give an ``(N, M)`` block
    whose per-``theta`` work (:func:`_rows`, float64) is done ``N`` times; equal shapes give a
    per-point evaluation. ``e``, ``omega``, ``g`` broadcast likewise. The per-point work runs in
    ``dtype``. With ``bounds``: also ``"robust"``, False where a decision (existence, class,
    finiteness) is within the carried rounding bound of flipping.
    """
    rows = _rows(n, m, theta, e, omega, g)
    e64, omega64 = jnp.asarray(e).astype(jnp.float64), jnp.asarray(omega).astype(jnp.float64)
    cast = (lambda x: x) if dtype == jnp.float64 else (lambda x: x.astype(dtype))
    e, amplitude, omega = cast(e64), jnp.asarray(amplitude).astype(dtype), cast(omega64)
    alpha, vn0, r0, dt = rows["alpha"], rows["vn0"], rows["r0"], rows["dt"]
    if dtype == jnp.float64:
        k = alpha / ((1.0 + e) * r0 * amplitude * omega)
        arg = k * (vn0 - e * vn0)  # (53), (58), as wedgejax.orbits.rotational_phases
    else:
        arg = cast(rows["arg_row"]) / amplitude
    ok = jnp.abs(arg) <= 1.0
    # phi = arccos(arg) (53) is read only through its cosine and sine: no arccos per point.
    cos_phi = jnp.clip(arg, -1.0, 1.0)
    sin_phi = jnp.sqrt(jnp.maximum((1.0 - cos_phi) * (1.0 + cos_phi), 0.0))
    mismatch = jnp.abs(wrap_angle(0.0 * arg - omega64 * dt - jnp.pi))  # (52), identically 0 for period one
    orbit_reason = first_reason(
        (~ok, Reason.BELOW_MINIMUM_AMPLITUDE),
        (dt <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
        (r0 <= 0.0, Reason.NONPOSITIVE_POSITION),
        (mismatch > 1e-9, Reason.NO_SOLUTION),
    )
    orbit_exists = orbit_reason == Reason.OK

    # --- the impact and its tangents: per point (chain rule of forward mode) -------------------
    alpha_p, vr_m, vn_m, r_n = (cast(rows[k]) for k in ("alpha", "vr_m", "vn_m", "r_n"))
    # The impact's phase phi + advance, by the angle-sum formulas (the advance is per row).
    cos_adv, sin_adv = cast(rows["cos_advance"]), cast(rows["sin_advance"])
    sin_phase = sin_phi * cos_adv + cos_phi * sin_adv
    cos_phase = cos_phi * cos_adv - sin_phi * sin_adv
    phase = jnp.zeros_like(sin_phase)  # the offset from phi + advance: 0 at the orbit

    def impact(vr_minus, vn_minus, r, ph):
        return _impact(vr_minus, vn_minus, r, ph, alpha_p, e, amplitude, omega, sin_phi, sin_phase, cos_phase)

    vr_new, vn_new = impact(vr_m, vn_m, r_n, phase)
    shape = jnp.broadcast_shapes(jnp.shape(vr_new), jnp.shape(phase), jnp.shape(alpha))
    jac_cols = []
    for dvr, dvn, dr, dtime in rows["columns"]:
        dvr, dvn, dr, dphase = (cast(x) for x in (dvr, dvn, dr, omega64 * dtime))
        tangent = (dvr, dvn, dr, jnp.broadcast_to(dphase, jnp.shape(phase)))
        jvr, jvn = jax.jvp(impact, (vr_m, vn_m, r_n, phase), tangent)[1]
        jac_cols.append((jvr, jvn, dr, dphase))
    # The phase column: the flight does not depend on the phase.
    jvr, jvn = jax.jvp(lambda ph: impact(vr_m, vn_m, r_n, ph), (phase,), (jnp.ones_like(phase),))[1]
    jac_cols.append((jvr, jvn, jnp.zeros_like(vr_m), jnp.ones_like(vr_m)))
    a = [[jnp.broadcast_to(jac_cols[j][i], shape) for j in range(4)] for i in range(4)]

    time = rows["time"]
    step_reason = first_reason(
        (~jnp.isfinite(time), Reason.NOT_FINITE),
        (time <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
        (time > 2.0 * vn0 / jnp.asarray(g, jnp.float64), Reason.SAME_EDGE_FIRST),
        (rows["r_n"] <= 0.0, Reason.NONPOSITIVE_POSITION),
        (vn_new <= 0.0, Reason.NOT_LEAVING),
    )
    finite_jac = step_reason == Reason.OK  # wedgejax.models masks an inadmissible step with NaN
    for row in a:
        for x in row:
            finite_jac = finite_jac & jnp.isfinite(x)
    exists_jac = orbit_exists & finite_jac

    # --- polynomial and class --------------------------------------------------------------
    c = _char_poly(a)
    if radius:  # the class and the roots both read the polynomial: store it, or XLA computes it twice
        c = _stored(*c)
    c1, c2, c3, c4 = c
    finite_poly = jnp.isfinite(c1) & jnp.isfinite(c2) & jnp.isfinite(c3) & jnp.isfinite(c4)

    pairs = _schur_cohn([c4, c3, c2, c1, jnp.ones_like(c1)])
    stable = finite_poly
    for num, den in pairs:
        stable = stable & (jnp.abs(num) < jnp.abs(den))
    # e = 1: lambda^4 + a lambda^3 + b lambda^2 + a lambda + 1 = lambda^2 (z^2 + a z + b - 2).
    marginal = reciprocal_quartic_marginal(c1, c2)
    conservative = e64 == 1.0
    cls = jnp.where(conservative, jnp.where(marginal, Stability.MARGINAL, Stability.UNSTABLE),
                    jnp.where(stable, Stability.STABLE, Stability.UNSTABLE))
    cls = jnp.where(exists_jac, cls, Stability.NONE).astype(jnp.int8)

    if radius:
        # The plain path's roots (Ferrari-Descartes), the largest modulus only; a harmless
        # polynomial ((z - 1/2)^4) where the orbit or its Jacobian is missing.
        safe = [jnp.where(exists_jac, x, jnp.asarray(v, dtype)) for x, v in zip(c, (-2.0, 1.5, -0.5, 0.0625))]
        rho = spectral_radius_quartic(*safe)
        finite_out = jnp.isfinite(rho)
    else:
        finite_out = finite_poly
    reason = jnp.where(orbit_exists & ~(finite_jac & finite_out), jnp.int32(Reason.NOT_FINITE), orbit_reason)
    exists = reason == Reason.OK
    out = {}
    if radius:
        out["spectral_radius"] = jnp.where(exists_jac, rho, jnp.nan).astype(jnp.float64)
    if bounds:
        eps = FLOAT32_EPS
        u = JACOBIAN_ROUNDING * eps
        h = _char_poly(a, sign=False)  # what the rounding of each coefficient scales with
        # sin(phi) = sqrt(1 - arg^2) carries eps / (1 - arg^2) relative error near the existence edge.
        cond = 1.0 + arg * arg / jnp.maximum(1.0 - arg * arg, eps)
        dc = [u * cond * x for x in h]
        robust_exist = jnp.abs(jnp.abs(arg) - 1.0) > SAFETY * 8.0 * eps * (1.0 + jnp.abs(arg))
        def reflections(c1, c2, c3, c4):
            return tuple(num / den for num, den in _schur_cohn([c4, c3, c2, c1, jnp.ones_like(c1)]))

        refl = reflections(*c)
        # First-order bounds of the reflection coefficients: |dk/dc| (four jvp columns) times dc.
        dk = [jnp.zeros_like(c1) for _ in refl]
        for j in range(4):
            t = [jnp.zeros_like(c1)] * 4
            t[j] = jnp.ones_like(c1)
            col = jax.jvp(reflections, c, tuple(t))[1]
            dk = [d + jnp.abs(x) * dc[j] for d, x in zip(dk, col)]
        # Stable is robust if every |k| is clearly inside; unstable if one is clearly outside.
        inside, outside = finite_poly, jnp.zeros_like(finite_poly)
        for kk, bound in zip(refl, dk):
            gap = SAFETY * (bound + 4.0 * eps * (1.0 + jnp.abs(kk)))
            inside = inside & (1.0 - jnp.abs(kk) > gap)
            outside = outside | (jnp.abs(kk) - 1.0 > gap)
        robust_dissipative = inside | outside
        # The reciprocal test (polynomial.reciprocal_quartic_marginal): bounds of disc and of z from those of c1, c2.
        lim = 2.0 * (1.0 - PARABOLIC_TOLERANCE)
        disc = c1 * c1 - 4.0 * (c2 - 2.0)
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        z1, z2 = 0.5 * (-c1 + sq), 0.5 * (-c1 - sq)
        ddisc = 2.0 * jnp.abs(c1) * dc[0] + 4.0 * dc[1] + 4.0 * eps * (c1 * c1 + 4.0 * jnp.abs(c2 - 2.0))
        dz = 0.5 * (dc[0] + ddisc / (2.0 * jnp.maximum(sq, 1e-30))) + 4.0 * eps
        real_pair = disc > SAFETY * ddisc
        robust_marginal = real_pair & (lim - jnp.abs(z1) > SAFETY * dz) & (lim - jnp.abs(z2) > SAFETY * dz)
        robust_unstable = (disc < -SAFETY * ddisc) | (real_pair & ((jnp.abs(z1) - lim > SAFETY * dz)
                                                                  | (jnp.abs(z2) - lim > SAFETY * dz)))
        robust_cls = jnp.where(conservative, robust_marginal | robust_unstable, robust_dissipative)
        robust = (~ok & robust_exist) | (ok & robust_exist & exists & robust_cls)
    else:
        robust = jnp.ones_like(exists)
    # One packed int8 result, stored, then unpacked: XLA copies the whole kernel into the fusion of
    # every output it does not merge (three outputs cost twice the work of one).
    code = _stored((cls.astype(jnp.int32) + 4 * robust.astype(jnp.int32) + 8 * reason).astype(jnp.int8))[0]
    reason = code >> 3
    out["exists"] = reason == Reason.OK
    out["reason"] = reason
    out["stability"] = code & 3
    if bounds:
        out["robust"] = (code & 4) != 0
    return out


class Stages(NamedTuple):
    """A block kernel in two programs: ``first`` on every block, ``finish`` only on a block that needs it.

    ``first(theta_row, e, amplitude_row, *constants) -> dict`` returns the kernel's outputs, the
    boolean ``flag`` among them: the points that ``first`` leaves to ``finish``.
    ``finish(theta_row, e, amplitude_row, *constants, outputs) -> dict`` returns those outputs with
    the flagged points computed again (``flag`` unchanged). The kernel itself is
    ``finish(*args, first(*args))`` in one program. The sweep's block mode
    (:func:`wedgejax.sweep.engine.map_blocks`) runs ``finish`` only on blocks with a flagged
    point, and compiles it only when one comes: where ``finish`` is a larger program than ``first``
    and the flags are rare (the exact model's plain path: :mod:`wedgejax.kernels_exact`), most
    sweeps never compile it.
    """

    first: Callable
    finish: Callable
    flag: str


def _recompute(f64, flags, theta_flat_index, amplitude_flat_index, out, n_points):
    """Return ``out`` with the flagged points replaced by ``f64(indices)``, in batches of a fixed size."""
    cap = min(RECOMPUTE_BATCH, n_points)
    idx = jnp.nonzero(flags, size=n_points, fill_value=n_points)[0]
    count = jnp.sum(flags)

    def body(state):
        i, res = state
        sl = jax.lax.dynamic_slice(idx, (jnp.minimum(i * cap, n_points - cap),), (cap,))
        new = f64(theta_flat_index(sl), amplitude_flat_index(sl))
        res = {k: res[k].at[sl].set(new[k].astype(res[k].dtype), mode="drop") for k in res}
        return i + 1, res

    _, out = jax.lax.while_loop(lambda s: s[0] * cap < count, body, (jnp.int32(0), out))
    return out


class FamilyKernel:
    """The block kernel of one (2m - 1, m) family: ``kernel(theta_row, e, amplitude_row, omega, g) -> dict``.

    Every family shares one compiled program (:func:`_family_program`, per ``radius`` and
    ``precision``): ``n`` and ``m`` enter the orbit (55)-(58) through arithmetic only, so they are
    the program's last two arguments, ``bound_constants`` here, and a sweep of another family
    compiles nothing new. The sweep engine passes them as constants of the block
    (:func:`wedgejax.sweep.engine.map_blocks`); ``program`` is the shared jitted function.
    """

    def __init__(self, program, n: int, m: int):
        self.program = program
        self.bound_constants = (np.float64(n), np.float64(m))
        functools.update_wrapper(self, program)
        self.__wrapped__ = self._unwrapped

    def _unwrapped(self, theta_row, e, amplitude_row, omega, g):
        return self.program.__wrapped__(theta_row, e, amplitude_row, omega, g, *self.bound_constants)

    def __call__(self, theta_row, e, amplitude_row, omega, g):
        return self.program(theta_row, e, amplitude_row, omega, g, *self.bound_constants)

    def __getattr__(self, name):
        if name == "program":  # not set yet (a copy in progress): no recursion
            raise AttributeError(name)
        return getattr(self.program, name)


@functools.cache
def _family_program(radius: bool, precision: str) -> Callable:
    """Return the jitted ``kernel(theta_row, e, amplitude_row, omega, g, n, m)`` of every (2m - 1, m) family."""

    def f64_block(theta, e, amplitude, omega, g, n, m):
        return _block(n, m, theta, e, amplitude, omega, g, radius=radius, dtype=jnp.float64)

    if precision == "float64":
        @jax.jit
        def kernel(theta_row, e, amplitude_row, omega, g, n, m):
            return f64_block(jnp.asarray(theta_row)[:, None], e, jnp.asarray(amplitude_row)[None, :], omega, g, n, m)

        return StronglyTyped(kernel)

    @jax.jit
    def mixed(theta_row, e, amplitude_row, omega, g, n, m):
        theta_row, amplitude_row = jnp.asarray(theta_row), jnp.asarray(amplitude_row)
        nt, na = theta_row.shape[0], amplitude_row.shape[0]
        out = _block(n, m, theta_row[:, None], e, amplitude_row[None, :], omega, g, radius=radius,
                     dtype=jnp.float32, bounds=True)
        flags = ~out.pop("robust").reshape(-1)
        flat = {k: v.reshape(-1) for k, v in out.items()}
        if radius:
            flat["spectral_radius"] = flat["spectral_radius"].astype(jnp.float64)

        def f64(th, am):
            return f64_block(th, e, am, omega, g, n, m)

        flat = _recompute(f64, flags, lambda i: theta_row[jnp.minimum(i // na, nt - 1)],
                          lambda i: amplitude_row[i % na], flat, nt * na)
        res = {k: v.reshape(nt, na) for k, v in flat.items()}
        res["recomputed"] = flags.reshape(nt, na)
        return res

    return StronglyTyped(mixed)


@functools.cache
def atlas_kernel(model: str, n: int, m: int, *, radius: bool = False, precision: str = "float64") -> Callable | None:
    """Return a jitted ``kernel(theta_row, e, amplitude_row, omega, g) -> dict`` for the (n, m) atlas, or None.

    ``theta_row`` [rad], shape ``(N,)``; ``amplitude_row`` [rad], shape ``(M,)``; ``e``, ``omega``
    [rad/s] and ``g`` [m/s^2] scalars. Returns arrays of shape ``(N, M)``: ``exists`` (bool),
    ``reason`` (int8, :class:`~wedgejax.reasons.Reason`), ``stability`` (int8,
    :class:`~wedgejax.multipliers.Stability`) and, with ``radius``, ``spectral_radius`` (float64),
    equal to :func:`wedgejax.family.analyse`'s. Per-``theta`` work (the steady state (55), (57), the
    flight (2), (5) and its Jacobian) is done once per row.

    ``precision="mixed"``: float32 throughout; every point whose existence or class is within the
    carried rounding bound of its threshold is recomputed in float64 (in batches of
    :data:`RECOMPUTE_BATCH`), so the verdict is float64's. The spectral radius of the points not
    recomputed then has float32 accuracy. None where :func:`covers` is False. One object per
    argument set (cached); every family's object runs the same compiled program
    (:class:`FamilyKernel`), so a new ``(n, m)`` compiles nothing.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, not {precision!r}")
    if not covers(model, n, m):
        return None
    return FamilyKernel(_family_program(bool(radius), precision), int(n), int(m))


@functools.cache
def point_function(model: str, n: int, m: int, *, radius: bool = True) -> Callable | None:
    """Return ``point(theta, e, amplitude, omega, g) -> dict`` for one grid point, or None where not covered.

    The outputs are those of ``wedgejax.sweep._point_function(model, n, m, False, False)``:
    ``exists`` (bool), ``reason`` (int8), ``stability`` (int8), ``spectral_radius`` (float64; NaN
    for every point with ``radius=False``, which skips the quartic's roots). Float64, traceable,
    ``vmap``-able; a sweep engine calls it in place of :func:`wedgejax.family.analyse`.
    """
    if not covers(model, n, m):
        return None
    n, m = int(n), int(m)

    def point(theta, e, amplitude, omega, g):
        out = _block(n, m, theta, e, amplitude, omega, g, radius=radius, dtype=jnp.float64)
        if not radius:
            out["spectral_radius"] = jnp.full(jnp.shape(out["exists"]), jnp.nan, jnp.float64)
        return out

    return point
