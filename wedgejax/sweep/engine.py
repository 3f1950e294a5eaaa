"""The sweep engine: a point function over the outer product of 1-D axes, in compiled chunks.

:func:`map_grid` flattens the grid, cuts it into chunks of a fixed size (the last padded, so
nothing recompiles) and evaluates ``jax.vmap(point)`` on them:

* memory is bounded by the chunk size, not the grid: only the per-point outputs are kept on the
  host (``exists``/``reason``/``stability``/``spectral_radius`` take 11 bytes a point, so a
  10^8-point cube needs 1.1 GB);
* each chunk is split across all local devices: every device runs the one-device program on
  its aligned block (dispatched asynchronously), so the atlas is bit-identical to a one-device
  run; ``parallel="mesh"`` instead runs one SPMD program, ``jax.shard_map`` over a
  :class:`jax.sharding.Mesh` with ``AxisType.Auto`` (the same classes; XLA fuses a partitioned
  program differently, which moves the last bit of some floats);
* under ``jax.distributed`` (several processes or hosts) process ``p`` of ``P`` computes chunks
  ``p, p + P, p + 2P, ...`` and the shares are gathered with
  :func:`jax.experimental.multihost_utils.process_allgather`, so every process returns the whole
  atlas;
* with a :class:`~wedgejax.sweep.store.ChunkStore` the completed chunks are kept on disk by a
  writer thread while the next ones compute, and chunks found there are loaded, not recomputed.

The dispatch-ahead loop and the padding are :mod:`wedgejax.batch`'s; this module adds devices,
processes and the store.

:func:`map_blocks` is the block mode for kernels that take a ``theta`` row and an ``A`` row (the
interface of :func:`wedgejax.kernels.atlas_kernel`, whose per-``theta`` work is done once per row):
the grid ``theta x e x A`` is cut into blocks of a fixed number of ``theta`` rows times the whole
``A`` axis (or fixed pieces of it, where one ``A`` axis exceeds the chunk), one ``e`` value each;
the last ``theta`` block and the last ``A`` piece are padded, so one compilation serves every
block. Blocks are chunks of the store (resumable) and are dealt out to the local devices, each
device running the same one-device program on whole blocks (bit-identical to one device), and
under ``jax.distributed`` to the processes (block ``c`` to process ``c % P``).
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import batch
from . import store as _store
from .progress import Progress
from .store import ChunkStore, SweepError

# Chunks, and each device's block of a chunk, are multiples of this many points. XLA's CPU code
# for a batch treats the points of a vector-width group alike but may round differently in a
# remainder loop; with aligned blocks every point sees the same code whatever the chunk size or
# device count, and atlases are bit-identical (measured: blocks of 8 points differ, 16 and up agree).
ALIGN = 64

__all__ = ["ALIGN", "BlockGrid", "map_blocks", "map_grid"]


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


def _effective_chunk(chunk_size: int, total: int) -> int:
    """Return the chunk size used: a multiple of :data:`ALIGN`, no larger than the grid needs."""
    if int(chunk_size) != chunk_size or int(chunk_size) < 1:
        raise SweepError(f"chunk size {chunk_size} must be an integer >= 1")
    return min(batch.round_up(chunk_size, ALIGN), batch.round_up(total, ALIGN))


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
        idx = batch.padded_index(start, stop, size)
        return [a[i] for a, i in zip(self.axes, np.unravel_index(idx, self.shape))]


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
             progress=None, store: ChunkStore | None = None, memory_check: bool = True, label: str = "sweep"):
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
    call = batch.round_up(grid.chunk, ALIGN * len(devices))  # each device gets an aligned block
    n_axes, n_constants = len(axes), len(constants)
    specs = _field_specs(point, n_axes, n_constants, dtype)
    per_point = sum(int(np.prod(s, dtype=np.int64)) * d.itemsize for s, d in specs.values())
    if memory_check:
        _store.check_memory(grid.total, per_point)

    misses = _executable.cache_info().misses
    exe = _executable(point, n_axes, n_constants, call, devices, dtype, parallel)
    compile_seconds = exe.compile_seconds if _executable.cache_info().misses > misses else 0.0  # 0: reused
    working = exe.working_bytes * (len(devices) if devices[0].platform == "cpu" else 1)  # host devices share RAM
    if memory_check:
        _store.check_memory(grid.total, per_point, working=working, chunk=call)
    flat = {k: np.empty((grid.total,) + s, d) for k, (s, d) in specs.items()}
    index, count = _process_split()
    mine = [c for c in range(grid.n_chunks) if c % count == index]
    t0 = time.perf_counter()
    bar = Progress(sum(grid.bounds(c)[1] - grid.bounds(c)[0] for c in mine), progress if index == 0 else False,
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
    unsaved = []  # computed chunks not yet handed to the store (see ChunkStore.delay)

    def save_unsaved():
        for u in unsaved:
            start, stop = grid.bounds(u)
            store.save(u, {k: v[start:stop] for k, v in flat.items()})  # views: flat keeps them
        unsaved.clear()

    try:
        # Chunk c + 1 is dispatched before chunk c is fetched, and the store writes on its own
        # thread: the devices compute while the host copies and writes.
        for c, out in batch.pipeline(lambda c: exe.launch(grid.coordinates(c, call), constants), exe.fetch, todo):
            start, stop = grid.bounds(c)
            store_chunk(c, {k: v[: stop - start] for k, v in out.items()})
            if store is not None:
                unsaved.append(c)
                if time.perf_counter() - t0 >= store.delay:
                    save_unsaved()
            computed += 1
            computed_points += stop - start
            done += stop - start
            bar.update(done)
    except BaseException:
        if store is not None:
            save_unsaved()  # interrupted: everything computed goes to disk, for the resume
        raise
    finally:
        bar.close()
        if store is not None:
            store.flush()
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
# Block mode: a kernel of (theta row, e, A row) on blocks of theta rows x the A axis.
# ----------------------------------------------------------------------------------------


class BlockGrid:
    """The grid ``theta x e x A`` cut into blocks of ``rows`` theta values x ``cols`` A values, one e each.

    ``rows * cols`` is at most the chunk size (at least one row): ``cols`` is the whole ``A`` axis when
    it fits in a chunk, else the axis is cut into equal pieces of at most a chunk; the ``theta`` axis is
    cut into as few blocks as fit, of equal size (the last one padded by less than a block's count). Blocks are numbered
    with the ``theta`` block slowest, then ``e``, then the ``A`` piece, so the blocks of one ``theta``
    block are one contiguous slab of the C-ordered ``(N_theta, N_e, N_A)`` result.
    """

    def __init__(self, theta, e, amplitude, chunk: int):
        self.theta, self.e, self.amplitude = (np.asarray(a, np.float64).reshape(-1) for a in (theta, e, amplitude))
        self.shape = (self.theta.size, self.e.size, self.amplitude.size)
        self.total = int(np.prod(self.shape, dtype=np.int64))
        chunk = int(chunk)
        n_a = self.amplitude.size
        self.pieces = -(-n_a // chunk)  # A pieces per row
        self.cols = -(-n_a // self.pieces)
        rows = min(max(1, chunk // self.cols), self.theta.size)  # the most that fit in a chunk
        self.theta_blocks = -(-self.theta.size // rows)
        # Equal blocks: as many as the largest needs, but no longer than the axis requires, so
        # the last block is not mostly padding (400 rows in chunks of 250 became 250 + 150 padded).
        self.rows = -(-self.theta.size // self.theta_blocks)
        self.n_chunks = self.theta_blocks * self.e.size * self.pieces

    def index(self, c: int) -> tuple[int, int, int]:
        """Return ``(theta block, e index, A piece)`` of block ``c``."""
        tb, rest = divmod(int(c), self.e.size * self.pieces)
        j, p = divmod(rest, self.pieces)
        return tb, j, p

    def slices(self, c: int) -> tuple[slice, int, slice]:
        tb, j, p = self.index(c)
        t0, a0 = tb * self.rows, p * self.cols
        return (slice(t0, min(t0 + self.rows, self.shape[0])), j,
                slice(a0, min(a0 + self.cols, self.shape[2])))

    def points(self, c: int) -> int:
        ts, _, as_ = self.slices(c)
        return (ts.stop - ts.start) * (as_.stop - as_.start)

    def arguments(self, c: int) -> tuple[np.ndarray, float, np.ndarray]:
        """Return the padded ``theta`` rows, the ``e`` value and the padded ``A`` piece of block ``c``."""
        ts, j, as_ = self.slices(c)
        theta = self.theta[batch.padded_index(ts.start, ts.stop, self.rows)]
        amplitude = self.amplitude[batch.padded_index(as_.start, as_.stop, self.cols)]
        return theta, self.e[j], amplitude

    def block_shape(self, c: int) -> tuple[int, int, int]:
        """Return the shape ``(rows, 1, cols)`` of block ``c`` in the result (unpadded)."""
        ts, _, as_ = self.slices(c)
        return ts.stop - ts.start, 1, as_.stop - as_.start


class _BlockProgram(NamedTuple):
    programs: tuple  # one compiled kernel per device
    compile_seconds: float
    working_bytes: int


#: A sweep of at most this many points compiles its block kernel with the classic CPU emitters: there
#: compilation is most of the sweep (2-3 s saved a kernel), and running slower costs less than that.
SMALL_SWEEP = 32768


def _block_compiler_options(platform: str = "cpu", points: int | None = None) -> dict | None:
    """XLA's default CPU emitters for the block kernels of large sweeps, where ``XLA_FLAGS`` chose the classic ones.

    The command line and the tests compile with XLA's classic CPU emitters (:mod:`wedgejax.cli.compiler`:
    half the compile time of the per-point programs), but the block kernels run slower with them
    (``python benchmarks/run.py --only compilation``: the (1,1) kernel 1.5 times, the exact one 1.1
    times; the coexistence counts' up to 1.7 times), and the block kernels are where a large sweep
    spends its time: a sweep of more than :data:`SMALL_SWEEP` ``points`` (or of an unknown size)
    keeps the default emitters. A small one (a quick figure, a test, a zoom of the explorer)
    compiles 2-3 s faster with the classic ones and keeps them: the same classes
    (tests/test_compiler.py), a spectral radius that may differ in its last bits. Only where
    ``XLA_FLAGS`` names the flag, so an XLA that does not know the option is never asked for it;
    and only for CPU devices (the option is XLA:CPU's; other backends get no options).
    """
    from ..cli.compiler import NAME

    if points is not None and points <= SMALL_SWEEP:
        return None
    return {NAME: True} if platform == "cpu" and NAME in os.environ.get("XLA_FLAGS", "") else None


@functools.lru_cache(maxsize=32)
def _block_program(kernel: Callable, rows: int, cols: int, n_constants: int, devices: tuple, dtype,
                   points: int | None = None) -> _BlockProgram:
    """Compile ``kernel(theta[rows], e, amplitude[cols], *constants)`` for each device (cached).

    ``points``: the size of the whole sweep, which chooses the emitters (:func:`_block_compiler_options`).
    """
    t0 = time.perf_counter()
    lower = getattr(kernel, "lower", None)

    def compile_for(device):
        where = jax.sharding.SingleDeviceSharding(device)
        args = [jax.ShapeDtypeStruct((rows,), dtype, sharding=where), jax.ShapeDtypeStruct((), dtype, sharding=where),
                jax.ShapeDtypeStruct((cols,), dtype, sharding=where)]
        args += [jax.ShapeDtypeStruct((), dtype, sharding=where)] * n_constants
        return lower(*args).compile(_block_compiler_options(device.platform, points))

    if lower is None:  # not a jax.jit function: called as it is (compiled on its first call)
        return _BlockProgram(tuple(kernel for _ in devices), 0.0, 0)
    if len(devices) == 1:
        programs = [compile_for(devices[0])]
    else:  # XLA compiles outside the GIL: one thread per device
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(len(devices), os.cpu_count() or 1)) as pool:
            programs = list(pool.map(compile_for, devices))
    return _BlockProgram(tuple(programs), time.perf_counter() - t0, _memory(programs[0]))


class _Finish:
    """The ``finish`` program of a staged block kernel (:class:`wedgejax.kernels.Stages`), compiled on first use.

    ``finish(i, args, outputs)`` returns the outputs of the block with arguments ``args`` on device
    ``i`` after ``stages.finish``: one compilation per device, the first time a block needs it
    (through the program store where the sweep has one), with the emitters of the sweep's size.
    """

    def __init__(self, stages, shapes: dict, specs: list, devices: tuple, points: int, programs, program_name):
        self.stages, self.devices, self.points = stages, devices, points
        self.names = list(shapes)
        self.specs = [*specs, *(jax.ShapeDtypeStruct(shapes[k].shape, shapes[k].dtype) for k in self.names)]
        self.programs, self.program_name = programs, program_name
        self.compiled = {}
        self.compile_seconds = 0.0

    def _flat(self, *args):
        count = len(args) - len(self.names)
        return self.stages.finish(*args[:count], dict(zip(self.names, args[count:])))

    def __call__(self, i: int, args: tuple, outputs: dict) -> dict:
        if i not in self.compiled:
            t0 = time.perf_counter()
            stored = self.programs is not None and self.program_name is not None
            fn = self.programs.jitted(self.program_name, self._flat, self.specs) if stored else jax.jit(self._flat)
            device = self.devices[i]
            where = jax.sharding.SingleDeviceSharding(device)
            specs = [jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=where) for s in self.specs]
            self.compiled[i] = fn.lower(*specs).compile(_block_compiler_options(device.platform, self.points))
            self.compile_seconds += time.perf_counter() - t0
        return self.compiled[i](*args, *(outputs[k] for k in self.names))


def _gather_blocks(results: dict, grid: BlockGrid, mine: list[int], index: int, count: int) -> None:
    """Fill the other processes' blocks of ``results`` (in place) from an all-gather of everyone's share."""
    from jax.experimental import multihost_utils

    per = -(-grid.n_chunks // count)
    packed = {}
    for k, arr in results.items():
        buf = np.zeros((per, grid.rows, 1, grid.cols), arr.dtype)
        for i, c in enumerate(mine):
            ts, j, as_ = grid.slices(c)
            buf[i, : ts.stop - ts.start, :, : as_.stop - as_.start] = arr[ts, j:j + 1, as_]
        packed[k] = buf.view(np.uint8) if buf.dtype == np.bool_ else buf
    gathered = multihost_utils.process_allgather(packed)
    for k, arr in results.items():
        g = np.asarray(gathered[k])
        if arr.dtype == np.bool_:
            g = g.view(np.bool_)
        for c in range(grid.n_chunks):
            p, i = c % count, c // count
            if p == index:
                continue
            ts, j, as_ = grid.slices(c)
            arr[ts, j:j + 1, as_] = g[p, i, : ts.stop - ts.start, :, : as_.stop - as_.start]


def map_blocks(kernel: Callable, theta, e, amplitude, constants=(), *, chunk_size: int = 100_000, devices=None,
               progress=None, store: ChunkStore | None = None, memory_check: bool = True, label: str = "sweep",
               fields: dict | None = None, on_block: Callable | None = None, programs=None, program_name=None):
    """Return ``kernel`` evaluated on the grid ``theta x e x amplitude`` in blocks; ``(results, run)``.

    ``kernel(theta_row, e, amplitude_row, *constants)`` takes a 1-D ``theta`` row, a scalar ``e`` and
    a 1-D ``A`` row and returns a dict of ``(len(theta_row), len(amplitude_row))`` arrays (the
    interface of :func:`wedgejax.kernels.atlas_kernel`); it must be one object from call to call (a
    jitted function is compiled once per device, ahead of time). ``fields``: name -> numpy dtype of
    the outputs to keep (default: every output, in its own dtype; a float output may be kept in a
    smaller float, e.g. float32). Returns ``results``, name -> ``(N_theta, N_e, N_A)`` array, and
    ``run`` as :func:`map_grid`'s (``chunks`` are blocks; ``block`` gives their shape), with
    ``<name>_count`` for every boolean output not kept (e.g. ``recomputed_count``). ``on_block(c)``
    is called once block ``c`` is in ``results`` (loaded or computed; the arrays may be read then).
    Blocks are dealt out to ``devices`` (default all local devices) and, under ``jax.distributed``,
    to the processes; ``store`` keeps completed blocks for resuming. ``programs``: a store of
    exported programs (:class:`wedgejax.cli.cache.ProgramStore`, the command line's) from which the
    kernel is loaded, by ``program_name``, instead of traced (a second call of a verb skips tracing
    and lowering; its compilation is a hit of the persistent cache). A kernel with ``stages``
    (:class:`wedgejax.kernels.Stages`) runs its ``first`` program on every block and its ``finish``
    only on the blocks where the flag is set (compiled when the first such block comes): the same
    results as the kernel itself. A kernel with ``bound_constants`` (:class:`wedgejax.kernels.FamilyKernel`:
    one family's ``n`` and ``m`` of a program shared by the families) runs its ``program`` with them
    appended to ``constants``, so every family compiles, stores and loads the same program.
    """
    bound = getattr(kernel, "bound_constants", None)
    if bound is not None:
        kernel, constants = kernel.program, (*constants, *bound)
    dtype = jnp.result_type(float)
    devices = tuple(jax.local_devices() if devices is None else devices)
    total = int(np.size(theta) * np.size(e) * np.size(amplitude))
    grid = BlockGrid(theta, e, amplitude, _effective_chunk(chunk_size, total))
    n_constants = len(constants)
    specs = [jax.ShapeDtypeStruct((grid.rows,), dtype), jax.ShapeDtypeStruct((), dtype),
             jax.ShapeDtypeStruct((grid.cols,), dtype), *[jax.ShapeDtypeStruct((), dtype)] * n_constants]
    stages = getattr(kernel, "stages", None)  # wedgejax.kernels.Stages: its finish only where a block needs it
    finish_name = None
    if stages is not None:
        kernel = stages.first
        if program_name is not None:
            program_name, finish_name = (*program_name, "first"), (*program_name, "finish")
    if programs is not None and program_name is not None:
        kernel = programs.jitted(program_name, kernel, specs)
    shapes = jax.eval_shape(kernel, *specs)
    out_dtypes = {k: np.dtype(v.dtype) for k, v in shapes.items()}
    keep = dict(out_dtypes) if fields is None else {k: np.dtype(d) for k, d in fields.items()}
    missing = set(keep) - set(out_dtypes)
    if missing:
        raise SweepError(f"the kernel returns no {', '.join(sorted(missing))}")
    counted = [k for k, d in out_dtypes.items() if k not in keep and d == np.bool_]
    per_point = sum(d.itemsize for d in keep.values())
    if memory_check:
        _store.check_memory(grid.total, per_point)
    misses = _block_program.cache_info().misses
    prog = _block_program(kernel, grid.rows, grid.cols, n_constants, devices, dtype, grid.total)
    compile_seconds = prog.compile_seconds if _block_program.cache_info().misses > misses else 0.0
    working = prog.working_bytes * (len(devices) if devices[0].platform == "cpu" else 1)
    if memory_check:
        _store.check_memory(grid.total, per_point, working=working, chunk=grid.rows * grid.cols)
    results = {k: np.empty(grid.shape, d) for k, d in keep.items()}
    counts = dict.fromkeys(counted, 0)
    index, count = _process_split()
    mine = [c for c in range(grid.n_chunks) if c % count == index]
    t0 = time.perf_counter()
    bar = Progress(sum(grid.points(c) for c in mine), progress if index == 0 else False, label=label)
    done = loaded = computed = computed_points = 0

    host = [0.0]  # seconds spent copying blocks into the results (the host's share of the work)

    def put(c, data):
        t = time.perf_counter()
        ts, j, as_ = grid.slices(c)
        for k, arr in results.items():
            arr[ts, j:j + 1, as_] = data[k]
        if on_block is not None:
            on_block(c)
        host[0] += time.perf_counter() - t

    todo = []
    for c in mine:
        data = None
        if store is not None:
            shape = grid.block_shape(c)
            data = store.load(c, {k: (shape, d) for k, d in keep.items()})
        if data is None:
            todo.append(c)
        else:
            put(c, data)
            loaded += 1
            done += grid.points(c)
    if done:
        bar.resume(done)
    unsaved = []

    def save_unsaved():
        for u in unsaved:
            ts, j, as_ = grid.slices(u)
            store.save(u, {k: arr[ts, j:j + 1, as_] for k, arr in results.items()})  # views: results keeps them
        unsaved.clear()

    placed = [[jax.device_put(np.asarray(x, dtype), d) for x in constants] for d in devices]
    width = len(devices)
    groups = [todo[i:i + width] for i in range(0, len(todo), width)]

    def arguments(c, i):
        th, ev, am = grid.arguments(c)
        return (jax.device_put(th.astype(dtype), devices[i]), jax.device_put(np.asarray(ev, dtype), devices[i]),
                jax.device_put(am.astype(dtype), devices[i]), *placed[i])

    def launch(group):
        return [(c, i, program(*arguments(c, i))) for i, (c, program) in enumerate(zip(group, prog.programs))]

    finish = _Finish(stages, shapes, specs, devices, grid.total, programs, finish_name)

    def fetch(handles):
        fetched = []
        for c, i, h in handles:
            r, _, q = grid.block_shape(c)
            if stages is not None and np.any(np.asarray(h[stages.flag])[:r, :q]):
                h = finish(i, arguments(c, i), h)
            fetched.append((c, {k: np.asarray(v)[:r, :q] for k, v in h.items()}))
        return fetched

    try:
        # Group g + 1 is dispatched before group g is fetched: the devices compute while the host copies.
        for _, fetched in batch.pipeline(launch, fetch, groups):
            for c, out in fetched:
                put(c, {k: out[k][:, None, :] for k in keep})
                for k in counted:
                    counts[k] += int(np.count_nonzero(out[k]))
                if store is not None:
                    unsaved.append(c)
                    if time.perf_counter() - t0 >= store.delay:
                        save_unsaved()
                computed += 1
                computed_points += grid.points(c)
                done += grid.points(c)
            bar.update(done)
    except BaseException:
        if store is not None:
            save_unsaved()  # interrupted: everything computed goes to disk, for the resume
        raise
    finally:
        bar.close()
        if store is not None:
            store.flush()
    seconds = time.perf_counter() - t0
    if count > 1:
        _gather_blocks(results, grid, mine, index, count)
    run = {
        "points": grid.total,
        "chunk_size": grid.rows * grid.cols,
        "chunks": grid.n_chunks,
        "chunks_computed": computed,
        "chunks_loaded": loaded,
        "seconds": seconds,
        "compile_seconds": compile_seconds + finish.compile_seconds,
        "points_per_second": computed_points / seconds if computed_points and seconds > 0 else float("nan"),
        "devices": [str(d) for d in devices],
        "process_index": index,
        "process_count": count,
        "mode": "blocks",
        "block": [grid.rows, grid.cols],
        "copy_seconds": host[0],
    }
    for k, v in counts.items():
        run[f"{k}_count"] = v
    return results, run
