"""XLA's classic CPU loop emitters for the command line's processes: the same programs, compiled in about half the time.

XLA:CPU (jaxlib 0.10) turns each loop fusion into machine code through its MLIR fusion emitters by
default. Its classic elemental emitters, ``--xla_cpu_use_fusion_emitters=false``, compile this
package's per-point programs (``analyse`` under ``vmap``: boundaries, figures, continuation) in about
half the time and run them as fast (``python benchmarks/run.py --only compilation``, the table in
benchmarks/README.md): most of a first command-line call, of ``wedgejax figures`` and of the test
suite is compilation. The block kernels of a large sweep keep the default emitters
(:func:`wedgejax.sweep.engine._block_compiler_options`): the coexistence counts' and the exact
model's run up to 1.7 times slower with the classic ones, and a large sweep spends its time there;
those of a small sweep (:data:`wedgejax.sweep.engine.SMALL_SWEEP` points) do not. Both emitters implement the same IEEE
arithmetic, but not the same instruction sequences: a spectral radius can differ in its last bits,
and the classes are the same (tests/test_compiler.py compares the two).

XLA reads ``XLA_FLAGS`` once, when JAX starts its backend, and an unknown flag there aborts the
process. So the flag is added only

* before the backend starts (the ``wedgejax`` command; not a ``main([...])`` call inside a process
  that has computed already, where it would do nothing),
* where ``XLA_FLAGS`` does not already set it (the user's choice wins), and
* where this jaxlib knows the flag: asked once per jaxlib version by a short child process (it
  starts JAX, about 1.5 s, while the command imports JAX itself), the answer kept in the cache
  folder (``xla-flags.json``); without a cache folder (``WEDGEJAX_NO_CACHE=1``) the question is
  not asked and XLA's defaults stay.

``WEDGEJAX_XLA_DEFAULTS=1`` leaves XLA's defaults in every case. Importing the package never
changes ``XLA_FLAGS``; in Python, ``XLA_FLAGS=--xla_cpu_use_fusion_emitters=false`` before the first
computation does the same.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

FLAG = "--xla_cpu_use_fusion_emitters=false"
NAME = FLAG.split("=")[0].lstrip("-")
OFF = "WEDGEJAX_XLA_DEFAULTS"
RECORD = "xla-flags.json"
_PROBE = "import jax, jax.numpy as jnp; jnp.zeros(2).block_until_ready()"


def _jaxlib_version() -> str:
    try:
        import jaxlib

        return str(getattr(jaxlib, "__version__", "") or "unknown")
    except ImportError:
        return "none"


def _start_probe(environ=None) -> subprocess.Popen | None:
    """Start a fresh interpreter that starts JAX with :data:`FLAG` (see :func:`flag_supported`)."""
    env = dict(os.environ if environ is None else environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + FLAG).strip()
    env["JAX_PLATFORMS"] = "cpu"
    try:
        return subprocess.Popen([sys.executable, "-c", _PROBE], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    except OSError:
        return None


def _answer(proc: subprocess.Popen | None, timeout: float) -> bool:
    if proc is None:
        return False
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return False
    return proc.returncode == 0 and NAME not in (err or "")


def flag_supported(environ=None, timeout: float = 60.0) -> bool:
    """Return True where a fresh interpreter starts JAX with :data:`FLAG` without an error or a warning.

    XLA aborts on a flag it does not know and warns about one it no longer honours; either answer
    is False, as is a child that does not finish within ``timeout`` seconds.
    """
    return _answer(_start_probe(environ), timeout)


def _read(path: pathlib.Path) -> dict:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def _record(folder: pathlib.Path, answer: bool) -> None:
    path = folder / RECORD
    record = _read(path)
    record[_jaxlib_version()] = answer
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        os.replace(tmp, path)
    except OSError:
        pass  # asked again next time: slower, not wrong


def _known(folder: pathlib.Path | None) -> bool:
    """Return whether this jaxlib knows :data:`FLAG`: the answer recorded in ``folder``, else asked and recorded.

    The child asks while this process imports JAX (which it needs next anyway), so on two cores
    or more the question costs a first call little of its wall time.
    """
    if folder is None:
        return False
    answer = _read(folder / RECORD).get(_jaxlib_version())
    if isinstance(answer, bool):
        return answer
    proc = _start_probe()
    import jax  # noqa: F401  (imported meanwhile; importing does not start the backend)

    answer = _answer(proc, 60.0)
    _record(folder, answer)
    return answer


def _backend_started() -> bool:
    """Return True where JAX has started a backend in this process (XLA_FLAGS was read then)."""
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge

        return bool(getattr(xla_bridge, "_backends", {}))
    except Exception:  # a private module: if it moved, assume the worst (leave the flags alone)
        return True


def use_classic_emitters(folder: pathlib.Path | None) -> bool:
    """Add :data:`FLAG` to ``XLA_FLAGS`` where that is safe and wanted (module docstring); return True if it is set.

    ``folder``: the command line's cache folder (:func:`wedgejax.cli.cache.cache_dir`), where the
    answer of :func:`flag_supported` is kept per jaxlib version; None asks nothing and changes nothing.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if NAME in flags:
        return FLAG in flags.split()
    if os.environ.get(OFF, "").strip() not in ("", "0") or _backend_started() or not _known(folder):
        return False
    os.environ["XLA_FLAGS"] = (flags + " " + FLAG).strip()
    return True


#: Python's cyclic garbage collector, while this process traces JAX programs (:func:`tune_garbage_collector`).
GC_THRESHOLDS = (20_000, 20, 20)
GC_OFF = "WEDGEJAX_PYTHON_GC_DEFAULTS"


def tune_garbage_collector() -> bool:
    """Run Python's cyclic garbage collector less often in this process; return True if its thresholds were set.

    Tracing a model allocates millions of short-lived Python objects, and with Python's default
    thresholds (700, 10, 10) the collector keeps scanning them and everything already alive.
    The objects alive now (the imported modules, JAX's among them) are frozen (``gc.freeze``: never
    scanned again) and collections are rarer (:data:`GC_THRESHOLDS`). Measured on this project's
    2-core machine, in one process (``wedgejax figures --quick --jobs 1``, 2026-12-24): 27.2-27.7 s
    instead of 29.6-29.7 s (34.2-34.5 CPU-s instead of 36.4-36.5), with a peak of 890 MB instead of
    836 MB. For the command line's processes (and the test suite) only: importing the package
    changes nothing. ``WEDGEJAX_PYTHON_GC_DEFAULTS=1`` keeps Python's defaults.
    """
    import gc

    if os.environ.get(GC_OFF, "").strip() not in ("", "0"):
        return False
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLDS)
    return True


__all__ = ["FLAG", "GC_OFF", "GC_THRESHOLDS", "OFF", "flag_supported", "tune_garbage_collector",
           "use_classic_emitters"]
