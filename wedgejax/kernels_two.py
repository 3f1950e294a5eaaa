"""Fused atlas kernel of the period-two (n, m) orbits of the rotational wedge (``n != 2m - 1``).

The plain path (:func:`wedgejax.family.analyse`) solves ``A(rho) = amplitude`` per point on the
paper's branch (:func:`wedgejax.amplitude_curve.paper_branch_rho`: a tabulation of ``1/A`` and its
fold, 38 samples and a Newton search for the fold, then ten safeguarded Newton steps), builds the
orbit (44)-(53), takes ``jacfwd`` of the two-impact map (59)-(64) on stacked vectors and finds every
root of the characteristic polynomial. Here, as in :mod:`wedgejax.kernels`:

* the tabulation of ``1/A(rho)`` and its fold depend on ``(theta, e)`` only: computed once per
  ``theta`` row, by the plain path's own :func:`~wedgejax.amplitude_curve.paper_branch`;
* per point, the same bracket and first guess as the plain path, then :data:`FAST_STEPS`
  safeguarded Newton steps (the same iteration). A point whose last Newton correction is not at
  rounding level (next to the fold, where ``A(rho)`` is flat) is solved again with the plain
  path's full :data:`~wedgejax.amplitude_curve._ROOT_STEPS` steps, in compacted batches, so that
  every point has the root the plain path finds;
* the orbit (44)-(53) and its reason code by the plain path's functions, elementwise;
* the two-impact map over scalar tuples (:func:`wedgejax.kernels._flight`, ``_impact``), its
  Jacobian from four ``jax.jvp`` columns (exact forward-mode AD), the characteristic polynomial
  over scalars and the Schur-Cohn class (or the reciprocal test at ``e = 1``);
* the spectral radius (the largest root of the quartic, :func:`wedgejax.polynomial.spectral_radius_quartic`)
  only when asked for.

Only the default orbit of the plain path (the paper's branch) is computed, as ``analyse`` does;
the other roots of ``A(rho)`` (coexisting orbits, :func:`wedgejax.amplitude_curve.all_period_two`)
are not part of an atlas of ``analyse``. Float64 only: ``precision="mixed"`` is not covered
(:func:`atlas_kernel` returns None, so a mixed sweep of these families is refused as before).
Angles in radians, ``omega`` in rad/s, ``g`` in m/s^2.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from . import amplitude_curve as ac
from .kernels import _char_poly, _flight, _quartic_class, _stored
from .orbits import _phase_mismatch, rotational_phases
from .params import StronglyTyped
from .reasons import Reason, first_reason
from .steady import steady_state

KIND = "rotational"
#: Newton steps on every point (the plain path takes ``amplitude_curve._ROOT_STEPS``); from the
#: chord or fold-parabola guess the root is at rounding level after three on almost every point.
FAST_STEPS = 4
#: A point is solved again with the plain path's steps where its last correction exceeds this many ulps.
CONVERGED_ULPS = 64.0
RECOMPUTE_BATCH = 2048


def covers(model: str, n: int, m: int) -> bool:
    """Return True for the families of this module: the rotational period-two (n, m), ``n != 2m - 1``."""
    n, m = int(n), int(m)
    return model == "rotational" and 1 <= m <= n and n != 2 * m - 1


# ----------------------------------------------------------------------------------------
# The root of A(rho) = amplitude on the paper's branch.
# ----------------------------------------------------------------------------------------


def _branch_rows(n, m, theta, e, omega, g):
    """Return the per-``theta`` tabulation of the paper's branch (float64): ``(PaperBranch, _Curve, square)``.

    ``theta`` of shape ``(N,)``; every field gains that leading axis.
    """
    def one(th):
        pb = ac.paper_branch(KIND, n, m, th, e, omega, g)
        c = ac._curve(KIND, n, th, e, omega, g)
        return pb, c, ac._square(c)

    return jax.vmap(one)(theta)


def _newton_body(f, x, a, b):
    """Return one step of :func:`wedgejax.amplitude_curve._bracketed_newton` (increasing ``f``) and the step."""
    fx, dfx = jax.jvp(f, (x,), (jnp.ones_like(x),))
    up = fx > 0.0
    a, b = jnp.where(up, a, x), jnp.where(up, x, b)
    xn = x - fx / dfx
    slack = 16.0 * jnp.finfo(x.dtype).eps * jnp.abs(x)
    ok = jnp.isfinite(xn) & (xn >= a - slack) & (xn <= b + slack)
    new = jnp.where(fx == 0.0, x, jnp.where(ok, jnp.clip(xn, a, b), 0.5 * (a + b)))
    return new, a, b


def _root_start(pb, amplitude):
    """Return ``(lo, hi, guess, above)``: the plain path's bracket and first guess (``paper_branch_rho``).

    ``pb`` fields of shape ``(N, 1)`` (scalars) and ``(N, 1, L)`` (tabulation), ``amplitude`` ``(1, M)``
    (or equal shapes per point).
    """
    target = 1.0 / amplitude
    above = pb.b_fold >= target
    values, nodes = pb.values, pb.nodes
    count = values.shape[-1]
    hit = values >= target[..., None]
    i = jnp.clip(jnp.min(jnp.where(hit, jnp.arange(count), count), axis=-1), 1, count - 1)
    shape = jnp.broadcast_shapes(i.shape, values.shape[:-1])
    i = jnp.broadcast_to(i, shape)

    def at(tab, j):
        return jnp.take_along_axis(jnp.broadcast_to(tab, shape + (count,)), j[..., None], axis=-1)[..., 0]

    lo, hi = at(nodes, i - 1), at(nodes, i)
    v_lo, v_hi = at(values, i - 1), at(values, i)
    guess = lo + (target - v_lo) / (v_hi - v_lo) * (hi - lo)
    near_fold = pb.t_fold - jnp.sqrt(2.0 * jnp.clip(pb.b_fold - target, 0.0, None) / jnp.abs(pb.curvature))
    guess = jnp.where(hi == pb.t_fold, near_fold, guess)
    guess = jnp.where(jnp.isfinite(guess) & (guess > lo) & (guess < hi), guess, 0.5 * (lo + hi))
    return lo, hi, guess, above


def _objective(n, m, side, curve, amplitude):
    """Return ``f(t) = A b(t) - 1`` of :func:`wedgejax.amplitude_curve.paper_branch_rho` (increasing in ``t``)."""
    def f(t):
        return amplitude * ac._inverse_amplitude(KIND, n, m, curve, side * t, side) - 1.0

    return f


def _steps(f, x, lo, hi, steps):
    """Return ``(x, lo, hi)`` after ``steps`` steps of the plain path's safeguarded Newton.

    A loop, as the plain path's (:func:`wedgejax.amplitude_curve._bracketed_newton`), not ``steps``
    copies of the step: the same iterates, and the program compiles about 15 % faster than with the
    steps unrolled (the (2, 1) kernel on 400 x 400 points, classic emitters: 3.6-3.8 s against
    4.3-4.8 s) and runs as fast.
    """
    return jax.lax.fori_loop(0, steps, lambda _, c: _newton_body(f, *c), (x, lo, hi))


def _converged(f, x):
    """Return True where the next Newton correction of ``f`` at ``x`` is at rounding level and ``|f(x)|`` small.

    There the plain path's remaining steps move ``x`` by at most :data:`CONVERGED_ULPS` ulps and
    its residual test (``|f| <= tolerance``) has the same verdict.
    """
    fx, dfx = jax.jvp(f, (x,), (jnp.ones_like(x),))
    eps = jnp.finfo(x.dtype).eps
    small = jnp.abs(fx) <= CONVERGED_ULPS * eps * jnp.abs(x * dfx)
    return (fx == 0.0) | (small & (jnp.abs(fx) <= 0.25 * ac.tolerance(x.dtype)))


def _rho(n, m, pb, c, square, amplitude, t):
    """Return ``(rho, found, above)`` from the root ``t``, as :func:`wedgejax.amplitude_curve.paper_branch_rho`."""
    target = 1.0 / amplitude
    above = pb.b_fold >= target
    rho = 1.0 + pb.side * t / (2 * m - 1)
    residual = jnp.abs(amplitude * ac._inverse_amplitude(KIND, n, m, c, pb.side * t, pb.side) - 1.0)
    found = above & ((residual <= ac.tolerance(rho.dtype)) | square)
    return jnp.where(above, rho, jnp.nan), found, above


# ----------------------------------------------------------------------------------------
# The orbit, the two-impact map and its class.
# ----------------------------------------------------------------------------------------


def _impact(vr_minus, vn_minus, r, phase, alpha, e, amplitude, omega, sin_phi):
    """Return ``(V_r, V_n)`` after the rotated impact (63), ``mu`` of (64), as ``impact.rotational_impact``."""
    mu = amplitude * (jnp.sin(phase) - sin_phi)
    mu_dot = amplitude * omega * jnp.cos(phase)
    c, s = jnp.cos(mu), jnp.sin(mu)
    vn_in = -vn_minus
    kick = (1.0 + e) * r * mu_dot / alpha
    vr = (c**2 - e * s**2) * vr_minus + alpha * (1.0 + e) * s * c * vn_in - kick * alpha * s
    vn = (1.0 + e) * s * c / alpha * vr_minus + (s**2 - e * c**2) * vn_in + kick * c
    return vr, vn


def _two_impacts(state, alpha, a2, e, amplitude, omega, g, sin_phi_r, sin_phi_l):
    """Return the state after the two impacts (right -> left -> right) of (59)-(64) and each step's reason."""
    vr, vn, r, phase = state
    out_reasons = []
    for sin_phi in (sin_phi_l, sin_phi_r):  # the first impact is on the left edge
        vr_m, vn_m, r_next, time = _flight(vr, vn, r, a2, g)
        phase_next = phase + omega * time + jnp.pi
        vr_new, vn_new = _impact(vr_m, vn_m, r_next, phase_next, alpha, e, amplitude, omega, sin_phi)
        out_reasons.append(first_reason(
            (~jnp.isfinite(time), Reason.NOT_FINITE),
            (time <= 0.0, Reason.NONPOSITIVE_FLIGHT_TIME),
            (time > 2.0 * vn / g, Reason.SAME_EDGE_FIRST),
            (r_next <= 0.0, Reason.NONPOSITIVE_POSITION),
            (vn_new <= 0.0, Reason.NOT_LEAVING),
        ))
        vr, vn, r, phase = vr_new, vn_new, r_next, phase_next
    return (vr, vn, r, phase), out_reasons


def _point(n, m, theta, e, amplitude, omega, g, rho, found, above, *, radius):
    """Return the period-two results at ``rho`` (any broadcast shapes), as ``analyse``."""
    st = steady_state(n, m, rho, theta, omega, g)
    phi_r, phi_l, ok = rotational_phases(st, theta, e, amplitude, omega, advance=(2 * m - 1) * (rho - 1.0))
    mismatch = _phase_mismatch(KIND, st, theta, e, amplitude, omega, phi_r, phi_l)
    tol = ac.tolerance(mismatch.dtype)
    orbit_reason = first_reason(
        (~found & ~above, Reason.BELOW_MINIMUM_AMPLITUDE),
        (~found | ~(rho > 0.0) | ~(rho < 2 * n / (2 * m - 1)), Reason.NO_SOLUTION),
        (~ok, Reason.BELOW_MINIMUM_AMPLITUDE),
        ((st.dt_right <= 0.0) | (st.dt_left <= 0.0), Reason.NONPOSITIVE_FLIGHT_TIME),
        (st.r <= 0.0, Reason.NONPOSITIVE_POSITION),
        (~(mismatch <= tol), Reason.NO_SOLUTION),
    )
    orbit_exists = orbit_reason == Reason.OK

    alpha = jnp.tan(theta)
    a2 = alpha**2
    sin_phi_r, sin_phi_l = jnp.sin(phi_r), jnp.sin(phi_l)

    def f(vr, vn, r, phase):
        return _two_impacts((vr, vn, r, phase), alpha, a2, e, amplitude, omega, g, sin_phi_r, sin_phi_l)[0]

    x0 = (st.vr, st.vn_right, st.r, phi_r)
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in x0))
    x0 = tuple(jnp.broadcast_to(x, shape) for x in x0)
    _, (reason_1, reason_2) = _two_impacts(x0, alpha, a2, e, amplitude, omega, g, sin_phi_r, sin_phi_l)
    zero, one = jnp.zeros(shape, x0[0].dtype), jnp.ones(shape, x0[0].dtype)
    cols = []
    for j in range(4):
        tangent = tuple(one if i == j else zero for i in range(4))
        cols.append(jax.jvp(f, x0, tangent)[1])
    # wedgejax.models masks an inadmissible step with NaN: a bad first step poisons the Jacobian
    # (NaN); a bad second step gives the masked state's zero tangent, so the Jacobian is 0.
    bad_1, bad_2 = reason_1 != Reason.OK, (reason_1 == Reason.OK) & (reason_2 != Reason.OK)
    a = [[jnp.where(bad_1, jnp.nan, jnp.where(bad_2, 0.0, cols[j][i])) for j in range(4)] for i in range(4)]
    finite_jac = jnp.ones(shape, bool)
    for row in a:
        for x in row:
            finite_jac = finite_jac & jnp.isfinite(x)
    exists_jac = orbit_exists & finite_jac

    c = _char_poly(a)
    if radius:
        c = _stored(*c)  # read by the class tests and the radius
    cls, rad, finite_out = _quartic_class(c, e, exists_jac, radius=radius)
    out = {} if rad is None else {"spectral_radius": rad.astype(jnp.float64)}
    reason = jnp.where(orbit_exists & ~(finite_jac & finite_out), jnp.int32(Reason.NOT_FINITE), orbit_reason)
    code = _stored((cls.astype(jnp.int32) + 8 * reason).astype(jnp.int8))[0]
    reason = code >> 3
    out["exists"] = reason == Reason.OK
    out["reason"] = reason
    out["stability"] = code & 3
    return out


def _block(n, m, theta_row, e, amplitude_row, omega, g, *, radius):
    """Return the results on the ``theta_row x amplitude_row`` block and the points solved on (``resolved``).

    Every point takes :data:`FAST_STEPS` of the plain path's Newton steps from the plain path's
    start; where they have not converged (:func:`_converged`), the remaining steps of the plain
    path are taken on those points only, compacted into batches of :data:`RECOMPUTE_BATCH`.
    """
    pb, c, square = _branch_rows(n, m, theta_row, e, omega, g)
    nt, na = theta_row.shape[0], amplitude_row.shape[0]
    rows = jax.tree_util.tree_map(lambda x: x[:, None] if x.ndim == 1 else x[:, None, :], (pb, c, square))
    pb2, c2, square2 = _stored(*rows)
    amplitude = amplitude_row[None, :]
    lo, hi, x, above = _root_start(pb2, amplitude)
    f = _objective(n, m, pb2.side, c2, amplitude)
    x, lo, hi = _steps(f, x, lo, hi, FAST_STEPS)
    flags = above & ~square2 & ~_converged(f, x)
    t = _finish(n, m, flags, x, lo, hi, pb.side, c, amplitude_row)
    rho, found, above = _rho(n, m, pb2, c2, square2, amplitude, t)
    out = _point(n, m, theta_row[:, None], e, amplitude, omega, g, rho, found, above, radius=radius)
    out["resolved"] = flags
    return out


def _finish(n, m, flags, x, lo, hi, side, curve, amplitude_row):
    """Return ``x`` with the plain path's remaining Newton steps taken at the flagged points (compacted)."""
    nt, na = flags.shape
    total = nt * na
    cap = min(RECOMPUTE_BATCH, total)
    idx = jnp.nonzero(flags.reshape(-1), size=total, fill_value=total)[0]
    count = jnp.sum(flags)
    x, lo, hi = (jnp.broadcast_to(v, flags.shape).reshape(-1) for v in (x, lo, hi))

    def body(state):
        i, x = state
        sl = jax.lax.dynamic_slice(idx, (jnp.minimum(i * cap, total - cap),), (cap,))
        safe = jnp.minimum(sl, total - 1)
        row = safe // na
        cv = jax.tree_util.tree_map(lambda v: v[row], curve)
        f = _objective(n, m, side[row], cv, amplitude_row[safe % na])
        xs, _, _ = _steps(f, x[safe], lo[safe], hi[safe], ac._ROOT_STEPS - FAST_STEPS)
        return i + 1, x.at[sl].set(xs, mode="drop")

    _, x = jax.lax.while_loop(lambda s: s[0] * cap < count, body, (jnp.int32(0), x))
    return x.reshape(nt, na)


@functools.cache
def atlas_kernel(model: str, n: int, m: int, *, radius: bool = False, precision: str = "float64") -> Callable | None:
    """Return a jitted ``kernel(theta_row, e, amplitude_row, omega, g) -> dict`` for the period-two atlas, or None.

    The interface of :func:`wedgejax.kernels.atlas_kernel`: ``theta_row`` [rad] ``(N,)``,
    ``amplitude_row`` [rad] ``(M,)``, scalars ``e``, ``omega`` [rad/s], ``g`` [m/s^2]; returns
    ``(N, M)`` arrays ``exists``, ``reason`` (int8), ``stability`` (int8) and, with ``radius``,
    ``spectral_radius`` (float64), equal to :func:`wedgejax.family.analyse`'s. Also ``resolved``
    (bool): the points solved again with the plain path's Newton steps. None where :func:`covers`
    is False or for ``precision="mixed"`` (not implemented for period two).
    """
    if precision not in ("float64", "mixed"):
        raise ValueError(f"precision must be 'float64' or 'mixed', not {precision!r}")
    if not covers(model, n, m) or precision != "float64":
        return None
    n, m = int(n), int(m)

    @jax.jit
    def kernel(theta_row, e, amplitude_row, omega, g):
        theta_row, amplitude_row = (jnp.asarray(x).astype(jnp.float64) for x in (theta_row, amplitude_row))
        e, omega, g = (jnp.asarray(x).astype(jnp.float64) for x in (e, omega, g))
        return _block(n, m, theta_row, e, amplitude_row, omega, g, radius=radius)

    return StronglyTyped(kernel)


@functools.cache
def point_function(model: str, n: int, m: int, *, radius: bool = True) -> Callable | None:
    """Return ``point(theta, e, amplitude, omega, g) -> dict`` for one grid point, or None where not covered.

    The outputs of ``wedgejax.sweep._point_function(model, n, m, False, False)``: ``exists``,
    ``reason`` (int8), ``stability`` (int8), ``spectral_radius`` (float64; NaN with ``radius=False``).
    Per point there is no row to share: the tabulation is per point and the plain path's Newton
    steps are taken (no recompute pass), so this is the plain path's arithmetic without ``jacfwd``
    on stacked vectors and without the unused roots.
    """
    if not covers(model, n, m):
        return None
    n, m = int(n), int(m)

    def point(theta, e, amplitude, omega, g):
        args = [jnp.asarray(x, jnp.float64) for x in (theta, e, amplitude, omega, g)]
        shape = jnp.broadcast_shapes(*(x.shape for x in args))
        th, e_, am, om, g_ = (jnp.broadcast_to(x, shape).reshape(-1) for x in args)
        out = _per_point_scalar(n, m, th, e_, am, om, g_, radius)
        out = {k: v.reshape(shape) for k, v in out.items()}
        if not radius:
            out["spectral_radius"] = jnp.full(shape, jnp.nan, jnp.float64)
        return out

    return point


def _per_point_scalar(n, m, theta, e, amplitude, omega, g, radius):
    """Return the results on 1-D arrays of points: the plain path's ``rho``, then :func:`_point`.

    ``rho`` is :func:`~wedgejax.amplitude_curve.paper_branch_rho`'s.
    """
    def one(th, e_, am, om, g_):
        rho, found, above = ac.paper_branch_rho(KIND, n, m, th, e_, am, om, g_)
        return _point(n, m, th, e_, am, om, g_, rho, found, above, radius=radius)

    return jax.vmap(one)(theta, e, amplitude, omega, g)


__all__ = ["FAST_STEPS", "atlas_kernel", "covers", "point_function"]
