"""Orbits followed as branches: pseudo-arclength continuation, special points, branch switching.

Shaped like BifurcationKit / MatContM (see STYLE.md): a *problem* (:class:`BranchProblem`: the map,
the starting point, the period, which coordinates are angles, the admissibility of a step), the
*options* (:class:`ContinuationPar`: step sizes, tolerances, which special points end a branch) and
the *result* (:class:`Branch`: its points and its list of :class:`SpecialPoint`, each typed with its
location, multipliers and normal-form coefficient). Branch switching (:func:`switch_flip`,
:func:`switch_branch_point`) takes a branch and the index of one of its special points and gives a
new branch.

The map is ``f(x, p) -> x'`` on a state ``x`` of shape ``(d,)`` and a scalar parameter ``p``; an orbit
of period ``k`` is a fixed point of the ``k``-fold composition ``F = f^k``. Internally the map takes
a third argument, ``anchor``: the point whose drive the step uses. For a plain map it is ignored;
for the wedge in the paper's parametrisation (the drive offsets (64) follow the orbit, so that
``mu = 0`` at its impacts) the offsets are set from the anchor. The residual is
``F(x, p; anchor = x) - x`` (angles wrapped), and the multipliers are those of ``y -> F(y, p; x)``
at ``y = x``: the map at a fixed drive, which is what the ball experiences.

Continuation (the PALC of Keller, as in AUTO): Euler predictor along the unit tangent ``t`` of the
branch in ``(x, p)``, Newton corrector on ``[R(u), t . (u - u_i) - h] = 0`` with the exact Jacobian
(``jax.jacfwd``), step grown after easy corrections and halved after failed ones or sharp turns.

Test functions between consecutive points (a sign change marks a special point, located by an
Illinois secant on the arclength to 1e-12 in ``p``):

* ``fold``: ``dp/ds`` (the branch turns; a multiplier +1);
* ``branch-point``: ``det [R_u; t^T]`` (a multiplier +1 on a branch that does not turn);
* ``flip``: ``det(F_x + I)`` (a real multiplier -1);
* ``neimark-sacker``: ``prod_{i<j} (lambda_i lambda_j - 1)`` (kept only where the pair is complex);
* ``existence``: a step is not admissible (its :class:`~wedgejax.reasons.Reason` is not OK):
  located by bisection on the admissibility of the corrected point; the branch ends there.

Criticality from the first normal-form coefficients (Kuznetsov, *Elements of Applied Bifurcation
Theory*, 3rd ed., Sections 5.4 and 8.7), with ``A = F_x``, ``B``, ``C`` its second and third
derivatives (``jax.jacfwd`` thrice), ``A q = lambda q``, ``A^T p = conj(lambda) p``, ``<p, q> = 1``:

* flip (``lambda = -1``): ``c = <p, C(q,q,q)>/6 - <p, B(q, (A - I)^{-1} B(q,q))>/2``; normal form
  ``eta -> -eta + c eta^3``: ``c > 0`` supercritical (a stable period-doubled orbit is born where the
  fixed point loses stability);
* Neimark-Sacker (``lambda = e^{i theta}``): ``d = Re(e^{-i theta} [<p, C(q,q,qb)>
  + 2 <p, B(q, (I - A)^{-1} B(q,qb))> + <p, B(qb, (e^{2 i theta} I - A)^{-1} B(q,q))>]) / 2``:
  ``d < 0`` supercritical (a stable invariant circle, radius ~ sqrt(distance));
* fold: ``a = <p, B(q,q)>/2``.

Adapters: :func:`map_problem` (a user's ``f(x, p)``), :func:`orbit_problem` (a wedgejax orbit of
:mod:`wedgejax.orbits` and the name of the parameter that varies), :func:`ball_problem` (Holmes'
ball). The driver is Python (continuation is sequential); every step is one compiled call, and one
compilation serves every period (the composition is a loop with a traced trip count).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .newton import wrap_angle
from .reasons import Reason

TYPES = ("fold", "branch-point", "flip", "neimark-sacker", "existence")
STRONG_RESONANCE_TOLERANCE = 1e-3  # rad: an NS angle this close to 2 pi / q (q <= 4) is flagged
FEIGENBAUM_DELTA = 4.669201609102990


# ----------------------------------------------------------------------------------------
# Problem, options, result
# ----------------------------------------------------------------------------------------


class BranchProblem(NamedTuple):
    """A continuation problem: ``step(x, p, anchor) -> x'`` and a starting point.

    ``x0``: starting state, shape ``(d,)`` (need not be exactly on the branch: it is corrected at
    ``p0``); ``period``: the number of applications of ``step`` per orbit; ``wrap``: indices of
    angle coordinates (their residual is wrapped into ``(-pi, pi]``); ``reason``: optional
    ``reason(x, p, anchor) -> int32`` code of one step (``Reason.OK`` where admissible);
    ``parameter``: the varying parameter's name; ``unit``: its unit; ``base``: the number of
    impacts (or iterations of the user's map) in one ``step``; ``meta``: free-form description.
    """

    step: Callable
    x0: np.ndarray
    p0: float
    period: int = 1
    wrap: tuple = ()
    reason: Callable | None = None
    parameter: str = "p"
    unit: str = ""
    base: int = 1
    meta: Any = None


class ContinuationPar(NamedTuple):
    """Options of :func:`continuation` (BifurcationKit's ``ContinuationPar``).

    Step sizes are arclengths in ``(x, p)``. ``p_min, p_max``: the branch stops on leaving them;
    ``stop_at``: special-point types that end the branch (e.g. ``("flip",)`` to follow a cascade);
    ``detect``: the types looked for.
    """

    ds: float = 1e-2
    ds_min: float = 1e-11
    ds_max: float = 0.1
    p_min: float = -math.inf
    p_max: float = math.inf
    max_steps: int = 400
    newton_tol: float = 1e-11
    newton_max_iter: int = 10
    max_turn: float = 0.3  # rad: a sharper turn of the tangent in one step is refused
    normal_forms: bool = True  # compute flip / NS / fold coefficients (third derivatives: one compile)
    detect: tuple = TYPES
    stop_at: tuple = ()
    location_tol: float = 1e-12


DEFAULTS = ContinuationPar()


class BranchPoints(NamedTuple):
    """The computed points of a branch: ``x`` (N, d), ``p`` (N,), complex ``multipliers`` (N, d),
    ``stable`` (N,), ``tangent`` (N, d + 1)."""

    x: np.ndarray
    p: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    tangent: np.ndarray


class SpecialPoint(NamedTuple):
    """A special point of a branch.

    ``type``: one of :data:`TYPES`; ``index``: its position among the branch's points (a special point
    is stored as a point of the branch); ``x, p``: location;
    ``period``; ``multipliers`` (complex, of the ``period``-fold map); ``eigenvector``: the critical
    one (real for fold, branch point and flip, complex for Neimark-Sacker); ``coefficient``: the
    normal-form coefficient (``a``, ``c`` or ``d`` of the module docstring; None where undefined);
    ``criticality``: ``supercritical``/``subcritical`` (flip, Neimark-Sacker); ``angle``: the NS
    angle [rad]; ``strong_resonance``: ``q <= 4`` where the NS angle is ``2 pi / q``; ``reason``:
    the :class:`~wedgejax.reasons.Reason` beyond an existence point; ``tangent``: the branch's;
    ``meta``: ``"fixed-drive"`` for a branch point found as a multiplier +1 of a branch whose drive
    follows the orbit (it is switched on the problem of :func:`fixed_drive`).
    """

    type: str
    index: int
    x: np.ndarray
    p: float
    period: int
    multipliers: np.ndarray
    eigenvector: np.ndarray | None = None
    coefficient: Any = None
    criticality: str | None = None
    angle: float | None = None
    strong_resonance: int | None = None
    reason: int | None = None
    tangent: np.ndarray | None = None
    meta: Any = None


class Branch(NamedTuple):
    """The result of :func:`continuation`: the problem, its points, its special points, and why it
    stopped (``max_steps``, ``range``, ``existence``, ``stop_at``, ``failed``)."""

    problem: BranchProblem
    points: BranchPoints
    special_points: list
    stop: str

    def specials(self, kind: str) -> list:
        """Return the special points of type ``kind``."""
        return [s for s in self.special_points if s.type == kind]


# ----------------------------------------------------------------------------------------
# Compiled kernels: one set per (step, reason, wrap); the period is a traced integer.
# ----------------------------------------------------------------------------------------


def compose(step: Callable, x, p, anchor, k):
    """Return ``step`` applied ``k`` times to ``x`` (``k`` may be traced: a loop, not unrolled)."""
    return jax.lax.fori_loop(0, k, lambda i, y: step(y, p, anchor), x)


class _Kernels(NamedTuple):
    system: Callable  # (u, k) -> (R, R_u, F_x at a fixed drive, first non-OK reason along the k steps)
    tensors: Callable  # (x, p, k) -> (A, B, C)
    orbit: Callable  # (x, p, k) -> the k points of the orbit, (k, d)


@functools.lru_cache(maxsize=64)
def _kernels(step: Callable, reason: Callable | None, wrap: tuple) -> _Kernels:
    wrap_idx = np.asarray(wrap, dtype=int)

    def residual(u, k):
        x, p = u[:-1], u[-1]
        r = compose(step, x, p, x, k) - x
        if wrap_idx.size:
            r = r.at[wrap_idx].set(wrap_angle(r[wrap_idx]))
        return r

    def system(u, k):
        # One compiled call per point: residual, its Jacobian, the map's Jacobian, admissibility.
        x, p = u[:-1], u[-1]
        return residual(u, k), jax.jacfwd(residual)(u, k), jac(x, p, k), first_reason(x, p, k)

    def fixed_drive(x, p, k):
        return lambda y: compose(step, y, p, x, k)

    def jac(x, p, k):
        return jax.jacfwd(fixed_drive(x, p, k))(x)

    def tensors(x, p, k):
        g = fixed_drive(x, p, k)
        return jax.jacfwd(g)(x), jax.jacfwd(jax.jacfwd(g))(x), jax.jacfwd(jax.jacfwd(jax.jacfwd(g)))(x)

    def first_reason(x, p, k):
        def body(i, carry):
            y, code = carry
            here = jnp.int32(Reason.OK) if reason is None else jnp.asarray(reason(y, p, x), jnp.int32)
            here = jnp.where(jnp.all(jnp.isfinite(y)), here, jnp.int32(Reason.NOT_FINITE))
            return step(y, p, x), jnp.where(code == Reason.OK, here, code)

        y, code = jax.lax.fori_loop(0, k, body, (x, jnp.int32(Reason.OK)))
        return jnp.where((code == Reason.OK) & ~jnp.all(jnp.isfinite(y)), jnp.int32(Reason.NOT_FINITE), code)

    def orbit(x, p, k):
        def body(y, _):
            return step(y, p, x), y

        return jax.lax.scan(body, x, None, length=k)[1]

    # The orbit's length is static (it sets an output shape); the rest take k traced.
    return _Kernels(jax.jit(system), jax.jit(tensors), jax.jit(orbit, static_argnums=2))


def _k(problem: BranchProblem) -> _Kernels:
    return _kernels(problem.step, problem.reason, tuple(int(i) for i in problem.wrap))


def orbit_points(problem: BranchProblem, x, p) -> np.ndarray:
    """Return the ``period`` points ``(period, d)`` of the orbit through ``x`` at ``p`` (one per step)."""
    return np.asarray(_k(problem).orbit(jnp.asarray(x, float), float(p), int(problem.period)))


def multipliers_at(problem: BranchProblem, x, p) -> np.ndarray:
    """Return the multipliers (complex, ``(d,)``) of the ``period``-fold map at ``(x, p)``: eigenvalues
    of its ``jax.jacfwd`` Jacobian at a fixed drive."""
    return np.linalg.eigvals(_jx(problem, np.concatenate([np.asarray(x, float), [float(p)]])))


def _eval(problem: BranchProblem, u: np.ndarray) -> tuple:
    """Return ``(R, R_u, F_x, reason)`` at ``u = (x, p)`` as NumPy values (one compiled call)."""
    r, ru, jx, code = _k(problem).system(jnp.asarray(u, float), int(problem.period))
    return np.asarray(r), np.asarray(ru), np.asarray(jx), int(code)


def _jx(problem, u):
    return _eval(problem, u)[2]


# ----------------------------------------------------------------------------------------
# Newton corrector and tangents
# ----------------------------------------------------------------------------------------


class _Corrected(NamedTuple):
    u: np.ndarray
    ok: bool
    iterations: int
    jac: np.ndarray | None  # R_u at u
    jx: np.ndarray | None = None  # F_x at u (fixed drive)
    code: int = int(Reason.NOT_CONVERGED)


def _admissible(problem: BranchProblem, u: np.ndarray) -> int:
    return _eval(problem, u)[3]


def _correct(problem: BranchProblem, u_pred: np.ndarray, normal: np.ndarray, offset: float,
             opts: ContinuationPar, anchor: np.ndarray) -> _Corrected:
    """Newton on ``[R(u), normal . (u - anchor) - offset] = 0`` from ``u_pred``."""
    u = np.array(u_pred, dtype=float)
    step = np.inf
    for it in range(opts.newton_max_iter + 1):
        r, ru, jx, code = _eval(problem, u)
        g = np.concatenate([r, [normal @ (u - anchor) - offset]])
        if not np.all(np.isfinite(g)) or not np.all(np.isfinite(ru)):
            return _Corrected(u, False, it, None)
        scale = 1.0 + np.max(np.abs(u))
        # Converged: a small residual after a small step (quadratic convergence: the next is tiny).
        small = np.max(np.abs(g)) <= opts.newton_tol * scale
        if small and (step <= 1e-5 * scale or np.max(np.abs(g)) <= 1e-3 * opts.newton_tol * scale):
            return _Corrected(u, True, it, ru, jx, code)
        if it == opts.newton_max_iter:
            break
        try:
            du = np.linalg.solve(np.vstack([ru, normal[None]]), g)
        except np.linalg.LinAlgError:
            return _Corrected(u, False, it, None)
        u = u - du
        step = np.max(np.abs(du))
    return _Corrected(u, False, opts.newton_max_iter, None)


def _tangent(ru: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Return the unit tangent: the null vector of ``R_u`` oriented along ``previous``."""
    z = np.linalg.solve(np.vstack([ru, previous[None]]), np.concatenate([np.zeros(ru.shape[0]), [1.0]]))
    return z / np.linalg.norm(z)


# ----------------------------------------------------------------------------------------
# Test functions
# ----------------------------------------------------------------------------------------


def _pair_product(lam: np.ndarray) -> float:
    d = lam.size
    out = 1.0 + 0.0j
    for i in range(d):
        for j in range(i + 1, d):
            out *= lam[i] * lam[j] - 1.0
    return float(np.real(out))


def _tests(problem: BranchProblem, u: np.ndarray, t: np.ndarray, ru: np.ndarray, jx: np.ndarray,
           lam: np.ndarray) -> dict:
    d = lam.size
    eye = np.eye(d)
    return {
        "fold": float(t[-1]),
        "branch-point": float(np.linalg.det(np.vstack([ru, t[None]]))),
        # A multiplier +1 of the map at a fixed drive. On a plain map it is a fold or a branch point
        # of the residual above; where the drive follows the orbit (tied offsets) it is neither.
        "unit": float(np.linalg.det(jx - eye)),
        "flip": float(np.linalg.det(jx + eye)),
        "neimark-sacker": _pair_product(lam) if d >= 2 else 1.0,
    }


class _Node(NamedTuple):
    u: np.ndarray
    t: np.ndarray
    lam: np.ndarray
    tests: dict


def _node(problem: BranchProblem, c: _Corrected, previous_t: np.ndarray) -> _Node:
    t = _tangent(c.jac, previous_t)
    jx = c.jx  # the map's Jacobian at a fixed drive (not the residual's)
    lam = np.linalg.eigvals(jx)
    return _Node(c.u, t, lam, _tests(problem, c.u, t, c.jac, jx, lam))


# ----------------------------------------------------------------------------------------
# Normal forms
# ----------------------------------------------------------------------------------------


def _eig_pair(a: np.ndarray, target: complex):
    """Return ``(lambda, q, p)``: the eigenvalue of ``a`` nearest ``target`` with right and left
    eigenvectors, ``A q = lambda q``, ``A^T p = conj(lambda) p``, ``conj(p) . q = 1``."""
    lam, vr = np.linalg.eig(a)
    i = int(np.argmin(np.abs(lam - target)))
    q = vr[:, i]
    lam_l, vl = np.linalg.eig(a.T)
    j = int(np.argmin(np.abs(lam_l - np.conj(lam[i]))))
    p = vl[:, j]
    p = p / np.conj(np.vdot(p, q))  # vdot conjugates its first argument: <p, q> = 1
    if np.imag(target) == 0.0 and abs(np.imag(lam[i])) < 1e-9:
        q = np.real(q) / np.linalg.norm(np.real(q))
        p = np.real(p)
        p = p / (p @ q)
    return lam[i], q, p


def normal_form(problem: BranchProblem, x, p, kind: str):
    """Return ``(coefficient, criticality, eigenvector)`` of a fold, flip or Neimark-Sacker point.

    Formulas in the module docstring (Kuznetsov Sections 5.4, 8.7); derivatives of the
    ``period``-fold map at a fixed drive by ``jax.jacfwd``.
    """
    a, b, c = (np.asarray(m) for m in _k(problem).tensors(jnp.asarray(x, float), float(p), int(problem.period)))
    d = a.shape[0]
    eye = np.eye(d)

    def bb(u, v):
        return np.einsum("ijk,j,k->i", b, u, v)

    def cc(u, v, w):
        return np.einsum("ijkl,j,k,l->i", c, u, v, w)

    if kind == "fold":
        _, q, pl = _eig_pair(a, 1.0)
        return float(np.real(0.5 * pl @ bb(q, q))), None, q
    if kind == "flip":
        _, q, pl = _eig_pair(a, -1.0)
        coef = pl @ cc(q, q, q) / 6.0 - 0.5 * pl @ bb(q, np.linalg.solve(a - eye, bb(q, q)))
        coef = float(np.real(coef))
        return coef, "supercritical" if coef > 0 else "subcritical", q
    if kind == "neimark-sacker":
        lam = np.linalg.eigvals(a)
        cand = lam[np.imag(lam) > 0]
        target = cand[np.argmin(np.abs(np.abs(cand) - 1.0))] if cand.size else lam[0]
        lam0, q, pl = _eig_pair(a, target)
        theta = np.angle(lam0)
        qb = np.conj(q)
        inner = (cc(q, q, qb) + 2.0 * bb(q, np.linalg.solve(eye - a, bb(q, qb)))
                 + bb(qb, np.linalg.solve(np.exp(2j * theta) * eye - a, bb(q, q))))
        coef = float(0.5 * np.real(np.exp(-1j * theta) * np.vdot(pl, inner)))
        return coef, "supercritical" if coef < 0 else "subcritical", q
    raise ValueError(f"no normal form for {kind!r}")


# ----------------------------------------------------------------------------------------
# Location of special points
# ----------------------------------------------------------------------------------------


def _locate(problem: BranchProblem, a: _Node, b: _Node, h: float, kind: str, opts: ContinuationPar) -> _Node:
    """Return the node where test ``kind`` vanishes between nodes ``a`` and ``b`` (arclength ``h`` apart).

    Illinois secant on the arclength ``sigma`` of the predictor from ``a``; each trial point is
    corrected onto the branch with the constraint ``t_a . (u - u_a) = sigma``.
    """
    lo, hi = 0.0, h
    f_lo, f_hi = a.tests[kind], b.tests[kind]
    best = b
    side = 0
    for _ in range(80):
        sigma = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not (lo < sigma < hi) or not np.isfinite(sigma):
            sigma = 0.5 * (lo + hi)
        node = None
        for nudge in (0.0, 1e-9, -1e-9):  # exactly on a singular point (a linear test): step aside
            s_try = sigma + nudge * (hi - lo)
            c = _correct(problem, a.u + s_try * a.t, a.t, s_try, opts, a.u)
            if c.ok:
                try:
                    node = _node(problem, c, a.t)
                    sigma = s_try
                    break
                except np.linalg.LinAlgError:
                    pass
        if node is None:
            break
        f = node.tests[kind]
        best = node
        if f == 0.0:
            break
        if np.sign(f) == np.sign(f_lo):
            lo, f_lo = sigma, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, f_hi = sigma, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        # The bracket's extent in p (through the branch's slope), or in arclength.
        if (hi - lo) * max(abs(a.t[-1]), abs(node.t[-1]), 1e-3) < opts.location_tol * (1.0 + abs(node.u[-1])) \
                or hi - lo < 1e-14 * (1.0 + np.max(np.abs(a.u))):
            break
    return best


def _special(problem: BranchProblem, node: _Node, kind: str, index: int, normal_forms: bool = True):
    x, p = node.u[:-1], float(node.u[-1])
    lam = node.lam
    sp = dict(type=kind, index=index, x=x, p=p, period=int(problem.period), multipliers=lam, tangent=node.t)
    if kind == "neimark-sacker":
        complex_ = np.abs(np.imag(lam)) > 1e-9
        if not complex_.any():
            return None  # a neutral saddle: a real pair with product 1, no bifurcation
        i = int(np.argmin(np.where(complex_, np.abs(np.abs(lam) - 1.0), np.inf)))
        angle = float(abs(np.angle(lam[i])))
        coef, crit, q = normal_form(problem, x, p, kind) if normal_forms else (None, None, None)
        strong = [q_ for q_ in (1, 2, 3, 4) if abs(angle - 2.0 * np.pi / q_) < STRONG_RESONANCE_TOLERANCE]
        sp.update(coefficient=coef, criticality=crit, eigenvector=q, angle=angle,
                  strong_resonance=strong[0] if strong else None)
    elif kind in ("flip", "fold"):
        if normal_forms:
            coef, crit, q = normal_form(problem, x, p, kind)
        else:
            coef, crit, q = None, None, _eig_pair(node_jx(node, problem), -1.0 if kind == "flip" else 1.0)[1]
        sp.update(coefficient=coef, criticality=crit, eigenvector=q)
    elif kind == "branch-point":
        _, q, _ = _eig_pair(_jx(problem, node.u), 1.0)
        sp.update(eigenvector=np.real(q))
    return SpecialPoint(**sp)


def node_jx(node: _Node, problem: BranchProblem) -> np.ndarray:
    """Return the fixed-drive Jacobian of the ``period``-fold map at a node."""
    return _jx(problem, node.u)


def _locate_existence(problem: BranchProblem, a: _Node, h: float, opts: ContinuationPar, index: int):
    """Bisect the arclength from node ``a`` between an admissible corrected point and a failed one."""
    lo, hi = 0.0, h
    best = a
    code = _admissible(problem, a.u + h * a.t)
    for _ in range(70):
        mid = 0.5 * (lo + hi)
        c = _correct(problem, a.u + mid * a.t, a.t, mid, opts, a.u)
        good = c.ok and c.code == Reason.OK
        if good:
            lo, best = mid, _node(problem, c, a.t)
        else:
            hi = mid
            here = _admissible(problem, c.u if np.all(np.isfinite(c.u)) else a.u + mid * a.t)
            if here != Reason.OK:
                code = here
        if (hi - lo) * max(abs(best.t[-1]), 1e-3) < opts.location_tol * (1.0 + abs(best.u[-1])):
            break
    if code == Reason.OK:
        code = int(Reason.NOT_CONVERGED)
    sp = SpecialPoint("existence", index, best.u[:-1], float(best.u[-1]), int(problem.period), best.lam,
                      reason=int(code), tangent=best.t)
    return best, sp


# ----------------------------------------------------------------------------------------
# The driver
# ----------------------------------------------------------------------------------------


def _initial(problem: BranchProblem, opts: ContinuationPar, u0: np.ndarray, t0: np.ndarray | None,
             direction: int) -> _Node | None:
    d = u0.size - 1
    ep = np.zeros(d + 1)
    ep[-1] = 1.0
    if t0 is None:
        c = _correct(problem, u0, ep, u0[-1], opts, np.zeros(d + 1))
        if not c.ok or c.code != Reason.OK:
            return None
        return _node(problem, c, direction * ep)
    c = _correct(problem, u0, t0, 0.0, opts, u0)
    if not c.ok:
        return None
    return _node(problem, c, t0)


def continuation(problem: BranchProblem, opts: ContinuationPar | None = None, *, direction: int = 1,
                 start: tuple | None = None) -> Branch:
    """Follow the branch of period-``problem.period`` orbits from ``(x0, p0)``.

    ``direction``: +1 follows increasing ``p`` at the start, -1 decreasing. ``start``: optional
    ``(u, t)``, a point near the branch in ``(x, p)`` (corrected on the hyperplane through it normal
    to ``t``) and the tangent to leave along (branch switching). Returns a :class:`Branch`; nothing
    raises on a failed step (the branch stops, ``stop`` says why).
    """
    opts = DEFAULTS if opts is None else opts
    if start is None:
        u0 = np.concatenate([np.asarray(problem.x0, float).ravel(), [float(problem.p0)]])
        node = _initial(problem, opts, u0, None, direction)
    else:
        node = _initial(problem, opts, np.asarray(start[0], float), np.asarray(start[1], float), direction)
    d = np.size(problem.x0)
    empty = BranchPoints(np.zeros((0, d)), np.zeros(0), np.zeros((0, d), complex), np.zeros(0, bool),
                         np.zeros((0, d + 1)))
    if node is None:
        return Branch(problem, empty, [], "failed")
    nodes, specials = [node], []
    h = opts.ds
    stop = "max_steps"
    kinds = [k for k in ("fold", "branch-point", "flip", "neimark-sacker") if k in opts.detect]
    while len(nodes) < opts.max_steps:
        a = nodes[-1]
        c = _correct(problem, a.u + h * a.t, a.t, h, opts, a.u)
        good = c.ok and c.code == Reason.OK
        if good:
            b = _node(problem, c, a.t)
            if a.t @ b.t < math.cos(opts.max_turn) and h > opts.ds_min:
                h = max(h / 2.0, opts.ds_min)
                continue
        else:
            code = _admissible(problem, a.u + h * a.t)
            if "existence" in opts.detect and code != Reason.OK and code != Reason.NOT_CONVERGED:
                best, sp = _locate_existence(problem, a, h, opts, len(nodes) - 1)
                if best is not a:
                    nodes.append(best)
                specials.append(sp._replace(index=len(nodes) - 1))
                stop = "existence"
                break
            if h <= opts.ds_min:
                stop = "failed"
                break
            h = max(h / 2.0, opts.ds_min)
            continue

        def crossed(kind, a=a, b=b):
            fa, fb = a.tests[kind], b.tests[kind]
            return bool(np.isfinite(fa) and np.isfinite(fb) and np.sign(fa) * np.sign(fb) < 0)

        found = []
        for kind in kinds:
            test = kind
            if kind == "branch-point" and not crossed(kind) and crossed("unit") and not crossed("fold"):
                test = "unit"  # tied drive: a multiplier +1 where the branch goes straight on
            if crossed(test):
                where = _locate(problem, a, b, h, test, opts)
                sp = _special(problem, where, kind, 0, opts.normal_forms)
                if sp is not None:
                    found.append((where, sp._replace(meta="fixed-drive" if test == "unit" else None)))
        # The special points become points of the branch, in the order met.
        found.sort(key=lambda f: float(a.t @ (f[0].u - a.u)))
        for where, sp in found:
            nodes.append(where)
            specials.append(sp._replace(index=len(nodes) - 1))
        found = [sp for _, sp in found]
        nodes.append(b)
        if any(s.type in opts.stop_at for s in found):
            stop = "stop_at"
            break
        if not (opts.p_min <= b.u[-1] <= opts.p_max):
            stop = "range"
            break
        if c.iterations <= 3:
            h = min(1.5 * h, opts.ds_max)
        elif c.iterations >= 6:
            h = max(h / 1.5, opts.ds_min)
    u = np.array([n.u for n in nodes])
    lam = np.array([n.lam for n in nodes])
    pts = BranchPoints(u[:, :-1], u[:, -1], lam, np.max(np.abs(lam), axis=1) < 1.0, np.array([n.t for n in nodes]))
    return Branch(problem, pts, specials, stop)


# ----------------------------------------------------------------------------------------
# Branch switching
# ----------------------------------------------------------------------------------------


def switch_flip(branch: Branch, index: int, opts: ContinuationPar | None = None, *, eps: float = 1e-3,
                sign: int = 1) -> Branch:
    """Return the period-doubled branch born at the flip ``branch.special_points[index]``.

    For the ``2k``-fold map the flip is a pitchfork whose new branch leaves ``(x*, p*)`` along
    ``(v, 0)``, ``v`` the eigenvector of -1: the first point is Newton's on the ``2k`` residual with
    ``v . (x - x*) = eps`` (seeded at ``x* + sign eps v``), which lands on the side where the
    period-doubled orbit exists (past the flip if supercritical); then it is continued.
    """
    opts = DEFAULTS if opts is None else opts
    sp = branch.special_points[index]
    if sp.type != "flip":
        raise ValueError(f"special point {index} is a {sp.type}, not a flip")
    v = np.real(np.asarray(sp.eigenvector, complex))
    v = sign * v / np.linalg.norm(v)
    problem = branch.problem._replace(period=2 * sp.period, x0=sp.x + eps * v, p0=sp.p)
    t0 = np.concatenate([v, [0.0]])
    u_star = np.concatenate([sp.x, [sp.p]])
    return continuation(problem, opts, start=(u_star + eps * t0, t0))


def switch_branch_point(branch: Branch, index: int, opts: ContinuationPar | None = None, *,
                        eps: float = 1e-4) -> Branch:
    """Return the branch crossing ``branch`` at its branch point ``special_points[index]``, both sides.

    At a branch point ``R_u`` (``d x (d + 1)``) has a two-dimensional null space spanned by the two
    branches' tangents; the crossing tangent is the null vector orthogonal to the old branch's.
    The crossing branch is continued from ``u* +/- eps t_cross`` and the two halves are joined
    (ordered through the branch point). A branch point met on a tied branch (the drive follows the
    candidate) switches onto the problem of :func:`fixed_drive`, where it is a branch point of the
    residual.
    """
    opts = DEFAULTS if opts is None else opts
    sp = branch.special_points[index]
    if sp.type != "branch-point":
        raise ValueError(f"special point {index} is a {sp.type}, not a branch point")
    problem = branch.problem._replace(x0=sp.x, p0=sp.p)
    if sp.meta == "fixed-drive":
        problem = fixed_drive(problem, sp.x, sp.p)
    u_star = np.concatenate([sp.x, [sp.p]])
    _, ru, _, _ = _eval(problem, u_star)
    _, _, vt = np.linalg.svd(ru)
    null = vt[-2:].T  # (d + 1, 2)
    # The crossing tangent: the null vector least aligned with the old branch's tangent (exactly
    # orthogonal to it where the old branch is a branch of the same residual).
    t_old = sp.tangent / np.linalg.norm(sp.tangent)
    coeff = null.T @ t_old
    t_cross = null @ (np.array([-coeff[1], coeff[0]]) if np.linalg.norm(coeff) > 1e-12 else np.array([1.0, 0.0]))
    t_cross /= np.linalg.norm(t_cross)
    halves = []
    for s in (-1.0, 1.0):
        t0 = s * t_cross
        halves.append(continuation(problem, opts, start=(u_star + eps * t0, t0)))
    return join(halves[0], halves[1])


def fixed_drive(problem: BranchProblem, x, p) -> BranchProblem:
    """Return ``problem`` with a drive that no longer follows the candidate orbit.

    With a ``family`` (see :func:`orbit_problem`) the drive follows the family's orbit at each ``p``
    (the paper's drive at that amplitude); without, it is frozen at the one of the orbit through
    ``(x, p)``. A plain map is returned unchanged.
    """
    step = problem.step
    if not isinstance(step, _OrbitStep) or not step.tie_offsets:
        return problem
    if step.family is not None:
        new = step._replace(tie_offsets=False)
    else:
        params = _with_parameter(step.params, step.name, float(p))
        frozen = _tied(params, step.state(jnp.asarray(x, float)))
        frozen = jax.tree_util.tree_map(lambda a: np.asarray(a, float), frozen)
        new = step._replace(params=frozen, tie_offsets=False)
    return problem._replace(step=new, reason=_Reason(new), x0=np.asarray(x, float), p0=float(p),
                            meta={**(problem.meta or {}), "params": new.params, "tie_offsets": False})


def join(back: Branch, ahead: Branch) -> Branch:
    """Return one branch: ``back`` reversed, then ``ahead`` (two halves leaving a point in opposite senses)."""
    nb = back.points.p.size
    pts = BranchPoints(*(np.concatenate([a[::-1], b]) for a, b in zip(back.points, ahead.points)))
    pts = pts._replace(tangent=np.concatenate([-back.points.tangent[::-1], ahead.points.tangent]))
    specials = [s._replace(index=nb - 1 - s.index) for s in back.special_points]
    specials = specials[::-1] + [s._replace(index=s.index + nb) for s in ahead.special_points]
    return Branch(back.problem, pts, specials, f"{back.stop}|{ahead.stop}")


# ----------------------------------------------------------------------------------------
# Adapters
# ----------------------------------------------------------------------------------------


def map_problem(f: Callable, x0, p0: float, *, period: int = 1, wrap=(), reason: Callable | None = None,
                parameter: str = "p", unit: str = "") -> BranchProblem:
    """Return the problem of a user's map ``f(x, p) -> x'`` (``x`` shape ``(d,)``, ``p`` a scalar).

    ``reason``: optional ``reason(x, p) -> int32`` admissibility code of one application of ``f``.
    """
    step = _UserStep(f)
    rs = None if reason is None else _UserStep(reason)
    return BranchProblem(step, np.asarray(x0, float).ravel(), float(p0), int(period), tuple(wrap), rs, parameter,
                         unit)


class _UserStep:
    """``f(x, p)`` seen as ``step(x, p, anchor)``; hashable by ``f`` so the kernels are cached per map."""

    def __init__(self, f):
        self.f = f

    def __call__(self, x, p, anchor):
        return self.f(x, p)

    def __hash__(self):
        return hash(self.f)

    def __eq__(self, other):
        return isinstance(other, _UserStep) and other.f is self.f


def _with_parameter(params, name: str, value):
    """Return ``params`` with the field ``name`` (or its edge law's field) set to ``value``."""
    if name in getattr(params, "_fields", ()):
        return params._replace(**{name: value})
    law = getattr(params, "law", None)
    if law is not None and name in getattr(law, "_fields", ()):
        return params._replace(law=law._replace(**{name: value}))
    raise ValueError(f"{type(params).__name__} has no parameter {name!r}")


def _state_of(params, x):
    """Return the model's state whose coordinate vector is ``x`` (the protocol's ``state_from_vector``)."""
    return params.state_from_vector(x)


def _tied(params, state):
    """Return the drive that follows ``state`` (:meth:`~wedgejax.protocol.Model.tied`: the paper's offsets (64))."""
    return params.tied(state)


class _OrbitStep(NamedTuple):
    """One base period of a wedgejax model as ``step(x, p, anchor)`` (hashable: cached kernels)."""

    params: Any
    name: str
    tail: tuple  # inactive coordinates, held
    impacts: int
    tie_offsets: bool
    family: Callable | None = None  # p -> Orbit: the drive follows this orbit's (e.g. the paper's at p)

    def state(self, x):
        return _state_of(self.params, jnp.concatenate([x, jnp.asarray(self.tail, x.dtype)]))

    def params_at(self, p, anchor):
        if self.family is not None and not self.tie_offsets:
            return _with_parameter(self.family(p).params, self.name, p)
        params = _with_parameter(self.params, self.name, p)
        return _tied(params, self.state(anchor)) if self.tie_offsets else params

    def __call__(self, x, p, anchor):
        from .models import iterate

        nxt, _ = iterate(self.state(x), self.params_at(p, anchor), self.impacts)
        return nxt.vector()[: x.shape[0]]

    def reason(self, x, p, anchor):
        from .models import step_with_reason

        state, params = self.state(x), self.params_at(p, anchor)
        code = jnp.int32(Reason.OK)
        for j in range(self.impacts):
            state, _, r = step_with_reason(state, params, j % 2)
            code = jnp.where(code == Reason.OK, r, code)
        return code

    def __hash__(self):
        return hash((id(self.params), self.name, self.tail, self.impacts, self.tie_offsets, self.family))

    def __eq__(self, other):
        return isinstance(other, _OrbitStep) and other.params is self.params and tuple(other)[1:] == tuple(self)[1:]


class _Reason(NamedTuple):
    step: _OrbitStep

    def __call__(self, x, p, anchor):
        return self.step.reason(x, p, anchor)


def orbit_problem(orbit, parameter: str = "amplitude", *, tie_offsets: bool = True, family: Callable | None = None,
                  unit: str = "") -> BranchProblem:
    """Return the problem of a wedgejax orbit (:mod:`wedgejax.orbits`) continued in ``parameter``.

    The map is ``wedgejax.models.iterate`` over the orbit's ``period`` impacts on the active
    coordinates (:func:`wedgejax.orbits.active_coordinates`: ``(V_r, V_n, R, phase)`` for driven
    wedges, ``(v, phase)`` for the ball), the rest of the state held. ``tie_offsets``: the drive
    follows the orbit (the paper's parametrisation: the rotational offsets (64) put ``mu = 0`` at
    its impacts), or, False, is held at the orbit's (an orbit is then a fixed point of the k-impact
    map at a given drive). ``family``: ``p -> Orbit``, the closed form of the orbit's family (e.g.
    ``lambda A: rotational_orbit(1, 1, theta, e, A)``); with ``tie_offsets=False`` the drive is then
    that orbit's at each ``p`` (the drive of the paper's orbit at that amplitude, whatever the
    candidate), and it is what a branch point met on a tied branch switches onto. The
    admissibility of each impact is :func:`wedgejax.models.step_with_reason`.
    """
    from .orbits import active_coordinates

    params = jax.tree_util.tree_map(lambda a: np.asarray(a, float), orbit.params)
    full = np.asarray(orbit.state.vector(), float)
    d = min(int(active_coordinates(params)), full.size)
    step = _OrbitStep(params, parameter, tuple(float(v) for v in full[d:]), int(orbit.period), bool(tie_offsets),
                      family)
    p0 = float(np.asarray(_field(params, parameter)))
    angles = getattr(type(params), "angle_coordinates", None)
    if angles is None:  # before the model protocol: the phase is the last active coordinate
        angles = (d - 1,) if d in (2, 4) else ()
    wrap = tuple(i for i in angles if i < d)
    meta = {"params": params, "impacts": int(orbit.period)}
    return BranchProblem(step, full[:d], p0, 1, wrap, _Reason(step), parameter, unit, int(orbit.period), meta)


def _field(params, name):
    if name in getattr(params, "_fields", ()):
        return getattr(params, name)
    return getattr(params.law, name)


def ball_problem(e: float, gamma: float, *, n: int = 1, omega: float = 2.0 * np.pi, g: float = 9.81) -> BranchProblem:
    """Return Holmes' bouncing ball's period-``n`` orbit continued in the table amplitude [m].

    ``gamma = A omega^2 / g`` at the start; the closed form is :func:`wedgejax.orbits.ball_orbit`.
    """
    from .orbits import ball_orbit

    orbit = ball_orbit(n, e, gamma * g / omega**2, omega, g)
    return orbit_problem(orbit, "amplitude", unit="m")


# ----------------------------------------------------------------------------------------
# The Feigenbaum cascade
# ----------------------------------------------------------------------------------------


class Cascade(NamedTuple):
    """Branches of periods ``1, 2, 4, ...`` joined at their flips; ``flips``: the flip parameters;
    ``ratios``: ``(p_j - p_{j-1}) / (p_{j+1} - p_j)`` (they approach Feigenbaum's delta)."""

    branches: list
    flips: np.ndarray
    ratios: np.ndarray


def follow_flips(problem: BranchProblem, levels: int, opts: ContinuationPar | None = None, *,
                 direction: int = 1, eps: float = 1e-3, shrink: float = 2.5) -> Cascade:
    """Return the cascade: continue until a flip, switch onto the doubled branch, ``levels`` times.

    Each doubled branch is started ``eps / shrink^j`` from its flip along the -1 eigenvector and
    stepped at most ``opts.ds_max / shrink^j`` (the period-``2^j`` branch is ~``alpha^j`` smaller in
    state, Feigenbaum's ``alpha ~ 2.5``). Stops early where a branch ends without a flip.
    """
    opts = DEFAULTS if opts is None else opts
    o = opts._replace(stop_at=tuple(set(opts.stop_at) | {"flip"}))
    branch = continuation(problem, o, direction=direction)
    branches, flips = [branch], []
    for level in range(levels):
        fl = branch.specials("flip")
        if not fl:
            break
        flips.append(fl[-1].p)
        if level == levels - 1:
            break
        scale = shrink ** (level + 1)
        oj = o._replace(ds=o.ds / scale, ds_max=o.ds_max / scale, ds_min=o.ds_min / scale)
        branch = switch_flip(branch, branch.special_points.index(fl[-1]), oj, eps=eps / scale)
        branches.append(branch)
    f = np.asarray(flips)
    gaps = np.diff(f)
    ratios = gaps[:-1] / gaps[1:] if gaps.size >= 2 else np.zeros(0)
    return Cascade(branches, f, ratios)


# ----------------------------------------------------------------------------------------
# The bifurcation diagram of a named model (the computing behind ``wedgejax branch``)
# ----------------------------------------------------------------------------------------


def _pairs(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(z).ravel()]


def diagram(model: str, n: int, m: int, theta: float, e: float, lo: float, hi: float, *, follow_flips: int = 0,
            omega: float = 2.0 * np.pi, g: float = 9.81, max_steps: int = 300) -> dict:
    """Return the bifurcation diagram of an orbit along the amplitude in ``[lo, hi]`` (package units), as JSON.

    ``model``: ``rotational`` or ``linear`` (the (n, m) family, drive tied to the orbit as in the
    paper) or ``ball`` (Holmes' ball, period ``n``). The branch is started from the closed form at
    the middle of the range and followed both ways; the branches crossing it at its branch points
    are computed (at the drive of the paper's orbit at each amplitude), and ``follow_flips`` flips
    are switched onto (each from the last branch's first flip).
    """
    from .orbits import ball_orbit, linear_orbit, rotational_orbit

    if model == "ball":
        family = lambda A: ball_orbit(n, e, A, omega, g)  # noqa: E731
        key, to_cli = "amplitude_m", (lambda a: float(a))
    else:
        make = rotational_orbit if model == "rotational" else linear_orbit
        family = lambda A: make(n, m, theta, e, A, omega, g)  # noqa: E731
        key, to_cli = ("amplitude_deg", lambda a: float(np.rad2deg(a))) if model == "rotational" else \
            ("amplitude_m", lambda a: float(a))
    start = None
    for frac in (0.5, 0.25, 0.75, 0.1, 0.9):
        orbit = family(lo + frac * (hi - lo))
        if bool(orbit.exists):
            start = orbit
            break
    if start is None:
        return {"model": model, "n": n, "m": m, "special_points": [], "branches": [], "note": "no orbit in range"}
    problem = orbit_problem(start, "amplitude", family=None if model == "ball" else family)
    # At least ~20 points across the range (arclength includes the state, so usually more).
    opts = ContinuationPar(ds=0.01, ds_max=min(0.05, max((hi - lo) / 20, 0.01)), p_min=lo, p_max=hi,
                           max_steps=max_steps)
    halves = [continuation(problem, opts, direction=s) for s in (-1, 1)]
    branches = [join(halves[0], halves[1])]
    # The branches crossing at the branch points (the transcritical exchanges), then the flips.
    for i, s in enumerate(branches[0].special_points):
        if s.type == "branch-point":
            branches.append(switch_branch_point(branches[0], i, opts._replace(ds=1e-3)))
    for _ in range(follow_flips):
        flips = [i for i, s in enumerate(branches[-1].special_points) if s.type == "flip"]
        if not flips:
            break
        branches.append(switch_flip(branches[-1], flips[0], opts._replace(ds=1e-3)))
    specials, out = [], []
    for br in branches:
        for s in br.special_points:
            d = {"type": s.type, "period": s.period * br.problem.base, key: to_cli(s.p),
                 "multipliers": _pairs(s.multipliers), "state": [float(v) for v in s.x]}
            if s.criticality:
                d["criticality"] = s.criticality
            if s.coefficient is not None:
                d["coefficient"] = float(s.coefficient)
            if s.angle is not None:
                d["angle_rad"], d["strong_resonance"] = s.angle, s.strong_resonance
            if s.reason is not None:
                d["reason"] = Reason(s.reason).name.lower()
            specials.append(d)
        tied = isinstance(br.problem.step, _OrbitStep) and br.problem.step.tie_offsets
        out.append({"period": br.problem.period * br.problem.base, "stop": br.stop,
                    "drive": "tied to the orbit (paper)" if tied else "held / the paper's orbit's at each amplitude",
                    "points": [{key: to_cli(p), "state": [float(v) for v in x], "stable": bool(st),
                                "spectral_radius": float(np.max(np.abs(lam)))}
                               for x, p, st, lam in zip(br.points.x, br.points.p, br.points.stable,
                                                        br.points.multipliers)]})
    return {"model": model, "n": n, "m": m, "theta_deg": float(np.rad2deg(theta)), "e": e,
            "range": [to_cli(lo), to_cli(hi)], "special_points": specials, "branches": out}


# ----------------------------------------------------------------------------------------
# Every orbit at one drive (the computing behind ``wedgejax orbits``)
# ----------------------------------------------------------------------------------------


def _seeds(x0: np.ndarray, jac: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, list]:
    """Return Newton seeds around ``x0`` (d,): itself, +/- each eigen-direction, and a small grid."""
    seeds, names = [x0], ["closed form"]
    lam, vec = np.linalg.eig(jac)
    for i in range(lam.size):
        for part, v in (("re", np.real(vec[:, i])), ("im", np.imag(vec[:, i]))):
            if np.linalg.norm(v) < 1e-12 or (part == "im" and abs(np.imag(lam[i])) < 1e-12):
                continue
            v = v / np.max(np.abs(v / scale))
            for s, eps in ((1, 0.05), (-1, 0.05), (1, 0.3), (-1, 0.3)):
                seeds.append(x0 + s * eps * v)
                names.append(f"Newton from eigenvector {i} ({part}) {'+' if s > 0 else '-'}{eps:g}")
    d = x0.size
    for j, (a, b) in enumerate([(a, b) for a in (-0.3, 0.3) for b in (-1.0, -0.4, 0.4, 1.0)]):
        y = x0.copy()
        y[0] += a * scale[0]
        y[d - 1] += b  # the phase [rad] (or the last active coordinate)
        seeds.append(y)
        names.append(f"Newton from grid seed {j}")
    return np.array(seeds), names


def all_orbits(model: str, n: int, m: int, theta: float, e: float, amplitude: float, *, offsets=None,
               omega: float = 2.0 * np.pi, g: float = 9.81) -> dict:
    """Return every orbit of period <= the (n, m) family's at one drive, found by Newton from many seeds.

    The drive is that of the paper's orbit at ``amplitude`` [rad for rotational, m for linear]
    (``offsets = (phi_right, phi_left)`` [rad] replaces its offsets); the orbits are fixed points of the
    family's ``k``-impact map at that drive (``orbit_problem(..., tie_offsets=False)``, Newton at fixed
    amplitude) from seeds: the closed form, +/- its eigenvectors, a small grid; deduplicated. Each is
    reported with ``stability`` (from the spectral radius), ``spectral_radius``, ``state``, its least
    ``period`` (impacts) and ``found_by``.
    """
    from .orbits import linear_orbit, rotational_orbit

    make = rotational_orbit if model == "rotational" else linear_orbit
    orbit = jax.jit(make, static_argnums=(0, 1))(n, m, theta, e, amplitude, omega, g)
    if offsets is not None:
        orbit = orbit._replace(params=orbit.params._replace(phi_right=float(offsets[0]), phi_left=float(offsets[1])))
    k = int(orbit.period)
    out = {"model": model, "n": n, "m": m, "period": k, "orbits": []}
    if not bool(orbit.exists):
        if offsets is None:
            out["note"] = "the paper's orbit does not exist here: no drive to analyse"
            return out
        # A drive of the user's without a closed form there: seed from the family's state at the
        # smallest amplitude where it exists is not known; use the steady state ignoring the drive.
        return out
    problem = orbit_problem(orbit, "amplitude", tie_offsets=False)
    d = problem.x0.size
    u0 = np.concatenate([problem.x0, [problem.p0]])
    scale = np.maximum(np.abs(problem.x0), 1.0)
    seeds, names = _seeds(problem.x0, _jx(problem, u0), scale)
    ep = np.zeros(d + 1)
    ep[-1] = 1.0
    opts = DEFAULTS._replace(newton_max_iter=30)
    one_step = problem._replace(step=problem.step._replace(impacts=1)) if k > 1 else None
    kept = []
    for x, name in zip(seeds, names):
        c = _correct(problem, np.concatenate([x, [problem.p0]]), ep, problem.p0, opts, np.zeros(d + 1))
        if not c.ok or c.code != Reason.OK:
            continue
        y = c.u[:-1].copy()
        for i in problem.wrap:
            y[i] = float(np.angle(np.exp(1j * y[i])))
        if any(np.max(np.abs(_wrapped(y - z, problem.wrap)) / scale) < 1e-6 for z, _, _ in kept):
            continue
        kept.append((y, name, c))
    for y, name, c in kept:
        lam = np.linalg.eigvals(c.jx)
        radius = float(np.max(np.abs(lam)))
        period = k
        if one_step is not None:
            r1 = _eval(one_step, np.concatenate([y, [problem.p0]]))[0]
            period = 1 if np.max(np.abs(r1)) < 1e-8 * scale.max() else k
        out["orbits"].append({"state": [float(v) for v in y], "stability": "stable" if radius < 1.0 else "unstable",
                              "spectral_radius": radius, "multipliers": _pairs(lam), "period": period,
                              "found_by": name})
    return out


def _wrapped(diff: np.ndarray, wrap) -> np.ndarray:
    diff = np.array(diff, float)
    for i in wrap:
        diff[i] = float(np.angle(np.exp(1j * diff[i])))
    return diff
