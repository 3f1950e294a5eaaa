"""Shared helpers of the figure modules: the atlas call, headless plotting, and saving data.

matplotlib is imported inside :func:`pyplot` only, with the Agg backend, so that importing a figure
module (to list its title) stays cheap and works without a display.
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
from typing import NamedTuple

import numpy as np

TWO_PI = 2.0 * math.pi
G = 9.81
# Colours of the five restitution coefficients of Fig. 7 (and of anything indexed by e).
E_COLOURS = ("#000000", "#1f77b4", "#2ca02c", "#ff7f0e", "#d62728")


STREAM = None  # where Steps writes (None: sys.stderr, looked up when written); ``wedgejax figures`` sets it


class Steps:
    """The progress line of a figure that takes a while: ``steps.step("e = 0.5")`` after each of ``total`` parts.

    Each step writes ``    fig7 [########------------] 4/10 (a) e = 0.7, 12.3 s`` to :data:`STREAM`
    (stderr), the bar of :func:`wedgejax.sweep.progress.bar` and the seconds since the start.
    """

    def __init__(self, name: str, total: int):
        import time

        self.name, self.total, self.done = name, int(total), 0
        self._clock = time.perf_counter
        self.start = self._clock()

    def step(self, what: str = "") -> None:
        import sys

        from wedgejax.sweep.progress import bar

        self.done += 1
        stream = sys.stderr if STREAM is None else STREAM
        text = f"{what}, " if what else ""
        print(f"    {self.name} {bar(self.done, self.total)} {text}{self._clock() - self.start:.1f} s",
              file=stream, flush=True)


def ensure_x64() -> None:
    """Switch JAX to float64: stability is decided near |lambda| = 1 (the CLI does the same)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def pyplot():
    """Return ``matplotlib.pyplot`` on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 130, "font.size": 9, "axes.titlesize": 10,
                         "legend.fontsize": 7.5, "legend.framealpha": 0.85})
    return plt


def save_figure(fig, out_dir: pathlib.Path, stem: str, fmt: str) -> pathlib.Path:
    """Save ``fig`` as ``out_dir/stem.fmt``, close it, and return the path."""
    path = pathlib.Path(out_dir) / f"{stem}.{fmt}"
    fig.savefig(path, format=fmt, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _clean(obj, digits: int):
    """Return ``obj`` made JSON-ready: arrays to lists, floats rounded, NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v, digits) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist(), digits)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if not math.isfinite(x):
            return None
        return float(f"{x:.{digits}g}")
    return obj


def save_json(data: dict, out_dir: pathlib.Path, name: str, digits: int = 10) -> pathlib.Path:
    """Write ``data`` as ``out_dir/name`` (JSON, floats to ``digits`` significant digits)."""
    from wedgejax.sweep.store import atomic_write

    path = pathlib.Path(out_dir) / name
    # Compact: the arrays would otherwise take one line per number.
    with atomic_write(path, "w") as f:
        f.write(json.dumps(_clean(data, digits), separators=(",", ":")) + "\n")
    return path


def save_csv(out_dir: pathlib.Path, name: str, header: list[str], columns: list) -> pathlib.Path:
    """Write equal-length ``columns`` under ``header`` as ``out_dir/name`` (CSV, 12 significant digits)."""
    from wedgejax.sweep.store import atomic_write

    path = pathlib.Path(out_dir) / name
    cols = [np.asarray(c).ravel() for c in columns]
    with atomic_write(path, "w") as f:
        f.write(",".join(header) + "\n")
        for row in zip(*cols):
            f.write(",".join(_cell(v) for v in row) + "\n")
    return path


def _cell(v) -> str:
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    x = float(v)
    return f"{x:.12g}" if math.isfinite(x) else "nan"


# ----------------------------------------------------------------------------------------
# Region masks: run-length encoded rows, so that the data of an atlas stays a small, readable JSON.
# ----------------------------------------------------------------------------------------


def encode_rows(codes: np.ndarray) -> list[str]:
    """Return a 2-D integer array as run-length encoded rows: ``"3*12 0*5 2*40"`` (value*count)."""
    rows = []
    for row in np.asarray(codes, dtype=int):
        change = np.flatnonzero(np.diff(row)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [row.size]])
        rows.append(" ".join(f"{row[s]}*{e - s}" for s, e in zip(starts, ends)))
    return rows


def decode_rows(rows: list[str]) -> np.ndarray:
    """Inverse of :func:`encode_rows`."""
    out = []
    for text in rows:
        row = []
        for token in text.split():
            value, count = token.split("*")
            row.extend([int(value)] * int(count))
        out.append(row)
    return np.asarray(out, dtype=int)


def contour_lines(x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> list[np.ndarray]:
    """Return the boundary curves of a boolean ``mask[i, j]`` over ``x[i], y[j]`` as ``(N, 2)`` arrays.

    The 0.5 level of the mask, by contourpy (matplotlib's contouring engine).
    """
    import contourpy

    z = np.asarray(mask, dtype=float).T  # contourpy wants z[y, x]
    if not (z.min() < 0.5 < z.max()):
        return []
    gen = contourpy.contour_generator(np.asarray(x, float), np.asarray(y, float), z)
    return [np.asarray(line) for line in gen.lines(0.5) if len(line) > 1]


def true_range(values: np.ndarray, mask_along: np.ndarray):
    """Return ``[min, max]`` of ``values`` where ``mask_along`` holds, or ``None`` if it never does."""
    sel = np.asarray(values)[np.asarray(mask_along, dtype=bool)]
    return [float(sel.min()), float(sel.max())] if sel.size else None


# ----------------------------------------------------------------------------------------
# Atlases: ``wedgejax.sweep.sweep`` is the package's atlas function; the figures use it.
# ----------------------------------------------------------------------------------------


class Atlas(NamedTuple):
    """Stability atlas over a (theta, e, amplitude) grid: every field has shape (N_theta, N_e, N_A)."""

    exists: np.ndarray
    stability: np.ndarray
    spectral_radius: np.ndarray
    reason: np.ndarray


def sweep(model: str, n: int, m: int, theta, e, amplitude, omega=TWO_PI, g=G, radius: bool = True) -> Atlas:
    """Return the stability atlas of the (n, m) orbit of ``model`` over the grid ``theta x e x amplitude``.

    :func:`wedgejax.sweep.sweep` does the work (radians and the package's units); the fields are
    returned as NumPy arrays of shape (N_theta, N_e, N_A) (a scalar axis has length 1). With
    ``radius=False`` the spectral radius is not computed (NaN): the same classes, and a kernel that
    compiles and runs faster (no quartic roots).
    """
    from wedgejax.sweep import sweep as package_sweep

    theta, e, amplitude = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (theta, e, amplitude))
    atlas = package_sweep(model, n, m, theta, e, amplitude, omega=omega, g=g, state=False, radius=radius)
    shape = (theta.size, e.size, amplitude.size)
    return Atlas(*(np.asarray(getattr(atlas, k)).reshape(shape)
                   for k in ("exists", "stability", "spectral_radius", "reason")))


CHUNK = 8192  # points per compiled call of the point kernels below: one compilation per kernel


def chunked(kernel, arrays, constants=(), chunk: int = CHUNK):
    """Return ``kernel(*arrays_chunk, *constants)`` over the broadcast ``arrays``, or None for no points.

    :func:`wedgejax.batch.apply` does the work, in padded chunks of ``chunk`` points: every call has
    the same shape, so a kernel compiles once however many points a figure asks for (a grid, then
    the points of a traced curve). Outputs are NumPy arrays of the points' shape.
    """
    from wedgejax.batch import apply

    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    shape = arrays[0].shape
    flat = [a.ravel() for a in arrays]
    if flat[0].size == 0:
        return None
    out = apply(kernel, flat, constants, chunk=chunk)
    return tuple(np.asarray(v).reshape(shape + np.shape(v)[1:]) for v in out)


@functools.cache
def _square_kernel(model: str, period_one: bool):
    """Return the compiled square-wedge kernel of the period-one or period-two orbits, ``n`` and ``m`` traced.

    With ``rho = 1`` the orbit depends on ``(n, m)`` through arithmetic only (:func:`wedgejax.orbits.square_orbit`)
    and the return map on the period alone: Fig. 8's five panels take two programs, not five.
    """
    import jax

    from wedgejax.multipliers import orbit_stability
    from wedgejax.orbits import square_orbit

    def point(e, amplitude, n, m, omega, g):
        orbit = square_orbit(n, m, e, amplitude, omega, g, model=model, period_one=period_one)
        mult = orbit_stability(orbit)
        exists = orbit.exists & jax.numpy.isfinite(mult.spectral_radius)
        return exists, mult.stability, mult.spectral_radius, orbit.reason

    return jax.jit(jax.vmap(point, (0, 0, None, None, None, None)))


def square_points(model: str, n: int, m: int, e, amplitude, omega=TWO_PI, g=G) -> Atlas:
    """Return the class of the square wedge's (n, m) orbit (theta = 45 deg, rho = 1) at points ``(e[i], amplitude[i])``.

    Fig. 8 is the square wedge with ``rho = 1`` (38); the general rotational sweep at theta = 45 deg
    instead solves (52) for rho, which where the rho = 1 orbit does not exist can land on another
    orbit family (e.g. (3, 1) with rho = 3, whose flight times are those of (3, 2)). ``model`` is
    ``"rotational"`` (amplitude in rad) or ``"linear"`` (the cartoon of Fig. 5, metres).
    """
    n, m = int(n), int(m)
    kernel = _square_kernel(model, n == 2 * m - 1)
    return Atlas(*chunked(kernel, (e, amplitude), (float(n), float(m), float(omega), float(g))))


# ----------------------------------------------------------------------------------------
# Traced boundaries (wedgejax.continuation.trace_plane, issue 5), drawn over the grids.
# ----------------------------------------------------------------------------------------


def traced_stable_boundaries(model: str, n: int, m: int, x: str, x_range, y: str, y_range, fixed: dict, classify,
                             side: float = 1e-7, coarse=(24, 24)):
    """Return the traced boundaries of the stable set: ``[{"type", "points" (N, 2)}]`` in package units.

    :func:`wedgejax.continuation.trace_plane` traces every zero set of the fold, flip,
    Neimark-Sacker and existence margins; only the pieces with the stable set on exactly one side
    bound the stable region. ``classify(x, y) -> stable`` (bool arrays) is evaluated a distance
    ``side`` (a fraction of the plane's span) on both sides of each traced point along the curve's
    normal.
    """
    return traced_stable_boundaries_planes(model, n, m, x, x_range, y, y_range, [fixed], [classify], side, coarse)[0]


def traced_stable_boundaries_planes(model: str, n: int, m: int, x: str, x_range, y: str, y_range, fixed: list,
                                    classify: list | None, side: float = 1e-7, coarse=(24, 24)) -> list:
    """Return :func:`traced_stable_boundaries` of each plane ``fixed[i]`` (classified by ``classify[i]``).

    The planes are traced together (:func:`wedgejax.continuation.trace_planes`: one kernel call per
    continuation step for all of them), which is what makes Fig. 7's ten planes affordable.
    ``classify=None`` classifies by the continuation's own compiled scan
    (:func:`wedgejax.boundary.evaluate`: the class :func:`wedgejax.family.analyse` of ``model``
    gives), so that no other program is compiled for it.
    """
    from wedgejax.continuation import trace_planes

    results = trace_planes(model, n, m, x=x, x_range=x_range, y=y, y_range=y_range, fixed=fixed, coarse=coarse)
    if classify is None:
        classify = [_scan_classifier(model, n, m, x, y, f) for f in fixed]
    return [_stable_pieces(r, x_range, y_range, c, side) for r, c in zip(results, classify)]


def _scan_classifier(model: str, n: int, m: int, x: str, y: str, fixed: dict):
    """Return ``classify(x, y) -> stable`` by :func:`wedgejax.boundary.evaluate` in the plane's frame.

    The frame has origin 0 and unit axes, so its points are ``(x, y)`` exactly (every product is by
    1 or 0): the class is that of :func:`wedgejax.family.analyse` at the given parameters.
    """
    from wedgejax import boundary

    frame = boundary.plane_frame(x, y, (0.0, 0.0), (1.0, 1.0), boundary.make_point(**fixed, omega=TWO_PI, g=G))

    def classify(xv, yv):
        u = np.stack([np.asarray(xv, float).ravel(), np.asarray(yv, float).ravel()], -1)
        return boundary.evaluate(model, n, m, frame, u)[2] == 0

    return classify


def _stable_pieces(result, x_range, y_range, classify, side: float) -> list:
    """Return the pieces of ``result``'s curves with the stable set on exactly one side (see above)."""
    span = np.array([x_range[1] - x_range[0], y_range[1] - y_range[0]], dtype=float)
    curves = [c for c in result.curves if len(c.points) >= 2]
    if not curves:
        return []
    probes, owners = [], []
    for c in curves:
        u = np.asarray(c.points, float) / span  # the unit square, where steps are measured
        tangent = np.gradient(u, axis=0)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], -1)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        probes.append(np.concatenate([(u + side * normal) * span, (u - side * normal) * span]))
        owners.append(len(u))
    pts = np.concatenate(probes)
    stable = np.asarray(classify(pts[:, 0], pts[:, 1]), dtype=bool)
    out, start = [], 0
    for c, count in zip(curves, owners):
        plus, minus = stable[start:start + count], stable[start + count:start + 2 * count]
        start += 2 * count
        keep = plus != minus
        # Split the curve into runs of kept points.
        edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= 2:
                out.append({"type": c.type, "points": np.asarray(c.points, float)[a:b]})
    return out


def square_sweep(model: str, n: int, m: int, e, amplitude, omega=TWO_PI, g=G) -> Atlas:
    """Return :func:`square_points` over the grid ``e x amplitude``: fields of shape (1, N_e, N_A)."""
    ee, aa = np.meshgrid(np.atleast_1d(e), np.atleast_1d(amplitude), indexing="ij")
    return Atlas(*(v[None] for v in square_points(model, n, m, ee, aa, omega, g)))


def degrees(x):
    return np.rad2deg(np.asarray(x, dtype=float))
