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
    return folder
