"""Atlas files: the chunk store that makes sweeps resumable, atomic writes, ``.npz`` save and load.

* :func:`atomic_write` is the one way the package writes a file that must never be seen
  half-written: a temporary file in the same folder, renamed over the target when complete.
* :class:`ChunkStore` keeps the completed chunks of one sweep in ``OUT.partial/<key>/``; the
  writes go through a writer thread, so the devices compute the next chunks meanwhile, and chunks
  found there on a resume are read, never rewritten.
* :func:`save_atlas` / :func:`load_atlas` write and read the :class:`Atlas`; :func:`load` returns
  the file's labelled arrays (:class:`AtlasFile`, with ``.to_xarray()``).
* :func:`check_memory` is the one check that a grid's results fit in memory.

The file (``numpy.load(path, allow_pickle=False)`` reads it alone): the coordinates ``theta_deg``,
``e``, ``amplitude_deg`` or ``amplitude_m`` (and the package's ``theta`` [rad], ``amplitude``), the
per-point ``exists``, ``stable`` (bool), ``stability``, ``reason`` (int8 codes, labels in
``stability_labels``, ``reason_labels``), ``spectral_radius``, ``state``, ``flight_times``,
``multipliers`` where kept, ``orbits``, ``stable_orbits`` (int8 counts, coexistence sweeps only),
and ``metadata``, ``run``: 0-d string arrays holding JSON
(``json.loads(z["metadata"].item())``; files written before format 2 hold 1-element arrays, still read).
The codes and flags are deflated (they compress a hundredfold; at level
:data:`COMPRESS_LEVEL`, the fastest: a higher level saves a few kB and costs more time than the
sweep); the floating-point arrays are stored as they are (deflate saves under half of them),
except a constant one (the NaN radius of a sweep without it), which deflates to almost nothing.

dtypes: ``exists``, ``stable`` bool; ``stability``, ``reason``, ``orbits``, ``stable_orbits``
int8; ``spectral_radius`` float64, or float32 where ``metadata["dtypes"]["spectral_radius"]`` says
so (block-mode sweeps with ``precision="mixed"``: the radius in the precision asked for).
:func:`load_atlas` and :func:`load` return each array in its stored dtype.
"""

from __future__ import annotations

import contextlib
import json
import zlib
import os
import queue
import shutil
import tempfile
import threading
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..multipliers import LABELS, Stability
from ..reasons import Reason

FORMAT = "wedgejax-sweep"
# 2: ``metadata`` and ``run`` are 0-d string arrays (1: one-element arrays; still read).
FORMAT_VERSION = 2
AXES = ("theta", "e", "amplitude")
STATE_COMPONENTS = ("vr", "vn", "r", "phase")
# Fraction of the available memory a sweep may plan to use for its results and one chunk.
MEMORY_FRACTION = 0.8
# Completed chunks waiting for the writer thread; bounds the memory the writes may hold back.
WRITE_QUEUE = 4
# A sweep that writes its whole atlas at the end keeps chunks on disk only once it has run this
# long [s] (or when interrupted): a shorter one would lose less than this, and writes nothing twice.
CHECKPOINT_SECONDS = 5.0
# zlib level of the deflated codes and flags: 1 is several times faster than the default 6 and the
# files are a few kB larger (they are a hundredfold smaller than stored either way).
COMPRESS_LEVEL = 1
# Bytes per piece when a constant array is deflated: each piece deflates to the same bytes.
_CONSTANT_PIECE = 1 << 20

__all__ = ["Atlas", "AtlasFile", "ChunkStore", "SweepError", "atomic_write", "available_memory", "check_memory",
           "check_output", "load", "load_atlas", "save_atlas", "sweep_metadata"]


class SweepError(ValueError):
    """Bad sweep arguments (a grid, a path, a file); the message is one line for the user."""


class Atlas(NamedTuple):
    """The result of :func:`wedgejax.sweep.sweep`: per-point results on the grid ``theta x e x amplitude``.

    Coordinates are 1-D, in the package's units (``theta`` [rad], ``e``, ``amplitude`` [rad for
    rotational/exact, m for linear/square]). Every per-point array has shape
    ``(N_theta, N_e, N_A)`` (singleton axes kept), then its own trailing axis:

    * ``exists`` bool; ``reason`` int8 :class:`~wedgejax.reasons.Reason` code (OK where it exists);
    * ``stability`` int8 :class:`~wedgejax.multipliers.Stability` code (NONE where no orbit);
    * ``spectral_radius`` float (NaN where no orbit);
    * ``state`` ``(..., 4)`` post-impact fixed point ``(V_r, V_n, R, phase)`` and ``flight_times``
      ``(..., k)`` [s], or None when not kept (see :func:`wedgejax.sweep.sweep`);
    * ``multipliers`` complex ``(..., d)`` or None unless requested;
    * ``orbits``, ``stable_orbits`` int8: how many orbits of the family exist at the point and how
      many are stable, or None unless the sweep ran with ``coexistence=True`` (the last two
      fields, with defaults: positional construction with the first twelve still works).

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
    orbits: np.ndarray | None = None
    stable_orbits: np.ndarray | None = None

    @property
    def stable(self) -> np.ndarray:
        """Return True where the orbit exists and is exponentially stable."""
        return self.stability == Stability.STABLE

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.exists.shape


# ----------------------------------------------------------------------------------------
# Writing files atomically.
# ----------------------------------------------------------------------------------------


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


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb"):
    """Yield a file open on a temporary file beside ``path``; renamed to ``path`` when the block succeeds.

    Readers see the old file or the complete new one, never a part: the rename is atomic on one
    file system. On any exception (KeyboardInterrupt included) the temporary file is removed and
    ``path`` is left as it was. The new file gets the usual permissions (``0o666 & ~umask``).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        _publish(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


# ----------------------------------------------------------------------------------------
# Memory.
# ----------------------------------------------------------------------------------------


def available_memory() -> int:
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


def check_memory(points: int, bytes_per_point: int, *, working: int = 0, chunk: int = 0, hint: str = "") -> None:
    """Raise :class:`SweepError` unless ``points`` results of ``bytes_per_point`` bytes fit in memory.

    The results must fit in :data:`MEMORY_FRACTION` of :func:`available_memory`, and so must the
    results plus ``working`` bytes (one ``chunk``-point call's arguments, outputs, temporaries).
    ``hint`` is appended to the message when the results alone do not fit.
    """
    need, have = int(points) * int(bytes_per_point), available_memory()
    if need > MEMORY_FRACTION * have:
        raise SweepError(f"the grid of {points:.4g} points needs {_gb(need)} for its results, more than the "
                         f"{_gb(have)} of memory available, even chunked; sweep a smaller grid or in parts{hint}")
    if need + working > MEMORY_FRACTION * have:
        raise SweepError(f"one chunk of {chunk} points needs {_gb(working)} of working memory on top of "
                         f"{_gb(need)} of results: use a smaller chunk size")


# ----------------------------------------------------------------------------------------
# The chunk store.
# ----------------------------------------------------------------------------------------


class ChunkStore:
    """Completed chunks of one sweep on disk: ``<dir>/chunk_XXXXXXX.npz``, each written atomically.

    :meth:`save` hands the chunk to a writer thread and returns at once (at most
    :data:`WRITE_QUEUE` chunks wait; then it blocks); :meth:`flush` waits for every write and
    re-raises the first error a write met. ``reuse=False``: stored chunks are ignored (and
    overwritten). ``delay`` [s]: :func:`~wedgejax.sweep.map_grid` hands chunks over only once it
    has run this long, or when it is interrupted; the chunks of a run that ends sooner are never
    written (for callers that write the whole result themselves, as :func:`~wedgejax.sweep.sweep`
    does with :data:`CHECKPOINT_SECONDS`). Raises :class:`SweepError` when the folder cannot be
    made (a file in the way).
    """

    def __init__(self, directory: Path, description: dict, reuse: bool = True, delay: float = 0.0):
        self.dir = Path(directory)
        self.reuse = reuse
        self.delay = float(delay)
        for parent in reversed([self.dir, *self.dir.parents]):
            if parent.exists() and not parent.is_dir():
                raise SweepError(f"{parent} is a file, where the completed chunks of this sweep are kept; "
                                 "remove it or choose another --out")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SweepError(f"cannot create {self.dir}: {err.strerror or err}") from None
        info = self.dir / "arguments.json"
        if not info.exists():
            with atomic_write(info) as f:
                f.write(json.dumps(description, indent=1).encode())
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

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

    def write(self, c: int, data: dict) -> None:
        """Write chunk ``c`` now (uncompressed: the codes are int8, the floats in their computed precision)."""
        with atomic_write(self.path(c)) as f:
            np.savez(f, **data)

    def _writer(self) -> None:
        while True:
            job = self._queue.get()
            try:
                if job is None:
                    return
                if self._error is None:
                    self.write(*job)
            except BaseException as err:  # reported by the next save or flush
                self._error = err
            finally:
                self._queue.task_done()

    def save(self, c: int, data: dict) -> None:
        """Queue chunk ``c`` for writing (the arrays must not change afterwards)."""
        self._raise()
        if self._thread is None:
            self._queue = queue.Queue(WRITE_QUEUE)
            self._thread = threading.Thread(target=self._writer, name="wedgejax-chunk-writer", daemon=True)
            self._thread.start()
        self._queue.put((c, data))

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def flush(self) -> None:
        """Wait until every queued chunk is on disk; re-raise a write's error."""
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = self._queue = None
        self._raise()

    def discard(self) -> None:
        """Remove the chunks (after the atlas is written); the parent too when no other sweep uses it."""
        self.flush()
        shutil.rmtree(self.dir, ignore_errors=True)
        try:
            self.dir.parent.rmdir()
        except OSError:
            pass

    def has_chunks(self) -> bool:
        return any(self.dir.glob("chunk_*.npz"))


# ----------------------------------------------------------------------------------------
# Atlas files.
# ----------------------------------------------------------------------------------------


def _json_field(arr) -> dict:
    """Return the JSON held by a 0-d (format 2) or one-element (format 1) string array."""
    return json.loads(str(np.asarray(arr).reshape(-1)[0]))


def sweep_metadata(path) -> dict | None:
    """Return the metadata of a wedgejax sweep file (reading nothing else), or None for any other file."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = _json_field(z["metadata"])
    except Exception:
        return None
    return meta if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def check_output(path: Path) -> None:
    """Raise SweepError unless ``path`` can be written and holds nothing but a wedgejax sweep."""
    path = Path(path)
    if path.is_dir():
        raise SweepError(f"{path} is a directory; give a file name such as {path / 'atlas.npz'}")
    parent = path.parent
    if not parent.is_dir():
        raise SweepError(f"cannot write {path}: directory {parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=".wedgejax-write-test.")
        os.close(fd)
        os.remove(tmp)
    except OSError as err:
        raise SweepError(f"cannot write {path}: {err.strerror or err}") from None
    if path.exists() and sweep_metadata(path) is None:
        raise SweepError(f"{path} exists and is not a wedgejax sweep; not overwriting it (choose another --out)")
    partial = Path(str(path) + ".partial")
    if partial.exists() and not partial.is_dir():
        raise SweepError(f"{partial} is a file, where the completed chunks of this sweep are kept; remove it or "
                         "choose another --out")


def _amplitude_unit(meta: dict) -> str:
    unit = meta.get("units", {}).get("amplitude")
    if unit in ("rad", "m"):
        return unit
    from ..registry import amplitude_unit

    return amplitude_unit(meta.get("model", "rotational"))


def _constant(value: np.ndarray) -> bool:
    """True for a broadcast of one value (every stride 0, e.g. ``np.broadcast_to(nan, shape)``)."""
    return value.size > 1 and value.ndim > 0 and all(s == 0 for s in value.strides)


class _RepeatedDeflate:
    """A raw-deflate compressor that deflates a repeated piece once: after a full flush every copy of
    the piece deflates to the same bytes, so those are cached (the stream is a valid deflate stream)."""

    def __init__(self, level: int, piece):
        self._co = zlib.compressobj(level, zlib.DEFLATED, -15)
        self._piece, self._cached = piece, None

    def compress(self, data):
        if data is self._piece and self._cached is not None:
            return self._cached
        out = self._co.compress(data) + self._co.flush(zlib.Z_FULL_FLUSH)
        if data is self._piece:
            self._cached = out
        return out

    def flush(self):
        return self._co.flush()


def _write_constant(member, value: np.ndarray) -> None:
    """Write the constant array ``value`` as ``.npy`` data to the zip member, piece by piece."""
    count = value.size
    per = min(max(1, _CONSTANT_PIECE // value.itemsize), count)
    piece = np.full(per, value.reshape(-1)[0], value.dtype).tobytes()  # bytes: zipfile passes them on as they are
    if getattr(member, "_compressor", None) is not None:  # zipfile's writer: deflate the piece once
        member._compressor = _RepeatedDeflate(COMPRESS_LEVEL, piece)
    header = np.lib.format.header_data_from_array_1_0(np.empty((0,), value.dtype))
    header["shape"] = value.shape
    np.lib.format.write_array_header_1_0(member, header)
    for _ in range(count // per):
        member.write(piece)
    rest = count % per
    if rest:
        member.write(piece[: rest * value.itemsize])


def _write_npz(f, arrays: dict, compress: bool) -> None:
    """Write ``arrays`` as an ``.npz`` to the open file ``f``: codes deflated, floats stored as they are."""
    with zipfile.ZipFile(f, "w", allowZip64=True) as zf:
        for name, value in arrays.items():
            value = np.asanyarray(value)
            constant = compress and value.dtype.kind in "biufc" and _constant(value)
            deflate = compress and (value.dtype.kind in "biuU" or constant)
            method = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            if deflate:
                try:
                    info.compress_level = COMPRESS_LEVEL  # the member's level, Python 3.13 on
                except AttributeError:
                    info._compresslevel = COMPRESS_LEVEL  # its name in Python 3.7-3.12
            with zf.open(info, "w", force_zip64=True) as member:
                if constant:
                    _write_constant(member, value)
                elif value.dtype.kind in "biufc" and value.flags.c_contiguous:
                    # The header, then the array's own buffer: no per-block copies (write_array's way).
                    np.lib.format.write_array_header_1_0(member, np.lib.format.header_data_from_array_1_0(value))
                    member.write(value.reshape(-1).view(np.uint8).data)
                else:
                    np.lib.format.write_array(member, value, allow_pickle=False)


def save_atlas(path, atlas: Atlas, compress: bool = True) -> None:
    """Write ``atlas`` to ``path`` as ``.npz``, loadable by ``numpy.load(path, allow_pickle=False)``.

    The arrays are listed in the module docstring. ``compress``: deflate the codes, flags and
    labels (the floating-point arrays are always stored as they are). Written with
    :func:`atomic_write`: never half-written.
    """
    meta = dict(atlas.metadata)
    degrees = _amplitude_unit(meta) == "rad"
    arrays = {
        "theta": atlas.theta,
        "theta_deg": np.rad2deg(atlas.theta),
        "e": atlas.e,
        "amplitude": atlas.amplitude,
        ("amplitude_deg" if degrees else "amplitude_m"): np.rad2deg(atlas.amplitude) if degrees else atlas.amplitude,
        "exists": atlas.exists,
        "stable": atlas.stable,
        "stability": atlas.stability,
        "reason": atlas.reason,
        "spectral_radius": atlas.spectral_radius,
        "stability_labels": np.asarray(LABELS),
        "reason_labels": np.asarray([r.name.lower() for r in Reason]),
        "metadata": np.asarray(json.dumps(meta)),
        "run": np.asarray(json.dumps(atlas.run, default=str)),
    }
    for name in ("state", "flight_times", "multipliers", "orbits", "stable_orbits"):
        value = getattr(atlas, name)
        if value is not None:
            arrays[name] = value
    with atomic_write(path) as f:
        _write_npz(f, arrays, compress)


def load_atlas(path) -> Atlas:
    """Return the :class:`Atlas` stored by :func:`save_atlas` (raises SweepError for other files)."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as err:
        raise SweepError(f"{path} is not a wedgejax sweep: {err}") from None
    with z:
        try:
            meta = _json_field(z["metadata"])
        except Exception:
            raise SweepError(f"{path} is not a wedgejax sweep (no metadata)") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise SweepError(f"{path} is not a wedgejax sweep")
        run = _json_field(z["run"]) if "run" in z.files else {}

        def get(name):
            return z[name] if name in z.files else None

        return Atlas(z["theta"], z["e"], z["amplitude"], z["exists"], z["reason"], z["stability"],
                     z["spectral_radius"], get("state"), get("flight_times"), get("multipliers"), meta, run,
                     get("orbits"), get("stable_orbits"))


RESULTS = ("exists", "stable", "stability", "reason", "spectral_radius", "state", "flight_times", "multipliers",
           "orbits", "stable_orbits")


class AtlasFile(NamedTuple):
    """The labelled arrays of a sweep file (:func:`load`), in the file's units.

    ``coords``: ``theta_deg`` [deg], ``e``, and ``amplitude_deg`` [deg] or ``amplitude_m`` [m], in
    that order (the axes of every result); ``data``: the per-point arrays present in the file
    (``exists``, ``stable``, ``stability``, ``reason``, ``spectral_radius``, and ``state``,
    ``flight_times``, ``multipliers`` where kept), each of shape ``(N_theta, N_e, N_A, ...)``;
    ``metadata`` and ``run``: the file's JSON as dicts. ``file["e"]`` looks a name up in both.
    """

    coords: dict
    data: dict
    metadata: dict
    run: dict

    def __getitem__(self, name):
        if isinstance(name, str):
            return self.coords[name] if name in self.coords else self.data[name]
        return tuple.__getitem__(self, name)

    @property
    def dims(self) -> tuple[str, str, str]:
        return tuple(self.coords)

    def to_xarray(self):
        """Return an :class:`xarray.Dataset` of the results on the coordinates (needs xarray)."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("AtlasFile.to_xarray needs xarray, which is not installed (it is optional for "
                              "wedgejax): pip install xarray, or use .coords and .data, plain numpy arrays") from None
        dims = self.dims
        trailing = {"state": "state_component", "flight_times": "flight", "multipliers": "multiplier"}
        variables = {}
        for name, value in self.data.items():
            extra = (trailing[name],) if value.ndim == 4 else ()
            variables[name] = (dims + extra, value)
        coords = dict(self.coords)
        if "state" in self.data:
            coords["state_component"] = list(self.metadata.get("state_components", STATE_COMPONENTS))
        attrs = {"metadata": json.dumps(self.metadata), "run": json.dumps(self.run)}
        attrs.update({k: v for k, v in self.metadata.items() if isinstance(v, (str, int, float))})
        return xr.Dataset(variables, coords=coords, attrs=attrs)


def load(path) -> AtlasFile:
    """Return the labelled arrays of the sweep file ``path`` (:class:`AtlasFile`); SweepError for other files.

    Reads files of every format version (``metadata`` as a 0-d or a one-element string array).
    """
    atlas = load_atlas(path)
    degrees = _amplitude_unit(atlas.metadata) == "rad"
    coords = {"theta_deg": np.rad2deg(atlas.theta), "e": np.asarray(atlas.e)}
    if degrees:
        coords["amplitude_deg"] = np.rad2deg(atlas.amplitude)
    else:
        coords["amplitude_m"] = np.asarray(atlas.amplitude)
    data = {}
    for name in RESULTS:
        value = atlas.stable if name == "stable" else getattr(atlas, name)
        if value is not None:
            data[name] = np.asarray(value)
    return AtlasFile(coords, data, atlas.metadata, atlas.run)
