"""JAX's persistent compilation cache for the command line: compile once per machine, not per call.

Each ``wedgejax`` process would otherwise compile its programs again (seconds for ``boundary``).
The compiled programs are kept in the user's cache folder: ``$WEDGEJAX_CACHE_DIR`` if set, else
``$XDG_CACHE_HOME/wedgejax`` (``~/.cache/wedgejax``; ``~/Library/Caches/wedgejax`` on macOS).
``WEDGEJAX_NO_CACHE=1`` turns it off. The thresholds are lowered to zero so that the many small
programs of a verb are cached too. Only the command line switches it on; importing the package never does.
"""

from __future__ import annotations

import os
import pathlib
import sys


def cache_dir() -> pathlib.Path | None:
    """Return the folder of the compilation cache, or None where ``WEDGEJAX_NO_CACHE`` turns it off."""
    if os.environ.get("WEDGEJAX_NO_CACHE", "").strip() not in ("", "0"):
        return None
    explicit = os.environ.get("WEDGEJAX_CACHE_DIR", "").strip()
    if explicit:
        return pathlib.Path(explicit).expanduser()
    if sys.platform == "darwin":
        return pathlib.Path.home() / "Library" / "Caches" / "wedgejax"
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache") / "wedgejax"


def enable_compilation_cache() -> pathlib.Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir`; return the folder used.

    None where the cache is turned off or its folder cannot be made (then every call compiles,
    which is slower but correct).
    """
    folder = cache_dir()
    if folder is None:
        return None
    folder = folder / "jax"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK):
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    global _ACTIVE
    programs = folder.parent / "programs"
    try:
        programs.mkdir(exist_ok=True)
        _ACTIVE = ProgramStore(programs)
    except OSError:
        _ACTIVE = None
    return folder


# ----------------------------------------------------------------------------------------
# Exported programs: the persistent compilation cache keeps XLA's compiled code, but every process
# still traces and lowers its programs (Python running the model's functions on abstract values:
# most of a second call's time for ``boundary``). A :class:`ProgramStore` keeps the traced and
# lowered program itself (``jax.export``, serialised StableHLO) next to the compilation cache, so a
# second call deserialises it, and its compilation is a hit of the compilation cache.
# ----------------------------------------------------------------------------------------

_ACTIVE = None  # the ProgramStore of this process, set by enable_compilation_cache


def source_hash() -> str:
    """Return a hash of the package's source (every ``.py`` of ``wedgejax``) and of JAX's version.

    It is part of every stored program's key: a program exported by other code is never loaded.
    """
    import hashlib

    import jax
    import jaxlib

    root = pathlib.Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {sys.version}".encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:20]


class ProgramStore:
    """Exported (traced and lowered) programs in a folder, keyed by function, static arguments, shapes, source.

    ``store.call(fn, static, args)`` returns ``fn(*static, *args)``: ``fn`` a function of JAX arrays
    (a jitted kernel) with hashable ``static`` arguments first and a pytree ``args`` of arrays. On the
    first call with a given key it exports ``fn`` (``jax.export``) and writes the program; later
    processes load it instead of tracing ``fn``. Arrays are passed as float64/int/bool NumPy arrays
    (no weak types), so Python scalars and arrays give one key. Results are those of ``fn`` itself:
    the program is the one ``jax.jit(fn)`` would compile.
    """

    def __init__(self, folder: pathlib.Path):
        self.folder = folder
        self._source = None
        self._programs = {}  # key -> (jitted call, output treedef)

    def _key(self, fn, static, in_tree, avals, name=None) -> str:
        import hashlib

        import jax

        if self._source is None:
            self._source = source_hash()
        if name is None:
            name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"
        # The backend too: an exported program runs only on the platform it was lowered for.
        text = repr((name, static, str(in_tree), avals, self._source, jax.default_backend()))
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def _load_or_export(self, key, fn, static, in_tree, avals):
        import pickle

        import jax
        import numpy as np

        path = self.folder / f"{key}.jaxexport"
        exported = skeleton = None
        try:
            fields, skeleton = pickle.loads(path.read_bytes())
            exported = jax.export.Exported(**fields, _get_vjp=None)
        except Exception:  # noqa: BLE001 -- missing, partial or stale: export again
            exported = None
        if exported is None:
            shape = {}

            def flat(*leaves):
                out = fn(*static, *jax.tree_util.tree_unflatten(in_tree, leaves))
                out_leaves, shape["tree"] = jax.tree_util.tree_flatten(out)
                return out_leaves

            specs = [jax.ShapeDtypeStruct(s, np.dtype(d)) for s, d in avals]
            exported = jax.export.export(jax.jit(flat))(*specs)
            skeleton = jax.tree_util.tree_unflatten(shape["tree"], list(range(shape["tree"].num_leaves)))
            try:
                blob = pickle.dumps((_fields(exported), skeleton))
                partial = self.folder / f"{key}.{os.getpid()}.partial"
                partial.write_bytes(blob)
                os.replace(partial, path)
            except Exception:  # noqa: BLE001 -- an unwritable folder or an unpicklable output: not stored
                pass
        out_tree = jax.tree_util.tree_structure(skeleton)
        return jax.jit(exported.call), out_tree

    def call(self, fn, static: tuple, args):
        """Return ``fn(*static, *args)`` through the stored program (exported on first use)."""
        import jax
        import numpy as np

        leaves, in_tree = jax.tree_util.tree_flatten(tuple(args))
        leaves = [x if isinstance(x, jax.ShapeDtypeStruct | jax.Array) else np.asarray(x) for x in leaves]
        avals = tuple((tuple(x.shape), np.dtype(x.dtype).str) for x in leaves)
        key = self._key(fn, tuple(static), in_tree, avals)
        if key not in self._programs:
            self._programs[key] = self._load_or_export(key, fn, tuple(static), in_tree, avals)
        run, out_tree = self._programs[key]
        return jax.tree_util.tree_unflatten(out_tree, run(*leaves))


    def jitted(self, name: tuple, fn, specs):
        """Return ``jax.jit`` of ``fn(*arrays)`` for arrays shaped as ``specs``, through its stored program.

        ``name`` identifies ``fn`` in the key (a closure's qualified name does not: e.g. the
        kernel of :func:`wedgejax.kernels.atlas_kernel` for one orbit and options). The result can be
        lowered and compiled ahead of time (``.lower(*specs).compile()``) like any jitted function;
        one object per key, so callers' caches keyed on it hit.
        """
        import jax
        import numpy as np

        specs = [jax.ShapeDtypeStruct(tuple(s.shape), np.dtype(s.dtype)) for s in specs]
        leaves, in_tree = jax.tree_util.tree_flatten(tuple(specs))
        avals = tuple((tuple(x.shape), np.dtype(x.dtype).str) for x in leaves)
        key = "jitted-" + self._key(fn, (), in_tree, avals, name=repr(name))
        if key not in self._programs:
            run, out_tree = self._load_or_export(key, fn, (), in_tree, avals)
            self._programs[key] = (jax.jit(lambda *a: jax.tree_util.tree_unflatten(out_tree, run(*a))), None)
        return self._programs[key][0]


def _fields(exported) -> dict:
    """Return the fields of a ``jax.export.Exported`` that describe its program (all but its VJP rule).

    ``Exported.serialize`` needs the optional ``flatbuffers`` package; these fields (the StableHLO
    bytes, the shapes, the calling convention) pickle with the standard library, and the key of a
    stored program includes JAX's version, so they are read back only by the JAX that wrote them.
    """
    import dataclasses

    return {f.name: getattr(exported, f.name) for f in dataclasses.fields(exported) if f.name != "_get_vjp"}


def program_store() -> ProgramStore | None:
    """Return this process's :class:`ProgramStore` (None unless the command line enabled the cache)."""
    return _ACTIVE


def run_program(fn, static: tuple, args):
    """Return ``fn(*static, *args)``: through the program store where the cache is on, else ``fn`` itself."""
    store = _ACTIVE
    return fn(*static, *args) if store is None else store.call(fn, static, args)
