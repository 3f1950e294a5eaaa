"""Every orbit of an (n, m) family at one drive, and how many of them are stable (coexisting patterns).

The closed forms of :mod:`wedgejax.orbits` give one orbit per call; a family has more:

* **period two** (``n != 2m - 1``): every root ``rho`` of ``A(rho) = amplitude``
  (:func:`wedgejax.amplitude_curve.all_period_two`) is an orbit, with unique phases
  (:func:`~wedgejax.amplitude_curve.phases_of_rho`). The family (n, m) owns the roots with
  ``2m - 2 < (2m - 1) rho < 2m`` (the two pieces of ``A(rho)`` next to its pole ``rho = 1``): the
  steady state depends on ``u = (2m - 1) rho`` and ``n`` only, so a root with ``u`` in
  ``(2m, 2m + 1)`` *is* the (n, m + 1) orbit with ``u`` in that range (for (2, 1), ``rho`` in
  (2, 3) is the mirror image of the (2, 2) orbit) and counting it here would count it twice.
  On the square wedge (``tan^2 theta = 1`` to rounding) ``rho = 1`` is an orbit for every
  amplitude above its arccos limit, with either sign of the (common) phase: both are added.
* **period one** (``n = 2m - 1``, ``rho = 1``): the cosine condition ``cos phi = c`` has two
  roots, the principal arccos (the edge decelerating at the impact, the closed form's choice) and
  ``-arccos`` (the edge accelerating). The timing condition holds for both (``phi_l = phi_r``), so
  both are built, each with its own drive offsets (64) for the rotational wedge, and each is
  *verified on the map*, not assumed.

Every candidate is checked to be a fixed point of its ``k``-impact map
(:func:`wedgejax.models.iterate`) to :data:`FIXED_POINT_TOLERANCE` (relative), duplicates (the two
signs of ``phi = 0``) are dropped, and its class comes from :func:`wedgejax.multipliers.orbit_stability`.

What "coexist" means depends on the model: the **linear** (and square) wedge has one drive,
``A sin(omega t)`` on both edges, so its orbits at one ``(theta, e, A)`` are attractors of one
and the same map (multistability; the tests find them all by Newton from many seeds). The
**rotational** wedge's drive (64) carries offsets chosen so that ``mu = 0`` at the orbit's own
impacts; its orbits at one ``(theta, e, A)`` are the patterns the family offers at that amplitude,
each selected by its offsets.

Everything is pure and traceable in ``theta, e, amplitude, omega, g`` (``model, n, m, max_orbits``
static), so sweeps ``vmap`` it (:func:`wedgejax.sweep.sweep` with ``coexistence=True``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from .compiled import compiled
from .models import iterate
from .multipliers import Stability, orbit_stability
from .newton import wrap_angle
from .orbits import Orbit, linear_orbit, rotational_orbit
from .params import STANDARD_GRAVITY, TWO_PI, RotationalWedge, State, as_array
from .reasons import Reason

MODELS = ("rotational", "linear", "square")
#: Relative residual ``|P^k(x) - x|`` (velocities and position scaled by their largest, the phase by pi)
#: below which a candidate counts as an orbit.
FIXED_POINT_TOLERANCE = 1e-9
#: Two orbits whose states differ by less than this (relative, as above) are one orbit.
DISTINCT_TOLERANCE = 1e-7
# Roots of A(rho) asked for: those outside the family's two pieces are dropped afterwards.
_EXTRA_ROOTS = 4

__all__ = ["DISTINCT_TOLERANCE", "FIXED_POINT_TOLERANCE", "FamilyOrbits", "MODELS", "count_stable",
           "family_orbits", "fixed_point_residual"]


class FamilyOrbits(NamedTuple):
    """Every orbit of a family at one drive: ``orbit`` stacked on a leading axis of ``max_orbits``.

    ``valid[i]``: entry ``i`` is an orbit (a verified fixed point, distinct from the others); the
    valid entries come first: the roots of ``A(rho)`` in increasing ``rho``, then (square wedge, and period
    one) ``rho = 1`` with the principal phase and with its negative. Entries
    past them are padding (their numbers NaN, reason not OK).
    """

    orbit: Orbit
    valid: Array


def _kind(model: str) -> str:
    if model not in MODELS:
        raise ValueError(f"coexistence covers the models {MODELS}, got {model!r}")
    return "rotational" if model == "rotational" else "linear"


def _scale(x: Array) -> Array:
    big = jnp.max(jnp.abs(x[..., :3]), axis=-1, keepdims=True)
    return jnp.concatenate([jnp.broadcast_to(big, big.shape[:-1] + (3,)),
                            jnp.full(big.shape, jnp.pi, big.dtype)], axis=-1)


def fixed_point_residual(orbit: Orbit) -> Array:
    """Return ``max |P^k(x) - x| / scale`` of one orbit.

    The phase difference is wrapped; velocities and ``R`` are scaled by the largest of them, the phase by pi.
    """
    nxt, _ = iterate(orbit.state, orbit.params, orbit.period)
    x = orbit.state.vector()
    diff = nxt.vector() - x
    diff = diff.at[..., 3].set(wrap_angle(diff[..., 3]))
    return jnp.max(jnp.abs(diff) / _scale(x), axis=-1)


def _flipped(orbit: Orbit, kind: str) -> Orbit:
    """Return the orbit with the other sign of its (common) impact phase: ``phi -> -phi``, same steady state."""
    st = orbit.state
    phase = -st.phase
    state = State(st.vr, st.vn, st.r, phase)
    params = orbit.params
    if kind == "rotational":
        p = params
        params = RotationalWedge(p.theta, p.e, p.amplitude, p.omega, p.g, -p.phi_right, -p.phi_left)
    return Orbit(state, orbit.flight_times, params, orbit.reason)


def _build(kind, n, m, theta, e, amplitude, omega, g, rho):
    fn = rotational_orbit if kind == "rotational" else linear_orbit
    return fn(n, m, theta, e, amplitude, omega, g, rho=rho)


def _stack(orbits: list[Orbit]) -> Orbit:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *orbits)


def _candidates(kind, n, m, theta, e, amplitude, omega, g, max_orbits):
    """Return ``(stacked orbits, keep)`` of every candidate (unverified beyond the closed form's own checks)."""
    from .amplitude_curve import _curve, _square, all_period_two

    one = jnp.ones_like(theta)
    if n == 2 * m - 1:
        principal = _build(kind, n, m, theta, e, amplitude, omega, g, one)
        return _stack([principal, _flipped(principal, kind)]), jnp.array([True, True])
    rho, found = all_period_two(kind, n, m, theta, e, amplitude, omega, g, max_roots=max_orbits + _EXTRA_ROOTS)
    u = (2 * m - 1) * rho
    own = found & (u > 2 * m - 2) & (u < 2 * m)  # the family's two pieces next to its pole
    roots = jax.vmap(lambda r: _build(kind, n, m, theta, e, amplitude, omega, g, r))(jnp.where(own, rho, jnp.nan))
    # The square wedge: rho = 1 solves (52) identically; both signs of the common phase.
    square = _square(_curve(kind, n, theta, e, omega, g))
    principal = _build(kind, n, m, theta, e, amplitude, omega, g, one)
    extra = _stack([principal, _flipped(principal, kind)])
    orbits = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), roots, extra)
    return orbits, jnp.concatenate([own, jnp.stack([square, square])])


def _all_orbits(model, n, m, theta, e, amplitude, omega, g, max_orbits):
    kind = _kind(model)
    theta, e, amplitude, omega, g = (as_array(v) for v in (theta, e, amplitude, omega, g))
    if model == "square":
        theta = jnp.full_like(e, jnp.pi / 4)
    orbits, keep = _candidates(kind, n, m, theta, e, amplitude, omega, g, max_orbits)
    residual = jax.vmap(fixed_point_residual)(orbits)
    ok = keep & (orbits.reason == Reason.OK) & (residual <= FIXED_POINT_TOLERANCE)
    # Distinct states: drop a candidate equal to an earlier valid one (phi = 0 with both signs).
    x = orbits.state.vector()
    diff = x[:, None, :] - x[None, :, :]
    diff = diff.at[..., 3].set(wrap_angle(diff[..., 3]))
    close = jnp.max(jnp.abs(diff) / _scale(x)[:, None, :], axis=-1) <= DISTINCT_TOLERANCE
    count = ok.shape[0]
    earlier = jnp.tril(jnp.ones((count, count), bool), -1)  # [i, j]: j < i
    duplicate = jnp.any(close & earlier & ok[None, :], axis=1)
    ok = ok & ~duplicate
    # Valid first (stable sort keeps the order of rho / of the signs).
    order = jnp.argsort(~ok, stable=True)
    orbits = jax.tree.map(lambda a: a[order], orbits)
    return orbits, ok[order]


def _mask(orbit: Orbit, valid: Array) -> Orbit:
    state = State(*(jnp.where(valid, s, jnp.nan) for s in orbit.state))
    times = jnp.where(valid[..., None], orbit.flight_times, jnp.nan)
    reason = jnp.where(valid, orbit.reason, jnp.where(orbit.reason == Reason.OK, jnp.int32(Reason.NO_SOLUTION),
                                                      orbit.reason))
    return Orbit(state, times, orbit.params, reason)


@compiled("model", "n", "m", "max_orbits")
def family_orbits(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY,
                  max_orbits: int = 4) -> FamilyOrbits:
    """Return every orbit of the (n, m) family of ``model`` at ``(theta, e, amplitude)`` (:class:`FamilyOrbits`).

    ``model``: ``"rotational"`` (amplitude [rad]), ``"linear"`` or ``"square"`` (linear at 45 deg,
    ``theta`` unused; amplitude [m]). Scalars in, a leading axis of ``max_orbits`` out (at most
    ``max_orbits`` orbits are returned; :func:`count_stable` counts them all). Each valid entry is a
    fixed point of its map to :data:`FIXED_POINT_TOLERANCE`, with the map's parameters (for the
    rotational wedge, its own drive offsets). Pure, vmappable, jittable with the first three and
    ``max_orbits`` static.
    """
    orbits, ok = _all_orbits(model, n, m, theta, e, amplitude, omega, g, max_orbits)
    orbits = jax.tree.map(lambda a: a[:max_orbits], orbits)
    ok = ok[:max_orbits]
    if ok.shape[0] < max_orbits:  # period one has two candidates: pad
        pad = max_orbits - ok.shape[0]
        orbits = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), orbits)
        ok = jnp.concatenate([ok, jnp.zeros(pad, bool)])
    return FamilyOrbits(_mask(orbits, ok), ok)


@compiled("model", "n", "m", "max_orbits")
def count_stable(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=STANDARD_GRAVITY,
                 max_orbits: int = 4) -> tuple[Array, Array]:
    """Return ``(orbits, stable)``: how many orbits of the family exist at this drive, and how many are stable.

    Stable: exponentially stable (:class:`~wedgejax.multipliers.Stability` STABLE, the Schur-Cohn test
    of the exact Jacobian of each orbit's return map). Counts every candidate found, also past
    ``max_orbits`` (which bounds the roots of ``A(rho)`` asked for). int32 scalars.
    """
    orbits, ok = _all_orbits(model, n, m, theta, e, amplitude, omega, g, max_orbits)
    orbits = _mask(orbits, ok)
    stability = jax.vmap(lambda o: orbit_stability(o).stability)(orbits)
    stable = ok & (stability == Stability.STABLE)
    return jnp.sum(ok).astype(jnp.int32), jnp.sum(stable).astype(jnp.int32)
