"""Stability atlases: every orbit of one family over a dense (theta, e, amplitude) grid.

The paper mapped its stability regions (Figs. 7-11) point by point; here a whole atlas is one
compiled function, :func:`wedgejax.family.analyse` under ``jax.jit`` + ``jax.vmap``, applied to
fixed-size chunks of the flattened grid:

* memory is bounded by the chunk size, not the grid: the last chunk is padded so nothing
  recompiles, and only the per-point results that were asked for are kept on the host
  (``exists``/``reason``/``stability``/``spectral_radius`` take 11 bytes a point, so a 10^8-point
  cube needs 1.1 GB);
* each chunk is split across all local devices: every device runs the one-device program on
  its aligned block (dispatched asynchronously), so the atlas is bit-identical to a one-device
  run; ``parallel="mesh"`` instead runs one SPMD program, ``jax.shard_map`` over a
  :class:`jax.sharding.Mesh` with ``AxisType.Auto`` (the same classes; XLA fuses a partitioned
  program differently, which moves the last bit of some floats);
* under ``jax.distributed`` (several processes or hosts) process ``p`` of ``P`` computes chunks
  ``p, p + P, p + 2P, ...`` and the shares are gathered with
  :func:`jax.experimental.multihost_utils.process_allgather`, so every process returns the whole
  atlas and process 0 writes it;
* with ``out`` the completed chunks are kept in ``out + ".partial/<key>/"`` (``key`` hashes every
  argument that changes a number), so an interrupted sweep resumes where it stopped, and the
  final file is written to a temporary name and renamed: never half-written.

Stability is the Schur-Cohn (Jury) test of :mod:`wedgejax.multipliers` on the characteristic
polynomial, with non-existent orbits masked first: no eigen-solver, so it runs on any device.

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
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .family import MODELS, analyse
from .multipliers import LABELS, Stability
from .params import STANDARD_GRAVITY
from .reasons import Reason

FORMAT = "wedgejax-sweep"
FORMAT_VERSION = 1
AXES = ("theta", "e", "amplitude")
STATE_COMPONENTS = ("vr", "vn", "r", "phase")
# Above this many points the fixed points (state, flight times: 40-48 bytes a point) are only
# kept when asked for; the classes and spectral radii (11 bytes a point) always are.
STATE_AUTO_LIMIT = 10_000_000
# Fraction of the available memory a sweep may plan to use for its results and one chunk.
MEMORY_FRACTION = 0.8
# Chunks, and each device's block of a chunk, are multiples of this many points. XLA's CPU code
# for a batch treats the points of a vector-width group alike but may round differently in a
# remainder loop; with aligned blocks every point sees the same code whatever the chunk size or
# device count, and atlases are bit-identical (measured: blocks of 8 points differ, 16 and up agree).
ALIGN = 64


class SweepError(ValueError):
    """Bad sweep arguments (a grid, a path, a file); the message is one line for the user."""


class Atlas(NamedTuple):
    """The result of :func:`sweep`: per-point results on the grid ``theta x e x amplitude``.

    Coordinates are 1-D, in the package's units (``theta`` [rad], ``e``, ``amplitude`` [rad for
    rotational/exact, m for linear/square]). Every per-point array has shape
    ``(N_theta, N_e, N_A)`` (singleton axes kept), then its own trailing axis:

    * ``exists`` bool; ``reason`` int8 :class:`~wedgejax.reasons.Reason` code (OK where it exists);
    * ``stability`` int8 :class:`~wedgejax.multipliers.Stability` code (NONE where no orbit);
    * ``spectral_radius`` float (NaN where no orbit);
    * ``state`` ``(..., 4)`` post-impact fixed point ``(V_r, V_n, R, phase)`` and ``flight_times``
      ``(..., k)`` [s], or None when not kept (see :func:`sweep`);
    * ``multipliers`` complex ``(..., d)`` or None unless requested.

    ``metadata`` describes the sweep (model, orbit, fixed parameters, units, versions, ``key``);
    ``run`` says how this copy was obtained (chunks computed or loaded, seconds, devices).
    """

    theta: np.ndarray
    e: np.ndarray
    amplitude: np.ndarray
    exists: np.ndarray
    reason: np.ndarray
    stability: np.ndarray
    spectral_radius: np.ndarray
    state: np.ndarray | None
    flight_times: np.ndarray | None
    multipliers: np.ndarray | None
    metadata: dict
    run: dict

    @property
    def stable(self) -> np.ndarray:
        """Return True where the orbit exists and is exponentially stable."""
        return self.stability == Stability.STABLE

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.exists.shape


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
    if model not in MODELS:
        raise SweepError(f"unknown model {model!r}; choose one of: {', '.join(MODELS)}")
    from .params import check_orbit_indices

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


def _available_memory() -> int:
    """Return the bytes of memory available to this process (MemAvailable on Linux)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 40  # unknown: do not refuse


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB"


# ----------------------------------------------------------------------------------------
# Progress bar.
# ----------------------------------------------------------------------------------------


class _Progress:
    """A one-line progress bar on ``stream`` (stderr), or a callback ``progress(done, total)``.

    ``mode`` None: draw only when ``stream`` is a terminal, and only once the sweep has run for
    ``delay`` seconds (short sweeps stay quiet); True: always draw; False: never; a callable:
    call it after every chunk with the numbers of points done and in all.
    """

    def __init__(self, total: int, mode=None, stream=None, delay: float = 2.0, label: str = "sweep"):
        self.total, self.label = int(total), label
        self.stream = sys.stderr if stream is None else stream
        self.callback = mode if callable(mode) else None
        if mode is None:
            isatty = getattr(self.stream, "isatty", None)
            self.enabled = bool(isatty and isatty())
        else:
            self.enabled = mode is True
        self.delay = 0.0 if mode is True else delay
        self.start = time.perf_counter()
        self.last_draw = -1.0
        self.drawn = False
        self.base = 0  # points already done when the clock started (resumed chunks)

    def resume(self, done: int) -> None:
        """Count ``done`` points as done before the start (they do not enter the rate)."""
        self.base = int(done)
        self.update(done)

    def update(self, done: int) -> None:
        if self.callback is not None:
            self.callback(int(done), self.total)
            return
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed = now - self.start
        if elapsed < self.delay or (now - self.last_draw < 0.1 and done < self.total):
            return
        self.last_draw = now
        frac = done / max(self.total, 1)
        width = 30
        bar = "#" * int(round(frac * width))
        rate = (done - self.base) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        eta_text = f"{eta:.0f} s" if math.isfinite(eta) else "?"
        self.stream.write(f"\r{self.label} {100 * frac:5.1f}% |{bar:<{width}}| {done:.3g}/{self.total:.3g} points, "
                          f"{rate:.3g}/s, {eta_text} left ")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


# ----------------------------------------------------------------------------------------
# The chunk engine: a point function over the outer product of 1-D axes.
# ----------------------------------------------------------------------------------------


class _Executable(NamedTuple):
    launch: Callable  # (coordinate arrays of `size` points, constants) -> handle; returns at once
    fetch: Callable  # handle -> dict of numpy arrays of `size` points (waits for the devices)
    size: int
    compile_seconds: float
    working_bytes: int  # per device: arguments, outputs and temporaries of one call


def _memory(compiled) -> int:
    try:
        mem = compiled.memory_analysis()
        return int(mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes)
    except Exception:  # not every backend reports it
        return 0


@functools.lru_cache(maxsize=64)
def _executable(point: Callable, n_axes: int, n_constants: int, size: int, devices: tuple, dtype,
                parallel: str = "devices") -> _Executable:
    """Compile ``vmap(point)`` for calls of ``size`` points split over ``devices`` (cached).

    ``parallel="devices"``: every device runs the one-device program on its block, dispatched
    asynchronously; the atlas is then bit-identical to a one-device run. ``parallel="mesh"``: one
    SPMD program, ``jax.shard_map`` over a one-axis :class:`jax.sharding.Mesh` with
    ``AxisType.Auto`` (``jax.make_mesh`` defaults to Explicit axes, under which vmapped code raises
    ``ShardingTypeError``). XLA fuses a partitioned program differently, which moves the last bit of
    a few percent of the floating-point results (measured: 1-2 ulp of the spectral radius, classes
    unchanged), so it is not the default.
    """
    batched = jax.vmap(point, in_axes=(0,) * n_axes + (None,) * n_constants)
    t0 = time.perf_counter()
    if parallel == "mesh" and len(devices) > 1:
        from jax.sharding import AxisType, Mesh, NamedSharding
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.asarray(devices), ("points",), axis_types=(AxisType.Auto,))
        sharded, replicated = NamedSharding(mesh, P("points")), NamedSharding(mesh, P())
        fn = jax.jit(jax.shard_map(batched, mesh=mesh, in_specs=(P("points"),) * n_axes + (P(),) * n_constants,
                                   out_specs=P("points"), check_vma=False))
        args = [jax.ShapeDtypeStruct((size,), dtype, sharding=sharded)] * n_axes
        args += [jax.ShapeDtypeStruct((), dtype, sharding=replicated)] * n_constants
        compiled = fn.lower(*args).compile()

        def launch(coords, constants):
            return compiled(*[jax.device_put(np.asarray(x, dtype), sharded) for x in coords],
                            *[jax.device_put(np.asarray(x, dtype), replicated) for x in constants])

        def fetch(handle):
            return {k: np.asarray(v) for k, v in handle.items()}

        return _Executable(launch, fetch, size, time.perf_counter() - t0, _memory(compiled) // len(devices))
    if parallel not in ("devices", "mesh"):
        raise SweepError(f"parallel = {parallel!r}: choose 'devices' or 'mesh'")

    block = size // len(devices)
    fn = jax.jit(batched)

    def compile_for(device):
        where = jax.sharding.SingleDeviceSharding(device)
        args = [jax.ShapeDtypeStruct((block,), dtype, sharding=where)] * n_axes
        args += [jax.ShapeDtypeStruct((), dtype, sharding=where)] * n_constants
        return fn.lower(*args).compile()

    if len(devices) == 1:
        programs = [compile_for(devices[0])]
    else:  # XLA compiles outside the GIL: one thread per device
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(len(devices), os.cpu_count() or 1)) as pool:
            programs = list(pool.map(compile_for, devices))

    def launch(coords, constants):
        handles = []
        for i, (device, program) in enumerate(zip(devices, programs)):
            part = slice(i * block, (i + 1) * block)
            handles.append(program(*[jax.device_put(np.asarray(x[part], dtype), device) for x in coords],
                                   *[jax.device_put(np.asarray(x, dtype), device) for x in constants]))
        return handles

    def fetch(handles):
        if len(handles) == 1:
            return {k: np.asarray(v) for k, v in handles[0].items()}
        return {k: np.concatenate([np.asarray(h[k]) for h in handles]) for k in handles[0]}

    return _Executable(launch, fetch, size, time.perf_counter() - t0, _memory(programs[0]))


def _round_up(x: int, multiple: int) -> int:
    return -(-int(x) // multiple) * multiple


def _effective_chunk(chunk_size: int, total: int) -> int:
    """Return the chunk size used: a multiple of :data:`ALIGN`, no larger than the grid needs."""
    if int(chunk_size) != chunk_size or int(chunk_size) < 1:
        raise SweepError(f"chunk size {chunk_size} must be an integer >= 1")
    return min(_round_up(chunk_size, ALIGN), _round_up(total, ALIGN))


class _Grid:
    """Flattened outer product of 1-D axes (C order), cut into chunks of ``chunk`` points."""

    def __init__(self, axes, chunk: int):
        self.axes = [np.asarray(a) for a in axes]
        self.shape = tuple(a.size for a in self.axes)
        self.total = int(np.prod(self.shape, dtype=np.int64))
        self.chunk = int(chunk)
        self.n_chunks = -(-self.total // self.chunk)

    def bounds(self, c: int) -> tuple[int, int]:
        start = c * self.chunk
        return start, min(start + self.chunk, self.total)

    def coordinates(self, c: int, size: int) -> list[np.ndarray]:
        """Return the coordinates of chunk ``c``, padded with its last point to ``size`` points."""
        start, stop = self.bounds(c)
        idx = np.arange(start, start + size, dtype=np.int64)
        np.minimum(idx, stop - 1, out=idx)
        return [a[i] for a, i in zip(self.axes, np.unravel_index(idx, self.shape))]


class _ChunkStore:
    """Completed chunks of one sweep on disk: ``<dir>/chunk_XXXXXXX.npz``, each written atomically."""

    def __init__(self, directory: Path, description: dict, reuse: bool = True):
        self.dir = Path(directory)
        self.reuse = reuse  # False: stored chunks are ignored (and overwritten)
        self.dir.mkdir(parents=True, exist_ok=True)
        info = self.dir / "arguments.json"
        if not info.exists():
            _atomic_write_bytes(info, json.dumps(description, indent=1).encode())

    def path(self, c: int) -> Path:
        return self.dir / f"chunk_{c:07d}.npz"

    def load(self, c: int, fields: dict[str, tuple]) -> dict | None:
        """Return chunk ``c`` if stored and complete (``fields``: name -> (shape, dtype)), else None."""
        path = self.path(c)
        if not self.reuse or not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in fields}
        except Exception:  # a damaged file is recomputed
            return None
        for k, (shape, dtype) in fields.items():
            if data[k].shape != shape or data[k].dtype != dtype:
                return None
        return data

    def save(self, c: int, data: dict) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".chunk_{c:07d}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **data)
            os.replace(tmp, self.path(c))
        except BaseException:
            _remove_quietly(tmp)
            raise

    def discard(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
        try:
            self.dir.parent.rmdir()  # only if no other sweep keeps chunks there
        except OSError:
            pass


def _remove_quietly(path) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _publish(tmp: str, path) -> None:
    """Give a finished temporary file the permissions of a new file, then rename it to ``path``."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)  # mkstemp creates files readable by their owner only
    os.replace(tmp, path)


def _atomic_write_bytes(path: Path, payload: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=Path(path).parent, prefix=f".{Path(path).name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
        _publish(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def _field_specs(point, n_axes, n_constants, dtype) -> dict[str, tuple[tuple, np.dtype]]:
    """Return name -> (per-point trailing shape, numpy dtype) of the point function's outputs."""
    args = [jax.ShapeDtypeStruct((), dtype)] * (n_axes + n_constants)
    out = jax.eval_shape(point, *args)
    return {k: (tuple(v.shape), np.dtype(v.dtype)) for k, v in out.items()}


def _process_split():
    return jax.process_index(), jax.process_count()


def _gather(flat: dict, grid: _Grid, mine: list[int], index: int, count: int) -> dict:
    """Fill the other processes' chunks of ``flat`` from an all-gather of everyone's share."""
    from jax.experimental import multihost_utils

    rows = -(-grid.n_chunks // count)
    packed = {}
    for k, arr in flat.items():
        tail = arr.shape[1:]
        buf = np.zeros((rows, grid.chunk) + tail, arr.dtype)
        for j, c in enumerate(mine):
            start, stop = grid.bounds(c)
            buf[j, : stop - start] = arr[start:stop]
        # Collectives move plain numbers: booleans as bytes, complex as pairs of reals.
        if buf.dtype == np.bool_:
            buf = buf.view(np.uint8)
        elif np.iscomplexobj(buf):
            buf = buf.view(buf.real.dtype).reshape(buf.shape + (2,))
        packed[k] = buf
    gathered = multihost_utils.process_allgather(packed)
    for k, arr in flat.items():
        g = np.asarray(gathered[k])
        if arr.dtype == np.bool_:
            g = g.view(np.bool_)
        elif np.iscomplexobj(arr):
            g = np.ascontiguousarray(g).view(arr.dtype)[..., 0]
        for c in range(grid.n_chunks):
            p, j = c % count, c // count
            if p == index:
                continue
            start, stop = grid.bounds(c)
            arr[start:stop] = g[p, j, : stop - start]
    return flat


def map_grid(point: Callable, axes, constants=(), *, chunk_size: int = 100_000, devices=None, parallel="devices",
             progress=None, store: _ChunkStore | None = None, memory_check: bool = True, label: str = "sweep"):
    """Return ``point`` evaluated on the outer product of ``axes``, chunk by chunk.

    ``point(*coordinates, *constants)`` takes scalars and returns a dict of arrays (it is vmapped
    and compiled once per chunk size: pass the same function object to reuse the compilation);
    ``axes`` are 1-D arrays; ``constants`` are scalars passed as traced arguments (no recompile
    per value). Returns ``(results, run)``: results maps each output name to an array of shape
    ``tuple(len(a) for a in axes) + per-point shape``; ``run`` reports chunks, seconds, devices.
    Chunks are split across ``devices`` (default: all local devices; ``parallel``: see
    :func:`_executable`) and, under ``jax.distributed``, across processes; ``store`` keeps
    completed chunks for resuming.
    """
    dtype = jnp.result_type(float)
    devices = tuple(jax.local_devices() if devices is None else devices)
    total = int(np.prod([np.size(a) for a in axes], dtype=np.int64))
    grid = _Grid(axes, _effective_chunk(chunk_size, total))
    call = _round_up(grid.chunk, ALIGN * len(devices))  # each device gets an aligned block
    n_axes, n_constants = len(axes), len(constants)
    specs = _field_specs(point, n_axes, n_constants, dtype)
    per_point = sum(int(np.prod(s, dtype=np.int64)) * d.itemsize for s, d in specs.values())
    result_bytes = grid.total * per_point
    if memory_check and result_bytes > MEMORY_FRACTION * _available_memory():
        raise SweepError(f"the grid of {grid.total:.4g} points needs {_gb(result_bytes)} for its results, "
                         f"more than the {_gb(_available_memory())} of memory available; sweep a smaller grid "
                         "or in parts")

    misses = _executable.cache_info().misses
    exe = _executable(point, n_axes, n_constants, call, devices, dtype, parallel)
    compile_seconds = exe.compile_seconds if _executable.cache_info().misses > misses else 0.0  # 0: reused
    working = exe.working_bytes * (len(devices) if devices[0].platform == "cpu" else 1)  # host devices share RAM
    if memory_check and result_bytes + working > MEMORY_FRACTION * _available_memory():
        raise SweepError(f"one chunk of {call} points needs {_gb(working)} of working memory on top of "
                         f"{_gb(result_bytes)} of results: use a smaller chunk size")
    flat = {k: np.empty((grid.total,) + s, d) for k, (s, d) in specs.items()}
    index, count = _process_split()
    mine = [c for c in range(grid.n_chunks) if c % count == index]
    t0 = time.perf_counter()
    bar = _Progress(sum(grid.bounds(c)[1] - grid.bounds(c)[0] for c in mine), progress if index == 0 else False,
                    label=label)
    done = loaded = computed = computed_points = 0

    def store_chunk(c, data):
        start, stop = grid.bounds(c)
        for k in flat:
            flat[k][start:stop] = data[k][: stop - start]

    todo = []
    for c in mine:
        start, stop = grid.bounds(c)
        data = None
        if store is not None:
            fields = {k: ((stop - start,) + s, d) for k, (s, d) in specs.items()}
            data = store.load(c, fields)
        if data is None:
            todo.append(c)
        else:
            store_chunk(c, data)
            loaded += 1
            done += stop - start
    if done:
        bar.resume(done)
    try:
        # Dispatch chunk c + 1 before waiting for chunk c: the host prepares and stores while the
        # devices compute.
        pending = None
        for c in todo + [None]:
            launched = None
            if c is not None:
                coords = grid.coordinates(c, call)
                launched = (c, exe.launch(coords, constants))
            if pending is not None:
                pc, out = pending
                start, stop = grid.bounds(pc)
                data = {k: v[: stop - start] for k, v in exe.fetch(out).items()}
                store_chunk(pc, data)
                if store is not None:
                    store.save(pc, data)
                computed += 1
                computed_points += stop - start
                done += stop - start
                bar.update(done)
            pending = launched
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if count > 1:
        flat = _gather(flat, grid, mine, index, count)
    results = {k: v.reshape(grid.shape + v.shape[1:]) for k, v in flat.items()}
    run = {
        "points": grid.total,
        "chunk_size": grid.chunk,
        "chunks": grid.n_chunks,
        "chunks_computed": computed,
        "chunks_loaded": loaded,
        "seconds": seconds,
        "compile_seconds": compile_seconds,
        "points_per_second": computed_points / seconds if computed_points and seconds > 0 else float("nan"),
        "devices": [str(d) for d in devices],
        "process_index": index,
        "process_count": count,
    }
    return results, run


# ----------------------------------------------------------------------------------------
# Sweeps of the orbit families.
# ----------------------------------------------------------------------------------------


@functools.cache
def _point_function(model: str, n: int, m: int, with_state: bool, with_multipliers: bool) -> Callable:
    """Return the per-point function of a family sweep (one object per key, so compilations are reused)."""

    def point(theta, e, amplitude, omega, g):
        a = analyse(model, n, m, theta, e, amplitude, omega, g)
        out = {
            "exists": a.exists,
            "reason": a.reason.astype(jnp.int8),
            "stability": a.stability.astype(jnp.int8),
            "spectral_radius": a.spectral_radius,
        }
        if with_state:
            out["state"] = jnp.stack(jnp.broadcast_arrays(*a.state), axis=-1)
            out["flight_times"] = a.flight_times
        if with_multipliers:
            out["multipliers"] = a.multipliers
        return out

    return point


def amplitude_unit(model: str) -> str:
    """Return the package's unit of the drive amplitude of ``model`` ("rad" or "m")."""
    return "rad" if model in ("rotational", "exact") else "m"


def sweep_key(model, n, m, theta, e, amplitude, omega, g, chunk_size, with_state, with_multipliers) -> str:
    """Return the hash naming a sweep: every argument that changes a stored number."""
    from . import __version__

    h = hashlib.sha256()
    desc = {"format": FORMAT, "format_version": FORMAT_VERSION, "model": model, "n": int(n), "m": int(m),
            "omega": float(omega).hex(), "g": float(g).hex(), "chunk_size": int(chunk_size), "state": bool(with_state),
            "multipliers": bool(with_multipliers), "version": __version__, "precision": str(jnp.result_type(float))}
    h.update(json.dumps(desc, sort_keys=True).encode())
    for arr in (theta, e, amplitude):
        a = np.ascontiguousarray(arr, dtype=np.float64)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def sweep(model: str, n: int, m: int, theta, e, amplitude, *, omega: float = 2.0 * np.pi, g: float = STANDARD_GRAVITY,
          chunk_size: int = 100_000, multipliers: bool = False, state: bool | None = None, progress=None,
          out: str | os.PathLike | None = None, devices=None, parallel: str = "devices", resume: bool = True) -> Atlas:
    """Return the :class:`Atlas` of the (n, m) orbits of ``model`` on the grid ``theta x e x amplitude``.

    ``theta`` [rad], ``e`` and ``amplitude`` [rad for rotational/exact, m for linear/square] are each
    a scalar or a 1-D array; the grid is their outer product in that order and every result has
    shape ``(N_theta, N_e, N_A)``. ``omega`` [rad/s] and ``g`` [m/s^2] are fixed. Each point is
    :func:`wedgejax.family.analyse`: the closed-form orbit (37)-(58), the Jacobian of its return map
    by ``jacfwd``, the Schur-Cohn test and the roots of the characteristic polynomial.

    ``chunk_size`` points are evaluated per compiled call (memory is bounded by it; about 1e5 is
    fastest on a CPU; period-two orbits of a non-square wedge, whose phase relation (52) is solved
    by bracketing, use about 8 kB a point of working memory). ``multipliers``: also keep the
    complex multipliers. ``state``: keep the fixed points and flight times; None keeps them for
    grids of at most :data:`STATE_AUTO_LIMIT` points. ``progress``: None (a bar on a terminal
    for sweeps longer than a few seconds), True, False, or a callable ``progress(done, total)``.
    ``out``: write the atlas there (``.npz``, see :func:`save_atlas`) and keep completed chunks in
    ``out + ".partial/"`` so that an interrupted sweep resumes (``resume=False`` recomputes);
    an existing file that is not a wedgejax sweep is never overwritten. ``devices``: the local
    devices to share the chunks (default all); ``parallel="devices"`` runs the one-device program
    on each device's block (bit-identical to one device), ``"mesh"`` one ``shard_map`` program over
    a :class:`jax.sharding.Mesh` (the same classes, floats within a few ulp).

    Raises :class:`SweepError` for bad arguments, a grid whose results do not fit in memory, an
    unwritable or foreign ``out``.
    """
    n, m, theta, e, amplitude, omega, g = _check(model, n, m, theta, e, amplitude, omega, g)
    total = theta.size * e.size * amplitude.size
    with_state = (total <= STATE_AUTO_LIMIT) if state is None else bool(state)
    with_multipliers = bool(multipliers)
    chunk = _effective_chunk(chunk_size, total)  # chunk boundaries are part of the key
    key = sweep_key(model, n, m, theta, e, amplitude, omega, g, chunk, with_state, with_multipliers)
    metadata = _metadata(model, n, m, theta, e, amplitude, omega, g, key, with_state, with_multipliers, chunk)

    store = None
    path = None
    if out is not None:
        path = Path(out)
        _check_output(path)
        if resume and (_sweep_metadata(path) or {}).get("key") == key:  # done before: nothing to compute
            old = load_atlas(path)
            run = dict(old.run, chunks_computed=0, chunks_loaded=old.run.get("chunks", 0), seconds=0.0,
                       compile_seconds=0.0, points_per_second=float("nan"), loaded_from=str(path))
            return old._replace(run=run)
    _check_memory(total, with_state, with_multipliers, metadata["period"])
    if path is not None:
        description = {k: v for k, v in metadata.items() if k != "units"}
        description.update(theta=theta.tolist(), e=e.tolist(), amplitude=amplitude.tolist())
        store = _ChunkStore(Path(str(path) + ".partial") / key[:20], description, reuse=resume)

    point = _point_function(model, n, m, with_state, with_multipliers)
    label = f"{model} ({n}, {m})"
    try:
        results, run = map_grid(point, (theta, e, amplitude), (omega, g), chunk_size=chunk, devices=devices,
                                parallel=parallel, progress=progress, store=store, label=label)
    except SweepError:
        if store is not None and not any(store.dir.glob("chunk_*.npz")):
            store.discard()  # refused before any work: leave nothing behind
        raise
    atlas = Atlas(theta, e, amplitude, results["exists"], results["reason"], results["stability"],
                  results["spectral_radius"], results.get("state"), results.get("flight_times"),
                  results.get("multipliers"), metadata, run)
    if path is not None:
        if jax.process_index() == 0:
            save_atlas(path, atlas)
            store.discard()
    return atlas


def _metadata(model, n, m, theta, e, amplitude, omega, g, key, with_state, with_multipliers, chunk) -> dict:
    from . import __version__

    k = 1 if n == 2 * m - 1 else 2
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


def _check_memory(total: int, with_state: bool, with_multipliers: bool, period: int) -> None:
    """Refuse, before any work, a grid whose results would not fit in memory (4-D state, d <= 4)."""
    per_point = 11 + (8 * (4 + period) if with_state else 0) + (64 if with_multipliers else 0)
    need, have = total * per_point, _available_memory()
    if need > MEMORY_FRACTION * have:
        raise SweepError(f"the grid of {total:.4g} points needs {_gb(need)} for its results, more than the "
                         f"{_gb(have)} of memory available, even chunked; sweep a smaller grid or in parts"
                         + ("" if not (with_state or with_multipliers) else
                            " (or without the fixed points / multipliers)"))


def _check_output(path: Path) -> None:
    """Raise SweepError unless ``path`` can be written and holds nothing but a wedgejax sweep."""
    if path.is_dir():
        raise SweepError(f"{path} is a directory; give a file name such as {path / 'atlas.npz'}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise SweepError(f"cannot write {path}: directory {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=".wedgejax-write-test.")
        os.close(fd)
        os.remove(tmp)
    except OSError as err:
        raise SweepError(f"cannot write {path}: {err.strerror or err}") from None
    if path.exists():
        if not _is_sweep_file(path):
            raise SweepError(f"{path} exists and is not a wedgejax sweep; not overwriting it (choose another --out)")


def _sweep_metadata(path: Path) -> dict | None:
    """Return the metadata of a wedgejax sweep file (reading nothing else), or None for any other file."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["metadata"][0]))
    except Exception:
        return None
    return meta if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def _is_sweep_file(path: Path) -> bool:
    return _sweep_metadata(path) is not None


# ----------------------------------------------------------------------------------------
# Files.
# ----------------------------------------------------------------------------------------


def save_atlas(path, atlas: Atlas, compress: bool = True) -> None:
    """Write ``atlas`` to ``path`` as ``.npz``, loadable by ``numpy.load(path, allow_pickle=False)``.

    Arrays: ``theta_deg``, ``e``, ``amplitude_deg`` (rotational/exact) or ``amplitude_m``, and the
    internal ``theta`` [rad], ``amplitude``; ``exists``, ``stable`` (bool), ``stability`` and
    ``reason`` (codes; labels in ``stability_labels``, ``reason_labels``), ``spectral_radius``;
    ``state``, ``flight_times``, ``multipliers`` where kept; ``metadata`` and ``run``: one-element
    string arrays holding JSON. Written to a temporary file in the same directory, then renamed.
    """
    path = Path(path)
    meta = dict(atlas.metadata)
    au = amplitude_unit(meta.get("model", "rotational"))
    arrays = {
        "theta": atlas.theta,
        "theta_deg": np.rad2deg(atlas.theta),
        "e": atlas.e,
        "amplitude": atlas.amplitude,
        ("amplitude_deg" if au == "rad" else "amplitude_m"): np.rad2deg(atlas.amplitude) if au == "rad"
        else atlas.amplitude,
        "exists": atlas.exists,
        "stable": atlas.stable,
        "stability": atlas.stability,
        "reason": atlas.reason,
        "spectral_radius": atlas.spectral_radius,
        "stability_labels": np.asarray(LABELS),
        "reason_labels": np.asarray([r.name.lower() for r in Reason]),
        "metadata": np.asarray([json.dumps(meta)]),
        "run": np.asarray([json.dumps(atlas.run, default=str)]),
    }
    for name in ("state", "flight_times", "multipliers"):
        value = getattr(atlas, name)
        if value is not None:
            arrays[name] = value
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            (np.savez_compressed if compress else np.savez)(f, **arrays)
        _publish(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def load_atlas(path) -> Atlas:
    """Return the :class:`Atlas` stored by :func:`save_atlas` (raises SweepError for other files)."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as err:
        raise SweepError(f"{path} is not a wedgejax sweep: {err}") from None
    with z:
        try:
            meta = json.loads(str(z["metadata"][0]))
        except Exception:
            raise SweepError(f"{path} is not a wedgejax sweep (no metadata)") from None
        if meta.get("format") != FORMAT:
            raise SweepError(f"{path} is not a wedgejax sweep")
        run = json.loads(str(z["run"][0])) if "run" in z.files else {}

        def get(name):
            return z[name] if name in z.files else None

        return Atlas(z["theta"], z["e"], z["amplitude"], z["exists"], z["reason"], z["stability"],
                     z["spectral_radius"], get("state"), get("flight_times"), get("multipliers"), meta, run)


def summary(atlas: Atlas, out=None) -> str:
    """Return a one-paragraph description of a sweep: points, fractions existing and stable, speed."""
    meta, run = atlas.metadata, atlas.run
    total = atlas.exists.size
    exists = float(np.mean(atlas.exists)) if total else 0.0
    stable = float(np.mean(atlas.stable)) if total else 0.0
    shape = " x ".join(str(s) for s in atlas.shape)
    text = (f"Swept {total} points ({shape} in theta x e x amplitude) of the {meta['model']} {meta['orbit']} orbit: "
            f"{100 * exists:.3g}% have an orbit, {100 * stable:.3g}% are stable")
    if exists > 0:
        text += f" ({100 * stable / exists:.3g}% of those that exist)"
    text += "."
    computed, chunks, loaded = run.get("chunks_computed", 0), run.get("chunks", 0), run.get("chunks_loaded", 0)
    if run.get("loaded_from"):
        text += f" Loaded, complete, from {run['loaded_from']}; nothing recomputed."
    elif computed == 0 and loaded:
        text += f" All {loaded} chunks were resumed from an earlier run; nothing recomputed."
    else:
        who = (f"Process {run['process_index']} of {run['process_count']} computed"
               if run.get("process_count", 1) > 1 else "Computed")
        compiled = run.get("compile_seconds", 0.0)
        text += (f" {who} {computed} of {chunks} chunks of {run.get('chunk_size', 0)} points in "
                 f"{run.get('seconds', float('nan')):.3g} s ({run.get('points_per_second', float('nan')):.3g} "
                 f"points/s{f', after {compiled:.3g} s of compilation' if compiled else ''}) on "
                 f"{len(run.get('devices', []))} device(s)")
        if loaded:
            text += f"; {loaded} chunks were resumed from an earlier run"
        text += "."
    if out is not None and not run.get("loaded_from"):
        text += f" Wrote {out}."
    return text


__all__ = ["Atlas", "SweepError", "sweep", "map_grid", "save_atlas", "load_atlas", "summary", "sweep_key"]
