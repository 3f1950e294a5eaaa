"""Stability boundaries along a one-parameter path, located to machine precision and typed.

An orbit gains or loses stability where a multiplier crosses the unit circle. For a real map the
crossing is one of three kinds, each the zero of a polynomial in the coefficients of the
characteristic polynomial ``p(lambda) = det(lambda I - J)`` of the exact Jacobian
(:func:`wedgejax.multipliers.jacobian`, :func:`~wedgejax.multipliers.characteristic_polynomial`):

* fold (a real multiplier through +1): ``p(1) = det(I - J) = prod(1 - lambda_i)``;
* flip / period doubling (through -1): ``(-1)^d p(-1) = det(I + J) = prod(1 + lambda_i)``;
* Neimark-Sacker (a complex pair through ``|lambda| = 1``): ``det(I - J ^ J) =
  prod_{i<j} (1 - lambda_i lambda_j)``, the determinant of ``I`` minus the second compound
  (bialternate square) of ``J``, whose eigenvalues are the products ``lambda_i lambda_j``. It is the
  Schur-Cohn inner determinant that vanishes where two roots have product 1; a real reciprocal
  pair ``(lambda, 1/lambda)`` (a "neutral saddle") also zeroes it, so every zero is checked on the
  roots: only ``|lambda_i + lambda_j| < 2`` (a complex pair on the circle) is a Neimark-Sacker point.

All three margins are positive where the orbit is stable (every factor, or conjugate pair of
factors, is positive), so a stability change is a sign change of one of them. The fourth margin
is the existence limit of the frequency-locked period-one orbits: one minus the arccos argument
of (53) (for the rotational wedge, ``1 - A_min / A`` with ``A_min`` of (58)).

The spectral radius itself is never used for root finding: it is not smooth where eigenvalues
collide, and Newton on the wrong margin converges to the wrong point. The procedure
(:func:`find_boundaries`) is: a vmapped scan of the path, bisection of each change of existence,
a logarithmically spaced scan away from each existence edge (stable slivers about 1e-4 of ``A``
wide lie just above the minimum amplitude), brackets from sign changes of each margin between
existing neighbours, then safeguarded Newton (derivatives by ``jax.jvp``) on the margin that
changed sign, accepted only where the orbit exists.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .compiled import compiled
from .family import analyse, orbit_of
from .multipliers import LABELS, Stability, jacobian
from .orbits import steady_state
from .params import STANDARD_GRAVITY, as_array
from .polynomial import (  # noqa: F401  (re-exported: the margins used to live here)
    _determinant,
    characteristic_polynomial,
    companion,
    critical_pair,
    flip_margin,
    fold_margin,
    neimark_sacker_margin,
    schur_cohn_inner,
    second_compound,
    stability_margins,
)

TWO_PI = 2.0 * np.pi
PARAMETERS = ("theta", "e", "amplitude")
MARGINS = ("fold", "flip", "neimark-sacker", "existence")
FOLD, FLIP, NEIMARK_SACKER, EXISTENCE = range(4)
#: The types of a boundary. A multiplier +1 where the family exists on both sides (it does not
#: turn) is a ``branch-point`` (transcritical or pitchfork: another orbit crosses this one and
#: exchanges stability with it, see :mod:`wedgejax.branch`); a ``fold`` is a multiplier +1 where the
#: family turns (it exists on one side only). Both vanish the fold margin ``det(I - J)``.
BOUNDARY_TYPES = ("fold", "branch-point", "flip", "neimark-sacker", "existence")


def margin_index(kind) -> int:
    """Return the index in :data:`MARGINS` of the test function of boundary type ``kind``."""
    return FOLD if kind == "branch-point" else MARGINS.index(kind)


class Point(NamedTuple):
    """A point of parameter space in the package's units (radians, metres, seconds)."""

    theta: Array
    e: Array
    amplitude: Array
    omega: Array
    g: Array

    def at(self, name: str, value) -> Point:
        """Return the point with parameter ``name`` set to ``value``."""
        return self._replace(**{name: value})


def make_point(theta=0.0, e=0.0, amplitude=0.0, omega=TWO_PI, g=STANDARD_GRAVITY) -> Point:
    """Return a :class:`Point` of float arrays (unused entries may stay 0)."""
    return Point(*(as_array(v) for v in (theta, e, amplitude, omega, g)))


def _arccos_arguments(model: str, n: int, m: int, point: Point):
    """Return the arccos arguments of the steady phases of an orbit with ``rho = 1``, (24) and (53).

    The period-one orbits and the square wedge's period-two orbits (``rho = 1``, (38)): the same
    expressions as :func:`wedgejax.orbits.rotational_phases` / ``linear_phases``, kept unclipped so
    that the existence margin is smooth on both sides of the limit. (A period-two orbit of a
    non-square wedge does not end where these reach 1: see :func:`existence_margin`.)
    """
    theta = jnp.full_like(point.e, jnp.pi / 4) if model == "square" else point.theta
    st = steady_state(n, m, 1.0, theta, point.omega, point.g)
    e, a, w = point.e, point.amplitude, point.omega
    if model == "rotational":
        k = jnp.tan(theta) / ((1.0 + e) * st.r * a * w)
    else:
        k = jnp.sin(theta) / ((1.0 + e) * a * w)
    return k * (st.vn_right - e * st.vn_left), k * (st.vn_left - e * st.vn_right)


@compiled("model", "n", "m")
def existence_margin(model: str, n: int, m: int, point: Point) -> Array:
    """Return a smooth function that changes sign at the existence limit, or NaN where none is known.

    Period-one orbits (``n = 2m - 1``) of the rotational, linear and square models, and the square
    model's period-two orbits (``rho = 1``): ``1 - max |c|`` over the arccos arguments ``c`` of the
    steady phases (53) / (24); for the rotational wedge's period-one orbits this is ``1 - A_min / A``
    with ``A_min`` of (58). Their flight times and impact position do not depend on ``A`` or ``e``
    and are positive for every ``theta`` in (0, 90) degrees, so the arccos is the only limit.
    Period-two orbits of the rotational and linear models: ``1 - A_fold / A`` with ``A_fold`` the
    fold of ``A(rho)`` on the paper's branch
    (:func:`wedgejax.amplitude_curve.paper_branch_fold`), where the default orbit is born with its
    partner of the other branch; the arccos argument passes 1 inside the range (``phi_r`` through 0).
    Other models (``exact``): NaN (their limits are found by bisection).
    """
    if model in ("rotational", "linear") and n != 2 * m - 1:
        from .amplitude_curve import paper_branch_fold

        _, a_fold = paper_branch_fold(model, n, m, point.theta, point.e, point.omega, point.g)
        return 1.0 - a_fold / point.amplitude
    if model not in ("rotational", "linear", "square") or (model != "square" and n != 2 * m - 1):
        return jnp.full_like(point.amplitude, jnp.nan)
    c_r, c_l = _arccos_arguments(model, n, m, point)
    return 1.0 - jnp.maximum(jnp.abs(c_r), jnp.abs(c_l))


@compiled("model", "n", "m")
def point_polynomial(model: str, n: int, m: int, point: Point) -> tuple[Array, Array]:
    """Return ``(exists, poly)``: whether the orbit exists and its characteristic polynomial.

    No root finding and no classification: this is the function that Newton differentiates.
    """
    orbit = orbit_of(model, n, m, *point)
    poly = characteristic_polynomial(jacobian(orbit))
    exists = orbit.exists & jnp.all(jnp.isfinite(poly))
    return exists, jnp.where(exists, poly, jnp.nan)


@compiled("model", "n", "m")
def margins_of(model: str, n: int, m: int, point: Point, poly: Array) -> Array:
    """Return the four margins ``(fold, flip, neimark-sacker, existence)`` at ``point`` from ``poly``.

    Where ``e = 1`` the map preserves phase volume (the determinant of every one-impact Jacobian is
    ``e``): its multipliers come in reciprocal pairs, which zero the Neimark-Sacker margin
    identically, so it is NaN there (a pair leaves the unit circle of a conservative map by a Krein
    collision, which this test function does not see). Fold and flip margins stay meaningful.
    """
    mg = stability_margins(poly)
    mg = mg.at[..., NEIMARK_SACKER].set(jnp.where(point.e == 1.0, jnp.nan, mg[..., NEIMARK_SACKER]))
    return jnp.concatenate([mg, existence_margin(model, n, m, point)[None]])


@compiled("model", "n", "m")
def point_margins(model: str, n: int, m: int, point: Point) -> tuple[Array, Array]:
    """Return ``(exists, margins)`` with margins ``(fold, flip, neimark-sacker, existence)``, shape ``(4,)``.

    The stability margins are NaN where the orbit does not exist; the existence margin is defined
    on both sides (NaN for orbits without a closed-form limit).
    """
    exists, poly = point_polynomial(model, n, m, point)
    return exists, margins_of(model, n, m, point, poly)


# ----------------------------------------------------------------------------------------
# Kernels. A :class:`Frame` maps coordinates ``u`` (2,) affinely onto ``(theta, e, amplitude)``:
# a path uses ``u[0]`` only, a plane both. The frame is an array argument, so each kernel is
# compiled once per orbit ``(model, n, m)`` whatever the path or plane.
# ----------------------------------------------------------------------------------------


class Frame(NamedTuple):
    """``point(u) = origin + u @ axes`` in ``(theta, e, amplitude)``, with ``omega, g`` fixed."""

    origin: Array  # (3,)
    axes: Array  # (2, 3)
    omega: Array
    g: Array

    def point(self, u: Array) -> Point:
        v = self.origin + u @ self.axes
        return Point(v[0], v[1], v[2], self.omega, self.g)


def _unit(name: str) -> np.ndarray:
    """Return the unit vector of parameter ``name`` in ``(theta, e, amplitude)``."""
    return np.eye(3)[PARAMETERS.index(name)]


def path_frame(param: str, fixed: Point) -> Frame:
    """Return the frame of the path ``param = u[0]`` through ``fixed`` (``u[1]`` unused)."""
    origin = np.array([float(fixed.theta), float(fixed.e), float(fixed.amplitude)]) * (1.0 - _unit(param))
    axes = np.stack([_unit(param), np.zeros(3)])
    return Frame(origin, axes, _host_float(fixed.omega), _host_float(fixed.g))


def plane_frame(x: str, y: str, lo, span, fixed: Point) -> Frame:
    """Return the frame of the plane ``x = lo[0] + u[0] span[0]``, ``y = lo[1] + u[1] span[1]``."""
    origin = np.array([float(fixed.theta), float(fixed.e), float(fixed.amplitude)])
    origin = origin * (1.0 - _unit(x) - _unit(y)) + lo[0] * _unit(x) + lo[1] * _unit(y)
    axes = np.stack([span[0] * _unit(x), span[1] * _unit(y)])
    return Frame(origin, axes, _host_float(fixed.omega), _host_float(fixed.g))


def _host_float(x) -> np.ndarray:
    """Return ``x`` as a float64 NumPy scalar array (frames stay on the host: no eager JAX operation)."""
    return np.asarray(np.asarray(x), dtype=np.float64)


def frame_margins(model: str, n: int, m: int, frame: Frame, u: Array):
    """Return ``(exists, margins (4,), poly)`` at coordinates ``u`` of ``frame``."""
    point = frame.point(u)
    exists, poly = point_polynomial(model, n, m, point)
    return exists, margins_of(model, n, m, point, poly), poly


@partial(jax.jit, static_argnames=("model", "n", "m"))
def scan_points(model: str, n: int, m: int, frame: Frame, u: Array):
    """Return ``(exists, margins (N, 4), stability (N,), multipliers (N, d))`` at ``u`` (N, 2)."""

    def one(u):
        point = frame.point(u)
        a = analyse(model, n, m, *point)
        mg = margins_of(model, n, m, point, a.stability_detail.polynomial)
        return a.exists, mg, a.stability, a.multipliers

    return jax.vmap(one)(u)


@partial(jax.jit, static_argnames=("model", "n", "m"))
def differentiate_points(model: str, n: int, m: int, frames: Frame, u: Array):
    """Return ``(exists, margins (B, 4), d margins / du (B, 4, 2), poly (B, d+1), d poly / du)``.

    One forward-mode pass (``jax.jacfwd``, two tangents) per point. Each point has a frame of its
    own (``frames``: every field with a leading axis ``B``), so that the points of several planes
    are evaluated in one call (:func:`wedgejax.continuation.trace_planes`); :func:`differentiate`
    repeats one frame for every point. One compiled program serves both.
    """

    def one(frame, u):
        def f(u):
            exists, mg, poly = frame_margins(model, n, m, frame, u)
            return (mg, poly), (exists, mg, poly)

        (dmg, dpoly), (exists, mg, poly) = jax.jacfwd(f, has_aux=True)(u)
        return exists, mg, dmg, poly, dpoly

    return jax.vmap(one)(frames, u)


@partial(jax.jit, static_argnames=("model", "n", "m"))
def bisect_existence(model: str, n: int, m: int, frame: Frame, inside: Array, outside: Array):
    """Return the last point found inside on each segment ``inside -> outside`` (B, 2).

    Bisection on the existence flag itself (64 halvings of the segment) works for every way an
    orbit can stop existing: an arccos argument beyond 1 (period one), the fold of ``A(rho)``
    (period two: the flag flips exactly at ``A = A_fold``, :func:`existence_margin`), a flight time
    or ``R`` reaching 0, the exact model's own limits.
    """

    def exists(u):
        orbit = orbit_of(model, n, m, *frame.point(u))
        return orbit.exists & jnp.all(jnp.isfinite(orbit.flight_times))

    def one(a, b):
        def body(_, tt):
            t0, t1 = tt
            c = 0.5 * (t0 + t1)
            ok = exists(a + c * (b - a))
            return jnp.where(ok, c, t0), jnp.where(ok, t1, c)

        t0, _ = jax.lax.fori_loop(0, 64, body, (jnp.zeros((), a.dtype), jnp.ones((), a.dtype)))
        return a + t0 * (b - a)

    return jax.vmap(one)(inside, outside)


CHUNK = 256  # scans run in chunks of this many points: fixed shapes, one compilation
DIFF_CHUNK = 16  # the same for derivative evaluations


def _bucket(count: int, minimum: int = 8) -> int:
    """Return the smallest ``minimum * 2**k >= count`` (:func:`wedgejax.batch.bucket`)."""
    from .batch import bucket

    return bucket(count, minimum)


def pad(x: np.ndarray, size: int) -> np.ndarray:
    """Return ``x`` padded to ``size`` by repeating its first entry (:func:`wedgejax.batch.pad`)."""
    from .batch import pad as pad_rows

    return pad_rows(x, size)


def _chunked(kernel, chunk: int, model, n, m, frame, *arrays):
    """Return NumPy ``kernel(model, n, m, frame, *arrays)`` in padded chunks of ``chunk`` points (one compilation)."""
    from .batch import apply

    arrays = [np.asarray(a, dtype=float) for a in arrays]
    call = _kernel_call(kernel, model, n, m)
    return apply(lambda *xs: call(frame, *xs), arrays, chunk=chunk)


def _kernel_call(kernel, model: str, n: int, m: int):
    """Return ``call(*args) = kernel(model, n, m, *args)``, through the command line's program store where it is on."""
    store = _program_store()
    if store is None:
        return lambda *args: kernel(model, n, m, *args)
    return lambda *args: store.call(kernel, (model, n, m), args)


def _program_store():
    """Return the command line's store of exported programs (:mod:`wedgejax.cli.cache`), if it is on.

    Looked up, never imported: only a ``wedgejax`` process that enabled its compilation cache has
    one; the library alone always calls its jitted kernels directly. Through the store a second
    ``wedgejax boundary`` loads the kernels' traced programs instead of tracing them again.
    """
    import sys

    cache = sys.modules.get("wedgejax.cli.cache")
    return getattr(cache, "_ACTIVE", None)


def evaluate(model: str, n: int, m: int, frame: Frame, u) -> tuple:
    """Return NumPy ``(exists, margins (N, 4), stability (N,), multipliers (N, d))`` at ``u`` (N, 2)."""
    return _chunked(scan_points, CHUNK, model, n, m, frame, np.asarray(u, dtype=float).reshape(-1, 2))


def differentiate(model: str, n: int, m: int, frame: Frame, u) -> tuple:
    """Return NumPy ``(exists, margins, d margins / du, poly, d poly / du)`` at ``u`` (B, 2)."""
    u = np.asarray(u, dtype=float).reshape(-1, 2)
    return differentiate_rows(model, n, m, repeat_frame(frame, len(u)), u)


def repeat_frame(frame: Frame, count: int) -> Frame:
    """Return ``frame`` with every field repeated ``count`` times along a new leading axis (NumPy)."""
    return Frame(*(np.broadcast_to(np.asarray(x, dtype=float), (count,) + np.shape(x)) for x in frame))


def stack_frames(frames, index) -> Frame:
    """Return the frames ``frames[index[i]]`` as one :class:`Frame` with a leading axis (NumPy)."""
    index = np.asarray(index, dtype=int)
    return Frame(*(np.stack([np.asarray(x, dtype=float) for x in field])[index] for field in zip(*frames)))


def differentiate_rows(model: str, n: int, m: int, frames: Frame, u) -> tuple:
    """:func:`differentiate` with a frame per point (``frames``: fields with a leading axis ``B``)."""
    from .batch import apply

    u = np.asarray(u, dtype=float).reshape(-1, 2)
    call = _kernel_call(differentiate_points, model, n, m)
    return apply(lambda *xs: call(Frame(*xs[:4]), xs[4]), [*frames, u], chunk=DIFF_CHUNK)


def existence_edges(model: str, n: int, m: int, frame: Frame, inside, outside) -> np.ndarray:
    """Return the last existing point on each segment ``inside -> outside`` (B, 2).

    Located by :func:`bisect_existence` to adjacent floats; for period-two orbits the edge is the
    fold of ``A(rho)``, below the old limit where an arccos argument of (53) reached 1.
    """
    return _chunked(bisect_existence, DIFF_CHUNK, model, n, m, frame, inside, outside)


def refine_segments(model: str, n: int, m: int, frame: Frame, ua, ub, fa, fb, k, *, tol: float = 1e-15,
                    max_iter: int = 100):
    """Return ``(u (B, 2), residual, converged, exists)``: the zero of margin ``k`` on each segment.

    The margins ``fa, fb`` at the ends ``ua, ub`` have opposite signs. Safeguarded Newton in the
    segment's coordinate ``t`` in [0, 1] (the ``rtsafe`` rule: a Newton step is taken only if it
    stays inside the current bracket and at least halves the previous step, else bisection), with
    the derivative from one forward-mode pass; all segments are advanced together, each call one
    vmapped evaluation. Stops at a step or bracket below ``tol`` in ``t``. A NaN inside a bracket
    (the orbit stops existing there) ends that segment unconverged.
    """
    ua, ub = np.asarray(ua, dtype=float), np.asarray(ub, dtype=float)
    fa, fb, k = np.asarray(fa, dtype=float), np.asarray(fb, dtype=float), np.asarray(k, dtype=int)
    count = len(k)
    d = ub - ua
    lo = np.where(fa < 0, 0.0, 1.0)  # f(lo) < 0 < f(hi)
    hi = 1.0 - lo
    with np.errstate(all="ignore"):
        t = np.clip(fa / (fa - fb), 0.0, 1.0)
    t = np.where(np.isfinite(t), t, 0.5)
    step_old = np.ones(count)
    done = np.zeros(count, dtype=bool)
    bad = np.zeros(count, dtype=bool)
    res = np.full(count, np.nan)
    for _ in range(max_iter):
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        _, mg, dmg, _, _ = differentiate(model, n, m, frame, ua[act] + t[act, None] * d[act])
        f = mg[np.arange(act.size), k[act]]
        df = np.einsum("bj,bj->b", dmg[np.arange(act.size), k[act]], d[act])
        res[act] = f
        nan = ~np.isfinite(f)
        lo[act] = np.where(f < 0, t[act], lo[act])
        hi[act] = np.where(f > 0, t[act], hi[act])
        with np.errstate(all="ignore"):
            step = f / df
        newton = t[act] - step
        inside = (newton - np.minimum(lo[act], hi[act])) * (newton - np.maximum(lo[act], hi[act])) < 0
        fast = np.abs(step) < 0.5 * step_old[act]
        t_new = np.where(inside & fast & np.isfinite(newton), newton, 0.5 * (lo[act] + hi[act]))
        fin = nan | (f == 0) | (np.abs(t_new - t[act]) <= tol) | (np.abs(hi[act] - lo[act]) <= 2 * tol)
        step_old[act] = np.abs(t_new - t[act])
        t[act] = np.where(nan | (f == 0), t[act], t_new)
        bad[act] |= nan
        done[act] |= fin
    u = ua + t[:, None] * d
    exists = evaluate(model, n, m, frame, u)[0]
    return u, res, done & ~bad, exists


# ----------------------------------------------------------------------------------------
# The path search.
# ----------------------------------------------------------------------------------------


class Boundary(NamedTuple):
    """One boundary along a path, in the package's units.

    ``value``: the parameter at the boundary; ``type``: one of :data:`BOUNDARY_TYPES`;
    ``stability_below`` / ``stability_above``: the stability labels on either side (``"none"``
    where no orbit); ``margin``: the test function at ``value`` (its residual; NaN for existence);
    ``multipliers``: the multipliers at ``value`` (complex, at the last existing point for an
    existence limit); ``param``: the name of the path's parameter.
    """

    value: float
    type: str
    stability_below: str
    stability_above: str
    margin: float
    multipliers: tuple
    param: str


class BoundaryReport(NamedTuple):
    """Boundaries along ``param`` in ``[lo, hi]`` (sorted) and the stable intervals between them."""

    boundaries: list
    intervals: list
    param: str
    lo: float
    hi: float
    evaluations: int


def _fixed_point(param, theta, e, amplitude, omega, g) -> Point:
    given = {"theta": theta, "e": e, "amplitude": amplitude}
    missing = [k for k, v in given.items() if k != param and v is None]
    if missing:
        raise ValueError(f"find_boundaries along {param} needs {', '.join(missing)}")
    values = (0.0 if given[k] is None or k == param else given[k] for k in PARAMETERS)
    return Point(*(_host_float(v) for v in (*values, omega, g)))  # NumPy: only read on the host


def _critical_q(roots) -> np.ndarray:
    """:func:`~wedgejax.polynomial.critical_pair`'s ``q`` in NumPy (on the host: no compilation per operation)."""
    roots = np.asarray(roots)
    i, j = np.triu_indices(roots.shape[-1], 1)
    prod = roots[..., i] * roots[..., j]
    best = np.argmin(np.abs(prod - 1.0), axis=-1)
    return np.real(np.take_along_axis(roots[..., i] + roots[..., j], best[..., None], -1)[..., 0])


class LineHits(NamedTuple):
    """Boundaries found by :func:`search_lines`, sorted by line then position.

    ``line`` (H,): the line's index; ``point`` (H, 2): frame coordinates; ``kind`` (H,): index in
    :data:`MARGINS` (``EXISTENCE`` for an existence limit, located by bisection: ``point`` is the
    last existing point); ``residual`` (H,): the margin at ``point`` (NaN for existence).
    """

    line: np.ndarray
    point: np.ndarray
    kind: np.ndarray
    residual: np.ndarray
    evaluations: int


def search_lines(model: str, n: int, m: int, frame: Frame, a, b, *, samples: int = 512, edge_samples: int = 192,
                 edge_depth: float = 1e-11) -> LineHits:
    """Return every stability boundary and existence limit on each segment ``a -> b`` (L, 2) of ``frame``.

    All lines are searched together, one vmapped evaluation per phase:

    1. ``samples`` points per line, uniformly;
    2. each change of existence between neighbours bisected to adjacent floats
       (:func:`bisect_existence`), then ``edge_samples`` points logarithmically spaced from the
       edge into the existing side, from a relative distance ``edge_depth`` of the parameter's value
       up to one cell: the stable slivers just above a minimum amplitude are about 1e-4 of it wide;
    3. a bracket wherever a stability margin changes sign between two existing neighbours, refined
       by safeguarded Newton on that margin (:func:`refine_segments`) and kept only where the orbit
       exists at the root; a Neimark-Sacker margin zero only where the pair of product 1 is complex.
    """
    a, b = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    lines = a.shape[0]
    d = b - a
    t = np.linspace(0.0, 1.0, samples)
    evaluations = lines * samples
    exists, mg, _, _ = evaluate(model, n, m, frame, (a[:, None] + t[None, :, None] * d[:, None]).reshape(-1, 2))
    li, tt = np.repeat(np.arange(lines), samples), np.tile(t, lines)
    exists, mg = exists.reshape(lines, samples), mg.reshape(lines, samples, 4)

    # Existence edges.
    el, es = np.nonzero(exists[:, :-1] != exists[:, 1:])
    edge_points = np.zeros((0, 2))
    if el.size:
        t_in = np.where(exists[el, es], t[es], t[es + 1])
        t_out = np.where(exists[el, es], t[es + 1], t[es])
        edge_points = existence_edges(model, n, m, frame, a[el] + t_in[:, None] * d[el], a[el] + t_out[:, None] * d[el])
        evaluations += 64 * el.size
        phys = np.asarray(frame.axes)
        direction = d[el] @ phys  # (E, 3): the line's direction in (theta, e, amplitude)
        length = np.linalg.norm(direction, axis=-1)
        value = np.abs(np.einsum("ej,ej->e", np.asarray(frame.origin) + edge_points @ phys, direction)) / length
        t_edge = np.einsum("ej,ej->e", edge_points - a[el], d[el]) / np.einsum("ej,ej->e", d[el], d[el])
        cell = 1.0 / max(samples - 1, 1)
        start = edge_depth * np.maximum(value / length, cell)
        offsets = np.exp(np.linspace(np.log(start), np.log(cell), edge_samples, axis=-1))  # (E, L)
        t_extra = t_edge[:, None] + np.sign(t_in - t_out)[:, None] * offsets
        l_extra = np.repeat(el[:, None], edge_samples, 1)
        keep = (t_extra > 0.0) & (t_extra < 1.0)
        t_extra = np.concatenate([t_edge, t_extra[keep]])
        l_extra = np.concatenate([el, l_extra[keep]])
        ex2, mg2, _, _ = evaluate(model, n, m, frame, a[l_extra] + t_extra[:, None] * d[l_extra])
        evaluations += t_extra.size
        li, tt = np.concatenate([li, l_extra]), np.concatenate([tt, t_extra])
        exists = np.concatenate([exists.ravel(), ex2])
        mg = np.concatenate([mg.reshape(-1, 4), mg2])
    else:
        exists, mg = exists.ravel(), mg.reshape(-1, 4)
    order = np.lexsort((tt, li))
    li, tt, exists, mg = li[order], tt[order], exists[order], mg[order]

    # Brackets of the stability margins between existing neighbours on the same line.
    pair = (li[:-1] == li[1:]) & exists[:-1] & exists[1:]
    bi, bk = [], []
    for k in (FOLD, FLIP, NEIMARK_SACKER):
        f = mg[:, k]
        idx = np.flatnonzero(pair & np.isfinite(f[:-1]) & np.isfinite(f[1:]) & ((f[:-1] < 0) != (f[1:] < 0)))
        bi.append(idx)
        bk.append(np.full(idx.size, k))
    bi, bk = np.concatenate(bi), np.concatenate(bk)
    hits_line, hits_point, hits_kind, hits_res = [el], [edge_points], [np.full(el.size, EXISTENCE)], [np.full(el.size,
                                                                                                                np.nan)]
    if bi.size:
        lines_b = li[bi]
        ua, ub = a[lines_b] + tt[bi, None] * d[lines_b], a[lines_b] + tt[bi + 1, None] * d[lines_b]
        u, fx, ok, ex_root = refine_segments(model, n, m, frame, ua, ub, mg[bi, bk], mg[bi + 1, bk], bk)
        evaluations += 20 * bi.size
        ok &= ex_root
        if np.any(ok & (bk == NEIMARK_SACKER)):
            _, _, _, at = evaluate(model, n, m, frame, u)
            q = _critical_q(at)
            ok &= (bk != NEIMARK_SACKER) | (np.abs(q) < 2.0)
        hits_line.append(lines_b[ok])
        hits_point.append(u[ok])
        hits_kind.append(bk[ok])
        hits_res.append(fx[ok])
    line, point = np.concatenate(hits_line), np.concatenate(hits_point)
    kind, res = np.concatenate(hits_kind), np.concatenate(hits_res)
    t_hit = np.einsum("hj,hj->h", point - a[line], d[line]) / np.maximum(np.einsum("hj,hj->h", d[line], d[line]),
                                                                           1e-300)
    order = np.lexsort((t_hit, line))
    return LineHits(line[order], point[order], kind[order], res[order], int(evaluations))


def find_boundaries(model: str, n: int, m: int, *, theta=None, e=None, amplitude=None, param: str = "amplitude",
                    lo: float, hi: float, omega: float = TWO_PI, g: float = STANDARD_GRAVITY,
                    samples: int = 512, edge_samples: int = 192, edge_depth: float = 1e-11) -> BoundaryReport:
    """Return every stability change and existence limit of an orbit along one parameter.

    ``param`` (``"theta"``, ``"e"`` or ``"amplitude"``) runs over ``[lo, hi]`` (package units:
    radians for angles); the other two of ``theta, e, amplitude`` are fixed. The search is
    :func:`search_lines` on one line; boundaries are located to a relative accuracy of about
    1e-13 (Newton on the margin that changed sign; bisection to adjacent floats for existence).
    Each boundary carries the stability class on either side (the Schur-Cohn test of
    :mod:`wedgejax.multipliers` at the middle of each segment between boundaries), and the stable
    intervals are the segments classed stable; one that reaches ``lo`` or ``hi`` is clipped there.
    A path with no boundary is a valid, empty answer.
    """
    if param not in PARAMETERS:
        raise ValueError(f"param must be one of {PARAMETERS}, got {param!r}")
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"need finite lo < hi, got [{lo}, {hi}]")
    base = _fixed_point(param, theta, e, amplitude, omega, g)
    frame = path_frame(param, base)
    hits = search_lines(model, n, m, frame, [[lo, 0.0]], [[hi, 0.0]], samples=samples, edge_samples=edge_samples,
                        edge_depth=edge_depth)
    found = []
    for u, k, r in zip(hits.point, hits.kind, hits.residual):
        # One root found from two brackets (a margin that touches zero) is one boundary.
        if not any(f[1] == MARGINS[k] and abs(f[0] - u[0]) <= 1e-12 * max(abs(u[0]), 1e-300) for f in found):
            # A fold margin that changes sign between two points where the orbit exists: the family
            # does not turn there, so the multiplier +1 is a branch point, not a fold.
            found.append((float(u[0]), "branch-point" if k == FOLD else MARGINS[k], float(r)))
    evaluations = hits.evaluations

    def run(v):
        nonlocal evaluations
        v = np.asarray(v, dtype=float)
        evaluations += v.size
        return evaluate(model, n, m, frame, np.stack([v, np.zeros_like(v)], -1))

    # The stability class of each segment, from the Schur-Cohn test at its midpoint.
    cuts = np.array([lo] + [f[0] for f in found] + [hi])
    mids = 0.5 * (cuts[:-1] + cuts[1:])
    _, _, probe_cls, probe_roots = run(np.concatenate([mids, cuts[1:-1]]))
    seg_cls = probe_cls[: mids.size]
    labels = [LABELS[int(c)] for c in seg_cls]
    boundaries = []
    for j, (value, kind, res) in enumerate(found):
        # For an existence limit ``value`` is the last point inside: its multipliers are finite.
        mult = tuple(complex(z) for z in probe_roots[mids.size + j])
        boundaries.append(Boundary(value, kind, labels[j], labels[j + 1], res, mult, param))
    intervals = []
    for j, c in enumerate(seg_cls):
        if c != Stability.STABLE:
            continue
        if intervals and intervals[-1][1] == cuts[j]:
            intervals[-1] = (intervals[-1][0], float(cuts[j + 1]))
        else:
            intervals.append((float(cuts[j]), float(cuts[j + 1])))
    return BoundaryReport(boundaries, intervals, param, float(lo), float(hi), int(evaluations))


# ----------------------------------------------------------------------------------------
# Implicit differentiation of a boundary's location.
# ----------------------------------------------------------------------------------------


@compiled("model", "n", "m", "kind")
def margin_at(model: str, n: int, m: int, kind: str, point: Point) -> Array:
    """Return the test function of boundary type ``kind`` at ``point`` (smooth in every parameter)."""
    return point_margins(model, n, m, point)[1][margin_index(kind)]


def boundary_gradient(model: str, n: int, m: int, boundary: Boundary, point: Point, wrt=("theta", "e")) -> dict:
    """Return ``d value / d p`` for each ``p`` in ``wrt`` (names of ``theta, e, amplitude``), implicitly.

    On the boundary ``F(value, p) = 0`` with ``F`` the margin of its type, so
    ``d value / d p = -(dF/dp) / (dF/d value)``; both partial derivatives come from one forward
    pass (the compiled kernel :func:`differentiate_points`, on a frame whose two axes are the path's
    parameter and ``p``). ``point`` holds the other parameters (its entry for the path's parameter
    is replaced by ``boundary.value``). Existence limits need a closed-form limit
    (:func:`existence_margin`), else the result is NaN.
    """
    p = point.at(boundary.param, as_array(boundary.value))
    k = margin_index(boundary.type)
    origin = np.array([float(p.theta), float(p.e), float(p.amplitude)])
    out = {}
    for name in wrt:
        if name not in PARAMETERS or name == boundary.param:
            raise ValueError(f"wrt: {name!r} is not one of the other parameters {PARAMETERS}")
        frame = Frame(jnp.asarray(origin), jnp.asarray(np.stack([_unit(boundary.param), _unit(name)])),
                      as_array(p.omega), as_array(p.g))
        _, _, dmg, _, _ = differentiate(model, n, m, frame, np.zeros((1, 2)))
        out[name] = float(-dmg[0, k, 1] / dmg[0, k, 0])
    return out


@compiled("model", "n", "m", "kind", "param", "tol", "max_iter")
def locate(model: str, n: int, m: int, kind, param: str, guess, point: Point, *, tol: float = 1e-14,
           max_iter: int = 30) -> Array:
    """Return the zero of the margin ``kind`` along ``param`` nearest ``guess``, differentiable in ``point``.

    ``kind`` is a boundary type or its index in :data:`MARGINS` (may be traced, e.g. under
    ``vmap``). Newton from ``guess`` (derivatives by ``jax.jvp``) inside ``jax.lax.custom_root``:
    derivatives of the result with respect to the other parameters of ``point`` are the implicit
    ones, ``-(dF/dp) / (dF/dvalue)``, not derivatives of the iterations. NaN where Newton fails
    (for example where the orbit stops existing before the margin vanishes).
    """
    k = margin_index(kind) if isinstance(kind, str) else kind

    def F(v):
        return point_margins(model, n, m, point.at(param, v))[1][k]

    def solve(f, x0):
        def body(c):
            x, _, i = c
            fx, dfx = jax.jvp(f, (x,), (jnp.ones_like(x),))
            x_new = x - fx / dfx
            return x_new, jnp.abs(x_new - x), i + 1

        def cond(c):
            return (c[1] > tol * jnp.abs(c[0])) & (c[2] < max_iter) & ~jnp.isnan(c[1])

        x, step, _ = jax.lax.while_loop(cond, body, (x0, jnp.asarray(jnp.inf, x0.dtype), 0))
        # Converged: the last Newton step was below 1e-9 of the root (tol where it is reachable).
        return x, jnp.where(step <= 1e-9 * jnp.abs(x), 1.0, 0.0)  # a float: aux gets a (zero) tangent

    def tangent_solve(g, y):
        return y / g(jnp.ones_like(y))

    x, ok = jax.lax.custom_root(F, as_array(guess), solve, tangent_solve, has_aux=True)
    return jnp.where((ok > 0) & jnp.isfinite(x), x, jnp.nan)


def report_to_dict(report: BoundaryReport) -> dict:
    """Return a JSON-ready dict of a :class:`BoundaryReport` in the package's units."""
    return {
        "param": report.param,
        "range": [report.lo, report.hi],
        "intervals": [list(i) for i in report.intervals],
        "boundaries": [
            {"value": b.value, "type": b.type, "stability_below": b.stability_below,
             "stability_above": b.stability_above,
             "margin": b.margin if np.isfinite(b.margin) else None,
             "multipliers": [[z.real, z.imag] for z in b.multipliers]}
            for b in report.boundaries
        ],
    }


__all__ = [
    "BOUNDARY_TYPES",
    "margin_index",
    "Boundary",
    "BoundaryReport",
    "Point",
    "boundary_gradient",
    "companion",
    "critical_pair",
    "existence_margin",
    "find_boundaries",
    "flip_margin",
    "fold_margin",
    "locate",
    "make_point",
    "neimark_sacker_margin",
    "point_margins",
    "schur_cohn_inner",
    "second_compound",
    "stability_margins",
]
