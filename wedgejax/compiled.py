"""Public functions that run as one compiled program when they are called directly.

JAX runs a function called outside ``jax.jit`` operation by operation, and compiles each operation
for each new shape: a first call of ``rotational_orbit(2, 1, ...)`` compiled 121 small programs
(4.2 s on this project's 2-core machine), and a second call of ``find_orbit`` on that orbit still took
0.9 s (``python benchmarks/run.py --only eager``, the table in benchmarks/README.md). :func:`compiled`
wraps such a function so that a direct call runs it through ``jax.jit``:
one program per static arguments and argument shapes, compiled once and then reused. So does a
call under a transformation that JAX evaluates as it goes (``jax.grad``, ``jax.jvp``, ``jax.vmap``,
``jax.jacfwd`` called outside ``jit``): the transformation applies to the one program. Staged
(inside the caller's ``jit``, or a loop or scan body), the function runs as it is, so the caller's
program and its numbers are what they were.

Python numbers are passed as arrays of the dtype they compute in
(:func:`wedgejax.params.strongly_typed`), so that ``f(0.5)`` and ``f(np.float64(0.5))`` share one
program. Arguments jit cannot take (an unhashable value where a static one is expected, an object
that is not an array or a pytree of arrays) make the call run as it is, operation by operation.
Inside ``with operation_by_operation():`` every direct call does (to step through a model with
``print`` or ``pdb``; the benchmark's baseline).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import inspect
import numbers

import jax
import numpy as np

from .params import strongly_typed

__all__ = ["compiled", "operation_by_operation"]

_UNCOMPILED = contextvars.ContextVar("wedgejax_operation_by_operation", default=False)


@contextlib.contextmanager
def operation_by_operation():
    """Run direct calls of the :func:`compiled` functions operation by operation within the block."""
    token = _UNCOMPILED.set(True)
    try:
        yield
    finally:
        _UNCOMPILED.reset(token)


# JAX's traces that evaluate as they go (a transformation called outside jit) rather than stage a
# program; any other trace under the call (jit's, a loop body's, one this list does not know) stages.
_EVALUATING_TRACES = frozenset({"EvalTrace", "JVPTrace", "BatchTrace", "LinearizeTrace"})


def _staged() -> bool:
    """Return True where JAX is staging a program around this call (jit, a loop or scan body, ...).

    Walks JAX's current trace and its parents (``jax._src.core.trace_ctx``: JAX's trace stack since
    its tracing became stackless; checked with jax 0.10 by tests/test_compiled.py). Where that is
    not there, say True: the function then runs as it is, which is right under every
    transformation, only slower where JAX evaluates as it goes.
    """
    try:
        from jax._src import core

        trace = core.trace_ctx.trace
    except (ImportError, AttributeError):
        return True
    while trace is not None:
        if type(trace).__name__ not in _EVALUATING_TRACES:
            return True
        trace = getattr(trace, "parent_trace", None)
    return False


def _array_like(x) -> bool:
    return isinstance(x, (jax.Array, np.ndarray, np.generic, numbers.Number))


def _arrays_only(value) -> bool:
    """Return True where every leaf of ``value`` is an array or a number (what jit can take)."""
    return all(_array_like(leaf) for leaf in jax.tree_util.tree_leaves(value))


def compiled(*static: str):
    """Return a decorator: direct calls of the function run through ``jax.jit`` with ``static`` arguments (names).

    The wrapped function keeps its signature and docstring; ``wrapped.uncompiled`` is the function
    itself and ``wrapped.jitted`` the compiled one.
    """

    def wrap(fun):
        signature = inspect.signature(fun)
        jitted = jax.jit(fun, static_argnames=static)

        @functools.wraps(fun)
        def call(*args, **kwargs):
            # Traced inside a staged program (the common case inside the package's own programs):
            # first, and cheaply. Under an evaluating transformation (an eager grad, jvp or vmap)
            # the call goes on to jit, whose program the transformation then takes whole.
            if _UNCOMPILED.get() or (any(isinstance(leaf, jax.core.Tracer)
                                         for leaf in jax.tree_util.tree_leaves((args, kwargs))) and _staged()):
                return fun(*args, **kwargs)
            try:
                bound = signature.bind(*args, **kwargs)
            except TypeError:
                return fun(*args, **kwargs)  # the function's own error for a wrong call
            bound.apply_defaults()
            arguments = bound.arguments
            dynamic = [name for name in arguments if name not in static]
            try:
                hash(tuple(arguments[name] for name in static if name in arguments))
            except TypeError:  # e.g. n and m as arrays: not static values
                return fun(*args, **kwargs)
            if not all(_arrays_only(arguments[name]) for name in dynamic):
                return fun(*args, **kwargs)  # an argument jit cannot take
            # Python numbers as arrays of the dtype they compute in: one program for 0.5 and np.float64(0.5).
            plain = [name for name in dynamic if _array_like(arguments[name])]
            for name, value in zip(plain, strongly_typed(tuple(arguments[name] for name in plain))):
                arguments[name] = value
            return jitted(**arguments)

        call.uncompiled = fun
        call.jitted = jitted
        return call

    return wrap
