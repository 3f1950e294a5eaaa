"""Stability boundaries in a parameter plane: pseudo-arclength continuation and codimension two.

Each boundary is the zero set of one of the test functions of :mod:`wedgejax.boundary` (fold,
flip, Neimark-Sacker, existence) in a plane ``(x, y)`` of two of ``theta, e, amplitude`` (Fig. 7
and Fig. 11 are ``(theta, A)``, Fig. 8 is ``(e, A)``). :func:`trace_plane`

1. searches the columns and rows of a coarse grid for boundaries, all lines together, as the 1-D
   search does (:func:`wedgejax.boundary.search_lines`: a vmapped scan, existence edges bisected
   and scanned logarithmically, so that the slivers along the existence limit are seeded too,
   safeguarded Newton on the margin that changed sign): the seeds;
2. traces one seed per connected group of boundary cells in both directions, all curves of the
   round advanced together (each corrector step one vmapped evaluation of the margins and their
   gradients for the curves still running, masks for the finished ones) by pseudo-arclength
   continuation: Euler predictor along the tangent ``t`` (orthogonal to the margin's gradient,
   from ``jax.jacfwd``), Newton corrector on ``[F(u), t . (u - u_pred)] = 0``, step grown or
   halved by the corrector's success and the turn of the tangent;
3. stops a curve at the domain's edge (landing exactly on it), at the existence limit (the
   margin turns NaN: the step is halved down to ``h_min``), where it closes, and at codimension-two
   points, detected by a sign change of a monitor along the curve and located by Newton on the
   pair ``(F, G) = 0``:

   * fold curve: flip margin (fold-flip), Neimark-Sacker margin (1:1 resonance where the two
     multipliers at 1 have product 1, else fold-Neimark-Sacker);
   * flip curve: fold margin (fold-flip), Neimark-Sacker margin (1:2 resonance or flip-NS);
   * Neimark-Sacker curve: fold margin (1:1), flip margin (1:2), and the pair's angle ``phi``
     through ``2 pi / 3`` and ``pi / 2`` (the strong resonances 1:3 and 1:4), from
     ``q = lambda + conj(lambda) = 2 cos(phi)`` of the multiplier tracked along the curve;

   a curve that goes on past a codimension-two point (every one except the 1:1 and 1:2 ends of a
   Neimark-Sacker curve, beyond which the pair is real: a neutral saddle) is continued in the next
   round from the point after it;
4. repeats from the seeds that no traced curve passes through, until none is left.

Coordinates are scaled to the unit square inside (so that steps and tolerances are fractions of
the plane); curves are returned in the package's units.
"""

from __future__ import annotations

import contextlib
from typing import NamedTuple

import numpy as np

from .batch import pad, round_up
from .boundary import (
    DIFF_CHUNK,
    EXISTENCE,
    FLIP,
    FOLD,
    MARGINS,
    NEIMARK_SACKER,
    PARAMETERS,
    TWO_PI,
    Frame,
    _critical_q,
    differentiate,
    differentiate_rows,
    evaluate,
    make_point,
    plane_frame,
    search_lines,
    stack_frames,
)
from .params import STANDARD_GRAVITY

STOP_REASONS = ("running", "domain", "existence", "codim2", "closed", "max_points", "failed")
RUNNING, DOMAIN, EXISTENCE_LIMIT, CODIM2, CLOSED, MAX_POINTS, FAILED = range(7)

# Monitors along a curve: 0 fold, 1 flip, 2 Neimark-Sacker margins, 3 q + 1 (1:3), 4 q (1:4).
MONITOR_MASK = np.array([
    [False, True, True, False, False],  # fold curve
    [True, False, True, False, False],  # flip curve
    [True, True, False, True, True],  # Neimark-Sacker curve
    [False, False, False, False, False],  # existence curve
])
RESONANCE_ANGLES = {3: 2.0 * np.pi / 3.0, 4: np.pi / 2.0}


class Curve(NamedTuple):
    """A traced boundary: ``points`` (N, 2) ``[x, y]`` in the package's units, its ``type``
    (one of :data:`wedgejax.boundary.MARGINS`) and why each end stopped (``stop_reasons``)."""

    points: np.ndarray
    type: str
    stop_reasons: tuple


class TraceResult(NamedTuple):
    """Curves and codimension-two points of a plane; ``x, y`` name its axes."""

    curves: list
    codim2: list
    x: str
    y: str
    x_range: tuple
    y_range: tuple
    steps: int
    evaluations: int


def _track_root(poly: np.ndarray, lam: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Return the root of each ``poly`` (B, d+1) nearest ``lam`` (B,) by a few Newton steps.

    Along a Neimark-Sacker curve the multiplier on the unit circle moves a little per step, so the
    previous step's value is an excellent start: no root finder for all the roots is needed.
    """
    z = lam.astype(complex)
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            val, der = poly[:, 0] + 0j, np.zeros_like(z)
            for i in range(1, poly.shape[-1]):
                der = der * z + val
                val = val * z + poly[:, i]
            dz = val / der
            z = np.where(np.isfinite(dz), z - dz, z)
    return z


def _monitors(mg: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Return the five monitors (fold, flip, NS margins, q + 1, q), ``q = 2 Re(lambda)``, (B, 5)."""
    q = 2.0 * np.real(lam)
    return np.stack([mg[:, 0], mg[:, 1], mg[:, 2], q + 1.0, q], -1)


def _critical_root(multipliers: np.ndarray) -> np.ndarray:
    """Return, for each row, the upper member of the pair of multipliers with product nearest 1."""
    d = multipliers.shape[-1]
    i, j = np.triu_indices(d, 1)
    with np.errstate(all="ignore"):
        best = np.argmin(np.nan_to_num(np.abs(multipliers[:, i] * multipliers[:, j] - 1.0), nan=np.inf), axis=-1)
    rows = np.arange(len(best))
    a, b = multipliers[rows, i[best]], multipliers[rows, j[best]]
    # For a real pair (lambda, 1/lambda) ``2 Re`` of one member is not q: keep the pair's sum.
    return np.where(np.abs(np.imag(a)) > 0, np.where(np.imag(a) < 0, np.conj(a), a), 0.5 * (a + b))


def trace_curves(model, n, m, frame, s0, t0, k, *, h0: float, h_min: float, h_max: float,
                 max_points: int = 400, max_steps: int = 2000, plane=None):
    """Advance curves ``(C,)`` of margins ``k`` from ``s0`` along ``t0`` (frame coordinates) until each stops.

    ``frame``: one :class:`~wedgejax.boundary.Frame`, or a list of them with ``plane`` (C,) the
    index of each curve's frame: the curves of several planes then advance together, each
    corrector step one evaluation for all of them.

    Pseudo-arclength steps on the unit square of the plane: predictor ``s + h t``, up to six Newton
    corrector steps on ``[F_k(u), c . (u - pred)] = 0`` (``c = t``, or the normal of the domain's
    edge where the predictor would leave it: the curve then lands on the edge). A step is accepted
    when the corrector converged, stayed within ``2 h`` and the tangent turned by less than about
    18 degrees; ``h`` then grows by 1.5 (up to ``h_max``), else it halves, and below ``h_min`` the
    curve ends (at the existence limit where the margin ahead is NaN). A sign change of a monitor of
    :data:`MONITOR_MASK` ends the curve at a codimension-two point.

    All curves advance together: every corrector step is one vmapped, jitted evaluation of the
    margins and their gradients (:func:`wedgejax.boundary.differentiate_rows`, the kernel that also
    serves the seeds and the 1-D search) for the curves still running; only the bookkeeping is in
    NumPy. (A ``lax.while_loop`` over the same step compiles for longer than the whole trace runs.)

    Returns ``(points (C, max_points, 2), count, reason, codim (C, 5) [p, q, monitor], steps (C,))``: the steps
    tried by each curve.
    """
    s = np.array(s0, dtype=float)
    t = np.array(t0, dtype=float)
    k = np.asarray(k, dtype=int)
    count_c = len(k)
    frames = list(frame) if isinstance(frame, list | tuple) and not isinstance(frame, Frame) else [frame]
    plane = np.zeros(count_c, dtype=int) if plane is None else np.asarray(plane, dtype=int)
    rows_frame = stack_frames(frames, plane)
    g_prev = np.zeros((count_c, 5))
    lam = np.zeros(count_c, dtype=complex)
    for p, fr in enumerate(frames):  # the multipliers at the starts: once per plane
        sel = np.flatnonzero(plane == p)
        if sel.size:
            _, mg0, _, mult = evaluate(model, n, m, fr, s[sel])
            lam[sel] = _critical_root(mult)
            g_prev[sel] = _monitors(mg0, lam[sel])
    h = np.full(count_c, float(h0))
    pts = np.zeros((count_c, max_points, 2))
    pts[:, 0] = s
    count = np.ones(count_c, dtype=int)
    active = np.ones(count_c, dtype=bool)
    reason = np.full(count_c, RUNNING)
    codim = np.full((count_c, 5), np.nan)
    steps = np.zeros(count_c, dtype=int)
    for _ in range(max_steps):
        a = np.flatnonzero(active)
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(t[a] > 0, (1.0 - s[a]) / t[a], np.where(t[a] < 0, -s[a] / t[a], np.inf))
        axis = np.argmin(tau, axis=-1)
        edge_tau = tau[np.arange(a.size), axis]
        # A curve that starts on the domain's edge heading out of it ends there at once.
        out = edge_tau <= 1e-14
        reason[a[out]] = DOMAIN
        active[a[out]] = False
        a, axis, edge_tau = a[~out], axis[~out], edge_tau[~out]
        if a.size == 0:
            break
        steps[a] += 1
        sa, ta, ha, ka = s[a], t[a], h[a], k[a]
        rows = np.arange(a.size)
        at_edge = ha >= edge_tau
        hh = np.where(at_edge, edge_tau, ha)
        pred = sa + hh[:, None] * ta
        pred[rows[at_edge], axis[at_edge]] = np.round(pred[rows[at_edge], axis[at_edge]])
        c = np.where(at_edge[:, None], np.eye(2)[axis], ta)

        u = pred.copy()
        du = np.full(a.size, np.inf)
        f_pred = None
        # The running curves' frames, padded once per step to whole kernel calls (as the batch
        # would pad them in every corrector iteration): only u is padded in the iterations.
        size = round_up(a.size, DIFF_CHUNK)
        frames_a = Frame(*(pad(x[a], size) for x in rows_frame))
        for it in range(6):
            out = differentiate_rows(model, n, m, frames_a, pad(u, size))
            _, mg, dmg, poly, _ = (x[:a.size] for x in out)
            f, g = mg[rows, ka], dmg[rows, ka]
            if it == 0:
                f_pred = f
            rhs = np.stack([f, np.einsum("bj,bj->b", c, u - pred)], -1)
            det = g[:, 0] * c[:, 1] - g[:, 1] * c[:, 0]
            with np.errstate(all="ignore"):
                step = np.stack([c[:, 1] * rhs[:, 0] - g[:, 1] * rhs[:, 1],
                                 g[:, 0] * rhs[:, 1] - c[:, 0] * rhs[:, 0]], -1) / det[:, None]
            u = u - step
            du = np.max(np.abs(step), -1)
            if np.all(~np.isfinite(du) | (du < 1e-13)):
                break
        with np.errstate(all="ignore"):
            t_new = np.stack([-g[:, 1], g[:, 0]], -1)
            t_new /= np.linalg.norm(t_new, axis=-1, keepdims=True)
        t_new = np.where((np.einsum("bj,bj->b", t_new, ta) < 0)[:, None], -t_new, t_new)
        with np.errstate(invalid="ignore"):
            ok = (np.all(np.isfinite(u), -1) & np.all(np.isfinite(g), -1) & (du < 1e-9) & (hh > 0)
                  & (np.linalg.norm(u - sa, axis=-1) < 2.0 * hh + 1e-12)
                  & (np.einsum("bj,bj->b", t_new, ta) > 0.95)
                  & np.all(u >= -1e-12, -1) & np.all(u <= 1.0 + 1e-12, -1))
        end_fail = ~ok & (0.5 * ha < h_min)
        fail_reason = np.where(np.isfinite(f_pred), FAILED, EXISTENCE_LIMIT)

        lam_new = _track_root(poly, lam[a])
        g_new = _monitors(mg, lam_new)
        gp = g_prev[a]
        with np.errstate(invalid="ignore"):
            change = MONITOR_MASK[ka] & np.isfinite(gp) & np.isfinite(g_new) & ((gp < 0) != (g_new < 0))
            on_circle = (np.abs(g_new[:, 4]) < 2.0) & (np.abs(gp[:, 4]) < 2.0)
        # The angle monitors count only on the Neimark-Sacker part (|q| < 2) of a curve, and only
        # for a clear crossing: at theta = 45 deg the pair sits on i for every (e, A) and
        # q = 2 Re(lambda) is rounding noise about 0.
        clear = (np.abs(gp[:, 3:]) > 1e-9) & (np.abs(g_new[:, 3:]) > 1e-9)
        change[:, 3:] &= on_circle[:, None] & clear
        hit = ok & np.any(change, -1)
        start = pts[a, 0]
        closed = ok & ~hit & (count[a] > 3) & (np.linalg.norm(u - start, axis=-1) < 0.75 * hh) \
            & (np.einsum("bj,bj->b", u - start, ta) >= 0)
        full = ok & (count[a] + 1 >= max_points)
        edge_stop = ok & at_edge & ~hit
        stop = end_fail | hit | edge_stop | closed | full

        acc = a[ok]
        pts[acc, np.minimum(count[acc], max_points - 1)] = np.where(closed[ok][:, None], start[ok], u[ok])
        count[acc] += 1
        s[acc], t[acc], g_prev[acc], lam[acc] = u[ok], t_new[ok], g_new[ok], lam_new[ok]
        h[a] = np.where(ok, np.minimum(np.where(du < 1e-11, 1.5 * ha, ha), h_max), 0.5 * ha)
        hits = a[hit]
        codim[hits] = np.concatenate([sa[hit], u[hit], np.argmax(change[hit], -1)[:, None]], -1)
        reason[a] = np.select([end_fail, hit, edge_stop, closed, full],
                              [fail_reason, CODIM2, DOMAIN, CLOSED, MAX_POINTS], reason[a])
        active[a[stop]] = False
    reason[active] = MAX_POINTS
    return pts, count, reason, codim, steps


def _tangents(model, n, m, frame: Frame, s: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Return unit tangents (C, 2) to the zero sets of margins ``k`` at ``s`` (frame coordinates)."""
    _, _, dmg, _, _ = differentiate(model, n, m, frame, s)
    g = dmg[np.arange(len(k)), k]
    t = np.stack([-g[:, 1], g[:, 0]], -1)
    return t / np.linalg.norm(t, axis=-1, keepdims=True)


def _resonance(poly: np.ndarray, dpoly: np.ndarray, angle: float):
    """Return ``G = Re[p(w) / (i w p'(w))]`` (``w = exp(i angle)``) and its gradient (B, 2).

    Zero where ``p(w) = 0``; near a pair ``exp(+-i phi)`` on the unit circle it is about
    ``sin(angle - phi)``, a smooth function of the coefficients that changes sign where the pair's
    angle passes ``angle``: no roots needed.
    """
    d = poly.shape[-1] - 1
    w = np.exp(1j * angle)
    powers = w ** (d - np.arange(d + 1))  # w^(d - i) for coefficient i
    dpowers = (d - np.arange(d + 1)) * w ** np.maximum(d - np.arange(d + 1) - 1, 0)
    p = poly @ powers
    dp = poly @ dpowers
    # Where the orbit is missing (a NaN polynomial) or p'(w) = 0, G is NaN: a monitor that does not
    # change sign there (the callers test finiteness), not something to warn the user about.
    with np.errstate(invalid="ignore", divide="ignore"):
        r = p / (1j * w * dp)
        # d r / d poly_i = (powers_i dp - p dpowers_i) / (i w dp^2)
        dr = (powers[None, :] * dp[:, None] - p[:, None] * dpowers[None, :]) / (1j * w * dp[:, None] ** 2)
        return np.real(r), np.real(np.einsum("bi,bij->bj", dr, dpoly))


def _locate_codim2(model, n, m, frame: Frame, p, q, k, j, iterations: int = 10):
    """Return ``(points (B, 2), ok)``: Newton on ``(F_k, G_j) = 0`` from the secant point of ``p, q``.

    ``G_j`` is a margin (``j`` < 3) or the resonance function of angle 2 pi / 3 (``j = 3``) or
    pi / 2 (``j = 4``); its sign change between the curve points ``p`` and ``q`` was detected.
    """

    def system(u):
        exists, mg, dmg, poly, dpoly = differentiate(model, n, m, frame, u)
        rows = np.arange(len(k))
        f, df = mg[rows, k], dmg[rows, k]
        gm = mg[rows, np.minimum(j, 2)]
        dg = dmg[rows, np.minimum(j, 2)]
        for jj, angle in RESONANCE_ANGLES.items():
            gr, dgr = _resonance(poly, dpoly, angle)
            gm, dg = np.where(j == jj, gr, gm), np.where((j == jj)[:, None], dgr, dg)
        return np.stack([f, gm], -1), np.stack([df, dg], -2)

    gp, _ = system(p)
    gq, _ = system(q)
    with np.errstate(all="ignore"):
        w = np.clip(gp[:, 1] / (gp[:, 1] - gq[:, 1]), 0.0, 1.0)
    w = np.where(np.isfinite(w), w, 0.5)
    x0 = p + w[:, None] * (q - p)
    x = x0.copy()
    for _ in range(iterations):
        r, a = system(x)
        dx = _solve_rows(a, r)
        x = np.where(np.all(np.isfinite(dx), -1, keepdims=True), x - dx, x)
    r, _ = system(x)
    ok = np.all(np.isfinite(r), -1) & (np.max(np.abs(r), -1) < 1e-9) & (
        np.linalg.norm(x - x0, axis=-1) <= 2.0 * np.linalg.norm(q - p, axis=-1) + 1e-12)
    return np.where(ok[:, None], x, x0), ok


def _solve_rows(a: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Return ``a[i]^-1 r[i]`` for each row's 2 x 2 system; NaN on a row that is singular or not finite.

    A singular Newton system (a zero gradient, two parallel ones) is a failed step of that row, not
    an error of the trace: the row keeps its point, and the others go on.
    """
    dx = np.full(r.shape, np.nan)
    rows = np.flatnonzero(np.all(np.isfinite(a), (-2, -1)) & np.all(np.isfinite(r), -1))
    try:
        dx[rows] = np.linalg.solve(a[rows], r[rows][..., None])[..., 0]
    except np.linalg.LinAlgError:  # a singular row among them: solve them one by one
        for i in rows:
            with contextlib.suppress(np.linalg.LinAlgError):
                dx[i] = np.linalg.solve(a[i], r[i])
    return dx


def _codim2_type(k: int, j: int, q: float) -> str:
    """Name the codimension-two point found on a curve of margin ``k`` by monitor ``j``."""
    if j == 3:
        return "resonance 1:3"
    if j == 4:
        return "resonance 1:4"
    kinds = {MARGINS[k], MARGINS[j]}
    if kinds == {"fold", "flip"}:
        return "fold-flip"
    if "neimark-sacker" in kinds:
        other = (kinds - {"neimark-sacker"}).pop()
        if other == "fold" and abs(q - 2.0) < 1e-3:
            return "resonance 1:1"
        if other == "flip" and abs(q + 2.0) < 1e-3:
            return "resonance 1:2"
        return f"{other}-neimark-sacker"
    return f"{MARGINS[k]}-{MARGINS[j]}"


def _components(flags: np.ndarray) -> np.ndarray:
    """Return labels of the 8-connected components of a boolean grid (-1 outside), vectorised."""
    big = np.iinfo(np.int64).max
    lab = np.where(flags, np.arange(flags.size).reshape(flags.shape), big)
    while True:
        padded = np.pad(lab, 1, constant_values=big)
        shifted = [padded[1 + di : 1 + di + flags.shape[0], 1 + dj : 1 + dj + flags.shape[1]]
                   for di in (-1, 0, 1) for dj in (-1, 0, 1)]
        new = np.where(flags, np.min(shifted, axis=0), big)
        if np.array_equal(new, lab):
            break
        lab = new
    return np.where(flags, lab, -1)


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Return the distance from each of ``points`` (N, 2) to the polyline ``line`` (M, 2)."""
    if line.shape[0] == 1:
        return np.linalg.norm(points - line[0], axis=-1)
    a, b = line[:-1], line[1:]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, -1), 1e-300)
    t = np.clip(np.sum((points[:, None, :] - a[None]) * ab[None], -1) / denom, 0.0, 1.0)
    proj = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - proj, axis=-1), axis=1)


def _range(name: str, value) -> tuple:
    lo, hi = (float(v) for v in value)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"{name} range must be finite with lo < hi, got {value}")
    return lo, hi


def trace_plane(model: str, n: int, m: int, *, x: str = "theta", x_range=(0.1, 1.0), y: str = "amplitude",
                y_range=(0.01, 0.5), fixed=None, coarse=(24, 24), omega: float = TWO_PI,
                g: float = STANDARD_GRAVITY, max_points: int = 400, h_max: float = 0.02, h_min: float = 1e-7,
                max_rounds: int = 16, existence: bool = True, line_samples: int | None = None) -> TraceResult:
    """Return the boundaries of the (n, m) orbit of ``model`` in the plane ``(x, y)``, traced.

    ``x``, ``y``: two of ``"theta"``, ``"e"``, ``"amplitude"``; ``x_range``, ``y_range``: their
    ranges (package units: radians for angles); ``fixed``: the third, e.g. ``{"e": 0.5}``;
    ``coarse = (nx, ny)``: the grid whose ``nx`` columns and ``ny`` rows are searched for seeds
    (:func:`wedgejax.boundary.search_lines`, ``line_samples`` points each, default
    ``4 max(nx, ny)``). Steps are at most ``h_max`` of the plane's side;
    each curve holds at most ``max_points`` points per direction. With ``existence`` the
    existence limit of period-one orbits is traced too (type ``"existence"``).

    Returns :class:`TraceResult`: ``curves`` (``Curve(points (N, 2) [x, y], type, stop_reasons)``)
    and ``codim2``, a list of ``{"type": ..., "point": [x, y], "curve_type": ...}``.
    """
    return trace_planes(model, n, m, x=x, x_range=x_range, y=y, y_range=y_range, fixed=[fixed], coarse=coarse,
                        omega=omega, g=g, max_points=max_points, h_max=h_max, h_min=h_min, max_rounds=max_rounds,
                        existence=existence, line_samples=line_samples)[0]


def trace_planes(model: str, n: int, m: int, *, x: str = "theta", x_range=(0.1, 1.0), y: str = "amplitude",
                 y_range=(0.01, 0.5), fixed=(), coarse=(24, 24), omega: float = TWO_PI,
                 g: float = STANDARD_GRAVITY, max_points: int = 400, h_max: float = 0.02, h_min: float = 1e-7,
                 max_rounds: int = 16, existence: bool = True, line_samples: int | None = None) -> list:
    """Return :func:`trace_plane` of each plane ``fixed[i]`` (e.g. ``[{"e": 0.3}, {"e": 0.5}]``), traced together.

    The planes share the axes and ranges and differ in the third parameter: Fig. 7's five
    restitutions. Their rounds run side by side and each continuation step is one evaluation for
    the curves of every plane (:func:`trace_curves` with a frame per curve), so that the
    per-call cost of the compiled kernel is paid once per step, not once per plane. Each plane's
    curves are those :func:`trace_plane` finds alone, to the corrector's tolerance (a curve can
    take one more corrector step here, while another plane's curve converges).
    """
    if x not in PARAMETERS or y not in PARAMETERS or x == y:
        raise ValueError(f"x and y must be two different names of {PARAMETERS}, got {x!r}, {y!r}")
    third = [p for p in PARAMETERS if p not in (x, y)][0]
    fixed = [dict(f or {}) for f in fixed]
    for f in fixed:
        if third not in f:
            raise ValueError(f"trace_plane in ({x}, {y}) needs fixed={{{third!r}: value}}")
    x_range, y_range = _range(x, x_range), _range(y, y_range)
    nx, ny = (int(c) for c in coarse)
    if nx < 2 or ny < 2:
        raise ValueError(f"coarse grid needs at least 2 x 2 points, got {coarse}")
    lo = np.array([x_range[0], y_range[0]])
    span = np.array([x_range[1] - x_range[0], y_range[1] - y_range[0]])
    margins = (FOLD, FLIP, NEIMARK_SACKER) + ((EXISTENCE,) if existence else ())
    planes = [_Plane(model, n, m, plane_frame(x, y, lo, span, make_point(**{third: f[third]}, omega=omega, g=g)),
                     (nx, ny), margins, line_samples) for f in fixed]
    cell = 1.0 / max(nx - 1, ny - 1)
    for _round in range(max_rounds):
        starts = [(p, p.begin_round()) for p in planes if not p.done]
        starts = [(p, r) for p, r in starts if r is not None]
        if not starts:
            break
        s0 = np.concatenate([r[0] for _, r in starts])
        t0 = np.concatenate([r[1] for _, r in starts])
        kk = np.concatenate([r[2] for _, r in starts])
        owner = np.concatenate([np.full(len(r[2]), i) for i, (_, r) in enumerate(starts)])
        pts, cnt, reason, codim, steps = trace_curves(model, n, m, [p.frame for p, _ in starts], s0, t0, kk,
                                                      h0=min(0.5 * cell, h_max), h_min=h_min, h_max=h_max,
                                                      max_points=max_points, plane=owner)
        for i, (p, _) in enumerate(starts):
            sel = owner == i
            p.end_round(pts[sel], cnt[sel], reason[sel], codim[sel], int(np.sum(steps[sel])))
    out = []
    for p in planes:
        curves = [Curve(lo + line * span, MARGINS[k], tuple(reasons)) for line, k, reasons in p.lines]
        codim2 = _unique_codim2([dict(c, point=lo + c["point"] * span) for c in p.codim2], 1e-6 * span)
        out.append(TraceResult(curves, codim2, x, y, x_range, y_range, p.steps, p.evaluations))
    return out


class _Plane:
    """One plane of :func:`trace_planes`: its seeds, the curves traced so far, and what the next round starts.

    1. the seeds: every boundary on the coarse grid's lines (columns and rows), found as in the 1-D
       search (vmapped scan, existence edges bisected and scanned logarithmically, safeguarded Newton);
    2. each round (:meth:`begin_round`) starts the continuations past the last round's
       codimension-two points, or else one seed per connected group of uncovered boundary cells, in
       both directions; :meth:`end_round` locates the codimension-two points its curves ended at,
       joins each seed's two halves into a line, and marks the seeds the lines pass through.
    Points are frame coordinates (the unit square); :func:`trace_planes` scales them at the end.
    """

    def __init__(self, model, n, m, frame: Frame, coarse, margins, line_samples):
        self.model, self.n, self.m, self.frame, self.margins = model, n, m, frame, margins
        nx, ny = self.coarse = coarse
        gx, gy = np.linspace(0.0, 1.0, nx), np.linspace(0.0, 1.0, ny)
        starts_l = np.concatenate([np.stack([gx, np.zeros(nx)], -1), np.stack([np.zeros(ny), gy], -1)])
        ends_l = np.concatenate([np.stack([gx, np.ones(nx)], -1), np.stack([np.ones(ny), gy], -1)])
        hits = search_lines(model, n, m, frame, starts_l, ends_l, samples=line_samples or max(64, 4 * max(nx, ny)),
                            edge_samples=64)
        self.evaluations, self.steps = hits.evaluations, 0
        self.lines = []  # (scaled points, k, (start reason, end reason))
        self.codim2 = []  # {"type", "point" (frame coordinates), "curve_type"}
        # Continuations past codimension-two points: (codim-2 point, next point, direction, k, parent
        # line). The next point is a step past the codim-2 point, on the parent line's own extension.
        self.pending = []
        seed_pts, seed_k = hits.point, hits.kind
        if seed_k.size:
            _, mg_seed, _, _ = evaluate(model, n, m, frame, seed_pts)
            # An existence limit is traced only where it has a closed form (a smooth margin).
            keep = np.isin(seed_k, margins) & ((seed_k != EXISTENCE) | np.isfinite(mg_seed[:, EXISTENCE]))
            seed_pts, seed_k = seed_pts[keep], seed_k[keep]
        self.seed_pts, self.seed_k = seed_pts, seed_k
        self.done = seed_k.size == 0
        self.seed_cells = np.stack([np.clip(np.floor(seed_pts[:, 0] * (nx - 1)), 0, nx - 2),
                                    np.clip(np.floor(seed_pts[:, 1] * (ny - 1)), 0, ny - 2)], -1).astype(int)
        self.tol = 0.05 / max(nx - 1, ny - 1)  # a seed this close to a traced curve of its margin lies on it
        self.covered = np.zeros(len(seed_k), dtype=bool)
        self.starts = []

    def on_traced(self, points, k, exclude=None):
        near = np.zeros(len(points), dtype=bool)
        for i, (line, kl, _) in enumerate(self.lines):
            if kl == k and i != exclude:
                near |= _distance_to_polyline(points, line) < self.tol
        return near

    def begin_round(self):
        """Return the curves ``(s0, t0, k)`` this round starts, or None when the plane is done."""
        # Continuations past codimension-two points go first, alone: the seeds they pass through
        # are then covered. Otherwise one seed per connected group of uncovered boundary cells.
        kept = []
        for pd in self.pending:
            # Two curves that met one codim-2 point from the same side continue it the same way.
            twin = any(pd[3] == q[3] and (np.linalg.norm(pd[1] - q[1]) < self.tol or (
                np.linalg.norm(pd[0] - q[0]) < 1e-8 and np.dot(pd[2], q[2]) > 0.9)) for q in kept)
            if not twin and not self.on_traced(pd[1][None], pd[3], exclude=pd[4])[0]:
                kept.append(pd)
        self.pending = kept
        nx, ny = self.coarse
        starts = []
        for k in self.margins if not self.pending else ():
            idx = np.flatnonzero((self.seed_k == k) & ~self.covered)
            flags = np.zeros((nx - 1, ny - 1), dtype=bool)
            flags[self.seed_cells[idx, 0], self.seed_cells[idx, 1]] = True
            labels = _components(flags)[self.seed_cells[idx, 0], self.seed_cells[idx, 1]]
            _, first = np.unique(labels, return_index=True)
            starts += list(idx[np.sort(first)])
        self.starts = starts
        if not starts and not self.pending:
            self.done = True
            return None
        s0, t0, kk = [], [], []
        if starts:
            sp = self.seed_pts[starts]
            tang = _tangents(self.model, self.n, self.m, self.frame, sp, self.seed_k[starts])
            for j, i in enumerate(starts):
                for sign in (1.0, -1.0):
                    s0.append(sp[j])
                    t0.append(sign * tang[j])
                    kk.append(int(self.seed_k[i]))
        for _, nxt, direction, k, _ in self.pending:
            s0.append(nxt)
            t0.append(direction)
            kk.append(k)
        self.kk = kk
        return np.array(s0).reshape(-1, 2), np.array(t0).reshape(-1, 2), np.array(kk, dtype=int)

    def end_round(self, pts, cnt, reason, codim, steps):
        """Take this round's traced curves (:func:`trace_curves`' outputs for the curves of :meth:`begin_round`)."""
        model, n, m, frame, kk, starts = self.model, self.n, self.m, self.frame, self.kk, self.starts
        self.steps += steps
        count = len(kk)
        # Locate the codimension-two points and end their curves there.
        ends = {}
        hits = [c for c in range(count) if reason[c] == CODIM2]
        new_pending = []
        if hits:
            hp, hq = codim[hits, :2], codim[hits, 2:4]
            hk = np.array([kk[c] for c in hits])
            hj = codim[hits, 4].astype(int)
            xs, _ = _locate_codim2(model, n, m, frame, hp, hq, hk, hj)
            _, _, _, mult = evaluate(model, n, m, frame, xs)
            qs = _critical_q(mult)  # on the host: JAX's eager ops would compile for every new shape
            for r, c in enumerate(hits):
                kind = _codim2_type(kk[c], int(hj[r]), float(qs[r]))
                ends[c] = xs[r]
                self.codim2.append({"type": kind, "point": xs[r], "curve_type": MARGINS[kk[c]]})
                # Past a 1:1 or 1:2 point a Neimark-Sacker curve is a neutral saddle: it ends.
                if not (kk[c] == NEIMARK_SACKER and kind in ("resonance 1:1", "resonance 1:2")):
                    direction = hq[r] - hp[r]
                    new_pending.append([xs[r], hq[r], direction / np.linalg.norm(direction), kk[c], c])

        def line_of(c):
            line = pts[c, : cnt[c]].copy()
            if c in ends:
                line[-1] = ends[c]
            return line

        lines = self.lines
        first_of_round = len(lines)
        line_index = {}  # curve of this round -> its line
        skipped = set()
        for j in range(len(starts)):
            fwd, bwd = 2 * j, 2 * j + 1
            # Two seeds of one curve in separate groups of cells (where the curve leaves the grid's
            # existing points) trace it twice in the same round: keep it once.
            if any(kl == kk[fwd] and _distance_to_polyline(self.seed_pts[starts[j]][None], line)[0] < self.tol
                   for line, kl, _ in lines[first_of_round:]):
                skipped.update((fwd, bwd))
                continue
            line_index[fwd] = line_index[bwd] = len(lines)
            if reason[fwd] == CLOSED:
                lines.append((line_of(fwd), kk[fwd], ("closed", "closed")))
            else:
                joined = np.concatenate([line_of(bwd)[::-1], line_of(fwd)[1:]])
                lines.append((joined, kk[fwd], (STOP_REASONS[reason[bwd]], STOP_REASONS[reason[fwd]])))
        for r, (start, *_rest) in enumerate(self.pending):
            c = 2 * len(starts) + r
            line_index[c] = len(lines)
            lines.append((np.concatenate([start[None], line_of(c)]), kk[c], ("codim2", STOP_REASONS[reason[c]])))
        new_pending = [pd for pd in new_pending if pd[4] not in skipped]  # a duplicate's continuations too
        for pd in new_pending:
            pd[4] = line_index.get(pd[4])
        self.pending = new_pending
        # Seeds on a traced curve of their margin are done; so are the seeds just used.
        for k in self.margins:
            idx = np.flatnonzero((self.seed_k == k) & ~self.covered)
            if idx.size:
                self.covered[idx] |= self.on_traced(self.seed_pts[idx], k)
        self.covered[starts] = True


def _unique_codim2(points: list, tol: np.ndarray) -> list:
    out = []
    for p in points:
        if not any(p["type"] == q["type"] and np.all(np.abs(np.asarray(p["point"]) - q["point"]) <= tol)
                   for q in out):
            out.append({"type": p["type"], "point": [float(v) for v in p["point"]], "curve_type": p["curve_type"]})
    return out


__all__ = ["Curve", "TraceResult", "trace_plane", "trace_planes", "STOP_REASONS"]
