"""Fused atlas kernel of the exact rotational wedge: its period-one (2m - 1, m) orbits, classified in one pass.

The plain path (:func:`wedgejax.family.analyse` with ``model="exact"``) builds the orbit by Newton
(``jax.jacfwd`` of the tied residual inside a ``while_loop`` and ``custom_root``, one certified
flight search per pass), then takes ``jax.jacfwd`` of the return map at the orbit (a second
search), the characteristic polynomial, Schur-Cohn and the roots. Profiled on this CPU (16384
points of the (1, 1) atlas, ``benchmarks/bench_exact.py --profile``), Newton is most of it and the
searches some 15 %. For the period-one orbits most of that is not needed:

* the small-amplitude orbit (54)-(58) is an orbit of the exact map (``mu = 0`` at its impacts,
  :func:`wedgejax.exact.exact_orbit`), so Newton's first evaluation, at the seed, is also its
  last (residual ~1e-15 against the tolerance 1e-10): one search at the seed gives the codes, the
  flight time, the residual and -- through the implicit impact time -- the Jacobian;
* the Jacobian is four ``jax.jvp`` columns of the straight-line part of the step
  (:func:`wedgejax.exact._finish`), which share the search's primal: exact forward-mode AD;
* the characteristic polynomial over the sixteen scalar entries and the Schur-Cohn class, as in
  :mod:`wedgejax.kernels`; the roots only where the spectral radius is asked for;
* the seed's state depends on ``theta`` only: on a ``theta`` column times an ``A`` row it is
  computed once per row by broadcasting.

Every point where Newton would take a step (the residual at the seed finite but above the
tolerance) is recomputed with the plain path, so ``exists``, ``reason`` and ``stability`` are the
plain path's and the spectral radius agrees to rounding (the plain path evaluates its Jacobian at
the orbit's wrapped phase, ``arctan2(sin, cos)`` of the seed's: an ulp away). Float64 only: the
certified search needs it (float32 exact orbits are ``INSUFFICIENT_PRECISION`` on the plain path).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from . import exact as ex
from .kernels import Stages, _char_poly, _quartic_class, _recompute
from .newton import wrap_angle
from .orbits import rotational_orbit
from .params import State, StronglyTyped
from .reasons import Reason

# The tolerance of the plain path's Newton (exact.exact_orbit_from_seed's default).
NEWTON_TOLERANCE = 1e-10
# Relative shortfall of the exact flight under the seed's that counts as an earlier crossing.
EARLIER = 1e-9


def covers(model: str, n: int, m: int) -> bool:
    """Return True where this module has a fused kernel: the exact model's period-one (2m - 1, m) orbits."""
    return model == "exact" and int(n) == 2 * int(m) - 1 and int(m) >= 1


def _jacobian_columns(state, params, time):
    """Return the four columns ``d(next state)/d(state)`` of the exact step whose impact time is ``time``.

    Forward mode (``jax.jvp``: exact AD, the impact time's implicit derivative included) pushed one
    stage at a time through the step's straight-line part (:func:`wedgejax.exact._impact_state` =
    :func:`~wedgejax.exact._flight_of`, :func:`~wedgejax.exact._impact_ball`,
    :func:`~wedgejax.exact._impact_of_ball`). XLA fuses the stages as it likes: storing each
    stage's values before the next read them (:func:`wedgejax.kernels._stored`, here and at the
    Jacobian's entries and the polynomial's coefficients) made the kernel 1.3-1.5 times slower on
    this CPU (117-134 ms against 86-93 ms for the 300 x 300 benchmark grid, jax 0.10), so none is.
    """
    names = ("px", "py", "vx", "vy", "phase")  # the flight's fields that depend on the state

    def flight(*x):
        f = ex._flight_of(State(*x), params, 0)
        return tuple(getattr(f, k) for k in names)

    primal = tuple(state)
    zero, one = jnp.zeros_like(state.vr), jnp.ones_like(state.vr)
    units = [tuple(one if i == j else zero for i in range(4)) for j in range(4)]
    f0 = ex._flight_of(state, params, 0)
    dyn = flight(*primal)
    d_dyn = [jax.jvp(flight, primal, u)[1] for u in units]

    def ball(*d):
        return ex._impact_ball(f0._replace(**dict(zip(names, d))), time)

    b = ball(*dyn)
    d_b = [jax.jvp(ball, dyn, t)[1] for t in d_dyn]

    def impact(phase0, *bb):
        return tuple(ex._impact_of_ball(phase0, *bb, params)[0])

    return [jax.jvp(impact, (dyn[4], *b), (t[4], *tb))[1] for t, tb in zip(d_dyn, d_b)]


def _orbit_and_jacobian(n, m, theta, e, amplitude, omega, g):
    """Return ``(reason, jacobian rows, flags)`` of the exact (2m - 1, m) orbit on the broadcast of the inputs.

    ``reason`` as :func:`wedgejax.exact.exact_orbit`'s; the Jacobian of the one-impact map at the
    orbit as a 4 x 4 nested list of arrays (NaN where the step is inadmissible); ``flags``: points
    where the plain path's Newton would iterate (recompute them with it).
    """
    seed = rotational_orbit(n, m, theta, e, amplitude, omega, g)
    params = ex.ExactWedge(theta, e, amplitude, omega, g, seed.params.phi_right, seed.params.phi_left)
    exists = seed.reason == Reason.OK
    range_ok = ex.edges_in_range(params)
    # exact_orbit masks a missing seed, exact_orbit_from_seed an edge out of range: NaN stops the search.
    keep = exists & range_ok
    state = State(*(jnp.where(keep, v, jnp.nan) for v in seed.state))
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in state), jnp.shape(theta), jnp.shape(amplitude))
    state = State(*(jnp.broadcast_to(v, shape) for v in state))
    tied = params._replace(phi_right=state.phase, phi_left=state.phase)  # exact._tie at the seed

    found = ex._find(state, tied, 0)

    out = ex._finish(state, tied, 0, found)
    nxt, code, time = out.state, out.reason, out.time

    columns = _jacobian_columns(state, tied, found.time)
    primal = tuple(state)

    # Newton's first pass (exact._newton_tied): the residual and its error at the seed.
    diff = [nxt.vr - state.vr, nxt.vn - state.vn, nxt.r - state.r, wrap_angle(nxt.phase - state.phase)]
    bad = code != Reason.OK
    diff = [jnp.where(bad, jnp.nan, d) for d in diff]
    size = functools.reduce(jnp.maximum, [jnp.abs(v) for v in primal])
    err = functools.reduce(jnp.maximum, [jnp.abs(d) for d in diff]) / (1.0 + size)
    err = jnp.where(jnp.isfinite(err), err, jnp.inf)
    converged = err <= NEWTON_TOLERANCE
    flags = keep & jnp.isfinite(err) & ~converged & (code == Reason.OK)

    # exact_orbit_from_seed's codes: the seed's flight, an earlier crossing, Newton's convergence.
    earlier = time < seed.flight_times[..., 0] * (1.0 - EARLIER)
    seed_code = jnp.where((code == Reason.OK) & earlier, jnp.int32(ex.EARLIER_CROSSING), code)
    newton = jnp.where(converged, code, jnp.int32(Reason.NOT_CONVERGED))
    reason = jnp.where(~range_ok, jnp.int32(ex.EDGE_OUT_OF_RANGE), jnp.where(seed_code != Reason.OK, seed_code, newton))
    reason = jnp.where(exists, reason, seed.reason).astype(jnp.int32)
    # models.iterate masks an inadmissible step with NaN (ExactWedge.step_with_reason).
    a = [[jnp.where(bad, jnp.nan, columns[j][i]) for j in range(4)] for i in range(4)]
    return reason, a, flags


def _classify(reason, a, e, *, radius):
    """Return the sweep's outputs from the orbit's ``reason`` and Jacobian ``a`` (as ``analyse`` would)."""
    orbit_exists = reason == Reason.OK
    finite_jac = orbit_exists
    for row in a:
        for x in row:
            finite_jac = finite_jac & jnp.isfinite(x)
    exists_jac = finite_jac
    c = _char_poly(a)
    cls, rho, finite_out = _quartic_class(c, e, exists_jac, radius=radius)
    out = {} if rho is None else {"spectral_radius": rho}
    reason = jnp.where(orbit_exists & ~(finite_jac & finite_out), jnp.int32(Reason.NOT_FINITE), reason)
    out["exists"] = reason == Reason.OK
    out["reason"] = reason.astype(jnp.int8)
    out["stability"] = cls
    return out


def _block(n, m, theta, e, amplitude, omega, g, *, radius):
    """Return ``(outputs, flags)`` on the broadcast of ``theta`` and ``amplitude`` (see :func:`atlas_kernel`)."""
    reason, a, flags = _orbit_and_jacobian(n, m, theta, e, amplitude, omega, g)
    out = _classify(reason, a, e, radius=radius)
    return out, flags


def _plain(n, m, theta, e, amplitude, omega, g, *, radius):
    """Return the plain path's outputs (:func:`wedgejax.family.analyse`) on 1-D ``theta``, ``amplitude``."""
    from .family import analyse

    def one(th, am):
        r = analyse("exact", n, m, th, e, am, omega, g)
        out = {"exists": r.exists, "reason": r.reason.astype(jnp.int8), "stability": r.stability.astype(jnp.int8)}
        if radius:
            out["spectral_radius"] = r.spectral_radius
        return out

    return jax.vmap(one)(theta, amplitude)


@functools.cache
def atlas_kernel(model: str, n: int, m: int, *, radius: bool = False, precision: str = "float64") -> Callable | None:
    """Return a jitted ``kernel(theta_row, e, amplitude_row, omega, g) -> dict`` for the exact (n, m) atlas, or None.

    The interface of :func:`wedgejax.kernels.atlas_kernel`: ``theta_row`` [rad] ``(N,)``,
    ``amplitude_row`` [rad] ``(M,)``, scalars ``e``, ``omega`` [rad/s], ``g`` [m/s^2]; returns
    ``(N, M)`` arrays ``exists`` (bool), ``reason`` (int8), ``stability`` (int8) and, with
    ``radius``, ``spectral_radius`` (float64), those of :func:`wedgejax.family.analyse`; also
    ``recomputed`` (bool): the points solved again by the plain path (Newton iterates there). None
    where :func:`covers` is False or for ``precision="mixed"`` (the certified search is float64).

    The kernel also carries its two programs as ``kernel.stages`` (:class:`wedgejax.kernels.Stages`):
    the seed's pass on every point, and the plain path on the flagged ones, which the sweep runs and
    compiles only for a block with such a point (it is most of the program: 3.7 of its 5 s of compile).
    """
    if precision not in ("float64", "mixed"):
        raise ValueError(f"precision must be 'float64' or 'mixed', not {precision!r}")
    if not covers(model, n, m) or precision != "float64":
        return None
    n, m = int(n), int(m)

    def cast(*args):
        return tuple(jnp.asarray(x).astype(jnp.float64) for x in args)

    def first(theta_row, e, amplitude_row, omega, g):
        theta_row, e, amplitude_row, omega, g = cast(theta_row, e, amplitude_row, omega, g)
        out, flags = _block(n, m, theta_row[:, None], e, amplitude_row[None, :], omega, g, radius=radius)
        out["recomputed"] = flags
        return out

    def finish(theta_row, e, amplitude_row, omega, g, out):
        # The plain path on the flagged points: most of the kernel's program (its Newton loop and
        # jacfwd), which the sweep compiles only for a block that has such a point (kernels.Stages).
        theta_row, e, amplitude_row, omega, g = cast(theta_row, e, amplitude_row, omega, g)
        nt, na = theta_row.shape[0], amplitude_row.shape[0]
        flags = out["recomputed"]
        flat = {k: v.reshape(-1) for k, v in out.items() if k != "recomputed"}

        def plain(th, am):
            return _plain(n, m, th, e, am, omega, g, radius=radius)

        flat = _recompute(plain, flags.reshape(-1), lambda i: theta_row[jnp.minimum(i // na, nt - 1)],
                          lambda i: amplitude_row[i % na], flat, nt * na)
        res = {k: v.reshape(nt, na) for k, v in flat.items()}
        res["recomputed"] = flags
        return res

    @jax.jit
    def kernel(theta_row, e, amplitude_row, omega, g):
        return finish(theta_row, e, amplitude_row, omega, g, first(theta_row, e, amplitude_row, omega, g))

    staged = StronglyTyped(kernel)
    staged.stages = Stages(StronglyTyped(jax.jit(first)), jax.jit(finish), "recomputed")
    return staged


def point_function(model: str, n: int, m: int, *, radius: bool = True) -> Callable | None:
    """Return None: the exact kernel has no per-point form (the sweep then uses the plain path point by point).

    The interface of :func:`wedgejax.kernels.point_function`. The kernel's exactness rests on
    recomputing, with the plain path, the points where Newton would iterate; a per-point function
    under ``vmap`` would run that path (its loops) on every point, which is slower than the plain
    path alone. The sweep reaches the kernel through :func:`atlas_kernel` (block mode).
    """
    del model, n, m, radius
    return None


__all__ = ["NEWTON_TOLERANCE", "atlas_kernel", "covers", "point_function"]
