"""Test configuration: float64 everywhere (stability is decided near |lambda| = 1)."""

import os

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
# The command line's persistent compilation cache stays out of the tests (they test it explicitly).
os.environ.setdefault("WEDGEJAX_NO_CACHE", "1")


def _session_compilation_cache() -> None:
    """One JAX persistent compilation cache for the test session: both xdist workers and every subprocess.

    A program compiled by one process (a worker, or a ``wedgejax`` command a test runs) is loaded, not
    compiled again, by the others: the same executable, so no result changes. The folder is made by
    the first process that loads this file (pytest's controller, before it starts the workers, which
    inherit the environment) and removed when that process ends. ``WEDGEJAX_TEST_NO_JAX_CACHE=1``
    turns it off.
    """
    if os.environ.get("WEDGEJAX_TEST_NO_JAX_CACHE", "").strip() not in ("", "0"):
        return
    folder = os.environ.get("WEDGEJAX_TEST_JAX_CACHE")
    if not folder:
        import atexit
        import shutil
        import tempfile

        folder = tempfile.mkdtemp(prefix="wedgejax-tests-jax-cache-")
        os.environ["WEDGEJAX_TEST_JAX_CACHE"] = folder
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", folder)  # the subprocesses'
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


_session_compilation_cache()


def _session_codegen() -> None:
    """XLA's classic CPU loop emitters for the session, as the command line uses them (:mod:`wedgejax.cli.compiler`).

    Compilation is most of this suite's time, and these emitters compile in about half of it. The
    command line's own rule decides (the user's ``XLA_FLAGS`` win, ``WEDGEJAX_XLA_DEFAULTS=1`` keeps
    XLA's defaults, a jaxlib without the flag is asked by one short child process), with the
    answer kept in the session's cache folder; the flag goes into ``XLA_FLAGS`` before any
    computation, so the workers and every subprocess inherit it. tests/test_compiler.py compares
    the classes with XLA's default emitters.
    """
    import atexit
    import pathlib
    import shutil
    import tempfile

    from wedgejax.cli import compiler

    folder = os.environ.get("WEDGEJAX_TEST_JAX_CACHE")
    if not folder:  # the session's cache is off: a folder of its own for the answer
        folder = tempfile.mkdtemp(prefix="wedgejax-tests-xla-")
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
    compiler.use_classic_emitters(pathlib.Path(folder))


_session_codegen()


def _session_garbage_collector() -> None:
    """The command line's garbage-collector thresholds (:func:`wedgejax.cli.compiler.tune_garbage_collector`).

    Most of the suite is JAX tracing and compiling, as in a command-line process: three of the heaviest
    files in one process took 38.2-40.3 s instead of 41.0-41.2 s (twice each, alternating; 2026-12-24).
    """
    from wedgejax.cli import compiler

    compiler.tune_garbage_collector()


_session_garbage_collector()


def central_difference_jacobian(f, x, h=1e-6):
    """Return the central finite-difference Jacobian of ``f`` at ``x`` (NumPy, relative steps)."""
    x = np.asarray(x, dtype=float)
    fx = np.asarray(f(x))
    jac = np.zeros((fx.size, x.size))
    for i in range(x.size):
        step = h * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += step
        xm[i] -= step
        jac[:, i] = (np.asarray(f(xp)) - np.asarray(f(xm))) / (2 * step)
    return jac


@pytest.fixture
def fd_jacobian():
    return central_difference_jacobian


DEG = np.pi / 180


@pytest.fixture(scope="session")
def rot11():
    """The (1, 1) orbit inside its stable range at theta = 43 deg, e = 0.5 (A in ~[12.5, 18] deg)."""
    from compiled_orbits import ROTATIONAL

    return ROTATIONAL(1, 1, 43 * DEG, 0.5, 15 * DEG)


@pytest.fixture(scope="session")
def rot21():
    """The experiment's period-two orbit (Section VI-B): stable, spectral radius ~0.77."""
    from compiled_orbits import ROTATIONAL

    return ROTATIONAL(2, 1, 43 * DEG, 0.5, 7.45 * DEG)
