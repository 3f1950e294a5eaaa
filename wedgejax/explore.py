"""``wedgejax explore``: an interactive stability explorer in one matplotlib window.

Panels: the **atlas** (the stability class, or the spectral radius, of one (n, m) orbit over
(theta, A) at the current e, with its boundaries typed by colour: fold, flip, Neimark-Sacker,
existence), the **orbit** at the clicked point (the ball's parabolas and the driven edges, as in
Fig. 3), its **multipliers** on the unit circle, the **decay** of a perturbation beside the
predicted ``rho^k``, and (on request) the **basin** of the orbit in a (phase, V_n) slice.
Observations (the stable intervals that ``wedgejax calibrate`` reads, or measured stable and
unstable points) are drawn on the atlas as in the paper's Fig. 10, and can be calibrated.

Numerics and drawing are kept apart. The numerics are small pure functions of this module
(:func:`compute_atlas`, :func:`typed_boundaries`, :func:`orbit_picture`, :func:`basin_slice`,
:func:`read_observations`) over the library: :func:`wedgejax.sweep.map_grid` (the package's batch
evaluator, compiled once per orbit and grid size: ``e``, ``omega`` and ``g`` are traced constants,
the window is data, so zooming, panning and moving the e slider never recompile),
:func:`wedgejax.family.analyse`, :mod:`wedgejax.boundary` margins, :mod:`wedgejax.simulate` and
:mod:`wedgejax.basins`. The :class:`Explorer` draws them with matplotlib widgets only (any
interactive backend, or Jupyter with ipympl); matplotlib is imported inside the functions that
draw. With an interactive backend every computation runs on one worker thread and a canvas timer
polls it, so the window stays responsive and shows the progress of an atlas; headless (Agg) the
computations run inline, which is what ``--snapshot`` and the tests use.

Units in the window: degrees for theta and for the amplitude of the rotational models, metres for
the linear ones (as on the command line); radians inside.
"""

from __future__ import annotations

import functools
import math
import pathlib
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from . import registry
from .observations import Observations, read_observations  # noqa: F401 (public here too)

# Stability classes (wedgejax.multipliers.Stability order: stable, marginal, unstable, none).
CLASS_COLOURS = ("#8fd18f", "#f2d16b", "#d4d4d4", "#6b6b6b")
CLASS_NAMES = ("stable", "marginal", "unstable", "no orbit")
BOUNDARY_COLOURS = {"fold": "#1f4fd1", "flip": "#d62728", "neimark-sacker": "#9b30c8", "existence": "#000000",
                    "other": "#ff7f0e"}
BOUNDARY_NAMES = {"fold": "fold or branch point (+1)", "flip": "flip (−1)", "neimark-sacker": "Neimark–Sacker",
                  "existence": "existence", "other": "untyped"}
# The wedge billiards of wedgejax.family (the bouncing ball has no wedge to draw).
WEDGE_MODELS = ("rotational", "linear", "square", "exact")
ORBITS = ((1, 1), (3, 2), (5, 3), (2, 1), (3, 1))
DEFAULT_WINDOWS = {"deg": ((5.0, 60.0), (0.1, 45.0)), "m": ((5.0, 60.0), (0.001, 1.0))}
THETA_LIMITS = (0.05, 89.95)  # deg: the open interval (0, 90) of the wedge
CHUNK = 4096  # points per compiled call of an atlas: small enough for a progress bar, large enough to be fast
DECAY_PERIODS = 40
DECAY_SIZE = 1e-6
BASIN_SHAPE = (31, 41)  # (V_n offsets, phase offsets)
BASIN_RANGES = ((-0.15, 0.15), (-1.5, 1.5))  # |V_n*| units, rad (the defaults of `wedgejax basins`)
BASIN_IMPACTS = 200
CALIBRATION_RANGES = {"deg": (0.1, 45.0), "m": (0.001, 2.0)}  # those of `wedgejax calibrate`


def amplitude_unit(model: str) -> str:
    """Return the window's unit of the amplitude of ``model``: ``"deg"`` or ``"m"`` (the command line's)."""
    return registry.get(model).cli_amplitude_unit


def to_internal(model: str, amplitude):
    """Return an amplitude in the window's unit (deg or m) in the package's unit (rad or m)."""
    a = np.asarray(amplitude, dtype=float)
    return np.deg2rad(a) if amplitude_unit(model) == "deg" else a


# ----------------------------------------------------------------------------------------
# The atlas: one compiled point function per orbit, evaluated by the package's batch evaluator.
# ----------------------------------------------------------------------------------------


class View(NamedTuple):
    """What the atlas shows: the orbit, ``e``, the window (theta [deg], A [deg or m]) and the resolution."""

    model: str
    n: int
    m: int
    e: float
    theta: tuple  # (lo, hi) deg
    amplitude: tuple  # (lo, hi) in amplitude_unit(model)
    resolution: tuple  # (N_theta, N_A)
    omega: float = 2.0 * math.pi
    g: float = 9.81


class AtlasData(NamedTuple):
    """The atlas of a :class:`View`: per-point arrays of shape ``(N_theta, N_A)``.

    ``theta`` [deg] and ``amplitude`` [deg or m] are the grid's axes (inclusive of the window's
    ends); ``exists``, ``reason`` (Reason codes), ``stability`` (Stability codes),
    ``spectral_radius`` (NaN where no orbit), ``margins`` ``(N_theta, N_A, 4)``: the fold, flip,
    Neimark-Sacker and existence test functions of :mod:`wedgejax.boundary` (positive on the stable
    side); ``run``: what :func:`wedgejax.sweep.map_grid` reports (seconds, ``compile_seconds`` = 0
    when the compiled function was reused).
    """

    view: View
    theta: np.ndarray
    amplitude: np.ndarray
    exists: np.ndarray
    reason: np.ndarray
    stability: np.ndarray
    spectral_radius: np.ndarray
    margins: np.ndarray
    run: dict


def clamp_window(model: str, theta, amplitude) -> tuple[tuple, tuple]:
    """Return the window cut to where the model is defined: theta in (0, 90) deg, A >= 0."""
    t0, t1 = sorted(float(v) for v in theta)
    a0, a1 = sorted(float(v) for v in amplitude)
    t0, t1 = max(t0, THETA_LIMITS[0]), min(t1, THETA_LIMITS[1])
    if t1 <= t0:
        t0, t1 = THETA_LIMITS
    a0 = max(a0, 0.0)
    if a1 <= a0:
        a1 = a0 + (1.0 if amplitude_unit(model) == "deg" else 0.01)
    return (t0, t1), (a0, a1)


def view_axes(view: View) -> tuple[np.ndarray, np.ndarray]:
    """Return the grid axes of ``view``: theta [deg] and amplitude [deg or m], endpoints included."""
    nt, na = (int(r) for r in view.resolution)
    return np.linspace(*view.theta, nt), np.linspace(*view.amplitude, na)


def _map_grid():
    """Return :func:`wedgejax.sweep.map_grid`, the package's batch evaluator over a grid."""
    from .sweep import map_grid

    return map_grid


@functools.cache
def _atlas_point(model: str, n: int, m: int):
    """Return the per-point function of an atlas (one object per orbit: its compilation is reused)."""
    from .boundary import Point, margins_of
    from .family import analyse

    def point(theta, amplitude, e, omega, g):
        a = analyse(model, n, m, theta, e, amplitude, omega, g)
        margins = margins_of(model, n, m, Point(theta, e, amplitude, omega, g), a.stability_detail.polynomial)
        return {"exists": a.exists, "reason": a.reason.astype("int8"), "stability": a.stability.astype("int8"),
                "spectral_radius": a.spectral_radius, "margins": margins}

    return point


def compute_atlas(view: View, progress=None) -> AtlasData:
    """Return the :class:`AtlasData` of ``view``: :func:`wedgejax.family.analyse` at every grid point.

    The orbit's closed form (37)-(58), its exact Jacobian, the Schur-Cohn class and the boundary
    margins, by :func:`wedgejax.sweep.map_grid` in chunks of :data:`CHUNK` points. ``progress``:
    a callable ``progress(done, total)`` called after every chunk, or None.
    """
    theta, amplitude = view_axes(view)
    results, run = _map_grid()(_atlas_point(view.model, int(view.n), int(view.m)),
                            (np.deg2rad(theta), to_internal(view.model, amplitude)),
                            (float(view.e), float(view.omega), float(view.g)), chunk_size=CHUNK,
                            progress=progress if callable(progress) else False,
                            label=f"{view.model} ({view.n}, {view.m})")
    return AtlasData(view, theta, amplitude, results["exists"], results["reason"], results["stability"],
                     results["spectral_radius"], results["margins"], run)


def _edge_type(atlas: AtlasData, a: tuple, b: tuple) -> str:
    """Return the type of the class change between neighbouring grid points ``a`` and ``b``."""
    from .boundary import MARGINS

    if atlas.exists[a] != atlas.exists[b]:
        return "existence"
    ma, mb = atlas.margins[a][:3], atlas.margins[b][:3]
    crossed = np.isfinite(ma) & np.isfinite(mb) & ((ma > 0) != (mb > 0))
    if not np.any(crossed):
        return "other"
    # Several margins may change sign in one cell: the one nearest zero crosses first.
    size = np.where(crossed, np.minimum(np.abs(ma), np.abs(mb)) / (np.abs(ma) + np.abs(mb)), np.inf)
    return MARGINS[int(np.argmin(size))]


def typed_boundaries(atlas: AtlasData) -> list[dict]:
    """Return the boundary of the stable set of ``atlas`` as typed polylines.

    The 0.5 level of the stable mask (:func:`wedgejax.figures._common.contour_lines`, contourpy)
    passes through the midpoints of the grid edges where the class changes; each piece is typed by
    what changes there: ``existence`` where the orbit stops existing, else the margin of
    :mod:`wedgejax.boundary` that changes sign (``fold``: a multiplier through +1, ``flip``: through
    -1, ``neimark-sacker``: a complex pair through the circle), or ``other`` where no margin is finite
    on both sides (e = 1, whose Neimark-Sacker margin is undefined). Returns ``[{"type", "points"
    (N, 2)}]`` in (theta [deg], A [deg or m]), a polyline per run of one type; accurate to the grid's cell.
    """
    from .figures._common import contour_lines

    stable = atlas.stability == 0
    th, amp = atlas.theta, atlas.amplitude
    if th.size < 2 or amp.size < 2:
        return []
    dt, da = th[1] - th[0], amp[1] - amp[0]
    out = []
    for line in contour_lines(th, amp, stable):
        fi, fj = (line[:, 0] - th[0]) / dt, (line[:, 1] - amp[0]) / da
        types = []
        for x, y in zip(fi, fj):
            # A vertex halfway along theta lies between (i, j) and (i + 1, j); else between (i, j) and (i, j + 1).
            if abs(x - round(x)) > abs(y - round(y)):
                i, j = int(np.clip(np.floor(x), 0, th.size - 2)), int(np.clip(round(y), 0, amp.size - 1))
                types.append(_edge_type(atlas, (i, j), (i + 1, j)))
            else:
                i, j = int(np.clip(round(x), 0, th.size - 1)), int(np.clip(np.floor(y), 0, amp.size - 2))
                types.append(_edge_type(atlas, (i, j), (i, j + 1)))
        start = 0
        for k in range(1, len(types) + 1):
            if k == len(types) or types[k] != types[start]:
                # Share the end vertex with the next run, so the polyline has no gaps.
                piece = line[start:min(k + 1, len(line))]
                if len(piece) >= 2:
                    out.append({"type": types[start], "points": piece})
                start = k
    return out


def robust_point(atlas: AtlasData) -> tuple[float, float] | None:
    """Return ``(theta [deg], A)`` of the least spectral radius in ``atlas``, or None if no orbit exists there."""
    rho = np.where(atlas.exists, atlas.spectral_radius, np.inf)
    if not np.any(np.isfinite(rho)):
        return None
    i, j = np.unravel_index(int(np.argmin(rho)), rho.shape)
    return float(atlas.theta[i]), float(atlas.amplitude[j])


# ----------------------------------------------------------------------------------------
# One orbit: its picture in the wedge (Fig. 3), multipliers and perturbation decay.
# ----------------------------------------------------------------------------------------


@functools.cache
def _analyse_compiled():
    import jax

    from .family import analyse

    return jax.jit(analyse, static_argnums=(0, 1, 2))


@functools.cache
def _decay_compiled():
    import jax

    from .simulate import decay_distances

    return jax.jit(decay_distances, static_argnames=("periods", "directions"))


class OrbitPicture(NamedTuple):
    """Everything the orbit panels draw for one parameter point.

    ``point``: model, n, m, theta_deg, e, amplitude (window units), omega, g; ``exists``,
    ``reason`` (name), ``stability`` (label), ``spectral_radius``, ``multipliers`` (complex (d,)),
    ``state`` (dict: vr, vn, r, phase), ``flight_times`` [s]; ``paths``: one ``(x, y)`` [m] per
    flight (four: two round trips); ``edges``: the two edges at the impact times ``(F + 1, 2, 2, 2)`` and over
    one drive period ``sweep_edges`` ``(S, 2, 2, 2)`` (:func:`wedgejax.simulate.edge_segments`);
    ``decay``: RMS distance of perturbed starts to the orbit after each period, ``(P,)``;
    ``predicted``: ``decay[j0] rho^(k - j0)`` on the same periods.
    """

    point: dict
    exists: bool
    reason: str
    stability: str
    spectral_radius: float
    multipliers: np.ndarray
    state: dict
    flight_times: np.ndarray
    paths: list
    edges: np.ndarray
    sweep_edges: np.ndarray
    decay: np.ndarray
    predicted: np.ndarray


def orbit_picture(model: str, n: int, m: int, theta_deg: float, e: float, amplitude: float,
                  omega: float = 2.0 * math.pi, g: float = 9.81, samples: int = 80) -> OrbitPicture:
    """Return the :class:`OrbitPicture` of the (n, m) orbit at ``theta_deg`` [deg], ``e``, ``amplitude``.

    The orbit and multipliers are :func:`wedgejax.family.analyse` (what ``wedgejax orbit`` prints);
    the trajectory is :func:`wedgejax.simulate.simulate` from the orbit's state for four flights,
    sampled along each parabola by :func:`~wedgejax.simulate.positions_at`; the decay is
    :func:`~wedgejax.simulate.decay_distances` (8 random directions, size :data:`DECAY_SIZE`).
    All compiled once per orbit (parameters are traced).
    """
    import jax.numpy as jnp

    from .multipliers import LABELS
    from .reasons import Reason
    from .simulate import drive_time, edge_segments, positions_at, prepend, simulate

    if model == "square":
        theta_deg = 45.0  # the cartoon of Fig. 5 is the square wedge whatever theta says
    point = {"model": model, "n": int(n), "m": int(m), "theta_deg": float(theta_deg), "e": float(e),
             "amplitude": float(amplitude), "amplitude_unit": amplitude_unit(model), "omega": float(omega),
             "g": float(g)}
    a = _analyse_compiled()(model, int(n), int(m), jnp.deg2rad(float(theta_deg)), float(e),
                            float(to_internal(model, amplitude)), float(omega), float(g))
    exists = bool(a.exists)
    empty = np.zeros((0, 2, 2, 2))
    state = {k: float(v) for k, v in a.state._asdict().items()}
    common = dict(point=point, exists=exists, reason=Reason(int(a.reason)).name.lower(),
                  stability=LABELS[int(a.stability)], state=state, flight_times=np.asarray(a.flight_times, float))
    if not exists:
        return OrbitPicture(**common, spectral_radius=float("nan"), multipliers=np.zeros(0, complex), paths=[],
                            edges=empty, sweep_edges=empty, decay=np.zeros(0), predicted=np.zeros(0))
    orbit = a.orbit
    flights = 4  # two round trips in the plane (Fig. 3): the second one lies on top of the first
    sim = simulate(orbit.state, orbit.params, flights)
    states, times, edges = prepend(orbit.state, sim)
    times_np = np.asarray(times)
    # Sample each flight on its own, so that the corners at the impacts are drawn exactly.
    frac = np.linspace(0.0, 1.0, samples)
    t = np.concatenate([times_np[j] + frac * (times_np[j + 1] - times_np[j]) for j in range(flights)])
    t[-1] = times_np[-1] * (1 - 1e-12)  # stay on the last flight
    xy = np.asarray(positions_at(states, times, edges, orbit.params, jnp.asarray(t)))
    paths = [(xy[j * samples:(j + 1) * samples, 0], xy[j * samples:(j + 1) * samples, 1]) for j in range(flights)]
    reach = float(np.nanmax(np.hypot(xy[:, 0], xy[:, 1]))) * 1.15
    t0 = float(drive_time(orbit.state, orbit.params))
    at_impacts = np.asarray(edge_segments(orbit.params, jnp.asarray(t0 + times_np), reach))
    period = 2.0 * math.pi / float(omega)
    sweep = np.asarray(edge_segments(orbit.params, jnp.asarray(t0 + np.linspace(0, period, 13)[:-1]), reach))
    rho = float(a.spectral_radius)
    try:
        dist = np.asarray(_decay_compiled()(orbit, DECAY_SIZE, periods=DECAY_PERIODS, directions=8))
    except Exception:  # the orbit is still worth drawing; the decay panel says it is missing
        decay = predicted = np.zeros(0)
    else:
        decay = np.sqrt(np.mean(dist**2, axis=-1))
        j0 = DECAY_PERIODS // 4  # after the faster directions have died out
        predicted = decay[j0 - 1] * rho ** (np.arange(1, DECAY_PERIODS + 1) - j0)
    return OrbitPicture(**common, spectral_radius=rho, multipliers=np.asarray(a.multipliers), paths=paths,
                        edges=at_impacts, sweep_edges=sweep, decay=decay, predicted=predicted)


class BasinData(NamedTuple):
    """Basin of one orbit in the slice (phase offset [rad], V_n offset [|V_n*|]): ``label[i_vn, j_phase]``."""

    phase: np.ndarray
    vn: np.ndarray
    label: np.ndarray
    fractions: dict


def basin_slice(model: str, n: int, m: int, theta_deg: float, e: float, amplitude: float,
                omega: float = 2.0 * math.pi, g: float = 9.81) -> BasinData | None:
    """Return the basin of the orbit in the (phase, V_n) slice through it, or None where no orbit exists.

    :func:`wedgejax.basins.classify` of the starts :func:`~wedgejax.basins.slice_starts` over
    :data:`BASIN_RANGES` (the defaults of ``wedgejax basins``), :data:`BASIN_IMPACTS` impacts, without
    the mirror-orbit label (which would compile a Newton search per orbit).
    """
    import jax.numpy as jnp

    from .basins import classify, fractions, slice_starts

    a = _analyse_compiled()(model, int(n), int(m), jnp.deg2rad(float(theta_deg)), float(e),
                            float(to_internal(model, amplitude)), float(omega), float(g))
    if not bool(a.exists):
        return None
    vn = np.linspace(*BASIN_RANGES[0], BASIN_SHAPE[0])
    phase = np.linspace(*BASIN_RANGES[1], BASIN_SHAPE[1])
    result = classify(slice_starts(a.orbit, "vn", vn, "phase", phase), a.orbit, impacts=BASIN_IMPACTS, mirror=False)
    return BasinData(phase, vn, np.asarray(result.label), fractions(result))


# ----------------------------------------------------------------------------------------
# Observations (Fig. 10) and calibration.
# ----------------------------------------------------------------------------------------


def calibrate_observations(model: str, n: int, m: int, observations: Observations, e0: float = 0.5,
                           omega: float = 2.0 * math.pi, g: float = 9.81, steps: int = 300):
    """Return :func:`wedgejax.optimise.calibrate` on the observations' intervals (window units in).

    The amplitude range searched is that of ``wedgejax calibrate`` (0.1-45 deg, 0.001-2 m).
    """
    from .optimise import calibrate

    items = observations.for_calibration()
    if not items:
        raise ValueError("no stable interval to calibrate on (give intervals, or two stable points at an angle)")
    lo, hi = CALIBRATION_RANGES[amplitude_unit(model)]
    obs = [(math.radians(t), float(to_internal(model, a0)), float(to_internal(model, a1))) for t, a0, a1 in items]
    return calibrate(model, int(n), int(m), obs, e0=min(max(float(e0), 0.05), 0.95),
                     amplitude_range=(float(to_internal(model, lo)), float(to_internal(model, hi))),
                     omega=omega, g=g, steps=steps)


# ----------------------------------------------------------------------------------------
# Running computations off the drawing path.
# ----------------------------------------------------------------------------------------


class _Jobs:
    """One worker thread (or inline, when ``threaded`` is False); the latest request of each name wins."""

    def __init__(self, threaded: bool):
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="wedgejax-explore") if threaded else None
        self.running = {}  # name -> (future, on_done, on_error)
        self.pending = {}  # name -> (fn, on_done, on_error): submitted once the running one is done

    def submit(self, name, fn, on_done, on_error) -> None:
        if self.pool is None:
            try:
                result = fn()
            except Exception as err:  # a failed computation is a message in the window, not a crash
                on_error(err)
                return
            on_done(result)
            return
        if name in self.running:
            self.pending[name] = (fn, on_done, on_error)
        else:
            self.running[name] = (self.pool.submit(fn), on_done, on_error)

    def busy(self, name=None) -> bool:
        return bool(self.running) if name is None else name in self.running

    def poll(self) -> bool:
        """Deliver finished results (on the caller's thread: the GUI's); return True if any."""
        delivered = False
        for name, (future, on_done, on_error) in list(self.running.items()):
            if not future.done():
                continue
            del self.running[name]
            if name in self.pending:  # superseded: start the latest request, drop this result
                fn, done2, err2 = self.pending.pop(name)
                self.running[name] = (self.pool.submit(fn), done2, err2)
                continue
            err = future.exception()
            (on_error(err) if err is not None else on_done(future.result()))
            delivered = True
        return delivered

    def wait(self) -> None:
        while self.running:
            for future, _, _ in list(self.running.values()):
                future.exception()  # waits
            self.poll()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)


# ----------------------------------------------------------------------------------------
# The window.
# ----------------------------------------------------------------------------------------


KEYS = "click: orbit · scroll: zoom · x: export · b: basin · d: class/ρ · a: calibrate · r/h: home"


class Explorer:
    """The stability explorer window (see the module docstring); ``explorer.fig`` is its figure.

    ``model, n, m, e``: the opening orbit and restitution; ``theta`` (deg) and ``amplitude``
    (deg or m) the opening window (default: 5-60 deg by 0.1-45 deg, or 0.001-1 m); ``resolution``:
    grid points per axis (an int or ``(N_theta, N_A)``), kept on zoom so that the atlas is
    recomputed at the new scale; ``observations``: a file or text for :func:`read_observations`;
    ``point``: the opening orbit's ``(theta, A)`` (default: the least spectral radius of the
    atlas); ``threaded``: run computations on a worker thread (default: when the backend is
    interactive); ``export_dir``: where the export writes (default the current directory).
    """

    def __init__(self, model: str = "rotational", n: int = 1, m: int = 1, e: float = 0.5, theta=None,
                 amplitude=None, resolution=160, observations=None, point=None, omega: float = 2.0 * math.pi,
                 g: float = 9.81, threaded: bool | None = None, export_dir=".", fig=None):
        from .params import check_orbit_indices, check_restitution

        if model not in WEDGE_MODELS:
            raise ValueError(f"unknown model {model!r}; the explorer draws the wedges {', '.join(WEDGE_MODELS)}")
        check_orbit_indices(n, m)
        check_restitution(e)
        res = (int(resolution), int(resolution)) if np.ndim(resolution) == 0 else tuple(int(r) for r in resolution)
        if len(res) != 2 or min(res) < 2:
            raise ValueError(f"resolution {resolution}: need at least 2 points per axis")
        default_theta, default_amp = DEFAULT_WINDOWS[amplitude_unit(model)]
        theta, amplitude = clamp_window(model, default_theta if theta is None else theta,
                                        default_amp if amplitude is None else amplitude)
        self.view = View(model, int(n), int(m), float(e), theta, amplitude, res, float(omega), float(g))
        self.home = (theta, amplitude)
        self.observations = None if observations is None else (
            observations if isinstance(observations, Observations) else read_observations(observations, model))
        self.export_dir = pathlib.Path(export_dir)
        self.colour_by = "class"  # or "radius"
        self.atlas: AtlasData | None = None
        self.boundaries: list = []
        self.orbit: OrbitPicture | None = None
        self.basin: BasinData | None = None
        self.calibration = None
        self.selected = point
        self._progress = None
        self._exports = 0
        self._following = False
        self._fig = fig
        self._build(threaded)
        self.refresh(wait=not self.threaded)  # with the worker, the window opens at once and shows progress

    # ---- building ------------------------------------------------------------------------

    def _build(self, threaded) -> None:
        import matplotlib

        if self._fig is None:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=(14.0, 8.5))
        else:
            self.fig = self._fig
        backend = matplotlib.get_backend().lower()
        # Headless canvases draw when saved; drawing them after every change would only cost time.
        self.interactive = backend not in ("agg", "pdf", "ps", "svg", "cairo", "template") and "inline" not in backend
        self.threaded = self.interactive if threaded is None else bool(threaded)
        self.jobs = _Jobs(self.threaded)
        fig = self.fig
        fig.set_facecolor("white")
        self.ax_atlas = fig.add_axes((0.055, 0.30, 0.33, 0.63))
        self.ax_legend = fig.add_axes((0.39, 0.30, 0.10, 0.63))
        self.ax_legend.set_axis_off()
        self.ax_orbit = fig.add_axes((0.545, 0.635, 0.19, 0.295))
        self.ax_basin = fig.add_axes((0.795, 0.635, 0.19, 0.295))
        self.ax_mult = fig.add_axes((0.545, 0.30, 0.19, 0.20))
        self.ax_decay = fig.add_axes((0.795, 0.30, 0.19, 0.20))
        self._build_controls()
        ax = self.ax_atlas
        self.image = ax.imshow(np.zeros((2, 2)), origin="lower", aspect="auto", interpolation="nearest",
                               extent=(*self.view.theta, *self.view.amplitude))
        self.colourbar = None
        self.boundary_lines = []
        self.obs_artists = []
        self.marker, = ax.plot([], [], marker="*", ms=13, color="white", mec="black", mew=1.1, ls="none", zorder=6)
        ax.set_xlim(*self.view.theta)
        ax.set_ylim(*self.view.amplitude)
        ax.set_autoscale_on(False)
        self.busy = ax.text(0.5, 0.5, "", transform=ax.transAxes, ha="center", va="center", fontsize=11,
                            bbox={"boxstyle": "round", "fc": "white", "ec": "0.4", "alpha": 0.9}, zorder=10,
                            visible=False)
        self._draw_observations()
        canvas = fig.canvas
        self._cids = [canvas.mpl_connect("button_press_event", self._on_click),
                      canvas.mpl_connect("scroll_event", self._on_scroll),
                      canvas.mpl_connect("key_press_event", self._on_key),
                      canvas.mpl_connect("draw_event", self._on_draw)]
        ax.callbacks.connect("xlim_changed", self._on_limits)
        ax.callbacks.connect("ylim_changed", self._on_limits)
        self.timer = None
        if self.threaded:
            self.timer = canvas.new_timer(interval=100)
            self.timer.add_callback(self.poll)
            self.timer.start()

    def _build_controls(self) -> None:
        from matplotlib.widgets import Button, RadioButtons, Slider

        fig, view = self.fig, self.view
        self.ax_slider = fig.add_axes((0.09, 0.155, 0.28, 0.03))
        self.slider = Slider(self.ax_slider, r"$e$", 0.0, 1.0, valinit=view.e, valstep=0.01)
        self.slider.on_changed(self._on_e)
        self.ax_model = fig.add_axes((0.43, 0.025, 0.085, 0.17))
        self.ax_model.set_title("model", fontsize=8)
        self.model_radio = RadioButtons(self.ax_model, WEDGE_MODELS, active=WEDGE_MODELS.index(view.model))
        self.model_radio.on_clicked(self._on_model)
        orbits = list(ORBITS) if (view.n, view.m) in ORBITS else [(view.n, view.m), *ORBITS]
        self.orbit_choices = orbits
        self.ax_orbitsel = fig.add_axes((0.525, 0.025, 0.075, 0.17))
        self.ax_orbitsel.set_title("orbit (n, m)", fontsize=8)
        self.orbit_radio = RadioButtons(self.ax_orbitsel, [f"({a}, {b})" for a, b in orbits],
                                        active=orbits.index((view.n, view.m)))
        self.orbit_radio.on_clicked(self._on_orbit)
        self.buttons = {}
        names = (("export", "Export (x)", self.export), ("basin", "Basin (b)", self.compute_basin),
                 ("colour", "Class / ρ (d)", self.toggle_colour), ("calibrate", "Calibrate (a)", self.calibrate),
                 ("home", "Home (h)", self.go_home))
        for k, (key, label, action) in enumerate(names):
            bax = fig.add_axes((0.62 + 0.074 * k, 0.12, 0.068, 0.06))
            button = Button(bax, label)
            button.label.set_fontsize(8)
            button.on_clicked(lambda _event, act=action: act())
            self.buttons[key] = button
        if self.observations is None:
            self.buttons["calibrate"].ax.set_visible(False)
        self.status = fig.text(0.055, 0.085, "", fontsize=8.5, va="top")
        self.help = fig.text(0.62, 0.085, KEYS, fontsize=8, va="top", color="0.3")
        self.controls = [self.ax_slider, self.ax_model, self.ax_orbitsel, self.status, self.help,
                         *(b.ax for b in self.buttons.values())]
        for widget in (self.slider, self.model_radio, self.orbit_radio, *self.buttons.values()):
            widget.drawon = self.interactive  # a headless canvas would redraw the whole figure on every change

    # ---- computations --------------------------------------------------------------------

    def _window(self) -> tuple[tuple, tuple]:
        return clamp_window(self.view.model, self.ax_atlas.get_xlim(), self.ax_atlas.get_ylim())

    def refresh(self, wait: bool = False) -> None:
        """Recompute the atlas if the window, e, model or orbit changed (and the orbit for a new atlas)."""
        theta, amplitude = self._window()
        view = self.view._replace(theta=theta, amplitude=amplitude)
        self.view = view
        if self.atlas is not None and self.atlas.view == view:
            if not self.jobs.busy("atlas"):
                self.busy.set_visible(False)  # back to the drawn view: nothing to compute
        else:
            self._progress = (0, view.resolution[0] * view.resolution[1])
            self._show_busy(f"computing the atlas ({view.resolution[0]} × {view.resolution[1]})…")

            def progress(done, total):
                self._progress = (done, total)

            self.jobs.submit("atlas", lambda: compute_atlas(view, progress), self._atlas_done, self._failed)
        if wait:
            self.wait()

    def poll(self) -> None:
        """Deliver finished computations, show progress and follow the window (the GUI timer calls this)."""
        delivered = self.jobs.poll()
        if self.jobs.busy("atlas") and self._progress:
            done, total = self._progress
            text = f"computing the atlas… {100 * done / max(total, 1):.0f} %"
            if text != self.busy.get_text() or not self.busy.get_visible():  # redraw only on news
                self.busy.set_text(text)
                self.busy.set_visible(True)
                self._redraw()
        elif not self.jobs.busy("atlas"):
            theta, amplitude = self._window()
            if self.atlas is not None and (theta, amplitude) != (self.atlas.view.theta, self.atlas.view.amplitude):
                self.refresh()
        if delivered:
            self._redraw()

    def wait(self) -> None:
        """Block until every requested computation is done and drawn (for scripts and tests)."""
        self.jobs.wait()
        self._redraw()

    def _redraw(self) -> None:
        if self.interactive:
            self.fig.canvas.draw_idle()

    def _failed(self, err) -> None:
        self.busy.set_visible(False)
        self._set_status(f"error: {err}")

    def _show_busy(self, text: str) -> None:
        self.busy.set_text(text)
        self.busy.set_visible(True)
        self._redraw()

    def _atlas_done(self, atlas: AtlasData) -> None:
        theta, amplitude = self._window()
        if atlas.view != self.view._replace(theta=theta, amplitude=amplitude):
            # The view moved on while this was computed (a queued request is dropped when its own view
            # comes back): compute the current one instead of drawing a stale atlas.
            self.refresh()
            return
        self.atlas = atlas
        self.boundaries = typed_boundaries(atlas)
        self.busy.set_visible(False)
        self._draw_atlas()
        if self.selected is None:
            self.selected = robust_point(atlas)
        if self.selected is not None and (self.orbit is None or self._orbit_stale()):
            self.select(*self.selected)
        self._set_status()

    def _orbit_stale(self) -> bool:
        p, v = self.orbit.point, self.view
        return (p["model"], p["n"], p["m"], p["e"]) != (v.model, v.n, v.m, v.e)

    def select(self, theta_deg: float, amplitude: float) -> None:
        """Show the orbit at ``(theta [deg], A)`` (what a click on the atlas does)."""
        self.selected = (float(theta_deg), float(amplitude))
        self.marker.set_data([theta_deg], [amplitude])
        v = self.view
        self.basin = None
        self._clear_basin()
        self.jobs.submit("orbit", lambda: orbit_picture(v.model, v.n, v.m, theta_deg, v.e, amplitude, v.omega, v.g),
                         self._orbit_done, self._failed)

    def _orbit_done(self, picture: OrbitPicture) -> None:
        self.orbit = picture
        self._draw_orbit()
        self._set_status()

    def compute_basin(self) -> None:
        """Compute and draw the basin of the selected orbit (button or key ``b``)."""
        if self.selected is None:
            return
        v, (theta, amp) = self.view, self.selected
        self._set_status("computing the basin…")
        self.jobs.submit("basin", lambda: basin_slice(v.model, v.n, v.m, theta, v.e, amp, v.omega, v.g),
                         self._basin_done, self._failed)

    def _basin_done(self, basin) -> None:
        self.basin = basin
        self._draw_basin()
        self._set_status()

    def calibrate(self) -> None:
        """Fit e to the observations (:func:`calibrate_observations`) and move the e slider there."""
        if self.observations is None:
            self._set_status("no observations to calibrate on: start with --observations FILE")
            return
        v = self.view
        self._set_status("calibrating e on the observations…")
        self.jobs.submit("calibrate", lambda: calibrate_observations(v.model, v.n, v.m, self.observations, v.e,
                                                                     v.omega, v.g), self._calibrated, self._failed)

    def _calibrated(self, result) -> None:
        self.calibration = result
        self.slider.set_val(round(float(result.e), 4))  # recomputes the atlas at the fitted e
        self._set_status()

    # ---- events --------------------------------------------------------------------------

    def _toolbar_active(self) -> bool:
        toolbar = getattr(self.fig.canvas, "toolbar", None)
        return bool(toolbar is not None and getattr(toolbar, "mode", ""))

    def _on_click(self, event) -> None:
        if event.inaxes is not self.ax_atlas or event.button != 1 or self._toolbar_active():
            return
        if event.xdata is None or event.ydata is None:
            return
        self.select(float(event.xdata), float(event.ydata))
        self._redraw()

    def _on_draw(self, _event) -> None:
        # Without the worker's timer, follow a window the toolbar's zoom or pan changed when it redraws.
        if not self.threaded and not self._following:
            self._following = True
            try:
                self.poll()
            finally:
                self._following = False

    def _on_scroll(self, event) -> None:
        """Zoom about the cursor: in by 1.5 per step up, out per step down; the atlas is recomputed."""
        if event.inaxes is not self.ax_atlas or event.xdata is None:
            return
        factor = 1.5 ** (-float(event.step))
        x0, x1 = self.ax_atlas.get_xlim()
        y0, y1 = self.ax_atlas.get_ylim()
        x, y = event.xdata, event.ydata
        self.zoom_to((x - (x - x0) * factor, x + (x1 - x) * factor), (y - (y - y0) * factor, y + (y1 - y) * factor))

    def zoom_to(self, theta, amplitude) -> None:
        """Show the window ``theta`` [deg] x ``amplitude`` and recompute the atlas at its resolution."""
        theta, amplitude = clamp_window(self.view.model, theta, amplitude)
        self.ax_atlas.set_xlim(*theta)
        self.ax_atlas.set_ylim(*amplitude)
        self.refresh()

    def go_home(self) -> None:
        """Return to the opening window."""
        self.zoom_to(*self.home)

    def _on_limits(self, _ax) -> None:
        # The toolbar's zoom and pan set the limits; the timer (or refresh) recomputes once both are set.
        if not self.threaded or self.atlas is None:
            return
        if self._window() != (self.atlas.view.theta, self.atlas.view.amplitude):
            self._show_busy("computing the atlas…")

    def _on_key(self, event) -> None:
        actions = {"x": self.export, "b": self.compute_basin, "d": self.toggle_colour, "a": self.calibrate,
                   "h": self.go_home, "r": self.go_home}
        if event.key in actions:
            actions[event.key]()

    def _on_e(self, value) -> None:
        self.view = self.view._replace(e=float(value))
        self.refresh()

    def _on_model(self, label) -> None:
        if label == self.view.model:
            return
        new_unit, old_unit = amplitude_unit(label), amplitude_unit(self.view.model)
        self.view = self.view._replace(model=label)
        self.selected = None
        if new_unit != old_unit:
            self.home = DEFAULT_WINDOWS[new_unit]
            self.ax_atlas.set_ylim(*self.home[1])
            self.ax_atlas.set_xlim(*self.home[0])
        self.refresh()

    def _on_orbit(self, label) -> None:
        n, m = self.orbit_choices[[f"({a}, {b})" for a, b in self.orbit_choices].index(label)]
        self.view = self.view._replace(n=n, m=m)
        self.selected = None
        self.refresh()

    def toggle_colour(self) -> None:
        """Colour the atlas by class or by spectral radius (button or key ``d``)."""
        self.colour_by = "radius" if self.colour_by == "class" else "class"
        if self.atlas is not None:
            self._draw_atlas()
            self._redraw()

    # ---- drawing -------------------------------------------------------------------------

    def _set_status(self, text: str | None = None) -> None:
        if text is None:
            v = self.view
            text = (f"{v.model} ({v.n}, {v.m}), e = {v.e:.3g}; window θ {v.theta[0]:.4g}–{v.theta[1]:.4g}°, "
                    f"A {v.amplitude[0]:.4g}–{v.amplitude[1]:.4g} {amplitude_unit(v.model)}")
            if self.atlas is not None:
                run = self.atlas.run
                text += f"\natlas {run['points']} points in {run['seconds']:.2g} s"
                compiled = run["compile_seconds"]
                text += f" (compiled in {compiled:.2g} s)" if compiled else " (no recompile)"
            if self.calibration is not None:
                text += f"\ncalibrated e = {self.calibration.e:.4f} (loss {self.calibration.loss:.2g})"
        self.status.set_text(text)
        self._redraw()

    def _amp_label(self) -> str:
        unit = "deg" if amplitude_unit(self.view.model) == "deg" else "m"
        return rf"vibration amplitude $A$ [{unit}]"

    def _draw_atlas(self) -> None:
        from matplotlib.colors import ListedColormap
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        atlas, ax = self.atlas, self.ax_atlas
        v = atlas.view
        th, amp = atlas.theta, atlas.amplitude
        dt, da = (th[1] - th[0]) / 2, (amp[1] - amp[0]) / 2
        if self.colour_by == "class":
            self.image.set_data(atlas.stability.T.astype(float))
            self.image.set_cmap(ListedColormap(CLASS_COLOURS))
            self.image.set_clim(-0.5, 3.5)
        else:
            rho = np.where(atlas.exists, atlas.spectral_radius, np.nan).T
            self.image.set_data(np.ma.masked_invalid(rho))
            self.image.set_cmap(_radius_cmap())
            self.image.set_clim(*radius_limits(rho))
        self.image.set_extent((th[0] - dt, th[-1] + dt, amp[0] - da, amp[-1] + da))
        ax.set_xlim(*v.theta)
        ax.set_ylim(*v.amplitude)
        for line in self.boundary_lines:
            line.remove()
        self.boundary_lines = []
        from matplotlib.collections import LineCollection

        for b in self.boundaries:
            lc = LineCollection([b["points"]], colors=BOUNDARY_COLOURS[b["type"]], linewidths=1.8, zorder=3)
            ax.add_collection(lc, autolim=False)
            self.boundary_lines.append(lc)
        ax.set_xlabel(r"impact angle $\theta$ [deg]")
        ax.set_ylabel(self._amp_label())
        ax.set_title(f"{v.model} $({v.n},\\,{v.m})$ orbit, $e = {v.e:.3g}$", fontsize=10)
        # Legend in its own axes beside the atlas: it never covers the data.
        lg = self.ax_legend
        lg.clear()
        lg.set_axis_off()
        if self.colourbar is not None:
            self.colourbar.remove()
            self.colourbar = None
        handles = []
        if self.colour_by == "class":
            present = set(np.unique(atlas.stability).tolist())
            handles += [Patch(fc=CLASS_COLOURS[c], ec="0.5", label=CLASS_NAMES[c]) for c in range(4) if c in present]
        types = []
        for b in self.boundaries:
            if b["type"] not in types:
                types.append(b["type"])
        handles += [Line2D([], [], color=BOUNDARY_COLOURS[t], lw=1.8, label=BOUNDARY_NAMES.get(t, t)) for t in
                    sorted(types, key=list(BOUNDARY_COLOURS).index)]
        handles.append(Line2D([], [], marker="*", ms=10, color="white", mec="black", ls="none", label="orbit shown"))
        if self.observations is not None:
            handles += self._observation_handles()
        lg.legend(handles=handles, loc="upper left", fontsize=7.5, frameon=False, borderaxespad=0.0,
                  title="stable-set boundary" if self.colour_by == "radius" else None, title_fontsize=7.5)
        if self.colour_by == "radius":
            cax = self.fig.add_axes((0.40, 0.30, 0.012, 0.30))
            self.colourbar = self.fig.colorbar(self.image, cax=cax)
            self.colourbar.set_label(r"spectral radius $\rho$", fontsize=8)
            self.colourbar.ax.tick_params(labelsize=7)

    def _observation_handles(self):
        from matplotlib.lines import Line2D

        obs, handles = self.observations, []
        if np.any(obs.stable):
            handles.append(Line2D([], [], marker="o", ms=5, mfc="white", mec="black", ls="none",
                                  label="observed stable"))
        if np.any(~obs.stable):
            handles.append(Line2D([], [], marker="x", ms=5, color="#b2182b", mew=1.4, ls="none",
                                  label="observed unstable"))
        if obs.intervals:
            handles.append(Line2D([], [], color="black", lw=1.0, marker="_", ms=7, label="observed interval"))
        return handles

    def _draw_observations(self) -> None:
        obs, ax = self.observations, self.ax_atlas
        if obs is None:
            return
        pts = obs.points
        if len(pts):
            s = obs.stable
            self.obs_artists += ax.plot(pts[s, 0], pts[s, 1], "o", ms=4.5, mfc="white", mec="black", mew=0.8,
                                        ls="none", zorder=5)
            self.obs_artists += ax.plot(pts[~s, 0], pts[~s, 1], "x", ms=4.5, color="#b2182b", mew=1.3, ls="none",
                                        zorder=5)
        for t, lo, hi in obs.intervals:
            self.obs_artists += ax.plot([t, t], [lo, hi], color="black", lw=1.0, marker="_", ms=7, zorder=5)

    def _draw_orbit(self) -> None:
        p = self.orbit
        ax = self.ax_orbit
        ax.clear()
        pt = p.point
        unit = "°" if pt["amplitude_unit"] == "deg" else " m"
        head = f"$\\theta = {pt['theta_deg']:.4g}°$, $A = {pt['amplitude']:.4g}${unit}"
        if not p.exists:
            from .reasons import Reason

            ax.text(0.5, 0.5, f"no orbit here:\n{Reason[p.reason.upper()].text}", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8.5, wrap=True)
            ax.set_title(head, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
            for other in (self.ax_mult, self.ax_decay):
                other.clear()
                other.set_axis_off()
            return
        for seg in p.sweep_edges:
            for edge in seg:
                ax.plot(edge[:, 0], edge[:, 1], color="0.75", lw=0.6, zorder=1)
        for j, (x, y) in enumerate(p.paths):
            colour = ("#1f77b4", "#d62728")[j % 2]
            first = j < 2
            ax.plot(x, y, color=colour, lw=1.6 if first else 0.9, ls="-" if first else "--", zorder=3,
                    label=("right → left", "left → right")[j] if first else None)
            ax.plot(x[:1], y[:1], "o", color="black", ms=3, zorder=4)
        for j, seg in enumerate(p.edges[:len(p.paths)]):
            edge = seg[j % 2]  # the edge the ball leaves from at impact j, where the drive puts it then
            ax.plot(edge[:, 0], edge[:, 1], color="0.2", lw=2.2, zorder=2, label="edges at impacts" if j == 0 else None)
        ax.plot([], [], color="0.75", lw=0.8, label="edges over a period")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(r"$x$ [m]")
        ax.set_ylabel(r"height $y$ [m]")
        ax.set_title(f"orbit, {head}: {p.stability}", fontsize=9)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=2, fontsize=7, frameon=False)
        ax.tick_params(labelsize=7)
        # Multipliers on the unit circle.
        am = self.ax_mult
        am.clear()
        am.set_axis_on()
        phi = np.linspace(0, 2 * np.pi, 200)
        am.plot(np.cos(phi), np.sin(phi), color="0.5", lw=0.8)
        am.axhline(0, color="0.85", lw=0.6)
        am.axvline(0, color="0.85", lw=0.6)
        z = p.multipliers
        am.plot(z.real, z.imag, "o", color="#d62728" if p.spectral_radius >= 1 else "#2ca02c", ms=5, mec="black",
                mew=0.5)
        lim = max(1.15, 1.1 * float(np.max(np.abs(z))) if z.size else 1.15)
        am.set_xlim(-lim, lim)
        am.set_ylim(-lim, lim)
        am.set_aspect("equal", adjustable="box")
        am.set_xlabel(r"Re $\lambda$", fontsize=8)
        am.set_ylabel(r"Im $\lambda$", fontsize=8)
        am.set_title(f"multipliers, $\\rho = {p.spectral_radius:.4g}$", fontsize=9)
        am.tick_params(labelsize=7)
        # Perturbation decay beside rho^k.
        ad = self.ax_decay
        ad.clear()
        ad.set_axis_on()
        if not p.decay.size:
            ad.text(0.5, 0.5, "perturbation decay unavailable", ha="center", va="center", transform=ad.transAxes,
                    fontsize=8.5, color="0.4")
            return
        k = np.arange(1, p.decay.size + 1)
        ok = np.isfinite(p.decay) & (p.decay > 0)
        ad.semilogy(k[ok], p.decay[ok], "o", ms=3, color="#1f77b4", label="simulated perturbation")
        ad.semilogy(k, p.predicted, "-", color="black", lw=1.0, label=r"predicted $\propto\rho^k$")
        ad.set_xlabel(f"periods $k$ ({p.flight_times.size} impact{'s' if p.flight_times.size > 1 else ''} each)",
                      fontsize=8)
        ad.set_ylabel("RMS distance to the orbit", fontsize=8)
        ad.set_title("perturbation decay", fontsize=9)
        ad.legend(fontsize=7, loc="best", frameon=False)
        ad.tick_params(labelsize=7)

    def _clear_basin(self) -> None:
        ab = self.ax_basin
        ab.clear()
        ab.set_xticks([])
        ab.set_yticks([])
        ab.text(0.5, 0.5, "basin: press b\nor the Basin button", ha="center", va="center", transform=ab.transAxes,
                fontsize=8.5, color="0.4")

    def _draw_basin(self) -> None:
        from matplotlib.colors import ListedColormap
        from matplotlib.patches import Patch

        from .basins import LABELS
        from .figures.basins import COLOURS

        ab = self.ax_basin
        ab.clear()
        b = self.basin
        if b is None:
            self._clear_basin()
            return
        dx, dy = (b.phase[1] - b.phase[0]) / 2, (b.vn[1] - b.vn[0]) / 2
        ab.imshow(b.label, origin="lower", aspect="auto", interpolation="nearest", cmap=ListedColormap(COLOURS),
                  vmin=-0.5, vmax=len(COLOURS) - 0.5, extent=(b.phase[0] - dx, b.phase[-1] + dx, b.vn[0] - dy,
                                                              b.vn[-1] + dy))
        ab.plot([0], [0], "+", color="black", ms=9, mew=1.4)
        ab.set_xlabel(r"phase offset [rad]", fontsize=8)
        ab.set_ylabel(r"$V_n$ offset [$|V_n^*|$]", fontsize=8)
        ab.set_title(f"basin ({BASIN_IMPACTS} impacts)", fontsize=9)
        present = sorted(set(b.label.ravel().tolist()))
        ab.legend(handles=[Patch(color=COLOURS[c], label=LABELS[c].replace("_", " ")) for c in present],
                  loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=3, fontsize=7, frameon=False)
        ab.tick_params(labelsize=7)

    # ---- export --------------------------------------------------------------------------

    def save_view(self, path, dpi=None) -> pathlib.Path:
        """Write the panels (without the controls) to ``path``, cropped to what is drawn."""
        self.wait()
        hidden = [c for c in self.controls if c.get_visible()]
        for c in hidden:
            c.set_visible(False)
        if self.basin is None:
            self.ax_basin.set_visible(False)
        try:
            self.fig.savefig(path, dpi=dpi or 130, bbox_inches="tight", facecolor="white")
        finally:
            for c in hidden:
                c.set_visible(True)
            self.ax_basin.set_visible(True)
        return pathlib.Path(path)

    def export(self, out_dir=None, stem: str | None = None) -> list[pathlib.Path]:
        """Write the current view as ``stem.png`` with its data ``stem.json`` and the atlas ``stem.csv``.

        The formats of ``wedgejax figures`` (:mod:`wedgejax.figures._common`): JSON with floats to 10
        digits and NaN as null, the atlas classes as run-length encoded rows (one per theta); CSV of
        every grid point (theta_deg, amplitude, exists, reason, stability, spectral_radius).
        ``stem`` defaults to ``explore-<model>-<n>-<m>-<k>`` with ``k`` counting exports.
        """
        from .figures._common import encode_rows, save_csv, save_json
        from .multipliers import LABELS
        from .reasons import Reason

        self.wait()
        out = pathlib.Path(out_dir) if out_dir is not None else self.export_dir
        out.mkdir(parents=True, exist_ok=True)
        v = self.view
        if stem is None:
            self._exports += 1
            stem = f"explore-{v.model}-{v.n}-{v.m}-{self._exports:03d}"
        au = amplitude_unit(v.model)
        png = self.save_view(out / f"{stem}.png")
        a = self.atlas
        data = {
            "figure": "wedgejax explore", "model": v.model, "n": v.n, "m": v.m, "e": v.e, "omega": v.omega, "g": v.g,
            "window": {"theta_deg": list(v.theta), f"amplitude_{au}": list(v.amplitude)},
            "resolution": list(v.resolution),
            "units": {"theta": "deg", "amplitude": au, "omega": "rad/s", "g": "m/s^2", "x": "m", "y": "m"},
            "stability_labels": list(LABELS), "reason_labels": [r.name.lower() for r in Reason],
            "atlas": None if a is None else {"theta_deg": a.theta, f"amplitude_{au}": a.amplitude,
                                             "stability_rows": encode_rows(a.stability),
                                             "stable_fraction": float(np.mean(a.stability == 0))},
            "boundaries": [{"type": b["type"], "theta_deg": b["points"][:, 0], f"amplitude_{au}": b["points"][:, 1]}
                           for b in self.boundaries],
            "orbit": None, "basin": None, "observations": None, "calibration": None,
        }
        if self.orbit is not None:
            p = self.orbit
            data["orbit"] = {
                "point": p.point, "exists": p.exists, "reason": p.reason, "stability": p.stability,
                "spectral_radius": p.spectral_radius, "multipliers": [[z.real, z.imag] for z in p.multipliers],
                "state": p.state, "flight_times_s": p.flight_times,
                "paths": [{"x": x, "y": y} for x, y in p.paths], "decay_rms": p.decay, "predicted": p.predicted}
        if self.basin is not None:
            from .basins import LABELS as BASIN_LABELS

            data["basin"] = {"phase_offsets_rad": self.basin.phase, "vn_offsets": self.basin.vn,
                             "label_rows": encode_rows(self.basin.label), "labels": list(BASIN_LABELS),
                             "fractions": self.basin.fractions}
        if self.observations is not None:
            o = self.observations
            data["observations"] = {"points": [{"theta_deg": t, f"amplitude_{au}": x, "stable": bool(s)}
                                               for (t, x), s in zip(o.points, o.stable)],
                                    "intervals": [{"theta_deg": t, "interval": [lo, hi]} for t, lo, hi in o.intervals]}
        if self.calibration is not None:
            data["calibration"] = {"e": self.calibration.e, "loss": self.calibration.loss}
        paths = [png, save_json(data, out, f"{stem}.json")]
        if a is not None:
            tt, aa = np.meshgrid(a.theta, a.amplitude, indexing="ij")
            paths.append(save_csv(out, f"{stem}.csv",
                                  ["theta_deg", f"amplitude_{au}", "exists", "reason", "stability", "spectral_radius"],
                                  [tt, aa, a.exists, a.reason, a.stability, a.spectral_radius]))
        self._set_status(f"exported {', '.join(p.name for p in paths)} to {out}")
        return paths

    def snapshot(self, path, basin: bool = True) -> pathlib.Path:
        """Write the view (atlas, orbit and, with ``basin``, its basin) to ``path`` (any format matplotlib writes)."""
        if basin and self.basin is None:
            self.compute_basin()
        return self.save_view(path)

    def close(self) -> None:
        """Stop the timer and the worker, and close the window."""
        if self.timer is not None:
            self.timer.stop()
        self.jobs.close()
        import matplotlib.pyplot as plt

        plt.close(self.fig)


def radius_limits(rho) -> tuple[float, float]:
    """Return colour limits for spectral radii ``rho``: symmetric about 1, from just below the least."""
    finite = np.asarray(rho)[np.isfinite(rho)]
    low = float(np.clip(finite.min() - 0.05, 0.0, 0.95)) if finite.size else 0.5
    return low, 2.0 - low


def _radius_cmap():
    import matplotlib

    # Diverging about rho = 1: stable green-blue, unstable brown; no orbit as in the class view.
    cmap = matplotlib.colormaps["BrBG_r"].copy()
    cmap.set_bad(CLASS_COLOURS[3])
    return cmap


def explore(model: str = "rotational", n: int = 1, m: int = 1, e: float = 0.5, **kwargs) -> Explorer:
    """Open the stability explorer and return the :class:`Explorer` (in Jupyter: ``%matplotlib widget`` first).

    Switches JAX to float64 first (stability is decided near ``|lambda| = 1``, as on the command
    line). Keyword arguments are those of :class:`Explorer`.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    return Explorer(model, n, m, e, **kwargs)


__all__ = ["AtlasData", "BasinData", "Explorer", "Observations", "OrbitPicture", "View", "basin_slice",
           "calibrate_observations", "compute_atlas", "explore", "orbit_picture", "read_observations",
           "robust_point", "typed_boundaries"]
