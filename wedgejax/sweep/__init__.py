"""Stability atlases: every orbit of one family over a dense (theta, e, amplitude) grid.

* :mod:`~wedgejax.sweep.family`: :func:`sweep`, the atlas of an orbit family, and :func:`summary`;
* :mod:`~wedgejax.sweep.engine`: :func:`map_grid`, any point function over the outer product of
  1-D axes in compiled chunks, across devices and ``jax.distributed`` processes;
* :mod:`~wedgejax.sweep.store`: the files: resumable chunk store, :func:`atomic_write`,
  :func:`save_atlas`, :func:`load_atlas` and :func:`load` (labelled arrays, ``.to_xarray()``);
* :mod:`~wedgejax.sweep.progress`: the package's progress bar.
"""

import importlib

# name -> submodule that defines it; imported on first use (PEP 562), so that the progress bar
# (``wedgejax.sweep.progress``) and the command line's --help do not import JAX.
_EXPORTS = {
    "ALIGN": "engine", "_effective_chunk": "engine", "_executable": "engine", "_Grid": "engine", "map_grid": "engine",
    "STATE_AUTO_LIMIT": "family", "_check": "family", "_point_function": "family", "amplitude_unit": "family",
    "model_names": "family", "summary": "family", "sweep": "family", "sweep_key": "family",
    "Progress": "progress", "bar": "progress",
    "AXES": "store", "FORMAT": "store", "FORMAT_VERSION": "store", "MEMORY_FRACTION": "store",
    "STATE_COMPONENTS": "store", "Atlas": "store", "AtlasFile": "store", "ChunkStore": "store", "SweepError": "store",
    "atomic_write": "store", "available_memory": "store", "check_memory": "store", "load": "store",
    "load_atlas": "store", "save_atlas": "store",
}
# The private names of the one-module sweep.py, for the scripts that used them (reading only:
# the memory check looks ``available_memory`` up in :mod:`wedgejax.sweep.store`).
_ALIASES = {"_Progress": ("progress", "Progress"), "_ChunkStore": ("store", "ChunkStore"),
            "_available_memory": ("store", "available_memory")}
_SUBMODULES = ("engine", "family", "progress", "store")


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    if name in _EXPORTS or name in _ALIASES:
        module, attr = _ALIASES.get(name, (_EXPORTS.get(name), name))
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wedgejax.sweep' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | set(_ALIASES) | set(_SUBMODULES))


__all__ = ["Atlas", "AtlasFile", "SweepError", "amplitude_unit", "atomic_write", "check_memory", "load",
           "load_atlas", "map_grid", "save_atlas", "summary", "sweep", "sweep_key"]
