"""One batch evaluator: a compiled, batched function applied to many points in padded chunks.

Every caller that evaluates a pure function on a long list of points (atlases, boundary scans,
the exact model's classifier, the figures) needs the same three things:

* fixed call shapes, so that one compilation serves every call: the points are cut into chunks
  of ``chunk`` points and the last one is padded (a list shorter than one chunk is padded to a
  power-of-two *bucket*, so a few compilations serve every length);
* bounded memory: only one chunk is on the device at a time (plus the next one, dispatched
  before the previous one is fetched, so the host copies while the device computes);
* NumPy results of the points' own length, the padding cut off.

:func:`apply` does it for a function of whole batches (``jax.jit(jax.vmap(point))`` or a jitted
kernel that vmaps inside); :func:`pipeline` is the dispatch-ahead loop on its own, for callers
such as :func:`wedgejax.sweep.map_grid` that build their chunks themselves (devices, resume).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator

import jax
import numpy as np

__all__ = ["apply", "bucket", "pad", "padded_index", "pipeline", "round_up"]


def round_up(x: int, multiple: int) -> int:
    """Return the smallest multiple of ``multiple`` that is >= ``x``."""
    return -(-int(x) // int(multiple)) * int(multiple)


def bucket(count: int, minimum: int = 8) -> int:
    """Return the call size for ``count`` points: the smallest ``minimum * 2**k >= count``.

    Padding to these sizes wastes less than half a call and needs only ``log2(chunk / minimum)``
    compilations for every length below ``chunk``.
    """
    size = max(int(minimum), 1)
    while size < count:
        size *= 2
    return size


def pad(x, size: int) -> np.ndarray:
    """Return ``x`` padded along its first axis to ``size`` rows by repeating its first row.

    A real point is repeated, not zeros, so the padding evaluates like the data (no NaN warnings,
    no slow branches) and is cut off afterwards. ``x`` is returned as is when it is long enough.
    """
    x = np.asarray(x)
    if x.shape[0] >= size:
        return x
    fill = np.repeat(x[:1], size - x.shape[0], axis=0)
    return np.concatenate([x, fill], axis=0)


def padded_index(start: int, stop: int, size: int) -> np.ndarray:
    """Return ``size`` int64 indices ``start, start + 1, ...`` clipped at ``stop - 1`` (pads a chunk)."""
    idx = np.arange(start, start + size, dtype=np.int64)
    np.minimum(idx, stop - 1, out=idx)
    return idx


def pipeline(launch: Callable, fetch: Callable, items: Iterable) -> Iterator[tuple]:
    """Yield ``(item, fetch(launch(item)))`` for every item, launching the next item before fetching.

    ``launch`` must return at once (JAX dispatches asynchronously) and ``fetch`` wait for the result:
    then the devices compute item ``i + 1`` while the host copies, stores or draws item ``i``. At most
    two items are in flight, so memory stays bounded by the chunk size.
    """
    pending = None
    for item in items:
        launched = (item, launch(item))
        if pending is not None:
            yield pending[0], fetch(pending[1])
        pending = launched
    if pending is not None:
        yield pending[0], fetch(pending[1])


def _to_numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def apply(fn: Callable, arrays, constants=(), *, chunk: int, smallest: int | None = None):
    """Return ``fn(*arrays, *constants)`` evaluated in padded chunks, as NumPy arrays.

    ``fn`` maps batches (leading axis: points) to a pytree of arrays with the same leading axis,
    e.g. ``jax.jit(jax.vmap(point))``; it must be one object from call to call so that its
    compilations are reused. ``arrays`` have the same leading length ``N`` (any trailing shape);
    ``constants`` are passed unchanged to every call. Every call has ``chunk`` points, except when
    ``N < chunk`` and ``smallest`` is given: then the one call has ``bucket(N, smallest)`` points
    (at most ``chunk``). Returns the pytree of ``fn``'s outputs, each of leading length ``N``.
    ``N = 0`` returns empty arrays of the right shapes and dtypes without calling ``fn``.
    """
    arrays = [np.asarray(a) for a in arrays]
    count = arrays[0].shape[0]
    if any(a.shape[0] != count for a in arrays):
        raise ValueError(f"batch.apply: arrays of different lengths {[a.shape[0] for a in arrays]}")
    chunk = int(chunk)
    size = chunk if smallest is None or count >= chunk else min(bucket(count, smallest), chunk)
    if count == 0:
        specs = [jax.ShapeDtypeStruct((size,) + a.shape[1:], a.dtype) for a in arrays]
        shapes = jax.eval_shape(lambda *xs: fn(*xs, *constants), *specs)
        return jax.tree_util.tree_map(lambda s: np.empty((0,) + tuple(s.shape[1:]), s.dtype), shapes)
    total = round_up(count, size)
    padded = [pad(a, total) for a in arrays]
    starts = range(0, total, size)
    parts = [out for _, out in pipeline(lambda i: fn(*(a[i:i + size] for a in padded), *constants), _to_numpy,
                                        starts)]
    if len(parts) == 1:
        return jax.tree_util.tree_map(lambda x: x[:count], parts[0])
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:count], *parts)
