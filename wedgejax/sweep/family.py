"""Family sweeps: every orbit of one family over a dense (theta, e, amplitude) grid.

The paper mapped its stability regions (Figs. 7-11) point by point; here a whole atlas is one
compiled function, :func:`wedgejax.family.analyse` under ``jax.jit`` + ``jax.vmap``, run by
:func:`wedgejax.sweep.map_grid` on fixed-size chunks of the flattened grid (where
:mod:`wedgejax.kernels` has a fused kernel for the orbit, that one). Stability is the
Schur-Cohn (Jury) test of :mod:`wedgejax.multipliers` on the characteristic polynomial, with
non-existent orbits masked first: no eigen-solver, so it runs on any device.

With ``out`` the completed chunks are kept in ``out + ".partial/<key>/"`` (``key`` hashes every
argument that changes a number), so an interrupted sweep resumes where it stopped, and the final
file is written to a temporary name and renamed: never half-written (:mod:`wedgejax.sweep.store`).

Several hosts: start the same sweep in every process after ``jax.distributed.initialize()``
(on SLURM or Open MPI it finds the cluster by itself; otherwise give it the coordinator address,
the number of processes and this process's id), e.g. ``srun -n 4 wedgejax sweep ... --distributed
--out /shared/atlas.npz``. Each process computes its chunks on its local devices, the shares are
gathered, and process 0 writes ``out``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import registry
from ..family import analyse
from ..multipliers import LABELS
from ..params import STANDARD_GRAVITY
from ..reasons import Reason
from .engine import _effective_chunk, map_blocks, map_grid
from .store import (
    AXES,
    CHECKPOINT_SECONDS,
    FORMAT,
    FORMAT_VERSION,
    STATE_COMPONENTS,
    Atlas,
    ChunkStore,
    SweepError,
    check_memory,
    check_output,
    load_atlas,
    save_atlas,
    sweep_metadata,
)

# Above this many points the fixed points (state, flight times: 40-48 bytes a point) are only
# kept when asked for; the classes and spectral radii (11 bytes a point) always are.
STATE_AUTO_LIMIT = 10_000_000
# Use wedgejax.kernels.point_function where it covers the orbit and neither the state nor the
# multipliers are kept (False: always the plain analyse path).
FUSED_KERNEL = True
# Block mode: where wedgejax.kernels.atlas_kernel covers the orbit and neither the state nor the
# multipliers are kept, sweep theta rows x the A axis with it (wedgejax.sweep.map_blocks: per-theta
# work once per row) instead of point by point; coexistence counts likewise, with the point function
# vmapped over each row (its tabulation of A(rho) once per (theta, e)).
BLOCK_MODE = True
PRECISIONS = ("float64", "mixed")

__all__ = ["STATE_AUTO_LIMIT", "amplitude_unit", "model_names", "summary", "sweep", "sweep_key"]


def model_names() -> tuple[str, ...]:
    """Return the names of the families a sweep accepts (the ``--model`` names)."""
    return registry.names()


def amplitude_unit(model: str) -> str:
    """Return the package's unit of the drive amplitude of ``model``: "rad" or "m"."""
    return registry.get(model).amplitude_unit


# ----------------------------------------------------------------------------------------
# Validation (concrete values, outside jit).
# ----------------------------------------------------------------------------------------


def _axis(values, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise SweepError(f"{name}: expected a number or a 1-D array of numbers, got {values!r}") from None
    if arr.ndim > 1:
        raise SweepError(f"{name}: expected a scalar or a 1-D array, got shape {arr.shape}")
    arr = arr.reshape(-1)
    if arr.size == 0:
        raise SweepError(f"{name}: empty array")
    if not np.all(np.isfinite(arr)):
        raise SweepError(f"{name}: every value must be finite")
    return arr


def _check(model, n, m, theta, e, amplitude, omega, g):
    names = model_names()
    if model not in names:
        raise SweepError(f"unknown model {model!r}; choose one of: {', '.join(names)}")
    from ..params import check_orbit_indices

    try:
        check_orbit_indices(n, m)
    except ValueError as err:
        raise SweepError(str(err)) from None
    theta, e, amplitude = _axis(theta, "theta"), _axis(e, "e"), _axis(amplitude, "amplitude")
    if np.any((theta <= 0.0) | (theta >= np.pi / 2)):
        bad = theta[(theta <= 0.0) | (theta >= np.pi / 2)][0]
        raise SweepError(f"theta = {bad:g} rad ({np.rad2deg(bad):g} deg) is outside (0, pi/2)")
    if np.any((e < 0.0) | (e > 1.0)):
        raise SweepError(f"e = {e[(e < 0.0) | (e > 1.0)][0]:g} is outside [0, 1]")
    if np.any(amplitude < 0.0):
        raise SweepError(f"amplitude = {amplitude[amplitude < 0.0][0]:g} must be >= 0")
    for value, name in ((omega, "omega"), (g, "g")):
        if not (math.isfinite(float(value)) and float(value) > 0.0):
            raise SweepError(f"{name} = {value:g} must be a finite number > 0")
    return int(n), int(m), theta, e, amplitude, float(omega), float(g)


# ----------------------------------------------------------------------------------------
# Sweeps of the orbit families.
# ----------------------------------------------------------------------------------------


def _kernel_modules():
    """Return the fused-kernel modules, tried in order: each has ``covers``, ``atlas_kernel`` and ``point_function``.

    :mod:`wedgejax.kernels` (rotational period one), :mod:`wedgejax.kernels_two` (rotational
    period two), :mod:`wedgejax.kernels_exact` (exact model, period one; blocks only). A module that
    does not cover an orbit returns None for it; the first that covers it is used, and none covering
    it means the plain :func:`wedgejax.family.analyse` path.
    """
    from .. import kernels, kernels_exact, kernels_two

    return (kernels, kernels_two, kernels_exact)


def _block_kernel(model: str, n: int, m: int, radius: bool, precision: str) -> Callable | None:
    """Return the block kernel (``atlas_kernel``) of the first kernel module that covers the orbit (block mode on), else None.

    The one adapter to the modules' block interface ``kernel(theta_row, e, amplitude_row, omega, g)
    -> dict of (N_theta, N_A) arrays``: any orbit a module returns a kernel for is swept in blocks.
    """
    if not (FUSED_KERNEL and BLOCK_MODE):
        return None
    for module in _kernel_modules():
        if module.covers(model, n, m):
            return module.atlas_kernel(model, n, m, radius=bool(radius), precision=precision)
    return None


def _fused_kernel(model: str, n: int, m: int, radius: bool = True) -> Callable | None:
    """Return the per-point ``point_function`` of the first kernel module that covers the orbit, else None."""
    if not FUSED_KERNEL:
        return None
    for module in _kernel_modules():
        if module.covers(model, n, m):
            return module.point_function(model, n, m, radius=radius)
    return None


@functools.cache
def _point_function(model: str, n: int, m: int, with_state: bool, with_multipliers: bool,
                    coexistence: bool = False, radius: bool = True) -> Callable:
    """Return the per-point function of a family sweep (one object per key, so compilations are reused).

    ``point(theta, e, amplitude, omega, g)`` returns ``exists`` (bool), ``reason`` and ``stability``
    (int8 codes), ``spectral_radius`` and, when asked for, ``state`` (4,), ``flight_times`` (k,) [s],
    ``multipliers`` (d,). Without state and multipliers the fused kernel of :mod:`wedgejax.kernels`
    is used where it covers the orbit (same outputs, one fused program). ``coexistence``: also
    ``orbits`` and ``stable_orbits`` (int8), how many orbits of the family exist at the point and
    how many of them are stable (:func:`wedgejax.coexistence.count_stable`). ``radius=False``: the
    spectral radius is NaN (the fused kernel then skips the roots of the characteristic polynomial,
    most of its cost; the classes come from the Schur-Cohn test either way).
    """
    if coexistence:
        return _coexistence_point(_point_function(model, n, m, with_state, with_multipliers, radius=radius),
                                  model, n, m)
    if not (with_state or with_multipliers):
        fused = _fused_kernel(model, n, m, radius)
        if fused is not None:
            return fused

    def point(theta, e, amplitude, omega, g):
        a = analyse(model, n, m, theta, e, amplitude, omega, g)
        out = {
            "exists": a.exists,
            "reason": a.reason.astype(jnp.int8),
            "stability": a.stability.astype(jnp.int8),
            "spectral_radius": a.spectral_radius if radius else jnp.full_like(a.spectral_radius, jnp.nan),
        }
        if with_state:
            out["state"] = jnp.stack(jnp.broadcast_arrays(*a.state), axis=-1)
            out["flight_times"] = a.flight_times
        if with_multipliers:
            out["multipliers"] = a.multipliers
        return out

    return point


def _coexistence_point(base: Callable, model: str, n: int, m: int) -> Callable:
    """Return ``base`` with the counts of :func:`wedgejax.coexistence.count_stable` added (int8)."""
    from ..coexistence import count_stable

    def point(theta, e, amplitude, omega, g):
        out = dict(base(theta, e, amplitude, omega, g))
        orbits, stable = count_stable(model, n, m, theta, e, amplitude, omega, g)
        out["orbits"] = orbits.astype(jnp.int8)
        out["stable_orbits"] = stable.astype(jnp.int8)
        return out

    return point


def sweep_key(model, n, m, theta, e, amplitude, omega, g, chunk_size, with_state, with_multipliers,
              coexistence: bool = False, radius: bool = True, precision: str = "float64",
              blocks: bool | None = None) -> str:
    """Return the hash naming a sweep: every argument that changes a stored number.

    ``blocks``: whether the sweep runs in block mode (None: as :func:`sweep` decides, with one
    device group); block chunks are another program and another chunk layout than the per-point
    ones, so they get another key.
    """
    from .. import __version__

    h = hashlib.sha256()
    desc = {"format": FORMAT, "format_version": FORMAT_VERSION, "model": model, "n": int(n), "m": int(m),
            "omega": float(omega).hex(), "g": float(g).hex(), "chunk_size": int(chunk_size), "state": bool(with_state),
            "multipliers": bool(with_multipliers), "version": __version__, "precision": str(jnp.result_type(float))}
    if blocks is None:
        blocks = _uses_blocks(model, n, m, with_state, with_multipliers, coexistence, radius, precision)
    if blocks:
        desc["kernel"] = "atlas-blocks"  # theta rows x A blocks of kernels.atlas_kernel: its own chunks
        if precision != "float64":
            desc["precision"] = precision
    elif not (with_state or with_multipliers) and _fused_kernel(model, n, m) is not None:
        desc["kernel"] = "fused"  # another program: its chunks are not mixed with analyse's
    if coexistence:  # only when set: the keys of sweeps without it are unchanged
        desc["coexistence"] = True
    if not radius:
        desc["spectral_radius"] = False
    h.update(json.dumps(desc, sort_keys=True).encode())
    for arr in (theta, e, amplitude):
        a = np.ascontiguousarray(arr, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _uses_blocks(model, n, m, with_state, with_multipliers, coexistence, radius, precision,
                 parallel: str = "devices") -> bool:
    """Return True where the sweep runs in block mode (see :data:`BLOCK_MODE`)."""
    if with_state or with_multipliers or parallel != "devices":
        return False
    if coexistence:  # every family, in float64 (the counts have no mixed-precision form)
        return BLOCK_MODE and precision == "float64"
    return _block_kernel(model, n, m, radius, precision) is not None


@functools.cache
def _coexistence_block_kernel(model: str, n: int, m: int, radius: bool) -> Callable:
    """Return the block kernel of a coexistence sweep: the point function on a ``theta`` row x an ``A`` row.

    :func:`wedgejax.coexistence.count_stable` tabulates ``A(rho)`` for each ``(theta, e)``: the
    tabulation does not depend on the amplitude, and under a ``vmap`` over the ``A`` row with
    ``theta`` and ``e`` unbatched JAX computes it once per row instead of once per point (5.2 times
    faster on the coexistence figure's grid, ``python benchmarks/run.py --only coexistence``; the same
    counts). The same outputs as the per-point path (:func:`_point_function` with ``coexistence``),
    in the block interface of :func:`wedgejax.kernels.atlas_kernel`.
    """
    point = _point_function(model, n, m, False, False, True, radius)
    row = jax.vmap(point, in_axes=(None, None, 0, None, None))
    return jax.jit(jax.vmap(row, in_axes=(0, None, None, None, None)))


def sweep(model: str, n: int, m: int, theta, e, amplitude, *, omega: float = 2.0 * np.pi, g: float = STANDARD_GRAVITY,
          chunk_size: int = 100_000, multipliers: bool = False, state: bool | None = None, progress=None,
          out: str | os.PathLike | None = None, devices=None, parallel: str = "devices", resume: bool = True,
          coexistence: bool = False, radius: bool = True, precision: str = "float64", programs=None) -> Atlas:
    """Return the :class:`Atlas` of the (n, m) orbits of ``model`` on the grid ``theta x e x amplitude``.

    ``theta`` [rad], ``e`` and ``amplitude`` [rad for rotational/exact, m for linear/square] are each
    a scalar or a 1-D array; the grid is their outer product in that order and every result has
    shape ``(N_theta, N_e, N_A)``. ``omega`` [rad/s] and ``g`` [m/s^2] are fixed. Each point is
    :func:`wedgejax.family.analyse`: the closed-form orbit (37)-(58), the Jacobian of its return map
    by ``jacfwd``, the Schur-Cohn test and the roots of the characteristic polynomial (or, without
    state and multipliers, the fused kernel of :mod:`wedgejax.kernels` where it covers the orbit).

    ``chunk_size`` points are evaluated per compiled call (memory is bounded by it; about 1e5 is
    fastest on a CPU; period-two orbits of a non-square wedge, whose phase relation (52) is solved
    by bracketing, use about 8 kB a point of working memory). ``multipliers``: also keep the
    complex multipliers. ``state``: keep the fixed points and flight times; None keeps them for
    grids of at most :data:`STATE_AUTO_LIMIT` points. ``progress``: None (a bar on a terminal
    for sweeps longer than a few seconds), True, False, or a callable ``progress(done, total)``.
    ``out``: write the atlas there (``.npz``, see :func:`~wedgejax.sweep.save_atlas`; read it with
    :func:`~wedgejax.sweep.load`) and keep completed chunks in ``out + ".partial/"`` (once the
    sweep has run :data:`~wedgejax.sweep.store.CHECKPOINT_SECONDS`, and whenever it is
    interrupted) so that an interrupted sweep resumes (``resume=False`` recomputes); an existing
    file that is not a wedgejax sweep is never overwritten. ``devices``: the local
    devices to share the chunks (default all); ``parallel="devices"`` runs the one-device program
    on each device's block (bit-identical to one device), ``"mesh"`` one ``shard_map`` program over
    a :class:`jax.sharding.Mesh` (the same classes, floats within a few ulp).

    ``radius=False``: skip the spectral radius (NaN in the atlas; the classes are the same), many
    times faster where :mod:`wedgejax.kernels` covers the orbit.

    Block mode: where :func:`wedgejax.kernels.atlas_kernel` covers the orbit and neither the state
    nor the multipliers are kept (and ``parallel="devices"``), the grid is swept as blocks of
    ``theta`` rows x the ``A`` axis (:func:`~wedgejax.sweep.engine.map_blocks`), the per-``theta``
    work done once per row; the same classes, reasons and existence as the per-point path, the
    radius to rounding. Coexistence counts are swept in blocks too (float64), every family.
    ``precision``: ``"float64"``, or ``"mixed"`` (block mode only: the kernel in float32, every point
    near a decision recomputed in float64, so the verdict is float64's; the spectral radius is kept
    in float32, ``metadata["dtypes"]``). With
    ``"mixed"`` and ``state=None`` the state is not kept; asking for it, the multipliers or the
    coexistence counts with ``"mixed"`` raises :class:`SweepError`. Without the radius the atlas's
    ``spectral_radius`` is a read-only NaN view (no memory) and the file stores it deflated.
    ``coexistence``: also count, per point, every orbit of the family and the stable ones
    (``atlas.orbits``, ``atlas.stable_orbits``, int8; :func:`wedgejax.coexistence.count_stable`:
    every root of ``A(rho)``, both phase signs of period-one orbits); models rotational, linear,
    square.

    ``programs``: a store of exported programs (the command line's
    :class:`wedgejax.cli.cache.ProgramStore`): the block kernel is loaded from it instead of traced.

    Raises :class:`SweepError` for bad arguments, a grid whose results do not fit in memory, an
    unwritable or foreign ``out``.
    """
    n, m, theta, e, amplitude, omega, g = _check(model, n, m, theta, e, amplitude, omega, g)
    if precision not in PRECISIONS:
        raise SweepError(f"precision = {precision!r}: choose one of {', '.join(PRECISIONS)}")
    coexistence = bool(coexistence)
    if coexistence:
        from ..coexistence import MODELS as COEXISTENCE_MODELS

        if model not in COEXISTENCE_MODELS:
            raise SweepError(f"coexistence counts the orbits of the models {', '.join(COEXISTENCE_MODELS)}; "
                             f"not {model!r}")
    total = theta.size * e.size * amplitude.size
    if state is None:
        with_state = total <= STATE_AUTO_LIMIT and precision == "float64"
    else:
        with_state = bool(state)
    with_multipliers = bool(multipliers)
    chunk = _effective_chunk(chunk_size, total)  # chunk boundaries are part of the key
    radius = bool(radius)
    blocks = _uses_blocks(model, n, m, with_state, with_multipliers, coexistence, radius, precision, parallel)
    if precision != "float64" and not blocks:
        raise SweepError(f"precision {precision!r} needs the block kernel (wedgejax.kernels.atlas_kernel): an orbit "
                         "it covers, without the state, the multipliers or the coexistence counts, parallel='devices'")
    key = sweep_key(model, n, m, theta, e, amplitude, omega, g, chunk, with_state, with_multipliers, coexistence,
                    radius, precision, blocks)
    metadata = _metadata(model, n, m, theta, e, amplitude, omega, g, key, with_state, with_multipliers, chunk)
    if coexistence:
        metadata["coexistence"] = True
    if not radius:
        metadata["spectral_radius"] = "not computed (radius=False): NaN"
    radius_dtype = np.dtype(np.float32 if precision == "mixed" else jnp.result_type(float))
    if blocks:
        metadata["kernel"] = "atlas-blocks"
        metadata["precision"] = precision if precision != "float64" else metadata["precision"]
        if radius:
            metadata["dtypes"] = {"spectral_radius": str(radius_dtype)}

    store = None
    path = None
    if out is not None:
        path = Path(out)
        check_output(path)
        if resume and (sweep_metadata(path) or {}).get("key") == key:  # done before: nothing to compute
            old = load_atlas(path)
            run = dict(old.run, chunks_computed=0, chunks_loaded=old.run.get("chunks", 0), seconds=0.0,
                       compile_seconds=0.0, points_per_second=float("nan"), loaded_from=str(path))
            return old._replace(run=run)
    _check_memory(total, with_state, with_multipliers, metadata["period"], coexistence,
                  radius_bytes=(radius_dtype.itemsize if radius else 0) if blocks else 8)
    if path is not None:
        description = {k: v for k, v in metadata.items() if k != "units"}
        description.update(theta=theta.tolist(), e=e.tolist(), amplitude=amplitude.tolist())
        store = ChunkStore(Path(str(path) + ".partial") / key[:20], description, reuse=resume,
                           delay=CHECKPOINT_SECONDS)

    label = f"{model} ({n}, {m})"
    try:
        if blocks:
            fields = {"exists": np.bool_, "reason": np.int8, "stability": np.int8}
            if radius:
                fields["spectral_radius"] = radius_dtype
            if coexistence:
                fields.update(orbits=np.int8, stable_orbits=np.int8)
                kernel, name = _coexistence_block_kernel(model, n, m, radius), "sweep-block-coexistence"
            else:
                kernel, name = _block_kernel(model, n, m, radius, precision), "sweep-block"
            # A program shared by the families (kernels.FamilyKernel: n and m are its arguments) is stored once.
            family = ("every (n, m)",) if hasattr(kernel, "bound_constants") else (n, m)
            results, run = map_blocks(kernel, theta, e, amplitude, (omega, g), chunk_size=chunk, devices=devices,
                                      progress=progress, store=store, label=label, fields=fields, programs=programs,
                                      program_name=(name, model, *family, radius, precision))
            if not radius:  # nothing computed: a NaN view of the grid's shape, no memory
                results["spectral_radius"] = np.broadcast_to(np.array(np.nan, radius_dtype), results["exists"].shape)
        else:
            point = _point_function(model, n, m, with_state, with_multipliers, coexistence, radius)
            results, run = map_grid(point, (theta, e, amplitude), (omega, g), chunk_size=chunk, devices=devices,
                                    parallel=parallel, progress=progress, store=store, label=label)
    except SweepError:
        if store is not None and not store.has_chunks():
            store.discard()  # refused before any work: leave nothing behind
        raise
    atlas = Atlas(theta, e, amplitude, results["exists"], results["reason"], results["stability"],
                  results["spectral_radius"], results.get("state"), results.get("flight_times"),
                  results.get("multipliers"), metadata, run, results.get("orbits"), results.get("stable_orbits"))
    if path is not None:
        if jax.process_index() == 0:
            t0 = time.perf_counter()
            save_atlas(path, atlas)
            run["save_seconds"] = time.perf_counter() - t0  # in the returned atlas's run, not the file's
            store.discard()
    return atlas


def _metadata(model, n, m, theta, e, amplitude, omega, g, key, with_state, with_multipliers, chunk) -> dict:
    from .. import __version__

    k = registry.get(model).period(n, m)
    au = amplitude_unit(model)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "model": model,
        "n": n,
        "m": m,
        "orbit": f"({n}, {m})",
        "period": k,
        "omega": omega,
        "g": g,
        "axes": list(AXES),
        "shape": [int(theta.size), int(e.size), int(amplitude.size)],
        "units": {"theta": "rad", "theta_deg": "deg", "e": "1", "amplitude": au,
                  f"amplitude_{'deg' if au == 'rad' else 'm'}": "deg" if au == "rad" else "m",
                  "omega": "rad/s", "g": "m/s^2", "spectral_radius": "1",
                  "state": ["m/s (V_r = v_r / cos theta)", "m/s (V_n = |v_n| / sin theta)", "m (R = r / cos theta)",
                            "rad (omega t at the right-edge impact)"],
                  "flight_times": "s"},
        "state_components": list(STATE_COMPONENTS),
        "stability_labels": list(LABELS),
        "reason_labels": [r.name.lower() for r in Reason],
        "state_kept": with_state,
        "multipliers_kept": with_multipliers,
        "chunk_size": chunk,
        "key": key,
        "precision": str(jnp.result_type(float)),
        "wedgejax_version": __version__,
        "jax_version": jax.__version__,
    }


def _check_memory(total: int, with_state: bool, with_multipliers: bool, period: int,
                  coexistence: bool = False, radius_bytes: int = 8) -> None:
    """Refuse, before any work, a grid whose results would not fit in memory (4-D state, d <= 4)."""
    per_point = 3 + int(radius_bytes) + (8 * (4 + period) if with_state else 0) + (64 if with_multipliers else 0) + \
        (2 if coexistence else 0)
    check_memory(total, per_point, hint="" if not (with_state or with_multipliers) else
                 " (or without the fixed points / multipliers)")


def _count(number: int, noun: str) -> str:
    """Return ``"1 point"``, ``"360 points"``: the number and the noun in the right number."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


def summary(atlas: Atlas, out=None) -> str:
    """Return a one-paragraph description of a sweep: points, fractions existing and stable, speed.

    The counts are the grid's own points (a chunk larger than the grid is shown with the grid's
    size, not the padded one).
    """
    meta, run = atlas.metadata, atlas.run
    total = atlas.exists.size
    exists = float(np.mean(atlas.exists)) if total else 0.0
    stable = float(np.mean(atlas.stable)) if total else 0.0
    shape = " x ".join(str(s) for s in atlas.shape)
    text = (f"Swept {_count(total, 'point')} ({shape} in theta x e x amplitude) of the {meta['model']} "
            f"{meta['orbit']} orbit: {100 * exists:.3g}% have an orbit, {100 * stable:.3g}% are stable")
    if exists > 0:
        text += f" ({100 * stable / exists:.3g}% of those that exist)"
    text += "."
    if getattr(atlas, "stable_orbits", None) is not None and total:
        counts = np.asarray(atlas.stable_orbits)
        text += (f" Coexistence: up to {int(np.max(atlas.orbits))} orbits of the family at a point; "
                 f"{100 * float(np.mean(counts >= 2)):.3g}% of the points have two or more stable ones.")
    computed, chunks, loaded = run.get("chunks_computed", 0), run.get("chunks", 0), run.get("chunks_loaded", 0)
    if run.get("loaded_from"):
        text += f" Loaded, complete, from {run['loaded_from']}; nothing recomputed."
    elif computed == 0 and loaded:
        text += f" All {_count(loaded, 'chunk')} were resumed from an earlier run; nothing recomputed."
    else:
        who = (f"Process {run['process_index']} of {run['process_count']} computed"
               if run.get("process_count", 1) > 1 else "Computed")
        compiled = run.get("compile_seconds", 0.0)
        chunk = min(int(run.get("chunk_size", 0)), total)  # the padding of a small grid is not shown
        devices = len(run.get("devices", []))
        text += (f" {who} {computed} of {_count(chunks, 'chunk')} of {_count(chunk, 'point')} in "
                 f"{run.get('seconds', float('nan')):.3g} s ({run.get('points_per_second', float('nan')):.3g} "
                 f"points/s{f', after {compiled:.3g} s of compilation' if compiled else ''}) on "
                 f"{_count(devices, 'device')}")
        if loaded:
            text += f"; {_count(loaded, 'chunk')} {'was' if loaded == 1 else 'were'} resumed from an earlier run"
        text += "."
    if out is not None and not run.get("loaded_from"):
        text += f" Wrote {out}."
    return text
