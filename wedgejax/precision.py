"""Floating-point precision: the one warning when float64 is off, and dtype-scaled decision bands.

Stability is decided where multipliers cross ``|lambda| = 1``, so wedgejax is meant to run in
float64 (``jax.config.update("jax_enable_x64", True)`` or ``JAX_ENABLE_X64=1``; the command line
always does). In float32 every answer is still right to float32 accuracy or says that it cannot
be decided: Newton's tolerances scale with ``eps`` (:func:`wedgejax.orbits.default_tolerance`), a
stability class whose Schur-Cohn margin is inside :func:`decision_band` is
:attr:`~wedgejax.multipliers.Stability.UNDECIDED`, and the exact model, whose certified impact
search needs float64, reports :attr:`~wedgejax.reasons.Reason.INSUFFICIENT_PRECISION`.
"""

from __future__ import annotations

import warnings

import jax.numpy as jnp


class PrecisionWarning(UserWarning):
    """Warned once per process when a public entry point runs with float64 off."""


_warned = False


def is_double(dtype=None) -> bool:
    """Return True if ``dtype`` (default: JAX's default float) has at least float64's precision."""
    dtype = jnp.result_type(float) if dtype is None else dtype
    return jnp.finfo(dtype).eps < 1e-10


def warn_if_single() -> None:
    """Warn once (a :class:`PrecisionWarning`) if JAX's default float is float32."""
    global _warned
    if _warned or is_double():
        return
    _warned = True
    warnings.warn(
        "wedgejax is running in float32 (JAX's default): stability near |lambda| = 1 is decided to float32 "
        "accuracy only, and classes it cannot decide are reported as 'undecided'. For float64 call "
        "jax.config.update('jax_enable_x64', True) before using wedgejax, or set JAX_ENABLE_X64=1.",
        PrecisionWarning, stacklevel=3)


def decision_band(dtype) -> float:
    """Return the width of the band around a stability boundary inside which ``dtype`` cannot decide.

    0 in float64 (the classes are decided as computed); ``1000 eps`` = 1.2e-4 in float32, measured
    against float64 on the test atlases (tests/test_precision.py): no float32 class outside the band
    differs from float64's.
    """
    return 0.0 if is_double(dtype) else float(1000.0 * jnp.finfo(dtype).eps)


__all__ = ["PrecisionWarning", "decision_band", "is_double", "warn_if_single"]
