"""Stable amplitude intervals of an orbit family along A, bisected to rounding and typed.

For each ``(theta, e)`` the amplitude runs over a grid geometric in ``A / A_min - 1`` from the
minimum amplitude (58) on (stable slivers hug ``A_min``); every change between stable and not
stable is bisected and typed from the multipliers on its stable side. Used to set the exact
rotational wedge (:mod:`wedgejax.exact`) beside the small-amplitude model (Section VI-A) and by
the figures. Works for any family of :mod:`wedgejax.registry` with a period-one orbit.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .family import analyse
from .multipliers import Stability
from .orbits import rotational_minimum_amplitude

BATCH = 256  # points per compiled call of the interval scans (padded), so each model compiles once


@functools.cache
def _classifier(model: str, n: int, m: int):
    def one(theta, e, amplitude):
        a = analyse(model, n, m, theta, e, amplitude)
        return a.stability, a.spectral_radius, a.reason, a.multipliers

    return jax.jit(jax.vmap(one))


def classify_points(model: str, n: int, m: int, theta, e, amplitude):
    """Return ``(stability, spectral_radius, reason, multipliers)`` of many points, as NumPy arrays.

    ``theta, e, amplitude`` broadcast together (radians). Evaluated in padded batches of
    :data:`BATCH` points by one compiled, vmapped :func:`wedgejax.family.analyse` per model.
    """
    theta, e, amplitude = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (theta, e, amplitude)))
    shape = theta.shape
    flat = [x.ravel() for x in (theta, e, amplitude)]
    size = flat[0].size
    fn = _classifier(model, n, m)
    parts = []
    for start in range(0, max(size, 1), BATCH):
        chunk = [x[start:start + BATCH] for x in flat]
        pad = BATCH - chunk[0].size
        chunk = [np.concatenate([x, np.full(pad, x[-1] if x.size else 0.5)]) for x in chunk]
        out = fn(*(jnp.asarray(x) for x in chunk))
        parts.append([np.asarray(o)[: BATCH - pad] for o in out])
    out = [np.concatenate([p[i] for p in parts]) for i in range(4)]
    return (out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape),
            out[3].reshape(shape + out[3].shape[1:]))


class Interval(NamedTuple):
    """A stable interval of amplitudes [rad] and the kind of boundary at each end.

    Kinds: ``"existence"`` (no orbit on the other side: below the minimum amplitude (58), or an
    edge out of range), ``"branch-point"`` (a real multiplier through +1 on a family that does not turn),
    ``"flip"`` (through -1),
    ``"neimark-sacker"`` (a complex pair through the unit circle), ``"scan"`` (the end of the scan).
    """

    lo: float
    hi: float
    lo_kind: str
    hi_kind: str


def _boundary_kind(other_stability, multipliers) -> str:
    if other_stability == Stability.NONE:
        return "existence"
    z = multipliers[np.argmax(np.abs(multipliers))]
    if abs(z.imag) > 1e-6:
        return "neimark-sacker"
    # A real multiplier through +1 with the orbit on both sides: the family does not turn there, so it
    # is a branch point (wedgejax.boundary types it the same way), not a fold.
    return "branch-point" if z.real > 0 else "flip"


def stable_amplitude_intervals(model: str, n: int, m: int, theta, e, *, a_max: float = np.deg2rad(30.0),
                               samples: int = 200, bisections: int = 52) -> list:
    """Return the stable amplitude intervals of the (n, m) orbit for each ``(theta, e)`` pair.

    ``theta`` and ``e`` are 1-D arrays of equal length (radians). For each pair the amplitude runs
    from the minimum amplitude ``A_min`` of (58) to ``a_max`` [rad], on a grid that is geometric in
    ``A / A_min - 1`` (stable slivers lie just above ``A_min``) from 1e-9 on. Every change between
    stable and not stable is bisected to rounding (``bisections`` halvings of a grid cell) and typed
    from the multipliers on its stable side. Returns a list (one per pair) of :class:`Interval`.
    Period-one orbits only (``n = 2m - 1``), where (58) gives ``A_min``.
    """
    if n != 2 * m - 1:
        raise ValueError("stable_amplitude_intervals needs a period-one orbit (n = 2m - 1)")
    theta, e = np.atleast_1d(np.asarray(theta, float)), np.atleast_1d(np.asarray(e, float))
    a_min = np.asarray(rotational_minimum_amplitude(m, theta, e))
    span = np.maximum(a_max / a_min - 1.0, 2e-9)
    u = np.linspace(0.0, 1.0, samples - 1)
    s = np.concatenate([np.zeros((theta.size, 1)), span[:, None] ** u * 1e-9 ** (1.0 - u)], axis=1)  # 0, 1e-9 ... span
    amps = a_min[:, None] * (1.0 + s)
    th, ee = np.broadcast_to(theta[:, None], amps.shape), np.broadcast_to(e[:, None], amps.shape)
    cls, _, _, _ = classify_points(model, n, m, th, ee, amps)
    stable = cls == Stability.STABLE

    # Every change of "stable" between neighbours: bisect all of them together.
    rows, cols = np.nonzero(stable[:, :-1] != stable[:, 1:])
    lo, hi = amps[rows, cols].copy(), amps[rows, cols + 1].copy()
    lo_stable = stable[rows, cols]
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        c, _, _, _ = classify_points(model, n, m, theta[rows], e[rows], mid)
        same = (c == Stability.STABLE) == lo_stable
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    # The stable side of each change, and the class on the other side.
    inside = np.where(lo_stable, lo, hi)
    outside = np.where(lo_stable, hi, lo)
    c_in, _, _, z_in = classify_points(model, n, m, theta[rows], e[rows], inside)
    c_out, _, _, _ = classify_points(model, n, m, theta[rows], e[rows], outside)

    result = []
    for p in range(theta.size):
        ends = sorted((inside[j], bool(lo_stable[j]), _boundary_kind(c_out[j], z_in[j]))
                      for j in np.flatnonzero(rows == p))
        intervals, start = [], (amps[p, 0], "scan") if stable[p, 0] else None
        for value, stable_below, kind in ends:
            if not stable_below:
                start = (value, kind)
            elif start is not None:
                intervals.append(Interval(float(start[0]), float(value), start[1], kind))
                start = None
        if start is not None:
            intervals.append(Interval(float(start[0]), float(amps[p, -1]), start[1], "scan"))
        result.append(intervals)
    return result


__all__ = ["BATCH", "classify_points", "Interval", "stable_amplitude_intervals"]
